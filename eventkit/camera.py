"""Pinhole camera model of the DVS (docs/design.md, "Units and coordinates")."""

from __future__ import annotations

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
    cam = Camera(width=width, fov_deg=fov_deg)
    return np.arctan((np.asarray(column_px, np.float64) - cam.cx) / cam.focal_px)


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
