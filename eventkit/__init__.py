"""eventkit: event-camera recordings, a spiking Hough network and pole tracking.

The core package, in three subpackages: :mod:`eventkit.io` (the recording format, replay
files, importers, export), :mod:`eventkit.perception` (the paper's stages: the network,
lines, the pole, depth, head motion, control) and :mod:`eventkit.scene` (scenes and their
ground truth), with the event dtype, the camera, configs, errors and synthetic streams at
the top. Nothing here imports MuJoCo.

The names below are importable from ``eventkit`` itself. Those of the perception stages
are loaded on first use, so that ``import eventkit`` (and ``eventkit info``) does not
load numba's kernels.
"""

from __future__ import annotations

import importlib

from eventkit._version import __version__
from eventkit.camera import Camera
from eventkit.errors import EventkitError
from eventkit.events import EVENT_DTYPE, SPIKE_DTYPE, make_events
from eventkit.io.recording import Recording, RecordingWriter, open_recording

_LAZY = {
    "HoughSNN": "eventkit.perception.snn",
    "SNNConfig": "eventkit.perception.snn",
    "PoleDetector": "eventkit.perception.pole.detector",
    "PoleConfig": "eventkit.perception.pole.config",
    "DepthEstimator": "eventkit.perception.depth",
    "DepthConfig": "eventkit.perception.depth",
    "Controller": "eventkit.perception.control",
    "ControlConfig": "eventkit.perception.control",
    "FrameHough": "eventkit.perception.framehough",
    "FrameHoughConfig": "eventkit.perception.framehough",
    "Perception": "eventkit.perception.chain",
    "PerceptionConfig": "eventkit.perception.chain",
    "ReplayFile": "eventkit.io.replayfile",
    "open_replay": "eventkit.io.replayfile",
    "Scene": "eventkit.scene.model",
    "make_scene": "eventkit.scene.generate",
}
"""Public names loaded on first access (PEP 562), and the module each lives in."""

__all__ = [
    "Camera",
    "ControlConfig",
    "Controller",
    "DepthConfig",
    "DepthEstimator",
    "EVENT_DTYPE",
    "EventkitError",
    "FrameHough",
    "FrameHoughConfig",
    "HoughSNN",
    "Perception",
    "PerceptionConfig",
    "PoleConfig",
    "PoleDetector",
    "Recording",
    "RecordingWriter",
    "ReplayFile",
    "SNNConfig",
    "SPIKE_DTYPE",
    "Scene",
    "__version__",
    "make_events",
    "make_scene",
    "open_recording",
    "open_replay",
]


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value  # once: later lookups do not come here
        return value
    raise AttributeError(f"module 'eventkit' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
