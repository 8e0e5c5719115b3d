"""Trade studies (issue 15): a family of slews from one database, integrated as a batch.

Checked against what does not come from the batch: the same slews run one by one through
``maneuver run``'s own path (``run_slew``, <= 1e-12), the single-run integrator on whole
histories, the independent engine Exudyn on one slew of the trade curve, and, for the
shortest duration found, single runs on both sides of it.
"""

from __future__ import annotations

import importlib.util
import math
import shutil

import numpy as np
import pytest
from conftest import SCENARIOS

from maneuver.cli import main as maneuver
from maneuver.run import run_slew
from maneuver.scenario import load_scenario
from maneuver.sweep import Limits, check_shortest, find_shortest, measure, prepare, stretched
from maneuver.system_modes import integrate_batch, integrate_system_modes
from maneuver.time_steps import time_grid
from modal_db.build import build_database
from modal_db.kinematics import frame_placements

UNFOLD = SCENARIOS / "l_beam_unfold.toml"
SETTLE = 14.3  # the shipped [slew]'s free vibration after its 25.7 s motion


@pytest.fixture(scope="module")
def unfold(tmp_path_factory):
    """The shipped unfold and a database built for it here (tests build their own)."""
    d = tmp_path_factory.mktemp("sweep")
    path = d / "unfold.toml"
    shutil.copy(UNFOLD, path)
    build_database(path, d / "unfold.db.h5", progress=False)
    return path


def _single(scenario_path, tmp_path, T, profile, method="system-modes"):
    """The slew of duration T with ``profile`` as its own scenario, run by run_slew."""
    T = float(T)
    text = scenario_path.read_text()
    text = text[:text.index("[slew]")] + (
        # The batch carries the quasistatic model (a sweep's default); a run's default is
        # the complete one.
        f'[slew]\nduration = {T + SETTLE!r}\nmodel = "quasistatic"\n\n'
        f'[[slew.joints.elbow]]\ntype = "move"\n'
        f'to_deg = 0.0\nduration = {T!r}\nprofile = "{profile}"\n')
    path = tmp_path / f"single_{profile}_{T:.6g}.toml"
    path.write_text(text)
    return run_slew(load_scenario(path), method,
                    db_path=str(scenario_path.with_suffix(".db.h5")) if method ==
                    "system-modes" else None, fps=None)


def test_batch_equals_the_same_slews_run_one_by_one(unfold, tmp_path):
    sw = prepare(load_scenario(unfold), str(unfold.with_suffix(".db.h5")))
    cases = [("cycloidal", 2.5), ("polynomial-345", 17.3), ("trapezoidal", 60.0),
             ("trapezoidal", 10.0)]
    res = sw.run([(p, T, stretched(sw.slew, T, p, SETTLE)) for p, T in cases])
    for row, (p, T) in enumerate(cases):
        r = _single(unfold, tmp_path, T, p)
        peak, residual, _, torque = measure(r.t, r.elastic, r.torque, T, None)
        # The batch takes each distinct point of the stretched path once (to 2^-46 of the
        # motion's time) and divides by f^2 what a single run multiplies: 1e-13 of the peak
        # achieved, the 1e-12 asked.
        assert abs(res.peak[row, 0] - peak[0]) <= 1e-12 * peak[0]
        assert abs(res.residual[row, 0] - residual[0]) <= 1e-12 * peak[0]
        assert abs(res.torque[row, 0] - torque[0]) <= 1e-12 * torque[0]
    # Not vacuous: the slews differ by orders of magnitude.
    assert res.residual[0, 0] > 100 * res.residual[2, 0] > 0


def test_shaped_batch_equals_single_runs(unfold, tmp_path):
    """Shaped trapezoids: accelerations that jump inside the move (each copy's phases) and
    impulse delays that do not stretch with the move (each duration its own path)."""
    sw = prepare(load_scenario(unfold), str(unfold.with_suffix(".db.h5")))
    tuned = stretched(sw.slew, 25.7, "trapezoidal+zv", SETTLE)
    from maneuver.shaping import tune
    tuned = tune(tuned, sw.st)
    family = [("trapezoidal+zv", T, stretched(tuned, T, "scripted", SETTLE))
              for T in (10.0, 20.0)]
    res = sw.run(family)
    for row, (_, T, slew) in enumerate(family):
        r = run_slew(sw.scen, db_path=str(unfold.with_suffix(".db.h5")), fps=None, slew=slew)
        peak, residual, _, torque = measure(r.t, r.elastic, r.torque, T, None)
        assert abs(res.peak[row, 0] - peak[0]) <= 1e-12 * peak[0]
        assert abs(res.residual[row, 0] - residual[0]) <= 1e-12 * peak[0]
        assert abs(res.torque[row, 0] - torque[0]) <= 1e-12 * torque[0]


def test_batch_histories_equal_the_single_run_integrator(unfold):
    """Whole histories, two slews of different lengths in one batch (the shorter padded)."""
    sw = prepare(load_scenario(unfold), str(unfold.with_suffix(".db.h5")))
    db, st = sw.db, sw.st
    slews = [stretched(sw.slew, T, "cycloidal", SETTLE) for T in (5.0, 30.0)]
    step = float(np.min(np.abs(np.diff(db.axes[0]))))
    grids = [time_grid(s, [], step, None) for s in slews]
    n = max(len(g) for g in grids)
    S, nq = 2, 1
    t = np.zeros((S, n))
    q, v, a = (np.zeros((S, n, nq)) for _ in range(3))
    for r, (g, s) in enumerate(zip(grids, slews)):
        m = len(g)
        t[r, :m] = g
        t[r, m:] = g[-1] + np.arange(1, n - m + 1)
        q[r, :m], v[r, :m], a[r, :m] = s(g)
        q[r, m:] = q[r, m - 1]
    fids = [st.tree.point_frames[p] for p in db.point_names]
    R_grid = frame_placements(st.tree, db.q, fids)[1]
    R_t = frame_placements(st.tree, q.reshape(-1, nq), fids)[1].reshape(S, n, -1, 3, 3)
    values = np.zeros((S, n, len(db.load_names)))
    batch = integrate_batch(db, t, q, v, a, values, [len(g) for g in grids],
                            frames=(R_grid, R_t))
    assert min(len(g) for g in grids) < n  # padding exercised
    for r, g in enumerate(grids):
        m = len(g)
        one = integrate_system_modes(db, g, q[r, :m], v[r, :m], a[r, :m], values[r, :m],
                                     frames=(R_grid, R_t[r, :m]))
        for x, y in ((batch.eta[r, :m], one.eta), (batch.elastic["tip"][r, :m],
                                                    one.elastic["tip"]),
                     (batch.elastic_torque[r, :m], one.elastic_torque)):
            assert np.abs(x - y).max() <= 1e-12 * np.abs(y).max()


def test_trade_curve_against_exudyn_where_the_model_holds(unfold, tmp_path):
    """The shipped trade curve (50 durations from 2.5 to 60 s, three profiles); at T = 20 s
    (rate ratio 0.04, inside the monitor's 0.1) the residual vibration and the peak of the
    cycloidal slew against the independent engine. The issue's acceptance bound is 2 % of
    the peak; achieved: residual 0.09 % of the peak (1.3 % of itself), peak 0.005 %, torque
    0.04 %; the bounds sit 2-3x above, room for Exudyn's step and mesh choice."""
    pytest.importorskip("exudyn")
    sw = prepare(load_scenario(unfold), str(unfold.with_suffix(".db.h5")))
    res = sw.run()
    assert len(res.duration) == 150 and res.duration.min() == 2.5 and res.duration.max() == 60
    assert set(res.profile) == {"cycloidal", "polynomial-345", "trapezoidal"}
    T = 20.0
    row = sw.run([("cycloidal", T, stretched(sw.slew, T, "cycloidal", SETTLE))])
    assert row.rate_ratio[0] < 0.1
    ex = _single(unfold, tmp_path, T, "cycloidal", "exudyn")
    peak, residual, _, torque = measure(ex.t, ex.elastic, ex.torque, T, None)
    assert abs(row.residual[0, 0] - residual[0]) <= 0.003 * peak[0]
    assert abs(row.peak[0, 0] - peak[0]) <= 0.0002 * peak[0]
    assert abs(row.torque[0, 0] - torque[0]) <= 0.001 * torque[0]
    # The residual is a real signal here, not the round-off of a vanishing one.
    assert residual[0] > 0.05 * peak[0]


def test_find_shortest_meets_the_limit_and_five_percent_less_does_not(unfold, tmp_path):
    sw = prepare(load_scenario(unfold), str(unfold.with_suffix(".db.h5")))
    res = sw.run()
    limit = 1e-3
    out = find_shortest(sw, res, Limits("tip", residual=limit))
    by = {s.profile: s for s in out}
    assert by["trapezoidal"].duration is None  # its residual stays above 1 mm to 60 s
    for prof in ("cycloidal", "polynomial-345"):
        T = by[prof].duration
        assert T is not None and by[prof].failing < T
        for TT, ok in ((T, True), (0.95 * T, False)):
            r = _single(unfold, tmp_path, TT, prof)
            residual = measure(r.t, r.elastic, r.torque, TT, None)
            assert (residual[1][0] <= limit) == ok, (prof, TT, residual)
            if ok:
                ours = residual
    # The answer checked by the independent engine, as `--find-shortest` reports it: it
    # meets the limit too, its residual within 0.4 % of the peak of ours and its peak within
    # 0.1 % (achieved 0.19 % and 0.03 %: the model holds at this rate, ratio 0.04).
    if importlib.util.find_spec("exudyn") is None:
        return
    checked = check_shortest(sw, by["polynomial-345"], Limits("tip", residual=limit), "exudyn")
    method, res_ex, peak_ex, _ = checked.check
    assert method == "exudyn" and res_ex <= limit
    assert abs(res_ex - ours[1][0]) <= 0.004 * peak_ex
    assert abs(peak_ex - ours[0][0]) <= 0.001 * peak_ex


def test_sweep_command_writes_table_and_plot(unfold, tmp_path, capsys):
    out = tmp_path / "sw"
    assert maneuver(["sweep", str(unfold), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "150 slews" in text
    rows = (out / "sweep.csv").read_text().splitlines()
    assert len(rows) == 151 and rows[0].startswith("profile,duration_s,tip_peak_m")
    assert (out / "sweep.png").stat().st_size > 10_000
    import h5py
    with h5py.File(out / "sweep.h5") as f:
        assert f["tip_residual_m"].shape == (150,)
        assert math.isclose(float(f["duration_s"][0]), 2.5)


def test_stretched_paths_equal_single_runs(unfold, tmp_path):
    """A scripted path (a spline whose peak rate is not at a midpoint) stretched to several
    durations: one group in the batch, each member on the grid its single run takes."""
    text = unfold.read_text().replace(
        'type = "move"\nto_deg = 0.0\nduration = 25.7\nprofile = "cycloidal"',
        'type = "path"\nt = [10.0, 25.7]\ndeg = [60.0, 0.0]')
    path = tmp_path / "path.toml"
    path.write_text(text)
    shutil.copy(unfold.with_suffix(".db.h5"), tmp_path / "path.db.h5")
    sw = prepare(load_scenario(path), str(tmp_path / "path.db.h5"))
    family = sw.family([8.0, 20.0, 33.0], "scripted")
    res = sw.run(family)
    for row, (_, T, slew) in enumerate(family):
        r = run_slew(sw.scen, db_path=str(tmp_path / "path.db.h5"), fps=None, slew=slew)
        peak, residual, _, torque = measure(r.t, r.elastic, r.torque, T, None)
        assert abs(res.peak[row, 0] - peak[0]) <= 1e-12 * peak[0]
        assert abs(res.residual[row, 0] - residual[0]) <= 1e-12 * peak[0]
        assert abs(res.torque[row, 0] - torque[0]) <= 1e-12 * torque[0]


def test_free_base_sweep_equals_single_runs(tmp_path):
    """The spacecraft's free hub: its momentum-conserving motion scales with the joints'
    (twist 1/f, acceleration 1/f^2), so the family shares its kinematics too."""
    path = tmp_path / "craft.toml"
    path.write_text((SCENARIOS / "spacecraft_array_slew.toml").read_text()
                    + '\n[sweep]\ndurations = [20.0, 60.0]\nprofiles = ["cycloidal", '
                      '"trapezoidal"]\n')
    build_database(path, tmp_path / "craft.db.h5", progress=False)
    sw = prepare(load_scenario(path), str(tmp_path / "craft.db.h5"))
    family = sw.family()
    res = sw.run(family)
    for row, (_, T, slew) in enumerate(family):
        r = run_slew(sw.scen, db_path=str(tmp_path / "craft.db.h5"), fps=None, slew=slew)
        peak, residual, _, torque = measure(r.t, {p: r.elastic[p] for p in res.points},
                                            r.torque, T, None)
        assert abs(res.peak[row, 0] - peak[0]) <= 1e-12 * peak[0]
        assert abs(res.residual[row, 0] - residual[0]) <= 1e-12 * peak[0]
        assert np.all(np.abs(res.torque[row] - torque) <= 1e-12 * torque)


def test_loads_and_their_scale_in_a_batch(unfold, tmp_path):
    """The slew's loads act in every member (the impulse's jumps on samples, the ramp's
    kink), times [sweep] load_scale: the batch with load_scale = 2 equals single runs of
    the same slews with the impulse and the ramp doubled in their own tables."""
    text = unfold.read_text().replace("[slew]\nduration = 40.0",
                                      '[slew]\nduration = 40.0\nloads = ["impulse", "ramp"]')
    scaled = tmp_path / "loaded.toml"
    scaled.write_text(text.replace("band = 0.001", "band = 0.001\nload_scale = 2.0"))
    doubled = tmp_path / "doubled.toml"
    doubled.write_text(text.replace("impulse = 5.0", "impulse = 10.0")
                       .replace("peak = 50.0", "peak = 100.0"))
    for p in (scaled, doubled):
        shutil.copy(unfold.with_suffix(".db.h5"), p.with_suffix(".db.h5"))
    sw = prepare(load_scenario(scaled), str(scaled.with_suffix(".db.h5")))
    family = sw.family([10.0, 25.7], "trapezoidal")
    res = sw.run(family)
    single = load_scenario(doubled)
    for row, (_, T, slew) in enumerate(family):
        r = run_slew(single, db_path=str(doubled.with_suffix(".db.h5")), fps=None, slew=slew)
        peak, residual, _, torque = measure(r.t, r.elastic, r.torque, T, None)
        assert abs(res.peak[row, 0] - peak[0]) <= 1e-12 * peak[0]
        assert abs(res.residual[row, 0] - residual[0]) <= 1e-12 * peak[0]
        assert abs(res.torque[row, 0] - torque[0]) <= 1e-12 * torque[0]
    # Not vacuous: the loads change the response (the ramp's 100 N holds after 2 s).
    bare = prepare(load_scenario(unfold), str(unfold.with_suffix(".db.h5")))
    assert abs(bare.run(bare.family([10.0], "trapezoidal")).residual[0, 0]
               - res.residual[0, 0]) > 0.01 * res.peak[0, 0]
