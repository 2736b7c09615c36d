"""The simulator node's messages built from its samples and status (message types only: no rclpy).

One sample is four messages with one header (stamp = published sample time, frame_id = unit):
TurbineSignals (what the unit measures), Excitation (what the identification needs to know was added),
SimTruth (what only a simulator knows: the valve map's true values and the deposit scale it used) and
the /clock tick of that time.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from gt_interfaces.msg import Excitation, SimTruth, TurbineSignals
from rosgraph_msgs.msg import Clock

from .simulator import Sample

__all__ = ["SampleMessages", "sample_messages", "stamp"]


@dataclass(frozen=True)
class SampleMessages:
    """The messages of one sample, sharing one header."""

    signals: TurbineSignals
    excitation: Excitation
    truth: SimTruth
    clock: Clock


def stamp(msg: Any, t: float) -> None:
    """Set ``msg.header.stamp`` to ``t`` seconds (rounded to the nanosecond)."""
    sec, nsec = divmod(int(round(t * 1e9)), 1_000_000_000)
    msg.header.stamp.sec = sec
    msg.header.stamp.nanosec = nsec


def _signals(s: Sample, k: int, t: float, unit: str, dt: float) -> TurbineSignals:
    m = TurbineSignals()
    stamp(m, t)
    m.header.frame_id = unit
    m.sample_index = k
    m.sample_period_s = dt
    m.load_fraction = s.load_fraction
    m.n_gp_pct = s.n_gp
    m.speed_ref_pct = s.speed_ref + s.r_e   # the reference C11 sees: set point + r_e (TurbineSignals.msg)
    m.t5_k = s.t5
    m.t5_ref_k = s.t5_ref
    m.p2_kpa = s.p2
    m.fuel_demand_pct = s.fuel_demand
    m.vigv_cmd_deg = s.vigv_cmd
    m.load_power_mw = s.load_power
    m.lube_oil_pressure_kpa = s.lube_oil_pressure
    m.t_brg23_k = s.t_brg23
    m.t_gpthrust_k = s.t_gpthrust
    return m


def sample_messages(s: Sample, k: int, t: float, unit: str, dt: float, excitation_active: bool,
                    deposit_scale: float | None) -> SampleMessages:
    """The messages of sample ``s`` published as index ``k`` at time ``t``; ``deposit_scale`` is the scale
    the sample's valve map used (None: no fault)."""
    m = _signals(s, k, t, unit, dt)
    e = Excitation()
    e.header = m.header
    e.sample_index = k
    e.active = excitation_active
    e.r_e_pct, e.u_e1_pct, e.u_e2_deg, e.omega_d_mw = s.r_e, s.u_e1, s.u_e2, s.omega_d
    tr = SimTruth()
    tr.header = m.header
    tr.sample_index = k
    tr.w, tr.f0_u, tr.delta_f = s.w, s.f0_u, s.delta_f
    tr.fault_active = deposit_scale is not None
    tr.fault_scale = float(deposit_scale) if deposit_scale is not None else 0.0
    clk = Clock()
    clk.clock = m.header.stamp
    return SampleMessages(m, e, tr, clk)
