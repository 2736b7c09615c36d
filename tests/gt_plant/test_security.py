"""gt_plant.security over a real asyncua server and client on 127.0.0.1: who gets a session, what each user
may do, and that passwords stay out of errors and logs. Every refusal here is something asyncua 2.1 accepts
unless configured (see the module docstring of gt_plant.security)."""
from __future__ import annotations

import asyncio
import logging
import socket
import traceback
from pathlib import Path

import pytest
from asyncua import Client, Server, ua
from asyncua.common.utils import Buffer
from asyncua.crypto.permission_rules import User, UserRole
from asyncua.crypto.security_policies import SecurityPolicyBasic256Sha256
from asyncua.ua import uaerrors
from asyncua.ua.ua_binary import struct_to_binary

from gt_plant.errors import CertificateError, PlantConnectionError, PlantUsersError
from gt_plant.security import PlantRuleset, PlantUser, caller, connect_client, load_users, password_of, secure_server
from gt_unit.errors import GtError

TIMEOUT_S = 10.0


async def _disconnect(client: Client) -> None:
    await asyncio.wait_for(client.disconnect(), 5.0)


async def _raw_client(url: str, pki=None, *, cert=None, key=None) -> Client:
    """An asyncua client set up by hand (no gt checks): secured with ``cert``/``key`` when given."""
    client = Client(url, timeout=4)
    client.application_uri = "urn:gt:plant:bridge"
    if cert is not None:
        await client.set_security(SecurityPolicyBasic256Sha256, str(cert), str(key),
                                  mode=ua.MessageSecurityMode.SignAndEncrypt)
    return client


async def _raw_session(client: Client, url: str, *, with_certificate: bool = True) -> None:
    """Open a channel and CreateSession directly (no client-side endpoint checks)."""
    await client.connect_socket()
    await client.send_hello()
    await client.open_secure_channel()
    desc = ua.ApplicationDescription(ApplicationUri=client.application_uri, ApplicationType=ua.ApplicationType.Client)
    params = ua.CreateSessionParameters(ClientNonce=b"\x01" * 32, ClientDescription=desc, EndpointUrl=url,
                                        SessionName="raw", RequestedSessionTimeout=10000)
    if with_certificate and client.security_policy.host_certificate:
        params.ClientCertificate = client.security_policy.host_certificate
    result = await client.uaclient.create_session(params)
    client._server_nonce = result.ServerNonce     # what activate_session signs


async def _raw_activate(client: Client, token) -> None:
    """ActivateSession with ``token``, signed as the channel requires (no client-side token policy check)."""
    policy = client.security_policy
    params = ua.ActivateSessionParameters()
    challenge = (policy.peer_certificate or b"") + (client._server_nonce or b"")
    params.ClientSignature.Algorithm = policy.AsymmetricSignatureURI or None
    params.ClientSignature.Signature = policy.asymmetric_cryptography.signature(challenge)
    params.UserIdentityToken = token
    await client.uaclient.activate_session(params)


def _password_token(user: str, password: str) -> ua.UserNameIdentityToken:
    return ua.UserNameIdentityToken(PolicyId="username", UserName=user, Password=password.encode())


async def _raw_login(url: str, token, *, cert=None, key=None, with_certificate: bool = True) -> None:
    """`_raw_client` (secured with ``cert``/``key`` when given), `_raw_session`, then `_raw_activate` with
    ``token``; the socket is closed at the end."""
    client = await _raw_client(url, cert=cert, key=key)
    await _raw_session(client, url, with_certificate=with_certificate)
    try:
        await _raw_activate(client, token)
    finally:
        client.disconnect_socket()


def test_writer_connects_over_sign_and_encrypt_and_writes(plant_server, plant_users, bridge_section, run_bounded):
    section = bridge_section(plant_server.url, user="gt-writer")

    async def go():
        client = await connect_client(section, password_of(section))
        try:
            assert client.security_policy.Mode == ua.MessageSecurityMode.SignAndEncrypt
            assert client.security_policy.URI == SecurityPolicyBasic256Sha256.URI
            node = client.get_node(plant_server.command_node)
            await node.write_value(ua.DataValue(ua.Variant(2.5, ua.VariantType.Double)))
            return await node.read_value(), await client.get_node(plant_server.speed_node).read_value()
        finally:
            await _disconnect(client)

    assert run_bounded(go(), TIMEOUT_S) == (2.5, plant_server.speed_value)
    assert plant_server.value("command") == 2.5


def test_server_offers_one_sign_and_encrypt_endpoint_with_username_tokens_only(plant_server, run_bounded):
    async def go():
        client = Client(plant_server.url, timeout=4)
        return await client.connect_and_get_server_endpoints()

    endpoints = run_bounded(go(), TIMEOUT_S)
    assert [(e.SecurityPolicyUri, e.SecurityMode) for e in endpoints] == [
        (SecurityPolicyBasic256Sha256.URI, ua.MessageSecurityMode.SignAndEncrypt)]
    assert [t.TokenType for t in endpoints[0].UserIdentityTokens] == [ua.UserTokenType.UserName]


def test_anonymous_is_refused_on_a_trusted_secure_channel(plant_server, pki, run_bounded):
    anonymous = ua.AnonymousIdentityToken(PolicyId="anonymous")
    with pytest.raises(uaerrors.BadIdentityTokenRejected):
        run_bounded(_raw_login(plant_server.url, anonymous, cert=pki.bridge_cert, key=pki.bridge_key), TIMEOUT_S)


def test_security_mode_none_is_refused_by_client_and_server(plant_server, plant_users, run_bounded):
    async def plain_client():
        client = Client(plant_server.url, timeout=4)
        client.set_user("gt-writer")
        client.set_password(plant_users.passwords["gt-writer"])
        await client.connect()

    with pytest.raises(ua.UaError, match="No matching endpoints"):          # asyncua's client checks
        run_bounded(plain_client(), TIMEOUT_S)

    right_password = _password_token("gt-writer", plant_users.passwords["gt-writer"])
    with pytest.raises(uaerrors.BadUserAccessDenied):                    # a None channel: one that does not
        run_bounded(_raw_login(plant_server.url, right_password), TIMEOUT_S)


def test_sign_only_is_refused(plant_server, pki, run_bounded, caplog):
    async def go():
        client = Client(plant_server.url, timeout=0.5)
        client.application_uri = "urn:gt:plant:bridge"
        await client.set_security(SecurityPolicyBasic256Sha256, str(pki.bridge_cert), str(pki.bridge_key),
                                  server_certificate=str(pki.server_cert), mode=ua.MessageSecurityMode.Sign)
        try:
            await client.connect()
        finally:
            client.disconnect_socket()

    with pytest.raises((asyncio.TimeoutError, ConnectionError)):     # the server drops the channel unanswered
        run_bounded(go(), TIMEOUT_S)
    assert f"No matching policy: {SecurityPolicyBasic256Sha256.URI}, {int(ua.MessageSecurityMode.Sign)}" \
        in caplog.text


def test_an_untrusted_client_certificate_is_refused_by_the_server(plant_server, stranger_pki, bridge_section,
                                                                run_bounded):
    section = bridge_section(plant_server.url, certificate=stranger_pki.bridge_cert,
                             private_key=stranger_pki.bridge_key)
    with pytest.raises(PlantConnectionError, match="does not trust gt's certificate.*BadCertificateUntrusted"):
        run_bounded(connect_client(section, password_of(section)), TIMEOUT_S)


def test_an_untrusted_channel_certificate_gets_no_session_even_without_a_session_certificate(
        plant_server, stranger_pki, plant_users, run_bounded):
    """CreateSession without a client certificate skips asyncua's certificate validator; the login still
    needs the channel's certificate to be trusted."""
    token = _password_token("gt-writer", plant_users.passwords["gt-writer"])
    login = _raw_login(plant_server.url, token, cert=stranger_pki.bridge_cert, key=stranger_pki.bridge_key,
                       with_certificate=False)
    with pytest.raises(uaerrors.BadUserAccessDenied):
        run_bounded(login, TIMEOUT_S)


def test_an_untrusted_server_certificate_is_refused_before_the_password_is_sent(plant_server, stranger_pki,
                                                                              bridge_section, run_bounded, caplog):
    section = bridge_section(plant_server.url, trusted=stranger_pki.trusted)   # trusts another server only
    with caplog.at_level(logging.INFO):
        with pytest.raises(CertificateError, match=f"not in the trust folder {stranger_pki.trusted}"):
            run_bounded(connect_client(section, password_of(section)), TIMEOUT_S)
    assert not [r for r in caplog.records if "login" in r.getMessage() or "Activate" in r.getMessage()]


def test_the_reader_reads_and_subscribes_but_may_not_write(plant_server, bridge_section, run_bounded):
    section = bridge_section(plant_server.url, user="gt-reader")
    plant_server.write("command", 1.0)

    class Handler:
        def __init__(self):
            self.values: asyncio.Queue = asyncio.Queue()

        def datachange_notification(self, node, val, data):
            self.values.put_nowait(val)

    async def go():
        client = await connect_client(section, password_of(section))
        try:
            node = client.get_node(plant_server.command_node)
            with pytest.raises(uaerrors.BadUserAccessDenied):
                await node.write_value(ua.DataValue(ua.Variant(9.0, ua.VariantType.Double)))
            speed = await client.get_node(plant_server.speed_node).read_value()
            handler = Handler()
            sub = await client.create_subscription(50, handler)
            await sub.subscribe_data_change(node)
            first = await asyncio.wait_for(handler.values.get(), 5.0)
            await asyncio.get_running_loop().run_in_executor(None, plant_server.write, "command", 4.0)
            second = await asyncio.wait_for(handler.values.get(), 5.0)
            await sub.delete()
            return speed, first, second
        finally:
            await _disconnect(client)

    assert run_bounded(go(), TIMEOUT_S) == (plant_server.speed_value, 1.0, 4.0)
    assert plant_server.value("command") == 4.0       # the refused write left no trace


def test_writers_write_only_writable_variables_and_gt_only_its_own_nodes(plant_server, bridge_section,
                                                                       run_bounded):
    async def write(user, node_id, value, vtype):
        section = bridge_section(plant_server.url, user=user)
        client = await connect_client(section, password_of(section))
        try:
            await client.get_node(node_id).write_value(ua.DataValue(ua.Variant(value, vtype)))
            return "ok"
        except uaerrors.BadUserAccessDenied:
            return "denied"
        finally:
            await _disconnect(client)

    async def go():
        return [await write("plant-admin", plant_server.speed_node, 1.0, ua.VariantType.Double),   # read-only
                await write("gt-writer", plant_server.permissive_node, True, ua.VariantType.Boolean),
                await write("plant-admin", plant_server.permissive_node, True, ua.VariantType.Boolean),
                await write("gt-writer", plant_server.command_node, 7.0, ua.VariantType.Double)]

    assert run_bounded(go(), TIMEOUT_S) == ["denied", "denied", "ok", "ok"]
    assert plant_server.value("speed") == plant_server.speed_value
    assert plant_server.value("permissive") is True and plant_server.value("command") == 7.0
    plant_server.write("permissive", False)


def _leaks(secret: str, caplog, exc: BaseException | None = None) -> list[str]:
    texts = [r.getMessage() for r in caplog.records]
    texts += [" ".join(traceback.format_exception(*r.exc_info)) for r in caplog.records if r.exc_info]
    texts += [repr(r.args) for r in caplog.records]
    if exc is not None:
        texts += [str(exc), repr(exc), "".join(traceback.format_exception(exc))]
    return [t for t in texts if secret in t]


@pytest.mark.parametrize("user, password", [("gt-writer", "wrong-Passw0rd-7f3a"), ("nobody", "wrong-Passw0rd-7f3a"),
                                            ("gt-reader", "writer's")])
def test_a_wrong_password_is_refused_and_no_password_shows(plant_server, plant_users, bridge_section, run_bounded,
                                                         caplog, user, password):
    if password == "writer's":
        password = plant_users.passwords["gt-writer"]    # another user's password
    section = bridge_section(plant_server.url, user="gt-writer" if user == "nobody" else user)
    section = type(section)(**{**section.__dict__, "user": type(section.user)(user, section.user.password_file)})
    caplog.set_level(logging.DEBUG)
    caplog.set_level(logging.DEBUG, logger="asyncua")     # whatever level an earlier test's emulator left it at
    with pytest.raises(PlantConnectionError, match="refused the user name or password") as err:
        run_bounded(connect_client(section, password), TIMEOUT_S)
    assert caplog.records, "nothing was logged at DEBUG: the leak check would prove nothing"
    for secret in (password, *plant_users.passwords.values()):
        assert not _leaks(secret, caplog, err.value)
    assert "login refused" in caplog.text


def test_a_successful_session_logs_no_password(plant_server, plant_users, bridge_section, run_bounded, caplog):
    section = bridge_section(plant_server.url, user="gt-writer")
    caplog.set_level(logging.DEBUG)
    caplog.set_level(logging.DEBUG, logger="asyncua")     # whatever level an earlier test's emulator left it at

    async def go():
        client = await connect_client(section, password_of(section))
        try:
            await client.get_node(plant_server.command_node).write_value(
                ua.DataValue(ua.Variant(0.5, ua.VariantType.Double)))
        finally:
            await _disconnect(client)

    run_bounded(go(), TIMEOUT_S)
    assert len(caplog.records) > 10
    assert not _leaks(plant_users.passwords["gt-writer"], caplog)


def test_connect_errors_for_an_unreachable_or_silent_endpoint(bridge_section, free_port, run_bounded):
    section = bridge_section(f"opc.tcp://127.0.0.1:{free_port()}/nothing")
    with pytest.raises(PlantConnectionError, match="cannot reach opc.tcp://127.0.0.1"):
        run_bounded(connect_client(section, "pw", timeout_s=2.0), TIMEOUT_S)
    with socket.socket() as silent:                  # listens, never answers
        silent.bind(("127.0.0.1", 0))
        silent.listen(1)
        section = bridge_section(f"opc.tcp://127.0.0.1:{silent.getsockname()[1]}/silent")
        with pytest.raises(PlantConnectionError, match=r"within 0\.5 s"):
            run_bounded(connect_client(section, "pw", timeout_s=0.5), TIMEOUT_S)
    with pytest.raises(PlantConnectionError, match="non-empty password"):
        run_bounded(connect_client(section, ""), TIMEOUT_S)


def test_gt_files_are_checked_before_connecting(tmp_path, pki, stranger_pki, bridge_section, run_bounded):
    loose = tmp_path / "loose_key.pem"
    loose.write_bytes(pki.bridge_key.read_bytes())
    loose.chmod(0o644)
    url = "opc.tcp://127.0.0.1:1/never"
    empty = tmp_path / "empty"
    empty.mkdir()
    cases = [
        (bridge_section(url, private_key=loose), r"loose_key\.pem is readable by others \(mode 644; chmod 600\)"),
        (bridge_section(url, private_key=stranger_pki.bridge_key), "does not belong to certificate"),
        (bridge_section(url, certificate=tmp_path / "none.der"), r"cannot read certificate .*none\.der"),
        (bridge_section(url, trusted=empty), "holds no certificate"),
        (bridge_section(url, policy="Basic128Rsa15"), "security policy must be one of"),
    ]
    for section, match in cases:
        with pytest.raises(CertificateError, match=match):
            run_bounded(connect_client(section, "pw"), TIMEOUT_S)


def test_garbage_in_a_trust_folder_is_a_certificate_error_for_server_and_client(tmp_path, pki, plant_users,
                                                                                bridge_section, run_bounded):
    d = tmp_path / "trusted"
    d.mkdir()
    (d / "server_cert.der").write_bytes(pki.server_cert.read_bytes())
    (d / "truncated.der").write_bytes(pki.server_cert.read_bytes()[:100])
    with pytest.raises(CertificateError, match=r"truncated\.der is not an X\.509 certificate"):
        run_bounded(connect_client(bridge_section("opc.tcp://127.0.0.1:1/x", trusted=d), "pw"), TIMEOUT_S)
    with pytest.raises(CertificateError, match=r"truncated\.der is not an X\.509 certificate"):
        run_bounded(secure_server(Server(), policy="Basic256Sha256", certificate=pki.server_cert,
                                  private_key=pki.server_key, trusted=d, users=plant_users.users), TIMEOUT_S)


def test_secure_server_refuses_what_it_cannot_serve(pki, plant_users, run_bounded):
    base = {"certificate": pki.server_cert, "private_key": pki.server_key, "trusted": pki.server_trusted,
            "users": plant_users.users}
    for policy in ("None", "Basic256", "Basic128Rsa15"):
        with pytest.raises(CertificateError, match="security policy must be one of"):
            run_bounded(secure_server(Server(), **{**base, "policy": policy}), TIMEOUT_S)
    with pytest.raises(PlantUsersError, match="at least one user"):
        run_bounded(secure_server(Server(), **{**base, "policy": "Basic256Sha256", "users": ()}), TIMEOUT_S)
    with pytest.raises(CertificateError, match="does not belong"):
        run_bounded(secure_server(Server(), **{**base, "policy": "Basic256Sha256",
                                               "private_key": pki.bridge_key}), TIMEOUT_S)


def test_secure_server_before_init_serves_the_certificate_uri(pki, plant_users, bridge_section, free_port,
                                                              run_bounded):
    url = f"opc.tcp://127.0.0.1:{free_port()}/gt/early"
    section = bridge_section(url, user="gt-reader")

    async def go():
        server = Server()
        await secure_server(server, policy="Basic256Sha256", certificate=pki.server_cert,
                            private_key=pki.server_key, trusted=pki.server_trusted, users=plant_users.users)
        await server.init()
        server.set_endpoint(url)
        await server.start()
        try:
            client = await connect_client(section, password_of(section))
            try:
                return server.get_application_uri(), (await server.get_namespace_array())[1]
            finally:
                await _disconnect(client)
        finally:
            await asyncio.wait_for(server.stop(), 5.0)

    assert run_bounded(go(), 20.0) == ("urn:gt:plant:server", "urn:gt:plant:server")


def _users_file(tmp_path: Path, body: str, secrets_: dict[str, tuple[str, int]] | None = None) -> Path:
    (tmp_path / "secrets").mkdir(exist_ok=True)
    for name, (text, mode) in (secrets_ or {}).items():
        f = tmp_path / "secrets" / name
        f.write_text(text)
        f.chmod(mode)
    p = tmp_path / "users.yaml"
    p.write_text(body)
    return p


def test_load_users_reads_roles_and_resolves_password_files_against_the_file(tmp_path):
    p = _users_file(tmp_path, "users:\n  - {name: gt-writer, password_file: secrets/w, role: write}\n"
                              "  - {name: gt-reader, password_env: GT_TEST_READER_PW, role: read}\n",
                    {"w": ("s3cret-w\n", 0o600)})
    users = load_users(p, environ={"GT_TEST_READER_PW": "s3cret-r"})
    assert users == (PlantUser("gt-writer", tmp_path / "secrets" / "w", None, True),
                     PlantUser("gt-reader", None, "GT_TEST_READER_PW", False))
    assert users[0].password() == "s3cret-w"
    assert users[1].password({"GT_TEST_READER_PW": "s3cret-r"}) == "s3cret-r"
    assert "s3cret" not in repr(users)


@pytest.mark.parametrize("body, secrets_, match", [
    ("users:\n  - {name: w, password_file: secrets/w, role: write}\n", {"w": ("pw\n", 0o644)},
     r"users\[0\] \(w\): password_file: .*secrets/w is readable by others \(mode 644; chmod 600\)"),
    ("users:\n  - {name: w, password_file: secrets/w, role: write}\n", {"w": ("pw\n", 0o604)},
     "is readable by others"),
    ("users:\n  - {name: w, password_file: secrets/none, role: write}\n", {}, r"users\[0\] \(w\): .*cannot read"),
    ("users:\n  - {name: w, password_env: GT_TEST_NOT_SET_PW, role: read}\n", {},
     "environment variable GT_TEST_NOT_SET_PW is not set"),
    ("users:\n  - {name: w, password: hunter2, role: write}\n", {}, "a password never goes into the users file"),
    ("users:\n  - {name: w, password_env: X, role: admin}\n", {}, "role must be write, read or operate, got 'admin'"),
    ("users:\n  - {name: w, password_env: X, password_file: y, role: read}\n", {}, "exactly one of"),
    ("users:\n  - {name: 'a b', password_env: X, role: read}\n", {}, "name must be"),
    ("users:\n  - {name: w, password_env: X, role: read, extra: 1}\n", {}, r"unknown key\(s\) \['extra'\]"),
    ("users:\n  - {name: w, password_env: GT_TEST_PW, role: read}\n  - {name: w, password_env: GT_TEST_PW, "
     "role: write}\n", {}, r"users\[1\] \(w\): the name is given twice"),
    ("users: []\n", {}, "non-empty list of users"),
    ("people: []\n", {}, "one key, users"),
    ("users: [\n", {}, "is not a YAML users file"),
])
def test_a_users_file_that_cannot_be_used_is_refused_with_the_entry(tmp_path, body, secrets_, match):
    p = _users_file(tmp_path, body, secrets_)
    with pytest.raises(PlantUsersError, match=match) as err:
        load_users(p, environ={"GT_TEST_PW": "pw-of-test"})
    assert isinstance(err.value, GtError) and "hunter2" not in str(err.value) and "pw-of-test" not in str(err.value)
    with pytest.raises(PlantUsersError, match="cannot read users file"):
        load_users(tmp_path / "missing.yaml")


def test_asyncua_request_log_records_lose_the_user_token():
    logger = logging.getLogger("asyncua.client.ua_client.UASocketProtocol")
    request = ua.ActivateSessionRequest()
    request.Parameters.UserIdentityToken = ua.UserNameIdentityToken(UserName="gt-writer", Password=b"pa55-in-log")
    record = logger.makeRecord(logger.name, logging.DEBUG, __file__, 1, "Sending: %s", (request,), None)
    assert logger.filter(record)
    assert record.getMessage() == ("Sending: ActivateSessionRequest(UserNameIdentityToken of 'gt-writer'; "
                                   "secrets not logged)")


def test_the_session_validator_refuses_an_untrusted_server_even_past_the_first_check(
        plant_server, stranger_pki, bridge_section, run_bounded, monkeypatch, caplog):
    """Two checks of the server certificate: before the channel opens and asyncua's validator at
    CreateSession (before ActivateSession sends the password); the second holds alone too."""
    from gt_plant import security

    real = security._FolderTrustStore.trusts_der
    monkeypatch.setattr(security._FolderTrustStore, "trusts_der",
                        lambda self, der: True if self.trust_locations == [stranger_pki.trusted] else real(self, der))
    section = bridge_section(plant_server.url, trusted=stranger_pki.trusted)
    caplog.set_level(logging.INFO)
    with pytest.raises(CertificateError, match="presents a certificate gt does not accept .BadCertificateUntrusted"):
        run_bounded(connect_client(section, password_of(section)), TIMEOUT_S)
    assert "Activate session request" not in caplog.text


def test_secure_server_refuses_bad_user_settings(pki, plant_users, run_bounded):
    base = {"policy": "Basic256Sha256", "certificate": pki.server_cert, "private_key": pki.server_key,
            "trusted": pki.server_trusted, "users": plant_users.users}
    cases = [({"write_nodes": {"gt-reader": ["ns=2;s=X"]}}, "'gt-reader' is not a user with role write"),
             ({"write_nodes": {"gt-writer": "ns=2;s=X"}}, "must be a list of node ids"),
             ({"write_nodes": {"gt-writer": ["not a node id"]}}, "not a node id list"),
             ({"operator_methods": "ns=2;s=X"}, "operator_methods must be a list"),
             ({"operator_methods": ["not a node id"]}, "operator_methods: not a node id list"),
             ({"users": (*plant_users.users, plant_users.users[0])}, "user names must be unique")]
    for extra, match in cases:
        with pytest.raises(PlantUsersError, match=match):
            run_bounded(secure_server(Server(), **{**base, **extra}), TIMEOUT_S)


def test_a_policy_the_server_does_not_offer_is_a_connection_error(plant_server, bridge_section, run_bounded):
    section = bridge_section(plant_server.url, policy="Aes256Sha256RsaPss")
    with pytest.raises(PlantConnectionError, match="offers no Aes256Sha256RsaPss SignAndEncrypt endpoint"):
        run_bounded(connect_client(section, password_of(section)), TIMEOUT_S)


def test_operators_call_the_alarm_methods_and_everyone_else_only_condition_refresh(tmp_path):
    """The ruleset on CallRequests: an operator calls the standard alarm methods and the server's own, but
    writes nothing; readers and writers call ConditionRefresh only; a request mixing methods is refused whole;
    an admitted request notes its user."""
    p = _users_file(tmp_path, "users:\n  - {name: gt-writer, password_env: GT_TEST_W_PW, role: write}\n"
                              "  - {name: gt-reader, password_env: GT_TEST_R_PW, role: read}\n"
                              "  - {name: op, password_env: GT_TEST_O_PW, role: operate}\n", {})
    users = load_users(p, environ={"GT_TEST_W_PW": "w", "GT_TEST_R_PW": "r", "GT_TEST_O_PW": "o"})
    assert users[2] == PlantUser("op", None, "GT_TEST_O_PW", False, True) and not users[1].can_operate
    own = "ns=2;s=Unit.Alarm.Acknowledge"
    rules = PlantRuleset(users, operator_methods=[own])
    ack, refresh = ua.NodeId(ua.ObjectIds.AcknowledgeableConditionType_Acknowledge), \
        ua.NodeId(ua.ObjectIds.ConditionType_ConditionRefresh)
    shelve = ua.NodeId(ua.ObjectIds.ShelvedStateMachineType_TimedShelve)
    other = ua.NodeId(ua.ObjectIds.Server_GetMonitoredItems)
    call = ua.NodeId(ua.ObjectIds.CallRequest_Encoding_DefaultBinary)
    write = ua.NodeId(ua.ObjectIds.WriteRequest_Encoding_DefaultBinary)
    read = ua.NodeId(ua.ObjectIds.ReadRequest_Encoding_DefaultBinary)

    def body(*methods):
        reqs = [ua.CallMethodRequest(ObjectId=ua.NodeId(2253), MethodId=m) for m in methods]
        return Buffer(struct_to_binary(ua.CallParameters(MethodsToCall=reqs)))

    def may(name, action, b=None):
        return rules.check_validity(User(role=UserRole.User, name=name), action, b if b is not None else body())

    assert [may("op", call, body(m)) for m in (ack, shelve, refresh, ua.NodeId.from_string(own), other)] == \
        [True, True, True, True, False]
    assert may("op", read) and not may("op", write)
    for name in ("gt-writer", "gt-reader"):
        assert may(name, call, body(refresh)) and not may(name, call, body(ack)) and not may(name, call, body(shelve))
        assert not may(name, call, body(refresh, ack)) and not may(name, call, body())
    assert not may("nobody", call, body(refresh)) and not may("op", call, Buffer(b"\x01"))
    caller.set(None)
    assert may("op", call, body(ack)) and caller.get() == "op"
