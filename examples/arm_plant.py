"""The two-link arm's modal database as a python-control plant at one configuration, its poles
beside an eigen-solve of the assembled K and M that does not go through the database.

    .venv/bin/python examples/arm_plant.py

Builds the database of scenarios/two_link_arm.toml (in a temporary folder), takes the plant
at shoulder = 30 deg, elbow = 60 deg (a grid point: the data there are the stored ones) with
2 % modal damping, and compares the poles' natural frequencies with scipy.linalg.eigh of the
dense K(q), M(q). ``POLE_HZ`` and ``DENSE_HZ`` are computed on import;
tests/test_examples.py holds them to 1e-8.
"""

import shutil
import tempfile
from pathlib import Path

import control
import numpy as np
import scipy.linalg

from modal_db import assemble, build_structure, load_scenario
from modal_db.build import build_database
from modal_db.database import open_database
from modal_db.statespace import plant_at, to_control

ROOT = Path(__file__).resolve().parents[1]


def poles_and_dense() -> tuple[np.ndarray, np.ndarray]:
    with tempfile.TemporaryDirectory() as d:
        p = Path(shutil.copy(ROOT / "scenarios" / "two_link_arm.toml", Path(d) / "arm.toml"))
        # A build this small runs in this process (no worker pool to start).
        build_database(p, Path(d) / "arm.db.h5", progress=False)
        scen = load_scenario(p)
        db = open_database(Path(d) / "arm.db.h5", scen)
        q = np.radians([30.0, 60.0])
        sys = to_control(plant_at(db, q, 0.02, tuple(j.name for j in scen.movable), False))
        poles = control.poles(sys)
        wn = np.sort(np.abs(poles[poles.imag > 0]))  # |p| = omega_n for modal damping
        asm = assemble(build_structure(scen), q)
        lam = scipy.linalg.eigh(asm.K.toarray(), asm.M.toarray(), eigvals_only=True)
        return wn / (2 * np.pi), np.sqrt(lam[:len(wn)]) / (2 * np.pi)


POLE_HZ, DENSE_HZ = poles_and_dense()

if __name__ == "__main__":
    for f, g in zip(POLE_HZ, DENSE_HZ):
        print(f"pole {f:10.4f} Hz   dense eigh {g:10.4f} Hz")
