"""What the recorder and the player report (no ROS): the recorder's /diagnostics status, the log lines
at their start and end."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping

__all__ = ["Report", "closed_report", "played_line", "playing_line", "recorder_status"]


@dataclass(frozen=True)
class Report:
    """A status or log line: WARN or not, its text, and key / value pairs (a diagnostic status's values)."""

    warn: bool
    message: str
    values: tuple[tuple[str, str], ...] = ()


def recorder_status(counts: Mapping[str, int], lost: Mapping[str, int], left_out: int | None) -> Report:
    """The recorder's status: WARN when a message was lost before it took it; the messages recorded and
    lost per topic, and (``diagnostics_scope: unit``, ``left_out`` not None) the /diagnostics statuses of
    other namespaces it did not write."""
    n_lost = sum(lost.values())
    values = {f"count {t}": n for t, n in counts.items()}
    values.update({f"lost {t}": n for t, n in lost.items() if n})
    if left_out is not None:
        values["diagnostics of other namespaces left out"] = left_out
    message = f"{n_lost} messages lost before the recorder took them" if n_lost else "recording"
    return Report(bool(n_lost), message, tuple((k, str(v)) for k, v in values.items()))


def closed_report(folder: Path, counts: Mapping[str, int], lost: Mapping[str, int]) -> Report:
    """The log line of a closed bag: the messages written, and the losses per topic (WARN) or none."""
    lost = {t: n for t, n in lost.items() if n}
    msg = f"bag closed: {folder} ({sum(counts.values())} messages"
    msg += f"; lost before the recorder took them: {lost})" if lost else "; none lost)"
    return Report(bool(lost), msg)


def playing_line(bag: str, messages: int, topics: Iterable[str], rate: float, ack: bool) -> str:
    """The player's log line at start."""
    return (f"playing {bag}: {messages} messages on {sorted(topics)}, rate {'max' if rate == 0 else rate}, "
            f"qos {'reliable_ack' if ack else 'recorded'}")


def played_line(published: int, ack_timeouts: int) -> str:
    """The player's log line at the end."""
    return f"played {published} messages" + (f", {ack_timeouts} acknowledgement timeouts" if ack_timeouts else "")
