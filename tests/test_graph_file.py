"""The graph file and its arguments (gt_bringup.graph), as both the launch file and the project
launcher read them, and the command lines the launcher builds from them (no ROS needed)."""
from __future__ import annotations

from pathlib import Path

import pytest

from gt_bringup.graph import GraphError, load_graph, parse_bool
from launcher import command

ROOT = Path(__file__).resolve().parents[1]
GRAPH = ROOT / "gt_bringup" / "launch" / "gt.graph.yaml"


def _params(graph, name: str) -> dict:
    return dict(next(n for n in graph.nodes if n.name == name).parameters)


def test_default_graph_runs_sim_ident_control_without_recorder():
    g = load_graph(GRAPH)
    assert [n.name for n in g.nodes] == ["sim", "ident", "control"]
    assert g.namespace == "/gt" and g.use_sim_time is True
    assert _params(g, "sim")["use_sim_time"] is False   # the clock source never follows /clock
    assert "unit_profile" not in _params(g, "ident")


def test_graph_arguments(tmp_path):
    extra = tmp_path / "site.yaml"
    extra.write_text("/**:\n  ros__parameters: {unit_id: u7}\n")
    g = load_graph(GRAPH, ["control.enabled:=true"], namespace="plant2", use_sim_time=False,
                   unit_profile="unit7.yaml", params_file=str(extra), record=str(tmp_path / "bag"))
    assert [n.name for n in g.nodes] == ["sim", "ident", "control", "recorder"]
    assert g.namespace == "/plant2" and g.use_sim_time is False
    assert _params(g, "recorder")["output"] == str(tmp_path / "bag")
    assert _params(g, "sim")["min_truth_subscribers"] == 1          # the sim waits for the recorder
    assert Path(_params(g, "ident")["unit_profile"]).is_absolute()
    assert "unit_profile" not in _params(g, "sim") and _params(g, "control")["enabled"] is True
    assert all(n.params[-1] == str(extra) for n in g.nodes)         # after the package defaults
    cmd = command(next(n for n in g.nodes if n.name == "ident"), g)
    files = [cmd[i + 1] for i, a in enumerate(cmd) if a == "--params-file"]
    assert files == [str(ROOT / "ros2_ws" / "src" / "gt_ident" / "config" / "ident.yaml"), str(extra)]
    assert "__ns:=/plant2" in cmd and "use_sim_time:=false" in cmd


@pytest.mark.parametrize("bad", ["nodes: []", "just text", "nodes: [{name: a, package: gt_sim}]", "a: [1,"])
def test_bad_graph_files_are_refused_with_a_reason(tmp_path, bad):
    f = tmp_path / "g.yaml"
    f.write_text(bad)
    with pytest.raises(GraphError):
        load_graph(f)


def test_bad_arguments_are_refused():
    with pytest.raises(GraphError, match="unknown nodes"):
        load_graph(GRAPH, ["nosuch.x:=1"])
    with pytest.raises(GraphError, match="not node.param"):
        load_graph(GRAPH, ["sim_rate=3"])
    with pytest.raises(GraphError, match="boolean"):
        parse_bool("maybe")
    with pytest.raises(FileNotFoundError):
        command(load_graph(GRAPH, params_file="/nonexistent/x.yaml").nodes[0], load_graph(GRAPH))
    with pytest.raises(GraphError, match="cannot read"):
        load_graph("/nonexistent/graph.yaml")


def test_unit_clock_remaps_every_nodes_clock_into_the_namespace():
    g = load_graph(GRAPH, namespace="/plant2", record="/tmp/b", dashboard=True, unit_clock=True)
    for spec in g.nodes:
        cmd = command(spec, g)
        assert "/clock:=/plant2/clock" in cmd, (spec.name, cmd)
        assert cmd[cmd.index("/clock:=/plant2/clock") - 1] == "-r"
    plain = load_graph(GRAPH, namespace="/plant2")
    assert plain.remaps == () and not any("/clock" in a for a in command(plain.nodes[0], plain))
    assert load_graph(GRAPH, namespace="/", unit_clock=True).remaps == ()   # the root namespace's clock is /clock


def test_the_opcua_graph_runs_the_bridge_and_ident_models_what_the_plant_applied():
    g = load_graph(GRAPH.with_name("gt_opcua.graph.yaml"), unit_profile="/units/u1.yaml", record="/tmp/b")
    assert [n.name for n in g.nodes] == ["bridge", "ident", "control", "recorder"]
    bridge, ident = g.nodes[0], g.nodes[1]
    assert (bridge.package, bridge.executable) == ("gt_plant", "opcua_bridge")
    assert _params(g, "bridge") == {"use_sim_time": False, "unit_profile": "/units/u1.yaml"}
    assert ident.remaps == (("outer_loop", "plant/applied"),)
    assert g.nodes[2].remaps == () and g.remaps == ()


def test_node_remaps_reach_the_command_line_and_bad_ones_are_refused(tmp_path):
    f = tmp_path / "g.yaml"
    f.write_text("nodes: [{name: ident, package: gt_ident, executable: ident_node, remaps: {outer_loop: a/b}}]")
    g = load_graph(f, unit_clock=True, namespace="/u2")
    cmd = command(g.nodes[0], g)
    assert cmd[cmd.index("outer_loop:=a/b") - 1] == "-r" and "/clock:=/u2/clock" in cmd
    f.write_text("nodes: [{name: ident, package: gt_ident, executable: ident_node, remaps: [outer_loop]}]")
    with pytest.raises(GraphError, match="remaps must map topic names"):
        load_graph(f)
