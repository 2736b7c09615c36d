"""The ident node's valve-health trend: the ValveHealth trend fields and the /diagnostics key-values of a
prognosis (pure helpers), and the node itself in-process on its own DDS domain: the trend parameters described
and applied or refused with the reason, the trend restored from its file at start, the /diagnostics level
(WARN within the horizon, a FAULT stays ERROR), a judged window going into the trend, the message and the
file, and a new baseline starting a new series. No fit runs: windows and prognoses are constructed."""
from __future__ import annotations

import math
import os
import time
from dataclasses import replace

import numpy as np
import pytest

from gt_ident.online.prognosis import (DAY_S, MAX_HORIZON_DAYS, Forecast, HealthSample, Prognosis,
                                       PrognosisConfig, prognose)

rclpy = pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from gt_interfaces.msg import ValveHealth as ValveHealthMsg  # noqa: E402

from gt_ident.online.messages import (CONE_POINTS, TREND_KEYS, trend_fields, trend_values,  # noqa: E402
                                      with_trend_warning)

V = np.linspace(0.1, 0.9, 17)
TAU = 0.02


def _sample(t: float, level: float, rng, sd: float = 3e-4) -> HealthSample:
    d = (level + rng.normal(0.0, sd)) * np.exp(-((V - 0.4) / 0.08) ** 2)
    return HealthSample(t, V, d, np.full(V.size, sd), TAU)


def _growing(t_end: float, n: int = 40, days: float = 10.0, start: float = 0.005, rate: float = 0.001,
             seed: int = 1) -> list[HealthSample]:
    """n windows over ``days`` up to t_end, max |dPsi| growing ``rate`` per day from ``start``."""
    rng = np.random.default_rng(seed)
    ts = t_end - DAY_S * days + DAY_S * days * np.arange(n) / (n - 1)
    return [_sample(float(t), start + rate * (t - ts[0]) / DAY_S, rng) for t in ts]


def _forecast(**kw) -> Forecast:
    base = dict(series="max_abs", status="forecast", reason="rate +1.00e-03 per day", n=30, t_first=0.0,
                t_last=10 * DAY_S, tau=TAU, level=0.9, degree=1, rate_per_day=1e-3, rate_se_per_day=1e-4,
                crossing_t=15 * DAY_S, lower_t=13 * DAY_S, upper_t=17 * DAY_S, sigma0=0.0,
                coef=(0.015, 1e-3), cov=((1e-8, 0.0), (0.0, 1e-10)), q=1.7)
    base.update(kw)
    return Forecast(**base)


def _prognosis(f: Forecast, **kw) -> Prognosis:
    base = dict(max_abs=f, located=replace(f, series="located", crossing_t=f.crossing_t + DAY_S), located_v=0.4,
                segment_start_t=f.t_first, n_samples=f.n)
    base.update(kw)
    return Prognosis(**base)


# -- pure helpers -------------------------------------------------------------------------------------
def test_trend_fields_fill_a_message_from_a_forecast():
    hist = _growing(1.8e9)
    p = prognose(hist, PrognosisConfig())
    f = p.max_abs
    assert f.status == "forecast" and f.t_last < f.lower_t < f.crossing_t < f.upper_t < math.inf
    out = trend_fields(p, 14 * DAY_S, hist)
    msg = ValveHealthMsg()
    for k, v in out.items():
        setattr(msg, k, v)                                   # every key a field, every value of its type
    assert msg.trend_status == "forecast" and msg.trend_reason == f.reason and msg.trend_windows == 40
    assert (msg.crossing_time, msg.crossing_lower, msg.crossing_upper) == (f.crossing_t, f.lower_t, f.upper_t)
    assert msg.trend_rate_per_day == f.rate_per_day and msg.trend_level == 0.9
    assert msg.trend_start == hist[0].t and msg.located_crossing_time == p.located.crossing_t
    t = np.asarray(msg.forecast_t)
    assert t.size == CONE_POINTS and t[0] == f.t_first
    assert t[-1] == pytest.approx(max(f.upper_t, f.t_last + 14 * DAY_S))
    mean, lo, hi = f.cone(t)
    assert np.allclose(msg.forecast_mean, mean) and np.allclose(msg.forecast_lower, lo)
    assert np.allclose(msg.forecast_upper, hi) and np.all(lo < mean) and np.all(mean < hi)
    assert list(msg.history_t) == [s.t for s in hist] and list(msg.history_max_abs) == [s.max_abs for s in hist]
    # a horizon shorter than the interval: the cone ends at its upper end
    assert trend_fields(p, 0.0, hist)["forecast_t"][-1] == pytest.approx(f.upper_t)


def test_trend_fields_without_a_trend_too_few_and_after_a_cleaning():
    none = trend_fields(None, 14 * DAY_S, _growing(1.8e9))
    assert none["trend_status"] == "" and none["trend_windows"] == 0 and math.isnan(none["crossing_time"])
    assert none["forecast_t"] == [] and none["history_t"] == []
    few = _growing(1.8e9, n=3)
    out = trend_fields(prognose(few), 14 * DAY_S, few)
    assert out["trend_status"] == "too_few" and "need 4" in out["trend_reason"] and out["forecast_t"] == []
    assert out["history_t"] == [s.t for s in few] and out["trend_windows"] == 3
    # a cleaning: the trend and the drawn windows start at the segment, the older ones are left out
    rng = np.random.default_rng(3)
    t0 = 1.8e9
    before = [_sample(t0 + DAY_S * k, 0.004 + 0.001 * k, rng, 2e-4) for k in range(10)]
    after = [_sample(t0 + DAY_S * (10 + k), 0.003 + 0.001 * k, rng, 2e-4) for k in range(8)]
    p = prognose(before + after)
    assert p.resets and p.segment_start_t == after[0].t
    out = trend_fields(p, 14 * DAY_S, before + after)
    assert out["history_t"] == [s.t for s in after] and out["trend_start"] == after[0].t
    assert out["forecast_t"][0] == after[0].t


def test_trend_fields_unbounded_and_far_crossings_are_capped():
    last = 10 * DAY_S
    p = _prognosis(_forecast(upper_t=math.inf, crossing_t=last + 100 * DAY_S))
    out = trend_fields(p, 14 * DAY_S)
    assert out["crossing_upper"] == math.inf and out["forecast_t"][-1] == pytest.approx(last + 100 * DAY_S)
    p = _prognosis(_forecast(upper_t=math.inf, crossing_t=last + 5000 * DAY_S))
    assert trend_fields(p, 14 * DAY_S)["forecast_t"][-1] == pytest.approx(last + MAX_HORIZON_DAYS * DAY_S)
    p = _prognosis(_forecast(status="no_trend", crossing_t=math.nan, lower_t=math.nan, upper_t=math.nan))
    out = trend_fields(p, 14 * DAY_S)
    assert len(out["forecast_t"]) == CONE_POINTS and out["forecast_t"][-1] == pytest.approx(last + 14 * DAY_S)


def test_trend_values_and_the_level_they_give():
    now = 10 * DAY_S
    p = _prognosis(_forecast(), resets=(2 * DAY_S,), pending_reset_t=9 * DAY_S)
    vals = trend_values(p, now)
    assert set(vals) == set(TREND_KEYS)
    assert vals["trend"] == "forecast: rate +1.00e-03 per day"
    assert vals["crossing_in_days"] == "5.0" and vals["crossing_interval_days"] == "3.0 .. 7.0 (90 %)"
    assert vals["trend_rate_per_day"] == "+1.000e-03 +- 1.0e-04" and vals["trend_windows"] == "30"
    assert vals["trend_resets"] == "1 (+1 unconfirmed)"
    assert trend_values(_prognosis(_forecast(upper_t=math.inf)), now)["crossing_interval_days"] == \
        "3.0 .. inf (90 %)"
    crossed = trend_values(_prognosis(_forecast(status="crossed", crossing_t=8 * DAY_S, lower_t=math.nan,
                                                upper_t=math.nan)), now)
    assert crossed["crossing_in_days"] == "-2.0" and crossed["crossing_interval_days"] == ""
    assert trend_values(None, now) == dict.fromkeys(TREND_KEYS, "")

    warning = p.warning(now, 14 * DAY_S)
    assert warning and p.warning(now, 1 * DAY_S) == ""
    OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
    assert with_trend_warning(OK, "valve healthy: x", warning) == (WARN, warning)
    assert with_trend_warning(WARN, "no model from window 1..2: y", warning) == \
        (WARN, f"no model from window 1..2: y; {warning}")
    assert with_trend_warning(ERROR, "fuel valve fault: z", warning) == (ERROR, "fuel valve fault: z")
    assert with_trend_warning(OK, "valve healthy: x", "") == (OK, "valve healthy: x")


# -- the node ------------------------------------------------------------------------------------------
@pytest.fixture
def domain(monkeypatch):
    """A DDS domain of this test alone (200..229), on this host only."""
    given = os.environ.get("GT_TEST_DOMAIN_ID")
    monkeypatch.setenv("ROS_DOMAIN_ID", given or str(200 + (os.getpid() * 7 + int(time.time() * 1000)) % 30))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def _baseline_file(path):
    from gt_ident.hammerstein.valve_health import ValveBaseline

    v = np.linspace(0.0, 1.0, 12)
    ValveBaseline(v=v, delta=v - 0.5, psi=np.zeros(11), h=0.1, g_h2=1.0, w_bar=0.5, tau=TAU, dt=0.1).save(path)


def _health(level: float):
    from gt_ident.hammerstein.valve_health import ValveHealth

    d = level * np.exp(-((V - 0.4) / 0.08) ** 2)
    i = int(np.argmax(np.abs(d)))
    nan = np.full(V.size, np.nan)
    return ValveHealth(v=V, delta_psi=d, psi=np.zeros(V.size), max_abs=float(abs(d[i])), argmax_v=float(V[i]),
                       tau=TAU, contaminated=False, u=nan, band=np.full(V.size, 1e-3), std=np.full(V.size, 3e-4),
                       confidence=0.95, argmax_u=math.nan, exceeds_tau=False, significant=False,
                       min_detectable=TAU, band_complete=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_ident_node_trend_parameters_diagnostics_persistence(domain, tmp_path):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from gt_ident.online.baseline import VALVE_TREND, bridges_dir, load_trend, save_trend
    from gt_ident.online.node import IdentNode
    from gt_ident.online.pipeline import Verdict, WindowVerdict
    from gt_ros.qos import DIAGNOSTICS_QOS, LATCHED_QOS
    from rosharness import wait_until

    base = tmp_path / "baseline.json"
    _baseline_file(base)
    folder = bridges_dir(base)
    now0 = time.time()
    restored = _growing(now0 - 3600.0)           # crosses tau ~5 days from now
    save_trend(folder, restored)

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    rclpy.init(args=["--ros-args", "-p", "unit_profile:=gt_sim", "-p", f"baseline_file:={base}"])
    node = IdentNode()
    probe = rclpy.create_node("trend_probe", context=ctx)
    ex, pex = SingleThreadedExecutor(), SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    pex.add_node(probe)
    diags: list = []
    health: list = []
    probe.create_subscription(DiagnosticArray, "/diagnostics", diags.append, DIAGNOSTICS_QOS)
    probe.create_subscription(ValveHealthMsg, "/ident/valve_health", health.append, LATCHED_QOS)
    pid = node._pool._proc.pid
    node.start()

    def spin(pred, timeout=30.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.02)
            pex.spin_once(timeout_sec=0.02)
            if pred():
                return True
        return bool(pred())

    def status():
        st = diags[-1].status[0]
        return st.level, st.message, {kv.key: kv.value for kv in st.values}

    try:
        # descriptors, refusals with the reason, applied changes
        d = node.describe_parameter("trend_max_windows")
        assert not d.read_only and (d.integer_range[0].from_value, d.integer_range[0].to_value) == (4, 2000)
        d = node.describe_parameter("prognosis_level")
        assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (0.5, 0.999)
        d = node.describe_parameter("prognosis_horizon_days")
        assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (0.0, 3650.0)
        assert "days" in d.description and not d.read_only
        for name, value, why in (("prognosis_level", 1.0, "range"), ("prognosis_level", 0.4, "range"),
                                 ("trend_max_windows", 3, "range"), ("trend_max_windows", 40.0, "type"),
                                 ("prognosis_horizon_days", -1.0, "range"), ("prognosis_horizon_days", 7, "type")):
            r = node.set_parameters([Parameter(name, value=value)])[0]
            assert not r.successful and why in r.reason, (name, value, r.reason)
        assert node.get_parameter("prognosis_level").value == 0.9 and node.monitor.trend_maxlen == 400

        # the restored trend, computed by the worker: WARN within the 14-day horizon
        assert spin(lambda: diags and status()[2].get("trend_windows") == "40"), diags[-1:] and status()
        level, message, vals = status()
        assert vals["trend"].startswith("forecast: ") and set(TREND_KEYS) <= set(vals)
        assert "dpsi_trend_per_window" not in vals
        assert level == DiagnosticStatus.WARN and "crosses tau 0.02 in" in message, (level, message)
        assert 3.0 < float(vals["crossing_in_days"]) < 7.0 and vals["trend_resets"] == "0"

        # a shorter horizon: OK again; a higher level: a wider interval (computed again while idle)
        assert node.set_parameters([Parameter("prognosis_horizon_days", value=1.0)])[0].successful
        assert spin(lambda: status()[0] == DiagnosticStatus.OK)
        width = lambda v: float(v.split()[2]) - float(v.split()[0])  # noqa: E731
        w90 = width(status()[2]["crossing_interval_days"])
        assert node.set_parameters([Parameter("prognosis_level", value=0.99)])[0].successful
        assert spin(lambda: "(99 %)" in status()[2]["crossing_interval_days"])
        assert width(status()[2]["crossing_interval_days"]) > w90
        assert node.set_parameters([Parameter("trend_max_windows", value=30)])[0].successful
        assert spin(lambda: status()[2]["trend_windows"] == "30") and node.monitor.trend_maxlen == 30
        assert node.set_parameters([Parameter("prognosis_horizon_days", value=14.0)])[0].successful
        assert spin(lambda: status()[0] == DiagnosticStatus.WARN)

        # a FAULT stays ERROR with its own message; the trend key-values stay
        node.monitor.last_result = WindowVerdict(0, 8191, Verdict.FAULT, "|dPsi| 0.03 >= tau", None, None, 80.0, 1.0)
        assert spin(lambda: status()[0] == DiagnosticStatus.ERROR)
        assert status()[1] == "fuel valve fault: |dPsi| 0.03 >= tau" and status()[2]["trend_windows"] == "30"

        # a judged window (the worker's path, the worker stopped so it is the only caller of the fit process)
        node._stop.set()
        node._worker.join(timeout=10.0)
        assert not node._worker.is_alive()
        r = WindowVerdict(8192, 16383, Verdict.HEALTHY, "within tau", None, _health(0.016), 85.0, 1.0)
        node._publish_result(r, node.monitor.generation)
        assert spin(lambda: health and health[-1].window_end == 16383)
        m = health[-1]
        stamp = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
        assert m.trend_status == "forecast" and m.trend_windows == 30 and m.trend_level == pytest.approx(0.99)
        assert m.history_t[-1] == pytest.approx(stamp, abs=1e-6) and m.history_max_abs[-1] == pytest.approx(0.016)
        assert len(m.forecast_t) == CONE_POINTS and m.forecast_t[0] == m.trend_start == m.history_t[0]
        assert m.crossing_lower < m.crossing_time < m.crossing_upper
        saved, why = load_trend(folder)
        assert why == "" and len(saved) == 30 and saved[-1].t == pytest.approx(stamp, abs=1e-6)
        # an INVALID window carries the last trend; it does not go into it
        node._publish_result(WindowVerdict(16384, 24575, Verdict.INVALID, "mode changed", None, None, math.nan,
                                           0.0), node.monitor.generation)
        assert spin(lambda: health[-1].window_end == 24575)
        assert health[-1].trend_windows == 30 and list(health[-1].history_t) == list(m.history_t)

        # a new baseline: a new series (no trend, no file); a symlinked trend file is refused at start
        node.monitor.install(node.monitor.baseline, "test")
        assert not (folder / VALVE_TREND).exists()
        node.monitor.last_result = None
        assert spin(lambda: status()[2]["trend"] == "" and status()[0] == DiagnosticStatus.OK)
        node._publish_result(WindowVerdict(24576, 32767, Verdict.NO_BASELINE, "none", None, None, 85.0, 1.0),
                             node.monitor.generation)
        assert spin(lambda: health[-1].window_end == 32767)
        assert health[-1].trend_status == "" and len(health[-1].history_t) == 0
        other = tmp_path / "other.json"
        save_trend(tmp_path, restored)
        (tmp_path / VALVE_TREND).rename(other)
        (folder / VALVE_TREND).symlink_to(other)
        node.monitor.load()
        assert len(node.monitor.trend) == 0 and not node.monitor.trend_stale
    finally:
        node.shutdown()
        ex.shutdown()
        pex.shutdown()
        probe.destroy_node()
        node.destroy_node()
        rclpy.shutdown()
        rclpy.shutdown(context=ctx)
    assert wait_until(lambda: not _alive(pid), 10.0), "the fit worker survived the node"
