"""Solving a sequence of slowly varying sparse systems with one LU kept across them.

The full-order references solve ``A_i x = b`` at every time step with a matrix that moves
a little from step to step (the configuration, the rates). Factoring each A_i is most of a
step's cost on a large model. Here the LU of an earlier matrix A_0 is kept, and each
solve is refined against the exact current matrix (iterative refinement, e.g. Higham,
Accuracy and Stability of Numerical Algorithms, 2nd ed., Ch. 12):

    x_0 = A_0^-1 b,   r_k = b - A x_k,   x_{k+1} = x_k + A_0^-1 r_k,

which contracts the error by about rho = ||I - A_0^-1 A|| per sweep. A solve is accepted
when its componentwise backward error (Oettli & Prager; Higham, Sec. 7.2)

    max_i |r_i| / (|A| |x| + |b|)_i

is at most ``BACKWARD`` (|A| taken as that of A_0, which differs from A by the drift only):
x is then the exact solution of a system within a few units of round-off of the current one
in every entry, as LAPACK's refined solves (``dgerfs``) make it and at least as close as a
direct LU solve of the current matrix. (A normwise test would not do: on a fine mesh ||A|| is
the stiffness of the shortest elements, and a residual of eps ||A|| ||x|| leaves errors of
~kappa eps in the slow modes that the outputs are made of.) When the sweeps stop halving
it, the best iterate is accepted if it is below ``STAGNANT``, else the current matrix is
factored and solved directly, as a fresh solve would be; so is it after ``MAX_SWEEPS``. A
solve that needed more than ``CHEAP_SWEEPS`` leaves the factor stale, so that the next one
factors afresh.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

#: Accepted componentwise backward error (2 units of round-off, LAPACK dgerfs' eps with a
#: little room for the drift of |A|).
BACKWARD = 2 * np.finfo(float).eps
#: Accepted, the best iterate, when the sweeps stop halving it: the Woodbury step is not
#: backward stable on a stiff matrix, so the sweeps can level off above BACKWARD. A direct
#: solve with SuperLU's default ordering (what the full-order step did before) reaches only
#: 3.5e-11 on the Newmark matrix of the 20,232-DOF unfold, the symmetric ordering 4e-16.
STAGNANT = 1e-12
#: At most this many sweeps before the current matrix is factored.
MAX_SWEEPS = 8
#: A solve that needed more sweeps than this factors afresh next time.
CHEAP_SWEEPS = 4


@dataclass(frozen=True)
class DenseLU:
    """LAPACK's LU of a dense matrix (``scipy.linalg.lu_factor``), solved like SuperLU."""

    lu: np.ndarray
    piv: np.ndarray

    def solve(self, b: np.ndarray) -> np.ndarray:
        return sla.lu_solve((self.lu, self.piv), b, check_finite=False)


def factorize(A: sp.spmatrix | np.ndarray, sparse: Callable = spla.splu):
    """The LU of A: :class:`DenseLU` for a dense array, ``sparse(A)`` for a sparse matrix
    (SuperLU's default ordering unless given)."""
    if isinstance(A, np.ndarray):
        return DenseLU(*sla.lu_factor(A, check_finite=False))
    return sparse(A)


@dataclass(frozen=True)
class KeptLU:
    """A factorization kept for later, nearby matrices.

    Attributes
    ----------
    lu : the LU of A_0
    scale : |A_0| (sparse or dense), for the backward error
    stale : factor afresh next time
    cols : (c,) int or None, the columns (and rows) of the block that is taken exactly
    Z : (n, c) ``A_0^-1 E`` (E the identity's columns ``cols``)
    B : (c, c) ``E^T A_0 E``
    """

    lu: spla.SuperLU | DenseLU
    scale: sp.spmatrix | np.ndarray
    stale: bool = False
    cols: np.ndarray | None = None
    Z: np.ndarray | None = None
    B: np.ndarray | None = None


def _block_solver(kept: KeptLU, block: np.ndarray):
    """r -> (A_0 + E D E^T)^-1 r with D = block - B the block's change since A_0
    (Woodbury: ``x = y - Z (I + D Z_c)^-1 D y_c``, y = A_0^-1 r)."""
    if kept.cols is None or not len(kept.cols):
        return kept.lu.solve
    c = kept.cols
    D = block - kept.B
    small = DenseLU(*sla.lu_factor(np.eye(len(c)) + D @ kept.Z[c], check_finite=False))

    def solve(r):
        y = kept.lu.solve(r)
        return y - kept.Z @ small.solve(D @ y[c])

    return solve


def _backward_error(r: np.ndarray, s: np.ndarray) -> float:
    """max |r_i| / s_i, with 0/0 = 0 (a zero row of a zero right-hand side)."""
    nz = s > 0
    if np.any(r[~nz]):
        return np.inf
    return float(np.max(np.abs(r[nz]) / s[nz])) if nz.any() else 0.0


def kept_solve(kept: KeptLU | None, matvec: Callable[[np.ndarray], np.ndarray],
               b: np.ndarray, factor: Callable[[], tuple[spla.SuperLU | DenseLU, object]],
               cols: np.ndarray | None = None, block: np.ndarray | None = None
               ) -> tuple[np.ndarray, KeptLU]:
    """x with ``A x = b`` to round-off (componentwise backward error ``BACKWARD``), A the
    current matrix.

    Parameters
    ----------
    kept : the factor of an earlier matrix, or None
    matvec : x -> A x for x (n,) or (n, c), the current matrix
    b : (n,) right-hand side
    factor : () -> (LU of the current matrix, |A| as a matrix), called when the kept one
        will not do
    cols : (c,) int, optional: rows and columns where A changes most (a joint's block); the
        change of that block is taken exactly with the kept factor (Woodbury's identity,
        e.g. Golub & Van Loan, Sec. 2.1.4), so that only the rest needs sweeps
    block : (c, c), ``A[cols][:, cols]`` of the current matrix (with cols)

    Returns
    -------
    x : (n,)
    kept : the factor to keep for the next solve
    """
    if kept is not None and not kept.stale:
        solve = _block_solver(kept, block)
        x = solve(b)
        ab = np.abs(b)
        previous, best = np.inf, (np.inf, x)
        for sweep in range(MAX_SWEEPS + 1):
            r = b - matvec(x)
            berr = _backward_error(r, kept.scale @ np.abs(x) + ab)
            best = min(best, (berr, x), key=lambda p: p[0])
            if berr <= BACKWARD:
                return x, replace(kept, stale=sweep > CHEAP_SWEEPS)
            if berr > 0.5 * previous or sweep == MAX_SWEEPS:  # stagnant: keep the best
                if best[0] <= STAGNANT:
                    return best[1], replace(kept, stale=sweep > CHEAP_SWEEPS)
                break
            previous = berr
            x = x + solve(r)
    lu, scale = factor()
    n = len(b)
    if cols is None or not len(cols):
        return lu.solve(b), KeptLU(lu, scale)
    E = np.zeros((n, len(cols)))
    E[cols, np.arange(len(cols))] = 1.0
    return lu.solve(b), KeptLU(lu, scale, False, cols, lu.solve(E), block)
