"""``gt-bag``: look at and repair rosbag2 MCAP bags (no ROS needed).

    gt-bag info BAG                 files, duration, topics with types / counts / QoS, what is damaged
    gt-bag repair BAG [-o OUT] [--no-backup]
                                    rewrite a crash-cut or damaged bag with summary, footer and a fresh
                                    metadata.yaml (in place, originals kept as *.orig; or into OUT)

Exit status: 0 done (``info``: also for a damaged but readable bag, the damage is printed), 2 the bag
cannot be read (the reason is printed, no traceback), 1 ``info --strict`` found damage.
"""
from __future__ import annotations

import argparse
import sys
from datetime import datetime, timezone
from typing import Sequence, TextIO

from gt_ident.bag import BagError, BagIndex, index_bag, repair_bag

__all__ = ["main", "format_info"]


def _stamp(ns: int | None) -> str:
    if ns is None:
        return "-"
    try:
        text = datetime.fromtimestamp(ns * 1e-9, tz=timezone.utc).strftime("%b %d %Y %H:%M:%S.%f")[:-3]
    except (OverflowError, OSError, ValueError):
        text = "out of range"
    return f"{text} ({ns * 1e-9:.9f})"


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024
    return f"{n} B"


def format_info(ix: BagIndex) -> str:
    """The ``ros2 bag info`` view of an indexed bag, plus losses and notes."""
    start, end = ix.start_ns, ix.end_ns
    dur = (end - start) * 1e-9 if start is not None and end is not None else 0.0
    lines = [f"Files:             {ix.files[0].path.name}"] + [f"                   {f.path.name}" for f in ix.files[1:]]
    lines += [f"Bag size:          {_size(sum(f.nbytes for f in ix.files))}", "Storage id:        mcap",
              f"Duration:          {dur:.9f}s", f"Start:             {_stamp(start)}", f"End:               {_stamp(end)}",
              f"Messages:          {ix.message_count}"]
    w = max((len(t) for t in ix.topics), default=0)
    for i, (name, t) in enumerate(sorted(ix.topics.items())):
        qos = ", ".join(sorted({f"{q.reliability}/{q.durability}/{q.history}:{q.depth}" for q in t.offered_qos})) or "-"
        head = "Topic information: " if i == 0 else "                   "
        lines.append(f"{head}Topic: {name:<{w}} | Type: {t.type or '?'} | Count: {t.message_count} | "
                     f"Serialization Format: {t.encoding} | QoS: {qos}")
    unfinished = [f.path.name for f in ix.files if not f.complete]
    if unfinished:
        lines.append(f"Not finished:      {', '.join(unfinished)} (no footer: `gt-bag repair` rewrites them)")
    lines += [f"Lost:              {x.describe()}" for x in ix.losses]
    lines += [f"Note:              {x}" for x in ix.notes]
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="gt-bag", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    info = sub.add_parser("info", help="what a bag holds (like `ros2 bag info`), and what is damaged")
    info.add_argument("bag", help="bag folder or .mcap file")
    info.add_argument("--strict", action="store_true", help="exit 1 when anything is lost or not finished")
    rep = sub.add_parser("repair", help="rewrite a crash-cut / damaged bag with summary, footer, metadata.yaml")
    rep.add_argument("bag", help="bag folder")
    rep.add_argument("-o", "--output", default=None, help="write the repaired bag here (a new folder) instead of in place")
    rep.add_argument("--no-backup", action="store_true", help="in place: do not keep the old files as *.orig")
    return ap


def main(argv: Sequence[str] | None = None, out: TextIO | None = None) -> int:
    args = build_parser().parse_args(argv)
    out = out or sys.stdout
    try:
        if args.cmd == "info":
            ix = index_bag(args.bag)
            print(format_info(ix), file=out)
            damaged = bool(ix.losses) or any(not f.complete for f in ix.files)
            return 1 if args.strict and damaged else 0
        report = repair_bag(args.bag, output=args.output, backup=not args.no_backup)
        print(report.describe(), file=out)
        return 0
    except (BagError, OSError) as exc:
        print(f"gt-bag: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
