"""Identified generalized plants as plain records: message fields <-> design inputs <-> JSON files.

A `PlantRecord` carries exactly the fields of gt_interfaces/H2Plant (row-major matrices,
partition, operating-point means and the diagonals of W_I, W_O with eta_g = W_I (eta - eta_bar) and
nu = nu_bar + W_O nu_g, (5.3)-(5.5)). The controller node builds them from messages or from a model
file and turns them into `design.OperatingPoint`s. No ROS here.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from gt_control.errors import PlantRecordError
from .design import OperatingPoint
from .h2 import H2Plant


@dataclass(frozen=True)
class PlantRecord:
    load_fraction: float
    dt: float
    n_x: int
    n_w: int
    n_u: int
    n_z: int
    n_y: int
    a: tuple[float, ...]
    b: tuple[float, ...]
    c: tuple[float, ...]
    d: tuple[float, ...]
    input_mean: tuple[float, ...]
    output_mean: tuple[float, ...]
    input_scaling: tuple[float, ...]
    output_scaling: tuple[float, ...]
    fit_pct: tuple[float, ...] = ()
    stable: bool = True
    max_abs_eig: float = float("nan")
    method: str = "cobra"
    lag_min: int = 0
    lag_max: int = 0

    def __post_init__(self) -> None:
        n, ni, no = self.n_x, self.n_w + self.n_u, self.n_z + self.n_y
        if min(n, self.n_w, self.n_u, self.n_z, self.n_y) < 1:
            raise PlantRecordError("every partition dimension must be >= 1")
        want = {"a": n * n, "b": n * ni, "c": no * n, "d": no * ni, "input_mean": ni, "output_mean": no,
                "input_scaling": ni, "output_scaling": no}
        for name, size in want.items():
            v = tuple(float(x) for x in getattr(self, name))
            if len(v) != size:
                raise PlantRecordError(f"{name} has {len(v)} values, expected {size}")
            if not all(math.isfinite(x) for x in v):
                raise PlantRecordError(f"{name} contains NaN or Inf")
            object.__setattr__(self, name, v)
        object.__setattr__(self, "fit_pct", tuple(float(x) for x in self.fit_pct))
        if any(x <= 0 for x in self.input_scaling + self.output_scaling):
            raise PlantRecordError("scalings must be > 0")
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise PlantRecordError(f"dt must be > 0, got {self.dt}")
        if not (math.isfinite(self.load_fraction) and 0 < self.load_fraction <= 1.5):
            raise PlantRecordError(f"load_fraction must be a load fraction, got {self.load_fraction}")

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        n, ni, no = self.n_x, self.n_w + self.n_u, self.n_z + self.n_y
        return (np.reshape(self.a, (n, n)), np.reshape(self.b, (n, ni)), np.reshape(self.c, (no, n)),
                np.reshape(self.d, (no, ni)))

    def to_operating_point(self) -> OperatingPoint:
        A, B, C, D = self.matrices()
        plant = H2Plant.from_matrices(A, B, C, D, self.n_w, self.n_u, self.n_z, self.n_y, self.dt)
        stable = bool(self.stable) and bool(np.max(np.abs(np.linalg.eigvals(A))) < 1.0)
        return OperatingPoint(
            omega_bar=float(self.load_fraction),
            plant=plant,
            y_bar=np.asarray(self.output_mean[self.n_z:]),
            w_y=np.asarray(self.output_scaling[self.n_z:]),
            w_u=np.asarray(self.input_scaling[self.n_w:]),
            stable=stable,
        )


def save_family(path: str | Path, records: Sequence[PlantRecord]) -> None:
    Path(path).write_text(json.dumps({"plants": [asdict(r) for r in records]}, indent=1))


def load_family(path: str | Path) -> list[PlantRecord]:
    """Read a model file written by `save_family`; raises PlantRecordError on malformed content."""
    try:
        raw = json.loads(Path(path).read_text())
        return [PlantRecord(**p) for p in raw["plants"]]
    except (OSError, KeyError, TypeError, json.JSONDecodeError) as exc:
        raise PlantRecordError(f"{path}: not a plant family file ({exc})") from exc
