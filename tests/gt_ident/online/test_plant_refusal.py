"""A plant the COBRA window could not identify never reaches the controller (`pipeline.plant_refusal`).

Found in the 24 h soak: after the 5.4 experiment's first window, ident published G_0.6 fits of ~0 % for later
windows, gt_control adopted one at the next FALLBACK, and its fuel command sat at its +-5 % limits for about
3000 of every 4096 samples for six simulated hours. Here a real gt_sim 5.4 experiment window is identified and
passes; the same window with its outputs taken from an independent run (no relation to the excitation) is
refused with the reason."""
from __future__ import annotations

import numpy as np
import pytest

from gt_ident.cobra.experiment import run_load_experiment
from gt_ident.online.pipeline import (COBRA_EXCITATION_COLUMNS, COBRA_SIGNAL_COLUMNS, DEFAULT_MIN_PLANT_FIT_PCT,
                                      identify_plant_fields, plant_refusal)
from gt_ident.windows import Window

OUTPUTS = ("n_gp", "t5", "p2")


def _window(rec, outputs_from=None) -> Window:
    cols = COBRA_SIGNAL_COLUMNS + COBRA_EXCITATION_COLUMNS
    src = {c: np.asarray(getattr(rec, c), dtype=float) for c in cols if c != "active"}
    if outputs_from is not None:
        for c in OUTPUTS:
            src[c] = np.asarray(getattr(outputs_from, c), dtype=float)
    src["active"] = np.ones(len(src["n_gp"]))
    return Window(start=0, columns=cols, data=np.column_stack([src[c] for c in cols]))


@pytest.fixture(scope="module")
def records():
    return run_load_experiment(0.6, seed=3, n_samples=3000, sample_rate_hz=10.0), \
        run_load_experiment(0.6, seed=4, n_samples=3000, sample_rate_hz=10.0)


def test_an_experiment_window_passes_and_an_unrelated_one_is_refused(records):
    good, other = records
    ok = identify_plant_fields(_window(good), 0.1)
    assert min(ok["fit_pct"]) > DEFAULT_MIN_PLANT_FIT_PCT, ok["fit_pct"]
    assert plant_refusal(ok) == ""
    bad = identify_plant_fields(_window(good, outputs_from=other), 0.1)
    why = plant_refusal(bad)
    assert min(bad["fit_pct"]) < 20.0, bad["fit_pct"]
    assert "validation fit of output" in why and "cobra_min_fit_pct" in why, why


def test_unstable_or_non_finite_plants_are_refused():
    assert "unstable" in plant_refusal({"stable": False, "max_abs_eig": 1.2, "fit_pct": [80.0]})
    assert "no finite" in plant_refusal({"stable": True, "fit_pct": [80.0, float("nan")]})
    assert "no finite" in plant_refusal({"stable": True, "fit_pct": []})
    assert plant_refusal({"stable": True, "fit_pct": [39.9, 70.0]}, 40.0).startswith("validation fit of output 1")
