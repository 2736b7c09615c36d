"""An emulated unit ready to run over OPC UA: certificates, users, passwords and unit profiles in one folder.

    gt-opcua-plant-setup DIR [--port 4840] [--host 127.0.0.1] [--force]

writes, under DIR (mode 0700):

* ``pki/``: the server's and the bridge's application-instance certificates and the two trust folders
  (`gt_plant.certs.make_pki`: each side trusts exactly the other's certificate);
* ``secrets/gt-writer``, ``secrets/gt-reader``: random passwords (owner-only files);
* ``users.yaml``: the emulator's users (gt-writer may write gt's command and export tags, gt-reader only reads);
* ``gt_sim.yaml``: gt_sim's shipped profile with its ``opcua:`` section pointing at the endpoint, DIR's
  certificates and the writer's password file (what the bridge and gt's nodes take);
* ``gt_sim_monitor.yaml``: the same unit for a monitoring-only deployment: the reader, no command path and no
  exports.

Then ``gt-opcua-plant --profile DIR/gt_sim.yaml --pki DIR/pki --users DIR/users.yaml`` serves the unit and
``ros2 run gt_plant opcua_bridge --ros-args -p unit_profile:=DIR/gt_sim.yaml`` connects gt to it. Nothing
here holds a password but the files under ``secrets/``.
"""
from __future__ import annotations

import argparse
import os
import secrets
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import yaml

from gt_plant.certs import Pki, make_pki
from gt_plant.errors import PlantError
from gt_unit.errors import GtError

from .unit_profile import profile_dict

__all__ = ["EmulatedUnit", "make_emulated_unit", "main"]

#: What a monitoring-only (read-only user's) profile leaves out: the command path and the exports it may not write.
WRITING_KEYS = ("write", "echo", "permissive", "limits", "export")


@dataclass(frozen=True)
class EmulatedUnit:
    """The files of an emulated unit (see the module docstring)."""

    directory: Path
    endpoint: str
    pki: Pki
    users: Path
    writer_password_file: Path
    reader_password_file: Path
    profile: Path
    monitor_profile: Path

    def password(self, reader: bool = False) -> str:
        """A user's password (for a test's own client; never logged)."""
        return (self.reader_password_file if reader else self.writer_password_file).read_text().strip()


def _write_private(path: Path, text: str, force: bool) -> None:
    if path.exists() and not force:
        raise PlantError(f"{path} exists (give --force to replace it)")
    path.unlink(missing_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(text)


def _profile(endpoint: str, user: str, command: bool) -> dict:
    doc = profile_dict()
    section = dict(doc["opcua"])
    section.update(endpoint=endpoint, certificate="pki/bridge_cert.der", private_key="pki/bridge_key.pem",
                   trusted="pki/trusted", user={"name": user, "password_file": f"secrets/{user}"})
    if not command:
        for key in WRITING_KEYS:
            section.pop(key, None)
    doc["opcua"] = section
    return doc


def make_emulated_unit(directory: str | Path, port: int = 4840, host: str = "127.0.0.1",
                       force: bool = False) -> EmulatedUnit:
    """Write an emulated unit's folder (module docstring); PlantError when a file exists and not ``force``."""
    d = Path(directory)
    if not 0 < int(port) < 65536:
        raise PlantError(f"port {port} is not a TCP port")
    endpoint = f"opc.tcp://{host}:{int(port)}/gt/gt_sim"
    d.mkdir(parents=True, exist_ok=True)
    os.chmod(d, 0o700)
    pki = make_pki(d / "pki", hostnames=tuple(dict.fromkeys(("localhost", "127.0.0.1", host))), force=force)
    (d / "secrets").mkdir(exist_ok=True)
    os.chmod(d / "secrets", 0o700)
    pw = {u: d / "secrets" / u for u in ("gt-writer", "gt-reader")}
    for path in pw.values():
        _write_private(path, secrets.token_urlsafe(24) + "\n", force)
    users = {"users": [{"name": "gt-writer", "password_file": "secrets/gt-writer", "role": "write"},
                       {"name": "gt-reader", "password_file": "secrets/gt-reader", "role": "read"}]}
    files = {"users.yaml": users, "gt_sim.yaml": _profile(endpoint, "gt-writer", True),
             "gt_sim_monitor.yaml": _profile(endpoint, "gt-reader", False)}
    for name, doc in files.items():
        _write_private(d / name, yaml.safe_dump(doc, sort_keys=False), force)
    return EmulatedUnit(d, endpoint, pki, d / "users.yaml", pw["gt-writer"], pw["gt-reader"], d / "gt_sim.yaml",
                        d / "gt_sim_monitor.yaml")


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="gt-opcua-plant-setup", description=__doc__.split("\n\n")[0])
    ap.add_argument("directory", type=Path, help="folder to write the unit's files into")
    ap.add_argument("--port", type=int, default=4840, help="TCP port of the emulator's endpoint (default 4840)")
    ap.add_argument("--host", default="127.0.0.1", help="host of the endpoint and the certificates (default loopback)")
    ap.add_argument("--force", action="store_true", help="replace existing files")
    a = ap.parse_args(argv)
    try:
        u = make_emulated_unit(a.directory, a.port, a.host, a.force)
    except (GtError, OSError) as exc:
        print(f"gt-opcua-plant-setup: error: {exc}", file=sys.stderr)
        return 2
    print(f"emulated unit in {u.directory}:\n  gt-opcua-plant --profile {u.profile} --pki {u.pki.directory} "
          f"--users {u.users}\n  opcua_bridge unit_profile: {u.profile} (monitoring only: {u.monitor_profile})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
