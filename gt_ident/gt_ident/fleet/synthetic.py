"""Synthetic fleet for tests and benchmarks: gt_sim units, months of archive files, a fleet file.

A test/bench tool, not node code: it imports gt_sim (lazily, like ``cobra.experiment``). Each unit gets a
unit profile (gt_sim's own, ``gt_sim.unit_profile``, with these files' columns), a healthy baseline record (one
chapter-3 experiment, i.i.d. r_e ~ U[-4, 4] %, 3.6.1) and one Parquet file per month holding a stretch of
steady operation (no excitation: nothing to identify) and, after a gap in the sample index, one
chapter-3 experiment. Contaminated units carry the sulphur deposits of (3.38), their scale growing
linearly from 0 in the first month to ``max_scale`` in the last; healthy units stay clean.

``python -m gt_ident.fleet.synthetic OUT [--units N --contaminated K --months M]`` writes one.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

MONTH_S = 30.0 * 86400.0


@dataclass(frozen=True)
class SyntheticUnit:
    """What was generated for one unit (the truth a test compares with)."""

    name: str
    seed: int
    load_fraction: float
    scales: tuple[float, ...]          # contamination scale of (3.38) per month (0 = clean)

    @property
    def contaminated(self) -> bool:
        return max(self.scales) > 0.0


@dataclass(frozen=True)
class SyntheticFleet:
    fleet_file: Path
    units: tuple[SyntheticUnit, ...]
    months: int
    steady_samples: int
    experiment_samples: int


#: role -> column of the generated files (gt_sim Record field names; speed_ref is the set point, r_e apart).
COLUMNS = {"speed": "n_gp", "speed_ref": "speed_ref", "speed_excitation": "r_e", "fuel_command": "fuel_demand",
           "fuel_excitation": "u_e1", "load_fraction": "load_fraction"}


def _profile_doc(name: str) -> dict:
    """gt_sim's own profile (``gt_sim.unit_profile``) with the signals as the columns of these files (its
    OPC UA connection dropped: a historian's files are read, not served)."""
    from gt_sim.unit_profile import profile_dict

    doc = profile_dict()
    doc.pop("opcua", None)
    units = {r: s["unit"] for r, s in doc["signals"].items()}
    doc["unit"] = name
    doc["signals"] = {r: {"column": c, "unit": units[r]} for r, c in COLUMNS.items()}
    doc["signals"]["fuel_command"]["range"] = [0.0, 100.0]
    doc["time"] = {"column": "t", "unit": "s"}
    return doc


def _record(load: float, seed: int, scale: float, n: int, excited: bool):
    from gt_sim.excitation import CHAPTER3, EXCITATION_OFF
    from gt_sim.simulator import SimConfig, simulate
    from gt_sim.valve import Contamination

    cont = Contamination(scale=scale) if scale > 0 else None
    cfg = SimConfig(sample_rate_hz=10.0, load_fraction=load, seed=seed, contamination=cont,
                    excitation=CHAPTER3 if excited else EXCITATION_OFF)
    return simulate(cfg, n)


def _write_parquet(path: Path, parts: Sequence[tuple[object, int]], t0: float) -> None:
    """Records at sample-index offsets into one Parquet file (k: sample index, t: UNIX time)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols: dict[str, list[np.ndarray]] = {c: [] for c in tuple(COLUMNS.values()) + ("k", "t")}
    for rec, k0 in parts:
        k = np.arange(len(rec), dtype=np.int64) + k0
        cols["k"].append(k)
        cols["t"].append(t0 + k * rec.dt)
        for c in COLUMNS.values():
            cols[c].append(np.asarray(getattr(rec, c), dtype=float))
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table({c: np.concatenate(v) for c, v in cols.items()}), path)


def _write_bearing_archive(folder: Path, unit: int, days: float, seed: int, t0: float) -> list[str]:
    """gt_sim's archival scenario (4.5.2: hourly N_GP, GV_C, P_L -> bearing temperatures, fired stretches,
    shutdowns, lost samples) of bearing unit ``unit``, one Parquet table per 30 days."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    from gt_sim.archive import ArchiveConfig, generate_archive

    arc = generate_archive(ArchiveConfig(unit=unit, days=days, seed=seed, start_time_s=t0))
    cols = ("k", "t", "n_gp", "vigv_cmd", "lube_oil_pressure", "t_brg23", "t_gpthrust", "load_fraction")
    month = (arc.k // (30 * 24)).astype(int)
    folder.mkdir(parents=True, exist_ok=True)
    names = []
    for m in np.unique(month):
        sel = month == m
        name = f"bearings-{int(m) + 1:02d}.parquet"
        pq.write_table(pa.table({c: np.asarray(getattr(arc, c))[sel] for c in cols}), folder / name)
        names.append(name)
    return names


def write_synthetic_fleet(out: str | Path, units: int = 4, contaminated: int = 2, months: int = 3,
                          steady_samples: int = 8192, experiment_samples: int = 8192, max_scale: float = 1.2,
                          start: str = "2026-01-01", seed: int = 0, archive_days: float = 0.0,
                          bearing_units: Sequence[int] | None = None) -> SyntheticFleet:
    """Write profiles, baselines, monthly archives and ``fleet.yaml`` under ``out`` (see module docstring).

    With ``archive_days`` > 0 each unit also gets chapter-4 bearing archives (``ssi_archive``) from
    ``gt_sim.archive`` (bearing parameters ``bearing_units[i]``, default i mod 3; units with the same
    bearing share a model)."""
    if not (1 <= units and 0 <= contaminated <= units and months >= 1):
        raise ValueError("need units >= 1, 0 <= contaminated <= units, months >= 1")
    root = Path(out)
    t_start = datetime.fromisoformat(start).replace(tzinfo=timezone.utc).timestamp()
    made, entries = [], []
    for i in range(units):
        name = f"unit-{chr(ord('a') + i)}" if i < 26 else f"unit-{i:03d}"
        bad = i >= units - contaminated
        scales = tuple((max_scale * m / max(months - 1, 1)) if bad else 0.0 for m in range(months))
        unit = SyntheticUnit(name, seed * 1000 + 17 * i + 1, round(0.65 + 0.1 * (i % 3) / 2, 3), scales)
        base = _record(unit.load_fraction, unit.seed, 0.0, experiment_samples, excited=True)
        (root / "profiles").mkdir(parents=True, exist_ok=True)
        (root / "profiles" / f"{name}.yaml").write_text(
            yaml.safe_dump(_profile_doc(name), sort_keys=False))
        _write_parquet(root / "data" / name / "healthy.parquet", [(base, 0)], t_start - 7 * 86400.0)
        for m, sc in enumerate(scales):
            steady = _record(unit.load_fraction, unit.seed + 100 + m, sc, steady_samples, excited=False)
            exp = _record(unit.load_fraction, unit.seed + 200 + m, sc, experiment_samples, excited=True)
            _write_parquet(root / "data" / name / f"{m + 1:02d}.parquet",
                           [(steady, 0), (exp, steady_samples + 600)], t_start + m * MONTH_S)
        made.append(unit)
        entries.append({"unit": name, "profile": f"profiles/{name}.yaml",
                        "baseline": f"data/{name}/healthy.parquet", "archive": [f"data/{name}/[0-9]*.parquet"]})
        if archive_days > 0:
            b = (bearing_units[i] if bearing_units is not None else i) % 3
            _write_bearing_archive(root / "data" / name / "ssi", b, archive_days, unit.seed, t_start)
            entries[-1]["ssi_archive"] = [f"data/{name}/ssi/"]
    fleet_file = root / "fleet.yaml"
    fleet_file.write_text(yaml.safe_dump({"units": entries}, sort_keys=False))
    (root / "truth.json").write_text(json.dumps([u.__dict__ for u in made]))
    return SyntheticFleet(fleet_file, tuple(made), months, steady_samples, experiment_samples)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gt_ident.fleet.synthetic", description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--units", type=int, default=4)
    ap.add_argument("--contaminated", type=int, default=2)
    ap.add_argument("--months", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    try:
        fl = write_synthetic_fleet(a.out, a.units, a.contaminated, a.months, seed=a.seed)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({"fleet_file": str(fl.fleet_file), "units": len(fl.units),
                      "contaminated": [u.name for u in fl.units if u.contaminated]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
