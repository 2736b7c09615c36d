"""MCAP record scanning (core, no rclpy), tolerant of crash-cut and damaged files, safe on hostile ones.

`scan_file` walks one MCAP file front to back without its summary and yields the messages one chunk
(or one un-chunked message) at a time, so memory is bounded by one chunk whatever the file's length;
the pages of the memory map already read are handed back to the OS as it goes.  What it cannot read
is recorded in `FileScan.losses` and reading goes on:

* a file cut short: everything up to the last complete record; the tail is one `Loss` (with the chunk's
  time range when its header survived);
* a chunk that does not decode (CRC mismatch, bad compression, records inside that do not parse): that
  chunk is lost; a record whose framing is damaged: the bytes up to the next chunk whose header frames
  exactly (compression name, records length) are lost;
* a Schema / Channel record that does not parse (non-UTF-8 names, too short): that record is lost;
* a message with a log time >= 2**63 ns: skipped and counted.

Bounds (`Limits`): a chunk may decompress to at most ``max_chunk_bytes`` and all chunks of a file
together to ``max(max_inflation * file size, max_chunk_bytes)`` (a "zip bomb" is refused, and time stays
linear in the file size); a record outside chunks is read only up to ``max_record_bytes``; chunks inside
chunks are refused.  Only `BagError` subclasses leave this module.
"""
from __future__ import annotations

import mmap
import stat
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

from gt_ident.bag.errors import BagError, CorruptBagError, Loss

__all__ = ["Limits", "FileScan", "Batch", "scan_file", "MAGIC", "MAX_LOG_TIME"]

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_DATA_END = 0x0F
_MAX_OP = 0x0F
MAX_LOG_TIME = (1 << 63) - 1
_U32, _U64 = struct.Struct("<I"), struct.Struct("<Q")
_REC = struct.Struct("<BQ")
_MSG_HEAD = struct.Struct("<HIQQ")
_MSG_FULL = struct.Struct("<BQHIQQ")        # record header + message header
_CHUNK_HEAD = struct.Struct("<QQQI")
_COMPRESSIONS = (b"", b"zstd", b"lz4")
_RELEASE = 16 << 20          # hand mapped pages back every this many bytes


@dataclass(frozen=True)
class Limits:
    """Resource bounds for reading untrusted bags."""

    max_chunk_bytes: int = 256 << 20        # one chunk, decompressed
    max_inflation: int = 1000               # all decompressed bytes of a file / its size
    max_record_bytes: int = 256 << 20       # one record outside chunks
    max_metadata_bytes: int = 16 << 20      # metadata.yaml
    max_qos_bytes: int = 64 << 10           # offered_qos_profiles YAML of one channel


DEFAULT_LIMITS = Limits()


@dataclass
class FileScan:
    """What one pass over a file found so far."""

    file: str
    size: int = 0
    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)     # id -> name, encoding, data
    channels: dict[int, tuple[str, int, str, dict]] = field(default_factory=dict)  # id -> topic, schema, enc, meta
    losses: list[Loss] = field(default_factory=list)
    complete: bool = False                 # reached DataEnd / Footer
    inflated: int = 0                      # decompressed bytes so far
    late: int = 0                          # messages skipped for a log time >= 2**63


@dataclass(frozen=True)
class Batch:
    """The messages of one chunk (or one un-chunked message) in file order: (channel, log time, publish
    time, data, sequence); ``start_ns`` the chunk header's start time (or the message's)."""

    start_ns: int
    messages: list[tuple[int, int, int, bytes, int]]


def _sized(buf, pos: int, end: int, prefix: struct.Struct, short: str, beyond: str) -> tuple[int, int]:
    """The field after the length ``prefix`` (`_U32` / `_U64`) at ``pos``: its (start, stop), both within
    ``end``; BagError ``short`` when the prefix does not fit, ``beyond`` when the field does not."""
    if pos + prefix.size > end:
        raise BagError(short)
    start = pos + prefix.size
    stop = start + prefix.unpack_from(buf, pos)[0]
    if stop > end:
        raise BagError(beyond)
    return start, stop


def _string(buf, pos: int, end: int) -> tuple[str, int]:
    start, stop = _sized(buf, pos, end, _U32, "string length beyond record", "string beyond record")
    try:
        return bytes(buf[start:stop]).decode("utf-8"), stop
    except UnicodeDecodeError as exc:
        raise BagError(f"string is not UTF-8 ({exc.reason})") from None


def _check_regular(path: Path) -> int:
    try:
        st = path.stat()
    except OSError as exc:
        raise BagError(f"{path}: cannot read ({exc.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        raise BagError(f"{path}: not a regular file")
    return st.st_size


def scan_file(path: Path, scan: FileScan, limits: Limits = DEFAULT_LIMITS) -> Iterator[Batch]:
    """Yield the messages of one MCAP file chunk by chunk; schemas, channels and losses go to ``scan``."""
    size = _check_regular(path)
    scan.size = size
    if size < len(MAGIC):
        raise CorruptBagError(f"{path}: {size} bytes, not an MCAP file")
    try:
        fh = open(path, "rb")  # noqa: SIM115 - closed in finally below
    except OSError as exc:
        raise BagError(f"{path}: cannot open ({exc.strerror})") from None
    try:
        buf = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
        try:
            if buf[:8] != MAGIC:
                raise CorruptBagError(f"{path}: no MCAP magic (not an MCAP file)")
            yield from _file_records(buf, size, scan, limits)
        finally:
            buf.close()
    finally:
        fh.close()
    if scan.late:
        scan.losses.append(Loss(scan.file, 0, 0, f"{scan.late} message(s) with a log time >= 2**63 ns skipped"))
    if not scan.complete and not any("truncated" in loss.reason for loss in scan.losses):
        scan.losses.append(Loss(scan.file, size, 0, "no data-end/footer record: the writer did not finish "
                                "(crash or kill); read up to the last complete record"))


def _release(buf, upto: int, done: int) -> int:
    """Drop the mapped pages below ``upto`` from this process (they were read); returns the new mark."""
    page = mmap.PAGESIZE
    upto -= upto % page
    if upto - done >= _RELEASE and hasattr(buf, "madvise") and hasattr(mmap, "MADV_DONTNEED"):
        buf.madvise(mmap.MADV_DONTNEED, done, upto - done)
        return upto
    return done


def _file_records(buf, end: int, scan: FileScan, limits: Limits) -> Iterator[Batch]:
    # a file that ends with the magic was finished: a record running past the end is damage, not truncation
    finished = end >= 16 and buf[end - 8:end] == MAGIC
    pos, released = 8, 0
    while pos < end:
        released = _release(buf, pos, released)
        if pos + 9 > end:
            scan.losses.append(Loss(scan.file, pos, end - pos, "file ends inside a record header (truncated)"))
            return
        op, length = _REC.unpack_from(buf, pos)
        body = pos + 9
        if op == 0 or op > _MAX_OP or length > end - body:
            if 0 < op <= _MAX_OP and length > end - body and not finished:
                what = "chunk" if op == OP_CHUNK else f"record (op {op:#x})"
                scan.losses.append(Loss(scan.file, pos, end - pos, f"file ends inside a {what} of {length} bytes "
                                        "(truncated)", *_chunk_times(buf, body, end, op)))
                return
            nxt = _resync(buf, pos + 1, end)
            scan.losses.append(Loss(scan.file, pos, nxt - pos, f"unreadable bytes (bad record op {op:#x}, length {length})"))
            pos = nxt
            continue
        rec_end = body + length
        if op in (OP_DATA_END, OP_FOOTER):
            scan.complete = True
            return
        if length > limits.max_record_bytes and op != OP_CHUNK:
            scan.losses.append(Loss(scan.file, pos, length + 9, f"record (op {op:#x}) of {length} bytes exceeds the "
                                    f"limit of {limits.max_record_bytes}"))
        elif op == OP_CHUNK:
            batch = _chunk(buf, body, rec_end, scan, limits)
            if batch is not None and batch.messages:
                yield batch
        elif op in (OP_MESSAGE, OP_SCHEMA, OP_CHANNEL):
            try:
                got = _plain_record(buf, op, body, rec_end, scan)
            except BagError as exc:
                scan.losses.append(Loss(scan.file, pos, length + 9, f"unreadable record (op {op:#x}): {exc}"))
                got = None
            if got is not None:
                yield Batch(got[1], [got])
        pos = rec_end


def _plain_record(buf, op: int, body: int, rec_end: int, scan: FileScan) -> tuple[int, int, int, bytes, int] | None:
    """A Message (returned), Schema or Channel record (stored in ``scan``); BagError when it does not parse."""
    if op == OP_MESSAGE:
        if rec_end - body < _MSG_HEAD.size:
            raise BagError("message record too short")
        chan, seq, lt, pt = _MSG_HEAD.unpack_from(buf, body)
        if lt > MAX_LOG_TIME:
            scan.late += 1
            return None
        return chan, lt, pt, bytes(buf[body + _MSG_HEAD.size:rec_end]), seq
    if op == OP_SCHEMA:
        if rec_end - body < 2:
            raise BagError("schema record too short")
        sid = struct.unpack_from("<H", buf, body)[0]
        name, p = _string(buf, body + 2, rec_end)
        enc, p = _string(buf, p, rec_end)
        start, stop = _sized(buf, p, rec_end, _U32, "schema record too short", "schema data beyond record")
        scan.schemas[sid] = (name, enc, bytes(buf[start:stop]))
        return None
    if rec_end - body < 4:
        raise BagError("channel record too short")
    cid, sid = struct.unpack_from("<HH", buf, body)
    topic, p = _string(buf, body + 4, rec_end)
    enc, p = _string(buf, p, rec_end)
    p, mend = _sized(buf, p, rec_end, _U32, "channel record too short", "channel metadata beyond record")
    meta: dict[str, str] = {}
    while p < mend:
        k, p = _string(buf, p, mend)
        v, p = _string(buf, p, mend)
        meta[k] = v
    scan.channels[cid] = (topic, sid, enc, meta)
    return None


def _chunk_times(buf, body: int, end: int, op: int) -> tuple[int | None, int | None]:
    if op == OP_CHUNK and body + 16 <= end:
        a, b = struct.unpack_from("<QQ", buf, body)
        return int(a), int(b)
    return None, None


def _decompress(kind: str, data, size: int) -> bytes:
    """Decompress at most ``size + 1`` bytes (more is an error the caller sees as a length mismatch)."""
    if kind == "":
        return bytes(data)
    if kind == "zstd":
        import zstandard

        reader = zstandard.ZstdDecompressor().stream_reader(bytes(data), read_across_frames=True)
        parts, got = [], 0
        while got <= size:
            b = reader.read(size + 1 - got)
            if not b:
                break
            parts.append(b)
            got += len(b)
        return b"".join(parts)
    if kind == "lz4":
        import lz4.frame

        return lz4.frame.LZ4FrameDecompressor().decompress(bytes(data), max_length=size + 1)
    raise BagError(f"unknown chunk compression {kind!r}")


def _chunk(buf, body: int, rec_end: int, scan: FileScan, limits: Limits) -> Batch | None:
    t0, t1 = _chunk_times(buf, body, rec_end, OP_CHUNK)
    try:
        data, t0 = _chunk_data(buf, body, rec_end, scan, limits)
        got: list[tuple[int, int, int, bytes, int]] = []
        _chunk_records(data, scan, got)
    except Exception as exc:  # noqa: BLE001 - any decoding failure of one chunk loses that chunk only
        scan.losses.append(Loss(scan.file, body - 9, rec_end - body + 9, f"corrupt chunk: {exc}", t0, t1))
        return None
    return Batch(t0, got)


def _chunk_data(buf, body: int, rec_end: int, scan: FileScan, limits: Limits) -> tuple[bytes, int]:
    if body + _CHUNK_HEAD.size > rec_end:
        raise BagError("chunk header beyond record")
    t0, _t1, usize, crc = _CHUNK_HEAD.unpack_from(buf, body)
    comp, p = _string(buf, body + _CHUNK_HEAD.size, rec_end)
    p, stop = _sized(buf, p, rec_end, _U64, "chunk header beyond record", "chunk records beyond the chunk")
    budget = max(limits.max_inflation * max(scan.size, 1), limits.max_chunk_bytes) - scan.inflated
    if usize > min(limits.max_chunk_bytes, budget):
        raise BagError(f"chunk claims {usize} decompressed bytes (limit {min(limits.max_chunk_bytes, budget)})")
    with memoryview(buf) as mv:
        data = _decompress(comp, mv[p:stop], usize)
    scan.inflated += len(data)
    if len(data) != usize:
        raise BagError(f"chunk decompressed to {'more than ' if len(data) > usize else ''}{len(data)} bytes, "
                       f"header says {usize}")
    if crc and zlib.crc32(data) != crc:
        raise BagError("chunk CRC mismatch")
    return data, t0


def _chunk_records(data: bytes, scan: FileScan, got: list) -> None:
    """The records of a decompressed chunk (strict: any problem raises and loses the whole chunk)."""
    pos, end = 0, len(data)
    local = FileScan(scan.file)
    rec, msg, limit, late = _REC.unpack_from, _MSG_FULL.unpack_from, MAX_LOG_TIME, 0
    append = got.append
    while pos < end:
        if pos + 9 > end:
            raise BagError("chunk records end inside a record header")
        op, length = rec(data, pos)
        body = pos + 9
        rec_end = body + length
        if rec_end > end:
            raise BagError(f"bad record (op {op:#x}, length {length}) inside a chunk")
        if op == OP_MESSAGE:                      # the hot path: inline
            if length < _MSG_HEAD.size:
                raise BagError("message record too short")
            _, _, chan, seq, lt, pt = msg(data, pos)
            if lt > limit:
                late += 1
            else:
                append((chan, lt, pt, data[body + _MSG_HEAD.size:rec_end], seq))
        elif op in (OP_SCHEMA, OP_CHANNEL):
            _plain_record(data, op, body, rec_end, local)
        else:
            raise BagError(f"bad record (op {op:#x}, length {length}) inside a chunk")
        pos = rec_end
    scan.schemas.update(local.schemas)
    scan.channels.update(local.channels)
    scan.late += late


def _resync(buf, pos: int, end: int) -> int:
    """Next offset >= pos where a chunk record whose header frames exactly starts (or end)."""
    head = 9 + _CHUNK_HEAD.size
    while True:
        pos = buf.find(b"\x06", pos, end)
        if pos < 0 or pos + head + 4 > end:
            return end
        length = _U64.unpack_from(buf, pos + 1)[0]
        if _CHUNK_HEAD.size + 12 <= length <= end - pos - 9:
            t0, t1, usize, _ = _CHUNK_HEAD.unpack_from(buf, pos + 9)
            clen = _U32.unpack_from(buf, pos + head)[0]
            if t0 <= t1 and clen in (0, 3, 4) and pos + head + 4 + clen + 8 <= end:
                comp = bytes(buf[pos + head + 4:pos + head + 4 + clen])
                rlen = _U64.unpack_from(buf, pos + head + 4 + clen)[0]
                if comp in _COMPRESSIONS and rlen == length - _CHUNK_HEAD.size - 4 - clen - 8:
                    return pos
        pos += 1
