"""Fleet segmented SSI (chapter 4): map per file on the workers, reduce on the client (no ROS).

The map/reduce of ``gt_ident.subspace.segments.identify_batches`` with every map step a task on a
worker and only statistics travelling (4.23)-(4.36):

1. map ``file_sums`` (per file: sums and counts of every signal) -> reduce: the group's means, which are
   subtracted from every sample (archival data sit at large operating offsets and (4.1) has no
   constant term; the same detrending as ``gt-ssi --detrend mean``);
2. map ``stats_task`` (per file: its gap-free segments, ``split_record``, and their ``subspace_map``
   statistics) -> reduce: ``merge_subspace_stats``, the rank tests of Theorem 1 ((4.41)-(4.42),
   ``subspace_rank_test``), ``system_from_stats`` -> Â, Ĉ;
3. map ``regression_task`` (per file: ``regression_map`` for Â, Ĉ) -> reduce: ``solve_regression`` ->
   B̂, D̂ and one initial state per segment.

A group is one unit, or (``pooled``) all units of the fleet that share a model. A file that cannot be
read is reported and left out; a group whose merged data fail the rank tests is reported as not
identifiable with the reason. The archive files are CSV/Parquet tables with the columns named in
`SsiColumns` (the sample index column marks gaps: a jump splits a segment, nothing is interpolated).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from gt_ident.fleet.engine import Call
from gt_ident.fleet.spec import FleetSpec
from gt_ident.fleet.store import write_atomic
from gt_ident.subspace.identifiability import DEFAULT_RTOL, IdentifiabilityError
from gt_ident.subspace.regression import merge_regression_stats, modal_basis, solve_regression
from gt_ident.subspace.segments import regression_map, split_record, subspace_map
from gt_ident.subspace.ssi import merge_subspace_stats, subspace_rank_test, system_from_stats

Execute = Callable[[Sequence[Call]], dict[str, Any]]


@dataclass(frozen=True)
class SsiColumns:
    """Which table columns are the inputs, the outputs and the sample index, and the sample period."""

    inputs: tuple[str, ...] = ("n_gp", "vigv_cmd", "lube_oil_pressure")
    outputs: tuple[str, ...] = ("t_brg23", "t_gpthrust")
    index: str = "k"
    period_s: float = 3600.0


def _read(path: str, cols: SsiColumns) -> tuple[np.ndarray, np.ndarray]:
    """(index, data) with data columns inputs + outputs (float)."""
    import pyarrow as pa
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    names = list(cols.inputs + cols.outputs) + [cols.index]
    p = Path(path)
    try:
        if p.suffix.lower() in (".parquet", ".pq"):
            t = pq.read_table(p, columns=names)
        else:
            t = pcsv.read_csv(p, convert_options=pcsv.ConvertOptions(include_columns=names))
    except (pa.ArrowException, OSError) as exc:
        raise ValueError(f"{p.name}: {str(exc).splitlines()[0][:300]}") from exc
    missing = [n for n in names if n not in t.column_names]
    if missing:
        raise ValueError(f"{p.name}: no column {', '.join(missing)}")
    x = np.column_stack([t[n].cast("float64").to_numpy(zero_copy_only=False) for n in names])
    return x[:, -1], x[:, :-1]


def file_sums(path: str, cols: SsiColumns) -> tuple[np.ndarray, int]:
    """Map 1: per-signal sums and the count of finite rows."""
    _, x = _read(path, cols)
    ok = np.all(np.isfinite(x), axis=1)
    return x[ok].sum(axis=0), int(ok.sum())


def _segments(path: str, cols: SsiColumns, means: np.ndarray, rows: int):
    idx, x = _read(path, cols)
    if not np.all(np.isfinite(idx)):
        raise ValueError(f"{Path(path).name}: sample index with NaN")
    z = x - means
    n_u = len(cols.inputs)
    return split_record(z[:, :n_u], z[:, n_u:], idx.astype(np.int64), min_length=2 * rows)


def stats_task(path: str, cols: SsiColumns, means: np.ndarray, rows: int):
    """Map 2: (SubspaceStats of the file's segments or None, their lengths)."""
    segs = _segments(path, cols, means, rows)
    if not segs:
        return None, []
    return subspace_map(segs, rows), [s.length for s in segs]


def regression_task(path: str, cols: SsiColumns, means: np.ndarray, rows: int, basis):
    """Map 3: RegressionStats of the file's segments for the solved Â, Ĉ (None without segments)."""
    segs = _segments(path, cols, means, rows)
    return regression_map(segs, basis) if segs else None


def _groups(spec: FleetSpec, pooled: bool) -> dict[str, list[str]]:
    files = {e.unit: [str(p) for p in (e.ssi_archive or e.archive)] for e in spec.units}
    return {"pooled": [f for fs in files.values() for f in fs]} if pooled else files


def _ok(results: dict, calls: list[Call], failed: list[str]) -> list[tuple[Call, Any]]:
    out = []
    for c in calls:
        r = results.get(c.name)
        if isinstance(r, Exception):
            failed.append(f"{c.args[0]}: {type(r).__name__}: {r}")
        else:
            out.append((c, r))
    return out


def identify_group(name: str, files: list[str], cols: SsiColumns, execute: Execute, order: int | None,
                   rows: int, method: str = "moesp", rtol: float = DEFAULT_RTOL) -> dict:
    """The three map/reduce rounds of the module docstring for one group of files."""
    failed: list[str] = []
    calls = [Call(f"ssi-sum-{name}-{i}", file_sums, (f, cols)) for i, f in enumerate(files)]
    sums = _ok(execute(calls), calls, failed)
    count = sum(n for _, (_, n) in sums)
    if count == 0:
        return {"group": name, "identified": False, "reason": "no readable samples", "failed_files": failed}
    means = sum(s for _, (s, _) in sums) / count
    good = [c.args[0] for c, _ in sums]
    calls = [Call(f"ssi-stats-{name}-{i}", stats_task, (f, cols, means, rows)) for i, f in enumerate(good)]
    parts = [(c, r) for c, r in _ok(execute(calls), calls, failed) if r[0] is not None]
    if not parts:
        return {"group": name, "identified": False, "reason": f"no segment of >= {2 * rows} samples",
                "failed_files": failed}
    stats = merge_subspace_stats([r[0] for _, r in parts])
    lengths = [n for _, r in parts for n in r[1]]
    try:
        test0 = subspace_rank_test(stats, None, rtol)
        if not test0.passes_u:
            raise IdentifiabilityError("data not identifiable: " + test0.reason(), test0)
        a, c, sv, n = system_from_stats(stats, order, method)
        test = subspace_rank_test(stats, n, rtol)
        if not test.passes:
            raise IdentifiabilityError("data not identifiable: " + test.reason(), test)
    except (IdentifiabilityError, ValueError, np.linalg.LinAlgError) as exc:
        return {"group": name, "identified": False, "reason": str(exc), "segments": len(lengths),
                "failed_files": failed}
    basis = modal_basis(a, c)
    files_used = [c_.args[0] for c_, _ in parts]
    calls = [Call(f"ssi-reg-{name}-{i}", regression_task, (f, cols, means, rows, basis))
             for i, f in enumerate(files_used)]
    regs = [r for _, r in _ok(execute(calls), calls, failed) if r is not None]
    sol = solve_regression(merge_regression_stats(regs), basis)
    fit = 100.0 * (1.0 - np.sqrt(sol.rss / np.where(sol.tss > 0, sol.tss, np.inf)))
    return {"group": name, "identified": True, "order": int(n), "rows": rows, "method": method,
            "segments": len(lengths), "samples": int(sum(lengths)), "files": len(files_used),
            "fit_pct": [float(f) for f in np.atleast_1d(fit)], "singular_values": [float(s) for s in sv[:2 * n + 2]],
            "A": np.real(a).tolist(), "B": np.real(sol.b).tolist(), "C": np.real(c).tolist(),
            "D": np.real(sol.d).tolist(), "dt": cols.period_s, "means": means.tolist(),
            "inputs": list(cols.inputs), "outputs": list(cols.outputs), "failed_files": failed}


def ssi_job(spec: FleetSpec, out: str | Path, execute: Execute, cols: SsiColumns = SsiColumns(),
            order: int | None = None, rows: int = 4, pooled: bool = False) -> dict:
    """Every group identified; ``DIR/ssi-<group>.json`` per group; the figures of the last JSON line."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    res = [identify_group(g, fs, cols, execute, order, rows) for g, fs in _groups(spec, pooled).items()]
    for r in res:
        write_atomic(d / f"ssi-{r['group']}.json", lambda tmp, r=r: Path(tmp).write_text(json.dumps(r, indent=1)))
    return {"groups": len(res), "identified": sum(r["identified"] for r in res),
            "not_identified": {r["group"]: r["reason"] for r in res if not r["identified"]},
            "orders": {r["group"]: r.get("order") for r in res},
            "fit_pct": {r["group"]: r.get("fit_pct") for r in res},
            "failed_files": sum(len(r["failed_files"]) for r in res)}
