"""Scenario parameters of the simulator: flat key/value settings <-> `SimConfig` (no ROS).

The same flat keys are the node's ROS parameters, the keys of a scenario YAML file (or of the
SetScenario service's text) and the keys of ``gt_sim/config/sim.yaml``. Every value is checked
here, before anything is applied: a bad request raises ValueError with the reason and leaves the
running simulation untouched.
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import yaml

from .bearing import UNIT_BEARINGS
from .excitation import ExcitationConfig
from .simulator import DAYS_PER_HOUR_MAX, REAL_TIME_DAYS_PER_HOUR, NoiseConfig, SimConfig, Simulator
from .simulator import _check_finite
from .valve import Contamination

#: Every scenario key with its default (the types are the ROS parameter types).
PARAMETER_DEFAULTS: dict[str, Any] = {
    "rate_hz": 10.0,                 # output sampling [Hz], 4..10
    "substeps": 5,                   # fixed internal integration steps per sample
    "load_fraction": 0.7,            # initial load set point Omega-bar, 0.4..0.9
    "seed": 0,                       # one seed for all randomness
    "noise_scale": 1.0,              # multiplies every default sensor noise level (0 = noise-free)
    "unit": 0,                       # unit index 0..2 (bearing / lube-oil parameters differ per unit)
    "excitation_r_e_amp_pct": 0.0,   # uniform half-width on the speed reference [% rated]
    "excitation_fuel_amp": 0.0,      # on the fuel command, fraction of its steady value
    "excitation_vigv_amp": 0.0,      # on the VIGV command, fraction of its steady value
    "excitation_load_amp": 0.0,      # on the load, fraction of max power
    "fault_enabled": False,          # sulphur contamination (3.38)
    "fault_scale": 1.0,
    "fault_onset_s": 0.0,            # simulated time at which the fault appears (0 = from the start)
    "fault_kappa": [0.02, 0.03],
    "fault_c_pct": [55.0, 60.0],
    "fault_sigma": [20.0, 10.0],
    "fault_growth_per_day": 0.0,     # the (3.38) scale grows by this per deposit day after the onset (0 = constant)
    "fault_days_per_hour": REAL_TIME_DAYS_PER_HOUR,  # deposit days per simulated hour (1/24 = real time)
}

#: The keys of a growing deposit (3.38): growth per deposit day and deposit days per simulated hour.
GROWTH_KEYS = ("fault_growth_per_day", "fault_days_per_hour")


def _num(params: Mapping[str, Any], key: str) -> float:
    """``params[key]`` as a finite float (a bool is no number here)."""
    v = params[key]
    if isinstance(v, bool):
        raise ValueError(f"{key} must be a number, got {v!r}")
    return _check_finite(key, v)


def _int(params: Mapping[str, Any], key: str, lo: int, hi: int) -> int:
    v = params[key]
    if isinstance(v, bool) or not isinstance(v, int) or not (lo <= v <= hi):
        raise ValueError(f"{key} must be an integer in [{lo}, {hi}], got {v!r}")
    return int(v)


def contamination(enabled: bool, scale: float, kappa: Sequence[float] = (), c: Sequence[float] = (),
                  sigma: Sequence[float] = (), base: Contamination | None = None) -> Contamination | None:
    """The (3.38) fault from request values; empty shape arrays keep ``base``'s (or the defaults)."""
    if not enabled:
        return None
    ref = base if base is not None else Contamination()
    return Contamination(
        kappa=tuple(kappa) if len(kappa) else ref.kappa,
        c=tuple(c) if len(c) else ref.c,
        sigma=tuple(sigma) if len(sigma) else ref.sigma,
        scale=float(scale),
    )


def growth(params: Mapping[str, Any]) -> tuple[float, float]:
    """(fault_growth_per_day, fault_days_per_hour) from the flat keys, checked: finite, growth >= 0 and only
    with fault_enabled (a deposit must be there to grow), 0 <= days per hour <= DAYS_PER_HOUR_MAX."""
    g, d = _num(params, "fault_growth_per_day"), _num(params, "fault_days_per_hour")
    if g < 0.0:
        raise ValueError(f"fault_growth_per_day must be >= 0, got {g}")
    if not 0.0 <= d <= DAYS_PER_HOUR_MAX:
        raise ValueError(f"fault_days_per_hour must be within 0..{DAYS_PER_HOUR_MAX:g} deposit days per simulated "
                         f"hour (at most one deposit day per simulated second), got {d}")
    if g > 0.0 and not bool(params["fault_enabled"]):
        raise ValueError(f"fault_growth_per_day = {g} needs fault_enabled: there is no deposit to grow")
    return g, d


def excitation(r_e_amp_pct: float, fuel: float, vigv: float, load: float) -> ExcitationConfig:
    return ExcitationConfig(speed_ref=float(r_e_amp_pct), fuel=float(fuel), vigv=float(vigv), load=float(load))


def config_from_parameters(params: Mapping[str, Any]) -> SimConfig:
    """Build and validate a SimConfig from the flat keys (missing keys take their defaults)."""
    unknown = sorted(set(params) - set(PARAMETER_DEFAULTS))
    if unknown:
        raise ValueError(f"unknown scenario keys: {', '.join(unknown)}")
    p = {**PARAMETER_DEFAULTS, **params}
    rate = _num(p, "rate_hz")
    if not 4.0 <= rate <= 10.0:
        raise ValueError(f"rate_hz must be within 4..10 Hz, got {rate}")
    noise_scale = _num(p, "noise_scale")
    if noise_scale < 0.0:
        raise ValueError(f"noise_scale must be >= 0, got {noise_scale}")
    base_noise = NoiseConfig()
    noise = NoiseConfig(**{f: getattr(base_noise, f) * noise_scale for f in base_noise.__dataclass_fields__})
    unit = _int(p, "unit", 0, len(UNIT_BEARINGS) - 1)
    cont = contamination(bool(p["fault_enabled"]), _num(p, "fault_scale"), p["fault_kappa"], p["fault_c_pct"],
                         p["fault_sigma"])
    onset = _num(p, "fault_onset_s")
    if onset < 0.0:
        raise ValueError(f"fault_onset_s must be >= 0, got {onset}")
    growth_per_day, days_per_hour = growth(p)
    return SimConfig(
        sample_rate_hz=rate,
        substeps=_int(p, "substeps", 1, 100),
        load_fraction=_num(p, "load_fraction"),
        seed=_int(p, "seed", 0, 2**32 - 1),
        noise=noise,
        excitation=excitation(_num(p, "excitation_r_e_amp_pct"), _num(p, "excitation_fuel_amp"),
                              _num(p, "excitation_vigv_amp"), _num(p, "excitation_load_amp")),
        contamination=cont,
        contamination_onset_s=onset,
        contamination_growth_per_day=growth_per_day,
        deposit_days_per_hour=days_per_hour,
        bearing=UNIT_BEARINGS[unit],
    )


def parse_scenario(text: str) -> dict[str, Any]:
    """Scenario YAML text -> flat keys (validated only for shape here; values in config_from_parameters)."""
    try:
        data = yaml.safe_load(text) if text.strip() else {}
    except yaml.YAMLError as exc:
        raise ValueError(f"scenario is not valid YAML: {exc}") from exc
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ValueError("scenario must be a mapping of scenario keys")
    return data


def apply_load(sim: Simulator, fraction: float, ramp_per_s: float) -> str:
    ramp = float(ramp_per_s)
    if not math.isfinite(ramp) or ramp < 0.0:
        raise ValueError(f"ramp_per_s must be finite and >= 0, got {ramp_per_s!r}")
    sim.set_load(float(fraction), ramp if ramp > 0.0 else None)
    return f"load set point {float(fraction):.3f}" + (f" (ramp {ramp:g}/s)" if ramp > 0 else " (step)")


def apply_fault(sim: Simulator, enabled: bool, scale: float, kappa: Sequence[float], c: Sequence[float],
                sigma: Sequence[float]) -> str:
    cont = contamination(enabled, scale, kappa, c, sigma, base=sim.contamination)
    sim.set_fault(cont)
    if cont is None:
        return "fault off"
    g = sim.contamination_growth_per_day
    return f"fault on, scale {cont.scale:g}, kappa {cont.kappa}" + (f", growing {g:g} per day" if g > 0 else "")


def apply_growth(sim: Simulator, growth_per_day: float, days_per_hour: float) -> str:
    """A new deposit growth (3.38) from now on: the deposit keeps its scale and age, only the slope changes."""
    sim.set_growth(float(growth_per_day), float(days_per_hour))
    g, d = sim.contamination_growth_per_day, sim.deposit_days_per_hour
    return f"deposit growth {g:g} per day, {d:g} deposit days per simulated hour" if g > 0 else "deposit constant"


def apply_excitation(sim: Simulator, enabled: bool, r_e: float, fuel: float, vigv: float, load: float,
                     seed: int) -> str:
    exc = excitation(r_e, fuel, vigv, load) if enabled else ExcitationConfig()
    sim.set_excitation(exc, seed=int(seed) if seed else None)
    return f"excitation {'on' if exc.active else 'off'}: {exc}"

