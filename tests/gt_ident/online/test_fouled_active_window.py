"""A recorded window of a fouled valve with the outer loop ACTIVE, from a run of the whole graph in lockstep
(gt_sim at 70 % load, the valve fault of (3.38) on at scale 1 from sample 31062; this window is samples
37816..41911, all after the onset), with the outer-loop controllers ident had and its baseline
(data/fouled_active_window.*). The LM of (3.35)-(3.36) needs more than 25 iterations on it to converge by
(3.37); the default cap lets it, and the window is a FAULT where gt_sim's deposit is."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from gt_ident.hammerstein import HammersteinConfig, OuterFuelPath, ValveBaseline, hammerstein_config, known_loop
from gt_ident.online import pipeline
from gt_ident.windows import Window
from gt_sim import valve
from gt_unit.topics import resolve_profile

DATA = Path(__file__).parent / "data" / "fouled_active_window"
START = 37816


@pytest.fixture(scope="module")
def recorded():
    z = np.load(DATA.with_suffix(".npz"))
    key = f"w{START}"
    window = Window(start=START, columns=tuple(str(c) for c in z[f"{key}_columns"]), data=z[f"{key}_data"])
    names = [f.name for f in dataclasses.fields(OuterFuelPath)]
    paths, i = [], 0
    while f"{key}_path{i}_a" in z.files:
        kw = {n: z[f"{key}_path{i}_{n}"] for n in names}
        kw = {n: (v if v.ndim else v.item()) for n, v in kw.items()}
        paths.append(OuterFuelPath(**kw))
        i += 1
    base = ValveBaseline.load(DATA.with_suffix(".baseline.json"))
    return window, tuple(paths), base


def _refit(recorded, cfg: HammersteinConfig):
    window, paths, base = recorded
    prof = resolve_profile("gt_sim")
    return pipeline.refit(window, prof.sample_period_s, known_loop(prof), cfg, base,
                          prof.identification.validate_fraction, outer=paths)


def test_the_recorded_fixture_is_what_it_says(recorded):
    window, paths, base = recorded
    assert window.data.shape == (4096, len(window.columns)) and np.all(np.isfinite(window.data))
    assert np.all(window["outer_mode"] == 1.0)                     # ACTIVE at every sample
    assert len(paths) == 3 and paths[-1].sample_index < START
    assert json.loads(DATA.with_suffix(".baseline.json").read_text())["outer_loop"] == base.outer_loop != ""


def test_a_fouled_valve_needing_more_than_25_lm_iterations_is_a_fault_at_the_deposit(recorded):
    prof = resolve_profile("gt_sim")
    cfg = hammerstein_config(prof)
    res = _refit(recorded, cfg)
    assert res.status == "converged" and 25 < res.iterations < cfg.max_iter, (res.status, res.iterations)
    assert res.verdict == pipeline.Verdict.FAULT, res.reason
    # where gt_sim's deposit (kappa = [0.02, 0.03], c = [55, 60] % span, (3.38)) takes flow area away, by its
    # own Delta_f: the judged cell that crossed tau loses at least half of the largest loss over the window's range
    hit = np.abs(res.health.delta_psi) >= res.health.tau
    judged = np.ones(hit.size, bool) if res.health.judged is None else np.asarray(res.health.judged, bool)
    u_hit = np.asarray(res.health.u)[hit & judged]
    assert u_hit.size and np.all((u_hit > 50.0) & (u_hit < 62.0)), u_hit
    loss = valve.delta_f(u_hit, valve.Contamination(scale=1.0))
    assert np.all(loss >= 0.5 * np.max(valve.delta_f(np.linspace(50.0, 62.0, 121), valve.Contamination()))), loss
    # the cap that was the default before refuses the same window: what a capped LM leaves is not a model
    capped = _refit(recorded, dataclasses.replace(cfg, max_iter=25))
    assert capped.verdict == pipeline.Verdict.INVALID and "reached the cap of 25" in capped.reason, capped.reason
