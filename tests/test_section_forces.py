"""Section forces and stresses: the database's maps (``[database] section_forces``), their
recovery along a slew (mode displacement, mode acceleration) and the stresses of
``[stresses]``, each against a closed form or the uncut FE solution."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
from conftest import RHO, A, I, beam_table
from helpers import scenario_toml

from maneuver.cli import main as maneuver
from maneuver.results import read_results, write_results
from maneuver.run import run_slew
from maneuver.scenario import load_scenario
from maneuver.section_loads import element_slices, peak_bending
from maneuver.stresses import SectionShape, stresses
from modal_db.assembly import assemble
from modal_db.build import build_database
from modal_db.database import open_database
from modal_db.section_forces import body_axes_field, both_ends, element_section_forces

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
L, P = 2.0, 100.0


def _cantilever(planar: bool = False, elements: int = 10, zeta: float = 0.0) -> dict:
    """A clamped steel cantilever along x (conftest's section) with unit tip loads along y
    and z, ramped to P in 0.01 s and held, and a database of its one configuration."""
    ramp = {"type": "ramp", "peak": P, "rise_time": 0.01, "after": "hold"}
    return {
        "base": {"type": "clamped", "planar": planar},
        "bodies": {"B": beam_table(length=L, elements=elements)},
        # Revolute (locked in the modes): a joint that turns the whole structure needs no
        # grid, and gives the database its one configuration.
        "joints": {"root": {"type": "revolute", "parent": "base", "child": "B",
                            "axis": [0.0, 0.0, 1.0]}},
        "points": {"tip": {"body": "B", "at": [L, 0.0, 0.0]}},
        "loads": {"Py": {"point": "tip", "direction": [0.0, 1.0, 0.0], "profile": ramp},
                  "Pz": {"point": "tip", "direction": [0.0, 0.0, 1.0], "profile": ramp}},
        "database": {"modes": 4, "guard": 2, "section_forces": True},
        "slew": {"duration": 0.5, "loads": ["Py"], "model": "quasistatic",
                 "damping_ratio": zeta},
    }


def _build(tmp_path, data: dict, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(scenario_toml(data))
    return build_database(path, progress=False).path


@pytest.fixture(scope="module")
def cantilever_db(tmp_path_factory):
    return _build(tmp_path_factory.mktemp("cantilever"), _cantilever())


def test_static_tip_load_closed_form(cantilever_db):
    """K^-1 f of a tip load: M = P (L - x), V = P along the whole beam, both planes
    (the cubic shapes hold an end-loaded beam's exact deflection, its moment being linear):
    measured 2e-13 of P L and 8e-13 of P, bounds 2e-12 and 5e-12 (round-off of one
    factorization of a 60-DOF stiffness)."""
    db = open_database(cantilever_db)
    s1 = db.data["static_section_forces"][0]  # (E, 6, C) at end 1; columns Py, Pz, q'', q'q'
    assert s1.shape == (10, 6, 4)
    s = np.moveaxis(both_ends(np.moveaxis(s1, -1, 0), np.full(10, L / 10)), 0, -1)
    x = np.linspace(0.0, L, 11)
    ends = np.stack([x[:-1], x[1:]], axis=1)  # (E, 2) stations
    y, z = s[..., 0], s[..., 1]
    tol = 1e-12 * L
    np.testing.assert_allclose(y[..., 5], L - ends, atol=tol)  # M_z = P (L - x)
    np.testing.assert_allclose(y[..., 1], 1.0, atol=5e-12)  # V_y = P
    np.testing.assert_allclose(z[..., 4], -(L - ends), atol=tol)  # M_y = -P (L - x)
    np.testing.assert_allclose(z[..., 2], 1.0, atol=5e-12)  # V_z = P
    for c in (0, 3):  # no axial force, no torsion
        np.testing.assert_allclose(s[..., c, :2], 0.0, atol=5e-12)


def test_tip_load_along_the_run_mode_acceleration(cantilever_db, tmp_path):
    """A run with a tip load ramped to P and held, heavily damped (zeta = 0.99: the first
    mode, 128 rad/s, decays by e^-63 in 0.5 s): mode acceleration gives the static root moment
    P L and shear P (measured 5e-14 and 7e-13, bound 1e-11: round-off; the issue asks
    1e-6), and the root stress of a 0.1 m square M c / I (c = 0.05 m) to the same; mode
    displacement with 4 modes misses the static share of the modes left out."""
    data = _cantilever(zeta=0.99)
    data["stresses"] = {"B": {"shape": "rectangle", "width": 0.1, "height": 0.1,
                              "allowable_stress": 2.5e8}}
    scen_path = tmp_path / "c.toml"
    scen_path.write_text(scenario_toml(data))
    r = run_slew(load_scenario(scen_path), db_path=str(cantilever_db), fps=None)
    s = r.sections["B"]
    assert s.recovery == "mode-acceleration"
    root = s.forces[-1, 0, 0]
    assert abs(root[5] - P * L) <= 1e-11 * P * L
    assert abs(root[1] - P) <= 1e-11 * P
    sigma = P * L * 0.05 / I
    assert abs(s.stress[-1, 0, 0, 0] - sigma) <= 1e-11 * sigma
    m, e, end, when = peak_bending(s.forces, r.t)
    assert (e, end) == (0, 0)
    # The printed peak: each mode overshoots a step by exp(-pi zeta / sqrt(1 - zeta^2))
    # = 2.7e-10 of its share at zeta = 0.99 (a ramp by less); measured 2.8e-10 of P L.
    assert abs(m - P * L) <= 3e-9 * P * L
    md = run_slew(_edited(scen_path, {"recovery": "mode-displacement"}),
                  db_path=str(cantilever_db), fps=None).sections["B"]
    gap = abs(md.forces[-1, 0, 0, 5] - P * L) / (P * L)
    assert 1e-5 < gap < 0.05, gap  # the 4 modes' truncation of the static root moment


def _edited(path: Path, stresses_table: dict):
    import tomllib

    data = tomllib.loads(path.read_text())
    data.setdefault("stresses", {}).update(stresses_table)
    path.write_text(scenario_toml(data))
    return load_scenario(path)


def test_rotating_beam_centrifugal_axial_force(tmp_path):
    """A uniform beam turning about z at its root at rate W: the static response to the
    centrifugal load (the velocity-product column, times -W^2) has the axial force
    N(x) = rho A W^2 (L^2 - x^2) / 2 (the part beyond x, of mass rho A per length, turning
    about the root: N(x) = int_x^L rho A W^2 s ds); a rod element's end force is its mean
    over the element, and linear rod elements with consistent loads are exact at the
    nodes, so the element mean of the closed form holds: measured 1.7e-11, bound 2e-10
    (the central differences of the Jacobian, step 1e-5 rad, truncate at ~1e-10)."""
    data = copy.deepcopy(_cantilever(planar=True, elements=6))
    data["loads"] = {}
    data["slew"] = {"duration": 1.0}
    db = open_database(_build(tmp_path, data))
    s = db.data["static_section_forces"][0]  # (E, 6, C) at end 1; columns q'' , q'q'
    assert s.shape[-1] == 2
    W = 3.0
    N = -W**2 * s[:, 0, 1]  # (E,), both ends alike (both_ends)
    x = np.linspace(0.0, L, 7)
    le = np.diff(x)
    mean = RHO * A * W**2 / 2 * (L**2 - (x[1:] ** 3 - x[:-1] ** 3) / (3 * le))
    np.testing.assert_allclose(N, mean, rtol=2e-10)


def _l_beam(tmp_path, modes: int) -> Path:
    """The paper's L-beam (case 2, the shipped unfold's bodies and loads) held at 90 deg,
    its ramp load applied, a database of `modes` modes at that one configuration."""
    text = (SCENARIOS / "l_beam_unfold.toml").read_text().split("# System modes every")[0]
    text += f"""
[database]
modes = {modes}
guard = 2
section_forces = true

[database.joints.elbow]
values_deg = [90.0]

[slew]
duration = 6.0
loads = ["ramp"]
model = "quasistatic"
"""
    path = tmp_path / f"l_{modes}.toml"
    path.write_text(text)
    build_database(path, progress=False)
    return path


def _exact_ramp(st, t: np.ndarray, peak: float, rise: float) -> np.ndarray:
    """The uncut FE solution of the L-beam under the ramp: every mode of K, M (dense
    eigh), each with the closed-form undamped response to a ramp-and-hold,
    eta = (p / w^2) g(t), g = t/T - sin(w t)/(w T) (t <= T), g = 1 - (sin(w t) -
    sin(w (t - T)))/(w T) after; returns the full reduced displacement (nt, n)."""
    from modal_db.loads import load_vector

    asm = assemble(st, st.scenario.q0)
    K, M = asm.K.toarray(), asm.M.toarray()
    lam, phi = sla.eigh(K, M)
    w = np.sqrt(lam)
    f = load_vector(st, asm, next(ld for ld in st.scenario.loads if ld.name == "ramp"))
    p = peak * (phi.T @ f) / lam
    tt = t[:, None]
    g = np.where(tt <= rise, tt / rise - np.sin(w * tt) / (w * rise),
                 1 - (np.sin(w * tt) - np.sin(w * (tt - rise))) / (w * rise))
    return (g * p) @ phi.T, asm


def test_l_beam_root_moment_mode_acceleration_converges_faster(tmp_path):
    """The paper's L-beam under its ramp (50 N in 2 s at B2's tip): B1's and B2's root
    bending moments with 6, 12 and 24 modes, mode displacement and mode acceleration,
    against the uncut FE solution (every mode, closed-form ramp response). Mode
    acceleration is the closer at every count and converges faster; the bounds are the
    measured errors (printed by -s) with a margin of 3."""
    errors = {}
    for modes in (6, 12, 24):
        path = _l_beam(tmp_path, modes)
        scen = load_scenario(path)
        runs = {}
        for rec in ("mode-displacement", "mode-acceleration"):
            scen = _edited(path, {"recovery": rec})
            runs[rec] = run_slew(scen, fps=None)
        r = runs["mode-acceleration"]
        st = structure_of_file(path)
        u, asm = _exact_ramp(st, r.t, 50.0, 2.0)
        exact = element_section_forces(st, body_axes_field(st, asm, u.T))  # (E, 2, 6, nt)
        sl = element_slices(st)
        for body in ("B1", "B2"):
            ref = exact[sl[body].start, 0, 5]
            for rec, run in runs.items():
                got = run.sections[body].forces[:, 0, 0, 5]
                errors[body, rec, modes] = float(np.abs(got - ref).max() / np.abs(ref).max())
    for k, v in sorted(errors.items()):
        print(k, f"{v:.3g}")
    # Measured (max over 6 s / peak): B1 MA 4.2e-4, 2.4e-5, 2.3e-6, MD 5.3e-3, 4.1e-3,
    # 3.1e-4; B2 MA 1.8e-4, 1.6e-5, 3.2e-7, MD 1.4e-2, 2.1e-3, 1.3e-4.
    measured = {"B1": (4.2e-4, 2.4e-5, 2.3e-6), "B2": (1.8e-4, 1.6e-5, 3.2e-7)}
    for body, bound in measured.items():
        for modes, b in zip((6, 12, 24), bound):
            assert errors[body, "mode-acceleration", modes] <= 3 * b
    for body in ("B1", "B2"):
        for modes in (6, 12, 24):
            assert errors[body, "mode-acceleration", modes] < errors[body, "mode-displacement",
                                                                     modes]
        ma = [errors[body, "mode-acceleration", k] for k in (6, 12, 24)]
        md = [errors[body, "mode-displacement", k] for k in (6, 12, 24)]
        assert ma[2] / ma[0] < md[2] / md[0]  # faster


def structure_of_file(path: Path):
    from modal_db.structure import build_structure

    return build_structure(load_scenario(path))


def test_results_file_round_trip(cantilever_db, tmp_path):
    """The section forces, stations and stresses written to /outputs/<body> read back as
    they were (bitwise: float64 both ways)."""
    data = _cantilever()
    data["stresses"] = {"B": {"shape": "round", "diameter": 0.12, "allowable_stress": 1e8}}
    path = tmp_path / "c.toml"
    path.write_text(scenario_toml(data))
    r = run_slew(load_scenario(path), db_path=str(cantilever_db), fps=None)
    write_results(tmp_path / "r.h5", r)
    back = read_results(tmp_path / "r.h5")
    assert set(back.elastic) == {"tip"} and set(back.sections) == {"B"}
    a, b = r.sections["B"], back.sections["B"]
    assert np.array_equal(a.forces, b.forces) and np.array_equal(a.stress, b.stress)
    assert np.array_equal(a.stations, b.stations) and b.allowable == 1e8
    assert b.recovery == "mode-acceleration"
    np.testing.assert_allclose(b.stations[:, 0], np.linspace(0, L, 11)[:-1], atol=1e-15)


def test_round_and_rectangle_stresses_closed_forms():
    """sigma = N/A + M c / I and tau = T r / J on a round section; tau_max of a square in
    torsion T / (0.208 a^3) (Timoshenko & Goodier, Theory of Elasticity, torsion of
    rectangular bars: k1 = 0.208 for b/a = 1; Roark's fit agrees to 0.1 %); von Mises
    sqrt(sigma^2 + 3 tau^2)."""
    d = 0.1
    Ar, Ir, Jr = math.pi * d**2 / 4, math.pi * d**4 / 64, math.pi * d**4 / 32
    rnd = SectionShape("B", "round", {"diameter": d}, Ar, Ir, Ir, Jr)
    f = np.array([1e3, 0.0, 0.0, 50.0, 30.0, -40.0])  # N, Vy, Vz, T, My, Mz
    sig, tau, vm = stresses(rnd, f)
    assert sig == pytest.approx(1e3 / Ar + 50.0 * (d / 2) / Ir, rel=1e-12)
    assert tau == pytest.approx(50.0 * (d / 2) / Jr, rel=1e-12)
    assert vm == pytest.approx(math.sqrt(sig**2 + 3 * tau**2), rel=1e-12)
    sq = SectionShape("B", "rectangle", {"width": d, "height": d}, d * d, d**4 / 12,
                      d**4 / 12, 0.1406 * d**4)
    _, tau, _ = stresses(sq, np.array([0.0, 0.0, 0.0, 50.0, 0.0, 0.0]))
    assert tau == pytest.approx(50.0 / (0.208 * d**3), rel=2e-3)  # the table's 3 digits


BAD = {  # [stresses] table -> the field the one line names
    "allowable zero": ({"B": {"shape": "round", "diameter": 0.1, "allowable_stress": 0.0}},
                       "stresses.B.allowable_stress"),
    "allowable negative": ({"B": {"shape": "round", "diameter": 0.1,
                                  "allowable_stress": -1e8}}, "stresses.B.allowable_stress"),
    "allowable nan": ({"B": {"shape": "round", "diameter": 0.1,
                             "allowable_stress": float("nan")}}, "stresses.B.allowable_stress"),
    "allowable inf": ({"B": {"shape": "round", "diameter": 0.1,
                             "allowable_stress": float("inf")}}, "stresses.B.allowable_stress"),
    "no shape": ({"B": {"diameter": 0.1}}, "stresses.B.shape"),
    "unknown shape": ({"B": {"shape": "hexagon"}}, "stresses.B.shape"),
    "tube without diameter": ({"B": {"shape": "tube"}}, "stresses.B.outer_diameter"),
    "rectangle without height": ({"B": {"shape": "rectangle", "width": 0.1}},
                                 "stresses.B.height"),
    "rectangle zero width": ({"B": {"shape": "rectangle", "width": 0.0, "height": 0.1}},
                             "stresses.B.width"),
    "general without torsion": ({"B": {"shape": "general", "section_modulus_y": 1e-4,
                                       "section_modulus_z": 1e-4}},
                                "stresses.B.torsion_modulus"),
    "a field of another shape": ({"B": {"shape": "round", "diameter": 0.1, "width": 0.1}},
                                 "stresses.B.width"),
    "unknown body": ({"C": {"shape": "round", "diameter": 0.1}}, "stresses.C"),
    "unknown recovery": ({"recovery": "guess"}, "stresses.recovery"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_stresses_is_one_line(case, cantilever_db, tmp_path, capsys):
    table, field = BAD[case]
    data = _cantilever()
    data["stresses"] = table
    path = tmp_path / "bad.toml"
    path.write_text(scenario_toml(data))
    out = tmp_path / "out" / "r.h5"
    status = maneuver(["run", str(path), "--db", str(cantilever_db), "-o", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and field in err[0] and "bad.toml" in err[0], err
    assert not out.parent.exists() or not any(out.parent.iterdir())


def test_stresses_without_section_forces_in_the_database(tmp_path, capsys):
    """[stresses] on a database built without section forces: one line naming the
    database and the switch, exit 2, nothing written."""
    data = _cantilever()
    data["database"]["section_forces"] = False
    db = _build(tmp_path, data)
    data["stresses"] = {"B": {"shape": "round", "diameter": 0.1}}
    path = tmp_path / "bad.toml"
    path.write_text(scenario_toml(data))
    out = tmp_path / "out" / "r.h5"
    status = maneuver(["run", str(path), "--db", str(db), "-o", str(out)])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("maneuver:")]
    assert status == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert db.name in lines[0] and "section_forces = true" in lines[0], err
    assert not out.exists()


def _with_section_forces(text: str) -> str:
    """A shipped scenario's text with section forces in its database and a [stresses]
    section (so that Exudyn reads its beams' section forces too)."""
    return text.replace("[database]\n", "[database]\nsection_forces = true\n", 1) + "\n[stresses]\n"


def _element_shear_error(sm, ex, body: str, comp: int, element: int = 0) -> float:
    """Largest |ours - Exudyn's| of an element's shear (comp 1: V_y, 2: V_z) over the run, a
    fraction of our peak. Ours comes from the element's stiffness, constant along it,
    (M_1 - M_2) / l: the element's mean shear (for a uniform load along it exactly its
    midpoint value, the consistent nodal load being half the element's), not the shear at
    its node where a load is spread along the element (its own inertia; a stretched beam's
    N kappa, below). So Exudyn's is taken at the element's middle too, the mean of its two
    end values (maneuver/exudyn_sections.py; with two pieces an element exactly their
    mean). Both are the shear normal to the deformed axis: Exudyn's ForceLocal resolves
    the section force in the cross-section's current frame, ours is -dM/dx, not the
    body-axes force Q + N w'."""
    ours = sm.sections[body].forces[:, element, 0, comp]
    theirs = np.interp(sm.t, ex.t, ex.sections[body].forces[:, element, :, comp].mean(axis=-1))
    return float(np.abs(ours - theirs).max() / np.abs(ours).max())


@pytest.fixture(scope="module")
def unfold_runs(tmp_path_factory):
    """The shipped unfold (25.7 s, complete model) with section forces: system modes
    (mode acceleration) and Exudyn, each run once for the module."""
    pytest.importorskip("exudyn")
    path = tmp_path_factory.mktemp("unfold") / "unfold.toml"
    path.write_text(_with_section_forces((SCENARIOS / "l_beam_unfold.toml").read_text()))
    scen = load_scenario(path)
    return run_slew(scen, fps=None), run_slew(scen, method="exudyn", fps=None)


def test_unfold_b2_root_moment_against_exudyn(unfold_runs):
    """The shipped unfold: B2's root bending moment M_z by mode acceleration against
    Exudyn's geometrically exact beams (the independent engine), two ways. (1) The elbow,
    a hinge at B2's root node with nothing else attached, transmits exactly that moment,
    and Exudyn reports it as its drive's torque (its Lagrange multiplier): measured 0.13 %
    of the peak (69.0 N m). (2) Exudyn's own beams' section moment (a [stresses] section
    asks for it, maneuver/exudyn_sections.py: each piece's midpoint, extrapolated to the
    element's end), at B2's root and B1's: measured 0.12 % and 0.18 % of their peaks (69.0,
    168.3 N m). 2 % the acceptance bound; ours 0.5 %, 3-4x the measured (Exudyn's linear
    beams with 2 pieces per element and its time step, docs/exudyn.md, are ~0.1 % off the
    FE model). The engine's two routes agree to 2.2e-4 of the peak (bound 1e-3): the
    extrapolation's error, 3 h^2 M'' / 8."""
    sm, ex = unfold_runs
    m2 = sm.sections["B2"].forces[:, 0, 0, 5]
    # Our section convention: the part beyond (B2) on the part before, so M_z = -tau.
    tau = np.interp(sm.t, ex.t, ex.torque[:, 0])
    err = float(np.abs(m2 + tau).max() / np.abs(m2).max())
    assert err <= 0.005, err  # 4x the measured 0.13 % (the acceptance asks 2 %)
    assert ex.sections["B2"].recovery == "exudyn"
    beams = {}
    for body in ("B1", "B2"):
        ours = sm.sections[body].forces[:, 0, 0, 5]
        theirs = np.interp(sm.t, ex.t, ex.sections[body].forces[:, 0, 0, 5])
        beams[body] = float(np.abs(ours - theirs).max() / np.abs(ours).max())
    inner = float(np.abs(np.interp(sm.t, ex.t, ex.sections["B2"].forces[:, 0, 0, 5]) + tau)
                  .max() / np.abs(m2).max())
    print(f"\nunfold root moments against Exudyn's beams: B1 {beams['B1']:.2e}, B2 "
          f"{beams['B2']:.2e}; Exudyn's beam against its drive torque {inner:.1e}")
    assert beams["B1"] <= 0.005 and beams["B2"] <= 0.005, beams
    assert inner <= 1e-3


def test_unfold_root_shears_against_exudyn(unfold_runs):
    """The unfold's root shears V_y of B1 and B2 (the stations of the moment test) against
    Exudyn's beams' at the root elements' middles (:func:`_element_shear_error`): measured
    0.38 % and 0.74 % of their peaks (10.0 and 10.2 N; at the elements' ends 0.40 % and
    0.36 %). Bound 1 %, 1.3x the larger: the moments agree to 0.12-0.18 % (Exudyn's mesh
    and step), the shears' rest is the second-order difference between the two sides'
    element values (not split further here)."""
    sm, ex = unfold_runs
    err = {body: _element_shear_error(sm, ex, body, 1) for body in ("B1", "B2")}
    print(f"\nunfold root shears against Exudyn's beams: B1 {err['B1']:.2e}, B2 {err['B2']:.2e}")
    assert err["B1"] <= 0.01 and err["B2"] <= 0.01, err


@pytest.fixture(scope="module")
def kane_runs(tmp_path_factory):
    """(rate, modes) -> (system modes, Exudyn): the shipped Kane spin-up to that final rate
    with section forces on a database of that many modes, each run once for the module.
    Exudyn's run is the shipped 4 modes' for every count (its step follows our highest
    mode, and our truncation is what a count changes)."""
    pytest.importorskip("exudyn")
    d = tmp_path_factory.mktemp("kane")
    runs = {}

    def get(rate: float, modes: int = 4):
        if (rate, modes) not in runs:
            text = _with_section_forces((SCENARIOS / "kane_spinup.toml").read_text())
            text = text.replace("rate_deg_s = 114.59155902616465",
                                f"rate_deg_s = {math.degrees(rate)!r}")
            text = text.replace("section_forces = true\nmodes = 4\n",
                                f"section_forces = true\nmodes = {modes}\n", 1)
            path = d / f"kane_{rate:g}_{modes}.toml"
            path.write_text(text)
            scen = load_scenario(path)
            ex = (run_slew(scen, method="exudyn", fps=None) if modes == 4
                  else get(rate)[1])
            runs[rate, modes] = run_slew(scen, fps=None), ex
        return runs[rate, modes]

    return get


@pytest.mark.parametrize("rate,bound", [(2.0, 0.01), (6.0, 0.03)])
def test_kane_spinup_root_loads(kane_runs, rate, bound):
    """The shipped Kane spin-up (a 10 m beam on a light hub, spun up in 15 s, then held) at
    2 and 6 rad/s: the root bending moment by mode acceleration against Exudyn's spin-drive
    torque less the hub's own I alpha (0.01 kg m^2: the drive turns the hub and, through
    its root, the beam); measured 0.32 % and 2.6 % of the peak (106.6 and 315.9 N m; at 6
    rad/s, above the beam's first frequency of 3.8 rad/s, the 4 modes' truncation of the
    centrifugal stiffening near the root: test_kane_spinup_root_shear_converges_with_modes).
    The root axial force held at the final rate against the element mean of the
    centrifugal closed form rho A W^2 (L^2 - x^2) / 2 over the first element: measured
    1.7e-11, bound 2e-10 (the static response is linear in W^2 and exact at the nodes, the
    Jacobian's central differences truncate at ~1e-10; the axial modes are not excited).
    Against Exudyn's own beams' section forces at the root (maneuver/exudyn_sections.py):
    the bending moment within 0.30 % and 2.45 % of its peak, the axial force 0.51 % and
    0.44 % of its peak (240, 2157 N), bound 1 % for the axial force (the acceptance asks 3
    %: its share of 0.13 % is our root value being the first element's mean, 2157.19 N at 6
    rad/s, where Exudyn's is extrapolated to the root, 2161.9 N, the closed form 2160 N plus
    the stretch)."""
    sm, ex = kane_runs(rate)
    f = sm.sections["beam"].forces[:, 0, 0]
    tau = np.interp(sm.t, ex.t, ex.torque[:, 0]) - 0.01 * sm.qdd[:, 0]
    err = float(np.abs(f[:, 5] + tau).max() / np.abs(f[:, 5]).max())
    assert err <= bound, err
    le, Lb, rhoA = 10.0 / 16, 10.0, 3000.0 * 4.0e-4
    mean = rhoA * rate**2 / 2 * (Lb**2 - le**2 / 3)
    assert abs(f[-1, 0] - mean) <= 2e-10 * mean
    g = ex.sections["beam"].forces[:, 0, 0]
    beam = {c: float(np.abs(f[:, c] - np.interp(sm.t, ex.t, g[:, c])).max()
                     / np.abs(f[:, c]).max()) for c in (0, 5)}
    print(f"\nKane at {rate} rad/s against Exudyn's beams: root moment {beam[5]:.2e}, "
          f"axial force {beam[0]:.2e} of their peaks")
    assert beam[5] <= bound and beam[0] <= 0.01, beam


@pytest.mark.parametrize("rate,bound_4,bound_16", [(2.0, 0.045, 0.005), (6.0, 0.25, 0.022)])
def test_kane_spinup_root_shear_converges_with_modes(kane_runs, rate, bound_4, bound_16):
    """The Kane spin-up's root shear V_y against Exudyn's beams' at the root element's
    middle (:func:`_element_shear_error`), with the shipped 4 modes and with 16: measured
    3.6 % and 0.35 % of the peak (17.0 N) at 2 rad/s, 22.6 % and 1.7 % (75.0 N) at 6 rad/s
    (8 and 12 modes: 1.2 %, 0.68 % and 7.0 %, 3.6 %; the root moment's 2.45 % at 6 rad/s
    falls to 0.19 % with 16). Ours is the side that is off, and by its modes alone: the
    centrifugal tension N stiffens the beam near its clamp, where the shear normal to the
    deformed axis falls along the beam by N kappa per metre; the unstiffened cantilever's
    first modes do not hold that curvature, and the static correction of mode
    acceleration, K^-1 F without the geometric stiffness, does not add it (mode
    displacement is as far off, 23.1 % at 6 rad/s). At 6 rad/s and t = 8 s: Exudyn's
    shear -78.2 N at the root and -68.8 N 0.625 m out (its first element's mean -73.5),
    ours -63.8 N in that element and -62.3 N in the next; our full-order floating-frame
    reference (the same FE model, every mode) -73.4 N, and over the whole run 0.43 % of
    the peak from Exudyn's shear and 0.12 % from its moment (at 2 rad/s 0.16 % and 0.03
    %; measured once, too slow for the suite). Bounds 1.1-1.4x the measured; and the
    error falls at least 8x from 4 to 16 modes (measured 10x and 13x)."""
    err = {m: _element_shear_error(*kane_runs(rate, m), "beam", 1) for m in (4, 16)}
    sm, ex = kane_runs(rate, 16)
    moment = float(np.abs(sm.sections["beam"].forces[:, 0, 0, 5] - np.interp(
        sm.t, ex.t, ex.sections["beam"].forces[:, 0, 0, 5])).max()
        / np.abs(sm.sections["beam"].forces[:, 0, 0, 5]).max())
    print(f"\nKane at {rate} rad/s, root shear against Exudyn's beams: 4 modes {err[4]:.2e}, "
          f"16 modes {err[16]:.2e} (root moment {moment:.2e})")
    assert err[4] <= bound_4 and err[16] <= bound_16, err
    assert err[16] <= err[4] / 8, err
    assert moment <= 0.005, moment  # measured 0.035 % and 0.19 %: the truncation's rest


def test_summary_lines_printed(cantilever_db, tmp_path, capsys):
    """The lines maneuver run prints for a body with [stresses]: the peak bending moment
    P L at the root (zeta = 0.99, as above), its von Mises stress M c / I of a 0.1 m square
    (no torsion: sigma itself) and the margin allowable / sigma - 1, to the 4 digits
    printed."""
    data = _cantilever(zeta=0.99)
    data["stresses"] = {"B": {"shape": "rectangle", "width": 0.1, "height": 0.1,
                              "allowable_stress": 5e6}}
    path = tmp_path / "c.toml"
    path.write_text(scenario_toml(data))
    assert maneuver(["run", str(path), "--db", str(cantilever_db), "-o",
                     str(tmp_path / "r.h5"), "--fps", "0"]) == 0
    out = capsys.readouterr().out
    sigma = P * L * 0.05 / I
    assert (f"B: peak bending moment {P * L:.4g} N m at element 1 end 1 (0 m)" in out
            and "(mode-acceleration)" in out), out
    assert f"B: peak von Mises stress {sigma:.4g} Pa at element 1 end 1 (0 m)" in out, out
    assert f"margin of safety {5e6 / sigma - 1:.3g}" in out, out


def test_nastran_deck_element_forces_equal_the_toml_beams(tmp_path):
    """A CBAR/PBAR deck (PARAM,COUPMASS,1) and the TOML beam of the same section and mesh
    (test_nastran's pair, at the elbow's 30 deg and the wrist's 20 deg): the static section
    forces of a 3D tip load and of the joints' inertial loads agree element by element (in
    the mesh's element axes): measured 4.6e-11 of their largest, bound 5e-10 (the two
    models' matrices agree to 4e-16 of their largest entry, and K^-1 amplifies that by the
    stiffness' conditioning)."""
    pytest.importorskip("pyNastran")
    from test_nastran import B2_BEAM, B2_DECK, TOML_HEAD, WRIST_TOML, bar_deck

    from modal_db.section_forces import static_section_forces

    bar_deck(tmp_path / "b2.bdf")
    load = ('\n[loads.push]\npoint = "tip"\ndirection = [0.3, 0.5, 0.8]\n'
            '[loads.push.profile]\ntype = "step"\nmagnitude = 1.0\n')
    toml = TOML_HEAD + B2_BEAM + WRIST_TOML.format(at="at = [1.5, 0.0, 0.0]") + load
    deck = TOML_HEAD + B2_DECK + WRIST_TOML.format(at="grid = 6") + load
    got = {}
    for name, text in (("toml", toml), ("deck", deck)):
        path = tmp_path / f"{name}.toml"
        path.write_text(text)
        st = structure_of_file(path)
        asm = assemble(st, st.scenario.q0)
        got[name] = static_section_forces(st, asm)[element_slices(st)["B2"]]
    a, b = got["toml"], got["deck"]
    assert a.shape == b.shape and a.shape[-1] == 1 + 2 + 4  # the load, q'', q'q'
    d = float(np.abs(a - b).max() / np.abs(a).max())
    print(f"deck against TOML beams, static section forces: {d:.2e}")
    assert d <= 5e-10


def test_lattice_cut_carries_the_tip_load(tmp_path):
    """A 4-bay square lattice boom (frame members, 2 elements each), clamped at its root
    face, under a unit tip load at a corner: the section forces of the members crossing a
    cut through bay 2 (four longerons, four diagonals) are in equilibrium with the load
    beyond the cut, sum F = P and sum (M + (r - c) x F) = (r_P - c) x P about any point c
    (statics; measured 5e-14 N and N m, bound 5e-13: round-off), and the longerons carry
    the bending moment mostly as axial forces (N, the truss action), which is what the
    lattice's members report."""
    data = {
        "base": {"type": "clamped", "planar": False},
        "bodies": {"boom": {"type": "lattice", "bays": 4, "bay_length": 0.5, "width": 0.5,
                            "elements_per_member": 2, "area": 8.7e-5, "iy": 3.6e-9,
                            "iz": 3.6e-9, "torsion_constant": 7.2e-9,
                            "youngs_modulus": 70.0e9, "poisson_ratio": 0.33,
                            "density": 2700.0}},
        "joints": {"root": {"type": "fixed", "parent": "base", "child": "boom"}},
        "points": {"tip": {"body": "boom", "at": [2.0, 0.25, 0.25]}},
        "loads": {"push": {"point": "tip", "direction": [0.0, 0.6, 0.8],
                           "profile": {"type": "step", "magnitude": 1.0}}},
    }
    path = tmp_path / "lattice.toml"
    path.write_text(scenario_toml(data))
    from modal_db.section_forces import static_section_forces

    st = structure_of_file(path)
    asm = assemble(st, st.scenario.q0)
    s = both_ends(static_section_forces(st, asm)[:, :, 0], element_lengths_of(st))  # (E,2,6)
    mesh = st.meshes["boom"]
    x_cut = 0.7  # in bay 2, off the members' mid nodes: longerons and diagonals, no batten
    ends = mesh.nodes[mesh.elements]  # (E, 2, 3)
    crossed = np.flatnonzero((ends[:, :, 0].min(axis=1) < x_cut)
                             & (ends[:, :, 0].max(axis=1) > x_cut))
    assert len(crossed) == 8
    c = np.array([x_cut, 0.1, -0.2])
    F, M = np.zeros(3), np.zeros(3)
    for e in crossed:
        A_e = mesh.axes[e]
        out = A_e[0, 0] > 0  # end 2 beyond the cut: end 1's resultant is the outer part's
        end = 0 if out else 1
        sign = 1.0 if out else -1.0
        f = sign * (A_e @ s[e, end, :3])
        m = sign * (A_e @ s[e, end, 3:])
        F += f
        M += m + np.cross(ends[e, end] - c, f)
    P = np.array([0.0, 0.6, 0.8])
    tip = mesh.nodes[mesh.nearest_node(np.array([2.0, 0.25, 0.25]))]
    print(f"lattice cut: force {np.abs(F - P).max():.1e} N, moment "
          f"{np.abs(M - np.cross(tip - c, P)).max():.1e} N m off the load's")
    np.testing.assert_allclose(F, P, atol=5e-13)
    np.testing.assert_allclose(M, np.cross(tip - c, P), atol=5e-13)
    longerons = [e for e in crossed if abs(mesh.axes[e][1, 0]) + abs(mesh.axes[e][2, 0]) < 1e-9]
    arm = sum(abs(s[e, 0, 0]) * 0.25 for e in longerons)
    whole = np.linalg.norm(np.cross(tip - np.array([x_cut, 0, 0]), P)[1:])
    print(f"longerons' axial forces carry {arm / whole:.3f} of the bending moment at the cut")
    assert arm > 0.9 * whole  # measured 0.981: the members' own bending carries the rest


def element_lengths_of(st):
    from modal_db.section_forces import element_lengths

    return element_lengths(st)


def test_envelope_csv_and_plot(cantilever_db, tmp_path):
    """The envelope CSV of the damped cantilever under its held tip load: at every element
    end but the free one the largest bending moment is the static P (L - x), and the
    largest shear P everywhere (to 3e-9 of P L and P: the CSV's 9 digits round by up to
    2.5e-9, the overshoot at zeta = 0.99 is 2.7e-10 of each mode's share), with the
    stations 0, 0.2, ... 2 m; the envelope plot is written beside the others."""
    import csv

    from maneuver.results import write_csv, write_plots

    data = _cantilever(zeta=0.99)
    path = tmp_path / "c.toml"
    path.write_text(scenario_toml(data))
    r = run_slew(load_scenario(path), db_path=str(cantilever_db), fps=None)
    write_csv(tmp_path / "csv", r)
    with open(tmp_path / "csv" / "B_section_envelope.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 20
    x = np.array([float(row["station_m"]) for row in rows])
    np.testing.assert_allclose(x, np.repeat(np.linspace(0, L, 11), 2)[1:-1], atol=1e-12)
    bend = np.array([float(row["bending_Nm"]) for row in rows])
    np.testing.assert_allclose(bend[:-1], P * (L - x[:-1]), atol=3e-9 * P * L)
    # The free end: 0.67 N m while the 0.01 s ramp shakes the beam, the tip element's
    # share of its own inertia (end forces are nodal forces, docs/database-format.md),
    # 0.3 % of P L; under 1 % of it.
    assert bend[-1] < 0.01 * P * L
    np.testing.assert_allclose([float(row["max_Vy_N"]) for row in rows], P, atol=3e-9 * P)
    names = [p.name for p in write_plots(tmp_path / "png", r, "cantilever")]
    assert "section_envelope.png" in names
    assert (tmp_path / "png" / "section_envelope.png").stat().st_size > 10_000


def _unfold_sweep(tmp_path, stresses: bool = True) -> Path:
    text = (SCENARIOS / "l_beam_unfold.toml").read_text()
    text = text.replace("[database]\n", "[database]\nsection_forces = true\n", 1)
    text = text.split("[sweep]")[0] + (
        '[sweep]\ndurations = [4.0, 8.0, 16.0]\nprofiles = ["cycloidal"]\n')
    if stresses:
        text += '\n[stresses.B2]\nshape = "round"\ndiameter = 2.0\n'
    path = tmp_path / "unfold.toml"
    path.write_text(text)
    return path


def test_sweep_peak_stress_and_max_stress(tmp_path, capsys):
    """maneuver sweep with [stresses]: each slew's B2_peak_stress_Pa column equals the peak
    von Mises stress of maneuver run on the same slew (the batch and the single
    integrator take the same steps: measured 5e-15, bound 5e-14, their rounding), and
    --find-shortest
    --max-stress returns a duration whose run meets the limit while the bracket's failing
    end exceeds it."""
    import csv

    from maneuver.sweep import prepare

    path = _unfold_sweep(tmp_path)
    sw = prepare(load_scenario(path))
    res = sw.run()
    assert set(res.peak_stress) == {"B2"}
    for (_, T, slew), got in zip(sw.family(), res.peak_stress["B2"]):
        r = run_slew(sw.scen, fps=None, slew=replace_model(slew))
        want = float(r.sections["B2"].stress[..., 2].max())
        assert abs(got - want) <= 5e-14 * want, (T, got, want)
    limit = float(np.sort(res.peak_stress["B2"])[1]) * 1.01  # met at 8 s, not at 4 s
    out = tmp_path / "sw"
    assert maneuver(["sweep", str(path), "-o", str(out), "--find-shortest", "--max-stress",
                     f"{limit!r}", "--check", "none"]) == 0
    text = capsys.readouterr().out
    with open(out / "sweep.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["B2_peak_stress_Pa"]) for r in rows] == pytest.approx(
        list(res.peak_stress["B2"]), rel=1e-9)  # the CSV's 10 digits round by 5e-10
    line = next(ln for ln in text.splitlines() if "meeting the limits" in ln)
    T = float(line.split("meeting the limits")[1].split()[0])
    lo = float(line.split("(")[1].split()[0])
    assert 4.0 < lo < T <= 8.0, line
    for dur, ok in ((T, True), (lo, False)):
        (_, _, slew), = sw.family([dur], "cycloidal")
        peak = float(run_slew(sw.scen, fps=None, slew=replace_model(slew))
                     .sections["B2"].stress[..., 2].max())
        assert (peak <= limit) == ok, (dur, peak, limit)


def replace_model(slew):
    """The sweep's quasistatic model, for a single run of one of its slews."""
    from dataclasses import replace

    return replace(slew, model="quasistatic")


def test_max_stress_without_stresses_is_one_line(tmp_path, capsys):
    path = _unfold_sweep(tmp_path, stresses=False)
    status = maneuver(["sweep", str(path), "-o", str(tmp_path / "sw"), "--find-shortest",
                       "--max-stress", "1e5", "--check", "none"])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("maneuver:")]
    assert status == 2 and len(lines) == 1 and "--max-stress" in lines[0], err
    assert "unfold.toml" in lines[0] and "Traceback" not in err
    assert not (tmp_path / "sw").exists() or not any((tmp_path / "sw").iterdir())


def test_l_beam_direct_reference_section_forces(tmp_path):
    """--method direct with a [stresses] section writes every element's section forces
    from its whole field (no modes): on the L-beam under the ramp they match the uncut FE
    solution's (closed-form ramp response of every mode), at both ends of every element of
    both beams, to the trapezoidal rule's error: measured 1.4e-3 (B1) and 5.8e-4 (B2) of the
    peak, bound 5e-3. The reference's step (20 per period of the database's highest mode)
    does not follow the FE model's higher modes' transient, so mode acceleration with 6
    modes (4.2e-4, 1.8e-4) is the closer of the two here."""
    path = _l_beam(tmp_path, 6)
    scen = _edited(path, {})
    r = run_slew(scen, method="direct", fps=None)
    st = structure_of_file(path)
    u, asm = _exact_ramp(st, r.t, 50.0, 2.0)
    exact = np.moveaxis(element_section_forces(st, body_axes_field(st, asm, u.T)), -1, 0)
    sl = element_slices(st)
    for body in ("B1", "B2"):
        s = r.sections[body]
        assert s.recovery == "direct" and s.forces.shape == (len(r.t), 8, 2, 6)
        ref = exact[:, sl[body]]
        err = float(np.abs(s.forces[..., 5] - ref[..., 5]).max() / np.abs(ref[..., 5]).max())
        print(body, f"direct against the uncut solution: {err:.2e}")
        assert err <= 5e-3


DATA = Path(__file__).resolve().parent / "data"


def test_free_base_mode_displacement(tmp_path, capsys):
    """A free hub turning one beam (tests/data/free_hub_beam.toml): no K^-1, so no static
    maps and mode displacement only. The beam's root bending moment against the shoulder's
    torque (Pinocchio's rigid torque with the base's motion, plus the modes' reaction), the
    moment the hinge transmits: measured 0.13 % of the peak (0.88 N m), bound 0.5 % (mode
    displacement with 4 modes, and the first element's own inertia). Asking for mode
    acceleration is one line, exit 2, nothing written."""
    text = (DATA / "free_hub_beam.toml").read_text()
    path = tmp_path / "free.toml"
    path.write_text(text.replace("[database]\n", "[database]\nsection_forces = true\n", 1))
    r = run_slew(load_scenario(path), fps=None)
    s = r.sections["beam"]
    assert s.recovery == "mode-displacement"
    m = s.forces[:, 0, 0, 5]
    err = float(np.abs(m + r.torque[:, 0]).max() / np.abs(m).max())
    assert err <= 5e-3, err
    path.write_text(path.read_text() + '\n[stresses]\nrecovery = "mode-acceleration"\n')
    out = tmp_path / "out" / "r.h5"
    assert maneuver(["run", str(path), "-o", str(out)]) == 2
    err_text = capsys.readouterr().err
    lines = [ln for ln in err_text.splitlines() if ln.startswith("maneuver:")]
    assert len(lines) == 1 and "mode-acceleration" in lines[0] and "free base" in lines[0]
    assert not out.exists()


@pytest.mark.parametrize("slew_fields,bound", [
    ("", 1e-3),  # cubic, blended (measured 2.4e-4)
    ('interpolation = "linear"', 1e-3),  # 2.3e-4
    ('basis = "orthonormal"', 1e-3),  # the Gram correction on the modal state, 2.4e-4
    ('transfer = "project"\nmodel = "quasistatic"', 1e-2),  # the stored sets, 2.0e-3
])
def test_unfold_root_moment_is_the_elbow_torque(tmp_path, slew_fields, bound):
    """Every way a run blends its database, on the shipped unfold: B2's root bending moment
    (the stiffness route: mode acceleration on the blended section maps) against the elbow
    torque of the same run (the inertia route: Pinocchio's rigid torque plus L^T eta''),
    the moment the hinge transmits into B2; bounds 4-5x the measured."""
    text = (SCENARIOS / "l_beam_unfold.toml").read_text()
    text = text.replace("[database]\n", "[database]\nsection_forces = true\n", 1)
    assert text.count("[slew]\nduration = 40.0\n") == 1
    text = text.replace("[slew]\nduration = 40.0\n", f"[slew]\nduration = 40.0\n{slew_fields}\n")
    path = tmp_path / "unfold.toml"
    path.write_text(text)
    r = run_slew(load_scenario(path), fps=None)
    if slew_fields:
        assert r.slew.transfer == "project" or r.slew.interpolation == "linear"
    m = r.sections["B2"].forces[:, 0, 0, 5]
    err = float(np.abs(m + r.torque[:, 0]).max() / np.abs(m).max())
    assert err <= bound, err


def test_stresses_of_a_rigid_body_is_one_line(tmp_path, capsys):
    """[stresses.<body>] of a rigid body (no section, no elements): one line naming the
    field, exit 2, before any database is built."""
    text = (DATA / "free_hub_beam.toml").read_text()
    path = tmp_path / "free.toml"
    path.write_text(text + '\n[stresses.hub]\nshape = "round"\ndiameter = 1.0\n')
    out = tmp_path / "out" / "r.h5"
    assert maneuver(["run", str(path), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "stresses.hub" in err[0] and "beam or lattice" in err[0], err
    assert not out.exists() and not (tmp_path / "free.db.h5").exists()


def test_exudyn_section_conversion():
    """maneuver/exudyn_sections.py without the engine: the extrapolation from the pieces'
    midpoints is exact for a field linear along the element (a moment under an end shear:
    round-off, 1e-15), and a planar beam's (n, Q, m) turn into the element's axes as its
    frame says: an element at 30 deg with z the plane's normal keeps them (N = n, V_y = Q,
    M_z = m), one whose z is the normal's opposite has V_y = -Q and M_z = -m."""
    from maneuver.exudyn_sections import ends_from_midpoints, to_element_axes

    h, split = 0.25, 4
    mid = 3.0 - 2.0 * (np.arange(split) + 0.5) * h  # M(x) = 3 - 2 x at the midpoints
    ends = ends_from_midpoints(mid[None, :, None])[0, :, 0]
    np.testing.assert_allclose(ends, [3.0, 3.0 - 2.0 * split * h], atol=1e-15)
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    up = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    down = up @ np.diag([1.0, -1.0, -1.0])  # the same x, y and z reversed
    out = to_element_axes(np.array([[5.0, 2.0]] * 2), np.array([7.0, 7.0]),
                          np.stack([up, down]))
    np.testing.assert_allclose(out[0], [5.0, 2.0, 0.0, 0.0, 0.0, 7.0], atol=1e-14)
    np.testing.assert_allclose(out[1], [5.0, -2.0, 0.0, 0.0, 0.0, -7.0], atol=1e-14)


@pytest.fixture(scope="module")
def tilt_runs(tmp_path_factory):
    """The 2 m cantilever (4 elements, 3D) turned 20 deg in 0.5 s about a tilted axis
    (0, 0.6, 0.8) through its root, so that its inertia bends it in both planes: system
    modes (6 modes) and Exudyn's 3D beams (Euler-parameter nodes, 4 pieces an element),
    each run once for the module."""
    pytest.importorskip("exudyn")
    data = _cantilever(planar=False, elements=4)
    data["loads"] = {}
    data["joints"]["root"]["axis"] = [0.0, 0.6, 0.8]
    data["database"]["modes"] = 6
    data["slew"] = {"duration": 0.6}
    path = tmp_path_factory.mktemp("tilt") / "tilt.toml"
    path.write_text(scenario_toml(data) + '\n[[slew.joints.root]]\ntype = "move"\n'
                    'to_deg = 20.0\nduration = 0.5\n\n[stresses]\n')
    scen = load_scenario(path)
    return run_slew(scen, fps=None), run_slew(scen, method="exudyn", fps=None)


def test_spatial_root_moments_against_exudyn(tilt_runs):
    """The tilted turn (:func:`tilt_runs`): the root bending moments M_y and M_z by mode
    acceleration against Exudyn's 3D beams': measured 0.33 % of their peaks (1,201 and
    1,601 N m) both, bound 1 %; no torsion either side (the load passes through the axis:
    under 1e-6 of the moment's peak)."""
    sm, ex = tilt_runs
    assert "3D geometrically exact beams" in ex.attrs["engine_settings"]
    ours = sm.sections["B"].forces[:, 0, 0]
    theirs = np.stack([np.interp(sm.t, ex.t, ex.sections["B"].forces[:, 0, 0, c])
                       for c in range(6)], axis=-1)
    err = {c: float(np.abs(ours[:, c] - theirs[:, c]).max() / np.abs(ours[:, c]).max())
           for c in (4, 5)}
    print(f"\n3D cantilever, root moments against Exudyn's 3D beams: M_y {err[4]:.2e}, "
          f"M_z {err[5]:.2e}")
    assert err[4] <= 0.01 and err[5] <= 0.01, err
    peak = np.abs(ours[:, 4:]).max()
    assert np.abs(ours[:, 3]).max() <= 1e-6 * peak and np.abs(theirs[:, 3]).max() <= 1e-6 * peak


def test_spatial_root_shears_against_exudyn(tilt_runs):
    """The tilted turn's root shears V_y and V_z against Exudyn's 3D beams' at the root
    element's middle (:func:`_element_shear_error`): measured 1.10 % of their peaks (1,172
    and 879 N) both (at the element's end 2.2 %: the root element's share of its own
    inertia, which its nodal force leaves out; modal_db.section_forces). Most of the 1.1 %
    is what the two sides' element values are on this coarse mesh (h = L / 4) under the
    load of a turn about the root, q = q' x (q' = rho A alpha): ours V(0) - 0.15 q' h^2 (the
    consistent nodal load's share), the mean of Exudyn's ends, extrapolated from 4 pieces'
    midpoints, V(0) - 0.227 q' h^2: apart by 0.153 (h / L)^2 = 0.96 % of the root shear
    q' L^2 / 2. Bound 1.5 %: that, and the moments' 0.33 %."""
    sm, ex = tilt_runs
    err = {c: _element_shear_error(sm, ex, "B", c) for c in (1, 2)}
    print(f"\n3D cantilever, root shears against Exudyn's 3D beams: V_y {err[1]:.2e}, "
          f"V_z {err[2]:.2e}")
    assert err[1] <= 0.015 and err[2] <= 0.015, err


@pytest.fixture(scope="module")
def arm3d_runs(tmp_path_factory):
    """The shipped 3D arm (yaw shoulder, pitch elbow, payload off the link's axis) with
    section forces over the first 2.8 s of its slew, where its root loads peak (M_z at
    0.78 s, M_y 1.2 s, T 2.72 s; after the moves end at 4 s every component stays under
    9 % of its peak): system modes and Exudyn's 3D beams at the engine's default mesh (16
    elements per link, 2 per FE element; tests/test_exudyn.py's convergence test), each
    run once for the module."""
    pytest.importorskip("exudyn")
    from dataclasses import replace

    from maneuver.slew import slew_for

    path = tmp_path_factory.mktemp("arm3d") / "arm_3d_slew.toml"
    path.write_text(_with_section_forces((SCENARIOS / "arm_3d_slew.toml").read_text()))
    scen = load_scenario(path)
    slew = replace(slew_for(scen), duration=2.8)
    return (run_slew(scen, fps=None, slew=slew),
            run_slew(scen, method="exudyn", fps=None, slew=slew))


def test_arm_3d_root_loads_against_exudyn(arm3d_runs):
    """The 3D arm's peak bending moments about both section axes and its peak torsion at
    each link's root (the shoulder's and the elbow's stations), mode acceleration against
    Exudyn's 3D beams. Measured at link1's root (peaks 1.92 N m T, 1.63 M_y, 4.79 M_z): the
    peaks within 0.18 %, 0.001 % and 0.05 % of ours, the histories within 0.22 %, 0.23 %,
    0.14 % of the peak; at link2's (0.060, 1.55, 2.03 N m) 0.12 %, 0.04 %, 0.05 % and 0.18
    %, 0.13 %, 0.21 %; the root shears V_y, V_z at the root elements' middles
    (:func:`_element_shear_error`) 0.20 % and 0.33 % (link1), 0.21 % and 0.14 % (link2).
    What the agreement is made of, measured once on this run: the engine's own
    convergence (halving its element length moves these peaks by 0.055 % at most and the
    histories by 0.20 %, halving its step 0.026 % and 0.21 %; the shears' histories 0.25
    % and 0.18 %), our recovery (mode displacement would be up to 2.9 % off mode
    acceleration at these stations, link2's M_y: the static correction carries the
    payload's and the joints' inertia loads) and the complete model's linear couplings
    (0.16 % at the tip, tests/test_exudyn.py). Bounds 0.3 % of the peak for the moments'
    peaks and histories (1.3x the largest), 0.5 % for the shears (1.5x: the engine's
    mesh moves them 0.25 %)."""
    sm, ex = arm3d_runs
    assert "16 elements per body (2 per FE element)" in ex.attrs["engine_settings"]
    lines = []
    for body in ("link1", "link2"):
        ours = sm.sections[body].forces[:, 0, 0]
        theirs = ex.sections[body].forces[:, 0, 0]
        for c, name in ((3, "T"), (4, "M_y"), (5, "M_z")):
            peak = np.abs(ours[:, c]).max()
            peak_err = abs(np.abs(theirs[:, c]).max() / peak - 1)
            hist_err = np.abs(ours[:, c] - np.interp(sm.t, ex.t, theirs[:, c])).max() / peak
            lines.append(f"{body} {name} peak {peak:.4g} N m: {peak_err:.2e}, history "
                         f"{hist_err:.2e}")
            assert peak_err <= 0.003 and hist_err <= 0.003, lines[-1]
        shear = {c: _element_shear_error(sm, ex, body, c) for c in (1, 2)}
        lines.append(f"{body} shears V_y {shear[1]:.2e}, V_z {shear[2]:.2e}")
        assert shear[1] <= 0.005 and shear[2] <= 0.005, lines[-1]
    print("\n3D arm's root loads against Exudyn's 3D beams:\n  " + "\n  ".join(lines))
