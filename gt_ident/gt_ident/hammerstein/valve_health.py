"""Fuel-valve health metric Delta Psi (dissertation 3.6.4, Fig. 3.9) with a confidence band.

Psi_p on a fine grid v_0 < ... < v_{R-1} (R > M) spanning the excited range of the healthy baseline
is the trapezoidal approximation of the *local* integral of delta_p over each cell, for a
normalised grid spacing (3.6.4):

    Psi_p(v_r+1/2) = (delta_p(v_r) + delta_p(v_{r+1})) / 2 * (v_{r+1} - v_r) / dv,   dv = mean spacing,

one value per cell, reported at the cell midpoint v_r+1/2. It is in the units of delta (flow area),
independent of R, M and the excited span. Delta Psi = Psi_2 - Psi_1 against a stored healthy baseline
(p = 1). For the contamination (3.38), Delta Psi(v) ~ -Delta_f(f0^{-1}(v)) in magnitude and shape
(Fig. 3.9); the location is reported as v and as the valve position u = f0^{-1}(v).

Gain convention. delta and G share an arbitrary gain. The baseline fixes it by giving delta unit
least-squares slope over the excited range (delta in flow-area units, see fit.gain_normalized).
A later model is brought to the same scale by equating the H2 norm of its plant G with the
baseline's (the turbine dynamics do not change when the valve fouls); only then is delta_2
compared. A fouled valve then shows delta_2 - delta_1 ~ -Delta_f(f0^{-1}(v)) (the operating flow
is set by the load, not by the valve).

Operating-point shift (beyond the paper). At the same load a fouled valve needs more command for the
same flow: the operating point w_bar = f0(mean u) moves by ~Delta_f there (at 2 x (3.38) on gt_sim by
+0.056, +6.6 % command, past the healthy baseline's whole excited range). The anchor delta_2(w_bar_2) = 0
is then exactly the evidence: delta_2 - delta_1 = -Delta_f holds wherever delta_1 is known. So
Delta Psi is evaluated over the *new* model's excited range, on the baseline's grid continued at its
spacing, with the healthy reference continued past the baseline's range from its end cell by the
least-squares quadratic of Psi_1 (the turbine's mild nonlinearity the baseline saw; linear in Psi_1,
so its uncertainty follows from psi_factor); at most ``max_extension`` baseline spans on either side.
The shift (w and valve %) and the number of continued cells are reported with the result.

Verdict (beyond the paper). tau is a user threshold and says nothing about noise. Both models carry
the parameter covariance of their fit (uncertainty.py: the closed-loop gradients of Lemma 1 / Lemma 2,
(3.26)-(3.34), at the minimum of (3.21)); propagated to first order it gives the pointwise standard
deviation s(v) of Delta Psi (baseline and new model both uncertain, independent experiments; plus the
operating-point anchor delta(w_bar) = 0 of 3.5.2, which moves with the sample mean of u) and the pointwise
band +-z s(v) at the chosen confidence (default 99 %, z = 2.576), drawn in the figures (``band``).

The verdict is one per window over ~200 cells, so it is taken with a *simultaneous* band, calibrated so that
a healthy pair is called significant in at most a share 1 - confidence of windows. Two steps, each chosen
by measurement on healthy gt_sim pairs (70 % load, chapter-3 excitation, N = 8192, 99 %; 1500 random pairs
of 200 records, then again on 200 other records):

1. How wide: c is the ``confidence`` quantile of max over the judged cells of |e(v)| / s(v) for the
   propagated first-order error e = F xi (F the per-cell factor with row norms s, xi standard normal: the
   full cross-cell covariance F F^T; `simultaneous_z`, `SIMULTANEOUS_DRAWS` draws of a fixed seed). The
   anchor's column (40-50 % of s^2 at most cells) is itself an estimate: w_bar_std is a long-run variance at
   zero frequency with nu = N / sum w_k^2 ~ 7.4 equivalent degrees of freedom (uncertainty.equivalent_dof;
   over 200 records its spread is 0.25 of its mean, nu ~ 7.7). Each draw studentises the error with the s
   its own redrawn estimate s_a^2 chi2_nu / nu would give (the bootstrap-t of `simultaneous_z`; Student's t
   for the anchor alone), so a record whose w_bar_std came out low is not over-trusted.
2. Where it is judged. Assumption 6: a record identifies delta over a limited range, and most informatively
   where u mostly is (3.6.2, the histograms of Fig. 3.4). The excited range (1 %..99 % of the data, what
   Fig. 3.9 draws) reaches into the tails, where the first-order s is too small (an RBF fit's shape is least
   determined where few samples are, and each record's grid spacing follows its own extremes): the spread
   of Delta Psi / s is 1.43, 1.26, 1.24, 1.15, 1.08 at cells with 1-2, 2-3, 3-5, 5-7.5, 7.5-10 % of the new
   record's w beyond them, 1.04 at 10-15 % and 0.88-0.94 further in. The verdict judges the cells with at
   least ``judged_tail`` (JUDGED_TAIL = 10 %) of the new record's measured w on either side (``judged``,
   ~60 % of the cells: where s is honest; HammersteinModel.w_quantiles; a model without them is judged over
   its whole range). Cells past the baseline's range (the continued reference) are judged like any other
   where the new record's data are (a fouled valve moves its operating point there).

Measured share of healthy pairs called significant at 99 % (1500 random pairs of records 1000-1199, and of
1200-1399): 0.106 / 0.101 with the simultaneous band over the whole excited range and w_bar_std as exact;
0.075 / 0.069 with step 1 alone; 0.011 / 0.015 with step 2 alone (10 %); with both steps 0.022 / 0.017,
0.015 / 0.010, 0.008 / 0.007 and 0.0067 / 0.0060 for judged_tail = 3, 5, 7.5 and 10 %. The cost: at
0.01 x (3.38) (true max |Delta_f| 3.7e-4, ~2.6 times the smallest c s) 84 % of windows are significant,
against 92 % without the two steps (whose false share is 0.106); from 0.02 x (3.38) on, all; the FAULT rate
at the chapter's deposit stays 1.

The window is ``significant`` iff |Delta Psi(v)| > c s(v) at some judged cell, a FAULT iff at some judged cell
also |Delta Psi(v)| >= tau; ``min_detectable`` = min over the judged cells of max(tau, c s(v)) is the smallest
|Delta Psi| this comparison could flag. max |Delta Psi| (``max_abs``, ``exceeds_tau``, the location) stays over
the whole excited range, and ``band`` is the pointwise band.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

import numpy as np
from scipy.signal import lfilter
from scipy.stats import norm

from gt_ident.hammerstein.model import HammersteinModel, IdentificationError
from gt_ident.hammerstein.uncertainty import ParameterCovariance, curve_factor

DEFAULT_TAU = 0.02
DEFAULT_CONFIDENCE = 0.99
FORMAT = "gt_ident.valve_baseline/2"
MAX_BASELINE_BYTES = 16 * 1024 * 1024
MAX_GRID = 20000
#: Draws of the first-order error for the simultaneous band's quantile (fixed seed: a verdict is reproducible);
#: at 99 % the quantile's own sampling error is then ~1 % of c.
SIMULTANEOUS_DRAWS = 4000
#: Share of the new record's measured w that must lie beyond a cell on either side for the cell to be judged
#: (module docstring, step 2).
JUDGED_TAIL = 0.10


def h2_gain(model: HammersteinModel, n_imp: int = 4000) -> float:
    """l2 norm of the impulse response of G(q) = q^{-td} B/A (the H2 norm)."""
    if model.n_a and np.any(np.abs(np.roots(model.A)) >= 1.0):
        raise IdentificationError("plant is unstable: no finite H2 gain")
    imp = np.zeros(n_imp)
    imp[0] = 1.0
    with np.errstate(all="ignore"):
        g = lfilter(model.Bd, model.A, imp)
        val = float(np.sqrt(np.sum(g**2)))
    if not np.isfinite(val) or val == 0.0:
        raise IdentificationError("plant has no finite H2 gain (unstable or zero)")
    return val


def local_psi(delta_v: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Psi per cell of the grid v (3.6.4): the trapezoid (delta_r + delta_{r+1})/2 (v_{r+1} - v_r)
    over the normalised spacing dv = mean(diff(v)); R grid values give R - 1 cell values."""
    d = np.asarray(delta_v, dtype=float)
    v = np.asarray(v, dtype=float)
    dv = np.diff(v)
    return 0.5 * (d[1:] + d[:-1]) * dv / float(np.mean(dv))


def cell_midpoints(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return 0.5 * (v[1:] + v[:-1])


def invert_monotone(f: Callable[[np.ndarray], np.ndarray], w: np.ndarray, lo: float, hi: float,
                    iters: int = 60) -> np.ndarray:
    """u with f(u) = w for an increasing f on [lo, hi] (vectorised bisection); NaN where w is
    outside [f(lo), f(hi)] or f is not increasing there."""
    w = np.asarray(w, dtype=float)
    a, b = np.full(w.shape, float(lo)), np.full(w.shape, float(hi))
    with np.errstate(all="ignore"):
        f_lo, f_hi = float(np.asarray(f(np.array([lo])))[0]), float(np.asarray(f(np.array([hi])))[0])
        if not (np.isfinite(f_lo) and np.isfinite(f_hi) and f_lo < f_hi):
            return np.full(w.shape, np.nan)
        for _ in range(iters):
            m = 0.5 * (a + b)
            below = np.asarray(f(m), dtype=float) < w
            a, b = np.where(below, m, a), np.where(below, b, m)
    u = 0.5 * (a + b)
    u[(w < f_lo) | (w > f_hi) | ~np.isfinite(w)] = np.nan
    return u


def _slope(model: HammersteinModel, v: np.ndarray) -> float:
    x = v - model.basis.w_bar
    s = float(np.dot(model.delta(v), x) / np.dot(x, x))
    if not np.isfinite(s) or abs(s) < 1e-12:
        raise IdentificationError("baseline nonlinearity has no slope")
    return s


def _anchor_slope(model: HammersteinModel) -> float:
    """delta'(w_bar): moving the anchor delta(w_bar) = 0 by dw shifts delta by -delta'(w_bar) dw."""
    return float(model.basis.drho(np.array([model.basis.w_bar]))[0] @ model.mu)


def _baseline_curve(v: np.ndarray) -> Callable[[HammersteinModel], np.ndarray]:
    """[Psi_1 per cell (unit-slope delta), log H2 gain in that convention] of a model."""
    def curve(m: HammersteinModel) -> np.ndarray:
        s = _slope(m, v)
        return np.concatenate([local_psi(m.delta(v) / s, v), [np.log(abs(h2_gain(m) * s))]])
    return curve


@dataclass(frozen=True)
class ValveBaseline:
    """Healthy reference: grid v (R points, flow area) and u = f0^{-1}(v) (valve %, NaN if f0 was
    not given), unit-slope delta_1(v), Psi_1 per cell (R - 1), RBF spacing h, H2 gain of G_1, w_bar,
    tau, sample period dt, and ``psi_factor`` (R x k): rows 0..R-2 and R-1 are the first-order
    sensitivity of [Psi_1, log g_h2] to the baseline fit's parameters times the square root of their
    covariance, so Cov = F F^T (k = 0: the baseline's uncertainty is unknown), and ``factor_dof`` (k): the
    equivalent degrees of freedom of each column's scale (inf: known; the operating-point anchor's is
    estimated, see `simultaneous_z`)."""

    v: np.ndarray
    delta: np.ndarray
    psi: np.ndarray
    h: float
    g_h2: float
    w_bar: float
    tau: float = DEFAULT_TAU
    dt: float = float("nan")      # sample period of the baseline model [s]; models at another dt are not comparable
    u: np.ndarray | None = None
    psi_factor: np.ndarray | None = None
    confidence: float = DEFAULT_CONFIDENCE
    #: the outer-loop condition the healthy record was taken under: "" without an ACTIVE outer loop, else the
    #: fingerprint of its fuel path (`outer_loop.OuterFuelPath.fingerprint`). The plant seen from the valve
    #: differs between conditions (the outer loop's VIGV path also feeds the speed back), so windows are only
    #: compared with a baseline of their own condition.
    outer_loop: str = ""
    #: a reference carried over from another condition (`bridge_baseline`): that condition's key ("" for a
    #: baseline of a healthy record) and the largest |Delta Psi| it carried (0 for a healthy record)
    bridged_from: str = ""
    carried_max: float = 0.0
    #: the factor k that brought the new condition's first model to the old condition's scale (1 for a
    #: baseline of a healthy record; `bridge_baseline`)
    carried_scale: float = 1.0
    factor_dof: np.ndarray | None = None

    def __post_init__(self) -> None:
        R = np.asarray(self.v).size
        if self.u is None:
            object.__setattr__(self, "u", np.full(R, np.nan))
        if self.psi_factor is None:
            object.__setattr__(self, "psi_factor", np.zeros((R, 0)))
        k = self.psi_factor.shape[1]
        dof = np.full(k, np.inf) if self.factor_dof is None else np.asarray(self.factor_dof, dtype=float)
        if dof.shape != (k,) or np.any(np.isnan(dof)) or np.any(dof <= 0):
            raise IdentificationError(f"factor_dof must hold one positive value (or inf) per psi_factor column ({k})")
        object.__setattr__(self, "factor_dof", dof)

    @property
    def has_uncertainty(self) -> bool:
        return bool(self.psi_factor.shape[1] > 0)

    def save(self, path: str | Path) -> Path:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        doc = {
            "format": FORMAT,
            "v": self.v.tolist(), "u": [None if not np.isfinite(x) else float(x) for x in self.u],
            "delta": self.delta.tolist(), "psi": self.psi.tolist(), "psi_factor": self.psi_factor.tolist(),
            "h": self.h, "g_h2": self.g_h2, "w_bar": self.w_bar, "tau": self.tau, "dt": self.dt,
            "confidence": self.confidence, "outer_loop": self.outer_loop,
            "bridged_from": self.bridged_from, "carried_max": self.carried_max,
            "carried_scale": self.carried_scale,
            "factor_dof": [None if not np.isfinite(x) else float(x) for x in self.factor_dof],
        }
        p.write_text(json.dumps(doc))
        return p

    @staticmethod
    def load(path: str | Path) -> "ValveBaseline":
        """Read a baseline file; anything malformed raises IdentificationError (never a partial or
        silently different baseline). Files above 16 MiB are refused unread."""
        doc = _read_doc(Path(path))
        try:
            arr = {k: np.asarray(doc[k], dtype=float) for k in ("v", "delta", "psi")}
            u = np.asarray([np.nan if x is None else x for x in doc["u"]], dtype=float)
            fac = np.asarray(doc["psi_factor"], dtype=float)
            scal = {k: float(doc[k]) for k in ("h", "g_h2", "w_bar", "tau", "dt", "confidence")}
            outer = doc.get("outer_loop", "")
            bridged = doc.get("bridged_from", "")
            carried = float(doc.get("carried_max", 0.0))
            k = float(doc.get("carried_scale", 1.0))
            dof_doc = doc.get("factor_dof")
            dof = None if dof_doc is None else np.asarray([np.inf if x is None else x for x in dof_doc], dtype=float)
        except (KeyError, TypeError, ValueError) as exc:
            raise IdentificationError(f"{path}: corrupt baseline ({exc})") from exc
        if not all(isinstance(x, str) and len(x) <= 64 for x in (outer, bridged)):
            raise IdentificationError(f"{path}: corrupt baseline (outer_loop and bridged_from must be short strings)")
        if not (np.isfinite(carried) and carried >= 0.0 and np.isfinite(k) and k > 0.0):
            raise IdentificationError(f"{path}: corrupt baseline (carried_max must be finite and >= 0, "
                                      "carried_scale finite and > 0)")
        _check_loaded(path, arr, u, fac, scal)
        if fac.ndim == 1:
            fac = fac.reshape(arr["v"].size, 0)
        if dof is not None and (dof.shape != (fac.shape[1],) or not np.all(dof > 0)):
            raise IdentificationError(f"{path}: corrupt baseline (factor_dof must hold one positive value or null per "
                                      "psi_factor column)")
        return ValveBaseline(u=u, psi_factor=fac, outer_loop=outer, bridged_from=bridged, carried_max=carried,
                             carried_scale=k, factor_dof=dof, **scal, **arr)


def _read_doc(p: Path) -> dict:
    try:
        if p.stat().st_size > MAX_BASELINE_BYTES:
            raise IdentificationError(f"{p}: {p.stat().st_size} bytes is not a valve baseline (limit {MAX_BASELINE_BYTES})")
        doc = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise IdentificationError(f"cannot read valve baseline {p}: {exc}") from exc
    if not isinstance(doc, dict):
        raise IdentificationError(f"{p} is not a valve baseline file")
    if doc.get("format") == "gt_ident.valve_baseline/1":
        raise IdentificationError(f"{p}: format 1 (cumulative Psi, no uncertainty) is no longer comparable; "
                                  "rebuild the baseline from a healthy record (make_baseline / set_baseline)")
    if doc.get("format") != FORMAT:
        raise IdentificationError(f"{p} is not a valve baseline file")
    return doc


def _check_loaded(path, arr: dict, u: np.ndarray, fac: np.ndarray, scal: dict) -> None:
    v = arr["v"]
    R = v.size
    ok = (all(a.ndim == 1 for a in arr.values()) and 3 <= R <= MAX_GRID and arr["delta"].size == R
          and arr["psi"].size == R - 1 and u.shape == (R,) and all(np.all(np.isfinite(a)) for a in arr.values())
          and bool(np.all(np.diff(v) > 0)))
    ok = ok and (fac.size == 0 or (fac.ndim == 2 and fac.shape[0] == R and fac.shape[1] <= 1000
                                   and bool(np.all(np.isfinite(fac)))))
    fin = all(np.isfinite(scal[k]) for k in ("h", "g_h2", "w_bar", "tau", "confidence"))
    ok = ok and fin and scal["h"] > 0 and scal["g_h2"] > 0 and scal["tau"] > 0 and 0 < scal["confidence"] < 1
    if not ok:
        raise IdentificationError(f"{path}: corrupt baseline arrays or values")


@dataclass(frozen=True)
class ValveHealth:
    """Result of a comparison, per cell of the (continued) baseline grid the new record excited:
    ``v`` cell midpoints (flow area) and ``u`` = f0^{-1}(v) (valve %, NaN if unknown), Delta Psi,
    Psi_2, the pointwise band half-width ``band`` (= z s(v) at ``confidence``, for the figures) and its standard
    deviation ``std``; ``max_abs`` = max |Delta Psi| at ``argmax_v`` / ``argmax_u`` (over every cell);
    ``exceeds_tau`` (max_abs >= tau), ``judged`` (bool per cell: where the verdict is taken, at least
    ``judged_tail`` of the new record's w on either side), ``significant`` (Delta Psi outside the simultaneous
    band ``z_simultaneous`` * std at some judged cell), ``contaminated`` = the FAULT verdict (some judged v with
    both), ``min_detectable`` = min over the judged v of max(tau, z_simultaneous * std(v)) (NaN if no cell is
    judged), ``band_complete`` (False if one of the two models had no covariance: the band is then too narrow),
    the operating-point shift ``shift_w`` = w_bar_2 - w_bar_1 (flow area) and ``shift_u`` (valve %,
    NaN without the baseline's u axis), and ``extended_cells``, how many cells lie past the
    baseline's range (healthy reference continued there, see the module docstring)."""

    v: np.ndarray
    delta_psi: np.ndarray
    psi: np.ndarray
    max_abs: float
    argmax_v: float
    tau: float
    contaminated: bool
    u: np.ndarray
    band: np.ndarray
    std: np.ndarray
    confidence: float
    argmax_u: float
    exceeds_tau: bool
    significant: bool
    min_detectable: float
    band_complete: bool
    shift_w: float = float("nan")
    shift_u: float = float("nan")
    extended_cells: int = 0
    z_simultaneous: float = float("nan")
    std_reference: np.ndarray | None = None   # the part of ``std`` from the reference (common to every window
                                              # compared with it); None if not known
    judged: np.ndarray | None = None          # None: every cell (a result restored without it)
    judged_tail: float = float("nan")

    @property
    def judged_range_u(self) -> tuple[float, float]:
        """Valve positions [%] of the first and last judged cell (NaN if unknown or none judged)."""
        j = np.ones(self.v.size, dtype=bool) if self.judged is None else np.asarray(self.judged, dtype=bool)
        if not np.any(j):
            return float("nan"), float("nan")
        idx = np.flatnonzero(j)
        return float(self.u[idx[0]]), float(self.u[idx[-1]])


def make_baseline(model: HammersteinModel, R: int = 200, tau: float = DEFAULT_TAU, *,
                  covariance: ParameterCovariance | None = None, f0: Callable | None = None,
                  u_range: tuple[float, float] = (0.0, 100.0), confidence: float = DEFAULT_CONFIDENCE,
                  outer_loop: str = "") -> ValveBaseline:
    """Baseline from a healthy model (delta normalised to unit slope on its excited range), with
    the fit's parameter ``covariance`` (HammersteinFit.covariance; needed for the band) and the
    nominal valve map ``f0`` (KnownLoop.f0; for the valve-position axis u, inverted on ``u_range``)."""
    return _guarded(_make_baseline, model, R, tau, covariance, f0, u_range, confidence, outer_loop)


def _guarded(fn: Callable, *args, **kw):
    """Run ``fn`` with numerical failures (overflow on extreme models, singular or non-finite
    matrices) turned into IdentificationError, and refuse non-finite results."""
    try:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            out = fn(*args, **kw)
    except IdentificationError:
        raise
    except (ArithmeticError, np.linalg.LinAlgError, ValueError) as exc:
        raise IdentificationError(f"numerical failure ({type(exc).__name__}: {exc})") from exc
    arrays = [out.delta, out.psi, out.psi_factor] if isinstance(out, ValveBaseline) else [out.delta_psi, out.std]
    if not all(np.all(np.isfinite(a)) for a in arrays):
        raise IdentificationError("the model's delta or gain is not finite on the grid (degenerate model)")
    return out


def _make_baseline(model: HammersteinModel, R, tau, covariance, f0, u_range, confidence,
                   outer_loop: str = "") -> ValveBaseline:
    if not isinstance(R, (int, np.integer)) or R <= model.basis.M or R > MAX_GRID:
        raise IdentificationError(f"the evaluation grid needs M < R <= {MAX_GRID} points, got {R!r}")
    if not (np.isfinite(tau) and tau > 0 and 0 < confidence < 1):
        raise IdentificationError("tau must be positive and confidence in (0, 1)")
    lo, hi = model.w_excited
    v = np.linspace(lo, hi, int(R))
    s = _slope(model, v)
    d = model.delta(v) / s
    fac = dof = None
    if covariance is not None:
        anchor = np.concatenate([np.full(v.size - 1, -_anchor_slope(model) / s), [0.0]]) * covariance.w_bar_std
        fac = np.column_stack([curve_factor(_baseline_curve(v), model, covariance), anchor])
        dof = np.concatenate([np.full(fac.shape[1] - 1, np.inf), [covariance.w_bar_dof]])
    u = invert_monotone(f0, v, *u_range) if f0 is not None else None
    return ValveBaseline(v=v, delta=d, psi=local_psi(d, v), h=model.basis.spacing, g_h2=h2_gain(model) * s,
                         w_bar=model.basis.w_bar, tau=float(tau), dt=float(model.dt), u=u, psi_factor=fac,
                         confidence=float(confidence), outer_loop=str(outer_loop), factor_dof=dof)


def bridge_baseline(model: HammersteinModel, previous: ValveHealth, R: int = 200, tau: float = DEFAULT_TAU, *,
                    covariance: ParameterCovariance, f0: Callable | None = None,
                    u_range: tuple[float, float] = (0.0, 100.0), confidence: float = DEFAULT_CONFIDENCE,
                    outer_loop: str = "", bridged_from: str = "") -> ValveBaseline:
    """The reference of a new operating condition, carried over from the old one by chained differences.

    Delta Psi (3.6.4) compares windows taken under the same condition (the outer loop's design changes the
    plant seen from the valve). When the condition changes (gt_control redesigns on a refitted plant), the
    valve itself has not changed between two neighbouring windows: with ``previous`` the comparison of the
    last window of the old condition with its reference (Delta Psi_prev, its std s_prev) and ``model`` the
    first trusted model of the new condition (Psi_first), the new reference is

        Psi_ref = Psi_first - Delta Psi_prev      (so this window's Delta Psi is Delta Psi_prev again)

    and every later window of the new condition gets Delta Psi = Psi_2 - Psi_first + Delta Psi_prev: the
    distortion accumulated since the healthy record is kept across any number of condition changes, never
    reset (a contamination that grew under the old condition is still seen). Delta Psi_prev and s_prev are
    interpolated onto the new grid's cells (held at the ends of the previous range); s_prev joins the band
    as independent per-cell uncertainty, so every bridge widens the band by the uncertainty it carries.

    Psi_first is in the old condition's scale, not in the unit slope of its own delta: over a valve that is
    already fouled that slope is not the healthy one, and every later growth of the deposit would be read
    times 1/slope. The valve is the same in both windows, so Psi_prev (the previous window's Psi_2, in the old
    scale) = k Psi_first,unit + b on the overlap (b: the two anchors); k is fitted by least squares
    (``carried_scale``), and its uncertainty (the new fit's parameters, and the previous window's band by the
    triangle inequality) joins the band as one more factor column.
    IdentificationError if the two ranges do not overlap, share too few cells to fit k, k is not positive, the
    previous comparison has no Psi_2, or a covariance is missing."""
    return _guarded(_bridge, model, previous, R, tau, covariance, f0, u_range, confidence, outer_loop, bridged_from)


def _bridge(model, previous, R, tau, covariance, f0, u_range, confidence, outer_loop, bridged_from) -> ValveBaseline:
    if covariance is None or not previous.band_complete:
        raise IdentificationError("a bridged reference needs the new fit's covariance and a complete band of the "
                                  "previous comparison")
    if not np.all(np.isfinite(np.asarray(previous.psi, dtype=float))):
        raise IdentificationError("the previous comparison has no Psi_2 (a window restored without it): its scale "
                                  "cannot be carried over")
    unit = _make_baseline(model, R, tau, covariance, f0, u_range, confidence, outer_loop)
    mid = cell_midpoints(unit.v)
    pv = np.asarray(previous.v, dtype=float)
    overlap = (mid >= pv[0]) & (mid <= pv[-1])
    if not np.any(overlap):
        raise IdentificationError(f"the new condition's range w = [{unit.v[0]:.4f}, {unit.v[-1]:.4f}] does not overlap "
                                  f"the previous window's [{pv[0]:.4f}, {pv[-1]:.4f}]: nothing to carry over")
    scale = _old_scale(unit, previous, mid, overlap)
    base = _rescaled(model, unit, scale, covariance)
    carried = np.interp(mid, pv, previous.delta_psi)
    s_prev = np.interp(mid, pv, previous.std)
    extra = np.vstack([np.diag(s_prev), np.zeros((1, s_prev.size))])
    return replace(base, psi=base.psi - carried, psi_factor=np.hstack([base.psi_factor, extra]),
                   factor_dof=np.concatenate([base.factor_dof, np.full(extra.shape[1], np.inf)]),
                   bridged_from=str(bridged_from), carried_max=float(np.max(np.abs(carried))),
                   carried_scale=scale.k)


@dataclass(frozen=True)
class _OldScale:
    """The factor k with Psi_prev = k Psi_first + b on the overlap (the unit-slope Psi_first brought to the old
    condition's scale; b absorbs the two windows' anchors delta(w_bar) = 0), and how k is computed from a
    model's unit-slope Psi (for its sensitivity to the new fit's parameters)."""

    k: float
    k_std: float          # from the previous window's Psi_2 (its band, any correlation between cells)
    of: Callable[[np.ndarray], float]


def _old_scale(unit: ValveBaseline, previous: ValveHealth, mid: np.ndarray, overlap: np.ndarray) -> _OldScale:
    """Fit the old condition's scale on the overlap. The valve is the same in the last window of the old
    condition and the first of the new one, so their delta differ by the gain split and the anchor only:
    Psi_prev = k Psi_first + b, fitted by least squares. The previous window's std (of its Delta Psi, which
    bounds that of its Psi_2) enters k by the triangle inequality, valid whatever the cells' correlation."""
    pv = np.asarray(previous.v, dtype=float)
    psi_prev = np.interp(mid[overlap], pv, np.asarray(previous.psi, dtype=float))
    s_prev = np.interp(mid[overlap], pv, np.asarray(previous.std, dtype=float))

    def pinv_row(psi_unit: np.ndarray) -> np.ndarray:
        X = np.column_stack([psi_unit[overlap], np.ones(int(overlap.sum()))])
        if overlap.sum() < 3 or np.linalg.cond(X) > 1e8:
            raise IdentificationError(f"the two windows share {int(overlap.sum())} cell(s) over which delta hardly "
                                      "varies: the old condition's scale cannot be fitted")
        return np.linalg.pinv(X)[0]

    row = pinv_row(unit.psi)
    k = float(row @ psi_prev)
    if not (np.isfinite(k) and k > 0.0):
        raise IdentificationError(f"the first window of the new condition does not match the previous one's delta "
                                  f"(fitted scale {k:.3g}): not the same valve")
    return _OldScale(k=k, k_std=float(np.sum(np.abs(row) * s_prev)), of=lambda psi: float(pinv_row(psi) @ psi_prev))


def _rescaled(model: HammersteinModel, unit: ValveBaseline, scale: _OldScale,
              covariance: ParameterCovariance) -> ValveBaseline:
    """``unit`` (the unit-slope reference of the new condition's first model) in the old condition's scale:
    delta and Psi times k, the H2 gain over k, and the uncertainty of k (from the new fit's parameters and from
    the previous window) in the factor."""
    v, k = unit.v, scale.k
    unit_curve = _baseline_curve(v)

    def curve(m: HammersteinModel) -> np.ndarray:
        c = unit_curve(m)
        km = scale.of(c[:-1])
        return np.concatenate([km * c[:-1], [c[-1] - np.log(km)]])

    anchor = np.concatenate([unit.psi_factor[:-1, -1] * k, [0.0]])
    k_col = np.concatenate([unit.psi, [-1.0 / k]]) * scale.k_std
    fac = np.column_stack([curve_factor(curve, model, covariance), anchor, k_col])
    dof = np.concatenate([np.full(fac.shape[1] - 2, np.inf), [unit.factor_dof[-1], np.inf]])
    return replace(unit, delta=unit.delta * k, psi=unit.psi * k, g_h2=unit.g_h2 / k, psi_factor=fac, factor_dof=dof)


def scaled_delta(model: HammersteinModel, baseline: ValveBaseline, v: np.ndarray) -> np.ndarray:
    """delta of ``model`` on v, in the baseline's gain (equal H2 norm of G)."""
    return model.delta(v) * (h2_gain(model) / baseline.g_h2)


#: How far (in baseline spans, each side) the healthy reference is continued past the baseline's range.
DEFAULT_MAX_EXTENSION = 2.0


def _check_dt(model: HammersteinModel, baseline: ValveBaseline) -> None:
    if np.isfinite(baseline.dt) and abs(baseline.dt - model.dt) > 1e-9 * baseline.dt:
        raise IdentificationError(f"model sampled at {model.dt} s, baseline at {baseline.dt} s: not comparable")


def _evaluation_grid(model: HammersteinModel, baseline: ValveBaseline, max_extension: float) -> tuple[np.ndarray, np.ndarray]:
    """Points of the baseline grid inside the new model's excited range, continued at the grid's
    spacing past either end of the baseline's range (at most ``max_extension`` baseline spans), and
    their index k on the baseline grid (k < 0 or k >= R: continued points)."""
    v = baseline.v
    R = v.size
    span = float(v[-1] - v[0])
    dv = span / (R - 1)
    lo, hi = (float(x) for x in model.w_excited)
    beyond = max(float(v[0]) - lo, hi - float(v[-1]), 0.0)
    if not (np.isfinite(lo) and np.isfinite(hi)) or beyond > max_extension * span:
        shift = model.basis.w_bar - baseline.w_bar
        raise IdentificationError(
            f"excited range of the new data w = [{lo:.4f}, {hi:.4f}] reaches {beyond / span:.1f} baseline spans past the "
            f"baseline's [{v[0]:.4f}, {v[-1]:.4f}] (limit {max_extension:g}): the operating point moved by {shift:+.4f} in "
            "f0(u) (at the same load a fouled valve needs more command; otherwise the load differs: use a baseline of "
            "this load)")
    k_in = np.flatnonzero((v >= lo) & (v <= hi))
    j1 = max(1, int(np.ceil((v[0] - hi) / dv)))
    k_lo = -np.arange(int(np.floor((v[0] - lo) / dv)), j1 - 1, -1) if lo < v[0] else np.zeros(0, dtype=int)
    j0 = max(1, int(np.ceil((lo - v[-1]) / dv)))
    k_hi = R - 1 + np.arange(j0, int(np.floor((hi - v[-1]) / dv)) + 1) if hi > v[-1] else np.zeros(0, dtype=int)
    k = np.concatenate([k_lo, k_in, k_hi]).astype(int)
    if k.size < 2:
        raise IdentificationError(f"excited range of the new data w = [{lo:.4f}, {hi:.4f}] spans less than one cell "
                                  "of the baseline grid")
    ve = v[0] + k * dv
    inside = (k >= 0) & (k < R)
    ve[inside] = v[k[inside]]
    return ve, k


def _continuation(baseline: ValveBaseline, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Healthy reference Psi_1 and its uncertainty factor on the cells between the points k.

    Inside the baseline's range: its Psi_1 and psi_factor rows. Past either end, the baseline is
    continued from its end cell by the least-squares quadratic q of Psi_1 over its cells,
    Psi_1(c) = Psi_1(end) + q(c) - q(end): the healthy delta keeps the slope and curvature of the
    turbine the baseline saw (a healthy valve's delta is the turbine's mild nonlinearity in flow
    units, unit mean slope). Linear in Psi_1, so its factor is the same map applied to psi_factor."""
    R = baseline.v.size
    mid = cell_midpoints(baseline.v)
    dv = float(baseline.v[-1] - baseline.v[0]) / (R - 1)
    cells = k[:-1]  # cell of point k spans k..k+1
    x = (mid - mid.mean()) / dv
    X = np.column_stack([np.ones_like(x), x, x * x])
    P = np.linalg.pinv(X)  # 3 x: quadratic coefficients from Psi_1
    W = np.zeros((cells.size, R - 1))  # Psi_1 on the cells = W @ baseline Psi_1 (cells) ...
    for i, c in enumerate(cells):
        if 0 <= c <= R - 2:
            W[i, c] = 1.0
            continue
        e = 0 if c < 0 else R - 2
        xc = (mid[e] - mid.mean()) / dv + (c - e)
        xe = x[e]
        W[i] = P.T @ (np.array([0.0, xc - xe, xc * xc - xe * xe]))
        W[i, e] += 1.0
    f1 = baseline.psi_factor
    return W @ baseline.psi, np.vstack([W @ f1[:-1], f1[-1:]])


def _u_axis(ve: np.ndarray, k: np.ndarray, baseline: ValveBaseline, f0: Callable | None,
            u_range: tuple[float, float]) -> np.ndarray:
    """f0^{-1} at the points: the baseline's u where it has them, f0 inverted elsewhere (NaN without f0)."""
    R = baseline.v.size
    inside = (k >= 0) & (k < R)
    u = np.full(ve.size, np.nan)
    u[inside] = baseline.u[k[inside]]
    if np.any(~inside) and f0 is not None:
        u[~inside] = invert_monotone(f0, ve[~inside], *u_range)
    return u


def _shift_u(model: HammersteinModel, baseline: ValveBaseline) -> float:
    """Operating-point shift in valve position: u_bar of the new model minus f0^{-1}(w_bar) of the baseline."""
    ok = np.isfinite(baseline.u)
    if ok.sum() < 2:
        return float("nan")
    return float(model.u_bar - np.interp(baseline.w_bar, baseline.v[ok], baseline.u[ok]))


def compare(model: HammersteinModel, baseline: ValveBaseline, tau: float | None = None,
            max_extension: float = DEFAULT_MAX_EXTENSION, *, covariance: ParameterCovariance | None = None,
            confidence: float | None = None, f0: Callable | None = None,
            u_range: tuple[float, float] = (0.0, 100.0), judged_tail: float = JUDGED_TAIL) -> ValveHealth:
    """Delta Psi = Psi_2 - Psi_1 per cell over the new model's excited range on the baseline's grid,
    its band from both covariances (``covariance`` = HammersteinFit.covariance of ``model``) and
    the verdict over the cells with at least ``judged_tail`` of the new record's w on either side (module
    docstring). Where the new data excite flow areas the baseline did not (a
    fouled valve at the same load needs more command, so its operating point moves), the healthy
    reference is continued past the baseline's range (see :func:`_continuation`; at most
    ``max_extension`` baseline spans, ``f0`` = KnownLoop.f0 gives those cells their valve position)
    and the shift is reported. Raises IdentificationError if the sample periods differ or the new
    range reaches farther than that."""
    return _guarded(_compare, model, baseline, tau, max_extension, covariance, confidence, f0, u_range, judged_tail)


def _compare(model, baseline, tau, max_extension, covariance, confidence, f0, u_range, judged_tail) -> ValveHealth:
    tau = baseline.tau if tau is None else float(tau)
    conf = baseline.confidence if confidence is None else float(confidence)
    if not (np.isfinite(tau) and tau > 0 and 0 < conf < 1):
        raise IdentificationError("tau must be positive and confidence in (0, 1)")
    if not (isinstance(max_extension, (int, float)) and np.isfinite(max_extension) and max_extension >= 0):
        raise IdentificationError("max_extension must be a non-negative number of baseline spans")
    if not (isinstance(judged_tail, (int, float)) and 0.0 <= judged_tail < 0.5):
        raise IdentificationError("judged_tail must be a share of the data in [0, 0.5)")
    _check_dt(model, baseline)
    v, k = _evaluation_grid(model, baseline, float(max_extension))
    psi1, f1 = _continuation(baseline, k)
    unscaled = _new_curve(v)
    psi2 = unscaled(model) / baseline.g_h2
    dpsi = psi2 - psi1
    parts, dofs = [np.zeros((dpsi.size, 0))], [np.zeros(0)]
    if covariance is not None:
        parts.append(curve_factor(unscaled, model, covariance) / baseline.g_h2)
        dofs.append(np.full(parts[-1].shape[1], np.inf))
        anchor = -_anchor_slope(model) * h2_gain(model) / baseline.g_h2 * covariance.w_bar_std
        parts.append(np.broadcast_to(np.asarray(anchor, dtype=float), dpsi.shape)[:, None])
        dofs.append(np.array([covariance.w_bar_dof], dtype=float))
    ref = np.zeros((dpsi.size, 0))
    if baseline.has_uncertainty:
        ref = -psi2[:, None] * f1[-1][None, :] - f1[:-1]
        parts.append(ref)
        dofs.append(baseline.factor_dof)
    factor, dof = np.hstack(parts), np.concatenate(dofs)
    std = np.sqrt(np.sum(factor**2, axis=1))
    band = float(norm.ppf(0.5 + 0.5 * conf)) * std
    judged = judged_cells(model, cell_midpoints(v), float(judged_tail))
    c_sim = simultaneous_z(factor[judged], conf, dof=dof)
    u_mid = cell_midpoints(_u_axis(v, k, baseline, f0, u_range))
    R = baseline.v.size
    n_ext = int(np.sum((k[:-1] < 0) | (k[:-1] >= R - 1)))
    shift = (float(model.basis.w_bar - baseline.w_bar), _shift_u(model, baseline), n_ext)
    h = _verdict(v, u_mid, dpsi, psi2, band, std, tau, conf, covariance is not None and baseline.has_uncertainty,
                 shift, c_sim, judged)
    return replace(h, std_reference=np.sqrt(np.sum(ref**2, axis=1)), judged_tail=float(judged_tail))


def judged_cells(model: HammersteinModel, mid: np.ndarray, tail: float = JUDGED_TAIL) -> np.ndarray:
    """The cells (midpoints ``mid``, flow area) the verdict judges: at least ``tail`` of the model's
    identification data (its measured w, HammersteinModel.w_cdf) below and above (module docstring, step 2).
    Every cell for a model without ``w_quantiles`` or ``tail`` = 0."""
    mid = np.asarray(mid, dtype=float)
    cdf = model.w_cdf(mid)
    if cdf is None or tail <= 0.0:
        return np.ones(mid.size, dtype=bool)
    return (cdf >= tail) & (cdf <= 1.0 - tail)


def simultaneous_z(factor: np.ndarray, confidence: float, draws: int = SIMULTANEOUS_DRAWS, seed: int = 0,
                   dof: np.ndarray | None = None) -> float:
    """The ``confidence`` quantile of max_i |(F xi)_i| / s_i, xi ~ N(0, I), s_i = ||F_i||: the half-width, in
    standard deviations, of a band that the error e = F xi leaves nowhere with probability ``confidence``.
    Between the pointwise z (cells fully correlated) and the Bonferroni bound (independent cells).

    ``dof`` (one per column of F; inf: known) marks columns whose scale is itself estimated, with that many
    equivalent degrees of freedom nu_j (the estimate ~ F_j chi2_nu / nu). Each draw then divides the error by
    the s_i its own estimate would have given, s_i*^2 = s_i^2 + sum_j (r_j - 1) F_ij^2 with r_j ~ chi2_nu_j /
    nu_j (a parametric bootstrap of the studentised error): for one column alone the band is Student t_nu's,
    for cells each with its own estimated column it is t_nu's with the independent cells' quantile. Cells
    with s_i = 0 do not count; without any uncertainty (or no cells) it is the pointwise z."""
    z = float(norm.ppf(0.5 + 0.5 * confidence))
    F = np.asarray(factor, dtype=float)
    if F.ndim != 2 or F.shape[0] == 0 or F.shape[1] == 0:
        return z
    s = np.sqrt(np.sum(F**2, axis=1))
    keep = s > 0
    if not np.any(keep):
        return z
    G = F[keep] / s[keep, None]
    rng = np.random.default_rng(seed)
    e = rng.standard_normal((draws, G.shape[1])) @ G.T
    if dof is not None:
        nu = np.asarray(dof, dtype=float)
        if nu.shape != (G.shape[1],) or np.any(np.isnan(nu)) or np.any(nu <= 0):
            raise IdentificationError(f"dof must hold one positive value (or inf) per factor column ({G.shape[1]})")
        est = np.flatnonzero(np.isfinite(nu))
        if est.size:
            r = rng.chisquare(nu[est], (draws, est.size)) / nu[est] - 1.0
            den = r @ (G[:, est] ** 2).T
            den += 1.0
            np.sqrt(den, out=den)
            np.divide(e, den, out=e)
    np.abs(e, out=e)
    return max(z, float(np.quantile(np.max(e, axis=1), confidence)))


def _new_curve(v: np.ndarray) -> Callable[[HammersteinModel], np.ndarray]:
    """Psi per cell of a model's delta, scaled by its H2 gain (divide by the baseline's g_h2)."""
    return lambda m: local_psi(m.delta(v) * h2_gain(m), v)


def _verdict(v, u_mid, dpsi, psi2, band, std, tau, conf, complete, shift, c_sim, judged) -> ValveHealth:
    a = np.abs(dpsi)
    i = int(np.argmax(a))
    sim_band = c_sim * std
    outside = judged & (a > sim_band)
    hit = (a >= tau) & outside
    detectable = float(np.min(np.maximum(tau, sim_band[judged]))) if np.any(judged) else float("nan")
    return ValveHealth(v=cell_midpoints(v), delta_psi=dpsi, psi=psi2, max_abs=float(a[i]),
                       argmax_v=float(cell_midpoints(v)[i]), tau=tau, contaminated=bool(np.any(hit)),
                       u=u_mid, band=band, std=std, confidence=conf, argmax_u=float(u_mid[i]),
                       exceeds_tau=bool(a[i] >= tau), significant=bool(np.any(outside)),
                       min_detectable=detectable, band_complete=bool(complete),
                       shift_w=shift[0], shift_u=shift[1], extended_cells=shift[2], z_simultaneous=float(c_sim),
                       judged=judged)
