"""The pole's ground truth: depth, distance and silhouette columns from a camera pose.

Pure functions of a camera pose and a pole (any object with ``x``, ``y``, ``radius`` and
``height``, e.g. :class:`eventkit.scene.model.Pole`; a moving pole is placed first with
:meth:`~eventkit.scene.model.Pole.at`), and the quaternion helpers they use. No MuJoCo: the
simulator (:mod:`recorders.physics`) and readers use the same functions.

Notes
-----
Camera pose: ``camera_pos`` (3,) is the DVS optical centre in the world; ``camera_quat`` (4,)
is ``(w, x, y, z)`` of the camera frame in the computer-vision convention: ``x`` = image right,
``y`` = image down, ``z`` = the optical axis (forward). (MuJoCo's own camera frame has ``y`` up
and looks along ``−z``; :mod:`recorders.physics` converts.)

Image coordinates: px from the top-left, in pixel-index coordinates as the events carry
them (the centre of pixel ``i`` is at ``i``), so the optical axis is at column 63.5, row 63.5
(``eventkit.camera.Camera``'s ``cx``, ``cy``), and a detector's columns compare with these
directly.

Examples
--------
>>> gt = pole_ground_truth((0, 0, 0.05), level_camera_quat(0.0), Pole(x=0.5, y=2.0))
>>> round(gt.depth, 6), round(gt.distance, 4)
(2.0, 2.0616)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from eventkit.camera import Camera
from eventkit.scene.model import Pole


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
