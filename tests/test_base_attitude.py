"""A free base's attitude change, printed in the run's summary, against the conservation of
angular momentum of the rigid two-body system (hub and beam), integrated independently.

Planar, zero momentum: with the hub's angle psi, the joint angle theta, the vector d from the
hub's centre of mass to the beam's and the reduced mass mu = m_h m_b / (m_h + m_b),

    0 = I_h psi' + I_b (psi' + theta') + mu (d x d')_z,
    (d x d')_z = |d|^2 psi' + (L / 2) theta' (a cos theta + L / 2),

with a the joint's offset from the hub's centre, |d|^2 = a^2 + (L / 2)^2 + a L cos theta
(Goldstein, Classical Mechanics, Sec. 1.2: a system's angular momentum about its centre of
mass is that of its bodies about theirs plus that of the relative motion with the reduced
mass). So psi(theta) = -int_0^theta (I_b + mu (L/2)(a cos s + L/2)) / (I_h + I_b +
mu |d(s)|^2) ds.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
from scipy.integrate import quad

from maneuver.base import attitude_change
from maneuver.cli import main as maneuver_main
from maneuver.run import run_slew
from maneuver.scenario import load_scenario
from modal_db.build import build_database

HERE = Path(__file__).resolve().parent
QUIET = dict(log=None, fps=0)


def _closed_form(theta: float) -> float:
    m_h, I_h, a = 100.0, 20.0, 0.5  # tests/data/free_hub_beam.toml
    L, rho, A = 4.0, 2700.0, 1.0e-3
    m_b = rho * A * L
    I_b = m_b * L**2 / 12  # a slender rod about its centre: an Euler-Bernoulli beam
    mu = m_h * m_b / (m_h + m_b)  # carries no rotary inertia of its sections

    def rate(s):
        d2 = a**2 + (L / 2) ** 2 + a * L * math.cos(s)
        return (I_b + mu * (L / 2) * (a * math.cos(s) + L / 2)) / (I_h + I_b + mu * d2)
    return -quad(rate, 0.0, theta, epsabs=1e-13, epsrel=1e-13)[0]


def test_free_base_turn_against_angular_momentum(tmp_path, capsys):
    p = Path(shutil.copy(HERE / "data" / "free_hub_beam.toml", tmp_path / "hub.toml"))
    db = tmp_path / "hub.db.h5"
    build_database(p, db, workers=1, progress=False)
    r = run_slew(load_scenario(p), "system-modes", str(db), **QUIET)
    end, axis, peak, when = attitude_change(r.t, r.monitor["base_pose"])
    exact = _closed_form(math.radians(60.0))
    print(f"hub turn {math.degrees(end):.6f} deg, closed form {math.degrees(exact):.6f} deg")
    # The base pose is integrated on SE(3) by the midpoint twist of each step: in the plane
    # the trapezoidal rule of psi', whose derivatives all vanish at both ends of a
    # cycloidal move, so that Euler-Maclaurin leaves nothing but round-off: achieved
    # 1.2e-14 of the turn (bound 1e-12; counting the sections' rotary inertia, which the
    # Euler-Bernoulli beam has not, would move the closed form by 5.8e-6).
    assert abs(end - abs(exact)) <= 1e-12 * abs(exact)
    assert np.allclose(axis, [0.0, 0.0, -1.0 if exact < 0 else 1.0])
    assert peak >= end and when <= r.t[-1]
    # The summary prints it (degrees, the same figure).
    assert maneuver_main(["run", str(p), "--db", str(db), "-o", str(tmp_path / "r.h5"),
                          "--fps", "0"]) in (0, None)
    out = capsys.readouterr().out
    assert f"base: turned {math.degrees(end):.4g} deg" in out
