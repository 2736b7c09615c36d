"""gt-fleet ssi reduce with the segment search (sections 4.4, 4.6): on an archive of informative files
(white inputs) and steady files (the historian repeats constant inputs while an unmeasured disturbance
moves the outputs), the pooled model uses only the informative pieces, says why the others were dropped,
matches the true system (Markov parameters and DC gains computed here from its matrices) and is better
than the model that merges every piece."""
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
from gt_ident.subspace.segments import identify_batches, split_record

COLS = SsiColumns(inputs=("u1", "u2"), outputs=("y1", "y2"), index="k", period_s=1.0)
A = np.array([[0.85, 0.25, 0.0], [-0.25, 0.85, 0.0], [0.0, 0.0, 0.6]])
B = np.array([[1.0, 0.0], [0.5, 1.0], [0.0, 0.8]])
C = np.array([[1.0, 0.0, 0.5], [0.0, 0.7, 1.0]])
D = np.zeros((2, 2))
U0 = np.array([5.0, 2.0])           # the operating point the steady files hold


def _simulate(u: np.ndarray, x0: np.ndarray) -> np.ndarray:
    x, y = x0.copy(), np.empty((u.shape[0], 2))
    for t in range(u.shape[0]):
        y[t] = C @ x + D @ u[t]
        x = A @ x + B @ u[t]
    return y


def _steady_state(u: np.ndarray) -> np.ndarray:
    return np.linalg.solve(np.eye(3) - A, B @ u)


def _write(path, u, y, k0=0):
    k = np.arange(u.shape[0], dtype=np.int64) + k0
    pq.write_table(pa.table({"k": k, "u1": u[:, 0], "u2": u[:, 1], "y1": y[:, 0], "y2": y[:, 1]}), path)


def _informative(rng, n=1500):
    u = U0 + rng.uniform(-1.0, 1.0, (n, 2))
    return u, _simulate(u, _steady_state(U0)) + 0.02 * rng.standard_normal((n, 2))


def _steady(rng, n=3000):
    u = np.tile(U0, (n, 1))
    t = np.arange(n)
    dist = np.column_stack([1.5 * np.sin(2 * np.pi * t / 240.0 + rng.uniform(0, 6)),
                            1.0 * np.sin(2 * np.pi * t / 170.0 + rng.uniform(0, 6))])
    dist += 0.05 * np.cumsum(rng.standard_normal((n, 2)), axis=0)
    return u, _simulate(u, _steady_state(U0)) + dist + 0.02 * rng.standard_normal((n, 2))


@pytest.fixture(scope="module")
def archive(tmp_path_factory):
    """unit-a: 2 informative + 2 steady files, unit-b: 1 informative + 2 steady; one shared model."""
    root = tmp_path_factory.mktemp("ssi-search")
    rng = np.random.default_rng(7)
    kinds = {"unit-a": ["inf", "steady", "inf", "steady"], "unit-b": ["steady", "inf", "steady"]}
    informative, units = set(), []
    for unit, ks in kinds.items():
        (root / unit).mkdir()
        for j, kind in enumerate(ks):
            name = f"{j:02d}-{kind}.parquet"
            _write(root / unit / name, *(_informative(rng) if kind == "inf" else _steady(rng)), k0=10_000 * j)
            if kind == "inf":
                informative.add(name if unit == "unit-a" else f"b-{name}")
        units.append({"unit": unit, "profile": "unused.yaml", "baseline": "unused.parquet", "archive": [f"{unit}/"]})
    for f in (root / "unit-b").glob("*.parquet"):
        f.rename(f.with_name("b-" + f.name))
    (root / "fleet.yaml").write_text(yaml.safe_dump({"units": units}))
    return root, informative


def _markov(a, b, c, d, count=12):
    return np.stack([np.asarray(d)] + [c @ np.linalg.matrix_power(a, k) @ b for k in range(count - 1)])


def _dc(a, b, c, d):
    return np.asarray(d) + c @ np.linalg.solve(np.eye(a.shape[0]) - a, b)


def _errors(a, b, c, d) -> tuple[float, float]:
    m, m_true = _markov(a, b, c, d), _markov(A, B, C, D)
    dc, dc_true = _dc(a, b, c, d), _dc(A, B, C, D)
    return (float(np.abs(m - m_true).max() / np.abs(m_true).max()),
            float(np.abs(dc - dc_true).max() / np.abs(dc_true).max()))


def test_pooled_model_uses_only_informative_pieces_and_matches_the_truth(archive, tmp_path):
    root, informative = archive
    spec = load_fleet(root / "fleet.yaml")
    fig = ssi_job(spec, tmp_path, run_serial, COLS, SsiSettings(order=3, rows=4), pooled=True)
    assert fig["identified"] == 1 and fig["failed_files"] == 0
    got = json.loads((tmp_path / "ssi-pooled.json").read_text())
    used = {c["file"] for c in got["candidates"] if c["used"]}
    assert used == informative                          # all three informative files, no steady one
    for c in got["candidates"]:
        if not c["used"]:
            assert "steady" in c["file"] and c["rank_u"] <= 1 and c["reason"]
    markov_err, dc_err = _errors(*(np.array(got[k]) for k in "ABCD"))
    assert markov_err < 0.01 and dc_err < 0.01, (markov_err, dc_err)

    # the old reduce: every piece of >= 2*rows samples merged, with the same means
    files = sorted(f for e in spec.units for f in e.archive)
    tabs = [pq.read_table(f) for f in files]
    x = [np.column_stack([t[n].to_numpy() for n in COLS.inputs + COLS.outputs]) for t in tabs]
    means = np.concatenate(x).mean(axis=0)
    inf = np.concatenate([z for f, z in zip(files, x) if f.name in informative])
    np.testing.assert_allclose(got["means"], inf.mean(axis=0), rtol=1e-10)        # the means of the pieces used
    batches = [split_record(z[:, :2] - means[:2], z[:, 2:] - means[2:], t["k"].to_numpy(), min_length=8)
               for t, z in zip(tabs, x)]
    every = identify_batches(batches, order=3, rows=4, dt=1.0)
    m_all, dc_all = _errors(every.sys.A, every.sys.B, every.sys.C, every.sys.D)
    assert m_all > 3 * markov_err and m_all > 0.05, (m_all, markov_err)
    assert dc_all > dc_err
    assert (tmp_path / "ssi-pooled-segments.png").stat().st_size > 10_000     # the search's figure


def test_minimal_search_stops_once_the_tests_pass_and_reports_why(archive, tmp_path):
    root, informative = archive
    fig = ssi_job(load_fleet(root / "fleet.yaml"), tmp_path, run_serial, COLS,
                  SsiSettings(order=3, rows=4, keep_exciting=False), pooled=True)
    got = json.loads((tmp_path / "ssi-pooled.json").read_text())
    used = [c for c in got["candidates"] if c["used"]]
    assert fig["identified"] == 1 and len(used) == 1 and used[0]["file"] in informative
    assert sum("not needed" in c["reason"] for c in got["candidates"]) == len(got["candidates"]) - 1
    assert _errors(*(np.array(got[k]) for k in "ABCD"))[0] < 0.05


def test_only_steady_files_are_not_identifiable_with_the_reason(archive, tmp_path):
    root, _ = archive
    doc = {"units": [{"unit": "unit-a", "profile": "p.yaml", "baseline": "b.parquet",
                      "archive": ["unit-a/*steady.parquet", "unit-b/*steady.parquet"]}]}
    (root / "steady.yaml").write_text(yaml.safe_dump(doc))
    fig = ssi_job(load_fleet(root / "steady.yaml"), tmp_path, run_serial, COLS, SsiSettings(order=3, rows=4))
    assert fig["identified"] == 0
    why = fig["not_identified"]["unit-a"]
    assert "segment search" in why and "(4.41)" in why
    got = json.loads((tmp_path / "ssi-unit-a.json").read_text())
    assert len(got["candidates"]) == 4 and "A" not in got


@pytest.mark.parametrize("bad", [dict(order=0), dict(rows=1, order=3), dict(rtol=float("nan")), dict(rtol=1.0),
                                 dict(min_length=-5), dict(method="pca")])
def test_bad_settings_are_refused(bad):
    with pytest.raises(ValueError):
        SsiSettings(**bad)
