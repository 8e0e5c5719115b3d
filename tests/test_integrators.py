"""Integrators against single-DOF closed forms, an independent linear-system solver, energy
conservation and each other."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp
from scipy import signal

from maneuver.integrators import hht, integrate_modal, modal_step
from maneuver.profiles import Impulse, Ramp, Step, Table

W, K = 2 * np.pi * 1.3, 250.0  # rad/s, N/m: a 1.3 Hz oscillator of mass K / W^2
MASS = K / W**2


def _sdof(profile, zeta, dt, T):
    t = np.arange(0.0, T + dt / 2, dt)
    p = (profile.value(t) / MASS)[:, None]  # unit modal mass: p = F / m for eta = u
    pl = (profile.value(t, left=True) / MASS)[:, None]
    eta, deta = integrate_modal(np.array([W]), np.array([zeta]), dt, p, pl)
    return t, eta[:, 0], deta[:, 0]


def test_rectangular_impulse_closed_form():
    # u = F0/k (1 - cos wt) during the pulse, F0/k (cos w(t - td) - cos wt) after (Chopra 4.7).
    I0, td = 5.0, 0.05
    t, u, _ = _sdof(Impulse(I0, td), 0.0, 0.01, 3.0)
    F0 = I0 / td
    exact = np.where(t <= td, F0 / K * (1 - np.cos(W * t)),
                     F0 / K * (np.cos(W * (t - td)) - np.cos(W * t)))
    assert np.allclose(u, exact, atol=1e-12 * np.abs(exact).max())  # exact update: round-off


def test_ramp_closed_form_hold_and_release():
    # u = F0/k (t/tr - sin(wt)/(w tr)) while rising (Chopra 4.4); held: superpose a negative
    # ramp from tr; released: superpose a negative ramp and a negative step at tr.
    F0, tr = 50.0, 2.0

    def ramp(tt):
        tt = np.clip(tt, 0.0, None)
        return F0 / K * (tt / tr - np.sin(W * tt) / (W * tr))

    t, u, _ = _sdof(Ramp(F0, tr, after="hold"), 0.0, 0.01, 6.0)
    assert np.allclose(u, ramp(t) - ramp(t - tr), atol=1e-12)
    t, u, _ = _sdof(Ramp(F0, tr, after="release"), 0.0, 0.01, 6.0)
    step = np.where(t >= tr, F0 / K * (1 - np.cos(W * (t - tr))), 0.0)
    assert np.allclose(u, ramp(t) - ramp(t - tr) - step, atol=1e-12)


@pytest.mark.parametrize("zeta", [0.0, 0.02, 0.3])
def test_damped_update_matches_an_independent_linear_solver(zeta):
    # scipy.signal.lsim integrates x' = A x + B p exactly for p linear between samples.
    prof = Table((0.0, 0.3, 0.7, 1.5, 2.0), (0.0, 30.0, -10.0, 5.0, 0.0))
    dt, T = 0.01, 4.0
    t, u, v = _sdof(prof, zeta, dt, T)
    sys_ = signal.StateSpace([[0, 1], [-W**2, -2 * zeta * W]], [[0], [1]], np.eye(2),
                             [[0], [0]])
    _, _, x = signal.lsim(sys_, prof.value(t) / MASS, t)
    assert np.allclose(u, x[:, 0], atol=1e-9 * np.abs(x[:, 0]).max())
    assert np.allclose(v, x[:, 1], atol=1e-9 * np.abs(x[:, 1]).max())


def test_modal_step_static_limit():
    # A constant load held forever settles at p / omega^2: A + C + D fixed point.
    c = modal_step(np.array([W]), np.array([0.1]), 0.05)
    eta, deta = 0.0, 0.0
    for _ in range(5000):
        eta, deta = (c.A * eta + c.B * deta + (c.C + c.D) * 1.0,
                     c.Ap * eta + c.Bp * deta + (c.Cp + c.Dp) * 1.0)
    assert eta[0] == pytest.approx(1.0 / W**2, rel=1e-9)


def _chain(n=12):
    # A fixed-free chain of springs and masses.
    k = 1e4 * (2 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1))
    k[-1, -1] = 1e4
    m = np.diag(np.linspace(1.0, 2.0, n))
    return sp.csr_matrix(k), sp.csr_matrix(m)


def test_average_acceleration_conserves_energy_to_round_off():
    Kc, Mc = _chain()
    n = Kc.shape[0]
    u0 = np.linspace(0.0, 1e-2, n)
    res = hht(Mc, None, Kc, np.zeros((n, 1)), np.zeros((4000, 1)), 2e-3, np.eye(n), alpha=0.0,
              u0=u0)
    E = res.energy
    assert np.abs(E / E[0] - 1).max() < 1e-12
    # HHT with alpha < 0 dissipates (high frequencies first): energy must drop.
    res = hht(Mc, None, Kc, np.zeros((n, 1)), np.zeros((4000, 1)), 2e-3, np.eye(n),
              alpha=-0.1, u0=u0)
    assert res.energy[-1] < 0.999 * res.energy[0]


def test_newmark_matches_modal_superposition_of_newmark_per_mode():
    # Newmark is linear and commutes with the modal transformation: integrating every mode
    # with the same rule reproduces the direct solution to round-off.
    Kc, Mc = _chain()
    n = Kc.shape[0]
    lam, Phi = sla.eigh(Kc.toarray(), Mc.toarray())
    f = np.zeros((n, 1))
    f[-1, 0] = 1.0
    dt, nt = 1e-3, 3000
    prof = Ramp(20.0, 1.0).value(np.arange(nt) * dt)[:, None]
    direct = hht(Mc, None, Kc, f, prof, dt, np.eye(n)).y
    modal = np.zeros((nt, n))
    for i in range(n):
        r = hht(sp.csr_matrix([[1.0]]), None, sp.csr_matrix([[lam[i]]]),
                np.array([[Phi[:, i] @ f[:, 0]]]), prof, dt, np.array([[1.0]]))
        modal += r.y[:, :1] * Phi[:, i]
    assert np.abs(modal - direct).max() <= 1e-6 * np.abs(direct).max()


def test_direct_newmark_converges_to_exact_modal_at_second_order():
    Kc, Mc = _chain()
    n = Kc.shape[0]
    lam, Phi = sla.eigh(Kc.toarray(), Mc.toarray())
    f = np.zeros(n)
    f[-1] = 1.0
    T = 1.0
    errs = []
    for dt in (2e-3, 1e-3, 5e-4):  # asymptotic range: omega_max dt < 0.4
        t = np.arange(0.0, T + dt / 2, dt)
        prof = Step(10.0).value(t)[:, None]
        eta, _ = integrate_modal(np.sqrt(lam), np.zeros(n), dt, prof * (Phi.T @ f))
        exact = eta @ Phi.T
        y = hht(Mc, None, Kc, f[:, None], prof, dt, np.eye(n)).y
        errs.append(np.abs(y - exact).max())
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((rates > 1.8) & (rates < 2.2)), rates


@pytest.mark.parametrize("zeta", [0.0, 0.03])
def test_response_from_rest_is_the_stepped_update(zeta):
    # The prefix-product form of the exact modal update (the error estimate's) against
    # stepping it one step at a time, on 3001 uneven steps with frequencies varying along
    # them and a forcing that is not smooth: the same arithmetic reordered, so round-off,
    # grown with log2(n) products; bound 1e-11 of the response's peak (achieved ~1e-14).
    from maneuver.integrators import response_from_rest
    rng = np.random.default_rng(7)
    n, k = 3001, 4
    t = np.cumsum(rng.uniform(0.5e-3, 2e-3, n))
    w = np.linspace(3.0, 60.0, k)[None, :] * (1 + 0.3 * np.sin(t[:-1, None]))
    c = modal_step(w, np.full(k, zeta), np.diff(t)[:, None])
    p = np.sign(np.sin(3 * t))[:, None] * rng.uniform(0.5, 1.5, (n, k))
    f, fp = c.C * p[:-1] + c.D * p[1:], c.Cp * p[:-1] + c.Dp * p[1:]
    x, xd = np.zeros((n, k)), np.zeros((n, k))
    for i in range(n - 1):
        x[i + 1] = c.A[i] * x[i] + c.B[i] * xd[i] + f[i]
        xd[i + 1] = c.Ap[i] * x[i] + c.Bp[i] * xd[i] + fp[i]
    y, yd = response_from_rest(c, f, fp)
    assert np.abs(y - x).max() <= 1e-11 * np.abs(x).max()
    assert np.abs(yd - xd).max() <= 1e-11 * np.abs(xd).max()
