"""Publishing a file: written under ``<name>.partial``, shown under its final name only when
complete, one writer at a time.

Writers are exclusive (:func:`claim_partial`): a file is built under a hidden unique name,
closed, and only then linked to ``<name>.partial``, which fails if that name exists, so
what carries the ``.partial`` name is a readable HDF5 file from its first instant and a
second writer can never truncate the first one's. The writer holds ``flock`` on it while
it writes: a ``.partial`` whose lock is free was left by a process that died. Files written
in one go use :func:`written_atomically`; appended ones :class:`eventkit.io.h5out.H5Output`.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import secrets
from collections.abc import Iterator
from pathlib import Path

from eventkit.errors import EventkitError, OutputBusyError, OutputExistsError

PARTIAL_SUFFIX = ".partial"
"""Suffix of a file being written; it stays after a crash (SIGKILL), see docs/format.md."""


def partial_path(path: Path) -> Path:
    """The temporary name a file is written under: ``<path>.partial``."""
    return path.with_name(path.name + PARTIAL_SUFFIX)


def hidden_path(path: Path) -> Path:
    """A unique hidden name beside ``path``, where a file is prepared before it is shown
    (same folder, so that linking and renaming it are atomic)."""
    return path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp")


def claim_partial(ready: Path, path: Path, *, force: bool) -> int:
    """Show the finished file ``ready`` as ``<path>.partial``, exclusively.

    Returns a descriptor holding ``flock`` on the file: close it once the file is renamed
    or deleted. A ``.partial`` that exists is another writer's while its lock is held
    (:class:`OutputBusyError`, even with ``force``); with its lock free it was left by a
    killed writer, and is replaced only with ``force``. ``ready`` is gone afterwards.
    """
    tmp = partial_path(path)
    lock = os.open(ready, os.O_RDONLY)
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)  # before the name is visible
        for _ in range(5):
            try:
                _show(ready, tmp)
                return lock
            except FileExistsError:
                _remove_stale(tmp, force=force)
        raise OutputBusyError(f"{tmp}: other processes keep creating it; wait for them")
    except BaseException:
        os.close(lock)
        ready.unlink(missing_ok=True)
        raise


def _show(ready: Path, tmp: Path) -> None:
    """Give ``ready`` the name ``tmp`` unless ``tmp`` exists (FileExistsError)."""
    try:
        os.link(ready, tmp)  # atomic, and refuses an existing name
    except FileExistsError:
        raise
    except OSError as e:
        if e.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EMLINK):
            raise
        # A file system without hard links: claim the name, then move the file onto it.
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        os.replace(ready, tmp)
        return
    ready.unlink()


def _remove_stale(tmp: Path, *, force: bool) -> None:
    """Delete ``tmp`` if no writer holds it and ``force`` allows; else refuse."""
    try:
        fd = os.open(tmp, os.O_RDONLY)
    except FileNotFoundError:
        return  # gone meanwhile: try again
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise OutputBusyError(
                f"{tmp}: another eventkit process is writing this output right now; wait "
                "for it to finish or choose another output name") from None
        if not force:
            raise OutputExistsError(
                f"{tmp}: left by a writer that was killed (readable up to its last flush: "
                f"eventkit info {tmp}); rename it to keep it, or pass --force to replace it")
        tmp.unlink()  # while holding its lock, so no other writer takes it meanwhile
    finally:
        os.close(fd)


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)  # hard links, symbolic links, ./x and x
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


class _Interrupt:
    """Whether the process was told to stop (SIGINT, SIGTERM: :func:`eventkit.cli.main`).

    The signal handler raises ``KeyboardInterrupt``, but Python ignores an exception raised
    while it runs a finaliser or a weakref callback (measured: one SIGTERM in some hundreds
    during ``eventkit convert``, which then completed and exited 0). The handler therefore
    also sets this flag, and every writer checks it before it gives a file its final name."""

    pending = False

    @classmethod
    def check(cls) -> None:
        """Raise ``KeyboardInterrupt`` if a stop was asked for, even if it was swallowed."""
        if cls.pending:
            raise KeyboardInterrupt


interrupt = _Interrupt


@contextlib.contextmanager
def written_atomically(path: str | os.PathLike) -> Iterator[Path]:
    """Write a file under its temporary name: yields ``<path>.partial``, renamed to ``path``
    when the block ends and deleted when it raises, so neither a half-written file nor a
    temporary one is left behind. While another process writes the same file this raises
    :class:`OutputBusyError`; a ``.partial`` left by a killed writer is replaced.

    Examples
    --------
    >>> import tempfile
    >>> out = Path(tempfile.mkdtemp()) / "rows.json"
    >>> with written_atomically(out) as tmp:
    ...     _ = tmp.write_text("[]")
    >>> out.read_text(), partial_path(out).exists()
    ('[]', False)
    """
    path = Path(path)
    tmp = partial_path(path)
    ready = hidden_path(path)
    os.close(os.open(ready, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    lock = claim_partial(ready, path, force=True)  # a killed writer's leftover is replaced
    try:
        yield tmp
        interrupt.check()
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        os.close(lock)


def check_output_path(path: str | os.PathLike, *, force: bool,
                      inputs: tuple[str | os.PathLike, ...] = ()) -> Path:
    """Refuse an output path that exists (unless ``force``), whose folder is not writable,
    or that is (or whose ``.partial`` is) one of ``inputs``: writing would destroy it."""
    path = Path(path)
    for src in map(Path, inputs):
        for name in (path, partial_path(path)):
            if src.exists() and _same_file(src, name):
                raise EventkitError(f"{src}: is also the output {name}; writing would destroy "
                                    "the input, choose another output name")
    if path.is_dir():
        raise OutputExistsError(f"{path}: is a directory; give a file name")
    if path.exists() and not force:
        raise OutputExistsError(f"{path}: exists; pass --force to overwrite it")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise EventkitError(f"{path}: folder {folder} does not exist; create it first")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise EventkitError(f"{path}: folder {folder} is not writable; choose another --out")
    return path
