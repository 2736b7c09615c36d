"""Exact-structure local linearisation of the closed loop (validation truth for chapter 5).

The sampled closed loop (turbine + valve + C11/C22 + sensors, no noise, no excitation) is a
map x(k+1) = F(x(k), v(k)), y(k) = H(x(k), v(k)) per sample.  `linearize` differentiates it by
central finite differences about the trim at a load, giving a discrete state-space model

    x(k+1) = A x(k) + B v(k),   y(k) = C x(k) + D v(k)

with inputs v = [outer_fuel (% span), outer_vigv (deg), omega_d (MW)] — the same additive
channels as u_e1, u_e2 and the load disturbance Ω_d of (5.6) — and outputs
y = [n_gp (%), t5 (K), p2 (kPa), load_power (MW), fuel_demand (% span), vigv_cmd (deg)].
It is the "true" G_ℓ against which identified generalized plants can be checked.  Valid while
no limit is hit and the VIGV mode does not switch.  The (hours-slow, decoupled) bearing states
are left out.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import control
import numpy as np

from .excitation import EXCITATION_OFF
from .simulator import NOISE_OFF, SAMPLE_FIELDS, SimConfig, Simulator
from .valve import f as valve_f

__all__ = ["LinearModel", "linearize", "speed_plant_frf", "INPUT_NAMES", "OUTPUT_NAMES"]

INPUT_NAMES = ("outer_fuel", "outer_vigv", "omega_d")
OUTPUT_NAMES = ("n_gp", "t5", "p2", "load_power", "fuel_demand", "vigv_cmd")
_OUT_IDX = tuple(SAMPLE_FIELDS.index(n) for n in OUTPUT_NAMES)


@dataclass(frozen=True, eq=False)
class LinearModel:
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    dt: float
    load: float
    state_names: tuple[str, ...]
    input_names: tuple[str, ...] = INPUT_NAMES
    output_names: tuple[str, ...] = OUTPUT_NAMES
    u_trim: float = float("nan")        # valve command at the trim [% span]
    valve_slope: float = float("nan")   # df/du at u_trim (actual valve, incl. contamination) [1/% span]

    def to_ss(self) -> control.StateSpace:
        return control.ss(self.a, self.b, self.c, self.d, self.dt)

    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.a)

    def dc_gain(self) -> np.ndarray:
        n = self.a.shape[0]
        return self.c @ np.linalg.solve(np.eye(n) - self.a, self.b) + self.d


def _get_state(sim: Simulator) -> list[float]:
    ring = sim._ring[sim._ri:] + sim._ring[:sim._ri]
    return ([sim._pos, sim._fs] + ring + [sim._wf, sim._theta, sim._wa_l, sim._sh, sim._tc, sim._n,
                                          sim._c11.xi, sim._c11.xf, sim._c22.xi, sim._c22.xf, sim._load_f]
            + list(sim._bear.x))


def _state_names(nd: int) -> tuple[str, ...]:
    return (("positioner", "fuel_system") + tuple(f"delay_{i}" for i in range(nd))
            + ("wf", "vigv", "airflow", "shield", "thermocouple", "speed", "c11_int", "c11_filt",
               "c22_int", "c22_filt", "load_filter", "bearing_1", "bearing_2", "bearing_3"))


def _set_state(sim: Simulator, x: list[float]) -> None:
    nd = sim._nd
    sim._pos, sim._fs = x[0], x[1]
    sim._ring = list(x[2:2 + nd])
    sim._ri = 0
    (sim._wf, sim._theta, sim._wa_l, sim._sh, sim._tc, sim._n, sim._c11.xi, sim._c11.xf, sim._c22.xi,
     sim._c22.xf, sim._load_f) = x[2 + nd:13 + nd]
    sim._bear.x = list(x[13 + nd:16 + nd])


def _one(sim: Simulator, x: list[float], v: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    _set_state(sim, x)
    load_set = sim._load_set
    sim._load_set = load_set + v[2] / sim.config.turbine.omega_max_mw
    try:
        row = sim._advance(v[0], v[1])
    finally:
        sim._load_set = load_set
    return np.array(_get_state(sim)), np.array([row[i] for i in _OUT_IDX])


def linearize(config: SimConfig, load: float | None = None, eps: float = 1e-4) -> LinearModel:
    """Linear model about the trim at `load` (default config.load_fraction), with the deposit held at its
    configured scale (a growing one would change the plant between the perturbation steps)."""
    cfg = replace(config, noise=NOISE_OFF, excitation=EXCITATION_OFF, contamination_onset_s=0.0,
                  contamination_growth_per_day=0.0,
                  load_fraction=config.load_fraction if load is None else load)
    sim = Simulator(cfg)
    x0 = _get_state(sim)
    regulating = sim._regulating
    n, m = len(x0), 3
    xs, ys = _one(sim, x0, (0.0, 0.0, 0.0))
    if np.max(np.abs(xs - np.array(x0))) > 1e-6 * (1.0 + np.max(np.abs(x0))):
        raise RuntimeError("linearize: the trim is not a fixed point of the sampled map")
    a = np.empty((n, n))
    c = np.empty((len(OUTPUT_NAMES), n))
    for j in range(n):
        h = eps * max(1.0, abs(x0[j]))
        xp, xm = list(x0), list(x0)
        xp[j] += h
        xm[j] -= h
        fp, yp = _one(sim, xp, (0.0, 0.0, 0.0))
        fm, ym = _one(sim, xm, (0.0, 0.0, 0.0))
        a[:, j] = (fp - fm) / (2 * h)
        c[:, j] = (yp - ym) / (2 * h)
    b = np.empty((n, m))
    d = np.empty((len(OUTPUT_NAMES), m))
    for j in range(m):
        h = eps * 10.0
        vp = [0.0, 0.0, 0.0]
        vm = [0.0, 0.0, 0.0]
        vp[j], vm[j] = h, -h
        fp, yp = _one(sim, x0, tuple(vp))  # type: ignore[arg-type]
        fm, ym = _one(sim, x0, tuple(vm))  # type: ignore[arg-type]
        b[:, j] = (fp - fm) / (2 * h)
        d[:, j] = (yp - ym) / (2 * h)
    if sim._regulating != regulating:
        raise RuntimeError("linearize: VIGV mode switched during the perturbations")
    names = _state_names(sim._nd)
    # drop the bearing states (they never act back on the turbine and no output here reads them) and
    # disconnected states (C22's states while the VIGV follow the schedule)
    keep = []
    for j in range(n):
        if names[j].startswith("bearing_"):
            continue
        e = np.zeros(n)
        e[j] = 1.0
        idle = (np.allclose(a[j], e, atol=1e-12) and np.allclose(a[:, j], e, atol=1e-12)
                and np.allclose(b[j], 0.0, atol=1e-12) and np.allclose(c[:, j], 0.0, atol=1e-12))
        if not idle:
            keep.append(j)
    k = np.array(keep)
    u0 = sim.trim_point.u
    slope = float((valve_f(u0 + 1e-3, cfg.valve, sim.contamination)
                   - valve_f(u0 - 1e-3, cfg.valve, sim.contamination)) / 2e-3)
    return LinearModel(a[np.ix_(k, k)], b[k], c[:, k], d, sim.dt, float(cfg.load_fraction),
                       tuple(names[j] for j in keep), u_trim=float(u0), valve_slope=slope)


def speed_plant_frf(lm: LinearModel, f_hz: np.ndarray) -> np.ndarray:
    """Frequency response of the chapter-3 plant G(q): w -> y = N_GP - set point (C11 loop open).

    With the speed loop u = C11 (r - y) + outer and y = G f'(ū) u, the closed-loop responses to the
    outer fuel input are T_y = G f' / (1 + C11 G f') and T_u = 1 / (1 + C11 G f'), so
    G = T_y / (T_u f'(ū)).  The C22/VIGV loop stays closed (it is part of the plant G).
    """
    sys = lm.to_ss()
    ty = sys[OUTPUT_NAMES.index("n_gp"), 0]
    tu = sys[OUTPUT_NAMES.index("fuel_demand"), 0]
    z = np.exp(1j * 2.0 * np.pi * np.asarray(f_hz, dtype=float) * lm.dt)
    return np.array([complex(ty(zz)) / complex(tu(zz)) for zz in z]) / lm.valve_slope
