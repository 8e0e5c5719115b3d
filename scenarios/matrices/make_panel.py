"""Writes the exported matrices of scenarios/matrices_panel_drive.toml: a solar-array panel as
another FE tool would export it after eliminating a rigid element (Nastran's KAA after an
RBE2; ANSYS after a CERIG), in Matrix Market files, with its node table and DOF map.

The panel is a double-layer carbon truss, 2.0 m along x and 0.9 m wide: a 7 x 4 top grid
(z = +25 mm) with chords and both diagonals of every cell, a 6 x 3 bottom grid at the cell
centres (z = -25 mm) with chords, webs from every bottom node to its four top nodes. Its
nodes have translations only. It hangs on a hub fitting (node 1, the root, six DOFs) through
spokes from four points of the fitting, which follow the hub rigidly, u_p = u_h + theta_h x r,
and are eliminated before export, as the tool does.

Elements: rods, k = EA/L n n^T, lumped mass rho A L / 2 per end (Cook et al., Concepts and
Applications of FEA, 4th ed., Sec. 2.5 and 11.3); the hub carries 0.4 kg and 2e-4 kg m^2
about each axis. SI units. Run ``python scenarios/matrices/make_panel.py`` to rewrite the
files; the shipped ones are its output.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.io
import scipy.sparse as sp

HERE = Path(__file__).resolve().parent
E, RHO, AREA = 1.2e11, 1600.0, 2.0e-5  # carbon tubes, 5 mm diameter, 0.5 mm wall
HUB_MASS, HUB_INERTIA = 0.4, 2e-4


def panel() -> tuple[np.ndarray, list[tuple[int, int]], list[int]]:
    """Node positions (hub first, then top, bottom, then the hub's four points), rods (node
    index pairs) and the indices of the hub's points."""
    tx = 0.1 + 0.3 * np.arange(7)
    ty = np.array([-0.45, -0.15, 0.15, 0.45])
    bx, by = tx[:-1] + 0.15, ty[:-1] + 0.15
    top = [(x, y, 0.025) for y in ty for x in tx]
    bottom = [(x, y, -0.025) for y in by for x in bx]
    points = [(0.05, y, z) for y in (-0.15, 0.15) for z in (-0.03, 0.03)]
    xyz = np.array([(0.0, 0.0, 0.0)] + top + bottom + points)
    t = lambda i, j: 1 + 7 * j + i  # noqa: E731
    b = lambda i, j: 1 + 28 + 6 * j + i  # noqa: E731
    rods = []
    for j in range(4):
        for i in range(7):
            if i < 6:
                rods.append((t(i, j), t(i + 1, j)))
            if j < 3:
                rods.append((t(i, j), t(i, j + 1)))
            if i < 6 and j < 3:
                rods += [(t(i, j), t(i + 1, j + 1)), (t(i + 1, j), t(i, j + 1))]
                rods += [(b(i, j), t(i + di, j + dj)) for di in (0, 1) for dj in (0, 1)]
    for j in range(3):
        for i in range(6):
            if i < 5:
                rods.append((b(i, j), b(i + 1, j)))
            if j < 2:
                rods.append((b(i, j), b(i, j + 1)))
    hub_points = list(range(len(xyz) - 4, len(xyz)))
    rods += [(p, t(0, j)) for p in hub_points for j in range(4)]
    rods += [(p, b(0, j)) for p in hub_points for j in range(3)]
    return xyz, rods, hub_points


def matrices():
    """K and M on the exported DOFs (the hub's six, then three per panel node), the rows
    (node index, component 0-5) and the node positions."""
    xyz, rods, hub_points = panel()
    n = len(xyz)
    full = 3 * n + 3  # three translations a node, the hub's rotations last
    K = np.zeros((full, full))
    M = np.zeros((full, full))
    for a, c in rods:
        d = xyz[c] - xyz[a]
        L = np.linalg.norm(d)
        nn = np.outer(d, d) / L**2
        ia, ic = slice(3 * a, 3 * a + 3), slice(3 * c, 3 * c + 3)
        for i, j, s in ((ia, ia, 1), (ic, ic, 1), (ia, ic, -1), (ic, ia, -1)):
            K[i, j] += s * E * AREA / L * nn
        for i in (ia, ic):
            M[i, i] += RHO * AREA * L / 2 * np.eye(3)
    M[0:3, 0:3] += HUB_MASS * np.eye(3)
    M[-3:, -3:] += HUB_INERTIA * np.eye(3)
    rows = [(0, c) for c in range(6)] + [(k, c) for k in range(1, hub_points[0])
                                         for c in range(3)]
    G = np.zeros((full, len(rows)))
    for col, (k, c) in enumerate(rows):
        G[(3 * n + c - 3) if (k == 0 and c >= 3) else 3 * k + c, col] = 1.0
    for p in hub_points:
        r = xyz[p] - xyz[0]
        G[3 * p:3 * p + 3, 0:3] = np.eye(3)
        G[3 * p:3 * p + 3, 3:6] = -np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]],
                                             [-r[1], r[0], 0]])
    return G.T @ K @ G, G.T @ M @ G, rows, xyz[:hub_points[0]]


def main() -> None:
    K, M, rows, xyz = matrices()
    for name, A in (("panel_k.mtx", K), ("panel_m.mtx", M)):
        scipy.io.mmwrite(HERE / name, sp.coo_matrix(np.where(np.abs(A) > 1e-9 * abs(A).max(),
                                                              A, 0.0)),
                         comment=f"{name[6]} of the panel of make_panel.py, SI",
                         symmetry="symmetric", precision=17)
    with open(HERE / "panel_nodes.csv", "w") as f:
        f.write("# node, x, y, z (m): the hub fitting first, then the truss\n")
        for k, x in enumerate(xyz):
            f.write(f"{k + 1}, {x[0]:.6g}, {x[1]:.6g}, {x[2]:.6g}\n")
    with open(HERE / "panel_dofs.csv", "w") as f:
        f.write("# node, component (1-6) of every matrix row\n")
        for k, c in rows:
            f.write(f"{k + 1}, {c + 1}\n")


if __name__ == "__main__":
    main()
