"""What a warm ``maneuver run`` costs besides its integration: the viewer frames' node
displacements blended for all instants at once (modal_db.database.node_displacements, the
same sums as one instant at a time), and the optional packages a run does not load."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, SCENARIOS

from maneuver.scenario import load_scenario
from modal_db.build import build_database
from modal_db.database import (
    interpolate_node_shapes,
    node_displacements,
    node_shapes,
    open_database,
)


@pytest.fixture(scope="module")
def arm_with_shapes(tmp_path_factory):
    """The shipped two-link arm (a 2D grid, shoulder x elbow) with node shapes kept."""
    d = tmp_path_factory.mktemp("shapes")
    text = (SCENARIOS / "two_link_arm.toml").read_text()
    assert "[database]\nmodes = 4\n" in text
    path = d / "arm.toml"
    path.write_text(text.replace("[database]\nmodes = 4\n",
                                 "[database]\nmodes = 4\nnode_shapes = true\n", 1))
    build_database(path, d / "arm.db.h5", progress=False)
    return path, d / "arm.db.h5"


@pytest.mark.parametrize("orthonormal,cubic", [(False, True), (False, False), (True, False)])
def test_node_displacements_are_the_single_instant_blend(arm_with_shapes, orthonormal, cubic):
    path, db_path = arm_with_shapes
    db = open_database(db_path, load_scenario(path))
    shapes = node_shapes(db)
    rng = np.random.default_rng(7)
    n = 200
    q = np.tile(db.q[0], (n, 1))
    for d, c in enumerate(db.joint_index):
        q[:, c] = rng.uniform(db.axes[d].min(), db.axes[d].max(), n)
    q[:4] = db.q[:4]  # on grid points too (one corner of weight 1)
    eta = rng.standard_normal((n, db.modes))
    one = np.array([interpolate_node_shapes(db, shapes, q[i], orthonormal, cubic) @ eta[i]
                    for i in range(n)])
    many = node_displacements(db, shapes, q, eta, orthonormal, cubic)
    # The same products summed in another order: round-off (achieved 1.2-2.4e-16 of the
    # largest displacement here, 2.6e-16 on the unfold and the spacecraft's 7 x 5 grid).
    assert np.abs(many - one).max() <= 2e-15 * np.abs(one).max()


def test_a_run_loads_no_package_it_does_not_use(tmp_path):
    # A system-modes run of the shipped unfold, writing its results: neither the plotting,
    # the engine, the deck reader, the control toolbox nor dask is imported (each costs
    # 0.1-1 s at start-up; only the commands that need them load them).
    scen = tmp_path / "unfold.toml"
    scen.write_text((SCENARIOS / "l_beam_unfold.toml").read_text())
    build_database(scen, tmp_path / "unfold.db.h5", progress=False)
    code = ("import sys\nfrom maneuver.cli import main\n"
            f"assert main(['run', {str(scen)!r}, '-o', {str(tmp_path / 'r.h5')!r}]) == 0\n"
            "print(' '.join(sorted({m.split('.')[0] for m in sys.modules})))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True).stdout.split("\n")[-2].split()
    assert "numpy" in out and "h5py" in out  # what a run does use
    for unused in ("matplotlib", "dask", "exudyn", "pyNastran", "control"):
        assert unused not in out, unused
