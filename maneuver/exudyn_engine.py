"""The independent reference: the same structure and slew in Exudyn, with geometrically exact
beams.

Nothing here reuses our finite elements, modes or integrators: the structure is rebuilt from
the scenario's meshes (geometry, sections, inertias, joints) as an Exudyn multibody system and
integrated by Exudyn's own implicit solver (generalized-alpha, Newton on the full nonlinear
equations; Gerstmayr, Exudyn, Multibody System Dynamics 2023). It is nonlinear in the elastic
deformation and exact in the rigid motion, so it carries every inertial coupling (Coriolis,
centrifugal, Euler), geometric stiffening and the basis motion that the modal models
approximate or leave out. What it shares with the code under test is only the scenario's data
and, for the outputs, the rigid configuration q(t) the outputs are measured against.

Planar scenarios (the only kind built today): every FE element of ours becomes ``split``
geometrically exact 2D beams (Simo-Reissner, shear deformable; ``ObjectBeamGeometricallyExact2D``
on ``NodeRigidBody2D`` nodes), so that each of our nodes is an Exudyn node and the outputs need
no interpolation. Bending theories map as:

=================  =====================  =========================================
theory             rotary inertia         shear stiffness
=================  =====================  =========================================
euler-bernoulli    rho I                  ``RIGID_SHEAR`` EI / L_b^2 (no shear)
rayleigh           rho I                  ``RIGID_SHEAR`` EI / L_b^2 (no shear)
timoshenko         rho I                  k G A
=================  =====================  =========================================

Euler-Bernoulli beams keep rho I because Exudyn's mass matrix needs it; for the slender beams
this admits, rotary inertia changes the bending frequencies by ~ (pi r_g / L)^2, under 1e-4
for the shipped scenarios (r_g the section's radius of gyration). A "no shear" stiffness of
1e4 EI / L_b^2 (L_b the beam's length) makes the shear flexibility 1e-4 of the bending
flexibility of the beam's first mode; larger values stall Newton on slender beams
(LIBRARY-NOTES).

Rigid bodies and point masses are ``ObjectRigidBody2D`` on the node that carries them (mass,
centre-of-mass offset, inertia about the node). A joint ties the child's root node to the
parent's point: ``RevoluteJoint2D`` for the position and a coordinate constraint on the two
rotation coordinates, whose offset is the scripted q(t) - q(0) (a locked joint: zero); an
elastic joint is a rotational coordinate spring about the scripted angle. A clamped base ties
the root to the ground; a free base leaves it free, so the system's momentum stays zero by
itself.

Outputs, in the layout of the other methods:

* elastic displacement of a point = its Exudyn position minus its rigid position at q(t) (from
  the kinematic tree), base frame;
* joint torque = the Lagrange multiplier of the joint's rotation constraint (the torque the
  drive applies to the child);
* free base: the base frame is the rigid frame that the elastic displacement leaves with zero
  linear and angular momentum-weighted residual, Phi_r^T M u = 0 (the mean-axis condition that
  the system modes satisfy by their mass-orthogonality to the rigid modes), found by
  Gauss-Newton at each step with the structure's mass matrix in body axes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from modal_db.errors import ScenarioError
from modal_db.scenario import BASE, BeamSpec, RigidSpec
from modal_db.structure import Structure

# Shear stiffness of a shear-rigid beam, in units of EI / L_b^2 (see the module docstring).
RIGID_SHEAR = 1.0e4
# Newton's absolute tolerance, in units of the stiffest member's axial or shear stiffness (N):
# round-off in the residual is ~ 1e-16 of it, so a fixed absolute tolerance (Exudyn's 1e-10 N)
# cannot be met by stiff slender members (the aluminium arm: EA = 3.8e7 N).
ABS_TOL_PER_STIFFNESS = 1e-12
# Each beam gets at least this many Exudyn elements: the linear geometrically exact element
# converges like a second-order element; the convergence test shows the peak settled to < 0.1 %.
MIN_ELEMENTS_PER_BEAM = 16
INSTALL_HINT = "pip install 'flexslew[exudyn]' (or pip install exudyn)"


def exudyn_version(source) -> str:
    """The installed Exudyn's version; without it, a ScenarioError naming the option."""
    try:
        import exudyn
    except ImportError:
        raise ScenarioError(source, "--method exudyn", f"the optional engine Exudyn installed "
                            f"({INSTALL_HINT})", "no module exudyn") from None
    return exudyn.__version__


@dataclass(frozen=True)
class EngineSettings:
    """How the Exudyn model is discretised and integrated.

    split : Exudyn beam elements per FE element of ours
    step : s, constant time step
    spectral_radius : generalized-alpha rho_infinity (0.98: barely any numerical damping of the
        resolved band, enough to calm the unresolved axial and shear modes)
    newton_tol : Newton's relative tolerance (1e-6 fails at the start of slow motions where
        the residual is tiny; LIBRARY-NOTES)
    """

    split: int
    step: float
    spectral_radius: float = 0.98
    newton_tol: float = 1e-4

    def describe(self, structure: Structure) -> str:
        per_beam = [self.split * len(m.elements) for m in structure.meshes.values()
                    if len(m.elements)]
        els = (f"{min(per_beam)}-{max(per_beam)}" if per_beam and min(per_beam) != max(per_beam)
               else str(per_beam[0]) if per_beam else "0")
        return (f"2D geometrically exact beams, {els} elements per body ({self.split} per FE "
                f"element), step {1e3 * self.step:.4g} ms, generalized-alpha "
                f"rho_inf {self.spectral_radius:g}")


def check_representable(structure: Structure, source, loads=()) -> None:
    """Refuse, in one line naming the feature, what the Exudyn model does not represent.
    ``loads``: the (LoadSpec, Profile) pairs of ``[slew] loads``."""
    scen = structure.scenario
    if scen.base == "free" and loads:
        name = loads[0][0].name
        raise ScenarioError(source, f"loads.{name}", "no [slew] loads on a free base for "
                            "--method exudyn (their base-frame direction moves with the "
                            "mean-axis frame, which the engine run only knows afterwards)", name)
    if not scen.planar:
        raise ScenarioError(source, "base.planar", "a planar scenario for --method exudyn "
                            "(3D structures are not built in Exudyn yet)", False)
    for b in scen.bodies:
        if not isinstance(b, (BeamSpec, RigidSpec)):
            raise ScenarioError(source, f"bodies.{b.name}.type", "beam or rigid bodies for "
                                "--method exudyn", type(b).__name__)
    for att in structure.attachments:
        if att.parent == BASE:
            continue
        if np.linalg.norm(att.parent_offset) > 1e-9 and len(structure.meshes[att.parent]
                                                             .elements):
            raise ScenarioError(source, f"joints.{att.joint}.at", "a point on the parent "
                                "beam's axis for --method exudyn", list(att.parent_offset))
    for p in scen.points:
        node, off = structure.node_index(p.body, np.array(p.at))
        if np.linalg.norm(off) > 1e-9 and len(structure.meshes[p.body].elements):
            raise ScenarioError(source, f"points.{p.name}.at", "a point on the beam's axis "
                                "for --method exudyn", list(p.at))


def choose_settings(structure: Structure, dt_max: float, split: int | None = None,
                    step: float | None = None) -> EngineSettings:
    """Default discretisation: every beam body at least ``MIN_ELEMENTS_PER_BEAM`` elements and
    at least two per FE element of ours; the step ``dt_max`` (the full-order references' rule:
    20 steps in the period of the highest retained mode, 200 per move ...) unless given."""
    if split is None:
        counts = [len(m.elements) for m in structure.meshes.values() if len(m.elements)]
        split = max(2, math.ceil(MIN_ELEMENTS_PER_BEAM / min(counts))) if counts else 1
    return EngineSettings(split=int(split), step=float(step if step is not None else dt_max))


@dataclass(frozen=True)
class EngineRun:
    """An Exudyn run sampled at its steps t (nt,) s: point -> (nt, 3) world positions m,
    joint torques (nt, nq) N m (the drive's torque on the child), our mesh nodes' world
    positions (nt, N, 3) and rotations about z (nt, N) rad at the steps ``node_steps``, and
    their reference angles ``node_angle0`` (N,) rad (cross section or body, at t = 0)."""

    t: np.ndarray
    point_position: dict
    torque: np.ndarray
    node_steps: np.ndarray
    node_position: np.ndarray
    node_angle: np.ndarray
    node_angle0: np.ndarray
    settings: EngineSettings


def _rot2(phi: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s], [s, c]])


def _angle(R: np.ndarray) -> float:
    """Rotation angle about z of a planar rotation matrix (3, 3)."""
    return math.atan2(R[1, 0], R[0, 0])


def simulate(structure: Structure, slew, q0: np.ndarray, loads: list, settings: EngineSettings,
             duration: float, node_steps: np.ndarray | None = None,
             source=None) -> EngineRun:
    """Build the planar Exudyn model at q0 and integrate the slew over ``duration``.

    Parameters
    ----------
    slew : maneuver.slew.Slew, giving q(t) (rad) for the movable joints
    q0 : (nq,) rad, the configuration at t = 0 (the reference configuration of the model)
    loads : (LoadSpec, Profile) pairs of ``[slew] loads``
    node_steps : step indices at which to keep every mesh node of ours (for the viewer and the
        free base's frame), None for every step
    """
    import exudyn as exu
    from exudyn import itemInterface as ei

    from modal_db.kinematics import place

    scen = structure.scenario
    source = source or scen.path
    check_representable(structure, source, loads)
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    pl = place(structure.tree, q0)
    split = settings.split

    # Nodes: ours first (global numbering), each with its world position and the reference
    # angle of its cross section (beam axis) or body.
    n_nodes = structure.n_nodes
    pos0 = np.zeros((n_nodes, 2))
    phi0 = np.zeros(n_nodes)
    exu_node = np.zeros(n_nodes, dtype=int)
    for body, mesh in structure.meshes.items():
        off = structure.node_offset[body]
        R = pl.rotation[body]
        ang_body = _angle(R)
        ang = np.full(mesh.n_nodes, ang_body)
        for e, (a, b) in enumerate(mesh.elements):
            d = R @ mesh.axes[e][:, 0]
            ang[a] = ang[b] = math.atan2(d[1], d[0])
        for i in range(mesh.n_nodes):
            g = off + i
            pos0[g] = pl.nodes[body][i][:2]
            phi0[g] = ang[i]
            exu_node[g] = mbs.AddNode(ei.NodeRigidBody2D(
                referenceCoordinates=[pos0[g, 0], pos0[g, 1], phi0[g]]))

    # Beams: each FE element of ours split into `split` geometrically exact elements.
    max_stiffness = 1.0
    for body, mesh in structure.meshes.items():
        off = structure.node_offset[body]
        spec = scen.body(body)
        L_b = spec.length if isinstance(spec, BeamSpec) else None
        for e, (a, b) in enumerate(mesh.elements):
            s = mesh.sections[e]
            # Bending in the plane: about the element axis that is normal to the plane.
            z_world = (pl.rotation[body] @ mesh.axes[e])[:, 2]
            inertia = s.Iz if abs(z_world[2]) > 0.5 else s.Iy
            EI = s.E * inertia
            if s.theory == "timoshenko":
                shear = s.shear_factor * s.G * s.A
            else:
                shear = RIGID_SHEAR * EI / L_b**2
            max_stiffness = max(max_stiffness, s.E * s.A, shear)
            ga, gb = off + a, off + b
            chain = [exu_node[ga]]
            for k in range(1, split):
                f = k / split
                p = (1 - f) * pos0[ga] + f * pos0[gb]
                chain.append(mbs.AddNode(ei.NodeRigidBody2D(
                    referenceCoordinates=[p[0], p[1], phi0[ga]])))
            chain.append(exu_node[gb])
            Le = float(np.linalg.norm(pos0[gb] - pos0[ga])) / split
            for n1, n2 in zip(chain[:-1], chain[1:]):
                mbs.AddObject(ei.ObjectBeamGeometricallyExact2D(
                    nodeNumbers=[n1, n2], length=Le, massPerLength=s.rho * s.A,
                    crossSectionInertia=s.rho * inertia, bendingStiffness=EI,
                    axialStiffness=s.E * s.A, shearStiffness=shear))

    # Rigid inertias (rigid bodies, point masses) on the nodes that carry them.
    body_obj: dict[int, int] = {}
    for body, mesh in structure.meshes.items():
        off = structure.node_offset[body]
        R = pl.rotation[body]
        for ine in mesh.inertias:
            g = off + ine.node
            c_world = R @ ine.offset
            c_local = _rot2(phi0[g]).T @ c_world[:2]
            Izz = float((R @ ine.inertia @ R.T)[2, 2]) + ine.mass * float(c_local @ c_local)
            o = mbs.AddObject(ei.ObjectRigidBody2D(nodeNumber=exu_node[g], mass=ine.mass,
                                                   inertia=Izz, centerOfMass=list(c_local)))
            body_obj.setdefault(g, o)

    def coordinate_marker(g: int, c: int) -> int:
        return mbs.AddMarker(ei.MarkerNodeCoordinate(nodeNumber=exu_node[g], coordinate=c))

    ground = mbs.AddNode(ei.NodePointGround())
    ground_coord = mbs.AddMarker(ei.MarkerNodeCoordinate(nodeNumber=ground, coordinate=0))

    # Joints. A driven rotation offset follows the slew script of its joint.
    movable = [j.name for j in scen.movable]
    torque_sensors: list[int | None] = [None] * len(movable)
    offsets = {}
    for k, name in enumerate(movable):
        script = slew.scripts[k]
        base_angle = float(q0[k])
        offsets[name] = _script_offset(script, base_angle)
    for att in structure.attachments:
        spec = next(j for j in scen.joints if j.name == att.joint)
        child = structure.meshes[att.child]
        root = structure.node_offset[att.child] + int(child.root_nodes[0])
        if att.parent == BASE and scen.base == "free":
            continue
        if att.parent == BASE:
            for c in range(2):
                mbs.AddObject(ei.ObjectConnectorCoordinate(
                    markerNumbers=[ground_coord, coordinate_marker(root, c)]))
            rot_parent = ground_coord
        else:
            pn = att.parent_node
            if np.linalg.norm(att.parent_offset) > 1e-9:
                r_world = pl.rotation[att.parent] @ att.parent_offset
                loc = _rot2(phi0[pn]).T @ r_world[:2]
                m_parent = mbs.AddMarker(ei.MarkerBodyPosition(
                    bodyNumber=body_obj[pn], localPosition=[loc[0], loc[1], 0.0]))
            else:
                m_parent = mbs.AddMarker(ei.MarkerNodePosition(nodeNumber=exu_node[pn]))
            m_child = mbs.AddMarker(ei.MarkerNodePosition(nodeNumber=exu_node[root]))
            mbs.AddObject(ei.ObjectJointRevolute2D(markerNumbers=[m_parent, m_child]))
            rot_parent = coordinate_marker(pn, 2)
        rot_child = coordinate_marker(root, 2)
        if spec.type != "revolute":
            mbs.AddObject(ei.ObjectConnectorCoordinate(markerNumbers=[rot_parent, rot_child]))
            continue
        axis_z = float((pl.rotation[att.child] @ np.array(spec.axis))[2])
        sign = 1.0 if axis_z > 0 else -1.0
        drive = offsets[spec.name]
        k = movable.index(spec.name)
        if spec.stiffness is None:
            obj = mbs.AddObject(ei.ObjectConnectorCoordinate(
                markerNumbers=[rot_parent, rot_child],
                offsetUserFunction=lambda mbs_, t, item, off, d=drive, s=sign: s * d(t)))
        else:
            def spring(mbs_, t, item, dl, dl_t, kk, dd, off, d=drive, s=sign):
                return kk * (dl - s * d(t))
            obj = mbs.AddObject(ei.ObjectConnectorCoordinateSpringDamper(
                markerNumbers=[rot_parent, rot_child], stiffness=spec.stiffness,
                springForceUserFunction=spring))
        # The multiplier (spring force) acts on the child against the positive coordinate:
        # the drive's torque about the joint axis is -sign times it.
        torque_sensors[k] = (mbs.AddSensor(ei.SensorObject(
            objectNumber=obj, storeInternal=True,
            outputVariableType=exu.OutputVariableType.Force)), -sign)

    for spec, prof in loads:
        _add_load(mbs, ei, structure, spec, prof, exu_node, phi0, body_obj, pl, slew, source)

    point_nodes = {}
    for p in scen.points:
        g, off_body = structure.node_index(p.body, np.array(p.at))
        point_nodes[p.name] = (g, (pl.rotation[p.body] @ off_body)[:2])
    needed = sorted({g for g, _ in point_nodes.values()})
    node_sensor = {g: mbs.AddSensor(ei.SensorNode(
        nodeNumber=exu_node[g], storeInternal=True,
        outputVariableType=exu.OutputVariableType.Coordinates)) for g in needed}
    all_nodes = node_steps is None or len(node_steps) > 0
    if all_nodes:
        for g in range(n_nodes):
            if g not in node_sensor:
                node_sensor[g] = mbs.AddSensor(ei.SensorNode(
                    nodeNumber=exu_node[g], storeInternal=True,
                    outputVariableType=exu.OutputVariableType.Coordinates))

    mbs.Assemble()
    n_steps = max(1, math.ceil(duration / settings.step - 1e-9))
    ss = exu.SimulationSettings()
    ti = ss.timeIntegration
    ti.numberOfSteps = n_steps
    ti.endTime = duration
    ti.generalizedAlpha.spectralRadius = settings.spectral_radius
    ti.newton.relativeTolerance = settings.newton_tol
    ti.newton.absoluteTolerance = ABS_TOL_PER_STIFFNESS * max_stiffness
    ti.verboseMode = 0

    ss.solution.file.write = False
    ss.solution.sensors.writePeriod = 0.5 * duration / n_steps  # every step
    ss.show.computationTime = False
    ss.show.statistics = False
    n_coords = mbs.systemData.ODE2Size()
    ss.linearSolver.solverType = (exu.LinearSolverType.EigenSparse if n_coords > 100
                                  else exu.LinearSolverType.EXUdense)
    printing = exu.config.printToConsole
    exu.config.printToConsole = False  # its failure banner would bypass our one-line message
    try:
        ok = mbs.SolveDynamic(ss)
    except exu.SolverError:
        ok = False
    finally:
        exu.config.printToConsole = printing
    if not ok:
        raise ScenarioError(source, "slew", f"a slew Exudyn's Newton iteration can follow "
                            f"at step {settings.step:.3g} s (try a smaller --exudyn-step)",
                            "no convergence")

    def series(g):
        d = mbs.GetSensorStoredData(node_sensor[g])
        return d[:, 0], d[:, 1:4]

    t, _ = series(needed[0]) if needed else (None, None)
    if t is None:
        t = np.linspace(0.0, duration, n_steps + 1)
    point_position = {}
    for name, (g, r) in point_nodes.items():
        _, c = series(g)
        phi = c[:, 2]  # rotation since the reference
        cs, sn = np.cos(phi), np.sin(phi)
        px = pos0[g, 0] + c[:, 0] + cs * r[0] - sn * r[1]
        py = pos0[g, 1] + c[:, 1] + sn * r[0] + cs * r[1]
        point_position[name] = np.column_stack([px, py, np.zeros_like(px)])
    torque = np.zeros((len(t), len(movable)))
    for k, ts in enumerate(torque_sensors):
        if ts is not None:
            sid, sgn = ts
            torque[:, k] = sgn * mbs.GetSensorStoredData(sid)[:, 1]
    steps = np.arange(len(t)) if node_steps is None else np.asarray(node_steps, dtype=int)
    node_position = np.zeros((len(steps), n_nodes, 3))
    node_angle = np.zeros((len(steps), n_nodes))
    if all_nodes and len(steps):
        for g in range(n_nodes):
            _, c = series(g)
            node_position[:, g, :2] = pos0[g] + c[steps, :2]
            node_angle[:, g] = phi0[g] + c[steps, 2]
    return EngineRun(t, point_position, torque, steps, node_position, node_angle, phi0.copy(),
                     settings)


def _script_offset(script, q_start: float):
    """A scalar function t -> q(t) - q_start of one joint's script, cached on the last t
    (Newton calls it at one time many times)."""
    last = [None, 0.0]

    def d(t: float) -> float:
        if t != last[0]:
            q, _, _ = script.evaluate(np.array([t]))
            last[0], last[1] = t, float(q[0]) - q_start
        return last[1]
    return d


def _add_load(mbs, ei, structure, spec, prof, exu_node, phi0, body_obj, pl, slew, source):
    """A named load of ``[slew] loads``: a force or moment at a point, value(t) times its
    direction (base frame, or turning with the body's rigid rotation for frame = "body")."""
    from modal_db.kinematics import place

    scen = structure.scenario
    point = next(p for p in scen.points if p.name == spec.point)
    g, off_body = structure.node_index(point.body, np.array(point.at))
    d0 = np.array(spec.direction, float)
    if spec.type == "force" and np.linalg.norm(off_body) > 1e-9:
        r = _rot2(phi0[g]).T @ (pl.rotation[point.body] @ off_body)[:2]
        marker = mbs.AddMarker(ei.MarkerBodyPosition(bodyNumber=body_obj[g],
                                                     localPosition=[r[0], r[1], 0.0]))
    elif spec.type == "force":
        marker = mbs.AddMarker(ei.MarkerNodePosition(nodeNumber=exu_node[g]))
    else:
        marker = mbs.AddMarker(ei.MarkerNodeRigid(nodeNumber=exu_node[g]))

    def direction(t):
        if spec.frame != "body":
            return d0
        q, _, _ = slew(np.array([t]))
        return place(structure.tree, q[0]).rotation[point.body] @ d0

    def vector(mbs_, t, load):
        return list(float(prof.value(np.array([t]))[0]) * direction(t))
    if spec.type == "force":
        mbs.AddLoad(ei.LoadForceVector(markerNumber=marker, loadVector=[0.0, 0.0, 0.0],
                                       loadVectorUserFunction=vector))
    else:
        mbs.AddLoad(ei.LoadTorqueVector(markerNumber=marker, loadVector=[0.0, 0.0, 0.0],
                                        loadVectorUserFunction=vector))


@dataclass(frozen=True)
class EngineMotion:
    """An Exudyn run in the quantities of the other methods, on its steps t (nt,):
    elastic, total : point -> (nt, 3) m (base frame / world); base_pose : (nt, 7) the base
    frame's pose (xyz, quaternion xyzw; identity for a clamped base); u_record : (len(record),
    6 N) our nodes' elastic DOFs (base frame) at the steps ``record``."""

    t: np.ndarray
    elastic: dict
    total: dict
    base_pose: np.ndarray
    u_record: np.ndarray


def _body_mass(structure: Structure, q0: np.ndarray):
    """In-plane DOFs (u_x, u_y, theta_z of every node) of the full nodal mass matrix in body
    axes, which does not depend on q: M_body = Rot^T M_full(q) Rot."""
    import scipy.sparse as sp

    from modal_db.assembly import assemble

    asm = assemble(structure, q0)
    blocks = []
    for body, mesh in structure.meshes.items():
        R = asm.body_rotation[body]
        blocks.extend([sp.block_diag([R, R])] * mesh.n_nodes)
    Rot = sp.block_diag(blocks, format="csr")
    M = (Rot.T @ asm.M_full @ Rot).tocsr()
    keep = (np.arange(structure.n_full_dofs) % 6)
    keep = np.flatnonzero((keep == 0) | (keep == 1) | (keep == 5))
    return M[keep][:, keep].tocsr()


def engine_motion(structure: Structure, run: EngineRun, q: np.ndarray,
                  record: np.ndarray) -> EngineMotion:
    """Elastic displacements of the points and nodes against the rigid configuration q(t)
    (nt, nq) rad, in the base frame (free base: the mean-axis frame of the module docstring,
    which needs every node at every step)."""
    from modal_db.kinematics import place

    scen = structure.scenario
    tree = structure.tree
    nt = len(run.t)
    free = scen.base == "free"
    names = list(structure.meshes)
    counts = [m.n_nodes for m in structure.meshes.values()]
    body_of_node = np.repeat(np.arange(len(names)), counts)
    pl0 = place(tree, q[0])
    ang0 = np.array([_angle(pl0.rotation[b]) for b in names])
    phi_ref = run.node_angle0
    pose = np.zeros((nt, 3))  # x, y, theta of the base frame
    slot = {int(k): j for j, k in enumerate(run.node_steps)}
    if free:
        if len(run.node_steps) != nt:
            raise ValueError("a free base needs every node at every step")
        Mb = _body_mass(structure, q[0])
    elastic = {p.name: np.zeros((nt, 3)) for p in scen.points}
    u_rec = np.zeros((len(record), structure.n_full_dofs))
    rec_slot = {int(k): j for j, k in enumerate(record)}
    guess = np.zeros(3)
    for i in range(nt):
        pl = place(tree, q[i])
        if free or i in rec_slot:
            X = np.concatenate([pl.nodes[b] for b in names])[:, :2]
            ang = np.array([_angle(pl.rotation[b]) for b in names])
            phi_rigid = phi_ref + (ang - ang0)[body_of_node]
            x = run.node_position[slot[i], :, :2]
            phi = run.node_angle[slot[i]]

            if free:
                ca, sa = np.cos(ang)[body_of_node], np.sin(ang)[body_of_node]
                Phi = np.zeros((len(X), 3, 3))  # node, (w_x, w_y, theta), mode
                for m, e in enumerate(([1.0, 0.0], [0.0, 1.0])):
                    Phi[:, 0, m] = ca * e[0] + sa * e[1]
                    Phi[:, 1, m] = -sa * e[0] + ca * e[1]
                Phi[:, 0, 2] = ca * -X[:, 1] + sa * X[:, 0]
                Phi[:, 1, 2] = -sa * -X[:, 1] + ca * X[:, 0]
                Phi[:, 2, 2] = 1.0
                Phi = Phi.reshape(-1, 3)
                MPhi = Mb @ Phi
                A = Phi.T @ MPhi
                for _ in range(3):  # Gauss-Newton on Phi_r^T M (w - Phi delta) = 0
                    u, th = _residual(x, phi, X, phi_rigid, guess)
                    w = np.column_stack([ca * u[:, 0] + sa * u[:, 1],
                                         -sa * u[:, 0] + ca * u[:, 1], th]).reshape(-1)
                    dlt = np.linalg.solve(A, MPhi.T @ w)
                    c, s = math.cos(guess[2]), math.sin(guess[2])
                    guess = guess + np.array([c * dlt[0] - s * dlt[1], s * dlt[0] + c * dlt[1],
                                              dlt[2]])
                pose[i] = guess
            if i in rec_slot:
                u, th = _residual(x, phi, X, phi_rigid, pose[i])
                full = np.zeros((len(X), 6))
                full[:, :2] = u
                full[:, 5] = th
                u_rec[rec_slot[i]] = full.reshape(-1)
        c, s = math.cos(pose[i, 2]), math.sin(pose[i, 2])
        for p in scen.points:
            xp = run.point_position[p.name][i]
            d = xp[:2] - pose[i, :2]
            rigid = pl_point(structure, pl, p)
            elastic[p.name][i, :2] = [c * d[0] + s * d[1] - rigid[0],
                                      -s * d[0] + c * d[1] - rigid[1]]
    half = pose[:, 2] / 2
    base_pose = np.column_stack([pose[:, 0], pose[:, 1], np.zeros(nt), np.zeros(nt),
                                 np.zeros(nt), np.sin(half), np.cos(half)])
    return EngineMotion(run.t, elastic, dict(run.point_position), base_pose, u_rec)


def _residual(x: np.ndarray, phi: np.ndarray, X: np.ndarray, phi_rigid: np.ndarray,
              pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Elastic displacement (N, 2) and rotation (N,) of nodes at world positions x and angles
    phi against their rigid positions X and angles phi_rigid in a base frame at pose
    (x, y, theta)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    d = x - pose[:2]
    u = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]]) - X
    return u, phi - pose[2] - phi_rigid


def pl_point(structure: Structure, pl, point) -> np.ndarray:
    """Rigid base-frame position of a named point from a placement."""
    return pl.origin[point.body] + pl.rotation[point.body] @ np.array(point.at)
