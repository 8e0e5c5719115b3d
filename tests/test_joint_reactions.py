"""Joint reactions, all six components in the joint frame (:mod:`maneuver.joint_reactions`):
the rigid part against Euler's equations of a spinning-up arm and against Pinocchio's RNEA,
the elastic part against the section forces at a clamp (the stiffness route to the same
wrench) and the shipped unfold against Exudyn's joint constraint forces."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import RHO, SCENARIOS, A, I, beam_table, structure_of
from helpers import scenario_toml

from maneuver.base import free_base_motion
from maneuver.joint_reactions import (
    Frames,
    elastic_wrenches,
    joint_reactions,
    reaction_joints,
    rigid_wrenches,
    summary_lines,
)
from maneuver.results import read_results
from maneuver.run import run_slew
from maneuver.scenario import load_scenario
from modal_db.assembly import assemble
from modal_db.build import build_database
from modal_db.kinematics import pin_configuration
from modal_db.modes import system_modes
from modal_db.structure import build_structure

QUIET = dict(log=lambda m: None, fps=None)




# -- the rigid part: closed forms ----------------------------------------------------------

L_ARM, M_P = 1.0, 20.0
C_P = np.array([0.05, 0.02, -0.01])  # the payload's centre of mass from the wrist, m
I_P = np.array([[0.4, 0.01, 0.0], [0.01, 0.3, 0.02], [0.0, 0.02, 0.2]])  # about it, kg m^2
AXIS = np.array([0.0, 0.6, 0.8])  # the shoulder's axis, child frame: tilted off the beam's z


def _arm():
    """A steel beam (Euler-Bernoulli, conftest's section) along its x from a shoulder whose
    axis is tilted 37 deg from z, and a rigid payload on a fixed wrist at its tip."""
    return structure_of({
        "base": {"type": "clamped", "planar": False},
        "bodies": {"B": beam_table(length=L_ARM, elements=4),
                   "P": {"type": "rigid", "mass": M_P, "center_of_mass": list(C_P),
                         "inertia": [I_P[0, 0], I_P[1, 1], I_P[2, 2], I_P[0, 1], I_P[0, 2],
                                     I_P[1, 2]]}},
        "joints": {"shoulder": {"type": "revolute", "parent": "base", "child": "B",
                                "axis": list(AXIS), "at": [0.1, 0.2, 0.0]},
                   "wrist": {"type": "fixed", "parent": "B", "child": "P",
                             "at": [L_ARM, 0.0, 0.0]}}})


def _euler(m, c, I_c, w, al, F_extra=None):
    """Euler's equations of a body turning about a fixed point O at w, al (all in one set of
    axes; c its centre of mass from O, I_c about it): F = m a_c, C = I_c al + w x I_c w +
    c x F (Goldstein, Classical Mechanics, Sec. 5.5)."""
    a_c = np.cross(al, c) + np.cross(w, np.cross(w, c))
    F = m * a_c
    return np.concatenate([F, I_c @ al + np.cross(w, I_c @ w) + np.cross(c, F)])


def test_spin_up_at_constant_acceleration_closed_form():
    """The arm spun up from rest at alpha = 2 rad/s^2 about its tilted axis: every quantity
    in the child frame is constant but omega = alpha t, so the reactions are Euler's
    equations about the joint point (a rigid body turning about a fixed point). The beam: a
    thin rod of m = rho A L along x, I_O = m L^2 / 3 (1 - e e^T) + rho (I_y + I_z) L e e^T
    (Euler-Bernoulli: no rotary inertia in bending; the polar moment carries torsion); the
    payload: its mass at the tip plus its own inertia. The wrist (a fixed joint) carries the
    payload alone, from the wrist point moving on its circle. Achieved 3.3e-16 of the peak
    (round-off); bound 1e-12. Only the rigid part: the elastic part is zero at rest and is
    tested below."""
    st = _arm()
    alpha = 2.0
    t = np.linspace(0.0, 1.5, 7)
    q, v, a = (0.5 * alpha * t**2)[:, None], (alpha * t)[:, None], np.full((7, 1), alpha)
    r = joint_reactions(st, t, q, v, a)
    s = AXIS / np.linalg.norm(AXIS)
    e = np.array([1.0, 0.0, 0.0])
    m_r = RHO * A * L_ARM
    I_rod = m_r * L_ARM**2 / 3 * (np.eye(3) - np.outer(e, e)) + RHO * 2 * I * L_ARM * np.outer(e, e)
    tip = L_ARM * e
    for k, tk in enumerate(t):
        w, al = alpha * tk * s, alpha * s
        # The rod about O (its I_O already about O: c x F is inside it, so F apart).
        rod = np.concatenate([m_r * (np.cross(al, tip / 2) + np.cross(w, np.cross(w, tip / 2))),
                              I_rod @ al + np.cross(w, I_rod @ w)])
        pay = _euler(M_P, tip + C_P, I_P, w, al)
        want = rod + pay
        peak = np.abs(want).max()
        assert np.abs(r.wrench["shoulder"][k] - want).max() <= 1e-12 * max(peak, 1.0)
        # The wrist: the payload's wrench about the wrist point.
        wr = _euler(M_P, tip + C_P, I_P, w, al)
        wr[3:] -= np.cross(tip, wr[:3])
        assert np.abs(r.wrench["wrist"][k] - wr).max() <= 1e-12 * max(np.abs(wr).max(), 1.0)


def test_rigid_part_is_pinocchios_rnea_joint_force():
    """At random states the shoulder's reaction is ``data.f`` of ``pinocchio.rnea``, the
    spatial force transmitted through the joint in its own frame (an independent
    algorithm: recursive, with spatial inertias merged per joint), and its component about
    the axis the RNEA torque. Achieved 2.4e-15; bound 1e-12 (round-off)."""
    st = _arm()
    tree, rng = st.tree, np.random.default_rng(7)
    q, v, a = rng.normal(size=(3, 5, 1))
    r = joint_reactions(st, np.arange(5.0), q, v, a)
    data = tree.model.createData()
    jid = tree.model.getJointId("shoulder")
    s = AXIS / np.linalg.norm(AXIS)
    for k in range(5):
        rates = np.zeros((2, tree.model.nv))
        rates[:, tree.v_index] = v[k], a[k]
        tau = pin.rnea(tree.model, data, pin_configuration(tree, q[k]), rates[0], rates[1])
        f = np.concatenate([data.f[jid].linear, data.f[jid].angular])
        w = r.wrench["shoulder"][k]
        assert np.abs(w - f).max() <= 1e-12 * np.abs(f).max()
        assert abs(w[3:] @ s - tau[0]) <= 1e-12 * np.abs(f).max()


def test_steady_spin_is_the_integral_of_the_centrifugal_load():
    """A beam spinning steadily at omega about z at its root (no payload): the reaction
    is the integral of its centrifugal load, F = -int rho A omega^2 x dx = -m omega^2 L / 2
    along the beam (the parent pulls the beam in), and no moment. Achieved 3.2e-16; bound
    1e-12 (round-off)."""
    st = structure_of({"base": {"type": "clamped", "planar": True},
                       "bodies": {"B": beam_table(length=2.0, elements=6)},
                       "joints": {"hub": {"type": "revolute", "parent": "base", "child": "B",
                                          "axis": [0.0, 0.0, 1.0]}}})
    w = 3.0
    q = np.array([[0.0], [0.7]])
    r = joint_reactions(st, np.zeros(2), q, np.full((2, 1), w), np.zeros((2, 1)))
    m = RHO * A * 2.0
    want = np.array([-m * w**2 * 1.0, 0, 0, 0, 0, 0])
    assert np.abs(r.wrench["hub"] - want).max() <= 1e-12 * abs(want[0])


def test_free_base_inertial_wrenches_balance():
    """A free-floating spacecraft (hub, two arrays, a two-joint boom, a reflector) moving
    its joints while the base turns and drifts with zero momentum (maneuver.base, from
    Pinocchio's centroidal momentum): no joint acts from outside, so the bodies' rigid
    inertial wrenches, summed about one point, vanish, dh/dt = 0; and any elastic field of
    the system modes is mass-orthogonal to the rigid motions, so their inertial wrenches
    sum to zero too (the modes' mean-axis condition). Achieved 9e-16 and 2e-16 of the
    largest body's; bound 1e-12 (round-off)."""
    scen = load_scenario(SCENARIOS / "spacecraft_array_slew.toml")
    st = build_structure(scen)
    assert reaction_joints(scen) == ("left_mount", "right_mount", "shoulder", "elbow", "feed")
    t = np.linspace(0.0, 2.0, 9)
    nq = len(scen.movable)
    q = 0.3 * np.outer(np.sin(t), np.ones(nq))
    v, a = 0.3 * np.outer(np.cos(t), np.ones(nq)), -q
    bm = free_base_motion(st, t, q, v, a)
    W, frames = rigid_wrenches(st, q, v, a, (bm.q, bm.v, bm.a))
    assert np.abs(_about_base(W, frames.origin)).max() <= 1e-12 * np.abs(W).max()
    # The elastic part at one configuration, in the FE base frame the assembly is written
    # in: three modes at arbitrary accelerations.
    asm = assemble(st, q[3])
    u_dd = (asm.T @ system_modes(asm, 3).shapes @ np.array([1.0, -0.5, 0.25]))
    R = np.array([[asm.body_rotation[b] for b in scen.body_names]])
    o = np.array([[_origin(st, asm, b) for b in scen.body_names]])
    We = elastic_wrenches(st, Frames(R, o), u_dd.reshape(1, -1, 6))
    assert np.abs(_about_base(We, o)).max() <= 1e-12 * np.abs(We).max()


def _about_base(W, origin):
    """Bodies' wrenches (nt, B, 6) about their origins (nt, B, 3) summed about the base
    frame's origin, (nt, 6)."""
    return np.concatenate([W[..., :3].sum(axis=1),
                           (W[..., 3:] + np.cross(origin, W[..., :3])).sum(axis=1)], axis=1)


def _origin(st, asm, body):
    """A body frame's origin at the assembly's configuration, base frame: its first node
    less that node's position in the body frame, turned."""
    mesh = st.meshes[body]
    return asm.positions[st.node_offset[body]] - asm.body_rotation[body] @ mesh.nodes[0]


# -- the elastic part: the inertial and the stiffness routes at a clamp -------------------


def test_clamp_reaction_equals_root_section_force(tmp_path):
    """A steel cantilever (10 elements) pushed at its tip (5 N s, a half-sine of 0.05 s, about
    the first mode's period, along y and z) and left to vibrate, undamped: the reaction at
    the clamp by the inertial route (the loads and M u'' summed over the beam, u'' from the
    node shapes) against the root element's end-1 section forces by mode acceleration (the
    stiffness route, K u; the reaction is minus them: V_y = P, M_z = P L under a static tip
    load, whose reaction is -P and -P L). With the same modes the two are the same sum but
    for the root node's share of the first element's consistent mass, which the support
    takes directly and no element end force carries: measured 4.8e-4 of the peak force
    and 1.5e-5 of the peak moment (the share's lever is zero); bounds 1e-3 and 5e-5. (A
    1 ms blow rings the modes near the root, whose share is then 0.8 % with 8 modes and 3 %
    with 16: the share is the mesh's, not the modes'.)"""
    imp = {"type": "impulse", "impulse": 5.0, "duration": 0.05, "shape": "half-sine"}
    data = {
        "base": {"type": "clamped", "planar": False},
        "bodies": {"B": beam_table(length=2.0, elements=10)},
        "joints": {"root": {"type": "revolute", "parent": "base", "child": "B",
                            "axis": [0.0, 0.0, 1.0]}},
        "points": {"tip": {"body": "B", "at": [2.0, 0.0, 0.0]}},
        "loads": {"Py": {"point": "tip", "direction": [0.0, 0.6, 0.8], "profile": imp}},
        "database": {"modes": 8, "guard": 2, "section_forces": True, "node_shapes": True},
        "slew": {"duration": 0.2, "loads": ["Py"], "model": "quasistatic"},
    }
    path = tmp_path / "c.toml"
    path.write_text(scenario_toml(data))
    db = build_database(path, progress=False).path
    r = run_slew(load_scenario(path), db_path=str(db), **QUIET)
    assert r.reactions.elastic == "complete"
    w = r.reactions.wrench["root"]
    s = r.sections["B"].forces[:, 0, 0]  # (nt, 6) N V_y V_z T M_y M_z at the clamp
    fpk, mpk = np.abs(w[:, :3]).max(), np.abs(w[:, 3:]).max()
    assert mpk > 1.0  # the beam does ring
    assert np.abs(w[:, :3] + s[:, :3]).max() <= 1e-3 * fpk
    assert np.abs(w[:, 3:] + s[:, 3:]).max() <= 5e-5 * mpk


# -- the shipped unfold against Exudyn ------------------------------------------------------


@pytest.fixture(scope="module")
def unfold(tmp_path_factory):
    """The shipped unfold by system modes (its database keeps node shapes) and by Exudyn at
    the engine's default mesh (the coarsest the Exudyn tests use: 2 per FE element)."""
    d = tmp_path_factory.mktemp("unfold_reactions")
    p = Path(shutil.copy(SCENARIOS / "l_beam_unfold.toml", d / "l_beam_unfold.toml"))
    build_database(p, d / "db.h5", progress=False)
    scen = load_scenario(p)
    return d, sm_run(scen, d / "db.h5"), run_slew(scen, "exudyn", **QUIET)


def sm_run(scen, db):
    return run_slew(scen, "system-modes", str(db), **QUIET)


def _against(r, ref, joint):
    """max |r - ref| / peak |ref| per component (r's samples), and ref's peaks."""
    w = ref.reactions.wrench[joint]
    y = np.array([np.interp(r.t, ref.t, w[:, c]) for c in range(6)]).T
    pk = np.abs(y).max(axis=0)
    return np.abs(r.reactions.wrench[joint] - y).max(axis=0) / np.where(pk > 0, pk, 1.0), pk


def test_unfold_elbow_and_root_against_exudyn(unfold):
    """The issue's check: the elbow reaction within 2 % of its peak. Planar: F_x, F_y and
    M_z in the joint frame (the out-of-plane three are zero in both). Measured, per
    component: elbow 0.79 % (F_x), 0.23 % (F_y), 0.13 % (M_z, the torque); root (a fixed
    joint, which no torque output carries) 1.0 %, 0.55 %, 0.25 %. Bound 2 % (the issue's);
    the system modes' tip already agrees with Exudyn to 0.5 % on this slew (test_exudyn)."""
    _, sm, ex = unfold
    assert ex.reactions.elastic == "engine" and sm.reactions.elastic == "complete"
    for joint in ("elbow", "root"):
        err, pk = _against(sm, ex, joint)
        assert pk[0] > 5.0 and pk[1] > 5.0 and pk[5] > 50.0  # there is a load to compare
        assert np.all(pk[2:5] == 0.0)
        assert np.abs(sm.reactions.wrench[joint][:, 2:5]).max() <= 1e-9 * pk.max()
        assert err.max() < 0.02, (joint, err)


def test_unfold_elbow_moment_about_the_axis_is_the_torque(unfold):
    """The reaction's moment about a revolute axis is the joint torque: for Exudyn the same
    multiplier (turned into the joint frame about that axis: round-off, bound 1e-12) and, by
    system modes, to the interpolation of the maps (the torque's L^T eta'' blends
    L = Phi^T M J at the grid points, the reaction blends the node shapes and takes M J at
    q(t)): measured 6.7e-7 of the peak, bound 1e-5."""
    _, sm, ex = unfold
    pk = np.abs(sm.torque[:, 0]).max()
    assert np.abs(ex.reactions.wrench["elbow"][:, 5] - ex.torque[:, 0]).max() <= 1e-12 * pk
    assert np.abs(sm.reactions.wrench["elbow"][:, 5] - sm.torque[:, 0]).max() <= 1e-5 * pk


def test_without_node_shapes_the_elastic_part_is_about_the_axis_only(unfold):
    """A database without node shapes: the reaction holds the rigid part, the loads and the
    torque's elastic part about the axis; the rest of the elastic part is missing, and on
    the unfold it is what rings after the slew: the root moment misses 5.5 % of its peak,
    the elbow's F_y 0.78 %. The run and the summary say so."""
    d, sm, _ = unfold
    text = (d / "l_beam_unfold.toml").read_text().replace("node_shapes = true",
                                                          "node_shapes = false")
    p = d / "no_shapes.toml"
    p.write_text(text)
    build_database(p, d / "no_shapes.h5", progress=False)
    r = sm_run(load_scenario(p), d / "no_shapes.h5")
    assert r.reactions.elastic == "axis"
    assert "about the joint axis only" in summary_lines(r.t, r.reactions)[0]
    pk = np.abs(sm.reactions.wrench["root"][:, 5]).max()
    gap = np.abs(r.reactions.wrench["root"][:, 5] - sm.reactions.wrench["root"][:, 5]).max()
    assert 0.03 < gap / pk < 0.08  # the missing part, measured 5.5 %
    np.testing.assert_allclose(r.reactions.wrench["elbow"][:, 5], r.torque[:, 0],
                               rtol=0, atol=1e-12 * np.abs(r.torque).max())


def test_reactions_in_the_results_file_csv_and_summary(unfold, tmp_path, capsys):
    """maneuver run writes /outputs/joints/<joint>/reaction (nt, 6) with its units, read back
    as computed, one CSV per joint, and prints each joint's peak |force| and |moment| and
    their times: those of the histories."""
    import h5py

    from maneuver.cli import main as maneuver

    d, sm, _ = unfold
    out = tmp_path / "r.h5"
    assert maneuver(["run", str(d / "l_beam_unfold.toml"), "--db", str(d / "db.h5"), "-o",
                     str(out), "--csv", str(tmp_path / "csv"), "--fps", "0"]) == 0
    printed = capsys.readouterr().out
    back = read_results(out)
    assert back.reactions.elastic == "complete"
    for j in ("root", "elbow"):
        assert np.array_equal(back.reactions.wrench[j], sm.reactions.wrench[j])
    with h5py.File(out) as f:
        ds = f["outputs/joints/elbow/reaction"]
        assert ds.shape == (len(sm.t), 6) and ds.attrs["units"] == "N N N N.m N.m N.m"
    rows = (tmp_path / "csv" / "elbow_reaction.csv").read_text().splitlines()
    assert rows[0] == "t_s,Fx_N,Fy_N,Fz_N,Mx_Nm,My_Nm,Mz_Nm"
    assert len(rows) == len(sm.t) + 1
    last = np.array(rows[-1].split(","), float)
    np.testing.assert_allclose(last[1:], sm.reactions.wrench["elbow"][-1], rtol=1e-8)
    assert "joint reactions (rigid, elastic and loads), joint frame:" in printed
    for j in ("root", "elbow"):
        w = sm.reactions.wrench[j]
        f, c = np.linalg.norm(w[:, :3], axis=1), np.abs(w[:, 5])  # planar: M_z alone
        tf, tc = sm.t[np.argmax(f)], sm.t[np.argmax(c)]
        assert (f"  {j}: peak reaction force {f.max():.4g} N at t = {tf:.4g} s, moment "
                f"{c.max():.4g} N m at t = {tc:.4g} s") in printed.splitlines()
