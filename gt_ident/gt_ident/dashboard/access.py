"""Who may reach the dashboard page: on loopback it is open, off loopback it needs TLS and a login (core).

A page bound to loopback (127.0.0.0/8, ::1, ``localhost``) can only be opened from the machine itself, so
it is served as it always was: plain HTTP, no login. Any other address (a plant-network address, ``0.0.0.0``,
``::``, a host name) can be reached by others, and the page then shows a running unit to whoever finds the
port: it is served only over TLS and only to a user who logged in with a password of the users file.
`check_access` makes that decision before anything is bound, and its refusal is one line that says what is
missing and how to give it, in the words of the caller (`CLI` flags or `NODE` parameters).
"""
from __future__ import annotations

import ipaddress
import ssl
from dataclasses import dataclass

from gt_ident.dashboard.errors import DashboardAccessError, UsersFileError
from gt_ident.dashboard.users import cookie_secret, read_users

__all__ = ["Access", "CLI", "NODE", "Spelling", "check_access", "is_loopback"]


@dataclass(frozen=True)
class Access:
    """How the page is protected. Empty paths: not given. ``require_login``: TLS and a login even on
    loopback. ``failure_delay_s``: how long a failed login waits before its answer (and the first lockout
    of its client address; later ones double, up to 30 s)."""

    certfile: str = ""
    keyfile: str = ""
    users_file: str = ""
    cookie_secret_file: str = ""
    require_login: bool = False
    failure_delay_s: float = 1.0

    @property
    def tls(self) -> bool:
        return bool(self.certfile)

    @property
    def login(self) -> bool:
        return bool(self.users_file)


@dataclass(frozen=True)
class Spelling:
    """How a caller names the settings in a refusal (command-line flags or node parameters)."""

    certfile: str
    keyfile: str
    users_file: str
    cookie_secret_file: str
    require_login: str


CLI = Spelling("--certfile CERT.pem", "--keyfile KEY.pem", "--users FILE", "--cookie-secret-file",
               "--require-login")
NODE = Spelling("-p certfile:=CERT.pem", "-p keyfile:=KEY.pem", "-p users_file:=FILE", "cookie_secret_file",
                "require_login")


def is_loopback(address: str) -> bool:
    """True for an address only this machine can reach: 127.0.0.0/8, ::1 or ``localhost``. Anything else
    (``0.0.0.0``, ``::``, ``""`` = every interface, another host name) counts as reachable from elsewhere."""
    a = address.strip().lower()
    if a == "localhost":
        return True
    if a.startswith("[") and a.endswith("]"):
        a = a[1:-1]
    try:
        return ipaddress.ip_address(a).is_loopback
    except ValueError:
        return False


def check_access(address: str, access: Access, names: Spelling = CLI) -> None:
    """Raise `DashboardAccessError` (one line) unless the page may be served on ``address`` as ``access``
    says; also checks that the given files can be used: the certificate and key load (a key with a
    passphrase is refused: nobody could type it into a node), the users file is owner-only, well formed
    and names a user, the cookie secret file is owner-only and long enough."""
    if access.keyfile and not access.certfile:
        raise DashboardAccessError(f"a key without its certificate: give {names.certfile} too")
    if access.cookie_secret_file and not access.login:
        raise DashboardAccessError(f"{names.cookie_secret_file} without a login: give {names.users_file} too")
    if access.login and not access.tls:
        raise DashboardAccessError(f"a login needs TLS (the password would cross the network in clear): give "
                                   f"{names.certfile} and {names.keyfile}")
    off = not is_loopback(address)
    if off or access.require_login:
        missing = ([] if access.tls else [f"TLS ({names.certfile} {names.keyfile})"]) + (
            [] if access.login else [f"a login ({names.users_file}; add users with `gt-dashboard passwd FILE USER`)"])
        if missing:
            where = f"{address or 'every interface'} ({'not loopback' if off else names.require_login})"
            raise DashboardAccessError(f"refusing to serve on {where} without TLS and a login: missing "
                                       f"{' and '.join(missing)} (docs/guides/dashboard.md)")
    if access.tls:
        _check_certificate(access.certfile, access.keyfile)
    if access.login:
        if not read_users(access.users_file):
            raise UsersFileError(f"users file {access.users_file} has no users: add one with `gt-dashboard passwd "
                                 f"{access.users_file} USER`")
        cookie_secret(access.cookie_secret_file)


def _no_passphrase() -> bytes:
    raise DashboardAccessError("the TLS key is encrypted (give a key without a passphrase, readable by its "
                               "owner only)")


def _check_certificate(certfile: str, keyfile: str) -> None:
    ctx = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
    try:
        ctx.load_cert_chain(certfile=certfile, keyfile=keyfile or None, password=_no_passphrase)
    except DashboardAccessError:
        raise
    except (OSError, ssl.SSLError) as exc:
        raise DashboardAccessError(f"TLS certificate {certfile}" + (f" / key {keyfile}" if keyfile else "")
                                   + f" cannot be used: {exc}") from None
