"""Fleet segmented SSI (chapter 4): map per file on the workers, reduce on the client (no ROS).

The map/reduce of `gt_ident.subspace` with every map step a task on a worker and only statistics
travelling -- the same functions ``gt-ssi`` runs in one process (segment search `search_pieces`, reduce
`identify_from_stats`), not a copy of them:

1. map ``file_sums`` (per file: sums and counts of every signal) -> reduce: the group's means, which are
   subtracted from every sample for the search (archival data sit at large operating offsets);
2. map ``pieces_task`` (per file: its gap-free pieces, ``split_record``, each with its exact statistics,
   ``piece_stats``, and its sums) -> reduce: the **segment search** of sections 4.4/4.6
   (``search_pieces``): pieces shorter than Sontag's bound or without input excitation are dropped, the
   rest are added in decreasing excitation while they raise the ranks of Ū_L / W̄_L (4.41)-(4.42), then
   every further piece that satisfies (4.41) on its own (``keep_exciting``: an informative stretch lowers
   the variance, steady operation only adds disturbance);
3. map ``stats_task`` (per file holding pieces used: their exact statistics, de-meaned by the means *of
   the pieces used* -- (4.1) has no constant term, and the means of steady stretches with drifting
   outputs would leave an offset no model explains) -> reduce: Â, Ĉ (4.31)-(4.32) after the rank tests;
4. map ``regression_task`` (the same pieces: ``regression_map`` for Â, Ĉ) -> reduce:
   ``solve_regression`` -> B̂, D̂ and one initial state per segment (4.33)-(4.36).
Rounds 3-4 are `identify_from_stats`, the reduce of ``gt_ident.subspace.segments.identify_batches``.

A group is one unit, or (``pooled``) all units of the fleet that share a model. ``ssi-<group>.json``
holds the model and, per piece, the file, where it is, whether it was used and why (``candidates``). A
file that cannot be read is reported and left out; a group whose pieces fail the rank tests is reported
as not identifiable with the reason. The archive files are CSV/Parquet tables with the columns named in
`SsiColumns` (the sample index column marks gaps: a jump splits a segment, nothing is interpolated).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from gt_ident.fleet.engine import Call
from gt_ident.fleet.spec import FleetSpec
from gt_ident.fleet.store import write_atomic
from gt_ident.subspace import (IdentifiabilityError, METHODS, PieceStats, RegressionBasis, RegressionStats, SSIResult,
                               Segment, SubspaceStats, identify_from_stats, merge_subspace_stats, min_segment_length,
                               piece_stats, regression_map, search_pieces, split_record, subspace_map)

Execute = Callable[[Sequence[Call]], dict[str, Any]]

#: Rank tolerance of the search and the tests (as ``gt-ssi --rtol``): archival data are noisy.
DEFAULT_SSI_RTOL = 1e-3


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


def _pieces(path: str, cols: SsiColumns, means: np.ndarray):
    """(gap-free pieces of the de-meaned file, the sample index of each piece's first row)."""
    idx, x = _read(path, cols)
    if not np.all(np.isfinite(idx)):
        raise ValueError(f"{Path(path).name}: sample index with NaN")
    z = x - means
    n_u = len(cols.inputs)
    pieces = split_record(z[:, :n_u], z[:, n_u:], idx.astype(np.int64), min_length=1)
    return pieces, [int(idx[p.start]) for p in pieces]


def pieces_task(path: str, cols: SsiColumns, means: np.ndarray, rows: int,
                min_length: int) -> tuple[list[PieceStats], list[int], list[np.ndarray]]:
    """Map 2: every gap-free piece of the file with its exact statistics (None below ``min_length``),
    the sample index where it starts and the sums of its de-meaned signals."""
    pieces, k0 = _pieces(path, cols, means)
    sums = [np.concatenate([p.u.sum(axis=0), p.y.sum(axis=0)]) for p in pieces]
    return piece_stats(pieces, rows, min_length), k0, sums


def _chosen(path: str, starts: Sequence[int], cols: SsiColumns, means: np.ndarray) -> list[Segment]:
    pieces, _ = _pieces(path, cols, means)
    by_start = {p.start: p for p in pieces}
    missing = [s for s in starts if s not in by_start]
    if missing:
        raise ValueError(f"{Path(path).name}: no piece starts at row {missing[0]} any more (file changed?)")
    return [by_start[s] for s in starts]


def stats_task(path: str, starts: Sequence[int], cols: SsiColumns, means: np.ndarray, rows: int) -> SubspaceStats:
    """Map 3: exact statistics of the pieces of the file that start at the rows ``starts``, de-meaned by
    the means of the pieces used."""
    return subspace_map(_chosen(path, starts, cols, means), rows, exact=True)


def regression_task(path: str, starts: Sequence[int], cols: SsiColumns, means: np.ndarray,
                    basis: RegressionBasis) -> RegressionStats:
    """Map 4: RegressionStats of the pieces of the file that start at the rows ``starts`` (in that order)."""
    return regression_map(_chosen(path, starts, cols, means), basis)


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


@dataclass(frozen=True)
class SsiSettings:
    """The chapter-4 settings of a job: model order, block rows, method, rank tolerance, the shortest
    candidate (None: Sontag's bound) and whether pieces exciting on their own are kept after the tests pass."""

    order: int = 3
    rows: int = 4
    method: str = "moesp"
    rtol: float = DEFAULT_SSI_RTOL
    min_length: int | None = None
    max_segments: int | None = None
    keep_exciting: bool = True

    def __post_init__(self) -> None:
        ints = (self.order, self.rows) + tuple(v for v in (self.min_length, self.max_segments) if v is not None)
        if any(isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in ints):
            raise ValueError(f"order, rows, min_length and max_segments must be positive integers: {self}")
        if 2 * self.rows <= self.order:
            raise ValueError(f"rows = {self.rows} too few for order {self.order}: Theorem 1 needs 2*rows > n")
        if not (np.isfinite(self.rtol) and 0.0 < self.rtol < 1.0):
            raise ValueError(f"rtol must be in (0, 1), got {self.rtol}")
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")


def _candidates(parts: list[tuple[Call, Any]], cands) -> list[dict]:
    """One row per piece: its file, row, sample index, length, rank of its inputs, used or not and why."""
    out, k = [], 0
    for c, (ps, k0, _) in parts:
        for p, kk in zip(ps, k0):
            cd = cands[k]
            out.append({"file": Path(c.args[0]).name, "path": c.args[0], "row": int(p.start), "k_start": kk,
                        "length": int(p.length), "rank_u": int(cd.rank_u), "used": bool(cd.used),
                        "reason": cd.reason})
            k += 1
    return out


def _map_used(tag: str, fn: Callable, execute: Execute, used: dict[str, list[int]], *args) -> list:
    """``fn(file, starts, *args)`` on every file holding pieces used (``used``: file -> rows where they
    start); ValueError if one fails."""
    calls = [Call(f"{tag}-{i}", fn, (f, starts, *args)) for i, (f, starts) in enumerate(used.items())]
    failed: list[str] = []
    got = _ok(execute(calls), calls, failed)
    if failed:
        raise ValueError(f"map {tag} failed: " + "; ".join(failed))
    return [r for _, r in got]


def _model_doc(res: SSIResult, cols: SsiColumns, means: np.ndarray) -> dict:
    return {"order": int(res.order), "rows": int(res.rows), "method": res.method,
            "fit_pct": [float(f) for f in np.atleast_1d(res.fit)],
            "singular_values": [float(s) for s in res.singular_values[:2 * res.order + 2]],
            "A": np.real(res.sys.A).tolist(), "B": np.real(res.sys.B).tolist(), "C": np.real(res.sys.C).tolist(),
            "D": np.real(res.sys.D).tolist(), "dt": cols.period_s, "means": means.tolist(),
            "inputs": list(cols.inputs), "outputs": list(cols.outputs), "notes": list(res.notes),
            "rank_test": res.rank_test.as_dict()}


def identify_group(name: str, files: list[str], cols: SsiColumns, execute: Execute,
                   settings: SsiSettings = SsiSettings()) -> dict:
    """The three map/reduce rounds of the module docstring for one group of files."""
    st = settings
    failed: list[str] = []
    calls = [Call(f"ssi-sum-{name}-{i}", file_sums, (f, cols)) for i, f in enumerate(files)]
    sums = _ok(execute(calls), calls, failed)
    count = sum(n for _, (_, n) in sums)
    if count == 0:
        return {"group": name, "identified": False, "reason": "no readable samples", "failed_files": failed}
    means = sum(s for _, (s, _) in sums) / count
    min_len = min_segment_length(st.order, st.rows, len(cols.inputs), st.min_length)
    calls = [Call(f"ssi-pieces-{name}-{i}", pieces_task, (c.args[0], cols, means, st.rows, min_len))
             for i, (c, _) in enumerate(sums)]
    parts = _ok(execute(calls), calls, failed)
    pieces = [p for _, (ps, _, _) in parts for p in ps]
    owner = [c.args[0] for c, (ps, _, _) in parts for _ in ps]
    piece_sums = [z for _, (_, _, zs) in parts for z in zs]
    chosen, test, cands, _ = search_pieces(pieces, st.order, st.rows, st.rtol, min_len, st.max_segments,
                                           st.keep_exciting)
    doc = {"group": name, "candidates": _candidates(parts, cands),
           "search": None if test is None else test.as_dict(), "min_length": min_len, "failed_files": failed}
    if test is None or not test.passes_w:
        why = test.reason() if test is not None else (f"no gap-free piece of >= {min_len} samples with input "
                                                       "excitation (4.41)")
        return {**doc, "identified": False, "reason": f"segment search: not identifiable: {why}"}
    order = sorted(chosen, key=lambda k: (files.index(owner[k]), pieces[k].start))
    used: dict[str, list[int]] = {}
    for k in order:
        used.setdefault(owner[k], []).append(pieces[k].start)
    lengths = [pieces[k].length for k in order]
    means = means + sum(piece_sums[k] for k in order) / sum(lengths)     # the means of the pieces used
    try:
        stats = merge_subspace_stats(_map_used(f"ssi-stats-{name}", stats_task, execute, used, cols, means, st.rows))
        regress = partial(_map_used, f"ssi-reg-{name}", regression_task, execute, used, cols, means)
        res = identify_from_stats(stats, lengths, regress, st.order, st.method, cols.period_s, st.rtol)
    except (IdentifiabilityError, ValueError, np.linalg.LinAlgError) as exc:
        return {**doc, "identified": False, "reason": str(exc)}
    return {**doc, "identified": True, **_model_doc(res, cols, means), "segments": len(order),
            "samples": int(sum(pieces[k].length for k in order)), "files": len(used),
            "candidates_total": len(pieces)}


def ssi_job(spec: FleetSpec, out: str | Path, execute: Execute, cols: SsiColumns = SsiColumns(),
            settings: SsiSettings = SsiSettings(), pooled: bool = False, plots: bool = True) -> dict:
    """Every group identified; ``DIR/ssi-<group>.json`` (and with ``plots`` the figure of its segment search,
    ``DIR/ssi-<group>-segments.png``) per group; the figures of the last JSON line."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    res = [identify_group(g, fs, cols, execute, settings) for g, fs in _groups(spec, pooled).items()]
    for r in res:
        write_atomic(d / f"ssi-{r['group']}.json", lambda tmp, r=r: Path(tmp).write_text(json.dumps(r, indent=1)))
        if plots:
            from gt_ident.fleet.ssi_report import plot_candidates

            plot_candidates(r, d / f"ssi-{r['group']}-segments.png")
    return {"groups": len(res), "identified": sum(r["identified"] for r in res),
            "not_identified": {r["group"]: r["reason"] for r in res if not r["identified"]},
            "orders": {r["group"]: r.get("order") for r in res},
            "fit_pct": {r["group"]: r.get("fit_pct") for r in res},
            "segments_used": {r["group"]: sum(c["used"] for c in r.get("candidates", [])) for r in res},
            "candidates": {r["group"]: len(r.get("candidates", [])) for r in res},
            "failed_files": sum(len(r["failed_files"]) for r in res)}
