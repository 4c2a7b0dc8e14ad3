"""Clutter scenes: pole-like look-alikes around the target, and a target that may move.

``make_scene("clutter", seed)`` (:func:`eventkit.scene.generate.make_scene`) is the ``random``
scene of the same seed, drawn first, plus what :func:`add_clutter` draws after it from the
same generator: in 30 % of the scenes a moving target, and 1–3 look-alikes. A look-alike is
a :class:`~eventkit.scene.model.Pole` of the target's size and colour class (radius within ±30 %
of the target's, height 1.5–3 m like the ``random`` poles, dark grey 0.05–0.25 or bright
0.9–1.0 whatever the target's), placed in one of three ways, drawn per look-alike:

- ``beside``: 0.5–1.2 m to the side of the target (in x), at its depth ±0.5 m (in y);
- ``behind``: 0.5–2 m beyond the target on the line from the start, 0.15–0.6 m off it, so
  that the head's swing makes it pass behind the target in the image;
- ``late``: out of view at the start (|bearing| > 45°) and moving at 2–5 cm/s in a straight
  line that enters the start's view (|bearing| ≤ 32.5°, the half field of view) after
  20–80 s.

**The placement rule** (:func:`placement_problems`; a detector may rely on it): at the start
pose (the camera at :data:`~eventkit.scene.model.START_XY` heading +y), the target is the
pole-like object nearest the view's centre: every look-alike has |bearing| ≥ |target's
bearing| + 10°, or is out of view (|bearing| > 40°); so does every distractor cylinder of the
``random`` scene at least :data:`POLE_LIKE_HEIGHT_M` tall (those that do not are left out).
Over the first :data:`HORIZON_S` seconds, every look-alike's path stays ≥ 0.5 m from the
segment from the start to the target (at t = 0), except ``behind`` ones, which lie ≥ 0.5 m
past the target along that line; ≥ 0.6 m from the robot as it lies at the start (the camera
and its body behind it); ≥ 0.4 m (footprint to footprint) from every other object's path;
and inside the room, 0.3 m clear of the walls. A moving target's path keeps the same
distances from the distractors, the robot and the walls. Bearings are from +y, positive to
the right (+x), in degrees.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from eventkit.scene.model import START_XY, Pole, Scene, grey

HORIZON_S = 150.0
"""How long the paths of moving objects are checked, s (the ``clutter-20`` suite's duration)."""

VIEW_HALF_DEG = 32.5
"""Half the DVS's 65° field of view, deg: a look-alike is in view within it."""
IN_VIEW_DEG = 40.0
"""The rule's bound: a look-alike beyond this bearing counts as out of view, deg."""
LATE_OUT_DEG = 45.0
"""A ``late`` look-alike starts beyond this bearing, deg."""
BEARING_MARGIN_DEG = 10.0
"""A look-alike in view is at least this much further from the view's centre, deg."""
SEGMENT_CLEAR_M = 0.5
"""Distance of a look-alike from the segment start → target, m."""
BEHIND_PAST_M = 0.5
"""How far past the target a ``behind`` look-alike lies (at least), m."""
ROBOT_CLEAR_M = 0.6
"""Distance from the robot at the start (camera, body behind it), m."""
OBJECT_CLEAR_M = 0.4
"""Footprint-to-footprint distance between any two objects' paths, m."""
WALL_CLEAR_M = 0.3
"""Distance of a footprint from the walls, m."""
ROBOT_LENGTH_M = 1.3
"""The snake's length behind the camera at the start, m (16 modules of 8 cm)."""

PLACEMENTS = ("beside", "behind", "late")
"""The look-alikes' placement classes."""


def start_bearing_deg(x, y):
    """Bearing of ``(x, y)`` from the start pose, deg: 0 straight ahead (+y), + to the right.

    Examples
    --------
    >>> round(float(start_bearing_deg(-0.021 + 1.0, -0.920 + 1.0)), 6)
    45.0
    """
    return np.degrees(np.arctan2(np.asarray(x) - START_XY[0], np.asarray(y) - START_XY[1]))


def _bearing(x: float, y: float) -> float:
    """|:func:`start_bearing_deg`| of one point (plain floats: the generator's inner loop)."""
    return abs(math.degrees(math.atan2(x - START_XY[0], y - START_XY[1])))


def _point_segment(px, py, ax, ay, bx, by) -> float:
    dx, dy = bx - ax, by - ay
    den = dx * dx + dy * dy
    t = 0.0 if den == 0 else min(1.0, max(0.0, ((px - ax) * dx + (py - ay) * dy) / den))
    return math.hypot(px - (ax + t * dx), py - (ay + t * dy))


def segment_distance(a1, b1, a2, b2) -> float:
    """Smallest distance between the segments ``a1–b1`` and ``a2–b2`` in the plane, m.

    Examples
    --------
    >>> segment_distance((0, 0), (1, 0), (0, 1), (1, 2)), segment_distance((0, 0), (1, 1),
    ...                                                                    (0, 1), (1, 0))
    (1.0, 0.0)
    """
    (ax, ay), (bx, by), (cx, cy), (dx, dy) = a1, b1, a2, b2

    def cross(ox, oy, px, py, qx, qy):
        return (px - ox) * (qy - oy) - (py - oy) * (qx - ox)

    d1, d2 = cross(cx, cy, dx, dy, ax, ay), cross(cx, cy, dx, dy, bx, by)
    d3, d4 = cross(ax, ay, bx, by, cx, cy), cross(ax, ay, bx, by, dx, dy)
    if d1 * d2 < 0 and d3 * d4 < 0:
        return 0.0  # they cross
    return min(_point_segment(ax, ay, cx, cy, dx, dy), _point_segment(bx, by, cx, cy, dx, dy),
               _point_segment(cx, cy, ax, ay, bx, by), _point_segment(dx, dy, ax, ay, bx, by))


def path(obj, horizon_s: float = HORIZON_S) -> tuple[tuple[float, float], tuple[float, float]]:
    """Where ``obj`` (a pole or a distractor) is at t = 0 and at ``horizon_s``: its path."""
    if isinstance(obj, Pole):
        vx, vy = obj.velocity_mps
        return (obj.x, obj.y), (obj.x + vx * horizon_s, obj.y + vy * horizon_s)
    return (obj.x, obj.y), (obj.x, obj.y)


def footprint_m(obj) -> float:
    """Radius of a circle around an object's footprint, m."""
    return obj.radius if isinstance(obj, Pole) else obj.footprint_m


def clearance_m(a, b, horizon_s: float = HORIZON_S) -> float:
    """Footprint-to-footprint distance between two objects' paths, m (conservative: the
    paths' segments, whatever the times)."""
    return (segment_distance(*path(a, horizon_s), *path(b, horizon_s))
            - footprint_m(a) - footprint_m(b))


def robot_distance_m(obj, horizon_s: float = HORIZON_S) -> float:
    """Distance of an object's path from the robot at the start (camera and body), m."""
    body = (START_XY, (START_XY[0], START_XY[1] - ROBOT_LENGTH_M))
    return segment_distance(*path(obj, horizon_s), *body) - footprint_m(obj)


def entry_time_s(pole: Pole, horizon_s: float = HORIZON_S, step_s: float = 0.1) -> float:
    """First time the pole's axis is within the start view (|bearing| ≤ 32.5°), s (NaN if
    never before ``horizon_s``), on a grid of ``step_s``."""
    t = np.arange(0.0, horizon_s + step_s / 2, step_s)
    vx, vy = pole.velocity_mps
    b = np.abs(start_bearing_deg(pole.x + vx * t, pole.y + vy * t))
    inside = np.flatnonzero(b <= VIEW_HALF_DEG)
    return float(t[inside[0]]) if inside.size else math.nan


def _in_room(scene: Scene, obj, horizon_s: float) -> bool:
    margin = footprint_m(obj) + WALL_CLEAR_M
    return all(scene.room.contains(x, y, margin) for x, y in path(obj, horizon_s))


def _past_target_m(pole: Pole, target: Pole) -> float:
    """How far past the target ``pole`` lies along the line start → target (at t = 0), m."""
    ux, uy = target.x - START_XY[0], target.y - START_XY[1]
    n = math.hypot(ux, uy)
    return ((pole.x - target.x) * ux + (pole.y - target.y) * uy) / n


def placement_problems(scene: Scene, horizon_s: float = HORIZON_S) -> list[str]:
    """What breaks the placement rule (the module's docstring) in ``scene``; empty if none.

    Examples
    --------
    >>> from eventkit.scene.generate import make_scene
    >>> placement_problems(make_scene("clutter", 3))
    []
    """
    target, out = scene.pole, []
    if target.moving:
        if not _in_room(scene, target, horizon_s):
            out.append("target: its path leaves the room")
        if robot_distance_m(target, horizon_s) < ROBOT_CLEAR_M:
            out.append("target: its path comes too near the robot's start")
        for i, d in enumerate(scene.distractors):
            if clearance_m(target, d, horizon_s) < OBJECT_CLEAR_M:
                out.append(f"target: its path comes within {OBJECT_CLEAR_M} m of distractor {i}")
    out += [f"distractor {i}: a pole-like cylinder within {BEARING_MARGIN_DEG}° of the "
            "target's bearing" for i, d in enumerate(scene.distractors)
            if _pole_like_nearer(scene, d)]
    for i, la in enumerate(scene.lookalikes):
        others = [*scene.distractors, *scene.lookalikes[:i], *scene.lookalikes[i + 1:]]
        out += [f"lookalike {i}: {p}"
                for p in _lookalike_problems(scene, la, others, horizon_s, first=False)]
    return out


def _lookalike_problems(scene: Scene, la: Pole, others, horizon_s: float, *,
                        first: bool) -> list[str]:
    """The rule's breaches by one look-alike (with ``first``, only the first one found)."""
    target, out = scene.pole, []
    tb, b = _bearing(target.x, target.y), _bearing(la.x, la.y)
    if not (b >= tb + BEARING_MARGIN_DEG or b > IN_VIEW_DEG):
        out.append(f"bearing {b:.1f}° is within {BEARING_MARGIN_DEG}° of the target's "
                   f"{tb:.1f}°")
        if first:
            return out
    behind = not la.moving and _past_target_m(la, target) >= BEHIND_PAST_M
    off = segment_distance(*path(la, horizon_s), START_XY, (target.x, target.y))
    if not behind and off < SEGMENT_CLEAR_M:
        out.append(f"{off:.2f} m from the segment start → target")
    if robot_distance_m(la, horizon_s) < ROBOT_CLEAR_M:
        out.append("too near the robot's start")
    if not _in_room(scene, la, horizon_s):
        out.append("its path leaves the room")
    if out and first:
        return out
    for o in (target, *others):
        if clearance_m(la, o, horizon_s) < OBJECT_CLEAR_M:
            out.append(f"within {OBJECT_CLEAR_M} m of another object")
            break
    return out


def _moving_target(g: np.random.Generator, scene: Scene) -> Pole:
    """The target with a velocity of 0.5–1.5 cm/s in a random direction whose path keeps
    clear (100 tries; the target stays put if none does)."""
    pole = scene.pole
    for _ in range(100):
        speed, angle = g.uniform(0.005, 0.015), g.uniform(0.0, 2 * math.pi)
        moving = dataclasses.replace(pole, velocity_mps=(speed * math.cos(angle),
                                                         speed * math.sin(angle)))
        trial = dataclasses.replace(scene, pole=moving)
        if not placement_problems(trial):
            return moving
    return pole


def _candidate(g: np.random.Generator, kind: str, target: Pole, like: dict) -> Pole:
    """One draw of a look-alike's position (and velocity) of placement ``kind``."""
    sx, sy = START_XY
    if kind == "beside":
        side = 1.0 if g.random() < 0.5 else -1.0
        return Pole(x=target.x + side * g.uniform(0.5, 1.2), y=target.y + g.uniform(-0.5, 0.5),
                    **like)
    if kind == "behind":
        a, b = np.array(START_XY), np.array([target.x, target.y])
        u = (b - a) / np.linalg.norm(b - a)
        n = np.array([u[1], -u[0]])  # to the right of the line
        side = 1.0 if g.random() < 0.5 else -1.0
        if abs(target.x - sx) > 0.05:  # away from the view's centre: the rule needs it
            side = math.copysign(1.0, target.x - sx)
        p = b + u * g.uniform(0.5, 2.0) + n * side * g.uniform(0.15, 0.6)
        return Pole(x=float(p[0]), y=float(p[1]), **like)
    side = 1.0 if g.random() < 0.5 else -1.0
    speed, t_enter = g.uniform(0.02, 0.05), g.uniform(20.0, 80.0)
    beta = math.radians(VIEW_HALF_DEG)
    r = g.uniform(1.0, 4.5)  # where it crosses the edge of the start view, m from the start
    entry = np.array([sx + side * r * math.sin(beta), sy + r * math.cos(beta)])
    alpha = beta + math.radians(g.uniform(-60.0, 60.0))  # inward across the view's edge
    u = np.array([-side * math.cos(alpha), math.sin(alpha)])
    p0 = entry - u * speed * t_enter
    return Pole(x=float(p0[0]), y=float(p0[1]), velocity_mps=(float(u[0] * speed),
                                                               float(u[1] * speed)), **like)


def _fits(scene: Scene, la: Pole, kind: str) -> bool:
    if not _in_room_at_start(scene, la) or _lookalike_problems(
            scene, la, (*scene.distractors, *scene.lookalikes), HORIZON_S, first=True):
        return False
    if kind == "late":
        return _bearing(la.x, la.y) > LATE_OUT_DEG and 20.0 <= entry_time_s(la) <= 80.0
    if kind == "behind":
        return _past_target_m(la, scene.pole) >= BEHIND_PAST_M
    return True


def add_clutter(scene: Scene, g: np.random.Generator, *, tries: int = 200) -> Scene:
    """``scene`` (a ``random`` scene) with a possibly moving target and 1–3 look-alikes,
    drawn from ``g`` after everything ``random`` drew; named ``clutter``.

    Each look-alike draws its class, size and colour, then up to ``tries`` positions of its
    class; where none keeps the placement rule, the other classes are tried in turn, and
    where none of those fits either, the look-alike is left out.
    """
    scene = dataclasses.replace(scene, distractors=tuple(
        d for d in scene.distractors if not _pole_like_nearer(scene, d)))
    if g.random() < 0.3:
        scene = dataclasses.replace(scene, pole=_moving_target(g, scene))
    target = scene.pole
    for _ in range(int(g.integers(1, 4))):
        first = int(g.integers(0, len(PLACEMENTS)))
        like = {"radius": target.radius * g.uniform(0.7, 1.3), "height": g.uniform(1.5, 3.0),
                "rgb": grey(g.uniform(0.05, 0.25) if g.random() < 0.5 else g.uniform(0.9, 1.0))}
        for k in range(len(PLACEMENTS)):
            kind = PLACEMENTS[(first + k) % len(PLACEMENTS)]
            la = next((c for c in (_candidate(g, kind, target, like) for _ in range(tries))
                       if _fits(scene, c, kind)), None)
            if la is not None:
                scene = dataclasses.replace(scene, lookalikes=(*scene.lookalikes, la))
                break
    return dataclasses.replace(scene, name="clutter")


POLE_LIKE_HEIGHT_M = 1.0
"""A distractor cylinder at least this tall is pole-like: in view at the start it spans the
reference row and most of the image above it, as a pole does (ours)."""


def _pole_like_nearer(scene: Scene, d) -> bool:
    """Whether distractor ``d`` (of the ``random`` scene) is a pole-like cylinder that breaks
    the placement rule's bearing condition; such distractors are left out of clutter
    scenes, so that the rule holds for every pole-like object, not only the look-alikes."""
    if d.kind != "cylinder" or 2 * d.size[2] < POLE_LIKE_HEIGHT_M:
        return False
    tb, b = _bearing(scene.pole.x, scene.pole.y), _bearing(d.x, d.y)
    return not (b >= tb + BEARING_MARGIN_DEG or b > IN_VIEW_DEG)


def _in_room_at_start(scene: Scene, pole: Pole) -> bool:
    """Whether the pole stands inside the walls at t = 0 (else :class:`Scene` refuses it)."""
    r = scene.room
    return r.x_min < pole.x < r.x_max and r.y_min < pole.y < r.y_max
