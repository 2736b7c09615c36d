"""Closed-loop figures (5.27)-(5.28): step peaks, per-channel H-inf norms, summary over loads."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import synthetic_plants as sp  # noqa: E402

from gt_control.closed_loop import (LoadEvaluation, LoopFigures, evaluate_load,  # noqa: E402
                                    loop_figures, step_peaks, step_response, summarize)
from gt_control.design import OperatingPoint, design_outer_loop  # noqa: E402


@pytest.fixture(scope="module")
def evals():
    fam = sp.family(6)
    d = design_outer_loop([OperatingPoint.unscaled(L, P) for L, P in fam])
    return d, [evaluate_load(P.select_measurements([0]), d.controller, s.sigma if s.enabled else None, L)
               for (L, P), s in zip(fam, d.sigmas)]


def test_step_peaks_of_known_systems():
    # first order: z(k) = sum_{i<k} 0.5^i -> 2 ; peak of an underdamped second order known in closed form
    assert step_peaks(np.array([[0.5]]), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1)))[0] == \
        pytest.approx(2.0, rel=1e-12)
    r, th = 0.9, 0.3
    A = r * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    B, C, D = np.array([[1.0], [0.0]]), np.array([[1.0, 0.0]]), np.zeros((1, 1))
    resp = step_response(A, B, C, D, 300)[:, 0]
    assert step_peaks(A, B, C, D, 300)[0] == pytest.approx(np.max(np.abs(resp)))
    assert np.max(resp) > resp[-1] * 1.2                 # it overshoots
    dc = (C @ np.linalg.solve(np.eye(2) - A, B))[0, 0]
    assert resp[-1] == pytest.approx(dc, rel=1e-6)
    assert np.all(step_peaks(np.array([[1.01]]), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1))) == np.inf)


def test_loop_figures_of_unstable_loop_are_infinite():
    f = loop_figures(np.array([[1.2]]), np.ones((1, 1)), np.ones((2, 1)), np.zeros((2, 1)))
    assert not f.stable and f.spectral_radius == pytest.approx(1.2)
    assert np.all(f.hinf == np.inf) and np.all(f.peak == np.inf)


def test_outer_loop_reduces_peaks_and_norms_on_every_synthetic_load(evals):
    _, ev = evals
    for e in ev:
        assert e.open.stable and e.nominal.stable and e.scaled.stable
        assert np.all(e.scaled.peak < e.open.peak)
        assert np.all(e.nominal.peak < e.open.peak)
        # (5.29) minimises the H-inf norm of the stacked T_zw, which bounds each channel
        assert max(e.scaled.hinf) <= max(e.nominal.hinf) * (1 + 1e-6)
        assert np.all(e.open.hinf > 0)


def test_summary_figures(evals):
    _, ev = evals
    s = summarize(ev)
    sc = np.array([e.scaled.peak / e.open.peak - 1 for e in ev])
    assert s.speed_peak_reduction_mean == pytest.approx(-sc[:, 0].mean())
    assert s.temp_peak_reduction_mean == pytest.approx(-sc[:, 1].mean())
    assert s.worst_point_change == pytest.approx(sc.max())
    assert s.stable_all_loads
    assert s.worst_point_change < 0
    assert 0.2 < s.speed_peak_reduction_mean < 1 and 0.31 < s.temp_peak_reduction_mean < 1


def test_summary_counts_disabled_loads_as_no_change_and_flags_instability(evals):
    _, ev = evals
    e0 = ev[0]
    disabled = LoadEvaluation(e0.omega_bar, e0.open, e0.nominal, None)
    s = summarize([disabled] + list(ev[1:]))
    assert s.worst_point_change == pytest.approx(max(0.0, summarize(ev[1:]).worst_point_change))
    bad = LoopFigures(False, 1.1, np.full(2, np.inf), np.full(2, np.inf))
    s2 = summarize([LoadEvaluation(e0.omega_bar, e0.open, e0.nominal, bad)] + list(ev[1:]))
    assert not s2.stable_all_loads and s2.worst_point_change == np.inf
    with pytest.raises(ValueError):
        summarize([])


def test_report_writes_figures_and_table(tmp_path, evals):
    from gt_control.control_report import write_report
    d, ev = evals
    pts = [OperatingPoint.unscaled(L, P) for L, P in sp.family(6)]
    rep = write_report(pts, d, tmp_path / "rep", n_steps=120)
    names = sorted(p.name for p in rep.paths)
    assert names == ["hinf.png", "peaks.png", "sigma.png", "steps.png", "table.md"]
    for p in rep.paths:
        assert p.exists() and p.stat().st_size > 200
        if p.suffix == ".png":
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = (tmp_path / "rep" / "table.md").read_text()
    assert table.count("\n| 0.") == 6 and "worst point change" in table
    assert rep.summary.stable_all_loads
