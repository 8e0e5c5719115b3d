"""Rate segments, joints that only turn the structure rigidly, and Kane, Ryan & Banerjee's
spin-up (issue 12, item 4).

References that do not come from the code under test: the closed forms of the Kane profile
and of its integral; the invariance of the modes under a rigid turn, seen by two cold solves;
the first bending frequency 3.516 / L^2 sqrt(EI / rho A) (Blevins, Formulas for Natural
Frequency and Mode Shape, Table 8-1); and the geometrically exact Exudyn model of the same
spin-up.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import SCENARIOS

from maneuver.cli import main as maneuver_main
from maneuver.run import run_slew
from maneuver.scenario import load_scenario
from maneuver.slew import RateLaw, slew_for
from modal_db import assemble, build_structure, system_modes
from modal_db.build import build_database
from modal_db.database import open_database
from modal_db.grid import rigid_turn_joints

KANE = SCENARIOS / "kane_spinup.toml"
QUIET = dict(log=lambda m: None, fps=None)
TS = 15.0


def variant(folder: Path, W: float, duration: float = 30.0, modes: int = 2) -> Path:
    """The shipped spin-up to W rad/s. Two modes under [analysis] set the full-order step
    (1 / (20 f_2), 13 ms): the response is the first bending mode's, and the same runs with
    four modes (2.4 ms) agree with these to 0.01 % of the peak."""
    text = KANE.read_text()
    text = re.sub(r"^rate_deg_s = .*$", f"rate_deg_s = {math.degrees(W)!r}", text, flags=re.M)
    text = re.sub(r"^\[analysis\]\nmodes = 4", f"[analysis]\nmodes = {modes}", text, flags=re.M)
    text = re.sub(r"^duration = 30.0$", f"duration = {duration!r}", text, flags=re.M)
    path = folder / f"kane_{W:g}.toml"
    path.write_text(text)
    return path


def with_segments(folder: Path, segments: str, duration: float = 30.0,
                  limits: str = "[-1.0e7, 1.0e7]") -> Path:
    text = KANE.read_text().split("[[slew.joints.spin]]")[0]
    text = text.replace("duration = 30.0", f"duration = {duration!r}")
    text = text.replace("limits_deg = [-1.0e7, 1.0e7]", f"limits_deg = {limits}")
    path = folder / "kane_edit.toml"
    path.write_text(text + segments)
    return path


# -- rate segments --------------------------------------------------------------------------


def test_kane_profile_is_the_closed_form(tmp_path):
    # q' = W / Ts (t - Ts / (2 pi) sin(2 pi t / Ts)) for t < Ts, W after (Kane et al. 1987);
    # q = W / Ts (t^2 / 2 + Ts^2 / (4 pi^2) (cos(2 pi t / Ts) - 1)), then W Ts / 2 + W (t - Ts).
    W = 2.0
    slew = slew_for(load_scenario(variant(tmp_path, W)))
    t = np.linspace(0.0, 30.0, 3001)
    q, v, a = slew(t)
    up = t < TS
    w = 2 * np.pi * t / TS
    v_ref = np.where(up, W / TS * (t - TS / (2 * np.pi) * np.sin(w)), W)
    q_ref = np.where(up, W / TS * (t**2 / 2 + TS**2 / (4 * np.pi**2) * (np.cos(w) - 1)),
                     W * TS / 2 + W * (t - TS))
    a_ref = np.where(up, W / TS * (1 - np.cos(w)), 0.0)
    assert np.abs(q[:, 0] - q_ref).max() <= 1e-12 * np.abs(q_ref).max()
    assert np.abs(v[:, 0] - v_ref).max() <= 1e-13 * W
    assert np.abs(a[:, 0] - a_ref).max() <= 1e-13 * W


@pytest.mark.parametrize("name", ["cycloidal", "polynomial-345", "linear"])
def test_rate_law_integral_and_derivative(name):
    # S = int_0^tau s and s' against quadrature and central differences of s.
    from scipy.integrate import quad
    law = RateLaw(name)
    for tau in (0.1, 0.37, 0.5, 0.81, 1.0):
        S, s, ds = (float(x) for x in law(tau))
        assert abs(S - quad(lambda x: float(law(x)[1]), 0.0, tau)[0]) <= 1e-13
        h = 1e-6
        if tau < 1.0:
            assert abs(ds - (float(law(tau + h)[1]) - float(law(tau - h)[1])) / (2 * h)) <= 1e-8
    assert float(law(0.0)[1]) == 0.0 and abs(float(law(1.0)[1]) - 1.0) <= 1e-15


def test_hold_after_a_rate_coasts_and_a_second_rate_stops(tmp_path):
    path = with_segments(tmp_path, """
[[slew.joints.spin]]
type = "rate"
rate_deg_s = 90.0
duration = 4.0
profile = "polynomial-345"

[[slew.joints.spin]]
type = "hold"
duration = 3.0

[[slew.joints.spin]]
type = "rate"
rate_deg_s = 0.0
duration = 4.0
profile = "linear"
""", duration=14.0)
    slew = slew_for(load_scenario(path))
    t = np.linspace(0.0, 14.0, 14001)
    q, v, _ = slew(t)
    W = math.radians(90.0)
    # Coasting at W between 4 and 7 s; a linear ramp to rest over 7..11 s; at rest after.
    assert np.allclose(v[(t >= 4) & (t <= 7), 0], W, rtol=0, atol=1e-14)
    assert np.allclose(v[t >= 11, 0], 0.0, atol=1e-14)
    # The angle is the integral of the rate (trapezoidal rule on 1 ms, error ~ h^2 q''').
    from scipy.integrate import cumulative_trapezoid
    assert np.abs(cumulative_trapezoid(v[:, 0], t, initial=0) - q[:, 0]).max() <= 1e-6
    # Closed form at the end: W 4 / 2 (the 3-4-5 rate's mean is 1/2) + 3 W + W 4 / 2.
    assert abs(q[-1, 0] - (2 * W + 3 * W + 2 * W)) <= 1e-12


@pytest.mark.parametrize("segments,field,word", [
    ("[[slew.joints.spin]]\ntype = \"rate\"\nrate_deg_s = 10.0\nduration = 2.0\n\n"
     "[[slew.joints.spin]]\ntype = \"move\"\nto_deg = 0.0\nduration = 2.0\n",
     "slew.joints.spin[1].type", "to rest"),
    ("[[slew.joints.spin]]\ntype = \"rate\"\nrate_deg_s = 10.0\nduration = 2.0\n\n"
     "[[slew.joints.spin]]\ntype = \"path\"\nt = [1.0]\ndeg = [3.0]\n",
     "slew.joints.spin[1].type", "rate"),
    ("[[slew.joints.spin]]\ntype = \"rate\"\nrate_deg_s = 10.0\nduration = 0.0\n",
     "slew.joints.spin[0].duration", "positive"),
    ("[[slew.joints.spin]]\ntype = \"rate\"\nrate_deg_s = \"fast\"\nduration = 2.0\n",
     "slew.joints.spin[0].rate_deg_s", "number"),
    ("[[slew.joints.spin]]\ntype = \"rate\"\nrate_deg_s = 10.0\nduration = 2.0\n"
     "profile = \"trapezoidal\"\n", "slew.joints.spin[0].profile", "cycloidal"),
    ("[[slew.joints.spin]]\ntype = \"rate\"\nrate_deg_s = 10.0\nduration = 2.0\nto_deg = 3\n",
     "slew.joints.spin[0]", "to_deg"),
])
def test_bad_rate_segments_one_line_exit_2(tmp_path, capsys, segments, field, word):
    path = with_segments(tmp_path, segments, duration=10.0)
    out = tmp_path / "r.h5"
    assert maneuver_main(["run", str(path), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and len(err) <= 300, err
    assert field in err and word in err and "Traceback" not in err, err
    assert not out.exists()


def test_a_joint_still_turning_must_stay_within_its_limits(tmp_path, capsys):
    path = with_segments(tmp_path, "[[slew.joints.spin]]\ntype = \"rate\"\nrate_deg_s = 30.0\n"
                         "duration = 2.0\n", duration=20.0, limits="[-360.0, 360.0]")
    assert maneuver_main(["run", str(path), "-o", str(tmp_path / "r.h5")]) == 2
    err = capsys.readouterr().err
    assert "slew.joints.spin" in err and "limits_deg" in err and "570 deg" in err, err


# -- joints that only turn the structure --------------------------------------------------


def test_which_joints_turn_the_structure_rigidly():
    # The two-link arm's shoulder carries both links (nothing flexible on its base side); its
    # elbow has link 1 on its parent side. The unfold's elbow has B1. A free base: none.
    expected = {"kane_spinup": ("spin",), "two_link_arm": ("shoulder",),
                "l_beam_unfold": (), "spacecraft_array_slew": ()}
    for name, turns in expected.items():
        assert rigid_turn_joints(load_scenario(SCENARIOS / f"{name}.toml")) == turns


def test_modes_do_not_change_along_a_rigid_turn():
    # Two cold solves, 0 and 137 deg of spin: the same frequencies, and the tip's modal
    # displacements turned by the spin (in the hub's axes, the same).
    scen = load_scenario(KANE)
    st = build_structure(scen)
    a = system_modes(assemble(st, np.array([0.0])), 4)
    b = system_modes(assemble(st, np.array([math.radians(137.0)])), 4)
    assert np.allclose(a.frequencies_hz, b.frequencies_hz, rtol=1e-10)
    # Blevins: lambda_1^2 / (2 pi L^2) sqrt(EI / rho A), lambda_1 L = 1.87510 (Euler-Bernoulli;
    # 16 elements are 3e-7 above it: Hermite cubics converge as h^4).
    f1 = 1.87510407**2 / (2 * np.pi * 10.0**2) * math.sqrt(1.4e4 / 1.2)
    assert abs(a.frequencies_hz[0] / f1 - 1) <= 1e-5


def test_database_without_a_grid_axis_and_a_spin_past_any_grid(tmp_path, capsys):
    path = variant(tmp_path, 2.0)
    db_path = tmp_path / "kane.db.h5"
    build_database(path, db_path, progress=False)
    db = open_database(db_path, load_scenario(path))
    assert len(db.q) == 1 and db.turns == ("spin",)
    # 30 s of the spin-up turn the hub by 45 rad; the run follows it.
    out = tmp_path / "r.h5"
    assert maneuver_main(["run", str(path), "--db", str(db_path), "-o", str(out), "--fps", "0"]
                         ) == 0
    assert "peak rate 114.6 deg/s" in capsys.readouterr().out


def test_a_base_frame_load_on_a_turning_subtree_needs_a_grid_axis(tmp_path, capsys):
    text = variant(tmp_path, 2.0).read_text()
    text = text.replace("[slew]\n", "[loads.push]\npoint = \"tip\"\ntype = \"force\"\n"
                        "direction = [0.0, 1.0, 0.0]\nframe = \"base\"\n\n[loads.push.profile]\n"
                        "type = \"step\"\nmagnitude = 1.0\n\n[slew]\nloads = [\"push\"]\n")
    text += "\n[sweep]\ndurations = { from = 10.0, to = 20.0, count = 2 }\n"
    path = tmp_path / "kane_load.toml"
    path.write_text(text)
    for args in (["run", str(path), "-o", str(tmp_path / "r.h5")],
                 ["sweep", str(path), "-o", str(tmp_path / "sw")]):
        assert maneuver_main(args) == 2
        err = capsys.readouterr().err
        assert "loads.push.frame" in err and "body" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kane_2.toml", "kane_load.toml"]


# -- the spin-up against Exudyn ---------------------------------------------------------------

# Max |diff| / peak of the tip's transverse elastic deflection (hub axes), against the
# geometrically exact Exudyn run of the same spin-up: what was achieved, and the bound.
# The complete full-order reference (floating-frame, with the geometric stiffness of the
# centrifugal load) is within 0.1 % at every rate; system modes, quasistatic (neither the
# centrifugal softening nor the stiffening), degrade as their difference, (K - 1) W^2 with
# K = 1.19, grows against w_1^2 = 14.4 rad^2/s^2: 5 % of it at W = 2. The bounds sit about
# 1.3x above what is achieved (the issue's: 2 % and 3 %).
SPIN = {0.4: (0.0003, 0.001, 0.0010, 0.0015), 1.0: (0.0003, 0.001, 0.0070, 0.009),
        2.0: (0.0003, 0.001, 0.0278, 0.03), 6.0: (0.0008, 0.0015, 0.199, 0.25)}
# System modes with the complete model (the default; the maps of modal_db.inertial):
# achieved 0.03, 0.03, 0.03 and 0.12 % (0.05, 0.04, 0.04, 0.12 % before the time step's
# Nyquist bound); bounds about 1.5x (the issue's: 3 % up to 2 rad/s).
COMPLETE = {0.4: 0.0005, 1.0: 0.0005, 2.0: 0.0005, 6.0: 0.0018}


def _transverse(r, slew) -> tuple[np.ndarray, np.ndarray]:
    """The tip's elastic deflection in the hub's axes: transverse and radial."""
    q = slew(r.t)[0][:, 0]
    u = r.elastic["tip"]
    return -np.sin(q) * u[:, 0] + np.cos(q) * u[:, 1], np.cos(q) * u[:, 0] + np.sin(q) * u[:, 1]


def _error(r, ex, slew) -> float:
    w, _ = _transverse(r, slew)
    we, _ = _transverse(ex, slew)
    return float(np.abs(np.interp(ex.t, r.t, w) - we).max() / np.abs(we).max())


@pytest.fixture(scope="module")
def kane_db(tmp_path_factory):
    d = tmp_path_factory.mktemp("kane")
    build_database(variant(d, 2.0), d / "db.h5", progress=False)
    return d / "db.h5"


@pytest.mark.parametrize("W", sorted(SPIN))
def test_spinup_against_exudyn(tmp_path, kane_db, W):
    scen = load_scenario(variant(tmp_path, W))
    slew = slew_for(scen)
    # Exudyn's step: 2.5 ms (its Newton iteration does not follow the 13 ms grid at W = 2).
    ex = run_slew(scen, "exudyn", **QUIET, engine_options={"step": 0.0025})
    ff = run_slew(scen, "floating-frame", **QUIET)
    # The complete model is the default; the quasistatic one is asked for.
    cm = run_slew(scen, "system-modes", str(kane_db), **QUIET)
    text = scen.path.read_text().replace("[slew]\n", "[slew]\nmodel = \"quasistatic\"\n", 1)
    quasi_path = tmp_path / "quasistatic.toml"
    quasi_path.write_text(text)
    sm = run_slew(load_scenario(quasi_path), "system-modes", str(kane_db), **QUIET)
    assert cm.attrs["model"] == "complete" and sm.attrs["model"] == "quasistatic"
    _, ff_bound, sm_achieved, sm_bound = SPIN[W]
    assert _error(ff, ex, slew) <= ff_bound
    assert _error(sm, ex, slew) <= sm_bound
    assert _error(cm, ex, slew) <= COMPLETE[W]
    if W == 6.0:
        # The radial foreshortening, -1/2 int w'^2: 3.3 % of the peak at W = 6 in the engine
        # (0.0188 m). The linear dynamics have none; the second-order kinematics of the
        # outputs (modal_db/second_order.py) hold it: 0.01891 m against 0.01883 m (0.4 %),
        # the radial history within 0.09 % of the transverse peak. Bounds 1 % and 0.15 %.
        _, radial = _transverse(ex, slew)
        assert 0.015 <= np.abs(radial).max() <= 0.022
        _, radial_cm = _transverse(cm, slew)
        assert abs(np.abs(radial_cm).max() / np.abs(radial).max() - 1) <= 0.01
        transverse_peak = np.abs(_transverse(ex, slew)[0]).max()
        assert np.abs(np.interp(ex.t, cm.t, radial_cm) - radial).max() <= 0.0015 * transverse_peak
        assert _error(sm, ex, slew) >= 0.5 * sm_achieved  # the quasistatic model's failure


def test_without_stiffening_the_linear_model_diverges_at_6_rad_s(tmp_path):
    # The classic failure (Kane et al. 1987): with the centrifugal softening and no geometric
    # stiffness, w^2 = w_1^2 - W^2 < 0 once W > w_1 = 3.8 rad/s, and the deflection grows
    # without bound; with it, the reference stays within 0.1 % of Exudyn (above).
    from maneuver.fullorder import integrate_full_order
    scen = load_scenario(variant(tmp_path, 6.0, duration=20.0))
    st = build_structure(scen)
    slew = slew_for(scen)
    t = np.linspace(0.0, 20.0, 1601)
    q, v, a = slew(t)
    soft = integrate_full_order(st, t, q, v, a, [], "floating-frame", ("tip",), torques=False,
                                geometric=False)
    stiff = integrate_full_order(st, t, q, v, a, [], "floating-frame", ("tip",), torques=False)
    peak = np.abs(stiff.elastic["tip"]).max()
    assert np.abs(soft.elastic["tip"]).max() > 100 * peak
    assert peak < 1.0
