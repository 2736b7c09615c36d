"""``gt-plant``: the plant connection's command-line tools.

    gt-plant certs DIR [--hostname H ...] [--force] [--days N]

writes the OPC UA application-instance certificates and keys of the plant server and gt's bridge, and each
side's trust folder, under DIR (`gt_plant.certs.make_pki`). Exit 0, or 2 with one line
``gt-plant: error: ...`` when the arguments or the files cannot be used (no traceback).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from gt_plant.certs import DEFAULT_HOSTNAMES, make_pki
from gt_unit.errors import GtError

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="gt-plant", description="Tools for gt's OPC UA connection to a plant.")
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("certs", help="write the server's and the bridge's certificates, keys and trust folders",
                       description="Write server_cert.der, server_key.pem, bridge_cert.der, bridge_key.pem, "
                                   "trusted/ (what the bridge trusts) and server_trusted/ (what the server "
                                   "trusts) under DIR; keys 0600, folders 0700.")
    c.add_argument("directory", metavar="DIR", type=Path, help="folder to write (created if missing)")
    c.add_argument("--hostname", action="append", metavar="H",
                   help="DNS name or IP address for the certificates' SubjectAltName (repeat; default: "
                        f"{' '.join(DEFAULT_HOSTNAMES)})")
    c.add_argument("--force", action="store_true", help="replace existing files")
    c.add_argument("--days", type=int, default=3650, help="validity in days (default 3650)")
    return p


def _certs(args: argparse.Namespace) -> None:
    hostnames = tuple(args.hostname) if args.hostname else DEFAULT_HOSTNAMES
    pki = make_pki(args.directory, hostnames, force=args.force, days=args.days)
    print(f"wrote {pki.directory}: server_cert.der server_key.pem bridge_cert.der bridge_key.pem "
          f"trusted/server_cert.der server_trusted/bridge_cert.der (hostnames {', '.join(hostnames)})")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``gt-plant`` command line; returns the exit status."""
    args = _parser().parse_args(argv)
    try:
        if args.command == "certs":
            _certs(args)
    except GtError as exc:
        print("gt-plant: error: " + " ".join(str(exc).splitlines()), file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
