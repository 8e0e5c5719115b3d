"""Solving a sequence of slowly varying sparse systems with one LU kept across them.

The full-order references solve ``A_i x = b`` at every time step with a matrix that moves
a little from step to step (the configuration, the rates). Factoring each A_i is most of a
step's cost on a large model. Here the LU of an earlier matrix A_0 is kept, and each
solve is refined against the exact current matrix (iterative refinement, e.g. Higham,
Accuracy and Stability of Numerical Algorithms, 2nd ed., Ch. 12):

    x_0 = A_0^-1 b,   r_k = b - A x_k,   x_{k+1} = x_k + A_0^-1 r_k,

which contracts the error by about rho = ||I - A_0^-1 A|| per sweep. A solve is accepted
when its normwise backward error ``||r||_inf / (||A||_inf ||x||_inf + ||b||_inf)`` is at most
``BACKWARD`` (a few units of round-off): x is then the exact solution of a matrix and
right-hand side within round-off of the current ones, which is all a direct LU solve of the
current matrix guarantees too (forward errors of both are ~kappa times that). When the
sweeps stop contracting (by ``RHO_MAX`` each) or take more than ``MAX_SWEEPS``, the current
matrix is factored and solved directly, as a fresh solve would be; a solve that needed more
than ``CHEAP_SWEEPS`` leaves the factor stale, so that the next one factors afresh.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

#: Accepted normwise backward error (8 units of round-off: a direct solve of SuperLU with
#: pivot growth reaches a few).
BACKWARD = 8 * np.finfo(float).eps
#: Each sweep must shrink the residual at least this much, or the kept factor is too far off.
RHO_MAX = 0.2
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
    """A factorization kept for later, nearby matrices: ``norm`` the infinity norm of the
    matrix it factors; ``stale``: factor afresh next time."""

    lu: spla.SuperLU | DenseLU
    norm: float
    stale: bool = False


def kept_solve(kept: KeptLU | None, matvec: Callable[[np.ndarray], np.ndarray],
               b: np.ndarray, factor: Callable[[], tuple[spla.SuperLU | DenseLU, float]]
               ) -> tuple[np.ndarray, KeptLU]:
    """x with ``A x = b`` to round-off (backward error ``BACKWARD``), A the current matrix.

    Parameters
    ----------
    kept : the factor of an earlier matrix, or None
    matvec : x -> A x, the current matrix
    b : (n,) right-hand side
    factor : () -> (LU of the current matrix, its infinity norm), called when the kept
        one will not do

    Returns
    -------
    x : (n,)
    kept : the factor to keep for the next solve
    """
    if kept is not None and not kept.stale:
        x = kept.lu.solve(b)
        scale = np.abs(b).max()
        previous = np.inf
        for sweep in range(MAX_SWEEPS + 1):
            r = b - matvec(x)
            res = np.abs(r).max()
            if res <= BACKWARD * (kept.norm * np.abs(x).max() + scale):
                return x, KeptLU(kept.lu, kept.norm, stale=sweep > CHEAP_SWEEPS)
            if res > RHO_MAX * previous or sweep == MAX_SWEEPS:
                break
            previous = res
            x = x + kept.lu.solve(r)
    lu, norm = factor()
    return lu.solve(b), KeptLU(lu, norm)
