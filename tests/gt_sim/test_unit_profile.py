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


def test_opcua_section_is_the_emulators_layout(prof):
    from gt_sim import plant_tags as tags
    op = prof.opcua
    assert op is not None and op.writes
    assert op.endpoint == "opc.tcp://127.0.0.1:4840/gt/gt_sim" and op.host == "127.0.0.1"
    assert (op.policy, op.mode) == ("Basic256Sha256", "SignAndEncrypt")
    assert set(op.read) == set(prof.signals)            # every role gt_sim publishes is a tag
    assert dict(op.read) == {role: f"ns=2;s=gt_sim.{tags.READ[role].name}" for role in prof.signals}
    assert op.read["speed"] == "ns=2;s=gt_sim.Speed"
    c = op.command
    assert (c.fuel_offset, c.heartbeat, c.echo_vigv_offset, c.permissive) == (
        "ns=2;s=gt_sim.Gt.FuelOffset", "ns=2;s=gt_sim.Gt.Heartbeat", "ns=2;s=gt_sim.Gt.VigvOffsetApplied",
        "ns=2;s=gt_sim.Gt.Permissive")
    assert op.sim_time == "ns=2;s=gt_sim.SimTime" and op.export["alarm_source"] == "ns=2;s=gt_sim.Gt"
    assert op.heartbeat_timeout_s == 1.0
    # relative to the profile's folder, as `gt-plant certs <folder>/opcua` writes them
    assert op.certificate == SHIPPED.parent / "opcua" / "bridge_cert.der"
    assert op.trusted == SHIPPED.parent / "opcua" / "trusted"
    assert op.user.name == "gt-writer" and op.user.password_env == "GT_OPCUA_PASSWORD"


def test_opcua_limits_are_the_outer_loops_own(prof):
    """The plant never clamps what the outer loop considers legal: its saturation and rate limits."""
    from gt_control.params import CONTROL_PARAMETERS
    ctl = {s.name: s.default for s in CONTROL_PARAMETERS}
    lim = prof.opcua.limits
    assert [lim.fuel_offset_pct, lim.vigv_offset_deg] == ctl["u_max"] == [5.0, 5.0]
    assert [lim.fuel_rate_pct_per_s, lim.vigv_rate_deg_per_s] == ctl["rate_max"] == [20.0, 20.0]
