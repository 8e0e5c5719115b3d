"""Smooth waypoint paths and rate / acceleration limits (issue 15, item 1).

A ``path`` segment passes through its waypoints without stopping: the quintic spline with
rest at both ends. Checked against what defines it: the waypoints themselves, finite
differences of q (rate and acceleration continuous everywhere, C2 at the waypoints and at
the joins with other segments), and the 3-4-5 polynomial, which a path with its one midway
waypoint on the straight line must reproduce (the spline space holds the polynomial and the
interpolant is unique).
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import beam_table

from maneuver.scenario import parse_scenario
from maneuver.slew import motion_law, slew_for
from modal_db.errors import ScenarioError

PATH = {"type": "path", "t": [1.0, 2.5, 4.0], "deg": [50.0, -20.0, 10.0]}


def _arm(segments, limits=None) -> dict:
    d = {"base": {"type": "clamped"},
         "bodies": {"L1": beam_table(length=1.0, elements=4),
                    "L2": beam_table(length=0.8, elements=4)},
         "joints": {"shoulder": {"type": "revolute", "parent": "base", "child": "L1",
                                 "axis": [0, 0, 1], "angle_deg": 10.0},
                    "elbow": {"type": "revolute", "parent": "L1", "child": "L2",
                              "at": [1.0, 0, 0], "axis": [0, 0, 1], "angle_deg": 30.0,
                              "limits_deg": [-90.0, 90.0]}},
         "slew": {"duration": 8.0, "joints": {"elbow": segments}}}
    if limits:
        d["slew"]["limits"] = limits
    return d


def _slew(data):
    return slew_for(parse_scenario(copy.deepcopy(data), Path("arm.toml")))


def _elbow(slew, t):
    q, v, a = slew(np.asarray(t, float))
    return q[:, 1], v[:, 1], a[:, 1]


def test_path_passes_every_waypoint_exactly_and_rests_at_its_ends():
    slew = _slew(_arm([{"type": "hold", "duration": 0.5}, PATH]))
    t = 0.5 + np.array([0.0, 1.0, 2.5, 4.0])
    q, v, a = _elbow(slew, t)
    # Interpolation conditions of the spline: met to round-off of the B-spline solve.
    assert np.abs(np.degrees(q) - [30.0, 50.0, -20.0, 10.0]).max() < 1e-12
    assert abs(v[0]) < 1e-12 and abs(v[-1]) < 1e-12
    assert abs(a[0]) < 1e-12 and abs(a[-1]) < 1e-12
    # Through the waypoints without stopping (a waypoints segment would rest at each).
    assert np.all(np.abs(v[1:-1]) > 0.1)


def test_path_is_c2_by_finite_differences():
    slew = _slew(_arm([{"type": "hold", "duration": 0.5}, PATH,
                       {"type": "move", "to_deg": -30.0, "duration": 2.0}]))
    h = 1e-4
    t = np.linspace(0.01, 7.99, 4001)
    q_m, q_0, q_p = (_elbow(slew, t + d)[0] for d in (-h, 0.0, h))
    _, v, a = _elbow(slew, t)
    # Central differences: truncation h^2 q'''/6 ~ 1e-8 and round-off eps q / h^2 ~ 2e-8
    # (rad/s^2): bounds a little above both.
    assert np.abs((q_p - q_m) / (2 * h) - v).max() < 1e-7
    assert np.abs((q_p - 2 * q_0 + q_m) / h**2 - a).max() < 1e-5
    # Continuity of rate and acceleration at every waypoint and join (left and right
    # limits): what C2 means; a jump would show as a difference of order the acceleration.
    for tk in 0.5 + np.array([0.0, 1.0, 2.5, 4.0, 6.0]):
        for x in _elbow(slew, [tk - 1e-9, tk + 1e-9])[1:]:
            assert abs(x[1] - x[0]) < 1e-6


def test_midway_waypoint_on_the_line_reproduces_the_345_move():
    move = _slew(_arm([{"type": "move", "to_deg": 80.0, "duration": 4.0,
                        "profile": "polynomial-345"}]))
    path = _slew(_arm([{"type": "path", "t": [2.0, 4.0], "deg": [55.0, 80.0]}]))
    t = np.linspace(0.0, 8.0, 1001)
    for x, y in zip(_elbow(move, t), _elbow(path, t)):
        assert np.abs(x - y).max() < 1e-12
    # And one waypoint only is the polynomial itself, checked against its closed form.
    one = _slew(_arm([{"type": "path", "t": [4.0], "deg": [80.0]}]))
    s, ds, dds = motion_law("polynomial-345")(t / 4.0)
    d = math.radians(50.0)
    q, v, a = _elbow(one, t)
    assert np.abs(q - (math.radians(30.0) + d * s)).max() < 1e-12
    assert np.abs(v - d * ds / 4.0).max() < 1e-12
    assert np.abs(a - d * dds / 16.0).max() < 1e-12


def test_overshoot_past_the_joint_limit_between_waypoints_is_refused():
    # Waypoints inside [-90, 90] deg, but a fast swing between them overshoots 90.
    data = _arm([{"type": "path", "t": [1.0, 2.0, 3.0], "deg": [80.0, 89.0, 0.0]}])
    with pytest.raises(ScenarioError) as exc:
        _slew(data)
    text = str(exc.value)
    assert "slew.joints.elbow[0]" in text and "between its waypoints" in text
    found = float(text.split("got '")[1].split(" deg")[0])
    assert found > 90.0
    # The same path with room above it is accepted, and it does pass 90 deg: the check
    # found a real overshoot, not a sampling artefact.
    data["joints"]["elbow"]["limits_deg"] = [-90.0, 120.0]
    q = _elbow(_slew(data), np.linspace(0.0, 3.0, 30001))[0]
    assert np.degrees(q.max()) == pytest.approx(found, rel=5e-4)  # printed to 4 digits


@pytest.mark.parametrize("key,bound,word", [("rate_deg_s", 20.0, "rate"),
                                            ("accel_deg_s2", 20.0, "acceleration")])
def test_rate_and_acceleration_limits(key, bound, word):
    seg = [{"type": "move", "to_deg": 80.0, "duration": 4.0, "profile": "cycloidal"}]
    # Cycloidal: peak rate 2 d / T = 25 deg/s, peak acceleration 2 pi d / T^2 = 19.6 deg/s^2.
    peaks = {"rate": 2 * 50.0 / 4.0, "acceleration": 2 * math.pi * 50.0 / 16.0}
    data = _arm(seg, {"elbow": {key: bound}})
    if peaks[word] > bound:
        with pytest.raises(ScenarioError) as exc:
            _slew(data)
        text = str(exc.value)
        assert f"peak {word}" in text and "slew.limits.elbow" in text
        assert f"{peaks[word]:.4g}" in text
    else:
        _slew(data)  # within: accepted
    _slew(_arm(seg, {"elbow": {key: peaks[word] * 1.001}}))  # just above the peak: accepted


@pytest.mark.parametrize("edit,field", [
    (lambda s: s.update(t=[1.0, 1.0, 4.0]), "slew.joints.elbow[0].t"),
    (lambda s: s.update(deg=[50.0]), "slew.joints.elbow[0].deg"),
    (lambda s: s.update(deg=[50.0, 120.0, 10.0]), "slew.joints.elbow[0].deg"),
    (lambda s: s.update(profile="cycloidal"), "slew.joints.elbow[0].profile"),
])
def test_bad_path_input(edit, field):
    seg = copy.deepcopy(PATH)
    edit(seg)
    with pytest.raises(ScenarioError) as exc:
        _slew(_arm([seg]))
    assert field in str(exc.value) and "arm.toml" in str(exc.value)


@pytest.mark.parametrize("limits,field", [
    ({"wrist": {"rate_deg_s": 1.0}}, "slew.limits.wrist"),
    ({"elbow": {"rate_deg_s": -1.0}}, "slew.limits.elbow.rate_deg_s"),
    ({"elbow": {"speed": 1.0}}, "slew.limits.elbow"),
])
def test_bad_limits(limits, field):
    with pytest.raises(ScenarioError) as exc:
        _slew(_arm([PATH], limits))
    assert field in str(exc.value)


def test_reported_peaks_match_closed_forms():
    """``maneuver run`` prints Slew.peaks(): for a cycloidal move of d in T, 2 d / T and
    2 pi d / T^2; for the 3-4-5 polynomial 15 d / (8 T) and 10 d / (sqrt(3) T^2). Sampled
    at CHECK_SAMPLES points per motion, the peaks are found to (1 / 2000)^2 relative."""
    d, T = math.radians(50.0), 4.0
    for law, v_pk, a_pk in (("cycloidal", 2 * d / T, 2 * math.pi * d / T**2),
                            ("polynomial-345", 15 * d / (8 * T), 10 * d / (math.sqrt(3) * T**2))):
        rate, acc = _slew(_arm([{"type": "move", "to_deg": 80.0, "duration": T,
                                 "profile": law}])).peaks()
        assert rate[0] == 0.0 and acc[0] == 0.0  # the shoulder does not move
        assert rate[1] == pytest.approx(v_pk, rel=1e-6)
        assert acc[1] == pytest.approx(a_pk, rel=1e-6)


@pytest.mark.parametrize("law", ["cycloidal", "polynomial-345", "trapezoidal", "jerk-limited"])
def test_a_move_holds_from_its_end_and_its_jumps_have_both_limits(law):
    """From the end of a move on, q' = q'' = 0 (a trapezoid's law alone would keep its final
    deceleration: it did, and put a static load on the structure after every trapezoidal
    move). Where q'' jumps on a sample (a trapezoid's phases, its end), the left limit is
    the value the acceleration reaches: the one-sided difference of q' there."""
    slew = _slew(_arm([{"type": "move", "to_deg": 80.0, "duration": 4.0, "profile": law}]))
    t = np.array([4.0, 4.5, 8.0])
    _, v, a = _elbow(slew, t)
    assert np.all(v == 0.0) and np.all(a == 0.0)
    bps = np.array(slew.breakpoints)
    a_left = slew.left_accelerations(bps)[:, 1]
    h = 1e-6
    fd = (slew(bps)[1][:, 1] - slew(bps - h)[1][:, 1]) / h  # q' is continuous: O(h) error
    scale = np.abs(slew(np.linspace(0, 4, 401))[2][:, 1]).max()
    assert np.abs(a_left - fd).max() < 1e-5 * scale
