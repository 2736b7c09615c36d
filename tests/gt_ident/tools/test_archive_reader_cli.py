"""gt-ssi on bags of gt_sim's archival scenario (three units, 240 days, hourly, shutdowns, split into
60-day files): the bags give exactly the archive's samples, the bearing model of U1 and U3 needs two
segments (each alone fails Theorem 1), and bad requests fail clearly."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gt_ident.archive_bag import EPOCH_S, write_archive_bag, write_fleet_bags
from gt_ident.tools.ssi import identify_unit, load_units, main
from gt_sim.archive import generate_fleet

ROOT = Path(__file__).resolve().parents[3]
PREFIXES = [ROOT / "ros2_ws" / "install" / "gt_interfaces", ROOT / ".venv"]
INPUTS = "n_gp_pct,vigv_cmd_deg,lube_oil_pressure_kpa"
OUTPUTS = "t_brg23_k,t_gpthrust_k"
ARGS = ["--inputs", INPUTS, "--outputs", OUTPUTS, "--order", "3", "--rows", "4", "--rtol", "0.025", "--no-progress"]
T0 = EPOCH_S


@pytest.fixture(scope="module")
def fleet_bags(tmp_path_factory):
    root = tmp_path_factory.mktemp("fleet")
    fleet = generate_fleet(days=240, seed=1)
    bags = write_fleet_bags(root, days=240, seed=1, prefixes=PREFIXES)
    assert [b.name for b in bags] == ["unit1", "unit2", "unit3"]
    return fleet, bags, root


def test_gt_ssi_identifies_from_two_segments_where_single_segments_fail(fleet_bags, tmp_path, capsys):
    fleet, bags, _ = fleet_bags
    assert all(len(list(b.glob("*.mcap"))) == 4 for b in bags)                # months in separate files
    rc = main([str(b) for b in bags] + ARGS + ["--report", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0, out
    for unit in ("U1", "U3"):
        d = json.loads((tmp_path / unit / "model.json").read_text())
        assert d["identified"] and len(d["segments"]) == 2, d["reason"]
        assert all(not s["identified"] and "not identifiable" in s["reason"] for s in d["single_segments"]), \
            json.dumps(d["single_segments"])
        assert d["concatenated_test"]["passes"] and d["concatenated_test"]["rank_u"] == 24
        assert all(not t["passes"] for t in d["segment_tests"])                 # Fig. 4.4: each alone fails
        th1 = d["theorem1_concatenated"]                                        # Theorem 1 as stated, l = 4
        assert th1["kind"] == "theorem1" and th1["window"] == 4 and len(d["theorem1_segments"]) == 2
        assert (tmp_path / unit / "ssi_theorem1.png").stat().st_size > 10_000
        assert (tmp_path / unit / "ssi_singular_values.png").stat().st_size > 10_000
        assert min(d["fit_pct"]) > 75.0
        assert max(abs(complex(*p)) for p in d["poles"]) < 1.0                  # stable
        assert d["validation"]["held_out"]
        for f in ("segment_timeline.png", "ssi_rank_tests.png", "ssi_predictions.png", "ssi_magnitudes.png"):
            assert (tmp_path / unit / f).stat().st_size > 10_000
        assert {s["bag"] for s in d["segments"]} == {str(bags[int(unit[1]) - 1])}
    d2 = json.loads((tmp_path / "U2" / "model.json").read_text())
    assert d2["identified"] and len(d2["segments"]) == 1 and d2["single_segments"][0]["identified"]
    assert "segment 1 alone" in out and "fails: data not identifiable" in out
    assert "Theorem 1 as stated (l = 4 block rows" in out and "algorithm's window (2l = 8 block rows)" in out


def test_bags_carry_the_archive_exactly(fleet_bags):
    fleet, bags, _ = fleet_bags
    from gt_ident.tools.ssi import _parse_signals

    recs = load_units(bags, _parse_signals(INPUTS, "/gt/signals"), _parse_signals(OUTPUTS, "/gt/signals"))
    assert sorted(recs) == ["U1", "U2", "U3"]
    for a in fleet:
        r = recs[f"U{a.unit + 1}"]
        np.testing.assert_array_equal(r.u, a.inputs())
        np.testing.assert_array_equal(r.y, a.outputs())
        np.testing.assert_allclose(r.t - T0, a.t, atol=1e-6)
        assert len(r.pieces) == len(a.segments()) and r.dt == 3600.0
        assert [p.length for p in r.pieces] == [s.stop - s.start for s in a.segments()]
    # the CLI's result is the core pipeline on the archive arrays
    res = identify_unit(recs["U1"], order=3, rows=4, rtol=0.025)
    a = fleet[0]
    from gt_ident.subspace.search import search_segments

    ref = search_segments(a.inputs() - a.inputs().mean(0), a.outputs() - a.outputs().mean(0), order=3, rows=4,
                          index=a.k, rtol=0.025)
    assert [(s.start, s.length) for s in res.search.segments] == [(s.start, s.length) for s in ref.segments]


def test_nan_rows_split_segments_and_bad_requests_fail_clearly(fleet_bags, tmp_path, capsys):
    fleet, bags, root = fleet_bags
    nan_bag = write_archive_bag(tmp_path / "nan", fleet[0], nan_rows=(100, 2500), prefixes=PREFIXES)
    from gt_ident.tools.ssi import _parse_signals

    rec = load_units([nan_bag], _parse_signals(INPUTS, "/gt/signals"), _parse_signals(OUTPUTS, "/gt/signals"))["U1"]
    assert rec.u.shape[0] == len(fleet[0]) - 2 and np.isfinite(rec.y).all()
    assert len(rec.pieces) == len(fleet[0].segments()) + 2
    assert main([str(bags[0])] + ARGS[:1] + ["n_gp_pct,nope"] + ARGS[2:]) == 2
    assert "no numeric field 'nope'" in capsys.readouterr().err
    assert main([str(bags[0])] + ARGS + ["--unit", "U9"]) == 2
    assert main([str(tmp_path / "missing")] + ARGS) == 2
    bad_rtol = ARGS[:-2] + ["1.5", "--no-progress"]
    assert main([str(bags[0])] + bad_rtol) == 2
    # a strict tolerance: no set of segments is informative enough -> status 3, reason printed
    strict = ARGS[:-2] + ["0.2", "--no-progress"]
    assert main([str(bags[0])] + strict + ["--report", str(tmp_path / "r")]) == 3
    out = capsys.readouterr().out
    assert "not identifiable: rank(U_8)" in out
    d = json.loads((tmp_path / "r" / "U1" / "model.json").read_text())
    assert not d["identified"] and "A" not in d
