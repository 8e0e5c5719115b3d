"""``--method exudyn``: the independent reference engine.

First the engine model itself against closed forms (a static tip load on a cantilever, the
rigid torque of a slow slew), then its discretisation against itself refined (convergence),
then system modes against it on every shipped slew (planar and 3D) and over the unfold rate
sweep, and bad input. Every figure compared is max |diff| / peak of the Exudyn run, the
measure the issue, docs/exudyn.md and benchmarks/README.md use.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import SCENARIOS, beam_table
from unfold_sweep import DURATIONS, SWEEP_ENGINE, unfold_variant

from maneuver.cli import main as maneuver_main
from maneuver.exudyn_engine import choose_settings
from maneuver.results import elastic_difference, read_results, torque_difference
from maneuver.run import run_slew
from maneuver.scenario import load_scenario
from modal_db.build import build_database
from modal_db.structure import build_structure

QUIET = dict(log=lambda m: None, fps=None)


def _toml(d: dict, prefix: str = "") -> str:
    """A small TOML writer for the test scenarios (tables, arrays of tables, scalars)."""
    scalars, tables = [], []
    for k, v in d.items():
        if isinstance(v, dict):
            tables.append((k, v))
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for item in v:
                tables.append((f"[{k}]", item))
        else:
            scalars.append(f"{k} = {_value(v)}")
    out = ""
    if scalars:
        out += (f"[{prefix}]\n" if prefix else "") + "\n".join(scalars) + "\n\n"
    for k, v in tables:
        if k.startswith("["):
            name = f"{prefix}.{k[1:-1]}" if prefix else k[1:-1]
            out += f"[[{name}]]\n" + "".join(f"{a} = {_value(b)}\n" for a, b in v.items()) + "\n"
        else:
            out += _toml(v, f"{prefix}.{k}" if prefix else k)
    return out


def _value(v) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return repr(v)


def _diff(a, b, point="tip") -> float:
    """max |a - b| / peak |b| of a point's elastic displacement at a's samples."""
    return elastic_difference(a, b, point)


def _torque_diff(a, b, j=0) -> float:
    return torque_difference(a, b, j)


def _peak(r, point="tip") -> float:
    return float(np.linalg.norm(r.elastic[point], axis=1).max())


# -- the engine model against closed forms -----------------------------------------------


@pytest.mark.parametrize("theory", ["euler-bernoulli", "timoshenko"])
def test_static_tip_load_matches_beam_theory(tmp_path, theory):
    # A 1 m steel cantilever (0.1 m square, first mode 80 Hz) under a tip force ramped over
    # 0.5 s (40 periods: residual vibration < 0.8 % of the static deflection) and held; the
    # mean over 32 periods of the hold is the static deflection (averaging error < 1e-4),
    # P L^3 / (3 EI) (Euler-Bernoulli) plus P L / (k G A) (Timoshenko; Timoshenko & Gere,
    # Mechanics of Materials, Sec. 10.10). Meshed finely (8 engine elements per FE element,
    # 64 per beam): the linear geometrically exact element is too stiff by about 1 / (4 n^2)
    # (measured: -3.9e-3, -9.8e-4, -2.4e-4, -6e-5 at n = 8, 16, 32, 64). Tolerance 4e-4: the
    # "shear-rigid" Euler-Bernoulli beam keeps 3 / RIGID_SHEAR = 3e-4 of its bending
    # flexibility as shear, plus that 6e-5.
    P = 1000.0
    d = {"scenario": {"name": "static tip load"},
         "base": {"type": "clamped", "planar": True},
         "analysis": {"modes": 2},
         "bodies": {"B": beam_table(elements=8, theory=theory, shear_factor=5 / 6)},
         "joints": {"root": {"type": "fixed", "parent": "base", "child": "B"}},
         "points": {"tip": {"body": "B", "at": [1.0, 0.0, 0.0]}},
         "loads": {"push": {"point": "tip", "type": "force", "direction": [0.0, 1.0, 0.0],
                            "profile": {"type": "ramp", "peak": P, "rise_time": 0.5,
                                        "after": "hold"}}},
         "slew": {"duration": 1.0, "loads": ["push"]}}
    path = tmp_path / "static.toml"
    path.write_text(_toml(d))
    r = run_slew(load_scenario(path), "exudyn", **QUIET, engine_options={"split": 8})
    hold = r.t >= 0.6
    got = r.elastic["tip"][hold, 1].mean()
    E, nu, A, I = 2.0e11, 0.3, 0.01, 0.01**2 / 12
    want = P / (3 * E * I)
    if theory == "timoshenko":
        want += P / (5 / 6 * E / (2 * (1 + nu)) * A)
    assert got == pytest.approx(want, rel=4e-4)


def test_spatial_static_loads_match_beam_theory(tmp_path):
    # The 3D model: a 1 m steel cantilever with unequal bending stiffnesses (I_z = 4 I_y, so
    # that a swapped axis shows) and a light rigid lever at the tip, loads ramped over 0.5 s
    # and held (as above). One run with a tip force in y and one in z: w_y = P_y L^3 /
    # (3 E I_z), w_z = P_z L^3 / (3 E I_y); tolerance 4e-4 as above (shear-rigid remainder
    # 3e-4 and the element's 6e-5 at 64 per beam; achieved 2.4e-4 and 2.6e-4). One run with
    # a tip moment about the beam's axis alone: theta = T L / (G J), read from the lever's end
    # 0.5 m off the axis (its y motion against the tip's is -0.5 sin(theta)), so node
    # rotations are checked as well as positions. Exact for the linear element under a
    # uniform torque (achieved 2e-7); tolerance 1e-5. Alone, because combined with the two
    # bending rotations the lever's y picks up their product (5.6e-9 m, 6e-4 of the twist's
    # 9.3e-6 m), and small, because a geometrically exact beam under an end torque couples
    # twist and bending by ~ T / T_cr (Greenhill, T_cr ~ pi EI / 2L = 2.6e6 N m here).
    E, nu, I, J = 2.0e11, 0.3, 0.01**2 / 12, 1.4e-5
    ramp = {"type": "ramp", "rise_time": 0.5, "after": "hold"}
    loads = {"py": {"point": "tip", "type": "force", "direction": [0.0, 1.0, 0.0],
                    "profile": dict(ramp, peak=1000.0)},
             "pz": {"point": "tip", "type": "force", "direction": [0.0, 0.0, 1.0],
                    "profile": dict(ramp, peak=500.0)},
             "twist": {"point": "tip", "type": "moment", "direction": [1.0, 0.0, 0.0],
                       "profile": dict(ramp, peak=20.0)}}

    def held(names):
        d = {"scenario": {"name": "spatial static loads"},
             "base": {"type": "clamped", "planar": False},
             "analysis": {"modes": 2},
             "bodies": {"B": beam_table(elements=8, iz=4 * I, torsion_constant=J),
                        "lever": {"type": "rigid", "mass": 0.1,
                                  "inertia": [1e-4, 1e-4, 1e-4]}},
             "joints": {"root": {"type": "fixed", "parent": "base", "child": "B"},
                        "weld": {"type": "fixed", "parent": "B", "child": "lever",
                                 "at": [1.0, 0.0, 0.0]}},
             "points": {"tip": {"body": "B", "at": [1.0, 0.0, 0.0]},
                        "lever_end": {"body": "lever", "at": [0.0, 0.0, 0.5]}},
             "loads": loads, "slew": {"duration": 1.0, "loads": names}}
        path = tmp_path / f"static3d_{len(names)}.toml"
        path.write_text(_toml(d))
        r = run_slew(load_scenario(path), "exudyn", **QUIET, engine_options={"split": 8})
        hold = r.t >= 0.6
        return r.elastic["tip"][hold].mean(axis=0), r.elastic["lever_end"][hold].mean(axis=0)

    tip, _ = held(["py", "pz"])
    assert tip[1] == pytest.approx(1000.0 / (3 * E * 4 * I), rel=4e-4)
    assert tip[2] == pytest.approx(500.0 / (3 * E * I), rel=4e-4)
    tip, lever = held(["twist"])
    G = E / (2 * (1 + nu))
    assert -(lever[1] - tip[1]) / 0.5 == pytest.approx(np.sin(20.0 / (G * J)), rel=1e-5)


@pytest.mark.parametrize("planar", [True, False])
def test_rigid_slew_torque_matches_inertia(tmp_path, planar):
    # A stiff beam (first mode 58 Hz with its payload) and a rigid payload (centre of mass
    # 0.05 m beyond the tip) turned by a joint at the base, 90 deg in 2 s: the drive's torque
    # is the rigid I_O alpha(t), I_O = rho A L^3 / 3 + rho I L + m (L + c)^2 + I_c (rotary
    # inertia of the Rayleigh section included). The cycloid's jerk at the start rings the
    # beam at 58 Hz (0.9 % of the peak torque, ~ I J_0 / omega_1); a 0.2 s running mean of
    # both sides removes that ringing (12 periods) and nothing of alpha (the same linear
    # filter on both). Achieved 1.6e-4 of the peak; tolerance 3e-4.
    # The 3D model (planar = false) turns the same arm about y instead of z (a pitch joint):
    # the same I_O, through the 3D joint's constraint torque. Achieved 1.6e-4 (planar) and
    # 2.3e-4 (3D) of the peak; tolerance 3e-4 for both.
    rho, A, I, L = 7800.0, 0.01, 0.01**2 / 12, 1.0
    m, c, Ic = 20.0, 0.05, 0.4
    axis = [0.0, 0.0, 1.0] if planar else [0.0, 1.0, 0.0]
    d = {"scenario": {"name": "rigid slew"},
         "base": {"type": "clamped", "planar": planar},
         "analysis": {"modes": 2},
         "bodies": {"B": beam_table(elements=8, theory="rayleigh"),
                    "P": {"type": "rigid", "mass": m, "center_of_mass": [c, 0.0, 0.0],
                          "inertia": [Ic, Ic, Ic]}},
         "joints": {"shoulder": {"type": "revolute", "parent": "base", "child": "B",
                                 "axis": axis, "limits_deg": [-10.0, 100.0]},
                    "wrist": {"type": "fixed", "parent": "B", "child": "P",
                              "at": [1.0, 0.0, 0.0]}},
         "points": {"tip": {"body": "B", "at": [1.0, 0.0, 0.0]}},
         "slew": {"duration": 2.0,
                  "joints": {"shoulder": [{"type": "move", "to_deg": 90.0, "duration": 2.0,
                                           "profile": "cycloidal"}]}}}
    path = tmp_path / "rigid.toml"
    path.write_text(_toml(d))
    r = run_slew(load_scenario(path), "exudyn", **QUIET)
    I_O = rho * A * L**3 / 3 + rho * I * L + m * (L + c) ** 2 + Ic
    want = I_O * r.qdd[:, 0]
    n = int(round(0.2 / np.median(np.diff(r.t))))
    box = np.ones(n) / n
    got_f = np.convolve(r.torque[:, 0], box, mode="valid")
    want_f = np.convolve(want, box, mode="valid")
    assert np.abs(got_f - want_f).max() <= 3e-4 * np.abs(want).max()
    ringing = np.abs(r.torque[:, 0] - want).max() / np.abs(want).max()
    assert 1e-3 < ringing < 0.02  # the elastic beam is there, and small


# -- discretisation -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def unfold_db(tmp_path_factory) -> Path:
    """The shipped L-beam unfold's database, built once for the module. Its fast variant
    and the rate sweep's case 2 are the same beams on the same grid (only the slew's
    durations differ), so the same database serves them."""
    d = tmp_path_factory.mktemp("unfold_db")
    p = Path(shutil.copy(SCENARIOS / "l_beam_unfold.toml", d / "l_beam_unfold.toml"))
    build_database(p, d / "db.h5", workers=2, progress=False)
    return d / "db.h5"


@pytest.fixture(scope="module")
def unfold_runs(tmp_path_factory, unfold_db):
    d = tmp_path_factory.mktemp("unfold_exudyn")
    p = Path(shutil.copy(SCENARIOS / "l_beam_unfold.toml", d / "l_beam_unfold.toml"))
    scen = load_scenario(p)
    sm = run_slew(scen, "system-modes", str(unfold_db), **QUIET)
    ex = run_slew(scen, "exudyn", **QUIET)
    return p, unfold_db, sm, ex


def test_unfold_choice_is_converged(unfold_runs):
    # Issue bound: halving the element length and the step changes the peak by < 0.3 %.
    # Achieved 0.02 % for the peak and 0.18 % of it for the whole history (the linear
    # geometrically exact element converges at second order: 8 -> 16 elements per beam moved
    # the peak by 0.08 %, 16 -> 32 by 0.02 %); bounds 0.1 % and 0.3 %.
    p, _, _, ex = unfold_runs
    scen = load_scenario(p)
    st = build_structure(scen)
    s = ex.attrs["engine_settings"]
    assert "16 elements per body (2 per FE element)" in s
    default = choose_settings(st, 1.0)
    assert default.split == 2
    step = float(np.median(np.diff(ex.t)))
    fine = run_slew(scen, "exudyn", **QUIET,
                    engine_options={"split": 2 * default.split, "step": step / 2})
    assert abs(_peak(fine) / _peak(ex) - 1) < 1e-3
    assert _diff(ex, fine) < 3e-3  # the whole history, not only the peak


@pytest.mark.parametrize("elastic", [False, True])
def test_spatial_engine_matches_the_planar_engine(tmp_path, elastic):
    # The planar unfold built as a 3D model (planar = false: Euler-parameter nodes, 3D beams,
    # generic joints) against the 2D model at the same step: the same physics by two
    # different sets of Exudyn items. Achieved 3.8e-5 (tip) and 9.3e-5 (torque) of the peak
    # at the 3D plan's 12 ms step; with an elastic elbow (2e5 N m/rad, as above: the 3D
    # model's torsional spring about the scripted angle against the 2D model's coordinate
    # spring) 4.0e-5 and 7.8e-5. Bounds 2e-4: the two Newton tolerances (1e-6 and 1e-4).
    text = (SCENARIOS / "l_beam_unfold.toml").read_text()
    if elastic:
        old = "limits_deg = [-5.0, 95.0]\n"
        text = text.replace(old, old + "stiffness = 2.0e5\n", 1)
    flat = tmp_path / "flat.toml"
    flat.write_text(text)
    spatial = tmp_path / "spatial.toml"
    spatial.write_text(text.replace("planar = true", "planar = false"))
    r3 = run_slew(load_scenario(spatial), "exudyn", **QUIET)
    assert "3D geometrically exact beams" in r3.attrs["engine_settings"]
    step = float(np.median(np.diff(r3.t)))
    r2 = run_slew(load_scenario(flat), "exudyn", **QUIET, engine_options={"step": step})
    assert _peak(r2) > 5e-3
    assert _diff(r3, r2) <= 2e-4
    assert _torque_diff(r3, r2) <= 2e-4
    assert np.abs(r3.elastic["tip"][:, 2]).max() <= 1e-9  # nothing leaves the plane


@pytest.fixture(scope="module")
def fast_unfold_ex():
    """The engine at its defaults on the shipped fast unfold, run once for the module (its
    convergence and the linear models against it)."""
    return run_slew(load_scenario(SCENARIOS / "l_beam_unfold_fast.toml"), "exudyn", **QUIET)


def test_fast_unfold_choice_is_converged(fast_unfold_ex):
    # The most nonlinear shipped slew (rate ratio 0.3, 2.3 m of tip deflection on a 10 m
    # beam): halving the element length and the step changes the peak by 0.095 % (issue
    # bound 0.3 %) and the history by 0.50 % of the peak, nearly all of it the mesh (the step
    # alone: 0.002 % and 0.013 %). Bounds 0.15 % and 0.7 %. Against the 12.5 % by which
    # system modes miss this slew, the engine's own error is small.
    scen = load_scenario(SCENARIOS / "l_beam_unfold_fast.toml")
    ex = fast_unfold_ex
    step = float(np.median(np.diff(ex.t)))
    fine = run_slew(scen, "exudyn", **QUIET, engine_options={"split": 4, "step": step / 2})
    assert abs(_peak(fine) / _peak(ex) - 1) < 1.5e-3
    assert _diff(ex, fine) < 7e-3


def test_unfold_exudyn_agrees_with_system_modes(unfold_runs):
    # Issue bound: within 0.5 % of the peak on the slow shipped unfold (rate ratio 0.03).
    # Achieved 0.15 % (displacement) and 0.12 % (torque): bounds 0.25 % each.
    _, _, sm, ex = unfold_runs
    assert _peak(ex) > 5e-3  # the unfold does deflect the tip (10 mm)
    assert _diff(sm, ex) <= 2.5e-3
    assert _torque_diff(sm, ex) <= 2.5e-3


def test_elastic_joint_against_system_modes(unfold_runs, tmp_path):
    # The unfold with an elastic elbow (2e5 N m/rad about the scripted angle): the engine's
    # rotational spring against the system modes' joint DOF. Achieved 0.14 % (tip) and
    # 0.15 % (torque) of the peak; bounds 0.25 %. The spring matters: the tip's peak grows by
    # a third against the locked elbow.
    text = (SCENARIOS / "l_beam_unfold.toml").read_text()
    old = "limits_deg = [-5.0, 95.0]\n"
    assert old in text
    p = tmp_path / "elastic.toml"
    p.write_text(text.replace(old, old + "stiffness = 2.0e5\n", 1))
    build_database(p, tmp_path / "db.h5", progress=False)
    scen = load_scenario(p)
    sm = run_slew(scen, "system-modes", str(tmp_path / "db.h5"), **QUIET)
    ex = run_slew(scen, "exudyn", **QUIET)
    assert _diff(sm, ex) <= 2.5e-3
    assert _torque_diff(sm, ex) <= 2.5e-3
    assert _peak(ex) > 1.25 * _peak(unfold_runs[3])


def test_exudyn_results_have_the_common_layout(unfold_runs, tmp_path, capsys):
    # The same datasets as a system-modes file, and the CSV, plots and animation work on it.
    p, db, _, _ = unfold_runs
    out = tmp_path / "ex.h5"
    rc = maneuver_main(["run", str(p), "--method", "exudyn", "-o", str(out), "--csv",
                        str(tmp_path / "csv"), "--plot", str(tmp_path / "plots"), "--html",
                        str(tmp_path / "a.html")])
    assert rc == 0
    text = capsys.readouterr()
    assert "2D geometrically exact beams, 16 elements per body" in text.err
    sm_out = tmp_path / "sm.h5"
    assert maneuver_main(["run", str(p), "--db", str(db), "-o", str(sm_out)]) == 0

    def names(path):
        with h5py.File(path) as f:
            found = []
            f.visit(found.append)
            return {n for n in found if not n.startswith(("monitor/", "viewer/"))}
    assert names(out) == names(sm_out)
    r = read_results(out)
    assert r.attrs["method"] == "exudyn" and r.attrs["engine"].startswith("exudyn ")
    assert (tmp_path / "csv" / "tip.csv").exists()
    assert (tmp_path / "plots" / "outputs.png").exists()
    assert (tmp_path / "a.html").stat().st_size > 1e5
    # The animation's nodes move: the viewer frames carry the engine's deformation.
    with h5py.File(out) as f:
        assert "viewer" in f


# -- the shipped slews ----------------------------------------------------------------------


def _shipped(tmp_path: Path, name: str, ex=None, db: Path | None = None):
    """System modes (on a database built here, or ``db``, one of the same structure and
    grid; the default, complete model) and Exudyn on a shipped scenario (``ex``: that
    engine run, done already)."""
    p = Path(shutil.copy(SCENARIOS / name, tmp_path / name))
    if db is None:
        build_database(p, tmp_path / "db.h5", workers=2, progress=False)
    else:
        (tmp_path / "db.h5").symlink_to(db)
    scen = load_scenario(p)
    sm = run_slew(scen, "system-modes", str(tmp_path / "db.h5"), **QUIET)
    assert sm.attrs["model"] == "complete"
    return sm, ex if ex is not None else run_slew(scen, "exudyn", **QUIET)


def _quasistatic(tmp_path: Path, name: str):
    """The same system-modes run with ``[slew] model = "quasistatic"``, the paper's model
    (after :func:`_shipped`, on its database)."""
    text = (tmp_path / name).read_text().replace("[slew]\n", "[slew]\nmodel = \"quasistatic\"\n",
                                                 1)
    p = tmp_path / f"quasistatic_{name}"
    p.write_text(text)
    return run_slew(load_scenario(p), "system-modes", str(tmp_path / "db.h5"), **QUIET)


def test_fast_unfold_shows_what_the_linear_models_miss(tmp_path, fast_unfold_ex, unfold_db):
    # Rate ratio 0.3, 2.4 m of tip deflection on 10 m: system modes were 12.5 % of the peak
    # from the engine with linear outputs (issue 10 measured 14 % at 2.5 s), the beams'
    # foreshortening; with the second-order kinematics (the default) the quasistatic model
    # is 1.86 % (torque 1.98 %), the complete model (the default) 1.45 % (torque 2.23 %).
    # A band for the quasistatic model, not a bound: the test fails if the engine stopped
    # seeing the nonlinear dynamics left (error too small) or if the model got worse.
    # Bounds about 1.3x for the complete model. The error estimates: 2.2 % (quasistatic)
    # and 1.56 % (complete), both a warning at the 1 % tolerance.
    cm, ex = _shipped(tmp_path, "l_beam_unfold_fast.toml", fast_unfold_ex, unfold_db)
    sm = _quasistatic(tmp_path, "l_beam_unfold_fast.toml")
    err, cerr = _diff(sm, ex), _diff(cm, ex)
    print(f"fast unfold: quasistatic {err:.4%} / {_torque_diff(sm, ex):.4%}, complete "
          f"{cerr:.4%} / {_torque_diff(cm, ex):.4%}, estimates "
          f"{sm.monitor['error_estimate'].max():.4%} {cm.monitor['error_estimate'].max():.4%}")
    assert 0.014 <= err <= 0.024
    assert _torque_diff(sm, ex) <= 0.025
    _estimate_holds(sm, err, factor=True)
    assert cerr <= 0.019
    assert _torque_diff(cm, ex) <= 0.029
    _estimate_holds(cm, cerr, factor=True)


def test_two_link_arm_against_exudyn(tmp_path, two_link_arm):
    # Rate ratio 0.02: system modes 0.16 % of the peak from the engine (complete model, the
    # default), 0.057 % with the quasistatic model; torques 0.24 % / 0.42 % and 0.12 % /
    # 0.12 %. (Floating-frame, the complete model at full order, is 0.18 %: what separates
    # the complete model from the engine here is shared by our linear reference.) It was
    # 3.35 % while the point maps were blended in the base frame across the 30 deg shoulder
    # grid that turns them (a rotating vector blended linearly shrinks by cos(15 deg) at
    # mid-cell), then 0.96 % / 1.01 % with torques of 6.3 %: most of that was the time
    # step, whose period the second mode passed through (now bounded by Nyquist), the rest
    # the multilinear blend across the 10 deg elbow grid (now the cubic stencil). Bounds
    # about 1.3x.
    cm, ex = _shipped(tmp_path, "two_link_arm.toml", db=two_link_arm.with_suffix(".db.h5"))
    sm = _quasistatic(tmp_path, "two_link_arm.toml")
    print(f"two-link arm: quasistatic {_diff(sm, ex):.4%} / {_torque_diff(sm, ex, 0):.4%} / "
          f"{_torque_diff(sm, ex, 1):.4%}, complete {_diff(cm, ex):.4%} / "
          f"{_torque_diff(cm, ex, 0):.4%} / {_torque_diff(cm, ex, 1):.4%}")
    assert _diff(sm, ex) <= 7.5e-4
    assert _torque_diff(sm, ex, 0) <= 1.6e-3
    assert _torque_diff(sm, ex, 1) <= 1.6e-3
    assert _diff(cm, ex) <= 2.1e-3
    assert _torque_diff(cm, ex, 0) <= 3.1e-3
    assert _torque_diff(cm, ex, 1) <= 5.5e-3


@pytest.fixture(scope="module")
def arm3d_runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("arm3d")
    cm, ex = _shipped(d, "arm_3d_slew.toml")
    return _quasistatic(d, "arm_3d_slew.toml"), ex, cm


def test_spatial_arm_against_exudyn(arm3d_runs):
    # The shipped 3D slew (yaw shoulder, pitch elbow, payload off the link's axis; rate
    # ratio 0.014): system modes against the 3D engine. Quasistatic model: achieved 1.01 %
    # (tip) and 1.55 % (elbow point) of the peak, torques 0.38 % (shoulder) and 2.24 %
    # (elbow, whose peak is a third of the shoulder's): the inertial coupling it leaves out.
    # The complete model (the default): 0.17 % and 0.16 %, torques 0.16 % and 0.27 %. Both
    # were 1.13 % / 0.69 % at the tip, with elbow torques of 5.7 % / 4.7 %, before the time
    # step's Nyquist bound and the cubic stencil (multilinear on the 10 deg elbow grid). The
    # shoulder grid costs nothing: it only turns the arm (test_maneuver.py). Bounds about
    # 1.3x the achieved.
    sm, ex, cm = arm3d_runs
    print(f"3D arm: quasistatic {_diff(sm, ex, 'tip'):.4%} {_diff(sm, ex, 'elbow'):.4%} "
          f"{_torque_diff(sm, ex, 0):.4%} {_torque_diff(sm, ex, 1):.4%}; complete "
          f"{_diff(cm, ex, 'tip'):.4%} {_diff(cm, ex, 'elbow'):.4%} "
          f"{_torque_diff(cm, ex, 0):.4%} {_torque_diff(cm, ex, 1):.4%}")
    assert np.abs(ex.elastic["tip"][:, 2]).max() > 0.2 * _peak(ex)  # it leaves the plane
    assert _diff(sm, ex, "tip") <= 0.013
    assert _diff(sm, ex, "elbow") <= 0.020
    assert _torque_diff(sm, ex, 0) <= 0.005
    assert _torque_diff(sm, ex, 1) <= 0.029
    assert _diff(cm, ex, "tip") <= 0.0023
    assert _diff(cm, ex, "elbow") <= 0.0021
    assert _torque_diff(cm, ex, 0) <= 0.0021
    assert _torque_diff(cm, ex, 1) <= 0.0035


def test_spatial_arm_choice_is_converged(arm3d_runs):
    # Halving the element length and the step: the peak moves by 0.017 % (issue bound
    # 0.3 %), the whole history by 0.14 % of the peak; bounds 0.1 % and 0.3 %.
    _, ex, _ = arm3d_runs
    assert "3D geometrically exact beams, 16 elements per body" in ex.attrs["engine_settings"]
    scen = load_scenario(SCENARIOS / "arm_3d_slew.toml")
    step = float(np.median(np.diff(ex.t)))
    fine = run_slew(scen, "exudyn", **QUIET, engine_options={"split": 4, "step": step / 2})
    assert abs(_peak(fine) / _peak(ex) - 1) < 1e-3
    assert _diff(ex, fine) < 3e-3


def test_free_hub_references_against_exudyn(tmp_path):
    # The smallest free-floating case (tests/data/free_hub_beam.toml: a free hub turning one
    # beam 60 deg; the hub turns 40 deg back), all four methods on the same 4 ms grid. Our
    # full-order references were 8.8 % (direct) and 6.8 % (floating-frame) of the peak tip
    # response from the engine, drifting after the slew, while system modes were 0.4 %: the
    # references reported the elastic field with the rigid-body part that their w picks up
    # on a free base. In the mean-axis frame that system modes and the engine's fit use
    # (maneuver/fullorder.py): direct and floating-frame 0.424 % from the engine and 2e-5
    # from each other, system modes 0.353 % from floating-frame and 0.107 % from the engine;
    # torques 0.54 % (references) and 0.13 % (system modes). Part of this is direct's
    # Newmark step: on a 0.8 ms grid system modes are 0.034 % from direct, and both 0.41-0.43 %
    # from the engine, a difference our linear models share. Deterministic; bounds about
    # 1.3x (the references' mutual agreement: 1.5x).
    p = Path(shutil.copy(Path(__file__).parent / "data" / "free_hub_beam.toml",
                         tmp_path / "free_hub_beam.toml"))
    build_database(p, tmp_path / "db.h5", progress=False)
    scen = load_scenario(p)
    r = {m: run_slew(scen, m, str(tmp_path / "db.h5"), **QUIET)
         for m in ("system-modes", "direct", "floating-frame", "exudyn")}
    ex = r["exudyn"]
    assert _diff(r["direct"], ex) <= 0.0055
    assert _diff(r["floating-frame"], ex) <= 0.0055
    assert _diff(r["direct"], r["floating-frame"]) <= 3e-5
    assert _diff(r["system-modes"], r["floating-frame"]) <= 0.0046
    assert _diff(r["system-modes"], ex) <= 0.0014
    assert _torque_diff(r["direct"], ex) <= 0.007
    assert _torque_diff(r["system-modes"], ex) <= 0.0018


def test_spacecraft_free_base_against_exudyn(tmp_path):
    # A free-floating hub: nothing holds the Exudyn model, so its momentum stays zero by
    # itself; the base frame of the elastic outputs is the mean-axis frame. System modes
    # against it: achieved 0.051 % (antenna) and 0.147 % (array tip) of the peak, torques
    # at most 0.09 %; bounds about 1.3x. It was 2.9 % and 1.5 % before the database held
    # the base's angular velocity products with itself and the joint rates (issue 12,
    # ``base_rate_influence``), and 0.33 % / 0.31 % multilinear on the 30 deg grid (before
    # the cubic stencil). The quasistatic model gives the same figures (the slew is slow).
    # The fitted base pose equals the rigid tree's momentum-conserving pose to 8e-5
    # of its motion at most (1e-6 m / 6e-6 rad of 0.07 m / 0.08 rad): the elastic motion
    # carries no momentum in either model. Bound 1.5e-4.
    sm, ex = _shipped(tmp_path, "spacecraft_array_slew.toml")
    qs = _quasistatic(tmp_path, "spacecraft_array_slew.toml")
    print(f"spacecraft: complete {_diff(sm, ex, 'antenna'):.4%} {_diff(sm, ex, 'array_tip'):.4%}"
          f", quasistatic {_diff(qs, ex, 'antenna'):.4%} {_diff(qs, ex, 'array_tip'):.4%}; "
          f"torques {_torque_diff(sm, ex, 0):.4%} {_torque_diff(sm, ex, 1):.4%}")
    assert _diff(sm, ex, "antenna") <= 6.6e-4
    assert _diff(sm, ex, "array_tip") <= 1.9e-3
    assert _torque_diff(sm, ex, 0) <= 1.2e-3
    assert _torque_diff(sm, ex, 1) <= 1.2e-3
    assert _diff(qs, ex, "antenna") <= 6.6e-4
    assert _diff(qs, ex, "array_tip") <= 1.9e-3
    bs, bx = sm.monitor["base_pose"], ex.monitor["base_pose"]
    for k in (0, 1, 5):
        moved = np.abs(bs[:, k]).max()
        assert moved > 0.02
        assert np.abs(np.interp(sm.t, ex.t, bx[:, k]) - bs[:, k]).max() <= 1.5e-4 * moved


# -- the unfold rate sweep --------------------------------------------------------------------

# The engine at SWEEP_ENGINE (tests/unfold_sweep.py): before its default mesh was found not
# converged here, the sweep's figures carried that error (case 3 at 2.5 s read 0.50 %,
# case 2 at 2.5 s 2.78 %, against 0.27 % and 1.57 % now).

# System modes against the engine, max |diff| / peak of the tip: what was achieved
# (docs/exudyn.md) and the bound each test holds, about 1.3x above it.
# With the beams' second-order kinematics in the outputs (the default, modal_db/
# second_order.py) the quasistatic model is within 0.35 % down to T = 5 s (rate ratio
# 0.15) in both cases; at T = 2.5 s the soft case 2 (2.6 m of deflection on 10 m) is
# 2.15 %, the phase of its large free vibration drifting from the engine's (an
# amplitude-dependent frequency: nonlinear dynamics, which no linear model has). With
# linear outputs case 2 is 2.06 % at 5 s and 13.9 % at 2.5 s: the foreshortening the engine
# sees (LINEAR below). All with the cubic stencil (the default) and the time step's Nyquist
# bound (maneuver/run.py).
SWEEP = {  # (case, T): (achieved, bound)
    (2, 40.0): (0.00150, 0.0020), (2, 20.0): (0.00131, 0.0017), (2, 10.0): (0.00269, 0.0035),
    (2, 5.0): (0.00326, 0.0043), (2, 2.5): (0.0215, 0.028),
    (3, 40.0): (0.00030, 0.0004), (3, 20.0): (0.00038, 0.0005), (3, 10.0): (0.00084, 0.0011),
    (3, 5.0): (0.00125, 0.0017), (3, 2.5): (0.00249, 0.0033),
}

# The same quasistatic runs with ``[slew] kinematics = "linear"`` where the deflection is
# large: achieved 2.06 % and 13.9 %; each at least 3x the second-order figure.
LINEAR = {(2, 5.0): 0.0206, (2, 2.5): 0.139}

# The complete model (the default, issue 12) on the same sweep: achieved (tip, max |diff| /
# peak) and bounds about 1.3x. With the basis-motion terms along the elbow's grid axis
# (modal_db.database.basis_rates) it is within 0.35 % down to T = 5 s and 1.57 % at 2.5 s
# (the 3 %), and within 0.025 points of the quasistatic model or better
# everywhere. (Without them case 3 at 2.5 s was 0.85 % against the default engine: the
# centrifugal softening of the motion beam 2 is carried in, which those terms cancel.)
COMPLETE_SWEEP = {
    (2, 40.0): (0.00151, 0.0020), (2, 20.0): (0.00135, 0.0018), (2, 10.0): (0.00287, 0.0037),
    (2, 5.0): (0.00332, 0.0043), (2, 2.5): (0.0157, 0.021),
    (3, 40.0): (0.00030, 0.0004), (3, 20.0): (0.00038, 0.0005), (3, 10.0): (0.00081, 0.0011),
    (3, 5.0): (0.00117, 0.0016), (3, 2.5): (0.00272, 0.0036),
}


def _estimate_holds(run, err: float, factor: bool) -> None:
    """The error estimate's acceptance rules (issue 12): within a factor 2 of the measured
    error wherever that is >= 0.5 % (``factor``), no warning below half the tolerance (1 %),
    a warning above it."""
    est = float(run.monitor["error_estimate"].max())
    warned = bool(run.attrs["warnings"])
    if factor and err >= 0.005:
        assert 0.5 <= est / err <= 2.0, (est, err)
    if err < 0.005:
        assert not warned, (est, err)
    if err > 0.01:
        assert warned and "estimated error" in run.attrs["warnings"], (est, err)


@pytest.fixture(scope="module")
def sweep_dbs(tmp_path_factory, unfold_db):
    d = tmp_path_factory.mktemp("sweep")
    p = unfold_variant(d, 40.0, 3)
    build_database(p, d / "db3.h5", workers=2, progress=False)
    return d, {2: unfold_db, 3: d / "db3.h5"}  # case 2: the shipped beams


@pytest.fixture(scope="module")
def sweep_engine(tmp_path_factory):
    """The engine on a sweep case, ``sweep_engine(case, T, split)``, each run done once for
    the module: the sweep's case 3 at 2.5 s at SWEEP_ENGINE is also its mesh test's."""
    d = tmp_path_factory.mktemp("sweep_engine")
    runs = {}

    def run(case: int, T: float, split: int = SWEEP_ENGINE["split"]):
        if (case, T, split) not in runs:
            scen = load_scenario(unfold_variant(d, T, case))
            runs[case, T, split] = run_slew(scen, "exudyn", **QUIET,
                                            engine_options=dict(SWEEP_ENGINE, split=split))
        return runs[case, T, split]
    return run


@pytest.mark.parametrize("case,T", sorted(SWEEP))
def test_unfold_rate_sweep(sweep_dbs, sweep_engine, case, T):
    d, dbs = sweep_dbs
    scen = load_scenario(unfold_variant(d, T, case))
    ex = sweep_engine(case, T)

    def variant(line: str, tag: str):
        text = scen.path.read_text().replace("[slew]\n", f"[slew]\n{line}\n", 1)
        path = d / f"{tag}_{case}_{T:g}.toml"
        path.write_text(text)
        return run_slew(load_scenario(path), "system-modes", str(dbs[case]), **QUIET)
    # The default, complete model.
    cm = run_slew(scen, "system-modes", str(dbs[case]), **QUIET)
    assert cm.attrs["model"] == "complete"
    cerr = _diff(cm, ex)
    assert cerr <= COMPLETE_SWEEP[(case, T)][1], cerr
    # Its estimate (the kinematic part alone): 1.90 % for 2.76 % at 2.5 s.
    _estimate_holds(cm, cerr, factor=True)
    # The paper's quasistatic model.
    sm = variant('model = "quasistatic"', "quasistatic")
    achieved, bound = SWEEP[(case, T)]
    err = _diff(sm, ex)
    print(f"sweep case {case}, T = {T:g} s: complete {cerr:.4%} (estimate "
          f"{cm.monitor['error_estimate'].max():.4%}), quasistatic {err:.4%} (estimate "
          f"{sm.monitor['error_estimate'].max():.4%})")
    assert err <= bound, err
    if case == 2 and T <= 5.0:
        # The engine sees what the linear dynamics leave out: the error is real, not noise.
        assert err >= 0.7 * achieved
    # The error estimate (issue 12): within a factor 2 wherever the error is >= 0.5 %
    # (achieved 1.15 at case 2, 2.5 s; 1.21 for the complete model), and it warns exactly
    # where the error passes 1 %.
    _estimate_holds(sm, err, factor=True)
    if (case, T) in LINEAR:
        lm = variant('model = "quasistatic"\nkinematics = "linear"', "linear")
        lerr = _diff(lm, ex)
        assert 0.8 * LINEAR[(case, T)] <= lerr <= 1.3 * LINEAR[(case, T)]
        assert lerr >= 3 * err
        _estimate_holds(lm, lerr, factor=True)  # achieved 1.12 and 1.03


assert set(DURATIONS) == {T for _, T in SWEEP}


def test_sweep_engine_mesh_is_converged(sweep_engine):
    # The sweep's hardest case for the engine's mesh (case 3, T = 2.5 s: stiff beams, the
    # fastest unfold): 8 elements per FE element of ours against 16, at the same step, and
    # the default 2 against 16. Achieved 0.006 % (8 against 16 at a quarter of the step;
    # 0.03 % between the two steps at 16) and 0.68 %; bounds 0.1 % and at least 0.4 %: the
    # default is not converged here, which is why the sweep runs the engine at 8.
    runs = {s: sweep_engine(3, 2.5, s) for s in (2, SWEEP_ENGINE["split"], 16)}
    fine, default = _diff(runs[SWEEP_ENGINE["split"]], runs[16]), _diff(runs[2], runs[16])
    print(f"engine mesh at case 3, T = 2.5 s: 8 against 16 {fine:.4%}, 2 against 16 "
          f"{default:.4%}")
    assert fine <= 1e-3
    assert default >= 4e-3



# -- bad input ----------------------------------------------------------------------------


def _status(args) -> int:
    """Exit status of ``maneuver ARGS``: argparse exits, our errors return 2."""
    try:
        return maneuver_main(args)
    except SystemExit as exc:
        return exc.code


@pytest.mark.parametrize("scenario,field", [
    ("lattice_boom_slew.toml", "bodies.boom.type"),  # a lattice
    ("urdf_flexible_arm.toml", "slew"),             # no slew at all
    ("spatial:spacecraft_array_slew.toml", "base.type"),  # a 3D free base
])
def test_unrepresentable_scenarios_are_one_line(tmp_path, capsys, scenario, field):
    src = SCENARIOS / scenario
    if scenario.startswith("spatial:"):  # a shipped scenario made 3D
        src = tmp_path / "s.toml"
        src.write_text((SCENARIOS / scenario[8:]).read_text().replace("planar = true",
                                                                      "planar = false"))
    out = tmp_path / "r.h5"
    assert _status(["run", str(src), "--method", "exudyn", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and field in err and "Traceback" not in err
    assert not out.exists() and not Path(str(out) + ".partial").exists()


@pytest.mark.parametrize("edit,field", [
    (("[slew]\n", "[slew]\ndamping_ratio = 0.02\n"), "slew.damping_ratio"),
    (("[points.tip]\nbody = \"B2\"\nat = [10.0, 0.0, 0.0]",
      "[points.tip]\nbody = \"B2\"\nat = [10.0, 0.5, 0.0]"), "points.tip.at"),
])
def test_features_the_engine_does_not_model_are_one_line(tmp_path, capsys, edit, field):
    text = (SCENARIOS / "l_beam_unfold.toml").read_text()
    assert edit[0] in text
    p = tmp_path / "bad.toml"
    p.write_text(text.replace(edit[0], edit[1], 1))
    out = tmp_path / "r.h5"
    assert _status(["run", str(p), "--method", "exudyn", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and field in err, err
    assert not out.exists()


@pytest.mark.parametrize("opts,name", [
    (["--exudyn-split", "0"], "--exudyn-split"),
    (["--exudyn-split", "1000"], "--exudyn-split"),
    (["--exudyn-step", "-1"], "--exudyn-step"),
    (["--exudyn-step", "nan"], "--exudyn-step"),
    (["--exudyn-step", "inf"], "--exudyn-step"),
    (["--exudyn-step", "0"], "--exudyn-step"),
    (["--exudyn-split", "x"], "--exudyn-split"),
])
def test_bad_engine_options_are_one_line(tmp_path, capsys, opts, name):
    assert _status(["run", str(SCENARIOS / "l_beam_unfold.toml"), "--method", "exudyn",
                    "-o", str(tmp_path / "r.h5")] + opts) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and name in err
    assert not (tmp_path / "r.h5").exists()


def test_engine_options_need_the_engine(tmp_path, capsys):
    assert _status(["run", str(SCENARIOS / "l_beam_unfold.toml"), "--exudyn-split", "2",
                    "-o", str(tmp_path / "r.h5")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--method exudyn" in err


def test_without_exudyn_says_how_to_get_it(tmp_path):
    # Exudyn hidden from the import system: one line naming the extra, exit 2.
    import subprocess
    code = ("import sys; sys.modules['exudyn'] = None; from maneuver.cli import main; "
            f"sys.exit(main(['run', {str(SCENARIOS / 'l_beam_unfold.toml')!r}, '--method', "
            f"'exudyn', '-o', {str(tmp_path / 'r.h5')!r}]))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "pip install" in lines[0] and "exudyn" in lines[0], p.stderr
    assert not (tmp_path / "r.h5").exists()


def test_loads_on_a_free_base_are_refused(tmp_path, capsys):
    text = (SCENARIOS / "spacecraft_array_slew.toml").read_text()
    text = text.replace("[slew]\n", "[slew]\nloads = [\"kick\"]\n", 1)
    text += ("\n[loads.kick]\npoint = \"antenna\"\ntype = \"force\"\ndirection = [0.0, 1.0, 0.0]"
             "\n\n[loads.kick.profile]\ntype = \"ramp\"\npeak = 1.0\nrise_time = 1.0\n")
    p = tmp_path / "sc.toml"
    p.write_text(text)
    assert _status(["run", str(p), "--method", "exudyn", "-o", str(tmp_path / "r.h5")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "loads.kick" in err and "free base" in err, err


# -- maneuver compare ---------------------------------------------------------------------


def _synthetic(path: Path, t: np.ndarray, tip: np.ndarray, torque: np.ndarray, method: str):
    from maneuver.results import SlewResults, write_results
    nt = len(t)
    z = np.zeros((nt, 1))
    write_results(path, SlewResults(
        t=t, joints=("elbow",), q=z, qd=z, qdd=z, eta=np.zeros((nt, 0)),
        elastic={"tip": tip}, total={"tip": tip}, torque=torque, torque_rigid=0 * torque,
        monitor={}, switches=np.zeros((0, 5)), attrs={"method": method}))


def test_compare_reports_a_known_difference(tmp_path, capsys):
    # Reference u = A sin(w t) on a fine grid; the other run A sin(w t) + B cos(w t) on a
    # coarse one whose samples include t = 0, where |B cos| peaks: max |diff| / peak = B / A
    # exactly, whatever the interpolation of the fine reference (error (w h)^2 A / 8 = 2e-7
    # of A at h = 1 ms, far below the 0.001 % printed). Torques likewise, 2 %.
    A, B, w = 2.0, 0.1, 2 * np.pi
    tf, tc = np.linspace(0, 2, 2001), np.linspace(0, 2, 41)

    def tip(t, b):
        return np.column_stack([A * np.sin(w * t) + b * np.cos(w * t), 0 * t, 0 * t])
    _synthetic(tmp_path / "ref.h5", tf, tip(tf, 0.0), 10 * np.sin(w * tf)[:, None], "exudyn")
    _synthetic(tmp_path / "r.h5", tc, tip(tc, B),
               (10 * np.sin(w * tc) + 0.2 * np.cos(w * tc))[:, None], "system-modes")
    assert maneuver_main(["compare", str(tmp_path / "r.h5"), str(tmp_path / "ref.h5")]) == 0
    out = capsys.readouterr().out
    assert "tip: elastic displacement 5.000 % (peak 2 m)" in out
    assert "elbow: joint torque 2.000 % (peak 10 N m)" in out


@pytest.mark.parametrize("content", [None, b"not hdf5 at all", "empty-hdf5"])
def test_compare_refuses_what_is_not_a_results_file(tmp_path, capsys, content):
    good = tmp_path / "good.h5"
    t = np.linspace(0, 1, 11)
    _synthetic(good, t, np.zeros((11, 3)) + 1.0, np.ones((11, 1)), "exudyn")
    bad = tmp_path / "bad.h5"
    if content == "empty-hdf5":
        h5py.File(bad, "w").close()
    elif content is not None:
        bad.write_bytes(content)
    for args in (["compare", str(good), str(bad)], ["compare", str(bad), str(good)]):
        assert _status(args) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and str(bad) in err and "Traceback" not in err



OFFSET_ELBOW = """
[base]
planar = true
[analysis]
modes = 3
[bodies.B1]
type = "beam"
length = 1.0
area = 5.372e-4
iy = 2.199e-7
iz = 2.199e-7
youngs_modulus = 70.0e9
density = 2700.0
elements = 4
[bodies.B2]
type = "beam"
length = 0.8
area = 5.372e-4
iy = 2.199e-7
iz = 2.199e-7
youngs_modulus = 70.0e9
density = 2700.0
elements = 4
[joints.shoulder]
type = "revolute"
parent = "base"
child = "B1"
[joints.elbow]
type = "fixed"
parent = "B1"
child = "B2"
at = [1.0, 0.3, 0.0]
rpy_deg = [0.0, 0.0, 60.0]
[points.tip]
body = "B2"
at = [0.8, 0.0, 0.0]
[database]
modes = 3
[database.joints.shoulder]
from_deg = 0.0
to_deg = 30.0
step_deg = 15.0
[slew]
duration = 0.6
[[slew.joints.shoulder]]
type = "move"
to_deg = 30.0
duration = 0.5
profile = "polynomial-345"
"""


def test_a_joint_beside_the_parent_beam_hangs_on_a_rigid_arm_in_the_engine(tmp_path):
    # Two aluminium tubes (planar), the second fixed 0.3 m beside the first's tip, at 60 deg:
    # the engine carries the joint on a massless rigid body on B1's tip node (the FE model's
    # rigid offset). Achieved: system modes 0.34 % of the peak tip deflection from Exudyn
    # (floating-frame 0.31 %, slower to run); deterministic, so the bound is 1.2x. (The 3D
    # case, the UR5's offset elbow, is tests/test_real_robots.py.)
    p = tmp_path / "offset.toml"
    p.write_text(OFFSET_ELBOW)
    build_database(p, tmp_path / "offset.db.h5", progress=False)
    scen = load_scenario(p)
    sm = run_slew(scen, "system-modes", str(tmp_path / "offset.db.h5"), fps=None)
    ex = run_slew(scen, "exudyn", str(tmp_path / "offset.db.h5"), fps=None)
    assert elastic_difference(sm, ex, "tip") <= 0.0041
    assert np.linalg.norm(ex.elastic["tip"], axis=1).max() > 1e-4  # it did deflect


def _arm_variant(tmp_path: Path, name: str, subs) -> Path:
    text = (SCENARIOS / "two_link_arm.toml").read_text()
    for a, b in subs:
        assert a in text, a
        text = text.replace(a, b)
    p = tmp_path / name
    p.write_text(text)
    return p


def test_arm_payload_at_the_tip_refined_for_the_slew_against_exudyn(tmp_path):
    # The two-link arm with its payload's centre moved 5 cm onto the tip, a variant the
    # shipped files do not hold. On a 30 deg elbow grid the run is 1.4 % from a grid eight
    # times finer (tests/test_grid_estimate.py); --tolerance 0.001 refines the elbow along
    # the slew, and the run lands within 0.15 % of the engine at its converged mesh (8
    # elements per FE element): 0.065 % achieved (0.042 % separates even a 2.5 deg grid from
    # the engine: the beams and the mesh). Its estimate stays below the tolerance.
    p = _arm_variant(tmp_path, "arm.toml", [("center_of_mass = [0.05", "center_of_mass = [0.0"),
                                            ("step_deg = 10.0", "step_deg = 30.0")])
    build_database(p, tmp_path / "db.h5", workers=2, progress=False)
    scen = load_scenario(p)
    sm = run_slew(scen, "system-modes", str(tmp_path / "db.h5"), tolerance=0.001, **QUIET)
    ex = run_slew(scen, "exudyn", **QUIET, engine_options={"split": 8})
    err = _diff(sm, ex)
    print(f"refined ({sm.attrs['refinement']}): {err:.4%} from the engine, estimate "
          f"{sm.monitor['error_estimate'].max():.4%}")
    assert "points added" in sm.attrs["refinement"]
    assert err <= 0.0015
    assert sm.monitor["estimate_grid"].max() <= 0.001


@pytest.mark.slow
def test_two_joints_at_once_complete_model_beside_floating_frame(tmp_path, two_link_arm):
    # The two-link arm moved in 0.5 s, both joints at once (rate ratio 0.15): every rate's
    # gyroscopic term acting on every grid rate's basis motion (the shoulder turns the
    # structure, so its own basis does not move, but its gyroscopic term meets the elbow's).
    # Without that product the complete model was 1.0 point further from the engine than
    # floating-frame (2.99 % against 1.96 %); with it 2.14 %, 0.18 points from
    # floating-frame's own error (bound 0.3 points), and 0.39 % from floating-frame itself
    # (bound 0.5 %). What both linear models still miss, ~2 %, is not in the estimate.
    p = _arm_variant(tmp_path, "fast.toml", [("duration = 4.0", "duration = 0.5"),
                                             ("duration = 6.0", "duration = 2.0")])
    scen = load_scenario(p)
    # The shipped arm's database: only the slew differs, not the structure or the grid.
    cm = run_slew(scen, "system-modes", str(two_link_arm.with_suffix(".db.h5")), **QUIET)
    ff = run_slew(scen, "floating-frame", **QUIET)
    ex = run_slew(scen, "exudyn", **QUIET, engine_options={"split": 8})
    cerr, ferr = _diff(cm, ex), _diff(ff, ex)
    print(f"two joints in 0.5 s: complete {cerr:.4%}, floating-frame {ferr:.4%} from the "
          f"engine; complete from floating-frame {_diff(cm, ff):.4%}")
    assert abs(cerr - ferr) <= 0.003
    assert _diff(cm, ff) <= 0.005
