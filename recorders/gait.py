"""Head stabilisation: small functions that correct the CPG's target for joint 1.

The slithering gait swings the head, and the DVS with it. Three options (docs/design.md, "The
simulator"), selected by ``SimConfig.head_stabilisation``:

``"none"``
    The CPG's targets unchanged.
``"kinematic"``
    Bing's compensation: joint 1 is set to minus the mean heading of the body (modules
    1…15) relative to module 1, computed from the measured lateral joint angles with the
    CPG's turn offsets taken out, so that the head points along the body's mean direction
    but still leads turns (:func:`kinematic_target`).
``"gyro"``
    Feedback of the head's measured yaw on joint 1: the joint is driven so as to turn the
    head toward its own low-passed heading (first order, time constant 3 s), i.e.
    ``target₁ = q₁ + k·(ψ_head − ψ_ref)`` with ``ψ_ref = ψ̄_head − command·δ``
    (:func:`gyro_target`). The lead ``δ`` under a turn command makes the head, and the robot
    behind it, turn at ``δ / 3 s``; its state is :class:`StabiliserState`.

Notes
-----
Signs (see :mod:`recorders.snake`): a positive lateral angle ``q_k`` turns module ``k``
counter-clockwise relative to module ``k−1``, so module ``k``'s heading is
``ψ_k = ψ_head + Σ_{lateral j ≤ k} q_j``. Headings are counter-clockwise from +y, rad.
Dorsal joints are ignored (their 5° hardly changes headings).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from eventkit.errors import ConfigError

STABILISATIONS = ("none", "kinematic", "gyro")
"""Values of ``head_stabilisation``."""

_LATERAL = np.array([k % 2 == 0 for k in range(15)])


def body_headings(joint_pos) -> np.ndarray:
    """Headings of modules 1…15 relative to module 1 (15,), rad, from joint angles (15,)."""
    q = np.where(_LATERAL, np.asarray(joint_pos, np.float64), 0.0)
    rel = np.cumsum(q)  # heading of module k relative to the head
    return rel - rel[0]


def kinematic_target(joint_pos, offsets=None) -> float:
    """Bing's kinematic compensation: joint 1's target, rad.

    Parameters
    ----------
    joint_pos : (15,) array_like
        Measured joint angles, rad.
    offsets : (15,) array_like, optional
        The CPG's current offsets ``xᵢ`` (the turn), rad. They are taken out of the measured
        angles before the mean heading is computed and joint 1's own offset is added back, so
        that only the gait's oscillation is compensated: compensating the turn's curvature
        too would point the head out of the turn and stop it (measured: 0.7 °/s instead of
        2.8 °/s).

    Examples
    --------
    >>> q = np.zeros(15); q[2] = 0.3           # joint 3 bends modules 3…15 by 0.3 rad
    >>> round(kinematic_target(q), 4)          # −(13 · 0.3) / 15
    -0.26
    """
    q = np.asarray(joint_pos, np.float64)
    x = np.zeros(15) if offsets is None else np.asarray(offsets, np.float64)
    return float(x[0]) - float(np.mean(body_headings(q - x)))


def gyro_target(joint1_pos: float, head_yaw: float, reference: float,
                gain: float = 1.0) -> float:
    """Gyro feedback: joint 1's target, rad, turning the head toward ``reference``.

    Turning joint 1 by ``+δ`` with the body held turns the head by ``−δ``, so the head's
    error ``ψ_head − ψ_ref`` is removed by ``q₁ + error``; ``gain`` scales it.

    Examples
    --------
    >>> gyro_target(0.1, head_yaw=0.25, reference=0.05)
    0.30000000000000004
    """
    return joint1_pos + gain * (head_yaw - reference)


@dataclass
class StabiliserState:
    """Explicit state of the gyro stabiliser."""

    heading_lowpass: float
    """Low-passed (unwrapped) head yaw ψ̄, rad."""
    last_yaw: float
    """Last wrapped yaw seen, rad (to unwrap the next)."""
    yaw_unwrapped: float
    """Unwrapped head yaw, rad."""


def unwrap_step(previous_wrapped: float, previous_unwrapped: float, wrapped: float) -> float:
    """Continue an unwrapped angle with a new wrapped sample (rad)."""
    d = (wrapped - previous_wrapped + math.pi) % (2 * math.pi) - math.pi
    return previous_unwrapped + d


class HeadStabiliser:
    """Applies a head-stabilisation option to the CPG's targets, one control tick at a time.

    Parameters
    ----------
    mode : {"none", "kinematic", "gyro"}
    lowpass_s : float
        Gyro: time constant of the heading low-pass, s (the prototype, docs/design.md: 3 s).
    gain : float
        Gyro: feedback gain (ours: 1, a full correction per tick, the servo's own dynamics
        smoothing it).
    turn_lead_rad : float
        Gyro: how far ahead of the low-passed heading the head is held under a turn command,
        rad (per unit command; + for a left turn). Holding the head on its low-pass alone
        would stop every turn (measured: 0.05 °/s); with the head ``δ`` ahead, the low-pass,
        and with it the robot, turns at ``δ / lowpass_s``.
    """

    def __init__(self, mode: str = "none", *, lowpass_s: float = 3.0, gain: float = 1.0,
                 turn_lead_rad: float = 0.0):
        if mode not in STABILISATIONS:
            raise ConfigError(f"head_stabilisation={mode!r}: expected one of "
                              f"{', '.join(STABILISATIONS)}")
        if not lowpass_s > 0:
            raise ConfigError(f"gyro low-pass time constant must be positive, got {lowpass_s}")
        self.mode, self.lowpass_s, self.gain = mode, float(lowpass_s), float(gain)
        self.turn_lead_rad = float(turn_lead_rad)
        self.state = StabiliserState(heading_lowpass=0.0, last_yaw=0.0, yaw_unwrapped=0.0)

    def reset(self, head_yaw: float = 0.0) -> StabiliserState:
        """Start with the low-pass at the given head yaw (rad)."""
        self.state = StabiliserState(heading_lowpass=head_yaw, last_yaw=head_yaw,
                                     yaw_unwrapped=head_yaw)
        return self.state

    def apply(self, targets: np.ndarray, joint_pos: np.ndarray, head_yaw: float,
              dt: float, *, offsets: np.ndarray | None = None, command: int = 0
              ) -> np.ndarray:
        """Corrected targets (a new (15,) array), rad.

        Parameters
        ----------
        targets : (15,) ndarray
            The CPG's targets, rad.
        joint_pos : (15,) ndarray
            Measured joint angles, rad.
        head_yaw : float
            Measured head yaw (wrapped), rad.
        dt : float
            Control tick, s.
        offsets : (15,) ndarray, optional
            Kinematic: the CPG's current offsets (the turn), rad.
        command : {-1, 0, 1}
            Gyro: the turn command (right = +1 turns clockwise, so the head is led by
            ``−command·turn_lead_rad``).
        """
        out = np.array(targets, np.float64)
        if self.mode == "none":
            return out
        if self.mode == "kinematic":
            out[0] = kinematic_target(joint_pos, offsets)
            return out
        s = self.state
        yaw = unwrap_step(s.last_yaw, s.yaw_unwrapped, head_yaw)
        alpha = 1.0 - math.exp(-dt / self.lowpass_s)
        lp = s.heading_lowpass + alpha * (yaw - s.heading_lowpass)
        self.state = StabiliserState(heading_lowpass=lp, last_yaw=head_yaw, yaw_unwrapped=yaw)
        ref = lp - command * self.turn_lead_rad
        out[0] = gyro_target(float(joint_pos[0]), yaw, ref, self.gain)
        return out

