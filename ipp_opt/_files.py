"""Writing files so that a file that exists is complete: write a temporary
sibling, then rename it over the target (atomic on POSIX).

A failure (full disk, no permission, an interrupt) leaves the target as it was, removes
the temporary file, and raises an ``OSError`` whose message names the *target* file
(never the temporary name). Temporary names are unique per call
(``.NAME.<pid>.<8 hex digits>.tmp``), so two processes writing the same target do not
share one, and a temporary file left by a killed process (its pid is dead) is removed
by the next write of the same target.

A target that is not a regular file is never renamed over:

* a symbolic link is followed (to any depth; a loop is an error) and its final target is
  written atomically, so the link stays a link;
* a character device (``/dev/null``), a FIFO (which needs a reader, else a
  ``ValueError``) or one of this process's own descriptors (``/dev/stdout``,
  ``/dev/fd/N``) is written *through*: the data goes to a temporary file in the system
  temporary folder first and is copied into the target once complete;
* a directory, a block device or a socket is refused with a ``ValueError``.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import re
import secrets
import shutil
import stat
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = [
    "atomic_target",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_output_path",
    "exclusive_lock",
    "follow_symlinks",
    "pid_alive",
    "split_named",
    "stale_siblings",
    "temporary_sibling",
]

MAX_SYMLINKS = 40  # links followed before a path is taken for a loop (Linux's own limit)
TEMP_SUFFIXES = ("tmp", "old")  # .NAME.<pid>.<hex>.tmp: being written; .old: moved aside


def follow_symlinks(path) -> Path:
    """The path that writing ``path`` reaches: the folders above it resolved, and its last
    component followed while it is a symbolic link (a dangling link gives the missing
    path it points to). ``OSError`` (``ELOOP``) after :data:`MAX_SYMLINKS` links."""
    return _follow(Path(path))[0]


def _follow(path: Path) -> tuple[Path, int | None]:
    """:func:`follow_symlinks`, and the descriptor number when the path is one of this
    process's open descriptors (``/dev/stdout``, ``/dev/fd/N``, ``/proc/self/fd/N``),
    which is written through that descriptor rather than followed."""
    p = Path(os.path.abspath(path))
    own_fds = f"/proc/{os.getpid()}/fd"
    for _ in range(MAX_SYMLINKS):
        parent = os.path.realpath(p.parent)
        if parent == own_fds and p.name.isdigit():
            return p, int(p.name)
        here = Path(parent) / p.name
        if not here.is_symlink():
            return here, None
        p = Path(os.path.abspath(Path(parent) / os.readlink(here)))
    raise OSError(errno.ELOOP, os.strerror(errno.ELOOP), str(path))


def _kind(path: Path, fd: int | None) -> tuple[str, int | None]:
    """``("new", None)``, ``("file", mode)`` or ``("stream", mode)`` for the followed
    ``path``; ``ValueError`` for a directory, a block device or a socket."""
    try:
        st = os.fstat(fd) if fd is not None else os.stat(path)
    except FileNotFoundError:
        return "new", None
    mode = st.st_mode
    if stat.S_ISDIR(mode):
        raise IsADirectoryError(errno.EISDIR, "is a directory")
    if stat.S_ISBLK(mode):
        raise ValueError("is a block device (a disk): refusing to write onto it")
    if stat.S_ISSOCK(mode) and fd is None:
        raise ValueError("is a socket, not a file")
    if stat.S_ISREG(mode) and fd is None:
        return "file", mode
    return "stream", mode


def split_named(item) -> tuple[str | None, Path]:
    """``(name, path)`` of a command-line ``[NAME=]PATH``: a path that exists is always a
    path (``None`` name, even with ``=`` in it); else the text before the first ``=`` is
    the name (possibly empty, for the caller to refuse) and the rest the path."""
    if Path(item).exists() or not isinstance(item, str) or "=" not in item:
        return None, Path(item)
    name, rest = item.split("=", 1)
    return name, Path(rest)


def check_output_path(path, option: str = "path") -> Path:
    """``path`` as a :class:`Path` if it can name a file to write, else ``ValueError``.

    Refuses the empty string, a path ending in a separator, ``.``/``..``, an existing
    directory (also behind a symbolic link), a block device, a socket and a loop of
    symbolic links; ``option`` names the setting in the message. Does not create or
    open anything.
    """
    text = os.fspath(path)
    if not str(text).strip():
        raise ValueError(f"{option} must name a file, got {text!r}")
    p = Path(text)
    if str(text).endswith(os.sep) or p.name in ("", ".", ".."):
        raise ValueError(f"{option} must name a file, not a directory, got {text!r}")
    try:
        _kind(*_follow(p))
    except IsADirectoryError:
        raise ValueError(f"{option} must name a file, not a directory, got {text!r}") from None
    except ValueError as exc:
        raise ValueError(f"{option} {text!r} {exc}") from None
    except OSError as exc:
        raise ValueError(f"{option} {text!r}: {exc.strerror or exc}") from None
    return p


def _named(exc: OSError, path: Path) -> OSError:
    """The same error (same errno and class) naming ``path``."""
    return OSError(exc.errno, exc.strerror or str(exc), str(path))


def temporary_sibling(path, suffix: str = "tmp") -> Path:
    """A fresh name ``.NAME.<pid>.<8 hex digits>.SUFFIX`` beside ``path`` (not created)."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.{suffix}")


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists on this machine (one of another user counts)."""
    if pid <= 0:
        return True  # not a pid this module writes: never taken for dead
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OverflowError:  # larger than any pid
        return False
    return True


def stale_siblings(path) -> list[Path]:
    """Temporary siblings of ``path`` (``.NAME.<pid>.<hex>.tmp`` or ``.old``, the names
    :func:`temporary_sibling` gives) whose process is dead: left by a killed run. The
    caller decides what to remove; nothing else is ever listed."""
    path = Path(path)
    pattern = re.compile(
        rf"\.{re.escape(path.name)}\.(\d+)\.[0-9a-f]{{8}}\.({'|'.join(TEMP_SUFFIXES)})"
    )
    parent = path.parent
    try:
        names = os.listdir(parent)
    except OSError:
        return []
    found = []
    for name in names:
        m = pattern.fullmatch(name)
        if m and int(m.group(1)) != os.getpid() and not pid_alive(int(m.group(1))):
            found.append(parent / name)
    return sorted(found)


def _remove_stale_temp_files(path: Path) -> None:
    """Remove the temporary files a killed writer of ``path`` left: regular files only,
    and only when no live writer (on any machine sharing the folder) holds their lock."""
    for p in stale_siblings(path):
        if not p.name.endswith(".tmp"):
            continue
        try:
            fd = os.open(p, os.O_RDWR | os.O_NOFOLLOW | os.O_NONBLOCK)
        except OSError:
            continue
        try:
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                continue
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            p.unlink()
        except OSError:
            pass
        finally:
            os.close(fd)


@contextlib.contextmanager
def atomic_target(path, option: str | None = None) -> Iterator[Path]:
    """Context manager yielding a temporary file to write for ``path``; on a clean exit
    the data reaches ``path``: a regular file (or a new name, or the file a symbolic link
    points to) is replaced atomically by the flushed temporary sibling; a character
    device, FIFO or own descriptor receives a copy of the complete data (module
    docstring). The temporary file is removed in every case. ``option`` (e.g.
    ``"--out"``) names the setting in a ``ValueError``'s message.

    Examples
    --------
    >>> with atomic_target("fig.png") as tmp:  # doctest: +SKIP
    ...     fig.savefig(tmp, format="png")
    """
    path = check_output_path(path, option or "path")
    try:
        target, fd_number = _follow(path)
        kind, mode = _kind(target, fd_number)
    except OSError as exc:
        raise _named(exc, path) from None
    if kind == "stream":
        with _through(path, target, fd_number, mode, option) as tmp:
            yield tmp
        return
    _remove_stale_temp_files(target)
    tmp = temporary_sibling(target)
    lock = None
    try:
        try:
            # O_EXCL: never follow or reuse someone else's file; mode 0o666 less the umask
            lock = os.open(tmp, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o666)
            fcntl.flock(lock, fcntl.LOCK_EX)  # marks it as being written (not stale)
            yield tmp
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)  # the data is on disk before the name points at it
            finally:
                os.close(fd)
            os.replace(tmp, target)
        except OSError as exc:
            raise _named(exc, path) from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if lock is not None:
            os.close(lock)


@contextlib.contextmanager
def _through(
    path: Path, target: Path, fd_number: int | None, mode: int, option: str | None
) -> Iterator[Path]:
    """Yield a temporary file in the system temporary folder; on a clean exit copy it
    into ``target`` (a character device or FIFO, opened without creating or truncating
    anything) or into the descriptor ``fd_number`` (sharing its offset)."""
    handle, name = tempfile.mkstemp(prefix=".ipp-opt.", suffix=".tmp")
    os.close(handle)
    tmp = Path(name)
    try:
        yield tmp
        if fd_number is not None:
            for stream in (sys.stdout, sys.stderr):  # keep the order of what was printed
                with contextlib.suppress(Exception):
                    if stream.fileno() == fd_number:
                        stream.flush()
            try:
                fd = os.dup(fd_number)
            except OSError as exc:
                raise _named(exc, path) from None
        else:
            fifo = stat.S_ISFIFO(mode)
            try:
                # a FIFO without a reader would block forever: O_NONBLOCK makes it ENXIO
                fd = os.open(target, os.O_WRONLY | os.O_NOCTTY | (os.O_NONBLOCK if fifo else 0))
            except OSError as exc:
                if fifo and exc.errno == errno.ENXIO:
                    named = f"{option} {str(path)!r}" if option else repr(str(path))
                    raise ValueError(
                        f"{named} is a FIFO with no reader; start the reader first"
                    ) from None
                raise _named(exc, path) from None
            if fifo:
                os.set_blocking(fd, True)
        try:
            with open(tmp, "rb") as src, open(fd, "wb", closefd=True) as dst:
                shutil.copyfileobj(src, dst)
        except OSError as exc:
            raise _named(exc, path) from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def atomic_write_bytes(path, data: bytes, option: str | None = None) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_target`); returns the path."""
    with atomic_target(path, option) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path, text: str, option: str | None = None) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`atomic_target`); returns the
    path."""
    return atomic_write_bytes(path, text.encode("utf-8"), option)


@contextlib.contextmanager
def exclusive_lock(path, what: str, *, remove: bool = False) -> Iterator[Path]:
    """Hold an exclusive advisory lock (``flock``) on the file ``path`` for the block.

    The file is created if it does not exist (an empty lock file, never the data) and
    left in place afterwards, unless ``remove``: then it is deleted at the end while
    still held. A lock file deleted or replaced by its holder between our open and our
    lock is opened again, so two runs never hold locks on two different files of one
    name. A second holder, in this process or another, is refused at once with a
    ``ValueError`` that names ``what`` (e.g. ``"--out 'study'"``) and says another run
    holds it; the lock ends with the process, so a killed run never leaves it held.
    """
    path = Path(path)
    for _ in range(MAX_SYMLINKS):
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as exc:
            raise _named(exc, path) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise ValueError(
                f"{what} is in use by another ipp-opt run (lock {str(path)!r}); wait for it "
                "to finish or choose another folder"
            ) from None
        try:
            now = os.stat(path)
        except FileNotFoundError:
            now = None
        held = os.fstat(fd)
        if now is not None and (now.st_dev, now.st_ino) == (held.st_dev, held.st_ino):
            break
        os.close(fd)  # the name was removed or replaced meanwhile: lock the new one
    else:  # pragma: no cover - a lock file replaced 40 times in a row
        raise ValueError(f"{what}: its lock file {str(path)!r} keeps changing")
    try:
        yield path
    finally:
        if remove:
            with contextlib.suppress(OSError):
                path.unlink()
        os.close(fd)  # closing the descriptor releases the lock
