"""The sim node's growing-deposit parameters (3.38): declared with descriptors, applied at once or refused with
the reason, kept in step by set_fault, shown on /diagnostics, restarted by set_scenario. The node is built in this
process and never spun: only its parameter and service callbacks run."""
from __future__ import annotations

from pathlib import Path

import pytest
import rclpy
from rclpy.parameter import Parameter

from gt_interfaces.srv import SetFault, SetScenario
from gt_sim import scenario as sc
from gt_sim.node import SimNode
from gt_sim.status import growth_values

EXAMPLE = Path(__file__).resolve().parents[2] / "gt_sim" / "config" / "deposit_growth.yaml"


@pytest.fixture
def node():
    rclpy.init(args=["--ros-args", "-r", "__ns:=/growth_test"])
    n = SimNode()
    try:
        yield n
    finally:
        n.destroy_node()
        rclpy.shutdown()


def _set(node: SimNode, **values) -> tuple[bool, str]:
    res = node.set_parameters_atomically([Parameter(k, value=v) for k, v in values.items()])
    return res.successful, res.reason


def test_growth_parameters_are_declared_with_descriptors(node):
    for name in sc.GROWTH_KEYS:
        d = node.describe_parameter(name)
        assert d.description and not d.read_only and d.floating_point_range
        assert node.get_parameter(name).value == sc.PARAMETER_DEFAULTS[name]
    assert node.describe_parameter("fault_days_per_hour").floating_point_range[0].to_value == sc.DAYS_PER_HOUR_MAX


def test_growth_without_the_fault_is_refused_with_the_reason(node):
    ok, reason = _set(node, fault_growth_per_day=0.025)
    assert not ok and "needs fault_enabled" in reason
    assert node.get_parameter("fault_growth_per_day").value == 0.0


def test_growth_applies_at_once_and_the_fault_cannot_go_off_under_it(node):
    assert _set(node, fault_enabled=True, fault_scale=0.0, fault_growth_per_day=0.025, fault_days_per_hour=240.0)[0]
    sim = node._sim
    assert sim.contamination_growth_per_day == 0.025 and sim.deposit_days_per_hour == 240.0
    for _ in range(600):
        node._stepper.advance()
    assert sim.deposit_scale == pytest.approx(0.025 * 59.9 * 240.0 / 3600.0, rel=1e-12)
    diag = growth_values(node._sim)
    assert diag["deposit_day"] == f"{59.9 * 240.0 / 3600.0:.2f}" and diag["deposit_growth_per_day"] == "0.025"
    assert _set(node, fault_days_per_hour=480.0)[0]            # a new slope from now (t = 60 s), the deposit kept
    assert sim.deposit_days_per_hour == 480.0
    assert sim.deposit_scale == pytest.approx(0.025 * 60.0 * 240.0 / 3600.0, rel=1e-12)
    ok, reason = _set(node, fault_enabled=False)
    assert not ok and "needs fault_enabled" in reason and sim.contamination is not None
    assert _set(node, fault_enabled=False, fault_growth_per_day=0.0)[0]
    assert sim.contamination is None and growth_values(node._sim) == {}


def test_set_fault_off_ends_the_growth_and_its_parameter(node):
    assert _set(node, fault_enabled=True, fault_growth_per_day=0.025, fault_days_per_hour=240.0)[0]
    res = node._srv_fault(SetFault.Request(enabled=False), SetFault.Response())
    assert res.success
    assert node.get_parameter("fault_enabled").value is False
    assert node.get_parameter("fault_growth_per_day").value == 0.0 and node._sim.contamination_growth_per_day == 0.0


def test_set_scenario_restarts_with_a_growing_deposit(node):
    res = node._srv_scenario(SetScenario.Request(scenario_yaml=EXAMPLE.read_text()), SetScenario.Response())
    assert res.success, res.message
    sim = node._sim
    assert sim.contamination_growth_per_day == 0.025 and sim.deposit_days_per_hour == 240.0
    assert sim.deposit_scale == 0.0
    assert node.get_parameter("fault_growth_per_day").value == 0.025
    assert node.get_parameter("fault_days_per_hour").value == 240.0
    bad = node._srv_scenario(SetScenario.Request(scenario_yaml="fault_enabled: false\nfault_growth_per_day: 0.1"),
                             SetScenario.Response())
    assert not bad.success and "needs fault_enabled" in bad.message and node._sim is sim
