"""eventkit: event-camera recordings, a spiking Hough network and pole tracking.

The core package: the event dtype, the recording format, importers, the camera model and the
perception stages of the paper. Nothing here imports MuJoCo.
"""

from eventkit._version import __version__
from eventkit.errors import EventkitError
from eventkit.events import EVENT_DTYPE, SPIKE_DTYPE, make_events
from eventkit.recording import Recording, RecordingWriter, open_recording

__all__ = [
    "EVENT_DTYPE",
    "SPIKE_DTYPE",
    "EventkitError",
    "Recording",
    "RecordingWriter",
    "__version__",
    "make_events",
    "open_recording",
]
