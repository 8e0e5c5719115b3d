"""Exported matrices as bodies (issue 14, item 2).

* A body's own K and M (``modal_db.bodies.body_matrices``, free-free, body axes) written to
  Matrix Market or an OP4 file and read back as a ``type = "matrices"`` body: the structure's
  system modes are the original's to round-off, and so is a slew (``maneuver run``).
* A truss panel whose nodes have translations only (the DOF map lists no rotations: they are
  eliminated), held at a hub node with six DOFs: against scipy.linalg.eigh of the files'
  own K and M with the hub's DOFs removed.
* Files in mm-t-s against the same files in SI.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.io
import scipy.linalg as sla
import scipy.sparse as sp

from maneuver.cli import main as maneuver
from maneuver.scenario import load_scenario
from modal_db.assembly import assemble
from modal_db.bodies import body_matrices
from modal_db.modes import system_modes
from modal_db.structure import build_structure

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"


def export_body(scenario: Path, body: str, folder: Path, fmt: str = "mtx") -> str:
    """Write ``body``'s own K, M (body axes, 6 DOFs a node, SI), node table and DOF map into
    ``folder``; return the TOML table of the matrices body that reads them."""
    st = build_structure(load_scenario(scenario))
    mesh = st.meshes[body]
    K, M = body_matrices(mesh, np.eye(3))
    names = {}
    if fmt == "mtx":
        for key, A in (("stiffness", K), ("mass", M)):
            scipy.io.mmwrite(folder / f"{body}_{key[0]}.mtx", sp.coo_matrix(A),
                             symmetry="symmetric", precision=17)
            names[key] = f'"{body}_{key[0]}.mtx"'
        extra = ""
    else:
        import logging

        from pyNastran.op4.op4 import OP4
        log = logging.getLogger("test_matrices.op4")
        log.addHandler(logging.NullHandler())
        log.propagate = False
        OP4(log=log).write_op4(str(folder / f"{body}.op4"),
                               {"KAA": (6, K.toarray()), "MAA": (6, M.toarray())},
                               is_binary=False)
        names = {"stiffness": f'"{body}.op4"', "mass": f'"{body}.op4"'}
        extra = 'stiffness_matrix = "KAA"\nmass_matrix = "MAA"\n'
    with open(folder / f"{body}_nodes.txt", "w") as f:
        f.write("# node x y z\n")
        for i, x in enumerate(mesh.nodes):
            f.write(f"{i + 1} {float(x[0])!r} {float(x[1])!r} {float(x[2])!r}\n")
    with open(folder / f"{body}_dofs.txt", "w") as f:
        f.write("# node component\n")
        labels = ("UX", "UY", "UZ", "ROTX", "ROTY", "ROTZ")
        for i in range(mesh.n_nodes):
            for c in range(6):
                f.write(f"{i + 1}, {labels[c] if i % 2 else c + 1}\n")  # both forms
    return (f'[bodies.{body}]\ntype = "matrices"\nstiffness = {names["stiffness"]}\n'
            f'mass = {names["mass"]}\n{extra}nodes = "{body}_nodes.txt"\n'
            f'dof_map = "{body}_dofs.txt"\nroot_node = 1\nunits = "SI"\n')


def replace_body(text: str, body: str, table: str) -> str:
    """The scenario text with the ``[bodies.<body>]`` table replaced by ``table``."""
    i = text.index(f"[bodies.{body}]")
    j = text.index("\n[", i + 1)
    return text[:i] + table + text[j:]


def scenario_with_matrices(tmp_path: Path, name: str, body: str, **kw) -> tuple[Path, Path]:
    src = SCENARIOS / name
    orig = tmp_path / name
    orig.write_text(src.read_text())
    table = export_body(orig, body, tmp_path, **kw)
    new = tmp_path / ("mm_" + name)
    new.write_text(replace_body(src.read_text(), body, table))
    return orig, new


def worst_difference(a: Path, b: Path, configs, count: int) -> float:
    """Largest relative frequency difference, and largest difference of the sign-aligned
    mass-normalised shapes relative to their largest entry, over the configurations."""
    sa, sb = build_structure(load_scenario(a)), build_structure(load_scenario(b))
    worst = 0.0
    for q in configs:
        ma = system_modes(assemble(sa, np.radians(q)), count)
        mb = system_modes(assemble(sb, np.radians(q)), count)
        worst = max(worst, float(np.max(np.abs(mb.frequencies_hz / ma.frequencies_hz - 1))))
        s = np.sign(np.sum(ma.shapes * mb.shapes, axis=0))
        worst = max(worst, float(np.abs(mb.shapes * s - ma.shapes).max()
                                 / np.abs(ma.shapes).max()))
    return worst


@pytest.mark.parametrize("name, body, fmt, configs", [
    ("l_beam_unfold.toml", "B2", "mtx", [(90.0,), (45.0,), (0.0,)]),
    ("arm_3d_slew.toml", "link2", "mtx", [(0.0, 0.0), (30.0, -45.0), (-60.0, 80.0)]),
    ("arm_3d_slew.toml", "link2", "op4", [(0.0, 0.0), (30.0, -45.0)]),
])
def test_own_matrices_reproduce_the_system_modes(tmp_path, name, body, fmt, configs):
    """A body's own K and M, exported and read back, in place of the body: the same system
    modes (frequencies and shapes; the DOFs are the same, in the same order). Bound 1e-9 (the
    issue asks 1e-8): the files hold 17 digits; the planar unfold gives the very same matrix
    entries (0 seen), the 3D arm differs by round-off amplified as in test_nastran's
    comparison with TOML beams (6e-11 seen)."""
    if fmt == "op4":
        pytest.importorskip("pyNastran")
    orig, new = scenario_with_matrices(tmp_path, name, body, fmt=fmt)
    d = worst_difference(orig, new, configs, 6)
    print(f"{name}, {body} as {fmt} matrices: worst difference {d:.2e}")
    assert d < 1e-9


def test_own_matrices_reproduce_the_slew(tmp_path):
    """``maneuver run`` of the unfold with B2 as its own exported matrices against the
    unfold itself: every output point's elastic displacement and the joint torque, max
    |difference| / peak. Bound 1e-10: each builds its own database from the same matrix
    entries, summed in the same order (0 seen; the issue asks that the slew be reproduced).
    Linear outputs and the quasistatic model in both: exported matrices hold no elements, so
    B2's foreshortening and geometric stiffness are not known to the matrices run
    (docs/slew-simulation.md; its default model is the quasistatic one)."""
    orig, new = scenario_with_matrices(tmp_path, "l_beam_unfold.toml", "B2")
    for scen in (orig, new):
        text = Path(scen).read_text()
        Path(scen).write_text(text.replace("[slew]\n", "[slew]\nkinematics = \"linear\"\n"
                                           "model = \"quasistatic\"\n", 1))
    for scen, out in ((orig, "a.h5"), (new, "b.h5")):
        assert maneuver(["run", str(scen), "-o", str(tmp_path / out), "--fps", "0"]) == 0
    worst = 0.0
    with h5py.File(tmp_path / "a.h5") as fa, h5py.File(tmp_path / "b.h5") as fb:
        for p in (p for p in fa["outputs"] if "elastic_displacement" in fa["outputs"][p]):
            a = fa["outputs"][p]["elastic_displacement"][()]
            b = fb["outputs"][p]["elastic_displacement"][()]
            worst = max(worst, float(np.abs(b - a).max() / np.abs(a).max()))
        a, b = fa["joint_torque"][()], fb["joint_torque"][()]
        worst = max(worst, float(np.abs(b - a).max() / np.abs(a).max()))
    print(f"unfold with B2 as matrices, slew against the original: {worst:.2e}")
    assert worst < 1e-10


def truss_panel(folder: Path, units=(1.0, 1.0, 1.0)) -> tuple[sp.csr_matrix, sp.csr_matrix,
                                                                 np.ndarray]:
    """A double-layer truss panel (a 4 x 4 top grid at x = 0 with chords and both diagonals
    of every cell, a 3 x 3 bottom grid at the cell centres, x = -0.15, with chords, webs from
    each bottom node to its four top nodes: translations only), held by spokes from four
    points of a rigid hub, the hub node at x = -0.4 with six DOFs. Assembled here as another
    tool exports such a model after eliminating a rigid element (Nastran's KAA after an RBE2):
    rods k = EA/L n n^T and mass rho A L / 2 per end (Cook et al., Sec. 2.5 and 11.3) on every
    node, then the hub's points replaced by the hub node's rigid motion, u_p = u_h +
    theta_h x r. Files written in ``units``; returns K, M (SI, file row order) and the rows
    (node index, component)."""
    Lf, Ff, Tf = units
    s0 = 0.3
    top = [(0.0, s0 * i, s0 * j) for j in range(4) for i in range(4)]
    bottom = [(-0.15, s0 * (i + 0.5), s0 * (j + 0.5)) for j in range(3) for i in range(3)]
    hub = np.array([-0.4, 1.5 * s0, 1.5 * s0])
    points = [hub + [0.0, dy, dz] for dy in (-0.2, 0.2) for dz in (-0.2, 0.2)]
    xyz = np.array([hub] + top + bottom + points)
    t = lambda i, j: 1 + 4 * j + i  # noqa: E731
    b = lambda i, j: 17 + 3 * j + i  # noqa: E731
    rods = []
    for j in range(4):
        for i in range(4):
            if i < 3:
                rods.append((t(i, j), t(i + 1, j)))
            if j < 3:
                rods.append((t(i, j), t(i, j + 1)))
            if i < 3 and j < 3:
                rods += [(t(i, j), t(i + 1, j + 1)), (t(i + 1, j), t(i, j + 1))]
                rods += [(b(i, j), t(i + di, j + dj)) for di in (0, 1) for dj in (0, 1)]
    for j in range(3):
        for i in range(3):
            if i < 2:
                rods.append((b(i, j), b(i + 1, j)))
            if j < 2:
                rods.append((b(i, j), b(i, j + 1)))
    hub_points = range(26, 30)
    rods += [(p, t(i, j)) for p in hub_points for i in (1, 2) for j in (1, 2)]
    rods += [(p, b(1, 1)) for p in hub_points]
    nn_ = len(xyz)
    Kf = np.zeros((3 * nn_ + 3, 3 * nn_ + 3))  # 3 translations a node, the hub's rotations last
    Mf = np.zeros_like(Kf)
    EA, rhoA = 7e10 * 1e-4, 2700.0 * 1e-4
    for a, c in rods:
        d = xyz[c] - xyz[a]
        L = np.linalg.norm(d)
        nn = np.outer(d, d) / L**2
        ia, ic = slice(3 * a, 3 * a + 3), slice(3 * c, 3 * c + 3)
        for i, j, sg in ((ia, ia, 1), (ic, ic, 1), (ia, ic, -1), (ic, ia, -1)):
            Kf[i, j] += sg * EA / L * nn
        for i in (ia, ic):
            Mf[i, i] += rhoA * L / 2 * np.eye(3)
    Mf[0:3, 0:3] += 0.5 * np.eye(3)  # the hub: 0.5 kg, 1e-3 kg m^2
    Mf[-3:, -3:] += 1e-3 * np.eye(3)
    # The hub's points follow the hub node rigidly: the map from the kept DOFs (hub 6, panel
    # nodes 3 each) to all.
    kept = [(0, c) for c in range(6)] + [(k, c) for k in range(1, 26) for c in range(3)]
    G = np.zeros((Kf.shape[0], len(kept)))
    for col, (k, c) in enumerate(kept):
        if k == 0:
            G[3 * nn_ + c - 3 if c >= 3 else c, col] = 1.0
        else:
            G[3 * k + c, col] = 1.0
    for p in hub_points:
        r = xyz[p] - hub
        G[3 * p:3 * p + 3, 0:3] = np.eye(3)
        G[3 * p:3 * p + 3, 3:6] = -np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]],
                                             [-r[1], r[0], 0]])
    K, M = G.T @ Kf @ G, G.T @ Mf @ G
    rows = kept
    sc = np.array([1.0 if c >= 3 else Lf for _, c in rows])
    Kw = (K * sc[:, None] * sc[None, :]) / (Ff * Lf)
    Mw = (M * sc[:, None] * sc[None, :]) / (Ff * Lf * Tf**2)
    scipy.io.mmwrite(folder / "panel_k.mtx", sp.coo_matrix(Kw), symmetry="symmetric",
                     precision=17)
    scipy.io.mmwrite(folder / "panel_m.mtx", sp.coo_matrix(Mw), symmetry="symmetric",
                     precision=17)
    with open(folder / "panel_nodes.csv", "w") as f:
        for k, x in enumerate(xyz[:26] / Lf):
            f.write(f"{100 + k}, {float(x[0])!r}, {float(x[1])!r}, {float(x[2])!r}\n")
    with open(folder / "panel_dofs.csv", "w") as f:
        for k, c in rows:
            f.write(f"{100 + k} {c + 1}\n")
    return sp.csr_matrix(K), sp.csr_matrix(M), np.array(rows)


PANEL = """
[base]
type = "clamped"

[bodies.panel]
type = "matrices"
stiffness = "panel_k.mtx"
mass = "panel_m.mtx"
nodes = "panel_nodes.csv"
dof_map = "panel_dofs.csv"
root_node = 100
units = {units}

[joints.root]
type = "fixed"
parent = "base"
child = "panel"
"""


@pytest.mark.parametrize("units, text", [((1.0, 1.0, 1.0), '"SI"'),
                                         ((1e-3, 1.0, 1.0), '"mm-t-s"')])
def test_truss_panel_without_rotations(tmp_path, units, text):
    """Truss nodes with translations only (rotations eliminated), the hub held by the base:
    against scipy.linalg.eigh of K and M with the hub's rows removed. The files in mm-t-s give
    the same. Bound 1e-12: the same matrices, one elimination apart (3e-14 seen)."""
    K, M, rows = truss_panel(tmp_path, units)
    path = tmp_path / "panel.toml"
    path.write_text(PANEL.format(units=text))
    st = build_structure(load_scenario(path))
    asm = assemble(st, st.scenario.q0)
    m = system_modes(asm, 8)
    free = rows[:, 0] != 0
    assert np.linalg.eigvalsh(K.toarray()[np.ix_(free, free)]).min() > 0  # not a mechanism
    ref = np.sqrt(sla.eigh(K.toarray()[np.ix_(free, free)], M.toarray()[np.ix_(free, free)],
                           eigvals_only=True, subset_by_index=[0, 7]))
    d = float(np.max(np.abs(m.omega / ref - 1)))
    print(f"truss panel ({text}) against eigh of its files: {d:.2e}")
    assert d < 1e-12
    assert asm.n == int(free.sum())  # the panel nodes' translations, nothing more


# ---------------------------------------------------------------------------------------------
# The shipped panel (scenarios/matrices_panel_drive.toml)

PANEL_FILES = SCENARIOS / "matrices"


def test_shipped_panel_against_its_files(tmp_path):
    """The shipped panel clamped at its hub: its modes against scipy.linalg.eigh of the
    files (read with scipy.io.mmread) without the hub's rows. Bound 1e-11: round-off, as in
    :func:`test_truss_panel_without_rotations`, on stiffer members (2e-12 seen)."""
    path = tmp_path / "panel.toml"
    path.write_text(PANEL.replace('"panel_k.mtx"', f'"{PANEL_FILES / "panel_k.mtx"}"')
                    .replace('"panel_m.mtx"', f'"{PANEL_FILES / "panel_m.mtx"}"')
                    .replace('"panel_nodes.csv"', f'"{PANEL_FILES / "panel_nodes.csv"}"')
                    .replace('"panel_dofs.csv"', f'"{PANEL_FILES / "panel_dofs.csv"}"')
                    .replace("root_node = 100", "root_node = 1").format(units='"SI"')
                    # the shipped files, read where they are: outside this scenario's folder
                    + "\n[files]\nallow_outside = true\n")
    st = build_structure(load_scenario(path))
    m = system_modes(assemble(st, st.scenario.q0), 8)
    K = scipy.io.mmread(PANEL_FILES / "panel_k.mtx").toarray()
    M = scipy.io.mmread(PANEL_FILES / "panel_m.mtx").toarray()
    rows = np.loadtxt(PANEL_FILES / "panel_dofs.csv", delimiter=",", dtype=int)
    free = rows[:, 0] != 1
    ref = np.sqrt(sla.eigh(K[np.ix_(free, free)], M[np.ix_(free, free)], eigvals_only=True,
                           subset_by_index=[0, 7]))
    d = float(np.max(np.abs(m.omega / ref - 1)))
    print(f"shipped panel against eigh of its files: {d:.2e}")
    assert d < 1e-11


def test_viewer_draws_a_matrices_body_as_nodes_and_edges(tmp_path):
    """``maneuver run --html`` of the shipped panel: the results' frames hold the panel as a
    ``matrices`` body whose edges are the node pairs its stiffness couples (found here from the
    files), drawn as tubes between the drawn nodes, with a ball at every node."""
    import shutil

    from maneuver.viewer.frames import read_frames
    from maneuver.viewer.scene import drawn_nodes, static_commands, tracks
    shutil.copytree(PANEL_FILES, tmp_path / "matrices")
    scen = tmp_path / "panel.toml"
    scen.write_text((SCENARIOS / "matrices_panel_drive.toml").read_text())
    assert maneuver(["run", str(scen), "-o", str(tmp_path / "r.h5"), "--fps", "2",
                     "--html", str(tmp_path / "a.html")]) == 0
    with h5py.File(tmp_path / "r.h5") as f:
        frames = read_frames(f["viewer"])
    b = frames.bodies["panel"]
    assert b.kind == "matrices"
    K = scipy.io.mmread(PANEL_FILES / "panel_k.mtx").tocoo()
    rows = np.loadtxt(PANEL_FILES / "panel_dofs.csv", delimiter=",", dtype=int)
    node = rows[:, 0] - 1  # node ids 1.. in table order: node index = id - 1
    pairs = {tuple(sorted((int(node[i]), int(node[j])))) for i, j in zip(K.row, K.col)
             if node[i] != node[j]}
    assert {tuple(sorted(map(int, e))) for e in b.elements} == pairs
    s = 10.0
    by_path = {tr.path: tr for tr in tracks(frames, s)}
    x = drawn_nodes(b, s)
    for k, (i, j) in enumerate(b.elements):
        tr = by_path[f"/meshcat/flexslew/structure/panel/e{k}"]
        np.testing.assert_allclose(tr.position[-1], 0.5 * (x[-1, i] + x[-1, j]), atol=1e-9)
    objects = {c["path"] for c in static_commands(frames, s) if c.get("type") == "set_object"}
    assert all(f"/meshcat/flexslew/structure/panel/n{i}" in objects for i in range(b.n_nodes))
