"""Rendering from the DVS camera: OpenGL (EGL) and the ray caster agree, the pole is where the
ground truth says, and ``make_renderer`` falls back or fails with a useful message."""

from __future__ import annotations

import os
import warnings

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from eventkit.errors import EventkitError  # noqa: E402
from eventkit.scene.generate import make_scene  # noqa: E402
from recorders import render as render_mod  # noqa: E402
from recorders.physics import SnakeSim  # noqa: E402
from recorders.render import (  # noqa: E402
    RayCastRenderer,
    Renderer,
    RendererUnavailableError,
    make_renderer,
)

ROW = 40  # an image row above the horizon, where the pole stands against the far wall


@pytest.fixture(scope="module")
def case2():
    return SnakeSim(make_scene("paper-case2"))


@pytest.fixture(scope="module")
def egl(case2):
    try:
        r = Renderer(case2.model)
    except RendererUnavailableError as e:  # a machine without EGL: the ray caster still runs
        pytest.skip(str(e))
    yield r
    r.close()


def dark_run(row: np.ndarray, threshold: float = 0.25) -> tuple[int, int]:
    cols = np.flatnonzero(row < threshold)
    assert cols.size and np.all(np.diff(cols) == 1), cols  # one contiguous dark run
    return int(cols[0]), int(cols[-1]) + 1  # its edges, px from the left


def test_egl_frame_shows_the_pole_right_of_centre(case2, egl):
    frame = egl.render(case2.physics.data)
    assert frame.shape == (128, 128) and frame.dtype == np.float32
    assert 0.0 <= frame.min() and frame.max() <= 1.0
    left, right = dark_run(frame[ROW])
    gt = case2.ground_truth  # 85.6 … 89.8 px at the start
    assert (left + right) / 2 > 64 + 20  # right of centre
    assert abs((left + right) / 2 - gt.offset_px) < 1.0
    assert abs((right - left) - gt.width_px) <= 1.0
    background = np.median(frame[ROW])
    assert frame[ROW, left:right].max() < background / 2  # the pole is darker than the wall


def test_raycast_agrees_with_egl(case2, egl):
    ray = RayCastRenderer(case2.model)
    a, b = egl.render(case2.physics.data), ray.render(case2.physics.data)
    assert dark_run(a[ROW]) == dark_run(b[ROW])
    assert np.abs(a - b).mean() < 0.01
    assert np.median(np.abs(a - b)) < 0.005


def test_raycast_agrees_on_a_checker_floor_while_moving():
    sim = SnakeSim(make_scene("paper-case2", floor="checker"))
    for _ in range(1500):  # 3 s: the head has turned and rolled
        sim.step(0)
    ray = RayCastRenderer(sim.model)
    b = ray.render(sim.physics.data)
    gt = sim.ground_truth
    left, right = dark_run(b[ROW])
    assert abs((left + right) / 2 - gt.offset_px) < 1.0
    try:
        egl = Renderer(sim.model)
    except RendererUnavailableError as e:  # the ray caster's half was checked above
        pytest.skip(f"no EGL to compare the ray caster with: {e}")
    a = egl.render(sim.physics.data)
    egl.close()
    # the floor's tiles line up (box filter vs mipmaps: differences only at edges, far off)
    assert np.abs(a - b).mean() < 0.02
    assert (np.abs(a - b) > 0.2).mean() < 0.02


def test_raycast_is_deterministic_and_nearest_mode(case2):
    ray = RayCastRenderer(case2.model)
    assert np.array_equal(ray.render(case2.physics.data), ray.render(case2.physics.data))
    near = RayCastRenderer(case2.model, texture_filter="nearest").render(case2.physics.data)
    assert np.abs(near - ray.render(case2.physics.data)).mean() < 0.01
    with pytest.raises(EventkitError):
        RayCastRenderer(case2.model, texture_filter="cubic")


def test_make_renderer_kinds(case2, egl):
    assert isinstance(make_renderer(case2.model, "raycast"), RayCastRenderer)
    r = make_renderer(case2.model, "auto")
    assert isinstance(r, Renderer)
    r.close()
    with pytest.raises(EventkitError):
        make_renderer(case2.model, "vulkan")


def test_auto_falls_back_when_gl_fails(case2, monkeypatch):
    def broken(*args, **kwargs):
        raise mujoco.FatalError("gladLoadGL error")

    monkeypatch.setattr(render_mod.mujoco, "GLContext", broken)
    with pytest.warns(RuntimeWarning, match="ray-cast"):
        r = make_renderer(case2.model, "auto")
    assert isinstance(r, RayCastRenderer)
    with pytest.raises(RendererUnavailableError) as info:
        make_renderer(case2.model, "egl")
    msg = str(info.value)
    assert "libegl1" in msg and "libgl1-mesa-dri" in msg and "\n" not in msg
    assert isinstance(info.value, ValueError)  # catchable as a built-in


def test_auto_fails_with_the_packages_when_both_fail(case2, monkeypatch):
    def broken(*args, **kwargs):
        raise ImportError("libEGL.so.1: cannot open shared object file")

    def no_rays(*args, **kwargs):
        raise RuntimeError("no rays either")

    monkeypatch.setattr(render_mod.mujoco, "GLContext", broken)
    monkeypatch.setattr(render_mod, "RayCastRenderer", no_rays)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        with pytest.raises(RendererUnavailableError, match="libegl1 and libgl1-mesa-dri"):
            make_renderer(case2.model, "auto")


def test_broken_gl_backend_at_import_falls_back():
    """A GL backend whose libraries are missing makes ``import mujoco`` itself fail; the
    recorders survive it and ray cast (run in a fresh interpreter)."""
    import subprocess
    import sys

    code = (
        "import warnings; warnings.simplefilter('ignore')\n"
        "from recorders.physics import SnakeSim\n"
        "from eventkit.scene.generate import make_scene\n"
        "from recorders.render import make_renderer, RendererUnavailableError\n"
        "sim = SnakeSim(make_scene('paper-case2'))\n"
        "r = make_renderer(sim.model, 'auto')\n"
        "f = r.render(sim.physics.data)\n"
        "print(type(r).__name__, int(f[40].argmin()))\n"
        "try:\n"
        "    make_renderer(sim.model, 'egl'); print('egl ok')\n"
        "except RendererUnavailableError as e:\n"
        "    print(e)\n"
    )
    env = {**os.environ, "MUJOCO_GL": "osmesa"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    first, second = out.stdout.splitlines()[:2]
    kind, col = first.split()
    assert kind in ("RayCastRenderer", "Renderer")  # Renderer only where OSMesa exists
    assert 85 <= int(col) <= 90  # the pole, right of centre
    if kind == "RayCastRenderer":
        assert "libegl1" in second and "libgl1-mesa-dri" in second and "osmesa" in second


# --- the renderer draws only what the camera sees, and the frames stay MuJoCo's -------------

def _mujoco_frames(model, states, camera="dvs"):
    """Frames as ``mujoco.Renderer`` draws them, with the luma the recorder always used."""
    ref = mujoco.Renderer(model, 128, 128)
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    out = []
    for d in states:
        ref.update_scene(d, cam)
        out.append((ref.render() @ (render_mod._LUMA / 255.0)).astype(np.float32))
    ref.close()
    return out


def _crawl_states(sim, n_ticks=3000, every=60, command=0):
    import copy

    states = []
    for i in range(n_ticks):
        sim.step(command if i > n_ticks // 2 else 0)
        if i % every == 0:
            states.append(copy.copy(sim.physics.data))
    return states


@pytest.mark.parametrize("scene,kw", [("paper-case2", {}), ("paper-case1", {"floor": "checker"}),
                                      ("random", {"rng": 4}), ("clutter", {"rng": 7})])
def test_culled_frames_are_mujocos_bit_for_bit(scene, kw, egl):
    """Also with moving poles (clutter 7: a moving target and two moving look-alikes), which
    are drawn as the static geoms are, wherever they are."""
    sim = SnakeSim(make_scene(scene, **kw))
    states = _crawl_states(sim, command=1)
    try:
        r = Renderer(sim.model)
    except RendererUnavailableError as e:
        pytest.skip(str(e))
    assert r._sky_list is not None  # the scenes' flat sky is painted, not drawn
    for a, d in zip(_mujoco_frames(sim.model, states), states, strict=True):
        b = r.render(d)
        assert b.dtype == np.float32 and np.array_equal(a, b)
        assert not r._opt.geomgroup[1]  # the snake behind the head camera is not drawn
    rgb = r.render_rgb(states[-1])
    assert rgb.shape == (128, 128, 3) and rgb.dtype == np.uint8
    r.close()


_BALL_XML = """
<mujoco>
  <visual><quality shadowsize="0" offsamples="0"/></visual>
  <asset>
    <texture name="sky" type="skybox" builtin="{sky}" rgb1="0.6 0.7 0.8" rgb2="{rgb2}"
             width="8" height="8"/>
    <texture name="tiles" type="2d" builtin="checker" rgb1="0.4 0.4 0.4" rgb2="0.6 0.6 0.6"
             width="64" height="64"/>
    <material name="tiles" texture="tiles" texrepeat="4 4" texuniform="true"/>
  </asset>
  <worldbody>
    <light directional="true" dir="0 0.3 -1" diffuse="0.5 0.5 0.5"/>
    <geom type="plane" size="5 5 0.1" material="tiles"/>
    <camera name="dvs" pos="0 0 0.5" xyaxes="1 0 0 0 0 1" fovy="65"/>
    <body name="ball" pos="0 2 0.5">
      <freejoint/>
      <geom type="sphere" size="0.2" rgba="0.9 0.2 0.1 1"/>
      <site name="marker" size="0.05" rgba="0.1 0.9 0.1 1"/>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.mark.parametrize("sky", ["flat", "gradient"])
def test_a_moving_body_in_view_is_drawn_and_behind_is_not(sky, egl):
    """A free body in front of the camera is drawn (culling finds it in the frustum), and
    moved behind the camera it is culled; the frames are MuJoCo's either way, with a flat
    sky painted and a gradient one left to MuJoCo's skybox pass."""
    rgb2 = "0.6 0.7 0.8" if sky == "flat" else "0.2 0.3 0.4"
    model = mujoco.MjModel.from_xml_string(_BALL_XML.format(sky=sky, rgb2=rgb2))
    data = mujoco.MjData(model)
    r = Renderer(model)
    assert (r._sky_list is not None) == (sky == "flat")
    states, drawn = [], []
    for y in (2.0, 0.6, -0.3, -2.0):  # ahead, near, just behind, far behind
        data.qpos[:3] = (0.1, y, 0.5)
        mujoco.mj_forward(model, data)
        d = mujoco.MjData(model)
        mujoco.mj_copyData(d, model, data)
        states.append(d)
    for a, d in zip(_mujoco_frames(model, states), states, strict=True):
        assert np.array_equal(a, r.render(d))
        drawn.append(bool(r._opt.geomgroup[1]))
    assert drawn == [True, True, False, False]
    uncull = Renderer(model, cull=False)
    assert np.array_equal(uncull.render(states[0]), r.render(states[0]))
    uncull.close()
    r.close()


def test_spheres_in_view_kernel_matches_its_reference():
    from recorders import _glview

    rng = np.random.default_rng(0)
    for _ in range(200):
        pos = rng.normal(0, 2, (10, 3))
        ids = rng.choice(10, size=rng.integers(1, 6), replace=False)
        radius = rng.uniform(0.01, 0.5, len(ids))
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        args = (pos, ids, radius, rng.normal(0, 1, 3), q.ravel(), 0.01, 0.6, 0.6)
        assert _glview.spheres_in_view(*args) == _glview.spheres_in_view_reference(*args)


def test_luma_kernel_is_the_old_luma_for_every_colour():
    """The recorder's luma (a numba kernel) equals ``(rgb @ w).astype(float32)`` for each of
    the 2**24 colours (1024 frames of 16384 of them)."""
    from recorders import _glview

    weights = render_mod._LUMA / 255.0
    codes = np.arange(1 << 24, dtype=np.uint32)
    rgb = np.stack([(codes >> 16) & 255, (codes >> 8) & 255, codes & 255], axis=1)
    rgb = rgb.astype(np.uint8).reshape(-1, 128, 128, 3)
    for frame in rgb:
        assert np.array_equal(_glview.luma(frame, weights),
                              _glview.luma_reference(frame, weights))
