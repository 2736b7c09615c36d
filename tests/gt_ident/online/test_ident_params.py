"""The ident node's fit parameters: their declared defaults are the fit settings of a unit whose profile overrides
none (the node takes the unit's own at start; the reference in docs/reference/nodes.md shows the declared ones)."""
from __future__ import annotations

from gt_ident.hammerstein import HammersteinConfig
from gt_ident.online.params import IDENT_PARAMETERS, fit_config


def test_the_fit_parameters_default_to_the_fit_settings_of_a_unit_without_overrides():
    cfg = HammersteinConfig()
    expected = {"n_a": cfg.n_a, "n_b": cfg.n_b, "n_e": cfg.n_e, "n_rbf": cfg.M, "input_delay": cfg.td,
                "max_iter": cfg.max_iter}
    assert {k: IDENT_PARAMETERS[k].default for k in expected} == expected
    # and fit_config maps them back onto the same settings
    assert fit_config(cfg, lambda name: IDENT_PARAMETERS[name].default) == cfg
