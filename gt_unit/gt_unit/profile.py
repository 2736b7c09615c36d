"""The unit profile: which column / topic field holds which signal of one turbine, in which unit,
and what gt must know about that unit (its speed controller K(q), its nominal valve map f0, its
operating range, load bins and identification defaults). No ROS; the only place that knows names.

    profile = load_profile("unit.yaml")      # yaml.safe_load + validation; ProfileError names the key
    loop = gt_ident.hammerstein.known_loop(profile)   # KnownLoop: K(q), f0, f0' (3.4), (3.1)

Schema (README "Your own unit" and docs/guides/unit_profiles.md have a complete example)::

    unit: foreign-1                      # unit id (header.frame_id of the bags gt writes for it)
    sample_period_s: 0.1                 # signal rate; the chapter-3 model runs at this rate
    time: {column: t, unit: s}           # tabular files: time column (s, ms, us, ns, datetime);
                                         #   without it rows are taken at sample_period_s
    signals:                             # role -> {column: NAME} or {topic: /t, field: NAME}, unit, ...
      speed:        {column: y, unit: pct}
      speed_ref:    {column: r, unit: pct, includes_excitation: true}
      fuel_command: {column: u, unit: pct, range: [0, 100]}
    speed_controller:                    # u - u0 = K(q) (speed_ref - speed), powers of q^-1
      num: [0.9, -0.8]                   #   at sample_period_s; or PI gains:
      den: [1.0, -1.5, 0.5]              #   {kp: 1.2, ti_s: 4, tf_s: 0.2, discretisation: zoh}
    valve_map:                           # f0: strictly increasing table (PCHIP), or a closed form
      u_pct: [0, 10, ..., 100]           #   {form: polynomial, coefficients: [...]} (x = u/100),
      w:     [0, 0.03, ..., 1]           #   {form: linear} or {form: equal_percentage, rangeability: 50}
    operating_range: {load_fraction: [0.4, 0.9]}
    load_bins: {width: 0.1}              # or a list of bin centres
    identification: {window: 3000, hop: 1500, tau: 0.02, confidence: 0.95, validate_fraction: 0.25,
                     model: {n_a: 3, n_b: 2, M: 9, td: 1}}
    models: {cobra_period_s: 0.2, outer_loop_period_s: 0.2}     # >= sample_period_s (decimated); the outer
                                         #   loop period a whole multiple of it
    join_tolerance_s: 0.05               # joining per-signal topics by stamp (default half a period)
    opcua: {endpoint: opc.tcp://..., ...}  # the unit's control system over OPC UA (`gt_unit.opcua`)

Roles (`ROLES`): speed, speed_ref, speed_excitation, fuel_command, fuel_excitation, t5, t5_ref, p2,
vigv_command, vigv_excitation, load_fraction, load_power, load_disturbance, lube_oil_pressure,
bearing_temperature_23, bearing_temperature_thrust, excitation_active. speed, speed_ref and
fuel_command are required.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from types import MappingProxyType
from typing import Any, Callable, Mapping

import numpy as np

from gt_unit.errors import ProfileError
from gt_unit.opcua import OpcUaSection, parse_opcua
from gt_unit.units import CANONICAL, Conversion, UnitError, converter

__all__ = ["ROLES", "REQUIRED_ROLES", "ProfileError", "SignalSpec", "ControllerSpec", "ValveMap",
           "IdentificationDefaults", "UnitProfile", "load_profile", "parse_profile", "shipped_profile_path"]

#: role -> (quantity, gt topic, gt field): the canonical home of each role in gt's own messages.
ROLES: Mapping[str, tuple[str, str, str]] = MappingProxyType({
    "speed": ("speed", "/gt/signals", "n_gp_pct"),
    "speed_ref": ("speed", "/gt/signals", "speed_ref_pct"),
    "speed_excitation": ("speed", "/gt/excitation", "r_e_pct"),
    "fuel_command": ("span", "/gt/signals", "fuel_demand_pct"),
    "fuel_excitation": ("span", "/gt/excitation", "u_e1_pct"),
    "t5": ("temperature", "/gt/signals", "t5_k"),
    "t5_ref": ("temperature", "/gt/signals", "t5_ref_k"),
    "p2": ("pressure", "/gt/signals", "p2_kpa"),
    "vigv_command": ("angle", "/gt/signals", "vigv_cmd_deg"),
    "vigv_excitation": ("angle", "/gt/excitation", "u_e2_deg"),
    "load_fraction": ("fraction", "/gt/signals", "load_fraction"),
    "load_power": ("power", "/gt/signals", "load_power_mw"),
    "load_disturbance": ("power", "/gt/excitation", "omega_d_mw"),
    "lube_oil_pressure": ("pressure", "/gt/signals", "lube_oil_pressure_kpa"),
    "bearing_temperature_23": ("temperature", "/gt/signals", "t_brg23_k"),
    "bearing_temperature_thrust": ("temperature", "/gt/signals", "t_gpthrust_k"),
    "excitation_active": ("flag", "/gt/excitation", "active"),
})
REQUIRED_ROLES = ("speed", "speed_ref", "fuel_command")
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9, "datetime": 1.0}
DISCRETISATIONS = {"zoh": "zoh", "tustin": "bilinear", "bilinear": "bilinear", "backward_euler": "backward_diff",
                   "forward_euler": "euler", "foh": "foh"}


# -- small validators ---------------------------------------------------------------------------
def _fail(key: str, why: str) -> ProfileError:
    return ProfileError(f"{key}: {why}")


def _mapping(value: Any, key: str) -> Mapping:
    if not isinstance(value, Mapping):
        raise _fail(key, f"must be a mapping, got {type(value).__name__}")
    return value


def _number(value: Any, key: str, lo: float | None = None, hi: float | None = None, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(key, f"must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise _fail(key, f"must be finite, got {value!r}")
    if positive and v <= 0:
        raise _fail(key, f"must be > 0, got {value!r}")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise _fail(key, f"must be in [{lo}, {hi}], got {value!r}")
    return v


def _integer(value: Any, key: str, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise _fail(key, f"must be an integer >= {lo}, got {value!r}")
    return int(value)


def _vector(value: Any, key: str, min_len: int = 1) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) < min_len:
        raise _fail(key, f"must be a list of at least {min_len} numbers, got {value!r}")
    return np.array([_number(v, f"{key}[{i}]") for i, v in enumerate(value)])


def _name(value: Any, key: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise _fail(key, f"must be a non-empty string, got {value!r}")
    return value.strip()


def _known_keys(d: Mapping, key: str, allowed: set[str]) -> None:
    extra = sorted(str(k) for k in d if k not in allowed)
    if extra:
        raise _fail(key, f"unknown key(s) {extra}; allowed: {sorted(allowed)}")


# -- signals ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SignalSpec:
    """Where one role is logged and in which unit. Exactly one of ``column`` / (``topic``, ``field``)."""

    role: str
    unit: str
    conversion: Conversion
    column: str | None = None
    topic: str | None = None
    field: str | None = None
    includes_excitation: bool = False
    range: tuple[float, float] | None = None      # valid range in the canonical unit

    @property
    def quantity(self) -> str:
        return ROLES[self.role][0]

    @property
    def canonical_unit(self) -> str:
        return CANONICAL[self.quantity]

    def to_canonical(self, values: np.ndarray) -> np.ndarray:
        return self.conversion(values)

    def describe(self) -> str:
        where = f"column {self.column!r}" if self.column is not None else f"{self.topic}:{self.field}"
        return f"{self.role} ({where}, {self.unit})"


def _signal(role: str, d: Any, key: str) -> SignalSpec:
    if role not in ROLES:
        raise _fail(key, f"unknown role {role!r}; roles: {sorted(ROLES)}")
    d = _mapping(d, key)
    _known_keys(d, key, {"column", "topic", "field", "unit", "includes_excitation", "range", "rated"})
    quantity, gt_topic, _ = ROLES[role]
    unit = _name(d.get("unit", CANONICAL[quantity]), f"{key}.unit")
    rated = None if d.get("rated") is None else _number(d["rated"], f"{key}.rated", positive=True)
    try:
        conv = converter(quantity, unit, rated)
    except UnitError as exc:
        raise _fail(f"{key}.unit", str(exc)) from None
    column = None if d.get("column") is None else _name(d["column"], f"{key}.column")
    fld = None if d.get("field") is None else _name(d["field"], f"{key}.field")
    topic = None if d.get("topic") is None else _name(d["topic"], f"{key}.topic")
    if column is not None and (fld is not None or topic is not None):
        raise _fail(key, "give either 'column' (CSV/Parquet) or 'topic' + 'field' (bags), not both")
    if column is None and fld is None:
        raise _fail(key, "needs 'column' (CSV/Parquet) or 'field' (with 'topic') saying where the signal is")
    if fld is not None and topic is None:
        topic = gt_topic
    if topic is not None and not topic.startswith("/"):
        raise _fail(f"{key}.topic", f"must be an absolute topic name starting with '/', got {topic!r}")
    inc = d.get("includes_excitation", False)
    if not isinstance(inc, bool):
        raise _fail(f"{key}.includes_excitation", f"must be true or false, got {inc!r}")
    if inc and role != "speed_ref":
        raise _fail(f"{key}.includes_excitation", "only speed_ref can include the excitation")
    rng = None
    if d.get("range") is not None:
        r = _vector(d["range"], f"{key}.range", 2)
        if r.size != 2 or not r[0] < r[1]:
            raise _fail(f"{key}.range", f"must be [low, high] with low < high, got {d['range']!r}")
        lo, hi = sorted(conv(r))
        rng = (float(lo), float(hi))
    return SignalSpec(role, unit, conv, column, topic, fld, inc, rng)


# -- speed controller ---------------------------------------------------------------------------
@dataclass(frozen=True)
class ControllerSpec:
    """K(q) = num(q^-1) / den(q^-1) at the signal period, den monic; ``origin`` says how it was given."""

    num: np.ndarray
    den: np.ndarray
    origin: str

    @property
    def poles(self) -> np.ndarray:
        return np.roots(self.den) if self.den.size > 1 else np.zeros(0)

    @property
    def strictly_proper(self) -> bool:
        return bool(self.num[0] == 0.0)


def _pi_tf(d: Mapping, key: str, dt: float) -> tuple[np.ndarray, np.ndarray, str]:
    """C(s) = kp (1 + 1/(ti s)) / (tf s + 1) (tf_s optional), discretised by the named rule."""
    from scipy.signal import cont2discrete

    kp = _number(d.get("kp"), f"{key}.kp")
    ti = _number(d.get("ti_s"), f"{key}.ti_s", positive=True)
    tf = 0.0 if d.get("tf_s") is None else _number(d["tf_s"], f"{key}.tf_s", positive=True)
    rule = d.get("discretisation", d.get("discretization", "zoh"))
    if rule not in DISCRETISATIONS:
        raise _fail(f"{key}.discretisation", f"unknown rule {rule!r}; known: {sorted(DISCRETISATIONS)}")
    num_s = [kp * ti, kp]                       # kp (ti s + 1) / (ti s (tf s + 1))
    den_s = [ti * tf, ti, 0.0] if tf > 0 else [ti, 0.0]
    nz, dz, _ = cont2discrete((num_s, den_s), dt, method=DISCRETISATIONS[rule])
    nz, dz = np.atleast_1d(np.squeeze(nz)), np.atleast_1d(np.squeeze(dz))
    nz = np.concatenate([np.zeros(dz.size - nz.size), nz])     # powers of z -> powers of q^-1
    nz[np.abs(nz) < 1e-14 * max(1.0, float(np.max(np.abs(nz))))] = 0.0
    tf_txt = f", tf_s {tf:g}" if tf > 0 else ""
    return nz, dz, f"PI kp {kp:g}, ti_s {ti:g}{tf_txt}, {rule} at {dt:g} s"


def _controller(d: Any, key: str, dt: float) -> ControllerSpec:
    d = _mapping(d, key)
    _known_keys(d, key, {"num", "den", "kp", "ti_s", "tf_s", "discretisation", "discretization"})
    if "num" in d or "den" in d:
        if "kp" in d:
            raise _fail(key, "give either num/den or PI gains (kp, ti_s, ...), not both")
        num, den = _vector(d.get("num"), f"{key}.num"), _vector(d.get("den"), f"{key}.den")
        origin = "num/den in powers of q^-1"
    elif "kp" in d:
        num, den, origin = _pi_tf(d, key, dt)
    else:
        raise _fail(key, "needs num/den (powers of q^-1) or PI gains kp, ti_s [, tf_s, discretisation]")
    if den[0] == 0.0:
        raise _fail(f"{key}.den", "den[0] = 0: K(q) is improper (non-causal); the q^0 coefficient must be nonzero")
    num, den = num / den[0], den / den[0]
    if not np.any(num != 0.0):
        raise _fail(f"{key}.num", "all zero: K(q) = 0 is no controller")
    spec = ControllerSpec(num, den, origin)
    _check_stable(spec, key)
    return spec


def _check_stable(spec: ControllerSpec, key: str) -> None:
    """Poles inside the unit disc, except one simple integrator pole at z = 1."""
    poles = spec.poles
    mag = np.abs(poles)
    on_circle = np.abs(mag - 1.0) <= 1e-8
    outside = mag > 1.0 + 1e-8
    at_one = np.abs(poles - 1.0) <= 1e-6
    if outside.any() or (on_circle & ~at_one).any() or at_one.sum() > 1:
        bad = ", ".join(f"{complex(p):.4g}" for p in poles[outside | on_circle])
        raise _fail(key, f"K(q) is unstable: pole(s) {bad} on or outside the unit circle "
                         "(only one integrator pole at z = 1 is allowed)")


# -- valve map ------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ValveMap:
    """Nominal valve map f0: u [% span] -> w (normalised flow area), strictly increasing on u_range."""

    form: str
    u_range: tuple[float, float]
    f0: Callable[[np.ndarray], np.ndarray]
    df0: Callable[[np.ndarray], np.ndarray]
    description: str

    def inverse(self, w: np.ndarray | float) -> np.ndarray:
        """u = f0^{-1}(w) by bisection (f0 strictly increasing); NaN outside [f0(u_lo), f0(u_hi)]."""
        w = np.asarray(w, dtype=float)
        lo = np.full(w.shape, self.u_range[0])
        hi = np.full(w.shape, self.u_range[1])
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            up = self.f0(mid) < w
            lo, hi = np.where(up, mid, lo), np.where(up, hi, mid)
        u = 0.5 * (lo + hi)
        w_lo, w_hi = self.f0(np.array(self.u_range))
        return np.where((w >= w_lo - 1e-12) & (w <= w_hi + 1e-12), u, np.nan)


@dataclass(frozen=True, eq=False)
class _TableF0:
    """PCHIP through the table (monotone, C1), clipped to its u range; ``derivative`` gives f0'.
    A plain object (not a closure) so a KnownLoop pickles to worker processes."""

    u: tuple[float, ...]
    w: tuple[float, ...]
    derivative: bool = False

    def __post_init__(self) -> None:
        from scipy.interpolate import PchipInterpolator

        p = PchipInterpolator(np.asarray(self.u), np.asarray(self.w), extrapolate=False)
        object.__setattr__(self, "_p", p.derivative() if self.derivative else p)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self._p(np.clip(np.asarray(x, dtype=float), self.u[0], self.u[-1]))

    def __reduce__(self):
        return (_TableF0, (self.u, self.w, self.derivative))


@dataclass(frozen=True)
class _PolyF0:
    """w = sum c_p x^p with x = u/100 (``derivative``: dw/du per % span)."""

    c: tuple[float, ...]
    derivative: bool = False

    def __call__(self, x: np.ndarray) -> np.ndarray:
        xx = np.asarray(x, dtype=float) / 100.0
        if not self.derivative:
            return np.polynomial.polynomial.polyval(xx, self.c)
        dc = np.asarray(self.c[1:]) * np.arange(1, len(self.c))
        return np.polynomial.polynomial.polyval(xx, dc) / 100.0


@dataclass(frozen=True)
class _EqualPercentF0:
    """w = R^(u/100 - 1) (``derivative``: ln(R)/100 R^(u/100 - 1))."""

    R: float
    derivative: bool = False

    def __call__(self, x: np.ndarray) -> np.ndarray:
        w = self.R ** (np.asarray(x, dtype=float) / 100.0 - 1.0)
        return np.log(self.R) / 100.0 * w if self.derivative else w


def _table_map(d: Mapping, key: str) -> ValveMap:
    u = _vector(d.get("u_pct"), f"{key}.u_pct", 2)
    w = _vector(d.get("w"), f"{key}.w", 2)
    if u.size != w.size:
        raise _fail(key, f"u_pct has {u.size} entries, w has {w.size}")
    for name, a in (("u_pct", u), ("w", w)):
        bad = np.nonzero(np.diff(a) <= 0)[0]
        if bad.size:
            i = int(bad[0])
            raise _fail(f"{key}.{name}", f"must be strictly increasing: entry {i + 1} ({a[i + 1]:g}) "
                                         f"<= entry {i} ({a[i]:g})")
    ut, wt = tuple(float(x) for x in u), tuple(float(x) for x in w)
    return ValveMap("table", (ut[0], ut[-1]), _TableF0(ut, wt), _TableF0(ut, wt, True),
                    f"PCHIP through {u.size} points")


def _closed_map(d: Mapping, key: str) -> ValveMap:
    form = d.get("form")
    rng = _vector(d.get("u_range", [0.0, 100.0]), f"{key}.u_range", 2)
    lo, hi = float(rng[0]), float(rng[-1])
    if form == "polynomial":
        c = tuple(float(x) for x in _vector(d.get("coefficients"), f"{key}.coefficients", 2))
        f0, df0 = _PolyF0(c), _PolyF0(c, True)
        desc = f"polynomial in u/100, coefficients {list(c)}"
    elif form == "linear":
        f0, df0 = _PolyF0((0.0, 1.0)), _PolyF0((0.0, 1.0), True)
        desc = "linear w = u/100"
    elif form == "equal_percentage":
        R = _number(d.get("rangeability"), f"{key}.rangeability", positive=True)
        if R <= 1:
            raise _fail(f"{key}.rangeability", f"must be > 1, got {R:g}")
        f0, df0 = _EqualPercentF0(R), _EqualPercentF0(R, True)
        desc = f"equal percentage, rangeability {R:g}"
    else:
        raise _fail(f"{key}.form", f"unknown closed form {form!r}; known: polynomial, linear, equal_percentage "
                                   "(or give the table u_pct / w)")
    grid = np.linspace(lo, hi, 2001)
    if not (lo < hi) or np.any(df0(grid) <= 0) or not np.all(np.isfinite(f0(grid))):
        raise _fail(key, f"{form} f0 is not strictly increasing and finite on [{lo:g}, {hi:g}] % span")
    return ValveMap(str(form), (lo, hi), f0, df0, desc)


def _valve_map(d: Any, key: str) -> ValveMap:
    d = _mapping(d, key)
    if "form" in d:
        _known_keys(d, key, {"form", "coefficients", "rangeability", "u_range"})
        return _closed_map(d, key)
    _known_keys(d, key, {"u_pct", "w"})
    return _table_map(d, key)


# -- identification defaults, model periods, load bins -------------------------------------------
@dataclass(frozen=True)
class IdentificationDefaults:
    """Chapter-3 window (samples), hop, threshold tau (3.6.4), confidence of the ΔΨ band, validation share,
    and HammersteinConfig overrides (n_a, n_b, M, td, ...)."""

    window: int = 3000
    hop: int = 1500
    tau: float = 0.02
    confidence: float = 0.95
    validate_fraction: float = 0.25
    model: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))


def _identification(d: Any, key: str) -> IdentificationDefaults:
    d = _mapping({} if d is None else d, key)
    _known_keys(d, key, {"window", "hop", "tau", "confidence", "validate_fraction", "model"})
    base = IdentificationDefaults()
    window = _integer(d.get("window", base.window), f"{key}.window", 100)
    hop = _integer(d.get("hop", base.hop), f"{key}.hop", 1)
    tau = _number(d.get("tau", base.tau), f"{key}.tau", positive=True)
    conf = _number(d.get("confidence", base.confidence), f"{key}.confidence", positive=True)
    if conf >= 1:
        raise _fail(f"{key}.confidence", f"must be in (0, 1), got {conf:g}")
    vf = _number(d.get("validate_fraction", base.validate_fraction), f"{key}.validate_fraction", 0.0, 0.9)
    model = dict(_mapping(d.get("model", {}) or {}, f"{key}.model"))
    for name, value in model.items():
        _model_value(name, value, f"{key}.model")
    return IdentificationDefaults(window, hop, tau, conf, vf, MappingProxyType(model))


def _model_value(name: Any, value: Any, key: str) -> None:
    """A model override is a name and a finite number or a flag; what it means is chapter 3's to say
    (`gt_ident.hammerstein.unit.hammerstein_config`)."""
    if not (isinstance(name, str) and name.isidentifier()):
        raise _fail(key, f"{name!r} is not a parameter name")
    if isinstance(value, bool):
        return
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _fail(f"{key}.{name}", f"must be a finite number or true/false, got {value!r}")


def _model_period(value: Any, key: str, dt: float) -> float:
    """A model period >= the signal period whose ratio to it is a simple fraction (p/q, q <= 100)."""
    p = _number(value, key, positive=True)
    if p < dt * (1 - 1e-9):
        raise _fail(key, f"{p:g} s is shorter than sample_period_s {dt:g} s (gt only decimates)")
    ratio = Fraction(p / dt).limit_denominator(100)
    if abs(float(ratio) - p / dt) > 1e-6 * (p / dt):
        raise _fail(key, f"{p:g} s / sample_period_s {dt:g} s is not a ratio of small integers")
    return p


def _load_bins(d: Any, key: str, rng: tuple[float, float]) -> tuple[float, ...]:
    if d is None:
        d = {"width": 0.1}
    if isinstance(d, Mapping):
        _known_keys(d, key, {"width"})
        w = _number(d.get("width"), f"{key}.width", positive=True)
        k0, k1 = math.ceil(rng[0] / w - 1e-9), math.floor(rng[1] / w + 1e-9)
        centres = tuple(round(k * w, 9) for k in range(k0, k1 + 1))
    else:
        centres = tuple(float(c) for c in _vector(d, key))
    if not centres:
        raise _fail(key, f"no load bin inside the operating range {rng}")
    if any(b <= a for a, b in zip(centres, centres[1:])):
        raise _fail(key, "bin centres must be strictly increasing")
    if centres[0] < rng[0] - 1e-9 or centres[-1] > rng[1] + 1e-9:
        raise _fail(key, f"bin centres {centres} leave the operating range {rng}")
    return centres


def _time_spec(d: Any, key: str) -> tuple[str | None, str]:
    if d is None:
        return None, "s"
    d = _mapping(d, key)
    _known_keys(d, key, {"column", "unit"})
    unit = d.get("unit", "s")
    if unit not in TIME_UNITS:
        raise _fail(f"{key}.unit", f"unknown time unit {unit!r}; known: {sorted(TIME_UNITS)}")
    return _name(d.get("column"), f"{key}.column"), str(unit)


# -- the profile ----------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class UnitProfile:
    """A validated unit profile (see the module docstring for the schema)."""

    unit: str
    sample_period_s: float
    signals: Mapping[str, SignalSpec]
    controller: ControllerSpec
    valve_map: ValveMap
    operating_range: tuple[float, float]
    load_bins: tuple[float, ...]
    identification: IdentificationDefaults
    cobra_period_s: float
    outer_loop_period_s: float
    join_tolerance_s: float
    time_column: str | None = None
    time_unit: str = "s"
    source: str = "<dict>"
    opcua: OpcUaSection | None = None         # the unit's OPC UA connection (`gt_unit.opcua`), if it has one

    # -- chapter 3 ---------------------------------------------------------------------------------
    @property
    def hammerstein_period_s(self) -> float:
        """The chapter-3 model runs at the signal rate (K(q) is given at it)."""
        return self.sample_period_s

    def stroke_location(self, w: np.ndarray | float) -> np.ndarray:
        """Where on the valve stroke [% span] a flow area w sits: f0^{-1}(w)."""
        return self.valve_map.inverse(w)

    @property
    def speed_ref_includes_excitation(self) -> bool:
        return self.signals["speed_ref"].includes_excitation

    # -- signals -----------------------------------------------------------------------------------
    def signal(self, role: str) -> SignalSpec:
        if role not in self.signals:
            raise ProfileError(f"{self.source}: signals.{role}: role not in the profile "
                               f"(it has {sorted(self.signals)})")
        return self.signals[role]

    def has(self, role: str) -> bool:
        return role in self.signals

    def require(self, *roles: str) -> None:
        """ProfileError naming every role of ``roles`` the profile lacks."""
        missing = [r for r in roles if r not in self.signals]
        if missing:
            raise ProfileError(f"{self.source}: signals: missing role(s) {missing}")

    def require_chapter3(self) -> None:
        """Chapter 3 needs speed, speed_ref, fuel_command and a known excitation (3.4)."""
        self.require(*REQUIRED_ROLES)
        if not (self.has("speed_excitation") or self.has("fuel_excitation") or self.speed_ref_includes_excitation):
            raise ProfileError(f"{self.source}: signals: chapter 3 needs a known excitation: speed_excitation, "
                               "fuel_excitation, or speed_ref with includes_excitation: true")

    @property
    def tabular(self) -> bool:
        """True when the signals are columns of a CSV/Parquet file (else topic fields of a bag)."""
        return all(s.column is not None for s in self.signals.values())

    def topic_fields(self, roles: tuple[str, ...] | None = None) -> dict[str, tuple[str, str]]:
        """role -> (topic, field) for bag data; ProfileError if a role is given as a column."""
        out = {}
        for role in roles or tuple(self.signals):
            s = self.signal(role)
            if s.topic is None or s.field is None:
                raise ProfileError(f"{self.source}: signals.{role}: given as column {s.column!r}, not a topic field")
            out[role] = (s.topic, s.field)
        return out

    @staticmethod
    def gt_field(role: str) -> tuple[str, str]:
        """(topic, field) of ``role`` in gt's own messages (TurbineSignals / Excitation)."""
        if role not in ROLES:
            raise ProfileError(f"unknown role {role!r}")
        return ROLES[role][1], ROLES[role][2]

    def from_message(self, msg: Any, roles: tuple[str, ...]) -> np.ndarray:
        """Canonical values of ``roles`` read from a message object by the profile's field names
        (attribute access, e.g. a TurbineSignals); for a live node subscribed to the profile's topics."""
        out = np.empty(len(roles))
        for i, role in enumerate(roles):
            s = self.signal(role)
            name = s.field if s.field is not None else ROLES[role][2]
            out[i] = s.conversion.scale * float(getattr(msg, name)) + s.conversion.offset
        return out

    # -- decimation, load bins ---------------------------------------------------------------------
    def resampling(self, period_s: float) -> tuple[int, int]:
        """(up, down): period_s = sample_period_s * down / up, e.g. (2, 5) from 0.1 s to 0.25 s
        (for an anti-aliased polyphase resampler such as scipy.signal.resample_poly)."""
        r = Fraction(period_s / self.sample_period_s).limit_denominator(100)
        return r.denominator, r.numerator

    def load_bin(self, load_fraction: float) -> float | None:
        """Centre of the load bin of ``load_fraction``; None outside the operating range."""
        lo, hi = self.operating_range
        if not (math.isfinite(load_fraction) and lo <= load_fraction <= hi):
            return None
        c = np.asarray(self.load_bins)
        return float(c[int(np.argmin(np.abs(c - load_fraction)))])


def parse_profile(doc: Any, source: str = "<dict>", base_dir: str | Path | None = None) -> UnitProfile:
    """Validate a loaded profile document (a mapping) into a `UnitProfile`; relative paths in it (the
    ``opcua:`` certificates) start at ``base_dir`` (default: the folder of ``source`` when it is a file)."""
    if base_dir is None:
        base_dir = Path(source).parent if source != "<dict>" else Path(".")
    try:
        return _parse(doc, source, Path(base_dir))
    except ProfileError as exc:
        raise ProfileError(f"{source}: {exc}") from None


def _parse(doc: Any, source: str, base_dir: Path) -> UnitProfile:
    d = _mapping(doc, "profile")
    _known_keys(d, "profile", {"unit", "sample_period_s", "time", "signals", "speed_controller", "valve_map",
                               "operating_range", "load_bins", "identification", "models", "join_tolerance_s",
                               "opcua"})
    for key in ("unit", "sample_period_s", "signals", "speed_controller", "valve_map"):
        if key not in d:
            raise _fail(key, "missing (required)")
    unit = _name(d["unit"], "unit")
    dt = _number(d["sample_period_s"], "sample_period_s", positive=True)
    sig_doc = _mapping(d["signals"], "signals")
    signals = {str(r): _signal(str(r), v, f"signals.{r}") for r, v in sig_doc.items()}
    missing = [r for r in REQUIRED_ROLES if r not in signals]
    if missing:
        raise _fail("signals", f"missing role(s) {missing} (required: {list(REQUIRED_ROLES)})")
    kinds = {s.column is None for s in signals.values()}
    if len(kinds) > 1:
        raise _fail("signals", "mixes columns and topic fields: a profile describes either tabular files "
                               "or bags (write one profile per source kind)")
    time_col, time_unit = _time_spec(d.get("time"), "time")
    controller = _controller(d["speed_controller"], "speed_controller", dt)
    valve = _valve_map(d["valve_map"], "valve_map")
    orange = _mapping(d.get("operating_range", {}) or {}, "operating_range")
    _known_keys(orange, "operating_range", {"load_fraction"})
    r = _vector(orange.get("load_fraction", [0.0, 1.0]), "operating_range.load_fraction", 2)
    if r.size != 2 or not (0.0 <= r[0] < r[1] <= 1.0):
        raise _fail("operating_range.load_fraction", f"must be [low, high] with 0 <= low < high <= 1, got {r.tolist()}")
    rng = (float(r[0]), float(r[1]))
    bins = _load_bins(d.get("load_bins"), "load_bins", rng)
    ident = _identification(d.get("identification"), "identification")
    models = _mapping(d.get("models", {}) or {}, "models")
    _known_keys(models, "models", {"cobra_period_s", "outer_loop_period_s"})
    cobra = _model_period(models.get("cobra_period_s", max(dt, 0.25)), "models.cobra_period_s", dt)
    outer = _model_period(models.get("outer_loop_period_s", cobra), "models.outer_loop_period_s", dt)
    if "outer_loop_period_s" in models and abs(outer / dt - round(outer / dt)) > 1e-6 * (outer / dt):
        raise _fail("models.outer_loop_period_s", f"{outer:g} s is not a whole multiple of sample_period_s {dt:g} s: "
                                                  "the controller could not hold its output on the signal grid")
    tol = _number(d.get("join_tolerance_s", 0.5 * dt), "join_tolerance_s", positive=True)
    if tol >= dt:
        raise _fail("join_tolerance_s", f"{tol:g} s must be below sample_period_s {dt:g} s "
                                        "(else one sample could join two)")
    opcua = None if d.get("opcua") is None else parse_opcua(d["opcua"], signals, base_dir)
    return UnitProfile(unit, dt, MappingProxyType(signals), controller, valve, rng, bins, ident, cobra, outer, tol,
                       time_col, time_unit, source, opcua)


#: Largest profile file read (a profile is a few kB; anything this big is not one).
MAX_PROFILE_BYTES = 1 << 20


def load_profile(path: str | Path) -> UnitProfile:
    """Read and validate a YAML unit profile (``yaml.safe_load``). ProfileError names the file and key."""
    import yaml

    p = Path(path)
    try:
        if not p.is_file():
            raise ProfileError(f"{p}: no such profile file")
        if p.stat().st_size > MAX_PROFILE_BYTES:
            raise ProfileError(f"{p}: {p.stat().st_size} bytes is too large for a unit profile")
        text = p.read_text(encoding="utf-8")
        doc = yaml.safe_load(text)
    except (OSError, UnicodeDecodeError) as exc:
        raise ProfileError(f"{p}: cannot read: {exc}") from None
    except yaml.YAMLError as exc:
        raise ProfileError(f"{p}: not valid YAML: {exc}") from None
    return parse_profile(doc, str(p))


def shipped_profile_path(package: str = "gt_sim", name: str = "gt_sim.yaml") -> Path:
    """A profile shipped in a package's share folder (``share/<package>/profiles/<name>``)."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError as exc:  # pragma: no cover - ament_index ships with ROS
        raise ProfileError(f"cannot locate package {package!r}: {exc}") from None
    try:
        p = Path(get_package_share_directory(package)) / "profiles" / name
    except PackageNotFoundError:
        raise ProfileError(f"package {package!r} is not installed (source the workspace)") from None
    if not p.is_file():
        raise ProfileError(f"{p}: {package} ships no profile {name!r}")
    return p
