"""The ``opcua:`` section of a unit profile: where a unit's control system serves its tags over OPC UA,
how gt authenticates to it, and -- for a unit with a command path -- the tags gt writes, their read-back,
the plant's permissive and the authority gt has (no ROS, no asyncua: names and numbers only).

    opcua:
      endpoint: opc.tcp://127.0.0.1:4840/gt/unit1
      security: {policy: Basic256Sha256, mode: SignAndEncrypt}
      certificate: certs/bridge_cert.der       # gt's application-instance certificate (DER)
      private_key: certs/bridge_key.pem        # its key (PEM, readable by the owner only)
      trusted: certs/trusted                   # folder of the server certificates gt accepts (nothing else)
      user: {name: gt-writer, password_file: secrets/gt-writer}   # or password_env: GT_OPCUA_PASSWORD
      read: {speed: "ns=2;s=Unit1.Speed", ...} # role of ``signals:`` -> node id
      write: {fuel_offset: ..., vigv_offset: ..., heartbeat: ..., active: ...}
      echo: {fuel_offset: ..., vigv_offset: ...}      # the offsets the plant applied
      permissive: "ns=2;s=Unit1.Gt.Permissive"        # the plant lets gt write while this is true
      export: {verdict: ..., max_abs_dpsi: ..., mode: ..., alarm_source: ...}
      limits: {fuel_offset_pct: 5.0, vigv_offset_deg: 5.0, fuel_rate_pct_per_s: 2.0, vigv_rate_deg_per_s: 20.0}
      heartbeat_timeout_s: 1.0
      sim_time: "ns=2;s=Unit1.SimTime"         # optional: a simulated-time tag [s] the bridge follows
      uncertain: bad                           # Uncertain status: bad (a missing sample) or good
      sampling: subscription                   # or poll (a server that cannot sample at the period)
      reconnect: {initial_s: 0.5, max_s: 5.0}  # backoff after a lost connection

Paths are relative to the profile's folder. ``write``, ``echo``, ``permissive`` and ``limits`` come
together or not at all: a profile without them is monitoring only. A password never sits in the profile
(a ``password`` key is refused): it comes from ``password_file`` or ``password_env`` (`OpcUaUser.password`).
"""
from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping
from urllib.parse import urlsplit

from gt_unit.errors import FileRefused, ProfileError
from gt_unit.files import read_small_file

__all__ = ["POLICIES", "EXPORT_KEYS", "CommandLimits", "CommandTags", "OpcUaSection", "OpcUaUser", "parse_opcua"]

#: Security policies accepted (asyncua's names); None, Basic128Rsa15 and Basic256 are deprecated or insecure.
POLICIES = ("Basic256Sha256", "Aes128Sha256RsaOaep", "Aes256Sha256RsaPss")
#: What gt may export to the plant (``export:`` keys); ``message`` is a String tag with the newest verdict's
#: text (unit, size and place, window, reason); ``alarm_source`` is the node its FAULT alarm comes from.
EXPORT_KEYS = ("verdict", "max_abs_dpsi", "location_pct", "band", "mode", "message", "alarm_source")
WRITE_KEYS = ("fuel_offset", "vigv_offset", "heartbeat", "active")
ECHO_KEYS = ("fuel_offset", "vigv_offset")
LIMIT_KEYS = ("fuel_offset_pct", "vigv_offset_deg", "fuel_rate_pct_per_s", "vigv_rate_deg_per_s")
MAX_PASSWORD_BYTES = 4096
_NODE_ID = re.compile(r"^(ns=\d{1,5};)?(i=\d{1,10}|s=[^\x00-\x1f]{1,512}|g=[0-9a-fA-F-]{36}|b=[A-Za-z0-9+/=]{1,1024})$")
_ENDPOINT = re.compile(r"^opc\.tcp://[A-Za-z0-9._\-\[\]:]+(:\d{1,5})?(/[^\s]*)?$")


def _fail(key: str, why: str) -> ProfileError:
    return ProfileError(f"{key}: {why}")


def _mapping(value: Any, key: str, allowed: tuple[str, ...] | None = None,
             required: tuple[str, ...] = ()) -> Mapping:
    if not isinstance(value, Mapping):
        raise _fail(key, f"must be a mapping, got {type(value).__name__}")
    if allowed is not None:
        extra = sorted(str(k) for k in value if k not in allowed)
        if extra:
            raise _fail(key, f"unknown key(s) {extra}; allowed: {sorted(allowed)}")
    missing = [k for k in required if k not in value]
    if missing:
        raise _fail(key, f"missing key(s) {missing}")
    return value


def _number(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)) \
            or float(value) <= 0.0:
        raise _fail(key, f"must be a finite number > 0, got {value!r}")
    return float(value)


def _node_id(value: Any, key: str) -> str:
    if not isinstance(value, str) or not _NODE_ID.match(value.strip()):
        raise _fail(key, f"must be an OPC UA node id such as \"ns=2;s=Unit1.Speed\" or \"ns=2;i=1001\", got {value!r}")
    return value.strip()


def _path(value: Any, key: str, base: Path) -> Path:
    if not isinstance(value, str) or not value.strip():
        raise _fail(key, f"must be a path, got {value!r}")
    p = Path(value.strip()).expanduser()
    return p if p.is_absolute() else base / p


def _choice(value: Any, key: str, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise _fail(key, f"must be one of {list(choices)}, got {value!r}")
    return str(value)


@dataclass(frozen=True)
class OpcUaUser:
    """The OPC UA user gt logs in as; the password is read when needed, never stored in the profile."""

    name: str
    password_file: Path | None = None
    password_env: str | None = None

    def password(self, environ: Mapping[str, str] | None = None) -> str:
        """The password from ``password_env`` or ``password_file`` (owner-only, at most 4 kB, one line;
        trailing newline dropped). ProfileError says why it cannot be read, without the password."""
        if self.password_env is not None:
            env = os.environ if environ is None else environ
            value = env.get(self.password_env)
            if not value:
                raise ProfileError(f"opcua.user.password_env: environment variable {self.password_env} is not set")
            return value
        p = self.password_file
        assert p is not None
        try:
            text = read_small_file(p, "password file", MAX_PASSWORD_BYTES, owner_only=True).decode("utf-8")
        except FileRefused as exc:
            raise ProfileError(f"opcua.user.password_file: {exc}") from None
        except UnicodeDecodeError:
            raise ProfileError(f"opcua.user.password_file: {p} is not UTF-8 text") from None
        value = text.rstrip("\r\n")
        if not value or "\n" in value or "\r" in value:
            raise ProfileError(f"opcua.user.password_file: {p} must hold the password on one line")
        return value

    def __repr__(self) -> str:                 # no secret in it, but keep reprs short in logs
        src = f"env {self.password_env}" if self.password_env else f"file {self.password_file}"
        return f"OpcUaUser({self.name!r}, password from {src})"


@dataclass(frozen=True)
class CommandLimits:
    """gt's authority over the plant: offset magnitudes and rates (the plant should enforce its own too)."""

    fuel_offset_pct: float
    vigv_offset_deg: float
    fuel_rate_pct_per_s: float
    vigv_rate_deg_per_s: float


@dataclass(frozen=True)
class CommandTags:
    """The command path's node ids: what gt writes, what the plant echoes as applied, its permissive."""

    fuel_offset: str
    vigv_offset: str
    heartbeat: str
    active: str
    echo_fuel_offset: str
    echo_vigv_offset: str
    permissive: str


@dataclass(frozen=True)
class OpcUaSection:
    """A validated ``opcua:`` section (see the module docstring)."""

    endpoint: str
    policy: str
    mode: str
    certificate: Path
    private_key: Path
    trusted: Path
    user: OpcUaUser
    read: Mapping[str, str]
    command: CommandTags | None
    limits: CommandLimits | None
    heartbeat_timeout_s: float
    export: Mapping[str, str]
    sim_time: str | None = None
    uncertain: str = "bad"
    sampling: str = "subscription"
    reconnect_initial_s: float = 0.5
    reconnect_max_s: float = 5.0

    @property
    def writes(self) -> bool:
        """True when the unit has a command path (else monitoring only)."""
        return self.command is not None

    @property
    def host(self) -> str:
        """The endpoint's host (e.g. to check a test's server listens on loopback)."""
        return urlsplit(self.endpoint).hostname or ""


def _user(d: Any, base: Path) -> OpcUaUser:
    if isinstance(d, Mapping) and "password" in d:
        raise _fail("opcua.user.password", "a password never goes into the profile: give password_file "
                                           "(owner-only) or password_env")
    u = _mapping(d, "opcua.user", ("name", "password_file", "password_env"), ("name",))
    if not isinstance(u["name"], str) or not u["name"].strip():
        raise _fail("opcua.user.name", f"must be a non-empty string, got {u['name']!r}")
    if ("password_file" in u) == ("password_env" in u):
        raise _fail("opcua.user", "give exactly one of password_file, password_env")
    if "password_env" in u:
        env = u["password_env"]
        if not isinstance(env, str) or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", env):
            raise _fail("opcua.user.password_env", f"must be an environment variable name, got {env!r}")
        return OpcUaUser(u["name"].strip(), password_env=env)
    return OpcUaUser(u["name"].strip(), password_file=_path(u["password_file"], "opcua.user.password_file", base))


def _command(d: Mapping) -> tuple[CommandTags | None, CommandLimits | None]:
    parts = ("write", "echo", "permissive", "limits")
    given = [k for k in parts if k in d]
    if not given:
        return None, None
    if len(given) != len(parts):
        raise _fail("opcua", f"a command path needs all of {list(parts)} (given: {given}); without them the "
                             "unit is monitoring only")
    w = _mapping(d["write"], "opcua.write", WRITE_KEYS, WRITE_KEYS)
    e = _mapping(d["echo"], "opcua.echo", ECHO_KEYS, ECHO_KEYS)
    lim = _mapping(d["limits"], "opcua.limits", LIMIT_KEYS, LIMIT_KEYS)
    ids = {f"opcua.write.{k}": _node_id(w[k], f"opcua.write.{k}") for k in WRITE_KEYS}
    ids |= {f"opcua.echo.{k}": _node_id(e[k], f"opcua.echo.{k}") for k in ECHO_KEYS}
    ids["opcua.permissive"] = _node_id(d["permissive"], "opcua.permissive")
    seen: dict[str, str] = {}
    for key, nid in ids.items():
        if nid in seen:
            raise _fail(key, f"node id {nid} is also {seen[nid]}: every command tag is its own")
        seen[nid] = key
    tags = CommandTags(*(ids[f"opcua.write.{k}"] for k in WRITE_KEYS),
                       *(ids[f"opcua.echo.{k}"] for k in ECHO_KEYS), ids["opcua.permissive"])
    return tags, CommandLimits(*(_number(lim[k], f"opcua.limits.{k}") for k in LIMIT_KEYS))


def parse_opcua(doc: Any, roles: Mapping[str, Any], base: Path) -> OpcUaSection:
    """Validate an ``opcua:`` section; ``roles``: the profile's signals (role -> spec with ``topic``);
    ``base``: the folder relative paths start from. ProfileError names the key."""
    allowed = ("endpoint", "security", "certificate", "private_key", "trusted", "user", "read", "write", "echo",
               "permissive", "export", "limits", "heartbeat_timeout_s", "sim_time", "uncertain", "sampling",
               "reconnect")
    d = _mapping(doc, "opcua", allowed, ("endpoint", "security", "certificate", "private_key", "trusted", "user",
                                          "read"))
    endpoint = d["endpoint"]
    if not isinstance(endpoint, str) or not _ENDPOINT.match(endpoint.strip()):
        raise _fail("opcua.endpoint", f"must be opc.tcp://host:port/path, got {endpoint!r}")
    sec = _mapping(d["security"], "opcua.security", ("policy", "mode"), ("policy", "mode"))
    policy = _choice(sec["policy"], "opcua.security.policy", POLICIES)
    if sec["mode"] != "SignAndEncrypt":
        raise _fail("opcua.security.mode", f"must be SignAndEncrypt (signals and commands are signed and "
                                           f"encrypted; None and Sign are refused), got {sec['mode']!r}")
    read_doc = _mapping(d["read"], "opcua.read")
    if not read_doc:
        raise _fail("opcua.read", "names no signal")
    read: dict[str, str] = {}
    for role, nid in read_doc.items():
        key = f"opcua.read.{role}"
        if role not in roles:
            raise _fail(key, f"{role!r} is not a role of signals: ({sorted(roles)})")
        if getattr(roles[role], "topic", None) is None:
            raise _fail(key, f"signals.{role} is a column, not a topic field the bridge could publish")
        read[str(role)] = _node_id(nid, key)
    command, limits = _command(d)
    export_doc = _mapping(d.get("export", {}) or {}, "opcua.export", EXPORT_KEYS)
    export = {str(k): _node_id(v, f"opcua.export.{k}") for k, v in export_doc.items()}
    rec = _mapping(d.get("reconnect", {}) or {}, "opcua.reconnect", ("initial_s", "max_s"))
    r0 = _number(rec.get("initial_s", 0.5), "opcua.reconnect.initial_s")
    r1 = _number(rec.get("max_s", 5.0), "opcua.reconnect.max_s")
    if r1 < r0:
        raise _fail("opcua.reconnect", f"max_s {r1:g} is below initial_s {r0:g}")
    return OpcUaSection(
        endpoint.strip(), policy, "SignAndEncrypt",
        _path(d["certificate"], "opcua.certificate", base), _path(d["private_key"], "opcua.private_key", base),
        _path(d["trusted"], "opcua.trusted", base), _user(d["user"], base), MappingProxyType(read),
        command, limits, _number(d.get("heartbeat_timeout_s", 1.0), "opcua.heartbeat_timeout_s"),
        MappingProxyType(export),
        None if d.get("sim_time") is None else _node_id(d["sim_time"], "opcua.sim_time"),
        _choice(d.get("uncertain", "bad"), "opcua.uncertain", ("bad", "good")),
        _choice(d.get("sampling", "subscription"), "opcua.sampling", ("subscription", "poll")), r0, r1)
