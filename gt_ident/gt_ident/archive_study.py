"""The archival example of 4.5.2 reproduced against a truth (gt_sim's joint-identifiability archive).

Given training segments that are informative together, and held-out validation segments, this compares three
models of the bearing
temperatures, all of order n and ℓ block rows (the paper's n = 3, ℓ = 4).  Identifiability is reported
twice: Theorem 1 as stated on ℓ block rows (``gt_ident.subspace.theorem1_test``, with the sensor noise level
of the archive) and the algorithm's own window condition on 2ℓ block rows (what ``identify`` checks).

(a) **concatenated**: one model from the training segments with one initial state each, (4.25)-(4.36)
    (``gt_ident.subspace.identify_segments``);
(b) **single segment**: each training segment alone.  Where one input is held constant Theorem 1 fails, and
    the model that segment supports has only the inputs that move in it (the held one is a constant offset
    inside it); the best of them per output is one reference. The dissertation's reference is the best
    segment identifiable on its own (its segment 2, Fig. 4.4): ``improvement_vs_best_identifiable_single``,
    on a scenario that has one (`gt_sim.archive.PAPER_LIKE`). On the default scenario no segment is
    identifiable alone, so the single-segment models lack an input that moves in validation and the
    improvement over them is large by construction: that scenario shows identifiability by the union;
(c) **glued**: the training segments pasted end to end as if they were one contiguous record (one initial
    state; the Hankel columns straddle the joins).

Outputs are the bearing temperatures over the measured ambient (oil-inlet) temperature, in K, and inputs are
in their physical units without mean removal: model (4.1) has no constant term, and a mean removal would
leave the unknown constant K ū - (ȳ - T_amb) in the data, which biases every model.

Validation on a held-out segment: the model is simulated from an initial state and a constant output
level that are fitted by least squares on that segment (n + n_y numbers, the same for every model; this is
MATLAB ``compare`` with estimated initial conditions plus a level), and the RMS of the residual is taken over
all held-out samples.  Improvements are 1 - RMS(a) / RMS(b or c), per output; the paper reports 26 % and 9 %
for T_BRG23 and T_GPTHRUST against the single-segment model.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import control
import numpy as np

from gt_ident.subspace import RankTest, SSIResult, identify, identify_segments, theorem1_test

__all__ = ["ArchiveStudy", "ContinuousModes", "PAPER_IMPROVEMENT", "continuous_modes", "held_out_rms",
           "run_archive_study", "single_segment_model", "steady_state_gain"]

PAPER_IMPROVEMENT = (0.26, 0.09)     # 4.5.2: RMS decrease of T_BRG23, T_GPTHRUST, concatenated vs single


@dataclass(frozen=True)
class ContinuousModes:
    """Continuous-time modes of a discrete model: real poles as time constants [h], complex pairs as
    (natural frequency [rad/s], damping ratio), each sorted ascending."""

    tau_h: np.ndarray
    omega_rad_s: np.ndarray
    zeta: np.ndarray


@dataclass(frozen=True)
class ArchiveStudy:
    """Outcome of `run_archive_study`; ``rms_*`` per output [K], ``improvement_*`` per output (fractions)."""

    order: int
    rows: int
    concatenated: SSIResult
    theorem1_union: RankTest          # Theorem 1 as stated, ℓ = rows block rows
    theorem1_segments: tuple[RankTest, ...]
    union_test: RankTest              # the algorithm's window (2ℓ block rows)
    segment_tests: tuple[RankTest, ...]
    gain: np.ndarray
    gain_truth: np.ndarray
    gain_rel_err: np.ndarray
    modes: ContinuousModes
    modes_truth: ContinuousModes
    single_inputs: tuple[tuple[int, ...], ...]
    rms_concatenated: np.ndarray
    rms_single: np.ndarray          # (n_train, n_y)
    rms_glued: np.ndarray
    improvement_vs_best_single: np.ndarray
    improvement_vs_glued: np.ndarray
    #: training stretches that pass Theorem 1 as stated on their own, and 1 - RMS(concatenated) / RMS(best of
    #: them) per output (NaN without one): the dissertation's comparison (its segment 2, Fig. 4.4)
    identifiable_singles: tuple[int, ...] = ()
    improvement_vs_best_identifiable_single: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))


def steady_state_gain(sys: control.StateSpace) -> np.ndarray:
    """Discrete DC gain C (I - A)^-1 B + D (refused when A has a pole at 1)."""
    a, b, c, d = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    lhs = np.eye(a.shape[0]) - a
    if np.linalg.cond(lhs) > 1e12:
        raise ValueError("the model has a pole at z = 1: no finite steady-state gain")
    return c @ np.linalg.solve(lhs, b) + d


def continuous_modes(poles: np.ndarray, dt_s: float) -> ContinuousModes:
    """s = ln(z) / dt for each discrete pole: a real pole (0 < z < 1) gives τ = -1/s in hours, a complex
    pair gives ω_n = |s| and ζ = -Re(s) / |s|; a pole at or outside the unit circle raises ValueError."""
    poles = np.asarray(poles, dtype=complex)
    if np.any(np.abs(poles) >= 1.0) or np.any(poles == 0):
        raise ValueError(f"poles {poles} are not strictly inside the unit circle (or are 0)")
    s = np.log(poles) / dt_s
    real = np.abs(poles.imag) <= 1e-12 * np.abs(poles)
    tau = np.sort(-1.0 / s[real & (poles.real > 0)].real / 3600.0)
    cpx = s[~real & (poles.imag > 0)]
    order = np.argsort(np.abs(cpx))
    return ContinuousModes(tau_h=tau, omega_rad_s=np.abs(cpx)[order], zeta=(-cpx.real / np.abs(cpx))[order])


def _simulate(sys: control.StateSpace, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Zero-state response (N, n_y) and free-response regressors (N, n_y, n) C A^t."""
    a, b, c, d = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    n, big_n = a.shape[0], u.shape[0]
    x = np.zeros(n)
    ca = c.copy()
    y = np.empty((big_n, c.shape[0]))
    free = np.empty((big_n, c.shape[0], n))
    for t in range(big_n):
        y[t] = c @ x + d @ u[t]
        free[t] = ca
        x = a @ x + b @ u[t]
        ca = ca @ a
    return y, free


def held_out_rms(sys: control.StateSpace, segments: Sequence[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Per-output RMS over all held-out samples of y - ŷ, ŷ simulated with an initial state and an output
    level fitted by least squares on each segment (see the module docstring)."""
    sq, count = None, 0
    for u, y in segments:
        y0, free = _simulate(sys, np.asarray(u, dtype=float))
        big_n, n_y, n = free.shape
        reg = np.concatenate([free.reshape(big_n * n_y, n),
                              np.tile(np.eye(n_y), (big_n, 1))], axis=1)
        r = (np.asarray(y, dtype=float) - y0).reshape(-1)
        theta = np.linalg.lstsq(reg, r, rcond=None)[0]
        e = (r - reg @ theta).reshape(big_n, n_y)
        sq = (e * e).sum(axis=0) if sq is None else sq + (e * e).sum(axis=0)
        count += big_n
    if sq is None:
        raise ValueError("no validation segments")
    return np.sqrt(sq / count)


def single_segment_model(u: np.ndarray, y: np.ndarray, order: int, rows: int) -> tuple[SSIResult, tuple[int, ...]]:
    """The model one segment supports: identified from the input columns that are not constant in it."""
    u = np.asarray(u, dtype=float)
    moving = tuple(int(i) for i in np.nonzero(np.ptp(u, axis=0) > 0.0)[0])
    if not moving:
        raise ValueError("every input is constant in this segment: nothing to identify")
    return identify(u[:, moving], y, order=order, rows=rows, dt=3600.0), moving


def _segment_data(joint, idx: int) -> tuple[np.ndarray, np.ndarray]:
    rec = joint.record
    s = rec.segments()[idx]
    return rec.inputs()[s], rec.temperature_rise()[s]


def run_archive_study(joint, order: int = 3, rows: int = 4) -> ArchiveStudy:
    """Models (a) concatenated, (b) single segment, (c) glued on ``joint`` (a `gt_sim.archive.JointArchive`)
    and their held-out validation RMS, gains and modes against ``joint.truth``."""
    train = [_segment_data(joint, i) for i in joint.train]
    val = [_segment_data(joint, i) for i in joint.validation]
    dt = float(joint.record.sample_period_s)
    concat = identify_segments(train, order=order, rows=rows, dt=dt, per_segment_tests=True)
    noise = float(getattr(joint, "rise_noise_k", 0.0)) or None
    t1_union = theorem1_test(train, order, rows, noise_std=noise)
    t1_segs = tuple(theorem1_test([seg], order, rows, noise_std=noise) for seg in train)
    singles, rms_single = [], []
    for u, y in train:
        res, cols = single_segment_model(u, y, order, rows)
        singles.append(cols)
        rms_single.append(held_out_rms(res.sys, [(uv[:, cols], yv) for uv, yv in val]))
    glued = identify(np.vstack([u for u, _ in train]), np.vstack([y for _, y in train]), order=order, rows=rows,
                     dt=dt)
    rms_c = held_out_rms(concat.sys, val)
    rms_s = np.array(rms_single)
    alone = tuple(i for i, t in enumerate(t1_segs) if t.passes)
    vs_alone = 1.0 - rms_c / rms_s[list(alone)].min(axis=0) if alone else np.full(rms_c.shape, np.nan)
    rms_g = held_out_rms(glued.sys, val)
    gain = steady_state_gain(concat.sys)
    truth = joint.truth
    return ArchiveStudy(
        order=concat.order, rows=rows, concatenated=concat, theorem1_union=t1_union,
        theorem1_segments=t1_segs, union_test=concat.rank_test,
        segment_tests=concat.segment_tests, gain=gain, gain_truth=truth.gain,
        gain_rel_err=np.abs(gain - truth.gain) / np.abs(truth.gain),
        modes=continuous_modes(np.linalg.eigvals(np.asarray(concat.sys.A)), dt),
        modes_truth=continuous_modes(truth.poles, truth.sample_period_s),
        single_inputs=tuple(singles), rms_concatenated=rms_c, rms_single=rms_s, rms_glued=rms_g,
        improvement_vs_best_single=1.0 - rms_c / rms_s.min(axis=0), improvement_vs_glued=1.0 - rms_c / rms_g,
        identifiable_singles=alone, improvement_vs_best_identifiable_single=vs_alone)
