"""Hand-made MCAP bytes for hostile-bag tests: records built field by field (no library in between), so
a test can put exactly the damage it wants where it wants it; and the TurbineSignals samples the bag writer's
tests write (`signals_typestore`, `counting_sample`)."""
from __future__ import annotations

import struct
import zlib
from pathlib import Path
from typing import Any

MAGIC = b"\x89MCAP0\r\n"
ROOT = Path(__file__).resolve().parents[2]
SIG = "gt_interfaces/msg/TurbineSignals"


def s(text: str | bytes) -> bytes:
    b = text.encode() if isinstance(text, str) else text
    return struct.pack("<I", len(b)) + b


def rec(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def header() -> bytes:
    return rec(0x01, s("ros2") + s("craft"))


def schema(sid: int, name: str | bytes, text: str | bytes, enc: str = "ros2msg") -> bytes:
    data = text.encode() if isinstance(text, str) else text
    return rec(0x03, struct.pack("<H", sid) + s(name) + s(enc) + struct.pack("<I", len(data)) + data)


def channel(cid: int, sid: int, topic: str, meta: dict[str, str] | None = None) -> bytes:
    m = b"".join(s(k) + s(v) for k, v in (meta or {}).items())
    return rec(0x04, struct.pack("<HH", cid, sid) + s(topic) + s("cdr") + struct.pack("<I", len(m)) + m)


def message(cid: int, log_time: int, data: bytes, seq: int = 0) -> bytes:
    return rec(0x05, struct.pack("<HIQQ", cid, seq, log_time, log_time) + data)


def chunk(records: bytes, t0: int, t1: int, compression: str = "", usize: int | None = None,
          crc: int | None = None) -> bytes:
    if compression == "zstd":
        import zstandard

        payload = zstandard.ZstdCompressor().compress(records)
    elif compression == "lz4":
        import lz4.frame

        payload = lz4.frame.compress(records)
    else:
        payload = records
    size = len(records) if usize is None else usize
    c = zlib.crc32(records) if crc is None else crc
    return rec(0x06, struct.pack("<QQQI", t0, t1, size, c) + s(compression) + struct.pack("<Q", len(payload)) + payload)


def footer() -> bytes:
    return rec(0x0F, struct.pack("<I", 0)) + rec(0x02, struct.pack("<QQI", 0, 0, 0)) + MAGIC


def f64_message(value: float, le: bool = True) -> bytes:
    """CDR of a type ``float64 x``."""
    return (b"\x00\x01\x00\x00" + struct.pack("<d", value)) if le else (b"\x00\x00\x00\x00" + struct.pack(">d", value))


def write(path: Path, *parts: bytes, finish: bool = True) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(MAGIC + header() + b"".join(parts) + (footer() if finish else b""))
    return path


def signals_typestore() -> Any:
    """A rosbags typestore (ROS 2 Jazzy) with gt_interfaces' TurbineSignals registered."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg((ROOT / "gt_interfaces/msg/TurbineSignals.msg").read_text(), SIG))
    return ts


def counting_sample(ts: Any, k: int) -> bytes:
    """The CDR bytes of sample ``k`` of a 10 Hz stream of unit1: stamped k/10 s, load fraction 0.5,
    n_gp_pct = k, every other signal 0."""
    T, H, S = ts.types["builtin_interfaces/msg/Time"], ts.types["std_msgs/msg/Header"], ts.types[SIG]
    sec, nsec = divmod(k * 100_000_000, 1_000_000_000)
    m = S(header=H(stamp=T(sec=sec, nanosec=nsec), frame_id="unit1"), sample_index=k, sample_period_s=0.1,
          load_fraction=0.5, n_gp_pct=float(k), speed_ref_pct=0.0, t5_k=0.0, t5_ref_k=0.0, p2_kpa=0.0,
          fuel_demand_pct=0.0, vigv_cmd_deg=0.0, load_power_mw=0.0, lube_oil_pressure_kpa=0.0,
          t_brg23_k=0.0, t_gpthrust_k=0.0)
    return bytes(ts.serialize_cdr(m, SIG))
