"""Torque-driven joints (maneuver.control, maneuver.driven): the energy balance, the rigid
limit against Pinocchio's own dynamics, the command's outputs and its bad-input families.

The small arm of tests/data/arm_torque.toml (two flexible links, 2 modes, a 13-point elbow
grid) keeps every integration to seconds."""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np
import pinocchio as pin
import pytest
from helpers import arm_bang_bang, arm_pd
from scipy.integrate import solve_ivp

from maneuver.cli import main as maneuver
from maneuver.control import Control, JointLaw, bang_bang
from maneuver.driven import integrate_driven
from maneuver.driven_step import integrate_stepped
from maneuver.scenario import load_scenario
from maneuver.slew import slew_for
from modal_db.build import build_database
from modal_db.database import open_database
from modal_db.kinematics import pin_configuration
from modal_db.structure import build_structure

ARM = Path(__file__).parent / "data" / "arm_torque.toml"

GRID = """
[database]
modes = {modes}
guard = 0
[database.joints.elbow]
from_deg = -30.0
to_deg = 150.0
step_deg = 15.0
"""

#: Open loop: a smoothed bang-bang on each joint, (magnitude N m, duration, smoothing,
#: start s); ``model`` left to fill.
OPEN_LOOP = arm_bang_bang((40.0, 0.25, 0.02, 0.01), (-4.0, 0.2, 0.02, 0.03),
                          head='model = "{model}"\n')

#: The PD slew: shoulder 20 deg, elbow 30 deg in 0.25 s (tests/helpers.py's arm_pd).
PD = arm_pd(20.0, 30.0)


def _scenario(folder: Path, tail: str, modes: int = 2, stiffness: float = 1.0) -> Path:
    text = ARM.read_text().replace("youngs_modulus = 70.0e9",
                                   f"youngs_modulus = {70.0e9 * stiffness:.6g}")
    path = folder / "arm.toml"
    path.write_text(text + GRID.format(modes=modes) + tail)
    build_database(path, folder / "arm.db.h5", workers=None, progress=False)
    return path


def _driven(path: Path, **kw):
    scen = load_scenario(path)
    st = build_structure(scen)
    slew = slew_for(scen, st)
    ctl = scen.control
    db = open_database(path.with_suffix(".db.h5"), scen)
    from maneuver.control import breakpoints
    t = np.linspace(0.0, slew.duration, 61)
    return integrate_driven(db, st, slew, ctl, t, complete=slew.model == "complete",
                            extra_breaks=breakpoints(ctl), **kw), scen, st, slew, ctl


@pytest.mark.parametrize("model", ["complete", "quasistatic"])
def test_open_loop_work_equals_the_energy_change(tmp_path, model):
    # A conservation law: undamped, no loads, every joint driven by an open-loop torque, so
    # the torques' work must equal the change in kinetic plus elastic energy of the model.
    # Bound 1e-9 of the work: the integrator's relative tolerance (1e-9) sets it; measured
    # 1e-13 to 1e-12.
    r = _driven(_scenario(tmp_path, OPEN_LOOP.format(model=model)))[0]
    W = r.work
    assert np.abs(W).max() > 1.0  # the torques did work (J)
    assert np.abs(r.eta).max() > 1e-4  # and the modes took part
    balance = np.abs(r.energy - r.energy[0] - W).max() / np.abs(W).max()
    print(f"energy balance: {balance:.2g} of the work")
    assert balance < 1e-9, balance


def _pinocchio_run(st, ctl, slew, t):
    """The same PD law on the rigid tree alone: q'' = M^-1 (tau - h), M with the rotor
    inertias (Pinocchio's CRBA and RNEA), integrated by scipy's DOP853 at 1e-11."""
    model, data, vi = st.tree.model, st.tree.model.createData(), st.tree.v_index
    kp = np.array([w.kp for w in ctl.laws])
    kd = np.array([w.kd for w in ctl.laws])
    rotor = np.diag([w.rotor_inertia for w in ctl.laws])

    def rigid(q, v, a):
        qp = pin_configuration(st.tree, q)
        vp, ap = np.zeros(model.nv), np.zeros(model.nv)
        vp[vi], ap[vi] = v, a
        return qp, vp, ap

    def f(tt, y):
        q, v = y[:2], y[2:]
        qr, vr, ar = (x[0] for x in slew(np.array([tt])))
        tau = kp * (qr - q) + kd * (vr - v) + pin.rnea(model, data, *rigid(qr, vr, ar))[vi] \
            + rotor @ ar
        qp, vp, _ = rigid(q, v, np.zeros(2))
        M = pin.crba(model, data, qp)
        M = (np.triu(M) + np.triu(M, 1).T)[np.ix_(vi, vi)] + rotor
        h = pin.nonLinearEffects(model, data, qp, vp)[vi]
        return np.concatenate([v, np.linalg.solve(M, tau - h)])

    sol = solve_ivp(f, (t[0], t[-1]), np.zeros(4), method="DOP853", t_eval=t, rtol=1e-11,
                    atol=1e-13)
    return sol.y[:2].T


#: The rigid-limit slew: shorter than PD's (each stiffer arm's modes set the step).
SHORT_PD = PD.replace("duration = 0.3", "duration = 0.15").replace(
    "duration = 0.25", "duration = 0.12").replace("to_deg = 20.0", "to_deg = 10.0").replace(
    "to_deg = 30.0", "to_deg = 15.0")


@pytest.mark.slow
def test_a_stiffer_arm_converges_on_the_rigid_dynamics(tmp_path):
    # The rigid limit: the same PD slew on the arm made 30x and 300x stiffer against an
    # integration of Pinocchio's rigid dynamics under the same law. The elastic part of the
    # joint motion scales as (omega_c / omega_1)^2 (the modes' quasi-static lag behind the
    # accelerations, omega_c the loop's ~14 rad/s): 10x stiffer must bring the difference
    # down 10x (measured 10.0 at 100x and 1,000x; 1e-6 of the slew is then reached at
    # ~100,000x, too stiff to integrate in a test). One mode: the test is about the limit,
    # not the modes; rtol 1e-10: the integration's error stays far below the extrapolation's.
    #
    # The limit itself: the difference being c / k + O(1 / k^2) in the stiffness factor k,
    # Richardson's extrapolation of the two runs to k = infinity, (k2 q2 - k1 q1) / (k2 - k1),
    # must land on Pinocchio's rigid run far closer than either: measured 8.2e-6 of the slew
    # at 30x / 300x (rtol 1e-10; 1.6e-6 at 100x / 1,000x, a run of 20 s: the 1e-6
    # is not reached in a test's time), bound 1.5e-5.
    errors, runs = [], []
    for stiffness in (30.0, 300.0):
        folder = tmp_path / f"k{stiffness:g}"
        folder.mkdir()
        path = _scenario(folder, SHORT_PD, modes=1, stiffness=stiffness)
        r, scen, st, slew, ctl = _driven(path, rtol=1e-10)
        ref = _pinocchio_run(st, ctl, slew, r.t)
        errors.append(np.abs(r.q - ref).max() / math.radians(15.0))
        runs.append(r.q)
    ratio = errors[0] / errors[1]
    limit = np.abs((300.0 * runs[1] - 30.0 * runs[0]) / 270.0 - ref).max() / math.radians(15.0)
    print(f"rigid limit: {errors[0]:.3g} and {errors[1]:.3g} of the slew, ratio {ratio:.3g}, "
          f"extrapolated {limit:.2g}")
    assert 8.5 < ratio < 11.5, errors
    assert errors[1] < 1e-3, errors
    assert limit < 1.5e-5, limit


@pytest.fixture(scope="module")
def pd_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pd")
    tail = PD.replace("feedforward = true\nrotor_inertia = 0.5\n[control.joints.elbow]",
                      "feedforward = true\nrotor_inertia = 0.5\nsample_period = 0.01\n"
                      "limit = 30.0\n[control.joints.elbow]")
    path = _scenario(folder, tail)
    return folder, path


def test_the_command_writes_the_control_outputs(pd_run, capsys):
    folder, path = pd_run
    out = folder / "r.h5"
    assert maneuver(["run", str(path), "-o", str(out), "--fps", "0", "--csv",
                     str(folder / "csv"), "--plot", str(folder / "plots")]) == 0
    printed = capsys.readouterr().out
    assert "shoulder: torque-driven, peak torque" in printed
    assert (folder / "plots" / "control.png").stat().st_size > 10_000
    assert "limited" in printed  # the 30 N m limit clips the sampled shoulder law
    with h5py.File(out) as f:
        t = f["t"][()]
        c = f["control/shoulder"]
        cmd, app = c["commanded_torque"][()], c["applied_torque"][()]
        ref, err = c["reference"][()], c["tracking_error"][()]
        q = f["q"][()]
    # The sampled law holds its torque between its samples (every 10 ms) and is clipped.
    assert np.all(np.abs(app) <= 30.0 + 1e-12) and np.abs(cmd).max() > 30.0
    on = np.isclose(t / 0.01, np.round(t / 0.01), atol=1e-6)
    held = [app[(t >= a - 1e-12) & (t < a + 0.01 - 1e-9)] for a in t[on][:-1]]
    assert all(np.ptp(h) == 0.0 for h in held if len(h))
    assert np.allclose(err, ref - q[:, 0], atol=0.0, rtol=0.0)
    # control.csv carries the same series (deg where the results have rad), to its 9 digits;
    # the energy balance's columns too.
    rows = np.genfromtxt(folder / "csv" / "control.csv", delimiter=",", names=True)
    assert np.allclose(rows["t_s"], t, rtol=1e-8, atol=0)
    assert np.allclose(rows["shoulder_applied_Nm"], app, rtol=1e-8, atol=1e-12)
    assert np.allclose(rows["shoulder_tracking_error_deg"], np.degrees(err), rtol=1e-8,
                       atol=1e-12)
    assert "work_J" in rows.dtype.names and "energy_J" in rows.dtype.names
    # Each dataset of the file carries a units attribute, the ones docs/results-format.md
    # lists with a unit that one.
    with h5py.File(out) as f:
        seen = {}
        f.visititems(lambda n, o: seen.__setitem__(n, o.attrs.get("units"))
                     if isinstance(o, h5py.Dataset) else None)
    assert seen and all(u is not None for u in seen.values()), seen
    for name, unit in (("t", "s"), ("q", "rad"), ("qd", "rad/s"), ("joint_torque", "N.m"),
                       ("control/shoulder/applied_torque", "N.m"),
                       ("control/shoulder/tracking_error", "rad"), ("control/work", "J"),
                       ("outputs/tip/elastic_displacement", "m")):
        assert seen[name] == unit, (name, seen[name])


def _line(capsys) -> list[str]:
    return [x for x in capsys.readouterr().err.splitlines() if x.strip()]


BAD = [
    ('law = "pd"\nkp = 2000.0', 'law = "fast"\nkp = 2000.0', "control.joints.shoulder.law"),
    ("kp = 2000.0", "kp = -1.0", "control.joints.shoulder.kp"),
    ("kp = 2000.0", "kp = nan", "control.joints.shoulder.kp"),
    ("kd = 200.0", "kd = -3.0", "control.joints.shoulder.kd"),
    ("kp = 2000.0", "kp = 2000.0\nsample_period = 0.0", "control.joints.shoulder.sample_period"),
    ("kp = 2000.0", "kp = 2000.0\nsample_period = -0.01",
     "control.joints.shoulder.sample_period"),
    ("kp = 2000.0", "kp = 2000.0\nlimit = 0.0", "control.joints.shoulder.limit"),
    ("kp = 2000.0", "kp = 2000.0\nlimit = -5.0", "control.joints.shoulder.limit"),
    ("kp = 2000.0", "kp = 2000.0\nrate_limit = 100.0", "control.joints.shoulder.rate_limit"),
    ("kp = 2000.0", "kp = 2000.0\nsample_period = 0.01\nrate_limit = 0.0",
     "control.joints.shoulder.rate_limit"),
    ("kp = 2000.0", "kp = 2000.0\nsample_period = 0.01\nrate_limit = -3.0",
     "control.joints.shoulder.rate_limit"),
    ("rotor_inertia = 0.5", "rotor_inertia = -1.0", "control.joints.shoulder.rotor_inertia"),
    ("kp = 2000.0", "kp = 2000.0\nki = 3.0", "control.joints.shoulder"),  # ki needs pid
    ("kp = 2000.0", "kp = 2000.0\ntorque = 3.0", "control.joints.shoulder"),
    ('law = "pd"\nkp = 2000.0\nkd = 200.0\nfeedforward = true\nrotor_inertia = 0.5\n',
     'law = "torque"\ntorque = {type = "step", magnitude = 1.0}\n',
     "slew.joints.shoulder"),  # an open-loop joint with a script too
    ("[control.joints.elbow]", "[control.joints.wrist]", "control.joints.wrist"),
    ("[control.joints.elbow]", "[control.joints.nothere]", "control.joints.nothere"),
    ("[control.joints.shoulder]\nlaw", "[control.other]\nx = 1\n[control.joints.shoulder]\nlaw",
     "control"),
    ('law = "pd"\nkp = 2000.0', "kp = 2000.0", "control.joints.shoulder.law"),
    ("[control.joints.shoulder]\nlaw", '[control]\nintegrator = "rk4"\n[control.joints.shoulder]'
     "\nlaw", "control.integrator"),
]


@pytest.mark.parametrize("old,new,field", BAD, ids=[b[2] + ":" + b[1][:14] for b in BAD])
def test_bad_control_is_one_line(tmp_path, capsys, old, new, field):
    # Refused before any database is built: one line naming the file and the field, exit 2,
    # nothing written.
    text = ARM.read_text() + GRID.format(modes=2) + PD
    assert old in text, old
    path = tmp_path / "s.toml"
    path.write_text(text.replace(old, new, 1))
    before = sorted(p.name for p in tmp_path.iterdir())
    assert maneuver(["run", str(path), "-o", str(tmp_path / "r.h5"), "--fps", "0"]) == 2
    lines = _line(capsys)
    assert len(lines) == 1 and str(path.name) in lines[0] and field in lines[0], lines
    assert sorted(p.name for p in tmp_path.iterdir()) == before


# Exudyn and the full-order references take torque-driven joints
# (tests/test_driven_exudyn.py, tests/test_fullorder_driven.py); the full-order references
# refuse a law that measures a point (they read no point's angle), nothing written.
@pytest.mark.parametrize("method", ["direct", "floating-frame"])
def test_other_methods_refuse_torque_driven_joints(tmp_path, capsys, method):
    path = tmp_path / "s.toml"
    path.write_text(ARM.read_text() + GRID.format(modes=2)
                    + PD.replace("kp = 800.0", 'kp = 800.0\nmeasure = "point:tip"'))
    assert maneuver(["run", str(path), "-o", str(tmp_path / "r.h5"), "--method",
                     method]) == 2
    lines = _line(capsys)
    assert len(lines) == 1 and "control.joints.elbow.measure" in lines[0] \
        and "system-modes" in lines[0], lines
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_bang_bang_keeps_its_impulse():
    # Odd about the middle: no net impulse; each half's is magnitude (T / 2 - s / 4) (the
    # ramps centred on the switches). Integrated exactly: the table is piecewise linear.
    p = bang_bang(20.0, 2.0, start=0.1, smoothing=0.2)
    t = np.union1d(p.t, [1.1])  # the switch at mid-slew, where the torque crosses zero
    v = np.interp(t, p.t, p.values)
    half = t <= 1.1 + 1e-12
    first = np.trapezoid(v[half], t[half])
    assert abs(first - 20.0 * (1.0 - 0.05)) < 1e-12 and abs(np.trapezoid(v, t)) < 1e-12


def test_a_python_law_drives_the_joints(tmp_path):
    # The API's callable law, here the PD of the scenario written by hand: the same motion.
    path = _scenario(tmp_path, SHORT_PD)
    scen = load_scenario(path)
    st = build_structure(scen)
    slew = slew_for(scen, st)
    ctl = scen.control
    t = np.linspace(0.0, slew.duration, 31)
    kp = np.array([w.kp for w in ctl.laws])
    kd = np.array([w.kd for w in ctl.laws])
    plain = Control(ctl.joints, tuple(JointLaw(w.joint, "pd", w.kp, w.kd, rotor_inertia=0.5)
                                      for w in ctl.laws))
    ff = Control(ctl.joints, plain.laws,
                 law=lambda t, s: kp * (s.q_ref - s.q) + kd * (s.v_ref - s.v))
    db = open_database(path.with_suffix(".db.h5"), scen)
    a = integrate_driven(db, st, slew, plain, t)
    b = integrate_driven(db, st, slew, ff, t)
    assert np.abs(a.q - b.q).max() < 1e-12


def test_the_torque_plant_has_the_integrators_closed_loop_poles(tmp_path):
    # Linearisation: at rest at elbow = 30 deg, the exported torque-input plant closed by a
    # PD law in python-control has the poles of the torque-driven integrator's equations
    # under the same law, linearised by finite differences of its right-hand side (the
    # states q, q', eta, eta'). Bound 1e-8 relative: the forward differences (a step of
    # 1e-7 of each state's scale) carry the equations' curvature about rest times the step;
    # measured 3.8e-10.
    control = pytest.importorskip("control")
    from maneuver.driven import System, _jacobian, evaluate, law_outputs, sensors
    from modal_db.statespace import torque_plant_at

    hold = PD.split("[[slew.joints.shoulder]]")[0] + PD[PD.index("[control.joints.shoulder]"):]
    text = (ARM.read_text() + GRID.format(modes=2) + hold).replace(
        "feedforward = true", "feedforward = false")
    assert text.count("angle_deg = 0.0\n\n[joints.wrist]") + text.count(
        "angle_deg = 0.0\n[joints.wrist]") == 1
    text = text.replace("angle_deg = 0.0\n[joints.wrist]", "angle_deg = 30.0\n[joints.wrist]")
    text = text.replace("angle_deg = 0.0\n\n[joints.wrist]",
                        "angle_deg = 30.0\n\n[joints.wrist]")
    path = tmp_path / "arm.toml"
    path.write_text(text)
    build_database(path, tmp_path / "arm.db.h5", workers=None, progress=False)
    scen = load_scenario(path)
    st = build_structure(scen)
    slew = slew_for(scen, st)
    ctl = scen.control
    db = open_database(path.with_suffix(".db.h5"), scen)
    q0 = slew(np.array([0.0]))[0][0]
    rotor = np.array([w.rotor_inertia for w in ctl.laws])
    model = torque_plant_at(db, st, q0, 0.0, rotor=rotor)
    sys = control.ss(model.A, model.B[:, :2], model.C[:4], model.D[:4, :2])
    K = np.hstack([np.diag([w.kp for w in ctl.laws]), np.diag([w.kd for w in ctl.laws])])
    poles = np.sort_complex(control.feedback(sys, K, sign=-1).poles())

    s = System(db, st, slew, ctl, (), 0.0, True, True, None)
    nd, k = s.nd, s.k
    y0 = np.concatenate([q0, np.zeros(nd + 2 * k + nd + 1)])

    def rhs(t, y):
        tau = law_outputs(s, t, y)[1]
        aD, eta_dd = evaluate(s, t, y, tau)[:2]
        sen = sensors(s, t, y)
        return np.concatenate([y[nd:2 * nd], aD, y[2 * nd + k:2 * nd + 2 * k], eta_dd,
                               sen.q_ref - sen.q, [0.0]])

    n = 2 * (nd + k)
    J = _jacobian(rhs, 0.0, y0, n, nd)[:n, :n]
    ours = np.sort_complex(np.linalg.eigvals(J))
    err = np.abs(ours - poles).max() / np.abs(poles).max()
    print(f"closed-loop poles: {err:.2g} of the largest")
    assert err < 1e-8, (ours, poles)


def test_the_stepped_integrator_converges_at_second_order(tmp_path):
    # method = "stepped" (maneuver.driven_step) against DOP853 at 1e-9 on the same PD slew:
    # the joints' rule is second order in the step, so halving the step must divide the
    # difference by ~4 (measured 4.09), and at 1.25 ms on this 0.12 s move it is 1.6e-4 of
    # the motion (bound 2.5e-4).
    path = _scenario(tmp_path, SHORT_PD)
    ref, scen, st, slew, ctl = _driven(path)
    db = open_database(path.with_suffix(".db.h5"), scen)
    errors = []
    for n in (61, 121):
        r = integrate_stepped(db, st, slew, ctl, np.linspace(0.0, slew.duration, n))
        q = np.array([np.interp(ref.t, r.t, r.q[:, j]) for j in range(2)]).T
        errors.append(np.abs(q - ref.q).max() / math.radians(15.0))
    ratio = errors[0] / errors[1]
    print(f"stepped: {errors[0]:.2g} and {errors[1]:.2g} of the slew, ratio {ratio:.3g}")
    assert 3.5 < ratio < 4.7 and errors[1] < 2.5e-4, errors


def test_the_stepped_integrator_refuses_a_joint_that_keeps_no_inertia(tmp_path, capsys):
    # Without rotors the arm's joints keep 0.2 % of their inertia once the modes carry
    # theirs: the stepped rule would diverge (measured at 2.5 ms); one line, exit 2.
    tail = PD.replace("rotor_inertia = 0.5\n", "").replace(
        "[control.joints.shoulder]", '[control]\nintegrator = "stepped"\n'
        "[control.joints.shoulder]", 1)
    path = _scenario(tmp_path, tail)
    assert maneuver(["run", str(path), "-o", str(tmp_path / "r.h5"), "--fps", "0"]) == 2
    errors = [x for x in _line(capsys) if x.startswith("maneuver:")]  # beside the progress
    assert len(errors) == 1 and "control.integrator" in errors[0] and "rotor_inertia" in errors[0]
    assert not (tmp_path / "r.h5").exists()


def _pd_system(pd_run, zeta: float = 0.0):
    """The driven equations' set-up (maneuver.driven.System) of the PD slew's scenario and
    its database, complete model, cubic interpolation."""
    from maneuver.driven import System

    _, path = pd_run
    scen = load_scenario(path)
    st = build_structure(scen)
    db = open_database(path.with_suffix(".db.h5"), scen)
    return System(db, st, slew_for(scen, st), scen.control, (), zeta, True, True, None), db


def test_the_data_at_q_are_the_databases_interpolation(pd_run):
    # The equations take the data from their cubic in each grid cell, fitted once per run
    # (maneuver.driven.System.cells): against the database's own interpolation
    # (modal_db.database.interpolate_many, cubic) at angles across the elbow's grid, and
    # their derivatives along it against central differences of that interpolation inside
    # a cell (at a node the blend is only C1: a difference across it is first order there).
    # Bounds: 1e-13 of each field's largest value (round-off of the fit's 4 x 4 inverse,
    # condition ~100; measured 2.1e-15), and 1e-8 for the derivatives (the differences'
    # round-off, 1e-16 / 1e-6 rad, times the data's scale; measured 1.2e-10).
    from maneuver.driven import SLOPE_FIELDS
    from modal_db.database import interpolate_many

    s, db = _pd_system(pd_run)
    elbow = db.joint_index[0]
    h = 1e-6
    nodes = (-30.0, 0.0, 90.0, 150.0)
    for deg in nodes + (-12.3, 7.7, 44.9, 101.2, 137.0):
        q = np.zeros(s.nq)
        q[elbow] = math.radians(deg)
        here, slopes = s.data(0.0, q)
        Q = np.array([q, q, q])
        Q[1, elbow] = min(q[elbow] + h, math.radians(150.0))
        Q[2, elbow] = max(q[elbow] - h, math.radians(-30.0))
        ref = interpolate_many(db, Q, cubic=True)
        (c, dd), = slopes
        assert c == elbow
        for f in (f for f in here if here[f].size):
            scale = np.abs(ref[f][0]).max()
            assert np.abs(here[f][0] - ref[f][0]).max() <= 1e-13 * scale, (deg, f)
            if f in SLOPE_FIELDS and deg not in nodes:
                up, dn = ref[f][1], ref[f][2]
                if f == "omega":
                    up, dn = up ** 2, dn ** 2
                fd = (up - dn) / (Q[1, elbow] - Q[2, elbow])
                assert np.abs(dd[f][0] - fd).max() <= 1e-8 * max(np.abs(fd).max(), scale), \
                    (deg, f)


def test_the_coefficients_at_one_instant_are_the_system_modes_ones(pd_run):
    # The torque-driven equations take p, D and K at one instant as matrix products of the
    # fields (maneuver.driven.terms); the system-modes integrator's batch functions
    # (maneuver.system_modes.modal_forcing, coupling_matrices) are the reference, at seeded
    # states across the elbow's grid with the driven accelerations zero. Bound: 1e-14 of
    # each matrix's largest entry (the two sum in different orders: round-off, a few ulps
    # of sums of up to a dozen terms; measured 2.2e-16).
    from maneuver.driven import terms
    from maneuver.system_modes import coupling_matrices, modal_forcing

    s, db = _pd_system(pd_run, zeta=0.02)
    rng = np.random.default_rng(11)
    for _ in range(6):
        y = np.zeros(3 * s.nd + 2 * s.k + 1)
        y[:s.nd] = rng.uniform(-0.5, 1.5, s.nd)  # inside the grid, -30 .. 150 deg
        y[s.nd:2 * s.nd + 2 * s.k] = rng.normal(0.0, 1.0, s.nd + 2 * s.k)
        t = float(rng.uniform(0.0, 0.3))
        c = terms(s, t, y)
        d = s.data(t, c.q)[0]
        loads = np.zeros((1, len(db.load_names)))
        p = modal_forcing(d, loads, c.v[None], c.a[None])[0]
        D, K = (x[0] for x in coupling_matrices(d, s.zeta_v, c.v[None], c.a[None], loads,
                                                s.grid_rates))
        for ours, ref in ((c.p, p), (c.D, D), (c.K, K)):
            assert np.abs(ours - ref).max() <= 1e-14 * np.abs(ref).max()


GRID_2D = """
[database]
modes = 2
guard = 0
[database.joints.shoulder]
from_deg = 0.0
to_deg = 30.0
step_deg = 15.0
[database.joints.elbow]
from_deg = 0.0
to_deg = 45.0
step_deg = 15.0
"""


def test_the_data_on_a_two_axis_grid_are_the_databases_interpolation(tmp_path):
    # As above on a shoulder x elbow grid (3 x 4 points: the cells' tensor-product cubics
    # and a derivative along each axis), at seeded angles inside the cells. Bounds as
    # above; measured 5.3e-15 and 2.4e-10.
    from maneuver.driven import SLOPE_FIELDS, System
    from modal_db.database import interpolate_many

    path = tmp_path / "arm.toml"
    path.write_text(ARM.read_text() + GRID_2D + SHORT_PD)
    build_database(path, tmp_path / "arm.db.h5", workers=None, progress=False)
    scen = load_scenario(path)
    st = build_structure(scen)
    db = open_database(path.with_suffix(".db.h5"), scen)
    s = System(db, st, slew_for(scen, st), scen.control, (), 0.0, True, True, None)
    assert len(s.grid) == 2
    axis_of = {c: db.axes[d] for d, c in s.grid_rates}
    rng = np.random.default_rng(7)
    h = 1e-6
    worst = [0.0, 0.0]
    for _ in range(12):
        q = np.zeros(s.nq)
        for c, lo, hi in s.grid:
            q[c] = rng.uniform(lo, hi)
        here, slopes = s.data(0.0, q)
        ref = interpolate_many(db, q[None], cubic=True)
        for f in (f for f in here if here[f].size):
            err = np.abs(here[f][0] - ref[f][0]).max() / np.abs(ref[f][0]).max()
            worst[0] = max(worst[0], err)
        assert [c for c, _ in slopes] == [c for c, _, _ in s.grid]
        for c, dd in slopes:
            if np.min(np.abs(q[c] - axis_of[c])) < 10 * h:
                continue  # a node: the blend is only C1 there
            up, dn = q.copy(), q.copy()
            up[c] += h
            dn[c] -= h
            diff = interpolate_many(db, np.array([up, dn]), cubic=True)
            for f in SLOPE_FIELDS:
                if f not in dd or not dd[f].size:
                    continue
                a, b = diff[f][0], diff[f][1]
                if f == "omega":
                    a, b = a ** 2, b ** 2
                fd = (a - b) / (2 * h)
                value = ref[f][0] ** 2 if f == "omega" else ref[f][0]
                scale = max(np.abs(fd).max(), np.abs(value).max())
                worst[1] = max(worst[1], np.abs(dd[f][0] - fd).max() / scale)
    print(f"two-axis grid: values {worst[0]:.2g}, derivatives {worst[1]:.2g}")
    assert worst[0] <= 1e-13 and worst[1] <= 1e-8, worst


def test_a_rate_limit_bounds_each_samples_change(tmp_path):
    # rate_limit: the applied torque moves from one sample to the next by at most
    # rate_limit x sample_period (here 8,000 N m/s x 5 ms = 40 N m), starting from none,
    # while the law asks for faster changes; between samples it is held (the ZOH).
    tail = PD.replace("rotor_inertia = 0.5\n[control.joints.elbow]",
                      "rotor_inertia = 0.5\nsample_period = 0.005\nrate_limit = 8000.0\n"
                      "[control.joints.elbow]")
    r = _driven(_scenario(tmp_path, tail))[0]
    on = np.isclose(r.t, np.round(r.t / 0.005) * 0.005, rtol=0, atol=1e-9)
    steps = np.diff(np.concatenate([[0.0], r.applied[on, 0]]))
    assert np.abs(steps).max() <= 40.0 + 1e-9
    assert np.isclose(np.abs(steps).max(), 40.0)  # reached: the limit acts
    assert np.abs(np.diff(r.commanded[on, 0])).max() > 60.0


def test_boundaries_within_round_off_of_a_sample_are_that_sample():
    # A sampled law's instants n x 0.05 s against linspace's samples: 6 x 0.05 is
    # 0.30000000000000004, linspace's end 0.3. Merged, no step is shorter than the grid's
    # spacing allows (a 5e-17 s step once reached the integrator), and every boundary is
    # one of the merged samples.
    from maneuver.driven import merged_samples

    t = np.linspace(0.0, 0.3, 61)
    bounds = np.array([0.0] + [i * 0.05 for i in range(1, 7)] + [0.123456789])
    out, b = merged_samples(t, bounds)
    assert np.diff(out).min() > 1e-6
    assert np.all(np.isin(b, out)) and len(b) == len(bounds)
    assert len(out) == len(t) + 1  # only 0.123456789 is new
    assert out[-1] == 0.3


def test_joints_whose_inertia_the_modes_outgrow_are_one_line(tmp_path, capsys):
    # The complete model's coupling B grows with the modal deflection (A_i eta) while M_DD
    # does not: the small spatial arm without rotors keeps 0.25 % of its joints' inertia at
    # rest and none by t = 0.021 s of its PD slew (measured 7e-5, then 3.6e-5), where every
    # integrator stops (Radau, BDF, DOP853 alike). One line naming the cause and the two
    # ways out, exit 2, nothing written; the quasistatic model (B without eta) runs it with
    # the work equal to the energy change to 1.5e-14.
    from test_driven_exudyn_3d import ARM3D, GRID3D, PD3D

    path = tmp_path / "arm3d.toml"
    path.write_text(ARM3D.read_text() + GRID3D + PD3D.replace("rotor_inertia = 0.5\n", ""))
    build_database(path, tmp_path / "arm3d.db.h5", workers=None, progress=False)
    assert maneuver(["run", str(path), "-o", str(tmp_path / "r.h5"), "--fps", "0"]) == 2
    lines = [x for x in _line(capsys) if x.startswith("maneuver:")]
    assert len(lines) == 1 and "M - B^T B" in lines[0] and "rotor_inertia" in lines[0], lines
    assert not (tmp_path / "r.h5").exists()
