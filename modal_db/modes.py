"""Generalized eigen-solutions K phi = omega^2 M phi, for assembled structures and sub-models.

* One cold solver, :func:`eigen_pairs`: dense LAPACK ``eigh`` for small models, else sparse
  shift-invert Lanczos (ARPACK through ``scipy.sparse.linalg.eigsh``, mode 3) from a fixed
  start vector, with one factorization strategy for the inverse operator
  (:func:`stiffness_solver`: a symmetric minimum-degree ordering with diagonal pivots, chosen
  by measurement, about 3x less fill than SuperLU's default on the 20,000-DOF lattice,
  benchmarks/README.md). The warm-started chains of :mod:`modal_db.warm` use the same
  operator and acceptance tests.
* A free structure's K is singular: its rigid-body modes are not searched for, they are known
  exactly from the geometry (the columns of ``Assembly.rigid``), checked to satisfy K r = 0,
  and kept apart. The elastic modes come from the inertia-relief pseudo-inverse
  ``x = P K_c^+ P^T b`` with ``P = I - R (R^T M R)^-1 R^T M`` and K_c the stiffness with one
  node held (Craig & Kurdila, Fundamentals of Structural Dynamics, 2nd ed., Sec. 14.6). That
  operator maps the rigid subspace to zero, so Lanczos only sees elastic modes, ordered from
  the lowest, and never reports a rigid mode as elastic.
* Shapes are mass-normalised (Phi^T M Phi = I), signs fixed so that each shape's largest
  component is positive, and every pair, cold or warm-started (:mod:`modal_db.warm`), is
  checked by its per-mode relative residual (:func:`pair_residuals`) against
  ``max(RESIDUAL_TOL, FLOOR_FACTOR * floor)``, the floor being what round-off alone leaves
  in that residual.
* A Sturm-sequence check (:func:`missed_modes`) proves that no eigenvalue below the returned
  ones was skipped: by Sylvester's law of inertia, the number of negative pivots of
  ``K - sigma M = L D L^T`` is the number of eigenvalues below sigma (Bathe, Finite Element
  Procedures, 2nd ed., Sec. 11.4.3). A residual test cannot see a missed mode, since the
  pairs returned are then true eigenpairs, only not the lowest ones. A cold solve factors
  K (operator and residual norm) and ``K - sigma M`` (count); a warm start, which knows its
  Ritz values before it factors, needs only the second (:mod:`modal_db.shifted`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import ModeCountError, ModelError, SolverError

#: Below this many DOFs a dense solve is used (ARPACK needs k < n and gains nothing there).
DENSE_LIMIT = 300
#: Per-mode relative residual accepted (:func:`pair_residuals`) where round-off allows it:
#: each accepted frequency is then within about 1e-5 (relative) of an eigenfrequency of the
#: discrete model whatever the gaps, within ~4e-10 / g with a relative gap g, and each shape
#: within an angle of ~2e-5 / g of the exact one (the bounds in pair_residuals). Cold solves
#: were measured at 1e-9 (the lattice boom, 21,024 DOF) to 4e-6 (the 3D arm at 420 elements
#: per link) and 9e-6 (the unfold at 2,048 elements per beam; 1e-7 at 512); the warm starts
#: of the lattice boom pass at 3e-6 to 4e-6 on their start space (no Krylov block), and those
#: that made the 512-element unfold 1.1 % of the peak off Exudyn were at 1e-4 to 0.2.
RESIDUAL_TOL = 1e-5
#: Multiple of a pair's round-off floor (:attr:`PairResiduals.floor`) also accepted, where
#: that floor is above RESIDUAL_TOL / FLOOR_FACTOR: on a fine enough mesh no pair, however
#: exact, shows a smaller residual in float64. Cold solves were measured at 0.02 to 1.4
#: floors on clamped beams (the unfold at 8 to 2,048 elements per beam, the two-link and 3D
#: arms at 400 and 420); on a free base (the spacecraft) at up to 30 floors, but there the
#: residuals are below RESIDUAL_TOL (3e-7 at 200 elements per boom).
FLOOR_FACTOR = 10.0
#: Relative frequency gap below which modes are one degenerate group: the one degeneracy
#: rule of the package (mode groups in the database, the Sturm check's top cluster).
DEGENERATE_GAP = 1e-4


@dataclass(frozen=True)
class ModalSet:
    """Elastic modes of one configuration, kept apart from the rigid-body ones.

    Attributes
    ----------
    omega : ndarray, shape (k,)
        Circular frequencies, rad/s, ascending.
    shapes : ndarray, shape (n, k)
        Mass-normalised elastic mode shapes (reduced DOFs).
    rigid_shapes : ndarray, shape (n, r)
        Mass-normalised rigid-body modes (r = 6, 3 if planar, 0 if clamped).
    residuals : ndarray, shape (k,)
        Per-mode relative residual of each elastic pair (:func:`pair_residuals`).
    participation : ndarray, shape (k, 6)
        Phi^T M R: participation of each mode in the six unit rigid motions about the base
        origin (kg^0.5 for translations, kg^0.5 m for rotations).
    """

    omega: np.ndarray
    shapes: np.ndarray
    rigid_shapes: np.ndarray
    residuals: np.ndarray
    participation: np.ndarray

    @property
    def frequencies_hz(self) -> np.ndarray:
        """f = omega / (2 pi), Hz, shape (k,)."""
        return self.omega / (2.0 * np.pi)

    @property
    def effective_mass(self) -> np.ndarray:
        """Modal effective masses Gamma^2, shape (k, 6): kg for translations x, y, z and
        kg m^2 for rotations about the base axes. Summed over all modes of a clamped structure
        they give the mass (and inertia) moved by the base."""
        return self.participation**2

    @property
    def count(self) -> int:
        return self.omega.shape[0]


@dataclass(frozen=True)
class PairResiduals:
    """The per-mode relative residuals of p eigenpairs and their round-off floors.

    Attributes
    ----------
    relative : ndarray, shape (p,)
        r_i of :func:`pair_residuals`, dimensionless.
    floor : ndarray, shape (p,)
        An estimate of the part of r_i that rounding alone makes: the componentwise bound
        ``u (|K| + |lam_i| |M|) |phi_i|`` on the error of evaluating ``K phi - lam M phi``
        (Higham, Accuracy and Stability of Numerical Algorithms, 2nd ed., Sec. 3.5), given
        independent random signs (rounding errors behave as random variables, op. cit.
        Sec. 2.8) and measured like r_i. Signs matter here: K^-1 passes smooth vectors and
        damps oscillating ones, and the same-signed bound overstates the floor 30 to 300
        times in this norm. NaN where it was not needed (r_i <= RESIDUAL_TOL passes).
    """

    relative: np.ndarray
    floor: np.ndarray

    @property
    def threshold(self) -> np.ndarray:
        """What each r_i must not exceed: ``max(RESIDUAL_TOL, FLOOR_FACTOR * floor)``, (p,)."""
        return np.fmax(RESIDUAL_TOL, FLOOR_FACTOR * self.floor)

    @property
    def accepted(self) -> np.ndarray:
        """Whether each pair passes, bool (p,) (a NaN residual does not)."""
        return self.relative <= self.threshold

    def __getitem__(self, index) -> PairResiduals:
        return PairResiduals(self.relative[index], self.floor[index])


def pair_residuals(K: sp.spmatrix, M: sp.spmatrix, lam: np.ndarray, V: np.ndarray, solve,
                   KV: np.ndarray | None = None, MV: np.ndarray | None = None,
                   all_floors: bool = False) -> PairResiduals:
    """Per-mode relative residual of each pair (lam_i, phi_i) of the pencil (K, M).

    ``r_i = ||K phi - lam M phi|| / (||K phi|| + |lam| ||M phi||)`` with every norm the
    energy norm of a force, ``||f|| = (f^T K^+ f)^(1/2)`` (the strain energy of the static
    deflection f causes; K^+ the inertia-relief pseudo-inverse of a free structure). The
    residual bounds of a symmetric-definite pencil hold in the norm of its definite matrix
    (Bai, Demmel, Dongarra, Ruhe & van der Vorst, eds., Templates for the Solution of
    Algebraic Eigenvalue Problems, SIAM 2000, Sec. 5.7; Parlett, The Symmetric Eigenvalue
    Problem, SIAM 1998, Ch. 4 and 11); written for the pencil (M, K), eigenvalues
    ``mu = 1 / lam``, they read, with ``rho = ||r|| / ||phi||_K`` and
    ``||phi||_K^2 = phi^T K phi``:

    * some eigenvalue has ``|mu - mu*| / mu <= rho``, and ``r_i >= rho / (2 + rho)`` for a
      Rayleigh quotient, so the frequency is within about r_i (relative) of an exact one,
      whatever the gaps;
    * with lam the Rayleigh quotient and g = min |1 - lam / lam_j| over the other
      eigenvalues (the relative gap of mu), ``|mu - mu*| / mu <= rho^2 / g`` and
      ``sin angle_K(phi, phi*) <= rho / g``.

    The energy norm weighs the residual by what it does to the structure: a force pattern
    that oscillates from node to node (which rounding errors are, and an error in a stiff
    high mode) deflects little, so r_i is not dominated by round-off as the Euclidean or
    mass norms are: on the 512-element unfold cold pairs show 1e-7 here against 5e-6 in
    the M^-1-norm, while the warm pairs with a 10 % frequency error show 1e-4 to 0.2. The
    normwise backward error ``||r||_2 / ((||K|| + |lam| ||M||) ||phi||_2)`` that the solver
    used before gave those pairs 1e-10: it shrinks with ||K|| (1e14 there).

    Parameters
    ----------
    K, M : (n, n) sparse
    lam : (p,) eigenvalues, rad^2/s^2, positive
    V : (n, p) vectors (any scaling; rigid-free for a free structure)
    solve : ``F -> K^+ F`` for an (n, p) block (:func:`stiffness_solver`)
    KV, MV : (n, p) ``K V`` and ``M V`` if the caller has them
    all_floors : the floor of every pair, not only of those above RESIDUAL_TOL
    """
    KV = K @ V if KV is None else KV
    MV = M @ V if MV is None else MV
    R = KV - MV * lam
    dot = functools.partial(np.einsum, "ij,ij->j")
    S = solve(R)
    rr = np.abs(dot(R, S))
    vkv = np.abs(dot(V, KV))
    # K^+ M v = (v - K^+ r) / lam, so ||M v||^2 = v^T M (v - s) / lam: no second solve.
    with np.errstate(divide="ignore", invalid="ignore"):
        mm = np.abs(dot(MV, V - S) / lam)
        den = np.sqrt(vkv) + np.abs(lam) * np.sqrt(mm)
        rel = np.sqrt(rr) / den
    floor = np.full(rel.shape, np.nan)
    need = np.ones(rel.shape, bool) if all_floors else ~(rel <= RESIDUAL_TOL)
    if need.any():  # the floor only decides pairs above RESIDUAL_TOL
        G = rounding_pattern(K, M, lam[need], V[:, need])
        with np.errstate(divide="ignore", invalid="ignore"):
            floor[need] = UNIT_ROUNDOFF * np.sqrt(np.abs(dot(G, solve(G)))) / den[need]
    return PairResiduals(rel, floor)


#: Unit round-off of float64.
UNIT_ROUNDOFF = np.finfo(float).eps / 2


def rounding_pattern(K: sp.spmatrix, M: sp.spmatrix, lam: np.ndarray, V: np.ndarray
                     ) -> np.ndarray:
    """``(|K| + |lam| |M|) |V|`` with a fixed pattern of random signs per row, (n, p): times
    UNIT_ROUNDOFF, the rounding error of evaluating ``K V - M V lam`` whose norm is a pair's
    floor (:attr:`PairResiduals.floor`)."""
    absV = np.abs(V)
    return (abs(K) @ absV + (abs(M) @ absV) * np.abs(lam)) * _signs(V.shape[0])


def _signs(n: int) -> np.ndarray:
    """A fixed pattern of n random signs, shape (n, 1) (seeded: the floor is reproducible)."""
    return np.random.default_rng(20240612).choice([-1.0, 1.0], size=(n, 1))


def normalise_pairs(K: sp.spmatrix, M: sp.spmatrix, lam: np.ndarray, V: np.ndarray, solve,
                    checked: int | None = None
                    ) -> tuple[np.ndarray, np.ndarray, PairResiduals]:
    """Pairs sorted by eigenvalue, mass-normalised with each shape's largest component
    positive, eigenvalues replaced by Rayleigh quotients (:func:`normalised`), and the
    residuals of the first ``checked`` of them (default all).

    Returns
    -------
    lam : (p,) rad^2/s^2;  V : (n, p);  residuals : :class:`PairResiduals` (checked,)
    """
    lam, V, KV, MV = normalised(K, M, lam, V)
    c = slice(0, V.shape[1] if checked is None else checked)
    return lam, V, pair_residuals(K, M, lam[c], V[:, c], solve, KV[:, c], MV[:, c])


def normalised(K: sp.spmatrix, M: sp.spmatrix, lam: np.ndarray, V: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pairs sorted by eigenvalue, mass-normalised with each shape's largest component
    positive, eigenvalues replaced by Rayleigh quotients.

    Returns
    -------
    lam : (p,) rad^2/s^2;  V, KV, MV : (n, p) the vectors and their products with K and M
    """
    order = np.argsort(lam)
    lam, V = lam[order], V[:, order]
    MV = M @ V
    # Unit modal mass, and each shape's largest component positive: one column scaling.
    big = np.argmax(np.abs(V), axis=0)
    scale = np.sign(V[big, np.arange(V.shape[1])]) / np.sqrt(np.einsum("ij,ij->j", V, MV))
    V, MV = V * scale, MV * scale
    KV = K @ V
    # Rayleigh quotients: the eigenvalue error becomes quadratic in the vector error, which
    # matters for the soft modes of a badly conditioned K (ARPACK's Ritz value is only linear).
    lam = np.einsum("ij,ij->j", V, KV)
    return lam, V, KV, MV


def check_residuals(res: PairResiduals, what: str = "eigenpair") -> None:
    """Raise :class:`SolverError` (kind ``"scale"``) unless every pair passes."""
    bad = ~res.accepted
    if bad.any():
        i = int(np.flatnonzero(bad)[np.argmax((res.relative / res.threshold)[bad])]) \
            if np.all(np.isfinite(res.relative)) else int(np.flatnonzero(bad)[0])
        raise SolverError(f"{what} {i + 1}: relative residual {res.relative[i]:.1e} above "
                          f"{res.threshold[i]:.1e} (the larger of {RESIDUAL_TOL:.0e} and "
                          f"{FLOOR_FACTOR:.0f} x its round-off floor, {res.floor[i]:.1e})",
                          "scale")


def _factor(A: sp.spmatrix, what: str):
    """SuperLU with its default column ordering and partial pivoting: the fallback of
    :func:`stiffness_solver` when diagonal pivots fail, and the mechanism check of small
    models. A singular matrix becomes a one-line :class:`ModelError`."""
    try:
        lu = spla.splu(sp.csc_matrix(A))
    except RuntimeError as exc:  # "Factor is exactly singular"
        raise ModelError(f"{what} is singular ({exc}): the structure is a mechanism; lock or "
                         "stiffen its joints, or check its supports", "stiffness") from None
    return lu


def shifted_factor(K: sp.spmatrix, M: sp.spmatrix, sigma: float
                   ) -> tuple[spla.SuperLU, int | None]:
    """The symmetric ``L D L^T`` of ``K - sigma M`` and its number of negative pivots.

    SuperLU with a symmetric minimum-degree ordering and diagonal pivots
    (``P A P^T = L U``, U = D L^T): the factorization of :func:`stiffness_solver`, at a
    shift. By Sylvester's law of inertia the negative pivots are the eigenvalues of (K, M)
    below sigma, rigid modes included (Bathe, Finite Element Procedures, 2nd ed.,
    Sec. 11.4.3).

    Returns
    -------
    lu : the factors (``lu.solve(b) = (K - sigma M)^-1 b`` for b of shape (n,) or (n, p))
    negatives : int, or None if SuperLU pivoted off the diagonal (no count then)

    Raises
    ------
    SolverError
        If ``K - sigma M`` is singular (sigma is an eigenvalue).
    """
    A = sp.csc_matrix(sp.csr_matrix(K) - sigma * sp.csr_matrix(M))
    try:
        lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
    except RuntimeError:
        hint = (" (frequencies this low mean a near-zero stiffness: check the moduli, "
                "the spring stiffnesses and their units)" if sigma < 1e-6 else "")
        raise SolverError(f"K - sigma M is singular at sigma = {sigma:.6g} rad^2/s^2: an "
                          f"eigenvalue sits on the Sturm shift{hint}", "scale") from None
    if not np.array_equal(lu.perm_r, lu.perm_c):
        return lu, None
    return lu, int(np.count_nonzero(lu.U.diagonal() < 0))


def count_below(K: sp.spmatrix, M: sp.spmatrix, sigma: float) -> int:
    """Number of eigenvalues of (K, M) below ``sigma`` (rad^2/s^2), rigid modes included.

    The negative pivots of :func:`shifted_factor`. Should SuperLU pivot off the diagonal
    (the permutations then differ), the count comes from a dense Bunch-Kaufman ``L D L^T``
    (``scipy.linalg.ldl``) instead.

    Raises
    ------
    SolverError
        If ``K - sigma M`` is singular (sigma is an eigenvalue) or too large for the dense
        fallback.
    """
    _, negatives = shifted_factor(K, M, sigma)
    if negatives is not None:
        return negatives
    if K.shape[0] > 5000:
        raise SolverError("the Sturm count needed off-diagonal pivots on a model of "
                          f"{K.shape[0]} DOFs")
    A = (sp.csr_matrix(K) - sigma * sp.csr_matrix(M)).toarray()
    _, D, _ = sla.ldl(A)
    return int(np.count_nonzero(np.linalg.eigvalsh(D) < 0))  # D: 1x1 and 2x2 blocks


def missed_modes(K: sp.spmatrix, M: sp.spmatrix, lam: np.ndarray, rigid_count: int = 0
                 ) -> int:
    """How many eigenvalues below the top cluster of ``lam`` the pairs do not account for.

    The shift sits just under the highest returned frequency, ``sigma = (omega_max (1 -
    DEGENERATE_GAP))^2``, so that a degenerate partner of the top mode (one of a pair of
    equal frequencies, arbitrary which) is not taken for a missed one. Zero means that every
    eigenvalue below sigma is among ``lam``; positive, that many were skipped.

    Parameters
    ----------
    K, M : (n, n)
    lam : (p,) returned elastic eigenvalues, rad^2/s^2
    rigid_count : rigid-body modes of the structure (their eigenvalue 0 is below sigma)
    """
    lam = np.sort(np.asarray(lam, dtype=float))
    if lam.size == 0 or lam[-1] <= 0:
        return 0
    sigma = (np.sqrt(lam[-1]) * (1.0 - DEGENERATE_GAP)) ** 2
    return count_below(K, M, sigma) - rigid_count - int(np.count_nonzero(lam < sigma))


def eigen_pairs(K: sp.spmatrix, M: sp.spmatrix, count: int, rigid: np.ndarray | None = None,
                reference_dofs: np.ndarray | None = None, solve=None,
                v0: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, PairResiduals, np.ndarray]:
    """Lowest ``count`` elastic eigenpairs of (K, M), rigid modes deflated if given: the one
    cold eigen-solver of the package.

    Small models (n <= DENSE_LIMIT) go to LAPACK's dense ``eigh``; larger ones to ARPACK in
    shift-invert mode about 0 with the operator of :func:`stiffness_solver` (``K^-1``, or
    the inertia-relief pseudo-inverse of a free structure) and a fixed start vector, so that
    the same call gives the same digits. Every pair passes the per-mode residual test
    (:func:`pair_residuals`, :attr:`PairResiduals.accepted`) and the Sturm check
    (:func:`missed_modes`).

    Parameters
    ----------
    K, M
        Symmetric sparse matrices, shape (n, n); M positive definite.
    count
        Number of elastic modes.
    rigid
        Rigid-body vectors spanning the null space of K, shape (n, r), or None if K is regular.
    reference_dofs
        With ``rigid``: r DOFs whose removal makes K regular.
    solve
        ``b -> K^+ b`` from :func:`stiffness_solver` when the caller has it already: the
        shift-invert operator, and the residuals' norm (also on the dense path).
    v0
        Lanczos start vector, shape (n,); default :func:`deterministic_start`. (ARPACK's own
        default is drawn from a random state that persists across calls, so two solves of
        the same pencil would differ in the last digits.)

    Returns
    -------
    lam : (count,) eigenvalues omega^2, rad^2/s^2
    V : (n, count) mass-normalised vectors
    residuals : PairResiduals of the count pairs
    rigid_modes : (n, r) mass-normalised rigid modes
    """
    n = K.shape[0]
    r = 0 if rigid is None else rigid.shape[1]
    if count > n - r:
        raise ModeCountError(count, n - r)
    K = sp.csr_matrix(K)
    M = sp.csr_matrix(M)
    rigid_modes, project = rigid_projector(M, rigid)
    if r:
        scale = abs(K).sum(axis=1).max() * np.abs(rigid).max()
        if np.abs(K @ rigid).max() > 1e-8 * max(scale, 1e-300):
            raise ModelError("the rigid-body motions of this free structure strain it: a joint "
                             "or constraint is inconsistent")
    if solve is None:
        # Also tells a mechanism (singular K) in one line, before any eigen-solve.
        solve = stiffness_solver(K, M, rigid, reference_dofs)
    if n <= DENSE_LIMIT:
        A = K.toarray()
        B = M.toarray()
        try:
            if r:
                # Restrict to the M-orthogonal complement of the rigid modes: exact deflation.
                Q = sla.null_space((M @ rigid_modes).T)
                lam, W = sla.eigh(Q.T @ A @ Q, Q.T @ B @ Q, subset_by_index=[0, count - 1])
                V = Q @ W
            else:
                lam, V = sla.eigh(A, B, subset_by_index=[0, count - 1])
        except np.linalg.LinAlgError:
            raise SolverError("the mass matrix is not positive definite at working precision: "
                              "check the densities, masses and inertias (and their units)",
                              "mass") from None
    else:
        op = spla.LinearOperator((n, n), matvec=solve, dtype=float)
        try:
            lam, V = spla.eigsh(K, k=count, M=M, sigma=0.0, OPinv=op, which="LM", tol=1e-12,
                                ncv=min(n, max(2 * count + 1, count + 20)),
                                v0=deterministic_start(n) if v0 is None else v0)
        except spla.ArpackNoConvergence as exc:
            raise SolverError(f"eigsh did not converge for {count} modes ({exc})",
                              "scale") from None
        except spla.ArpackError as exc:  # e.g. "Starting vector is zero": inf or nan in K, M
            raise SolverError(f"the sparse eigen-solver (ARPACK) failed: "
                              f"{str(exc).split('.')[0]}", "scale") from None
        if project is not None:
            V = project(V)
    if np.asarray(V).shape[1] != count or not np.all(np.isfinite(lam)):
        raise SolverError(f"the eigen-solver returned {np.asarray(V).shape[1]} finite pairs of "
                          f"the {count} asked for: the stiffness and mass are too far apart in "
                          "scale (check the units of moduli, densities and lengths)", "scale")
    lam, V, res = normalise_pairs(K, M, np.asarray(lam, float), np.asarray(V, float), solve)
    check_residuals(res)
    _sturm_or_raise(K, M, lam, r)
    return lam, V, res, rigid_modes


def _sturm_or_raise(K, M, lam: np.ndarray, rigid_count: int) -> None:
    missed = missed_modes(K, M, lam, rigid_count)
    if missed:
        raise SolverError(f"the Sturm count finds {missed:+d} eigenvalue(s) below "
                          f"{np.sqrt(lam.max()) / (2 * np.pi):.6g} Hz that the solver did not "
                          "return", "scale")


def system_modes(asm, count: int) -> ModalSet:
    """The ``count`` lowest elastic system modes of an assembled structure.

    Parameters
    ----------
    asm : modal_db.assembly.Assembly
        Structure assembled at a configuration, joints locked or elastic.
    count
        Number of elastic modes.
    """
    rigid = None
    if asm.free:
        rigid = asm.rigid[:, list(asm.rigid_dirs)]
    lam, V, res, rigid_modes = eigen_pairs(asm.K, asm.M, count, rigid, asm.reference_dofs)
    lam = np.maximum(lam, 0.0)
    participation = V.T @ (asm.M @ asm.rigid)
    return ModalSet(np.sqrt(lam), V, rigid_modes, res.relative, participation)



def deterministic_start(n: int) -> np.ndarray:
    """A fixed Lanczos starting vector of length n (a seeded normal draw), for reproducible
    cold solves (see ``v0`` in :func:`eigen_pairs`)."""
    return np.random.default_rng(20240611).standard_normal(n)


def rigid_projector(M: sp.csr_matrix, rigid: np.ndarray | None):
    """(mass-orthonormal rigid modes (n, r), x -> P x with P = I - R R^T M)."""
    n = M.shape[0]
    if rigid is None or rigid.shape[1] == 0:
        return np.zeros((n, 0)), None
    try:
        Lc = np.linalg.cholesky(rigid.T @ (M @ rigid))
    except np.linalg.LinAlgError:
        raise SolverError("the rigid-body mass of the free structure is not positive "
                          "definite: check the densities, masses and inertias", "mass") from None
    rm = sla.solve_triangular(Lc, rigid.T, lower=True).T
    Mrm = M @ rm
    return rm, lambda x: x - rm @ (Mrm.T @ x)


def stiffness_factor(K: sp.spmatrix, what: str) -> spla.SuperLU:
    """The LU of a symmetric positive definite K that :func:`stiffness_solver` uses:
    symmetric minimum-degree ordering, diagonal pivots; SuperLU's default with partial
    pivoting should a diagonal pivot fail (``what`` names K in the message of a singular
    one)."""
    try:
        return spla.splu(sp.csc_matrix(K), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                         options={"SymmetricMode": True})
    except RuntimeError:  # a zero pivot on the diagonal: partial pivoting, or a mechanism
        return _factor(K, what)


def stiffness_solver(K: sp.spmatrix, M: sp.spmatrix, rigid: np.ndarray | None = None,
                     reference_dofs: np.ndarray | None = None):
    """``x = K^+ b`` for a block of right-hand sides, rigid-deflated for a free structure.

    The same operator as the cold solve of :func:`eigen_pairs` (``K^-1``, or the
    inertia-relief pseudo-inverse ``P K_c^-1 P^T`` of a free structure), but factored with a
    symmetric fill-reducing ordering (minimum degree on K + K^T, diagonal pivots): K is
    symmetric positive definite, so no pivoting is needed, and on the 20,000-DOF lattice
    this gives 3x fewer non-zeros in L than the default column ordering, and a factorization
    and solves about twice as fast.

    Returns
    -------
    callable
        (n, p) -> (n, p), also (n,) -> (n,).
    """
    n = K.shape[0]
    K = sp.csr_matrix(K)
    M = sp.csr_matrix(M)
    rm, project = rigid_projector(M, rigid)
    keep = np.arange(n) if project is None else np.setdiff1d(np.arange(n), reference_dofs)
    Kc = K if project is None else K[keep][:, keep]
    lu = stiffness_factor(Kc, "the stiffness matrix" if project is None else
                          "the stiffness with the reference node held")
    if project is None:
        return lu.solve
    Mrm = M @ rm

    def solve(b: np.ndarray) -> np.ndarray:
        b = b - Mrm @ (rm.T @ b)
        x = np.zeros_like(b)
        x[keep] = lu.solve(b[keep])
        return project(x)

    return solve
