"""A free-floating base: the hub moves so that the rigid tree's momentum stays zero."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import SCENARIOS

from maneuver.base import free_base_motion
from maneuver.rigid import rigid_motion
from maneuver.scenario import load_scenario
from maneuver.slew import slew_for
from modal_db.assembly import assemble
from modal_db.bodies import rigid_field
from modal_db.structure import build_structure


def _momentum(st, asm, q, v, a, base):
    # Independent of Pinocchio's inertias: the FE model's own mass, P = R^T M_full v_full,
    # linear momentum and angular momentum about the base origin (base axes).
    rm = rigid_motion(st, asm, q, v, a, base)
    R = rigid_field(asm.positions, np.zeros(3))
    return R.T @ (asm.M_full @ rm.velocity_full)


def test_free_base_conserves_linear_and_angular_momentum():
    scen = load_scenario(SCENARIOS / "spacecraft_array_slew.toml")
    st = build_structure(scen)
    slew = slew_for(scen)
    t = np.linspace(0.0, 80.0, 801)
    q, v, a = slew(t)
    bm = free_base_motion(st, t, q, v, a)
    for i in (150, 300, 450):
        asm = assemble(st, q[i])
        P_free = _momentum(st, asm, q[i], v[i], a[i], (bm.q[i], bm.v[i], bm.a[i]))
        P_held = _momentum(st, asm, q[i], v[i], a[i], None)  # the same slew, hub held
        # FE mass and Pinocchio inertias are the same rigid-body inertia (rigid_inertia
        # projects the FE mass), so the residual is round-off.
        assert np.abs(P_free).max() < 1e-9 * np.abs(P_held).max(), (P_free, P_held)
        assert np.abs(P_held).max() > 1.0  # the boom does carry momentum
    # The hub reacts: it turns against the boom (quaternion z component) and drifts.
    yaw = 2 * np.arctan2(bm.q[-1, 5], bm.q[-1, 6])
    assert yaw < -np.radians(0.5)
    assert np.linalg.norm(bm.q[-1, :3]) > 1e-3
    # At rest after the slew, the base is at rest too.
    assert np.abs(bm.v[-1]).max() < 1e-12


def test_free_base_pose_integration_is_second_order():
    scen = load_scenario(SCENARIOS / "spacecraft_array_slew.toml")
    st = build_structure(scen)
    slew = slew_for(scen)
    finals = []
    for n in (101, 201, 401):
        t = np.linspace(0.0, 60.0, n)
        bm = free_base_motion(st, t, *slew(t))
        finals.append(bm.q[-1].copy())
    d1 = np.linalg.norm(finals[0] - finals[1])
    d2 = np.linalg.norm(finals[1] - finals[2])
    assert 3.0 < d1 / d2 < 5.0  # midpoint rule: error ratio 4 per halving


@pytest.mark.slow
def test_free_base_slew_of_20_s_against_the_full_order_references(tmp_path):
    # The free-base figures of docs/slew-simulation.md: the spacecraft slew shortened to 20 s
    # (moves and record; rate ratio 0.03), system modes against floating-frame 0.288 % of
    # the peak at the antenna and 0.289 % at the array tip, against direct 0.288 % at both;
    # direct against floating-frame 6.6e-5 and 1.1e-4; joint torques of system modes
    # against direct 0.16 % and 0.23 %. Before the references reported the mean-axis
    # elastic field (issue 12, maneuver/fullorder.py) these were 1.69 % / 2.48 % against
    # floating-frame and 3.8 % against direct: the rigid drift of the references' w.
    # What the figures hold is deterministic, so each bound sits 1.1x above its figure
    # (the references' mutual agreement: 1.5x, the order of their Newmark differences).
    from maneuver.results import elastic_difference, torque_difference
    from maneuver.run import run_slew
    from modal_db.build import build_database

    text = (SCENARIOS / "spacecraft_array_slew.toml").read_text()
    text = text.replace("duration = 80.0", "duration = 20.0")
    text = text.replace("duration = 60.0", "duration = 20.0")
    p = tmp_path / "sc20.toml"
    p.write_text(text)
    build_database(p, tmp_path / "sc20.db.h5", progress=False)
    scen = load_scenario(p)
    r = {m: run_slew(scen, m, str(tmp_path / "sc20.db.h5"), fps=None)
         for m in ("system-modes", "direct", "floating-frame")}
    sm_ff = [elastic_difference(r["system-modes"], r["floating-frame"], pt)
             for pt in ("antenna", "array_tip")]
    di_ff = [elastic_difference(r["direct"], r["floating-frame"], pt)
             for pt in ("antenna", "array_tip")]
    tq = [torque_difference(r["system-modes"], r["direct"], j) for j in range(2)]
    sm_di = [elastic_difference(r["system-modes"], r["direct"], pt)
             for pt in ("antenna", "array_tip")]
    assert max(sm_ff) < 0.0032, sm_ff
    assert max(sm_di) < 0.0032, sm_di
    assert di_ff[0] < 1e-4 and di_ff[1] < 1.7e-4, di_ff
    assert tq[0] < 0.0018 and tq[1] < 0.0025, tq


def test_full_order_field_of_a_free_base_is_in_the_mean_axis_frame():
    # The references' outputs on a free base are the mean-axis elastic field (issue 12,
    # maneuver/fullorder.py): mass-orthogonal to the rigid-body motions, the condition the
    # system modes meet and the Exudyn run's base frame is fitted to. Checked on the full
    # nodal field with the FE model's own full mass and rigid motions (not the reduced
    # projector the code uses), at every recorded step of a coarse run of the free hub.
    from maneuver.fullorder import integrate_full_order

    scen = load_scenario(Path(__file__).parent / "data" / "free_hub_beam.toml")
    st = build_structure(scen)
    slew = slew_for(scen)
    t = np.linspace(0.0, 15.0, 301)
    q, v, a = slew(t)
    bm = free_base_motion(st, t, q, v, a)
    run = integrate_full_order(st, t, q, v, a, [], "direct", ("tip",), torques=False,
                               record=np.arange(0, 301, 30), base=bm)
    for j, i in enumerate(range(0, 301, 30)):
        asm = assemble(st, q[i])
        Phi = rigid_field(asm.positions, np.zeros(3))[:, [0, 1, 5]]
        u = run.u_record[j]
        d = np.linalg.solve(Phi.T @ asm.M_full @ Phi, Phi.T @ (asm.M_full @ u))
        # Round-off of the projection: 1e-12 of the field (its largest component, m or rad,
        # against the rigid coordinates, m and rad about the base origin, lever ~4 m).
        assert np.abs(d).max() <= 1e-12 * max(np.abs(u).max(), 1e-30), (i, d)
    assert np.abs(run.elastic["tip"]).max() > 1e-5  # the beam did deflect
