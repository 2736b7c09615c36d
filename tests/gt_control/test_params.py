"""The control node's parameters as data: the table the node declares, the limits it refuses at start with
the reason, and what an accepted change does."""
from __future__ import annotations

import math

import pytest

from gt_control.params import (CONTROL_PARAMETERS, OUTER_LOOP_PERIOD, UNIT_PROFILE, design_period, effect, limits,
                               supervisor_config)

SPECS = {s.name: s for s in CONTROL_PARAMETERS}
DEFAULTS = {s.name: s.default for s in CONTROL_PARAMETERS}


def test_the_table_names_every_parameter_once_with_a_description():
    names = [s.name for s in (UNIT_PROFILE, OUTER_LOOP_PERIOD, *CONTROL_PARAMETERS)]
    assert len(names) == len(set(names)) == 15
    assert all(s.text for s in CONTROL_PARAMETERS)


def test_ranges_and_read_only_flags():
    assert (SPECS["nominal_load_fraction"].lo, SPECS["nominal_load_fraction"].hi) == (0.4, 0.9)
    assert (SPECS["schedule_step"].lo, SPECS["schedule_step"].hi) == (0.001, 0.2)
    read_only = {s.name for s in CONTROL_PARAMETERS if s.read_only}
    assert read_only == {"model_file", "u_max", "rate_max", "timeout_s", "recover_s", "schedule_step",
                         "diagnostics_period_s"}
    assert all(s.restart_note for s in CONTROL_PARAMETERS)          # the description says: needs a restart
    assert UNIT_PROFILE.read_only and not UNIT_PROFILE.restart_note
    assert OUTER_LOOP_PERIOD.read_only and OUTER_LOOP_PERIOD.default == 0.0


def test_the_default_supervisor_config():
    cfg = supervisor_config(DEFAULTS)
    assert cfg.u_max == (5.0, 5.0) and cfg.rate_max == (20.0, 20.0)
    assert (cfg.timeout_s, cfg.recover_s, cfg.schedule_step) == (1.0, 2.0, 0.02)
    assert cfg.dt is None


@pytest.mark.parametrize("value", [[5.0], [5.0, 0.0], [5.0, -1.0], [math.inf, 5.0], [math.nan, 5.0], [1.0, 2.0, 3.0]])
def test_bad_limits_are_refused_with_the_reason(value):
    with pytest.raises(ValueError) as exc:
        supervisor_config({**DEFAULTS, "rate_max": value})
    assert str(exc.value) == f"rate_max must be two finite values > 0, got {value}"


def test_u_max_is_checked_before_rate_max():
    with pytest.raises(ValueError, match="^u_max must be two finite values > 0, got \\[0.0, 1.0\\]$"):
        supervisor_config({**DEFAULTS, "u_max": [0.0, 1.0], "rate_max": [1.0]})
    assert limits("u_max", [3, 4.5]) == (3.0, 4.5)


def test_design_period_is_the_override_unless_zero():
    assert design_period(0.0, 0.1) == 0.1
    assert design_period(0.2, 0.1) == 0.2


def test_enabling_switches_the_loop_and_the_nominal_redesigns():
    e = effect({"enabled": True})
    assert (e.enabled, e.redesign, e.applied) == (True, False, ("enabled",))
    e = effect({"nominal_from_family": False, "enabled": False})
    assert (e.enabled, e.redesign, e.applied) == (False, True, ("enabled", "nominal_from_family"))
    e = effect({"status_period_s": 1.0, "load_filter_s": 0.0})     # read where used: nothing to do now
    assert (e.enabled, e.redesign, e.applied) == (None, False, ("load_filter_s", "status_period_s"))
    assert effect({"nominal_load_fraction": 0.7}).redesign
