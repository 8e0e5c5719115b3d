"""The modal database (issue 4): grid, tracking, HDF5 store, resumable parallel build, API, CLI.

Builds here use small models (well under a second of solving per point) so that the file
runs in about a minute on two cores; the kill-and-resume test spends most of its time
starting subprocesses.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import SCENARIOS, beam_table
from helpers import frame_jacobian, node_frame_ids

from modal_db import assemble, build_structure, load_scenario, system_modes
from modal_db.build import build_database
from modal_db.cli import main
from modal_db.database import (
    full_shapes,
    grid_point,
    interpolate,
    open_database,
    overlap,
    verify_database,
)
from modal_db.errors import DatabaseError
from modal_db.loads import point_map
from modal_db.modes import DENSE_LIMIT
from modal_db.reduced import node_jacobian

ROOT = SCENARIOS.parent
PY = str(ROOT / ".venv" / "bin" / "python")


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(float(v)) if isinstance(v, float) else str(v)


def to_toml(d: dict, prefix: str = "") -> str:
    """Enough of a TOML writer for scenario dicts (tables of scalars and lists)."""
    out, subs = [], []
    for k, v in d.items():
        (subs if isinstance(v, dict) else out).append((k, v))
    text = ""
    if prefix and out:
        text += f"[{prefix}]\n"
    text += "".join(f"{k} = {_toml_value(v)}\n" for k, v in out)
    for k, v in subs:
        text += "\n" + to_toml(v, f"{prefix}.{k}" if prefix else k)
    return text


def l_frame_3d(elements=6, database=None, loads=True) -> dict:
    """A 3-D (not planar) L-frame: in-plane and out-of-plane modes are decoupled by the
    symmetry plane z = 0, so their frequencies cross freely as the elbow turns."""
    d = {"base": {"type": "clamped", "planar": False},
         "bodies": {"B1": beam_table(length=1.0, elements=elements, iy=2e-6, iz=1e-6),
                    "B2": beam_table(length=1.0, elements=elements, iy=1e-6, iz=2e-6)},
         "joints": {"root": {"type": "fixed", "parent": "base", "child": "B1"},
                    "elbow": {"type": "revolute", "parent": "B1", "child": "B2",
                              "at": [1.0, 0.0, 0.0], "axis": [0.0, 0.0, 1.0],
                              "angle_deg": 0.0}},
         "points": {"tip": {"body": "B2", "at": [1.0, 0.0, 0.0]}}}
    if loads:
        d["loads"] = {"push": {"point": "tip", "direction": [0.0, 1.0, 1.0],
                               "profile": {"type": "step"}}}
    if database:
        d["database"] = database
    return d


def write(tmp_path: Path, d: dict, name="s.toml") -> Path:
    p = tmp_path / name
    p.write_text(to_toml(d))
    return p


def datasets(path: Path) -> dict[str, np.ndarray]:
    """Every dataset except provenance (solve times are not reproducible by nature)."""
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda n, o: out.__setitem__(n, o[()])
                     if isinstance(o, h5py.Dataset) and not n.startswith("provenance")
                     else None)
    return out


def assert_bitwise_equal(a: Path, b: Path) -> None:
    da, db = datasets(a), datasets(b)
    assert sorted(da) == sorted(db)
    for k in da:
        assert da[k].dtype == db[k].dtype and da[k].shape == db[k].shape, k
        if da[k].dtype == object:  # variable-length strings: compare the values
            assert da[k].tolist() == db[k].tolist(), f"{k} differs"
        else:
            assert da[k].tobytes() == db[k].tobytes(), f"{k} differs"


@pytest.fixture(scope="module")
def unfold_db(tmp_path_factory) -> Path:
    """The shipped unfold built by a pool of two (the other content tests build in this
    process, the default for their sizes: a pool's start costs ~1.5 s of CPU a build), the
    pool build that test_small_build_in_process_equals_process_pool compares with."""
    out = tmp_path_factory.mktemp("db") / "unfold.h5"
    build_database(SCENARIOS / "l_beam_unfold.toml", out, workers=2, progress=False)
    return out


# ---------------------------------------------------------------------------------------------
# Content


def test_one_point_grid_equals_modal_db_modes(tmp_path, capsys):
    path = write(tmp_path, l_frame_3d(database={
        "modes": 5, "guard": 1, "full_shapes": True,
        "joints": {"elbow": {"values_deg": [35.0]}}}))
    out = tmp_path / "one.h5"
    assert main(["build", str(path), "-o", str(out), "-q"]) == 0
    assert main(["modes", str(path), "--at", "elbow=35", "--count", "5", "--json"]) == 0
    text = capsys.readouterr().out
    ref = __import__("json").loads(text[text.index("{"):])["frequencies_hz"]
    db = open_database(out, path)
    mp = grid_point(db, 0)
    # Same solver path (dense, n < DENSE_LIMIT) on the same matrices: agreement to round-off;
    # 1e-10 leaves room for the Rayleigh-quotient recomputation.
    assert np.allclose(mp.frequencies_hz, ref, rtol=1e-10)
    scen = load_scenario(path)
    st = build_structure(scen)
    asm = assemble(st, np.radians([35.0]))
    assert asm.n < DENSE_LIMIT
    ms = system_modes(asm, 5)
    phi = full_shapes(db, 0)
    # Shapes equal up to the tracked sign; 1e-8 relative: normalised-vector round-off.
    s = np.sign(np.sum(phi * ms.shapes, axis=0))
    assert np.allclose(phi, ms.shapes * s, atol=1e-8 * np.abs(ms.shapes).max())
    assert np.allclose(mp.point_maps[0], point_map(st, asm, "tip") @ (ms.shapes * s),
                       atol=1e-8 * np.abs(mp.point_maps).max())


def test_node_jacobian_matches_pinocchio_frame_jacobians():
    scen = load_scenario(SCENARIOS / "two_link_arm.toml")
    st = build_structure(scen)
    q = np.radians([30.0, -50.0])
    J = node_jacobian(st, q).reshape(-1, 6, 2)
    fids = node_frame_ids(st)
    for i in (0, 5, len(fids) // 2, len(fids) - 1):
        # Same kinematics through two Pinocchio routes: agreement to round-off (1e-12 m/rad).
        assert np.allclose(J[i], frame_jacobian(st.tree, q, int(fids[i])), atol=1e-12)


def test_rigid_influence_is_the_modal_inertia_of_the_joint_motion(unfold_db):
    # For a joint motion the inertial load is -T^T M_full J qdd. Its modal projection, summed
    # as Gamma^2 over *all* modes, would be the rotational inertia of B2 about the elbow; with
    # 8 of 48 modes it is a lower bound, and B2's rigid inertia about the elbow bounds it.
    db = open_database(unfold_db)
    g = db.data["rigid_influence"][:, :, 0]  # (P, k)
    I_elbow = 3.75 * 3.5 * 10.0**3 / 3.0 + 3.75 * 1.0 * 10.0  # rho A L^3/3 + rho Iz L
    assert np.all(np.sum(g**2, axis=1) <= I_elbow * (1 + 1e-9))
    assert np.all(np.sum(g**2, axis=1) > 0.5 * I_elbow)  # the first modes carry most of it


def test_signs_continuous_and_identities_kept(unfold_db):
    db = open_database(unfold_db)
    for e, (a, b) in enumerate(db.edges):
        C = overlap(db, int(a), int(b))
        # Tracked, signed overlaps: each identity's overlap with itself is positive...
        assert np.all(np.diag(C) > 0), (e, np.diag(C))
    # ... and the tip motion of each mode changes smoothly: no jump larger than the largest
    # entry over the grid between 5-degree neighbours (a sign flip would be a jump of 2x).
    tip = db.data["point_maps"][:, 0, :2, :]  # (P, 2, k)
    jumps = np.abs(np.diff(tip, axis=0)).max(axis=(0, 1))
    assert np.all(jumps < np.abs(tip).max(axis=(0, 1)))


def test_constructed_crossing_keeps_identity(tmp_path):
    # Between elbow 150 and 180 deg the 2nd in-plane and the 1st out-of-plane bending modes of
    # this frame exchange order (a true crossing: the symmetry plane decouples them).
    path = write(tmp_path, l_frame_3d(database={
        "modes": 4, "guard": 2, "full_shapes": True,
        "joints": {"elbow": {"from_deg": 150.0, "to_deg": 180.0, "step_deg": 2.5}}}))
    out = tmp_path / "cross.h5"
    build_database(path, out, progress=False)
    db = open_database(out, path)
    st = build_structure(load_scenario(path))
    frac = []
    for p in range(len(db.q)):
        asm = assemble(st, db.q[p])
        full = (asm.T @ full_shapes(db, p)).reshape(-1, 6, db.modes)
        frac.append((full[:, 2:5] ** 2).sum(axis=(0, 1)) / (full**2).sum(axis=(0, 1)))
    frac = np.array(frac)  # out-of-plane energy-like fraction, (P, k)
    # Decoupled families: each shape is 0 or 1 out of plane to round-off (1e-6 is loose).
    assert np.all((frac < 1e-6) | (frac > 1 - 1e-6))
    # Each tracked identity stays in its family over the whole grid.
    assert np.all((frac > 0.5) == (frac[0] > 0.5))
    f = db.data["omega"]
    order_flips = [(t, u) for t in range(db.modes) for u in range(t + 1, db.modes)
                   if np.any(np.sign(f[:, t] - f[:, u]) != np.sign(f[0, t] - f[0, u]))]
    assert order_flips, "the constructed grid must contain a crossing"
    with h5py.File(out) as fh:
        kinds = [e["kind"].decode() for e in fh["tracking/events"][()]]
    assert "crossing" in kinds


def test_interpolation_hits_grid_points_and_stays_between(unfold_db):
    db = open_database(unfold_db)
    for p in (0, 7, 18):
        mp = interpolate(db, db.q[p])
        # At a node the weights are (1, 0): exact up to sqrt(omega^2) round-off.
        assert np.allclose(mp.omega, db.data["omega"][p], rtol=1e-14)
    mid = interpolate(db, 0.5 * (db.q[3] + db.q[4]))
    lo = np.minimum(db.data["omega"][3], db.data["omega"][4])
    hi = np.maximum(db.data["omega"][3], db.data["omega"][4])
    assert np.all((mid.omega >= lo) & (mid.omega <= hi))
    with pytest.raises(DatabaseError, match="elbow within the grid"):
        interpolate(db, np.radians([93.0]))


def test_two_joint_grid(tmp_path):
    out = tmp_path / "arm.h5"
    r = build_database(SCENARIOS / "two_link_arm.toml", out, progress=False)
    assert r.complete and r.computed == 4 * 13  # shoulder every 30 deg, elbow every 10
    db = open_database(out, SCENARIOS / "two_link_arm.toml")
    assert db.shape == (4, 13)
    # Turning the shoulder turns the whole arm rigidly about the clamped base: the modes do
    # not change (frequencies to solver round-off, 1e-9), and in body axes the neighbour
    # overlaps along the shoulder axis are the identity (MAC 1 to 1e-9).
    f = db.data["omega"].reshape(4, 13, -1)
    assert np.allclose(f, f[:1], rtol=1e-9)
    with h5py.File(out) as fh:
        axis = fh["grid/edge_axis"][()]
    assert np.allclose(db.edge_mac[axis == 0], 1.0, atol=1e-9)


# ---------------------------------------------------------------------------------------------
# Files: integrity, provenance, refusal


def test_verify_ok_then_flipped_byte_reported(unfold_db, tmp_path, capsys):
    assert main(["verify", str(unfold_db), str(SCENARIOS / "l_beam_unfold.toml")]) == 0
    bad = tmp_path / "flipped.h5"
    bad.write_bytes(unfold_db.read_bytes())
    with h5py.File(bad, "r") as f:
        off = f["points/omega"].id.get_chunk_info(5).byte_offset
    with open(bad, "r+b") as fh:
        fh.seek(off + 3)
        b = fh.read(1)
        fh.seek(off + 3)
        fh.write(bytes([b[0] ^ 0x40]))
    capsys.readouterr()
    assert main(["verify", str(bad)]) == 1
    err = capsys.readouterr().err
    assert "checksum failure in /points/omega" in err


def test_other_structure_refused_by_verify_and_api(unfold_db, tmp_path, capsys):
    other = SCENARIOS / "two_link_arm.toml"
    assert main(["verify", str(unfold_db), str(other)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "another structure" in err
    with pytest.raises(DatabaseError, match="another structure"):
        open_database(unfold_db, other)
    # Moving the scenario or editing its comments and grid does not change the structure.
    text = (SCENARIOS / "l_beam_unfold.toml").read_text()
    moved = tmp_path / "elsewhere.toml"
    moved.write_text("# a comment\n" + text.replace("step_deg = 5.0", "step_deg = 10.0"))
    assert verify_database(unfold_db, moved).problems == ()
    # A stiffer B2 is another structure.
    stiff = tmp_path / "stiff.toml"
    stiff.write_text(text.replace("youngs_modulus = 2.0e5", "youngs_modulus = 2.1e5"))
    with pytest.raises(DatabaseError, match="another structure"):
        verify_database(unfold_db, stiff)


def test_info_lists_tracked_modes_and_provenance(unfold_db, capsys):
    assert main(["info", str(unfold_db), "--json"]) == 0
    info = __import__("json").loads(capsys.readouterr().out)
    assert info["points"] == 19 and info["points_complete"] == 19
    assert info["grid"][0]["joint"] == "elbow"
    assert len(info["tracked"]) == 8 and sum(t["guard"] for t in info["tracked"]) == 2
    # Mode 1's range over the grid: its ends are independent cold solves at 0 and 90 deg
    # (dense eigh; to round-off); at 90 deg it is the paper's 0.67 Hz (Table 2, two digits).
    scen = load_scenario(SCENARIOS / "l_beam_unfold.toml")
    st = build_structure(scen)
    ends = [system_modes(assemble(st, np.radians([d])), 1).frequencies_hz[0] for d in (0, 90)]
    assert info["tracked"][0]["min_hz"] == pytest.approx(min(ends), rel=1e-9)
    assert info["tracked"][0]["max_hz"] == pytest.approx(max(ends), rel=1e-9)
    assert ends[1] == pytest.approx(0.67, abs=0.005)
    assert info["provenance"]["host"]
    assert main(["info", str(unfold_db)]) == 0
    out = capsys.readouterr().out
    assert "veering" in out


def test_info_reports_the_stored_residuals(unfold_db, tmp_path, capsys):
    # The worst per-mode residual, where it is and how it stands to its threshold, read
    # back as stored (h5py, not the package's reader). The unfold (48 DOF) is solved dense,
    # so every point is cold.
    import shutil

    import h5py

    from modal_db.modes import RESIDUAL_TOL

    with h5py.File(unfold_db) as f:
        res = f["points/residual"][()]
        q = np.degrees(f["grid/q"][()][:, 0])
    p, k = np.unravel_index(np.argmax(res), res.shape)
    assert main(["info", str(unfold_db), "--json"]) == 0
    r = __import__("json").loads(capsys.readouterr().out)["residuals"]
    assert r["per_mode"] and r["pairs"] == res.size
    assert r["worst"] == res.max() and r["pair"] == k + 1 and r["at_deg"] == [q[p]]
    assert r["cold_worst"] == res.max() and r["warm_worst"] is None
    assert r["worst"] <= RESIDUAL_TOL and r["worst_of_threshold"] == res.max() / RESIDUAL_TOL
    assert r["floor_limited"] == 0
    assert main(["info", str(unfold_db)]) == 0
    assert f"per-mode relative residuals: worst {res.max():.1e}" in capsys.readouterr().out
    # A model-version-2 file holds the normwise backward error only: said so (`info` of a
    # complete one stops at the model version, which open_database refuses).
    from modal_db.store import residual_summary

    old = tmp_path / "old.db.h5"
    shutil.copy(unfold_db, old)
    with h5py.File(old, "a") as f:
        f.attrs["model_version"] = 2
        del f["points/residual_floor"]
    assert residual_summary(old) == {"per_mode": False, "normwise_worst": res.max()}


def test_plot(unfold_db, tmp_path):
    png = tmp_path / "f.png"
    assert main(["plot", str(unfold_db), "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


BAD_GRIDS = [
    ("outside limits", {"from_deg": 90.0, "to_deg": 120.0, "step_deg": 10.0},
     "database.joints.elbow", "limits"),
    ("empty range", {"from_deg": 30.0, "to_deg": 30.0, "step_deg": 5.0},
     "database.joints.elbow.to_deg", "empty"),
    ("empty list", {"values_deg": []}, "database.joints.elbow.values_deg", "non-empty"),
    ("step does not divide", {"from_deg": 0.0, "to_deg": 10.0, "step_deg": 3.0},
     "database.joints.elbow.step_deg", "divides"),
]


@pytest.mark.parametrize("name, axis, field, word", BAD_GRIDS, ids=[b[0] for b in BAD_GRIDS])
def test_bad_grid_one_line_exit_2(tmp_path, capsys, name, axis, field, word):
    d = l_frame_3d(database={"joints": {"elbow": axis}})
    d["joints"]["elbow"]["limits_deg"] = [-10.0, 100.0]
    path = write(tmp_path, d)
    assert main(["build", str(path), "-o", str(tmp_path / "x.h5"), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and field in err and word in err
    assert not (tmp_path / "x.h5").exists()


def test_bad_files_one_line_exit_2(unfold_db, tmp_path, capsys):
    junk = tmp_path / "junk.h5"
    junk.write_text("not an HDF5 file\n")
    old = tmp_path / "old.h5"
    old.write_bytes(unfold_db.read_bytes())
    with h5py.File(old, "r+") as f:
        f.attrs["schema_version"] = 0
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.create_dataset("x", data=np.zeros(3))
    for args, words in ((["info", str(junk)], "HDF5"), (["verify", str(old)], "schema version"),
                        (["plot", str(other), "-o", str(tmp_path / "p.png")], "format"),
                        (["info", str(tmp_path / "missing.h5")], "existing")):
        assert main(args) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and words in err, err
    proc = subprocess.run([PY, "-m", "modal_db.cli", "info", str(junk)], capture_output=True,
                          text=True, cwd=ROOT)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr


# ---------------------------------------------------------------------------------------------
# Build: kill and resume, schedulers


def _warm_scenario(tmp_path) -> Path:
    # 30 elements per beam: n > DENSE_LIMIT, so the sparse cold solve and the warm starts are
    # exercised; chains of 3 points along a 121-point grid (the solving must outlast the
    # start-up for the kills to land mid-build).
    return write(tmp_path, l_frame_3d(elements=30, database={
        "modes": 6, "guard": 2, "warm_chain": 3, "compression": 4,
        "joints": {"elbow": {"from_deg": 0.0, "to_deg": 120.0, "step_deg": 1.0}}}))


#: Kinds of moment a kill is placed at (modal_db.faults): after a point is on disk, between
#: a point's data and its flag, after an overlap, just before any write.
KILL_EVENTS = ("after-point", "before-flag", "after-edge", "write")


def build_killed_at(scenario: Path, out: Path, fault: str) -> subprocess.CompletedProcess:
    """``modal-db build --workers 2`` with ``FLEXSLEW_FAULT=fault``, in its own process group
    (the injected kill takes the writer and its workers at once)."""
    env = {k: v for k, v in os.environ.items() if k != "FLEXSLEW_FAULT"}
    env["FLEXSLEW_FAULT"] = fault
    return subprocess.run([PY, "-m", "modal_db.cli", "build", str(scenario), "-o", str(out),
                           "--workers", "2", "-q"], cwd=ROOT, capture_output=True, text=True,
                          env=env, start_new_session=True)


def assert_complete_points_equal(ref: Path, files) -> int:
    """Every point flagged complete in each existing file equals the reference's point at
    the same configuration, bit for bit (solve times excepted); returns how many."""
    with h5py.File(ref) as f:
        q_ref = f["grid/q"][()]
        data = {k: v[()] for k, v in f["points"].items() if k != "complete"}
    n = 0
    for path in files:
        if not Path(path).exists():
            continue
        with h5py.File(path) as g:  # readable, whatever the moment of the kill
            q = g["grid/q"][()]
            for p in np.nonzero(g["points/complete"][()])[0]:
                r = int(np.nonzero((q_ref == q[p]).all(axis=1))[0][0])
                for k, v in data.items():
                    assert g["points"][k][p].tobytes() == v[r].tobytes(), (path, p, k)
                n += 1
    return n


def test_killed_at_chosen_moments_then_resumed_is_bitwise_equal(tmp_path):
    path = _warm_scenario(tmp_path)
    assert assemble(build_structure(load_scenario(path)), np.zeros(1)).n > DENSE_LIMIT
    ref = tmp_path / "ref.h5"
    out = tmp_path / "killed.h5"
    proc = subprocess.run([PY, "-m", "modal_db.cli", "build", str(path), "-o", str(ref),
                           "--workers", "2", "-q"], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "warm starts 0/" not in proc.stdout, "the test must exercise warm starts"
    rng = random.Random(4)  # fixed seed: the moments differ from kill to kill, and repeat
    for k in range(8):
        event = KILL_EVENTS[k % len(KILL_EVENTS)]
        # Each run stops within its first 20 points (40 writes) of 121: always mid-build.
        n = rng.randint(1, 40 if event == "write" else 20)
        proc = build_killed_at(path, out, f"kill:{event}={n}")
        assert proc.returncode == -signal.SIGKILL, (event, n, proc.stderr)
        with h5py.File(out, "r") as f:
            done = f["points/complete"][()]
        assert 0 < done.sum() < done.size, (event, n)
        assert assert_complete_points_equal(ref, [out]) == done.sum()
    proc = subprocess.run([PY, "-m", "modal_db.cli", "build", str(path), "-o", str(out),
                           "--workers", "2", "-q"], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert verify_database(out, path).problems == ()
    assert_bitwise_equal(ref, out)


def test_dask_local_cluster_equals_process_pool(tmp_path):
    distributed = pytest.importorskip("distributed")
    path = _warm_scenario(tmp_path)
    pool = tmp_path / "pool.h5"
    build_database(path, pool, workers=2, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        dask = tmp_path / "dask.h5"
        build_database(path, dask, scheduler=cluster.scheduler_address, progress=False)
    assert_bitwise_equal(pool, dask)


def test_small_build_in_process_equals_process_pool(tmp_path, unfold_db):
    # The unfold is small enough (18 nodes x 19 points) to be built without a pool by
    # default; the datasets must be those of a pool build, bit for bit (the module's, built
    # by two workers).
    from modal_db.build import IN_PROCESS_WORK, _small
    scen = load_scenario(SCENARIOS / "l_beam_unfold.toml")
    assert _small(scen, scen.database) and 18 * 19 <= IN_PROCESS_WORK
    here = tmp_path / "here.h5"
    build_database(scen.path, here, progress=False)
    assert_bitwise_equal(unfold_db, here)


def test_rerun_computes_nothing_and_other_grid_is_refused(unfold_db, tmp_path, capsys):
    r = build_database(SCENARIOS / "l_beam_unfold.toml", unfold_db, workers=1, progress=False)
    assert r.computed == 0 and r.already == 19 and r.complete
    text = (SCENARIOS / "l_beam_unfold.toml").read_text()
    p = tmp_path / "coarse.toml"
    p.write_text(text.replace("step_deg = 5.0", "step_deg = 10.0"))
    assert main(["build", str(p), "-o", str(unfold_db), "-q"]) == 2
    assert "another grid" in capsys.readouterr().err


def test_midedge_modal_mass_against_the_interpolated_shapes(tmp_path, capsys):
    """`modal-db info`'s mid-edge modal mass of plain multilinear interpolation, from the
    stored overlaps alone, against the node shapes blended by hand (no correction) and
    weighed by the mass matrix assembled at each mid-edge angle (u = T^+ Phi,
    u^T M(q_mid) u). On the unfold the modes veer near both ends of the grid: 6.1 % of mode
    6's mass is lost halfway between 85 and 90 deg, 2.9 % of mode 3's between 0 and 5 deg.
    The node shapes are blended in the base frame, which costs a turning body another
    cos^2(2.5 deg) = 0.19 % of its share: the bound, 0.2 points, is that floor. The
    orthonormal interpolation (``[slew] basis = "orthonormal"``, the Gram correction) gives
    those modes their unit mass back, to the same floor."""
    import shutil

    from modal_db.database import interpolate_node_shapes, locate, midedge_modal_mass, node_shapes
    path = tmp_path / "unfold.toml"
    shutil.copy(SCENARIOS / "l_beam_unfold.toml", path)
    build_database(path, tmp_path / "unfold.db.h5", progress=False)
    scen = load_scenario(path)
    db = open_database(tmp_path / "unfold.db.h5", scen)
    st = build_structure(scen)
    predicted = midedge_modal_mass(db)
    shapes = node_shapes(db)
    worst = np.unravel_index(np.argsort(predicted, axis=None)[:2], predicted.shape)
    for e, k in zip(*worst):
        a, b = db.edges[e]
        qm = 0.5 * (db.q[a] + db.q[b])
        asm = assemble(st, qm)
        corners, w = locate(db, qm)
        for phi, expected in ((np.tensordot(w, shapes[corners], axes=1), predicted[e, k]),
                              (interpolate_node_shapes(db, shapes, qm, True), 1.0)):
            u = np.linalg.lstsq(asm.T.toarray(), phi.reshape(-1, db.modes), rcond=None)[0]
            assert abs((u.T @ (asm.M @ u))[k, k] - expected) <= 2e-3
    assert predicted.min() < 0.95  # the veering is there to be seen
    assert main(["info", str(tmp_path / "unfold.db.h5")]) == 0
    assert f"{predicted.min():.4f} (mode 6" in capsys.readouterr().out


def _grid(*axes):
    """The part of a Database that the cell and stencil locators read."""
    from types import SimpleNamespace
    axes = tuple(np.asarray(a, float) for a in axes)
    return SimpleNamespace(axes=axes, joints=tuple(f"j{d}" for d in range(len(axes))),
                           joint_index=tuple(range(len(axes))), turns=(), path=Path("grid"),
                           shape=tuple(len(a) for a in axes))


def test_cubic_stencil_closed_forms():
    # modal_db.database.stencil_many: the three-point slopes are exact for a quadratic and
    # the Hermite cubic with exact slopes reproduces it, so on uneven axes of 5 and 3 points
    # every quadratic of the two angles (cross term included) is reproduced to round-off;
    # on an axis of 2 points a linear function is. On an even grid, mid-cell inside, the
    # weights are Catmull-Rom's (-1, 9, 9, -1) / 16. The weights always sum to 1.
    from modal_db.database import stencil_many
    rng = np.random.default_rng(3)
    g = _grid([0.0, 0.1, 0.35, 0.4, 0.9], [-0.2, 0.3, 0.45])
    q = np.column_stack([rng.uniform(0.0, 0.9, 300), rng.uniform(-0.2, 0.45, 300)])
    corners, w = stencil_many(g, q)
    P = np.array(np.meshgrid(*g.axes, indexing="ij")).reshape(2, -1).T  # grid points, C order

    def f(x):
        return 1.0 + 2.0 * x[:, 0] - 3.0 * x[:, 1] + 0.7 * x[:, 0] ** 2 - x[:, 1] ** 2 \
            + 1.3 * x[:, 0] * x[:, 1]
    assert np.abs((w * f(P)[corners]).sum(axis=1) - f(q)).max() < 1e-13
    assert np.abs(w.sum(axis=1) - 1.0).max() < 1e-14
    g2 = _grid([0.0, 1.0])
    x = rng.uniform(0.0, 1.0, (50, 1))
    c2, w2 = stencil_many(g2, x)
    assert np.abs((w2 * (4.0 - 2.5 * g2.axes[0])[c2]).sum(axis=1) - (4.0 - 2.5 * x[:, 0])).max() \
        < 1e-14
    even = _grid(np.arange(6.0))
    c3, w3 = stencil_many(even, np.array([[2.5]]))
    assert list(c3[0]) == [1, 2, 3, 4]
    assert np.abs(w3[0] - np.array([-1.0, 9.0, 9.0, -1.0]) / 16).max() < 1e-15
