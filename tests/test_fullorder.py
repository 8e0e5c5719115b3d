"""The full-order references' fast path (modal_db.bodyaxes, maneuver.keptlu,
maneuver.fullorder) against the straightforward computation it replaced
(tests/helpers.fresh_state_matrices / fresh_full_order: every level re-assembled from nothing
in the base frame, turned into body axes with sparse products, the Newmark matrix factored
afresh at every step):

* the body-axes matrices of a configuration (the constant part plus the joint block) against
  ``R^T M(q) R``, ``R^T K(q) R``, ``R^T K_G R`` and the maps ``L^T T R`` of a fresh assembly;
* one time level's matrices, operators and load against the fresh level's;
* the kept, refined factorization against direct solves, and that it refactors when the
  matrix has moved too far;
* slices of reference slews (clamped, free base, a Nastran body's constraints) against the
  fresh integration, to round-off.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from conftest import SCENARIOS
from helpers import fresh_full_order, fresh_state_matrices

from maneuver.base import free_base_motion
from maneuver.fullorder import _setup, integrate_full_order, level
from maneuver.keptlu import STAGNANT, kept_solve
from maneuver.scenario import load_scenario
from maneuver.slew import slew_for
from maneuver.time_steps import slew_loads
from modal_db import assemble, build_structure
from modal_db.assembly import body_axes, geometric_stiffness_matrix
from modal_db.bodyaxes import (
    body_axes_model,
    from_full,
    geometric_data,
    joint_block,
    mass_data,
    stiffness_data,
    to_full,
)
from modal_db.kinematics import place

# Planar and 3D chains, a free base, a Nastran deck's constraints, a URDF arm with payloads.
NAMES = ("l_beam_unfold", "two_link_arm", "arm_3d_slew", "spacecraft_array_slew",
         "nastran_boom_unfold", "urdf_flexible_arm")


def _dense(A):
    return A if isinstance(A, np.ndarray) else A.toarray()


def _rel(ours, ref) -> float:
    return float(np.abs(ours - ref).max() / np.abs(ref).max())


@pytest.mark.parametrize("name", NAMES)
def test_body_axes_matrices_are_the_assembled_ones(name):
    # Achieved <= 5e-16 on every shipped scenario (the same sums in another order); bound
    # 1e-13, round-off of sums over ~100 terms with room.
    scen = load_scenario(SCENARIOS / f"{name}.toml")
    st = build_structure(scen)
    bam = body_axes_model(st)
    rng = np.random.default_rng(5)
    q = np.array(scen.q0, float) + rng.normal(size=len(scen.movable))
    asm = assemble(st, q)
    R = body_axes(st, asm)
    pl = place(st.tree, q)
    names = st.model.body_names
    S = joint_block(st, bam, np.array([pl.rotation[b] for b in names]),
                    np.array([pl.origin[b] for b in names]))
    N = rng.normal(size=len(st.model.axial_stiffness))
    pairs = [(mass_data(bam, S), R.T @ asm.M @ R), (stiffness_data(bam, S), R.T @ asm.K @ R),
             (geometric_data(bam, S, N), R.T @ geometric_stiffness_matrix(st, asm, N) @ R)]
    for data, ref in pairs:
        assert _rel(_dense(bam.matrix(data)), ref.toarray()) <= 1e-13
    w = rng.normal(size=bam.n)
    TR = asm.T @ R
    assert _rel(to_full(bam, S, w), asm.L.T @ (TR @ w)) <= 1e-13
    y = rng.normal(size=6 * st.n_nodes)
    assert _rel(from_full(bam, S, y), TR.T @ (asm.L @ y)) <= 1e-13


@pytest.mark.parametrize("name", NAMES)
def test_level_is_the_fresh_level(name):
    # M_w, K_w (+ K_inertial + K_G), G and R^T f at random rates, accelerations and loads.
    # Achieved <= 5e-16 (clamped); with a free base, K_G's stress state is the inertia-
    # relief response to loads that are mostly rigid (the base's own acceleration), whose
    # round-off the projection amplifies: 1e-8 of K there (the fresh computation moves as
    # much under a reordering of its sums). Bounds 1e-12 and 1e-6.
    scen = load_scenario(SCENARIOS / f"{name}.toml")
    st = build_structure(scen)
    rng = np.random.default_rng(2)
    nq = len(scen.movable)
    q = np.array(scen.q0, float) + rng.normal(size=nq)
    v, a = rng.normal(size=nq), rng.normal(size=nq)
    loads = list(zip(scen.loads, rng.normal(size=len(scen.loads))))
    base = None
    if scen.base == "free":
        base = (pin.neutral(st.tree.model)[:7], 0.1 * rng.normal(size=6),
                0.1 * rng.normal(size=6))
    _, _, Mw, Kw, G, F = fresh_state_matrices(st, q, v, a, loads, True, base, True)
    lv, _ = level(st, _setup(st, (), loads), q, v, a, loads, True, base, True)
    x = rng.normal(size=len(F))
    assert _rel(lv.F, F) <= 1e-12
    assert _rel(lv.Mw @ x, Mw @ x) <= 1e-12
    assert _rel(lv.G @ x, G @ x) <= 1e-12
    assert _rel(lv.K @ x, Kw @ x) <= (1e-6 if base is not None else 1e-12)


def test_kept_solve_refines_to_round_off_and_refactors_when_far():
    # A sequence of SPD matrices drifting a little (1e-6 per step) everywhere and a lot
    # (1e-2) in a 4 x 4 block: the block is taken exactly, the drift by sweeps; every
    # solution has a componentwise backward error within the accepted round-off floor and
    # is a direct solve's to ~kappa eps (kappa ~ 10 here).
    rng = np.random.default_rng(0)
    n = 60
    B = sp.random(n, n, 0.1, random_state=1)
    A0 = (B @ B.T + n * sp.eye(n)).tocsc()
    cols = np.array([3, 4, 10, 11])
    E = sp.csc_matrix((np.ones(4), (cols, np.arange(4))), shape=(n, 4))
    factored = []

    def factor_of(A):
        def factor():
            factored.append(1)
            return spla.splu(A), abs(A)
        return factor

    kept = None
    for i in range(30):
        D = rng.normal(size=(4, 4))
        A = (A0 * (1 + 1e-6 * i) + 1e-2 * i * E @ sp.csc_matrix(D @ D.T) @ E.T).tocsc()
        b = rng.normal(size=n)
        x, kept = kept_solve(kept, lambda y, A=A: A @ y, b, factor_of(A), cols,
                             A[cols][:, cols].toarray())
        ref = spla.spsolve(A, b)
        berr = np.max(np.abs(b - A @ x) / (abs(A) @ np.abs(x) + np.abs(b)))
        assert berr <= STAGNANT
        assert np.abs(x - ref).max() <= 1e-13 * np.abs(ref).max()
    assert len(factored) == 1  # the block is exact and the drift is slow: one factor
    # A matrix far from the kept one (everything doubled) is factored afresh.
    A = (2 * A0).tocsc()
    x, _ = kept_solve(kept, lambda y: A @ y, b, factor_of(A), cols, A[cols][:, cols].toarray())
    assert len(factored) == 2
    assert np.abs(x - spla.spsolve(A, b)).max() <= 1e-13 * np.abs(x).max()


@pytest.mark.parametrize("name,method", [
    ("l_beam_unfold", "floating-frame"), ("l_beam_unfold", "direct"),
    ("two_link_arm", "floating-frame"), ("arm_3d_slew", "floating-frame"),
    ("spacecraft_array_slew", "floating-frame"), ("nastran_boom_unfold", "direct")])
def test_reference_slew_is_the_fresh_integration(name, method):
    # 60 steps of 2 ms from 30 % into each scenario's slew (the joints moving), its loads on:
    # the points' elastic displacement, the elastic joint torques and the energy against
    # the fresh integration. Achieved 3e-13 of each peak (unfold) to 7e-11 (3D arm: the
    # joint torque, from accelerations, carries the round-off of the stiff modes, which
    # the trapezoidal rule does not damp); bound 2e-10. (Whole slews of the 48-DOF unfold:
    # <= 7e-11, benchmarks/README.md.)
    scen = load_scenario(SCENARIOS / f"{name}.toml")
    st = build_structure(scen)
    slew = slew_for(scen, st)
    t = 0.3 * slew.duration + 2e-3 * np.arange(61)
    q, v, a = slew(t)
    loads = [(s, pr.value(t)) for s, pr in slew_loads(scen, slew)]
    points = tuple(p.name for p in scen.points)
    bm = free_base_motion(st, t, q, v, a) if scen.base == "free" else None
    run = integrate_full_order(st, t, q, v, a, loads, method, points, base=bm)
    elastic, torque, energy = fresh_full_order(st, t, q, v, a, loads, method, points, bm)
    for p in points:
        assert np.abs(elastic[p]).max() > 0.0
        assert _rel(run.elastic[p], elastic[p]) <= 2e-10
    if q.shape[1]:
        assert _rel(run.elastic_torque, torque) <= 2e-10
    assert _rel(run.energy, energy) <= 2e-10
