"""The complete model's interpolated coupled step (:mod:`maneuver.coupled_step`) against
today's exact step (:func:`maneuver.integrators.coupled_maps`, itself held to scipy's expm
by tests/test_coupled_step.py), on what does not come from the interpolation:

* every shipped slew that runs the complete model and the unfold rate sweep, on 96
  consecutive steps of each where its coupling is strongest (tests/data/coupled_windows.npz,
  kept by tests/coupled_steps.py: the run's own coefficients), marched from rest both ways;
* the shipped unfold run end to end both ways (the tip's elastic displacement);
* its parts against closed forms: the uncoupled update against Chopra's (modal_step), the
  blocked march against stepping one by one, a pulse between two nodes caught by the check.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import maneuver.system_modes as qs
from maneuver.coupled_step import (
    NODE_SPACING,
    _uncoupled,
    _uncoupled_coefficients,
    affine_states,
    coupled_step_maps,
)
from maneuver.integrators import coupled_maps, modal_step
from maneuver.run import run_slew
from maneuver.scenario import load_scenario
from modal_db.build import build_database

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
from coupled_steps import FIELDS, WINDOW, WINDOWS  # noqa: E402
from unfold_sweep import CASES, DURATIONS  # noqa: E402

STORED = np.load(WINDOWS)
SLEWS = sorted({key.split("/")[0] for key in STORED.files})

#: The acceptance: the interpolated step within 1e-6 of the exact step's peak response.
ACCEPT = 1e-6


def march(Phi, g):
    """States (m + 1, 2k) of the steps in turn from rest, one by one."""
    x = [np.zeros(Phi.shape[1])]
    for P, gi in zip(Phi, g):
        x.append(P @ x[-1] + gi)
    return np.array(x)


def test_the_windows_cover_every_shipped_complete_slew_and_the_sweep():
    stored = set(np.load(ROOT / "tests" / "data" / "coupled_steps.npz").files)
    assert set(SLEWS) == {key.split("/")[0] for key in stored}
    assert {f"unfold_case{c}_T{T:g}" for c in CASES for T in DURATIONS} <= set(SLEWS)
    assert all(len(STORED[f"{s}/h"]) == WINDOW for s in SLEWS)


@pytest.mark.parametrize("slew", SLEWS)
def test_interpolated_step_is_the_exact_one_on_the_slews_coefficients(slew):
    D, K, p0, p1, h = (STORED[f"{slew}/{f}"] for f in FIELDS)
    k = p0.shape[1]
    x_ref = march(*coupled_maps(D, K, p0, p1, h))
    x = march(*coupled_step_maps(D, K, p0, p1, h))
    for part in (slice(0, k), slice(k, 2 * k)):  # eta, then eta'
        peak = np.abs(x_ref[:, part]).max()
        # Achieved <= 2.4e-7 of the peak for eta (two-link arm) and 5.6e-7 for eta' (3D
        # arm): the windows start from rest in the middle of the move, so their peak is a
        # fraction of the slew's (the whole runs: <= 1.2e-7 of each point's peak). The
        # acceptance is 1e-6 of the peak.
        assert np.abs(x[:, part] - x_ref[:, part]).max() <= ACCEPT * peak


def test_a_negative_tolerance_is_the_exact_step():
    D, K, p0, p1, h = (STORED[f"l_beam_unfold/{f}"] for f in FIELDS)
    for got, want in zip(coupled_step_maps(D, K, p0, p1, h, tolerance=-1.0),
                         coupled_maps(D, K, p0, p1, h)):
        assert np.array_equal(got, want)


def test_no_step_and_a_run_too_short_for_nodes():
    D, K, p0, p1, h = (STORED[f"l_beam_unfold/{f}"] for f in FIELDS)
    Phi, g = coupled_step_maps(D[:0], K[:0], p0[:0], p1[:0], h[:0])
    assert Phi.shape == (0, 12, 12) and g.shape == (0, 12)
    n = 4 * NODE_SPACING  # fewer than five nodes: every step exact
    for got, want in zip(coupled_step_maps(D[:n], K[:n], p0[:n], p1[:n], h[:n]),
                         coupled_maps(D[:n], K[:n], p0[:n], p1[:n], h[:n])):
        assert np.array_equal(got, want)


def test_a_pulse_between_two_nodes_is_stepped_exactly():
    # One step's coupling doubled (a load or an acceleration held for one step): no node
    # sees it, the check on the step's own coefficients does, and that step takes the
    # exact exponential, bit for bit, while most others stay interpolated.
    D, K, p0, p1, h = (STORED[f"l_beam_unfold/{f}"].copy() for f in FIELDS)
    i = 5 * NODE_SPACING + NODE_SPACING // 2
    K[i] += K[i] - np.diag(np.diag(K[i]))
    Phi, g = coupled_step_maps(D, K, p0, p1, h)
    Phi_x, g_x = coupled_maps(D, K, p0, p1, h)
    exact = np.all(Phi == Phi_x, axis=(1, 2)) & np.all(g == g_x, axis=1)
    assert exact[i]
    assert exact.mean() < 0.5


def test_uncoupled_update_is_chopras_at_any_phase():
    # Chopra's Table 5.2.1 (modal_step) for omega h from 1e-3 to 200, damped and not; the
    # closed form's own cancellation at omega h = 1e-3 (~1e-10 relative) bounds the forcing.
    w = np.array([0.01, 1.0, 30.0, 2000.0])
    z = np.array([0.0, 0.05, 0.0, 0.02])
    h = np.array([0.1])
    c = modal_step(w, z, 0.1)
    A, B, Ap, Bp, e0, e1, d0, d1 = _uncoupled_coefficients((z * w)[None],
                                                          (w * np.sqrt(1 - z * z))[None], h)
    for got, want in ((A, c.A), (B, c.B), (Ap, c.Ap), (Bp, c.Bp), (e0, c.C), (e1, c.D),
                      (d0, c.Cp), (d1, c.Dp)):
        assert np.allclose(got[0], want, rtol=1e-9, atol=1e-12 * np.abs(want).max())


def test_uncoupled_update_backwards_is_its_inverse():
    rng = np.random.default_rng(1)
    a = rng.uniform(-0.5, 0.5, (20, 3))
    b = rng.uniform(0.5, 50.0, (20, 3))
    h = rng.uniform(1e-3, 0.5, 20)
    P, _, _ = _uncoupled(a, b, h)
    Q, _, _ = _uncoupled(a, b, -h)
    # Round-off of e^(+-a h) and of omega^2 / b against 1 / b: ~1e-13 at |a h| <= 0.25.
    assert np.abs(P @ Q - np.eye(6)).max() <= 1e-11


def test_blocked_march_is_stepping_one_by_one():
    rng = np.random.default_rng(2)
    for n in (0, 1, 31, 32, 33, 1000):
        Phi = np.eye(4) + 0.05 * rng.standard_normal((n, 4, 4))
        g = rng.standard_normal((n, 4))
        x0 = rng.standard_normal(4)
        x = march(np.concatenate([np.eye(4)[None], Phi]), np.concatenate([x0[None], g]))[1:]
        got = affine_states(Phi, g, x0)
        # The same sums in another order: products of up to 32 maps of norm ~1.2.
        assert np.abs(got - x).max() <= 1e-12 * np.abs(x).max()


def _stepwise(db, t, x, eta, deta, omega, refs, table, on_step, mon):
    """system_modes._march_known as system_modes._march does it, a step at a time."""
    k = eta.shape[1]
    return qs._march(db, t, lambda i: (x[i + 1, :k], x[i + 1, k:]), eta, deta, omega, refs,
                     table, False, on_step, mon)


@pytest.fixture(scope="module")
def unfold_runs(tmp_path_factory):
    """The shipped unfold: with the interpolated step, with the exact one, and with the
    interpolated step marched a step at a time."""
    scen = load_scenario(ROOT / "scenarios" / "l_beam_unfold.toml")
    db = tmp_path_factory.mktemp("fast") / "unfold.h5"
    build_database(scen.path, db, progress=False)

    def run(**swap):
        saved = {name: getattr(qs, name) for name in swap}
        for name, f in swap.items():
            setattr(qs, name, f)
        try:
            return run_slew(scen, "system-modes", str(db), fps=None, log=lambda m: None)
        finally:
            for name, f in saved.items():
                setattr(qs, name, f)
    return run(), run(coupled_step_maps=coupled_maps), run(_march_known=_stepwise)


def test_the_march_of_known_states_records_what_stepping_does(unfold_runs):
    fast, _, stepped = unfold_runs
    assert np.array_equal(fast.eta, stepped.eta)
    assert len(fast.switches) == len(stepped.switches) > 0
    # The transfer records take the largest state norm so far, summed in another order:
    # round-off (achieved 4e-22 on transfer losses of up to 2.7e-6: 2e-16 of them).
    assert np.allclose(fast.switches, stepped.switches, rtol=1e-12, atol=0.0)
    assert np.allclose(fast.monitor["transfer_loss"], stepped.monitor["transfer_loss"],
                       rtol=1e-12, atol=1e-300)


def test_shipped_unfold_tip_is_the_exact_steps(unfold_runs):
    fast, exact, _ = unfold_runs
    assert fast.attrs["model"] == "complete"
    y, y_ref = np.asarray(fast.elastic["tip"]), np.asarray(exact.elastic["tip"])
    # Achieved 1.2e-9 of the peak (the acceptance is 1e-6 of it).
    assert np.abs(y - y_ref).max() <= 1e-8 * np.abs(y_ref).max()
