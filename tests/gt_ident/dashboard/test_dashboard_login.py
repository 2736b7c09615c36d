"""The dashboard behind TLS and a login, served for real on 127.0.0.1 (``require_login``: the same rules as
off loopback, without listening anywhere else): no page, session or websocket without the login cookie,
the login form with its XSRF token, a wrong password answered 401 and throttled and never logged, the page
after the right one, logout, and the same through ``gt-dashboard`` and the ROS node."""
from __future__ import annotations

import asyncio
import http.client
import json
import logging
import re
import ssl
import subprocess
import sys
import threading
import time
from http.cookies import SimpleCookie
from pathlib import Path
from urllib.parse import urlencode, urlsplit

import pytest

from gt_ident.dashboard.access import Access
from gt_ident.dashboard.errors import DashboardAccessError
from gt_ident.dashboard.state import DashboardState
from gt_ident.dashboard.users import MIN_ITERATIONS, set_password
from ports import free_port as _free_port

pytest.importorskip("bokeh")

PASSWORD = "marmalade-sky-7"
WRONG = "quince-orchard-9"


class Browser:
    """A minimal HTTPS client that trusts only the test certificate and keeps cookies (never follows a
    redirect: the tests look at each answer)."""

    def __init__(self, url: str, cafile: Path) -> None:
        u = urlsplit(url)
        self.host, self.port = u.hostname, u.port
        self.ctx = ssl.create_default_context(cafile=str(cafile))
        self.cookies: dict[str, str] = {}
        self.set_cookies: list[str] = []

    def request(self, method: str, path: str, form: dict | None = None, cookies: dict | None = None):
        conn = http.client.HTTPSConnection(self.host, self.port, context=self.ctx, timeout=30)
        jar = self.cookies if cookies is None else cookies
        headers = {"Cookie": "; ".join(f"{k}={v}" for k, v in jar.items())} if jar else {}
        body = None
        if form is not None:
            body = urlencode(form)
            headers["Content-Type"] = "application/x-www-form-urlencoded"
        try:
            conn.request(method, path, body=body, headers=headers)
            r = conn.getresponse()
            text = r.read().decode("utf-8", "replace")
        finally:
            conn.close()
        for raw in r.headers.get_all("Set-Cookie") or []:
            self.set_cookies.append(raw)
            for name, morsel in SimpleCookie(raw).items():
                if morsel.value and "1970" not in morsel["expires"]:
                    self.cookies[name] = morsel.value
                else:
                    self.cookies.pop(name, None)
        return r.status, r.headers, text

    def login(self, user: str, password: str, nxt: str = "/"):
        status, _, _ = self.request("GET", f"/login?next={nxt}")
        assert status == 200 and "_xsrf" in self.cookies
        return self.request("POST", f"/login?next={nxt}", {"_xsrf": self.cookies["_xsrf"], "username": user,
                                                            "password": password})


@pytest.fixture
def users(tmp_path):
    path = tmp_path / "users"
    set_password(path, "operator", PASSWORD, MIN_ITERATIONS)
    return path


@pytest.fixture
def secure_server(tls, users):
    from gt_ident.dashboard.server import serve

    cert, key = tls
    st = DashboardState(max_samples=100, max_events=10)
    st.append("signals", 0.0, n_gp=100.0)
    srv = serve(st, port=0, address="127.0.0.1", source="test", update_ms=200,
                access=Access(certfile=str(cert), keyfile=str(key), users_file=str(users), require_login=True,
                              failure_delay_s=0.2))
    try:
        yield srv
    finally:
        srv.stop()


def _session_token(page: str) -> str:
    m = re.search(r'"token":\s*"([^"]+)"', page) or re.search(r"token&quot;:&quot;([^&]+)&quot;", page)
    assert m, "no session token on the page"
    return m.group(1)


def test_no_page_without_the_login_cookie(secure_server, tls):
    assert secure_server.url.startswith("https://127.0.0.1:")
    b = Browser(secure_server.url, tls[0])
    status, headers, _ = b.request("GET", "/")
    assert status == 302 and headers["Location"] == "/login?next=%2F"
    for path in ("/autoload.js?bokeh-autoload-element=x", "/metadata", "/ws"):
        assert b.request("GET", path)[0] == 403, path
    status, _, text = b.request("GET", "/login")
    assert status == 200 and 'name="password" type="password"' in text and 'name="_xsrf"' in text
    forged = {"gt_dashboard_user": "operator:0000000000000000"}
    assert b.request("GET", "/", cookies=forged)[0] == 302
    from tornado.web import create_signed_value

    other_key = create_signed_value(b"k" * 32, "gt_dashboard_user", "operator:0000000000000000").decode()
    assert b.request("GET", "/", cookies={"gt_dashboard_user": other_key})[0] == 302


def test_plain_http_gets_no_page(secure_server):
    u = urlsplit(secure_server.url)
    conn = http.client.HTTPConnection(u.hostname, u.port, timeout=10)
    with pytest.raises((OSError, http.client.HTTPException)):
        conn.request("GET", "/")
        r = conn.getresponse()
        assert r.status != 200
        r.read()
        raise ConnectionError(f"answered {r.status}")
    conn.close()


def test_a_login_form_post_without_its_xsrf_token_is_refused(secure_server, tls):
    b = Browser(secure_server.url, tls[0])
    status, _, _ = b.request("POST", "/login", {"username": "operator", "password": PASSWORD})
    assert status == 403 and "gt_dashboard_user" not in b.cookies


def test_wrong_password_is_refused_throttled_and_not_logged(secure_server, tls, caplog, capfd):
    caplog.set_level(logging.DEBUG)
    b = Browser(secure_server.url, tls[0])
    status, _, text = b.login("operator", WRONG)
    assert status == 401 and "Wrong user name or password" in text and "gt_dashboard_user" not in b.cookies
    status, headers, text = b.login("operator", PASSWORD)        # at once: locked out, not even checked
    assert status == 429 and int(headers["Retry-After"]) >= 1 and "gt_dashboard_user" not in b.cookies
    status, _, _ = b.login("intruder", PASSWORD + "-typed-as-name")
    assert status == 429
    deadline = time.monotonic() + 10
    while (status := b.login("nobody-" + WRONG, WRONG)[0]) == 429 and time.monotonic() < deadline:
        time.sleep(0.1)
    assert status == 401
    text = caplog.text + "".join(capfd.readouterr())
    assert "dashboard login failed for user operator from 127.0.0.1" in text
    assert "dashboard login failed for an unknown user name from 127.0.0.1" in text
    assert "too many failed logins" in text
    for secret in (WRONG, PASSWORD, "typed-as-name"):
        assert secret not in text
        assert not any(secret in str(r.args) or secret in r.getMessage() for r in caplog.records)


def test_right_password_serves_the_page_and_the_session(secure_server, tls, caplog):
    caplog.set_level(logging.INFO)
    b = Browser(secure_server.url, tls[0])
    status, headers, _ = b.login("operator", PASSWORD, nxt="/")
    assert status == 302 and headers["Location"] == "/"
    raw = next(c for c in b.set_cookies if c.startswith("gt_dashboard_user="))
    flags = {f.strip().lower() for f in raw.split(";")[1:]}
    assert {"secure", "httponly", "samesite=strict"} <= flags and any(f.startswith("expires=") for f in flags)
    status, _, page = b.request("GET", "/")
    assert status == 200 and "Bokeh" in page and 'id="gt-logout"' in page
    assert "dashboard login of operator from 127.0.0.1" in caplog.text and PASSWORD not in caplog.text
    token = _session_token(page)
    assert _websocket_first_message(secure_server.url, tls[0], token, b.cookies) == "ACK"
    assert _websocket_first_message(secure_server.url, tls[0], token, {}) is None      # no cookie, no data
    status, headers, _ = b.request("GET", "/logout")
    assert status == 302 and headers["Location"] == "/login" and "gt_dashboard_user" not in b.cookies
    kept = {"gt_dashboard_user": next(c for c in b.set_cookies if c.startswith("gt_dashboard_user=")).split(";")[0]
            .split("=", 1)[1]}
    assert b.request("GET", "/", cookies=kept)[0] == 302                                # a kept cookie is dead


def test_an_open_redirect_after_login_is_not_followed(secure_server, tls):
    b = Browser(secure_server.url, tls[0])
    status, headers, _ = b.login("operator", PASSWORD, nxt="//evil.example/")
    assert status == 302 and headers["Location"] == "/"


def test_a_changed_password_ends_the_old_login(secure_server, tls, users):
    b = Browser(secure_server.url, tls[0])
    assert b.login("operator", PASSWORD)[0] == 302
    assert b.request("GET", "/")[0] == 200
    set_password(users, "operator", "a-brand-new-one", MIN_ITERATIONS)
    assert b.request("GET", "/")[0] == 302
    assert b.login("operator", "a-brand-new-one")[0] == 302 and b.request("GET", "/")[0] == 200


def test_a_users_file_others_can_read_is_refused_before_and_while_serving(tls, users, secure_server, caplog):
    from gt_ident.dashboard.server import serve

    cert, key = tls
    users.chmod(0o644)
    with pytest.raises(DashboardAccessError, match="readable or writable by others"):
        serve(DashboardState(), port=0, access=Access(certfile=str(cert), keyfile=str(key), users_file=str(users),
                                                      require_login=True))
    b = Browser(secure_server.url, tls[0])             # the running one lets nobody in any more
    assert b.login("operator", PASSWORD)[0] == 401
    assert "users file unusable" in caplog.text


@pytest.mark.integration
def test_a_browser_logs_in_and_gets_the_live_page(secure_server, tls, caplog):
    """Headless Chromium over https: the form, then the page with its data (cookie and websocket origin as a
    browser sends them), then logout back to the form."""
    caplog.set_level(logging.INFO)
    from browser import chromium_or_skip, rows, wait_page_ready
    from playwright.sync_api import sync_playwright

    chromium = chromium_or_skip()
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, args=["--no-sandbox", "--headless=new",
                                                                      "--disable-gpu", "--disable-dev-shm-usage"])
        try:
            page = browser.new_page(ignore_https_errors=True)          # the test certificate is self-signed
            page.goto(secure_server.url, timeout=60000)
            assert "/login" in page.url
            page.fill("input[name=username]", "operator")
            page.fill("input[name=password]", PASSWORD)
            page.click("button[type=submit]")
            wait_page_ready(page, 90000)
            assert rows(page, "src_signals") == 1
            page.click("#gt-logout")
            page.wait_for_selector("input[name=password]", timeout=30000)
            assert "/login" in page.url
        finally:
            browser.close()
    assert "dashboard login of operator" in caplog.text and PASSWORD not in caplog.text


def _websocket_first_message(url: str, cafile: Path, token: str, cookies: dict) -> str | None:
    """The msgtype of the first message the server's websocket sends (None: it closed without one)."""
    from tornado.httpclient import HTTPRequest
    from tornado.websocket import websocket_connect

    u = urlsplit(url)

    async def go() -> str | None:
        headers = {"Origin": f"https://{u.netloc}"}
        if cookies:
            headers["Cookie"] = "; ".join(f"{k}={v}" for k, v in cookies.items())
        req = HTTPRequest(f"wss://{u.netloc}/ws", headers=headers, ssl_options=ssl.create_default_context(
            cafile=str(cafile)), connect_timeout=10, request_timeout=10)
        try:
            ws = await websocket_connect(req, subprotocols=["bokeh", token])
        except Exception:          # noqa: BLE001 - refused at the handshake: no message either
            return None
        try:
            msg = await asyncio.wait_for(ws.read_message(), 10)
        finally:
            ws.close()
        return None if msg is None else json.loads(msg).get("msgtype")

    return asyncio.run(go())


# -- the same through gt-dashboard and the node ---------------------------------------------------------------
def _fleet_folder(path: Path) -> Path:
    import datetime as dt

    import pyarrow as pa
    import pyarrow.parquet as pq

    path.mkdir()
    pq.write_table(pa.Table.from_pylist([dict(unit="unit-a", source="a.parquet", verdict="healthy", reason="r",
                                              end_time=dt.datetime(2026, 1, 1, tzinfo=dt.timezone.utc),
                                              max_abs_dpsi=0.001, argmax_u=40.0, band=0.004, tau=0.02)]),
                   path / "windows.parquet")
    return path


class Child:
    """A process whose output lines are collected by a thread; stopped by its pid."""

    def __init__(self, argv: list[str]) -> None:
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line)

    def wait_for(self, pattern: str, timeout: float) -> re.Match:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in list(self.lines):
                if m := re.search(pattern, line):
                    return m
            if self.proc.poll() is not None and not self._reader.is_alive():
                break
            time.sleep(0.1)
        raise AssertionError(f"no {pattern!r} within {timeout:g} s:\n" + "".join(self.lines))

    def stop(self) -> str:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        self._reader.join(10)
        return "".join(self.lines)


def test_cli_serves_the_fleet_page_behind_the_login(tmp_path, tls, users):
    cert, key = tls
    child = Child([sys.executable, "-m", "gt_ident.dashboard.cli", "--fleet", str(_fleet_folder(tmp_path / "f")),
                   "--port", str(_free_port()), "--require-login", "--certfile", str(cert), "--keyfile", str(key),
                   "--users", str(users)])
    try:
        url = child.wait_for(r"serving (https://127\.0\.0\.1:\d+/)", 60).group(1)
        b = Browser(url, cert)
        assert b.request("GET", "/")[0] == 302
        assert b.login("operator", WRONG)[0] == 401
        deadline = time.monotonic() + 10
        while (status := b.login("operator", PASSWORD)[0]) == 429 and time.monotonic() < deadline:
            time.sleep(0.2)
        assert status == 302
        status, _, page = b.request("GET", "/")
        assert status == 200 and "Bokeh" in page
    finally:
        out = child.stop()
    assert child.proc.returncode == 0, out
    assert "login failed for user operator from 127.0.0.1" in out and "login of operator" in out
    assert PASSWORD not in out and WRONG not in out


@pytest.mark.integration
def test_node_refuses_an_off_loopback_address_and_serves_behind_the_login(tmp_path, tls, users):
    pytest.importorskip("rclpy")
    cert, key = tls
    r = subprocess.run([sys.executable, "-m", "gt_ident.dashboard.node", "--ros-args", "-p", "address:=0.0.0.0",
                        "-p", "port:=0"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "refusing to serve on 0.0.0.0 (not loopback)" in r.stderr and "-p certfile:=CERT.pem" in r.stderr
    child = Child([sys.executable, "-m", "gt_ident.dashboard.node", "--ros-args", "-p", f"port:={_free_port()}",
                   "-p", "require_login:=true", "-p", f"certfile:={cert}", "-p", f"keyfile:={key}",
                   "-p", f"users_file:={users}", "-p", "cpu_priority:=normal"])
    try:
        url = child.wait_for(r"dashboard at (https://127\.0\.0\.1:\d+/)", 60).group(1)
        b = Browser(url, cert)
        assert b.request("GET", "/")[0] == 302
        assert b.login("operator", WRONG)[0] == 401
        child.wait_for(r"login failed for user operator from 127\.0\.0\.1", 10)
    finally:
        out = child.stop()
    assert PASSWORD not in out and WRONG not in out
