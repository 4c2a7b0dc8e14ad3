"""Central pattern generator: amplitude-controlled phase oscillators for the slithering gait.

After Ijspeert, Crespi, Ryczko & Cabelguen (Science 2007) and Crespi & Ijspeert (IEEE Trans.
Robotics 2008). Each of the 15 joints (head to tail, odd joints lateral, even joints dorsal; see
:mod:`recorders.snake`) has a phase ``φᵢ``, an amplitude ``rᵢ`` and an offset ``xᵢ``; its target
angle is

    θᵢ = xᵢ + rᵢ · sin φᵢ.

Phase. One integrated phase ``Φ``, ``dΦ/dt = 2π f``, and fixed lags:
``φᵢ = Φ − i·λ`` for a lateral joint and ``φᵢ = 2(Φ − i·λ) + ψ_d`` for a dorsal one (twice the
temporal and spatial frequency), ``i = 0…14`` from the head. This is the strong-coupling
limit of Ijspeert's chain ``dφᵢ/dt = ωᵢ + Σ wᵢⱼ rⱼ sin(φⱼ − φᵢ − ψᵢⱼ)``: with the phases started
at their locked lags the coupling terms are zero and stay zero. Because ``Φ`` is integrated,
a change of frequency never makes the phase (and so a target) jump.

Amplitude and offset. Critically damped second-order systems driven by their commanded
values ``Rᵢ`` and ``Xᵢ`` (Ijspeert 2007, Eq. 2):

    d²r/dt² = a · (a/4 · (R − r) − dr/dt),     d²x/dt² = a · (a/4 · (X − x) − dx/dt),

a double pole at ``−a/2``: a step of ``X`` is followed without overshoot, the rate never
exceeds ``ΔX·(a/2)/e``, and ``x`` reaches 90 % of a step after ``7.8/a`` s. The CPG
integrates these exactly (closed form over each step), so the result does not depend on the
step size. ``Rᵢ = A·gᵢ`` with the amplitude growing linearly from ``g₀ = amplitude_head_ratio``
at joint 1 to 1 at joint 15; ``Xᵢ = turn·δ`` on lateral joints (``δ`` = 7°), 0 on dorsal
ones. A turn command +1 (right, clockwise seen from above) gives a positive lateral offset:
each module is turned counter-clockwise from the one ahead of it, so the body is curved
like the arc of a clockwise path behind the head.

Examples
--------
>>> cpg = CPG()
>>> targets = cpg.step(0.002, 0)
>>> targets.shape
(15,)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from eventkit.errors import ConfigError

N_JOINTS = 15
"""Joints driven (paper, Sect. 3)."""
LATERAL = np.array([i % 2 == 0 for i in range(N_JOINTS)])
"""Per joint, head to tail: ``True`` for lateral (joint 1 is lateral)."""
COMMANDS = (-1, 0, 1)
"""Turn commands: −1 left, 0 straight, +1 right (eventkit.perception.control)."""


@dataclass(frozen=True, kw_only=True)
class CPGConfig:
    """Parameters of the slithering gait.

    Examples
    --------
    >>> CPGConfig().frequency_hz
    0.32
    """

    frequency_hz: float = 0.32
    """Oscillation frequency of the lateral joints, Hz (the prototype, docs/design.md: 0.32 Hz
    gave the paper's head swing at 0.319 Hz)."""
    lateral_amplitude_deg: float = 60.0
    """Amplitude of the lateral joints at the tail, deg (the prototype, docs/design.md)."""
    dorsal_amplitude_deg: float = 5.0
    """Amplitude of the dorsal joints at the tail, deg (the prototype, docs/design.md)."""
    phase_lag_rad: float = math.pi / 6
    """Phase lag λ per joint (per module), rad (the prototype, docs/design.md: π/6). The
    lateral wave travels head to tail; lateral joints, two modules apart, are 2λ apart."""
    dorsal_phase_rad: float = math.pi
    """Phase ψ_d of the dorsal wave against twice the lateral phase, rad (ours, measured:
    ψ_d = 0 and π/2 crawl backwards at 0.009 and 0.014 m/s, 3π/2 forwards at 0.034 m/s,
    π forwards at 0.039 m/s, the prototype's speed; docs/simulator.md)."""
    amplitude_head_ratio: float = 0.5
    """Amplitude of joint 1 as a fraction of the tail's, growing linearly to 1 at joint 15
    (ours; the prototype says only "growing head to tail". Measured: 0.5 gives the prototype's
    0.039 m/s and ±21° head yaw with a 0.105 m head swing; 0.3 swings ≈ 0.08 m, 0.7 ≈ 0.16 m;
    docs/simulator.md)."""
    turn_offset_deg: float = 7.0
    """Lateral offset for a turn command ±1, deg (the prototype, docs/design.md: ±7° turns at
    2–4 °/s)."""
    convergence_rate: float = 5.0
    """``a`` of the amplitude and offset dynamics, 1/s (ours; Ijspeert 2007 used 20 for a
    salamander's fast transitions; 5 settles a turn command to 90 % in 1.6 s and keeps the
    targets' rate of change small: a full −1→+1 switch moves an offset at most
    14°·(a/2)/e ≈ 12.9 °/s, 0.026° per 2 ms tick)."""
    start_phase_rad: float = 1.85
    """Integrated phase Φ at :meth:`CPG.reset`, rad (ours, measured: the amplitudes' growth
    from a straight body turns the robot by a start-phase-dependent angle, −16° for Φ₀ = 0
    and +16° for Φ₀ = π; Φ₀ = 1.85 leaves the straight crawl heading +y within ±1.5°,
    docs/simulator.md)."""
    start_amplitude: float = 0.0
    """Amplitudes at :meth:`CPG.reset`, as a fraction of their commanded values (ours: 0 =
    start from a straight body at rest and let the amplitudes grow; 1 = start in the steady
    gait)."""

    def __post_init__(self):
        if not (self.frequency_hz > 0 and math.isfinite(self.frequency_hz)):
            raise ConfigError(f"cpg.frequency_hz must be positive, got {self.frequency_hz}")
        if not self.convergence_rate > 0:
            raise ConfigError(f"cpg.convergence_rate must be positive, got "
                              f"{self.convergence_rate}")
        if not 0 <= self.amplitude_head_ratio <= 1:
            raise ConfigError(f"cpg.amplitude_head_ratio must be in [0, 1], got "
                              f"{self.amplitude_head_ratio}")

    @property
    def amplitudes_rad(self) -> np.ndarray:
        """Commanded amplitudes ``Rᵢ`` (15,), rad, head to tail."""
        g = self.amplitude_head_ratio + (1 - self.amplitude_head_ratio) * np.arange(
            N_JOINTS) / (N_JOINTS - 1)
        a = np.where(LATERAL, self.lateral_amplitude_deg, self.dorsal_amplitude_deg)
        return np.deg2rad(a) * g

    def offsets_rad(self, command: int) -> np.ndarray:
        """Commanded offsets ``Xᵢ`` (15,), rad, for a turn command."""
        return np.where(LATERAL, math.radians(self.turn_offset_deg) * command, 0.0)

    def phases(self, big_phase: float) -> np.ndarray:
        """Joint phases ``φᵢ`` (15,), rad, for the integrated phase ``Φ``."""
        i = np.arange(N_JOINTS)
        lat = big_phase - i * self.phase_lag_rad
        return np.where(LATERAL, lat, 2 * lat + self.dorsal_phase_rad)

    def steady_targets(self, t_s, command: int = 0) -> np.ndarray:
        """Closed-form steady state: targets at time(s) ``t_s`` (s), ``Φ = Φ₀ + 2π f t``.

        Returns (15,) for a scalar ``t_s``, (N, 15) for an array.
        """
        t = np.asarray(t_s, np.float64)
        big = self.start_phase_rad + 2 * math.pi * self.frequency_hz * t[..., None]
        i = np.arange(N_JOINTS)
        lat = big - i * self.phase_lag_rad
        ph = np.where(LATERAL, lat, 2 * lat + self.dorsal_phase_rad)
        return self.offsets_rad(command) + self.amplitudes_rad * np.sin(ph)


@dataclass
class CPGState:
    """Explicit state of :class:`CPG` (made by :meth:`CPG.reset`)."""

    phase: float
    """Integrated phase Φ, rad (not wrapped, so the lags stay exact)."""
    amplitude: np.ndarray
    """(15,) rᵢ, rad."""
    amplitude_rate: np.ndarray
    """(15,) drᵢ/dt, rad/s."""
    offset: np.ndarray
    """(15,) xᵢ, rad."""
    offset_rate: np.ndarray
    """(15,) dxᵢ/dt, rad/s."""
    command: int
    """The last turn command."""
    t: float
    """Time integrated so far, s."""


def _critically_damped(x, v, target, beta, dt):
    """Exact step of ``x'' = β²(target − x) − 2β·x'`` (``β = a/2``: Ijspeert's form)."""
    e = x - target
    k = v + beta * e
    decay = math.exp(-beta * dt)
    e_new = (e + k * dt) * decay
    v_new = (v - beta * k * dt) * decay
    return target + e_new, v_new


class CPG:
    """The gait generator, stepped in time.

    Parameters
    ----------
    config : CPGConfig, optional

    Examples
    --------
    >>> cpg = CPG(CPGConfig(start_amplitude=1.0))
    >>> t = [cpg.step(0.002, 0) for _ in range(5)][-1]
    >>> bool(np.allclose(t, cpg.config.steady_targets(0.010)))
    True
    """

    def __init__(self, config: CPGConfig | None = None):
        self.config = config if config is not None else CPGConfig()
        self.state = self.reset()

    def reset(self) -> CPGState:
        """Back to the start (phase Φ₀, amplitudes ``start_amplitude·R``, no offset)."""
        amp = self.config.amplitudes_rad * self.config.start_amplitude
        z = np.zeros(N_JOINTS)
        self.state = CPGState(phase=self.config.start_phase_rad, amplitude=amp,
                              amplitude_rate=z.copy(), offset=z.copy(),
                              offset_rate=z.copy(), command=0, t=0.0)
        return self.state

    def targets(self) -> np.ndarray:
        """Joint targets (15,) of the current state, rad (a new array)."""
        s = self.state
        return s.offset + s.amplitude * np.sin(self.config.phases(s.phase))

    def step(self, dt: float, command: int = 0) -> np.ndarray:
        """Advance by ``dt`` seconds under a turn command and return the new targets.

        Parameters
        ----------
        dt : float
            Step, s (positive).
        command : {-1, 0, 1}
            −1 turn left, 0 straight, +1 turn right (held over the step).

        Returns
        -------
        (15,) float64 ndarray
            Joint targets, rad, head to tail.
        """
        if command not in COMMANDS:
            raise ConfigError(f"cpg command must be -1, 0 or +1, got {command!r}")
        if not dt > 0:
            raise ConfigError(f"cpg step dt must be positive, got {dt}")
        cfg, s = self.config, self.state
        beta = cfg.convergence_rate / 2
        amp, amp_rate = _critically_damped(s.amplitude, s.amplitude_rate, cfg.amplitudes_rad,
                                           beta, dt)
        off, off_rate = _critically_damped(s.offset, s.offset_rate,
                                           cfg.offsets_rad(int(command)), beta, dt)
        self.state = replace(s, phase=s.phase + 2 * math.pi * cfg.frequency_hz * dt,
                             amplitude=amp, amplitude_rate=amp_rate, offset=off,
                             offset_rate=off_rate, command=int(command), t=s.t + dt)
        return self.targets()
