"""Making scenes: the paper's two cases and seeded random scenes (:func:`make_scene`).

``paper-case1`` and ``paper-case2`` are the paper's (Sect. 6); ``random`` draws a room, a
target pole, a floor, lights and distractors from a seed; ``clutter`` is a ``random`` scene
plus pole-like look-alikes, and sometimes a moving target (:mod:`eventkit.scene.clutter`). The
scene model is :mod:`eventkit.scene.model`; nothing here imports MuJoCo.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from eventkit.errors import ConfigError
from eventkit.scene.model import (
    FLOOR_KINDS,
    START_XY,
    Distractor,
    Floor,
    Lighting,
    Pole,
    Room,
    Scene,
    grey,
)

SCENE_NAMES = ("paper-case1", "paper-case2", "random", "clutter")
"""Names :func:`make_scene` knows."""

PAPER_POLE_Y = 1.550
"""The paper's poles' y, m (Sect. 6)."""
PAPER_POLE_X = 0.574
"""The paper's poles' |x|, m (case 1 at −0.574, case 2 at +0.574; Sect. 6)."""


def make_scene(name: str, rng: np.random.Generator | int | None = None, *,
               floor: str | Floor | None = None) -> Scene:
    """Build a named scene.

    Parameters
    ----------
    name : {"paper-case1", "paper-case2", "random", "clutter"}
        ``paper-case1``: the pole left at (−0.574, 1.550); ``paper-case2``: right at
        (0.574, 1.550) (paper, Sect. 6). ``random``: drawn from ``rng`` (see Notes).
        ``clutter``: a ``random`` scene plus 1–3 look-alikes (:mod:`eventkit.scene.clutter`).
    rng : numpy.random.Generator, int or None
        Randomness for ``random`` and ``clutter`` (ignored by the paper's scenes). An int is
        a seed, stored in :attr:`Scene.seed`; the same seed gives the same scene.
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
    both ends. ``clutter`` draws the same, from the same generator, and then its additions,
    so its room, floor, light and distractors are those of ``random`` for the same seed.

    Examples
    --------
    >>> make_scene("random", 7) == make_scene("random", 7)
    True
    >>> make_scene("clutter", 7).floor == make_scene("random", 7).floor
    True
    """
    if name == "paper-case1":
        scene = Scene(name=name, pole=Pole(x=-PAPER_POLE_X, y=PAPER_POLE_Y))
    elif name == "paper-case2":
        scene = Scene(name=name, pole=Pole(x=PAPER_POLE_X, y=PAPER_POLE_Y))
    elif name in ("random", "clutter"):
        seed = int(rng) if isinstance(rng, int | np.integer) else None
        g = np.random.default_rng(rng)
        scene = random_scene(g, seed)
        if name == "clutter":
            from eventkit.scene.clutter import add_clutter

            scene = add_clutter(scene, g)
    else:
        raise ConfigError(f"scene {name!r}: expected one of {', '.join(SCENE_NAMES)}")
    if floor is not None:
        fl = floor if isinstance(floor, Floor) else Floor.named(floor)
        scene = dataclasses.replace(scene, floor=fl)
    return scene


def random_scene(g: np.random.Generator, seed: int | None = None) -> Scene:
    """A ``random`` scene drawn from ``g`` (see :func:`make_scene`'s Notes), named ``random``.

    The draws, their order and so the scenes of every seed are those of the first version
    (tested against stored hashes): new scene kinds draw after them, never between.
    """
    u = g.uniform
    wall = u(0.35, 0.65)
    if g.random() < 0.5:
        pole_grey = u(0.05, 0.25)
    else:
        pole_grey = u(0.9, 1.0)
    pole = Pole(x=u(-0.8, 0.8), y=u(0.8, 3.0), radius=u(0.03, 0.08), height=u(1.5, 3.0),
                rgb=grey(pole_grey))
    kind = str(g.choice(FLOOR_KINDS, p=[0.3, 0.5, 0.2]))
    base = u(0.3, 0.6)
    if kind == "plain":
        floor = Floor(kind="plain", rgb1=grey(base), rgb2=grey(base), tile_m=0.5)
    elif kind == "tiles":
        floor = Floor(kind="tiles", rgb1=grey(base), rgb2=grey(base * math.exp(-u(0.03, 0.15))),
                      tile_m=u(0.3, 0.8))
    else:
        hi = min(base * 1.6, 0.95)
        floor = Floor(kind="checker", rgb1=grey(hi), rgb2=grey(hi * math.exp(-u(0.4, 1.4))),
                      tile_m=u(0.15, 0.5))
    az, el = u(0, 2 * math.pi), math.radians(u(40, 80))
    light = Lighting(ambient=u(0.2, 0.5), diffuse=u(0.2, 0.6),
                     direction=(-math.cos(el) * math.cos(az), -math.cos(el) * math.sin(az),
                                -math.sin(el)))
    room = Room(wall_rgb=grey(wall), sky_rgb=grey(u(0.4, 0.8)))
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
        colour = grey(u(0.1, 0.9))
        if g.random() < 0.5:
            size = (u(0.05, 0.3), u(0.05, 0.3), u(0.05, 0.5))
            distractors.append(Distractor(kind="box", x=float(p[0]), y=float(p[1]), size=size,
                                          yaw_deg=u(0, 90), rgb=colour))
        else:
            r = u(0.02, 0.15)
            distractors.append(Distractor(kind="cylinder", x=float(p[0]), y=float(p[1]),
                                          size=(r, r, u(0.1, 1.5)), rgb=colour))
    return Scene(name="random", pole=pole, floor=floor, room=room, lighting=light,
                 distractors=tuple(distractors), seed=seed)
