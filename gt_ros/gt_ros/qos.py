"""QoS of what gt's nodes (sim, ident, control, recorder, dashboard) publish and read: the one table.

- `SIGNAL_QOS` (``/gt/signals``, ``/gt/excitation``, ``/gt/truth``: one per sample): reliable, volatile (a late
  reader must not get old samples), keep last 10000 -- 25 wall seconds at 40x of 10 Hz for a reader stalled
  for a moment. Every writer and reader of the samples uses it.
- `LATCHED_QOS` (the verdicts, models, plants and controllers: a few per window): `latched` (50).
- `CLOCK_QOS` (``/clock``, one per sample, published by the simulator): reliable, volatile (a late reader
  must not get old times), keep last 1000 -- 2.5 wall seconds at 40x of 10 Hz, so a reliable reader (the
  recorder) stalled for a moment loses nothing.

A node killed and restarted comes back as a new DDS participant; its readers (the recorder, a probe, the
dashboard) match its new writers only after discovery, a second or two of wall time, which is tens of
messages at 20-40x real time.  A volatile writer drops what it published before the match; so every
writer here is **transient-local** with a history deep enough for that discovery time: a reader that
asks for transient-local (the recorder does whenever every publisher of a topic offers it, as rosbag2
adapts its QoS) then gets what it missed, and a volatile reader is still compatible and gets nothing
old.  The depth is also what a reliable reader stalled for a moment may fall behind before the writer
overwrites (KEEP_LAST): depth 10 was 20 ms at 50x.

- `STATUS_QOS` (``/gt/control/status``, 2 per simulated second): keep last 1000 -- 12 wall seconds at 40x.
- `DIAGNOSTICS_QOS` (``/diagnostics``, ~1 per wall second per node): keep last 100.
- `COMMAND_QOS` (``/gt/outer_loop``, one per sample): keep last 10000 -- 25 wall seconds at 40x of 10 Hz.
  Its reader in the simulator is volatile: a restarted controller's first commands are not replayed to it.
- the verdicts and models (``/gt/ident/valve_health``, ``/gt/ident/hammerstein``) keep the last 20 and the
  plants (``/gt/ident/plant``) 20, one per load bin (declared in the ident node).

A writer that a transient-local reader had to give up on (another publisher of the topic is volatile)
is recorded volatile from then on: see `gt_ident.bag.recorder`.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["CLOCK_QOS", "COMMAND_QOS", "DIAGNOSTICS_QOS", "EVENT_QOS", "LATCHED_QOS", "SIGNAL_QOS", "STATUS_QOS",
           "TAP_QOS", "latched", "qos_of"]


def latched(depth: int) -> QoSProfile:
    """Reliable, transient-local, keep last ``depth``."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


STATUS_QOS = latched(1000)
DIAGNOSTICS_QOS = latched(100)
COMMAND_QOS = latched(10000)
LATCHED_QOS = latched(50)
SIGNAL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
#: A reader that only needs the newest message (the dashboard's taps, the recorder's /clock): best effort, keep 1.
TAP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
#: A reader of status and /diagnostics events that must not miss one while busy: reliable, volatile, keep 50.
EVENT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE)


def qos_of(choice: object) -> QoSProfile:
    """The QoSProfile of a plain-data choice naming its policies as rosbag2 does: ``history`` (``keep_last`` |
    ``keep_all``), ``depth``, ``reliability`` (``reliable`` | ``best_effort``), ``durability``
    (``transient_local`` | ``volatile``) -- what the bag recorder and player decide without ROS."""
    return QoSProfile(history=HistoryPolicy[choice.history.upper()], depth=int(choice.depth),
                      reliability=ReliabilityPolicy[choice.reliability.upper()],
                      durability=DurabilityPolicy[choice.durability.upper()])
