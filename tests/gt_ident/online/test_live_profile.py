"""The live nodes' side of the unit profile: resolving ``unit_profile``, which message field holds which
role (with its unit), and the chapter-3 window when the unit logs only the applied speed reference."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from gt_ident.hammerstein import hammerstein_config, known_loop
from gt_unit.topics import NEEDS_PROFILE, reader, resolve_profile
from gt_ident.online.pipeline import window_data
from gt_ident.windows import Window
from gt_unit.profile import ProfileError, parse_profile

BASE = {
    "unit": "u7", "sample_period_s": 0.1,
    "speed_controller": {"num": [0.0, 0.5], "den": [1.0, -1.0]},
    "valve_map": {"u_pct": [0, 50, 100], "w": [0, 0.5, 1]},
}


def _profile(signals: dict):
    return parse_profile({**BASE, "signals": signals})


def test_no_profile_is_refused_with_what_to_set(tmp_path):
    with pytest.raises(ProfileError) as e:
        resolve_profile("  ")
    assert str(e.value) == NEEDS_PROFILE and "unit_profile:=gt_sim" in str(e.value)
    with pytest.raises(ProfileError, match="no such profile file"):
        resolve_profile(str(tmp_path / "missing.yaml"))
    p = tmp_path / "u7.yaml"
    p.write_text(yaml.safe_dump({**BASE, "signals": {"speed": {"column": "n"}, "speed_ref": {"column": "r"},
                                                    "fuel_command": {"column": "u"}}}))
    assert resolve_profile(str(p)).unit == "u7"


def test_topic_fields_are_read_with_their_unit_conversion():
    prof = _profile({"speed": {"topic": "/gt/signals", "field": "n_gp_pct", "unit": "rpm", "rated": 15000},
                     "speed_ref": {"field": "speed_ref_pct", "unit": "pct"},
                     "fuel_command": {"field": "fuel_demand_pct", "unit": "fraction"},
                     "t5": {"field": "t5_k", "unit": "degC"}})
    msg = SimpleNamespace(n_gp_pct=14250.0, speed_ref_pct=95.0, fuel_demand_pct=0.42, t5_k=500.0)
    assert reader(prof, "speed").read(msg) == pytest.approx(95.0)          # 14250 / 15000 rpm = 95 %
    assert reader(prof, "fuel_command").read(msg) == pytest.approx(42.0)
    assert reader(prof, "t5").read(msg) == pytest.approx(773.15)
    assert reader(prof, "speed_ref").topic == "/gt/signals"                # default topic of the role


def test_tabular_profile_reads_gt_fields_unconverted_and_foreign_topics_are_refused():
    prof = _profile({"speed": {"column": "N", "unit": "rpm", "rated": 15000}, "speed_ref": {"column": "r"},
                     "fuel_command": {"column": "u"}})
    r = reader(prof, "speed")     # gt-import already wrote % of rated into n_gp_pct
    assert (r.topic, r.field, r.scale, r.offset) == ("/gt/signals", "n_gp_pct", 1.0, 0.0)
    prof = _profile({"speed": {"topic": "/u1", "field": "data"}, "speed_ref": {"topic": "/r", "field": "data"},
                     "fuel_command": {"topic": "/u", "field": "data"}})
    with pytest.raises(ProfileError, match="gt-import"):
        reader(prof, "speed")
    with pytest.raises(ProfileError, match="t5"):
        reader(prof, "t5")


def test_window_without_r_e_gives_the_same_valve_model_as_with_it():
    """A unit that logs only the applied reference (speed_ref includes r_e, no r_e column): the window's
    closed-loop data differ from the simulator's record only by a constant, and the identified valve
    nonlinearity is the same (max |dPsi| between the two far below tau)."""
    from gt_ident.hammerstein.fit import HammersteinConfig, fit_hammerstein
    from gt_ident.hammerstein.model import ClosedLoopData, known_loop_from_tf
    from gt_ident.hammerstein.valve_health import compare, make_baseline
    from gt_sim import controllers, valve
    from gt_sim.excitation import CHAPTER3
    from gt_sim.simulator import SimConfig, simulate

    rec = simulate(SimConfig(sample_rate_hz=10.0, load_fraction=0.7, excitation=CHAPTER3, seed=1), 4096)
    applied = rec.speed_ref + rec.r_e
    w = Window(0, ("n_gp", "speed_ref", "fuel_demand", "u_e1"),
               np.column_stack([rec.n_gp, applied, rec.fuel_demand, rec.u_e1]))
    got, ref = window_data(w, 0.1), ClosedLoopData.from_record(rec)
    np.testing.assert_allclose(got.r, rec.r_e - np.median(rec.r_e), atol=1e-9)
    np.testing.assert_allclose(got.y, ref.y - np.median(rec.r_e), atol=1e-9)
    np.testing.assert_allclose(got.r - got.y, applied - rec.n_gp, atol=1e-9)
    loop = known_loop_from_tf(controllers.c11(0.1), valve.f0, valve.df0)
    cfg = HammersteinConfig(td=rec.input_delay_samples)
    base = make_baseline(fit_hammerstein(ref, loop, cfg).model)
    h = compare(fit_hammerstein(got, loop, cfg).model, base)
    assert h.max_abs < 0.1 * base.tau and not h.contaminated


def test_the_fit_worker_refits_by_profile_path_like_in_process(tmp_path):
    """The node's worker process gets the profile's path, not its (unpicklable) f0 closures, and returns
    the same verdict and fit as the in-process refit with the profile's KnownLoop."""
    from gt_ident.online.jobs import refit_by_profile
    from gt_ident.online.pipeline import EXCITATION_COLUMNS, SIGNAL_COLUMNS, refit
    from gt_ident.online.worker import FitWorker
    from gt_sim.excitation import ExcitationConfig
    from gt_sim.simulator import SimConfig, simulate

    p = tmp_path / "sim.yaml"
    p.write_text(yaml.safe_dump({**BASE, "speed_controller": {"kp": 1.2, "ti_s": 4.0, "tf_s": 0.2},
                                 "valve_map": {"form": "polynomial", "coefficients": [0.0, 0.3, 0.7886, -1.2747,
                                                                                      1.1861]},
                                 "signals": {"speed": {"field": "n_gp_pct"}, "speed_ref": {"field": "speed_ref_pct",
                                                                                           "includes_excitation": True},
                                             "fuel_command": {"field": "fuel_demand_pct"}}}))
    prof = resolve_profile(str(p))
    rec = simulate(SimConfig(sample_rate_hz=10.0, load_fraction=0.7, excitation=ExcitationConfig(speed_ref=4.0),
                             seed=11), 2048)
    cols = {"n_gp": rec.n_gp, "speed_ref": rec.speed_ref + rec.r_e, "fuel_demand": rec.fuel_demand,
            "load_fraction": rec.load_fraction, "r_e": rec.r_e, "u_e1": rec.u_e1, "outer_fuel": 0 * rec.r_e}
    names = SIGNAL_COLUMNS + EXCITATION_COLUMNS
    w = Window(0, names, np.column_stack([cols[c] for c in names]))
    cfg = hammerstein_config(prof)
    here = refit(w, 0.1, known_loop(prof), cfg, None)
    pool = FitWorker()
    try:
        there = pool.call(refit_by_profile, w, 0.1, prof.source, cfg, None, 0.25)
    finally:
        pool.close()
    assert here.fit is not None and there.verdict == here.verdict
    assert there.fit_pct == pytest.approx(here.fit_pct, abs=1e-9) and there.fit_pct > 90.0
    np.testing.assert_allclose(there.fit.model.a, here.fit.model.a, atol=1e-12)
