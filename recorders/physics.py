"""Physics wrapper with named, read-only derived values, and the stepped snake simulation.

:class:`Physics` wraps an ``MjModel``/``MjData`` pair of :func:`recorders.snake.build_model`
and exposes what a recorder needs by name — the DVS pose, head yaw, joint angles, body
positions, centre of mass — each a fresh copy, so that holding one never aliases MuJoCo's
buffers (dm_control's ``Physics`` named views; docs/design.md, "Conventions of the code").

:class:`SnakeSim` is the loop a closed-loop recorder drives: ``sim.step(command)`` advances one
control tick (CPG → head stabilisation → servo targets → physics steps) and returns a
:class:`Tick`; properties give the camera pose and the pole's ground truth between ticks.

Notes
-----
Time: the simulation clock is integer µs (``t_us``), ticks of ``SimConfig.control_dt``.
Camera quaternion: ``(w, x, y, z)`` of the camera frame with ``x`` = image right, ``y`` =
image down, ``z`` = the optical axis (the computer-vision convention, as rerun's ``RDF``);
see :mod:`recorders.scenes`. Yaw: heading of the head's forward axis projected on the floor,
counter-clockwise from +y seen from above, in (−π, π]; 0 at the start.

Examples
--------
>>> from eventkit.scene.generate import make_scene
>>> sim = SnakeSim(make_scene("paper-case2"))
>>> [round(float(v), 3) for v in sim.camera_pos]
[-0.021, -0.92, 0.046]
>>> tick = sim.step(0)
>>> tick.t_us, tick.joint_pos.shape
(2000, (15,))
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from eventkit.errors import ConfigError
from eventkit.scene.groundtruth import PoleTruth, mat_to_quat, pole_ground_truth
from eventkit.scene.model import Scene
from recorders.cpg import CPG, CPGConfig
from recorders.gait import STABILISATIONS, HeadStabiliser
from recorders.scenes import pole_names
from recorders.snake import (  # mujoco: imported with MUJOCO_GL=egl by default
    BODY_NAMES,
    CAMERA_NAME,
    HEAD_BODY,
    JOINT_NAMES,
    SnakeConfig,
    build_model,
    mujoco,
)

_MJ_TO_CV = np.diag([1.0, -1.0, -1.0])  # MuJoCo camera (x right, y up, looks −z) → CV


class Physics:
    """Named, read-only views of a snake model's state (every value a copy).

    Parameters
    ----------
    model : mujoco.MjModel
        A model built by :func:`recorders.snake.build_model`.
    data : mujoco.MjData, optional
        Its data (made fresh if omitted).

    Attributes
    ----------
    model, data
        The MuJoCo objects themselves, for renderers and :meth:`step`; read, do not write.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData | None = None):
        self.model = model
        self.data = data if data is not None else mujoco.MjData(model)
        m = model
        self._cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME)
        self._head = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, HEAD_BODY)
        if self._cam < 0 or self._head < 0:
            raise ConfigError("physics: the model has no 'dvs' camera or 'head' body; build it "
                              "with recorders.snake.build_model")
        self._bodies = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)
                                 for n in BODY_NAMES])
        jids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in JOINT_NAMES]
        self._qadr = np.array([m.jnt_qposadr[j] for j in jids])
        self._dadr = np.array([m.jnt_dofadr[j] for j in jids])
        self._root_q = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "root")]
        mujoco.mj_forward(m, self.data)

    # --- time --------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time, s (MuJoCo's clock)."""
        return float(self.data.time)

    @property
    def timestep(self) -> float:
        """Physics step, s."""
        return float(self.model.opt.timestep)

    # --- camera ------------------------------------------------------------------------
    @property
    def camera_pos(self) -> np.ndarray:
        """(3,) DVS optical centre, world, m."""
        return self.data.cam_xpos[self._cam].copy()

    @property
    def camera_rotation(self) -> np.ndarray:
        """(3, 3) camera frame in the world, CV convention: columns right, down, forward."""
        return self.data.cam_xmat[self._cam].reshape(3, 3) @ _MJ_TO_CV

    @property
    def camera_quat(self) -> np.ndarray:
        """(4,) ``(w, x, y, z)`` of :attr:`camera_rotation` (``w ≥ 0``)."""
        return mat_to_quat(self.camera_rotation)

    @property
    def camera_forward(self) -> np.ndarray:
        """(3,) unit optical axis, world."""
        return self.camera_rotation[:, 2].copy()

    # --- head and body -----------------------------------------------------------------
    @property
    def head_yaw(self) -> float:
        """Heading of the head's forward axis, rad, counter-clockwise from +y, (−π, π]."""
        fwd = self.data.xmat[self._head].reshape(3, 3)[:, 1]
        return math.atan2(-fwd[0], fwd[1])

    @property
    def head_yaw_rate(self) -> float:
        """The head's angular velocity about world z, rad/s (what a gyro's z axis reads)."""
        # free-joint angular velocity is in the body frame: rotate to the world
        w_local = self.data.qvel[3:6]
        return float((self.data.xmat[self._head].reshape(3, 3) @ w_local)[2])

    @property
    def head_pos(self) -> np.ndarray:
        """(3,) centre of the head module, world, m."""
        return self.data.xpos[self._head].copy()

    @property
    def joint_pos(self) -> np.ndarray:
        """(15,) measured joint angles, rad, head to tail (the angle sensors)."""
        return self.data.qpos[self._qadr].copy()

    @property
    def joint_vel(self) -> np.ndarray:
        """(15,) joint velocities, rad/s, head to tail."""
        return self.data.qvel[self._dadr].copy()

    @property
    def joint_target(self) -> np.ndarray:
        """(15,) servo targets now applied, rad."""
        return self.data.ctrl.copy()

    @property
    def actuator_torque(self) -> np.ndarray:
        """(15,) servo torques, N·m (clipped at the torque limit)."""
        return self.data.actuator_force.copy()

    @property
    def body_pos(self) -> np.ndarray:
        """(16, 3) centres of the head and modules 1…15, world, m."""
        return self.data.xpos[self._bodies].copy()

    @property
    def body_yaw(self) -> np.ndarray:
        """(16,) heading of every module, rad, counter-clockwise from +y."""
        fwd = self.data.xmat[self._bodies].reshape(-1, 3, 3)[:, :, 1]
        return np.arctan2(-fwd[:, 0], fwd[:, 1])

    @property
    def com(self) -> np.ndarray:
        """(3,) the robot's centre of mass, world, m."""
        return self.data.subtree_com[self._head].copy()

    # --- acting --------------------------------------------------------------------------
    def set_targets(self, targets) -> None:
        """Set the 15 servo targets, rad (clipped to the joint range by MuJoCo)."""
        t = np.asarray(targets, np.float64)
        if t.shape != (len(JOINT_NAMES),) or not np.isfinite(t).all():
            raise ConfigError(f"physics: targets must be 15 finite angles, got shape {t.shape}")
        self.data.ctrl[:] = t

    def set_joint_pos(self, joint_pos) -> None:
        """Set the joint angles directly (for initial conditions), rad; runs ``mj_forward``."""
        self.data.qpos[self._qadr] = np.asarray(joint_pos, np.float64)
        mujoco.mj_forward(self.model, self.data)

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps."""
        for _ in range(n):
            mujoco.mj_step(self.model, self.data)

    def reset(self) -> None:
        """Back to the model's initial state (``mj_resetData`` and ``mj_forward``)."""
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)


@dataclass(frozen=True, kw_only=True)
class SimConfig:
    """Parameters of :class:`SnakeSim`.

    Examples
    --------
    >>> SimConfig().control_dt, SimConfig().head_stabilisation
    (0.002, 'none')
    """

    snake: SnakeConfig = field(default_factory=SnakeConfig)
    """Physical model."""
    cpg: CPGConfig = field(default_factory=CPGConfig)
    """Gait."""
    control_dt: float = 0.002
    """Control tick, s: CPG and stabiliser update, then ``control_dt / timestep`` physics
    steps (ours: one 2 ms physics step, so a recorder can render at any multiple)."""
    head_stabilisation: str = "none"
    """``none``, ``kinematic`` (Bing) or ``gyro`` (docs/design.md; see :mod:`recorders.gait`)."""
    gyro_lowpass_s: float = 3.0
    """Gyro stabiliser: time constant of the heading low-pass, s (the prototype, docs/design.md)."""
    gyro_gain: float = 1.0
    """Gyro stabiliser: feedback gain (ours)."""
    gyro_turn_lead_deg: float = 8.4
    """Gyro stabiliser: lead of the head over its low-passed heading under a turn command,
    deg (ours: 3 s × 2.8 °/s, the turn rate without stabilisation, so that turning is the
    same with and without it; measured in docs/simulator.md)."""
    initial_joint_noise_deg: float = 0.0
    """Standard deviation of random initial joint angles, deg, drawn from the simulation's
    ``rng`` (ours: 0, the robot starts straight; > 0 for varied trials)."""

    def __post_init__(self):
        if self.head_stabilisation not in STABILISATIONS:
            raise ConfigError(f"sim.head_stabilisation={self.head_stabilisation!r}: expected "
                              f"one of {', '.join(STABILISATIONS)}")
        n = self.control_dt / self.snake.timestep
        if not (n >= 1 and abs(n - round(n)) < 1e-9):
            raise ConfigError(f"sim.control_dt={self.control_dt} s must be a whole multiple of "
                              f"the physics step {self.snake.timestep} s")
        if abs(self.control_dt * 1e6 - round(self.control_dt * 1e6)) > 1e-6:
            raise ConfigError(f"sim.control_dt={self.control_dt} s must be a whole number of µs")

    @property
    def n_substeps(self) -> int:
        """Physics steps per control tick."""
        return int(round(self.control_dt / self.snake.timestep))

    @property
    def tick_us(self) -> int:
        """Control tick, µs."""
        return int(round(self.control_dt * 1e6))


@dataclass(frozen=True, kw_only=True, eq=False)
class Tick:
    """What one control tick did and where it left the robot (copies)."""

    t_us: int
    """Time at the end of the tick, µs."""
    command: int
    """Turn command held over the tick (−1, 0, +1)."""
    joint_target: np.ndarray
    """(15,) servo targets applied over the tick, rad."""
    joint_pos: np.ndarray
    """(15,) measured joint angles at the end, rad."""
    camera_pos: np.ndarray
    """(3,) DVS optical centre at the end, m."""
    camera_quat: np.ndarray
    """(4,) ``(w, x, y, z)``, CV convention, at the end."""
    head_yaw: float
    """Head yaw at the end, rad."""


@dataclass(eq=False)
class SimSnapshot:
    """A copy of a :class:`SnakeSim`'s state (:meth:`SnakeSim.snapshot`)."""

    data: object
    """The ``mujoco.MjData``, copied whole."""
    cpg: object
    """The CPG's state (an immutable value)."""
    stabiliser: object
    """The head stabiliser's state (an immutable value)."""
    state: object
    """The :class:`SimState`."""
    kinematics: object = None
    """:attr:`SnakeSim.kinematics_state` (an array never written to, kept by reference)."""


@dataclass
class SimState:
    """Explicit loop state of :class:`SnakeSim` besides MuJoCo's and the CPG's."""

    tick: int = 0
    """Control ticks done."""
    command: int = 0
    """Last command."""


class SnakeSim:
    """The snake in a scene, stepped one control tick at a time.

    Parameters
    ----------
    scene : Scene, optional
        The world; ``None`` for a bare floor (gait measurements; no ground truth).
    config : SimConfig, optional
    rng : numpy.random.Generator, int or None
        Randomness (initial joint noise, when configured). The same seed gives the same
        trajectory, bit for bit; :meth:`reset` re-seeds from an int seed.

    Examples
    --------
    >>> sim = SnakeSim(None, SimConfig(head_stabilisation="gyro"))
    >>> for _ in range(10):
    ...     _ = sim.step(+1)
    >>> sim.t_us
    20000
    """

    def __init__(self, scene: Scene | None = None, config: SimConfig | None = None,
                 rng: np.random.Generator | int | None = None):
        self.scene = scene
        self.config = config if config is not None else SimConfig()
        self.model = build_model(self.config.snake, scene)
        self.physics = Physics(self.model)
        self.cpg = CPG(self.config.cpg)
        self.stabiliser = HeadStabiliser(self.config.head_stabilisation,
                                         lowpass_s=self.config.gyro_lowpass_s,
                                         gain=self.config.gyro_gain,
                                         turn_lead_rad=math.radians(
                                             self.config.gyro_turn_lead_deg))
        self._rng_arg = rng
        self.rng = np.random.default_rng(rng)
        self._movers = self._find_movers()
        self._step_us = int(round(self.config.snake.timestep * 1e6))
        self.state = SimState()
        self.reset()

    def _find_movers(self) -> list[tuple[int, object]]:
        """``(mocap id, pole)`` of the scene's moving poles (:mod:`recorders.scenes`)."""
        if self.scene is None:
            return []
        out = []
        for name, pole in zip(pole_names(self.scene), self.scene.poles(), strict=True):
            if pole.moving:
                body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
                out.append((int(self.model.body_mocapid[body]), pole))
        return out

    def _place_movers(self, t_us: int) -> None:
        """Put every moving pole where it is at ``t_us`` (its mocap position)."""
        mocap = self.physics.data.mocap_pos
        for mid, pole in self._movers:
            p = pole.at(t_us * 1e-6)
            mocap[mid, 0], mocap[mid, 1] = p.x, p.y

    def reset(self) -> SimState:
        """Back to the start: robot straight at the paper's pose, CPG and stabiliser reset.

        An int seed given at construction re-seeds, so a reset run repeats the first one; a
        Generator continues its stream.
        """
        if not isinstance(self._rng_arg, np.random.Generator):
            self.rng = np.random.default_rng(self._rng_arg)
        self.physics.reset()
        sigma = math.radians(self.config.initial_joint_noise_deg)
        if sigma > 0:
            self.physics.set_joint_pos(self.rng.normal(0.0, sigma, len(JOINT_NAMES)))
        self.cpg.reset()
        self.physics.set_targets(self.cpg.targets())
        self.stabiliser.reset(self.physics.head_yaw)
        self.state = SimState()
        self._kinematics = self._kinematics_now()
        return self.state

    def _kinematics_now(self) -> np.ndarray:
        """The state position-dependent quantities are computed at, as it is now: ``qpos``,
        and the mocap positions after it where the scene has moving poles."""
        data = self.physics.data
        if not self._movers:
            return data.qpos.copy()
        return np.concatenate([data.qpos, data.mocap_pos.ravel()])

    def step(self, command: int = 0) -> Tick:
        """Advance one control tick under a turn command (−1 left, 0 straight, +1 right)."""
        cfg = self.config
        targets = self.cpg.step(cfg.control_dt, command)
        ph = self.physics
        targets = self.stabiliser.apply(targets, ph.joint_pos, ph.head_yaw, cfg.control_dt,
                                        offsets=self.cpg.state.offset, command=int(command))
        ph.set_targets(targets)
        if self._movers:  # each physics step sees the poles where they are at its end
            t0 = self.t_us
            for k in range(1, cfg.n_substeps + 1):
                self._place_movers(t0 + k * self._step_us)
                if k == cfg.n_substeps:
                    self._kinematics = self._kinematics_now()
                ph.step(1)
        else:
            if cfg.n_substeps > 1:
                ph.step(cfg.n_substeps - 1)
            self._kinematics = ph.data.qpos.copy()
            ph.step(1)
        self.state = SimState(tick=self.state.tick + 1, command=int(command))
        return Tick(t_us=self.t_us, command=int(command), joint_target=targets,
                    joint_pos=ph.joint_pos, camera_pos=ph.camera_pos,
                    camera_quat=ph.camera_quat, head_yaw=ph.head_yaw)

    @property
    def kinematics_qpos(self) -> np.ndarray:
        """(nq,) the joint configuration MuJoCo's position-dependent quantities (body, geom,
        camera and light poses) are computed at now: the one before the last physics step
        (``mj_step`` computes them, then integrates). ``mj_kinematics`` and ``mj_camlight``
        at it give a renderer the same state (a copy)."""
        return self._kinematics[:self.model.nq].copy()

    @property
    def kinematics_state(self) -> np.ndarray:
        """(nq + 3·nmocap,) :attr:`kinematics_qpos`, then, where the scene has moving poles,
        the mocap positions (nmocap, 3) that step used, flattened: everything a renderer
        needs to draw the state (``data.qpos``, ``data.mocap_pos``, then ``mj_kinematics``;
        a copy). Without moving poles it is :attr:`kinematics_qpos`."""
        return self._kinematics.copy()

    def snapshot(self) -> SimSnapshot:
        """The whole simulation state now, to :meth:`restore` later (the MuJoCo data copied
        whole, derived quantities included, so stepping on from a restored snapshot repeats
        the original steps bit for bit; the CPG's and stabiliser's states are immutable
        values, kept by reference)."""
        data = mujoco.MjData(self.model)
        mujoco.mj_copyData(data, self.model, self.physics.data)
        return SimSnapshot(data=data, cpg=self.cpg.state, stabiliser=self.stabiliser.state,
                           state=self.state, kinematics=self._kinematics)

    def restore(self, snap: SimSnapshot, *, keep: bool = True) -> None:
        """Return to a :meth:`snapshot` (which stays usable unless ``keep=False``)."""
        mujoco.mj_copyData(self.physics.data, self.model, snap.data)
        self.cpg.state, self.stabiliser.state, self.state = snap.cpg, snap.stabiliser, snap.state
        self._kinematics = snap.kinematics
        if not keep:
            snap.data = None

    def snapshot_into(self, snap: SimSnapshot | None) -> SimSnapshot:
        """:meth:`snapshot`, reusing ``snap``'s MuJoCo data when given (no allocation)."""
        if snap is None or snap.data is None:
            return self.snapshot()
        mujoco.mj_copyData(snap.data, self.model, self.physics.data)
        snap.cpg, snap.stabiliser, snap.state = (self.cpg.state, self.stabiliser.state,
                                                 self.state)
        snap.kinematics = self._kinematics
        return snap

    def run(self, duration_s: float, command: int = 0, *, every: int = 1) -> dict[str, np.ndarray]:
        """Step for ``duration_s`` under one command and return sampled trajectories.

        Returns a dict of arrays sampled every ``every`` ticks: ``t_us`` (N,), ``camera_pos``
        (N, 3), ``head_yaw`` (N,), ``com`` (N, 3), ``joint_pos`` (N, 15), ``joint_target``
        (N, 15), ``body_yaw`` (N, 16).
        """
        n = int(round(duration_s / self.config.control_dt))
        keys = ("t_us", "camera_pos", "head_yaw", "com", "joint_pos", "joint_target",
                "body_yaw")
        out: dict[str, list] = {k: [] for k in keys}
        for i in range(n):
            tick = self.step(command)
            if (i + 1) % every == 0:
                out["t_us"].append(tick.t_us)
                out["camera_pos"].append(tick.camera_pos)
                out["head_yaw"].append(tick.head_yaw)
                out["com"].append(self.physics.com)
                out["joint_pos"].append(tick.joint_pos)
                out["joint_target"].append(tick.joint_target)
                out["body_yaw"].append(self.physics.body_yaw)
        return {k: np.asarray(v) for k, v in out.items()}

    # --- views -------------------------------------------------------------------------
    @property
    def t_us(self) -> int:
        """Time, µs (ticks × control tick)."""
        return self.state.tick * self.config.tick_us

    @property
    def camera_pos(self) -> np.ndarray:
        """(3,) DVS optical centre, m."""
        return self.physics.camera_pos

    @property
    def camera_quat(self) -> np.ndarray:
        """(4,) ``(w, x, y, z)``, CV convention."""
        return self.physics.camera_quat

    @property
    def head_yaw(self) -> float:
        """Head yaw, rad (see the module's Notes)."""
        return self.physics.head_yaw

    @property
    def joint_pos(self) -> np.ndarray:
        """(15,) measured joint angles, rad."""
        return self.physics.joint_pos

    @property
    def joint_target(self) -> np.ndarray:
        """(15,) servo targets applied, rad."""
        return self.physics.joint_target

    @property
    def body_pos(self) -> np.ndarray:
        """(16, 3) module centres, m."""
        return self.physics.body_pos

    @property
    def ground_truth(self) -> PoleTruth:
        """The target pole seen from the current camera pose, where the pole is now
        (:meth:`eventkit.scene.model.Pole.at` at :attr:`t_us`, where the last physics step put it).

        Raises
        ------
        ConfigError
            If the simulation has no scene.
        """
        if self.scene is None:
            raise ConfigError("sim.ground_truth: no scene, so no pole; pass a Scene")
        return pole_ground_truth(self.camera_pos, self.camera_quat,
                                 self.scene.pole.at(self.t_us * 1e-6))
