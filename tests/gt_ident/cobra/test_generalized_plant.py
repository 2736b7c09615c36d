"""Generalized plant: partition (5.7), scalings (5.3)-(5.5), maps Pi_I / Pi_O (5.8), schedule."""
from __future__ import annotations

from types import SimpleNamespace

import control
import numpy as np
import pytest

from gt_ident.cobra.generalized_plant import (GeneralizedPlant, GeneralizedPlantError, OperatingPointScaling,
                                        Partition, ScalingSchedule, freq_response,
                                        normalise_output_gains, per_unit_scaling, row_peak_gains,
                                        signals_from_record)


def _scaling(omega=0.6, gain=1.0) -> OperatingPointScaling:
    return OperatingPointScaling(
        omega_bar=omega, w_bar=[0.1], u_bar=[0.0, 0.2], z_bar=[0.01, -0.5], y_bar=[100.0, 800.0, 900.0],
        W_w=[1 / 5.0], W_u=[40.0 * gain, 30.0], W_z=[100.0, 820.0], W_y=[100.0, 800.0 * gain, 900.0])


def _plant(scaling=None) -> GeneralizedPlant:
    rng = np.random.default_rng(1)
    A = np.diag([0.9, 0.7, 0.5])
    sys = control.ss(A, rng.standard_normal((3, 3)), rng.standard_normal((5, 3)),
                     rng.standard_normal((5, 3)), 0.25)
    sc = scaling or _scaling()
    return GeneralizedPlant(sys, Partition(), sc, 3, (-100, 100), 10, (90.0, 80.0), (90.0, 80.0, 70.0),
                            True, 0.9)


def test_partition_blocks_are_the_packed_pencil():
    g = _plant()
    b = g.blocks()
    B, C, D = (np.asarray(m) for m in (g.system.B, g.system.C, g.system.D))
    np.testing.assert_array_equal(b["B1"], B[:, :1])
    np.testing.assert_array_equal(b["B2"], B[:, 1:])
    np.testing.assert_array_equal(b["C1"], C[:2])
    np.testing.assert_array_equal(b["C2"], C[2:])
    np.testing.assert_array_equal(b["D11"], D[:2, :1])
    np.testing.assert_array_equal(b["D12"], D[:2, 1:])
    np.testing.assert_array_equal(b["D21"], D[2:, :1])
    np.testing.assert_array_equal(b["D22"], D[2:, 1:])
    assert (b["A"].shape, b["B2"].shape, b["C2"].shape) == ((3, 3), (3, 2), (3, 3))
    assert g.partition.n_eta == 3 and g.partition.n_nu == 5 and g.dt == 0.25


def test_scaled_signals_follow_5_5():
    sc = _scaling()
    eta_phys = np.array([[2.6, 0.4, 3.2]])             # w, u1, u2
    nu_phys = np.array([[1.01, 81.5, 110.0, 960.0, 945.0]])
    eta_g = sc.scale_eta(eta_phys)
    nu_g = sc.scale_nu(nu_phys)
    np.testing.assert_allclose(eta_g[0], [(2.6 - 0.1) / 5.0, 40.0 * 0.4, 30.0 * (3.2 - 0.2)])
    np.testing.assert_allclose(nu_g[0], [(1.01 - 0.01) / 100.0, (81.5 + 0.5) / 820.0, 0.1, 0.2, 0.05])
    # Pi_O maps scaled outputs back; Pi_I inverse maps scaled inputs back
    np.testing.assert_allclose(sc.pi_output()(nu_g), nu_phys)
    np.testing.assert_allclose(sc.pi_input().inverse()(eta_g), eta_phys)
    # controller-side maps: y -> y_g and u_g -> physical additive command
    np.testing.assert_allclose(sc.pi_y()(nu_phys[:, 2:]), nu_g[:, 2:])
    np.testing.assert_allclose(sc.pi_u()(eta_g[:, 1:]), eta_phys[:, 1:])


def test_physical_system_is_WO_G_WI_and_rescaling_preserves_it():
    g = _plant()
    ph = g.physical_system()
    w = np.linspace(0.01, 3.0, 20)
    h = freq_response(g.system, w)
    np.testing.assert_allclose(freq_response(ph, w), g.scaling.W_O @ h @ g.scaling.W_I)
    g2 = g.rescaled(_scaling(gain=3.0))
    np.testing.assert_allclose(freq_response(g2.physical_system(), w), freq_response(ph, w), rtol=1e-10)
    assert not np.allclose(freq_response(g2.system, w), h)


def test_output_gain_normalisation_gives_unit_row_peaks_same_physics():
    g = _plant()
    gn = normalise_output_gains(g)                     # default: peak gain from w
    np.testing.assert_allclose(row_peak_gains(gn.system, columns=g.partition.w), 1.0, rtol=1e-9)
    assert np.all(row_peak_gains(gn.system) > 1.0)     # the u columns add to the row gain
    ga = normalise_output_gains(g, "all")
    np.testing.assert_allclose(row_peak_gains(ga.system), 1.0, rtol=1e-9)
    gu = normalise_output_gains(g, "u")
    np.testing.assert_allclose(row_peak_gains(gu.system, columns=g.partition.u), 1.0, rtol=1e-9)
    with pytest.raises(GeneralizedPlantError):
        normalise_output_gains(g, "z")
    w = np.linspace(0.01, 3.0, 20)
    np.testing.assert_allclose(freq_response(gn.physical_system(), w), freq_response(g.physical_system(), w),
                               rtol=1e-9)


def test_schedule_interpolates_linearly_and_clips():
    s1, s2 = _scaling(0.4, gain=1.0), _scaling(0.8, gain=3.0)
    sch = ScalingSchedule((s2, s1))                    # order does not matter
    mid = sch.at(0.6)
    np.testing.assert_allclose(mid.W_u, [80.0, 30.0])
    np.testing.assert_allclose(mid.W_y, [100.0, 1600.0, 900.0])
    assert mid.omega_bar == 0.6
    np.testing.assert_allclose(sch.at(0.95).W_u, s2.W_u)     # no extrapolation
    np.testing.assert_allclose(sch.at(0.1).W_u, s1.W_u)
    with pytest.raises(GeneralizedPlantError):
        ScalingSchedule((s1, _scaling(0.4)))
    with pytest.raises(GeneralizedPlantError):
        sch.at(float("nan"))


def test_invalid_scalings_rejected():
    with pytest.raises(GeneralizedPlantError, match="W_u"):
        OperatingPointScaling(0.6, [0], [0, 0], [0, 0], [1, 1, 1], [1], [0.0, 1], [1, 1], [1, 1, 1])
    with pytest.raises(GeneralizedPlantError, match="y_bar"):
        OperatingPointScaling(0.6, [0], [0, 0], [0, 0], [1, np.nan, 1], [1], [1, 1], [1, 1], [1, 1, 1])
    with pytest.raises(GeneralizedPlantError, match="load fraction"):
        OperatingPointScaling(0.0, [0], [0, 0], [0, 0], [1, 1, 1], [1], [1, 1], [1, 1], [1, 1, 1])
    with pytest.raises(GeneralizedPlantError):
        Partition(n_w=0)


def _record(n=200, nan_at=None):
    rng = np.random.default_rng(0)
    r = dict(omega_d=rng.uniform(-0.25, 0.25, n), u_e1=rng.uniform(-2, 2, n), u_e2=rng.uniform(-1, 1, n),
             n_gp=100 + 0.1 * rng.standard_normal(n), t5=800 + rng.standard_normal(n),
             p2=900 + rng.standard_normal(n), speed_ref=np.full(n, 100.0), t5_ref=np.full(n, 805.0),
             fuel_demand=np.full(n, 45.0), vigv_cmd=np.full(n, -20.0),
             load_power=np.full(n, 3.0), load_fraction=np.full(n, 0.6), dt=0.25)
    if nan_at is not None:
        r["t5"][nan_at] = np.nan
    return SimpleNamespace(**r)


def test_signals_from_record_and_per_unit_scaling():
    rec = _record()
    s = signals_from_record(rec)
    np.testing.assert_allclose(s.nu[:, 0], 100.0 - rec.n_gp)
    np.testing.assert_allclose(s.nu[:, 1], 805.0 - rec.t5)
    np.testing.assert_allclose(s.eta[:, 2], rec.u_e2)
    assert s.omega_max == pytest.approx(5.0) and s.omega_bar == pytest.approx(0.6) and s.dt == 0.25
    sc = per_unit_scaling(s.omega_bar, s.eta, s.nu, s.u_operating, s.z_reference, s.omega_max)
    np.testing.assert_allclose(sc.W_w, [0.2])
    np.testing.assert_allclose(sc.W_u, [1 / 45.0, 1 / 20.0])  # 1/|steady command|, |VIGV| used
    np.testing.assert_allclose(sc.scale_eta(s.eta)[:, 1:], (s.eta[:, 1:] - s.eta[:, 1:].mean(axis=0)) / [45.0, 20.0])
    np.testing.assert_allclose(sc.W_z, [100.0, 805.0])
    np.testing.assert_allclose(sc.W_y, np.abs(s.nu[:, 2:].mean(axis=0)))
    np.testing.assert_allclose(sc.scale_nu(s.nu).mean(axis=0), 0.0, atol=1e-12)


def test_record_with_nan_or_missing_field_rejected():
    with pytest.raises(GeneralizedPlantError, match="NaN"):
        signals_from_record(_record(nan_at=50))
    rec = _record()
    del rec.p2
    with pytest.raises(GeneralizedPlantError, match="lacks"):
        signals_from_record(rec)


def test_record_with_sample_index_gap_rejected():
    rec = _record()
    rec.k = np.concatenate([np.arange(100), np.arange(105, 205)])
    with pytest.raises(GeneralizedPlantError, match="gap"):
        signals_from_record(rec)
    rec.k = np.arange(200)
    assert signals_from_record(rec).eta.shape == (200, 3)


def test_message_fields_round_trip_and_bad_message():
    g = _plant()
    f = g.message_fields()
    assert (f["n_x"], f["n_w"], f["n_u"], f["n_z"], f["n_y"]) == (3, 1, 2, 2, 3)
    assert len(f["a"]) == 9 and len(f["b"]) == 9 and len(f["c"]) == 15 and len(f["d"]) == 15
    np.testing.assert_allclose(np.reshape(f["b"], (3, 3)), g.system.B)          # row-major
    np.testing.assert_allclose(f["input_scaling"], [0.2, 40.0, 30.0])
    np.testing.assert_allclose(f["output_mean"], [0.01, -0.5, 100.0, 800.0, 900.0])
    assert f["fit_pct"] == [90.0, 80.0, 90.0, 80.0, 70.0] and f["method"] == "cobra"
    back = GeneralizedPlant.from_message_fields(SimpleNamespace(**f))            # message-like object
    w = np.linspace(0.01, 3.0, 20)
    np.testing.assert_allclose(freq_response(back.physical_system(), w), freq_response(g.physical_system(), w))
    np.testing.assert_allclose(back.scaling.W_u, g.scaling.W_u)
    assert back.fit_z == g.fit_z and back.lag_window == g.lag_window and back.dt == 0.25
    bad = dict(f, c=f["c"][:-1])
    with pytest.raises(GeneralizedPlantError, match="sizes"):
        GeneralizedPlant.from_message_fields(bad)
    with pytest.raises(GeneralizedPlantError, match="incomplete"):
        GeneralizedPlant.from_message_fields({k: v for k, v in f.items() if k != "dt"})
    with pytest.raises(GeneralizedPlantError, match="> 0"):
        GeneralizedPlant.from_message_fields(dict(f, input_scaling=[0.2, 0.0, 30.0]))


def _cobra_plant(feedthrough: bool) -> GeneralizedPlant:
    from gt_ident.cobra import cobra
    from gt_ident.cobra.synthetic import default_loop, simulate_loop

    eta, nu = simulate_loop(default_loop(), 3000, seed=4, meas_noise=0.01, proc_noise=0.01)
    res = cobra(eta, nu, 6, feedthrough=feedthrough, dt=0.25)
    return GeneralizedPlant(res.system, Partition(), _scaling(), 6, (-100, 100), 10, (90.0, 80.0),
                            (90.0, 80.0, 70.0), res.stable, res.max_abs_eig)


def test_strictly_proper_plant_reports_assumption_9_and_regularisation_fixes_it():
    from gt_control.h2 import H2AssumptionError, H2Plant, check_assumptions
    from gt_ident.cobra.assumptions import h2_assumptions, regularised_blocks

    plant = _cobra_plant(feedthrough=False)
    raw = h2_assumptions(plant)
    assert [c.number for c in raw.failed()] == [9, 10]          # 10 needs 9; 7, 8, 11 hold
    assert "control penalty" in raw.failed()[0].reason
    reg = h2_assumptions(plant, control_penalty=0.2, measurement_noise=0.02)
    assert reg.ok, reg.failed()
    # gt_control's own (independent) check agrees on both plants
    for rho, mu, ok in ((0.0, 0.0, False), (0.2, 0.02, True)):
        b = regularised_blocks(plant, rho, mu)
        p2 = H2Plant(dt=0.25, **b)
        if ok:
            check_assumptions(p2)
        else:
            with pytest.raises(H2AssumptionError, match="Assumption 9"):
                check_assumptions(p2)
    # estimated feed-through violates Assumption 7, and it is said
    full = h2_assumptions(_cobra_plant(feedthrough=True), 0.2, 0.02)
    assert [c.number for c in full.failed()] == [7] and "D11" in full.failed()[0].reason
    with pytest.raises(ValueError):
        h2_assumptions(plant, control_penalty=-1.0)
