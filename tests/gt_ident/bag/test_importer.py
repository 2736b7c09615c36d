"""Historian data in: CSV / Parquet through the profile, every data problem found and reported
(never interpolated), bad files get clear errors, gt-import writes a bag that reads back the same."""
from __future__ import annotations

import numpy as np
import pytest
import yaml

import foreign_unit as fu

from gt_ident.tools.import_table import main as import_main
from gt_ident.bag.join import join_by_time
from gt_ident.data import DataError, hammerstein_windows, load_data
from gt_unit.profile import load_profile, parse_profile


@pytest.fixture(scope="module")
def rec():
    return fu.simulate(1200, seed=5)


@pytest.fixture()
def prof():
    return parse_profile(fu.profile_doc(), "foreign.yaml")


def _csv(tmp_path, rec, name="d.csv", rows=None):
    return fu.write_csv(tmp_path / name, rec, rows)


def _issues(data, kind):
    return [i for i in data.issues if i.kind == kind]


def test_csv_read_and_converted(tmp_path, rec, prof):
    d = load_data(_csv(tmp_path, rec), prof)
    assert len(d) == 1200 and d.segments == ((0, 1200),) and not d.issues
    np.testing.assert_allclose(d.values["speed"], rec.speed_rpm / fu.RATED_RPM * 100.0, rtol=1e-8)   # rpm -> %
    np.testing.assert_allclose(d.t, rec.t, atol=1e-3)
    w = hammerstein_windows(d, prof, 500, 250)
    assert [x.window.start for x in w] == [0, 250, 500]            # 3 windows fit in 1200 rows with hop 250
    # speed_ref includes the excitation and no r_e is logged: r_e = ref - median(ref), error exact
    win = w[0].window
    np.testing.assert_allclose(win["speed_ref"] - win["n_gp"], (rec.ref_rpm - rec.speed_rpm)[:500] * 100 / fu.RATED_RPM,
                               atol=1e-6)
    np.testing.assert_allclose(win["r_e"], rec.r_e[:500] - np.median(rec.r_e[:500]), atol=1e-5)


def test_parquet_same_as_csv(tmp_path, rec, prof):
    import pyarrow as pa
    import pyarrow.parquet as pq

    p = tmp_path / "d.parquet"
    pq.write_table(pa.table({"t": rec.t, "N": rec.speed_rpm, "N_ref": rec.ref_rpm, "u": rec.u}), p)
    a, b = load_data(p, prof), load_data(_csv(tmp_path, rec), prof)
    for r in a.values:
        np.testing.assert_allclose(a.values[r], b.values[r], rtol=1e-8)
    assert a.segments == b.segments


@pytest.mark.parametrize("suffix", ["", "Z", "+00:00"])
def test_csv_iso_time_column(tmp_path, rec, suffix):
    doc = fu.profile_doc()
    doc["time"] = {"column": "t", "unit": "datetime"}
    iso = np.datetime_as_string((rec.t * 1e3).astype("int64").astype("datetime64[ms]"), unit="ms")
    p = tmp_path / "iso.csv"
    p.write_text("t,N,N_ref,u\n" + "".join(f"{iso[i]}{suffix},{rec.speed_rpm[i]},{rec.ref_rpm[i]},{rec.u[i]}\n"
                                          for i in range(len(iso))))
    d = load_data(p, parse_profile(doc))
    np.testing.assert_allclose(d.t, rec.t, atol=1e-6)
    assert d.segments == ((0, len(iso)),)


def test_parquet_timestamp_column(tmp_path, rec):
    import pyarrow as pa
    import pyarrow.parquet as pq

    doc = fu.profile_doc()
    doc["time"] = {"column": "stamp", "unit": "datetime"}
    prof = parse_profile(doc)
    stamps = (rec.t * 1e9).astype("int64").astype("datetime64[ns]")
    p = tmp_path / "ts.parquet"
    pq.write_table(pa.table({"stamp": pa.array(stamps), "N": rec.speed_rpm, "N_ref": rec.ref_rpm, "u": rec.u}), p)
    d = load_data(p, prof)
    np.testing.assert_allclose(d.t, rec.t, atol=1e-6)
    assert d.segments == ((0, 1200),)


def test_gaps_duplicates_non_monotone_nan_out_of_range_found_never_interpolated(tmp_path, rec, prof):
    rows = np.r_[0:300, 330:600, 599, 600:800, 790:795, 800:1200]     # gap 300..329, dup of 599, back step at 790
    p = _csv(tmp_path, rec, rows=rows)
    lines = p.read_text().splitlines()
    hdr, body = lines[0], lines[1:]
    body[100] = body[100].split(",")[0] + ",,,"               # empty cells -> NaN
    parts = body[700].split(",")
    parts[3] = "120.0"                                        # u outside [0, 100]
    body[700] = ",".join(parts)
    p.write_text("\n".join([hdr] + body) + "\n")
    d = load_data(p, prof)
    kinds = {i.kind: i for i in d.issues}
    assert kinds["gap"].count == 2 and "35 missing" in kinds["gap"].detail      # 300..329 and 795..799
    assert kinds["duplicate"].count == 1
    assert kinds["non_monotone"].count == 1
    assert {i.role for i in _issues(d, "non_finite")} == {"speed", "speed_ref", "fuel_command"}
    assert kinds["out_of_range"].role == "fuel_command" and kinds["out_of_range"].count == 1
    # segments: never across a problem; every kept row is a file row with its own values (nothing interpolated)
    for a, b in d.segments:
        step = np.diff(d.t[a:b])
        np.testing.assert_allclose(step, fu.DT, atol=1e-3)
        assert np.all(np.isfinite(d.values["speed"][a:b]))
    assert not any(a <= 100 < b for a, b in d.segments)
    assert d.longest_segment < 1200
    t_rows = set(np.round(rec.t[rows], 3))
    assert set(np.round(d.t, 3)) <= t_rows


def _replace_cell(text: str, row: int, col: int, value: str) -> str:
    lines = text.splitlines()
    parts = lines[row].split(",")
    parts[col] = value
    lines[row] = ",".join(parts)
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("edit, words", [
    (lambda s: s.replace("t,N,N_ref,u", "time,N,N_ref,u"), "no time column 't'"),
    (lambda s: s.replace("t,N,N_ref,u", "t,N,N_ref,fuel"), "no column for fuel_command 'u'"),
    (lambda s: s.replace("t,N,N_ref,u", "t,N [fraction],N_ref,u"), "is in 'fraction' by its header"),
    (lambda s: _replace_cell(s, 5, 1, "fast"), "not numeric"),
    (lambda s: "", "cannot read"),
    (lambda s: "\x00\x01\x02garbage\xff" * 100, "cannot read"),
])
def test_bad_data_files(tmp_path, rec, prof, edit, words):
    p = _csv(tmp_path, rec)
    p.write_text(edit(p.read_text()), errors="surrogateescape")
    with pytest.raises(DataError, match=words):
        load_data(p, prof)


def test_wrong_units_and_wrong_period(tmp_path, rec):
    doc = fu.profile_doc()
    doc["signals"]["speed"] = {"column": "N", "unit": "pct"}          # the file is in rpm
    p = _csv(tmp_path, rec)
    with pytest.raises(DataError, match="not a plausible speed.*wrong unit"):
        load_data(p, parse_profile(doc))
    doc = fu.profile_doc()
    doc["time"]["unit"] = "ms"                                        # seconds read as ms: 1000x too fast
    with pytest.raises(DataError, match="sampled every 0.0002 s"):
        load_data(p, parse_profile(doc))
    doc = fu.profile_doc()
    doc.pop("time")
    doc["sample_period_s"] = 0.1                                      # rows taken at the wrong fixed period
    d = load_data(p, parse_profile(doc))                              # (no time column: nothing to contradict)
    np.testing.assert_allclose(np.diff(d.t), 0.1)


def test_parquet_row_bomb_refused_before_reading(tmp_path, prof, monkeypatch):
    import pyarrow as pa
    import pyarrow.parquet as pq

    from gt_ident.bag import importer

    p = tmp_path / "many.parquet"
    n = 20_000
    pq.write_table(pa.table({"t": np.arange(n) * 0.2, "N": np.zeros(n), "N_ref": np.zeros(n), "u": np.zeros(n)}), p)
    monkeypatch.setattr(importer, "MAX_ROWS", n - 1)
    with pytest.raises(DataError, match="rows is more than"):
        load_data(p, prof)


def test_truncated_parquet_and_missing_file(tmp_path, rec, prof):
    import pyarrow as pa
    import pyarrow.parquet as pq

    p = tmp_path / "d.parquet"
    pq.write_table(pa.table({"t": rec.t, "N": rec.speed_rpm, "N_ref": rec.ref_rpm, "u": rec.u}), p)
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])
    with pytest.raises(DataError, match="cannot read as Parquet"):
        load_data(p, prof)
    with pytest.raises(DataError, match="no such file"):
        load_data(tmp_path / "nope.csv", prof)


def test_join_by_time_against_brute_force():
    rng = np.random.default_rng(0)
    rows = np.arange(200) * 0.1
    other = np.delete(rows, [5, 6, 50]) + rng.uniform(-0.04, 0.04, 197)
    other = np.r_[other, 7.52]                        # a stray sample between rows 75 and 76
    tol = 0.05
    pos = join_by_time(rows, other, tol)
    for i, t in enumerate(rows):
        d = np.abs(other - t)
        j = int(np.argmin(d))
        # brute force: nearest other sample within tol, which itself has no nearer row
        expect = j if d[j] <= tol and np.argmin(np.abs(rows - other[j])) == i else -1
        assert pos[i] == expect, i
    assert pos[5] == -1 and pos[6] == -1 and pos[50] == -1


def test_gt_import_round_trip(tmp_path, rec, capsys):
    rows = np.r_[0:500, 520:1200]
    csv = _csv(tmp_path, rec, rows=rows)
    prof_path = fu.write_profile(tmp_path / "foreign.yaml")
    out, prof_out = tmp_path / "bag", tmp_path / "bag_profile.yaml"
    assert import_main(["--profile", str(prof_path), str(csv), str(out), "--profile-out", str(prof_out)]) == 0
    assert "wrote 1180 of 1180 rows" in capsys.readouterr().out
    bag_prof = load_profile(prof_out)
    assert bag_prof.signal("speed").topic == "/gt/signals" and bag_prof.signal("speed").field == "n_gp_pct"
    a, b = load_data(out, bag_prof), load_data(csv, load_profile(prof_path))
    assert a.segments == b.segments == ((0, 500), (500, 1180))        # the gap is a sample_index jump
    assert a.index[500] - a.index[499] == 21
    for r in ("speed", "speed_ref", "fuel_command"):
        np.testing.assert_allclose(a.values[r], b.values[r], rtol=1e-12)
    # an independent reader (rosbags, from the schema in the bag) sees TurbineSignals in gt's units
    from rosbags.highlevel import AnyReader

    with AnyReader([out]) as rd:
        conns = [c for c in rd.connections if c.topic == "/gt/signals"]
        assert conns and conns[0].msgtype == "gt_interfaces/msg/TurbineSignals"
        msgs = [rd.deserialize(raw, c.msgtype) for c, _, raw in rd.messages(connections=conns)]
    assert len(msgs) == 1180 and msgs[0].header.frame_id == "foreign-1"
    np.testing.assert_allclose([m.n_gp_pct for m in msgs[:5]], rec.speed_rpm[:5] * 100.0 / fu.RATED_RPM, rtol=1e-8)
    assert np.isnan(msgs[0].t5_k)                           # not logged by the unit: NaN, not a made-up 0
    # a second import into the same folder is refused, nothing overwritten
    assert import_main(["--profile", str(prof_path), str(csv), str(out)]) == 2
    assert "exists and is not empty" in capsys.readouterr().err


def test_gt_import_bad_inputs(tmp_path, rec, capsys):
    csv = _csv(tmp_path, rec)
    bad = fu.profile_doc()
    bad["valve_map"]["w"][3] = 0.01
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(bad))
    assert import_main(["--profile", str(p), str(csv), str(tmp_path / "o1")]) == 2
    assert "valve_map.w" in capsys.readouterr().err
    good = fu.write_profile(tmp_path / "good.yaml")
    assert import_main(["--profile", str(good), str(tmp_path / "missing.csv"), str(tmp_path / "o2")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert not (tmp_path / "o1").exists() and not (tmp_path / "o2").exists()


def test_foreign_imported_bag_gives_the_csv_verdicts(tmp_path, capsys):
    """Converted by gt-import, the foreign unit's data give the same verdicts and ΔΨ as the CSV offline."""
    import json

    from gt_ident.tools.valve_health import main as valve_main

    hb, hp = fu.imported_bag(tmp_path, 5000, seed=31)
    db, _ = fu.imported_bag(tmp_path, 5000, seed=32, kappa=0.04)
    capsys.readouterr()
    runs = []
    for prof, base, data in ((hp, hb, db), (tmp_path / "foreign.yaml", tmp_path / "foreign_31.csv",
                                              tmp_path / "foreign_32.csv")):
        assert valve_main(["--profile", str(prof), "--baseline", str(base), str(data), "--json", "--no-progress"]) == 0
        runs.append(json.loads(capsys.readouterr().out.strip().splitlines()[-1])["results"])
    assert [r["verdict"] for r in runs[0]] == [r["verdict"] for r in runs[1]] == ["FAULT", "FAULT"]
    np.testing.assert_allclose([r["max_abs_dpsi"] for r in runs[0]], [r["max_abs_dpsi"] for r in runs[1]], rtol=1e-6)


def test_hostile_bag_inputs_are_data_errors(tmp_path):
    """Not a bag, an empty folder, a garbage .mcap, a bag without the profile's topics: DataError, no crash."""
    bag_prof = parse_profile({**{k: v for k, v in fu.profile_doc().items() if k not in ("time", "signals")},
                              "signals": {"speed": {"topic": "/gt/signals", "field": "n_gp_pct"},
                                          "speed_ref": {"topic": "/gt/signals", "field": "speed_ref_pct",
                                                        "includes_excitation": True},
                                          "fuel_command": {"topic": "/gt/signals", "field": "fuel_demand_pct"}}})
    (tmp_path / "empty").mkdir()
    garbage = tmp_path / "g.mcap"
    garbage.write_bytes(b"\x89MCAP0\r\n" + np.random.default_rng(0).bytes(5000))
    for path in (tmp_path / "empty", garbage, tmp_path / "none"):
        with pytest.raises(DataError):
            load_data(path, bag_prof)
    with pytest.raises(DataError, match="describes bags|topic fields, not columns"):
        load_data(_csv(tmp_path, fu.simulate(300, 1)), bag_prof)
