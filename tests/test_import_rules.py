"""ros2_ws/tools/check_core_imports.py: the floors, circles and cross-subpackage imports of gt_ident, read
from synthetic package trees and from this checkout."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "ros2_ws" / "tools"))
import check_core_imports as lint  # noqa: E402

PACKAGES = ("", "online", "hammerstein", "bag", "subspace")


def _tree(tmp: Path, files: dict[str, str]) -> Path:
    """A gt_ident tree under ``tmp``: every subpackage of `PACKAGES` has an ``__init__``, plus ``files``
    (paths relative to ``gt_ident/gt_ident``)."""
    base = tmp / "gt_ident" / "gt_ident"
    for sub in PACKAGES:
        (base / sub).mkdir(parents=True, exist_ok=True)
        (base / sub / "__init__.py").write_text('"""package."""\n')
    for rel, text in files.items():
        (base / rel).write_text(text)
    return tmp


def _edges(root: Path) -> set[tuple[str, str]]:
    return {(e.src, e.dst) for e in lint.edges(lint.scan_package(root, "gt_ident"))}


@pytest.mark.parametrize("module, expected", [
    ("gt_ident.source", 0), ("gt_ident.data", 0), ("gt_ident.bag", 0), ("gt_ident.bag.reader", 0),
    ("gt_ident.lti", 0), ("gt_ident.hammerstein", 1), ("gt_ident.hammerstein.fit", 1),
    ("gt_ident.cobra.family", 1), ("gt_ident.subspace.ssi", 1), ("gt_ident.tools.ssi", 2),
    ("gt_ident.tools.valve_health", 2), ("gt_ident.tools.bag", 2), ("gt_ident.bag.recorder", 2),
    ("gt_ident.online.pipeline", 2), ("gt_ident.online.jobs", 2), ("gt_ident", 2),
])
def test_floor_table(module, expected):
    assert lint.floor(module) == expected


def test_a_circle_a_b_a_is_found_and_fails(tmp_path, capsys):
    root = _tree(tmp_path, {"online/a.py": "from gt_ident.online import b\n",
                            "online/b.py": "def f():\n    from gt_ident.online.a import g\n"})
    r = lint.check(root)
    assert r.circles == [["gt_ident.online.a", "gt_ident.online.b"]]
    assert r.cycles == [["gt_ident.online.a", "gt_ident.online.b", "gt_ident.online.a"]]
    assert lint.main(["--root", str(root)]) == 1
    out = capsys.readouterr().out
    assert "import circle (2 modules" in out and "import circles: 1" in out


def test_a_package_re_exporting_its_submodules_is_no_circle(tmp_path):
    root = _tree(tmp_path, {"bag/__init__.py": "from gt_ident.bag.reader import read_bag\n",
                            "bag/reader.py": "from gt_ident.bag import errors\n",
                            "bag/errors.py": "import gt_ident.bag\n"})
    assert ("gt_ident.bag", "gt_ident.bag.reader") in _edges(root)
    assert ("gt_ident.bag.errors", "gt_ident.bag") in _edges(root)
    assert lint.check(root).circles == []


def test_an_upward_import_floor0_to_floor1_is_found_and_fails(tmp_path, capsys):
    root = _tree(tmp_path, {"source.py": "import numpy\nfrom gt_ident.hammerstein.fit import fit\n",
                            "hammerstein/fit.py": "from gt_ident.source import SourceColumns\n"})
    r = lint.check(root)
    assert [(e.src, e.dst, e.line) for e in r.upward] == [("gt_ident.source", "gt_ident.hammerstein.fit", 2)]
    assert lint.main(["--root", str(root)]) == 1
    out = capsys.readouterr().out
    assert "gt_ident/gt_ident/source.py:2: upward import of gt_ident.hammerstein.fit (floor 0 unit -> floor 1" in out
    assert "upward imports: 1" in out


def test_a_chapter_cli_may_import_what_runs(tmp_path):
    root = _tree(tmp_path, {"hammerstein/cli.py": "from gt_ident.online.pipeline import refit\n",
                            "online/pipeline.py": "x = 1\n"})
    assert lint.check(root).upward == []


def test_function_level_imports_are_edges_and_counted(tmp_path):
    root = _tree(tmp_path, {"data.py": "import os\n\ndef f():\n    import os.path\n    from gt_ident import windows\n"
                                       "    from gt_sim import valve\n\nclass C:\n"
                                       "    def g(self):\n        from gt_ident.windows import K\n",
                            "windows.py": "K = 1\n"})
    r = lint.check(root)
    assert r.function_level == 3
    assert ("gt_ident.data", "gt_ident.windows") in _edges(root)


def test_relative_imports_are_resolved(tmp_path):
    root = _tree(tmp_path, {"online/a.py": "from . import b\nfrom .b import name\nfrom ..hammerstein import fit\n"
                                           "from .. import data\nfrom ..hammerstein.fit import x\n",
                            "online/b.py": "name = 1\n", "hammerstein/fit.py": "x = 1\n", "data.py": "",
                            "hammerstein/__init__.py": "from .fit import x\nfrom . import fit as f2\n"})
    assert _edges(root) == {("gt_ident.online.a", "gt_ident.online.b"),
                            ("gt_ident.online.a", "gt_ident.hammerstein.fit"),
                            ("gt_ident.online.a", "gt_ident.data"),
                            ("gt_ident.hammerstein", "gt_ident.hammerstein.fit")}


def test_from_package_import_name_counts_as_the_package_init(tmp_path):
    root = _tree(tmp_path, {"online/a.py": "from gt_ident.hammerstein import fit_hammerstein\n",
                            "hammerstein/fit.py": "def fit_hammerstein(): ...\n"})
    assert _edges(root) == {("gt_ident.online.a", "gt_ident.hammerstein")}


def test_a_cross_subpackage_import_past_the_init_fails(tmp_path, capsys):
    root = _tree(tmp_path, {"online/a.py": "from gt_ident.hammerstein.fit import x\n"
                                           "from gt_ident.hammerstein import y\nfrom gt_ident.data import D\n"
                                           "from gt_ident.online.b import z\n",
                            "online/b.py": "z = 1\n", "hammerstein/fit.py": "x = 1\n", "data.py": "D = 1\n"})
    r = lint.check(root)
    assert [(e.src, e.dst) for e in r.cross_bad] == [("gt_ident.online.a", "gt_ident.hammerstein.fit")]
    assert r.cross_total == 3
    assert lint.main(["--root", str(root)]) == 1
    out = capsys.readouterr().out
    assert "cross-subpackage imports not through __init__: 1 of 3" in out
    assert "gt_ident/gt_ident/online/a.py:1: cross-subpackage import of gt_ident.hammerstein.fit (import it from " \
           "gt_ident.hammerstein" in out
    assert "core-import check: 1 violation(s)" in out


def test_a_clean_tree_passes_with_every_figure(tmp_path, capsys):
    root = _tree(tmp_path, {"source.py": "from gt_ident.windows import K\n", "windows.py": "K = 1\n",
                            "hammerstein/fit.py": "from gt_ident import source\n",
                            "online/pipeline.py": "from gt_ident.hammerstein import fit_x\n",
                            "online/node.py": "from gt_ident.online.pipeline import x\n" + "y = 1\n" * 299})
    assert lint.main(["--root", str(root)]) == 0
    out = capsys.readouterr().out
    for line in ("import circles: 0", "upward imports: 0", "cross-subpackage imports not through __init__: 0 of 3",
                 "function-level project imports: 0",
                 "node modules over 300 lines: 0 (largest: gt_ident/gt_ident/online/node.py 300 lines)",
                 "core-import check: 0 violation(s)"):
        assert line in out
    assert lint.main(["--root", str(root), "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["import_circles"] == 0 and figures["node_modules_over_300_lines"] == 0
    assert figures["largest_node_module_lines"] == 300


def test_a_node_module_over_300_lines_fails(tmp_path, capsys):
    root = _tree(tmp_path, {"online/node.py": "y = 1\n" * 301})
    (tmp_path / "gt_sim" / "gt_sim").mkdir(parents=True)
    (tmp_path / "gt_sim" / "gt_sim" / "node.py").write_text("y = 1\n" * 302)
    assert lint.main(["--root", str(root)]) == 1
    out = capsys.readouterr().out
    assert "gt_ident/gt_ident/online/node.py: node module of 301 lines" in out
    assert "gt_sim/gt_sim/node.py: node module of 302 lines" in out
    assert "node modules over 300 lines: 2 (largest: gt_sim/gt_sim/node.py 302 lines)" in out


def test_this_checkout_keeps_every_rule():
    r = lint.check(ROOT)
    assert r.shell == []
    assert lint.violation_lines(ROOT, r) == []
    f = r.figures()
    assert (f["import_circles"], f["upward_imports"], f["cross_subpackage_not_through_init"],
            f["node_modules_over_300_lines"]) == (0, 0, 0, 0), f
    assert f["cross_subpackage_imports"] > 20 and f["largest_node_module_lines"] > 200, f
