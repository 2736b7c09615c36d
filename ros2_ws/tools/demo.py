#!/usr/bin/env python3
"""`make demo`: the whole gt loop, headless, lockstep, accelerated, with a report folder.

Stages 1-4 run on ONE live graph of separate processes over DDS with ONE 10 Hz stream, the nodes
configured by gt_sim's unit profile (started by the project launcher, every topic recorded to a rosbag2
MCAP bag by the recorder node); COBRA, the outer loop and chapter 3 all run at its 0.1 s (the profile's
models periods: the outer loop is then an LTI filter of the speed that the valve monitor puts in its known loop):
  1. identification experiments (5.4) at Omega-bar = 0.9 ... 0.4 -> COBRA plant family (gt_ident online)
  2. gt_control on that family -> 5 % load steps without and with the outer loop (peaks)
  3. with the outer loop ACTIVE (its fuel path inside the predictor's known loop): chapter-3 experiment at
     70 % load -> healthy Hammerstein baseline
  4. still ACTIVE: sulphur contamination (3.38) switched on -> valve fault flagged, detection delay
  5. the recorded bags read back (messages per topic, losses)
  6. gt-ssi on archival bags of three units (chapter 4)
  7. report: Markdown + PNG (figures of chapters 3-5) and a table of the measured numbers
  8. (only when asked: ``--stages 8``) the valve-health prognosis live: its own lockstep 10 Hz graph (sim, ident,
     control, recorder; the control node stays in BYPASS, the lockstep partner answering every sample), the
     chapter-3 experiment (r_e = U[-4, 4] %, 70 % load) from the start; the first valid window becomes the
     baseline (auto_baseline), after one HEALTHY window a growing deposit (3.38) is switched on (fault_scale 0
     + 0.025 per deposit day) compressed so that one deposit day passes per judged window: a window comes every
     hop samples (the profile's 8192-sample windows overlap by half), so 3600 / (4096 x 0.1 s) = 8.79 deposit
     days per sim hour;
     the ident node's horizon is its 14 days counted in deposit days. Every ValveHealth is kept until the true
     max |dPsi| (gt_sim.deposit_growth.true_max_dpsi at the scale of the schedule) has reached tau / 2 and
     three judged windows more (at most 20 wall minutes); the report gets the table per window, the crossing
     estimate's error and whether its interval holds the true crossing at the first window past tau / 2, and
     live_prognosis.png. Times are the node clock (sim time), compressed. The core searches the crossing
     interval on a grid of 0.18 node-clock days, more than this whole run: the live interval comes out as the
     estimate alone, so the same windows (the node's saved trend) also go through `prognosis.prognose` on a
     deposit-day clock after the run (``prognosis_deposit_clock_*``).
``--plant opcua`` runs stages 1-4 with the unit behind OPC UA instead (`OpcUaStage`): the plant emulator
(gt-opcua-plant, its own process without ROS, lockstep with gt's heartbeat at real-time factor 0) serves the
turbine on a free loopback port over a Basic256Sha256 SignAndEncrypt session, the unit's folder (certificates,
trust lists, users, passwords, profile) made in the run folder; the bridge takes the sim node's place, ident
models the offsets the plant applied, and the scenario calls go to the emulator's operator console
(`plant_operator`). The report names the connection and the chain's pace (samples per second).
Run outputs go to runs/<timestamp>/ (git-ignored); the report path is printed at the end.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
for p in (ROOT / "gt_sim", ROOT / "gt_ident", ROOT / "gt_control", ROOT / "ros2_ws" / "tools"):
    sys.path.insert(0, str(p))
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("ROS_DOMAIN_ID", str(10 + os.getpid() % 90))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import numpy as np  # noqa: E402

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from graph_client import R_E_ACTIVE_PCT, GraphClient, WaitTimeout  # noqa: E402
from gt_interfaces.msg import ControllerStatus, ValveHealth  # noqa: E402
from launcher import Graph, Launcher, NodeSpec  # noqa: E402

LOADS = (0.9, 0.8, 0.7, 0.6, 0.5, 0.4)
PLANTS = ("sim", "opcua")      # --plant: how stages 1-4 reach the unit
T0 = time.monotonic()


def say(msg: str) -> None:
    print(f"[demo {time.monotonic() - T0:6.1f} s] {msg}", flush=True)


@dataclass
class Results:
    """Everything measured, for the report table, and the goals a stage did not reach (stage -> why)."""

    figures: dict = field(default_factory=dict)
    tables: dict = field(default_factory=dict)
    pngs: list = field(default_factory=list)
    failed: dict = field(default_factory=dict)


class StageFailed(RuntimeError):
    """A stage could not reach its goal; the message says why (no traceback: it goes into the report)."""


#: what a stage can fail on: a bounded wait ran out, a service refused, the graph did not come up
STAGE_ERRORS = (WaitTimeout, StageFailed, AssertionError, RuntimeError)


def attempt(res: Results, name: str, fn, *args) -> bool:
    """Run one stage; a goal it cannot reach is said (and kept for the report), not raised."""
    try:
        fn(*args)
        return True
    except STAGE_ERRORS as exc:
        why = str(exc) or f"{type(exc).__name__} (a service refused its request)"
        res.failed[name] = why
        say(f"{name}: goal not reached: {why}")
        return False


class Stage:
    """A graph run: sim + ident + control + recorder, with a client; stopped by pid on exit."""

    def __init__(self, run_dir: Path, name: str, sim: dict, ident: dict | None = None,
                 control: dict | None = None, dashboard_port: int | None = None, record: bool = True):
        self.bag = run_dir / "bags" / name
        self.log = (run_dir / "logs" / f"{name}.log").open("w")
        nodes = []
        if record:
            nodes.append(NodeSpec("recorder", "gt_ident", "recorder", ("recorder.yaml",),
                                  (("output", str(self.bag)),)))
        subs = 1 + int(record)  # control and the recorder (+1 below: this client)
        if ident is not None:
            nodes.append(NodeSpec("ident", "gt_ident", "ident_node", ("ident.yaml",), tuple(ident.items())))
            subs += 1
        nodes.append(NodeSpec("control", "gt_control", "control_node", ("control.yaml",),
                              tuple((control or {}).items())))
        sim = {"real_time_factor": 0.0, "lockstep": True, "min_subscribers": subs + 1,
               "min_excitation_subscribers": int(record) + int(ident is not None),
               "min_truth_subscribers": int(record), **sim}
        nodes.insert(0, NodeSpec("sim", "gt_sim", "sim_node", ("sim.yaml",), tuple(sim.items())))
        if dashboard_port is not None:      # the operator's page on the same graph
            nodes.append(NodeSpec("dashboard", "gt_ident", "dashboard", ("dashboard.yaml",),
                                  (("port", dashboard_port),)))
        self.launcher = Launcher(Graph("/gt", True, tuple(nodes)), out=self.log)
        self.client: GraphClient | None = None

    def __enter__(self) -> GraphClient:
        self.client = GraphClient("demo_client")
        self.launcher.start()
        if not self.launcher.wait_ready(60.0):
            self.__exit__(None, None, None)
            raise RuntimeError(f"graph did not come up; see {self.log.name}")
        return self.client

    def __exit__(self, *exc) -> None:
        self.launcher.stop()
        if self.client is not None:
            self.client.close()
        self.log.close()


class OpcUaStage:
    """The same graph with the unit served over OPC UA: the plant emulator (gt_sim's turbine behind a secured
    asyncua server, its own process, no ROS; lockstep with gt's heartbeat at real-time factor 0, its operator
    console on stdin) on a free loopback port, its unit folder (certificates, users, passwords, profile) made
    by `gt_sim.plant_setup.make_emulated_unit` in the run folder, and the unit's OPC UA graph
    (gt_bringup/launch/gt_opcua.graph.yaml: the bridge instead of the sim node, ident on the offsets the plant
    applied, control; + recorder and dashboard). The client's scenario calls go to the emulator's console
    (`plant_operator.OperatedClient`); everything is stopped by pid on exit, the bridge first (it writes zero
    offsets to the plant), then the emulator (its run's figures go to ``figures``)."""

    GRAPH = ROOT / "gt_bringup" / "launch" / "gt_opcua.graph.yaml"
    EMULATOR = ROOT / "ros2_ws" / "install" / "gt_sim" / "lib" / "gt_sim" / "opcua_plant"
    START_TIMEOUT_S = 180.0        # the emulator waits this long for the bridge's first heartbeat
    #: the stages' waits are sized for the sim graph (about 250 samples/s on 2 busy cores); the OPC UA chain
    #: (a Publish, a Read and a Write round trip per lockstep sample) delivers 40-80: their bounds x this
    WAIT_SCALE = 5.0

    def __init__(self, run_dir: Path, name: str, load: float, seed: int, ident: dict,
                 dashboard_port: int | None = None):
        from gt_sim.plant_setup import make_emulated_unit
        from launcher import load_graph
        from plant_operator import free_port

        self.bag = run_dir / "bags" / name
        self.log = (run_dir / "logs" / f"{name}.log").open("w")
        self.unit = make_emulated_unit(run_dir / "plant", free_port())
        self.load, self.seed = load, seed
        overrides = [f"ident.{k}:={v}" for k, v in ident.items()]
        if dashboard_port is not None:
            overrides.append(f"dashboard.port:={dashboard_port}")
        graph = load_graph(self.GRAPH, overrides, unit_profile=str(self.unit.profile), record=str(self.bag),
                           dashboard=dashboard_port is not None)
        self.launcher = Launcher(graph, out=self.log)
        self.client: GraphClient | None = None
        self.emulator = None
        self.summary: dict = {}

    @property
    def connection(self) -> str:
        from gt_unit.profile import load_profile

        sec = load_profile(self.unit.profile).opcua
        return f"OPC UA {sec.mode} at {sec.endpoint}, policy {sec.policy}, user {sec.user.name}"

    def __enter__(self):
        """The graph first, then the emulator once every node and this client take /gt/signals (as the sim
        node waits for its readers): the plant's first sample reaches them all, and the bridge, which
        retries its connection with backoff meanwhile, writes the heartbeat that starts the lockstep."""
        from plant_operator import OperatedClient, PlantConsoleError, start_emulator

        self.client = GraphClient("demo_client")
        self.launcher.start()
        if not self.launcher.wait_ready(60.0):
            self.__exit__(None, None, None)
            raise RuntimeError(f"graph did not come up; see {self.log.name}")
        readers = len(self.launcher.graph.nodes)      # every node but the bridge, and this client
        try:
            self.client.wait(lambda: self.client.node.count_subscribers("/gt/signals") >= readers, 60.0,
                             f"{readers} readers of /gt/signals")
        except WaitTimeout as exc:
            self.log.write(f"[demo] {exc}: the plant starts anyway\n")
        try:
            self.emulator = start_emulator(self.EMULATOR, self.unit, self.log, load=self.load, seed=self.seed,
                                           start_timeout_s=self.START_TIMEOUT_S)
            self.client.wait(lambda: self.client.last_signal is not None, 60.0, "the first signals from the bridge")
        except (PlantConsoleError, WaitTimeout) as exc:
            self.__exit__(None, None, None)
            raise RuntimeError(f"{exc}; see {self.log.name}") from None
        return OperatedClient(self.client, self.emulator.operator, self.WAIT_SCALE)

    def __exit__(self, *exc) -> None:
        self.launcher.stop()
        if self.emulator is not None:
            self.summary = self.emulator.stop()
            self.emulator = None
        if self.client is not None:
            self.client.close()
            self.client = None
        self.log.close()


# ---------------------------------------------------------------------------------------------
RATE_HZ = 10.0
STEP_SAMPLES = 600          # 60 s after a load step at 10 Hz


def stage_one_stream(run: Path, res: Results, dashboard_port: int, plant: str = "sim") -> None:
    """Stages 1-4 on one 10 Hz graph: family, load steps off/on, valve monitoring with the loop ACTIVE.
    The dashboard node serves the live page meanwhile; its screenshot goes into the report. ``plant``: "sim"
    (the sim node on the graph) or "opcua" (the emulator over a SignAndEncrypt session, `OpcUaStage`)."""
    ident = {"cobra_window": 3000, "window_length": 8192, "window_hop": 4096,
             "baseline_file": str(run / "valve_baseline.json")}
    if plant == "opcua":
        return _one_stream_opcua(run, res, dashboard_port, ident)
    say("stages 1-4 on ONE 10 Hz stream (unit_profile gt_sim; COBRA, outer loop and chapter 3 at 0.1 s)")
    res.figures["plant_connection"] = "sim graph (gt_sim sim_node, lockstep over DDS)"
    sim = {"rate_hz": RATE_HZ, "load_fraction": LOADS[0], "seed": 1}
    with Stage(run, "1_one_stream", sim, ident=ident, dashboard_port=dashboard_port) as c:
        say(f"live dashboard: http://127.0.0.1:{dashboard_port}/")
        _stages_1_to_4(c, run, res, dashboard_port)


def _stages_1_to_4(c: GraphClient, run: Path, res: Results, dashboard_port: int) -> None:
    sig = _deep_signals(c)
    if attempt(res, "stage 1 (COBRA family)", stage_family, c, run, res):
        attempt(res, "stage 2 (load steps)", stage_control, c, res, sig)
        attempt(res, "stages 3-4 (valve health with the outer loop ACTIVE)", stage_valve, c, run, res)
    _dashboard_shot(f"http://127.0.0.1:{dashboard_port}/", run / "report" / "dashboard.png", res)


def _one_stream_opcua(run: Path, res: Results, dashboard_port: int, ident: dict) -> None:
    """Stages 1-4 with the unit over OPC UA (`OpcUaStage`); the connection, the chain's pace and the
    bridge's counters go into the report."""
    try:
        stage = OpcUaStage(run, "1_one_stream", LOADS[0], 1, ident, dashboard_port)
    except (ValueError, OSError) as exc:      # GtError (PlantError, GraphError, ...) are ValueErrors
        raise StageFailed(f"the emulated unit could not be set up: {exc}") from None
    res.figures["plant_connection"] = stage.connection
    say(f"stages 1-4 on ONE 10 Hz stream over {stage.connection} (emulator in lockstep at real-time factor 0; "
        "COBRA, outer loop and chapter 3 at 0.1 s)")
    t0 = time.monotonic()
    try:
        with stage as c:
            say(f"live dashboard: http://127.0.0.1:{dashboard_port}/")
            k0 = c.sample_index()
            try:
                _stages_1_to_4(c, run, res, dashboard_port)
            finally:
                n, wall = c.sample_index() - k0, time.monotonic() - t0
                res.figures["opcua_chain_samples_per_s"] = round(n / wall, 1) if wall > 0 else None
                res.figures.update(_bridge_figures(c.diagnostic_values("plant connection")))
    finally:
        s = stage.summary
        if s:      # (its own samples per second count the free run after the bridge stopped too)
            res.figures.update({"opcua_plant_lockstep_timeouts": s.get("lockstep_timeouts"),
                                "opcua_plant_gate_drops": s.get("gate_drops")})


def _bridge_figures(values: dict | None) -> dict:
    """The bridge's /diagnostics counters the report keeps (connection, samples, gaps, command steps)."""
    if not values:
        return {"opcua_bridge": "no /diagnostics from the bridge"}
    keys = ("connects", "reconnects", "samples", "bad_samples", "gaps", "gap_samples", "torn_reads", "steps",
            "held_steps", "write_failures", "clamps", "refused_requests", "stale_requests", "drops", "alarms",
            "plant_alarms")
    return {f"opcua_bridge_{k}": values.get(k) for k in keys}


def _dashboard_shot(url: str, path: Path, res: Results) -> None:
    """A screenshot of the live page in headless Chromium (skipped with a note where there is none)."""
    sys.path.insert(0, str(ROOT / "tests"))
    try:
        from browser import browser_page, chromium_path, wait_page_ready
    except ImportError as exc:
        res.figures["dashboard_screenshot"] = f"skipped ({exc})"
        return
    chromium = chromium_path()
    if chromium is None:
        res.figures["dashboard_screenshot"] = "skipped (no chromium on this machine)"
        return
    try:
        with browser_page(chromium, height=1700) as page:
            page.goto(url, timeout=60000)
            wait_page_ready(page, 90000)
            time.sleep(2.0)
            page.screenshot(path=str(path), animations="disabled", timeout=120000)
        res.pngs.append(path)
        res.figures["dashboard_screenshot"] = str(path.name)
    except Exception as exc:  # noqa: BLE001 - a screenshot never fails the demo
        res.figures["dashboard_screenshot"] = f"failed ({exc.__class__.__name__}: {str(exc)[:120]})"


def serve_dashboard(bag: Path, port: int) -> None:
    """Leave the page up on the recorded bag of stages 1-4 until Ctrl-C (``--dashboard``)."""
    from gt_ident.dashboard.offline import load_bag
    from gt_ident.dashboard.server import serve
    from gt_ident.dashboard.state import DashboardState

    state = DashboardState(max_samples=20000, max_events=20000)
    load_bag(bag, state)
    server = serve(state, port=port, source=f"bag {bag}", window_s=1e9, max_rows=20000)
    say(f"dashboard (recorded run): {server.url}  - Ctrl-C to stop")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()


def _deep_signals(c: GraphClient) -> dict:
    """/gt/signals into a deep reader queue: the shared client may drop samples of an accelerated 10 Hz
    graph on a loaded machine; the step responses must be complete."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from gt_interfaces.msg import TurbineSignals

    sig: dict = {}

    def on_sig(m) -> None:
        with c.lock:
            sig[m.sample_index] = (m.load_fraction, m.speed_ref_pct - m.n_gp_pct, m.t5_ref_k - m.t5_k)

    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20000, reliability=ReliabilityPolicy.RELIABLE)
    c.node.create_subscription(TurbineSignals, "/gt/signals", on_sig, qos)
    return sig


def _step_peaks(c: GraphClient, sig: dict, target: float, step: float) -> tuple[float, float]:
    """Peaks of |z1| (speed error, %) and |z2| (T5 error, K) in the STEP_SAMPLES after a load step."""
    k0 = c.sample_index() + 1
    base = c.last_signal.load_fraction
    assert c.set_load(target).success
    found: list[int] = []

    def stepped() -> bool:
        ks = [k for k, v in list(sig.items()) if k >= k0 and abs(v[0] - base) > abs(step) / 2]
        found[:] = [min(ks)] if ks else []
        return bool(ks)

    c.wait(stepped, 120, "the load step in the measurements")
    ks = range(found[0] - 4, found[0] + STEP_SAMPLES)
    c.wait(lambda: all(k in sig for k in ks), 120, "the whole step response")
    with c.lock:
        for k in [k for k in sig if k < found[0] - 10]:
            del sig[k]
        return max(abs(sig[k][1]) for k in ks), max(abs(sig[k][2]) for k in ks)


def stage_family(c: GraphClient, run: Path, res: Results) -> Path:
    say("stage 1: identification experiments (5.4) at loads 0.9 ... 0.4 -> COBRA family at 0.1 s")
    from gt_control.plant_io import PlantRecord, save_family

    plants = {}
    for load in LOADS:
        p = plants[load] = c.identify_plant(load, settle_samples=600, timeout=300)
        say(f"  G at {p.load_fraction:.3f}: n = {p.n_x}, dt {p.dt:g} s, stable {p.stable}, max|eig| "
            f"{p.max_abs_eig:.3f}, fit z = {p.fit_pct[0]:.1f} / {p.fit_pct[1]:.1f} %")
    recs = [PlantRecord(**{k: getattr(p, k) for k in PlantRecord.__dataclass_fields__}) for p in plants.values()]
    path = run / "plants.json"
    save_family(path, recs)
    res.tables["family"] = [(p.load_fraction, p.n_x, p.stable, p.max_abs_eig, p.fit_pct[0], p.fit_pct[1])
                            for p in plants.values()]
    res.figures["one_stream_rate_hz"] = RATE_HZ
    res.figures["cobra_model_dt_s"] = sorted({round(p.dt, 6) for p in plants.values()})
    return path


def stage_valve(c: GraphClient, run: Path, res: Results) -> None:
    say("stage 3-4: chapter-3 experiment at 70 % -> baseline, then contamination onset, on the same stream with "
        "the outer loop ACTIVE (its fuel path, /gt/control/controller, inside the known loop of the predictor)")
    assert c.set_load(0.7).success
    assert c.enable_control(True).success
    c.wait(lambda: c.rx.status and c.rx.status[-1].mode == ControllerStatus.MODE_ACTIVE, 120, "ACTIVE at 0.7")
    c.wait_samples(600, 120)
    n_status = len(c.rx.status)
    assert c.set_excitation(True, r_e=R_E_ACTIVE_PCT).success   # an amplitude the ACTIVE outer loop stays linear on
    k_on = c.sample_index() + 1
    win = lambda: [h for h in c.rx.health if h.window_start >= k_on]  # noqa: E731
    try:
        c.wait(lambda: any(h.verdict == ValveHealth.VERDICT_NO_BASELINE for h in win()), 300,
               "the first valid Hammerstein model")
    except WaitTimeout as exc:
        raise StageFailed(f"{exc}: {_invalid_note(win())}") from None
    r = c.set_baseline()
    say(f"  baseline: {r.message}")
    n0 = len(win())
    try:
        c.wait(lambda: sum(h.verdict == ValveHealth.VERDICT_HEALTHY for h in win()[n0:]) >= 2, 300,
               "two healthy windows")
    except WaitTimeout as exc:
        raise StageFailed(f"{exc}: {_invalid_note(win()[n0:])}") from None
    onset = c.sample_index() + 1
    assert c.set_fault(True, 1.0).success
    say(f"  contamination on at sample {onset}")
    res.figures["valve_healthy_windows_false_alarms"] = sum(h.verdict == ValveHealth.VERDICT_FAULT for h in win())
    after = lambda: [h for h in c.rx.health if h.window_end >= onset]  # noqa: E731
    try:
        c.wait(lambda: any(h.verdict == ValveHealth.VERDICT_FAULT for h in after()), 300, "the fault verdict")
    except WaitTimeout as exc:
        raise StageFailed(f"{exc}: {_invalid_note(after())}") from None
    hs = after()
    i = next(i for i, h in enumerate(hs) if h.verdict == ValveHealth.VERDICT_FAULT)
    whole = [h for h in hs if h.window_start >= onset]
    j = next((i for i, h in enumerate(whole) if h.verdict == ValveHealth.VERDICT_FAULT), None)
    flagged = hs[i]
    healthy = [h for h in win() if h.verdict == ValveHealth.VERDICT_HEALTHY and h.window_end < onset]
    try:   # /diagnostics reports the newest window: a later INVALID one (WARN) may already follow the FAULT
        c.wait(lambda: (d := c.diagnostic("valve health")) is not None and d.level == DiagnosticStatus.ERROR, 20,
               "ERROR diagnostic")
    except WaitTimeout:
        say("  (the newest window after the FAULT is no longer a FAULT: /diagnostics is not ERROR now)")
    diag = c.diagnostic("valve health")
    models = list(c.rx.models)
    st = c.rx.status[n_status:]
    assert c.set_excitation(False).success and c.set_fault(False).success and c.enable_control(False).success
    res.figures.update({
        "valve_outer_loop_active_share": round(sum(s.mode == ControllerStatus.MODE_ACTIVE for s in st)
                                               / max(len(st), 1), 3),
        "valve_windows_judged_with_outer_loop_inside": sum("inside the known loop" in h.reason for h in win()),
        "valve_windows_invalid": sum(h.verdict == ValveHealth.VERDICT_INVALID for h in win()),
        "valve_vigv_limited_share_pct": _vigv_shares(win()),
        "valve_healthy_windows_false_alarms": sum(h.verdict == ValveHealth.VERDICT_FAULT for h in win()
                                                  if h.window_end < onset),
        "valve_healthy_max_abs_dpsi": max((h.max_abs_delta_psi for h in healthy), default=float("nan")),
        "valve_fault_max_abs_dpsi": flagged.max_abs_delta_psi,
        "valve_detection_delay_windows_since_onset": i + 1,
        "valve_detection_delay_windows_entirely_after_onset": None if j is None else j + 1,
        "valve_detection_delay_s": round((flagged.window_end - onset + 1) / RATE_HZ, 1),
        "valve_diagnostic_level": "?" if diag is None else {b"\x00": "OK", b"\x01": "WARN", b"\x02": "ERROR"}.get(
            bytes(diag.level), "?"),
        "hammerstein_fit_pct_last": round(models[-1].fit_pct, 2) if models else None,
        "hammerstein_iterations_last": int(models[-1].iterations) if models else None,
    })
    say(f"  FAULT flagged in window {flagged.window_start}..{flagged.window_end} "
        f"(max |dPsi| {flagged.max_abs_delta_psi:.4f} >= {flagged.tau}), {i + 1} window(s) after the onset; "
        f"outer loop ACTIVE in {res.figures['valve_outer_loop_active_share']:.0%} of the status messages")
    _plot_dpsi(run, healthy[-1] if healthy else None, flagged, res)


def _vigv_shares(windows: list) -> list:
    """Per window of the experiment, the share of samples [%] at which the outer loop's VIGV command sat at a
    limit, as ident's reason gives it (judged or refused)."""
    pat = re.compile(r"VIGV command at (?:a limit at|its limits \(.*?\) at) ([0-9.]+) %")
    return [float(m.group(1)) for h in windows if (m := pat.search(h.reason))]


def _invalid_note(windows: list) -> str:
    """What the windows of an experiment were judged, for a stage that did not get the verdict it waited for."""
    bad = [h for h in windows if h.verdict == ValveHealth.VERDICT_INVALID]
    if not bad:
        return f"{len(windows)} window(s) published since the experiment began, none INVALID"
    return f"{len(bad)} of {len(windows)} window(s) INVALID, the last one: {bad[-1].reason}"


def _plot_dpsi(run: Path, healthy, fault, res: Results) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for h, lab in ((healthy, "healthy window"), (fault, "first window flagged")):
        if h is not None and len(h.v):
            ax.plot(h.v, h.delta_psi, label=f"{lab} {h.window_start}..{h.window_end}")
    ax.axhline(-fault.tau, color="r", ls="--", lw=0.8, label="±τ")
    ax.axhline(fault.tau, color="r", ls="--", lw=0.8)
    ax.set_xlabel("w (normalised flow area)")
    ax.set_ylabel("ΔΨ(v)")
    ax.set_title("Valve health from the live graph (3.6.4)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = run / "report" / "live_delta_psi.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    res.pngs.append(out)


def stage_control(c: GraphClient, res: Results, sig: dict) -> None:
    say("stage 2: gt_control on the live family (0.1 s, a command per sample): 5 % load steps off / on")
    rows = []
    for load in sorted(LOADS):
        step = 0.05 if load <= 0.85 else -0.05
        peaks = []
        mode = None
        for enabled in (False, True):
            assert c.set_load(load).success
            c.wait_samples(1200, 120)
            if enabled:
                assert c.enable_control(True).success
                c.wait(lambda: c.rx.status and c.rx.status[-1].mode == ControllerStatus.MODE_ACTIVE, 60,
                       f"ACTIVE at {load}")
                c.wait_samples(50, 30)
            z1, z2 = _step_peaks(c, sig, load + step, step)
            peaks.append((z1, z2 if load + step > 0.5 else float("nan")))
            mode = c.rx.status[-1].mode if c.rx.status else None
            if enabled:
                assert c.enable_control(False).success
            with c.lock:
                c.rx.signals.clear()
        rows.append((load, step, *peaks[0], *peaks[1], mode == ControllerStatus.MODE_ACTIVE))
        say(f"  load {load:.1f}: |z1| {peaks[0][0]:.3f} -> {peaks[1][0]:.3f} %, "
            f"|z2| {peaks[0][1]:.2f} -> {peaks[1][1]:.2f} K")
    res.tables["control_live"] = rows
    note = c.enable_control(False).message          # "...; model: designed on 0.80 (family cost J ...) at ..."
    say(f"  {note}")
    st = c.rx.status[-1] if c.rx.status else None
    res.figures["outer_loop_design_load_fraction"] = round(st.design_load_fraction, 3) if st else None
    res.figures["outer_loop_design_note"] = note.split("model: ", 1)[-1]
    red1 = [1 - r[4] / r[2] for r in rows]
    red2 = [1 - r[5] / r[3] for r in rows if np.isfinite(r[3]) and r[3] > 0]
    res.figures.update({"live_speed_peak_reduction_mean": round(float(np.mean(red1)), 3),
                        "live_temp_peak_reduction_mean": round(float(np.mean(red2)), 3) if red2 else None,
                        "live_active_all_loads": all(r[6] for r in rows)})
    # the worst load, per channel: peak with the outer loop / peak of the existing controllers alone - 1
    # (> 0: that load got worse); T5 only where the step ends above 0.5 (below it the T5 loop is off its limit)
    worse1 = [r[4] / r[2] - 1 for r in rows]
    worse2 = [r[5] / r[3] - 1 for r in rows if np.isfinite(r[3]) and r[3] > 0]
    res.figures.update({"live_speed_worst_point_change": round(float(max(worse1)), 4),
                        "live_temp_worst_point_change": round(float(max(worse2)), 4) if worse2 else None})


def stage_bags(run: Path, res: Results) -> None:
    say("stage 5: the recorded bags, read back")
    from gt_ident.bag.reader import read_bag

    rows = []
    for bag in sorted((run / "bags").iterdir()):
        b = read_bag(bag, topics=["/gt/signals"])
        s = b.stream("/gt/signals")
        idx = s.index
        gaps = int(np.sum(np.diff(idx) != 1)) if idx is not None and len(idx) > 1 else 0
        size = sum(f.stat().st_size for f in bag.rglob("*") if f.is_file())
        rows.append((bag.name, len(s), gaps, len(b.losses), round(size / 2**20, 2)))
        say(f"  {bag.name}: {len(s)} signal samples, {gaps} index gaps, {len(b.losses)} losses, "
            f"{size / 2**20:.1f} MiB")
    res.tables["bags"] = rows


def stage_ssi(run: Path, res: Results) -> None:
    say("stage 6: gt-ssi on archival bags of three units (chapter 4)")
    arc = run / "archive"
    subprocess.run([sys.executable, "-m", "gt_ident.archive_bag", str(arc)], check=True, cwd=ROOT,
                   stdout=subprocess.DEVNULL)
    units = sorted(p for p in arc.iterdir() if p.is_dir())
    exe = ROOT / "ros2_ws" / "install" / "gt_ident" / "lib" / "gt_ident" / "gt-ssi"
    out = subprocess.run([str(exe), *map(str, units), "--inputs", "n_gp_pct,vigv_cmd_deg,lube_oil_pressure_kpa",
                          "--outputs", "t_brg23_k,t_gpthrust_k", "--order", "3", "--rows", "4", "--rtol", "0.025",
                          "--report", str(run / "report" / "ssi")], capture_output=True, text=True, cwd=ROOT)
    (run / "logs" / "gt-ssi.log").write_text(out.stdout + out.stderr)
    res.figures["gt_ssi_status"] = out.returncode
    res.tables["ssi_output"] = out.stdout.strip().splitlines()[-25:]
    say(f"  gt-ssi exit status {out.returncode} (0 = every unit identified)")


def stage_offline_figures(run: Path, res: Results) -> None:
    say("stage 7: figures of chapters 3-5")
    rep = run / "report"
    from gt_sim.report import write_report as sim_report

    res.pngs += [Path(p) for p in sim_report(rep / "sim")]
    res.pngs += _hammerstein_figures(rep / "hammerstein", res)
    from gt_ident.cobra.experiment import family_signals
    from gt_ident.cobra.report import write_report as cobra_report

    res.pngs += [Path(p) for p in cobra_report(family_signals(seed=0), rep / "cobra", orders=(6,))]
    from gt_bringup.evaluation import evaluate
    from gt_bringup.evaluation_report import write_report as control_report

    ev = evaluate(seed=0)
    control_report(ev, rep / "control")
    f = ev.figures()
    res.figures.update({k: f[k] for k in ("speed_peak_reduction_mean", "temp_peak_reduction_mean",
                                          "worst_point_change", "stable_all_loads") if k in f})
    res.pngs += sorted((rep / "control").glob("*.png"))
    res.pngs += sorted((rep / "ssi").glob("*.png")) if (rep / "ssi").exists() else []


def _hammerstein_figures(folder: Path, res: Results) -> list[Path]:
    """Figs 3.5-3.9 on gt_sim records (70 %, chapter-3 excitation, 10 Hz, N = 8192): healthy and (3.38)."""
    from hammerstein_figures import hammerstein_case

    case = hammerstein_case(folder)
    res.figures["fig3_9"] = case.summary
    return list(case.pngs)


# ---------------------------------------------------------------------------------------------
PROGNOSIS_LOAD = 0.7
PROGNOSIS_R_E_PCT = 4.0              # chapter 3: r_e = U[-4, 4] % on the speed reference (outer loop off)
PROGNOSIS_GROWTH_PER_DAY = 0.025     # (3.38) scale per deposit day: the dissertation's deposit (1) at day 40
PROGNOSIS_HORIZON_DEPOSIT_DAYS = 14.0  # the ident node's default planning horizon, counted in deposit days
PROGNOSIS_EXTRA_WINDOWS = 3          # judged windows taken after the first one whose truth reached tau / 2
PROGNOSIS_TIMEOUT_S = 1200.0         # wall seconds from the graph being up
VERDICT_NAME = {ValveHealth.VERDICT_HEALTHY: "HEALTHY", ValveHealth.VERDICT_FAULT: "FAULT",
                ValveHealth.VERDICT_NO_BASELINE: "NO_BASELINE", ValveHealth.VERDICT_INVALID: "INVALID"}
JUDGED = (ValveHealth.VERDICT_HEALTHY, ValveHealth.VERDICT_FAULT)


@dataclass(frozen=True)
class DepositSchedule:
    """The compressed growing deposit as the simulator runs it: the scale is growth * deposit days since t0
    [sim s], one deposit day lasting day_s sim seconds; the truth the prognosis is measured against."""

    t0: float
    day_s: float
    growth: float

    def days(self, t: float) -> float:
        return max(t - self.t0, 0.0) / self.day_s

    def scale(self, t: float) -> float:
        return self.growth * self.days(t)

    def true_max(self, v, t: float) -> float:
        from gt_sim.deposit_growth import true_max_dpsi

        return true_max_dpsi(np.asarray(v, dtype=float), self.scale(t))

    def crossing(self, v, tau: float) -> float:
        """Sim time at which the true max |dPsi| over the cells v reaches tau (linear growth: closed form)."""
        from gt_sim.deposit_growth import true_max_dpsi

        return self.t0 + tau / (true_max_dpsi(np.asarray(v, dtype=float), 1.0) * self.growth) * self.day_s


def _stamp_s(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def stage_prognosis(run: Path, res: Results) -> None:
    """Stage 8: the valve-health prognosis live on a compressed growing deposit (module docstring)."""
    from gt_unit.topics import resolve_profile

    prof = resolve_profile("gt_sim")
    dt, win, hop = prof.sample_period_s, prof.identification.window, prof.identification.hop
    # a judged window comes every hop samples (windows of `win` overlap by win - hop): one deposit day per hop
    day_s = hop * dt
    days_per_hour = 3600.0 / day_s
    horizon_days = PROGNOSIS_HORIZON_DEPOSIT_DAYS * day_s / 86400.0   # node-clock days
    say(f"stage 8: valve-health prognosis on a growing deposit (3.38), lockstep at {1 / dt:g} Hz, chapter-3 "
        f"r_e U[-{PROGNOSIS_R_E_PCT:g}, {PROGNOSIS_R_E_PCT:g}] % at {PROGNOSIS_LOAD:.0%} load; windows {win}, hop "
        f"{hop} -> one deposit day per judged window ({days_per_hour:.3f} deposit days per sim hour)")
    sim = {"rate_hz": 1.0 / dt, "load_fraction": PROGNOSIS_LOAD, "excitation_r_e_amp_pct": PROGNOSIS_R_E_PCT,
           "seed": 8}
    ident = {"window_length": win, "window_hop": hop, "auto_baseline": True, "cobra_enabled": False,
             "baseline_file": str(run / "prognosis_baseline.json"), "prognosis_horizon_days": horizon_days}
    wall0 = time.monotonic()
    with Stage(run, "8_prognosis", sim, ident=ident, record=True) as c:
        up = time.monotonic()
        deadline = up + PROGNOSIS_TIMEOUT_S
        got = _prognosis_run(c, deadline, day_s, days_per_hour)
        sim_diag = c.diagnostic_values("simulator") or {}
        ident_diag = c.diagnostic_values("valve health") or {}
        deposit = [d for d in c.diagnostic_history("simulator") if d.get("deposit_day")]
        run_s = time.monotonic() - up
    wall = time.monotonic() - wall0
    t0 = float(np.median([float(d["sim_time_s"]) - float(d["deposit_day"]) * day_s for d in deposit]))
    clock = DepositSchedule(t0, day_s, PROGNOSIS_GROWTH_PER_DAY)
    _prognosis_report(run, res, got, clock, dict(dt=dt, win=win, hop=hop, days_per_hour=days_per_hour,
                                                 horizon_days=horizon_days, wall=wall, run_s=run_s,
                                                 sim_diag=sim_diag, ident_diag=ident_diag))


@dataclass
class _PrognosisRun:
    health: list            # every ValveHealth after the baseline's, arrival order
    base: ValveHealth       # the window that became the baseline (NO_BASELINE, auto_baseline)
    k_on: int               # newest sample index the client had when the growth was switched on
    k_ref: int              # a sample index and its sim time: t(k) = t_ref + (k - k_ref) dt
    t_ref: float
    dt: float
    i_half: int | None      # index (in the judged windows) of the first one whose truth reached tau / 2

    def t_of(self, k: int) -> float:
        return self.t_ref + (k - self.k_ref) * self.dt

    @property
    def judged(self) -> list:
        return [h for h in self.health if h.verdict in JUDGED]


def _prognosis_run(c: GraphClient, deadline: float, day_s: float, days_per_hour: float) -> _PrognosisRun:
    """Baseline, then the growing deposit, then the judged windows until the truth passed tau / 2."""
    left = lambda: max(deadline - time.monotonic(), 1.0)  # noqa: E731

    def status() -> str:
        sd, idg = c.diagnostic_values("simulator") or {}, c.diagnostic_values("valve health") or {}
        with c.lock:
            hs = list(c.rx.health)
        judged = sum(h.verdict in JUDGED for h in hs)
        return (f"{len(hs)} ValveHealth messages ({judged} judged, "
                f"{sum(h.verdict == ValveHealth.VERDICT_INVALID for h in hs)} INVALID), sim at "
                f"{sd.get('sim_time_s', '?')} s ({sd.get('real_time_factor', '?')}x real time), deposit day "
                f"{sd.get('deposit_day', '-')}, scale {sd.get('fault_scale', '?')}, ident windows skipped busy "
                f"{idg.get('windows_skipped_busy', '?')}")

    def wait(pred, what: str) -> None:
        try:
            c.wait(pred, left(), what)
        except WaitTimeout as exc:
            raise StageFailed(f"{exc} (stage timeout {PROGNOSIS_TIMEOUT_S:.0f} s): {status()}") from None

    wait(lambda: c.last_signal is not None, "the first signal sample")
    with c.lock:
        k_ref, t_ref, dt = (int(c.last_signal.sample_index), _stamp_s(c.last_signal),
                            float(c.last_signal.sample_period_s))
    wait(lambda: any(h.verdict == ValveHealth.VERDICT_NO_BASELINE for h in c.rx.health),
         "the first valid window (auto_baseline)")
    with c.lock:
        base = next(h for h in c.rx.health if h.verdict == ValveHealth.VERDICT_NO_BASELINE)
    say(f"  baseline: window {base.window_start}..{base.window_end} (fit {base.fit_pct:.1f} %)")
    after = lambda: [h for h in c.rx.health if h.window_start > base.window_start]  # noqa: E731
    wait(lambda: any(h.verdict == ValveHealth.VERDICT_HEALTHY for h in after()), "a healthy window")
    h = next(h for h in after() if h.verdict == ValveHealth.VERDICT_HEALTHY)
    say(f"  healthy window {h.window_start}..{h.window_end}: max |dPsi| {h.max_abs_delta_psi:.4f} (tau {h.tau:g})")
    r = c.set_parameters("sim", fault_enabled=True, fault_scale=0.0, fault_growth_per_day=PROGNOSIS_GROWTH_PER_DAY,
                         fault_days_per_hour=days_per_hour)
    if not r.successful:
        raise StageFailed(f"the growing deposit was refused by the simulator: {r.reason}")
    k_on = c.sample_index()
    say(f"  growing deposit on near sample {k_on}: fault_scale 0 + {PROGNOSIS_GROWTH_PER_DAY} per deposit day, "
        f"{days_per_hour:.3f} deposit days per sim hour")
    wait(lambda: bool((c.diagnostic_values("simulator") or {}).get("deposit_day")), "the deposit's age on /diagnostics")
    d = c.diagnostic_values("simulator")
    clock = DepositSchedule(float(d["sim_time_s"]) - float(d["deposit_day"]) * day_s, day_s, PROGNOSIS_GROWTH_PER_DAY)
    got = _PrognosisRun([], base, k_on, k_ref, t_ref, dt, None)
    seen = [0]

    def done() -> bool:
        got.health = after()
        if len(c.rx.signals) > 5000:      # only the newest sample index is needed here
            newest = c.sample_index()
            for k in [k for k in c.rx.signals if k < newest - 1000]:
                del c.rx.signals[k]
        judged = got.judged
        for i in range(seen[0], len(judged)):
            h = judged[i]
            truth = clock.true_max(h.v, got.t_of(h.window_end))
            say(f"  window {h.window_start}..{h.window_end}: {VERDICT_NAME[h.verdict]}, max |dPsi| "
                f"{h.max_abs_delta_psi:.4f} (true {truth:.4f}), deposit day {clock.days(got.t_of(h.window_end)):.2f}, "
                f"trend {h.trend_status or '-'} ({h.trend_windows} windows)")
            if got.i_half is None and truth >= h.tau / 2:
                got.i_half = i
        seen[0] = len(judged)
        return got.i_half is not None and len(judged) > got.i_half + PROGNOSIS_EXTRA_WINDOWS

    wait(done, f"the judged windows until the true max |dPsi| reached tau/2 and {PROGNOSIS_EXTRA_WINDOWS} more")
    return got


def _prognosis_report(run: Path, res: Results, got: _PrognosisRun, clock: DepositSchedule, m: dict) -> None:
    """The table per window, the figures at the first window whose truth reached tau / 2, the PNG."""
    t0, day_s, fin = clock.t0, clock.day_s, np.isfinite
    rel = lambda t: t - t0 if fin(t) else t  # noqa: E731  (node-clock time -> sim s from the growth start)
    rows = []
    for h in got.health:
        t_end = got.t_of(h.window_end)
        judged = h.verdict in JUDGED
        truth = clock.true_max(h.v, t_end) if len(h.v) else float("nan")
        true_x = clock.crossing(h.v, h.tau) if len(h.v) else float("nan")
        rows.append(dict(window=f"{h.window_start}..{h.window_end}", t_end=rel(t_end), t_msg=rel(_stamp_s(h)),
                         day=clock.days(t_end), scale=clock.scale(t_end),
                         scale_mid=clock.scale(got.t_of((h.window_start + h.window_end) / 2)), true_max=truth,
                         max_abs=h.max_abs_delta_psi, verdict=VERDICT_NAME[h.verdict],
                         trend=h.trend_status or "-", n=int(h.trend_windows), crossing=rel(h.crossing_time),
                         lower=rel(h.crossing_lower), upper=rel(h.crossing_upper), true_crossing=rel(true_x),
                         judged=judged))
    res.tables["prognosis"] = rows
    judged = got.judged
    half = judged[got.i_half]
    tau = half.tau
    true_x = clock.crossing(half.v, tau)
    est, lo, hi = half.crossing_time, half.crossing_lower, half.crossing_upper
    last = judged[-1]
    lag = [_stamp_s(h) - got.t_of(h.window_end) for h in judged]
    sd, idg = m["sim_diag"], m["ident_diag"]
    f = {
        "prognosis_stage_wall_s": round(m["wall"], 1),
        "prognosis_graph_run_wall_s": round(m["run_s"], 1),
        "prognosis_sim_s": sd.get("sim_time_s"),
        "prognosis_real_time_factor": sd.get("real_time_factor"),
        "prognosis_window_hop_samples": f"{m['win']} / {m['hop']} (overlap {m['win'] - m['hop']})",
        "prognosis_judged_window_rate_set_by": f"the hop: a window every {m['hop']} samples = {day_s:g} sim s",
        "prognosis_deposit_days_per_sim_hour": round(m["days_per_hour"], 4),
        "prognosis_horizon_node_days": round(m["horizon_days"], 5),
        "prognosis_growth_start_sim_s": round(t0, 1),
        "prognosis_windows_after_baseline": len(got.health),
        "prognosis_windows_judged": len(judged),
        "prognosis_windows_invalid": sum(h.verdict == ValveHealth.VERDICT_INVALID for h in got.health),
        "prognosis_invalid_reasons": [f"{h.window_start}..{h.window_end}: {h.reason[:160]}" for h in got.health
                                      if h.verdict == ValveHealth.VERDICT_INVALID],
        "prognosis_ident_windows_skipped_busy": idg.get("windows_skipped_busy"),
        "prognosis_window_end_to_message_lag_sim_s": [round(float(np.min(lag)), 1), round(float(np.median(lag)), 1),
                                                      round(float(np.max(lag)), 1)],
        "prognosis_tau": tau,
        "prognosis_first_half_tau_window": f"{half.window_start}..{half.window_end}",
        "prognosis_first_half_tau_true_max_dpsi": round(clock.true_max(half.v, got.t_of(half.window_end)), 5),
        "prognosis_first_half_tau_measured_max_dpsi": round(half.max_abs_delta_psi, 5),
        "prognosis_first_half_tau_trend_status": half.trend_status,
        "prognosis_first_half_tau_trend_reason": half.trend_reason,
        "prognosis_first_half_tau_trend_windows": int(half.trend_windows),
        "prognosis_true_crossing_sim_s_from_growth": round(true_x - t0, 1),
        "prognosis_true_crossing_deposit_day": round((true_x - t0) / day_s, 2),
        "prognosis_crossing_estimate_sim_s_from_growth": round(est - t0, 1) if fin(est) else None,
        "prognosis_crossing_interval_sim_s_from_growth": ([round(lo - t0, 1), round(hi - t0, 1) if fin(hi) else "inf"]
                                                          if fin(lo) else None),
        "prognosis_crossing_level": half.trend_level,
        "prognosis_live_interval_width_sim_s": round(hi - lo, 1) if fin(lo) and fin(hi) else None,
        "prognosis_crossing_rel_error": (round((est - true_x) / (true_x - t0), 4) if fin(est) else None),
        "prognosis_crossing_error_deposit_days": round((est - true_x) / day_s, 2) if fin(est) else None,
        "prognosis_interval_holds_truth": bool(fin(lo) and lo <= true_x <= hi),
        "prognosis_lead_time_deposit_days": round((true_x - _stamp_s(half)) / day_s, 2),
        "prognosis_rate_per_deposit_day": (round(half.trend_rate_per_day * day_s / 86400.0, 5)
                                           if fin(half.trend_rate_per_day) else None),
        "prognosis_true_rate_per_deposit_day": round(clock.true_max(half.v, t0 + day_s), 5),
        "prognosis_last_window_crossing_rel_error": (round((last.crossing_time - clock.crossing(last.v, tau))
                                                           / (clock.crossing(last.v, tau) - t0), 4)
                                                     if fin(last.crossing_time) else None),
        "prognosis_last_window_interval_holds_truth": bool(fin(last.crossing_lower) and last.crossing_lower
                                                           <= clock.crossing(last.v, tau) <= last.crossing_upper),
        "prognosis_faults": sum(h.verdict == ValveHealth.VERDICT_FAULT for h in judged),
    }
    ratio = [(h.max_abs_delta_psi / clock.true_max(h.v, got.t_of(h.window_end)),
              h.max_abs_delta_psi / clock.true_max(h.v, got.t_of((h.window_start + h.window_end) / 2)))
             for h in judged if clock.true_max(h.v, got.t_of(h.window_start)) >= tau / 4]
    if ratio:
        f["prognosis_measured_over_true_max_dpsi_median_end_centre"] = [round(float(np.median([r[i] for r in ratio])),
                                                                              3) for i in (0, 1)]
    # what the trend's points are: a window's max |dPsi| follows the scale at its centre (half a window before
    # its end) and is stamped when its fit is published (the lag after the window end)
    frame = (half.window_end - half.window_start + 1) / 2 * got.dt + float(np.median(lag))
    f["prognosis_true_crossing_trend_frame_sim_s_from_growth"] = round(true_x - t0 + frame, 1)
    if fin(est):
        f["prognosis_crossing_rel_error_trend_frame"] = round((est - true_x - frame) / (true_x - t0 + frame), 4)
    f.update(_deposit_clock_check(run, half, clock, true_x))
    dc = f.pop("prognosis_deposit_clock_interval", None)
    res.figures.update(f)
    say(f"  at window {half.window_start}..{half.window_end} (truth {f['prognosis_first_half_tau_true_max_dpsi']} "
        f">= tau/2): crossing estimate {f['prognosis_crossing_estimate_sim_s_from_growth']} sim s after the growth "
        f"start, interval {f['prognosis_crossing_interval_sim_s_from_growth']}, truth "
        f"{f['prognosis_true_crossing_sim_s_from_growth']} s: relative error {f['prognosis_crossing_rel_error']}, "
        f"interval holds the truth: {f['prognosis_interval_holds_truth']}")
    _plot_prognosis(run, res, got, clock, half, m["days_per_hour"], dc)


def _deposit_clock_check(run: Path, half, clock: DepositSchedule, true_x: float) -> dict:
    """The same judged windows (the ident node's saved trend up to the window ``half``) through the same core,
    `prognosis.prognose`, with their times stretched to a deposit-day clock (one deposit day = one node-clock
    day, as on a unit in real time) and mapped back: whether the crossing interval holds the true crossing
    where the compression does not put the whole interval inside the core's search grid (offline, after the
    live run)."""
    from gt_ident.online.baseline import bridges_dir, load_trend
    from gt_ident.online.prognosis import DAY_S, PrognosisConfig, prognose

    samples, why = load_trend(bridges_dir(run / "prognosis_baseline.json"))
    upto = [s for s in samples if s.t <= _stamp_s(half) + 1e-6]
    if why or not upto:
        return {"prognosis_deposit_clock_check": f"not done: {why or 'no saved trend windows'}"}
    k, t0 = DAY_S / clock.day_s, clock.t0
    p = prognose([replace(s, t=t0 + (s.t - t0) * k) for s in upto],
                 PrognosisConfig(level=half.trend_level, horizon_s=PROGNOSIS_HORIZON_DEPOSIT_DAYS * DAY_S))
    fc = p.max_abs
    back = lambda z: t0 + (z - t0) / k if np.isfinite(z) else z  # noqa: E731
    est, lo, hi = back(fc.crossing_t), back(fc.lower_t), back(fc.upper_t)
    r = lambda z: round(z - t0, 1) if np.isfinite(z) else str(z)  # noqa: E731
    return {
        "prognosis_deposit_clock_windows": fc.n,
        "prognosis_deposit_clock_status": fc.status,
        "prognosis_deposit_clock_crossing_sim_s_from_growth": r(est),
        "prognosis_deposit_clock_interval_sim_s_from_growth": [r(lo), r(hi)],
        "prognosis_deposit_clock_rel_error": round((est - true_x) / (true_x - t0), 4) if np.isfinite(est) else None,
        "prognosis_deposit_clock_interval_holds_truth": bool(np.isfinite(lo) and lo <= true_x <= hi),
        "prognosis_deposit_clock_interval": (est, lo, hi),
    }


def _plot_prognosis(run: Path, res: Results, got: _PrognosisRun, clock: DepositSchedule, half, days_per_hour: float,
                    dc: tuple | None) -> None:
    import matplotlib.pyplot as plt

    t0, day_s = clock.t0, clock.day_s
    judged = got.judged
    last = judged[-1]
    fig, ax = plt.subplots(figsize=(9, 5))
    ft = np.asarray(half.forecast_t, dtype=float) - t0
    if ft.size:
        ax.fill_between(ft, half.forecast_lower, half.forecast_upper, color="tab:blue", alpha=0.18,
                        label=f"forecast cone at window {half.window_end} ({100 * half.trend_level:g} %)")
        ax.plot(ft, half.forecast_mean, color="tab:blue", lw=1.2, label="trend mean (same message)")
    lt = np.asarray(last.forecast_t, dtype=float) - t0
    if lt.size and last is not half:
        ax.plot(lt, last.forecast_mean, color="tab:purple", lw=0.9, ls="--", label="trend mean at the last window")
    t_end = np.array([got.t_of(h.window_end) for h in judged]) - t0
    t_msg = np.array([_stamp_s(h) for h in judged]) - t0
    y = np.array([h.max_abs_delta_psi for h in judged])
    fault = np.array([h.verdict == ValveHealth.VERDICT_FAULT for h in judged])
    ax.plot(t_msg[~fault], y[~fault], "o", color="k", ms=4, label="max |ΔΨ| per judged window (message time)")
    if fault.any():
        ax.plot(t_msg[fault], y[fault], "o", color="r", ms=5, label="FAULT windows")
    ax.plot(t_end, y, ".", color="0.6", ms=3, label="the same at the window end")
    true_x = clock.crossing(half.v, half.tau)
    xmax = max(float(np.nanmax(ft)) if ft.size else 0.0, true_x - t0, float(t_msg.max())) * 1.05
    tt = np.linspace(min(0.0, float(t_end.min())), xmax, 200)
    ax.plot(tt, [clock.true_max(half.v, t + t0) for t in tt], color="g", lw=1.0,
            label="true max |ΔΨ| (schedule, cells of that window)")
    ax.axhline(half.tau, color="r", ls="--", lw=0.8, label="τ")
    ax.axhline(half.tau / 2, color="r", ls=":", lw=0.6, label="τ/2")
    ax.axvline(true_x - t0, color="g", ls="--", lw=0.8, label="true crossing")
    if np.isfinite(half.crossing_time):
        hi = half.crossing_upper if np.isfinite(half.crossing_upper) else xmax + t0
        ax.errorbar([half.crossing_time - t0], [half.tau], xerr=[[half.crossing_time - half.crossing_lower],
                                                                 [hi - half.crossing_time]],
                    fmt="s", color="tab:blue", capsize=4, label="crossing estimate and interval")
    if dc is not None and all(np.isfinite(dc)):
        ax.errorbar([dc[0] - t0], [half.tau * 1.03], xerr=[[dc[0] - dc[1]], [dc[2] - dc[0]]], fmt="d",
                    color="tab:orange", capsize=4, label="same windows on a deposit-day clock (offline)")
    ax.set_xlim(min(0.0, float(t_end.min())) - 0.02 * xmax, xmax)
    ax.set_ylim(0.0, max(1.4 * half.tau, float(np.nanmax(y)) * 1.1))
    ax.set_xlabel(f"sim time since the growth start [s] (node clock, compressed: 1 sim hour = "
                  f"{days_per_hour:.3f} deposit days)")
    ax.set_ylabel("max |ΔΨ|")
    sec = ax.secondary_xaxis("top", functions=(lambda x: x / day_s, lambda d: d * day_s))
    sec.set_xlabel("deposit days")
    ax.set_title("Valve-health prognosis live on a growing deposit (3.38), lockstep graph")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    out = run / "report" / "live_prognosis.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    res.pngs.append(out)


def outcome_lines(res: Results) -> list[str]:
    """What stages 1-4 showed, one sentence each, from the measured numbers (nothing for a stage not run)."""
    f, out = res.figures, []
    fam = res.tables.get("family")
    if fam:
        stable = sum(bool(r[2]) for r in fam)
        out.append(f"COBRA family identified: {len(fam)} of {len(LOADS)} loads ({', '.join(f'{r[0]:.2f}' for r in fam)}), "
                   f"{stable} stable")
    rows = res.tables.get("control_live")
    if rows:
        lower = sum(r[4] < r[2] for r in rows)
        out.append(f"outer loop {'lowers' if lower == len(rows) else 'does not lower'} the speed peaks of the load "
                   f"steps: at {lower} of {len(rows)} loads (mean reduction "
                   f"{f.get('live_speed_peak_reduction_mean')}, worst load change "
                   f"{f.get('live_speed_worst_point_change')})")
        t5 = [r for r in rows if np.isfinite(r[3]) and r[3] > 0]
        low5 = sum(r[5] < r[3] for r in t5)
        out.append(f"outer loop {'lowers' if low5 == len(t5) else 'does not lower'} the T5 peaks: at {low5} of "
                   f"{len(t5)} loads above 0.5 (mean reduction {f.get('live_temp_peak_reduction_mean')}, worst load "
                   f"change {f.get('live_temp_worst_point_change')})")
    if "valve_detection_delay_s" in f:
        out.append(f"valve fault flagged {f['valve_detection_delay_s']} s after the contamination onset "
                   f"({f.get('valve_detection_delay_windows_since_onset')} window(s))")
    if "valve_healthy_windows_false_alarms" in f:
        n = f["valve_healthy_windows_false_alarms"]
        out.append("no false alarm on the healthy valve" if n == 0 else f"{n} false alarm(s) on the healthy valve")
    return out


def write_markdown(run: Path, res: Results, wall: float) -> Path:
    rep = run / "report"
    md = ["# gt demo report", "", f"Wall time: {wall:.0f} s. Everything below was measured in this run.", ""]
    if "plant_connection" in res.figures:
        md += [f"Plant connection (stages 1-4): {res.figures['plant_connection']}.", ""]
    outcome = outcome_lines(res)
    if outcome:
        md += ["## Outcome of stages 1-4", "", *[f"- {line}" for line in outcome], ""]
    if res.failed:
        md += ["## Goals not reached", "", "| stage | why |", "|---|---|"]
        md += [f"| {k} | {v} |" for k, v in res.failed.items()] + [""]
    md += ["## Measured numbers", "", "| figure | value |", "|---|---|"]
    md += [f"| {k} | {v} |" for k, v in res.figures.items()]
    if "family" in res.tables:
        md += ["", "## COBRA family identified online (stage 1)", "",
               "| Ω̄ | n | stable | max abs eig | fit z1 % | fit z2 % |", "|---|---|---|---|---|---|"]
        md += [f"| {a:.3f} | {n} | {s} | {e:.3f} | {f1:.1f} | {f2:.1f} |" for a, n, s, e, f1, f2 in res.tables["family"]]
    if "control_live" in res.tables:
        md += ["", "## Load steps on the one 10 Hz live graph (stage 2): peaks without / with the outer loop", "",
               "| Ω̄ | step | peak z1 off % | peak z2 off K | peak z1 on % | peak z2 on K | ACTIVE |",
               "|---|---|---|---|---|---|---|"]
        md += [f"| {r[0]:.1f} | {r[1]:+.2f} | {r[2]:.3f} | {r[3]:.2f} | {r[4]:.3f} | {r[5]:.2f} | {r[6]} |"
               for r in res.tables["control_live"]]
    if "bags" in res.tables:
        md += ["", "## Recorded bags (stage 5)", "", "| bag | signal samples | index gaps | losses | MiB |",
               "|---|---|---|---|---|"]
        md += [f"| {a} | {b} | {c} | {d} | {e} |" for a, b, c, d, e in res.tables["bags"]]
    if "prognosis" in res.tables:
        md += ["", "## Valve-health prognosis live on a growing deposit (stage 8)", "",
               "Times in sim seconds from the growth start (node clock; compressed: one deposit day per judged "
               f"window = {res.figures.get('prognosis_deposit_days_per_sim_hour')} deposit days per sim hour). "
               "Deposit day, scale and true max |ΔΨ| at the window end (schedule); true crossing from the "
               "window's cells; crossing and interval as the window's ValveHealth message gives them.", "",
               "| window | end s | msg s | deposit day | scale end (mid) | true max\\|ΔΨ\\| | max\\|ΔΨ\\| | verdict "
               "| trend (windows) | crossing s | interval s | true crossing s |",
               "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        g = lambda x: f"{x:.0f}" if np.isfinite(x) else ("inf" if x > 0 else "-")  # noqa: E731
        md += [f"| {r['window']} | {r['t_end']:.0f} | {r['t_msg']:.0f} | {r['day']:.2f} | {r['scale']:.3f} "
               f"({r['scale_mid']:.3f}) | {r['true_max']:.4f} | {r['max_abs']:.4f} | {r['verdict']} | {r['trend']} "
               f"({r['n']}) | {g(r['crossing'])} | {g(r['lower'])} .. {g(r['upper'])} | {g(r['true_crossing'])} |"
               for r in res.tables["prognosis"]]
        if res.figures.get("prognosis_live_interval_width_sim_s") == 0.0:
            md += ["", "The live crossing interval has zero width: the core looks for it on a grid of "
                   "3650 days / 20000 = 0.18 node-clock days (15768 sim s), and with this compression the whole "
                   "interval lies inside one grid step, so it is returned as the estimate alone. The "
                   "`prognosis_deposit_clock_*` figures run the same windows through the same core with their "
                   "times on a deposit-day clock (offline, after the run)."]
    if "ssi_output" in res.tables:
        md += ["", "## gt-ssi on the archive (stage 6)", "", "```", *res.tables["ssi_output"], "```"]
    md += ["", "## Figures", ""]
    md += [f"![{p.stem}]({p.relative_to(rep)})" for p in res.pngs if p.exists()]
    out = rep / "README.md"
    out.write_text("\n".join(md) + "\n")
    (rep / "figures.json").write_text(json.dumps(res.figures, indent=1, default=str))
    return out


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The demo's command line (argparse: a bad value is one usage line and exit 2)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(ROOT / "runs"), help="parent folder of the run folder")
    ap.add_argument("--stages", default="1567", help="which stages to run (digits; 1 = stages 1-4 on one stream; 8 is not run by default)")
    ap.add_argument("--dashboard", action="store_true",
                    help="leave the dashboard page up at the end (on the recorded run) and print its URL")
    ap.add_argument("--dashboard-port", type=int, default=5006, help="port of the dashboard page (default 5006)")
    ap.add_argument("--plant", choices=PLANTS, default="sim",
                    help="how stages 1-4 reach the unit: sim (the sim node on the graph, default) or opcua (the "
                    "plant emulator over a SignAndEncrypt OPC UA session on loopback, the bridge instead of the "
                    "sim node)")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    run = Path(a.out) / time.strftime("demo_%Y%m%d_%H%M%S")
    for sub in ("report", "logs", "bags"):
        (run / sub).mkdir(parents=True, exist_ok=True)
    say(f"run folder {run}")
    res = Results()
    try:
        if any(d in a.stages for d in "1234"):
            attempt(res, "stages 1-4 (one stream)", stage_one_stream, run, res, a.dashboard_port, a.plant)
        if "5" in a.stages:
            attempt(res, "stage 5 (bags)", stage_bags, run, res)
        if "6" in a.stages:
            attempt(res, "stage 6 (gt-ssi)", stage_ssi, run, res)
        if "7" in a.stages:
            attempt(res, "stage 7 (figures)", stage_offline_figures, run, res)
        if "8" in a.stages:
            attempt(res, "stage 8 (prognosis live)", stage_prognosis, run, res)
    finally:
        out = write_markdown(run, res, time.monotonic() - T0)
        say("summary: " + json.dumps(res.figures, default=str))
        say(f"report: {out}")
    for name, why in res.failed.items():
        print(f"demo: {name} did not reach its goal: {why}", file=sys.stderr)
    bag = run / "bags" / "1_one_stream"
    if a.dashboard and bag.exists():
        serve_dashboard(bag, a.dashboard_port)
    return 1 if res.failed else 0


if __name__ == "__main__":
    sys.exit(main())
