"""Archive reader and bag writer (core, no ROS): round trips, rosbags interoperability, gaps, truncated and
corrupt files, missing metadata, unknown types."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from gt_ident.bag.reader import (BagError, CorruptBagError, UnknownTypeError, parse_schema, read_bag,
                                     scan_bag)
from gt_ident.bag.format import DEFAULT_QOS, LATCHED, BagWriter, TopicSpec, message_definition

ROOT = Path(__file__).resolve().parents[3]
MSG = ROOT / "gt_interfaces" / "msg"
PREFIXES = [ROOT / "ros2_ws" / "install" / "gt_interfaces", ROOT / ".venv"]
SIG = "gt_interfaces/msg/TurbineSignals"
VH = "gt_interfaces/msg/ValveHealth"


@pytest.fixture(scope="module")
def store():
    ts = get_typestore(Stores.ROS2_JAZZY)
    for t in ("TurbineSignals", "ValveHealth"):
        ts.register(get_types_from_msg((MSG / f"{t}.msg").read_text(), f"gt_interfaces/msg/{t}"))
    return ts


def _signals(ts, k: int, t: float, unit: str = "unit1", value: float | None = None) -> bytes:
    T = ts.types["builtin_interfaces/msg/Time"]
    H = ts.types["std_msgs/msg/Header"]
    sec, nsec = divmod(int(round(t * 1e9)), 1_000_000_000)
    v = float(k) if value is None else value
    m = ts.types[SIG](header=H(stamp=T(sec=sec, nanosec=nsec), frame_id=unit), sample_index=k, sample_period_s=0.1,
                      load_fraction=0.7, n_gp_pct=100.0 + 1e-3 * v, speed_ref_pct=100.0, t5_k=800.0 + v,
                      t5_ref_k=800.0, p2_kpa=1000.0, fuel_demand_pct=50.0, vigv_cmd_deg=30.0, load_power_mw=7.0,
                      lube_oil_pressure_kpa=250.0, t_brg23_k=330.0, t_gpthrust_k=-v)
    return bytes(ts.serialize_cdr(m, SIG))


def _spec(name="/gt/signals", typ=SIG, qos=(DEFAULT_QOS,)) -> TopicSpec:
    return TopicSpec(name, typ, qos, definition=message_definition(typ, PREFIXES))


def _write(folder: Path, ts, ks, chunk_size=4096, **kw) -> Path:
    with BagWriter(folder, chunk_size=chunk_size, **kw) as w:
        w.add_topic(_spec())
        for k in ks:
            w.write("/gt/signals", int(k * 1e8), _signals(ts, int(k), k * 0.1))
    return folder


def test_round_trip_values_gaps_and_rosbags_reads_our_bag(store, tmp_path):
    ks = [k for k in range(3000) if not 1000 <= k < 1010]
    bag = _write(tmp_path / "b", store, ks, max_bytes=40_000)
    files = sorted(p.name for p in bag.glob("*.mcap"))
    assert len(files) >= 2                                                   # split by size
    c = read_bag(bag)
    assert not c.losses and not c.notes and not c.skipped, c.report()
    s = c.stream("/gt/signals", "unit1")
    assert len(s) == 2990 and s.type == SIG
    np.testing.assert_array_equal(s.index, ks)
    np.testing.assert_allclose(s.t, np.array(ks) * 0.1, atol=1e-9)            # header stamp
    np.testing.assert_array_equal(s.signal("t5_k"), 800.0 + np.array(ks))
    np.testing.assert_array_equal(s.signal("t_gpthrust_k"), -np.array(ks, dtype=float))
    assert [(x.start, x.stop) for x in s.segments()] == [(0, 1000), (1000, 2990)]
    assert s.sample_period_s == pytest.approx(0.1)
    with pytest.raises(KeyError, match="no numeric field"):
        s.signal("nope")
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["message_count"] == 2990 and meta["relative_file_paths"] == files
    assert meta["topics_with_message_count"][0]["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "reliable"
    # rosbags (an independent rosbag2 implementation) reads it: same count, type and QoS
    from rosbags.rosbag2 import Reader

    with Reader(bag) as r:
        (con,) = r.connections
        assert (con.topic, con.msgtype, con.msgcount) == ("/gt/signals", SIG, 2990)
        got = [store.deserialize_cdr(raw, SIG).sample_index for _, _, raw in r.messages()]
        assert con.ext.offered_qos_profiles[0].depth == DEFAULT_QOS.depth
    assert got == ks


def test_reads_a_bag_written_by_rosbags(store, tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer

    path = tmp_path / "rb"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/gt/signals", SIG, typestore=store)
        conn2 = w.add_connection("/gt/ident/valve_health", VH, typestore=store)
        for k in range(500):
            w.write(conn, k * 100_000_000, _signals(store, k, 1000.0 + k * 0.1, unit="U7"))
        T = store.types["builtin_interfaces/msg/Time"]
        H = store.types["std_msgs/msg/Header"]
        for j in range(3):
            m = store.types[VH](header=H(stamp=T(sec=j, nanosec=0), frame_id=""), window_start=j, window_end=j + 9,
                                v=np.linspace(0, 1, 5 + j), u=np.linspace(0, 100, 5 + j), delta_psi=np.zeros(5 + j),
                                band=np.full(5 + j, 0.01), confidence=0.99, max_abs_delta_psi=0.1 * j, argmax_v=0.5,
                                argmax_u=50.0, tau=0.02, min_detectable=0.02, exceeds_tau=bool(j), significant=bool(j),
                                converged=True, iterations=7, fit_pct=90.0, verdict=j, reason="r" * j,
                                trend_status="forecast" if j else "", trend_reason="t" * j, trend_rate_per_day=1e-4 * j,
                                trend_rate_se_per_day=1e-5, crossing_time=100.0 + j, crossing_lower=np.nan,
                                crossing_upper=np.inf, trend_level=0.9, trend_windows=4 * j, trend_start=0.0,
                                located_crossing_time=np.nan, forecast_t=np.linspace(0, 1, 2 * j),
                                forecast_mean=np.zeros(2 * j), forecast_lower=np.zeros(2 * j),
                                forecast_upper=np.zeros(2 * j), history_t=np.arange(j, dtype=float),
                                history_max_abs=np.full(j, 0.01))
            w.write(conn2, j, bytes(store.serialize_cdr(m, VH)))
        conn3 = w.add_connection("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", typestore=store)
        DS, KV = store.types["diagnostic_msgs/msg/DiagnosticStatus"], store.types["diagnostic_msgs/msg/KeyValue"]
        for j in range(4):                                                    # nested sequences of varying length
            st = [DS(level=1, name=f"s{i}", message="m" * i, hardware_id="h",
                     values=[KV(key="k", value="v" * i)] * i) for i in range(j)]
            m = store.types["diagnostic_msgs/msg/DiagnosticArray"](header=H(stamp=T(sec=10 + j, nanosec=5), frame_id=""),
                                                                   status=st)
            w.write(conn3, 10 + j, bytes(store.serialize_cdr(m, "diagnostic_msgs/msg/DiagnosticArray")))
    c = read_bag(path)
    s = c.stream("/gt/signals")
    assert s.unit == "U7" and len(s) == 500 and len(s.segments()) == 1
    np.testing.assert_allclose(s.t, 1000.0 + 0.1 * np.arange(500), atol=1e-6)
    np.testing.assert_array_equal(s.signal("t5_k"), 800.0 + np.arange(500))
    vh = c.stream("/gt/ident/valve_health")                                   # variable-length arrays + strings
    np.testing.assert_allclose(vh.signal("max_abs_delta_psi"), [0.0, 0.1, 0.2])
    np.testing.assert_array_equal(vh.signal("verdict"), [0, 1, 2])
    np.testing.assert_array_equal(vh.signal("window_end"), [9, 10, 11])
    np.testing.assert_array_equal(vh.signal("trend_windows"), [0, 4, 8])             # after more sequences
    np.testing.assert_array_equal(vh.signal("crossing_time"), [100.0, 101.0, 102.0])
    np.testing.assert_array_equal(vh.signal("crossing_upper"), [np.inf] * 3)
    dg = c.stream("/diagnostics")
    assert sorted(dg.fields) == ["header.stamp.nanosec", "header.stamp.sec"]     # scalars inside sequences skipped
    np.testing.assert_allclose(dg.t, 10 + np.arange(4) + 5e-9)


def test_units_with_different_frame_ids_and_duplicates(store, tmp_path):
    with BagWriter(tmp_path / "u") as w:
        w.add_topic(_spec())
        for k in range(200):
            for unit in ("U1", "unit_two"):
                w.write("/gt/signals", k, _signals(store, k, k * 0.1, unit=unit, value=k + (0 if unit == "U1" else 0.5)))
        w.write("/gt/signals", 999, _signals(store, 5, 0.5, unit="U1", value=5))   # exact duplicate
    c = read_bag(tmp_path / "u")
    a, b = c.stream("/gt/signals", "U1"), c.stream("/gt/signals", "unit_two")
    assert len(a) == len(b) == 200 and a.duplicates_dropped == 1
    np.testing.assert_array_equal(b.signal("t5_k"), 800.5 + np.arange(200))
    with pytest.raises(BagError, match="name one"):
        c.stream("/gt/signals")


def _chunk_table(path: Path):
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    return sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)


def test_truncated_file_recovers_every_complete_chunk(store, tmp_path):
    bag = _write(tmp_path / "t", store, range(4000), chunk_size=4096)
    f = next(bag.glob("*.mcap"))
    chunks = _chunk_table(f)
    cut_chunk = chunks[len(chunks) // 2]
    cut = cut_chunk.chunk_start_offset + cut_chunk.chunk_length // 2
    complete = [c for c in chunks if c.chunk_start_offset + c.chunk_length <= cut]
    data = f.read_bytes()
    f.write_bytes(data[:cut])
    (bag / "metadata.yaml").unlink()                                           # as after kill -9 before the first write
    c = read_bag(bag)
    s = c.stream("/gt/signals")
    n_expect = sum(1 for k in range(4000) if k * 1e8 <= complete[-1].message_end_time)
    assert len(s) == n_expect and np.all(np.diff(s.index) == 1) and s.index[0] == 0
    (loss,) = c.losses
    assert "truncated" in loss.reason and loss.offset == cut_chunk.chunk_start_offset
    assert (loss.start_ns, loss.end_ns) == (cut_chunk.message_start_time, cut_chunk.message_end_time)
    assert any("rebuilt" in n for n in c.notes)
    # cut inside a record header, and a file without footer: still read, loss said
    f.write_bytes(data[:complete[-1].chunk_start_offset + complete[-1].chunk_length + 3])
    c2 = read_bag(bag)
    assert len(c2.stream("/gt/signals")) >= n_expect and "record header" in c2.losses[0].reason


def test_corrupt_chunk_is_skipped_and_reported(store, tmp_path):
    bag = _write(tmp_path / "c", store, range(3000), chunk_size=4096)
    f = next(bag.glob("*.mcap"))
    chunks = _chunk_table(f)
    bad = chunks[3]
    data = bytearray(f.read_bytes())
    mid = bad.chunk_start_offset + bad.chunk_length // 2
    data[mid:mid + 64] = bytes(64)
    f.write_bytes(bytes(data))
    c = read_bag(bag)
    s = c.stream("/gt/signals")
    lost = [k for k in range(3000) if bad.message_start_time <= k * 1e8 <= bad.message_end_time]
    assert len(s) == 3000 - len(lost)
    assert not set(lost) & set(s.index.tolist())
    assert len(s.segments()) == 2                                              # the hole is a gap
    (loss,) = c.losses
    assert "corrupt chunk" in loss.reason and (loss.start_ns, loss.end_ns) == (bad.message_start_time, bad.message_end_time)
    # metadata counts 3000: the difference is the reported loss, not "stale metadata"
    assert any("in the losses" in n for n in c.notes) and not any("stale" in n for n in c.notes), c.notes
    # damaged record framing (a garbage op code): re-synchronised at the next chunk
    data2 = bytearray(f.read_bytes())
    data2[chunks[5].chunk_start_offset] = 0xEE
    f.write_bytes(bytes(data2))
    c3 = read_bag(bag)
    assert any("unreadable bytes" in x.reason for x in c3.losses)
    assert len(c3.stream("/gt/signals")) < len(s) and len(c3.stream("/gt/signals")) > 2000


def test_not_an_mcap_and_missing_bags(tmp_path):
    d = tmp_path / "junk"
    d.mkdir()
    (d / "junk_0.mcap").write_bytes(b"\x00" * 100)
    with pytest.raises(CorruptBagError, match="magic"):
        read_bag(d)
    (d / "junk_0.mcap").write_bytes(b"")
    with pytest.raises(CorruptBagError, match="not an MCAP"):
        read_bag(d)
    with pytest.raises(BagError, match="no such bag"):
        read_bag(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match="no .mcap"):
        read_bag(tmp_path / "empty")


def test_unknown_types_are_refused_clearly(store, tmp_path):
    with BagWriter(tmp_path / "x") as w:
        w.add_topic(_spec())
        w.add_topic(TopicSpec("/weird", "pkg/msg/Weird", (), definition="pkg/Missing inner\n"))
        w.add_topic(TopicSpec("/latched", VH, (LATCHED,), definition=message_definition(VH, PREFIXES)))
        w.write("/gt/signals", 1, _signals(store, 0, 0.0))
        w.write("/weird", 2, b"\x00\x01\x00\x00" + bytes(8))
    c = read_bag(tmp_path / "x")
    assert "/weird" in c.skipped and "no definition" in c.skipped["/weird"]
    assert len(c.stream("/gt/signals")) == 1
    with pytest.raises(UnknownTypeError, match="pkg/Missing"):
        read_bag(tmp_path / "x", topics=["/weird"])
    with pytest.raises(BagError, match="no topic"):
        read_bag(tmp_path / "x", topics=["/nope"])
    topics, losses, _ = scan_bag(tmp_path / "x")
    assert topics["/latched"].offered_qos[0].durability == "transient_local" and not losses
    with pytest.raises(UnknownTypeError, match="unsupported field type"):
        parse_schema("a/msg/B", "float64[ x\n")


def test_schema_text_has_dependencies_in_rosbag2_format():
    text = message_definition(SIG, PREFIXES)
    assert text.startswith((MSG / "TurbineSignals.msg").read_text().rstrip("\n"))
    assert "\n" + "=" * 80 + "\nMSG: std_msgs/Header\n" in text
    assert "\nMSG: builtin_interfaces/Time\n" in text
    mt = parse_schema(SIG, text)
    assert [f.name for f in mt.fields][:3] == ["header", "sample_index", "sample_period_s"]
    assert set(mt.deps) == {"std_msgs/Header", "builtin_interfaces/Time"}
    with pytest.raises(FileNotFoundError):
        message_definition("gt_interfaces/msg/Nope", PREFIXES)


def test_writer_refuses_bad_use(tmp_path, store):
    bag = _write(tmp_path / "w", store, range(3))
    with pytest.raises(FileExistsError):
        BagWriter(bag)
    w = BagWriter(tmp_path / "w2")
    with pytest.raises(KeyError):
        w.write("/gt/signals", 0, b"")
    w.add_topic(_spec())
    with pytest.raises(ValueError, match="already recorded"):
        w.add_topic(_spec(typ=VH))
    w.close()
    with pytest.raises(ValueError, match="closed"):
        w.write("/gt/signals", 0, b"")
    with pytest.raises(ValueError):
        BagWriter(tmp_path / "w3", chunk_size=0)
    assert sorted(p.name for p in (tmp_path / "w2").iterdir()) == ["metadata.yaml", "w2_0.mcap"]


def test_damaged_length_in_a_finished_file_and_undecodable_messages(store, tmp_path):
    bag = _write(tmp_path / "L", store, range(3000), chunk_size=4096)
    f = next(bag.glob("*.mcap"))
    chunks = _chunk_table(f)
    data = bytearray(f.read_bytes())
    off = chunks[2].chunk_start_offset
    data[off + 1:off + 9] = (2**40).to_bytes(8, "little")                 # absurd record length, file still finished
    f.write_bytes(bytes(data))
    c = read_bag(bag)
    s = c.stream("/gt/signals")
    assert any("unreadable bytes" in x.reason for x in c.losses), c.report()
    after = [k for k in range(3000) if k * 1e8 >= chunks[3].message_start_time]
    assert set(after) <= set(s.index.tolist())                              # everything after the damage is back
    with BagWriter(tmp_path / "short") as w:
        w.add_topic(_spec())
        w.write("/gt/signals", 0, _signals(store, 0, 0.0))
        w.write("/gt/signals", 1, _signals(store, 1, 0.1)[:40])            # cut inside the message
        w.write("/gt/signals", 2, _signals(store, 2, 0.2))
    c2 = read_bag(tmp_path / "short")
    np.testing.assert_array_equal(c2.stream("/gt/signals").index, [0, 2])
    assert any("do not parse" in n for n in c2.notes)


def test_stream_messages_merges_split_files_in_log_time_order(tmp_path):
    from bag_craft import channel, chunk, f64_message, message, schema, write

    from gt_ident.bag.reader import index_bag, stream_messages

    head = (schema(1, "p/msg/X", "float64 x\n"), channel(1, 1, "/a"), channel(2, 1, "/b"))
    rng = np.random.default_rng(3)
    times = {f: sorted(rng.choice(10_000, 300, replace=False).tolist()) for f in ("m_0", "m_1", "m_2")}
    for f, ts in times.items():
        cid = 1 if f != "m_1" else 2
        # chunks of 20 messages in time order, as writers do; the three files overlap in time
        parts = [chunk(b"".join(message(cid, t, f64_message(t)) for t in ts[i:i + 20]), ts[i], ts[min(i + 19, len(ts) - 1)],
                       "zstd") for i in range(0, len(ts), 20)]
        write(tmp_path / "m" / f"{f}.mcap", *head, *parts)
    ix = index_bag(tmp_path / "m")
    got = [(m.log_time_ns, m.topic) for m in stream_messages(ix)]
    want = sorted((t, "/b" if f == "m_1" else "/a") for f, ts in times.items() for t in ts)
    assert [t for t, _ in got] == [t for t, _ in want] and len(got) == 900
    assert sorted(got) == want
    only_b = [m.log_time_ns for m in stream_messages(ix, ["/b"], start_ns=2000, end_ns=8000)]
    assert only_b == [t for t in times["m_1"] if 2000 <= t <= 8000]
