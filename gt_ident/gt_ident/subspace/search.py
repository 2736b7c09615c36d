"""Search a long archival record with gaps for segments that together are informative (section 4.4, 4.6).

1. Split the record at gaps (sample-index jumps, time-stamp jumps, NaN/Inf rows): ``split_record``.
2. Candidates: gap-free pieces with at least the minimum length of one segment, N >= j + L - 1 with
   Sontag's j >= (L + n + 1) n_u + L + n (section 4.2.2), L = 2*rows the window of the algorithm.
3. Excitation measure of each candidate: the numerical rank of its input Hankel matrix Ū_L (4.41) and, to
   break ties, the mean log of its normalised input singular values (a log-volume: larger = more evenly
   exciting).  Candidates with rank 0 (all-zero input) are discarded.
4. Greedy: add candidates in decreasing excitation; a candidate is kept only if it raises the numerical
   rank of Ū_L or W̄_L of the concatenation (4.41)/(4.42); stop as soon as both tests pass.

Statistics are exact R factors per candidate (merged by stacked QR), so each piece is read once.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gt_ident.subspace.hankel import min_samples, segment_layout
from gt_ident.subspace.identifiability import DEFAULT_RTOL, RankTest
from gt_ident.subspace.ssi import SubspaceStats, merge_subspace_stats, subspace_rank_test, subspace_stats
from gt_ident.subspace.segments import Segment, split_record

__all__ = ["Candidate", "SearchResult", "search_segments"]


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


def _stats_of(seg: Segment, rows: int) -> SubspaceStats:
    z = np.hstack([seg.u, seg.y])
    st, ln = segment_layout([seg.length])
    return subspace_stats(z, st, ln, rows, seg.u.shape[1], exact=True)


def search_segments(u: np.ndarray, y: np.ndarray, order: int, rows: int = 10,
                    index: np.ndarray | None = None, dt: float | None = None, rtol: float = DEFAULT_RTOL,
                    min_length: int | None = None, max_segments: int | None = None) -> SearchResult:
    """Scan ``(u, y)`` (rows = samples; ``index`` sample indices or, with ``dt``, time stamps) for a set
    of segments that passes (4.41)-(4.42) for model order ``order`` and ``rows`` block rows."""
    u = np.asarray(u, dtype=float)
    n_u = 1 if u.ndim == 1 else u.shape[1]
    win = 2 * rows
    need_len = min_samples(win, order, n_u) if min_length is None else int(min_length)
    if need_len < win:
        raise ValueError(f"min_length must be at least 2*rows = {win}")
    pieces = split_record(u, y, index, dt, min_length=1)
    infos = []
    for seg in pieces:
        if seg.length < need_len:
            infos.append((seg, None, f"too short: {seg.length} < {need_len} samples"))
            continue
        st = _stats_of(seg, rows)
        t = subspace_rank_test(st, order, rtol)
        if t.rank_u == 0:
            infos.append((seg, st, "no input excitation"))
            continue
        infos.append((seg, st, ""))
    scored = []
    for k, (seg, st, why) in enumerate(infos):
        if st is None or why:
            continue
        t = subspace_rank_test(st, order, rtol)
        sv = t.sv_u[: t.need_u]
        logvol = float(np.mean(np.log(np.maximum(sv / sv[0], 1e-300)))) if sv.size and sv[0] > 0 else -np.inf
        scored.append((t.rank_u, logvol, k))
    scored.sort(key=lambda s: (-s[0], -s[1]))
    verdict: dict[int, tuple[bool, str, int, float]] = {}
    for k, (seg, st, why) in enumerate(infos):
        if why:
            verdict[k] = (False, why, 0, -np.inf)
    merged: SubspaceStats | None = None
    test: RankTest | None = None
    chosen: list[int] = []
    for rank_u, logvol, k in scored:
        seg, st, _ = infos[k]
        if test is not None and test.passes_w:
            verdict[k] = (False, "not needed: the tests already pass", rank_u, logvol)
            continue
        if max_segments is not None and len(chosen) >= max_segments:
            verdict[k] = (False, f"not used: max_segments={max_segments} reached", rank_u, logvol)
            continue
        trial = st if merged is None else merge_subspace_stats([merged, st])
        t_new = subspace_rank_test(trial, order, rtol)
        if test is not None and t_new.rank_u <= test.rank_u and t_new.rank_w <= test.rank_w:
            verdict[k] = (False, "skipped: adds no new direction to U or W", rank_u, logvol)
            continue
        before = "" if test is None else f"U {test.rank_u}->{t_new.rank_u}, W {test.rank_w}->{t_new.rank_w}"
        merged, test = trial, t_new
        chosen.append(k)
        verdict[k] = (True, "added" + (f": {before}" if before else f": rank U {t_new.rank_u}, W {t_new.rank_w}"),
                      rank_u, logvol)
    cands = tuple(Candidate(start=infos[k][0].start, length=infos[k][0].length, rank_u=verdict[k][2],
                            log_volume=verdict[k][3], used=verdict[k][0], reason=verdict[k][1])
                  for k in range(len(infos)))
    return SearchResult(segments=tuple(infos[k][0] for k in chosen), test=test,
                        passed=bool(test is not None and test.passes_w), candidates=cands, min_length=need_len)
