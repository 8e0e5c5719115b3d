"""A torque-driven free base against Exudyn: the free hub of tests/data/free_hub_beam.toml
held by a PD attitude law on its own attitude (``point = "centre"``, a point on the hub)
while its joint turns the beam 30 deg in 1.5 s.

The engine is the planar model of :mod:`maneuver.exudyn_model` (the free hub a free 2D rigid
body, the beam geometrically exact), the joint driven by its script as in a scripted run,
and the hub's torque a ``LoadTorqueVector`` whose user function is the same PD law on the
hub node's own rotation coordinate and rate (Newton's iterate): nothing of
maneuver/driven_free.py runs on the engine's side.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_driven_free import _text

from maneuver.driven_free import attitude, integrate_free
from maneuver.scenario import load_scenario
from maneuver.slew import slew_for
from modal_db.build import build_database
from modal_db.database import interpolate_many, open_database
from modal_db.kinematics import pin_configuration, place
from modal_db.structure import build_structure

pytest.importorskip("exudyn")

KP, KD = 300.0, 80.0
SLEW = math.radians(30.0)
T = np.linspace(0.0, 2.0, 101)
CONTROL = f'[control.base]\nlaw = "pd"\nkp = {KP}\nkd = {KD}\npoint = "centre"\n'


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    """(t, ours, engine's): each the hub's angle (nt,) rad and the tip's position in the
    hub's frame (nt, 2) m; and the tip's elastic peak, m."""
    tmp = tmp_path_factory.mktemp("free_exudyn")
    text = _text(CONTROL, script=True).replace(
        "to_deg = 20.0\nduration = 0.5", "to_deg = 30.0\nduration = 1.5").replace(
        "duration = 0.6", "duration = 2.0").replace(
        "[points.tip]", '[points.centre]\nbody = "hub"\nat = [0.0, 0.0, 0.0]\n\n[points.tip]')
    path = tmp / "hub.toml"
    path.write_text(text)
    db_path = tmp / "hub.db.h5"
    build_database(path, db_path, workers=1, progress=False)
    scen = load_scenario(path)
    st = build_structure(scen)
    slew = slew_for(scen, st)
    db = open_database(db_path)
    r = integrate_free(db, st, slew, scen.control, T, rtol=1e-8, atol=1e-11)
    return r.t, _ours(st, db, r), _engine(st, slew, r.t, path), r


def _ours(st, db, r):
    """The hub's angle (the law's attitude: the flyer's and the hub's elastic rotation) and
    the tip's place in the hub's frame, from the run and the database's point maps."""
    import pinocchio as pin

    here = interpolate_many(db, r.q, cubic=True)
    u = {n: np.einsum("tck,tk->tc", here["point_maps"][:, db.point_names.index(n), :3],
                      r.eta) for n in ("centre", "tip")}
    model = st.tree.model
    data = model.createData()
    fid = st.tree.point_frames["tip"]
    psi = -r.base_error[:, 2]  # the reference is 0: log(R_hub^T)
    rel = np.zeros((len(r.t), 2))
    for i in range(len(r.t)):
        qp = pin_configuration(st.tree, r.q[i])
        qp[:7] = r.base.q[i]
        pin.framesForwardKinematics(model, data, qp)
        R = attitude(r.base.q[i])
        tip = data.oMf[fid].translation + R @ u["tip"][i]
        hub = r.base.q[i, :3] + R @ u["centre"][i]
        rel[i] = _in_hub(tip - hub, psi[i])
    return psi, rel, np.linalg.norm(u["tip"], axis=1).max()


def _in_hub(d, psi):
    c, s = math.cos(psi), math.sin(psi)
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])


def _engine(st, slew, t, source):
    import exudyn as exu
    from exudyn import itemInterface as ei

    from maneuver import exudyn_engine as xe
    from maneuver.exudyn_model import build_planar

    q0 = slew(np.zeros(1))[0][0]
    step, duration = 2e-3, float(t[-1])
    n = round(duration / step)
    settings = xe.choose_settings(st, step)
    mbs = exu.SystemContainer().AddSystem()
    drives = {j.name: xe._script_offset(slew.scripts[k], float(q0[k]), duration / n, n)
              for k, j in enumerate(st.scenario.movable)}
    model = build_planar(mbs, exu, ei, st, place(st.tree, q0), settings.split, drives)
    hub = int(model.node[st.node_index("hub", np.zeros(3))[0]])
    tip = int(model.node[st.node_index("beam", np.array([4.0, 0.0, 0.0]))[0]])
    kind = exu.OutputVariableType

    def torque(mbs_, tt, load):  # the same law on the hub node's own angle and rate
        return [0.0, 0.0, KP * (0.0 - mbs_.GetNodeOutput(hub, kind.Coordinates)[2])
                - KD * mbs_.GetNodeOutput(hub, kind.Coordinates_t)[2]]
    mbs.AddLoad(ei.LoadTorqueVector(markerNumber=mbs.AddMarker(ei.MarkerNodeRigid(
        nodeNumber=hub)), loadVector=[0.0, 0.0, 0.0], loadVectorUserFunction=torque))
    sensors = [mbs.AddSensor(ei.SensorNode(nodeNumber=node, storeInternal=True,
                                           outputVariableType=k))
               for node, k in ((hub, kind.Coordinates), (hub, kind.Position),
                               (tip, kind.Position))]
    mbs.Assemble()
    xe._solve(mbs, exu, settings, duration, n, xe.newton_abs_tol(st, model, settings.split),
              source)
    data = [mbs.GetSensorStoredData(s) for s in sensors]

    def at(d, c):
        return np.interp(t, d[:, 0], d[:, c])
    psi = at(data[0], 3)
    rel = np.array([_in_hub(np.array([at(data[2], 1)[i] - at(data[1], 1)[i],
                                      at(data[2], 2)[i] - at(data[1], 2)[i]]), psi[i])
                    for i in range(len(t))])
    return psi, rel


def test_held_hub_against_exudyn(both):
    # The hub's angle (the law's own: the flyer's frame turned by the hub's elastic
    # rotation) within 6.5e-5 of the slew of the engine's hub node (the 0.1 % asked; the
    # hub's peak 9.46 deg); the tip's place in the hub's frame within 0.55 % of its elastic
    # peak (10 mm; 1 % asked). Without the hub's elastic rotation (the law reading the
    # modes' mean axes, its torque forcing no mode) the hub was 0.85 % of the slew off.
    t, (psi, rel, peak), (psi_e, rel_e), _ = both
    assert math.radians(8.0) < np.abs(psi_e).max() < math.radians(11.0)
    assert np.abs(psi - psi_e).max() <= 2e-4 * SLEW
    assert peak > 5e-3
    assert np.abs(rel - rel_e).max() <= 1e-2 * peak
