"""The reader on hostile bags (each case built byte by byte): paths outside the bag, schema
bombs, decompression bombs, extreme log times, broken records, hostile metadata.yaml and QoS YAML, an
unknown CDR encapsulation, and /diagnostics arrays of two nodes with one stamp.

The time bounds are CPU seconds of this process (the reader runs in it): the work a hostile file can cause,
whatever else the machine is running."""
from __future__ import annotations

import struct
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from bag_craft import channel, chunk, f64_message, message, rec, schema, write

from gt_ident.bag.errors import BagError
from gt_ident.bag.reader import index_bag, read_bag, stream_messages

F64 = "float64 x\n"


def _good(path: Path, n: int = 5, t0: int = 0) -> Path:
    return write(path, schema(1, "p/msg/X", F64), channel(1, 1, "/x"),
                 *(message(1, t0 + k, f64_message(float(k))) for k in range(n)))


def _values(bag) -> list[float]:
    return read_bag(bag).stream("/x").signal("x").tolist()


def test_metadata_paths_outside_the_bag_are_never_opened(tmp_path, monkeypatch):
    _good(tmp_path / "other.mcap", n=7)                                     # a file next to the bag
    bag = tmp_path / "bag"
    _good(bag / "bag_0.mcap", n=3)
    (bag / "escape.mcap").symlink_to(tmp_path / "other.mcap")               # a symlink leading out
    meta = {"rosbag2_bagfile_information": {"version": 9, "relative_file_paths": [
        "../other.mcap", str(tmp_path / "other.mcap"), "escape.mcap", "bag_0.mcap", 42]}}
    (bag / "metadata.yaml").write_text(yaml.safe_dump(meta))
    opened: list[str] = []
    real_open = open

    def spy(file, *a, **k):
        opened.append(str(file))
        return real_open(file, *a, **k)

    monkeypatch.setattr("builtins.open", spy)
    c = read_bag(bag)
    assert c.stream("/x").signal("x").tolist() == [0.0, 1.0, 2.0]           # only the bag's own file
    assert not any("other" in p for p in opened) and opened == [str(bag / "bag_0.mcap")]
    assert sum("leads outside the bag" in n for n in c.notes) == 3           # .., absolute, symlink
    assert any("not a file name" in n for n in c.notes)


def test_nested_fixed_arrays_of_empty_structs_do_not_hang(tmp_path):
    # 100^5 visits if walked naively; linear in the message size here
    text = "p/A[100] a\n" + "".join(f"{'=' * 80}\nMSG: p/{c}\np/{n}[100] f\n" for c, n in zip("ABCD", "BCDE")) \
        + f"{'=' * 80}\nMSG: p/E\n"
    bag = write(tmp_path / "bomb.mcap", schema(1, "p/msg/R", text), channel(1, 1, "/r"),
                message(1, 1, b"\x00\x01\x00\x00" + bytes(16)), schema(2, "p/msg/X", F64), channel(2, 2, "/x"),
                message(2, 2, f64_message(3.0)))
    t0 = time.process_time()
    c = read_bag(bag)
    assert time.process_time() - t0 < 2.0
    assert c.stream("/x").signal("x").tolist() == [3.0]
    assert any("/r: 1 message(s) do not parse" in n for n in c.notes)
    deep = "p/T0 a\n" + "".join(f"{'=' * 80}\nMSG: p/T{i}\np/T{i + 1} a\n" for i in range(60)) + f"{'=' * 80}\nMSG: p/T60\nuint8 x\n"
    bag2 = write(tmp_path / "deep.mcap", schema(1, "p/msg/D", deep), channel(1, 1, "/d"), message(1, 1, bytes(8)))
    assert "nested deeper" in read_bag(bag2).skipped["/d"]
    with pytest.raises(BagError, match="nested deeper"):
        read_bag(bag2, topics=["/d"])


def test_decompression_bombs_are_refused_and_reading_goes_on(tmp_path):
    import lz4.frame

    zeros = bytes(64 << 20)                                                 # 64 MiB of zeros -> ~250 KiB lz4
    payload = lz4.frame.compress(zeros)
    body = struct.pack("<QQQI", 0, 0, len(zeros), 0) + struct.pack("<I", 3) + b"lz4" + struct.pack("<Q", len(payload)) + payload
    liar = struct.pack("<QQQI", 0, 0, 1000, 0) + struct.pack("<I", 3) + b"lz4" + struct.pack("<Q", len(payload)) + payload
    claim = struct.pack("<QQQI", 0, 0, 3 << 30, 0) + struct.pack("<I", 3) + b"lz4" + struct.pack("<Q", len(payload)) + payload
    bag = write(tmp_path / "z.mcap", schema(1, "p/msg/X", F64), channel(1, 1, "/x"), rec(0x06, body),
                rec(0x06, liar), rec(0x06, claim), message(1, 5, f64_message(1.5)))
    t0 = time.process_time()
    c = read_bag(bag)
    assert time.process_time() - t0 < 2.0
    assert _values(bag) == [1.5]
    reasons = [x.reason for x in c.losses]
    assert len(reasons) == 3 and all("corrupt chunk" in r for r in reasons)
    # 64 MiB is within the bounds (decompressed, then its records do not parse); the liar stops at
    # 1001 bytes; a 3 GiB claim is refused before decompressing
    assert "inside a chunk" in reasons[0] and "more than 1001" in reasons[1] and "3221225472" in reasons[2]
    from gt_ident.bag.records import Limits

    small = read_bag(bag, limits=Limits(max_inflation=10, max_chunk_bytes=1 << 20))
    assert "3221225472" in small.losses[2].reason and "limit 1048576" in small.losses[0].reason


def test_log_times_beyond_int64_bad_names_and_zero_length_records(tmp_path):
    bag = write(tmp_path / "t.mcap", schema(1, "p/msg/X", F64), channel(1, 1, "/x"),
                message(1, 1, f64_message(1.0)), message(1, 1 << 63, f64_message(9.0)),
                message(1, (1 << 64) - 1, f64_message(9.0)), schema(2, b"p/msg/\xff\xfe", F64),
                chunk(message(1, 2, f64_message(2.0)), 2, 2, "zstd"), message(1, 3, f64_message(3.0)),
                rec(0x05, b""), finish=False)
    c = read_bag(bag)
    assert c.stream("/x").signal("x").tolist() == [1.0, 2.0, 3.0]
    reasons = " | ".join(x.reason for x in c.losses)
    assert "2 message(s) with a log time >= 2**63" in reasons
    assert "not UTF-8" in reasons and "message record too short" in reasons
    assert [m.log_time_ns for m in stream_messages(index_bag(bag))] == [1, 2, 3]


def test_hostile_metadata_yaml_is_ignored_with_a_note(tmp_path):
    bag = tmp_path / "m"
    _good(bag / "m_0.mcap")
    cases = {"deep": "a: " + "[" * 5000 + "]" * 5000, "wrong": "rosbag2_bagfile_information: 7",
             "types": yaml.safe_dump({"rosbag2_bagfile_information": {
                 "relative_file_paths": "m_0.mcap", "topics_with_message_count": [
                     {"topic_metadata": {"name": "/x", "offered_qos_profiles": {"a": [1]}}, "message_count": "many"},
                     7, {"topic_metadata": "x"}]}}),
             "binary": b"\xff\xfe\x00rosbag2"}
    for name, text in cases.items():
        (bag / "metadata.yaml").write_bytes(text if isinstance(text, bytes) else text.encode())
        t0 = time.process_time()
        c = read_bag(bag)
        assert time.process_time() - t0 < 1.0, name
        assert c.stream("/x").signal("x").tolist() == [0.0, 1.0, 2.0, 3.0, 4.0], name
        if name != "types":
            assert any("metadata.yaml" in n and "rebuilt" in n for n in c.notes), (name, c.notes)
        else:
            assert any("offered_qos_profiles" in n for n in c.notes), c.notes


@pytest.mark.parametrize("qos", ["[" * 3000, "- history: 7\n  depth: [1]\n", "- {depth: .inf}", "x" * 70000,
                                 "- &a [*a]", "!!python/object:os.system {}"])
def test_hostile_channel_qos_yaml_is_a_note(tmp_path, qos):
    bag = write(tmp_path / "q.mcap", schema(1, "p/msg/X", F64), channel(1, 1, "/x", {"offered_qos_profiles": qos}),
                message(1, 1, f64_message(4.0)))
    ix = index_bag(bag)
    assert ix.topics["/x"].offered_qos == () and any("offered_qos_profiles" in n for n in ix.notes), ix.notes
    assert _values(bag) == [4.0]


def test_unknown_cdr_encapsulation_skips_that_message_only(tmp_path):
    odd = b"\x00\x07\x00\x00" + struct.pack("<d", 9.0)                        # XCDR2 / unknown kind
    bag = write(tmp_path / "e.mcap", schema(1, "p/msg/X", F64), channel(1, 1, "/x"),
                message(1, 1, f64_message(1.0)), message(1, 2, odd), message(1, 3, f64_message(3.0, le=False)))
    c = read_bag(bag)
    s = c.stream("/x")
    assert s.signal("x").tolist() == [1.0, 3.0] and s.log_time_ns.tolist() == [1, 3]
    assert any("1 message(s) do not parse" in n for n in c.notes)


def test_diagnostics_of_two_nodes_with_one_stamp_are_not_duplicates(tmp_path):
    from rclpy.serialization import serialize_message
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    from gt_ident.bag.format import BagWriter, TopicSpec

    def arr(node: str, sec: int) -> bytes:
        a = DiagnosticArray()
        a.header.stamp.sec = sec
        a.status = [DiagnosticStatus(name=node, message="ok")]
        return serialize_message(a)

    bag = tmp_path / "d"
    with BagWriter(bag) as w:
        w.add_topic(TopicSpec("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"))
        for sec in range(10):
            sim = arr("sim", sec)
            w.write("/diagnostics", sec * 10**9, sim)
            w.write("/diagnostics", sec * 10**9 + 1, arr("ident", sec))
            if sec == 3:
                w.write("/diagnostics", sec * 10**9 + 2, sim)                   # the same message recorded twice
    s = read_bag(bag).stream("/diagnostics")
    assert len(s) == 20 and s.duplicates_dropped == 1
    np.testing.assert_array_equal(np.unique(s.t), np.arange(10.0))


def test_many_layouts_of_one_length_decode_in_linear_time(tmp_path):
    # float64 x, then two int32 sequences whose lengths trade off: every message has the same size but its
    # own layout (the vectorised grouping alone would be quadratic in the number of messages)
    n = 4000

    def msg(i: int) -> bytes:
        a, b = i % 50, 49 - i % 50
        body = struct.pack("<d", float(i)) + struct.pack("<I", a) + bytes(4 * a) + struct.pack("<I", b) + bytes(4 * b)
        return b"\x00\x01\x00\x00" + body + bytes(4) + struct.pack("<d", -float(i))      # y aligned to 8

    text = "float64 x\nint32[] a\nint32[] b\nfloat64 y\n"
    bag = write(tmp_path / "lay.mcap", schema(1, "p/msg/L", text), channel(1, 1, "/l"),
                chunk(b"".join(message(1, i, msg(i)) for i in range(n)), 0, n - 1, "zstd"))
    t0 = time.process_time()
    s = read_bag(bag).stream("/l")
    assert time.process_time() - t0 < 5.0
    np.testing.assert_array_equal(s.signal("x"), np.arange(n, dtype=float))
    np.testing.assert_array_equal(s.signal("y"), -np.arange(n, dtype=float))
