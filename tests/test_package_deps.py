"""Every package.xml lists, as rosdep keys, exactly what its package's Python code imports (its
modules and its launch files): a missing key fails `rosdep install` on a fresh machine, a stale one
installs what nothing uses. Keys that rosdistro and Debian lack are defined in ros2_ws/rosdep.yaml."""
from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("gt_ros", "gt_unit", "gt_sim", "gt_ident", "gt_control", "gt_bringup", "gt_plant")
ROS_PACKAGES = {"rclpy", "rcl_interfaces", "diagnostic_msgs", "std_msgs", "std_srvs", "rosgraph_msgs",
                "builtin_interfaces", "launch", "launch_ros", "ament_index_python", "gt_interfaces",
                *PACKAGES}
# Python import name -> rosdep key (Debian package keys of rosdistro's python.yaml, or ros2_ws/rosdep.yaml)
PYTHON_KEYS = {"numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml",
               "matplotlib": "python3-matplotlib", "zstandard": "python3-zstandard-pip", "lz4": "python3-lz4-pip",
               "tqdm": "python3-tqdm", "control": "python3-control-pip", "slycot": "python3-slycot-pip",
               "mcap": "python3-mcap-pip", "rosbags": "python3-rosbags-pip", "pyarrow": "python3-pyarrow-pip",
               "distributed": "python3-distributed-pip", "dask": "python3-dask-pip", "bokeh": "python3-bokeh-pip",
               "tornado": "python3-tornado", "asyncua": "python3-asyncua-pip",
               "cryptography": "python3-cryptography-pip"}
BUILD_ONLY = {"setuptools"}   # setup.py


def imports(pkg: str, root: Path = ROOT) -> set[str]:
    """Top-level modules imported anywhere in the package's code and launch files (setup.py excluded)."""
    found: set[str] = set()
    files = [*(root / pkg / pkg).rglob("*.py"), *(root / pkg / "launch").glob("*.py")]
    for f in files:
        for n in ast.walk(ast.parse(f.read_text(), filename=str(f))):
            if isinstance(n, ast.Import):
                found |= {a.name.split(".")[0] for a in n.names}
            elif isinstance(n, ast.ImportFrom) and n.level == 0 and n.module:
                found.add(n.module.split(".")[0])
    return {m for m in found if m not in sys.stdlib_module_names and m not in BUILD_ONLY and m != pkg}


def launched(pkg: str, root: Path = ROOT) -> set[str]:
    """Packages whose executables the package's graph files start (exec dependencies without an import)."""
    found: set[str] = set()
    for f in (root / pkg / "launch").glob("*.graph.yaml"):
        found |= {n["package"] for n in yaml.safe_load(f.read_text())["nodes"]}
    return found - {pkg}


def declared(pkg: str, tags: tuple[str, ...] = ("depend", "exec_depend")) -> set[str]:
    root = ET.parse(ROOT / pkg / "package.xml").getroot()
    return {e.text.strip() for t in tags for e in root.findall(t)}


def key_of(module: str) -> str:
    if module in ROS_PACKAGES:
        return module
    if module not in PYTHON_KEYS:
        pytest.fail(f"no rosdep key known for import {module!r}: add it to PYTHON_KEYS (and ros2_ws/rosdep.yaml)")
    return PYTHON_KEYS[module]


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_lists_what_the_code_imports(pkg):
    need = {key_of(m) for m in imports(pkg)} | launched(pkg)
    have = declared(pkg)
    assert not need - have, f"{pkg}/package.xml misses <exec_depend> {sorted(need - have)}"
    assert not have - need, f"{pkg}/package.xml lists {sorted(have - need)}, which nothing in {pkg} imports"


def test_custom_rosdep_keys_are_defined_and_pinned():
    custom = yaml.safe_load((ROOT / "ros2_ws" / "rosdep.yaml").read_text())
    lock = {ln.split("==")[0].strip().lower() for ln in (ROOT / "ros2_ws" / "requirements.lock").read_text().splitlines()
            if "==" in ln and not ln.lstrip().startswith("#")}
    used = set().union(*(declared(p) for p in PACKAGES))
    for key in sorted(k for k in used if k.endswith("-pip")):
        assert key in custom, f"{key} is used but not defined in ros2_ws/rosdep.yaml"
        for pip_name in custom[key]["debian"]["pip"]["packages"]:
            assert pip_name.lower() in lock, f"{key}: {pip_name} is not pinned in requirements.lock"


def test_the_scan_finds_imports_and_launched_packages(tmp_path):
    """The scan itself on a made-up package: nested, from-imports and launch files count; stdlib,
    relative imports and the package itself do not."""
    pkg = tmp_path / "demo_pkg"
    (pkg / "demo_pkg" / "sub").mkdir(parents=True)
    (pkg / "launch").mkdir()
    (pkg / "demo_pkg" / "sub" / "m.py").write_text("import os\nimport numpy.linalg as la\nfrom . import x\n"
                                                   "from demo_pkg.sub import y\n")
    (pkg / "demo_pkg" / "n.py").write_text("def f():\n    from scipy.signal import lfilter\n")
    (pkg / "launch" / "a.launch.py").write_text("from launch_ros.actions import Node\n")
    (pkg / "launch" / "g.graph.yaml").write_text("nodes: [{name: a, package: gt_sim, executable: sim_node}]\n")
    assert imports("demo_pkg", tmp_path) == {"numpy", "scipy", "launch_ros"}
    assert launched("demo_pkg", tmp_path) == {"gt_sim"}
    assert {key_of(m) for m in imports("demo_pkg", tmp_path)} == {"python3-numpy", "python3-scipy", "launch_ros"}


ALL_TAGS = ("depend", "exec_depend", "build_depend", "buildtool_depend", "build_export_depend", "test_depend")
WORKSPACE = {*PACKAGES, "gt_interfaces"}


def _rosdistro() -> dict:
    return yaml.safe_load((ROOT / "ros2_ws" / "rosdistro_keys.yaml").read_text())


@pytest.mark.parametrize("pkg", (*PACKAGES, "gt_interfaces"))
def test_every_key_resolves_from_rosdistro_or_rosdep_yaml(pkg):
    """`rosdep install --from-paths ros2_ws/src --ignore-src` resolves every key of every package.xml: a
    workspace package, a ROS package released for Jazzy, a system key rosdistro resolves on Jazzy's
    platforms (the dated list ros2_ws/rosdistro_keys.yaml), or a key ros2_ws/rosdep.yaml defines."""
    known = _rosdistro()
    custom = yaml.safe_load((ROOT / "ros2_ws" / "rosdep.yaml").read_text())
    resolvable = WORKSPACE | set(known["ros_packages"]) | set(known["system_keys"]) | set(custom)
    keys = declared(pkg, ALL_TAGS)
    assert keys, f"{pkg}/package.xml lists no dependency at all"
    assert not keys - resolvable, f"{pkg}/package.xml: no rosdep definition for {sorted(keys - resolvable)}"


def test_no_package_xml_lists_a_key_twice():
    for pkg in (*PACKAGES, "gt_interfaces"):
        root = ET.parse(ROOT / pkg / "package.xml").getroot()
        keys = [(t, e.text.strip()) for t in ALL_TAGS for e in root.findall(t)]
        twice = sorted({k for k in keys if keys.count(k) > 1})
        assert not twice, f"{pkg}/package.xml lists {twice} more than once"


def test_rosdep_yaml_and_the_rosdistro_list_cover_every_platform_of_jazzy():
    known = _rosdistro()
    platforms = set(known["release_platforms"])
    assert platforms == {"ubuntu", "debian", "rhel"}
    for key, where in known["system_keys"].items():
        assert set(where) >= platforms, f"{key} does not resolve on {sorted(platforms - set(where))}"
    custom = yaml.safe_load((ROOT / "ros2_ws" / "rosdep.yaml").read_text())
    shadow = set(custom) & (set(known["system_keys"]) | set(known["ros_packages"]))
    assert not shadow, f"ros2_ws/rosdep.yaml redefines rosdistro keys {sorted(shadow)}"
    for key, rules in custom.items():
        assert key.endswith("-pip"), f"{key}: a pip-only key is named *-pip"
        assert set(rules) >= platforms, f"{key} has no rule for {sorted(platforms - set(rules))}"


def _closure(pkg: str) -> set[str]:
    """Every key ``pkg`` pulls in: its exec dependencies and, through gt's own packages, theirs."""
    seen, todo = set(), [pkg]
    while todo:
        p = todo.pop()
        for k in declared(p):
            if k not in seen:
                seen.add(k)
                if k in PACKAGES:
                    todo.append(k)
    return seen


def test_gt_control_alone_pulls_neither_the_simulator_nor_the_identification_stack():
    pulled = _closure("gt_control")
    assert "gt_unit" in pulled and "gt_ros" in pulled, pulled
    heavy = {"gt_sim", "gt_ident", "python3-dask-pip", "python3-distributed-pip", "python3-bokeh-pip",
             "python3-pyarrow-pip"}
    assert not pulled & heavy, sorted(pulled & heavy)


def test_the_closure_follows_gt_packages():
    assert {"gt_sim", "gt_unit", "python3-pyarrow-pip"} <= _closure("gt_ident")
