"""The sensors beyond the joint angles (maneuver.sensing): named points' positions, velocities
and accelerations, elastic rotations and gyros, and a point's angle seen from a joint, against
finite differences along the state's own motion and along a run, the rigid arm's closed form,
and a Python law that computes the tip's angle itself; the ``measure`` field's bad inputs.

The arm of tests/data/arm_torque.toml (its elbow grid makes the point maps vary with q) and the
flexible link of tests/data/flexible_link.toml (a hub at the origin)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from test_csi import LINK, PERTURBED
from test_driven import ARM, GRID, PD, SHORT_PD, _scenario

from maneuver.cli import main as maneuver
from maneuver.control import Control
from maneuver.driven import System, evaluate, integrate_driven
from maneuver.scenario import load_scenario
from maneuver.sensing import readings, seen_from, views
from maneuver.slew import slew_for
from modal_db.build import build_database
from modal_db.database import open_database
from modal_db.structure import build_structure


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    """The arm's PD slew on 301 samples (0.5 ms) and a System that reads the tip and the
    links' gyros."""
    folder = tmp_path_factory.mktemp("sensors")
    path = _scenario(folder, SHORT_PD)
    scen = load_scenario(path)
    st = build_structure(scen)
    slew = slew_for(scen, st)
    ctl = scen.control
    db = open_database(path.with_suffix(".db.h5"), scen)
    run = integrate_driven(db, st, slew, ctl, np.linspace(0.0, slew.duration, 301))
    s = System(db, st, slew, replace(ctl, sensors=("tip", "link1", "link2")), (), 0.0, True,
               True, None)
    return s, run


def _state(s, run, i):
    """Sample i's (q, q', q'', eta, eta', eta'') (every joint driven here)."""
    y = np.concatenate([run.q[i], run.v[i], run.eta[i], run.deta[i], np.zeros(3)])
    eta_dd = evaluate(s, float(run.t[i]), y, run.applied[i])[1]
    return run.q[i], run.v[i], run.a[i], run.eta[i], run.deta[i], eta_dd


def _read(s, q, v, a, eta, deta, eta_dd=None):
    return readings(s.sensing, s.db, s.tree, q, v, a, eta, deta, eta_dd)


def test_the_rates_are_the_derivatives_along_the_motion(arm):
    # A finite-difference check of the chain rule (maneuver.sensing's module docstring):
    # the readings at the state moved by +-h along its own derivative, (q, q', eta, eta')
    # +- h (q', q'', eta', eta''), differ by 2 h times the rates. Central differences at
    # h = 1e-6 s: truncation (omega h)^2 / 6 ~ 1e-6 of the top mode's share, round-off
    # 1e-16 / 1e-6; and the maps' own second derivative is a difference at 1e-4 rad. Bound
    # 1e-6 of each rate's peak over the instants; measured 6.4e-9 (velocity), 4.8e-8
    # (acceleration), 1.8e-10 (the elastic rotation's rate).
    s, run = arm
    h = 1e-6
    worst = {}
    for i in (40, 120, 200, 280):  # during the move (to 0.12 s) and after it
        q, v, a, eta, deta, eta_dd = _state(s, run, i)
        now = _read(s, q, v, a, eta, deta, eta_dd)
        up = _read(s, q + h * v, v + h * a, a, eta + h * deta, deta + h * eta_dd)
        dn = _read(s, q - h * v, v - h * a, a, eta - h * deta, deta - h * eta_dd)
        pairs = [("velocity", lambda r: r[0]["tip"].position, now[0]["tip"].velocity),
                 ("acceleration", lambda r: r[0]["tip"].velocity, now[0]["tip"].acceleration),
                 ("elastic rotation rate", lambda r: r[0]["tip"].rotation,
                  now[0]["tip"].rate - now[1]["link2"])]
        for name, x, rate in pairs:
            fd = (x(up) - x(dn)) / (2 * h)
            scale = max(np.abs(rate).max(), 1e-300)
            worst[name] = max(worst.get(name, 0.0), np.abs(fd - rate).max() / scale)
        # The gyro on link2 is the joints' rates summed (planar), exactly.
        assert np.abs(now[1]["link2"] - [0.0, 0.0, v[0] + v[1]]).max() < 1e-12
        assert np.abs(now[1]["link1"] - [0.0, 0.0, v[0]]).max() < 1e-12
    print("chain rule:", {k: f"{x:.2g}" for k, x in worst.items()})
    assert all(x < 1e-6 for x in worst.values()), worst


def test_the_velocity_is_the_runs_central_difference(arm):
    # Along the integrated run: the tip's central difference of positions converges on
    # its velocity at second order. The difference on every sample (0.5 ms) and on every
    # second one (1 ms) must stand near 1:4 (ratio 3.7-4.3; measured 3.99), and at 0.5 ms
    # be below 2e-4 of the peak velocity (measured 8.9e-5: the links' upper mode's
    # (omega dt)^2 / 6 at 0.5 ms).
    s, run = arm
    pos, vel = [], []
    for i in range(len(run.t)):
        r = _read(s, run.q[i], run.v[i], run.a[i], run.eta[i], run.deta[i])[0]["tip"]
        pos.append(r.position)
        vel.append(r.velocity)
    pos, vel, t = np.array(pos), np.array(vel), run.t
    errors = []
    for n in (1, 2):
        fd = (pos[2 * n:] - pos[:-2 * n]) / (t[2 * n:] - t[:-2 * n])[:, None]
        errors.append(np.abs(fd - vel[n:-n]).max() / np.abs(vel).max())
    ratio = errors[1] / errors[0]
    print(f"run difference: {errors[0]:.2g} at 0.5 ms, {errors[1]:.2g} at 1 ms (x{ratio:.3g})")
    assert 3.7 < ratio < 4.3 and errors[0] < 2e-4, errors


def test_the_rigid_limit_is_the_arms_closed_form(arm):
    # Without the modes the tip of the planar arm is L1 e(q1) + L2 e(q1 + q2), L1 = 1 m,
    # L2 = 0.8 m, e(x) = (cos x, sin x), with its velocity and acceleration by hand; the
    # angle a law measuring the tip reads is the joint's own. To round-off (1e-14).
    s, _ = arm
    q, v, a = np.array([0.3, 0.7]), np.array([1.1, -0.4]), np.array([-2.0, 3.0])
    zero = np.zeros(s.k)
    pts, bodies, rigid, kin = _read(s, q, v, a, zero, zero, zero)
    r = pts["tip"]

    def e(x):
        return np.array([math.cos(x), math.sin(x), 0.0])

    def n(x):
        return np.array([-math.sin(x), math.cos(x), 0.0])
    q12, v12, a12 = q.sum(), v.sum(), a.sum()
    x = 1.0 * e(q[0]) + 0.8 * e(q12)
    dx = 1.0 * v[0] * n(q[0]) + 0.8 * v12 * n(q12)
    ddx = 1.0 * (a[0] * n(q[0]) - v[0] ** 2 * e(q[0])) + 0.8 * (a12 * n(q12) - v12 ** 2 * e(q12))
    for got, want in ((r.position, x), (r.velocity, dx), (r.acceleration, ddx),
                      (r.rate, [0.0, 0.0, v12]), (r.rotation, np.zeros(3))):
        assert np.abs(got - want).max() < 1e-12, (got, want)
    seen = replace(s.sensing, views=(("tip", "tip"), ("tip", None)))
    qm, vm = views(seen, kin, q, v, pts, s.D, rigid)
    assert np.abs(qm - q).max() < 1e-14 and np.abs(vm - v).max() < 1e-14
    # A gyro on the tip reads the absolute rate about either (parallel) axis: q1' + q2'.
    gyro = replace(s.sensing, views=((None, "gyro:tip"), (None, "gyro:tip")))
    qm, vm = views(gyro, kin, q, v, pts, s.D, rigid)
    assert np.abs(qm - q).max() == 0.0 and np.abs(vm - v12).max() < 1e-14


def test_a_small_deflection_is_seen_as_its_angle_from_the_joint():
    # The angle seen from a joint at the origin of a tip at r = (1.1, 0, 0) m displaced by
    # u = (0, 1e-4, 0) m: to first order n x r . u / |r|^2 = 1e-4 / 1.1 rad, the rate
    # likewise from u' = (0, 0.01, 0) m/s; the remainder is of order (u / r)^3 for the
    # angle (atan), bound 1e-12.
    frame = (np.zeros(3), np.array([0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3))
    r = np.array([1.1, 0.0, 0.0])
    u, du = np.array([0.0, 1e-4, 0.0]), np.array([0.0, 1e-2, 0.0])
    d, dd = seen_from(frame, (r, np.zeros(3)), (r + u, du))
    assert abs(d - 1e-4 / 1.1) < 1e-12 and abs(dd - 1e-2 / 1.1) < 1e-9


@pytest.fixture(scope="module")
def link(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sensors_link")
    path = folder / "link.toml"
    path.write_text(LINK.read_text() + PERTURBED.format(duration=0.06, kp=3.0e4, kd=100.0,
                                                         rotor=0.5))
    build_database(path, folder / "link.db.h5", workers=None, progress=False)
    scen = load_scenario(path)
    st = build_structure(scen)
    return st, slew_for(scen, st), scen.control, open_database(
        folder / "link.db.h5", scen)


def test_a_python_law_reads_the_tip_as_the_pd_measures_it(link):
    # The hub sits at the origin, so the tip's angle seen from it is atan2(y, x) of the
    # tip's position: a Python law computing that from Sensors.points must drive the link
    # exactly as the PD law with measure = "point:tip" (to the integrations' round-off:
    # bound 1e-12 of the hub's 0.05 deg and of the mode's peak). A continuous law is never
    # handed accelerations.
    st, slew, ctl, db = link
    w = ctl.laws[0]
    seen_acc = []

    def law(t, s):
        p = s.points["tip"]
        seen_acc.append(p.acceleration)
        return w.kp * (s.q_ref - math.atan2(p.position[1], p.position[0])) \
            + w.kd * (s.v_ref - s.v)
    t = np.linspace(0.0, slew.duration, 61)
    plain = replace(w, measure=None, measure_rate=None)
    mine = Control(ctl.joints, (plain,), law=law, sensors=("tip",))
    a = integrate_driven(db, st, slew, ctl, t)
    b = integrate_driven(db, st, slew, mine, t)
    assert np.abs(a.q - b.q).max() < 1e-12 * math.radians(0.05)
    assert np.abs(a.eta - b.eta).max() < 1e-12 * np.abs(a.eta).max()
    assert seen_acc and all(x is None for x in seen_acc)


def test_a_sampled_law_reads_accelerations_at_its_samples(link):
    # Held between its 5 ms samples, a sampled law is handed the points' accelerations at
    # each sample (the left limit: the torque it held until then), and only there.
    st, slew, ctl, db = link
    w = replace(ctl.laws[0], measure=None, measure_rate=None, sample_period=0.005)
    calls = []

    def law(t, s):
        calls.append((t, s.points["tip"].acceleration))
        return w.kp * (s.q_ref - s.q) + w.kd * (s.v_ref - s.v)
    integrate_driven(db, st, slew, Control(ctl.joints, (w,), law=law, sensors=("tip",)),
                     np.linspace(0.0, 0.03, 7))
    at = [t for t, acc in calls if acc is not None]
    assert at and np.allclose(np.array(at) / 0.005, np.round(np.array(at) / 0.005),
                              rtol=0, atol=1e-9)
    assert all(np.all(np.isfinite(acc)) for t, acc in calls if acc is not None)
    assert np.allclose(sorted(set(np.round(at, 9))), 0.005 * np.arange(1, 7))


MEASURE_BAD = [
    ('measure = "point:nothere"', "control.joints.shoulder.measure"),
    ('measure = "tip"', "control.joints.shoulder.measure"),  # a point is "point:<name>"
    ("measure = 3", "control.joints.shoulder.measure"),
    ('measure_rate = "point:nothere"', "control.joints.shoulder.measure_rate"),
    ('measure_rate = "joints"', "control.joints.shoulder.measure_rate"),
    ('measure = "gyro:tip"', "control.joints.shoulder.measure"),  # a gyro gives rates only
]


@pytest.mark.parametrize("line,field", MEASURE_BAD, ids=[b[0] for b in MEASURE_BAD])
def test_a_bad_measure_is_one_line(tmp_path, capsys, line, field):
    # Refused before any database is built, as test_driven's bad [control] fields: one line
    # naming the file, the field and the choices, exit 2, nothing written.
    text = (ARM.read_text() + GRID.format(modes=2) + PD).replace(
        "kp = 2000.0", f"kp = 2000.0\n{line}", 1)
    path = tmp_path / "s.toml"
    path.write_text(text)
    assert maneuver(["run", str(path), "-o", str(tmp_path / "r.h5"), "--fps", "0"]) == 2
    lines = [x for x in capsys.readouterr().err.splitlines() if x.strip()]
    assert len(lines) == 1 and path.name in lines[0] and field in lines[0], lines
    assert "point:tip" in lines[0] or "law" in lines[0], lines
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_a_pid_cannot_measure_a_point(tmp_path, capsys):
    # The PID's error integral is the joint's: a measured point is refused in one line.
    text = (ARM.read_text() + GRID.format(modes=2) + PD).replace(
        'law = "pd"\nkp = 2000.0', 'law = "pid"\nkp = 2000.0\nmeasure = "point:tip"', 1)
    path = tmp_path / "s.toml"
    path.write_text(text)
    assert maneuver(["run", str(path), "-o", str(tmp_path / "r.h5"), "--fps", "0"]) == 2
    lines = [x for x in capsys.readouterr().err.splitlines() if x.strip()]
    assert len(lines) == 1 and "control.joints.shoulder.measure" in lines[0], lines
