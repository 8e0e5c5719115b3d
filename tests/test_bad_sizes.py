"""Legal but absurd sizes, and mode counts the model cannot give (issue 13).

Sizes are checked before anything is allocated or solved (``modal_db.fields.MAX_*``): an
element count, mode count, grid or number of time samples past its limit is refused in one
line naming the file and the field, exit status 2, nothing written, promptly. A mode count
larger than the model's (or a body's) elastic DOFs is found when the model is built and
names the field that asked for it (``analysis.modes``, ``--count``, ``database.modes``,
``study.*``), not only "the model has only N DOFs". Each case is one edit of a shipped
scenario; the time limit is only a guard against hangs.
"""

from __future__ import annotations

import pytest
from conftest import SCENARIOS
from helpers import run_edited

from modal_db.cli import main as modal_db

ARM = SCENARIOS / "two_link_arm.toml"
STUDY = SCENARIOS / "paper" / "l_beam_case2.toml"
LATTICE = SCENARIOS / "lattice_boom.toml"
DB_SECTION = "[database]\nmodes = 4\n"

# (id, scenario, old, new, command, field named)
CASES = [
    ("a billion elements", ARM, "elements = 8", "elements = 1000000000", "modes",
     "bodies.link1.elements"),
    ("a billion modes", ARM, "[analysis]\nmodes = 4", "[analysis]\nmodes = 1000000000",
     "modes", "analysis.modes"),
    ("60 modes of 48 DOF", ARM, "[analysis]\nmodes = 4", "[analysis]\nmodes = 60", "modes",
     "analysis.modes"),
    ("database modes", ARM, DB_SECTION, "[database]\nmodes = 47\n", "build", "database.modes"),
    ("database guard", ARM, "guard = 2", "guard = 100000", "build", "database.guard"),
    ("grid step 1e-9 deg", ARM, "step_deg = 30.0", "step_deg = 1e-9", "build",
     "database.joints.shoulder.step_deg"),
    ("grid count", ARM, "step_deg = 30.0", "count = 10000000", "build",
     "database.joints.shoulder.count"),
    ("grid of 4e6 points", ARM, "from_deg = 0.0\nto_deg = 90.0\nstep_deg = 30.0",
     "from_deg = 0.0\nto_deg = 90.0\nstep_deg = 0.001", "build", "database.joints"),
    ("slew of 1e9 s", ARM, "[slew]\nduration = 6.0", "[slew]\nduration = 1e9", "run", "slew"),
    ("a move of 1 ns", ARM, "to_deg = 90.0\nduration = 4.0", "to_deg = 90.0\nduration = 1e-9",
     "run", "slew"),
    ("a direct slew of 1e9 s", ARM, "[slew]\nduration = 6.0", "[slew]\nduration = 1e9",
     "run-direct", "slew"),
    ("lattice bays", LATTICE, "bays = ", "bays = 1000000 #", "modes", "bodies.boom.bays"),
    ("lattice bays x members", LATTICE, "elements_per_member = 4",
     "elements_per_member = 99999", "modes", "bodies.boom.elements_per_member"),
    ("study modes", STUDY, "system_modes = 6", "system_modes = 500", "study",
     "study.system_modes"),
    ("study component modes", STUDY, "component_modes_per_body = 3",
     "component_modes_per_body = 500", "study", "study.component_modes_per_body"),
    ("study Craig-Bampton modes", STUDY, "craig_bampton_modes_per_body = 3",
     "craig_bampton_modes_per_body = 23", "study", "study.craig_bampton_modes_per_body"),
    ("study convergence count", STUDY, "convergence = [3, 6, 12]", "convergence = [3, 600]",
     "study", "study.convergence"),
    ("study convergence list", STUDY, "convergence = [3, 6, 12]",
     "convergence = [" + ", ".join(["3"] * 50) + "]", "study", "study.convergence"),
    ("study steps per period", STUDY, 'direct = "newmark"',
     'direct = "newmark"\nsteps_per_period = 100000', "study", "study.steps_per_period"),
    ("study of 1e7 s", STUDY, "[study]\nduration = 10.0", "[study]\nduration = 1e7", "study",
     "study.duration"),
    ("planar lattice, no points", LATTICE, "planar = false", "planar = true", "modes",
     "bodies.boom.type"),
    ("zero joint spring", ARM, "limits_deg = [-150.0, 150.0]",
     "limits_deg = [-150.0, 150.0]\nstiffness = 0.0", "modes", "joints.elbow.stiffness"),
]


@pytest.mark.parametrize("src,old,new,command,field", [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_absurd_size_is_refused_before_work(tmp_path, capfd, src, old, new, command, field):
    def no_points(text):
        # Without points or point masses, whose own planar checks would fire first.
        return text[:text.index("[points")] if "[points" in text else text
    status, untouched = run_edited(src, old, new, command, tmp_path,
                                   no_points if field == "bodies.boom.type" else None)
    _, err = capfd.readouterr()
    lines = err.strip().splitlines()
    assert status == 2, err
    assert len(lines) == 1 and len(lines[0]) <= 300, err
    assert "s.toml" in err and field in err and "Traceback" not in err, err
    assert untouched


def test_count_option_is_named(capfd):
    assert modal_db(["modes", str(ARM), "--count", "70"]) == 2
    err = capfd.readouterr().err
    assert "--count" in err and "at most 48" in err
