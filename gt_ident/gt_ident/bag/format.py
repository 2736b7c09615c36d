"""rosbag2-compatible bag writing (core, no rclpy): MCAP files (profile ``ros2``, ``ros2msg`` schemas with
their dependencies, ``cdr`` messages, zstd chunks) in a bag folder with a ``metadata.yaml`` (version 9).

The layout is what ``ros2 bag record -s mcap`` writes on Jazzy, so ``ros2 bag info`` / ``ros2 bag play``
and rosbags read these bags, and `gt_ident.bag.reader` reads bags written by rosbag2:

* ``<bag>/<bag>_<i>.mcap``: one MCAP file per split; a Schema record per type (name ``pkg/msg/Type``,
  encoding ``ros2msg``, data = the ``.msg`` text followed by every dependency as
  ``====...`` / ``MSG: pkg/Type`` sections), a Channel record per topic (encoding ``cdr``, metadata
  ``offered_qos_profiles`` = the YAML list of the publishers' QoS profiles, ``topic_type_hash``).
* ``<bag>/metadata.yaml``: ``rosbag2_bagfile_information`` version 9 with per-topic counts and QoS,
  per-file start / duration / counts.  Rewritten (atomically) at every split, periodically, and at close.

Crash safety (kill -9): every record the MCAP writer emits goes straight to the OS (no user-space
buffer), and `BagWriter.flush` closes the open chunk; a killed writer loses at most the chunk that was
open, and the reader recovers the rest from files without footer or summary.
"""
from __future__ import annotations

import math
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import yaml

__all__ = ["QosProfile", "LATCHED", "DEFAULT_QOS", "qos_to_dict", "qos_from_dict", "dump_qos_profiles",
           "parse_qos_profiles", "find_msg_file", "message_definition", "BagWriter", "TopicSpec",
           "write_metadata", "SPLIT_FILE_RE", "safe_yaml", "FileStats"]

# rosbag2 spells "infinite" durations like this in its QoS YAML
_INF = {"sec": 9223372036, "nsec": 854775807}   # RMW_DURATION_INFINITE
_ZERO = {"sec": 0, "nsec": 0}
SPLIT_FILE_RE = re.compile(r"_(\d+)\.mcap$")


@dataclass(frozen=True)
class QosProfile:
    """The QoS fields rosbag2 stores per offered publisher (strings as in its YAML)."""

    history: str = "keep_last"          # keep_last | keep_all | system_default | unknown
    depth: int = 10
    reliability: str = "reliable"       # reliable | best_effort | ...
    durability: str = "volatile"        # volatile | transient_local | ...
    liveliness: str = "automatic"
    deadline: Mapping[str, int] = field(default_factory=lambda: dict(_INF))
    lifespan: Mapping[str, int] = field(default_factory=lambda: dict(_INF))
    liveliness_lease_duration: Mapping[str, int] = field(default_factory=lambda: dict(_INF))
    avoid_ros_namespace_conventions: bool = False


DEFAULT_QOS = QosProfile()
LATCHED = QosProfile(depth=1, durability="transient_local")


def qos_to_dict(q: QosProfile) -> dict:
    return {"history": q.history, "depth": int(q.depth), "reliability": q.reliability,
            "durability": q.durability, "deadline": dict(q.deadline), "lifespan": dict(q.lifespan),
            "liveliness": q.liveliness, "liveliness_lease_duration": dict(q.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": bool(q.avoid_ros_namespace_conventions)}


def _duration(v: object) -> dict:
    if isinstance(v, Mapping):
        return {"sec": int(v.get("sec", 0)), "nsec": int(v.get("nsec", 0))}
    return dict(_ZERO)


def _enum(v: object) -> str:
    # rosbag2 versions < 9 stored integers (rmw enums); map the ones that matter
    if isinstance(v, int):
        return {0: "system_default", 1: "reliable", 2: "best_effort"}.get(v, str(v))
    return str(v).lower()


def qos_from_dict(d: Mapping) -> QosProfile:
    """One profile from rosbag2's YAML (v9 strings; older integer enums are mapped where unambiguous)."""
    hist = d.get("history", "keep_last")
    if isinstance(hist, int):
        hist = {0: "system_default", 1: "keep_last", 2: "keep_all"}.get(hist, "unknown")
    dur = d.get("durability", "volatile")
    if isinstance(dur, int):
        dur = {0: "system_default", 1: "transient_local", 2: "volatile"}.get(dur, "unknown")
    return QosProfile(history=str(hist).lower(), depth=int(d.get("depth", 10)), reliability=_enum(d.get("reliability", "reliable")),
                      durability=str(dur).lower(), liveliness=_enum(d.get("liveliness", "automatic")),
                      deadline=_duration(d.get("deadline")), lifespan=_duration(d.get("lifespan")),
                      liveliness_lease_duration=_duration(d.get("liveliness_lease_duration")),
                      avoid_ros_namespace_conventions=bool(d.get("avoid_ros_namespace_conventions", False)))


def dump_qos_profiles(profiles: Sequence[QosProfile]) -> str:
    """The YAML text rosbag2 puts in the MCAP channel metadata ``offered_qos_profiles``."""
    return yaml.safe_dump([qos_to_dict(q) for q in profiles], sort_keys=False).strip() if profiles else "[]"


def safe_yaml(text: str | bytes) -> object:
    """``yaml.safe_load`` with libyaml's C loader when there is one (bounded nesting, fast errors)."""
    return yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))  # noqa: S506 - a safe loader


def parse_qos_profiles(value: object) -> tuple[QosProfile, ...]:
    """Profiles from a YAML string (channel metadata, metadata.yaml < v9) or an already parsed list (v9).

    Raises ValueError (or yaml.YAMLError) when the text is not a list of mappings."""
    if isinstance(value, str):
        value = safe_yaml(value) if value.strip() else []
    if not value:
        return ()
    if not isinstance(value, list):
        raise ValueError(f"offered_qos_profiles must be a list, got {type(value).__name__}")
    if not all(isinstance(d, Mapping) for d in value):
        raise ValueError("offered_qos_profiles must be a list of mappings")
    return tuple(qos_from_dict(d) for d in value)


# -- message definitions ------------------------------------------------------------------------
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
               "uint32", "int64", "uint64", "string", "wstring"}
_SEP = "=" * 80


def _ament_prefixes() -> list[Path]:
    return [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


def find_msg_file(type_name: str, prefixes: Sequence[Path] | None = None) -> Path:
    """``pkg/msg/Type`` (or ``pkg/Type``) -> the ``.msg`` file under ``<prefix>/share/pkg/msg/`` of the ament index."""
    pkg, typ = _split_type(type_name)
    for pre in prefixes if prefixes is not None else _ament_prefixes():
        p = Path(pre) / "share" / pkg / "msg" / f"{typ}.msg"
        if p.is_file():
            return p
    raise FileNotFoundError(f"no {pkg}/msg/{typ}.msg under AMENT_PREFIX_PATH")


def _split_type(name: str) -> tuple[str, str]:
    parts = name.strip().split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise ValueError(f"not a message type name: {name!r} (want pkg/msg/Type)")


def _field_types(text: str, pkg: str) -> list[str]:
    """Non-primitive field types of a .msg text, as ``pkg/Type``."""
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 2 or "=" in parts[1] or (len(parts) > 2 and parts[2].startswith("=")):
            continue  # constant
        base = re.sub(r"\[.*\]$", "", parts[0])
        base = re.sub(r"<=\d+$", "", base)
        if base in _PRIMITIVES:
            continue
        if base == "Header":
            base = "std_msgs/Header"
        if "/" not in base:
            base = f"{pkg}/{base}"
        out.append("/".join(_split_type(base)))
    return out


def message_definition(type_name: str, prefixes: Sequence[Path] | None = None) -> str:
    """The ``ros2msg`` schema text rosbag2 stores: the type's .msg, then each dependency (depth first,
    once) under a line of 80 ``=`` and ``MSG: pkg/Type``."""
    pkg, typ = _split_type(type_name)
    main = find_msg_file(type_name, prefixes).read_text()
    parts = [main.rstrip("\n")]
    seen: set[str] = set()
    stack = list(reversed(_field_types(main, pkg)))
    while stack:
        dep = stack.pop()
        if dep in seen:
            continue
        seen.add(dep)
        dpkg, _ = _split_type(dep)
        text = find_msg_file(dep, prefixes).read_text()
        parts.append(f"{_SEP}\nMSG: {dep}\n{text.rstrip(chr(10))}")
        stack.extend(reversed(_field_types(text, dpkg)))
    return "\n".join(parts) + "\n"


# -- writer -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TopicSpec:
    name: str
    type: str                                  # pkg/msg/Type
    offered_qos: tuple[QosProfile, ...] = ()
    type_hash: str = ""
    definition: str | None = None              # schema text; found in the ament index when None


class _DirectStream:
    """File stream without user-space buffering: every write reaches the OS at once (kill -9 safe).

    Deliberately not an ``io.RawIOBase``: the MCAP writer would wrap that in a BufferedWriter."""

    def __init__(self, path: Path):
        self._f = open(path, "wb", buffering=0)  # noqa: SIM115
        self._pos = 0

    def write(self, b) -> int:  # type: ignore[override]
        mv = memoryview(b)
        while mv:
            n = self._f.write(mv)
            mv = mv[n:]
        self._pos += len(b)
        return len(b)

    def tell(self) -> int:
        return self._pos

    def writable(self) -> bool:
        return True

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self._f.close()


@dataclass
class FileStats:
    """One file of a bag for metadata.yaml: name, first / last log time, message count."""

    path: str
    start_ns: int = -1
    end_ns: int = -1
    count: int = 0


class BagWriter:
    """Write a rosbag2 bag folder of MCAP files (see module docstring).

    ``chunk_size``: bytes of uncompressed records per zstd chunk (small = less lost on a crash);
    ``max_bytes`` / ``max_duration_s``: split into a new file when the current one exceeds either
    (0 = never); ``metadata_period_s``: rewrite metadata.yaml at most this often (wall time) while
    recording.  Topics are added with `add_topic` before their first message.
    """

    def __init__(self, folder: str | Path, chunk_size: int = 64 * 1024, max_bytes: int = 0,
                 max_duration_s: float = 0.0, metadata_period_s: float = 5.0, compression: str = "zstd"):
        from mcap.writer import CompressionType

        self.folder = Path(folder)
        if self.folder.exists() and any(self.folder.iterdir()):
            raise FileExistsError(f"bag folder {self.folder} exists and is not empty")
        if chunk_size <= 0 or max_bytes < 0 or not math.isfinite(max_duration_s) or max_duration_s < 0:
            raise ValueError("chunk_size must be > 0, max_bytes and max_duration_s >= 0")
        self.folder.mkdir(parents=True, exist_ok=True)
        self._compression = {"zstd": CompressionType.ZSTD, "none": CompressionType.NONE,
                             "lz4": CompressionType.LZ4}[compression]
        self.chunk_size = int(chunk_size)
        self.max_bytes = int(max_bytes)
        self.max_duration_ns = int(max_duration_s * 1e9)
        self.metadata_period_s = float(metadata_period_s)
        self._topics: dict[str, TopicSpec] = {}
        self._counts: dict[str, int] = {}
        self._files: list[FileStats] = []
        self._writer = None
        self._stream: _DirectStream | None = None
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self._last_meta = 0.0
        self.closed = False
        self._open_file()

    # files
    def _open_file(self) -> None:
        from mcap.writer import Writer

        name = f"{self.folder.name}_{len(self._files)}.mcap"
        self._stream = _DirectStream(self.folder / name)
        self._writer = Writer(self._stream, chunk_size=self.chunk_size, compression=self._compression)
        self._writer.start(profile="ros2", library="gt_ident.bag.format")
        self._channels = {}
        self._files.append(FileStats(name))
        for spec in self._topics.values():
            self._register(spec)

    def _register(self, spec: TopicSpec) -> None:
        text = spec.definition if spec.definition is not None else message_definition(spec.type)
        sid = self._writer.register_schema(name=spec.type, encoding="ros2msg", data=text.encode())
        meta = {"offered_qos_profiles": dump_qos_profiles(spec.offered_qos), "topic_type_hash": spec.type_hash}
        self._channels[spec.name] = self._writer.register_channel(topic=spec.name, message_encoding="cdr",
                                                                  schema_id=sid, metadata=meta)

    def add_topic(self, spec: TopicSpec) -> None:
        if spec.name in self._topics:
            if self._topics[spec.name].type != spec.type:
                raise ValueError(f"topic {spec.name} already recorded as {self._topics[spec.name].type}")
            return
        _split_type(spec.type)
        self._topics[spec.name] = spec
        self._counts[spec.name] = 0
        self._seq[spec.name] = 0
        self._register(spec)

    @property
    def topics(self) -> Mapping[str, TopicSpec]:
        return dict(self._topics)

    @property
    def counts(self) -> Mapping[str, int]:
        return dict(self._counts)

    def write(self, topic: str, log_time_ns: int, data: bytes, publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message; splits the file first when it is due."""
        if self.closed:
            raise ValueError("bag is closed")
        if topic not in self._channels:
            raise KeyError(f"topic {topic} not added")
        cur = self._files[-1]
        if cur.count and ((self.max_bytes and self._stream.tell() >= self.max_bytes)
                          or (self.max_duration_ns and log_time_ns - cur.start_ns >= self.max_duration_ns)):
            self.split()
            cur = self._files[-1]
        seq = self._seq[topic]
        self._seq[topic] = seq + 1
        self._writer.add_message(self._channels[topic], log_time=int(log_time_ns), data=data,
                                 publish_time=int(log_time_ns if publish_time_ns is None else publish_time_ns),
                                 sequence=seq & 0xFFFFFFFF)
        self._counts[topic] += 1
        if cur.count == 0 or log_time_ns < cur.start_ns:
            cur.start_ns = int(log_time_ns)
        cur.end_ns = max(cur.end_ns, int(log_time_ns))
        cur.count += 1
        now = time.monotonic()
        if self.metadata_period_s > 0 and now - self._last_meta >= self.metadata_period_s:
            self._last_meta = now
            self.write_metadata()

    def flush(self) -> None:
        """Close the open chunk and hand it to the OS (bounded loss on a crash)."""
        if not self.closed:
            self._writer.flush()

    def split(self) -> None:
        self._writer.finish()
        self._stream.close()
        self._open_file()
        self.write_metadata()

    def write_metadata(self) -> Path:
        return write_metadata(self.folder, self._topics, self._counts, self._files)

    def close(self) -> Path:
        if self.closed:
            return self.folder / "metadata.yaml"
        self._writer.finish()
        self._stream.close()
        self.closed = True
        return self.write_metadata()

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_metadata(folder: Path, topics: Mapping[str, TopicSpec], counts: Mapping[str, int],
                   files: Sequence[FileStats]) -> Path:
    """metadata.yaml version 9 (written to a temporary file and renamed: never half-written)."""
    used = [f for f in files if f.count > 0] or list(files[:1])
    starts = [f.start_ns for f in used if f.count > 0]
    ends = [f.end_ns for f in used if f.count > 0]
    start = min(starts) if starts else 0
    end = max(ends) if ends else 0
    info = {
        "version": 9,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": int(end - start)},
        "starting_time": {"nanoseconds_since_epoch": int(start)},
        "message_count": int(sum(counts.values())),
        "topics_with_message_count": [
            {"topic_metadata": {"name": s.name, "type": s.type, "serialization_format": "cdr",
                                "offered_qos_profiles": [qos_to_dict(q) for q in s.offered_qos],
                                "type_description_hash": s.type_hash},
             "message_count": int(counts.get(s.name, 0))}
            for s in topics.values()],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f.path for f in files],
        "files": [{"path": f.path, "starting_time": {"nanoseconds_since_epoch": int(max(f.start_ns, 0))},
                   "duration": {"nanoseconds": int(max(f.end_ns - f.start_ns, 0))}, "message_count": int(f.count)}
                  for f in files],
        "custom_data": None,
        "ros_distro": "jazzy",
    }
    path = Path(folder) / "metadata.yaml"
    tmp = path.with_suffix(".yaml.tmp")
    tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False))
    os.replace(tmp, path)
    return path
