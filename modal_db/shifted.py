"""One factorization for a warm start: the Sturm count and the residuals' norm from K - sigma M.

A warm start (:mod:`modal_db.warm`) has Ritz values before it factors anything, so it can
place the Sturm shift in the gap between the last checked Ritz value and the next one
(:func:`gap_shift`) and factor ``A = K - sigma M`` once (:func:`shifted_pencil`). That one
``L D L^T`` gives

* the count: its negative pivots are the eigenvalues below sigma (Sylvester's law of
  inertia); equal to the rigid modes plus the checked pairs, it proves that no eigenvalue
  below sigma was skipped (:func:`shifted_missed`). sigma lies above the top checked pair,
  so this proves a little more than :func:`modal_db.modes.missed_modes`, whose shift sits
  just under it;
* the Krylov blocks: ``A^-1 M`` is shift-invert about sigma, which brings out first the
  modes next to the cut, those a warm start converges slowest;
* a residual norm no more lenient than the energy norm of
  :func:`modal_db.modes.pair_residuals` (:func:`shifted_residuals`), proved next.

**Why ``r^T A^-1 r`` bounds ``r^T K^+ r``.** Let V (n, p) be the M-orthonormal Ritz vectors
of a Rayleigh-Ritz on a basis Q, Theta their Ritz values, R = K V - M V Theta, and
B = [V, Z] an M-orthonormal basis of the elastic space (rigid modes apart). Galerkin gives
``Q^T R = 0``, so ``V^T r = 0`` for every residual r, and ``V^T K Z = R^T Z``. In the basis
B, with ``D = Theta - sigma I``:

    B^T A B = [[D, R^T Z], [Z^T R, Z^T A Z]],   B^T K B = [[Theta, R^T Z], [Z^T R, Z^T K Z]].

For y with ``V^T y = 0`` (and no rigid part), ``y^T A^-1 y = w^T S_A^-1 w`` and
``y^T K^+ y = w^T S_K^-1 w`` with ``w = Z^T y`` and the Schur complements
``S_A = Z^T A Z - Z^T R D^-1 R^T Z``, ``S_K = Z^T K Z - Z^T R Theta^-1 R^T Z``. By
Haynsworth's inertia additivity, ``In(A) = In(D) + In(S_A)`` (the rigid block of A is
-sigma I and uncoupled): when the count holds (the negative pivots are the rigid modes plus
the Ritz values below sigma), S_A has no negative eigenvalue and, A being regular, is
positive definite. Then

    S_K - S_A = sigma I + Z^T R [(Theta - sigma)^-1 - Theta^-1] R^T Z
              >= -sum_{theta_i < sigma} sigma / (theta_i (sigma - theta_i)) Z^T r_i r_i^T Z
              >= -beta S_A,   beta = sum_{theta_i < sigma} sigma r_i^T A^-1 r_i
                                                         / (theta_i (sigma - theta_i)),

the last step by Cauchy-Schwarz in the S_A inner product, ``(r_i^T Z x)^2 <=
(r_i^T A^-1 r_i) (x^T S_A x)``. So ``S_K >= (1 - beta) S_A`` and, for beta < 1,

    r^T K^+ r <= r^T A^-1 r / (1 - beta)

for every residual r of the Ritz pairs. beta is second order in the residuals (measured
1e-10 to 2e-8 on the lattice boom's warm starts), and the bound is close: the residuals of
:func:`shifted_residuals` are 1.03 to 1.15 times those of
:func:`modal_db.modes.pair_residuals` there (``tests/test_shifted.py`` checks both the order
and the bound on a small model against dense eigenpairs).

With ``rho = ||r||_{K^+} / ||v||_K`` (the quantity whose bounds
:func:`modal_db.modes.pair_residuals` states: eigenvalue within rho relative, shape angle
within rho / g), the residual reported is ``sqrt(r^T A^-1 r / (1 - beta)) / (2 ||v||_K)``
>= rho / 2, measured against the same tolerance: ``pair_residuals`` reports about rho / 2
for a pair this close (its denominator ``||K v|| + lam ||M v||`` is 2 ||v||_K to first
order), so passing here carries the same bounds.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .modes import (
    RESIDUAL_TOL,
    UNIT_ROUNDOFF,
    PairResiduals,
    rounding_pattern,
    shifted_factor,
)

#: Relative gap between the last checked Ritz value and the next, lam_(c+1) / lam_c - 1,
#: below which no shift is placed between them (the warm start then uses K^+ and the
#: Sturm count just under its top cluster, as a cold solve does). A shift too close to a
#: Ritz value makes A nearly singular there; 1e-3 (5e-4 in frequency) is five times the
#: package's degeneracy rule (DEGENERATE_GAP, 1e-4 in frequency) and leaves the shift at
#: least 5e-4 (relative) from both.
GAP_MIN = 1e-3


@dataclass(frozen=True)
class ShiftedPencil:
    """``A = K - sigma M`` factored once.

    Attributes
    ----------
    sigma : float
        The shift, rad^2/s^2.
    solve : callable
        ``b -> A^-1 b`` for b of shape (n,) or (n, p).
    negatives : int
        Negative pivots of A: the eigenvalues of (K, M) below sigma, rigid modes included.
    """

    sigma: float
    solve: object
    negatives: int


def gap_shift(lam: np.ndarray, count: int) -> float | None:
    """The shift between the ``count``-th and the next of the ascending Ritz values ``lam``
    (rad^2/s^2): their geometric mean, so that it sits as far from either in relative
    terms. None where there is no next value or the gap is below :data:`GAP_MIN`."""
    if count < 1 or lam.shape[0] <= count:
        return None
    lo, hi = float(lam[count - 1]), float(lam[count])
    if not (lo > 0.0 and hi > lo * (1.0 + GAP_MIN)):
        return None
    return float(np.sqrt(lo * hi))


def shifted_pencil(K: sp.spmatrix, M: sp.spmatrix, sigma: float) -> ShiftedPencil | None:
    """Factor ``K - sigma M`` (:func:`modal_db.modes.shifted_factor`); None where SuperLU
    pivoted off the diagonal (its pivots are then no count)."""
    lu, negatives = shifted_factor(K, M, sigma)
    if negatives is None:
        return None
    return ShiftedPencil(sigma, lu.solve, negatives)


def shifted_residuals(pencil: ShiftedPencil, K: sp.spmatrix, M: sp.spmatrix,
                      lam: np.ndarray, V: np.ndarray, KV: np.ndarray, MV: np.ndarray,
                      Y: tuple[np.ndarray, ...], MY: tuple[np.ndarray, ...], checked: int,
                      all_floors: bool = False) -> PairResiduals:
    """Per-mode relative residuals of the first ``checked`` Ritz pairs in the norm of A,
    each an upper bound on rho / 2 (module docstring) provided the count holds.

    Parameters
    ----------
    pencil : the factored shift
    K, M : (n, n) sparse
    lam : (p,) Ritz values, rad^2/s^2, ascending;  V, KV, MV : (n, p) the M-orthonormal
        Ritz vectors and their products
    Y, MY : blocks of the M-orthonormal rigid modes and all p Ritz vectors, (n, r) and
        (n, p), and their products with M: residuals and floors are projected off them (the
        Galerkin condition, to round-off)
    checked : pairs measured, all with lam below sigma
    all_floors : the floor of every pair, not only of those above RESIDUAL_TOL
    """
    c = slice(0, checked)
    lam_c, V_c = lam[c], V[:, c]
    R = KV[:, c] - MV[:, c] * lam_c
    _project_off(R, Y, MY)
    dot = functools.partial(np.einsum, "ij,ij->j")
    rr = np.abs(dot(R, pencil.solve(R)))
    sigma = pencil.sigma
    below = lam_c < sigma
    beta = float(np.sum(sigma * rr[below] / (lam_c[below] * (sigma - lam_c[below]))))
    floor = np.full(checked, np.nan)
    if not beta < 1.0:  # no bound: the pairs are too far from converged to be measured
        return PairResiduals(np.full(checked, np.inf), floor)
    grow = 1.0 / (1.0 - beta)
    den = 2.0 * np.sqrt(np.abs(dot(V_c, KV[:, c])))
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.sqrt(rr * grow) / den
    need = np.ones(rel.shape, bool) if all_floors else ~(rel <= RESIDUAL_TOL)
    if need.any():
        G = rounding_pattern(K, M, lam_c[need], V_c[:, need])
        _project_off(G, Y, MY)
        with np.errstate(divide="ignore", invalid="ignore"):
            floor[need] = (UNIT_ROUNDOFF * np.sqrt(np.abs(dot(G, pencil.solve(G))) * grow)
                           / den[need])
    return PairResiduals(rel, floor)


def _project_off(X: np.ndarray, Y: tuple[np.ndarray, ...], MY: tuple[np.ndarray, ...]
                 ) -> None:
    """``X -= M Y (Y^T X)`` in place, block by block (no copy of the blocks)."""
    for y, my in zip(Y, MY):
        if y.shape[1]:
            X -= my @ (y.T @ X)


def shifted_missed(pencil: ShiftedPencil, lam: np.ndarray, count: int, rigid_count: int
                   ) -> int:
    """How many eigenvalues below the shift the first ``count`` Ritz values (ascending, all
    below it) do not account for; non-zero also where a later Ritz value fell below the
    shift (a mode the checked ones skip) or the count is short (a checked value whose
    eigenvalue lies above the shift: the proof of :func:`shifted_residuals` then fails)."""
    if np.any(lam[:count] >= pencil.sigma):
        return count
    above = int(np.count_nonzero(lam[count:] < pencil.sigma))
    return max(above, abs(pencil.negatives - rigid_count - count))
