"""Typed reading of nested TOML tables with errors that name the file and the field path.

Every accessor takes the table, the key and the dotted path of the table, and raises
:class:`~modal_db.errors.ScenarioError` with what was expected. No physics here.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .errors import ScenarioError

_MISSING = object()

# Size limits, checked before anything is allocated (a one-line refusal, not a MemoryError):
# far above any model this tool
# can analyse in reasonable time on one machine, far below an allocation that fails.
#: elements of one beam body, and bays x elements per member of one lattice
MAX_ELEMENTS = 100_000
#: mode counts ([analysis] modes, [database] modes + guard, component modes per body)
MAX_MODES = 10_000
#: points on one database axis, and in the whole grid
MAX_AXIS_POINTS = 100_000
MAX_GRID_POINTS = 1_000_000
#: time samples of one slew or study case
MAX_TIME_SAMPLES = 20_000_000
#: MB (10^6 bytes) of one file a body reads (a matrix file, a node table, a DOF map; a deck
#: with its INCLUDEs counted together), checked on the file's size before it is opened;
#: ``[files] max_mb`` raises it. A Matrix Market stiffness of a shell model at the node
#: limit (100,000 nodes, some 16 million stored entries of about 45 characters) is about
#: 700 MB, and scipy reads 300 MB a second (measured here); a deck at the card limit is
#: some 30 MB (two 81-character lines a card) plus its comments. A larger file is a wrong
#: one (a results file, a log, a disk image).
MAX_FILE_MB = 1000.0
#: Cards of one deck, counted on their first lines before pyNastran parses any (its parse is
#: the slow part: 40,000 GRIDs and CBARs read in 3.2 s here); ``[files] max_cards`` raises
#: it. A beam body's element limit plus a grid for each element, about 16 s of reading.
MAX_DECK_CARDS = 2 * MAX_ELEMENTS


class Reader:
    """Validating accessor bound to one source file.

    Parameters
    ----------
    source
        The file the tables come from; quoted in every error.
    allow_outside
        Whether files it names may lie outside its folder (a scenario's ``[files]
        allow_outside = true``); see :meth:`local_file`.
    """

    def __init__(self, source: str | Path, allow_outside: bool = False):
        self.source = str(source)
        self.allow_outside = allow_outside
        self.max_mb = MAX_FILE_MB
        self.max_cards = MAX_DECK_CARDS

    def fail(self, field: str, expected: str,
             got: object = ScenarioError._MISSING) -> ScenarioError:
        """Build (not raise) the error for ``field``."""
        return ScenarioError(self.source, field, expected, got)

    @staticmethod
    def join(path: str, key: str) -> str:
        return f"{path}.{key}" if path else key

    def table(self, parent: Mapping, key: str, path: str, required: bool = False) -> Mapping:
        value = parent.get(key, _MISSING)
        field = self.join(path, key)
        if value is _MISSING:
            if required:
                raise self.fail(field, "a table")
            return {}
        if not isinstance(value, Mapping):
            raise self.fail(field, "a table", value)
        return value

    def known(self, tbl: Mapping, path: str, allowed: Sequence[str]) -> None:
        """Reject keys not in ``allowed``: a typo must not be silently ignored."""
        for key in tbl:
            if key not in allowed:
                close = difflib.get_close_matches(str(key), list(allowed), n=1)
                what = (f"a known field (did you mean {close[0]!r}?)" if close else
                        "one of the fields " + ", ".join(sorted(allowed)))
                raise self.fail(self.join(path, key), what, key)

    def number(
        self,
        tbl: Mapping,
        key: str,
        path: str,
        default: Any = _MISSING,
        positive: bool = False,
        nonnegative: bool = False,
        unit: str = "",
    ) -> float:
        field = self.join(path, key)
        what = "a positive number" if positive else (
            "a non-negative number" if nonnegative else "a number")
        if unit:
            what += f" ({unit})"
        value = tbl.get(key, _MISSING)
        if value is _MISSING:
            if default is _MISSING:
                raise self.fail(field, what + "; the field is missing")
            return default
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(field, what, value)
        value = float(value)
        if not math.isfinite(value):
            raise self.fail(field, what, value)
        if positive and value <= 0:
            raise self.fail(field, what, value)
        if nonnegative and value < 0:
            raise self.fail(field, what, value)
        return value

    def ratio(self, tbl: Mapping, key: str, path: str, default: Any = _MISSING) -> float:
        """A number in [0, 1), such as a damping ratio (negative: "a non-negative number";
        1 or more: "a ratio in [0, 1)")."""
        value = self.number(tbl, key, path, default=default, nonnegative=True)
        if value >= 1.0:
            raise self.fail(self.join(path, key), "a ratio in [0, 1)", value)
        return value

    def integer(self, tbl: Mapping, key: str, path: str, default: Any = _MISSING,
                minimum: int | None = None, maximum: int | None = None) -> int:
        field = self.join(path, key)
        what = "an integer" + (f" >= {minimum}" if minimum is not None else "")
        if maximum is not None:
            what += (" and" if minimum is not None else "") + f" <= {maximum:,}"
        value = tbl.get(key, _MISSING)
        if value is _MISSING:
            if default is _MISSING:
                raise self.fail(field, what + "; the field is missing")
            return default
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(field, what, value)
        if (minimum is not None and value < minimum) or (maximum is not None
                                                          and value > maximum):
            raise self.fail(field, what, value)
        return int(value)

    def string(self, tbl: Mapping, key: str, path: str, default: Any = _MISSING,
               choices: Sequence[str] | None = None) -> str:
        field = self.join(path, key)
        what = ("one of " + ", ".join(repr(c) for c in choices)) if choices else "a string"
        value = tbl.get(key, _MISSING)
        if value is _MISSING:
            if default is _MISSING:
                raise self.fail(field, what + "; the field is missing")
            return default
        if not isinstance(value, str) or (choices is not None and value not in choices):
            raise self.fail(field, what, value)
        return value

    def boolean(self, tbl: Mapping, key: str, path: str, default: bool) -> bool:
        value = tbl.get(key, default)
        if not isinstance(value, bool):
            raise self.fail(self.join(path, key), "true or false", value)
        return value

    def local_file(self, tbl: Mapping, key: str, path: str, folder: Path) -> Path:
        """The file ``tbl[key]`` names, relative to ``folder``, refused unless it lies inside
        ``folder`` after symlinks are followed (or :attr:`allow_outside` is set).

        A scenario handed over by someone else must not make the program read, and quote in
        its messages, a file such as ``/etc/passwd`` or ``/proc/self/environ``.
        """
        name = self.string(tbl, key, path)
        target = folder / name
        if not self.allow_outside and not inside(target, folder):
            raise self.fail(self.join(path, key), OUTSIDE, shown_path(target))
        return target

    def sized(self, target: Path, field: str) -> None:
        """``target`` (the file of ``field``) refused above :attr:`max_mb` from its size on
        disk, before it is opened: the cost of reading a file grows with its size, and a
        file far past any model is the wrong file."""
        size = target.stat().st_size
        if size > self.max_mb * 1e6:
            raise self.fail(field, f"at most {self.max_mb:,g} MB to read ([files] max_mb "
                            "raises the limit)", f"{shown_size(size)} ({target.name})")

    def vector(self, tbl: Mapping, key: str, path: str, n: int = 3, default: Any = _MISSING,
               nonzero: bool = False, unit: str = "") -> tuple[float, ...]:
        field = self.join(path, key)
        what = f"a list of {n} numbers" + (f" ({unit})" if unit else "")
        if nonzero:
            what += ", not all zero"
        value = tbl.get(key, _MISSING)
        if value is _MISSING:
            if default is _MISSING:
                raise self.fail(field, what + "; the field is missing")
            return default
        if (not isinstance(value, list) or len(value) != n or any(
                isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                for v in value)):
            raise self.fail(field, what, value)
        out = tuple(float(v) for v in value)
        if nonzero and not any(out):
            raise self.fail(field, what, value)
        return out

    def number_list(self, tbl: Mapping, key: str, path: str, positive: bool = False,
                    default: Any = _MISSING) -> tuple[float, ...]:
        field = self.join(path, key)
        what = "a list of " + ("positive " if positive else "") + "numbers"
        value = tbl.get(key, _MISSING)
        if value is _MISSING:
            if default is _MISSING:
                raise self.fail(field, what + "; the field is missing")
            return default
        if not isinstance(value, list) or any(
                isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                for v in value):
            raise self.fail(field, what, value)
        if positive and any(v <= 0 for v in value):
            raise self.fail(field, what, value)
        return tuple(float(v) for v in value)


#: What a refused path was expected to be (a scenario's and a deck's messages alike).
OUTSIDE = ("a file inside the scenario's folder, symlinks followed (or [files] "
           "allow_outside = true)")


def inside(path: Path, folder: Path) -> bool:
    """Whether ``path`` lies in ``folder`` once both are resolved (symlinks followed)."""
    try:
        return path.resolve().is_relative_to(folder.resolve())
    except (OSError, RuntimeError):  # a symlink loop: not a file we can vouch for
        return False


def shown_size(size: float) -> str:
    """A file size for a message: MB (10^6 bytes) to one decimal, bytes below 1 MB."""
    return f"{size / 1e6:,.1f} MB" if size >= 1e6 else f"{int(size):,} bytes"


def shown_path(path: Path, limit: int = 55) -> str:
    """``path`` for a message, its start cut so that the file's own name stays visible."""
    text = str(path)
    return text if len(text) <= limit else "..." + text[-(limit - 3):]


def excerpt(text: str, limit: int = 80, quoted: bool = True) -> str:
    """The first line of a library's message about a file, cut to ``limit`` characters, its
    control characters shown as ``?`` (a terminal must not obey them); with ``quoted=False``
    the quoted literals (where a parser repeats the file's own text) become ``'...'``."""
    first = (text.strip().splitlines() or [""])[0]
    if not quoted:
        first = re.sub(r"'[^']*'|\"[^\"]*\"", "'...'", first)
    first = "".join(c if c.isprintable() else "?" for c in first)
    return first if len(first) <= limit else first[:limit - 3] + "..."


def check_name(rd: Reader, path: str, name: str) -> None:
    """A body, joint, point, mass or load name: it names HDF5 groups and files (a point's
    CSV), so it is non-empty, has no path separator, no control character (NUL included)
    and is not ``.`` or ``..``. The error names the table ``path`` and shows the name by its
    repr, so that nothing unprintable reaches the terminal."""
    if (not name or name in (".", "..") or "/" in name or "\\" in name
            or any(ord(c) < 32 or ord(c) == 127 for c in name)):
        raise rd.fail(path, "names that are not empty, '.' or '..', with no '/' or '\\' "
                      "and no control characters (they name files and HDF5 groups)", name)
