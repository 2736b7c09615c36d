"""Historian exports in: the profile's roles from a CSV / Parquet file as `SourceColumns` (no ROS).

The profile names the columns (``signals.<role>.column``), their units, and the time column
(``time: {column, unit}``; s, ms, us, ns or datetime) or none (rows every ``sample_period_s``).
A column header may carry its unit, ``T5 [degC]`` or ``T5 (degC)``: it must then agree with the profile.
Gaps, duplicated / non-monotone stamps, NaN and out-of-range values are found and reported by
`gt_ident.data`, never interpolated; `gt_ident.tools.import_table` (``gt-import``) writes such a file as a bag.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Sequence

import numpy as np

from gt_unit.profile import TIME_UNITS, UnitProfile
from gt_ident.source import DataError, SourceColumns

__all__ = ["MAX_ROWS", "MAX_TABLE_BYTES", "table_columns"]

#: Largest CSV / Parquet file read, and most rows (bounded memory, also for a compressed Parquet "bomb").
MAX_TABLE_BYTES = 2 << 30
MAX_ROWS = 50_000_000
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
            if pf.metadata.num_rows > MAX_ROWS:
                raise DataError(f"{path}: {pf.metadata.num_rows} rows is more than {MAX_ROWS} (split the export)")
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
    except DataError:
        raise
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


def table_columns(path: str | Path, profile: UnitProfile, roles: tuple[str, ...] | None = None) -> SourceColumns:
    """The profile's roles from a CSV or Parquet file (module docstring); `gt_ident.data.load_data` checks them."""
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
    return SourceColumns(str(p), t, raw)
