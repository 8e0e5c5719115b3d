"""A scenario made concrete: body meshes, attachments and the Pinocchio tree.

:func:`build_structure` is the one place where a :class:`~modal_db.scenario.Scenario` becomes a
model that can be assembled at any configuration (:func:`modal_db.assembly.assemble`): the
meshes, the Pinocchio tree and the :class:`~modal_db.topology.AssemblyModel` are built here
once, and nothing here depends on the configuration.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from .bodies import body_matrices, rigid_inertia
from .constraints import ConstraintError, condensed, identity
from .errors import ScenarioError
from .frames import BASE
from .kinematics import Tree, build_tree
from .mesh import BodyMesh, Inertia, body_mesh, with_inertias
from .scenario import BeamSpec, Scenario
from .specs import MatricesSpec, NastranSpec
from .topology import AssemblyModel, build_model


@dataclass(frozen=True)
class Attachment:
    """How a joint ties its child to its parent.

    ``parent_node`` is the parent mesh's node nearest the attachment point and
    ``parent_offset`` the point's offset from it (m, parent frame); the child's root nodes are
    joined to that point rigidly, or with a torsional spring about the joint axis.
    ``parent_node`` is -1 for a joint from the base.
    """

    joint: str
    parent: str
    child: str
    parent_node: int
    parent_offset: np.ndarray


@dataclass(frozen=True)
class Structure:
    """Everything configuration-independent about a structure.

    Attributes
    ----------
    scenario : Scenario
    meshes : mapping body -> BodyMesh (in the body frame), scenario order
    node_offset : mapping body -> index of its first node in the global node numbering
    attachments : tuple of Attachment, one per joint, topological order
    tree : Tree
    model : AssemblyModel
        The DOF maps, local matrices and sparsity patterns (:mod:`modal_db.topology`),
        filled at a configuration by :func:`modal_db.assembly.assemble`. Built on first
        use: a slew on an existing database never assembles, and building it was a fifth
        of such a run's time at 768 DOF (benchmarks/bench_peers.py).
    """

    scenario: Scenario
    meshes: Mapping[str, BodyMesh]
    node_offset: Mapping[str, int]
    attachments: tuple[Attachment, ...]
    tree: Tree

    @cached_property
    def model(self) -> AssemblyModel:
        # cached_property writes the instance's __dict__ directly, which a frozen
        # dataclass allows: the structure stays immutable to its users.
        return build_model(self.scenario, self.meshes, self.node_offset,
                           list(self.attachments))

    @property
    def n_nodes(self) -> int:
        return sum(m.n_nodes for m in self.meshes.values())

    @property
    def n_full_dofs(self) -> int:
        return 6 * self.n_nodes

    def node_index(self, body: str, point: np.ndarray) -> tuple[int, np.ndarray]:
        """Global index of the node of ``body`` nearest ``point`` (body frame) and the offset
        of the point from it (body frame)."""
        mesh = self.meshes[body]
        i = mesh.nearest_node(point)
        return self.node_offset[body] + i, np.asarray(point, float) - mesh.nodes[i]


def build_structure(scen: Scenario) -> Structure:
    """Mesh every body, attach point masses, and build the kinematic tree.

    Parameters
    ----------
    scen
        A validated scenario (:func:`modal_db.scenario.load_scenario`).

    Returns
    -------
    Structure
        Built once per scenario; :func:`modal_db.assembly.assemble` fills its matrices at
        any configuration.
    """
    stations: dict[str, list[float]] = {b.name: [] for b in scen.bodies}

    def station(body: str, at) -> None:
        spec = scen.body(body)
        if isinstance(spec, BeamSpec):
            stations[body].append(float(np.dot(at, spec.direction)))

    for j in scen.joints:
        if j.parent != BASE:
            station(j.parent, j.at)
    for p in scen.points:
        station(p.body, p.at)
    for pm in scen.point_masses:
        station(pm.body, pm.at)

    meshes: dict[str, BodyMesh] = {}
    for b in scen.bodies:
        mesh = body_mesh(b, stations[b.name])
        extra = []
        for pm in scen.point_masses:
            if pm.body == b.name:
                node = mesh.nearest_node(pm.at)
                extra.append(Inertia(node, pm.mass, np.array(pm.at) - mesh.nodes[node],
                                     np.array(pm.inertia)))
        meshes[b.name] = with_inertias(mesh, extra)

    offsets, n = {}, 0
    for name, mesh in meshes.items():
        offsets[name] = n
        n += mesh.n_nodes

    attachments = []
    for j in scen.joints:
        if j.parent == BASE:
            attachments.append(Attachment(j.name, BASE, j.child, -1, np.zeros(3)))
        else:
            pm = meshes[j.parent]
            i = _attachment_node(scen, j, pm)
            attachments.append(Attachment(j.name, j.parent, j.child, offsets[j.parent] + i,
                                          np.array(j.at) - pm.nodes[i]))

    tree = build_tree(scen, {k: m.nodes for k, m in meshes.items()},
                      {k: rigid_inertia(m) for k, m in meshes.items()})
    for b in scen.bodies:
        if isinstance(b, (NastranSpec, MatricesSpec)):
            keep = set(int(r) for r in meshes[b.name].root_nodes)
            # The DOFs of these nodes are the structure's own (not a parent's): each needs
            # mass, of its own or from the root of the body attached there.
            fed: dict[int, tuple[bool, bool]] = {}
            if scen.base == "free" and next(a for a in attachments
                                            if a.child == b.name).parent == BASE:
                fed.update({k: (False, False) for k in keep})
            for a in attachments:
                if a.parent == b.name:
                    k = a.parent_node - offsets[b.name]
                    keep.add(k)
                    t, r = _root_mass(meshes[a.child])
                    old = fed.get(k, (False, False))
                    fed[k] = (old[0] or t, old[1] or r)
            meshes[b.name] = _condensed(scen, b, meshes[b.name], keep, fed)
    return Structure(scen, meshes, offsets, tuple(attachments), tree)


def _source(spec) -> str:
    """The file a body of another tool came from, for messages."""
    return str(spec.file if isinstance(spec, NastranSpec) else spec.files["stiffness"])


def _attachment_node(scen: Scenario, joint, mesh: BodyMesh) -> int:
    """The parent's node a joint holds: the node nearest its point, or, if that node follows
    another rigidly (a deck's RBE2 dependent), that other node; a node whose DOFs are partly
    free of the link or missing is refused."""
    i = mesh.nearest_node(joint.at)
    con = mesh.constraint
    if con is None or not con.dependent[i].any():
        return i
    if con.follows[i] >= 0:
        return int(con.follows[i])
    raise ScenarioError(scen.path, f"joints.{joint.name}", "an attachment at a grid "
                        f"with all six DOFs of its own; {mesh.node_name(i)} is partly free "
                        "of a rigid link, or lacks some of them", list(joint.at))


def _root_mass(mesh: BodyMesh) -> tuple[bool, bool]:
    """Whether a body's root nodes carry mass on their translations and on their rotations
    (their own mass matrix, before any condensation)."""
    _, M = body_matrices(mesh, np.eye(3))
    rows = np.asarray(abs(M).sum(axis=1)).ravel().reshape(-1, 6)[np.asarray(mesh.root_nodes)]
    return bool(rows[:, :3].any()), bool(rows[:, 3:].any())


def _condensed(scen: Scenario, spec, mesh: BodyMesh, keep: set[int],
               fed: dict[int, tuple[bool, bool]]) -> BodyMesh:
    """The mesh of a body from another tool with its massless coordinates condensed
    (:func:`modal_db.constraints.condensed`), ``keep`` the attachment nodes, ``fed`` those
    whose DOFs are the structure's and whether an attached body gives them mass."""
    K, M = body_matrices(mesh, np.eye(3))
    con = mesh.constraint if mesh.constraint is not None else identity(mesh.n_nodes)
    for k in keep:
        if con.dependent[k].any():
            raise ScenarioError(_source(spec), mesh.node_name(k), "an attachment (a root or "
                                "a child joint's grid) with all six DOFs of its own",
                                "a dependent grid of a rigid link, or one lacking DOFs")
    try:
        out = condensed(con, K, M, keep, planar=scen.planar, fed=fed)
    except ConstraintError as exc:
        where = mesh.node_name(exc.node) if exc.node >= 0 else f"bodies.{spec.name}"
        raise ScenarioError(_source(spec), where, exc.expected, exc.got) from None
    if out is con and mesh.constraint is None:
        return mesh
    return replace(mesh, constraint=out)
