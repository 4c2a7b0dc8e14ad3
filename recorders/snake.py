"""The snake robot as MJCF text, built by a function (docs/design.md, "Conventions of the code").

:func:`snake_mjcf` returns the model as XML text that can be read, diffed and parsed without
simulating; :func:`build_model` compiles it. The robot follows the paper (Sect. 3): a head
module carrying the DVS128 and 15 actuated modules, joints alternating lateral (yaw) and
dorsal (pitch), each with 180° of travel, position servos. The physical parameters are those of
the measured MuJoCo prototype (docs/design.md, "The simulator").

Notes
-----
World frame: metres, z up; the robot starts heading +y (docs/design.md, "Units and
coordinates"). Every body's local frame has ``x`` to the robot's right, ``y`` forward (toward
the head), ``z`` up, and its origin at the module's centre. Joint ``k`` (1…15, head to tail)
sits at the front end of module ``k``, between it and module ``k−1`` (module 0 is the head).
Odd joints are lateral (axis ``z``): a positive angle turns module ``k`` counter-clockwise
(seen from above) relative to module ``k−1``. Even joints are dorsal (axis ``x``): a positive
angle lifts the front of module ``k`` relative to module ``k−1``'s axis, i.e. bends the tail
down.

The DVS is the MuJoCo camera :data:`CAMERA_NAME` at the head's front, on top of its axis: its
optical axis is the head's ``+y``, its image up the head's ``+z``; ``fovy`` is the DVS128's
65°, and a 128×128 render has the same 65° horizontally.

Examples
--------
>>> import os; _ = os.environ.setdefault("MUJOCO_GL", "egl")
>>> model = build_model(SnakeConfig())
>>> model.nu, model.njnt, round(float(model.cam_fovy[0]), 1)
(15, 16, 65.0)
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING

from eventkit.errors import ConfigError

if TYPE_CHECKING:
    from eventkit.scene.model import Scene

GL_IMPORT_ERROR: str | None = None
"""Why MuJoCo's OpenGL backend failed while ``mujoco`` was imported (``None`` if it did not);
``recorders.render`` then falls back to ray casting."""


def _import_mujoco():
    """``import mujoco`` with ``MUJOCO_GL=egl`` by default, surviving a broken GL backend.

    MuJoCo loads its OpenGL backend while being imported; with ``MUJOCO_GL`` naming a backend
    whose libraries are missing (no libEGL, no OSMesa) the import itself raises. Simulation
    needs no OpenGL, so the import is retried with OpenGL disabled and the reason kept in
    :data:`GL_IMPORT_ERROR`.
    """
    global GL_IMPORT_ERROR
    os.environ.setdefault("MUJOCO_GL", "egl")  # before the first import of mujoco
    try:
        import mujoco
    except (ImportError, AttributeError, OSError) as e:
        if os.environ.get("MUJOCO_GL", "").lower() in ("disable", "disabled", "off", "0"):
            raise
        GL_IMPORT_ERROR = f"MUJOCO_GL={os.environ['MUJOCO_GL']}: {type(e).__name__}: {e}"
        for name in [m for m in sys.modules if m.split(".")[0] in ("mujoco", "OpenGL")]:
            del sys.modules[name]
        os.environ["MUJOCO_GL"] = "disable"
        import mujoco
    return mujoco


mujoco = _import_mujoco()

N_JOINTS = 15
"""Actuated joints (paper, Sect. 3: 15 actuated modules)."""
N_BODIES = N_JOINTS + 1
"""Head plus the 15 modules."""
CAMERA_NAME = "dvs"
"""Name of the MuJoCo camera at the DVS's optical centre."""
HEAD_BODY = "head"
"""Name of the head body (the free-floating root of the chain)."""
BODY_NAMES = (HEAD_BODY,) + tuple(f"module{k}" for k in range(1, N_JOINTS + 1))
"""Body names, head to tail."""
JOINT_NAMES = tuple(f"joint{k}" for k in range(1, N_JOINTS + 1))
"""Hinge joint names, head to tail (``joint1`` is between the head and module 1)."""
ACTUATOR_NAMES = tuple(f"servo{k}" for k in range(1, N_JOINTS + 1))
"""Position-servo names, in the order of :data:`JOINT_NAMES`."""
LATERAL = tuple(k % 2 == 0 for k in range(N_JOINTS))
"""Per joint (head to tail): ``True`` for a lateral (yaw) joint. Joint 1 is lateral, so the
head's yaw can be corrected by joint 1 (head stabilisation)."""


@dataclass(frozen=True, kw_only=True)
class SnakeConfig:
    """Physical parameters of the snake model.

    Examples
    --------
    >>> SnakeConfig().timestep, SnakeConfig().kp
    (0.002, 10.0)
    """

    radius: float = 0.025
    """Capsule radius of every module, m (the prototype, docs/design.md)."""
    pitch: float = 0.08
    """Distance between consecutive joints (module length), m (the prototype, docs/design.md)."""
    module_mass: float = 0.15
    """Mass of every module, the head included, kg (the prototype, docs/design.md)."""
    kp: float = 10.0
    """Position-servo gain, N·m/rad (the prototype, docs/design.md)."""
    max_torque: float = 3.0
    """Servo torque limit, ± N·m (the prototype, docs/design.md)."""
    damping: float = 0.2
    """Joint damping, N·m·s/rad (the prototype, docs/design.md)."""
    armature: float = 0.01
    """Joint armature (reflected rotor inertia), kg·m² (the prototype, docs/design.md)."""
    joint_range_deg: float = 90.0
    """Joint travel, ± deg (paper, Sect. 3: "allowed 180° rotation")."""
    friction: float = 0.6
    """Isotropic sliding friction coefficient, snake and floor (the prototype, docs/design.md)."""
    timestep: float = 0.002
    """Physics step, s (the prototype, docs/design.md: 2 ms)."""
    integrator: str = "implicitfast"
    """MuJoCo integrator (the prototype, docs/design.md)."""
    self_collision: bool = True
    """Whether non-adjacent modules collide with each other (ours: the real robot's do;
    adjacent modules never collide, MuJoCo excludes parent–child pairs)."""
    camera_height: float = 0.021
    """Height of the DVS optical centre above the head's axis, m (ours: puts it at the
    paper's z = 0.046 m with the head resting on the floor, 0.025 + 0.021)."""
    camera_forward: float = 0.04
    """Distance of the DVS optical centre ahead of the head's centre, m (ours: the head's
    front end, half a pitch; 11 mm clear of the capsule's surface at that height)."""
    camera_fovy_deg: float = 65.0
    """Vertical field of view of the DVS camera, deg (paper, Sect. 5: φ = 65°)."""
    camera_start: tuple[float, float, float] = (-0.021, -0.920, 0.046)
    """World position of the DVS optical centre at the start, m (paper, Sect. 6). The head
    is placed so that its camera is here, the body straight behind it along −y."""
    heading_start_deg: float = 0.0
    """Initial heading, deg counter-clockwise from +y (paper: the robot faces +y)."""
    shadows: bool = False
    """Render shadows (off, ``shadowsize=0``: shadows multiply the frame cost; docs/design.md)."""

    def __post_init__(self):
        for name in ("radius", "pitch", "module_mass", "kp", "max_torque", "timestep"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and v > 0 and math.isfinite(v)):
                raise ConfigError(f"snake.{name} must be a positive number, got {v!r}")
        if self.radius * 2 > self.pitch:
            raise ConfigError(f"snake.radius={self.radius} m: capsules of diameter "
                              f"{2 * self.radius} m do not fit a pitch of {self.pitch} m")
        if not 0 < self.joint_range_deg <= 180:
            raise ConfigError(f"snake.joint_range_deg must be in (0, 180], got "
                              f"{self.joint_range_deg}")
        if self.integrator not in ("Euler", "RK4", "implicit", "implicitfast"):
            raise ConfigError(f"snake.integrator={self.integrator!r}: expected one of "
                              "Euler, RK4, implicit, implicitfast")
        if len(self.camera_start) != 3:
            raise ConfigError(f"snake.camera_start must be (x, y, z), got {self.camera_start}")

    @property
    def head_start(self) -> tuple[float, float, float]:
        """World position of the head's centre at the start, m."""
        h = math.radians(self.heading_start_deg)
        fx, fy = -math.sin(h), math.cos(h)
        x, y, z = self.camera_start
        return (x - self.camera_forward * fx, y - self.camera_forward * fy,
                z - self.camera_height)


def _f(v: float) -> str:
    return repr(float(v))


def _module_xml(k: int, cfg: SnakeConfig, indent: str, inner: str) -> str:
    """Module ``k`` (1…15) with its joint at the front end and ``inner`` (the next one)."""
    lateral = LATERAL[k - 1]
    axis = "0 0 1" if lateral else "1 0 0"
    half = cfg.pitch / 2 - cfg.radius
    rng = math.radians(cfg.joint_range_deg)
    kind = "lateral" if lateral else "dorsal"
    return (
        f'{indent}<body name="module{k}" pos="0 {_f(-cfg.pitch)} 0">\n'
        f'{indent}  <!-- joint {k}: {kind} -->\n'
        f'{indent}  <joint name="joint{k}" class="servo" axis="{axis}" '
        f'pos="0 {_f(cfg.pitch / 2)} 0" range="{_f(-rng)} {_f(rng)}"/>\n'
        f'{indent}  <geom name="module{k}" class="module" '
        f'fromto="0 {_f(-half)} 0 0 {_f(half)} 0"/>\n'
        f"{inner}"
        f"{indent}</body>\n"
    )


def snake_mjcf(config: SnakeConfig | None = None, scene: Scene | None = None) -> str:
    """The MJCF text of the snake, alone on a plain floor or in ``scene``.

    Parameters
    ----------
    config : SnakeConfig, optional
        Physical parameters; defaults to the prototype's.
    scene : eventkit.scene.model.Scene, optional
        Floor, walls, lights, the target pole and distractors. ``None``: a plain floor with a
        directional light and no pole (for gait measurements).

    Returns
    -------
    str
        A complete ``<mujoco>`` document; :func:`build_model` compiles it.

    Examples
    --------
    >>> xml = snake_mjcf()
    >>> xml.count('<position name='), 'name="dvs"' in xml
    (15, True)
    """
    cfg = config if config is not None else SnakeConfig()
    if scene is not None:
        from recorders.scenes import scene_mjcf
        assets, world, visual = scene_mjcf(scene)
    else:
        assets = ('    <texture name="sky" type="skybox" builtin="flat" rgb1="0.6 0.6 0.6" '
                  'rgb2="0.6 0.6 0.6" width="8" height="8"/>\n'
                  '    <material name="floor" rgba="0.5 0.5 0.5 1" specular="0" '
                  'shininess="0" reflectance="0"/>\n')
        world = ('    <light name="sun" type="directional" dir="0.3 0.5 -1" '
                 'diffuse="0.5 0.5 0.5" specular="0 0 0" castshadow="false"/>\n'
                 '    <geom name="floor" type="plane" size="20 20 0.1" material="floor"/>\n')
        visual = '    <headlight ambient="0.4 0.4 0.4" diffuse="0 0 0" specular="0 0 0"/>\n'
    h = math.radians(cfg.heading_start_deg)
    hx, hy, hz = cfg.head_start
    half = cfg.pitch / 2 - cfg.radius
    shadow = 1024 if cfg.shadows else 0
    contype, conaffinity = (1, 1) if cfg.self_collision else (1, 0)

    chain = ""
    for k in range(N_JOINTS, 0, -1):
        chain = _module_xml(k, cfg, "      " + "  " * k, chain)
    head = (
        f'    <body name="{HEAD_BODY}" pos="{_f(hx)} {_f(hy)} {_f(hz)}" '
        f'euler="0 0 {_f(h)}">\n'
        f'      <freejoint name="root"/>\n'
        f'      <geom name="{HEAD_BODY}" class="module" fromto="0 {_f(-half)} 0 0 {_f(half)} 0"/>\n'
        f'      <camera name="{CAMERA_NAME}" pos="0 {_f(cfg.camera_forward)} '
        f'{_f(cfg.camera_height)}" xyaxes="1 0 0 0 0 1" fovy="{_f(cfg.camera_fovy_deg)}"/>\n'
        f'      <site name="imu" pos="0 0 0"/>\n'
        f"{chain}"
        f"    </body>\n"
    )
    actuators = "".join(
        f'    <position name="{a}" class="servo" joint="{j}"/>\n'
        for a, j in zip(ACTUATOR_NAMES, JOINT_NAMES, strict=True))
    rng = math.radians(cfg.joint_range_deg)
    return (
        '<mujoco model="eventkit-snake">\n'
        '  <compiler angle="radian" autolimits="true"/>\n'
        f'  <option timestep="{_f(cfg.timestep)}" integrator="{cfg.integrator}"/>\n'
        '  <visual>\n'
        f'    <quality shadowsize="{shadow}" offsamples="0"/>\n'
        '    <map znear="0.001" zfar="20"/>\n'
        f"{visual}"
        '  </visual>\n'
        '  <default>\n'
        f'    <geom friction="{_f(cfg.friction)} 0.005 0.0001" condim="3"/>\n'
        '    <default class="module">\n'
        f'      <geom type="capsule" size="{_f(cfg.radius)}" mass="{_f(cfg.module_mass)}" '
        f'contype="{contype}" conaffinity="{conaffinity}" material="snake"/>\n'
        '    </default>\n'
        '    <default class="servo">\n'
        f'      <joint type="hinge" damping="{_f(cfg.damping)}" armature="{_f(cfg.armature)}"/>\n'
        f'      <position kp="{_f(cfg.kp)}" ctrlrange="{_f(-rng)} {_f(rng)}" '
        f'forcerange="{_f(-cfg.max_torque)} {_f(cfg.max_torque)}"/>\n'
        '    </default>\n'
        '  </default>\n'
        '  <asset>\n'
        '    <material name="snake" rgba="0.85 0.55 0.15 1" specular="0" shininess="0" '
        'reflectance="0"/>\n'
        f"{assets}"
        '  </asset>\n'
        '  <worldbody>\n'
        f"{world}"
        f"{head}"
        '  </worldbody>\n'
        '  <actuator>\n'
        f"{actuators}"
        '  </actuator>\n'
        '  <sensor>\n'
        '    <gyro name="head_gyro" site="imu"/>\n'
        '    <framequat name="head_quat" objtype="body" objname="head"/>\n'
        '  </sensor>\n'
        '</mujoco>\n'
    )


def build_model(config: SnakeConfig | None = None, scene: Scene | None = None
                ) -> mujoco.MjModel:
    """Compile :func:`snake_mjcf` into an ``MjModel``.

    Raises
    ------
    ConfigError
        If MuJoCo rejects the generated model (a parameter out of MuJoCo's range).
    """
    xml = snake_mjcf(config, scene)
    try:
        return mujoco.MjModel.from_xml_string(xml)
    except ValueError as e:
        raise ConfigError(f"snake model: MuJoCo rejected the generated MJCF: {e}") from e
