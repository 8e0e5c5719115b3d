"""The system-modes time step set by the modes the forcing excites
(maneuver.time_steps.top_frequency with the shares of maneuver.system_modes.excitation_shares):
which modes count, and the shares against the response of the run itself."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import SCENARIOS

from maneuver.run import run_slew
from maneuver.scenario import load_scenario
from maneuver.system_modes import excitation_shares
from maneuver.time_steps import EXCITED_STEPS, UNRESOLVED, top_frequency
from modal_db.build import build_database
from modal_db.database import open_database


def _db(f_hz: np.ndarray) -> SimpleNamespace:
    """A stand-in database: the tracked frequencies (grid points, modes) in Hz."""
    return SimpleNamespace(data={"omega": 2 * math.pi * np.asarray(f_hz, float)})


def test_the_highest_modes_are_left_out_while_their_shares_sum_to_the_bound():
    # Three grid points; mode 2 is the highest at its largest frequency (55 Hz), though
    # mode 3 is higher elsewhere: modes are ranked by their largest frequency on the grid.
    db = _db([[1.0, 10.0, 40.0, 50.0], [1.2, 11.0, 55.0, 52.0], [1.1, 12.0, 30.0, 49.0]])
    assert top_frequency(db) == pytest.approx(55.0, rel=1e-15)
    half = 0.5 * UNRESOLVED
    # Modes 2 and 3 together at the bound: both left out, mode 1 (12 Hz) sets the step.
    assert top_frequency(db, np.array([1.0, 0.02, half, half])) == pytest.approx(12.0, rel=1e-15)
    # Just over: only the highest (mode 2) goes; mode 3's 52 Hz remains.
    assert top_frequency(db, np.array([1.0, 0.02, half, 1.01 * half])) == pytest.approx(
        52.0, rel=1e-15)
    # A forcing that reaches no mode: no bound at all (the update is exact at any step).
    assert top_frequency(db, np.zeros(4)) is None


@pytest.fixture(scope="module")
def two_link(tmp_path_factory):
    path = SCENARIOS / "two_link_arm.toml"
    db = tmp_path_factory.mktemp("two_link") / "db.h5"
    build_database(path, db, progress=False)
    return load_scenario(path), db


def test_shares_are_the_runs_own_modal_response_and_set_the_step(two_link):
    scen, db_path = two_link
    run = run_slew(scen, "system-modes", str(db_path), fps=None, log=lambda m: None)
    db = open_database(db_path, scen)
    slew = run.slew
    t = run.t
    shares = excitation_shares(db, *slew(t), np.zeros((len(t), 0)))
    # The run's own per-mode peak at the points, |P_j eta_j| over each point's peak, from
    # the integrated eta: a slow slew (rate ratio 0.01) responds quasistatically. The
    # shares take the nearest grid point's data (the run interpolates): achieved 1.00,
    # 1.10, 1.16, 1.22 times the run's figure for the four modes; bounds 0.95 and 1.3.
    from modal_db.database import interpolate_many
    here = interpolate_many(db, run.q)
    P = here["point_maps"][:, :, :3]
    parts = np.linalg.norm(P * run.eta[:, None, None, :], axis=2).max(axis=0)
    whole = np.linalg.norm(np.einsum("tpck,tk->tpc", P, run.eta), axis=2).max(axis=0)
    ratio = shares / (parts / whole[:, None]).max(axis=0)
    assert np.all((ratio >= 0.95) & (ratio <= 1.3))
    # Modes 3 and 4 (241 and 425 Hz) carry 1.5e-5 and 2.1e-4 of the peak: left out; the
    # second (78 Hz, 5.7 %) sets the step, EXCITED_STEPS a period wherever the arm moves.
    f = db.data["omega"].max(axis=0) / (2 * math.pi)
    assert shares[2] + shares[3] <= UNRESOLVED < shares[1]
    assert top_frequency(db, shares) == pytest.approx(f[1], rel=1e-15)
    moving = np.flatnonzero(np.abs(run.qd).max(axis=1) > 0)
    h = np.diff(t)[moving[:-1]]
    assert h.max() <= 1.0 / (EXCITED_STEPS * f[1]) and h.max() > 0.5 / f[3]
