"""gt_ident.fleet without a cluster: windows, the excitation screen, the valve-health job (serial), reruns,
bad input. The Dask runs (scheduler + workers as processes, kill -9) are in tests/integration/test_fleet_dask.py."""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pcsv
import pyarrow.parquet as pq
import pytest
import yaml

from gt_ident.fleet.engine import run_serial
from gt_ident.fleet.jobs import ValveHealthRun, unit_trends, valve_health
from gt_ident.fleet.report import markdown, ranking, summary, write_outputs
from gt_ident.fleet.spec import FleetSpecError, load_fleet
from gt_ident.fleet.synthetic import write_synthetic_fleet
from gt_ident.fleet.unit import ProfileError, load_unit
from gt_ident.fleet.valve import WindowConfig, failed_row, iter_windows, row_schema, sample_of_row
from gt_ident.hammerstein import hammerstein_config, known_loop
from gt_ident.hammerstein.fit import fit_hammerstein
from gt_ident.hammerstein.model import IdentificationError
from gt_ident.online.pipeline import Verdict, baseline_from, excitation_precheck, refit, screened_refit, window_data
from gt_ident.online.prognosis import PrognosisConfig
from gt_ident.windows import Window

from engine_calls import DEPENDENT_CALLS, check_dependent_results  # noqa: E402

WIN = WindowConfig(8192, 4096)


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    """3 units (unit-c contaminated, scale 0 -> 1.2 over 2 months), 2 monthly files each."""
    return write_synthetic_fleet(tmp_path_factory.mktemp("fleet"), units=3, contaminated=1, months=2)


@pytest.fixture(scope="module")
def first_run(fleet, tmp_path_factory):
    out = tmp_path_factory.mktemp("out")
    res = valve_health(load_fleet(fleet.fleet_file), WIN, out, run_serial)
    return res, out


# -- excitation screen -----------------------------------------------------------------------------
def _unit(fleet, name="unit-a"):
    return load_unit(fleet.fleet_file.parent / f"profiles/{name}.yaml", name)


def _window(fleet, excited: bool) -> Window:
    wins = list(iter_windows(fleet.fleet_file.parent / "data/unit-a/01.parquet", _unit(fleet), 8192, 4096))
    return wins[1 if excited else 0].window


def _with(w: Window, **cols) -> Window:
    d = w.data.copy()
    for name, v in cols.items():
        d[:, w.columns.index(name)] = v
    return Window(w.start, w.columns, d)


def test_lazy_windows_are_the_list_and_refuse_bad_arguments_at_once(fleet):
    path = fleet.fleet_file.parent / "data/unit-a/01.parquet"
    full = iter_windows(path, _unit(fleet), 4096, 2048)
    lazy = iter_windows(path, _unit(fleet), 4096, 2048, lazy=True)
    assert not isinstance(lazy, list)
    lazy = list(lazy)
    assert len(lazy) == len(full) == 2 * 3             # two 8192-sample stretches, three windows each
    for a, b in zip(full, lazy):
        assert (a.window.start, a.t_start, a.t_end) == (b.window.start, b.t_start, b.t_end)
        np.testing.assert_array_equal(a.window.data, b.window.data)
    with pytest.raises(ValueError, match="hop"):
        iter_windows(path, _unit(fleet), 4096, 0, lazy=True)


def test_precheck_refuses_only_what_the_fit_refuses_and_costs_a_tiny_fraction(fleet):
    prof = _unit(fleet).profile()
    cfg, loop, dt = hammerstein_config(prof), known_loop(prof), prof.sample_period_s
    good = _window(fleet, excited=True)
    n = good.data.shape[0]
    t = np.arange(n)
    bad = {"steady": _window(fleet, excited=False),
           "constant r_e": _with(good, r_e=2.0, u_e1=0.0),
           "sinusoid": _with(good, r_e=4.0 * np.sin(0.3 * t), u_e1=0.0),      # PE of order 2 only
           "short": Window(good.start, good.columns, good.data[:400]),
           "u outside f0": _with(good, fuel_demand=good["fuel_demand"] + 60.0)}
    assert excitation_precheck(good, cfg) is None
    for name, w in bad.items():
        why = excitation_precheck(w, cfg)
        assert why is not None, name
        ident = window_data(w, dt).split(int(round(0.75 * w.data.shape[0])))[0]
        with pytest.raises(IdentificationError):     # the fit refuses it too: nothing identifiable is lost
            fit_hammerstein(ident, loop, cfg)
        r = screened_refit(w, dt, loop, cfg, None)
        assert r.verdict is Verdict.INVALID and r.reason.startswith("skipped:") and r.fit is None
        assert refit(w, dt, loop, cfg, None).verdict is Verdict.INVALID     # same verdict as the live node
    steady = bad["steady"]
    t0 = time.perf_counter()
    for _ in range(20):
        excitation_precheck(steady, cfg)
    t_skip = (time.perf_counter() - t0) / 20
    t0 = time.perf_counter()
    refit(good, dt, loop, cfg, None)
    t_fit = time.perf_counter() - t0
    assert t_skip < 0.02 * t_fit, (t_skip, t_fit)


# -- the engine's task dependencies ----------------------------------------------------------------
def test_serial_engine_passes_dependencies_and_their_failures():
    check_dependent_results(run_serial(DEPENDENT_CALLS))


# -- the valve-health job --------------------------------------------------------------------------
def test_contaminated_unit_flagged_healthy_units_not(fleet, first_run):
    res, out = first_run
    rows = res.table.to_pylist()
    truth = {u.name: u for u in fleet.units}
    assert {r["unit"] for r in rows} == set(truth)
    per_file = {}
    for r in rows:
        per_file.setdefault((r["unit"], r["source"]), []).append(r)
    for (unit, source), rs in per_file.items():
        month = int(Path(source).stem) - 1
        assert [r["skipped"] for r in rs] == [True, False]          # steady stretch, then the experiment
        exp = rs[1]
        scale = truth[unit].scales[month]
        assert exp["verdict"] == (Verdict.FAULT.value if scale > 0.5 else Verdict.HEALTHY.value), (unit, source, exp)
    s = summary(res)
    assert s["units_flagged"] == [u.name for u in fleet.units if u.contaminated]
    assert s["failed"] == 0 and s["windows"] == len(rows) == 3 * 2 * 2
    made = write_outputs(res, out)
    assert pq.read_table(made["table"]).equals(res.table)
    assert "unit-c" in made["summary"].read_text() and made["trend-unit-c"].stat().st_size > 10_000
    # the prognosis per unit: two judged windows each (one experiment a month) are too few for a trend
    for u in truth:
        doc = json.loads((out / f"prognosis-{u}.json").read_text())
        assert doc["unit"] == u and doc["status"] == "too_few" and doc["judged_windows"] == 2
        assert doc["level"] == 0.9 and doc["horizon_days"] == 14 and "located" in doc
        assert (out / f"prognosis-{u}.png").stat().st_size > 10_000
    assert s["crossing_ranking"] == sorted(truth) and s["units_warned"] == []
    assert "## When each valve's trend crosses tau" in made["summary"].read_text()


def test_fleet_rows_are_the_pipeline_functions_verdicts(fleet, first_run):
    """One implementation: every row equals `refit` (what the live node and gt-valve-health call) on the
    same window with the same baseline, number for number."""
    res, _ = first_run
    root = fleet.fleet_file.parent
    unit = _unit(fleet, "unit-c")
    prof = unit.profile()
    loop, cfg, dt = known_loop(prof), hammerstein_config(prof), prof.sample_period_s
    base = res.baselines["unit-c"].baseline             # the baseline the fleet tasks used
    for month in ("01", "02"):
        mine = [r for r in res.table.to_pylist() if r["source"] == f"data/unit-c/{month}.parquet"]
        wins = iter_windows(root / f"data/unit-c/{month}.parquet", unit, 8192, 4096)
        assert [w.window.start for w in wins] == [r["window_start"] for r in mine]
        for w, r in zip(wins, mine):
            v = refit(w.window, dt, loop, cfg, base)
            assert v.verdict.value == r["verdict"]
            if v.health is not None:
                assert v.health.max_abs == r["max_abs_dpsi"] and v.fit_pct == r["fit_pct"]
            sample = sample_of_row(r)                   # the trend's sample: the judged window's curve
            assert (sample is None) == (v.verdict not in (Verdict.HEALTHY, Verdict.FAULT))
            if sample is not None:
                np.testing.assert_array_equal(sample.delta_psi, v.health.delta_psi)
                np.testing.assert_array_equal(sample.std, v.health.std)
                assert sample.t == pytest.approx(0.5 * (w.t_start + w.t_end), abs=1e-3)    # the window's middle
                assert sample.tau == v.health.tau


def test_profile_path_reproduces_gt_sims_own_loop(fleet, first_run):
    """Independent check of the profile path: gt_sim's own f0/f0' and C11 (not the profile) give the same
    verdict and size."""
    from gt_sim import controllers, valve

    from gt_ident.hammerstein.fit import HammersteinConfig
    from gt_ident.hammerstein.model import known_loop_from_tf

    res, _ = first_run
    root = fleet.fleet_file.parent
    unit = _unit(fleet, "unit-c")
    loop = known_loop_from_tf(controllers.c11(0.1), valve.f0, valve.df0)
    cfg = HammersteinConfig(td=1)
    base_win = iter_windows(root / "data/unit-c/healthy.parquet", unit, 8192, 4096)[0].window
    base = baseline_from(refit(base_win, 0.1, loop, cfg, None), 0.02, loop)
    w = iter_windows(root / "data/unit-c/02.parquet", unit, 8192, 4096)[1].window
    v = refit(w, 0.1, loop, cfg, base)
    row = [r for r in res.table.to_pylist() if r["source"] == "data/unit-c/02.parquet"][1]
    assert v.verdict.value == row["verdict"] == "fault"
    assert v.health.max_abs == pytest.approx(row["max_abs_dpsi"], rel=0.05)


def test_rerun_skips_finished_work_and_a_changed_config_recomputes(fleet, first_run):
    res, out = first_run
    spec = load_fleet(fleet.fleet_file)
    n_tasks = len(list((out / "tasks").glob("*.parquet")))
    assert n_tasks == 6
    t0 = time.perf_counter()
    again = valve_health(spec, WIN, out, run_serial)
    assert time.perf_counter() - t0 < 0.5 * res.seconds
    assert again.table.equals(res.table)             # the cached rows, timings included
    assert len(list((out / "tasks").glob("*.parquet"))) == n_tasks
    # what a worker killed (SIGKILL) in the middle of write_atomic leaves: swept once every task has finished
    stale = out / "tasks" / ".0123abcd.parquet.x1y2z3.tmp"
    stale.write_bytes(b"PAR1 half a file")
    swept = valve_health(spec, WIN, out, run_serial)
    assert not stale.exists() and not list((out / "tasks").glob(".*.tmp"))
    assert any("removed 1 partial task file" in n for n in swept.notes), swept.notes
    assert swept.table.equals(res.table) and len(list((out / "tasks").glob("*.parquet"))) == n_tasks
    other = valve_health(spec, WindowConfig(8192, 4096, validate_fraction=0.3), out, run_serial)
    assert len(list((out / "tasks").glob("*.parquet"))) == 2 * n_tasks
    changed = [a["fit_pct"] != b["fit_pct"] for a, b in zip(res.table.to_pylist(), other.table.to_pylist())
               if a["fit_pct"] is not None]
    assert any(changed)


# -- the prognosis ranking -------------------------------------------------------------------------
DAY = 86400.0
T0 = 1_767_225_600.0                                    # 2026-01-01 00:00 UTC


def _trend_rows(unit: str, a: float, b: float, days: int = 8, tau: float = 0.02) -> list[dict]:
    """Judged-window rows with max |dPsi| = a + b d (d days since T0) and a fixed scatter orthogonal to the
    line and its curvature: the fitted trend crosses tau at (tau - a) / b days."""
    d = np.arange(float(days))
    X = np.vander(d, 3, increasing=True)
    r = np.resize([1.0, -1.0, -1.0, 1.0], days)
    e = r - X @ np.linalg.lstsq(X, r, rcond=None)[0]
    y = a + b * d + 3e-4 * e / np.max(np.abs(e))
    v = np.linspace(0.2, 0.8, 31)
    shape = np.exp(-((v - 0.5) / 0.1) ** 2)
    rows = []
    for di, yi in zip(d, y):
        row = failed_row(unit, f"data/{unit}/{int(di):02d}.parquet", "")
        row.update(verdict="fault" if yi >= tau else "healthy", tau=tau, max_abs_dpsi=float(yi),
                   start_time=int((T0 + di * DAY - 600) * 1000), end_time=int((T0 + di * DAY + 600) * 1000),
                   dpsi_v=v.tolist(), dpsi=(yi * shape).tolist(), dpsi_std=[4e-4] * v.size)
        rows.append(row)
    return rows


def test_units_ranked_by_when_their_trend_crosses_tau(tmp_path):
    """Known trends: above tau already first, then by the crossing (18 d before 36 d), no trend and too few
    windows last; per unit prognosis-<unit>.json, the ranked table in summary.md, the figures' JSON."""
    rows = (_trend_rows("slow", 0.002, 0.0005) + _trend_rows("flat", 0.004, 0.0)
            + _trend_rows("fast", 0.002, 0.001) + _trend_rows("over", 0.018, 0.001) + _trend_rows("new", 0.002, 0.001, 2))
    table = pa.Table.from_pylist(rows, schema=row_schema())
    units = ["slow", "flat", "fast", "over", "new"]
    run = ValveHealthRun(table, {}, (), 0.0, unit_trends(table.to_pylist(), units, PrognosisConfig()))
    made = write_outputs(run, tmp_path)
    docs = {u: json.loads(made[f"prognosis-{u}"].read_text()) for u in units}
    assert {u: d["status"] for u, d in docs.items()} == {"slow": "forecast", "flat": "no_trend", "fast": "forecast",
                                                          "over": "crossed", "new": "too_few"}
    assert docs["fast"]["crossing_t"] == pytest.approx(T0 + 18 * DAY, abs=1.0)
    assert docs["slow"]["crossing_t"] == pytest.approx(T0 + 36 * DAY, abs=1.0)
    assert docs["over"]["crossing_t"] == pytest.approx(T0 + 2 * DAY, abs=1.0)
    assert ranking(docs) == ["over", "fast", "slow", "flat", "new"]
    fig = summary(run)
    assert fig["crossing_ranking"] == ["over", "fast", "slow", "flat", "new"] and "over" in fig["units_warned"]
    text = markdown(run)
    lines = [ln for ln in text.splitlines() if ln.startswith("| ") and ln.split("|")[1].strip().isdigit()]
    assert [ln.split("|")[2].strip() for ln in lines] == ["over", "fast", "slow", "flat", "new"]
    assert "| 2 | fast | forecast | 2026-01-19 00:00 UTC | 2026-01-" in text
    assert made["prognosis-plot-fast"].stat().st_size > 10_000 and "prognosis-plot-new" in made


# -- bad input -------------------------------------------------------------------------------------
def _bad_fleet(fleet, tmp_path) -> Path:
    root = fleet.fleet_file.parent
    good = pq.read_table(root / "data/unit-a/01.parquet")
    d = tmp_path / "bad"
    d.mkdir()
    raw = (root / "data/unit-a/01.parquet").read_bytes()
    (d / "truncated.parquet").write_bytes(raw[: len(raw) // 2])
    (d / "garbage.parquet").write_bytes(b"PAR1" + bytes(range(256)) * 40)
    pq.write_table(good.drop(["r_e"]), d / "no_column.parquet")
    slow = good.set_column(good.schema.get_field_index("t"), "t", pa.array(good["t"].to_numpy() * 10.0))
    pq.write_table(slow, d / "one_hz.parquet")
    nan = good.set_column(good.schema.get_field_index("n_gp"), "n_gp", pa.array(np.full(good.num_rows, np.nan)))
    pq.write_table(nan, d / "all_nan.parquet")
    (d / "bad.csv").write_text("k,t,n_gp\n1,2,abc\n")
    pcsv.write_csv(good, d / "good.csv")
    doc = yaml.safe_load(fleet.fleet_file.read_text())
    u = doc["units"][0]
    u["archive"] = [str(p) for p in sorted(d.iterdir())] + [str(d / "missing.parquet"), "data/nothing-*.parquet"]
    doc["units"] = [u]
    f = root / "bad_fleet.yaml"
    f.write_text(yaml.safe_dump(doc))
    return f


def test_bad_files_are_failed_rows_with_their_reason(fleet, tmp_path):
    spec = load_fleet(_bad_fleet(fleet, tmp_path))
    assert any("matches no data file" in n for n in spec.units[0].notes)
    res = valve_health(spec, WIN, tmp_path / "out", run_serial)
    rows = res.table.to_pylist()
    failed = {Path(r["source"]).name: r["reason"] for r in rows if r["verdict"] == "failed"}
    assert set(failed) == {"truncated.parquet", "garbage.parquet", "no_column.parquet", "one_hz.parquet",
                           "all_nan.parquet", "bad.csv", "missing.parquet"}
    assert "'r_e'" in failed["no_column.parquet"]
    assert "profile says sample_period_s 0.1" in failed["one_hz.parquet"]
    assert "speed" in failed["all_nan.parquet"] or "no window" in failed["all_nan.parquet"]
    # the good CSV copy of a Parquet file gives the Parquet file's verdicts
    csv_rows = [r for r in rows if r["source"].endswith("good.csv")]
    ref = valve_health(load_fleet(fleet.fleet_file), WIN, tmp_path / "out2", run_serial).table.to_pylist()
    ref = [r for r in ref if r["source"] == "data/unit-a/01.parquet"]
    assert [(r["verdict"], r["max_abs_dpsi"]) for r in csv_rows] == [(r["verdict"], r["max_abs_dpsi"]) for r in ref]
    assert json.loads(json.dumps(summary(res)))["failed"] == 7


def test_fleet_file_and_profile_errors(fleet, tmp_path):
    root = fleet.fleet_file.parent
    cases = {"units: 3": "non-empty list", "units: []": "non-empty list", "[: bad": "cannot read",
             "units: [{unit: a, profile: ../p.yaml, baseline: b.parquet}]": "climbs out",
             "units: [{unit: a/b, profile: p.yaml, baseline: b.parquet}]": "plain name",
             "units: [{unit: a, profile: p.yaml, baseline: b}, {unit: a, profile: p.yaml, baseline: b}]": "unique"}
    for text, why in cases.items():
        f = root / "case.yaml"
        f.write_text(text)
        with pytest.raises(FleetSpecError, match=why):
            load_fleet(f)
    prof = yaml.safe_load((root / "profiles/unit-a.yaml").read_text())
    bad = [{"valve_map": {"u_pct": [0, 1, 2, 3], "w": [0, 2, 1, 3]}}, {"sample_period_s": float("nan")},
           {"signals": {"speed": {"column": "n_gp", "unit": "pct"}}}]                 # no speed_ref / fuel
    for change in bad:
        p = tmp_path / "p.yaml"
        p.write_text(yaml.safe_dump({**prof, **change}))
        with pytest.raises(ProfileError):
            load_unit(p, "u")
    no_exc = {**prof, "signals": {r: s for r, s in prof["signals"].items() if "excitation" not in r}}
    p.write_text(yaml.safe_dump(no_exc))
    with pytest.raises(ProfileError, match="known excitation"):
        load_unit(p, "u")


def test_unusable_profile_fails_that_units_files_only(fleet, tmp_path):
    doc = yaml.safe_load(fleet.fleet_file.read_text())
    (fleet.fleet_file.parent / "profiles/broken.yaml").write_text("sample_period_s: -1\n")
    doc["units"][1]["profile"] = "profiles/broken.yaml"
    doc["units"] = doc["units"][:2]
    f = fleet.fleet_file.parent / "broken_fleet.yaml"
    f.write_text(yaml.safe_dump(doc))
    res = valve_health(load_fleet(f), WIN, tmp_path / "out", run_serial)
    by_unit = {}
    for r in res.table.to_pylist():
        by_unit.setdefault(r["unit"], []).append(r["verdict"])
    assert by_unit["unit-b"] == ["failed", "failed"] and "failed" not in by_unit["unit-a"]
    assert any("profile unusable" in n for n in res.notes)
