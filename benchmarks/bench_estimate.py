"""What the error estimate's grid, modes and mesh parts cost, and what ``refine`` costs when the
database already meets the tolerance, measured side by side in one run.

    .venv/bin/python benchmarks/bench_estimate.py [--repeats N] [--update-readme]

Writes benchmarks/results_estimate.md (and, with --update-readme, the block of
benchmarks/README.md). For each shipped slew below, on a database built beforehand (the build
is not timed), in-process and warm (the first run of each kind discarded):

* ``without``: ``maneuver.run.run_slew`` with the estimate's grid and modes parts switched
  off (``maneuver.method_system_modes.with_estimate_parts`` replaced by the identity for the
  measurement only): what a slew cost before those parts existed;
* ``with``: ``run_slew`` with the grid part (one more integration on the coarsened
  database) and the modes part (one more with the guard modes), the mesh part switched off
  (``maneuver.mesh_error.mesh_estimate`` replaced by ``None``'s);
* ``mesh``: ``run_slew`` as shipped, the mesh part too (two eigen-solves of the mesh twice
  as fine and one more integration);
* ``refine``: ``run_slew(..., tolerance=<the slew's own tolerance>)`` on a database that
  meets it: the refinement's check only (no point added).

Targets: with / without <= 2; refine / mesh <= 1.05 (it pays nothing but the check); the
mesh part's own cost, mesh / with, has none.
Times are the minimum over ``--repeats`` runs of each kind, interleaved.
"""

from __future__ import annotations

import argparse
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from readme_block import write_block  # noqa: E402

import maneuver.mesh_error as mesh_module  # noqa: E402
import maneuver.method_system_modes as modes_module  # noqa: E402
import maneuver.run as run_module  # noqa: E402
from maneuver.scenario import load_scenario  # noqa: E402
from modal_db.build import build_database  # noqa: E402

SLEWS = ("l_beam_unfold.toml", "two_link_arm.toml", "arm_3d_slew.toml")
QUIET = dict(log=None, fps=0)


def measure(name: str, tmp: Path, repeats: int) -> dict:
    p = Path(shutil.copy(ROOT / "scenarios" / name, tmp / name))
    db = tmp / (p.stem + ".db.h5")
    build_database(p, db, workers=2, progress=False)
    scen = load_scenario(p)
    tol = None
    real = modes_module.with_estimate_parts

    def without():
        modes_module.with_estimate_parts = lambda run, *a: run
        try:
            return run_module.run_slew(scen, "system-modes", str(db), **QUIET)
        finally:
            modes_module.with_estimate_parts = real

    def no_mesh():
        keep = mesh_module.mesh_estimate
        mesh_module.mesh_estimate = lambda *a: None
        try:
            return run_module.run_slew(scen, "system-modes", str(db), **QUIET)
        finally:
            mesh_module.mesh_estimate = keep

    def shipped():
        return run_module.run_slew(scen, "system-modes", str(db), **QUIET)

    def refine():
        return run_module.run_slew(scen, "system-modes", str(db), tolerance=tol, **QUIET)

    r = shipped()
    tol = float(r.attrs["tolerance"])
    best = {k: float("inf") for k in ("without", "with", "with_mesh", "refine")}
    for i in range(repeats + 1):  # the first round warms every path and is discarded
        for key, fn in (("without", without), ("with", no_mesh), ("with_mesh", shipped),
                        ("refine", refine)):
            t0 = time.perf_counter()
            fn()
            if i:
                best[key] = min(best[key], time.perf_counter() - t0)
    best["steps"] = len(r.t)
    best["grid"] = float(r.monitor["estimate_grid"].max()) if "estimate_grid" in r.monitor \
        else float("nan")
    best["modes"] = float(r.monitor["estimate_modes"].max()) \
        if "estimate_modes" in r.monitor else float("nan")
    best["mesh"] = float(r.monitor["estimate_mesh"].max()) \
        if "estimate_mesh" in r.monitor else float("nan")
    return best


def table(rows: dict) -> str:
    out = ["| slew | steps | without [s] | with [s] | with / without (<= 2) | with mesh [s] "
           "| mesh / with | refine [s] | refine / with mesh (<= 1.05) | grid part | "
           "modes part | mesh part |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        a, b, m, c = r["without"], r["with"], r["with_mesh"], r["refine"]
        out.append(f"| {name} | {r['steps']} | {a:.3f} | {b:.3f} | {b / a:.2f} "
                   f"({'pass' if b / a <= 2 else 'fail'}) | {m:.3f} | {m / b:.2f} | "
                   f"{c:.3f} | {c / m:.2f} "
                   f"({'pass' if c / m <= 1.05 else 'fail'}) | {100 * r['grid']:.3g} % | "
                   f"{100 * r['modes']:.3g} % | {100 * r['mesh']:.3g} % |")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--update-readme", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        rows = {name: measure(name, Path(d), args.repeats) for name in SLEWS}
    text = (f"{table(rows)}\n\nMeasured {time.strftime('%Y-%m-%d')} on {platform.node()} "
            f"({platform.processor() or platform.machine()}), minimum of {args.repeats} "
            "interleaved runs of each kind, in-process; command: "
            "`.venv/bin/python benchmarks/bench_estimate.py --update-readme`.\n")
    (ROOT / "benchmarks" / "results_estimate.md").write_text(text)
    print(text)
    if args.update_readme:
        write_block("bench_estimate", text)


if __name__ == "__main__":
    main()
