"""The front door: what `import modal_db` and `import maneuver` export, each function with a
numpydoc Parameters section naming every one of its parameters (as python-control's
docstring test does), and none with more than 10 parameters."""

from __future__ import annotations

import inspect
import re

import pytest

import maneuver
import modal_db

EXPORTS = [(pkg, name) for pkg in (modal_db, maneuver) for name in pkg.__all__
           if name != "__version__"]


def documented(doc: str) -> set[str]:
    """The parameter names a numpydoc Parameters section lists (``a, b : type`` lines)."""
    m = re.search(r"^\s*Parameters\n\s*-+\n(.*?)(?:^\s*[A-Z][a-z]+\n\s*-+\n|\Z)", doc,
                  flags=re.M | re.S)
    if not m:
        return set()
    names = set()
    for line in m.group(1).splitlines():
        head = re.match(r"^\s{0,8}([A-Za-z_][\w, ]*?)\s*(?::|$)", line)
        if head and not line.startswith(" " * 9):
            names |= {n.strip() for n in head.group(1).split(",") if n.strip()}
    return names


@pytest.mark.parametrize("pkg,name", EXPORTS, ids=[f"{p.__name__}.{n}" for p, n in EXPORTS])
def test_every_export_is_documented(pkg, name):
    obj = getattr(pkg, name)
    assert obj.__doc__, f"{pkg.__name__}.{name} has no docstring"
    if inspect.isfunction(obj):
        params = [p for p in inspect.signature(obj).parameters if p not in ("self",)]
        assert len(params) <= 10, f"{name}: {len(params)} parameters"
        missing = set(params) - documented(inspect.getdoc(obj))
        assert not missing, f"{pkg.__name__}.{name}: not in its Parameters section: {missing}"


def test_the_check_sees_an_undocumented_parameter():
    def f(a, b):
        """Do it.

        Parameters
        ----------
        a : int
            The first.
        """
    assert documented(inspect.getdoc(f)) == {"a"}
