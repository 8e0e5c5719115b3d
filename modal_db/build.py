"""Building a modal database: parallel over grid points, resumable, reproducible bit for bit.

Work units are **chains**: runs of at most ``warm_chain`` consecutive points along the grid's
last axis (:func:`modal_db.grid.chains`). A chain's first two points are solved cold
(shift-invert Lanczos from a fixed starting vector); each next point is warm-started from the
two points before it (:mod:`modal_db.warm`), falling back to a cold solve when the per-mode
residuals (:func:`modal_db.modes.pair_residuals`) do not pass. Why chains: a warm start
that took whichever neighbour happened to be finished would make the stored numbers depend
on completion order, and a resumed or Dask build would then differ from an uninterrupted one
in the last bits. A chain depends only on the grid and ``warm_chain``, never on the number
of workers or on timing. Tracking and sign alignment are a post-pass over the completed file
(:mod:`modal_db.tracking`), also independent of order. Worker processes run single-threaded
BLAS (so that reductions are summed in the same order everywhere; Dask's nanny does the same
by default).

One process, the caller, writes the file (:mod:`modal_db.store`): each point as soon as its
chain returns, then each grid edge's overlap ``C = X_a^T M_body X_b`` (shapes in body-attached
axes, :func:`modal_db.reduced.body_frame_shapes`) as soon as both ends are in memory. A
SIGKILL loses at most the chains in flight. On resume, the chains holding a missing point,
or an end of a missing edge, are recomputed from their first point (the shapes are not kept
in the file unless asked for); completed points are not rewritten.

Local refinement (``[database.refine]``, :mod:`modal_db.refine`) builds each finer level as
``FILE.refining`` with the same machinery: the coarser level's points and overlaps are
copied in, and the points that a new edge needs are recomputed. Chains run over the base
grid's values only (inserted values are solved alone), so a recomputed point is bitwise the
point that was copied, and every overlap agrees with the data stored at its ends.
"""

from __future__ import annotations

import concurrent.futures as cf
import importlib
import json
import multiprocessing as mp
import os
import platform
import signal
import socket
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from . import __version__, faults
from .assembly import assemble
from .errors import DatabaseError, ScenarioError
from .grid import DatabaseSpec, chains, database_spec, grid_edges, grid_points
from .inertial import inertial_maps
from .reduced import body_frame_shapes, point_data
from .refine import Interval, flagged_intervals, level_maps, refine_axes
from .scenario import load_scenario
from .second_order import path_elements, second_order_maps
from .section_forces import modal_section_forces, static_section_forces
from .specs import Scenario
from .store import (
    MODEL_VERSION,
    Layout,
    check_structure,
    copy_level,
    create,
    finalize,
    loads_hash,
    open_file,
    rewrite,
    spec_from_json,
    spec_to_json,
    structure_hash,
    write_edge,
    write_point,
)
from .structure import build_structure
from .tracking import track
from .warm import chain_step

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@dataclass(frozen=True)
class RefineRound:
    """One round of local refinement: the level it made and the intervals it bisected."""

    level: int
    intervals: tuple[Interval, ...]


@dataclass(frozen=True)
class BuildReport:
    """What a build did: points computed now (over every level), points already in the file
    when it started, warm starts accepted out of tried, wall time (s), whether the database is
    complete, the refinement rounds run now, and the intervals still flagged at the end."""

    path: Path
    computed: int
    already: int
    warm_accepted: int
    warm_tried: int
    seconds: float
    complete: bool
    rounds: tuple[RefineRound, ...] = ()
    unresolved: tuple[Interval, ...] = ()


def default_output(scenario_path: str | Path) -> Path:
    """``<scenario>.db.h5`` next to the scenario file."""
    p = Path(scenario_path)
    return p.with_name(p.stem + ".db.h5")


# ---------------------------------------------------------------------------------------------
# Worker side (must be importable and picklable: runs in pool processes or Dask workers)


#: Structures by structure hash: the build's own, put here by :func:`build_database` so
#: that chains solved in its process use it; a worker process builds each once.
_STRUCTURES: dict = {}


def _structure(key: str, scen):
    # Workers get the validated scenario itself (plain data, pickled), not a file to read
    # again: one parse per build, and a scenario made in code builds what it says.
    if key not in _STRUCTURES:
        _STRUCTURES.clear()  # one build's structure at a time
        _STRUCTURES[key] = build_structure(scen)
    return _STRUCTURES[key]


def solve_chain(job: dict) -> list[dict]:
    """Solve the points of one chain in order; returns, per point, its flat index, the
    arrays to store, the body-frame shapes X and ``M_body X`` (for the overlaps), and the
    time."""
    st = _structure(job["key"], job["scen"])
    keep = job["count"]
    out = []
    link = None
    path = path_elements(st)
    for p, q in job["points"]:
        t0 = time.perf_counter()
        asm = assemble(st, np.asarray(q))
        step = chain_step(st, asm, keep, job["warm_start"], link)
        lam, V, res, warm, link = step.lam, step.shapes, step.residuals, step.warm, step.link
        omega = np.sqrt(np.maximum(lam, 0.0))
        pdata = point_data(st, asm, omega, V, res.relative, warm, job["full_shapes"],
                           job["node_shapes"])
        values = {"omega": omega, "frequency_hz": omega / (2 * np.pi),
                  "residual": res.relative, "residual_floor": res.floor,
                  "point_maps": pdata.point_maps, "load_maps": pdata.load_maps,
                  "rigid_influence": pdata.rigid_influence,
                  "velocity_influence": pdata.velocity_influence,
                  "base_influence": pdata.base_influence,
                  "base_rate_influence": pdata.base_rate_influence, "warm": np.uint8(warm)}
        maps = inertial_maps(st, asm, V, step.stiffness)
        values.update(gyro=maps.gyro, accel_stiffness=maps.accel_stiffness,
                      rate_stiffness=maps.rate_stiffness, load_stiffness=maps.load_stiffness,
                      second_order=second_order_maps(st, asm, V, path))
        if pdata.shapes is not None:
            values["shapes"] = pdata.shapes
        if pdata.node_shapes is not None:
            values["node_shapes"] = pdata.node_shapes
        if job.get("section_forces"):
            values["section_forces"] = modal_section_forces(st, asm, V)
            values["static_section_forces"] = static_section_forces(st, asm)
        X, MX = body_frame_shapes(st, asm, V)
        out.append({"p": p, "values": values, "phi": X, "mphi": MX,
                    "tried": step.tried,
                    "time": time.perf_counter() - t0})
    return out


# ---------------------------------------------------------------------------------------------
# Executors


@contextmanager
def _sigint_blocked():
    """Processes started within ignore SIGINT for their whole life; this one gets a SIGINT
    that arrives meanwhile when the block ends.

    Ctrl-C at a terminal reaches the whole process group, and a worker must not die of it
    with a traceback (or, while Python starts, a fatal error): the caller stops the
    workers itself. An ignored signal stays ignored across ``exec`` (the spawned worker's
    Python then installs no handler), whereas the signal mask does not reach the worker's
    Python (measured: a mask blocked here shows unblocked in the worker). SIGINT is blocked
    here meanwhile, so a Ctrl-C in the window waits, pending, instead of being lost.

    multiprocessing's resource tracker is started first: its start unblocks SIGINT in
    this thread (``resource_tracker.ensure_running`` blocks and then unblocks it around
    its own spawn, CPython 3.11), which inside the window left SIGINT ignored and unblocked,
    and a Ctrl-C there lost (an interrupt injected there: the build ran to its end)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    handler = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, handler)
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


#: Seconds a worker is given to end once terminated (SIGTERM), then again once killed.
JOIN_S = 10.0


@contextmanager
def _single_threaded_env():
    old = {k: os.environ.get(k) for k in _THREAD_VARS}
    os.environ.update({k: "1" for k in _THREAD_VARS})
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class _Pool:
    """Local process pool (spawned processes with single-threaded BLAS).

    The processes are spawned at once, while the environment says one thread, and each
    imports the solver in the background (``importlib.import_module``): the caller goes on
    with its own set-up meanwhile, instead of waiting for the imports.
    """

    def __init__(self, workers: int):
        self.ex = None
        try:
            # SIGINT blocked outermost: a Ctrl-C of the spawn window lands once the
            # environment is restored, never halfway through restoring it.
            with _sigint_blocked(), _single_threaded_env():
                self.ex = cf.ProcessPoolExecutor(max_workers=workers,
                                                 mp_context=mp.get_context("spawn"))
                for _ in range(workers):  # each submit spawns a process while none is idle
                    self.ex.submit(importlib.import_module, __name__)
                faults.hit("pool-start")
        except BaseException:
            # That Ctrl-C (pending until the block ends) or a failed spawn: the caller never
            # gets this pool to close, so it is stopped here.
            if self.ex is not None:
                self.close(now=True)
            raise
        self.workers = workers
        self.where = f"local process pool, {workers} workers"

    def submit(self, job):
        return self.ex.submit(solve_chain, job)

    def wait(self, fs):
        done, _ = cf.wait(fs, return_when=cf.FIRST_COMPLETED)
        return done

    def close(self, now: bool = False):
        """Shut the pool down; ``now`` (an error or Ctrl-C): without waiting for the chains
        in flight, the workers terminated, and the executor's thread joined, the workers
        killed if it is still there after JOIN_S.

        The thread is joined here, not left to the interpreter's exit: at exit, CPython
        3.11 wakes it (``concurrent.futures.process._python_exit``) without the lock that
        guards its closing of that wake-up pipe, and a thread still closing it then
        (it notices the workers' end on its own time) makes the exit print "Exception
        ignored ... OSError: [Errno 9] Bad file descriptor" after the command's one line
        (seen once under load). Joined, the pipe is closed before the exit looks at it."""
        if not now:
            self.ex.shutdown(wait=True, cancel_futures=True)
            return
        # No public call stops a running task: the executor's processes are the way.
        procs = list((getattr(self.ex, "_processes", None) or {}).values())
        thread = getattr(self.ex, "_executor_manager_thread", None)
        for p in procs:
            p.terminate()
        # A worker ended while sending a chain's result (larger than a pipe) leaves the
        # executor's thread waiting for the rest of the message; this process holds the
        # pipe's writing end too, so no end of file would come, and the thread, hence the
        # exit, would wait forever (seen under load). Closing it gives the thread its end of
        # file. Nothing in this process writes to that pipe.
        writer = getattr(getattr(self.ex, "_result_queue", None), "_writer", None)
        if writer is not None:
            writer.close()
        self.ex.shutdown(wait=False, cancel_futures=True)
        # The thread sees the workers end, fails what was in flight, joins the workers (one
        # waiter for each, not two racing for its exit status) and closes its pipes.
        if thread is not None:
            thread.join(JOIN_S)
            if thread.is_alive():  # a worker that would not end on SIGTERM
                for p in procs:
                    p.kill()
                thread.join(JOIN_S)
        for p in procs:  # already joined by the thread: returns at once
            p.join(JOIN_S)


class _Dask:
    """A Dask distributed cluster named by its scheduler address."""

    def __init__(self, address: str):
        try:
            from distributed import Client
        except ImportError:  # pragma: no cover - dependency declared in pyproject
            raise DatabaseError(address, "dask[distributed] installed for --scheduler") from None
        try:
            self.client = Client(address, timeout="10s")
        except (OSError, TimeoutError, ValueError, TypeError) as exc:  # ValueError: malformed
            raise DatabaseError(f"--scheduler {address!r}", "a reachable Dask scheduler "
                                "(tcp://HOST:PORT)", str(exc).splitlines()[0]) from None
        self.workers = max(1, len(self.client.scheduler_info()["workers"]))
        self.where = f"Dask scheduler {address}, {self.workers} workers"

    def submit(self, job):
        return self.client.submit(solve_chain, job, pure=False)

    def wait(self, fs):
        from distributed import wait
        return wait(list(fs), return_when="FIRST_COMPLETED").done

    def close(self, now: bool = False):
        self.client.close()


class _InProcess:
    """No pool: each chain solved when submitted, in this process. For builds so small that
    spawning workers (each importing the solver, ~0.5 s) costs more than the solves; the
    results are those of the pool (a chain's result depends only on the chain)."""

    workers = 1
    where = "in this process"

    def submit(self, job):
        fut = cf.Future()
        fut.set_result(solve_chain(job))
        return fut

    def wait(self, fs):
        return set(fs)

    def close(self, now: bool = False):
        pass


#: A build whose FE nodes times grid points stay below this runs in this process unless
#: workers are asked for: the unfold (18 nodes x 19 points) solves in 0.1 s, a pool's start
#: alone takes 0.5-0.7 s on two cores.
IN_PROCESS_WORK = 5000


def _small(scen, spec) -> bool:
    """Beams, rigid bodies, decks and matrices only (not lattices), and few nodes times grid
    points (IN_PROCESS_WORK)."""
    from .scenario import BeamSpec, RigidSpec
    from .specs import MatricesSpec, NastranSpec
    nodes = 0
    for b in scen.bodies:
        if isinstance(b, BeamSpec):
            nodes += b.elements + 1
        elif isinstance(b, RigidSpec):
            nodes += 1
        elif isinstance(b, (NastranSpec, MatricesSpec)):
            nodes += len(b.grid_ids if isinstance(b, NastranSpec) else b.node_ids)
        else:
            return False
    return nodes * int(np.prod(spec.shape)) <= IN_PROCESS_WORK


class _Executor:
    """The pool or cluster of a build, started on the first ``get`` and shared by every
    refinement level; ``in_process``: no pool at all (:class:`_InProcess`)."""

    def __init__(self, workers: int | None, scheduler: str | None, in_process: bool = False):
        self._args = (workers, scheduler)
        self._in_process = in_process and workers is None and scheduler is None
        self._ex = None

    def get(self):
        if self._ex is None:
            workers, scheduler = self._args
            if self._in_process:
                self._ex = _InProcess()
            else:
                self._ex = (_Dask(scheduler) if scheduler
                            else _Pool(workers or os.cpu_count() or 1))
        return self._ex

    def close(self, now: bool = False):
        """Close the pool or cluster (``now``: without waiting for work in flight); once."""
        if self._ex is not None:
            ex, self._ex = self._ex, None
            ex.close(now)


# ---------------------------------------------------------------------------------------------
# The build


@dataclass(frozen=True)
class _Context:
    """What every level of a build shares."""

    scen: object
    spec: DatabaseSpec  # the [database] section as given (the base grid)
    st: object
    attrs: dict
    lay: dict  # Layout fields that do not depend on the grid
    progress: bool


def build_database(scenario, out: str | Path | None = None,
                   workers: int | None = None, scheduler: str | None = None,
                   progress: bool = True, notes=None,
                   bisect: tuple[Interval, ...] = (), structure=None) -> BuildReport:
    """Compute (or complete) the modal database of a scenario's ``[database]`` grid.

    With ``[database.refine]``, each complete level is checked (:mod:`modal_db.refine`) and,
    where neighbouring sets disagree, a finer level is built next to it (``FILE.refining``,
    the coarser level's points copied) and replaces it once complete. A rerun resumes the
    level in progress; a complete database is left alone.

    Parameters
    ----------
    scenario
        The scenario: its TOML file (with a ``[database]`` section), or one read already
        (:class:`modal_db.specs.Scenario`, e.g. changed in code for a parameter study).
    out
        Database file; default :func:`default_output`. An existing file is resumed.
    workers
        Local worker processes (default: every core, or none for a small build, see
        ``IN_PROCESS_WORK``). Ignored with ``scheduler``.
    scheduler
        Address of a Dask distributed scheduler, ``tcp://HOST:PORT``.
    progress
        Show a progress bar with ETA on stderr.
    notes
        Called with each line of :func:`modal_db.scenario.scenario_notes` (what a deck held
        and the model ignores), if given.
    bisect
        Intervals of the grid axes to bisect once the database is complete: one more
        refinement round, by the same machinery (resumable, bitwise), whatever
        ``[database.refine]`` says (a slew's refinement, :mod:`maneuver.grid_error`).
    structure
        The scenario's structure if built already (:func:`modal_db.structure.build_structure`
        of ``scenario``): not built again.
    """
    t_start = time.perf_counter()
    scen = load_scenario(scenario) if isinstance(scenario, (str, Path)) else scenario
    if notes is not None:
        from .scenario import scenario_notes
        for note in scenario_notes(scen):
            notes(note)
    spec = database_spec(scen)
    out = Path(out) if out else default_output(scen.path)
    executor = _Executor(workers, scheduler, in_process=_small(scen, spec))
    created = not out.exists()
    if created:
        # Local workers: spawned now, their imports overlap the set-up below. A scheduler:
        # connected now, so that an unreachable or malformed address leaves no file behind.
        executor.get()
    try:
        st = structure if structure is not None else build_structure(scen)
        loads = scen.loads
        asm0 = assemble(st, grid_points(spec, scen)[0])
        available = asm0.n - (len(asm0.rigid_dirs) if asm0.free else 0)
        if spec.count > available:
            raise ScenarioError(scen.path, "database.modes", f"modes + guard <= {available} "
                                "(the model's elastic DOFs; or a finer mesh)", spec.count)
        ctx = _Context(scen, spec, st, attrs={
            "structure_hash": structure_hash(st), "loads_hash": loads_hash(loads),
            "software_version": __version__, "model_version": MODEL_VERSION,
            "scenario_name": scen.name,
            "q_columns": json.dumps([[j.name for j in scen.movable].index(n)
                                     for n in spec.joints]),
            "provenance": _provenance(scen.path, workers, scheduler),
            "base_spec": spec_to_json(spec)},
            lay={"count": spec.count, "nq": len(scen.movable), "n_dof": asm0.n,
                 "n_rates": len(scen.movable) + 3 * (scen.base == "free"),
                 "n_accels": len(scen.movable) + 6 * (scen.base == "free"),
                 "n_nodes": st.n_nodes, "points": tuple(p.name for p in scen.points),
                 "loads": tuple(ld.name for ld in loads),
                 "n_elements": int(st.model.elem_dofs.shape[0]),
                 "n_static": 0 if scen.base == "free" else
                 len(loads) + len(scen.movable) + len(scen.movable) ** 2}, progress=progress)
        _STRUCTURES.clear()
        _STRUCTURES[ctx.attrs["structure_hash"]] = st  # chains solved here use it
        faults.set_level(0)
        if not out.exists():
            _create(out, ctx, spec, [])
        level, totals = _build_level(out, ctx, executor)
        rounds, unresolved = [], []
        while spec.refine is not None and totals[4]:
            new, rnd, unresolved = _plan_round(out, ctx, level)
            if new is None:
                break
            level, counts = _build_round(out, ctx, level, new, rnd, executor)
            rounds.append(rnd)
            # Points "already there" are those found at the start; copies do not count.
            totals = [totals[0] + counts[0], totals[1], totals[2] + counts[2],
                      totals[3] + counts[3], counts[4]]
        if bisect and totals[4]:
            # Only intervals that are still cells of this level (another run may have
            # bisected them since they were chosen).
            new, split, _ = refine_axes(level, [iv for iv in bisect
                                                if _is_cell(level.axes[iv.axis], iv)])
            if split:
                with open_file(out) as f:
                    rnd = RefineRound(len(_rounds(f)) + 1, tuple(split))
                level, counts = _build_round(out, ctx, level, new, rnd, executor)
                rounds.append(rnd)
                totals = [totals[0] + counts[0], totals[1], totals[2] + counts[2],
                          totals[3] + counts[3], counts[4]]
    except BaseException as exc:
        executor.close(now=True)  # Ctrl-C or an error: the chains in flight are not wanted
        # Not after a failure inside HDF5: the library still holds the file it could not
        # close, and must not open it again.
        if created and not getattr(exc, "unclean", False):
            _discard_if_empty(out)
        raise
    finally:
        executor.close()
    computed, already, warm_ok, warm_tried, complete = totals
    return BuildReport(out, computed, already, warm_ok, warm_tried,
                       time.perf_counter() - t_start, complete, tuple(rounds),
                       tuple(unresolved))


def _is_cell(axis: np.ndarray, iv: Interval) -> bool:
    """Whether the interval's ends are neighbouring values of the axis (rad)."""
    i = np.flatnonzero(np.isclose(axis, iv.lo, rtol=0.0, atol=1e-12))
    return len(i) == 1 and i[0] + 1 < len(axis) and abs(axis[i[0] + 1] - iv.hi) <= 1e-12


def _discard_if_empty(path: Path) -> None:
    """Remove a database this build created when it failed before any point was complete
    (a solver failure at the first point, Ctrl-C during set-up): an empty file is no
    progress to resume, only a file left behind. One with points in it stays, to resume."""
    if not path.exists():
        return
    try:
        with open_file(path) as f:
            empty = not f["points/complete"][()].any()
    except (OSError, KeyError, DatabaseError):
        empty = True  # not even the layout was written
    if empty:
        path.unlink()


def _create(path: Path, ctx: _Context, level: DatabaseSpec, history: list) -> None:
    """An empty database file for grid ``level`` (the base grid or a refined one)."""
    qs = grid_points(level, ctx.scen)
    edges, edge_axis = grid_edges(level.shape)
    lay = Layout(n_points=len(qs), n_edges=len(edges), **ctx.lay)
    attrs = dict(ctx.attrs)
    if ctx.spec.refine is not None:
        # "checked": False until the level has been tracked and checked for refinement.
        attrs["refinement"] = json.dumps({"rounds": history, "checked": False,
                                          "unresolved": []})
    create(path, level, lay, qs, edges, edge_axis, attrs)


def _build_level(path: Path, ctx: _Context, executor: _Executor, desc: str = "modes"):
    """Complete the level in ``path``: returns its spec and (computed, already, warm
    accepted, warm tried, complete). A level resumed after an interruption is first copied
    into a fresh file (:func:`modal_db.store.rewrite`)."""
    with open_file(path) as f:
        done, edges = f["points/complete"][()], f["edges/complete"][()]
        resumed = bool(done.any() or edges.any()) and not (done.all() and edges.all())
    if resumed:
        rewrite(path)
    f = open_file(path, "r+")
    try:
        check_structure(f, path, ctx.attrs["structure_hash"], ctx.scen.path)
        base = str(f.attrs.get("base_spec", f.attrs["spec"]))
        if base != ctx.attrs["base_spec"]:
            raise DatabaseError(path, f"a database of the [database] section of "
                                f"{ctx.scen.path} (delete the file, or write to another "
                                "with -o)", "one built with another grid or other options")
        level = spec_from_json(str(f.attrs["spec"]))
        if not (f["points/complete"][()].all() and f["edges/complete"][()].all()):
            _check_version(f, path, ctx)
        counts = _run(f, ctx, level, executor, desc)
        tracked = bool(int(f.attrs.get("tracking_complete", 0)))
    finally:
        f.close()
    if counts[4] and (counts[0] or not tracked):
        _finish_level(path, ctx, level)
    return level, counts


def _rounds(f) -> list:
    """The refinement rounds recorded in an open database file (none for older files)."""
    return json.loads(str(f.attrs.get("refinement", '{"rounds": []}')))["rounds"]


def _check_version(f, path: Path, ctx: _Context) -> None:
    """Refuse to add points to a file another version of modal-db started: its solves may
    differ in the last bits, and overlaps between old and new points would not match."""
    have = str(f.attrs.get("software_version", "?"))
    if have != ctx.attrs["software_version"]:
        raise DatabaseError(path, f"a database started by this modal-db "
                            f"({ctx.attrs['software_version']}) to add points to (delete it "
                            "or write to another with -o)", f"one from modal-db {have}")


def _plan_round(out: Path, ctx: _Context, level: DatabaseSpec
                ) -> tuple[DatabaseSpec | None, RefineRound | None, list[Interval]]:
    """Check the complete, tracked level in ``out`` (:func:`_next_level`; the same check was
    recorded in the file when the level was tracked): (the next level's spec, its round, [])
    or (None, None, the intervals still flagged)."""
    with open_file(out) as f:
        rounds = _rounds(f)
        edges = f["grid/edges"][()]
        new, intervals = _next_level(
            ctx, level, rounds, f["points/omega"][()], f["tracking/order"][()],
            f["edges/overlap"][()] if len(edges) else np.zeros((0, level.count, level.count)),
            edges, f["grid/edge_axis"][()])
        if new is None:
            return None, None, intervals
        _check_version(f, out, ctx)
        return new, RefineRound(len(rounds) + 1, tuple(intervals)), []


def _build_round(out: Path, ctx: _Context, level: DatabaseSpec, new: DatabaseSpec,
                 rnd: RefineRound, executor: _Executor):
    """Build level ``new`` beside ``out`` (``FILE.refining``), then let it replace ``out``.
    Returns its spec and counts as :func:`_build_level`."""
    tmp = out.with_name(out.name + ".refining")
    faults.set_level(rnd.level)
    if tmp.exists() and not _same_build(tmp, ctx, new):
        tmp.unlink()  # a leftover of another scenario, section or version: start afresh
    if not tmp.exists():
        with open_file(out) as f:
            history = _rounds(f)
        _create(tmp, ctx, new, history + [{"level": rnd.level,
                                           "intervals": [iv.as_dict() for iv in rnd.intervals]}])
    with open_file(out) as src, open_file(tmp, "r+") as dst:
        pmap, emap = level_maps(level, new, src["grid/edges"][()], dst["grid/edges"][()])
        copy_level(src, dst, pmap, emap)
    level, counts = _build_level(tmp, ctx, executor, f"refine {rnd.level}")
    if not counts[4]:  # pragma: no cover - _run completes a level or raises
        raise DatabaseError(tmp, "a complete refined level", "an incomplete one")
    os.replace(tmp, out)
    return level, counts


#: Attributes that must agree for a file to be resumed (or a leftover level to be reused).
_SAME = ("structure_hash", "loads_hash", "base_spec", "software_version", "model_version")


def _same_build(path: Path, ctx: _Context, spec: DatabaseSpec) -> bool:
    """Whether ``path`` is a (partial) build of exactly this level of this scenario."""
    try:
        with open_file(path) as g:
            return str(g.attrs["spec"]) == spec_to_json(spec) and all(
                str(g.attrs.get(k, "")) == str(ctx.attrs[k]) for k in _SAME)
    except DatabaseError:
        return False


def _provenance(scenario_path, workers, scheduler) -> str:
    import scipy

    return json.dumps({
        "command": " ".join(sys.argv), "scenario": str(scenario_path),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "host": socket.gethostname(),
        "python": platform.python_version(), "numpy": np.__version__,
        "scipy": scipy.__version__, "workers": workers, "scheduler": scheduler})


def _run(f, ctx: _Context, spec: DatabaseSpec, executor: _Executor, desc: str = "modes"):
    """Compute the missing points and edges of the open file ``f`` (grid ``spec``), then
    track; returns (computed, already, warm accepted, warm tried, complete)."""
    scen = ctx.scen
    qs = f["grid/q"][()]
    edges = f["grid/edges"][()]
    done_p = f["points/complete"][()].astype(bool)
    done_e = f["edges/complete"][()].astype(bool)
    P = len(qs)
    needed = set(np.nonzero(~done_p)[0].tolist())
    for e in np.nonzero(~done_e)[0]:
        needed.update(int(v) for v in edges[e])
    # Chains over the base grid's values of the last axis; inserted values stand alone.
    base = np.isin(spec.axes[-1], ctx.spec.axes[-1])
    chain_list = chains(spec.shape, spec.warm_chain if spec.warm_start else 1, base)
    jobs = []
    # The structure's sections alone: what a worker builds from (a subclass's own sections,
    # a slew's laws, need not pickle).
    plain = Scenario(**{f.name: getattr(scen, f.name) for f in fields(Scenario)})
    for ch in chain_list:
        hit = [i for i, p in enumerate(ch) if p in needed]
        if not hit:
            continue
        pts = ch[:max(hit) + 1]  # a chain is recomputed from its cold start
        jobs.append({"key": ctx.attrs["structure_hash"], "scen": plain,
                     "points": [(p, qs[p].tolist()) for p in pts], "count": spec.count,
                     "warm_start": spec.warm_start,
                     "full_shapes": spec.full_shapes, "node_shapes": spec.node_shapes,
                     "section_forces": spec.section_forces})
    already = int(done_p.sum())
    to_compute = int((~done_p).sum())
    edges_of: dict[int, list[int]] = {p: [] for p in range(P)}
    for e, (a, b) in enumerate(edges):
        edges_of[int(a)].append(e)
        edges_of[int(b)].append(e)
    mem: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    warm_ok = warm_tried = computed = 0
    bar = None
    # A bar only on a terminal: in a log or a pipe it is noise, and an error after it would
    # no longer be the one line a script reads.
    if ctx.progress and jobs and sys.stderr.isatty():
        from tqdm import tqdm
        bar = tqdm(total=to_compute, unit="pt", file=sys.stderr, desc=desc,
                   dynamic_ncols=True, initial=0)
    try:
        if jobs:
            ex = executor.get()
            if bar is not None:
                bar.set_postfix_str(ex.where, refresh=False)
            limit = 2 * ex.workers  # chains in flight: bounds the shapes held in memory
            queue = list(jobs)
            pending = set()
            while queue or pending:
                while queue and len(pending) < limit:
                    pending.add(ex.submit(queue.pop(0)))
                for fut in ex.wait(pending):
                    pending.discard(fut)
                    for r in fut.result():
                        p = r["p"]
                        if done_p[p]:
                            # Recomputed for an overlap: its shapes must be the stored ones.
                            _check_recomputed(f, f.filename, p, r["values"])
                        else:
                            write_point(f, p, r["values"], r["time"])
                            done_p[p] = True
                            computed += 1
                            warm_tried += bool(r["tried"])
                            warm_ok += bool(r["values"]["warm"])
                            if bar is not None:
                                bar.update(1)
                        mem[p] = (r["phi"], r["mphi"])
                    _edges_ready(f, edges, edges_of, done_e, mem)
    finally:
        if bar is not None:
            bar.close()
    complete = bool(done_p.all() and done_e.all())
    return computed, already, warm_ok, warm_tried, complete


def _finish_level(path: Path, ctx: _Context, level: DatabaseSpec) -> None:
    """Track the complete level in ``path`` and record its refinement check, in one atomic
    step (:func:`modal_db.store.finalize`): creating and deleting HDF5 objects is the one
    kind of write a SIGKILL could leave half done, so it happens on a copy that replaces the
    file only once written."""
    with open_file(path) as f:
        omega = f["points/omega"][()]
        edges = f["grid/edges"][()]
        overlaps = f["edges/overlap"][()] if len(edges) else \
            np.zeros((0, level.count, level.count))
        edge_axis = f["grid/edge_axis"][()]
        rounds = _rounds(f)
    tr = track(omega, edges, overlaps, level.shape, level.tracking.min_mac,
               level.tracking.veering_mac)
    attrs = {}
    if ctx.spec.refine is not None:
        new, flagged = _next_level(ctx, level, rounds, omega, tr.order, overlaps, edges,
                                   edge_axis)
        attrs["refinement"] = json.dumps({"rounds": rounds, "checked": True, "unresolved": [
            iv.as_dict() for iv in flagged] if new is None else []})
    finalize(path, tr, level.modes, attrs)


def _next_level(ctx: _Context, level: DatabaseSpec, rounds: list, omega, order, overlaps,
                edges, edge_axis) -> tuple[DatabaseSpec | None, list[Interval]]:
    """The refinement decision for a complete, tracked level: (the next level's spec, the
    intervals it bisects), or (None, the intervals still flagged) when nothing is flagged,
    none is wide enough to split, or ``levels`` rounds are done."""
    flagged = flagged_intervals(level, omega, order, overlaps, edges, edge_axis)
    new, split, _ = refine_axes(level, flagged)
    if split and len(rounds) < ctx.spec.refine.levels:
        return new, split
    return None, flagged


#: Relative agreement required of a recomputed point with its stored data. Chains make a
#: recomputation bitwise equal with the same software and BLAS settings. With other rounding
#: (e.g. Dask workers started without single-threaded BLAS) a warm start may stop anywhere
#: within the residual test (modal_db.modes.PairResiduals.threshold), which bounds the
#: shapes' change by about twice the residual over the relative gap; a degenerate pair turned
#: within its plane changes the maps by O(1).
RECOMPUTE_TOL = 1e-6


def _check_recomputed(f, path, p: int, values: dict) -> None:
    """Refuse to write overlaps from shapes that differ from the point's stored data."""
    for name in ("omega", "point_maps", "rigid_influence", "load_maps"):
        new = np.asarray(values[name], float)
        old = f["points"][name][p]
        scale = max(float(np.abs(old).max()) if old.size else 0.0, 1e-300)
        if old.size and float(np.abs(new - old).max()) > RECOMPUTE_TOL * scale:
            raise DatabaseError(path, f"point {p} recomputed as it is stored ({name}), to add "
                                "the overlaps next to it",
                                "different values: the file was built by another machine, "
                                "BLAS or modal-db; rebuild it")


def _edges_ready(f, edges, edges_of, done_e, mem) -> None:
    """Write every missing edge whose two ends are in memory; forget shapes no longer needed."""
    for p in list(mem):
        for e in edges_of[p]:
            a, b = (int(v) for v in edges[e])
            if not done_e[e] and a in mem and b in mem:
                write_edge(f, e, mem[a][1].T @ mem[b][0])  # X_a^T M_body X_b
                done_e[e] = True
    for p in list(mem):
        if all(done_e[e] for e in edges_of[p]):
            del mem[p]
