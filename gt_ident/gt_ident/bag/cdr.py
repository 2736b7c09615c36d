"""ros2msg schemas and CDR decoding (core, no rclpy), safe on untrusted schemas and messages.

A schema is the ``ros2msg`` text rosbag2 stores (the type's ``.msg`` then each dependency under a line
of ``=`` and ``MSG: pkg/Type``).  `parse_schema` checks it once: every field type resolved, no
recursive type, nesting at most ``max_depth`` levels (resolved per type, so a schema of ``n`` types
costs ``O(n)`` however often types are reused).  `decode_messages` decodes CDR (XCDR1, little or big
endian): numeric scalar fields (nested ones flattened with ``.``) become arrays; strings and sequences
are stepped over.  Walking one message costs at most ``4 * len(message) + 64`` field visits (a layout
that needs more -- fixed arrays of empty structs -- is refused for that message), so time is linear in
the message size whatever the schema says.  A message that does not parse, or has an unknown
encapsulation, is reported in ``bad``; the others of the topic are still decoded.
"""
from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from gt_ident.bag.errors import BagError, UnknownTypeError

__all__ = ["MessageType", "parse_schema", "decode_messages", "MAX_SCHEMA_BYTES", "MAX_DEPTH"]

MAX_SCHEMA_BYTES = 1 << 20       # a ros2msg text longer than this is refused
MAX_DEPTH = 32                   # nesting levels of message types
_MAX_TYPE_TOKEN = 256

_PRIM = {"bool": "?", "byte": "B", "char": "B", "uint8": "B", "int8": "b", "int16": "h", "uint16": "H",
         "int32": "i", "uint32": "I", "int64": "q", "uint64": "Q", "float32": "f", "float64": "d"}
_SIZE = {k: struct.calcsize(v) for k, v in _PRIM.items()}
_NP = {"bool": "u1", "byte": "u1", "char": "u1", "uint8": "u1", "int8": "i1", "int16": "i2", "uint16": "u2",
       "int32": "i4", "uint32": "u4", "int64": "i8", "uint64": "u8", "float32": "f4", "float64": "f8"}
_TYPE_RE = re.compile(r"([A-Za-z0-9_/]+?)(<=\d+)?(\[(<=)?(\d*)\])?")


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
            raise UnknownTypeError(f"cannot parse message definition line {line[:80]!r}")
        typ, name = parts[0], parts[1]
        if re.match(r"^\w+\s*=", line[len(typ):].strip()):
            continue  # constant
        m = _TYPE_RE.fullmatch(typ) if len(typ) <= _MAX_TYPE_TOKEN else None
        if not m:
            raise UnknownTypeError(f"unsupported field type {typ[:80]!r}")
        base = m.group(1)
        array = None
        if m.group(3):
            array = int(m.group(5)) if (m.group(5) and not m.group(4)) else -1
        if base not in _PRIM and base not in ("string", "wstring"):
            base = _norm(base, pkg)
        out.append(_Field(name, base, array))
    return tuple(out)


def parse_schema(type_name: str, text: str, max_depth: int = MAX_DEPTH) -> MessageType:
    """Parse a ``ros2msg`` schema (main .msg text + ``MSG: pkg/Type`` dependency sections).

    Raises `UnknownTypeError` for an unparsable line, an unresolved or recursive type, nesting deeper
    than ``max_depth`` or a text longer than `MAX_SCHEMA_BYTES`."""
    if len(text) > MAX_SCHEMA_BYTES:
        raise UnknownTypeError(f"schema of {type_name[:80]} has {len(text)} characters (limit {MAX_SCHEMA_BYTES})")
    name = _norm(type_name, "")
    pkg = name.split("/")[0]
    sections = re.split(r"^={10,}\s*$", text, flags=re.M)
    main = _parse_fields(sections[0], pkg)
    deps: dict[str, tuple[_Field, ...]] = {}
    for sec in sections[1:]:
        lines = sec.strip("\n").split("\n", 1)
        head = lines[0].strip()
        if not head.startswith("MSG:"):
            raise UnknownTypeError(f"schema of {type_name[:80]}: dependency section without 'MSG:' header")
        dname = _norm(head[4:].strip(), "")
        deps[dname] = _parse_fields(lines[1] if len(lines) > 1 else "", dname.split("/")[0])
    mt = MessageType(name, main, deps)
    depth: dict[str, int] = {}
    if 1 + _depth(mt, main, depth, ()) > max_depth:
        raise UnknownTypeError(f"{mt.name}: message types nested deeper than {max_depth} levels")
    return mt


def _depth(mt: MessageType, fields: Sequence[_Field], memo: dict[str, int], stack: tuple[str, ...]) -> int:
    """Nesting depth below ``fields`` (each type resolved once: linear in the schema size)."""
    deepest = 0
    for f in fields:
        if f.base in _PRIM or f.base in ("string", "wstring"):
            continue
        if f.base not in mt.deps:
            raise UnknownTypeError(f"{mt.name}: field {f.name} has type {f.base} with no definition in the schema")
        if f.base in stack:
            raise UnknownTypeError(f"{mt.name}: recursive type {f.base}")
        if len(stack) > MAX_DEPTH:
            raise UnknownTypeError(f"{mt.name}: message types nested deeper than {MAX_DEPTH} levels")
        if f.base not in memo:
            memo[f.base] = 1 + _depth(mt, mt.deps[f.base], memo, stack + (f.base,))
        deepest = max(deepest, memo[f.base])
    return deepest


class _Cursor:
    """Walks one CDR buffer: offsets of numeric scalars, positions and values of length prefixes."""

    __slots__ = ("buf", "pos", "le", "scalars", "prefixes", "strings", "budget")

    def __init__(self, buf: bytes, le: bool):
        self.buf, self.pos, self.le = buf, 4, le
        self.scalars: list[tuple[str, str, int]] = []
        self.prefixes: list[tuple[int, int]] = []
        self.strings: dict[str, tuple[int, int]] = {}
        self.budget = 4 * len(buf) + 64

    def step(self) -> None:
        self.budget -= 1
        if self.budget < 0:
            raise BagError("CDR layout needs more field visits than the message has bytes (hostile schema?)")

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
        cur.step()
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
                        break
        if cur.pos > len(cur.buf):
            raise BagError(f"CDR buffer too short at field {path}")


def _walk_one(cur: _Cursor, mt: MessageType, base: str, path: str, record: bool) -> None:
    cur.step()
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
        raise BagError(f"unsupported CDR encapsulation {buf[:2].hex()} (want CDR_BE / CDR_LE)")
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
        out.setdefault(path, []).append(col.astype(np.int64) if base in ("uint64", "int64") else col.astype(np.float64))
    fid = lay.strings.get("header.frame_id")
    if fid is not None:
        off, n = fid
        raw = np.ascontiguousarray(rows[:, off:off + max(n - 1, 0)])
        units.append(raw.view(f"S{max(n - 1, 1)}").reshape(-1) if n > 1 else np.full(rows.shape[0], b"", dtype="S1"))
    else:
        units.append(np.full(rows.shape[0], b"", dtype="S1"))


_MAX_ROUNDS = 32      # layouts of one message length tried with the vectorised test before going one by one


def _same_layout(blob: np.ndarray, rows: np.ndarray, lay: _Layout) -> np.ndarray:
    """Which ``rows`` of ``blob`` share ``lay`` (same encapsulation, same length prefixes)."""
    ok = blob[rows, 0] == 0
    ok &= blob[rows, 1] == (1 if lay.le else 0)
    for off, val in lay.prefixes:
        col = np.ascontiguousarray(blob[rows, off:off + 4]).view("<u4" if lay.le else ">u4").reshape(-1)
        ok &= col == val
    return ok


def _decode_one_by_one(blob: np.ndarray, idx: np.ndarray, rows: np.ndarray, mt: MessageType,
                       out: dict[str, list[np.ndarray]], units: list[np.ndarray], order: list[np.ndarray],
                       bad: list[int]) -> None:
    groups: dict[tuple, tuple[_Layout, list[int]]] = {}
    for r in rows.tolist():
        try:
            lay = _layout(bytes(blob[r]), mt)
        except (BagError, struct.error, RecursionError):
            bad.append(int(idx[r]))
            continue
        key = (lay.le, lay.prefixes)
        groups.setdefault(key, (lay, []))[1].append(r)
    for lay, members in groups.values():
        take = np.asarray(members, dtype=np.int64)
        _decode_group(blob[take], lay, out, units)
        order.append(idx[take])


def decode_messages(datas: Sequence[bytes], mt: MessageType) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray,
                                                                     list[int]]:
    """Decode CDR messages of one type: (numeric scalar fields, frame_id per message (str), order, bad).

    Messages whose variable-size parts (length prefixes) match share one byte layout and are cut out
    of the concatenated bytes with numpy in one go.  ``order`` gives, for each output row, the input
    message it came from (rows are grouped by layout); ``bad`` the input messages that do not parse as
    the type (too short, lengths beyond the buffer, unknown encapsulation, hostile layout)."""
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
        rounds = 0
        while pending.size:
            if rounds == _MAX_ROUNDS:
                # many layouts of one length: one walk per message and a dict (linear, never quadratic)
                _decode_one_by_one(blob, idx, pending, mt, out, units, order, bad)
                break
            rounds += 1
            try:
                lay = _layout(bytes(blob[pending[0]]), mt)
            except (BagError, struct.error, RecursionError):
                bad.append(int(idx[pending[0]]))      # this message does not parse as its type: drop it
                pending = pending[1:]
                continue
            ok = _same_layout(blob, pending, lay)
            take = pending[ok]
            _decode_group(blob[take], lay, out, units)
            order.append(idx[take])
            pending = pending[~ok]
    if not order:
        return {}, np.zeros(0, dtype=object), np.zeros(0, dtype=np.int64), bad
    fields = {k: np.concatenate(v) for k, v in out.items()}
    unit = np.concatenate([u.astype(object) for u in units])
    return fields, _decode_units(unit), np.concatenate(order), bad


def _decode_units(unit: np.ndarray) -> np.ndarray:
    if unit.size == 0:
        return unit
    vals, inv = np.unique(unit, return_inverse=True)
    names = np.array([v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v) for v in vals], dtype=object)
    return names[inv.reshape(-1)]
