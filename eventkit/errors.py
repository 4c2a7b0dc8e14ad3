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


class OutputBusyError(OutputExistsError):
    """Another process is writing the same output right now (it holds ``<name>.partial``)."""


class ConfigError(EventkitError):
    """A configuration key or value (``--set KEY=VALUE``) is invalid."""


def os_error_text(error: OSError | RuntimeError) -> str:
    """One line saying why an operating-system call failed.

    h5py's errors carry HDF5's whole error stack on several lines; its ``error message``
    field (``'No space left on device'``, ``'File too large'``) is what a user needs.

    Examples
    --------
    >>> os_error_text(OSError(27, "File too large"))
    'File too large'
    >>> os_error_text(OSError("Driver write request failed (... errno = 28, error message = "
    ...                       "'No space left on device', buf = 0x1)"))
    'No space left on device'
    """
    import os
    import re

    number = getattr(error, "errno", None)  # h5py raises RuntimeError for some failures
    if isinstance(number, int) and number > 0:
        return os.strerror(number)
    found = re.search(r"error message = '([^']*)'", str(error))
    if found:
        return found.group(1)
    text = getattr(error, "strerror", None) or str(error) or type(error).__name__
    return " ".join(str(text).split())


def printable(text: str) -> str:
    """``text`` with the bytes of a file name that are not UTF-8 written as ``\\xNN``.

    Python decodes such bytes to lone surrogates (``os.fsdecode``), which UTF-8 output and
    pandas' string columns refuse.

    Examples
    --------
    >>> import os
    >>> printable(os.fsdecode(b"run-\\xff.h5"))
    'run-\\\\xff.h5'
    """
    try:
        return text.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
    except UnicodeEncodeError:  # a surrogate that no file name decodes to
        return text.encode("utf-8", "backslashreplace").decode("utf-8")
