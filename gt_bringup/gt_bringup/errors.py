"""The errors of gt_bringup (graph files, the launcher): every one a `gt_unit.errors.GtError`.
"""
from __future__ import annotations

from gt_unit.errors import GtError

__all__ = ["GraphError"]


class GraphError(GtError):
    """A graph file or an argument that cannot describe a graph (the message says what and where)."""
