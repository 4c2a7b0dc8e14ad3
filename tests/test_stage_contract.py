"""One contract over every stage (docs/design.md): deterministic, chunking-invariant, does not
modify its input, outputs share no memory with its state, pickles mid-stream."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from eventkit.perception.chain import Perception, default_configs
from eventkit.perception.control import Controller, control_inputs
from eventkit.perception.depth import DepthEstimator
from eventkit.perception.framehough import FrameHough
from eventkit.perception.pole.detector import PoleDetector
from eventkit.perception.snn import HoughSNN
from eventkit.synthetic import pole_pair


def _events():
    parts = [pole_pair(40 + 2 * k, 6 + 0.5 * k, n_events=2500, duration_us=50_000,
                       velocity_px_s=40, t0_us=k * 50_000, rng=k) for k in range(8)]
    return np.concatenate(parts)


EVENTS = _events()
SPIKES = HoughSNN().process(EVENTS)
POLES = PoleDetector().process(SPIKES)
POLES = np.concatenate([POLES, PoleDetector().finish()])
_depth = DepthEstimator().process(POLES)
CONTROL_IN = control_inputs(POLES, _depth)
# 8 detections are too few for any depth estimate: give the controller distances (some NaN)
CONTROL_IN["distance_robust"] = np.where(np.arange(len(POLES)) % 3 == 2, np.nan, 1.5)


def _flatten(out):
    """Stage outputs as one bytes string (Perception returns a dict of arrays)."""
    if isinstance(out, dict):
        return b"|".join(k.encode() + out[k].tobytes() for k in sorted(out))
    return out.tobytes()


def _merge(parts):
    if isinstance(parts[0], dict):
        return {k: np.concatenate([p[k] for p in parts if k in p])
                for k in {k for p in parts for k in p}}
    return np.concatenate(parts)


CASES = {
    "snn": (HoughSNN, EVENTS),
    "framehough": (FrameHough, EVENTS),
    "pole": (PoleDetector, SPIKES),
    "depth": (DepthEstimator, POLES),
    "control": (Controller, CONTROL_IN),
    "perception": (lambda: Perception(default_configs()), EVENTS),
}


def run(stage, data, cuts):
    parts = [stage.process(data[a:b]) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
    parts.append(stage.finish())
    return _merge(parts)


def cut_points(n, seed):
    rng = np.random.default_rng(seed)
    inner = np.sort(rng.choice(np.arange(1, n), size=min(n - 1, 9), replace=False))
    return [0, *inner.tolist(), n]


@pytest.mark.parametrize("name", CASES)
def test_chunking_invariant_and_deterministic(name):
    make, data = CASES[name]
    whole = _flatten(run(make(), data, [0, len(data)]))
    for seed in range(3):
        assert _flatten(run(make(), data, cut_points(len(data), seed))) == whole
    stage = make()
    run(stage, data, [0, len(data)])
    stage.reset()  # reset gives the same as building anew
    assert _flatten(run(stage, data, [0, len(data)])) == whole


@pytest.mark.parametrize("name", CASES)
def test_input_untouched_and_pickles_mid_stream(name):
    make, data = CASES[name]
    copy = data.copy()
    stage = make()
    half = len(data) // 2
    first = stage.process(data[:half])
    assert data.tobytes() == copy.tobytes()
    clone = pickle.loads(pickle.dumps(stage))
    rest_a = _flatten(_merge([stage.process(data[half:]), stage.finish()]))
    rest_b = _flatten(_merge([clone.process(data[half:]), clone.finish()]))
    assert rest_a == rest_b
    arrays = first.values() if isinstance(first, dict) else [first]
    state = [v for v in vars(stage.state).values() if isinstance(v, np.ndarray)] \
        if hasattr(stage, "state") else []
    for out in arrays:
        for s in state:
            assert not np.shares_memory(out, s)


def test_the_contract_streams_are_not_trivial():
    # 8 slots of a clear pole: every stage downstream has rows to check
    assert len(SPIKES) > 100 and len(POLES) >= 6
    assert len(Controller().process(CONTROL_IN)) == len(POLES)  # NaN distances are held
