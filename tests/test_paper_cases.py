"""The paper's two scenes, recorded closed loop: the robot must reach the pole in both.

Measured on the 2-core VM (seed 0): case 1 reached at 61.5 s, case 2 at 60.1 s, both with
the pole about 2.5 m away at the start; each run takes about 40 s of wall time.
"""

from __future__ import annotations

import numpy as np
import pytest

from eventkit.io.recording import Recording


@pytest.fixture(params=["paper-case1", "paper-case2"])
def paper_run(request, paper_runs):
    path, result = paper_runs[request.param]
    return request.param, path, result


@pytest.mark.slow
def test_the_robot_reaches_the_pole(paper_run):
    scene, path, result = paper_run
    assert result.outcome == "reached", result.summary()
    assert result.summary().startswith("reached at t=")
    assert 40.0 < result.t_s < 90.0  # 2.2 m at about 0.04 m/s, plus turning
    with Recording(path) as rec:
        truth = rec.read_group("ground_truth")
        commands = rec.read_group("online/control")["command"]
    assert truth["pole_distance"][-1] <= 0.25
    # it steered toward the pole's side: case 1 (pole left) mostly left, case 2 mostly right
    side = -1 if scene == "paper-case1" else 1
    assert np.sum(commands == side) > np.sum(commands == -side)


@pytest.mark.slow
def test_gait_numbers_near_the_papers(paper_run):
    _, path, _ = paper_run
    with Recording(path) as rec:
        head = dict(rec.h5["online/headmotion"].attrs)
    # paper: 0.04 m/s, head swing 0.112 m at 0.319 Hz; measured 0.0395 m/s, 0.105 m, 0.320 Hz
    assert 0.035 < head["speed_m_s"] < 0.045
    assert 0.095 < head["amplitude_m"] < 0.125
    assert head["frequency_hz"] == pytest.approx(0.32, rel=0.02)
