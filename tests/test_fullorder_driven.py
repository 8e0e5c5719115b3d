"""Torque-driven joints in the full-order references (maneuver.fullorder_driven,
``--method direct`` / ``floating-frame`` with ``[control]``): the energy balance, the PD slew
of tests/test_driven.py against the system-modes run and Exudyn, and what they refuse.

The small arm of tests/data/arm_torque.toml (two four-element links); the slews are short
(each full-order step solves a few dozen levels of the equations)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_driven import ARM, GRID, OPEN_LOOP, PD

from maneuver.cli import main as maneuver
from maneuver.fullorder_driven import integrate_full_order_driven, time_samples
from maneuver.scenario import load_scenario
from maneuver.slew import slew_for
from modal_db.structure import build_structure

#: The open-loop bang-bang of test_driven, 0.1 s of it (the shoulder's first half), on
#: 1 ms steps.
SHORT = OPEN_LOOP.format(model="complete").replace("duration = 0.3", "duration = 0.1")

#: The elbow turned about y instead of z, in a 3D model: the second link swings out of the
#: first one's plane (every 3D coupling of the floating frame takes part).
THREE_D = ("planar = true", "planar = false"), ("at = [1.0, 0.0, 0.0]\naxis = [0.0, 0.0, 1.0]",
                                                "at = [1.0, 0.0, 0.0]\naxis = [0.0, 1.0, 0.0]")


def _open_loop(tmp_path, method: str, three_d: bool = False):
    text = ARM.read_text()
    if three_d:
        for old, new in THREE_D:
            assert old in text
            text = text.replace(old, new)
    path = tmp_path / "arm.toml"
    path.write_text(text + GRID.format(modes=2) + SHORT)
    scen = load_scenario(path)
    st = build_structure(scen)
    slew, ctl = slew_for(scen, st), scen.control
    t = time_samples(ctl, np.linspace(0.0, 0.1, 101))
    return integrate_full_order_driven(st, slew, ctl, t, [], method, ("tip",))


@pytest.mark.parametrize("method,three_d", [("direct", False), ("floating-frame", False),
                                            ("floating-frame", True)])
def test_open_loop_work_equals_the_energy_change(tmp_path, method, three_d):
    # A conservation law: undamped, no loads, both joints driven by open-loop torques, so
    # the torques' work must equal the change of the model's kinetic plus elastic energy
    # E (maneuver.fullorder_driven). Bound 1e-6 of the work: Newmark's rule is exact for
    # E only to its second order in the step (and B, r taken at each step's first
    # solution); measured at these 1 ms steps 8.2e-7 (direct), 8.4e-7 (floating-frame),
    # 1.5e-8 (3D, the elbow's swing out of plane smaller), and 2.0e-7 at 0.5 ms (direct:
    # second order, ratio 4.2).
    full, run = _open_loop(tmp_path, method, three_d)
    W, E = run.work, run.energy
    assert np.abs(W).max() > 0.5  # the torques did work (J)
    assert np.abs(full.elastic["tip"]).max() > 1e-3  # and the links bent (m)
    balance = np.abs(E - E[0] - W).max() / np.abs(W).max()
    print(f"{method}{' 3D' if three_d else ''}: energy balance {balance:.2g} of the work")
    assert balance < 1e-6, balance


def _line(capsys) -> list[str]:
    return [x for x in capsys.readouterr().err.splitlines() if x.strip()]


REFUSED = [
    ("feedforward = true\nrotor_inertia = 0.5\n[control.joints.elbow]",
     'feedforward = true\nrotor_inertia = 0.5\nmeasure = "point:tip"\n[control.joints.elbow]',
     "control.joints.shoulder.measure"),
    ("feedforward = true\nrotor_inertia = 0.5\n[control.joints.elbow]",
     'feedforward = true\nrotor_inertia = 0.5\nmeasure_rate = "gyro:tip"\n'
     "[control.joints.elbow]", "control.joints.shoulder.measure_rate"),
    ('[joints.elbow]\ntype = "revolute"', '[joints.elbow]\ntype = "revolute"\nstiffness = 1e4',
     "control.joints.elbow"),
    ("kd = 80.0\nfeedforward = true\nrotor_inertia = 0.5\n",
     "kd = 80.0\nfeedforward = true\nrotor_inertia = 0.5\n[stresses]\n", "stresses"),
]


@pytest.mark.parametrize("method", ["direct", "floating-frame"])
@pytest.mark.parametrize("old,new,field", REFUSED, ids=[r[2] for r in REFUSED])
def test_what_the_full_order_references_do_not_drive_is_one_line(tmp_path, capsys, method,
                                                                   old, new, field):
    # One line naming the file and the field, exit 2, nothing written.
    text = ARM.read_text() + GRID.format(modes=2) + PD
    assert old in text
    path = tmp_path / "s.toml"
    path.write_text(text.replace(old, new, 1))
    before = sorted(p.name for p in tmp_path.iterdir())
    assert maneuver(["run", str(path), "-o", str(tmp_path / "r.h5"), "--method", method,
                     "--fps", "0"]) == 2
    lines = _line(capsys)
    assert len(lines) == 1 and path.name in lines[0] and field in lines[0], lines
    assert sorted(p.name for p in tmp_path.iterdir()) == before


@pytest.fixture(scope="module")
def pd(tmp_path_factory):
    """The PD slew of tests/test_driven.py (20 / 30 deg, feed-forward, rotors) by Exudyn and
    by each full-order reference. (The system-modes run of the same slew against Exudyn is
    tests/test_driven_exudyn.py's.)"""
    from test_driven_exudyn import GRID_NARROW

    from maneuver.run import run_slew

    path = tmp_path_factory.mktemp("fullorder_pd") / "pd.toml"
    path.write_text(ARM.read_text() + GRID_NARROW.format(modes=2) + PD)
    scen = load_scenario(path)
    return {m: run_slew(scen, m, log=lambda x: None, fps=None)
            for m in ("exudyn", "direct", "floating-frame")}


def _joints(a, b) -> list[float]:
    """max |q_a - q_b| over b's samples, each joint's against its slew (20, 30 deg)."""
    return [float(np.abs(np.interp(b.t, a.t, a.q[:, j]) - b.q[:, j]).max()
                  / math.radians(deg)) for j, deg in enumerate((20.0, 30.0))]


@pytest.mark.slow
@pytest.mark.parametrize("method", ["direct", "floating-frame"])
def test_pd_slew_against_exudyn(pd, method):
    from maneuver.results import elastic_difference

    ours, engine = pd[method], pd["exudyn"]
    joints = _joints(ours, engine)
    tip = elastic_difference(ours, engine, "tip")
    print(f"{method} vs exudyn: joints {100 * joints[0]:.3g} / {100 * joints[1]:.3g} %, "
          f"tip {100 * tip:.3g} %")
    # The tip: 1 % of its peak asked; measured 0.12 % (direct) and 0.11 % (floating-frame),
    # where the system-modes run is 0.95 % (its two modes of the four-element links;
    # tests/test_driven_exudyn.py's test_pd_tip_deflection_matches_exudyn).
    # Bound 0.2 %, so that a regression shows.
    assert tip < 2e-3
    # The joints: 0.1 % of the slew asked; measured 0.049 / 0.073 % (direct) and 0.051 /
    # 0.066 % (floating-frame). Not the steps (ours at half the step moves them 0.001 %,
    # the engine's 0.001 %): the reaction r on the joints, 0.15 / 0.25 % from the engine
    # without it, 0.068 / 0.099 % with the rigid load's share of it divided by the rates
    # as the rest is (its gyroscopic part is free with two driven joints) instead of
    # Lagrange's w'^T dL/dq_j q'.
    assert max(joints) < 1e-3, joints
    # The laws act on the full-order model's own joint angles: the tracking error is the
    # reference less them, to round-off.
    for name in ("shoulder", "elbow"):
        c = ours.control[name]
        j = ours.joints.index(name)
        assert np.abs(c["tracking_error"] - (c["reference"] - ours.q[:, j])).max() < 1e-14


#: A 40 ms PD move of both joints (1 and 1.5 deg in 30 ms), short enough for a test of the
#: laws' plumbing; rotors keep the joints' inertia.
BRIEF = PD.replace("duration = 0.3", "duration = 0.04").replace(
    "duration = 0.25", "duration = 0.03").replace("to_deg = 20.0", "to_deg = 1.0").replace(
    "to_deg = 30.0", "to_deg = 1.5")


def _brief(folder, tail: str, method: str = "direct"):
    path = folder / "brief.toml"
    path.write_text(ARM.read_text() + GRID.format(modes=2) + tail)
    scen = load_scenario(path)
    st = build_structure(scen)
    slew, ctl = slew_for(scen, st), scen.control
    t = time_samples(ctl, np.linspace(0.0, 0.04, 41))
    return t, integrate_full_order_driven(st, slew, ctl, t, [], method, ("tip",))[1]


def test_a_sampled_limited_law_is_held_and_clipped(tmp_path):
    # The shoulder's PD sampled every 5 ms (a zero-order hold), limited to 60 N m and to
    # 4,000 N m/s (20 N m a sample): between samples the applied torque does not change, it
    # never passes the limit while the law asks for more, and moves by at most 20 N m a
    # sample (the first from none). Exact: the held values are copied.
    tail = BRIEF.replace("feedforward = true\nrotor_inertia = 0.5\n[control.joints.elbow]",
                         "feedforward = true\nrotor_inertia = 0.5\nsample_period = 0.005\n"
                         "limit = 60.0\nrate_limit = 4000.0\n[control.joints.elbow]")
    t, run = _brief(tmp_path, tail)
    app, cmd = run.applied[:, 0], run.commanded[:, 0]
    assert np.abs(app).max() <= 60.0 and np.abs(cmd).max() > 60.0
    n = np.floor(t / 0.005 + 1e-9).astype(int)
    for k in range(n.max()):
        assert np.ptp(app[n == k]) == 0.0, k
    samples = np.concatenate([[0.0], app[np.isclose(t, n * 0.005, rtol=0.0, atol=1e-12)]])
    assert np.abs(np.diff(samples)).max() <= 20.0 + 1e-9
    assert len(samples) == n.max() + 2  # every sample is a step of the grid


def test_a_static_controller_file_is_the_pd_law(tmp_path):
    # The same PD (no feed-forward) two ways: the scenario's law, and a static controller
    # file whose D = -[Kp Kd] acts on the joints' errors. The same equations and laws,
    # so the same motion to Newton's tolerance (1e-11 of the accelerations): bound 1e-9 of
    # the slew; measured 0 (D u and the PD law make the same floating-point torques).
    from maneuver.controller import write_controller

    plain = BRIEF.replace("feedforward = true\n", "")
    a = _brief(tmp_path, plain)[1]
    write_controller(tmp_path / "k.npz", np.zeros((0, 0)), np.zeros((0, 4)),
                     np.zeros((2, 0)),
                     -np.hstack([np.diag([2000.0, 800.0]), np.diag([200.0, 80.0])]),
                     ["shoulder.q", "elbow.q", "shoulder.qd", "elbow.qd"],
                     ["shoulder.tau", "elbow.tau"])
    tail = plain.replace('[control.joints.shoulder]\nlaw = "pd"\nkp = 2000.0\nkd = 200.0\n',
                         '[control]\ncontroller = "k.npz"\n[control.joints.shoulder]\n'
                         'law = "controller"\n').replace(
        'law = "pd"\nkp = 800.0\nkd = 80.0\n', 'law = "controller"\n')
    assert tail.count('law = "controller"') == 2
    b = _brief(tmp_path, tail)[1]
    err = np.abs(a.q - b.q).max() / math.radians(1.5)
    print(f"controller file against the PD law: {err:.2g} of the slew")
    assert np.abs(a.q).max() > 5e-3  # the joints moved (rad; a PD without feed-forward lags)
    assert err < 1e-9, err


@pytest.fixture(scope="module")
def pd3d(tmp_path_factory):
    """tests/test_driven_exudyn_3d.py's PD slew of the small spatial arm (a yaw shoulder,
    a pitch elbow; 20 deg each) by Exudyn's 3D model and by each full-order reference."""
    from test_driven_exudyn_3d import ARM3D, PD3D

    from maneuver.run import run_slew

    path = tmp_path_factory.mktemp("fullorder_3d") / "pd.toml"
    path.write_text(ARM3D.read_text() + PD3D)
    scen = load_scenario(path)
    return {m: run_slew(scen, m, log=lambda x: None, fps=None)
            for m in ("exudyn", "direct", "floating-frame")}


@pytest.mark.slow
@pytest.mark.parametrize("method,tip_bound", [("direct", 1.5e-2), ("floating-frame", 1e-2)])
def test_pd_slew_in_3d_against_exudyn(pd3d, method, tip_bound):
    # Measured: joints 0.019 / 0.14 % of their 20 deg slews (direct), 0.014 / 0.12 %
    # (floating-frame); the tip 1.02 % / 0.53 % of its peak. The elbow is over the 0.1 %
    # the planar check asks, as the system-modes run's is (0.16 %,
    # tests/test_driven_exudyn_3d.py); not the steps (ours or the engine's at half the
    # step: 0.001 %), not understood yet. Direct leaves out the Coriolis
    # and centrifugal coupling, which this spatial motion feeds (direct and floating-frame
    # differ by 1.3 % of the tip's peak). Bounds: 0.2 % (joints) and the tip's each a
    # little over what is measured, so that a regression shows.
    from maneuver.results import elastic_difference

    ours, engine = pd3d[method], pd3d["exudyn"]
    joints = [float(np.abs(np.interp(engine.t, ours.t, ours.q[:, j]) - engine.q[:, j]).max()
                    / math.radians(20.0)) for j in range(2)]
    tip = elastic_difference(ours, engine, "tip")
    print(f"3D {method} vs exudyn: joints {100 * joints[0]:.3g} / {100 * joints[1]:.3g} %, "
          f"tip {100 * tip:.3g} %")
    assert max(joints) < 2e-3, joints
    assert tip < tip_bound, tip
