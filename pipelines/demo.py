"""The main job of ``make demo``: make data, replay it, measure the result.

First a quick synthetic DVS128 stream of a pole that swings sideways while its width grows
is replayed and scored against the generator's ground truth, and the real pen recording of
``$EVENTKIT_TEST_DATA`` (by default ``../shared/data`` beside the checkout; when present)
goes through the same pipeline. Then the main job: the
closed-loop recorder drives the snake in the paper's case 2 until it reaches the pole, and
the recording is replayed through the whole perception chain.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from eventkit.events import make_events
from eventkit.io.convert import convert
from eventkit.io.info import info
from eventkit.io.recording import RecordingWriter
from eventkit.io.replayfile import ReplayFile
from eventkit.synthetic import pole_pair
from pipelines.metrics import recording_metrics
from pipelines.pole_metrics import is_good
from pipelines.replay import replay_file

SLOT_US = 50_000
REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("EVENTKIT_TEST_DATA") or os.environ.get("EVENTKIT_SHARED_DATA")
            or REPO.parent / "shared" / "data")
"""The real recordings, found as the tests find them (README.md, Quick start)."""
PEN = DATA / "dvs128_pen_sweeps.aedat"


def approach_truth(duration_s: float, *, swing_hz: float = 0.32, swing_px: float = 25.0):
    """Per 50 ms slot: the pole's centre column and width (px) at the slot's start."""
    t = np.arange(0, duration_s * 1e6, SLOT_US)
    column = 64 + swing_px * np.sin(2 * np.pi * swing_hz * t * 1e-6)
    width = np.linspace(4.0, 20.0, t.size)  # 2.5 m to 0.5 m for a 0.1 m pole, f = 100.5 px
    return t.astype(np.int64), column, width


def synthetic_approach(duration_s: float = 10.0, *, rate_eps: float = 60_000,
                       noise_fraction: float = 0.1, seed: int = 0) -> np.ndarray:
    """Events of the swinging, approaching pole plus uniform noise, sorted by time."""
    rng = np.random.default_rng(seed)
    t0, column, width = approach_truth(duration_s)
    n = int(rate_eps * SLOT_US / 1e6)
    parts = []
    for k, (ts, c, w) in enumerate(zip(t0, column, width, strict=True)):
        nxt = column[k + 1] if k + 1 < column.size else c
        v = (nxt - c) / (SLOT_US * 1e-6)
        parts.append(pole_pair(c, w, n_events=n, duration_us=SLOT_US, velocity_px_s=v,
                               t0_us=int(ts), rng=rng))
    n_noise = int(noise_fraction * n * t0.size)
    noise = make_events(np.sort(rng.integers(0, t0[-1] + SLOT_US, n_noise)),
                        rng.integers(0, 128, n_noise), rng.integers(0, 128, n_noise),
                        rng.integers(0, 2, n_noise))
    events = np.concatenate([*parts, noise])
    return events[np.argsort(events["t"], kind="stable")]


def score(replay_path: Path, duration_s: float) -> dict:
    """Good and any-detection rates and median errors of the replayed poles vs the truth."""
    t0, column, width = approach_truth(duration_s)
    with ReplayFile(replay_path) as replay:
        pole = replay.columns("pole")
    t, w, off = (pole[k] for k in ("t", "width", "offset"))
    slot = t // SLOT_US - 1
    # the robust detector reports the column at the slot's end: compare with the next start
    col_end = np.interp(t, np.r_[t0, t0[-1] + SLOT_US], np.r_[column, column[-1]])
    good = is_good(w, off, width[slot], col_end)
    return {
        "slots": int(t0.size), "good_rate": round(int(good.sum()) / t0.size, 3),
        "any_detection_rate": round(t.size / t0.size, 3),
        "median_width_error_px": round(float(np.median(np.abs(w - width[slot]))), 2),
        "median_column_error_px": round(float(np.median(np.abs(off - col_end))), 2),
    }


def synthetic_demo(out: Path, duration_s: float) -> dict:
    rec = out / "synthetic_approach.h5"
    events = synthetic_approach(duration_s)
    with RecordingWriter(rec, width=128, height=128, source="synthetic", t_offset=0,
                         force=True, config={"demo": {"duration_s": duration_s, "seed": 0,
                                                      "generator": "pipelines.demo"}}) as w:
        for start in range(0, len(events), 200_000):
            w.append(events[start:start + 200_000])
    print(json.dumps(info(rec)))
    result = replay_file(rec, stage="pole", out=out, force=True)
    print(f"replayed {rec.name}: {result.rows} in {result.seconds:.2f} s "
          f"({result.duration_s / result.seconds:.1f}x real time) -> {result.output}")
    return score(result.output, duration_s)


def pen_demo(out: Path) -> None:
    rec = convert(PEN, out / "dvs128_pen_sweeps.h5", force=True)
    print(json.dumps(info(rec.path)))
    result = replay_file(rec.path, stage="pole", out=out, force=True)
    print(f"replayed {rec.path.name}: {result.rows} in {result.seconds:.2f} s "
          f"({result.duration_s / result.seconds:.1f}x real time) -> {result.output}")


def record_demo(out: Path, scene: str) -> None:
    from recorders.loop import RecordConfig, record

    path = out / f"{scene}.h5"
    print(f"recording {scene} (closed loop, about a minute of simulated time) ...")
    result = record(RecordConfig(scene=scene, duration_s=120.0), path, force=True)
    replayed = replay_file(path, stage="control", out=out, force=True)
    print(f"replayed {path.name}: {replayed.rows} -> {replayed.output}")
    print(accuracy_line(recording_metrics(path, replayed.output)))
    t = result.timers
    print(f"real-time factor {result.t_s / result.wall_s:.2f} (physics {t['physics']:.1f} s, "
          f"render {t['render']:.1f} s, emulate {t['emulate']:.1f} s, "
          f"perception {t['perception']:.1f} s)")
    print(result.summary())


def accuracy_line(m: dict) -> str:
    """The demo's verdict on perception and steering, the honest score first."""
    def pct(key: str) -> str:
        v = m.get(key, float("nan"))
        return "n/a" if v != v else f"{100 * v:.0f} %"

    return (f"pole good {pct('pole_good_rate')} of {m['pole_both_edges_slots']} slots with both "
            f"edges in view (far {pct('pole_good_far_rate')}, mid {pct('pole_good_mid_rate')}, "
            f"near {pct('pole_good_near_rate')}; any detection "
            f"{pct('pole_any_detection_rate')}); robust depth error "
            f"{pct('depth_robust_approach_rel_err_median')} over 2.5-0.5 m; "
            f"{m['control_switches']} command switches")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pipelines.demo")
    parser.add_argument("--out", default="demo-out", help="folder for the demo's files")
    parser.add_argument("--duration", type=float, default=10.0, help="synthetic seconds")
    parser.add_argument("--scene", default="paper-case2", help="scene of the closed-loop run")
    parser.add_argument("--no-record", action="store_true", help="skip the closed-loop run")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    scores = synthetic_demo(out, args.duration)
    print("synthetic pole, replayed against ground truth:", json.dumps(scores))
    if PEN.exists():
        pen_demo(out)
    else:
        print(f"(skipping the real pen recording: {PEN} not found)")
    if not args.no_record:
        record_demo(out, args.scene)
    return 0


if __name__ == "__main__":
    sys.exit(main())
