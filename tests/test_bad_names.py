"""Names are names: a body, joint, point or load name names HDF5 groups and files (a point's
CSV), so one that is empty, '.' or '..', holds a path separator or a control character, or is
a file name of the program's own (a point called 'monitor'), is refused in one line that shows
it by its repr, exit 2, nothing written."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from maneuver.cli import main as maneuver_main
from maneuver.scenario import load_scenario
from modal_db.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
ARM = (ROOT / "scenarios" / "two_link_arm.toml").read_text()

BAD = ["", ".", "..", "a/b", "../../x", "a\\\\b", "a\\u0000b", "tab\\there", "bell\\u0007"]
CASES = ([(f"point {n!r}", "[points.tip]", f'[points."{n}"]', "points") for n in BAD]
         + [("point 'monitor'", "[points.tip]", "[points.monitor]", "points")]
         + [(f"body {n!r}", "[bodies.payload]", f'[bodies."{n}"]', "bodies") for n in BAD[1:5]]
         + [(f"joint {n!r}", "[joints.wrist]", f'[joints."{n}"]', "joints") for n in BAD[1:5]]
         + [(f"load {n!r}", "[scenario]", f'[loads."{n}"]\npoint = "tip"\ntype = "force"\n'
             'direction = [1.0, 0.0, 0.0]\nprofile = { type = "step", value = 1.0 }\n\n'
             "[scenario]", "loads") for n in BAD[3:6]])


@pytest.mark.parametrize("label,old,new,table", CASES, ids=[c[0] for c in CASES])
def test_bad_name_is_one_line(tmp_path, capsys, label, old, new, table):
    assert old in ARM
    p = tmp_path / "arm.toml"
    p.write_text(ARM.replace(old, new, 1))
    out = tmp_path / "out"
    code = maneuver_main(["run", str(p), "-o", str(out / "r.h5"), "--csv", str(out / "csv"),
                          "--fps", "0"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1, err
    assert "arm.toml" in err and f"{table}:" in err
    assert "\x00" not in err and "\x07" not in err and "\t" not in err  # shown by repr
    assert not out.exists() and not (tmp_path / "arm.db.h5").exists()


def test_a_good_name_with_spaces_and_unicode_is_kept(tmp_path):
    p = tmp_path / "arm.toml"
    p.write_text(ARM.replace("[points.tip]", '[points."tip point \u00e9"]', 1))
    scen = load_scenario(p)
    assert [pt.name for pt in scen.points] == ["tip point \u00e9"]


def test_the_refusal_is_a_scenario_error(tmp_path):
    p = Path(shutil.copy(ROOT / "scenarios" / "two_link_arm.toml", tmp_path / "a.toml"))
    p.write_text(p.read_text().replace("[points.tip]", '[points."a/b"]', 1))
    with pytest.raises(ScenarioError, match="points"):
        load_scenario(p)
