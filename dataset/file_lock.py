"""An advisory, re-entrant file lock (``flock``) of a directory that one run writes: a
data set (``DIR/.lock``) or a model directory (a lock file beside it, since the
directory is replaced whole). A second run gets ``LockedError`` at once, naming the
holder (its pid, host, start and command) that the lock file records; the kernel drops
the lock when the holder exits, however it dies, so a stale lock cannot remain.
"""
from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
import sys
from pathlib import Path

from .provenance import now

LOCK_FILE = ".lock"


class LockedError(RuntimeError):
    """Another run holds the lock of the directory (a data set, a model directory)."""


_HELD: dict[str, list] = {}


@contextlib.contextmanager
def lock(directory: str | Path, what: str = "", kind: str = "data set",
         file: str | Path | None = None):
    """Hold the exclusive lock of a data set (re-entrant within this process).

    A non-blocking ``flock`` on ``DIR/.lock`` (or ``file``, for a directory that is
    replaced whole, as a model directory is: its lock lies beside it and the directory
    is not created): a second run on the same directory gets ``LockedError`` at once,
    naming the holder. The kernel drops the lock when the holder exits, however it dies
    (SIGKILL included), so a stale lock cannot remain.
    """
    directory = Path(directory)
    if file is None:
        directory.mkdir(parents=True, exist_ok=True)
    else:
        Path(file).parent.mkdir(parents=True, exist_ok=True)
    path = os.path.realpath(directory / LOCK_FILE if file is None else file)
    if path in _HELD:
        _HELD[path][1] += 1
        try:
            yield
        finally:
            _HELD[path][1] -= 1
        return
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = _read_holder(fd)
        os.close(fd)
        raise LockedError(f"{kind} {directory} is locked by another run ({holder}); "
                          f"it is still writing this {kind}, so this run stops here. "
                          "Try again when it has finished.") from None
    info = {"pid": os.getpid(), "host": socket.gethostname(), "since": now(),
            "what": what or " ".join(sys.argv)}
    os.ftruncate(fd, 0)
    os.pwrite(fd, json.dumps(info).encode(), 0)
    _HELD[path] = [fd, 1]
    try:
        yield
    finally:
        _HELD.pop(path)
        os.ftruncate(fd, 0)
        if file is not None:          # a lock beside a directory leaves nothing behind
            with contextlib.suppress(OSError):
                os.unlink(path)
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` of this host still runs."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _read_holder(fd: int) -> str:
    try:
        info = json.loads(os.pread(fd, 4096, 0).decode() or "{}")
    except (OSError, ValueError):
        info = {}
    if not info:
        return "holder unknown"
    return (f"pid {info.get('pid')} on {info.get('host')} since {info.get('since')}: "
            f"{info.get('what')}")


def lock_holder(directory: str | Path) -> str | None:
    """Who holds the lock of ``directory`` (None when it is free)."""
    path = Path(directory) / LOCK_FILE
    if not path.exists():
        return None
    fd = os.open(path, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return _read_holder(fd)
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)
