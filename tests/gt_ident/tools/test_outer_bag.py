"""A recorded redesign through the three entry points from real files: gt_sim windows with gt_control's outer
loop ACTIVE under design A, then under design B (a redesign on a refitted plant, the valve fouled in the last
window), written as two rosbag2 bags the way the graph records them (/gt/signals, /gt/excitation,
/gt/outer_loop, /gt/control/controller). The ident node's path (its stream join, its controllers, the fit job
and the monitor, fed the bags' messages in log-time order), ``gt-valve-health`` and ``gt-fleet valve-health``
read the same files and give the same verdict window by window, the first window of B judged against the
reference carried over from A's last window, which is in the other file. A bag whose controllers do not
decode gives INVALID windows that say why."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

import outer_sim
from gt_ident.bag import DEFAULT_QOS, BagWriter, TopicSpec, iter_messages, message_definition
from gt_ident.bag.format import LATCHED
from gt_ident.data import chapter3_roles, hammerstein_windows, load_data
from gt_ident.fleet.engine import run_serial
from gt_ident.fleet.jobs import valve_health
from gt_ident.fleet.spec import load_fleet
from gt_ident.fleet.valve import WindowConfig
from gt_ident.hammerstein import hammerstein_config
from gt_ident.online.jobs import window_job
from gt_ident.online.monitor import MonitorSettings, MonitorUnit, ValveMonitor
from gt_ident.online.pipeline import OUTER_MODE_COLUMN, OUTER_VIGV_COLUMN, Verdict
from gt_ident.online.streams import ChapterThreeStream, Controllers, readers
from gt_ident.online import record_baseline
from gt_ident.tools.valve_health import judge_windows
from gt_unit.profile import load_profile, shipped_profile_path

DT = 0.1
T0 = 1_700_000_000.0
OFF = 20000                 # window k starts at sample 600 + k * OFF: 1181 s between windows
TYPES = {"/gt/signals": "TurbineSignals", "/gt/excitation": "Excitation", "/gt/outer_loop": "OuterLoopCommand",
         "/gt/control/controller": "OuterController"}


def _typestore():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    defs = {}
    for name in TYPES.values():
        full = f"gt_interfaces/msg/{name}"
        defs[full] = message_definition(full)
        ts.register(get_types_from_msg(defs[full].split("\n" + "=" * 80)[0], full))
    return ts, defs


class Writer:
    """Messages of the four topics, CDR by rosbags, into one bag."""

    def __init__(self, w: BagWriter, ts, defs) -> None:
        self.w, self.ts = w, ts
        for topic, name in TYPES.items():
            qos = LATCHED if name == "OuterController" else DEFAULT_QOS
            w.add_topic(TopicSpec(topic, f"gt_interfaces/msg/{name}", (qos,), definition=defs[f"gt_interfaces/msg/{name}"]))

    def put(self, topic: str, index: float, **fields) -> None:
        ts, name = self.ts, f"gt_interfaces/msg/{TYPES[topic]}"
        ns = int(round((T0 + index * DT) * 1e9))
        hdr = ts.types["std_msgs/msg/Header"](stamp=ts.types["builtin_interfaces/msg/Time"](
            sec=ns // 10**9, nanosec=ns % 10**9), frame_id="gt_sim")
        self.w.write(topic, ns, bytes(ts.serialize_cdr(ts.types[name](header=hdr, **fields), name)))

    def window(self, w, pending: list | None = None, bad_n_x: int | None = None) -> None:
        """One window's samples, each after the controllers of ``pending`` (time ordered) published before it;
        the command answering sample i is the one applied at i + 1."""
        pending = [] if pending is None else pending
        c = {n: w[n] for n in ("n_gp", "speed_ref", "fuel_demand", "load_fraction", "r_e", "u_e1", "outer_fuel",
                               OUTER_MODE_COLUMN, OUTER_VIGV_COLUMN)}
        for j in range(w.data.shape[0]):
            i = w.start + j
            while pending and pending[0].sample_index - 0.25 < i - 0.5:
                self.controller(pending.pop(0), bad_n_x)
            self.put("/gt/outer_loop", i - 0.5, sample_index=i - 1, fuel_pct=float(c["outer_fuel"][j]),
                     vigv_deg=float(c[OUTER_VIGV_COLUMN][j]), mode=int(c[OUTER_MODE_COLUMN][j] > 0.5))
            self.put("/gt/signals", i, sample_index=i, sample_period_s=DT, load_fraction=float(c["load_fraction"][j]),
                     n_gp_pct=float(c["n_gp"][j]), speed_ref_pct=float(c["speed_ref"][j]), t5_k=0.0, t5_ref_k=0.0,
                     p2_kpa=0.0, fuel_demand_pct=float(c["fuel_demand"][j]), vigv_cmd_deg=0.0, load_power_mw=0.0,
                     lube_oil_pressure_kpa=0.0, t_brg23_k=0.0, t_gpthrust_k=0.0)
            self.put("/gt/excitation", i, sample_index=i, active=True, r_e_pct=float(c["r_e"][j]),
                     u_e1_pct=float(c["u_e1"][j]), u_e2_deg=0.0, omega_d_mw=0.0)

    def controller(self, p, n_x: int | None = None) -> None:
        """The OuterController gt_control publishes for fuel path ``p`` (``n_x``: a malformed size)."""
        n = p.a.shape[0]
        self.put("/gt/control/controller", p.sample_index - 0.25, design_id=p.design_id, point_id=p.point_id,
                 sample_index=p.sample_index, dt=p.dt, hold_factor=p.hold_factor, n_x=n if n_x is None else n_x,
                 a=np.asarray(p.a, float).reshape(-1), b=np.asarray(p.b, float), c=np.asarray(p.c, float), d=p.d,
                 y_bar=p.y_bar, w_y=p.w_y, fuel_gain=p.gain, load_fraction=0.7, u_min=p.u_min, u_max=p.u_max,
                 rate_max=p.rate_max, vigv_min=p.vigv_min, vigv_max=p.vigv_max, vigv_rate_max=p.vigv_rate_max,
                 vigv_gain=p.vigv_gain)


def _write(folder: Path, windows, paths, ts, defs, bad_n_x: int | None = None) -> Path:
    """A bag of ``windows`` and the controllers in ``paths`` that act up to its last sample, in time order."""
    end = windows[-1].end
    pending = sorted((p for p in paths if p.sample_index <= end), key=lambda p: p.sample_index)
    with BagWriter(folder, metadata_period_s=0.0) as bw:
        w = Writer(bw, ts, defs)
        for x in windows:
            w.window(x, pending, bad_n_x)
    return folder


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    """Windows 0, 1 (design A) in early/, 2, 3, 4 (design B, the last one fouled) in late/."""
    wins, paths = outer_sim.redesign_record(OFF)
    root = tmp_path_factory.mktemp("outer_bags")
    ts, defs = _typestore()
    early = _write(root / "b_early", wins[:2], [p for p in paths if p.sample_index < wins[2].start - 600], ts, defs)
    late = _write(root / "a_late", wins[2:], [p for p in paths if p.sample_index >= wins[2].start - 600], ts, defs)
    return root, early, late, wins, paths, ts, defs


def node_verdicts(prof, bags, ts):
    """The ident node's path without ROS: its stream join and controllers fed every message in log-time order,
    each window fitted (`window_job`) against the monitor's reference and judged; auto baseline."""
    msgs = []
    for bag in bags:
        _, raw, _ = iter_messages(bag)
        msgs += [(m.log_time_ns, m.topic, ts.deserialize_cdr(m.data, f"gt_interfaces/msg/{TYPES[m.topic]}"))
                 for m in raw]
    msgs.sort(key=lambda x: x[0])
    proto = {}
    for _, topic, m in msgs:
        proto.setdefault(topic, m)
    rd = readers(prof, proto.__getitem__, lambda name: f"/gt/{name}")
    ident = prof.identification
    stream, known = ChapterThreeStream(rd, ident.window, ident.hop), Controllers(64)
    mon = ValveMonitor(MonitorUnit.of(prof), MonitorSettings(tau=ident.tau, auto_baseline=True))
    cfg, call, out = hammerstein_config(prof), (lambda fn, *args: fn(*args)), []
    for _, topic, m in msgs:
        k = int(m.sample_index) if hasattr(m, "sample_index") else 0
        if topic == "/gt/signals":
            wins = stream.signals(k, [r.read(m) for r in rd.signals])
        elif topic == "/gt/excitation":
            wins = stream.excitation(k, [r.read(m) for _, r in rd.excitation])
        elif topic == "/gt/outer_loop":
            wins = stream.command(k, float(m.fuel_pct), m.mode == 1, float(m.vigv_deg))
        else:
            assert known.add(m) == ""
            wins = []
        for w in wins:
            ref = mon.reference()
            r = window_job(call, w, DT, prof, cfg, ref.baselines, ident.validate_fraction, known.snapshot())
            out.append(mon.judge(r, T0 + w.start * DT, ref.generation).result)
    return out, mon


def test_a_recorded_redesign_is_judged_alike_by_the_node_gt_valve_health_and_gt_fleet(record, tmp_path):
    root, early, late, wins, _, ts, _ = record
    path = Path(shipped_profile_path("gt_sim"))
    prof = load_profile(path)
    ident = prof.identification

    live, node = node_verdicts(prof, [early, late], ts)
    assert [r.start for r in live] == [w.start for w in wins]
    assert [r.verdict for r in live] == [Verdict.NO_BASELINE, Verdict.HEALTHY, Verdict.HEALTHY, Verdict.HEALTHY,
                                         Verdict.FAULT], [r.reason for r in live]
    assert "reference carried over from the outer loop ACTIVE" in live[2].reason
    assert live[2].outer_loop != live[1].outer_loop == node.baseline.outer_loop != ""

    # what gt_ident.data reads from the bags: the node's window columns and the controllers
    datas = [load_data(b, prof, chapter3_roles(prof), outer_loop=True) for b in (early, late)]
    dws = [dw for d in datas for dw in hammerstein_windows(d, prof, ident.window, ident.hop)]
    assert [dw.window.start for dw in dws] == [w.start for w in wins]
    for dw, w in zip(dws, wins):
        for c in ("n_gp", "fuel_demand", "outer_fuel", OUTER_MODE_COLUMN, OUTER_VIGV_COLUMN):
            np.testing.assert_allclose(dw.window[c], w[c], rtol=0, atol=1e-12)
        assert dw.controllers and all(m.message is not None for m in dw.controllers)
    assert not [i for d in datas for i in d.issues if i.kind == "outer_held"]

    # gt-valve-health: HEALTHY = early (its first window the baseline, as the node's auto baseline), DATA both
    base, base_res, _ = record_baseline(datas[0], prof, ident.window, ident.hop, ident.tau, ident.validate_fraction)
    assert base.outer_loop == node.baseline.outer_loop and base_res.start == wins[0].start
    jobs = [(d.source, hammerstein_windows(d, prof, ident.window, ident.hop), d) for d in datas]
    cli = judge_windows(prof, base, jobs, ident.tau, ident.window)

    # gt-fleet valve-health: the archive listed late first; the unit's files are judged in time order
    fleet_file = tmp_path / "fleet.yaml"
    fleet_file.write_text(yaml.safe_dump({"units": [{"unit": "gt_sim", "profile": str(path), "baseline": str(early),
                                                     "archive": [str(late), str(early)]}]}))
    run = valve_health(load_fleet(fleet_file), WindowConfig(), tmp_path / "out", run_serial)
    rows = sorted(run.table.to_pylist(), key=lambda r: r["window_start"])
    assert run.baselines["gt_sim"].baseline.outer_loop == node.baseline.outer_loop

    want = [r.verdict.value for r in live[1:]]
    measured = {"node": [r.verdict.value for r in live], "cli": [r.verdict.lower() for r in cli],
                "fleet": [r["verdict"] for r in rows]}
    print("verdicts by window:", measured)
    assert measured["cli"][0] == measured["fleet"][0] == "healthy"          # the baseline window against itself
    assert measured["cli"][1:] == want and measured["fleet"][1:] == want, measured
    for r, c, f in zip(live[1:], cli[1:], rows[1:]):
        assert c.max_abs_dpsi == pytest.approx(r.health.max_abs, rel=1e-6)
        assert f["max_abs_dpsi"] == pytest.approx(r.health.max_abs, rel=1e-6)
    assert "carried over" in cli[2].reason and "carried over" in rows[2]["reason"]
    assert rows[2]["source"].endswith("a_late") and rows[1]["source"].endswith("b_early")

    # a rerun reuses every file's rows and what it carried on: the same table
    again = valve_health(load_fleet(fleet_file), WindowConfig(), tmp_path / "out", run_serial)
    assert [r["verdict"] for r in sorted(again.table.to_pylist(), key=lambda r: r["window_start"])] == \
        measured["fleet"]


def test_controllers_that_do_not_decode_make_the_active_windows_invalid_with_the_reason(record, tmp_path):
    _, _, _, wins, paths, ts, defs = record
    prof = load_profile(shipped_profile_path("gt_sim"))
    ident = prof.identification
    assert all(p.a.shape[0] > 1 for p in paths)
    bad = _write(tmp_path / "bad", wins[2:3], paths, ts, defs, bad_n_x=1)    # n_x says 1, a holds more
    data = load_data(bad, prof, chapter3_roles(prof), outer_loop=True)
    dws = hammerstein_windows(data, prof, ident.window, ident.hop)
    mon = ValveMonitor(MonitorUnit.of(prof), MonitorSettings(tau=ident.tau))
    r = mon.assess(dws[0], ident.validate_fraction).result
    assert r.verdict is Verdict.INVALID and r.fit is None
    assert "controller it ran is unknown" in r.reason and "OuterController from sample" in r.reason \
        and "refused" in r.reason, r.reason
    # no controller topic at all: the ACTIVE window says its controller is unknown (no crash)
    plain = tmp_path / "no_controller"
    with BagWriter(plain, metadata_period_s=0.0) as bw:
        Writer(bw, ts, defs).window(wins[2])
    d2 = load_data(plain, prof, chapter3_roles(prof), outer_loop=True)
    r2 = mon.assess(hammerstein_windows(d2, prof, ident.window, ident.hop)[0], ident.validate_fraction).result
    assert r2.verdict is Verdict.INVALID and "controller it ran is unknown" in r2.reason
