"""The dashboard's login: a Bokeh `AuthProvider` over the users file, with a login page, a logout and a throttle.

Bokeh asks ``get_user_async`` on every page, session and websocket request; it answers with the user named in a
signed cookie (tornado's ``set_secure_cookie``: HMAC with the cookie secret, Secure, HttpOnly,
SameSite=Strict, valid `MAX_AGE_DAYS`) that also carries the fingerprint of that user's stored password, so a
changed password or a removed user ends the sessions opened with the old one. Without one, Bokeh redirects
to ``/login``: a form (with tornado's XSRF token) posted back to it. The password is checked in a worker
thread (PBKDF2 takes ~0.2 s of CPU; the page sessions of the server thread keep running). A failed login is
logged with the client address and, if the name exists, the name, never the password (a name that does
not exist may be a password typed into the wrong field); it is answered after ``failure_delay_s``, and then
its client address is locked out for that long again, doubling with each failure in a row up to
`Throttle.cap_s`: attempts meanwhile, and a second attempt while one is being checked, get 429 without a
password check.
"""
from __future__ import annotations

import asyncio
import hmac
import logging
import math
import secrets
import time
from typing import Callable
from urllib.parse import quote

from bokeh.server.auth_provider import AuthProvider
from bokeh.server.views.doc_handler import DocHandler
from bokeh.server.views.root_handler import RootHandler
from tornado.escape import xhtml_escape
from tornado.ioloop import IOLoop
from tornado.web import HTTPError, RequestHandler

from gt_ident.dashboard.access import Access
from gt_ident.dashboard.errors import UsersFileError
from gt_ident.dashboard.users import Users, cookie_secret

__all__ = ["COOKIE", "MAX_AGE_DAYS", "PasswordAuth", "Throttle", "server_options"]

log = logging.getLogger("gt_ident.dashboard.auth")
COOKIE = "gt_dashboard_user"
MAX_AGE_DAYS = 0.5
COOKIE_FLAGS = dict(secure=True, httponly=True, samesite="Strict")


class Throttle:
    """Per client address: after ``n`` failed logins in a row, no attempt for ``min(base_s * 2**(n-1), cap_s)``
    seconds after the last; at most one attempt being checked at a time. Remembers at most ``max_keys``
    addresses (the oldest forgotten first)."""

    cap_s = 30.0

    def __init__(self, base_s: float = 1.0, max_keys: int = 4096,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.base_s, self.max_keys, self.clock = base_s, max_keys, clock
        self._fails: dict[str, tuple[int, float]] = {}     # address -> (failures in a row, locked until)
        self._busy: set[str] = set()

    def wait_s(self, key: str) -> float:
        """Seconds until ``key`` may try again (0: now)."""
        return max(0.0, self._fails.get(key, (0, 0.0))[1] - self.clock())

    def begin(self, key: str) -> bool:
        """Start an attempt of ``key``; False if it is locked out or already has one being checked."""
        if key in self._busy or self.wait_s(key) > 0:
            return False
        self._busy.add(key)
        return True

    def end(self, key: str, ok: bool) -> float:
        """Finish the attempt; the lockout it leaves [s]."""
        self._busy.discard(key)
        if ok:
            self._fails.pop(key, None)
            return 0.0
        n = self._fails.pop(key, (0, 0.0))[0] + 1
        lock = min(self.base_s * 2.0 ** (n - 1), self.cap_s)
        self._fails[key] = (n, self.clock() + lock)
        while len(self._fails) > self.max_keys:
            del self._fails[next(iter(self._fails))]
        return lock


def _safe_next(url: str) -> str:
    """Where to go after logging in: a path of this server only (no redirect elsewhere)."""
    return url if url.startswith("/") and not url.startswith(("//", "/\\")) else "/"


FORM = """<!DOCTYPE html><html><head><meta charset="utf-8"><title>gt dashboard: log in</title></head>
<body style="font-family:sans-serif;max-width:22em;margin:4em auto">
<h2>gt dashboard</h2><p id="gt-login-message" style="color:#b00">{message}</p>
<form method="post" action="{action}">{xsrf}
<p><label>User <input name="username" autocomplete="username" autofocus required></label></p>
<p><label>Password <input name="password" type="password" autocomplete="current-password" required></label></p>
<p><button type="submit">Log in</button></p></form></body></html>"""


class LoginHandler(RequestHandler):
    """``GET /login``: the form; ``POST /login``: check the password, set the cookie, go back to the page."""

    def _form(self, status: int, message: str = "") -> None:
        nxt = _safe_next(self.get_argument("next", "/"))
        self.set_status(status)
        self.set_header("Cache-Control", "no-store")
        self.finish(FORM.format(message=xhtml_escape(message), xsrf=self.xsrf_form_html(),
                                action=xhtml_escape(f"{self.request.path}?next={quote(nxt)}")))

    def get(self) -> None:
        self._form(200)

    async def post(self) -> None:
        auth: PasswordAuth = self.application.auth_provider      # type: ignore[attr-defined]
        who = self.request.remote_ip or "?"
        name = self.get_body_argument("username", "")
        if not auth.throttle.begin(who):
            wait = auth.throttle.wait_s(who)
            log.warning("dashboard login from %s refused: too many failed logins (try again in %.1f s)", who, wait)
            self.set_header("Retry-After", str(max(1, math.ceil(wait))))
            return self._form(429, f"Too many failed logins: try again in {max(1, math.ceil(wait))} s.")
        ok = False
        try:
            ok = await IOLoop.current().run_in_executor(None, auth.users.verify, name,
                                                        self.get_body_argument("password", ""))
            if not ok:                      # the answer waits, and the lockout starts after it
                await asyncio.sleep(auth.delay_s)
        finally:
            lock = auth.throttle.end(who, ok)
        if ok:
            fp = auth.users.lookup(name).fingerprint()            # type: ignore[union-attr]
            self.set_secure_cookie(COOKIE, f"{name}:{fp}", expires_days=MAX_AGE_DAYS, **COOKIE_FLAGS)
            log.info("dashboard login of %s from %s", name, who)
            return self.redirect(_safe_next(self.get_argument("next", "/")))
        try:
            known = f"user {name}" if name in auth.users.current() else "an unknown user name"
        except UsersFileError as exc:
            known = "a user (nobody can log in now)"
            log.error("dashboard users file unusable: %s", exc)
        log.warning("dashboard login failed for %s from %s (next attempt in %.1f s)", known, who, lock)
        self._form(401, "Wrong user name or password.")


class LogoutHandler(RequestHandler):
    """``GET /logout``: end the login (its cookie is no longer accepted, even if kept) and show the form."""

    def get(self) -> None:
        raw = self.get_cookie(COOKIE)
        if raw and self.get_secure_cookie(COOKIE, max_age_days=MAX_AGE_DAYS):     # only a genuine one is kept
            self.application.auth_provider.revoke(raw)          # type: ignore[attr-defined]
        self.clear_cookie(COOKIE, **COOKIE_FLAGS)
        self.redirect("/login")


class PasswordAuth(AuthProvider):
    """Bokeh's auth hooks over a `Users` file (``auth_provider=`` of the Bokeh server)."""

    def __init__(self, users: Users, delay_s: float = 1.0) -> None:
        self.users, self.delay_s, self.throttle = users, delay_s, Throttle(base_s=delay_s)
        self._revoked: dict[str, float] = {}         # cookie of a logout -> when it would have expired
        super().__init__()

    def revoke(self, cookie: str) -> None:
        """Refuse this login cookie from now on (a logout); forgotten once it would have expired anyway."""
        now = time.time()
        self._revoked = {c: t for c, t in self._revoked.items() if t > now}
        self._revoked[cookie] = now + MAX_AGE_DAYS * 86400.0

    def _user(self, handler: RequestHandler) -> str | None:
        if handler.get_cookie(COOKIE, "") in self._revoked:
            return None
        raw = handler.get_secure_cookie(COOKIE, max_age_days=MAX_AGE_DAYS)
        if not raw:
            return None
        name, _, fp = raw.decode("utf-8", "replace").partition(":")
        cred = self.users.lookup(name)
        return name if cred is not None and hmac.compare_digest(cred.fingerprint(), fp) else None

    async def _user_async(self, handler: RequestHandler) -> str | None:
        """Bokeh awaits this in ``prepare``, before a handler runs. Without a login, the page itself is
        redirected to the form; everything else (the websocket, autoload.js, metadata) is refused there
        with 403, before a handshake or a session is begun."""
        user = self._user(handler)
        if user is None and not isinstance(handler, (DocHandler, RootHandler)):
            raise HTTPError(403, "log in first")
        return user

    @property
    def get_user_async(self):
        return self._user_async

    @property
    def login_url(self) -> str:
        return "/login"

    @property
    def login_handler(self) -> type[RequestHandler]:
        return LoginHandler

    @property
    def logout_url(self) -> str:
        return "/logout"

    @property
    def logout_handler(self) -> type[RequestHandler]:
        return LogoutHandler


def server_options(access: Access) -> dict[str, object]:
    """The Bokeh ``Server`` keyword arguments of ``access``: TLS files, and with a login the auth provider,
    the cookie secret, XSRF-protected forms and signed session ids. Nothing for an open loopback page."""
    opts: dict[str, object] = {}
    if access.tls:
        opts.update(ssl_certfile=access.certfile, ssl_keyfile=access.keyfile or None)
    if access.login:
        opts.update(auth_provider=PasswordAuth(Users(access.users_file), access.failure_delay_s),
                    cookie_secret=cookie_secret(access.cookie_secret_file), xsrf_cookies=True,
                    xsrf_cookie_kwargs=dict(COOKIE_FLAGS), sign_sessions=True, secret_key=secrets.token_bytes(32))
    return opts
