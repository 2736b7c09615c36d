"""``gt-import``: a unit's CSV / Parquet export -> rosbag2 MCAP bag of TurbineSignals (+ Excitation).

    gt-import --profile unit.yaml export.csv OUT_BAG [--profile-out OUT.yaml]

The file is read as the profile describes it (`gt_ident.bag.importer`, checked by `gt_ident.data`). The bag
holds ``/gt/signals`` (TurbineSignals, header.frame_id = the unit, sample_index on the profile's time grid: a
gap is an index jump) and, when the profile has excitation roles, ``/gt/excitation``; rows that are not usable
are not written (their index is skipped). Roles the unit does not log are NaN in TurbineSignals and 0 (no
excitation) in Excitation. ``--profile-out`` writes the profile that reads the bag (same unit, controller,
valve map; signals as TurbineSignals / Excitation fields).

Exit status: 0 written, 2 bad profile, bad file or unwritable output (the reason is printed).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from gt_ident.bag import DEFAULT_QOS, BagWriter, TopicSpec, message_definition
from gt_ident.data import DataError, UnitData, load_data
from gt_unit.profile import ROLES, ProfileError, UnitProfile, load_profile

__all__ = ["write_turbine_bag", "imported_profile", "main"]

# -- gt-import --------------------------------------------------------------------------------------
SIG, EXC = "gt_interfaces/msg/TurbineSignals", "gt_interfaces/msg/Excitation"
EXCITATION_ROLES = ("speed_excitation", "fuel_excitation", "vigv_excitation", "load_disturbance", "excitation_active")


def _typestore(sig_def: str, exc_def: str):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg(sig_def.split("\n" + "=" * 80)[0], SIG))
    ts.register(get_types_from_msg(exc_def.split("\n" + "=" * 80)[0], EXC))
    return ts


def _gt_values(data: UnitData, profile: UnitProfile) -> dict[str, np.ndarray]:
    """gt field -> values (TurbineSignals semantics: speed_ref_pct includes r_e), NaN where not logged."""
    n = len(data)
    out = {ROLES[r][2]: np.full(n, np.nan) for r in ROLES}
    for r, v in data.values.items():
        out[ROLES[r][2]] = v
    if "speed_excitation" in data.values and not profile.speed_ref_includes_excitation:
        out["speed_ref_pct"] = data.values["speed_ref"] + data.values["speed_excitation"]
    return out


def write_turbine_bag(data: UnitData, profile: UnitProfile, folder: str | Path) -> tuple[Path, int]:
    """The usable rows of ``data`` as a bag of TurbineSignals (+ Excitation); returns (folder, rows written)."""
    sig_def, exc_def = message_definition(SIG), message_definition(EXC)
    ts = _typestore(sig_def, exc_def)
    T, H, S, E = (ts.types[k] for k in ("builtin_interfaces/msg/Time", "std_msgs/msg/Header", SIG, EXC))
    vals = _gt_values(data, profile)
    with_exc = any(r in data.values for r in EXCITATION_ROLES)
    sig_fields = [f for f in S.__dataclass_fields__
                  if not f.startswith("__") and f not in ("header", "sample_index", "sample_period_s")]
    exc_fields = ("r_e_pct", "u_e1_pct", "u_e2_deg", "omega_d_mw")
    rows = np.nonzero(data.valid)[0]
    index = data.index - int(data.index.min()) if len(data) else data.index
    with BagWriter(folder, metadata_period_s=0.0) as w:
        w.add_topic(TopicSpec("/gt/signals", SIG, (DEFAULT_QOS,), definition=sig_def))
        if with_exc:
            w.add_topic(TopicSpec("/gt/excitation", EXC, (DEFAULT_QOS,), definition=exc_def))
        for i in rows:
            ns = int(round(float(data.t[i]) * 1e9))
            hdr = H(stamp=T(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=profile.unit)
            m = S(header=hdr, sample_index=int(index[i]), sample_period_s=profile.sample_period_s,
                  **{f: float(vals[f][i]) for f in sig_fields})
            w.write("/gt/signals", ns, bytes(ts.serialize_cdr(m, SIG)))
            if with_exc:
                act = vals["active"][i]
                e = E(header=hdr, sample_index=int(index[i]), active=bool(act > 0.5) if np.isfinite(act) else True,
                      **{f: float(np.nan_to_num(vals[f][i])) for f in exc_fields})
                w.write("/gt/excitation", ns, bytes(ts.serialize_cdr(e, EXC)))
    return Path(folder), int(rows.size)


def imported_profile(profile: UnitProfile, source: dict) -> dict:
    """The profile document that reads a bag written by `write_turbine_bag` (``source``: the original document)."""
    doc = {k: v for k, v in source.items() if k not in ("time", "signals")}
    sigs = {}
    for r in profile.signals:
        topic, fld = ROLES[r][1], ROLES[r][2]
        s = {"topic": topic, "field": fld, "unit": profile.signal(r).canonical_unit}
        if r == "speed_ref":
            s["includes_excitation"] = profile.speed_ref_includes_excitation or profile.has("speed_excitation")
        rng = profile.signal(r).range
        if rng is not None:
            s["range"] = [float(rng[0]), float(rng[1])]
        sigs[r] = s
    doc["signals"] = sigs
    return doc


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="gt-import", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("file", help="CSV or Parquet export of one unit")
    ap.add_argument("out", help="bag folder to write (must not exist or be empty)")
    ap.add_argument("--profile", required=True, help="unit profile YAML naming the columns and units")
    ap.add_argument("--profile-out", default=None, help="write the profile that reads the bag here")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    import yaml

    args = build_parser().parse_args(argv)
    try:
        profile = load_profile(args.profile)
        data = load_data(args.file, profile)
        print(data.report())
        out, n = write_turbine_bag(data, profile, args.out)
        print(f"wrote {n} of {len(data)} rows to {out} (/gt/signals"
              + (", /gt/excitation)" if any(r in data.values for r in EXCITATION_ROLES) else ")"))
        if args.profile_out:
            doc = yaml.safe_load(Path(args.profile).read_text(encoding="utf-8"))
            Path(args.profile_out).write_text(yaml.safe_dump(imported_profile(profile, doc), sort_keys=False))
            print(f"wrote the profile of the bag to {args.profile_out}")
    except (ProfileError, DataError, FileExistsError, OSError) as exc:
        print(f"gt-import: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
