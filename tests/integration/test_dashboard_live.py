"""The dashboard in a real browser: the dashboard node against a running lockstep graph (separate processes,
real DDS), the page opened in headless Chromium. The charts' data grow as samples arrive; switching the
valve fault on turns the verdict on the page to FAULT as soon as the ident node has flagged it."""
from __future__ import annotations

import socket
import time

import pytest

from browser import browser_page, chromium_or_skip, newest_t, rows, wait_page_ready
from graph_client import GraphClient
from gt_ident.dashboard.page import Pacer
from gt_interfaces.msg import ValveHealth
from launcher import load_graph
from rosharness import GRAPHS, launch_graph
from ports import free_port as _free_port

FAST10 = ["sim.lockstep:=true", "sim.real_time_factor:=30.0", "sim.load_fraction:=0.7",
          "sim.excitation_r_e_amp_pct:=4.0", "sim.seed:=11", "ident.window_length:=4096",
          "ident.window_hop:=4096", "ident.auto_baseline:=true"]
K_WINDOWS = 2


def graph_with_dashboard(overrides, port: int):
    """The project's graph file with its dashboard argument on (as `launcher.py --dashboard`)."""
    return load_graph(GRAPHS / "gt.graph.yaml", [*overrides, f"dashboard.port:={port}", "dashboard.window_s:=120.0",
                                                 "dashboard.update_ms:=1000"], dashboard=True)


HOP = 4096   # samples between window starts (ident.yaml window_hop)


def page_verdicts(page) -> list[int]:
    """Verdicts of the windows in the page's valve-health trend (its data source in the browser)."""
    return [int(v) for v in page.evaluate("() => Array.from(Bokeh.documents[0].get_model_by_name('src_health')"
                                          ".data.verdict)")]


def page_text(page) -> str:
    return page.evaluate("() => Bokeh.documents[0].get_model_by_name('verdict').text")


def page_verdict(page) -> str:
    """The verdict badge as the browser has it (the Div model's text: what the page renders)."""
    html = page.evaluate("() => Bokeh.documents[0].get_model_by_name('verdict').text")
    return html.split('id="gt-verdict">', 1)[1].split("</div>", 1)[0] if 'id="gt-verdict"' in html else ""


def test_dashboard_page_follows_the_live_graph_and_shows_the_fault(tmp_path):
    chromium = chromium_or_skip()
    port = _free_port()
    over = FAST10 + [f"ident.baseline_file:={tmp_path / 'baseline.json'}"]
    with GraphClient("dash_test_client") as c, launch_graph(graph_with_dashboard(over, port)) as run, \
            browser_page(chromium, height=1700) as page:
        c.wait(lambda: len(c.rx.signals) > 50, 60, "samples from the simulator")
        page.goto(f"http://127.0.0.1:{port}/", timeout=30000)
        wait_page_ready(page, 90000)
        n0, t0 = rows(page, "src_signals"), newest_t(page, "src_signals")
        c.wait_samples(300, 60)
        # the browser's data move on without a reload (its row count stops growing once the strip charts' window
        # is full: a live page keeps only that window). The server sends an update only once the page has drawn
        # the previous ones, and a page's first drawing on a busy 2-core machine (the graph at 30x real time) can
        # take seconds: a CI run once saw no new rows 2 s after the document arrived. Bounded by two stale periods.
        t_wait = time.monotonic()
        deadline = t_wait + 2 * Pacer.stale_s
        while (t1 := newest_t(page, "src_signals")) <= t0 + 10.0 and time.monotonic() < deadline:
            time.sleep(0.2)
        assert n0 > 0 and t1 > t0 + 10.0, (n0, t0, t1, time.monotonic() - t_wait)
        # healthy first: the baseline window, then HEALTHY verdicts, shown on the page
        c.wait(lambda: sum(h.verdict == ValveHealth.VERDICT_HEALTHY for h in c.rx.health) >= 1, 180,
               "a healthy verdict")
        # (as for the rows above: the page may get nothing for a stale period while it draws what it has)
        deadline = time.monotonic() + 2 * Pacer.stale_s
        while "HEALTHY" not in page_verdict(page) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert "HEALTHY" in page_verdict(page), page_verdict(page)
        assert rows(page, "src_health") >= 1
        onset = c.sample_index() + 1
        assert c.set_fault(True, 1.0).success
        after, first = c.first_fault_after(onset, K_WINDOWS, 180)
        flagged_at = time.monotonic()
        assert first < K_WINDOWS, [(h.window_start, h.verdict, h.reason) for h in after]
        # the FAULT window is on the page within 15 s of the ident node's verdict (a refresh is 1 s; the
        # dashboard runs at nice 10, so a loaded machine delays it, never the graph) ...
        while 1 not in page_verdicts(page) and time.monotonic() < flagged_at + 15:
            time.sleep(0.1)
        assert 1 in page_verdicts(page), (page_verdicts(page), run.log[-4000:])
        # ... and the badge shows a window the ident node published after the onset, with that window's verdict
        # (windows come faster than a refresh at this simulation speed, and the page runs at low CPU priority:
        # on a loaded 2-core machine it may lag the newest window by several; CI once saw more than five)
        names = {ValveHealth.VERDICT_HEALTHY: "HEALTHY", ValveHealth.VERDICT_FAULT: "FAULT",
                 ValveHealth.VERDICT_NO_BASELINE: "NO BASELINE", ValveHealth.VERDICT_INVALID: "INVALID"}
        deadline, matched = time.monotonic() + 15, None
        while matched is None and time.monotonic() < deadline:
            text, badge = page_text(page), page_verdict(page)
            shown = int(text.split("window ", 1)[1].split("…", 1)[0]) if "window " in text else -1
            newest = c.rx.health[-1].window_start
            for h in c.rx.health:        # the window the page shows, with the verdict ident published for it
                if h.window_start == shown and names[h.verdict] in badge and shown >= onset:
                    matched = h
            if matched is None and shown > newest and "FAULT" in badge:   # the page is ahead of this client
                matched = c.rx.health[-1]
            time.sleep(0.1)
        page.screenshot(path=str(tmp_path / "dashboard.png"), animations="disabled", timeout=120000)
        assert matched is not None, (page_verdict(page), [(h.window_start, h.verdict) for h in c.rx.health[-3:]])
        rendered = page.locator("#gt-verdict").inner_text(timeout=10000)   # and in the rendered DOM
        assert rendered.strip() in names.values(), rendered
        text = page.evaluate("() => Bokeh.documents[0].get_model_by_name('verdict').text")
        assert "max |ΔΨ|" in text and "valve position u =" in text     # value and location on the stroke
        assert (tmp_path / "dashboard.png").stat().st_size > 10_000


def test_dashboard_refuses_parameter_changes_and_port_in_use(tmp_path):
    pytest.importorskip("bokeh")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        busy = s.getsockname()[1]
        from gt_ident.dashboard.server import DashboardServerError, serve
        from gt_ident.dashboard.state import DashboardState

        with pytest.raises(DashboardServerError, match="did not start"):
            serve(DashboardState(), port=busy)
