"""gt_sim's shipped unit profile: regenerated from the simulator's parameters and checked against them."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from gt_ident.hammerstein import hammerstein_config, known_loop
from gt_sim.controllers import c11
from gt_sim.simulator import SimConfig, Simulator
from gt_sim.unit_profile import profile_yaml
from gt_sim.valve import df0, f0

from gt_ident.hammerstein import known_loop_from_tf
from gt_unit.profile import ROLES, load_profile, shipped_profile_path

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "gt_sim" / "profiles" / "gt_sim.yaml"


def _msg_fields(name: str) -> set[str]:
    text = (ROOT / "gt_interfaces" / "msg" / f"{name}.msg").read_text()
    return {m.group(2) for m in re.finditer(r"^\s*([\w/]+)\s+(\w+)\s*$", text, re.M)}


def test_shipped_file_is_the_generated_one():
    assert SHIPPED.read_text() == profile_yaml(), "regenerate: python -m gt_sim.unit_profile > gt_sim/profiles/gt_sim.yaml"


@pytest.fixture(scope="module")
def prof():
    return load_profile(SHIPPED)


def test_controller_is_c11(prof):
    dt = 1.0 / SimConfig().sample_rate_hz
    assert prof.sample_period_s == pytest.approx(dt)
    ref = known_loop_from_tf(c11(dt), f0, df0)
    loop = known_loop(prof)
    np.testing.assert_allclose(loop.num, ref.num, atol=1e-12)
    np.testing.assert_allclose(loop.den, ref.den, atol=1e-12)


def test_valve_map_is_the_simulators(prof):
    u = np.linspace(0.0, 100.0, 401)
    np.testing.assert_allclose(prof.valve_map.f0(u), f0(u), atol=1e-13)
    np.testing.assert_allclose(prof.valve_map.df0(u), df0(u), atol=1e-13)
    assert hammerstein_config(prof).u_range == (0.0, 100.0)


def test_input_delay_is_the_simulators(prof):
    assert hammerstein_config(prof).td == Simulator(SimConfig()).input_delay_samples


def test_operating_range_is_what_the_simulator_accepts(prof):
    lo, hi = prof.operating_range
    SimConfig(load_fraction=lo)
    SimConfig(load_fraction=hi)
    for bad in (lo - 0.01, hi + 0.01):
        with pytest.raises(ValueError):
            SimConfig(load_fraction=bad)


def test_signal_fields_exist_in_the_messages(prof):
    topics = {"/gt/signals": _msg_fields("TurbineSignals"), "/gt/excitation": _msg_fields("Excitation")}
    assert set(prof.signals) == set(ROLES)
    for role, spec in prof.signals.items():
        assert spec.field in topics[spec.topic], (role, spec.topic, spec.field)
    assert prof.speed_ref_includes_excitation      # the sim publishes set point + r_e (TurbineSignals.msg)
    prof.require_chapter3()


def test_installed_in_the_share_folder():
    try:
        p = shipped_profile_path("gt_sim", "gt_sim.yaml")
    except Exception as exc:          # noqa: BLE001 - workspace not sourced
        pytest.skip(f"workspace not built/sourced: {exc}")
    assert p.read_text() == SHIPPED.read_text()
