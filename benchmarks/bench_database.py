"""Modal database performance, every ratio measured side by side in one run.

    .venv/bin/python benchmarks/bench_database.py [--points 50] [--out FILE.md] [--update-readme]

1. Warm against cold solves on the lattice boom (20,000 DOF) with a lattice arm on a revolute
   `deploy` joint at its tip, along a grid of --points angles: per point, the existing cold
   solve (`eigen_pairs`, shift-invert ARPACK on the symmetric factorization, the build's own
   cold solve) and the chain warm start, both with the same per-mode residual test and Sturm
   check (modal_db.modes), and the floor of a point that proves its count: `splu` of
   K - sigma M and one solve with a block of 28 vectors.
   Interleaved point by point, so that machine load hits all three alike.
2. Speed-up of a whole build with 2 workers against 1 (the same structure and grid).
3. File size against naive float64 full shapes (P x n x m x 8 bytes).
4. Interpolation query time against model size (3-point databases of 5, 20 and 84 bays),
   the models interleaved, best of 7 rounds of 300 queries.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # the build's workers run single-threaded

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def boom_arm(bays: int, grid: str, extra: str = "") -> str:
    t = (ROOT / "scenarios" / "lattice_boom.toml").read_text()
    L = bays * 0.5
    t = t.replace("bays = 84", f"bays = {bays}").replace("at = [42.0, 0.25, 0.25]",
                                                         f"at = [{L}, 0.25, 0.25]")
    return t + f"""
[bodies.arm]
type = "lattice"
bays = 8
bay_length = 0.5
width = 0.5
elements_per_member = 2
area = 8.718e-5
iy = 3.599e-9
iz = 3.599e-9
torsion_constant = 7.198e-9
youngs_modulus = 70.0e9
poisson_ratio = 0.33
density = 2700.0

[joints.deploy]
type = "revolute"
parent = "boom"
child = "arm"
at = [{L}, 0.25, 0.25]
axis = [0.0, 0.0, 1.0]
angle_deg = 0.0

[database]
modes = 20
guard = 4
{extra}
[database.joints.deploy]
{grid}
"""


def bench_warm(tmp: Path, points: int, chain: int) -> dict:
    from maneuver.scenario import load_scenario
    from modal_db import assemble, build_structure
    from modal_db.modes import eigen_pairs, shifted_factor
    from modal_db.warm import OVERSAMPLE, chain_step

    p = tmp / "boom.toml"
    p.write_text(boom_arm(84, "values_deg = [0.0]"))
    st = build_structure(load_scenario(p))
    m = 24
    angles = np.linspace(0.0, 90.0, points)
    t_cold = t_chain = t_floor = 0.0
    t_warm = []  # the chain's accepted warm points
    accepted = tried = 0
    link = None
    worst = worst_res = 0.0
    X = None
    for i, a in enumerate(angles):
        asm = assemble(st, np.radians([a]))
        t0 = time.perf_counter()
        lam_c, _, res_c, _ = eigen_pairs(asm.K, asm.M, m)
        t_cold += time.perf_counter() - t0
        t0 = time.perf_counter()
        # The build's own step (modal_db.build.solve_chain): cold at a chain's first point.
        step = chain_step(st, asm, m, True, None if i % chain == 0 else link)
        dt = time.perf_counter() - t0
        t_chain += dt
        if step.warm:
            t_warm.append(dt)
        # The floor of a shift-invert point: factor K - sigma M (the warm point's one
        # factorization, sigma inside the wanted spectrum) and one solve with a block of as
        # many vectors as the point carries.
        if X is None:
            X = np.random.default_rng(0).standard_normal((asm.n, m + OVERSAMPLE))
        t0 = time.perf_counter()
        lu, _ = shifted_factor(asm.K, asm.M, 0.5 * (lam_c[-2] + lam_c[-1]))
        lu.solve(X)
        t_floor += time.perf_counter() - t0
        lam, res, link = step.lam, step.residuals, step.link
        tried += step.tried
        accepted += step.warm
        worst = max(worst, float(np.abs(lam / lam_c - 1).max()))
        worst_res = max(worst_res, float(res.relative.max()))
    return {"n": asm.n, "points": points, "cold": t_cold / points,
            "chain": t_chain / points, "accepted": accepted, "tried": tried, "dev": worst,
            "res": worst_res, "length": chain, "floor": t_floor / points,
            "warm": float(np.mean(t_warm)) if t_warm else float("nan")}


def bench_workers(tmp: Path, points: int) -> dict:
    from modal_db.build import build_database

    p = tmp / "mid.toml"
    p.write_text(boom_arm(84, f"from_deg = 0.0\nto_deg = 90.0\ncount = {points}"))
    out = {}
    for w in (1, 2, 1, 2):  # alternating, the faster of two: the machine is shared
        f = tmp / f"w{w}.h5"
        if f.exists():
            f.unlink()
        r = build_database(p, f, workers=w, progress=False)
        out[w] = min(out.get(w, np.inf), r.seconds)
    return {"t1": out[1], "t2": out[2], "n_points": points, "file": tmp / "w2.h5"}


def bench_size(path: Path) -> dict:
    import h5py

    with h5py.File(path) as f:
        P = f["points/omega"].shape[0]
        m = f["points/omega"].shape[1]
        spec = __import__("json").loads(f.attrs["spec"])
    from maneuver.scenario import load_scenario
    from modal_db import assemble, build_structure
    st = build_structure(load_scenario(path.parent / "mid.toml"))
    n = assemble(st, np.zeros(1)).n
    naive = P * n * m * 8
    return {"size": path.stat().st_size, "naive": naive, "n": n, "P": P, "m": m,
            "full_shapes": spec["full_shapes"]}


def bench_query(tmp: Path, rounds: int = 7, queries: int = 300) -> list[dict]:
    """Interpolation time per query; the models interleaved, best of ``rounds`` (the machine
    is shared: a burst of load hits one round of every model, not one model)."""
    from maneuver.scenario import load_scenario
    from modal_db import assemble, build_structure
    from modal_db.build import build_database
    from modal_db.database import interpolate, open_database

    models = []
    for bays in (5, 20, 84):
        p = tmp / f"q{bays}.toml"
        p.write_text(boom_arm(bays, "values_deg = [0.0, 10.0, 20.0]"))
        f = tmp / f"q{bays}.h5"
        build_database(p, f, workers=2, progress=False)
        db = open_database(f)
        interpolate(db, np.radians([1.0]))
        n = assemble(build_structure(load_scenario(p)), np.zeros(1)).n
        models.append((bays, n, db))
    qs = np.radians(np.linspace(0.5, 19.5, queries))
    best = {bays: np.inf for bays, _, _ in models}
    for _ in range(rounds):
        for bays, _, db in models:
            t0 = time.perf_counter()
            for q in qs:
                interpolate(db, np.array([q]))
            best[bays] = min(best[bays], (time.perf_counter() - t0) / len(qs))
    return [{"bays": bays, "n": n, "us": best[bays] * 1e6} for bays, n, _ in models]


#: "Flat" query time: the largest model's query at most this many times the smallest's.
FLAT = 1.5


def summary(w: dict, k: dict, s: dict, qrows: list[dict]) -> list[str]:
    """The README's table (targets of issue 4), from this run's figures."""
    warm = w["cold"] / w["chain"]
    workers = k["t1"] / k["t2"]
    size = s["size"] / s["naive"]
    flat = qrows[-1]["us"] / qrows[0]["us"]

    def verdict(ok: bool) -> str:
        return "pass" if ok else "fail"
    return [
        "| quantity | ours | baseline | ratio | target | result |",
        "|---|---:|---:|---:|---|---|",
        f"| warm-started solves (the build's chains of {w['length']}, {w['n']:,} DOF, 24 "
        f"modes, {w['points']} points) vs the cold solve, both with the per-mode residual test "
        f"and the Sturm check | {w['chain']:.3f} s/point | {w['cold']:.3f} s/point | "
        f"{warm:.2f}x | >= 2x faster | {verdict(warm >= 2)} |",
        f"| the build's accepted warm points ({w['accepted']}/{w['points']}) vs one shift-invert "
        f"factorization and solve (`splu` of K - sigma M and a 28-vector block solve, "
        f"the same points) | {w['warm']:.3f} s/point | {w['floor']:.3f} s/point | "
        f"{w['warm'] / w['floor']:.2f}x | <= 1.3x | {verdict(w['warm'] <= 1.3 * w['floor'])} |",
        f"| the build's chains, every point, vs the same floor | {w['chain']:.3f} s/point | "
        f"{w['floor']:.3f} s/point | {w['chain'] / w['floor']:.2f}x | info | |",
        f"| whole {k['n_points']}-point build, 2 workers vs 1 | {k['t2']:.2f} s | "
        f"{k['t1']:.2f} s | {workers:.2f}x | >= 1.7x | {verdict(workers >= 1.7)} |",
        f"| file size, full shapes not kept, vs naive float64 full shapes | "
        f"{s['size'] / 1e3:,.0f} kB | {s['naive'] / 1e6:.1f} MB | {100 * size:.2f} % | <= 5 % | "
        f"{verdict(size <= 0.05)} |",
        f"| interpolation query, {qrows[-1]['n']:,} vs {qrows[0]['n']:,} DOF (interleaved, "
        f"best of 7) | {qrows[-1]['us']:.1f} us | {qrows[0]['us']:.1f} us | {flat:.2f} | "
        f"flat (<= {FLAT:g}) | {verdict(flat <= FLAT)} |",
    ]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=50)
    ap.add_argument("--chain", type=int, default=None,
                    help="points per chain (default: the build's warm_chain default)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "database-results.md"))
    ap.add_argument("--update-readme", action="store_true",
                    help="write the summary table into README.md between its markers")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        from modal_db.grid import WARM_CHAIN
        w = bench_warm(tmp, args.points, args.chain or WARM_CHAIN)
        k = bench_workers(tmp, args.points)
        s = bench_size(k["file"])
        qrows = bench_query(tmp)
    lines = [
        "# Modal database benchmarks",
        "",
        f"Measured by `benchmarks/bench_database.py` on {os.cpu_count()} cores, "
        f"{time.strftime('%Y-%m-%d')}; all ratios from the same run. Load average at the "
        f"end: {os.getloadavg()[0]:.1f} (the machine is shared; timings are noisy). Command: "
        f"`.venv/bin/python benchmarks/bench_database.py`.",
        "",
        *summary(w, k, s, qrows),
        "",
        f"## Warm against cold solves ({w['n']:,} DOF, {w['points']} grid points, 24 modes, "
        "the per-mode residual test of modal_db.modes)",
        "",
        "| solve | s per point | ratio to cold eigsh |",
        "|---|---|---|",
        f"| cold `eigen_pairs` (ARPACK shift-invert) | {w['cold']:.3f} | 1.00 |",
        f"| the build's chains of {w['length']} (`modal_db.warm.chain_step`): "
        f"{w['accepted']}/{w['tried']} warm starts accepted (a warm point factors K - sigma M "
        f"once, for the Sturm count, the residuals' norm and any Krylov block; a cold point "
        f"factors K and K - sigma M) "
        f"| {w['chain']:.3f} | {w['cold'] / w['chain']:.2f}x faster |",
        f"| the chains' accepted warm points alone | {w['warm']:.3f} | "
        f"{w['cold'] / w['warm']:.2f}x faster |",
        f"| floor: `splu` of K - sigma M and one solve with a block of 28 vectors | "
        f"{w['floor']:.3f} | {w['cold'] / w['floor']:.2f}x faster |",
        "",
        f"Largest eigenvalue deviation of the chain from the cold solve: {w['dev']:.1e} "
        f"(relative); largest per-mode relative residual of the chain's pairs: "
        f"{w['res']:.1e}.",
        "",
        f"## Workers (the same boom and arm, a {k['n_points']}-point `modal-db build`)",
        "",
        f"Whole builds (`build_database`: set-up, pool start, solves, writing, tracking), "
        f"1 worker {k['t1']:.2f} s, 2 workers {k['t2']:.2f} s: speed-up "
        f"{k['t1'] / k['t2']:.2f}x.",
        "",
        "## File size",
        "",
        f"{s['P']} points, n = {s['n']:,}, m = {s['m']}: file {s['size'] / 1e3:.1f} kB "
        f"against {s['naive'] / 1e6:.1f} MB of naive float64 full shapes: "
        f"{100 * s['size'] / s['naive']:.2f} %.",
        "",
        "## Interpolation query time",
        "",
        "| model | DOF | us per query |",
        "|---|---|---|",
    ] + [f"| {r['bays']} bays | {r['n']:,} | {r['us']:.1f} |" for r in qrows] + [
        "",
        f"Ratio largest/smallest model: {qrows[-1]['us'] / qrows[0]['us']:.2f}.",
        ""]
    Path(args.out).write_text("\n".join(lines))
    print("\n".join(lines))
    if args.update_readme:
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from readme_block import write_block
        write_block("bench_database", "\n".join(lines[2:4] + summary(w, k, s, qrows)) + "\n")


if __name__ == "__main__":
    main()
