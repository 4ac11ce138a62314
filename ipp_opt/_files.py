"""Writing files so that a file that exists is complete: write a temporary
sibling, then rename it over the target (atomic on POSIX).

A failure (full disk, no permission, an interrupt) leaves the target as it was, removes
the temporary file, and raises an ``OSError`` whose message names the *target* file
(never the temporary name). Temporary names are unique per call, so two processes
writing the same target do not share one.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import secrets
from collections.abc import Iterator
from pathlib import Path

__all__ = [
    "atomic_target",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_output_path",
    "exclusive_lock",
]


def check_output_path(path, option: str = "path") -> Path:
    """``path`` as a :class:`Path` if it can name a file to write, else ``ValueError``.

    Refuses the empty string, a path ending in a separator, ``.``/``..`` and an
    existing directory; ``option`` names the setting in the message.
    """
    text = os.fspath(path)
    if not str(text).strip():
        raise ValueError(f"{option} must name a file, got {text!r}")
    p = Path(text)
    if str(text).endswith(os.sep) or p.name in ("", ".", "..") or p.is_dir():
        raise ValueError(f"{option} must name a file, not a directory, got {text!r}")
    return p


def _named(exc: OSError, path: Path) -> OSError:
    """The same error (same errno and class) naming ``path``."""
    return OSError(exc.errno, exc.strerror or str(exc), str(path))


@contextlib.contextmanager
def atomic_target(path) -> Iterator[Path]:
    """Context manager yielding a temporary sibling of ``path`` to write; on a clean
    exit it is flushed to disk and renamed over ``path``.

    Examples
    --------
    >>> with atomic_target("fig.png") as tmp:  # doctest: +SKIP
    ...     fig.savefig(tmp, format="png")
    """
    path = check_output_path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        try:
            # O_EXCL: never follow or reuse someone else's file; mode 0o666 less the umask
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            yield tmp
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)  # the data is on disk before the name points at it
            finally:
                os.close(fd)
            os.replace(tmp, path)
        except OSError as exc:
            raise _named(exc, path) from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_target(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    return atomic_write_bytes(path, text.encode("utf-8"))


@contextlib.contextmanager
def exclusive_lock(path, what: str) -> Iterator[Path]:
    """Hold an exclusive advisory lock (``flock``) on the file ``path`` for the block.

    The file is created if it does not exist and left in place afterwards (an empty lock
    file, never the data). A second holder, in this process or another, is refused at once
    with a ``ValueError`` that names ``what`` (e.g. ``"--out 'study'"``) and says another
    run holds it; the lock ends with the process, so a killed run never leaves it held.
    """
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise _named(exc, path) from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ValueError(
                f"{what} is in use by another ipp-opt run (lock {str(path)!r}); wait for it "
                "to finish or choose another folder"
            ) from None
        yield path
    finally:
        os.close(fd)  # closing the descriptor releases the lock
