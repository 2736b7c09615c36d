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
from dataclasses import dataclass, field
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
                 control: dict | None = None, dashboard_port: int | None = None):
        self.bag = run_dir / "bags" / name
        self.log = (run_dir / "logs" / f"{name}.log").open("w")
        nodes = [NodeSpec("recorder", "gt_ident", "recorder", ("recorder.yaml",), (("output", str(self.bag)),))]
        subs = 2  # recorder and control (+1 below: this client)
        if ident is not None:
            nodes.append(NodeSpec("ident", "gt_ident", "ident_node", ("ident.yaml",), tuple(ident.items())))
            subs += 1
        nodes.append(NodeSpec("control", "gt_control", "control_node", ("control.yaml",),
                              tuple((control or {}).items())))
        sim = {"real_time_factor": 0.0, "lockstep": True, "min_subscribers": subs + 1,
               "min_excitation_subscribers": 2 if ident is not None else 1, "min_truth_subscribers": 1, **sim}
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


# ---------------------------------------------------------------------------------------------
RATE_HZ = 10.0
STEP_SAMPLES = 600          # 60 s after a load step at 10 Hz


def stage_one_stream(run: Path, res: Results, dashboard_port: int) -> None:
    """Stages 1-4 on one 10 Hz graph: family, load steps off/on, valve monitoring with the loop ACTIVE.
    The dashboard node serves the live page meanwhile; its screenshot goes into the report."""
    say("stages 1-4 on ONE 10 Hz stream (unit_profile gt_sim; COBRA, outer loop and chapter 3 at 0.1 s)")
    ident = {"cobra_window": 3000, "window_length": 8192, "window_hop": 4096,
             "baseline_file": str(run / "valve_baseline.json")}
    sim = {"rate_hz": RATE_HZ, "load_fraction": LOADS[0], "seed": 1}
    with Stage(run, "1_one_stream", sim, ident=ident, dashboard_port=dashboard_port) as c:
        say(f"live dashboard: http://127.0.0.1:{dashboard_port}/")
        sig = _deep_signals(c)
        if attempt(res, "stage 1 (COBRA family)", stage_family, c, run, res):
            attempt(res, "stage 2 (load steps)", stage_control, c, res, sig)
            attempt(res, "stages 3-4 (valve health with the outer loop ACTIVE)", stage_valve, c, run, res)
        _dashboard_shot(f"http://127.0.0.1:{dashboard_port}/", run / "report" / "dashboard.png", res)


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
        assert c.set_load(load).success
        c.wait_samples(600, 120)
        assert c.set_excitation(True, fuel=0.05, vigv=0.05, load=0.05).success
        c.wait(lambda load=load: any(abs(p.load_fraction - load) < 0.03 for p in c.rx.plants), 300,
               f"the plant at load {load}")
        assert c.set_excitation(False).success
        p = [p for p in c.rx.plants if abs(p.load_fraction - load) < 0.03][-1]
        plants[load] = p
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
    c.wait(lambda: sum(h.verdict == ValveHealth.VERDICT_HEALTHY for h in win()[n0:]) >= 2, 300,
           "two healthy windows")
    onset = c.sample_index() + 1
    assert c.set_fault(True, 1.0).success
    say(f"  contamination on at sample {onset}")
    after = lambda: [h for h in c.rx.health if h.window_end >= onset]  # noqa: E731
    c.wait(lambda: any(h.verdict == ValveHealth.VERDICT_FAULT for h in after()), 300, "the fault verdict")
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
    from gt_control.evaluation import evaluate
    from gt_control.evaluation_report import write_report as control_report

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


def write_markdown(run: Path, res: Results, wall: float) -> Path:
    rep = run / "report"
    md = ["# gt demo report", "", f"Wall time: {wall:.0f} s. Everything below was measured in this run.", ""]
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
    if "ssi_output" in res.tables:
        md += ["", "## gt-ssi on the archive (stage 6)", "", "```", *res.tables["ssi_output"], "```"]
    md += ["", "## Figures", ""]
    md += [f"![{p.stem}]({p.relative_to(rep)})" for p in res.pngs if p.exists()]
    out = rep / "README.md"
    out.write_text("\n".join(md) + "\n")
    (rep / "figures.json").write_text(json.dumps(res.figures, indent=1, default=str))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(ROOT / "runs"), help="parent folder of the run folder")
    ap.add_argument("--stages", default="1567", help="which stages to run (digits; 1 = stages 1-4 on one stream)")
    ap.add_argument("--dashboard", action="store_true",
                    help="leave the dashboard page up at the end (on the recorded run) and print its URL")
    ap.add_argument("--dashboard-port", type=int, default=5006, help="port of the dashboard page (default 5006)")
    a = ap.parse_args(argv)
    run = Path(a.out) / time.strftime("demo_%Y%m%d_%H%M%S")
    for sub in ("report", "logs", "bags"):
        (run / sub).mkdir(parents=True, exist_ok=True)
    say(f"run folder {run}")
    res = Results()
    try:
        if any(d in a.stages for d in "1234"):
            attempt(res, "stages 1-4 (one stream)", stage_one_stream, run, res, a.dashboard_port)
        if "5" in a.stages:
            attempt(res, "stage 5 (bags)", stage_bags, run, res)
        if "6" in a.stages:
            attempt(res, "stage 6 (gt-ssi)", stage_ssi, run, res)
        if "7" in a.stages:
            attempt(res, "stage 7 (figures)", stage_offline_figures, run, res)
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
