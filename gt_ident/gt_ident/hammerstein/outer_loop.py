"""The outer loop inside the known loop of the closed-loop Hammerstein predictor (3.4), (3.11); no ROS.

The predictor (3.11) closes the loop with the known speed controller K(q) = D/C only. While the scaled
H2 outer loop of 5.3 is ACTIVE, unsaturated and not rate limited, its fuel command is one more known LTI
controller of the measured speed s (the scaled K_p of 5.3 with (5.5) and the output scaling (5.29)):

    u_o(t) = H(q) (s(t) - y_bar),   H(q) = g q^{-1} K_o(q),   g = sigma_fuel / (w_u,fuel w_y)

with K_o the fuel row of K_p from the scaled speed and q^{-1} the one sample between a sample and the
command that answers it (applied at the next sample). In the model's deviation variables (y = s - s0,
s0 the speed set point without excitation, r the excitation on the reference, e = r - y):

    K (r - y) + u_o = K (r - y) + H y + H (s0 - y_bar) = K r - (K - H) y + H (s0 - y_bar)

i.e. (C C_o) v = (D C_o) r - (D C_o - N_H C) y: the known loop acts on r through K and on y through
K_tot = K - H = (D C_o - N_H C) / (C C_o) (``combined_loop``: KnownLoop with num_r = D C_o; strictly proper
when K is, thanks to the q^{-1}), and the zero-state response p = H (s0 - y_bar) over the window (a step
where the set point differs from the controller's operating point) joins the known additive input u_add
(``reference_input``). Keeping r out of H matters numerically: written as K_tot (r - y) + H r the two H r
terms are large (the outer loop's gain on the speed is high) and cancel only at the solution, and Newton's
start u_hat = u0 + u_add would lie far off the valve range. Both are exact in LTI form only: the predictor
pins its first samples to the measured ones (`model.simulate`), whose difference equation holds for any
initial state of either controller.

``lti_violation`` says why a window's outer-loop fuel is *not* that LTI filter of the speed (saturation,
rate limit, a command that does not follow the published controller), by replaying the controller on
the measured speed with its initial state fitted by least squares.
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter, ss2tf

from gt_ident.hammerstein.model import IdentificationError, KnownLoop

#: Command delay between a sample and the outer-loop command that answers it (lockstep handshake).
HANDSHAKE_DELAY = 1
#: Replay tolerance on the outer-loop fuel [% span]: float rounding, far below any physical effect.
REPLAY_ATOL = 1e-6
#: Largest share of a window's samples with the outer-loop VIGV command at its saturation or rate limit for
#: which the valve is still judged. Measured on gt_sim at 10 Hz (healthy valve, chapter-3 windows, the loop
#: ACTIVE on one design, its baseline window 4.5 % limited; tests/gt_ident/hammerstein/test_outer_known_loop.py): max
#: |dPsi| 0.0012-0.0019 at 5-7 % limited, 0.0043-0.0050 at 13-14 %, 0.008-0.009 at 27 %, 0.012 at 46 %,
#: 0.015 at 70 % (tau 0.02): 10 % keeps the bias below ~0.004, a fifth of tau. That design came from the
#: joint-gain robustness rule; with the per-channel rule's gentler design no default-limit window is limited
#: and the bias per share is lower (0.0015 at 16 %, 0.0025 at 29 %, 0.0037 at 49 %, 0.0045 at 63 %).
MAX_VIGV_LIMITED_SHARE = 0.10
#: What an operator can do about a window refused for an outer-loop limit.
LINEAR_HINT = "the outer loop answers the chapter-3 excitation too: lower its amplitude while the loop is ACTIVE"


@dataclass(frozen=True)
class OuterFuelPath:
    """The fuel path of the outer-loop controller at one design and schedule point (gt_interfaces
    OuterController): x+ = A x + b y_g, fuel = gain (c x + d y_g), y_g = (s - y_bar) / w_y, stepping every
    ``hold_factor`` samples at ``dt``; it answers samples from ``sample_index`` on."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: float
    y_bar: float
    w_y: float
    gain: float
    dt: float
    u_min: float
    u_max: float
    rate_max: float
    sample_index: int = 0
    design_id: int = 0
    point_id: int = 0
    hold_factor: int = 1
    #: the VIGV command's saturation [deg] and rate limit [deg/s]; inf: no VIGV row; NaN: not known (an
    #: older OuterController without them), then the VIGV row is not checked
    vigv_min: float = math.nan
    vigv_max: float = math.nan
    vigv_rate_max: float = math.nan
    #: the VIGV row's gain at this point (NaN: not published); part of the condition (``fingerprint``)
    vigv_gain: float = math.nan

    def __post_init__(self) -> None:
        try:
            a = np.atleast_2d(np.asarray(self.a, dtype=float))
            b = np.asarray(self.b, dtype=float).ravel()
            c = np.asarray(self.c, dtype=float).ravel()
            scal = [float(getattr(self, k)) for k in ("d", "y_bar", "w_y", "gain", "dt", "u_min", "u_max",
                                                      "rate_max")]
        except (TypeError, ValueError) as exc:
            raise IdentificationError(f"outer-loop controller: non-numeric field ({exc})") from exc
        n = b.size
        if a.shape != (n, n) or c.size != n:
            raise IdentificationError(f"outer-loop controller: A is {a.shape}, b has {b.size}, c has {c.size} "
                                      "entries (need n x n, n, n)")
        if not all(np.all(np.isfinite(v)) for v in (a, b, c, scal)):
            raise IdentificationError("outer-loop controller: NaN or Inf in its matrices or scalings")
        d, y_bar, w_y, gain, dt, u_min, u_max, rate = scal
        if w_y == 0.0 or dt <= 0.0 or not (u_min < 0.0 < u_max) or rate <= 0.0 or int(self.hold_factor) < 1:
            raise IdentificationError("outer-loop controller: need w_y != 0, dt > 0, u_min < 0 < u_max, "
                                      "rate_max > 0 and hold_factor >= 1")
        if n and np.max(np.abs(np.linalg.eigvals(a))) >= 1.0 + 1e-9:
            raise IdentificationError("outer-loop controller: A has eigenvalues outside the unit circle")
        for k, v in zip(("a", "b", "c", "d", "y_bar", "w_y", "gain", "dt", "u_min", "u_max", "rate_max"),
                        (a, b, c, *scal)):
            object.__setattr__(self, k, v)
        for k in ("sample_index", "design_id", "point_id", "hold_factor"):
            object.__setattr__(self, k, int(getattr(self, k)))
        self._check_vigv_limits()
        try:
            g = float(self.vigv_gain)
        except (TypeError, ValueError) as exc:
            raise IdentificationError(f"outer-loop controller: non-numeric VIGV gain ({exc})") from exc
        object.__setattr__(self, "vigv_gain", math.nan if g == 0.0 or not math.isfinite(g) else g)

    def _check_vigv_limits(self) -> None:
        try:
            lo, hi, rate = (float(getattr(self, k)) for k in ("vigv_min", "vigv_max", "vigv_rate_max"))
        except (TypeError, ValueError) as exc:
            raise IdentificationError(f"outer-loop controller: non-numeric VIGV limit ({exc})") from exc
        if (lo, hi, rate) == (0.0, 0.0, 0.0):          # a message without them: not known
            lo = hi = rate = math.nan
        known = [not math.isnan(v) for v in (lo, hi, rate)]
        if any(known) and not (all(known) and lo < 0.0 < hi and rate > 0.0):
            raise IdentificationError(f"outer-loop controller: VIGV limits [{lo:g}, {hi:g}] deg, rate {rate:g} deg/s "
                                      "(need vigv_min < 0 < vigv_max and vigv_rate_max > 0, or none)")
        for k, v in (("vigv_min", lo), ("vigv_max", hi), ("vigv_rate_max", rate)):
            object.__setattr__(self, k, v)

    @property
    def vigv_limits_known(self) -> bool:
        return not math.isnan(self.vigv_max)

    @property
    def fingerprint(self) -> str:
        """A short key of this fuel path (matrices, scalings, gain, and the VIGV row's gain where published;
        6 significant digits): equal for the same design at the same schedule point, e.g. after a control
        restart from the same plant family."""
        vals = np.concatenate([self.a.ravel(), self.b, self.c, [self.d, self.y_bar, self.w_y, self.gain, self.dt]])
        text = ",".join(f"{v:.6g}" for v in vals)
        if math.isfinite(self.vigv_gain):            # the VIGV row feeds the speed back too
            text += f";vigv {self.vigv_gain:.6g}"
        return "K_o:" + hashlib.sha1(text.encode()).hexdigest()[:12]

    @property
    def label(self) -> str:
        return f"design {self.design_id}, point {self.point_id} (from sample {self.sample_index})"

    def transfer_q(self) -> tuple[np.ndarray, np.ndarray]:
        """H(q) = g q^{-1} K_o(q) / w_y from s - y_bar to the applied fuel, as (num, den) in powers of q^{-1}."""
        n = self.b.size
        if n == 0:
            return np.array([0.0] * HANDSHAKE_DELAY + [self.gain * self.d / self.w_y]), np.array([1.0])
        num, den = ss2tf(self.a, self.b[:, None], self.c[None, :], np.array([[self.d]]))
        num = np.asarray(num, dtype=float).ravel() * (self.gain / self.w_y)
        return np.concatenate([np.zeros(HANDSHAKE_DELAY), num]), np.asarray(den, dtype=float).ravel()

    def replay(self, speed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Applied fuel over a window (sample 0 excluded: it answers a sample before the window) as
        ``forced + free @ x0``: the zero-state response to the measured speed and the free response
        of each initial state component; both (N-1,) and (N-1, n)."""
        s = np.asarray(speed, dtype=float)
        yg = (s[:-1] - self.y_bar) / self.w_y
        n, m = self.b.size, yg.size
        free = np.zeros((m, n))
        x = np.zeros(n)
        forced = np.zeros(m)
        phi = self.c.copy()
        for t in range(m):   # forced: x+ = A x + b y_g; free: c A^t
            forced[t] = self.c @ x + self.d * yg[t]
            x = self.a @ x + self.b * yg[t]
            free[t] = phi
            phi = phi @ self.a
        return self.gain * forced, self.gain * free


def combined_loop(loop: KnownLoop, path: OuterFuelPath) -> KnownLoop:
    """The known loop with the outer loop's fuel path inside: C C_o v = D C_o r - (D C_o - N_H C) y, i.e. K on
    r and K_tot = K - H on y (``loop`` must act on r - y alone)."""
    if not np.array_equal(loop.num_r, loop.num):
        raise IdentificationError("combined_loop needs a known loop with one controller on r - y")
    n_h, c_o = path.transfer_q()
    num_r = np.convolve(loop.num, c_o)
    num_b = np.convolve(n_h, loop.den)
    size = max(num_r.size, num_b.size)
    num_r = np.pad(num_r, (0, size - num_r.size))
    num = num_r - np.pad(num_b, (0, size - num_b.size))
    return KnownLoop(num=num, den=np.convolve(loop.den, c_o), f0=loop.f0, df0=loop.df0, num_r=num_r)


def reference_input(path: OuterFuelPath, set_point: np.ndarray) -> np.ndarray:
    """p = H (s0 - y_bar) from rest at the window start: the outer loop's known additive input (s0 the speed
    set point per sample, so that s = y + s0)."""
    n_h, c_o = path.transfer_q()
    return lfilter(n_h, c_o, np.asarray(set_point, dtype=float) - path.y_bar)


def lti_violation(path: OuterFuelPath, speed: np.ndarray, fuel: np.ndarray, dt: float,
                  start: int = 0, vigv: np.ndarray | None = None,
                  max_vigv_limited: float = MAX_VIGV_LIMITED_SHARE) -> str:
    """Why the applied outer-loop ``fuel`` over a window is not ``path``'s LTI filter of ``speed`` at the
    signal period ``dt`` ("" if it is). ``start`` is the window's first sample index (for the reason).

    With the applied outer-loop ``vigv`` command and the path's VIGV limits known, a VIGV command at its
    saturation or rate limit for more than ``max_vigv_limited`` of the window is a violation too: the fuel
    row stays LTI (the controller has no anti-windup), but the VIGV then does not feed the speed back as
    the design does, so the plant seen from the valve drifts from the one of this condition. The bias grows
    with the share (`MAX_VIGV_LIMITED_SHARE`); a few limited samples, as every chapter-3 window on gt_sim
    has with the loop ACTIVE, cost nothing measurable."""
    if path.hold_factor != 1:
        return (f"outer loop steps every {path.hold_factor} samples and holds its command: not an LTI filter of "
                f"the speed at the signals' {dt:g} s (identify its plants at {dt:g} s)")
    if abs(path.dt - dt) > 1e-6 * dt:
        return (f"outer loop runs at {path.dt:g} s, the signals at {dt:g} s: not an LTI filter of the speed at "
                f"the signals' {dt:g} s (identify its plants at {dt:g} s)")
    u = np.asarray(fuel, dtype=float)
    tol = 1e-9 * max(1.0, path.u_max, -path.u_min)
    sat = np.flatnonzero((u >= path.u_max - tol) | (u <= path.u_min + tol))
    if sat.size:
        return (f"outer-loop fuel saturated at sample {start + int(sat[0])} ({u[sat[0]]:.3f} % in "
                f"[{path.u_min:g}, {path.u_max:g}] %, {sat.size} samples; {LINEAR_HINT})")
    du = np.abs(np.diff(u))
    lim = path.rate_max * dt * (1.0 - 1e-9)
    fast = np.flatnonzero(du >= lim)
    if fast.size:
        return (f"outer-loop fuel rate limited at sample {start + int(fast[0]) + 1} (step {du[fast[0]]:.4f} % >= "
                f"{path.rate_max:g} %/s x {dt:g} s, {fast.size} samples)")
    why = _vigv_violation(path, vigv, dt, start, max_vigv_limited)
    if why:
        return why
    forced, free = path.replay(speed)
    target = u[1:] - forced
    x0 = np.linalg.lstsq(free, target, rcond=None)[0] if free.shape[1] else np.zeros(0)
    dev = np.abs(target - free @ x0)
    worst = int(np.argmax(dev)) if dev.size else 0
    if dev.size and dev[worst] > REPLAY_ATOL * (1.0 + float(np.max(np.abs(u)))):
        return (f"outer-loop fuel does not follow its published controller ({path.label}): max deviation "
                f"{dev[worst]:.3g} % at sample {start + worst + 1} (a switch, a lost command or another controller)")
    return ""


def vigv_limited_share(path: OuterFuelPath, vigv: np.ndarray, dt: float) -> tuple[float, int]:
    """Share of the window's samples at which the VIGV command sits at its saturation or moves at its rate
    limit, and the first such sample (-1 if none); (nan, -1) if the path's VIGV limits are not known."""
    if not path.vigv_limits_known:
        return math.nan, -1
    v = np.asarray(vigv, dtype=float)
    lo, hi = path.vigv_min, path.vigv_max
    tol = 1e-9 * max([1.0] + [abs(x) for x in (lo, hi) if math.isfinite(x)])
    limited = (v >= hi - tol) | (v <= lo + tol)
    if v.size > 1:
        limited[1:] |= np.abs(np.diff(v)) >= path.vigv_rate_max * dt * (1.0 - 1e-9)
    first = np.flatnonzero(limited)
    return float(np.mean(limited)) if v.size else 0.0, int(first[0]) if first.size else -1


def _vigv_violation(path: OuterFuelPath, vigv: np.ndarray | None, dt: float, start: int,
                    max_share: float) -> str:
    """The VIGV row at a limit for more than ``max_share`` of the window ("" if not, or if the command or
    its limits are unknown)."""
    if vigv is None or not path.vigv_limits_known:
        return ""
    if not np.all(np.isfinite(np.asarray(vigv, dtype=float))):
        return "outer-loop VIGV command not finite in the window"
    share, first = vigv_limited_share(path, vigv, dt)
    if share > max_share:
        return (f"outer-loop VIGV command at its limits ([{path.vigv_min:g}, {path.vigv_max:g}] deg, "
                f"{path.vigv_rate_max:g} deg/s) at {100 * share:.1f} % of the window's samples (first at sample "
                f"{start + first}; at most {100 * max_share:g} %): the plant seen from the valve is not the design's; "
                f"{LINEAR_HINT}")
    return ""
