"""`gt_sim.plant_setup`: an emulated unit's folder -- certificates that trust each other, owner-only secrets, the
emulator's users and the two profiles (with and without the command path) -- loads as the emulator and the bridge
read it, and an existing folder is not overwritten without --force."""
from __future__ import annotations

import stat

from gt_plant.certs import application_uri_of, read_certificate
from gt_plant.security import load_users
from gt_sim.plant_setup import main, make_emulated_unit
from gt_unit.profile import load_profile


def _mode(p) -> int:
    return stat.S_IMODE(p.stat().st_mode)


def test_the_folder_loads_as_the_emulator_and_the_bridge_read_it(tmp_path):
    u = make_emulated_unit(tmp_path / "unit", port=48123)
    o = load_profile(u.profile).opcua
    assert o.endpoint == "opc.tcp://127.0.0.1:48123/gt/gt_sim" == u.endpoint
    assert o.certificate == u.pki.bridge_cert and o.private_key == u.pki.bridge_key and o.trusted == u.pki.trusted
    assert o.writes and o.user.name == "gt-writer" and o.user.password() == u.password()
    mon = load_profile(u.monitor_profile).opcua
    assert not mon.writes and mon.user.name == "gt-reader" and mon.user.password() == u.password(reader=True)
    assert dict(mon.read) == dict(o.read) and not mon.export and o.export
    assert o.export["message"] == "ns=2;s=gt_sim.Gt.ValveMessage"
    users = {x.name: x for x in load_users(u.users)}
    assert users["gt-writer"].can_write and not users["gt-reader"].can_write
    assert u.password() != u.password(reader=True) and len(u.password()) >= 24
    # each side trusts exactly the other's certificate
    assert [p.name for p in u.pki.trusted.iterdir()] == ["server_cert.der"]
    assert application_uri_of(read_certificate(next(u.pki.server_trusted.iterdir()))) == "urn:gt:plant:bridge"
    for p in (u.writer_password_file, u.reader_password_file, u.users, u.profile, u.pki.bridge_key):
        assert _mode(p) == 0o600, p
    assert _mode(u.directory) == 0o700 and _mode(u.directory / "secrets") == 0o700
    # no password in anything but the secrets
    for p in (u.profile, u.monitor_profile, u.users):
        assert u.password() not in p.read_text() and u.password(reader=True) not in p.read_text()


def test_an_existing_unit_is_not_overwritten_without_force(tmp_path, capsys):
    u = make_emulated_unit(tmp_path / "unit")
    before = u.password()
    assert main([str(tmp_path / "unit")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gt-opcua-plant-setup: error: ") and "exists" in err and len(err.splitlines()) == 1
    assert u.password() == before
    assert main([str(tmp_path / "unit"), "--force", "--port", "4999"]) == 0
    assert u.password() != before and load_profile(u.profile).opcua.endpoint.endswith(":4999/gt/gt_sim")
    assert main([str(tmp_path / "u2"), "--port", "70000"]) == 2
