"""Scenario files: TOML in, validated frozen dataclasses out.

This module turns a scenario file into plain data (:class:`Scenario`) and checks everything
that can be checked without building the finite-element model: types, signs, names, the tree's
topology, the planar restriction. It converts degrees to radians; everything downstream works
in SI units and radians. The field-by-field description is ``docs/scenario-format.md``.

``[loads]`` (where each load acts) and ``[database]`` (the grid) are the database's and are
validated here too. The slew's sections (``slew``, ``control``, ``sweep``, ``study``,
``stresses``) are the maneuver package's: :func:`maneuver.scenario.parse_scenario` validates
them from the same tables (:func:`read_tables`), once, when the file is read; here they are
only known names.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

import numpy as np

from .beams import BENDING_THEORIES, Section
from .errors import ScenarioError
from .fields import MAX_DECK_CARDS, MAX_ELEMENTS, MAX_FILE_MB, MAX_MODES, Reader, check_name
from .frames import BASE, joint_world_frames
from .grid import parse_database
from .load_tables import read_loads
from .specs import (
    BeamSpec,
    ComponentSpec,
    JointSpec,
    LatticeSpec,
    MatricesSpec,
    NastranSpec,
    PointMassSpec,
    PointSpec,
    ReferenceSet,
    RigidSpec,
    Scenario,
)

BASE_TYPES = ("clamped", "free")
JOINT_TYPES = ("revolute", "fixed")
BODY_TYPES = ("beam", "rigid", "lattice", "nastran", "matrices")
INTERFACES = ("clamped", "clamped-outboard-inertia", "clamped-outboard-rigid", "free",
              "craig-bampton")

#: Sections this module validates; everything else at the top level must be a known later one.
_OWN_SECTIONS = ("scenario", "base", "tree", "bodies", "joints", "points", "point_masses",
                 "components", "reference", "analysis", "files")
_LATER_SECTIONS = ("loads", "slew", "database", "outputs", "study", "viewer", "damping", "sweep",
                   "stresses", "control")


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (the structure, its loads and its grid).

    Parameters
    ----------
    path
        The scenario's TOML file; files it names (decks, matrices, URDFs) are found beside it.

    Raises
    ------
    ScenarioError
        With the file, the field path and what was expected, for any malformed input.
    """
    return parse_scenario(read_toml(path), Path(path))


def read_toml(path: str | Path) -> Mapping:
    """The tables of a scenario file, as ``tomllib`` reads them (one read per file).

    Parameters
    ----------
    path
        The scenario's TOML file.

    Raises
    ------
    ScenarioError
        A missing file, a file that is not UTF-8 text or not valid TOML.
    """
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(path, "(file)", "an existing scenario file")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(path, "(syntax)", f"valid TOML ({exc})") from None
    except UnicodeDecodeError:
        raise ScenarioError(path, "(file)", "a UTF-8 text file") from None
    except ValueError as exc:  # Python refuses integers of more than 4,300 digits
        what = ("integers of at most 4,300 digits" if "digits" in str(exc)
                else str(exc)[:80])
        raise ScenarioError(path, "(syntax)", f"valid TOML ({what})") from None
    except RecursionError:  # tomllib parses nested arrays and inline tables recursively
        raise ScenarioError(path, "(syntax)", "TOML nested at most a few hundred levels "
                            "deep (arrays or inline tables)", "deeper") from None
    return data


def parse_scenario(data: Mapping, path: Path) -> Scenario:
    """Validate the tables of a scenario already read, or built in code for a parameter study.

    Parameters
    ----------
    data
        The scenario's tables, as ``tomllib`` reads a file (dicts, lists, numbers, strings).
    path
        The file it stands for: named in every error, and the folder that the files it names
        are found in, and must stay in unless ``[files] allow_outside = true`` (it need not
        exist when it names none).
    """
    return read_tables(data, path)[0]


def read_tables(data: Mapping, path: Path) -> tuple[Scenario, Mapping]:
    """:func:`parse_scenario`, and the tables the slew's sections are read from (a URDF
    link renamed in the model is found by its URDF name there too).

    Parameters
    ----------
    data
        The scenario's tables, as ``tomllib`` reads a file.
    path
        The file it stands for (:func:`parse_scenario`).
    """
    rd = Reader(path)
    rd.known(data, "", _OWN_SECTIONS + _LATER_SECTIONS)
    rd.allow_outside = _allow_outside(rd, data)
    rd.max_mb, rd.max_cards = _file_limits(rd, data)
    meta = rd.table(data, "scenario", "")
    rd.known(meta, "scenario", ("name", "description"))
    name = rd.string(meta, "name", "scenario", default=path.stem)
    description = rd.string(meta, "description", "scenario", default="")

    base_t = rd.table(data, "base", "")
    rd.known(base_t, "base", ("type", "planar"))
    base = rd.string(base_t, "type", "base", default="clamped", choices=BASE_TYPES)
    planar = rd.boolean(base_t, "planar", "base", default=False)

    analysis = rd.table(data, "analysis", "")
    rd.known(analysis, "analysis", ("modes",))
    mode_count = rd.integer(analysis, "modes", "analysis", default=6, minimum=1,
                            maximum=MAX_MODES)

    tree = rd.table(data, "tree", "")
    rd.known(tree, "tree", ("urdf",))
    urdf, notes = None, ()
    bodies_t = rd.table(data, "bodies", "", required="urdf" not in tree)
    joints_t = rd.table(data, "joints", "")
    if "urdf" in tree:
        from .urdf import tree_from_urdf, urdf_path  # only URDF scenarios need the parser

        urdf = urdf_path(rd.string(tree, "urdf", "tree"), path.parent, rd)

        urdf_tree = tree_from_urdf(urdf, bodies_t, joints_t, rd, read_beam)
        bodies, joints, notes = urdf_tree.bodies, urdf_tree.joints, urdf_tree.notes_for(data)
        data = urdf_tree.references(data)  # a renamed link by its URDF name too
    else:
        bodies = tuple(_body(rd, n, t, path.parent)
                       for n, t in _named_tables(rd, bodies_t, "bodies"))
        joints = tuple(_joint(rd, n, t) for n, t in _named_tables(rd, joints_t, "joints"))
    if not bodies:
        raise rd.fail("bodies", "at least one body")
    body_names = [b.name for b in bodies]
    joints = tuple(_grid_attachment(rd, j, bodies) for j in joints)

    points = tuple(_point(rd, n, t, bodies)
                   for n, t in _named_tables(rd, rd.table(data, "points", ""), "points"))
    point_masses = tuple(
        _point_mass(rd, n, t, body_names, points)
        for n, t in _named_tables(rd, rd.table(data, "point_masses", ""), "point_masses"))
    joints = tuple(_resolve_attachment(rd, j, points) for j in joints)
    order = _check_tree(rd, bodies, joints, base)

    components = _components(rd, data, body_names, mode_count)
    ref = rd.table(data, "reference", "")
    rd.known(ref, "reference", ("system", "components"))
    ref_system = _reference(rd, rd.table(ref, "system", "reference"), "reference.system") \
        if "system" in ref else None
    ref_comp = {}
    for n, t in _named_tables(rd, rd.table(ref, "components", "reference"),
                              "reference.components"):
        if n not in body_names:
            raise rd.fail(f"reference.components.{n}", "the name of a body: "
                          + ", ".join(body_names), n)
        ref_comp[n] = _reference(rd, t, f"reference.components.{n}")

    scen = Scenario(
        path=path, name=name, description=description, base=base, planar=planar,
        bodies=tuple(bodies), joints=tuple(joints[i] for i in order), points=points,
        point_masses=point_masses, components=tuple(components), reference_system=ref_system,
        reference_components=ref_comp, mode_count=mode_count, urdf=urdf, notes=notes,
        loads=read_loads(rd, data.get("loads"), {p.name for p in points}))
    if planar:
        _check_planar(rd, scen)
    scen = replace(scen, database=parse_database(rd, data.get("database"), scen))
    return scen, data


def _components(rd: Reader, data: Mapping, body_names: list[str], mode_count: int) -> list:
    """``[components.<body>]``: each body's component-mode interface and count."""
    components = []
    for n, t in _named_tables(rd, rd.table(data, "components", ""), "components"):
        p = f"components.{n}"
        if n not in body_names:
            raise rd.fail(p, "the name of a body: " + ", ".join(body_names), n)
        rd.known(t, p, ("interface", "count"))
        components.append(ComponentSpec(
            n, rd.string(t, "interface", p, default="clamped", choices=INTERFACES),
            rd.integer(t, "count", p, default=mode_count, minimum=1, maximum=MAX_MODES)))
    return components


def _allow_outside(rd: Reader, data: Mapping) -> bool:
    """``[files] allow_outside``: whether the files the scenario names may lie outside its
    folder (off unless the user says so, as a scenario may come from someone else)."""
    files = rd.table(data, "files", "")
    rd.known(files, "files", ("allow_outside", "max_mb", "max_cards"))
    return rd.boolean(files, "allow_outside", "files", default=False)


def _file_limits(rd: Reader, data: Mapping) -> tuple[float, int]:
    """``[files] max_mb`` and ``max_cards``: the size limits of the files bodies read
    (:data:`modal_db.fields.MAX_FILE_MB`, :data:`modal_db.fields.MAX_DECK_CARDS`), for a
    scenario whose models are larger than they allow."""
    files = rd.table(data, "files", "")
    return (rd.number(files, "max_mb", "files", default=MAX_FILE_MB, positive=True,
                      unit="MB"),
            rd.integer(files, "max_cards", "files", default=MAX_DECK_CARDS, minimum=1))


def scenario_notes(scen: Scenario) -> tuple[str, ...]:
    """What the scenario's files held and the model ignores (a deck's SPCs, loads and
    parameters; an exported-matrices body's second-order kinematics; a URDF's
    non-kinematic elements, locked joints, renamed links and doubtful inertias or beam
    directions), one line each, for the commands to report."""
    out = list(scen.notes)
    out += [note for b in scen.bodies if isinstance(b, (NastranSpec, MatricesSpec))
            for note in b.notes]
    out += [f"bodies.{b.name}: exported matrices hold no elements, so the outputs' "
            "second-order kinematics (foreshortening) leave this body out"
            for b in scen.bodies if isinstance(b, MatricesSpec)]
    return tuple(out)


#: Names the program gives its own files beside the points' CSV files (maneuver --csv).
RESERVED_POINT_NAMES = ("monitor",)


def _named_tables(rd: Reader, tbl: Mapping, path: str):
    for name, sub in tbl.items():
        check_name(rd, path, name)
        if path == "points" and name in RESERVED_POINT_NAMES:
            raise rd.fail(path, "a point name other than 'monitor' (the monitor's CSV file "
                          "has that name)", name)
        if not isinstance(sub, Mapping):
            raise rd.fail(f"{path}.{name}", "a table", sub)
        if name == BASE:
            raise rd.fail(f"{path}.{name}", f"a name other than {BASE!r} (reserved)", name)
        yield name, sub


def read_section(rd: Reader, t: Mapping, p: str) -> Section:
    """Material and section fields of a beam-like body (shared by beams, lattices, URDF)."""
    E = rd.number(t, "youngs_modulus", p, positive=True, unit="Pa")
    if "shear_modulus" in t and "poisson_ratio" in t:
        raise rd.fail(f"{p}.poisson_ratio", "either shear_modulus or poisson_ratio, not both")
    if "shear_modulus" in t:
        G = rd.number(t, "shear_modulus", p, positive=True, unit="Pa")
    else:
        nu = rd.number(t, "poisson_ratio", p, default=0.3)
        if not -1.0 < nu < 0.5:
            raise rd.fail(f"{p}.poisson_ratio", "a number in (-1, 0.5)", nu)
        G = E / (2.0 * (1.0 + nu))
    iy = rd.number(t, "iy", p, positive=True, unit="m^4")
    iz = rd.number(t, "iz", p, positive=True, unit="m^4")
    return Section(
        E=E, G=G,
        A=rd.number(t, "area", p, positive=True, unit="m^2"),
        Iy=iy, Iz=iz,
        J=rd.number(t, "torsion_constant", p, default=iy + iz, positive=True, unit="m^4"),
        rho=rd.number(t, "density", p, positive=True, unit="kg/m^3"),
        theory=rd.string(t, "theory", p, default="euler-bernoulli", choices=BENDING_THEORIES),
        shear_factor=rd.number(t, "shear_factor", p, default=5.0 / 6.0, positive=True),
    )


SECTION_FIELDS = ("youngs_modulus", "shear_modulus", "poisson_ratio", "area", "iy", "iz",
                  "torsion_constant", "density", "theory", "shear_factor")


def read_beam(rd: Reader, name: str, t: Mapping, p: str, extra: tuple[str, ...] = ()) -> BeamSpec:
    rd.known(t, p, ("type", "length", "elements", "direction", "section_y") + SECTION_FIELDS
             + extra)
    direction = _unit(rd, t, "direction", p, (1.0, 0.0, 0.0))
    sy = _unit(rd, t, "section_y", p, None)
    if sy is None:
        sy = _default_section_y(direction)
    else:
        d = np.array(direction)
        s = np.array(sy) - np.dot(sy, d) * d
        if np.linalg.norm(s) < 1e-6:
            raise rd.fail(f"{p}.section_y", "a vector not parallel to the beam direction", list(sy))
        sy = tuple(s / np.linalg.norm(s))
    return BeamSpec(
        name=name,
        length=rd.number(t, "length", p, positive=True, unit="m"),
        section=read_section(rd, t, p),
        elements=rd.integer(t, "elements", p, default=10, minimum=1, maximum=MAX_ELEMENTS),
        direction=direction, section_y=sy)


def _default_section_y(direction: tuple[float, float, float]) -> tuple[float, float, float]:
    # The section's y axis: body z cross the axis (so a beam along x gets y = +y, and bending
    # about z is in the x-y plane); for an axis along z, use body y.
    d = np.array(direction)
    y = np.cross([0.0, 0.0, 1.0], d)
    if np.linalg.norm(y) < 1e-9:
        y = np.array([0.0, 1.0, 0.0])
    return tuple(y / np.linalg.norm(y))


def _unit(rd: Reader, t: Mapping, key: str, p: str, default):
    if key not in t:
        return default
    v = np.array(rd.vector(t, key, p, nonzero=True))
    return tuple(v / np.linalg.norm(v))


def read_inertia(rd: Reader, t: Mapping, key: str, p: str) -> tuple:
    """A 3x3 symmetric positive semi-definite inertia: 3 (principal), 6 (xx yy zz xy xz yz) or
    a 3x3 list."""
    v = t.get(key, [0.0, 0.0, 0.0])
    field_ = f"{p}.{key}"
    what = ("3 principal moments, 6 components [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] or a 3x3 matrix "
            "(kg m^2), symmetric and positive semi-definite")
    try:
        a = np.array(v, dtype=float)
    except (TypeError, ValueError):
        raise rd.fail(field_, what, v) from None
    if a.shape == (3,):
        m = np.diag(a)
    elif a.shape == (6,):
        m = np.array([[a[0], a[3], a[4]], [a[3], a[1], a[5]], [a[4], a[5], a[2]]])
    elif a.shape == (3, 3):
        m = a
    else:
        raise rd.fail(field_, what, v)
    if (not np.all(np.isfinite(m)) or not np.allclose(m, m.T)
            or np.linalg.eigvalsh(m).min() < -1e-9 * max(1.0, abs(m).max())):
        raise rd.fail(field_, what, v)
    return tuple(tuple(r) for r in m)


def _body(rd: Reader, name: str, t: Mapping, folder: Path):
    p = f"bodies.{name}"
    kind = rd.string(t, "type", p, choices=BODY_TYPES)
    if kind == "beam":
        return read_beam(rd, name, t, p)
    if kind == "nastran":
        from .nastran import read_deck_body  # pyNastran only for scenarios with decks
        return read_deck_body(rd, name, t, p, folder)
    if kind == "matrices":
        from .matrices import read_matrices_body
        return read_matrices_body(rd, name, t, p, folder)
    if kind == "rigid":
        rd.known(t, p, ("type", "mass", "center_of_mass", "inertia", "shape"))
        shape = rd.table(t, "shape", p)
        _check_shape(rd, shape, f"{p}.shape")
        return RigidSpec(name, rd.number(t, "mass", p, positive=True, unit="kg"),
                         rd.vector(t, "center_of_mass", p, default=(0.0, 0.0, 0.0), unit="m"),
                         read_inertia(rd, t, "inertia", p), dict(shape))
    rd.known(t, p, ("type", "bays", "bay_length", "width", "elements_per_member")
             + SECTION_FIELDS)
    bays = rd.integer(t, "bays", p, minimum=1, maximum=MAX_ELEMENTS)
    per_member = rd.integer(t, "elements_per_member", p, default=1, minimum=1,
                            maximum=MAX_ELEMENTS)
    if bays * per_member > MAX_ELEMENTS:
        raise rd.fail(f"{p}.elements_per_member", f"bays x elements_per_member <= "
                      f"{MAX_ELEMENTS:,}", bays * per_member)
    return LatticeSpec(name, bays, rd.number(t, "bay_length", p, positive=True, unit="m"),
                       rd.number(t, "width", p, positive=True, unit="m"),
                       read_section(rd, t, p), per_member)


def _check_shape(rd: Reader, shape: Mapping, p: str) -> None:
    if not shape:
        return
    kind = rd.string(shape, "type", p, choices=("box", "sphere", "cylinder"))
    if kind == "box":
        rd.known(shape, p, ("type", "size", "center"))
        if any(v <= 0 for v in rd.vector(shape, "size", p, unit="m")):
            raise rd.fail(f"{p}.size", "three positive edge lengths (m)", shape["size"])
    elif kind == "sphere":
        rd.known(shape, p, ("type", "radius", "center"))
        rd.number(shape, "radius", p, positive=True, unit="m")
    else:
        rd.known(shape, p, ("type", "radius", "length", "center"))
        rd.number(shape, "radius", p, positive=True, unit="m")
        rd.number(shape, "length", p, positive=True, unit="m")
    rd.vector(shape, "center", p, default=(0.0, 0.0, 0.0))


class GridRef(int):
    """A joint's ``grid`` until it is resolved to the parent's grid position."""


def _joint(rd: Reader, name: str, t: Mapping) -> JointSpec:
    p = f"joints.{name}"
    rd.known(t, p, ("type", "parent", "child", "at", "grid", "rpy_deg", "axis", "angle_deg",
                    "stiffness", "limits_deg"))
    kind = rd.string(t, "type", p, choices=JOINT_TYPES)
    at = t.get("at", [0.0, 0.0, 0.0])
    if "grid" in t:
        if "at" in t:
            raise rd.fail(f"{p}.grid", "either 'at' or 'grid', not both", t["grid"])
        at = GridRef(rd.integer(t, "grid", p, minimum=1))
    elif not isinstance(at, str):
        at = rd.vector(t, "at", p, default=(0.0, 0.0, 0.0), unit="m")
    rpy = tuple(math.radians(v) for v in rd.vector(t, "rpy_deg", p, default=(0.0, 0.0, 0.0)))
    axis = _unit(rd, t, "axis", p, (0.0, 0.0, 1.0))
    angle = math.radians(rd.number(t, "angle_deg", p, default=0.0, unit="deg"))
    stiffness = rd.number(t, "stiffness", p, positive=True, unit="N m/rad") \
        if "stiffness" in t else None
    limits = rd.vector(t, "limits_deg", p, n=2, default=(-180.0, 180.0), unit="deg")
    if limits[0] >= limits[1]:
        raise rd.fail(f"{p}.limits_deg", "[lower, upper] with lower < upper", list(limits))
    if kind == "fixed":
        if "stiffness" in t or "angle_deg" in t:
            raise rd.fail(f"{p}.type", "'revolute' for a joint with an angle or a stiffness", kind)
    elif not limits[0] <= math.degrees(angle) <= limits[1]:
        raise rd.fail(f"{p}.angle_deg", f"an angle within limits_deg {list(limits)}",
                      math.degrees(angle))
    return JointSpec(name=name, type=kind,
                     parent=rd.string(t, "parent", p), child=rd.string(t, "child", p),
                     at=at, rpy=rpy, axis=axis, angle=angle if kind == "revolute" else 0.0,
                     stiffness=stiffness,
                     limits=(math.radians(limits[0]), math.radians(limits[1])))


def _grid_position(rd: Reader, spec, grid: int, field: str) -> tuple[float, float, float]:
    """The position (m, body frame) of a grid of a Nastran or matrices body."""
    if not isinstance(spec, (NastranSpec, MatricesSpec)):
        raise rd.fail(field, "'at' (a grid only on a nastran or matrices body, and "
                      f"{spec.name!r} is neither)", grid)
    x = spec.grid_position(grid)
    if x is None:
        where = spec.file.name if isinstance(spec, NastranSpec) else "its nodes table"
        raise rd.fail(field, f"a grid of {spec.name!r} ({where})", grid)
    return tuple(x)


def _grid_attachment(rd: Reader, j: JointSpec, bodies) -> JointSpec:
    if not isinstance(j.at, GridRef):
        return j
    field = f"joints.{j.name}.grid"
    spec = next((b for b in bodies if b.name == j.parent), None)
    if spec is None:
        raise rd.fail(field, "a grid of the parent body; the parent must be a nastran or "
                      "matrices body", int(j.at))
    return JointSpec(**{**j.__dict__, "at": _grid_position(rd, spec, int(j.at), field)})


def _point(rd: Reader, name: str, t: Mapping, bodies) -> PointSpec:
    p = f"points.{name}"
    rd.known(t, p, ("body", "at", "grid"))
    body = rd.string(t, "body", p)
    names = [b.name for b in bodies]
    if body not in names:
        raise rd.fail(f"{p}.body", "the name of a body: " + ", ".join(names), body)
    if "grid" in t:
        if "at" in t:
            raise rd.fail(f"{p}.grid", "either 'at' or 'grid', not both", t["grid"])
        at = _grid_position(rd, bodies[names.index(body)],
                            rd.integer(t, "grid", p, minimum=1), f"{p}.grid")
        return PointSpec(name, body, at)
    return PointSpec(name, body, rd.vector(t, "at", p, unit="m"))


def _point_mass(rd: Reader, name: str, t: Mapping, bodies: list[str],
                points: tuple[PointSpec, ...]) -> PointMassSpec:
    p = f"point_masses.{name}"
    rd.known(t, p, ("body", "at", "point", "mass", "inertia"))
    if "point" in t:
        for k in ("body", "at"):
            if k in t:
                raise rd.fail(f"{p}.{k}", "either 'point' or 'body' and 'at', not both", t[k])
        pname = rd.string(t, "point", p)
        match = [pt for pt in points if pt.name == pname]
        if not match:
            raise rd.fail(f"{p}.point", "the name of a point in [points]", pname)
        body, at = match[0].body, match[0].at
    else:
        body = rd.string(t, "body", p)
        if body not in bodies:
            raise rd.fail(f"{p}.body", "the name of a body: " + ", ".join(bodies), body)
        at = rd.vector(t, "at", p, default=(0.0, 0.0, 0.0), unit="m")
    return PointMassSpec(name, body, at, rd.number(t, "mass", p, positive=True, unit="kg"),
                         read_inertia(rd, t, "inertia", p))


def _resolve_attachment(rd: Reader, j: JointSpec, points: tuple[PointSpec, ...]) -> JointSpec:
    if not isinstance(j.at, str):
        return j
    match = [pt for pt in points if pt.name == j.at]
    if not match or match[0].body != j.parent:
        raise rd.fail(f"joints.{j.name}.at", f"[x, y, z] or the name of a point on {j.parent!r}",
                      j.at)
    return JointSpec(**{**j.__dict__, "at": match[0].at})


def _check_tree(rd: Reader, bodies, joints: tuple[JointSpec, ...], base: str) -> list[int]:
    """Check that joints make a tree rooted at the base; return the joints' topological order."""
    names = {b.name for b in bodies}
    seen_names = set()
    child_of: dict[str, int] = {}
    for i, j in enumerate(joints):
        p = f"joints.{j.name}"
        if j.name in names:
            raise rd.fail(p, "a joint name distinct from every body name", j.name)
        seen_names.add(j.name)
        if j.parent != BASE and j.parent not in names:
            raise rd.fail(f"{p}.parent", f"{BASE!r} or the name of a body: "
                          + ", ".join(sorted(names)), j.parent)
        if j.child not in names:
            raise rd.fail(f"{p}.child", "the name of a body: " + ", ".join(sorted(names)), j.child)
        if j.child in child_of:
            raise rd.fail(f"{p}.child", f"a body with one parent joint ({j.child!r} is already "
                          f"the child of {joints[child_of[j.child]].name!r})", j.child)
        if j.parent == j.child:
            raise rd.fail(f"{p}.parent", "a body other than the child", j.parent)
        child_of[j.child] = i
    for b in bodies:
        if b.name not in child_of:
            raise rd.fail(f"bodies.{b.name}", f"a body that is the child of a joint (from "
                          f"{BASE!r} or another body)")
    order: list[int] = []
    placed = {BASE}
    remaining = list(range(len(joints)))
    while remaining:
        ready = [i for i in remaining if joints[i].parent in placed]
        if not ready:
            j = joints[remaining[0]]
            raise rd.fail(f"joints.{j.name}.parent", "a tree rooted at 'base' (these joints "
                          "form a cycle: " + ", ".join(joints[i].name for i in remaining) + ")",
                          j.parent)
        for i in ready:
            order.append(i)
            placed.add(joints[i].child)
            remaining.remove(i)
    roots = [joints[i] for i in order if joints[i].parent == BASE]
    if base == "free":
        if len(roots) != 1:
            raise rd.fail("joints", "exactly one joint from 'base' for a free base",
                          [r.name for r in roots])
        if roots[0].type != "fixed":
            raise rd.fail(f"joints.{roots[0].name}.type", "'fixed' for the root joint of a free "
                          "base (the base motion is free already)", roots[0].type)
    return order


def _check_planar(rd: Reader, scen: Scenario) -> None:
    """A planar structure lives in the base x-y plane and moves about z only."""
    frames = joint_world_frames(scen.joints, {j.name: a for j, a in zip(scen.movable, scen.q0)})
    for j in scen.joints:
        R, origin = frames[j.name]
        if abs(origin[2]) > 1e-9:
            raise rd.fail(f"joints.{j.name}.at", "a point in the x-y plane of a planar "
                          "structure (z = 0)", list(j.at))
        if j.type == "revolute" and abs(abs((R @ np.array(j.axis))[2]) - 1.0) > 1e-9:
            raise rd.fail(f"joints.{j.name}.axis", "an axis along z in a planar structure",
                          list(j.axis))
        if abs(abs(R[2, 2]) - 1.0) > 1e-9:
            raise rd.fail(f"joints.{j.name}.rpy_deg", "a rotation about z only in a planar "
                          "structure", [math.degrees(v) for v in j.rpy])
    for b in scen.bodies:
        # (This check once sat in the point-mass loop below: without point masses, none.)
        if isinstance(b, LatticeSpec):
            raise rd.fail(f"bodies.{b.name}.type", "'beam' or 'rigid' in a planar structure "
                          "(a lattice is 3D)", "lattice")
        if isinstance(b, BeamSpec) and abs(b.direction[2]) > 1e-9:
            raise rd.fail(f"bodies.{b.name}.direction", "a direction in the x-y plane of a "
                          "planar structure", list(b.direction))
        if isinstance(b, BeamSpec) and abs(b.section_y[2]) > 1e-9:
            # In-plane bending must be about the section's z axis (iz), normal to the plane.
            raise rd.fail(f"bodies.{b.name}.section_y", "a section y axis in the x-y plane of "
                          "a planar structure", list(b.section_y))
        if isinstance(b, RigidSpec) and abs(b.com[2]) > 1e-9:
            raise rd.fail(f"bodies.{b.name}.center_of_mass", "z = 0 in a planar structure",
                          list(b.com))
        if isinstance(b, NastranSpec):
            _check_planar_deck(b)
        if isinstance(b, MatricesSpec):
            from .matrices import check_planar
            check_planar(b)
    for pt in scen.points:
        if abs(pt.at[2]) > 1e-9:
            raise rd.fail(f"points.{pt.name}.at", "z = 0 in a planar structure", list(pt.at))
    for pm in scen.point_masses:
        if abs(pm.at[2]) > 1e-9:
            raise rd.fail(f"point_masses.{pm.name}.at", "z = 0 in a planar structure",
                          list(pm.at))



def _check_planar_deck(b: NastranSpec) -> None:
    """A deck in a planar structure: grids in the x-y plane, bars bending in it about their
    z axis (element y in the plane), no mass centre off the plane."""
    src = Reader(b.file)
    for gid, x in zip(b.grid_ids, b.positions):
        if abs(x[2]) > 1e-9:
            raise src.fail(f"GRID {gid}", "z = 0 in the body frame (a planar structure)",
                           list(x))
    for e in b.elements:
        if e.kind == "bar" and abs(e.y_axis[2]) > 1e-9:
            raise src.fail(f"{e.card} {e.eid}", "an orientation vector in the x-y plane (a "
                           "planar structure bends about the element z axis)", list(e.y_axis))
    for m in b.masses:
        if abs(m.offset[2]) > 1e-9:
            raise src.fail(f"{m.card} {m.eid}", "a centre of mass at z = 0 (a planar "
                           "structure)", list(m.offset))


def _reference(rd: Reader, t: Mapping, p: str) -> ReferenceSet:
    rd.known(t, p, ("source", "frequencies_hz"))
    return ReferenceSet(rd.string(t, "source", p, default=""),
                        rd.number_list(t, "frequencies_hz", p, positive=True))
