"""Section forces from Exudyn's own beams, at our elements' ends: the engine's loads, to
compare with the recovered ones (:mod:`maneuver.section_loads`).

Each element of ours is ``split`` Exudyn beams (:mod:`maneuver.exudyn_model`). Exudyn's 2D
geometrically exact beam is linear (two nodes): its strains, so its section force and
bending moment, are those of its midpoint (off it the shear it reports is not the section's:
measured, a cantilever's tip shear read as +-11 P at the quarter points and P at the
midpoint), and it reports them in its current local frame (``ForceLocal``: axial N and
shear Q; ``TorqueLocal``: bending moment m about z), as the resultants the part beyond
the section applies to the part before (a tip load P along +y: Q = P, m = P (L - x)),
our convention (:mod:`modal_db.section_forces`). A sensor reads each piece's midpoint;
an element's end value is extrapolated linearly from the midpoints of its two pieces
nearest that end,

    s(end 1) = (3 s_0 - s_1) / 2,   s(end 2) = (3 s_{n-1} - s_{n-2}) / 2,

second order in the piece length h (the error is 3 h^2 s'' / 8; one piece: its midpoint
value). The local frame turns with the body, as our element axes do, so the components are
turned once, at the reference configuration: force n X + Q Y and moment m Z (X along the
element, Y = Z x X, Z the plane's normal) into the element's axes.

Spatial models: Exudyn's 3D beam reports ``ForceLocal`` (N, V_y, V_z) and ``TorqueLocal`` (T,
M_y, M_z) in its local frame, whose reference is its nodes' frames, our element axes
(:mod:`maneuver.exudyn_model`): they are taken as they are, then extrapolated the same way.

The shears are the section force's components normal to the deformed axis, in the
cross-section's current frame: in 2D Q = GA gamma_2, gamma = R(theta)^T r' - e_1 at the
piece's midpoint, theta the mean of its nodes' rotations (Simo & Vu-Quoc 1986; Exudyn's
``CObjectBeamGeometricallyExact2D``, one-point integrated); in 3D the strains of the
relative motion of the piece's two node frames, constant along it. Ours are the same
quantity to first order, -dM/dx (:mod:`modal_db.section_forces`), not the body-axes force
Q + N w', which differs from both where a tension N meets a slope w'. Ours is constant
along an element, its mean; Exudyn's at an element's middle is the mean of its two end
values here (with two pieces an element, exactly the mean of the pieces'), the value to
compare.
"""

from __future__ import annotations

import numpy as np

BEAM_2D = "BeamGeometricallyExact2D"
BEAM_3D = "BeamGeometricallyExact3D"


def wanted(structure, asked: bool) -> bool:
    """Whether a run reads Exudyn's section forces: asked (a ``[stresses]`` section) and
    the model has beam elements."""
    return bool(asked and structure.model.elem_dofs.shape[0])


def beam_pieces(mbs, structure, model, split: int) -> np.ndarray:
    """(E, split) Exudyn objects of our elements' pieces, end 1 to end 2, in the model's
    element order: the builder adds every element's pieces in that order and no other
    beams (checked: each element's chain runs from its end 1's Exudyn node to its end 2's).

    Raises
    ------
    RuntimeError
        The model's beams are not those pieces (a builder that changed its order).
    """
    beams = [i for i in range(mbs.systemData.NumberOfObjects())
             if mbs.GetObject(i)["objectType"] in (BEAM_2D, BEAM_3D)]
    ends = [(structure.node_offset[b] + a, structure.node_offset[b] + c)
            for b, mesh in structure.meshes.items() for a, c in mesh.elements]
    if len(beams) != split * len(ends):
        raise RuntimeError(f"Exudyn model: {len(beams)} beams for {len(ends)} elements of "
                           f"{split} pieces")
    pieces = np.array(beams, dtype=int).reshape(len(ends), split)
    for (ga, gb), row in zip(ends, pieces):
        first = int(mbs.GetObject(int(row[0]))["nodeNumbers"][0])
        last = int(mbs.GetObject(int(row[-1]))["nodeNumbers"][1])
        if (first, last) != (int(model.node[ga]), int(model.node[gb])):
            raise RuntimeError("Exudyn model: the beams are not in the elements' order")
    return pieces


def add_section_sensors(mbs, exu, ei, pieces: np.ndarray) -> np.ndarray:
    """(E, split, 2) sensors of each piece's midpoint: its ``ForceLocal`` and ``TorqueLocal``
    at every step."""
    kinds = (exu.OutputVariableType.ForceLocal, exu.OutputVariableType.TorqueLocal)
    return np.array([[[mbs.AddSensor(ei.SensorBody(bodyNumber=int(p), localPosition=[0.0] * 3,
                                                   storeInternal=True, outputVariableType=k))
                       for k in kinds] for p in row] for row in pieces], dtype=int)


def element_axes(structure, pl) -> np.ndarray:
    """(E, 3, 3) every element's axes (columns) in the base frame at the placement ``pl``."""
    return np.concatenate([pl.rotation[b] @ mesh.axes for b, mesh in structure.meshes.items()
                           if len(mesh.elements)])


def to_element_axes(force: np.ndarray, moment: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Section forces (..., E, 6) in element axes (N, V_y, V_z, T, M_y, M_z) of planar
    beam resultants: force (..., E, 2) (n, Q in the beam's X, Y) and moment (..., E) (m
    about the plane's normal z), the elements' axes (E, 3, 3) in the plane's frame."""
    X = axes[:, :, 0]
    Y = np.cross([0.0, 0.0, 1.0], X)
    f = force[..., 0, None] * X + force[..., 1, None] * Y  # (..., E, 3), plane frame
    m = moment[..., None] * np.array([0.0, 0.0, 1.0])
    return np.concatenate([np.einsum("eji,...ej->...ei", axes, f),
                           np.einsum("eji,...ej->...ei", axes, m)], axis=-1)


def ends_from_midpoints(mid: np.ndarray) -> np.ndarray:
    """(..., E, 2, c) values at each element's two ends from its pieces' midpoint values
    (..., E, split, c) (module docstring)."""
    if mid.shape[-2] == 1:
        return np.concatenate([mid, mid], axis=-2)
    e1 = 1.5 * mid[..., 0, :] - 0.5 * mid[..., 1, :]
    e2 = 1.5 * mid[..., -1, :] - 0.5 * mid[..., -2, :]
    return np.stack([e1, e2], axis=-2)


def read_section_forces(mbs, sensors: np.ndarray, axes: np.ndarray | None) -> np.ndarray:
    """(nt, E, 2, 6) N and N m: every element's section forces at its ends in its axes, from
    the sensors of :func:`add_section_sensors` after the solve (``axes``:
    :func:`element_axes` at the reference configuration for a planar model, None for a
    spatial one, whose local frames are the element axes)."""
    E, split = sensors.shape[:2]
    data = [[[mbs.GetSensorStoredData(int(s))[:, 1:] for s in piece] for piece in row]
            for row in sensors]
    if axes is None:  # 3D: the local frames are the element axes
        mid = np.array([[np.hstack(p) for p in row] for row in data])  # (E, split, nt, 6)
        return ends_from_midpoints(np.moveaxis(mid, 2, 0))
    force = np.array([[p[0][:, :2] for p in row] for row in data])  # (E, split, nt, 2)
    moment = np.array([[p[1][:, 2] for p in row] for row in data])  # (E, split, nt)
    force, moment = np.moveaxis(force, 2, 0), np.moveaxis(moment, 2, 0)  # (nt, E, split, .)
    local = to_element_axes(np.moveaxis(force, 2, 0), np.moveaxis(moment, 2, 0), axes)
    return ends_from_midpoints(np.moveaxis(local, 0, 2))  # (nt, E, 2, 6)
