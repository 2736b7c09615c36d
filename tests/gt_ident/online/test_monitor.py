"""The valve monitor (`gt_ident.online.monitor.ValveMonitor`) without ROS: the baseline set from the first
valid window, the reference carried across an outer-loop redesign and later windows judged against it, no
carry across a gap above bridge_max_gap_s (INVALID, warned once), the trend and everything on disk restored
after a restart, and a new baseline starting a new series.

The windows are the exact synthetic models of `bridge_cases` (a valve fouling across designs, each design its
own plant seen from the valve), taken through what `refit` does after the fit: compared with the reference of
their own condition (`pipeline.rejudge` on a NO_BASELINE result), so every verdict is a real comparison."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

import bridge_cases as bc
from gt_ident.hammerstein.fit import HammersteinConfig
from gt_ident.hammerstein.valve_health import compare, make_baseline
from gt_ident.online.baseline import LAST_JUDGED, VALVE_TREND, bridges_dir
from gt_ident.online.monitor import (ERROR, OK, WARN, MonitorSettings, MonitorUnit, Reference, ValveMonitor,
                                     valve_status)
from gt_ident.online.pipeline import Verdict, WindowVerdict, rejudge

DT = 0.1
N = 8192
KA, KB, KC = "K_o:aaaaaaaaaaaa", "K_o:bbbbbbbbbbbb", "K_o:cccccccccccc"
UNIT = MonitorUnit(DT, None, HammersteinConfig(), None, 0.95)
SETTINGS = MonitorSettings(tau=0.02, bridge_max_gap_s=1800.0, auto_baseline=True)


def _fit(depth: float, design: int, seed: int):
    rng = np.random.default_rng(seed)
    fn = bc.healthy if depth == 0.0 else bc.fouled(depth, bc.ABOVE)
    m = bc.model(fn, design, float(rng.uniform(0.5, 2.0)))
    return SimpleNamespace(model=m, covariance=bc.tiny_covariance(m))


def refit_like(k: int, depth: float, design: int, key: str, ref: Reference, start: int | None = None) -> WindowVerdict:
    """Window ``k`` (samples k*N .. k*N+N-1 unless ``start``) of a valve fouled ``depth`` under ``design``, as
    `refit` returns it against ``ref``: NO_BASELINE without one, else compared with its condition's reference."""
    s = k * N if start is None else start
    r = WindowVerdict(s, s + N - 1, Verdict.NO_BASELINE, "no healthy baseline set", _fit(depth, design, k), None,
                      95.0, 0.0, status="converged", outer_loop=key)
    return r if ref.baselines is None else rejudge(r, ref.baselines.for_condition(key), None, UNIT.cfg)


def _run(mon: ValveMonitor, k: int, depth: float, design: int, key: str, **kw):
    ref = mon.reference()
    return mon.judge(refit_like(k, depth, design, key, ref, **kw), t=1.8e9 + 3600.0 * k,
                     generation=ref.generation)


def _same_design(depth: float) -> float:
    """max |dPsi| of the same valve under design 0 against design 0's own healthy baseline."""
    m0 = _fit(0.0, 0, 0)
    base = make_baseline(m0.model, covariance=m0.covariance)
    m = _fit(depth, 0, 99)
    return float(compare(m.model, base, covariance=m.covariance).max_abs)


def test_baseline_from_the_first_valid_window_then_carried_across_a_redesign():
    mon = ValveMonitor(UNIT, SETTINGS)
    first = _run(mon, 0, 0.0, 0, KA)
    assert first.result.verdict is Verdict.NO_BASELINE and first.baseline_set and first.sample is None
    assert mon.baseline is not None and mon.baseline.outer_loop == KA and mon.note == "auto, window 0..8191"
    assert any(n.text == "healthy baseline: auto, window 0..8191" for n in first.notes)

    healthy = _run(mon, 1, 0.005, 0, KA)
    assert healthy.result.verdict is Verdict.HEALTHY and healthy.sample is not None
    assert mon.last_judged is healthy.result

    # the redesign: refit says "another condition's baseline"; the monitor carries the reference and judges
    assert refit_like(2, 0.005, 1, KB, mon.reference()).verdict is Verdict.INVALID
    carried = _run(mon, 2, 0.005, 1, KB)
    assert carried.result.verdict is Verdict.HEALTHY, carried.result.reason
    assert "reference carried over from the outer loop ACTIVE (K_o:aaaaaaaaaaaa)" in carried.result.reason
    assert carried.result.health.max_abs == pytest.approx(healthy.result.health.max_abs, rel=0.05)
    assert set(mon.bridges) == {KB} and mon.bridges[KB].bridged_from == KA
    assert any(n.level == "info" and "outer loop redesigned (K_o:aaaaaaaaaaaa -> K_o:bbbbbbbbbbbb)" in n.text
               for n in carried.notes)

    # later windows of the new design are judged against the carried reference: the deposit that grows is
    # read as the first design's own comparison of the same valve reads it
    later = _run(mon, 3, 0.04, 1, KB)
    assert later.result.verdict is Verdict.FAULT, later.result.reason
    assert later.result.health.max_abs == pytest.approx(_same_design(0.04), rel=0.05)
    assert [n.level for n in later.notes][-1] == "error" and "fault" in later.notes[-1].text
    assert len(mon.trend) == 3 and mon.windows_done == 4


def test_a_redesign_right_after_the_baseline_window_carries_the_reference_from_it(tmp_path):
    base = tmp_path / "baseline.json"
    mon = ValveMonitor(UNIT, SETTINGS, base)
    first = _run(mon, 0, 0.0, 0, KA)
    assert first.baseline_set and first.result.verdict is Verdict.NO_BASELINE     # published as it was fitted
    own = mon.last_judged                                                        # compared with itself
    assert own is not None and own.start == 0 and own.verdict is Verdict.HEALTHY
    assert own.health.max_abs < 1e-9 and (bridges_dir(base) / LAST_JUDGED).is_file()

    carried = _run(mon, 1, 0.0, 1, KB)              # the very next window is already another design's
    assert carried.result.verdict is Verdict.HEALTHY, carried.result.reason
    assert mon.bridges[KB].bridged_from == KA and mon.bridges[KB].carried_max < 1e-9
    later = _run(mon, 2, 0.04, 1, KB)
    assert later.result.verdict is Verdict.FAULT
    assert later.result.health.max_abs == pytest.approx(_same_design(0.04), rel=0.05)

    # ~/set_baseline does the same with the newest valid window, at the span it was judged at
    mon2 = ValveMonitor(UNIT, MonitorSettings(tau=0.02, bridge_max_gap_s=1800.0, auto_baseline=False))
    ref = mon2.reference()
    mon2.judge(refit_like(0, 0.0, 0, KA, ref), 0.0, ref.generation, span_s=(100.0, 900.0))
    assert mon2.last_judged is None and mon2.set_baseline()[0]
    assert mon2.last_judged.start == 0 and mon2.carry().span_s == (100.0, 900.0)
    ref = mon2.reference()
    j = mon2.judge(refit_like(1, 0.005, 1, KB, ref), 0.0, ref.generation, span_s=(900.0, 1700.0))
    assert j.result.verdict is Verdict.HEALTHY, j.result.reason


def test_past_bridge_max_gap_the_window_is_not_judged_and_a_warning_is_given_once():
    mon = ValveMonitor(UNIT, SETTINGS)
    _run(mon, 0, 0.0, 0, KA)
    _run(mon, 1, 0.005, 0, KA)
    gap = int(1800.0 / DT) + 1                       # one sample past bridge_max_gap_s
    start = 2 * N - 1 + gap + 1
    far = _run(mon, 2, 0.005, 1, KB, start=start)
    assert far.result.verdict is Verdict.INVALID and far.result.health is None and far.sample is None
    assert "(> bridge_max_gap_s 1800 s): reference not carried over" in far.result.reason
    warns = [n.text for n in far.notes if n.level == "warn"]
    assert len(warns) == 2 and warns[0].startswith("valve health not monitored under the outer loop ACTIVE "
                                                   "(K_o:bbbbbbbbbbbb)")
    again = _run(mon, 3, 0.005, 1, KB, start=start + N)
    assert again.result.verdict is Verdict.INVALID and "not monitored" in again.result.reason
    assert not [n for n in again.notes if "valve health not monitored" in n.text]        # warned once
    assert mon.bridges == {} and mon.last_judged.start == N
    # the gap on the data's own time (the offline tools): adjacent indices, a day apart
    mon2 = ValveMonitor(UNIT, SETTINGS)
    for k, (depth, design, key) in enumerate(((0.0, 0, KA), (0.005, 0, KA))):
        ref = mon2.reference()
        mon2.judge(refit_like(k, depth, design, key, ref), 0.0, ref.generation, span_s=(k * 1000.0, k * 1000.0 + 800))
    ref = mon2.reference()
    j = mon2.judge(refit_like(2, 0.005, 1, KB, ref), 0.0, ref.generation, span_s=(86400.0, 87200.0))
    assert j.result.verdict is Verdict.INVALID and "ended 84600 s before" in j.result.reason
    # 0: never carry
    mon3 = ValveMonitor(UNIT, MonitorSettings(tau=0.02, bridge_max_gap_s=0.0, auto_baseline=True))
    _run(mon3, 0, 0.0, 0, KA)
    _run(mon3, 1, 0.005, 0, KA)
    assert _run(mon3, 2, 0.005, 1, KB).result.verdict is Verdict.INVALID


def test_carried_references_last_judged_window_and_trend_survive_a_restart(tmp_path):
    base = tmp_path / "baseline.json"
    folder = bridges_dir(base)
    mon = ValveMonitor(UNIT, SETTINGS, base)
    _run(mon, 0, 0.0, 0, KA)
    assert base.is_file()
    for k, (depth, design, key) in enumerate(((0.005, 0, KA), (0.005, 1, KB), (0.01, 1, KB)), start=1):
        j = _run(mon, k, depth, design, key)
        assert j.result.verdict is Verdict.HEALTHY, j.result.reason
    call = lambda fn, *a: fn(*a)  # noqa: E731 (the node runs it in its fit worker process)
    from gt_ident.online.prognosis import PrognosisConfig

    assert mon.refresh_prognosis(call, PrognosisConfig(), save=True) == ()
    assert mon.prognosis is not None and mon.prognosis.max_abs.n == 3
    assert {p.name for p in folder.iterdir()} == {LAST_JUDGED, VALVE_TREND, "K_o_bbbbbbbbbbbb.json"}

    back = ValveMonitor(UNIT, SETTINGS, base)
    assert back.load() == () and back.trend_stale
    assert set(back.bridges) == {KB} and back.last_judged.end == 4 * N - 1 and len(back.trend) == 3
    assert "+1 reference(s) carried over" in back.note
    # another redesign after the restart: carried from the restored last judged window
    j = _run(back, 4, 0.01, 2, KC)
    assert j.result.verdict is Verdict.HEALTHY and "carried over from the outer loop ACTIVE (K_o:bbbbbbbbbbbb)" \
        in j.result.reason
    assert j.result.health.max_abs == pytest.approx(_same_design(0.01), rel=0.05)
    # a new baseline: a new series; a verdict fitted against the old one is not its trend's
    old = back.reference()
    note = back.install(back.baseline, "test")
    assert note.text.startswith("healthy baseline: test, saved to") and back.generation == old.generation + 1
    assert back.bridges == {} and back.last_judged is None and back.trend == ()
    assert not any(folder.iterdir())
    late = back.judge(refit_like(5, 0.01, 0, KA, old), 0.0, old.generation)
    assert late.result.verdict is Verdict.HEALTHY and late.sample is None and back.trend == ()


def test_set_baseline_needs_a_valid_window_and_status_follows_the_last_verdict():
    mon = ValveMonitor(UNIT, MonitorSettings(tau=0.02))
    assert mon.set_baseline() == (False, "baseline not set: no valid Hammerstein model yet")
    bad = WindowVerdict(0, N - 1, Verdict.INVALID, "no excitation", None, None, math.nan, 0.0)
    j = mon.judge(bad, 0.0)
    assert j.result is bad and mon.last_valid is None and mon.baseline is None
    assert valve_status(mon.last_result, "", "collecting") == (WARN, f"no model from window 0..{N - 1}: no excitation")
    _run(mon, 1, 0.0, 0, KA)                           # NO_BASELINE, auto_baseline off: no baseline
    assert mon.baseline is None and valve_status(mon.last_result, "", "x")[0] == OK
    ok, msg = mon.set_baseline()
    assert ok and msg == f"baseline set from window {N}..{2 * N - 1}" and mon.baseline.outer_loop == KA
    fault = _run(mon, 2, 0.04, 0, KA)
    assert fault.result.verdict is Verdict.FAULT
    assert valve_status(mon.last_result, "", "x") == (ERROR, f"fuel valve fault: {fault.result.reason}")
    assert valve_status(None, "no excitation known", "x") == (WARN, "no valve monitoring: no excitation known")


# -- one record through the three entry points -----------------------------------------------------------
def test_the_node_gt_valve_health_and_gt_fleet_judge_the_same_windows_alike_across_a_redesign():
    """gt_sim windows with the outer loop ACTIVE under design A (the first one the baseline), then design B (a
    redesign on a refitted plant, the valve fouled in the last one), laid end to end (11808 samples = 1181 s
    between windows, inside bridge_max_gap_s) with the controllers each ran: the monitor as the node uses it
    (`jobs.window_job` + `judge`), ``gt-valve-health``'s `judge_windows` and ``gt-fleet valve-health``'s
    per-unit `window_rows` give the same verdicts window by window, the first window of B carried over."""
    import hashlib
    from pathlib import Path

    import outer_sim
    from gt_ident.data import DataWindow
    from gt_ident.fleet.unit import FleetUnit
    from gt_ident.fleet.valve import WindowConfig, window_rows
    from gt_ident.tools.valve_health import judge_windows
    from gt_ident.online.jobs import window_job
    from gt_unit.profile import load_profile, shipped_profile_path

    path = Path(shipped_profile_path("gt_sim"))
    prof = load_profile(path)
    wins, paths = outer_sim.redesign_record(20000)   # one record: window k and its controllers shifted
    record = [DataWindow(w, w.start * DT, w.end * DT) for w in wins]
    tau, vf = prof.identification.tau, prof.identification.validate_fraction
    call = lambda fn, *args: fn(*args)  # noqa: E731

    node = ValveMonitor(MonitorUnit.of(prof), MonitorSettings(tau=tau, auto_baseline=True))
    live = []
    for dw in record:                                 # the node: fit against the reference, then judge
        ref = node.reference()
        r = window_job(call, dw.window, DT, prof, _cfg_of(prof), ref.baselines, vf, paths)
        live.append(node.judge(r, dw.t_start, ref.generation).result)
    assert [r.verdict for r in live] == [Verdict.NO_BASELINE, Verdict.HEALTHY, Verdict.HEALTHY, Verdict.HEALTHY,
                                         Verdict.FAULT], [r.reason for r in live]
    assert "reference carried over from the outer loop ACTIVE" in live[2].reason
    assert live[2].outer_loop != live[1].outer_loop == node.baseline.outer_loop

    base = node.baseline                              # the same baseline (auto, from the first window)
    cli = judge_windows(prof, base, [("rec", record[1:], None, tuple(paths))], tau, len(record[0].window.data))
    unit = FleetUnit("gt_sim", str(path), hashlib.sha256(path.read_bytes()).hexdigest())
    fleet = window_rows(unit, base, record[1:], WindowConfig(validate_fraction=vf), "rec", outer=paths)
    want = [r.verdict.value for r in live[1:]]
    assert [r.verdict.lower() for r in cli] == want
    assert [row["verdict"] for row in fleet] == want
    for r, c, f in zip(live[1:], cli, fleet):
        assert c.max_abs_dpsi == pytest.approx(r.health.max_abs, rel=1e-6)
        assert f["max_abs_dpsi"] == pytest.approx(r.health.max_abs, rel=1e-6)
    assert "carried over" in cli[1].reason and "carried over" in fleet[1]["reason"]


def _cfg_of(prof):
    """The fit settings the node starts with (its parameters at the profile's defaults)."""
    from gt_ident.hammerstein import hammerstein_config

    return hammerstein_config(prof)
