"""Write gt_sim's archival scenario (`gt_sim.archive`) as rosbag2 MCAP bags of TurbineSignals (core, no rclpy).

One bag per unit (``frame_id`` U1..U3), split into files of ``split_days`` of recorded time (months),
log time = header stamp = the hourly sample time; only the archive's fields are filled (N_GP, VIGV
command, lube-oil pressure, bearing temperatures, load fraction), the rest are 0.  Serialization with
rosbags' CDR serializer, so no ROS installation is needed.  This is what a fleet's remote monitoring
archive looks like to ``gt-ssi``::

    python -m gt_ident.archive_bag OUT_DIR --days 240 --seed 1
    gt-ssi OUT_DIR/unit1 OUT_DIR/unit2 OUT_DIR/unit3 --inputs n_gp_pct,vigv_cmd_deg,lube_oil_pressure_kpa \\
        --outputs t_brg23_k,t_gpthrust_k --order 3 --rows 4 --rtol 0.025 --report OUT_DIR/report
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from gt_ident.bag import DEFAULT_QOS, BagWriter, TopicSpec, message_definition

SIG = "gt_interfaces/msg/TurbineSignals"
EPOCH_S = 1_700_000_000          # hour 0 of the archives (2023-11-14 UTC)

__all__ = ["write_archive_bag", "write_fleet_bags", "main"]


def _typestore(definition: str):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg(definition.split("\n" + "=" * 80)[0], SIG))
    return ts


def write_archive_bag(folder: str | Path, arc, split_days: float = 60.0, nan_rows: Sequence[int] = (),
                      prefixes: Sequence[Path] | None = None, epoch_s: int = EPOCH_S) -> Path:
    """One unit's `ArchiveRecord` -> a bag folder; ``nan_rows`` puts NaN into T_BRG23 of those rows (tests)."""
    definition = message_definition(SIG, prefixes)
    ts = _typestore(definition)
    T, H, S = ts.types["builtin_interfaces/msg/Time"], ts.types["std_msgs/msg/Header"], ts.types[SIG]
    bad = set(int(i) for i in nan_rows)
    unit = f"U{arc.unit + 1}"
    with BagWriter(folder, max_duration_s=split_days * 86400.0, metadata_period_s=0.0) as w:
        w.add_topic(TopicSpec("/gt/signals", SIG, (DEFAULT_QOS,), definition=definition))
        for i in range(len(arc)):
            t = epoch_s * 10**9 + int(round(float(arc.t[i]) * 1e9))
            m = S(header=H(stamp=T(sec=t // 10**9, nanosec=t % 10**9), frame_id=unit), sample_index=int(arc.k[i]),
                  sample_period_s=float(arc.sample_period_s), load_fraction=float(arc.load_fraction[i]),
                  n_gp_pct=float(arc.n_gp[i]), speed_ref_pct=0.0, t5_k=0.0, t5_ref_k=0.0, p2_kpa=0.0,
                  fuel_demand_pct=0.0, vigv_cmd_deg=float(arc.vigv_cmd[i]), load_power_mw=0.0,
                  lube_oil_pressure_kpa=float(arc.lube_oil_pressure[i]),
                  t_brg23_k=np.nan if i in bad else float(arc.t_brg23[i]), t_gpthrust_k=float(arc.t_gpthrust[i]))
            w.write("/gt/signals", t, bytes(ts.serialize_cdr(m, SIG)))
    return Path(folder)


def write_fleet_bags(out: str | Path, days: float = 240.0, seed: int = 1, split_days: float = 60.0,
                     prefixes: Sequence[Path] | None = None) -> list[Path]:
    """Bags ``out/unit1..unit3`` of the three units of `gt_sim.archive.generate_fleet`."""
    from gt_sim.archive import generate_fleet

    out = Path(out)
    return [write_archive_bag(out / f"unit{a.unit + 1}", a, split_days, prefixes=prefixes)
            for a in generate_fleet(days=days, seed=seed)]


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gt_ident.archive_bag", description=__doc__.split("\n\n")[0])
    ap.add_argument("out", help="folder for unit1/ unit2/ unit3/ (must not hold them yet)")
    ap.add_argument("--days", type=float, default=240.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--split-days", type=float, default=60.0)
    a = ap.parse_args(argv)
    try:
        bags = write_fleet_bags(a.out, a.days, a.seed, a.split_days)
    except (ValueError, OSError) as exc:
        print(f"archive_bag: {exc}", file=sys.stderr)
        return 2
    for b in bags:
        print(b)
    return 0


if __name__ == "__main__":
    sys.exit(main())
