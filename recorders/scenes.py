"""The scene as MuJoCo sees it: the MJCF of a :class:`~eventkit.scene.model.Scene`.

The scene model itself (:class:`~eventkit.scene.model.Scene` and its parts,
:mod:`eventkit.scene.model`; making scenes, :mod:`eventkit.scene.generate`; scene files,
:mod:`eventkit.scene.file`; the pole's ground truth and the quaternion helpers,
:mod:`eventkit.scene.groundtruth`) imports no MuJoCo, and the simulator imports it from
there. :func:`scene_mjcf` turns a scene into the MJCF pieces that
:func:`recorders.snake.snake_mjcf` embeds.

A pole that moves (the target or a look-alike, :attr:`Pole.velocity_mps`) is a mocap body
of the same name holding its geom: :class:`recorders.physics.SnakeSim` sets its position
every physics step, and the renderers draw it where the step left it. Static poles stay
geoms of the world body, so a static scene's model is what it always was.
"""

from __future__ import annotations

import math

from eventkit.scene.model import RGB, Pole, Scene

LOOKALIKE_PREFIX = "lookalike"
"""Look-alike ``i``'s geom (and, if it moves, body) is named ``lookalike{i}``."""


def pole_names(scene: Scene) -> list[str]:
    """MJCF names of :meth:`Scene.poles`: ``pole``, then ``lookalike0``, ``lookalike1``, …"""
    return ["pole"] + [f"{LOOKALIKE_PREFIX}{i}" for i in range(len(scene.lookalikes))]


# --- MJCF --------------------------------------------------------------------------------


def _v(*xs: float) -> str:
    return " ".join(repr(float(x)) for x in xs)


def _mat(name: str, rgb: RGB, extra: str = "") -> str:
    return (f'    <material name="{name}" rgba="{_v(*rgb)} 1" specular="0" shininess="0" '
            f'reflectance="0"{extra}/>\n')


def scene_mjcf(scene: Scene) -> tuple[str, str, str]:
    """The MJCF pieces of a scene: ``(asset, worldbody, visual)`` element contents.

    The floor is a plane at z = 0 centred on the world origin (so the texture's tiles are
    aligned with the world axes and have a corner at the origin); walls, distractors and
    poles that stand still are static geoms the snake collides with, a moving pole is a mocap
    body (module docstring) it collides with as well; all materials are matte (no specular
    highlight, which would change with the view and fire events).
    """
    fl, room, li = scene.floor, scene.room, scene.lighting
    assets = (f'    <texture name="sky" type="skybox" builtin="flat" rgb1="{_v(*room.sky_rgb)}" '
              f'rgb2="{_v(*room.sky_rgb)}" width="8" height="8"/>\n')
    if fl.kind == "plain":
        assets += _mat("floor", fl.rgb1)
    else:
        rep = 1.0 / fl.tile_m  # MuJoCo repeats a uniform texture texrepeat/2 times per m,
        # and one repeat of the builtin checker holds 2 × 2 tiles
        assets += (f'    <texture name="floor" type="2d" builtin="checker" rgb1="{_v(*fl.rgb1)}" '
                   f'rgb2="{_v(*fl.rgb2)}" width="512" height="512"/>\n')
        assets += _mat("floor", (1.0, 1.0, 1.0),
                       f' texture="floor" texrepeat="{_v(rep, rep)}" texuniform="true"')
    assets += _mat("wall", room.wall_rgb)
    assets += _mat("pole", scene.pole.rgb)
    for i, d in enumerate(scene.distractors):
        assets += _mat(f"distractor{i}", d.rgb)
    for name, p in zip(pole_names(scene)[1:], scene.lookalikes, strict=True):
        assets += _mat(name, p.rgb)

    half_x = max(abs(room.x_min), abs(room.x_max)) + 1.0
    half_y = max(abs(room.y_min), abs(room.y_max)) + 1.0
    world = (f'    <light name="sun" type="directional" dir="{_v(*li.direction)}" '
             f'diffuse="{_v(li.diffuse, li.diffuse, li.diffuse)}" specular="0 0 0" '
             'ambient="0 0 0" castshadow="false"/>\n')
    world += (f'    <geom name="floor" type="plane" size="{_v(half_x, half_y, 0.1)}" '
              'material="floor"/>\n')
    t, hz = 0.05, room.wall_height / 2
    cx, cy = (room.x_min + room.x_max) / 2, (room.y_min + room.y_max) / 2
    hx, hy = (room.x_max - room.x_min) / 2 + 2 * t, (room.y_max - room.y_min) / 2 + 2 * t
    walls = {
        "wall_north": (cx, room.y_max + t, hx, t),
        "wall_south": (cx, room.y_min - t, hx, t),
        "wall_east": (room.x_max + t, cy, t, hy),
        "wall_west": (room.x_min - t, cy, t, hy),
    }
    for name, (x, y, sx, sy) in walls.items():
        world += (f'    <geom name="{name}" type="box" pos="{_v(x, y, hz)}" '
                  f'size="{_v(sx, sy, hz)}" material="wall" contype="0" conaffinity="1"/>\n')
    poles = list(zip(pole_names(scene), scene.poles(), strict=True))
    world += _pole_xml(*poles[0])
    for i, d in enumerate(scene.distractors):
        if d.kind == "box":
            world += (f'    <geom name="distractor{i}" type="box" pos="{_v(d.x, d.y, d.size[2])}" '
                      f'size="{_v(*d.size)}" euler="0 0 {_v(math.radians(d.yaw_deg))}" '
                      f'material="distractor{i}" contype="0" conaffinity="1"/>\n')
        else:
            world += (f'    <geom name="distractor{i}" type="cylinder" '
                      f'pos="{_v(d.x, d.y, d.size[2])}" size="{_v(d.size[0], d.size[2])}" '
                      f'material="distractor{i}" contype="0" conaffinity="1"/>\n')
    for name, p in poles[1:]:
        world += _pole_xml(name, p)
    visual = (f'    <headlight ambient="{_v(li.ambient, li.ambient, li.ambient)}" '
              'diffuse="0 0 0" specular="0 0 0"/>\n')
    return assets, world, visual


def _pole_xml(name: str, p: Pole) -> str:
    """A pole's geom (material ``name``): on the world body if it stands still, else in a mocap
    body of its own at its t = 0 position."""
    size = f'size="{_v(p.radius, p.height / 2)}" material="{name}" contype="0" conaffinity="1"'
    if not p.moving:
        return f'    <geom name="{name}" type="cylinder" pos="{_v(*p.centre)}" {size}/>\n'
    return (f'    <body name="{name}" mocap="true" pos="{_v(*p.centre)}">\n'
            f'      <geom name="{name}" type="cylinder" {size}/>\n'
            '    </body>\n')
