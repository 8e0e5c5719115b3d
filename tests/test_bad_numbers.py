"""Numbers that are legal but absurd: a solver failure names the field behind it (issue 13).

A modulus of 1e300, a density of 1e-300, a length of 1e100 pass every check a single field
can have (positive, finite) and only fail deep in the solvers: a singular stiffness, a mass
matrix that is not positive definite, an eigen-solver (LAPACK or ARPACK) that returns no
finite pairs, a residual or Sturm check, an overflow. Each of these must come out as one
line that names the file and the field most likely behind it (``modal_db.diagnose``),
whatever the command and whatever the solver path (dense for small models, ARPACK for the
lattice), exit status 2, no traceback, and no file behind: neither the output asked for nor
the database a ``run`` builds on the way (a build that fails before its first point removes
the file it created).

The cases are edits of the shipped scenarios, each found to fail in the solvers before this
module existed (with messages such as "the Sturm count finds +14 eigenvalue(s) below
1.35e-08 Hz that the solver did not return", or an ARPACK traceback for the lattice). The time
limit is only a guard against hangs.
"""

from __future__ import annotations

import math
import shutil
import tomllib

import pytest
from conftest import SCENARIOS
from helpers import run_edited

from modal_db.diagnose import SPANS, likely_field

ARM = SCENARIOS / "two_link_arm.toml"
ARM3D = SCENARIOS / "arm_3d_slew.toml"
UNFOLD = SCENARIOS / "l_beam_unfold.toml"
CRAFT = SCENARIOS / "spacecraft_array_slew.toml"
LATTICE = SCENARIOS / "lattice_boom.toml"
STUDY = SCENARIOS / "paper" / "l_beam_case2.toml"
URDF = SCENARIOS / "urdf_flexible_arm.toml"
ELBOW = "limits_deg = [-150.0, 150.0]"

# (id, scenario, old, new, command, field named)
CASES = [
    # Dense solver path, planar: every symptom.
    ("unfold E 1e300 (residual)", UNFOLD, "youngs_modulus = 2.0e7", "youngs_modulus = 1e300",
     "modes", "bodies.B1.youngs_modulus"),
    ("unfold E 1e-300 (mechanism)", UNFOLD, "youngs_modulus = 2.0e7",
     "youngs_modulus = 1e-300", "modes", "bodies.B1.youngs_modulus"),
    ("unfold B2 E 2e-15 (Sturm)", UNFOLD, "youngs_modulus = 2.0e5", "youngs_modulus = 2e-15",
     "modes", "bodies.B2.youngs_modulus"),
    ("unfold density 1e-300 (no pairs)", UNFOLD, "density = 3.75", "density = 1e-300",
     "modes", "bodies.B1.density"),
    ("unfold density 1e300 (Sturm)", UNFOLD, "density = 3.75", "density = 1e300", "modes",
     "bodies.B1.density"),
    ("unfold density 3.75e-20 (residual)", UNFOLD, "density = 3.75", "density = 3.75e-20",
     "modes", "bodies.B1.density"),
    ("unfold area 1e-200 (mechanism)", UNFOLD, "area = 3.5", "area = 1e-200", "modes",
     "bodies.B1.area"),
    ("unfold iz 1e-30 (Sturm)", UNFOLD, "iz = 1.0", "iz = 1e-30", "modes", "bodies.B1.iz"),
    ("unfold length 1e-100 (overflow)", UNFOLD, "length = 10.0", "length = 1e-100", "modes",
     "bodies.B1.length"),
    ("unfold length 1e100 (Sturm)", UNFOLD, "length = 10.0", "length = 1e100", "modes",
     "bodies.B1.length"),
    ("arm E 7e-290 (Sturm shift)", ARM, "youngs_modulus = 70.0e9", "youngs_modulus = 7e-290",
     "modes", "bodies.link1.youngs_modulus"),
    ("arm payload 1e300 kg (mass)", ARM, "mass = 2.0", "mass = 1e300", "modes",
     "bodies.payload.mass"),
    ("arm elbow spring 1e300", ARM, ELBOW, ELBOW + "\nstiffness = 1e300", "modes",
     "joints.elbow.stiffness"),
    # 3D and free base.
    ("3D arm E 7e300", ARM3D, "youngs_modulus = 70.0e9", "youngs_modulus = 7e300", "modes",
     "bodies.link1.youngs_modulus"),
    ("3D arm payload inertia 4e300", ARM3D, "inertia = [0.002, 0.003, 0.004]",
     "inertia = [2e300, 3e300, 4e300]", "modes", "bodies.payload.inertia"),
    ("spacecraft hub 1e300 kg", CRAFT, "mass = 1200.0", "mass = 1e300", "modes",
     "bodies.hub.mass"),
    ("spacecraft hub inertia 1e300", CRAFT, "inertia = [900.0, 900.0, 1000.0]",
     "inertia = [1e300, 1e300, 1e300]", "modes", "bodies.hub.inertia"),
    ("spacecraft boom density 1e-300", CRAFT, "density = 1571.0", "density = 1e-300", "modes",
     "bodies.boom1.density"),
    # ARPACK path (the lattice): ArpackError tracebacks before.
    ("lattice E 1e300 (ARPACK)", LATTICE, "youngs_modulus = 70.0e9", "youngs_modulus = 1e300",
     "modes", "bodies.boom.youngs_modulus"),
    ("lattice density 1e-300 (ARPACK)", LATTICE, "density = 2700.0", "density = 1e-300",
     "modes", "bodies.boom.density"),
    ("lattice instrument 1e300 kg", LATTICE, "mass = 5.0", "mass = 1e300", "modes",
     "point_masses.instrument.mass"),
    ("lattice E 1e-300 (mechanism)", LATTICE, "youngs_modulus = 70.0e9",
     "youngs_modulus = 1e-300", "modes", "bodies.boom.youngs_modulus"),
    ("lattice bay 1e200 m (overflow)", LATTICE, "bay_length = ", "bay_length = 1e200 #",
     "modes", "bodies.boom.bay_length"),
    # Every command that solves.
    ("build: arm E 1e300", ARM, "youngs_modulus = 70.0e9", "youngs_modulus = 1e300", "build",
     "bodies.link1.youngs_modulus"),
    ("build, 2 workers: arm density 1e-290", ARM, "density = 2700.0", "density = 1e-290",
     "build2", "bodies.link1.density"),
    ("run: arm E 1e300 (database on the way)", ARM, "youngs_modulus = 70.0e9",
     "youngs_modulus = 1e300", "run", "bodies.link1.youngs_modulus"),
    ("run floating-frame: arm E 1e300", ARM, "youngs_modulus = 70.0e9",
     "youngs_modulus = 1e300", "run-ff", "bodies.link1.youngs_modulus"),
    ("study: B2 E 2e-15", STUDY, "youngs_modulus = 2.0e5", "youngs_modulus = 2e-15", "study",
     "bodies.B2.youngs_modulus"),
    ("URDF scenario: density 2.7e-300", URDF, "density = 2700.0", "density = 2.7e-300",
     "modes", "bodies.link1.density"),
]


@pytest.mark.parametrize("src,old,new,command,field", [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_solver_failure_names_the_field(tmp_path, capfd, src, old, new, command, field):
    if src == URDF:
        shutil.copytree(SCENARIOS / "urdf", tmp_path / "urdf")
    status, untouched = run_edited(src, old, new, command, tmp_path)
    _, err = capfd.readouterr()
    lines = err.strip().splitlines()
    assert status == 2, err
    # `run` says first that it builds the database: the error is the one line after it.
    assert len(lines) <= 2 and len(lines[-1]) <= 300, err
    assert "s.toml" in lines[-1] and f"{field} = " in lines[-1], err
    assert "likely cause" in lines[-1] and "Traceback" not in err, err
    assert untouched


@pytest.mark.parametrize("scenario", sorted(SCENARIOS.glob("**/*.toml")),
                         ids=lambda p: p.name)
def test_no_shipped_number_is_suspected(scenario):
    """The rule must not blame a sound value: every number of every shipped scenario (SI,
    from the paper's soft 2e5 Pa beam to a 1200 kg spacecraft hub) is inside its span, and
    no quantity spreads over more than SPREAD_DECADES between bodies."""
    raw = tomllib.loads(scenario.read_text())
    for symptom in ("scale", "mass", "stiffness"):
        assert likely_field(raw, symptom) is None, (symptom, likely_field(raw, symptom))


def _two_beams(**b2) -> dict:
    beam = {"type": "beam", "length": 1.0, "area": 1e-4, "iy": 1e-8, "iz": 1e-8,
            "youngs_modulus": 7e10, "density": 2700.0}
    return {"bodies": {"B1": dict(beam), "B2": dict(beam, **b2)},
            "joints": {"j": {"type": "revolute", "stiffness": 10.0}}}


def test_the_symptom_restricts_the_suspects():
    """A singular stiffness cannot come from a density, a mass matrix that is not positive
    definite cannot come from a modulus: the worse outlier of the other kind is passed
    over."""
    raw = _two_beams(youngs_modulus=1e-100, density=1e-200)
    assert likely_field(raw, "stiffness").field == "bodies.B2.youngs_modulus"
    assert likely_field(raw, "mass").field == "bodies.B2.density"
    assert likely_field(raw, "scale").field == "bodies.B2.density"  # the farther out


def test_units_mixed_between_bodies_point_at_the_odd_one():
    """Inside every span but 8 decades apart (one beam's modulus typed in N/mm^2 by a slip of
    1e-8): the value farther from the middle of the span is the odd one out."""
    s = likely_field(_two_beams(youngs_modulus=7e2 * 10), "scale")
    assert s is not None and s.field == "bodies.B2.youngs_modulus" and s.value == 7e3
    # Six decades or less is a design, not a slip (the paper's beams differ by two).
    assert likely_field(_two_beams(youngs_modulus=7e5), "scale") is None


@pytest.mark.parametrize("value", [0.0, -1.0, math.inf, math.nan])
def test_values_no_span_holds_are_the_most_suspect(value):
    s = likely_field(_two_beams(area=value), "scale")
    assert s.field == "bodies.B2.area" and s.expected.endswith(SPANS["area"][2])


def test_nothing_to_suspect_keeps_the_symptom():
    """A failure of topology (no number outside its span): no field is named."""
    assert likely_field(_two_beams(), "stiffness") is None
    assert likely_field({"base": {"type": "clamped"}}, "scale") is None
