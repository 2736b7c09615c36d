"""Search a long archival record with gaps for segments that together are informative (section 4.4, 4.6).

1. Split the record at gaps (sample-index jumps, time-stamp jumps, NaN/Inf rows): ``split_record``.
2. Candidates: gap-free pieces with at least the minimum length of one segment, N >= j + L - 1 with
   Sontag's j >= (L + n + 1) n_u + L + n (section 4.2.2), L = 2*rows the window of the algorithm.
3. Excitation measure of each candidate: the numerical rank of its input Hankel matrix Ū_L (4.41) and, to
   break ties, the mean log of its normalised input singular values (a log-volume: larger = more evenly
   exciting).  Candidates with rank 0 (all-zero input) are discarded.
4. Greedy: add candidates in decreasing excitation; a candidate is kept only if it raises the numerical
   rank of Ū_L or W̄_L of the concatenation (4.41)/(4.42) on the algorithm's window of L = 2*rows block rows
   (past and future: the test the identification needs, stronger than Theorem 1 as stated on ``rows``
   block rows, which `identifiability.theorem1_test` checks); stop as soon as both tests pass -- or, with
   ``keep_exciting``, go on adding every candidate that satisfies (4.41) on its own (it excites every input
   direction over the window, so with noisy data it lowers the variance of the model; section 4.6:
   discarding the uninformative stretches, not the informative ones, is what improves the estimate).

Statistics are exact R factors per candidate (merged by stacked QR), so each piece is read once. The search
is a map (`piece_stats`: per piece, where the data are) and a reduce (`search_pieces`: only the statistics),
so the same search runs over files on a cluster (``gt_ident.fleet.ssi``) and over one record here
(`search_segments`).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gt_ident.subspace.hankel import min_samples, segment_layout
from gt_ident.subspace.identifiability import DEFAULT_RTOL, RankTest
from gt_ident.subspace.ssi import SubspaceStats, merge_subspace_stats, subspace_rank_test, subspace_stats
from gt_ident.subspace.segments import split_record
from gt_ident.subspace.stacking import Segment

__all__ = ["Candidate", "PieceStats", "SearchResult", "min_segment_length", "piece_stats", "search_pieces",
           "search_segments"]


@dataclass(frozen=True)
class Candidate:
    """A gap-free piece of the record: ``start`` row, ``length``, excitation measure, verdict."""

    start: int
    length: int
    rank_u: int
    log_volume: float
    used: bool
    reason: str


@dataclass(frozen=True)
class SearchResult:
    """``segments``: the pieces chosen (in the order added); ``test``: Theorem 1 on their concatenation;
    ``passed``: both rank tests hold; ``candidates``: every gap-free piece with its verdict."""

    segments: tuple[Segment, ...]
    test: RankTest | None
    passed: bool
    candidates: tuple[Candidate, ...]
    min_length: int

    def summary(self) -> str:
        """Human-readable lines: one per candidate and the overall verdict."""
        lines = [f"{c.start:>8d} {c.length:>7d}  rank(U)={c.rank_u:<3d} {'USED' if c.used else '    '}  {c.reason}"
                 for c in self.candidates]
        verdict = "identifiable" if self.passed else "NOT identifiable"
        lines.append(f"{len(self.segments)} segment(s) used: {verdict}"
                     + (f" ({self.test.reason()})" if self.test is not None else ""))
        return "\n".join(lines)


@dataclass(frozen=True)
class PieceStats:
    """A gap-free piece as the map step describes it: its ``start`` row, ``length`` and exact statistics
    (`SubspaceStats` with its R factor; None when shorter than the search's minimum length)."""

    start: int
    length: int
    stats: SubspaceStats | None


def _stats_of(seg: Segment, rows: int) -> SubspaceStats:
    z = np.hstack([seg.u, seg.y])
    st, ln = segment_layout([seg.length])
    return subspace_stats(z, st, ln, rows, seg.u.shape[1], exact=True)


def min_segment_length(order: int, rows: int, n_u: int, min_length: int | None = None) -> int:
    """Shortest candidate: Sontag's bound for the window L = 2*rows (section 4.2.2), or ``min_length``
    (ValueError if below 2*rows)."""
    win = 2 * rows
    need_len = min_samples(win, order, n_u) if min_length is None else int(min_length)
    if need_len < win:
        raise ValueError(f"min_length must be at least 2*rows = {win}")
    return need_len


def piece_stats(pieces: Sequence[Segment], rows: int, min_length: int) -> list[PieceStats]:
    """Map step of the search: exact statistics of every piece of at least ``min_length`` samples."""
    return [PieceStats(p.start, p.length, _stats_of(p, rows) if p.length >= min_length else None) for p in pieces]


def _screen(pieces: Sequence[PieceStats], order: int, rtol: float, min_length: int):
    """Per candidate: (its test or None, why it is out or "")."""
    out = []
    for p in pieces:
        if p.stats is None or p.length < min_length:
            out.append((None, f"too short: {p.length} < {min_length} samples"))
            continue
        t = subspace_rank_test(p.stats, order, rtol)
        out.append((t, "no input excitation" if t.rank_u == 0 else ""))
    return out


def _log_volume(t: RankTest) -> float:
    sv = t.sv_u[: t.need_u]
    return float(np.mean(np.log(np.maximum(sv / sv[0], 1e-300)))) if sv.size and sv[0] > 0 else -np.inf


def search_pieces(pieces: Sequence[PieceStats], order: int, rows: int, rtol: float = DEFAULT_RTOL,
                  min_length: int | None = None, max_segments: int | None = None,
                  keep_exciting: bool = False) -> tuple[tuple[int, ...], RankTest | None, tuple[Candidate, ...], int]:
    """Reduce step of the search (steps 3-4 of the module docstring) on the pieces' statistics.

    Returns (indices of the pieces used, in the order added; the rank test of their concatenation; one
    `Candidate` per piece, in the order given; the minimum length applied)."""
    n_u = next((p.stats.n_u for p in pieces if p.stats is not None), 1)
    need_len = min_segment_length(order, rows, n_u, min_length)
    infos = _screen(pieces, order, rtol, need_len)
    scored = sorted(((t.rank_u, _log_volume(t), k) for k, (t, why) in enumerate(infos) if t is not None and not why),
                    key=lambda s: (-s[0], -s[1]))
    verdict: dict[int, tuple[bool, str, int, float]] = {k: (False, why, 0, -np.inf)
                                                        for k, (_, why) in enumerate(infos) if why}
    merged: SubspaceStats | None = None
    test: RankTest | None = None
    chosen: list[int] = []
    for rank_u, logvol, k in scored:
        st, alone = pieces[k].stats, infos[k][0]
        passed = test is not None and bool(test.passes_w)
        if passed and not (keep_exciting and alone is not None and alone.passes_u):
            why = "not needed: the tests already pass" + (" and it does not satisfy (4.41) alone"
                                                          if keep_exciting else "")
            verdict[k] = (False, why, rank_u, logvol)
            continue
        if max_segments is not None and len(chosen) >= max_segments:
            verdict[k] = (False, f"not used: max_segments={max_segments} reached", rank_u, logvol)
            continue
        trial = st if merged is None else merge_subspace_stats([merged, st])
        t_new = subspace_rank_test(trial, order, rtol)
        if passed:
            merged, test = trial, t_new
            chosen.append(k)
            verdict[k] = (True, "added: satisfies (4.41) on its own (more excitation)", rank_u, logvol)
            continue
        if test is not None and t_new.rank_u <= test.rank_u and t_new.rank_w <= test.rank_w:
            verdict[k] = (False, "skipped: adds no new direction to U or W", rank_u, logvol)
            continue
        before = "" if test is None else f"U {test.rank_u}->{t_new.rank_u}, W {test.rank_w}->{t_new.rank_w}"
        merged, test = trial, t_new
        chosen.append(k)
        verdict[k] = (True, "added" + (f": {before}" if before else f": rank U {t_new.rank_u}, W {t_new.rank_w}"),
                      rank_u, logvol)
    cands = tuple(Candidate(start=p.start, length=p.length, rank_u=verdict[k][2], log_volume=verdict[k][3],
                            used=verdict[k][0], reason=verdict[k][1]) for k, p in enumerate(pieces))
    return tuple(chosen), test, cands, need_len


def search_segments(u: np.ndarray, y: np.ndarray, order: int, rows: int = 10,
                    index: np.ndarray | None = None, dt: float | None = None, rtol: float = DEFAULT_RTOL,
                    min_length: int | None = None, max_segments: int | None = None,
                    keep_exciting: bool = False) -> SearchResult:
    """Scan ``(u, y)`` (rows = samples; ``index`` sample indices or, with ``dt``, time stamps) for a set
    of segments that passes (4.41)-(4.42) for model order ``order`` and ``rows`` block rows
    (``keep_exciting``: see the module docstring)."""
    u = np.asarray(u, dtype=float)
    n_u = 1 if u.ndim == 1 else u.shape[1]
    need_len = min_segment_length(order, rows, n_u, min_length)
    pieces = split_record(u, y, index, dt, min_length=1)
    chosen, test, cands, _ = search_pieces(piece_stats(pieces, rows, need_len), order, rows, rtol, need_len,
                                           max_segments, keep_exciting)
    return SearchResult(segments=tuple(pieces[k] for k in chosen), test=test,
                        passed=bool(test is not None and test.passes_w), candidates=cands, min_length=need_len)
