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

__all__ = ["IdentifiabilityError", "RankTest", "SSIResult", "SearchResult", "Segment", "identify",
           "identify_segments", "search_segments", "split_record", "theorem1_test", "window_test"]
