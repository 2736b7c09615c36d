"""The VIGV authority guard: the outer loop's VIGV row kept off its limits, so the valve stays watched.

The valve monitor (chapter 3) judges a window with the outer loop ACTIVE only if the VIGV command sat at its
saturation or rate limit for at most 10 % of it: at a limit the VIGV no longer feeds the speed back as the
design does, and the plant seen from the valve is not that of the condition. A design whose VIGV row answers
the chapter-3 excitation on the speed reference strongly (a high sigma_VIGV at the experiment's load) would
keep it there for 15-20 % of every window, and no window would be judged while the loop is ACTIVE.

The guard counts the samples at which the applied VIGV command is at a limit over the last ``window_s``;
when their share exceeds ``max_share`` (8 %, below the valve monitor's 10 %) it lowers the VIGV row's authority
(a factor on sigma_VIGV at every schedule point) by ``step``, down to ``floor``, and starts counting again.
The authority goes back to 1 with the next design or when the loop is enabled again. Each change is a new
schedule point (the controller is published again, with its VIGV gain, and the valve monitor treats it as a
new condition). The window is long (600 s) so that a transient does not trigger it: a load step or a
sudden valve fault saturates the VIGV for seconds (15 s after a (3.38) onset on gt_sim, 2.5 % of the window),
which on top of a share just below the valve monitor's limit must not lower the authority.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

__all__ = ["VigvGuard", "VigvGuardConfig"]


@dataclass(frozen=True)
class VigvGuardConfig:
    window_s: float = 600.0     # counting window [s]; 0 turns the guard off
    max_share: float = 0.08     # share of the window at a limit above which the authority is lowered
    step: float = 0.6           # factor per lowering
    floor: float = 0.1          # lowest authority

    def __post_init__(self) -> None:
        ok = (math.isfinite(self.window_s) and self.window_s >= 0 and 0 < self.max_share < 1
              and 0 < self.step < 1 and 0 < self.floor <= 1)
        if not ok:
            raise ValueError(f"VIGV guard needs window_s >= 0, 0 < max_share < 1, 0 < step < 1, 0 < floor <= 1; "
                             f"got {self}")


class VigvGuard:
    """Counts limited samples of the VIGV command and lowers the authority (see the module docstring)."""

    def __init__(self, config: VigvGuardConfig, dt: float):
        self.config = config
        self.n = int(round(config.window_s / dt)) if config.window_s > 0 and dt > 0 else 0
        self._limited: deque[bool] = deque(maxlen=max(self.n, 1))
        self.authority = 1.0
        self.note = ""

    def reset(self) -> None:
        self._limited.clear()
        self.authority, self.note = 1.0, ""

    def record(self, limited: bool) -> None:
        if self.n:
            self._limited.append(bool(limited))

    def update(self) -> bool:
        """Lower the authority if the last window was limited too often; True if it changed."""
        if not self.n or len(self._limited) < self.n or self.authority <= self.config.floor:
            return False
        share = sum(self._limited) / self.n
        if share <= self.config.max_share:
            return False
        self.authority = max(self.config.floor, self.authority * self.config.step)
        self.note = (f"VIGV authority lowered to {self.authority:.2f}: the VIGV command was at its limits at "
                     f"{100 * share:.0f} % of the last {self.config.window_s:g} s (at most "
                     f"{100 * self.config.max_share:g} %, so the valve stays judged)")
        self._limited.clear()
        return True
