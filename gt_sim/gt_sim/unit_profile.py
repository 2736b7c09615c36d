"""The unit profile of the simulated unit, generated from gt_sim's own parameters.

gt_ident and gt_control know a unit only through its profile (gt_unit.profile); gt_sim is one
unit among others and ships ``profiles/gt_sim.yaml`` in its share folder. That file is written by

    python -m gt_sim.unit_profile > gt_sim/profiles/gt_sim.yaml

and tests/gt_sim/test_unit_profile.py regenerates it and compares, so it cannot drift from the
simulator: K(q) is C11's PI design (ZOH, `gt_sim.controllers`), f0 is the valve polynomial (3.38)
(`gt_sim.valve`), the sample period, operating range, input delay and signal fields are the simulator's.

Its ``opcua:`` section is the plant emulator's (`gt_sim.opcua_plant`): the tags of `gt_sim.plant_tags`,
the endpoint the emulator listens on by default, the bridge's certificate, key and trust folder as
``gt-plant certs opcua`` writes them next to the profile, and authority limits equal to the outer loop's own
saturation and rate limits (gt_control's ``u_max`` and ``rate_max``), so neither the bridge's gate nor the
plant's clamps a command the controller considers legal.
"""
from __future__ import annotations

import sys

import yaml

from gt_sim import plant_tags as tags
from gt_sim.controllers import C11_DESIGN
from gt_sim.simulator import SimConfig, Simulator

__all__ = ["ENDPOINT", "LIMITS", "LOAD_RANGE", "opcua_section", "profile_dict", "profile_yaml"]

#: The load fractions SimConfig accepts (its validation range).
LOAD_RANGE = (0.4, 0.9)

#: role -> (topic, field, unit) of what gt_sim publishes (TurbineSignals on /gt/signals, Excitation on /gt/excitation).
_SIGNALS = {
    "speed": ("/gt/signals", "n_gp_pct", "pct"),
    "speed_ref": ("/gt/signals", "speed_ref_pct", "pct"),
    "speed_excitation": ("/gt/excitation", "r_e_pct", "pct"),
    "fuel_command": ("/gt/signals", "fuel_demand_pct", "pct"),
    "fuel_excitation": ("/gt/excitation", "u_e1_pct", "pct"),
    "t5": ("/gt/signals", "t5_k", "K"),
    "t5_ref": ("/gt/signals", "t5_ref_k", "K"),
    "p2": ("/gt/signals", "p2_kpa", "kPa"),
    "vigv_command": ("/gt/signals", "vigv_cmd_deg", "deg"),
    "vigv_excitation": ("/gt/excitation", "u_e2_deg", "deg"),
    "load_fraction": ("/gt/signals", "load_fraction", "fraction"),
    "load_power": ("/gt/signals", "load_power_mw", "MW"),
    "load_disturbance": ("/gt/excitation", "omega_d_mw", "MW"),
    "lube_oil_pressure": ("/gt/signals", "lube_oil_pressure_kpa", "kPa"),
    "bearing_temperature_23": ("/gt/signals", "t_brg23_k", "K"),
    "bearing_temperature_thrust": ("/gt/signals", "t_gpthrust_k", "K"),
    "excitation_active": ("/gt/excitation", "active", "flag"),
}

#: Where the plant emulator listens unless told otherwise (loopback).
ENDPOINT = "opc.tcp://127.0.0.1:4840/gt/gt_sim"
#: gt's authority over the emulated plant: gt_control's u_max (5 % fuel, 5 deg VIGV) and rate_max (20 /s each).
LIMITS = {"fuel_offset_pct": 5.0, "vigv_offset_deg": 5.0, "fuel_rate_pct_per_s": 20.0, "vigv_rate_deg_per_s": 20.0}


def opcua_section() -> dict:
    """The ``opcua:`` section matching the plant emulator's address space (paths relative to the profile)."""
    return {
        "endpoint": ENDPOINT,
        "security": {"policy": "Basic256Sha256", "mode": "SignAndEncrypt"},
        "certificate": "opcua/bridge_cert.der",
        "private_key": "opcua/bridge_key.pem",
        "trusted": "opcua/trusted",
        "user": {"name": "gt-writer", "password_env": "GT_OPCUA_PASSWORD"},
        "read": {role: tags.READ[role].node_id for role in _SIGNALS},
        "write": {k: t.node_id for k, t in tags.WRITE.items()},
        "echo": {k: t.node_id for k, t in tags.ECHO.items()},
        "permissive": tags.PERMISSIVE.node_id,
        "limits": dict(LIMITS),
        "heartbeat_timeout_s": 1.0,
        "export": {**{k: t.node_id for k, t in tags.EXPORT.items()}, "alarm_source": tags.node_id(tags.ALARM_SOURCE)},
        "sim_time": tags.SIM_TIME.node_id,
    }


def profile_dict(config: SimConfig | None = None) -> dict:
    """The profile document of the simulated unit at ``config`` (default SimConfig())."""
    cfg = config or SimConfig()
    signals = {}
    for role, (topic, fld, unit) in _SIGNALS.items():
        spec = {"topic": topic, "field": fld, "unit": unit}
        if role == "speed_ref":
            spec["includes_excitation"] = True        # node publishes set point + r_e (TurbineSignals.msg)
        if role == "fuel_command":
            spec["range"] = [0.0, 100.0]
        signals[role] = spec
    return {
        "unit": "gt_sim",
        "sample_period_s": 1.0 / cfg.sample_rate_hz,
        "signals": signals,
        "speed_controller": {"kp": C11_DESIGN.kp, "ti_s": C11_DESIGN.ti_s, "tf_s": C11_DESIGN.tf_s,
                             "discretisation": "zoh"},
        "valve_map": {"form": "polynomial", "coefficients": [0.0, *(float(a) for a in cfg.valve.alpha)],
                      "u_range": [0.0, 100.0]},
        "operating_range": {"load_fraction": list(LOAD_RANGE)},
        "load_bins": {"width": 0.1},
        "identification": {"window": 8192, "hop": 4096, "tau": 0.02, "confidence": 0.95,
                           "validate_fraction": 0.25,
                           "model": {"n_a": 3, "n_b": 2, "n_e": 5, "M": 9, "td": Simulator(cfg).input_delay_samples}},
        "models": {"cobra_period_s": 0.1, "outer_loop_period_s": 0.1},
        "opcua": opcua_section(),
    }


def profile_yaml(config: SimConfig | None = None) -> str:
    head = ("# Unit profile of the simulated unit, generated from gt_sim's parameters by\n"
            "#   python -m gt_sim.unit_profile > gt_sim/profiles/gt_sim.yaml\n"
            "# (checked against them by tests/gt_sim/test_unit_profile.py; do not edit by hand).\n")
    doc = profile_dict(config)
    opcua = {"opcua": doc.pop("opcua")}      # block style: one tag a line
    return (head + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=110)
            + yaml.safe_dump(opcua, sort_keys=False, default_flow_style=False, width=110))


if __name__ == "__main__":
    sys.stdout.write(profile_yaml())
