"""A deck's element forces in Nastran's own convention (CBAR / CBEAM: M1, M2, V1, V2, axial
force, torque per end; :func:`modal_db.section_forces.nastran_element_forces`), against a
published MSC Nastran f06 by hand, and in the results of a run."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
from helpers import nastran_card as card
from helpers import write_deck

from maneuver.results import read_results, write_results
from maneuver.run import run_slew
from maneuver.scenario import load_scenario
from modal_db.build import build_database
from modal_db.section_forces import element_section_forces, nastran_element_forces
from modal_db.structure import build_structure

# pyNastran's models/sol_101_elements/static_solid_shell_bar.f06 (MSC Nastran 2005.1, run
# 2014-02-26 by S. Doyle, github.com/SteveDoyle2/pyNastran): CBAR 13 from GRID 15 (0, 1, -1)
# to GRID 19 (0, 1, -2), orientation vector (0, 1, 0), PBAR A = 0.25, I1 = I2 = 0.0052083,
# J = 0.0088021, MAT1 E = 2.9e7, G = 1.1e7; GRID 19 clamped. The f06's DISPLACEMENT VECTOR
# row of GRID 15 (T1 T2 T3 R1 R2 R3, basic axes) and its FORCES IN BAR ELEMENTS row (M1a,
# M2a, M1b, M2b, V1, V2, axial force, torque).
F06_U15 = np.array([-6.259837e-05, -3.342489e-05, 3.434617e-04, 4.202484e-05, -1.295211e-04,
                    1.007489e-06])
F06_CBAR13 = np.array([4.901266e+00, -2.152240e+01, -1.759619e+01, -1.760350e+01,
                       2.249746e+01, -3.918899e+00, 2.490097e+03, 9.754824e-02])
# The same f06: CBEAM 12 from GRID 14 (0, 0, -1) to GRID 18 (0, 0, -2), orientation (0, 1, 0),
# its end-B station (GRID 18: M1, M2, V1, V2, axial force, torque) and GRID 18's SPC forces
# (T1 T2 T3 R1 R2 R3, basic axes: the forces the element applies to the clamped grid's
# support, i.e. the element's end-B nodal forces).
F06_CBEAM12_B = np.array([2.200724e+01, -2.438155e+01, -2.249746e+01, 3.918899e+00,
                          2.551888e+03, 2.116731e+00])
F06_SPC18 = np.array([3.918899e+00, -2.249746e+01, -2.551888e+03, 2.200724e+01, 2.438155e+01,
                      -2.116731e+00])


def _bar_scenario(tmp_path: Path, extra: str = "") -> Path:
    write_deck(tmp_path / "bar.bdf", [
        card("GRID", 15, None, 0.0, 1.0, -1.0), card("GRID", 19, None, 0.0, 1.0, -2.0),
        card("CBAR", 13, 1, 15, 19, 0.0, 1.0, 0.0),
        card("PBAR", 1, 1, 0.25, 0.0052083, 0.0052083, 0.0088021),
        card("MAT1", 1, 2.9e7, 1.1e7, 0.32, 0.283)])
    path = tmp_path / "s.toml"
    path.write_text('[base]\ntype = "clamped"\n\n[analysis]\nmodes = 2\n\n'
                    '[bodies.B]\ntype = "nastran"\nfile = "bar.bdf"\nunits = "SI"\n'
                    'root_grid = 19\n\n' + extra)
    return path


def test_cbar_forces_of_the_f06_displacements_are_the_f06_forces(tmp_path):
    """The f06's own displacement of GRID 15 (GRID 19 clamped) through our CBAR's stiffness
    and the convention of :func:`nastran_element_forces` give the f06's FORCES IN BAR
    ELEMENTS row: all eight values within 6.9e-6 of each (V2's 3.9 is the difference of two
    terms 30 times larger, each from a 7-digit displacement: 5e-7 x 30 = 1.5e-5); bound
    2e-5 of each value."""
    path = _bar_scenario(tmp_path, '[joints.root]\ntype = "fixed"\nparent = "base"\n'
                                   'child = "B"\n')
    st = build_structure(load_scenario(path))
    mesh = st.meshes["B"]
    # The body frame sits at the root grid, deck axes: GRID 15 is at (0, 0, 1).
    a = int(np.argmin(np.linalg.norm(mesh.nodes - [0.0, 0.0, 1.0], axis=1)))
    assert mesh.elements.tolist() == [[a, 1 - a]]  # end 1 is GA
    xb = np.zeros((6 * st.n_nodes, 1))
    xb[6 * a:6 * a + 6, 0] = F06_U15
    n = nastran_element_forces(element_section_forces(st, xb)[0, :, :, 0])
    row = np.array([n[0, 0], n[0, 1], n[1, 0], n[1, 1], n[0, 2], n[0, 3], n[0, 4], n[0, 5]])
    assert np.all(np.abs(row - F06_CBAR13) <= 2e-5 * np.abs(F06_CBAR13))
    # The f06 prints one shear and axial force per bar: the same at end B (no bar load).
    assert np.allclose(n[1, 2:], n[0, 2:], rtol=1e-12)


def test_the_convention_holds_for_the_f06s_cbeam_station():
    """The convention from the other side, with the f06's numbers alone: a CBEAM's end-B
    station equals its end-B nodal forces (GRID 18's SPC forces) in element axes (x = -Z,
    y = Y, z = X) as M1 = M_z, M2 = -M_y, V1 = V_y, V2 = V_z, F = N, T = M_x, the nodal
    forces at end B being our resultants there. Exact to the f06's digits (bound 1e-6 of
    each)."""
    axes = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])  # rows x, y, z
    f, m = axes @ F06_SPC18[:3], axes @ F06_SPC18[3:]
    ours = np.array([[0.0] * 6, [f[0], f[1], f[2], m[0], m[1], m[2]]])  # end B only
    got = nastran_element_forces(ours)[1]
    assert np.all(np.abs(got - F06_CBEAM12_B) <= 1e-6 * np.abs(F06_CBEAM12_B))


@pytest.fixture(scope="module")
def bar_run(tmp_path_factory):
    """The f06's bar as a cantilever (root GRID 19 on a locked revolute joint) with a tip
    load P along the element's y at GRID 15, ramped in 0.01 s and held, heavily damped
    (zeta = 0.99), run by system modes with section forces."""
    d = tmp_path_factory.mktemp("nastran_bar")
    ramp = ('type = "ramp"\npeak = 100.0\nrise_time = 0.01\nafter = "hold"\n')
    path = _bar_scenario(d, '[joints.root]\ntype = "revolute"\nparent = "base"\n'
                            'child = "B"\naxis = [0.0, 0.0, 1.0]\n\n'
                            '[points.tip]\nbody = "B"\nat = [0.0, 0.0, 1.0]\n\n'
                            '[loads.P]\npoint = "tip"\ndirection = [0.0, 1.0, 0.0]\n\n'
                            f'[loads.P.profile]\n{ramp}\n'
                            '[database]\nmodes = 1\nguard = 2\nsection_forces = true\n\n'
                            '[slew]\nduration = 0.5\nloads = ["P"]\nmodel = "quasistatic"\n'
                            'damping_ratio = 0.99\n')
    db = build_database(path, progress=False).path
    return run_slew(load_scenario(path), db_path=str(db), fps=None)


def test_a_run_writes_the_deck_bodys_forces_in_nastrans_convention(bar_run, tmp_path):
    """/outputs/B/nastran_element_forces (nt, e, 2, 6): at the end of the held load the
    static cantilever by hand in Nastran's signs: end A (the loaded free end) M1 = 0, end B
    (the clamp) M1 = P L (the support's moment on the bar about +z: the load's about B is
    (GRID 15 - GRID 19) x P y = -P L z), V1 = -P (the part beyond pulls the loaded end back),
    the rest 0. Achieved 4e-16 of P L; bound 1e-12 (round-off: mode acceleration is exact
    for the static part, and the transient, at zeta = 0.99, has died out)."""
    P, L = 100.0, 1.0
    write_results(tmp_path / "r.h5", bar_run)
    assert read_results(tmp_path / "r.h5").sections["B"].nastran
    with h5py.File(tmp_path / "r.h5") as f:
        ds = f["outputs/B/nastran_element_forces"]
        assert ds.attrs["components"] == "M1 M2 V1 V2 F T"
        last = ds[-1, 0]  # (2 ends, 6)
    want = np.zeros((2, 6))
    want[1, 0] = P * L
    want[:, 2] = -P
    print(f"nastran bar run: {np.abs(last - want).max() / (P * L):.2e} of P L")
    assert np.abs(last - want).max() <= 1e-12 * P * L
