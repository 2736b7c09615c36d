"""The plant loop end to end over OPC UA: gt_sim's plant emulator (``gt-opcua-plant`` in its own process, in
--lockstep at real time, one emulated unit folder for the module), the ``opcua_bridge`` node and gt_control
(separate processes, real DDS on each test's own domain) over a Basic256Sha256 SignAndEncrypt session on
loopback.

A reader's session at the plant (`plant_loop.PlantWatch`, the monitoring profile's user) sees every value the
plant wrote, so what gt published is checked against what the plant served and applied:

- signals: consecutive sample indices, header stamps = the emulator's epoch + t (0.1 s apart), the values the
  plant served, the unit as frame;
- the command path: gt_control ACTIVE on a plant family answers every sample, the plant's echo tags carry the
  offsets it applied and /gt/plant/applied carries them with the sample they answer; without the permissive
  nothing is applied and the bridge drops its active flag; back on, the offsets ramp in;
- kill -9 of gt_control: the plant's offsets are zero within the heartbeat timeout + one sample of the last
  command; kill -9 of the bridge: the plant's own watchdog ramps them to zero within the timeout + the ramp,
  never a step beyond the ramp limit;
- a server restart: the bridge reconnects, the sample index jumps across the gap, no index of the gap is
  published, no identification window spans it and the ident node publishes the one that would have as INVALID;
- bad quality: three samples the plant serves Bad are NaN on /gt/signals, counted by the bridge, and one
  INVALID identification window saying when and what;
- security: a monitoring-only bridge (the reader) never writes; no password in any log, bag, /diagnostics
  message or parameter of a run.

Every wait is bounded; every process is stopped by its pid.
"""
from __future__ import annotations

import math
import os
import signal
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable

import pytest
from rclpy.serialization import serialize_message

import plant_loop as pl
from gt_ident.windows import WindowBuffer
from gt_unit.profile import load_profile

pytestmark = pytest.mark.integration

DT = pl.PERIOD_S
#: The module's emulator: lockstep at real time (the bridge's command hold is wall time, the plant's watchdog
#: plant time: at real time the two agree), a minute for the first partner.
FLAGS = ("--lockstep", "--real-time-factor", "1", "--lockstep-start-timeout-s", "60", "--seed", "3")
BIG = (3.0, -3.0)        # offsets beyond one sample's ramp (2 % and 2 deg at 20 /s and 0.1 s)


class Plant:
    """The module's emulator process on one unit folder and port; `restart` stops it (SIGTERM) and starts a
    new one on the same folder and port."""

    def __init__(self, unit) -> None:
        self.unit = unit
        self.emu: pl.Emulator | None = None
        self._texts: list[str] = []

    def start(self) -> None:
        self.emu = pl.Emulator(self.unit, *FLAGS).start()
        self.emu.wait_listening(120.0)

    def restart(self, between: Callable[[], None] = lambda: None) -> int | None:
        """Stop the emulator and start a new one (its interpreter started beforehand, held until the old one
        is gone; ``between`` runs when no server is there); the old one's exit status."""
        assert self.emu is not None
        new = pl.Emulator(self.unit, *FLAGS, held=True).start()
        try:
            assert pl.wait_for(lambda: "held" in new.lines, 120.0, 0.05), new.text[-2000:]
            rc = self.emu.stop()
            self._texts.append(self.emu.text)
            self.emu = new
            between()
            new.release()
            new.wait_listening(60.0)
        except BaseException:
            new.stop()
            raise
        return rc

    def stop(self) -> None:
        if self.emu is not None:
            self.emu.stop()
            self._texts.append(self.emu.text)
            self.emu = None

    @property
    def text(self) -> str:
        """Everything the emulators of this module printed so far."""
        return "\n".join([*self._texts, self.emu.text if self.emu is not None else ""])


@pytest.fixture(scope="module")
def unit(tmp_path_factory):
    return pl.emulated_unit(tmp_path_factory.mktemp("plant_loop") / "unit")


@pytest.fixture(scope="module")
def plant(unit):
    p = Plant(unit)
    try:
        p.start()
        yield p
    finally:
        p.stop()


@pytest.fixture(scope="module")
def section(unit):
    return load_profile(unit.profile).opcua


@pytest.fixture
def probe(own_domain):
    p = pl.LoopProbe()
    try:
        yield p
    finally:
        p.close()


@pytest.fixture
def watch(unit, plant):
    w = pl.PlantWatch(unit).start()
    try:
        yield w
    finally:
        w.close()


def by_stamp(samples):
    return {round(s.stamp_s, 6): s for s in samples}


def sample_of(samples_by_stamp, msg):
    return samples_by_stamp.get(round(pl.stamp_of(msg), 6))


def steps(seq):
    return [abs(b - a) for a, b in zip(seq, seq[1:])]


def signal_stamps(probe) -> dict[int, float]:
    return {int(m.sample_index): pl.stamp_of(m) for _, m in probe.signals}


# -- 1. signals ----------------------------------------------------------------------------------------

def test_signals_carry_the_plants_source_stamps_and_values(plant, unit, watch, probe):
    prof = load_profile(unit.profile)
    with pl.started(pl.loop_graph(unit, ("bridge",))) as run:
        assert pl.wait_for(lambda: len(probe.signals) >= 40 and len(probe.excitation) >= 40, 60.0), run.log[-3000:]
    got = [m for _, m in probe.signals[:30]]
    exc = {int(e.sample_index): e for e in probe.excitation}
    samples = by_stamp(watch.samples())
    idx = [int(m.sample_index) for m in got]
    assert idx == list(range(idx[0], idx[0] + 30))
    stamps = [pl.stamp_of(m) for m in got]
    assert steps(stamps) == pytest.approx([DT] * 29, abs=1e-6)
    served = [sample_of(samples, m) for m in got]
    assert all(s is not None for s in served), "a sample on /gt/signals that the plant did not serve"
    # every sample the plant served in that time went out, once
    assert sum(stamps[0] - 1e-6 <= stamp <= stamps[-1] + 1e-6 for stamp in samples) == 30
    epochs = [s.stamp_s - s.t for s in served]
    assert max(epochs) - min(epochs) < 1e-6 and abs(1e3 * epochs[0] - round(1e3 * epochs[0])) < 1e-3  # epoch + t
    fields = {role: spec for role, spec in prof.signals.items() if role in pl.READ_ROLES}
    for m, s in zip(got, served):
        assert m.header.frame_id == prof.unit == "gt_sim" and m.sample_period_s == DT
        e = exc[int(m.sample_index)]
        assert e.header.stamp == m.header.stamp
        for role, spec in fields.items():
            msg = m if spec.topic == "/gt/signals" else e
            value = getattr(msg, spec.field)
            assert value == (bool(s.values[role]) if isinstance(value, bool) else s.values[role]), (role, s.t)
    assert {"speed", "fuel_command", "t5", "speed_excitation"} <= set(served[0].values)


# -- 2. the command path -------------------------------------------------------------------------------

def test_command_path_end_to_end_with_gt_control_and_the_permissive(plant, unit, section, watch, probe):
    fstep = section.limits.fuel_rate_pct_per_s * DT
    vstep = section.limits.vigv_rate_deg_per_s * DT
    with pl.started(pl.loop_graph(unit, ("bridge", "control"))) as run:
        assert pl.wait_for(lambda: len(probe.signals) >= 5, 60.0), run.log[-3000:]
        pl.enable_control(probe)
        k_on = int(probe.signals[-1][1].sample_index)
        assert pl.wait_for(lambda: any(m.sample_index >= k_on + 32 for _, m in probe.applied), 30.0), run.log[-3000:]
        assert plant.emu.console("permissive off") == "ok: permissive off"
        k_off = int(probe.signals[-1][1].sample_index)
        assert pl.wait_for(lambda: probe.bridge_values().get("permissive") == "False"
                           and probe.bridge_values().get("active") == "False", 10.0), probe.bridge_values()
        assert pl.wait_for(lambda: len(probe.signals) and probe.signals[-1][1].sample_index >= k_off + 20, 10.0)
        off_diag = probe.bridge_values()
        assert plant.emu.console("permissive on") == "ok: permissive on"
        k_back = int(probe.signals[-1][1].sample_index)
        assert pl.wait_for(lambda: any(m.sample_index >= k_back + 20 for _, m in probe.applied), 10.0)
        assert probe.control_active()
        time.sleep(1.5)                              # the next /diagnostics counts every step so far
        held = int(probe.bridge_values()["held_steps"])

    cmds = {int(m.sample_index): m for _, m in probe.outer_loop}
    applied = {int(m.sample_index): m for _, m in probe.applied}
    stamps = signal_stamps(probe)
    samples = watch.samples()
    at = by_stamp(samples)
    # gt_control answers every sample, ACTIVE, also while the plant withholds its permissive
    window = [k for k in sorted(stamps) if k_on + 2 <= k <= k_back + 15]
    assert [k for k in window if k not in cmds or cmds[k].mode != cmds[k].MODE_ACTIVE] == []
    # ACTIVE and permitted: the plant applied what gt_control asked for, and /gt/plant/applied says so
    active = [k for k in window if k <= k_off - 2]
    assert len(active) >= 25
    for k in active:
        a = applied[k]
        s = sample_of(at, a)
        assert s is not None and pl.stamp_of(a) == pytest.approx(stamps[k + 1], abs=1e-6)   # echo of sample k + 1
        assert s.echo == (a.fuel_pct, a.vigv_deg) and a.mode == a.MODE_ACTIVE
    differ = [k for k in active if (applied[k].fuel_pct, applied[k].vigv_deg) != (cmds[k].fuel_pct, cmds[k].vigv_deg)]
    # a command later than half a sample is answered with the one before (held_steps counts those)
    assert len(differ) <= held, differ
    assert all((applied[k].fuel_pct, applied[k].vigv_deg) == (cmds[k - 1].fuel_pct, cmds[k - 1].vigv_deg)
               for k in differ)
    assert any(applied[k].fuel_pct != 0.0 for k in active)
    # permissive off: the plant applies nothing (after its ramp), the bridge writes active false
    perm = watch.changes("permissive")
    off_at = next(c.server_s for c in perm if c.value is False)
    on_at = next(c.server_s for c in perm if c.value is True and c.server_s > off_at)
    off = [s for s in samples if off_at < s.wall_s < on_at]
    assert len(off) >= 15
    last = [s.echo for s in samples if s.wall_s < off_at and s.echo is not None][-3:]
    ramp = max(1, *(math.ceil(abs(f) / fstep) for f, _ in last), *(math.ceil(abs(v) / vstep) for _, v in last))
    assert all(s.echo == (0.0, 0.0) for s in off[ramp - 1:]), [s.echo for s in off]
    assert off_diag["permissive"] == "False" and off_diag["active"] == "False"
    assert off_diag["command_reason"] != "writing"
    written = [c for c in watch.changes("active") if off_at < c.server_s < on_at]
    assert written and written[-1].value is False
    idle = [applied[k] for k in range(k_off + ramp + 3, k_off + 15) if k in applied]
    assert idle and all((a.fuel_pct, a.vigv_deg, a.mode) == (0.0, 0.0, a.MODE_BYPASS) for a in idle)
    # back on: the offsets ramp in from zero; no step anywhere beyond the ramp limit
    echo = [s.echo for s in samples if s.echo is not None and s.stamp_s >= stamps[k_on]]
    assert max(steps([f for f, _ in echo])) <= fstep + 1e-9 and max(steps([v for _, v in echo])) <= vstep + 1e-9
    back = [applied[k] for k in range(k_back + 10, k_back + 20) if k in applied]
    assert len(back) >= 5 and sum((a.fuel_pct, a.vigv_deg) == (cmds[a.sample_index].fuel_pct,
                                                                 cmds[a.sample_index].vigv_deg)
                                  for a in back) >= len(back) - held


# -- 3. kill -9 of gt_control, then of the bridge ------------------------------------------------------

def test_kill_9_of_control_and_of_the_bridge_drop_gts_offsets_bumpless(plant, unit, section, watch, probe):
    fstep = section.limits.fuel_rate_pct_per_s * DT
    vstep = section.limits.vigv_rate_deg_per_s * DT
    timeout = section.heartbeat_timeout_s

    def echo_after(wall: float, value: tuple[float, float], n: int) -> bool:
        return sum(s.echo == value for s in watch.samples() if s.wall_s > wall) >= n

    with pl.started(pl.loop_graph(unit, ("bridge", "control"))) as run:
        assert pl.wait_for(lambda: len(probe.signals) >= 5, 60.0), run.log[-3000:]
        pl.enable_control(probe)
        assert pl.wait_for(lambda: sum(m.mode == m.MODE_ACTIVE and m.fuel_pct != 0.0 for _, m in probe.applied) >= 10,
                           30.0), run.log[-3000:]
        ctl = run.proc("control")
        os.kill(ctl.pid, signal.SIGKILL)
        ctl.wait(10.0)
        killed = time.time()
        assert pl.wait_for(lambda: echo_after(killed, (0.0, 0.0), 5), 10.0)
        last_cmd = max((m for _, m in probe.outer_loop), key=lambda m: m.sample_index)
        # a controller of the probe's own: offsets beyond one sample's ramp, then the bridge dies
        probe.publish_status(True)
        took_over = time.time()
        probe.answer = lambda m: BIG
        assert pl.wait_for(lambda: echo_after(took_over, BIG, 5), 10.0), probe.bridge_values()
        bridge = run.proc("bridge")
        said = len(plant.emu.lines)
        os.kill(bridge.pid, signal.SIGKILL)
        bridge.wait(10.0)
        died = time.time()
        assert pl.wait_for(lambda: echo_after(died, (0.0, 0.0), 5), 15.0)
    assert ctl.returncode == bridge.returncode == -signal.SIGKILL
    samples = watch.samples()
    stamps = signal_stamps(probe)
    at = by_stamp(samples)

    # gt_control's last command is applied to the next sample (the one after when it came late); the bridge
    # holds it at most its command age (the heartbeat timeout), then writes zeros: zero within the timeout
    # + one sample (+ the ramp beyond one sample) of the sample it was applied to
    after_cmd = at[round(stamps[int(last_cmd.sample_index) + 1], 6)]
    first = next(s for s in samples if s.t >= after_cmd.t and s.echo == (last_cmd.fuel_pct, last_cmd.vigv_deg))
    assert first.t - after_cmd.t <= DT + 1e-6
    zero = next(s for s in samples if s.t > first.t and s.echo == (0.0, 0.0))
    n = max(1, math.ceil(abs(first.echo[0]) / fstep), math.ceil(abs(first.echo[1]) / vstep))
    assert zero.t - first.t <= timeout + n * DT + 1e-6, (zero.t - first.t)
    drop = [s.echo for s in samples if first.t <= s.t <= zero.t]
    assert max(steps([f for f, _ in drop])) <= fstep + 1e-9 and max(steps([v for _, v in drop])) <= vstep + 1e-9

    # the probe's offsets come in from zero at the ramp limit (both gates), then the plant holds them; from the
    # last sample the plant wrote before the take-over (the bridge can hand that one to the probe after it)
    start = max(i for i, s in enumerate(samples) if s.wall_s <= took_over)
    mine = [s.echo for s in samples[start:] if s.wall_s < died]
    distinct = [e for i, e in enumerate(mine) if i == 0 or e != mine[i - 1]]
    assert distinct == [(0.0, 0.0), (fstep, -vstep), BIG]

    # the bridge is dead: the plant's own watchdog waits out the heartbeat timeout (plant time, from the first
    # sample after the last heartbeat), then ramps to zero, never a step beyond the ramp limit
    beat = watch.changes("heartbeat")[-1]
    b = next(s for s in samples if s.wall_s > beat.server_s)
    after = [s for s in samples if s.t >= b.t]
    zero = next(s for s in after if s.echo == (0.0, 0.0))
    n = max(math.ceil(abs(BIG[0]) / fstep), math.ceil(abs(BIG[1]) / vstep))
    assert timeout - 1e-6 <= zero.t - b.t <= timeout + n * DT + 1e-6, (zero.t - b.t)
    assert all(s.echo == BIG for s in after if s.t < b.t + timeout - DT / 2), [(s.t, s.echo) for s in after[:15]]
    ramp = [s.echo for s in after if s.t <= zero.t]
    assert max(steps([f for f, _ in ramp])) <= fstep + 1e-9 and max(steps([v for _, v in ramp])) <= vstep + 1e-9
    assert [e for e in ramp if e != BIG] == [(BIG[0] - fstep, BIG[1] + vstep), (0.0, 0.0)]
    assert any("heartbeat stalled" in line for line in plant.emu.lines[said:])   # the plant says why


# -- 4. a server restart -------------------------------------------------------------------------------

def test_a_server_restart_is_a_gap_never_filled_in(plant, unit, probe):
    with pl.started(pl.loop_graph(unit, ("bridge", "ident"))) as run:
        assert pl.wait_for(lambda: len(probe.signals) >= 30 and probe.ident_joining(), 90.0), run.log[-3000:]
        assert probe.bridge_values().get("connected") == "True"
        down: list[int] = []
        assert plant.restart(lambda: down.append(int(probe.signals[-1][1].sample_index))) == 0  # SIGTERM: exit 0
        last_before = down[0]
        assert pl.wait_for(lambda: sum(m.sample_index > last_before for _, m in probe.signals) >= 30
                           and probe.bridge_values().get("reconnects") == "1", 90.0), run.log[-3000:]
        diag = probe.bridge_values()
    idx = [int(m.sample_index) for _, m in probe.signals]
    assert idx == sorted(set(idx)), "an index published twice or out of order"
    jumps = [(a, b) for a, b in zip(idx, idx[1:]) if b != a + 1]
    assert len(jumps) == 1, jumps
    before, after = jumps[0]
    assert before == last_before and after - before >= 2                # the gap: no index of it published
    assert (diag["reconnects"], diag["losses"], diag["gaps"]) == ("1", "1", "1")
    assert diag["gap_samples"] == str(after - before - 1)
    stamps = signal_stamps(probe)
    if stamps[after] > stamps[before]:                # the new server's time goes on: the jump is its time
        assert after - before == pytest.approx((stamps[after] - stamps[before]) / DT, abs=1.0)
    else:                                             # its time went back: a restart, at least one sample lost
        assert after - before == 2
    # the identification side: a window never spans the gap, windows on either side
    buf = WindowBuffer(("n_gp", "fuel", "load"), ("u_e1", "r_e"), length=20, hop=1)
    windows = []
    exc = {int(e.sample_index): e for e in probe.excitation}
    for _, m in probe.signals:
        windows += buf.add_primary(int(m.sample_index), (m.n_gp_pct, m.fuel_demand_pct, m.load_fraction))
        e = exc.get(int(m.sample_index))
        if e is not None:
            windows += buf.add_secondary(int(e.sample_index), (e.u_e1_pct, e.r_e_pct))
    assert not [w for w in windows if w.start <= before and w.end >= after]
    assert any(w.end <= before for w in windows) and any(w.start >= after for w in windows)
    st = buf.stats
    assert st.gaps + st.restarts == 1 and st.rejected_nonfinite == 0
    # the ident node: the window that would have held the gap is INVALID, saying when and which samples
    gap = [h for h in probe.health if h.reason.startswith("gap in the signals")]
    if after > before + 1 and stamps[after] > stamps[before]:
        assert len(gap) == 1, [h.reason for h in probe.health]
        h = gap[0]
        assert h.verdict == h.VERDICT_INVALID and h.window_end == after - 1 and h.window_start <= before + 1
        assert f"samples {before + 1}..{after - 1} never arrived ({after - before - 1})" in h.reason
        assert iso(stamps[before] + DT) in h.reason          # the stream's time of the first missing sample
    else:                                                    # a step back: a new stream, not a gap
        assert not gap, [h.reason for h in probe.health]


def iso(t: float) -> str:
    return datetime.fromtimestamp(t, tz=timezone.utc).isoformat(timespec="milliseconds")


def test_bad_quality_from_the_plant_is_nan_on_signals_and_an_invalid_window_saying_when(plant, unit, probe):
    """The emulator serves three samples of Speed Bad (its console): /gt/signals has NaN there and only there,
    the bridge counts them on /diagnostics, and the ident node publishes the window that would have held them
    as INVALID: "bad quality from the plant at <the first one's source time>: speed"."""
    with pl.started(pl.loop_graph(unit, ("bridge", "ident"))) as run:
        assert pl.wait_for(lambda: len(probe.signals) >= 20 and probe.ident_joining(), 90.0), run.log[-3000:]
        assert plant.emu.console("bad speed 3").startswith("ok: speed: the next 3 sample(s) served Bad")
        assert pl.wait_for(lambda: any(h.reason.startswith("bad quality") for h in probe.health), 30.0), \
            ([h.reason for h in probe.health], run.log[-3000:])
        assert pl.wait_for(lambda: probe.bridge_values().get("bad_samples") == "3", 10.0), probe.bridge_values()
        n = len(probe.signals)
        assert pl.wait_for(lambda: len(probe.signals) >= n + 10, 30.0)
    nan = [int(m.sample_index) for _, m in probe.signals if math.isnan(m.n_gp_pct)]
    assert len(nan) == 3 and nan == list(range(nan[0], nan[0] + 3)), nan
    assert all(math.isfinite(m.fuel_demand_pct) for _, m in probe.signals)
    (h,) = [h for h in probe.health if h.verdict == h.VERDICT_INVALID]
    assert h.window_end == nan[0] and h.window_start <= nan[0]
    t_bad = signal_stamps(probe)[nan[0]]
    assert h.reason.startswith(f"bad quality from the plant at {iso(t_bad)}: speed (sample {nan[0]})"), h.reason


# -- 6. security end to end ----------------------------------------------------------------------------

def test_a_monitoring_only_bridge_never_writes_to_the_plant(plant, unit, watch, probe):
    probe.answer = lambda m: BIG                     # commands on the graph: a reader has nowhere to put them
    with pl.started(pl.loop_graph(unit, ("bridge",), profile=unit.monitor_profile)) as run:
        assert pl.wait_for(lambda: len(probe.signals) >= 30
                           and int(probe.bridge_values().get("samples", "0")) >= 20, 60.0), run.log[-3000:]
        diag = probe.bridge_values()
        log = run.log
    assert "as gt-reader" in log and "monitoring only" in log
    assert not probe.applied
    assert (diag["writes"], diag["steps"], diag["write_failures"], diag["heartbeat"]) == ("0", "0", "0", "0")
    # the plant: gt's tags kept the value they had when the watch came (its first report), no write since
    for name in ("heartbeat", "fuel_offset", "vigv_offset", "active"):
        assert len(watch.changes(name)) == 1, (name, watch.changes(name))
    assert len(watch.changes("sim_time")) >= 30


def _mcap_payloads(path: Path) -> list[bytes]:
    """Every decompressed record of an MCAP file that can hold text: schemas, channels, messages, metadata."""
    from mcap.reader import make_reader

    out: list[bytes] = []
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for schema, channel, message in reader.iter_messages():
            out += [schema.data if schema is not None else b"", channel.topic.encode(),
                    repr(channel.metadata).encode(), message.data]
    with open(path, "rb") as fh:
        for meta in make_reader(fh).iter_metadata():
            out.append(repr(meta.metadata).encode())
    return out


def test_no_password_in_any_log_bag_diagnostic_or_parameter_of_a_run(plant, unit, probe, tmp_path):
    bag, logs = tmp_path / "bag", tmp_path / "ros_log"
    env = dict(os.environ, ROS_LOG_DIR=str(logs))
    graph = pl.loop_graph(unit, ("bridge", "control", "recorder"), record=str(bag))
    with pl.started(graph, env=env) as run:
        assert pl.wait_for(lambda: len(probe.signals) >= 5, 60.0), run.log[-3000:]
        pl.enable_control(probe)
        assert pl.wait_for(lambda: len(probe.applied) >= 30, 30.0), run.log[-3000:]
        params = probe.parameters("/gt/bridge")
    secrets = [unit.password(), unit.password(reader=True)]
    assert all(len(s) >= 20 for s in secrets) and secrets[0] != secrets[1]
    texts = {"the nodes' output": run.log, "the emulator's output": plant.text}
    texts |= {str(p): p.read_text(errors="replace") for p in logs.rglob("*") if p.is_file()}
    assert any("as gt-writer" in v for k, v in texts.items() if str(logs) in k), "no log file of the bridge"
    assert "as gt-writer" in run.log
    blobs: dict[str, bytes] = {k: v.encode() for k, v in texts.items()}
    blobs |= {f"/diagnostics #{i}": serialize_message(arr) for i, arr in enumerate(probe.diagnostics)}
    assert probe.bridge_statuses()
    assert "unit_profile" in params and params["unit_profile"].string_value == str(unit.profile)
    blobs |= {f"parameter {k}": repr(v).encode() for k, v in params.items()}
    files = [p for p in bag.rglob("*") if p.is_file()]
    assert any(p.suffix == ".mcap" for p in files)
    blobs |= {str(p): p.read_bytes() for p in files}
    payloads = [b for p in files if p.suffix == ".mcap" for b in _mcap_payloads(p)]
    assert len(payloads) > 100 and any(b"plant connection" in b for b in payloads)   # the bridge's /diagnostics
    blobs |= {f"bag record #{i}": b for i, b in enumerate(payloads)}
    for secret in secrets:
        leaks = [k for k, v in blobs.items() if secret.encode() in v]
        assert not leaks, f"a password in {leaks}"


def test_a_monitoring_only_bridge_keeps_serving_with_a_controller_on_the_graph(plant, unit, watch, probe):
    """The unit's monitoring profile (gt_sim_monitor.yaml: the reader, no command path) on a graph where the
    controller's status goes out, as it does in gt_opcua.graph.yaml: the signals keep flowing, one connection,
    no write attempted."""
    with pl.started(pl.loop_graph(unit, ("bridge",), profile=unit.monitor_profile)) as run:
        assert pl.wait_for(lambda: len(probe.signals) >= 10, 60.0), run.log[-3000:]
        probe.publish_status(True)
        n = len(probe.signals)
        assert pl.wait_for(lambda: len(probe.signals) >= n + 30, 10.0), (len(probe.signals) - n, run.log[-3000:])
        diag = probe.bridge_values()
    assert (diag["connects"], diag["losses"], diag["writes"], diag["write_failures"]) == ("1", "0", "0", "0"), diag


def test_a_bridge_started_after_a_latched_verdict_exports_it(plant, unit, watch, probe):
    """The newest valve-health verdict is latched (transient-local, one per window): a bridge (re)started after
    it was published gets it on its first spin and must write it to the plant's export tags."""
    from gt_interfaces.msg import ValveHealth
    from gt_ros.qos import LATCHED_QOS

    pub = probe.node.create_publisher(ValveHealth, "/gt/ident/valve_health", LATCHED_QOS)
    pub.publish(ValveHealth(window_start=0, window_end=4095, verdict=ValveHealth.VERDICT_HEALTHY,
                            max_abs_delta_psi=0.0123, argmax_u=42.0, delta_psi=[0.0123], band=[0.02]))
    time.sleep(1.0)
    with pl.started(pl.loop_graph(unit, ("bridge",))) as run:
        assert pl.wait_for(lambda: len(probe.signals) >= 20, 60.0), run.log[-3000:]
        assert pl.wait_for(lambda: any(c.value == 0.0123 for c in watch.changes("export_max_abs_dpsi")), 5.0), \
            (probe.bridge_values().get("exports"), [c.value for c in watch.changes("export_max_abs_dpsi")])
