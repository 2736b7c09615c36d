"""Who may reach the dashboard page, decided before anything is bound: loopback open, anything else only
with TLS and a login; the users file (PBKDF2-SHA256, owner-only) and ``gt-dashboard passwd``; the login
throttle. Nothing here listens on a socket."""
from __future__ import annotations

import base64
import hashlib
import os
import subprocess
import sys

import pytest

from gt_ident.dashboard.access import CLI, NODE, Access, check_access, is_loopback
from gt_ident.dashboard.errors import DashboardAccessError, UsersFileError
from gt_ident.dashboard.users import (MIN_ITERATIONS, Credential, Users, cookie_secret, hash_password, read_users,
                                      set_password)

pytest.importorskip("bokeh")

PASSWORD = "tiger-lily-42"


@pytest.fixture
def users(tmp_path):
    path = tmp_path / "users"
    set_password(path, "operator", PASSWORD, MIN_ITERATIONS)
    return path


@pytest.mark.parametrize("address", ["127.0.0.1", "127.0.0.2", "127.255.255.254", "::1", "[::1]", "localhost",
                                     "LocalHost "])
def test_loopback_addresses(address):
    assert is_loopback(address)


@pytest.mark.parametrize("address", ["0.0.0.0", "", "::", "10.0.0.5", "192.168.1.20", "128.0.0.1",
                                     "126.255.255.255", "fe80::1", "plant-hmi", "localhost.example.com"])
def test_addresses_others_can_reach(address):
    assert not is_loopback(address)


def test_loopback_stays_open_as_it_was():
    check_access("127.0.0.1", Access())
    check_access("127.0.0.2", Access())
    check_access("localhost", Access())


@pytest.mark.parametrize("address", ["0.0.0.0", "10.0.0.5", "", "::"])
def test_off_loopback_without_tls_and_login_is_refused_with_what_is_missing(address):
    with pytest.raises(DashboardAccessError) as exc:
        check_access(address, Access())
    msg = str(exc.value)
    assert "\n" not in msg and "not loopback" in msg
    assert "missing TLS (--certfile CERT.pem --keyfile KEY.pem) and a login (--users FILE" in msg
    assert "gt-dashboard passwd FILE USER" in msg


def test_off_loopback_without_login_is_refused(tls):
    cert, key = tls
    with pytest.raises(DashboardAccessError, match=r"0\.0\.0\.0 \(not loopback\).*missing a login \(--users FILE") \
            as exc:
        check_access("0.0.0.0", Access(certfile=str(cert), keyfile=str(key)))
    assert "missing TLS" not in str(exc.value)


def test_a_login_without_tls_is_refused_even_on_loopback(users):
    for address in ("0.0.0.0", "127.0.0.1"):
        with pytest.raises(DashboardAccessError, match="a login needs TLS.*--certfile CERT.pem"):
            check_access(address, Access(users_file=str(users)))


def test_off_loopback_with_tls_and_login_is_allowed(tls, users):
    cert, key = tls
    for address in ("0.0.0.0", "10.0.0.5", "::"):
        check_access(address, Access(certfile=str(cert), keyfile=str(key), users_file=str(users)))


def test_require_login_asks_the_same_on_loopback(tls, users):
    with pytest.raises(DashboardAccessError, match=r"127\.0\.0\.1 \(--require-login\).*missing TLS"):
        check_access("127.0.0.1", Access(require_login=True))
    cert, key = tls
    check_access("127.0.0.1", Access(certfile=str(cert), keyfile=str(key), users_file=str(users), require_login=True))


def test_the_node_s_refusal_names_its_parameters():
    with pytest.raises(DashboardAccessError) as exc:
        check_access("0.0.0.0", Access(), NODE)
    assert "-p certfile:=CERT.pem -p keyfile:=KEY.pem" in str(exc.value) and "-p users_file:=FILE" in str(exc.value)
    assert CLI.users_file not in str(exc.value)


def test_unusable_tls_files_are_refused(tls, tmp_path, certificate):
    cert, key = tls
    with pytest.raises(DashboardAccessError, match="cannot be used"):
        check_access("127.0.0.1", Access(certfile=str(tmp_path / "missing.pem")))
    with pytest.raises(DashboardAccessError, match="cannot be used"):
        check_access("127.0.0.1", Access(certfile=str(key), keyfile=str(key)))        # a key is no certificate
    with pytest.raises(DashboardAccessError, match="without its certificate"):
        check_access("127.0.0.1", Access(keyfile=str(key)))
    enc_cert, enc_key = certificate(b"secret-pass")
    with pytest.raises(DashboardAccessError, match="encrypted"):
        check_access("127.0.0.1", Access(certfile=str(enc_cert), keyfile=str(enc_key)))


def test_a_world_readable_users_file_is_refused(tls, users):
    cert, key = tls
    os.chmod(users, 0o644)
    with pytest.raises(UsersFileError, match=r"readable or writable by others \(mode 0644\).*chmod 600"):
        check_access("0.0.0.0", Access(certfile=str(cert), keyfile=str(key), users_file=str(users)))
    os.chmod(users, 0o620)
    with pytest.raises(UsersFileError, match="mode 0620"):
        read_users(users)
    with pytest.raises(UsersFileError, match="readable or writable by others"):
        set_password(users, "second", PASSWORD, MIN_ITERATIONS)        # not even to add a user
    os.chmod(users, 0o400)
    assert set(read_users(users)) == {"operator"}


def test_a_users_file_without_users_is_refused(tls, tmp_path):
    cert, key = tls
    empty = tmp_path / "empty"
    empty.write_text("# nobody yet\n")
    empty.chmod(0o600)
    with pytest.raises(UsersFileError, match="has no users"):
        check_access("0.0.0.0", Access(certfile=str(cert), keyfile=str(key), users_file=str(empty)))


def test_pbkdf2_sha256_of_a_published_vector():
    """PBKDF2-HMAC-SHA256("password", "salt", 4096 iterations, 32 bytes), the vector every implementation
    is checked against."""
    cred = Credential(4096, b"salt", bytes.fromhex("c5e478d59288c841aa530db6845c4c8d962893a001ce4e11a4963873aa98134a"))
    assert cred.matches("password") and not cred.matches("Password")
    assert hash_password("password", MIN_ITERATIONS, b"salt" * 4).digest == hashlib.pbkdf2_hmac(
        "sha256", b"password", b"salt" * 4, MIN_ITERATIONS)


def test_stored_line_format_salt_and_iterations(users):
    name, _, entry = users.read_text().strip().partition(":")
    scheme, iterations, salt, digest = entry.split("$")
    assert (name, scheme, int(iterations)) == ("operator", "pbkdf2_sha256", MIN_ITERATIONS)
    assert len(base64.b64decode(salt)) == 16 and len(base64.b64decode(digest)) == 32
    assert PASSWORD not in users.read_text()
    assert hash_password(PASSWORD, MIN_ITERATIONS).salt != hash_password(PASSWORD, MIN_ITERATIONS).salt
    assert "digest" not in repr(read_users(users)["operator"]) and "salt" not in repr(read_users(users)["operator"])
    assert Users(users).verify("operator", PASSWORD)
    assert not Users(users).verify("operator", PASSWORD + "x") and not Users(users).verify("nobody", PASSWORD)


def test_too_few_iterations_or_broken_lines_are_refused_with_the_line(tmp_path):
    with pytest.raises(UsersFileError, match="iterations 1000 < 200000"):
        hash_password(PASSWORD, 1000)
    weak = Credential(100_000, b"s" * 16, b"d" * 32)
    for text, match in ((f"op:{weak.encode()}", r":1: needs >= 200000 iterations"),
                        ("# a comment\n\nop:md5$1$2$3", r":3: not `name:pbkdf2_sha256"),
                        ("op pbkdf2_sha256$1$2$3", r":1: not `name:"),
                        (f"op:{hash_password(PASSWORD, MIN_ITERATIONS).encode()[:-8]}!!", r":1: iterations, salt"),
                        (f"op:{Credential(MIN_ITERATIONS, b's' * 16, b'd' * 32).encode()}\n"
                         f"op:{Credential(MIN_ITERATIONS, b's' * 16, b'd' * 32).encode()}", r":2: user op appears twice")):
        path = tmp_path / "u"
        path.write_text(text)
        path.chmod(0o600)
        with pytest.raises(UsersFileError, match=match):
            read_users(path)


def test_set_password_adds_and_replaces_and_keeps_the_rest(users):
    before = read_users(users)["operator"]
    assert set_password(users, "viewer@plant", "another-pass", MIN_ITERATIONS) is False
    assert set_password(users, "operator", "a-new-password", MIN_ITERATIONS) is True
    got = read_users(users)
    assert list(got) == ["operator", "viewer@plant"] and got["operator"] != before
    assert got["operator"].matches("a-new-password") and not got["operator"].matches(PASSWORD)
    assert got["operator"].fingerprint() != before.fingerprint()
    assert oct(os.stat(users).st_mode & 0o777) == "0o600"
    assert not [p for p in users.parent.iterdir() if p.name.startswith(".users.")]     # no temporary file left
    with pytest.raises(UsersFileError, match="shorter than 8"):
        set_password(users, "operator", "short")
    with pytest.raises(UsersFileError, match="user name"):
        set_password(users, "bad:name", PASSWORD)


def test_users_are_read_again_when_the_file_changes(users):
    u = Users(users)
    assert u.lookup("second") is None
    set_password(users, "second", PASSWORD, MIN_ITERATIONS)
    assert u.lookup("second") is not None and u.verify("second", PASSWORD)
    os.chmod(users, 0o644)                          # became readable by others: nobody gets in
    assert u.lookup("operator") is None and not u.verify("operator", PASSWORD)
    with pytest.raises(UsersFileError):
        u.current()


def test_cookie_secret_from_a_file_or_new(tmp_path):
    a, b = cookie_secret(), cookie_secret()
    assert len(a) == 32 and a != b
    path = tmp_path / "secret"
    path.write_bytes(b"k" * 40 + b"\n")
    path.chmod(0o600)
    assert cookie_secret(str(path)) == b"k" * 40
    path.chmod(0o640)
    with pytest.raises(UsersFileError, match=r"cookie secret file .* \(mode 0640\)"):
        cookie_secret(str(path))
    path.chmod(0o600)
    path.write_bytes(b"short")
    with pytest.raises(UsersFileError, match="5 bytes, needs >= 32"):
        cookie_secret(str(path))


def test_throttle_doubles_the_lockout_and_forgets_a_success():
    from gt_ident.dashboard.auth import Throttle

    now = [100.0]
    t = Throttle(base_s=1.0, max_keys=3, clock=lambda: now[0])
    assert t.begin("a") and not t.begin("a")                 # one attempt at a time per address
    assert t.begin("b")                                       # other addresses are not held up
    assert [t.end("a", False)] == [1.0] and t.wait_s("a") == 1.0 and not t.begin("a")
    now[0] += 1.0
    locks = []
    for _ in range(7):
        assert t.begin("a")
        locks.append(t.end("a", False))
        now[0] += locks[-1]
    assert locks == [2.0, 4.0, 8.0, 16.0, 30.0, 30.0, 30.0]
    assert t.begin("a") and t.end("a", True) == 0.0 and t.wait_s("a") == 0.0
    for k in "cdef":                                          # at most max_keys addresses are remembered
        t.begin(k)
        t.end(k, False)
    assert len(t._fails) == 3 and t.wait_s("c") == 0.0 and t.wait_s("f") == 1.0


def _passwd(args, stdin: str):
    return subprocess.run([sys.executable, "-m", "gt_ident.dashboard.cli", "passwd", *args], input=stdin,
                          capture_output=True, text=True, timeout=60)


def test_passwd_command_reads_stdin_and_writes_an_owner_only_file(tmp_path):
    path = tmp_path / "users"
    r = _passwd([str(path), "operator", "--iterations", str(MIN_ITERATIONS)], PASSWORD + "\n")
    assert r.returncode == 0, r.stderr
    assert "added operator" in r.stdout and PASSWORD not in r.stdout + r.stderr
    assert os.stat(path).st_mode & 0o777 == 0o600 and read_users(path)["operator"].matches(PASSWORD)
    r = _passwd([str(path), "operator", "--iterations", str(MIN_ITERATIONS)], "the-second-one\n")
    assert r.returncode == 0 and "set the password of operator" in r.stdout
    assert read_users(path)["operator"].matches("the-second-one")


@pytest.mark.parametrize("case", ["world-readable", "short", "few-iterations", "no-password", "bad-name"])
def test_passwd_command_refuses_with_the_reason(tmp_path, case):
    path = tmp_path / "users"
    set_password(path, "operator", PASSWORD, MIN_ITERATIONS)
    args, stdin, match = {
        "world-readable": ([str(path), "x"], PASSWORD, "chmod 600"),
        "short": ([str(path), "x"], "abc\n", "shorter than 8"),
        "few-iterations": ([str(path), "x", "--iterations", "1000"], PASSWORD, "iterations 1000 < 200000"),
        "no-password": ([str(path), "x"], "", "shorter than 8"),
        "bad-name": ([str(path), "a b"], PASSWORD, "user name"),
    }[case]
    if case == "world-readable":
        path.chmod(0o644)
    before = path.read_bytes()
    r = _passwd(args, stdin)
    assert r.returncode == 2 and match in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert path.read_bytes() == before


@pytest.mark.parametrize("extra, missing", [([], "missing TLS (--certfile CERT.pem --keyfile KEY.pem) and a login"),
                                            (["tls"], "missing a login (--users FILE")])
def test_cli_refuses_an_off_loopback_address_with_one_line(tmp_path, tls, extra, missing):
    cert, key = tls
    args = ["--certfile", str(cert), "--keyfile", str(key)] if extra else []
    r = subprocess.run([sys.executable, "-m", "gt_ident.dashboard.cli", "--bag", str(tmp_path / "not-read"),
                        "--address", "0.0.0.0", "--port", "0", *args], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gt-dashboard: refusing to serve on 0.0.0.0 (not loopback)")
    assert missing in lines[0]
