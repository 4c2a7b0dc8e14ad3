"""Grayscale frames from the DVS camera: MuJoCo's OpenGL renderer or a ray caster.

:class:`Renderer` wraps ``mujoco.Renderer`` (offscreen OpenGL; on a machine without a GPU,
EGL with Mesa's software rasteriser). :class:`RayCastRenderer` needs no OpenGL: one ray per
pixel through the pinhole with ``mujoco.mj_multiRay``, shaded like MuJoCo's fixed lights
(ambient + Lambertian directional light, material colour × texture) — deterministic on every
machine. :func:`make_renderer` picks one.

Both return ``(height, width)`` float32 frames in [0, 1], row 0 at the top (the pixel
convention of ``eventkit``: origin top-left, ``x`` right, ``y`` down), computed as the
luminance ``0.299 R + 0.587 G + 0.114 B`` of the linear colour values (MuJoCo writes no gamma
curve, so the values are proportional to the scene's radiance, which is what a DVS pixel's
log photoreceptor sees).

Notes
-----
OpenGL needs ``MUJOCO_GL=egl`` before the first ``import mujoco`` on a headless machine;
``recorders.snake`` sets it by default (``os.environ.setdefault``, so an explicit setting
wins) and survives a backend that fails while ``mujoco`` is imported (no libEGL): then
:class:`Renderer` raises and ``make_renderer("auto")`` ray casts.
"""

from __future__ import annotations

import copy
import math
import os
import warnings

import numpy as np

from eventkit.errors import EventkitError
from recorders import _glview, snake
from recorders.snake import CAMERA_NAME, mujoco  # mujoco: MUJOCO_GL=egl by default

RENDERER_KINDS = ("auto", "egl", "raycast")
"""Values of ``make_renderer(kind=...)``."""

_LUMA = np.array([0.299, 0.587, 0.114])
_LUMA_DN = _LUMA / 255.0


class RendererUnavailableError(EventkitError):
    """No renderer could be made (OpenGL failed and ray casting was not allowed)."""


def _camera_id(model: mujoco.MjModel, camera: str) -> int:
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if cid < 0:
        raise EventkitError(f"renderer: the model has no camera {camera!r}")
    return cid


class Renderer:
    """MuJoCo's OpenGL renderer for one camera, grayscale output, drawing only what it sees.

    The frames are those of ``mujoco.Renderer`` (``update_scene`` on the camera, then
    ``render``), bit for bit (tested), made cheaper in two ways that change no pixel
    (:mod:`recorders._glview`):

    - **Culling.** The geoms and sites of moving bodies (the snake) are drawn only when one
      of their bounding spheres may reach into the camera's view frustum: a geom outside the
      frustum makes no fragment, and the head camera does not see the body behind it. A
      moving pole (a mocap body, :mod:`recorders.scenes`) is drawn always, as the static
      geoms are.
    - **The sky.** A skybox of one colour (the scenes' flat sky) is not drawn as MuJoCo's
      textured cylinder over the whole image; its colour is painted where no geom was drawn.
      Used where that is exact: no transparent geom or site, no plane seen from behind, no
      infinite plane (haze), no geom as far as the skybox (a moving pole's distance is
      checked every frame), no multisampling, and a sky that renders as one colour (measured
      once, by rendering the sky alone).

    Parameters
    ----------
    model : mujoco.MjModel
    width, height : int
        Frame size, px (DVS128: 128 × 128).
    camera : str
        Camera name (the DVS: ``"dvs"``).
    cull : bool
        Use the two savings above (default); False draws every geom and the skybox, as
        ``mujoco.Renderer`` does.

    Raises
    ------
    RendererUnavailableError
        If OpenGL cannot be initialised (the message says what to install).
    """

    kind = "egl"

    def __init__(self, model: mujoco.MjModel, width: int = 128, height: int = 128,
                 camera: str = CAMERA_NAME, *, cull: bool = True):
        self.model, self.width, self.height, self.camera = model, width, height, camera
        self.cull = bool(cull)
        self._cam = _camera_id(model, camera)
        if snake.GL_IMPORT_ERROR is not None:  # the backend already failed at import
            raise RendererUnavailableError(_gl_message(snake.GL_IMPORT_ERROR))
        # A private copy of the model, with its own offscreen buffer size and geom and site
        # groups (nothing the simulation reads).
        self._vis = vis = copy.copy(model)
        vis.vis.global_.offwidth, vis.vis.global_.offheight = width, height
        self._opt = mujoco.MjvOption()
        # a mocap body's geoms (a moving pole) are drawn as the world's are, always: culled
        # with the snake's, they would make the renderer draw the snake whenever the pole is
        # in view (right, but slower)
        on_mocap = model.body_mocapid[vis.geom_bodyid] >= 0
        self._mocap_geoms = np.flatnonzero(on_mocap)
        self._moving_geoms, self._geom_r = _glview.regroup(
            vis.geom_group, np.where(on_mocap, 0, vis.geom_bodyid), self._opt.geomgroup,
            model.geom_rbound)
        self._moving_sites, self._site_r = _glview.regroup(
            vis.site_group, vis.site_bodyid, self._opt.sitegroup,
            np.abs(model.site_size).sum(axis=1))
        on = np.zeros(6, np.uint8)
        on[[0, _glview.CULL_GROUP]] = 1
        self._opt.geomgroup[:] = self._opt.sitegroup[:] = on
        self._gl = self._ctx = None
        try:
            self._gl = mujoco.GLContext(width, height)
            self._gl.make_current()
            self._ctx = mujoco.MjrContext(vis, mujoco.mjtFontScale.mjFONTSCALE_100)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        except Exception as e:  # ImportError, RuntimeError, mujoco.FatalError, OSError...
            self.close()
            gl = os.environ.get("MUJOCO_GL", "")
            raise RendererUnavailableError(_gl_message(f"MUJOCO_GL={gl}: {_first_line(e)}")
                                           ) from e
        self._scn = mujoco.MjvScene(vis, maxgeom=max(1000, 2 * (vis.ngeom + vis.nsite)))
        self._mjcam = mujoco.MjvCamera()
        self._mjcam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._mjcam.fixedcamid = self._cam
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._skybox = int(self._scn.flags[mujoco.mjtRndFlag.mjRND_SKYBOX])
        self._rgb = np.empty((height, width, 3), np.uint8)
        ty = math.tan(math.radians(float(model.cam_fovy[self._cam])) / 2)
        self._tan = (ty * width / height, ty)  # half-extent of the image plane at depth 1
        self._near = float(model.vis.map.znear * model.stat.extent)
        self._planes = np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)
        self._gl_module = _pyopengl() if self.cull else None
        self._sky_list = self._flat_sky_list() if self._gl_module is not None else None

    # --- what to draw ----------------------------------------------------------------------
    def _moving_in_view(self, data: mujoco.MjData) -> bool:
        pos, mat = data.cam_xpos[self._cam], data.cam_xmat[self._cam]
        args = (pos, mat, self._near, *self._tan)
        return (_glview.spheres_in_view(data.geom_xpos, self._moving_geoms, self._geom_r,
                                        *args)
                or _glview.spheres_in_view(data.site_xpos, self._moving_sites, self._site_r,
                                           *args))

    def _can_paint_sky(self, data: mujoco.MjData) -> bool:
        """Whether painting the sky instead of the skybox pass is exact for this frame."""
        pos = data.cam_xpos[self._cam]
        if float(np.linalg.norm(pos)) > self._sky_clear_m:
            return False  # a geom might lie as far as the skybox, which would cover it
        if len(self._mocap_geoms):  # moving poles: still within the reach assumed below?
            g = self._mocap_geoms
            far = np.linalg.norm(data.geom_xpos[g], axis=1) + self.model.geom_rbound[g]
            if float(far.max()) > self._sky_reach_m:
                return False
        for g in self._planes:  # a plane seen from behind is drawn transparent, after the sky
            normal = data.geom_xmat[g].reshape(3, 3)[:, 2]
            if float((pos - data.geom_xpos[g]) @ normal) < 1e-6:  # MuJoCo tests in float32
                return False
        return True

    def _flat_sky_list(self) -> int | None:
        """The display list that paints the sky, or None where that would not be exact."""
        m = self._vis
        sky = [t for t in range(m.ntex) if m.tex_type[t] == mujoco.mjtTexture.mjTEXTURE_SKYBOX]
        if not sky or self._ctx.offSamples > 0:
            return None
        t = sky[0]  # mjr_render draws the first skybox
        n = int(m.tex_width[t] * m.tex_height[t] * m.tex_nchannel[t])
        texels = m.tex_data[m.tex_adr[t]:m.tex_adr[t] + n].reshape(-1, m.tex_nchannel[t])
        if not np.all(texels == texels[0]):
            return None
        alpha = m.geom_rgba[:, 3].copy()
        has = m.geom_matid >= 0
        alpha[has] = m.mat_rgba[m.geom_matid[has], 3]
        drawn = np.asarray(self._opt.geomgroup)[m.geom_group] > 0
        site_drawn = np.asarray(self._opt.sitegroup)[m.site_group] > 0
        if np.any(alpha[drawn] < 0.995) or np.any(m.site_rgba[site_drawn, 3] < 0.995):
            return None  # transparent geoms are drawn after the skybox, blended over it
        size = m.geom_size[self._planes]
        if np.any((size[:, 0] == 0) | (size[:, 1] == 0)):
            return None  # an infinite plane: the skybox pass adds haze over it
        # every geom (the world's, and the moving bodies' within the model's extent) must lie
        # nearer than the skybox, which MuJoCo draws at 0.7 zfar around the camera
        far = float(m.vis.map.zfar * m.stat.extent)
        static = drawn & (m.geom_bodyid == 0) & (m.geom_type != mujoco.mjtGeom.mjGEOM_PLANE)
        reach = np.linalg.norm(m.geom_pos[static], axis=1) + m.geom_rbound[static]
        reach = max(float(reach.max(initial=0.0)), 2.0 * float(m.stat.extent))
        self._sky_reach_m = reach  # a moving pole beyond it is checked frame by frame
        self._sky_clear_m = 0.6 * far - reach
        if self._sky_clear_m <= 0:
            return None
        gl = self._gl_module
        # the sky alone, as the skybox pass draws it, from the model's initial pose
        data = mujoco.MjData(m)
        mujoco.mj_forward(m, data)
        opt = mujoco.MjvOption()
        opt.geomgroup[:] = opt.sitegroup[:] = 0
        mujoco.mjv_updateScene(m, data, opt, None, self._mjcam, mujoco.mjtCatBit.mjCAT_ALL,
                               self._scn)
        mujoco.mjr_render(self._rect, self._scn, self._ctx)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._ctx)
        colour = self._rgb.reshape(-1, 3)
        if not np.all(colour == colour[0]):
            return None
        try:
            return _glview.make_sky_list(gl, colour[0])
        except Exception:  # no display lists (a core profile): keep the skybox pass
            return None


    # --- frames ----------------------------------------------------------------------------
    def render_rgb(self, data: mujoco.MjData) -> np.ndarray:
        """(height, width, 3) uint8 RGB frame of the current state."""
        self._draw(data)
        return self._rgb[::-1].copy()  # OpenGL's rows run bottom-up

    def _draw(self, data: mujoco.MjData) -> None:
        """Render the current state into ``self._rgb`` (rows bottom-up)."""
        self._gl.make_current()
        moving = self._moving_in_view(data) if self.cull else True
        self._opt.geomgroup[_glview.CULL_GROUP] = moving
        self._opt.sitegroup[_glview.CULL_GROUP] = moving
        mujoco.mjv_updateScene(self._vis, data, self._opt, None, self._mjcam,
                               mujoco.mjtCatBit.mjCAT_ALL, self._scn)
        paint = self._sky_list is not None and self._can_paint_sky(data)
        self._scn.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0 if paint else self._skybox
        mujoco.mjr_render(self._rect, self._scn, self._ctx)
        if paint:
            self._gl_module.glCallList(self._sky_list)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._ctx)

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """(height, width) float32 grayscale frame in [0, 1]."""
        self._draw(data)
        return _glview.luma(self._rgb, _LUMA_DN)

    def close(self) -> None:
        """Free the OpenGL context."""
        if self._ctx is not None:
            self._gl.make_current()
            self._ctx.free()
            self._ctx = None
        if self._gl is not None:
            self._gl.free()
            self._gl = None


def _pyopengl():
    """PyOpenGL's ``GL`` module (MuJoCo's EGL and OSMesa backends use it), or None."""
    try:
        from OpenGL import GL
    except Exception:  # no PyOpenGL, or no platform for it: the skybox pass is kept
        return None
    return GL


class RayCastRenderer:
    """A renderer without OpenGL: ``mujoco.mj_multiRay`` through each pixel's centre.

    Shading per hit, following MuJoCo's fixed lighting: ``colour · (ambient + Σ diffuse ·
    max(0, n·l))`` with ``ambient`` the headlight's plus every light's ambient, ``diffuse``
    and ``l`` of each directional light (a point or spot light is treated as directional from
    its position toward the hit, without cut-off or attenuation); ``colour`` the material's
    (or geom's) RGB times the texel of a 2-D texture on a plane (nearest texel, no
    mipmapping); no specular, no shadows. A ray that hits nothing shows the skybox's first
    colour (or black). Exact for the scenes of :mod:`recorders.scenes`, except that far floor
    texture is aliased where OpenGL blurs it by mipmapping.

    Parameters
    ----------
    model : mujoco.MjModel
    width, height : int
        Frame size, px.
    camera : str
        Camera name.
    exclude_body : str or None
        Body whose geoms the rays ignore (default the head, which carries the camera).
    texture_filter : {"box", "nearest"}
        ``box``: each pixel averages the texture over its footprint (no aliasing of the
        far floor, close to OpenGL's mipmapping; about twice the cost); ``nearest``: the
        texel at the pixel's centre (aliases: far tiles flicker as the camera moves, which a
        DVS turns into noise events).
    """

    kind = "raycast"

    def __init__(self, model: mujoco.MjModel, width: int = 128, height: int = 128,
                 camera: str = CAMERA_NAME, exclude_body: str | None = "head",
                 texture_filter: str = "box"):
        if texture_filter not in ("box", "nearest"):
            raise EventkitError(f"ray caster: texture_filter={texture_filter!r}: expected "
                                "'box' or 'nearest'")
        self.model, self.width, self.height, self.camera = model, width, height, camera
        self.texture_filter = texture_filter
        self._cam = _camera_id(model, camera)
        self._exclude = -1
        if exclude_body is not None:
            self._exclude = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, exclude_body)
        fovy = math.radians(float(model.cam_fovy[self._cam]))
        f = (height / 2) / math.tan(fovy / 2)
        u = (np.arange(width) + 0.5 - width / 2) / f
        v = (np.arange(height) + 0.5 - height / 2) / f
        uu, vv = np.meshgrid(u, v)
        # camera frame of MuJoCo: x right, y up, looking along −z
        d = np.stack([uu, -vv, -np.ones_like(uu)], axis=-1).reshape(-1, 3)
        self._dirs_cam = d / np.linalg.norm(d, axis=1, keepdims=True)
        uc = (np.arange(width + 1) - width / 2) / f  # pixel corners, for texture footprints
        vc = (np.arange(height + 1) - height / 2) / f
        uu, vv = np.meshgrid(uc, vc)
        self._corners_cam = np.stack([uu, -vv, -np.ones_like(uu)], axis=-1)
        n = width * height
        self._geomid = np.zeros(n, np.int32)
        self._dist = np.zeros(n, np.float64)
        self._normal = np.zeros(3 * n, np.float64)
        self._colour = self._geom_colours()
        self._textures = self._plane_textures()
        self._sky = self._sky_colour()
        ambient = np.array(model.vis.headlight.ambient, np.float64)
        if model.nlight:
            ambient = ambient + model.light_ambient.sum(axis=0)
        self._ambient = ambient
        self._cutoff = 1e3

    def _geom_colours(self) -> np.ndarray:
        m = self.model
        rgb = m.geom_rgba[:, :3].astype(np.float64).copy()
        has = m.geom_matid >= 0
        rgb[has] = m.mat_rgba[m.geom_matid[has], :3]
        return rgb

    def _material_texture(self, matid: int) -> int:
        texid = np.asarray(self.model.mat_texid[matid]).ravel()
        rgb_role = int(mujoco.mjtTextureRole.mjTEXROLE_RGB)
        t = int(texid[rgb_role]) if texid.size > rgb_role else int(texid[0])
        return t

    def _plane_textures(self) -> dict[int, tuple[np.ndarray, np.ndarray, bool]]:
        m, out = self.model, {}
        for g in range(m.ngeom):
            if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE or m.geom_matid[g] < 0:
                continue
            mat = int(m.geom_matid[g])
            t = self._material_texture(mat)
            if t < 0 or m.tex_type[t] != mujoco.mjtTexture.mjTEXTURE_2D:
                continue
            h, w, c = int(m.tex_height[t]), int(m.tex_width[t]), int(m.tex_nchannel[t])
            adr = int(m.tex_adr[t])
            img = m.tex_data[adr:adr + h * w * c].reshape(h, w, c)[:, :, :3] / 255.0
            out[g] = (_summed_area(img.astype(np.float64)),
                      np.array(m.mat_texrepeat[mat], np.float64), bool(m.mat_texuniform[mat]))
        return out

    def _sky_colour(self) -> np.ndarray:
        m = self.model
        for t in range(m.ntex):
            if m.tex_type[t] == mujoco.mjtTexture.mjTEXTURE_SKYBOX:
                adr, c = int(m.tex_adr[t]), int(m.tex_nchannel[t])
                return m.tex_data[adr:adr + 3].astype(np.float64) / 255.0 if c >= 3 else \
                    np.full(3, m.tex_data[adr] / 255.0)
        return np.zeros(3)

    def render_rgb(self, data: mujoco.MjData) -> np.ndarray:
        """(height, width, 3) float64 linear RGB in [0, 1] of the current state."""
        m = self.model
        pos = data.cam_xpos[self._cam].copy()
        rot = data.cam_xmat[self._cam].reshape(3, 3)
        dirs = self._dirs_cam @ rot.T
        n = dirs.shape[0]
        mujoco.mj_multiRay(m, data, pos, dirs.ravel(), None, 1, self._exclude, self._geomid,
                           self._dist, self._normal, n, self._cutoff)
        gid, dist = self._geomid, self._dist
        normal = self._normal.reshape(n, 3)
        hit = gid >= 0
        out = np.empty((n, 3))
        out[~hit] = self._sky
        g = gid[hit]
        colour = self._colour[g].copy()
        pts = pos + dirs[hit] * dist[hit, None]
        if self._textures:
            corners = self._corners_cam @ rot.T  # (H+1, W+1, 3) pixel-corner rays
            pix = np.flatnonzero(hit)
        for geom, (sat, rep, uniform) in self._textures.items():
            sel = g == geom
            if not np.any(sel):
                continue
            colour[sel] *= self._texture_box(data, geom, sat, rep, uniform, pos, corners,
                                             pix[sel])
        shade = np.broadcast_to(self._ambient, colour.shape).copy()
        nrm = normal[hit]
        for li in range(m.nlight):
            if not m.light_active[li]:
                continue
            if m.light_type[li] == mujoco.mjtLightType.mjLIGHT_DIRECTIONAL:
                ldir = -np.asarray(data.light_xdir[li], np.float64)
                ldir = np.broadcast_to(ldir / np.linalg.norm(ldir), nrm.shape)
            else:
                ldir = data.light_xpos[li] - pts
                ldir = ldir / np.linalg.norm(ldir, axis=1, keepdims=True)
            lam = np.clip(np.einsum("ij,ij->i", nrm, ldir), 0.0, None)
            shade += lam[:, None] * m.light_diffuse[li]
        out[hit] = np.clip(colour * shade, 0.0, 1.0)
        return out.reshape(self.height, self.width, 3)

    def _texture_box(self, data, geom, sat, rep, uniform, pos, corners, pix) -> np.ndarray:
        """Mean texture colour over each pixel's footprint on a plane, (len(pix), 3).

        The footprint is the bounding box, in texture coordinates, of the four pixel-corner
        rays' intersections with the plane (a box filter, where OpenGL uses mipmaps); a corner
        ray that misses the plane (above the horizon) makes the footprint a whole period.
        """
        m = self.model
        gx = data.geom_xpos[geom]
        gm = data.geom_xmat[geom].reshape(3, 3)
        nrm = gm[:, 2]
        denom = corners @ nrm
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = ((gx - pos) @ nrm) / denom
        ok = np.isfinite(lam) & (lam > 0)
        local = (pos + corners * np.where(ok, lam, 0.0)[..., None] - gx) @ gm
        if uniform:  # MuJoCo: one texture per 2/texrepeat m (measured against OpenGL)
            s, t = local[..., 0] * rep[0] / 2, local[..., 1] * rep[1] / 2
        else:
            size = m.geom_size[geom]
            s = (local[..., 0] / (2 * size[0]) + 0.5) * rep[0]
            t = (local[..., 1] / (2 * size[1]) + 0.5) * rep[1]
        i, j = np.divmod(pix, self.width)
        quad = [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)]
        ss = np.stack([s[a, b] for a, b in quad])
        tt = np.stack([t[a, b] for a, b in quad])
        missed = ~np.stack([ok[a, b] for a, b in quad]).all(axis=0)
        s1, s2 = ss.min(axis=0), ss.max(axis=0)
        t1, t2 = tt.min(axis=0), tt.max(axis=0)
        s2 = np.where(missed, s1 + 1.0, s2)
        t2 = np.where(missed, t1 + 1.0, t2)
        h, w = sat.h, sat.w
        if self.texture_filter == "nearest":
            sc, tc = ss.mean(axis=0), tt.mean(axis=0)  # ≈ the pixel centre's coordinates
            col = (np.floor((sc - np.floor(sc)) * w).astype(np.int64) % w) // sat.k
            row = (np.floor((np.ceil(tc) - tc) * h).astype(np.int64) % h) // sat.k
            return sat.image[row, col]
        # texel coordinates: x = s·w across, y = −t·h down (image rows run down)
        x1, x2 = s1 * w, np.maximum(s2 * w, s1 * w + 1e-3)
        y1, y2 = -t2 * h, np.maximum(-t1 * h, -t2 * h + 1e-3)
        n = len(pix)
        g = _periodic_integral(sat, np.concatenate([x2, x1, x2, x1]),
                               np.concatenate([y2, y2, y1, y1]))
        total = g[:n] - g[n:2 * n] - g[2 * n:3 * n] + g[3 * n:]
        return total / ((x2 - x1) * (y2 - y1))[:, None]

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """(height, width) float32 grayscale frame in [0, 1]."""
        return (self.render_rgb(data) @ _LUMA).astype(np.float32)

    def close(self) -> None:
        """Nothing to free."""


def _summed_area(img: np.ndarray) -> np.ndarray:
    """(h+1, w+1, c) summed-area table: ``sat[y, x] = img[:y, :x].sum((0, 1))``, in texels.

    A texture made of constant k × k blocks (the builtin checker: 256 × 256) is first reduced
    to one texel per block, which is exact and makes every lookup cheap; the table is then
    scaled back to the original texel units.
    """
    h, w, c = img.shape
    k = 1
    while h % (2 * k) == 0 and w % (2 * k) == 0:
        b = img.reshape(h // (2 * k), 2 * k, w // (2 * k), 2 * k, c)
        if not np.all(b == b[:, :1, :, :1]):
            break
        k *= 2
    small = img[::k, ::k]
    if np.all(small == small[:, :, :1]):  # grey: one channel, broadcast on use
        small, c = small[:, :, :1], 1
    sat = np.zeros((h // k + 1, w // k + 1, c))
    sat[1:, 1:] = small.cumsum(axis=0).cumsum(axis=1) * (k * k)
    return _Sat(sat, k, small)


class _Sat:
    """A summed-area table over blocks of ``k × k`` texels."""

    def __init__(self, table: np.ndarray, k: int, image: np.ndarray):
        self.table, self.k, self.image = table, k, image
        self.h, self.w = (table.shape[0] - 1) * k, (table.shape[1] - 1) * k
        self.flat = table.reshape(-1, table.shape[2])
        self.row_stride = table.shape[1]

    def at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Table at real texel coordinates 0 ≤ x ≤ w, 0 ≤ y ≤ h, (n, c) (bilinear: exact
        for a block-wise constant image, whose integral is bilinear within each block)."""
        hb, wb = self.table.shape[0] - 1, self.table.shape[1] - 1
        xb, yb = x / self.k, y / self.k
        x0 = np.clip(np.floor(xb).astype(np.int64), 0, wb - 1)
        y0 = np.clip(np.floor(yb).astype(np.int64), 0, hb - 1)
        fx, fy = (xb - x0)[:, None], (yb - y0)[:, None]
        i00 = y0 * self.row_stride + x0
        f = self.flat
        return ((1 - fy) * ((1 - fx) * f[i00] + fx * f[i00 + 1])
                + fy * ((1 - fx) * f[i00 + self.row_stride] + fx * f[i00 + self.row_stride + 1]))


def _periodic_integral(sat: _Sat, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Integral of the periodically repeated image over ``[0, x] × [0, y]`` (any real x, y)."""
    h, w = sat.h, sat.w
    nx, rx = np.divmod(x, w)
    ny, ry = np.divmod(y, h)
    total = sat.table[-1, -1]
    return (nx[:, None] * ny[:, None] * total
            + nx[:, None] * sat.at(np.full_like(ry, float(w)), ry)
            + ny[:, None] * sat.at(rx, np.full_like(rx, float(h)))
            + sat.at(rx, ry))


def _first_line(e: BaseException) -> str:
    text = str(e).strip()
    return f"{type(e).__name__}: {text.splitlines()[0]}" if text else type(e).__name__


def _gl_message(detail: str) -> str:
    detail = " ".join(detail.split())  # one line
    return (f"renderer: OpenGL is not available ({detail}); install the Debian packages "
            "libegl1 and libgl1-mesa-dri (apt-get install libegl1 libgl1-mesa-dri) or use "
            "make_renderer(kind='raycast')")


def make_renderer(model: mujoco.MjModel, kind: str = "auto", *, width: int = 128,
                  height: int = 128, camera: str = CAMERA_NAME) -> Renderer | RayCastRenderer:
    """A renderer for the DVS camera.

    Parameters
    ----------
    model : mujoco.MjModel
    kind : {"auto", "egl", "raycast"}
        ``egl``: MuJoCo's OpenGL renderer (whatever ``MUJOCO_GL`` selects; EGL by default);
        ``raycast``: :class:`RayCastRenderer`; ``auto``: OpenGL, falling back to ray casting
        with a :class:`RuntimeWarning` when OpenGL cannot be initialised.
    width, height : int
        Frame size, px.
    camera : str
        Camera name.

    Raises
    ------
    RendererUnavailableError
        ``kind="egl"`` and OpenGL failed, or ``auto`` and both failed; the one-line message
        names the Debian packages ``libegl1`` and ``libgl1-mesa-dri``.
    """
    if kind not in RENDERER_KINDS:
        raise EventkitError(f"renderer kind {kind!r}: expected one of "
                            f"{', '.join(RENDERER_KINDS)}")
    if kind == "raycast":
        return RayCastRenderer(model, width, height, camera)
    try:
        return Renderer(model, width, height, camera)
    except RendererUnavailableError as e:
        if kind == "egl":
            raise
        gl_error = e
    warnings.warn(f"{gl_error}; falling back to the ray-cast renderer", RuntimeWarning,
                  stacklevel=2)
    try:
        return RayCastRenderer(model, width, height, camera)
    except Exception as e2:
        raise RendererUnavailableError(f"{gl_error}; the ray-cast fallback failed too "
                                       f"({e2})") from e2
