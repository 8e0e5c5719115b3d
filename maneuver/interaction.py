"""The complete model's coupled step at the cost of a few small products: the uncoupled exact
update with the weak coupling added in the interaction picture to second order.

Over one step of length h the coupled modal equations ``eta'' + D eta' + K eta = p(s)`` have
constant D, K (the step's midpoint values) and p linear in s. Split D = D0 + D1, K = K0 + K1
with D0, K0 the diagonals of D, K (so each mode's own stiffness and damping, rate terms
included, is in the exact part) and D1, K1 the off-diagonal coupling. In the state
x = [eta; eta'], x' = (A0 + A1) x + b(s), A0 the uncoupled modes, A1 = [[0, 0], [-K1, -D1]].

*The homogeneous step.* With z = V^-1 x in the eigenvectors [1; lambda] of each mode's A0
(lambda = -zeta omega +- i omega_d, omega^2 = K0_jj, 2 zeta omega = D0_jj), A0 is diagonal,
Lambda, and the coupling is C = V^-1 A1 V. In the interaction picture (Dyson; e.g. Sakurai,
Modern Quantum Mechanics, Sec. 5.5; for matrix exponentials Van Loan, IEEE Trans. Autom.
Control 23, 1978) x(h) = V e^(Lambda h) U V^-1 x(0) with U the time-ordered exponential of
B(s) = e^(-Lambda s) C e^(Lambda s), B_ab = C_ab e^(nu_ab s), nu_ab = lambda_b - lambda_a:

    U = I + U1 + U2 + R,   U1_ab = C_ab I_ab,   I_ab = int_0^h e^(nu_ab s) ds = h phi1(nu_ab h),
    U2_ab = sum_c C_ac C_cb (I_ab - I_ac) / nu_cb = (I o (C F) - U1 F)_ab,   F_cb = C_cb / nu_cb,

both integrals exact at any phase omega h (phi1(z) = (e^z - 1) / z), U2 two matrix products
(nu_ac + nu_cb = nu_ab separates the double integral). Where two modes' lambda coincide
(|nu_cb h| < ``DEGENERATE_PHASE``) the quotient is its limit, I'_ab = int_0^h s e^(nu_ab s) ds.
The remainder of the series (Dyson's bound, ||B(s)|| <= eps for s in [0, h]):

    ||R|| <= sum_(n >= 3) (eps h)^n / n! <= (eps h)^3 / 6 e^(eps h),

eps the 2-norm of C in the coordinates where the state's norm is its energy's (each z scaled
by its mode's omega; bounded by sqrt(||C||_1 ||C||_inf)), times e^(h spread of zeta omega) for
the damping's growth over the step. That is the relative error of the step, ``remainder``.

*The forcing.* For constant D, K and p = p0 + r s, r = (p1 - p0) / h, the particular solution
is linear in s, eta_p = c0 + c1 s with K c1 = r and K c0 = p0 - D c1 (exact), so
g = x_p(h) - Phi x_p(0) carries the same relative error as Phi and no other.

Only the rows of the modes' lambda with positive imaginary part are formed: A1 is real, so
the other half of U are their conjugates, and the real state is twice the real part.
"""

from __future__ import annotations

import numpy as np

from .integrators import coupled_maps

#: Below this |nu h| two eigenvalues count as one (the divided difference is taken as its
#: limit): the separable quotient's round-off is ~ 1e-16 / |nu h| of a term that is itself
#: (eps h)^2 <~ 1e-3, so 1e-8 keeps it below 1e-11; the limit's own error is |nu h| / 2 of
#: the term.
DEGENERATE_PHASE = 1e-8

#: |z| below which phi1(z) = (e^z - 1) / z is summed as its series (to z^4 / 120 ~ 1e-14
#: relative at 1e-3; the quotient loses at most 1e-16 / 1e-3 above it).
SERIES_PHASE = 1e-3

#: Steps per block of :func:`interaction_maps` (its arrays, ~20 of (block, k, 2k) complex,
#: stay in cache: on 6,500 steps at once the same work was 3x slower).
BLOCK = 512


def interaction_maps(D: np.ndarray, K: np.ndarray, p0: np.ndarray, p1: np.ndarray,
                     h: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The steps of ``eta'' + D eta' + K eta = p(s)`` as :func:`maneuver.integrators.
    coupled_maps` gives them, x_{i+1} = Phi_i x_i + g_i, to second order in the
    off-diagonal coupling (module docstring), with each step's bound on what that leaves out.

    Parameters
    ----------
    D, K : (m, k, k) damping and stiffness of each step (1/s, 1/s^2); their diagonals must
        be an underdamped oscillator each, K_jj > 0 and D_jj^2 < 4 K_jj (else ``remainder``
        is inf and that step's Phi, g are not to be used)
    p0, p1 : (m, k) forcing at each step's start and end
    h : (m,) step lengths, s, > 0

    Returns
    -------
    Phi : (m, 2k, 2k); g : (m, 2k)
    remainder : (m,) the bound (eps h)^3 / 6 e^(eps h) on the step's error relative to the
        state's energy norm
    """
    h = np.asarray(h, dtype=float)
    parts = [_block(D[a:a + BLOCK], K[a:a + BLOCK], p0[a:a + BLOCK], p1[a:a + BLOCK],
                    h[a:a + BLOCK]) for a in range(0, len(h), BLOCK)]
    if not parts:
        k = p0.shape[1]
        return np.zeros((0, 2 * k, 2 * k)), np.zeros((0, 2 * k)), np.zeros(0)
    return tuple(np.concatenate([x[j] for x in parts]) for j in range(3))


def _block(D, K, p0, p1, h) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`interaction_maps` on one block of steps."""
    m, k = p0.shape
    idx = np.arange(k)
    kd, dd = np.diagonal(K, axis1=1, axis2=2), np.diagonal(D, axis1=1, axis2=2)
    ok = (kd > 0.0).all(axis=1) & (dd * dd < 4.0 * kd).all(axis=1)
    w = np.sqrt(np.where(ok[:, None], kd, 1.0))
    decay = np.where(ok[:, None], 0.5 * dd, 0.0)  # a = zeta omega
    wd = np.sqrt(w * w - decay * decay)  # b = omega_d
    lam = -decay + 1j * wd  # (m, k), each mode's lambda+ = -a + i b
    LAM = np.concatenate([lam, np.conj(lam)], axis=1)  # (m, 2k)
    C = _coupling_rows(K, D, decay, wd)
    hh = h[:, None, None]
    Eh = np.exp(LAM * h[:, None])  # e^(lambda h), (m, 2k)
    nu = LAM[:, None, :] - lam[:, :, None]  # nu_ab, rows lambda+ (m, k, 2k)
    # |nu h| can be small only between two lambda+ (|lambda+_j - lambda-_l| >= b_j + b_l).
    close = np.abs(nu[:, :, :k]) * hh
    close[:, idx, idx] = np.inf
    nu[:, idx, idx] = 1.0  # nu_aa = 0: I_aa = h below, and C_aa = 0
    same = np.nonzero(close == 0.0)  # two modes of one frequency: I by its series
    nu[same[0], same[1], same[2]] = 1.0
    inv = 1.0 / nu
    I = (Eh[:, None, :] * (1.0 / Eh[:, :k, None]) - 1.0) * inv
    small = np.nonzero(close < SERIES_PHASE)
    if len(small[0]):  # (e^z - 1) / z by its series where z is small
        z = (lam[small[0], small[2]] - lam[small[0], small[1]]) * h[small[0]]
        I[small] = h[small[0]] * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z / 24.0)))
    I[:, idx, idx] = h[:, None]
    U1 = C * I
    F = _mirror(C * inv)
    near = np.nonzero(close < DEGENERATE_PHASE)  # coincident eigenvalues
    F[near] = 0.0  # their quotient is its limit, below
    F[near[0], near[1] + k, near[2] + k] = 0.0
    P = np.concatenate([C, U1], axis=1) @ F  # C F and U1 F in one product
    U = U1 + I * P[:, :k] - P[:, k:]
    if len(near[0]):  # the limit I'_ab = h^2 psi(nu_ab h), (c, b) coincident
        Cf = _mirror(C)
        Cn = np.zeros_like(Cf)
        Cn[near] = Cf[near]
        Cn[near[0], near[1] + k, near[2] + k] = Cf[near[0], near[1] + k, near[2] + k]
        U += hh * hh * _psi((LAM[:, None, :] - lam[:, :, None]) * hh) * (C @ Cn)
    U[:, idx, idx] += 1.0
    Phi = _real_state(U, lam, Eh[:, :k])
    g = _forced_share(D, K, p0, p1, h, Phi)
    return Phi, g, np.where(ok, _remainder(C, w, decay, h, k), np.inf)


def _psi(z: np.ndarray) -> np.ndarray:
    """int_0^1 theta e^(z theta) d theta = (e^z (z - 1) + 1) / z^2, its series
    sum_n z^n / (n! (n + 2)) where |z| < 0.1 (8 terms: 0.1^8 / 8! / 10 ~ 2e-14)."""
    small = np.abs(z) < 0.1
    zs = np.where(small, z, 0.0)
    term = np.ones_like(z)
    series = term / 2.0
    for n in range(1, 8):
        term = term * zs / n
        series = series + term / (n + 2)
    zb = np.where(small, 1.0, z)
    return np.where(small, series, (np.exp(zb) * (zb - 1.0) + 1.0) / (zb * zb))


def _mirror(X: np.ndarray) -> np.ndarray:
    """The full (m, 2k, 2k) matrix of a real operator in the [lambda+, lambda-] eigenbasis
    from its rows of lambda+ (m, k, 2k): the rows of lambda- are their conjugates with the
    column halves swapped."""
    m, k = X.shape[:2]
    out = np.empty((m, 2 * k, 2 * k), dtype=X.dtype)
    out[:, :k] = X
    np.conj(X[:, :, k:], out=out[:, k:, :k])
    np.conj(X[:, :, :k], out=out[:, k:, k:])
    return out


def _coupling_rows(K, D, a, b) -> np.ndarray:
    """C's rows of lambda+, (m, k, 2k): (V^-1)_{j+, eta'_j} = 1 / (2 i b_j) times column
    (l, +-) of A1 V, -K1_jl - D1_jl lambda_l+-, lambda_l+- = -a_l +- i b_l (real and
    imaginary parts apart: a real-by-complex broadcast costs several times more)."""
    m, k = a.shape
    idx = np.arange(k)
    K1, D1 = K.copy(), D.copy()
    K1[:, idx, idx] = 0.0
    D1[:, idx, idx] = 0.0
    r = 0.5 / b[:, :, None]
    im = (K1 - D1 * a[:, None, :]) * r
    re = D1 * b[:, None, :] * r
    C = np.empty((m, k, 2 * k), dtype=complex)
    C.real[:, :, :k] = -re
    C.real[:, :, k:] = re
    C.imag[:, :, :k] = im
    C.imag[:, :, k:] = im
    return C


def _real_state(U: np.ndarray, lam: np.ndarray, E: np.ndarray) -> np.ndarray:
    """Phi (m, 2k, 2k) on x = [eta; eta'] from U's rows of lambda+ (m, k, 2k): the columns of
    U V^-1 (for mode l, z_l+ = (lambda-_l eta_l - eta'_l) / (lambda-_l - lambda+_l), z_l- its
    conjugate), times e^(lambda_j h) on row j, then 2 Re(...) for eta_j and
    2 Re(lambda_j ...) for eta'_j (the rows of lambda- are the conjugates)."""
    m, k = lam.shape
    gap = 1.0 / (np.conj(lam) - lam)[:, None, :]
    up, um = U[:, :, :k], U[:, :, k:]
    We = (up * (np.conj(lam)[:, None, :] * gap) - um * (lam[:, None, :] * gap)) * E[:, :, None]
    Wd = (um - up) * (gap * E[:, :, None])
    Phi = np.empty((m, 2 * k, 2 * k))
    lj = lam[:, :, None]
    Phi[:, :k, :k] = 2.0 * We.real
    Phi[:, :k, k:] = 2.0 * Wd.real
    Phi[:, k:, :k] = 2.0 * (lj * We).real
    Phi[:, k:, k:] = 2.0 * (lj * Wd).real
    return Phi


def _remainder(C: np.ndarray, w: np.ndarray, decay: np.ndarray, h: np.ndarray, k: int
               ) -> np.ndarray:
    """Dyson's bound on the series' remainder, (m,) (module docstring): eps from C's rows of
    lambda+ scaled to the energy norm, C~_ab = omega_a C_ab / omega_b (the rows of lambda-
    have the same sums, their columns swapped)."""
    W2 = np.concatenate([w, w], axis=1)
    A = np.abs(C) * w[:, :, None] / W2[:, None, :]
    inf_norm = A.sum(axis=2).max(axis=1)
    one_norm = (A[:, :, :k] + A[:, :, k:]).sum(axis=1).max(axis=1)
    eps = np.sqrt(inf_norm * one_norm) * np.exp(h * (decay.max(axis=1) - decay.min(axis=1)))
    x = eps * h
    return x ** 3 / 6.0 * np.exp(x)


def _forced_share(D, K, p0, p1, h, Phi) -> np.ndarray:
    """g = x_p(h) - Phi x_p(0) for the particular solution eta_p = c0 + c1 s of the step's
    linear forcing (module docstring), (m, 2k)."""
    r = (p1 - p0) / h[:, None]
    c1 = np.linalg.solve(K, r[..., None])[..., 0]
    c0 = np.linalg.solve(K, (p0 - np.einsum("tkl,tl->tk", D, c1))[..., None])[..., 0]
    start = np.concatenate([c0, c1], axis=1)
    end = np.concatenate([c0 + c1 * h[:, None], c1], axis=1)
    return end - np.einsum("tab,tb->ta", Phi, start)


#: The largest remainder bound (:func:`interaction_maps`) of a step taken in the interaction
#: picture; a step above it takes the exact exponential (:func:`maneuver.integrators.
#: coupled_maps`). Measured, not derived: the bound sums to 1e-5 .. 1e-2 over the shipped
#: slews while the marched states stay within 1e-6 of the exact step's (the third-order
#: terms it bounds mostly oscillate and cancel from step to step); at 1e-7 (eps h <= 0.008)
#: every shipped slew and the unfold rate sweep are within ... of the peak
#: (tests/test_fast_step.py, docs/slew-simulation.md).
REMAINDER_LIMIT = 1e-7


def coupled_step_maps(D: np.ndarray, K: np.ndarray, p0: np.ndarray, p1: np.ndarray,
                      h: np.ndarray, limit: float = REMAINDER_LIMIT
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The complete model's steps, x_{i+1} = Phi_i x_i + g_i: :func:`interaction_maps`
    where its remainder bound is at most ``limit``, the exact exponential of
    :func:`maneuver.integrators.coupled_maps` elsewhere (and for every step, limit < 0).
    Arguments and returns as :func:`~maneuver.integrators.coupled_maps`."""
    Phi, g, rest = interaction_maps(D, K, p0, p1, h)
    exact = np.flatnonzero(~(rest <= limit))
    if len(exact):
        Phi[exact], g[exact] = coupled_maps(D[exact], K[exact], p0[exact], p1[exact],
                                            np.asarray(h, dtype=float)[exact])
    return Phi, g
