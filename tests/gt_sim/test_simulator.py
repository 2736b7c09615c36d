"""Closed-loop simulator: trim, operating points, load step, structure, determinism, refusals."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gt_sim.excitation import CHAPTER3, CHAPTER5, ExcitationConfig
from gt_sim.scenarios import load_step_experiment
from gt_sim.simulator import NOISE_OFF, SAMPLE_FIELDS, Record, SimConfig, Simulator, simulate
from gt_sim.turbine import DEFAULT_TURBINE, trim
from gt_sim.valve import DEFAULT_CONTAMINATION, Contamination, f


def test_reset_starts_exactly_at_steady_state():
    rec = simulate(SimConfig(load_fraction=0.63, noise=NOISE_OFF), 600)
    assert np.max(np.abs(rec.n_gp - 100.0)) < 1e-9
    assert np.ptp(rec.t5) < 1e-8 and np.ptp(rec.fuel_demand) < 1e-9 and np.ptp(rec.vigv_cmd) < 1e-9
    assert np.max(np.abs(rec.load_fraction - 0.63)) < 1e-9
    assert np.ptp(rec.t_brg23) < 1e-6


@pytest.mark.parametrize("load", [0.4, 0.5, 0.6, 0.7, 0.8, 0.9])
def test_operating_points_reached_and_held(load):
    rec = simulate(SimConfig(load_fraction=load, seed=3), 6000)      # 10 min, sensor noise on
    err = rec.n_gp - rec.speed_ref
    assert np.max(np.abs(err)) < 0.1                                # +-0.1 % of set point
    assert abs(float(np.mean(err))) < 0.005
    assert float(np.mean(rec.load_fraction)) == pytest.approx(load, abs=2e-3)
    tr = trim(load)
    assert float(np.mean(rec.fuel_demand)) == pytest.approx(tr.u, abs=0.05)
    if load > 0.5:
        assert np.all(rec.t5_regulating == 1)
        assert abs(float(np.mean(rec.t5 - rec.t5_ref))) < 0.1        # T5 regulated, no offset
        assert np.max(np.abs(rec.t5 - rec.t5_ref)) < 2.0
    else:
        assert np.all(rec.t5_regulating == 0)
        np.testing.assert_allclose(rec.vigv_cmd, DEFAULT_TURBINE.schedule(load), atol=0.02)
    # VIGV inside its travel with margin for transients
    assert 5.0 < float(np.mean(rec.vigv_cmd)) < 55.0


def test_t5_reference_and_vigv_follow_load():
    t = [trim(x) for x in (0.55, 0.7, 0.9)]
    assert t[0].t5_ref_k < t[1].t5_ref_k < t[2].t5_ref_k
    assert t[0].theta_deg < t[1].theta_deg < t[2].theta_deg


def test_five_percent_load_step_is_rejected():
    rec, m, k = load_step_experiment(0.7, 0.05)
    print(f"\nload step 0.70->0.75: speed dip {m.speed_dip_pct:.3f} % at {m.dip_time_s:.1f} s, "
          f"overshoot {m.speed_overshoot_pct:.4f} %, recovery (+-0.1 %) {m.recovery_time_s:.1f} s, "
          f"T5 excursion {m.t5_excursion_k:+.2f} K, T5 settle (+-2 K) {m.t5_settle_s:.1f} s")
    assert -1.5 < m.speed_dip_pct < -0.5          # a visible, plausible dip
    assert 1.0 < m.dip_time_s < 5.0               # answers within seconds
    assert m.recovery_time_s < 20.0
    assert 3.0 < m.t5_excursion_k < 15.0
    assert m.t5_settle_s < 60.0
    end = slice(-100, None)
    assert np.max(np.abs(rec.n_gp[end] - 100.0)) < 0.01
    assert np.mean(rec.load_fraction[end]) == pytest.approx(0.75, abs=1e-3)
    assert np.max(np.abs(rec.t5[end] - rec.t5_ref[end])) < 0.5


def test_gains_vary_markedly_with_load():
    """The nonlinearity chapter 5's scalings exist for: loop gains at 0.4 vs 0.9."""
    def fuel_to_torque(load, du=0.05):
        tp, tr = DEFAULT_TURBINE, trim(load)
        wf = lambda u: tp.k_wf * float(f(u))
        return (tp.torque(wf(tr.u + du), 1.0, tr.wa) - tp.torque(wf(tr.u - du), 1.0, tr.wa)) / (2 * du)
    g04, g09 = fuel_to_torque(0.4), fuel_to_torque(0.9)
    assert g09 / g04 > 1.6
    dips = [load_step_experiment(x, 0.05, post_s=30.0)[1] for x in (0.4, 0.85)]
    assert dips[0].speed_dip_pct / dips[1].speed_dip_pct > 1.2
    assert dips[0].t5_excursion_k / dips[1].t5_excursion_k > 1.6


def test_hammerstein_structure_static_map_then_delayed_dynamics():
    sim = Simulator(SimConfig(load_fraction=0.7, noise=NOISE_OFF, contamination=DEFAULT_CONTAMINATION))
    nk = sim.input_delay_samples
    assert nk == 1
    base = sim.run(20)
    outer = np.zeros((40, 2))
    outer[0, 0] = 2.0                               # one-sample fuel pulse at k0
    rec = sim.run(40, outer)
    # w is the static map of the command, in the same sample
    np.testing.assert_allclose(rec.w, f(rec.fuel_demand, cont=DEFAULT_CONTAMINATION), atol=1e-14)
    assert rec.w[0] > base.w[-1] + 0.005
    # N_GP unchanged before k0 + nk, changed at k0 + nk
    assert abs(rec.n_gp[0] - 100.0) < 1e-12
    assert rec.n_gp[nk] - 100.0 > 1e-5


def test_excitation_statistics_and_bookkeeping():
    cfg = SimConfig(load_fraction=0.7, excitation=ExcitationConfig(speed_ref=4.0, fuel=0.05, vigv=0.05,
                                                                     load=0.05), seed=11)
    rec = simulate(cfg, 6000)
    tr = trim(0.7)
    for x, half in ((rec.r_e, 4.0), (rec.u_e1, 0.05 * tr.u), (rec.u_e2, 0.05 * tr.theta_deg),
                    (rec.omega_d, 0.05 * DEFAULT_TURBINE.omega_max_mw)):
        assert np.max(np.abs(x)) <= half
        assert np.std(x) == pytest.approx(half / np.sqrt(3.0), rel=0.05)   # uniform i.i.d.
        assert abs(np.corrcoef(x[:-1], x[1:])[0, 1]) < 0.05
    assert np.mean(rec.load_fraction) == pytest.approx(0.7, abs=0.01)
    off = simulate(replace(cfg, excitation=ExcitationConfig()), 100)
    assert np.all(off.r_e == 0.0) and np.all(off.omega_d == 0.0)


def test_same_seed_bit_identical_different_seed_differs():
    cfg = SimConfig(load_fraction=0.7, excitation=CHAPTER5, contamination=DEFAULT_CONTAMINATION,
                    contamination_onset_s=30.0, seed=42)
    a, b = simulate(cfg, 2500), simulate(cfg, 2500)
    for name in SAMPLE_FIELDS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    c = simulate(replace(cfg, seed=43), 2500)
    assert not np.array_equal(a.n_gp, c.n_gp) and not np.array_equal(a.u_e1, c.u_e1)
    # step() and run() are the same machine
    sim = Simulator(cfg)
    s = [sim.step() for _ in range(1500)]
    assert np.array_equal(np.array([x.n_gp for x in s]), a.n_gp[:1500])
    assert np.array_equal(np.array([x.w for x in s]), a.w[:1500])
    # the fault switched on at its onset time
    assert np.all(a.delta_f[a.t < 30.0] == 0.0) and np.all(a.delta_f[a.t >= 30.0] > 0.0)


def test_reset_restarts_the_same_sequence():
    sim = Simulator(SimConfig(excitation=CHAPTER3, seed=5))
    a = sim.run(300)
    sim.reset()
    b = sim.run(300)
    assert np.array_equal(a.n_gp, b.n_gp) and np.array_equal(a.k, b.k)
    assert Record.concat([a, b]).k.shape == (600,)


def test_load_ramp_and_sample_rate():
    sim = Simulator(SimConfig(load_fraction=0.6, sample_rate_hz=4.0, noise=NOISE_OFF))
    assert sim.dt == 0.25 and sim.input_delay_samples == 1
    sim.set_load(0.8, ramp_per_s=0.002)              # 100 s ramp (0.2 %/s)
    rec = sim.run(4 * 160)
    assert rec.load_fraction[4 * 50] == pytest.approx(0.7, abs=0.01)
    assert np.mean(rec.load_fraction[-20:]) == pytest.approx(0.8, abs=1e-3)
    assert np.max(np.abs(rec.n_gp - 100.0)) < 0.3    # ramp-following error of the PI governor
    assert np.max(np.abs(rec.n_gp[-20:] - 100.0)) < 0.01


@pytest.mark.parametrize("kwargs, msg", [
    (dict(load_fraction=float("nan")), "finite"),
    (dict(load_fraction=0.35), "operating range"),
    (dict(load_fraction=0.95), "operating range"),
    (dict(sample_rate_hz=20.0), "sample_rate_hz"),
    (dict(sample_rate_hz=float("inf")), "finite"),
    (dict(substeps=0), "substeps"),
    (dict(substeps=2.5), "substeps"),
    (dict(sample_rate_hz=4.0, substeps=2), "coarser"),
    (dict(seed=-1), "seed"),
    (dict(contamination_onset_s=-1.0), "onset"),
    (dict(speed_ref_pct=float("nan")), "finite"),
])
def test_bad_config_refused(kwargs, msg):
    with pytest.raises(ValueError, match=msg):
        SimConfig(**kwargs)


def test_bad_noise_and_excitation_refused():
    from gt_sim.simulator import NoiseConfig
    with pytest.raises(ValueError, match="standard deviation"):
        NoiseConfig(speed_pct=-0.1)
    with pytest.raises(ValueError, match="finite"):
        NoiseConfig(t5_k=float("nan"))
    with pytest.raises(ValueError, match="half-width"):
        ExcitationConfig(speed_ref=-4.0)
    with pytest.raises(ValueError, match="finite"):
        ExcitationConfig(load=float("nan"))
    with pytest.raises(ValueError, match="safe"):
        ExcitationConfig(fuel=0.9)


def test_refused_requests_change_nothing():
    cfg = SimConfig(load_fraction=0.7, excitation=CHAPTER3, seed=9)
    a, b = Simulator(cfg), Simulator(cfg)
    a.run(50)
    b.run(50)
    for bad in (lambda: b.set_load(float("nan")), lambda: b.set_load(0.95), lambda: b.set_load(0.3),
                lambda: b.set_load(0.8, ramp_per_s=-0.1), lambda: b.set_load(0.8, ramp_per_s=float("nan")),
                lambda: b.step_load(0.25), lambda: b.step_load(float("inf")),
                lambda: b.set_fault("dirty"), lambda: b.set_excitation(ExcitationConfig(), seed=-3),
                lambda: b.step(outer_fuel=float("nan")), lambda: b.run(10, np.full((10, 2), np.nan)),
                lambda: b.run(10, np.zeros((9, 2)))):
        with pytest.raises(ValueError):
            bad()
    ra, rb = a.run(200), b.run(200)
    assert np.array_equal(ra.n_gp, rb.n_gp) and np.array_equal(ra.fuel_demand, rb.fuel_demand)


def test_set_fault_and_excitation_reseed():
    sim = Simulator(SimConfig(load_fraction=0.7, noise=NOISE_OFF))
    sim.set_fault(Contamination(scale=0.5))
    rec = sim.run(10)
    assert np.all(rec.delta_f > 0.0)
    np.testing.assert_allclose(rec.w, rec.f0_u - rec.delta_f, atol=1e-15)
    assert sim.contamination == Contamination(scale=0.5)
    sim.set_fault(None)
    assert np.all(sim.run(5).delta_f == 0.0) and sim.contamination is None
    sim.set_load(0.8, ramp_per_s=0.01)
    assert sim.load_setpoint == 0.8 and sim.load_now == pytest.approx(0.7)
    sim.run(40)
    assert sim.load_now == pytest.approx(0.74, abs=1e-9) and sim.t5_regulating
    s1, s2 = Simulator(SimConfig(seed=1)), Simulator(SimConfig(seed=1))
    s1.set_excitation(CHAPTER3, seed=7)
    s2.set_excitation(CHAPTER3, seed=8)
    r1, r2 = s1.run(100), s2.run(100)
    assert not np.array_equal(r1.r_e, r2.r_e)
    s3 = Simulator(SimConfig(seed=1))
    s3.set_excitation(CHAPTER3, seed=7)
    assert np.array_equal(s3.run(100).r_e, r1.r_e)


def test_existing_controllers_leave_room_for_an_outer_loop():
    """A plain additive outer loop on the fuel (outer_fuel = K (ref - N_GP)) cuts the dip."""
    def dip(load, k_out):
        sim = Simulator(SimConfig(load_fraction=load, noise=NOISE_OFF))
        sim.run(20)
        sim.step_load(0.05)
        prev, n = 100.0, []
        for _ in range(600):
            s = sim.step(outer_fuel=k_out * (100.0 - prev))
            prev = s.n_gp
            n.append(s.n_gp)
        n = np.array(n)
        assert np.max(np.abs(n[-50:] - 100.0)) < 0.02          # still settles
        return n.min() - 100.0
    for load in (0.4, 0.7, 0.85):
        base, better = dip(load, 0.0), dip(load, 1.0)
        assert better / base < 0.8                               # >= 20 % smaller peak


@pytest.mark.parametrize("load", [0.4, 0.5, 0.6, 0.9])
def test_chapter5_excitation_stays_inside_limits(load):
    rec = simulate(SimConfig(load_fraction=load, excitation=CHAPTER5, seed=2), 6000)
    tp = DEFAULT_TURBINE
    assert 98.0 < rec.n_gp.min() and rec.n_gp.max() < 102.0
    assert 0.0 < rec.fuel_demand.min() and rec.fuel_demand.max() < 100.0
    assert tp.vigv_min_deg < rec.vigv_cmd.min() and rec.vigv_cmd.max() < tp.vigv_max_deg
    assert np.mean(rec.load_fraction) == pytest.approx(load, abs=0.005)
    assert np.all(rec.t5_regulating == (1 if load > 0.5 else 0))


def test_config_from_dict():
    from gt_sim.bearing import UNIT_BEARINGS
    from gt_sim.simulator import config_from_dict
    cfg = config_from_dict({"load_fraction": 0.6, "sample_rate_hz": 4.0, "seed": 3, "unit": 2,
                            "excitation": {"speed_ref": 4.0}, "noise": {"t5_k": 0.1},
                            "contamination": {"kappa": [0.02, 0.03], "scale": 0.5},
                            "contamination_onset_s": 100.0})
    assert cfg.load_fraction == 0.6 and cfg.bearing == UNIT_BEARINGS[2]
    assert cfg.excitation.speed_ref == 4.0 and cfg.noise.t5_k == 0.1 and cfg.contamination.scale == 0.5
    assert config_from_dict({"contamination": True}).contamination == Contamination()
    for bad, msg in (({"load": 0.7}, "unknown"), ({"noise": {"speed": 1}}, "unknown noise"),
                     ({"load_fraction": 1.2}, "operating range"), ({"unit": 5}, "unit"),
                     ({"contamination": {"sigma": [20.0, -1.0]}}, "sigma"),
                     ({"excitation": 3}, "mapping")):
        with pytest.raises(ValueError, match=msg):
            config_from_dict(bad)


def test_operating_points_reached_by_ramps_through_the_vigv_mode_change():
    sim = Simulator(SimConfig(load_fraction=0.4, seed=4))
    seen = []
    for target in (0.5, 0.6, 0.7, 0.8, 0.9, 0.6, 0.4):
        sim.set_load(target, ramp_per_s=0.005)
        rec = sim.run(int(150 / sim.dt))                      # <= 40 s ramp + hold
        hold = slice(-300, None)                              # last 30 s
        assert np.max(np.abs(rec.n_gp[hold] - 100.0)) < 0.1
        assert np.max(np.abs(rec.n_gp - 100.0)) < 0.8        # ramp-following error at 0.5 %/s
        assert np.mean(rec.load_fraction[hold]) == pytest.approx(target, abs=2e-3)
        reg = rec.t5_regulating[hold]
        if target > 0.5:
            assert np.all(reg == 1)
            assert np.max(np.abs(rec.t5[hold] - rec.t5_ref[hold])) < 2.0
        else:
            assert np.all(reg == 0)
            np.testing.assert_allclose(rec.vigv_cmd[hold], DEFAULT_TURBINE.schedule(target), atol=0.3)
        # no bump at the mode change: VIGV command moves by < 1 deg per sample
        assert np.max(np.abs(np.diff(rec.vigv_cmd))) < 1.0
        seen.append(float(np.mean(rec.fuel_demand[hold])))
    assert seen[-1] == pytest.approx(trim(0.4).u, abs=0.1)
