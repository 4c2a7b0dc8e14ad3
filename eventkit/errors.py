"""Errors users can catch as built-ins.

Every error eventkit raises on bad input derives from :class:`EventkitError`, which is a
:class:`ValueError`, so ``except ValueError`` keeps working. Messages name the file, the
dataset or parameter, the value received and what to do; the CLI prints them as one line.
"""


class EventkitError(ValueError):
    """Base class of every error eventkit raises on bad input."""


class UnsupportedFormatError(EventkitError):
    """The file's format is unknown, or known but not supported."""


class CorruptFileError(EventkitError):
    """The file is truncated or its content contradicts its format."""


class NotARecordingError(EventkitError):
    """An HDF5 file lacks a dataset or attribute that an eventkit recording must have."""


class SchemaVersionError(EventkitError):
    """The recording was written with a schema version this eventkit cannot read."""


class NonMonotonicTimestampsError(EventkitError):
    """Timestamps decrease somewhere in the stream.

    Attributes
    ----------
    index : int
        Index (in the whole stream) of the first event whose timestamp is smaller than its
        predecessor's.
    """

    def __init__(self, message: str, index: int):
        super().__init__(message)
        self.index = index


class OutOfBoundsError(EventkitError):
    """An event lies outside the sensor."""


class MissingSensorSizeError(EventkitError):
    """Neither the file nor the caller says how large the sensor is."""


class OutputExistsError(EventkitError):
    """The output path exists and overwriting was not asked for."""


class ConfigError(EventkitError):
    """A configuration key or value (``--set KEY=VALUE``) is invalid."""
