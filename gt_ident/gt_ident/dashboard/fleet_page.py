"""The dashboard on a gt-fleet valve-health result folder (core, no rclpy): per-unit ΔΨ trends.

Reads ``DIR/windows.parquet`` (one row per window, written by ``gt-fleet valve-health``: unit, source,
start/end time, verdict, max |ΔΨ|, its location, band, τ, fit %, converged, ...) and shows, per unit, max |ΔΨ|
over calendar time with τ and the band, coloured by verdict, plus a fleet summary table (windows, faults,
first window flagged) and the flagged windows. The page re-reads the table when the file changes, so it
follows a job that is still running.
"""
from __future__ import annotations

import html
import math
from dataclasses import dataclass
from datetime import datetime, timezone
from functools import partial
from pathlib import Path

from bokeh.application import Application
from bokeh.application.handlers.function import FunctionHandler
from bokeh.layouts import column
from bokeh.models import ColumnDataSource, DataTable, DateFormatter, Div, HoverTool, TableColumn
from bokeh.plotting import figure
from gt_ident.dashboard.errors import FleetError

TABLE = "windows.parquet"
VERDICT_COLORS = {"healthy": "#2ca02c", "fault": "#d62728", "invalid": "#ff7f0e", "no_baseline": "#7f7f7f"}


@dataclass(frozen=True)
class FleetRows:
    rows: tuple[dict, ...]
    mtime: float


def read_rows(folder: str | Path) -> FleetRows:
    """The window rows of a result folder (raises `FleetError` with the reason)."""
    path = Path(folder) / TABLE
    if not Path(folder).is_dir():
        raise FleetError(f"{folder}: not a folder")
    if not path.is_file():
        raise FleetError(f"{folder}: no {TABLE} (not a gt-fleet valve-health result folder)")
    try:
        import pyarrow.parquet as pq

        table = pq.read_table(path)
    except Exception as exc:          # noqa: BLE001 - any unreadable table is the same user error
        raise FleetError(f"{path}: not a readable Parquet table ({exc})") from None
    need = {"unit", "verdict", "end_time", "max_abs_dpsi"}
    missing = need - set(table.column_names)
    if missing:
        raise FleetError(f"{path}: columns {sorted(missing)} missing (not a gt-fleet window table)")
    return FleetRows(tuple(table.to_pylist()), path.stat().st_mtime)


def _num(x) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v if math.isfinite(v) else math.nan


def _time(x) -> float:
    """Milliseconds since the epoch (Bokeh's datetime axis unit)."""
    if isinstance(x, datetime):
        return (x if x.tzinfo else x.replace(tzinfo=timezone.utc)).timestamp() * 1000.0
    return _num(x)


def _date(x) -> str:
    t = _time(x)
    return "?" if math.isnan(t) else datetime.fromtimestamp(t / 1000.0, tz=timezone.utc).strftime("%Y-%m-%d %H:%M")


def unit_series(rows, unit: str) -> dict[str, list]:
    mine = sorted((r for r in rows if r["unit"] == unit and r["verdict"] in VERDICT_COLORS),
                  key=lambda r: _time(r.get("end_time")))
    return {"t": [_time(r.get("end_time")) for r in mine], "max_abs": [_num(r.get("max_abs_dpsi")) for r in mine],
            "tau": [_num(r.get("tau")) for r in mine], "band": [_num(r.get("band")) for r in mine],
            "verdict": [r["verdict"] for r in mine], "color": [VERDICT_COLORS[r["verdict"]] for r in mine],
            "source": [str(r.get("source", "")) for r in mine],
            "at_u": [_num(r.get("argmax_u")) for r in mine], "reason": [str(r.get("reason", "")) for r in mine]}


def summary_rows(rows) -> dict[str, list]:
    units = sorted({r["unit"] for r in rows})
    out: dict[str, list] = {k: [] for k in ("unit", "windows", "faults", "invalid", "failed", "first", "max")}
    for u in units:
        mine = [r for r in rows if r["unit"] == u]
        faults = sorted((r for r in mine if r["verdict"] == "fault"), key=lambda r: _time(r.get("end_time")))
        vals = [_num(r.get("max_abs_dpsi")) for r in mine if not math.isnan(_num(r.get("max_abs_dpsi")))]
        out["unit"].append(u)
        out["windows"].append(sum(r["verdict"] in VERDICT_COLORS for r in mine))
        out["faults"].append(len(faults))
        out["invalid"].append(sum(r["verdict"] == "invalid" for r in mine))
        out["failed"].append(sum(r["verdict"] not in VERDICT_COLORS for r in mine))
        out["first"].append(f"{faults[0].get('source', '')} (ends {_date(faults[0].get('end_time'))})" if faults else "–")
        out["max"].append(round(max(vals), 5) if vals else math.nan)
    return out


def _trend(unit: str, src: ColumnDataSource) -> figure:
    p = figure(title=f"{unit}: max |ΔΨ| per window", height=230, sizing_mode="stretch_width",
               x_axis_type="datetime", y_axis_label="flow-area units", tools="pan,box_zoom,wheel_zoom,reset,save",
               name=f"trend_{unit}")
    p.toolbar.logo = None
    p.line("t", "tau", source=src, color="#d62728", line_dash="dashed", legend_label="τ")
    p.line("t", "band", source=src, color="#9467bd", line_dash="dotted", legend_label="band at max")
    p.line("t", "max_abs", source=src, color="#1f77b4", legend_label="max |ΔΨ|")
    p.scatter("t", "max_abs", source=src, color="color", size=7)
    p.add_tools(HoverTool(tooltips=[("end", "@t{%F %H:%M}"), ("max |ΔΨ|", "@max_abs{0.0000}"),
                                    ("verdict", "@verdict"), ("at u [%]", "@at_u{0.0}"), ("file", "@source"),
                                    ("why", "@reason")], formatters={"@t": "datetime"}))
    p.legend.location = "top_left"
    return p


def build_fleet(doc, folder: Path, poll_ms: int = 3000) -> None:
    first = read_rows(folder)
    state = {"mtime": first.mtime}
    units = sorted({r["unit"] for r in first.rows})
    sources = {u: ColumnDataSource(unit_series(first.rows, u), name=f"src_unit_{u}") for u in units}
    summary = ColumnDataSource(summary_rows(first.rows), name="src_fleet_summary")
    flagged = ColumnDataSource(name="src_fleet_flagged")
    head = Div(name="fleet_head", sizing_mode="stretch_width", height=70)

    def fill(rows) -> None:
        for u, s in sources.items():
            s.data = unit_series(rows, u)
        summary.data = summary_rows(rows)
        bad = [r for r in rows if r["verdict"] == "fault"]
        flagged.data = {"unit": [r["unit"] for r in bad], "source": [str(r.get("source", "")) for r in bad],
                        "end": [_time(r.get("end_time")) for r in bad],
                        "max": [round(_num(r.get("max_abs_dpsi")), 5) for r in bad],
                        "reason": [str(r.get("reason", "")) for r in bad]}
        n_fault = len({r["unit"] for r in bad})
        head.text = (f"<h2>gt fleet · {html.escape(str(folder))}</h2><p>{len(units)} units · {len(rows)} rows · "
                     f"{n_fault} unit(s) with a fault</p>")

    fill(first.rows)
    table = DataTable(source=summary, height=min(60 + 28 * len(units), 400), sizing_mode="stretch_width",
                      index_position=None, columns=[TableColumn(field=k, title=t) for k, t in (
                          ("unit", "unit"), ("windows", "windows"), ("faults", "faults"), ("invalid", "invalid"),
                          ("failed", "failed files"), ("first", "first window flagged"), ("max", "max |ΔΨ|"))])
    flagged_table = DataTable(source=flagged, height=220, sizing_mode="stretch_width", index_position=None,
                              columns=[TableColumn(field="unit", title="unit"), TableColumn(field="source", title="file"),
                                       TableColumn(field="end", title="window end",
                                                   formatter=DateFormatter(format="%Y-%m-%d %H:%M")),
                                       TableColumn(field="max", title="max |ΔΨ|"),
                                       TableColumn(field="reason", title="why")])

    def poll() -> None:
        try:
            mtime = (Path(folder) / TABLE).stat().st_mtime
            if mtime != state["mtime"]:
                got = read_rows(folder)
                state["mtime"] = got.mtime
                fill(got.rows)
        except (OSError, FleetError):
            pass                          # a table being rewritten: keep what is shown, try again

    doc.add_root(column(head, table, *(_trend(u, sources[u]) for u in units), Div(text="<h3>Flagged windows</h3>"),
                        flagged_table, sizing_mode="stretch_width"))
    doc.title = f"gt fleet · {folder}"
    doc.add_periodic_callback(poll, poll_ms)


def serve_fleet(folder: str | Path, port: int = 5006, address: str = "127.0.0.1", access=None):
    """Serve the fleet page (raises `FleetError` before starting when the folder is not a result folder);
    ``access``: a `gt_ident.dashboard.access.Access` (TLS and login, required off loopback)."""
    from gt_ident.dashboard.access import Access
    from gt_ident.dashboard.server import serve_app

    folder = Path(folder)
    read_rows(folder)
    return serve_app(Application(FunctionHandler(partial(build_fleet, folder=folder))), port=port, address=address,
                     access=access or Access())

