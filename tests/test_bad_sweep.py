"""Bad ``[sweep]`` tables, path segments and sweep options: one line naming the file and the
field or option, exit status 2, no traceback, nothing written (issue 13's rules for the
commands of issue 15). Each case is one edit of the shipped unfold, refused before any
database is opened or built."""

from __future__ import annotations

import pytest
from conftest import SCENARIOS

from maneuver.cli import main as maneuver

UNFOLD = SCENARIOS / "l_beam_unfold.toml"
SWEEP = 'durations = { from = 2.5, to = 60.0, count = 50 }'
PROFILES = 'profiles = ["cycloidal", "polynomial-345", "trapezoidal"]'
MOVE = 'type = "move"\nto_deg = 0.0\nduration = 25.7\nprofile = "cycloidal"'

# (id, old, new, extra arguments, field or option named)
CASES = [
    ("no [sweep]", "[sweep]\n" + SWEEP, "[other]\n" + SWEEP, [], "sweep"),
    ("durations negative", SWEEP, "durations = [-1.0, 2.0]", [], "sweep.durations"),
    ("durations empty", SWEEP, "durations = []", [], "sweep.durations"),
    ("durations text", SWEEP, 'durations = "long"', [], "sweep.durations"),
    ("durations to < from", SWEEP, "durations = { from = 60.0, to = 2.5, count = 5 }", [],
     "sweep.durations.to"),
    ("durations count 0", SWEEP, "durations = { from = 2.5, to = 60.0, count = 0 }", [],
     "sweep.durations.count"),
    ("durations count huge", SWEEP, "durations = { from = 2.5, to = 60.0, count = 10000000 }",
     [], "sweep.durations.count"),
    ("durations spacing", SWEEP,
     'durations = { from = 2.5, to = 60.0, count = 5, spacing = "cubic" }', [],
     "sweep.durations.spacing"),
    ("duration of 1e12 s", SWEEP, "durations = [1e12]", [], "sweep.durations"),
    ("unknown durations key", SWEEP, "durations = { from = 2.5, to = 6.0, step = 1.0 }", [],
     "sweep.durations"),
    ("unknown profile", PROFILES, 'profiles = ["cycloidal", "bang-bang"]', [],
     "sweep.profiles"),
    ("repeated profile", PROFILES, 'profiles = ["cycloidal", "cycloidal"]', [],
     "sweep.profiles"),
    ("no profiles", PROFILES, "profiles = []", [], "sweep.profiles"),
    ("unknown point", PROFILES, PROFILES + '\npoints = ["elbow"]', [], "sweep.points"),
    ("negative band", "band = 0.001", "band = -0.001", [], "sweep.band"),
    ("settle zero", "band = 0.001", "band = 0.001\nsettle = 0.0", [], "sweep.settle"),
    ("load scale inf", "band = 0.001", "band = 0.001\nload_scale = inf", [],
     "sweep.load_scale"),
    ("unknown key", "band = 0.001", "band = 0.001\nduration = 3.0", [], "sweep"),
    ("no free vibration", "[slew]\nduration = 40.0", "[slew]\nduration = 25.7", [],
     "sweep.settle"),
    ("project transfer", "[slew]\nduration = 40.0", '[slew]\nduration = 40.0\ntransfer = '
     '"project"', [], "slew.transfer"),
    ("limits without --find-shortest", "band = 0.001", "band = 0.001",
     ["--max-residual", "0.001"], "--max-*"),
    ("--find-shortest without limits", "band = 0.001", "band = 0.001", ["--find-shortest"],
     "--find-shortest"),
    ("negative limit", "band = 0.001", "band = 0.001",
     ["--find-shortest", "--max-residual", "-1"], "--max-residual"),
    ("path time not increasing", MOVE, 'type = "path"\nt = [10.0, 5.0]\ndeg = [45.0, 0.0]', [],
     "slew.joints.elbow[0].t"),
    ("path beyond the limits", MOVE, 'type = "path"\nt = [10.0, 25.7]\ndeg = [120.0, 0.0]',
     [], "slew.joints.elbow[0].deg"),
    ("path with a profile", MOVE, 'type = "path"\nt = [25.7]\ndeg = [0.0]\nprofile = '
     '"cycloidal"', [], "slew.joints.elbow[0]"),
    ("rate limit exceeded", "[slew]\nduration = 40.0",
     "[slew]\nduration = 40.0\n\n[slew.limits.elbow]\nrate_deg_s = 5.0", [],
     "slew.joints.elbow[0]"),
    ("unknown shaper", MOVE, MOVE + '\nshaper = "zvdd"', [], "slew.joints.elbow[0].shaper"),
    ("shaper mode 0", MOVE, MOVE + '\nshaper = "zv"\nshaper_mode = 0', [],
     "slew.joints.elbow[0].shaper_mode"),
    ("shaper mode past the modes", MOVE, MOVE + '\nshaper = "zv"\nshaper_mode = 60', [],
     "slew.joints.elbow[0].shaper_mode"),
    ("shaper mode without a shaper", MOVE, MOVE + "\nshaper_mode = 2", [],
     "slew.joints.elbow[0].shaper_mode"),
    ("move shorter than its shaper", MOVE, MOVE.replace("25.7", "1.0") + '\nshaper = "zvd"',
     [], "slew.joints.elbow[0].duration"),
    ("shaper on a path", MOVE, 'type = "path"\nt = [25.7]\ndeg = [0.0]\nshaper = "zv"', [],
     "slew.joints.elbow[0]"),
    ("unknown shaped profile", PROFILES, 'profiles = ["cycloidal+zvv"]', [], "sweep.profiles"),
    ("sweep shorter than its shaper", SWEEP + "\n" + PROFILES, "durations = [1.0, 5.0]\n"
     'profiles = ["cycloidal+zvd"]', [], "sweep.durations"),
    ("a family of too many samples", SWEEP, "durations = { from = 0.01, to = 0.02, count = 100 }",
     [], "sweep.durations"),
    ("limits of a fixed joint", "[slew]\nduration = 40.0",
     "[slew]\nduration = 40.0\n\n[slew.limits.root]\nrate_deg_s = 5.0", [],
     "slew.limits.root"),
]


@pytest.mark.parametrize("old,new,extra,field", [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_bad_sweep_input(tmp_path, capfd, old, new, extra, field):
    text = UNFOLD.read_text()
    assert old in text
    path = tmp_path / "s.toml"
    path.write_text(text.replace(old, new, 1))
    before = sorted(p.name for p in tmp_path.iterdir())
    try:
        status = maneuver(["sweep", str(path), "-o", str(tmp_path / "out")] + extra)
    except SystemExit as exc:  # argparse's own checks (option values)
        status = exc.code
    out, err = capfd.readouterr()
    lines = err.strip().splitlines()
    assert status == 2, err
    assert len(lines) == 1 and len(lines[0]) <= 300, err
    assert field in err and "Traceback" not in err, err
    if not field.startswith("--") or field == "--max-*":
        assert "s.toml" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before
