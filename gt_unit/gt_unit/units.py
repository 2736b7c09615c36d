"""Engineering units of the signal roles and their conversion to gt's canonical units (no ROS).

gt works internally in the units of `TurbineSignals` (speed in % of rated, valve command in % of span,
temperatures in K, pressures in kPa, angles in deg, power in MW, load as a fraction 0..1). A unit
profile states the unit each logged signal is in; `converter` returns the affine map logged -> canonical.
Unknown units and units of the wrong kind (a temperature in bar) are `UnitError` s naming the unit.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gt_unit.errors import UnitError

__all__ = ["CANONICAL", "UNITS", "Conversion", "UnitError", "converter"]


@dataclass(frozen=True)
class Conversion:
    """canonical = scale * logged + offset."""

    scale: float
    offset: float = 0.0

    def __call__(self, values: np.ndarray) -> np.ndarray:
        return self.scale * np.asarray(values, dtype=float) + self.offset

    def inverse(self, values: np.ndarray) -> np.ndarray:
        return (np.asarray(values, dtype=float) - self.offset) / self.scale


#: quantity -> its canonical unit (the unit of the TurbineSignals / Excitation field).
CANONICAL = {"speed": "pct", "span": "pct", "temperature": "K", "pressure": "kPa", "angle": "deg",
             "power": "MW", "fraction": "fraction", "flag": "flag", "time": "s"}

#: quantity -> unit -> (scale, offset) to the canonical unit. "rated" marks units relative to a rated value.
UNITS: dict[str, dict[str, tuple[float, float] | str]] = {
    "speed": {"pct": (1.0, 0.0), "%": (1.0, 0.0), "fraction": (100.0, 0.0), "rpm": "rated", "rad/s": "rated",
              "hz": "rated"},
    "span": {"pct": (1.0, 0.0), "%": (1.0, 0.0), "fraction": (100.0, 0.0)},
    "temperature": {"K": (1.0, 0.0), "degC": (1.0, 273.15), "C": (1.0, 273.15),
                    "degF": (5.0 / 9.0, 273.15 - 32.0 * 5.0 / 9.0), "F": (5.0 / 9.0, 273.15 - 32.0 * 5.0 / 9.0)},
    "pressure": {"kPa": (1.0, 0.0), "Pa": (1e-3, 0.0), "MPa": (1e3, 0.0), "bar": (100.0, 0.0),
                 "mbar": (0.1, 0.0), "psi": (6.894757293168361, 0.0)},
    "angle": {"deg": (1.0, 0.0), "rad": (180.0 / np.pi, 0.0)},
    "power": {"MW": (1.0, 0.0), "kW": (1e-3, 0.0), "W": (1e-6, 0.0)},
    "fraction": {"fraction": (1.0, 0.0), "pct": (0.01, 0.0), "%": (0.01, 0.0)},
    "flag": {"flag": (1.0, 0.0), "bool": (1.0, 0.0)},
}


def converter(quantity: str, unit: str, rated: float | None = None) -> Conversion:
    """The map from ``unit`` to the canonical unit of ``quantity``.

    Relative units (speed in rpm, rad/s or Hz) need ``rated``: the value in that unit that is 100 %.
    """
    table = UNITS.get(quantity)
    if table is None:
        raise UnitError(f"unknown quantity {quantity!r}")
    rule = table.get(unit)
    if rule is None:
        known = ", ".join(table)
        raise UnitError(f"unknown unit {unit!r} for a {quantity} (known: {known})")
    if rule == "rated":
        if rated is None or not (np.isfinite(rated) and rated > 0):
            raise UnitError(f"unit {unit!r} needs 'rated' (the {unit} value that is 100 %), a positive number")
        return Conversion(100.0 / float(rated))
    scale, offset = rule  # type: ignore[misc]
    return Conversion(float(scale), float(offset))
