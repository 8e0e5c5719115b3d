"""Section forces along a slew, from the database's maps and the run's modal coordinates.

Two recoveries (:mod:`modal_db.section_forces` for the maps and their sources):

* ``"mode-displacement"``: s(t) = sum_k S_k(q) eta_k(t);
* ``"mode-acceleration"`` (default where the database holds the static maps, i.e. a clamped
  base): s(t) = sum_c S_c(q) w_c(t) + sum_k S_k(q) (eta_k(t) - p_k(t) / omega_k(q)^2), the
  static response to the forcing F with its modal part replaced by the modes' own response
  (Craig & Kurdila, Fundamentals of Structural Dynamics, 2nd ed., Ch. 11: u = K^-1 F -
  sum_k phi_k (eta''_k + 2 zeta_k omega_k eta'_k) / omega_k^2, which the modal equations
  make u = sum_k phi_k eta_k + (K^-1 - sum_k phi_k phi_k^T / omega_k^2) F). F is the
  quasistatic forcing f_ext - M a_r, sum_c F_c w_c with w = [the loads' profile values,
  -q'', -q'_i q'_j], and p = Phi^T F its modal forcing, from the same maps the integrator
  uses. It converges faster in the number of modes where loads are applied (a tip load, a
  joint's inertia): the static response holds every mode's static share. With ``[slew]
  model = "complete"`` the coupling terms of that model (gyroscopic, centrifugal, geometric
  stiffness) act through eta alone: their static share beyond the modes kept is not in it.

The maps are interpolated along q(t) as the integrator interpolates its own, with the same
grid points and weights (:func:`modal_db.database.section_weights`); being large (E x 6 x k
per point), each grid point's map is contracted with the modal state of the instants it
serves, sum_p w_p(t) S_p x(t), one matrix product per grid point, rather than blended
first.

This module computes; the results layout is :mod:`maneuver.results`' and the stresses are
:mod:`maneuver.stresses`'.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from modal_db.database import Database, nearest_points, section_weights
from modal_db.errors import DatabaseError
from modal_db.section_forces import COMPONENTS, both_ends, element_lengths
from modal_db.specs import NastranSpec

RECOVERIES = ("mode-acceleration", "mode-displacement")
#: Entries of a piece's work arrays (instants x E x 6 x 16 corners at most): the instants
#: are taken in pieces of this size over E x 6 x 16 (about 32 MB of float64).
BUDGET = 4_000_000


def element_slices(structure) -> dict[str, slice]:
    """body -> its elements' slice in the model's element order (bodies in scenario order,
    each mesh's elements in order), for bodies with elements; without building the
    assembly model (a run on an existing database does not need it)."""
    out, start = {}, 0
    for name, mesh in structure.meshes.items():
        e = len(mesh.elements)
        if e:
            out[name] = slice(start, start + e)
        start += e
    return out


def available(db: Database) -> tuple[str, ...]:
    """The recoveries the database allows: none without section forces, mode displacement
    alone without static maps (a free base)."""
    if "section_forces" not in db.data:
        return ()
    if db.data["static_section_forces"].shape[-1] == 0:
        return ("mode-displacement",)
    return RECOVERIES


def forcing_weights(load_values: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """w (nt, L + nq + nq^2): the scalars of the static maps' columns
    (:func:`modal_db.section_forces.forcing_columns`): the loads' values, -q'', -q'_i q'_j."""
    nt = len(load_values)
    vv = (v[:, :, None] * v[:, None, :]).reshape(nt, -1)
    return np.concatenate([load_values, -a, -vv], axis=1)


def section_histories(db: Database, structure, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                      load_values: np.ndarray, eta: np.ndarray,
                      recovery: str = "mode-acceleration", orthonormal: bool = False,
                      cubic: bool = False, project: bool = False) -> dict[str, np.ndarray]:
    """Every element's section forces along a run, body -> (nt, e, 2, 6), N and N m (N, V_y,
    V_z, T, M_y, M_z at end 1 and end 2, element axes).

    Parameters
    ----------
    q, v, a : (nt, nq) rad, rad/s, rad/s^2 of the slew
    load_values : (nt, L) the database's loads' profile values (``db.load_names`` order)
    eta : (nt, k) the run's modal coordinates
    recovery : one of :data:`RECOVERIES`, among :func:`available`
    orthonormal, cubic, project : the run's ``[slew] basis``, ``interpolation`` and
        ``transfer`` choices, so that the maps are those of the integrator's basis
    """
    if recovery not in available(db):
        raise ValueError(f"recovery {recovery!r} needs a database with "
                         f"{'static ' if available(db) else ''}section forces")
    nt = len(q)
    S_all, C_all = db.data["section_forces"], db.data["static_section_forces"]
    E = S_all.shape[1]
    out = np.zeros((nt, E * 6))  # end 1; end 2 by the elements' equilibrium
    step = max(1, BUDGET // max(1, E * 6 * 16))
    refs = nearest_points(db, q) if project else None
    ma = recovery == "mode-acceleration"
    w = forcing_weights(load_values, v, a) if ma else None
    for i0 in range(0, nt, step):
        sl = slice(i0, min(nt, i0 + step))
        maps = section_weights(db, q[sl], orthonormal, cubic,
                               None if refs is None else refs[sl])
        x = eta[sl]
        if ma:
            n = sl.stop - sl.start
            G = np.concatenate([np.swapaxes(maps["load_maps"], 1, 2), maps["rigid_influence"],
                                maps["velocity_influence"].reshape(n, db.modes, -1)], axis=2)
            p = np.einsum("tkc,tc->tk", G, w[sl])  # Phi^T F, the integrator's forcing
            x = x - p / maps["omega"] ** 2
        if maps["gram"] is not None:  # the blended map is (sum_c w_c S_c) times G
            x = np.einsum("tkl,tl->tk", maps["gram"], x)
        out[sl] = _per_point(S_all, maps["corners"], maps["weights"], x)
        if ma:
            out[sl] += _per_point(C_all, maps["corners"], maps["weights"], w[sl])
    full = both_ends(out.reshape(nt, E, 6), element_lengths(structure))
    return {b: full[:, s] for b, s in element_slices(structure).items()}


def _per_point(maps: np.ndarray, corners: np.ndarray, weights: np.ndarray, x: np.ndarray
               ) -> np.ndarray:
    """sum_c weights[t, c] maps[corners[t, c]] @ x[t] for every instant t, (n, E * 6):
    maps (P, E, 6, c'), corners and weights (n, c), x (n, c'); grouped by grid point, one
    matrix product each."""
    n = x.shape[0]
    out = np.zeros((n, maps.shape[1] * maps.shape[2]))
    if maps.shape[-1] == 0:
        return out
    t, c = np.nonzero(weights)
    pts = corners[t, c]
    # A point twice among one instant's corners (not seen: a cell's corners are distinct)
    # would need an unbuffered sum.
    used = np.where(weights != 0, corners, -1 - np.arange(corners.shape[1]))
    twice = bool(np.any(np.diff(np.sort(used, axis=1), axis=1) == 0))
    order = np.argsort(pts, kind="stable")
    t, c, pts = t[order], c[order], pts[order]
    cuts = np.flatnonzero(np.diff(pts)) + 1
    for rows, cols in zip(np.split(t, cuts), np.split(c, cuts)):
        S = maps[corners[rows[0], cols[0]]].reshape(-1, maps.shape[-1])
        y = weights[rows, cols][:, None] * (x[rows] @ S.T)
        if twice:
            np.add.at(out, rows, y)
        else:
            out[rows] += y
    return out


def peak_bending(forces: np.ndarray, t: np.ndarray) -> tuple[float, int, int, float]:
    """The largest resultant bending moment sqrt(M_y^2 + M_z^2) over a body's elements'
    ends and time: (N m, element from 0, end 0 or 1, time s)."""
    m = np.hypot(forces[..., 4], forces[..., 5])
    i, e, end = np.unravel_index(int(np.argmax(m)), m.shape)
    return float(m[i, e, end]), int(e), int(end), float(t[i])


@dataclass(frozen=True)
class BodySections:
    """A body's section forces along a run and what follows from them.

    forces : (nt, e, 2, 6) N, N m: N, V_y, V_z, T, M_y, M_z at both ends of each element
    stations : (e, 2) m, each end's distance from the body frame's origin (along a beam:
        its station)
    recovery : how the forces were recovered (:data:`RECOVERIES`)
    stress : (nt, e, 2, 3) Pa, normal, torsional shear and von Mises
        (:func:`maneuver.stresses.stresses`), or None without ``[stresses.<body>]``
    allowable : Pa, or None
    nastran : a deck's body (``type = "nastran"``), whose forces the results also give in
        Nastran's element force convention
        (:func:`modal_db.section_forces.nastran_element_forces`)
    """

    forces: np.ndarray
    stations: np.ndarray
    recovery: str
    stress: np.ndarray | None = None
    allowable: float | None = None
    nastran: bool = False


def check_sections(db: Database, spec) -> str | None:
    """The recovery a run will use with this database and ``[stresses]`` spec
    (:class:`maneuver.stresses.StressSpec`): the spec's, or the best available; None when
    the database holds no section forces and none are asked for.

    Raises
    ------
    DatabaseError
        ``[stresses]`` asks for section forces or a recovery the database cannot give.
    """
    have = available(db)
    asked = bool(spec.bodies) or spec.recovery is not None
    if not have:
        if asked:
            raise DatabaseError(db.path, "section forces for [stresses] ([database] "
                                "section_forces = true; rebuild the database)",
                                "a database without them")
        return None
    if spec.recovery is not None and spec.recovery not in have:
        raise DatabaseError(db.path, f"static section forces for [stresses] recovery = "
                            f"{spec.recovery!r} (a clamped base)",
                            "a free base's database, which has mode displacement only")
    return spec.recovery or have[0]


def body_sections(db: Database, structure, t: np.ndarray, q, v, a, loads, eta,
                  slew, recovery: str) -> dict[str, BodySections]:
    """Every body's :class:`BodySections` of a system-modes run, without stresses
    (:func:`maneuver.stresses.with_stresses`): the forces of :func:`section_histories` with
    the slew's interpolation (``loads``: the run's (load spec, profile) pairs)."""
    names = db.load_names
    values = np.zeros((len(t), len(names)))
    for ld, prof in loads:
        values[:, names.index(ld.name)] = prof.value(t)
    forces = section_histories(db, structure, q, v, a, values, eta, recovery,
                               slew.basis == "orthonormal", slew.interpolation == "cubic",
                               slew.transfer == "project")
    return bodies_of(structure, forces, recovery)


def bodies_of(structure, forces: dict[str, np.ndarray] | np.ndarray, recovery: str
              ) -> dict[str, BodySections]:
    """:class:`BodySections` of every body with elements, from its forces (body -> (nt,
    e, 2, 6), or all elements' (nt, E, 2, 6) in the model's order); ``recovery`` says how
    they were found (one of :data:`RECOVERIES`, or a full-order method's name)."""
    if not isinstance(forces, dict):
        forces = {b: forces[:, s] for b, s in element_slices(structure).items()}
    out = {}
    for body, f in forces.items():
        mesh = structure.meshes[body]
        out[body] = BodySections(f, np.linalg.norm(mesh.nodes[mesh.elements], axis=2),
                                 recovery, nastran=isinstance(structure.scenario.body(body),
                                                              NastranSpec))
    return out


def summary_lines(t: np.ndarray, sections: dict[str, BodySections]) -> list[str]:
    """The run summary's lines: each body's peak |bending moment|, and its peak von Mises
    stress and margin of safety where it has stresses, with where and when."""
    out = []
    for body, s in sections.items():
        m, e, end, when = peak_bending(s.forces, t)
        out.append(f"  {body}: peak bending moment {m:.4g} N m at element {e + 1} end "
                   f"{end + 1} ({s.stations[e, end]:.4g} m) at t = {when:.4g} s "
                   f"({s.recovery})")
        if s.stress is not None:
            vm = s.stress[..., 2]
            i, e, end = np.unravel_index(int(np.argmax(vm)), vm.shape)
            line = (f"  {body}: peak von Mises stress {vm[i, e, end]:.4g} Pa at element "
                    f"{e + 1} end {end + 1} ({s.stations[e, end]:.4g} m) at t = {t[i]:.4g} s")
            if s.allowable is not None:
                line += (f"; allowable {s.allowable:.4g} Pa, margin of safety "
                         f"{margin(s.allowable, float(vm[i, e, end])):.3g}")
            out.append(line)
    return out


def margin(allowable: float, peak: float) -> float:
    """Margin of safety, allowable / peak - 1 (inf for a peak of 0)."""
    return allowable / peak - 1.0 if peak > 0 else float("inf")


def envelope(s: BodySections, t: np.ndarray) -> dict[str, np.ndarray]:
    """The loads report's envelope of a body over a run, per element end (e, 2): the
    largest |N|, |V_y|, |V_z|, |T|, |M_y|, |M_z| (``max_<c>``), the largest resultant bending
    moment sqrt(M_y^2 + M_z^2) (``bending``) and its time (``bending_t``, s), and with
    stresses the largest von Mises stress (``von_mises``, Pa) and its time."""
    out = {f"max_{c}": np.abs(s.forces[..., i]).max(axis=0) for i, c in enumerate(COMPONENTS)}
    m = np.hypot(s.forces[..., 4], s.forces[..., 5])
    out["bending"] = m.max(axis=0)
    out["bending_t"] = t[m.argmax(axis=0)]
    if s.stress is not None:
        vm = s.stress[..., 2]
        out["von_mises"] = vm.max(axis=0)
        out["von_mises_t"] = t[vm.argmax(axis=0)]
    return out
