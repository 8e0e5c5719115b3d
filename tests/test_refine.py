"""Local grid refinement ([database.refine], modal_db.refine) of the modal database.

Independent references: the flagging rules on hand-made overlaps and frequencies; the
frequencies of the refined unfold database against ``system_modes`` solved afresh at every
grid angle (which also decides, independently, which intervals must be flagged); and, on a
warm-started sparse model, bitwise equality with an uninterrupted build and with the unrefined
build at the points they share.
"""

from __future__ import annotations

import math
import random
import signal
import subprocess

import h5py
import numpy as np
import pytest
from conftest import SCENARIOS
from test_database import (
    PY,
    ROOT,
    assert_bitwise_equal,
    assert_complete_points_equal,
    build_killed_at,
    datasets,
    l_frame_3d,
    write,
)

from modal_db import assemble, build_structure, load_scenario, system_modes
from modal_db.build import build_database
from modal_db.cli import main
from modal_db.database import database_info, interpolate, open_database, verify_database
from modal_db.grid import DatabaseSpec, RefineSpec, TrackingSpec, grid_edges
from modal_db.reduced import body_frame_shapes
from modal_db.refine import flagged_intervals, level_maps, refine_axes


def spec_1d(deg, modes=3, guard=1, **refine) -> DatabaseSpec:
    return DatabaseSpec(joints=("j",), axes=(np.radians(deg),), q_fixed=np.zeros(1),
                        modes=modes, guard=guard, full_shapes=False, precision="float64",
                        compression=0, node_shapes=False, warm_start=True, warm_chain=8,
                        tracking=TrackingSpec(), refine=RefineSpec(**refine))


def test_flags_follow_the_mac_and_frequency_thresholds():
    spec = spec_1d([0, 10, 20, 30, 40], min_mac=0.9, max_frequency_jump=0.1)
    P, m = 5, 4
    # Modes 1 and 2 (1-based) are degenerate (1 Hz), mode 3 is 5 Hz and jumps to 6 Hz between
    # points 3 and 4 (20 %), mode 4 is a guard mode.
    omega = np.tile([1.0, 1.0, 5.0, 9.0], (P, 1)) * 2 * np.pi
    omega[4, 2] = 6.0 * 2 * np.pi
    order = np.tile(np.arange(m), (P, 1))
    edges, axis = grid_edges((P,))
    C = np.tile(np.eye(m), (len(edges), 1, 1))
    c, s = math.cos(math.pi / 4), math.sin(math.pi / 4)
    C[0, :2, :2] = [[c, -s], [s, c]]  # edge 0: the pair turns within its plane: not flagged
    C[1, 1, 1] = 0.6  # edge 1: mode 2 changes shape (pair MAC (1 + 0.36) / 2 = 0.68)
    C[2, 3, 3] = 0.0  # edge 2: only the guard mode changes: not flagged
    got = flagged_intervals(spec, omega, order, C, edges, axis)
    assert [(iv.axis, round(math.degrees(iv.lo)), round(math.degrees(iv.hi))) for iv in got] \
        == [(0, 10, 20), (0, 30, 40)]
    assert got[0].modes == (1, 2) and got[0].min_mac == pytest.approx(0.68)
    assert got[1].modes == (3,) and got[1].max_jump == pytest.approx(0.2)


def test_degenerate_pair_cut_by_the_guard_boundary_is_judged_as_a_pair():
    spec = spec_1d([0, 10, 20], modes=1, guard=1, min_mac=0.9)
    omega = np.tile([1.0, 1.0], (3, 1)) * 2 * np.pi  # one tracked mode, its twin a guard
    edges, axis = grid_edges((3,))
    c, s = math.cos(math.pi / 4), math.sin(math.pi / 4)
    C = np.tile(np.array([[c, -s], [s, c]]), (2, 1, 1))  # the pair turns 45 deg per edge
    assert flagged_intervals(spec, omega, np.tile([0, 1], (3, 1)), C, edges, axis) == []


def test_refine_axes_bisects_down_to_the_minimum_step():
    spec = spec_1d([0.0, 10.0, 11.5], min_step_deg=1.0)
    edges, axis = grid_edges((3,))
    P = 3
    omega = np.tile([1.0, 2.0, 3.0, 4.0], (P, 1))
    omega[1:] *= 1.5  # both intervals jump by 50 %
    omega[2] *= 1.5
    flagged = flagged_intervals(spec, omega, np.tile(np.arange(4), (P, 1)),
                                np.tile(np.eye(4), (2, 1, 1)), edges, axis)
    new, split, unresolved = refine_axes(spec, flagged)
    assert np.degrees(new.axes[0]) == pytest.approx([0.0, 5.0, 10.0, 11.5])
    assert len(split) == 1 and len(unresolved) == 1  # 1.5 deg / 2 < 1 deg: not split


def test_level_maps_on_a_2d_grid_against_brute_force():
    old = spec_1d([0.0, 10.0, 20.0])
    old = DatabaseSpec(**{**old.__dict__, "joints": ("a", "b"),
                          "axes": (np.radians([0.0, 10.0, 20.0]), np.radians([0.0, 5.0])),
                          "q_fixed": np.zeros(2)})
    new = DatabaseSpec(**{**old.__dict__,
                          "axes": (np.radians([0.0, 5.0, 10.0, 20.0]),
                                   np.radians([0.0, 2.5, 5.0]))})
    oe, _ = grid_edges(old.shape)
    ne, _ = grid_edges(new.shape)
    points, edges = level_maps(old, new, oe, ne)
    qo = [tuple(v) for v in np.array(np.meshgrid(*old.axes, indexing="ij")).reshape(2, -1).T]
    qn = [tuple(v) for v in np.array(np.meshgrid(*new.axes, indexing="ij")).reshape(2, -1).T]
    for p, q in enumerate(qn):
        assert points[p] == (qo.index(q) if q in qo else -1)
    old_pairs = {(qo[a], qo[b]): e for e, (a, b) in enumerate(oe)}
    for e, (a, b) in enumerate(ne):
        assert edges[e] == old_pairs.get((qn[a], qn[b]), -1)
    assert (edges >= 0).sum() == 2  # a: 10-20 at b = 0 and at b = 5 (b: 2.5 splits 0-5)


# ---------------------------------------------------------------------------------------------
# A refined build of the unfold, against independent solves


JUMP = 0.05  # relative frequency change that flags an interval


@pytest.fixture(scope="module")
def refined_unfold(tmp_path_factory):
    d = tmp_path_factory.mktemp("refine")
    text = (SCENARIOS / "l_beam_unfold.toml").read_text()
    text = text.replace("step_deg = 5.0", "step_deg = 10.0").replace(
        "[database.joints.elbow]",
        f"[database.refine]\nmin_mac = 0.01\nmax_frequency_jump = {JUMP:g}\nlevels = 2\n"
        "min_step_deg = 1.0\n\n[database.joints.elbow]")
    path = d / "unfold.toml"
    path.write_text(text)
    out = d / "unfold.h5"
    assert main(["build", str(path), "-o", str(out), "-q", "--workers", "1"]) == 0
    return path, out


def fresh_hz(path, deg) -> np.ndarray:
    """The six tracked frequencies solved afresh (the unfold has no crossings in them)."""
    st = build_structure(load_scenario(path))
    return np.array([system_modes(assemble(st, np.radians([a])), 6).frequencies_hz
                     for a in deg])


def jumps(f: np.ndarray) -> np.ndarray:
    return (np.abs(np.diff(f, axis=0)) / np.minimum(f[1:], f[:-1])).max(axis=1)


def test_refinement_inserts_points_where_the_frequencies_jump(refined_unfold, capsys):
    path, out = refined_unfold
    info = database_info(out)
    rounds = info["refinement"]["rounds"]
    base = np.arange(0.0, 91.0, 10.0)
    expect = [(a, b) for a, b, j in zip(base[:-1], base[1:], jumps(fresh_hz(path, base)))
              if j > JUMP]
    assert expect, "the test needs intervals to refine"
    got = [(iv["from_deg"], iv["to_deg"]) for iv in rounds[0]["intervals"]]
    assert np.allclose(got, expect, atol=1e-9) and len(got) == len(expect)
    db = open_database(out, path)
    deg = np.degrees(db.axes[0])
    assert len(deg) == 10 + sum(len(r["intervals"]) for r in rounds)
    f = fresh_hz(path, deg)
    assert np.abs(db.data["omega"] / (2 * np.pi) / f - 1).max() < 1e-9
    # Every interval left is within the threshold, or reported as still flagged.
    left = {(round(iv["from_deg"], 6), round(iv["to_deg"], 6))
            for iv in info["refinement"]["unresolved"]}
    for a, b, j in zip(deg[:-1], deg[1:], jumps(f)):
        assert j <= JUMP or (round(a, 6), round(b, 6)) in left
    assert verify_database(out, path).problems == ()
    assert info["refinement"]["checked"]
    # Interpolation works on the non-uniform grid: at a grid value it returns that point.
    mid = interpolate(db, np.radians([deg[1]]))
    assert mid.omega == pytest.approx(db.data["omega"][1], rel=1e-12)
    # A rerun computes nothing and says what is still flagged.
    assert main(["build", str(path), "-o", str(out), "-q", "--workers", "1"]) == 0
    said = capsys.readouterr().out
    assert "0 points computed" in said
    assert main(["info", str(out)]) == 0
    assert "refinement level 1: bisected elbow" in capsys.readouterr().out


def test_bad_refine_section_is_one_line_exit_2(tmp_path, capsys):
    text = (SCENARIOS / "l_beam_unfold.toml").read_text()
    for bad, words in (("min_mac = 1.5", "database.refine.min_mac"),
                       ("levels = 0", "database.refine.levels"),
                       ("max_frequency_jump = -1.0", "database.refine.max_frequency_jump"),
                       ("coarsen = true", "database.refine")):
        p = tmp_path / "bad.toml"
        p.write_text(text.replace("[database.joints.elbow]",
                                  f"[database.refine]\n{bad}\n\n[database.joints.elbow]"))
        assert main(["build", str(p), "-o", str(tmp_path / "x.h5"), "-q"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and words in err and str(p) in err, err


# ---------------------------------------------------------------------------------------------
# Warm-started chains: consistency with the unrefined build, kill and resume


def _sparse(tmp_path, refine: bool):
    db = {"modes": 6, "guard": 2, "warm_chain": 4,
          "joints": {"elbow": {"from_deg": 0.0, "to_deg": 120.0, "step_deg": 8.0}}}
    if refine:
        db["refine"] = {"min_mac": 0.995, "max_frequency_jump": 0.04, "levels": 2,
                        "min_step_deg": 1.0}
    return write(tmp_path, l_frame_3d(elements=30, database=db),
                 name=f"s{int(refine)}.toml")


def test_refined_build_keeps_the_unrefined_points_bit_for_bit(tmp_path):
    plain = tmp_path / "plain.h5"
    build_database(_sparse(tmp_path, False), plain, workers=2, progress=False)
    fine = tmp_path / "fine.h5"
    r = build_database(_sparse(tmp_path, True), fine, workers=2, progress=False)
    assert r.rounds and r.warm_accepted > 0, "the test needs refinement and warm starts"
    with h5py.File(plain) as a, h5py.File(fine) as b:
        pa = a["grid/q"][()][:, 0]
        pb = b["grid/q"][()][:, 0]
        rows = [int(np.nonzero(pb == v)[0][0]) for v in pa]
        for name in a["points"]:
            # equal_nan: a residual floor not needed is stored as NaN (docs/database-format.md).
            assert np.array_equal(a["points"][name][()], b["points"][name][()][rows],
                                  equal_nan=True), name


#: Where the refinement test's kills land (modal_db.faults): (event, refinement level, or None
#: for any). The base grid has 16 points; level 1 copies them and computes 15 more (31 point
#: writes, 30 overlaps): kills at counts of at most 5 each always land with work left.
REFINE_KILLS = (("after-point", 0), ("write", 0), ("after-point", 1), ("write", 1),
                ("before-flag", 1), ("after-edge", 1), ("after-point", 1))


@pytest.mark.slow
def test_refinement_killed_at_chosen_moments_then_resumed_is_bitwise_equal(tmp_path):
    path = _sparse(tmp_path, True)
    ref = tmp_path / "ref.h5"
    out = tmp_path / "killed.h5"
    refining = out.with_name(out.name + ".refining")
    proc = subprocess.run([PY, "-m", "modal_db.cli", "build", str(path), "-o", str(ref),
                           "--workers", "2", "-q"], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0 and "refinement level 1" in proc.stdout, proc.stdout
    rng = random.Random(7)
    for event, level in REFINE_KILLS:
        n = rng.randint(1, 5)
        proc = build_killed_at(path, out, f"kill:refine-level={level},{event}={n}")
        assert proc.returncode == -signal.SIGKILL, (event, level, n, proc.stderr)
        # Level 0 killed: no refined level yet; level 1 killed: FILE is the complete base
        # grid and the refined level is in progress beside it.
        assert refining.exists() == (level == 1), (event, level, n)
        if level == 1:
            assert verify_database(out, path).problems == ()
        assert assert_complete_points_equal(ref, [out, refining]) > 0
    proc = subprocess.run([PY, "-m", "modal_db.cli", "build", str(path), "-o", str(out),
                           "--workers", "2", "-q"], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert not refining.exists()
    assert verify_database(out, path).problems == ()
    assert_bitwise_equal(ref, out)
    assert sorted(datasets(ref)) == sorted(datasets(out))


def test_two_joint_grid_is_refined_along_the_axis_that_needs_it(tmp_path):
    # Turning the shoulder turns the arm rigidly about the clamped base: its modes do not
    # change, so no shoulder interval may be flagged; the elbow changes the modes.
    text = (SCENARIOS / "two_link_arm.toml").read_text()
    path = tmp_path / "arm.toml"
    path.write_text(text.replace(
        "[database.joints.shoulder]",
        "[database.refine]\nmin_mac = 0.01\nmax_frequency_jump = 0.03\nlevels = 1\n\n"
        "[database.joints.shoulder]"))
    out = tmp_path / "arm.h5"
    r = build_database(path, out, workers=2, progress=False)
    assert len(r.rounds) == 1 and r.rounds[0].intervals
    assert {iv.joint for iv in r.rounds[0].intervals} == {"elbow"}
    db = open_database(out, path)
    assert np.degrees(db.axes[0]) == pytest.approx([0.0, 30.0, 90.0 / 3 * 2, 90.0])
    elbow = np.degrees(db.axes[1])
    mids = [0.5 * (math.degrees(iv.lo) + math.degrees(iv.hi)) for iv in r.rounds[0].intervals]
    assert len(elbow) == 13 + len(mids) and all(np.isclose(elbow, m).any() for m in mids)
    st = build_structure(load_scenario(path))
    f = db.data["omega"].reshape(4, len(elbow), -1)
    for j, e in enumerate(elbow):
        fresh = system_modes(assemble(st, np.radians([45.0, e])), 4).omega
        assert np.abs(f[:, j] / fresh - 1).max() < 1e-9


def test_refined_dask_build_equals_process_pool(tmp_path):
    distributed = pytest.importorskip("distributed")
    path = _sparse(tmp_path, True)
    pool = tmp_path / "pool.h5"
    assert build_database(path, pool, workers=2, progress=False).rounds
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        dask = tmp_path / "dask.h5"
        build_database(path, dask, scheduler=cluster.scheduler_address, progress=False)
    assert_bitwise_equal(pool, dask)


def test_every_overlap_agrees_with_the_stored_shapes_after_refinement(tmp_path):
    # Independent of the build's bookkeeping: recompute each edge's overlap from the full
    # shapes stored at its two ends (C = X_a^T M_body X_b in body axes) and compare with the
    # stored one. An overlap made from a recomputed shape that differs from the stored data
    # (e.g. a point warm-started differently) would show here. 1e-9: the overlaps are O(1)
    # inner products of shapes that are equal to round-off.
    path = _sparse(tmp_path, True)
    text = path.read_text().replace('warm_chain = 4', 'warm_chain = 4\nfull_shapes = true')
    path.write_text(text)
    out = tmp_path / "fine.h5"
    assert build_database(path, out, workers=2, progress=False).rounds
    st = build_structure(load_scenario(path))
    with h5py.File(out) as f:
        q, edges = f["grid/q"][()], f["grid/edges"][()]
        shapes, ov = f["points/shapes"][()], f["edges/overlap"][()]
    body = {}
    for p in range(len(q)):
        body[p] = body_frame_shapes(st, assemble(st, q[p]), shapes[p])
    worst = max(float(np.abs(body[a][1].T @ body[b][0] - ov[e]).max())
                for e, (a, b) in enumerate(edges))
    assert worst < 1e-9, worst


def test_a_stale_refining_file_of_other_loads_is_not_reused(tmp_path):
    path = _sparse(tmp_path, True)
    out = tmp_path / "db.h5"
    refining = out.with_name(out.name + ".refining")
    proc = build_killed_at(path, out, "kill:refine-level=1,after-point=20")
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    assert refining.exists(), "the kill must leave a refined level behind"
    out.unlink()
    path.write_text(path.read_text().replace("direction = [0.0, 1.0, 1.0]",
                                             "direction = [1.0, 0.0, 0.0]"))
    assert main(["build", str(path), "-o", str(out), "-q", "--workers", "2"]) == 0
    assert verify_database(out, path).problems == ()  # the new loads' maps, not the old


def test_a_recomputed_point_that_differs_from_the_stored_one_is_refused(tmp_path, capsys):
    path = _sparse(tmp_path, False)
    out = tmp_path / "db.h5"
    build_database(path, out, workers=1, progress=False)
    with h5py.File(out, "r+") as f:  # forget one overlap, and corrupt an end's stored data
        a = int(f["grid/edges"][3][0])
        f["edges/complete"][3] = 0
        f["points/point_maps"][a] = -f["points/point_maps"][a]
    assert main(["build", str(path), "-o", str(out), "-q", "--workers", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"point {a} recomputed" in err, err


def test_points_are_not_added_to_a_file_another_version_started(tmp_path, capsys):
    path = _sparse(tmp_path, False)
    out = tmp_path / "db.h5"
    build_database(path, out, workers=1, progress=False)
    with h5py.File(out, "r+") as f:
        f.attrs["software_version"] = "0.1.0"
        f["points/complete"][5] = 0
        before = f["points/omega"][()]
    assert main(["build", str(path), "-o", str(out), "-q", "--workers", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "from modal-db 0.1.0" in err, err
    with h5py.File(out) as f:  # nothing written
        assert np.array_equal(f["points/omega"][()], before)
