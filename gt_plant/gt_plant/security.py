"""OPC UA security for both ends of a plant connection (asyncua): the plant server that gt's bridge talks to
(`secure_server`, used by the plant emulator) and the bridge's client session (`connect_client`).

What either side accepts, and why asyncua needs telling:

* one security policy in SignAndEncrypt and no other endpoint. asyncua's server offers None, Sign and
  SignAndEncrypt of every policy unless told otherwise.
* the peer's application-instance certificate must be in the trust folder. asyncua accepts any
  certificate on both sides unless a validator is set (its server has no validator, its client takes the
  server certificate the discovery endpoint hands it).
* username and password, checked with `hmac.compare_digest`, and only on a secured channel whose
  certificate is trusted. asyncua's default user manager lets everyone in (anonymous included), and its
  session service activates a session on an unsecured channel too (a client that skips the endpoint check
  gets a session over SecurityPolicy None), so the user manager refuses a channel without a trusted
  certificate itself.
* writer users read, browse, subscribe and write (writable variables only: the server's nodes decide
  which; a writer given a node list in ``write_nodes`` writes only those); reader users read, browse and
  subscribe; operator users (the plant's own people) read, browse, subscribe and call the alarm methods
  (`CONDITION_METHODS` and the server's ``operator_methods``: acknowledge, shelve) but write nothing. The one
  method anyone may call is ConditionRefresh (`REFRESH_METHODS`, OPC UA Part 9 5.5.7: it only re-sends the
  retained alarms to the caller's subscription); any other call is refused whole. asyncua's
  `SimpleRoleRuleset` lets every `User` write and call.
* asyncua hands a method callback the object and the arguments, not the session: the ruleset, which sees
  each request just before asyncua serves it in the same task, notes its user in `caller` (what an alarm's
  ClientUserId is set from).

Passwords never appear in a log, repr or exception of this module, nor in asyncua's: its client logs every
request it sends at DEBUG, the ActivateSession request with the password in it too, so that record is
redacted by a filter on asyncua's logger (installed when this module is imported).
"""
from __future__ import annotations

import asyncio
import contextvars
import hmac
import logging
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Collection, Mapping, Sequence

import yaml
from asyncua import Client, Server, ua
from asyncua.common.utils import ServiceError
from asyncua.crypto import security_policies
from asyncua.crypto.permission_rules import USER_TYPES, PermissionRuleset, User, UserRole
from asyncua.crypto.truststore import TrustStore
from asyncua.crypto.validator import CertificateValidator, CertificateValidatorOptions
from asyncua.ua.ua_binary import struct_from_binary
from cryptography import x509
from cryptography.hazmat.primitives import serialization

from gt_plant.certs import application_uri_of, load_trusted, read_certificate
from gt_plant.errors import CertificateError, PlantConnectionError, PlantUsersError
from gt_unit.errors import FileRefused, ProfileError
from gt_unit.files import read_small_file
from gt_unit.opcua import POLICIES, OpcUaSection, OpcUaUser

__all__ = ["CONDITION_METHODS", "REFRESH_METHODS", "PlantUser", "caller", "load_users", "secure_server",
           "connect_client", "password_of"]

_log = logging.getLogger(__name__)

_MAX_KEY_BYTES = 1 << 16
_NAME = re.compile(r"^[A-Za-z0-9_.@-]{1,64}$")
_WRITE = ua.NodeId(ua.ObjectIds.WriteRequest_Encoding_DefaultBinary)
_CALL = ua.NodeId(ua.ObjectIds.CallRequest_Encoding_DefaultBinary)
#: What a reader may ask for: sessions, read, browse, subscriptions and monitored items, history read.
READ_SERVICES = frozenset(ua.NodeId(t) for t in USER_TYPES) - {_WRITE, _CALL}
#: A writer may also write (values of writable variables; asyncua checks each node's access level).
WRITE_SERVICES = READ_SERVICES | {_WRITE}
#: Methods anyone may call: ConditionType's ConditionRefresh and ConditionRefresh2.
REFRESH_METHODS = frozenset(ua.NodeId(i) for i in (ua.ObjectIds.ConditionType_ConditionRefresh,
                                                   ua.ObjectIds.ConditionType_ConditionRefresh2))
#: What an operator may call besides: the standard alarm methods (the declarations on the condition types
#: Part 9 says a client may call with a condition as the object): Acknowledge, Confirm, AddComment, and the
#: shelving state machine's Unshelve, OneShotShelve, TimedShelve.
CONDITION_METHODS = frozenset(ua.NodeId(i) for i in (
    ua.ObjectIds.AcknowledgeableConditionType_Acknowledge, ua.ObjectIds.AcknowledgeableConditionType_Confirm,
    ua.ObjectIds.ConditionType_AddComment,
    ua.ObjectIds.ShelvedStateMachineType_Unshelve, ua.ObjectIds.ShelvedStateMachineType_OneShotShelve,
    ua.ObjectIds.ShelvedStateMachineType_TimedShelve, ua.ObjectIds.AlarmConditionType_ShelvingState_Unshelve,
    ua.ObjectIds.AlarmConditionType_ShelvingState_OneShotShelve,
    ua.ObjectIds.AlarmConditionType_ShelvingState_TimedShelve))
_ROLES = ("write", "read", "operate")
#: The user name of the request the server is serving (set by `PlantRuleset` as it admits the request).
caller: contextvars.ContextVar[str | None] = contextvars.ContextVar("gt_plant_caller", default=None)


class _RedactUserTokens(logging.Filter):
    """Replaces an ActivateSession request in a log record's arguments by a line without its user token."""

    def filter(self, record: logging.LogRecord) -> bool:
        args = record.args
        if isinstance(args, tuple) and any(isinstance(a, ua.ActivateSessionRequest) for a in args):
            record.args = tuple(_redacted(a) if isinstance(a, ua.ActivateSessionRequest) else a for a in args)
        return True


def _redacted(request: ua.ActivateSessionRequest) -> str:
    token = request.Parameters.UserIdentityToken
    who = getattr(token, "UserName", None)
    return f"ActivateSessionRequest({type(token).__name__}{f' of {who!r}' if who else ''}; secrets not logged)"


#: asyncua's client logs each request it sends here ("Sending: %s").
_REQUEST_LOGGER = "asyncua.client.ua_client.UASocketProtocol"
if not any(isinstance(f, _RedactUserTokens) for f in logging.getLogger(_REQUEST_LOGGER).filters):
    logging.getLogger(_REQUEST_LOGGER).addFilter(_RedactUserTokens())


@dataclass(frozen=True)
class PlantUser:
    """A user of the plant's OPC UA server; the password is read from the file or environment when needed."""

    name: str
    password_file: Path | None = None
    password_env: str | None = None
    can_write: bool = False
    can_operate: bool = False

    def password(self, environ: Mapping[str, str] | None = None) -> str:
        """The password (owner-only file or environment variable; `gt_unit.opcua.OpcUaUser.password`)."""
        return OpcUaUser(self.name, self.password_file, self.password_env).password(environ)


def _users_fail(path: Path, where: str, why: str) -> PlantUsersError:
    return PlantUsersError(f"{path}: {where}: {why}")


def _user_entry(entry: Any, i: int, path: Path) -> PlantUser:
    where = f"users[{i}]"
    if not isinstance(entry, Mapping):
        raise _users_fail(path, where, f"must be a mapping, got {type(entry).__name__}")
    if "password" in entry:
        raise _users_fail(path, where, "a password never goes into the users file: give password_file "
                                       "(owner-only) or password_env")
    extra = sorted(str(k) for k in entry if k not in ("name", "password_file", "password_env", "role"))
    if extra:
        raise _users_fail(path, where, f"unknown key(s) {extra}; allowed: name, password_file, password_env, role")
    name = entry.get("name")
    if not isinstance(name, str) or not _NAME.match(name):
        raise _users_fail(path, where, f"name must be 1..64 of A-Z a-z 0-9 _ . @ -, got {name!r}")
    where = f"users[{i}] ({name})"
    if entry.get("role") not in _ROLES:
        raise _users_fail(path, where, f"role must be write, read or operate, got {entry.get('role')!r}")
    if ("password_file" in entry) == ("password_env" in entry):
        raise _users_fail(path, where, "give exactly one of password_file, password_env")
    pw_file, pw_env = entry.get("password_file"), entry.get("password_env")
    if pw_env is not None and (not isinstance(pw_env, str) or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", pw_env)):
        raise _users_fail(path, where, f"password_env must be an environment variable name, got {pw_env!r}")
    if pw_file is not None:
        if not isinstance(pw_file, str) or not pw_file.strip():
            raise _users_fail(path, where, f"password_file must be a path, got {pw_file!r}")
        p = Path(pw_file.strip()).expanduser()
        pw_file = p if p.is_absolute() else path.parent / p
    return PlantUser(name, pw_file, pw_env, entry["role"] == "write", entry["role"] == "operate")


def load_users(path: Path, environ: Mapping[str, str] | None = None) -> tuple[PlantUser, ...]:
    """The users of a YAML users file (``users: [{name, password_file | password_env, role:
    write|read|operate}]``, paths relative to the file's folder; the roles: the module docstring). Every
    password is read once here, so a missing one or a password file readable by others is refused now, not at
    the first login. PlantUsersError names the entry."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise PlantUsersError(f"cannot read users file {path}: {exc.strerror}") from None
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise PlantUsersError(f"{path} is not a YAML users file: {str(exc).splitlines()[0]}") from None
    if not isinstance(doc, Mapping) or set(doc) != {"users"} or not isinstance(doc["users"], list) \
            or not doc["users"]:
        raise PlantUsersError(f"{path}: must be a mapping with one key, users: a non-empty list of users")
    users = tuple(_user_entry(e, i, path) for i, e in enumerate(doc["users"]))
    seen: set[str] = set()
    for i, u in enumerate(users):
        if u.name in seen:
            raise _users_fail(path, f"users[{i}] ({u.name})", "the name is given twice")
        seen.add(u.name)
        try:
            u.password(environ)
        except ProfileError as exc:
            raise _users_fail(path, f"users[{i}] ({u.name})", str(exc).replace("opcua.user.", "")) from None
    return users


def password_of(section: OpcUaSection) -> str:
    """The password of the profile's OPC UA user (ProfileError, a GtError, says why it cannot be read)."""
    return section.user.password()


def _policy_class(policy: str) -> type[security_policies.SecurityPolicy]:
    if policy not in POLICIES:
        raise CertificateError(f"security policy must be one of {list(POLICIES)}, got {policy!r}")
    return getattr(security_policies, f"SecurityPolicy{policy}")


def _check_pair(certificate: Path, private_key: Path) -> x509.Certificate:
    """The certificate, after checking that its key is an owner-only, unencrypted PEM key that belongs to it."""
    cert = read_certificate(certificate)
    key_path = Path(private_key)
    try:
        data = read_small_file(key_path, "private key", _MAX_KEY_BYTES, owner_only=True)
    except FileRefused as exc:
        raise CertificateError(str(exc)) from None
    try:
        key = serialization.load_pem_private_key(data, password=None)
    except (ValueError, TypeError):
        raise CertificateError(f"{key_path} is not an unencrypted PEM private key") from None
    pub = serialization.PublicFormat.SubjectPublicKeyInfo
    if key.public_key().public_bytes(serialization.Encoding.DER, pub) != \
            cert.public_key().public_bytes(serialization.Encoding.DER, pub):
        raise CertificateError(f"private key {key_path} does not belong to certificate {certificate}")
    return cert


class _FolderTrustStore(TrustStore):
    """asyncua's TrustStore over one trust folder, read once by `gt_plant.certs.load_trusted` (a file named
    like a certificate that is not one is a CertificateError, not an exception inside asyncua); a
    certificate added later is trusted after a restart."""

    def __init__(self, folder: Path) -> None:
        super().__init__([Path(folder)], [])
        self._certs = load_trusted(folder)
        self.pinned = frozenset(c.public_bytes(serialization.Encoding.DER) for c in self._certs)

    async def _load_trust_location(self, location: Path) -> list[x509.Certificate]:
        return list(self._certs)

    def trusts_der(self, der: bytes | None) -> bool:
        """True when ``der`` is one of the trusted certificates or is issued by one (asyncua's chain check)."""
        if not der:
            return False
        if der in self.pinned:
            return True
        try:
            return self.is_trusted(x509.load_der_x509_certificate(der))
        except ValueError:
            return False


async def _validator(folder: Path, peer: CertificateValidatorOptions) -> tuple[_FolderTrustStore, CertificateValidator]:
    store = _FolderTrustStore(folder)
    await store.load()
    return store, CertificateValidator(CertificateValidatorOptions.TRUSTED_VALIDATION | peer, store)


class PlantRuleset(PermissionRuleset):
    """Which services each user may call: readers `READ_SERVICES`, writers `WRITE_SERVICES`, operators
    `READ_SERVICES` and calls of `CONDITION_METHODS` and ``operator_methods``, anyone else (a session not
    activated, an unknown name) nothing; a call of `REFRESH_METHODS` only is a read. A writer named in
    ``write_nodes`` writes only the values of those nodes (a request naming any other node is refused whole).
    Each request admitted sets `caller` to its user."""

    def __init__(self, users: Sequence[PlantUser], write_nodes: Mapping[str, Collection[str]] | None = None,
                 operator_methods: Collection[str] = ()) -> None:
        self._writers = frozenset(u.name for u in users if u.can_write)
        self._operators = frozenset(u.name for u in users if u.can_operate and not u.can_write)
        self._readers = frozenset(u.name for u in users if not u.can_write) - self._operators
        self._only: dict[str, frozenset[ua.NodeId]] = {}
        for name, nodes in (write_nodes or {}).items():
            if name not in self._writers:
                raise PlantUsersError(f"write_nodes: {name!r} is not a user with role write")
            if isinstance(nodes, str):
                raise PlantUsersError(f"write_nodes[{name!r}] must be a list of node ids, got a string")
            self._only[name] = _node_ids(nodes, f"write_nodes[{name!r}]")
        if isinstance(operator_methods, str):
            raise PlantUsersError("operator_methods must be a list of node ids, got a string")
        self._methods = CONDITION_METHODS | REFRESH_METHODS | _node_ids(operator_methods, "operator_methods")

    def check_validity(self, user: Any, action_type_id: ua.NodeId, body: Any) -> bool:
        ok = self._allowed(getattr(user, "name", None), action_type_id, body)
        if ok:
            caller.set(getattr(user, "name", None))
        return ok

    def _allowed(self, name: str | None, action_type_id: ua.NodeId, body: Any) -> bool:
        if name in self._writers:
            if action_type_id == _WRITE and name in self._only:
                return _writes_only(body, self._only[name])
            return action_type_id in WRITE_SERVICES or (action_type_id == _CALL and _calls_only(body, REFRESH_METHODS))
        if name in self._operators:
            return action_type_id in READ_SERVICES or (action_type_id == _CALL and _calls_only(body, self._methods))
        if name in self._readers:
            return action_type_id in READ_SERVICES or (action_type_id == _CALL and _calls_only(body, REFRESH_METHODS))
        return False


def _node_ids(nodes: Collection[str | ua.NodeId], where: str) -> frozenset[ua.NodeId]:
    try:
        return frozenset(n if isinstance(n, ua.NodeId) else ua.NodeId.from_string(n) for n in nodes)
    except (ValueError, TypeError, ua.UaError) as exc:
        raise PlantUsersError(f"{where}: not a node id list ({exc})") from None


def _calls_only(body: Any, allowed: frozenset[ua.NodeId]) -> bool:
    """True when the CallRequest in ``body`` (read from a copy) calls only ``allowed`` methods."""
    try:
        params = struct_from_binary(ua.CallParameters, body.copy())
    except Exception:                       # a request we cannot decode is not one we allow
        return False
    return bool(params.MethodsToCall) and all(m.MethodId in allowed for m in params.MethodsToCall)


def _writes_only(body: Any, allowed: frozenset[ua.NodeId]) -> bool:
    """True when the WriteRequest in ``body`` (read from a copy: asyncua decodes it after us) writes only
    the Value attribute of ``allowed`` nodes."""
    try:
        params = struct_from_binary(ua.WriteParameters, body.copy())
    except Exception:                       # a request we cannot decode is not one we allow
        return False
    return all(w.NodeId in allowed and w.AttributeId == ua.AttributeIds.Value for w in params.NodesToWrite)


class PlantUserManager:
    """asyncua user manager: a user name and password of ``users`` over a channel secured with a trusted
    certificate, else no user (asyncua answers BadUserAccessDenied). Passwords are held as bytes, never shown."""

    _DUMMY = b"\x00" * 32

    def __init__(self, users: Sequence[PlantUser], store: _FolderTrustStore,
                 environ: Mapping[str, str] | None = None) -> None:
        self._secrets = {u.name: u.password(environ).encode("utf-8") for u in users}
        self._store = store

    def __repr__(self) -> str:
        return f"PlantUserManager({sorted(self._secrets)})"

    def get_user(self, iserver: Any, username: str | None = None, password: str | None = None,
                 certificate: Any = None) -> User | None:
        if not self._store.trusts_der(certificate):
            _log.warning("OPC UA session refused: the channel is not secured with a trusted certificate")
            return None
        if not username or password is None:
            _log.warning("OPC UA session refused: no user name and password")
            return None
        given = password.encode("utf-8") if isinstance(password, str) else bytes(password)
        known = self._secrets.get(username)
        ok = hmac.compare_digest(given, known if known is not None else self._DUMMY) and known is not None
        if not ok:
            who = repr(username) if known is not None else "an unknown user name"
            _log.warning("OPC UA login refused for %s", who)
            return None
        return User(role=UserRole.User, name=username)


async def secure_server(server: Server, *, policy: str, certificate: Path, private_key: Path, trusted: Path,
                        users: Sequence[PlantUser], write_nodes: Mapping[str, Collection[str]] | None = None,
                        operator_methods: Collection[str] = (), environ: Mapping[str, str] | None = None) -> None:
    """Configure ``server`` (before `Server.start`; before or after `Server.init`) to serve one endpoint,
    ``policy`` in SignAndEncrypt, with its application-instance ``certificate`` and ``private_key``
    (the application URI is taken from the certificate), to clients whose certificate is in the folder
    ``trusted`` and who log in as one of ``users`` (see the module docstring). ``write_nodes``: writer name
    -> the node ids (``"ns=2;s=Unit1.Gt.FuelOffset"``) that user may write, when it may not write every
    writable variable (so gt's writer cannot set the plant's permissive). ``operator_methods``: node ids of
    the server's own alarm method nodes operators may call too. ``environ``: where password_env
    is looked up (default os.environ). CertificateError or PlantUsersError / ProfileError say what cannot
    be used."""
    policy_cls = _policy_class(policy)
    if not users:
        raise PlantUsersError("a plant server needs at least one user (anonymous is refused)")
    names = [u.name for u in users]
    if len(set(names)) != len(names):
        raise PlantUsersError(f"user names must be unique, got {names}")
    ruleset = PlantRuleset(users, write_nodes, operator_methods)
    cert = _check_pair(certificate, private_key)
    uri = application_uri_of(cert)
    store, validator = await _validator(trusted, CertificateValidatorOptions.PEER_CLIENT)
    manager = PlantUserManager(users, store, environ)
    await server.load_certificate(str(certificate))
    await server.load_private_key(str(private_key))
    try:
        await server.set_application_uri(uri)
    except ua.UaStatusCodeError:          # before init: the URI is kept and written by init
        if server.get_application_uri() != uri:
            raise
    server.set_security_policy([getattr(ua.SecurityPolicyType, f"{policy}_SignAndEncrypt")],
                               permission_ruleset=ruleset)
    server.set_identity_tokens([ua.UserNameIdentityToken])
    server.allow_remote_admin(False)
    server.set_certificate_validator(validator)
    server.iserver.set_user_manager(manager)
    _log.info("OPC UA server secured: %s SignAndEncrypt, %d trusted certificate(s), users %s",
              policy_cls.__name__.removeprefix("SecurityPolicy"), len(store.pinned), sorted(u.name for u in users))


def _scrub(text: str, password: str) -> str:
    """``text`` without the password (an exception text from a lower layer, before it goes into ours)."""
    return text.replace(password, "***") if password else text


def _status_name(exc: BaseException) -> str:
    code = getattr(exc, "code", None)
    return ua.StatusCode(code).name if isinstance(code, int) else type(exc).__name__


class _RecordingValidator:
    """asyncua's validator for the server certificate, remembering that it (not the server) refused."""

    def __init__(self, inner: CertificateValidator) -> None:
        self._inner = inner
        self.refused: str | None = None

    async def __call__(self, cert: x509.Certificate, app: ua.ApplicationDescription) -> None:
        try:
            await self._inner.validate(cert, app)
        except ServiceError as exc:
            self.refused = ua.StatusCode(exc.code).name
            raise


_REFUSALS = {
    "BadUserAccessDenied": "the server refused the user name or password",
    "BadIdentityTokenRejected": "the server refused the user token",
    "BadIdentityTokenInvalid": "the server refused the user token",
    "BadCertificateUntrusted": "the server does not trust gt's certificate (add it to the server's trust list)",
    "BadCertificateUriInvalid": "the server refused gt's certificate: its application URI does not match",
    "BadCertificateTimeInvalid": "the server refused gt's certificate: expired or not yet valid",
    "BadCertificateUseNotAllowed": "the server refused gt's certificate: key usage not allowed",
    "BadCertificateInvalid": "the server refused gt's certificate",
    "BadSecurityPolicyRejected": "the server refused the security policy",
}


async def _open(client: Client, section: OpcUaSection, password: str, store: _FolderTrustStore) -> None:
    """Discover the server's certificate, check it against the trust folder, then connect and log in."""
    await client.set_security(_policy_class(section.policy), str(section.certificate), str(section.private_key),
                              mode=ua.MessageSecurityMode.SignAndEncrypt)
    if not store.trusts_der(client.security_policy.peer_certificate):
        raise CertificateError(f"the server at {section.endpoint} presents a certificate that is not in the "
                               f"trust folder {section.trusted}")
    client.set_user(section.user.name)
    client.set_password(password)
    await client.connect()


async def connect_client(section: OpcUaSection, password: str, timeout_s: float = 4.0) -> Client:
    """A client connected to ``section.endpoint`` and logged in as ``section.user.name``: ``section.policy``
    in SignAndEncrypt with the section's certificate and key, the server's certificate checked against the
    trust folder ``section.trusted`` before the password is sent. The whole connect is bounded by
    ``timeout_s``. CertificateError (gt's files, or an untrusted server) or PlantConnectionError (refused,
    unreachable, timed out); no message contains the password."""
    if not isinstance(password, str) or not password:
        raise PlantConnectionError("an OPC UA login needs a non-empty password")
    if not timeout_s > 0:
        raise PlantConnectionError(f"timeout_s must be > 0, got {timeout_s!r}")
    _policy_class(section.policy)
    cert = _check_pair(section.certificate, section.private_key)
    store, validator = await _validator(section.trusted, CertificateValidatorOptions.PEER_SERVER)
    check = _RecordingValidator(validator)
    client = Client(section.endpoint, timeout=timeout_s)
    client.application_uri = application_uri_of(cert)
    client.name = client.description = "gt bridge"
    client.certificate_validator = check
    try:
        await asyncio.wait_for(_open(client, section, password, store), timeout_s)
    except BaseException as exc:
        client.disconnect_socket()
        raise _connect_error(exc, section, password, check, timeout_s) from None
    return client


def _connect_error(exc: BaseException, section: OpcUaSection, password: str, check: _RecordingValidator,
                   timeout_s: float) -> BaseException:
    """Our error for a failed connect (the exception itself when it is ours or not an error to map)."""
    at = section.endpoint
    if isinstance(exc, (CertificateError, PlantConnectionError)):
        return exc
    if check.refused is not None:
        return CertificateError(f"the server at {at} presents a certificate gt does not accept ({check.refused}; "
                                f"trust folder {section.trusted})")
    if isinstance(exc, asyncio.TimeoutError):
        return PlantConnectionError(f"no OPC UA session with {at} within {timeout_s:g} s")
    if isinstance(exc, ua.UaStatusCodeError):
        name = _status_name(exc)
        why = _REFUSALS.get(name, "the server refused the session")
        return PlantConnectionError(f"{at}: {why} ({name})")
    if isinstance(exc, ua.UaError) and "No matching endpoints" in str(exc):
        return PlantConnectionError(f"{at} offers no {section.policy} SignAndEncrypt endpoint")
    if isinstance(exc, (OSError, ConnectionError, ua.UaError, EOFError)):
        return PlantConnectionError(f"cannot reach {at}: {_scrub(str(exc), password) or type(exc).__name__}")
    return exc
