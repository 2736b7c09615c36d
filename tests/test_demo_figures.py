"""`make demo`'s offline figures (stage 7) are built from the same APIs the tests use, so a rename in gt_ident
breaks this test and not only the demo; Fig. 3.9 carries the band and the valve axis it is labelled with."""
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
    res = demo.Results()
    pngs = demo._hammerstein_figures(tmp_path, res)
    names = sorted(p.name for p in pngs)
    assert any(n.startswith("fig3_9") for n in names), names
    assert all(p.stat().st_size > 10_000 for p in pngs), [(p.name, p.stat().st_size) for p in pngs]
    fig = res.figures["fig3_9"]
    # the deposit found where it is, about as deep as it is (the true local distortion is computed from gt_sim's
    # Delta_f, not by gt_ident), on the valve axis of f0
    assert fig["verdict"] == "FAULT" and 52.0 <= fig["argmax_u_pct"] <= 63.0, fig
    assert abs(fig["max_abs_delta_psi"] / fig["true_max_abs_delta_f"] - 1.0) < 0.15, fig


def test_fig_3_9_without_a_band_says_so(tmp_path):
    """A comparison without covariance has no band: the figure says so instead of shading a zero band, and
    without f0 it names the location in flow area, not as "u = nan %"."""
    sys.path.insert(0, str(ROOT / "tests" / "gt_ident"))
    import bridge_cases as bc
    import matplotlib.image as mpimg

    from gt_ident.hammerstein.report import _fig3_9, _plt
    from gt_ident.hammerstein.valve_health import compare, make_baseline

    base = make_baseline(bc.model(bc.healthy, 0, 1.0))
    health = compare(bc.model(bc.fouled(0.03, bc.ABOVE), 0, 1.0), base)
    assert not health.band_complete
    plt = _plt()
    titles = []
    real = plt.Figure.suptitle
    plt.Figure.suptitle = lambda self, t, *a, **k: titles.append(t) or real(self, t, *a, **k)
    try:
        path = _fig3_9(tmp_path, plt, base, health, None, None)
    finally:
        plt.Figure.suptitle = real
    assert mpimg.imread(path).shape[0] > 300
    assert "no band" in titles[0] and "nan" not in titles[0] and f"v = {health.argmax_v:.4f}" in titles[0], titles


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
