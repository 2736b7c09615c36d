"""The dashboard's users file: who may log in to a page served off loopback (core, standard library only).

One user a line, ``name:pbkdf2_sha256$ITERATIONS$SALT$HASH`` (salt and hash base64), blank lines and ``#``
comments allowed. A password is stored as PBKDF2-HMAC-SHA256 with a random 16-byte salt of its own and at
least `MIN_ITERATIONS` iterations (`DEFAULT_ITERATIONS` for new ones), and checked with
``hmac.compare_digest``; an unknown name costs the same hashing as a known one, so the answer's time does not
tell which names exist. The file must be readable by its owner only (no group or other bits): one that others
can read hands them the hashes to guess at offline, and is refused. ``gt-dashboard passwd FILE USER`` adds or
replaces a user (`set_password`), writing the file anew with mode 0600.
"""
from __future__ import annotations

import base64
import functools
import hashlib
import hmac
import os
import re
import secrets
import stat
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from gt_ident.dashboard.errors import UsersFileError

__all__ = ["DEFAULT_ITERATIONS", "MIN_ITERATIONS", "MIN_PASSWORD", "Credential", "Users", "check_owner_only",
           "cookie_secret", "hash_password", "read_users", "set_password"]

SCHEME = "pbkdf2_sha256"
MIN_ITERATIONS = 200_000
DEFAULT_ITERATIONS = 600_000
MIN_PASSWORD = 8
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._@-]{0,63}")


@dataclass(frozen=True)
class Credential:
    """One user's stored password: PBKDF2-HMAC-SHA256 ``iterations``, ``salt`` and ``digest`` (never shown)."""

    iterations: int
    salt: bytes = field(repr=False)
    digest: bytes = field(repr=False)

    def matches(self, password: str) -> bool:
        got = hashlib.pbkdf2_hmac("sha256", password.encode(), self.salt, self.iterations)
        return hmac.compare_digest(got, self.digest)

    def encode(self) -> str:
        b64 = base64.b64encode
        return f"{SCHEME}${self.iterations}${b64(self.salt).decode()}${b64(self.digest).decode()}"

    def fingerprint(self) -> str:
        """A short digest of the stored entry: a login cookie carries it, so a changed password or a removed
        user ends the sessions the old one opened."""
        return hashlib.sha256(self.encode().encode()).hexdigest()[:16]


def hash_password(password: str, iterations: int = DEFAULT_ITERATIONS, salt: bytes | None = None) -> Credential:
    if iterations < MIN_ITERATIONS:
        raise UsersFileError(f"PBKDF2 iterations {iterations} < {MIN_ITERATIONS}")
    salt = secrets.token_bytes(16) if salt is None else salt
    return Credential(iterations, salt, hashlib.pbkdf2_hmac("sha256", password.encode(), salt, iterations))


@functools.cache
def _dummy() -> Credential:
    """What an unknown name is checked against (made once, on the first login that needs it)."""
    return hash_password("not a password of anyone", DEFAULT_ITERATIONS, b"\0" * 16)


def check_owner_only(path: str | Path, what: str = "users file") -> os.stat_result:
    """The file's stat, if it is a regular file no one but its owner may read or write; else `UsersFileError`."""
    try:
        st = os.stat(path)
    except OSError as exc:
        raise UsersFileError(f"{what} {path}: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise UsersFileError(f"{what} {path}: not a regular file")
    if st.st_mode & 0o077:
        raise UsersFileError(f"{what} {path} is readable or writable by others (mode {stat.S_IMODE(st.st_mode):04o}):"
                             f" make it owner-only with `chmod 600 {path}`")
    return st


def _parse(line: str, where: str) -> tuple[str, Credential]:
    name, sep, rest = line.partition(":")
    parts = rest.split("$")
    if not sep or not NAME.fullmatch(name) or len(parts) != 4 or parts[0] != SCHEME:
        raise UsersFileError(f"{where}: not `name:{SCHEME}$ITERATIONS$SALT$HASH`")
    try:
        cred = Credential(int(parts[1]), base64.b64decode(parts[2], validate=True),
                          base64.b64decode(parts[3], validate=True))
    except ValueError:
        raise UsersFileError(f"{where}: iterations, salt or hash unreadable") from None
    if cred.iterations < MIN_ITERATIONS or len(cred.salt) < 16 or len(cred.digest) != 32:
        raise UsersFileError(f"{where}: needs >= {MIN_ITERATIONS} iterations, a salt of >= 16 bytes and a "
                             f"32-byte hash (set the password again with `gt-dashboard passwd`)")
    return name, cred


def read_users(path: str | Path) -> dict[str, Credential]:
    """The users of an owner-only users file (`UsersFileError` names the file and line of what is wrong)."""
    check_owner_only(path)
    users: dict[str, Credential] = {}
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise UsersFileError(f"users file {path}: cannot be read ({exc.__class__.__name__})") from None
    for k, line in enumerate(text.splitlines(), 1):
        if line.strip() and not line.lstrip().startswith("#"):
            name, cred = _parse(line.strip(), f"{path}:{k}")
            if name in users:
                raise UsersFileError(f"{path}:{k}: user {name} appears twice")
            users[name] = cred
    return users


def cookie_secret(path: str = "") -> bytes:
    """The key that signs login cookies: from an owner-only file (at least 32 bytes; logins then survive a
    restart), or new random bytes for this process (a restart logs everyone out)."""
    if not path:
        return secrets.token_bytes(32)
    check_owner_only(path, "cookie secret file")
    try:
        key = Path(path).read_bytes().strip()
    except OSError as exc:
        raise UsersFileError(f"cookie secret file {path}: {exc.strerror}") from None
    if len(key) < 32:
        raise UsersFileError(f"cookie secret file {path}: {len(key)} bytes, needs >= 32 (e.g. `head -c 48 "
                             f"/dev/urandom | base64 > {path}` with umask 077)")
    return key


class Users:
    """The users file as the server sees it: read again when it changes (a user added, a password set), so
    no restart is needed; a file that became unusable (e.g. readable by others) lets nobody in."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._key: tuple[int, ...] | None = None
        self._users: dict[str, Credential] = {}
        self._load()

    def _load(self) -> None:
        st = check_owner_only(self.path)
        key = (st.st_ino, st.st_mtime_ns, st.st_size, st.st_mode)
        if key != self._key:
            self._users, self._key = read_users(self.path), key

    def current(self) -> dict[str, Credential]:
        """The users now (`UsersFileError` if the file is no longer usable)."""
        self._load()
        return self._users

    def lookup(self, name: str) -> Credential | None:
        try:
            return self.current().get(name)
        except UsersFileError:
            return None

    def verify(self, name: str, password: str) -> bool:
        """Whether ``password`` is ``name``'s; an unknown name takes as long as a known one."""
        cred = self.lookup(name)
        if cred is None:
            _dummy().matches(password)
            return False
        return cred.matches(password)


def set_password(path: str | Path, name: str, password: str, iterations: int = DEFAULT_ITERATIONS) -> bool:
    """Add ``name`` to the users file (created owner-only if missing) or replace its password; True if it
    replaced one. The other lines stay as they are; the file is written to a new owner-only file first and
    then renamed over the old one, so a reader never sees half of it."""
    path = Path(path)
    if not NAME.fullmatch(name):
        raise UsersFileError(f"user name {name!r}: letters, digits and . _ @ - only (at most 64, starting with "
                             "a letter or digit)")
    if len(password) < MIN_PASSWORD:
        raise UsersFileError(f"the password is shorter than {MIN_PASSWORD} characters")
    lines = []
    if path.exists():
        read_users(path)                                   # refuses a file others can read, or a broken one
        lines = path.read_text(encoding="utf-8").splitlines()
    entry = f"{name}:{hash_password(password, iterations).encode()}"
    hit = [k for k, line in enumerate(lines) if line.strip().partition(":")[0] == name]
    if hit:
        lines[hit[0]] = entry
    else:
        lines.append(entry)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")   # mode 0600
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            os.fchmod(f.fileno(), 0o600)
            f.write("\n".join(lines) + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return bool(hit)
