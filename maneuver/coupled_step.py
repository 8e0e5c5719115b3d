"""The complete model's coupled step at close to the cost of the uncoupled one: the exact
uncoupled update of each step, times a small correction for the coupling that is computed
exactly at every ``NODE_SPACING``-th step and interpolated between.

Over step i of length h_i the coupled modal equations ``eta'' + D eta' + K eta = p(s)`` have
constant D_i, K_i (the step's midpoint values) and p linear in s, and their exact update is
x_{i+1} = Phi_i x_i + G0_i p_i + G1_i p_{i+1}, x = [eta; eta']
(:func:`maneuver.integrators.coupled_maps`, the exponential of the Van Loan matrix). Split
off each step's own diagonal, a mode j alone with omega_j^2 = K_jj and 2 a_j = D_jj: its
exact update Phi0_i, G0u_i, G1u_i is Chopra's closed form (:func:`_uncoupled`), and

    Phi_i = Phi0_i (I + R_i),   G_i = Gu_i + dG_i,

where R_i = Phi0_i^-1 Phi_i - I is the coupling's effect in the interaction picture (of the
size of the coupling times h: ~1e-2 on the shipped slews) and dG_i the forcing's. Neither
oscillates with the modes' phase omega h, which Phi0_i carries exactly: R_i and dG_i are
smooth functions of the step's coefficients, which follow the slew's q, q', q'' (and the
loads). So they are computed exactly (Van Loan's exponential and the particular solution
of the linear forcing, :func:`_corrections`) at every ``NODE_SPACING``-th step of each run
of equal steps (the nodes) and by cubic Lagrange interpolation between
(:func:`_apply`, :func:`_compose`): per step a few products of (2k, 4k) arrays instead of an
exponential of a (2k + 2) square matrix.

A step keeps the exact exponential unless both estimates of what the interpolation misses
are at most ``TOLERANCE``, relative to the state's energy norm (coordinates [omega eta; eta']):

* the curvature: the cubic through four nodes misses at most max|t (t-1)(t-2)(t-3)| / 4! of
  the nodes' fourth difference, t the step's place in node spacings (Lagrange's remainder;
  max |t (t-1)(t-2)(t-3)| = 1 on [0, 3]), the difference taken next to the step's nodes;
* the coefficients themselves: the same cubic applied to D h and K h / omega (the step's
  matrix in those coordinates), summed with fixed weights in [1, 2), must give the step's
  own to ``TOLERANCE`` (a jump of the acceleration or a load between two nodes, or a pulse
  shorter than a node spacing, fails this and its steps are exact): the update is
  Lipschitz in them with constant ~1.

The steps after a run's last node, runs with fewer than five nodes and steps whose diagonal
is no underdamped oscillator are exact too. The tolerance is measured, not derived: see its
comment.
"""

from __future__ import annotations

import numpy as np

from .integrators import coupled_maps

#: Steps between two nodes of the interpolation: at 16 the cubic missed up to 3.6e-6 of the
#: fast unfold's peak; at 8, 1.2e-7 on every shipped slew, for an exponential at one step in
#: eight.
NODE_SPACING = 8

#: The largest estimated error (module docstring) of an interpolated step, relative to the
#: state's energy norm. Measured, not derived: at 1e-6 every shipped slew and the unfold rate
#: sweep, run whole, stay within 1.2e-7 of each point's peak of the exact step's response
#: (the lattice boom, whose two bending planes beat: its errors add up), and their most
#: coupled 96 steps within 2.4e-7 (tests/test_fast_step.py); the estimates bound each step,
#: and the errors of neighbouring steps mostly cancel. At 1e-5 the fast unfold (rate ratio
#: 0.1) read 4.7e-7.
TOLERANCE = 1e-6

#: Fixed weights in [1, 2) of the entries of [D h, K h / omega] for the coefficient check
#: (module docstring), up to 32 modes.
_PROBE = 1.0 + np.random.default_rng(0).random((32, 64))

#: Lagrange weights of the cubic through nodes 0, 1, 2, 3 at t (shape (..., 4)).
_LAGRANGE = (lambda t: -(t - 1) * (t - 2) * (t - 3) / 6, lambda t: t * (t - 2) * (t - 3) / 2,
             lambda t: -t * (t - 1) * (t - 3) / 2, lambda t: t * (t - 1) * (t - 2) / 6)


def coupled_step_maps(D: np.ndarray, K: np.ndarray, p0: np.ndarray, p1: np.ndarray,
                      h: np.ndarray, tolerance: float = TOLERANCE
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The complete model's steps, x_{i+1} = Phi_i x_i + g_i, as
    :func:`maneuver.integrators.coupled_maps` gives them, to ``tolerance`` (module
    docstring; every step exact for tolerance < 0).

    Parameters
    ----------
    D, K : (m, k, k) damping and stiffness of each step (1/s, 1/s^2)
    p0, p1 : (m, k) forcing at each step's start and end
    h : (m,) step lengths, s, > 0

    Returns
    -------
    Phi : (m, 2k, 2k); g : (m, 2k)
    """
    h = np.asarray(h, dtype=float)
    m, k = p0.shape
    Phi, g = np.zeros((m, 2 * k, 2 * k)), np.zeros((m, 2 * k))
    exact = np.ones(m, dtype=bool)
    ok, a, b = _diagonal(D, K)
    if tolerance >= 0.0 and m:
        for first, last in _runs(h, ok):
            done = _interpolated(D, K, p0, p1, h, a, b, first, last, tolerance, Phi, g)
            exact[first:first + len(done)] = ~done
    if exact.any():
        e = np.flatnonzero(exact)
        Phi[e], g[e] = coupled_maps(D[e], K[e], p0[e], p1[e], h[e])
    return Phi, g


def _diagonal(D, K) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each step's diagonal as one oscillator per mode: ok (m,) where every K_jj > 0 and
    D_jj^2 < 4 K_jj; a = D_jj / 2 and b = omega_d = (K_jj - a^2)^(1/2) (m, k), 1 where not
    ok."""
    kd, dd = np.diagonal(K, axis1=1, axis2=2), np.diagonal(D, axis1=1, axis2=2)
    ok = (kd > 0.0).all(axis=1) & (dd * dd < 4.0 * kd).all(axis=1)
    a = np.where(ok[:, None], 0.5 * dd, 0.0)
    b = np.sqrt(np.where(ok[:, None], kd - a * a, 1.0))
    return ok, a, b


def _runs(h: np.ndarray, ok: np.ndarray) -> list[tuple[int, int]]:
    """(first, last + 1) of each run of steps of one length whose diagonals are oscillators,
    long enough for five nodes."""
    cut = np.flatnonzero((np.abs(np.diff(h)) > 1e-12 * h[1:]) | ~ok[1:] | ~ok[:-1]) + 1
    edges = np.concatenate([[0], cut, [len(h)]])
    return [(int(s), int(e)) for s, e in zip(edges[:-1], edges[1:])
            if ok[s] and e - s > 4 * NODE_SPACING]


def _interpolated(D, K, p0, p1, h, a, b, first, last, tolerance, Phi, g) -> np.ndarray:
    """Phi, g of the run first .. last - 1 into ``Phi``, ``g`` where the interpolation holds;
    returns that mask over the run's steps up to its last node (the rest are left exact)."""
    M, k = NODE_SPACING, a.shape[1]
    nodes = np.arange(first, last, M)
    run = slice(first, first + (len(nodes) - 1) * M)  # the steps between the nodes
    wn = np.sqrt(a[nodes] ** 2 + b[nodes] ** 2)
    T = _corrections(D[nodes], K[nodes], h[nodes], a[nodes], b[nodes])  # (N, 2k, 4k)
    W, start = _weights(len(nodes))
    Ti = _apply(W, start, T)
    # The step's matrix in the energy norm's coordinates, [D h, K h / omega], as the same
    # cubic gives it and as it is, seen through fixed weights (a jump or pulse of any entry
    # moves the sum; a sum, not every entry, to keep it a few operations a step).
    w = np.sqrt(a[run] ** 2 + b[run] ** 2)
    probe = _PROBE[:k, :2 * k]
    coef = np.einsum("tij,ij->t", D[nodes], probe[:, :k]) * h[nodes] + \
        np.einsum("tij,ij->t", K[nodes] / wn[:, None, :], probe[:, k:]) * h[nodes]
    own = np.einsum("tij,ij->t", D[run], probe[:, :k]) * h[run] + \
        np.einsum("tij,ij->t", K[run] / w[:, None, :], probe[:, k:]) * h[run]
    miss = _apply(W, start, coef[:, None, None])[:, 0, 0] - own
    good = (np.repeat(_curvature(_scale(T, wn), start), M) <= tolerance) & \
        (np.abs(miss) <= tolerance)
    c = _uncoupled_coefficients(a[run], b[run], h[run])
    _compose(c, Ti, p0[run], p1[run], Phi[run], g[run])
    return good


def _weights(N: int) -> tuple[np.ndarray, np.ndarray]:
    """The cubic's Lagrange weights (N - 1, M, 4) at the M steps of each of the N - 1
    intervals between N nodes, and the first of its four nodes (N - 1,): the interval's
    ends and one more on each side (the first and last intervals: the first or last four)."""
    M = NODE_SPACING
    r = np.arange(N - 1)
    start = np.clip(r - 1, 0, N - 4)
    t = (r - start)[:, None] + np.arange(M)[None, :] / M  # (N - 1, M), in node spacings
    return np.stack([f(t) for f in _LAGRANGE], axis=2), start


def _apply(W: np.ndarray, start: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Node values T (N, r, c) interpolated at the steps between the first and the last
    node, ((N - 1) M, r, c): one product per interval."""
    four = T[start[:, None] + np.arange(4)].reshape(len(start), 4, -1)
    return (W @ four).reshape(-1, *T.shape[1:])


def _curvature(scaled: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Each interval's estimate of what its cubic misses (N - 1,) (module docstring): the
    largest fourth difference of five nodes next to its own four, over 4!, from the node
    values in the energy norm's coordinates (N, r, c)."""
    N = len(scaled)
    d4 = np.abs(scaled[:-4] - 4 * scaled[1:-3] + 6 * scaled[2:-2] - 4 * scaled[3:-1]
                + scaled[4:]).max(axis=(1, 2))  # (N - 4,): nodes j .. j + 4
    near = np.maximum(d4[np.clip(start - 1, 0, N - 5)], d4[np.clip(start, 0, N - 5)])
    return near / 24.0


def _compose(c: tuple, T: np.ndarray, p0, p1, Phi: np.ndarray, g: np.ndarray) -> None:
    """Phi = Phi0 (I + R) and g = (G0u + dG0) p0 + (G1u + dG1) p1 into ``Phi``, ``g`` (views
    of the run's steps), from the uncoupled coefficients ``c`` (each (n, k), Phi0's blocks
    [[A, B], [Ap, Bp]] and Gu's diagonals, :func:`_uncoupled_coefficients`) and
    T = [R, dG0, dG1] (n, 2k, 4k). Phi0 is one 2 x 2 block per mode, so Phi0 R is four
    products of (n, k, 2k) arrays, no matrix product."""
    A, B, Ap, Bp, e0, e1, d0, d1 = c
    k = A.shape[1]
    idx = np.arange(k)
    top, bottom = T[:, :k, :2 * k], T[:, k:, :2 * k]
    np.multiply(A[:, :, None], top, out=Phi[:, :k])
    Phi[:, :k] += B[:, :, None] * bottom
    np.multiply(Ap[:, :, None], top, out=Phi[:, k:])
    Phi[:, k:] += Bp[:, :, None] * bottom
    Phi[:, idx, idx] += A
    Phi[:, idx, k + idx] += B
    Phi[:, k + idx, idx] += Ap
    Phi[:, k + idx, k + idx] += Bp
    g[:] = np.einsum("tac,tc->ta", T[:, :, 2 * k:], np.concatenate([p0, p1], axis=1))
    g[:, :k] += e0 * p0 + e1 * p1
    g[:, k:] += d0 * p0 + d1 * p1


def _scale(T: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The corrections (N, 2k, 4k) in the energy norm's coordinates, [omega eta; eta'] for
    the state and p / omega for the forcing (eta ~ p / omega^2): R_ab S_a / S_b and
    dG_ab S_a omega_b, S = [omega; 1]."""
    S = np.concatenate([w, np.ones_like(w)], axis=1)
    cols = np.concatenate([1.0 / S, w, w], axis=1)
    return T * S[:, :, None] * cols[:, None, :]


def _corrections(D, K, h, a, b) -> np.ndarray:
    """[R, dG0, dG1] (N, 2k, 4k) of N steps, exactly: Phi from Van Loan's exponential
    (:func:`maneuver.integrators.coupled_maps`), R = Phi0^-1 Phi - I; G0, G1 from the
    particular solution of a forcing linear over the step, eta_p = c0 + c1 s with K c1 = r,
    K c0 = p0 - D c1, r = (p1 - p0) / h (exact for constant D, K), so that
    g = x_p(h) - Phi x_p(0) = G0 p0 + G1 p1; dG = G - Gu."""
    N, k = a.shape
    zero = np.zeros((N, k))
    Phi = coupled_maps(D, K, zero, zero, h)[0]
    Q = np.linalg.inv(K)
    Y1 = Q @ D @ Q / h[:, None, None]
    Qh = Q / h[:, None, None]
    start0 = np.concatenate([Q + Y1, -Qh], axis=1)  # x_p(0) per unit p0, (N, 2k, k)
    start1 = np.concatenate([-Y1, Qh], axis=1)
    end0 = np.concatenate([Y1, -Qh], axis=1)  # x_p(h): c0 + h c1, c1
    end1 = np.concatenate([Q - Y1, Qh], axis=1)
    G0, G1 = end0 - Phi @ start0, end1 - Phi @ start1
    P0, G0u, G1u = _uncoupled(a, b, h)
    inverse = _uncoupled(a, b, -h)[0]  # Phi0(-h) = Phi0(h)^-1
    R = inverse @ Phi
    R[:, np.arange(2 * k), np.arange(2 * k)] -= 1.0
    return np.concatenate([R, G0 - G0u, G1 - G1u], axis=2)


def _uncoupled_coefficients(a, b, h) -> tuple[np.ndarray, ...]:
    """The exact update of uncoupled modes eta'' + 2 a eta' + (a^2 + b^2) eta = p, p linear
    over h (any sign of a and h), each (n, k): Phi0's blocks A, B, Ap, Bp, per mode
    e^(-a h) [[cos + (a/b) sin, sin / b], [-(omega^2 / b) sin, cos - (a/b) sin]] (bh the
    phase), and the diagonals of G0u, G1u, eta rows e0, e1 and eta' rows d0, d1, from the
    same particular solution as :func:`_corrections` with K, D diagonal (Chopra's Table
    5.2.1 in another form): g = x_p(h) - Phi0 x_p(0)."""
    hh = h[:, None]
    e, c, s = np.exp(-a * hh), np.cos(b * hh), np.sin(b * hh)
    w2 = a * a + b * b
    A, B = e * (c + a / b * s), e * s / b
    Ap, Bp = -e * w2 / b * s, e * (c - a / b * s)
    q = 1.0 / w2  # K^-1 per mode; y = K^-1 D K^-1 / h, qh = K^-1 / h
    y, qh = 2 * a * q * q / hh, q / hh
    return (A, B, Ap, Bp, y - A * (q + y) + B * qh, q - y + A * y - B * qh,
            -qh - Ap * (q + y) + Bp * qh, qh + Ap * y - Bp * qh)


def _uncoupled(a, b, h) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_uncoupled_coefficients` as matrices: Phi0 (n, 2k, 2k), G0u, G1u (n, 2k, k)."""
    A, B, Ap, Bp, e0, e1, d0, d1 = _uncoupled_coefficients(a, b, h)
    n, k = a.shape
    idx = np.arange(k)
    P = np.zeros((n, 2 * k, 2 * k))
    P[:, idx, idx], P[:, idx, k + idx], P[:, k + idx, idx], P[:, k + idx, k + idx] = \
        A, B, Ap, Bp
    G0, G1 = np.zeros((n, 2 * k, k)), np.zeros((n, 2 * k, k))
    G0[:, idx, idx], G0[:, k + idx, idx], G1[:, idx, idx], G1[:, k + idx, idx] = e0, d0, e1, d1
    return P, G0, G1


#: Steps per block of :func:`affine_states`: ~ the square root of a slew's steps, so that
#: the loop over a block's steps and the loop over the blocks are both short.
MARCH_BLOCK = 32


def affine_states(Phi: np.ndarray, g: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """The states of x_{i+1} = Phi_i x_i + g_i from x0, (n + 1, d) from Phi (n, d, d),
    g (n, d), x0 (d,): in blocks of :data:`MARCH_BLOCK` steps, each block's march from rest
    and its product of maps taken for all blocks at once (one batched product a step of a
    block), then the blocks' starts in turn, then every state as the block's product
    applied to its start plus its march from rest. The same sums as stepping one by one,
    in another order (round-off of products of up to 32 maps); a Python loop of
    n / 32 + 32 turns instead of n."""
    n, d = g.shape
    B = MARCH_BLOCK
    nb = -(-n // B)
    out = np.empty((n + 1, d))
    out[0] = x0
    if n == 0:
        return out
    P = np.broadcast_to(np.eye(d), (nb * B, d, d)).copy()
    G = np.zeros((nb * B, d))
    P[:n], G[:n] = Phi, g
    P, G = P.reshape(nb, B, d, d), G.reshape(nb, B, d)
    Q = np.empty_like(P)  # Q[b, j] = P[b, j] ... P[b, 0]
    Y = np.empty_like(G)  # the state after step j of block b from rest at its start
    Q[:, 0], Y[:, 0] = P[:, 0], G[:, 0]
    for j in range(1, B):
        np.matmul(P[:, j], Q[:, j - 1], out=Q[:, j])
        Y[:, j] = np.einsum("bij,bj->bi", P[:, j], Y[:, j - 1]) + G[:, j]
    starts = np.empty((nb, d))
    s = np.asarray(x0, dtype=float)
    for b in range(nb):
        starts[b] = s
        s = Q[b, -1] @ s + Y[b, -1]
    out[1:] = (np.einsum("bjik,bk->bji", Q, starts) + Y).reshape(nb * B, d)[:n]
    return out
