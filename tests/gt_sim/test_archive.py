"""Bearing thermal model and archival scenario generator (4.5.2)."""
from __future__ import annotations

import numpy as np
import pytest

from gt_sim.archive import ArchiveConfig, generate_archive, generate_fleet
from gt_sim.bearing import UNIT_BEARINGS, BearingParams, BearingStepper, continuous_ss, discretize
from gt_sim.report import plot_archive


def test_bearing_modes_slow_coupled_underdamped():
    for p in UNIT_BEARINGS:
        a, b, c, _ = continuous_ss(p)
        ev = np.linalg.eigvals(a)
        cpx = ev[np.abs(ev.imag) > 0]
        assert cpx.size == 2
        wn = np.abs(cpx[0])
        zeta = -cpx[0].real / wn
        assert 5e-5 < wn < 2e-4 and 0.1 < zeta < 0.5     # underdamped near 1e-4 rad/s
        real = ev[np.abs(ev.imag) == 0]
        assert real.size == 1 and -1.0 / real[0] > 3600.0  # heating slower than an hour
        dc = c @ np.linalg.solve(-a, b)                    # K per input unit
        assert np.all(dc[:, 0] > 0) and np.all(dc[:, 2] < 0)
        assert np.all(np.abs(dc) > 0)                      # coupled: every input reaches both outputs
    assert len({p.omega_rad_s for p in UNIT_BEARINGS}) == 3


def test_bearing_stepper_matches_exact_discretisation():
    p = UNIT_BEARINGS[1]
    st = BearingStepper(p, 3600.0, (95.0, 40.0, 240.0))
    y_ss = st.output()
    st.update(95.0, 40.0, 240.0)
    assert st.output() == pytest.approx(y_ss, abs=1e-9)    # starts in steady state
    ad, bd = discretize(p, 3600.0)
    x = np.array(st.x)
    st.update(97.0, 45.0, 230.0)
    np.testing.assert_allclose(st.x, ad @ x + bd @ np.array([97.0, 45.0, 230.0]), rtol=1e-12)
    with pytest.raises(ValueError):
        BearingParams(zeta=1.2)
    with pytest.raises(ValueError):
        discretize(p, -1.0)


@pytest.fixture(scope="module")
def archives():
    fleet = generate_fleet(days=120, seed=3)
    assert [a.unit for a in fleet] == [0, 1, 2]
    return list(fleet)


def test_archive_has_gaps_segments_and_hourly_timestamps(archives):
    for arc in archives:
        assert np.all(np.diff(arc.k) >= 1)
        np.testing.assert_array_equal(arc.t, 3600.0 * arc.k)
        segs = arc.segments()
        lens = np.array([s.stop - s.start for s in segs])
        assert len(segs) >= 8                              # shutdowns and lost samples split it
        assert lens.sum() == len(arc)
        assert 0.6 * 120 * 24 < len(arc) < 120 * 24        # fired most of the time, never all
        gaps = np.diff(arc.k)[np.diff(arc.k) > 1] - 1
        assert gaps.max() >= 6                             # shutdowns (hours to days)
        assert np.any(gaps <= 2)                           # single lost samples
        assert np.all(arc.n_gp > 80.0)                     # only fired samples are stored
    n_long = [sum((s.stop - s.start) > 200 for s in a.segments()) for a in archives]
    assert sum(n_long) >= 2 and min(n_long) <= 3          # only some stretches exceed 200 h
    print(f"\narchive: samples {[len(a) for a in archives]}, segments {[len(a.segments()) for a in archives]}, "
          f"segments > 200 h {n_long}")


def test_archive_steady_stretches_and_transients(archives):
    arc = archives[0]
    d = np.abs(np.diff(arc.n_gp))
    within = np.diff(arc.k) == 1
    assert np.median(d[within]) < 0.2                    # long steady stretches
    assert np.max(d[within]) > 1.0                       # occasional transients
    # bearing temperatures respond to operation: hot while fired, cooler right after a start
    starts = [s.start for s in arc.segments(min_length=24)]
    assert np.mean([arc.t_brg23[i] for i in starts]) < np.mean(arc.t_brg23) - 5.0


def test_units_differ_and_seed_determinism(archives):
    m = [a.t_brg23.mean() for a in archives]
    assert max(m) - min(m) > 5.0
    again = generate_archive(ArchiveConfig(unit=0, days=120, seed=3))
    assert np.array_equal(again.t_brg23, archives[0].t_brg23) and np.array_equal(again.k, archives[0].k)
    other = generate_archive(ArchiveConfig(unit=0, days=120, seed=4))
    assert not np.array_equal(other.k, archives[0].k)


@pytest.mark.parametrize("kwargs", [dict(unit=3), dict(days=float("nan")), dict(days=0.1),
                                    dict(missing_prob=-0.1), dict(seed=-2), dict(noise_k=float("inf")),
                                    dict(weather_k=-1.0)])
def test_bad_archive_config_refused(kwargs):
    with pytest.raises(ValueError):
        ArchiveConfig(**kwargs)


def test_archive_plot(archives, tmp_path):
    p = plot_archive(archives[1], tmp_path)
    assert p.exists() and p.stat().st_size > 10_000
