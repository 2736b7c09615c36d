"""Archive files -> identification windows, streamed in bounded memory (no ROS).

A data file (Parquet or CSV; columns named by the unit profile, see `gt_ident.fleet.unit`) is read in
record batches; rows are cut into the windows the live node's `WindowBuffer` would emit for the same
rows (`gt_ident.online.windows.cut_windows` semantics: a gap or step back in the sample index or a
non-finite value ends a segment, nothing is interpolated). Memory is one batch plus one window, so a
unit-month of 10 Hz data never has to fit in a worker.

Errors: `SourceError` (a ValueError) with the reason: unknown format, unreadable or truncated file,
a column the profile names that the file lacks, time stamps that disagree with the profile's sample
period (a 1 Hz export read as 10 Hz would give a silently wrong model).
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from gt_ident.fleet.unit import FleetUnit, ROLES
from gt_ident.online.windows import Window

BATCH_ROWS = 1 << 16
FORMATS = {".parquet": "parquet", ".pq": "parquet", ".csv": "csv"}


class SourceError(ValueError):
    """A data file that cannot be read as the unit's signals (the reason is the message)."""


@dataclass(frozen=True)
class TimedWindow:
    """A window (columns `ROLES`, as the live node's) with the time stamps of its first and last row."""

    window: Window
    t_start: float
    t_end: float


def file_format(path: Path) -> str:
    try:
        return FORMATS[path.suffix.lower()]
    except KeyError:
        raise SourceError(f"{path.name}: unknown data format '{path.suffix}' (Parquet or CSV)") from None


def content_hash(path: str | Path, chunk: int = 1 << 20) -> str:
    """sha256 of the file's bytes (streamed)."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            while block := f.read(chunk):
                h.update(block)
    except OSError as exc:
        raise SourceError(f"cannot read {path}: {exc}") from exc
    return h.hexdigest()


def _batches(path: Path, names: list[str], batch_rows: int) -> Iterator:
    """pyarrow RecordBatches of the named columns, all as float64."""
    import pyarrow as pa
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    kind = file_format(path)
    try:
        if kind == "parquet":
            pf = pq.ParquetFile(path)
            have = set(pf.schema_arrow.names)
            _check_columns(path, names, have)
            for b in pf.iter_batches(batch_size=batch_rows, columns=names):
                yield b
        else:
            conv = pcsv.ConvertOptions(include_columns=names, column_types={n: pa.float64() for n in names})
            reader = pcsv.open_csv(path, read_options=pcsv.ReadOptions(block_size=1 << 22), convert_options=conv)
            for b in reader:
                yield b
    except (pa.ArrowException, OSError) as exc:
        msg = str(exc).splitlines()[0][:300]
        if "include_columns" in msg or "No match for FieldRef" in msg or "column" in msg.lower():
            raise SourceError(f"{path.name}: {msg}") from exc
        raise SourceError(f"{path.name}: unreadable {kind} file: {msg}") from exc


def _check_columns(path: Path, names: list[str], have: set[str]) -> None:
    missing = [n for n in names if n not in have]
    if missing:
        raise SourceError(f"{path.name}: no column {', '.join(missing)} (has {', '.join(sorted(have)[:20])})")


def _as_matrix(batch, names: list[str]) -> np.ndarray:
    cols = []
    for n in names:
        a = batch.column(batch.schema.get_field_index(n))
        cols.append(np.asarray(a.cast("float64").to_numpy(zero_copy_only=False), dtype=float))
    return np.column_stack(cols) if cols else np.empty((0, 0))


class _Windower:
    """Incremental `cut_windows`: feed row blocks, get the windows completed so far.

    Keeps the open segment's last ``length`` rows (``carry``) and how many of its rows came before
    them (``offset``); window ends are counted from the segment start, so the result does not depend
    on where the blocks are cut.
    """

    def __init__(self, n_cols: int, length: int, hop: int, dt: float):
        if length < 2 or hop < 1:
            raise SourceError(f"window length must be >= 2 and hop >= 1, got {length}, {hop}")
        self.length, self.hop, self.dt = int(length), int(hop), float(dt)
        self.carry_idx = np.empty(0, dtype=np.int64)
        self.carry = np.empty((0, n_cols))
        self.offset = 0

    def feed(self, idx_f: np.ndarray, x: np.ndarray) -> list[tuple[int, np.ndarray]]:
        good_idx = np.isfinite(idx_f)
        idx = np.where(good_idx, idx_f, -1).astype(np.int64)
        if np.any(good_idx & (idx != idx_f)):
            raise SourceError("sample index column has non-integer values")
        n_c = self.carry_idx.shape[0]
        idx = np.concatenate([self.carry_idx, idx])
        x = np.concatenate([self.carry, x])
        ok = np.concatenate([np.ones(n_c, dtype=bool), good_idx]) & np.all(np.isfinite(x), axis=1)
        brk = np.ones(idx.shape[0], dtype=bool)
        brk[1:] = (np.diff(idx) != 1) | ~ok[:-1]
        self._check_period(idx, x[:, -1], ok)
        out: list[tuple[int, np.ndarray]] = []
        n = idx.shape[0]
        self_carry_idx, self_carry, self_offset = np.empty(0, dtype=np.int64), np.empty((0, x.shape[1])), 0
        for s in np.flatnonzero(brk & ok):
            bad = np.flatnonzero(~ok[s:])
            nxt = np.flatnonzero(brk[s + 1:])
            end = s + min(bad[0] if bad.size else n - s, (nxt[0] + 1) if nxt.size else n - s)
            cont = s == 0 and n_c > 0
            off = self.offset if cont else 0
            done = off + n_c if cont else 0            # segment rows whose window ends were already tried
            first = max(self.length, self.hop)
            p = first if first > done else first + self.hop * ((done - first) // self.hop + 1)
            while p - off <= end - s:
                e = s + p - off
                out.append((int(idx[e - self.length]), x[e - self.length:e].copy()))
                p += self.hop
            if end == n:                               # open segment: carry its tail
                keep = min(end - s, self.length)
                self_carry_idx, self_carry = idx[end - keep:end].copy(), x[end - keep:end].copy()
                self_offset = off + (end - s) - keep
        self.carry_idx, self.carry, self.offset = self_carry_idx, self_carry, self_offset
        return out

    def _check_period(self, idx: np.ndarray, t: np.ndarray, ok: np.ndarray) -> None:
        step = (np.diff(idx) == 1) & ok[1:] & ok[:-1]
        if np.count_nonzero(step) < 10:
            return
        med = float(np.median(np.diff(t)[step]))
        if not abs(med - self.dt) <= 0.01 * self.dt:
            raise SourceError(f"time stamps step {med:.6g} s per sample, the profile says {self.dt:g} s")


def iter_windows(path: str | Path, unit: FleetUnit, length: int, hop: int,
                 batch_rows: int = BATCH_ROWS) -> Iterator[TimedWindow]:
    """The identification windows of one data file, in file order (see module docstring)."""
    p = Path(path)
    names = [unit.columns[r] for r in ROLES] + [unit.columns["time"]]
    idx_name = unit.columns["sample_index"]
    win = _Windower(len(names), length, hop, unit.dt)
    rows = 0
    for batch in _batches(p, list(dict.fromkeys(names + [idx_name])), batch_rows):
        x = _as_matrix(batch, names)
        idx = _as_matrix(batch, [idx_name])[:, 0]
        rows += x.shape[0]
        for start, data in win.feed(idx, x):
            yield TimedWindow(Window(start, ROLES, data[:, :-1]), float(data[0, -1]), float(data[-1, -1]))
    if rows == 0:
        raise SourceError(f"{p.name}: no rows")
