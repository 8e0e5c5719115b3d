"""The shipped hub with four appendages (scenarios/hub_appendages.toml, open-loop bang-bang
torque on the hub; scenarios/hub_appendages_pd.toml, PD with feed-forward tracking a 60 deg
turn) against Exudyn: the same torque law applied by the engine to its own states, the
appendages geometrically exact beams. Figures: max |diff| over the run, the hub angle against
the slew angle, each tip's elastic displacement against its peak in Exudyn.

The shipped files are run as they are (6 elements an appendage, 8 modes): a coarser mesh
saves no time here (each run is a few seconds whatever the mesh: 3 elements measured 3.6 s
against 3.2 s for ours), and the test then holds what a user runs.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from maneuver.results import elastic_difference
from maneuver.run import run_slew
from maneuver.scenario import load_scenario
from modal_db.build import build_database
from modal_db.store import structure_hash
from modal_db.structure import build_structure

pytest.importorskip("exudyn")

SCENARIOS = Path(__file__).parent.parent / "scenarios"
TIPS = ("tip1", "tip2", "tip3", "tip4")
QUIET = dict(log=lambda m: None, fps=None)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """Both scenarios copied, with one database for both (the same structure, which the
    database's structure check holds at every run)."""
    d = tmp_path_factory.mktemp("hub_slew")
    for name in ("hub_appendages.toml", "hub_appendages_pd.toml"):
        shutil.copy(SCENARIOS / name, d / name)
    build_database(d / "hub_appendages.toml", d / "hub.db.h5", workers=None, progress=False)
    return d


def _runs(folder, name: str):
    scen = load_scenario(folder / name)
    ours = run_slew(scen, "system-modes", db_path=str(folder / "hub.db.h5"), **QUIET)
    return ours, run_slew(scen, "exudyn", **QUIET)


@pytest.fixture(scope="module")
def open_loop(folder):
    return _runs(folder, "hub_appendages.toml")


@pytest.fixture(scope="module")
def pd(folder):
    return _runs(folder, "hub_appendages_pd.toml")


def _hub_error(ours, engine) -> float:
    """max |q - q_engine| of the hub (rad), ours at the engine's samples."""
    return float(np.abs(np.interp(engine.t, ours.t, ours.q[:, 0]) - engine.q[:, 0]).max())


def test_the_two_files_hold_one_structure(folder):
    # The PD file repeats the open-loop file's structure (a scenario names no other): the
    # structure's hash, which a database is checked against, is the same.
    a, b = (build_structure(load_scenario(folder / n))
            for n in ("hub_appendages.toml", "hub_appendages_pd.toml"))
    assert structure_hash(a) == structure_hash(b)


def test_open_loop_hub_angle_matches_exudyn(open_loop):
    # No script: the slew angle is the hub's largest excursion (61.4 deg). Bound 0.1 % of it,
    # the brief's; measured 0.0073 % (0.0099 % against the engine at 4x its elements and
    # 2.5 ms): the hub carries 5.9 kg m^2, the tips' 64 mm lag moves it little.
    ours, engine = open_loop
    slew = np.abs(engine.q[:, 0] - engine.q[0, 0]).max()
    assert math.degrees(slew) > 55.0
    assert _hub_error(ours, engine) < 1e-3 * slew
    # The open-loop torque is a function of time alone: the same in both runs.
    x = engine.control["hub"]["applied_torque"]
    y = np.interp(engine.t, ours.t, ours.control["hub"]["applied_torque"])
    assert np.abs(x - y).max() < 1e-2  # N m of 1 N m: ours interpolated across the ramps


def test_open_loop_tip_deflections_match_exudyn(open_loop):
    # Bound 1 % of the peak (64 mm), the brief's; measured 0.285 % at the engine's default
    # (18 elements an appendage, 11 ms), 0.50 % against it at 72 elements and 2.5 ms. Not
    # our mesh (12 elements: 0.51 %), the modes kept (12: 0.50 %) or nonlinearity (half
    # the torque: 0.53 %): the engine's stand-in for no shear (RIGID_SHEAR) lowers the hub's
    # oscillation after the slew from our 0.684032 Hz (the FE model's own, exact: 0.684032)
    # to 0.683912 Hz when its mesh converges (0.684030 at its default), a phase drift of
    # 2 pi f t 1.75e-4 = 6e-3 rad by t = 8 s in the undamped residual vibration. With
    # RIGID_SHEAR 10x larger the converged engine's is 0.684015 Hz and the tips 0.32 %.
    ours, engine = open_loop
    for tip in TIPS:
        assert elastic_difference(ours, engine, tip) < 1e-2, tip
    # The four appendages deflect alike (the torque excites their symmetric motion only):
    # each tip's deflection, turned into its appendage's axes, is the first one's.
    u = [np.linalg.norm(ours.elastic[tip], axis=1) for tip in TIPS]
    assert max(np.abs(x - u[0]).max() for x in u) < 1e-9 * u[0].max()


def test_pd_hub_angle_matches_exudyn(pd):
    # Bound 0.1 % of the 60 deg script, the brief's; measured 0.0020 %.
    ours, engine = pd
    assert _hub_error(ours, engine) < 1e-3 * math.radians(60.0)
    # The law tracks: the hub ends within 0.01 deg of the script in both (measured 0.0065).
    for run in pd:
        assert abs(math.degrees(run.q[-1, 0]) - 60.0) < 1e-2


def test_pd_tip_deflections_match_exudyn(pd):
    # Bound 1 % of the peak (45 mm), the brief's; measured 0.103 % at the engine's default,
    # 0.051 % against it at 72 elements and 2.5 ms (our 12 elements against its 144:
    # 0.052 %): the PD's damping leaves no residual vibration to drift in phase.
    ours, engine = pd
    for tip in TIPS:
        assert elastic_difference(ours, engine, tip) < 1e-2, tip


def test_an_engine_step_newton_cannot_follow_is_one_line(tmp_path, capsys):
    # With 4 modes tracked the engine's step is set by the 4th (40 ms) and its Newton
    # Jacobian turns singular (Exudyn's sparse solver raises an InternalError, "matrix is not
    # factorized", not a SolverError): one line suggesting a smaller step, exit 2, nothing
    # written.
    from maneuver.cli import main as maneuver

    text = (SCENARIOS / "hub_appendages.toml").read_text()
    assert text.count("\nmodes = 8\n") == 2
    path = tmp_path / "hub4.toml"
    path.write_text(text.replace("\nmodes = 8\n", "\nmodes = 4\n"))
    assert maneuver(["run", str(path), "--method", "exudyn", "-o", str(tmp_path / "r.h5"),
                     "--fps", "0"]) == 2
    lines = [x for x in capsys.readouterr().err.splitlines() if x.startswith("maneuver:")]
    assert len(lines) == 1 and "--exudyn-step" in lines[0], lines
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hub4.toml"]
