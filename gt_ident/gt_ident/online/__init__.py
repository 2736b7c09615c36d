"""Online identification: windows of the live streams, the one-window pipeline (window -> verdict),
the fit worker process and the ident node (``node``, needs rclpy; not imported here)."""
from gt_ident.windows import Window, WindowBuffer
from gt_ident.online.pipeline import Verdict, WindowVerdict, excitation_precheck, refit, screened_refit

__all__ = ["Verdict", "Window", "WindowBuffer", "WindowVerdict", "excitation_precheck", "refit",
           "screened_refit"]
