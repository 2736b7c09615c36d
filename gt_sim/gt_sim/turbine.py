"""Single-shaft gas turbine (Rowen's simplified model, extended for a DLE engine with VIGV).

Per-unit structure (Rowen 1983, "Simplified mathematical representations of heavy-duty gas
turbines"; here with an island-mode generator load):

    w (valve flow area, static f(u)) -> positioner lag -> fuel-system lag -> combustor delay
      -> fuel flow Wf [pu] = k_wf * w
    VIGV command -> actuator lag -> airflow Wa = N (wa_min + (1 - wa_min) g), g = opening 0..1
      -> compressor-discharge lag
    torque  tau_m = k_t (Wf - wf_nl)^gamma + d_t (1 - N) + k_a (1 - Wa)     [pu]
            (gamma > 1: part-load thermal efficiency falls, so the fuel->torque gain
            rises with load; together with the equal-percentage valve this makes the loop
            gains vary markedly over 0.4..0.9, the nonlinearity chapter 5's scalings absorb)
    shaft   M dN/dt = tau_m - P_e / N,   P_e = P_d (1 + d_l (N - 1))         [pu, P_d demand]
    T5      T5 = t5_base + t5_gain (Wf / Wa)^t5_exp                         [K]
            measured through radiation shield (k4 + k5/(tau_sh s + 1)) and thermocouple lag
    P2      P2 = p_amb (1 + pr_gain Wa (1 - p2_fuel + p2_fuel Wf))           [kPa]

VIGV: below 50 % load they follow a schedule of the (filtered) load fraction; above 50 %
they regulate T5 to a load-dependent reference (dry-low-emissions operation).

This module holds parameters, the static relations and the trim; the time stepping is in
`simulator.py` (float-only for speed).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from scipy.optimize import brentq

from .valve import Contamination, ValveParams, invert_f

__all__ = ["TurbineParams", "DEFAULT_TURBINE", "TrimPoint", "trim", "LOAD_MIN", "LOAD_MAX"]

LOAD_MIN = 0.4
LOAD_MAX = 0.9


@dataclass(frozen=True)
class TurbineParams:
    omega_max_mw: float = 5.5          # maximum net output power Ω_MAX (Taurus-60 class)
    m_s: float = 7.0                   # 2H, shaft + generator inertia [s]
    d_turb: float = 0.5                # Rowen's speed term in the torque [pu/pu]
    d_load: float = 1.0                # load-frequency dependence [pu/pu]
    k_wf: float = 2.843                # fuel flow [pu] per unit effective flow area
    wf_noload: float = 0.23            # no-load fuel flow [pu]
    k_torque: float = 1.48             # torque per (fuel above no-load)^gamma [pu]
    torque_exp: float = 1.5            # gamma
    k_air_torque: float = 0.1          # torque gain when airflow (compressor work) drops [pu/pu]
    tau_fuel_s: float = 0.4            # fuel-system lag
    combustor_delay_s: float = 0.05    # combustion + transport delay
    vigv_min_deg: float = 0.0
    vigv_max_deg: float = 60.0
    tau_vigv_s: float = 0.3            # VIGV actuator lag
    wa_min: float = 0.65               # airflow at closed vanes, rated speed [pu]
    tau_cd_s: float = 0.2              # compressor discharge volume lag
    t5_base_k: float = 600.0
    t5_gain_k: float = 350.0
    t5_exp: float = 0.8
    tau_tc_s: float = 2.5              # thermocouple lag
    shield_k4: float = 0.8             # radiation shield: k4 + k5/(tau_sh s + 1)
    shield_k5: float = 0.2
    tau_shield_s: float = 15.0
    p_amb_kpa: float = 101.325
    pr_gain: float = 11.2
    p2_fuel: float = 0.25
    sched_deg_at_04: float = 18.0      # VIGV schedule below 50 % load (linear in load fraction)
    sched_deg_per_load: float = 60.0
    t5_ref_at_05: float = 0.0          # 0 -> continuous with the schedule at 50 % (computed)
    t5_ref_per_load: float = 70.0      # K per unit load fraction above 50 %
    regulate_above: float = 0.5
    regulate_hysteresis: float = 0.01
    tau_load_filter_s: float = 20.0    # filter on Ω̄ for schedule / T5 reference
    lube_nominal_kpa: float = 250.0

    def __post_init__(self) -> None:
        for name, v in self.__dict__.items():
            if not math.isfinite(float(v)):
                raise ValueError(f"TurbineParams.{name} must be finite")
        for name in ("omega_max_mw", "m_s", "k_wf", "k_torque", "tau_fuel_s", "tau_vigv_s",
                     "tau_cd_s", "tau_tc_s", "tau_shield_s", "tau_load_filter_s", "lube_nominal_kpa"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"TurbineParams.{name} must be > 0")
        if self.torque_exp < 1.0:
            raise ValueError("TurbineParams.torque_exp must be >= 1")
        if self.combustor_delay_s < 0.0:
            raise ValueError("TurbineParams.combustor_delay_s must be >= 0")
        if not (0.0 < self.wa_min < 1.0):
            raise ValueError("TurbineParams.wa_min must be in (0, 1)")
        if self.vigv_max_deg <= self.vigv_min_deg:
            raise ValueError("TurbineParams: vigv_max_deg must exceed vigv_min_deg")

    # --- static relations (floats) ---------------------------------------------------------
    def airflow(self, theta_deg: float, n: float) -> float:
        g = (theta_deg - self.vigv_min_deg) / (self.vigv_max_deg - self.vigv_min_deg)
        return n * (self.wa_min + (1.0 - self.wa_min) * g)

    def torque(self, wf: float, n: float, wa: float) -> float:
        return (self.k_torque * max(wf - self.wf_noload, 0.0) ** self.torque_exp
                + self.d_turb * (1.0 - n) + self.k_air_torque * (1.0 - wa))

    def t5(self, wf: float, wa: float) -> float:
        phi = max(wf, 1e-6) / max(wa, 1e-6)
        return self.t5_base_k + self.t5_gain_k * phi ** self.t5_exp

    def p2(self, wf: float, wa: float) -> float:
        return self.p_amb_kpa * (1.0 + self.pr_gain * wa * (1.0 - self.p2_fuel + self.p2_fuel * wf))

    def schedule(self, load: float) -> float:
        th = self.sched_deg_at_04 + self.sched_deg_per_load * (load - 0.4)
        return min(max(th, self.vigv_min_deg), self.vigv_max_deg)

    def t5_ref(self, load: float) -> float:
        base = self.t5_ref_at_05
        if base == 0.0:
            base = self._t5_at_schedule_05()
        return base + self.t5_ref_per_load * (load - self.regulate_above)

    def _t5_at_schedule_05(self) -> float:
        th = self.schedule(self.regulate_above)
        wa = self.airflow(th, 1.0)
        wf = self._wf_for_load(self.regulate_above, wa)
        return self.t5(wf, wa)

    def _wf_for_load(self, load: float, wa: float) -> float:
        # steady state at N = 1: k_t (Wf - wf_nl)^gamma + k_a (1 - Wa) = P_e = load
        p = load - self.k_air_torque * (1.0 - wa)
        if p <= 0.0:
            raise ValueError(f"load {load} below the no-load torque of the engine")
        return self.wf_noload + (p / self.k_torque) ** (1.0 / self.torque_exp)


DEFAULT_TURBINE = TurbineParams()


@dataclass(frozen=True)
class TrimPoint:
    """Steady state at N = 1 and load fraction `load` (no excitation, no noise)."""

    load: float
    u: float            # valve command [% span]
    w: float            # static flow area f(u)
    wf: float           # fuel flow [pu]
    theta_deg: float    # VIGV angle
    wa: float           # airflow [pu]
    t5_k: float
    t5_ref_k: float
    p2_kpa: float
    regulating: bool    # True if the VIGV regulate T5 at this load


def trim(load: float, tp: TurbineParams = DEFAULT_TURBINE, vp: ValveParams | None = None,
         cont: Contamination | None = None) -> TrimPoint:
    """Solve the steady state at rated speed for a load fraction in [0.4, 0.9]."""
    if vp is None:
        vp = ValveParams()
    if not math.isfinite(load):
        raise ValueError(f"load fraction must be finite, got {load!r}")
    if not (LOAD_MIN - 1e-12 <= load <= LOAD_MAX + 1e-12):
        raise ValueError(f"load fraction {load} outside the operating range [{LOAD_MIN}, {LOAD_MAX}]")
    regulating = load > tp.regulate_above
    t5r = tp.t5_ref(load)
    if regulating:
        def resid(th: float) -> float:
            wa = tp.airflow(th, 1.0)
            return tp.t5(tp._wf_for_load(load, wa), wa) - t5r
        lo, hi = tp.vigv_min_deg, tp.vigv_max_deg
        if resid(lo) * resid(hi) > 0.0:
            raise ValueError(f"trim: T5 reference {t5r:.1f} K not reachable with the VIGV at load {load}")
        th = brentq(resid, lo, hi, xtol=1e-12)
    else:
        th = tp.schedule(load)
    wa = tp.airflow(th, 1.0)
    wf = tp._wf_for_load(load, wa)
    w = wf / tp.k_wf
    u = invert_f(w, vp, cont)
    return TrimPoint(load=load, u=u, w=w, wf=wf, theta_deg=th, wa=wa, t5_k=tp.t5(wf, wa),
                     t5_ref_k=t5r, p2_kpa=tp.p2(wf, wa), regulating=regulating)
