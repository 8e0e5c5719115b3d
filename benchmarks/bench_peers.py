"""Ours against an existing engine (Exudyn), side by side in one run, over a growing mesh.

    .venv/bin/python benchmarks/bench_peers.py [--quick] [--update-readme]

Writes benchmarks/results_peers.md (and, with --update-readme, the README's table between
its ``bench_peers`` markers). For each mesh of the shipped L-beam unfold (cycloidal 90 -> 0
deg in 25.7 s, 40 s simulated; ``elements`` = 8, 32, 128, 512 per beam, the database grid
unchanged) it times, each as a whole process (``maneuver run ...``, Python start-up included)
and in-process (the same API call, imports excluded):

(a) our whole first run: database build plus the system-modes slew;
(b) one more slew on the existing database;
(c) Exudyn's run of the same structure, slew and loads at the same mesh
    (``--method exudyn --exudyn-split 1``: one geometrically exact element per FE element);
    in-process, Exudyn's own model build and solve only.

and the error of each against the finest Exudyn run (max |diff| / peak of the tip's elastic
displacement). Whole-process times are the best of ``REPEAT`` runs (one for runs over 10 s),
in-process times likewise; the machine is shared, so the minimum is the least disturbed.

Targets (issue 10): (c) / (b) >= 100 from ~500 DOF up, >= 1000 at 5,000 DOF and more, at
<= 1 % of the peak; (a) no slower than (c) at the paper's mesh (8 elements per beam).

The same for the shipped 3D arm (``scenarios/arm_3d_slew.toml`` with ``[slew] model =
"complete"``, 16 and 420 elements per link: 192 and 5,052 DOF), against its own finest
Exudyn run, on the scenario's whole slew (4 s of motion, 2 s of free vibration) for both
engines and both meshes: the per-slew ratio of the target is then measured on the very slew
the 16-element row and the tests use, not on a shortened one (a shorter slew would also
lower the ratio, our per-slew time being mostly fixed costs). There Exudyn runs once, as a
whole process, and its in-process time is the model build and solve it records
(``engine_wall_s``): at 5,052 DOF one run is ~28,000 steps. (Before
``maneuver.exudyn_engine.newton_abs_tol`` the 5,052-DOF run never finished: Newton's
absolute tolerance was below the round-off of the residual from ~300 elements per link on,
and Exudyn kept reducing its step; stopped after 44 CPU minutes.)

    .venv/bin/python benchmarks/bench_peers.py --only spatial   # the 3D rows alone
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from maneuver.results import elastic_difference, read_results  # noqa: E402
from maneuver.run import run_slew  # noqa: E402
from maneuver.scenario import load_scenario  # noqa: E402
from modal_db.assembly import assemble  # noqa: E402
from modal_db.build import build_database  # noqa: E402
from modal_db.structure import build_structure  # noqa: E402

MESHES = (8, 32, 128, 512)
MESHES_3D = (16, 420)
REPEAT = 3
BIN = Path(sys.executable).parent
QUIET = dict(log=lambda m: None, fps=None)


def variant(folder: Path, n: int, name: str = "l_beam_unfold") -> Path:
    """The shipped scenario ``name`` with n elements in each of its two beams."""
    text = (ROOT / "scenarios" / f"{name}.toml").read_text()
    text, k = re.subn(r"^elements = 8$", f"elements = {n}", text, flags=re.M)
    assert k == 2
    if name == "arm_3d_slew":
        # The 3D arm with the complete model (``[slew] model = "complete"``): the setting a
        # user would choose for it, 0.70 % of the peak from Exudyn against the quasistatic
        # model's 1.13 % (README, "The complete model"; tests/test_exudyn.py).
        text, k = re.subn(r"^\[slew\]$", '[slew]\nmodel = "complete"', text, flags=re.M)
        assert k == 1
    p = folder / f"{name}_{n}.toml"
    p.write_text(text)
    return p


def wall(cmd: list[str], repeat: int, before=None) -> float:
    """Best wall time of a whole process (s); ``before`` runs ahead of each (not timed)."""
    best = np.inf
    for _ in range(repeat):
        if before:
            before()
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, env=dict(os.environ))
        best = min(best, time.perf_counter() - t0)
        if best > 10:
            break
    return best


def timed(fn, repeat: int):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
        if best > 10:
            break
    return best, out


def tip_error(a, ref) -> float:
    return elastic_difference(a, ref, "tip")


def measure(folder: Path, n: int, repeat: int, name: str = "l_beam_unfold") -> dict:
    p = variant(folder, n, name)
    spatial = name != "l_beam_unfold"
    scen = load_scenario(p)
    dof = assemble(build_structure(scen), scen.q0).n
    db = p.with_suffix(".db.h5")  # the default cached database of `maneuver run`
    out = folder / f"r{n}.h5"

    def fresh():
        db.unlink(missing_ok=True)

    mr = str(BIN / "maneuver")
    a_proc = wall([mr, "run", str(p), "-o", str(out)], repeat, before=fresh)
    b_proc = wall([mr, "run", str(p), "-o", str(out)], repeat)
    ex_out = folder / f"ex{n}.h5"
    c_proc = wall([mr, "run", str(p), "--method", "exudyn", "--exudyn-split", "1", "-o",
                   str(ex_out)], 1 if spatial else repeat)

    def first():
        fresh()
        build_database(p, db, progress=False)
        return run_slew(scen, "system-modes", str(db), **QUIET)
    a_in, _ = timed(first, repeat)
    b_in, sm = timed(lambda: run_slew(scen, "system-modes", str(db), **QUIET), repeat)
    # Exudyn in-process: its model build and solve (``engine_wall_s``), without the
    # post-processing of its outputs into ours that the whole process includes.
    c_in, ex = np.inf, None
    if spatial:  # the whole process's own record (module docstring)
        ex = read_results(ex_out)
        c_in = float(ex.attrs["engine_wall_s"])
    for _ in range(0 if spatial else repeat):
        ex = run_slew(scen, "exudyn", **QUIET, engine_options={"split": 1})
        c_in = min(c_in, float(ex.attrs["engine_wall_s"]))
        if c_in > 10:
            break
    return dict(n=n, dof=dof, a_proc=a_proc, b_proc=b_proc, c_proc=c_proc, a_in=a_in,
                b_in=b_in, c_in=c_in, sm=sm, ex=ex, name=name)


def table(rows: list[dict]) -> list[str]:
    ref = rows[-1]["ex"]
    unit = "beam" if rows[0]["name"] == "l_beam_unfold" else "link"
    lines = [f"| elements per {unit} | DOF | (a) our first run, process / in-process [s] | "
             "(b) one more slew [s] | (c) Exudyn [s] | (c)/(b) in-process | "
             "(c)/(b) process | (c)/(a) process | ours vs finest Exudyn | Exudyn vs finest |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        e_sm = tip_error(r["sm"], ref)
        e_ex = tip_error(r["ex"], ref) if r is not rows[-1] else 0.0
        lines.append(f"| {r['n']} | {r['dof']:,} | {r['a_proc']:.2f} / {r['a_in']:.3f} | "
                     f"{r['b_proc']:.2f} / {r['b_in']:.3f} | {r['c_proc']:.2f} / "
                     f"{r['c_in']:.2f} | **{r['c_in'] / r['b_in']:.0f}x** | "
                     f"{r['c_proc'] / r['b_proc']:.1f}x | {r['c_proc'] / r['a_proc']:.2f}x | "
                     f"{100 * e_sm:.2f} % | "
                     f"{'(reference)' if r is rows[-1] else f'{100 * e_ex:.2f} %'} |")
    return lines


def verdicts(rows: list[dict], spatial: list[dict]) -> list[str]:
    """The issue's targets against the rows (planar, then 3D), one line each."""
    out = ["| target | figure | result |", "|---|---|---|"]
    if rows:
        out += _planar_verdicts(rows)
    for r in spatial:
        x = r["c_in"] / r["b_in"]
        if r["dof"] >= 5000:
            out.append(f"| one more slew >= 1000x faster than Exudyn at 5,000 DOF and more "
                       f"(3D arm, in-process) | {x:.0f}x at {r['dof']:,} DOF | "
                       f"{'pass' if x >= 1000 else 'fail'} |")
        e = tip_error(r["sm"], spatial[-1]["ex"])
        out.append(f"| ours within 1 % of the peak of the finest Exudyn run, 3D arm, {r['n']} "
                   f"elements per link | {100 * e:.2f} % | {'pass' if e <= 0.01 else 'fail'} |")
    return out


def _planar_verdicts(rows: list[dict]) -> list[str]:
    ref = rows[-1]["ex"]
    out = []
    for r in rows:
        if r["dof"] >= 500:
            x = r["c_in"] / r["b_in"]
            out.append(f"| one more slew >= 100x faster than Exudyn from ~500 DOF (in-process) "
                       f"| {x:.0f}x at {r['dof']:,} DOF | {'pass' if x >= 100 else 'fail'} |")
    first = rows[0]
    out.append(f"| our whole first run no slower than Exudyn's at {first['n']} elements per "
               f"beam (whole processes) | {first['a_proc']:.2f} s against "
               f"{first['c_proc']:.2f} s | "
               f"{'pass' if first['a_proc'] <= first['c_proc'] else 'fail'} |")
    for r in rows:
        e = tip_error(r["sm"], ref)
        out.append(f"| ours within 1 % of the peak of the finest Exudyn run, {r['n']} elements "
                   f"per beam | {100 * e:.2f} % | {'pass' if e <= 0.01 else 'fail'} |")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="meshes 8 and 32 only, one repeat")
    ap.add_argument("--only", choices=("planar", "spatial"), help="one of the two tables")
    ap.add_argument("--update-readme", action="store_true")
    args = ap.parse_args()
    meshes = MESHES[:2] if args.quick else MESHES
    meshes_3d = MESHES_3D[:1] if args.quick else MESHES_3D
    repeat = 1 if args.quick else REPEAT
    import exudyn
    head = (f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"Python {platform.python_version()}, Exudyn {exudyn.__version__}. Command: "
            f"`.venv/bin/python benchmarks/bench_peers.py"
            + (" --quick" if args.quick else ""))
    with tempfile.TemporaryDirectory() as d:
        # One table, results file and README block per structure (planar unfold, 3D arm).
        for name, sizes, key, only in (("l_beam_unfold", meshes, "peers", "planar"),
                                       ("arm_3d_slew", meshes_3d, "peers_3d", "spatial")):
            if args.only and args.only != only:
                continue
            rows = []
            for n in sizes:
                rows.append(measure(Path(d), n, repeat, name))
                r = rows[-1]
                print(f"{name} {n:4d} el {r['dof']:6d} DOF: (a) {r['a_proc']:.2f}/"
                      f"{r['a_in']:.3f} s  (b) {r['b_proc']:.2f}/{r['b_in']:.3f} s  (c) "
                      f"{r['c_proc']:.2f}/{r['c_in']:.2f} s", flush=True)
            planar = only == "planar"
            lines = table(rows) + [""] + verdicts(rows if planar else [],
                                                  [] if planar else rows)
            text = "\n".join([head + f" --only {only}`.", ""] + lines) + "\n"
            print(text)
            (ROOT / "benchmarks" / f"results_{key}.md").write_text(
                f"# Ours against Exudyn, {'planar unfold' if planar else '3D arm'} "
                "(benchmarks/bench_peers.py)\n\n" + text)
            if args.update_readme:
                from readme_block import write_block
                write_block(f"bench_{key}", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
