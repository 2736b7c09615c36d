"""Benchmark of the archive reader: decoded samples per second.

    python tests/bench/bench_archive_read.py      (from the repo root; no ROS needed)

Writes a bag of ``N_MSG`` TurbineSignals messages (10 Hz, noisy values, zstd chunks of 64 KiB, split into
files of 16 MiB; serialized with rosbags), then reads it with `gt_ident.bag.reader.read_bag` (parse,
decompress, CRC check, CDR decode of every numeric field, sort, gap split) and, for comparison, with the
mcap library's reader + rosbags' CDR deserializer.  Last stdout line, one JSON object:
``samples_per_s`` (numeric values decoded per wall second: messages x numeric fields; goal >= 1e6),
``signal_samples_per_s`` (only the 12 measured float64 signals), ``messages_per_s``, the baseline's
``baseline_messages_per_s``, and bytes per message on disk.
"""
from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[2]
for p in (ROOT / "gt_ident", ROOT / "gt_sim"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

import numpy as np  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

from gt_ident.bag.reader import read_bag  # noqa: E402
from gt_ident.bag.format import DEFAULT_QOS, BagWriter, TopicSpec, message_definition  # noqa: E402

N_MSG = 300_000
SIG = "gt_interfaces/msg/TurbineSignals"
PREFIXES = [ROOT / "ros2_ws" / "install" / "gt_interfaces", ROOT / ".venv"]
SIGNALS = ["load_fraction", "n_gp_pct", "speed_ref_pct", "t5_k", "t5_ref_k", "p2_kpa", "fuel_demand_pct",
           "vigv_cmd_deg", "load_power_mw", "lube_oil_pressure_kpa", "t_brg23_k", "t_gpthrust_k"]


def make_bag(folder: Path) -> Path:
    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg((ROOT / "gt_interfaces/msg/TurbineSignals.msg").read_text(), SIG))
    T, H, S = ts.types["builtin_interfaces/msg/Time"], ts.types["std_msgs/msg/Header"], ts.types[SIG]
    rng = np.random.default_rng(0)
    vals = 100.0 + rng.normal(size=(N_MSG, len(SIGNALS)))
    with BagWriter(folder, chunk_size=64 * 1024, max_bytes=16 * 2**20, metadata_period_s=0) as w:
        w.add_topic(TopicSpec("/gt/signals", SIG, (DEFAULT_QOS,), definition=message_definition(SIG, PREFIXES)))
        for k in range(N_MSG):
            sec, nsec = divmod(k * 100_000_000, 1_000_000_000)
            m = S(header=H(stamp=T(sec=sec, nanosec=nsec), frame_id="unit1"), sample_index=k, sample_period_s=0.1,
                  **dict(zip(SIGNALS, vals[k].tolist())))
            w.write("/gt/signals", k * 100_000_000, bytes(ts.serialize_cdr(m, SIG)))
    return folder


def baseline(folder: Path, limit: int) -> float:
    """mcap's reader + rosbags deserialization, messages per second (first ``limit`` messages)."""
    from mcap.reader import make_reader

    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg((ROOT / "gt_interfaces/msg/TurbineSignals.msg").read_text(), SIG))
    t0 = time.perf_counter()
    n = 0
    for f in sorted(folder.glob("*.mcap")):
        with open(f, "rb") as fh:
            for _, _, msg in make_reader(fh).iter_messages():
                m = ts.deserialize_cdr(msg.data, SIG)
                _ = [getattr(m, s) for s in SIGNALS]
                n += 1
                if n >= limit:
                    return n / (time.perf_counter() - t0)
    return n / (time.perf_counter() - t0)


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        bag = make_bag(Path(tmp) / "bench")
        t_write = time.perf_counter() - t0
        size = sum(f.stat().st_size for f in bag.glob("*.mcap"))
        best = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            c = read_bag(bag)
            s = c.stream("/gt/signals", "unit1")
            segs = s.segments()
            best = min(best, time.perf_counter() - t0)
        assert len(s) == N_MSG and len(segs) == 1 and not c.losses, c.report()
        n_fields = len(s.fields)
        base = baseline(bag, 50_000)
        out = {"samples_per_s": round(N_MSG * n_fields / best), "signal_samples_per_s": round(N_MSG * len(SIGNALS) / best),
               "messages_per_s": round(N_MSG / best), "numeric_fields_per_msg": n_fields, "messages": N_MSG,
               "files": len(list(bag.glob("*.mcap"))), "read_s": round(best, 3), "bytes_per_msg": round(size / N_MSG, 1),
               "write_s_incl_rosbags_serialize": round(t_write, 2), "baseline_messages_per_s": round(base),
               "speedup_vs_baseline": round(N_MSG / best / base, 1), "goal_samples_per_s": 1e6}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
