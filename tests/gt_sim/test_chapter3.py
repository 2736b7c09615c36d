"""Chapter-3 experiment: Fig. 3.4 histograms (flat region in w) and coherence (3.40)."""
from __future__ import annotations

import numpy as np
import pytest

from gt_sim.report import plot_coherence, plot_histograms, plot_load_dependence, plot_load_step
from gt_sim.scenarios import (chapter3_experiment, coherence_w_y, histogram_distortion,
                              load_step_experiment)
from gt_sim.valve import DEFAULT_CONTAMINATION, df0, f


@pytest.fixture(scope="module")
def runs():
    return chapter3_experiment(False), chapter3_experiment(True)


def test_experiment_matches_3_6_1(runs):
    for rec in runs:
        assert len(rec) == 8184 and rec.dt == pytest.approx(0.1)
        assert np.max(np.abs(rec.r_e)) <= 4.0 and np.max(np.abs(rec.r_e)) > 3.99
        assert np.mean(rec.load_fraction) == pytest.approx(0.7, abs=0.005)
    healthy, dirty = runs
    # u spread covers the deposit (c = 55, 60 % span)
    assert np.percentile(dirty.fuel_demand, 5) < 56.0 < np.percentile(dirty.fuel_demand, 95)
    assert np.percentile(healthy.fuel_demand, 5) < 53.0 < np.percentile(healthy.fuel_demand, 95)
    # the contaminated valve needs a wider opening for the same flow area
    assert np.mean(dirty.w) == pytest.approx(np.mean(healthy.w), abs=2e-3)
    assert np.mean(dirty.fuel_demand) > np.mean(healthy.fuel_demand) + 2.0


def test_histograms_show_flat_region_in_w(runs, tmp_path):
    """Fig. 3.4: u stays bell-shaped; w piles up where the deposit makes f flat."""
    healthy, dirty = runs
    hh, hd = histogram_distortion(healthy), histogram_distortion(dirty)
    print(f"\nFig 3.4: peak density of w {hh.peak_density_w:.1f} -> {hd.peak_density_w:.1f}, "
          f"skew(w) {hh.skew_w:.2f} -> {hd.skew_w:.2f}, skew(u) {hh.skew_u:.2f} -> {hd.skew_u:.2f}, "
          f"std(w)/std(u) {hh.std_w_over_std_u:.4f} -> {hd.std_w_over_std_u:.4f}")
    assert abs(hh.skew_u) < 0.15 and abs(hd.skew_u) < 0.15
    assert abs(hh.skew_w) < 0.2
    assert hd.skew_w > 0.5
    assert hd.peak_density_w > 1.5 * hh.peak_density_w
    assert hd.std_w_over_std_u < 0.85 * hh.std_w_over_std_u
    # the pile-up sits where the contaminated valve is flattest over the visited commands
    u = np.linspace(np.percentile(dirty.fuel_demand, 2), np.percentile(dirty.fuel_demand, 98), 500)
    slope = np.gradient(f(u, cont=DEFAULT_CONTAMINATION), u) / df0(u)
    flat = u[slope < 0.7]
    assert flat.size > 0
    w_flat = f(flat, cont=DEFAULT_CONTAMINATION)
    assert w_flat.min() - 0.004 <= hd.mode_w <= w_flat.max() + 0.004
    p = plot_histograms(healthy, dirty, tmp_path)
    assert p.exists() and p.stat().st_size > 10_000


def test_coherence_w_to_speed_error_high_at_low_frequency(runs, tmp_path):
    for rec in runs:
        fr, g = coherence_w_y(rec)
        low = (fr >= 0.03) & (fr <= 0.5)
        print(f"\ncoherence w->y (delta_f max {rec.delta_f.max():.3f}): mean {g[low].mean():.3f} "
              f"min {g[low].min():.3f} over 0.03-0.5 Hz; at 3 Hz {np.interp(3.0, fr, g):.3f}")
        assert g[low].mean() > 0.95
        assert g[low].min() > 0.85
        # at high frequency the plant's low-pass + sensor noise take over
        assert np.interp(3.0, fr, g) < 0.5
    p = plot_coherence({"uncontaminated": runs[0], "contaminated": runs[1]}, tmp_path)
    assert p.exists() and p.stat().st_size > 5_000


def test_load_step_plot(tmp_path):
    rec, m, k = load_step_experiment(0.7, 0.05)
    p = plot_load_step(rec, m, k, tmp_path)
    assert p.exists() and p.stat().st_size > 10_000
    q = plot_load_dependence(tmp_path, loads=(0.4, 0.7))
    assert q.exists() and q.stat().st_size > 10_000
