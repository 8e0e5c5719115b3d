"""The project's exception hierarchy.

Every error a user can cause carries the file, the field path inside it and what was expected,
so that the command line can print one readable line and exit with status 2. Nothing here may
import the rest of the package.
"""

from __future__ import annotations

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
        text = f"{self.source}: {field}: expected {expected}"
        if got is not ScenarioError._MISSING:
            shown = repr(_plain(got))
            if len(shown) > 60:
                shown = shown[:57] + "..."
            text += f", got {shown}"
        super().__init__(text)


def _plain(value: object) -> object:
    """NumPy scalars and arrays as plain Python values, so messages read ``2.0``, not
    ``np.float64(2.0)``."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


class ModelError(ModalDbError):
    """A structure that is well formed but cannot be analysed (e.g. a mechanism)."""


class SolverError(ModalDbError):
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
