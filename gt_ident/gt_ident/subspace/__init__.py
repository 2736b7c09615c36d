"""Chapter 4: segmented subspace identification of archived data.

The public API of the subpackage; the modules behind it are ``hankel`` (block-Hankel statistics),
``stacking`` (``Segment`` and segments stacked end to end), ``ssi`` (MOESP/N4SID/CVA/IVM and the
algorithm's own window condition, ``window_test``), ``segments`` (non-contiguous segments, map/reduce),
``regression`` (B/D/x0 regressions), ``identifiability`` (Theorem 1 as stated, ``theorem1_test``),
``search`` (segment search), ``invariants``, ``report`` (figures) and ``cli`` (gt-ssi).
"""
from gt_ident.subspace.identifiability import IdentifiabilityError, RankTest, theorem1_test
from gt_ident.subspace.stacking import Segment
from gt_ident.subspace.ssi import SSIResult, identify, window_test
from gt_ident.subspace.segments import identify_segments, split_record
from gt_ident.subspace.search import SearchResult, search_segments

from gt_ident.subspace.order import reflect_unstable
from gt_ident.subspace.regression import (RegressionBasis, RegressionStats, merge_regression_stats, regression_basis,
                                          regression_rank_test)
from gt_ident.subspace.report import (plot_magnitudes, plot_predictions, plot_rank_tests, plot_singular_values,
                                      plot_theorem1)
from gt_ident.subspace.search import PieceStats, min_segment_length, piece_stats, search_pieces
from gt_ident.subspace.segments import identify_from_stats, regression_map, subspace_map
from gt_ident.subspace.ssi import METHODS, OrderWarning, SubspaceStats, merge_subspace_stats

__all__ = ["IdentifiabilityError", "METHODS", "OrderWarning", "PieceStats", "RankTest", "RegressionBasis",
           "RegressionStats", "SSIResult", "SearchResult", "Segment", "SubspaceStats", "identify",
           "identify_from_stats", "identify_segments", "merge_regression_stats", "merge_subspace_stats",
           "min_segment_length", "piece_stats", "plot_magnitudes", "plot_predictions", "plot_rank_tests",
           "plot_singular_values", "plot_theorem1", "reflect_unstable", "regression_basis", "regression_map",
           "regression_rank_test", "search_pieces", "search_segments", "split_record", "subspace_map",
           "theorem1_test", "window_test"]
