"""The ident node's parameters as data, their defaults from the unit profile and what they configure (no ROS).

Every parameter is a `gt_ros.spec.ParamSpec`: name, default, description, range, read-only (a change needs a
restart, which the description says) and whether it is an integer; the node declares each with
`gt_ros.params.descriptor`, so rclpy refuses a wrong type, a value out of range or a read-only change with its
reason. Window, fit and fit settings default to the profile's (the node reads them from it); the parameter
files and the command line still override them. What a value configures: `fit_config` (the Hammerstein fit)
and `monitor_settings` (the valve monitor, `online.monitor`).
"""
from __future__ import annotations

from dataclasses import replace
from typing import Any, Callable

from gt_ros.spec import ParamSpec, by_name

from gt_ident.hammerstein import HammersteinConfig
from gt_ident.online.monitor import MonitorSettings
from gt_ident.online.pipeline import DEFAULT_MIN_PLANT_FIT_PCT

__all__ = ["IDENT_PARAMETERS", "UNIT_PROFILE", "fit_config", "monitor_settings"]


#: Declared first: the profile gives the others their defaults.
UNIT_PROFILE = ParamSpec("unit_profile", "", "unit profile YAML (docs/guides/unit_profiles.md), or 'gt_sim' for the "
                         "simulator's shipped profile: K(q), f0, signal fields, sample periods, load bins, "
                         "identification defaults", read_only=True)
_GAP = ("when the outer loop's design changes, the reference is carried over from the last window judged under "
        "the old design if it ended at most this long (signal time) before the first window of the new one "
        "(0: never carry; such windows stay INVALID until a baseline is set under the new design)")
IDENT_PARAMETERS: dict[str, ParamSpec] = by_name((
    ParamSpec("window_length", 8192, "samples per Hammerstein window", 256, 1_000_000, True, True),
    ParamSpec("window_hop", 4096, "samples between window starts", 1, 1_000_000, True, True),
    ParamSpec("validate_fraction", 0.25, "share of a window kept for validation", 0.05, 0.9),
    ParamSpec("tau", 0.02, "valve-health threshold on max |delta psi| (chapter 3)", 0.0, 10.0),
    ParamSpec("baseline_file", "", "healthy baseline JSON, loaded at start, written on set", read_only=True),
    ParamSpec("auto_baseline", False, "the first valid window becomes the healthy baseline"),
    ParamSpec("bridge_max_gap_s", 1800.0, _GAP, 0.0, 1e7),
    ParamSpec("n_a", 3, "Hammerstein output order n_a", 1, 20, True, True),
    ParamSpec("n_b", 2, "Hammerstein input order n_b", 1, 20, True, True),
    ParamSpec("n_e", 5, "noise model order n_e", 0, 50, True, True),
    ParamSpec("n_rbf", 9, "RBF basis functions M", 2, 50, True, True),
    ParamSpec("input_delay", 1, "input delay t_d [samples]", 0, 50, True, True),
    ParamSpec("max_iter", 100, "max iterations of the fit", 1, 1000, True, True),
    ParamSpec("cobra_enabled", True, "identify GeneralizedPlant models from 5.4 experiments"),
    ParamSpec("cobra_window", 3000, "COBRA window in samples at cobra_sample_period_s (one 5.4 experiment: "
              "1500 ident + 1500 validation)", 200, 1_000_000, True, True),
    ParamSpec("cobra_order", 6, "COBRA model order n", 1, 30, integer=True),
    ParamSpec("cobra_min_fit_pct", DEFAULT_MIN_PLANT_FIT_PCT, (
        "an identified plant whose validation fit is below this on some output is not published (the controller "
        "would be designed on it) [%]"), -1000.0, 100.0),
    ParamSpec("cobra_bin_width", 0.1, "width of the operating-load bins", 0.01, 0.5),
    ParamSpec("cobra_sample_period_s", 0.0, (
        "sample period [s] of the COBRA models (0 = the profile's models.cobra_period_s); the window is "
        "low-passed and resampled to it. Must be >= the signal period, a ratio p/q of it (q <= 100); the outer "
        "loop needs an integer multiple"), 0.0, 3600.0, True),
    ParamSpec("diagnostics_period_s", 1.0, "wall seconds between /diagnostics messages", 0.1, 60.0, True),
    ParamSpec("trend_max_windows", 400, (
        "judged windows (HEALTHY or FAULT) kept for the valve-health trend, the oldest go first (the trend's "
        "cost grows with it: about 0.5 s at 400 and 2 s at 2000 windows, in the fit worker)"), 4, 2000,
        integer=True),
    ParamSpec("prognosis_horizon_days", 14.0, (
        "/diagnostics WARNs when the max |dPsi| trend's crossing interval of tau starts within this many days "
        "(or the trend crossed); the forecast cone is drawn at least this far past the last window [days]"),
        0.0, 3650.0),
    ParamSpec("prognosis_level", 0.9, "level of the trend's confidence band and crossing interval (two-sided)",
              0.5, 0.999),
))


def fit_config(cfg: HammersteinConfig, value: Callable[[str], Any]) -> HammersteinConfig:
    """The profile's fit settings with the orders, delay and iteration cap of the parameters (``value(name)``)."""
    return replace(cfg, n_a=int(value("n_a")), n_b=int(value("n_b")), n_e=int(value("n_e")), M=int(value("n_rbf")),
                   td=int(value("input_delay")), max_iter=int(value("max_iter")))


def monitor_settings(value: Callable[[str], Any]) -> MonitorSettings:
    """The valve monitor's settings from the parameters (``value(name)``)."""
    return MonitorSettings(tau=float(value("tau")), bridge_max_gap_s=float(value("bridge_max_gap_s")),
                           auto_baseline=bool(value("auto_baseline")),
                           trend_max_windows=int(value("trend_max_windows")))
