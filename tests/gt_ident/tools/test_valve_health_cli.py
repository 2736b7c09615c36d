"""gt-valve-health on a foreign unit: its own controller, valve table, 5 Hz, rpm, CSV export."""
from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

import foreign_unit as fu

from gt_ident.tools.valve_health import build_parser, main
from gt_ident.online.prognosis import DAY_S, PrognosisConfig
from gt_ident.online.prognosis_report import prognosis_config


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("foreign")
    dirty = fu.simulate(5000, seed=23, kappa=0.04)
    return {"profile": fu.write_profile(d / "foreign.yaml"),
            "healthy": fu.write_csv(d / "healthy.csv", fu.simulate(5000, seed=21)),
            "healthy2": fu.write_csv(d / "healthy2.csv", fu.simulate(5000, seed=22)),
            "dirty": fu.write_csv(d / "dirty.csv", dirty), "dirty_rec": dirty, "dir": d}


def _run(argv, capsys):
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_foreign_unit_healthy_vs_contaminated(files, capsys, tmp_path):
    rc, out, err = _run(["--profile", str(files["profile"]), "--baseline", str(files["healthy"]),
                         str(files["healthy2"]), str(files["dirty"]), "--json", "--no-progress",
                         "--report", str(tmp_path / "rep")], capsys)
    assert rc == 0, err
    res = json.loads(out.strip().splitlines()[-1])["results"]
    verdicts = {(r["source"].rsplit("/", 1)[-1], r["window"]): r["verdict"] for r in res}
    assert verdicts == {("healthy2.csv", 0): "HEALTHY", ("healthy2.csv", 1): "HEALTHY",
                        ("dirty.csv", 0): "FAULT", ("dirty.csv", 1): "FAULT"}
    for r in res:
        assert set(r) >= {"source", "start", "end", "verdict", "max_abs_dpsi", "reason"}
        assert r["converged"] is True and r["fit_pct"] > 90
    # where: the contamination's centre on the stroke (truth of the generator), from f0^-1 of the argmax
    rec = files["dirty_rec"]
    u_true = fu.DF_CENTER
    for r in res:
        if r["verdict"] == "FAULT":
            assert abs(r["location_u_pct"] - u_true) < 2.0, r       # within 2 % of the stroke
            assert r["max_abs_dpsi"] > 0.5 * rec.delta_f.max()
    assert "FAULT" in out and "location" in out                 # the table
    assert {p.name for p in (tmp_path / "rep").iterdir()} == {"trend.png", "dpsi.png", "prognosis.png",
                                                                "results.json"}
    # the trend of the four judged windows: the same prognosis on stdout, in --json and in results.json
    prog = json.loads(out.strip().splitlines()[-1])["prognosis"]
    assert prog["status"] in ("too_few", "no_trend", "crossed", "forecast") and prog["judged_windows"] == 4
    assert prog["level"] == 0.9 and prog["horizon_days"] == 14 and set(prog["located"]) >= {"status", "crossing_t"}
    assert json.loads((tmp_path / "rep" / "results.json").read_text())["prognosis"] == prog
    assert f"trend: max |dPsi| {prog['status']}" in out and "trend: cleanings detected" in out


@pytest.mark.parametrize("case, words", [
    ("missing_role", "fuel_command"),
    ("bad_table", "valve_map.w"),
    ("unstable", "unstable"),
    ("improper", "improper"),
    ("unit", "furlongs"),
    ("missing_data", "no such file"),
    ("no_time", "no time column"),
    ("window", "--window"),
    ("level", "--level 1.2"),
    ("horizon", "--horizon-days"),
])
def test_bad_input_exit_2_with_reason(files, capsys, tmp_path, case, words):
    doc = fu.profile_doc()
    data = str(files["dirty"])
    extra = []
    if case == "missing_role":
        del doc["signals"]["fuel_command"]
    elif case == "bad_table":
        doc["valve_map"]["w"][5], doc["valve_map"]["w"][6] = doc["valve_map"]["w"][6], doc["valve_map"]["w"][5]
    elif case == "unstable":
        doc["speed_controller"] = {"num": [0.5, 0.1], "den": [1.0, -2.1, 1.1]}
    elif case == "improper":
        doc["speed_controller"] = {"num": [0.5, 0.1], "den": [0.0, 1.0]}
    elif case == "unit":
        doc["signals"]["speed"]["unit"] = "furlongs"
    elif case == "missing_data":
        data = str(tmp_path / "nope.csv")
    elif case == "no_time":
        p = tmp_path / "nt.csv"
        p.write_text(files["dirty"].read_text().replace("t,N,", "time,N,", 1))
        data = str(p)
    elif case == "window":
        extra = ["--window", "10"]
    elif case == "level":
        extra = ["--level", "1.2"]
    elif case == "horizon":
        extra = ["--horizon-days", "inf"]
    prof = tmp_path / "p.yaml"
    prof.write_text(yaml.safe_dump(doc))
    rc, out, err = _run(["--profile", str(prof), "--baseline", str(files["healthy"]), data, "--json",
                         "--no-progress"] + extra, capsys)
    assert rc == 2
    assert err.startswith("gt-valve-health: ") and words in err, err
    assert "Traceback" not in err


def test_prognosis_options_default_to_the_cores():
    args = build_parser().parse_args(["--profile", "p", "--baseline", "b", "d"])
    assert prognosis_config(args) == PrognosisConfig() and args.horizon_days * DAY_S == PrognosisConfig().horizon_s


def test_short_and_unusable_data_are_invalid_rows_not_crashes(files, capsys, tmp_path):
    rec = fu.simulate(5000, seed=24)
    short = fu.write_csv(tmp_path / "short.csv", rec, rows=slice(0, 1500))        # shorter than one window
    flat = fu.ForeignRecord(rec.t, np.full(5000, fu.RATED_RPM), np.full(5000, fu.RATED_RPM), np.full(5000, 55.0),
                            rec.r_e, rec.delta_f)
    flat_csv = fu.write_csv(tmp_path / "flat.csv", flat)                          # no excitation at all
    rc, out, err = _run(["--profile", str(files["profile"]), "--baseline", str(files["healthy"]), str(short),
                         str(flat_csv), "--json", "--no-progress"], capsys)
    assert rc == 0, err
    res = json.loads(out.strip().splitlines()[-1])["results"]
    assert [r["verdict"] for r in res] == ["INVALID", "INVALID", "INVALID"]
    assert "no gap-free stretch of 2500" in res[0]["reason"]
    assert res[1]["max_abs_dpsi"] is None and res[1]["reason"]


def test_baseline_without_a_valid_window(files, capsys, tmp_path):
    short = fu.write_csv(tmp_path / "short.csv", fu.simulate(5000, seed=25), rows=slice(0, 800))
    rc, out, err = _run(["--profile", str(files["profile"]), "--baseline", str(short), str(files["dirty"]),
                         "--no-progress"], capsys)
    assert rc == 2 and "no valid baseline window" in err


def test_data_problems_are_reported_in_the_output(files, capsys, tmp_path):
    """A gap, NaN cells and a unit-annotated header: the problems are listed, windows avoid them."""
    rec = fu.simulate(5600, seed=26, kappa=0.04)
    p = fu.write_csv(tmp_path / "holes.csv", rec, rows=np.r_[0:2600, 2650:5600])
    lines = p.read_text().splitlines()
    lines[0] = "t [s],N [rpm],N_ref [rpm],u [%]"          # header units agree with the profile
    lines[2601] = lines[2601].split(",")[0] + ",nan,,"
    p.write_text("\n".join(lines) + "\n")
    rc, out, err = _run(["--profile", str(files["profile"]), "--baseline", str(files["healthy"]), str(p),
                         "--json", "--no-progress"], capsys)
    assert rc == 0, err
    assert "gap (time): 1x" in out and "50 missing sample(s)" in out
    assert "non_finite (speed): 1x" in out and "non_finite (fuel_command): 1x" in out
    res = json.loads(out.strip().splitlines()[-1])["results"]
    t_gap = rec.t[2600]
    assert len(res) == 2 and res[0]["verdict"] == "FAULT" and "HEALTHY" not in [r["verdict"] for r in res]
    for r in res:                                           # no window spans the gap or the NaN row
        assert r["end"] < t_gap or r["start"] >= rec.t[2650] + fu.DT - 1e-6     # NaN row at t[2650]
