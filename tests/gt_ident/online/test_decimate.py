"""Anti-aliased resampling of a window to a model period, and the one-stream data path of the ident node
(TurbineSignals.speed_ref_pct includes r_e; the outer-loop fuel is a known additive input)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from gt_ident.online.decimate import DecimationError, rate_ratio, resample_columns, resample_window
from gt_ident.online.pipeline import EXCITATION_COLUMNS, SIGNAL_COLUMNS, window_data
from gt_ident.windows import Window


def _tones(dt: float, n: int, f_in: float, f_out: float) -> np.ndarray:
    t = dt * np.arange(n)
    return np.column_stack([100.0 + np.sin(2 * np.pi * f_in * t) + np.sin(2 * np.pi * f_out * t),
                            800.0 + 0 * t])


def _amplitude(x: np.ndarray, dt: float, f: float) -> float:
    """Amplitude of the tone at f (least squares on sin/cos, mean removed)."""
    t = dt * np.arange(x.size)
    basis = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t), np.ones_like(t)])
    c, *_ = np.linalg.lstsq(basis, x, rcond=None)
    return float(np.hypot(c[0], c[1]))


@pytest.mark.parametrize("model_dt", [0.2, 0.25])
def test_in_band_tone_kept_and_out_of_band_tone_not_aliased(model_dt):
    dt, n = 0.1, 6000
    f_in, f_out = 0.3, 3.3          # 3.3 Hz is above both new Nyquist frequencies (2.5 Hz, 2 Hz)
    x = _tones(dt, n, f_in, f_out)
    ratio = rate_ratio(dt, model_dt)
    y = resample_columns(x, ratio)
    t = model_dt * np.arange(y.shape[0])
    mid = slice(50, -50)             # away from the window edges
    want = 100.0 + np.sin(2 * np.pi * f_in * t)
    assert np.max(np.abs(y[mid, 0] - want[mid])) < 0.01
    np.testing.assert_allclose(y[mid, 1], 800.0, atol=1e-9)
    # where the 3.3 Hz tone folds to when sampled at model_dt
    f_alias = abs(f_out - round(f_out * model_dt) / model_dt)
    naive = x[:: int(round(model_dt / dt)), 0] if model_dt == 0.2 else None
    if naive is not None:            # plain subsampling aliases it at full amplitude
        assert _amplitude(naive, model_dt, f_alias) > 0.9
    assert _amplitude(y[mid, 0], model_dt, f_alias) < 0.01
    assert _amplitude(y[mid, 0], model_dt, f_in) == pytest.approx(1.0, abs=0.01)


def test_rate_ratio_and_lengths():
    r = rate_ratio(0.1, 0.25)
    assert (r.up, r.down) == (2, 5) and r.factor == 2.5 and r.input_length(3000) == 7500
    r = rate_ratio(0.1, 0.2)
    assert (r.up, r.down) == (1, 2) and r.input_length(3000) == 6000
    assert rate_ratio(0.25, 0.25).factor == 1.0


@pytest.mark.parametrize("dt, model_dt, words", [
    (0.25, 0.2, "shorter than the signal period"),
    (0.1, math.nan, "finite"),
    (0.0, 0.25, "finite"),
    (0.1, 0.1 * math.pi, "rational"),
])
def test_unusable_rates_are_refused_with_the_reason(dt, model_dt, words):
    with pytest.raises(DecimationError, match=words):
        rate_ratio(dt, model_dt)


def test_nonfinite_or_short_windows_are_refused():
    r = rate_ratio(0.1, 0.2)
    x = _tones(0.1, 100, 0.3, 3.7)
    x[40, 0] = np.nan
    with pytest.raises(DecimationError, match="NaN"):
        resample_columns(x, r)
    with pytest.raises(DecimationError, match="needed"):
        resample_columns(_tones(0.1, 100, 0.3, 3.7), r, n_out=60)


def test_resample_window_holds_flags_and_keeps_the_start():
    dt, n = 0.1, 600
    x = _tones(dt, n, 0.3, 3.7)
    flag = np.ones(n)
    flag[300:] = 0.0
    w = Window(start=1000, columns=("n_gp", "t5", "active"), data=np.column_stack([x, flag]))
    out = resample_window(w, rate_ratio(dt, 0.25), 240, hold=("active",))
    assert out.start == 1000 and out.data.shape == (240, 3)
    assert set(np.unique(out["active"])) == {0.0, 1.0}
    assert np.all(out["active"][:120] == 1.0) and np.all(out["active"][120:] == 0.0)   # 300 * 0.1 s = 120 * 0.25 s


def test_window_data_matches_the_simulator_record_with_r_e_in_the_reference():
    """The node's window (speed_ref as published: set point + r_e) gives the simulator's own
    ClosedLoopData (y = N_GP - set point, r = r_e); the outer-loop fuel adds to u_add."""
    from gt_ident.hammerstein.model import ClosedLoopData
    from gt_sim.excitation import CHAPTER3
    from gt_sim.simulator import SimConfig, simulate

    rec = simulate(SimConfig(sample_rate_hz=10.0, load_fraction=0.7, excitation=CHAPTER3, seed=4), 400)
    assert np.ptp(rec.r_e) > 1.0
    outer = np.linspace(0.0, 0.5, 400)
    cols = {"n_gp": rec.n_gp, "speed_ref": rec.speed_ref + rec.r_e, "fuel_demand": rec.fuel_demand,
            "load_fraction": rec.load_fraction, "r_e": rec.r_e, "u_e1": rec.u_e1, "outer_fuel": outer}
    names = SIGNAL_COLUMNS + EXCITATION_COLUMNS
    w = Window(start=0, columns=names, data=np.column_stack([cols[c] for c in names]))
    got = window_data(w, 0.1)
    ref = ClosedLoopData.from_record(rec)
    np.testing.assert_allclose(got.y, ref.y, atol=1e-12)
    np.testing.assert_allclose(got.r, ref.r, atol=0)
    np.testing.assert_allclose(got.u_add, ref.u_add + outer, atol=1e-12)
    np.testing.assert_allclose(got.r - got.y, cols["speed_ref"] - rec.n_gp, atol=1e-12)
