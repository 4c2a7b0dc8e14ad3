"""``--stage lines``: the lines the pole detector works from, on any sensor size."""

from __future__ import annotations

import numpy as np
import pytest

from eventkit.camera import Camera
from eventkit.config import apply_overrides
from eventkit.perception.chain import Perception, default_configs
from eventkit.perception.snn import rho_count
from eventkit.synthetic import straight_edge

SIZES = [(128, 128), (240, 180), (346, 260), (640, 480)]


def _lines_of(events, width, height):
    configs = apply_overrides(default_configs(), ["perception.lines=true",
                                                 "perception.last_stage=pole"])
    chain = Perception(configs, camera=Camera(width=width, height=height))
    out = chain.process(events, until=int(events["t"][-1]) + 1)
    rest = chain.finish()
    return np.concatenate([out["lines"], rest["lines"]])


@pytest.mark.parametrize(("width", "height"), SIZES)
def test_lines_of_known_angle_and_distance_come_out_where_they_are(width, height):
    # an ON edge and an OFF edge of known (theta, rho); on the larger sensors far beyond
    # the paper's rho = 180
    n_rho = rho_count(width, height)
    known = [(80.0, round(0.55 * n_rho), 1), (100.0, round(0.45 * n_rho), 0)]
    edges = [straight_edge(th, r, n_events=3000, duration_us=200_000, polarity=p,
                           width=width, height=height, rng=i)
             for i, (th, r, p) in enumerate(known)]
    events = np.concatenate(edges)
    events = events[np.argsort(events["t"], kind="stable")]
    lines = _lines_of(events, width, height)
    assert lines.size and set(np.unique(lines["t"]) % 50_000) == {0}
    for theta, rho, p in known:
        mine = lines[(lines["polarity"] == (1 if p else -1)) & (lines["rank"] == 0)]
        assert len(mine) >= 3, (theta, rho)
        assert np.median(np.abs(mine["theta"] - theta)) <= 1.0
        assert np.median(np.abs(mine["rho"] - rho)) <= 1.0


def test_the_replay_writes_lines_for_stage_lines_and_all_only(short_recording, tmp_path):
    from eventkit.io.replayfile import ReplayFile
    from pipelines.replay import replay_file

    for stage, has in (("lines", True), ("pole", False), ("all", True)):
        out = replay_file(short_recording, stage=stage, out=tmp_path / f"{stage}.replay.h5",
                          progress=False).output
        with ReplayFile(out) as rf:
            assert ("lines" in rf.groups()) is has, stage
            if has:
                lines, poles = rf.rows("lines"), rf.rows("pole")
                assert set(poles["t"]) <= set(lines["t"])  # every pole came from its lines
                marked = lines[lines["pole"] == 1]
                assert set(marked["t"]) <= set(poles["t"]) and len(marked)


def test_a_davis240_sees_vertical_lines_right_of_rho_185(shared_data, tmp_path):
    from eventkit.io.replayfile import ReplayFile
    from pipelines.replay import replay_file

    src = shared_data / "davis240_translating_boxes.aedat"
    out = replay_file(src, stage="lines", out=tmp_path / "boxes.replay.h5",
                      progress=False).output
    with ReplayFile(out) as rf:
        assert (rf.width, rf.height) == (240, 180)
        lines = rf.rows("lines")
    vertical = lines[np.abs(lines["theta"] - 90) <= 2]
    assert (vertical["rho"] > 185).sum() >= 10


def test_the_timeline_draws_the_strongest_lines_and_the_poles_and_clips_depth():
    from eventkit.perception.lines import LINE_ROW_DTYPE
    from pipelines.rrd import DEPTH_CLIP_FACTOR, SHOWN_LINES, _series, _shown_lines
    from pipelines.rrd_read import WorldTables

    rows = np.zeros(20, LINE_ROW_DTYPE)
    rows["t"] = 50_000
    rows["polarity"] = np.repeat([1, -1], 10)
    rows["rank"] = np.tile(np.arange(10), 2)
    rows["pole"][[9, 12]] = 1  # the pole's edges: a weak ON line and a strong OFF one
    shown = _shown_lines(rows, 0, 50_000)
    assert len(shown) == 2 * SHOWN_LINES + 1  # the 4 strongest of each, and the weak edge
    assert _shown_lines(None, 0, 50_000) is None

    class Replay:  # the two groups _series reads for depth
        pole = control = None
        depth = np.array([(1_000_000, 1178.0, 2.0)],
                         [("t", "<i8"), ("distance", "<f8"), ("distance_robust", "<f8")])

    world = WorldTables(truth={"t": np.array([0, 1_000_000]),
                               "pole_depth": np.array([2.5, 2.4])})
    series = _series(Replay(), world, None)
    _, paper = series["plots/depth/paper"]
    assert paper.tolist() == [DEPTH_CLIP_FACTOR * 2.5]  # 1,178 m held at the axis' top
