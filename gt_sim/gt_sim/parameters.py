"""The simulator node's parameters without ROS: the table, the apply-or-refuse policy, the mirror of the state.

`SIM_PARAMETERS` is every parameter as a `gt_ros.spec.ParamSpec`: its default and the fields of its
descriptor (the node declares it with `gt_ros.params.descriptor`; a read-only one needs a restart). Scenario
keys take their defaults from `scenario.PARAMETER_DEFAULTS`. rclpy enforces ranges and read-only flags from
the descriptors; `refusal` gives the reason for what a range cannot express, `apply_changes` brings an
accepted change to the running simulator, and the ``*_values`` functions are the parameter values that mirror
the simulator's state after a service changed it (``set_load`` -> ``load_fraction`` ...), so parameters and
simulator stay in step.
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Mapping, Sequence

from gt_ros.spec import ParamSpec, by_name

from . import scenario as sc
from .simulator import SimConfig, Simulator

__all__ = ["EXCITATION_KEYS", "FAULT_KEYS", "SIM_PARAMETERS", "apply_changes", "default_value",
           "excitation_values", "fault_values", "load_values", "ramp_refusal", "refusal", "restart_parameters"]


_TABLE = (
    ParamSpec("rate_hz", None, "output sampling rate [Hz]", 4.0, 10.0, read_only=True),
    ParamSpec("substeps", None, "integration steps per sample", 1, 100, True, integer=True),
    ParamSpec("load_fraction", None, "load set point Omega-bar (a change is a step, like set_load)", 0.4, 0.9),
    ParamSpec("seed", None, "seed of all randomness", 0, 2**32 - 1, True, integer=True),
    ParamSpec("noise_scale", None, "factor on every sensor noise level", 0.0, 100.0, True),
    ParamSpec("unit", None, "unit index (bearing / lube-oil parameters)", 0, 2, True, integer=True),
    ParamSpec("excitation_r_e_amp_pct", None, "excitation half-width on the speed reference [% rated]", 0.0, 20.0),
    ParamSpec("excitation_fuel_amp", None, "excitation on the fuel command, fraction of its steady value", 0.0, 1.0),
    ParamSpec("excitation_vigv_amp", None, "excitation on the VIGV command, fraction of its steady value", 0.0, 1.0),
    ParamSpec("excitation_load_amp", None, "excitation on the load, fraction of max power", 0.0, 1.0),
    ParamSpec("fault_enabled", None, "valve sulphur contamination (3.38) on/off, like set_fault"),
    ParamSpec("fault_scale", None, "contamination scale factor on kappa (3.38); with growth the scale at deposit "
              "day 0 (a change restarts the deposit there, like set_fault)", 0.0, 100.0),
    ParamSpec("fault_onset_s", None, "simulated time the configured fault appears [s]", 0.0, 1e9, True),
    ParamSpec("fault_kappa", None, "contamination depths kappa_i (3.38), one per deposit"),
    ParamSpec("fault_c_pct", None, "contamination centres c_i [% span] (3.38)"),
    ParamSpec("fault_sigma", None, "contamination widths sigma_i [(% span)^2] (3.38)"),
    ParamSpec("fault_growth_per_day", None, "growth of the contamination scale (3.38) per deposit day after the "
              "onset; 0 = a constant deposit, > 0 needs fault_enabled; a change keeps the "
              "deposit's scale and changes its slope from now", 0.0, 100.0),
    ParamSpec("fault_days_per_hour", None, "deposit days per simulated hour, the time compression of the growth "
              "(1/24 = real time, 240 = 40 deposit days in 10 minutes)", 0.0,
              sc.DAYS_PER_HOUR_MAX),
    ParamSpec("real_time_factor", 1.0, "simulated / wall seconds, at most (also in lockstep); 0 = as fast as "
              "possible", 0.0, 10000.0),
    ParamSpec("lockstep", False, "wait for the outer-loop command of each sample", read_only=True),
    ParamSpec("lockstep_timeout_s", 1.0, "wall seconds to wait for a command before going on", 0.05, 60.0),
    ParamSpec("lockstep_max_timeouts", 5, "timeouts in a row after which the partner counts as dead and the "
              "simulator free-runs until it answers again", 1, 10000, integer=True),
    ParamSpec("lost_partner_ramp", [5.0, 4.0], "while the lockstep partner is lost, its last command ramps to zero "
              "at [fuel %/s, VIGV deg/s] (bumpless, like the supervisor's fallback); each > 0"),
    ParamSpec("lockstep_start_timeout_s", 30.0, "wall seconds to wait for the peers at start", 0.0, 3600.0, True),
    ParamSpec("min_subscribers", 0, "wait for this many <ns>/signals readers at start", 0, 100, True, integer=True),
    ParamSpec("min_excitation_subscribers", 0, "... and <ns>/excitation readers", 0, 100, True, integer=True),
    ParamSpec("min_truth_subscribers", 0, "... and <ns>/truth readers (a recorder)", 0, 100, True, integer=True),
    ParamSpec("duration_s", 0.0, "simulated seconds, then exit; 0 = forever", 0.0, 1e9),
    ParamSpec("unit_id", "unit1", "unit name written to header.frame_id"),
    ParamSpec("scenario_file", "", "scenario YAML applied at start", read_only=True),
    ParamSpec("diagnostics_period_s", 1.0, "wall seconds between /diagnostics messages", 0.1, 60.0, True),
)
#: By name; a default of None in `_TABLE` is the scenario default.
SIM_PARAMETERS: dict[str, ParamSpec] = by_name(
    replace(s, default=sc.PARAMETER_DEFAULTS[s.name]) if s.default is None else s for s in _TABLE)
EXCITATION_KEYS = ("excitation_r_e_amp_pct", "excitation_fuel_amp", "excitation_vigv_amp", "excitation_load_amp")
FAULT_KEYS = ("fault_enabled", "fault_scale", "fault_kappa", "fault_c_pct", "fault_sigma")

SIM_TIME_REFUSED = "use_sim_time: the simulator publishes /clock; it runs on wall time"


def default_value(name: str) -> Any:
    """The value a parameter is declared with: its own default, or the scenario default."""
    return SIM_PARAMETERS[name].default


def ramp_refusal(ramp: Sequence[float]) -> str | None:
    """Why ``lost_partner_ramp`` is unusable (it must be two finite rates > 0), or None."""
    if len(ramp) == 2 and all(math.isfinite(r) and r > 0 for r in ramp):
        return None
    return f"lost_partner_ramp must be 2 values > 0, got {list(ramp)}"


def refusal(new: Mapping[str, Any], current: Mapping[str, Any]) -> str | None:
    """Why the change ``new`` (name -> value) on top of the scenario keys ``current`` cannot be applied, or None.

    The fault shape is checked whether the fault is on now or later; a growing deposit needs the fault."""
    if new.get("use_sim_time"):
        return SIM_TIME_REFUSED
    cur = {**current, **new}
    try:
        if any(k in new for k in FAULT_KEYS):
            sc.contamination(True, float(cur["fault_scale"]), cur["fault_kappa"], cur["fault_c_pct"],
                             cur["fault_sigma"])
        if any(k in new for k in (*sc.GROWTH_KEYS, "fault_enabled")):
            sc.growth(cur)
    except (ValueError, TypeError) as exc:
        return f"fault parameters refused: {exc}"
    if "lost_partner_ramp" in new:
        return ramp_refusal(new["lost_partner_ramp"])
    return None


def apply_changes(sim: Simulator, names: set[str], cur: Mapping[str, Any]) -> None:
    """Apply the accepted changes of ``names`` (values in ``cur``) to the running simulator."""
    if "load_fraction" in names:
        sc.apply_load(sim, float(cur["load_fraction"]), 0.0)
    if names & set(EXCITATION_KEYS):
        amps = [float(cur[k]) for k in EXCITATION_KEYS]
        sc.apply_excitation(sim, any(a > 0 for a in amps), *amps, 0)
    if names & set(FAULT_KEYS):
        sc.apply_fault(sim, bool(cur["fault_enabled"]), float(cur["fault_scale"]), cur["fault_kappa"],
                       cur["fault_c_pct"], cur["fault_sigma"])
    if names & set(sc.GROWTH_KEYS):
        sc.apply_growth(sim, float(cur["fault_growth_per_day"]), float(cur["fault_days_per_hour"]))


def load_values(sim: Simulator) -> dict[str, Any]:
    """The load parameter mirroring the simulator's set point."""
    return {"load_fraction": float(sim.load_setpoint)}


def fault_values(sim: Simulator) -> dict[str, Any]:
    """The fault parameters mirroring the simulator's contamination (its shape only while it is on)."""
    cont = sim.contamination
    values: dict[str, Any] = {"fault_enabled": cont is not None,
                              "fault_growth_per_day": sim.contamination_growth_per_day}
    if cont is not None:
        values.update(fault_scale=float(cont.scale), fault_kappa=list(cont.kappa), fault_c_pct=list(cont.c),
                      fault_sigma=list(cont.sigma))
    return values


def excitation_values(sim: Simulator) -> dict[str, Any]:
    """The excitation parameters mirroring the simulator's excitation."""
    exc = sim.excitation
    return dict(zip(EXCITATION_KEYS, (exc.speed_ref, exc.fuel, exc.vigv, exc.load)))


def restart_parameters(params: Mapping[str, Any], scenario_yaml: str, dt: float) -> tuple[dict[str, Any],
                                                                                          SimConfig]:
    """The scenario keys and config of a restart: ``params`` updated by the scenario text, checked.

    Raises ValueError with the reason (a running simulator keeps its sample period ``dt``)."""
    new = {**params, **sc.parse_scenario(scenario_yaml)}
    config = sc.config_from_parameters(new)
    if abs(1.0 / config.sample_rate_hz - dt) > 1e-12:
        raise ValueError("a scenario cannot change rate_hz of a running simulator")
    return new, config
