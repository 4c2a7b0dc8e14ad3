"""The scene model: the task (a room, a target pole, distractors) and the pole's ground truth.

A :class:`Scene` is a frozen description; :func:`make_scene` builds the paper's two cases
(Sect. 6) and seeded random ones. The ground-truth helpers (:func:`pole_depth`,
:func:`pole_distance`, :func:`pole_columns`, :func:`pole_ground_truth`) and the quaternion
helpers are pure functions of a camera pose and a pole. Nothing here imports MuJoCo: the
simulator turns a scene into MJCF (:func:`recorders.scenes.scene_mjcf`), and readers parse
the scene a recording stores (``/scene``, :meth:`Scene.from_json`) without it.

Notes
-----
World frame: metres, z up, the robot starts at the paper's DVS position heading +y.

Camera pose: ``camera_pos`` (3,) is the DVS optical centre in the world; ``camera_quat`` (4,)
is ``(w, x, y, z)`` of the camera frame in the computer-vision convention: ``x`` = image right,
``y`` = image down, ``z`` = the optical axis (forward). (MuJoCo's own camera frame has ``y`` up
and looks along ``−z``; :mod:`recorders.physics` converts.)

Image coordinates: px from the top-left, in pixel-index coordinates as the events carry
them (the centre of pixel ``i`` is at ``i``), so the optical axis is at column 63.5, row 63.5
(``eventkit.camera.Camera``'s ``cx``, ``cy``), and a detector's columns compare with these
directly.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from eventkit.camera import Camera
from eventkit.errors import ConfigError

SCENE_NAMES = ("paper-case1", "paper-case2", "random")
"""Names :func:`make_scene` knows."""

FLOOR_KINDS = ("plain", "tiles", "checker")
"""Floor textures: uniform, low-contrast tiles (default), high-contrast checker."""

RGB = tuple[float, float, float]


def _rgb(v: float) -> RGB:
    return (float(v), float(v), float(v))


@dataclass(frozen=True, kw_only=True)
class Pole:
    """A vertical cylinder standing on the floor.

    Examples
    --------
    >>> Pole(x=0.574, y=1.55).centre
    (0.574, 1.55, 1.2)
    """

    x: float
    """Axis position, m (paper, Sect. 6: ±0.574)."""
    y: float
    """Axis position, m (paper, Sect. 6: 1.550)."""
    radius: float = 0.05
    """Radius, m (ours: the paper gives none; 0.05 m gives the widths the prototype measured,
    ≈ 4 px at 2.5 m and 20 px at 0.5 m, since w ≈ f·2r/d = 100.5·0.1/d; docs/design.md)."""
    height: float = 2.4
    """Height, m (paper, Sect. 6 gives the pole's position as (x, y, 1.200); V-REP reports an
    object's centre, so a pole standing on the floor with its centre at 1.2 m is 2.4 m tall —
    taller than the DVS's view at the start, so the pole spans the image's height)."""
    rgb: RGB = (0.15, 0.15, 0.15)
    """Colour (ours: a dark pole against light walls, so both edges have high contrast)."""

    def __post_init__(self):
        if not (self.radius > 0 and self.height > 0):
            raise ConfigError(f"pole: radius and height must be positive, got "
                              f"{self.radius}, {self.height}")

    @property
    def centre(self) -> tuple[float, float, float]:
        """Centre of the cylinder, m (the paper's "position")."""
        return (self.x, self.y, self.height / 2)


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
            raise ConfigError(f"floor.kind={self.kind!r}: expected one of {FLOOR_KINDS}")
        if not self.tile_m > 0:
            raise ConfigError(f"floor.tile_m must be positive, got {self.tile_m}")

    @classmethod
    def named(cls, kind: str) -> Floor:
        """The default floor of each kind: ``plain``, ``tiles`` or ``checker``.

        ``checker`` is high contrast (0.8/0.2, 0.25 m squares), the kind the prototype
        measured (docs/design.md).
        """
        if kind == "plain":
            return cls(kind="plain", rgb1=_rgb(0.5), rgb2=_rgb(0.5))
        if kind == "tiles":
            return cls()
        if kind == "checker":
            return cls(kind="checker", rgb1=_rgb(0.8), rgb2=_rgb(0.2), tile_m=0.25)
        raise ConfigError(f"floor {kind!r}: expected one of {FLOOR_KINDS}")


@dataclass(frozen=True, kw_only=True)
class Room:
    """Walls around the scene (plain boxes) and a uniform sky above them."""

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


@dataclass(frozen=True, kw_only=True)
class Distractor:
    """A static object that is not the target: a box or a cylinder resting on the floor."""

    kind: Literal["box", "cylinder"]
    """Shape."""
    x: float
    """Centre, m."""
    y: float
    """Centre, m."""
    size: tuple[float, float, float]
    """Box: half sizes (x, y, z), m; cylinder: (radius, radius, half height), m."""
    yaw_deg: float = 0.0
    """Rotation about z, deg."""
    rgb: RGB = (0.5, 0.5, 0.5)
    """Colour."""


@dataclass(frozen=True, kw_only=True)
class Scene:
    """Everything in the world but the robot.

    Examples
    --------
    >>> s = make_scene("paper-case2")
    >>> s.pole.x, s.pole.y, s.pole.height
    (0.574, 1.55, 2.4)
    >>> Scene.from_json(s.to_json()) == s
    True
    """

    name: str
    """Scene name (``paper-case1``, ``paper-case2``, ``random``, or the user's)."""
    pole: Pole
    """The target pole."""
    floor: Floor = field(default_factory=Floor)
    """Floor texture."""
    room: Room = field(default_factory=Room)
    """Walls and sky."""
    lighting: Lighting = field(default_factory=Lighting)
    """Lights."""
    distractors: tuple[Distractor, ...] = ()
    """Other objects."""
    seed: int | None = None
    """Seed that made a random scene (``None`` for the paper's scenes or an unseeded one)."""

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (for the recording's ``/scene`` attributes)."""
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        """JSON text of :meth:`to_dict`, keys sorted."""
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Scene:
        """Inverse of :meth:`to_dict`."""
        def tup(v):
            return tuple(tup(x) for x in v) if isinstance(v, list | tuple) else v

        def build(kind, data):
            return kind(**{k: tup(v) for k, v in data.items()})

        return cls(name=d["name"], pole=build(Pole, d["pole"]), floor=build(Floor, d["floor"]),
                   room=build(Room, d["room"]), lighting=build(Lighting, d["lighting"]),
                   distractors=tuple(build(Distractor, x) for x in d.get("distractors", ())),
                   seed=d.get("seed"))

    @classmethod
    def from_json(cls, text: str) -> Scene:
        """Inverse of :meth:`to_json`."""
        return cls.from_dict(json.loads(text))


PAPER_POLE_Y = 1.550
"""The paper's poles' y, m (Sect. 6)."""
PAPER_POLE_X = 0.574
"""The paper's poles' |x|, m (case 1 at −0.574, case 2 at +0.574; Sect. 6)."""


def make_scene(name: str, rng: np.random.Generator | int | None = None, *,
               floor: str | Floor | None = None) -> Scene:
    """Build a named scene.

    Parameters
    ----------
    name : {"paper-case1", "paper-case2", "random"}
        ``paper-case1``: the pole left at (−0.574, 1.550); ``paper-case2``: right at
        (0.574, 1.550) (paper, Sect. 6). ``random``: drawn from ``rng`` (see Notes).
    rng : numpy.random.Generator, int or None
        Randomness for ``random`` (ignored by the paper's scenes). An int is a seed, stored in
        :attr:`Scene.seed`; the same seed gives the same scene.
    floor : str or Floor, optional
        Override the floor (``"plain"``, ``"tiles"``, ``"checker"`` or a :class:`Floor`).

    Notes
    -----
    ``random`` draws: the pole's axis at x ∈ [−0.8, 0.8], y ∈ [0.8, 3.0] m (in view at the
    start), radius ∈ [0.03, 0.08] m, height ∈ [1.5, 3.0] m, dark (grey 0.05–0.25) or bright
    (0.9–1.0) against walls of grey 0.35–0.65; the floor plain, tiles (log contrast
    0.03–0.15, tiles 0.3–0.8 m) or checker (log contrast 0.4–1.4, 0.15–0.5 m); ambient
    0.2–0.5, a directional light of 0.2–0.6 from a random azimuth at 40–80° elevation; 0–3
    boxes or cylinders at least 0.5 m off the line from the start to the pole and 0.6 m from
    both ends.

    Examples
    --------
    >>> make_scene("random", 7) == make_scene("random", 7)
    True
    """
    if name == "paper-case1":
        scene = Scene(name=name, pole=Pole(x=-PAPER_POLE_X, y=PAPER_POLE_Y))
    elif name == "paper-case2":
        scene = Scene(name=name, pole=Pole(x=PAPER_POLE_X, y=PAPER_POLE_Y))
    elif name == "random":
        scene = _random_scene(rng)
    else:
        raise ConfigError(f"scene {name!r}: expected one of {', '.join(SCENE_NAMES)}")
    if floor is not None:
        fl = floor if isinstance(floor, Floor) else Floor.named(floor)
        scene = dataclasses.replace(scene, floor=fl)
    return scene


START_XY = (-0.021, -0.920)
"""The DVS's start in the paper's scenes, m (Sect. 6), used to keep random objects clear."""


def _random_scene(rng: np.random.Generator | int | None) -> Scene:
    seed = int(rng) if isinstance(rng, int | np.integer) else None
    g = np.random.default_rng(rng)
    u = g.uniform
    wall = u(0.35, 0.65)
    if g.random() < 0.5:
        pole_grey = u(0.05, 0.25)
    else:
        pole_grey = u(0.9, 1.0)
    pole = Pole(x=u(-0.8, 0.8), y=u(0.8, 3.0), radius=u(0.03, 0.08), height=u(1.5, 3.0),
                rgb=_rgb(pole_grey))
    kind = str(g.choice(FLOOR_KINDS, p=[0.3, 0.5, 0.2]))
    base = u(0.3, 0.6)
    if kind == "plain":
        floor = Floor(kind="plain", rgb1=_rgb(base), rgb2=_rgb(base), tile_m=0.5)
    elif kind == "tiles":
        floor = Floor(kind="tiles", rgb1=_rgb(base), rgb2=_rgb(base * math.exp(-u(0.03, 0.15))),
                      tile_m=u(0.3, 0.8))
    else:
        hi = min(base * 1.6, 0.95)
        floor = Floor(kind="checker", rgb1=_rgb(hi), rgb2=_rgb(hi * math.exp(-u(0.4, 1.4))),
                      tile_m=u(0.15, 0.5))
    az, el = u(0, 2 * math.pi), math.radians(u(40, 80))
    light = Lighting(ambient=u(0.2, 0.5), diffuse=u(0.2, 0.6),
                     direction=(-math.cos(el) * math.cos(az), -math.cos(el) * math.sin(az),
                                -math.sin(el)))
    room = Room(wall_rgb=_rgb(wall), sky_rgb=_rgb(u(0.4, 0.8)))
    distractors = []
    a = np.array(START_XY)
    b = np.array([pole.x, pole.y])
    for _ in range(int(g.integers(0, 4))):
        for _try in range(100):
            p = np.array([u(room.x_min + 0.4, room.x_max - 0.4), u(-0.5, room.y_max - 0.4)])
            t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
            off_line = np.hypot(*(p - (a + t * (b - a))))
            if (off_line > 0.5 and np.hypot(*(p - a)) > 0.6 and np.hypot(*(p - b)) > 0.6
                    and all(np.hypot(p[0] - d.x, p[1] - d.y) > 0.5 for d in distractors)):
                break
        else:
            continue
        grey = _rgb(u(0.1, 0.9))
        if g.random() < 0.5:
            size = (u(0.05, 0.3), u(0.05, 0.3), u(0.05, 0.5))
            distractors.append(Distractor(kind="box", x=float(p[0]), y=float(p[1]), size=size,
                                          yaw_deg=u(0, 90), rgb=grey))
        else:
            r = u(0.02, 0.15)
            distractors.append(Distractor(kind="cylinder", x=float(p[0]), y=float(p[1]),
                                          size=(r, r, u(0.1, 1.5)), rgb=grey))
    return Scene(name="random", pole=pole, floor=floor, room=room, lighting=light,
                 distractors=tuple(distractors), seed=seed)


# --- ground truth ------------------------------------------------------------------------


def quat_to_mat(quat) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion ``(w, x, y, z)``; columns = frame axes."""
    w, x, y, z = (float(v) for v in np.asarray(quat, np.float64) / np.linalg.norm(quat))
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def mat_to_quat(mat) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` with ``w ≥ 0`` of a rotation matrix (3, 3)."""
    m = np.asarray(mat, np.float64)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2 * math.sqrt(tr + 1)
        q = [s / 4, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2 * math.sqrt(1 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2 * math.sqrt(1 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2 * math.sqrt(1 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def level_camera_quat(heading_rad: float = 0.0) -> np.ndarray:
    """Camera quaternion (CV convention) of a level camera heading ``heading_rad``.

    The heading is counter-clockwise from +y seen from above (0 = facing +y, the robot's
    start; −π/2 = facing +x).

    Examples
    --------
    >>> (np.round(quat_to_mat(level_camera_quat(0.0)), 6) + 0.0).tolist()  # columns: R, D, F
    [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]
    """
    fx, fy = -math.sin(heading_rad), math.cos(heading_rad)
    forward = np.array([fx, fy, 0.0])
    right = np.array([fy, -fx, 0.0])
    down = np.array([0.0, 0.0, -1.0])
    return mat_to_quat(np.stack([right, down, forward], axis=1))


@dataclass(frozen=True, kw_only=True)
class PoleTruth:
    """Ground truth of one pole seen from one camera pose (see :func:`pole_ground_truth`)."""

    depth: float
    """Depth of the pole's axis along the optical axis, m (the d of Eq. 3)."""
    distance: float
    """Horizontal distance from the optical centre to the pole's axis, m."""
    left_px: float
    """Column of the left silhouette edge at the reference row, px (NaN if not in front)."""
    right_px: float
    """Column of the right silhouette edge at the reference row, px."""
    width_px: float
    """``right_px − left_px``, px."""
    offset_px: float
    """Centre column ``(left_px + right_px) / 2``, px (what pairing two edge lines measures;
    off axis slightly further out than the axis's projection: 0.02 px at 2 m ahead and 0.5 m
    aside, 0.2 px at 0.5 m ahead and 0.1 m aside)."""
    visible: bool
    """In front of the camera, the reference row's ray meets the pole between its foot and
    top, and at least part of it lies within the image's columns."""


def _camera_axes(camera_quat) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    m = quat_to_mat(camera_quat)
    return m[:, 0], m[:, 1], m[:, 2]  # right, down, forward


def _row_plane(camera_quat, row: float, camera: Camera):
    right, down, fwd = _camera_axes(camera_quat)
    base = fwd + ((row - camera.cy) / camera.focal_px) * down
    return right, base, fwd


def pole_distance(camera_pos, pole: Pole) -> float:
    """Horizontal distance from the optical centre to the pole's axis, m.

    Examples
    --------
    >>> pole_distance((0.0, 0.0, 0.05), Pole(x=0.3, y=0.4))
    0.5
    """
    c = np.asarray(camera_pos, np.float64)
    return float(math.hypot(pole.x - c[0], pole.y - c[1]))


def pole_depth(camera_pos, camera_quat, pole: Pole, *, row: float = 64.0,
               camera: Camera | None = None) -> float:
    """Depth of the pole's axis along the optical axis, m (the d of Eq. 3).

    The point of the axis taken is where the axis crosses the plane of the image row ``row``
    (for a level camera and row 64: the axis at the camera's height).

    Examples
    --------
    >>> pole_depth((0, 0, 0.05), level_camera_quat(0.0), Pole(x=0.5, y=2.0))
    2.0
    """
    cam = camera if camera is not None else Camera()
    c = np.asarray(camera_pos, np.float64)
    right, base, fwd = _row_plane(camera_quat, row, cam)
    n = np.cross(base, right)
    w = np.array([pole.x - c[0], pole.y - c[1]])
    z = c[2] if abs(n[2]) < 1e-9 else c[2] - (n[0] * w[0] + n[1] * w[1]) / n[2]
    p = np.array([pole.x, pole.y, z]) - c
    return float(p @ fwd)


def _cross2(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def pole_columns(camera_pos, camera_quat, pole: Pole, *, row: float = 64.0,
                 camera: Camera | None = None) -> tuple[float, float]:
    """Columns of the pole's two silhouette edges at image row ``row``, px (left, right).

    An edge is where the row's ray is tangent to the cylinder (an exact pinhole projection of
    the silhouette, not the small-angle ``f·2r/d``). NaN, NaN if the camera is inside the
    pole or the pole is behind it.

    Examples
    --------
    >>> # pole of radius 0.05 m 2 m straight ahead: edges at 63.5 ± f·tan(asin(0.05/2))
    >>> l, r = pole_columns((0, 0, 0.05), level_camera_quat(0.0), Pole(x=0.0, y=2.0))
    >>> round(l, 3), round(r, 3)
    (60.988, 66.012)
    """
    cam = camera if camera is not None else Camera()
    c = np.asarray(camera_pos, np.float64)
    right, base, _ = _row_plane(camera_quat, row, cam)
    w = np.array([pole.x - c[0], pole.y - c[1]])
    r2 = pole.radius ** 2
    if w @ w <= r2:
        return math.nan, math.nan
    bx, rx = base[:2], right[:2]
    a_, b_ = _cross2(bx, w), _cross2(rx, w)
    qa = b_ * b_ - r2 * (rx @ rx)
    qb = 2 * (a_ * b_ - r2 * (bx @ rx))
    qc = a_ * a_ - r2 * (bx @ bx)
    disc = qb * qb - 4 * qa * qc
    if disc < 0 or abs(qa) < 1e-15:
        return math.nan, math.nan
    sq = math.sqrt(disc)
    roots = sorted(((-qb - sq) / (2 * qa), (-qb + sq) / (2 * qa)))
    for a in roots:  # both tangent rays must point toward the pole, not away from it
        h = bx + a * rx
        if h @ w <= 0:
            return math.nan, math.nan
    f, cx = cam.focal_px, cam.cx
    return float(cx + f * roots[0]), float(cx + f * roots[1])


def pole_ground_truth(camera_pos, camera_quat, pole: Pole, *, row: float = 64.0,
                      camera: Camera | None = None) -> PoleTruth:
    """Depth, distance, projected width and centre column of ``pole`` from a camera pose.

    Parameters
    ----------
    camera_pos : (3,) array_like
        Optical centre, world, m.
    camera_quat : (4,) array_like
        ``(w, x, y, z)``, camera frame x right, y down, z forward (see the module's Notes).
    pole : Pole
    row : float
        Reference image row, px (the paper's row 64).
    camera : eventkit.camera.Camera, optional
        Intrinsics (default DVS128, 65°).

    Examples
    --------
    >>> gt = pole_ground_truth((0, 0, 0.05), level_camera_quat(0.0), Pole(x=0.5, y=2.0))
    >>> round(gt.depth, 6), round(gt.offset_px, 2), round(gt.width_px, 2), gt.visible
    (2.0, 88.63, 5.18, True)
    """
    cam = camera if camera is not None else Camera()
    c = np.asarray(camera_pos, np.float64)
    depth = pole_depth(c, camera_quat, pole, row=row, camera=cam)
    left, right = pole_columns(c, camera_quat, pole, row=row, camera=cam)
    width = right - left
    offset = (left + right) / 2
    right_ax, base, _ = _row_plane(camera_quat, row, cam)
    n = np.cross(base, right_ax)
    w = np.array([pole.x - c[0], pole.y - c[1]])
    z = c[2] if abs(n[2]) < 1e-9 else c[2] - (n[0] * w[0] + n[1] * w[1]) / n[2]
    visible = bool(np.isfinite(width) and depth > pole.radius and 0 <= z <= pole.height
                   and right > 0 and left < cam.width)
    return PoleTruth(depth=depth, distance=pole_distance(c, pole), left_px=left,
                     right_px=right, width_px=width, offset_px=offset, visible=visible)
