"""A torque-driven free base (maneuver/driven_free.py, maneuver/base_control.py): the energy
balance, the momentum, the rigid limit against Pinocchio's ABA, and the bad input.

The structure is tests/data/free_hub_beam.toml (a 100 kg, 20 kg m^2 free hub turning a 4 m
aluminium beam on the joint `shoulder`) with 2 modes on a 10 deg grid and slews of 0.6 s, so
that a run takes seconds (the integration's cost is its number of steps, held by the pinned
structure's top frequency).
"""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from maneuver.cli import main as maneuver
from maneuver.control import bang_bang, breakpoints
from maneuver.driven_free import integrate_free
from maneuver.scenario import load_scenario
from maneuver.slew import slew_for
from modal_db.build import build_database
from modal_db.database import open_database
from modal_db.kinematics import pin_configuration
from modal_db.structure import build_structure

HUB = Path(__file__).resolve().parent / "data" / "free_hub_beam.toml"
T = np.linspace(0.0, 0.6, 31)
RTOL = 1e-7  # DOP853: the runs' error ~1e-8 of the motion, far below what is checked

OPEN_LOOP = """
[control.base]
law = "torque"
[control.base.torque]
type = "bang-bang"
magnitude = -3.0
duration = 0.5
smoothing = 0.1

[control.joints.shoulder]
law = "torque"
[control.joints.shoulder.torque]
type = "bang-bang"
magnitude = 6.0
duration = 0.5
smoothing = 0.1
"""

HOLD = """
[control.base]
law = "pd"
kp = 300.0
kd = 80.0

[control.joints.shoulder]
law = "torque"
[control.joints.shoulder.torque]
type = "bang-bang"
magnitude = 6.0
duration = 0.5
smoothing = 0.1
"""

SAMPLED = HOLD.replace("kd = 80.0", "kd = 80.0\nsample_period = 0.05\nlimit = 2.0")

PD_JOINT = """
[control.joints.shoulder]
law = "pd"
kp = 400.0
kd = 40.0
"""


def _text(control: str, script: bool = False, stiffer: float = 1.0) -> str:
    text = HUB.read_text().replace("modes = 4\nguard = 2", "modes = 2\nguard = 0")
    text = text.replace("step_deg = 5.0", "step_deg = 10.0").replace("duration = 15.0",
                                                                     "duration = 0.6")
    text = text.replace("youngs_modulus = 70.0e9", f"youngs_modulus = {70.0e9 * stiffer!r}")
    if script:
        text = text.replace("to_deg = 60.0\nduration = 10.0", "to_deg = 20.0\nduration = 0.5")
    else:
        text = text[:text.index("[[slew.joints.shoulder]]")]
    return text + control


@pytest.fixture(scope="module")
def hub(tmp_path_factory):
    """name -> (structure file, database) of the runs below; one database a structure."""
    tmp = tmp_path_factory.mktemp("free_drive")
    out = {}
    for name, control, script, stiffer in (("open", OPEN_LOOP, False, 1.0),
                                           ("pd", PD_JOINT, True, 1.0),
                                           ("hold", HOLD, False, 1.0),
                                           ("stiff", HOLD, False, 25.0),
                                           ("sampled", SAMPLED, False, 1.0)):
        path = tmp / f"{name}.toml"
        path.write_text(_text(control, script, stiffer))
        db = tmp / ("stiff.db.h5" if stiffer != 1.0 else "hub.db.h5")
        if not db.exists():
            build_database(path, db, workers=1, progress=False)
        out[name] = (path, db)
    return out


def _run(hub, name):
    path, db = hub[name]
    scen = load_scenario(path)
    st = build_structure(scen)
    slew = slew_for(scen, st)
    control = scen.control
    return st, control, integrate_free(open_database(db), st, slew, control, T,
                                       extra_breaks=breakpoints(control), rtol=RTOL,
                                       atol=RTOL * 1e-3)


@pytest.fixture(scope="module")
def runs(hub):
    return {name: _run(hub, name) for name in ("open", "pd", "hold", "stiff", "sampled")}


def test_energy_balance_of_open_loop_torques_on_the_base_and_the_joint(runs):
    # Undamped, every coordinate driven (the base by a bang-bang about z, the joint by
    # another): the torques' work, integrated with the state, equals the change of the
    # model's kinetic plus elastic energy (the reaction r of docs/torque-driven.md makes the
    # exchange with the modes balance). Achieved 1.7e-10 of the peak work at rtol 1e-7; the
    # bound 1e-6 is the one asked.
    _, _, r = runs["open"]
    scale = np.abs(r.work).max()
    assert scale > 0.1  # J: the torques do work
    assert np.abs(r.eta).max() > 1e-4  # and the modes take part
    assert np.abs(r.work - (r.energy - r.energy[0])).max() <= 1e-6 * scale
    # The base turned by its torque (negative about z) and the joint opened.
    yaw = 2 * np.arctan2(r.base.q[:, 5], r.base.q[:, 6])
    assert yaw[-1] < -math.radians(1.0) and r.q[-1, 0] > math.radians(2.0)
    assert np.abs(r.base_applied[:, :2]).max() == 0.0  # planar: the torque about z only


def test_momentum_is_conserved_without_a_base_torque(runs):
    # No base law: the free hub takes no torque while the joint's PD law turns the beam 20
    # deg in 0.5 s. The model's linear and angular momentum about the world origin (the
    # base rows of dT/dnu carried to the world) stay at zero. The rigid tree's part is
    # Pinocchio's and holds to round-off; the elastic part does not exactly: the reaction r
    # is chosen by the power it carries (docs/torque-driven.md, what it neglects), not by
    # the rotation invariance, so the angular momentum moves by terms of order eta nu.
    # Achieved 1.6e-4 of the hub's peak angular momentum in this fast move; bound 5e-4.
    # The linear momentum: round-off (1.4e-12).
    st, _, r = runs["pd"]
    h = r.base.momentum
    hub_z = 20.0 * np.abs(r.base.v[:, 5]).max()  # N m s: I_hub omega, the scale exchanged
    assert hub_z > 1.0
    assert np.abs(h[:, :3]).max() <= 1e-9 * hub_z
    assert np.abs(h[:, 5] - h[0, 5]).max() <= 5e-4 * hub_z
    assert np.abs(r.base_applied).max() == 0.0


def _aba_yaw(st, kp: float, kd: float, t: np.ndarray) -> np.ndarray:
    """The rigid tree's hub yaw under the same law, integrated independently of the code
    under test: Pinocchio's ABA on the free flyer (planar pose x, y, psi; the local twist
    turned to the world by psi), DOP853 at 1e-11."""
    model = st.tree.model
    data = model.createData()
    prof = bang_bang(6.0, 0.5, smoothing=0.1, start=0.05)

    def rhs(tt, x):
        px, py, psi, qj = x[:4]
        v = x[4:]
        q = pin_configuration(st.tree, np.array([qj]))
        q[:7] = [px, py, 0.0, 0.0, 0.0, math.sin(psi / 2), math.cos(psi / 2)]
        tau = np.zeros(model.nv)
        tau[5] = kp * (0.0 - psi) - kd * v[5]
        tau[st.tree.v_index[0]] = prof.value(np.array([tt]))[0]
        a = pin.aba(model, data, q, v, tau)
        c, s = math.cos(psi), math.sin(psi)
        return np.concatenate([[c * v[0] - s * v[1], s * v[0] + c * v[1], v[5],
                                v[st.tree.v_index[0]]], a])

    sol = solve_ivp(rhs, (t[0], t[-1]), np.zeros(4 + model.nv), method="DOP853",
                    t_eval=t, rtol=1e-11, atol=1e-13, max_step=0.01)
    return sol.y[2]


def test_rigid_limit_is_pinocchio_aba_under_the_same_law(runs):
    # The hub held by a PD law (kp = 300 N m/rad, kd = 80 N m s/rad) while an open-loop
    # torque swings the beam: with the beam 25 x stiffer (its modes 5 x higher) the hub's
    # attitude approaches the rigid tree's under the same law (ABA), its difference falling
    # as the elastic share, 1 / omega^2: achieved 11.5 % of the peak deviation (0.52 deg)
    # at E and 0.43 % at 25 E, the ratio 26.7 where 25 is expected; bounds 0.6 % and a
    # ratio over 15 (a stiffer beam costs steps: the integration's are held by the top
    # frequency).
    errs = []
    for name in ("hold", "stiff"):
        st, control, r = runs[name]
        yaw = 2 * np.arctan2(r.base.q[:, 5], r.base.q[:, 6])
        rigid = _aba_yaw(st, control.base.kp, control.base.kd, r.t)
        assert np.abs(rigid).max() > math.radians(0.2)
        errs.append(np.abs(yaw - rigid).max() / np.abs(rigid).max())
    print(f"hub yaw against ABA: {errs[0]:.3g} at E, {errs[1]:.3g} at 25 E")
    assert errs[1] <= 6e-3
    assert errs[0] / errs[1] > 15


BAD = [  # (the [control] text, the field named)
    ('[control.base]\nlaw = "pid"\nkp = 1.0\n', "control.base.law"),
    ('[control.base]\nlaw = "pd"\nkd = 1.0\n', "control.base.kp"),
    ('[control.base]\nlaw = "pd"\nkp = -1.0\n', "control.base.kp"),
    ('[control.base]\nlaw = "pd"\nkp = 1.0\nkd = -2.0\n', "control.base.kd"),
    ('[control.base]\nlaw = "pd"\nkp = 1.0\nlimit = 0.0\n', "control.base.limit"),
    ('[control.base]\nlaw = "pd"\nkp = 1.0\nsample_period = -1.0\n',
     "control.base.sample_period"),
    ('[control.base]\nlaw = "pd"\nkp = 1.0\nattitude_deg = [0.0, 0.0, 5.0]\n',
     "control.base.attitude_deg"),  # planar: a number
    ('[control.base]\nlaw = "pd"\nkp = 1.0\nmeasure = "joint"\n', "control.base.measure"),
    ('[control.base]\nlaw = "pd"\nkp = 1.0\npoint = "tip"\n', "control.base.point"),
    ('[control.base]\nlaw = "torque"\n', "control.base.torque"),
    ('[control.base]\nlaw = "torque"\naxis = [1.0, 0.0, 0.0]\n'
     '[control.base.torque]\ntype = "step"\nmagnitude = 1.0\n', "control.base.axis"),
    ('[control]\nintegrator = "stepped"\n[control.base]\nlaw = "pd"\nkp = 1.0\n',
     "control.integrator"),
    ('[control.joints.shoulder]\nlaw = "pd"\nkp = 1.0\nmeasure = "point:tip"\n',
     "control.joints.shoulder.measure"),
    ('[control.joints.shoulder]\nlaw = "pd"\nkp = 1.0\nsample_period = 0.01\n'
     'rate_limit = 5.0\n', "control.joints.shoulder.rate_limit"),
    ('[control.base]\nlaw = "pd"\nkp = 1.0\n[[slew.loads]]\nname = "x"\n', "slew.loads"),
]


@pytest.mark.parametrize("control,field", BAD, ids=[b[1] + ":" + b[0][15:30] for b in BAD])
def test_bad_base_control_is_one_line(tmp_path, capsys, control, field):
    # Refused before any database is built: one line naming the file and the field, exit 2,
    # nothing written.
    path = tmp_path / "s.toml"
    path.write_text(_text(control, script=True))
    before = sorted(p.name for p in tmp_path.iterdir())
    assert maneuver(["run", str(path), "-o", str(tmp_path / "r.h5"), "--fps", "0"]) == 2
    lines = [x for x in capsys.readouterr().err.splitlines() if x.strip()]
    assert len(lines) == 1 and path.name in lines[0] and field in lines[0], lines
    assert sorted(p.name for p in tmp_path.iterdir()) == before


@pytest.mark.parametrize("case", ["clamped", "exudyn"])
def test_base_law_where_it_cannot_run_is_one_line(tmp_path, capsys, case):
    # A base law on a clamped base; a torque-driven free base with --method exudyn.
    text = _text('[control.base]\nlaw = "pd"\nkp = 1.0\n', script=True)
    argv = []
    if case == "clamped":
        text = text.replace('type = "free"', 'type = "clamped"')
    else:
        argv = ["--method", "exudyn"]
    path = tmp_path / "s.toml"
    path.write_text(text)
    before = sorted(p.name for p in tmp_path.iterdir())
    assert maneuver(["run", str(path), "-o", str(tmp_path / "r.h5"), "--fps", "0"]
                    + argv) == 2
    lines = [x for x in capsys.readouterr().err.splitlines() if x.strip()]
    assert len(lines) == 1 and path.name in lines[0] and "control" in lines[0], lines
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_summary_and_results_of_a_held_base(hub, tmp_path, capsys):
    # maneuver run on the held hub: the summary's base line is the results' figures, the
    # attitude error is the hub's yaw read from its pose (reference 0: log(R^T) = -psi), and
    # the torque is the PD law on it and on the rate (the yaw's difference quotient on the
    # samples, second order: 1 % of the peak torque covers it at 20 ms).
    path, db = hub["hold"]
    out = tmp_path / "r.h5"
    assert maneuver(["run", str(path), "--db", str(db), "-o", str(out), "--fps", "0",
                     "--csv", str(tmp_path / "csv")]) in (0, None)
    text = capsys.readouterr().out
    with h5py.File(out) as f:
        t = f["t"][()]
        pose = f["monitor/base_pose"][()]
        tau = f["control/base/applied_torque"][()]
        err = f["control/base/attitude_error"][()]
    psi = 2 * np.arctan2(pose[:, 5], pose[:, 6])
    assert np.abs(err[:, 2] + psi).max() <= 1e-12
    rate = np.gradient(psi, t)
    law = 300.0 * err[:, 2] - 80.0 * rate
    assert np.abs(tau[:, 2] - law).max() <= 1e-2 * np.abs(tau[:, 2]).max()
    i = int(np.argmax(np.abs(tau[:, 2])))
    assert f"base: torque-driven, peak torque {abs(tau[i, 2]):.4g} N m at t = {t[i]:.4g} s" \
        in text
    assert f"off its reference attitude by {np.degrees(np.abs(psi).max()):.3g} deg" in text
    header = (tmp_path / "csv" / "control.csv").read_text().splitlines()[0]
    assert "base_applied_torque_z_Nm" in header and "base_attitude_error_z_deg" in header


def test_energy_balance_in_3d_with_a_skew_base_torque(tmp_path):
    # The same hub and beam as a spatial structure ([base] planar = false: the beam's
    # out-of-plane modes too), the hub's open-loop torque about the skew axis [1, 1, 2] of
    # its own frame: the attitude leaves the plane (the quaternion's x and y parts), and
    # the work equals the change of kinetic plus elastic energy. Achieved 2.3e-8 of the peak
    # work at rtol 1e-7 (the integrator's error: 1.7e-10 in the plane); bound 1e-6, the one
    # asked.
    control = OPEN_LOOP.replace('law = "torque"\n[control.base.torque]',
                                'law = "torque"\naxis = [1.0, 1.0, 2.0]\n[control.base.torque]',
                                1)
    path = tmp_path / "three.toml"
    path.write_text(_text(control).replace("planar = true", "planar = false"))
    db = tmp_path / "three.db.h5"
    build_database(path, db, workers=1, progress=False)
    _, _, r = _run({"three": (path, db)}, "three")
    assert np.abs(r.base.q[:, 3:5]).max() > 1e-4  # out of the plane
    tau = r.base_applied[np.argmax(np.abs(r.base_applied[:, 2]))]
    assert np.allclose(tau / tau[2], [0.5, 0.5, 1.0])  # about the skew axis, base axes
    scale = np.abs(r.work).max()
    assert scale > 0.1
    assert np.abs(r.work - (r.energy - r.energy[0])).max() <= 1e-6 * scale


def test_sampled_limited_base_law_holds_its_torque(runs):
    # The hold law sampled at 20 Hz and limited to 2 N m: at each sample the commanded torque
    # is the PD law on the attitude error and the body rate then (kp = 300, kd = 80), the
    # applied one its clipped value, held until the next sample (the samples are output
    # instants); the energy balance holds through the held torque's jumps (2.2e-9 of the
    # work; bound 1e-6).
    _, control, r = runs["sampled"]
    law = control.base
    samples = np.isclose(r.t / law.sample_period, np.round(r.t / law.sample_period),
                         atol=1e-9)
    assert samples.sum() == 13  # 0, 0.05, ..., 0.6
    cz, az = r.base_commanded[:, 2], r.base_applied[:, 2]
    at = np.flatnonzero(samples)
    pd = law.kp * r.base_error[at, 2] - law.kd * r.base.v[at, 5]
    assert np.abs(cz[at] - pd).max() <= 1e-9 * np.abs(pd).max()
    assert np.array_equal(az, np.clip(cz, -2.0, 2.0)) and np.abs(cz).max() > 2.0
    for i in range(len(r.t)):  # held: the last sample's torque (a sample's own from it on)
        last = at[at <= i][-1]
        assert az[i] == az[last] and cz[i] == cz[last]
    assert np.abs(r.work - (r.energy - r.energy[0])).max() <= 1e-6 * np.abs(r.work).max()


def test_energy_balance_with_the_torque_on_the_hubs_own_attitude(tmp_path):
    # point = "centre" (a point on the hub): the law reads the hub's own attitude (the
    # flyer's frame turned by the hub's elastic rotation in the free-free modes) and its
    # torque forces the modes (Ph^T tau); its work is on the hub's own rate. Undamped,
    # open loop on the hub and the joint: achieved 9.8e-11 of the work; bound 1e-6. The
    # hub's own angle differs from the flyer's by up to 6.6e-4 rad (the modes turn it).
    control = OPEN_LOOP.replace('law = "torque"\n[control.base.torque]',
                                'law = "torque"\npoint = "centre"\n[control.base.torque]', 1)
    text = _text(control).replace(
        "[points.tip]", '[points.centre]\nbody = "hub"\nat = [0.0, 0.0, 0.0]\n\n[points.tip]')
    path = tmp_path / "point.toml"
    path.write_text(text)
    db = tmp_path / "point.db.h5"
    build_database(path, db, workers=1, progress=False)
    _, control, r = _run({"point": (path, db)}, "point")
    assert control.base.point == "centre"
    scale = np.abs(r.work).max()
    assert scale > 0.1
    assert np.abs(r.work - (r.energy - r.energy[0])).max() <= 1e-6 * scale
    yaw = 2 * np.arctan2(r.base.q[:, 5], r.base.q[:, 6])
    assert np.abs(-r.base_error[:, 2] - yaw).max() > 1e-4  # rad: the hub's own rotation
