"""gt_plant.certs and ``gt-plant certs``: what OPC UA needs in an application-instance certificate, owner-only
keys and folders, no silent overwrite, trust folders that are read whole or refused."""
from __future__ import annotations

import asyncio
import datetime as dt
import ipaddress
import logging
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from asyncua import ua
from asyncua.common.utils import ServiceError
from asyncua.crypto.validator import CertificateValidator, CertificateValidatorOptions
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import rsa
from cryptography.x509.oid import ExtendedKeyUsageOID

from gt_plant import cli
from gt_plant.certs import (BRIDGE_URI, SERVER_URI, application_uri_of, file_mode, load_trusted, make_certificate,
                            make_pki, read_certificate)
from gt_plant.errors import CertificateError

ROOT = Path(__file__).resolve().parents[2]


def _ext(cert: x509.Certificate, cls):
    return cert.extensions.get_extension_for_class(cls)


def test_make_pki_writes_owner_only_keys_and_folders_and_matching_trust_copies(pki):
    assert file_mode(pki.directory) == 0o700
    assert file_mode(pki.trusted) == 0o700 and file_mode(pki.server_trusted) == 0o700
    assert file_mode(pki.server_key) == 0o600 and file_mode(pki.bridge_key) == 0o600
    assert file_mode(pki.server_cert) == 0o644 and file_mode(pki.bridge_cert) == 0o644
    assert (pki.trusted / "server_cert.der").read_bytes() == pki.server_cert.read_bytes()
    assert (pki.server_trusted / "bridge_cert.der").read_bytes() == pki.bridge_cert.read_bytes()
    assert sorted(p.name for p in pki.directory.iterdir()) == [
        "bridge_cert.der", "bridge_key.pem", "server_cert.der", "server_key.pem", "server_trusted", "trusted"]
    assert [p.name for p in pki.trusted.iterdir()] == ["server_cert.der"]      # no temporary file left behind


def test_certificates_carry_what_opc_ua_requires(pki):
    for cert_path, key_path, uri in ((pki.server_cert, pki.server_key, SERVER_URI),
                                     (pki.bridge_cert, pki.bridge_key, BRIDGE_URI)):
        der = cert_path.read_bytes()
        cert = x509.load_der_x509_certificate(der)                     # DER, as OPC UA exchanges it
        assert cert.version is x509.Version.v3
        san = _ext(cert, x509.SubjectAlternativeName).value
        assert san.get_values_for_type(x509.UniformResourceIdentifier) == [uri]
        assert san.get_values_for_type(x509.DNSName) == ["localhost"]
        assert san.get_values_for_type(x509.IPAddress) == [ipaddress.ip_address("127.0.0.1")]
        assert application_uri_of(cert_path) == uri
        bc = _ext(cert, x509.BasicConstraints)
        assert bc.critical and bc.value.ca is False
        ku = _ext(cert, x509.KeyUsage)
        assert ku.critical
        assert (ku.value.digital_signature, ku.value.content_commitment, ku.value.key_encipherment,
                ku.value.data_encipherment, ku.value.key_cert_sign) == (True, True, True, True, False)
        eku = _ext(cert, x509.ExtendedKeyUsage).value
        assert set(eku) == {ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH}
        ski = _ext(cert, x509.SubjectKeyIdentifier).value
        assert _ext(cert, x509.AuthorityKeyIdentifier).value.key_identifier == ski.digest
        assert isinstance(cert.signature_hash_algorithm, hashes.SHA256)
        assert cert.issuer == cert.subject                              # self-signed
        cert.verify_directly_issued_by(cert)
        days = (cert.not_valid_after_utc - cert.not_valid_before_utc).total_seconds() / 86400
        assert 3650 <= days <= 3650.01
        pem = key_path.read_bytes()
        assert pem.startswith(b"-----BEGIN PRIVATE KEY-----")           # PKCS8, not encrypted
        key = serialization.load_pem_private_key(pem, password=None)
        assert key.key_size == 2048
        assert key.public_key().public_numbers() == cert.public_key().public_numbers()


@pytest.mark.parametrize("peer, app_type, uri", [
    (CertificateValidatorOptions.PEER_SERVER, ua.ApplicationType.Server, SERVER_URI),
    (CertificateValidatorOptions.PEER_CLIENT, ua.ApplicationType.Client, BRIDGE_URI)])
def test_asyncua_extended_validation_accepts_the_certificates(pki, peer, app_type, uri):
    cert = read_certificate(pki.server_cert if uri == SERVER_URI else pki.bridge_cert)
    app = ua.ApplicationDescription(ApplicationUri=uri, ApplicationType=app_type)
    validator = CertificateValidator(CertificateValidatorOptions.EXT_VALIDATION | peer)
    asyncio.run(asyncio.wait_for(validator.validate(cert, app), 5))
    wrong = ua.ApplicationDescription(ApplicationUri="urn:someone:else", ApplicationType=app_type)
    with pytest.raises(ServiceError) as err:
        asyncio.run(asyncio.wait_for(validator.validate(cert, wrong), 5))
    assert err.value.code == ua.StatusCodes.BadCertificateUriInvalid


def test_hostnames_go_into_the_san_as_dns_names_and_ip_addresses(tmp_path):
    c, k = tmp_path / "c.der", tmp_path / "k.pem"
    make_certificate(c, k, "unit 7", "urn:gt:plant:unit7", ("Plant-01.example.com", "10.0.0.5", "::1"), days=30)
    san = _ext(read_certificate(c), x509.SubjectAlternativeName).value
    assert san.get_values_for_type(x509.DNSName) == ["plant-01.example.com"]
    assert san.get_values_for_type(x509.IPAddress) == [ipaddress.ip_address("10.0.0.5"), ipaddress.ip_address("::1")]
    cert = read_certificate(c)
    assert (cert.not_valid_after_utc - dt.datetime.now(dt.timezone.utc)).days in (29, 30)


def test_an_existing_file_is_refused_without_force_and_nothing_is_written(tmp_path, pki):
    d = tmp_path / "certs"
    d.mkdir()
    (d / "bridge_key.pem").write_text("keep me")
    with pytest.raises(CertificateError, match=r"bridge_key\.pem exists"):
        make_pki(d)
    assert sorted(p.name for p in d.iterdir()) == ["bridge_key.pem"]
    assert (d / "bridge_key.pem").read_text() == "keep me"
    with pytest.raises(CertificateError, match=r"server_cert\.der exists"):
        make_pki(pki.directory)                               # the session's certificates stay as they are
    c = tmp_path / "c.der"
    c.write_bytes(b"old")
    with pytest.raises(CertificateError, match=r"c\.der exists"):
        make_certificate(c, tmp_path / "k.pem", "x", "urn:x")
    assert c.read_bytes() == b"old" and not (tmp_path / "k.pem").exists()


def test_force_replaces_every_file_with_a_new_key(tmp_path):
    first = make_pki(tmp_path / "certs")
    old = {p: p.read_bytes() for p in (first.server_cert, first.server_key, first.bridge_cert, first.bridge_key)}
    again = make_pki(tmp_path / "certs", force=True)
    assert again == first
    assert all(p.read_bytes() != data for p, data in old.items())
    assert (again.trusted / "server_cert.der").read_bytes() == again.server_cert.read_bytes()
    assert file_mode(again.server_key) == 0o600


def test_modes_hold_whatever_the_umask_and_an_open_folder_is_closed(tmp_path):
    d = tmp_path / "open"
    d.mkdir(mode=0o755)
    d.chmod(0o755)
    old = os.umask(0)
    try:
        pki = make_pki(d)
    finally:
        os.umask(old)
    assert file_mode(d) == 0o700 and file_mode(pki.bridge_key) == 0o600 and file_mode(pki.trusted) == 0o700


@pytest.mark.parametrize("kwargs, match", [
    ({"hostnames": ("bad host!",)}, "hostname must be a DNS name or an IP address"),
    ({"hostnames": ("",)}, "hostname must be"),
    ({"key_size": 1024}, "key_size must be 2048..8192"),
    ({"days": 0}, "days must be an integer"),
    ({"application_uri": "not a uri"}, "application_uri must be a URI"),
    ({"common_name": ""}, "common_name must be"),
])
def test_bad_arguments_are_refused_before_any_file_is_written(tmp_path, kwargs, match):
    args = {"common_name": "x", "application_uri": "urn:x", **kwargs}
    with pytest.raises(CertificateError, match=match):
        make_certificate(tmp_path / "c.der", tmp_path / "k.pem", **args)
    assert list(tmp_path.iterdir()) == []


def test_a_directory_that_cannot_be_used_is_refused(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(CertificateError, match="cannot use directory .*file/certs"):
        make_pki(f / "certs")
    with pytest.raises(CertificateError, match="is not a directory"):
        make_pki(f)


def test_load_trusted_reads_der_and_pem_and_skips_other_files_with_a_warning(tmp_path, pki, stranger_pki, caplog):
    d = tmp_path / "trusted"
    d.mkdir()
    (d / "a.der").write_bytes(pki.server_cert.read_bytes())
    pem = read_certificate(stranger_pki.server_cert).public_bytes(serialization.Encoding.PEM)
    (d / "b.pem").write_bytes(pem)
    (d / "README.txt").write_text("the plant's certificates")
    (d / "sub").mkdir()
    with caplog.at_level(logging.WARNING, logger="gt_plant.certs"):
        certs = load_trusted(d)
    assert [application_uri_of(c) for c in certs] == [SERVER_URI, SERVER_URI]
    assert certs[1] == read_certificate(stranger_pki.server_cert)
    assert [r.getMessage() for r in caplog.records] == [
        f"trust folder {d}: skipping README.txt (not named *.der, *.pem, *.crt or *.cer)"]


def test_a_trust_folder_with_garbage_or_no_certificate_is_refused(tmp_path, pki):
    d = tmp_path / "trusted"
    d.mkdir()
    with pytest.raises(CertificateError, match="holds no certificate, so every peer would be refused"):
        load_trusted(d)
    (d / "server_cert.der").write_bytes(pki.server_cert.read_bytes())
    (d / "junk.der").write_bytes(b"\x30\x82 not a certificate")
    with pytest.raises(CertificateError, match=r"junk\.der is not an X\.509 certificate"):
        load_trusted(d)
    with pytest.raises(CertificateError, match="missing or not a directory"):
        load_trusted(tmp_path / "nowhere")
    with pytest.raises(CertificateError, match=r"cannot read certificate .*nowhere\.der: No such file"):
        read_certificate(tmp_path / "nowhere.der")
    with pytest.raises(CertificateError, match=r"certificate .* is not a regular file"):
        read_certificate(tmp_path)


def test_a_certificate_without_an_application_uri_is_refused(tmp_path):
    key = rsa.generate_private_key(public_exponent=65537, key_size=2048)
    name = x509.Name([x509.NameAttribute(x509.NameOID.COMMON_NAME, "plain")])
    now = dt.datetime.now(dt.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name).public_key(key.public_key())
            .serial_number(1).not_valid_before(now).not_valid_after(now + dt.timedelta(days=1))
            .sign(key, hashes.SHA256()))
    p = tmp_path / "plain.der"
    p.write_bytes(cert.public_bytes(serialization.Encoding.DER))
    with pytest.raises(CertificateError, match="has no application URI"):
        application_uri_of(p)


def test_cli_writes_the_pki_and_exits_0(tmp_path, capsys):
    assert cli.main(["certs", str(tmp_path / "c"), "--hostname", "plant.example", "--hostname", "10.1.2.3"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"wrote {tmp_path / 'c'}:") and "plant.example, 10.1.2.3" in out
    san = _ext(read_certificate(tmp_path / "c" / "server_cert.der"), x509.SubjectAlternativeName).value
    assert san.get_values_for_type(x509.DNSName) == ["plant.example"]
    assert file_mode(tmp_path / "c" / "bridge_key.pem") == 0o600
    assert cli.main(["certs", str(tmp_path / "c"), "--force"]) == 0


@pytest.mark.parametrize("make_args, match", [
    (lambda t: ["certs", str(t / "file" / "c")], "cannot use directory"),
    (lambda t: ["certs", str(t / "done")], r"server_cert\.der exists \(give force to replace it\)"),
    (lambda t: ["certs", str(t / "c"), "--hostname", "no such host!"], "hostname must be"),
])
def test_cli_exits_2_with_one_line_on_a_bad_directory(tmp_path, capsys, make_args, match):
    (tmp_path / "file").write_text("x")
    make_pki(tmp_path / "done")
    capsys.readouterr()
    assert cli.main(make_args(tmp_path)) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("gt-plant: error: "), captured.err
    assert captured.out == ""
    assert re.search(match, lines[0])


def test_cli_as_a_process_prints_no_traceback(tmp_path):
    (tmp_path / "file").write_text("x")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT / "gt_plant"), str(ROOT / "gt_unit"), os.environ.get("PYTHONPATH", "")])}
    p = subprocess.run([sys.executable, "-m", "gt_plant.cli", "certs", str(tmp_path / "file")],
                       capture_output=True, text=True, timeout=60, env=env)
    assert p.returncode == 2
    assert p.stderr.splitlines() == [f"gt-plant: error: {tmp_path / 'file'} is not a directory"]
