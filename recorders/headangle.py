"""The head angle of the camera-offset model (Eq. 5), from what the robot itself measures.

The paper's ``θ`` in ``y = a·sin θ + b`` is the head module's angle while crawling. We take
the head's yaw relative to its own low-passed heading (a first-order low-pass, 3 s, as the
gyro head stabiliser of DESIGN.md), so the angle swings around 0 while the robot crawls
straight and follows slowly when it turns. Positive is counter-clockwise (to the left),
as the simulator's yaw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


def wrap(angle: float) -> float:
    """Angle wrapped to (−π, π]."""
    return math.atan2(math.sin(angle), math.cos(angle))


@dataclass
class HeadAngle:
    """Streaming head angle: ``update(yaw, dt)`` returns yaw minus its low-passed heading."""

    tau_s: float = 3.0
    heading: float | None = None

    def update(self, yaw: float, dt_s: float) -> float:
        if self.heading is None:
            self.heading = yaw
        # low-pass on the circle: move the heading by a fraction of the wrapped difference
        self.heading = wrap(self.heading + (dt_s / self.tau_s) * wrap(yaw - self.heading))
        return wrap(yaw - self.heading)
