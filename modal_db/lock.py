"""An exclusive lock on a database file between processes: one builds, the others wait.

Two commands that build the same database (two ``maneuver run`` of one scenario started
together, each building the cached database; or two ``modal-db build`` of one file) would
otherwise write one file from two processes, and a reader would meet HDF5's own file lock
mid-build. :func:`database_lock` holds ``FILE.lock`` (``flock``, released by the kernel when
its holder ends, even killed) around the build and the first read: the second command waits,
then finds the database built and reuses it.

The lock file is removed by its holder before it lets go; a waiter that then locks the
removed file notices (its inode is no longer the name's) and tries again.
"""

from __future__ import annotations

import fcntl
import os
import time
from contextlib import contextmanager
from pathlib import Path

from . import faults
from .errors import DatabaseError
from .outputs import storage_error

#: Seconds a command waits for another's build of the same database before giving up.
LOCK_TIMEOUT_S = 1800.0
#: Seconds between two tries while waiting (a build takes seconds to hours).
_POLL_S = 0.2


def _try_lock(lock: Path) -> int | None:
    """An open descriptor holding ``lock`` exclusively, or None if another process holds it."""
    try:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise storage_error(lock, "locking the database", exc, kept="") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    try:
        same = os.stat(lock).st_ino == os.fstat(fd).st_ino
    except FileNotFoundError:
        same = False
    if not same:  # the holder removed it as it finished: lock the name afresh
        os.close(fd)
        return _try_lock(lock)
    return fd


@contextmanager
def database_lock(path: str | Path, waiting=None, timeout: float = LOCK_TIMEOUT_S):
    """Hold the build lock of database ``path`` for the block.

    Parameters
    ----------
    path
        The database file (the lock is ``FILE.lock`` beside it).
    waiting
        Called once with a sentence, if another process holds the lock.
    timeout
        Seconds to wait for it, then :class:`~modal_db.errors.DatabaseError`.
    """
    path = Path(path)
    if not path.parent.is_dir():  # nothing there to build on yet, and nothing to make
        yield
        return
    lock = path.with_name(path.name + ".lock")
    deadline = time.monotonic() + timeout
    fd = _try_lock(lock)
    if fd is None:
        faults.hit("lock-wait", path)
        if waiting is not None:
            waiting(f"waiting for another build of {path} to finish (at most {timeout:.0f} s)")
    while fd is None:
        if time.monotonic() > deadline:
            raise DatabaseError(path, f"no other build of it running (waited {timeout:.0f} s "
                                f"for {lock.name})", "one still running")
        time.sleep(_POLL_S)
        fd = _try_lock(lock)
    try:
        yield
    finally:
        lock.unlink(missing_ok=True)
        os.close(fd)
