"""``gt-ssi``: segmented subspace identification of archived bags (chapter 4).

    gt-ssi BAG [BAG ...] --inputs n_gp_pct,vigv_cmd_deg,lube_oil_pressure_kpa \\
           --outputs t_brg23_k,t_gpthrust_k --order 3 --rows 4 [--rtol 0.025] [--report DIR]

For each unit (``header.frame_id``; ``--unit`` picks some) it reads the signals from every bag
(`archive_reader`: gaps = sample-index jumps, time gaps, lost chunks), cuts them into gap-free pieces
(never interpolated, no Hankel column spans a gap), searches the pieces for a set that passes the rank
tests of Theorem 1 ((4.41)-(4.42), `segment_search`), identifies one model with one initial state per
segment (`ssi_segments.identify_segments`, (4.25)-(4.36)), tries each chosen segment alone, and prints
the rank tests (Theorem 1 as stated at l = rows block rows, or n + 1 when rows <= n, and separately the
algorithm's own 2l window) and fits.  With ``--report`` it writes per unit: ``model.json`` (A, B, C, D, dt,
operating-point means, initial states, segments with their bag and time range, rank tests, fits) and
PNGs: ``segment_timeline.png`` (like Fig. 4.2), ``ssi_theorem1.png`` (Fig. 4.4: U, state directions, Phi),
``ssi_rank_tests.png`` (the 2l window), ``ssi_singular_values.png`` (automatic / supported / used order),
``ssi_predictions.png`` (Fig. 4.5), ``ssi_magnitudes.png`` (Fig. 4.6).

Signals are ``field`` (of ``--topic``, default /gt/signals), ``/topic:field``, or with ``--profile P.yaml`` a
signal role of the unit profile (its topic field, converted to gt's units). Several topics are joined on
(unit, sample_index) where they all have one, else by header stamp / log time within the profile's
``join_tolerance_s`` (``--join-tolerance``; default half a sample period): a sample one signal lacks is a gap.  ``--detrend mean`` (default) subtracts each unit's mean of every signal over
all its samples: archival data sit at large operating offsets (ambient temperature, nominal pressure),
and the model (4.1) has no constant term; the means are saved with the model.

Exit status: 0 every unit identified, 3 some unit not identifiable (the reason is printed), 2 bad
arguments or unreadable bags.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from gt_ident.bag import join_by_time
from gt_unit.profile import load_profile
from gt_ident.bag import BagError, read_bag
from gt_ident.subspace import (IdentifiabilityError, OrderWarning, RankTest, SSIResult, SearchResult, Segment,
                               identify, identify_segments, merge_regression_stats, plot_magnitudes, plot_predictions,
                               plot_rank_tests, plot_singular_values, plot_theorem1, regression_basis, regression_map,
                               regression_rank_test, search_segments, theorem1_test, window_test)

__all__ = ["Piece", "UnitRecord", "UnitResult", "load_units", "identify_unit", "write_unit_report", "main"]


@dataclass(frozen=True)
class Piece:
    """A gap-free stretch of one unit in one bag: rows ``row0:row0+length`` of the unit record."""

    bag: str
    row0: int
    length: int
    t0: float
    t1: float
    index0: int


@dataclass(frozen=True, eq=False)
class UnitRecord:
    """All samples of one unit, pieces stacked; ``index`` is synthetic (+1 inside a piece, +2 across)."""

    unit: str
    u: np.ndarray
    y: np.ndarray
    t: np.ndarray
    index: np.ndarray
    pieces: tuple[Piece, ...]
    dt: float
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    losses: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class UnitResult:
    unit: str
    search: SearchResult
    model: SSIResult | None
    singles: tuple[tuple[Segment, SSIResult | None, str], ...]
    u_mean: np.ndarray
    y_mean: np.ndarray
    reason: str
    validation: tuple[int, int] | None = None            # (row0, length) of the held-out piece
    files: list[Path] = field(default_factory=list)
    theorem1: RankTest | None = None                    # Theorem 1 as stated on the chosen segments together
    segment_theorem1: tuple[RankTest, ...] = ()         # ... and on each chosen segment alone

    @property
    def ok(self) -> bool:
        return self.model is not None


def _parse_signals(spec: str, topic: str, profile=None) -> list[tuple[str, str]]:
    """``field``, ``/topic:field`` or (with a profile) a signal role such as ``bearing_temperature_23``."""
    out = []
    for s in spec.split(","):
        s = s.strip()
        if not s:
            continue
        if ":" in s:
            tp, f = s.split(":", 1)
        elif profile is not None and profile.has(s):
            tp, f = profile.topic_fields((s,))[s]
        else:
            tp, f = topic, s
        out.append((tp, f))
    if not out:
        raise ValueError("empty signal list")
    return out


def _conversions(spec: str, profile) -> list:
    """The profile's unit conversion of each role in ``spec`` (None: not a role, used as logged)."""
    names = [s.strip() for s in spec.split(",") if s.strip()]
    return [profile.signal(n).conversion if profile is not None and ":" not in n and profile.has(n) else None
            for n in names]


def _join(streams: dict[str, object], sigs: list[tuple[str, str]], tolerance: float | None = None,
          period: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Columns of ``sigs`` on common rows. Returns (values, t, index).

    One topic: all its rows. Every topic with gt's sample_index: exact join on it. Otherwise (e.g. one
    std_msgs/Float64 topic per signal) by time -- header stamp, else log time -- on the first topic's rows,
    each sample within ``tolerance`` (default half its sample period) of a row; a row some signal lacks
    is NaN (a gap: the caller breaks the segment there), never interpolated."""
    topics = list(dict.fromkeys(tp for tp, _ in sigs))
    if len(topics) == 1:
        s = streams[topics[0]]
        idx = s.index if s.index is not None else _time_index(s.t, period or s.sample_period_s)
        return np.column_stack([s.signal(f) for _, f in sigs]), s.t, idx
    if all(streams[tp].index is not None for tp in topics):
        common = None
        for tp in topics:
            common = streams[tp].index if common is None else np.intersect1d(common, streams[tp].index)
        cols = []
        for tp, f in sigs:
            s = streams[tp]
            pos = np.searchsorted(s.index, common)
            cols.append(s.signal(f)[pos])
        s0 = streams[topics[0]]
        return np.column_stack(cols), s0.t[np.searchsorted(s0.index, common)], common
    s0 = streams[topics[0]]
    dt = period or s0.sample_period_s
    if not (np.isfinite(dt) and dt > 0):
        raise BagError(f"{topics[0]}: fewer than two samples: cannot join other topics to it by time")
    tol = 0.5 * dt if tolerance is None else float(tolerance)
    cols = []
    for tp, f in sigs:
        s = streams[tp]
        if s is s0:
            cols.append(np.asarray(s.signal(f), dtype=float))
            continue
        pos = join_by_time(s0.t, s.t, tol)
        cols.append(np.where(pos < 0, np.nan, np.asarray(s.signal(f), dtype=float)[np.maximum(pos, 0)]))
    return np.column_stack(cols), s0.t, _time_index(s0.t, dt)


def _time_index(t: np.ndarray, dt: float) -> np.ndarray:
    """Synthetic sample index from time stamps on a grid of ``dt``: each step rounded to whole periods
    (robust to stamp jitter and to a slightly wrong dt), so a gap is an index jump."""
    if t.size == 0 or not (np.isfinite(dt) and dt > 0):
        return np.arange(t.size)
    return np.r_[0, np.cumsum(np.round(np.diff(t) / dt))].astype(np.int64)


def load_units(bags: Sequence[str | Path], inputs: list[tuple[str, str]], outputs: list[tuple[str, str]],
               units: Sequence[str] | None = None, progress: bool = False, tolerance: float | None = None,
               conversions: Sequence | None = None, sample_period_s: float | None = None) -> dict[str, UnitRecord]:
    """Read the bags and build one `UnitRecord` per unit (gap-free pieces, in time order).

    ``tolerance``: the time join of topics without sample_index (`_join`); ``conversions``: per signal
    (inputs then outputs) a unit conversion to apply (a profile's), or None; ``sample_period_s``: the unit's
    period (a profile's) instead of the one estimated from the stream."""
    from tqdm import tqdm

    topics = sorted({tp for tp, _ in inputs + outputs})
    parts: dict[str, list] = {}
    losses: list[str] = []
    names_in = tuple(f"{tp}:{f}" if tp != inputs[0][0] else f for tp, f in inputs)
    names_out = tuple(f"{tp}:{f}" if tp != inputs[0][0] else f for tp, f in outputs)
    for bag in tqdm(list(bags), desc="reading bags", unit="bag", disable=not progress, file=sys.stderr):
        c = read_bag(bag, topics=topics)
        losses += [x.describe() for x in c.losses]
        found = sorted({s.unit for s in c.streams})
        for unit in found:
            if units and unit not in units:
                continue
            streams = {tp: c.stream(tp, unit) for tp in topics if any(s.topic == tp and s.unit == unit for s in c.streams)}
            if len(streams) < len(topics):
                continue
            vals, t, idx = _join(streams, inputs + outputs, tolerance, sample_period_s)
            for j, conv in enumerate(conversions or ()):
                if conv is not None:
                    vals[:, j] = conv(vals[:, j])
            dt = sample_period_s or streams[topics[0]].sample_period_s
            brk = np.nonzero((np.diff(idx) != 1) | (np.diff(t) > 1.5 * dt) | ~np.isfinite(vals[1:]).all(axis=1)
                             | ~np.isfinite(vals[:-1]).all(axis=1))[0] + 1
            for a, b in zip(np.r_[0, brk], np.r_[brk, len(idx)]):
                seg = vals[a:b]
                ok = np.isfinite(seg).all(axis=1)
                if ok.sum() == 0:
                    continue
                if not ok.all():   # a single non-finite row: drop it (already a break on both sides)
                    keep = np.nonzero(ok)[0]
                    seg, ta, ia = seg[keep], t[a:b][keep], idx[a:b][keep]
                else:
                    ta, ia = t[a:b], idx[a:b]
                parts.setdefault(unit, []).append((float(ta[0]), str(bag), seg, ta, int(ia[0]), dt))
    if units:
        missing = [u for u in units if u not in parts]
        if missing:
            raise BagError(f"no data for unit(s) {missing} in the bags")
    out: dict[str, UnitRecord] = {}
    n_u = len(inputs)
    for unit, plist in parts.items():
        plist.sort(key=lambda p: p[0])
        pieces, us, ys, ts, idxs = [], [], [], [], []
        row, nxt = 0, 0
        for t0, bag, seg, ta, i0, _ in plist:
            n = seg.shape[0]
            pieces.append(Piece(bag, row, n, float(ta[0]), float(ta[-1]), i0))
            us.append(seg[:, :n_u])
            ys.append(seg[:, n_u:])
            ts.append(ta)
            idxs.append(np.arange(nxt, nxt + n))
            nxt += n + 1
            row += n
        dts = [p[5] for p in plist if np.isfinite(p[5])]
        out[unit] = UnitRecord(unit, np.vstack(us), np.vstack(ys), np.concatenate(ts), np.concatenate(idxs),
                               tuple(pieces), float(np.median(dts)) if dts else 1.0, names_in, names_out,
                               tuple(losses))
    return out


def _alone(seg: Segment, order: int | None, rows: int, method: str, dt: float,
           rtol: float) -> tuple[Segment, SSIResult | None, str]:
    """One chosen segment identified on its own. A model whose order the segment's singular values do not
    support (an `OrderWarning`: identify() returns it with excess states, as SLICOT does) counts as identified
    at the order asked for only if the segment alone meets the algorithm's window condition (4.41)-(4.42) at
    that order; otherwise the segment alone is not informative enough for it (Theorem 1)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OrderWarning)
            res = identify(seg.u, seg.y, order=order, rows=rows, method=method, dt=dt, rtol=rtol)
    except (IdentifiabilityError, ValueError) as exc:
        return seg, None, str(exc)
    if order is not None and res.notes:
        test = window_test([seg], order, rows, rtol)      # the window condition at the order asked for
        if not test.passes:
            return seg, None, f"data not identifiable at order {order} alone: {test.reason()} ({res.notes[0]})"
    return seg, res, ""


def identify_unit(rec: UnitRecord, order: int, rows: int, rtol: float, method: str = "moesp",
                  min_length: int | None = None, max_segments: int | None = None, detrend: str = "mean") -> UnitResult:
    """Search the unit's pieces for informative segments and identify (see module docstring).  Order
    warnings are not raised as Python warnings here: they travel with each model (``SSIResult.notes``) and
    are printed and saved."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OrderWarning)
        return _identify_unit(rec, order, rows, rtol, method, min_length, max_segments, detrend)


def _identify_unit(rec: UnitRecord, order: int, rows: int, rtol: float, method: str, min_length: int | None,
                   max_segments: int | None, detrend: str) -> UnitResult:
    if detrend not in ("mean", "none"):
        raise ValueError("detrend must be 'mean' or 'none'")
    u_mean = rec.u.mean(axis=0) if detrend == "mean" else np.zeros(rec.u.shape[1])
    y_mean = rec.y.mean(axis=0) if detrend == "mean" else np.zeros(rec.y.shape[1])
    u, y = rec.u - u_mean, rec.y - y_mean
    search = search_segments(u, y, order=order, rows=rows, index=rec.index, rtol=rtol, min_length=min_length,
                             max_segments=max_segments)
    th1 = _theorem1_of(search.segments, order, rows, rtol)
    singles = []
    for seg in search.segments:
        singles.append(_alone(seg, order, rows, method, rec.dt, rtol))
    if not search.passed:
        why = search.test.reason() if search.test is not None else "no candidate segment long enough"
        return UnitResult(rec.unit, search, None, tuple(singles), u_mean, y_mean, f"not identifiable: {why}",
                          theorem1=th1[0], segment_theorem1=th1[1])
    try:
        model = identify_segments(list(search.segments), order=order, rows=rows, method=method, dt=rec.dt, rtol=rtol,
                                  per_segment_tests=True)
    except (IdentifiabilityError, ValueError) as exc:
        return UnitResult(rec.unit, search, None, tuple(singles), u_mean, y_mean, f"identification failed: {exc}",
                          theorem1=th1[0], segment_theorem1=th1[1])
    used = {s.start for s in search.segments}
    held = [p for p in rec.pieces if p.row0 not in used and p.length >= 4 * rows]
    val = max(held, key=lambda p: p.length) if held else None
    return UnitResult(rec.unit, search, model, tuple(singles), u_mean, y_mean,
                      f"identified from {len(search.segments)} segment(s)",
                      None if val is None else (val.row0, val.length), theorem1=th1[0], segment_theorem1=th1[1])


def theorem1_rows(order: int, rows: int) -> int:
    """Block rows for Theorem 1 as stated: ``rows`` when it exceeds the order (as in 4.5.2: n = 3, l = 4),
    else the smallest l the theorem allows, n + 1."""
    return rows if rows > order else order + 1


def _theorem1_of(segments: Sequence[Segment], order: int, rows: int,
                 rtol: float) -> tuple[RankTest | None, tuple[RankTest, ...]]:
    """Theorem 1 as stated ((4.41)-(4.42), l block rows, (4.42) noise-aware) together and per segment."""
    ell = theorem1_rows(order, rows)
    segs = [s for s in segments if s.length >= ell]
    if not segs:
        return None, ()
    return (theorem1_test(segs, order, ell, rtol=rtol),
            tuple(theorem1_test([s], order, ell, rtol=rtol) for s in segs))


def _test_dict(t: RankTest) -> dict:
    return t.as_dict()


def _piece_of(rec: UnitRecord, row: int) -> Piece:
    return next(p for p in rec.pieces if p.row0 <= row < p.row0 + p.length)


def model_dict(rec: UnitRecord, res: UnitResult) -> dict:
    segs = []
    for s in res.search.segments:
        p = _piece_of(rec, s.start)
        off = s.start - p.row0
        segs.append({"bag": p.bag, "unit": rec.unit, "row": s.start, "length": s.length,
                     "t_start_s": float(rec.t[s.start]), "t_end_s": float(rec.t[s.start + s.length - 1]),
                     "sample_index_start": p.index0 + off})
    d = {"unit": rec.unit, "inputs": list(rec.inputs), "outputs": list(rec.outputs), "dt": rec.dt,
         "identified": res.ok, "reason": res.reason, "u_mean": res.u_mean.tolist(), "y_mean": res.y_mean.tolist(),
         "segments": segs, "concatenated_test": None if res.search.test is None else _test_dict(res.search.test),
         "theorem1_concatenated": None if res.theorem1 is None else _test_dict(res.theorem1),
         "theorem1_segments": [_test_dict(t) for t in res.segment_theorem1],
         "single_segments": [{"row": s.start, "length": s.length, "identified": m is not None, "reason": why,
                              "fit_pct": None if m is None else m.fit.tolist()} for s, m, why in res.singles],
         "bag_losses": list(rec.losses)}
    if res.model is not None:
        m = res.model
        d.update({"order": m.order, "rows": m.rows, "method": m.method,
                  "A": np.asarray(m.sys.A).tolist(), "B": np.asarray(m.sys.B).tolist(),
                  "C": np.asarray(m.sys.C).tolist(), "D": np.asarray(m.sys.D).tolist(),
                  "x0": np.asarray(m.x0).tolist(), "fit_pct": m.fit.tolist(), "rms": m.rms.tolist(),
                  "supported_order": m.supported_order, "notes": list(m.notes),
                  "singular_values": m.singular_values.tolist(),
                  "poles": [[float(z.real), float(z.imag)] for z in np.linalg.eigvals(np.asarray(m.sys.A))],
                  "segment_tests": [_test_dict(t) for t in m.segment_tests]})
    return d


def plot_timeline(folder: Path, rec: UnitRecord, res: UnitResult, filename: str = "segment_timeline.png") -> Path:
    """Like Fig. 4.2: each output normalised, against hours of fired operation (gaps squeezed out), with the
    segments used for identification highlighted."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    out = folder / filename
    hours = np.arange(rec.y.shape[0]) * rec.dt / 3600.0
    fig, axes = plt.subplots(rec.y.shape[1], 1, figsize=(9, 2.4 * rec.y.shape[1]), sharex=True, squeeze=False)
    colors = ("tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple")
    for o in range(rec.y.shape[1]):
        ax = axes[o, 0]
        yo = rec.y[:, o]
        yn = (yo - yo.min()) / max(yo.max() - yo.min(), 1e-12)
        for p in rec.pieces:
            sl = slice(p.row0, p.row0 + p.length)
            ax.plot(hours[sl], yn[sl], color="0.6", lw=0.8)
        for k, s in enumerate(res.search.segments):
            sl = slice(s.start, s.start + s.length)
            ax.plot(hours[sl], yn[sl], color=colors[k % len(colors)], lw=1.4, label=f"segment {k + 1} ({s.length} samples)")
        for p in rec.pieces[1:]:
            ax.axvline(hours[p.row0], color="0.85", lw=0.5)
        ax.set_ylabel(f"{rec.outputs[o]} (normalised)")
        ax.grid(True, alpha=0.3)
        if res.search.segments:
            ax.legend(fontsize=7, loc="upper right")
    axes[0, 0].set_title(f"unit {rec.unit}: {len(rec.pieces)} gap-free pieces; {res.reason}")
    axes[-1, 0].set_xlabel("hours of recorded operation (gaps removed)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def write_unit_report(folder: str | Path, rec: UnitRecord, res: UnitResult) -> list[Path]:
    """model.json and the figures (timeline always; Figs. 4.4-4.6 when a model was identified)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    files = [plot_timeline(folder, rec, res)]
    d = model_dict(rec, res)
    if res.theorem1 is not None:
        files.append(plot_theorem1(folder, res.segment_theorem1, res.theorem1, _phi_tests(rec, res)))
    if res.model is not None:
        m = res.model
        if m.segment_tests:
            files.append(plot_rank_tests(folder, m.segment_tests, m.rank_test))
        files.append(plot_singular_values(folder, m))
        models = {"concatenated": m.sys}
        for k, (s, single, _) in enumerate(res.singles):
            if single is not None:
                models[f"segment {k + 1} alone"] = single.sys
        if res.validation is not None:
            r0, n = res.validation
            uv, yv = rec.u[r0:r0 + n] - res.u_mean, rec.y[r0:r0 + n] - res.y_mean
            d["validation"] = {"row": r0, "length": n, "held_out": True}
        else:
            s = max(res.search.segments, key=lambda s: s.length)
            uv, yv = s.u, s.y
            d["validation"] = {"row": s.start, "length": s.length, "held_out": False}
        p, rms = plot_predictions(folder, uv, yv, models, list(rec.outputs))
        files.append(p)
        d["validation"]["rms"] = {k: v.tolist() for k, v in rms.items()}
        files.append(plot_magnitudes(folder, models, input_names=list(rec.inputs), output_names=list(rec.outputs)))
    js = folder / "model.json"
    js.write_text(json.dumps(d, indent=1, default=lambda v: None if isinstance(v, float) and not math.isfinite(v) else v))
    files.append(js)
    return files


def _phi_tests(rec: UnitRecord, res: UnitResult) -> list | None:
    """Rank of the regressor Φ̄ (4.34) per chosen segment and concatenated, for the model's Â, Ĉ."""
    if res.model is None:
        return None
    basis = regression_basis(np.asarray(res.model.sys.A), np.asarray(res.model.sys.C))
    parts = [regression_map([s], basis) for s in res.search.segments]
    return ([regression_rank_test(p, res.search.test.rtol if res.search.test else 1e-7) for p in parts]
            + [regression_rank_test(merge_regression_stats(parts))])


def _print_unit(rec: UnitRecord, res: UnitResult, out) -> None:
    print(f"== unit {rec.unit}: {rec.u.shape[0]} samples in {len(rec.pieces)} gap-free pieces, dt {rec.dt:g} s", file=out)
    for line in rec.losses:
        print(f"   bag loss: {line}", file=out)
    print(res.search.summary(), file=out)
    if res.theorem1 is not None:
        print(f"   Theorem 1 as stated (l = {res.theorem1.window} block rows, (4.41)-(4.42)): "
              f"{'PASS' if res.theorem1.passes else 'FAIL'}: {res.theorem1.reason()}", file=out)
        for k, t in enumerate(res.segment_theorem1):
            print(f"     segment {k + 1} alone: {'PASS' if t.passes else 'FAIL'}: {t.reason()}", file=out)
    if res.search.test is not None:
        print(f"   algorithm's window (2l = {res.search.test.window} block rows): "
              f"{'PASS' if res.search.test.passes else 'FAIL'}: {res.search.test.reason()}", file=out)
    for k, (s, m, why) in enumerate(res.singles):
        if m is None:
            print(f"   segment {k + 1} alone (row {s.start}, {s.length} samples): fails: {why}", file=out)
        else:
            print(f"   segment {k + 1} alone (row {s.start}, {s.length} samples): identifiable, fit "
                  f"{np.array2string(m.fit, precision=1)} %", file=out)
    if res.model is None:
        print(f"   {res.reason}", file=out)
        return
    m = res.model
    print(f"   concatenated rank tests (algorithm's window): {m.rank_test.reason()}", file=out)
    for note in m.notes:
        print(f"   WARNING: {note}", file=out)
    print(f"   model: order {m.order}, rows {m.rows}, {m.method}; fit {np.array2string(m.fit, precision=1)} %, "
          f"poles |z| {np.array2string(np.sort(np.abs(np.linalg.eigvals(np.asarray(m.sys.A)))), precision=4)}", file=out)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="gt-ssi", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bags", nargs="+", help="bag folders or .mcap files (units, months)")
    ap.add_argument("--inputs", required=True, help="comma-separated input signals: field or /topic:field")
    ap.add_argument("--outputs", required=True, help="comma-separated output signals")
    ap.add_argument("--order", type=int, required=True, help="model order n")
    ap.add_argument("--rows", type=int, required=True, help="block rows l of the past / future Hankel matrices")
    ap.add_argument("--topic", default="/gt/signals", help="topic of bare field names (default /gt/signals)")
    ap.add_argument("--profile", default=None, help="unit profile: signals may be its roles (e.g. bearing_temperature_23), "
                    "converted to gt's units; its join_tolerance_s joins topics without sample_index")
    ap.add_argument("--join-tolerance", type=float, default=None,
                    help="join topics without sample_index by stamp within this many s (default: the profile's, "
                         "else half a sample period)")
    ap.add_argument("--unit", action="append", help="only this unit (header.frame_id); repeatable")
    ap.add_argument("--rtol", type=float, default=1e-3, help="rank tolerance relative to the largest singular value")
    ap.add_argument("--method", default="moesp", choices=["moesp", "n4sid", "cva", "ivm"])
    ap.add_argument("--min-length", type=int, default=None, help="shortest usable segment [samples]")
    ap.add_argument("--max-segments", type=int, default=None)
    ap.add_argument("--detrend", default="mean", choices=["mean", "none"])
    ap.add_argument("--report", default=None, help="write model.json and PNGs here (one folder per unit)")
    ap.add_argument("--no-progress", action="store_true")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    out = sys.stdout
    try:
        if args.order < 1 or args.rows < 1:
            raise ValueError("--order and --rows must be >= 1")
        if not (math.isfinite(args.rtol) and 0 < args.rtol < 1):
            raise ValueError("--rtol must be in (0, 1)")
        if args.report and Path(args.report).exists() and not Path(args.report).is_dir():
            raise ValueError(f"--report {args.report} is a file, not a folder")
        profile = None
        if args.profile:
            profile = load_profile(args.profile)
        tol = args.join_tolerance if args.join_tolerance is not None else (
            profile.join_tolerance_s if profile is not None else None)
        if tol is not None and not (math.isfinite(tol) and tol > 0):
            raise ValueError("--join-tolerance must be a positive number of seconds")
        ins, outs = _parse_signals(args.inputs, args.topic, profile), _parse_signals(args.outputs, args.topic, profile)
        convs = _conversions(args.inputs, profile) + _conversions(args.outputs, profile)
        recs = load_units(args.bags, ins, outs, args.unit, progress=not args.no_progress and sys.stderr.isatty(),
                          tolerance=tol, conversions=convs,
                          sample_period_s=None if profile is None else profile.sample_period_s)
    except (BagError, ValueError, KeyError, OSError) as exc:
        print(f"gt-ssi: {exc}", file=sys.stderr)
        return 2
    if not recs:
        print("gt-ssi: no unit has all the signals asked for", file=sys.stderr)
        return 2
    failed = 0
    from tqdm import tqdm

    for unit in tqdm(sorted(recs), desc="units", disable=args.no_progress or not sys.stderr.isatty(), file=sys.stderr):
        rec = recs[unit]
        try:
            res = identify_unit(rec, args.order, args.rows, args.rtol, args.method, args.min_length, args.max_segments,
                                args.detrend)
        except ValueError as exc:
            print(f"== unit {unit}: {exc}", file=out)
            failed += 1
            continue
        _print_unit(rec, res, out)
        failed += 0 if res.ok else 1
        if args.report:
            folder = Path(args.report) / (unit or "unit")
            try:
                files = write_unit_report(folder, rec, res)
            except OSError as exc:
                print(f"gt-ssi: cannot write the report: {exc}", file=sys.stderr)
                return 2
            print(f"   report: {', '.join(str(f) for f in files)}", file=out)
    return 3 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
