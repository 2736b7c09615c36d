"""Frequency-response (3.39) and coherence (3.40) estimates from sampled data (scipy.signal, Welch).

G_hat(w) = S_yu(w) / S_uu(w)                 (3.39)
gamma^2(w) = |S_yw|^2 / (S_ww S_yy)          (3.40)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import coherence as _coherence, csd, welch
from gt_ident.hammerstein.errors import SpectralError


@dataclass(frozen=True)
class FRF:
    f_hz: np.ndarray
    G: np.ndarray  # complex response


@dataclass(frozen=True)
class Coherence:
    f_hz: np.ndarray
    gamma2: np.ndarray


def _check(u: np.ndarray, y: np.ndarray, nperseg: int) -> tuple[np.ndarray, np.ndarray]:
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.ndim != 1 or u.shape != y.shape:
        raise SpectralError("u and y must be 1-D of equal length")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise SpectralError("signals contain NaN or Inf")
    if nperseg < 8 or u.size < 2 * nperseg:
        raise SpectralError(f"need at least 2*nperseg = {2 * nperseg} samples (have {u.size})")
    if np.std(u) == 0.0:
        raise SpectralError("input is constant")
    return u, y


def frf(u: np.ndarray, y: np.ndarray, dt: float, nperseg: int = 512) -> FRF:
    """H1 estimate S_yu / S_uu (3.39) with Hann-windowed Welch averaging (detrended means)."""
    u, y = _check(u, y, nperseg)
    f, Suu = welch(u, fs=1.0 / dt, nperseg=nperseg)
    _, Suy = csd(u, y, fs=1.0 / dt, nperseg=nperseg)  # E[U^* Y] = S_yu in (3.39)
    return FRF(f_hz=f, G=Suy / Suu)


def coherence(w: np.ndarray, y: np.ndarray, dt: float, nperseg: int = 512) -> Coherence:
    """Magnitude-squared coherence (3.40)."""
    w, y = _check(w, y, nperseg)
    f, c = _coherence(w, y, fs=1.0 / dt, nperseg=nperseg)
    return Coherence(f_hz=f, gamma2=c)


def model_response(num_q: np.ndarray, den_q: np.ndarray, f_hz: np.ndarray, dt: float) -> np.ndarray:
    """Frequency response of num(q^-1)/den(q^-1) at f_hz (for comparing a model with an FRF)."""
    z1 = np.exp(-1j * 2 * np.pi * np.asarray(f_hz) * dt)
    return np.polyval(np.asarray(num_q)[::-1], z1) / np.polyval(np.asarray(den_q)[::-1], z1)
