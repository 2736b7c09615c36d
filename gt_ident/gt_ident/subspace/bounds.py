"""Argument checks and resource bounds of a subspace identification request, decided before any work.

Refused up front, each with the reason (ValueError, TypeError for wrong types):

* ``order`` / ``rows`` not integers (bool and float are refused, numpy integers accepted), ``rows`` < 2,
  ``order`` < 1; ``dt`` not a finite positive number (``dt = 0`` would make a continuous-time model);
  complex or non-numeric data (``real_signal``).
* rows vs data: every segment needs 2*rows samples; the block-Hankel matrix of 2ℓ(n_u+n_y) rows needs at
  least as many columns (else its Gram is singular and no LQ factor exists); Sontag's bound (section 4.2.2),
  j >= (L+n+1) n_u + L + n with L = 2ℓ, caps the order the data can carry (``max_supported_order``).
* memory: ``memory_estimate`` (bytes, the peak of the subspace step and of the regression at the largest
  order considered) above ``max_memory`` (default 4 GiB).
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["DEFAULT_MAX_MEMORY", "check_dt", "check_int", "check_request", "max_supported_order",
           "memory_estimate", "real_signal"]

DEFAULT_MAX_MEMORY = 4 << 30
_CHUNK = 1 << 14


def check_int(name: str, value: object, low: int) -> int:
    """``value`` as an int >= ``low``; TypeError for a non-integer (incl. bool / float), ValueError below."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer, got {value!r} ({type(value).__name__})")
    if value < low:
        raise ValueError(f"{name} must be >= {low}, got {value}")
    return int(value)


def check_dt(dt: object) -> float:
    """The sample period as a finite positive float (dt = 0 would silently mean continuous time)."""
    if isinstance(dt, bool) or not isinstance(dt, (int, float, np.integer, np.floating)):
        raise TypeError(f"dt must be a positive number of seconds, got {dt!r}")
    if not math.isfinite(float(dt)) or float(dt) <= 0.0:
        raise ValueError(f"dt must be finite and > 0 (a discrete-time sample period), got {dt!r}")
    return float(dt)


def real_signal(x: object, name: str) -> np.ndarray:
    """``x`` as a real float64 array; complex, boolean-object or non-numeric data are refused."""
    a = np.asarray(x)
    if np.iscomplexobj(a):
        raise TypeError(f"{name} is complex: subspace identification here is for real signals (pass the real "
                        "and imaginary parts as separate channels if that is what they are)")
    if a.dtype.kind not in "biuf":
        raise TypeError(f"{name} must be numeric, got dtype {a.dtype}")
    return np.asarray(a, dtype=float)


def max_supported_order(lengths: Sequence[int], rows: int, n_u: int) -> int:
    """Largest n with Sontag's j >= (L+n+1) n_u + L + n on the concatenated columns (L = 2*rows)."""
    win = 2 * rows
    j = int(np.sum(np.asarray(lengths, dtype=np.int64) - win + 1))
    return (j - win - (win + 1) * n_u) // (n_u + 1)


def memory_estimate(n_u: int, n_y: int, rows: int, n: int, n_samples: int, n_segments: int) -> int:
    """Peak bytes (approximate, an upper estimate) of the subspace step and of the regression at order n."""
    k = 2 * rows * (n_u + n_y)
    subspace = 8 * (8 * k * k + 3 * (_CHUNK + k) * k)
    q = n * n_u + n_u + 1
    regression = 8 * (4 * n * n_u * n_y * _CHUNK + 3 * n_y * _CHUNK * q
                      + n_segments * (n_y * n * (q + n) + 2 * n * (n_u + 1) * n_y))
    data = 8 * 3 * n_samples * (n_u + n_y)
    return int(data + max(subspace, regression))


def check_request(lengths: np.ndarray, n_u: int, n_y: int, rows: int, order: int | None,
                  max_memory: int = DEFAULT_MAX_MEMORY) -> int:
    """Refuse a request the data or the memory cannot carry; returns the largest order considered."""
    win = 2 * rows
    if np.any(lengths < win):
        k = int(np.argmin(lengths))
        raise ValueError(f"segment {k} has {int(lengths[k])} samples; each segment needs at least 2*rows = {win}")
    j = int(np.sum(lengths - win + 1))
    k_rows = win * (n_u + n_y)
    if j < k_rows:
        cap = (int(np.sum(lengths)) + lengths.size) // (2 * (n_u + n_y + lengths.size))
        raise ValueError(f"rows = {rows} is too many for the data: the block-Hankel matrix has 2*rows*(n_u+n_y) = "
                         f"{k_rows} rows but only j = {j} columns; use rows <= {cap}")
    n_cap = max_supported_order(lengths, rows, n_u)
    n_max = max(1, min((rows - 1) * n_y, win - 1))
    if order is not None and order > n_cap:
        raise ValueError(f"too little data for order {order}: Sontag's bound j >= (L+n+1)n_u + L + n (L = 2*rows = "
                         f"{win}) needs more than the j = {j} Hankel columns; these data carry at most n = "
                         f"{max(n_cap, 0)} at rows = {rows}")
    if n_cap < 1:
        raise ValueError(f"too little data: {j} Hankel columns cannot carry even order 1 at rows = {rows} "
                         f"(Sontag's bound needs {(win + 2) * n_u + win + 1})")
    n_top = min(n_max, n_cap) if order is None else order
    need = memory_estimate(n_u, n_y, rows, n_top, int(np.sum(lengths)), int(lengths.size))
    if need > max_memory:
        raise ValueError(f"the request needs about {need / 2**20:.0f} MiB (rows = {rows}, order up to {n_top}, "
                         f"{lengths.size} segments), more than max_memory = {max_memory / 2**20:.0f} MiB; lower rows "
                         "or the order, or raise max_memory")
    return min(n_max, n_cap)
