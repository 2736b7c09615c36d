"""Generalized plant of the closed-loop turbine (dissertation chapter 5.2).

The closed loop of the turbine P and its existing decentralised controller C(z) is described, around
the operating point l characterised by the load fraction Omega_bar (5.1), by

    [z - z_bar; y - y_bar] = W_O G_l(z) W_I [w - w_bar; u - u_bar]                      (5.2)

with block-diagonal static scalings W_I = diag(W_w, W_u) (5.3), W_O = diag(W_z, W_y) (5.4) and the
scaled signals (5.5)

    w_g = W_w (w - w_bar),  u_g = W_u (u - u_bar),  y_g = W_y^-1 (y - y_bar),  z_g = W_z^-1 (z - z_bar).

Here (5.30): w = Omega_d (load disturbance, MW), u = additive excitation / outer-loop command on the
two controller outputs (fuel % span, VIGV deg), z = [speed error, T5 error] = [speed_ref - N_GP,
T5_ref - T5], y = [N_GP, T5, P2].  eta = [w_g; u_g], nu = [z_g; y_g] (5.9).

All arrays are time-major: shape (N, channels).  Weights are stored as positive diagonals.

Scaling rule used here (the dissertation does not give a formula; "memoryless static functions of
the load fraction", see (5.3)-(5.5)):
  1. per unit at the operating point (known before identification): W_w = 1/Omega_max (w_g is the load
     disturbance in fraction of maximum power), W_u = 1/u_c_bar, the steady controller outputs (u_g is
     the excitation relative to the operating value, as the 5 % excitation of 5.4 is defined),
     W_z = references (speed_ref, T5_ref), W_y = y_bar;
  2. an output-gain normalisation g(Omega_bar) absorbed into W_O (the analogue of (5.29) absorbing
     sigma into Pi_O): each scaled output row of G_l gets unit peak gain from the load disturbance w
     (see normalise_output_gains).  `ScalingSchedule`
     interpolates the resulting weights and means linearly in Omega_bar, so they are static functions
     of the load fraction usable between identified points.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Sequence

import control
import numpy as np
from gt_ident.cobra.errors import GeneralizedPlantError

Array = np.ndarray

Z_NAMES = ("z1_speed_error", "z2_t5_error")
Y_NAMES = ("y1_n_gp", "y2_t5", "y3_p2")
W_NAMES = ("w_omega_d",)
U_NAMES = ("u1_fuel", "u2_vigv")


@dataclass(frozen=True)
class Partition:
    """Signal partition of the pencil (5.7): inputs [w; u], outputs [z; y]."""

    n_w: int = 1
    n_u: int = 2
    n_z: int = 2
    n_y: int = 3

    def __post_init__(self) -> None:
        for name in ("n_w", "n_u", "n_z", "n_y"):
            if int(getattr(self, name)) < 1:
                raise GeneralizedPlantError(f"partition {name} must be >= 1")

    @property
    def n_eta(self) -> int:
        return self.n_w + self.n_u

    @property
    def n_nu(self) -> int:
        return self.n_z + self.n_y

    @property
    def w(self) -> slice:
        return slice(0, self.n_w)

    @property
    def u(self) -> slice:
        return slice(self.n_w, self.n_eta)

    @property
    def z(self) -> slice:
        return slice(0, self.n_z)

    @property
    def y(self) -> slice:
        return slice(self.n_z, self.n_nu)


@dataclass(frozen=True)
class AffineMap:
    """x -> matrix @ x + offset, applied to time-major arrays (..., n_in) (the maps of (5.8))."""

    matrix: Array
    offset: Array

    def __call__(self, x: Array) -> Array:
        x = np.asarray(x, dtype=float)
        return x @ self.matrix.T + self.offset

    def inverse(self) -> "AffineMap":
        inv = np.linalg.inv(self.matrix)
        return AffineMap(inv, -inv @ self.offset)


def _pos_vec(v: Any, n: int, name: str) -> Array:
    a = np.atleast_1d(np.asarray(v, dtype=float)).ravel()
    if a.size != n:
        raise GeneralizedPlantError(f"{name} must have {n} entries, got {a.size}")
    if not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise GeneralizedPlantError(f"{name} must be finite and > 0, got {a}")
    return a


def _vec(v: Any, n: int, name: str) -> Array:
    a = np.atleast_1d(np.asarray(v, dtype=float)).ravel()
    if a.size != n or not np.all(np.isfinite(a)):
        raise GeneralizedPlantError(f"{name} must be {n} finite values, got {a}")
    return a


@dataclass(frozen=True)
class OperatingPointScaling:
    """Means and static scalings (5.3)-(5.5) at one load fraction Omega_bar."""

    omega_bar: float
    w_bar: Array
    u_bar: Array
    z_bar: Array
    y_bar: Array
    W_w: Array
    W_u: Array
    W_z: Array
    W_y: Array
    partition: Partition = field(default_factory=Partition)

    def __post_init__(self) -> None:
        p = self.partition
        if not (np.isfinite(self.omega_bar) and 0.0 < self.omega_bar <= 1.5):
            raise GeneralizedPlantError(f"omega_bar must be a load fraction, got {self.omega_bar}")
        object.__setattr__(self, "omega_bar", float(self.omega_bar))
        for name, n in (("w_bar", p.n_w), ("u_bar", p.n_u), ("z_bar", p.n_z), ("y_bar", p.n_y)):
            object.__setattr__(self, name, _vec(getattr(self, name), n, name))
        for name, n in (("W_w", p.n_w), ("W_u", p.n_u), ("W_z", p.n_z), ("W_y", p.n_y)):
            object.__setattr__(self, name, _pos_vec(getattr(self, name), n, name))

    # ---- matrices of (5.3), (5.4)
    @property
    def W_I(self) -> Array:
        return np.diag(np.concatenate([self.W_w, self.W_u]))

    @property
    def W_O(self) -> Array:
        return np.diag(np.concatenate([self.W_z, self.W_y]))

    @property
    def eta_bar(self) -> Array:
        return np.concatenate([self.w_bar, self.u_bar])

    @property
    def nu_bar(self) -> Array:
        return np.concatenate([self.z_bar, self.y_bar])

    # ---- maps (5.5), (5.8)
    def pi_input(self) -> AffineMap:
        """Pi_I: physical [w; u] -> scaled eta = W_I ([w; u] - [w_bar; u_bar])  (5.5), (5.8)."""
        return AffineMap(self.W_I, -self.W_I @ self.eta_bar)

    def pi_output(self) -> AffineMap:
        """Pi_O: scaled nu = [z_g; y_g] -> physical [z; y] = nu_bar + W_O nu  (5.2), (5.8)."""
        return AffineMap(self.W_O, self.nu_bar.copy())

    def pi_u(self) -> AffineMap:
        """Scaled outer-loop command u_g -> physical additive command u = u_bar + W_u^-1 u_g."""
        return AffineMap(np.diag(1.0 / self.W_u), self.u_bar.copy())

    def pi_y(self) -> AffineMap:
        """Physical measurement y -> scaled y_g = W_y^-1 (y - y_bar), the controller input."""
        return AffineMap(np.diag(1.0 / self.W_y), -self.y_bar / self.W_y)

    def scale_eta(self, eta_phys: Array) -> Array:
        return self.pi_input()(eta_phys)

    def scale_nu(self, nu_phys: Array) -> Array:
        return self.pi_output().inverse()(nu_phys)

    def with_output_gain(self, gain: Array) -> "OperatingPointScaling":
        """W_O -> W_O diag(gain): the scaled outputs are divided by `gain`."""
        p = self.partition
        g = _pos_vec(gain, p.n_nu, "gain")
        return replace(self, W_z=self.W_z * g[p.z], W_y=self.W_y * g[p.y])


def per_unit_scaling(
    omega_bar: float,
    eta_phys: Array,
    nu_phys: Array,
    u_operating: Array,
    z_reference: Array,
    omega_max: float,
    partition: Partition = Partition(),
) -> OperatingPointScaling:
    """Operating-point scaling, step 1 of the module docstring.

    Means (w_bar, u_bar, z_bar, y_bar) are the sample means of the identification data (the expected
    values of (5.2)); W_w = 1/omega_max, W_u = 1/|u_operating| (steady controller outputs), W_z = |z_reference|
    (speed and T5 references), W_y = |y_bar|.
    """
    eta_phys, nu_phys = _check_signals(eta_phys, nu_phys, partition)
    eta_bar = eta_phys.mean(axis=0)
    nu_bar = nu_phys.mean(axis=0)
    p = partition
    return OperatingPointScaling(
        omega_bar=omega_bar,
        w_bar=eta_bar[p.w], u_bar=eta_bar[p.u], z_bar=nu_bar[p.z], y_bar=nu_bar[p.y],
        W_w=np.full(p.n_w, 1.0 / _pos_vec(omega_max, 1, "omega_max")[0]),
        W_u=1.0 / _pos_vec(np.abs(_vec(u_operating, p.n_u, "u_operating")), p.n_u, "|u_operating|"),
        W_z=np.abs(_vec(z_reference, p.n_z, "z_reference")),
        W_y=np.abs(nu_bar[p.y]),
        partition=p,
    )


def unit_scaling(omega_bar: float, eta_phys: Array, nu_phys: Array,
                 partition: Partition = Partition()) -> OperatingPointScaling:
    """Means removed, all weights 1 (no scaling): the baseline that the scaling is compared with."""
    eta_phys, nu_phys = _check_signals(eta_phys, nu_phys, partition)
    eta_bar, nu_bar = eta_phys.mean(axis=0), nu_phys.mean(axis=0)
    p = partition
    return OperatingPointScaling(
        omega_bar, eta_bar[p.w], eta_bar[p.u], nu_bar[p.z], nu_bar[p.y],
        np.ones(p.n_w), np.ones(p.n_u), np.ones(p.n_z), np.ones(p.n_y), p)


def _check_signals(eta: Array, nu: Array, partition: Partition) -> tuple[Array, Array]:
    eta = np.asarray(eta, dtype=float)
    nu = np.asarray(nu, dtype=float)
    if eta.ndim != 2 or nu.ndim != 2 or eta.shape[0] != nu.shape[0]:
        raise GeneralizedPlantError(f"eta, nu must be (N, n) with equal N, got {eta.shape}, {nu.shape}")
    if eta.shape[1] != partition.n_eta or nu.shape[1] != partition.n_nu:
        raise GeneralizedPlantError(
            f"eta needs {partition.n_eta} and nu {partition.n_nu} columns, got {eta.shape}, {nu.shape}")
    if not (np.all(np.isfinite(eta)) and np.all(np.isfinite(nu))):
        raise GeneralizedPlantError("eta / nu contain NaN or Inf")
    return eta, nu


@dataclass(frozen=True)
class PhysicalSignals:
    """Unscaled generalized-plant signals (5.30) and the operating values needed for the scaling."""

    eta: Array            # (N, 3): [Omega_d (MW), u_e1 (% span), u_e2 (deg)]
    nu: Array             # (N, 5): [speed_ref - N_GP (%), T5_ref - T5 (K), N_GP (%), T5 (K), P2 (kPa)]
    u_operating: Array    # (2,): mean fuel demand (% span), mean VIGV command (deg)
    z_reference: Array    # (2,): mean speed_ref (%), mean T5_ref (K)
    omega_max: float      # MW, mean(load_power) / mean(load_fraction)
    omega_bar: float      # mean load fraction
    dt: float


def signals_from_record(record: Any, start: int = 0, stop: int | None = None) -> PhysicalSignals:
    """Generalized-plant signals from a gt_sim `Record` (or any object with the same array fields).

    Uses the excitation actually injected (omega_d, u_e1, u_e2) as w and u, never the commanded one.
    Raises GeneralizedPlantError on missing fields, non-finite data or a gap in the sample index `k`
    (when present); nothing is interpolated.
    """
    sl = slice(start, stop)
    try:
        get = lambda name: np.asarray(getattr(record, name), dtype=float)[sl]  # noqa: E731
        eta = np.column_stack([get("omega_d"), get("u_e1"), get("u_e2")])
        n_gp, t5, p2 = get("n_gp"), get("t5"), get("p2")
        sref, tref = get("speed_ref"), get("t5_ref")
        nu = np.column_stack([sref - n_gp, tref - t5, n_gp, t5, p2])
        fuel, vigv = get("fuel_demand"), get("vigv_cmd")
        power, frac = get("load_power"), get("load_fraction")
        dt = float(getattr(record, "dt"))
    except AttributeError as exc:
        raise GeneralizedPlantError(f"record lacks a generalized-plant field: {exc}") from exc
    k = getattr(record, "k", None)
    if k is not None:
        k = np.asarray(k)[sl]
        if k.size > 1 and np.any(np.diff(k) != 1):
            raise GeneralizedPlantError("gap in the sample index: COBRA needs one contiguous segment "
                                        "(split the record at the gap, never interpolate)")
    for name, a in (("eta", eta), ("nu", nu), ("fuel_demand", fuel), ("vigv_cmd", vigv),
                    ("load_power", power), ("load_fraction", frac)):
        if a.size == 0 or not np.all(np.isfinite(a)):
            raise GeneralizedPlantError(f"{name} is empty or contains NaN/Inf")
    omega_bar = float(frac.mean())
    if omega_bar <= 0:
        raise GeneralizedPlantError("mean load fraction must be > 0")
    return PhysicalSignals(
        eta=eta, nu=nu,
        u_operating=np.array([fuel.mean(), vigv.mean()]),
        z_reference=np.array([sref.mean(), tref.mean()]),
        omega_max=float(power.mean() / omega_bar), omega_bar=omega_bar, dt=dt)


@dataclass(frozen=True)
class GeneralizedPlant:
    """Identified G_l (5.6)/(5.7) in scaled coordinates with everything needed to use it.

    `system` is a discrete python-control StateSpace from eta = [w_g; u_g] to nu = [z_g; y_g].
    `fit_z`, `fit_y`: validation fit (%) per channel, 100 (1 - ||nu - nu_hat|| / ||nu - mean nu||).
    """

    system: control.StateSpace
    partition: Partition
    scaling: OperatingPointScaling
    order: int
    lag_window: tuple[int, int]
    block_rows: int
    fit_z: tuple[float, ...]
    fit_y: tuple[float, ...]
    stable: bool
    max_abs_eig: float
    singular_values: tuple[float, ...] = ()
    method: str = "cobra"

    @property
    def fit_pct(self) -> tuple[float, ...]:
        """Validation fit per output [z; y] (%), the GeneralizedPlant message's fit_pct."""
        return tuple(self.fit_z) + tuple(self.fit_y)

    @property
    def omega_bar(self) -> float:
        return self.scaling.omega_bar

    @property
    def dt(self) -> float:
        return float(self.system.dt)

    @property
    def A(self) -> Array:
        return np.asarray(self.system.A)

    def blocks(self) -> dict[str, Array]:
        """Packed-notation blocks of (5.7): A, B1, B2, C1, C2, D11, D12, D21, D22."""
        p = self.partition
        B, C, D = (np.asarray(m) for m in (self.system.B, self.system.C, self.system.D))
        return {"A": self.A, "B1": B[:, p.w], "B2": B[:, p.u], "C1": C[p.z], "C2": C[p.y],
                "D11": D[p.z, p.w], "D12": D[p.z, p.u], "D21": D[p.y, p.w], "D22": D[p.y, p.u]}

    def message_fields(self) -> dict[str, Any]:
        """Fields of gt_interfaces/msg/GeneralizedPlant (all but the header), matrices row-major."""
        s, p, sc = self.system, self.partition, self.scaling
        flat = lambda m: [float(v) for v in np.asarray(m, dtype=float).ravel()]  # noqa: E731
        return {
            "load_fraction": float(sc.omega_bar), "dt": float(s.dt), "n_x": int(self.A.shape[0]),
            "n_w": p.n_w, "n_u": p.n_u, "n_z": p.n_z, "n_y": p.n_y,
            "a": flat(s.A), "b": flat(s.B), "c": flat(s.C), "d": flat(s.D),
            "input_mean": flat(sc.eta_bar), "output_mean": flat(sc.nu_bar),
            "input_scaling": flat(np.diag(sc.W_I)), "output_scaling": flat(np.diag(sc.W_O)),
            "fit_pct": [float(v) for v in self.fit_pct], "stable": bool(self.stable),
            "max_abs_eig": float(self.max_abs_eig), "method": self.method,
            "lag_min": int(self.lag_window[0]), "lag_max": int(self.lag_window[1]),
        }

    @classmethod
    def from_message_fields(cls, f: Any) -> "GeneralizedPlant":
        """Inverse of `message_fields` (a dict, or a message object with those attributes).

        Raises GeneralizedPlantError on inconsistent sizes or non-finite values."""
        get = (lambda k: f[k]) if isinstance(f, dict) else (lambda k: getattr(f, k))  # noqa: E731
        try:
            p = Partition(int(get("n_w")), int(get("n_u")), int(get("n_z")), int(get("n_y")))
            n = int(get("n_x"))
            mats = [np.asarray(get(k), dtype=float) for k in ("a", "b", "c", "d")]
            shapes = [(n, n), (n, p.n_eta), (p.n_nu, n), (p.n_nu, p.n_eta)]
            if any(m.size != r * c for m, (r, c) in zip(mats, shapes)):
                raise GeneralizedPlantError(f"matrix sizes {[m.size for m in mats]} do not match n_x={n}, {p}")
            A, B, C, D = (m.reshape(sh) for m, sh in zip(mats, shapes))
            if not all(np.all(np.isfinite(m)) for m in (A, B, C, D)):
                raise GeneralizedPlantError("non-finite model matrices")
            im, om = np.asarray(get("input_mean"), float), np.asarray(get("output_mean"), float)
            isc, osc = np.asarray(get("input_scaling"), float), np.asarray(get("output_scaling"), float)
            if im.size != p.n_eta or isc.size != p.n_eta or om.size != p.n_nu or osc.size != p.n_nu:
                raise GeneralizedPlantError("mean / scaling vectors do not match the partition")
            sc = OperatingPointScaling(float(get("load_fraction")), im[p.w], im[p.u], om[p.z], om[p.y],
                                       isc[p.w], isc[p.u], osc[p.z], osc[p.y], p)
            fit = [float(v) for v in get("fit_pct")]
            if len(fit) != p.n_nu:
                raise GeneralizedPlantError(f"fit_pct needs {p.n_nu} values, got {len(fit)}")
            dt = float(get("dt"))
            if not (np.isfinite(dt) and dt > 0):
                raise GeneralizedPlantError(f"dt must be > 0, got {dt}")
            return cls(control.ss(A, B, C, D, dt), p, sc, n, (int(get("lag_min")), int(get("lag_max"))), 0,
                       tuple(fit[p.z]), tuple(fit[p.y]), bool(get("stable")), float(get("max_abs_eig")),
                       (), str(get("method")))
        except (KeyError, AttributeError, TypeError) as exc:
            raise GeneralizedPlantError(f"incomplete GeneralizedPlant fields: {exc}") from exc

    def physical_system(self) -> control.StateSpace:
        """W_O G_l W_I: deviations in physical units (5.2)."""
        s = self.system
        return control.ss(s.A, np.asarray(s.B) @ self.scaling.W_I, self.scaling.W_O @ np.asarray(s.C),
                          self.scaling.W_O @ np.asarray(s.D) @ self.scaling.W_I, s.dt)

    def rescaled(self, scaling: OperatingPointScaling) -> "GeneralizedPlant":
        """Same physical model expressed in another scaling: G' = W_O'^-1 W_O G W_I W_I'^-1."""
        s = self.system
        lo = np.diag(1.0 / np.diag(scaling.W_O)) @ self.scaling.W_O
        ri = self.scaling.W_I @ np.diag(1.0 / np.diag(scaling.W_I))
        sys = control.ss(s.A, np.asarray(s.B) @ ri, lo @ np.asarray(s.C), lo @ np.asarray(s.D) @ ri, s.dt)
        return replace(self, system=sys, scaling=scaling)


def row_peak_gains(system: control.StateSpace, n_freq: int = 512, columns: Any = None) -> Array:
    """Peak over a frequency grid (0..Nyquist) of the 2-norm of each output row of G(e^{jw})
    (restricted to the input `columns`, a slice or index list, if given)."""
    w = np.linspace(1e-4, np.pi, n_freq)
    H = freq_response(system, w)                       # (n_freq, ny, nu)
    if columns is not None:
        H = H[:, :, columns]
    return np.sqrt((np.abs(H) ** 2).sum(axis=2)).max(axis=0)


def freq_response(system: control.StateSpace, omega: Array) -> Array:
    """G(e^{j omega}) for normalised frequencies omega (rad/sample), shape (len, ny, nu), vectorised."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (system.A, system.B, system.C, system.D))
    lam, V = np.linalg.eig(A)
    Bt = np.linalg.solve(V, B)
    Ct = C @ V
    zeta = np.exp(1j * np.asarray(omega))
    inv = 1.0 / (zeta[:, None] - lam[None, :])        # (F, n)
    return np.einsum("yn,fn,nu->fyu", Ct, inv, Bt) + D[None]


def normalise_output_gains(plant: GeneralizedPlant, columns: str = "w") -> GeneralizedPlant:
    """Step 2 of the scaling rule: absorb the row peak gains of G_l into W_O (unit peak gain).

    columns="w" (default): the peak gain of each output row from the load disturbance w, so the
    disturbance responses that the outer loop is designed for (5.26)-(5.29) have unit peak at every
    load; "u": over the control inputs only; "all": over [w; u].  On the 5.4 gt_sim family only "w"
    makes the family alike (w -> z step-peak spread ~1.1 against ~1.6 / 2.0 unscaled); "u" and "all"
    leave a spread of 1.7-2.6, because the per-unit gains from u and from w change differently with
    load."""
    cols = {"u": plant.partition.u, "w": plant.partition.w, "all": None}
    if columns not in cols:
        raise GeneralizedPlantError(f"columns must be 'u', 'w' or 'all', got {columns!r}")
    g = row_peak_gains(plant.system, columns=cols[columns])
    if not np.all(np.isfinite(g)) or np.any(g <= 0):
        raise GeneralizedPlantError(f"cannot normalise output gains {g}")
    return plant.rescaled(plant.scaling.with_output_gain(g))


@dataclass(frozen=True)
class ScalingSchedule:
    """W_I(Omega_bar), W_O(Omega_bar) and the means as static functions of the load fraction.

    Linear interpolation between identified operating points; outside the identified range the
    nearest point is used (no extrapolation).
    """

    points: tuple[OperatingPointScaling, ...]

    def __post_init__(self) -> None:
        if len(self.points) == 0:
            raise GeneralizedPlantError("a schedule needs at least one operating point")
        pts = tuple(sorted(self.points, key=lambda s: s.omega_bar))
        om = [s.omega_bar for s in pts]
        if len(set(om)) != len(om):
            raise GeneralizedPlantError(f"duplicate load fractions in schedule: {om}")
        object.__setattr__(self, "points", pts)

    @classmethod
    def from_plants(cls, plants: Sequence[GeneralizedPlant]) -> "ScalingSchedule":
        return cls(tuple(p.scaling for p in plants))

    @property
    def loads(self) -> Array:
        return np.array([s.omega_bar for s in self.points])

    def at(self, omega_bar: float) -> OperatingPointScaling:
        if not np.isfinite(omega_bar):
            raise GeneralizedPlantError("omega_bar must be finite")
        om = self.loads
        x = float(np.clip(omega_bar, om[0], om[-1]))
        names = ("w_bar", "u_bar", "z_bar", "y_bar", "W_w", "W_u", "W_z", "W_y")
        vals = {}
        for name in names:
            tab = np.array([getattr(s, name) for s in self.points])   # (L, n)
            vals[name] = np.array([np.interp(x, om, tab[:, k]) for k in range(tab.shape[1])])
        return OperatingPointScaling(omega_bar=float(omega_bar), partition=self.points[0].partition, **vals)
