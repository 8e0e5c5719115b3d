"""A state-space controller in the loop (maneuver.controller, law = "controller"): LQR and LQG
designed in python-control on the exported torque-input plant, written to a file, read back
by ``[control] controller`` and run by the torque-driven integrator.

Checks against theory that does not come from the code under test: the closed loop's poles
are those python-control gives the plant under the same gain (A - B K), and with an observer
in the loop the union of the regulator's and the estimator's poles (the separation principle).
The small arm of tests/data/arm_torque.toml keeps it to seconds.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from maneuver.cli import main as maneuver
from maneuver.controller import write_controller
from maneuver.driven import System, _jacobian, evaluate, law_outputs, sensors
from maneuver.scenario import load_scenario
from maneuver.slew import slew_for
from modal_db.build import build_database
from modal_db.database import open_database
from modal_db.statespace import torque_plant_at
from modal_db.structure import build_structure

control = pytest.importorskip("control")

ARM = Path(__file__).parent / "data" / "arm_torque.toml"

# At rest at elbow = 30 deg (a grid point: the data there are the stored ones).
TAIL = """
[database]
modes = 2
guard = 0
[database.joints.elbow]
from_deg = -30.0
to_deg = 150.0
step_deg = 15.0
[slew]
duration = 0.1
[control]
controller = "{file}"
[control.joints.shoulder]
law = "controller"
rotor_inertia = 0.5
[control.joints.elbow]
law = "controller"
rotor_inertia = 0.5
"""


def _arm(folder: Path, file: str = "k.npz", name: str = "arm") -> Path:
    """The scenario ``folder/name.toml`` reading the controller ``file``; beside it the
    database of ``arm.toml`` (one structure: one database)."""
    text = ARM.read_text().replace("angle_deg = 0.0\n[joints.wrist]",
                                   "angle_deg = 30.0\n[joints.wrist]")
    assert "angle_deg = 30.0" in text
    path = folder / f"{name}.toml"
    path.write_text(text + TAIL.format(file=file))
    db = folder / f"{name}.db.h5"
    if name != "arm" and not db.exists():
        db.symlink_to(folder / "arm.db.h5")
    return path


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    """The arm's database and its exported torque-input plant at rest (q, eta, q', eta'),
    a python-control StateSpace with the export's names."""
    folder = tmp_path_factory.mktemp("lqr")
    path = _arm(folder)
    build_database(path, folder / "arm.db.h5", workers=None, progress=False)
    scen = load_scenario(path, sections=())  # not [control]: its file is designed from this
    st = build_structure(scen)
    db = open_database(folder / "arm.db.h5", scen)
    q0 = np.radians([0.0, 30.0])
    model = torque_plant_at(db, st, q0, 0.0, rotor=np.array([0.5, 0.5]))
    return folder, path, model


def _design(model, observer: bool):
    """An LQR on the plant's full state (and, with ``observer``, a Kalman estimator from the
    joint angles and rates and the tip's elastic displacement): the controller's matrices,
    its input and output names, and the poles the theory gives the closed loop."""
    A, B = model.A, model.B[:, :2]  # the torques (the loads' columns are not actuated)
    n = A.shape[0]
    Q = np.diag([1e4, 1e4] + [1e6] * (n // 2 - 2) + [1e2, 1e2] + [1.0] * (n // 2 - 2))
    K, _, regulator = control.lqr(A, B, Q, np.eye(2) * 1e-2)
    outputs = [f"{j}.tau (N m)" for j in ("shoulder", "elbow")]
    if not observer:
        return (np.zeros((0, 0)), np.zeros((0, n)), np.zeros((2, 0)), -K,
                list(model.states), outputs, regulator)
    rows = [i for i, name in enumerate(model.outputs)
            if name.endswith(".q (rad)") or name.endswith(".qd (rad/s)")]
    C = model.C[rows]
    L, _, estimator = control.lqe(A, np.eye(n), C, np.eye(n), np.eye(len(rows)) * 1e-6)
    # x_hat' = (A - B K - L C) x_hat + L y,  tau = -K x_hat: a dynamic controller reading
    # the joints' angles and rates less their references.
    Ac = A - B @ K - L @ C
    names = [model.outputs[i] for i in rows]
    return Ac, L, -K, np.zeros((2, len(rows))), names, outputs, \
        np.concatenate([regulator, estimator])


def _poles(path: Path) -> np.ndarray:
    """The eigenvalues of the torque-driven integrator's right-hand side linearised at rest
    (finite differences), the controller's states included."""
    scen = load_scenario(path)
    st = build_structure(scen)
    slew = slew_for(scen, st)
    ctl = scen.control
    db = open_database(path.with_suffix(".db.h5"), scen)
    s = System(db, st, slew, ctl, (), 0.0, True, True, None)
    nd, k, nc = s.nd, s.k, ctl.continuous_states
    q0 = slew(np.array([0.0]))[0][0]
    y0 = np.concatenate([q0, np.zeros(nd + 2 * k + nd + nc + 1)])

    def rhs(t, y):
        tau = law_outputs(s, t, y)[1]
        aD, eta_dd = evaluate(s, t, y, tau)[:2]
        sen = sensors(s, t, y)
        from maneuver.control import controller_rate
        rate = controller_rate(ctl, sen) if nc else np.zeros(0)
        return np.concatenate([y[nd:2 * nd], aD, y[2 * nd + k:2 * nd + 2 * k], eta_dd,
                               sen.q_ref - sen.q, rate, [0.0]])

    J = _jacobian(rhs, 0.0, y0, len(y0) - 1, nd)
    keep = list(range(2 * (nd + k))) + list(range(3 * nd + 2 * k, 3 * nd + 2 * k + nc))
    return np.linalg.eigvals(J[np.ix_(keep, keep)])


def _match(ours: np.ndarray, theirs: np.ndarray) -> float:
    """The largest distance from a pole of ``theirs`` to the nearest of ``ours``, relative
    to the largest pole."""
    d = np.abs(theirs[:, None] - ours[None, :]).min(axis=1)
    return float(d.max() / np.abs(theirs).max())


def test_an_lqr_from_a_file_has_python_controls_closed_loop_poles(arm):
    # Full-state feedback tau = -K (x - x_ref), K from control.lqr on the exported plant,
    # written as a static controller (D = -K, inputs the plant's state names): the run's
    # linearised equations have the poles of A - B K. Bound 1e-7 relative: the forward
    # differences of the right-hand side (the existing PD check measures 3.8e-10 with the
    # same differences).
    folder, path, model = arm
    A, B, C, D, inputs, outputs, theory = _design(model, observer=False)
    write_controller(folder / "k.npz", A, B, C, D, inputs, outputs)
    err = _match(_poles(path), theory)
    print(f"LQR closed-loop poles: {err:.2g} of the largest")
    assert err < 1e-7, err


def test_an_lqg_obeys_the_separation_principle(arm):
    # A dynamic controller: the LQR above on a Kalman estimate from the joints' angles and
    # rates (through which the modes are observable), continuous (its 8 states join the
    # integrator's). The closed loop's poles are the regulator's and the estimator's
    # (separation principle): bound 1e-6, the differences over 16 states.
    folder, _, model = arm
    A, B, C, D, inputs, outputs, theory = _design(model, observer=True)
    path = _arm(folder, "lqg.mat", "lqg")
    write_controller(folder / "lqg.mat", A, B, C, D, inputs, outputs)
    err = _match(_poles(path), theory)
    print(f"LQG closed-loop poles: {err:.2g} of the largest")
    assert err < 1e-6, err


MOVE = """
[[slew.joints.shoulder]]
type = "move"
to_deg = 0.2
duration = 0.05
profile = "polynomial-345"
"""


@pytest.mark.parametrize("integrator", ["adaptive", "stepped"])
def test_a_discrete_lqr_follows_its_sampled_plant(arm, integrator):
    # A discrete LQR (control.dlqr on the plant discretised with a zero-order hold at
    # 100 Hz, flight software's rate), run on a 0.2 deg step of the shoulder's reference:
    # at the samples the joints follow the discrete linear closed loop x[n+1] = Ad x[n] +
    # Bd tau[n], tau[n] = -K (x[n] - x_ref[n]), which is exact for a held torque on the
    # linear plant. Bound 2e-3 of the step: what the run adds is the equations' nonlinearity
    # at this amplitude (the rate products, the modes' change with the elbow), measured
    # ~1e-4 and ~3e-4.
    folder, _, model = arm
    dt = 0.01
    sys = control.ss(model.A, model.B[:, :2], np.eye(model.A.shape[0]), 0)
    d = control.c2d(sys, dt, "zoh")
    n = model.A.shape[0]
    Q = np.diag([1e4, 1e4] + [1e6] * (n // 2 - 2) + [1e2, 1e2] + [1.0] * (n // 2 - 2))
    K = control.dlqr(d.A, d.B, Q, np.eye(2) * 1e-2)[0]
    file = f"dk_{integrator}.npz"
    write_controller(folder / file, np.zeros((0, 0)), np.zeros((0, n)), np.zeros((2, 0)), -K,
                     list(model.states), ["shoulder.tau", "elbow.tau"], dt=dt)
    path = _arm(folder, file, f"d_{integrator}")
    text = path.read_text().replace("duration = 0.1\n", "duration = 0.3\n" + MOVE)
    text = text.replace("[control]\n", f'[control]\nintegrator = "{integrator}"\n')
    path = folder / f"move_{integrator}.toml"
    path.write_text(text)
    (folder / f"move_{integrator}.db.h5").symlink_to(folder / "arm.db.h5")
    out = folder / f"r_{integrator}.h5"
    assert maneuver(["run", str(path), "-o", str(out), "--fps", "0"]) == 0
    with h5py.File(out) as f:
        t, q = f["t"][...], f["q"][...]
    scen = load_scenario(path)
    slew = slew_for(scen, build_structure(scen))
    x = np.zeros(n)
    x[:2] = slew(np.array([0.0]))[0][0]
    ts = np.arange(0.0, 0.3 + 1e-9, dt)
    ref = np.zeros((len(ts), n))
    qr, vr, _ = slew(ts)
    ref[:, :2], ref[:, n // 2:n // 2 + 2] = qr, vr
    lin = []
    for i in range(len(ts)):
        lin.append(x[:2].copy())
        x = d.A @ x + d.B @ (-K @ (x - ref[i]))
    lin = np.array(lin)
    ours = np.array([np.interp(ts, t, q[:, j]) for j in range(2)]).T
    err = np.abs(ours - lin).max() / np.radians(0.2)
    print(f"discrete LQR ({integrator}): {err:.2g} of the step")
    assert err < 2e-3, err


def _static(folder: Path, name: str, **over) -> None:
    """A static controller file (a PD on both joints as D = -[Kp Kd]) with fields changed."""
    v = dict(A=np.zeros((0, 0)), B=np.zeros((0, 4)), C=np.zeros((2, 0)),
             D=-np.hstack([np.diag([2000.0, 800.0]), np.diag([200.0, 80.0])]),
             inputs=["shoulder.q", "elbow.q", "shoulder.qd", "elbow.qd"],
             outputs=["shoulder.tau", "elbow.tau"], dt=0.0)
    v.update(over)
    write_controller(folder / name, **v)


def _raw_npz(folder: Path, name: str, **arrays) -> None:
    np.savez(folder / name, **arrays)


GOOD = dict(controller='"k.npz"')

# (what the scenario's [control] says, how the file is made, the field named)
BAD_CONTROLLER = [
    ('controller = "none.npz"', None, "control.controller"),
    ('controller = "k.txt"', ("txt",), "control.controller"),
    ('controller = "../k.npz"', None, "control.controller"),  # outside the scenario's folder
    ('controller = "junk.npz"', ("junk",), "control.controller"),
    ('controller = "k.npz"', dict(D=np.zeros((2, 3))), "control.controller"),
    ('controller = "k.npz"', dict(D=np.full((2, 4), np.nan)), "control.controller"),
    ('controller = "k.npz"', dict(inputs=["shoulder.q", "elbow.q", "wrist.qd", "elbow.qd"]),
     "control.controller"),
    ('controller = "k.npz"', dict(outputs=["shoulder.tau", "wrist.tau"]), "control.controller"),
    ('controller = "k.npz"', dict(outputs=["shoulder.tau", "shoulder.tau"]),
     "control.controller"),
    ('controller = "k.npz"', dict(dt=-0.01), "control.controller"),
    ('controller = "k.npz"', dict(A=np.eye(3), B=np.zeros((3, 4)), C=np.zeros((2, 2))),
     "control.controller"),
    ('controller = "k.npz"', dict(inputs=["shoulder.q", "elbow.q", "eta_1", "eta_9"]),
     "control.controller"),  # the database tracks 2 modes
    ('controller = "k.npz"', ("nod",), "control.controller"),  # no D in the file
    ('controller = "k.npz"\nintegrator = "stepped"', dict(A=-np.eye(1), B=np.zeros((1, 4)),
                                                          C=np.zeros((2, 1))),
     "control.integrator"),  # a continuous controller with states
    ("", None, "control.controller"),  # law = "controller" and no file
    ('controller = "k.npz"', dict(inputs=["shoulder.tau (N m)", "elbow.tau (N m)", "x", "y"],
                                  outputs=["shoulder.q (rad)", "elbow.q (rad)"]),
     "control.controller"),  # the exported plant's names, not a controller's
]


@pytest.mark.parametrize("line,made,field", BAD_CONTROLLER,
                         ids=[f"{i}:{b[2]}" for i, b in enumerate(BAD_CONTROLLER)])
def test_a_bad_controller_is_one_line(arm, tmp_path, capsys, line, made, field):
    # One line naming the scenario and the field (and, for the file's contents, the
    # variable), exit 2, nothing written; the database exists (some checks need its modes).
    _, path, _ = arm
    folder = tmp_path / "s"
    folder.mkdir()
    text = path.read_text().replace('controller = "k.npz"', line)
    scen = folder / "arm.toml"
    scen.write_text(text)
    (folder / "arm.db.h5").symlink_to(path.with_suffix(".db.h5"))
    if isinstance(made, dict):
        _static(folder, "k.npz", **made)
    elif made == ("txt",):
        (folder / "k.txt").write_text("A = 1\n")
    elif made == ("junk",):
        (folder / "junk.npz").write_bytes(b"PK\x03\x04 not a zip file")
    elif made == ("nod",):
        _raw_npz(folder, "k.npz", A=np.zeros((0, 0)), inputs=np.array(["shoulder.q"]),
                 outputs=np.array(["shoulder.tau"]))
    (tmp_path / "k.npz").write_bytes(b"")  # what "../k.npz" would reach
    before = sorted(p.name for p in folder.iterdir())
    assert maneuver(["run", str(scen), "-o", str(folder / "r.h5"), "--fps", "0"]) == 2
    lines = [x for x in capsys.readouterr().err.splitlines() if x.startswith("maneuver:")]
    assert len(lines) == 1 and "arm.toml" in lines[0] and field in lines[0], lines
    assert sorted(p.name for p in folder.iterdir()) == before


def test_a_static_controller_is_the_pd_law(arm, tmp_path):
    # The same PD written as a controller file (D = -[Kp Kd] on the deviations) and as the
    # pd law drives the same motion (the sign and the channels' order: a plumbing check of
    # the file's names, the physics is the pole tests' above). To round-off of the
    # integrator (1e-12 rad).
    _, path, _ = arm
    folder = tmp_path
    (folder / "arm.db.h5").symlink_to(path.with_suffix(".db.h5"))
    text = path.read_text().replace("duration = 0.1\n", "duration = 0.1\n" + MOVE)
    (folder / "c.toml").write_text(text.replace("arm.db", "c.db"))
    (folder / "c.db.h5").symlink_to(path.with_suffix(".db.h5"))
    _static(folder, "k.npz")
    pd = text.replace('controller = "k.npz"\n', "").replace(
        'law = "controller"\nrotor_inertia = 0.5\n[control.joints.elbow]',
        'law = "pd"\nkp = 2000.0\nkd = 200.0\nrotor_inertia = 0.5\n[control.joints.elbow]'
    ).replace('law = "controller"', 'law = "pd"\nkp = 800.0\nkd = 80.0')
    (folder / "p.toml").write_text(pd)
    (folder / "p.db.h5").symlink_to(path.with_suffix(".db.h5"))
    runs = []
    for name in ("c", "p"):
        assert maneuver(["run", str(folder / f"{name}.toml"), "-o", str(folder / f"{name}.h5"),
                         "--fps", "0"]) == 0
        with h5py.File(folder / f"{name}.h5") as f:
            runs.append(f["q"][...])
    assert np.abs(runs[0] - runs[1]).max() < 1e-12


def test_a_rate_limit_needs_a_discrete_controller(arm, tmp_path, capsys):
    # A continuous controller has no samples to bound the change between: one line naming
    # the joint's rate_limit, exit 2, nothing written.
    _, path, _ = arm
    text = path.read_text().replace('law = "controller"\nrotor_inertia = 0.5\n[control.joints.'
                                    'elbow]', 'law = "controller"\nrotor_inertia = 0.5\n'
                                    'rate_limit = 1000.0\n[control.joints.elbow]')
    assert "rate_limit" in text
    (tmp_path / "arm.toml").write_text(text)
    (tmp_path / "arm.db.h5").symlink_to(path.with_suffix(".db.h5"))
    _static(tmp_path, "k.npz")
    assert maneuver(["run", str(tmp_path / "arm.toml"), "-o", str(tmp_path / "r.h5"),
                     "--fps", "0"]) == 2
    lines = [x for x in capsys.readouterr().err.splitlines() if x.startswith("maneuver:")]
    assert len(lines) == 1 and "control.joints.shoulder.rate_limit" in lines[0], lines
    assert not (tmp_path / "r.h5").exists()
