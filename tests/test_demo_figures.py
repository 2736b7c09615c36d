"""`make demo`'s offline figures (stage 7) are built from the same APIs the tests use: a rename in gt_ident must
break this test, not only the demo (a removed helper once broke stage 7 unnoticed)."""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _demo():
    spec = importlib.util.spec_from_file_location("gt_demo", ROOT / "ros2_ws" / "tools" / "demo.py")
    demo = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("gt_demo", demo)           # its dataclasses look their module up
    spec.loader.exec_module(demo)
    return demo


def test_demo_hammerstein_figures_are_written(tmp_path):
    demo = _demo()
    pngs = demo._hammerstein_figures(tmp_path)
    names = sorted(p.name for p in pngs)
    assert any(n.startswith("fig3_9") for n in names), names
    assert all(p.stat().st_size > 10_000 for p in pngs), [(p.name, p.stat().st_size) for p in pngs]


def test_a_stage_that_cannot_reach_its_goal_is_reported_not_raised(tmp_path, capsys):
    demo = _demo()
    res = demo.Results()

    def valve_stage():
        raise demo.StageFailed("timed out after 300 s waiting for the first valid Hammerstein model: 3 of 3 "
                               "window(s) INVALID, the last one: outer-loop VIGV command at its limits")

    def refused():
        raise AssertionError()     # what `assert c.set_load(...).success` raises when a service says no

    assert demo.attempt(res, "stages 3-4", valve_stage) is False
    assert demo.attempt(res, "stage 5", refused) is False
    assert demo.attempt(res, "stage 6", lambda: None) is True
    assert list(res.failed) == ["stages 3-4", "stage 5"] and "VIGV command at its limits" in res.failed["stages 3-4"]
    assert "AssertionError" in res.failed["stage 5"]
    (tmp_path / "report").mkdir()
    text = demo.write_markdown(tmp_path, res, 1.0).read_text()
    assert "## Goals not reached" in text and "| stages 3-4 | timed out after 300 s" in text
    assert "goal not reached" in capsys.readouterr().out
    try:
        demo.attempt(res, "interrupt", lambda: (_ for _ in ()).throw(KeyboardInterrupt()))
    except KeyboardInterrupt:
        pass
    else:
        raise AssertionError("Ctrl-C must still stop the demo")
