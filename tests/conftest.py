"""Shared helpers: scenarios built in memory from small dicts, so each test states its structure."""

from __future__ import annotations

import copy
import os
from pathlib import Path

# One BLAS thread per test process, set before NumPy loads its BLAS (and inherited by the
# CLI subprocesses the tests start): the tests' matrices are small (48 to a few thousand
# DOF), where OpenBLAS's second thread costs more in hand-offs than it computes, and
# `make test` runs two test processes on the two cores (pytest-xdist). Measured
# 2026-12-22 on this 2-core machine: the spacecraft's mid-cell orthonormality test 7.9 s
# of CPU with two threads, 2.5 s with one. Set only where not set: a run that exports its
# own value keeps it. (The database's worker processes are single-threaded already,
# modal_db/build.py.)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np
import pytest

from modal_db.assembly import assemble
from modal_db.modes import system_modes
from modal_db.scenario import parse_scenario
from modal_db.structure import build_structure

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"

#: Bad input must be refused promptly (issue 13): each case of the bad-input and fuzz
#: modules fails past this wall time. A guard against hangs, not a benchmark.
HANG_GUARD_S = 60.0


@pytest.fixture(autouse=True)
def _refused_promptly(request):
    import time

    name = request.module.__name__
    if not (name.startswith("test_bad_") or name == "test_fuzz"):
        yield
        return
    t0 = time.perf_counter()
    yield
    spent = time.perf_counter() - t0
    assert spent < HANG_GUARD_S, f"{request.node.name} took {spent:.0f} s (a hang?)"


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (`make test`: ``-n 2 --dist loadgroup``), keep what a module
    builds once on one worker, and start the longest tests first.

    Tests that share a module- or class-scoped fixture (a database built once, an engine
    run once) form one ``xdist_group``, so the fixture is built once and not once per
    worker. Tests marked ``slow`` move to the front, so that neither worker is left with
    a minute of work while the other has finished. (xdist sends the groups first, largest
    first, then the other tests in this order.) Without xdist nothing changes: moving a
    test out of its module would rebuild the module's fixtures."""
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        return
    parent: dict[str, str] = {}

    def root(key: str) -> str:
        while parent.setdefault(key, key) != key:
            key = parent[key]
        return key

    shared = {}
    for item in items:
        info = getattr(item, "_fixtureinfo", None)  # pytest's, stable since pytest 3
        if info is None:
            continue
        keys = [f"{item.module.__name__}::{name}" for name, defs in info.name2fixturedefs.items()
                if defs and defs[-1].scope in ("module", "class")]
        for key in keys[1:]:
            parent[root(key)] = root(keys[0])
        if keys:
            shared[item] = keys[0]
    for item, key in shared.items():
        item.add_marker(pytest.mark.xdist_group(root(key)))
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)  # stable


# A steel-like square section, 0.1 m side: E, rho, A, I.
E, RHO, A, I = 2.0e11, 7800.0, 0.01, 0.01**2 / 12.0


def beam_table(length=1.0, elements=20, **over) -> dict:
    t = {"type": "beam", "length": length, "area": A, "iy": I, "iz": I,
         "youngs_modulus": E, "poisson_ratio": 0.3, "density": RHO, "elements": elements,
         "theory": "euler-bernoulli"}
    t.update(over)
    return t


def cantilever(planar=True, base="clamped", point_masses=None, **beam) -> dict:
    d = {"base": {"type": base, "planar": planar},
         "bodies": {"B": beam_table(**beam)},
         "joints": {"root": {"type": "fixed", "parent": "base", "child": "B"}}}
    if point_masses:
        d["point_masses"] = point_masses
    return d


def structure_of(data: dict, name="test.toml"):
    scen = parse_scenario(copy.deepcopy(data), Path(name))
    return build_structure(scen)


def modes_of(data: dict, count: int, q=None):
    st = structure_of(data)
    q = st.scenario.q0 if q is None else np.asarray(q)
    asm = assemble(st, q)
    return st, asm, system_modes(asm, count)


@pytest.fixture
def write_toml(tmp_path):
    def _write(text: str, name: str = "bad.toml") -> Path:
        p = tmp_path / name
        p.write_text(text)
        return p
    return _write


@pytest.fixture(scope="module")
def two_link_arm(tmp_path_factory) -> Path:
    """A copy of the shipped two-link arm with its database built beside it
    (``two_link_arm.db.h5``), for the bad-input families that need a real run."""
    import shutil

    from modal_db.cli import main

    d = tmp_path_factory.mktemp("two_link_arm")
    scen = Path(shutil.copy(SCENARIOS / "two_link_arm.toml", d / "two_link_arm.toml"))
    assert main(["build", str(scen), "-q"]) == 0
    return scen
