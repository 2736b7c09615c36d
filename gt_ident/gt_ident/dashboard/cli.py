"""``gt-dashboard``: the dashboard page on a recorded bag or a gt-fleet result folder (no ROS graph needed).

    gt-dashboard --bag BAG [--port 5006] [--address 127.0.0.1] [--max-samples N]
    gt-dashboard --fleet RESULT_DIR [--port 5006]
    gt-dashboard --bag BAG --address 10.0.0.5 --certfile cert.pem --keyfile key.pem --users users
    gt-dashboard passwd users USER         # add USER / set their password (typed, or one line of stdin)

It serves until Ctrl-C / SIGTERM (exit 0); bad input (a bag that cannot be read, a folder without a fleet
table) prints the reason and exits 2. On an address other than loopback it serves only over TLS and behind
a login, and refuses to start (exit 2, one line naming what is missing) without both
(`gt_ident.dashboard.access`). The live page is the ROS node: ``ros2 run gt_ident dashboard``.
"""
from __future__ import annotations

import argparse
import getpass
import logging
import signal
import sys
import threading
from pathlib import Path
from typing import Sequence

from gt_ident.bag import BagError
from gt_ident.dashboard.access import Access, check_access
from gt_ident.dashboard.errors import DashboardAccessError, UsersFileError
from gt_ident.dashboard.state import DashboardState
from gt_ident.dashboard.users import DEFAULT_ITERATIONS, MIN_ITERATIONS, set_password


USAGE = """%(prog)s [-h] (--bag BAG | --fleet FLEET) [--port PORT] [--address ADDRESS]
                    [--max-samples MAX_SAMPLES] [--window-s WINDOW_S] [--certfile CERTFILE]
                    [--keyfile KEYFILE] [--users FILE] [--cookie-secret-file FILE] [--require-login]
       %(prog)s passwd [-h] [--iterations ITERATIONS] file user"""


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="gt-dashboard", description=__doc__.split("\n\n")[0], usage=USAGE)
    src = ap.add_mutually_exclusive_group()
    src.add_argument("--bag", type=Path, help="a rosbag2 MCAP bag folder (or one .mcap file)")
    src.add_argument("--fleet", type=Path, help="a gt-fleet valve-health result folder")
    ap.add_argument("--port", type=int, default=5006, help="TCP port (0: any free port); default 5006")
    ap.add_argument("--address", default="127.0.0.1", help="address to serve on; default 127.0.0.1")
    ap.add_argument("--max-samples", type=int, default=20000, help="rows shown per stream (thinned evenly)")
    ap.add_argument("--window-s", type=float, default=1e9, help="strip-chart width [s]; default: everything")
    sec = ap.add_argument_group("TLS and login (required off loopback)")
    sec.add_argument("--certfile", default="", help="TLS certificate (PEM, with its chain): the page is https")
    sec.add_argument("--keyfile", default="", help="its private key (PEM, no passphrase), unless in --certfile")
    sec.add_argument("--users", default="", metavar="FILE",
                     help="users file (owner-only; `gt-dashboard passwd FILE USER` adds users): log in to see the page")
    sec.add_argument("--cookie-secret-file", default="", metavar="FILE",
                     help="key that signs login cookies (owner-only, >= 32 bytes); default: a new one each start "
                          "(a restart logs everyone out)")
    sec.add_argument("--require-login", action="store_true", help="TLS and login on loopback too")
    sub = ap.add_subparsers(dest="command", metavar="passwd")
    pw = sub.add_parser("passwd", help="add a user to a users file or set their password",
                        description="Add USER to the users FILE (created owner-only) or replace their password. "
                                    "The password is typed twice on a terminal, else read as one line of stdin; "
                                    "never an argument.")
    pw.add_argument("file", type=Path, help="users file (mode 0600; one that others can read is refused)")
    pw.add_argument("user", help="user name: letters, digits and . _ @ -")
    pw.add_argument("--iterations", type=int, default=DEFAULT_ITERATIONS,
                    help=f"PBKDF2-SHA256 iterations (>= {MIN_ITERATIONS})")
    return ap


def _read_password() -> str:
    """The new password: typed twice without echo on a terminal, else the first line of stdin."""
    if sys.stdin.isatty():
        first, again = getpass.getpass("password: "), getpass.getpass("again: ")
        if first != again:
            raise UsersFileError("the two passwords differ")
        return first
    return sys.stdin.readline().rstrip("\r\n")


def passwd(file: Path, user: str, iterations: int) -> int:
    """``gt-dashboard passwd FILE USER``: 0, or 2 with the reason."""
    try:
        replaced = set_password(file, user, _read_password(), iterations)
    except (EOFError, KeyboardInterrupt):
        print("gt-dashboard passwd: no password given", file=sys.stderr)
        return 2
    except UsersFileError as exc:
        print(f"gt-dashboard passwd: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"gt-dashboard passwd: {file}: {exc.strerror}", file=sys.stderr)
        return 2
    print(f"gt-dashboard passwd: {'set the password of' if replaced else 'added'} {user} in {file}")
    return 0


def _login_log() -> None:
    from gt_ident.dashboard.auth import log

    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("gt-dashboard: %(asctime)s %(message)s"))
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    log.propagate = False


def main(argv: Sequence[str] | None = None) -> int:
    ap = _parser()
    args = ap.parse_args(argv)
    if args.command == "passwd":
        return passwd(args.file, args.user, args.iterations)
    if args.bag is None and args.fleet is None:
        ap.error("one of the arguments --bag --fleet is required (or the passwd command)")
    access = Access(certfile=args.certfile, keyfile=args.keyfile, users_file=args.users,
                    cookie_secret_file=args.cookie_secret_file, require_login=args.require_login)
    try:
        check_access(args.address, access)           # before a bag is read: a refusal comes at once
    except DashboardAccessError as exc:
        print(f"gt-dashboard: {exc}", file=sys.stderr)
        return 2
    from gt_ident.dashboard.server import DashboardServerError, serve

    if access.login:                      # logins and failed logins (never a password) on stderr
        _login_log()
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        if args.bag is not None:
            from gt_ident.dashboard.offline import load_bag

            state = DashboardState(max_samples=max(args.max_samples, 10), max_events=max(args.max_samples, 10))
            view = load_bag(args.bag, state)
            print(f"gt-dashboard: {view.bag}: " + ", ".join(f"{k} {v} rows" + (f" ({view.thinned[k]} thinned)"
                                                              if view.thinned.get(k) else "")
                                                              for k, v in view.rows.items()))
            server = serve(state, port=args.port, address=args.address, source=f"bag {args.bag}",
                           window_s=args.window_s, max_rows=max(args.max_samples, 10), access=access)
        else:
            from gt_ident.dashboard.fleet_page import FleetError, serve_fleet

            try:
                server = serve_fleet(args.fleet, port=args.port, address=args.address, access=access)
            except FleetError as exc:
                print(f"gt-dashboard: {exc}", file=sys.stderr)
                return 2
    except (BagError, OSError) as exc:
        print(f"gt-dashboard: {exc}", file=sys.stderr)
        return 2
    except (DashboardServerError, DashboardAccessError) as exc:
        print(f"gt-dashboard: {exc}", file=sys.stderr)
        return 2
    print(f"gt-dashboard: serving {server.url} (Ctrl-C to stop)", flush=True)
    try:
        while not stop.wait(0.5):
            pass
    finally:
        server.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
