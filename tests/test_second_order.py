"""The second-order kinematics of bent beams (modal_db/second_order.py) against closed forms.

The foreshortening of a cantilever's tip under a static tip load, of an L-frame's two arms,
and of a rigid rotation; twist shortens nothing; the database's quadratic maps give the
field's own second-order displacement. Against the geometrically exact engine on the unfold
rate sweep: tests/test_exudyn.py (13.9 % of the peak at a 2.5 s unfold, 3.4 % with it).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import cantilever, structure_of

from modal_db.assembly import assemble
from modal_db.loads import point_map
from modal_db.modes import system_modes
from modal_db.second_order import path_elements, second_order_displacement, second_order_maps

L = 2.0


def _tip_case(planar: bool, elements: int = 8, base: str = "clamped"):
    d = cantilever(planar=planar, base=base, length=L, elements=elements)
    d["points"] = {"tip": {"body": "B", "at": [L, 0.0, 0.0]},
                   "mid": {"body": "B", "at": [L / 2, 0.0, 0.0]}}
    st = structure_of(d)
    return st, assemble(st, st.scenario.q0)


def _static(st, asm, wrench) -> np.ndarray:
    """The linear static displacement (reduced DOFs) under a tip wrench (6,), base frame."""
    f = point_map(st, asm, "tip").T @ np.asarray(wrench, float)
    return np.linalg.solve(asm.K.toarray(), f)


@pytest.mark.parametrize("planar,direction", [(True, 1), (False, 1), (False, 2)])
def test_cantilever_tip_foreshortening_is_the_closed_form(planar, direction):
    # w(x) = P x^2 (3L - x) / (6 EI): the tip comes back by 1/2 int_0^L w'^2 dx =
    # 0.6 delta^2 / L (delta = P L^3 / 3 EI), the mid-span point by the same integral to
    # L/2, taken from the closed-form slope w' = 3 delta (2 L x - x^2) / (2 L^3). The cubic
    # element holds the static shape exactly, so the quadratic form is exact: round-off,
    # bound 1e-10 (1e-8 at mid span, the trapezoid rule's own error being 1e-9).
    st, asm = _tip_case(planar)
    w = np.zeros(6)
    w[direction] = 1.0e3
    u = _static(st, asm, w)
    delta = (point_map(st, asm, "tip")[:3] @ u)[direction]
    u2 = second_order_displacement(st, asm, u)
    names = [p.name for p in st.scenario.points]
    tip, mid = names.index("tip"), names.index("mid")
    assert u2[tip, 0] == pytest.approx(-0.6 * delta**2 / L, rel=1e-10)
    assert np.abs(u2[tip, 1:]).max() <= 1e-12 * abs(u2[tip, 0])
    x = np.linspace(0.0, L / 2, 20001)
    slope = 3 * delta * (2 * L * x - x * x) / (2 * L**3)
    want = 0.5 * np.trapezoid(slope**2, x)
    assert u2[mid, 0] == pytest.approx(-want, rel=1e-8)


def test_a_twist_shortens_nothing_and_a_rigid_turn_is_one_minus_cosine():
    st, asm = _tip_case(planar=False)
    u = _static(st, asm, [0, 0, 0, 500.0, 0, 0])  # a tip torque: the beam twists only
    assert np.abs(point_map(st, asm, "tip")[3] @ u) > 1e-4
    assert np.abs(second_order_displacement(st, asm, u)).max() <= 1e-18
    # A small rigid rotation theta about z of a free beam: u_y = theta x, rotation theta at
    # every node. Its second-order term is the tip's -(1 - cos theta) L ~ -theta^2 L / 2
    # along x (the cubic shapes hold a straight line exactly: round-off).
    st, asm = _tip_case(planar=False, base="free")
    theta = 1e-3
    nodes = np.concatenate([m.nodes for m in st.meshes.values()])
    full = np.zeros((len(nodes), 6))
    full[:, 1] = theta * nodes[:, 0]
    full[:, 5] = theta
    u = np.linalg.lstsq(asm.T.toarray(), full.ravel(), rcond=None)[0]
    u2 = second_order_displacement(st, asm, u)
    tip = [p.name for p in st.scenario.points].index("tip")
    assert u2[tip, 0] == pytest.approx(-0.5 * theta**2 * L, rel=1e-10)


def test_an_l_frame_shortens_each_arm_along_itself():
    # Two beams, the second at 90 deg from the first's tip (an elbow locked at 90 deg): a
    # field bending both arms moves the tip back along each arm by that arm's own
    # foreshortening, and nothing in the direction across: -s1 e_x - s2 e_y.
    d = cantilever(planar=True, length=L, elements=6)
    d["bodies"]["B2"] = dict(d["bodies"]["B"], length=1.5)
    d["joints"]["elbow"] = {"type": "revolute", "parent": "B", "child": "B2",
                            "at": [L, 0.0, 0.0], "axis": [0.0, 0.0, 1.0], "angle_deg": 90.0}
    d["points"] = {"tip": {"body": "B2", "at": [1.5, 0.0, 0.0]},
                   "elbow": {"body": "B", "at": [L, 0.0, 0.0]}}
    st = structure_of(d)
    asm = assemble(st, st.scenario.q0)
    W = path_elements(st)
    names = [p.name for p in st.scenario.points]
    assert W[names.index("tip")].sum() == 12 and W[names.index("elbow")].sum() == 6
    modes = system_modes(asm, 3)
    u = modes.shapes @ np.array([0.03, -0.02, 0.01])
    u2 = second_order_displacement(st, asm, u)
    s1 = -u2[names.index("elbow"), 0]
    assert s1 > 0 and abs(u2[names.index("elbow"), 1]) <= 1e-12 * s1
    tip = u2[names.index("tip")]
    assert tip[0] == pytest.approx(-s1, rel=1e-10)  # beam 1's shortening, along x
    assert tip[1] < 0  # beam 2's own, along its axis (+y at 90 deg)


def test_the_stored_maps_are_the_fields_quadratic_form():
    # eta^T S eta of the per-point maps equals the second-order displacement of Phi eta:
    # what the integrator applies is what the full-order references apply (round-off).
    st, asm = _tip_case(planar=True)
    modes = system_modes(asm, 4)
    S = second_order_maps(st, asm, modes.shapes)
    rng = np.random.default_rng(3)
    for _ in range(3):
        eta = rng.normal(size=4) * 0.01
        want = second_order_displacement(st, asm, modes.shapes @ eta)
        got = np.einsum("pckl,k,l->pc", S, eta, eta)
        assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()
