"""The ``opcua:`` section of a unit profile (`gt_unit.opcua`): what a complete section becomes, paths relative
to the profile's folder, monitoring-only profiles, every broken key refused by name, and passwords that are
never in the profile and are read only from an owner-only file or the environment."""
from __future__ import annotations

import copy
import os
from pathlib import Path

import pytest
import yaml

from gt_unit.opcua import OpcUaUser
from gt_unit.profile import ProfileError, load_profile, parse_profile

BASE = {
    "unit": "unit1",
    "sample_period_s": 0.1,
    "signals": {
        "speed": {"topic": "/gt/signals", "field": "n_gp_pct", "unit": "pct"},
        "speed_ref": {"topic": "/gt/signals", "field": "speed_ref_pct", "unit": "pct", "includes_excitation": True},
        "fuel_command": {"topic": "/gt/signals", "field": "fuel_demand_pct", "unit": "pct", "range": [0, 100]},
    },
    "speed_controller": {"kp": 1.2, "ti_s": 4.0, "tf_s": 0.2},
    "valve_map": {"form": "linear"},
}
OPCUA = yaml.safe_load("""
endpoint: opc.tcp://127.0.0.1:4840/gt/unit1
security: {policy: Basic256Sha256, mode: SignAndEncrypt}
certificate: certs/bridge_cert.der
private_key: certs/bridge_key.pem
trusted: certs/trusted
user: {name: gt-writer, password_file: secrets/gt-writer}
read:
  speed: "ns=2;s=Unit1.Speed"
  speed_ref: "ns=2;s=Unit1.SpeedRef"
  fuel_command: "ns=2;i=1003"
write: {fuel_offset: "ns=2;s=Unit1.Gt.FuelOffset", vigv_offset: "ns=2;s=Unit1.Gt.VigvOffset",
        heartbeat: "ns=2;s=Unit1.Gt.Heartbeat", active: "ns=2;s=Unit1.Gt.Active"}
echo: {fuel_offset: "ns=2;s=Unit1.Gt.FuelOffsetApplied", vigv_offset: "ns=2;s=Unit1.Gt.VigvOffsetApplied"}
permissive: "ns=2;s=Unit1.Gt.Permissive"
export: {verdict: "ns=2;s=Unit1.Gt.ValveVerdict", max_abs_dpsi: "ns=2;s=Unit1.Gt.ValveMaxDpsi",
         mode: "ns=2;s=Unit1.Gt.Mode", alarm_source: "ns=2;s=Unit1.Gt"}
limits: {fuel_offset_pct: 5.0, vigv_offset_deg: 5.0, fuel_rate_pct_per_s: 2.0, vigv_rate_deg_per_s: 20.0}
heartbeat_timeout_s: 1.0
""")


def _doc(**changes) -> dict:
    d = copy.deepcopy(BASE)
    o = copy.deepcopy(OPCUA)
    for k, v in changes.items():
        if v is None:
            o.pop(k, None)
        else:
            o[k] = v
    d["opcua"] = o
    return d


def test_a_complete_section_with_paths_relative_to_the_profile_folder(tmp_path):
    (tmp_path / "unit1.yaml").write_text(yaml.safe_dump(_doc()))
    o = load_profile(tmp_path / "unit1.yaml").opcua
    assert o.endpoint == "opc.tcp://127.0.0.1:4840/gt/unit1" and o.host == "127.0.0.1"
    assert (o.policy, o.mode) == ("Basic256Sha256", "SignAndEncrypt")
    assert o.certificate == tmp_path / "certs" / "bridge_cert.der"
    assert o.trusted == tmp_path / "certs" / "trusted"
    assert o.user.name == "gt-writer" and o.user.password_file == tmp_path / "secrets" / "gt-writer"
    assert dict(o.read) == {"speed": "ns=2;s=Unit1.Speed", "speed_ref": "ns=2;s=Unit1.SpeedRef",
                            "fuel_command": "ns=2;i=1003"}
    assert o.writes and o.command.heartbeat == "ns=2;s=Unit1.Gt.Heartbeat"
    assert o.command.echo_vigv_offset == "ns=2;s=Unit1.Gt.VigvOffsetApplied"
    assert o.limits.vigv_rate_deg_per_s == 20.0 and o.heartbeat_timeout_s == 1.0
    assert o.export["alarm_source"] == "ns=2;s=Unit1.Gt"
    assert (o.sim_time, o.uncertain, o.sampling) == (None, "bad", "subscription")
    assert (o.reconnect_initial_s, o.reconnect_max_s) == (0.5, 5.0)
    # a profile without the section has none; an absolute path stays as given
    assert parse_profile(copy.deepcopy(BASE)).opcua is None
    assert parse_profile(_doc(trusted="/etc/gt/trusted"), base_dir=tmp_path).opcua.trusted == Path("/etc/gt/trusted")


def test_monitoring_only_has_no_command_path():
    o = parse_profile(_doc(write=None, echo=None, permissive=None, limits=None)).opcua
    assert not o.writes and o.command is None and o.limits is None


@pytest.mark.parametrize("changes, words", [
    ({"echo": None}, "a command path needs all of"),
    ({"limits": None, "permissive": None}, "a command path needs all of"),
    ({"security": {"policy": "Basic256Sha256", "mode": "None"}}, "opcua.security.mode: must be SignAndEncrypt"),
    ({"security": {"policy": "Basic256Sha256", "mode": "Sign"}}, "opcua.security.mode"),
    ({"security": {"policy": "Basic128Rsa15", "mode": "SignAndEncrypt"}}, "opcua.security.policy"),
    ({"security": {"policy": "Basic256Sha256"}}, "opcua.security: missing key(s) ['mode']"),
    ({"endpoint": "http://127.0.0.1:4840"}, "opcua.endpoint"),
    ({"endpoint": 4840}, "opcua.endpoint"),
    ({"read": {"speed": "Unit1.Speed"}}, "opcua.read.speed: must be an OPC UA node id"),
    ({"read": {"torque": "ns=2;s=T"}}, "opcua.read.torque: 'torque' is not a role of signals"),
    ({"read": {}}, "opcua.read: names no signal"),
    ({"write": {"fuel_offset": "ns=2;s=F", "vigv_offset": "ns=2;s=V", "heartbeat": "ns=2;s=H"}},
     "opcua.write: missing key(s) ['active']"),
    ({"echo": {"fuel_offset": "ns=2;s=Unit1.Gt.FuelOffset", "vigv_offset": "ns=2;s=E"}},
     "opcua.echo.fuel_offset: node id ns=2;s=Unit1.Gt.FuelOffset is also opcua.write.fuel_offset"),
    ({"limits": {"fuel_offset_pct": 5.0, "vigv_offset_deg": -1.0, "fuel_rate_pct_per_s": 2.0,
                 "vigv_rate_deg_per_s": 20.0}}, "opcua.limits.vigv_offset_deg: must be a finite number > 0"),
    ({"limits": {"fuel_offset_pct": float("nan"), "vigv_offset_deg": 5.0, "fuel_rate_pct_per_s": 2.0,
                 "vigv_rate_deg_per_s": 20.0}}, "opcua.limits.fuel_offset_pct"),
    ({"heartbeat_timeout_s": 0}, "opcua.heartbeat_timeout_s"),
    ({"export": {"colour": "ns=2;s=C"}}, "opcua.export: unknown key(s) ['colour']"),
    ({"uncertain": "maybe"}, "opcua.uncertain"),
    ({"sampling": "push"}, "opcua.sampling"),
    ({"reconnect": {"initial_s": 5.0, "max_s": 1.0}}, "opcua.reconnect: max_s 1 is below initial_s 5"),
    ({"certificate": None}, "opcua: missing key(s) ['certificate']"),
    ({"gateway": "x"}, "opcua: unknown key(s) ['gateway']"),
    ({"user": {"name": "gt-writer", "password": "hunter2"}}, "a password never goes into the profile"),
    ({"user": {"name": "gt-writer"}}, "give exactly one of password_file, password_env"),
    ({"user": {"name": "w", "password_file": "a", "password_env": "B"}}, "give exactly one of"),
    ({"user": {"name": "w", "password_env": "1; rm -rf"}}, "opcua.user.password_env"),
])
def test_a_broken_section_is_refused_by_key(changes, words):
    with pytest.raises(ProfileError) as exc:
        parse_profile(_doc(**changes), "unit1.yaml")
    assert words in str(exc.value) and str(exc.value).startswith("unit1.yaml: ")
    assert "hunter2" not in str(exc.value)


def test_a_read_role_given_as_a_column_is_refused():
    d = _doc()
    for s in d["signals"].values():
        s.pop("topic")
        s["column"] = s.pop("field")
    with pytest.raises(ProfileError, match="signals.speed is a column"):
        parse_profile(d)


def test_the_password_comes_from_an_owner_only_file_or_the_environment(tmp_path):
    f = tmp_path / "pw"
    f.write_text("s3cret-value\n")
    os.chmod(f, 0o600)
    assert OpcUaUser("w", password_file=f).password() == "s3cret-value"
    os.chmod(f, 0o644)
    with pytest.raises(ProfileError, match="readable by others") as exc:
        OpcUaUser("w", password_file=f).password()
    assert "s3cret" not in str(exc.value)
    os.chmod(f, 0o600)
    f.write_text("two\nlines\n")
    with pytest.raises(ProfileError, match="on one line"):
        OpcUaUser("w", password_file=f).password()
    f.write_bytes(b"two\rlines\r\n")
    with pytest.raises(ProfileError, match="on one line"):
        OpcUaUser("w", password_file=f).password()
    f.write_bytes(b"s3cret-value\r\n")
    assert OpcUaUser("w", password_file=f).password() == "s3cret-value"
    big = tmp_path / "big"
    big.write_bytes(b"x" * 5000)
    os.chmod(big, 0o600)
    with pytest.raises(ProfileError, match=r"5000 bytes, too large for a password file \(at most 4096\)"):
        OpcUaUser("w", password_file=big).password()
    with pytest.raises(ProfileError, match="cannot read"):
        OpcUaUser("w", password_file=tmp_path / "absent").password()
    with pytest.raises(ProfileError, match="is not a regular file"):
        OpcUaUser("w", password_file=tmp_path).password()
    assert OpcUaUser("w", password_env="GT_PW").password({"GT_PW": "from-env"}) == "from-env"
    with pytest.raises(ProfileError, match="GT_PW is not set"):
        OpcUaUser("w", password_env="GT_PW").password({})
    assert "s3cret" not in repr(OpcUaUser("w", password_file=f))
