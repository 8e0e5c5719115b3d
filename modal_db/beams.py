"""Two-node 3D frame elements: stiffness and consistent mass in the element frame.

An element has 12 DOFs, 6 per node, ordered ``[u_x, u_y, u_z, theta_x, theta_y, theta_z]`` at
node 1 then node 2, in the element frame: x along the element from node 1 to node 2, y and z the
principal axes of the section. ``Iz`` governs bending in the x-y plane (DOFs u_y, theta_z),
``Iy`` bending in the x-z plane (DOFs u_z, theta_y).

Three bending theories share one formula, the Timoshenko element of Przemieniecki (Theory of
Matrix Structural Analysis, 1968, Sec. 5.6 and 11.5), through two switches:

==================  ======================  =================
theory              shear parameter phi     rotary inertia
==================  ======================  =================
euler-bernoulli     0                       no
rayleigh            0                       yes
timoshenko          12 E I / (k G A L^2)    yes
==================  ======================  =================

This module knows nothing about structures, joints or frames; it only produces element
matrices, vectorized over elements.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BENDING_THEORIES = ("euler-bernoulli", "rayleigh", "timoshenko")


@dataclass(frozen=True)
class Section:
    """Material and section of a prismatic member (SI units).

    Attributes
    ----------
    E, G
        Young's and shear moduli, Pa.
    A
        Area, m^2.
    Iy, Iz
        Second moments of area about the section's y and z axes, m^4.
    J
        Torsion constant, m^4 (equals the polar moment Iy + Iz only for a circular section).
    rho
        Density, kg/m^3.
    theory
        One of :data:`BENDING_THEORIES`.
    shear_factor
        Timoshenko shear coefficient k (5/6 for a rectangle, 0.9 for a solid circle).
    """

    E: float
    G: float
    A: float
    Iy: float
    Iz: float
    J: float
    rho: float
    theory: str = "euler-bernoulli"
    shear_factor: float = 5.0 / 6.0

    @property
    def mass_per_length(self) -> float:
        """rho A, kg/m."""
        return self.rho * self.A


def _bending_plane(
    L: np.ndarray, EI: np.ndarray, rhoA: np.ndarray, rhoI: np.ndarray, phi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness and mass of bending in the x-y plane, DOFs ``[v1, theta1, v2, theta2]``.

    Przemieniecki (1968), Eq. (5.116) for stiffness and Eq. (11.41) for the consistent mass
    of a shear-deformable beam with rotary inertia; phi = 0 and rhoI = 0 recover the
    Euler-Bernoulli element, phi = 0 alone the Rayleigh element.

    Returns
    -------
    k, m : ndarray, shape (n, 4, 4)
    """
    n = L.shape[0]
    L2 = L * L
    c = EI / ((1.0 + phi) * L**3)
    k = np.empty((n, 4, 4))
    k[:, 0, 0] = 12.0
    k[:, 0, 1] = 6.0 * L
    k[:, 0, 2] = -12.0
    k[:, 0, 3] = 6.0 * L
    k[:, 1, 1] = (4.0 + phi) * L2
    k[:, 1, 2] = -6.0 * L
    k[:, 1, 3] = (2.0 - phi) * L2
    k[:, 2, 2] = 12.0
    k[:, 2, 3] = -6.0 * L
    k[:, 3, 3] = (4.0 + phi) * L2
    k = _symmetrize_upper(k) * c[:, None, None]

    # Translational inertia, coefficients as polynomials in phi.
    p2 = phi * phi
    a = 13 / 35 + 7 / 10 * phi + p2 / 3
    b = (11 / 210 + 11 / 120 * phi + p2 / 24) * L
    cc = 9 / 70 + 3 / 10 * phi + p2 / 6
    d = (13 / 420 + 3 / 40 * phi + p2 / 24) * L
    e = (1 / 105 + phi / 60 + p2 / 120) * L2
    f = (1 / 140 + phi / 60 + p2 / 120) * L2
    mt = np.empty((n, 4, 4))
    mt[:, 0, 0] = a
    mt[:, 0, 1] = b
    mt[:, 0, 2] = cc
    mt[:, 0, 3] = -d
    mt[:, 1, 1] = e
    mt[:, 1, 2] = d
    mt[:, 1, 3] = -f
    mt[:, 2, 2] = a
    mt[:, 2, 3] = -b
    mt[:, 3, 3] = e
    mt = _symmetrize_upper(mt) * (rhoA * L / (1.0 + phi) ** 2)[:, None, None]

    # Rotary inertia.
    g = 6 / 5
    h = (1 / 10 - phi / 2) * L
    i = (2 / 15 + phi / 6 + p2 / 3) * L2
    j = (-1 / 30 - phi / 6 + p2 / 6) * L2
    mr = np.empty((n, 4, 4))
    mr[:, 0, 0] = g
    mr[:, 0, 1] = h
    mr[:, 0, 2] = -g
    mr[:, 0, 3] = h
    mr[:, 1, 1] = i
    mr[:, 1, 2] = -h
    mr[:, 1, 3] = j
    mr[:, 2, 2] = g
    mr[:, 2, 3] = -h
    mr[:, 3, 3] = i
    mr = _symmetrize_upper(mr) * (rhoI / ((1.0 + phi) ** 2 * L))[:, None, None]
    return k, mt + mr


def _symmetrize_upper(a: np.ndarray) -> np.ndarray:
    """Fill the strict lower triangle of a stack of matrices from its upper triangle."""
    il = np.tril_indices(a.shape[-1], -1)
    a[:, il[0], il[1]] = a[:, il[1], il[0]]
    return a


def _rod(L: np.ndarray, stiff: np.ndarray, inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linear two-node rod: k = s/L [[1,-1],[-1,1]], consistent m = i L/6 [[2,1],[1,2]]."""
    base_k = np.array([[1.0, -1.0], [-1.0, 1.0]])
    base_m = np.array([[2.0, 1.0], [1.0, 2.0]]) / 6.0
    return (stiff / L)[:, None, None] * base_k, (inertia * L)[:, None, None] * base_m


def frame_element_matrices(
    L: np.ndarray,
    E: np.ndarray,
    G: np.ndarray,
    A: np.ndarray,
    Iy: np.ndarray,
    Iz: np.ndarray,
    J: np.ndarray,
    rho: np.ndarray,
    rotary: np.ndarray,
    shear: np.ndarray,
    shear_factor: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Element-frame stiffness and consistent mass of n frame elements.

    Parameters
    ----------
    L, E, G, A, Iy, Iz, J, rho
        Per-element length (m) and section properties (SI), each shape (n,).
    rotary
        Bool (n,): include the rotary inertia rho I of the section (Rayleigh, Timoshenko).
    shear
        Bool (n,): include shear deformation (Timoshenko).
    shear_factor
        Timoshenko shear coefficient k, shape (n,).

    Returns
    -------
    k, m : ndarray, shape (n, 12, 12)
        Symmetric; k in N/m, N, N m per DOF pair, m in kg, kg m, kg m^2.

    Notes
    -----
    Axial: EA/L and rho A L/6 [[2,1],[1,2]]. Torsion: GJ/L and rho (Iy+Iz) L/6 [[2,1],[1,2]]
    (the polar moment of inertia carries the torsional inertia). Bending: see
    :func:`_bending_plane`; the x-z plane uses the same matrices with theta_y = -dw/dx, which
    flips the sign of every translation-rotation coupling term.
    """
    arrs = [np.atleast_1d(np.asarray(x, dtype=float)) for x in (L, E, G, A, Iy, Iz, J, rho)]
    L, E, G, A, Iy, Iz, J, rho = np.broadcast_arrays(*arrs)
    n = L.shape[0]
    rotary = np.broadcast_to(np.asarray(rotary, dtype=bool), (n,))
    shear = np.broadcast_to(np.asarray(shear, dtype=bool), (n,))
    kappa = np.broadcast_to(np.asarray(shear_factor, dtype=float), (n,))

    k = np.zeros((n, 12, 12))
    m = np.zeros((n, 12, 12))

    def put(dst: np.ndarray, src: np.ndarray, dofs: list[int]) -> None:
        idx = np.asarray(dofs)
        dst[:, idx[:, None], idx[None, :]] += src

    ka, ma = _rod(L, E * A, rho * A)
    put(k, ka, [0, 6])
    put(m, ma, [0, 6])
    kt, mt = _rod(L, G * J, rho * (Iy + Iz))
    put(k, kt, [3, 9])
    put(m, mt, [3, 9])

    with np.errstate(divide="ignore", invalid="ignore"):
        phi_z = np.where(shear, 12.0 * E * Iz / (kappa * G * A * L * L), 0.0)
        phi_y = np.where(shear, 12.0 * E * Iy / (kappa * G * A * L * L), 0.0)
    rhoA = rho * A
    kxy, mxy = _bending_plane(L, E * Iz, rhoA, np.where(rotary, rho * Iz, 0.0), phi_z)
    put(k, kxy, [1, 5, 7, 11])
    put(m, mxy, [1, 5, 7, 11])
    kxz, mxz = _bending_plane(L, E * Iy, rhoA, np.where(rotary, rho * Iy, 0.0), phi_y)
    s = np.array([1.0, -1.0, 1.0, -1.0])
    flip = s[:, None] * s[None, :]
    put(k, kxz * flip, [2, 4, 8, 10])
    put(m, mxz * flip, [2, 4, 8, 10])
    return k, m


def section_arrays(sections: list[Section]) -> dict[str, np.ndarray]:
    """Per-element arrays of :func:`frame_element_matrices` arguments from a list of sections."""
    return {
        "E": np.array([s.E for s in sections]),
        "G": np.array([s.G for s in sections]),
        "A": np.array([s.A for s in sections]),
        "Iy": np.array([s.Iy for s in sections]),
        "Iz": np.array([s.Iz for s in sections]),
        "J": np.array([s.J for s in sections]),
        "rho": np.array([s.rho for s in sections]),
        "rotary": np.array([s.theory != "euler-bernoulli" for s in sections]),
        "shear": np.array([s.theory == "timoshenko" for s in sections]),
        "shear_factor": np.array([s.shear_factor for s in sections]),
    }


def geometric_stiffness(L: np.ndarray, A: np.ndarray, Iy: np.ndarray, Iz: np.ndarray
                        ) -> np.ndarray:
    """Element-frame geometric stiffness per unit axial force, shape (n, 12, 12), 1/m.

    The consistent matrix of the cubic bending shapes (Przemieniecki, Theory of Matrix
    Structural Analysis, 1968, Sec. 15.2; Cook et al., Concepts and Applications of FEA, 4th
    ed., Sec. 18.3): for a tension N, ``k_G = N/(30 L) [[36, 3L, -36, 3L], [3L, 4L^2, -3L,
    -L^2], ...]`` in each bending plane (the x-z plane with theta_y = -dw/dx, as in
    :func:`frame_element_matrices`), and ``N (Iy + Iz) / (A L) [[1, -1], [-1, 1]]`` in torsion
    (the Wagner term of a doubly symmetric section). Tension stiffens, compression softens;
    the axial DOFs get nothing (the matrix is the second variation of N times the axial strain
    ``u' + (v'^2 + w'^2) / 2``).

    Parameters
    ----------
    L, A, Iy, Iz : (n,) element length (m) and section properties (m^2, m^4)
    """
    L = np.atleast_1d(np.asarray(L, dtype=float))
    n = L.shape[0]
    g = np.zeros((n, 12, 12))
    c = 1.0 / (30.0 * L)
    plane = np.zeros((n, 4, 4))
    plane[:, 0, 0] = plane[:, 2, 2] = 36.0
    plane[:, 0, 2] = plane[:, 2, 0] = -36.0
    plane[:, 0, 1] = plane[:, 1, 0] = plane[:, 0, 3] = plane[:, 3, 0] = 3.0 * L
    plane[:, 1, 2] = plane[:, 2, 1] = plane[:, 2, 3] = plane[:, 3, 2] = -3.0 * L
    plane[:, 1, 1] = plane[:, 3, 3] = 4.0 * L * L
    plane[:, 1, 3] = plane[:, 3, 1] = -L * L
    plane *= c[:, None, None]
    for dofs, flip in (([1, 5, 7, 11], False), ([2, 4, 8, 10], True)):
        idx = np.asarray(dofs)
        p = plane
        if flip:
            s = np.array([1.0, -1.0, 1.0, -1.0])
            p = plane * (s[:, None] * s[None, :])
        g[:, idx[:, None], idx[None, :]] += p
    rt = (np.asarray(Iy, float) + np.asarray(Iz, float)) / (np.asarray(A, float) * L)
    g[:, 3, 3] = g[:, 9, 9] = rt
    g[:, 3, 9] = g[:, 9, 3] = -rt
    return g
