"""Output files that fail loudly and are put in place together.

What a command writes (results, tables, plots, pages, exports) is first made in memory, then
written under a temporary name in its own folder (``NAME.partial``), with its room reserved
on the file system first (``posix_fallocate``), flushed and synced; only when every file of
the set is written are they renamed to their names (a rename needs no space). A failure
(ENOSPC, EIO) raises :class:`~modal_db.errors.StorageError` naming the file, the room it
needed and what was free, removes the temporaries, and leaves every previous output as it
was: no half-written file under a final name, no leftover ``.partial``. A rename that fails
once others of the set are done (a device error, a directory that cannot grow) puts those
back: each previous output is kept as a hard link (``NAME.previous``) until the whole set
is in place. A set of several files is renamed under a journal (its list beside each
output, a commit record beside the first: :func:`settle`), so that a command killed at any
moment of its renames leaves a set the next one to write into any of its folders finishes
(committed) or undoes (not): never some new files and some old.

This module may not touch h5py (an HDF5 file is handed to it as the bytes of its image).
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import re
import uuid
from contextlib import nullcontext
from pathlib import Path

from . import faults
from .errors import StorageError

#: Failures of a reservation that mean the write would fail too; others (a file system
#: without fallocate) only mean nothing was reserved, and the write itself will tell.
NO_ROOM = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO)
#: What a failed output write leaves, said after its reason.
KEPT = "; the previous outputs are as they were"


def size_text(n: int) -> str:
    return f"{n / 1024:.0f} kB" if n < 10 * 1024 ** 2 else f"{n / 1024 ** 2:.0f} MB"


def free_bytes(path) -> int | None:
    """Bytes free for this user on the file system of ``path``'s folder, if known."""
    try:
        st = os.statvfs(Path(path).parent)
    except OSError:
        return None
    return st.f_bavail * st.f_frsize


def storage_error(path, operation: str, exc: BaseException, need: int | None = None,
                  unclean: bool = False, kept: str = KEPT) -> StorageError:
    """The :class:`StorageError` of a failed write: the file, the operation, the reason
    (``errno`` from an ``OSError``, or from the text of an HDF5 error), the room it needed
    if the disk is full, and ``kept``, what the failure leaves."""
    code = exc.errno if isinstance(exc, OSError) and exc.errno else None
    if code is None:
        found = re.search(r"errno = (\d+)", str(exc))
        code = int(found.group(1)) if found else None
    if code is None:
        reason = (str(exc).split("(")[0].strip() or type(exc).__name__)[:80]
    else:
        reason = os.strerror(code)[0].lower() + os.strerror(code)[1:]
    if code in (errno.ENOSPC, errno.EDQUOT) and need:
        free = free_bytes(path)
        reason += f" (needs about {size_text(need)}" + (
            f", {size_text(free)} free)" if free is not None else ")")
    return StorageError(path, operation, reason + kept, code, unclean)


def reserve(fd: int, path, start: int, need: int, operation: str, kept: str = KEPT) -> None:
    """Allocate ``need`` bytes of the open file ``fd`` from ``start`` (its end) on its file
    system, or raise :class:`StorageError` (no space) before anything is written.

    Only the new range: where the file system cannot allocate, the C library emulates it by
    touching every block of the range, which over the whole file at every point of a build
    would cost the file's size each time."""
    try:
        os.posix_fallocate(fd, start, need)
    except OSError as exc:
        if exc.errno in NO_ROOM:
            raise storage_error(path, operation, exc, need, kept=kept) from None


class OutputSet:
    """Files written under temporary names and put in place together when the block ends::

        with OutputSet() as outs:
            outs.write(folder / "a.csv", text.encode())
            outs.write(folder / "a.png", png_bytes)
        # both in place here; on any failure in the block, neither changed

    A failed write raises :class:`StorageError`; any exception in the block removes the
    temporaries written so far. A set of more than one file is put in place under a
    journal (:func:`settle`), so that even a SIGKILL at any moment leaves, once the next
    command has opened one of its folders, the whole previous set or the whole new one.
    """

    def __init__(self):
        self._staged: list[tuple[Path, Path]] = []
        self._settled: set[Path] = set()

    def write(self, path: str | Path, data: bytes, what: str = "writing") -> Path:
        """Write ``data`` to a temporary beside ``path`` (renamed at the end of the set).
        A set a killed command left half in place in ``path``'s folder is settled first."""
        path = Path(path)
        tmp = _partial(path)
        operation = f"{what} {path.name}"
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            if path.parent not in self._settled:
                settle(path.parent)
                self._settled.add(path.parent)
            faults.hit("write", path)
            with open(tmp, "wb") as fh:
                if (tmp, path) not in self._staged:  # a file written twice: the last counts
                    self._staged.append((tmp, path))
                reserve(fh.fileno(), path, 0, len(data), operation)
                half = len(data) // 2
                fh.write(data[:half])
                fh.flush()
                faults.hit("write-data", path)  # a write that fails with part of it done
                fh.write(data[half:])
                fh.flush()
                os.fsync(fh.fileno())  # on disk before the rename that makes it the output
        except OSError as exc:
            if isinstance(exc, StorageError):
                raise
            raise storage_error(path, operation, exc, len(data)) from None
        return path

    def __enter__(self) -> OutputSet:
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if kind is not None:
            self._discard()
            return
        self._commit()

    def _discard(self) -> None:
        for tmp, _ in self._staged:
            tmp.unlink(missing_ok=True)

    def _commit(self) -> None:
        """Put every temporary in place, or, if anything fails on the way (a device
        error, no room for the journal), none: see :func:`settle` for the order."""
        outputs = [at for _, at in self._staged]
        if not outputs:
            return
        journal = _Journal(outputs) if len(outputs) > 1 else None  # one rename is atomic
        at = None
        try:
            for at in outputs:  # a killed command's link is not this set's previous version
                _previous(at).unlink(missing_ok=True)
            if journal is not None:
                journal.write_lists()
            for at in outputs:
                _link_previous(at)
            if journal is not None:
                journal.write_commit()
            for tmp, at in self._staged:
                faults.hit("rename", at)
                os.replace(tmp, at)
            _sync_folders(outputs)
        except OSError as exc:
            try:
                if journal is not None:
                    journal.revoke()  # from here a kill rolls back, as this does
                _roll_back(journal.files if journal else [(p, True) for p in outputs])
            finally:
                if journal is not None:
                    journal.close()
            if isinstance(exc, StorageError):
                raise
            raise storage_error(at, f"putting {at.name} in place", exc) from None
        if journal is None:
            _previous(outputs[0]).unlink(missing_ok=True)
            return
        journal.finish()


#: Beside each output of a set being put in place: the set's list (``NAME.set``); beside
#: its first output, the commit record (``NAME.set-commit``), whose presence says the set
#: goes forward. Each begins with the key below, so that no user's file passes for one.
LIST, COMMIT, MAGIC = ".set", ".set-commit", "flexslew-output-set"
#: Why a hard link may be refused where the rename would work.
_NO_LINKS = (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EMLINK, errno.EXDEV)


def _partial(path: Path) -> Path:
    return path.with_name(path.name + ".partial")


def _previous(path: Path) -> Path:
    return path.with_name(path.name + ".previous")


def _link_previous(path: Path) -> None:
    """A hard link ``NAME.previous`` to what the output ``path`` holds now, if anything:
    its data stay reachable while the set is renamed into place (a file system without
    hard links: none, and the set cannot be undone once a rename is done)."""
    if not os.path.lexists(path):
        return
    try:
        faults.hit("link", path)
        os.link(path, _previous(path), follow_symlinks=False)  # a symlink is put back as one
    except OSError as exc:
        if exc.errno not in _NO_LINKS:
            raise


def _sync_folders(paths) -> None:
    """fsync each folder of ``paths``: the renames and removals in them on disk."""
    for folder in dict.fromkeys(Path(p).parent for p in paths):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


class _Journal:
    """The records of one set being put in place by this command: the lists and the
    commit record, each held open and locked (``flock``) until removed, so that another
    command's :func:`settle` leaves a live set alone."""

    def __init__(self, outputs: list[Path]):
        self.ident = uuid.uuid4().hex
        self.files = [(p, os.path.lexists(p)) for p in outputs]  # (output, had one before)
        self.commit = outputs[0].with_name(outputs[0].name + COMMIT)
        self._fds: dict[Path, int] = {}

    def _record(self, where: Path) -> bytes:
        rel = [[os.path.relpath(p, where.parent), had] for p, had in self.files]
        return (json.dumps({MAGIC: 1, "id": self.ident, "files": rel,
                            "commit": os.path.relpath(self.commit, where.parent)}) +
                "\n").encode()

    def _put(self, path: Path, event: str) -> None:
        data = self._record(path)
        faults.hit(event, path)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._fds[path] = fd
        fcntl.flock(fd, fcntl.LOCK_EX)
        reserve(fd, path, 0, len(data), f"putting {path.name} in place")
        if os.write(fd, data) != len(data):  # one write: a kill cannot cut a record
            raise OSError(errno.EIO, os.strerror(errno.EIO), str(path))
        os.fsync(fd)

    def write_lists(self) -> None:
        for p, _ in self.files:
            self._put(p.with_name(p.name + LIST), "journal")
        _sync_folders(p for p, _ in self.files)

    def write_commit(self) -> None:
        """The commit point: once this record is on disk, the set goes forward."""
        self._put(self.commit, "commit")
        _sync_folders([self.commit])

    def revoke(self) -> None:
        """Undo the commit (a rename failed): from here the set goes back."""
        self._remove(self.commit)
        _sync_folders([self.commit])

    def finish(self) -> None:
        """The set is in place: the previous versions, the lists, then the commit."""
        for p, _ in self.files:
            _previous(p).unlink(missing_ok=True)
        for p, _ in self.files:
            faults.hit("clean", p)
            self._remove(p.with_name(p.name + LIST))
        _sync_folders(p for p, _ in self.files)
        self._remove(self.commit)
        self.close()

    def _remove(self, path: Path) -> None:
        path.unlink(missing_ok=True)
        fd = self._fds.pop(path, None)
        if fd is not None:
            os.close(fd)

    def close(self) -> None:
        for p, _ in self.files:
            self._remove(p.with_name(p.name + LIST))
        while self._fds:
            os.close(self._fds.popitem()[1])


def settle(folder: str | Path) -> None:
    """Finish, or undo, each set a killed command left half in place with a file in
    ``folder`` (every :class:`OutputSet` calls this for each folder it writes to).

    A set of several files is put in place in this order: (1) each file written under
    ``NAME.partial`` and synced; (2) the set's list written beside each output
    (``NAME.set``: every output of the set, and whether it had a previous version);
    (3) each previous version kept as a hard link ``NAME.previous``; (4) the commit record
    written beside the first output (``NAME.set-commit``), each record in one write and
    synced with its folder; (5) the renames; (6) the links, the lists, then the commit
    record removed. A set found with a list or a commit record but no live command
    holding it (an ``flock``, which a killed process loses) was interrupted: with its
    commit record it is rolled forward (each ``.partial`` still there renamed into
    place), without it rolled back (each previous version put back, each new file and
    temporary removed). Either way, idempotent: a kill during the settling is settled
    next time.
    """
    try:
        names = sorted(os.listdir(folder))
    except (FileNotFoundError, NotADirectoryError):
        return
    for name in names:
        if name.endswith((LIST, COMMIT)):
            _settle_record(Path(folder) / name)


def _read_record(path: Path) -> tuple[int, dict] | None:
    """The open, locked descriptor of the record ``path`` and its content, or None if it
    is gone, held by a live command, or not a set's record."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except (FileNotFoundError, IsADirectoryError):
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        if os.fstat(fd).st_nlink == 0:
            raise FileNotFoundError  # settled, or finished by its command, meanwhile
        data = os.read(fd, 1 << 20)
        record = json.loads(data) if data.startswith(b'{"' + MAGIC.encode()) else None
        if not (isinstance(record, dict) and isinstance(record.get("commit"), str)
                and isinstance(record.get("files"), list) and all(
                    isinstance(f, list) and len(f) == 2 and isinstance(f[0], str)
                    for f in record["files"])):
            raise ValueError
    except (OSError, ValueError):
        os.close(fd)
        return None
    return fd, record


def _settle_record(path: Path) -> None:
    found = _read_record(path)
    if found is None:
        return
    fd, record = found
    try:
        ident = record.get("id")
        files = [(path.parent / rel, bool(had)) for rel, had in record["files"]]
        # Only an output with this set's list beside it is touched (a record naming files
        # elsewhere cannot make this remove or replace them); one without was done, or,
        # killed while the lists were written, has at most its temporary to remove.
        listed = [(p, had) for p, had in files if _has_list(p, ident)]
        commit = path if path.name.endswith(COMMIT) else path.parent / record["commit"]
        done = _read_record(commit) if commit != path else (None, record)
        if done is not None and done[0] is not None:
            os.close(done[0])
        if done is not None and done[1].get("id") == ident:
            _roll_forward(listed, commit)
            return
        for p, _ in files:
            if (p, True) not in listed and (p, False) not in listed:
                _partial(p).unlink(missing_ok=True)
        torn = commit.is_file() and not commit.is_symlink() and commit.stat().st_size == 0
        _roll_back(listed, commit if torn else None)  # cut short by a kill: never written
    finally:
        os.close(fd)


def _has_list(path: Path, ident) -> bool:
    """Whether output ``path`` has the list of set ``ident`` beside it."""
    try:
        with open(path.with_name(path.name + LIST), "rb") as fh:
            data = fh.read(1 << 20)
        return data.startswith(b'{"' + MAGIC.encode()) and json.loads(data).get("id") == ident
    except (OSError, ValueError, AttributeError):
        return False


def _roll_forward(files: list[tuple[Path, bool]], commit: Path) -> None:
    """A committed set: each temporary still there renamed into place, then cleaned up."""
    for p, _ in files:
        if os.path.lexists(_partial(p)):
            faults.hit("settle", p)
            _move(_partial(p), p)
    _sync_folders(p for p, _ in files)
    for p, _ in files:
        _previous(p).unlink(missing_ok=True)
        p.with_name(p.name + LIST).unlink(missing_ok=True)
    _sync_folders(p for p, _ in files)
    commit.unlink(missing_ok=True)


def _roll_back(files: list[tuple[Path, bool]], commit: Path | None = None) -> None:
    """A set not committed (or revoked): each output as it was, nothing left beside.
    ``files``: (output, whether it had a previous version); ``commit``: its commit record
    to remove, if any (one cut short by a kill before its one write)."""
    for p, had in files:
        previous = _previous(p)
        if os.path.lexists(previous):
            faults.hit("settle", p)
            _move(previous, p)  # nothing if not renamed over: the same file
            previous.unlink(missing_ok=True)
        elif not had and os.path.lexists(p):
            faults.hit("settle", p)
            p.unlink()  # new in this set: there was none before
        _partial(p).unlink(missing_ok=True)
    _sync_folders(p for p, _ in files)
    if commit is not None:
        commit.unlink(missing_ok=True)
    for p, _ in files:
        p.with_name(p.name + LIST).unlink(missing_ok=True)


def _move(src: Path, dst: Path) -> None:
    """Rename ``src`` to ``dst``; nothing if ``src`` is gone (a second command settling
    the same set at once did it)."""
    try:
        os.replace(src, dst)
    except FileNotFoundError:
        if os.path.lexists(src):
            raise


def within(outputs: OutputSet | None):
    """A writer's set: ``outputs`` (a caller's set, put in place with the caller's other
    files) or, if None, one of the writer's own, put in place when the writer is done."""
    return nullcontext(outputs) if outputs is not None else OutputSet()
