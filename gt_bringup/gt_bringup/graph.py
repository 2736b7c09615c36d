"""The gt graph file: which nodes run, with which parameter files and overrides (no ROS imports).

One reader for both ways of starting the graph: ``ros2 launch gt_bringup gt.launch.py`` on a ROS
install and the project's own launcher (``ros2_ws/tools/launcher.py``), so both start exactly the same
nodes with the same parameters. A graph file (YAML)::

    namespace: /gt
    use_sim_time: true
    nodes:
      - name: sim                      # ROS node name (and log prefix)
        package: gt_sim
        executable: sim_node           # lib/<package>/<executable>
        params: [sim.yaml]             # parameter files in <package>'s config/ (or absolute paths)
        parameters: {rate_hz: 10.0}    # inline overrides
        record_parameters: {min_truth_subscribers: 1}   # merged in when the graph is recorded
        unit_profile: true             # takes the graph's unit_profile argument as a parameter
        when: record                   # started only when the graph is recorded (output := the folder);
                                       # `when: dashboard`: only when the dashboard is asked for
        args: []                       # extra command-line arguments
        remaps: {outer_loop: /gt/plant/applied}   # topic remaps of this node (name:=new name)
        exit_ok: false                 # true: its clean exit ends a launcher run with status 0

The graph arguments (`load_graph` keywords, launch arguments of the same names) are ``namespace``,
``use_sim_time``, ``unit_profile``, ``params_file`` (one more parameter file for every node, applied
after the package defaults), ``record`` (a bag folder: the recorder node runs), ``dashboard`` (the
dashboard node runs and serves its page) and ``unit_clock`` (every node's ``/clock`` is remapped to
``<namespace>/clock``: several simulated units on one domain, each with its own time; see `Graph.remaps`).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import yaml
from gt_bringup.errors import GraphError


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph file."""

    name: str
    package: str
    executable: str
    params: tuple[str, ...] = ()
    parameters: tuple[tuple[str, object], ...] = ()
    args: tuple[str, ...] = ()
    exit_ok: bool = False
    remaps: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class Graph:
    """A parsed graph file with its arguments applied."""

    namespace: str
    use_sim_time: bool
    nodes: tuple[NodeSpec, ...]
    unit_clock: bool = False

    @property
    def remaps(self) -> tuple[tuple[str, str], ...]:
        """Topic remaps of every node: with ``unit_clock`` the simulator publishes, and every node follows,
        ``<namespace>/clock`` instead of the domain's one ``/clock`` (two simulators in lockstep on one
        domain would otherwise both drive it, and every node's time would jump between their two times)."""
        if not self.unit_clock or self.namespace.rstrip("/") == "":
            return ()
        return (("/clock", self.namespace.rstrip("/") + "/clock"),)


def ros_value(v: object) -> str:
    """A parameter value as ``-p name:=value`` wants it."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(ros_value(x) for x in v) + "]"
    return str(v)


def parse_overrides(overrides: Sequence[str]) -> dict[str, dict[str, object]]:
    """``node.param:=value`` strings (value parsed as YAML) -> {node: {param: value}}."""
    extra: dict[str, dict[str, object]] = {}
    for item in overrides:
        key, sep, value = item.partition(":=")
        node, dot, param = key.partition(".")
        if not sep or not dot:
            raise GraphError(f"override {item!r} is not node.param:=value")
        extra.setdefault(node, {})[param] = yaml.safe_load(value)
    return extra


def _node(n: dict, path: Path, extra: dict, params_file: str, unit_profile: str, record: str) -> NodeSpec:
    for key in ("name", "package", "executable"):
        if not n.get(key):
            raise GraphError(f"{path}: node entry {n!r} lacks {key!r}")
    params = dict(n.get("parameters") or {})
    if record:
        params.update(n.get("record_parameters") or {})
        if n.get("when") == "record":
            params["output"] = record
    if unit_profile and n.get("unit_profile"):
        params["unit_profile"] = unit_profile
    params.update(extra.pop(n["name"], {}))
    files = tuple(n.get("params") or ()) + ((params_file,) if params_file else ())
    return NodeSpec(name=n["name"], package=n["package"], executable=n["executable"], params=files,
                    parameters=tuple(params.items()), args=tuple(str(a) for a in n.get("args") or ()),
                    exit_ok=bool(n.get("exit_ok", False)), remaps=_remaps(n, path))


def _remaps(n: dict, path: Path) -> tuple[tuple[str, str], ...]:
    raw = n.get("remaps") or {}
    if not isinstance(raw, dict) or not all(isinstance(k, str) and isinstance(v, str) and k and v
                                            for k, v in raw.items()):
        raise GraphError(f"{path}: node {n['name']!r}: remaps must map topic names to topic names, got {raw!r}")
    return tuple((k, v) for k, v in raw.items())


def load_graph(path: str | Path, overrides: Sequence[str] = (), *, namespace: str | None = None,
               use_sim_time: bool | None = None, unit_profile: str = "", params_file: str = "",
               record: str = "", dashboard: bool = False, unit_clock: bool = False) -> Graph:
    """Read a graph YAML and apply the graph arguments and ``node.param:=value`` overrides."""
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise GraphError(f"{path}: cannot read the graph file: {exc}") from exc
    if not isinstance(raw, dict) or not isinstance(raw.get("nodes"), list) or not raw["nodes"]:
        raise GraphError(f"{path}: graph file needs a non-empty 'nodes' list")
    # files the nodes read: absolute, so they do not depend on the nodes' working directory
    if params_file and not Path(params_file).is_absolute():
        params_file = str(Path(params_file).resolve())
    if unit_profile and not Path(unit_profile).is_absolute():
        unit_profile = str(Path(unit_profile).resolve())
    extra = parse_overrides(overrides)
    wanted = {"record": bool(record), "dashboard": bool(dashboard)}
    for n in raw["nodes"]:
        if n.get("when") not in (None, *wanted):
            raise GraphError(f"{path}: node {n.get('name')!r}: when: {n.get('when')!r} is not one of {sorted(wanted)}")
    nodes = tuple(_node(n, path, extra, params_file, unit_profile, record) for n in raw["nodes"]
                  if wanted.get(n.get("when"), True))
    if extra:
        raise GraphError(f"overrides name unknown nodes: {sorted(extra)}")
    ns = namespace if namespace else raw.get("namespace", "/gt")
    if not str(ns).startswith("/"):
        ns = "/" + str(ns)
    sim_time = bool(raw.get("use_sim_time", True)) if use_sim_time is None else bool(use_sim_time)
    return Graph(namespace=str(ns), use_sim_time=sim_time, nodes=nodes, unit_clock=bool(unit_clock))


def parse_bool(text: str) -> bool:
    """A launch argument as a bool (true/false, 1/0, yes/no)."""
    t = str(text).strip().lower()
    if t in ("true", "1", "yes", "on"):
        return True
    if t in ("false", "0", "no", "off"):
        return False
    raise GraphError(f"not a boolean: {text!r}")
