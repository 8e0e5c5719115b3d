"""Warm-started eigen-solutions along a chain of neighbouring configurations.

The modal database solves the same structure at many nearby joint angles. From the third
point of a chain (:mod:`modal_db.build`) on, a point starts from the modes of the two points
before it:

1. **Transfer.** Their modes are carried into the new configuration in body axes,
   ``X_j = G(q) G(q_j)^T Phi_j`` (:func:`modal_db.assembly.body_axes`): a subtree that only
   turns with its joint keeps its components, so what is left to correct is the genuine
   change of the modes, not the rotation of the shapes.
2. **Start space** ``span[X_k, X_k-1]`` (:meth:`ChainLink.start`). It holds the linear
   extrapolation ``2 X_k - X_k-1``, so its Ritz pairs are O(h^2) off where one point's modes
   are O(h) off (``tests/test_warm.py`` measures the order). On the 21,024-DOF lattice boom
   with 1.84 deg steps its normwise backward errors are ~6e-10 with the transfer and ~8e-7
   without; its per-mode relative residuals (the test of step 5) are 1e-5 to 5e-3, so a
   Krylov block is still needed (benchmarks/README.md).
3. **One factorization.** The Ritz values of the start space place a shift sigma in the
   gap after the last wanted one, and ``K - sigma M`` is factored once
   (:mod:`modal_db.shifted`): its inertia is the Sturm count, its inverse the residuals'
   norm and the Krylov operator. (Without such a gap, K^+ takes those two roles and the
   Sturm count factors ``K - sigma M`` under the top cluster, as in a cold solve.)
4. **Block Krylov Rayleigh-Ritz** of (K, M) on ``span[X, A V_1, A V_2, ...]`` with
   ``A = (K - sigma M)^-1 M`` (shift-invert about sigma, so the modes next to the cut, the
   slowest to converge, come first), where each new block is A applied only to the Ritz
   vectors that have not yet converged (plus the oversampled ones that shield the top wanted
   pair): converged pairs are not expanded again (deflation, as in thick-restart Lanczos;
   Stewart, Matrix Algorithms II, Sec. 5.1). Blocks are orthogonalised twice against the
   basis (CGS2, "twice is enough", Giraud et al., Numer. Math. 101, 2005) and made
   orthonormal by SVQB (Stathopoulos & Wu, SIAM J. Sci. Comput. 23, 2002), which drops
   dependent directions instead of amplifying them.
5. **The cold solve's acceptance test**: the per-mode relative residual of every wanted
   pair against :attr:`~modal_db.modes.PairResiduals.threshold`, in the norm of
   ``K - sigma M`` (:func:`modal_db.shifted.shifted_residuals`, an upper bound on the
   energy-norm residual of :func:`modal_db.modes.pair_residuals` once the count holds),
   used to decide which pairs a block expands and recomputed from the final vectors, and
   the Sturm count (:func:`modal_db.shifted.shifted_missed`), which proves that no mode
   below the shift was skipped. Failing either, the caller falls back to a cold solve.

The projected matrices are grown block by block (never recomputed) and the residuals of the
Ritz pairs are formed from the stored products ``K Q`` and ``M Q``. Everything is
deterministic: the result depends only on the arguments.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from .assembly import body_axes
from .modes import (
    DENSE_LIMIT,
    PairResiduals,
    eigen_pairs,
    missed_modes,
    normalised,
    pair_residuals,
    rigid_projector,
    stiffness_solver,
)
from .shifted import gap_shift, shifted_missed, shifted_pencil, shifted_residuals

#: Krylov blocks a warm start may add before it gives up and falls back to the cold solve.
#: A start space that misses the test by a little passes after one block; one that misses by
#: orders of magnitude converges at a rate set by the gap between the last wanted eigenvalue
#: and the next ones, and a cold solve is cheaper than the blocks it would take (a cold
#: solve costs about five blocks on the lattice boom).
WARM_BLOCKS = 2
#: Extra Ritz vectors carried along a chain beyond the stored modes: a cluster of close
#: eigenvalues straddling the last wanted one then does not stall its convergence.
OVERSAMPLE = 4
#: A new direction whose norm fell below this fraction in the orthogonalisation is already
#: in the basis (a converged Ritz vector): dropped, it would only add round-off. 1e-10 keeps
#: directions two orders above what CGS2 leaves of a dependent one (~1e-12 on these models).
_DROP = 1e-10


def _orthonormal(Y: np.ndarray) -> np.ndarray:
    """Orthonormal basis of the significant column space of Y (n, p), shape (n, r), r <= p.

    SVQB (Stathopoulos & Wu, SIAM J. Sci. Comput. 23, 2002): with D the column norms and
    ``D^-1 Y^T Y D^-1 = U S U^T``, the basis is ``Y D^-1 U S^-1/2`` over the eigenvalues
    above ``_DROP**2 max(S)``; directions below that are dependent (a converged Ritz vector
    expanded again) and are dropped instead of turned into noise. Done twice, like CholQR2,
    for orthogonality to round-off; all BLAS-3.
    """
    for _ in range(2):
        G = Y.T @ Y
        d = 1.0 / np.sqrt(np.diag(G))
        S, U = np.linalg.eigh(G * d[:, None] * d[None, :])
        keep = S > _DROP**2 * S[-1]
        Y = Y @ (d[:, None] * U[:, keep] / np.sqrt(S[keep]))
    return Y


def _combine(blocks: list[np.ndarray], W: np.ndarray) -> np.ndarray:
    """``[B_1, B_2, ...] @ W`` without concatenating the blocks, shape (n, W.shape[1])."""
    out, row = None, 0
    for b in blocks:
        part = b @ W[row:row + b.shape[1]]
        out = part if out is None else out + part
        row += b.shape[1]
    return out


def warm_eigen_pairs(K: sp.spmatrix, M: sp.spmatrix, count: int, start: np.ndarray,
                     solve=None, rigid: np.ndarray | None = None,
                     reference_dofs: np.ndarray | None = None, blocks: int = WARM_BLOCKS,
                     width: int | None = None
                     ) -> tuple[np.ndarray, np.ndarray, PairResiduals, str]:
    """The lowest ``count`` elastic pairs of (K, M), warm-started from nearby modes.

    A Ritz set that passes the residual test is a set of true eigenpairs, but not
    necessarily the lowest: a mode far from ``span(start)`` can be missed. Callers keep
    guard modes beyond those they track and track across neighbours, which shows such a gap
    as a lost match.

    One factorization: with oversampling (width > count) and a gap after the count-th Ritz
    value of the start space, ``K - sigma M`` with sigma in that gap gives the Sturm count,
    the residuals' norm and the Krylov blocks (:mod:`modal_db.shifted`). Otherwise, or if
    ``solve`` is given, K^+ gives the norm and the blocks and the Sturm count factors
    ``K - sigma M`` under the top cluster (:func:`modal_db.modes.missed_modes`).

    Parameters
    ----------
    K, M
        Symmetric sparse matrices, shape (n, n).
    count
        Number of pairs that must pass the residual test.
    start
        Approximate eigenvectors, or a basis of a space close to the wanted eigenvectors,
        shape (n, s), s >= count.
    solve
        ``b -> K^+ b`` from :func:`modal_db.modes.stiffness_solver`: use K^+ (the two
        factorizations) even where a shift could be placed.
    rigid, reference_dofs
        As :func:`modal_db.modes.eigen_pairs`, for a free structure.
    blocks
        Maximum number of Krylov blocks beyond ``start``.
    width
        Ritz pairs kept, p, count <= p <= s (default s); the p - count beyond the wanted
        ones are oversampling, expanded at every block.

    Returns
    -------
    lam : (p,) eigenvalues, rad^2/s^2, ascending (only the first ``count`` are checked)
    V : (n, p) mass-normalised vectors, largest entry positive
    residuals : PairResiduals of the first ``count`` pairs
    status : str
        ``"warm"`` if the first ``count`` pairs passed the residual test and the Sturm check;
        ``"missed"`` if they passed the residual test but the Sturm count shows a mode below
        them that they skip; ``"failed"`` otherwise. The arrays are not to be used unless
        ``"warm"``.
    """
    K = sp.csr_matrix(K)
    M = sp.csr_matrix(M)
    p = start.shape[1] if width is None else width
    rm, project = rigid_projector(M, rigid)
    if project is None:
        def project(x: np.ndarray) -> np.ndarray:
            return x
    Q = [_orthonormal(project(np.asarray(start, dtype=float)))]
    if Q[0].shape[1] < p:  # the start spans fewer directions than pairs asked for
        return (np.zeros(p), np.zeros((K.shape[0], p)),
                PairResiduals(np.full(count, np.inf), np.zeros(count)), "failed")
    KQ, MQ = [K @ Q[0]], [M @ Q[0]]
    A, B = Q[0].T @ KQ[0], Q[0].T @ MQ[0]
    lam, W = _ritz(A, B, p)
    pencil = None
    if solve is None:
        sigma = gap_shift(lam, count)
        pencil = None if sigma is None else shifted_pencil(K, M, sigma)
        if pencil is None:
            solve = stiffness_solver(K, M, rigid, reference_dofs)
    measure = _measure(K, M, count, solve, pencil, rm)
    op = solve if pencil is None else pencil.solve
    for _ in range(blocks + 1):
        lam, V, res = measure(lam, _combine(Q, W))
        open_ = np.flatnonzero(~res.accepted)
        if open_.size == 0 or len(Q) > blocks:
            break
        grow = np.concatenate([open_, np.arange(count, p)])
        # A v = op M v for the Ritz vectors to expand (K^+ M or (K - sigma M)^-1 M): M v
        # from the stored M Q (the Ritz vectors' scaling does not matter here).
        Y = _new_block(project(op(_combine(MQ, W[:, grow]))), Q)
        if Y is None:
            break
        KY, MY = K @ Y, M @ Y
        # Grow the projected pencil by one block row and column.
        QKY, QMY = _stack_t(Q, KY), _stack_t(Q, MY)
        A = np.block([[A, QKY], [QKY.T, Y.T @ KY]])
        B = np.block([[B, QMY], [QMY.T, Y.T @ MY]])
        Q.append(Y)
        KQ.append(KY)
        MQ.append(MY)
        lam, W = _ritz(A, B, p)
    r = rm.shape[1]
    if pencil is not None and shifted_missed(pencil, lam, count, r):
        # The count does not hold, so neither does the shifted norm's bound (it needs the
        # count): the residuals again in the energy norm, which says "failed" or "missed".
        # Only a start that is refused pays this second factorization.
        solve = stiffness_solver(K, M, rigid, reference_dofs)
        res = _measure(K, M, count, solve, None, rm)(lam, V)[2]
        return lam, V, res, "missed" if np.all(res.accepted) else "failed"
    status = "warm" if np.all(res.accepted) else "failed"
    # Pairs that pass the residual test are eigenpairs, but a mode far from the start space
    # can be missing: the Sturm count proves none below the wanted ones is.
    if status == "warm" and pencil is None and missed_modes(K, M, lam[:count], r):
        status = "missed"
    return lam, V, res, status


def _ritz(A: np.ndarray, B: np.ndarray, p: int) -> tuple[np.ndarray, np.ndarray]:
    """The lowest p Ritz pairs of the projected pencil (A, B): values (p,), vectors (s, p)."""
    return sla.eigh(0.5 * (A + A.T), 0.5 * (B + B.T), subset_by_index=[0, p - 1])


def _measure(K, M, count: int, solve, pencil, rm: np.ndarray):
    """``(lam, V) -> (lam, V, residuals)``: the cold solve's normalisation, and the
    residuals of the first ``count`` pairs in the energy norm (``solve`` = K^+) or in the
    shifted pencil's norm (:func:`modal_db.shifted.shifted_residuals`)."""
    Mrm = M @ rm

    def measure(lam: np.ndarray, V: np.ndarray):
        lam, V, KV, MV = normalised(K, M, lam, V)
        if pencil is None:
            c = slice(0, count)
            return lam, V, pair_residuals(K, M, lam[c], V[:, c], solve, KV[:, c], MV[:, c])
        res = shifted_residuals(pencil, K, M, lam, V, KV, MV, (rm, V), (Mrm, MV), count)
        return lam, V, res

    return measure


def _new_block(Y: np.ndarray, Q: list[np.ndarray]) -> np.ndarray | None:
    """Y orthogonalised twice against the basis blocks Q (CGS2), directions already in it
    dropped, orthonormal; None if nothing is left."""
    before = _col_norms(Y)
    for _ in range(2):
        for q in Q:
            Y -= q @ (q.T @ Y)
    Y = Y[:, _col_norms(Y) > _DROP * before]
    if Y.shape[1] == 0:
        return None
    return _orthonormal(Y)


def _col_norms(X: np.ndarray) -> np.ndarray:
    """Euclidean norm of each column of X (n, p)."""
    return np.sqrt(np.einsum("ij,ij->j", X, X))


def _stack_t(Q: list[np.ndarray], Z: np.ndarray) -> np.ndarray:
    """``[Q_1, Q_2, ...]^T Z``, shape (sum of block widths, Z.shape[1])."""
    return np.vstack([q.T @ Z for q in Q])


@dataclass(frozen=True)
class ChainLink:
    """What the next point of a chain starts from: this point's modes and, if there was
    one, the point before it.

    Attributes
    ----------
    axes : csr_matrix (n, n) or None
        Body-to-base rotation of the reduced DOFs at this point (:func:`body_axes`); None
        when the chain is not warm-started.
    shapes : ndarray (n, p)
        This point's mass-normalised modes, oversampled ones included.
    previous : ChainLink or None
        The point before (its own ``previous`` dropped: two points are all a start uses).
    """

    axes: sp.csr_matrix | None
    shapes: np.ndarray
    previous: ChainLink | None = None

    def start(self, axes: sp.csr_matrix) -> np.ndarray:
        """The start space at a point with body axes ``axes``: ``[Phi_k, Phi_k-1]``, each
        carried over as ``G(q) G(q_j)^T Phi_j``, shape (n, p) or (n, 2 p).

        Why two points: for modes varying smoothly with q, the span of two neighbours holds
        the linear extrapolation ``2 Phi_k - Phi_k-1`` (error O(h^2) instead of the O(h) of
        ``Phi_k`` alone), and the Rayleigh-Ritz picks the best combination, also where two
        modes mix in a veering. On the lattice boom it passes the residual test with no
        Krylov block at all on most points (benchmarks/README.md).
        """
        links = [self] if self.previous is None else [self, self.previous]
        return np.column_stack([axes @ (ln.axes.T @ ln.shapes) for ln in links])


@dataclass(frozen=True)
class ChainStep:
    """One solved chain point.

    Attributes
    ----------
    lam : (keep,) eigenvalues, rad^2/s^2
    shapes : (n, keep) mass-normalised modes
    residuals : PairResiduals of the keep pairs
    warm : bool, the pairs come from an accepted warm start
    tried : bool, a warm start was attempted
    link : ChainLink for the next point
    stiffness : callable or None
        ``b -> K^+ b`` (:func:`modal_db.modes.stiffness_solver`) where the point factored K
        (a cold solve), for the point's static solves (:func:`modal_db.inertial.inertial_maps`);
        None at a warm point, which factored only K - sigma M.
    """

    lam: np.ndarray
    shapes: np.ndarray
    residuals: PairResiduals
    warm: bool
    tried: bool
    link: ChainLink
    stiffness: object = None


def chain_step(structure, asm, keep: int, warm_start: bool = True,
               prev: ChainLink | None = None) -> ChainStep:
    """Modes of one chain point: warm-started from the two points before it, else cold.

    The same pencil, rigid deflation and acceptance test as :func:`modal_db.modes.eigen_pairs`
    (at a warm point in the norm of its one factorization, which bounds the energy norm:
    :mod:`modal_db.shifted`); a chain's first two points, a small model (dense solve) or a
    rejected warm start is solved cold with :func:`modal_db.modes.eigen_pairs`.
    ``keep + OVERSAMPLE`` pairs are computed (fewer if the model has fewer elastic DOFs) and
    the extra ones carried forward.

    Parameters
    ----------
    structure, asm
        The structure and its assembly at this point.
    keep
        Pairs returned.
    warm_start
        False: always cold.
    prev
        The previous point's :attr:`ChainStep.link`; None at a chain's first point.
    """
    rigid = asm.rigid[:, list(asm.rigid_dirs)] if asm.free else None
    sparse = asm.n > DENSE_LIMIT
    want = keep + (OVERSAMPLE if warm_start and sparse else 0)
    want = min(want, asm.n - (0 if rigid is None else rigid.shape[1]))
    # The body axes are only needed to carry modes to the next point.
    G = body_axes(structure, asm) if warm_start and sparse else None
    tried = warm = False
    # Warm from the third point of a chain on: from one predecessor only, the start space is
    # O(h) off and needs several Krylov blocks, which cost more than the cold solve.
    if prev is not None and prev.previous is not None and warm_start and sparse \
            and prev.shapes.shape[1] == want:
        tried = True
        # One factorization, K - sigma M (modal_db.shifted); the cold solve factors K and
        # K - sigma M.
        lam, V, res, status = warm_eigen_pairs(asm.K, asm.M, keep, prev.start(G), None,
                                               rigid, asm.reference_dofs, width=want)
        warm = status == "warm"
    solve = None
    if not warm:
        # The cold solve's K^+ (ARPACK's operator, the residuals' norm) serves the point's
        # static solves too.
        solve = stiffness_solver(asm.K, asm.M, rigid, asm.reference_dofs)
        lam, V, res, _ = eigen_pairs(asm.K, asm.M, want, rigid, asm.reference_dofs, solve=solve)
    link = ChainLink(G, V, None if prev is None else ChainLink(prev.axes, prev.shapes))
    return ChainStep(lam[:keep], V[:, :keep], res[:keep], warm, tried, link, solve)
