"""Hand-made MCAP bytes for hostile-bag tests: records built field by field (no library in between), so
a test can put exactly the damage it wants where it wants it."""
from __future__ import annotations

import struct
import zlib
from pathlib import Path

MAGIC = b"\x89MCAP0\r\n"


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
