"""The dashboard's data (core, no rclpy, no Bokeh): bounded rolling streams shared by a producer and pages.

A producer (the ROS node's callbacks, or the offline loader) appends rows; every page keeps a cursor and
asks for what is new since it (`DashboardState.since`). Appending is O(1) under a short lock and never
waits for a page; a page that is slow or gone costs the producer nothing, because nothing is queued per
page: each stream is one ring buffer (``maxlen`` rows), and a page that fell behind by more than the ring
simply gets the newest ``maxlen`` rows (it is told how many it missed).

Streams (columns in SI or stated units, ``t`` in seconds of the unit's clock):
  signals     n_gp, speed_ref, t5, t5_ref, fuel, vigv, load_fraction, load_mw
  excitation  r_e, u_e1, u_e2, omega_d
  outer       fuel, vigv                       (outer-loop commands)
  mode        mode (0 BYPASS, 1 ACTIVE, 2 FALLBACK), load_fraction, design_load_fraction
  health      max_abs, tau, band, detectable, verdict (0 HEALTHY 1 FAULT 2 NO_BASELINE 3 INVALID), argmax_v, argmax_u
Latest values (not streams): the last ΔΨ(v) curve with its band, the verdict and its reason, the valve-health
trend of the newest verdict (`Trend`), the controller mode and reason, σ(Ω̄), the plant family, the
/diagnostics level of every node.
"""
from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Mapping, Sequence
from gt_ident.dashboard.errors import DashboardError

STREAMS: Mapping[str, tuple[str, ...]] = {
    "signals": ("n_gp", "speed_ref", "t5", "t5_ref", "fuel", "vigv", "load_fraction", "load_mw"),
    "excitation": ("r_e", "u_e1", "u_e2", "omega_d"),
    "outer": ("fuel", "vigv"),
    "mode": ("mode", "load_fraction", "design_load_fraction"),
    "health": ("max_abs", "tau", "band", "detectable", "verdict", "argmax_v", "argmax_u"),
}
VERDICTS = ("HEALTHY", "FAULT", "NO BASELINE", "INVALID")
MODES = ("BYPASS", "ACTIVE", "FALLBACK")
LEVELS = ("OK", "WARN", "ERROR", "STALE")


@dataclass(frozen=True)
class Curve:
    """The latest ΔΨ(v) with its pointwise band half-width (NaN where unknown) and the verdict."""

    t: float
    window: tuple[int, int]
    v: tuple[float, ...]
    delta_psi: tuple[float, ...]
    band: tuple[float, ...]
    verdict: int
    reason: str
    max_abs: float
    tau: float
    argmax_v: float
    argmax_u: float


@dataclass(frozen=True)
class Trend:
    """The trend of max |ΔΨ| a ValveHealth message carries (the ident node's prognosis): times in seconds of
    the message stamps' epoch, ``upper_t`` inf when the crossing interval is unbounded, NaN where there is
    none; the forecast cone and the segment's windows for drawing."""

    t: float
    status: str
    reason: str
    rate_per_day: float
    rate_se_per_day: float
    crossing_t: float
    lower_t: float
    upper_t: float
    level: float
    windows: int
    start_t: float
    located_crossing_t: float
    tau: float
    forecast_t: tuple[float, ...] = ()
    forecast_mean: tuple[float, ...] = ()
    forecast_lower: tuple[float, ...] = ()
    forecast_upper: tuple[float, ...] = ()
    history_t: tuple[float, ...] = ()
    history_max_abs: tuple[float, ...] = ()


def _num(x: object) -> float:
    """A float, inf kept (an unbounded interval), NaN for what is not a number."""
    try:
        return float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return math.nan


def trend_of(m: object) -> Trend | None:
    """The trend of a ValveHealth message, live or decoded from a bag; None for one without a trend (status
    "") or recorded before the trend fields existed. Arrays of unequal lengths are cut to the shorter."""
    status = getattr(m, "trend_status", None)
    if not isinstance(status, str) or not status:
        return None
    g = lambda name: getattr(m, name, math.nan)  # noqa: E731
    stamp = getattr(m, "header", None)
    t = (_num(stamp.stamp.sec) + 1e-9 * _num(stamp.stamp.nanosec)) if stamp is not None else math.nan
    cone = [as_tuple(getattr(m, k, ())) for k in ("forecast_t", "forecast_mean", "forecast_lower", "forecast_upper")]
    n = min(len(c) for c in cone)
    hist = [as_tuple(getattr(m, k, ())) for k in ("history_t", "history_max_abs")]
    k = min(len(h) for h in hist)
    try:
        windows = int(g("trend_windows"))
    except (TypeError, ValueError):
        windows = 0
    return Trend(t=t, status=status[:32], reason=str(getattr(m, "trend_reason", ""))[:300],
                 rate_per_day=_num(g("trend_rate_per_day")), rate_se_per_day=_num(g("trend_rate_se_per_day")),
                 crossing_t=_num(g("crossing_time")), lower_t=_num(g("crossing_lower")),
                 upper_t=_num(g("crossing_upper")), level=_num(g("trend_level")), windows=windows,
                 start_t=_num(g("trend_start")), located_crossing_t=_num(g("located_crossing_time")),
                 tau=_num(g("tau")), forecast_t=cone[0][:n], forecast_mean=cone[1][:n], forecast_lower=cone[2][:n],
                 forecast_upper=cone[3][:n], history_t=hist[0][:k], history_max_abs=hist[1][:k])


@dataclass(frozen=True)
class Plant:
    """One identified generalized plant of the family in use."""

    load_fraction: float
    n_x: int
    stable: bool
    max_abs_eig: float
    fit_pct: tuple[float, ...]


@dataclass(frozen=True)
class Update:
    """What a page gets from `DashboardState.since`: new rows per stream and the latest values."""

    cursor: Mapping[str, int]
    rows: Mapping[str, Mapping[str, list[float]]]
    missed: Mapping[str, int]
    curve: Curve | None
    control: Mapping[str, object]
    plants: tuple[Plant, ...]
    diagnostics: Mapping[str, tuple[int, str, str]]   # "node: name" -> (level, message, node)
    unit: str
    last_t: float
    drawn: Curve | None = None     # the newest curve with points (an INVALID window's has none): the ΔΨ(v) panel
    trend: Trend | None = None     # the newest verdict's valve-health trend


@dataclass
class _Ring:
    columns: tuple[str, ...]
    maxlen: int
    rows: deque = field(init=False)
    count: int = 0                     # rows ever appended (the cursor space)

    def __post_init__(self) -> None:
        self.rows = deque(maxlen=self.maxlen)


def _f(x: object) -> float:
    try:
        v = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return math.nan
    return v if math.isfinite(v) else math.nan


class DashboardState:
    """Bounded, thread-safe store of what the page shows (see module docstring)."""

    def __init__(self, max_samples: int = 6000, max_events: int = 2000, unit: str = ""):
        if max_samples < 10 or max_events < 10:
            raise DashboardError("max_samples and max_events must be >= 10")
        self._lock = threading.Lock()
        self._rings = {name: _Ring(cols, max_samples if name in ("signals", "excitation", "outer") else max_events)
                       for name, cols in STREAMS.items()}
        self._curve: Curve | None = None
        self._drawn: Curve | None = None
        self._trend: Trend | None = None
        self._control: dict[str, object] = {"mode": -1, "reason": "no controller status yet", "enabled": False,
                                            "sigma": (), "design_load_fraction": math.nan, "load_fraction": math.nan}
        self._plants: dict[float, Plant] = {}
        self._diag: dict[str, tuple[int, str, str]] = {}
        self._last_t = math.nan
        self.unit = unit

    # -- producer side ---------------------------------------------------------------------------
    def name_unit(self, frame_id: object) -> None:
        """The unit's name from a signal's ``header.frame_id`` (the simulator's and gt-import's unit id), if no
        name was given: printable characters only, at most 64."""
        if self.unit or not isinstance(frame_id, str):
            return
        name = "".join(ch for ch in frame_id if ch.isprintable())[:64].strip()
        if name:
            self.unit = name

    def append(self, stream: str, t: float, **values: float) -> None:
        """One row; columns not given are NaN, unknown columns raise `DashboardError`."""
        ring = self._rings.get(stream)
        if ring is None:
            raise DashboardError(f"unknown stream {stream!r}; streams: {sorted(self._rings)}")
        extra = set(values) - set(ring.columns)
        if extra:
            raise DashboardError(f"stream {stream!r} has no column(s) {sorted(extra)}")
        row = (_f(t),) + tuple(_f(values.get(c, math.nan)) for c in ring.columns)
        with self._lock:
            ring.rows.append(row)
            ring.count += 1
            if math.isfinite(row[0]) and not (row[0] <= self._last_t):
                self._last_t = row[0]

    def set_curve(self, curve: Curve) -> None:
        with self._lock:
            self._curve = curve
            if len(curve.v):
                self._drawn = curve

    def set_trend(self, trend: Trend | None) -> None:
        """The trend of the newest verdict (None: it has none, e.g. a new baseline or an older recording)."""
        with self._lock:
            self._trend = trend

    def set_control(self, **values: object) -> None:
        with self._lock:
            self._control.update(values)

    def set_plant(self, plant: Plant) -> None:
        with self._lock:
            self._plants[round(plant.load_fraction, 3)] = plant
            if len(self._plants) > 64:                      # a family is a few loads; bound it anyway
                self._plants.pop(next(iter(self._plants)))

    def set_diagnostic(self, node: str, name: str, level: int, message: str) -> None:
        key = f"{node}: {name}" if node and not name.startswith(node) else name
        with self._lock:
            self._diag[key] = (int(level), str(message)[:300], node)
            if len(self._diag) > 200:
                self._diag.pop(next(iter(self._diag)))

    # -- page side --------------------------------------------------------------------------------
    def since(self, cursor: Mapping[str, int] | None = None) -> Update:
        """Rows appended after ``cursor`` (all that the rings hold for a new page) and the latest values."""
        cursor = dict(cursor or {})
        rows: dict[str, dict[str, list[float]]] = {}
        missed: dict[str, int] = {}
        new_cursor: dict[str, int] = {}
        with self._lock:
            for name, ring in self._rings.items():
                seen = int(cursor.get(name, 0))
                n_new = ring.count - seen
                held = len(ring.rows)
                take = min(max(n_new, 0), held)
                missed[name] = max(n_new - held, 0)
                got = list(ring.rows)[held - take:] if take else []
                cols = ("t",) + ring.columns
                rows[name] = {c: [r[i] for r in got] for i, c in enumerate(cols)}
                new_cursor[name] = ring.count
            return Update(new_cursor, rows, missed, self._curve, dict(self._control),
                          tuple(sorted(self._plants.values(), key=lambda p: p.load_fraction)),
                          dict(self._diag), self.unit, self._last_t, self._drawn, self._trend)

    def capacity(self, stream: str) -> int:
        """Rows a stream holds at most."""
        return self._rings[stream].maxlen

    def sizes(self) -> dict[str, int]:
        """Rows held per stream (for memory checks)."""
        with self._lock:
            return {name: len(r.rows) for name, r in self._rings.items()}


def band_at(curve: Curve | None) -> float:
    """The band half-width at the location of max |ΔΨ| (NaN without a band)."""
    if curve is None or not curve.band or not curve.delta_psi:
        return math.nan
    i = max(range(len(curve.delta_psi)), key=lambda k: abs(curve.delta_psi[k]))
    return curve.band[i] if i < len(curve.band) else math.nan


def as_tuple(x: Sequence[float] | None) -> tuple[float, ...]:
    return tuple(_f(v) for v in (x if x is not None else ()))
