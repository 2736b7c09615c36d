"""Chapter 3: closed-loop Hammerstein identification of the fuel path and the valve-health metric ΔΨ.

The public API of the subpackage; the modules behind it are ``model`` (the model, the closed-loop
predictor), ``fit`` (high-order LS start, reduction, two-step LM), ``init``, ``rbf``, ``reduction``,
``uncertainty`` (parameter covariance and its propagation), ``unit`` (a unit profile's known loop and
config), ``valve_health`` (local ΔΨ, its
confidence band and verdict, baselines), ``frf`` and ``report`` (figures; imports matplotlib, so not re-exported).
"""
from gt_ident.hammerstein.fit import HammersteinConfig, HammersteinFit, fit_hammerstein
from gt_ident.hammerstein.model import (
                                        ClosedLoopData,
                                        HammersteinModel,
                                        IdentificationError,
                                        KnownLoop,
                                        known_loop_from_tf,
                                        predict,
)
from gt_ident.hammerstein.uncertainty import ParameterCovariance
from gt_ident.hammerstein.unit import hammerstein_config, known_loop
from gt_ident.hammerstein.valve_health import (
                                        DEFAULT_CONFIDENCE,
                                        DEFAULT_TAU,
                                        ValveBaseline,
                                        ValveHealth,
                                        compare,
                                        make_baseline,
)

from gt_ident.hammerstein.init import excitation_rank_ok
from gt_ident.hammerstein.outer_loop import (OuterFuelPath, combined_loop, lti_violation, reference_input,
                                             vigv_limited_share)
from gt_ident.hammerstein.valve_health import bridge_baseline

__all__ = ["ClosedLoopData", "DEFAULT_CONFIDENCE", "DEFAULT_TAU", "HammersteinConfig", "HammersteinFit",
           "HammersteinModel", "IdentificationError", "KnownLoop", "OuterFuelPath", "ParameterCovariance",
           "ValveBaseline", "ValveHealth", "bridge_baseline", "combined_loop", "compare", "excitation_rank_ok",
           "fit_hammerstein", "hammerstein_config", "known_loop", "known_loop_from_tf", "lti_violation",
           "make_baseline", "predict", "reference_input", "vigv_limited_share"]
