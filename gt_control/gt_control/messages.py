"""The control node's messages <-> the outer loop's objects (message packages only, no rclpy).

In: the speed and the load fraction from TurbineSignals fields the unit profile names (`signal_readers`), a
gt_interfaces/GeneralizedPlant as a `PlantRecord`, a header stamp as sim seconds. Out: the command
(OuterLoopCommand, carrying the sample's ``sample_index`` for the simulator's lockstep), the status
(ControllerStatus), the fuel path in use (OuterController) and the /diagnostics status of the loop.
"""
from __future__ import annotations

import math
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from gt_interfaces.msg import ControllerStatus, OuterController, OuterLoopCommand, TurbineSignals
from gt_unit.profile import ProfileError, UnitProfile
from gt_unit.topics import SIGNALS_TOPIC, FieldReader, reader

from .design import OuterLoopDesign
from .fuel_path import FuelPath
from .plant_io import PlantRecord
from .supervisor import Command, Measurement, Mode, OuterLoop

__all__ = ["MODE_CODE", "command_msg", "controller_msg", "diagnostic_status", "record_from_msg",
           "signal_readers", "stamp_s", "status_msg"]

MODE_CODE = {Mode.BYPASS: OuterLoopCommand.MODE_BYPASS, Mode.ACTIVE: OuterLoopCommand.MODE_ACTIVE,
             Mode.FALLBACK: OuterLoopCommand.MODE_FALLBACK}


def signal_readers(profile: UnitProfile) -> tuple[FieldReader, FieldReader]:
    """How the controller reads the speed and the load fraction; ProfileError unless both are TurbineSignals
    fields on the signals topic."""
    readers = tuple(reader(profile, role) for role in ("speed", "load_fraction"))
    for r in readers:
        if r.topic != SIGNALS_TOPIC or not hasattr(TurbineSignals(), r.field):
            raise ProfileError(f"signals.{r.role}: the controller reads TurbineSignals on {SIGNALS_TOPIC}, "
                               f"which has no {r.topic}:{r.field}")
    return readers


def stamp_s(msg: Any) -> float:
    """A message's header stamp in seconds."""
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _set_stamp(msg: Any, stamp: float) -> None:
    """Write ``stamp`` [s] into the message's header, rounded to the nanosecond."""
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(round(stamp * 1e9)), 1_000_000_000)


def record_from_msg(m: Any) -> PlantRecord:
    """A gt_interfaces/GeneralizedPlant as a `PlantRecord` (PlantRecordError when malformed)."""
    return PlantRecord(
        load_fraction=m.load_fraction, dt=m.dt, n_x=m.n_x, n_w=m.n_w, n_u=m.n_u, n_z=m.n_z, n_y=m.n_y,
        a=tuple(m.a), b=tuple(m.b), c=tuple(m.c), d=tuple(m.d), input_mean=tuple(m.input_mean),
        output_mean=tuple(m.output_mean), input_scaling=tuple(m.input_scaling),
        output_scaling=tuple(m.output_scaling), fit_pct=tuple(m.fit_pct), stable=m.stable,
        max_abs_eig=m.max_abs_eig, method=m.method, lag_min=m.lag_min, lag_max=m.lag_max,
    )


def command_msg(cmd: Command, index: int, stamp: float) -> OuterLoopCommand:
    """The answer to sample ``index``: the additive fuel / VIGV command and the mode."""
    out = OuterLoopCommand()
    _set_stamp(out, stamp)
    out.sample_index = index
    out.fuel_pct, out.vigv_deg = float(cmd.u[0]), float(cmd.u[1])
    out.mode = MODE_CODE[cmd.mode]
    return out


def controller_msg(p: FuelPath, key: tuple[int, int], index: int, stamp: float) -> OuterController:
    """The fuel path that answers samples from ``index`` on; ``key`` is (design, point) serial."""
    m = OuterController()
    _set_stamp(m, stamp)
    m.design_id, m.point_id = key
    m.sample_index = int(index)
    m.dt, m.hold_factor, m.n_x = p.dt, p.hold_factor, p.n_x
    m.a, m.b, m.c, m.d = list(p.a), list(p.b), list(p.c), p.d
    m.y_bar, m.w_y, m.fuel_gain, m.load_fraction = p.y_bar, p.w_y, p.gain, p.load_fraction
    m.u_min, m.u_max, m.rate_max = p.u_min, p.u_max, p.rate_max
    m.vigv_min, m.vigv_max, m.vigv_rate_max = p.vigv_min, p.vigv_max, p.vigv_rate_max
    m.vigv_gain = p.vigv_gain if math.isfinite(p.vigv_gain) else 0.0
    return m


def status_msg(cmd: Command, enabled: bool, design: OuterLoopDesign | None, meas: Measurement | None,
               stamp: float) -> ControllerStatus:
    """The loop's status at a command: mode and reason, design and measured load, sigma, norms, command.
    ``hinf_norm`` is the scaled H-inf norm at the identified load nearest the measured one."""
    st = ControllerStatus()
    _set_stamp(st, stamp)
    st.mode = MODE_CODE[cmd.mode]
    st.reason = cmd.reason
    st.enabled = enabled
    st.design_load_fraction = float(design.nominal_omega) if design is not None else math.nan
    st.load_fraction = float(meas.omega_bar) if meas is not None else math.nan
    st.sigma = [float(s) for s in cmd.sigma] if cmd.sigma is not None else []
    st.h2_norm = float(design.h2.h2_norm) if design is not None else math.nan
    st.hinf_norm = math.nan
    if design is not None and meas is not None and design.sigmas:
        near = min(design.sigmas, key=lambda r: abs(r.omega_bar - meas.omega_bar))
        st.hinf_norm = float(near.hinf_scaled)
    st.command = [float(v) for v in cmd.u]
    return st


def diagnostic_status(name: str, loop: OuterLoop, values: dict[str, Any], cmd: Command | None) -> DiagnosticStatus:
    """The loop's /diagnostics status: WARN while enabled but in FALLBACK, else OK; its mode, reason, the
    VIGV guard and last command, after the node's own ``values`` (plants, model, counters)."""
    st = DiagnosticStatus()
    st.name = name
    st.level = DiagnosticStatus.WARN if loop.mode == Mode.FALLBACK and loop.enabled else DiagnosticStatus.OK
    st.message = f"{loop.mode.value}" + (f": {loop.reason}" if loop.reason else "")
    vals = {"mode": loop.mode.value, "reason": loop.reason, "enabled": loop.enabled, **values,
            "command": "" if cmd is None else f"{cmd.u[0]:.3f} %, {cmd.u[1]:.3f} deg",
            "vigv_authority": f"{loop.vigv_authority:.2f}", "vigv_guard": loop.vigv_note}
    st.values = [KeyValue(key=k, value=str(v)) for k, v in vals.items()]
    return st
