"""Shared helpers: scenarios built in memory from small dicts, so each test states its structure."""

from __future__ import annotations

import copy
from pathlib import Path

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
