"""gt-fleet ssi (chapter 4 map/reduce over archive files): equal to the in-process identify_batches on the
same segments, pooled and per unit, bad files reported, unidentifiable data refused."""
from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml

from gt_ident.fleet.engine import run_serial
from gt_ident.fleet.spec import load_fleet
from gt_ident.fleet.ssi import SsiColumns, ssi_job
from gt_ident.fleet.synthetic import write_synthetic_fleet
from gt_ident.subspace.segments import identify_batches, split_record

COLS = SsiColumns()


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    """Two units with the same bearing parameters (one model), 120 days of hourly archive each."""
    return write_synthetic_fleet(tmp_path_factory.mktemp("ssi"), units=2, contaminated=0, months=1,
                                 steady_samples=256, experiment_samples=1024, archive_days=120,
                                 bearing_units=[0, 0])


def _reference(files, rows=4, order=3):
    """identify_batches in one process: same means, same segments, one batch per file."""
    tables = [pq.read_table(f) for f in files]
    names = COLS.inputs + COLS.outputs
    xs = [np.column_stack([t[n].to_numpy() for n in names]) for t in tables]
    allx = np.concatenate(xs)
    means = allx[np.all(np.isfinite(allx), axis=1)].mean(axis=0)
    batches = []
    for t, x in zip(tables, xs):
        z = x - means
        batches.append(split_record(z[:, :3], z[:, 3:], t["k"].to_numpy(), min_length=2 * rows))
    return identify_batches([b for b in batches if b], order=order, rows=rows, dt=COLS.period_s)


@pytest.mark.parametrize("pooled", [False, True])
def test_map_reduce_equals_identify_batches(fleet, tmp_path, pooled):
    spec = load_fleet(fleet.fleet_file)
    fig = ssi_job(spec, tmp_path, run_serial, COLS, order=3, rows=4, pooled=pooled)
    groups = {"pooled": [f for e in spec.units for f in e.ssi_archive]} if pooled else \
        {e.unit: list(e.ssi_archive) for e in spec.units}
    assert fig["identified"] == len(groups) and fig["failed_files"] == 0
    for g, files in groups.items():
        ref = _reference(files)
        got = json.loads((tmp_path / f"ssi-{g}.json").read_text())
        assert got["order"] == ref.order == 3
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(np.array(got["A"]))),
                                   np.sort_complex(np.linalg.eigvals(ref.sys.A)), rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(got["fit_pct"], ref.fit, rtol=1e-8)
        assert got["segments"] == len(ref.segments)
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
    fig = ssi_job(load_fleet(f), tmp_path / "out", run_serial, COLS, order=3, rows=4)
    assert fig["failed_files"] == 1
    assert fig["identified"] == 1 and "unit-b" in fig["not_identified"]
    got = json.loads((tmp_path / "out" / "ssi-unit-a.json").read_text())
    assert any("zz-broken.parquet" in m for m in got["failed_files"])
    (root / "data/unit-a/ssi/zz-broken.parquet").unlink()
