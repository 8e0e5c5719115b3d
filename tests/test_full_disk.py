"""Full disks and failed writes, placed at chosen moments (modal_db.faults, FLEXSLEW_FAULT).

Specification (docs/database-format.md, "Failed writes"): a write that fails stops the
build with one line naming the file, the operation and, for a full disk, the room it needed;
exit status 2; every point flagged complete in the file holds its data (compared bit for bit
with an uninterrupted build at the same configuration); ``verify`` reports what is missing;
and a rerun once space is free is bitwise equal to an uninterrupted build. The moments are
the N-th write of a run, for a seeded set of N spread over the base grid and the refinement
levels, so each case tests what it names whatever the machine's load. A real full disk is
a small tmpfs (where the tests may mount one), filled at chosen writes.
"""

from __future__ import annotations

import os
import random
import shutil
import subprocess
import uuid
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import SCENARIOS
from test_database import PY, ROOT, assert_bitwise_equal, assert_complete_points_equal

from modal_db import faults
from modal_db.cli import main
from modal_db.database import verify_database
from modal_db.faults import FaultSpecError, parse

LEFTOVERS = (".partial", ".tracking", ".resume.partial")


def test_fault_specs_are_parsed_as_written_and_malformed_ones_refused():
    got = parse("kill:after-point=5; interrupt:refine-level=1,before-flag=2;enospc:write=12")
    assert [(f.action, f.event, f.at, f.level) for f in got] == [
        ("kill", "after-point", 5, None), ("interrupt", "before-flag", 2, 1),
        ("enospc", "write", 12, None)]
    for bad in ("kill", "explode:write=1", "kill:write", "kill:write=x", "kill:nowhere=1",
                "kill:write=1,after-point=2"):
        with pytest.raises(FaultSpecError):
            parse(bad)


def test_a_fault_fires_at_its_count_and_only_in_its_level(monkeypatch):
    monkeypatch.setenv(faults.ENV, "enospc:refine-level=1,write=2")
    faults.reset()
    try:
        for _ in range(5):  # level 0: counted, never fired
            faults.hit("write", "x")
        faults.set_level(1)
        faults.hit("write", "x")
        with pytest.raises(OSError) as exc:
            faults.hit("write", "x")
        assert exc.value.errno == 28
        faults.hit("write", "x")  # fired once only
        assert (faults.seen("write"), faults.seen("write", 0), faults.seen("write", 1)) \
            == (8, 5, 3)
    finally:
        monkeypatch.delenv(faults.ENV)
        faults.reset()


def _refined_unfold(folder: Path) -> Path:
    # The unfold on a 10 deg grid, refined where a frequency jumps by 5 % (two levels): a
    # base grid, then copies and new points in FILE.refining.
    text = (SCENARIOS / "l_beam_unfold.toml").read_text()
    text = text.replace("step_deg = 5.0", "step_deg = 10.0").replace(
        "[database.joints.elbow]",
        "[database.refine]\nmin_mac = 0.01\nmax_frequency_jump = 0.05\nlevels = 2\n"
        "min_step_deg = 1.0\n\n[database.joints.elbow]")
    path = folder / "unfold.toml"
    path.write_text(text)
    return path


def _build(path: Path, out: Path, fault: str | None, monkeypatch) -> int:
    if fault is None:
        monkeypatch.delenv(faults.ENV, raising=False)
    else:
        monkeypatch.setenv(faults.ENV, fault)
    faults.reset()
    try:
        return main(["build", str(path), "-o", str(out), "-q"])
    finally:
        monkeypatch.delenv(faults.ENV, raising=False)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The scenario, its uninterrupted build, and its writes: (all, in the base level)."""
    folder = tmp_path_factory.mktemp("disk")
    path = _refined_unfold(folder)
    ref = folder / "ref.h5"
    mp = pytest.MonkeyPatch()
    try:
        assert _build(path, ref, "enospc:write=1000000000", mp) == 0  # armed, never fires
        writes = (faults.seen("write"), faults.seen("write", 0))
    finally:
        mp.undo()
        faults.reset()
    with h5py.File(ref) as f:
        assert f.attrs["refinement"] and len(f["grid/q"]) > 10, "the test needs refinement"
    return path, ref, writes


def _moments(writes, count, seed) -> list[int]:
    total, base = writes
    rng = random.Random(seed)
    return sorted(rng.sample(range(1, base + 1), count) +
                  rng.sample(range(base + 1, total + 1), count))


def _complete_points_match(ref: Path, folder: Path) -> int:
    return assert_complete_points_equal(ref, [folder / "db.h5", folder / "db.h5.refining"])


@pytest.mark.parametrize("k", range(8))
def test_enospc_at_the_nth_write_is_one_line_leaves_the_file_intact_and_resumes(
        k, reference, tmp_path, monkeypatch, capsys):
    path, ref, writes = reference
    n = _moments(writes, 4, seed=31)[k]
    out = tmp_path / "db.h5"
    capsys.readouterr()
    assert _build(path, out, f"enospc:write={n}", monkeypatch) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no space left on device" in err[0] and "db.h5" in err[0], err
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(LEFTOVERS)]
    _complete_points_match(ref, tmp_path)
    # verify tells the truth: FILE is a complete database of a coarser level while a finer
    # one is being built beside it, else it is the one with something missing.
    refining = tmp_path / "db.h5.refining"
    if refining.exists():
        assert verify_database(out, path).problems == ()
        assert verify_database(refining, path).problems != ()
    elif out.exists():
        assert verify_database(out, path).problems != ()
    assert _build(path, out, None, monkeypatch) == 0
    assert verify_database(out, path).problems == ()
    assert_bitwise_equal(ref, out)
    assert not (tmp_path / "db.h5.refining").exists()


# ---------------------------------------------------------------------------------------------
# A real full disk: a small tmpfs


@pytest.fixture
def small_disk(tmp_path):
    """A 2 MB tmpfs, mounted for the test (root only), or a skip with the reason."""
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a small tmpfs needs root and mount(8)")
    where = tmp_path / f"disk-{uuid.uuid4().hex[:6]}"
    where.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(where)],
                          capture_output=True, text=True)
    if proc.returncode:
        pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.strip()[:80]}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], capture_output=True)


def _cli_build(path: Path, out: Path, fault: str | None = None):
    env = dict(os.environ)
    env.pop(faults.ENV, None)
    if fault:
        env[faults.ENV] = fault
    return subprocess.run([PY, "-m", "modal_db.cli", "build", str(path), "-o", str(out), "-q"],
                          cwd=ROOT, capture_output=True, text=True, env=env)


@pytest.mark.parametrize("k", range(4))
def test_a_real_full_disk_at_chosen_writes_stops_cleanly_and_resumes(k, reference,
                                                                     small_disk):
    path, ref, writes = reference
    n = _moments(writes, 2, seed=32)[k]
    out = small_disk / "db.h5"
    # "fill": the disk is filled just before the N-th write, which then meets it for real.
    proc = _cli_build(path, out, f"fill:write={n}")
    assert proc.returncode == 2, proc.stderr
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and "no space left on device (needs about" in err[0], err
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr
    _complete_points_match(ref, small_disk)
    for ballast in small_disk.glob("*.ballast"):
        ballast.unlink()  # space freed
    proc = _cli_build(path, out)
    assert proc.returncode == 0, proc.stderr
    assert verify_database(out, path).problems == ()
    assert_bitwise_equal(ref, out)
    assert sorted(p.name for p in small_disk.iterdir()) == ["db.h5"]


#: A file system that cannot reserve room (fallocate unsupported): HDF5 itself meets the
#: full disk, inside its flush.
NO_FALLOCATE = """
import os, sys
def unsupported(*args):
    raise OSError(95, "Operation not supported")
os.posix_fallocate = unsupported
from modal_db.cli import main
sys.exit(main(["build", sys.argv[1], "-o", sys.argv[2], "-q"]))
"""


@pytest.mark.parametrize("k", range(3))
def test_a_full_disk_met_inside_hdf5_is_one_line_and_the_file_resumes(k, reference,
                                                                      small_disk):
    path, ref, writes = reference
    n = _moments(writes, 2, seed=33)[k]
    out = small_disk / "db.h5"
    env = {key: v for key, v in os.environ.items() if key != faults.ENV}
    env[faults.ENV] = f"fill:write={n}"
    proc = subprocess.run([PY, "-c", NO_FALLOCATE, str(path), str(out)], cwd=ROOT,
                          capture_output=True, text=True, env=env)
    # Not 139: HDF5 cannot close the file, and its exit handler would crash on it.
    assert proc.returncode == 2, proc.stderr[-300:]
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and "no space left on device" in err[0], err[:3]
    _complete_points_match(ref, small_disk)
    for ballast in small_disk.glob("*.ballast"):
        ballast.unlink()
    proc = _cli_build(path, out)
    assert proc.returncode == 0, proc.stderr
    assert verify_database(out, path).problems == ()
    assert_bitwise_equal(ref, out)


# ---------------------------------------------------------------------------------------------
# A run's outputs: results, CSV, plots and page, replaced as a set


def _run_argv(scen: Path, folder: Path) -> list[str]:
    return ["run", str(scen), "-o", str(folder / "run.h5"), "--csv", str(folder / "csv"),
            "--plot", str(folder / "plots"), "--html", str(folder / "view.html"), "--fps", "10"]


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


@pytest.fixture(scope="module")
def unfold_run(tmp_path_factory):
    """The unfold with its database, run once with every output; (scenario, outputs folder,
    the run's output writes)."""
    from maneuver.cli import main as maneuver

    folder = tmp_path_factory.mktemp("outputs")
    scen = Path(shutil.copy(SCENARIOS / "l_beam_unfold.toml", folder / "unfold.toml"))
    assert main(["build", str(scen), "-q"]) == 0
    mp = pytest.MonkeyPatch()
    try:
        mp.setenv(faults.ENV, "enospc:write=1000000000")  # armed, never fires: counts
        faults.reset()
        assert maneuver(_run_argv(scen, folder / "out")) == 0
        writes = faults.seen("write")
    finally:
        mp.undo()
        faults.reset()
    return scen, folder / "out", writes


@pytest.mark.parametrize("which", ["first", "middle", "last"])
def test_a_full_disk_at_any_output_keeps_the_previous_set(which, unfold_run, monkeypatch,
                                                          capsys):
    from maneuver.cli import main as maneuver

    scen, out, writes = unfold_run
    # results, four CSVs (the point, the monitor, the two joints' reactions), three plots,
    # the page: nine files, the results file first
    assert writes == 9
    n = {"first": 1, "middle": 5, "last": writes}[which]
    before = _snapshot(out)
    assert sorted(before) == ["csv/elbow_reaction.csv", "csv/monitor.csv",
                              "csv/root_reaction.csv", "csv/tip.csv", "plots/joints.png",
                              "plots/monitor.png", "plots/outputs.png", "run.h5", "view.html"]
    monkeypatch.setenv(faults.ENV, f"enospc:write={n}")
    faults.reset()
    capsys.readouterr()
    try:
        assert maneuver(_run_argv(scen, out)) == 2
    finally:
        monkeypatch.delenv(faults.ENV)
        faults.reset()
    err = [x for x in capsys.readouterr().err.strip().splitlines()
           if not x.startswith("reused cached")]  # the run's log line, before the failure
    assert len(err) == 1 and "no space left on device" in err[0], err
    assert "the previous outputs are as they were" in err[0]
    assert _snapshot(out) == before  # every file as it was, none half written, no .partial


def test_a_real_full_disk_leaves_no_output_and_no_partial_file(unfold_run, small_disk):
    scen, _, _ = unfold_run
    # 2 MB: the results file (0.46 MB), tables and plots fit, not the page (1.6 MB) besides
    env = {k: v for k, v in os.environ.items() if k != faults.ENV}
    proc = subprocess.run([PY, "-m", "maneuver.cli"] + _run_argv(scen, small_disk / "o"),
                          cwd=ROOT, capture_output=True, text=True, env=env)
    assert proc.returncode == 2, proc.stderr
    err = [x for x in proc.stderr.strip().splitlines() if not x.startswith("reused cached")]
    assert len(err) == 1 and "view.html: no space left on device (needs about" in err[0], err
    assert not [p for p in small_disk.rglob("*") if p.is_file()]


@pytest.mark.parametrize("fmt", ["npz", "mat", "json"])
def test_an_export_on_a_full_disk_keeps_the_previous_file(fmt, reference, tmp_path,
                                                          monkeypatch, capsys):
    path, ref, _ = reference
    out = tmp_path / f"plant.{fmt}"
    argv = ["export", str(ref), str(path), "--format", fmt, "-o", str(out)]
    assert main(argv) == 0
    before = out.read_bytes()
    monkeypatch.setenv(faults.ENV, "enospc:write=1")
    faults.reset()
    capsys.readouterr()
    try:
        assert main(argv[:-1] + [str(out)]) == 2
    finally:
        monkeypatch.delenv(faults.ENV)
        faults.reset()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"plant.{fmt}: no space left on device" in err[0], err
    assert out.read_bytes() == before and sorted(tmp_path.iterdir()) == [out]


def _sweep_table(rows: int):
    """A sweep's table, made up: the test is about the files, not the numbers."""
    from maneuver.sweep import SweepResult

    d = np.linspace(2.0, 20.0, rows)
    return SweepResult(profile=("cosine",) * rows, duration=d, peak=1e-3 / d[:, None],
                       residual=1e-4 / d[:, None], settling=d[:, None] * 0.5,
                       torque=5.0 / d[:, None], rate_ratio=0.2 / d, points=("tip",),
                       joints=("elbow",), source="s.toml")


@pytest.mark.parametrize("n", [1, 2, 3])
def test_a_sweep_on_a_full_disk_keeps_its_previous_csv_h5_and_png_together(n, tmp_path,
                                                                           monkeypatch):
    from maneuver.results import write_sweep
    from modal_db.errors import StorageError

    write_sweep(tmp_path, _sweep_table(6), "first")
    before = _snapshot(tmp_path)
    assert sorted(before) == ["sweep.csv", "sweep.h5", "sweep.png"]
    monkeypatch.setenv(faults.ENV, f"enospc:write={n}")  # the csv, the h5 or the png
    faults.reset()
    try:
        with pytest.raises(StorageError) as exc:
            write_sweep(tmp_path, _sweep_table(9), "second")
    finally:
        monkeypatch.delenv(faults.ENV)
        faults.reset()
    assert "no space left on device" in str(exc.value)
    assert _snapshot(tmp_path) == before  # the old set, whole; no new file beside it
