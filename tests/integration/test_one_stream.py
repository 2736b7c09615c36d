"""One unit, one stream, both loops: on ONE live 10 Hz graph configured by gt_sim's unit profile,
COBRA identifies G_l at the signals' rate (0.1 s, the profile's models.cobra_period_s), the outer loop runs
at it (a command per sample, LTI between schedule points) and lowers the load-step peak, and the valve
monitoring (chapter 3 at 10 Hz) judges the valve while the outer loop is ACTIVE, with its fuel path
(/gt/control/controller) inside the known loop: HEALTHY before the contamination, FAULT after."""
from __future__ import annotations

import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from graph_client import R_E_ACTIVE_PCT, GraphClient, WaitTimeout
from gt_ident.online.pipeline import DEFAULT_MIN_PLANT_FIT_PCT
from gt_interfaces.msg import ControllerStatus, OuterController, OuterLoopCommand, TurbineSignals, ValveHealth
from rosharness import launch_graph

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
DEEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20000, reliability=ReliabilityPolicy.RELIABLE)
ONE_STREAM = ["sim.rate_hz:=10.0", "sim.load_fraction:=0.6", "sim.lockstep:=true", "sim.real_time_factor:=0.0",
              "sim.seed:=21", "ident.window_length:=4096", "ident.window_hop:=2048"]


def _wait_health(c: GraphClient, pred, timeout: float, what: str, seen) -> None:
    """c.wait for a valve-health condition; on timeout the verdicts seen so far, with their reasons."""
    try:
        c.wait(pred, timeout, what)
    except WaitTimeout as exc:
        with c.lock:
            got = [(h.window_start, h.verdict, h.reason) for h in seen()]
        raise AssertionError(f"{exc}; verdicts since then: {got}") from None


@pytest.fixture
def client():
    with GraphClient("test_one_stream") as c:
        yield c


def _step_peak(c: GraphClient, sig: dict, load: float, step: float, n: int = 400) -> float:
    """Peak |speed_ref - N_GP| in the n samples after a load step, from this test's own deep-queued
    subscription (the shared client may drop samples of an accelerated 10 Hz graph on a loaded machine)."""
    k0 = c.sample_index() + 1
    base = c.last_signal.load_fraction
    assert c.set_load(load + step).success
    found: list[int] = []

    def stepped() -> bool:
        ks = [k for k, m in list(sig.items()) if k >= k0 and abs(m.load_fraction - base) > abs(step) / 2]
        found[:] = [min(ks)] if ks else []
        return bool(ks)

    c.wait(stepped, 120, "the load step in the measurements")
    ks = range(found[0], found[0] + n)
    c.wait(lambda: all(k in sig for k in ks), 120, "the whole step response")
    return max(abs(sig[k].speed_ref_pct - sig[k].n_gp_pct) for k in ks)


def test_both_loops_on_one_10hz_stream(client):
    c = client
    cmds: dict[int, OuterLoopCommand] = {}

    def on_cmd(m: OuterLoopCommand) -> None:
        with c.lock:
            cmds.setdefault(m.sample_index, m)

    c.node.create_subscription(OuterLoopCommand, "/gt/outer_loop", on_cmd, QOS)
    sig: dict[int, TurbineSignals] = {}

    def on_sig(m: TurbineSignals) -> None:
        with c.lock:
            sig[m.sample_index] = m

    c.node.create_subscription(TurbineSignals, "/gt/signals", on_sig, DEEP)
    ctrl: list[OuterController] = []

    def on_ctrl(m: OuterController) -> None:
        with c.lock:
            ctrl.append(m)

    c.node.create_subscription(OuterController, "/gt/control/controller", on_ctrl, LATCHED)
    with launch_graph("gt.graph.yaml", ONE_STREAM) as run:
        for load in (0.6, 0.7):                       # two 5.4 experiments -> G_0.6, G_0.7 at 0.2 s
            c.identify_plant(load, settle_samples=300, timeout=240)
        assert all(abs(p.dt - 0.1) < 1e-9 for p in c.rx.plants), [p.dt for p in c.rx.plants]
        # z-fits at 0.1 s are 64-76 % typically, one plant of a CI run gave 49 %: what reaches the controller must
        # pass ident's own gate (stable, every validation fit >= cobra_min_fit_pct); the outer loop's effect on the
        # peaks below is the acceptance
        assert all(p.stable and min(p.fit_pct) >= DEFAULT_MIN_PLANT_FIT_PCT for p in c.rx.plants), \
            [(p.load_fraction, p.stable, p.max_abs_eig, list(p.fit_pct)) for p in c.rx.plants]
        # load step without, then with the outer loop
        assert c.set_load(0.6).success
        c.wait_samples(800, 60)
        peak_off = _step_peak(c, sig, 0.6, 0.05)
        assert c.set_load(0.6).success
        c.wait_samples(800, 60)
        assert c.enable_control(True).success
        c.wait(lambda: c.rx.status and c.rx.status[-1].mode == ControllerStatus.MODE_ACTIVE, 60, "ACTIVE")
        c.wait_samples(60, 30)
        peak_on = _step_peak(c, sig, 0.6, 0.05)
        assert ControllerStatus.MODE_ACTIVE in {s.mode for s in c.rx.status[-20:]}
        assert peak_on < 0.95 * peak_off, (peak_on, peak_off)
        # the controller runs at the signals' rate: a new command at every sample, and it says so
        with c.lock:
            act = sorted(k for k, m in cmds.items() if m.mode == OuterLoopCommand.MODE_ACTIVE)
            pairs = [(cmds[k], cmds[k + 1]) for k in act if k + 1 in cmds]
        changed = [a.sample_index for a, b in pairs if (a.fuel_pct, a.vigv_deg) != (b.fuel_pct, b.vigv_deg)]
        assert len(pairs) > 100 and len(changed) > 0.9 * len(pairs), (len(pairs), len(changed))
        assert ctrl and all(m.hold_factor == 1 and abs(m.dt - 0.1) < 1e-9 and m.n_x > 0 for m in ctrl), \
            [(m.hold_factor, m.dt) for m in ctrl]
        # valve monitoring while the outer loop is ACTIVE: chapter-3 excitation on, baseline, then the fault
        assert c.set_load(0.7).success
        c.wait_samples(300, 60)
        assert c.set_excitation(True, r_e=R_E_ACTIVE_PCT).success     # the ACTIVE outer loop stays linear on it
        k_on = c.sample_index() + 1
        after = lambda: [h for h in c.rx.health if h.window_start >= k_on]  # noqa: E731
        _wait_health(c, lambda: any(h.verdict == ValveHealth.VERDICT_NO_BASELINE for h in after()), 400,
                     "a valid window with the outer loop ACTIVE", after)
        r = c.set_baseline()
        assert r.success, r.message
        n0 = len(after())
        _wait_health(c, lambda: sum(h.verdict == ValveHealth.VERDICT_HEALTHY for h in after()[n0:]) >= 2, 400,
                     "two HEALTHY windows with the outer loop ACTIVE", lambda: after()[n0:])
        healthy = [h for h in after()[n0:] if h.verdict == ValveHealth.VERDICT_HEALTHY]
        assert all("inside the known loop" in h.reason for h in healthy), [h.reason for h in healthy]
        assert not any(h.verdict == ValveHealth.VERDICT_FAULT for h in after()), [h.reason for h in after()]
        onset = c.sample_index() + 1
        assert c.set_fault(True, 1.0).success
        faulty = lambda: [h for h in c.rx.health if h.window_start >= onset]  # noqa: E731
        _wait_health(c, lambda: any(h.verdict == ValveHealth.VERDICT_FAULT for h in faulty()), 400,
                     "a FAULT verdict with the outer loop ACTIVE", faulty)
        assert c.rx.status[-1].mode == ControllerStatus.MODE_ACTIVE, c.rx.status[-1].reason
        assert all(run.alive().values()), run.returncodes()
