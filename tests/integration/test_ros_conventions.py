"""ROS conventions over real DDS, from a probe node with rclpy's parameter service clients: parameters
describe themselves, a set is applied (the running node changes) or refused with the reason, services
keep their parameters in step, the lockstep simulator survives a dead partner, /diagnostics stays at a
wall-clock rate, and every node ends with exit 0 and no traceback on SIGINT and SIGTERM."""
from __future__ import annotations

import math
import os
import re
import signal
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import DescribeParameters, GetParameters
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import SetBool

from gt_interfaces.msg import OuterLoopCommand, SimTruth, TurbineSignals
from gt_interfaces.srv import SetFault, SetLoad
from launcher import Graph, NodeSpec
from rosharness import call, launch_graph, launch_graphs, set_params, spin_until, wait_until
from ports import free_port as _free_port

# as deep as the sim's writer: at free-run speed on a loaded machine a 1000-deep reader here fell behind
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000, reliability=ReliabilityPolicy.RELIABLE)
SIM = NodeSpec("sim", "gt_sim", "sim_node", ("sim.yaml",), (("real_time_factor", 5.0),))
CONTROL = NodeSpec("control", "gt_control", "control_node", ("control.yaml",))
IDENT = NodeSpec("ident", "gt_ident", "ident_node", ("ident.yaml",))


def get_param(node, ex, target: str, name: str):
    v = call(node, ex, GetParameters, f"{target}/get_parameters", names=[name]).values[0]
    return Parameter.from_parameter_msg(ParameterMsg(name=name, value=v)).value


def describe(node, ex, target: str, name: str):
    return call(node, ex, DescribeParameters, f"{target}/describe_parameters", names=[name]).descriptors[0]


def rate(ex, got: list, seconds: float) -> float:
    """Messages per wall second that arrive in `got` over the next `seconds`."""
    n0, t0 = len(got), time.monotonic()
    spin_until(ex, lambda: False, timeout=seconds)
    return (len(got) - n0) / (time.monotonic() - t0)


def test_sim_parameters_applied_or_refused_with_reason(own_domain, probe):
    node, ex = probe
    sig: list[TurbineSignals] = []
    truth: list[SimTruth] = []
    node.create_subscription(TurbineSignals, "/gt/signals", sig.append, QOS)
    node.create_subscription(SimTruth, "/gt/truth", truth.append, QOS)
    with launch_graph(Graph("/gt", False, (SIM,))) as run:
        d = describe(node, ex, "/gt/sim", "rate_hz")
        assert d.read_only and "Hz" in d.description
        assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (4.0, 10.0)
        d = describe(node, ex, "/gt/sim", "load_fraction")
        assert not d.read_only and d.floating_point_range[0].to_value == 0.9

        # refused, each with its reason; nothing changes
        r = set_params(node, ex, "/gt/sim", rate_hz=5.0)[0]
        assert not r.successful and "read-only" in r.reason
        r = set_params(node, ex, "/gt/sim", load_fraction=5.0)[0]
        assert not r.successful and "out of range" in r.reason
        assert not set_params(node, ex, "/gt/sim", load_fraction=math.nan)[0].successful
        r = set_params(node, ex, "/gt/sim", load_fraction=1)[0]   # an integer for a double
        assert not r.successful and "type" in r.reason
        r = set_params(node, ex, "/gt/sim", use_sim_time=True)[0]
        assert not r.successful and "/clock" in r.reason
        r = set_params(node, ex, "/gt/sim", fault_kappa=[0.02])[0]   # 1 depth for 2 centres
        assert not r.successful and "fault" in r.reason
        assert get_param(node, ex, "/gt/sim", "load_fraction") == 0.7
        assert get_param(node, ex, "/gt/sim", "rate_hz") == 10.0

        # applied: the measured load of the running simulator moves (the signals, not the parameter)
        assert spin_until(ex, lambda: sig, timeout=20.0)
        assert abs(sig[-1].load_fraction - 0.7) < 0.005
        assert set_params(node, ex, "/gt/sim", load_fraction=0.55)[0].successful
        assert spin_until(ex, lambda: abs(sig[-1].load_fraction - 0.55) < 0.005, timeout=20.0)

        # the service keeps the parameter in step
        assert call(node, ex, SetLoad, "/gt/sim/set_load", load_fraction=0.65).success
        assert get_param(node, ex, "/gt/sim", "load_fraction") == pytest.approx(0.65)
        assert call(node, ex, SetFault, "/gt/sim/set_fault", enabled=True, scale=2.0).success
        assert get_param(node, ex, "/gt/sim", "fault_enabled") is True
        assert get_param(node, ex, "/gt/sim", "fault_scale") == pytest.approx(2.0)
        assert spin_until(ex, lambda: truth and truth[-1].fault_active and truth[-1].fault_scale == 2.0, 10.0)
        assert set_params(node, ex, "/gt/sim", fault_enabled=False)[0].successful
        assert spin_until(ex, lambda: not truth[-1].fault_active, timeout=10.0)

        # real_time_factor is live: 5x -> 20x gives ~4x the sample rate (10 Hz samples)
        slow = rate(ex, sig, 2.0)
        assert set_params(node, ex, "/gt/sim", real_time_factor=20.0)[0].successful
        spin_until(ex, lambda: False, timeout=0.5)
        fast = rate(ex, sig, 2.0)
        assert 35.0 < slow < 65.0 and 2.5 < fast / slow < 5.0, (slow, fast)
        assert run.alive() == {"sim": True}


def test_control_and_ident_parameters(own_domain, probe):
    node, ex = probe
    with launch_graph(Graph("/gt", True, (CONTROL, IDENT))):
        assert describe(node, ex, "/gt/control", "timeout_s").read_only
        r = set_params(node, ex, "/gt/control", timeout_s=2.0)[0]
        assert not r.successful and "read-only" in r.reason
        r = set_params(node, ex, "/gt/control", nominal_load_fraction=0.2)[0]
        assert not r.successful and "out of range" in r.reason
        assert set_params(node, ex, "/gt/control", enabled=True)[0].successful
        assert get_param(node, ex, "/gt/control", "enabled") is True
        assert call(node, ex, SetBool, "/gt/control/enable", data=False).success
        assert get_param(node, ex, "/gt/control", "enabled") is False   # ~/enable wrote it back
        r = set_params(node, ex, "/gt/ident", window_length=100)[0]
        assert not r.successful and "read-only" in r.reason
        r = set_params(node, ex, "/gt/ident", tau=-1.0)[0]
        assert not r.successful and "out of range" in r.reason
        assert set_params(node, ex, "/gt/ident", tau=0.05)[0].successful
        assert get_param(node, ex, "/gt/ident", "tau") == pytest.approx(0.05)
        # use_sim_time is theirs to follow (the supervisor and the windows run on the samples' stamps)
        assert set_params(node, ex, "/gt/ident", use_sim_time=False)[0].successful


def test_control_design_plant_follows_nominal_from_family(own_domain, probe):
    """The live family of a one-stream demo (tests/gt_control/data): the family cost chooses its 0.8 plant;
    nominal_from_family:=false redesigns on the 0.6 plant (nominal_load_fraction), as in the dissertation."""
    node, ex = probe
    family = Path(__file__).resolve().parents[1] / "gt_control" / "data" / "live_family_demo6.json"
    ctl = NodeSpec("control", "gt_control", "control_node", ("control.yaml",), (("model_file", str(family)),))
    note = lambda: call(node, ex, SetBool, "/gt/control/enable", data=False).message  # noqa: E731
    with launch_graph(Graph("/gt", True, (ctl,))):
        assert wait_until(lambda: "designed on" in note(), 60.0, step=0.5), note()
        assert re.search(r"designed on 0\.80 \(family cost J 0\.40: [0-9.]+, .*0\.80: 0\.469", note()), note()
        assert get_param(node, ex, "/gt/control", "nominal_from_family") is True
        assert set_params(node, ex, "/gt/control", nominal_from_family=False)[0].successful
        assert wait_until(lambda: "designed on 0.60 at" in note(), 60.0, step=0.5), note()


def _diag_of(arr: DiagnosticArray, prefix: str) -> dict | None:
    for st in arr.status:
        if st.name.startswith(prefix):
            return {"level": int.from_bytes(st.level, "little") if isinstance(st.level, bytes) else int(st.level),
                    "message": st.message, **{kv.key: kv.value for kv in st.values}}
    return None


def test_lockstep_dead_partner_free_runs_and_rejoins(own_domain, probe):
    """A probe is the lockstep partner; it goes silent, the sim free-runs with a WARN, it answers again
    and the sim is back in lockstep; /diagnostics stays at its wall-clock rate at ~100x real time."""
    node, ex = probe
    sig: list[TurbineSignals] = []
    diags: list[dict] = []
    answering = [True]
    pub = node.create_publisher(OuterLoopCommand, "/gt/outer_loop", QOS)

    def on_signal(m: TurbineSignals) -> None:
        sig.append(m)
        if answering[0]:
            pub.publish(OuterLoopCommand(sample_index=m.sample_index))

    def on_diag(arr: DiagnosticArray) -> None:
        d = _diag_of(arr, "/gt/sim:")
        if d is not None:   # the sim refuses use_sim_time: its stamps are the wall clock of publication
            diags.append({**d, "wall": time.monotonic(), "stamp": arr.header.stamp.sec + 1e-9 * arr.header.stamp.nanosec})

    node.create_subscription(TurbineSignals, "/gt/signals", on_signal, QOS)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)
    sim = NodeSpec("sim", "gt_sim", "sim_node", ("sim.yaml",), tuple(dict(
        lockstep=True, real_time_factor=0.0, min_subscribers=1, lockstep_timeout_s=0.5,
        lockstep_max_timeouts=3).items()))
    with launch_graph(Graph("/gt", False, (sim,))) as run:
        assert spin_until(ex, lambda: len(sig) > 2000, timeout=60.0), run.log[-2000:]
        n_diag = len(diags)
        spin_until(ex, lambda: False, timeout=3.0)
        # the publication rate, from the stamps: counted on arrival, a backlog the busy probe delivers late read as
        # 1.7 per second in a CI run
        st = [d["stamp"] for d in diags[n_diag:]]
        assert len(st) >= 2, len(st)
        per_s = (len(st) - 1) / (st[-1] - st[0])
        assert per_s <= 1.5, f"{per_s:.1f} /diagnostics per wall second from the sim ({len(st)} in {st[-1] - st[0]:.2f} s)"
        assert all(d["lockstep_partner"] == "ok" for d in diags[-2:])
        # a CI run lost the partner once at sample 2, before the probe's answers reached the sim: count from here
        lost0, back0 = int(diags[-1]["partner_lost_total"]), int(diags[-1]["partner_back_total"])
        # (1) the partner goes silent: after 3 timeouts of 0.5 s the sim goes on without it
        answering[0] = False
        k_dead = sig[-1].sample_index
        assert spin_until(ex, lambda: diags and diags[-1]["lockstep_partner"] == "lost", timeout=10.0)
        assert diags[-1]["level"] == 1 and "partner lost" in diags[-1]["message"]
        free = rate(ex, sig, 2.0)
        assert free > 50.0, f"free-running at only {free:.1f} samples/s"   # a stalled sim makes 2/s
        # (2) it answers again: back in lockstep, every sample answered before the next one comes
        answering[0] = True
        pub.publish(OuterLoopCommand(sample_index=sig[-1].sample_index))
        assert spin_until(ex, lambda: diags[-1]["lockstep_partner"] == "ok", timeout=10.0)
        lines = [ln for ln in run.log.splitlines() if "partner" in ln]
        assert int(diags[-1]["partner_lost_total"]) - lost0 == 1, (lost0, lines)
        assert int(diags[-1]["partner_back_total"]) - back0 == 1, (back0, lines)
        n = len(sig)
        assert spin_until(ex, lambda: len(sig) > n + 500, timeout=30.0)
        idx = [m.sample_index for m in sig if m.sample_index > k_dead]
        assert idx == list(range(idx[0], idx[0] + len(idx))), "samples lost or repeated"
        # (3) lockstep no faster than real_time_factor: 20x at 10 Hz is 200 samples per wall second
        assert set_params(node, ex, "/gt/sim", real_time_factor=20.0)[0].successful
        spin_until(ex, lambda: False, timeout=0.5)
        paced = rate(ex, sig, 3.0)
        assert 120.0 < paced < 215.0, f"{paced:.0f} samples/s in lockstep at real_time_factor 20"


NODES = {
    "sim": lambda ns: Graph(ns, False, (SIM,), unit_clock=True),
    "sim_lockstep": lambda ns: Graph(ns, True, (
        NodeSpec("sim", "gt_sim", "sim_node", ("sim.yaml",), (("lockstep", True), ("real_time_factor", 0.0),
                                                              ("min_subscribers", 1))), CONTROL), unit_clock=True),
    "control": lambda ns: Graph(ns, True, (CONTROL,), unit_clock=True),
    "ident": lambda ns: Graph(ns, True, (IDENT,), unit_clock=True),
    # ident with windows coming in (excited signals at 50x): stopped while its fit worker has work
    "ident_fitting": lambda ns: Graph(ns, False, (
        NodeSpec("sim", "gt_sim", "sim_node", ("sim.yaml",), (("real_time_factor", 50.0), ("min_subscribers", 1),
                                                              ("excitation_r_e_amp_pct", 4.0))),
        NodeSpec("ident", "gt_ident", "ident_node", ("ident.yaml",), (("window_length", 1024), ("window_hop", 512)))),
        unit_clock=True),
    "dashboard": lambda ns: Graph(ns, True, (
        NodeSpec("dashboard", "gt_ident", "dashboard", ("dashboard.yaml",), (("port", _free_port()),)),), unit_clock=True),
}
SETTLE_S = {"ident_fitting": 8.0}   # the first windows filled and handed to the fit worker
#: wall seconds from the signal to the exit: 15, and 30 for the dashboard, which runs at nice 10 (cpu_priority
#: low) and so gets a small share of the two cores while the other graphs of the batch are starting
EXIT_S = {"dashboard": 30.0}
SIGNALS = {"SIGINT": signal.SIGINT, "SIGTERM": signal.SIGTERM}
CASES = [(which, sig) for which in sorted(NODES) for sig in SIGNALS]


@pytest.fixture(scope="module")
def signal_exits(own_module_domain):
    """Every (node, signal) case at once: each graph under a namespace (and unit clock) of its own on this
    module's domain, all started together; each signalled once it has run its settle time (stepping,
    lockstep round trips, timers, fits), the whole process group as a terminal's Ctrl-C / a supervisor's
    stop, the longer-settling ones only after the others have exited (their shutdowns are not what they
    share the CPU with); then per case: exited within 15 s (`EXIT_S`), its output pumps done, exit status and its
    own output lines."""
    out: dict[tuple[str, str], dict] = {}

    def collect(case, name, r, run, t_sig) -> None:
        bound = EXIT_S.get(case[0], 15.0)
        exited = wait_until(lambda: r.proc.poll() is not None, timeout=max(0.0, t_sig + bound - time.monotonic()))
        pumped = exited and wait_until(lambda: all(not t.is_alive() for t in r.threads), 5.0)
        own = "\n".join(ln for ln in run.log.splitlines() if ln.startswith(f"[{name}]"))
        out[case] = {"exited": exited, "pumped": pumped, "returncode": r.proc.returncode, "own": own}

    with launch_graphs([NODES[w](f"/sig_{w}_{s.lower()}") for w, s in CASES], ready_timeout=120.0) as runs:
        up = time.monotonic()
        for settle in sorted({SETTLE_S.get(w, 3.0) for w, _ in CASES}):
            batch = []
            for (which, sig), run in zip(CASES, runs):
                if SETTLE_S.get(which, 3.0) != settle:
                    continue
                name = "sim" if which.startswith("sim") else "ident" if which.startswith("ident") else which
                r = next(r for r in run.launcher.running if r.spec.name == name)
                time.sleep(max(0.0, up + settle - time.monotonic()))
                os.killpg(r.proc.pid, SIGNALS[sig])
                batch.append(((which, sig), name, r, run, time.monotonic()))
            for item in batch:
                collect(*item)
    return out


@pytest.mark.parametrize("sig", list(SIGNALS))
@pytest.mark.parametrize("which", sorted(NODES))
def test_node_exits_0_without_traceback_on_signal(signal_exits, which, sig):
    got = signal_exits[(which, sig)]
    assert got["exited"], "did not exit:\n" + got["own"][-2000:]
    assert got["pumped"], got["own"][-2000:]
    assert got["returncode"] == 0, f"exit status {got['returncode']}:\n" + got["own"][-2000:]
    assert not re.search(r"Traceback|FATAL|Failed to publish log message", got["own"]), got["own"][-3000:]
