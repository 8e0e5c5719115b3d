"""Ctrl-C during a parallel build, at chosen moments (modal_db.faults, FLEXSLEW_FAULT).

Specification: a SIGINT to the build's process group (what Ctrl-C at a terminal sends to the
writer and its workers alike) ends ``modal-db build --workers 2`` with the one line
``modal-db: interrupted`` and exit status 130, whatever the moment: no worker traceback, no
process of the group left behind, no hang (a generous bound), and the file resumable: every
point it flags complete equals an uninterrupted build's, and a rerun completes it bitwise
equal. The moments are seeded counts of four kinds of event (a point on disk, a point's data
before its flag, an overlap, any write: the first write falls while the workers are still
starting), so each case interrupts what it says.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
from pathlib import Path

import psutil
from test_database import (
    KILL_EVENTS,
    PY,
    ROOT,
    assert_bitwise_equal,
    assert_complete_points_equal,
    l_frame_3d,
    write,
)

from modal_db.database import verify_database

BOUND_S = 120.0  # a hang, not a measurement: an interrupted run takes a few seconds


def _scenario(tmp_path: Path) -> Path:
    # Sparse (30 elements per beam), warm-started chains of 3 along 41 points: enough work
    # that every interrupt below lands with points still to compute.
    return write(tmp_path, l_frame_3d(elements=30, database={
        "modes": 6, "guard": 2, "warm_chain": 3,
        "joints": {"elbow": {"from_deg": 0.0, "to_deg": 40.0, "step_deg": 1.0}}}))


def _build(path: Path, out: Path, fault: str | None = None) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "FLEXSLEW_FAULT"}
    if fault:
        env["FLEXSLEW_FAULT"] = fault
    return subprocess.run([PY, "-m", "modal_db.cli", "build", str(path), "-o", str(out),
                           "--workers", "2", "-q"], cwd=ROOT, capture_output=True, text=True,
                          env=env, start_new_session=True, timeout=BOUND_S)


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


def test_ctrl_c_at_20_chosen_moments_is_one_line_exit_130_and_resumes_bitwise(tmp_path):
    path = _scenario(tmp_path)
    ref = tmp_path / "ref.h5"
    out = tmp_path / "db.h5"
    proc = _build(path, ref)
    assert proc.returncode == 0, proc.stderr
    rng = random.Random(6)
    for k in range(20):
        if k % 4 == 0:  # four interrupted runs in a row on one file, then a fresh file
            out.unlink(missing_ok=True)
        event = KILL_EVENTS[k % len(KILL_EVENTS)]
        # At most 8 points a run (16 writes): four runs leave most of the 41 points to do.
        n = rng.randint(1, 16 if event == "write" else 8)
        proc = _build(path, out, f"interrupt:{event}={n}")
        assert proc.returncode == 130, (event, n, proc.stderr)
        assert proc.stderr == "modal-db: interrupted\n", (event, n, proc.stderr)
        if out.exists():
            assert_complete_points_equal(ref, [out])
        leftovers = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("db.h5"))
        assert leftovers in ([], ["db.h5"]), (event, n, leftovers)
    proc = _build(path, out)
    assert proc.returncode == 0, proc.stderr
    assert verify_database(out, path).problems == ()
    assert_bitwise_equal(ref, out)


def test_an_interrupted_build_leaves_no_worker_running(tmp_path):
    path = _scenario(tmp_path)
    out = tmp_path / "db.h5"
    env = dict(os.environ, FLEXSLEW_FAULT="interrupt:after-point=3")
    p = subprocess.Popen([PY, "-m", "modal_db.cli", "build", str(path), "-o", str(out),
                          "--workers", "2", "-q"], cwd=ROOT, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True, env=env, start_new_session=True)
    try:
        err = p.communicate(timeout=BOUND_S)[1]
    finally:
        if p.poll() is None:  # a hang: fail below, leave nothing running
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 130 and err == "modal-db: interrupted\n", err
    assert _left_in_group(p.pid) == []  # the workers were stopped and joined
