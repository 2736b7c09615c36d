"""Archive reader (core, no rclpy): rosbag2 MCAP bags -> time-stamped arrays per signal, split at gaps;
and a streaming, log-time ordered message iterator for the player and `gt-bag repair`.

Reads bags written by `gt_ident.bag.recorder` / `BagWriter` and any rosbag2 MCAP bag (profile ``ros2``,
``ros2msg`` schemas, ``cdr`` messages, chunks uncompressed / zstd / lz4).  It parses the MCAP records
itself, front to back, without the summary section (`gt_ident.bag.records`), so it recovers crash-cut
files, corrupt chunks and damaged framing (each reported as a `Loss`), and a missing or stale
``metadata.yaml`` (topics, types, QoS and counts are rebuilt from the MCAP files; differences are
reported in ``notes``).

Untrusted bags: the reader opens only regular files inside the bag folder (``relative_file_paths``
entries with ``..``, absolute paths or symlinks leading out are refused with a note), bounds every
decompressed size (`Limits`), the size and nesting of metadata.yaml and of the channels' QoS YAML,
and the nesting of message types; its time is linear in the file size.  It raises only `BagError`
(with the reason) or skips and reports the damaged part.

Decoding (`gt_ident.bag.cdr`): numeric scalar fields (nested ones flattened with ``.``:
``header.stamp.sec``) become arrays; strings and sequences are stepped over.  A message that does not
parse (or has an unknown CDR encapsulation) is dropped and counted; the rest of its topic is read.

Signals: one `SignalStream` per (topic, unit), the unit being ``header.frame_id`` when the type has a
``std_msgs/Header`` named ``header``.  Time is ``header.stamp`` when there is one, else the log time.
Rows are sorted by (time, sample index); exact duplicates -- the same time and the same message bytes,
as when one message was recorded twice -- are dropped and counted (two different messages with the
same stamp, e.g. `/diagnostics` arrays of two nodes, are both kept).  `SignalStream.segments` splits
at sample-index jumps (a field named ``sample_index``) and at time steps larger than ``gap_factor``
sample periods.

Errors: `BagError` (a ValueError) and its subclasses `UnknownTypeError` (no usable schema / encoding for
a topic that is asked for) and `CorruptBagError` (not an MCAP file, no readable record at all).
"""
from __future__ import annotations

import heapq
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Iterator, Mapping

import numpy as np
import yaml

from gt_ident.bag.cdr import MessageType, decode_messages, parse_schema
from gt_ident.bag.errors import BagError, CorruptBagError, Loss, UnknownTypeError
from gt_ident.bag.format import SPLIT_FILE_RE, QosProfile, parse_qos_profiles, safe_yaml
from gt_ident.bag.records import DEFAULT_LIMITS, MAX_LOG_TIME, FileScan, Limits, scan_file

__all__ = ["BagError", "UnknownTypeError", "CorruptBagError", "Loss", "Limits", "TopicInfo", "RawMessage",
           "FileInfo", "BagIndex", "SignalStream", "BagContents", "MessageType", "parse_schema", "decode_messages",
           "index_bag", "scan_bag", "stream_messages", "iter_messages", "read_bag", "bag_files"]

_YAML_ERRORS = (yaml.YAMLError, ValueError, TypeError, AttributeError, KeyError, OverflowError, RecursionError)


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


@dataclass(frozen=True)
class FileInfo:
    """One MCAP file of a bag as read: first / last log time (None when it holds no message)."""

    path: Path
    start_ns: int | None
    end_ns: int | None
    messages: int
    complete: bool
    nbytes: int


@dataclass(frozen=True)
class BagIndex:
    """What one pass over a bag found (no message data): files, topics, losses, notes."""

    path: str
    files: tuple[FileInfo, ...]
    topics: Mapping[str, TopicInfo]
    losses: tuple[Loss, ...]
    notes: tuple[str, ...]
    limits: Limits = DEFAULT_LIMITS

    @property
    def message_count(self) -> int:
        return sum(f.messages for f in self.files)

    @property
    def start_ns(self) -> int | None:
        s = [f.start_ns for f in self.files if f.start_ns is not None]
        return min(s) if s else None

    @property
    def end_ns(self) -> int | None:
        s = [f.end_ns for f in self.files if f.end_ns is not None]
        return max(s) if s else None


# ------------------------------------------------------------------------------------------------
# bag folder, metadata.yaml (untrusted)
def _inside(folder: Path, p: Path) -> bool:
    try:
        p.resolve().relative_to(folder.resolve())
        return True
    except (ValueError, OSError, RuntimeError):
        return False


def _bag_files(bag: str | Path, limits: Limits) -> tuple[list[Path], list[str]]:
    p = Path(bag)
    if p.is_file():
        return [p], []
    if not p.is_dir():
        raise BagError(f"{p}: no such bag (folder or .mcap file)")
    notes: list[str] = []
    meta, why = _load_metadata(p, limits)
    if why:
        notes.append(why)
    found = [f for f in p.glob("*.mcap") if f.is_file() and _inside(p, f)]
    found.sort(key=lambda f: (int(m.group(1)) if (m := SPLIT_FILE_RE.search(f.name)) else -1, f.name))
    listed: list[Path] = []
    for rel in _meta_list(meta, "relative_file_paths"):
        if not isinstance(rel, str) or not rel or "\x00" in rel:
            notes.append(f"metadata.yaml: relative_file_paths entry {str(rel)[:80]!r} is not a file name (ignored)")
            continue
        f = p / rel
        if Path(rel).is_absolute() or ".." in Path(rel).parts or not _inside(p, f):
            notes.append(f"metadata.yaml: relative_file_paths entry {rel[:80]!r} leads outside the bag (refused)")
        elif f.is_file() and f not in listed:
            listed.append(f)
    files = listed + [f for f in found if f not in listed]
    if not files:
        raise BagError(f"{p}: no .mcap files")
    return files, notes


def bag_files(bag: str | Path, limits: Limits = DEFAULT_LIMITS) -> list[Path]:
    """The MCAP files of a bag folder (metadata order, else split index order) or a single .mcap file;
    only regular files inside the folder."""
    return _bag_files(bag, limits)[0]


def _load_metadata(folder: Path, limits: Limits = DEFAULT_LIMITS) -> tuple[dict | None, str | None]:
    """``rosbag2_bagfile_information`` of metadata.yaml, or (None, why) when missing / unusable."""
    f = folder / "metadata.yaml"
    if not f.exists() and not f.is_symlink():
        return None, "metadata.yaml missing: rebuilt from the MCAP files"
    if not f.is_file() or not _inside(folder, f):
        return None, "metadata.yaml is not a regular file inside the bag (ignored): rebuilt from the MCAP files"
    try:
        if f.stat().st_size > limits.max_metadata_bytes:
            return None, f"metadata.yaml larger than {limits.max_metadata_bytes} bytes (ignored): rebuilt from the MCAP files"
        info = safe_yaml(f.read_bytes())["rosbag2_bagfile_information"]
    except (OSError, UnicodeDecodeError, *_YAML_ERRORS) as exc:
        return None, f"metadata.yaml unreadable ({type(exc).__name__}): rebuilt from the MCAP files"
    if not isinstance(info, dict):
        return None, "metadata.yaml has no rosbag2_bagfile_information mapping: rebuilt from the MCAP files"
    return info, None


def _meta_list(meta: Mapping | None, key: str) -> list:
    v = meta.get(key) if isinstance(meta, Mapping) else None
    return v if isinstance(v, list) else []


def _meta_topics(meta: Mapping | None) -> dict[str, tuple[Mapping, int | None]]:
    """name -> (topic_metadata, message_count) of the well-formed entries."""
    out: dict[str, tuple[Mapping, int | None]] = {}
    for t in _meta_list(meta, "topics_with_message_count"):
        tm = t.get("topic_metadata") if isinstance(t, Mapping) else None
        if not isinstance(tm, Mapping) or not isinstance(tm.get("name"), str):
            continue
        n = t.get("message_count")
        out[tm["name"]] = (tm, n if isinstance(n, int) and not isinstance(n, bool) else None)
    return out


def _qos(value: object, limits: Limits) -> tuple[QosProfile, ...]:
    """Offered QoS profiles from channel metadata / metadata.yaml; ValueError when unusable."""
    if isinstance(value, str) and len(value) > limits.max_qos_bytes:
        raise ValueError(f"offered_qos_profiles longer than {limits.max_qos_bytes} bytes")
    try:
        return parse_qos_profiles(value)
    except _YAML_ERRORS as exc:
        raise ValueError(f"unreadable offered_qos_profiles ({type(exc).__name__})") from None


# ------------------------------------------------------------------------------------------------
# one pass over the files
Visit = Callable[[str, int, int, bytes], None]


@dataclass
class _TopicAcc:
    type: str = ""
    encoding: str = ""
    schema: str | None = None
    schema_encoding: str = ""
    qos: tuple[QosProfile, ...] = ()
    qos_bad: bool = False
    count: int = 0


def _resolve(scan: FileScan, cache: dict[int, str | None], acc: dict[str, _TopicAcc], chan: int) -> str | None:
    topic = cache.get(chan, 0)
    if topic != 0:
        return topic
    ch = scan.channels.get(chan)
    topic = ch[0] if ch else None
    cache[chan] = topic
    if ch is not None and topic not in acc:
        acc[topic] = _TopicAcc()
    return topic


def _pass(bag: str | Path, limits: Limits, visit: Visit | None, want: set[str] | None,
          start_ns: int | None, end_ns: int | None) -> BagIndex:
    """Scan every file once; messages (wanted, in the time range) go to ``visit`` in file order."""
    paths, notes = _bag_files(bag, limits)
    acc: dict[str, _TopicAcc] = {}
    losses: list[Loss] = []
    files: list[FileInfo] = []
    unknown_chan = 0
    for path in paths:
        scan = FileScan(path.name)
        cache: dict[int, str | None] = {}
        lo, hi, n = None, None, 0
        counts: dict[str, int] = {}
        lo_t, hi_t = start_ns if start_ns is not None else 0, end_ns if end_ns is not None else MAX_LOG_TIME
        for batch in scan_file(path, scan, limits):
            for chan, lt, pt, data, _seq in batch.messages:
                topic = cache.get(chan, 0)
                if topic == 0:
                    topic = _resolve(scan, cache, acc, chan)
                if topic is None:
                    unknown_chan += 1
                    continue
                counts[topic] = counts.get(topic, 0) + 1
                if visit is not None and (want is None or topic in want) and lo_t <= lt <= hi_t:
                    visit(topic, lt, pt, data)
            if batch.messages:
                ts = [m[1] for m in batch.messages]
                lo = min(ts) if lo is None else min(lo, min(ts))
                hi = max(ts) if hi is None else max(hi, max(ts))
        for topic, c in counts.items():
            acc[topic].count += c
        n = sum(counts.values())
        losses.extend(scan.losses)
        files.append(FileInfo(path, lo, hi, n, scan.complete, scan.size))
        _merge_channels(scan, acc, limits, notes)
    if unknown_chan:
        losses.append(Loss(str(bag), 0, 0, f"{unknown_chan} messages on channels whose Channel record was lost"))
    if not acc and not any(f.complete for f in files):
        why = "; ".join(x.describe() for x in losses[:3])
        raise CorruptBagError(f"{bag}: nothing readable (no schema, channel or message, no file finished): {why}")
    meta = _load_metadata(Path(bag), limits)[0] if Path(bag).is_dir() else None
    topics = _topic_infos(acc, _meta_topics(meta), limits, notes, bool(losses))
    return BagIndex(str(bag), tuple(files), topics, tuple(losses), tuple(notes), limits)


def _merge_channels(scan: FileScan, acc: dict[str, _TopicAcc], limits: Limits, notes: list[str]) -> None:
    for topic, sid, enc, meta in scan.channels.values():
        d = acc.setdefault(topic, _TopicAcc())
        sch = scan.schemas.get(sid)
        if not d.encoding:
            d.encoding = enc
        if sch and d.schema is None:
            d.type, d.schema_encoding = sch[0], sch[1]
            d.schema = sch[2].decode("utf-8", "replace")
        if not d.qos and not d.qos_bad:
            try:
                d.qos = _qos(meta.get("offered_qos_profiles", ""), limits)
            except ValueError as exc:
                d.qos_bad = True
                notes.append(f"{scan.file}: {topic}: {exc}")


def _topic_infos(acc: Mapping[str, _TopicAcc], meta_topics: Mapping[str, tuple[Mapping, int | None]],
                 limits: Limits, notes: list[str], lossy: bool) -> dict[str, TopicInfo]:
    out: dict[str, TopicInfo] = {}
    for name, d in acc.items():
        qos = d.qos
        if name in meta_topics:
            tm, mcount = meta_topics[name]
            if not qos:
                try:
                    qos = _qos(tm.get("offered_qos_profiles", []), limits)
                except ValueError as exc:
                    notes.append(f"metadata.yaml: {name}: {exc}")
            if mcount is not None and mcount != d.count:
                why = ("the difference is in the losses reported" if lossy and mcount > d.count
                       else "stale metadata")
                notes.append(f"{name}: metadata.yaml says {mcount} messages, the files hold {d.count} readable ({why})")
        enc = d.encoding if d.schema_encoding == "ros2msg" else f"{d.encoding} / schema {d.schema_encoding or 'none'}"
        out[name] = TopicInfo(name, d.type, d.count, tuple(qos), d.schema, enc)
    for name in meta_topics:
        if name not in out:
            notes.append(f"{name[:120]}: in metadata.yaml but no Channel record in the files")
    return out


def index_bag(bag: str | Path, limits: Limits = DEFAULT_LIMITS) -> BagIndex:
    """One pass over a bag without keeping message data: files (time ranges), topics, losses, notes."""
    return _pass(bag, limits, None, None, None, None)


def scan_bag(bag: str | Path, limits: Limits = DEFAULT_LIMITS) -> tuple[dict[str, TopicInfo], list[Loss], list[str]]:
    """Topics (type, count, QoS, schema), losses and notes of a bag, without keeping message data."""
    ix = index_bag(bag, limits)
    return dict(ix.topics), list(ix.losses), list(ix.notes)


# ------------------------------------------------------------------------------------------------
# streaming in log-time order
def _file_stream(path: Path, fi: int, limits: Limits, want: set[str] | None, start_ns: int | None,
                 end_ns: int | None) -> Iterator[tuple[int, int, int, RawMessage]]:
    """One file's messages sorted by log time, holding at most the messages of about two chunks: a
    message is released once the next chunk starts after it (exact for chunks written in time order,
    as rosbag2 and `BagWriter` do)."""
    scan = FileScan(path.name)
    cache: dict[int, str | None] = {}
    heap: list[tuple[int, int, int, RawMessage]] = []
    seq = 0
    for batch in scan_file(path, scan, limits):
        while heap and heap[0][0] <= batch.start_ns:
            yield heapq.heappop(heap)
        for chan, lt, pt, data, _seq in batch.messages:
            ch = cache.get(chan, 0)
            if ch == 0:
                c = scan.channels.get(chan)
                ch = cache[chan] = c[0] if c else None
            if ch is None or (want is not None and ch not in want) or (start_ns is not None and lt < start_ns) \
                    or (end_ns is not None and lt > end_ns):
                continue
            heapq.heappush(heap, (lt, fi, seq, RawMessage(ch, lt, pt, data)))
            seq += 1
    while heap:
        yield heapq.heappop(heap)


def stream_messages(index: BagIndex, topics: Iterable[str] | None = None, start_ns: int | None = None,
                    end_ns: int | None = None) -> Iterator[RawMessage]:
    """Raw messages (CDR bytes) of an indexed bag in log-time order across its split files, filtered by
    topic and log time [start, end]; memory is a few chunks per file open, files are opened only when
    the replay reaches their first log time."""
    want = None if topics is None else set(topics)
    files = sorted((f for f in index.files if f.start_ns is not None), key=lambda f: f.start_ns)
    heap: list = []
    i = 0
    while True:
        while i < len(files) and (not heap or files[i].start_ns <= heap[0][0]):
            gen = _file_stream(files[i].path, i, index.limits, want, start_ns, end_ns)
            first = next(gen, None)
            if first is not None:
                heapq.heappush(heap, (*first[:3], first[3], gen))
            i += 1
        if not heap:
            return
        lt, fi, seq, msg, gen = heapq.heappop(heap)
        yield msg
        nxt = next(gen, None)
        if nxt is not None:
            heapq.heappush(heap, (*nxt[:3], nxt[3], gen))


def iter_messages(bag: str | Path, topics: Iterable[str] | None = None, start_ns: int | None = None,
                  end_ns: int | None = None) -> tuple[dict[str, TopicInfo], list[RawMessage], list[Loss]]:
    """All raw messages in log-time order as a list (small bags; `stream_messages` streams)."""
    ix = index_bag(bag)
    return dict(ix.topics), list(stream_messages(ix, topics, start_ns, end_ns)), list(ix.losses)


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
             end_ns: int | None = None, strict_types: bool = False, limits: Limits = DEFAULT_LIMITS) -> BagContents:
    """Read a bag into `SignalStream` s (see module docstring).

    ``topics`` None reads every topic it can decode; topics asked for by name must exist and be
    decodable, else `BagError` / `UnknownTypeError`.  With ``strict_types`` any undecodable topic raises.
    Losses (truncation, corrupt chunks) never raise when something was readable: see ``losses``.
    """
    asked = None if topics is None else list(topics)
    msgs: dict[str, tuple[list[int], list[bytes]]] = {}

    def keep(topic: str, lt: int, _pt: int, data: bytes) -> None:
        entry = msgs.get(topic)
        if entry is None:
            entry = msgs[topic] = ([], [])
        entry[0].append(lt)
        entry[1].append(data)

    ix = _pass(bag, limits, keep, None if asked is None else set(asked), start_ns, end_ns)
    notes = list(ix.notes)
    if asked is not None:
        missing = [t for t in asked if t not in ix.topics]
        if missing:
            raise BagError(f"{bag}: no topic {missing}; topics: {sorted(ix.topics)}")
    streams: list[SignalStream] = []
    skipped: dict[str, str] = {}
    for name, info in ix.topics.items():
        if asked is not None and name not in asked:
            continue
        try:
            mt = _message_type(info)
        except UnknownTypeError as exc:
            if asked is not None or strict_types:
                raise
            skipped[name] = str(exc)
            continue
        lts, datas = msgs.pop(name, ([], []))
        if datas:
            streams.extend(_topic_streams(str(bag), info, mt, lts, datas, notes))
    return BagContents(str(bag), ix.topics, tuple(streams), ix.losses, tuple(notes), skipped)


def _topic_streams(bag: str, info: TopicInfo, mt: MessageType, lts: list[int], datas: list[bytes],
                   notes: list[str]) -> list[SignalStream]:
    fields, units, order, bad = decode_messages(datas, mt)
    if bad:
        notes.append(f"{info.name}: {len(bad)} message(s) do not parse as {info.type} (dropped)")
    if order.size == 0:
        return []
    lt = np.asarray(lts, dtype=np.int64)[order]
    raw = [datas[i] for i in order.tolist()]
    t = _stamp_seconds(fields)
    if t is None:
        t = lt.astype(np.float64) * 1e-9
    out = []
    for unit in sorted(set(units.tolist())):
        sel = np.nonzero(units == unit)[0]
        out.append(_make_stream(bag, info.name, info.type, unit, t[sel], lt[sel],
                                {k: v[sel] for k, v in fields.items()}, [raw[i] for i in sel.tolist()]))
    return out


def _message_type(info: TopicInfo) -> MessageType:
    if info.schema is None:
        raise UnknownTypeError(f"{info.name}: no schema for type {info.type or '?'} in the bag")
    if info.encoding != "cdr":
        raise UnknownTypeError(f"{info.name}: type {info.type}: encoding {info.encoding!r}, need cdr + ros2msg schema")
    return parse_schema(info.type, info.schema)


def _make_stream(bag: str, topic: str, typ: str, unit: str, t: np.ndarray, lt: np.ndarray,
                 fields: dict[str, np.ndarray], raw: list[bytes]) -> SignalStream:
    idx = fields.get("sample_index")
    key = idx.astype(np.int64) if idx is not None else np.zeros(t.size, dtype=np.int64)
    order = np.lexsort((key, t))          # time first, then sample index; stable otherwise
    keep = np.ones(order.size, dtype=bool)
    ts = t[order]
    shared = np.zeros(order.size, dtype=bool)          # rows whose time another row has too
    if ts.size > 1:
        same = ts[1:] == ts[:-1]
        shared[1:] |= same
        shared[:-1] |= same
    seen: set[tuple[float, bytes]] = set()
    for j in np.nonzero(shared)[0].tolist():
        k = (float(ts[j]), raw[int(order[j])])          # an exact duplicate: same time, same bytes
        if k in seen:
            keep[j] = False
        else:
            seen.add(k)
    order = order[keep]
    fields = {k: v[order] for k, v in fields.items()}
    return SignalStream(bag, topic, typ, unit, t[order], lt[order], fields, int((~keep).sum()))
