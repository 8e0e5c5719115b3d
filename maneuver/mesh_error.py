"""The FE mesh part of a slew's error estimate: one level of mesh refinement, at a few
configurations, propagated through the slew.

At up to :data:`CONFIGURATIONS` grid points the slew passes (the nearest to its start and
its end; to its middle and its largest response where those coincide), the structure is
meshed again with twice the elements in every beam and every lattice member
(:func:`refined_scenario`) and solved there (:func:`modal_db.modes.system_modes`, the
builder's own projections). Its modes are matched to the database's tracked ones on their
maps (points, forcing, rigid influence: the mode shapes of two meshes share no DOF vector;
:func:`align`), and the differences of every map the integrator reads - frequencies, point
maps, forcing maps, influence coefficients, and the complete model's k x k coupling and
second-order output maps - are added to the database at every grid point (each takes the
difference of the nearest of those configurations: the mesh error depends on the element
size against the modes' wavelengths, which the configuration changes slowly). The same
slew on the same samples on that corrected database, against the run: the difference is
the mesh part, divided by 1 - 2^-p.

Why 1 - 2^-p: the mesh converges as h^p, so the coarse mesh's error is e_h = c h^p and the
one-level difference u_h/2 - u_h = (1 - 2^-p) e_h (Richardson again). Hermite cubic beam
elements converge as h^4 in frequency (Strang & Fix 1973, the eigenvalue error
O(h^(2(k+1-m))) for degree k = 3, order m = 2), so the divisor is 15/16; were the
response's order 2, the estimate would be 3/4 of the error, within the factor 2 it is held to.

What it covers: the FE discretisation of the beams and lattices, in the modes' frequencies
and in the maps the slew is driven and read through. Not the beam theory itself (Euler-Bernoulli,
Rayleigh or Timoshenko: a finer mesh of the same theory), and no part for bodies meshed
elsewhere (exported matrices, Nastran decks), which are named in
:attr:`MeshEstimate.covers`.

What it costs: the refined mesh's maps at a grid point depend on the structure, the loads and
that point, not on the slew, so they are solved once and kept beside the database, in
``FILE.mesh.npz`` (:func:`fine_maps`; ``docs/database-format.md``): a later run of any slew
on that database reads them instead of meshing and solving again, and solves only the grid
points no earlier run needed. What is kept are the finer mesh's own maps, in its solver's
order, and the matching to the database's modes is redone on every run, so a run reading
them prints the same figures, bit for bit, as one solving them. What remains of the part's
cost is the second integration of the slew.
"""

from __future__ import annotations

import hashlib
import io
import os
import zipfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from modal_db.assembly import assemble
from modal_db.database import Database, nearest_points
from modal_db.inertial import inertial_maps
from modal_db.modes import system_modes
from modal_db.reduced import point_data
from modal_db.scenario import Scenario
from modal_db.second_order import path_elements, second_order_maps
from modal_db.specs import BeamSpec, LatticeSpec, RigidSpec
from modal_db.store import MODE_AXIS, PAIR_AXES
from modal_db.structure import build_structure

#: Grid points solved on the refined mesh, at most. Two: on the mesh variants of
#: tests/test_mesh_estimate.py and the two-link arm at one element a link, one to four
#: points moved the estimate by at most 0.2 of the error (1.00-1.20 with one, 0.89-1.08 with
#: two, 0.80-1.04 with four, before the matching weighed frequencies: 0.89-1.05 with two
#: since), and each costs an eigen-solve of the finer mesh.
CONFIGURATIONS = 2
#: Convergence order of the mesh (Hermite cubic beams, frequencies; module docstring).
ORDER = 4
#: Relative frequency gap below which matched modes are taken as one group (rotated
#: together): the refinement may move close modes past each other by its own size.
GROUP_GAP = 0.02
#: Weight of the frequency distance in the matching of modes across meshes (:func:`align`):
#: a 10 % frequency difference counts as one orthogonal map. The maps alone matched the
#: straight two-link arm's modes 3 and 4 with modes 5 and 6 of the finer mesh (maps of
#: these modes nearly vanish at the tip there), where the frequencies agreed to 1e-4.
FREQUENCY_WEIGHT = 10.0
#: The per-mode maps corrected (each with its mode axis, :data:`modal_db.store.MODE_AXIS`).
MAPS = ("omega", "point_maps", "load_maps", "rigid_influence", "velocity_influence",
        "base_influence", "base_rate_influence")
#: The k x k maps corrected (each with its first mode axis, :data:`modal_db.store.PAIR_AXES`):
#: the complete model's inertial coupling and the second-order outputs.
PAIRS = tuple(PAIR_AXES)
#: The file of refined-mesh maps kept beside a database ``FILE``: ``FILE`` + this.
CACHE_SUFFIX = ".mesh.npz"
#: What the kept maps are: raised whenever :func:`solve_maps` or :func:`refined_scenario`
#: changes what they compute, so that maps kept by an earlier version are solved again.
CACHE_VERSION = 1


@dataclass(frozen=True)
class MeshEstimate:
    """The mesh part of a run's estimate.

    Attributes
    ----------
    values : (n,) fractions of each point's peak, over time, the largest over the points
    covers : str
        What it covers: the bodies refined, the configurations, and the bodies left out.
    frequency_change : (c, k) the tracked modes' relative frequency change at each
        configuration, refined over coarse minus 1
    """

    values: np.ndarray
    covers: str
    frequency_change: np.ndarray


def refined_scenario(scen: Scenario, factor: int = 2) -> tuple[Scenario, tuple[str, ...]]:
    """The scenario with every beam's ``elements`` and every lattice's
    ``elements_per_member`` multiplied by ``factor``, and the names of those bodies."""
    bodies, names = [], []
    for b in scen.bodies:
        if isinstance(b, BeamSpec):
            b = replace(b, elements=factor * b.elements)
        elif isinstance(b, LatticeSpec):
            b = replace(b, elements_per_member=factor * b.elements_per_member)
        names += [b.name] if isinstance(b, (BeamSpec, LatticeSpec)) else []
        bodies.append(b)
    return replace(scen, bodies=tuple(bodies)), tuple(names)


def solve_maps(structure, q: np.ndarray, count: int) -> dict:
    """The maps of the ``count`` lowest modes at configuration q (nq,) rad, solver order, as
    a database point stores them (names of :data:`MAPS` and :data:`PAIRS`; the builder's
    projections, :func:`modal_db.build.solve_chain`)."""
    asm = assemble(structure, np.asarray(q, float))
    ms = system_modes(asm, count)
    pd = point_data(structure, asm, ms.omega, ms.shapes, ms.residuals, False)
    out = {name: np.asarray(ms.omega if name == "omega" else getattr(pd, name), float)
           for name in MAPS}
    im = inertial_maps(structure, asm, ms.shapes)
    out.update(gyro=im.gyro, accel_stiffness=im.accel_stiffness,
               rate_stiffness=im.rate_stiffness, load_stiffness=im.load_stiffness,
               second_order=second_order_maps(structure, asm, ms.shapes,
                                              path_elements(structure)))
    return out


def _modes_first(x: np.ndarray, name: str) -> np.ndarray:
    return np.moveaxis(x, MODE_AXIS[name], 0)


#: The maps modes are matched on (:func:`align`): the ones of first order in the motion. The
#: velocity influence vanishes in a plane and on a straight arm, where what is stored is
#: round-off, which scaled to its own size would decide the match.
MATCH = ("point_maps", "rigid_influence", "base_influence", "load_maps")


def _features(maps: dict, scale: dict) -> np.ndarray:
    """(k, d) each mode's maps of :data:`MATCH`, each block over ``scale`` (the coarse
    side's block norm; a block under 1e-8 of the largest one's is left out), for matching
    modes across meshes."""
    top = max(scale[n] for n in MATCH)
    blocks = [_modes_first(maps[n], n).reshape(len(maps["omega"]), -1) / scale[n]
              for n in MATCH if scale[n] > 1e-8 * top]
    return np.concatenate(blocks, axis=1)


def align(coarse: dict, fine: dict) -> dict:
    """``fine``'s maps in ``coarse``'s modes: each coarse mode (k of them) matched to a
    fine mode (m >= k), one to one, by the least total of 1 - |cosine| of their maps
    (:func:`_features`) plus :data:`FREQUENCY_WEIGHT` |ln(omega_f / omega_c)|, then, over
    each group of coarse modes closer than :data:`GROUP_GAP` in frequency, the orthogonal
    rotation of the matched fine modes nearest the coarse ones (Procrustes: it sets the
    signs, and the basis of a degenerate group, whose single shapes are arbitrary). With
    T (k, m) the resulting map of fine modes to coarse ones, a per-mode map X becomes T X,
    a pair map T X T^T and the frequencies diag(T Omega^2 T^T)^(1/2)."""
    from scipy.optimize import linear_sum_assignment

    k, m = len(coarse["omega"]), len(fine["omega"])
    scale = {n: float(np.linalg.norm(coarse[n])) for n in MATCH}
    fc, ff = _features(coarse, scale), _features(fine, scale)
    cos = np.abs(fc @ ff.T) / np.maximum(np.outer(np.linalg.norm(fc, axis=1),
                                                  np.linalg.norm(ff, axis=1)), 1e-300)
    far = np.abs(np.log(np.maximum(fine["omega"], 1e-300)[None, :]
                        / np.maximum(coarse["omega"], 1e-300)[:, None]))
    _, match = linear_sum_assignment(1.0 - cos + FREQUENCY_WEIGHT * far)
    w = coarse["omega"]
    T = np.zeros((k, m))
    start = 0
    for t in range(1, k + 1):
        if t < k and abs(w[t] - w[t - 1]) <= GROUP_GAP * w[t]:
            continue
        g, j = np.arange(start, t), match[start:t]
        u, _, vt = np.linalg.svd(ff[j] @ fc[g].T)
        T[np.ix_(g, j)] = vt.T @ u.T  # min |A ff[j] - fc[g]| over orthogonal A
        start = t
    out = {"omega": np.sqrt(np.einsum("ij,j,ij->i", T, fine["omega"] ** 2, T))}
    for n in MAPS[1:]:
        x = np.tensordot(T, _modes_first(fine[n], n), axes=(1, 0))
        out[n] = np.moveaxis(x, 0, MODE_AXIS[n])
    for n in PAIRS:
        ax = PAIR_AXES[n]
        x = np.moveaxis(fine[n], (ax, ax + 1), (0, 1))
        x = np.einsum("ia,ab...,jb->ij...", T, x, T)
        out[n] = np.moveaxis(x, (0, 1), (ax, ax + 1))
    return out


def configurations(db: Database, q: np.ndarray, elastic: dict) -> np.ndarray:
    """The grid points (flat indices, distinct), at most :data:`CONFIGURATIONS`, nearest the
    slew's start, end, middle and largest response, in that order of preference (q (n, nq)
    rad; ``elastic``: point -> (n, 3) m)."""
    size = np.max([np.linalg.norm(u, axis=1) for u in elastic.values()], axis=0)
    at = [0, len(q) - 1, len(q) // 2, int(np.argmax(size))]
    return np.array(list(dict.fromkeys(int(i) for i in nearest_points(db, q[at]))),
                    dtype=int)[:CONFIGURATIONS]


def cache_key(db: Database, fine_scen: Scenario, count: int) -> str:
    """What the refined mesh's maps of ``count`` modes depend on, as a SHA-256: the
    database's structure and loads hashes and model version, :data:`CACHE_VERSION`, and
    the refined scenario's bodies, points and point masses (these last in case the run's
    scenario is not the database's own: a test running one scenario on another's
    database)."""
    content = (db.structure_hash, db.attrs.get("loads_hash"), db.attrs.get("model_version"),
               CACHE_VERSION, count, fine_scen.base, fine_scen.planar, fine_scen.bodies,
               fine_scen.points, fine_scen.point_masses)
    return hashlib.sha256(repr(content).encode()).hexdigest()


def read_kept(path: Path, key: str) -> dict[bytes, dict]:
    """The maps kept in ``path`` under ``key``: configuration (its float64 bytes) -> maps;
    empty when the file is missing, unreadable (a zip member's CRC fails on a torn file),
    kept under another key, or short of a map or of a configuration's values."""
    try:
        with np.load(path, allow_pickle=False) as f:
            if str(f["key"]) != key:
                return {}
            names = [n for n in f.files if n not in ("key", "q")]
            q, maps = f["q"], {n: f[n] for n in names}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return {}
    if (q.dtype != float or q.ndim != 2 or not set(MAPS + PAIRS) <= set(names)
            or any(len(x) != len(q) for x in maps.values())):
        return {}
    return {q[i].tobytes(): {n: maps[n][i] for n in names} for i in range(len(q))}


def write_kept(path: Path, key: str, kept: dict[bytes, dict]) -> None:
    """Keep the maps ``kept`` (configuration bytes -> maps) in ``path`` under ``key``: written
    whole under a name of this process's, then renamed over ``path``, so a reader finds the
    old file or the new one; two runs writing at once leave the last one's. Nothing is
    said if it cannot be written (a read-only folder, a full disk): the maps are solved
    again next time."""
    q = np.array([np.frombuffer(b, dtype=float) for b in kept])
    names = list(next(iter(kept.values())))
    buf = io.BytesIO()
    np.savez(buf, key=np.array(key), q=q,
             **{n: np.stack([m[n] for m in kept.values()]) for n in names})
    tmp = path.with_name(f"{path.name}.{os.getpid()}.partial")
    try:
        tmp.write_bytes(buf.getvalue())
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)


def fine_maps(db: Database, fine_scen: Scenario, points: np.ndarray, count: int
              ) -> list[dict]:
    """The maps of the refined mesh ``fine_scen`` (:func:`solve_maps`, ``count`` modes, its
    solver's order) at each of the grid ``points`` (flat indices), read from the file kept
    beside the database (:data:`CACHE_SUFFIX`) where an earlier run solved them, else
    solved and kept there. A database without a file (one made in memory) keeps nothing."""
    path = None if db.path is None else Path(db.path).with_name(Path(db.path).name
                                                                + CACHE_SUFFIX)
    key = cache_key(db, fine_scen, count)
    kept = read_kept(path, key) if path is not None else {}
    todo = [p for p in points if db.q[p].tobytes() not in kept]
    if todo:
        st = build_structure(fine_scen)  # only when a point is missing: 4 ms on the unfold
        kept.update({db.q[p].tobytes(): solve_maps(st, db.q[p], count) for p in todo})
        if path is not None:
            write_kept(path, key, kept)
    return [kept[db.q[p].tobytes()] for p in points]


def corrected(db: Database, fine_scen: Scenario, points: np.ndarray
              ) -> tuple[Database, np.ndarray]:
    """The database with the map differences of the refined mesh ``fine_scen``
    (:func:`refined_scenario`), solved at the grid ``points`` (or read, :func:`fine_maps`),
    added at every grid point (the nearest solved one's), and the relative frequency
    changes (c, k)."""
    k = db.modes
    delta, change = [], []
    for p, solved in zip(points, fine_maps(db, fine_scen, points, k + max(2, k // 2))):
        here = {n: db.data[n][p] for n in MAPS + PAIRS}
        fine = align(here, solved)
        delta.append({n: fine[n] - here[n] for n in MAPS + PAIRS})
        change.append(fine["omega"] / here["omega"] - 1.0)
    gq = db.q[:, list(db.joint_index)]
    near = np.argmin([[np.sum((a - gq[p]) ** 2) for p in points] for a in gq], axis=1)
    data = dict(db.data)
    for n in MAPS + PAIRS:
        data[n] = db.data[n] + np.array([delta[c][n] for c in near])
    return replace(db, data=data), np.array(change)


def mesh_estimate(scen: Scenario, db: Database, q: np.ndarray, elastic: dict,
                  integrate) -> MeshEstimate | None:
    """The mesh part of the run's estimate (module docstring), or None when no body has a
    mesh to refine.

    Parameters
    ----------
    scen, db
        The run's scenario and database.
    q : (n, nq) rad
        The slew's configurations.
    elastic
        The run's points' elastic displacement, point -> (n, 3) m.
    integrate
        ``integrate(db)`` runs the same slew on the same samples on another database.
    """
    from .grid_error import relative_difference

    fine_scen, bodies = refined_scenario(scen)
    if not bodies:
        return None
    others = [b.name for b in scen.bodies
              if not isinstance(b, (BeamSpec, LatticeSpec, RigidSpec))]
    points = configurations(db, q, elastic)
    fixed, change = corrected(db, fine_scen, points)
    moved = integrate(fixed).elastic
    values = relative_difference(elastic, moved) / (1.0 - 2.0 ** -ORDER)
    covers = (f"the FE mesh of {', '.join(bodies)}: their element size halved at {len(points)} "
              f"grid points, frequencies and maps, divided by {1 - 2.0 ** -ORDER:g}")
    if others:
        covers += f"; not {', '.join(others)} (meshed elsewhere)"
    return MeshEstimate(values, covers, change)
