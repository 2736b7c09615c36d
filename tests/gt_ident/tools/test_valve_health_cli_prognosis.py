"""The prognosis as gt-valve-health and gt-fleet show it (`gt_ident.online.prognosis_report`): a judged
history whose trend is known by hand, its JSON, "trend:" lines, figure and the options."""
from __future__ import annotations

import argparse
import json
import math
from datetime import datetime, timezone

import numpy as np
import pytest

from gt_ident.online.pipeline import Verdict
from gt_ident.online.prognosis import DAY_S, Forecast, HealthSample, Prognosis, PrognosisConfig
from gt_ident.online.prognosis_report import (ValveTrend, add_prognosis_options, format_t, judged_sample,
                                              plot_trend, prognosis_config, prognosis_json, summary_lines,
                                              valve_trend)

T0 = datetime(2026, 1, 1, tzinfo=timezone.utc).timestamp()
TAU = 0.02
V = np.linspace(0.1, 0.9, 41)


def scatter(days: np.ndarray, size: float) -> np.ndarray:
    """Window-to-window scatter orthogonal to 1, d, d^2: the fitted line is exactly the generating one."""
    X = np.vander(days, 3, increasing=True)
    r = np.resize([1.0, -1.0, -1.0, 1.0], days.size)
    e = r - X @ np.linalg.lstsq(X, r, rcond=None)[0]
    return size * e / np.max(np.abs(e))


def history(a: float, b_per_day: float, days: np.ndarray, t0: float = T0, noise: float = 4e-4) -> list[HealthSample]:
    """max |dPsi| = a + b d (d in days since t0) at the cell v = 0.5, a smaller bump elsewhere."""
    y = a + b_per_day * days + scatter(days, noise)
    shape = np.exp(-((V - 0.5) / 0.08) ** 2)
    return [HealthSample(t0 + d * DAY_S, V, yi * shape, np.full(V.size, 5e-4), TAU) for d, yi in zip(days, y)]


DAYS = np.arange(10.0)
A, B = 0.002, 0.001                  # crosses tau at (TAU - A) / B = 18 days after T0


def test_linear_history_crosses_tau_where_computed_by_hand():
    trend = valve_trend(reversed(history(A, B, DAYS)), PrognosisConfig())      # any order in
    doc = prognosis_json(trend)
    t_hand = T0 + (TAU - A) / B * DAY_S
    assert doc["status"] == "forecast" and doc["windows"] == doc["judged_windows"] == 10
    assert doc["rate_per_day"] == pytest.approx(B, rel=1e-6)
    assert doc["crossing_t"] == pytest.approx(t_hand, abs=1.0)
    assert doc["lower_t"] < doc["crossing_t"] < doc["upper_t"] and doc["upper_unbounded"] is False
    assert doc["located"]["status"] == "forecast" and doc["located_v"] == pytest.approx(0.5)
    assert doc["located"]["crossing_t"] == pytest.approx(t_hand, abs=1.0)
    assert doc["segment_start_t"] == T0 and doc["resets"] == [] and doc["as_of_t"] == T0 + 9 * DAY_S
    assert doc["level"] == 0.9 and doc["tau"] == TAU and doc["horizon_days"] == 14
    assert "crosses tau 0.02 in 9.0 days" in doc["warning"]      # day 18, 9 days after the last window
    assert set(doc) >= {"status", "reason", "rate_per_day", "rate_se_per_day", "crossing_t", "lower_t", "upper_t",
                        "upper_unbounded", "level", "windows", "segment_start_t", "resets", "located_v", "located",
                        "warning"}
    json.dumps(doc, allow_nan=False)
    lines = summary_lines(trend)
    assert lines[0].startswith("trend: max |dPsi| forecast, rate +1.000e-03")
    assert "at 2026-01-19 00:00 UTC" in lines[0] and "90 % interval" in lines[0]     # 18 days after 2026-01-01
    assert "trend: cleanings detected: none" in lines and lines[-1].startswith("trend: WARNING: ")


def test_warning_within_the_horizon_and_the_level_widens_the_interval():
    hist = history(A, B, DAYS)
    narrow = prognosis_json(valve_trend(hist, PrognosisConfig(level=0.8)))
    wide = prognosis_json(valve_trend(hist, PrognosisConfig(level=0.99)))
    assert wide["lower_t"] < narrow["lower_t"] < narrow["upper_t"] < wide["upper_t"]
    warned = valve_trend(hist, PrognosisConfig(horizon_s=10 * DAY_S))
    assert "within the 10-day horizon" in prognosis_json(warned)["warning"]
    assert summary_lines(warned)[-1].startswith("trend: WARNING: max |dPsi| trend crosses tau")
    later = valve_trend(hist, PrognosisConfig(horizon_s=5 * DAY_S))     # the interval starts ~8 days out
    assert prognosis_json(later)["warning"] == "" and "WARNING" not in "".join(summary_lines(later))


def test_a_cleaning_restarts_the_trend_and_is_listed():
    before = history(A, B, np.arange(8.0))
    after = history(A, B, np.arange(8.0), t0=T0 + 10 * DAY_S)          # cleaned on day 10: back to A
    trend = valve_trend(before + after, PrognosisConfig())
    doc = prognosis_json(trend)
    assert doc["resets"] == [T0 + 10 * DAY_S] and doc["segment_start_t"] == T0 + 10 * DAY_S
    assert doc["windows"] == 8 and doc["judged_windows"] == 16
    assert doc["crossing_t"] == pytest.approx(T0 + 28 * DAY_S, abs=1.0)
    assert "trend: cleanings detected: 2026-01-11 00:00 UTC" in summary_lines(trend)


def test_no_trend_too_few_and_the_datas_own_clock():
    flat = prognosis_json(valve_trend(history(A, 0.0, DAYS), PrognosisConfig()))
    assert flat["status"] == "no_trend" and flat["crossing_t"] is None and flat["rate_per_day"] is not None
    few = valve_trend(history(A, B, DAYS[:3]), PrognosisConfig())
    assert prognosis_json(few)["status"] == "too_few" and "need 4" in summary_lines(few)[0]
    none = prognosis_json(valve_trend([], PrognosisConfig()))
    assert none["status"] == "too_few" and none["windows"] == 0 and none["as_of_t"] is None
    json.dumps(none, allow_nan=False)
    own = valve_trend(history(A, B, DAYS, t0=0.0), PrognosisConfig())    # seconds since the recording started
    assert "at t=1555200 s (day 18.0)" in summary_lines(own)[0]
    assert format_t(T0, True) == "2026-01-01 00:00 UTC" and format_t(math.inf, True) == "unbounded"


def test_unbounded_upper_end_is_null_with_its_flag():
    base = history(A, B, DAYS)
    f = Forecast("max_abs", "forecast", "r", 10, T0, T0 + 9 * DAY_S, TAU, 0.9, 1, 1e-3, 4e-4,
                 T0 + 18 * DAY_S, T0 + 12 * DAY_S, math.inf, 0.0, (0.011, 1e-3), ((1e-8, 0.0), (0.0, 1e-8)), 1.86)
    trend = ValveTrend(tuple(base), Prognosis(f, f, 0.5, T0), PrognosisConfig())
    doc = prognosis_json(trend)
    assert doc["upper_t"] is None and doc["upper_unbounded"] is True and doc["located"]["upper_unbounded"] is True
    assert doc["pending_reset_t"] is None
    json.dumps(doc, allow_nan=False)
    assert "unbounded" in summary_lines(trend)[0]


def test_plot_has_the_data_the_cone_and_the_interval(tmp_path):
    trend = valve_trend(history(A, B, DAYS), PrognosisConfig())
    p = plot_trend(trend, tmp_path / "prognosis.png", "unit")
    assert p.stat().st_size > 10_000 and p.read_bytes()[:4] == b"\x89PNG"
    assert plot_trend(valve_trend([], PrognosisConfig()), tmp_path / "none.png", "unit") is None


def test_only_judged_windows_are_samples():
    class H:
        v, delta_psi, std, tau, std_reference = V, np.zeros(V.size), np.ones(V.size), TAU, None

    assert judged_sample(5.0, Verdict.FAULT, H()).t == 5.0
    assert judged_sample(5.0, "healthy", H()) is not None                 # the table's verdict strings
    assert judged_sample(5.0, Verdict.INVALID, H()) is None and judged_sample(5.0, Verdict.HEALTHY, None) is None


def test_options_have_the_cores_defaults_and_refuse_bad_values():
    ap = argparse.ArgumentParser()
    add_prognosis_options(ap)
    assert prognosis_config(ap.parse_args([])) == PrognosisConfig()
    assert prognosis_config(ap.parse_args(["--level", "0.95", "--horizon-days", "30"])) == PrognosisConfig(
        level=0.95, horizon_s=30 * DAY_S)
    for bad in (["--level", "1.5"], ["--horizon-days", "-1"], ["--horizon-days", "nan"]):
        with pytest.raises(ValueError):
            prognosis_config(ap.parse_args(bad))
