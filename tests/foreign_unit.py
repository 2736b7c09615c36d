"""A second, foreign unit for the tests: not gt_sim, a closed-loop Hammerstein data set.

Different from gt_sim in everything gt used to hard-wire: its own speed controller (a proper PI with a
first-order filter, Tustin at 0.2 s, so K(q) has a direct feedthrough), its own valve characteristic
(known to gt only as an 11-point table), a 5 Hz historian, speed and speed reference logged in rpm, the
reference logged *including* the excitation and no separate excitation signal, and a CSV export with
a time column. Contamination is a local loss of flow area Δf as in (3.38).

    doc = profile_doc(); write_profile(path)             # its unit profile
    rec = simulate(6000, seed=1, kappa=0.0)              # healthy;  kappa > 0: contaminated
    write_csv(path, rec)

Used by tests/gt_ident/tools/test_valve_health_cli.py, test_importer.py and the live replay test (onestream).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import control
import numpy as np
import yaml

DT = 0.2                    # s (gt_sim: 0.1)
RATED_RPM = 9500.0
SET_POINT_PCT = 100.0
U_BAR = 55.0                # % span: operating point of the valve
KP, TI, TF = 1.0, 2.5, 0.3  # PI with filter, C(s) = KP (1 + 1/(TI s)) / (TF s + 1)
EXCITATION_PCT = 4.0        # r_e ~ U(-a, a) on the speed reference, i.i.d. per sample
NOISE_PCT = 0.01            # speed sensor noise (std)
DF_CENTER, DF_SIGMA = 57.0, 20.0    # contamination bump (3.38): kappa exp(-(u - c)^2 / sigma)
TABLE_U = np.linspace(0.0, 100.0, 11)


def valve_true(u: np.ndarray) -> np.ndarray:
    """The unit's real nominal valve: a logistic S-curve normalised to f(0) = 0, f(100) = 1."""
    k = 7.0
    x = np.asarray(u, dtype=float) / 100.0
    s = 1.0 / (1.0 + np.exp(-k * (x - 0.5)))
    s0, s1 = 1.0 / (1.0 + np.exp(k * 0.5)), 1.0 / (1.0 + np.exp(-k * 0.5))
    return (s - s0) / (s1 - s0)


def controller_q() -> tuple[list[float], list[float]]:
    """K(q) = num/den in powers of q^-1 (python-control's Tustin, independent of gt_unit.profile)."""
    c = control.tf([KP * TI, KP], [TI * TF, TI, 0.0])
    kd = control.sample_system(c, DT, method="tustin")
    num = np.atleast_1d(np.squeeze(kd.num[0][0])).astype(float)
    den = np.atleast_1d(np.squeeze(kd.den[0][0])).astype(float)
    num = np.concatenate([np.zeros(den.size - num.size), num]) / den[0]
    return num.tolist(), (den / den[0]).tolist()


def profile_doc() -> dict:
    num, den = controller_q()
    return {
        "unit": "foreign-1",
        "sample_period_s": DT,
        "time": {"column": "t", "unit": "s"},
        "signals": {
            "speed": {"column": "N", "unit": "rpm", "rated": RATED_RPM},
            "speed_ref": {"column": "N_ref", "unit": "rpm", "rated": RATED_RPM, "includes_excitation": True},
            "fuel_command": {"column": "u", "unit": "pct", "range": [0.0, 100.0]},
        },
        "speed_controller": {"num": num, "den": den},
        "valve_map": {"u_pct": TABLE_U.tolist(), "w": np.round(valve_true(TABLE_U), 6).tolist()},
        "operating_range": {"load_fraction": [0.3, 1.0]},
        "load_bins": {"width": 0.1},
        "identification": {"window": 2500, "hop": 2500, "tau": 0.02, "model": {"n_a": 2, "n_b": 1, "td": 1}},
        "models": {"cobra_period_s": 0.4, "outer_loop_period_s": 0.4},
    }


def write_profile(path: str | Path) -> Path:
    Path(path).write_text(yaml.safe_dump(profile_doc(), sort_keys=False))
    return Path(path)


@dataclass(frozen=True)
class ForeignRecord:
    t: np.ndarray
    speed_rpm: np.ndarray
    ref_rpm: np.ndarray
    u: np.ndarray
    r_e: np.ndarray       # truth, not in the CSV
    delta_f: np.ndarray   # truth: contamination loss at u


def simulate(n: int, seed: int, kappa: float = 0.0, t0: float = 1.7e9) -> ForeignRecord:
    """Closed loop u = u_bar + K(q)(r_e - y), w = f_true(u) - Δf(u), y = G(q)(w - w_bar) + noise (3.1)-(3.4).

    G(q) = q^-1 b (1 + 0.5 q^-1) / (1 - 1.6 q^-1 + 0.64 q^-2), DC gain 100 % speed per unit flow area."""
    rng = np.random.default_rng(seed)
    num, den = (np.asarray(v) for v in controller_q())
    a1, a2, b = -1.6, 0.64, 100.0 * 0.04 / 1.5
    r_e = rng.uniform(-EXCITATION_PCT, EXCITATION_PCT, n)
    w_bar = float(valve_true(U_BAR))
    y, u, e, v, dw, meas = (np.zeros(n) for _ in range(6))
    dfs = np.zeros(n)
    for k in range(n):
        yk = -a1 * y[k - 1] - a2 * y[k - 2] + b * (dw[k - 1] + 0.5 * dw[k - 2]) if k >= 2 else 0.0
        y[k] = yk
        meas[k] = yk + NOISE_PCT * rng.standard_normal()
        e[k] = r_e[k] - meas[k]
        acc = sum(num[i] * e[k - i] for i in range(num.size) if k - i >= 0)
        acc -= sum(den[i] * v[k - i] for i in range(1, den.size) if k - i >= 0)
        v[k] = acc
        u[k] = U_BAR + v[k]
        dfs[k] = kappa * np.exp(-((u[k] - DF_CENTER) ** 2) / DF_SIGMA)
        dw[k] = valve_true(u[k]) - dfs[k] - w_bar
    speed = (SET_POINT_PCT + meas) * RATED_RPM / 100.0
    ref = (SET_POINT_PCT + r_e) * RATED_RPM / 100.0
    return ForeignRecord(t0 + DT * np.arange(n), speed, ref, u, r_e, dfs)


def write_csv(path: str | Path, rec: ForeignRecord, rows: slice | np.ndarray | None = None) -> Path:
    """The historian export: t [s], N [rpm], N_ref [rpm], u [%]."""
    sel = slice(None) if rows is None else rows
    arr = np.column_stack([rec.t[sel], rec.speed_rpm[sel], rec.ref_rpm[sel], rec.u[sel]])
    np.savetxt(path, arr, delimiter=",", header="t,N,N_ref,u", comments="", fmt=["%.3f", "%.9g", "%.9g", "%.9g"])
    return Path(path)


def imported_bag(folder: str | Path, n: int = 5000, seed: int = 1, kappa: float = 0.0) -> tuple[Path, Path]:
    """The unit's CSV converted by ``gt-import``: (bag folder, profile that reads it) for the replay tests.

    The bag holds only /gt/signals (TurbineSignals, frame_id foreign-1, speed_ref_pct includes the
    excitation, no /gt/excitation: the unit does not log one); the profile maps speed / speed_ref /
    fuel_command to n_gp_pct / speed_ref_pct / fuel_demand_pct with includes_excitation: true."""
    from gt_ident.tools.import_table import main as gt_import

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    csv = write_csv(folder / f"foreign_{seed}.csv", simulate(n, seed, kappa))
    prof = write_profile(folder / "foreign.yaml")
    bag, bag_prof = folder / f"foreign_{seed}_bag", folder / f"foreign_{seed}_bag.yaml"
    if gt_import(["--profile", str(prof), str(csv), str(bag), "--profile-out", str(bag_prof)]) != 0:
        raise RuntimeError("gt-import failed on the foreign unit's CSV")
    return bag, bag_prof
