"""The dashboard page (Bokeh document; core, no rclpy): strip charts, valve health, control, diagnostics.

`build(doc, state, ...)` fills a Bokeh document from a `DashboardState` and adds a periodic callback that
streams what is new (``ColumnDataSource.stream`` with ``rollover``: the browser holds a bounded window too).
Model names (``name=``) are stable so that tests and users' scripts can find them:
``src_signals``, ``src_excitation``, ``src_outer``, ``src_mode``, ``src_health``, ``src_curve``,
``src_plants``, ``src_diag``, ``verdict``, ``control``, ``status``; the valve-health trend: ``src_trend_history``,
``src_trend_cone``, ``src_trend_tau``, ``src_trend_crossing`` (times in ms since the epoch) and ``trend_text``.
"""
from __future__ import annotations

import datetime as dt
import html
import math
import time
from collections import deque
from dataclasses import dataclass
from typing import Mapping

from bokeh.layouts import column
from bokeh.models import (Band, ColumnDataSource, CustomJS, DataRange1d, DataTable, Div, HoverTool, LinearAxis, Range1d,
                          TableColumn)
from bokeh.plotting import figure

from gt_ident.dashboard.state import LEVELS, MODES, STREAMS, VERDICTS, DashboardState, Trend, Update, band_at

COLORS = {"main": "#1f77b4", "ref": "#ff7f0e", "exc": "#2ca02c", "tau": "#d62728", "band": "#9467bd",
          "grey": "#7f7f7f"}
VERDICT_COLORS = ("#2ca02c", "#d62728", "#7f7f7f", "#ff7f0e")
MODE_COLORS = ("#7f7f7f", "#2ca02c", "#ff7f0e")


#: Streams drawn as strip charts over time (trimmed to the window on a live page).
STRIP_STREAMS = ("signals", "excitation", "outer", "mode")


def _rollover(held: deque, new_t: list[float], max_rows: int, keep_s: float) -> int:
    """Rows a page source keeps after streaming ``new_t``: at most ``max_rows``, and with ``keep_s`` > 0 only
    those within ``keep_s`` of the newest (``held``: the t of the rows it holds, updated here)."""
    held.extend(new_t)
    while len(held) > max_rows:
        held.popleft()
    if keep_s > 0.0 and held:
        newest = held[-1]
        while len(held) > 1 and not (held[0] >= newest - keep_s):
            held.popleft()
    return max(len(held), 1)


def _source(name: str, stream: str) -> ColumnDataSource:
    return ColumnDataSource({c: [] for c in ("t",) + STREAMS[stream]}, name=name)


def _strip(title: str, y_label: str, window_s: float, height: int = 190) -> figure:
    p = figure(title=title, height=height, sizing_mode="stretch_width", x_axis_label="t [s]", y_axis_label=y_label,
               x_range=DataRange1d(follow="end", follow_interval=window_s, range_padding=0),
               tools="pan,box_zoom,wheel_zoom,reset,save")
    p.toolbar.logo = None
    return p


def _twin(p: figure, name: str, label: str) -> str:
    p.extra_y_ranges[name] = DataRange1d()
    p.add_layout(LinearAxis(y_range_name=name, axis_label=label), "right")
    return name


def _split_ranges(p: figure) -> None:
    """Each y range auto-scales on its own lines only (a twin axis must not squash the main one)."""
    if isinstance(p.y_range, DataRange1d):
        p.y_range.renderers = [r for r in p.renderers if r.y_range_name == "default"]
    for name, rng in p.extra_y_ranges.items():
        rng.renderers = [r for r in p.renderers if r.y_range_name == name]


def _signal_charts(src: Mapping[str, ColumnDataSource], window_s: float) -> list:
    s, e, o = src["signals"], src["excitation"], src["outer"]
    speed = _strip("Speed N_GP and reference (excitation r_e on the right axis)", "%", window_s)
    speed.line("t", "n_gp", source=s, color=COLORS["main"], legend_label="N_GP")
    speed.line("t", "speed_ref", source=s, color=COLORS["ref"], legend_label="speed ref")
    speed.line("t", "r_e", source=e, color=COLORS["exc"], alpha=0.6, legend_label="r_e",
               y_range_name=_twin(speed, "exc", "r_e [%]"))
    t5 = _strip("Exhaust temperature T5 and reference", "K", window_s)
    t5.line("t", "t5", source=s, color=COLORS["main"], legend_label="T5")
    t5.line("t", "t5_ref", source=s, color=COLORS["ref"], legend_label="T5 ref")
    fuel = _strip("Fuel command (excitation u_e1 and outer-loop command on the right axis)", "%", window_s)
    fuel.line("t", "fuel", source=s, color=COLORS["main"], legend_label="fuel command")
    y2 = _twin(fuel, "exc", "u_e1 / outer [%]")
    fuel.line("t", "u_e1", source=e, color=COLORS["exc"], alpha=0.6, legend_label="u_e1", y_range_name=y2)
    fuel.line("t", "fuel", source=o, color=COLORS["tau"], alpha=0.8, legend_label="outer loop", y_range_name=y2)
    vigv = _strip("VIGV command (excitation u_e2 and outer-loop command on the right axis)", "deg", window_s)
    vigv.line("t", "vigv", source=s, color=COLORS["main"], legend_label="VIGV")
    y2 = _twin(vigv, "exc", "u_e2 / outer [deg]")
    vigv.line("t", "u_e2", source=e, color=COLORS["exc"], alpha=0.6, legend_label="u_e2", y_range_name=y2)
    vigv.line("t", "vigv", source=o, color=COLORS["tau"], alpha=0.8, legend_label="outer loop", y_range_name=y2)
    load = _strip("Load (load disturbance Ω_d on the right axis)", "MW", window_s)
    load.line("t", "load_mw", source=s, color=COLORS["main"], legend_label="load")
    load.line("t", "omega_d", source=e, color=COLORS["exc"], alpha=0.6, legend_label="Ω_d",
              y_range_name=_twin(load, "exc", "Ω_d [MW]"))
    for p in (speed, t5, fuel, vigv, load):
        _split_ranges(p)
        p.legend.location = "top_left"
        p.legend.background_fill_alpha = 0.5
        p.legend.click_policy = "hide"
    return [speed, t5, fuel, vigv, load]


def _valve_charts(src: Mapping[str, ColumnDataSource]) -> list:
    h, c = src["health"], src["curve"]
    trend = figure(title="Valve health: max |ΔΨ| per window, threshold τ, confidence band", height=240,
                   sizing_mode="stretch_width", x_axis_label="t [s] (window end)", y_axis_label="flow-area units",
                   tools="pan,box_zoom,wheel_zoom,reset,save")
    trend.toolbar.logo = None
    trend.line("t", "tau", source=h, color=COLORS["tau"], line_dash="dashed", legend_label="τ")
    trend.line("t", "band", source=h, color=COLORS["band"], line_dash="dotted", legend_label="band at max")
    trend.line("t", "max_abs", source=h, color=COLORS["main"], legend_label="max |ΔΨ|")
    trend.scatter("t", "max_abs", source=h, color="color", size=8)
    trend.add_tools(HoverTool(tooltips=[("t", "@t{0.0}"), ("max |ΔΨ|", "@max_abs{0.0000}"), ("τ", "@tau"),
                                        ("band", "@band{0.0000}"), ("at w", "@argmax_v{0.000}"),
                                        ("at u [%]", "@argmax_u{0.0}")]))
    trend.legend.location = "top_left"
    curve = figure(title="Latest ΔΨ(v) with its confidence band", height=240, sizing_mode="stretch_width",
                   x_axis_label="v = f0(u) (flow area)", y_axis_label="ΔΨ", tools="pan,box_zoom,reset,save")
    curve.toolbar.logo = None
    curve.add_layout(Band(base="v", lower="lo", upper="hi", source=c, fill_alpha=0.25, fill_color=COLORS["band"]))
    curve.line("v", "delta_psi", source=c, color=COLORS["main"], legend_label="ΔΨ")
    curve.line("v", "tau", source=c, color=COLORS["tau"], line_dash="dashed", legend_label="±τ")
    curve.line("v", "mtau", source=c, color=COLORS["tau"], line_dash="dashed")
    curve.legend.location = "top_left"
    return [trend, curve]


#: Columns of the trend panel's sources (`trend_data`).
TREND_SOURCES = {"history": ("t", "max_abs"), "cone": ("t", "mean", "lower", "upper"), "tau": ("t", "tau"),
                 "crossing": ("t", "tau", "lower", "upper")}


def _ms(t: float) -> float:
    return 1000.0 * t


def trend_data(tr: Trend | None) -> dict[str, dict[str, list[float]]]:
    """The trend panel's source data: the segment's windows (max |ΔΨ|), the forecast cone (mean, lower,
    upper), τ across both, and the crossing with its interval at τ (an unbounded end drawn to the cone's end);
    times in ms since the epoch (Bokeh's datetime axis). Empty columns without a trend."""
    out = {name: {c: [] for c in cols} for name, cols in TREND_SOURCES.items()}
    if tr is None:
        return out
    out["history"] = {"t": [_ms(t) for t in tr.history_t], "max_abs": list(tr.history_max_abs)}
    out["cone"] = {"t": [_ms(t) for t in tr.forecast_t], "mean": list(tr.forecast_mean),
                   "lower": list(tr.forecast_lower), "upper": list(tr.forecast_upper)}
    ts = [t for t in (*tr.history_t, *tr.forecast_t) if math.isfinite(t)]
    if ts and math.isfinite(tr.tau):
        out["tau"] = {"t": [_ms(min(ts)), _ms(max(ts))], "tau": [tr.tau, tr.tau]}
    if math.isfinite(tr.crossing_t) and math.isfinite(tr.tau):
        end = max(ts) if ts else tr.crossing_t
        lo = tr.lower_t if math.isfinite(tr.lower_t) else tr.crossing_t
        hi = tr.upper_t if math.isfinite(tr.upper_t) else max(end, tr.crossing_t)
        out["crossing"] = {"t": [_ms(tr.crossing_t)], "tau": [tr.tau], "lower": [_ms(lo)], "upper": [_ms(hi)]}
    return out


#: Times above this are UNIX seconds, shown as dates (UTC); below, seconds of the data's own clock (a simulator
#: started at 0), shown as its days -- the offline tools' convention (`gt_ident.online.prognosis_report`).
EPOCH_MIN_S = 1e9


def _date(t: float, fmt: str = "%Y-%m-%d") -> str:
    """A time as a date (UTC) with ``fmt``, or the data clock's day below EPOCH_MIN_S."""
    if math.isinf(t):
        return "unbounded"
    if not math.isfinite(t):
        return "–"
    if t < EPOCH_MIN_S:
        return f"day {t / 86400.0:.2f}"
    return dt.datetime.fromtimestamp(t, tz=dt.timezone.utc).strftime(fmt)


def crossing_text(tr: Trend | None) -> str:
    """When the trend crosses τ, in words (UTC dates; with the hour when the interval is under two days, the
    ends without the year when it is the crossing's), or why there is no forecast."""
    if tr is None:
        return "no trend: no judged window under this baseline (or recorded before the trend existed)"
    if tr.status == "forecast" and math.isfinite(tr.crossing_t):
        short = math.isfinite(tr.upper_t) and tr.upper_t - tr.lower_t < 2 * 86400.0
        fmt = "%Y-%m-%d %H:%M" if short else "%Y-%m-%d"
        year = _date(tr.crossing_t, "%Y")
        end = lambda t: _date(t, fmt[3:] if _date(t, "%Y") == year else fmt)  # noqa: E731
        return (f"crosses τ on {_date(tr.crossing_t, fmt)} ({_fmt(100 * tr.level, 'g')} %: "
                f"{end(tr.lower_t)} .. {end(tr.upper_t)})")
    if tr.status == "crossed":
        return f"trend above τ since {_date(tr.crossing_t, '%Y-%m-%d %H:%M')}"
    return tr.reason or tr.status


def trend_html(u: Update) -> str:
    tr = u.trend
    text = f"<b>Trend:</b> {html.escape(crossing_text(tr))}"
    if tr is not None:
        text += (f"<br>rate {_fmt(tr.rate_per_day, '+.2e')} ± {_fmt(tr.rate_se_per_day, '.1e')} per day over "
                 f"{tr.windows} judged window(s) since {_date(tr.start_t, '%Y-%m-%d %H:%M')}")
        if math.isfinite(tr.located_crossing_t):
            text += f" · at the located cell: crosses τ on {_date(tr.located_crossing_t)}"
    return f'<div id="gt-trend">{text}</div>'


def _trend_chart(src: Mapping[str, ColumnDataSource]) -> figure:
    h, c, tau, x = (src[f"trend_{k}"] for k in ("history", "cone", "tau", "crossing"))
    p = figure(title="Valve-health trend: max |ΔΨ| of the judged windows since the baseline or the last cleaning, "
                     "forecast band", height=240, sizing_mode="stretch_width", x_axis_type="datetime",
               x_axis_label="window end (UTC)", y_axis_label="flow-area units", tools="pan,box_zoom,wheel_zoom,reset,save")
    p.toolbar.logo = None
    p.add_layout(Band(base="t", lower="lower", upper="upper", source=c, fill_alpha=0.2, fill_color=COLORS["band"]))
    p.line("t", "mean", source=c, color=COLORS["band"], line_dash="dashed", legend_label="trend")
    p.line("t", "tau", source=tau, color=COLORS["tau"], line_dash="dashed", legend_label="τ")
    p.scatter("t", "max_abs", source=h, color=COLORS["main"], size=6, legend_label="max |ΔΨ|")
    p.segment(x0="lower", x1="upper", y0="tau", y1="tau", source=x, color=COLORS["tau"], line_width=4, alpha=0.6,
              legend_label="crossing interval")
    p.scatter("t", "tau", source=x, color=COLORS["tau"], size=10, marker="diamond")
    p.add_tools(HoverTool(tooltips=[("t", "@t{%F %H:%M}"), ("max |ΔΨ|", "@max_abs{0.0000}")],
                          formatters={"@t": "datetime"}))
    p.legend.location = "top_left"
    return p


def _control_charts(src: Mapping[str, ColumnDataSource], window_s: float) -> list:
    m, o = src["mode"], src["outer"]
    mode = _strip("Controller mode (0 BYPASS, 1 ACTIVE, 2 FALLBACK) and scheduled load", "mode", window_s, 170)
    mode.y_range = Range1d(-0.2, 2.2)
    mode.step("t", "mode", source=m, mode="after", color=COLORS["main"], legend_label="mode")
    y2 = _twin(mode, "load", "load fraction")
    mode.line("t", "load_fraction", source=m, color=COLORS["ref"], legend_label="Ω̄", y_range_name=y2)
    mode.line("t", "design_load_fraction", source=m, color=COLORS["grey"], line_dash="dashed",
              legend_label="design Ω̄", y_range_name=y2)
    mode.legend.location = "top_left"
    _split_ranges(mode)
    cmd = _strip("Outer-loop commands", "fuel [%]", window_s, 170)
    cmd.line("t", "fuel", source=o, color=COLORS["main"], legend_label="fuel")
    cmd.line("t", "vigv", source=o, color=COLORS["ref"], legend_label="VIGV [deg]",
             y_range_name=_twin(cmd, "vigv", "VIGV [deg]"))
    cmd.legend.location = "top_left"
    _split_ranges(cmd)
    return [mode, cmd]


def _tables(src: Mapping[str, ColumnDataSource]) -> tuple[DataTable, DataTable]:
    plants = DataTable(source=src["plants"], height=170, sizing_mode="stretch_width", index_position=None,
                       columns=[TableColumn(field="load_fraction", title="Ω̄"), TableColumn(field="n_x", title="n"),
                                TableColumn(field="stable", title="stable"),
                                TableColumn(field="max_abs_eig", title="max |eig|"),
                                TableColumn(field="fit", title="fit %")])
    diag = DataTable(source=src["diag"], height=200, sizing_mode="stretch_width", index_position=None,
                     columns=[TableColumn(field="name", title="status"), TableColumn(field="level", title="level"),
                              TableColumn(field="message", title="message", width=600)])
    return plants, diag


def _badge(text: str, color: str) -> str:
    return (f'<span style="background:{color};color:white;padding:3px 10px;border-radius:4px;'
            f'font-weight:bold">{html.escape(text)}</span>')


def _fmt(x: object, spec: str = ".4f") -> str:
    try:
        v = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return "–"
    return format(v, spec) if math.isfinite(v) else "–"


def verdict_html(u: Update) -> str:
    c = u.curve
    if c is None:
        return "<h3>Valve health</h3>" + _badge("NO VERDICT YET", VERDICT_COLORS[2])
    name = VERDICTS[c.verdict] if 0 <= c.verdict < len(VERDICTS) else f"verdict {c.verdict}"
    color = VERDICT_COLORS[c.verdict] if 0 <= c.verdict < len(VERDICT_COLORS) else COLORS["grey"]
    return (f'<h3>Valve health</h3><div id="gt-verdict">{_badge(name, color)}</div>'
            f"<p>window {c.window[0]}…{c.window[1]} · max |ΔΨ| {_fmt(c.max_abs)} (τ {_fmt(c.tau, 'g')}, "
            f"band {_fmt(band_at(c))}) at w = {_fmt(c.argmax_v, '.3f')}, valve position u = "
            f"{_fmt(c.argmax_u, '.1f')} %{_drawn_note(u)}</p><p><i>{html.escape(c.reason)}</i></p>")


def _drawn_note(u: Update) -> str:
    """Which window the ΔΨ(v) panel shows when it is not the newest (whose verdict has no curve)."""
    d = u.drawn
    if d is u.curve:
        return ""
    if d is None:
        return " · ΔΨ(v): no window with a curve yet"
    name = VERDICTS[d.verdict] if 0 <= d.verdict < len(VERDICTS) else f"verdict {d.verdict}"
    return f" · ΔΨ(v) below: window {d.window[0]}…{d.window[1]} ({name})"


def control_html(u: Update) -> str:
    ctl = u.control
    mode = int(ctl.get("mode", -1))  # type: ignore[arg-type]
    name = MODES[mode] if 0 <= mode < len(MODES) else "NO STATUS"
    color = MODE_COLORS[mode] if 0 <= mode < len(MODE_COLORS) else COLORS["grey"]
    sigma = ", ".join(_fmt(s, ".3f") for s in ctl.get("sigma", ()) or ()) or "–"  # type: ignore[union-attr]
    return (f'<h3>Control</h3><div id="gt-mode">{_badge(name, color)}</div>'
            f"<p>enabled: {bool(ctl.get('enabled'))} · scheduled Ω̄ {_fmt(ctl.get('load_fraction'), '.3f')} "
            f"(design {_fmt(ctl.get('design_load_fraction'), '.2f')}) · σ(Ω̄) [{sigma}] · family of "
            f"{len(u.plants)} plant(s)</p><p><i>{html.escape(str(ctl.get('reason', '')))}</i></p>")


def status_html(u: Update, source: str) -> str:
    worst = max((lvl for lvl, _, _ in u.diagnostics.values()), default=0)
    lvl = LEVELS[worst] if 0 <= worst < len(LEVELS) else str(worst)
    return (f"<h2>gt · unit {html.escape(u.unit or '?')}</h2><p>{html.escape(source)} · t = {_fmt(u.last_t, '.1f')} s"
            f" · diagnostics: {lvl} · page updated {time.strftime('%H:%M:%S')}</p>")


def _curve_data(u: Update) -> dict[str, list[float]]:
    c = u.drawn
    if c is None:
        return {k: [] for k in ("v", "delta_psi", "lo", "hi", "tau", "mtau")}
    band = list(c.band) if len(c.band) == len(c.v) else [math.nan] * len(c.v)
    return {"v": list(c.v), "delta_psi": list(c.delta_psi),
            "lo": [d - b for d, b in zip(c.delta_psi, band)], "hi": [d + b for d, b in zip(c.delta_psi, band)],
            "tau": [c.tau] * len(c.v), "mtau": [-c.tau] * len(c.v)}


#: The page: two columns of separate Bokeh roots. Each text panel and chart group is a layout root of its own
#: because BokehJS re-lays-out the whole root (measuring every axis of every chart in it) whenever a Div's
#: text changes: in one root, the status line changing every refresh cost a headless Chromium on a busy
#: 2-core machine tens of seconds per second of page (it fell behind without bound); as roots of their own
#: a text change lays out that panel alone.
TEMPLATE = """{% block contents %}
{% if logout_url %}<div style="text-align:right;font-family:sans-serif"><a id="gt-logout" href="{{ logout_url }}">log
  out</a></div>{% endif %}
<div style="display:grid;grid-template-columns:minmax(0,1fr) minmax(0,1fr);gap:0 12px;font-family:sans-serif">
  <div style="grid-column:1 / span 2">{{ embed(roots.status) }}{{ embed(roots.sync) }}</div>
  <div>{{ embed(roots.strips) }}</div>
  <div>{{ embed(roots.verdict) }}{{ embed(roots.valve) }}{{ embed(roots.trend_text) }}{{ embed(roots.trend) }}
       {{ embed(roots.control) }}{{ embed(roots.control_charts) }}
       {{ embed(roots.plants) }}<h3>/diagnostics</h3>{{ embed(roots.diag) }}</div>
</div>
{% endblock %}"""


@dataclass
class Pacer:
    """Back-pressure for one page: send an update only while the browser has drawn all but
    ``max_unacked - 1`` of those sent, or when it has acknowledged nothing for ``stale_s`` (a page that
    never answers, e.g. a hidden tab, still gets an update that often). A page on a slow or busy machine
    then shows data at most about one refresh old instead of falling behind without bound with a queue of
    updates it has not drawn; the rows it skipped go out, thinned, with the next update."""

    max_unacked: int = 2
    stale_s: float = 10.0
    sent: int = 0
    acked: int = 0
    last_progress: float = -math.inf

    def ack(self, seq: int, now: float) -> None:
        if self.acked < seq <= self.sent:
            self.acked = seq
            self.last_progress = now

    def should_send(self, now: float) -> bool:
        return self.sent - self.acked < self.max_unacked or now - self.last_progress >= self.stale_s

    def send(self, now: float) -> int:
        if self.sent == self.acked:
            self.last_progress = now
        self.sent += 1
        return self.sent


#: Runs in the browser when an update's sequence number arrives (the last change of an update): after the
#: next frame is drawn, it writes the number back (``tags``), which Bokeh syncs to the server.
ACK_JS = "const seq = Number(m.text); requestAnimationFrame(() => setTimeout(() => { m.tags = [seq]; }, 0));"


def _sync_div() -> Div:
    sync = Div(name="sync", text="0", visible=False, tags=[0])
    sync.js_on_change("text", CustomJS(args={"m": sync}, code=ACK_JS))
    return sync


def _acked(sync: Div) -> int:
    try:
        return int(sync.tags[0]) if sync.tags else 0
    except (TypeError, ValueError):
        return 0


def _roots(status: Div, sync: Div, strips: list, verdict: Div, trend, curve, trend_text: Div, forecast, control: Div,
           mode, cmd, plants: DataTable, diag: DataTable) -> list:
    """The page's roots, named as `TEMPLATE` places them."""
    plants.name, diag.name = "plants", "diag"
    return [status, sync, column(*strips, sizing_mode="stretch_width", name="strips"), verdict,
            column(trend, curve, sizing_mode="stretch_width", name="valve"), trend_text,
            column(forecast, sizing_mode="stretch_width", name="trend"), control,
            column(mode, cmd, sizing_mode="stretch_width", name="control_charts"), plants, diag]


def logout_url(doc) -> str:
    """The server's logout address when the page is behind a login (Bokeh's session context has it), else ""."""
    ctx = getattr(doc, "session_context", None)
    return str(getattr(ctx, "logout_url", None) or "") if ctx is not None else ""


def build(doc, state: DashboardState, source: str = "live", window_s: float = 300.0, update_ms: int = 1000,
          max_rows: int = 6000, max_per_update: int = 100, keep_s: float = 0.0) -> None:
    """Fill ``doc`` and keep it up to date from ``state`` every ``update_ms`` (one cursor per page).

    A page holds at most ``max_rows`` rows per stream and takes at most ``max_per_update`` new rows per
    stream and refresh after the first (evenly thinned when a graph runs faster than real time: a display
    needs no more); the first refresh sends the whole history the state holds. With ``keep_s`` > 0 (the
    live page: the strip charts' width) the strip-chart streams keep only their newest ``keep_s`` seconds in
    the browser: every refresh re-renders every row a chart holds, visible or not, so rows that scrolled out
    of the window would only cost the operator's CPU (the valve-health trend keeps its history).
    """
    src: dict[str, ColumnDataSource] = {name: _source(f"src_{name}", name) for name in STREAMS}
    src["health"].data["color"] = []
    src["curve"] = ColumnDataSource({k: [] for k in ("v", "delta_psi", "lo", "hi", "tau", "mtau")}, name="src_curve")
    src["plants"] = ColumnDataSource({k: [] for k in ("load_fraction", "n_x", "stable", "max_abs_eig", "fit")},
                                     name="src_plants")
    src["diag"] = ColumnDataSource({"name": [], "level": [], "message": []}, name="src_diag")
    for name, data in trend_data(None).items():
        src[f"trend_{name}"] = ColumnDataSource(data, name=f"src_trend_{name}")
    # fixed heights: a text change then re-renders the Div alone instead of re-laying-out the page
    status = Div(name="status", sizing_mode="stretch_width", height=70)
    verdict = Div(name="verdict", sizing_mode="stretch_width", height=130)
    control = Div(name="control", sizing_mode="stretch_width", height=120)
    trend_text = Div(name="trend_text", sizing_mode="stretch_width", height=60)
    plants, diag = _tables(src)
    strips = _signal_charts(src, window_s)
    trend, curve = _valve_charts(src)
    forecast = _trend_chart(src)
    mode, cmd = _control_charts(src, window_s)
    sync = _sync_div()
    pacer = Pacer()
    roots = _roots(status, sync, strips, verdict, trend, curve, trend_text, forecast, control, mode, cmd, plants, diag)
    cursor: dict[str, int] = {}
    last: dict[str, object] = {}
    held: dict[str, deque] = {name: deque() for name in STREAMS}     # t of the rows each page source holds

    def refresh() -> None:
        now = time.monotonic()
        pacer.ack(_acked(sync), now)
        if last.get("started") and not pacer.should_send(now):
            return          # the browser has not drawn the last updates yet: the next one carries these rows
        update()
        sync.text = str(pacer.send(now))     # last change of the update: the browser acknowledges it

    def update() -> None:
        u = state.since(cursor)
        cursor.update(u.cursor)
        for name in STREAMS:
            new = u.rows[name]
            if not new["t"]:
                continue
            n = len(new["t"])
            if last.get("started") and n > max_per_update and name != "health":      # a fast graph: thin evenly for display only
                keep = sorted({round(i * (n - 1) / (max_per_update - 1)) for i in range(max_per_update)})
                new = {k: [v[i] for i in keep] for k, v in new.items()}
            if name == "health":
                new = dict(new, color=[VERDICT_COLORS[int(v)] if v == v and 0 <= int(v) < 4 else COLORS["grey"]
                                       for v in new["verdict"]])
            src[name].stream(new, rollover=_rollover(held[name], new["t"], max_rows,
                                                     keep_s if name in STRIP_STREAMS else 0.0))
        if u.drawn is not last.get("curve"):
            src["curve"].data = _curve_data(u)
            last["curve"] = u.drawn
        if u.trend is not last.get("trend", False):
            for name, data in trend_data(u.trend).items():
                src[f"trend_{name}"].data = data
            last["trend"] = u.trend
        plants_key = tuple(u.plants)
        if plants_key != last.get("plants"):
            src["plants"].data = {"load_fraction": [round(p.load_fraction, 3) for p in u.plants],
                                  "n_x": [p.n_x for p in u.plants], "stable": [str(p.stable) for p in u.plants],
                                  "max_abs_eig": [round(p.max_abs_eig, 4) for p in u.plants],
                                  "fit": [", ".join(f"{f:.0f}" for f in p.fit_pct) for p in u.plants]}
            last["plants"] = plants_key
        diag_key = tuple(sorted(u.diagnostics.items()))
        if diag_key != last.get("diag"):
            src["diag"].data = {"name": [k for k, _ in diag_key],
                                "level": [LEVELS[v[0]] if 0 <= v[0] < 4 else str(v[0]) for _, v in diag_key],
                                "message": [v[1] for _, v in diag_key]}
            last["diag"] = diag_key
        for div, text in ((verdict, verdict_html(u)), (trend_text, trend_html(u)), (control, control_html(u)),
                          (status, status_html(u, source))):
            if div.text != text:
                div.text = text

    refresh()
    last["started"] = True
    for root in roots:
        doc.add_root(root)
    doc.template = TEMPLATE
    doc.template_variables["logout_url"] = logout_url(doc)
    doc.title = f"gt dashboard · {state.unit or source}"
    doc.add_periodic_callback(refresh, update_ms)
