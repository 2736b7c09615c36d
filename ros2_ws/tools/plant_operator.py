"""The plant emulator as the demo's scenario driver: its process and its operator console (no ROS).

`start_emulator` starts ``gt-opcua-plant`` (gt_sim's turbine behind a secured OPC UA server) on an emulated
unit's folder (`gt_sim.plant_setup.make_emulated_unit`) in lockstep with gt's heartbeat, with its operator
console on stdin. `PlantOperator` speaks that console with the names and returns of the sim node's services
that the demo's stages call through `graph_client.GraphClient` (``set_load``, ``set_fault``,
``set_excitation``, ``set_scenario``; each returns an object with ``success`` and ``message``), so the same
stage code drives either plant. A call returns once the emulator answered ``ok: ...`` or ``refused: ...``:
it applies a console line to its simulator between two samples, so, as with the sim node's services, the
change holds from the next sample on. Every wait is bounded (`PlantConsoleError` says which one ran out or
that the emulator is gone). `EmulatorProcess.stop` ends it by its pid (SIGINT, then SIGTERM, then SIGKILL)
and returns the run's figures it prints on exit (samples, wall seconds, samples per second, lockstep
timeouts).

The console lines (`gt_sim.plant_tags.console`): ``load L [RAMP_PER_S]``, ``fault on [SCALE]`` / ``fault
off``, ``excitation R_E_PCT FUEL VIGV LOAD`` / ``excitation off``, ``permissive on|off``.
"""
from __future__ import annotations

import json
import os
import queue
import signal
import socket
import subprocess
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Sequence

__all__ = ["EmulatorProcess", "PlantConsoleError", "OperatedClient", "PlantOperator", "Reply", "emulator_command", "excitation_line",
           "fault_line", "free_port", "load_line", "parse_reply", "start_emulator", "summary_of"]

#: Wall seconds a console line may take to be answered (the emulator answers between two samples).
REPLY_TIMEOUT_S = 30.0
#: What the emulator prints on exit, on stderr, before the run's figures as JSON.
SUMMARY_MARK = "finished: "


class PlantConsoleError(RuntimeError):
    """The emulator's console did not answer in time, or the emulator is not running (the message says which)."""


@dataclass(frozen=True)
class Reply:
    """The emulator's answer to one console line, as a service response reads: ``success`` and ``message``."""

    success: bool
    message: str


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port on ``host`` that nothing listens on now (bound to port 0, then released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def _number(x: float) -> str:
    v = float(x)
    if v != v or v in (float("inf"), float("-inf")):
        raise ValueError(f"not a finite number: {x!r}")
    return repr(v)


def load_line(fraction: float, ramp_per_s: float = 0.0) -> str:
    """``load L [RAMP]``: the load set point, stepped (ramp 0) or ramped at ``ramp_per_s``."""
    return f"load {_number(fraction)}" + (f" {_number(ramp_per_s)}" if float(ramp_per_s) != 0.0 else "")


def fault_line(enabled: bool, scale: float = 1.0) -> str:
    """``fault on SCALE`` / ``fault off``: the valve contamination (3.38) and its scale."""
    return f"fault on {_number(scale)}" if enabled else "fault off"


def excitation_line(enabled: bool, r_e: float = 0.0, fuel: float = 0.0, vigv: float = 0.0, load: float = 0.0) -> str:
    """``excitation R_E_PCT FUEL VIGV LOAD`` / ``excitation off``, the sim node's set_excitation fields."""
    if not enabled:
        return "excitation off"
    return "excitation " + " ".join(_number(v) for v in (r_e, fuel, vigv, load))


def parse_reply(line: str) -> Reply | None:
    """An ``ok: ...`` / ``refused: ...`` line as a `Reply`; None for any other line."""
    text = line.strip()
    for mark, ok in (("ok:", True), ("refused:", False)):
        if text.startswith(mark):
            return Reply(ok, text[len(mark):].strip())
    return None


def summary_of(lines: Sequence[str]) -> dict:
    """The run's figures the emulator printed on exit (the last ``finished: {...}`` line), {} without one."""
    for line in reversed(lines):
        at = line.find(SUMMARY_MARK)
        if at >= 0:
            try:
                out = json.loads(line[at + len(SUMMARY_MARK):])
            except ValueError:
                return {}
            return out if isinstance(out, dict) else {}
    return {}


class PlantOperator:
    """The emulator's operator console behind the sim node's service names (module docstring). ``send``
    writes a line, ``replies`` yields the answers; one line at a time (thread-safe)."""

    def __init__(self, send, replies: "queue.Queue[Reply | None]", alive=lambda: True,
                 timeout_s: float = REPLY_TIMEOUT_S, log=lambda text: None):
        self._send, self._replies, self._alive = send, replies, alive
        self.timeout_s = float(timeout_s)
        self._log = log
        self._lock = threading.Lock()
        self.refusals: list[str] = []

    def command(self, line: str) -> Reply:
        """Send one console line and wait (bounded) for its answer."""
        with self._lock:
            if not self._alive():
                raise PlantConsoleError(f"the plant emulator is not running (console line {line!r})")
            try:
                self._send(line)
            except OSError as exc:
                raise PlantConsoleError(f"cannot write to the plant emulator's console: {exc}") from None
            deadline = time.monotonic() + self.timeout_s
            while True:
                try:
                    reply = self._replies.get(timeout=max(0.0, min(0.5, deadline - time.monotonic())))
                except queue.Empty:
                    if not self._alive():
                        raise PlantConsoleError(f"the plant emulator exited before answering {line!r}") from None
                    if time.monotonic() >= deadline:
                        raise PlantConsoleError(f"the plant emulator did not answer {line!r} within "
                                                f"{self.timeout_s:.0f} s") from None
                    continue
                if reply is None:                      # its stdout closed
                    raise PlantConsoleError(f"the plant emulator exited before answering {line!r}")
                if not reply.success:
                    self.refusals.append(f"{line}: {reply.message}")
                self._log(f"console {line!r} -> {'ok' if reply.success else 'refused'}: {reply.message}")
                return reply

    # -- the sim node's service names ---------------------------------------------------------------
    def set_load(self, fraction: float, ramp_per_s: float = 0.0) -> Reply:
        return self.command(load_line(fraction, ramp_per_s))

    def set_fault(self, enabled: bool, scale: float = 1.0) -> Reply:
        return self.command(fault_line(enabled, scale))

    def set_excitation(self, enabled: bool, r_e: float = 0.0, fuel: float = 0.0, vigv: float = 0.0,
                       load: float = 0.0, seed: int = 0) -> Reply:
        """As the sim node's set_excitation; the console has no seed: the emulator keeps its own stream
        (a non-zero ``seed`` is refused rather than ignored)."""
        if seed:
            return Reply(False, f"the plant console takes no excitation seed (got {seed})")
        return self.command(excitation_line(enabled, r_e, fuel, vigv, load))

    def set_scenario(self, yaml_text: str) -> Reply:  # noqa: ARG002 - the sim node's signature
        """A whole scenario is the emulator's command line (--scenario), not a console line: refused."""
        return Reply(False, "the plant emulator takes a scenario at start (--scenario), not on its console")

    def set_permissive(self, on: bool) -> Reply:
        """The plant's consent to gt's offsets (a plant-side switch the sim node does not have)."""
        return self.command(f"permissive {'on' if on else 'off'}")


class OperatedClient:
    """A graph client whose scenario calls go to the plant's console: ``set_load``, ``set_fault``,
    ``set_excitation``, ``set_scenario`` are the `PlantOperator`'s, everything else (topics, the control and
    ident services) the wrapped client's. Its waits for the stream (``wait``, ``wait_samples``) get
    ``wait_scale`` times the wall seconds asked for: callers size them for the sim graph's pace, and a
    plant behind OPC UA delivers the same samples more slowly (still bounded)."""

    SCENARIO_CALLS = ("set_load", "set_fault", "set_excitation", "set_scenario")

    def __init__(self, client, operator: PlantOperator, wait_scale: float = 1.0):
        if not wait_scale >= 1.0:
            raise ValueError(f"wait_scale must be >= 1, got {wait_scale!r}")
        self._client = client
        self.operator = operator
        self.wait_scale = float(wait_scale)

    def __getattr__(self, name: str):
        if name in OperatedClient.SCENARIO_CALLS:
            return getattr(self.operator, name)
        return getattr(self._client, name)

    def wait(self, pred, timeout: float, what: str = "condition") -> None:
        return self._client.wait(pred, timeout * self.wait_scale, what)

    def wait_samples(self, n: int, timeout: float) -> int:
        return self._client.wait_samples(n, timeout * self.wait_scale)


def emulator_command(exe: Path, profile: Path, pki: Path, users: Path, *, load: float, seed: int,
                     start_timeout_s: float, lockstep_timeout_s: float = 1.0) -> list[str]:
    """The emulator's command line: lockstep with gt's heartbeat at real-time factor 0, the console on."""
    return [str(exe), "--profile", str(profile), "--pki", str(pki), "--users", str(users),
            "--real-time-factor", "0", "--lockstep", "--lockstep-timeout-s", repr(float(lockstep_timeout_s)),
            "--lockstep-start-timeout-s", repr(float(start_timeout_s)), "--console",
            "--load", repr(float(load)), "--seed", str(int(seed))]


class EmulatorProcess:
    """A running emulator: its console (`operator`), its stderr into ``log``, stopped by its pid."""

    def __init__(self, cmd: Sequence[str], log: IO[str], env: dict[str, str] | None = None,
                 reply_timeout_s: float = REPLY_TIMEOUT_S):
        self._log = log
        self._log_lock = threading.Lock()
        self._stderr: list[str] = []
        self._replies: "queue.Queue[Reply | None]" = queue.Queue()
        self.proc = subprocess.Popen(list(cmd), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, env=env, start_new_session=True,
                                     preexec_fn=_die_with_parent)
        self._threads = [threading.Thread(target=self._pump_stdout, daemon=True),
                         threading.Thread(target=self._pump_stderr, daemon=True)]
        for t in self._threads:
            t.start()
        self.operator = PlantOperator(self._send, self._replies, self.alive, reply_timeout_s,
                                      lambda text: self._write("opcua_plant", text))
        self._write("demo", f"started the plant emulator, pid {self.proc.pid}: {' '.join(cmd)}")

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def _write(self, prefix: str, text: str) -> None:
        with self._log_lock:
            self._log.write(f"[{prefix}] {text}\n")
            self._log.flush()

    def _send(self, line: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write((line.strip() + "\n").encode())
        self.proc.stdin.flush()

    def _pump_stdout(self) -> None:
        assert self.proc.stdout is not None
        for raw in iter(self.proc.stdout.readline, b""):
            line = raw.decode(errors="replace").rstrip("\n")
            reply = parse_reply(line)
            if reply is not None:
                self._replies.put(reply)
            else:
                self._write("opcua_plant stdout", line)
        self._replies.put(None)

    def _pump_stderr(self) -> None:
        assert self.proc.stderr is not None
        for raw in iter(self.proc.stderr.readline, b""):
            line = raw.decode(errors="replace").rstrip("\n")
            self._stderr.append(line)
            del self._stderr[:-200]
            self._write("opcua_plant", line)

    def stderr_tail(self, n: int = 5) -> list[str]:
        return list(self._stderr[-n:])

    def stop(self, grace_s: float = 10.0) -> dict:
        """SIGINT (the emulator ends its run and prints its figures), then SIGTERM, then SIGKILL, each to its
        own process group and bounded; the figures it printed ({} when it printed none)."""
        for sig, wait in ((signal.SIGINT, grace_s), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if self.proc.poll() is not None:
                break
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.proc.wait(timeout=wait)
            except subprocess.TimeoutExpired:
                self._write("demo", f"the plant emulator did not stop on {sig.name} within {wait:g} s")
        for t in self._threads:
            t.join(timeout=2.0)
        if self.proc.stdin is not None:
            try:
                self.proc.stdin.close()
            except OSError:
                pass
        return summary_of(self._stderr)


def start_emulator(exe: Path, unit, log: IO[str], *, load: float, seed: int, start_timeout_s: float,
                   ready_timeout_s: float = 60.0) -> EmulatorProcess:
    """Start the emulator on ``unit`` (a `gt_sim.plant_setup.EmulatedUnit`) and wait (bounded) until its
    endpoint accepts TCP connections; PlantConsoleError with its last words when it exits or stays closed."""
    if not Path(exe).exists():
        raise PlantConsoleError(f"{exe} not found: build the workspace (make bootstrap)")
    cmd = emulator_command(Path(exe), unit.profile, unit.pki.directory, unit.users, load=load, seed=seed,
                           start_timeout_s=start_timeout_s)
    emu = EmulatorProcess(cmd, log)
    host, port = _host_port(unit.endpoint)
    deadline = time.monotonic() + ready_timeout_s
    while time.monotonic() < deadline:
        if not emu.alive():
            emu.stop()
            raise PlantConsoleError(f"the plant emulator exited with status {emu.proc.returncode}: "
                                    + " / ".join(emu.stderr_tail(3)))
        try:
            with socket.create_connection((host, port), timeout=0.5):
                return emu
        except OSError:
            time.sleep(0.2)
    emu.stop()
    raise PlantConsoleError(f"the plant emulator did not listen on {unit.endpoint} within {ready_timeout_s:.0f} s")


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM when the demo dies, even by SIGKILL (Linux; elsewhere nothing)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _host_port(endpoint: str) -> tuple[str, int]:
    """(host, port) of ``opc.tcp://host:port/path``."""
    rest = endpoint.split("://", 1)[-1].split("/", 1)[0]
    host, _, port = rest.rpartition(":")
    return host, int(port)
