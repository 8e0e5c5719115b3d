"""The project's exception hierarchy.

Every error a user can cause carries the file, the field path inside it and what was expected,
so that the command line can print one readable line and exit with status 2. Nothing here may
import the rest of the package.
"""

from __future__ import annotations

import reprlib
from contextlib import contextmanager
from pathlib import Path


class ModalDbError(Exception):
    """Base of every error the command line reports as a one-line message (exit status 2)."""


class ScenarioError(ModalDbError, ValueError):
    """A scenario file, or a file it refers to, is malformed.

    Parameters
    ----------
    source
        The file the problem is in (a scenario TOML or a URDF it names).
    field
        Dotted path of the offending field, e.g. ``bodies.B1.length``.
    expected
        What a valid value looks like, e.g. ``"a positive number (m)"``.
    got
        The value found, if any; shown with ``repr``.
    """

    _MISSING = object()

    def __init__(self, source: str | Path, field: str, expected: str, got: object = _MISSING):
        self.source = str(source)
        self.field = field
        self.expected = expected
        self.got = got
        text = f"{_short_path(self.source)}: {_short_field(field)}: expected {expected}"
        if got is not ScenarioError._MISSING:
            shown = _SHORT.repr(_plain(got))
            if len(shown) > 60:
                shown = shown[:57] + "..."
            text += f", got {shown}"
        super().__init__(text)


def _short_field(field: str, part: int = 40) -> str:
    """A dotted field path with every component cut to ``part`` characters (a 50 MB key must
    not become the message)."""
    return ".".join(c if len(c) <= part else c[:part - 13] + "..." + c[-10:]
                    for c in field.split("."))


def _short_path(path: str, limit: int = 120) -> str:
    return path if len(path) <= limit else "..." + path[-(limit - 3):]


# A bounded repr: a few levels, items and characters of a value, whatever its size or depth
# (a 5,000-deep array or a 50 MB string must not become the message, nor overflow the stack).
_SHORT = reprlib.Repr()  # keyword arguments only from Python 3.12 on
_SHORT.maxlevel, _SHORT.maxlist, _SHORT.maxtuple, _SHORT.maxdict = 3, 6, 6, 4
_SHORT.maxstring, _SHORT.maxother, _SHORT.maxlong = 50, 50, 30


def _plain(value: object, depth: int = 0) -> object:
    """NumPy scalars and arrays as plain Python values, so messages read ``2.0``, not
    ``np.float64(2.0)``; only as deep as the message shows."""
    if hasattr(value, "tolist") and getattr(value, "size", 1) <= 64:
        return value.tolist()
    if hasattr(value, "shape") and hasattr(value, "dtype"):
        return f"<array of shape {tuple(value.shape)}>"
    if isinstance(value, (list, tuple)) and depth < 3:
        return [_plain(v, depth + 1) for v in value[:8]] + (["..."] if len(value) > 8 else [])
    if isinstance(value, (list, tuple)):
        return "[...]"
    return value


class ModelError(ModalDbError):
    """A structure that is well formed but cannot be analysed (e.g. a mechanism).

    Parameters
    ----------
    message
        What failed, one line.
    symptom
        ``"stiffness"``, ``"mass"`` or ``"scale"`` when the failure is one that a wrong number
        of the input causes: the command line then names the most likely field
        (:func:`modal_db.diagnose.likely_field`). None for a failure of topology.
    """

    def __init__(self, message: str, symptom: str | None = None):
        self.symptom = symptom
        super().__init__(message)


class ModeCountError(ModelError):
    """More modes asked for than the model (or a body of it) has elastic DOFs; the command
    that knows which field asked re-raises it as a ScenarioError (:func:`asking`)."""

    def __init__(self, count: int, available: int):
        self.count, self.available = count, available
        super().__init__(f"{count} elastic modes asked for, but the model has only "
                         f"{available} elastic DOFs; refine the mesh or ask for fewer modes")


@contextmanager
def asking(source: str | Path, field: str, per_body: bool = False):
    """Within it, a :class:`ModeCountError` names ``source`` and ``field`` (the scenario
    field or option that set the count)."""
    try:
        yield
    except ModeCountError as exc:
        what = "the body's" if per_body else "the model's"
        raise ScenarioError(source, field, f"at most {exc.available} modes ({what} elastic "
                            "DOFs; or a finer mesh)", exc.count) from None


class SolverError(ModelError):
    """The eigen-solver did not deliver what was asked (no convergence, bad residual)."""


class DatabaseError(ModalDbError):
    """A modal database file is unusable: not HDF5, another schema, another structure, corrupt.

    Parameters
    ----------
    source
        The database file (or the scenario it was checked against).
    expected
        What a usable file has, e.g. ``"schema version 1"``.
    got
        What was found, if anything (free text, shown as is).
    """

    def __init__(self, source: str | Path, expected: str, got: str | None = None):
        self.source = str(source)
        self.expected = expected
        self.got = got
        text = f"{self.source}: expected {expected}"
        if got is not None:
            text += f", got {got}"
        super().__init__(text)


class DatabaseIncomplete(DatabaseError):
    """A database file of this structure whose build has not finished (points or tracking
    missing): ``modal-db build`` resumes it. ``done`` and ``total`` count its points."""

    def __init__(self, source: str | Path, done: int, total: int):
        self.done, self.total = done, total
        super().__init__(source, "a complete database",
                         f"{done} of {total} points done (resume it with modal-db build)")


class StorageError(ModalDbError, OSError):
    """Writing a file failed: the disk is full, the device failed, the folder vanished.

    Raised before anything further is written: what the file held before the failed write
    (every point or output already flagged as there) is intact.

    Parameters
    ----------
    source
        The file being written.
    operation
        What was being written, e.g. ``"writing point 12"``.
    reason
        What went wrong, e.g. ``"no space left on device (needs about 41 kB, 12 kB free)"``.
    code
        The ``errno`` of the failure (``errno.ENOSPC``, ``errno.EIO``), if known.
    unclean
        True when the failure happened inside the HDF5 library, whose state is then
        unreliable: the command line ends the process without its exit handlers (HDF5's
        own crashes on a file it could not close).
    """

    def __init__(self, source: str | Path, operation: str, reason: str,
                 code: int | None = None, unclean: bool = False):
        self.source = str(source)
        self.operation = operation
        self.reason = reason
        self.unclean = unclean
        super().__init__(f"{_short_path(self.source)}: {operation}: {reason}")
        self.errno = code
