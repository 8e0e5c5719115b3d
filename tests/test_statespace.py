"""The database as a plant (issue 14, item 3): state space at a configuration, the LPV
family over the grid, and the files a control engineer opens.

Checked against what does not come from the plant's own code: its poles against the
database's frequencies and damping (the closed form -zeta omega +- i omega_d), and its
response, integrated by python-control's ``forced_response``, against ``maneuver run``'s
system-modes slew with the joints held and the same load history.
"""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest
from conftest import SCENARIOS

from maneuver.run import run_slew
from maneuver.scenario import load_scenario
from modal_db.build import build_database
from modal_db.cli import main as modal_db
from modal_db.database import open_database
from modal_db.statespace import lpv, plant_at, to_control

ZETA = 0.02
# The unfold held at its L (90 deg, a grid point) for 12 s while the paper's ramp (50 N in
# 2 s, then held) acts at the tip, with 2 % modal damping. Linear outputs: the plant is the
# linear model (its C holds the point maps; the beams' second-order kinematics, 0.6 % of the
# peak here, are a quadratic output no state-space model has). The quasistatic model: the
# complete one (the default) adds the load's geometric stiffness, a product of input and
# state (bilinear, 7e-6 of the peak here) that no LTI plant holds.
HELD = """
[slew]
duration = 12.0
damping_ratio = 0.02
loads = ["ramp"]
kinematics = "linear"
model = "quasistatic"

[[slew.joints.elbow]]
type = "hold"
duration = 12.0
"""


@pytest.fixture(scope="module")
def held(tmp_path_factory):
    d = tmp_path_factory.mktemp("plant")
    text = (SCENARIOS / "l_beam_unfold.toml").read_text()
    path = d / "held.toml"
    path.write_text(text[:text.index("[slew]")] + HELD)
    build_database(path, d / "held.db.h5", progress=False)
    scen = load_scenario(path)
    return scen, open_database(d / "held.db.h5", scen)


def test_poles_are_the_database_frequencies_and_damping(held):
    scen, db = held
    for p in (0, 7, len(db.q) - 1):
        model = plant_at(db, db.q[p], ZETA, ("elbow",), free=False)
        w = db.data["omega"][p]
        expected = np.concatenate([-ZETA * w + 1j * w * math.sqrt(1 - ZETA**2),
                                   -ZETA * w - 1j * w * math.sqrt(1 - ZETA**2)])
        poles = np.linalg.eigvals(model.A)
        # Eigenvalues of a 12 x 12 block matrix: round-off 1e-15 of the largest.
        for z in expected:
            assert np.min(np.abs(poles - z)) <= 1e-12 * np.abs(expected).max()


def test_forced_response_reproduces_the_run(held):
    """python-control's forced_response of the plant at 90 deg against `maneuver run` on
    the same samples. Both are exact for an input linear between samples, as the ramp is
    (its kink at 2 s is a sample): the acceptance bound is 0.1 % of the peak; achieved
    7e-15 of the peak (tip) and 5e-14 (torque): both are one exact solution, so the bounds
    are 1e-10. (A rectangular impulse would not do: python-control reads its jumps as
    linear across a step and loses 5 % of a 10-step impulse, which the run, taking left
    limits, does not.)"""
    control = pytest.importorskip("control")
    scen, db = held
    r = run_slew(scen, db_path=str(db.path), fps=None)
    model = plant_at(db, np.array([math.pi / 2]), ZETA, ("elbow",), free=False)
    sys = to_control(model)
    u = np.zeros((len(model.inputs), len(r.t)))
    prof = scen.profiles["ramp"]
    u[model.inputs.index("ramp (load profile unit)")] = prof.value(r.t)
    # python-control wants equally spaced times; the run's grid is uniform between its
    # breakpoints (the ramp's end): piece by piece, the state carried across.
    dt = np.diff(r.t)
    cuts = [0] + [i for i in range(1, len(dt)) if abs(dt[i] - dt[i - 1]) > 1e-9 * dt[i]]
    cuts.append(len(r.t) - 1)
    y = np.zeros((len(model.outputs), len(r.t)))
    x0 = np.zeros(model.A.shape[0])
    for a, b in zip(cuts[:-1], cuts[1:]):
        resp = control.forced_response(sys, T=r.t[a:b + 1], U=u[:, a:b + 1],
                                       initial_state=x0, return_states=True)
        y[:, a:b + 1] = np.asarray(resp.outputs)
        x0 = np.asarray(resp.states)[:, -1]
    assert len(cuts) > 2  # more than one piece: the carrying is exercised
    names = [n.split(" (")[0].replace(".", "_") for n in model.outputs]
    tip = np.stack([y[names.index(f"tip_u_{c}")] for c in "xyz"], axis=1)
    peak = np.abs(r.elastic["tip"]).max()
    assert peak > 1e-3  # a real response
    assert np.abs(tip - r.elastic["tip"]).max() <= 1e-10 * peak
    tau = y[names.index("elbow_tau_elastic")]
    tau_run = (r.torque - r.torque_rigid)[:, 0]
    assert np.abs(tau - tau_run).max() <= 1e-10 * np.abs(tau_run).max()


def test_lpv_family_is_the_plant_of_every_grid_point(held):
    scen, db = held
    fam = lpv(db, ZETA, ("elbow",), free=False)
    assert fam["A"].shape == (len(db.q), 2 * db.modes, 2 * db.modes)
    for p in (0, 9, len(db.q) - 1):
        one = plant_at(db, db.q[p], ZETA, ("elbow",), free=False)
        for m in "ABCD":
            assert np.allclose(fam[m][p], getattr(one, m), rtol=0, atol=1e-12 *
                               max(1.0, np.abs(getattr(one, m)).max()))
    # Tracked modes: the family's frequencies are continuous along the grid (the slew's
    # first mode goes from 0.672 to 0.648 Hz without a jump).
    f1 = fam["omega"][:, 0] / (2 * math.pi)
    assert np.abs(np.diff(f1)).max() < 0.01


@pytest.mark.parametrize("fmt", ["npz", "mat", "json"])
def test_export_files_open_with_named_variables(held, tmp_path, capsys, fmt):
    scen, db = held
    shutil.copy(db.path, tmp_path / "db.h5")
    out = tmp_path / f"plant.{fmt}"
    assert modal_db(["export", str(tmp_path / "db.h5"), str(scen.path), "--at", "elbow=45",
                     "--format", fmt, "-o", str(out)]) == 0
    assert "12 states" in capsys.readouterr().out
    if fmt == "npz":
        d = dict(np.load(out))
    elif fmt == "mat":
        from scipy.io import loadmat
        d = loadmat(out)
    else:
        import json
        d = json.loads(out.read_text())
    A = np.asarray(d["A"], float)
    model = plant_at(db, np.array([math.radians(45)]), ZETA, ("elbow",), free=False)
    assert np.allclose(A, model.A, rtol=0, atol=1e-12 * np.abs(model.A).max())
    assert float(np.squeeze(d["zeta"])) == ZETA  # from the scenario's [slew]
    lpv_out = tmp_path / f"lpv.{fmt}"
    assert modal_db(["export", str(tmp_path / "db.h5"), str(scen.path), "--format", fmt,
                     "-o", str(lpv_out)]) == 0
    assert lpv_out.exists() and not list(tmp_path.glob("*.partial"))


@pytest.mark.parametrize("argv,field", [
    (["--at", "elbow=120"], "--at"),
    (["--at", "wrist=10"], "--at"),
    (["--at", "elbow"], "--at"),
    (["--damping", "1.5"], "--damping"),
    (["--damping", "nan"], "--damping"),
])
def test_bad_export_options(held, tmp_path, capfd, argv, field):
    scen, db = held
    out = tmp_path / "x.npz"
    assert modal_db(["export", str(db.path), str(scen.path), "-o", str(out)] + argv) == 2
    err = capfd.readouterr().err
    assert field in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def test_free_base_plant_takes_the_base_acceleration(tmp_path):
    """The spacecraft: six more inputs, the base's classical acceleration, entering as the
    database's base_influence (-Phi^T M R a_b) and nothing else."""
    path = tmp_path / "craft.toml"
    shutil.copy(SCENARIOS / "spacecraft_array_slew.toml", path)
    build_database(path, tmp_path / "craft.db.h5", progress=False)
    scen = load_scenario(path)
    db = open_database(tmp_path / "craft.db.h5", scen)
    joints = tuple(j.name for j in scen.movable)
    free = plant_at(db, db.q[0], 0.0, joints, free=True)
    clamped = plant_at(db, db.q[0], 0.0, joints, free=False)
    assert free.B.shape[1] == clamped.B.shape[1] + 6
    assert free.inputs[-6:][0].startswith("base.a_x")
    k = db.modes
    assert np.array_equal(free.B[k:, -6:], -db.data["base_influence"][0])
    assert np.array_equal(free.B[:, :-6], clamped.B)
