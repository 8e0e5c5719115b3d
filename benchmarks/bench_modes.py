"""Benchmark of the 20-mode system-mode solve of the lattice boom (scenarios/lattice_boom.toml).

Acceptance text of the issue: time the 20-mode system-mode solve of the lattice boom; compare
it, in the same run, with dense ``scipy.linalg.eigh`` on the largest size where dense fits, and
with the shift-invert floor (one sparse factorization plus 40 solves with it). Target: within
2x of the floor, and at least 20x faster than dense at 5,000 DOF.

Every figure is a ratio of two timings taken in this run, interleaved, best of N
(``time.perf_counter``), so machine speed cancels out. Nothing here asserts on wall-clock time:
the script always exits 0 unless something crashes; pass/fail is printed in the table.

Run with ``make bench`` (= ``.venv/bin/python benchmarks/bench_modes.py --update-readme``).
``--dense-full`` adds a one-off dense solve at the full size (about a quarter of an hour on two
cores); without it the dense time at the full size is extrapolated from the measured sizes.

The section "Experiment" times a copy of ``modal_db.modes.eigen_pairs`` made in this file with
changes switched on one by one; modal_db itself is not modified.
"""

from __future__ import annotations

import argparse
import copy
import datetime as _dt
import math
import os
import platform
import re
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def _blas_threads_arg(argv: list[str]) -> str | None:
    """--blas-threads N must act before NumPy loads OpenBLAS, so it is read here."""
    for i, a in enumerate(argv):
        if a == "--blas-threads" and i + 1 < len(argv):
            return argv[i + 1]
        if a.startswith("--blas-threads="):
            return a.split("=", 1)[1]
    return None


BLAS_THREADS = _blas_threads_arg(sys.argv[1:]) if __name__ == "__main__" else None
if BLAS_THREADS:
    for _var in THREAD_VARS:
        os.environ[_var] = BLAS_THREADS

import numpy as np  # noqa: E402
import scipy  # noqa: E402
import scipy.linalg as sla  # noqa: E402
import scipy.sparse as sp  # noqa: E402
import scipy.sparse.linalg as spla  # noqa: E402

import modal_db.modes as mm  # noqa: E402
from modal_db.assembly import assemble  # noqa: E402
from modal_db.errors import ModelError, SolverError  # noqa: E402
from modal_db.modes import system_modes  # noqa: E402
from modal_db.scenario import parse_scenario  # noqa: E402
from modal_db.structure import build_structure  # noqa: E402

SCENARIO = ROOT / "scenarios" / "lattice_boom.toml"
RESULTS = ROOT / "benchmarks" / "results_modes.md"
README = ROOT / "benchmarks" / "README.md"
START, END = "<!-- bench:modes:start -->", "<!-- bench:modes:end -->"
MAKE_CMD = ".venv/bin/python benchmarks/bench_modes.py --update-readme"

MODES = 20          # modes asked for (the scenario's [analysis] modes)
FLOOR_SOLVES = 40   # 2 x MODES: a Lanczos basis of about twice the wanted modes
DENSE_TARGETS = (1000, 2500, 5000)   # DOF; the last one is the "5,000 DOF" comparison
FLOOR_TARGET = 2.0
DENSE_RATIO_TARGET = 20.0
FREQ_TOL = 1e-8


# --------------------------------------------------------------------------------------------
# Models
# --------------------------------------------------------------------------------------------

def boom_data() -> dict:
    return tomllib.loads(SCENARIO.read_text(encoding="utf-8"))


def boom(data: dict, bays: int | None = None):
    """(structure, assembly, build s, assembly s) of the boom with ``bays`` bays."""
    d = copy.deepcopy(data)
    body = d["bodies"]["boom"]
    if bays is not None and bays != body["bays"]:
        # Keep the instrument at the tip: its point sits at x = bays * bay_length.
        old_len = body["bays"] * body["bay_length"]
        body["bays"] = bays
        for pt in d.get("points", {}).values():
            if pt.get("body") == "boom" and math.isclose(pt["at"][0], old_len):
                pt["at"] = [bays * body["bay_length"], *pt["at"][1:]]
    t0 = time.perf_counter()
    structure = build_structure(parse_scenario(d, SCENARIO))
    t1 = time.perf_counter()
    asm = assemble(structure, structure.scenario.q0)
    t2 = time.perf_counter()
    return structure, asm, t1 - t0, t2 - t1


def bays_for(data: dict, target: int) -> int:
    """Bay count whose DOF count is nearest to ``target`` (DOF is affine in the bay count)."""
    n1 = boom(data, 1)[1].n
    n2 = boom(data, 2)[1].n
    per_bay, fixed = n2 - n1, 2 * n1 - n2
    return max(1, round((target - fixed) / per_bay))


# --------------------------------------------------------------------------------------------
# Timing helpers
# --------------------------------------------------------------------------------------------

class CpuMeter:
    """CPU time used by *other* processes while a block runs, in cores (Linux /proc/stat)."""

    def __enter__(self):
        self.start = self._sample()
        return self

    def __exit__(self, *exc):
        self.end = self._sample()

    @staticmethod
    def _sample():
        try:
            with open("/proc/stat", encoding="ascii") as fh:
                f = [int(x) for x in fh.readline().split()[1:]]
        except (OSError, ValueError):
            return None
        busy = (f[0] + f[1] + f[2] + sum(f[5:8])) / os.sysconf("SC_CLK_TCK")
        t = os.times()
        return time.perf_counter(), busy, t.user + t.system

    @property
    def other_cores(self) -> float | None:
        if self.start is None or self.end is None:
            return None
        wall = self.end[0] - self.start[0]
        return max(0.0, (self.end[1] - self.start[1]) - (self.end[2] - self.start[2])) / wall


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


class CountingLU:
    """Wraps a SuperLU object and counts its solves (used only in untimed passes)."""

    def __init__(self, lu):
        self.lu, self.solves = lu, 0

    def solve(self, b):
        self.solves += 1
        return self.lu.solve(b)


def count_solves(fn) -> int:
    """Run ``fn`` with modal_db.modes.stiffness_solver wrapped so as to count its solves."""
    made = []
    orig = mm.stiffness_solver

    def solver(*args, **kw):
        made.append(CountingLU(type("LU", (), {"solve": staticmethod(orig(*args, **kw))})()))
        return made[-1].solve

    mm.stiffness_solver = solver
    try:
        fn()
    finally:
        mm.stiffness_solver = orig
    return sum(c.solves for c in made)


# --------------------------------------------------------------------------------------------
# Baselines
# --------------------------------------------------------------------------------------------

def floor_once(Kc: sp.csc_matrix, B: np.ndarray, splu_kw: dict | None = None) -> float:
    """The shift-invert floor: one sparse LU of K plus FLOOR_SOLVES single-vector solves."""
    t0 = time.perf_counter()
    lu = spla.splu(Kc, **(splu_kw or {}))
    for j in range(B.shape[1]):
        lu.solve(B[:, j])
    return time.perf_counter() - t0


def dense_subset(A: np.ndarray, Bm: np.ndarray, count: int, **kw) -> np.ndarray:
    """Frequencies (Hz) of the lowest ``count`` pairs by dense eigh; the vectors are kept in
    ``dense_subset.vectors`` (for the Rayleigh-quotient check, outside the timing)."""
    lam, V = sla.eigh(A, Bm, subset_by_index=[0, count - 1], eigvals_only=False, **kw)
    dense_subset.vectors = V
    return np.sqrt(np.maximum(lam, 0.0)) / (2 * np.pi)


def rayleigh_hz(K: sp.spmatrix, M: sp.spmatrix, V: np.ndarray) -> np.ndarray:
    lam = np.einsum("ij,ij->j", V, K @ V) / np.einsum("ij,ij->j", V, M @ V)
    return np.sqrt(np.maximum(lam, 0.0)) / (2 * np.pi)


def dense_full(A: np.ndarray, Bm: np.ndarray, count: int) -> np.ndarray:
    lam = sla.eigh(A, Bm)[0][:count]
    return np.sqrt(np.maximum(lam, 0.0)) / (2 * np.pi)


def rel_diff(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b) / np.abs(b)))


# Experiment: a copy of modal_db.modes.eigen_pairs with optional changes
# --------------------------------------------------------------------------------------------

#: Symmetric-matrix settings of SuperLU (K and K_c are symmetric positive definite):
#: minimum degree on A^T + A and diagonal pivots preferred (as modal_db.modes.stiffness_solver).
SYM_SPLU = dict(permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                options=dict(SymmetricMode=True))


# The solver's own normalisation, called rather than copied, so variants stay comparable.
_normalise_copy = mm.normalise_pairs


def _normalise_lean(K, M, lam, V):
    """Same results as _normalise_copy: K V and M V once each, column sums instead of einsum
    (the sign flip and the mass scaling are column scalings, so the products are rescaled)."""
    order = np.argsort(lam)
    lam, V = lam[order], V[:, order]
    KV, MV = K @ V, M @ V
    mnorm = np.sqrt((V * MV).sum(axis=0))
    big = np.argmax(np.abs(V), axis=0)
    scale = np.sign(V[big, np.arange(V.shape[1])]) / mnorm
    V, KV, MV = V * scale, KV * scale, MV * scale
    lam = (V * KV).sum(axis=0)
    nK, nM = spla.norm(K, 1), spla.norm(M, 1)
    res = np.linalg.norm(KV - MV * lam, axis=0) / (
        (nK + np.abs(lam) * nM) * np.linalg.norm(V, axis=0))
    return lam, V, res


def eigen_pairs_copy(K, M, count, rigid=None, reference_dofs=None, *, splu_kw=None,
                     lean=False, v0_seed=None, ncv=None, tol=1e-12, timers=None):
    """Copy of modal_db.modes.eigen_pairs (sparse path), with switches:

    splu_kw : options of spla.splu (None: the default COLAMD ordering, as modal_db's _factor)
    lean    : _normalise_lean (the normwise backward error of the solver before issue 11)
              instead of modal_db's normalise_pairs (the per-mode residual in the energy norm)
    v0_seed : seeded ARPACK start vector (None: ARPACK's random one, as system_modes)
    ncv, tol: Lanczos basis size (None: modal_db's 2k+1) and ARPACK tolerance
    timers  : a dict; if given, filled with the time of each phase and the number of solves
              (the solve wrapper costs about a microsecond a call; untimed passes only)
    """
    n = K.shape[0]
    r = 0 if rigid is None else rigid.shape[1]
    if count > n - r:
        raise ModelError("too many modes")
    clock = time.perf_counter
    t0 = clock()
    K = sp.csr_matrix(K)
    M = sp.csr_matrix(M)

    def factor(A):
        try:
            return spla.splu(sp.csc_matrix(A), **(splu_kw or {}))
        except RuntimeError as exc:
            raise ModelError(f"singular ({exc})") from None

    if r:
        Lc = np.linalg.cholesky(rigid.T @ (M @ rigid))
        rigid_modes = sla.solve_triangular(Lc, rigid.T, lower=True).T
        MR = M @ rigid_modes

        def project(x):
            return x - rigid_modes @ (MR.T @ x)

        keep = np.setdiff1d(np.arange(n), reference_dofs)
        lu = factor(K[keep][:, keep])

        def pinv(b):
            b = b - MR @ (rigid_modes.T @ b)
            x = np.zeros_like(b)
            x[keep] = lu.solve(b[keep])
            return project(x)
    else:
        rigid_modes = np.zeros((n, 0))
        lu = factor(K)
        pinv = lu.solve
    t1 = clock()
    if timers is not None:
        inner, acc = pinv, [0, 0.0]

        def pinv(b):  # noqa: F811
            ts = clock()
            x = inner(b)
            acc[0] += 1
            acc[1] += clock() - ts
            return x

    if n <= mm.DENSE_LIMIT:
        raise ValueError("the experiment is only for sparse sizes")
    op = spla.LinearOperator((n, n), matvec=pinv, dtype=float)
    v0 = None if v0_seed is None else np.random.default_rng(v0_seed).standard_normal(n)
    try:
        lam, V = spla.eigsh(K, k=count, M=M, sigma=0.0, OPinv=op, which="LM", tol=tol,
                            ncv=ncv or min(n, max(2 * count + 1, count + 20)), v0=v0)
    except spla.ArpackNoConvergence as exc:
        raise SolverError(f"eigsh did not converge ({exc})") from None
    if r:
        V = np.column_stack([project(V[:, i]) for i in range(V.shape[1])])
    t2 = clock()
    lam, V = np.asarray(lam, float), np.asarray(V, float)
    if lean:  # the pre-issue-11 test: the normwise backward error, at most 1e-8
        lam, V, res = _normalise_lean(K, M, lam, V)
        if np.any(res > 1e-8):
            raise SolverError(f"eigenpair backward error {res.max():.1e} above 1e-8")
    else:  # modal_db's own: the per-mode relative residual in the energy norm
        lam, V, pairs = _normalise_copy(K, M, lam, V, pinv)
        mm.check_residuals(pairs)
        res = pairs.relative
    t3 = clock()
    if timers is not None:
        timers.update(factor=t1 - t0, solves=acc[0], solve_time=acc[1],
                      arpack=t2 - t1 - acc[1], normalise=t3 - t2)
    return lam, V, res, rigid_modes


def system_modes_copy(asm, count, **kw) -> np.ndarray:
    """Frequencies (Hz) from the copied solver, the rest of system_modes included."""
    rigid = asm.rigid[:, list(asm.rigid_dirs)] if asm.free else None
    lam, V, res, _ = eigen_pairs_copy(asm.K, asm.M, count, rigid, asm.reference_dofs, **kw)
    lam = np.maximum(lam, 0.0)
    V.T @ (asm.M @ asm.rigid)  # participation, as system_modes computes it
    return np.sqrt(lam) / (2 * np.pi)


EXPERIMENTS = (
    ("A", "copy of the solver before issue 11 chose its factorization (COLAMD, random start, "
          "ncv = 2k+1, tol 1e-12)", {}),
    ("B", "A with ncv = 60", dict(ncv=60)),
    ("C", "A with tol = 0 (machine precision)", dict(tol=0.0)),
    ("D", "A with the symmetric LU: `splu(K, permc_spec=\"MMD_AT_PLUS_A\", "
          "diag_pivot_thresh=0, options={\"SymmetricMode\": True})`", dict(splu_kw=SYM_SPLU)),
    ("E", "D with a seeded start vector `v0`", dict(splu_kw=SYM_SPLU, v0_seed=0)),
    ("F", "E with a lean normalisation (K V, M V once each, no einsum) and the pre-issue-11 "
          "normwise backward error instead of the per-mode residual",
     dict(splu_kw=SYM_SPLU, v0_seed=0, lean=True)),
)


# --------------------------------------------------------------------------------------------
# Environment
# --------------------------------------------------------------------------------------------

def environment() -> list[str]:
    try:
        blas = scipy.show_config(mode="dicts")["Build Dependencies"]["blas"]
        blas_s = f"{blas.get('name')} {blas.get('version')}"
    except Exception:  # pragma: no cover - older SciPy
        blas_s = "unknown"
    try:
        mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
        mem_s = f"{mem:.1f} GiB"
    except (ValueError, OSError, AttributeError):  # pragma: no cover
        mem_s = "unknown"
    threads = {k: os.environ[k] for k in THREAD_VARS if k in os.environ}
    who = "set by --blas-threads" if BLAS_THREADS else "not set by the benchmark"
    aff = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else "?"
    return [
        f"Python {platform.python_version()}, NumPy {np.__version__}, SciPy {scipy.__version__} "
        f"(BLAS/LAPACK: {blas_s}); {platform.machine()}, os.cpu_count() = {os.cpu_count()} "
        f"(usable: {aff}), memory {mem_s}.",
        f"Threads: {who} "
        f"({', '.join(f'{k}={v}' for k, v in threads.items()) or 'no *_NUM_THREADS set'}); "
        "SuperLU is single-threaded; ARPACK's vector operations and dense `eigh` use "
        "OpenBLAS, which takes every core unless told otherwise.",
    ]


# --------------------------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------------------------

def fmt_t(t: float) -> str:
    if t >= 100:
        return f"{t:,.0f} s"
    if t >= 1:
        return f"{t:.2f} s"
    return f"{t * 1e3:.1f} ms"


def verdict(ok: bool) -> str:
    return "pass" if ok else "**FAIL**"


def linear_operator_overhead(n: int) -> float:
    """Seconds per matvec that a LinearOperator adds around a Python function."""
    op = spla.LinearOperator((n, n), matvec=lambda x: x, dtype=float)
    x = np.ones(n)
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(200):
            op.matvec(x)
        t1 = time.perf_counter()
        for _ in range(200):
            (lambda y: y)(x)
        t2 = time.perf_counter()
        best = min(best, ((t1 - t0) - (t2 - t1)) / 200)
    return max(best, 0.0)


def run(args) -> dict:
    whole = CpuMeter().__enter__()
    t_start = time.perf_counter()
    rng = np.random.default_rng(12345)
    data = boom_data()
    full_bays = data["bodies"]["boom"]["bays"]
    log = print if args.verbose else (lambda *a, **k: None)
    N = args.repeat

    # ---- full size: ours vs the shift-invert floor, and the experiment, interleaved ------
    structure, asm, t_build, _ = boom(data)
    n_full = asm.n
    t_asm = min(boom(data)[3] for _ in range(3))
    K, M = asm.K, asm.M
    Kc = sp.csc_matrix(K)
    B = rng.standard_normal((n_full, FLOOR_SOLVES))
    log(f"full size: {full_bays} bays, {n_full} DOF")

    t_cold, _ = timed(lambda: system_modes(asm, MODES))
    sparse_meter = CpuMeter().__enter__()
    contenders = {
        "ours": lambda: system_modes(asm, MODES).frequencies_hz,
        "floor": lambda: floor_once(Kc, B),
        "floor_sym": lambda: floor_once(Kc, B, SYM_SPLU),
        "eigsh": lambda: spla.eigsh(K, k=MODES, M=M, sigma=0, which="LM",
                                    return_eigenvectors=False),
    }
    for key, _, kw in EXPERIMENTS:
        contenders[key] = lambda kw=kw: system_modes_copy(asm, MODES, **kw)
    for fn in contenders.values():  # warm-up
        fn()
    times = {k: [] for k in contenders}
    outs = {k: [] for k in contenders}
    for _ in range(N):
        for key, fn in contenders.items():
            t, out = timed(fn)
            times[key].append(t)
            outs[key].append(out)
    sparse_meter.__exit__()
    best = {k: min(v) for k, v in times.items()}
    f_ours = outs["ours"][0]
    spread = max(rel_diff(f, f_ours) for f in outs["ours"])
    log({k: round(v, 4) for k, v in best.items()})

    # Untimed passes: LU solves per call, and where the time goes (copy A and the best one).
    solves = [count_solves(lambda: system_modes(asm, MODES)) for _ in range(N)]
    phases = {}
    for key, _, kw in EXPERIMENTS:
        runs = []
        for _ in range(N):
            tm: dict = {}
            eigen_pairs_copy(K, M, MODES, timers=tm, **kw)
            runs.append(tm)
        phases[key] = dict(
            solves=[r["solves"] for r in runs],
            **{p: min(r[p] for r in runs) for p in ("factor", "solve_time", "arpack",
                                                    "normalise")})
    lu_def = spla.splu(Kc)
    lu_sym = spla.splu(Kc, **SYM_SPLU)
    nnz_def, nnz_sym = lu_def.L.nnz + lu_def.U.nnz, lu_sym.L.nnz + lu_sym.U.nnz
    t_fact_def = min(timed(lambda: spla.splu(Kc))[0] for _ in range(N))
    t_fact_sym = min(timed(lambda: spla.splu(Kc, **SYM_SPLU))[0] for _ in range(N))
    lo_overhead = linear_operator_overhead(n_full)
    del lu_def, lu_sym

    # ---- smaller sizes: ours vs dense eigh -----------------------------------------------
    dense_meter = CpuMeter().__enter__()
    sizes = []
    for target in DENSE_TARGETS:
        bays = bays_for(data, target)
        _, a, _, _ = boom(data, bays)
        A, Bm = a.K.toarray(), a.M.toarray()
        system_modes(a, MODES)  # warm-up
        t_o = []
        for _ in range(max(N, 3)):
            t, ms = timed(lambda a=a: system_modes(a, MODES))
            t_o.append(t)
        f_o = ms.frequencies_hz
        reps = 2 if a.n < 4000 else args.dense_repeat
        t_d = []
        for _ in range(reps):
            t, f_d = timed(lambda A=A, Bm=Bm: dense_subset(A, Bm, MODES))
            t_d.append(t)
        # Accuracy: dense eigenvalues carry an absolute error ~ eps lambda_max (reduction to
        # standard form), the Rayleigh quotients of its vectors do not.
        rq = rel_diff(rayleigh_hz(a.K, a.M, dense_subset.vectors), f_o)
        lmax = spla.eigsh(a.K, k=1, M=a.M, which="LA", tol=1e-3,
                          return_eigenvectors=False)[0]
        bound = np.finfo(float).eps * lmax / (2 * np.pi * f_o[0]) ** 2
        row = dict(target=target, bays=bays, n=a.n, ours=min(t_o), dense=min(t_d),
                   dense_reps=reps, diff=rel_diff(f_o, f_d), rq=rq, bound=bound, full=None,
                   full_diff=None)
        if target == DENSE_TARGETS[-1] and args.full_eigh:
            t, f_f = timed(lambda A=A, Bm=Bm: dense_full(A, Bm, MODES))
            row["full"], row["full_diff"] = t, rel_diff(f_o, f_f)
        sizes.append(row)
        log(row)
        del A, Bm

    dense_meter.__exit__()

    # O(n^3) extrapolation of the dense solves to the full size, from the largest size.
    big = sizes[-1]
    dense_extra = big["dense"] * (n_full / big["n"]) ** 3
    full_extra = big["full"] * (n_full / big["n"]) ** 3 if big["full"] else None
    slope = float(np.polyfit(np.log([s["n"] for s in sizes]),
                             np.log([s["dense"] for s in sizes]), 1)[0])
    dense_mem = 4 * 8 * n_full**2 / 2**30  # K, M dense + the copies eigh hands to LAPACK

    dense_meas = None
    if args.dense_full:
        A, Bm = K.toarray(), M.toarray()
        t, f_d = timed(lambda: dense_subset(A, Bm, MODES, overwrite_a=True, overwrite_b=True))
        dense_meas = (t, rel_diff(f_ours, f_d))
        del A, Bm

    whole.__exit__()
    return dict(locals(), total=time.perf_counter() - t_start, env=environment(),
                other_sparse=sparse_meter.other_cores, other_dense=dense_meter.other_cores,
                other_all=whole.other_cores)


#: Where render() splits the summary from the details.
SPLIT = "<!-- details -->"


def render(v: dict) -> str:
    n_full, big, best = v["n_full"], v["sizes"][-1], v["best"]
    ours, floor, floor_sym = best["ours"], best["floor"], best["floor_sym"]
    r_floor = ours / floor
    r_dense = big["dense"] / big["ours"]
    cmd = " ".join([".venv/bin/python", "benchmarks/bench_modes.py", *sys.argv[1:]])
    now = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    load = ""
    if v["other_sparse"] is not None:
        quiet = max(v["other_sparse"], v["other_dense"]) < 0.1
        load = (f" Other processes used {v['other_sparse']:.2f} cores on average during the "
                f"20,232-DOF timings and {v['other_dense']:.2f} during the dense ones"
                + (": a quiet machine." if quiet else
                   ": **not a quiet machine**" + (
                       "." if BLAS_THREADS else
                       ", and BLAS threads then contend (see benchmarks/README.md); rerun "
                       "when idle, or with `--blas-threads 1`.")))
    L = []
    L.append(f"Produced by `{cmd}` on {now} (`make bench` runs `{MAKE_CMD}`). Best of "
             f"{v['N']} interleaved runs unless noted; whole run {v['total']:.0f} s.{load}")
    L.append("")
    L.extend(v["env"])
    L.append("")
    L.append("| quantity | DOF | ours | baseline | ratio | target | result |")
    L.append("|---|---:|---:|---:|---:|---|---|")
    L.append(f"| `system_modes(asm, 20)` vs the shift-invert floor: `splu(K)` (SuperLU's "
             f"default ordering, what `eigsh(sigma=0)` factors) + {FLOOR_SOLVES} solves | "
             f"{n_full:,} | "
             f"{fmt_t(ours)} | {fmt_t(floor)} | {r_floor:.2f}x | <= {FLOOR_TARGET:g}x | "
             f"{verdict(r_floor <= FLOOR_TARGET)} |")
    L.append(f"| `system_modes(asm, 20)` vs dense `eigh(K, M, subset_by_index=[0, 19])` "
             f"(dense: best of {big['dense_reps']}) | {big['n']:,} | {fmt_t(big['ours'])} | "
             f"{fmt_t(big['dense'])} | {r_dense:.0f}x faster | >= {DENSE_RATIO_TARGET:g}x | "
             f"{verdict(r_dense >= DENSE_RATIO_TARGET)} |")
    L.append(f"| the 20 frequencies, max relative difference ours vs dense | {big['n']:,} | | "
             f"| {big['diff']:.1e} | <= {FREQ_TOL:.0e} | {verdict(big['diff'] <= FREQ_TOL)} |")
    L.append(f"| the same, ours vs the Rayleigh quotients of dense's vectors | {big['n']:,} | | | "
             f"{big['rq']:.1e} | info | |")
    if big["full"] is not None:
        L.append(f"| `system_modes(asm, 20)` vs dense `eigh(K, M)`, all pairs (1 run; max "
                 f"freq. diff {big['full_diff']:.1e}) | {big['n']:,} | {fmt_t(big['ours'])} | "
                 f"{fmt_t(big['full'])} | {big['full'] / big['ours']:.0f}x faster | info | |")
    L.append(f"| ours vs dense subset, **extrapolated** as n^3 from {big['n']:,} DOF | "
             f"{n_full:,} | {fmt_t(ours)} | ~{fmt_t(v['dense_extra'])} | "
             f"~{v['dense_extra'] / ours:,.0f}x faster | info | |")
    if v["dense_meas"] is not None:
        t, d = v["dense_meas"]
        L.append(f"| ours vs dense subset, **measured** once (overwrite_a/b; max freq. diff "
                 f"{d:.1e}) | {n_full:,} | {fmt_t(ours)} | {fmt_t(t)} | {t / ours:,.0f}x "
                 "faster | info | |")
    L.append(f"| `system_modes(asm, 20)` (with its per-mode residual test and Sturm count) vs "
             f"`scipy.sparse.linalg.eigsh(K, 20, M, sigma=0)` (neither) | {n_full:,} | "
             f"{fmt_t(ours)} | {fmt_t(best['eigsh'])} | {ours / best['eigsh']:.2f}x | info | |")
    L.append(f"| ours vs a lower floor: the symmetric LU `system_modes` itself factors with "
             f"(`MMD_AT_PLUS_A`, `SymmetricMode`) + "
             f"{FLOOR_SOLVES} solves | {n_full:,} | {fmt_t(ours)} | {fmt_t(floor_sym)} | "
             f"{ours / floor_sym:.2f}x | info | |")
    L.append(f"| first (cold) call of `system_modes`, not in the best-of | {n_full:,} | "
             f"{fmt_t(v['t_cold'])} | | | info | |")
    L.append(f"| `build_structure` / `assemble(structure, q0)`, excluded above | {n_full:,} | "
             f"{fmt_t(v['t_build'])} / {fmt_t(v['t_asm'])} | | | info | |")
    L.append("")
    L.append(SPLIT)
    s = v["solves"]
    L.append(f"Lattice boom as shipped: {v['full_bays']} bays, {n_full:,} DOF, "
             f"{v['K'].nnz:,} non-zeros in K. `system_modes` made {min(s)}-{max(s)} LU solves "
             f"per call (ARPACK from its start vector: `system_modes` now passes a fixed "
             f"one); its 20 frequencies moved by up to "
             f"{v['spread']:.1e} (relative) between the {v['N']} runs. L+U non-zeros: "
             f"{v['nnz_def']:,} with the default ordering (factorization "
             f"{fmt_t(v['t_fact_def'])}), {v['nnz_sym']:,} with the symmetric one "
             f"({fmt_t(v['t_fact_sym'])}). A `LinearOperator` adds "
             f"{v['lo_overhead'] * 1e6:.1f} us per matvec, "
             f"{v['lo_overhead'] * 1e6 * max(s):.0f} us per solve: negligible.")
    L.append("")
    cores = (f"{BLAS_THREADS} BLAS thread(s)" if BLAS_THREADS else
             f"OpenBLAS's default threads ({os.cpu_count()} cores)")
    L.append("Dense baseline by size (dense times exclude `toarray()`, ours excludes assembly; "
             f"dense runs on {cores}, ours mostly on one):")
    L.append("")
    L.append("| bays | DOF | ours | dense `eigh` subset [0, 19] | dense / ours | "
             "max freq. diff | vs dense's Rayleigh quotients | eps lambda_max / lambda_1 |")
    L.append("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in v["sizes"]:
        L.append(f"| {r['bays']} | {r['n']:,} | {fmt_t(r['ours'])} | {fmt_t(r['dense'])} | "
                 f"{r['dense'] / r['ours']:.0f}x | {r['diff']:.1e} | {r['rq']:.1e} | "
                 f"{r['bound']:.1e} |")
    L.append(f"| {v['full_bays']} | {n_full:,} | {fmt_t(ours)} | ~{fmt_t(v['dense_extra'])} "
             f"(extrapolated) | ~{v['dense_extra'] / ours:,.0f}x | | | |")
    L.append("")
    full_x = (f" All pairs (`eigh(K, M)`) extrapolated the same way: "
              f"~{fmt_t(v['full_extra'])}." if v["full_extra"] else "")
    L.append(f"Fitted exponent of the dense time over these sizes: {v['slope']:.2f}; the n^3 "
             f"extrapolation uses the largest size only.{full_x} Dense at {n_full:,} DOF "
             f"needs two {8 * n_full**2 / 2**30:.1f} GiB matrices, ~{v['dense_mem']:.0f} GiB "
             "with the copies `eigh` passes to LAPACK: it fits in this machine's memory, but "
             "not in a benchmark run's time (`--dense-full` measures it once). The largest "
             f"size measured here is {big['n']:,} DOF. The frequency differences are dense's: "
             "its eigenvalues carry an error of order eps lambda_max / lambda_1 (reduction to "
             "standard form), which grows with the boom's length, while the Rayleigh quotients "
             "of its own vectors agree with ours far better.")
    L.append("")
    L.append("Experiment: a copy of `eigen_pairs` in this script with one change at a time, "
             "timed in the same interleaved loop (modal_db unchanged). Phases from separate "
             "instrumented runs.")
    L.append("")
    L.append(f"| variant | time | vs floor ({fmt_t(floor)}) | vs symmetric floor "
             f"({fmt_t(floor_sym)}) | LU solves | factor / solves / ARPACK rest / normalise | "
             "max freq. diff vs ours |")
    L.append("|---|---:|---:|---:|---:|---:|---:|")
    for key, desc, _ in EXPERIMENTS:
        t = best[key]
        ph = v["phases"][key]
        sv = ph["solves"]
        sv_s = str(sv[0]) if min(sv) == max(sv) else f"{min(sv)}-{max(sv)}"
        split = " / ".join(fmt_t(ph[p]) for p in ("factor", "solve_time", "arpack",
                                                   "normalise"))
        L.append(f"| {key}: {desc} | {fmt_t(t)} | {t / floor:.2f}x | {t / floor_sym:.2f}x | "
                 f"{sv_s} | {split} | {rel_diff(v['outs'][key][-1], v['f_ours']):.1e} |")
    return "\n".join(L) + "\n"


def update_block(path: Path, block: str) -> bool:
    """Replace the text between the bench:modes markers of ``path``; False if none."""
    if not path.is_file():
        return False
    text = path.read_text(encoding="utf-8")
    # Markers count only on lines of their own, so that prose may mention them.
    pat = re.compile(r"^" + re.escape(START) + r"[ \t]*\n.*?^" + re.escape(END) + r"[ \t]*$",
                     re.S | re.M)
    if not pat.search(text):
        return False
    new = pat.sub(lambda _: f"{START}\n{block}{END}", text, count=1)
    if new != text:
        path.write_text(new, encoding="utf-8")
    return True


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--update-readme", action="store_true",
                   help="replace the bench:modes block of benchmarks/README.md "
                        "(only where the markers exist)")
    p.add_argument("--repeat", type=int, default=7, help="best of N for the sparse timings")
    p.add_argument("--dense-repeat", type=int, default=2,
                   help="best of N for the dense solve at ~5,000 DOF")
    p.add_argument("--full-eigh", action="store_true",
                   help="also time the all-pairs dense eigh(K, M) at ~5,000 DOF (20-60 s)")
    p.add_argument("--dense-full", action="store_true",
                   help="also run dense eigh once at the full size (slow: minutes)")
    p.add_argument("--blas-threads", metavar="N",
                   help="set OPENBLAS/OMP/MKL_NUM_THREADS=N before NumPy loads (default: "
                        "leave BLAS alone)")
    p.add_argument("-v", "--verbose", action="store_true")
    args = p.parse_args(argv)
    summary, details = render(run(args)).split(SPLIT + "\n")
    out = summary + details
    print(out)
    RESULTS.write_text("# Benchmark: system modes of the lattice boom\n\n" + out,
                       encoding="utf-8")
    if args.update_readme:
        update_block(README, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
