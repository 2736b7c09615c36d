"""The identification-and-control loop over real DDS: a 5.4 experiment in the running graph gives a
GeneralizedPlant, gt_control designs on it, goes ACTIVE when enabled and falls back when it must."""
from __future__ import annotations

import math

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import SetBool

from gt_interfaces.msg import ControllerStatus, GeneralizedPlant, OuterLoopCommand, TurbineSignals
from gt_interfaces.srv import SetExcitation, SetLoad
from rosharness import call, launch_graph, spin_until

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


GRAPH = ["sim.rate_hz:=4.0", "sim.load_fraction:=0.6", "sim.lockstep:=true", "sim.real_time_factor:=0.0",
         "sim.excitation_fuel_amp:=0.05", "sim.excitation_vigv_amp:=0.05", "sim.excitation_load_amp:=0.05",
         "sim.seed:=2", "ident.window_length:=4096", "ident.window_hop:=4096",
         "ident.cobra_sample_period_s:=0.25", "control.outer_loop_period_s:=0.25"]   # the 4 Hz stream's own rate


def test_experiment_to_plant_to_active_outer_loop_and_fallback(probe):
    node, ex = probe
    plants: list[GeneralizedPlant] = []
    status: list[ControllerStatus] = []
    cmds: list[OuterLoopCommand] = []
    sig: list[TurbineSignals] = []
    node.create_subscription(GeneralizedPlant, "/gt/ident/plant", plants.append, LATCHED)
    node.create_subscription(ControllerStatus, "/gt/control/status", status.append, 100)
    node.create_subscription(OuterLoopCommand, "/gt/outer_loop", cmds.append, QOS)
    node.create_subscription(TurbineSignals, "/gt/signals", sig.append, QOS)
    with launch_graph("gt.graph.yaml", GRAPH) as run:
        # (1) the 5.4 experiment at 60 % load: one G_l for the 0.6 bin
        assert spin_until(ex, lambda: plants, timeout=90.0), run.log[-3000:]
        p = plants[0]
        assert abs(p.load_fraction - 0.6) < 0.02 and p.stable and p.max_abs_eig < 1.0
        assert (p.n_x, p.n_w, p.n_u, p.n_z, p.n_y) == (6, 1, 2, 2, 3)
        assert min(p.fit_pct[:2]) > 60.0, p.fit_pct
        assert call(node, ex, SetExcitation, "/gt/sim/set_excitation", enabled=False).success
        # (2) enabled: the controller designs on the plant and goes ACTIVE
        assert call(node, ex, SetBool, "/gt/control/enable", data=True).success
        assert spin_until(ex, lambda: status and status[-1].mode == ControllerStatus.MODE_ACTIVE, timeout=60.0), \
            [(s.mode, s.reason) for s in status[-5:]]
        st = status[-1]
        assert math.isfinite(st.h2_norm) and len(st.sigma) == 2 and abs(st.design_load_fraction - 0.6) < 0.02
        # (3) a load step: the outer loop acts (non-zero commands within the saturation)
        cmds.clear()
        assert call(node, ex, SetLoad, "/gt/sim/set_load", load_fraction=0.61).success
        assert spin_until(ex, lambda: len(cmds) > 100, timeout=30.0)
        assert max(abs(c.fuel_pct) for c in cmds) > 1e-3
        assert all(abs(c.fuel_pct) <= 5.0 + 1e-9 and abs(c.vigv_deg) <= 5.0 + 1e-9 for c in cmds)
        # (4) the load leaves the identified range: FALLBACK with the reason, command ramps to zero
        assert call(node, ex, SetLoad, "/gt/sim/set_load", load_fraction=0.8).success
        assert spin_until(ex, lambda: status[-1].mode == ControllerStatus.MODE_FALLBACK, timeout=60.0)
        assert "outside identified range" in status[-1].reason
        cmds.clear()
        assert spin_until(ex, lambda: len(cmds) > 50, timeout=30.0)
        assert cmds[-1].fuel_pct == 0.0 and cmds[-1].vigv_deg == 0.0
        assert all(run.alive().values())
