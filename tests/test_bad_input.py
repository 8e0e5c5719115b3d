"""Malformed scenarios and arguments: one line naming the file and the field, exit status 2,
no traceback."""

from __future__ import annotations

import subprocess
import sys

import pytest

from modal_db.cli import main

GOOD = """
[base]
type = "clamped"
planar = true

[bodies.B1]
type = "beam"
length = 2.0
area = 0.01
iy = 1e-5
iz = 1e-5
youngs_modulus = 7e10
density = 2700.0
elements = 4

[bodies.B2]
type = "beam"
length = 1.0
area = 0.01
iy = 1e-5
iz = 1e-5
youngs_modulus = 7e10
density = 2700.0
elements = 4

[joints.root]
type = "fixed"
parent = "base"
child = "B1"

[joints.elbow]
type = "revolute"
parent = "B1"
child = "B2"
at = [2.0, 0.0, 0.0]
axis = [0.0, 0.0, 1.0]
angle_deg = 30.0
"""

# (name, edit of GOOD, extra CLI args, text the field part of the message must contain)
CASES = [
    ("missing field", lambda s: s.replace("length = 2.0\n", ""), [], "bodies.B1.length"),
    ("negative length", lambda s: s.replace("length = 2.0", "length = -2.0"), [],
     "bodies.B1.length"),
    ("unknown parent", lambda s: s.replace('parent = "B1"', 'parent = "B7"'), [],
     "joints.elbow.parent"),
    ("cycle", lambda s: s.replace('parent = "base"\nchild = "B1"', 'parent = "B2"\nchild = "B1"'),
     [], "cycle"),
    ("non-numeric", lambda s: s.replace("density = 2700.0", 'density = "heavy"', 1), [],
     "bodies.B1.density"),
    ("unknown theory", lambda s: s.replace("elements = 4", 'elements = 4\ntheory = "kirchhoff"',
                                           1), [], "bodies.B1.theory"),
    ("zero elements", lambda s: s.replace("elements = 4", "elements = 0", 1), [],
     "bodies.B1.elements"),
    ("out-of-plane axis", lambda s: s.replace("axis = [0.0, 0.0, 1.0]", "axis = [0.0, 1.0, 0.0]"),
     [], "joints.elbow.axis"),
    ("missing urdf", lambda s: '[tree]\nurdf = "nowhere.urdf"\n[bodies]\n', [], "tree.urdf"),
    ("typo in a field", lambda s: s.replace("length = 1.0", "lenght = 1.0"), [],
     "bodies.B2.lenght: expected a known field (did you mean 'length'?)"),
    ("TOML syntax", lambda s: s.replace("[bodies.B2]", "[bodies.B2"), [], "(syntax)"),
    ("angle beyond limits", lambda s: s.replace("angle_deg = 30.0", "angle_deg = 200.0"), [],
     "joints.elbow.angle_deg"),
    ("bad --at", lambda s: s, ["--at", "elbow:45"], "--at"),
    ("unknown --at joint", lambda s: s, ["--at", "wrist=45"], "--at wrist"),
    ("--at beyond limits", lambda s: s, ["--at", "elbow=270"], "--at elbow"),
    ("unknown --component", lambda s: s, ["--component", "B9"], "--component"),
    ("free base, revolute root", lambda s: s.replace('type = "clamped"', 'type = "free"').replace(
        'type = "fixed"', 'type = "revolute"'), [], "joints.root.type"),
    ("inertia not PSD", lambda s: s + '[bodies.hub]\ntype = "rigid"\nmass = 1.0\n'
     'inertia = [1.0, -2.0, 1.0]\n', [], "bodies.hub.inertia"),
    ("two parents", lambda s: s + '[joints.extra]\ntype = "fixed"\nparent = "B1"\nchild = "B2"\n',
     [], "joints.extra.child"),
    ("reference for an unknown body",
     lambda s: s + '[reference.components.B5]\nfrequencies_hz = [1.0]\n', [],
     "reference.components.B5"),
    ("Poisson ratio", lambda s: s.replace("density = 2700.0", "density = 2700.0\n"
                                          "poisson_ratio = 0.7", 1), [],
     "bodies.B1.poisson_ratio"),
    ("unknown interface", lambda s: s + '[components.B1]\ninterface = "pinned"\n', [],
     "components.B1.interface"),
    ("point on an unknown body", lambda s: s + '[points.tip]\nbody = "B3"\nat = [1.0, 0, 0]\n',
     [], "points.tip.body"),
    ("unknown section", lambda s: s + "[loadz]\nx = 1\n", [], "loadz"),
    ("point mass placed twice", lambda s: s + '[points.tip]\nbody = "B2"\nat = [1.0, 0, 0]\n'
     '[point_masses.m]\npoint = "tip"\nbody = "B1"\nmass = 1.0\n', [], "point_masses.m.body"),
    ("planar point off the plane", lambda s: s + '[points.tip]\nbody = "B2"\n'
     'at = [1.0, 0, 0.2]\n', [], "points.tip.at"),
    ("box with a negative edge", lambda s: s + '[bodies.hub]\ntype = "rigid"\nmass = 1.0\n'
     'shape = { type = "box", size = [1.0, -1.0, 1.0] }\n', [], "bodies.hub.shape.size"),
    ("not a table", lambda s: s.replace("[bodies.B2]", "[bodies]\nB2 = 3\n[bodies.B3]"), [],
     "bodies.B2"),
]


@pytest.mark.parametrize("name,edit,args,field", CASES, ids=[c[0] for c in CASES])
def test_malformed_scenario_gives_one_line_and_status_2(write_toml, capsys, name, edit, args,
                                                        field):
    path = write_toml(edit(GOOD))
    rc = main(["modes", str(path), *args])
    out = capsys.readouterr()
    assert rc == 2
    lines = out.err.strip().splitlines()
    assert len(lines) == 1, out.err
    assert str(path) in lines[0] and field in lines[0], lines[0]
    assert "expected" in lines[0]
    assert "Traceback" not in out.err and out.out == ""


def test_good_scenario_passes(write_toml, capsys):
    assert main(["modes", str(write_toml(GOOD))]) == 0
    assert "system modes at elbow=30 deg" in capsys.readouterr().out


def test_missing_scenario_file(tmp_path, capsys):
    p = tmp_path / "absent.toml"
    assert main(["modes", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(p) in err and "(file)" in err


def test_too_many_modes_is_a_clear_error(write_toml, capsys):
    assert main(["modes", str(write_toml(GOOD)), "--count", "500"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--count" in err and "got 500" in err


@pytest.mark.parametrize("args", [["modes"], ["modes", "x.toml", "--count", "zero"], ["nope"]])
def test_bad_arguments_one_line(args, capsys):
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2
    assert capsys.readouterr().err.strip().count("\n") == 0


def test_real_process_has_no_traceback(write_toml):
    # The installed entry point, as a user runs it.
    path = write_toml(GOOD.replace("length = 2.0", "length = -2.0"))
    r = subprocess.run([sys.executable, "-m", "modal_db.cli", "modes", str(path)],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "Traceback" not in r.stderr
    assert f"{path}: bodies.B1.length: expected a positive number (m), got -2.0" in r.stderr
