"""Files stay where the scenario is: every file a scenario or a deck names (a matrices body's
``stiffness``, ``mass``, ``nodes`` and ``dof_map``, a Nastran body's ``file``, a deck's
INCLUDE, the ``[tree] urdf`` file) must resolve inside the scenario's folder once symlinks are
followed. A path that does not is refused in one line that names the path and quotes nothing
of the file (a password file's first line, the environment), exit status 2, nothing written;
``[files] allow_outside = true`` lets the same files be read.

The shipped panel (``scenarios/matrices_panel_drive.toml``) and boom
(``scenarios/nastran_boom_unfold.toml``) are copied into a temporary folder and one path of
each is pointed elsewhere, at a file that holds a secret marker.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from modal_db.cli import main as modal_db

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
SECRET = "HUNTER2-SECRET-MARKER"
ALLOW = "\n[files]\nallow_outside = true\n"


@pytest.fixture
def folders(tmp_path):
    """(scenario folder, a folder beside it) with the shipped panel and boom copied in, and a
    file in the other folder whose content is the secret."""
    scen, other = tmp_path / "scenario", tmp_path / "elsewhere"
    scen.mkdir()
    other.mkdir()
    shutil.copytree(SCENARIOS / "matrices", scen / "matrices")
    shutil.copytree(SCENARIOS / "nastran", scen / "nastran")
    (other / "secret.csv").write_text(f"{SECRET} is not a node\n")
    return scen, other


def panel(folder: Path, field: str, value: str, extra: str = "") -> Path:
    """The shipped panel scenario in ``folder`` with its ``field`` set to ``value``."""
    text = (SCENARIOS / "matrices_panel_drive.toml").read_text()
    old = next(ln for ln in text.splitlines() if ln.startswith(f"{field} = "))
    path = folder / "panel.toml"
    path.write_text(text.replace(old, f'{field} = "{value}"', 1) + extra)
    return path


def boom(folder: Path, extra: str = "") -> Path:
    path = folder / "boom.toml"
    path.write_text((SCENARIOS / "nastran_boom_unfold.toml").read_text() + extra)
    return path


def refused(capsys, path: Path, shown: str, field: str) -> str:
    """Run ``modal-db modes`` on ``path``: exit 2, one line naming ``field`` and ``shown`` (the
    refused path, or its end), nothing of the secret, nothing written."""
    before = sorted(p.name for p in path.parent.iterdir())
    status = modal_db(["modes", str(path)])
    out = capsys.readouterr()
    lines = out.err.strip().splitlines()
    assert status == 2, out.err
    assert len(lines) == 1 and "Traceback" not in out.err and out.out == "", out
    assert field in lines[0] and shown in lines[0] and "inside the scenario's folder" \
        in lines[0], lines[0]
    assert SECRET not in out.err and "root:" not in out.err, lines[0]
    assert sorted(p.name for p in path.parent.iterdir()) == before
    return lines[0]


@pytest.mark.parametrize("field", ["stiffness", "mass", "nodes", "dof_map"])
def test_relative_path_up_and_out_is_refused(folders, capsys, field):
    scen, _ = folders
    refused(capsys, panel(scen, field, "../elsewhere/secret.csv"), "secret.csv",
            f"bodies.panel.{field}")


@pytest.mark.parametrize("target", ["/etc/passwd", "/proc/self/environ"])
def test_absolute_system_file_is_refused(folders, capsys, monkeypatch, target):
    scen, _ = folders
    monkeypatch.setenv("SOME_TOKEN", SECRET)  # what /proc/self/environ would give away
    refused(capsys, panel(scen, "nodes", target), target, "bodies.panel.nodes")


def test_symlink_inside_pointing_outside_is_refused(folders, capsys):
    scen, other = folders
    (scen / "matrices" / "nodes_link.csv").symlink_to(other / "secret.csv")
    refused(capsys, panel(scen, "nodes", "matrices/nodes_link.csv"), "nodes_link.csv",
            "bodies.panel.nodes")


def test_symlinked_folder_pointing_outside_is_refused(folders, capsys):
    scen, other = folders
    (scen / "data").symlink_to(other, target_is_directory=True)
    refused(capsys, panel(scen, "dof_map", "data/secret.csv"), "secret.csv",
            "bodies.panel.dof_map")


def test_deck_file_outside_is_refused(folders, capsys):
    scen, _ = folders
    path = boom(scen)
    path.write_text(path.read_text().replace('"nastran/boom.bdf"', '"/etc/passwd"'))
    refused(capsys, path, "/etc/passwd", "bodies.boom.file")


def test_deck_include_outside_is_refused(folders, capsys):
    pytest.importorskip("pyNastran")
    scen, other = folders
    deck = scen / "nastran" / "boom.bdf"
    (other / "secret.bdf").write_text(f"$ {SECRET}\n{SECRET}\n")
    deck.write_text(deck.read_text().replace("'boom_properties.bdf'",
                                             "'../../elsewhere/secret.bdf'"))
    line = refused(capsys, boom(scen), "secret.bdf", "INCLUDE")
    assert "boom.bdf" in line  # the including file, where the INCLUDE is


def test_deck_include_to_system_file_is_refused(folders, capsys):
    pytest.importorskip("pyNastran")
    scen, _ = folders
    deck = scen / "nastran" / "boom.bdf"
    deck.write_text(deck.read_text().replace("'boom_properties.bdf'", "'/etc/passwd'"))
    refused(capsys, boom(scen), "/etc/passwd", "INCLUDE")


def test_urdf_outside_is_refused(folders, capsys):
    pytest.importorskip("pinocchio")
    scen, other = folders
    shutil.copy(SCENARIOS / "urdf" / "flexible_arm.urdf", other / "arm.urdf")
    path = scen / "arm.toml"
    path.write_text((SCENARIOS / "urdf_flexible_arm.toml").read_text()
                    .replace('"urdf/flexible_arm.urdf"', '"../elsewhere/arm.urdf"'))
    refused(capsys, path, "arm.urdf", "tree.urdf")


def test_allow_outside_reads_matrices_from_another_folder(folders, capsys):
    """The panel's four files moved to the other folder and named there by absolute path:
    refused without the opt-in, the shipped panel's modes with it."""
    scen, other = folders
    shutil.move(scen / "matrices", other / "matrices")
    text = (SCENARIOS / "matrices_panel_drive.toml").read_text().replace(
        '"matrices/', f'"{other / "matrices"}/')
    path = scen / "panel.toml"
    path.write_text(text)
    refused(capsys, path, "panel_k.mtx", "bodies.panel.stiffness")
    path.write_text(text + ALLOW)
    assert modal_db(["modes", str(path)]) == 0, capsys.readouterr().err
    assert "Hz" in capsys.readouterr().out


def test_allow_outside_follows_a_deck_include_out(folders, capsys):
    pytest.importorskip("pyNastran")
    scen, other = folders
    deck = scen / "nastran" / "boom.bdf"
    shutil.move(scen / "nastran" / "boom_properties.bdf", other / "boom_properties.bdf")
    deck.write_text(deck.read_text().replace("'boom_properties.bdf'",
                                             "'../../elsewhere/boom_properties.bdf'"))
    refused(capsys, boom(scen), "boom_properties.bdf", "INCLUDE")
    assert modal_db(["modes", str(boom(scen, ALLOW))]) == 0, capsys.readouterr().err
    assert "Hz" in capsys.readouterr().out


def test_allow_outside_must_be_true_or_false(folders, capsys):
    scen, _ = folders
    path = panel(scen, "nodes", "matrices/panel_nodes.csv", "\n[files]\nallow_outside = 1\n")
    assert modal_db(["modes", str(path)]) == 2
    assert "files.allow_outside" in capsys.readouterr().err


def test_files_inside_through_an_inner_symlink_are_read(folders, capsys):
    """A symlink that stays in the folder is followed: only where a path ends matters."""
    scen, _ = folders
    os.symlink("matrices", scen / "alias", target_is_directory=True)
    path = panel(scen, "nodes", "alias/panel_nodes.csv")
    assert modal_db(["modes", str(path)]) == 0, capsys.readouterr().err


def test_an_opted_in_system_file_is_not_quoted(folders, capsys, monkeypatch):
    """Even with the opt-in, a file that fails to parse is not quoted in the message."""
    scen, other = folders
    monkeypatch.setenv("SOME_TOKEN", SECRET)
    for target in ("/proc/self/environ", str(other / "secret.csv")):
        path = panel(scen, "nodes", target, ALLOW)
        assert modal_db(["modes", str(path)]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and Path(target).name in err, err
        assert SECRET not in err, err


@pytest.mark.parametrize("target", ["/etc/passwd", "/proc/self/environ", "secret.env"])
def test_an_opted_in_file_that_is_no_deck_is_not_quoted(folders, capsys, monkeypatch, target):
    """A deck named outside with the opt-in that is no deck at all (a password file, the
    environment, ``KEY=value`` lines): one line naming the file, none of its text."""
    pytest.importorskip("pyNastran")
    scen, other = folders
    monkeypatch.setenv("SOME_TOKEN", SECRET)
    (other / "secret.env").write_text(f"TOKEN={SECRET}\nOTHER={SECRET},1,2\n")
    named = target if target.startswith("/") else str(other / target)
    path = boom(scen, ALLOW)
    path.write_text(path.read_text().replace('"nastran/boom.bdf"', f'"{named}"'))
    assert modal_db(["modes", str(path)]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and Path(named).name in lines[0], err
    assert SECRET not in err and "root:" not in err.lower() and "/bin/" not in err.lower(), err


def test_maneuver_run_refuses_the_same_and_writes_nothing(folders, capsys):
    from maneuver.cli import main as maneuver

    scen, _ = folders
    path = panel(scen, "nodes", "/etc/passwd")
    status = maneuver(["run", str(path), "-o", str(scen / "r.h5")])
    err = capsys.readouterr().err
    assert status == 2 and len(err.strip().splitlines()) == 1, err
    assert "/etc/passwd" in err and "root:" not in err and "Traceback" not in err, err
    assert not (scen / "r.h5").exists()
