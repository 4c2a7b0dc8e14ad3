"""Scenes (the paper's two cases, seeded random ones) and the pole ground-truth helpers."""

from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from eventkit.camera import Camera  # noqa: E402
from eventkit.errors import ConfigError  # noqa: E402
from eventkit.scene.generate import make_scene  # noqa: E402
from eventkit.scene.groundtruth import (  # noqa: E402
    level_camera_quat,
    mat_to_quat,
    pole_columns,
    pole_depth,
    pole_distance,
    pole_ground_truth,
    quat_to_mat,
)
from eventkit.scene.model import Floor, Pole, Scene  # noqa: E402
from recorders.physics import Physics  # noqa: E402
from recorders.snake import SnakeConfig, build_model  # noqa: E402

F = Camera().focal_px  # 100.45 px
ORIGIN = (0.0, 0.0, 0.0)
FACING_Y = level_camera_quat(0.0)


def test_paper_scenes():
    c1, c2 = make_scene("paper-case1"), make_scene("paper-case2")
    assert (c1.pole.x, c1.pole.y) == (-0.574, 1.550)
    assert (c2.pole.x, c2.pole.y) == (0.574, 1.550)
    for s in (c1, c2):
        assert s.pole.centre[2] == 1.2 and s.pole.height == 2.4  # the paper's z = 1.200
        assert s.pole.radius == 0.05
        assert s.floor.kind == "tiles"  # the subtle default, not a checker
        lo, hi = s.floor.rgb1[0], s.floor.rgb2[0]
        assert abs(math.log(lo / hi)) < 0.2  # below the DVS contrast threshold


def test_floor_override_and_names():
    assert make_scene("paper-case2", floor="checker").floor == Floor.named("checker")
    assert make_scene("paper-case2", floor="plain").floor.kind == "plain"
    with pytest.raises(ConfigError):
        make_scene("case3")
    with pytest.raises(ConfigError):
        Floor(kind="marble")


def test_random_scenes_are_seeded_and_sane():
    a, b, c = make_scene("random", 1), make_scene("random", 1), make_scene("random", 2)
    assert a == b and a != c and a.seed == 1
    assert make_scene("random", np.random.default_rng(1)) == a.__class__(
        **{**a.__dict__, "seed": None})
    start = np.array([-0.021, -0.920])
    kinds = set()
    for seed in range(30):
        s = make_scene("random", seed)
        kinds.add(s.floor.kind)
        gt = pole_ground_truth((-0.021, -0.920, 0.046), FACING_Y, s.pole)
        assert gt.visible, seed  # the target is in view at the start
        pole = np.array([s.pole.x, s.pole.y])
        for d in s.distractors:
            p = np.array([d.x, d.y])
            t = np.clip(np.dot(p - start, pole - start) / np.dot(pole - start, pole - start),
                        0, 1)
            assert np.linalg.norm(p - (start + t * (pole - start))) > 0.5
        assert Scene.from_json(s.to_json()) == s
    assert kinds == {"plain", "tiles", "checker"}


def test_random_scenes_build():
    for seed in range(5):
        s = make_scene("random", seed)
        m = build_model(SnakeConfig(), s)
        assert m.ngeom >= 7 + len(s.distractors)


# --- ground truth by hand -------------------------------------------------------------------


def test_level_camera_quaternion_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q = q if q[0] >= 0 else -q
        np.testing.assert_allclose(mat_to_quat(quat_to_mat(q)), q, atol=1e-12)
    m = quat_to_mat(level_camera_quat(-math.pi / 2))  # facing +x
    np.testing.assert_allclose(m[:, 2], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(m[:, 0], [0, -1, 0], atol=1e-12)  # its right is −y


CX = 63.5  # the optical axis in pixel-index coordinates (pixel centres at integers)


def test_pole_straight_ahead():
    pole = Pole(x=0.0, y=2.0)
    gt = pole_ground_truth(ORIGIN, FACING_Y, pole)
    assert gt.depth == pytest.approx(2.0) and gt.distance == pytest.approx(2.0)
    assert gt.offset_px == pytest.approx(CX, abs=1e-9)
    half = F * math.tan(math.asin(0.05 / 2.0))  # tangent rays
    assert gt.left_px == pytest.approx(CX - half) and gt.right_px == pytest.approx(CX + half)
    assert gt.width_px == pytest.approx(F * 2 * 0.05 / 2.0, rel=1e-3)  # ≈ f·2r/d = 5.02 px


def test_pole_off_axis_by_hand():
    """Camera at the origin facing +y, pole at (0.5, 2.0), r = 0.05 m."""
    pole = Pole(x=0.5, y=2.0)
    # the axis's row: row 64 would look 0.5 px down and meet the pole below its foot (z = 0)
    gt = pole_ground_truth(ORIGIN, FACING_Y, pole, row=CX)
    assert gt.depth == pytest.approx(2.0)
    assert gt.distance == pytest.approx(math.hypot(0.5, 2.0))
    alpha = math.atan2(0.5, 2.0)
    beta = math.asin(0.05 / math.hypot(0.5, 2.0))
    left, right = CX + F * math.tan(alpha - beta), CX + F * math.tan(alpha + beta)
    assert gt.left_px == pytest.approx(left) and gt.right_px == pytest.approx(right)
    # the centre is near CX + f·x/d = 88.61, the width near f·2r/d = 5.02 (the exact width
    # is larger off axis by about 1/cos²α · cos α ≈ 3 %)
    assert gt.offset_px == pytest.approx(CX + F * 0.5 / 2.0, abs=0.05)
    assert gt.width_px == pytest.approx(F * 2 * 0.05 / 2.0, rel=0.04)
    assert gt.visible
    assert pole_depth(ORIGIN, FACING_Y, pole, row=CX) == gt.depth
    assert pole_distance(ORIGIN, pole) == gt.distance


def test_pole_left_of_a_camera_facing_x():
    q = level_camera_quat(-math.pi / 2)  # facing +x; +y is to its left
    gt = pole_ground_truth((1.0, 0.0, 0.1), q, Pole(x=3.0, y=0.5))
    assert gt.depth == pytest.approx(2.0)
    assert gt.offset_px == pytest.approx(CX - F * 0.5 / 2.0, abs=0.05)


def test_pole_behind_or_outside():
    gt = pole_ground_truth(ORIGIN, FACING_Y, Pole(x=0.0, y=-2.0))
    assert not gt.visible and math.isnan(gt.width_px)
    gt = pole_ground_truth(ORIGIN, FACING_Y, Pole(x=3.0, y=1.0))  # 71° right: out of view
    assert not gt.visible
    assert math.isnan(pole_columns(ORIGIN, FACING_Y, Pole(x=0.01, y=0.0))[0])  # inside it


def test_pitched_camera_uses_the_row_plane():
    """A camera pitched down by 10°: row CX looks down 10°, the axis is met lower."""
    p = math.radians(10)
    fwd = np.array([0, math.cos(p), -math.sin(p)])
    down = np.array([0, -math.sin(p), -math.cos(p)])
    q = mat_to_quat(np.stack([[1.0, 0, 0], down, fwd], axis=1))
    cam = (0.0, 0.0, 1.0)
    d = pole_depth(cam, q, Pole(x=0.0, y=2.0), row=CX)
    # the axis point on the optical axis: (0, 2, 1 − 2·tan 10°); depth = 2 / cos 10°
    assert d == pytest.approx(2.0 / math.cos(p))
    # the row through the horizon (row CX − f·tan 10°) meets the axis at the camera's height
    d_h = pole_depth(cam, q, Pole(x=0.0, y=2.0), row=CX - F * math.tan(p))
    assert d_h == pytest.approx(2.0 * math.cos(p))


def test_ground_truth_from_the_simulated_camera():
    ph = Physics(build_model(SnakeConfig(), make_scene("paper-case2")))
    gt = pole_ground_truth(ph.camera_pos, ph.camera_quat, make_scene("paper-case2").pole)
    assert gt.depth == pytest.approx(1.550 + 0.920)
    assert gt.distance == pytest.approx(math.hypot(0.574 + 0.021, 2.47))
    assert gt.offset_px == pytest.approx(CX + F * 0.595 / 2.47, abs=0.05)  # 87.7: right
    assert 4.0 < gt.width_px < 4.3  # the prototype (docs/design.md): ≈ 4 px at 2.5 m
    gt1 = pole_ground_truth(ph.camera_pos, ph.camera_quat, make_scene("paper-case1").pole)
    assert gt1.offset_px == pytest.approx(CX - F * 0.553 / 2.47, abs=0.05)  # left
