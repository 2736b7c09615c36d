"""Historian exports in: CSV / Parquet files -> `UnitData`, and ``gt-import`` (file -> rosbag2 MCAP bag).

    gt-import --profile unit.yaml export.csv OUT_BAG [--profile-out OUT.yaml]

The profile names the columns (``signals.<role>.column``), their units, and the time column
(``time: {column, unit}``; s, ms, us, ns or datetime) or none (rows every ``sample_period_s``).
A column header may carry its unit, ``T5 [degC]`` or ``T5 (degC)``: it must then agree with the profile.
Gaps, duplicated / non-monotone stamps, NaN and out-of-range values are found and reported
(`gt_ident.data`), never interpolated. The bag holds ``/gt/signals`` (TurbineSignals, header.frame_id =
the unit, sample_index on the profile's time grid: a gap is an index jump) and, when the profile has
excitation roles, ``/gt/excitation``; rows that are not usable are not written (their index is skipped).
Roles the unit does not log are NaN in the messages. ``--profile-out`` writes the profile that reads the
bag (same unit, controller, valve map; signals as TurbineSignals / Excitation fields).

Exit status: 0 written, 2 bad profile, bad file or unwritable output (the reason is printed).
"""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from gt_ident.data import DataError, UnitData, assemble
from gt_ident.profile import ROLES, TIME_UNITS, ProfileError, UnitProfile, load_profile

__all__ = ["MAX_TABLE_BYTES", "read_table", "write_turbine_bag", "imported_profile", "main"]

#: Largest CSV / Parquet file read (bounded memory); split bigger exports.
MAX_TABLE_BYTES = 2 << 30
_HEADER_UNIT = re.compile(r"^\s*(?P<name>.+?)\s*[\[(]\s*(?P<unit>[^\])]+?)\s*[\])]\s*$")


def _match_columns(names: Sequence[str], wanted: dict[str, str], source: str) -> dict[str, tuple[str, str | None]]:
    """wanted role -> column name in the profile  =>  role -> (header in the file, unit in the header or None)."""
    exact = set(names)
    annotated = {}
    for h in names:
        m = _HEADER_UNIT.match(h)
        if m:
            annotated.setdefault(m.group("name"), (h, m.group("unit")))
    out = {}
    for role, col in wanted.items():
        if col in exact:
            out[role] = (col, None)
        elif col in annotated:
            out[role] = annotated[col]
        else:
            shown = ", ".join(list(names)[:30]) + (" ..." if len(names) > 30 else "")
            what = "time column" if role == "time" else f"column for {role}"
            raise DataError(f"{source}: no {what} {col!r} (columns: {shown})")
    return out


def _header_units_agree(profile: UnitProfile, found: dict[str, tuple[str, str | None]], source: str) -> None:
    for role, (header, unit) in found.items():
        if unit is None:
            continue
        if role == "time":
            want = profile.time_unit
        else:
            want = profile.signal(role).unit
        if unit.strip().lower() not in (want.lower(), {"%": "pct", "pct": "%"}.get(want, want).lower()):
            raise DataError(f"{source}: column {header!r} is in {unit!r} by its header, the profile says "
                            f"{want!r} for {role}: wrong unit")


def _read_arrow(path: Path, columns: list[str], numeric: Sequence[str] = (), names_only: bool = False,
                header: Sequence[str] = ()):
    import pyarrow as pa
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    try:
        if path.suffix.lower() in (".parquet", ".pq"):
            pf = pq.ParquetFile(path)
            if names_only:
                return pf.schema_arrow.names
            return pf.read(columns=columns)
        read = pcsv.ReadOptions(block_size=1 << 22)
        if names_only:
            with pcsv.open_csv(path, read_options=read) as r:
                return r.schema.names
        conv = pcsv.ConvertOptions(include_columns=columns, strings_can_be_null=True,
                                   column_types={c: pa.float64() for c in numeric})
        return pcsv.read_csv(path, read_options=read, convert_options=conv)
    except (pa.ArrowInvalid, pa.ArrowException, OSError, ValueError) as exc:
        m = re.search(r"In CSV column #(\d+): CSV conversion error to \w+: invalid value '(.*)'", str(exc))
        if m and header and int(m.group(1)) < len(header):
            raise DataError(f"{path}: column {header[int(m.group(1))]!r} is not numeric: "
                            f"invalid value {m.group(2)[:50]!r}") from None
        raise DataError(f"{path}: cannot read as {'Parquet' if path.suffix.lower() in ('.parquet', '.pq') else 'CSV'}: "
                        f"{str(exc).splitlines()[0][:300]}") from None


def _time_seconds(col, unit: str, source: str) -> np.ndarray:
    import pyarrow as pa
    import pyarrow.compute as pc

    typ = col.type
    try:
        if pa.types.is_timestamp(typ):
            ns = pc.cast(col, pa.timestamp("ns")).cast(pa.int64()).to_numpy(zero_copy_only=False)
            return np.where(pc.is_null(col).to_numpy(zero_copy_only=False), np.nan, ns * 1e-9)
        if pa.types.is_string(typ) or pa.types.is_large_string(typ):
            if unit != "datetime":
                raise DataError(f"{source}: time column holds text; say time.unit: datetime for ISO 8601 stamps")
            txt = np.asarray(col.to_pylist(), dtype=object)
            out = np.full(txt.size, np.nan)
            ok = np.array([isinstance(x, str) and x.strip() != "" for x in txt])
            out[ok] = np.array(txt[ok].astype(str), dtype="datetime64[ns]").astype(np.int64) * 1e-9
            return out
        vals = pc.cast(col, pa.float64()).to_numpy(zero_copy_only=False)
    except (pa.ArrowInvalid, ValueError) as exc:
        raise DataError(f"{source}: time column: {str(exc).splitlines()[0][:200]}") from None
    if unit == "datetime":
        raise DataError(f"{source}: time column is numeric, the profile says datetime")
    return np.asarray(vals, dtype=float) * TIME_UNITS[unit]


def read_table(path: str | Path, profile: UnitProfile, roles: tuple[str, ...] | None = None) -> UnitData:
    """A CSV or Parquet file as the profile describes it (module docstring)."""
    import pyarrow as pa

    p = Path(path)
    if not p.is_file():
        raise DataError(f"{p}: no such file")
    if p.stat().st_size > MAX_TABLE_BYTES:
        raise DataError(f"{p}: {p.stat().st_size} bytes is more than {MAX_TABLE_BYTES} (split the export)")
    roles = tuple(profile.signals) if roles is None else tuple(roles)
    missing = [r for r in roles if profile.signal(r).column is None]
    if missing:
        raise DataError(f"{p}: the profile gives {missing} as topic fields, not columns: it describes bags")
    wanted = {r: profile.signal(r).column for r in roles}
    if profile.time_column is not None:
        wanted["time"] = profile.time_column
    names = list(_read_arrow(p, [], names_only=True))
    found = _match_columns(names, wanted, str(p))
    _header_units_agree(profile, found, str(p))
    headers = sorted({h for h, _ in found.values()})
    table = _read_arrow(p, headers, [found[r][0] for r in roles], header=names)
    n = table.num_rows
    raw = {}
    for r in roles:
        col = table.column(found[r][0])
        try:
            raw[r] = np.asarray(col.cast(pa.float64()).to_numpy(zero_copy_only=False), dtype=float)
        except (pa.ArrowInvalid, pa.ArrowNotImplementedError) as exc:
            raise DataError(f"{p}: column {found[r][0]!r} ({r}) is not numeric: {str(exc)[:200]}") from None
    if profile.time_column is not None:
        t = _time_seconds(table.column(found["time"][0]), profile.time_unit, str(p))
    else:
        t = np.arange(n) * profile.sample_period_s
    return assemble(str(p), profile, t, raw)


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
    from gt_ident.bag.format import DEFAULT_QOS, BagWriter, TopicSpec, message_definition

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
        data = read_table(args.file, profile)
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
