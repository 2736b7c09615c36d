"""The per-package launch files start each node as the graph files (gt_bringup/launch/*.graph.yaml: the
simulated unit's, and the OPC UA unit's with the bridge) do: same package, executable, node name and parameter
file, through `gt_ros.launch_one.one_node` (no ROS needed: the calls are read from the files)."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
GRAPH_NODES = [n for g in sorted((ROOT / "gt_bringup" / "launch").glob("*.graph.yaml"))
               for n in yaml.safe_load(g.read_text())["nodes"]]
LAUNCH_FILES = sorted(p for p in ROOT.glob("gt_*/launch/*.launch.py") if p.parent.parent.name != "gt_bringup")


def one_node_call(path: Path) -> dict:
    """The arguments of the file's `one_node` call: package, executable, name, config and the keywords."""
    calls = [n for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, ast.Call)
             and getattr(n.func, "id", "") == "one_node"]
    assert len(calls) == 1, f"{path}: one one_node call expected"
    c = calls[0]
    pos = [ast.literal_eval(a) for a in c.args]
    return {**dict(zip(("package", "executable", "name", "config"), pos)),
            **{k.arg: ast.literal_eval(k.value) for k in c.keywords}}


def test_every_node_package_ships_its_launch_files():
    names = {p.name for p in LAUNCH_FILES}
    assert {"sim.launch.py", "ident.launch.py", "control.launch.py", "recorder.launch.py",
            "player.launch.py", "bridge.launch.py"} <= names, names


def test_a_node_name_means_the_same_node_in_every_graph():
    seen: dict[str, tuple] = {}
    for n in GRAPH_NODES:
        key = (n["package"], n["executable"], tuple(n.get("params") or ()), n.get("unit_profile", False))
        assert seen.setdefault(n["name"], key) == key, (n["name"], seen[n["name"]], key)


@pytest.mark.parametrize("path", LAUNCH_FILES, ids=lambda p: p.name)
def test_launch_file_matches_the_graph(path):
    call = one_node_call(path)
    assert path.parent.parent.name == call["package"], call
    node = next((n for n in GRAPH_NODES if n["name"] == call["name"]), None)
    if node is None:            # the player replays a bag instead of the simulator: not in the live graph
        assert call["name"] == "player" and call.get("follows_clock") is False, call
        return
    assert (node["package"], node["executable"], node["params"][0]) == \
        (call["package"], call["executable"], call["config"]), (node, call)
    follows = node.get("parameters", {}).get("use_sim_time", True)
    assert call.get("follows_clock", True) == follows, (node, call)
    assert call.get("takes_profile", False) == bool(node.get("unit_profile", False)), (node, call)
    assert (path.parent.parent / "config" / call["config"]).is_file()
