"""Ctrl-C during a parallel build, at chosen moments (modal_db.faults, FLEXSLEW_FAULT).

Specification: a SIGINT to the build's process group (what Ctrl-C at a terminal sends to the
writer and its workers alike) ends ``modal-db build --workers 2`` with the one line
``modal-db: interrupted`` and exit status 130, whatever the moment: no worker traceback, no
process of the group left behind, no hang (a generous bound), and the file resumable: every
point it flags complete equals an uninterrupted build's, and a rerun completes it bitwise
equal. The moments are seeded counts of four kinds of event (a point on disk, a point's data
before its flag, an overlap, any write: the first write falls while the workers are still
starting), and the spawning of the workers itself, so each case interrupts what it says.
Two builds of one database at once: the first stopped at twenty chosen moments, the second
started then; both succeed, each point computed once.
"""

from __future__ import annotations

import os
import random
import select
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import psutil
import pytest
from conftest import SCENARIOS
from test_database import (
    KILL_EVENTS,
    PY,
    ROOT,
    assert_bitwise_equal,
    assert_complete_points_equal,
    l_frame_3d,
    write,
)

from modal_db import faults
from modal_db.build import build_database
from modal_db.cli import main as modal_db
from modal_db.database import verify_database

BOUND_S = 120.0  # a hang, not a measurement: an interrupted run takes a few seconds


@pytest.fixture(scope="module")
def frame(tmp_path_factory) -> tuple[Path, Path]:
    """The Ctrl-C scenario and its uninterrupted database, built once in this process
    (bitwise the file a pool of workers builds: tests/test_database.py)."""
    # Sparse (30 elements per beam), warm-started chains of 3 along 41 points: enough work
    # that every interrupt below lands with points still to compute.
    folder = tmp_path_factory.mktemp("interrupts")
    path = write(folder, l_frame_3d(elements=30, database={
        "modes": 6, "guard": 2, "warm_chain": 3,
        "joints": {"elbow": {"from_deg": 0.0, "to_deg": 40.0, "step_deg": 1.0}}}))
    build_database(path, folder / "ref.h5", workers=1, progress=False)
    return path, folder / "ref.h5"


def _ctrl_c_as_at_a_terminal() -> None:
    """A command started at a terminal has SIGINT at its default, and Python turns it into
    KeyboardInterrupt. A test run started in the background of a non-interactive shell
    hands its children SIGINT ignored, which Python then leaves ignored: the fault's Ctrl-C
    would not land (the clean-clone run failed so). Each command here gets the terminal's
    disposition back before it starts."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _build(path: Path, out: Path, fault: str | None = None) -> tuple[int, str, int]:
    """``modal-db build --workers 2`` in a session of its own: (exit status, stderr, the
    group's id). A hang is stopped (the whole group) and fails the status check."""
    env = {k: v for k, v in os.environ.items() if k != "FLEXSLEW_FAULT"}
    if fault:
        env["FLEXSLEW_FAULT"] = fault
    p = subprocess.Popen([PY, "-m", "modal_db.cli", "build", str(path), "-o", str(out),
                          "--workers", "2", "-q"], cwd=ROOT, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True, env=env, start_new_session=True,
                         preexec_fn=_ctrl_c_as_at_a_terminal)
    try:
        err = p.communicate(timeout=BOUND_S)[1]
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        err = p.communicate()[1] + "(hung)"
    return p.returncode, err, p.pid


def _left_in_group(pgid: int) -> list[int]:
    """Processes of group pgid still running (zombies waiting for a reaper excepted)."""
    out = []
    for p in psutil.process_iter(["pid", "status"]):
        try:
            if os.getpgid(p.pid) == pgid and p.info["status"] != psutil.STATUS_ZOMBIE:
                out.append(p.pid)
        except (ProcessLookupError, psutil.Error):
            continue
    return out


def _wait_end(pid: int, bound: float) -> None:
    """Until process pid ends (its pidfd turns readable: an event, not a poll), at most
    ``bound`` seconds."""
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        return
    try:
        poller = select.poll()
        poller.register(fd, select.POLLIN)
        poller.poll(bound * 1000)
    finally:
        os.close(fd)


def _ctrl_c_moments() -> list[tuple[str, int]]:
    """While the workers are spawned (SIGINT blocked: it waits, pending, and lands once the
    pool exists, which is then stopped as a whole), then twenty seeded moments."""
    rng = random.Random(6)
    out = [("pool-start", 1)]
    for k in range(20):
        event = KILL_EVENTS[k % len(KILL_EVENTS)]
        # At most 8 points a run (16 writes): four runs leave most of the 41 points to do.
        out.append((event, rng.randint(1, 16 if event == "write" else 8)))
    return out


@pytest.mark.slow
def test_ctrl_c_at_21_chosen_moments_is_one_line_exit_130_no_worker_left_and_resumes_bitwise(
        frame, tmp_path):
    path, ref = frame
    out = tmp_path / "db.h5"
    for k, (event, n) in enumerate(_ctrl_c_moments()):
        if k % 4 == 1:  # four interrupted runs in a row on one file, then a fresh file
            out.unlink(missing_ok=True)
        code, err, pgid = _build(path, out, f"interrupt:{event}={n}")
        assert code == 130, (event, n, err)
        assert err == "modal-db: interrupted\n", (event, n, err)
        for pid in _left_in_group(pgid):  # e.g. multiprocessing's resource tracker, finishing
            _wait_end(pid, 20.0)
        assert _left_in_group(pgid) == [], (event, n)  # the workers were stopped and joined
        if event == "pool-start":
            assert not out.exists()  # stopped before the file was made
        if out.exists():
            assert_complete_points_equal(ref, [out])
        leftovers = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("db.h5"))
        assert leftovers in ([], ["db.h5"]), (event, n, leftovers)
    code, err, _ = _build(path, out)
    assert code == 0, err
    assert verify_database(out, path).problems == ()
    assert_bitwise_equal(ref, out)


def test_a_pool_stopped_mid_work_leaves_nothing_for_the_exit_to_race():
    """What Ctrl-C does to a running pool (``_Pool.close(now=True)``), in this process: when
    it returns, the workers are ended, the executor's thread is ended and its wake-up pipe
    closed, so the interpreter's exit (which wakes that thread unlocked) finds nothing
    still closing it. Left to its own time, the thread closed the pipe while the exit wrote
    to it: "Exception ignored ... OSError: [Errno 9] Bad file descriptor" after the one
    line. The workers are stopped at a chosen state, each blocked in ``signal.pause`` (a
    chain in flight that will not end by itself), not at a moment in time."""
    import concurrent.futures as cf
    import concurrent.futures.process as cfp

    from modal_db.build import _Pool

    for _ in range(3):  # three pools: the same end each time, not a lucky one
        pool = _Pool(2)
        # the workers up (their answers back), then each given a task that never ends
        assert all(f.result() > 0 for f in [pool.ex.submit(os.getpid) for _ in range(2)])
        blocked = [pool.ex.submit(signal.pause) for _ in range(2)]
        procs = list(pool.ex._processes.values())
        thread = pool.ex._executor_manager_thread
        wakeup = cfp._threads_wakeups[thread]
        pool.close(now=True)
        assert not thread.is_alive() and wakeup._closed
        assert not [p for p in procs if p.is_alive()]
        for fut in blocked:  # none left waiting: cancelled, or failed with the pool
            assert fut.cancelled() or isinstance(fut.exception(timeout=0),
                                                 cf.process.BrokenProcessPool)


# ---------------------------------------------------------------------------------------------
# Two runs of one scenario at once


def test_two_runs_of_one_scenario_started_together_both_succeed(tmp_path):
    """Run B starts while run A is building the cached database (A stopped at its third
    point, B stopped where it finds the lock held), then both go on: B waits for A's
    database and reuses it."""
    import shutil

    from maneuver.results import read_results

    scen = Path(shutil.copy(SCENARIOS / "l_beam_unfold.toml", tmp_path / "unfold.toml"))

    def start(fault: str, out: str) -> subprocess.Popen:
        env = {k: v for k, v in os.environ.items() if k != "FLEXSLEW_FAULT"}
        env["FLEXSLEW_FAULT"] = fault
        return subprocess.Popen([PY, "-m", "maneuver.cli", "run", str(scen), "--fps", "0",
                                 "-o", str(tmp_path / out)], cwd=ROOT, env=env, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)

    def stopped(p: subprocess.Popen) -> bool:
        _, status = os.waitpid(p.pid, os.WUNTRACED)  # returns when it stops (or ends)
        return os.WIFSTOPPED(status)

    a = start("stop:after-point=3", "a.h5")
    b = None
    try:
        assert stopped(a), a.communicate()[1]
        b = start("stop:lock-wait=1", "b.h5")
        assert stopped(b), b.communicate()[1]  # B met A's lock, mid-build
        for p in (a, b):
            os.kill(p.pid, signal.SIGCONT)
        err_a = a.communicate(timeout=BOUND_S)[1]
        err_b = b.communicate(timeout=BOUND_S)[1]
    finally:
        for p in (a, b):
            if p is not None and p.poll() is None:
                p.kill()
    assert a.returncode == 0, err_a
    assert b.returncode == 0, err_b
    assert "building the modal database" in err_a
    assert "waiting for another build" in err_b and "reused cached database" in err_b, err_b
    ra, rb = read_results(tmp_path / "a.h5"), read_results(tmp_path / "b.h5")
    assert np.array_equal(ra.elastic["tip"], rb.elastic["tip"])  # one database, one answer
    assert not (tmp_path / "unfold.db.h5.lock").exists()


#: Where build A is stopped when build B of the same file starts (the grid's 19 points, 18
#: overlaps and 77 writes): before A takes the lock (B builds it all, A then finds it
#: complete); at the file's creation, its second write, one halfway and its last; after its
#: first, second, fifth, tenth, fifteenth and last point; between a point's data and its
#: flag at the first, seventh, thirteenth and last point; after its first, fifth, ninth,
#: fourteenth and last overlap (the tracking next).
TWO_BUILD_MOMENTS = ("start=1", "write=1", "write=2", "write=40", "write=77",
                     "after-point=1", "after-point=2", "after-point=5", "after-point=10",
                     "after-point=15", "after-point=19", "before-flag=1", "before-flag=7",
                     "before-flag=13", "before-flag=19", "after-edge=1", "after-edge=5",
                     "after-edge=9", "after-edge=14", "after-edge=18")


@pytest.fixture(scope="module")
def unfold(tmp_path_factory) -> tuple[Path, Path]:
    """The shipped unfold (19 points) and its database built once, uninterrupted."""
    import shutil

    folder = tmp_path_factory.mktemp("two-builds")
    scen = Path(shutil.copy(SCENARIOS / "l_beam_unfold.toml", folder / "unfold.toml"))
    build_database(scen, folder / "ref.h5", progress=False)
    return scen, folder / "ref.h5"


def _forked_build(scen: Path, out: Path, fault: str, log: Path) -> int:
    """``modal_db.cli.main(["build", ...])`` in a fork of this process (its imports done:
    the build's own work only, a fraction of a second) with ``FLEXSLEW_FAULT=fault``, its
    standard output and error to ``log.out`` and ``log.err``; returns its pid. A separate
    process all the same: its own lock descriptor, stopped and let go by signals."""
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child, ended by _exit with main's status
        code = 70
        try:
            sys.stdout = open(log.with_suffix(".out"), "w")
            sys.stderr = open(log.with_suffix(".err"), "w")
            os.environ["FLEXSLEW_FAULT"] = fault
            faults.reset()
            code = modal_db(["build", str(scen), "-o", str(out), "-q"])
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
    return pid


def _stopped(pid: int) -> tuple[bool, int | None]:
    """Waits until process pid stops or ends: (stopped, its exit status if it ended)."""
    _, status = os.waitpid(pid, os.WUNTRACED)
    if os.WIFSTOPPED(status):
        return True, None
    return False, os.waitstatus_to_exitcode(status)


def _exit_status(pid: int) -> int:
    """Waits for process pid to end, at most BOUND_S (a hang: killed, status -9)."""
    _wait_end(pid, BOUND_S)
    done, status = os.waitpid(pid, os.WNOHANG)
    if done == 0:
        os.kill(pid, signal.SIGKILL)
        _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status)


@pytest.mark.parametrize("moment", TWO_BUILD_MOMENTS)
def test_two_builds_of_one_database_at_a_chosen_moment_both_succeed_computing_each_point_once(
        moment, unfold, tmp_path):
    """``modal-db build`` A stopped at the moment, B of the same file started then (and
    stopped where it finds A's lock held, if it does), then both let go: both exit 0, the
    points computed by A and B add up to the grid's 19 (none twice: B finds A's), and the
    database is bitwise an uninterrupted build's."""
    import re

    scen, ref = unfold
    out = tmp_path / "db.h5"
    a = _forked_build(scen, out, f"stop:{moment}", tmp_path / "a")
    b = None
    status = {}
    try:
        a_stopped, _ = _stopped(a)
        assert a_stopped, (tmp_path / "a.err").read_text()
        b = _forked_build(scen, out, "stop:lock-wait=1", tmp_path / "b")
        b_waited, status[b] = _stopped(b)  # B met A's lock (or, A stopped before it, built)
        status[a] = None
        for pid in (a, b):  # both let go, then both waited for: B waits on A's lock
            if status[pid] is None:
                os.kill(pid, signal.SIGCONT)
        for pid in (a, b):
            if status[pid] is None:
                status[pid] = _exit_status(pid)
    finally:
        for pid in (a, b):
            if pid is not None and status.get(pid) is None:  # a failure above: none left
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
    (out_a, err_a), (out_b, err_b) = ((
        (tmp_path / x).with_suffix(".out").read_text(),
        (tmp_path / x).with_suffix(".err").read_text()) for x in "ab")
    assert status[a] == 0 and status[b] == 0, (status, err_a, err_b)
    computed = [int(re.search(r"(\d+) points computed", o).group(1)) for o in (out_a, out_b)]
    assert sum(computed) == 19, (out_a, out_b)
    assert b_waited == ("waiting for another build" in err_b), err_b
    assert b_waited == (moment != "start=1")
    assert_bitwise_equal(ref, out)
    assert not out.with_name(out.name + ".lock").exists()


def test_a_lock_held_too_long_is_one_error_naming_the_file(tmp_path):
    from modal_db.errors import DatabaseError
    from modal_db.lock import database_lock

    db = tmp_path / "x.db.h5"
    said = []
    with database_lock(db):
        with pytest.raises(DatabaseError) as exc:
            with database_lock(db, said.append, timeout=0.3):
                pass  # pragma: no cover - never entered
    assert str(exc.value).startswith(f"{db}: expected no other build of it running")
    assert len(said) == 1 and "waiting for another build" in said[0]
    assert not (tmp_path / "x.db.h5.lock").exists()  # removed by its holder


# ---------------------------------------------------------------------------------------------
# Ctrl-C before the work: the imports


def test_the_command_lines_import_nothing_heavy_before_their_dispatch():
    """A Ctrl-C can only be one line if it lands inside ``dispatch``: the command modules
    load no solver (numpy, scipy, pinocchio, h5py) until a command runs."""
    code = ("import sys, modal_db.cli, maneuver.cli; "
            "print(sorted(m for m in ('numpy', 'scipy', 'pinocchio', 'h5py') "
            "if m in sys.modules))")
    proc = subprocess.run([PY, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.strip() == "[]", proc.stdout + proc.stderr


def test_ctrl_c_before_the_imports_is_one_line_exit_130(tmp_path):
    from conftest import SCENARIOS

    env = {k: v for k, v in os.environ.items() if k != "FLEXSLEW_FAULT"}
    env["FLEXSLEW_FAULT"] = "interrupt:start=1"
    for argv in (["modal_db.cli", "modes", str(SCENARIOS / "l_beam_unfold.toml")],
                 ["maneuver.cli", "run", str(SCENARIOS / "l_beam_unfold.toml"), "-o",
                  str(tmp_path / "r.h5")]):
        proc = subprocess.run([PY, "-m"] + argv, cwd=ROOT, capture_output=True, text=True,
                              env=env, start_new_session=True, timeout=BOUND_S,
                              preexec_fn=_ctrl_c_as_at_a_terminal)
        prog = "modal-db" if argv[0] == "modal_db.cli" else "maneuver"
        assert proc.returncode == 130 and proc.stderr == f"{prog}: interrupted\n", proc.stderr
    assert not list(tmp_path.iterdir())
