"""Chapter 5.2: COBRA generalized-plant models G_ell per operating load, with their scalings (5.2)-(5.5).

The public API of the subpackage; the modules behind it are ``estimate`` (COBRA (5.11)-(5.24) at a given
order), ``order`` (the automatic order, and ``cobra`` at a given or the automatic order), ``generalized_plant``
(partition, scalings, the plant), ``assumptions`` (H2 Assumptions 7-11), ``family`` (per-load family),
``experiment`` (gt_sim's 5.4 experiment; imports gt_sim lazily), ``synthetic`` and ``report`` (figures).
"""
from gt_ident.cobra.assumptions import H2Readiness, h2_assumptions
from gt_ident.cobra.estimate import CobraError, CobraResult, bd_window_ok, choose_order, validation_fit
from gt_ident.cobra.order import OrderChoice, cobra, gap_candidates, select_order
from gt_ident.cobra.generalized_plant import (GeneralizedPlant, GeneralizedPlantError, OperatingPointScaling,
                                              Partition, PhysicalSignals)
from gt_ident.cobra.family import IdentSettings, identify_family, identify_generalized_plant

from gt_ident.cobra.generalized_plant import signals_from_record

__all__ = ["CobraError", "CobraResult", "GeneralizedPlant", "GeneralizedPlantError", "H2Readiness", "IdentSettings",
           "OperatingPointScaling", "OrderChoice", "Partition", "PhysicalSignals", "bd_window_ok", "choose_order",
           "cobra", "gap_candidates", "h2_assumptions", "identify_family", "identify_generalized_plant",
           "select_order", "signals_from_record", "validation_fit"]
