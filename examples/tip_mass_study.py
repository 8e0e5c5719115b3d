"""A parameter study from one loaded scenario: a cantilever's first frequency against the mass
at its tip, beside the closed form of Euler-Bernoulli theory.

    .venv/bin/python examples/tip_mass_study.py

The scenario is built as a dictionary (no file) and changed in place for each tip mass, the
way a study varies one parameter. The closed form: with beam mass m = rho A L and tip mass M,
the clamped-free frequencies solve 1 + cos(b) cosh(b) + (M / m) b (cos(b) sinh(b) -
sin(b) cosh(b)) = 0, omega = b^2 sqrt(E I / (rho A L^4)) (e.g. Blevins, Formulas for Natural
Frequency and Mode Shape, Table 8-8). ``RATIOS``, ``OURS`` and ``EXACT`` (Hz) are computed on
import; tests/test_examples.py holds them to 1e-8 (2e-9 achieved with 40 elements).
"""

import copy
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from modal_db import assemble, build_structure, system_modes
from modal_db.scenario import parse_scenario

E, RHO, A, I, L = 70.0e9, 2700.0, 5.0e-4, 2.0e-7, 2.0
BEAM_MASS = RHO * A * L

BASE = {
    "scenario": {"name": "Cantilever with a tip mass"},
    "base": {"type": "clamped", "planar": True},
    "bodies": {
        "beam": {"type": "beam", "length": L, "area": A, "iy": I, "iz": I,
                 "youngs_modulus": E, "density": RHO, "elements": 40,
                 "theory": "euler-bernoulli"},
        "tip": {"type": "rigid", "mass": 1.0, "inertia": [0.0, 0.0, 0.0]},
    },
    "joints": {"root": {"type": "fixed", "parent": "base", "child": "beam"},
               "weld": {"type": "fixed", "parent": "beam", "child": "tip", "at": [L, 0, 0]}},
}


def first_frequency(tip_mass: float) -> float:
    data = copy.deepcopy(BASE)
    data["bodies"]["tip"]["mass"] = tip_mass
    scen = parse_scenario(data, Path("tip_mass_study.toml"))
    return float(system_modes(assemble(build_structure(scen), scen.q0), 1).omega[0]) / (
        2 * np.pi)


def closed_form(tip_mass: float) -> float:
    r = tip_mass / BEAM_MASS

    def f(b):
        return 1 + np.cos(b) * np.cosh(b) + r * b * (np.cos(b) * np.sinh(b)
                                                     - np.sin(b) * np.cosh(b))
    b = brentq(f, 0.1, 1.8751)  # the first root lies below the bare cantilever's 1.8751
    return b**2 * np.sqrt(E * I / (RHO * A * L**4)) / (2 * np.pi)


RATIOS = np.array([0.1, 0.5, 1.0, 2.0, 5.0])
OURS = np.array([first_frequency(r * BEAM_MASS) for r in RATIOS])
EXACT = np.array([closed_form(r * BEAM_MASS) for r in RATIOS])

if __name__ == "__main__":
    for r, f, g in zip(RATIOS, OURS, EXACT):
        print(f"tip mass {r:4.1f} x beam: f1 {f:.6f} Hz, closed form {g:.6f} Hz "
              f"({f / g - 1:+.2e})")
