"""Fixtures of the dashboard tests: a TLS certificate for 127.0.0.1 / localhost made on the spot."""
from __future__ import annotations

import datetime as dt
import ipaddress
from pathlib import Path

import pytest


def make_certificate(folder: Path, passphrase: bytes | None = None) -> tuple[Path, Path]:
    """A self-signed P-256 certificate for localhost and 127.0.0.1 (valid a day) and its key (mode 0600,
    encrypted with ``passphrase`` if given): ``(cert.pem, key.pem)`` in ``folder``."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "localhost")])
    now = dt.datetime.now(dt.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name).public_key(key.public_key())
            .serial_number(x509.random_serial_number()).not_valid_before(now - dt.timedelta(minutes=5))
            .not_valid_after(now + dt.timedelta(days=1))
            .add_extension(x509.SubjectAlternativeName([x509.DNSName("localhost"),
                                                        x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
                           critical=False)
            .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
            .sign(key, hashes.SHA256()))
    suffix = "-enc" if passphrase else ""
    cert_path, key_path = folder / f"cert{suffix}.pem", folder / f"key{suffix}.pem"
    cert_path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    enc = serialization.BestAvailableEncryption(passphrase) if passphrase else serialization.NoEncryption()
    key_path.write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, enc))
    key_path.chmod(0o600)
    return cert_path, key_path


@pytest.fixture(scope="module")
def tls(tmp_path_factory) -> tuple[Path, Path]:
    pytest.importorskip("cryptography")
    return make_certificate(tmp_path_factory.mktemp("tls"))


@pytest.fixture
def certificate(tmp_path):
    """``certificate(passphrase=None)``: a certificate and key of its own in the test's folder."""
    pytest.importorskip("cryptography")
    return lambda passphrase=None: make_certificate(tmp_path, passphrase)
