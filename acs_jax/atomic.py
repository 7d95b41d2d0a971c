"""Atomic file output: write to a temporary file beside the target, rename on success.

On any error the temporary file is removed, so no partial output is ever left behind.

Interrupts: the command line (:mod:`acs_jax.cli.main`) installs a SIGINT handler that
calls :func:`note_interrupt`. A ``KeyboardInterrupt`` raised inside a garbage-collector
callback (as JAX's ``_xla_gc_callback``) is swallowed by Python ("Exception ignored in
…"), so the flag, not the exception, is what counts: once it is set, no atomic write
starts and none is renamed into place (:class:`KeyboardInterrupt` is raised instead), so
the previous output survives byte for byte.

OS errors: an :class:`OSError` inside :func:`atomic_path` that names no file, or names the
temporary file, is re-raised naming the target ``path`` (ENOSPC from ``write``, EROFS or
ENAMETOOLONG from creating the temporary file), so a caller can print one line.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import threading
from pathlib import Path

_INTERRUPTED = threading.Event()


def note_interrupt() -> None:
    """Record an interrupt (Ctrl-C): every later atomic write is refused."""
    _INTERRUPTED.set()


def clear_interrupt() -> None:
    _INTERRUPTED.clear()


def interrupted() -> bool:
    """Whether :func:`note_interrupt` was called (and not cleared)."""
    return _INTERRUPTED.is_set()


def check_interrupt() -> None:
    """Raise :class:`KeyboardInterrupt` if an interrupt was recorded (a safe point)."""
    if _INTERRUPTED.is_set():
        raise KeyboardInterrupt


def _umask_mode() -> int:
    """``0o666`` less the process umask: the mode ``open()`` would give a new file
    (``mkstemp`` creates its files 0600)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


_FILE_MODE = _umask_mode()  # read once at import (os.umask is process-wide, not thread-safe)


def _named(e: OSError, tmp, path: Path) -> OSError:
    """``e`` naming ``path`` where it names nothing or the temporary file ``tmp``."""
    if e.filename is None or (tmp is not None and str(e.filename) == str(tmp)) or \
            str(e.filename).startswith(str(path.parent / f".{path.name}.")):
        if e.errno is not None:
            new = OSError(e.errno, e.strerror or os.strerror(e.errno), str(path))
            return new
    return e


@contextlib.contextmanager
def atomic_path(path: str | Path):
    """Yield a temporary path to write with any library; renamed to ``path`` on success."""
    path = Path(path)
    check_interrupt()
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part" + path.suffix, dir=path.parent)
        os.close(fd)
    except OSError as e:
        raise _named(e, tmp, path) from None
    try:
        yield Path(tmp)
        os.chmod(tmp, _FILE_MODE)
        check_interrupt()  # the last safe point: after it, the old output is replaced
        os.replace(tmp, path)
    except BaseException as e:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(e, OSError):
            new = _named(e, tmp, path)
            if new is not e:
                raise new from None
        raise


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "w", **kwargs):
    """``with atomic_write("out.csv") as f: ...`` — ``f`` is a file object (text by default),
    flushed to disk before the rename of :func:`atomic_path`."""
    with atomic_path(path) as tmp:
        with open(tmp, mode, **kwargs) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())


__all__ = ["atomic_write", "atomic_path", "note_interrupt", "clear_interrupt", "interrupted", "check_interrupt"]
