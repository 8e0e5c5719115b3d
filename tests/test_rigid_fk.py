"""The slew's forward kinematics in numpy (maneuver.rigid._joint_motions, all instants at
once) against Pinocchio's own forwardKinematics read one instant at a time."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import SCENARIOS

from maneuver.rigid import _joint_motions, _read_joints
from modal_db.scenario import load_scenario
from modal_db.structure import build_structure


# A free flyer and revolute joints (the spacecraft), six unaligned revolute joints in a
# chain (the UR5), a planar pair on RX and an unaligned axis (the unfold).
@pytest.mark.parametrize("name", ["spacecraft_array_slew", "ur5_flexible", "l_beam_unfold"])
def test_joint_motions_match_pinocchio(name):
    st = build_structure(load_scenario(SCENARIOS / f"{name}.toml"))
    model, tree = st.tree.model, st.tree
    rng = np.random.default_rng(7)
    nt = 40
    qp = np.tile(pin.neutral(model), (nt, 1))
    qp[:, tree.q_index] = rng.uniform(-3, 3, (nt, len(tree.q_index)))
    if tree.free:
        quat = rng.normal(size=(nt, 4))
        qp[:, 3:7] = quat / np.linalg.norm(quat, axis=1)[:, None]
        qp[:, :3] = rng.normal(size=(nt, 3))
    vp = rng.normal(size=(nt, model.nv))
    ap = rng.normal(size=(nt, model.nv))
    fk = _joint_motions(model, qp, vp, ap)
    assert fk is not None
    R, x = _read_joints(model, model.createData(), qp, vp, ap, list(range(model.njoints)))
    # Round-off of a few 3x3 products per joint down the chain, on unit-size states
    # (achieved: 1.1e-16 .. 8.9e-16).
    assert np.abs(fk[0] - R).max() < 1e-14
    assert np.abs(fk[1] - x).max() < 1e-14 * max(1.0, np.abs(x).max())
