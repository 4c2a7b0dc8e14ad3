"""The snake model (inspectable without simulating) and its gait against the paper's numbers.

Measured with the defaults (docs/simulator.md, 60 s runs): 0.0394 m/s, head swing 0.105 m at
0.320 Hz, head yaw ±21° (none), ±12° (kinematic), ±1.4° (gyro), turns at 2.7–2.8 °/s. The
tests use shorter runs and tolerances around those values.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from eventkit.errors import ConfigError  # noqa: E402
from eventkit.perception.headmotion import analyse_head_motion  # noqa: E402
from eventkit.scene.generate import make_scene  # noqa: E402
from recorders.physics import Physics, SimConfig, SnakeSim  # noqa: E402
from recorders.snake import (  # noqa: E402
    CAMERA_NAME,
    JOINT_NAMES,
    SnakeConfig,
    build_model,
    snake_mjcf,
)

P = 1 / 0.32  # gait period, s


# --- the model, without simulating ---------------------------------------------------------


def test_mjcf_text_is_inspectable():
    root = ET.fromstring(snake_mjcf(SnakeConfig(), make_scene("paper-case2")))
    assert root.find("option").get("integrator") == "implicitfast"
    assert float(root.find("option").get("timestep")) == 0.002
    q = root.find("visual/quality")
    assert q.get("shadowsize") == "0" and q.get("offsamples") == "0"
    assert len(root.findall("actuator/position")) == 15
    cams = root.findall("worldbody//camera")
    assert [c.get("name") for c in cams] == [CAMERA_NAME] and float(cams[0].get("fovy")) == 65
    joints = root.findall("worldbody//joint")
    assert [j.get("name") for j in joints] == list(JOINT_NAMES)
    axes = [j.get("axis") for j in joints]
    assert axes == ["0 0 1", "1 0 0"] * 7 + ["0 0 1"]  # lateral, dorsal, ..., lateral
    pole = root.find(".//geom[@name='pole']")
    assert pole.get("type") == "cylinder"


def test_model_parameters():
    m = build_model()
    assert m.nu == 15 and m.nbody == 17  # world, head, 15 modules
    assert m.opt.timestep == 0.002
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    hinge = m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE
    assert hinge.sum() == 15
    np.testing.assert_allclose(np.degrees(m.jnt_range[hinge]), [[-90, 90]] * 15)
    assert np.all(m.jnt_limited[hinge])
    np.testing.assert_allclose(m.actuator_gainprm[:, 0], 10.0)
    np.testing.assert_allclose(m.actuator_forcerange, [[-3, 3]] * 15)
    np.testing.assert_allclose(m.dof_damping[6:], 0.2)
    np.testing.assert_allclose(m.dof_armature[6:], 0.01)
    np.testing.assert_allclose(m.body_mass[1:], 0.15)
    snake_geoms = m.geom_bodyid > 0
    np.testing.assert_allclose(m.geom_size[snake_geoms, 0], 0.025)
    np.testing.assert_allclose(m.geom_friction[:, 0], 0.6)
    cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME)
    assert m.cam_fovy[cam] == pytest.approx(65.0)
    assert m.vis.quality.shadowsize == 0 and m.vis.quality.offsamples == 0


def test_start_pose_is_the_papers():
    ph = Physics(build_model(SnakeConfig(), make_scene("paper-case1")))
    np.testing.assert_allclose(ph.camera_pos, [-0.021, -0.920, 0.046], atol=1e-12)
    np.testing.assert_allclose(ph.camera_forward, [0, 1, 0], atol=1e-12)
    rot = ph.camera_rotation
    np.testing.assert_allclose(rot[:, 0], [1, 0, 0], atol=1e-12)  # image right = +x
    np.testing.assert_allclose(rot[:, 1], [0, 0, -1], atol=1e-12)  # image down = −z
    assert ph.head_yaw == pytest.approx(0.0, abs=1e-12)
    body = ph.body_pos
    assert body.shape == (16, 3)
    np.testing.assert_allclose(np.diff(body[:, 1]), -0.08)  # straight, 8 cm pitch
    np.testing.assert_allclose(body[:, 2], 0.025)  # resting on the floor
    assert ph.joint_pos.shape == (15,) and not ph.joint_pos.any()


def test_derived_values_are_copies():
    ph = Physics(build_model())
    for name in ("camera_pos", "camera_quat", "joint_pos", "body_pos", "com", "joint_target"):
        v = getattr(ph, name)
        v[...] = 99.0
        assert not np.any(getattr(ph, name) == 99.0), name
    with pytest.raises(AttributeError):
        ph.camera_pos = np.zeros(3)


def test_bad_configs():
    with pytest.raises(ConfigError):
        SnakeConfig(radius=0.05)  # does not fit the 8 cm pitch
    with pytest.raises(ConfigError):
        SimConfig(control_dt=0.003)  # not a multiple of 2 ms
    with pytest.raises(ConfigError):
        SimConfig(head_stabilisation="magic")
    assert SimConfig(control_dt=0.01).n_substeps == 5


# --- the gait -------------------------------------------------------------------------------


def straight_run(stab: str, duration: float):
    sim = SnakeSim(None, SimConfig(head_stabilisation=stab))
    return sim.run(duration, 0, every=5)


def path_axes(tr, settle: float):
    t = tr["t_us"] * 1e-6
    m = t >= settle
    com = tr["com"][m]
    v = np.array([np.polyfit(t[m], com[:, i], 1)[0] for i in (0, 1)])
    u = v / np.linalg.norm(v)
    return m, v, u, np.array([u[1], -u[0]])


@pytest.fixture(scope="module")
def crawl():
    return straight_run("none", 40.0)


def test_straight_crawl_speed_and_heading(crawl):
    m, v, u, _ = path_axes(crawl, settle=10.0)
    speed = float(np.linalg.norm(v))
    assert 0.035 < speed < 0.045, speed  # paper 0.04 m/s; measured 0.0394
    heading = math.degrees(math.atan2(-u[0], u[1]))
    assert abs(heading) < 5.0, heading  # goes along +y (start phase calibrated)


def test_head_swing_amplitude_and_frequency(crawl):
    m, _, _, right = path_axes(crawl, settle=10.0)
    lateral = (crawl["camera_pos"][m, :2] - crawl["com"][m][0, :2]) @ right
    hm = analyse_head_motion(crawl["t_us"][m], lateral)
    assert 0.30 < hm.frequency_hz < 0.34, hm.frequency_hz  # paper 0.319 Hz
    assert 0.09 < hm.amplitude_m < 0.13, hm.amplitude_m  # paper 0.112 m; measured 0.105


def test_head_yaw_without_stabilisation(crawl):
    m, *_ = path_axes(crawl, settle=10.0)
    yaw = np.unwrap(crawl["head_yaw"][m])
    half_ptp = math.degrees(np.ptp(yaw - yaw.mean())) / 2
    assert 17 < half_ptp < 25, half_ptp  # the prototype (docs/design.md): ±20.8°


@pytest.mark.parametrize("command", [1, -1])
def test_turn_rate_and_direction(command):
    sim = SnakeSim(None, SimConfig())
    sim.run(6.0, 0, every=50)
    tr = sim.run(6 * P + 5.0, command, every=5)
    t = tr["t_us"] * 1e-6
    heads, times = [], []
    t0 = t[0] + 5.0  # the offset has settled (critically damped, 1.6 s to 90 %)
    while t0 + P <= t[-1] + 1e-9:
        k = (t >= t0) & (t < t0 + P)
        d = tr["com"][k][-1] - tr["com"][k][0]
        heads.append(math.atan2(-d[0], d[1]))
        times.append(t0)
        t0 += P
    rate = math.degrees(np.polyfit(times, np.unwrap(heads), 1)[0])
    # +1 = right = clockwise from above = heading decreasing (toward +x from +y)
    assert -command * rate > 0
    assert 2.0 < abs(rate) < 4.0, rate  # the prototype: 2–4 °/s; measured 2.7–2.8


def test_head_stabilisation_reduces_head_yaw():
    amps = {}
    for stab in ("none", "kinematic", "gyro"):
        tr = straight_run(stab, 25.0)
        m = tr["t_us"] * 1e-6 >= 10.0
        yaw = np.unwrap(tr["head_yaw"][m])
        t = tr["t_us"][m] * 1e-6
        yaw = yaw - np.polyval(np.polyfit(t, yaw, 1), t)
        amps[stab] = math.degrees(np.ptp(yaw)) / 2
    assert amps["none"] > 17  # ±20.8° in the prototype (docs/design.md)
    assert 8 < amps["kinematic"] < 17  # ±14.6° in the prototype
    assert amps["gyro"] < 3  # ±1.8° in the prototype


def test_gyro_stabilised_robot_still_turns():
    sim = SnakeSim(None, SimConfig(head_stabilisation="gyro"))
    sim.run(6.0, 0, every=50)
    h0 = float(np.mean(sim.physics.body_yaw))
    sim.run(4 * P, -1, every=50)
    turned = math.degrees(float(np.mean(sim.physics.body_yaw)) - h0)
    assert 15 < turned < 50, turned  # left = counter-clockwise, ≈ 2.4 °/s × 12.5 s


# --- determinism: randomness passed in (docs/design.md) ------------------------------------


def test_same_seed_same_trajectory_bit_for_bit():
    cfg = SimConfig(initial_joint_noise_deg=3.0)
    commands = np.random.default_rng(5).choice([-1, 0, 1], 1500)

    def trajectory(seed):
        sim = SnakeSim(make_scene("random", 11), cfg, rng=seed)
        return np.array([np.concatenate([sim.step(int(c)).camera_pos, sim.joint_pos])
                         for c in commands])

    a, b, c = trajectory(3), trajectory(3), trajectory(4)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    sim = SnakeSim(make_scene("random", 11), cfg, rng=3)
    first = [sim.step(int(x)).camera_pos for x in commands[:200]]
    sim.reset()
    again = [sim.step(int(x)).camera_pos for x in commands[:200]]
    assert np.array_equal(np.array(first), np.array(again))


def test_tick_and_clock():
    sim = SnakeSim(make_scene("paper-case2"), SimConfig(control_dt=0.01))
    tick = sim.step(1)
    assert tick.t_us == 10_000 and sim.physics.time == pytest.approx(0.01)
    assert tick.command == 1 and tick.joint_target.shape == (15,)
    assert tick.camera_quat.shape == (4,) and tick.camera_quat[0] >= 0
    gt = sim.ground_truth
    assert gt.visible and 2.4 < gt.depth < 2.5
