"""The pole-method comparison of docs/algorithms.md (pipelines.pole_comparison), in small."""

from __future__ import annotations

import json

import numpy as np
import pytest

from eventkit.perception.pole.detector import POLE_DTYPE
from pipelines import pole_comparison as pc


@pytest.fixture(scope="module")
def real(shared_data):
    """The full pen recording, the SNN-based paper and robust detectors (≈ 5 s)."""
    cfg = pc.ComparisonConfig(recording=str(shared_data / "dvs128_pen_sweeps.aedat"),
                              detectors=("paper", "robust", "robust, network edges only"))
    summary, reference = pc.real_comparison(cfg)
    return summary.set_index("detector"), reference


@pytest.fixture(scope="module")
def clutter():
    """Synthetic clutter, 2 seeds × 2 widths, 2 s each (the docs use 3 × 4, 4 s)."""
    cfg = pc.ComparisonConfig(seeds=2, widths_px=(4.0, 12.0),
                              scenes={"clutter": pc.SCENES["clutter"]},
                              sweep=pc.SweepConfig(duration_s=2.0), detectors=("paper", "robust"))
    per_slot = pc.synthetic_comparison(cfg)
    return pc.summarise(per_slot, ["detector"], cfg).set_index("detector"), per_slot


def test_robust_beats_paper_on_synthetic_clutter(clutter):
    summary, per_slot = clutter
    # 2 seeds x 2 widths x 37 moving slots (of 40: the sweep is slow near its reversal)
    assert summary.loc["robust", "slots"] == summary.loc["paper", "slots"] == 148
    # measured (seeds 0-1): robust good 0.72, paper 0.02; over seeds 0-7 in pairs, robust
    # 0.70-0.77 and paper 0.007-0.027 (it pairs a stripe's two edges: width 2)
    assert summary.loc["robust", "good"] >= 0.55
    assert summary.loc["paper", "good"] <= 0.10
    assert summary.loc["robust", "good"] - summary.loc["paper", "good"] >= 0.5
    # measured: column error median 0.39 px (robust; 0.32-0.44 over seed pairs) vs 10.7 px
    # (paper; 4.2-15), p90 1.25 px vs 54 px (paper 45-89 over seed pairs)
    assert summary.loc["robust", "col_med"] <= 1.0
    assert summary.loc["paper", "col_p90"] >= 20.0
    assert set(per_slot["width_px"]) == {4.0, 12.0}


def test_real_pen_sweep_meets_the_targets(real):
    """Every moving slot of dvs128_pen_sweeps.aedat against the contrast-maximisation
    reference at the slot's end (sweeps up to 265 px/s): at least 0.90 within 3 px
    (measured 0.958, 23 of 24); a pole in at most 5 % of the horizontal-pen and quiet slots
    (measured 2.9 % and 0 %)."""
    summary, _ = real
    assert summary.loc["robust", "within"] >= 0.90
    assert summary.loc["robust", "horizontal"] <= 0.05
    assert summary.loc["robust", "quiet"] <= 0.05
    # the network's own edges trail a fast sweep: the refit to the events is what does it
    assert summary.loc["robust, network edges only", "within"] < summary.loc["robust", "within"]


def test_robust_beats_paper_on_real_pen_sweep(real):
    summary, _ = real
    # measured: column error p90 2.86 px (robust) vs 7.99 px (paper)
    assert summary.loc["robust", "col_p90"] <= 3.5
    assert summary.loc["paper", "col_p90"] >= 7.0
    assert summary.loc["paper", "col_p90"] - summary.loc["robust", "col_p90"] >= 3.0
    # measured: robust detects 92 % of the vertical slots (paper 100 %); poles while the pen
    # is horizontal: 3 % (robust) vs 90 % (paper)
    assert summary.loc["robust", "det"] >= 0.75
    assert summary.loc["robust", "horizontal"] <= 0.10
    assert summary.loc["paper", "horizontal"] >= 0.70
    assert summary["quiet"].max() <= 0.02  # measured: no pole in any quiet slot
    # measured: the paper rule's width is 2.0 px (its minimum), robust's 5.1 px
    assert summary.loc["paper", "width_median"] == 2.0
    assert 3.0 <= summary.loc["robust", "width_median"] <= 7.0


def test_real_reference_is_sane(real):
    _, reference = real
    vert = reference[reference["kind"] == "vertical"]
    # measured: 24 vertical slots with a reference (2 more have an edge off the sensor)
    assert 20 <= len(vert) <= 26
    assert vert["column"].between(0, 127).all()
    # measured: columns 2.5-122 px, widths 2.3-5.4 px, median 3.8 (the pen is ≈ 4 px wide)
    assert vert["width"].between(2.0, 10.0).all()
    assert 3.0 <= vert["width"].median() <= 4.5
    # measured speed median 210 px/s, both directions: the two sweeps go left, then right
    speed = vert["velocity"].abs()
    assert 150 <= speed.median() <= 260
    assert (vert["velocity"] < 0).any() and (vert["velocity"] > 0).any()
    # two independent references agree: the motion-compensated column moved back to the slot's
    # middle vs the events' median column near row 64 (measured median 1.3 px, max 6.6 px)
    gap = (vert["column_mid"] - vert["centroid"]).abs()
    assert gap.median() <= 2.5
    assert gap.max() <= 8.0
    # measured: 235 quiet slots (< 200 events) and 68 horizontal-pen slots
    assert (reference["kind"] == "quiet").sum() >= 200
    assert (reference["kind"] == "horizontal").sum() >= 60


def test_synthetic_events_are_seeded_and_truthful():
    sweep = pc.SweepConfig(duration_s=0.5)
    scene = pc.SCENES["clean"]
    a = pc.synthetic_events(scene, 8.0, sweep, 3)
    assert np.array_equal(a, pc.synthetic_events(scene, 8.0, sweep, 3))
    assert not np.array_equal(a, pc.synthetic_events(scene, 8.0, sweep, 4))
    assert np.all(np.diff(a["t"]) >= 0)
    # without stripes and noise, every event lies on one of the pole's two edges
    bare = pc.SceneConfig(stripes_per_s=0, noise_hz=0)
    ev = pc.synthetic_events(bare, 8.0, sweep, np.random.default_rng(0))
    centre = pc.sweep_column(ev["t"], sweep)
    near_edge = np.minimum(np.abs(ev["x"] - (centre - 4)), np.abs(ev["x"] - (centre + 4)))
    assert np.median(near_edge) <= 1.0
    # moving right, the dark pole's trailing (left) edge is ON
    left = (ev["x"] < centre) & (ev["t"] < 200_000)
    assert ev["p"][left].mean() > 0.95


def test_match_slots_and_metrics():
    poles = np.zeros(3, POLE_DTYPE)
    poles["t"] = [100_000, 150_000, 250_000]          # slots 1, 2, 4
    poles["offset"] = [10.0, 21.0, np.nan]            # slot 4: no column, no pole
    poles["width"] = [5.0, 8.0, 5.0]
    m = pc.match_slots(poles, [1, 2, 3, 4], [10.5, 20.0, 30.0, 40.0], [5.0, 5.0, 5.0, 5.0])
    assert m["detected"].tolist() == [True, True, False, False]
    assert m["column_error"][:2].tolist() == [0.5, 1.0]
    assert m["width_error"][:2].tolist() == [0.0, 3.0]
    s = pc.metrics(m, pc.ComparisonConfig())
    assert (s["det"], s["good"], s["col_med"], s["w_bias"]) == (0.5, 0.25, 0.75, 1.5)


def test_main_writes_tables_and_config(tmp_path, capsys):
    out = tmp_path / "out"
    rc = pc.main(["--out", str(out), "--seeds", "1", "--duration", "1", "--widths", "8",
                  "--scenes", "clean", "--recording", str(tmp_path / "missing.aedat")])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "| scene | detector |" in printed and "skipping the real recording" in printed
    assert {p.name for p in out.iterdir()} == {"synthetic.csv", "synthetic_by_width.csv",
                                               "accelerating.csv", "synthetic_slots.csv",
                                               "config.json"}
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["comparison"]["widths_px"] == [8.0]
    assert cfg["detectors"]["paper"]["pole"]["method"] == "paper"
    assert cfg["snn"]["threshold"] == 40.0


def test_accelerating_sweeps_are_followed_at_the_slot_end():
    """From rest to ±300 px/s within 0.3 s and back, over and over (a hand-held object):
    robust keeps the pole (measured: 96–100 % of the moving slots) and its column at the
    slot's end is within 2 px (measured p90 0.4–0.9 px, median 0.3 px), in the clean and
    the clutter scene, 4 and 12 px wide."""
    cfg = pc.ComparisonConfig(seeds=1, widths_px=(4.0, 12.0), detectors=("robust",),
                              scenes={k: pc.SCENES[k] for k in ("clean", "clutter")})
    assert cfg.accelerating.peak_speed_px_s == 300.0 and cfg.accelerating.ramp_s == 0.3
    per_case = pc.summarise(pc.accelerating_comparison(cfg), ["scene", "width_px"], cfg)
    assert len(per_case) == 4
    assert (per_case["det"] >= 0.9).all()
    assert (per_case["col_p90"] <= 2.0).all()
    assert (per_case["within"] >= 0.9).all()


def test_accelerating_profile_by_hand():
    sweep = pc.SweepConfig(profile="accelerating")  # 300 px/s peak, 0.3 s ramps, span 90 px
    t = np.array([0, 150_000, 300_000, 600_000, 900_000, 1_200_000])
    # at rest at 19 px; 11.25 px on after half a ramp (v²/2a at 150 px/s); the
    # middle at the peak speed; the far end at rest; back through the middle; home
    np.testing.assert_allclose(pc.sweep_column(t, sweep), [19, 30.25, 64, 109, 64, 19])
