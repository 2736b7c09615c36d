"""`make demo`'s offline figures (stage 7) are built from the same APIs the tests use: a rename in gt_ident must
break this test, not only the demo (a removed helper once broke stage 7 unnoticed)."""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_demo_hammerstein_figures_are_written(tmp_path):
    spec = importlib.util.spec_from_file_location("gt_demo", ROOT / "ros2_ws" / "tools" / "demo.py")
    demo = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("gt_demo", demo)           # its dataclasses look their module up
    spec.loader.exec_module(demo)
    pngs = demo._hammerstein_figures(tmp_path)
    names = sorted(p.name for p in pngs)
    assert any(n.startswith("fig3_9") for n in names), names
    assert all(p.stat().st_size > 10_000 for p in pngs), [(p.name, p.stat().st_size) for p in pngs]
