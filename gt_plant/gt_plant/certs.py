"""Application-instance certificates for the plant's OPC UA server and gt's bridge, and the trust folders
each side reads (``cryptography`` only, no asyncua).

OPC UA authenticates applications, not hosts: each side has a self-signed X.509 v3 certificate whose
SubjectAltName carries its application URI, and trusts exactly the certificates in its trust folder (no
auto-accept). `make_pki` writes a matched pair for a loopback or lab deployment:

    DIR/server_cert.der  DIR/server_key.pem            the plant server (urn:gt:plant:server)
    DIR/bridge_cert.der  DIR/bridge_key.pem            gt's bridge (urn:gt:plant:bridge)
    DIR/trusted/server_cert.der                        what the bridge trusts (the profile's opcua.trusted)
    DIR/server_trusted/bridge_cert.der                 what the server trusts

Keys are PEM PKCS8, unencrypted (a service starts unattended), owner-only (0600) in an owner-only folder
(0700); every file is written to a private temporary name first and then linked or renamed into place, so
a reader never sees half a key and an existing file is never replaced without ``force``.
"""
from __future__ import annotations

import datetime as dt
import ipaddress
import logging
import os
import re
import secrets
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import rsa
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from gt_plant.errors import CertificateError
from gt_unit.errors import FileRefused
from gt_unit.files import read_small_file

__all__ = ["CERT_SUFFIXES", "DEFAULT_HOSTNAMES", "SERVER_URI", "BRIDGE_URI", "Pki", "application_uri_of",
           "load_trusted", "make_certificate", "make_pki", "read_certificate"]

_log = logging.getLogger(__name__)

SERVER_URI = "urn:gt:plant:server"
BRIDGE_URI = "urn:gt:plant:bridge"
DEFAULT_HOSTNAMES = ("localhost", "127.0.0.1")
#: File names in a trust folder that must hold a certificate (DER or PEM); other files are skipped with a warning.
CERT_SUFFIXES = (".der", ".pem", ".crt", ".cer")
MIN_KEY_SIZE = 2048
_DNS_LABEL = re.compile(r"^(?!-)[A-Za-z0-9-]{1,63}(?<!-)$")
_MAX_CERT_BYTES = 1 << 20


@dataclass(frozen=True)
class Pki:
    """The files `make_pki` wrote: both applications' certificate and key, and each side's trust folder."""

    directory: Path
    server_cert: Path
    server_key: Path
    bridge_cert: Path
    bridge_key: Path
    trusted: Path            # folder: the server certificates the bridge trusts
    server_trusted: Path     # folder: the client certificates the server trusts


def _san_names(hostnames: Sequence[str]) -> list[x509.GeneralName]:
    """DNS names and IP addresses for the SubjectAltName; CertificateError for anything that is neither."""
    if isinstance(hostnames, str):
        hostnames = (hostnames,)
    names: list[x509.GeneralName] = []
    for h in hostnames:
        if not isinstance(h, str) or not h.strip():
            raise CertificateError(f"hostname must be a DNS name or an IP address, got {h!r}")
        h = h.strip()
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(h)))
            continue
        except ValueError:
            pass
        labels = h.rstrip(".").split(".")
        if len(h) > 253 or not all(_DNS_LABEL.match(label) for label in labels):
            raise CertificateError(f"hostname must be a DNS name or an IP address, got {h!r}")
        names.append(x509.DNSName(h.rstrip(".").lower()))
    return names


def _build(key: rsa.RSAPrivateKey, common_name: str, application_uri: str, hostnames: Sequence[str],
           days: int) -> x509.Certificate:
    """A self-signed OPC UA application-instance certificate (Part 6, 6.2.2: URI in the SAN, the key usages
    asyncua's validator and other stacks check, server and client authentication)."""
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name),
                      x509.NameAttribute(NameOID.ORGANIZATION_NAME, "gt")])
    now = dt.datetime.now(dt.timezone.utc)
    pub = key.public_key()
    return (
        x509.CertificateBuilder()
        .subject_name(name).issuer_name(name).public_key(pub)
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))        # tolerate a little clock skew
        .not_valid_after(now + dt.timedelta(days=days))
        .add_extension(x509.SubjectAlternativeName(
            [x509.UniformResourceIdentifier(application_uri), *_san_names(hostnames)]), critical=False)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.KeyUsage(digital_signature=True, content_commitment=True, key_encipherment=True,
                                     data_encipherment=True, key_agreement=False, key_cert_sign=False,
                                     crl_sign=False, encipher_only=False, decipher_only=False), critical=True)
        .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
                       critical=False)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(pub), critical=False)
        .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(pub), critical=False)
        .sign(key, hashes.SHA256())
    )


def _write(path: Path, data: bytes, mode: int, force: bool) -> None:
    """Write ``data`` to ``path`` with ``mode``: to a fresh private name (O_CREAT|O_EXCL, never through a
    link), then linked into place (fails if ``path`` exists) or, with ``force``, renamed over it."""
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o600)
    except OSError as exc:
        raise CertificateError(f"cannot write {path}: {exc.strerror}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), mode)          # exactly this mode, whatever the umask
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        if force:
            os.replace(tmp, path)
        else:
            os.link(tmp, path)
    except FileExistsError:
        raise CertificateError(f"{path} exists (give force to replace it)") from None
    except OSError as exc:
        raise CertificateError(f"cannot write {path}: {exc.strerror}") from None
    finally:
        tmp.unlink(missing_ok=True)


def _refuse_existing(paths: Sequence[Path], force: bool) -> None:
    if force:
        return
    for p in paths:
        if p.exists() or p.is_symlink():
            raise CertificateError(f"{p} exists (give force to replace it)")


def make_certificate(cert_path: Path, key_path: Path, common_name: str, application_uri: str,
                     hostnames: Sequence[str] = DEFAULT_HOSTNAMES, days: int = 3650, key_size: int = 2048,
                     *, force: bool = False) -> None:
    """Write a new RSA key (``key_path``: PEM PKCS8, unencrypted, mode 0600) and its self-signed OPC UA
    application-instance certificate (``cert_path``: DER, mode 0644) for ``application_uri`` and the
    ``hostnames`` (DNS names and IP addresses). Existing files are refused unless ``force``; the folders
    must exist. CertificateError says which argument or file and why."""
    cert_path, key_path = Path(cert_path), Path(key_path)
    if not isinstance(common_name, str) or not common_name.strip() or len(common_name) > 64:
        raise CertificateError(f"common_name must be 1..64 characters, got {common_name!r}")
    if not isinstance(application_uri, str) or not re.match(r"^[A-Za-z][A-Za-z0-9+.-]*:\S+$", application_uri):
        raise CertificateError(f"application_uri must be a URI such as urn:gt:plant:server, got {application_uri!r}")
    if isinstance(days, bool) or not isinstance(days, int) or not 1 <= days <= 36500:
        raise CertificateError(f"days must be an integer in 1..36500, got {days!r}")
    if isinstance(key_size, bool) or not isinstance(key_size, int) or key_size < MIN_KEY_SIZE or key_size > 8192:
        raise CertificateError(f"key_size must be {MIN_KEY_SIZE}..8192 bits, got {key_size!r}")
    if cert_path == key_path:
        raise CertificateError(f"certificate and key must be two files, got {cert_path} twice")
    _san_names(hostnames)                              # refuse a bad hostname before generating a key
    _refuse_existing((cert_path, key_path), force)
    key = rsa.generate_private_key(public_exponent=65537, key_size=key_size)
    cert = _build(key, common_name.strip(), application_uri, hostnames, days)
    pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                            serialization.NoEncryption())
    _write(key_path, pem, 0o600, force)
    _write(cert_path, cert.public_bytes(serialization.Encoding.DER), 0o644, force)


def _private_dir(path: Path) -> None:
    """Create ``path`` (and its parents) or take the existing folder; either way mode 0700."""
    try:
        if path.exists() and not path.is_dir():
            raise CertificateError(f"{path} is not a directory")
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
        os.chmod(path, 0o700)
    except OSError as exc:
        raise CertificateError(f"cannot use directory {path}: {exc.strerror}") from None


def make_pki(directory: Path, hostnames: Sequence[str] = DEFAULT_HOSTNAMES, force: bool = False, *,
             days: int = 3650, key_size: int = 2048) -> Pki:
    """Write the server's and the bridge's certificates and keys and each side's trust folder under
    ``directory`` (see the module docstring); nothing is written when a file exists and not ``force``."""
    d = Path(directory).expanduser()
    pki = Pki(d, d / "server_cert.der", d / "server_key.pem", d / "bridge_cert.der", d / "bridge_key.pem",
              d / "trusted", d / "server_trusted")
    trusted_server = pki.trusted / "server_cert.der"
    trusted_bridge = pki.server_trusted / "bridge_cert.der"
    _san_names(hostnames)
    _refuse_existing((pki.server_cert, pki.server_key, pki.bridge_cert, pki.bridge_key, trusted_server,
                      trusted_bridge), force)
    for folder in (d, pki.trusted, pki.server_trusted):
        _private_dir(folder)
    make_certificate(pki.server_cert, pki.server_key, "gt plant server", SERVER_URI, hostnames, days, key_size,
                     force=force)
    make_certificate(pki.bridge_cert, pki.bridge_key, "gt bridge", BRIDGE_URI, hostnames, days, key_size,
                     force=force)
    _write(trusted_server, pki.server_cert.read_bytes(), 0o644, force)
    _write(trusted_bridge, pki.bridge_cert.read_bytes(), 0o644, force)
    return pki


def _parse(data: bytes, path: Path) -> x509.Certificate:
    try:
        if data.lstrip().startswith(b"-----BEGIN"):
            return x509.load_pem_x509_certificate(data)
        return x509.load_der_x509_certificate(data)
    except ValueError:
        raise CertificateError(f"{path} is not an X.509 certificate (DER or PEM)") from None


def read_certificate(path: Path) -> x509.Certificate:
    """The certificate in ``path`` (DER or PEM); CertificateError when missing, unreadable or not one."""
    path = Path(path)
    try:
        return _parse(read_small_file(path, "certificate", _MAX_CERT_BYTES), path)
    except FileRefused as exc:
        raise CertificateError(str(exc)) from None


def application_uri_of(cert: x509.Certificate | Path) -> str:
    """The application URI in a certificate's SubjectAltName (what the peer checks against the
    application description); CertificateError when it has none."""
    c = cert if isinstance(cert, x509.Certificate) else read_certificate(cert)
    try:
        uris = c.extensions.get_extension_for_class(x509.SubjectAlternativeName).value.get_values_for_type(
            x509.UniformResourceIdentifier)
    except x509.ExtensionNotFound:
        uris = []
    if not uris:
        where = "" if isinstance(cert, x509.Certificate) else f" {cert}"
        raise CertificateError(f"certificate{where} has no application URI in its SubjectAltName")
    return uris[0]


def load_trusted(folder: Path) -> tuple[x509.Certificate, ...]:
    """Every certificate in the trust folder ``folder`` (not its subfolders), in name order.

    A file named like a certificate (`CERT_SUFFIXES`) that is not one is a CertificateError naming it: a
    trust list that cannot be read whole is a broken configuration, not a smaller trust list. Other files
    (a README, a CRL folder's neighbour) are skipped with a warning. A folder with no certificate trusts
    nobody, and every connection would be refused: CertificateError too."""
    folder = Path(folder)
    if not folder.is_dir():
        raise CertificateError(f"trust folder {folder} is missing or not a directory")
    certs: list[x509.Certificate] = []
    try:
        entries = sorted(folder.iterdir())
    except OSError as exc:
        raise CertificateError(f"cannot read trust folder {folder}: {exc.strerror}") from None
    for p in entries:
        if not p.is_file():
            continue
        if p.suffix.lower() not in CERT_SUFFIXES:
            _log.warning("trust folder %s: skipping %s (not named *.der, *.pem, *.crt or *.cer)", folder, p.name)
            continue
        certs.append(read_certificate(p))
    if not certs:
        raise CertificateError(f"trust folder {folder} holds no certificate, so every peer would be refused")
    return tuple(certs)


def file_mode(path: Path) -> int:
    """The permission bits of ``path`` (e.g. 0o600), for checks and tests."""
    return stat.S_IMODE(Path(path).stat().st_mode)
