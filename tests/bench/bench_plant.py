"""Benchmark of gt's connection to a plant over OPC UA (Basic256Sha256 SignAndEncrypt on loopback).

    python tests/bench/bench_plant.py [--quick] [--units 1,5,10,20] [--window-s S] [--skip-units | --skip-loop]
        (from the repo root, after `source ros2_ws/env.sh`; `make bench NAME=plant`)

One host, one wall clock. "When the plant had a value" is the ServerTimestamp its server gave it: the
emulator writes each sample's SimTime last (after every read tag) with ServerTimestamp = the wall time of the
write, and a client's write gets the wall time the server applied it. A reader's session at the plant
(`plant_loop.PlantWatch`, the monitoring user, every write of every tag watched) collects those. The
emulator's SourceTimestamp is epoch + t, the epoch the wall clock at its first sample: at real time a sample's
source stamp is the wall time it was served, and ``source_stamp_lag_s`` (the median of write time - source
stamp) says how far the two drift apart; latencies are still measured from the ServerTimestamp.

The loop (``gt-opcua-plant`` at real time, not in lockstep; ``opcua_bridge`` and gt_control ACTIVE on the
plant family tests/gt_control/data/live_family_demo6.json, separate processes on real DDS), after a warm-up,
``K`` windows of ``--window-s`` each; a ``*_p99_ms`` is the median over the windows of the p99 in each window
(``*_p50_ms`` the median over all of them):

- ``signal_latency``: SimTime of sample k written at the plant -> /gt/signals k received by a probe node.
- ``round_trip``: SimTime of sample k written -> gt_control's command for k (its /gt/outer_loop offsets)
  written to the plant's Gt.FuelOffset (the DCS applies it to sample k + 1). A sample whose command did not
  reach the plant before the next sample counts as infinitely late (``round_trip_missed``; a p99 that falls on
  one is reported as null).
- ``command_latency``: gt_control stopped, the probe node is the controller (its status ACTIVE every 0.5 s, as
  gt_control's): /gt/outer_loop k published by the probe (the wall time just before ``publish``) -> its fuel
  offset (unique per sample) written at the plant.
- ``lost``: samples the plant wrote in the windows that /gt/signals lacks, beyond the samples the bridge
  reported missing in that time (its /diagnostics ``gap_samples``, given as ``gap_samples``).
- ``*_peer_*``: a plain asyncua client (the writer's session, the same security) doing the bridge's OPC UA
  work without ROS, timed the same way: every tag of the row monitored as the bridge does, at its publishing
  interval (signal: SimTime written -> its change in hand, with the row), then one Write of an export tag
  (command: the wall time before the write call -> the server's time of the write; round trip: SimTime written
  -> that write).
- ``reconnect_s``: ``K`` server restarts (the next emulator's interpreter started and held until the old one,
  stopped with SIGTERM, is gone; same port, same unit folder): from the moment the new server accepts
  connections to the first /gt/signals sample it served (median); ``restart_outage_s`` from the stop.
- ``authority_drop_s``: the probe commanding constant offsets, the bridge killed (-9), ``K`` times: from the
  kill to the wall time of the first sample the DCS no longer applies them (median); ``authority_drop_plant_s``
  the same in plant time from the first sample after the bridge's last heartbeat.
- ``units_per_process``: what one process of bridge sessions serves: ``gt_plant.session.PlantSession``
  instances (the bridge node's session, one per unit; no ROS: each row answered at once in its callback by
  ``offer_command``, with a fuel offset unique to the sample) on one asyncio loop in one process, against that
  many emulated units (`gt_sim.opcua_plant.PlantServer` at real time, ten per process, each its own server and
  port; the machine's cores run them too). For each N of ``--units``: signal (SimTime written -> the session's
  row callback), command (``offer_command`` -> the write at the plant) and round-trip (SimTime written -> the
  write) p99 over every unit's samples, samples lost, and the CPU (cores) the sessions' process and the
  emulators' processes used (``units_runs``). ``units_per_process``: the largest N up to which every run had
  every p99 within its goal, nothing lost and no command late; ``units_served_at_10hz``: the largest N up to
  which nothing was lost and at most 1 % of the samples were missed (reported gaps) or had their command after
  the next sample (the sweep stops at the first N that is not served); ``bridge_cpu_per_unit``: the cores the
  sessions' process used per unit in the largest run served.

Goals (``*_goal*`` keys): signal < 20 ms, command < 20 ms, round trip < 50 ms, lost 0, reconnect < 5 s,
authority drop <= the heartbeat timeout + one sample, units per process >= 20. ``load_avg_1m_*``: the host's
load at the start and the end (other work on the machine shows in every figure).
Last stdout line: one JSON object.
"""
from __future__ import annotations

import argparse
import asyncio
import json
import math
import multiprocessing as mp
import os
import queue
import signal
import statistics
import sys
import tempfile
import threading
import time
from dataclasses import asdict, replace
from datetime import timedelta
from pathlib import Path
from typing import Any, Sequence

import numpy as np

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[2]
for p in (ROOT / "tests", ROOT / "ros2_ws" / "tools"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from timing import cpu_s  # noqa: E402

PERIOD_S = 0.1
GOALS = {"signal_latency_goal_ms": 20.0, "command_latency_goal_ms": 20.0, "round_trip_goal_ms": 50.0,
         "lost_goal": 0, "reconnect_goal_s": 5.0, "units_per_process_goal": 20}
K = 3                      # windows / repetitions; a figure is their median
#: The bridge's subscription publishing interval for a 0.1 s period (gt_plant.session: 50 x period, 5..20 ms).
PUBLISH_MS = 5.0


def log(msg: str) -> None:
    print(f"[bench_plant {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def fuel_of(k: int) -> float:
    """A fuel offset [%] unique to sample ``k`` (for 1000 samples), within the limits and the ramp."""
    return 0.5 + 0.001 * (int(k) % 1000)


def p99(values: Sequence[float]) -> float:
    """The 99th percentile (inf when it falls on an infinitely late one; NaN without values)."""
    if not values:
        return math.nan
    v = np.sort(np.asarray(values, dtype=float))
    i = 0.99 * (len(v) - 1)
    lo, hi = int(math.floor(i)), int(math.ceil(i))
    if math.isinf(v[hi]):
        return math.inf
    return float(v[lo] + (v[hi] - v[lo]) * (i - lo))


def windowed(pairs: Sequence[tuple[float, float]], t0: float, t1: float, k: int = K) -> float:
    """Median over ``k`` equal windows of [t0, t1) of the p99 of the values whose reference time lies there."""
    edges = np.linspace(t0, t1, k + 1)
    per = [p99([v for t, v in pairs if a <= t < b]) for a, b in zip(edges, edges[1:])]
    per = [x for x in per if not math.isnan(x)]
    return statistics.median(per) if per else math.nan


def p50(pairs: Sequence[tuple[float, float]], t0: float, t1: float) -> float:
    """The median of the values whose reference time lies in [t0, t1) (NaN without any)."""
    v = [x for t, x in pairs if t0 <= t < t1]
    return float(np.median(v)) if v else math.nan


def num(x: float, nd: int = 2) -> float | None:
    """A JSON number (None for NaN or inf)."""
    return None if x is None or not math.isfinite(x) else round(float(x), nd)


# -- a plain asyncua client doing the bridge's OPC UA work ----------------------------------------------

class Peer:
    """The bridge's way of sampling with a sample-time tag: every tag of the row a monitored item reporting every
    write (`gt_plant.session.every_write_items`, publishing every ``PUBLISH_MS``, asyncua's iterator mode as the
    bridge's session); on each SimTime change the row is in hand, then one Write of the export tag Gt.ValveBand
    with a value unique to the sample: ``reads`` (SimTime source stamp, wall time the row was in hand),
    ``writes`` (value, wall time before the write call)."""

    def __init__(self, unit: Any) -> None:
        from gt_unit.profile import load_profile

        prof = load_profile(unit.profile)
        self._section = replace(prof.opcua, endpoint=unit.endpoint)
        self._password = unit.password()
        self.reads: list[tuple[float, float]] = []
        self.writes: list[tuple[float, float]] = []
        self._ready = threading.Event()
        self._stop: asyncio.Event | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._main, name="peer", daemon=True)

    def start(self, timeout_s: float = 30.0) -> Peer:
        self._thread.start()
        if not self._ready.wait(timeout_s) or self.error is not None:
            raise RuntimeError(f"the peer client did not start: {self.error!r}")
        return self

    def _main(self) -> None:
        try:
            asyncio.run(self._run())
        except BaseException as exc:  # noqa: BLE001 - reported by start() / the summary
            self.error = exc
            self._ready.set()

    async def _run(self) -> None:
        from asyncua import ua

        from gt_plant.security import connect_client
        from gt_plant.session import every_write_items
        from gt_sim import plant_tags as tags
        from plant_loop import seconds

        from asyncua.common.subscription import DataChangeEvent

        self._loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        sim_id = ua.NodeId.from_string(tags.SIM_TIME.node_id)

        async def sim_times(sub: Any):
            """The SimTime changes of the subscription (asyncua's iterator mode, as the bridge's session)."""
            while True:
                ev = await sub.next_event(0.5)
                if isinstance(ev, DataChangeEvent) and ev.node.nodeid == sim_id:
                    yield ev.data.monitored_item.Value
                elif ev is None:
                    yield None

        client = await connect_client(self._section, self._password, timeout_s=10.0)
        try:
            row = [ua.NodeId.from_string(t.node_id)
                   for t in (*tags.READ.values(), *tags.ECHO.values(), tags.PERMISSIVE, tags.WRITE["active"],
                             tags.SIM_TIME)]
            band = client.get_node(tags.EXPORT["band"].node_id)
            sub = await client.create_subscription(PUBLISH_MS, None, queue_maxsize=100 * (len(row) + 2))
            await sub.create_monitored_items(every_write_items(row))
            self._ready.set()
            n = 0
            async for dv in sim_times(sub):
                if self._stop.is_set():
                    break
                if dv is None:
                    continue
                self.reads.append((seconds(dv.SourceTimestamp), time.time()))
                n += 1
                value = 1000.0 + n
                self.writes.append((value, time.time()))
                await client.write_values([band], [ua.DataValue(ua.Variant(value, ua.VariantType.Double))])
        finally:
            try:
                await asyncio.wait_for(client.disconnect(), 5.0)
            except (OSError, asyncio.TimeoutError, ConnectionError, ua.UaError):
                pass

    def close(self) -> None:
        if self._loop is not None and self._stop is not None and not self._loop.is_closed():
            try:
                self._loop.call_soon_threadsafe(self._stop.set)
            except RuntimeError:
                pass
        self._thread.join(15.0)


# -- the loop: emulator + bridge + gt_control -----------------------------------------------------------

def first_after(times: Sequence[float], t: float) -> float:
    """The first of the sorted ``times`` after ``t`` (inf when none)."""
    i = int(np.searchsorted(times, t, side="right"))
    return times[i] if i < len(times) else math.inf


def by_value(changes: Sequence[Any]) -> dict[float, list[float]]:
    """Tag value -> the server times it was written, sorted."""
    out: dict[float, list[float]] = {}
    for c in changes:
        out.setdefault(c.value, []).append(c.server_s)
    return {k: sorted(v) for k, v in out.items()}


def loop_figures(args: argparse.Namespace, work: Path) -> dict:
    import plant_loop as pl
    from gt_unit.profile import load_profile

    unit = pl.emulated_unit(work / "unit")
    flags = ("--real-time-factor", "1", "--seed", "3")
    emu = pl.Emulator(unit, *flags).start()
    probe = pl.LoopProbe("bench_plant_probe")
    out: dict[str, Any] = {}
    watch = peer = None
    try:
        emu.wait_listening(120.0)
        watch = pl.PlantWatch(unit, ("sim_time", "fuel_offset", "heartbeat", "echo_fuel", "echo_vigv",
                                     "export_band")).start()
        peer = Peer(unit).start()
        with pl.started(pl.loop_graph(unit, ("bridge", "control"))) as run:
            if not pl.wait_for(lambda: len(probe.signals) >= 5, 60.0):
                raise RuntimeError("no signals from the bridge:\n" + run.log[-3000:])
            pl.enable_control(probe)
            log("gt_control ACTIVE; measuring the loop")
            out |= measure_loop(args, probe, watch, peer)
            log("the probe takes over as the controller; measuring the command path")
            ctl = run.proc("control")
            ctl.send_signal(signal.SIGINT)
            ctl.wait(30.0)
            probe.publish_status(True, every_s=0.5)        # as gt_control does
            probe.answer = lambda m: (fuel_of(m.sample_index), 0.0)
            out |= measure_command(args, probe, watch, peer)
            peer.close()
            peer = None
            watch.close()
            watch = None
            log("server restarts")
            emu, restart = measure_restarts(unit, flags, emu, probe)
            out |= restart
            log("bridge kills")
            watch = pl.PlantWatch(unit, ("sim_time", "heartbeat", "echo_fuel", "echo_vigv", "fuel_offset")).start()
            probe.answer = lambda m: (1.0, 1.0)
            drops = [authority_drop(probe, watch, run.proc("bridge"))]
        for _ in range(K - 1):
            with pl.started(pl.loop_graph(unit, ("bridge",))) as run:
                drops.append(authority_drop(probe, watch, run.proc("bridge")))
        out["authority_drop_s"] = num(statistics.median(d[0] for d in drops), 3)
        out["authority_drop_plant_s"] = num(statistics.median(d[1] for d in drops), 3)
        out["authority_drop_each_s"] = [num(d[0], 3) for d in drops]
        timeout = load_profile(unit.profile).opcua.heartbeat_timeout_s
        out["authority_drop_goal_s"] = round(timeout + PERIOD_S, 3)
    finally:
        for c in (peer, watch):
            if c is not None:
                c.close()
        probe.close()
        emu.stop()
    return out


def measure_loop(args: argparse.Namespace, probe: Any, watch: Any, peer: Peer) -> dict:
    import plant_loop as pl

    time.sleep(args.warm_s)
    gaps0 = int(probe.bridge_values().get("gap_samples", "0"))
    t0 = time.time()
    time.sleep(K * args.window_s)
    t1 = time.time()
    time.sleep(1.5)                                   # what is under way arrives, and a /diagnostics after t1
    gaps = int(probe.bridge_values().get("gap_samples", "0")) - gaps0   # the samples the bridge said it missed
    samples = watch.samples()
    wall = {round(s.stamp_s, 3): s.wall_s for s in samples}
    lag = statistics.median(s.wall_s - s.stamp_s for s in samples)
    signals = list(probe.signals)
    sig = [(wall[st], 1e3 * (rx - wall[st])) for rx, m in signals if (st := round(pl.stamp_of(m), 3)) in wall]
    # round trip: sample k written -> gt_control's offsets for k written to the plant, before sample k + 1
    cmds = {int(m.sample_index): m for _, m in list(probe.outer_loop)}
    written = by_value(watch.changes("fuel_offset"))
    walls = sorted(wall.values())
    rt = []
    for _, m in signals:
        st, k = round(pl.stamp_of(m), 3), int(m.sample_index)
        if st not in wall or k not in cmds:
            continue
        w = wall[st]
        at = first_after(written.get(cmds[k].fuel_pct, []), w)
        rt.append((w, 1e3 * (at - w) if at < first_after(walls, w) else math.inf))
    produced = [w for w in walls if t0 <= w < t1]
    got = {round(pl.stamp_of(m), 3) for _, m in signals}
    missing = sum(1 for s in samples if t0 <= s.wall_s < t1 and round(s.stamp_s, 3) not in got)
    # the peer, over the same windows
    peer_sig = [(wall[round(s, 3)], 1e3 * (rx - wall[round(s, 3)])) for s, rx in list(peer.reads) if round(s, 3) in wall]
    band = {c.value: c.server_s for c in watch.changes("export_band")}
    peer_cmd = [(t, 1e3 * (band[v] - t)) for v, t in list(peer.writes) if v in band]
    peer_rt = [(w, 1e3 * (band[v] - w)) for (s, _), (v, _) in zip(list(peer.reads), list(peer.writes))
               if (w := wall.get(round(s, 3))) is not None and v in band]
    return {
        "signal_latency_p99_ms": num(windowed(sig, t0, t1)), "signal_latency_p50_ms": num(p50(sig, t0, t1)),
        "signal_latency_peer_p99_ms": num(windowed(peer_sig, t0, t1)),
        "signal_latency_peer_p50_ms": num(p50(peer_sig, t0, t1)),
        "round_trip_p99_ms": num(windowed(rt, t0, t1)), "round_trip_p50_ms": num(p50(rt, t0, t1)),
        "round_trip_missed": sum(1 for t, v in rt if t0 <= t < t1 and math.isinf(v)),
        "round_trip_peer_p99_ms": num(windowed(peer_rt, t0, t1)),
        "command_latency_peer_p99_ms": num(windowed(peer_cmd, t0, t1)),
        "command_latency_peer_p50_ms": num(p50(peer_cmd, t0, t1)),
        "lost": max(0, missing - gaps), "gap_samples": gaps, "plant_samples": len(produced),
        "source_stamp_lag_s": num(lag, 3),
    }


def measure_command(args: argparse.Namespace, probe: Any, watch: Any, peer: Peer) -> dict:
    time.sleep(2.0)
    t0 = time.time()
    time.sleep(K * args.window_s)
    t1 = time.time()
    time.sleep(0.5)
    written = by_value(watch.changes("fuel_offset"))
    cmd = [(t, 1e3 * (first_after(written.get(fuel_of(k), []), t) - t)) for k, t in dict(probe.published).items()]
    return {"command_latency_p99_ms": num(windowed(cmd, t0, t1)), "command_latency_p50_ms": num(p50(cmd, t0, t1))}


def measure_restarts(unit: Any, flags: Sequence[str], emu: Any, probe: Any) -> tuple[Any, dict]:
    """``K`` server restarts: the next emulator's interpreter is started (held) while the old one serves, the
    old one is stopped (SIGTERM), the new one released; from listening (and from the stop) to the first
    /gt/signals sample of the new server."""
    import plant_loop as pl

    back, outage = [], []
    for _ in range(K):
        new = pl.Emulator(unit, *flags, held=True).start()
        if not pl.wait_for(lambda new=new: "held" in new.lines, 120.0, 0.05):
            raise RuntimeError("the next emulator did not get ready")
        stopped = time.time()
        emu.stop()
        last = max(int(m.sample_index) for _, m in list(probe.signals))
        emu = new
        emu.release()
        emu.wait_listening(60.0)
        listening = time.time()
        if not pl.wait_for(lambda last=last: any(m.sample_index > last for _, m in list(probe.signals)[-50:]), 60.0):
            raise RuntimeError("the bridge did not come back after a server restart")
        first = next(rx for rx, m in list(probe.signals) if m.sample_index > last)
        back.append(first - listening)
        outage.append(first - stopped)
        time.sleep(1.0)
    return emu, {"reconnect_s": num(statistics.median(back), 3), "reconnect_each_s": [num(b, 3) for b in back],
                 "restart_outage_s": num(statistics.median(outage), 3)}


def authority_drop(probe: Any, watch: Any, bridge: Any) -> tuple[float, float]:
    """Kill -9 the bridge while the plant applies (1, 1): (wall s from the kill, plant s from the first sample
    after the last heartbeat) until the first sample the DCS no longer applies them."""
    import plant_loop as pl

    def held(after: float, value: tuple[float, float], n: int) -> bool:
        return sum(s.echo == value for s in watch.samples() if s.wall_s > after) >= n

    start = time.time()
    if not pl.wait_for(lambda: held(start, (1.0, 1.0), 5), 60.0):
        raise RuntimeError(f"the plant did not apply the probe's offsets: {probe.bridge_values()}")
    os.kill(bridge.pid, signal.SIGKILL)
    killed = time.time()
    bridge.wait(10.0)
    if not pl.wait_for(lambda: held(killed, (0.0, 0.0), 3), 20.0):
        raise RuntimeError("the plant kept gt's offsets after the bridge died")
    samples = watch.samples()
    beat = max(c.server_s for c in watch.changes("heartbeat"))
    b = next(s for s in samples if s.wall_s > beat)
    drop = next(s for s in samples if s.wall_s > killed and s.echo != (1.0, 1.0))
    return drop.wall_s - killed, drop.t - b.t


# -- units per process ----------------------------------------------------------------------------------

UNITS_PER_HOST = 10


def _plant_host(host: int, common: dict, commands: Any, out: Any) -> None:
    """A process of emulated units on one asyncio loop, on command: ("start", endpoints) a PlantServer at real
    time for each endpoint it does not serve yet (the ones it serves go on), then "ready"; ("collect",) each
    unit's samples (source stamp, wall time written) and writes of Gt.FuelOffset (wall time, value) since the
    last collect; ("exit",) stops them all."""
    import logging

    from asyncua import ua
    from asyncua.common.callback import CallbackType

    from gt_sim import plant_tags as tags
    from gt_sim.opcua_plant import PlantServer, options_from_args
    from plant_loop import die_with_parent

    die_with_parent()
    logging.getLogger("asyncua").setLevel(logging.CRITICAL)
    fuel_id = ua.NodeId.from_string(tags.WRITE["fuel_offset"].node_id)

    class Timed(PlantServer):
        async def step(self) -> float:
            t = await super().step()
            self.rows.append(((self.epoch + timedelta(seconds=t)).timestamp(), time.time()))
            return t

    async def add(url: str, plants: dict, halt: asyncio.Event, tasks: list) -> None:
        p = Timed(options_from_args(["--profile", common["profile"], "--pki", common["pki"], "--users",
                                     common["users"], "--endpoint", url, "--real-time-factor", "1"]))
        p.rows, p.writes = [], []
        await p.start()

        async def on_write(event: Any, _dispatcher: Any) -> None:
            now = time.time()
            for w in event.request_params.NodesToWrite:
                if w.NodeId == fuel_id and w.Value is not None and w.Value.Value is not None:
                    p.writes.append((now, w.Value.Value.Value))

        p.server.subscribe_server_callback(CallbackType.PostWrite, on_write)
        plants[url] = p
        tasks.append(asyncio.ensure_future(p.run(halt)))

    async def main() -> None:
        plants: dict[str, Any] = {}
        tasks: list = []
        halt = asyncio.Event()
        loop = asyncio.get_running_loop()
        out.put(("imported", host))
        while True:
            cmd = await loop.run_in_executor(None, commands.get)
            try:
                if cmd[0] == "start":
                    for url in cmd[1]:
                        if url not in plants:
                            await add(url, plants, halt, tasks)
                    out.put(("ready", host))
                elif cmd[0] == "collect":
                    data = {u: {"rows": p.rows, "writes": p.writes} for u, p in plants.items()}
                    for p in plants.values():
                        p.rows, p.writes = [], []
                    out.put(("done", host, data))
                else:
                    break
            except Exception as exc:  # noqa: BLE001 - handed to the bench, which stops
                out.put(("error", host, f"{type(exc).__name__}: {exc}"))
        halt.set()
        await asyncio.gather(*tasks, return_exceptions=True)
        for p in plants.values():
            await p.stop()

    asyncio.run(main())


def _bridge_host(cfg: dict, out: Any, stop: Any) -> None:
    """One process, one asyncio loop, a PlantSession per endpoint; every row answered at once (offer_command)."""
    import logging

    from gt_plant.session import PlantSession, SessionCallbacks
    from gt_unit.profile import load_profile
    from plant_loop import die_with_parent

    die_with_parent()
    logging.getLogger("asyncua").setLevel(logging.CRITICAL)
    base = load_profile(cfg["profile"])
    password = Path(cfg["password_file"]).read_text().strip()

    async def main() -> None:
        sessions, recs = [], {}
        for url in cfg["endpoints"]:
            rec: dict[str, list] = {"rows": [], "offers": []}
            holder: dict[str, Any] = {}

            def on_row(row: Any, rec: dict = rec, holder: dict = holder) -> None:
                rec["rows"].append((row.stamp_s, time.time(), int(row.sample_index)))
                rec["offers"].append((int(row.sample_index), time.time()))
                holder["s"].offer_command(row.sample_index, fuel_of(row.sample_index), 0.0, True)

            s = PlantSession(replace(base, opcua=replace(base.opcua, endpoint=url)), password,
                             SessionCallbacks(on_row))
            holder["s"] = s
            sessions.append(s)
            recs[url] = rec
        tasks = [asyncio.ensure_future(s.run()) for s in sessions]
        end = time.monotonic() + 120.0
        while not all(s.stats().connected for s in sessions) and time.monotonic() < end:
            await asyncio.sleep(0.1)
        for s in sessions:
            s.offer_status(True, 1)
        out.put(("connected", sum(s.stats().connected for s in sessions)))
        while not stop.is_set():
            await asyncio.sleep(0.1)
        for s in sessions:
            s.request_stop()
        await asyncio.wait_for(asyncio.gather(*tasks, return_exceptions=True), 60.0)
        out.put(("done", {"recs": recs, "stats": [asdict(s.stats()) for s in sessions]}))

    asyncio.run(main())


def _expect(q: Any, kind: str, timeout_s: float) -> tuple:
    """The next message of a worker, which must be ``kind``; RuntimeError with what came instead or nothing."""
    try:
        msg = q.get(timeout=timeout_s)
    except queue.Empty:
        raise RuntimeError(f"no {kind!r} from a worker in {timeout_s:g} s") from None
    if msg[0] != kind:
        raise RuntimeError(f"expected {kind!r} from a worker, got {msg!r}"[:2000])
    return msg


class PlantHosts:
    """The processes of emulated units (``UNITS_PER_HOST`` each), started once, serving what each run asks."""

    def __init__(self, ctx: Any, unit: Any, max_units: int) -> None:
        common = {"profile": str(unit.profile), "pki": str(unit.pki.directory), "users": str(unit.users)}
        n = max(1, math.ceil(max_units / UNITS_PER_HOST))
        self.commands = [ctx.Queue() for _ in range(n)]
        self.out = [ctx.Queue() for _ in range(n)]
        self.procs = [ctx.Process(target=_plant_host, args=(i, common, self.commands[i], self.out[i]), daemon=True)
                      for i in range(n)]
        for pr in self.procs:
            pr.start()
        for q in self.out:
            _expect(q, "imported", 300.0)

    def start(self, endpoints: Sequence[str]) -> None:
        """Serve ``endpoints`` (``UNITS_PER_HOST`` per process, in order; what is served already goes on)."""
        parts = [endpoints[i:i + UNITS_PER_HOST] for i in range(0, len(endpoints), UNITS_PER_HOST)]
        for i, part in enumerate(parts):
            self.commands[i].put(("start", list(part)))
        for i in range(len(parts)):
            _expect(self.out[i], "ready", 60.0 + 30.0 * len(parts[i]))

    def collect(self) -> dict:
        """Every unit's samples and writes since the last collect."""
        for c in self.commands:
            c.put(("collect",))
        return {u: d for q in self.out for u, d in _expect(q, "done", 120.0)[2].items()}

    def close(self) -> None:
        for c in self.commands:
            c.put(("exit",))
        for pr in self.procs:
            pr.join(20.0)
            if pr.is_alive():
                pr.kill()
                pr.join(10.0)


def units_run(endpoints: Sequence[str], args: argparse.Namespace, unit: Any, hosts: PlantHosts, ctx: Any) -> dict:
    """``len(endpoints)`` emulated units against as many PlantSessions in one process (module docstring)."""
    n = len(endpoints)
    hosts.start(endpoints)
    hosts.collect()                                   # what came before this run
    q, stop = ctx.Queue(), ctx.Event()
    bridge = ctx.Process(target=_bridge_host, args=({"profile": str(unit.profile), "endpoints": endpoints,
                                                     "password_file": str(unit.writer_password_file)}, q, stop),
                         daemon=True)
    try:
        bridge.start()
        connected = _expect(q, "connected", 180.0)[1]
        time.sleep(args.warm_s)
        t0 = time.time()
        cpu0 = [cpu_s(bridge.pid), *(cpu_s(pr.pid) for pr in hosts.procs)]
        time.sleep(K * args.units_window_s)
        t1 = time.time()
        cpu = [(b - a) / (t1 - t0) for a, b in zip(cpu0, [cpu_s(bridge.pid), *(cpu_s(pr.pid) for pr in hosts.procs)])]
        stop.set()
        recs = _expect(q, "done", 120.0)[1]["recs"]
    finally:
        stop.set()
        bridge.join(30.0)
        if bridge.is_alive():
            bridge.kill()
            bridge.join(10.0)
        plant = hosts.collect()
    sig, cmd, rt = [], [], []
    lost = gaps = produced = 0
    for url in endpoints:
        wall = {round(s, 3): w for s, w in plant[url]["rows"]}
        walls = sorted(wall.values())
        written: dict[float, list[float]] = {}
        for w, v in plant[url]["writes"]:
            written.setdefault(v, []).append(w)
        rows = recs[url]["rows"]
        offers = dict(recs[url]["offers"])
        for s, rx, k in rows:
            w = wall.get(round(s, 3))
            if w is None:
                continue
            sig.append((w, 1e3 * (rx - w)))
            at = first_after(sorted(written.get(fuel_of(k), [])), offers[k])
            cmd.append((offers[k], 1e3 * (at - offers[k])))
            rt.append((w, 1e3 * (at - w) if at < first_after(walls, w) else math.inf))
        # lost: between the first and the last row the session had, what the plant wrote and the session lacks,
        # beyond the index jumps the session made (the gaps it reports)
        seen = [wall[round(s, 3)] for s, _, _ in rows if round(s, 3) in wall]
        if not seen:
            lost += sum(1 for w in walls if t0 <= w < t1)
            continue
        got = {round(s, 3) for s, _, _ in rows}
        span = [key for key, w in wall.items() if min(seen) <= w <= max(seen)]
        produced += len(span)
        idx = [k for _, _, k in rows]
        gaps += sum(b - a - 1 for a, b in zip(idx, idx[1:]) if b > a + 1)
        lost += sum(1 for key in span if key not in got)
    figures = {"units": n, "connected": connected, "signal_p99_ms": num(windowed(sig, t0, t1)),
               "command_p99_ms": num(windowed(cmd, t0, t1)), "round_trip_p99_ms": num(windowed(rt, t0, t1)),
               "round_trip_missed": sum(1 for t, v in rt if t0 <= t < t1 and math.isinf(v)),
               "lost": max(0, lost - gaps), "gap_samples": gaps, "plant_samples": produced,
               "bridge_process_cpu": num(cpu[0]), "plant_processes_cpu": num(sum(cpu[1:]))}
    figures["serves_10hz"] = bool(connected == n and figures["lost"] == 0 and gaps <= 0.01 * max(1, produced)
                                  and figures["round_trip_missed"] <= 0.01 * max(1, produced))
    figures["ok"] = bool(figures["serves_10hz"] and figures["round_trip_missed"] == 0 and all(
        figures[k] is not None and figures[k] < GOALS[g] for k, g in (
            ("signal_p99_ms", "signal_latency_goal_ms"), ("command_p99_ms", "command_latency_goal_ms"),
            ("round_trip_p99_ms", "round_trip_goal_ms"))))
    return figures


def units_figures(args: argparse.Namespace, work: Path) -> dict:
    import plant_loop as pl

    unit = pl.emulated_unit(work / "units")
    ctx = mp.get_context("spawn")
    hosts = PlantHosts(ctx, unit, max(args.units))
    endpoints = [f"opc.tcp://127.0.0.1:{pl.free_port()}/gt/gt_sim" for _ in range(max(args.units))]
    runs, best, served = [], 0, 0
    try:
        for n in args.units:
            log(f"{n} units against one process of bridge sessions")
            r = units_run(endpoints[:n], args, unit, hosts, ctx)
            log(json.dumps(r))
            runs.append(r)
            if r["ok"] and best == (runs[-2]["units"] if len(runs) > 1 else 0):
                best = n
            if not r["serves_10hz"]:
                break
            served = n
    finally:
        hosts.close()
    last = next((r for r in reversed(runs) if r["units"] == served), None)
    per_unit = last["bridge_process_cpu"] / served if last and last["bridge_process_cpu"] is not None else None
    return {"units_per_process": best, "units_served_at_10hz": served, "units_runs": runs,
            "bridge_cpu_per_unit": num(per_unit, 4) if per_unit is not None else None}


def main(argv: Sequence[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="short windows, units 5 and 10")
    ap.add_argument("--units", default="1,5,10,20", help="unit counts to try, ascending (default 1,5,10,20)")
    ap.add_argument("--window-s", type=float, default=6.0, help="wall seconds per window of the loop figures")
    ap.add_argument("--units-window-s", type=float, default=4.0, help="wall seconds per window of a units run")
    ap.add_argument("--warm-s", type=float, default=4.0, help="wall seconds before measuring")
    ap.add_argument("--skip-units", action="store_true", help="no units_per_process")
    ap.add_argument("--skip-loop", action="store_true", help="only units_per_process")
    args = ap.parse_args(argv)
    args.units = [int(x) for x in args.units.split(",") if x.strip()]
    if args.quick:
        args.window_s, args.units_window_s, args.warm_s = 4.0, 3.0, 2.0
        args.units = [1, 5]
    os.environ.setdefault("ROS_DOMAIN_ID", str(10 + os.getpid() % 90))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    t_start = time.monotonic()
    out: dict[str, Any] = {"load_avg_1m_start": round(os.getloadavg()[0], 2)}
    with tempfile.TemporaryDirectory(prefix="bench_plant_") as tmp:
        if not args.skip_loop:
            out |= loop_figures(args, Path(tmp))
        if not args.skip_units:
            out |= units_figures(args, Path(tmp))
    out |= GOALS
    out["load_avg_1m_end"] = round(os.getloadavg()[0], 2)
    out["wall_s"] = round(time.monotonic() - t_start, 1)
    return out


if __name__ == "__main__":
    print(json.dumps(main()))
