"""The dashboard, core: its bounded store, the offline bag and fleet views, the CLI's errors, and
the pages rendered in headless Chromium (skipped with the reason where Chromium cannot be had)."""
from __future__ import annotations

import datetime as dt
import math
import subprocess
import sys
import threading
import time

import pytest

from gt_ident.bag import BagError
from gt_ident.dashboard.state import Curve, DashboardError, DashboardState, band_at

pytest.importorskip("bokeh")


def test_rings_are_bounded_and_cursors_see_each_row_once():
    st = DashboardState(max_samples=50, max_events=20)
    for k in range(30):
        st.append("signals", 0.1 * k, n_gp=100.0 + k)
    u1 = st.since()
    assert u1.rows["signals"]["n_gp"] == [100.0 + k for k in range(30)]
    for k in range(30, 200):
        st.append("signals", 0.1 * k, n_gp=100.0 + k)
    u2 = st.since(u1.cursor)
    assert len(u2.rows["signals"]["t"]) == 50                         # only the ring, never more
    assert u2.missed["signals"] == 170 - 50                            # and it says how many it missed
    assert u2.rows["signals"]["n_gp"][-1] == 299.0 and u2.rows["signals"]["n_gp"][0] == 250.0
    assert st.since(u2.cursor).rows["signals"]["t"] == []
    assert st.sizes()["signals"] == 50
    assert math.isnan(u1.rows["signals"]["t5"][0])                   # a column not given is NaN


def test_bad_rows_are_refused_and_non_finite_values_become_nan():
    st = DashboardState()
    with pytest.raises(DashboardError, match="unknown stream"):
        st.append("nope", 0.0)
    with pytest.raises(DashboardError, match="no column"):
        st.append("signals", 0.0, speed=1.0)
    st.append("signals", float("inf"), n_gp="garbage")  # type: ignore[arg-type]
    st.append("signals", 1.0, n_gp=float("nan"))
    u = st.since()
    assert math.isnan(u.rows["signals"]["t"][0]) and math.isnan(u.rows["signals"]["n_gp"][0])
    assert u.last_t == 1.0


def test_concurrent_producer_and_pages_lose_nothing_within_the_ring():
    st = DashboardState(max_samples=200_000)
    n = 20_000
    seen: list[float] = []

    def page():
        cur = None
        while len(seen) < n:
            u = st.since(cur)
            cur = u.cursor
            seen.extend(u.rows["signals"]["n_gp"])

    th = threading.Thread(target=page)
    th.start()
    for k in range(n):
        st.append("signals", k * 0.1, n_gp=float(k))
    th.join(20)
    assert seen == [float(k) for k in range(n)]


def test_band_at_the_maximum():
    c = Curve(0.0, (0, 1), (0.1, 0.2, 0.3), (0.001, -0.03, 0.01), (0.1, 0.005, 0.2), 1, "", 0.03, 0.02, 0.2, 40.0)
    assert band_at(c) == 0.005
    assert math.isnan(band_at(None))


def test_an_invalid_window_leaves_the_last_curve_on_the_panel_and_says_which():
    """An INVALID window has no ΔΨ(v): the verdict is the newest window's, the curve panel keeps the last
    window that had one and the verdict text names it (the demo's page showed an empty panel)."""
    from gt_ident.dashboard.page import _curve_data, verdict_html

    st = DashboardState()
    st.set_curve(Curve(10.0, (0, 8191), (0.1, 0.2), (0.001, -0.002), (0.004, 0.004), 0, "ok", 0.002, 0.02,
                       0.2, 40.0))
    u = st.since()
    assert u.drawn is u.curve and "ΔΨ(v) below" not in verdict_html(u)
    st.set_curve(Curve(20.0, (4096, 12287), (), (), (), 3, "outer loop mode changed", math.nan, 0.02,
                       math.nan, math.nan))
    u = st.since()
    assert u.curve.verdict == 3 and u.drawn.window == (0, 8191)
    text = verdict_html(u)
    assert "window 4096…12287" in text.split("ΔΨ(v) below")[0]           # the verdict is the newest window's
    assert "ΔΨ(v) below: window 0…8191 (HEALTHY)" in text
    d = _curve_data(u)
    assert d["v"] == [0.1, 0.2] and d["lo"] == [0.001 - 0.004, -0.002 - 0.004]


def _bag(path, n=3000, fault_after=2000):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.serialization import serialize_message

    from gt_ident.bag.format import BagWriter, TopicSpec, message_definition
    from gt_interfaces.msg import TurbineSignals, ValveHealth

    w = BagWriter(path)
    for name, typ in (("/gt/signals", "gt_interfaces/msg/TurbineSignals"),
                      ("/gt/ident/valve_health", "gt_interfaces/msg/ValveHealth"),
                      ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")):
        w.add_topic(TopicSpec(name, typ, (), definition=message_definition(typ)))
    for k in range(n):
        m = TurbineSignals(sample_index=k, n_gp_pct=100.0 + 0.001 * k, speed_ref_pct=100.0)
        m.header.stamp.sec, m.header.stamp.nanosec = k // 10, (k % 10) * 100_000_000
        m.header.frame_id = "unit-7\x1b[2J"          # the unit's name, with a terminal escape a page must not keep
        w.write("/gt/signals", k * 100_000_000, serialize_message(m))
        if k % 500 == 499:
            bad = k > fault_after
            h = ValveHealth(window_start=k - 499, window_end=k, v=[0.1, 0.2, 0.3], u=[10.0, 20.0, 30.0],
                            band=[0.005, 0.005, 0.005], delta_psi=[0.0, 0.03 * bad, 0.0],
                            max_abs_delta_psi=0.03 * bad, tau=0.02, verdict=int(bad), reason=f"window {k}")
            h.header.stamp.sec = k // 10
            w.write("/gt/ident/valve_health", k * 100_000_000, serialize_message(h))
            d = DiagnosticArray(status=[DiagnosticStatus(name="ident: valve health", hardware_id="ident",
                                                         level=DiagnosticStatus.ERROR if bad else DiagnosticStatus.OK,
                                                         message=f"at {k}")])
            w.write("/diagnostics", k * 100_000_000, serialize_message(d))
    w.close()


def test_a_bag_opens_as_it_was_recorded(tmp_path):
    pytest.importorskip("rclpy")
    from gt_ident.dashboard.offline import load_bag

    _bag(tmp_path / "b")
    st = DashboardState(max_samples=1000, max_events=100)
    view = load_bag(tmp_path / "b", st)
    u = st.since()
    assert view.rows["signals"] == 1000 and view.thinned["signals"] == 2000      # thinned evenly, counted
    t = u.rows["signals"]["t"]
    assert t[0] == 0.0 and abs(t[-1] - 299.9) < 1e-6 and all(b > a for a, b in zip(t, t[1:]))
    assert u.rows["health"]["verdict"] == [0, 0, 0, 0, 1, 1]                   # 6 windows, faults after 2000
    assert u.curve is not None and u.curve.reason == "window 2999" and u.curve.verdict == 1
    assert u.diagnostics["ident: valve health"][0] == 2
    assert st.unit == "unit-7[2J"                     # the title names the unit of the signals' frame_id ...
    named = DashboardState(unit="given")
    load_bag(tmp_path / "b", named)
    assert named.unit == "given"                      # ... unless the user named it


def test_unreadable_or_foreign_bags_are_bag_errors(tmp_path):
    from gt_ident.dashboard.offline import load_bag

    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError):
        load_bag(tmp_path / "empty", DashboardState())
    (tmp_path / "junk.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 10)
    with pytest.raises(BagError):
        load_bag(tmp_path / "junk.mcap", DashboardState())


def _fleet_folder(path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    path.mkdir()
    rows = []
    t0 = dt.datetime(2026, 1, 1, tzinfo=dt.timezone.utc)
    for u, onset in (("unit-a", None), ("unit-b", 13), ("unit-c", 5)):
        for k in range(20):
            bad = onset is not None and k >= onset
            rows.append(dict(unit=u, source=f"{u}/{k:02d}.parquet", end_time=t0 + dt.timedelta(days=7 * k),
                             verdict="fault" if bad else ("invalid" if k == 3 else "healthy"), reason="r",
                             max_abs_dpsi=0.03 if bad else 0.001, argmax_u=40.0, band=0.004, tau=0.02))
    rows.append(dict(unit="unit-a", source="broken.csv", end_time=None, verdict="failed", reason="bad file",
                     max_abs_dpsi=None, argmax_u=None, band=None, tau=None))
    pq.write_table(pa.Table.from_pylist(rows), path / "windows.parquet")


def test_fleet_summary_counts(tmp_path):
    from gt_ident.dashboard.fleet_page import FleetError, read_rows, summary_rows, unit_series

    _fleet_folder(tmp_path / "res")
    rows = read_rows(tmp_path / "res").rows
    s = summary_rows(rows)
    assert s["unit"] == ["unit-a", "unit-b", "unit-c"]
    assert s["faults"] == [0, 7, 15] and s["windows"] == [20, 20, 20] and s["failed"] == [1, 0, 0]
    assert s["invalid"] == [1, 1, 1]                    # window k = 3 of every unit
    assert "05.parquet" in s["first"][2] and s["first"][0] == "–"
    series = unit_series(rows, "unit-b")
    assert len(series["t"]) == 20 and series["t"] == sorted(series["t"])
    with pytest.raises(FleetError, match="no windows.parquet"):
        read_rows(tmp_path)
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "windows.parquet").write_bytes(b"not parquet")
    with pytest.raises(FleetError, match="not a readable Parquet"):
        read_rows(tmp_path / "bad")


def test_cli_bad_input_exits_2_with_the_reason(tmp_path):
    for args in (["--bag", str(tmp_path / "missing")], ["--fleet", str(tmp_path)]):
        r = subprocess.run([sys.executable, "-m", "gt_ident.dashboard.cli", *args, "--port", "0"],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, r.stderr
        assert "gt-dashboard:" in r.stderr and "Traceback" not in r.stderr


def test_pages_render_in_chromium(tmp_path):
    from browser import browser_page, chromium_or_skip, rows, wait_page_ready

    chromium = chromium_or_skip()
    from gt_ident.dashboard.fleet_page import serve_fleet
    from gt_ident.dashboard.offline import load_bag
    from gt_ident.dashboard.server import serve

    _bag(tmp_path / "b")
    st = DashboardState(max_samples=1000, max_events=100)
    load_bag(tmp_path / "b", st)
    _fleet_folder(tmp_path / "res")
    bag_srv, fleet_srv = serve(st, port=0, source="bag"), serve_fleet(tmp_path / "res", port=0)
    try:
        with browser_page(chromium) as page:
            page.goto(bag_srv.url, timeout=60000)
            wait_page_ready(page, 90000)
            assert rows(page, "src_signals") == 1000 and rows(page, "src_health") == 6
            assert "FAULT" in page.locator("#gt-verdict").inner_text(timeout=30000)
            assert page.locator("#gt-mode").count() == 1          # every root of the template is on the page
            # the browser acknowledges the updates it has drawn, and the server sees the acknowledgements
            page.wait_for_function("() => { const s = Bokeh.documents[0].get_model_by_name('sync'); "
                                   "return Number(s.text) >= 3 && s.tags[0] >= Number(s.text) - 1; }", timeout=30000)
            session = bag_srv._server.get_sessions("/")[0]
            deadline = time.monotonic() + 10
            while session.document.get_model_by_name("sync").tags[0] < 2 and time.monotonic() < deadline:
                time.sleep(0.1)
            assert session.document.get_model_by_name("sync").tags[0] >= 2
            page.goto(fleet_srv.url, timeout=60000)
            page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0 && "
                                   "Bokeh.documents[0].get_model_by_name('src_fleet_summary') !== null",
                                   timeout=90000)
            faults = page.evaluate("() => Bokeh.documents[0].get_model_by_name('src_fleet_summary').data.faults")
            assert list(faults) == [0, 7, 15]
    finally:
        bag_srv.stop()
        fleet_srv.stop()


def test_foxglove_layout_names_real_topics_and_fields():
    """Every panel of the shipped Foxglove layout is placed, and every message path names a field that the
    topic's message type (gt_interfaces/msg/*.msg, parsed here) really has."""
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[3]
    layout = json.loads((root / "gt_ident" / "foxglove" / "gt_layout.json").read_text())
    topic_types = {"/gt/signals": "TurbineSignals", "/gt/excitation": "Excitation", "/gt/outer_loop": "OuterLoopCommand",
                   "/gt/ident/valve_health": "ValveHealth", "/gt/control/status": "ControllerStatus"}

    def fields(msg: str) -> set[str]:
        out = set()
        for line in (root / "gt_interfaces" / "msg" / f"{msg}.msg").read_text().splitlines():
            line = line.split("#", 1)[0].strip()
            if line and "=" not in line.split()[1 if len(line.split()) > 1 else 0]:
                out.add(line.split()[1])
        return out

    def leaves(node) -> list[str]:
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    placed = leaves(layout["layout"])
    assert sorted(placed) == sorted(layout["configById"])
    paths = [p["value"] for cfg in layout["configById"].values() for p in cfg.get("paths", [])]
    paths += [cfg["topicPath"] for cfg in layout["configById"].values() if "topicPath" in cfg]
    assert len(paths) >= 15
    for path in paths:
        topic, _, field = path.partition(".")
        assert topic in topic_types, path
        if field:
            assert field in fields(topic_types[topic]), path


def _page_of(state: DashboardState, **kw):
    from bokeh.document import Document

    from gt_ident.dashboard.page import build

    doc = Document()
    build(doc, state, update_ms=1000, **kw)
    refresh = doc.session_callbacks[0].callback
    return doc, refresh


def _sig(st: DashboardState, t0: float, n: int, dt: float = 0.1) -> None:
    for i in range(n):
        st.append("signals", t0 + i * dt, n_gp=100.0, speed_ref=100.0, t5=800.0, t5_ref=800.0, fuel=50.0, vigv=0.0,
                  load_fraction=0.6, load_mw=10.0)


def test_live_page_keeps_only_the_strip_chart_window_in_the_browser():
    """keep_s (the live page: the charts' width): a strip-chart source holds the newest keep_s seconds only,
    whatever max_rows allows; the valve-health trend keeps its whole history; keep_s 0 (bag pages) keeps
    max_rows."""
    st = DashboardState(max_samples=5000)
    _sig(st, 0.0, 3000)                                  # 300 s at 10 Hz
    for k in range(40):
        st.append("health", 10.0 * k, max_abs=0.01, tau=0.02, band=0.001, detectable=0.02, verdict=0,
                  argmax_v=0.5, argmax_u=50.0)
    doc, refresh = _page_of(st, keep_s=60.05, max_rows=4000, max_per_update=100000)
    t = doc.get_model_by_name("src_signals").data["t"]
    assert len(t) == 601 and t[0] == pytest.approx(239.9) and t[-1] == pytest.approx(299.9)
    _sig(st, 300.0, 300)                                 # 30 s more: the window moves on
    refresh()
    t = doc.get_model_by_name("src_signals").data["t"]
    assert len(t) == 601 and t[0] == pytest.approx(269.9) and t[-1] == pytest.approx(329.9)
    assert len(doc.get_model_by_name("src_health").data["t"]) == 40
    full, _ = _page_of(st, keep_s=0.0, max_rows=4000)
    assert len(full.get_model_by_name("src_signals").data["t"]) == 3300


def test_pacer_holds_updates_the_browser_has_not_drawn():
    from gt_ident.dashboard.page import Pacer

    p = Pacer(max_unacked=2, stale_s=10.0)
    assert p.should_send(0.0) and p.send(0.0) == 1
    assert p.should_send(0.5) and p.send(0.5) == 2
    assert not p.should_send(1.0) and not p.should_send(9.9)     # two updates in flight: wait for the page
    p.ack(1, 2.0)
    assert p.should_send(2.0) and p.send(2.0) == 3
    assert not p.should_send(3.0)
    p.ack(7, 3.0)                                     # an acknowledgement of an update never sent is ignored
    assert p.acked == 1 and not p.should_send(11.9)
    assert p.should_send(12.0)                        # no progress for stale_s: send anyway (a hidden tab)
    p.ack(3, 12.5)
    assert p.acked == 3 and p.should_send(12.5)


def test_page_skips_updates_until_the_browser_acknowledges_and_loses_no_window():
    """A page that has not drawn two updates gets none; once it acknowledges, the next update carries what
    it skipped (strip-chart rows thinned to max_per_update, every valve-health window)."""
    st = DashboardState(max_samples=5000)
    _sig(st, 0.0, 10)
    doc, refresh = _page_of(st, keep_s=600.0, max_rows=4000)   # build's refresh: update 1
    sync, src = doc.get_model_by_name("sync"), doc.get_model_by_name("src_signals")
    refresh()                                                   # update 2, nothing drawn yet
    assert sync.text == "2" and len(src.data["t"]) == 10
    _sig(st, 1.0, 500)
    for k in range(5):
        st.append("health", 1.0 + k, max_abs=0.01, tau=0.02, band=0.001, detectable=0.02, verdict=k % 2,
                  argmax_v=0.5, argmax_u=50.0)
    refresh()
    refresh()
    assert sync.text == "2" and len(src.data["t"]) == 10 and not doc.get_model_by_name("src_health").data["t"]
    sync.tags = [2]                                             # the browser drew both
    refresh()
    assert sync.text == "3"
    t = src.data["t"]
    assert len(t) == 10 + 100 and t[-1] == pytest.approx(1.0 + 499 * 0.1)
    assert doc.get_model_by_name("src_health").data["verdict"] == [0, 1, 0, 1, 0]


def test_every_root_is_placed_by_the_template_and_text_panels_are_roots_of_their_own():
    """A Div's text change makes BokehJS lay out its whole root again: the text panels that change every
    refresh must not share a root with the charts, and a root the template does not embed is not shown."""
    from bokeh.models import Div

    from gt_ident.dashboard.page import TEMPLATE

    doc, _ = _page_of(DashboardState())
    names = [r.name for r in doc.roots]
    assert len(set(names)) == len(names) and all(names)
    for name in names:
        assert "{{ embed(roots.%s) }}" % name in TEMPLATE, name
    assert {"status", "verdict", "control"} <= {r.name for r in doc.roots if isinstance(r, Div)}
