"""Slew simulation: the system-modes integrator against closed forms, an adiabatic invariant,
the full-order references, and bad input."""

from __future__ import annotations

import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest
from conftest import SCENARIOS

from maneuver.cli import main as maneuver_main
from maneuver.fullorder import integrate_full_order
from maneuver.results import read_results
from maneuver.scenario import load_scenario
from maneuver.slew import slew_for
from maneuver.system_modes import integrate_system_modes
from modal_db.build import build_database
from modal_db.database import open_database
from modal_db.structure import build_structure


def _toml_value(v):
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


def _with(path: Path, dest: Path, grid_step: float | None = None, **slew_move) -> Path:
    """A copy of a shipped scenario with another grid step or slew move."""
    text = path.read_text()
    if grid_step is not None:
        text = text.replace("step_deg = 5.0", f"step_deg = {grid_step}")
    head, sep, slew = text.partition("[[slew.joints.elbow]]")
    for k, v in slew_move.items():  # in the slew's move only (the grid has a to_deg too)
        old = tomllib.loads(text)["slew"]["joints"]["elbow"][0][k]
        slew = slew.replace(f"{k} = {_toml_value(old)}", f"{k} = {_toml_value(v)}", 1)
    text = head + sep + slew
    dest.write_text(text)
    return dest


@pytest.fixture(scope="module")
def unfold(tmp_path_factory):
    d = tmp_path_factory.mktemp("unfold")
    p = shutil.copy(SCENARIOS / "l_beam_unfold.toml", d / "l_beam_unfold.toml")
    # In this process (the default for a build this small: 18 nodes x 19 points): a pool of
    # two would spend ~1.5 s of CPU starting its workers for 0.3 s of solves, and its file is
    # the same (a chain's result depends on the chain alone, modal_db/build.py).
    build_database(p, d / "db.h5", progress=False)
    return Path(p), d / "db.h5"


def _run(scen, db, dt, transfer="interpolate", methods=("floating-frame",), cubic=False):
    slew = slew_for(scen)
    t = np.arange(0.0, slew.duration + dt / 2, dt)
    q, v, a = slew(t)
    sm = integrate_system_modes(db, t, q, v, a, np.zeros((len(t), len(db.load_names))),
                                transfer=transfer, cubic=cubic)
    st = build_structure(scen)
    full = {m: integrate_full_order(st, t, q, v, a, [], m, ("tip",), torques=False)
            for m in methods}
    return t, sm, full


def test_slow_unfold_system_modes_against_floating_frame(unfold):
    # Tip elastic displacement against the floating-frame reference: 0.34 % of the peak
    # (docs/slew-simulation.md; the bound was 2 %). Deterministic: what the figure
    # holds is the quasistatic assumption, the 5 deg grid and 6 modes, not noise, so the bound
    # sits 1.2x above it. dt = 0.02 s puts 75 steps in the first period, so Newmark's period
    # error in the reference (~(w dt)^2 / 12 per radian) stays near 0.1 % over the record.
    # The "project" transfer (switch at cell midpoints, eta+ = C^T eta-) is
    # docs/slew-simulation.md's 4.5 %: thirteen times worse than interpolation.
    path, dbp = unfold
    scen = load_scenario(path)
    db = open_database(dbp, scen)
    t, sm, full = _run(scen, db, 0.02)
    y = full["floating-frame"].elastic["tip"]
    peak = np.abs(y).max()
    err = np.abs(sm.elastic["tip"] - y).max() / peak
    assert 0.0025 < err <= 0.0041, err
    slew = slew_for(scen)
    q, v, a = slew(t)
    proj = integrate_system_modes(db, t, q, v, a, np.zeros((len(t), len(db.load_names))),
                                  transfer="project")
    err_p = np.abs(proj.elastic["tip"] - y).max() / peak
    assert 0.040 < err_p < 0.050, err_p
    assert err_p > 10 * err
    assert peak > 5e-3  # 10 mm: the slew does deflect the tip
    assert not sm.warnings  # rate ratio 0.03: the error estimate stays below 1 %
    assert sm.monitor["rate_ratio"].max() == pytest.approx(0.03, abs=0.003)


def test_fast_unfold_the_complete_linear_reference_stays_close(unfold, tmp_path):
    # At a rate ratio of 0.3 the quasistatic system modes stay within 0.62 % of the peak of
    # the floating-frame reference, which adds the Coriolis, centrifugal, Euler and
    # geometric-stiffness terms: in this planar unfold the centrifugal softening and the
    # stiffening nearly cancel (w^2 = w0^2 + (K - 1) W^2, K near 1.19), and the Coriolis
    # force of an in-plane bending velocity is axial, where the beam is stiff. (Without the
    # stiffening the reference was 13.6 % away: the classic failure of linear floating-frame
    # models.) Against the geometrically exact Exudyn run both were ~14 % off with linear
    # outputs at 2.3 m of deflection on a 10 m beam, 1.9 % with the beams' second-order
    # kinematics, which both carry here (tests/test_exudyn.py). The error estimate warns (its
    # kinematic part, the next term after the second order). Against direct (the same
    # quasistatic physics), 0.11 %.
    path, dbp = unfold
    fast = load_scenario(_with(SCENARIOS / "l_beam_unfold_fast.toml",
                               tmp_path / "fast.toml"))
    db = open_database(dbp)  # same structure, same grid
    t, sm, full = _run(fast, db, 0.005, methods=("floating-frame", "direct"))
    y = full["floating-frame"].elastic["tip"]
    e = np.abs(sm.elastic["tip"] - y).max() / np.abs(y).max()
    assert 0.004 < e < 0.0075, e
    assert sm.warnings and sm.monitor["rate_ratio"].max() > 0.1
    yd = full["direct"].elastic["tip"]
    assert np.abs(sm.elastic["tip"] - yd).max() / np.abs(yd).max() < 0.0014
    # What the stiffening contributes: without it the reference is far off.
    st = build_structure(fast)
    slew = slew_for(fast)
    q, v, a = slew(t)
    soft = integrate_full_order(st, t, q, v, a, [], "floating-frame", ("tip",), torques=False,
                                geometric=False).elastic["tip"]
    assert np.abs(sm.elastic["tip"] - soft).max() / np.abs(soft).max() > 0.10


def test_grid_refinement_converges_to_direct(unfold, tmp_path):
    # Multilinear interpolation of the tracked data: error O(h^2) in the grid step h. The
    # order comes from the three grids themselves (Roache's observed order,
    # p = log2 |y10 - y5| / |y5 - y2.5|); against direct integration the differences level off
    # at what grid refinement cannot remove: 6-mode truncation and the reference's own step.
    # The cubic stencil ([slew] interpolation = "cubic", modal_db.database.stencil_many) on
    # the same grids: third order in h on an even grid (Catmull-Rom). Achieved: observed
    # order 3.13, |y10 - y5| 3.3e-4 of the peak against 4.3e-3 multilinear; asserted > 2.5.
    path, shipped = unfold
    ys, yc = [], []
    for h in (10.0, 5.0, 2.5):
        p = _with(path, tmp_path / f"g{h}.toml", grid_step=h)
        db_path = tmp_path / f"g{h}.h5"
        if h == 5.0:  # the shipped grid: the module's database
            assert p.read_text() == path.read_text()
            db_path = shipped
        else:
            build_database(p, db_path, progress=False)
        scen = load_scenario(p)
        db = open_database(db_path, scen)
        t, sm, full = _run(scen, db, 0.02, methods=("direct",) if not ys else ())
        if not ys:
            ref = full["direct"].elastic["tip"]
        ys.append(sm.elastic["tip"])
        yc.append(_run(scen, db, 0.02, methods=(), cubic=True)[1].elastic["tip"])
    peak = np.abs(ref).max()
    to_direct = [np.abs(y - ref).max() / peak for y in ys]
    d1 = np.abs(ys[0] - ys[1]).max() / peak
    d2 = np.abs(ys[1] - ys[2]).max() / peak
    order = np.log2(d1 / d2)
    print(f"\n[grid refinement] max |y_h - y_direct| / peak for h = 10, 5, 2.5 deg: "
          f"{np.round(to_direct, 5)}; |y10 - y5| = {d1:.2e}, |y5 - y2.5| = {d2:.2e}, "
          f"observed order {order:.2f}")
    assert 1.5 < order < 2.5, order
    c1 = np.abs(yc[0] - yc[1]).max() / peak
    c2 = np.abs(yc[1] - yc[2]).max() / peak
    print(f"[grid refinement, cubic] |y10 - y5| = {c1:.2e}, |y5 - y2.5| = {c2:.2e}, observed "
          f"order {np.log2(c1 / c2):.2f}")
    assert np.log2(c1 / c2) > 2.5 and c1 < d1
    # docs/slew-simulation.md: 0.66, 0.35, 0.34 %; the finest grid sits at what truncation leaves.
    assert to_direct[2] <= to_direct[0] and to_direct[2] < 0.004


@pytest.mark.slow
def test_two_link_arm_grid_converged(tmp_path):
    # Issue 12: the shipped two-link arm (30 deg shoulder x 10 deg elbow) against the same
    # slew on a grid four times finer on both axes (7.5 x 2.5 deg), max |diff| / peak of the
    # tip; the issue asks <= 0.3 %. Multilinear it was 0.95 % (one-off, before the time
    # step's Nyquist bound; 0.86 % at a converged step): the elbow changes the shapes, and
    # a rotating shoulder costs nothing since the maps are blended in body axes. With the
    # cubic stencil (the default) achieved 0.037 %, multilinear 0.77 %, over the samples
    # the two runs share: during the move both take the step of the modes the slew excites
    # (2.2 ms, 1,802 common samples), and over the
    # hold after it, where each run's own (longer) step is exact, their common samples;
    # bounds 0.05 % and 1 % (deterministic), and multilinear at least half its figure:
    # the stencil is what makes the difference.
    from maneuver.run import run_slew

    def difference(a, b) -> tuple[float, int]:
        ta, tb = np.round(a.t, 9), np.round(b.t, 9)
        common, ia, ib = np.intersect1d(ta, tb, return_indices=True)
        d = np.abs(a.elastic["tip"][ia] - b.elastic["tip"][ib]).max()
        return float(d / np.linalg.norm(b.elastic["tip"], axis=1).max()), len(common)
    text = (SCENARIOS / "two_link_arm.toml").read_text()
    assert "step_deg = 30.0" in text and "step_deg = 10.0" in text
    runs = {}
    for tag, edit in (("shipped", text), ("fine", text.replace("step_deg = 30.0", "step_deg "
                      "= 7.5").replace("step_deg = 10.0", "step_deg = 2.5"))):
        for interp in ("cubic", "linear"):
            p = tmp_path / f"{tag}_{interp}.toml"
            p.write_text(edit.replace("[slew]\n", f"[slew]\ninterpolation = \"{interp}\"\n", 1))
            db = tmp_path / f"{tag}.h5"
            if not db.exists():
                build_database(p, db, progress=False)
            runs[tag, interp] = run_slew(load_scenario(p), "system-modes", str(db), fps=None,
                                         log=lambda m: None)
    cubic, n = difference(runs["shipped", "cubic"], runs["fine", "cubic"])
    linear, _ = difference(runs["shipped", "linear"], runs["fine", "linear"])
    print(f"two-link arm, shipped grid against 4x finer: cubic {cubic:.4%}, "
          f"multilinear {linear:.4%}, over {n} common samples")
    assert n > 1700  # the whole move (4 s at 2.2 ms, the step of the modes it excites)
    assert cubic <= 5e-4
    assert 0.5 * 0.0077 <= linear <= 0.010


def test_adiabatic_invariant_of_a_free_vibration(tmp_path):
    # A free vibration of mode 1 while the elbow unfolds slowly (case 3: f1 from 2.29 to
    # 1.73 Hz): E / omega stays constant (Landau & Lifshitz, Mechanics, Sec. 49), although E
    # itself falls by about 25 %. The slew's own forcing is kept 1000 times smaller than the
    # initial vibration.
    text = (SCENARIOS / "l_beam_unfold.toml").read_text().replace(
        "youngs_modulus = 2.0e5", "youngs_modulus = 2.0e7").replace(
        "duration = 25.7", "duration = 60.0").replace("duration = 40.0", "duration = 60.0")
    p = tmp_path / "adiabatic.toml"
    p.write_text(text)
    build_database(p, tmp_path / "a.h5", progress=False)
    scen = load_scenario(p)
    db = open_database(tmp_path / "a.h5", scen)
    slew = slew_for(scen)
    t = np.arange(0.0, 60.0, 0.01)
    q, v, a = slew(t)
    eta0 = np.zeros(db.modes)
    eta0[0] = 100.0
    sm = integrate_system_modes(db, t, q, v, a, np.zeros((len(t), len(db.load_names))),
                                eta0=eta0)
    w = sm.omega[:, 0]
    E = 0.5 * (sm.deta[:, 0] ** 2 + (w * sm.eta[:, 0]) ** 2)
    inv = E / w
    assert w[-1] / w[0] < 0.8  # the frequency really changes
    assert np.abs(inv / inv[0] - 1).max() < 0.01
    assert np.abs(E[-1] / E[0] - 1) > 0.15


def test_beam_on_a_hub_under_constant_angular_acceleration(tmp_path):
    # A cantilever of length L on a rigid hub of radius r, the hub spun up at constant
    # alpha: the quasi-static tangential deflection under the inertial load
    # p(x) = rho A alpha (r + x) is, by superposing a uniform and a triangular load
    # (Roark, Table 8.1), w(L) = rho A alpha (r L^4 / 8 + 11 L^5 / 120) / (E I).
    L, r, E, rho, A, I = 2.0, 0.5, 7e10, 2700.0, 1e-3, 2e-7
    alpha = 0.05
    T = 200.0  # accelerate for T/2 at alpha (a rate ramped linearly from rest)
    turn = np.degrees(alpha * (T / 2) ** 2)  # angle covered: alpha (T/2)^2
    text = f"""
[base]
type = "clamped"
planar = true
[bodies.hub]
type = "rigid"
mass = 50.0
inertia = [1.0, 1.0, 5.0]
[bodies.arm]
type = "beam"
length = {L}
area = {A}
iy = {I}
iz = {I}
youngs_modulus = {E}
density = {rho}
elements = 16
[joints.spin]
type = "revolute"
parent = "base"
child = "hub"
limits_deg = [-1.0, {turn + 1.0}]
[joints.mount]
type = "fixed"
parent = "hub"
child = "arm"
at = [{r}, 0.0, 0.0]
[points.tip]
body = "arm"
at = [{L}, 0.0, 0.0]
[database]
modes = 6
[database.joints.spin]
from_deg = 0.0
to_deg = {turn}
count = 5
[slew]
duration = {T / 2}
[[slew.joints.spin]]
type = "rate"
rate_deg_s = {np.degrees(alpha * T / 2)}
duration = {T / 2}
profile = "linear"
"""
    p = tmp_path / "hub.toml"
    p.write_text(text)
    build_database(p, tmp_path / "hub.h5", workers=1, progress=False)
    scen = load_scenario(p)
    db = open_database(tmp_path / "hub.h5", scen)
    slew = slew_for(scen)
    t = np.linspace(0.0, T / 2 - 1e-6, 2001)
    q, v, a = slew(t)
    assert np.allclose(a[:, 0], alpha)
    sm = integrate_system_modes(db, t, q, v, a, np.zeros((len(t), 0)), zeta=0.3)
    # Tangential deflection: the component along the arm's current y axis (the load trails).
    th = q[:, 0]
    u = sm.elastic["tip"]
    w_t = -u[:, 0] * np.sin(th) + u[:, 1] * np.cos(th)
    exact = -rho * A * alpha * (r * L**4 / 8 + 11 * L**5 / 120) / (E * I)
    # 30 % damping has long settled the start-up transient; 6 modes and 16 cubic elements
    # give the static tip deflection to ~1e-4; the centrifugal load is along the arm.
    assert w_t[-1] == pytest.approx(exact, rel=2e-3)


def test_run_command_writes_results_and_reuses_the_database(unfold, tmp_path, capsys):
    path, dbp = unfold
    out = tmp_path / "r.h5"
    assert maneuver_main(["run", str(path), "--db", str(dbp), "-o", str(out), "--csv",
                          str(tmp_path / "csv"), "--plot", str(tmp_path / "plots")]) == 0
    text = capsys.readouterr().out
    assert "peak elastic displacement" in text and "results:" in text
    r = read_results(out)
    assert r.q.shape == (len(r.t), 1) and r.eta.shape[1] == 6
    assert r.elastic["tip"].shape == (len(r.t), 3)
    # Total position = rigid position + elastic: at t = 0 the tip is at (10, 10, 0).
    assert np.allclose(r.total["tip"][0], [10.0, 10.0, 0.0], atol=1e-9)
    assert r.attrs["method"] == "system-modes" and r.attrs["database_hash"]
    assert (tmp_path / "csv" / "tip.csv").exists()
    assert (tmp_path / "plots" / "monitor.png").stat().st_size > 5000
    # The cached database next to the scenario: built on the first run, reused on the next.
    cached = path.with_name(path.stem + ".db.h5")
    if not cached.exists():
        shutil.copy(dbp, cached)
    assert maneuver_main(["run", str(path), "-o", str(out)]) == 0
    assert "reused cached database" in capsys.readouterr().err


def test_slew_leaving_the_grid_is_stopped_before_integrating(unfold, tmp_path, capsys):
    path, dbp = unfold
    bad = _with(path, tmp_path / "beyond.toml", to_deg=-3.0)  # in the limits, off the grid
    out = tmp_path / "r.h5"
    assert maneuver_main(["run", str(bad), "--db", str(dbp), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "slew.joints.elbow" in err and "grid [0, 90] deg" in err and "t = " in err
    assert not out.exists()


def test_database_of_another_structure_is_refused(unfold, tmp_path, capsys):
    path, dbp = unfold
    other = tmp_path / "other.toml"
    other.write_text(path.read_text().replace("youngs_modulus = 2.0e5", "youngs_modulus = 3e5"))
    assert maneuver_main(["run", str(other), "--db", str(dbp), "-o",
                          str(tmp_path / "r.h5")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "another structure" in err


@pytest.mark.slow
def test_a_rigid_turn_is_exact_on_any_grid(tmp_path):
    # Issue 12: a joint that only turns the flexible structure rigidly (nothing flexible on
    # its parent side) must give the same response on a coarse grid as on a fine one. The
    # modes and the modal forcing maps are the same at every angle (scalars, in axes that
    # turn with the structure); only the point maps turn, and they are carried in the
    # point's body axes and turned exactly at q(t). Before that, a base-frame map blended
    # across a 30 deg cell shrank by cos(15 deg) = 0.966 at mid-cell (the 3.4 % by which the
    # two-link arm missed Exudyn). Bound 5e-4 of the peak (the issue's); achieved 1.8e-4 at
    # the tip and the elbow (2026-12-22), and that is the time grid, not the database: a slew
    # samples 10 times per grid cell, so the 30 deg run's modal forcing is sampled 30 times
    # more coarsely. On equal time grids the shoulder's grid costs 1e-9 (the 3D arm, 10
    # against 2.5 deg, the elbow grid the same). The elbow's grid is cut to its one cell next
    # to the held angle (-40 to -30 deg, 2 points for the shipped 7): the slew never leaves
    # -30 deg, the figures are those of the full elbow grid to every printed digit, and the
    # 1 deg build falls from 637 points to 182 (12.3 to 2.9 s of CPU).
    def run(step):
        text = (SCENARIOS / "arm_3d_slew.toml").read_text()
        text = text.replace('step_deg = 10.0\n\n[database.joints.elbow]',
                            f'step_deg = {step}\n\n[database.joints.elbow]')
        assert 'from_deg = -90.0\nto_deg = -30.0' in text
        text = text.replace('from_deg = -90.0\nto_deg = -30.0', 'from_deg = -40.0\nto_deg = -30.0')
        # Only the shoulder moves; the elbow stays on one grid angle.
        text = text.replace('to_deg = -90.0\nduration = 4.0', 'to_deg = -30.0\nduration = 4.0')
        p = tmp_path / f"turn{step}.toml"
        p.write_text(text)
        build_database(p, tmp_path / f"turn{step}.db.h5", progress=False)
        from maneuver.run import run_slew
        return run_slew(load_scenario(p), "system-modes", str(tmp_path / f"turn{step}.db.h5"),
                        log=lambda m: None, fps=None)

    from maneuver.results import elastic_difference
    coarse, fine = run(30.0), run(1.0)
    peak = np.abs(fine.elastic["tip"]).max()
    assert peak > 1e-4  # the turn does deflect the arm (0.3 mm)
    for name in ("tip", "elbow"):
        assert elastic_difference(coarse, fine, name) <= 5e-4
