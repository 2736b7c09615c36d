"""gt_sim.parameters: the node's parameter table, the reasons a change is refused, what an accepted change does
to the simulator and the parameter values that mirror the simulator after a service changed it (no ROS)."""
from __future__ import annotations

import pytest

from gt_sim import parameters as pm
from gt_sim import scenario as sc
from gt_sim.simulator import Simulator

CURRENT = dict(sc.PARAMETER_DEFAULTS)


def _sim(**params) -> Simulator:
    return Simulator(sc.config_from_parameters({**CURRENT, **params}))


def test_every_scenario_key_is_a_parameter_with_the_scenario_default():
    assert set(sc.PARAMETER_DEFAULTS) <= set(pm.SIM_PARAMETERS)
    for name, value in sc.PARAMETER_DEFAULTS.items():
        assert pm.default_value(name) == value
    assert pm.default_value("lost_partner_ramp") == [5.0, 4.0] and pm.default_value("lockstep") is False


def test_ranges_are_ordered_and_read_only_ones_are_those_a_restart_needs():
    for name, spec in pm.SIM_PARAMETERS.items():
        assert spec.text, name
        assert (spec.lo is None) == (spec.hi is None), name
        if spec.lo is not None:
            assert spec.lo <= spec.hi, name
    read_only = {n for n, s in pm.SIM_PARAMETERS.items() if s.read_only}
    assert {"rate_hz", "seed", "lockstep", "scenario_file", "diagnostics_period_s"} <= read_only
    assert not read_only & {"load_fraction", "real_time_factor", "duration_s", *pm.FAULT_KEYS, *sc.GROWTH_KEYS}


def test_a_valid_change_is_not_refused():
    assert pm.refusal({"load_fraction": 0.5}, CURRENT) is None
    assert pm.refusal({"fault_enabled": True, "fault_growth_per_day": 0.1}, CURRENT) is None
    assert pm.refusal({"use_sim_time": False}, CURRENT) is None


def test_use_sim_time_is_refused_with_the_reason():
    assert pm.refusal({"use_sim_time": True}, CURRENT) == \
        "use_sim_time: the simulator publishes /clock; it runs on wall time"


def test_growth_without_the_fault_is_refused_with_the_reason():
    reason = pm.refusal({"fault_growth_per_day": 0.1}, CURRENT)
    assert reason == ("fault parameters refused: fault_growth_per_day = 0.1 needs fault_enabled: "
                      "there is no deposit to grow")
    # a fault switched off under a growing deposit: the current values count
    reason = pm.refusal({"fault_enabled": False}, {**CURRENT, "fault_enabled": True, "fault_growth_per_day": 0.1})
    assert reason is not None and "needs fault_enabled" in reason


def test_a_bad_fault_shape_is_refused_even_with_the_fault_off():
    reason = pm.refusal({"fault_kappa": [0.1, 0.2, 0.3]}, CURRENT)
    assert reason is not None and reason.startswith("fault parameters refused: ")
    assert "equal length" in reason


@pytest.mark.parametrize("ramp", [[1.0], [1.0, 0.0], [1.0, -2.0], [float("nan"), 1.0], [1.0, 2.0, 3.0]])
def test_a_bad_lost_partner_ramp_is_refused_with_the_values(ramp):
    assert pm.refusal({"lost_partner_ramp": ramp}, CURRENT) == f"lost_partner_ramp must be 2 values > 0, got {ramp}"
    assert pm.ramp_refusal(ramp) == f"lost_partner_ramp must be 2 values > 0, got {ramp}"


def test_a_good_lost_partner_ramp_is_accepted():
    assert pm.ramp_refusal([0.5, 0.25]) is None and pm.refusal({"lost_partner_ramp": [0.5, 0.25]}, CURRENT) is None


def test_accepted_changes_reach_the_simulator():
    sim = _sim()
    cur = {**CURRENT, "load_fraction": 0.5, "excitation_fuel_amp": 0.05, "fault_enabled": True, "fault_scale": 2.0,
           "fault_growth_per_day": 0.25, "fault_days_per_hour": 240.0}
    pm.apply_changes(sim, {"load_fraction", "excitation_fuel_amp", "fault_enabled", "fault_scale",
                           "fault_growth_per_day", "fault_days_per_hour"}, cur)
    assert sim.load_setpoint == 0.5
    assert sim.excitation.fuel == 0.05 and sim.excitation.active
    assert sim.contamination is not None and sim.contamination.scale == 2.0
    assert sim.contamination_growth_per_day == 0.25 and sim.deposit_days_per_hour == 240.0


def test_only_the_named_changes_are_applied():
    sim = _sim()
    pm.apply_changes(sim, {"real_time_factor"}, {**CURRENT, "load_fraction": 0.5})
    assert sim.load_setpoint == CURRENT["load_fraction"]


def test_the_mirrors_follow_the_simulator():
    sim = _sim(fault_enabled=True, fault_scale=1.5, excitation_vigv_amp=0.1)
    assert pm.load_values(sim) == {"load_fraction": CURRENT["load_fraction"]}
    assert pm.fault_values(sim) == {"fault_enabled": True, "fault_growth_per_day": 0.0, "fault_scale": 1.5,
                                    "fault_kappa": CURRENT["fault_kappa"], "fault_c_pct": CURRENT["fault_c_pct"],
                                    "fault_sigma": CURRENT["fault_sigma"]}
    assert pm.excitation_values(sim) == {"excitation_r_e_amp_pct": 0.0, "excitation_fuel_amp": 0.0,
                                         "excitation_vigv_amp": 0.1, "excitation_load_amp": 0.0}
    sc.apply_fault(sim, False, 1.0, [], [], [])
    assert pm.fault_values(sim) == {"fault_enabled": False, "fault_growth_per_day": 0.0}


def test_a_restart_merges_the_scenario_and_keeps_the_rate():
    params, config = pm.restart_parameters(CURRENT, "seed: 7\nload_fraction: 0.5", 0.1)
    assert params == {**CURRENT, "seed": 7, "load_fraction": 0.5}
    assert config.seed == 7 and config.load_fraction == 0.5
    with pytest.raises(ValueError, match="cannot change rate_hz of a running simulator"):
        pm.restart_parameters(CURRENT, "rate_hz: 5.0", 0.1)
    with pytest.raises(ValueError, match="unknown scenario keys: bogus"):
        pm.restart_parameters(CURRENT, "bogus: 1", 0.1)
