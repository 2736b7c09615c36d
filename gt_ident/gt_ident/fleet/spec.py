"""The fleet file: which units, their profiles, baselines and archive files (no ROS).

```yaml
units:
  - unit: unit-a
    profile: profiles/unit-a.yaml          # a unit profile
    baseline: data/unit-a/healthy.parquet  # Parquet or CSV
    archive: [data/unit-a/2026-*.parquet, data/unit-a/more/]   # files, folders or globs
```
Relative paths are relative to the fleet file's folder and may not climb out of it (``..``); absolute
paths are taken as given. A data source is a CSV/Parquet file or a rosbag2 bag (an ``.mcap`` file or a
folder holding ``metadata.yaml`` / ``*.mcap``); any other folder means the sources directly in it; a glob
is matched by `pathlib.Path.glob` under the fleet folder. Matching files are sorted, duplicates dropped. A pattern that
matches nothing is not an error of the fleet (a unit may have no new data) but is reported in
`UnitEntry.notes`. Errors: `FleetSpecError` (ValueError) with the reason.
"""
from __future__ import annotations

import glob as _glob
from dataclasses import dataclass
from pathlib import Path

import yaml

from gt_ident.fleet.errors import FleetSpecError
from gt_ident.data import TABLE_SUFFIXES

MAX_FLEET_BYTES = 4 << 20
MAX_FILES_PER_UNIT = 100_000


@dataclass(frozen=True)
class UnitEntry:
    unit: str
    profile: Path
    baseline: Path
    archive: tuple[Path, ...]
    notes: tuple[str, ...] = ()
    ssi_archive: tuple[Path, ...] = ()      # chapter-4 archive tables (``gt-fleet ssi``; default: archive)


@dataclass(frozen=True)
class FleetSpec:
    path: Path
    units: tuple[UnitEntry, ...]


def _resolve(root: Path, text: object, what: str) -> Path:
    if not isinstance(text, str) or not text.strip():
        raise FleetSpecError(f"{what}: a path string is required")
    p = Path(text)
    if p.is_absolute():
        return p
    if ".." in p.parts:
        raise FleetSpecError(f"{what}: '{text}' climbs out of the fleet folder")
    return root / p


def is_bag(p: Path) -> bool:
    return (p.is_file() and p.suffix.lower() == ".mcap") or (
        p.is_dir() and ((p / "metadata.yaml").is_file() or any(p.glob("*.mcap"))))


def _is_data(p: Path) -> bool:
    return (p.is_file() and p.suffix.lower() in TABLE_SUFFIXES) or is_bag(p)


def _expand(root: Path, pattern: object, what: str) -> tuple[list[Path], str | None]:
    base = _resolve(root, pattern, what)
    if _glob.has_magic(str(pattern)):
        rel = Path(str(pattern))
        found = sorted(Path(p) for p in _glob.glob(str(base))) if rel.is_absolute() else sorted(root.glob(str(rel)))
        files = [p for p in found if _is_data(p)]
    elif base.is_dir() and not is_bag(base):
        files = sorted(p for p in base.iterdir() if _is_data(p))
    else:
        files = [base]       # a named file: read (and fail with a reason) even if it is missing
    return files, (f"{what}: '{pattern}' matches no data file" if not files else None)


def _unit(root: Path, doc: object, i: int) -> UnitEntry:
    if not isinstance(doc, dict):
        raise FleetSpecError(f"units[{i}] must be a mapping")
    name = doc.get("unit")
    if not isinstance(name, str) or not name.strip() or "/" in name or name.startswith("."):
        raise FleetSpecError(f"units[{i}].unit must be a plain name, got {name!r}")
    files, notes = _files(root, doc, name, "archive")
    ssi, ssi_notes = _files(root, doc, name, "ssi_archive")
    return UnitEntry(name, _resolve(root, doc.get("profile"), f"{name}.profile"),
                     _resolve(root, doc.get("baseline"), f"{name}.baseline"), files, notes + ssi_notes, ssi)


def _files(root: Path, doc: dict, name: str, key: str) -> tuple[tuple[Path, ...], tuple[str, ...]]:
    arch = doc.get(key, [])
    arch = [arch] if isinstance(arch, str) else arch
    if not isinstance(arch, list):
        raise FleetSpecError(f"{name}: {key} must be a path or a list of paths")
    files: list[Path] = []
    notes = []
    for j, pat in enumerate(arch):
        got, note = _expand(root, pat, f"{name}.{key}[{j}]")
        files += got
        notes += [note] if note else []
    files = list(dict.fromkeys(files))
    if len(files) > MAX_FILES_PER_UNIT:
        raise FleetSpecError(f"{name}: {len(files)} {key} files, more than {MAX_FILES_PER_UNIT}")
    return tuple(files), tuple(notes)


def load_fleet(path: str | Path) -> FleetSpec:
    """Read and resolve a fleet file (see module docstring)."""
    p = Path(path)
    try:
        if p.stat().st_size > MAX_FLEET_BYTES:
            raise FleetSpecError(f"{p}: fleet file larger than {MAX_FLEET_BYTES} bytes")
        doc = yaml.safe_load(p.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise FleetSpecError(f"cannot read fleet file {p}: {exc}") from exc
    if not isinstance(doc, dict) or not isinstance(doc.get("units"), list) or not doc["units"]:
        raise FleetSpecError(f"{p}: needs a non-empty list 'units'")
    units = tuple(_unit(p.resolve().parent, u, i) for i, u in enumerate(doc["units"]))
    names = [u.unit for u in units]
    if len(set(names)) != len(names):
        raise FleetSpecError(f"{p}: unit names must be unique")
    return FleetSpec(p, units)
