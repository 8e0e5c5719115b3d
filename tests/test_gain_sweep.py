"""A controller-gain sweep (``[sweep.gains]``, maneuver/gain_sweep.py), against what does not
come from it: the second-order closed form of a PD on a rigid joint, an individual
``maneuver run`` with one row's gain, and the critical gain of the control-structure
interaction of tests/test_csi.py (its closed form), where the sweep's rows must go from a
decaying to a growing first mode and, far past it, to a loop reported as diverged.
"""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np
import pytest
from helpers import HUB_PERTURBED
from scipy.optimize import brentq

from maneuver.cli import main as maneuver
from maneuver.gain_sweep import GainSpec, gain_table
from maneuver.results import read_results
from maneuver.scenario import load_scenario
from modal_db.build import build_database
from modal_db.database import open_database

LINK = Path(__file__).parent / "data" / "flexible_link.toml"

# --- (1) a rigid joint under PD ------------------------------------------------------------
# The link of flexible_link.toml 100 times stiffer (first hub-locked mode 372 Hz, against a
# loop at omega_n = 8 rad/s): a rigid joint to (omega_n / omega_1)^2 = 1.2e-5 times the
# link's share of the inertia. The stepped integrator at the grid's 1.25 ms.
RIGID = """
[slew]
duration = 1.5
[[slew.joints.hub]]
type = "move"
to_deg = 10.0
duration = 0.3
profile = "polynomial-345"
[control]
integrator = "stepped"
[control.joints.hub]
law = "pd"
kp = 125.0
kd = 16.0
rotor_inertia = 0.5
[sweep.gains]
joint = "hub"
kd = [12.0, 24.0]
"""
KP, ROTOR, MOVE, SLEW, END, BAND = 125.0, 0.5, 0.3, math.radians(10.0), 1.5, 0.02


def hub_inertia() -> float:
    """The rigid inertia about the hub's axis (kg m^2), by hand from the scenario's numbers:
    the hub body's 0.2; the link, rho A = 2700 x 5.372e-4 kg/m from 0.1 to 1.1 m,
    rho A (1.1^3 - 0.1^3) / 3, and its sections' rotary inertia rho I_z L (Rayleigh); the
    tip mass 0.5 kg at 1.1 m with its own 1e-4; the rotor. (Pinocchio's CRBA of the
    scenario's tree: the same 1.44872213 without the rotor.)"""
    rho_a = 2700.0 * 5.372e-4
    return 0.2 + rho_a * (1.1**3 - 0.1**3) / 3 + 2700.0 * 2.199e-7 + 0.5 * 1.1**2 + 1e-4 + ROTOR


def closed_form_error(J: float, kp: float, kd: float, t: np.ndarray) -> np.ndarray:
    """The tracking error e = q_r - q (rad) of J q'' = kp (q_r - q) + kd (q_r' - q') from
    rest, q_r the 3-4-5 move of SLEW over MOVE: J e'' + kd e' + kp e = J q_r'', so e is
    q_r'' convolved with the impulse response e^(-zeta omega_n t) sin(omega_d t) / omega_d,
    zeta = kd / (2 sqrt(kp J)), omega_n = sqrt(kp / J), omega_d = omega_n sqrt(1 - zeta^2);
    the integral by 60-point Gauss-Legendre (a polynomial times a smooth kernel: exact to
    round-off)."""
    wn = math.sqrt(kp / J)
    zeta = kd / (2 * math.sqrt(kp * J))
    s, wd = zeta * wn, wn * math.sqrt(1 - zeta**2)
    x, w = np.polynomial.legendre.leggauss(60)
    up = np.minimum(t, MOVE)[:, None]
    tau = 0.5 * up * (x + 1)
    u = tau / MOVE
    acc = SLEW / MOVE**2 * (60 * u - 180 * u**2 + 120 * u**3)  # q_r'' of 10u^3-15u^4+6u^5
    lag = t[:, None] - tau
    return 0.5 * up[:, 0] * ((np.exp(-s * lag) * np.sin(wd * lag) / wd * acc) @ w)


def closed_form_measures(J: float, kd: float) -> tuple[float, float, float]:
    """Settling time after the move (the last crossing of |e| = BAND x SLEW, by Brent on
    the closed form), overshoot (fraction of the slew) and peak |e| (rad), on 10 us."""
    t = np.linspace(0.0, END, 150_001)
    e = closed_form_error(J, KP, kd, t)
    u = np.clip(t / MOVE, 0, 1)
    q = SLEW * (10 * u**3 - 15 * u**4 + 6 * u**5) - e
    after = np.flatnonzero((t >= MOVE) & (np.abs(e) > BAND * SLEW))
    k = after[-1]
    assert k < len(t) - 1  # settled inside the window

    def f(x):
        return abs(closed_form_error(J, KP, kd, np.array([x]))[0]) - BAND * SLEW
    ts = brentq(f, t[k], t[k + 1], xtol=1e-13)
    return ts - MOVE, max(0.0, float((q - SLEW).max()) / SLEW), float(np.abs(e).max())


@pytest.fixture(scope="module")
def rigid(tmp_path_factory):
    folder = tmp_path_factory.mktemp("gains_rigid")
    path = folder / "rigid.toml"
    path.write_text(LINK.read_text().replace("youngs_modulus = 70.0e9",
                                             "youngs_modulus = 70.0e11") + RIGID)
    assert maneuver(["sweep", str(path), "-o", str(folder / "out")]) == 0
    with h5py.File(folder / "out" / "sweep.h5") as f:
        return {k: f[k][()] for k in f}


def test_rigid_pd_against_the_second_order_closed_form(rigid):
    # Achieved (kd 12 and 24): settling within 8e-6 s, overshoot 1.4e-6 of the slew, peak
    # error 7.0e-6 of itself (as at kd 8 and 16 on a first run). What bounds them: the
    # stepped integrator's second-order error, (omega_n dt)^2 / 12 = 8e-6 at dt = 1.25 ms,
    # and the link's flexibility, (omega_n / omega_1)^2 = 1.2e-5 of its share; the settling
    # time moves by that relative error over the envelope's decay rate (zeta omega_n = 3-6
    # /s: a few 1e-6 s), and the samples' linear crossing by (omega_d dt)^2 / 8 of a sample.
    # Bounds 3e-5 (s, fraction, relative): 4 to 20 times what is achieved.
    J = hub_inertia()
    assert np.all(rigid["diverged"] == 0)
    for i, kd in enumerate(rigid["hub_kd_Nms_per_rad"]):
        ts, over, peak = closed_form_measures(J, kd)
        zeta = kd / (2 * math.sqrt(KP * J))
        print(f"kd {kd:g} (zeta {zeta:.3f}): settling {rigid['hub_settling_s'][i]:.7g} s "
              f"(closed form {ts:.7g}), overshoot {rigid['hub_overshoot'][i]:.7g} ({over:.7g}),"
              f" peak error {rigid['hub_peak_tracking_error_rad'][i]:.7g} rad ({peak:.7g})")
        assert abs(rigid["hub_settling_s"][i] - ts) < 3e-5
        assert abs(rigid["hub_overshoot"][i] - over) < 3e-5
        assert abs(rigid["hub_peak_tracking_error_rad"][i] / peak - 1) < 3e-5
    # Not vacuous: more damping settles sooner and overshoots less, by a factor ~2.
    assert rigid["hub_settling_s"][1] < 0.7 * rigid["hub_settling_s"][0]
    assert rigid["hub_overshoot"][1] < 0.7 * rigid["hub_overshoot"][0]


# --- (2), (3) the control-structure interaction ------------------------------------------------
CSI = HUB_PERTURBED.format(duration=0.35, kp="6.0e4", kd=100.0, rotor=0.5)
#: The sweep's kp, as fractions of the critical gain.
FRACTIONS = (0.97, 1.03, 2.0)


def critical_gain(db) -> float:
    """kp_c = omega_1^2 L_1 / (c.P_1), c = n x r / |r|^2 at the tip r = (1.1, 0, 0) m
    (tests/test_csi.py's closed form)."""
    P = np.asarray(db.data["point_maps"][0, db.point_names.index("tip"), :3, 0])
    r = np.array([1.1, 0.0, 0.0])
    c = np.cross([0.0, 0.0, 1.0], r) / (r @ r)
    w = float(db.data["omega"][0, 0])
    return w * w * float(db.data["rigid_influence"][0, 0, 0]) / float(c @ P)


@pytest.fixture(scope="module")
def csi(tmp_path_factory):
    folder = tmp_path_factory.mktemp("gains_csi")
    path = folder / "csi.toml"
    path.write_text(LINK.read_text())
    build_database(path, folder / "csi.db.h5", workers=None, progress=False)
    kp_c = critical_gain(open_database(folder / "csi.db.h5", load_scenario(path)))
    gains = [f * kp_c for f in FRACTIONS]
    path.write_text(LINK.read_text() + CSI + f"[sweep.gains]\njoint = \"hub\"\nkp = {gains!r}\n")
    assert maneuver(["sweep", str(path), "-o", str(folder / "out")]) == 0
    with h5py.File(folder / "out" / "sweep.h5") as f:
        table = {k: f[k][()] for k in f}
    return folder, path, kp_c, table


def test_the_sweep_shows_the_critical_gain_and_a_diverged_row(csi, capsys):
    # Below kp_c the first mode decays, above it grows; at 2 kp_c it grows (at ~94 /s) past
    # the structure's span within the run: a row marked diverged, the sweep goes on. The
    # growth's zero by the secant between the rows at 0.97 and 1.03 kp_c: within 0.3 % of
    # the closed form, test_csi's bound for the same fit (measured 0.053 %, growth -5.5 and
    # +5.7 /s, as test_csi's own runs).
    _, _, kp_c, t = csi
    g = t["tip_growth_per_s"]
    print(f"kp / kp_c {FRACTIONS}: growth {g} /s, diverged {t['diverged']}")
    assert list(t["diverged"]) == [0, 0, 1]
    assert "span" in t["diverged_reason"][2].decode() and not t["diverged_reason"][0]
    assert np.isnan(t["hub_settling_s"][2]) and np.isnan(g[2])
    assert g[0] < 0 < g[1]
    kp = t["hub_kp_Nm_per_rad"]
    zero = kp[0] - g[0] * (kp[1] - kp[0]) / (g[1] - g[0])
    print(f"the table's critical kp {zero:.6g}, closed form {kp_c:.6g} "
          f"({100 * (zero / kp_c - 1):.3g} %)")
    assert abs(zero / kp_c - 1) < 3e-3


def test_a_row_is_the_run_with_its_gain(csi):
    # The row at 0.97 kp_c against `maneuver run` of the scenario with that kp, measured
    # here from its results file: the same path (run_slew) on the same database, so the same
    # numbers to round-off (measured: identical); bound 1e-12.
    folder, path, kp_c, t = csi
    kp = float(t["hub_kp_Nm_per_rad"][0])
    single = folder / "single.toml"
    single.write_text(LINK.read_text() + CSI.replace("kp = 6.0e4", f"kp = {kp!r}"))
    out = folder / "single.h5"
    assert maneuver(["run", str(single), "--db", str(folder / "csi.db.h5"), "-o", str(out),
                     "--fps", "0"]) == 0
    r = read_results(out)
    e = r.control["hub"]["tracking_error"]
    after = r.t >= 0.02 - 1e-12
    expect = {"hub_peak_tracking_error_rad": np.abs(e).max(),
              "hub_peak_torque_Nm": np.abs(r.control["hub"]["applied_torque"]).max(),
              "tip_peak_m": np.linalg.norm(r.elastic["tip"], axis=1).max(),
              "tip_residual_m": np.linalg.norm(r.elastic["tip"][after], axis=1).max()}
    for name, x in expect.items():
        print(f"{name}: sweep {t[name][0]:.15g}, run {x:.15g}")
        assert abs(t[name][0] - x) <= 1e-12 * abs(x), name


def test_a_scale_multiplies_every_gain():
    table = {"joints": {"hub": {"law": "pid", "kp": 10.0, "kd": 2.0, "ki": 0.5}}}
    assert gain_table(table, "hub", "scale", 3.0) == {"joints": {"hub": {
        "law": "pid", "kp": 30.0, "kd": 6.0, "ki": 1.5}}}
    assert table["joints"]["hub"]["kp"] == 10.0  # the file's table is left as it was


# --- (4) bad input ------------------------------------------------------------------------------
GAINS = '[sweep.gains]\njoint = "hub"\nkp = [1.0e4, 2.0e4]'
BAD = [  # (id, old, new, extra arguments, field named)
    ("gains not a table", GAINS, "[sweep]\ngains = 3", [], "sweep.gains"),
    ("unknown gains key", "kp = [", "kq = 1.0\nkp = [", [], "sweep.gains.kq"),
    ("no parameter", "kp = [1.0e4, 2.0e4]", "", [], "sweep.gains"),
    ("two parameters", "kp = [", "kd = [1.0]\nkp = [", [], "sweep.gains"),
    ("unknown joint", 'joint = "hub"', 'joint = "elbow"', [], "sweep.gains.joint"),
    ("joint not a string", 'joint = "hub"', "joint = 1", [], "sweep.gains.joint"),
    ("no joint", 'joint = "hub"\n', "", [], "sweep.gains.joint"),
    ("kp negative", "kp = [1.0e4, 2.0e4]", "kp = [-1.0e4]", [], "sweep.gains.kp"),
    ("kp zero", "kp = [1.0e4, 2.0e4]", "kp = [0.0, 1.0]", [], "sweep.gains.kp"),
    ("kp empty", "kp = [1.0e4, 2.0e4]", "kp = []", [], "sweep.gains.kp"),
    ("kp text", "kp = [1.0e4, 2.0e4]", 'kp = "high"', [], "sweep.gains.kp"),
    ("kp to < from", "kp = [1.0e4, 2.0e4]", "kp = { from = 2.0, to = 1.0, count = 3 }", [],
     "sweep.gains.kp.to"),
    ("kp count 0", "kp = [1.0e4, 2.0e4]", "kp = { from = 1.0, to = 2.0, count = 0 }", [],
     "sweep.gains.kp.count"),
    ("kp count huge", "kp = [1.0e4, 2.0e4]", "kp = { from = 1.0, to = 2.0, count = 100000 }",
     [], "sweep.gains.kp.count"),
    ("kp spacing", "kp = [1.0e4, 2.0e4]",
     'kp = { from = 1.0, to = 2.0, count = 3, spacing = "cubic" }', [],
     "sweep.gains.kp.spacing"),
    ("kd log from 0", "kp = [1.0e4, 2.0e4]",
     'kd = { from = 0.0, to = 2.0, count = 3, spacing = "log" }', [], "sweep.gains.kd.from"),
    ("kd negative", "kp = [1.0e4, 2.0e4]", "kd = [1.0, -2.0]", [], "sweep.gains.kd"),
    ("ki on a PD", "kp = [1.0e4, 2.0e4]", "ki = [1.0]", [], "sweep.gains.ki"),
    ("scale zero", "kp = [1.0e4, 2.0e4]", "scale = [0.0]", [], "sweep.gains.scale"),
    ("band of 1.5", "kp = [", "band = 1.5\nkp = [", [], "sweep.gains.band"),
    ("band negative", "kp = [", "band = -0.02\nkp = [", [], "sweep.gains.band"),
    ("durations too", GAINS, "[sweep]\ndurations = [1.0]\n" + GAINS, [], "sweep.durations"),
    ("unknown sweep key", GAINS, "[sweep]\nfoo = 1\n" + GAINS, [], "sweep.foo"),
    ("unknown point", GAINS, '[sweep]\npoints = ["elbow"]\n' + GAINS, [], "sweep.points"),
    ("no [control]", CSI[CSI.index("[control"):], "", [], "sweep.gains.joint"),
    ("no time after the move", "duration = 0.35", "duration = 0.02", [], "slew.duration"),
    ("--find-shortest", GAINS, GAINS, ["--find-shortest", "--max-residual", "1e-3"],
     "--find-shortest"),
]


@pytest.mark.parametrize("old,new,extra,field", [c[1:] for c in BAD], ids=[c[0] for c in BAD])
def test_bad_gain_sweep_input(tmp_path, capfd, old, new, extra, field):
    text = LINK.read_text() + CSI + GAINS + "\n"
    assert old in text
    path = tmp_path / "s.toml"
    path.write_text(text.replace(old, new, 1))
    before = sorted(p.name for p in tmp_path.iterdir())
    status = maneuver(["sweep", str(path), "-o", str(tmp_path / "out")] + extra)
    _, err = capfd.readouterr()
    lines = err.strip().splitlines()
    assert status == 2, err
    assert len(lines) == 1 and len(lines[0]) <= 300, err
    assert field in err and "s.toml" in err and "Traceback" not in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no database, no output


def test_the_table_and_plot_of_a_sweep_with_empty_measures(tmp_path):
    # The writer alone, on rows made here: log-spaced gains (a log axis), a diverged row
    # (NaN measures) and a growth rate that no row has (a slow mode: fewer than three maxima
    # in the window's second half, as on the hub with appendages): the plot's empty panel
    # must not stop the set (it did: matplotlib refuses a log axis with no data).
    from maneuver.gain_sweep import GainResult
    from maneuver.results import write_gain_sweep

    spec = GainSpec("hub", "scale", (0.25, 1.0, 4.0), 0.02, ("tip",), None)
    m, col = 3, np.array([1.0, 2.0, np.nan])
    res = GainResult(spec, np.array(spec.values), np.array([False, False, True]),
                     ("", "", "a line"), col, col, col, col, col[:, None], col[:, None],
                     col[:, None], np.full((m, 1), np.nan), col, "s.toml", 0.3, 0.17)
    paths = write_gain_sweep(tmp_path, res, "title")
    assert [p.name for p in paths] == ["sweep.csv", "sweep.h5", "sweep.png"]
    rows = (tmp_path / "sweep.csv").read_text().splitlines()
    assert rows[0].startswith("hub_scale,diverged,hub_settling_s,hub_overshoot,")
    assert len(rows) == 4 and rows[3].split(",")[1] == "1" and "nan" in rows[3]
    with h5py.File(paths[1]) as f:
        assert f["diverged_reason"][2].decode() == "a line" and f.attrs["gain"] == "scale"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep.csv", "sweep.h5", "sweep.png"]
