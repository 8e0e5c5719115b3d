"""Fault injection at chosen points: a test hook, inert unless ``FLEXSLEW_FAULT`` is set.

Fault tests (a build killed, interrupted or out of disk space) must test what they say
whatever the machine's load, so the fault is not timed but placed: the writer calls
:func:`hit` at the moments a fault could fall (after a point is on disk, between a point's
data and its completion flag, before every write), and the environment variable says at
which of them, counted from the start of the process, something goes wrong::

    FLEXSLEW_FAULT="ACTION:EVENT=N[,refine-level=K]"

``EVENT=N``: the N-th call (from 1) of ``hit(EVENT)``; with ``refine-level=K``, the N-th
within refinement level K (0: the base grid). Events of the database writer
(:mod:`modal_db.store`, :mod:`modal_db.build`):

``after-point``
    a point's data and its completion flag are flushed;
``before-flag``
    a point's data are flushed, its completion flag not yet written;
``after-edge``
    an overlap and its flag are flushed;
``write``
    just before any write to a database file (a point, an edge, a copied point, the
    creation, the resume copy, the tracking) or to an output file (:mod:`modal_db.outputs`);
``write-data``
    half of an output file's data is written (:mod:`modal_db.outputs`), the rest not;
``link``
    just before the previous version of an output is kept as a hard link, to be put
    back should the set's renames fail (:mod:`modal_db.outputs`);
``journal``
    just before a set's list is written beside one of its outputs, ``commit`` just before
    its commit record (from which it goes forward), ``clean`` just before the list beside
    an output is removed once the set is in place (:mod:`modal_db.outputs`);
``rename``
    just before an output file of a set is renamed into place (:mod:`modal_db.outputs`);
``settle``
    just before a file of a set a killed command left half in place is renamed or removed
    to finish or undo that set (:func:`modal_db.outputs.settle`);
``pool-start``
    a build's worker processes are spawned, SIGINT still blocked (:mod:`modal_db.build`);
``lock-wait``
    a command finds the build lock of its database held by another (:mod:`modal_db.lock`);
``start``
    a command begins, before its imports (:func:`modal_db.cli.dispatch`).

Actions:

``kill``
    SIGKILL, to the process group if this process leads one (the writer and its workers
    at once, as ``kill -9 -PGID`` would), else to this process alone;
``interrupt``
    SIGINT, to the group likewise (what Ctrl-C at a terminal sends);
``stop``
    SIGSTOP to this process alone: it stays at that point until the test sends SIGCONT
    (and can see it stopped with ``waitpid(..., WUNTRACED)``), so a second command can be
    started at a chosen moment of the first;
``enospc``, ``eio``
    raise ``OSError`` (no space left on device, I/O error) at that point, as a failing
    write would;
``fill``
    fill the file system of the file being written (a ballast file ``FILE.ballast`` beside
    it, written until the disk is full) and go on: the write that follows meets a real full
    disk. The test removes the ballast to free the space.

Several faults may be given, separated by ``;``. The variable is read once, at the first
call; unset, :func:`hit` costs one attribute test. The counters are the process's own state
(they must survive from one call to the next without being passed around), which is why this
one module keeps state at module level.
"""

from __future__ import annotations

import errno
import os
import signal
from dataclasses import dataclass, field
from pathlib import Path

ENV = "FLEXSLEW_FAULT"
ACTIONS = ("kill", "interrupt", "stop", "enospc", "eio", "fill")
EVENTS = ("after-point", "before-flag", "after-edge", "write", "write-data", "link",
          "journal", "commit", "rename", "clean", "settle", "pool-start", "lock-wait",
          "start")


class FaultSpecError(ValueError):
    """``FLEXSLEW_FAULT`` is malformed (a test's mistake, never a user's)."""


@dataclass(frozen=True)
class Fault:
    """One fault: ``action`` at the ``at``-th ``event`` (of refinement level ``level``, or
    of any level if None)."""

    action: str
    event: str
    at: int
    level: int | None


@dataclass
class _State:
    faults: list
    level: int = 0
    counts: dict = field(default_factory=dict)  # (event, level or None) -> calls so far


def parse(text: str) -> list[Fault]:
    """The faults of a ``FLEXSLEW_FAULT`` value (see the module docstring)."""
    out = []
    for item in filter(None, (s.strip() for s in text.split(";"))):
        action, sep, rest = item.partition(":")
        if action not in ACTIONS or not sep:
            raise FaultSpecError(f"{ENV}: {item!r}: expected ACTION:EVENT=N with ACTION one "
                                 f"of {', '.join(ACTIONS)}")
        keys = {}
        for part in rest.split(","):
            key, eq, value = part.strip().partition("=")
            if not eq or not value.isdigit():
                raise FaultSpecError(f"{ENV}: {item!r}: expected KEY=N, got {part!r}")
            keys[key] = int(value)
        level = keys.pop("refine-level", None)
        if len(keys) != 1 or next(iter(keys)) not in EVENTS:
            raise FaultSpecError(f"{ENV}: {item!r}: expected one event of "
                                 f"{', '.join(EVENTS)}")
        (event, at), = keys.items()
        out.append(Fault(action, event, at, level))
    return out


_STATE: _State | None = None


def _state() -> _State:
    global _STATE
    if _STATE is None:
        _STATE = _State(parse(os.environ.get(ENV, "")))
    return _STATE


def reset() -> None:
    """Read ``FLEXSLEW_FAULT`` again and start counting afresh (a test that sets it within
    one process)."""
    global _STATE
    _STATE = None


def seen(event: str, level: int | None = None) -> int:
    """Calls of ``hit(event)`` so far (within refinement ``level`` if given), counted only
    while a fault is set: a test runs once with a fault that never fires to learn how many
    moments a run has, then places its faults among them."""
    return _state().counts.get((event, level), 0)


def set_level(level: int) -> None:
    """Tell the hook which refinement level is being built (0: the base grid)."""
    st = _state()
    if st.faults:
        st.level = level


def hit(event: str, path: str | Path | None = None) -> None:
    """A moment at which a fault may be injected; ``path``: the file about to be written."""
    st = _state()
    if not st.faults:
        return
    for key in ((event, None), (event, st.level)):
        st.counts[key] = st.counts.get(key, 0) + 1
    for fault in st.faults:
        if fault.event == event and fault.level in (None, st.level) \
                and st.counts[(event, fault.level)] == fault.at:
            _act(fault.action, path)


def _act(action: str, path) -> None:
    if action == "stop":
        os.kill(os.getpid(), signal.SIGSTOP)
        return
    if action in ("kill", "interrupt"):
        sig = signal.SIGKILL if action == "kill" else signal.SIGINT
        if os.getpgrp() == os.getpid():
            os.killpg(os.getpgrp(), sig)
        else:
            os.kill(os.getpid(), sig)
        if action == "kill":  # pragma: no cover - not reached
            signal.pause()
        return
    if action == "fill":
        _fill(Path(path))
        return
    code = errno.ENOSPC if action == "enospc" else errno.EIO
    raise OSError(code, os.strerror(code) + f" (injected by {ENV})",
                  str(path) if path is not None else None)


def _fill(path: Path) -> None:
    """Write a ballast file beside ``path`` until its file system is full."""
    block = b"\0" * 4096
    with open(path.with_name(path.name + ".ballast"), "ab", buffering=0) as fh:
        try:  # unbuffered: nothing is left to write at close
            while True:
                fh.write(block)
        except OSError as exc:
            if exc.errno != errno.ENOSPC:
                raise
