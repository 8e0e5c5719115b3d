"""External loads on a free-floating base drive it: the rigid tree's momentum changes by the
loads' wrench (maneuver/base.py), checked against what does not come from that code: the
conservation law (momentum from the FE mass matrix against the loads' impulse), an
integration of Pinocchio's articulated-body algorithm (Featherstone, Rigid Body Dynamics
Algorithms, 2008, Ch. 7) with the loads as external forces by scipy at tight tolerance, the
closed form of a rigid body under a constant moment, and the issue's repro run whole.

The structure is the smallest free case (tests/data/free_hub_beam.toml: a 100 kg hub,
20 kg m^2, turning a 4 m, 10.8 kg aluminium beam on a joint 0.5 m from its centre), with a
point on the hub and one at the beam's tip, and the slew held still for 2 s first.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from maneuver.base import attitude_change, free_base_motion
from maneuver.profiles import Impulse, Step
from maneuver.rigid import rigid_motion
from maneuver.scenario import load_scenario
from maneuver.slew import slew_for
from modal_db.assembly import assemble
from modal_db.bodies import rigid_field
from modal_db.loads import LoadSpec
from modal_db.structure import build_structure

HERE = Path(__file__).resolve().parent
M_HUB, I_HUB, A_JOINT = 100.0, 20.0, 0.5  # tests/data/free_hub_beam.toml
M_BEAM, L_BEAM = 2700.0 * 1.0e-3 * 4.0, 4.0

POINTS = """
[points.bus]
body = "hub"
at = [0.0, 0.3, {z}]
"""
SLEW = """
[slew]
duration = 12.0

[[slew.joints.shoulder]]
type = "hold"
duration = 2.0

[[slew.joints.shoulder]]
type = "move"
to_deg = 60.0
duration = 6.0
profile = "cycloidal"
"""


def _scenario(folder: Path, planar: bool = True, extra: str = "", slew: str = SLEW) -> Path:
    text = (HERE / "data" / "free_hub_beam.toml").read_text().split("[slew]")[0]
    if not planar:
        text = text.replace("planar = true\n", "")
    p = folder / ("hub.toml" if planar else "hub3d.toml")
    p.write_text(text + POINTS.format(z=0.0 if planar else 0.2) + extra + slew)
    return p


@pytest.fixture(scope="module")
def planar(tmp_path_factory):
    scen = load_scenario(_scenario(tmp_path_factory.mktemp("planar")))
    return scen, build_structure(scen), slew_for(scen)


@pytest.fixture(scope="module")
def spatial(tmp_path_factory):
    scen = load_scenario(_scenario(tmp_path_factory.mktemp("spatial"), planar=False))
    return scen, build_structure(scen), slew_for(scen)


def _grid(breaks, end, dt):
    """Uniform steps of about dt with every breakpoint a sample (as the run's grid)."""
    edges = sorted(set([0.0, end, *breaks]))
    return np.unique(np.concatenate([np.linspace(a, b, max(2, math.ceil((b - a) / dt) + 1))
                                     for a, b in zip(edges, edges[1:])]))


def _held(t):
    z = np.zeros((len(np.atleast_1d(t)), 1))
    return z, z, z


def _world_momentum(st, q, v, a, bm, i):
    """The rigid tree's momentum at sample i, world axes, angular about the world origin,
    from the FE mass matrix (not Pinocchio's inertias): P = R^T M_full v_full about the
    base origin in base axes, then turned and moved by the base pose (the root joint is at
    the FE base frame's origin here, so the free flyer's pose is the base frame's)."""
    asm = assemble(st, q[i])
    rm = rigid_motion(st, asm, q[i], v[i], a[i], (bm.q[i], bm.v[i], bm.a[i]))
    P = rigid_field(asm.positions, np.zeros(3)).T @ (asm.M_full @ rm.velocity_full)
    pose = pin.XYZQUATToSE3(bm.q[i])
    lin = pose.rotation @ P[:3]
    return lin, pose.rotation @ P[3:] + np.cross(pose.translation, lin)


def test_momentum_at_the_end_is_the_loads_impulse(planar):
    # A 1 s force pulse of 30 N along x at the beam's tip (an elastic body's point, on the
    # line through the centre of mass: the tree translates without turning, so its angular
    # impulse about the origin is zero), then a moment on the hub, +20 N m for 3 s and
    # -10 N m for 2 s, while the beam slews: the tree turns, the linear momentum it carries
    # turns in its base axes (the omega x h term) and stays 30 N s along world x. The
    # centre of mass stays on the x axis, so the angular momentum about the origin at the
    # end is the moment's impulse, 40 N m s.
    scen, st, slew = planar
    push = (LoadSpec("push", "tip", "force", (1.0, 0.0, 0.0), "base"),
            Impulse(30.0, 1.0, 0.5))
    turn = [(LoadSpec(f"turn{k}", "bus", "moment", (0.0, 0.0, 1.0), "base"),
             Impulse(m * d, d, s)) for k, (m, d, s) in enumerate([(20.0, 3.0, 3.0),
                                                                  (-10.0, 2.0, 6.0)])]
    loads = [push, *turn]
    t = _grid(list(slew.breakpoints) + [0.5, 1.5, 3.0, 6.0, 8.0], 12.0, 0.02)
    q, v, a = slew(t)
    bm = free_base_motion(st, t, q, v, a, loads, slew)
    lin, ang = _world_momentum(st, q, v, a, bm, len(t) - 1)
    print(f"end: linear {lin - [30, 0, 0]} N s, angular {ang - [0, 0, 40]} N m s (off)")
    # FE mass and Pinocchio inertias are the same rigid-body inertia; what is left is the
    # fourth-order integration of the momentum in turning axes and of the pose (16x less
    # per halving of the step, checked by hand): at 0.02 s steps 2.2e-10 of the linear and
    # 3.7e-10 of the angular impulse, bound 1e-9.
    assert np.abs(lin - [30.0, 0.0, 0.0]).max() <= 1e-9 * 30.0, lin
    assert np.abs(ang - [0.0, 0.0, 40.0]).max() <= 1e-9 * 40.0, ang
    # The base did turn (tens of degrees), and not only by the slew.
    no_loads = free_base_motion(st, t, q, v, a)
    yaw = attitude_change(t, bm.q)[0] * np.sign(bm.q[-1, 5] * bm.q[-1, 6])
    yaw0 = attitude_change(t, no_loads.q)[0] * np.sign(no_loads.q[-1, 5] * no_loads.q[-1, 6])
    assert abs(yaw - yaw0) > math.radians(10.0), (yaw, yaw0)


def _spatial_loads():
    """A skew moment on the hub and two skew forces, one at the hub's point off its centre
    and one at the beam's tip, each turning with its body; on together, then two of them
    reversed (a bang-bang), then off."""
    d1 = tuple(np.array([1.0, 0.5, 2.0]) / np.linalg.norm([1.0, 0.5, 2.0]))
    d2 = tuple(np.array([0.2, 1.0, -0.4]) / np.linalg.norm([0.2, 1.0, -0.4]))
    d3 = tuple(np.array([0.0, 0.6, 0.8]))
    return [(LoadSpec("m", "bus", "moment", d1, "base"), Impulse(15.0 * 3.0, 3.0, 0.0)),
            (LoadSpec("m_back", "bus", "moment", d1, "base"), Impulse(-15.0 * 3.0, 3.0, 3.0)),
            (LoadSpec("f", "bus", "force", d2, "body"), Impulse(8.0 * 4.0, 4.0, 1.0)),
            (LoadSpec("f_tip", "tip", "force", d3, "body"), Step(2.0, 0.5))]


def _fext(model, data, loads, values):
    """The loads as Pinocchio external forces, one per joint, each in its joint's frame."""
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    base = data.oMi[1].rotation
    for (spec, _), f in zip(loads, values):
        fid = model.getFrameId(spec.point)
        j, place = model.frames[fid].parentJoint, model.frames[fid].placement
        d = np.asarray(spec.direction)
        d = place.rotation @ d if spec.frame == "body" else data.oMi[j].rotation.T @ base @ d
        if spec.type == "force":
            fext[j] += pin.Force(f * d, np.cross(place.translation, f * d))
        else:
            fext[j] += pin.Force(np.zeros(3), f * d)
    return fext


def _reference(st, loads, motion, end, moving):
    """The base pose at ``end`` (SE3) by scipy (DOP853, rtol 1e-12) of Pinocchio's
    dynamics with the loads as external forces: with the joint held, ABA on the tree with
    the joint locked; with it moving, the free flyer's six rows of the equations of motion
    (RNEA with the scripted q''), a_b = -M_bb^-1 tau_b(a_b = 0)."""
    tree = st.tree
    full = tree.model
    model = full if moving else pin.buildReducedModel(
        full, [full.getJointId("shoulder")], pin.neutral(full))
    data = model.createData()

    def rhs(t, y):
        x = y[:7] / np.r_[np.ones(3), np.linalg.norm(y[3:7]) * np.ones(4)]
        qj, vj, aj = motion(np.array([t]))
        qp, vp, ap = x, y[7:], np.zeros(6)
        if moving:
            qp = np.r_[x, qj[0]]
            vp, ap = np.r_[y[7:], vj[0]], np.r_[np.zeros(6), aj[0]]
        pin.forwardKinematics(model, data, qp)
        fext = _fext(model, data, loads, [prof.value(t) for _, prof in loads])
        if moving:
            tau = pin.rnea(model, data, qp, vp, ap, pin.StdVec_Force(fext))
            acc = -np.linalg.solve(pin.crba(model, data, qp)[:6, :6], tau[:6])
        else:
            acc = pin.aba(model, data, qp, vp, np.zeros(6), pin.StdVec_Force(fext))
        R = Rotation.from_quat(x[3:7]).as_matrix()
        qx = x[3:7]  # xyzw; its rate q (x) (omega, 0) / 2, omega in the base's own axes
        dq = 0.5 * np.array([qx[3] * y[10] + qx[1] * y[12] - qx[2] * y[11],
                             qx[3] * y[11] + qx[2] * y[10] - qx[0] * y[12],
                             qx[3] * y[12] + qx[0] * y[11] - qx[1] * y[10],
                             -qx[0] * y[10] - qx[1] * y[11] - qx[2] * y[12]])
        return np.r_[R @ y[7:10], dq, acc]

    breaks = sorted({b for _, prof in loads for b in prof.breakpoints} | {0.0, end})
    y = np.r_[pin.neutral(full)[:7], np.zeros(6)]
    for a, b in zip(breaks, breaks[1:]):  # integrate across the loads' jumps, not over them
        if b > end or b <= a:
            continue
        y = solve_ivp(rhs, (a, b), y, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
    y[3:7] /= np.linalg.norm(y[3:7])
    return pin.XYZQUATToSE3(y[:7])


@pytest.mark.parametrize("moving", [False, True], ids=["joint-held", "joint-moving"])
def test_base_attitude_against_pinocchio_dynamics(spatial, moving):
    scen, st, slew = spatial
    loads = _spatial_loads()
    motion = slew if moving else _held
    end = 9.0
    t = _grid(list(slew.breakpoints) + [0.5, 1.0, 3.0, 5.0, 6.0], end, 0.02)
    q, v, a = motion(t)
    bm = free_base_motion(st, t, q, v, a, loads, motion)
    ref = _reference(st, loads, motion, end, moving)
    ours = pin.XYZQUATToSE3(bm.q[-1])
    turn = attitude_change(t, bm.q)[0]
    off = np.linalg.norm(pin.log3(ours.rotation.T @ ref.rotation))
    moved = np.linalg.norm(ref.translation)
    drift = np.linalg.norm(ours.translation - ref.translation)
    print(f"turn {math.degrees(turn):.4f} deg, attitude off by {off / turn:.2g} of it; "
          f"moved {moved:.4g} m, off by {drift / moved:.2g} of it")
    # Fourth-order steps of 0.02 s against scipy at 1e-12: achieved 2.5e-10 / 6.2e-10 of
    # the turn (held, moving), the position 5.4e-10 / 5.7e-10 of its travel; deterministic,
    # so bound 3e-9, 5x above.
    assert turn > math.radians(20.0)
    assert off <= 3e-9 * turn
    assert drift <= 3e-9 * moved


def _inertia_about_the_centre_of_mass() -> float:
    """The tree's moment of inertia about z through its centre of mass, joint at 0 (kg m^2):
    the hub's, the beam's as a slender rod (m L^2 / 12: an Euler-Bernoulli beam carries no
    rotary inertia of its sections), and the reduced mass at the centres' distance a + L / 2
    (Goldstein, Classical Mechanics, Sec. 1.2)."""
    mu = M_HUB * M_BEAM / (M_HUB + M_BEAM)
    return I_HUB + M_BEAM * L_BEAM**2 / 12 + mu * (A_JOINT + L_BEAM / 2) ** 2


def test_pure_moment_on_a_still_bus_is_the_closed_form(planar):
    scen, st, _ = planar
    M, I = 20.0, _inertia_about_the_centre_of_mass()
    loads = [(LoadSpec("m", "bus", "moment", (0.0, 0.0, 1.0), "base"), Step(M, 0.5))]
    t = _grid([0.5], 3.0, 0.01)
    bm = free_base_motion(st, t, *_held(t), loads, _held)
    yaw = 2 * np.arctan2(bm.q[:, 5], bm.q[:, 6])
    exact = M * np.clip(t - 0.5, 0.0, None) ** 2 / (2 * I)
    print(f"turn at 3 s {math.degrees(yaw[-1]):.6f} deg, closed form "
          f"{math.degrees(exact[-1]):.6f} deg, I = {I:.6g} kg m^2")
    # The momentum grows linearly and the twist keeps one screw axis (about the centre of
    # mass), which the Runge-Kutta and Magnus steps integrate exactly: round-off, achieved
    # 3.6e-15 of the turn, bound 1e-12.
    assert np.abs(yaw - exact).max() <= 1e-12 * exact[-1]
    # It turns about the centre of mass, which stays where it was.
    c = (M_BEAM * (A_JOINT + L_BEAM / 2)) / (M_HUB + M_BEAM)
    pose = pin.XYZQUATToSE3(bm.q[-1])
    assert np.abs(pose.act(np.array([c, 0.0, 0.0])) - [c, 0.0, 0.0]).max() < 1e-12


BANG_BANG = """
[loads.spin_up]
point = "bus"
type = "moment"
direction = [0.0, 0.0, 1.0]
profile = { type = "impulse", impulse = 40.0, duration = 2.0, start = 0.0 }

[loads.spin_down]
point = "bus"
type = "moment"
direction = [0.0, 0.0, 1.0]
profile = { type = "impulse", impulse = -40.0, duration = 2.0, start = 2.0 }
"""
HELD = """
[slew]
duration = 6.0
loads = ["spin_up", "spin_down"]

[[slew.joints.shoulder]]
type = "hold"
duration = 6.0
"""


def test_bang_bang_moment_turns_the_bus_and_the_summary_says_so(tmp_path, capsys):
    # The repro: +20 N m for 2 s, then -20 N m for 2 s, on the bus of a free base whose
    # joint holds. It used to run without a word and leave /monitor/base_pose the identity.
    # Rest to rest, the rigid tree turns by M (T / 2)^2 / I about its centre of mass; the
    # flexible beam is left vibrating (the mean-axis field, not the base, carries it).
    from maneuver.cli import main as maneuver_main
    from maneuver.run import run_slew
    from modal_db.build import build_database

    p = _scenario(tmp_path, extra=BANG_BANG, slew=HELD)
    db = tmp_path / "hub.db.h5"
    build_database(p, db, workers=1, progress=False)
    r = run_slew(load_scenario(p), "system-modes", str(db), log=None, fps=0)
    end, axis, peak, when = attitude_change(r.t, r.monitor["base_pose"])
    exact = 20.0 * 2.0**2 / _inertia_about_the_centre_of_mass()
    # As in the closed-form test (one screw axis, a piecewise-linear momentum): round-off,
    # achieved 6.3e-15 of the turn, bound 1e-12.
    assert abs(end - exact) <= 1e-12 * exact
    assert np.allclose(axis, [0.0, 0.0, 1.0])
    assert abs(peak - end) <= 1e-12 * exact  # it stops there (rest to rest)
    assert maneuver_main(["run", str(p), "--db", str(db), "-o", str(tmp_path / "r.h5"),
                          "--fps", "0"]) in (0, None)
    out = capsys.readouterr().out
    with capsys.disabled():
        print(f"\nbus turn {math.degrees(end):.6f} deg, closed form {math.degrees(exact):.6f} "
              f"deg, off {abs(end - exact) / exact:.2g}; the summary: "
              + next(ln for ln in out.splitlines() if "base:" in ln).strip())
    assert f"base: turned {math.degrees(end):.4g} deg about [0, 0, 1]" in out, out


@pytest.mark.parametrize("loads", [["spin_up"], ["spin_up", "spin_down"]])
def test_sweep_refuses_loads_on_a_free_base(tmp_path, capsys, loads):
    # A sweep stretches the base's zero-momentum motion with the joints'; a load's impulse
    # is not stretched: one line naming the file and field, exit 2, nothing written.
    from maneuver.cli import main as maneuver_main

    slew = SLEW.replace("duration = 12.0", f"duration = 12.0\nloads = {loads!r}".replace(
        "'", '"')) + "\n[sweep]\ndurations = [6.0, 8.0]\nprofiles = [\"cycloidal\"]\n"
    p = _scenario(tmp_path, extra=BANG_BANG, slew=slew)
    out = tmp_path / "sw"
    assert maneuver_main(["sweep", str(p), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{p}: slew.loads: expected no loads on a free base" in err[0], err
    assert not out.exists() and not (tmp_path / "hub.db.h5").exists()


def test_inertial_wrenches_balance_the_loads_at_every_sample(spatial):
    # Newton-Euler for the whole tree, by the joint reactions' own sums (the bodies' rigid
    # inertial wrenches from their FE mass and the loads' wrenches, maneuver.joint_reactions):
    # at every sample, their sums about the base origin are equal: the base's acceleration
    # a_b, which the other checks see only integrated.
    from maneuver.joint_reactions import load_wrenches, rigid_wrenches

    scen, st, slew = spatial
    loads = _spatial_loads()
    t = _grid(list(slew.breakpoints) + [0.5, 1.0, 3.0, 5.0, 6.0], 9.0, 0.05)
    q, v, a = slew(t)
    bm = free_base_motion(st, t, q, v, a, loads, slew)
    W, frames = rigid_wrenches(st, q, v, a, (bm.q, bm.v, bm.a))
    L = load_wrenches(st, frames, t, loads)

    def about_base(X):
        return np.concatenate([X[..., :3].sum(1),
                               (X[..., 3:] + np.cross(frames.origin, X[..., :3])).sum(1)], 1)

    off = np.abs(about_base(W) - about_base(L)).max() / np.abs(about_base(L)).max()
    print(f"inertial against load wrenches: {off:.2g} of the loads'")
    # Algebraic at each sample (no integration): round-off, achieved 1.3e-15, bound 1e-12.
    assert off <= 1e-12
