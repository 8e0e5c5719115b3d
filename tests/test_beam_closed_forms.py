"""Beam frequencies against closed-form solutions of the continuous beam.

Sources: Blevins, Formulas for Natural Frequency and Mode Shape (1979), Tables 8-1 (bending),
12-1 (axial, torsion); Rayleigh and Timoshenko beams from the governing equations solved here
independently (root finding on the exact frequency determinant, no finite elements).
Tolerances: 0.1 % where the issue asks for it on a converged mesh (40 cubic elements put the
discretisation error of the first modes below 1e-5); looser ones say why.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from conftest import RHO, A, E, I, cantilever, modes_of
from scipy.optimize import brentq

L = 1.0
EB_LAMBDA = [1.87510407, 4.69409113, 7.85475744, 10.99554073]  # cos(l) cosh(l) = -1


def bending_hz(lam, EI=E * I, m=RHO * A, length=L):
    return lam**2 / (2 * np.pi * length**2) * np.sqrt(EI / m)


def test_euler_bernoulli_cantilever_bending_and_axial():
    _, _, ms = modes_of(cantilever(elements=40), 8)
    f = ms.frequencies_hz
    for lam in EB_LAMBDA:
        exact = bending_hz(lam)
        assert np.min(np.abs(f / exact - 1)) < 1e-3, (lam, exact, f)
    c = np.sqrt(E / RHO)
    for k in (1, 2):  # f = (2k - 1) c / (4 L)
        exact = (2 * k - 1) * c / (4 * L)
        _, _, msa = modes_of(cantilever(elements=40), 30)
        assert np.min(np.abs(msa.frequencies_hz / exact - 1)) < 1e-3, (k, exact)


def _rayleigh_det(omega, EI, rhoA, rhoI, length):
    # EI w'''' + omega^2 rhoI w'' - omega^2 rhoA w = 0; s^2 roots of EI s^4 + w2 rhoI s^2 - w2 rhoA.
    w2 = omega**2
    disc = np.sqrt((w2 * rhoI) ** 2 + 4 * EI * w2 * rhoA)
    a = np.sqrt((-w2 * rhoI + disc) / (2 * EI))
    b = np.sqrt((w2 * rhoI + disc) / (2 * EI))
    x = length
    # w = C1 cosh(ax) + C2 sinh(ax) + C3 cos(bx) + C4 sin(bx); w(0) = w'(0) = 0,
    # EI w''(L) = 0, EI w'''(L) + omega^2 rhoI w'(L) = 0 (free end with rotary inertia).
    def rows(fun):
        return [fun(np.cosh, np.sinh, a, 1), fun(np.sinh, np.cosh, a, 1),
                fun(np.cos, np.sin, b, -1), fun(np.sin, np.cos, b, 1)]
    d0 = [1, 0, 1, 0]
    d1 = [0, a, 0, b]
    w1 = [a * np.sinh(a * x), a * np.cosh(a * x), -b * np.sin(b * x), b * np.cos(b * x)]
    w2_ = [a**2 * np.cosh(a * x), a**2 * np.sinh(a * x), -b**2 * np.cos(b * x),
           -b**2 * np.sin(b * x)]
    w3 = [a**3 * np.sinh(a * x), a**3 * np.cosh(a * x), b**3 * np.sin(b * x),
          -b**3 * np.cos(b * x)]
    shear = [EI * w3[i] + w2 * rhoI * w1[i] for i in range(4)]
    del rows
    return np.linalg.det(np.array([d0, d1, w2_, shear]) / np.array([1, 1, 1, 1])[:, None])


def _roots(fun, lo, hi, n):
    grid = np.linspace(lo, hi, 4000)
    vals = [fun(g) for g in grid]
    out = []
    for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:]):
        if np.sign(fa) != np.sign(fb):
            out.append(brentq(fun, a, b, xtol=1e-12))
        if len(out) == n:
            break
    return np.array(out)


def test_rayleigh_cantilever_frequency_equation():
    # A stocky beam (radius of gyration / L = 0.05) so rotary inertia matters (~1-10 %).
    side = 0.1 * np.sqrt(12) * 0.5
    area, inertia = side**2, side**4 / 12
    EI, rhoA, rhoI = E * inertia, RHO * area, RHO * inertia
    exact = _roots(lambda w: _rayleigh_det(w, EI, rhoA, rhoI, L), 10.0,
                   2 * np.pi * bending_hz(11.5, EI, rhoA), 3) / (2 * np.pi)
    eb = bending_hz(np.array(EB_LAMBDA[:3]), EI, rhoA)
    assert np.all(exact < eb) and exact[2] / eb[2] < 0.95  # rotary inertia visibly lowers them
    data = cantilever(elements=60, theory="rayleigh", area=area, iy=inertia, iz=inertia)
    _, _, ms = modes_of(data, 6)
    f = ms.frequencies_hz
    for fe in exact:
        assert np.min(np.abs(f / fe - 1)) < 1e-3, (fe, f)


def _tip_mass_lambdas(mu, j, n):
    # Euler-Bernoulli cantilever with tip mass M = mu m L and rotary inertia J = j m L^3:
    # EI w''(L) = omega^2 J w'(L), EI w'''(L) = -omega^2 M w(L); in lambda (L = 1).
    def det(lam):
        l4 = lam**4
        c, s, ch, sh = np.cos(lam), np.sin(lam), np.cosh(lam), np.sinh(lam)
        # w = A (cosh - cos) + B (sinh - sin), clamped at 0.
        w = [ch - c, sh - s]
        w1 = [lam * (sh + s), lam * (ch - c)]
        w2 = [lam**2 * (ch + c), lam**2 * (sh + s)]
        w3 = [lam**3 * (sh - s), lam**3 * (ch + c)]
        r1 = [w2[i] - l4 * j * w1[i] for i in range(2)]
        r2 = [w3[i] + l4 * mu * w[i] for i in range(2)]
        return (r1[0] * r2[1] - r1[1] * r2[0]) / np.cosh(lam) ** 2
    return _roots(det, 0.3, 12.0, n)


def test_tip_mass_frequency_equation_published_values():
    lam = _tip_mass_lambdas(1.0, 0.0, 2)
    # Published for mu = 1, j = 0 (e.g. Laura et al., J. Sound Vib. 37, 1974): lambda^2.
    assert lam[0] ** 2 == pytest.approx(1.557298, abs=2e-6)
    assert lam[1] ** 2 == pytest.approx(16.25009, abs=2e-5)


@pytest.mark.parametrize("mu,j", [(1.0, 0.0), (1.0, 1.0 / 3.0), (0.5, 0.1)])
def test_cantilever_with_tip_mass_and_rotary_inertia(mu, j):
    m = RHO * A * L
    pm = {"tip": {"body": "B", "at": [L, 0.0, 0.0], "mass": mu * m,
                  "inertia": [0.0, 0.0, j * m * L**2]}}
    st, asm, ms = modes_of(cantilever(elements=40, point_masses=pm), 6)
    from modal_db.classify import label_modes
    bending = [f for f, lab in zip(ms.frequencies_hz, label_modes(st, asm, ms.shapes))
               if lab.kind == "in-plane bending"]
    exact = bending_hz(_tip_mass_lambdas(mu, j, 3))
    assert np.allclose(bending[:3], exact, rtol=1e-3)


def test_first_torsion_mode():
    # Circular section: J = Ip = Iy + Iz; f = c_t / (4 L), c_t = sqrt(G J / (rho Ip)).
    r = 0.05
    area, ii = np.pi * r**2, np.pi * r**4 / 4
    data = cantilever(planar=False, elements=40, area=area, iy=ii, iz=ii, torsion_constant=2 * ii)
    st, asm, ms = modes_of(data, 12)
    from modal_db.classify import label_modes
    labels = label_modes(st, asm, ms.shapes)
    torsion = [f for f, lab in zip(ms.frequencies_hz, labels) if lab.kind == "torsion"]
    G = E / 2.6
    exact = np.sqrt(G / RHO) / (4 * L)
    assert torsion and torsion[0] == pytest.approx(exact, rel=1e-3)


@pytest.mark.parametrize("planar,rigid", [(False, 6), (True, 3)])
def test_free_free_beam_rigid_modes(planar, rigid):
    st, asm, ms = modes_of(cantilever(planar=planar, base="free", elements=30), 4)
    assert ms.rigid_shapes.shape[1] == rigid
    # Independent check: the dense generalized eigenvalues of the same K, M have exactly
    # `rigid` values at round-off level, then the elastic ones we report.
    lam = sla.eigh(asm.K.toarray(), asm.M.toarray(), eigvals_only=True)
    scale = lam[rigid]
    assert np.sum(np.abs(lam) < 1e-8 * scale) == rigid
    assert np.allclose(ms.omega**2, lam[rigid:rigid + 4], rtol=1e-8)
    # Free-free Euler-Bernoulli: lambda_1 = 4.73004 (cos l cosh l = 1).
    assert ms.frequencies_hz[0] == pytest.approx(bending_hz(4.73004074), rel=1e-3)
    # Mass-normalised rigid modes, M-orthogonal to the elastic ones.
    R, V, M = ms.rigid_shapes, ms.shapes, asm.M
    assert np.allclose(R.T @ (M @ R), np.eye(rigid), atol=1e-10)
    assert np.abs(V.T @ (M @ R)).max() < 1e-10


def test_mesh_convergence_order():
    # Cubic Hermite bending: frequency error O(h^4); linear axial: O(h^2) (Strang & Fix 1973).
    exact_b = bending_hz(EB_LAMBDA[0])
    exact_a = np.sqrt(E / RHO) / (4 * L)
    eb, ea = [], []
    ns = [2, 4, 8, 16]
    for n in ns:
        st, asm, ms = modes_of(cantilever(elements=n), min(3 * n - 1, 12))
        eb.append(ms.frequencies_hz[0] / exact_b - 1)
        fa = ms.frequencies_hz[np.argmin(np.abs(ms.frequencies_hz / exact_a - 1))]
        ea.append(fa / exact_a - 1)
    pb = np.polyfit(np.log(ns), np.log(np.abs(eb)), 1)[0]
    pa = np.polyfit(np.log(ns), np.log(np.abs(ea)), 1)[0]
    assert -4.3 < pb < -3.7, (pb, eb)
    assert -2.2 < pa < -1.8, (pa, ea)
    assert all(e > 0 for e in eb + ea)  # consistent mass: upper bounds (Rayleigh-Ritz)


def test_timoshenko_simply_supported_closed_form():
    # Simply supported Timoshenko beam, w = sin(k x), k = n pi / L (Timoshenko 1921):
    # (rho^2 I / (kappa G)) w^4 - (rho A + rho I k^2 + E I rho k^2 / (kappa G)) w^2 + E I k^4 = 0.
    from modal_db.beams import Section
    from modal_db.bodies import body_matrices
    from modal_db.mesh import beam_mesh
    from modal_db.scenario import BeamSpec

    side = 0.2
    area, inertia = side**2, side**4 / 12
    G, kappa = E / 2.6, 5.0 / 6.0
    sec = Section(E, G, area, inertia, inertia, 2 * inertia, RHO, "timoshenko", kappa)
    mesh = beam_mesh(BeamSpec("B", L, sec, 80), [])
    K, M = body_matrices(mesh, np.eye(3))
    n = mesh.n_nodes
    keep = [6 * i + d for i in range(n) for d in (1, 5)]  # in-plane bending only
    keep = [k for k in keep if k not in (1, 6 * (n - 1) + 1)]  # pins: v = 0 at both ends
    Kd, Md = K.toarray()[np.ix_(keep, keep)], M.toarray()[np.ix_(keep, keep)]
    lam = sla.eigh(Kd, Md, eigvals_only=True, subset_by_index=[0, 2])
    for i, l in enumerate(lam, start=1):
        k = i * np.pi / L
        a = RHO**2 * inertia / (kappa * G)
        b = RHO * area + RHO * inertia * k**2 + E * inertia * RHO * k**2 / (kappa * G)
        c = E * inertia * k**4
        w2 = (b - np.sqrt(b * b - 4 * a * c)) / (2 * a)
        assert l == pytest.approx(w2, rel=2e-3), i  # 80 elements: O(h^2) shear term ~1e-4
    # And shear visibly lowers the third mode against Euler-Bernoulli (L / side = 5).
    assert np.sqrt(lam[2]) < 0.8 * (3 * np.pi / L) ** 2 * np.sqrt(E * inertia / (RHO * area))
