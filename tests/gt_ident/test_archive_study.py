"""The archival example (4.5.2) against gt_sim's truth: joint identifiability, gains, modes, held-out RMS."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.signal as ssig

from gt_ident.archive_study import (continuous_modes, held_out_rms, run_archive_study, single_segment_model,
                                    steady_state_gain)
from gt_ident.subspace import IdentifiabilityError
from gt_sim.archive import JointArchiveConfig, generate_joint_archive
from gt_sim.bearing import UNIT_BEARINGS


def _hankel_rank(z: np.ndarray, ell: int, rtol: float = 1e-9) -> int:
    """Numerical rank of the ℓ-block-row Hankel matrix of the rows of z (straight from the definition)."""
    cols = z.shape[0] - ell + 1
    h = np.vstack([z[i:i + cols].T for i in range(ell)])
    sv = np.linalg.svd(h, compute_uv=False)
    return int(np.sum(sv > rtol * sv[0]))


def _theorem1_ranks(blocks: list[tuple[np.ndarray, np.ndarray]], ell: int) -> tuple[int, int]:
    """rank(Ū_ℓ), rank(W̄_ℓ) of concatenated Hankel blocks, (4.38)-(4.40), built independently here."""
    def hank(z: np.ndarray) -> np.ndarray:
        cols = z.shape[0] - ell + 1
        return np.vstack([z[i:i + cols].T for i in range(ell)])
    ub = np.hstack([hank(u) for u, _ in blocks])
    wb = np.vstack([ub, np.hstack([hank(y) for _, y in blocks])])
    r = [np.linalg.svd(m, compute_uv=False) for m in (ub, wb)]
    return tuple(int(np.sum(s > 1e-9 * s[0])) for s in r)  # type: ignore[return-value]


def _segments(joint, which):
    rec = joint.record
    segs = rec.segments()
    return [(rec.inputs()[segs[i]], rec.temperature_rise()[segs[i]]) for i in which]


def _truth_gain(p) -> np.ndarray:
    """Steady state of the bearing ODEs by hand: x1 = g_n N, x2 = g_gv GV + g_pl PL, y = [x1 + c12 x2, c21 x1 + x2]."""
    return np.array([[p.g_n, p.c12 * p.g_gv, p.c12 * p.g_pl],
                     [p.c21 * p.g_n, p.g_gv, p.g_pl]])


def test_theorem1_as_stated_each_segment_fails_union_passes_noise_free():
    joint = generate_joint_archive(JointArchiveConfig(seed=1, noise_k=0.0, noise_kpa=0.0, ambient_daily_k=0.0))
    ell, n, n_u = 4, 3, 3
    train = _segments(joint, joint.train)
    for (u, y), held in zip(train, (joint.held_constant[i] for i in joint.train)):
        assert held is not None and np.ptp(u[:, held]) == 0.0
        ru, rw = _theorem1_ranks([(u, y)], ell)
        assert ru == n_u * ell - (ell - 1) and rw == ru + n      # a constant channel adds one direction, not ℓ
    ru, rw = _theorem1_ranks(train, ell)
    assert ru == n_u * ell and rw == n_u * ell + n              # (4.41) and (4.42) with equality
    # and the model recovered from these exact data is the truth
    st = run_archive_study(joint)
    np.testing.assert_allclose(st.gain, _truth_gain(UNIT_BEARINGS[0]), rtol=1e-6)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(np.asarray(st.concatenated.sys.A))),
                               np.sort_complex(joint.truth.poles), atol=1e-8)


@pytest.mark.parametrize("seed", [0, 4])
def test_noisy_archive_recovers_truth_and_concatenation_beats_single_and_glued(seed):
    joint = generate_joint_archive(JointArchiveConfig(seed=seed, unit=seed % 3))
    p = UNIT_BEARINGS[seed % 3]
    st = run_archive_study(joint)
    assert [t.passes for t in st.segment_tests] == [False, False] and st.union_test.passes      # window 2ℓ
    assert [t.passes for t in st.theorem1_segments] == [False, False] and st.theorem1_union.passes  # as stated
    assert st.theorem1_union.window == 4 and "4.41" in st.theorem1_segments[0].reason()
    k = _truth_gain(p)
    np.testing.assert_allclose(st.gain_truth, k, rtol=1e-9)
    assert np.max(np.abs(st.gain - k) / np.abs(k)) <= 0.10
    assert st.modes.tau_h.shape == (1,) and abs(st.modes.tau_h[0] / p.tau_s_h - 1.0) < 0.10
    assert abs(st.modes.omega_rad_s[0] / p.omega_rad_s - 1.0) < 0.10 and abs(st.modes.zeta[0] - p.zeta) < 0.05
    assert np.all(st.improvement_vs_best_single >= 0.09) and np.all(st.improvement_vs_glued > 0.0)
    # the concatenated model's held-out error is at the sensor noise (0.1 K on the bearing and on the ambient)
    assert np.all(st.rms_concatenated < 1.5 * np.hypot(0.1, 0.1))
    # independent check of the held-out RMS: scipy's dlsim plus the same least-squares alignment
    sys_ = st.concatenated.sys
    sq, cnt = np.zeros(2), 0
    for u, y in _segments(joint, joint.validation):
        a, b, c, d = (np.asarray(m) for m in (sys_.A, sys_.B, sys_.C, sys_.D))
        _, y_forced, _ = ssig.dlsim((a, b, c, d, 3600.0), u)
        free = np.stack([ssig.dlsim((a, np.zeros((3, 1)), c, np.zeros((2, 1)), 3600.0), np.zeros((len(u), 1)),
                                    x0=e)[1] for e in np.eye(3)], axis=2)
        reg = np.concatenate([free.reshape(-1, 3), np.tile(np.eye(2), (len(u), 1))], axis=1)
        res = (y - y_forced).reshape(-1)
        e = (res - reg @ np.linalg.lstsq(reg, res, rcond=None)[0]).reshape(-1, 2)
        sq += (e ** 2).sum(axis=0)
        cnt += len(u)
    np.testing.assert_allclose(st.rms_concatenated, np.sqrt(sq / cnt), rtol=1e-8)


def test_same_input_held_in_both_segments_is_refused():
    base = generate_joint_archive(JointArchiveConfig(seed=2))
    rec = base.record
    segs = rec.segments()
    ngp = rec.n_gp.copy()
    for i in base.train:                    # N_GP held in both training stretches: never identifiable
        ngp[segs[i]] = 95.0
    bad = dataclasses.replace(base, record=dataclasses.replace(rec, n_gp=ngp))
    with pytest.raises(IdentifiabilityError, match="4.41"):
        run_archive_study(bad)


def test_helpers_refuse_bad_input():
    with pytest.raises(ValueError, match="unit circle"):
        continuous_modes(np.array([0.5, 1.01]), 3600.0)
    with pytest.raises(ValueError, match="no validation"):
        import control
        held_out_rms(control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1.0), [])
    with pytest.raises(ValueError, match="constant"):
        single_segment_model(np.ones((300, 3)), np.zeros((300, 2)), 3, 4)
    import control
    with pytest.raises(ValueError, match="pole at z = 1"):
        steady_state_gain(control.ss([[1.0]], [[1.0]], [[1.0]], [[0.0]], 1.0))
    modes = continuous_modes(np.array([np.exp(-1.0), 0.9 * np.exp(0.3j), 0.9 * np.exp(-0.3j)]), 3600.0)
    assert modes.tau_h == pytest.approx([1.0])
    s = complex(np.log(0.9), 0.3) / 3600.0
    assert modes.omega_rad_s[0] == pytest.approx(abs(s)) and modes.zeta[0] == pytest.approx(-s.real / abs(s))


@pytest.mark.parametrize("kwargs", [dict(unit=5), dict(seed=-1), dict(train_h=(300,)), dict(validation_h=()),
                                    dict(train_h=(10, 300)), dict(gap_h=(5, 1)), dict(noise_k=float("nan")),
                                    dict(load_range=(0.8, 0.2)), dict(lube_range_kpa=(300.0, 200.0)),
                                    dict(train_h=(300.5, 300)), dict(train_held=(1,)),
                                    dict(train_h=(300, 280, 100), train_held=(1, 2, 0))])
def test_bad_joint_config_refused(kwargs):
    with pytest.raises(ValueError):
        JointArchiveConfig(**kwargs)


def test_joint_archive_layout_and_determinism():
    j = generate_joint_archive(JointArchiveConfig(seed=3, validation_h=(150, 120, 100)))
    segs = j.record.segments()
    assert [s.stop - s.start for s in segs] == [300, 150, 280, 120, 100]
    assert j.train == (0, 2) and j.validation == (1, 3, 4) and j.held_constant == (1, None, 2, None, None)
    assert np.all(np.diff(j.record.k)[np.diff(j.record.k) != 1] > 12)      # shutdowns between stretches
    again = generate_joint_archive(JointArchiveConfig(seed=3, validation_h=(150, 120, 100)))
    assert np.array_equal(again.record.t_brg23, j.record.t_brg23)
    with pytest.raises(ValueError, match="ambient"):
        from gt_sim.archive import ArchiveConfig, generate_archive
        generate_archive(ArchiveConfig(days=2)).temperature_rise()


def test_paper_like_archive_compares_with_the_segment_identifiable_alone():
    """The dissertation's situation (`PAPER_LIKE`): the 150 h stretch where every input moves passes Theorem 1
    alone, the two others do not; the concatenation of all three predicts held-out data better than that
    stretch's own model on both outputs in 5 of 6 seeds (median 0.12 / 0.12 against the paper's 0.26 / 0.09;
    seed 4: -0.08 / -0.04), and its gains are within 6 % of the truth."""
    from dataclasses import replace

    from gt_sim.archive import PAPER_LIKE

    imps = []
    for seed in range(6):
        j = generate_joint_archive(replace(PAPER_LIKE, seed=seed, unit=seed % 3))
        assert j.train == (0, 2, 4) and j.held_constant[2] is None
        st = run_archive_study(j)
        assert st.identifiable_singles == (1,), [t.passes for t in st.theorem1_segments]
        assert st.gain_rel_err.max() < 0.06
        # against the identifiable stretch, not against the ones missing an input (those are far worse)
        assert np.all(st.rms_single[1] < st.rms_single[[0, 2]].min(axis=0))
        imps.append(st.improvement_vs_best_identifiable_single)
    imps = np.array(imps)
    assert int(np.sum(np.all(imps > 0, axis=1))) >= 5, imps
    assert np.all(np.median(imps, axis=0) > 0.08), imps
