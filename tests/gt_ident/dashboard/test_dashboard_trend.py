"""The dashboard's valve-health trend: a ValveHealth message's trend fields into the state (live or from a
bag, also one recorded before the fields existed), the trend panel's data (windows, forecast band, τ, the
crossing with its interval) and its text."""
from __future__ import annotations

import datetime as dt
import math
from types import SimpleNamespace

import pytest

from gt_ident.dashboard.state import DashboardState, Trend, trend_of

pytest.importorskip("bokeh")

DAY = 86400.0


def _utc(*ymd) -> float:
    return dt.datetime(*ymd, tzinfo=dt.timezone.utc).timestamp()


def _trend(**kw) -> Trend:
    t0 = _utc(2026, 12, 1)
    base = dict(t=t0 + 30 * DAY, status="forecast", reason="rate +5.00e-04 per day", rate_per_day=5e-4,
                rate_se_per_day=4e-5, crossing_t=_utc(2027, 1, 14), lower_t=_utc(2027, 1, 9),
                upper_t=_utc(2027, 1, 22), level=0.9, windows=4, start_t=t0, located_crossing_t=_utc(2027, 1, 20),
                tau=0.02, forecast_t=(t0, t0 + 30 * DAY, t0 + 52 * DAY), forecast_mean=(0.004, 0.013, 0.024),
                forecast_lower=(0.003, 0.012, 0.020), forecast_upper=(0.005, 0.014, 0.028),
                history_t=(t0, t0 + 10 * DAY, t0 + 20 * DAY, t0 + 30 * DAY),
                history_max_abs=(0.004, 0.007, 0.010, 0.013))
    base.update(kw)
    return Trend(**base)


def _msg(**fields):
    stamp = SimpleNamespace(stamp=SimpleNamespace(sec=1_800_000_000, nanosec=500_000_000))
    return SimpleNamespace(header=stamp, tau=0.02, **fields)


def test_trend_of_a_message_and_of_one_without_the_fields():
    m = _msg(trend_status="forecast", trend_reason="r", trend_rate_per_day=1e-4, trend_rate_se_per_day=1e-5,
             crossing_time=1.9e9, crossing_lower=1.85e9, crossing_upper=math.inf, trend_level=0.9,
             trend_windows=7, trend_start=1.7e9, located_crossing_time=math.nan, forecast_t=[1.7e9, 1.8e9, 1.9e9],
             forecast_mean=[0.01, 0.015, 0.02], forecast_lower=[0.009, 0.014], forecast_upper=[0.011, 0.016, 0.025],
             history_t=[1.7e9, 1.8e9], history_max_abs=[0.01, 0.015])
    tr = trend_of(m)
    assert tr.t == 1_800_000_000.5 and tr.status == "forecast" and tr.windows == 7 and tr.tau == 0.02
    assert tr.upper_t == math.inf and math.isnan(tr.located_crossing_t)        # inf kept: an unbounded end
    assert tr.forecast_t == (1.7e9, 1.8e9) and tr.forecast_upper == (0.011, 0.016)   # cut to the shortest
    assert tr.history_max_abs == (0.01, 0.015)
    assert trend_of(_msg(trend_status="")) is None                   # no trend computed
    assert trend_of(_msg(max_abs_delta_psi=0.01)) is None            # recorded before the trend fields


def test_trend_of_the_node_s_message():
    """What the ident node publishes (`trend_fields` into a ValveHealth) is what the page reads back."""
    pytest.importorskip("rclpy")
    import numpy as np

    from gt_ident.online.node import trend_fields
    from gt_ident.online.prognosis import HealthSample, prognose
    from gt_interfaces.msg import ValveHealth

    v = np.linspace(0.1, 0.9, 9)
    hist = [HealthSample(1.8e9 + DAY * k, v, (0.004 + 0.001 * k) * np.exp(-((v - 0.4) / 0.1) ** 2) + 1e-5 * (-1) ** k,
                         np.full(9, 3e-4), 0.02) for k in range(8)]
    p = prognose(hist)
    m = ValveHealth(tau=0.02)
    for k, val in trend_fields(p, 14 * DAY, hist).items():
        setattr(m, k, val)
    tr = trend_of(m)
    assert tr.status == p.max_abs.status == "forecast" and tr.crossing_t == p.max_abs.crossing_t
    assert tr.history_t == tuple(s.t for s in hist) and len(tr.forecast_t) == 60
    assert tr.forecast_mean == pytest.approx(tuple(p.max_abs.cone(np.array(tr.forecast_t))[0]))


def test_trend_panel_data_and_text():
    from gt_ident.dashboard.page import crossing_text, trend_data

    tr = _trend()
    d = trend_data(tr)
    ms = lambda t: 1000.0 * t  # noqa: E731
    assert d["history"] == {"t": [ms(t) for t in tr.history_t], "max_abs": list(tr.history_max_abs)}
    assert d["cone"]["t"] == [ms(t) for t in tr.forecast_t] and d["cone"]["upper"] == [0.005, 0.014, 0.028]
    assert d["tau"] == {"t": [ms(tr.start_t), ms(tr.forecast_t[-1])], "tau": [0.02, 0.02]}
    assert d["crossing"] == {"t": [ms(tr.crossing_t)], "tau": [0.02], "lower": [ms(tr.lower_t)],
                             "upper": [ms(tr.upper_t)]}
    assert crossing_text(tr) == "crosses τ on 2027-01-14 (90 %: 01-09 .. 01-22)"
    # an unbounded end is drawn to the band's end; an interval across the new year keeps the year
    d = trend_data(_trend(upper_t=math.inf, lower_t=_utc(2026, 12, 28)))
    assert d["crossing"]["upper"] == [ms(tr.forecast_t[-1])]
    assert crossing_text(_trend(upper_t=math.inf, lower_t=_utc(2026, 12, 28))) == \
        "crosses τ on 2027-01-14 (90 %: 2026-12-28 .. unbounded)"
    short = _trend(crossing_t=_utc(2027, 1, 14, 12), lower_t=_utc(2027, 1, 14, 6), upper_t=_utc(2027, 1, 14, 20))
    assert crossing_text(short) == "crosses τ on 2027-01-14 12:00 (90 %: 01-14 06:00 .. 01-14 20:00)"
    assert crossing_text(_trend(status="crossed", crossing_t=_utc(2026, 12, 20, 3))) == \
        "trend above τ since 2026-12-20 03:00"
    nt = _trend(status="no_trend", reason="no significant trend: +1e-05 +- 2e-05 per day (90 %)",
                crossing_t=math.nan, lower_t=math.nan, upper_t=math.nan)
    assert crossing_text(nt) == nt.reason and trend_data(nt)["crossing"]["t"] == []
    sim = _trend(crossing_t=3.5 * DAY, lower_t=3.0 * DAY, upper_t=4.25 * DAY)      # a simulator's clock from 0
    assert crossing_text(sim) == "crosses τ on day 3.50 (90 %: day 3.00 .. day 4.25)"
    assert "no judged window" in crossing_text(None)
    assert all(not col for src in trend_data(None).values() for col in src.values())


def test_page_draws_the_newest_trend_and_clears_it():
    from bokeh.document import Document

    from gt_ident.dashboard.page import TEMPLATE, build, trend_data

    st = DashboardState()
    st.set_trend(_trend())
    doc = Document()
    build(doc, st, update_ms=1000)
    refresh = doc.session_callbacks[0].callback
    for name, data in trend_data(_trend()).items():
        assert dict(doc.get_model_by_name(f"src_trend_{name}").data) == data, name
    text = doc.get_model_by_name("trend_text").text
    assert "crosses τ on 2027-01-14 (90 %: 01-09 .. 01-22)" in text and "over 4 judged window(s)" in text
    assert "at the located cell: crosses τ on 2027-01-20" in text
    assert "{{ embed(roots.trend_text) }}" in TEMPLATE and "{{ embed(roots.trend) }}" in TEMPLATE
    fig = doc.get_model_by_name("trend").children[0]
    assert fig.xaxis[0].formatter.__class__.__name__ == "DatetimeTickFormatter"
    newer = _trend(history_t=_trend().history_t + (_trend().t + DAY,), history_max_abs=(0.004, 0.007, 0.010, 0.013,
                                                                                         0.014))
    st.set_trend(newer)
    doc.get_model_by_name("sync").tags = [1]
    refresh()
    assert len(doc.get_model_by_name("src_trend_history").data["t"]) == 5
    st.set_trend(None)                                  # a new baseline: no trend
    doc.get_model_by_name("sync").tags = [2]
    refresh()
    assert doc.get_model_by_name("src_trend_history").data["t"] == []
    assert "no trend" in doc.get_model_by_name("trend_text").text


def _write_bag(path, definition: str | None, messages: list[bytes]) -> None:
    from gt_ident.bag.format import BagWriter, TopicSpec, message_definition

    typ = "gt_interfaces/msg/ValveHealth"
    w = BagWriter(path)
    w.add_topic(TopicSpec("/gt/ident/valve_health", typ, (), definition=definition or message_definition(typ)))
    for k, data in enumerate(messages):
        w.write("/gt/ident/valve_health", (k + 1) * 1_000_000_000, data)
    w.close()


def test_a_bag_shows_the_trend_and_an_invalid_window(tmp_path):
    """Messages as rclpy serializes them, an INVALID window's empty sequences included (rclpy's buffer is
    longer than their content), and the trend of the newest."""
    pytest.importorskip("rclpy")
    from rclpy.serialization import serialize_message

    from gt_ident.dashboard.offline import load_bag
    from gt_interfaces.msg import ValveHealth

    judged = ValveHealth(window_start=0, window_end=499, v=[0.1, 0.2], u=[1.0, 2.0], delta_psi=[0.0, 0.01],
                         band=[0.002, 0.002], max_abs_delta_psi=0.01, tau=0.02, verdict=0, reason="ok",
                         trend_status="forecast", trend_reason="rate", crossing_time=1.9e9, crossing_lower=1.85e9,
                         crossing_upper=math.inf, trend_level=0.9, trend_windows=5, trend_start=1.7e9,
                         forecast_t=[1.7e9, 1.9e9], forecast_mean=[0.01, 0.02], forecast_lower=[0.009, 0.018],
                         forecast_upper=[0.011, 0.022], history_t=[1.7e9, 1.8e9], history_max_abs=[0.01, 0.015])
    judged.header.stamp.sec = 1_800_000_000
    invalid = ValveHealth(window_start=500, window_end=999, tau=0.02, verdict=3, reason="mode changed",
                          trend_status="forecast", trend_windows=5, crossing_time=1.9e9, history_t=[1.7e9, 1.8e9],
                          history_max_abs=[0.01, 0.015])
    invalid.header.stamp.sec = 1_800_000_100
    fresh = ValveHealth(window_start=1000, window_end=1499, tau=0.02, verdict=2, reason="no baseline")
    _write_bag(tmp_path / "b", None, [serialize_message(m) for m in (judged, invalid)])
    st = DashboardState()
    view = load_bag(tmp_path / "b", st)
    u = st.since()
    assert view.skipped == {} and u.rows["health"]["verdict"] == [0, 3]
    assert u.trend.status == "forecast" and u.trend.windows == 5 and u.trend.forecast_t == ()
    assert u.trend.history_t == (1.7e9, 1.8e9) and u.trend.t == 1_800_000_100
    _write_bag(tmp_path / "c", None, [serialize_message(m) for m in (judged, fresh)])
    st = DashboardState()
    load_bag(tmp_path / "c", st)
    assert st.since().trend is None and st.since().curve.verdict == 2        # the newest has no trend


def test_a_bag_recorded_before_the_trend_fields_opens_without_a_trend(tmp_path):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from gt_ident.bag.format import message_definition
    from gt_ident.dashboard.offline import load_bag

    typ = "gt_interfaces/msg/ValveHealth"
    full = message_definition(typ)
    own, sep, deps = full.partition("=" * 80)
    old = own[: own.index("# Trend of max")] + sep + deps                  # the definition before the trend
    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg(own[: own.index("# Trend of max")], typ))
    Msg, Header, Time = ts.types[typ], ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    import numpy as np

    def old_msg(k: int, verdict: int) -> bytes:
        arr = np.array([0.1, 0.2])
        m = Msg(header=Header(stamp=Time(sec=100 * k, nanosec=0), frame_id=""), window_start=500 * k,
                window_end=500 * k + 499, v=arr, u=arr * 100, delta_psi=arr * 0.1, band=arr * 0.01,
                confidence=0.95, max_abs_delta_psi=0.02, argmax_v=0.2, argmax_u=20.0, tau=0.02, min_detectable=0.02,
                exceeds_tau=True, significant=True, converged=True, iterations=5, fit_pct=90.0, verdict=verdict,
                reason=f"window {k}")
        return bytes(ts.serialize_cdr(m, typ))

    _write_bag(tmp_path / "old", old, [old_msg(1, 0), old_msg(2, 1)])
    st = DashboardState()
    view = load_bag(tmp_path / "old", st)
    u = st.since()
    assert view.skipped == {} and u.rows["health"]["verdict"] == [0, 1] and u.curve.reason == "window 2"
    assert u.trend is None
