"""What the simulator node reports, without ROS: its /diagnostics level, message and values, its run summary.

/diagnostics is ERROR after the stepping failed, WARN while the lockstep partner is lost or when commands
came late since the last message, OK otherwise. With a growing deposit (``fault_growth_per_day`` > 0) the
values also give the deposit's age (``deposit_day``) and growth; ``fault_scale`` is the scale in force.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .lockstep import LockstepBook, percentile_ms
from .simulator import Simulator

__all__ = ["Health", "diagnostic_values", "growth_values", "health", "partner_state", "run_summary"]


@dataclass(frozen=True)
class Health:
    """A /diagnostics level by name (OK, WARN, ERROR) and its message."""

    level: str
    message: str


def health(finished: bool, free_running: bool, last_reason: str, new_timeouts: int) -> Health:
    """The level and message of the node's status now."""
    if finished and "error" in last_reason:
        return Health("ERROR", last_reason)
    if free_running:
        return Health("WARN", last_reason)
    if new_timeouts:
        return Health("WARN", f"lockstep: {new_timeouts} outer-loop command(s) late, went on with the last command")
    return Health("OK", "running")


def partner_state(lockstep_live: bool, free_running: bool) -> str:
    """The lockstep partner as /diagnostics shows it: n/a (no lockstep), lost or ok."""
    if not lockstep_live:
        return "n/a"
    return "lost" if free_running else "ok"


def growth_values(sim: Simulator) -> dict[str, str]:
    """While the deposit grows: its age in deposit days and its growth (the scale is fault_scale)."""
    growth, day = sim.contamination_growth_per_day, sim.deposit_day
    if growth <= 0.0 or day is None:
        return {}
    return {"deposit_day": f"{day:.2f}", "deposit_growth_per_day": f"{growth:g}",
            "deposit_days_per_hour": f"{sim.deposit_days_per_hour:g}"}


def diagnostic_values(sim: Simulator, samples: int, t: float, wall_s: float, book: LockstepBook,
                      partner: str) -> dict[str, str]:
    """The key-values of the status: progress, set points, fault and excitation, the lockstep counters."""
    scale = sim.deposit_scale
    values: dict[str, Any] = {
        "sample_index": samples,
        "sim_time_s": f"{t:.2f}",
        "real_time_factor": f"{t / wall_s:.1f}",
        "load_fraction": f"{sim.load_setpoint:.3f}",
        "fault_scale": f"{scale:.3f}" if scale is not None else "off",
        **growth_values(sim),
        "excitation": "on" if sim.excitation.active else "off",
        "lockstep_timeouts_total": book.timeouts,
        "lockstep_partner": partner,
        "partner_lost_total": book.partner_lost,
        "partner_back_total": book.partner_back,
    }
    return {k: str(v) for k, v in values.items()}


def run_summary(samples: int, t: float, wall_s: float, book: LockstepBook) -> dict[str, Any]:
    """Run figures: samples, sim and wall time, real-time factor, lockstep latency and timeouts."""
    return {"samples": samples, "sim_s": round(t, 3), "wall_s": round(wall_s, 3), "rtf": round(t / wall_s, 1),
            "latency_p50_ms": percentile_ms(book.latencies, 0.5),
            "latency_p99_ms": percentile_ms(book.latencies, 0.99),
            "lockstep_timeouts": book.timeouts, "partner_lost": book.partner_lost,
            "partner_back": book.partner_back}
