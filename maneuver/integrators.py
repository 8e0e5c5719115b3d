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


def coupled_maps(D: np.ndarray, K: np.ndarray, p0: np.ndarray, p1: np.ndarray,
                 h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The exact steps of ``eta'' + D eta' + K eta = p(s)`` for many steps at once, as affine
    maps of the state x = [eta; eta']: ``x_{i+1} = Phi_i x_i + g_i``.

    Over step i, D_i and K_i are constant and p is linear from p0_i to p1_i over h_i. With
    x' = A x + B p and y = [x; s; 1], y' = Z y with
    ``Z = [[A, B (p1 - p0) / h, B p0], [0, 0, 1], [0, 0, 0]]``, so y(h) = expm(Z h) y(0)
    (Van Loan, IEEE Trans. Autom. Control 23, 1978): Phi is the leading 2k x 2k block of
    expm(Z h) and g its last column's (y(0) = [x; 0; 1]). One batched ``expm`` for all
    steps: the coefficients of every step are known before the march, and scipy's batched
    call costs less than one call a step (about 1.5x less on 14 x 14 matrices, measured).

    Parameters
    ----------
    D, K : (m, k, k) damping and stiffness of each step (1/s, 1/s^2)
    p0, p1 : (m, k) forcing at each step's start and end
    h : (m,) step lengths, s

    Returns
    -------
    Phi : (m, 2k, 2k); g : (m, 2k)
    """
    from scipy.linalg import expm

    m, k = p0.shape
    Z = np.zeros((m, 2 * k + 2, 2 * k + 2))
    Z[:, :k, k:2 * k] = np.eye(k)
    Z[:, k:2 * k, :k] = -K
    Z[:, k:2 * k, k:2 * k] = -D
    Z[:, k:2 * k, 2 * k] = (p1 - p0) / h[:, None]
    Z[:, k:2 * k, 2 * k + 1] = p0
    Z[:, 2 * k, 2 * k + 1] = 1.0
    E = expm(Z * h[:, None, None])
    return E[:, :2 * k, :2 * k], E[:, :2 * k, 2 * k + 1]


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
