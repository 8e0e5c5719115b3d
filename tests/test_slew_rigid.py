"""Slew laws, rigid-motion fields and joint torques against closed forms and differences."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import beam_table, structure_of

from maneuver.rigid import rigid_motion, rigid_torques
from maneuver.scenario import parse_scenario
from maneuver.slew import LAWS, motion_law, slew_for
from modal_db.assembly import assemble


@pytest.mark.parametrize("name", LAWS)
def test_motion_laws_are_rest_to_rest_and_consistent(name):
    law = motion_law(name, 0.3, 0.4)
    tau = np.linspace(0.0, 1.0, 20001)
    s, ds, dds = law(tau)
    assert s[0] == pytest.approx(0.0, abs=1e-12) and s[-1] == pytest.approx(1.0, abs=1e-12)
    assert ds[0] == pytest.approx(0.0, abs=1e-12) and abs(ds[-1]) < 1e-9
    h = tau[1] - tau[0]
    # Central differences: error O(h^2) on smooth pieces; next to a jump of the acceleration
    # (trapezoidal) or of the jerk (jerk-limited) it is O(h), so those samples are left out.
    d3 = np.diff(dds)
    jumps = np.flatnonzero(np.abs(d3) > 50 * h * (np.abs(dds).max() + 1))
    kinks = np.flatnonzero(np.abs(np.diff(d3)) > 1e-6)
    near = np.zeros_like(tau, dtype=bool)
    for j in np.concatenate([jumps, kinks]):
        near[max(j - 3, 0):j + 5] = True
    near[[0, 1, -2, -1]] = True
    ok = ~near
    assert np.allclose(np.gradient(s, h)[ok], ds[ok], atol=1e-6)
    assert np.allclose(np.gradient(ds, h)[ok], dds[ok], atol=1e-5)


def test_known_peak_rates():
    tau = np.linspace(0, 1, 100001)
    assert motion_law("cycloidal")(tau)[1].max() == pytest.approx(2.0, rel=1e-8)
    assert motion_law("polynomial-345")(tau)[1].max() == pytest.approx(1.875, rel=1e-8)
    a = 0.25  # bang-coast-bang: v_peak = 1 / (1 - a)
    assert motion_law("trapezoidal", a)(tau)[1].max() == pytest.approx(1 / (1 - a), rel=1e-8)


def _arm(extra=""):
    data = {
        "base": {"type": "clamped"},
        "bodies": {"L1": beam_table(length=1.0, elements=4), "L2": beam_table(length=0.8,
                                                                              elements=4)},
        "joints": {"shoulder": {"type": "revolute", "parent": "base", "child": "L1",
                                "axis": [0, 0, 1], "angle_deg": 10.0},
                   "elbow": {"type": "revolute", "parent": "L1", "child": "L2",
                             "at": [1.0, 0, 0], "axis": [0, 1, 1], "angle_deg": 30.0}},
        "slew": {"duration": 4.0, "joints": {
            "shoulder": [{"type": "move", "to_deg": 60.0, "duration": 3.0,
                          "profile": "polynomial-345"}],
            "elbow": [{"type": "hold", "duration": 0.5},
                      {"type": "waypoints", "t": [1.0, 2.5], "deg": [50.0, -20.0],
                       "profile": "cycloidal"}]}},
    }
    return data


def test_rigid_accelerations_match_finite_differences_of_positions():
    scen = parse_scenario(_arm(), Path("test.toml"))
    st = scen.structure
    slew = slew_for(scen, st)
    from modal_db.kinematics import place
    t0, h = 1.3, 1e-4
    q, v, a = (x[0] for x in slew([t0]))
    asm = assemble(st, q)
    rm = rigid_motion(st, asm, q, v, a)

    def pos(t):
        qq = slew([t])[0][0]
        return np.concatenate([place(st.tree, qq).nodes[b] for b in st.meshes])
    x_m, x_0, x_p = pos(t0 - h), pos(t0), pos(t0 + h)
    fd_v = (x_p - x_m) / (2 * h)
    fd_a = (x_p - 2 * x_0 + x_m) / h**2  # truncation O(h^2) ~ 1e-8 m/s^2, round-off ~1e-6
    rows = asm.master_rows
    trans = (rows >= 0) & (rows % 6 < 3)
    node = rows[trans] // 6
    comp = rows[trans] % 6
    assert np.allclose(rm.velocity[trans], fd_v[node, comp], atol=1e-7)
    assert np.allclose(rm.acceleration[trans], fd_a[node, comp], atol=1e-4)
    assert np.abs(rm.acceleration[trans]).max() > 0.1  # not vacuous
    # Jacobian columns: velocity is J q' (J of the database's maps, a second implementation).
    from modal_db.reduced import node_jacobian
    J = node_jacobian(st, q)
    assert np.allclose(J @ v, rm.velocity_full, atol=1e-12)


def test_single_rigid_body_torque_is_inertia_times_acceleration():
    # A box of mass m on a revolute joint about z, centre of mass at c from the axis:
    # tau = (Izz_c + m |c_xy|^2) theta'' (parallel axis), gravity-free.
    m, Izz, c = 3.0, 0.2, np.array([0.4, 0.1, 0.0])
    data = {"base": {"type": "clamped"},
            "bodies": {"box": {"type": "rigid", "mass": m, "center_of_mass": list(c),
                               "inertia": [0.1, 0.15, Izz]}},
            "joints": {"spin": {"type": "revolute", "parent": "base", "child": "box"}}}
    st = structure_of(data)
    for qdd in (0.7, -2.0):
        tau = rigid_torques(st, np.array([0.3]), np.array([0.0]), np.array([qdd]))
        assert tau[0] == pytest.approx((Izz + m * (c[0] ** 2 + c[1] ** 2)) * qdd, rel=1e-12)


@pytest.mark.parametrize("edit,field", [
    (lambda d: d["slew"]["joints"]["elbow"][1].update(t=[1.0, 0.5]), "slew.joints.elbow[1].t"),
    (lambda d: d["slew"]["joints"]["shoulder"][0].update(duration=-3.0),
     "slew.joints.shoulder[0].duration"),
    (lambda d: d["slew"].update(duration=-1.0), "slew.duration"),
    (lambda d: d["slew"]["joints"]["shoulder"][0].update(to_deg=400.0),
     "slew.joints.shoulder[0].to_deg"),
    (lambda d: d["slew"]["joints"].update(wrist=[]), "slew.joints.wrist"),
    (lambda d: d["slew"]["joints"]["shoulder"][0].update(profile="sinusoid"),
     "slew.joints.shoulder[0].profile"),
    (lambda d: d["slew"].update(kinematics="quadratic"), "slew.kinematics"),
    (lambda d: d["slew"].update(kinematics=2), "slew.kinematics"),
    (lambda d: d["slew"].update(tolerance=0.0), "slew.tolerance"),
    (lambda d: d["slew"].update(tolerance=-0.01), "slew.tolerance"),
    (lambda d: d["slew"].update(tolerance=1.5), "slew.tolerance"),
    (lambda d: d["slew"].update(tolerance="1 %"), "slew.tolerance"),
    (lambda d: d["slew"].update(tolerance=float("nan")), "slew.tolerance"),
    (lambda d: d["slew"].update(refine="yes"), "slew.refine"),
    (lambda d: d["slew"].update(refine=1), "slew.refine"),
    (lambda d: d["slew"].update(refine=True, transfer="project", interpolation="linear"),
     "slew.refine"),
    # A move that runs past the slew's duration was cut there without a word.
    (lambda d: d["slew"].update(duration=1.0), "slew.joints.shoulder[0]"),
    (lambda d: d["slew"]["joints"]["elbow"].append({"type": "hold", "duration": 10.0}),
     "slew.joints.elbow[2]"),
])
def test_bad_slew_input(edit, field):
    from modal_db.errors import ScenarioError
    data = _arm()
    edit(data)
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(data, Path("arm.toml"))
    assert field in str(exc.value) and "arm.toml" in str(exc.value)
