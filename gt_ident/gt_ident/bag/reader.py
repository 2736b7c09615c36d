"""Archive reader (core, no rclpy): rosbag2 MCAP bags -> time-stamped arrays per signal, split at gaps.

Reads bags written by `gt_ident.bag.recorder` / `bag_format.BagWriter` and any rosbag2 MCAP bag (profile
``ros2``, ``ros2msg`` schemas, ``cdr`` messages, chunks uncompressed / zstd / lz4).  It parses the MCAP
records itself, front to back, without the summary section, so it recovers:

* a file cut short (kill -9 of the recorder, a copy that stopped): everything up to the last complete
  record; the incomplete tail is reported in `Loss` (bytes and, from the chunk header if it survived,
  the time range);
* a corrupt chunk (CRC mismatch, undecodable compression, garbage): that chunk is reported lost and
  reading resumes at the next record (re-synchronising on the next valid chunk when the record
  framing itself is damaged);
* a missing or stale ``metadata.yaml``: topics, types, QoS and counts are rebuilt from the MCAP files
  (``*.mcap`` in the folder, split index order); differences with the metadata are reported in
  ``BagContents.notes``.

Decoding: CDR (XCDR1, little or big endian) of the message types named in the schemas, parsed from the
``ros2msg`` text (dependencies included).  Numeric scalar fields (nested ones flattened with ``.``:
``header.stamp.sec``) become arrays; strings and sequences are stepped over.  Messages of one topic
whose variable-size parts (strings, sequence lengths) match share one byte layout, and their fields are
cut out of the concatenated bytes with numpy in one go (the fast path); nothing is interpolated.

Signals: one `SignalStream` per (topic, unit), the unit being ``header.frame_id`` when the type has a
``std_msgs/Header`` named ``header``.  Time is ``header.stamp`` when there is one, else the log time.
Rows are sorted by (sample index | time), exact duplicates (same index, same bytes) dropped and counted.
`SignalStream.segments` splits at sample-index jumps (a field named ``sample_index``) and at time steps
larger than ``gap_factor`` sample periods.

Errors: `BagError` (a ValueError) and its subclasses `UnknownTypeError` (no usable schema / encoding for
a topic that is asked for) and `CorruptBagError` (not an MCAP file, no readable record at all).
"""
from __future__ import annotations

import mmap
import re
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np
import yaml

from gt_ident.bag.format import QosProfile, SPLIT_FILE_RE, parse_qos_profiles

__all__ = ["BagError", "UnknownTypeError", "CorruptBagError", "Loss", "TopicInfo", "RawMessage", "SignalStream",
           "BagContents", "MessageType", "parse_schema", "scan_bag", "iter_messages", "read_bag", "bag_files"]

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_DATA_END = 0x0F
_MAX_OP = 0x0F
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_REC = struct.Struct("<BQ")
_MSG_HEAD = struct.Struct("<HIQQ")
_CHUNK_HEAD = struct.Struct("<QQQI")


class BagError(ValueError):
    """A bag (or part of it) cannot be read as asked."""


class UnknownTypeError(BagError):
    """A topic's messages cannot be decoded: no schema, not ros2msg/cdr, or an unknown field type."""


class CorruptBagError(BagError):
    """Nothing readable: not an MCAP file, or damaged before the first record."""


@dataclass(frozen=True)
class Loss:
    """Data that could not be read: ``file``, byte range, why; time range / channel when known."""

    file: str
    offset: int
    nbytes: int
    reason: str
    start_ns: int | None = None
    end_ns: int | None = None

    def describe(self) -> str:
        t = "" if self.start_ns is None else f", log time {self.start_ns * 1e-9:.3f}..{self.end_ns * 1e-9:.3f} s"
        return f"{self.file} @ byte {self.offset} ({self.nbytes} bytes): {self.reason}{t}"


@dataclass(frozen=True)
class TopicInfo:
    name: str
    type: str
    message_count: int
    offered_qos: tuple[QosProfile, ...]
    schema: str | None
    encoding: str


@dataclass(frozen=True)
class RawMessage:
    topic: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


# ------------------------------------------------------------------------------------------------
# ros2msg schema -> CDR layout
_PRIM = {"bool": "?", "byte": "B", "char": "B", "uint8": "B", "int8": "b", "int16": "h", "uint16": "H",
         "int32": "i", "uint32": "I", "int64": "q", "uint64": "Q", "float32": "f", "float64": "d"}
_SIZE = {k: struct.calcsize(v) for k, v in _PRIM.items()}
_NP = {"bool": "u1", "byte": "u1", "char": "u1", "uint8": "u1", "int8": "i1", "int16": "i2", "uint16": "u2",
       "int32": "i4", "uint32": "u4", "int64": "i8", "uint64": "u8", "float32": "f4", "float64": "f8"}


@dataclass(frozen=True)
class _Field:
    name: str
    base: str          # primitive, "string", or pkg/Type
    array: int | None  # None: scalar; -1: unbounded/bounded sequence; n: fixed array


@dataclass(frozen=True)
class MessageType:
    """A parsed message type: ``fields`` in order; ``deps`` the nested types by ``pkg/Type``."""

    name: str
    fields: tuple[_Field, ...]
    deps: Mapping[str, tuple[_Field, ...]]


def _norm(name: str, pkg: str) -> str:
    name = name.strip()
    if name == "Header":
        return "std_msgs/Header"
    if name == "time":
        return "builtin_interfaces/Time"
    if name == "duration":
        return "builtin_interfaces/Duration"
    parts = name.split("/")
    if len(parts) == 3 and parts[1] in ("msg", "srv", "action"):
        return f"{parts[0]}/{parts[2]}"
    if len(parts) == 1:
        return f"{pkg}/{name}"
    return name


def _parse_fields(text: str, pkg: str) -> tuple[_Field, ...]:
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split(None, 2)
        if len(parts) < 2:
            raise UnknownTypeError(f"cannot parse message definition line {line!r}")
        typ, name = parts[0], parts[1]
        if re.match(r"^\w+\s*=", line[len(typ):].strip()):
            continue  # constant
        m = re.fullmatch(r"([A-Za-z0-9_/]+?)(<=\d+)?(\[(<=)?(\d*)\])?", typ)
        if not m:
            raise UnknownTypeError(f"unsupported field type {typ!r}")
        base = m.group(1)
        array = None
        if m.group(3):
            array = int(m.group(5)) if (m.group(5) and not m.group(4)) else -1
        if base not in _PRIM and base not in ("string", "wstring"):
            base = _norm(base, pkg)
        out.append(_Field(name, base, array))
    return tuple(out)


def parse_schema(type_name: str, text: str) -> MessageType:
    """Parse a ``ros2msg`` schema (main .msg text + ``MSG: pkg/Type`` dependency sections)."""
    name = _norm(type_name, "")
    pkg = name.split("/")[0]
    sections = re.split(r"^={10,}\s*$", text, flags=re.M)
    main = _parse_fields(sections[0], pkg)
    deps: dict[str, tuple[_Field, ...]] = {}
    for sec in sections[1:]:
        lines = sec.strip("\n").split("\n", 1)
        head = lines[0].strip()
        if not head.startswith("MSG:"):
            raise UnknownTypeError(f"schema of {type_name}: dependency section without 'MSG:' header")
        dname = _norm(head[4:].strip(), "")
        deps[dname] = _parse_fields(lines[1] if len(lines) > 1 else "", dname.split("/")[0])
    mt = MessageType(name, main, deps)
    _check_resolved(mt, main, set())
    return mt


def _check_resolved(mt: MessageType, fields: Sequence[_Field], stack: set[str]) -> None:
    for f in fields:
        if f.base in _PRIM or f.base in ("string", "wstring"):
            continue
        if f.base not in mt.deps:
            raise UnknownTypeError(f"{mt.name}: field {f.name} has type {f.base} with no definition in the schema")
        if f.base in stack:
            raise UnknownTypeError(f"{mt.name}: recursive type {f.base}")
        _check_resolved(mt, mt.deps[f.base], stack | {f.base})


class _Cursor:
    """Walks one CDR buffer: offsets of numeric scalars, positions and values of length prefixes."""

    __slots__ = ("buf", "pos", "le", "scalars", "prefixes", "strings")

    def __init__(self, buf: bytes, le: bool):
        self.buf, self.pos, self.le = buf, 4, le
        self.scalars: list[tuple[str, str, int]] = []
        self.prefixes: list[tuple[int, int]] = []
        self.strings: dict[str, tuple[int, int]] = {}

    def align(self, n: int) -> None:
        r = (self.pos - 4) % n
        if r:
            self.pos += n - r

    def u32(self) -> int:
        self.align(4)
        if self.pos + 4 > len(self.buf):
            raise BagError("CDR buffer too short")
        v = struct.unpack_from("<I" if self.le else ">I", self.buf, self.pos)[0]
        self.prefixes.append((self.pos, v))
        self.pos += 4
        return v


def _walk(cur: _Cursor, mt: MessageType, fields: Sequence[_Field], prefix: str, record: bool = True) -> None:
    """Step over ``fields``; with ``record`` note the offsets of scalars (never inside sequences / arrays)."""
    for f in fields:
        path = prefix + f.name
        if f.array is None:
            _walk_one(cur, mt, f.base, path, record=record)
        else:
            n = cur.u32() if f.array < 0 else f.array
            if n > len(cur.buf):
                raise BagError(f"CDR sequence length {n} of {path} beyond the buffer")
            if f.base in _PRIM and n:
                sz = _SIZE[f.base]
                cur.align(sz)
                cur.pos += sz * n
            else:
                for _ in range(n):
                    _walk_one(cur, mt, f.base, path, record=False)
        if cur.pos > len(cur.buf):
            raise BagError(f"CDR buffer too short at field {path}")


def _walk_one(cur: _Cursor, mt: MessageType, base: str, path: str, record: bool) -> None:
    if base in _PRIM:
        sz = _SIZE[base]
        cur.align(sz)
        if record:
            cur.scalars.append((path, base, cur.pos))
        cur.pos += sz
    elif base in ("string", "wstring"):
        n = cur.u32()
        if base == "wstring":
            n *= 4
        if record:
            cur.strings[path] = (cur.pos, n)
        cur.pos += n
    else:
        _walk(cur, mt, mt.deps[base], path + ".", record)


@dataclass(frozen=True)
class _Layout:
    length: int
    le: bool
    scalars: tuple[tuple[str, str, int], ...]
    prefixes: tuple[tuple[int, int], ...]
    strings: Mapping[str, tuple[int, int]]


def _layout(buf: bytes, mt: MessageType) -> _Layout:
    if len(buf) < 4:
        raise BagError("CDR message shorter than its encapsulation header")
    kind = buf[1]
    if buf[0] != 0 or kind not in (0, 1):
        raise UnknownTypeError(f"{mt.name}: unsupported CDR encapsulation {buf[:2].hex()} (want CDR_BE / CDR_LE)")
    cur = _Cursor(buf, le=kind == 1)
    _walk(cur, mt, mt.fields, "")
    if cur.pos > len(buf):
        raise BagError("CDR buffer too short")
    return _Layout(len(buf), cur.le, tuple(cur.scalars), tuple(cur.prefixes), dict(cur.strings))


def _decode_group(rows: np.ndarray, lay: _Layout, out: dict[str, list[np.ndarray]], units: list[np.ndarray]) -> None:
    end = "<" if lay.le else ">"
    for path, base, off in lay.scalars:
        sz = _SIZE[base]
        col = np.ascontiguousarray(rows[:, off:off + sz]).view(end + _NP[base]).reshape(-1)
        out.setdefault(path, []).append(col.astype(np.float64) if base != "uint64" and base != "int64" else col.astype(np.int64))
    fid = lay.strings.get("header.frame_id")
    if fid is not None:
        off, n = fid
        raw = np.ascontiguousarray(rows[:, off:off + max(n - 1, 0)])
        units.append(raw.view(f"S{max(n - 1, 1)}").reshape(-1) if n > 1 else np.full(rows.shape[0], b"", dtype="S1"))
    else:
        units.append(np.full(rows.shape[0], b"", dtype="S1"))


def decode_messages(datas: Sequence[bytes], mt: MessageType) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray,
                                                                     list[int]]:
    """Decode CDR messages of one type: (numeric scalar fields, frame_id per message (str), order, bad).

    ``order`` gives, for each output row, the input message it came from (rows are grouped by layout);
    ``bad`` the input messages that do not parse as the type (too short, lengths beyond the buffer)."""
    n = len(datas)
    bad: list[int] = []
    out: dict[str, list[np.ndarray]] = {}
    units: list[np.ndarray] = []
    order: list[np.ndarray] = []
    lengths = np.fromiter((len(d) for d in datas), dtype=np.int64, count=n)
    for length in np.unique(lengths):
        idx = np.nonzero(lengths == length)[0]
        blob = np.frombuffer(b"".join(datas[i] for i in idx), dtype=np.uint8).reshape(idx.size, int(length))
        pending = np.arange(idx.size)
        while pending.size:
            try:
                lay = _layout(bytes(blob[pending[0]]), mt)
            except UnknownTypeError:
                raise
            except (BagError, struct.error):
                bad.append(int(idx[pending[0]]))      # this message does not parse as its type: drop it
                pending = pending[1:]
                continue
            ok = np.ones(pending.size, dtype=bool)
            for off, val in lay.prefixes:
                col = np.ascontiguousarray(blob[pending, off:off + 4]).view("<u4" if lay.le else ">u4").reshape(-1)
                ok &= col == val
            ok &= blob[pending, 1] == blob[pending[0], 1]
            take = pending[ok]
            _decode_group(blob[take], lay, out, units)
            order.append(idx[take])
            pending = pending[~ok]
    if not order:
        return {}, np.zeros(0, dtype=object), np.zeros(0, dtype=np.int64), bad
    fields = {k: np.concatenate(v) for k, v in out.items()}
    unit = np.concatenate([u.astype(object) for u in units])
    unit = np.array([u.decode("utf-8", "replace") if isinstance(u, bytes) else str(u) for u in unit], dtype=object) \
        if unit.size < 4096 else _decode_units(unit)
    return fields, unit, np.concatenate(order), bad


def _decode_units(unit: np.ndarray) -> np.ndarray:
    vals, inv = np.unique(unit, return_inverse=True)
    names = np.array([v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v) for v in vals], dtype=object)
    return names[inv]


# ------------------------------------------------------------------------------------------------
# MCAP records
def _string(buf, pos: int) -> tuple[str, int]:
    n = _U32.unpack_from(buf, pos)[0]
    pos += 4
    if pos + n > len(buf):
        raise BagError("string beyond record")
    return bytes(buf[pos:pos + n]).decode("utf-8"), pos + n


def _decompress(kind: str, data, size: int) -> bytes:
    if kind == "":
        return bytes(data)
    if kind == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(bytes(data), max_output_size=size)
    if kind == "lz4":
        import lz4.frame

        return lz4.frame.decompress(bytes(data))
    raise BagError(f"unknown chunk compression {kind!r}")


@dataclass
class _Scan:
    """What one pass over a file found."""

    file: str
    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)     # id -> name, encoding, data
    channels: dict[int, tuple[str, int, str, dict]] = field(default_factory=dict)  # id -> topic, schema, enc, meta
    losses: list[Loss] = field(default_factory=list)
    complete: bool = False                 # reached DataEnd / Footer


def _records(buf, start: int, end: int, scan: _Scan, visit, file_level: bool) -> int:
    """Parse records in buf[start:end]; returns where parsing stopped."""
    # a file that ends with the magic was finished: a record running past the end is damage, not truncation
    finished = file_level and end >= 16 and buf[end - 8:end] == MAGIC
    pos = start
    while pos < end:
        if pos + 9 > end:
            if file_level:
                scan.losses.append(Loss(scan.file, pos, end - pos, "file ends inside a record header (truncated)"))
            else:
                raise BagError("chunk records end inside a record header")
            return end
        op, length = _REC.unpack_from(buf, pos)
        body = pos + 9
        if op == 0 or op > _MAX_OP or length > end - body:
            if file_level and 0 < op <= _MAX_OP and length > end - body and not finished:
                lost = Loss(scan.file, pos, end - pos, f"file ends inside a {'chunk' if op == OP_CHUNK else f'record (op {op:#x})'}"
                            f" of {length} bytes (truncated)", *_chunk_times(buf, body, end, op))
                scan.losses.append(lost)
                return end
            if not file_level:
                raise BagError(f"bad record (op {op:#x}, length {length}) inside a chunk")
            nxt = _resync(buf, pos + 1, end)
            scan.losses.append(Loss(scan.file, pos, nxt - pos, f"unreadable bytes (bad record op {op:#x}, length {length})"))
            pos = nxt
            continue
        rec_end = body + length
        if op == OP_MESSAGE:
            if length < _MSG_HEAD.size:
                raise BagError("message record too short")
            chan, _seq, lt, pt = _MSG_HEAD.unpack_from(buf, body)
            visit(chan, lt, pt, buf[body + _MSG_HEAD.size:rec_end])
        elif op == OP_CHUNK:
            _chunk(buf, body, rec_end, scan, visit)
        elif op == OP_SCHEMA:
            sid = _U16.unpack_from(buf, body)[0]
            name, p = _string(buf, body + 2)
            enc, p = _string(buf, p)
            n = _U32.unpack_from(buf, p)[0]
            scan.schemas[sid] = (name, enc, bytes(buf[p + 4:p + 4 + n]))
        elif op == OP_CHANNEL:
            cid, sid = struct.unpack_from("<HH", buf, body)
            topic, p = _string(buf, body + 4)
            enc, p = _string(buf, p)
            mlen = _U32.unpack_from(buf, p)[0]
            p += 4
            meta, mend = {}, p + mlen
            while p < mend:
                k, p = _string(buf, p)
                v, p = _string(buf, p)
                meta[k] = v
            scan.channels[cid] = (topic, sid, enc, meta)
        elif op in (OP_DATA_END, OP_FOOTER) and file_level:
            scan.complete = True
            return rec_end
        pos = rec_end
    return pos


def _chunk_times(buf, body: int, end: int, op: int) -> tuple[int | None, int | None]:
    if op == OP_CHUNK and body + 16 <= end:
        a, b = struct.unpack_from("<QQ", buf, body)
        return int(a), int(b)
    return None, None


def _chunk(buf, body: int, rec_end: int, scan: _Scan, visit) -> None:
    try:
        t0, t1, usize, crc = _CHUNK_HEAD.unpack_from(buf, body)
        comp, p = _string(buf, body + _CHUNK_HEAD.size)
        n = _U64.unpack_from(buf, p)[0]
        p += 8
        if p + n > rec_end:
            raise BagError("chunk records beyond the chunk")
        data = _decompress(comp, memoryview(buf)[p:p + n], usize)
        if len(data) != usize:
            raise BagError(f"chunk decompressed to {len(data)} bytes, header says {usize}")
        if crc and zlib.crc32(data) != crc:
            raise BagError("chunk CRC mismatch")
    except Exception as exc:  # noqa: BLE001 - any decoding failure of one chunk loses that chunk only
        t0, t1 = _chunk_times(buf, body, rec_end, OP_CHUNK)
        scan.losses.append(Loss(scan.file, body - 9, rec_end - body + 9, f"corrupt chunk: {exc}", t0, t1))
        return
    # messages are collected first so that a chunk damaged inside (CRC 0) is dropped as a whole
    got: list = []
    try:
        _records(data, 0, len(data), scan, lambda *m: got.append(m), file_level=False)
    except (BagError, struct.error, UnicodeDecodeError) as exc:
        scan.losses.append(Loss(scan.file, body - 9, rec_end - body + 9, f"corrupt chunk content: {exc}", t0, t1))
        return
    for m in got:
        visit(*m)


def _resync(buf, pos: int, end: int) -> int:
    """Next offset >= pos where a chunk record with a sane header starts (or end)."""
    while True:
        pos = buf.find(b"\x06", pos, end)
        if pos < 0 or pos + 9 + _CHUNK_HEAD.size + 12 > end:
            return end
        length = _U64.unpack_from(buf, pos + 1)[0]
        if length <= end - pos - 9 and length > _CHUNK_HEAD.size:
            t0, t1, usize, _ = _CHUNK_HEAD.unpack_from(buf, pos + 9)
            clen = _U32.unpack_from(buf, pos + 9 + _CHUNK_HEAD.size)[0]
            if t0 <= t1 and usize < (1 << 34) and clen in (0, 3, 4):
                return pos
        pos += 1


def _scan_file(path: Path, scan: _Scan, visit) -> None:
    """One pass over an MCAP file; schemas / channels go to ``scan`` as they come, messages to ``visit``."""
    size = path.stat().st_size
    if size < len(MAGIC):
        raise CorruptBagError(f"{path}: {size} bytes, not an MCAP file")
    with open(path, "rb") as fh:
        buf = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
        try:
            if buf[:8] != MAGIC:
                raise CorruptBagError(f"{path}: no MCAP magic (not an MCAP file)")
            _records(buf, 8, size, scan, visit, file_level=True)
        finally:
            buf.close()
    if not scan.complete and not any("truncated" in loss.reason for loss in scan.losses):
        scan.losses.append(Loss(scan.file, size, 0, "no data-end/footer record: the writer did not finish "
                                "(crash or kill); read up to the last complete record"))


# ------------------------------------------------------------------------------------------------
# bags
def bag_files(bag: str | Path) -> list[Path]:
    """The MCAP files of a bag folder (metadata order, else split index order) or a single .mcap file."""
    p = Path(bag)
    if p.is_file():
        return [p]
    if not p.is_dir():
        raise BagError(f"{p}: no such bag (folder or .mcap file)")
    meta = _load_metadata(p)
    files = sorted(p.glob("*.mcap"), key=lambda f: (int(m.group(1)) if (m := SPLIT_FILE_RE.search(f.name)) else -1, f.name))
    if meta is not None:
        listed = [p / f for f in meta.get("relative_file_paths", [])]
        extra = [f for f in files if f not in listed]
        files = [f for f in listed if f.exists()] + extra
    if not files:
        raise BagError(f"{p}: no .mcap files")
    return files


def _load_metadata(folder: Path) -> dict | None:
    f = folder / "metadata.yaml"
    if not f.exists():
        return None
    try:
        info = yaml.safe_load(f.read_text())["rosbag2_bagfile_information"]
        return info if isinstance(info, dict) else None
    except (yaml.YAMLError, KeyError, TypeError):
        return None


@dataclass(frozen=True)
class _Collected:
    topics: dict[str, TopicInfo]
    messages: dict[str, tuple[list[int], list[bytes]]]
    losses: list[Loss]
    notes: list[str]


def _collect(bag: str | Path, topics: Iterable[str] | None, start_ns: int | None, end_ns: int | None,
             keep_data: bool) -> _Collected:
    want = None if topics is None else set(topics)
    msgs: dict[str, tuple[list[int], list[bytes]]] = {}
    infos: dict[str, dict] = {}
    losses: list[Loss] = []
    notes: list[str] = []
    unknown_chan = 0
    for f in bag_files(bag):
        scan_ref: list[_Scan] = []
        state: dict[int, str | None] = {}

        def visit(chan, lt, pt, data, state=state, scan_ref=scan_ref):
            nonlocal unknown_chan
            topic = state.get(chan, 0)
            if topic == 0:
                ch = scan_ref[0].channels.get(chan)
                topic = ch[0] if ch else None
                state[chan] = topic
            if topic is None:
                unknown_chan += 1
                return
            if want is not None and topic not in want:
                return
            if (start_ns is not None and lt < start_ns) or (end_ns is not None and lt > end_ns):
                return
            entry = msgs.get(topic)
            if entry is None:
                entry = msgs[topic] = ([], [])
            entry[0].append(lt)
            if keep_data:
                entry[1].append(bytes(data))

        scan = _Scan(f.name)
        scan_ref.append(scan)
        _scan_file(f, scan, visit)
        losses.extend(scan.losses)
        for cid, (topic, sid, enc, meta) in scan.channels.items():
            sch = scan.schemas.get(sid)
            d = infos.setdefault(topic, {"type": sch[0] if sch else "", "encoding": enc, "schema": None,
                                         "schema_encoding": sch[1] if sch else "", "qos": ()})
            if sch and d["schema"] is None:
                d["schema"] = sch[2].decode("utf-8", "replace")
                d["type"], d["schema_encoding"] = sch[0], sch[1]
            try:
                d["qos"] = d["qos"] or parse_qos_profiles(meta.get("offered_qos_profiles", ""))
            except (ValueError, yaml.YAMLError):
                notes.append(f"{f.name}: unreadable offered_qos_profiles of {topic}")
    if unknown_chan:
        losses.append(Loss(str(bag), 0, 0, f"{unknown_chan} messages on channels whose Channel record was lost"))
    meta = _load_metadata(Path(bag)) if Path(bag).is_dir() else None
    if Path(bag).is_dir() and meta is None:
        notes.append("metadata.yaml missing or unreadable: rebuilt from the MCAP files")
    meta_topics = {}
    if meta is not None:
        for t in meta.get("topics_with_message_count", []) or []:
            tm = t.get("topic_metadata", {})
            meta_topics[tm.get("name")] = (tm, int(t.get("message_count", 0)))
    out: dict[str, TopicInfo] = {}
    for name, d in infos.items():
        n = len(msgs.get(name, ([], []))[0])
        qos = d["qos"]
        if name in meta_topics:
            tm, mcount = meta_topics[name]
            if not qos:
                try:
                    qos = parse_qos_profiles(tm.get("offered_qos_profiles", []))
                except (ValueError, yaml.YAMLError):
                    notes.append(f"metadata.yaml: unreadable offered_qos_profiles of {name}")
            if want is None and start_ns is None and end_ns is None and mcount != n:
                notes.append(f"{name}: metadata.yaml says {mcount} messages, the files hold {n} (stale metadata)")
        enc = d["encoding"] if d["schema_encoding"] == "ros2msg" else f"{d['encoding']} / schema {d['schema_encoding'] or 'none'}"
        out[name] = TopicInfo(name, d["type"], n, tuple(qos), d["schema"], enc)
    for name in meta_topics:
        if name not in out:
            notes.append(f"{name}: in metadata.yaml but no Channel record in the files")
    return _Collected(out, msgs, losses, notes)


def scan_bag(bag: str | Path) -> tuple[dict[str, TopicInfo], list[Loss], list[str]]:
    """Topics (type, count, QoS, schema), losses and notes of a bag, without keeping message data."""
    c = _collect(bag, None, None, None, keep_data=False)
    return c.topics, c.losses, c.notes


def iter_messages(bag: str | Path, topics: Iterable[str] | None = None, start_ns: int | None = None,
                  end_ns: int | None = None) -> tuple[dict[str, TopicInfo], list[RawMessage], list[Loss]]:
    """Raw messages (CDR bytes) in log-time order (stable), filtered by topic and log time [start, end]."""
    c = _collect(bag, topics, start_ns, end_ns, keep_data=True)
    out = [RawMessage(t, lt, lt, d) for t, (lts, ds) in c.messages.items() for lt, d in zip(lts, ds)]
    out.sort(key=lambda m: m.log_time_ns)
    return c.topics, out, c.losses


@dataclass(frozen=True, eq=False)
class SignalStream:
    """One topic of one unit: ``t`` [s] (header stamp, else log time), ``fields`` numeric scalars."""

    bag: str
    topic: str
    type: str
    unit: str
    t: np.ndarray
    log_time_ns: np.ndarray
    fields: Mapping[str, np.ndarray]
    duplicates_dropped: int = 0

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def index(self) -> np.ndarray | None:
        v = self.fields.get("sample_index")
        return None if v is None else v.astype(np.int64)

    @property
    def sample_period_s(self) -> float:
        """From a ``sample_period_s`` field (median), else the median time step (NaN if < 2 rows)."""
        sp = self.fields.get("sample_period_s")
        if sp is not None and sp.size and np.isfinite(np.median(sp)) and np.median(sp) > 0:
            return float(np.median(sp))
        if self.t.size < 2:
            return float("nan")
        d = np.diff(self.t)
        d = d[d > 0]
        return float(np.median(d)) if d.size else float("nan")

    def signal(self, name: str) -> np.ndarray:
        if name not in self.fields:
            raise KeyError(f"{self.topic} ({self.type}) has no numeric field {name!r}; fields: {sorted(self.fields)}")
        return self.fields[name]

    def segments(self, gap_factor: float = 1.5, min_length: int = 1) -> list[slice]:
        """Contiguous stretches: a break where the sample index jumps by != 1 or time steps > gap_factor periods."""
        n = len(self)
        if n == 0:
            return []
        brk = np.zeros(n - 1, dtype=bool)
        idx = self.index
        if idx is not None:
            brk |= np.diff(idx) != 1
        dt = self.sample_period_s
        if np.isfinite(dt) and dt > 0:
            brk |= np.diff(self.t) > gap_factor * dt
        cuts = np.nonzero(brk)[0] + 1
        starts = np.concatenate(([0], cuts))
        ends = np.concatenate((cuts, [n]))
        return [slice(int(a), int(b)) for a, b in zip(starts, ends) if b - a >= min_length]


@dataclass(frozen=True, eq=False)
class BagContents:
    path: str
    topics: Mapping[str, TopicInfo]
    streams: tuple[SignalStream, ...]
    losses: tuple[Loss, ...]
    notes: tuple[str, ...]
    skipped: Mapping[str, str]            # topic -> why it was not decoded

    @property
    def samples(self) -> int:
        """Numeric values read (rows x numeric fields, over all streams)."""
        return int(sum(len(s) * len(s.fields) for s in self.streams))

    def stream(self, topic: str, unit: str | None = None) -> SignalStream:
        got = [s for s in self.streams if s.topic == topic and (unit is None or s.unit == unit)]
        if not got:
            why = self.skipped.get(topic)
            raise BagError(f"{self.path}: no stream {topic}" + (f" unit {unit!r}" if unit is not None else "")
                           + (f" ({why})" if why else ""))
        if len(got) > 1:
            raise BagError(f"{self.path}: {topic} has units {[s.unit for s in got]}; name one")
        return got[0]

    def report(self) -> str:
        lines = [f"{self.path}: {len(self.streams)} streams, {self.samples} samples"]
        lines += [f"  lost: {x.describe()}" for x in self.losses]
        lines += [f"  note: {x}" for x in self.notes]
        lines += [f"  not decoded: {t}: {why}" for t, why in self.skipped.items()]
        return "\n".join(lines)


def _stamp_seconds(fields: Mapping[str, np.ndarray]) -> np.ndarray | None:
    s, ns = fields.get("header.stamp.sec"), fields.get("header.stamp.nanosec")
    if s is None or ns is None:
        return None
    return s.astype(np.float64) + ns.astype(np.float64) * 1e-9


def read_bag(bag: str | Path, topics: Iterable[str] | None = None, start_ns: int | None = None,
             end_ns: int | None = None, strict_types: bool = False) -> BagContents:
    """Read a bag into `SignalStream` s (see module docstring).

    ``topics`` None reads every topic it can decode; topics asked for by name must exist and be
    decodable, else `BagError` / `UnknownTypeError`.  With ``strict_types`` any undecodable topic raises.
    Losses (truncation, corrupt chunks) never raise when something was readable: see ``losses``.
    """
    asked = None if topics is None else list(topics)
    c = _collect(bag, asked, start_ns, end_ns, keep_data=True)
    if asked is not None:
        missing = [t for t in asked if t not in c.topics]
        if missing:
            raise BagError(f"{bag}: no topic {missing}; topics: {sorted(c.topics)}")
    streams: list[SignalStream] = []
    skipped: dict[str, str] = {}
    for name, info in c.topics.items():
        if asked is not None and name not in asked:
            continue
        lts, datas = c.messages.get(name, ([], []))
        try:
            mt = _message_type(info)
        except UnknownTypeError as exc:
            if asked is not None or strict_types:
                raise
            skipped[name] = str(exc)
            continue
        if not datas:
            continue
        fields, units, order, bad = decode_messages(datas, mt)
        if bad:
            c.notes.append(f"{name}: {len(bad)} message(s) do not parse as {info.type} (dropped)")
        lt = np.asarray(lts, dtype=np.int64)[order]
        t = _stamp_seconds(fields)
        if t is None:
            t = lt.astype(np.float64) * 1e-9
        for unit in sorted(set(units.tolist())):
            sel = np.nonzero(units == unit)[0]
            streams.append(_make_stream(str(bag), name, info.type, unit, t[sel], lt[sel],
                                        {k: v[sel] for k, v in fields.items()}))
    return BagContents(str(bag), c.topics, tuple(streams), tuple(c.losses), tuple(c.notes), skipped)


def _message_type(info: TopicInfo) -> MessageType:
    if info.schema is None:
        raise UnknownTypeError(f"{info.name}: no schema for type {info.type or '?'} in the bag")
    if info.encoding != "cdr":
        raise UnknownTypeError(f"{info.name}: type {info.type}: encoding {info.encoding!r}, need cdr + ros2msg schema")
    return parse_schema(info.type, info.schema)


def _make_stream(bag: str, topic: str, typ: str, unit: str, t: np.ndarray, lt: np.ndarray,
                 fields: dict[str, np.ndarray]) -> SignalStream:
    idx = fields.get("sample_index")
    key = idx.astype(np.int64) if idx is not None else np.zeros(t.size, dtype=np.int64)
    order = np.lexsort((key, t))          # time first, then sample index; stable otherwise
    t, lt = t[order], lt[order]
    fields = {k: v[order] for k, v in fields.items()}
    dup = 0
    if t.size > 1:
        same = np.zeros(t.size, dtype=bool)
        eq = t[1:] == t[:-1]
        for v in fields.values():
            a, b = v[1:], v[:-1]
            eq &= ((a == b) | (np.isnan(a) & np.isnan(b))) if v.dtype.kind == "f" else (a == b)
        same[1:] = eq
        if same.any():
            dup = int(same.sum())
            keep = ~same
            t, lt = t[keep], lt[keep]
            fields = {kk: v[keep] for kk, v in fields.items()}
    return SignalStream(bag, topic, typ, unit, t, lt, fields, dup)
