"""An LQG controller designed in python-control on the two-link arm's exported plant, run back
in the loop of the torque-driven slew, against the PD servos it replaces.

    .venv/bin/python examples/arm_lqr.py          # designs, writes, runs both, prints
    .venv/bin/python examples/arm_lqr.py --design # only writes the controller file

1. The plant with the joint torques as inputs (``modal-db export --inputs torques``, here
   :func:`modal_db.statespace.torque_plant_at`) at the move's middle, shoulder 22.5 deg and
   elbow 30 deg, with the servos' rotor inertias: states (q, eta, q', eta'), the 4 tracked
   system modes of the database included.
2. Discretised with a zero-order hold at 500 Hz (the controller's sample period), an LQR on
   its full state (weights: the joints' angles, the modes, the rates) and a Kalman predictor
   from the joints' angles and rates (the encoders: the modes are estimated, not measured);
   together the dynamic controller x[n+1] = (A - B K - L C) x[n] + L y[n], tau = -K x[n],
   written to ``scenarios/two_link_arm_lqr.npz`` (what ``[control] controller`` reads).
3. ``scenarios/two_link_arm_lqr.toml`` (the controller plus the rigid feed-forward) and
   ``scenarios/two_link_arm_pd.toml`` (the PD servos) run the same move; printed: the
   tracking error, the tip's residual vibration once the move ends, the peak torques.

``design()`` returns the controller's matrices and the closed loop's poles (the LQR's and
the predictor's, by the separation principle); tests/test_examples.py checks that the shipped
file is this design and that the loop is stable. tests/test_controller.py and
tests/test_controller_exudyn.py check the law itself against theory and against Exudyn.
"""

from __future__ import annotations

import sys
from pathlib import Path

import control
import numpy as np

from maneuver.controller import write_controller
from maneuver.scenario import load_scenario
from modal_db.build import build_database
from modal_db.database import open_database
from modal_db.statespace import torque_plant_at
from modal_db.structure import build_structure

ROOT = Path(__file__).resolve().parents[1]
PD = ROOT / "scenarios" / "two_link_arm_pd.toml"
LQR = ROOT / "scenarios" / "two_link_arm_lqr.toml"
FILE = ROOT / "scenarios" / "two_link_arm_lqr.npz"

#: The controller's sample period, s, and where the plant is taken (deg).
DT = 0.002
AT_DEG = (22.5, 30.0)
ROTOR = (0.5, 0.5)  # kg m^2, the servos' (two_link_arm_pd.toml's rotor_inertia)


def _database(path: Path) -> Path:
    """The scenario's cached database (built on first use, as ``maneuver run`` would)."""
    db = path.with_suffix(".db.h5")
    if not db.exists():
        build_database(path, db, progress=False)
    return db


def design(path: Path = PD) -> dict:
    """The LQG of the module docstring on the plant of ``path``'s database: ``A, B, C, D``
    (the controller's), ``inputs``, ``outputs`` (names), ``poles`` (the discrete closed
    loop's eigenvalues, the plant's state and the estimate's) and ``theory`` (the LQR's
    and the predictor's eigenvalues, which the separation principle says they are)."""
    scen = load_scenario(path)
    st = build_structure(scen)
    db = open_database(_database(path), scen)
    m = torque_plant_at(db, st, np.radians(AT_DEG), 0.0, rotor=np.array(ROTOR))
    n = m.A.shape[0]
    k = n // 2 - 2  # the tracked modes
    rows = [i for i, name in enumerate(m.outputs)
            if name.endswith(".q (rad)") or name.endswith(".qd (rad/s)")]
    plant = control.c2d(control.ss(m.A, m.B[:, :2], m.C[rows], 0), DT, "zoh")
    A, B, C = plant.A, plant.B, plant.C
    # Weights: 1e7 / rad^2 on the joints' angles, 1e8 on the modes (their damping), 1e2 on
    # the joints' rates, 1 on the modes' rates; 1e-2 / (N m)^2 on the torques. Tried: the
    # modes' weight trades the tracking error against the residual vibration (1e4: the PD's
    # tracking and 20 % more vibration; 1e8 on the modes and the angles: 4x the tracking
    # error for 25 % less).
    Q = np.diag([1e7] * 2 + [1e8] * k + [1e2] * 2 + [1.0] * k)
    K, _, regulator = control.dlqr(A, B, Q, 1e-2 * np.eye(2))
    # The predictor: process noise on every state, the encoders' noise 1e-6 (rad, rad/s)^2.
    L, _, estimator = control.dlqe(A, np.eye(n), C, np.eye(n), 1e-6 * np.eye(len(rows)))
    Ac = A - B @ K - L @ C
    closed = np.block([[A, -B @ K], [L @ C, Ac]])
    return dict(A=Ac, B=L, C=-K, D=np.zeros((2, len(rows))),
                inputs=[m.outputs[i] for i in rows], outputs=["shoulder.tau (N m)",
                                                              "elbow.tau (N m)"],
                poles=np.linalg.eigvals(closed), theory=np.concatenate([regulator, estimator]))


def write(path: Path = FILE) -> Path:
    d = design()
    return write_controller(path, d["A"], d["B"], d["C"], d["D"], d["inputs"], d["outputs"],
                            dt=DT)


def compare() -> None:
    """Run both scenarios and print what each achieves."""
    from maneuver.run import run_slew

    for path in (PD, LQR):
        r = run_slew(load_scenario(path), fps=None, log=lambda m: None)
        err = max(np.abs(r.control[j]["tracking_error"]).max() for j in ("shoulder", "elbow"))
        after = r.t >= 1.0  # the move ends at 1 s
        tip = np.linalg.norm(r.elastic["tip"], axis=1)
        tau = [np.abs(r.control[j]["applied_torque"]).max() for j in ("shoulder", "elbow")]
        print(f"{path.name:26s} tracking error {np.degrees(err):.4f} deg, tip after the move "
              f"{1e3 * tip[after].max():.3f} mm (peak {1e3 * tip.max():.3f} mm), peak torques "
              f"{tau[0]:.1f} / {tau[1]:.1f} N m")


if __name__ == "__main__":
    out = write()
    rho = np.abs(design()["poles"]).max()
    print(f"wrote {out} (closed loop's largest |pole| {rho:.4f}: stable below 1)")
    if "--design" not in sys.argv:
        compare()
