"""A moving target: the simulator moves it, the ground truth follows it, frames show it there."""

from __future__ import annotations

import json
import os
import warnings

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from eventkit.camera import Camera  # noqa: E402
from eventkit.scene.groundtruth import pole_ground_truth, quat_to_mat  # noqa: E402
from eventkit.scene.model import Pole, Scene  # noqa: E402

V = 0.01  # 1 cm/s to the right
MOVING = Scene(name="moving", pole=Pole(x=0.0, y=1.5, velocity_mps=(V, 0.0)))
STATIC = Scene(name="static", pole=Pole(x=0.0, y=1.5))


def test_pole_at():
    p = MOVING.pole
    assert p.at(0.0) == p and p.at(2.5).x == pytest.approx(0.025) and p.at(2.5).y == 1.5
    assert p.at(2.5).velocity_mps == p.velocity_mps
    assert p.at(1.0).at(1.5).x == pytest.approx(p.at(2.5).x, abs=1e-15)
    assert STATIC.pole.at(100.0) is STATIC.pole  # static poles: the very object
    assert MOVING.moving and not STATIC.moving


@pytest.fixture(scope="module")
def crawl():
    """10 s of crawling toward the moving pole: (t_s, camera_pos, camera_quat, truth,
    frame) every 2 s."""
    from recorders.physics import SnakeSim
    from recorders.render import make_renderer

    sim = SnakeSim(MOVING)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a ray-cast fallback is fine here
        renderer = make_renderer(sim.model, "auto")
    out = []
    for i in range(5001):
        if i % 1000 == 0:
            out.append((sim.t_us * 1e-6, sim.camera_pos, sim.camera_quat, sim.ground_truth,
                        renderer.render(sim.physics.data)))
        sim.step(0)
    renderer.close()
    return out


def test_ground_truth_follows_the_pole_by_hand(crawl):
    f, cx = Camera().focal_px, Camera().cx
    for t, pos, quat, gt, _ in crawl:
        x = V * t  # where the pole's axis is now
        assert gt.distance == pytest.approx(np.hypot(x - pos[0], 1.5 - pos[1]), abs=1e-12)
        # the axis at the camera's height, in the camera frame (columns: right, down, forward)
        right, _, fwd = quat_to_mat(quat).T
        rel = np.array([x, 1.5, pos[2]]) - pos
        assert gt.depth == pytest.approx(rel @ fwd, abs=0.01)  # row 64 vs the camera's height
        assert gt.offset_px == pytest.approx(cx + f * (rel @ right) / (rel @ fwd), abs=0.3)
    t, pos, quat, gt, _ = crawl[-1]
    static = pole_ground_truth(pos, quat, STATIC.pole)
    # at 10 s the pole is 10 cm right of where it started: ≈ f·0.1/d px at d ≈ 2 m
    assert gt.offset_px - static.offset_px == pytest.approx(f * 0.1 / gt.depth, rel=0.1)
    assert gt.distance != static.distance


ROW = 40  # above the horizon: the dark pole against the light far wall


def _dark_centre(frame) -> float:
    cols = np.flatnonzero(frame[ROW] < 0.2)  # the pole (0.15 grey); the unlit wall is 0.3
    assert cols.size and np.all(np.diff(cols) == 1), cols  # one dark run: the pole
    return (cols[0] + cols[-1]) / 2


def test_the_rendered_pole_is_where_the_ground_truth_says(crawl):
    for t, pos, quat, _, frame in crawl:
        gt = pole_ground_truth(pos, quat, MOVING.pole.at(t), row=ROW)
        assert _dark_centre(frame) == pytest.approx(gt.offset_px, abs=1.0), t
    t, pos, quat, _, frame = crawl[-1]
    static = pole_ground_truth(pos, quat, STATIC.pole, row=ROW)
    assert abs(_dark_centre(frame) - static.offset_px) > 3.0  # it did move


@pytest.mark.slow
def test_a_render_process_renders_moving_poles_where_they_are(tmp_path, monkeypatch):
    """The render process gets the mocap positions with each state: its file is the
    sequential loop's, bit for bit, also when the simulation steps back (a turn every
    0.15 s), with a target and a look-alike that move fast across the view."""
    from recorders.loop import ClosedLoop, RecordConfig, record

    perceive = ClosedLoop._perceive

    def turning(self, events, t_us):
        perceive(self, events, t_us)
        self.command = (t_us // 150_000) % 3 - 1

    monkeypatch.setattr(ClosedLoop, "_perceive", turning)
    scene = tmp_path / "fast.json"
    scene.write_text(json.dumps({
        "pole": {"x": -0.3, "y": 1.5, "velocity_mps": [0.2, 0.0]},
        "lookalikes": [{"x": 1.0, "y": 2.5, "velocity_mps": [-0.3, 0.1]}]}))
    config = RecordConfig(scene=str(scene), duration_s=1.5, seed=2)
    results = [record(config, tmp_path / f"w{w}.h5", progress=False, workers=w)
               for w in (1, 2)]
    assert results[1].timers["rollbacks"] >= 5
    import h5py

    with h5py.File(tmp_path / "w1.h5") as a, h5py.File(tmp_path / "w2.h5") as b:
        names = []
        a.visititems(lambda k, v: names.append(k) if isinstance(v, h5py.Dataset) else None)
        for k in names:
            assert np.array_equal(a[k][()], b[k][()], equal_nan=a[k].dtype.kind == "f"), k
        truth = a["ground_truth"]
        t, cam = truth["t"][()] * 1e-6, truth["camera_pos"][()]
        np.testing.assert_allclose(truth["pole_distance"][()],
                                   np.hypot(-0.3 + 0.2 * t - cam[:, 0], 1.5 - cam[:, 1]),
                                   rtol=0, atol=1e-12)


def test_figure_8_draws_the_pole_where_it_is_at_the_end(tmp_path):
    import h5py

    from pipelines.fig8_control import plot_control, read_control

    scene = Scene(name="m", pole=Pole(x=0.0, y=1.5, velocity_mps=(0.01, 0.0)),
                  lookalikes=(Pole(x=1.5, y=2.0), Pole(x=-2.0, y=1.0, velocity_mps=(0.0, 0.02))))
    with h5py.File(tmp_path / "r.h5", "w") as h5:
        h5["ground_truth/t"] = np.arange(0, 20_000_001, 1_000_000, dtype=np.int64)
        h5["ground_truth/camera_pos"] = np.zeros((21, 3))
        h5.create_group("scene").attrs["scene"] = scene.to_json()
    with h5py.File(tmp_path / "r.h5") as h5:
        track = read_control(h5)
    assert track.pole_start_xy == (0.0, 1.5) and track.pole_xy == pytest.approx((0.2, 1.5))
    (a0, b0, _), (a1, b1, _) = track.lookalikes
    assert a0 == b0 == (1.5, 2.0) and a1 == (-2.0, 1.0) and b1 == pytest.approx((-2.0, 1.4))
    plot_control(track)  # draws (the path, the look-alikes) without error


def test_the_snake_collides_with_a_moving_pole():
    """A pole sweeping across the snake's body at 0.5 m/s touches it (contacts with the
    pole's geom), as it would a distractor; kinematic, it stays on its line."""
    import mujoco

    from recorders.physics import SnakeSim

    scene = Scene(name="sweep", pole=Pole(x=-0.6, y=-1.5, radius=0.05,
                                          velocity_mps=(0.5, 0.0)))
    sim = SnakeSim(scene)
    geom = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_GEOM, "pole")
    touched = False
    for _ in range(1000):  # 2 s: the pole crosses x = 0 at 1.2 s
        sim.step(0)
        d = sim.physics.data
        touched |= any(geom in (c.geom1, c.geom2) for c in d.contact[:d.ncon])
    assert touched
    body = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, "pole")
    np.testing.assert_allclose(sim.physics.data.xpos[body][:2], (-0.6 + 0.5 * 2.0, -1.5))
