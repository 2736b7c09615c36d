"""Chapter 4: segmented subspace identification of archived data.

The public API of the subpackage; the modules behind it are ``hankel`` (block-Hankel statistics),
``ssi`` (MOESP/N4SID/CVA/IVM), ``segments`` (non-contiguous segments, map/reduce), ``regression``
(B/D/x0 regressions), ``identifiability`` (Theorem 1 as stated, ``theorem1_test``, and the
algorithm's own window condition, ``window_test``), ``search`` (segment search),
``invariants``, ``report`` (figures) and ``cli`` (gt-ssi).
"""
from gt_ident.subspace.identifiability import IdentifiabilityError, RankTest, theorem1_test, window_test
from gt_ident.subspace.ssi import SSIResult, identify
from gt_ident.subspace.segments import Segment, identify_segments, split_record
from gt_ident.subspace.search import SearchResult, search_segments

__all__ = ["IdentifiabilityError", "RankTest", "SSIResult", "SearchResult", "Segment", "identify",
           "identify_segments", "search_segments", "split_record", "theorem1_test", "window_test"]
