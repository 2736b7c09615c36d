"""gt_ros.spec, the one parameter spec of every node (no ROS), and gt_ros.params.descriptor, the ROS descriptor
each spec is declared with."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest
from rcl_interfaces.msg import ParameterType

from gt_ros.params import descriptor
from gt_ros.spec import RESTART, ParamSpec, by_name, choice_refusal, description

ROOT = Path(__file__).resolve().parents[2]


def test_the_spec_module_imports_nothing_from_ros():
    tree = ast.parse((ROOT / "gt_ros/gt_ros/spec.py").read_text())
    mods = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    mods |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert mods <= {"__future__", "dataclasses", "typing"}, mods


def test_a_read_only_spec_says_it_needs_a_restart_unless_told_not_to():
    assert description(ParamSpec("seed", 0, "seed", read_only=True)) == "seed" + RESTART
    assert description(ParamSpec("bag", "", "bag folder", read_only=True, restart_note=False)) == "bag folder"
    assert description(ParamSpec("load", 0.7, "load")) == "load"


def test_a_range_needs_both_ends_and_a_table_each_name_once():
    with pytest.raises(ValueError, match="lo and hi"):
        ParamSpec("x", 1.0, "x", lo=0.0)
    with pytest.raises(ValueError, match="x is specified twice"):
        by_name([ParamSpec("x", 1, "a"), ParamSpec("x", 2, "b")])
    assert list(by_name([ParamSpec("b", 1, "b"), ParamSpec("a", 2, "a")])) == ["b", "a"]


def test_choices_refuse_other_values_with_the_reason():
    spec = ParamSpec("qos_mode", "recorded", "mode", choices=("recorded", "reliable_ack"))
    assert choice_refusal(spec, "reliable_ack") is None
    assert choice_refusal(spec, "fast") == "qos_mode must be one of ['recorded', 'reliable_ack'], got 'fast'"
    assert choice_refusal(ParamSpec("free", "", "any"), "fast") is None


def test_the_descriptor_of_a_spec():
    d = descriptor(ParamSpec("window_length", 8192, "samples per window", 256, 1_000_000, True, True))
    assert (d.name, d.type, d.read_only, d.description) == ("window_length", ParameterType.PARAMETER_INTEGER, True,
                                                             "samples per window" + RESTART)
    assert (d.integer_range[0].from_value, d.integer_range[0].to_value) == (256, 1_000_000)
    assert not d.floating_point_range
    f = descriptor(ParamSpec("load", 0.7, "load", 0.4, 0.9))
    assert f.floating_point_range[0].to_value == pytest.approx(0.9) and not f.integer_range and not f.read_only
    c = descriptor(ParamSpec("qos_mode", "recorded", "mode", choices=("recorded", "reliable_ack")))
    assert c.additional_constraints == "one of: recorded, reliable_ack"
    assert descriptor(ParamSpec("topics", [""], "topics")).type == ParameterType.PARAMETER_STRING_ARRAY
    assert descriptor(ParamSpec("u_max", [5.0, 5.0], "limits")).type == ParameterType.PARAMETER_DOUBLE_ARRAY


def test_every_node_table_is_made_of_specs_with_unique_names():
    from gt_control.params import CONTROL_PARAMETERS, OUTER_LOOP_PERIOD
    from gt_control.params import UNIT_PROFILE as CONTROL_PROFILE
    from gt_ident.online.params import IDENT_PARAMETERS
    from gt_ident.online.params import UNIT_PROFILE as IDENT_PROFILE
    from gt_sim.parameters import SIM_PARAMETERS
    tables = [list(SIM_PARAMETERS.values()), [IDENT_PROFILE, *IDENT_PARAMETERS.values()],
              [CONTROL_PROFILE, OUTER_LOOP_PERIOD, *CONTROL_PARAMETERS]]
    for specs in tables:
        assert all(isinstance(s, ParamSpec) for s in specs)
        assert len({s.name for s in specs}) == len(specs)
        assert all(s.default is not None for s in specs)      # the sim's scenario defaults are filled in
    assert all(k == s.name for table in (SIM_PARAMETERS, IDENT_PARAMETERS) for k, s in table.items())


def test_a_bag_parameter_is_read_at_start_and_its_range_follows_its_default():
    from gt_ident.bag.node_params import bag_param
    from gt_ident.bag.player import PARAMS
    chunk = bag_param("chunk_size", 65536, "bytes per chunk", lo=1024, hi=1 << 30)
    assert chunk.read_only and chunk.integer and not chunk.restart_note
    rate = bag_param("rate", 1.0, "x recorded speed", 0.0, 1e6, writable=True)
    assert not rate.read_only and not rate.integer
    assert {p.name for p in PARAMS if not p.read_only} == {"rate", "loop", "paused"}
