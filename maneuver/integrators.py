"""Time integrators for linear structural dynamics: exact modal updates and Newmark / HHT-alpha.

Modal equations ``eta'' + 2 zeta omega eta' + omega^2 eta = p(t)`` (unit modal mass) are
advanced with the update that is exact when p is linear over the step (Nigam & Jennings, Bull.
Seismol. Soc. Am. 59, 1969; Chopra, Dynamics of Structures, 4th ed., Sec. 5.2 and Table 5.2.1):

    eta_{i+1}  = A eta_i + B eta'_i + C p_i + D p_{i+1}
    eta'_{i+1} = A' eta_i + B' eta'_i + C' p_i + D' p_{i+1}

It is unconditionally stable and its step is limited only by how well a piecewise-linear p
describes the load, not by omega. Coupled modal equations ``eta'' + D eta' + K eta = p`` with
full D and K (the complete model of :mod:`modal_db.inertial`) take the same update for D, K
frozen over the step: the exponential of the augmented first-order system
(:func:`coupled_maps`; Van Loan, IEEE Trans. Autom. Control 23, 1978), which is the formula
above when D and K are diagonal.

The full model ``M u'' + C u' + K u = f(t)`` is advanced by the HHT-alpha method (Hilber,
Hughes & Taylor, Earthquake Eng. Struct. Dyn. 5, 1977), alpha in [-1/3, 0],
beta = (1 - alpha)^2 / 4, gamma = 1/2 - alpha; alpha = 0 is Newmark's average acceleration
(trapezoidal) rule, which conserves the energy of an undamped linear system exactly:

    M a_{n+1} + (1 + alpha)(C v_{n+1} + K u_{n+1}) - alpha (C v_n + K u_n)
        = (1 + alpha) f_{n+1} - alpha f_n
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


@dataclass(frozen=True)
class ModalStep:
    """Coefficients of the exact piecewise-linear update, each shape (k,)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Ap: np.ndarray
    Bp: np.ndarray
    Cp: np.ndarray
    Dp: np.ndarray


def modal_step(omega: np.ndarray, zeta: np.ndarray, dt: float) -> ModalStep:
    """Chopra's Table 5.2.1 coefficients for unit modal mass (k = omega^2), 0 <= zeta < 1.

    Parameters
    ----------
    omega : (k,) rad/s, > 0
    zeta : (k,) damping ratios
    dt : s
    """
    w = np.asarray(omega, dtype=float)
    z = np.broadcast_to(np.asarray(zeta, dtype=float), w.shape)
    if np.any(w <= 0) or np.any(z < 0) or np.any(z >= 1):
        raise ValueError("modal_step needs omega > 0 and 0 <= zeta < 1")
    k = w * w
    if not np.any(z):
        return _undamped_step(w, k, dt)
    s1 = np.sqrt(1.0 - z * z)
    wd = w * s1
    e = np.exp(-z * w * dt)
    sn, cs = np.sin(wd * dt), np.cos(wd * dt)
    A = e * (z / s1 * sn + cs)
    B = e * sn / wd
    C = (2 * z / (w * dt) + e * (((1 - 2 * z * z) / (wd * dt) - z / s1) * sn
                                 - (1 + 2 * z / (w * dt)) * cs)) / k
    D = (1 - 2 * z / (w * dt) + e * ((2 * z * z - 1) / (wd * dt) * sn
                                     + 2 * z / (w * dt) * cs)) / k
    Ap = -e * (w / s1 * sn)
    Bp = e * (cs - z / s1 * sn)
    Cp = (-1 / dt + e * ((w / s1 + z / (dt * s1)) * sn + cs / dt)) / k
    Dp = (1 - e * (z / s1 * sn + cs)) / (k * dt)
    return ModalStep(A, B, C, D, Ap, Bp, Cp, Dp)


def _undamped_step(w: np.ndarray, k: np.ndarray, dt) -> ModalStep:
    """Table 5.2.1 at zeta = 0 (e = 1, omega_d = omega): the same coefficients with the
    damping terms, which vanish, not computed; a third of the work on the 10^5-step arrays
    of a sweep."""
    wdt = w * dt
    sn, cs = np.sin(wdt), np.cos(wdt)
    sw = sn / wdt
    return ModalStep(cs, sn / w, (sw - cs) / k, (1.0 - sw) / k, -w * sn, cs,
                     (-1.0 + wdt * sn + cs) / (k * dt), (1.0 - cs) / (k * dt))


def response_from_rest(c: ModalStep, f: np.ndarray, fp: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """The exact modal update over every step at once, from rest: x_{i+1} = A_i x_i +
    B_i x'_i + f_i, x'_{i+1} = A'_i x_i + B'_i x'_i + f'_i (coefficients ``c`` with a
    leading step axis, (n - 1, k), and the forcing's shares f, f' of the same shape), as
    the prefix products of the steps' affine maps [[A, B, f], [A', B', f'], [0, 0, 1]]
    (Hillis and Steele's doubling: log2(n) batched products instead of n sequential
    steps). Returns x, x' (n, k), zero at the first instant. The same update as stepping,
    to round-off grown ~ log2(n) times (the error estimate uses it; the integrator itself
    steps, because it switches sets and streams states along the way)."""
    m, k = f.shape
    # The six entries of each map, elementwise over (steps, modes): a batched 3 x 3 matmul
    # of numpy is several times slower on such small blocks.
    a, b, g = (np.broadcast_to(v, (m, k)).copy() for v in (c.A, c.B, f))
    ap, bp, gp = (np.broadcast_to(v, (m, k)).copy() for v in (c.Ap, c.Bp, fp))
    s = 1
    while s < m:  # map_i <- map_i o map_{i-s}: after the round, i composes i-2s+1 .. i
        A, B, G, Ap, Bp, Gp = a[s:], b[s:], g[s:], ap[s:], bp[s:], gp[s:]
        x0, y0, z0, x1, y1, z1 = a[:-s], b[:-s], g[:-s], ap[:-s], bp[:-s], gp[:-s]
        a[s:], b[s:], g[s:], ap[s:], bp[s:], gp[s:] = (
            A * x0 + B * x1, A * y0 + B * y1, A * z0 + B * z1 + G,
            Ap * x0 + Bp * x1, Ap * y0 + Bp * y1, Ap * z0 + Bp * z1 + Gp)
        s *= 2
    x = np.zeros((m + 1, k))
    xd = np.zeros((m + 1, k))
    x[1:], xd[1:] = g, gp
    return x, xd


#: Degree of the Taylor polynomial of :func:`expm_many` and the 1-norm it is used up to:
#: for ||X|| <= 0.8 the remainder sum_{j>16} ||X||^j / j! <= 0.8^17 / 17! / (1 - 0.8 / 18)
#: = 6.6e-17, and relative to ||e^X|| >= e^-0.8, 1.5e-16: the unit round-off of double
#: precision (the truncated Taylor series' bound, Higham, Functions of Matrices, SIAM 2008,
#: Sec. 10.3). Degree 16 at 0.8 takes the fewest products for a phase omega h ~ pi: degree
#: 12 would hold to 0.32 only (one squaring more), degree 20 to 1.4 at one product more.
TAYLOR_DEGREE = 16
TAYLOR_THETA = 0.8


def expm_many(X: np.ndarray) -> np.ndarray:
    """The exponentials of many small matrices at once, (m, n, n) -> (m, n, n), by scaling
    and squaring (Moler & Van Loan, SIAM Rev. 45, 2003, method 3; Higham, SIAM J. Matrix
    Anal. Appl. 26, 2005): each X_i scaled by 2^-s_i to a 1-norm <= ``TAYLOR_THETA``, the
    Taylor polynomial of degree 16 evaluated by Paterson & Stockmeyer's scheme (SIAM J.
    Comput. 2, 1973: the powers up to X^4 and Horner's rule in X^4, six matrix products),
    then squared s_i times. Each product is one batched ``matmul`` over a block of
    :data:`EXPM_BLOCK` matrices: no Python loop over the matrices (scipy's ``expm`` loops
    over a batch, ~50 us a 14 x 14 matrix, measured), and blocks small enough to stay in
    cache (the same work on arrays of all the steps at once was 5-10x slower on a loaded
    machine: each pass over 10 MB arrays streams memory). No solve: Pade's denominator
    would be a batched LU, slower here than the extra product of a Taylor polynomial. The
    matrices should be balanced (their 1-norm near their spectral radius) for the
    squarings to be few; :func:`coupled_maps` does that."""
    X = np.asarray(X, dtype=float)
    out = np.empty_like(X)
    for a in range(0, len(X), EXPM_BLOCK):
        out[a:a + EXPM_BLOCK] = _expm_block(X[a:a + EXPM_BLOCK])
    return out


#: Matrices per block of :func:`expm_many` (256 of 14 x 14: 0.4 MB a block).
EXPM_BLOCK = 256

#: 1 / j! for j = 0 .. TAYLOR_DEGREE, the Taylor coefficients of exp.
_INV_FACTORIAL = 1.0 / np.cumprod(np.r_[1.0, np.arange(1.0, TAYLOR_DEGREE + 1)])


def _expm_block(X: np.ndarray) -> np.ndarray:
    """:func:`expm_many` on one block (b, n, n)."""
    n = X.shape[1]
    norm = np.abs(X).sum(axis=1).max(axis=1)
    s = np.ceil(np.log2(np.maximum(norm, 1e-300) / TAYLOR_THETA)).clip(0).astype(int)
    X = X * (0.5 ** s)[:, None, None]
    X2 = X @ X
    X3 = X2 @ X
    X4 = X2 @ X2
    c = _INV_FACTORIAL
    diag = np.arange(n)

    def block(j: int) -> np.ndarray:  # C_j = sum_r c_{4j+r} X^r, r = 0 .. 3
        C = c[4 * j + 1] * X + c[4 * j + 2] * X2 + c[4 * j + 3] * X3
        C[:, diag, diag] += c[4 * j]
        return C
    E = (c[16] * X4 + block(3)) @ X4
    E = (E + block(2)) @ X4
    E = (E + block(1)) @ X4 + block(0)
    for j in range(int(s.max()) if len(s) else 0):
        more = s > j
        if more.all():
            E = E @ E
        else:
            E[more] = E[more] @ E[more]
    return E


def coupled_maps(D: np.ndarray, K: np.ndarray, p0: np.ndarray, p1: np.ndarray,
                 h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The exact steps of ``eta'' + D eta' + K eta = p(s)`` for many steps at once, as affine
    maps of the state x = [eta; eta']: ``x_{i+1} = Phi_i x_i + g_i``.

    Over step i, D_i and K_i are constant and p is linear from p0_i to p1_i over h_i. With
    x' = A x + B p and y = [x; s; 1], y' = Z y with
    ``Z = [[A, B (p1 - p0) / h, B p0], [0, 0, 1], [0, 0, 0]]``, so y(h) = expm(Z h) y(0)
    (Van Loan, IEEE Trans. Autom. Control 23, 1978): Phi is the leading 2k x 2k block of
    expm(Z h) and g its last column's (y(0) = [x; 0; 1]). The exponential is that of the
    similar matrix S Z h S^-1, S = diag(w, 1, sigma_1, sigma_2) with w_j = |K_jj|^(1/2):
    in the coordinates [w eta; eta'] a mode is a rotation of norm omega h rather than
    omega^2 h, and the forcing's two columns are scaled to the state's norm, so that the
    squarings of :func:`expm_many` are set by the fastest mode's phase over the step and
    not by the units (exact: expm(S X S^-1) = S expm(X) S^-1). All the steps in one
    batched exponential: their coefficients are known before the march.

    Parameters
    ----------
    D, K : (m, k, k) damping and stiffness of each step (1/s, 1/s^2)
    p0, p1 : (m, k) forcing at each step's start and end
    h : (m,) step lengths, s

    Returns
    -------
    Phi : (m, 2k, 2k); g : (m, 2k)
    """
    h = np.asarray(h, dtype=float)
    parts = [_coupled_block(D[a:a + EXPM_BLOCK], K[a:a + EXPM_BLOCK], p0[a:a + EXPM_BLOCK],
                            p1[a:a + EXPM_BLOCK], h[a:a + EXPM_BLOCK])
             for a in range(0, len(h), EXPM_BLOCK)]
    if not parts:
        k = p0.shape[1]
        return np.zeros((0, 2 * k, 2 * k)), np.zeros((0, 2 * k))
    return np.concatenate([x[0] for x in parts]), np.concatenate([x[1] for x in parts])


def _coupled_block(D, K, p0, p1, h) -> tuple[np.ndarray, np.ndarray]:
    """:func:`coupled_maps` on a block of at most :data:`EXPM_BLOCK` steps (its arrays in
    cache)."""
    m, k = p0.shape
    hh = h[:, None, None]
    w = np.sqrt(np.abs(np.diagonal(K, axis1=1, axis2=2)))
    w = np.where(w > 0.0, w, 1.0)
    X = np.zeros((m, 2 * k + 2, 2 * k + 2))
    X[:, :k, k:2 * k] = np.einsum("tk,kl->tkl", w * h[:, None], np.eye(k))
    X[:, k:2 * k, :k] = -K * hh / w[:, None, :]
    X[:, k:2 * k, k:2 * k] = -D * hh
    # The state block's 1-norm, and the forcing's columns scaled to it.
    c = np.abs(X[:, :2 * k, :2 * k]).sum(axis=1).max(axis=1)
    c = np.where(c > 0.0, c, 1.0)
    dp = p1 - p0
    sigma1 = np.abs(dp).sum(axis=1) / c
    sigma1 = np.where(sigma1 > 0.0, sigma1, 1.0)
    sigma2 = (np.abs(p0).sum(axis=1) + sigma1) * h / c
    sigma2 = np.where(sigma2 > 0.0, sigma2, 1.0)
    X[:, k:2 * k, 2 * k] = dp / sigma1[:, None]
    X[:, k:2 * k, 2 * k + 1] = p0 * (h / sigma2)[:, None]
    X[:, 2 * k, 2 * k + 1] = h * sigma1 / sigma2
    F = _expm_block(X)
    scale = np.concatenate([w, np.ones((m, k))], axis=1)  # S on the state's rows, (m, 2k)
    Phi = F[:, :2 * k, :2 * k] * scale[:, None, :] / scale[:, :, None]
    g = F[:, :2 * k, 2 * k + 1] * sigma2[:, None] / scale
    return Phi, g


def integrate_modal(omega: np.ndarray, zeta: np.ndarray, dt: float, p: np.ndarray,
                    p_left: np.ndarray | None = None, eta0: np.ndarray | None = None,
                    deta0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Modal coordinates on a uniform time grid under a load linear between samples.

    Parameters
    ----------
    p : ndarray, shape (nt, k)
        Modal forces at t_i = i dt, right limits (N m^0.5 kg^-0.5 for mass-normalised modes).
    p_left : ndarray, shape (nt, k), optional
        Left limits at t_i, used as the end value of step i - 1 (default: ``p``), so that a
        jump on a sample instant is integrated exactly.
    eta0, deta0 : (k,) initial values (default 0).

    Returns
    -------
    eta, deta : ndarray, shape (nt, k)
    """
    c = modal_step(omega, zeta, dt)
    p_left = p if p_left is None else p_left
    nt, k = p.shape
    eta = np.zeros((nt, k))
    deta = np.zeros((nt, k))
    eta[0] = 0.0 if eta0 is None else eta0
    deta[0] = 0.0 if deta0 is None else deta0
    for i in range(nt - 1):
        eta[i + 1] = c.A * eta[i] + c.B * deta[i] + c.C * p[i] + c.D * p_left[i + 1]
        deta[i + 1] = c.Ap * eta[i] + c.Bp * deta[i] + c.Cp * p[i] + c.Dp * p_left[i + 1]
    return eta, deta


@dataclass(frozen=True)
class DirectResult:
    """Outputs of a direct integration: ``y`` (nt, m) = outputs @ u at each step; ``energy``
    (nt,) = 1/2 v^T M v + 1/2 u^T K u (J); final state ``u``, ``v`` (n,)."""

    y: np.ndarray
    energy: np.ndarray
    u: np.ndarray
    v: np.ndarray


def hht_coefficients(alpha: float) -> tuple[float, float]:
    """Newmark's beta and gamma of the HHT-alpha method, alpha in [-1/3, 0]."""
    if not -1.0 / 3.0 - 1e-12 <= alpha <= 0.0:
        raise ValueError("HHT alpha must lie in [-1/3, 0]")
    return (1.0 - alpha) ** 2 / 4.0, 0.5 - alpha


def hht_matrix(M, C, K, dt: float, alpha: float = 0.0):
    """The matrix of one HHT-alpha step, ``M + (1 + alpha)(gamma dt C + beta dt^2 K)``
    (C may be None)."""
    beta, gamma = hht_coefficients(alpha)
    A = M + (1.0 + alpha) * beta * dt * dt * K
    return A if C is None else A + (1.0 + alpha) * gamma * dt * C


def hht_step(u: np.ndarray, v: np.ndarray, a: np.ndarray, dt: float, solve, C, K,
             f1: np.ndarray, f0: np.ndarray, restoring0: np.ndarray, alpha: float = 0.0
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One step of HHT-alpha, the one time-stepping core of the full models (the study's
    direct integration and the slew's full-order references).

    Solves ``M a1 + (1 + alpha)(C v1 + K u1) - alpha r0 = (1 + alpha) f1 - alpha f0`` with
    Newmark's ``u1 = u + dt v + dt^2 ((1/2 - beta) a + beta a1)``,
    ``v1 = v + dt ((1 - gamma) a + gamma a1)``. C and K are those of the new time level
    (constant for a linear model; the slew's references pass K(q), M(q) and the gyroscopic
    matrix of t_{i+1}); with alpha = 0 the step is the trapezoidal rule.

    Parameters
    ----------
    u, v, a : (n,) state at t_i
    solve : b -> x solving :func:`hht_matrix` x = b, at the new level
    C : (n, n) or None; K : (n, n)
    f1, f0 : (n,) loads at t_{i+1} and t_i
    restoring0 : (n,) ``C v + K u`` at t_i (with the matrices of t_i)

    Returns
    -------
    u1, v1, a1, restoring1 : the state at t_{i+1} and its ``C v1 + K u1``
    """
    beta, gamma = hht_coefficients(alpha)
    ut = u + dt * v + dt * dt * (0.5 - beta) * a
    vt = v + dt * (1.0 - gamma) * a
    inner = K @ ut if C is None else C @ vt + K @ ut
    rhs = (1.0 + alpha) * (f1 - inner) - alpha * (f0 - restoring0)
    a1 = solve(rhs)
    u1 = ut + beta * dt * dt * a1
    v1 = vt + gamma * dt * a1
    return u1, v1, a1, (K @ u1 if C is None else C @ v1 + K @ u1)


def hht(M: sp.spmatrix, C: sp.spmatrix | None, K: sp.spmatrix, loads: np.ndarray,
        profile: np.ndarray, dt: float, outputs: np.ndarray, alpha: float = 0.0,
        profile_left: np.ndarray | None = None, u0: np.ndarray | None = None,
        v0: np.ndarray | None = None) -> DirectResult:
    """HHT-alpha (alpha = 0: Newmark average acceleration) on a sparse linear model.

    Parameters
    ----------
    M, C, K : sparse (n, n); C may be None (undamped).
    loads : ndarray, shape (n, nl)
        Spatial load vectors (generalized forces per unit of each profile).
    profile : ndarray, shape (nt, nl)
        Profile values at t_i = i dt (right limits); f(t_i) = loads @ profile[i].
    profile_left : ndarray, shape (nt, nl), optional
        Left limits; where they differ, step i - 1 ends on the left value and the acceleration
        is re-equilibrated with the right value before step i.
    outputs : ndarray, shape (m, n)
        Output map (e.g. point displacements).
    alpha : HHT parameter in [-1/3, 0].
    """
    hht_coefficients(alpha)  # checks alpha
    n = K.shape[0]
    nt = profile.shape[0]
    profile_left = profile if profile_left is None else profile_left
    C = None if C is None else sp.csr_matrix(C)
    M, K = sp.csr_matrix(M), sp.csr_matrix(K)
    u = np.zeros(n) if u0 is None else np.array(u0, float)
    v = np.zeros(n) if v0 is None else np.array(v0, float)
    f = loads @ profile[0]
    mlu = spla.splu(sp.csc_matrix(M))
    restoring = K @ u if C is None else C @ v + K @ u
    a = mlu.solve(f - restoring)
    solve = spla.splu(sp.csc_matrix(hht_matrix(M, C, K, dt, alpha))).solve
    y = np.zeros((nt, outputs.shape[0]))
    energy = np.zeros(nt)
    y[0] = outputs @ u
    energy[0] = 0.5 * v @ (M @ v) + 0.5 * u @ (K @ u)
    for i in range(nt - 1):
        f1 = loads @ profile_left[i + 1]
        u, v, a, restoring = hht_step(u, v, a, dt, solve, C, K, f1, f, restoring, alpha)
        if np.any(profile_left[i + 1] != profile[i + 1]):  # a jump: restart from equilibrium
            f1 = loads @ profile[i + 1]
            a = mlu.solve(f1 - restoring)
        f = f1
        y[i + 1] = outputs @ u
        energy[i + 1] = 0.5 * v @ (M @ v) + 0.5 * u @ (K @ u)
    return DirectResult(y, energy, u, v)
