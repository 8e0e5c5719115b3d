"""The complete model's exact coupled step (:func:`maneuver.integrators.coupled_maps`, a
batched scaling and squaring in numpy) against scipy's ``expm`` of the same Van Loan
matrix, on the coefficients of every shipped slew that runs the complete model and of the
unfold rate sweep (kept in tests/data/coupled_steps.npz by tests/coupled_steps.py: the run's
own D, K, forcing and steps, 32 or so steps a slew, where the coupling is strongest and
spread over the slew)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from maneuver.integrators import coupled_maps, expm_many, modal_step
from maneuver.scenario import load_scenario
from maneuver.slew import slew_for

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
from coupled_steps import DATA, FIELDS  # noqa: E402
from unfold_sweep import CASES, DURATIONS  # noqa: E402

STORED = np.load(DATA)
SLEWS = sorted({key.split("/")[0] for key in STORED.files})


def van_loan(D, K, p0, p1, h):
    """Phi, g of each step as scipy's expm of Z h, Z = [[0, I, 0, 0], [-K, -D, dp / h, p0],
    [0, 0, 0, 1], [0, 0, 0, 0]] (Van Loan 1978), one matrix at a time: the reference."""
    m, k = p0.shape
    Phi, g = np.zeros((m, 2 * k, 2 * k)), np.zeros((m, 2 * k))
    for i in range(m):
        Z = np.zeros((2 * k + 2, 2 * k + 2))
        Z[:k, k:2 * k] = np.eye(k)
        Z[k:2 * k, :k], Z[k:2 * k, k:2 * k] = -K[i], -D[i]
        Z[k:2 * k, 2 * k], Z[k:2 * k, 2 * k + 1] = (p1[i] - p0[i]) / h[i], p0[i]
        Z[2 * k, 2 * k + 1] = 1.0
        E = expm(Z * h[i])
        Phi[i], g[i] = E[:2 * k, :2 * k], E[:2 * k, 2 * k + 1]
    return Phi, g


def march(Phi, g):
    """States (m + 1, 2k) of the steps in turn from rest."""
    x = [np.zeros(Phi.shape[1])]
    for P, gi in zip(Phi, g):
        x.append(P @ x[-1] + gi)
    return np.array(x)


def test_the_stored_steps_cover_every_shipped_complete_slew_and_the_sweep():
    shipped = {p.stem for p in (ROOT / "scenarios").glob("*.toml")
               if "\n[slew]" in p.read_text()
               and slew_for(load_scenario(p)).model == "complete"}
    sweep = {f"unfold_case{c}_T{T:g}" for c in CASES for T in DURATIONS}
    assert set(SLEWS) == shipped | sweep


@pytest.mark.parametrize("slew", SLEWS)
def test_coupled_maps_are_scipys_expm_on_the_slews_coefficients(slew):
    D, K, p0, p1, h = (STORED[f"{slew}/{f}"].astype(float) for f in FIELDS)
    Phi, g = coupled_maps(D, K, p0, p1, h)
    Phi_ref, g_ref = van_loan(D, K, p0, p1, h)
    # Round-off of two exponentials, each ~15 products of 14 x 14 matrices and up to 7
    # squarings (omega h up to 60 on a hold's long steps), each squaring doubling a
    # relative error: achieved <= 4.2e-13 of a step's largest entry (unfold case 3, T = 40
    # s), g and the states ~1e-15 of their peaks; the complete model needs 1e-6 of the peak.
    Phi_err = np.abs(Phi - Phi_ref).max(axis=(1, 2)) / np.abs(Phi_ref).max(axis=(1, 2))
    assert Phi_err.max() <= 4e-12
    assert np.abs(g - g_ref).max() <= 1e-14 * np.abs(g_ref).max()
    x, x_ref = march(Phi, g), march(Phi_ref, g_ref)
    k = p0.shape[1]
    for part in (slice(0, k), slice(k, 2 * k)):  # eta, then eta'
        peak = np.abs(x_ref[:, part]).max()
        assert np.abs(x[:, part] - x_ref[:, part]).max() <= 1e-13 * peak


def test_uncoupled_steps_are_chopras_update_at_any_phase():
    # Diagonal D, K: the closed form (maneuver.integrators.modal_step), for omega h from
    # 1e-3 (no squaring) to 200 (9 squarings), damped and not.
    w = np.array([0.01, 1.0, 30.0, 2000.0])
    z = np.array([0.0, 0.05, 0.0, 0.02])
    h = 0.1
    c = modal_step(w, z, h)
    p0, p1 = np.array([1.0, -2.0, 3e2, 4e6]), np.array([0.5, 1.0, -1e2, 1e6])
    Phi, g = coupled_maps(np.diag(2 * z * w)[None], np.diag(w**2)[None], p0[None], p1[None],
                          np.array([h]))
    k = len(w)
    idx = np.arange(k)
    for got, want in ((Phi[0, idx, idx], c.A), (Phi[0, idx, k + idx], c.B),
                      (Phi[0, k + idx, idx], c.Ap), (Phi[0, k + idx, k + idx], c.Bp),
                      (g[0, :k], c.C * p0 + c.D * p1), (g[0, k:], c.Cp * p0 + c.Dp * p1)):
        # Relative to each entry's scale: the closed form's own round-off (its C, D
        # cancel to ~1e-10 relative at omega h = 1e-3) bounds the agreement there.
        assert np.allclose(got, want, rtol=1e-9, atol=1e-12 * np.abs(want).max())
    off = Phi[0].copy()
    off[idx, idx] = off[idx, k + idx] = off[k + idx, idx] = off[k + idx, k + idx] = 0.0
    assert np.abs(off).max() == 0.0


def test_expm_many_against_scipy_on_random_matrices_of_every_scale():
    rng = np.random.default_rng(3)
    X = rng.standard_normal((600, 7, 7)) * np.logspace(-6, 1.5, 600)[:, None, None]
    ref = np.array([expm(x) for x in X])
    err = np.abs(expm_many(X) - ref).max(axis=(1, 2)) / np.abs(ref).max(axis=(1, 2))
    # Both in double precision; the squarings of a matrix of norm up to ~100 (8 of them)
    # and its condition bound the difference.
    assert err.max() <= 1e-12
