"""Control-structure interaction: a PD on the hub of tests/data/flexible_link.toml measuring the
tip's angle seen from the hub (``measure = "point:tip"``, non-collocated) and the hub's own
rate (``measure_rate = "joint"``). Beyond a critical kp the first flexible mode goes unstable.

With the hub still, the closed loop can oscillate at the hub-locked first mode's frequency
omega_1 only if the law's torque, -kp c.P_1 eta_1 (c = n x r / |r|^2, the tip's angle per unit
displacement seen from the hub), balances the mode's reaction on the hub, -omega_1^2 L_1 eta_1:
so kp_c = omega_1^2 L_1 / (c.P_1), whatever the hub's inertia and kd (the rate is the hub's,
zero there). That closed form, the exported torque plant's closed-loop poles, our integrator
and Exudyn (the same law on its own nodes) must all find it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers import HUB_PERTURBED

from maneuver.cli import main as maneuver
from maneuver.driven import integrate_driven
from maneuver.scenario import load_scenario
from maneuver.slew import slew_for
from modal_db.build import build_database
from modal_db.database import open_database
from modal_db.statespace import torque_plant_at
from modal_db.structure import build_structure

LINK = Path(__file__).parent / "data" / "flexible_link.toml"
ROTOR = 0.5  # kg m^2: the hub keeps its inertia (DOP853, not Radau: the test's time)
KD = 100.0  # N m s/rad: the rigid mode well damped at the critical kp (-24 /s)

#: A small reference step (0.05 deg in 20 ms) as the perturbation, then the run's growth
#: (tests/helpers.py).
PERTURBED = HUB_PERTURBED


def _scenario(folder: Path, kp: float, duration: float = 0.35) -> Path:
    path = folder / f"link_{kp:.6g}.toml"
    path.write_text(LINK.read_text() + PERTURBED.format(duration=duration, kp=kp, kd=KD,
                                                         rotor=ROTOR))
    return path


@pytest.fixture(scope="module")
def link(tmp_path_factory):
    folder = tmp_path_factory.mktemp("csi")
    path = folder / "link.toml"
    path.write_text(LINK.read_text())
    build_database(path, folder / "link.db.h5", workers=None, progress=False)
    scen = load_scenario(path)
    return folder, scen, build_structure(scen), open_database(folder / "link.db.h5", scen)


def growth(t: np.ndarray, x: np.ndarray, start: float) -> float:
    """The growth rate (1/s) of an oscillation x(t) after ``start``: the least-squares slope
    of the logarithm of its peaks (|x|'s local maxima; 14 over the window here)."""
    keep = t > start
    t, x = t[keep], np.abs(x[keep])
    peak = (x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:])
    return float(np.polyfit(t[1:-1][peak], np.log(x[1:-1][peak]), 1)[0])


def secant_zero(f, lo: float, hi: float) -> tuple[float, float, float]:
    """Where f changes sign in [lo, hi] (f(lo) < 0 < f(hi) asserted): the secant's zero
    through the bracket's ends (f is nearly linear across a few % of the gain), and f at
    both ends."""
    a, b = f(lo), f(hi)
    assert a < 0 < b, (a, b)
    return lo - a * (hi - lo) / (b - a), a, b


def _closed_form(db) -> float:
    """kp_c = omega_1^2 L_1 / (c.P_1) (module docstring), the hub at the origin, the tip at
    r = (1.1, 0, 0) m in the database's configuration."""
    P = np.asarray(db.data["point_maps"][0, db.point_names.index("tip"), :3, 0])
    r = np.array([1.1, 0.0, 0.0])
    c = np.cross([0.0, 0.0, 1.0], r) / (r @ r)
    w = float(db.data["omega"][0, 0])
    return w * w * float(db.data["rigid_influence"][0, 0, 0]) / float(c @ P)


def _bisect_poles(A, B, C, kd: float) -> float:
    """The kp where the closed loop u = -(kp y_0 + kd y_1) first has a pole in the right
    half-plane, A (n, n), B (n,), C (2, n) the measured angle's and rate's rows: bisection
    on the poles' largest real part over kp in [1e3, 1e6] N m/rad."""
    def largest(kp):
        return np.linalg.eigvals(A - np.outer(B, kp * C[0] + kd * C[1])).real.max()
    lo, hi = 1e3, 1e6
    assert largest(lo) < 0 < largest(hi)
    for _ in range(60):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if largest(mid) < 0 else (lo, mid)
    return lo


@pytest.fixture(scope="module")
def poles_gain(link):
    """The critical kp from the torque plant (the export's, with the runs' rotor) closed by
    the same law (its tip rows c P eta, the hub's rate): bisection on its poles."""
    _, _, st, db = link
    plant = torque_plant_at(db, st, np.zeros(1), 0.0, rotor=np.array([ROTOR]))
    k = db.modes
    P = np.asarray(db.data["point_maps"][0, db.point_names.index("tip"), :3])
    r = np.array([1.1, 0.0, 0.0])
    c = np.cross([0.0, 0.0, 1.0], r) / (r @ r) @ P
    C = np.zeros((2, 2 * (1 + k)))
    C[0, 0], C[0, 1:1 + k], C[1, 1 + k] = 1.0, c, 1.0  # measured angle; the hub's rate
    return _bisect_poles(plant.A, plant.B[:, 0], C, KD)


def test_the_plants_critical_gain_is_the_closed_form(link, poles_gain):
    # Two routes through the same data (the plant's poles, the balance of the module
    # docstring): to the bisection's resolution (60 halvings of a factor 1,000 in log:
    # 1e-15) and the eigenvalues' round-off. Measured 4e-16; bound 1e-10.
    kp_c = _closed_form(link[3])
    print(f"critical kp: poles {poles_gain:.8g}, closed form {kp_c:.8g} N m/rad "
          f"({abs(poles_gain / kp_c - 1):.2g})")
    assert abs(poles_gain / kp_c - 1) < 1e-10


def test_the_exported_plant_has_the_critical_gain(link, tmp_path):
    # The plant as `modal-db export --inputs torques` writes it (no rotor: kp_c does not
    # depend on the hub's inertia), the law's rows from its named outputs: the measured
    # angle hub.q + c . tip.u (c = n x r / |r|^2, r = (1.1, 0, 0) m), the rate hub.qd.
    # Bound 1e-10 of the closed form, as the plant's own poles; measured 2.2e-16.
    from modal_db.cli import main as modal_db

    folder, _, _, db = link
    out = tmp_path / "plant.npz"
    assert modal_db(["export", str(folder / "link.db.h5"), str(folder / "link.toml"),
                     "--at", "hub=0", "--inputs", "torques", "-o", str(out)]) == 0
    f = np.load(out)
    names = [str(x) for x in f["outputs"]]
    row = {n.split(" ")[0]: f["C"][i] for i, n in enumerate(names)}
    c = np.cross([0.0, 0.0, 1.0], [1.1, 0.0, 0.0]) / 1.1 ** 2
    angle = row["hub.q"] + sum(c[j] * row[f"tip.u_{x}"] for j, x in enumerate("xyz"))
    kp = _bisect_poles(f["A"], f["B"][:, 0], np.array([angle, row["hub.qd"]]), KD)
    kp_c = _closed_form(db)
    print(f"exported plant: critical kp {kp:.8g} ({abs(kp / kp_c - 1):.2g} from the closed "
          "form)")
    assert abs(kp / kp_c - 1) < 1e-10


def _ours(link, kp: float):
    folder, _, st, db = link
    scen = load_scenario(_scenario(folder, kp))
    slew = slew_for(scen, st)
    r = integrate_driven(db, st, slew, scen.control,
                         np.linspace(0.0, slew.duration, 351))
    return r.t, r.eta[:, 0]


def test_our_integration_finds_the_critical_gain(link, poles_gain):
    # The same growth measured on our integrated runs at 3 % either side of the poles' kp_c
    # (rates -5.5 and +5.7 /s): the secant's zero must be the poles', to what the peaks'
    # fit resolves in 0.2 s (the rigid mode's decay, e^(-24 t), still in the window; the
    # growth is not quite linear in kp: -5.51 and +5.72 /s). Measured 0.054 %; bound 0.3 %.
    kp, lo, hi = secant_zero(lambda g: growth(*_ours(link, g), 0.15), 0.97 * poles_gain,
                             1.03 * poles_gain)
    print(f"ours: growth {lo:.3g} / {hi:.3g} /s, critical kp {kp:.6g} "
          f"({100 * (kp / poles_gain - 1):.3g} % from the poles')")
    assert abs(kp / poles_gain - 1) < 3e-3


def test_exudyn_finds_the_same_critical_gain(link, poles_gain):
    # Exudyn's own beams (16 elements, its generalized-alpha at 1 ms) under the same law on
    # its nodes: the tip's angle from its node's position, the hub's rate from the joint.
    # The acceptance bound is 5 % of the critical gain; measured 0.01 % (the first mode's
    # frequency and shape the two meshes share to that; the engine's numerical damping at
    # 27 steps a period is below it).
    pytest.importorskip("exudyn")
    from maneuver.run import run_slew

    folder = link[0]

    def engine(kp):
        r = run_slew(load_scenario(_scenario(folder, kp)), "exudyn",
                     engine_options={"step": 1e-3}, log=lambda m: None, fps=None)
        return growth(r.t, r.elastic["tip"][:, 1], 0.15)
    kp, lo, hi = secant_zero(engine, 0.97 * poles_gain, 1.03 * poles_gain)
    print(f"Exudyn: growth {lo:.3g} / {hi:.3g} /s, critical kp {kp:.6g} "
          f"({100 * (kp / poles_gain - 1):.3g} % from ours)")
    assert abs(kp / poles_gain - 1) < 0.05


@pytest.mark.parametrize("integrator", ["adaptive", "stepped"])
def test_an_unstable_loop_is_one_line_and_writes_nothing(link, poles_gain, capsys,
                                                        monkeypatch, integrator):
    # At twice the critical gain the first mode grows (at 94 /s) until the tip's
    # deflection passes the structure's span: the run says so in one line naming the
    # joint and its gains, exit 2 (the project's for a scenario that cannot be run), and
    # writes no results; the adaptive integrator by its event, the stepped one at the
    # sample. (Run from the folder: the command cuts a line at 290 characters.)
    folder = link[0]
    monkeypatch.chdir(folder)
    path = _scenario(folder, 2 * poles_gain, duration=0.5)
    path = path.rename(folder / f"unstable_{integrator}.toml")
    path.write_text(path.read_text().replace(
        "[control.joints.hub]", f'[control]\nintegrator = "{integrator}"\n[control.joints.hub]'))
    out = folder / "unstable.h5"
    assert maneuver(["run", path.name, "-o", out.name, "--fps", "0", "--db",
                     "link.db.h5"]) == 2
    errors = [x for x in capsys.readouterr().err.splitlines() if x.startswith("maneuver:")]
    assert len(errors) == 1, errors
    line = errors[0]
    for word in (path.name, "control", "point tip deflected", "hub kp = 1.212e+05, kd = 100",
                 "span"):
        assert word in line, (word, line)
    assert not out.exists()


GYRO = PERTURBED.replace('measure = "point:tip"\nmeasure_rate = "joint"',
                         'measure_rate = "gyro:tip"')


def test_a_gyro_on_the_tip_destabilises_the_first_mode(link):
    # kd on the tip's gyro (its section's rotation rate, rigid plus elastic; the hub's angle
    # for kp): in the first mode the tip section turns against the hub, so the rate term
    # feeds the mode at any kd. At kp = 1e4, kd = 10 its growth rate is the torque plant's
    # closed-loop pole (rows: the hub's angle; its rate plus the tip's rotation rate P_r
    # eta'), and Exudyn's gyro (the tip node's angular velocity) sees the same growth.
    # Bounds 1 % and 2 %: the peaks' fit over 0.2 s; measured 0.2 % and 0.4 %.
    folder, _, st, db = link
    path = folder / "gyro.toml"
    path.write_text(LINK.read_text() + GYRO.format(duration=0.35, kp=1e4, kd=10.0,
                                                   rotor=ROTOR))
    plant = torque_plant_at(db, st, np.zeros(1), 0.0, rotor=np.array([ROTOR]))
    k = db.modes
    C = np.zeros((2, 2 * (1 + k)))
    C[0, 0], C[1, 1 + k] = 1.0, 1.0
    C[1, 2 + k:] = db.data["point_maps"][0, db.point_names.index("tip"), 5]  # about z
    pole = np.linalg.eigvals(plant.A - plant.B[:, :1] @ np.array([[1e4, 10.0]]) @ C).real.max()
    scen = load_scenario(path)
    slew = slew_for(scen, st)
    r = integrate_driven(db, st, slew, scen.control, np.linspace(0.0, 0.35, 351))
    ours = growth(r.t, r.eta[:, 0], 0.15)
    pytest.importorskip("exudyn")
    from maneuver.run import run_slew

    e = run_slew(scen, "exudyn", engine_options={"step": 1e-3}, log=lambda m: None, fps=None)
    engine = growth(e.t, e.elastic["tip"][:, 1], 0.15)
    print(f"gyro: pole {pole:.4g} /s, ours {ours:.4g}, Exudyn {engine:.4g}")
    assert pole > 0 and abs(ours / pole - 1) < 1e-2 and abs(engine / ours - 1) < 2e-2
