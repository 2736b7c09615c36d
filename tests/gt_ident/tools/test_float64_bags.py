"""Bags that are not gt's: one std_msgs/Float64 topic per signal, gaps between segments, log
times jittered, written with rosbags -> gt-ssi and gt-valve-health give the same model / verdicts as the
same data in gt's own format (TurbineSignals with sample_index)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

import foreign_unit as fu
from bag_craft import SIG, signals_typestore
from ssi_fixtures import noisy_segments, random_mimo

from gt_ident.tools.valve_health import main as valve_main
from gt_ident.tools.ssi import main as ssi_main

ROOT = Path(__file__).resolve().parents[3]
SIG_FIELDS = ("load_fraction", "n_gp_pct", "speed_ref_pct", "t5_k", "t5_ref_k", "p2_kpa", "fuel_demand_pct",
              "vigv_cmd_deg", "load_power_mw", "lube_oil_pressure_kpa", "t_brg23_k", "t_gpthrust_k")


def _writer(path: Path):
    from rosbags.rosbag2 import StoragePlugin, Writer

    return Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)


def write_float64_bag(path: Path, t: np.ndarray, columns: dict[str, np.ndarray], jitter_s: float, seed: int) -> Path:
    """One Float64 topic per column, log time = t + uniform jitter (no header: log time is the stamp)."""
    ts = signals_typestore()
    F = ts.types["std_msgs/msg/Float64"]
    rng = np.random.default_rng(seed)
    with _writer(path) as w:
        conns = {name: w.add_connection(name, "std_msgs/msg/Float64", typestore=ts) for name in columns}
        for name, vals in columns.items():            # topic after topic: log times interleave in the file
            jit = rng.uniform(-jitter_s, jitter_s, t.size)
            for ti, v, j in zip(t, vals, jit):
                w.write(conns[name], int(round((ti + j) * 1e9)), ts.serialize_cdr(F(data=float(v)), F.__msgtype__))
    return path


def write_gt_bag(path: Path, t: np.ndarray, index: np.ndarray, fields: dict[str, np.ndarray], dt: float,
                 unit: str) -> Path:
    """gt's own format: TurbineSignals on /gt/signals with header stamp and sample_index."""
    ts = signals_typestore()
    T, H, S = ts.types["builtin_interfaces/msg/Time"], ts.types["std_msgs/msg/Header"], ts.types[SIG]
    with _writer(path) as w:
        c = w.add_connection("/gt/signals", SIG, typestore=ts)
        for i in range(t.size):
            ns = int(round(t[i] * 1e9))
            vals = {f: float(fields[f][i]) if f in fields else 0.0 for f in SIG_FIELDS}
            m = S(header=H(stamp=T(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=unit), sample_index=int(index[i]),
                  sample_period_s=dt, **vals)
            w.write(c, ns, ts.serialize_cdr(m, SIG))
    return path


def _with_gaps(n_rows: int, gaps: list[tuple[int, int]]) -> np.ndarray:
    keep = np.ones(n_rows, dtype=bool)
    for a, b in gaps:
        keep[a:b] = False
    return np.nonzero(keep)[0]


# -- gt-ssi ----------------------------------------------------------------------------------------
def test_gt_ssi_float64_topics_same_model_as_gt_format(tmp_path, capsys):
    rng = np.random.default_rng(4)
    segs = noisy_segments(random_mimo(3), 3, rng, noise=0.05)
    dt, gap = 1.0, 40
    idx, us, ys = [], [], []
    k = 0
    for u, y in segs:
        idx.append(np.arange(k, k + len(u)))
        us.append(u)
        ys.append(y)
        k += len(u) + gap                        # 40 missing samples between segments
    idx, u, y = np.concatenate(idx), np.vstack(us), np.vstack(ys) + 300.0
    t = 1.7e9 + idx * dt
    f64 = write_float64_bag(tmp_path / "f64", t, {"/u1": u[:, 0], "/u2": u[:, 1], "/u3": u[:, 2],
                                                  "/y1": y[:, 0], "/y2": y[:, 1]}, jitter_s=0.2 * dt, seed=1)
    gt = write_gt_bag(tmp_path / "gt", t, idx, {"n_gp_pct": u[:, 0], "vigv_cmd_deg": u[:, 1],
                                                "lube_oil_pressure_kpa": u[:, 2], "t_brg23_k": y[:, 0],
                                                "t_gpthrust_k": y[:, 1]}, dt, "")
    common = ["--order", "3", "--rows", "4", "--rtol", "0.02", "--no-progress"]
    rc_f = ssi_main([str(f64), "--inputs", "/u1:data,/u2:data,/u3:data", "--outputs", "/y1:data,/y2:data",
                     "--report", str(tmp_path / "rf")] + common)
    out_f = capsys.readouterr().out
    rc_g = ssi_main([str(gt), "--inputs", "n_gp_pct,vigv_cmd_deg,lube_oil_pressure_kpa",
                     "--outputs", "t_brg23_k,t_gpthrust_k", "--report", str(tmp_path / "rg")] + common)
    out_g = capsys.readouterr().out
    assert rc_f == 0 and rc_g == 0, out_f + out_g
    assert "no sample_index" not in out_f
    mf = json.loads(next((tmp_path / "rf").rglob("model.json")).read_text())
    mg = json.loads(next((tmp_path / "rg").rglob("model.json")).read_text())
    n = sum(len(u) for u, _ in segs)
    assert f"{n} samples in 3 gap-free pieces" in out_f and f"{n} samples in 3 gap-free pieces" in out_g
    assert len(mf["segments"]) == len(mg["segments"]) >= 1
    assert [s["length"] for s in mf["segments"]] == [s["length"] for s in mg["segments"]]
    np.testing.assert_allclose(mf["fit_pct"], mg["fit_pct"], rtol=1e-9)
    pf = np.sort_complex(np.array([complex(*p) for p in mf["poles"]]))
    pg = np.sort_complex(np.array([complex(*p) for p in mg["poles"]]))
    np.testing.assert_allclose(pf, pg, atol=1e-9)
    true = np.sort_complex(np.linalg.eigvals(np.asarray(random_mimo(3).A)))
    np.testing.assert_allclose(pf, true, atol=0.05)          # and it is the right model


def test_gt_ssi_profile_roles_and_tolerance(tmp_path, capsys):
    """Signals named by the profile's roles (topic fields, units converted: degC -> K)."""
    rng = np.random.default_rng(5)
    (u, y), = noisy_segments(random_mimo(3), 1, rng, noise=0.05)
    t = 1.7e9 + np.arange(len(u)) * 1.0
    bag = write_float64_bag(tmp_path / "b", t, {"/n": u[:, 0] + 100, "/v": u[:, 1], "/p": u[:, 2] + 300,
                                                "/tb": y[:, 0] + 50.0, "/tg": y[:, 1] + 50.0}, 0.1, seed=2)
    doc = fu.profile_doc()
    doc.pop("time")
    doc["sample_period_s"] = 1.0
    doc["models"] = {"cobra_period_s": 1.0}
    doc["signals"] = {"speed": {"topic": "/n", "field": "data"}, "speed_ref": {"topic": "/n", "field": "data"},
                      "fuel_command": {"topic": "/v", "field": "data"},
                      "lube_oil_pressure": {"topic": "/p", "field": "data", "unit": "kPa"},
                      "bearing_temperature_23": {"topic": "/tb", "field": "data", "unit": "degC"},
                      "bearing_temperature_thrust": {"topic": "/tg", "field": "data", "unit": "degC"}}
    doc["speed_controller"] = {"num": [0.5], "den": [1.0, -1.0]}
    p = tmp_path / "p.yaml"
    p.write_text(yaml.safe_dump(doc))
    rc = ssi_main([str(bag), "--profile", str(p), "--inputs", "speed,fuel_command,lube_oil_pressure",
                   "--outputs", "bearing_temperature_23,bearing_temperature_thrust", "--order", "3", "--rows", "4",
                   "--rtol", "0.02", "--no-progress", "--report", str(tmp_path / "r")])
    out = capsys.readouterr().out
    assert rc == 0, out
    m = json.loads(next((tmp_path / "r").rglob("model.json")).read_text())
    np.testing.assert_allclose(m["y_mean"], np.mean(y, axis=0) + 50.0 + 273.15, rtol=1e-9)   # converted to K
    # a tolerance below the jitter leaves rows unmatched: gaps, so fewer samples (never interpolated)
    rc = ssi_main([str(bag), "--profile", str(p), "--inputs", "speed,fuel_command,lube_oil_pressure",
                   "--outputs", "bearing_temperature_23", "--order", "3", "--rows", "4", "--join-tolerance", "0.08",
                   "--no-progress"])
    cap = capsys.readouterr()
    out = cap.out
    assert rc in (0, 3), cap.out + cap.err
    import re
    n_kept = int(re.search(r"(\d+) samples in \d+ gap-free", out).group(1))
    assert 0 < n_kept < 0.6 * len(u), out      # jitter +-0.1 s vs 0.08 s: many rows lack a partner


# -- gt-valve-health ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def foreign_runs():
    """Healthy and contaminated records of the foreign unit, each with two gaps."""
    recs = {"healthy": fu.simulate(5600, seed=11), "dirty": fu.simulate(5600, seed=12, kappa=0.04)}
    rows = _with_gaps(5600, [(2500, 2540), (5100, 5120)])
    return recs, rows


def _float64_profile(tmp_path: Path) -> Path:
    doc = fu.profile_doc()
    doc.pop("time")
    doc["signals"] = {"speed": {"topic": "/speed", "field": "data", "unit": "rpm", "rated": fu.RATED_RPM},
                      "speed_ref": {"topic": "/speed_ref", "field": "data", "unit": "rpm", "rated": fu.RATED_RPM,
                                    "includes_excitation": True},
                      "fuel_command": {"topic": "/fuel", "field": "data", "unit": "pct"}}
    p = tmp_path / "f64.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


def _gt_profile(tmp_path: Path) -> Path:
    doc = fu.profile_doc()
    doc.pop("time")
    doc["signals"] = {"speed": {"topic": "/gt/signals", "field": "n_gp_pct"},
                      "speed_ref": {"topic": "/gt/signals", "field": "speed_ref_pct", "includes_excitation": True},
                      "fuel_command": {"topic": "/gt/signals", "field": "fuel_demand_pct"}}
    p = tmp_path / "gt.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


def _run_json(argv: list[str], capsys) -> dict:
    rc = valve_main(argv + ["--json", "--no-progress"])
    out = capsys.readouterr().out
    assert rc == 0, out
    return json.loads(out.strip().splitlines()[-1])


def test_valve_health_float64_topics_same_verdicts_as_gt_format(tmp_path, foreign_runs, capsys):
    recs, rows = foreign_runs
    f64, gt = {}, {}
    for name, r in recs.items():
        t = r.t[rows]
        f64[name] = write_float64_bag(tmp_path / f"{name}_f64", t, {"/speed": r.speed_rpm[rows],
                                      "/speed_ref": r.ref_rpm[rows], "/fuel": r.u[rows]}, jitter_s=0.03, seed=3)
        pct = 100.0 / fu.RATED_RPM
        gt[name] = write_gt_bag(tmp_path / f"{name}_gt", t, rows, {"n_gp_pct": r.speed_rpm[rows] * pct,
                                "speed_ref_pct": r.ref_rpm[rows] * pct, "fuel_demand_pct": r.u[rows]}, fu.DT,
                                "foreign-1")
    a = _run_json(["--profile", str(_float64_profile(tmp_path)), "--baseline", str(f64["healthy"]),
                   str(f64["healthy"]), str(f64["dirty"])], capsys)["results"]
    b = _run_json(["--profile", str(_gt_profile(tmp_path)), "--baseline", str(gt["healthy"]),
                   str(gt["healthy"]), str(gt["dirty"])], capsys)["results"]
    assert [r["verdict"] for r in a] == [r["verdict"] for r in b]
    np.testing.assert_allclose([(r["start"], r["end"]) for r in a], [(r["start"], r["end"]) for r in b], atol=0.05)
    np.testing.assert_allclose([r["max_abs_dpsi"] for r in a], [r["max_abs_dpsi"] for r in b], rtol=1e-6)
    # windows never span the gaps: 2500 + 2560 + 480 rows -> one 2500-window in each of the first two pieces
    by_src = {}
    for r in a:
        by_src.setdefault(Path(r["source"]).name, []).append(r["verdict"])
    assert by_src == {"healthy_f64": ["HEALTHY", "HEALTHY"], "dirty_f64": ["FAULT", "FAULT"]}
