"""Leak warning: the ballast estimate disagreeing with the buoyancy the estimator sees.

Water that enters the tank without the flow sensor counting it (a leak into the tank, a
valve that does not close) makes the vehicle heavier than its counted ballast: the
estimator's buoyancy bias grows heavier. A WARN (not a failsafe: a density change moves the
bias too) when it grew by more than the threshold within the window, sampled once a second
while submerged.
"""
from __future__ import annotations

import collections
import math

LEAK_SAMPLE_S = 1.0                 # [s] between samples of the bias


class LeakWatch:
    def __init__(self, window_s: float):
        self.window_s = window_s
        self.drift_kg = 0.0
        self._history: collections.deque = collections.deque()
        self._last_s = -math.inf

    def sample(self, t_s: float, bias_kg: float) -> None:
        if t_s - self._last_s < LEAK_SAMPLE_S:
            return
        self._last_s = t_s
        h = self._history
        h.append((t_s, bias_kg))
        while h and h[0][0] < t_s - self.window_s:
            h.popleft()
        self.drift_kg = bias_kg - min(b for _, b in h)

    def warning(self, threshold_kg: float) -> str:
        if self.drift_kg > threshold_kg:
            return (f"possible leak: the buoyancy the estimator sees grew {self.drift_kg:.2f}"
                    f" kg heavier than the ballast count within {self.window_s:.0f} s")
        return ""
