"""A full disk met by each command's writers, end to end, at each point of a write.

Specification (docs/database-format.md, "Failed writes"; modal_db/outputs.py): when a
command's output cannot be written (no space left, an I/O error), the command prints one
line naming the file and what failed, exits with status 2, and leaves the previous set of
outputs as it was: no file cut short under its name (the HTML page, the CSV table), no
``.partial`` or ``.previous`` left, and nothing already computed (the database the command
read, a results file) changed. A set is replaced whole or not at all.

The failures are injected (modal_db.faults, FLEXSLEW_FAULT) at chosen writes, not timed, at
each point a write can fail: before the file is opened (``write``), with half of its data on
disk (``write-data``), while the previous version is kept aside (``link``), and when a
finished file is renamed into place (``rename``), for ENOSPC and EIO. The writers: a
sweep's table, file and plot; a study's plot, report and summaries; the viewer's page
(``maneuver view --html``, ``maneuver modeshape --html`` and ``--png``); a run's CSV
tables; the database plot. Each command runs in this process on the unfold (18 nodes)
and the paper's case 3 shortened to 0.5 s.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
from conftest import SCENARIOS

from maneuver.cli import main as maneuver
from modal_db import faults
from modal_db.cli import main as modal_db

LEFTOVERS = (".partial", ".previous")


def _sweep_scenario(folder: Path) -> Path:
    # The shipped unfold's sweep cut to three durations of one law (the files, not the
    # physics, are under test here).
    text = (SCENARIOS / "l_beam_unfold.toml").read_text()
    text = text.replace("durations = { from = 2.5, to = 60.0, count = 50 }",
                        "durations = { from = 5.0, to = 20.0, count = 3 }").replace(
        'profiles = ["cycloidal", "polynomial-345", "trapezoidal"]', 'profiles = ["cycloidal"]')
    assert "count = 3 }" in text and 'profiles = ["cycloidal"]' in text
    path = folder / "unfold.toml"
    path.write_text(text)
    return path


def _study_scenario(folder: Path) -> Path:
    text = (SCENARIOS / "paper" / "l_beam_case3.toml").read_text()
    text = text.replace("duration = 5.0", "duration = 0.5").replace(
        "convergence = [3, 6, 12]", "convergence = [3]")
    path = folder / "case3.toml"
    path.write_text(text)
    return path


def _commands(folder: Path) -> dict[str, list[str]]:
    """Each command with every output it can write, all into ``folder / "out"``."""
    unfold, case3, out = folder / "unfold.toml", folder / "case3.toml", folder / "out"
    return {
        "sweep": ["sweep", str(unfold), "-o", str(out / "sweep")],
        "study": ["study", str(case3), "-o", str(out / "study"), "--json",
                  str(out / "study.json")],
        "view": ["view", str(folder / "run.h5"), "--html", str(out / "view.html"),
                 "--fps", "5"],
        "modeshape": ["modeshape", str(unfold), "--html", str(out / "mode.html"),
                      "--png", str(out / "mode.png"), "--fps", "5"],
        "csv": ["run", str(unfold), "-o", str(out / "run.h5"), "--csv", str(out / "csv"),
                "--fps", "0"],
        "plot": ["plot", str(folder / "unfold.db.h5"), "-o", str(out / "db.png")],
    }


#: The files each command writes, in the order it writes them (the n-th write below).
FILES = {
    "sweep": ["sweep/sweep.csv", "sweep/sweep.h5", "sweep/sweep.png"],
    "study": ["study/responses.png", "study/report.md", "study/summary.json", "study.json"],
    "view": ["view.html"],
    "modeshape": ["mode.html", "mode.png"],
    "csv": ["run.h5", "csv/tip.csv", "csv/monitor.csv", "csv/root_reaction.csv",
            "csv/elbow_reaction.csv"],
    "plot": ["db.png"],
}


def _call(argv: list[str], fault: str | None, monkeypatch) -> int:
    if fault is None:
        monkeypatch.delenv(faults.ENV, raising=False)
    else:
        monkeypatch.setenv(faults.ENV, fault)
    faults.reset()
    try:
        return (modal_db if argv[0] == "plot" else maneuver)(argv)
    finally:
        monkeypatch.delenv(faults.ENV, raising=False)
        faults.reset()


def _snapshot(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    """The scenarios, the unfold's database and a run's results (what the commands read),
    and one successful call of each command: the previous outputs the failures must keep.
    The modeshape's screenshot comes from a stand-in for Chromium (the PNG's bytes are not
    under test, their writing is)."""
    import maneuver.viewer.browser as browser

    folder = tmp_path_factory.mktemp("full-disk-commands")
    scen = _sweep_scenario(folder)
    _study_scenario(folder)
    mp = pytest.MonkeyPatch()
    mp.setattr(browser, "find_chromium", lambda: "chromium")
    mp.setattr(browser, "screenshots", lambda html, times: ([b"\x89PNG" + b"\0" * 4096], None))
    try:
        assert modal_db(["build", str(scen), "-q"]) == 0
        assert maneuver(["run", str(scen), "-o", str(folder / "run.h5"), "--fps", "5"]) == 0
        cmds = _commands(folder)
        writes = {}
        for name, argv in cmds.items():
            mp.setenv(faults.ENV, "enospc:write=1000000000")  # armed, never fires: counts
            faults.reset()
            assert (modal_db if argv[0] == "plot" else maneuver)(argv) == 0, name
            writes[name] = faults.seen("write")
        for f in (folder / "out").rglob("*"):
            # The previous outputs made unlike any a command writes (which repeats its bytes):
            # one replaced by a new version cannot pass for the old.
            if f.is_file():
                f.write_bytes(b"the previous version of " + f.name.encode())
        yield folder, cmds, writes
    finally:
        mp.undo()
        faults.reset()


def test_each_command_writes_the_files_named_here(setup):
    folder, _, writes = setup
    out = folder / "out"
    assert writes == {name: len(files) for name, files in FILES.items()}
    assert sorted(_snapshot(out)) == sorted(f for files in FILES.values() for f in files)


#: (command, event, n): the n-th hit of the event in the command, at the first file of the
#: set or its last (``link`` counts the previous outputs, ``rename`` the files of the set,
#: ``write`` and ``write-data`` every file): each point of a write, each end of each set.
CASES = [(name, event, n) for name, files in FILES.items()
         for event, n in (("write", 1), ("write-data", len(files)), ("link", 1),
                          ("rename", len(files)))]


def _one_line(err: str) -> list[str]:
    # The runs' log lines before the failure ("reused cached database ...") are not errors.
    return [x for x in err.strip().splitlines() if not x.startswith("reused cached")]


@pytest.mark.parametrize("name,event,n", CASES, ids=[f"{c}-{e}-{n}" for c, e, n in CASES])
def test_a_full_disk_at_any_point_of_any_write_keeps_the_previous_outputs(
        name, event, n, setup, monkeypatch, capsys):
    folder, cmds, _ = setup
    before = _snapshot(folder)  # the outputs, and what the commands read (database, run)
    capsys.readouterr()
    assert _call(cmds[name], f"enospc:{event}={n}", monkeypatch) == 2
    err = _one_line(capsys.readouterr().err)
    # the n-th file of the set (link and rename walk the set in its order as well)
    target = Path(FILES[name][n - 1]).name
    assert len(err) == 1 and f"{target}: " in err[0], err
    assert "no space left on device" in err[0] and "Traceback" not in err[0], err
    assert "the previous outputs are as they were" in err[0], err
    assert _snapshot(folder) == before  # nothing cut, nothing left beside, nothing changed


@pytest.mark.parametrize("name", sorted(FILES))
def test_an_io_error_mid_write_into_an_empty_folder_leaves_no_file(name, setup, tmp_path,
                                                                   monkeypatch, capsys):
    """The first time, with nothing to keep: a device error with the last file half
    written leaves no output at all, cut or whole."""
    folder, cmds, _ = setup
    argv = [a.replace(str(folder / "out"), str(tmp_path / "new")) for a in cmds[name]]
    read = {k: v for k, v in _snapshot(folder).items()}
    capsys.readouterr()
    assert _call(argv, f"eio:write-data={len(FILES[name])}", monkeypatch) == 2
    err = _one_line(capsys.readouterr().err)
    assert len(err) == 1 and "input/output error" in err[0], err
    assert Path(FILES[name][-1]).name in err[0], err
    assert [p for p in tmp_path.rglob("*") if p.is_file()] == []
    assert _snapshot(folder) == read  # what the command read is as it was


def test_a_leftover_previous_link_of_a_killed_command_is_replaced(setup, monkeypatch):
    """A command killed while its set was being renamed leaves ``NAME.previous``; the next
    one replaces it and, done, leaves none."""
    folder, cmds, _ = setup
    page = folder / "out" / "view.html"
    stale = page.with_name("view.html.previous")
    stale.write_bytes(b"left by a killed command")
    assert _call(cmds["view"], None, monkeypatch) == 0
    assert not stale.exists() and page.read_bytes().startswith(b"<!DOCTYPE html>")
    page.write_bytes(b"the previous version of view.html")  # as the fixture left it


# ---------------------------------------------------------------------------------------------
# The report itself on a full disk: standard output redirected to a file that cannot grow


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full (Linux)")
@pytest.mark.parametrize("which", ["modes", "build", "run"])
def test_a_report_to_a_full_disk_is_one_line_and_the_files_are_complete(which, setup,
                                                                        tmp_path):
    """``> log`` on a full disk (/dev/full: every write fails with ENOSPC): one line on
    stderr, exit 2, no traceback, nothing on stderr from the exit's own flush; the files the
    command wrote before its report are complete (a build's database bitwise the one built
    with a working stdout). Each report fails differently: the modes table at its print
    (larger than the buffer), the build's summary at the last flush, the run's lines one by
    one."""
    import os
    import subprocess

    from test_database import PY, ROOT, assert_bitwise_equal

    folder, _, _ = setup
    unfold = folder / "unfold.toml"
    argv = {"modes": ["modal_db.cli", "modes", str(unfold), "--count", "12"],
            "build": ["modal_db.cli", "build", str(unfold), "-o", str(tmp_path / "db.h5"),
                      "-q"],
            "run": ["maneuver.cli", "run", str(unfold), "-o", str(tmp_path / "run.h5"),
                    "--fps", "0"]}[which]
    env = {k: v for k, v in os.environ.items() if k != faults.ENV}
    with open("/dev/full", "w") as full:
        proc = subprocess.run([PY, "-m"] + argv, cwd=ROOT, stdout=full, stderr=subprocess.PIPE,
                              text=True, env=env)
    prog = "modal-db" if argv[0] == "modal_db.cli" else "maneuver"
    assert proc.returncode == 2, proc.stderr
    assert _one_line(proc.stderr) == [
        f"{prog}: standard output: writing the report: no space left on device; the command "
        "stopped there (the files it had written are complete)"], proc.stderr
    if which == "build":
        assert_bitwise_equal(folder / "unfold.db.h5", tmp_path / "db.h5")
    if which == "run":
        from maneuver.results import read_results
        assert read_results(tmp_path / "run.h5").t.size > 0


def test_a_sweep_killed_while_writing_keeps_its_previous_set_and_a_rerun_clears_up(setup):
    """SIGKILL halfway through the sweep's second file (its HDF5 table): no clean-up can
    run, yet the previous csv, h5 and png are bytewise as they were (the new ones were only
    ``.partial``), and the next sweep replaces the set and leaves nothing beside it."""
    import os
    import subprocess

    from test_database import PY, ROOT

    folder, cmds, _ = setup
    out = folder / "out" / "sweep"
    before = _snapshot(out)
    env = {k: v for k, v in os.environ.items() if k != faults.ENV}

    def sweep(fault=None):
        e = dict(env, **({faults.ENV: fault} if fault else {}))
        return subprocess.run([PY, "-m", "maneuver.cli"] + cmds["sweep"], cwd=ROOT,
                              capture_output=True, text=True, env=e)

    assert sweep("kill:write-data=2").returncode == -9
    left = _snapshot(out)
    assert {k: v for k, v in left.items() if not k.endswith(".partial")} == before
    assert sorted(k for k in left if k.endswith(".partial")) == ["sweep.csv.partial",
                                                                "sweep.h5.partial"]
    assert sweep().returncode == 0
    assert sorted(_snapshot(out)) == ["sweep.csv", "sweep.h5", "sweep.png"]
    for f in out.iterdir():  # as the fixture left them, for the tests after this one
        f.write_bytes(b"the previous version of " + f.name.encode())


def test_a_file_named_twice_in_one_set_is_written_once_with_its_last_data(tmp_path,
                                                                          monkeypatch):
    """``maneuver study --json DIR/summary.json`` names one file twice: one file, the last
    data; its rename failing keeps the previous one, nothing left beside it."""
    from modal_db.errors import StorageError
    from modal_db.outputs import OutputSet

    path = tmp_path / "summary.json"
    with OutputSet() as outs:
        outs.write(path, b"first")
        outs.write(path, b"second")
    assert path.read_bytes() == b"second" and list(tmp_path.iterdir()) == [path]
    monkeypatch.setenv(faults.ENV, "enospc:rename=1")
    faults.reset()
    try:
        with pytest.raises(StorageError):
            with OutputSet() as outs:
                outs.write(path, b"third")
                outs.write(path, b"fourth")
    finally:
        monkeypatch.delenv(faults.ENV)
        faults.reset()
    assert path.read_bytes() == b"second" and list(tmp_path.iterdir()) == [path]


def test_a_failed_set_puts_a_symlinked_output_back_as_the_symlink(tmp_path, monkeypatch):
    """An output that was a symbolic link (to a file elsewhere) is, after the set fails at
    a later rename, the same link again, its target untouched."""
    from modal_db.errors import StorageError
    from modal_db.outputs import OutputSet

    target = tmp_path / "kept" / "page.html"
    target.parent.mkdir()
    target.write_bytes(b"the linked page")
    (tmp_path / "out").mkdir()
    page, table = tmp_path / "out" / "page.html", tmp_path / "out" / "t.csv"
    page.symlink_to(target)
    monkeypatch.setenv(faults.ENV, "enospc:rename=2")
    faults.reset()
    try:
        with pytest.raises(StorageError):
            with OutputSet() as outs:
                outs.write(page, b"new page")
                outs.write(table, b"new table")
    finally:
        monkeypatch.delenv(faults.ENV)
        faults.reset()
    assert page.is_symlink() and page.resolve() == target.resolve()
    assert target.read_bytes() == b"the linked page"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["page.html"]


# ---------------------------------------------------------------------------------------------
# A command killed between the renames of its set


#: The sets a kill is placed in, at each rename: a sweep's table, file and plot (the
#: fixture's previous set), and a run's results, CSV tables and page (into ``killed``,
#: outside the folder the tests above take stock of).
KILLED = {"sweep": ["out/" + f for f in FILES["sweep"]],
          "run": ["killed/run.h5", "killed/csv/tip.csv", "killed/csv/monitor.csv",
                  "killed/csv/root_reaction.csv", "killed/csv/elbow_reaction.csv",
                  "killed/page.html"]}
KILLS = [(name, k) for name, files in KILLED.items() for k in range(1, len(files) + 1)]


def _status_of_forked(argv: list[str], fault: str) -> int:
    """The wait status of ``argv`` run in a fork of this process (its imports done: the
    command alone, a fraction of a second) with ``fault`` set, its output discarded."""
    import os

    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child, killed by its fault or ended by _exit
        code = 70
        try:
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, 1)
            os.dup2(null, 2)
            os.environ[faults.ENV] = fault
            faults.reset()
            code = (modal_db if argv[0] == "plot" else maneuver)(argv)
        finally:
            os._exit(code)
    return os.waitpid(pid, 0)[1]


@pytest.mark.parametrize("name,k", KILLS, ids=[f"{n}-rename={k}" for n, k in KILLS])
def test_a_command_killed_at_each_rename_of_its_set_is_settled_all_old_or_all_new(
        name, k, setup):
    """SIGKILL before the k-th rename of the set (after its commit record): the names
    hold the first k - 1 new files and the rest old, each with the set's list beside it;
    the next command into any of its folders (here the last file's) settles it to the new
    set, bitwise the files the killed command wrote, nothing left beside."""
    import os
    import signal

    from modal_db.outputs import settle

    folder, cmds, _ = setup
    files = [folder / f for f in KILLED[name]]
    argv = cmds["sweep"] if name == "sweep" else [
        "run", str(folder / "unfold.toml"), "-o", str(files[0]), "--csv",
        str(files[1].parent), "--html", str(files[-1]), "--fps", "5"]
    old = {f: b"the previous version of " + f.name.encode() for f in files}
    for f, data in old.items():
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_bytes(data)
    status = _status_of_forked(argv, f"kill:rename={k}")
    assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL, status
    partial = {f: f.with_name(f.name + ".partial") for f in files}
    new = {f: (partial[f] if partial[f].exists() else f).read_bytes() for f in files}
    now = {f: f.read_bytes() for f in files}
    assert [now[f] == new[f] for f in files] == [True] * (k - 1) + [False] * (
        len(files) - k + 1)  # the first k - 1 renamed, the rest still the previous
    assert all(now[f] == old[f] for f in files[k - 1:])
    assert all(f.with_name(f.name + ".set").exists() for f in files)
    settle(files[-1].parent)
    assert {f: f.read_bytes() for f in files} == new
    assert {f: f.read_bytes() for f in files} != old
    folders = {f.parent for f in files}
    assert sorted(p for d in folders for p in d.iterdir() if p.is_file()) == sorted(files)
    for f, data in old.items():  # as the fixture left them, for the tests after this one
        f.write_bytes(data)
