"""gt-fleet ssi (chapter 4 map/reduce over archive files): equal to the same segment search and
identification in one process (search_segments + identify_batches on the pieces it chose), pooled and per
unit, bad files reported, unidentifiable data refused. The search against the truth is
test_fleet_ssi_search.py."""
from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml

from gt_ident.fleet.engine import run_serial
from gt_ident.fleet.spec import load_fleet
from gt_ident.fleet.ssi import SsiColumns, SsiSettings, ssi_job
from gt_ident.fleet.synthetic import write_synthetic_fleet
from gt_ident.subspace import Segment
from gt_ident.subspace.search import search_segments
from gt_ident.subspace.segments import identify_batches

COLS = SsiColumns()


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    """Two units with the same bearing parameters (one model), 120 days of hourly archive each."""
    return write_synthetic_fleet(tmp_path_factory.mktemp("ssi"), units=2, contaminated=0, months=1,
                                 steady_samples=256, experiment_samples=1024, archive_days=120,
                                 bearing_units=[0, 0])


def _reference(files, rows=4, order=3, rtol=1e-3):
    """In one process: same means, the files end to end with a gap between them, the same search, then
    identify_batches on the pieces it chose (one batch each, exact R factors, file order), de-meaned by
    their own means."""
    tables = [pq.read_table(f) for f in files]
    names = COLS.inputs + COLS.outputs
    xs = [np.column_stack([t[n].to_numpy() for n in names]) for t in tables]
    allx = np.concatenate(xs)
    means = allx[np.all(np.isfinite(allx), axis=1)].mean(axis=0)
    z = allx - means
    idx = np.concatenate([t["k"].to_numpy() + 10**7 * j for j, t in enumerate(tables)])
    found = search_segments(z[:, :3], z[:, 3:], order=order, rows=rows, index=idx, rtol=rtol, keep_exciting=True)
    segs = sorted(found.segments, key=lambda s: s.start)
    m = np.concatenate([np.hstack([s.u, s.y]) for s in segs]).mean(axis=0)     # the means of the pieces used
    segs = [Segment(s.start, s.u - m[:3], s.y - m[3:]) for s in segs]
    return found, identify_batches([[s] for s in segs], order=order, rows=rows, dt=COLS.period_s, rtol=rtol,
                                   exact=True), means + m


@pytest.mark.parametrize("pooled", [False, True])
def test_map_reduce_equals_the_search_in_one_process(fleet, tmp_path, pooled):
    spec = load_fleet(fleet.fleet_file)
    fig = ssi_job(spec, tmp_path, run_serial, COLS, SsiSettings(order=3, rows=4), pooled=pooled)
    groups = {"pooled": [f for e in spec.units for f in e.ssi_archive]} if pooled else \
        {e.unit: list(e.ssi_archive) for e in spec.units}
    assert fig["identified"] == len(groups) and fig["failed_files"] == 0
    for g, files in groups.items():
        found, ref, means = _reference(files)
        got = json.loads((tmp_path / f"ssi-{g}.json").read_text())
        np.testing.assert_allclose(got["means"], means, rtol=1e-10)
        assert got["order"] == ref.order == 3
        assert [c["used"] for c in got["candidates"]] == [c.used for c in found.candidates]
        assert [c["reason"] for c in got["candidates"]] == [c.reason for c in found.candidates]
        assert 0 < got["segments"] == len(found.segments) < len(got["candidates"])   # short pieces dropped
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(np.array(got["A"]))),
                                   np.sort_complex(np.linalg.eigvals(ref.sys.A)), rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(got["fit_pct"], ref.fit, rtol=1e-8)
        assert min(got["fit_pct"]) > 50.0            # the bearing model explains the archive


def test_bad_file_is_reported_and_constant_data_not_identifiable(fleet, tmp_path):
    root = fleet.fleet_file.parent
    doc = yaml.safe_load(fleet.fleet_file.read_text())
    (root / "data/unit-a/ssi/zz-broken.parquet").write_bytes(b"not parquet at all")
    flat = tmp_path / "flat"
    flat.mkdir()
    t = pq.read_table(next((root / "data/unit-b/ssi").glob("*.parquet")))
    const = {c: (t[c] if c in ("k", "t") else pa.array(np.full(t.num_rows, 1.0))) for c in t.column_names}
    pq.write_table(pa.table(const), flat / "flat.parquet")
    doc["units"][1]["ssi_archive"] = [str(flat)]
    f = root / "ssi_bad.yaml"
    f.write_text(yaml.safe_dump(doc))
    fig = ssi_job(load_fleet(f), tmp_path / "out", run_serial, COLS, SsiSettings(order=3, rows=4))
    assert fig["failed_files"] == 1
    assert fig["identified"] == 1 and "unit-b" in fig["not_identified"]
    got = json.loads((tmp_path / "out" / "ssi-unit-a.json").read_text())
    assert any("zz-broken.parquet" in m for m in got["failed_files"])
    (root / "data/unit-a/ssi/zz-broken.parquet").unlink()
