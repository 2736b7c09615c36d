"""COBRA's lag window chosen for the data (`gt_ident.cobra.lag`): by the span in seconds at the record's sample
period and a held-out fit on the identification samples; judged here on the validation samples, which the
choice never sees."""
from __future__ import annotations

import numpy as np
import pytest

from gt_ident.cobra import CobraError
from gt_ident.cobra.experiment import family_signals
from gt_ident.cobra.family import IdentSettings, identify_generalized_plant
from gt_ident.cobra.lag import PAPER_WINDOW, lag_candidates


def test_candidates_cover_the_spans_at_the_sample_period():
    assert lag_candidates(0.25, 1000, 10) == (PAPER_WINDOW, (0, 40), (-40, 40), (0, 100))
    assert lag_candidates(0.1, 1000, 10) == (PAPER_WINDOW, (0, 100), (0, 250), (-250, 250))
    short = lag_candidates(0.1, 400, 10)                  # 500 lags leave too few samples common to all of them
    assert (0, 100) in short and (-250, 250) not in short
    with pytest.raises(CobraError):
        lag_candidates(0.1, 30, 10)
    with pytest.raises(CobraError):
        lag_candidates(0.0, 1000, 10)


@pytest.fixture(scope="module")
def signals_10hz():
    return family_signals(loads=(0.8, 0.7), seed=1, n_samples=3000, sample_rate_hz=10.0)


def test_at_10_hz_a_one_sided_window_is_chosen_and_validates_better(signals_10hz):
    """At 10 Hz the paper's +-100 lags cover only +-10 s and the negative lags only noise: the one-sided
    (0, 100) is chosen, and on the validation samples its z fits are higher than the paper window's (measured
    on seeds 0-1 at 0.8 / 0.6: +2.3-3.5 points on z1)."""
    for load, sig in signals_10hz.items():
        auto = identify_generalized_plant(sig, IdentSettings(order=6))
        paper = identify_generalized_plant(sig, IdentSettings(order=6, lag_window=PAPER_WINDOW))
        assert auto.lag_window == (0, 100), (load, auto.lag_window)
        assert np.mean(auto.fit_z) > np.mean(paper.fit_z) + 1.0, (load, auto.fit_z, paper.fit_z)
        assert auto.stable


def test_a_given_window_is_used_as_given(signals_10hz):
    g = identify_generalized_plant(signals_10hz[0.8], IdentSettings(order=6, lag_window=(-50, 50)))
    assert g.lag_window == (-50, 50)
