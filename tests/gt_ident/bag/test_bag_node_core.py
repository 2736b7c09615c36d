"""The recorder's and player's decisions without ROS: topic selection (gt_ident.bag.scope), QoS as plain data
(gt_ident.bag.qos_choice), replay pacing, /clock and acknowledgement windows (gt_ident.bag.pacing), the
recorder's bookkeeping (gt_ident.bag.tally) and what both report (gt_ident.bag.summary)."""
from __future__ import annotations

import struct
from datetime import datetime, timezone
from pathlib import Path
from types import SimpleNamespace

import pytest

from gt_ident.bag.format import DEFAULT_QOS, LATCHED, QosProfile
from gt_ident.bag.pacing import AckWindow, ReplayClock, ReplayPacer, header_stamp_ns
from gt_ident.bag.qos_choice import (QosChoice, ack_choice, choice_of, clock_choice, gives_up, offered_qos,
                                     publisher_choice, subscription_choice, topic_spec)
from gt_ident.bag.scope import StatusFilter, bag_folder, replay_scope, topic_filter
from gt_ident.bag.summary import closed_report, played_line, playing_line, recorder_status
from gt_ident.bag.tally import Losses, Stamping, log_time

# ----------------------------------------------------------------------------------------------- scope


def test_the_topic_list_wins_over_the_regular_expressions():
    f = topic_filter(["/gt/signals", ""], "", "", "/gt", "/diagnostics", "/clock")
    assert f.explicit == ("/gt/signals",)
    assert f.wants("/gt/signals") and not f.wants("/gt/truth") and not f.wants("/diagnostics")
    assert f.describe() == "topics ['/gt/signals']"


def test_exclude_regex_takes_topics_out_of_the_default_scope():
    f = topic_filter([""], "", "truth$", "/plant2", "/diagnostics", "/plant2/clock")
    assert [t for t in ("/plant2/signals", "/plant2/truth", "/plant2/clock", "/clock", "/diagnostics")
            if f.wants(t)] == ["/plant2/signals", "/plant2/clock", "/diagnostics"]
    assert f.describe() == r"regex ^/plant2/.*|^/diagnostics$|^/plant2/clock$"


def test_a_bad_regular_expression_names_its_parameter():
    with pytest.raises(ValueError, match=r"exclude_regex '\(' is not a regular expression"):
        topic_filter([], "", "(", "/gt", "/diagnostics", "/clock")
    with pytest.raises(ValueError, match=r"topic_regex '\[' is not"):
        topic_filter([], "[", "", "/gt", "/diagnostics", "/clock")


def test_the_bag_folder_defaults_to_the_utc_time():
    now = datetime(2024, 3, 5, 7, 8, 9, tzinfo=timezone.utc)
    assert bag_folder("", now) == Path("bags/gt_2024_03_05-07_08_09")
    assert bag_folder("~/b", now) == Path.home() / "b"


def test_the_status_filter_writes_what_is_kept_and_counts_the_rest():
    reduce = {b"mine": (b"mine", 0), b"mixed": (b"kept", 2), b"other": (None, 3)}.__getitem__
    flt, out = StatusFilter(reduce), []
    write = flt.writer(lambda topic, t, data: out.append((topic, t, data)))
    for data in (b"mine", bytearray(b"mixed"), b"other"):
        write("/diagnostics", 5, data)
    assert out == [("/diagnostics", 5, b"mine"), ("/diagnostics", 5, b"kept")]
    assert flt.left_out == 5


def _topics(**counts: int) -> dict:
    return {f"/{k}": SimpleNamespace(message_count=n) for k, n in counts.items()}


def test_replay_scope_picks_topics_with_messages_less_the_excluded():
    topics = _topics(a=3, b=0, clock=4, c=1)
    s = replay_scope(topics, 1_000_000_000, [""], ["", "/clock"], 0.0, -1.0, "bag")
    assert (s.names, s.lo, s.hi) == (("/a", "/c"), None, None)
    s = replay_scope(topics, 1_000_000_000, ["/c", "/b", "/a"], [], 2.5, 4.0, "bag")
    assert (s.names, s.lo, s.hi) == (("/c", "/a"), 3_500_000_000, 5_000_000_000)
    s = replay_scope(topics, None, [], [], 2.5, 4.0, "bag")          # an empty bag: no window
    assert (s.lo, s.hi) == (None, None)


def test_replay_scope_refuses_topics_the_bag_does_not_have():
    with pytest.raises(ValueError, match=r"topics \['/x'\] not in the bag b.mcap \(it has \['/a'\]\)"):
        replay_scope(_topics(a=1), 0, ["/a", "/x"], [], 0.0, -1.0, "b.mcap")


# ------------------------------------------------------------------------------------------ qos_choice

RELIABLE_TL = QosProfile(reliability="reliable", durability="transient_local", depth=1)
BEST_EFFORT = QosProfile(reliability="best_effort", durability="volatile", depth=5)


def test_the_recorder_asks_only_what_every_publisher_offers():
    assert subscription_choice([RELIABLE_TL], 0) == QosChoice("keep_all", 1, "reliable", "transient_local")
    assert subscription_choice([RELIABLE_TL, BEST_EFFORT], 7) == QosChoice("keep_last", 7, "best_effort", "volatile")
    assert subscription_choice([RELIABLE_TL, DEFAULT_QOS], 0) == QosChoice("keep_all", 1, "reliable", "volatile")


def test_a_subscription_gives_up_only_what_a_publisher_does_not_offer():
    tl = QosChoice("keep_all", 1, "reliable", "transient_local")
    assert gives_up(tl, QosChoice("keep_all", 1, "reliable", "volatile"))
    assert gives_up(tl, QosChoice("keep_all", 1, "best_effort", "transient_local"))
    assert not gives_up(tl, tl)
    assert not gives_up(QosChoice("keep_all", 1, "best_effort", "volatile"), tl)   # stronger: left alone


def test_the_player_offers_the_strongest_recorded_profile():
    assert publisher_choice(()) == QosChoice("keep_last", 1000, "reliable", "volatile")
    assert publisher_choice((LATCHED,)) == QosChoice("keep_last", LATCHED.depth, "reliable", "transient_local")
    assert publisher_choice((BEST_EFFORT, QosProfile(history="keep_all", depth=20))) == \
        QosChoice("keep_all", 1000, "reliable", "volatile")
    discovered = QosProfile(history="unknown", depth=0, reliability="reliable", durability="transient_local")
    assert publisher_choice((discovered,)) == QosChoice("keep_last", 1, "reliable", "transient_local")
    assert publisher_choice((QosProfile(depth=0, reliability="best_effort"),)).depth == 1000
    assert publisher_choice((QosProfile(depth=4000, durability="transient_local"),)).depth == 4000


def test_reliable_ack_and_clock_choices():
    assert ack_choice((BEST_EFFORT,)) == QosChoice("keep_all", 1, "reliable", "volatile")
    assert ack_choice((BEST_EFFORT, RELIABLE_TL)).transient_local
    assert clock_choice(False) == QosChoice("keep_last", 1000, "reliable", "volatile")
    assert clock_choice(True).history == "keep_all"


def _rclpy_like(reliability: str, durability: str, depth: int = 10, deadline_ns: int = 0) -> SimpleNamespace:
    enum = lambda n: SimpleNamespace(name=n)  # noqa: E731 - an rclpy policy enum, by its name
    return SimpleNamespace(history=enum("KEEP_LAST"), depth=depth, reliability=enum(reliability),
                           durability=enum(durability), liveliness=enum("AUTOMATIC"),
                           deadline=SimpleNamespace(nanoseconds=deadline_ns),
                           lifespan=SimpleNamespace(nanoseconds=2**63 - 1),
                           liveliness_lease_duration=SimpleNamespace(nanoseconds=0),
                           avoid_ros_namespace_conventions=False)


def test_an_offered_profile_is_recorded_with_rosbag2_names():
    q = _rclpy_like("BEST_EFFORT", "TRANSIENT_LOCAL", 3, deadline_ns=1_500_000_000)
    o = offered_qos(q)
    assert (o.history, o.depth, o.reliability, o.durability, o.liveliness) == \
        ("keep_last", 3, "best_effort", "transient_local", "automatic")
    assert o.deadline == {"sec": 1, "nsec": 500_000_000}
    assert o.lifespan == o.liveliness_lease_duration == {"sec": 9223372036, "nsec": 854775807}
    assert choice_of(q) == QosChoice("keep_last", 3, "best_effort", "transient_local")
    spec = topic_spec("/gt/x", "std_msgs/msg/String", [q, _rclpy_like("RELIABLE", "VOLATILE")], "RIHS01_ab")
    assert (spec.name, spec.type, spec.type_hash) == ("/gt/x", "std_msgs/msg/String", "RIHS01_ab")
    assert [p.reliability for p in spec.offered_qos] == ["best_effort", "reliable"]
    assert topic_spec("/gt/x", "std_msgs/msg/String", [q], None).type_hash == ""


# --------------------------------------------------------------------------------------------- pacing


def test_the_pacer_spaces_messages_by_log_time_over_rate_and_re_anchors():
    p = ReplayPacer()
    assert p.delay(10_000_000_000, 2.0, 100.0) == 0.0           # the first message anchors
    assert p.delay(11_000_000_000, 2.0, 100.1) == pytest.approx(0.4)
    assert p.delay(12_000_000_000, 0.0, 100.1) == 0.0           # rate 0: at once
    p.retime()
    assert p.delay(12_000_000_000, 1.0, 200.0) == 0.0
    assert p.delay(13_000_000_000, 1.0, 200.25) == pytest.approx(0.75)


def test_the_replay_clock_publishes_each_new_log_time_once():
    c = ReplayClock(0)
    assert [c.tick("/a", t, b"") for t in (5, 5, 7, 6, 9)] == [5, None, 7, None, 9]


def test_the_replay_clock_keeps_its_period_of_recorded_time():
    c = ReplayClock(10)
    assert [c.tick("/a", t, b"") for t in (0, 5, 10, 11, 21, 22)] == [0, None, None, 11, None, 22]


def _stamped(sec: int, nsec: int, big_endian: bool = False) -> bytes:
    return bytes([0, 0 if big_endian else 1, 0, 0]) + struct.pack(">iI" if big_endian else "<iI", sec, nsec) + b"xx"


def test_header_stamps_are_read_from_cdr_bytes():
    assert header_stamp_ns(_stamped(3, 250)) == 3_000_000_250
    assert header_stamp_ns(_stamped(3, 250, big_endian=True)) == 3_000_000_250
    assert header_stamp_ns(b"\x00\x01\x00\x00\x01") is None
    assert header_stamp_ns(b"\x01\x01" + bytes(12)) is None      # not plain CDR


def test_the_header_clock_follows_the_largest_stamp_so_far():
    c = ReplayClock(0, header=True, stamped=frozenset({"/s"}))
    assert c.tick("/u", 1, _stamped(9, 0)) is None               # no stamp seen yet (topic without header)
    assert c.tick("/s", 2, _stamped(4, 0)) == 4_000_000_000
    assert c.tick("/s", 3, _stamped(3, 0)) is None               # an older stamp: the clock does not go back
    assert c.tick("/u", 4, b"") is None
    assert c.tick("/s", 5, _stamped(5, 0)) == 5_000_000_000


def test_the_ack_window_fills_with_messages_not_clocks():
    w = AckWindow(2)
    w.clock_sent("clock")
    assert w.sent("a") is False
    assert w.sent("b") is True
    assert w.take() == {"clock", "a", "b"}
    assert (w.pending, w.since) == (set(), 0)
    assert w.sent("a") is False


# ---------------------------------------------------------------------------------------------- tally


def test_log_time_under_sim_time_waits_for_the_first_clock():
    assert log_time(0, True, None) is None
    assert log_time(0, True, 0) == 0                              # /clock time 0 is a known time
    assert log_time(0, True, 7) == 7
    assert log_time(0, False, None) == 0
    assert log_time(42, True, None) == 42


def test_held_messages_are_written_in_order_with_the_first_known_time():
    out: list = []
    s = Stamping(lambda topic, t, data: out.append((topic, t, data)), sim=True, max_bytes=10)
    assert s.log_time(0) is None
    assert s.hold("/a", bytearray(b"123")) is False
    assert s.hold("/b", b"4567") is False
    assert (len(s.held), s.held.nbytes) == (2, 7)
    s.on_clock(2, 5)
    assert out == []
    assert s.log_time(0) == 2_000_000_005
    assert out == [("/a", 2_000_000_005, b"123"), ("/b", 2_000_000_005, b"4567")]
    assert (len(s.held), s.held.nbytes) == (0, 0)
    assert s.hold("/c", b"x" * 11) is True                       # over the limit: the caller releases
    s.release(0)
    assert out[-1] == ("/c", 0, b"x" * 11)


def test_losses_of_a_resubscribed_topic_add_up():
    lost = Losses()
    lost.start("/a")
    lost.start("/b")
    lost.event("/a", 3)
    lost.event("/a", 5)                                          # a running total, not an increment
    assert lost.per_topic == {"/a": 5, "/b": 0}
    lost.restart("/a")
    lost.event("/a", 2)
    assert (lost.per_topic, lost.nonzero, lost.total) == ({"/a": 7, "/b": 0}, {"/a": 7}, 7)


# -------------------------------------------------------------------------------------------- summary


def test_the_recorder_status_warns_on_losses():
    ok = recorder_status({"/a": 4}, {"/a": 0}, 3)
    assert (ok.warn, ok.message) == (False, "recording")
    assert ok.values == (("count /a", "4"), ("diagnostics of other namespaces left out", "3"))
    bad = recorder_status({"/a": 4, "/b": 1}, {"/a": 2, "/b": 0}, None)
    assert (bad.warn, bad.message) == (True, "2 messages lost before the recorder took them")
    assert bad.values == (("count /a", "4"), ("count /b", "1"), ("lost /a", "2"))


def test_the_closing_and_playing_lines():
    assert closed_report(Path("bags/x"), {"/a": 3, "/b": 2}, {"/a": 0}).message == \
        "bag closed: bags/x (5 messages; none lost)"
    rep = closed_report(Path("bags/x"), {"/a": 3}, {"/a": 4, "/b": 0})
    assert (rep.warn, rep.message) == (True, "bag closed: bags/x (3 messages; lost before the recorder took them: "
                                             "{'/a': 4})")
    assert playing_line("b", 9, {"/z": 0, "/a": 0}, 0.0, True) == \
        "playing b: 9 messages on ['/a', '/z'], rate max, qos reliable_ack"
    assert playing_line("b", 9, ["/a"], 2.5, False) == "playing b: 9 messages on ['/a'], rate 2.5, qos recorded"
    assert played_line(12, 0) == "played 12 messages"
    assert played_line(12, 2) == "played 12 messages, 2 acknowledgement timeouts"
