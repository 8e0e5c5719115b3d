"""Public names of a package imported on first use (PEP 562), so that a command line starts
without the solvers' imports (a second on two cores) and a Ctrl-C while it starts is the
command's one line, not a traceback. One mechanism for both packages."""

from __future__ import annotations

import importlib


def lazy_getattr(package: str, names: dict[str, str], namespace: dict):
    """A module ``__getattr__`` for ``package``: ``names`` maps each public name to the
    submodule that defines it; the value found is stored in the package's ``namespace``
    (its ``globals()``), so that later lookups do not come back here.

    Parameters
    ----------
    package
        The package's ``__name__``.
    names
        Public name -> submodule (relative to the package).
    namespace
        The package's ``globals()``.
    """
    def __getattr__(name: str):
        if name not in names:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f".{names[name]}", package), name)
        namespace[name] = value
        return value
    return __getattr__
