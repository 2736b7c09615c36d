"""Unit profiles: the contract keys, K(q) and f0 from the profile, and bad profiles."""
from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

from gt_ident.hammerstein import hammerstein_config, known_loop
from gt_unit.profile import ProfileError, load_profile, parse_profile

CONTRACT = """
unit: foreign-1
sample_period_s: 0.1
signals:                  # role -> column of a CSV/Parquet file or field of TurbineSignals, with its unit
  speed:        {column: y, unit: pct}
  speed_ref:    {column: r, unit: pct, includes_excitation: true}
  fuel_command: {column: u, unit: pct}
speed_controller:         # u - u0 = K(q) (speed_ref - speed); coefficients in powers of q^-1
  num: [0.9, -0.8]
  den: [1.0, -1.5, 0.5]
valve_map:                # nominal f0, strictly increasing table
  u_pct: [0, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100]
  w:     [0, 0.03, 0.08, 0.17, 0.31, 0.50, 0.69, 0.83, 0.92, 0.97, 1]
"""


@pytest.fixture()
def doc() -> dict:
    return yaml.safe_load(CONTRACT)


def test_contract_keys_load_as_written(tmp_path):
    p = tmp_path / "unit.yaml"
    p.write_text(CONTRACT)
    prof = load_profile(p)
    assert prof.unit == "foreign-1" and prof.sample_period_s == 0.1
    assert prof.signal("speed").column == "y" and prof.speed_ref_includes_excitation
    loop = known_loop(prof)
    np.testing.assert_allclose(loop.num, [0.9, -0.8])
    np.testing.assert_allclose(loop.den, [1.0, -1.5, 0.5])
    assert prof.join_tolerance_s == pytest.approx(0.05)          # default: half a sample period
    assert prof.cobra_period_s == pytest.approx(0.25) and prof.resampling(0.25) == (2, 5)


def test_valve_table_interpolant_derivative_and_inverse(doc):
    prof = parse_profile(doc)
    vm = prof.valve_map
    u_tab, w_tab = np.array(doc["valve_map"]["u_pct"], float), np.array(doc["valve_map"]["w"], float)
    np.testing.assert_allclose(vm.f0(u_tab), w_tab, atol=1e-12)                 # interpolates the table
    u = np.linspace(1, 99, 197)
    assert np.all(np.diff(vm.f0(u)) > 0)                                        # monotone between points
    h = 1e-5
    np.testing.assert_allclose(vm.df0(u), (vm.f0(u + h) - vm.f0(u - h)) / (2 * h), rtol=1e-4, atol=1e-8)
    w = np.array([0.01, 0.3, 0.5, 0.777, 0.99])
    np.testing.assert_allclose(vm.f0(prof.stroke_location(w)), w, atol=1e-9)
    assert np.isnan(prof.stroke_location(1.5))


def test_pi_gains_zoh_equal_gt_sim_c11(doc):
    """The profile's ZOH of kp (1 + 1/(ti s)) / (tf s + 1) against gt_sim's own exact discretisation."""
    from gt_sim.controllers import C11_DESIGN, c11

    from gt_ident.hammerstein import known_loop_from_tf

    doc["speed_controller"] = {"kp": C11_DESIGN.kp, "ti_s": C11_DESIGN.ti_s, "tf_s": C11_DESIGN.tf_s,
                               "discretisation": "zoh"}
    loop = known_loop(parse_profile(doc))
    ref = known_loop_from_tf(c11(0.1), np.asarray, np.asarray)
    np.testing.assert_allclose(loop.num, ref.num, atol=1e-12)
    np.testing.assert_allclose(loop.den, ref.den, atol=1e-12)
    assert loop.strictly_proper


def test_pi_tustin_by_hand(doc):
    """Tustin of a pure PI, s = 2/T (1 - q^-1)/(1 + q^-1): K = kp [1 + a, a - 1] / [1, -1], a = T / (2 ti)."""
    doc["speed_controller"] = {"kp": 2.0, "ti_s": 5.0, "discretisation": "tustin"}
    loop = known_loop(parse_profile(doc))
    a = 0.1 / 10.0
    np.testing.assert_allclose(loop.num, [2.0 * (1 + a), 2.0 * (a - 1)], atol=1e-12)
    np.testing.assert_allclose(loop.den, [1.0, -1.0], atol=1e-12)
    assert not loop.strictly_proper


def test_closed_form_polynomial_is_gt_sim_valve(doc):
    from gt_sim.valve import DEFAULT_VALVE, df0, f0

    doc["valve_map"] = {"form": "polynomial", "coefficients": [0.0, *DEFAULT_VALVE.alpha]}
    vm = parse_profile(doc).valve_map
    u = np.linspace(0, 100, 51)
    np.testing.assert_allclose(vm.f0(u), f0(u), atol=1e-14)
    np.testing.assert_allclose(vm.df0(u), df0(u), atol=1e-14)


def test_units_converted_and_ranges(doc):
    doc["signals"]["t5"] = {"column": "T5", "unit": "degF", "range": [32, 212]}
    doc["signals"]["p2"] = {"column": "P2", "unit": "psi"}
    doc["signals"]["speed"] = {"column": "N", "unit": "rpm", "rated": 9500}
    prof = parse_profile(doc)
    np.testing.assert_allclose(prof.signal("t5").to_canonical([32.0, 212.0]), [273.15, 373.15])
    assert prof.signal("t5").range == pytest.approx((273.15, 373.15))
    np.testing.assert_allclose(prof.signal("p2").to_canonical([14.5037738]), [100.0], rtol=1e-7)
    np.testing.assert_allclose(prof.signal("speed").to_canonical([9500.0, 4750.0]), [100.0, 50.0])


def test_load_bins_and_operating_range(doc):
    doc["operating_range"] = {"load_fraction": [0.4, 0.9]}
    doc["load_bins"] = {"width": 0.1}
    prof = parse_profile(doc)
    assert prof.load_bins == pytest.approx((0.4, 0.5, 0.6, 0.7, 0.8, 0.9))
    assert prof.load_bin(0.66) == pytest.approx(0.7) and prof.load_bin(0.95) is None
    assert prof.load_bin(float("nan")) is None


def _bad(doc: dict, path: list, value) -> dict:
    d = copy.deepcopy(doc)
    node = d
    for k in path[:-1]:
        node = node[k]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


@pytest.mark.parametrize("path, value, words", [
    (["signals", "fuel_command"], KeyError, ["signals", "fuel_command"]),
    (["valve_map", "w"], [0, 0.03, 0.08, 0.17, 0.31, 0.30, 0.69, 0.83, 0.92, 0.97, 1], ["valve_map.w", "increasing"]),
    (["valve_map", "u_pct"], [0, 10, 20, 30, 40, 50, 60, 70, 80, 90], ["valve_map", "10 entries"]),
    (["speed_controller", "den"], [1.0, -2.5, 1.0], ["speed_controller", "unstable"]),
    (["speed_controller", "den"], [1.0, -2.0, 1.0], ["speed_controller", "unstable"]),     # double integrator
    (["speed_controller", "den"], [0.0, 1.0], ["speed_controller.den", "improper"]),
    (["signals", "speed", "unit"], "furlongs", ["signals.speed.unit", "furlongs"]),
    (["signals", "speed", "unit"], "rpm", ["signals.speed.unit", "rated"]),
    (["signals", "t5"], {"column": "T5", "unit": "bar"}, ["signals.t5.unit", "bar"]),
    (["signals", "speed"], {"column": "y", "topic": "/a", "field": "data"}, ["signals.speed", "not both"]),
    (["signals", "speed"], {"unit": "pct"}, ["signals.speed", "column"]),
    (["signals", "torque"], {"column": "q"}, ["signals.torque", "unknown role"]),
    (["sample_period_s"], -0.1, ["sample_period_s", "> 0"]),
    (["sample_period_s"], float("nan"), ["sample_period_s", "finite"]),
    (["sample_period_s"], "fast", ["sample_period_s", "number"]),
    (["unit"], KeyError, ["unit", "missing"]),
    (["speed_controller"], {"kp": 1.0}, ["speed_controller.ti_s"]),
    (["speed_controller"], {"kp": 1.0, "ti_s": 3, "discretisation": "magic"}, ["discretisation", "magic"]),
    (["valve_map"], {"form": "cubic_spline"}, ["valve_map.form", "cubic_spline"]),
    (["valve_map"], {"form": "polynomial", "coefficients": [0, 1, -2]}, ["valve_map", "increasing"]),
    (["join_tolerance_s"], 0.2, ["join_tolerance_s"]),
    (["identification"], {"window": 10}, ["identification.window"]),
    (["identification"], {"model": {"n_a": "two"}}, ["identification.model.n_a", "finite number"]),
    (["identification"], {"model": {"M": float("inf")}}, ["identification.model.M", "finite number"]),
    (["identification"], {"confidence": 1.5}, ["identification.confidence"]),
    (["models"], {"cobra_period_s": 0.05}, ["models.cobra_period_s", "shorter"]),
    (["spead_controller"], {}, ["unknown key", "spead_controller"]),
])
def test_bad_profile_names_the_key(doc, path, value, words):
    with pytest.raises(ProfileError) as err:
        parse_profile(_bad(doc, path, value), "unit.yaml")
    msg = str(err.value)
    assert msg.startswith("unit.yaml: ")
    for w in words:
        assert w in msg, msg


@pytest.mark.parametrize("model, words", [
    ({"n_a": 0}, ["identification.model", "n_a"]),
    ({"n_q": 2}, ["identification.model", "unknown", "n_q"]),
    ({"u_range": 3}, ["identification.model", "unknown", "u_range"]),
])
def test_model_override_chapter3_refuses_names_the_key(doc, model, words):
    doc["identification"] = {"model": model}
    prof = parse_profile(doc, "unit.yaml")   # names and numbers: the profile takes it
    with pytest.raises(ProfileError) as err:
        hammerstein_config(prof)
    msg = str(err.value)
    assert msg.startswith("unit.yaml: ")
    for w in words:
        assert w in msg, msg


def test_model_override_reaches_the_config(doc):
    doc["identification"] = {"model": {"n_a": 3, "M": 11, "normalize_gain": False}}
    cfg = hammerstein_config(parse_profile(doc))
    assert (cfg.n_a, cfg.M, cfg.normalize_gain) == (3, 11, False)
    assert cfg.u_range == parse_profile(doc).valve_map.u_range


def test_mixing_columns_and_topics_refused(doc):
    doc["signals"]["t5"] = {"topic": "/t5", "field": "data", "unit": "K"}
    with pytest.raises(ProfileError, match="mixes columns and topic fields"):
        parse_profile(doc)


@pytest.mark.parametrize("text, words", [
    ("unit: [unclosed", "not valid YAML"),
    ("- just\n- a list\n", "must be a mapping"),
    ("", "must be a mapping"),
    ("!!python/object/apply:os.system ['true']", "not valid YAML"),       # safe_load refuses it
])
def test_hostile_or_malformed_files(tmp_path, text, words):
    p = tmp_path / "p.yaml"
    p.write_text(text)
    with pytest.raises(ProfileError, match=words):
        load_profile(p)


def test_missing_and_oversized_files(tmp_path):
    with pytest.raises(ProfileError, match="no such profile"):
        load_profile(tmp_path / "nope.yaml")
    with pytest.raises(ProfileError, match="no such profile"):
        load_profile(tmp_path)                      # a directory is not a profile
    big = tmp_path / "big.yaml"
    big.write_text("# " + "x" * (1 << 20))
    with pytest.raises(ProfileError, match="too large"):
        load_profile(big)


def test_chapter3_needs_an_excitation(doc):
    doc["signals"]["speed_ref"] = {"column": "r", "unit": "pct"}
    prof = parse_profile(doc, "u.yaml")
    with pytest.raises(ProfileError, match="known excitation"):
        prof.require_chapter3()
    doc["signals"]["fuel_excitation"] = {"column": "ue", "unit": "pct"}
    parse_profile(doc).require_chapter3()


def test_readme_example_profile_loads(tmp_path):
    """The complete example of the README's profile section is a valid profile (docs cannot drift)."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    section = text.split("## Your own unit", 1)[1]
    block = section.split("```yaml\n", 1)[1].split("```", 1)[0]
    p = tmp_path / "readme.yaml"
    p.write_text(block)
    prof = load_profile(p)
    assert prof.signal("speed").to_canonical([9500.0])[0] == pytest.approx(100.0)
    assert prof.signal("t5").to_canonical([0.0])[0] == pytest.approx(273.15)
    assert prof.resampling(prof.cobra_period_s) == (1, 2)


@pytest.mark.parametrize("valve_map", [
    None,                                                              # the contract's table
    {"form": "polynomial", "coefficients": [0.0, 0.3, 0.7886, -1.2747, 1.1861]},
    {"form": "equal_percentage", "rangeability": 30},
    {"form": "linear"},
])
def test_known_loop_pickles_for_worker_processes(doc, valve_map):
    """Nodes and Dask workers ship the KnownLoop to other processes: f0 / f0' are not closures."""
    import pickle

    if valve_map is not None:
        doc["valve_map"] = valve_map
    loop = known_loop(parse_profile(doc))
    back = pickle.loads(pickle.dumps(loop))
    u = np.linspace(0.5, 99.5, 50)
    np.testing.assert_array_equal(back.f0(u), loop.f0(u))
    np.testing.assert_array_equal(back.df0(u), loop.df0(u))
    np.testing.assert_array_equal(back.num, loop.num)
