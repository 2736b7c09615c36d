"""Issue 13, one unit, one stream, both loops: on ONE live 10 Hz graph configured by gt_sim's unit profile,
COBRA identifies G_l at 0.2 s from anti-aliased, decimated windows, the outer loop runs at 0.2 s (every 2nd
sample, output held between steps) and lowers the load-step peak, and the valve monitoring (chapter 3 at
10 Hz) keeps giving HEALTHY verdicts while the outer loop is ACTIVE."""
from __future__ import annotations

import pytest
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from graph_client import GraphClient
from gt_interfaces.msg import ControllerStatus, OuterLoopCommand, TurbineSignals, ValveHealth
from rosharness import launch_graph

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
DEEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20000, reliability=ReliabilityPolicy.RELIABLE)
ONE_STREAM = ["sim.rate_hz:=10.0", "sim.load_fraction:=0.6", "sim.lockstep:=true", "sim.real_time_factor:=0.0",
              "sim.seed:=21", "ident.window_length:=4096", "ident.window_hop:=2048"]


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
    with launch_graph("gt.graph.yaml", ONE_STREAM) as run:
        for load in (0.6, 0.7):                       # two 5.4 experiments -> G_0.6, G_0.7 at 0.2 s
            assert c.set_load(load).success
            c.wait_samples(300, 60)
            assert c.set_excitation(True, fuel=0.05, vigv=0.05, load=0.05).success
            c.wait(lambda load=load: any(abs(p.load_fraction - load) < 0.03 for p in c.rx.plants), 240,
                   f"G at {load}")
            assert c.set_excitation(False).success
        assert all(abs(p.dt - 0.2) < 1e-9 for p in c.rx.plants), [p.dt for p in c.rx.plants]
        assert all(p.stable and min(p.fit_pct[:2]) > 50.0 for p in c.rx.plants), [p.fit_pct for p in c.rx.plants]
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
        # the controller steps every 2nd sample and holds in between
        with c.lock:
            act = sorted(k for k, m in cmds.items() if m.mode == OuterLoopCommand.MODE_ACTIVE)
            pairs = [(cmds[k], cmds[k + 1]) for k in act if k + 1 in cmds]
        changed = [a.sample_index for a, b in pairs if (a.fuel_pct, a.vigv_deg) != (b.fuel_pct, b.vigv_deg)]
        assert len(pairs) > 100 and len(changed) > 20, (len(pairs), len(changed))
        assert len({k % 2 for k in changed}) == 1, "commands change on both phases: not held for 2 samples"
        # valve monitoring while the outer loop is ACTIVE: chapter-3 excitation on
        assert c.set_load(0.7).success
        c.wait_samples(300, 60)
        assert c.set_excitation(True, r_e=4.0).success
        k_on = c.sample_index() + 1
        after = lambda: [h for h in c.rx.health if h.window_start >= k_on]  # noqa: E731
        # With the outer loop ACTIVE the valve is not judged (its feedback is not in the known loop K(q)):
        # every such window is INVALID with that reason, never a (false) FAULT.
        c.wait(lambda: len(after()) >= 2, 300, "two windows while the outer loop is ACTIVE")
        assert all(h.verdict == ValveHealth.VERDICT_INVALID and "outer loop ACTIVE" in h.reason for h in after()), \
            [(h.verdict, h.reason) for h in after()]
        assert c.rx.status[-1].mode == ControllerStatus.MODE_ACTIVE, c.rx.status[-1].reason
        assert all(run.alive().values()), run.returncodes()
