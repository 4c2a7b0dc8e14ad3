"""What the DVS camera can see, for :class:`recorders.render.Renderer`: culling and the sky.

Two savings of the OpenGL renderer that change no pixel (docs/recorder.md, "Rendering"):

- **Culling** of the moving bodies' geoms and sites (the snake behind the head camera): a
  geom whose bounding sphere lies outside the view frustum makes no fragment, so it need not
  be drawn. :func:`regroup` puts them in a group of their own that the renderer switches on
  only when :func:`spheres_in_view` says one of them may be seen.
- **The sky.** MuJoCo draws a skybox as a textured cylinder over the whole image after the
  opaque geoms; of a flat (one-colour) skybox, what remains is that colour wherever no geom
  was drawn, i.e. wherever the depth buffer still holds its clear value. :func:`make_sky_list`
  compiles a display list that paints exactly those pixels, at a fraction of the cost on a
  software rasteriser.

No MuJoCo import: the functions take plain arrays (and PyOpenGL's ``GL`` module).
"""

from __future__ import annotations

import math

import numba
import numpy as np

CULL_GROUP = 1
"""Group of the geoms and sites on moving bodies, switched per frame."""

HIDDEN_GROUP = 3
"""Group of what MuJoCo's default options do not draw (groups 3–5)."""

MARGIN_SCALE, MARGIN_M = 1.05, 1e-3
"""Bounding spheres are enlarged by 5 % and 1 mm before the frustum test (conservative)."""


def regroup(group: np.ndarray, bodyid: np.ndarray, shown, radius) -> tuple[np.ndarray,
                                                                          np.ndarray]:
    """Regroup geoms or sites in place for culling; return the moving ones' ids and radii.

    Parameters
    ----------
    group : (n,) int ndarray
        ``geom_group`` or ``site_group`` of a private copy of the model, rewritten: what the
        default options draw (``shown[group] != 0``) goes to group 0 if it is on the world
        body and to :data:`CULL_GROUP` if it is on a moving body; the rest to
        :data:`HIDDEN_GROUP`.
    bodyid : (n,) int ndarray
        Body of each geom or site (0: the world).
    shown : (6,) array
        The default ``MjvOption`` group switches.
    radius : (n,) float array
        Bounding-sphere radius of each, m.

    Examples
    --------
    >>> g = np.array([0, 0, 4, 1])
    >>> ids, r = regroup(g, np.array([0, 2, 2, 3]), [1, 1, 1, 0, 0, 0], [1.0, 0.1, 0.2, 0.3])
    >>> g.tolist(), ids.tolist(), r.tolist()
    ([0, 1, 3, 1], [1, 3], [0.1, 0.3])
    """
    drawn = np.asarray(shown)[group] > 0
    moving = drawn & (np.asarray(bodyid) != 0)
    group[:] = np.where(drawn, np.where(moving, CULL_GROUP, 0), HIDDEN_GROUP)
    ids = np.flatnonzero(moving)
    return ids, np.asarray(radius, np.float64)[ids].copy()


@numba.njit(cache=True, nogil=True)
def _spheres_in_view_kernel(pos, ids, radius, cam_pos, cam_mat, near, tan_x, tan_y):
    """Whether any sphere ``(pos[ids[i]], radius[i])`` may reach into the view frustum.

    ``cam_mat`` is MuJoCo's camera frame (columns x right, y up, z backward), flat (9,);
    the frustum is ``depth >= near`` and ``|x| <= depth·tan_x``, ``|y| <= depth·tan_y``.
    Radii are enlarged by :data:`MARGIN_SCALE` and :data:`MARGIN_M`.
    """
    sx = math.sqrt(1.0 + tan_x * tan_x)
    sy = math.sqrt(1.0 + tan_y * tan_y)
    for i in range(ids.shape[0]):
        g = ids[i]
        dx = pos[g, 0] - cam_pos[0]
        dy = pos[g, 1] - cam_pos[1]
        dz = pos[g, 2] - cam_pos[2]
        x = dx * cam_mat[0] + dy * cam_mat[3] + dz * cam_mat[6]
        y = dx * cam_mat[1] + dy * cam_mat[4] + dz * cam_mat[7]
        depth = -(dx * cam_mat[2] + dy * cam_mat[5] + dz * cam_mat[8])
        r = radius[i] * MARGIN_SCALE + MARGIN_M
        if depth + r < near:
            continue
        if abs(x) - depth * tan_x > r * sx:
            continue
        if abs(y) - depth * tan_y > r * sy:
            continue
        return True
    return False


def spheres_in_view_reference(pos, ids, radius, cam_pos, cam_mat, near, tan_x, tan_y) -> bool:
    """NumPy reference of :func:`_spheres_in_view_kernel` (same arguments, same answer)."""
    if len(ids) == 0:
        return False
    rel = (np.asarray(pos)[ids] - cam_pos) @ np.asarray(cam_mat).reshape(3, 3)
    r = np.asarray(radius) * MARGIN_SCALE + MARGIN_M
    depth = -rel[:, 2]
    inside = depth + r >= near
    inside &= np.abs(rel[:, 0]) - depth * tan_x <= r * math.sqrt(1.0 + tan_x * tan_x)
    inside &= np.abs(rel[:, 1]) - depth * tan_y <= r * math.sqrt(1.0 + tan_y * tan_y)
    return bool(inside.any())


def spheres_in_view(pos, ids, radius, cam_pos, cam_mat, near: float, tan_x: float,
                    tan_y: float) -> bool:
    """Whether a bounding sphere of ``ids`` may be seen (see :func:`_spheres_in_view_kernel`).

    Examples
    --------
    >>> eye = np.eye(3).ravel()  # the camera looks along −z
    >>> pos = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])
    >>> [spheres_in_view(pos, np.array([k]), np.array([0.1]), np.zeros(3), eye, 0.01, 0.6, 0.6)
    ...  for k in (0, 1)]
    [True, False]
    """
    if len(ids) == 0:
        return False
    return bool(_spheres_in_view_kernel(
        np.ascontiguousarray(pos, np.float64), np.ascontiguousarray(ids, np.int64),
        np.ascontiguousarray(radius, np.float64), np.ascontiguousarray(cam_pos, np.float64),
        np.ascontiguousarray(cam_mat, np.float64).ravel(), float(near), float(tan_x),
        float(tan_y)))


def make_sky_list(gl, rgb) -> int:
    """Compile a display list that paints ``rgb`` (3 uint8) where nothing was drawn.

    "Nothing drawn" is "the depth buffer still holds its clear value": MuJoCo clears depth to
    0 and tests ``GL_GEQUAL`` (reversed z), and every geom's depth is above 0. The quad is
    drawn with ``glDepthRange(0, 0)`` (every fragment at depth 0, whatever the projection
    and clip control), depth test ``GL_GEQUAL``, no depth writes, no lighting, texture, fog
    or blending, so it replaces exactly the background pixels with the colour. All state is
    saved and restored (``glPushAttrib``, matrix stacks). Returns the list's id.
    """
    lst = gl.glGenLists(1)
    if not lst:
        raise RuntimeError("glGenLists returned 0")
    gl.glNewList(lst, gl.GL_COMPILE)
    gl.glPushAttrib(gl.GL_ALL_ATTRIB_BITS)
    gl.glMatrixMode(gl.GL_PROJECTION)
    gl.glPushMatrix()
    gl.glLoadIdentity()
    gl.glMatrixMode(gl.GL_MODELVIEW)
    gl.glPushMatrix()
    gl.glLoadIdentity()
    for cap in (gl.GL_LIGHTING, gl.GL_TEXTURE_2D, gl.GL_TEXTURE_CUBE_MAP, gl.GL_FOG,
                gl.GL_BLEND, gl.GL_CULL_FACE, gl.GL_ALPHA_TEST, gl.GL_STENCIL_TEST,
                gl.GL_SCISSOR_TEST, gl.GL_CLIP_PLANE0):
        gl.glDisable(cap)
    gl.glPolygonMode(gl.GL_FRONT_AND_BACK, gl.GL_FILL)
    gl.glEnable(gl.GL_DEPTH_TEST)
    gl.glDepthFunc(gl.GL_GEQUAL)
    gl.glDepthRange(0.0, 0.0)
    gl.glDepthMask(gl.GL_FALSE)
    gl.glColorMask(gl.GL_TRUE, gl.GL_TRUE, gl.GL_TRUE, gl.GL_TRUE)
    r, g, b = (int(v) for v in rgb)
    gl.glColor4ub(r, g, b, 255)
    gl.glBegin(gl.GL_QUADS)
    for x, y in ((-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)):
        gl.glVertex3f(x, y, 0.5)  # inside the clip volume under either depth convention
    gl.glEnd()
    gl.glMatrixMode(gl.GL_MODELVIEW)
    gl.glPopMatrix()
    gl.glMatrixMode(gl.GL_PROJECTION)
    gl.glPopMatrix()
    gl.glPopAttrib()
    gl.glEndList()
    return int(lst)



# --- the frame -----------------------------------------------------------------------------


@numba.njit(cache=True, nogil=True)
def _luma_kernel(rgb, weights, out):
    """``out[y, x] = float32(r·w0 + g·w1 + b·w2)`` of ``rgb`` read bottom-up (OpenGL rows):
    row ``y`` of ``out`` is row ``H − 1 − y`` of ``rgb``."""
    h = rgb.shape[0]
    w0, w1, w2 = weights[0], weights[1], weights[2]
    for y in range(h):
        src = h - 1 - y
        for x in range(rgb.shape[1]):
            out[y, x] = np.float32(rgb[src, x, 0] * w0 + rgb[src, x, 1] * w1
                                   + rgb[src, x, 2] * w2)


def luma_reference(rgb_bottom_up: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """NumPy reference of :func:`_luma_kernel`: what the renderer computed before it,
    ``(np.flipud(rgb) @ weights).astype(np.float32)``."""
    return (np.flipud(rgb_bottom_up).copy() @ weights).astype(np.float32)


def luma(rgb_bottom_up: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(H, W) float32 luma of an (H, W, 3) uint8 frame read bottom-up, rows top-down.

    The same numbers as :func:`luma_reference` whatever the order of the float64 sums: the
    exact luma of every one of the 2²⁴ colours with the renderer's weights lies at least
    9.5·10⁻¹³ (relative) from a float32 rounding boundary, thousands of float64 roundings
    away (checked exhaustively, docs/recorder.md).

    Examples
    --------
    >>> rgb = np.array([[[255, 255, 255]], [[0, 0, 0]]], np.uint8)   # bottom row white
    >>> luma(rgb, np.array([0.299, 0.587, 0.114]) / 255).tolist()
    [[0.0], [1.0]]
    """
    out = np.empty(rgb_bottom_up.shape[:2], np.float32)
    _luma_kernel(rgb_bottom_up, np.ascontiguousarray(weights, np.float64), out)
    return out
