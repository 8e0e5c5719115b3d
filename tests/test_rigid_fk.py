"""The slew's forward kinematics in numpy (modal_db.kinematics.joint_motions, all instants at
once) against Pinocchio's own forwardKinematics read one instant at a time."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import SCENARIOS

from maneuver.rigid import _read_joints
from maneuver.scenario import load_scenario
from modal_db.kinematics import frame_placements
from modal_db.kinematics import joint_motions as _joint_motions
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


@pytest.mark.parametrize("name", ["spacecraft_array_slew", "ur5_flexible"])
def test_frame_placements_match_pinocchio(name):
    """frame_placements (all configurations at once) against updateFramePlacement."""
    tree = build_structure(load_scenario(SCENARIOS / f"{name}.toml")).tree
    model, data = tree.model, tree.model.createData()
    q = np.random.default_rng(3).uniform(-3, 3, (12, len(tree.q_index)))
    frames = list(range(model.nframes))
    pos, rot = frame_placements(tree, q, frames)
    qp = pin.neutral(model)
    for i, qi in enumerate(q):
        qp[tree.q_index] = qi
        pin.forwardKinematics(model, data, qp)
        for j, f in enumerate(frames):
            pl = pin.updateFramePlacement(model, data, f)
            # round-off down a chain of metre-size links (achieved 2.2e-16 .. 4.4e-16)
            assert np.abs(pl.translation - pos[i, j]).max() < 1e-14
            assert np.abs(pl.rotation - rot[i, j]).max() < 1e-14
