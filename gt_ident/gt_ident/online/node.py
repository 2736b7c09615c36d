"""gt_ident ROS 2 node: online closed-loop Hammerstein identification and fuel-valve health.

Thin shell, configured by the unit profile (read-only parameter ``unit_profile``: a YAML path, or
``gt_sim`` for the simulator's shipped profile; started without one it says so and exits 2): K(q) and
f0, the fields holding each signal role, the sample periods, load bins and identification defaults
come from the profile (`gt_unit.profile`, `gt_unit.topics`). It joins ``/gt/signals``, ``/gt/excitation``
(where the unit logs its excitation there) and ``/gt/outer_loop`` (the outer-loop fuel and whether the loop
was ACTIVE) by ``sample_index`` into a `windows.WindowBuffer` (a gap starts a new window,
non-finite rows are rejected), hands every full window to a worker thread (callbacks never block) that
runs `online.refit`, and publishes

While the outer loop is ACTIVE its fuel path (``/gt/control/controller``, OuterController, transient-local; the
node keeps the last 64) goes inside the known loop of the window's predictor (`hammerstein.outer_loop`);
a window it cannot be put in (mode change, controller switch, saturation, rate limit, held output at
another period) is INVALID with that reason. Bypass / fallback ramps are known additive inputs (3.4).

- ``/gt/ident/hammerstein`` (HammersteinModel, transient-local) for every valid window,
- ``/gt/ident/valve_health`` (ValveHealth, transient-local) for every window, valid or not: ΔΨ(v),
  u = f0^-1(v), the confidence band, the location of max |ΔΨ| and the verdict,
- ``/diagnostics``: OK (healthy / no baseline yet), WARN (invalid window, with the reason: also a fit
  that did not converge or validates poorly; or the trend of max |ΔΨ| needs planning, below), ERROR (valve
  fault: |ΔΨ| >= tau outside the simultaneous band); key-values give the location (argmax_v, argmax_u_pct),
  band_at_argmax, min_detectable, z_simultaneous, the fit status and the trend (`TREND_KEYS`).

The trend (`online.prognosis`): the judged windows (HEALTHY or FAULT; the newest ``trend_max_windows``) at the
node clock's time of their middle (the clock when the window's last sample came, less half its length) go to `prognosis.prognose` after each judged window (in the fit
worker process: about 0.5 s at 400 windows); every ValveHealth carries the last trend (status,
rate, the time max |ΔΨ| crosses tau with its interval at ``prognosis_level``, the forecast cone and the
segment's windows: `trend_fields`), and /diagnostics WARNs (an OK status; an ERROR stays) with
`Prognosis.warning` when the crossing interval starts within ``prognosis_horizon_days`` or the trend crossed.
The windows are saved after each judged one next to the last judged window (``valve_trend.json``) and read at
start; a new baseline starts a new series.

COBRA (5.2) runs at the profile's ``cobra_period_s``: its windows are low-passed and resampled to it
(`online.decimate`), so chapter 3 at the signal rate and chapter 5 share one stream. A 5.4 experiment
window in which the outer loop was ACTIVE is not identified (COBRA's plant is the one under the existing
controllers), and a plant whose validation fit is below ``cobra_min_fit_pct`` on some output is not
published (`pipeline.plant_refusal`): the controller is never designed on either.

The healthy baseline is set by ``~/set_baseline`` (std_srvs/Trigger, from the newest valid model)
or loaded from ``baseline_file`` at start, and is written to that file, so it survives restarts.
A window is compared with the reference of its own outer-loop design. When gt_control redesigns (a
refitted plant), the first trusted window of the new design gets a reference carried over from the last
window judged under the old one (`valve_health.bridge_baseline`: chained differences, the accumulated
ΔΨ is kept, the band widens by what is carried), if that window ended at most ``bridge_max_gap_s``
before; carried references and the last judged window live in ``<baseline_file>.bridges/`` (restarts
keep them; a new baseline clears them). ``~/refit`` re-runs the newest window.

Parameters are declared with descriptors (description, range, read-only where a change needs a
restart); a runtime change is applied or refused with the reason. ``use_sim_time`` only changes the
clock of the message stamps (windows are cut by sample index). /diagnostics goes out at a wall-clock
rate; SIGINT/SIGTERM end the node with exit 0.
"""
from __future__ import annotations

import collections
import dataclasses
import math
import os
import queue
import sys
import threading
from dataclasses import replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from gt_ros.diagnostics import status_name
from gt_ros.params import RESTART, describe
from gt_ros.run import run_node
from gt_interfaces.msg import (Excitation, GeneralizedPlant, HammersteinModel, OuterController, OuterLoopCommand,
                               TurbineSignals, ValveHealth)

from gt_ident.hammerstein import hammerstein_config, known_loop
from gt_ident.online.outer import ActiveSpans, OuterJoin
from gt_ident.online.decimate import RateError, RateRatio, rate_ratio, resample_window
from gt_unit.topics import EXCITATION_TOPIC, LIVE_NAMES, FieldReader, excitation_logged, reader
from gt_ident.live import refit_by_profile
from gt_unit.topics import resolve_profile
from gt_unit.profile import ProfileError, UnitProfile
from gt_ros.qos import DIAGNOSTICS_QOS
from gt_ident.online.worker import FitWorker
from gt_ident.hammerstein.model import IdentificationError
from gt_ident.hammerstein.outer_loop import OuterFuelPath
from gt_ident.online.pipeline import (
    BaselineSet,
    COBRA_SIGNAL_COLUMNS,
    OUTER_MODE_COLUMN,
    OUTER_VIGV_COLUMN,
    SIGNAL_COLUMNS,
    Verdict,
    WindowVerdict,
    carry_refusal,
    condition_name,
    DEFAULT_MIN_PLANT_FIT_PCT,
    identify_plant_fields,
    plant_refusal,
    rejudge,
)
from gt_ident.hammerstein.valve_health import ValveBaseline
from gt_ident.online.baseline import (bridges_dir, load_bridges, load_judged, load_trend, profile_baseline,
                                      profile_bridge, save_bridge, save_judged, save_trend)
from gt_ident.online.prognosis import DAY_S, HealthSample, Prognosis, PrognosisConfig, prognose
from gt_ident.windows import Window, WindowBuffer

SIGNAL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
# verdicts and models: latched, 20 deep (one was overwritten before a loaded recorder took it at depth 1)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
CONTROLLER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL)
VERDICT_CODE = {Verdict.HEALTHY: ValveHealth.VERDICT_HEALTHY, Verdict.FAULT: ValveHealth.VERDICT_FAULT,
                Verdict.NO_BASELINE: ValveHealth.VERDICT_NO_BASELINE, Verdict.INVALID: ValveHealth.VERDICT_INVALID}


#: Roles of the Hammerstein window (TurbineSignals) and of the COBRA window, in column order.
SIGNAL_ROLES = ("speed", "speed_ref", "fuel_command", "load_fraction")
COBRA_SIGNAL_ROLES = ("speed", "speed_ref", "t5", "t5_ref", "p2", "fuel_command", "vigv_command", "load_power",
                      "load_fraction")
COBRA_EXCITATION_ROLES = ("load_disturbance", "fuel_excitation", "vigv_excitation", "excitation_active")
COBRA_EXCITATION_COLUMNS = ("omega_d", "u_e1", "u_e2", "active")
_RO = dict(read_only=True)


IDENT_PARAMETERS: dict[str, tuple[Any, ParameterDescriptor]] = {
    "window_length": (8192, describe("samples per Hammerstein window" + RESTART, 256, 1_000_000, True, True)),
    "window_hop": (4096, describe("samples between window starts" + RESTART, 1, 1_000_000, True, True)),
    "validate_fraction": (0.25, describe("share of a window kept for validation", 0.05, 0.9)),
    "tau": (0.02, describe("valve-health threshold on max |delta psi| (chapter 3)", 0.0, 10.0)),
    "baseline_file": ("", describe("healthy baseline JSON, loaded at start, written on set" + RESTART,
                                   read_only=True)),
    "auto_baseline": (False, describe("the first valid window becomes the healthy baseline")),
    "bridge_max_gap_s": (1800.0, describe(
        "when the outer loop's design changes, the reference is carried over from the last window judged under "
        "the old design if it ended at most this long (signal time) before the first window of the new one "
        "(0: never carry; such windows stay INVALID until a baseline is set under the new design)", 0.0, 1e7)),
    "n_a": (3, describe("Hammerstein output order n_a" + RESTART, 1, 20, True, True)),
    "n_b": (2, describe("Hammerstein input order n_b" + RESTART, 1, 20, True, True)),
    "n_e": (5, describe("noise model order n_e" + RESTART, 0, 50, True, True)),
    "n_rbf": (9, describe("RBF basis functions M" + RESTART, 2, 50, True, True)),
    "input_delay": (1, describe("input delay t_d [samples]" + RESTART, 0, 50, True, True)),
    "max_iter": (10, describe("max iterations of the fit" + RESTART, 1, 1000, True, True)),
    "cobra_enabled": (True, describe("identify GeneralizedPlant models from 5.4 experiments")),
    "cobra_window": (3000, describe("COBRA window in samples at cobra_sample_period_s (one 5.4 experiment: "
                                    "1500 ident + 1500 validation)" + RESTART, 200,
                                    1_000_000, True, True)),
    "cobra_order": (6, describe("COBRA model order n", 1, 30, integer=True)),
    "cobra_min_fit_pct": (DEFAULT_MIN_PLANT_FIT_PCT, describe(
        "an identified plant whose validation fit is below this on some output is not published (the controller "
        "would be designed on it) [%]", -1000.0, 100.0)),
    "cobra_bin_width": (0.1, describe("width of the operating-load bins", 0.01, 0.5)),
    "cobra_sample_period_s": (0.0, describe(
        "sample period [s] of the COBRA models (0 = the profile's models.cobra_period_s); the window is "
        "low-passed and resampled to it. Must be >= the signal period, a ratio p/q of it (q <= 100); the outer "
        "loop needs an integer multiple" + RESTART, 0.0, 3600.0, True)),
    "diagnostics_period_s": (1.0, describe("wall seconds between /diagnostics messages" + RESTART, 0.1, 60.0,
                                           True)),
    "trend_max_windows": (400, describe(
        "judged windows (HEALTHY or FAULT) kept for the valve-health trend, the oldest go first (the trend's "
        "cost grows with it: about 0.5 s at 400 and 2 s at 2000 windows, in the fit worker)", 4, 2000,
        integer=True)),
    "prognosis_horizon_days": (14.0, describe(
        "/diagnostics WARNs when the max |dPsi| trend's crossing interval of tau starts within this many days "
        "(or the trend crossed); the forecast cone is drawn at least this far past the last window [days]",
        0.0, 3650.0)),
    "prognosis_level": (0.9, describe("level of the trend's confidence band and crossing interval (two-sided)",
                                      0.5, 0.999)),
}
#: /diagnostics keys of the valve-health trend (`trend_values`).
TREND_KEYS = ("trend", "crossing_in_days", "crossing_interval_days", "trend_rate_per_day", "trend_windows",
              "trend_resets")
#: Points of the forecast cone in a ValveHealth message.
CONE_POINTS = 60


def _checked(r: FieldReader) -> FieldReader:
    """A reader whose field exists in the message of its topic (else ProfileError naming it)."""
    proto = Excitation() if r.topic == EXCITATION_TOPIC else TurbineSignals()
    if not hasattr(proto, r.field) or r.field.startswith("_"):
        raise ProfileError(f"signals.{r.role}: {type(proto).__name__} on {r.topic} has no field {r.field!r}")
    return r


class _Zero:
    """Reader of a role the unit does not log and that is 0 by definition (no load excitation, ...)."""

    def read(self, msg) -> float:
        return 0.0


def trend_fields(p: Prognosis | None, horizon_s: float, history: Sequence[HealthSample] = ()) -> dict[str, Any]:
    """The trend fields of a ValveHealth message from the prognosis of max |ΔΨ| (None: no trend; status "").

    The cone: CONE_POINTS times from the segment's first window to `Forecast.cone_end` (the last window plus
    ``horizon_s``, or the crossing interval's upper end if later, capped), empty without a fitted trend. The
    history: the windows of ``history`` from the segment's start on (all of them when it has none)."""
    nan = math.nan
    out: dict[str, Any] = dict(trend_status="", trend_reason="", trend_rate_per_day=nan, trend_rate_se_per_day=nan,
                               crossing_time=nan, crossing_lower=nan, crossing_upper=nan, trend_level=nan,
                               trend_windows=0, trend_start=nan, located_crossing_time=nan, forecast_t=[],
                               forecast_mean=[], forecast_lower=[], forecast_upper=[], history_t=[],
                               history_max_abs=[])
    if p is None:
        return out
    f = p.max_abs
    out.update(trend_status=f.status, trend_reason=f.reason, trend_rate_per_day=float(f.rate_per_day),
               trend_rate_se_per_day=float(f.rate_se_per_day), crossing_time=float(f.crossing_t),
               crossing_lower=float(f.lower_t), crossing_upper=float(f.upper_t), trend_level=float(f.level),
               trend_windows=int(f.n), trend_start=float(p.segment_start_t),
               located_crossing_time=float(p.located.crossing_t))
    seg = [s for s in sorted(history, key=lambda s: s.t) if not (s.t < p.segment_start_t)]
    out.update(history_t=[float(s.t) for s in seg], history_max_abs=[s.max_abs for s in seg])
    if f.coef and math.isfinite(f.t_first) and math.isfinite(f.t_last):
        t = np.linspace(f.t_first, f.cone_end(horizon_s), CONE_POINTS)
        mean, lo, hi = f.cone(t)
        out.update(forecast_t=t.tolist(), forecast_mean=mean.tolist(), forecast_lower=lo.tolist(),
                   forecast_upper=hi.tolist())
    return out


def _days_from(t: float, now: float) -> str:
    d = (t - now) / DAY_S
    return "inf" if math.isinf(d) else f"{d:.1f}"


def trend_values(p: Prognosis | None, now: float) -> dict[str, str]:
    """/diagnostics key-values (`TREND_KEYS`) of the max |ΔΨ| trend at ``now`` [s, the samples' epoch]:
    the status and its reason, days until the crossing and its interval (negative: in the past), the rate ±
    its standard error, the windows in the trend and the cleanings detected ("" each without a trend)."""
    if p is None:
        return dict.fromkeys(TREND_KEYS, "")
    f = p.max_abs
    fin = math.isfinite
    resets = f"{len(p.resets)}" + (" (+1 unconfirmed)" if fin(p.pending_reset_t) else "")
    return {"trend": f"{f.status}: {f.reason}",
            "crossing_in_days": _days_from(f.crossing_t, now) if fin(f.crossing_t) else "",
            "crossing_interval_days": (f"{_days_from(f.lower_t, now)} .. {_days_from(f.upper_t, now)} "
                                       f"({100 * f.level:g} %)" if fin(f.lower_t) else ""),
            "trend_rate_per_day": (f"{f.rate_per_day:+.3e} +- {f.rate_se_per_day:.1e}" if fin(f.rate_per_day)
                                   else ""),
            "trend_windows": str(f.n), "trend_resets": resets}


def with_trend_warning(level: bytes, message: str, warning: str) -> tuple[bytes, str]:
    """The /diagnostics level and message with the trend's warning (`Prognosis.warning`, "" for none): an OK
    status becomes WARN with the warning, a WARN adds it to its message, an ERROR (a fault) stays as it is."""
    if not warning or level == DiagnosticStatus.ERROR:
        return level, message
    if level == DiagnosticStatus.OK:
        return DiagnosticStatus.WARN, warning
    return level, f"{message}; {warning}"


class IdentNode(Node):
    """The online identification node (see module docstring)."""

    def __init__(self) -> None:
        super().__init__("ident")
        self.declare_parameter("unit_profile", "", ParameterDescriptor(
            description="unit profile YAML (README 'Unit profiles'), or 'gt_sim' for the simulator's shipped "
                        "profile: K(q), f0, signal fields, sample periods, load bins, identification defaults"
                        + RESTART, **_RO))
        self.profile: UnitProfile = resolve_profile(str(self.get_parameter("unit_profile").value))
        prof, ident = self.profile, self.profile.identification
        cfg0 = hammerstein_config(prof)
        # defaults from the profile (the parameter files and the command line still override them)
        from_profile = {"window_length": ident.window, "window_hop": ident.hop,
                        "validate_fraction": ident.validate_fraction, "tau": ident.tau, "n_a": cfg0.n_a,
                        "n_b": cfg0.n_b, "n_e": cfg0.n_e, "n_rbf": cfg0.M, "input_delay": cfg0.td,
                        "max_iter": cfg0.max_iter}
        for name, (default, desc) in IDENT_PARAMETERS.items():
            self.declare_parameter(name, from_profile.get(name, default), desc)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        gp = self.get_parameter
        self._cfg = replace(cfg0, n_a=int(gp("n_a").value), n_b=int(gp("n_b").value), n_e=int(gp("n_e").value),
                            M=int(gp("n_rbf").value), td=int(gp("input_delay").value),
                            max_iter=int(gp("max_iter").value))
        self._loop = known_loop(prof)   # (the fit worker reads its own from the profile file)
        self._setup_readers(prof)
        self._buf = WindowBuffer(SIGNAL_COLUMNS, self._exc_columns, int(gp("window_length").value),
                                 int(gp("window_hop").value), max_pending=20000)
        self._n_cobra = int(gp("cobra_window").value)
        self._cobra_dt_param = float(gp("cobra_sample_period_s").value) or prof.cobra_period_s
        self._cobra_buf: WindowBuffer | None = None    # made at the first sample: its length needs the rate
        self._active_spans = ActiveSpans()              # where the outer loop was ACTIVE (COBRA refuses those)
        self._cobra_ratio: RateRatio | None = None
        # the outer-loop (fuel, ACTIVE, VIGV) applied at each sample; a command may reach this node well after its sample
        # on a loaded, accelerated graph: wait up to 1000 samples before holding the previous one (bounded)
        self._outer = OuterJoin(max_wait=1000, rest=(0.0, 0.0, 0.0))
        self._controllers: collections.deque[OuterFuelPath] = collections.deque(maxlen=64)  # published K_o
        self._bad_controllers = 0
        self._plants: dict[float, str] = {}    # load bin -> what was published there
        self._lock = threading.Lock()
        self._queue: queue.Queue[tuple[Window, float] | None] = queue.Queue(maxsize=1)
        self._window_times: dict[int, float] = {}   # window start -> its middle on the node clock [s]
        self._cobra_queue: queue.Queue[tuple[Window, float]] = queue.Queue(maxsize=4)
        self._cobra_on = bool(gp("cobra_enabled").value) and self._cobra_readers is not None
        self._exp_active = False
        self._dt: float | None = None
        self._last_window: Window | None = None
        self._last_loop = self._loop   # its f0 gives baselines their valve-position axis
        # judged windows of the valve-health trend, its last prognosis, the series' generation (a new baseline
        # starts a new one) and whether the prognosis needs computing again (a restored series, a parameter)
        self._trend: collections.deque[HealthSample] = collections.deque(maxlen=int(gp("trend_max_windows").value))
        self._prognosis: Prognosis | None = None
        self._trend_gen = 0
        self._trend_stale = False
        self._last_result: WindowVerdict | None = None
        self._last_valid: WindowVerdict | None = None
        self._skipped = 0
        self._windows_done = 0
        self._baseline: ValveBaseline | None = None
        self._baseline_note = "none"
        self._bridges: dict[str, ValveBaseline] = {}   # outer-loop condition -> reference carried over to it
        self._last_judged: WindowVerdict | None = None  # the last window compared with a reference
        self._unmonitored: set[str] = set()   # conditions told to have no reference (warned once each)
        self._load_baseline()

        self.pub_model = self.create_publisher(HammersteinModel, "ident/hammerstein", LATCHED_QOS)
        self.pub_health = self.create_publisher(ValveHealth, "ident/valve_health", LATCHED_QOS)
        plant_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.TRANSIENT_LOCAL)   # one per load bin, latched
        self.pub_plant = self.create_publisher(GeneralizedPlant, "ident/plant", plant_qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)   # gt_ros.qos
        self.create_subscription(TurbineSignals, "signals", self._on_signals, SIGNAL_QOS)
        self.create_subscription(Excitation, "excitation", self._on_excitation, SIGNAL_QOS)
        self.create_subscription(OuterLoopCommand, "outer_loop", self._on_outer, SIGNAL_QOS)
        self.create_subscription(OuterController, "control/controller", self._on_controller, CONTROLLER_QOS)
        self.create_service(Trigger, "~/set_baseline", self._srv_set_baseline)
        self.create_service(Trigger, "~/refit", self._srv_refit)
        self.create_timer(float(gp("diagnostics_period_s").value), self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))   # wall rate, whatever the sim speed
        self._stop = threading.Event()
        self._worker = threading.Thread(target=self._work, name="gt_ident_refit", daemon=True)
        # The fits run in a worker *process*: a refit holds the GIL for a second, which would starve this
        # process's executor and let reliable readers fall behind at accelerated sim rates.
        self._pool = FitWorker()
        self.get_logger().info(
            f"gt_ident ready for unit {prof.unit!r} ({prof.source}): window {self._buf.length}, hop "
            f"{self._buf.hop} at {prof.sample_period_s:g} s, K(q) {prof.controller.origin}, f0 "
            f"{prof.valve_map.description}; excitation {self._exc_note}; COBRA {self._cobra_note}; "
            f"baseline {self._baseline_note}")

    # -- profile ----------------------------------------------------------------------------------
    def _setup_readers(self, prof: UnitProfile) -> None:
        """Which message field holds each role, and where the excitation comes from (ProfileError if the
        profile names a field the live messages lack)."""
        self._sig_readers = [_checked(reader(prof, r)) if r != "load_fraction" or prof.has(r) else _Zero()
                             for r in SIGNAL_ROLES]
        exc = []
        if excitation_logged(prof, "speed_excitation"):
            exc.append(("r_e", _checked(reader(prof, "speed_excitation"))))
        elif not prof.speed_ref_includes_excitation:
            self._chapter3_off = (f"the profile has neither speed_excitation on {self._live('excitation')} nor "
                                  "speed_ref with includes_excitation: true: no known excitation for chapter 3")
        if excitation_logged(prof, "fuel_excitation"):
            exc.append(("u_e1", _checked(reader(prof, "fuel_excitation"))))
        self._ref_has_r_e = prof.speed_ref_includes_excitation
        self._exc_readers = exc
        self._exc_columns = tuple(name for name, _ in exc) + ("outer_fuel", OUTER_MODE_COLUMN, OUTER_VIGV_COLUMN)
        self._exc_note = (", ".join(f"{n} from {self._live(LIVE_NAMES[r.topic])}:{r.field}" for n, r in exc)
                          or "in speed_ref only")
        self._cobra_readers = None
        self._cobra_note = "no experiment seen"
        try:
            sig = [_checked(reader(prof, r)) for r in COBRA_SIGNAL_ROLES]
            ex = []
            for r in COBRA_EXCITATION_ROLES:
                if not excitation_logged(prof, r):
                    raise ProfileError(f"signals.{r}: not on {EXCITATION_TOPIC}")
                ex.append(_checked(reader(prof, r)))
        except ProfileError as exc_:
            self._cobra_note = f"off: the profile lacks what COBRA needs ({exc_})"
            return
        r_e = [r for n, r in exc if n == "r_e"]
        self._cobra_readers = (sig, ex + r_e)
        self._cobra_columns = COBRA_EXCITATION_COLUMNS + (("r_e",) if r_e else ())

    _chapter3_off = ""

    def _live(self, name: str) -> str:
        """A live topic as this node reads it (in its namespace)."""
        return self.resolve_topic_name(name)

    # -- parameters -------------------------------------------------------------------------------
    def _after_set_parameters(self, params: list[Parameter]) -> None:
        """Apply an accepted change (types, ranges and read-only were checked by rclpy against the
        descriptors). The fit settings are read at every window, so they act on the next one."""
        names = {p.name for p in params}
        if "trend_max_windows" in names:
            with self._lock:
                self._trend = collections.deque(self._trend, maxlen=int(self.get_parameter("trend_max_windows").value))
        if names & {"trend_max_windows", "prognosis_level"}:
            self._trend_stale = True       # the worker computes the prognosis again when it is idle
        if "cobra_enabled" in names:
            self._cobra_on = bool(self.get_parameter("cobra_enabled").value)
            if self._cobra_buf is not None:
                self._cobra_buf.split()   # a COBRA window never spans a switch
        self.get_logger().info("parameters applied: " + ", ".join(sorted(names)))

    # -- baseline ---------------------------------------------------------------------------------
    def _baseline_path(self) -> Path | None:
        p = str(self.get_parameter("baseline_file").value)
        return Path(os.path.expanduser(p)) if p else None

    def _load_baseline(self) -> None:
        path = self._baseline_path()
        if path is None or not path.exists():
            return
        try:
            self._baseline = ValveBaseline.load(path)
            self._baseline_note = f"loaded from {path}"
        except (IdentificationError, KeyError, ValueError) as exc:
            self._baseline_note = f"file {path} refused: {exc}"
            self.get_logger().error(self._baseline_note)
            return
        folder = bridges_dir(path)
        self._bridges, refused = load_bridges(folder)
        for why in refused:
            self.get_logger().warn(f"carried reference refused: {why}")
        self._last_judged = load_judged(folder)
        samples, why = load_trend(folder)
        if why:
            self.get_logger().warn(f"valve-health trend not restored: {why}")
        self._trend.extend(samples)
        self._trend_stale = bool(samples)
        if self._bridges:
            self._baseline_note += f" (+{len(self._bridges)} reference(s) carried over to later outer-loop designs)"

    def _srv_set_baseline(self, req, res):
        with self._lock:
            result = self._last_valid
        try:
            if result is None:
                raise IdentificationError("no valid Hammerstein model yet")
            base = profile_baseline(result, self.profile, float(self.get_parameter("tau").value), self._last_loop)
        except IdentificationError as exc:
            res.success, res.message = False, f"baseline not set: {exc}"
            return res
        self._install_baseline(base, f"window {result.start}..{result.end}")
        res.success, res.message = True, f"baseline set from {self._baseline_note}"
        return res

    def _install_baseline(self, base: ValveBaseline, origin: str) -> None:
        path = self._baseline_path()
        note = origin
        if path is not None:
            base.save(path)
            note += f", saved to {path}"
        with self._lock:
            self._baseline, self._baseline_note = base, note
            self._bridges, self._last_judged = {}, None      # carried from the old baseline: void now
            self._unmonitored = set()
            self._trend.clear()                              # a new reference: a new series
            self._prognosis, self._trend_stale = None, False
            self._trend_gen += 1
        if path is not None:
            folder = bridges_dir(path)
            if folder.is_dir():
                for p in folder.iterdir():
                    if p.is_file() and not p.is_symlink():
                        p.unlink(missing_ok=True)
        self.get_logger().info(f"healthy baseline: {note}")

    def _carry(self, r: WindowVerdict) -> WindowVerdict:
        """A trusted window of an outer-loop condition without a reference yet (refit said: another
        condition's baseline) gets one carried over from the last judged window (`profile_bridge`), if that
        ended within bridge_max_gap_s, and is judged with it; every judged window is remembered."""
        with self._lock:
            root, last = self._baseline, self._last_judged
        if r.health is None and r.fit is not None and root is not None:
            r = self._bridge_to(r, last)
        if r.health is not None:
            with self._lock:
                self._last_judged = r
            path = self._baseline_path()
            if path is not None:
                try:
                    save_judged(bridges_dir(path), r)
                except OSError as exc:
                    self.get_logger().warn(f"last judged window not saved: {exc}", throttle_duration_sec=60.0)
        return r

    def _bridge_to(self, r: WindowVerdict, last: WindowVerdict | None) -> WindowVerdict:
        why = carry_refusal(last, r, self.profile.sample_period_s, float(self.get_parameter("bridge_max_gap_s").value))
        if why and last is not None and r.outer_loop not in self._unmonitored:
            self._unmonitored.add(r.outer_loop)
            self.get_logger().warn(f"valve health not monitored under {condition_name(r.outer_loop)}: {why}")
        if not why:
            try:
                bridge = profile_bridge(last, r, self.profile, float(self.get_parameter("tau").value), self._last_loop)
            except IdentificationError as exc:
                why = f"reference not carried over: {exc}"
            else:
                self._install_bridge(bridge, last)
                return rejudge(r, bridge, self._last_loop, self._cfg)
        return dataclasses.replace(r, reason=f"{r.reason}; {why}")

    def _install_bridge(self, bridge: ValveBaseline, last: WindowVerdict) -> None:
        note = ""
        path = self._baseline_path()
        if path is not None:
            try:
                note = f", saved to {save_bridge(bridges_dir(path), bridge)}"
            except (OSError, IdentificationError) as exc:
                note = f", not saved: {exc}"
        with self._lock:
            self._bridges[bridge.outer_loop] = bridge
        self.get_logger().info(f"outer loop redesigned ({bridge.bridged_from or 'none'} -> {bridge.outer_loop}): "
                               f"valve-health reference carried over from window {last.start}..{last.end} "
                               f"(carried max |dPsi| {bridge.carried_max:.4f}, scale {bridge.carried_scale:.3f}){note}")

    def _srv_refit(self, req, res):
        with self._lock:
            win, dt = self._last_window, self._dt
        if win is None or dt is None:
            res.success, res.message = False, "no full window yet"
            return res
        self._enqueue(win, dt)
        res.success, res.message = True, f"refit queued for window {win.start}..{win.end}"
        return res

    # -- streams -----------------------------------------------------------------------------------
    def _on_signals(self, m: TurbineSignals) -> None:
        if self._dt is None and math.isfinite(m.sample_period_s) and m.sample_period_s > 0:
            self._dt = float(m.sample_period_s)
            self._setup_cobra(self._dt)
        k = int(m.sample_index)
        self._windows(self._buf.add_primary(k, [r.read(m) for r in self._sig_readers]))
        if not self._exc_readers:     # nothing logged on /gt/excitation: the signals carry the whole row
            self._push_secondary(self._outer.sample(k, ()))
        if self._cobra_buf is not None:
            crow = [r.read(m) for r in self._cobra_readers[0]]
            self._cobra_windows(self._cobra_buf.add_primary(k, crow))

    def _setup_cobra(self, dt: float) -> None:
        """COBRA window at the signal rate long enough for ``cobra_window`` samples at the model period."""
        if not self._cobra_on:
            return
        model_dt = self._cobra_dt_param if self._cobra_dt_param > 0 else dt
        try:
            self._cobra_ratio = rate_ratio(dt, model_dt)
        except RateError as exc:
            self._cobra_note = f"COBRA off: {exc}"
            self.get_logger().error(self._cobra_note)
            return
        n = self._cobra_ratio.input_length(self._n_cobra)
        self._cobra_buf = WindowBuffer(COBRA_SIGNAL_COLUMNS, self._cobra_columns, n, n, max_pending=20000)
        self._cobra_dt = model_dt
        self.get_logger().info(f"COBRA at {model_dt:g} s on the {dt:g} s stream: windows of {n} samples -> "
                               f"{self._n_cobra} (anti-alias low-pass, ratio {self._cobra_ratio.down}/"
                               f"{self._cobra_ratio.up})")

    def _on_outer(self, m: OuterLoopCommand) -> None:
        """The command answering sample k is the one applied at sample k + 1 (`online.outer`)."""
        fuel, vigv = float(m.fuel_pct), float(m.vigv_deg)
        if math.isfinite(fuel) and math.isfinite(vigv):
            active = 1.0 if m.mode == OuterLoopCommand.MODE_ACTIVE else 0.0
            if active:
                self._active_spans.add(int(m.sample_index))
            self._push_secondary(self._outer.command(int(m.sample_index), (fuel, active, vigv)))

    def _on_controller(self, m: OuterController) -> None:
        """The outer-loop controller gt_control runs from ``m.sample_index`` on (its fuel path goes inside the
        known loop of windows where it was ACTIVE); a malformed one is refused with the reason."""
        try:
            path = OuterFuelPath(a=np.asarray(m.a, dtype=float).reshape(m.n_x, m.n_x) if m.n_x else np.zeros((0, 0)),
                                 b=list(m.b), c=list(m.c), d=m.d, y_bar=m.y_bar, w_y=m.w_y, gain=m.fuel_gain,
                                 dt=m.dt, u_min=m.u_min, u_max=m.u_max, rate_max=m.rate_max,
                                 sample_index=m.sample_index, design_id=m.design_id, point_id=m.point_id,
                                 hold_factor=m.hold_factor, vigv_min=m.vigv_min, vigv_max=m.vigv_max,
                                 vigv_rate_max=m.vigv_rate_max, vigv_gain=m.vigv_gain)
        except (IdentificationError, ValueError) as exc:
            self._bad_controllers += 1
            self.get_logger().warn(f"OuterController from sample {m.sample_index} refused: {exc}")
            return
        with self._lock:
            if self._controllers and path.sample_index < self._controllers[-1].sample_index:
                self._controllers.clear()          # the stream restarted: older controllers no longer apply
            self._controllers.append(path)

    def _push_secondary(self, rows: list) -> None:
        for k, row, (fuel, active, vigv) in rows:
            self._windows(self._buf.add_secondary(k, [*row, fuel, active, vigv]))

    def _on_excitation(self, m: Excitation) -> None:
        k = int(m.sample_index)
        if self._exc_readers:
            self._push_secondary(self._outer.sample(k, [r.read(m) for _, r in self._exc_readers]))
        if self._cobra_buf is not None:
            erow = [r.read(m) for r in self._cobra_readers[1]]
            active = erow[3] > 0.5
            if active != self._exp_active:   # an experiment starts or stops: a COBRA window never spans it
                self._exp_active = active
                self._cobra_buf.split()
            self._cobra_windows(self._cobra_buf.add_secondary(k, erow))

    def _cobra_windows(self, wins: list[Window]) -> None:
        for w in wins:
            if self._cobra_ratio is None or not np.all(w["active"] > 0.5):
                continue                      # only whole experiments go to the worker
            if min(np.ptp(w["omega_d"]), np.ptp(w["u_e1"]), np.ptp(w["u_e2"])) == 0.0:
                self._cobra_note = f"window {w.start}..{w.end}: not a 5.4 experiment (no load/control excitation)"
                continue
            span = self._active_spans.overlaps(w.start - 1, w.end)   # command k is applied at sample k + 1
            if span is not None:
                self._cobra_note = (f"window {w.start}..{w.end}: the outer loop was ACTIVE in it (samples {span[0] + 1}.."
                                    f"{span[1] + 1}); a 5.4 experiment identifies the plant under the existing "
                                    "controllers only: not identified")
                self.get_logger().warn(self._cobra_note, throttle_duration_sec=30.0)
                continue
            try:   # anti-alias low-pass and resample to the COBRA period (a copy: cheap next to the fit)
                wd = resample_window(w, self._cobra_ratio, self._n_cobra, hold=("active",))
            except RateError as exc:
                self._cobra_note = f"window {w.start}..{w.end}: {exc}"
                continue
            self._enqueue_cobra(wd, self._cobra_dt)

    def _windows(self, wins: list[Window]) -> None:
        for w in wins:
            if not self._ref_has_r_e and "r_e" in w.columns:   # the unit logs the set point: add r_e
                data = w.data.copy()
                data[:, w.columns.index("speed_ref")] += w["r_e"]
                w = Window(w.start, w.columns, data)
            with self._lock:
                self._last_window = w
            if self._dt is not None and not self._chapter3_off:
                self._note_window_time(w, self._dt)
                self._enqueue(w, self._dt)

    def _note_window_time(self, w: Window, dt: float) -> None:
        """The trend's time of a window: the middle of it, on the node clock (its last sample arrived now); a
        slowly growing deposit is what the window saw on average, i.e. at its middle."""
        now = self.get_clock().now().nanoseconds * 1e-9
        with self._lock:
            self._window_times[w.start] = now - 0.5 * (w.data.shape[0] - 1) * dt
            while len(self._window_times) > 64:
                self._window_times.pop(next(iter(self._window_times)))

    def _enqueue(self, w: Window, dt: float) -> None:
        try:
            self._queue.put_nowait((w, dt))
        except queue.Full:  # the worker is still busy: keep the newest window, count the skipped one
            try:
                self._queue.get_nowait()
                self._skipped += 1
            except queue.Empty:
                pass
            self._queue.put_nowait((w, dt))

    def _enqueue_cobra(self, w: Window, dt: float) -> None:
        try:
            self._cobra_queue.put_nowait((w, dt))
        except queue.Full:
            self._skipped += 1

    # -- worker ------------------------------------------------------------------------------------
    def _work(self) -> None:
        prof_dt = self.profile.sample_period_s
        while not self._stop.is_set():
            try:
                self._fit_plant(*self._cobra_queue.get_nowait())
            except queue.Empty:
                pass
            except Exception as exc:  # never let one window end the worker
                self.get_logger().error(f"COBRA fit failed: {exc!r}")
            try:
                item = self._queue.get(timeout=0.2)
            except queue.Empty:
                if self._trend_stale:
                    self._update_prognosis(self._trend_gen, save=False)
                continue
            if item is None:
                break
            w, dt = item
            gen = self._trend_gen
            try:
                if abs(dt - prof_dt) > 1e-6 * prof_dt:
                    raise IdentificationError(f"stream sample period {dt:g} s differs from the profile's "
                                              f"sample_period_s {prof_dt:g} s (K(q) is given at it)")
                with self._lock:
                    base = (None if self._baseline is None else
                            BaselineSet(self._baseline, tuple(self._bridges.values())))
                    outer = tuple(self._controllers)
                    gen = self._trend_gen          # the series the verdict belongs to
                result = self._pool.call(refit_by_profile, w, dt, self.profile.source, self._cfg, base,
                                         float(self.get_parameter("validate_fraction").value), outer)
            except IdentificationError as exc:
                result = WindowVerdict(w.start, w.end, Verdict.INVALID, str(exc), None, None, math.nan, 0.0)
            except Exception as exc:  # never let one window kill the node; say why
                result = WindowVerdict(w.start, w.end, Verdict.INVALID, f"refit failed: {exc!r}", None, None,
                                       math.nan, 0.0)
            self._publish_result(self._carry(result), gen)

    def _fit_plant(self, w: Window, dt: float) -> None:
        from gt_ident.cobra.family import IdentSettings

        log = self.get_logger()
        load = float(np.mean(w["load_fraction"]))
        bin_ = self.profile.load_bin(load)
        if bin_ is None:
            lo, hi = self.profile.operating_range
            self._cobra_note = (f"window from sample {w.start}: load {load:.3f} outside the operating range "
                                f"[{lo:g}, {hi:g}] of the profile; no model")
            log.warn(self._cobra_note)
            return
        try:
            settings = IdentSettings(order=int(self.get_parameter("cobra_order").value))
            fields = self._pool.call(identify_plant_fields, w, dt, settings)
        except Exception as exc:  # CobraError/GeneralizedPlantError (ValueError) or a dead worker: say why
            self._cobra_note = f"window from sample {w.start} (load bin {bin_:.2f}): no model: {exc}"
            log.warn(self._cobra_note)
            return
        why = plant_refusal(fields, float(self.get_parameter("cobra_min_fit_pct").value))
        if why:
            self._cobra_note = f"window from sample {w.start} (load bin {bin_:.2f}): {why}; not published"
            log.warn(self._cobra_note)
            return
        msg = GeneralizedPlant()
        msg.header.stamp = self.get_clock().now().to_msg()
        for k, v in fields.items():
            setattr(msg, k, v)
        self.pub_plant.publish(msg)
        fit = ", ".join(f"{f:.1f}" for f in fields["fit_pct"])
        with self._lock:
            self._plants[bin_] = f"fit {fit} %"
        self._cobra_note = f"load bin {bin_:.2f}: G_l published (n={fields['n_x']}, fit {fit} %)"
        log.info(f"COBRA window from sample {w.start}: {self._cobra_note}")

    def _publish_result(self, r: WindowVerdict, gen: int) -> None:
        """Publish a window's model and valve health; a judged window of the current series (``gen``: a
        baseline set while it was fitted makes it another's) goes into the trend first."""
        stamp = self.get_clock().now()
        with self._lock:
            t_window = self._window_times.pop(r.start, stamp.nanoseconds * 1e-9)
            self._last_result = r
            self._windows_done += 1
            if r.fit is not None:
                self._last_valid = r
            auto = bool(self.get_parameter("auto_baseline").value) and self._baseline is None
        sample = HealthSample.of_window(t_window, r.verdict.value, r.health)
        if sample is not None:
            self._add_to_trend(sample, gen)
        log = self.get_logger()
        if r.fit is not None:
            self.pub_model.publish(self._model_msg(r, stamp))
            if auto:
                try:
                    self._install_baseline(profile_baseline(r, self.profile, float(self.get_parameter("tau").value),
                                                            self._last_loop),
                                           f"auto, window {r.start}..{r.end}")
                except IdentificationError as exc:
                    log.warn(f"auto baseline failed: {exc}")
        self.pub_health.publish(self._health_msg(r, stamp))
        for w in r.warnings:
            log.warn(f"window {r.start}..{r.end}: {w}")
        text = (f"window {r.start}..{r.end}: {r.verdict.value} ({r.reason}); fit {r.fit_pct:.1f} %, "
                f"{r.seconds:.2f} s")
        if r.verdict == Verdict.FAULT:
            log.error(text)
        elif r.verdict == Verdict.INVALID:
            log.warn(text)
        else:
            log.info(text)

    def _add_to_trend(self, sample: HealthSample, gen: int) -> None:
        with self._lock:
            if gen != self._trend_gen:
                return                        # judged against a baseline replaced since
            if self._trend and sample.t < self._trend[-1].t:
                self.get_logger().warn(f"valve-health trend restarted: window time {sample.t:.1f} s is before the "
                                       f"last one's {self._trend[-1].t:.1f} s (another clock)")
                self._trend.clear()
            self._trend.append(sample)
        self._update_prognosis(gen, save=True)

    def _update_prognosis(self, gen: int, save: bool) -> None:
        """The prognosis of the trend's windows (in the fit worker process, off
        the lock), kept unless a new baseline came meanwhile; with ``save`` the windows are written too."""
        with self._lock:
            samples, self._trend_stale = tuple(self._trend), False
        log = self.get_logger()
        prognosis = None
        if samples:
            cfg = PrognosisConfig(level=float(self.get_parameter("prognosis_level").value),
                                  horizon_s=float(self.get_parameter("prognosis_horizon_days").value) * DAY_S)
            try:
                prognosis = self._pool.call(prognose, samples, cfg)
            except Exception as exc:  # never let the trend end the worker; say why
                log.warn(f"valve-health trend not computed: {exc!r}", throttle_duration_sec=60.0)
        with self._lock:
            if gen != self._trend_gen:
                return
            self._prognosis = prognosis
        path = self._baseline_path()
        if not save or path is None:
            return
        try:
            written = save_trend(bridges_dir(path), samples)
        except OSError as exc:
            log.warn(f"valve-health trend not saved: {exc}", throttle_duration_sec=60.0)
            return
        if gen != self._trend_gen:            # a new baseline while it was written: not its series
            written.unlink(missing_ok=True)

    def _header(self, msg, r: WindowVerdict, stamp) -> None:
        msg.header.stamp = stamp.to_msg()
        msg.window_start, msg.window_end = int(r.start), int(r.end)

    def _model_msg(self, r: WindowVerdict, stamp) -> HammersteinModel:
        f = r.fit
        m = f.model
        msg = HammersteinModel()
        self._header(msg, r, stamp)
        msg.n_a, msg.n_b, msg.t_d = int(m.n_a), int(m.n_b), int(m.td)
        msg.a = [float(v) for v in m.A]
        msg.b = [float(v) for v in m.b]
        msg.rbf_centers = [float(v) for v in np.asarray(m.basis.centers)]
        msg.rbf_sigma = float(m.basis.sigma)
        msg.mu = [float(v) for v in m.mu]
        msg.w_bar = float(m.basis.w_bar)
        msg.n_e = int(self._cfg.n_e)
        msg.cost = float(f.V)
        msg.iterations = int(f.iterations)
        msg.converged = bool(f.converged)
        msg.fit_pct = float(r.fit_pct)
        return msg

    def _health_msg(self, r: WindowVerdict, stamp) -> ValveHealth:
        msg = ValveHealth()
        self._header(msg, r, stamp)
        msg.tau = float(self.get_parameter("tau").value)
        nan = math.nan
        msg.max_abs_delta_psi = msg.argmax_v = msg.argmax_u = msg.min_detectable = msg.confidence = nan
        h = r.health
        if h is not None:
            msg.v, msg.u = [float(x) for x in h.v], [float(x) for x in h.u]
            msg.delta_psi, msg.band = [float(x) for x in h.delta_psi], [float(x) for x in h.band]
            msg.confidence, msg.tau = float(h.confidence), float(h.tau)
            msg.max_abs_delta_psi, msg.argmax_v, msg.argmax_u = float(h.max_abs), float(h.argmax_v), float(h.argmax_u)
            msg.min_detectable = float(h.min_detectable)
            msg.exceeds_tau, msg.significant = bool(h.exceeds_tau), bool(h.significant)
        msg.converged, msg.iterations, msg.fit_pct = bool(r.converged), int(r.iterations), float(r.fit_pct)
        msg.verdict = VERDICT_CODE[r.verdict]
        msg.reason = r.reason
        with self._lock:
            p, history = self._prognosis, tuple(self._trend)
        horizon_s = float(self.get_parameter("prognosis_horizon_days").value) * DAY_S
        for k, v in trend_fields(p, horizon_s, history).items():
            setattr(msg, k, v)
        return msg

    @staticmethod
    def _health_values(r: WindowVerdict | None) -> dict:
        """/diagnostics key-values of the last window's valve health: location and band."""
        h = None if r is None else r.health
        if h is None:
            return {"max_abs_delta_psi": "", "argmax_v": "", "argmax_u_pct": "", "band_at_argmax": "",
                    "min_detectable": "", "z_simultaneous": "", "operating_point_shift_u_pct": "",
                    "extended_cells": "", "fit_status": "" if r is None else f"{r.status} ({r.iterations} it)"}
        i = int(np.argmax(np.abs(h.delta_psi)))
        return {"max_abs_delta_psi": f"{h.max_abs:.4f}", "argmax_v": f"{h.argmax_v:.4f}",
                "argmax_u_pct": f"{h.argmax_u:.2f}", "band_at_argmax": f"{h.band[i]:.4f} ({100 * h.confidence:g} %)",
                "min_detectable": f"{h.min_detectable:.4f}", "z_simultaneous": f"{h.z_simultaneous:.3f}",
                "operating_point_shift_u_pct": f"{h.shift_u:+.2f}",
                "extended_cells": f"{h.extended_cells} of {h.v.size}", "fit_status": f"{r.status} ({r.iterations} it)"}

    # -- diagnostics -------------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        with self._lock:
            r, note = self._last_result, self._baseline_note
        s = self._buf.stats
        st = DiagnosticStatus()
        st.name = status_name(self.get_fully_qualified_name(), "valve health")
        if self._chapter3_off:
            st.level, st.message = DiagnosticStatus.WARN, f"no valve monitoring: {self._chapter3_off}"
        elif r is None:
            st.level = DiagnosticStatus.OK
            st.message = f"collecting: {s.segment_rows}/{self._buf.length} samples in the current window"
        elif r.verdict == Verdict.FAULT:
            st.level, st.message = DiagnosticStatus.ERROR, f"fuel valve fault: {r.reason}"
        elif r.verdict == Verdict.INVALID:
            st.level, st.message = DiagnosticStatus.WARN, f"no model from window {r.start}..{r.end}: {r.reason}"
        elif r.verdict == Verdict.NO_BASELINE:
            st.level, st.message = DiagnosticStatus.OK, "model identified; no healthy baseline set"
        else:
            st.level, st.message = DiagnosticStatus.OK, f"valve healthy: {r.reason}"
        with self._lock:
            prognosis = self._prognosis
        now = self.get_clock().now().nanoseconds * 1e-9
        if prognosis is not None and not self._chapter3_off:
            horizon_s = float(self.get_parameter("prognosis_horizon_days").value) * DAY_S
            st.level, st.message = with_trend_warning(st.level, st.message, prognosis.warning(now, horizon_s))
        vals = {
            **trend_values(prognosis, now),
            "windows_done": self._windows_done, "windows_skipped_busy": self._skipped,
            "samples": s.rows, "gaps": s.gaps, "rejected_nonfinite_rows": s.rejected_nonfinite,
            "restarts": s.restarts, "unmatched_dropped": s.unmatched_dropped, "baseline": note,
            "carried_references": len(self._bridges),
            "last_window": "" if r is None else f"{r.start}..{r.end}",
            **self._health_values(r),
            "fit_pct": "" if r is None else f"{r.fit_pct:.1f}",
            "plants": ", ".join(f"{b:.2f}" for b in sorted(self._plants)), "cobra": self._cobra_note,
            "outer_loop_commands_missing": self._outer.missing, "outer_controllers": len(self._controllers),
            "refused_outer_controllers": self._bad_controllers, "unit": self.profile.unit,
            "chapter3": self._chapter3_off or f"on at {self.profile.sample_period_s:g} s",
        }
        st.values = [KeyValue(key=k, value=str(v)) for k, v in vals.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self.pub_diag.publish(arr)

    def start(self) -> None:
        self._worker.start()

    def shutdown(self) -> None:
        self._stop.set()
        self._worker.join(timeout=3.0)
        self._pool.close()


def main(args: list[str] | None = None) -> int:
    # incl. ProfileError: no or a bad unit profile
    return run_node(IdentNode, "gt_ident ident_node", args, config_errors=(ValueError, TypeError))


if __name__ == "__main__":
    sys.exit(main())
