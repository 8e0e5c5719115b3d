"""Input shapers (issue 15, item 2): ZV, ZVD, EI, tuned to the modes along the slew.

Checked against the shapers' defining conditions (zero residual vibration of a mode at its
frequency; EI's 5 % over a +-20 % band), a single mode of known frequency (a rotating
cantilever: the Euler-Bernoulli closed form, and its modal response integrated with and
without the shaper, undamped and damped), and, on the shipped unfold whose frequency changes
along the slew, the claim of configuration-awareness: tuned along the slew, the shaper leaves
less residual than tuned at either end.
"""

from __future__ import annotations

import math
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import SCENARIOS

from maneuver.scenario import load_scenario
from maneuver.shaping import EI_TOLERANCE, ShapedLaw, impulses, unshaped
from maneuver.slew import motion_law, slew_for
from maneuver.sweep import prepare, stretched
from maneuver.system_modes import integrate_system_modes
from modal_db.assembly import assemble
from modal_db.build import build_database
from modal_db.database import open_database
from modal_db.kinematics import frame_placements
from modal_db.modes import system_modes

# A 2 m aluminium cantilever on a hub joint: turning it changes nothing but its orientation,
# so its first mode has one frequency along the whole slew.
L, E, RHO, AREA, I = 2.0, 7e10, 2700.0, 1e-3, 1e-7
OMEGA_EB = 1.8751040687**2 * math.sqrt(E * I / (RHO * AREA * L**4))  # rad/s

ROTOR = f"""
[base]
type = "clamped"
planar = true

[analysis]
modes = 1

[bodies.B]
type = "beam"
length = {L}
area = {AREA}
iy = {I}
iz = {I}
youngs_modulus = {E}
density = {RHO}
elements = 10
theory = "euler-bernoulli"

[joints.hub]
type = "revolute"
parent = "base"
child = "B"
axis = [0.0, 0.0, 1.0]
limits_deg = [-10.0, 100.0]

[points.tip]
body = "B"
at = [{L}, 0.0, 0.0]

[database]
modes = 1
guard = 1

[database.joints.hub]
from_deg = 0.0
to_deg = 90.0
step_deg = 15.0

[slew]
duration = 10.0
damping_ratio = ZETA

[[slew.joints.hub]]
type = "move"
to_deg = 90.0
duration = 4.0
profile = "cycloidal"
SHAPER
"""


@pytest.mark.parametrize("zeta", [0.0, 0.02, 0.1])
@pytest.mark.parametrize("kind", ["zv", "zvd"])
def test_zero_vibration_condition(kind, zeta):
    """sum_i A_i exp((zeta omega + i omega_d) t_i) = 0: the copies' free vibrations cancel."""
    w = 3.0
    A, t = impulses(kind, w, zeta)
    wd = w * math.sqrt(1 - zeta**2)
    assert A.sum() == pytest.approx(1.0, abs=1e-15) and np.all(A > 0)
    assert abs(np.sum(A * np.exp((zeta * w + 1j * wd) * t))) < 1e-15


def test_ei_is_five_percent_over_a_forty_percent_band():
    """Undamped EI: residual V = 5 % at the design frequency and <= V from 0.80 to 1.20 of
    it (Singhose et al. 1994). ZV, for comparison, leaves |cos(0.6 pi)| = 31 % at 1.2."""
    A, t = impulses("ei", 1.0)
    r = np.linspace(0.8005, 1.1995, 2001)
    res = np.abs(np.exp(1j * np.outer(r, t)) @ A)
    assert res[1000] == pytest.approx(EI_TOLERANCE, abs=1e-12)
    assert res.max() <= EI_TOLERANCE + 1e-12
    A, t = impulses("zv", 1.0)
    assert abs(np.exp(1j * 1.2 * t) @ A) == pytest.approx(abs(math.cos(0.6 * math.pi)), rel=1e-9)


def test_shaped_law_is_rest_to_rest_and_consistent():
    law = ShapedLaw(motion_law("cycloidal"), "zvd", 1, 2.0, 0.0, 5.0,
                    *map(tuple, impulses("zvd", 2.0)))
    tau = np.linspace(0.0, 1.0, 200001)
    s, ds, dds = law(tau)
    assert s[0] == 0.0 and s[-1] == pytest.approx(1.0, abs=1e-15)
    assert abs(ds[0]) < 1e-15 and abs(ds[-1]) < 1e-12
    h = tau[1] - tau[0]
    # Central differences: truncation h^2 s''' / 6 ~ 1e-9 on the smooth pieces; at a copy's
    # start or end s''' jumps (cycloidal copies), an O(h) error there: those samples out.
    near = np.zeros(tau.shape, bool)
    for b in law.breaks:
        near[max(int(b / h) - 2, 0):int(b / h) + 3] = True
    near[[0, -1]] = True
    assert np.abs(np.gradient(s, h) - ds)[~near].max() < 1e-8
    assert np.abs(np.gradient(ds, h) - dds)[~near].max() < 1e-6


def _rotor(tmp_path: Path, shaper: str | None, zeta: float):
    path = tmp_path / "rotor.toml"
    path.write_text(ROTOR.replace("ZETA", repr(zeta)).replace(
        "SHAPER", f'shaper = "{shaper}"' if shaper else ""))
    db_path = tmp_path / "rotor.db.h5"
    if not db_path.exists():
        build_database(path, db_path, progress=False)
    scen = load_scenario(path)
    return scen, open_database(db_path, scen)


def _amplitude(db, st, slew, dt, T) -> float:
    """The one mode's residual amplitude after the move, sqrt(eta^2 + (eta'/omega)^2) at T,
    from the system-modes integrator on a uniform grid of step dt."""
    n = int(round(slew.duration / dt))
    t = np.arange(n + 1) * dt
    q, v, a = slew(t)
    fids = [st.tree.point_frames["tip"]]
    frames = (frame_placements(st.tree, db.q, fids)[1], frame_placements(st.tree, q, fids)[1])
    run = integrate_system_modes(db, t, q, v, a, np.zeros((len(t), 0)), slew.damping_ratio,
                                 frames=frames)
    i = int(np.searchsorted(t, T))
    return math.hypot(run.eta[i, 0], run.deta[i, 0] / run.omega[i, 0])


@pytest.mark.parametrize("kind,zeta", [("zv", 0.0), ("zvd", 0.0), ("zv", 0.02),
                                       ("zvd", 0.02)])
def test_shaped_move_leaves_no_residual_on_a_single_mode(tmp_path, kind, zeta):
    from modal_db.structure import build_structure
    scen, db = _rotor(tmp_path, kind, zeta)
    st = build_structure(scen)
    slew = slew_for(scen, st)
    seg = slew.scripts[0].segments[0]
    # Tuned to the known frequency: the FE mode, 9e-7 from Euler-Bernoulli (10 elements).
    assert seg.law.omega == pytest.approx(OMEGA_EB, rel=2e-6)
    # A uniform step that divides the shaper's delays: every copy of the base move sees the
    # same grid, so the discrete responses cancel as the continuous ones do.
    dt = seg.law.t[1] / 40
    shaped = _amplitude(db, st, slew, dt, seg.T)
    plain = _amplitude(db, st, unshaped(slew), dt, seg.T)
    assert plain > 1e-5  # a real residual to remove
    # Achieved 5e-12 to 2e-11 of the unshaped (the round-off of the cancellation); the
    # issue asks for 1e-6.
    assert shaped <= 2e-10 * plain


def test_ei_leaves_its_tolerance_of_the_base_move(tmp_path):
    """EI by design leaves V of its base move's residual (the base move lasts T - T_d)."""
    from modal_db.structure import build_structure
    scen, db = _rotor(tmp_path, "ei", 0.0)
    st = build_structure(scen)
    slew = slew_for(scen, st)
    seg = slew.scripts[0].segments[0]
    dt = seg.law.t[1] / 40
    base = replace(seg, T=seg.T - seg.law.t[-1], law=seg.law.base)
    base_slew = replace(slew, scripts=(replace(slew.scripts[0], segments=(base,)),))
    shaped = _amplitude(db, st, slew, dt, seg.T)
    ref = _amplitude(db, st, base_slew, dt, seg.T)
    assert shaped / ref == pytest.approx(EI_TOLERANCE, rel=1e-6)


@pytest.fixture(scope="module")
def unfold(tmp_path_factory):
    d = tmp_path_factory.mktemp("shaped_unfold")
    path = d / "unfold.toml"
    shutil.copy(SCENARIOS / "l_beam_unfold.toml", path)
    build_database(path, d / "unfold.db.h5", progress=False)
    return prepare(load_scenario(path), str(d / "unfold.db.h5"))


@pytest.mark.parametrize("kind", ["zv", "zvd"])
def test_tuned_along_the_slew_beats_tuned_at_an_end(unfold, kind):
    """The unfold's first mode goes from 0.672 Hz (L) to 0.648 Hz (straight). Tuned to the
    |q''|-weighted frequency along the slew, the shaper leaves less residual at 15, 20 and
    25.7 s than tuned at the start or at the end point (measured: 1.46-4.4x less)."""
    sw = unfold
    tuned = stretched(sw.slew, 25.7, f"cycloidal+{kind}", sw.spec.settle)
    from maneuver.shaping import tune
    tuned = tune(tuned, sw.st)
    seg = tuned.scripts[0].segments[0]
    ends = [system_modes(assemble(sw.st, np.array([q])), 1).omega[0]
            for q in (math.pi / 2, 0.0)]
    assert min(ends) < seg.law.omega < max(ends)
    durations = (15.0, 20.0, 25.7)

    def residuals(omega):
        A, t = impulses(kind, omega)
        law = ShapedLaw(seg.law.base, kind, 1, omega, 0.0, seg.T, tuple(A), tuple(t))
        s = replace(tuned, scripts=(replace(tuned.scripts[0],
                                            segments=(replace(seg, law=law),)),))
        res = sw.run([(kind, T, stretched(s, T, "scripted", sw.spec.settle))
                      for T in durations])
        return res.residual[:, 0]
    along = residuals(seg.law.omega)
    for omega in ends:
        assert np.all(along < residuals(omega) / 1.3)
