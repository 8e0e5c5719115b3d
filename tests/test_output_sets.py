"""A set of outputs replaced as a set even under SIGKILL (modal_db/outputs.py, its journal).

Specification (docs/results-format.md, "Output sets"): a command killed (SIGKILL: no
clean-up of its own can run) at any moment while it puts a set of output files in place
leaves, once the next command writing into any one of the set's folders has settled it,
either the whole previous set or the whole new one, bitwise; which one is said by the
commit record: killed before it, the previous set; from it on, the new one. While a set may
be mixed (a kill between two renames, until it is settled) each of its outputs has its
``NAME.set`` list beside it; a live command's set is left alone by another's settling.

The kills are placed (modal_db.faults, FLEXSLEW_FAULT), not timed: at every hit of every
event of the commit, in a small Python process writing four files into two folders (one of
them new in the set), then again during the settling itself, and in an undo after a failed
rename. The commands' own sets (a run's results, CSV and page; a sweep's csv, h5 and png)
are killed at every rename in tests/test_full_disk_commands.py.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from modal_db import faults
from modal_db.outputs import OutputSet, settle

ROOT = Path(__file__).resolve().parent.parent
#: The set, in the order it is written: two folders; csv/monitor.csv has no previous version.
NAMES = ("run.h5", "csv/tip.csv", "csv/monitor.csv", "page.html")
OLD = {n: b"the previous version of " + n.encode() for n in NAMES if n != "csv/monitor.csv"}
NEW = {n: b"new " + n.encode() * 50 for n in NAMES}
#: Each event of the commit and how often a set of NAMES hits it (``link``: the files with a
#: previous version), and whether a kill there leaves the new set (after the commit record).
EVENTS = {"write": (4, False), "write-data": (4, False), "journal": (4, False),
          "link": (3, False), "commit": (1, False), "rename": (4, True), "clean": (4, True)}
CASES = [(e, n) for e, (count, _) in EVENTS.items() for n in range(1, count + 1)]

WRITER = """
import sys
from pathlib import Path
from modal_db.outputs import OutputSet
root = Path(sys.argv[1])
names = sys.argv[2:]
with OutputSet() as outs:
    for n in names:
        outs.write(root / n, b"new " + n.encode() * 50)
"""


def _writer(root: Path, fault: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, **{faults.ENV: fault})
    return subprocess.run([sys.executable, "-c", WRITER, str(root), *NAMES], cwd=ROOT,
                          env=env, capture_output=True, text=True)


def _previous_set(root: Path) -> None:
    for n, data in OLD.items():
        (root / n).parent.mkdir(parents=True, exist_ok=True)
        (root / n).write_bytes(data)


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file()}


def _outputs(root: Path) -> dict[str, bytes]:
    return {n: (root / n).read_bytes() for n in NAMES if (root / n).exists()}


def _settle_by_next_command(root: Path, k: int) -> None:
    """What the next command does: one set into one of the folders (alternately the first
    output's and the other), which settles the killed set in both."""
    folder = root / ("csv" if k % 2 else "")
    with OutputSet() as outs:
        outs.write(folder / "other.txt", b"the next command's own output")
    (folder / "other.txt").unlink()


def test_the_kills_below_fall_at_every_moment_of_the_commit(tmp_path, monkeypatch):
    """Counted with a fault armed that never fires: the set hits each event as often as
    EVENTS says, so the cases below are every hit of every event, and no other."""
    _previous_set(tmp_path)
    monkeypatch.setenv(faults.ENV, "enospc:write=1000000000")
    faults.reset()
    try:
        with OutputSet() as outs:
            for n in NAMES:
                outs.write(tmp_path / n, NEW[n])
        seen = {e: faults.seen(e) for e in faults.EVENTS if faults.seen(e)}
    finally:
        monkeypatch.delenv(faults.ENV)
        faults.reset()
    assert seen == {e: count for e, (count, _) in EVENTS.items()}
    assert _files(tmp_path) == NEW


@pytest.mark.parametrize("event,n", CASES, ids=[f"{e}={n}" for e, n in CASES])
def test_a_set_killed_at_any_moment_is_settled_entirely_old_or_entirely_new(event, n,
                                                                          tmp_path):
    _previous_set(tmp_path)
    proc = _writer(tmp_path, f"kill:{event}={n}")
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    left = _files(tmp_path)
    mixed = _outputs(tmp_path) not in (OLD, NEW)
    assert mixed == (event == "rename" and n > 1)  # only between two renames
    if mixed:  # a reader can tell: every output has the set's list beside it
        assert all(f"{name}.set" in left for name in NAMES), sorted(left)
    _settle_by_next_command(tmp_path, n)
    want = NEW if EVENTS[event][1] else OLD
    assert _outputs(tmp_path) == want, (event, n)
    rest = sorted(set(_files(tmp_path)) - set(want))
    if event in ("write", "write-data") or (event == "journal" and n == 1):
        # killed before the set's first list: only its temporaries, which nothing reads
        # (the next command writing the same name writes it afresh)
        assert all(r.endswith(".partial") for r in rest), rest
    else:
        assert rest == [], rest


@pytest.mark.parametrize("k", [1, 2, 3])
def test_a_set_whose_settling_is_killed_is_settled_by_the_next(k, tmp_path):
    """Killed at the second rename (committed: forward, three files still to rename), then
    the settling itself killed before its k-th rename: the next settling still ends with
    the new set."""
    _previous_set(tmp_path)
    assert _writer(tmp_path, "kill:rename=2").returncode == -signal.SIGKILL
    code = f"from modal_db.outputs import settle; settle({str(tmp_path / 'csv')!r})"
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          env=dict(os.environ, **{faults.ENV: f"kill:settle={k}"}))
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    settle(tmp_path)
    assert _files(tmp_path) == NEW


@pytest.mark.parametrize("k", [1, 2, 3])
def test_an_undo_killed_after_a_failed_rename_is_settled_to_the_previous_set(k, tmp_path):
    """The third rename fails (an I/O error): the command takes the commit back and undoes
    the two renames done; killed at its k-th undo step, the set is settled to the
    previous one all the same."""
    _previous_set(tmp_path)
    proc = _writer(tmp_path, f"eio:rename=3;kill:settle={k}")
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    settle(tmp_path / "csv")
    assert _files(tmp_path) == OLD


def test_a_failed_rename_undone_in_process_leaves_the_previous_set(tmp_path, monkeypatch):
    _previous_set(tmp_path)
    monkeypatch.setenv(faults.ENV, "eio:rename=4")
    faults.reset()
    try:
        with pytest.raises(OSError, match="page.html: putting page.html in place"):
            with OutputSet() as outs:
                for n in NAMES:
                    outs.write(tmp_path / n, NEW[n])
    finally:
        monkeypatch.delenv(faults.ENV)
        faults.reset()
    assert _files(tmp_path) == OLD


def test_a_live_set_is_left_alone_by_another_command(tmp_path):
    """The writer stopped between its second and third rename (its lists locked): another
    command's settling changes nothing; let go, the writer ends with the new set."""
    _previous_set(tmp_path)
    env = dict(os.environ, **{faults.ENV: "stop:rename=3"})
    p = subprocess.Popen([sys.executable, "-c", WRITER, str(tmp_path), *NAMES], cwd=ROOT,
                         env=env, stderr=subprocess.PIPE, text=True)
    try:
        _, status = os.waitpid(p.pid, os.WUNTRACED)  # returns when it stops (or ends)
        assert os.WIFSTOPPED(status), p.communicate()[1]
        during = _files(tmp_path)
        settle(tmp_path)
        settle(tmp_path / "csv")
        assert _files(tmp_path) == during
        os.kill(p.pid, signal.SIGCONT)
        assert p.wait(timeout=60) == 0, p.communicate()[1]  # a hang bound, not a timing
    finally:
        if p.poll() is None:
            p.kill()
    assert _files(tmp_path) == NEW


def test_files_that_only_look_like_a_sets_records_are_not_touched(tmp_path):
    (tmp_path / "mine.set").write_bytes(b"a user's file, not a set's list")
    (tmp_path / "x.set-commit").write_bytes(b"")
    (tmp_path / "y.set").write_bytes(b'{"flexslew-output-set": 1, "files": 3}')
    before = _files(tmp_path)
    settle(tmp_path)
    assert _files(tmp_path) == before


def test_a_record_naming_files_without_the_sets_list_beside_them_leaves_them_alone(tmp_path):
    """A list (as a killed command leaves one, uncommitted) naming a file elsewhere that
    has no list of that set beside it: the file is neither removed (as new in the set) nor
    replaced; the record names only what was really put in place with it."""
    (tmp_path / "out").mkdir()
    victim = tmp_path / "kept.txt"
    victim.write_bytes(b"not an output of any set")
    (tmp_path / "kept.txt.previous").write_bytes(b"not a previous version")
    (tmp_path / "out" / "x.set").write_text(
        '{"flexslew-output-set": 1, "id": "0", "commit": "x.set-commit", '
        '"files": [["../kept.txt", false]]}\n')
    before = _files(tmp_path)
    settle(tmp_path / "out")
    assert _files(tmp_path) == before


def test_an_empty_set_and_a_set_of_one_file_need_no_journal(tmp_path, monkeypatch):
    """Nothing written: nothing happens. One file: its rename is atomic by itself, so no
    list or commit record is written (the journal's events never hit)."""
    with OutputSet():
        pass
    monkeypatch.setenv(faults.ENV, "enospc:write=1000000000")
    faults.reset()
    try:
        with OutputSet() as outs:
            outs.write(tmp_path / "one.csv", b"one")
        assert [faults.seen(e) for e in ("journal", "commit", "clean")] == [0, 0, 0]
    finally:
        monkeypatch.delenv(faults.ENV)
        faults.reset()
    assert _files(tmp_path) == {"one.csv": b"one"}
