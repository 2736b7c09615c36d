"""Anti-aliased rate change of an identification window to a model's sample period (no ROS).

One unit has one data stream (e.g. 10 Hz), but the models do not all run at its rate: chapter 3
(the valve) at the signal rate, COBRA (5.2) and the outer loop (5.3) at the chapter-5 period
(T_s = 0.25 s in the dissertation, or what the unit profile says). `resample_window` takes a
contiguous window at the signal period ``dt`` to the model period ``model_dt`` with a polyphase
FIR low-pass (scipy.signal.resample_poly, Kaiser window, cut-off at the new Nyquist frequency),
so content above the model's Nyquist frequency is removed instead of aliased into the band the
model is identified in. The rate ratio must be a small rational number (10 Hz -> 4 Hz is 2/5);
upsampling is refused (a model cannot be faster than the data).
"""
from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
import math

import numpy as np
from scipy.signal import resample_poly

from gt_ident.online.errors import DecimationError
from gt_ident.windows import Window

MAX_DENOMINATOR = 100   # ratios with a larger denominator are refused (no exact polyphase filter)


@dataclass(frozen=True)
class RateRatio:
    """model_dt / dt = down / up in lowest terms: keep ``up`` of every ``down`` input samples."""

    up: int
    down: int

    @property
    def factor(self) -> float:
        """Signal samples per model sample."""
        return self.down / self.up

    def input_length(self, n_out: int) -> int:
        """Signal samples needed for ``n_out`` model samples."""
        return int(math.ceil(n_out * self.down / self.up))


def rate_ratio(dt: float, model_dt: float) -> RateRatio:
    """The ratio model_dt / dt as a fraction; DecimationError (with the reason) when it is not usable."""
    for name, v in (("signal sample period", dt), ("model sample period", model_dt)):
        if not (math.isfinite(v) and v > 0):
            raise DecimationError(f"{name} must be finite and > 0, got {v}")
    if model_dt < dt * (1 - 1e-9):
        raise DecimationError(f"model sample period {model_dt:g} s is shorter than the signal period {dt:g} s "
                        "(the data cannot be upsampled into information)")
    frac = Fraction(model_dt / dt).limit_denominator(MAX_DENOMINATOR)
    if abs(float(frac) * dt - model_dt) > 1e-9 * model_dt:
        raise DecimationError(f"model sample period {model_dt:g} s is not a rational multiple p/q (q <= "
                        f"{MAX_DENOMINATOR}) of the signal period {dt:g} s")
    return RateRatio(up=frac.denominator, down=frac.numerator)


def resample_columns(data: np.ndarray, ratio: RateRatio, n_out: int | None = None) -> np.ndarray:
    """Low-pass and resample the columns of ``data`` (N, m); ``n_out`` rows (default all).

    Each column's mean is removed before filtering and added back (padtype "mean"), so a large
    operating point (N_GP ~ 100 %, T5 ~ 800 K) does not ring at the window edges.
    Raises DecimationError on non-finite data or too few rows."""
    x = np.asarray(data, dtype=float)
    if x.ndim != 2 or x.shape[0] < 2:
        raise DecimationError("need a 2-D window of at least 2 rows")
    if not np.all(np.isfinite(x)):
        raise DecimationError("window contains NaN or Inf: nothing is filtered across it")
    if ratio.up == ratio.down:
        y = x.copy()
    else:
        y = resample_poly(x, ratio.up, ratio.down, axis=0, padtype="mean")
    if n_out is not None:
        if y.shape[0] < n_out:
            raise DecimationError(f"{x.shape[0]} signal samples give {y.shape[0]} model samples, {n_out} needed")
        y = y[:n_out]
    return y


def resample_window(window: Window, ratio: RateRatio, n_out: int | None = None,
                    hold: tuple[str, ...] = ()) -> Window:
    """The window at the model period. Columns in ``hold`` (flags such as "active") are not filtered
    but subsampled (the value at each model sample's first signal sample). ``start`` stays the
    sample index of the window's first signal sample; rows are model samples."""
    y = resample_columns(window.data, ratio, n_out)
    for name in hold:
        j = window.columns.index(name)
        idx = np.minimum((np.arange(y.shape[0]) * ratio.down) // ratio.up, window.data.shape[0] - 1)
        y[:, j] = window.data[idx, j]
    return Window(start=window.start, columns=window.columns, data=y)
