"""Pinhole camera model of the DVS (docs/design.md, "Units and coordinates")."""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np


def bearing_rad(column_px, *, fov_deg: float = 65.0, width: int = 128):
    """Bearing of image column ``l`` from the optical axis, rad (+ right):
    ``atan((l − cx) / f)`` with the axis at ``cx = (width − 1)/2`` and
    ``f = (width/2) / tan(fov/2)`` (:class:`Camera`).

    Examples
    --------
    >>> round(float(np.degrees(bearing_rad(127.5))), 9)   # 64 px right of the axis: the edge
    32.5
    """
    return Camera(width=width, fov_deg=fov_deg).bearing_rad(column_px)


@dataclass(frozen=True, kw_only=True)
class Camera:
    """A pinhole camera with square pixels.

    Notes
    -----
    Pixel origin at the top-left, ``x`` to the right, ``y`` down, in pixel-index
    coordinates: the centre of pixel ``i`` is at ``i`` (as events carry their addresses), so
    the sensor spans ``−0.5 … width − 0.5`` and the optical axis falls between the two middle
    pixels, at 63.5 on a DVS128 (the paper writes 64). The field of view applies to the width
    (and, for the square DVS128, to the height too).

    Examples
    --------
    >>> round(Camera().focal_px, 1)
    100.5
    """

    width: int = 128
    """Sensor width, px (DVS128)."""
    height: int = 128
    """Sensor height, px (DVS128)."""
    fov_deg: float = 65.0
    """Horizontal field of view, degrees (paper, Sect. 5: φ = 65°)."""

    @property
    def focal_px(self) -> float:
        """Focal length in pixels, ``(width / 2) / tan(fov / 2)``."""
        return (self.width / 2) / math.tan(math.radians(self.fov_deg) / 2)

    @property
    def cx(self) -> float:
        """Column of the optical axis in pixel-index coordinates (63.5 on a DVS128)."""
        return (self.width - 1) / 2

    @property
    def cy(self) -> float:
        """Row of the optical axis in pixel-index coordinates (63.5 on a DVS128)."""
        return (self.height - 1) / 2

    def bearing_rad(self, column_px):
        """Bearing of image column ``column_px`` from the optical axis, rad (+ right)."""
        return np.arctan((np.asarray(column_px, np.float64) - self.cx) / self.focal_px)


DVS128 = Camera()
"""The paper's sensor: 128×128 px, 65° horizontal field of view."""


class CameraBound:
    """Mixin of the stage configs that depend on the camera (pole, depth, control, frames).

    The camera is not a field: it is never stored in a file's ``config`` (the recording's
    own size and field of view are), and ``--set`` cannot change it. A stage binds its
    config to the one camera it is handed (:meth:`on`); an unbound config sees the DVS128.

    Examples
    --------
    >>> from eventkit.perception.depth import DepthConfig
    >>> cfg = DepthConfig().on(Camera(width=240, height=180))
    >>> cfg.camera.width, DepthConfig().camera.width
    (240, 128)
    """

    @property
    def camera(self) -> Camera:
        """The camera this config is bound to (the DVS128 if none)."""
        return self.__dict__.get("_camera", DVS128)

    @property
    def sensor_width(self) -> int:
        """The camera's width, px."""
        return self.camera.width

    @property
    def sensor_height(self) -> int:
        """The camera's height, px."""
        return self.camera.height

    def on(self, camera: Camera | None):
        """A copy of this config bound to ``camera`` (None: this config as it is)."""
        if camera is None:
            return self
        bound = copy.copy(self)
        object.__setattr__(bound, "_camera", camera)
        return bound
