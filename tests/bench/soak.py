"""Soak with faults: the whole graph in lockstep for hours of simulated time while nodes are killed.

Shared by ``bench_soak.py`` (>= 24 simulated hours) and ``tests/integration/test_soak.py`` (a short run).

The run: sim (lockstep, as fast as possible) + ident + control + recorder, separate processes over DDS.
(0) a 5.4 experiment at the nominal load gives the GeneralizedPlant of that bin, identified online at
the signals' rate; it is saved as the family file every later control incarnation starts from;
(1) chapter-3 excitation from then on, with control ACTIVE: the first valid Hammerstein window (the outer
loop's fuel path inside the predictor's known loop) becomes ident's healthy baseline (saved to its baseline
file), and every later window with the loop ACTIVE is judged the same way. (2) at random
simulated moments a script kills (-9, whole process group) ident, control or the recorder and
restarts it after a random wall delay (the recorder into a new bag folder; control once the simulator has
counted its lockstep partner lost, so the free-run and the command ramp are exercised); the load leaves the
identified range now and then (a supervisor FALLBACK, and back); at ``fault_at`` of the run the valve
fault (3.38) is switched on.

Figures (all measured, none taken from the nodes' own counters unless named so):
- ``sim_hours``: simulated time reached (the sim's own /diagnostics);
- ``lost_samples``: /gt/signals sample indices missing from every bag outside the recorder's downtime
  (from its kill - ``flush_period_s`` of wall time, which a kill -9 may lose by design - to the first
  message of the next bag);
- ``lost_messages``: per other topic, messages missing outside that downtime: /gt/excitation and
  /gt/truth by sample index; /gt/outer_loop the larger of the sample-index gaps no control kill explains
  and the commands a probe subscriber received that no bag has; verdicts, models, plants, controller
  status and /diagnostics by what the probe received live vs the bags.  The probe subscribes
  transient-local (KEEP_ALL) where the publishers offer it, so it also gets what a restarted node published
  before it was matched: a recorder that matches late must have that too (a message in two bags counts
  once).  The downtime ends at the next bag's first message of the topic (log time);
- ``rss_growth_mb_per_sim_hour``: per node, least-squares slope of its process RSS over simulated
  hours (longest lifetime of the node, after a warm-up; None when that leaves less than an hour:
  ``rss_slope_span_h`` says how long it spans); ``rss_mb``: last RSS;
- ``restarts``: kills -9 + restarts per node; ``fallbacks`` / ``fallbacks_bumpless``: supervisor
  FALLBACK episodes in the recorded /gt/outer_loop, and those whose command never moved by more than
  the rate limit per sample and that came back to ACTIVE; ``control_back_active``: restarted control
  incarnations that reached ACTIVE again; ``max_fuel_step_at_control_kill_pct``: largest sample-to-sample
  change of the fuel demand around a control kill (the sim ramps the dead partner's command to zero);
- ``baseline_restored``: every restarted ident said on /diagnostics that it loaded the baseline file;
- ``fault_detected``: a FAULT verdict after the fault was switched on (and none before);
  ``false_fault_verdicts`` / ``healthy_before_fault``: FAULT / HEALTHY verdicts of windows that end before it.
"""
from __future__ import annotations

import json
import math
import sys
from array import array
import os
import random
import signal
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rosharness import ProbeNode, parameter_msgs, wait_until

ROOT = Path(__file__).resolve().parents[2]
PAGE = os.sysconf("SC_PAGE_SIZE")


@dataclass(frozen=True)
class SoakConfig:
    sim_hours: float = 24.0
    rate_hz: float = 10.0
    load: float = 0.6
    kills: int = 12                 # kills -9 spread over the run (ident, control, recorder in turn, random moments)
    excursions: int = 2             # load out of the identified range and back (supervisor FALLBACK)
    fault_at: float = 0.6           # share of the run after which the valve fault is on
    events_until: float = 0.7       # kills within 5 %..this share of the run, excursions within 10 %..this + 10 %
    seed: int = 1
    hammerstein_window: int = 4096
    wall_timeout_s: float = 7200.0
    real_time_factor: float = 20.0  # lockstep, but at most this fast: what the recorder keeps up with
    #: the pace of the stretches without kills or excursions (the experiment and baseline before the first event,
    #: and what follows the last one once control is ACTIVE again); None: real_time_factor throughout. The plan
    #: is the same in simulated time: a node restarted at a higher pace would cost more simulated time
    quiet_real_time_factor: float | None = None


@dataclass
class Life:
    """One incarnation of a node process."""

    name: str
    launcher: object
    started_wall: float
    killed_wall: float | None = None
    stopped_wall: float | None = None    # a clean stop (SIGINT) began
    bag: Path | None = None
    rss: list[tuple[float, float]] = field(default_factory=list)   # (sim hours, MB)

    @property
    def proc(self):
        return self.launcher.running[0].proc


def rss_mb(pid: int) -> float:
    """Resident memory of a process and its children (ident's fit worker) [MB]."""
    try:
        with open(f"/proc/{pid}/statm") as fh:
            own = int(fh.read().split()[1]) * PAGE / 2**20
    except (OSError, IndexError, ValueError):
        return math.nan
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as fh:
            kids = [int(x) for x in fh.read().split()]
    except (OSError, ValueError):
        kids = []
    return own + sum(v for v in map(rss_mb, kids) if math.isfinite(v))


class Probe(ProbeNode):
    """What a subscriber receives live (its own rclpy context, spun in a thread): the low-rate topics and
    the outer-loop commands, each transient-local where its publisher offers it, so the probe also gets
    what a restarted node published before the probe matched it (the bags must have that too)."""

    call_timeout_s = 30.0

    def __init__(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        from gt_interfaces.msg import ControllerStatus, GeneralizedPlant, HammersteinModel, OuterLoopCommand, ValveHealth

        super().__init__("soak_probe")
        self.lock = threading.Lock()
        self.got: dict[str, list] = {k: [] for k in ("health", "model", "plant", "status", "diag", "diag_keys")}
        self.sim_clock: list[tuple[float, float, int]] = []   # (wall, sim s, sample index) from the sim's diagnostics
        # the outer-loop commands, compactly: wall time of receipt, sample index, stamp [s]
        self.commands = (array("d"), array("q"), array("d"))
        latched = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(ValveHealth, "/gt/ident/valve_health", self._cb("health"), latched)
        self.node.create_subscription(HammersteinModel, "/gt/ident/hammerstein", self._cb("model"), latched)
        self.node.create_subscription(GeneralizedPlant, "/gt/ident/plant", self._cb("plant"), latched)
        self.node.create_subscription(ControllerStatus, "/gt/control/status", self._cb("status"), latched)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, latched)
        self.node.create_subscription(OuterLoopCommand, "/gt/outer_loop", self._on_command, latched)
        self.spin_in_thread(0.1)

    def _cb(self, key: str):
        def cb(msg) -> None:
            with self.lock:
                self.got[key].append((time.monotonic(), msg))
        return cb

    def _on_command(self, m) -> None:
        w, k, t = self.commands
        with self.lock:
            w.append(time.monotonic())
            k.append(int(m.sample_index))
            t.append(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)

    def _on_diag(self, arr) -> None:
        now = time.monotonic()
        with self.lock:
            self.got["diag_keys"].append((now, diag_key(arr)))
            for st in arr.status:
                vals = {kv.key: kv.value for kv in st.values}
                self.got["diag"].append((now, st.name, int.from_bytes(st.level, "little")
                                         if isinstance(st.level, bytes) else int(st.level), st.message, vals))
                if st.name.startswith("/gt/sim:") and "sim_time_s" in vals:
                    self.sim_clock.append((now, float(vals["sim_time_s"]), int(vals["sample_index"])))

    def sim_now(self) -> tuple[float, int]:
        with self.lock:
            return (self.sim_clock[-1][1], self.sim_clock[-1][2]) if self.sim_clock else (0.0, 0)

    def sim_at(self, wall: float) -> float:
        """Simulated time at a wall instant, interpolated from the sim's diagnostics."""
        with self.lock:
            pts = np.array([(w, s) for w, s, _ in self.sim_clock]) if self.sim_clock else np.zeros((1, 2))
        return float(np.interp(wall, pts[:, 0], pts[:, 1]))


def diag_key(arr) -> tuple:
    """What tells one DiagnosticArray from another: its statuses' names and its stamp."""
    return (tuple(st.name for st in arr.status), int(arr.header.stamp.sec), int(arr.header.stamp.nanosec))


def say(text: str) -> None:
    """Progress, to stderr (the last stdout line of bench_soak is its JSON)."""
    print(f"[soak {time.strftime('%H:%M:%S')}] {text}", file=sys.stderr, flush=True)


class Progress:
    """Calls ``say`` at most once per ``every_s`` wall seconds: simulated hours, pace, restarts, RSS."""

    def __init__(self, probe: "Probe", lives: dict, t_end: float, every_s: float = 60.0) -> None:
        self.probe, self.lives, self.t_end, self.every_s = probe, lives, t_end, every_s
        self.last = time.monotonic()

    def __call__(self, plan: list) -> None:
        if time.monotonic() - self.last < self.every_s:
            return
        self.last = time.monotonic()
        t = self.probe.sim_now()[0]
        rss = {k: round(g[-1].rss[-1][1]) for k, g in self.lives.items() if g and g[-1].rss}
        nxt = f"; next {plan[0][1]}{':' + plan[0][2] if plan[0][2] else ''} at {plan[0][0] / 3600.0:.2f} h" if plan else ""
        left = (self.t_end - t) / max(probe_rtf(self.probe), 1e-3) / 60.0
        say(f"{t / 3600.0:.2f}/{self.t_end / 3600.0:g} sim h at {probe_rtf(self.probe):.1f}x (~{left:.0f} wall min "
            f"left); restarts {({k: len(g) - 1 for k, g in self.lives.items()})}; RSS MB {rss}{nxt}")


# -- the graph ---------------------------------------------------------------------------------------
def specs(cfg: SoakConfig, work: Path, family: Path | None):
    from launcher import NodeSpec

    dur = cfg.sim_hours * 3600.0
    pace = cfg.real_time_factor if cfg.quiet_real_time_factor is None else cfg.quiet_real_time_factor
    sim = {"lockstep": True, "real_time_factor": pace, "rate_hz": cfg.rate_hz, "load_fraction": cfg.load,
           "seed": cfg.seed, "duration_s": dur, "min_subscribers": 2, "min_excitation_subscribers": 1,
           "min_truth_subscribers": 1, "lockstep_timeout_s": 0.5, "lockstep_max_timeouts": 4,
           "excitation_fuel_amp": 0.05, "excitation_vigv_amp": 0.05, "excitation_load_amp": 0.05,
           "use_sim_time": False}
    ident = {"window_length": cfg.hammerstein_window, "window_hop": cfg.hammerstein_window,
             "auto_baseline": True, "baseline_file": str(work / "baseline.json")}
    control = {"enabled": True, "nominal_load_fraction": cfg.load}
    if family is not None:
        control["model_file"] = str(family)
    return {
        "sim": NodeSpec("sim", "gt_sim", "sim_node", ("sim.yaml",), tuple(sim.items()), exit_ok=True),
        "ident": NodeSpec("ident", "gt_ident", "ident_node", ("ident.yaml",), tuple(ident.items())),
        "control": NodeSpec("control", "gt_control", "control_node", ("control.yaml",), tuple(control.items())),
        "recorder": lambda out: NodeSpec("recorder", "gt_ident", "recorder", ("recorder.yaml",),
                                         (("output", str(out)), ("flush_period_s", 1.0))),
    }


def start(spec, log) -> Life:
    from launcher import Graph, Launcher

    la = Launcher(Graph("/gt", True, (spec,)), out=log)
    la.start()
    return Life(spec.name, la, time.monotonic())


def kill9(life: Life) -> None:
    life.killed_wall = time.monotonic()
    try:
        os.killpg(life.proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    life.proc.wait(timeout=10)
    life.launcher.stop(grace=0.5)


def run_soak(cfg: SoakConfig, work: Path | None = None) -> dict:
    """Run the soak (see module docstring); returns the figures."""
    import io

    from gt_interfaces.srv import SetExcitation

    work = Path(work or tempfile.mkdtemp(prefix="gt_soak_"))
    (work / "bags").mkdir(parents=True, exist_ok=True)
    log = io.StringIO()
    rng = random.Random(cfg.seed)
    probe = Probe()
    lives: dict[str, list[Life]] = {k: [] for k in ("sim", "ident", "control", "recorder")}
    events: list[tuple[str, float, float]] = []     # (what, wall, sim s)
    sp = specs(cfg, work, None)
    t_end = cfg.sim_hours * 3600.0
    wall_end = time.monotonic() + cfg.wall_timeout_s
    try:
        lives["recorder"].append(start(sp["recorder"](work / "bags" / "part_00"), log))
        lives["recorder"][-1].bag = work / "bags" / "part_00"
        for name in ("ident", "control", "sim"):
            lives[name].append(start(sp[name], log))
        # (0) the 5.4 experiment: one plant at the nominal load, at the signals' rate
        say(f"graph up; 5.4 experiment at load {cfg.load} (then the chapter-3 baseline), "
            f"{cfg.sim_hours:g} sim h at <= {cfg.real_time_factor:g}x planned")
        if not wait_until(lambda: probe.got["plant"], timeout=min(900.0, cfg.wall_timeout_s), step=0.1):
            raise RuntimeError("no GeneralizedPlant from the experiment:\n" + log.getvalue()[-3000:])
        family = save_family(probe, work / "family.json")
        # (1) the chapter-3 baseline with the outer loop ACTIVE: its fuel path is inside the known loop of
        # ident's predictor (/gt/control/controller), so the first valid ACTIVE window becomes the baseline
        from graph_client import R_E_ACTIVE_PCT   # the amplitude the ACTIVE outer loop stays linear on
        probe.call(SetExcitation, "/gt/sim/set_excitation", enabled=True, r_e_amp_pct=R_E_ACTIVE_PCT)
        if not wait_until(lambda: (work / "baseline.json").exists(), timeout=min(900.0, cfg.wall_timeout_s), step=0.1):
            raise RuntimeError("no healthy baseline from the chapter-3 experiment:\n" + log.getvalue()[-3000:])
        events.append(("experiment_done", time.monotonic(), probe.sim_now()[0]))
        quiet = cfg.quiet_real_time_factor is None
        if not quiet:
            set_pace(probe, cfg.real_time_factor)
        sp = specs(cfg, work, family)
        plan = schedule(cfg, rng, probe.sim_now()[0], t_end)
        say(f"experiment done at {probe.sim_now()[0] / 3600.0:.2f} sim h; {len(plan)} events planned: "
            + ", ".join(f"{w}{':' + a if a else ''}@{t / 3600.0:.2f}h" for t, w, a in plan))
        tick = Progress(probe, lives, t_end)
        while plan and time.monotonic() < wall_end:
            t_sim = probe.sim_now()[0]
            sample_rss(lives, t_sim)
            tick(plan)
            if lives["sim"][-1].proc.poll() is not None:
                break
            if t_sim < plan[0][0]:
                time.sleep(0.2)
                continue
            _, what, arg = plan.pop(0)
            events.append((f"{what}:{arg}", time.monotonic(), t_sim))
            say(f"{what} {arg} at {t_sim / 3600.0:.2f} sim h")
            act(what, arg, lives, sp, probe, rng, work, log)
            if not quiet and all(w == "fault" for _, w, _ in plan):
                # the last kill or excursion is over: control ACTIVE again, then the quiet pace
                wait_until(lambda: control_active_since(probe, lives["control"][-1].started_wall), timeout=120.0,
                           step=0.1)
                set_pace(probe, cfg.quiet_real_time_factor)
                events.append(("quiet_pace", time.monotonic(), probe.sim_now()[0]))
                quiet = True
        # let the sim finish its duration (memory still sampled), then stop everything cleanly
        while (lives["sim"][-1].proc.poll() is None and probe.sim_now()[0] < t_end - 1.0
               and time.monotonic() < wall_end):
            sample_rss(lives, probe.sim_now()[0])
            tick(plan)
            time.sleep(0.5)
        say(f"run over at {probe.sim_now()[0] / 3600.0:.2f} sim h (sim alive: {lives['sim'][-1].proc.poll() is None});"
            " draining the recorder, stopping the graph, reading the bags")
        sample_rss(lives, probe.sim_now()[0])
        sim_hours = probe.sim_now()[0] / 3600.0
        drain(probe)
    finally:
        for name in ("sim", "ident", "control", "recorder"):   # the recorder last: it writes what the others sent
            for life in lives[name]:
                life.stopped_wall = time.monotonic()
                life.launcher.stop(grace=10.0)
        probe.close()
        (work / "graph.log").write_text(log.getvalue())
    out = analyse(cfg, work, lives, events, probe, sim_hours)
    out["plot"] = str(plot(work, lives, events))
    (work / "result.json").write_text(json.dumps(out, indent=1))
    return out


#: the simulator's streams: once it has ended, their counts in the recorder's status stop growing when its
#: backlog is written (the other nodes go on publishing /diagnostics, and the controller its commands)
SIM_STREAMS = ("/gt/signals", "/gt/excitation", "/gt/truth")


def drain(probe: Probe, quiet_s: float = 5.0, limit_s: float = 120.0) -> None:
    """Wait until the recorder has written its backlog: its counts of the simulator's streams stop growing."""
    def counts():
        with probe.lock:
            rec = [v for _, name, _, _, v in probe.got["diag"][-20:] if name.startswith("/gt/recorder:")]
        return {k: v for k, v in rec[-1].items() if k in {f"count {t}" for t in SIM_STREAMS}} if rec else None

    end = time.monotonic() + limit_s
    last, since = counts(), time.monotonic()
    while time.monotonic() < end and time.monotonic() - since < quiet_s:
        time.sleep(0.5)
        now = counts()
        if now != last:
            last, since = now, time.monotonic()


def save_family(probe: Probe, path: Path) -> Path:
    from gt_control.node import record_from_msg
    from gt_control.plant_io import save_family as save

    with probe.lock:
        msgs = [m for _, m in probe.got["plant"]]
    save(path, [record_from_msg(m) for m in {round(m.load_fraction, 3): m for m in msgs}.values()])
    return path


def schedule(cfg: SoakConfig, rng: random.Random, t0: float, t_end: float) -> list[tuple[float, str, str]]:
    """Random simulated moments for the kills (ident, control, recorder in turn), the load excursions
    and the valve fault."""
    span = t_end - t0
    # kills in the first 70 % (events_until): a restarted node needs wall seconds to come up, many simulated
    # minutes here
    plan = [(t0 + rng.uniform(0.05, cfg.events_until) * span, "kill", ("ident", "control", "recorder")[i % 3])
            for i in range(cfg.kills)]
    plan += [(t0 + rng.uniform(0.1, cfg.events_until + 0.1) * span, "excursion", "") for _ in range(cfg.excursions)]
    plan.append((t0 + cfg.fault_at * span, "fault", ""))
    return sorted(plan)


def act(what: str, arg: str, lives, sp, probe: Probe, rng: random.Random, work: Path, log) -> None:
    from gt_interfaces.srv import SetFault, SetLoad

    if what == "fault":
        probe.call(SetFault, "/gt/sim/set_fault", enabled=True, scale=1.0)
    elif what == "excursion":
        # from ACTIVE (a FALLBACK episode to judge): a control incarnation restarted just before is let come up
        wait_until(lambda: control_active_since(probe, lives["control"][-1].started_wall), timeout=120.0, step=0.1)
        probe.call(SetLoad, "/gt/sim/set_load", load_fraction=0.8)
        t = probe.sim_now()[0]
        wait_until(lambda: probe.sim_now()[0] > t + 300.0, timeout=120.0, step=0.1)
        probe.call(SetLoad, "/gt/sim/set_load", load_fraction=float(dict(sp["control"].parameters)["nominal_load_fraction"]))
    elif what == "kill":
        lost = partner_lost_total(probe)
        kill9(lives[arg][-1])
        if arg == "control":
            # restarted only once the simulator has counted its lockstep partner lost: its free-run and the dead
            # command's ramp to zero are what the soak checks, and a controller back within the dead-partner time
            # (lockstep_timeout_s x lockstep_max_timeouts wall seconds) would skip them
            wait_until(lambda: partner_lost_total(probe) > lost, timeout=30.0, step=0.1)
        time.sleep(rng.uniform(0.5, 3.0))
        if arg == "recorder":
            out = work / "bags" / f"part_{len(lives['recorder']):02d}"
            lives["recorder"].append(start(sp["recorder"](out), log))
            lives["recorder"][-1].bag = out
        else:
            lives[arg].append(start(sp[arg], log))


def partner_lost_total(probe: Probe) -> int:
    """How often the simulator has counted its lockstep partner lost, by its newest /diagnostics (0 before any)."""
    with probe.lock:
        newest = next((v for _, name, _, _, v in reversed(probe.got["diag"]) if name.startswith("/gt/sim:")), {})
    return int(newest.get("partner_lost_total", 0))


def set_pace(probe: Probe, rtf: float) -> None:
    """The simulator's real_time_factor, set live (it applies it from its newest sample on)."""
    from rcl_interfaces.srv import SetParameters

    res = probe.call(SetParameters, "/gt/sim/set_parameters", parameters=parameter_msgs(real_time_factor=float(rtf)))
    if not res.results[0].successful:
        raise RuntimeError(f"the sim refused real_time_factor {rtf}: {res.results[0].reason}")
    say(f"pace {rtf:g}x from {probe.sim_now()[0] / 3600.0:.2f} sim h")


def control_active_since(probe: Probe, wall: float) -> bool:
    """The controller said ACTIVE on its status at or after the wall instant ``wall``."""
    from gt_interfaces.msg import ControllerStatus

    with probe.lock:
        return any(w >= wall and m.mode == ControllerStatus.MODE_ACTIVE for w, m in probe.got["status"][-50:])


def sample_rss(lives, t_sim: float) -> None:
    for group in lives.values():
        life = group[-1]
        if life.killed_wall is None and life.proc.poll() is None:
            life.rss.append((t_sim / 3600.0, rss_mb(life.proc.pid)))


# -- analysis ----------------------------------------------------------------------------------------
FLUSH_S = 1.0        # recorder flush_period_s: what a kill -9 may lose, wall seconds
WARMUP_H = 0.3      # simulated hours of each lifetime left out of the memory slope
MIN_SPAN_H = 1.0    # simulated hours a memory slope must span to be reported (else None)
MARGIN_WALL_S = 2.0  # + the wall->sim interpolation of the probe (sim diagnostics come at 1 Hz)


def _parts(lives) -> list:
    from gt_ident.bag import BagError, read_bag

    out = []
    for life in lives["recorder"]:
        try:
            out.append(read_bag(life.bag))
        except (BagError, OSError):
            out.append(None)
    return out


def _stream(bag, topic: str):
    if bag is None:
        return None
    got = [s for s in bag.streams if s.topic == topic]
    return got[0] if got else None


def _downtime(lives, parts, probe: Probe, topic: str) -> list[tuple[float, float]]:
    """Sim-time intervals in which the recorder could not have `topic`: kill (- flush) .. the first
    message of it in the next bag (its log time: the recorder's sim clock when it took it; what a
    transient-local publisher hands a new reader is logged then too)."""
    out = []
    for i, life in enumerate(lives["recorder"][:-1]):
        t0 = probe.sim_at(life.killed_wall - FLUSH_S - MARGIN_WALL_S)
        nxt = _stream(parts[i + 1], topic)
        t1 = float(nxt.log_time_ns.min()) * 1e-9 if nxt is not None and len(nxt) else math.inf
        out.append((t0, t1 + 1e-6))
    return out


def _inside(t: np.ndarray, spans: list[tuple[float, float]]) -> np.ndarray:
    m = np.zeros(t.shape, dtype=bool)
    for a, b in spans:
        m |= (t >= a) & (t <= b)
    return m


def _indexed(parts, topic: str) -> tuple[np.ndarray, np.ndarray, dict]:
    """Every recorded sample index of a per-sample topic (sorted, unique) with its stamp and fields."""
    idx, t, fields = [], [], {}
    for bag in parts:
        s = _stream(bag, topic)
        if s is None or s.index is None:
            continue
        idx.append(s.index)
        t.append(s.t)
        for k, v in s.fields.items():
            fields.setdefault(k, []).append(v)
    if not idx:
        return np.zeros(0, np.int64), np.zeros(0), {}
    i = np.concatenate(idx)
    order = np.argsort(i, kind="stable")
    i, first = np.unique(i[order], return_index=True)
    t = np.concatenate(t)[order][first]
    return i, t, {k: np.concatenate(v)[order][first] for k, v in fields.items()}


def lost_per_sample(parts, lives, probe: Probe, topic: str, dt: float, k_max: int) -> int:
    idx, t, _ = _indexed(parts, topic)
    if not idx.size:
        return k_max + 1
    missing = np.setdiff1d(np.arange(0, k_max + 1), idx)
    t_missing = t[0] + (missing - idx[0]) * dt      # stamps are k * dt (+ a constant)
    return int(np.count_nonzero(~_inside(t_missing, _downtime(lives, parts, probe, topic))))


def lost_outer_loop(parts, lives, probe: Probe, dt: float) -> int:
    """Command gaps that neither a recorder downtime nor a control kill explains (counted in samples)."""
    idx, t, _ = _indexed(parts, "/gt/outer_loop")
    if idx.size < 2:
        return 0
    down = _downtime(lives, parts, probe, "/gt/outer_loop")
    kills = [probe.sim_at(life.killed_wall) for life in lives["control"] if life.killed_wall is not None]
    margin = MARGIN_WALL_S * max(probe_rtf(probe), 1.0)
    lost = 0
    for j in np.nonzero(np.diff(idx) > 1)[0]:
        a, b = t[j], t[j + 1]
        if any(a - margin <= k <= b + margin for k in kills) or any(x <= b and a <= y for x, y in down):
            continue
        lost += int(idx[j + 1] - idx[j] - 1)
    return lost


def probe_rtf(probe: Probe) -> float:
    with probe.lock:
        pts = probe.sim_clock[-50:]
    if len(pts) < 2 or pts[-1][0] <= pts[0][0]:
        return 1.0
    return (pts[-1][1] - pts[0][1]) / (pts[-1][0] - pts[0][0])


def _stamp(m) -> float:
    return m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec


#: the low-rate topics the probe receives: (probe key, topic, key of a live message, key of bag row i)
LOW_RATE = (
    ("health", "/gt/ident/valve_health", lambda m: (m.window_start, m.window_end),
     lambda f, t, i: (int(f["window_start"][i]), int(f["window_end"][i]))),
    ("model", "/gt/ident/hammerstein", lambda m: (m.window_start, m.window_end),
     lambda f, t, i: (int(f["window_start"][i]), int(f["window_end"][i]))),
    ("plant", "/gt/ident/plant", lambda m: (round(m.load_fraction, 4), round(_stamp(m), 6)),
     lambda f, t, i: (round(float(f["load_fraction"][i]), 4), round(float(t[i]), 6))),
    ("status", "/gt/control/status", lambda m: round(_stamp(m), 6), lambda f, t, i: round(float(t[i]), 6)),
)


def _missing(live: list[tuple[float, object]], in_bag: set, down: list[tuple[float, float]], probe: Probe,
             end_wall: float) -> list:
    """Live (wall, key) pairs whose key no bag has, received outside the recorder's downtime (the wall
    time of receipt in simulated time) and before the last recorder was stopped (``end_wall``); returns
    their simulated times."""
    out = []
    for wall, key in live:
        if key in in_bag or wall >= end_wall:
            continue
        t = probe.sim_at(wall)
        if not _inside(np.array([t]), down)[0]:
            out.append(round(t, 2))
    return out


def _end_wall(lives) -> float:
    """When the last recorder began its clean stop (what comes after is not its to record)."""
    last = lives["recorder"][-1].stopped_wall if lives["recorder"] else None
    return last if last is not None else math.inf


def _diag_keys(folder: Path) -> set:
    """diag_key of every /diagnostics array in one bag (decoded: a status name list is not a field)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message

    from gt_ident.bag import BagError
    from gt_ident.bag.reader import index_bag, stream_messages

    try:
        return {diag_key(deserialize_message(m.data, DiagnosticArray))
                for m in stream_messages(index_bag(folder), ["/diagnostics"])}
    except (BagError, OSError):   # an unreadable bag has no keys: its messages count as lost
        return set()


def lost_low_rate(parts, lives, probe: Probe, detail: dict | None = None) -> dict[str, int]:
    """What the probe received live vs the bags, outside the recorder's downtime (the simulated times of
    the missing ones go to ``detail``): verdicts, models, plants, controller status, /diagnostics."""
    out = {}
    with probe.lock:
        got = {k: list(v) for k, v in probe.got.items()}
    for key, topic, live_key, bag_key in LOW_RATE:
        in_bag = set()
        for bag in parts:
            s = _stream(bag, topic)
            if s is not None:
                in_bag |= {bag_key(s.fields, s.t, i) for i in range(len(s))}
        down = _downtime(lives, parts, probe, topic)
        missing = _missing([(w, live_key(m)) for w, m in got[key]], in_bag, down, probe, _end_wall(lives))
        out[topic] = len(missing)
        if detail is not None and missing:
            detail[topic] = {"first_missing_sim_s": missing[:10], "downtime": [(round(a, 1), round(b, 1))
                                                                               for a, b in down]}
    in_bag = set().union(*(_diag_keys(life.bag) for life in lives["recorder"]))
    down = _downtime(lives, parts, probe, "/diagnostics")
    missing = _missing(got["diag_keys"], in_bag, down, probe, _end_wall(lives))
    out["/diagnostics"] = len(missing)
    if detail is not None and missing:
        detail["/diagnostics"] = {"first_missing_sim_s": missing[:10]}
    return out


def lost_commands(parts, lives, probe: Probe, detail: dict | None = None) -> int:
    """Outer-loop commands the probe received (transient-local: also a restarted controller's first
    ones) that no bag has, outside the recorder's downtime."""
    in_bag = set()
    for bag in parts:
        s = _stream(bag, "/gt/outer_loop")
        if s is not None and s.index is not None:
            in_bag |= set(zip(s.index.astype(np.int64).tolist(), np.round(s.t, 3).tolist()))
    with probe.lock:
        w, k, t = (np.frombuffer(a, dtype=a.typecode).copy() for a in probe.commands)
    live = [(float(wi), (int(ki), round(float(ti), 3))) for wi, ki, ti in zip(w, k, t)
            if (int(ki), round(float(ti), 3)) not in in_bag]          # only the candidates need the downtime
    missing = _missing(live, in_bag, _downtime(lives, parts, probe, "/gt/outer_loop"), probe, _end_wall(lives))
    if detail is not None:
        detail["/gt/outer_loop (probe)"] = {"received": int(len(w)), "missing": len(missing),
                                            "first_missing_sim_s": missing[:10]}
    return len(missing)


def rss_growth(lives, span: dict | None = None) -> dict[str, float]:
    """MB per simulated hour: least-squares slope over the longest lifetime, after a warm-up (its first
    20 % and at least its first WARMUP_H simulated hours: imports, first fits, DDS history filling);
    ``span`` gets the simulated hours each slope is taken over."""
    out = {}
    for name, group in lives.items():
        best = max(group, key=lambda life: (life.rss[-1][0] - life.rss[0][0]) if len(life.rss) > 1 else -1.0)
        pts = np.array(best.rss, dtype=float) if len(best.rss) >= 10 else np.zeros((0, 2))
        if pts.size:
            h0 = pts[0, 0] + max(WARMUP_H, 0.2 * np.ptp(pts[:, 0]))
            pts = pts[pts[:, 0] >= h0]
        pts = pts[np.isfinite(pts).all(axis=1)] if pts.size else pts
        if len(pts) < 5 or np.ptp(pts[:, 0]) <= 0:
            out[name] = math.nan
            continue
        if span is not None:
            span[name] = round(float(np.ptp(pts[:, 0])), 2)
        # a slope over less than MIN_SPAN_H simulated hours is mostly start-up noise: not reported
        out[name] = round(float(np.polyfit(pts[:, 0], pts[:, 1], 1)[0]), 3) if np.ptp(pts[:, 0]) >= MIN_SPAN_H else None
    return out


OUTER_LOOP_PERIOD_S = 0.1   # = gt_sim's profile models.outer_loop_period_s (control.yaml: 0 = the profile's)
RATE_MAX = (20.0, 20.0)     # = gt_control's rate_max default


def fallbacks(parts, dt: float, rate_max=RATE_MAX) -> tuple[int, int, list[dict]]:
    """Supervisor FALLBACK episodes in the recorded commands, the bumpless ones that came back, and
    each episode (first sample, samples, largest step per sample of fuel / VIGV, back to ACTIVE)."""
    from gt_interfaces.msg import OuterLoopCommand as C

    idx, _, f = _indexed(parts, "/gt/outer_loop")
    if not idx.size:
        return 0, 0, []
    mode, u = f["mode"].astype(int), np.stack([f["fuel_pct"], f["vigv_deg"]], axis=1)
    lim = np.array(rate_max) * dt * (1 + 1e-6) + 1e-9
    total = good = 0
    episodes = []
    i = 1
    while i < len(mode):
        if mode[i] == C.MODE_FALLBACK and mode[i - 1] == C.MODE_ACTIVE:
            total += 1
            j = i
            while j < len(mode) and mode[j] == C.MODE_FALLBACK:
                j += 1
            back = j < len(mode) and mode[j] == C.MODE_ACTIVE
            seg = slice(i - 1, min(j + 1, len(mode)))
            steps = np.abs(np.diff(u[seg], axis=0))[np.diff(idx[seg]) == 1]
            ok = back and bool(np.all(steps <= lim))
            good += int(ok)
            worst = steps.max(axis=0) if len(steps) else np.zeros(2)
            episodes.append({"sample": int(idx[i]), "samples": int(j - i), "max_step": [round(float(x), 4) for x in worst],
                             "back_active": bool(back), "bumpless": ok})
            i = j
        i += 1
    return total, good, episodes


def analyse(cfg: SoakConfig, work: Path, lives, events, probe: Probe, sim_hours: float) -> dict:
    from gt_interfaces.msg import ControllerStatus, ValveHealth

    dt = 1.0 / cfg.rate_hz
    parts = _parts(lives)
    sig_idx, sig_t, sig_f = _indexed(parts, "/gt/signals")
    summary = sim_summary(work)
    # every sample the simulator published (its own count), not just the last one recorded
    k_max = int(summary["samples"]) - 1 if "samples" in summary else (int(sig_idx.max()) if sig_idx.size else 0)
    lost_msgs = {topic: lost_per_sample(parts, lives, probe, topic, dt, k_max)
                 for topic in ("/gt/excitation", "/gt/truth")}
    lost_detail: dict = {}
    # gaps in the recorded sample indices that no kill explains, and what the probe got that no bag has
    gaps = lost_outer_loop(parts, lives, probe, dt)
    lost_msgs["/gt/outer_loop"] = max(gaps, lost_commands(parts, lives, probe, lost_detail))
    lost_detail["/gt/outer_loop (gaps)"] = gaps
    lost_msgs.update(lost_low_rate(parts, lives, probe, lost_detail))
    # the outer loop steps at its design period (the profile's outer_loop_period_s, the signals' rate for
    # gt_sim): its rate limits apply per controller step
    n_fb, n_fb_ok, episodes = fallbacks(parts, max(dt, OUTER_LOOP_PERIOD_S))
    with probe.lock:
        status = list(probe.got["status"])
        diags = list(probe.got["diag"])
        health = [m for _, m in probe.got["health"]]
    back_active = 0
    for life in lives["control"][1:]:
        end = life.killed_wall or math.inf
        back_active += any(life.started_wall <= w <= end and m.mode == ControllerStatus.MODE_ACTIVE for w, m in status)
    restored = []
    for life in lives["ident"][1:]:
        first = next((v for w, name, _, _, v in diags if name.startswith("/gt/ident:") and w >= life.started_wall), None)
        restored.append(first is not None and str(first.get("baseline", "")).startswith("loaded from"))
    # the fault is on from sample k_fault; a window is judged by the samples it holds
    t_fault = next((t for what, _, t in events if what.startswith("fault")), math.inf)
    k_fault = t_fault / dt + MARGIN_WALL_S * max(probe_rtf(probe), 1.0) / dt
    faults_after = sum(m.verdict == ValveHealth.VERDICT_FAULT and m.window_start >= k_fault for m in health)
    faults_before = sum(m.verdict == ValveHealth.VERDICT_FAULT and m.window_end < t_fault / dt - 1 for m in health)
    healthy_before = sum(m.verdict == ValveHealth.VERDICT_HEALTHY and m.window_end < t_fault / dt - 1 for m in health)
    # valve health across outer-loop redesigns: windows judged against a carried-over reference, and trusted
    # windows left unjudged because their design had none
    carried = sum(m.verdict in (ValveHealth.VERDICT_HEALTHY, ValveHealth.VERDICT_FAULT) and "carried over" in m.reason
                  for m in health)
    unjudged = sum(m.verdict == ValveHealth.VERDICT_INVALID and "set a baseline under this condition" in m.reason
                   for m in health)
    judged = sum(m.verdict in (ValveHealth.VERDICT_HEALTHY, ValveHealth.VERDICT_FAULT) for m in health)
    jumps = fuel_jumps(sig_idx, sig_t, sig_f, lives, probe)
    rss_span: dict[str, float] = {}
    if "sim_s" in summary:
        sim_hours = max(sim_hours, summary["sim_s"] / 3600.0)
    return {
        "sim_hours": round(sim_hours, 3),
        "lost_samples": lost_per_sample(parts, lives, probe, "/gt/signals", dt, k_max),
        "lost_messages": lost_msgs,
        "rss_growth_mb_per_sim_hour": rss_growth(lives, rss_span),
        "rss_slope_span_h": rss_span,
        "rss_mb": {k: round(g[-1].rss[-1][1], 1) if g[-1].rss else math.nan for k, g in lives.items()},
        "restarts": {k: len(g) - 1 for k, g in lives.items()},
        "fallbacks": n_fb, "fallbacks_bumpless": n_fb_ok, "control_back_active": back_active,
        "max_fuel_step_at_control_kill_pct": jumps[0], "fuel_step_p999_pct": jumps[1],
        "baseline_restored": bool(all(restored)) if restored else None,
        "fault_detected": bool(faults_after > 0), "false_fault_verdicts": int(faults_before),
        "healthy_before_fault": int(healthy_before),
        "verdicts": len(health), "judged_windows": int(judged), "judged_on_carried_reference": int(carried),
        "unjudged_other_design": int(unjudged), "samples": k_max + 1, "bags": len(parts),
        "sim_summary": summary,
        "fallback_episodes": episodes[:20],
        "lost_detail": lost_detail,
        "events": [(what, round(t, 1)) for what, _, t in events],
        "control_lives_sim_s": [(round(probe.sim_at(x.started_wall), 1), round(probe.sim_at(x.killed_wall), 1)
                                 if x.killed_wall else None) for x in lives["control"]],
    }


def fuel_jumps(idx, t, f, lives, probe: Probe) -> tuple[float, float]:
    """Largest sample-to-sample fuel demand change around a control kill, and its 99.9th percentile."""
    if idx.size < 3 or "fuel_demand_pct" not in f:
        return math.nan, math.nan
    ok = np.diff(idx) == 1
    step = np.abs(np.diff(f["fuel_demand_pct"]))[ok]
    ts = t[1:][ok]
    margin = 2.0 * MARGIN_WALL_S * max(probe_rtf(probe), 1.0)
    near = np.zeros(ts.shape, dtype=bool)
    for life in lives["control"]:
        if life.killed_wall is not None:
            k = probe.sim_at(life.killed_wall)
            near |= (ts >= k - margin) & (ts <= k + 4 * margin)
    worst = float(step[near].max()) if near.any() else math.nan
    return round(worst, 4), round(float(np.quantile(step, 0.999)), 4)


def sim_summary(work: Path) -> dict:
    for line in (work / "graph.log").read_text().splitlines():
        if "gt_sim finished: " in line:
            return json.loads(line.split("gt_sim finished: ", 1)[1])
    return {}


def plot(work: Path, lives, events) -> Path:
    """soak.png: RSS of every node lifetime over simulated hours, kills and the fault marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4.5))
    colors = {"sim": "tab:blue", "ident": "tab:green", "control": "tab:orange", "recorder": "tab:purple"}
    for name, group in lives.items():
        for i, life in enumerate(group):
            if len(life.rss) > 1:
                h, mb = zip(*life.rss)
                ax.plot(h, mb, color=colors[name], label=name if i == 0 else None)
    for what, _, t in events:
        if what.startswith(("kill", "fault")):
            ax.axvline(t / 3600.0, color="red" if what.startswith("fault") else "grey", lw=0.8, ls=":")
            ax.text(t / 3600.0, ax.get_ylim()[1], what.split(":")[-1] or "fault", rotation=90, va="top", fontsize=7)
    ax.set_xlabel("simulated time [h]")
    ax.set_ylabel("RSS [MB]")
    ax.set_title("Soak: node memory over simulated time (dotted: kill -9 + restart, red: valve fault on)")
    ax.legend(loc="lower right")
    fig.tight_layout()
    out = work / "soak.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
