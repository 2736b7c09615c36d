"""Report figures like Figs. 4.4-4.6, and the similarity invariants used to compare models."""
from __future__ import annotations


import control
import matplotlib.image as mpimg
import numpy as np

from ssi_fixtures import noisy_segments, random_mimo  # noqa: E402

from gt_ident.subspace.ssi import identify  # noqa: E402
from gt_ident.subspace.report import write_ssi_report  # noqa: E402
from gt_ident.subspace.segments import identify_segments  # noqa: E402
from gt_ident.subspace.invariants import (compare_systems, frequency_response, markov_parameters, poles,  # noqa: E402
                                    similarity_transform, simulate)


def test_report_writes_three_figures(tmp_path):
    true = random_mimo(0)
    rng = np.random.default_rng(11)
    segs = noisy_segments(true, 3, rng)
    cat = identify_segments(segs, order=3, rows=5, per_segment_tests=True)
    single = identify(*segs[1], order=3, rows=5)
    uv = rng.standard_normal((600, 3))
    yv = simulate(true, uv, rng.standard_normal(3))
    files, rms = write_ssi_report(tmp_path / "rep", cat, single, (uv, yv), single_name="segment 2",
                                  input_names=["N_GP", "GV_C", "P_L"], output_names=["T_BRG23", "T_GPTHRUST"])
    assert [f.name for f in files] == ["ssi_rank_tests.png", "ssi_theorem1.png", "ssi_singular_values.png",
                                       "ssi_predictions.png", "ssi_magnitudes.png"]
    assert cat.theorem1 is not None and cat.theorem1.kind == "theorem1" and cat.theorem1.window == 5
    assert len(cat.segment_theorem1) == 3
    for f in files:
        img = mpimg.imread(f)
        assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 500
        assert img[..., :3].std() > 0.05                      # not a blank canvas
    assert set(rms) == {"segment 2", "concatenated"}
    assert np.sqrt(np.mean(rms["concatenated"] ** 2)) < np.sqrt(np.mean(rms["segment 2"] ** 2))


def test_invariants_under_similarity_transform():
    true = random_mimo(4)
    t = np.array([[2.0, 1.0, 0.0], [0.0, 1.0, -1.0], [1.0, 0.0, 3.0]])
    ti = np.linalg.inv(t)
    other = control.ss(t @ true.A @ ti, t @ true.B, true.C @ ti, true.D, 1.0)
    cmp = compare_systems(other, true)
    assert cmp.markov_max_abs < 1e-10 and cmp.freq_max_rel < 1e-10 and cmp.pole_max_dist < 1e-10
    np.testing.assert_allclose(similarity_transform(true, other), t, atol=1e-9)
    mk = markov_parameters(true, 4)
    np.testing.assert_allclose(mk[2], true.C @ true.A @ true.B)
    w = np.array([0.0, 0.5])
    np.testing.assert_allclose(frequency_response(true, w)[0], control.dcgain(true), rtol=1e-10)
    assert np.all(np.diff(np.abs(poles(true))) <= 0)
    slower = control.ss(0.5 * true.A, true.B, true.C, true.D, 1.0)
    cmp2 = compare_systems(slower, true)
    assert cmp2.markov_rel > 0.05 and cmp2.pole_max_dist > 0.1
