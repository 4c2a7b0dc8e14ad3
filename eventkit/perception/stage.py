"""The stage protocol shared by the online loop and offline replay.

A stage holds a frozen config and an explicit state made by :meth:`Stage.reset`. Feeding a
stream whole or cut into chunks gives identical outputs:

>>> from eventkit.perception.snn import HoughSNN
>>> from eventkit.synthetic import moving_edges_with_noise
>>> events = moving_edges_with_noise(20_000, rng=0)
>>> stage = HoughSNN()
>>> whole = np.concatenate([stage.process(events), stage.finish()])
>>> stage.reset()                                  # the same as a new HoughSNN()
>>> chunks = np.array_split(events, 7)
>>> out = np.concatenate([stage.process(c) for c in chunks] + [stage.finish()])
>>> out.tobytes() == whole.tobytes()
True

``process`` never modifies its input and returns arrays that share no memory with the
state.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

REPLAY_STAGES = ("snn", "lines", "pole", "depth", "headmotion", "control", "all")
"""What ``--stage`` accepts, in order; each runs the stages before it. ``lines`` writes the
lines the pole detector works from (and its poles); ``headmotion`` (the FFT analysis of the
head's trajectory, from ground truth) is not part of the event chain; ``all`` is every
stage, ``lines`` included."""

DETECTORS = ("snn", "opencv")
"""The built-in detectors: the spiking network or OpenCV's HoughLines (then the pole
detector); any other ``--detector`` names a plugin (:mod:`eventkit.perception.plugin`)."""

BUILT_IN = {"snn": ("eventkit.perception.snn", "HoughSNN"),
            "opencv": ("eventkit.perception.framehough", "FrameHough")}
"""The built-in detectors' modules and classes (their poles: the pole detector's), for the
provenance of what they made."""

ENTRY_POINT_GROUP = "eventkit.detectors"
"""Installed packages offer detectors under this entry-point group."""


def installed_detectors() -> dict[str, str]:
    """``{entry-point name: "module:attr"}`` of the installed ``eventkit.detectors``."""
    import importlib.metadata  # here: only the commands that list detectors pay for it

    found = importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)
    return {ep.name: ep.value for ep in found}


class Stage(Protocol):
    """What every processing stage provides."""

    config: Any

    def reset(self) -> None:
        """Return to the state of a freshly built stage."""

    def process(self, chunk: np.ndarray) -> np.ndarray:
        """Consume one chunk of input, return the outputs it completes.

        Stages that group their input into time slots (pole, frame baseline) also take
        ``until=t``: the stream is complete before ``t`` µs, so slots ending by then close.
        """

    def finish(self) -> np.ndarray:
        """Signal the end of the stream, return whatever outputs were still pending."""
