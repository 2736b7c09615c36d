"""Fleet jobs as task lists: the client plans, the workers read and fit (no ROS).

`valve_health(spec, win, out, execute)` runs one baseline task per unit and one task per unit for its
archive files (`valve.unit_task`) that takes the unit's baseline as a dependency (`engine.Ref`: it starts as
soon as that baseline exists) through ``execute``. A unit's files are judged one after the other, in time
order, by one valve monitor, so a reference carried across an outer-loop redesign in one file goes on in the
next (as the live node carries it); the parallelism is across units (the other jobs, ``gt-fleet ssi``, stay
one task per file) (``engine.run`` on a Dask client, or
``engine.run_serial``), and returns the window table sorted by unit, source and window start with each
unit's valve-health trend (its judged windows in time order through `gt_ident.online.prognosis`, as
``gt-valve-health`` does). The client only reads the small profile files; the archive is read by the workers.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from gt_ident.fleet.engine import Call, Ref
from gt_ident.fleet.spec import FleetSpec, UnitEntry
from gt_ident.fleet.store import sweep_partial
from gt_ident.fleet.unit import FleetUnit, ProfileError, load_unit
from gt_ident.fleet.valve import (BaselineResult, WindowConfig, baseline_task, failed_row, row_schema,
                                  sample_of_row, unit_task)
from gt_ident.online import PrognosisConfig, ValveTrend, valve_trend

Execute = Callable[[Sequence[Call]], dict[str, Any]]


@dataclass(frozen=True)
class ValveHealthRun:
    """The result table (pyarrow), the baselines per unit, notes (unusable profiles, empty globs), time,
    and the valve-health trend per unit."""

    table: Any
    baselines: dict[str, BaselineResult]
    notes: tuple[str, ...]
    seconds: float
    trends: dict[str, ValveTrend] = field(default_factory=dict)


def label(spec: FleetSpec, path: Path) -> str:
    """A file's name in the table: relative to the fleet folder when inside it (same on every host)."""
    root = spec.path.resolve().parent
    try:
        return str(path.resolve().relative_to(root))
    except ValueError:
        return str(path)


def _units(spec: FleetSpec) -> tuple[dict[str, FleetUnit], dict[str, str]]:
    ok, bad = {}, {}
    for e in spec.units:
        try:
            ok[e.unit] = load_unit(e.profile, e.unit)
        except ProfileError as exc:
            bad[e.unit] = str(exc)
    return ok, bad


def _failed_result(entry: UnitEntry, res: object) -> BaselineResult:
    if isinstance(res, BaselineResult):
        return res
    return BaselineResult(entry.unit, None, f"baseline task failed: {res!r}", "none")


def unit_trends(rows: Sequence[dict], units: Sequence[str], cfg: PrognosisConfig) -> dict[str, ValveTrend]:
    """Each unit's trend from its rows' judged windows (a unit without one: no judged windows)."""
    samples: dict[str, list] = {u: [] for u in units}
    for r in rows:
        s = sample_of_row(r)
        if s is not None:
            samples.setdefault(r["unit"], []).append(s)
    return {u: valve_trend(ss, cfg) for u, ss in samples.items()}


def valve_health(spec: FleetSpec, win: WindowConfig, out: str | Path, execute: Execute,
                 prognosis: PrognosisConfig = PrognosisConfig()) -> ValveHealthRun:
    """See module docstring."""
    import pyarrow as pa

    t0 = time.perf_counter()
    out = str(out)
    units, bad = _units(spec)
    notes = [f"{u}: profile unusable: {why}" for u, why in bad.items()]
    notes += [n for e in spec.units for n in e.notes]
    base_calls = [Call(f"baseline-{e.unit}", baseline_task, (str(e.baseline), units[e.unit], win, out))
                  for e in spec.units if e.unit in units]
    calls, rows = [], []
    for e in spec.units:
        names = [label(spec, p) for p in e.archive]
        if e.unit not in units:
            rows += [failed_row(e.unit, name, f"profile unusable: {bad[e.unit]}") for name in names]
        elif names:
            calls.append(Call(f"valve-{e.unit}", unit_task, ([str(p) for p in e.archive], units[e.unit],
                                                              Ref(f"baseline-{e.unit}"), win, out), {"labels": names}))
    done = execute(base_calls + calls)
    swept = sweep_partial(Path(out) / "tasks")     # every task has finished: a killed writer's leftovers
    if swept:
        notes.append(f"removed {len(swept)} partial task file(s) of writes a killed worker did not finish")
    bases = {e.unit: _failed_result(e, done.get(f"baseline-{e.unit}")) for e in spec.units if e.unit in units}
    for c in calls:
        res = done.get(c.name)
        if isinstance(res, list):
            rows += res
        else:
            rows += [failed_row(c.args[1].name, name, f"task failed: {res!r}") for name in c.kwargs["labels"]]
    rows.sort(key=lambda r: (r["unit"], r["source"], -1 if r["window_start"] is None else r["window_start"]))
    table = pa.Table.from_pylist(rows, schema=row_schema())
    trends = unit_trends(table.to_pylist(), [e.unit for e in spec.units], prognosis)
    return ValveHealthRun(table, bases, tuple(notes), time.perf_counter() - t0, trends)
