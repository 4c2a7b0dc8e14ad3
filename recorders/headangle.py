"""The head angle of the camera-offset model (Eq. 5), from what the robot itself measures.

The paper's ``θ`` in ``y = a·sin θ + b`` is the head module's angle while crawling. We take
the head's yaw relative to the body's mean heading: the yaw's moving average over exactly one
gait period, which cancels the gait's swing and every harmonic of it. Positive is
counter-clockwise (to the left), as the simulator's yaw.

Measured on paper case 2 (the yaw-compensated pole offset with the true depth, standard
deviation within 4 s windows): 0.058 m with this average, 0.092 m with the first-order 3 s
low-pass used before (it passes 16 % of the swing and lags a steady turn by 3 s), 0.064 m
with the average moved forward by half a period at its own turn rate (the lead amplifies
every change of command: 0.40 m in a run that turns often).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field


def wrap(angle: float) -> float:
    """Angle wrapped to (−π, π]."""
    return math.atan2(math.sin(angle), math.cos(angle))


@dataclass
class HeadAngle:
    """Streaming head angle: ``update(yaw, dt)`` returns yaw minus the mean heading.

    Examples
    --------
    >>> h = HeadAngle(period_s=1.0)
    >>> # a swing of 0.3 rad at the gait's 1 Hz about a fixed heading of 0.5 rad
    >>> out = [h.update(0.5 + 0.3 * math.sin(2 * math.pi * 0.01 * i), 0.01) for i in range(400)]
    >>> round(out[-75], 6)    # at 3.25 s, a crest of the swing: 0.3 rad left of the heading
    0.3
    """

    period_s: float = 1 / 0.32
    """The gait's period, s (the CPG's frequency is the robot's own)."""
    yaw: float | None = None
    """The last yaw, unwrapped, rad."""
    _window: deque = field(default_factory=deque, repr=False)
    _sum: float = 0.0

    def update(self, yaw: float, dt_s: float) -> float:
        """Feed the head's yaw (rad) after ``dt_s`` s; return the head angle (rad)."""
        if self.yaw is None:
            self.yaw = yaw
        else:
            self.yaw += wrap(yaw - self.yaw)  # unwrapped, so averages never jump at ±π
        n = max(1, int(round(self.period_s / dt_s)))
        self._window.append(self.yaw)
        self._sum += self.yaw
        if len(self._window) > n:
            self._sum -= self._window.popleft()
        return wrap(self.yaw - self._sum / len(self._window))
