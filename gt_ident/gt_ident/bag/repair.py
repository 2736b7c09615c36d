"""`gt-bag repair` (core, no rclpy): rewrite a crash-cut or damaged bag into a complete one.

Like ``ros2 bag reindex``, but it also rewrites the MCAP files: each file is read front to back by the
tolerant scanner (`gt_ident.bag.records`) and every readable record is written again -- schemas,
channels (ids renumbered, metadata and offered QoS kept), messages with their log time, publish time
and sequence, in file order -- into a new MCAP file with zstd chunks, CRCs, chunk and message indexes,
statistics, a summary and a footer; then a fresh ``metadata.yaml`` (version 9) is written from what
the files hold.  rosbags' ``AnyReader`` and the mcap package's seeking reader open the result.

Nothing readable is dropped; what was not readable is reported (`RepairReport`): the losses of each
file, messages whose Channel record was lost (they cannot be written: no topic), and the difference
to the counts of the old metadata.yaml when it had any.

In place (the default) the repaired files replace the old ones, which are kept as ``<name>.orig``
unless ``backup=False``; with ``output`` a new bag folder is written and the input is not touched.
Only files inside the bag folder are read or written.
"""
from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from gt_ident.bag.errors import BagError, Loss
from gt_ident.bag.format import FileStats, TopicSpec, write_metadata
from gt_ident.bag.reader import _bag_files, _load_metadata, _meta_topics, _qos
from gt_ident.bag.records import DEFAULT_LIMITS, FileScan, Limits, scan_file

__all__ = ["FileRepair", "RepairReport", "repair_bag"]


@dataclass(frozen=True)
class FileRepair:
    """One file: messages written, losses found, messages on channels without a Channel record."""

    name: str
    messages: int
    losses: tuple[Loss, ...]
    orphans: int
    was_complete: bool


@dataclass(frozen=True)
class RepairReport:
    bag: Path
    files: tuple[FileRepair, ...]
    counts: dict[str, int]
    metadata_counts: dict[str, int]          # what the old metadata.yaml said (empty if none / unreadable)

    @property
    def messages(self) -> int:
        return sum(f.messages for f in self.files)

    @property
    def lost_vs_metadata(self) -> dict[str, int]:
        """Per topic, messages the old metadata.yaml counted that the repaired bag does not hold."""
        return {t: n - self.counts.get(t, 0) for t, n in self.metadata_counts.items() if n > self.counts.get(t, 0)}

    def describe(self) -> str:
        lines = [f"repaired {self.bag}: {self.messages} messages in {len(self.files)} file(s)"]
        for f in self.files:
            state = "complete" if f.was_complete and not f.losses else "damaged" if f.was_complete else "not finished"
            lines.append(f"  {f.name}: {f.messages} messages kept ({state})")
            lines += [f"    lost: {x.describe()}" for x in f.losses]
            if f.orphans:
                lines.append(f"    lost: {f.orphans} messages on channels whose Channel record was lost")
        for t, n in sorted(self.lost_vs_metadata.items()):
            lines.append(f"  {t}: {n} of {self.metadata_counts[t]} messages in the old metadata.yaml are gone")
        return "\n".join(lines)


class _FileWriter:
    """Rewrites the readable records of one scanned file (channels registered as they are met)."""

    def __init__(self, path: Path, scan: FileScan, limits: Limits):
        from mcap.writer import CompressionType, Writer

        self._fh = open(path, "wb")  # noqa: SIM115 - closed in finish()
        self.writer = Writer(self._fh, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        self.writer.start(profile="ros2", library="gt_ident.bag.repair")
        self.scan, self.limits = scan, limits
        self.schema_ids: dict[int, int] = {}
        self.channel_ids: dict[int, int] = {}
        self.stats = FileStats(path.name)
        self.orphans = 0
        self.counts: dict[str, int] = {}

    def _channel(self, old: int) -> int | None:
        if old in self.channel_ids:
            return self.channel_ids[old]
        ch = self.scan.channels.get(old)
        if ch is None:
            return None
        topic, sid, enc, meta = ch
        if sid not in self.schema_ids and sid in self.scan.schemas:
            name, senc, data = self.scan.schemas[sid]
            self.schema_ids[sid] = self.writer.register_schema(name=name, encoding=senc, data=data)
        self.channel_ids[old] = self.writer.register_channel(topic=topic, message_encoding=enc,
                                                             schema_id=self.schema_ids.get(sid, 0), metadata=meta)
        return self.channel_ids[old]

    def add(self, chan: int, lt: int, pt: int, data: bytes, seq: int) -> None:
        cid = self._channel(chan)
        if cid is None:
            self.orphans += 1
            return
        self.writer.add_message(cid, log_time=lt, data=data, publish_time=pt, sequence=seq)
        topic = self.scan.channels[chan][0]
        self.counts[topic] = self.counts.get(topic, 0) + 1
        st = self.stats
        st.start_ns = lt if st.count == 0 or lt < st.start_ns else st.start_ns
        st.end_ns = max(st.end_ns, lt)
        st.count += 1

    def finish(self) -> None:
        try:
            self.writer.finish()
        finally:
            self._fh.close()


def _topic_specs(scans: list[FileScan], limits: Limits, meta: dict | None) -> dict[str, TopicSpec]:
    meta_topics = _meta_topics(meta)
    specs: dict[str, TopicSpec] = {}
    for scan in scans:
        for topic, sid, _enc, cmeta in scan.channels.values():
            if topic in specs:
                continue
            sch = scan.schemas.get(sid)
            try:
                qos = _qos(cmeta.get("offered_qos_profiles", ""), limits)
            except ValueError:
                qos = ()
            if not qos and topic in meta_topics:
                try:
                    qos = _qos(meta_topics[topic][0].get("offered_qos_profiles", []), limits)
                except ValueError:
                    qos = ()
            specs[topic] = TopicSpec(topic, sch[0] if sch else "", tuple(qos), str(cmeta.get("topic_type_hash", "")),
                                     definition="")
    return specs


def repair_bag(bag: str | Path, output: str | Path | None = None, backup: bool = True,
               limits: Limits = DEFAULT_LIMITS) -> RepairReport:
    """Rewrite ``bag`` (a bag folder) with summary, footer and a fresh metadata.yaml (see module doc)."""
    src = Path(bag)
    if not src.is_dir():
        raise BagError(f"{src}: not a bag folder (repair needs the folder with its .mcap files)")
    files, _ = _bag_files(src, limits)
    meta = _load_metadata(src, limits)[0]
    dst = Path(output) if output is not None else src / ".gt-bag-repair"
    if dst.exists():
        raise BagError(f"{dst} exists: remove it or choose another output")
    dst.mkdir(parents=True)
    try:
        reports, scans, stats, counts = _rewrite(files, dst, limits)
        specs = _topic_specs(scans, limits, meta)
        write_metadata(dst, specs, counts, stats)
    except BaseException:
        shutil.rmtree(dst, ignore_errors=True)
        raise
    meta_counts = {t: n for t, (_, n) in _meta_topics(meta).items() if n is not None}
    if output is None:
        _swap_in(src, dst, files, backup)
    return RepairReport(Path(output) if output is not None else src, tuple(reports), counts, meta_counts)


def _rewrite(files: list[Path], dst: Path, limits: Limits):
    reports: list[FileRepair] = []
    scans: list[FileScan] = []
    stats: list[FileStats] = []
    counts: dict[str, int] = {}
    for f in files:
        scan = FileScan(f.name)
        w = _FileWriter(dst / f.name, scan, limits)
        try:
            for batch in scan_file(f, scan, limits):
                for m in batch.messages:
                    w.add(*m)
        finally:
            w.finish()
        for t, n in w.counts.items():
            counts[t] = counts.get(t, 0) + n
        reports.append(FileRepair(f.name, w.stats.count, tuple(scan.losses), w.orphans, scan.complete))
        scans.append(scan)
        stats.append(w.stats)
    return reports, scans, stats, counts


def _swap_in(src: Path, tmp: Path, files: list[Path], backup: bool) -> None:
    """Replace the bag's files by the repaired ones (originals kept as ``.orig`` with ``backup``)."""
    for f in files:
        if backup:
            os.replace(f, f.with_name(f.name + ".orig"))
        os.replace(tmp / f.name, f)
    meta = src / "metadata.yaml"
    if meta.exists() and backup:
        os.replace(meta, src / "metadata.yaml.orig")
    os.replace(tmp / "metadata.yaml", meta)
    shutil.rmtree(tmp, ignore_errors=True)
