"""The Pinocchio tree puts the FE nodes where hand-written geometry says, and its Jacobians are
the derivatives of those positions (central finite differences, step 1e-6 rad: truncation error
~1e-12 m, well below the 1e-7 tolerance)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SCENARIOS, beam_table, structure_of
from helpers import frame_jacobian

from modal_db.kinematics import frame_position, place
from modal_db.scenario import load_scenario
from modal_db.structure import build_structure


@pytest.mark.parametrize("deg", [90.0, 0.0, 45.0, -30.0, 135.0])
def test_l_beam_nodes_match_analytic_geometry(deg):
    st = build_structure(load_scenario(SCENARIOS / "paper" / "l_beam_case2.toml"))
    th = np.radians(deg)
    pl = place(st.tree, np.array([th]))
    s = np.linspace(0.0, 10.0, 9)  # 8 elements per beam
    assert np.allclose(pl.nodes["B1"], np.stack([s, 0 * s, 0 * s], axis=1), atol=1e-12)
    b2 = np.stack([10.0 + s * np.cos(th), s * np.sin(th), 0 * s], axis=1)
    assert np.allclose(pl.nodes["B2"], b2, atol=1e-12)
    tip = frame_position(st.tree, np.array([th]), st.tree.point_frames["tip"])
    assert np.allclose(tip, [10 + 10 * np.cos(th), 10 * np.sin(th), 0.0], atol=1e-12)


def _two_joint_3d():
    return {
        "base": {"type": "clamped"},
        "bodies": {"A": beam_table(length=2.0, elements=4),
                   "B": beam_table(length=1.5, elements=3),
                   "C": beam_table(length=1.0, elements=2)},
        "joints": {
            "root": {"type": "fixed", "parent": "base", "child": "A", "rpy_deg": [10, 20, 30]},
            "j1": {"type": "revolute", "parent": "A", "child": "B", "at": [2.0, 0, 0],
                   "axis": [0, 1, 1], "angle_deg": 20, "rpy_deg": [0, 0, 45]},
            "j2": {"type": "revolute", "parent": "B", "child": "C", "at": [1.5, 0.1, 0],
                   "axis": [1, 0, 0.5], "angle_deg": -40}},
        "points": {"tip": {"body": "C", "at": [1.0, 0.0, 0.0]}},
    }


def test_frame_jacobians_match_finite_differences():
    st = structure_of(_two_joint_3d())
    q = np.radians([20.0, -40.0])
    frames = [st.tree.point_frames["tip"], int(st.tree.node_frames["B"][2])]
    h = 1e-6
    for fid in frames:
        J = frame_jacobian(st.tree, q, fid)[:3]
        fd = np.column_stack([
            (frame_position(st.tree, q + h * e, fid) - frame_position(st.tree, q - h * e, fid))
            / (2 * h) for e in np.eye(2)])
        assert np.allclose(J, fd, atol=1e-7)
        assert np.abs(J).max() > 0.1  # the check is not vacuous


def test_three_dimensional_chain_geometry_by_hand():
    # Tip of C from explicit rotation matrices, independent of the library.
    from scipy.spatial.transform import Rotation as Rot
    st = structure_of(_two_joint_3d())
    q = np.radians([20.0, -40.0])
    R0 = Rot.from_euler("xyz", [10, 20, 30], degrees=True).as_matrix()  # URDF rpy = Rz Ry Rx
    a1 = np.array([0, 1, 1]) / np.sqrt(2)
    R1 = R0 @ Rot.from_euler("z", 45, degrees=True).as_matrix() @ Rot.from_rotvec(
        a1 * q[0]).as_matrix()
    a2 = np.array([1, 0, 0.5]) / np.linalg.norm([1, 0, 0.5])
    R2 = R1 @ Rot.from_rotvec(a2 * q[1]).as_matrix()
    tip = R0 @ [2.0, 0, 0] + R1 @ [1.5, 0.1, 0] + R2 @ [1.0, 0, 0]
    assert np.allclose(frame_position(st.tree, q, st.tree.point_frames["tip"]), tip, atol=1e-12)
    assert np.allclose(place(st.tree, q).rotation["C"], R2, atol=1e-12)
