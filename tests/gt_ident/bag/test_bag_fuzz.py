"""Seeded fuzz test of the reader: mutated MCAP files and mutated metadata.yaml.

Every case must end in a result or a `BagError` (no other exception), within a time bound (no hang),
with bounded memory, and without opening any file outside the bag folder (a decoy bag sits next to
it and mutated metadata points at it).  ``GT_FUZZ_CASES`` (default 1000, about 1.5 min) and ``GT_FUZZ_SEED`` set the
size and seed; the test prints its count of cases.
"""
from __future__ import annotations

import os
import resource
import shutil
import signal
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from bag_craft import SIG, channel, chunk, counting_sample, f64_message, message, schema, signals_typestore, write

from gt_ident.bag.errors import BagError
from gt_ident.bag.format import DEFAULT_QOS, BagWriter, TopicSpec, message_definition
from gt_ident.bag.reader import index_bag, read_bag, stream_messages

ROOT = Path(__file__).resolve().parents[3]
PREFIXES = [ROOT / "ros2_ws" / "install" / "gt_interfaces", ROOT / ".venv"]
CASES = int(os.environ.get("GT_FUZZ_CASES", "1000"))
SEED = int(os.environ.get("GT_FUZZ_SEED", "16"))
CASE_TIMEOUT_S = 10.0
_EXTREME = [0, 1, 2**31, 2**32 - 1, 2**63 - 1, 2**63, 2**64 - 1]
_WATCH: dict[str, object] = {"root": None, "bag": None, "bad": [], "on": False}


def _audit(event: str, args: tuple) -> None:
    if event == "open" and _WATCH["on"] and isinstance(args[0], (str, bytes, os.PathLike)):
        p = os.path.realpath(os.fsdecode(args[0]))
        if p.startswith(_WATCH["root"]) and not p.startswith(_WATCH["bag"]):
            _WATCH["bad"].append(p)


def _signals_bag(folder: Path, compression: str, n: int = 240) -> Path:
    ts = signals_typestore()
    with BagWriter(folder, chunk_size=2048, max_bytes=12_000, compression=compression, metadata_period_s=0) as w:
        w.add_topic(TopicSpec("/gt/signals", SIG, (DEFAULT_QOS,), definition=message_definition(SIG, PREFIXES)))
        w.add_topic(TopicSpec("/x", "p/msg/X", (DEFAULT_QOS,), definition="float64 x\nstring s\nint32[] v\n"))
        for k in range(n):
            w.write("/gt/signals", k * 100_000_000, counting_sample(ts, k))
            if k % 3 == 0:
                w.write("/x", k * 100_000_000 + 1, f64_message(k) + b"\x02\x00\x00\x00a\x00\x00\x00\x01\x00\x00\x00\x07\x00\x00\x00")
    return folder


def _crafted(folder: Path) -> Path:
    text = "p/A[3] a\n" + f"{'=' * 80}\nMSG: p/A\nfloat64 y\nstring s\n"
    write(folder / f"{folder.name}_0.mcap", schema(1, "p/msg/X", "float64 x\n"), schema(2, "p/msg/N", text),
          channel(1, 1, "/x", {"offered_qos_profiles": "- history: keep_last\n  depth: 5\n"}), channel(2, 2, "/n"),
          chunk(b"".join(message(1, k, f64_message(k)) for k in range(20)), 0, 19, "zstd"),
          chunk(b"".join(message(2, k, b"\x00\x01\x00\x00" + bytes(60)) for k in range(20, 30)), 20, 29, "lz4"),
          *(message(1, k, f64_message(k)) for k in range(30, 40)), finish=True)
    return folder


def _mutate_bytes(data: bytearray, rng: np.random.Generator) -> bytearray:
    n = len(data)
    op = rng.integers(7)
    at = int(rng.integers(8, n)) if n > 8 else 0
    if op == 0:                                   # flip a few bytes
        for _ in range(int(rng.integers(1, 17))):
            data[int(rng.integers(n))] ^= int(rng.integers(1, 256))
    elif op == 1:                                 # truncate
        del data[at:]
    elif op == 2:                                 # an extreme u64 / u32 (lengths, times, counts)
        v = int(rng.choice(_EXTREME)) if rng.random() < 0.7 else int(rng.integers(0, 2**63))
        width = 8 if rng.random() < 0.6 else 4
        data[at:at + width] = (v % (1 << (8 * width))).to_bytes(width, "little")
    elif op == 3:                                 # insert garbage
        data[at:at] = rng.integers(0, 256, int(rng.integers(1, 64))).astype(np.uint8).tobytes()
    elif op == 4:                                 # duplicate a slice
        b = int(rng.integers(at, n + 1))
        data[b:b] = data[at:b]
    elif op == 5:                                 # zero a range
        b = min(n, at + int(rng.integers(1, 512)))
        data[at:b] = bytes(b - at)
    else:                                         # a record opcode / length byte
        data[at] = int(rng.choice([0x00, 0x02, 0x05, 0x06, 0x0F, 0x10, 0xFF]))
    return data


def _junk(rng: np.random.Generator, depth: int = 0):
    k = int(rng.integers(9 if depth < 6 else 7))
    if k == 7:
        return [_junk(rng, depth + 1) for _ in range(int(rng.integers(0, 4)))]
    if k == 8:
        return {str(rng.integers(5)): _junk(rng, depth + 1)}
    return [None, True, int(rng.choice(_EXTREME)) * (1 if rng.random() < 0.5 else -1), float("nan"),
            "../outside/outside_0.mcap", "/etc/hostname", "x" * int(rng.integers(0, 300))][k]


def _mutate_meta(meta: dict, rng: np.random.Generator) -> str:
    info = meta["rosbag2_bagfile_information"]
    op = rng.integers(5)
    if op == 0:
        info[str(rng.choice(list(info)))] = _junk(rng)
    elif op == 1:
        paths = list(info["relative_file_paths"])
        paths.insert(int(rng.integers(len(paths) + 1)), str(rng.choice(
            ["../outside/outside_0.mcap", "../../outside/outside_0.mcap", "link.mcap", "sub/../../outside/outside_0.mcap"])))
        info["relative_file_paths"] = paths
    elif op == 2 and info["topics_with_message_count"]:
        t = info["topics_with_message_count"][int(rng.integers(len(info["topics_with_message_count"])))]
        tm = t["topic_metadata"]
        tm[str(rng.choice(list(tm)))] = _junk(rng)
        t["message_count"] = _junk(rng)
    elif op == 3:
        d = int(rng.integers(1, 3000))
        return "rosbag2_bagfile_information: " + "[" * d + "]" * d
    else:
        text = yaml.safe_dump(meta)
        cut = int(rng.integers(len(text)))
        return text[:cut] + str(_junk(rng)) + text[cut + int(rng.integers(0, 40)):]
    return yaml.safe_dump(meta)


def _alarm(signum, frame):  # noqa: ARG001
    raise TimeoutError("reader did not finish in time")


def _run_case(bag: Path) -> str:
    try:
        ix = index_bag(bag)
        n = sum(1 for _ in stream_messages(ix))
        c = read_bag(bag)
        assert n == ix.message_count, (n, ix.message_count)
        assert sum(t.message_count for t in c.topics.values()) == n
        return "read"
    except BagError:
        return "BagError"


@pytest.mark.skipif(sys.platform != "linux", reason="uses SIGALRM and /proc")
def test_fuzzed_bags_give_a_result_or_a_bag_error(tmp_path, capsys):
    import lz4.frame  # noqa: F401 - imported now: the audit hook must only see the reader's opens
    import zstandard  # noqa: F401

    bases = [_signals_bag(tmp_path / "base_z", "zstd"), _signals_bag(tmp_path / "base_l", "lz4"),
             _signals_bag(tmp_path / "base_n", "none"), _crafted(tmp_path / "base_c")]
    _signals_bag(tmp_path / "outside", "zstd", n=30)                        # a decoy next to the bag
    work = tmp_path / "case"
    _WATCH.update(root=str(tmp_path.resolve()), bag=str(work.resolve()) + os.sep)
    sys.addaudithook(_audit)
    rng = np.random.default_rng(SEED)
    outcomes: dict[str, int] = {}
    failures: list[str] = []
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    old = signal.signal(signal.SIGALRM, _alarm)
    try:
        for case in range(CASES):
            base = bases[case % len(bases)]
            shutil.rmtree(work, ignore_errors=True)
            shutil.copytree(base, work)
            files = sorted(work.glob("*.mcap"))
            if rng.random() < 0.25:
                (work / "link.mcap").symlink_to(tmp_path / "outside" / "outside_0.mcap")
            kind = rng.integers(3)
            if kind in (0, 2):
                f = files[int(rng.integers(len(files)))]
                data = bytearray(f.read_bytes())
                for _ in range(int(rng.integers(1, 4))):
                    data = _mutate_bytes(data, rng)
                f.write_bytes(bytes(data))
            if kind in (1, 2) and (work / "metadata.yaml").exists():
                meta = yaml.safe_load((work / "metadata.yaml").read_text())
                (work / "metadata.yaml").write_text(_mutate_meta(meta, rng))
            signal.setitimer(signal.ITIMER_REAL, CASE_TIMEOUT_S)
            _WATCH["on"] = True
            try:
                got = _run_case(work)
            except Exception as exc:  # noqa: BLE001 - any other exception is what the fuzz test hunts
                got = f"{type(exc).__name__}"
                failures.append(f"case {case} (seed {SEED}, base {base.name}): {type(exc).__name__}: {exc}")
                shutil.copytree(work, tmp_path / f"failed_{case}")
            finally:
                _WATCH["on"] = False
                signal.setitimer(signal.ITIMER_REAL, 0)
            outcomes[got] = outcomes.get(got, 0) + 1
    finally:
        signal.signal(signal.SIGALRM, old)
        _WATCH["on"] = False
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) / 1024
    line = f"bag fuzz: {CASES} cases (seed {SEED}): {outcomes}; peak RSS grew {grown_mb:.0f} MB"
    with capsys.disabled():                       # shown even when pytest captures output
        print("\n" + line)
    assert not failures, "\n".join(failures[:20])
    assert not _WATCH["bad"], f"opened outside the bag: {sorted(set(_WATCH['bad']))[:5]}"
    assert outcomes.get("read", 0) > CASES // 4 and outcomes.get("BagError", 0) > 0   # both outcomes exercised
    assert grown_mb < 500
