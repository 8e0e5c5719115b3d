"""The per-mode relative residual of an eigenpair (modal_db.modes.pair_residuals) against
closed forms.

A pair made of an exact eigenvector x_1 with a share eps of another one, x_j, has a residual
that follows from the two eigenvalues alone. With x_1, x_j M-orthonormal, lam_1 < lam_j,
``phi = x_1 + eps x_j``, ``lam = phi^T K phi / phi^T M phi = (lam_1 + eps^2 lam_j) / (1 +
eps^2)`` and ``r = K phi - lam M phi = (lam_1 - lam) M x_1 + eps (lam_j - lam) M x_j``; in the
energy norm ``||f||^2 = f^T K^+ f``, using ``K^+ M x = x / lam_x``::

    ||r||^2      = eps^2 D^2 / (1 + eps^2)^2 (eps^2 / lam_1 + 1 / lam_j),   D = lam_j - lam_1
    ||K phi||^2  = lam_1 + eps^2 lam_j
    ||M phi||^2  = 1 / lam_1 + eps^2 / lam_j

and ``r_i = ||r|| / (||K phi|| + lam ||M phi||)``. The eigenpairs come from a pencil built
from chosen eigenvectors and eigenvalues (exact by construction), and from solves of a
clamped and a free shipped-style structure (accurate to ~1e-12 in this residual, far below
the residuals tested).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import SCENARIOS, cantilever, modes_of

from modal_db.assembly import assemble
from modal_db.modes import (
    FLOOR_FACTOR,
    RESIDUAL_TOL,
    PairResiduals,
    eigen_pairs,
    pair_residuals,
    stiffness_solver,
)
from modal_db.scenario import load_scenario
from modal_db.structure import build_structure


def closed_form(lam1: float, lamj: float, eps: float) -> float:
    """r_i of phi = x_1 + eps x_j (module docstring)."""
    lam = (lam1 + eps**2 * lamj) / (1 + eps**2)
    r = eps * (lamj - lam1) / (1 + eps**2) * np.sqrt(eps**2 / lam1 + 1 / lamj)
    return r / (np.sqrt(lam1 + eps**2 * lamj) + lam * np.sqrt(1 / lam1 + eps**2 / lamj))


def perturbed(K, M, X: np.ndarray, j: int, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """(Rayleigh quotient (1,), phi (n, 1)) of x_1 + eps x_j (X's columns 0 and j)."""
    phi = (X[:, 0] + eps * X[:, j])[:, None]
    return np.array([(phi.T @ (K @ phi)).item() / (phi.T @ (M @ phi)).item()]), phi


@pytest.fixture(scope="module")
def built_pencil():
    """A 40-DOF pencil with known eigenpairs: M tridiagonal, its diagonal graded over four
    decades (so that the energy, mass and Euclidean norms of a force all differ);
    ``K = M X diag(lam) X^T M`` with X M-orthonormal, so ``K X = M X diag(lam)``."""
    n = 40
    rng = np.random.default_rng(7)
    d = np.logspace(-3, 1, n)
    off = 0.3 * np.sqrt(d[:-1] * d[1:])
    M = sp.diags([off, d, off], [-1, 0, 1]).toarray()
    S = rng.standard_normal((n, n))
    L = np.linalg.cholesky(M)
    Q, _ = np.linalg.qr(S)
    X = np.linalg.solve(L.T, Q)  # X^T M X = Q^T L^-1 L L^T L^-T Q = I
    lam = np.logspace(0, 4, n)
    K = M @ X @ np.diag(lam) @ X.T @ M
    K = 0.5 * (K + K.T)
    return sp.csr_matrix(K), sp.csr_matrix(M), X, lam, np.linalg.inv(K)


@pytest.mark.parametrize("j", [1, 5, 39])
@pytest.mark.parametrize("eps", [1e-1, 1e-3, 1e-5])
def test_residual_of_a_perturbed_eigenvector_has_its_closed_form(built_pencil, j, eps):
    K, M, X, lam_all, Kinv = built_pencil
    lam, phi = perturbed(K, M, X, j, eps)
    # K^+ from a dense inverse: independent of the package's factorization.
    res = pair_residuals(K, M, lam, phi, lambda F: Kinv @ F)
    want = closed_form(lam_all[0], lam_all[j], eps)
    # Round-off in building K leaves exact pairs with a residual ~1e-13 (here below
    # 1e-12 of the smallest r tested, 1e-5): 1e-7 relative agreement is far from it.
    assert res.relative[0] == pytest.approx(want, rel=1e-7)


def test_the_norm_is_the_energy_norm_not_the_euclidean_or_mass_one(built_pencil):
    # The same relative residual in the Euclidean and M^-1 norms differs from the energy
    # norm's closed form by more than 3x on this graded pencil for a stiff contaminating
    # mode: the closed-form test above tells the norms apart.
    K, M, X, lam_all, Kinv = built_pencil
    lam, phi = perturbed(K, M, X, 39, 1e-3)
    r = K @ phi - (M @ phi) * lam
    Minv = np.linalg.inv(M.toarray())
    for norm in (lambda f: np.linalg.norm(f), lambda f: np.sqrt((f.T @ Minv @ f).item())):
        other = norm(r) / (norm(K @ phi) + lam[0] * norm(M @ phi))
        ratio = other / closed_form(lam_all[0], lam_all[39], 1e-3)
        assert ratio > 3 or ratio < 1 / 3, ratio  # achieved: 18 for both


def unfold(elements: int):
    """The shipped unfold with ``elements`` per beam, and its structure."""
    text = (SCENARIOS / "l_beam_unfold.toml").read_text()
    assert text.count("elements = 8\n") == 2
    return text.replace("elements = 8\n", f"elements = {elements}\n")


@pytest.mark.parametrize("case", ["clamped unfold", "free beam"])
@pytest.mark.parametrize("eps", [1e-2, 1e-4])
def test_closed_form_on_a_structure(case, eps, tmp_path):
    # Eigenpairs of an FE model from the package's cold solver, one of them perturbed; K^+ is
    # the package's (for the free beam the inertia-relief pseudo-inverse, whose energy norm
    # of a self-equilibrated force is that of K's Moore-Penrose inverse).
    if case == "clamped unfold":
        p = tmp_path / "unfold.toml"
        p.write_text(unfold(8))
        st = build_structure(load_scenario(p))
        asm = assemble(st, np.radians([45.0]))
    else:
        st, asm, _ = modes_of(cantilever(base="free", elements=12), 1)
    rigid = asm.rigid[:, list(asm.rigid_dirs)] if asm.free else None
    lam_all, X, base, _ = eigen_pairs(asm.K, asm.M, 8, rigid, asm.reference_dofs)
    solve = stiffness_solver(asm.K, asm.M, rigid, asm.reference_dofs)
    K, M = sp.csr_matrix(asm.K), sp.csr_matrix(asm.M)
    lam, phi = perturbed(K, M, X, 7, eps)
    res = pair_residuals(K, M, lam, phi, solve)
    want = closed_form(lam_all[0], lam_all[7], eps)
    # The solved pairs' own residuals (below 1e-11 here) enter at that level relative to
    # r_i ~ eps sqrt(lam_8 / lam_1) / 2 >= 1e-3: 1e-6 relative leaves a margin of 1e3.
    assert base.relative.max() < 1e-11
    assert res.relative[0] == pytest.approx(want, rel=1e-6)


def test_bounds_hold_on_the_closed_form(built_pencil):
    # The first-order bound of pair_residuals: some eigenvalue within rho of mu = 1 / lam
    # (relative), with rho <= 2 r / (1 - r). The exact eigenvalue lam_1 is known here.
    K, M, X, lam_all, Kinv = built_pencil
    for eps in (1e-1, 1e-2, 1e-3):
        lam, phi = perturbed(K, M, X, 39, eps)
        r = pair_residuals(K, M, lam, phi, lambda F: Kinv @ F).relative[0]
        assert abs(lam_all[0] / lam[0] - 1) <= 2 * r / (1 - r)


def test_threshold_is_the_larger_of_the_tolerance_and_the_floor():
    res = PairResiduals(np.array([0.5 * RESIDUAL_TOL, 2 * RESIDUAL_TOL, 2 * RESIDUAL_TOL,
                                  np.nan]),
                        np.array([np.nan, 0.1 * RESIDUAL_TOL, 0.3 * RESIDUAL_TOL, np.nan]))
    assert res.threshold == pytest.approx([RESIDUAL_TOL, RESIDUAL_TOL,
                                           0.3 * FLOOR_FACTOR * RESIDUAL_TOL, RESIDUAL_TOL])
    assert res.accepted.tolist() == [True, False, True, False]  # a NaN residual never passes


def test_floor_scales_as_the_residual_of_a_pair_exact_for_entrywise_perturbations(
        built_pencil):
    # The floor's meaning: the residual left by a relative error u in each entry of K and M
    # (a backward-stable solve at best; also the rounding of K phi - lam M phi itself). The
    # exact pairs of the pencil are evaluated against K and M with every entry off by a
    # relative c u, random symmetric signs, c = 1000 so that this dominates the rounding of
    # the evaluation: their residuals must sit near c floors. Not at: the floor sums a row's
    # entries coherently (the componentwise bound) and a random perturbation does not, so
    # residual / (c floor) is below 1 by about the square root of the entries per row.
    K, M, X, lam_all, _ = built_pencil
    u, c = np.finfo(float).eps / 2, 1000.0
    rng = np.random.default_rng(3)

    def off(A):
        S = np.sign(rng.standard_normal(A.shape))
        S = np.triu(S) + np.triu(S, 1).T
        return sp.csr_matrix(A + c * u * np.abs(A) * S)

    K1, M1 = off(K.toarray()), off(M.toarray())
    Kinv = np.linalg.inv(K1.toarray())
    res = pair_residuals(K1, M1, lam_all, X, lambda F: Kinv @ F, all_floors=True)
    ratio = res.relative / (c * res.floor)
    # Achieved 0.13 to 0.83 over the 40 pairs (40 entries per row of K).
    assert 0.05 < ratio.min() and ratio.max() < 1.5, (ratio.min(), ratio.max())
