"""A cantilever's root bending moment under a harmonic base motion, against the modal
closed form of the continuous Euler-Bernoulli beam.

The base (the root's revolute joint) turns by three equal cycloidal moves in a row, each of T
s: the acceleration of each is theta''(t) = A sin(2 pi t / T), A = 2 pi d / T^2, zero with
its rate at the joins, so that over the three moves the base's angular acceleration is
exactly harmonic, from rest. In the frame turning with the root the beam carries the
distributed inertial load -rho A x theta''(t) (the centrifugal load theta'^2 is axial: no
bending in the quasistatic model). The closed form (Craig & Kurdila, Fundamentals of
Structural Dynamics, 2nd ed., Ch. 11, the mode-acceleration form, and the clamped-free
modes of Blevins, Formulas for Natural Frequency and Mode Shape, Table 8-1):

    M_z(0, t) = -rho A theta'' L^3 / 3 + EI sum_k phi_k''(0) (eta_k - eta_k^s),
    eta_k'' + w_k^2 eta_k = -G_k theta'',  eta_k(0) = eta_k'(0) = 0,
    eta_k^s = -G_k theta'' / w_k^2,

with phi_k = cosh b x - cos b x - s_k (sinh b x - sin b x), 1 + cos b L cosh b L = 0,
w_k = b_k^2 sqrt(EI / rho A), phi_k''(0) = 2 b_k^2, G_k = int x phi_k / int phi_k^2: the
static part exact (the first term), the modal sum's remainder decaying fast (6, 10 and 14
modes agree to 2e-8 of the peak): ten are used. For theta'' = A sin W t,
eta_k = -G_k A (sin W t - (W / w_k) sin w_k t) / (w_k^2 - W^2).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import RHO, A, E, I
from helpers import scenario_toml
from scipy.optimize import brentq
from test_section_forces import L, _cantilever

from maneuver.run import run_slew
from maneuver.scenario import load_scenario
from modal_db.build import build_database

T, D, MOVES = 0.08, 10.0, 3  # s per move (W = 78.5 rad/s, 0.61 of the first mode), deg each
ACC = 2 * math.pi * math.radians(D) / T**2  # the harmonic acceleration's amplitude, rad/s^2
W = 2 * math.pi / T


def clamped_free_modes(count: int = 10):
    """(b_k (1/m), G_k (m), w_k (rad/s)) of the continuous cantilever, the shapes in the
    stable form cosh - s sinh = ((1 - s) e^{bx} + (1 + s) e^{-bx}) / 2 (1 - s ~ e^{-bL}:
    the direct form loses every digit beyond the sixth mode); int by 200-point
    Gauss-Legendre."""
    xg, wg = np.polynomial.legendre.leggauss(200)
    x, wq = 0.5 * L * (xg + 1), 0.5 * L * wg
    out = []
    for k in range(1, count + 1):
        z = brentq(lambda z: math.cos(z) + 1 / math.cosh(z), (k - 0.5) * math.pi - 1.2,
                   (k - 0.5) * math.pi + 1.2)
        b = z / L
        one_minus = (-math.exp(-z) + math.sin(z) - math.cos(z)) / (math.sinh(z) + math.sin(z))
        s = 1 - one_minus
        phi = (0.5 * (one_minus * np.exp(b * x) + (1 + s) * np.exp(-b * x)) - np.cos(b * x)
               + s * np.sin(b * x))
        out.append((b, float((wq * x * phi).sum() / (wq * phi**2).sum()),
                    b * b * math.sqrt(E * I / (RHO * A))))
    return out


def root_moment(t: np.ndarray, linear: bool = False) -> np.ndarray:
    """The closed form of the module docstring at t (nt,) N m; ``linear``: with the forcing
    taken linear between the samples t, as the system-modes update integrates it (each
    mode's exact response to a ramp over each step)."""
    acc = ACC * np.sin(W * t)
    M = -RHO * A * acc * L**3 / 3
    for b, G, w in clamped_free_modes():
        if not linear:
            eta = -G * ACC * (np.sin(W * t) - W / w * np.sin(w * t)) / (w * w - W * W)
        else:
            p, eta, x0, v0 = -G * acc, np.zeros_like(t), 0.0, 0.0
            for i in range(len(t) - 1):
                h = t[i + 1] - t[i]
                slope = (p[i + 1] - p[i]) / h
                c, d = x0 - p[i] / w**2, (v0 - slope / w**2) / w
                x0 = (p[i] + slope * h) / w**2 + c * math.cos(w * h) + d * math.sin(w * h)
                v0 = slope / w**2 - c * w * math.sin(w * h) + d * w * math.cos(w * h)
                eta[i + 1] = x0
        M = M + E * I * 2 * b * b * (eta + G * acc / w**2)
    return M


def _scenario(tmp_path, elements: int, recovery: str):
    data = _cantilever(planar=True, elements=elements)
    data["loads"] = {}
    data["slew"] = {"duration": MOVES * T, "model": "quasistatic"}
    data["stresses"] = {"recovery": recovery}
    moves = (f'\n[[slew.joints.root]]\ntype = "waypoints"\n'
             f"t = {[T * (k + 1) for k in range(MOVES)]}\n"
             f"deg = {[D * (k + 1) for k in range(MOVES)]}\n")
    path = tmp_path / f"harmonic_{elements}.toml"
    path.write_text(scenario_toml(data) + moves)
    return path


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """element count -> recovery -> run (4 modes each, 601 samples over the 0.24 s)."""
    tmp = tmp_path_factory.mktemp("harmonic")
    out = {}
    for elements in (10, 20):
        build_database(_scenario(tmp, elements, "mode-acceleration"), progress=False)
        out[elements] = {rec: run_slew(load_scenario(_scenario(tmp, elements, rec)), fps=None)
                         for rec in ("mode-acceleration", "mode-displacement")}
    return out


def _err(r, ref) -> float:
    m = r.sections["B"].forces[:, 0, 0, 5]
    return float(np.abs(m - ref).max() / np.abs(ref).max())


def test_the_base_acceleration_is_harmonic(runs):
    r = runs[10]["mode-acceleration"]
    assert len(r.t) == 601
    np.testing.assert_allclose(r.qdd[:, 0], ACC * np.sin(W * r.t), atol=1e-13 * ACC)


def test_root_moment_against_the_modal_closed_form(runs):
    """10 elements, 4 modes: mode acceleration's root moment within 1.35e-4 of its peak
    (89.8 kN m) of the closed form, bound 3e-4; mode displacement 6.8e-4 (the static share
    of the modes left out), more than 3x as far. What the 1.35e-4 is: the modal update
    takes the forcing linear between samples, and the run's 200 steps per move put W h =
    2 pi / 200 (the interpolation's mean error (W h)^2 / 12 = 8e-5 of the modal part); the
    rest is the mesh (next test)."""
    r = runs[10]["mode-acceleration"]
    ref = root_moment(r.t)
    ma, md = _err(r, ref), _err(runs[10]["mode-displacement"], ref)
    print(f"\nharmonic base, root moment against the closed form: mode acceleration "
          f"{ma:.3g}, mode displacement {md:.3g} of the peak {np.abs(ref).max():.4g} N m")
    assert ma <= 3e-4
    assert md > 3 * ma


def test_what_remains_is_the_mesh(runs):
    """Against the closed form with the forcing linear between the run's samples (what the
    update integrates, so that the time step drops out): 6.2e-5 of the peak at 10 elements,
    1.24e-5 at 20, a fifth (the cubic elements' frequency errors, O(h^4), and the root
    element's share of its own inertia, its end forces being nodal forces, O(h^3));
    bounds 1.5e-4 and 3e-5, and the error at least 3x smaller on halving the elements."""
    e = {n: _err(runs[n]["mode-acceleration"], root_moment(runs[n]["mode-acceleration"].t,
                                                           linear=True)) for n in (10, 20)}
    print(f"\nharmonic base, against the piecewise-linear forcing's closed form: "
          f"10 elements {e[10]:.3g}, 20 elements {e[20]:.3g}")
    assert e[10] <= 1.5e-4 and e[20] <= 3e-5
    assert e[10] > 3 * e[20]
