"""`make lint` (ros2_ws/tools/check_core_imports.py): gt_ident / gt_control never import gt_sim outside
the named simulator evaluations, in any spelling; this checkout passes."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "ros2_ws" / "tools"))
import check_core_imports as lint  # noqa: E402


def _tree(tmp: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        p = tmp / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return tmp


@pytest.mark.parametrize("code", ["import gt_sim.valve\n", "from gt_sim import controllers\n",
                                  "def f():\n    from gt_sim.valve import f0\n",
                                  "import importlib\nm = importlib.import_module('gt_sim.controllers')\n",
                                  "m = __import__('gt_sim')\n"])
def test_every_spelling_of_a_gt_sim_import_is_found(tmp_path, capsys, code):
    root = _tree(tmp_path, {"gt_ident/gt_ident/online/node2.py": code, "gt_control/gt_control/ok.py": "x = 1\n"})
    assert lint.main(["--root", str(root)]) == 1
    out = capsys.readouterr().out
    assert "gt_ident/gt_ident/online/node2.py:" in out and "1 violation(s)" in out


def test_allowed_modules_tests_and_gt_sim_itself_pass(tmp_path, capsys):
    root = _tree(tmp_path, {
        "gt_bringup/gt_bringup/evaluation.py": "from gt_sim import simulator\n",
        "gt_sim/gt_sim/x.py": "from gt_sim import valve\n",
        "tests/test_x.py": "import gt_sim\n",
        "gt_ident/gt_ident/y.py": "from .gt_sim import a  # relative: not the simulator\nname = 'gt_sim'\n",
    })
    assert lint.main(["--root", str(root)]) == 0
    assert "0 violation(s)" in capsys.readouterr().out


def test_this_checkout_is_clean(capsys):
    assert lint.main([]) == 0
