"""The 5.4 identification experiment on the gt_sim simulator (one closed-loop record per load).

T_s = 0.25 s (4 Hz), 3000 samples per load (1500 identification + 1500 validation), uniform i.i.d.
excitation of about 5 % on both controller outputs (of their steady value) and on the load (of the
maximum power).  gt_sim is imported lazily so the COBRA core does not depend on the simulator.
"""
from __future__ import annotations

from typing import Sequence

from gt_ident.cobra.generalized_plant import PhysicalSignals, signals_from_record

FAMILY_LOADS: tuple[float, ...] = (0.9, 0.8, 0.7, 0.6, 0.5, 0.4)


def run_load_experiment(load: float, seed: int = 0, n_samples: int = 3000, sample_rate_hz: float = 4.0,
                        amplitude: float = 0.05):
    """gt_sim Record of the chapter-5 experiment at load fraction `load`."""
    from gt_sim.excitation import ExcitationConfig
    from gt_sim.simulator import SimConfig, simulate

    exc = ExcitationConfig(fuel=amplitude, vigv=amplitude, load=amplitude)
    cfg = SimConfig(sample_rate_hz=sample_rate_hz, load_fraction=load, seed=seed, excitation=exc)
    return simulate(cfg, n_samples)


def family_signals(loads: Sequence[float] = FAMILY_LOADS, seed: int = 0, n_samples: int = 3000,
                   sample_rate_hz: float = 4.0, amplitude: float = 0.05) -> dict[float, PhysicalSignals]:
    """Generalized-plant signals per nominal load (a distinct simulator seed per load)."""
    return {float(L): signals_from_record(run_load_experiment(L, seed + k, n_samples, sample_rate_hz, amplitude))
            for k, L in enumerate(loads)}
