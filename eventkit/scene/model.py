"""The scene model: the task (a room, a target pole, look-alikes, distractors) and its JSON.

A :class:`Scene` is a frozen description of everything in the world but the robot. Its JSON
(:meth:`Scene.to_json`) is what a recording stores in ``/scene`` and what a scene file holds
(``eventkit record --scene FILE.json``, :mod:`eventkit.scene.file`); :meth:`Scene.from_dict`
reads it strictly: a field left out takes its default, an unknown field, a wrong type or a bad
value is a one-line :class:`~eventkit.errors.ConfigError` naming the field.

The scenes themselves are made by :func:`eventkit.scene.generate.make_scene` (the paper's two
cases, seeded random and clutter scenes); the pole's ground truth is
:mod:`eventkit.scene.groundtruth`. Nothing here imports MuJoCo: the simulator turns a scene into
MJCF (:func:`recorders.scenes.scene_mjcf`), and readers parse the scene a recording stores
without it.

Notes
-----
World frame: metres, z up, the robot starts at the paper's DVS position (:data:`START_XY`)
heading +y. A pole may move: it travels in a straight line at :attr:`Pole.velocity_mps` from
t = 0, kinematically (nothing pushes it off its path); :meth:`Pole.at` places it at a time.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import types
from dataclasses import dataclass, field
from typing import Any, Literal, Union, get_args, get_origin, get_type_hints

from eventkit.errors import ConfigError

FLOOR_KINDS = ("plain", "tiles", "checker")
"""Floor textures: uniform, low-contrast tiles (default), high-contrast checker."""

START_XY = (-0.021, -0.920)
"""The DVS's start, m (the paper, Sect. 6): the robot starts here heading +y, its body
straight behind it along −y."""

ROBOT_BEHIND_M = 1.5
"""How far behind :data:`START_XY` the room must reach (the snake's 1.28 m body and a
margin), m (ours)."""

DOCS = 'docs/simulator.md, "Scene files"'
"""Where the scene format is described (named in error messages)."""

RGB = tuple[float, float, float]


def grey(v: float) -> RGB:
    """The colour ``(v, v, v)`` (floats)."""
    return (float(v), float(v), float(v))


class SceneFieldError(ConfigError):
    """A field of a scene object has a bad value.

    Attributes
    ----------
    owner : str
        The object, as a scene file names it at the top level (``pole``, ``floor``, ...).
    field : str
        The field within it (``radius``; a scene-level check names a path: ``pole.x``).
    reason : str
        What is wrong and what to do.
    """

    def __init__(self, owner: str, field: str, reason: str):
        super().__init__(f"{owner}.{field}: {reason}" if owner else f"{field}: {reason}")
        self.owner, self.field, self.reason = owner, field, reason

    def __reduce__(self):
        return type(self), (self.owner, self.field, self.reason)


def _check_positive(owner: str, name: str, value) -> None:
    if not value > 0:
        raise SceneFieldError(owner, name, f"must be > 0, got {value}")


def _check_finite(owner: str, name: str, *values) -> None:
    if not all(math.isfinite(v) for v in values):
        raise SceneFieldError(owner, name, f"must be finite, got {values}")


def _check_rgb(owner: str, name: str, rgb) -> None:
    if len(rgb) != 3 or not all(0.0 <= c <= 1.0 for c in rgb):
        raise SceneFieldError(owner, name, f"must be 3 numbers from 0 to 1 (red, green, blue), "
                                           f"got {list(rgb)}")


@dataclass(frozen=True, kw_only=True)
class Pole:
    """A vertical cylinder standing on the floor (the target, or a look-alike).

    Examples
    --------
    >>> Pole(x=0.574, y=1.55).centre
    (0.574, 1.55, 1.2)
    >>> p = Pole(x=0.0, y=2.0, velocity_mps=(0.01, 0.0))
    >>> (p.at(10.0).x, p.at(10.0).y), p.moving
    ((0.1, 2.0), True)
    """

    x: float
    """Axis position at t = 0, m (paper, Sect. 6: ±0.574)."""
    y: float
    """Axis position at t = 0, m (paper, Sect. 6: 1.550)."""
    radius: float = 0.05
    """Radius, m (ours: the paper gives none; 0.05 m gives the widths the prototype measured,
    ≈ 4 px at 2.5 m and 20 px at 0.5 m, since w ≈ f·2r/d = 100.5·0.1/d; docs/design.md)."""
    height: float = 2.4
    """Height, m (paper, Sect. 6 gives the pole's position as (x, y, 1.200); V-REP reports an
    object's centre, so a pole standing on the floor with its centre at 1.2 m is 2.4 m tall —
    taller than the DVS's view at the start, so the pole spans the image's height)."""
    rgb: RGB = (0.15, 0.15, 0.15)
    """Colour (ours: a dark pole against light walls, so both edges have high contrast)."""
    velocity_mps: tuple[float, float] = (0.0, 0.0)
    """Velocity in the floor plane (x, y), m/s, constant from t = 0 (ours: 0, the paper's
    poles stand still). A moving pole is kinematic: it follows its line whatever touches it."""

    def __post_init__(self):
        _check_finite("pole", "x", self.x)
        _check_finite("pole", "y", self.y)
        _check_positive("pole", "radius", self.radius)
        _check_positive("pole", "height", self.height)
        _check_rgb("pole", "rgb", self.rgb)
        if len(self.velocity_mps) != 2:
            raise SceneFieldError("pole", "velocity_mps", f"must be 2 numbers [vx, vy] in m/s, "
                                                          f"got {list(self.velocity_mps)}")
        _check_finite("pole", "velocity_mps", *self.velocity_mps)

    @property
    def centre(self) -> tuple[float, float, float]:
        """Centre of the cylinder at t = 0, m (the paper's "position")."""
        return (self.x, self.y, self.height / 2)

    @property
    def moving(self) -> bool:
        """Whether the pole moves (a velocity other than zero)."""
        return tuple(self.velocity_mps) != (0.0, 0.0)

    def at(self, t_s: float) -> Pole:
        """The pole at time ``t_s`` (s since the start): its axis moved by ``velocity_mps ·
        t_s``, the same velocity (so ``p.at(a).at(b) == p.at(a + b)`` up to rounding). A pole
        that does not move is returned itself, so static scenes compute exactly as before.
        """
        if not self.moving:
            return self
        vx, vy = self.velocity_mps
        return dataclasses.replace(self, x=self.x + vx * t_s, y=self.y + vy * t_s)


@dataclass(frozen=True, kw_only=True)
class Floor:
    """The floor's texture (a MuJoCo builtin checker texture on a plane).

    Notes
    -----
    A DVS sees the floor at a grazing angle from 4.6 cm: every tile edge ahead of the robot
    projects to a line through the vanishing point, and the one straight ahead is vertical,
    like a pole's edge. With a high-contrast checker, the prototype measured ≈ 210 kev/s and
    ≈ 700 k SNN spikes in 20 s from the floor alone. Indoor floors are mostly low-contrast, so
    the default is tiles of 0.5 m whose log-intensity step, ln(0.50/0.46) ≈ 0.08, is well
    under the DVS's 0.2 contrast threshold: tile edges fire only pixels whose threshold
    mismatch or noise brings them close, as real grout lines do. ``checker`` is the
    stress case.
    """

    kind: Literal["plain", "tiles", "checker"] = "tiles"
    """``plain`` (uniform ``rgb1``), ``tiles`` or ``checker`` (ours, see Notes)."""
    rgb1: RGB = (0.50, 0.50, 0.50)
    """First tile colour (ours)."""
    rgb2: RGB = (0.46, 0.46, 0.46)
    """Second tile colour (ours: 8 % darker, log contrast 0.08 < the DVS threshold 0.2)."""
    tile_m: float = 0.5
    """Side of one tile, m (ours: a common floor-tile size)."""

    def __post_init__(self):
        if self.kind not in FLOOR_KINDS:
            raise SceneFieldError("floor", "kind", f"{self.kind!r}: expected one of "
                                                   f"{', '.join(FLOOR_KINDS)}")
        _check_positive("floor", "tile_m", self.tile_m)
        _check_rgb("floor", "rgb1", self.rgb1)
        _check_rgb("floor", "rgb2", self.rgb2)

    @classmethod
    def named(cls, kind: str) -> Floor:
        """The default floor of each kind: ``plain``, ``tiles`` or ``checker``.

        ``checker`` is high contrast (0.8/0.2, 0.25 m squares), the kind the prototype
        measured (docs/design.md).
        """
        if kind == "plain":
            return cls(kind="plain", rgb1=grey(0.5), rgb2=grey(0.5))
        if kind == "tiles":
            return cls()
        if kind == "checker":
            return cls(kind="checker", rgb1=grey(0.8), rgb2=grey(0.2), tile_m=0.25)
        raise ConfigError(f"floor {kind!r}: expected one of {FLOOR_KINDS}")


@dataclass(frozen=True, kw_only=True)
class Room:
    """Walls around the scene (plain boxes) and a uniform sky above them.

    The room must hold the robot: its start (:data:`START_XY`) at least 0.3 m from the side
    walls and :data:`ROBOT_BEHIND_M` from the south wall.
    """

    x_min: float = -3.0
    """West wall, m (ours: an indoor room, paper Sect. 6; 3 m either side of the start)."""
    x_max: float = 3.0
    """East wall, m (ours)."""
    y_min: float = -3.0
    """South wall (behind the robot), m (ours)."""
    y_max: float = 5.0
    """North wall (behind the poles), m (ours: 3.5 m behind the paper's poles)."""
    wall_height: float = 3.0
    """Wall height, m (ours; the DVS sees up to 3.1 m on the north wall at the start)."""
    wall_rgb: RGB = (0.75, 0.75, 0.75)
    """Wall colour (ours: light, so a dark pole stands out)."""
    sky_rgb: RGB = (0.6, 0.6, 0.6)
    """Colour above the walls (an unlit skybox, ours)."""

    def __post_init__(self):
        _check_finite("room", "x_min", self.x_min)
        _check_finite("room", "y_min", self.y_min)
        sx, sy = START_XY
        if not self.x_min <= sx - 0.3:
            raise SceneFieldError("room", "x_min", f"{self.x_min} leaves no room for the robot, "
                                                   f"which starts at x = {sx}: make it <= "
                                                   f"{sx - 0.3:.3f}")
        if not self.x_max >= sx + 0.3:
            raise SceneFieldError("room", "x_max", f"{self.x_max} leaves no room for the robot, "
                                                   f"which starts at x = {sx}: make it >= "
                                                   f"{sx + 0.3:.3f}")
        if not self.y_min <= sy - ROBOT_BEHIND_M:
            raise SceneFieldError("room", "y_min", f"{self.y_min} cuts through the robot's "
                                                   f"body (start y = {sy}, 1.3 m long): make "
                                                   f"it <= {sy - ROBOT_BEHIND_M:.3f}")
        if not self.y_max >= sy + 0.3:
            raise SceneFieldError("room", "y_max", f"{self.y_max} leaves no room ahead of the "
                                                   f"robot: make it >= {sy + 0.3:.3f}")
        _check_positive("room", "wall_height", self.wall_height)
        _check_rgb("room", "wall_rgb", self.wall_rgb)
        _check_rgb("room", "sky_rgb", self.sky_rgb)

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        """Whether the point ``(x, y)`` lies inside the walls, ``margin`` m clear of them."""
        return (self.x_min + margin < x < self.x_max - margin
                and self.y_min + margin < y < self.y_max - margin)


@dataclass(frozen=True, kw_only=True)
class Lighting:
    """Fixed scene lighting: an ambient term and one directional light, no shadows.

    Notes
    -----
    MuJoCo's headlight moves with the camera; its diffuse part would change the shading of
    every surface whenever the head turns, firing events on static scenery. Only its ambient
    part (view-independent) is kept.
    """

    ambient: float = 0.4
    """Ambient light level (ours)."""
    diffuse: float = 0.5
    """Directional light's diffuse level (ours)."""
    direction: tuple[float, float, float] = (0.3, 0.5, -1.0)
    """Direction the light travels, world (ours: from behind-left and above)."""

    def __post_init__(self):
        for name in ("ambient", "diffuse"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise SceneFieldError("lighting", name, f"must be from 0 to 1, got {v}")
        d = self.direction
        if len(d) != 3 or not all(math.isfinite(v) for v in d) or not any(d):
            raise SceneFieldError("lighting", "direction", f"must be 3 finite numbers, not all "
                                                           f"0 (a direction), got {list(d)}")


@dataclass(frozen=True, kw_only=True)
class Distractor:
    """A static object that is not the target: a box or a cylinder resting on the floor."""

    kind: Literal["box", "cylinder"]
    """Shape (no default: a distractor must say what it is)."""
    x: float
    """Centre, m (no default)."""
    y: float
    """Centre, m (no default)."""
    size: tuple[float, float, float]
    """Box: half sizes (x, y, z), m; cylinder: (radius, radius, half height), m (no default)."""
    yaw_deg: float = 0.0
    """Rotation about z, deg (ours: axis-aligned)."""
    rgb: RGB = (0.5, 0.5, 0.5)
    """Colour (ours: mid grey)."""

    def __post_init__(self):
        if self.kind not in ("box", "cylinder"):
            raise SceneFieldError("distractor", "kind", f"{self.kind!r}: expected box or "
                                                        "cylinder")
        _check_finite("distractor", "x", self.x)
        _check_finite("distractor", "y", self.y)
        if len(self.size) != 3 or not all(v > 0 for v in self.size):
            raise SceneFieldError("distractor", "size", f"must be 3 numbers > 0 (half sizes, "
                                                        f"m), got {list(self.size)}")
        _check_rgb("distractor", "rgb", self.rgb)

    @property
    def footprint_m(self) -> float:
        """Radius of a circle around its footprint on the floor, m (a box's half diagonal)."""
        if self.kind == "box":
            return math.hypot(self.size[0], self.size[1])
        return self.size[0]


@dataclass(frozen=True, kw_only=True)
class Scene:
    """Everything in the world but the robot.

    Examples
    --------
    >>> s = Scene(name="mine", pole=Pole(x=0.3, y=1.8))
    >>> s.floor == Floor() and s.lookalikes == () and s.distractors == ()
    True
    >>> Scene.from_json(s.to_json()) == s
    True
    >>> Scene.from_dict({"name": "x", "pole": {"x": 0.3, "y": 1.8, "radus": 0.1}})
    ... # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    eventkit.errors.ConfigError: scene: pole.radus: unknown field (did you mean radius?); ...
    """

    name: str
    """Scene name (``paper-case1``, ``paper-case2``, ``random``, ``clutter``, or the user's;
    a scene file's stem where the file gives none). No default in Python."""
    pole: Pole
    """The target pole (no default)."""
    floor: Floor = field(default_factory=Floor)
    """Floor texture (:class:`Floor`'s defaults: the low-contrast tiles)."""
    room: Room = field(default_factory=Room)
    """Walls and sky (:class:`Room`'s defaults)."""
    lighting: Lighting = field(default_factory=Lighting)
    """Lights (:class:`Lighting`'s defaults)."""
    distractors: tuple[Distractor, ...] = ()
    """Other objects: boxes and cylinders (ours: none)."""
    lookalikes: tuple[Pole, ...] = ()
    """Pole-like objects that are not the target (ours: none; clutter scenes draw 1–3). They
    are drawn and collide like distractors, and may move as the target may."""
    seed: int | None = None
    """Seed that made a generated scene (``None`` for the paper's scenes or an unseeded one)."""

    def __post_init__(self):
        if not self.name:
            raise SceneFieldError("", "name", "must not be empty")
        if self.seed is not None and not (isinstance(self.seed, int) and self.seed >= 0):
            raise SceneFieldError("", "seed", f"must be an integer >= 0 or null, got "
                                              f"{self.seed!r}")
        for path, obj in (("pole", self.pole),
                          *((f"lookalikes[{i}]", p) for i, p in enumerate(self.lookalikes)),
                          *((f"distractors[{i}]", d) for i, d in enumerate(self.distractors))):
            for axis, lo, hi in (("x", self.room.x_min, self.room.x_max),
                                 ("y", self.room.y_min, self.room.y_max)):
                v = getattr(obj, axis)
                if not lo < v < hi:
                    raise SceneFieldError("", f"{path}.{axis}", f"{v} is outside the room "
                                          f"({lo} to {hi}); move it, or the walls "
                                          f"(room.{axis}_min, room.{axis}_max)")

    def poles(self) -> tuple[Pole, ...]:
        """The target, then the look-alikes: every pole-like object."""
        return (self.pole, *self.lookalikes)

    @property
    def moving(self) -> bool:
        """Whether anything in the scene moves (the target or a look-alike)."""
        return any(p.moving for p in self.poles())

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (for the recording's ``/scene`` attributes).

        A pole's ``velocity_mps`` and the scene's ``lookalikes`` (added to the format later)
        are left out where they keep their defaults, so a static scene without look-alikes
        has the JSON that earlier versions wrote (and read).
        """
        d = dataclasses.asdict(self)
        for pole in (d["pole"], *d["lookalikes"]):
            if tuple(pole["velocity_mps"]) == (0.0, 0.0):
                del pole["velocity_mps"]
        if not d["lookalikes"]:
            del d["lookalikes"]
        return d

    def to_json(self) -> str:
        """JSON text of :meth:`to_dict`, keys sorted."""
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, d: Any, *, source: str = "scene") -> Scene:
        """Inverse of :meth:`to_dict`, strict: see the module's docstring.

        Parameters
        ----------
        d : dict
            The plain data (a parsed scene file or ``/scene`` attribute).
        source : str
            What the data came from, for messages (a file name).

        Raises
        ------
        ConfigError
            ``"<source>: <field>: <what is wrong, what to do>"``, the field as a path
            (``pole.radius``, ``distractors[1].size``; ``scene`` for the whole).
        """
        try:
            return _build(cls, d, "")
        except _Bad as e:
            raise ConfigError(f"{source}: {e.path or 'scene'}: {e.reason}") from None

    @classmethod
    def from_json(cls, text: str, *, source: str = "scene") -> Scene:
        """Inverse of :meth:`to_json` (see :meth:`from_dict`)."""
        return cls.from_dict(json.loads(text), source=source)


# --- reading plain data, field by field ------------------------------------------------------


class _Bad(Exception):
    def __init__(self, path: str, reason: str):
        super().__init__(path, reason)
        self.path, self.reason = path, reason


def _join(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def _what(value) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"{'true' if value else 'false'} (a boolean)"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, dict):
        return "an object {...}"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    return repr(value)


def _number(value, path: str, integer: bool = False):
    kind = int if integer else int | float
    if isinstance(value, bool) or not isinstance(value, kind):
        raise _Bad(path, f"expected {'an integer' if integer else 'a number'}, got "
                         f"{_what(value)}")
    if not integer and not math.isfinite(value):
        raise _Bad(path, f"must be a finite number, got {value}")
    return int(value) if integer else float(value)


def _convert(tp, value, path: str):
    """``value`` (plain JSON data) as type ``tp`` of a scene field, or :class:`_Bad`."""
    origin = get_origin(tp)
    if tp is float:
        return _number(value, path)
    if tp is int:
        return _number(value, path, integer=True)
    if tp is str:
        if not isinstance(value, str):
            raise _Bad(path, f"expected a string, got {_what(value)}")
        return value
    if origin is Literal:
        options = get_args(tp)
        if value not in options:
            raise _Bad(path, f"{_what(value)}: expected one of {', '.join(options)}")
        return value
    if origin in (Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        if value is None and len(args) < len(get_args(tp)):
            return None
        return _convert(args[0], value, path)
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, list):
            raise _Bad(path, f"expected a list, got {_what(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise _Bad(path, f"expected a list of {len(args)} numbers, got {_what(value)}")
        return tuple(_convert(a, v, f"{path}[{i}]") for i, (a, v) in
                     enumerate(zip(args, value, strict=True)))
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, path)
    raise TypeError(f"scene field type {tp!r} is not handled")  # a programming error


def _build(cls, data, path: str):
    """An instance of the scene dataclass ``cls`` from plain data at ``path``."""
    if not isinstance(data, dict):
        raise _Bad(path, f"expected an object {{...}} of fields, got {_what(data)}")
    fields = [f for f in dataclasses.fields(cls) if f.init]
    names = [f.name for f in fields]
    for key in data:
        if key not in names:
            close = difflib.get_close_matches(str(key), names, n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            raise _Bad(_join(path, str(key)), f"unknown field{hint}; the fields here are "
                                              f"{', '.join(names)} ({DOCS})")
    hints = get_type_hints(cls)
    kwargs = {}
    for f in fields:
        if f.name in data:
            kwargs[f.name] = _convert(hints[f.name], data[f.name], _join(path, f.name))
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise _Bad(_join(path, f.name), f"missing: it has no default, add it ({DOCS})")
    try:
        return cls(**kwargs)
    except SceneFieldError as e:
        raise _Bad(_join(path, e.field), e.reason) from None
