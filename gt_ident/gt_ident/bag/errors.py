"""The errors of the bag subpackage (core, no rclpy): every problem with a bag is a `BagError`."""
from __future__ import annotations

from dataclasses import dataclass

from gt_unit.errors import GtError

__all__ = ["BagError", "UnknownTypeError", "CorruptBagError", "Loss"]


class BagError(GtError):
    """A bag (or part of it) cannot be read as asked; the message says why."""


class UnknownTypeError(BagError):
    """A topic's messages cannot be decoded: no schema, not ros2msg/cdr, or an unknown field type."""


class CorruptBagError(BagError):
    """Nothing readable: not an MCAP file, or damaged before the first record."""


@dataclass(frozen=True)
class Loss:
    """Data that could not be read: ``file``, byte range, why; time range when known."""

    file: str
    offset: int
    nbytes: int
    reason: str
    start_ns: int | None = None
    end_ns: int | None = None
    messages: int | None = None          # how many messages, when known (summary / chunk index)

    def describe(self) -> str:
        t = "" if self.start_ns is None else f", log time {self.start_ns * 1e-9:.3f}..{self.end_ns * 1e-9:.3f} s"
        return f"{self.file} @ byte {self.offset} ({self.nbytes} bytes): {self.reason}{t}"
