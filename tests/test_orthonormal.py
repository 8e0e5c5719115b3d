"""The interpolated modes are mass-orthonormal at every mid-cell of every shipped database
(issue 12, item 3).

Independent of the code under test: each grid point's full shapes are read from the file,
turned into body axes with the body rotations assembled at that point, blended by hand with
the cell's multilinear weights and weighed by the body-axes mass matrix L^T M_full L,
assembled here. The correction S (:func:`modal_db.database.gram_correction`) is computed from
the stored overlaps alone, without the shapes; the test checks that the basis the integrator
stands for, Phi S, has S Phi^T M Phi S = I at each cell's centre, where a cell's corners are
farthest apart.
"""

from __future__ import annotations

import itertools
import re
import shutil

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import SCENARIOS

from maneuver.scenario import load_scenario
from modal_db.assembly import assemble
from modal_db.build import build_database
from modal_db.database import full_shapes, gram_correction, locate_many, open_database
from modal_db.reduced import body_frame_shapes
from modal_db.structure import build_structure

#: Every shipped scenario with a grid of more than one point.
SHIPPED = ["l_beam_unfold", "two_link_arm", "arm_3d_slew", "spacecraft_array_slew",
           "lattice_boom_slew", "nastran_boom_unfold", "matrices_panel_drive"]

#: The issue's bound. Achieved: 4e-15 on grids of one axis and where one axis only turns
#: the structure rigidly (the corners' overlaps give the Gram matrix exactly); 5.1e-4 on the
#: spacecraft, whose 10 deg cells see mode 6 leave the tracked set (overlap 0.06 across a
#: cell's diagonal), where the diagonal's overlap is a product through the guard modes.
BOUND = 1e-3


def _mid_cells(db):
    """The centre q of every cell of the grid, with the cell's corners and weights."""
    for lo in itertools.product(*[range(max(1, len(a) - 1)) for a in db.axes]):
        q = db.q[np.ravel_multi_index(lo, db.shape)].copy()
        for d, (c, ax) in enumerate(zip(db.joint_index, db.axes)):
            if len(ax) > 1:
                q[c] = 0.5 * (ax[lo[d]] + ax[lo[d] + 1])
        _, _, corners, w = locate_many(db, q[None])
        yield q, corners, w


@pytest.mark.parametrize("name", SHIPPED)
def test_interpolated_modes_are_mass_orthonormal_at_every_mid_cell(tmp_path, name):
    text = (SCENARIOS / f"{name}.toml").read_text()
    text = re.sub(r"\[database\]\n", "[database]\nfull_shapes = true\n", text, count=1)
    path = tmp_path / f"{name}.toml"
    path.write_text(text.replace("node_shapes = true\n", ""))
    for files in ("nastran", "matrices"):  # what a deck or a matrices body reads
        if (SCENARIOS / files).is_dir():
            shutil.copytree(SCENARIOS / files, tmp_path / files)
    build_database(path, tmp_path / "db.h5", progress=False)
    scen = load_scenario(path)
    st = build_structure(scen)
    db = open_database(tmp_path / "db.h5", scen)
    X = [body_frame_shapes(st, assemble(st, db.q[p]), full_shapes(db, p))[0]
         for p in range(len(db.q))]
    asm = assemble(st, db.q[0])
    names = list(st.meshes)
    R = [asm.body_rotation[names[b]] for b in asm.node_body]
    L = sp.block_diag([sp.block_diag([r, r]) for r in R]).tocsr()
    M_body = (L.T @ asm.M_full @ L).tocsr()
    eye = np.eye(db.modes)
    before, after = 0.0, 0.0
    for _, corners, w in _mid_cells(db):
        phi = sum(w[0, j] * X[corners[0, j]] for j in range(corners.shape[1]) if w[0, j] > 0)
        G = phi.T @ (M_body @ phi)
        S = gram_correction(db, corners, w)[0]
        before = max(before, np.abs(G - eye).max())
        after = max(after, np.abs(S @ G @ S - eye).max())
    assert after <= BOUND, f"{name}: max |S Phi^T M Phi S - I| = {after:.2e}"
    if name in ("l_beam_unfold", "two_link_arm", "spacecraft_array_slew"):
        # Plain interpolation is far from it there (6 %, 9 %, 50 %): the test can fail.
        assert before > 0.05


@pytest.mark.slow
def test_orthonormal_basis_against_direct_on_the_stiff_unfold(tmp_path):
    """The measurement behind the default (docs/slews-and-sweeps.md, "The interpolated
    basis"): on the case-3 unfold in 10 s, whose modes 3 and 4 veer next to the straight
    beam (4.4 % of their mass lost at mid-edge), the blended basis is 0.23 % of the peak from
    `direct` (the same equations without interpolation) and the orthonormal one 0.40 %.
    Bounds 1.3x the achieved figures, and the orthonormal one's floor, so that the
    documented ranking holds both ways."""
    import sys

    from maneuver.results import elastic_difference
    from maneuver.run import run_slew
    sys.path.insert(0, str(SCENARIOS.parent / "tests"))
    from unfold_sweep import unfold_variant
    quiet = dict(log=lambda m: None, fps=None)
    scen = load_scenario(unfold_variant(tmp_path, 10.0, 3))
    build_database(scen.path, tmp_path / "db.h5", progress=False)
    ref = run_slew(scen, "direct", **quiet)
    blended = elastic_difference(run_slew(scen, "system-modes", str(tmp_path / "db.h5"),
                                          **quiet), ref, "tip")
    text = scen.path.read_text().replace("[slew]\n", "[slew]\nbasis = \"orthonormal\"\n", 1)
    ortho_path = tmp_path / "ortho.toml"
    ortho_path.write_text(text)
    ortho = elastic_difference(run_slew(load_scenario(ortho_path), "system-modes",
                                        str(tmp_path / "db.h5"), **quiet), ref, "tip")
    assert blended <= 0.0030
    assert 0.0030 < ortho <= 0.0052
