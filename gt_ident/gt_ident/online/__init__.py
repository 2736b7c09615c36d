"""Online identification: windows of the live streams, the one-window pipeline (window -> verdict),
the fit worker process and the ident node (``node``, needs rclpy; not imported here)."""
from gt_ident.windows import Window, WindowBuffer
from gt_ident.online.pipeline import Verdict, WindowVerdict, excitation_precheck, refit, screened_refit

from gt_ident.online.baseline import bridges_dir, fit_baseline, load_bridges, load_judged, save_bridge, save_judged
from gt_ident.online.monitor import Carry, MonitorSettings, MonitorUnit, ValveMonitor, record_baseline
from gt_ident.online.prognosis import HealthSample, PrognosisConfig
from gt_ident.online.prognosis_report import (ValveTrend, add_prognosis_options, format_t, is_epoch, judged_sample,
                                              plot_trend, prognosis_config, prognosis_json, rank_key, summary_lines,
                                              valve_trend)

__all__ = ["Carry", "bridges_dir", "load_bridges", "load_judged", "record_baseline", "save_bridge", "save_judged", "HealthSample", "MonitorSettings", "MonitorUnit", "PrognosisConfig", "ValveMonitor", "ValveTrend",
           "Verdict", "Window", "WindowBuffer", "WindowVerdict", "add_prognosis_options", "excitation_precheck",
           "fit_baseline", "format_t", "is_epoch", "judged_sample", "plot_trend", "prognosis_config",
           "prognosis_json", "rank_key", "refit", "screened_refit", "summary_lines", "valve_trend"]
