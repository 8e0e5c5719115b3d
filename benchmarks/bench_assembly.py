"""Assembly per configuration and one full-order reference step, this tree against a baseline
revision, side by side in one run.

    .venv/bin/python benchmarks/bench_assembly.py [--baseline REV] [--update-readme]

The baseline (default ``118adc7``, the last commit before the model/data split of issue 11)
is checked out into a temporary git worktree and timed by the same measuring code in a
subprocess whose ``PYTHONPATH`` points at it; this tree is timed the same way, so both run
under the same interpreter, libraries and machine load, interleaved. Measured, for the
shipped L-beam unfold (48 DOF) and the lattice boom slew (20,232 DOF):

* ``assemble(structure, q)`` at a configuration off the grid (best of 5 REPEAT calls);
* one step of the floating-frame full-order reference (``integrate_full_order``,
  ``method="floating-frame"``, tip point recorded, joint torque on): the time of a run of
  STEPS + 1 time levels minus a run of 1 level, over STEPS (best of REPEAT runs); like for
  like, without the geometric stiffness the baseline does not have, and, for this tree, with
  it (one more sparse solve per step).

Writes benchmarks/results_assembly.md and, with --update-readme, the README block between
its ``bench_assembly`` markers.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.readme_block import write_block  # noqa: E402

CASES = (("L-beam unfold", "scenarios/l_beam_unfold.toml", 40),
         ("lattice boom slew", "scenarios/lattice_boom_slew.toml", 4))
REPEAT = 5

# Runs in a subprocess against the tree given by PYTHONPATH; prints one JSON line.
_MEASURE = r"""
import json, sys, time
import numpy as np
from modal_db import build_structure, load_scenario
from modal_db.assembly import assemble
from maneuver.fullorder import integrate_full_order

path, steps, repeat = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
scen = load_scenario(path)
st = build_structure(scen)
nq = len(scen.movable)
q0 = np.array(scen.q0, float) + 0.1
asm = assemble(st, q0)

def timed_assemble():
    t0 = time.perf_counter()
    assemble(st, q0)
    return time.perf_counter() - t0

best_asm = min(timed_assemble() for _ in range(5 * repeat))

import inspect
has_kg = "geometric" in inspect.signature(integrate_full_order).parameters

def run(nt, kg=False):
    t = np.linspace(0.0, 0.01 * max(nt - 1, 1), nt)
    q = q0 + 0.05 * t[:, None] * np.ones((1, nq))
    v = np.full((nt, nq), 0.05)
    a = np.zeros((nt, nq))
    pts = tuple(p.name for p in scen.points)[:1]
    kw = {"geometric": kg} if has_kg else {}
    t0 = time.perf_counter()
    integrate_full_order(st, t, q, v, a, [], "floating-frame", pts, **kw)
    return time.perf_counter() - t0

def step(kg=False):
    run(2, kg)
    one = min(run(1, kg) for _ in range(repeat))
    many = min(run(steps + 1, kg) for _ in range(repeat))
    return (many - one) / steps

out = {"n": int(asm.n), "assemble": best_asm, "step": step(False)}
if has_kg:
    out["step_kg"] = step(True)
print(json.dumps(out))
"""


def measure(tree: Path, path: str, steps: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), OMP_NUM_THREADS="1",
               OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", _MEASURE, str(tree / path), str(steps),
                          str(REPEAT)], cwd=tree, env=env, capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--baseline", default="118adc7")
    ap.add_argument("--update-readme", action="store_true")
    args = ap.parse_args(argv)
    rev = subprocess.run(["git", "rev-parse", "--short", args.baseline], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout.strip()
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                          capture_output=True, text=True, check=True).stdout.strip()
    rows = []
    t_start = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "baseline"
        subprocess.run(["git", "worktree", "add", "--detach", str(base), rev], cwd=ROOT,
                       capture_output=True, check=True)
        try:
            for label, path, steps in CASES:
                old = measure(base, path, steps)
                new = measure(ROOT, path, steps)
                rows.append((label, new["n"], old, new))
                print(f"{label}: {new['n']} DOF, assemble {old['assemble'] * 1e3:.2f} -> "
                      f"{new['assemble'] * 1e3:.2f} ms, step {old['step'] * 1e3:.1f} -> "
                      f"{new['step'] * 1e3:.1f} ms", flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT,
                           capture_output=True)
    lines = [f"Command: `.venv/bin/python benchmarks/bench_assembly.py`; baseline {rev} "
             f"(before the model/data split), this tree {head}; {platform.machine()}, "
             f"{os.cpu_count()} cores, Python {platform.python_version()}, one BLAS thread; "
             f"whole run {time.time() - t_start:.0f} s. Best of {REPEAT}.",
             "",
             "| structure | DOF | assemble, before | after | ratio "
             "| floating-frame step, before | after | ratio | after, with K_G |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for label, n, old, new in rows:
        lines.append(f"| {label} | {n:,} | {old['assemble'] * 1e3:.2f} ms "
                     f"| {new['assemble'] * 1e3:.2f} ms | {old['assemble'] / new['assemble']:.1f}x "
                     f"| {old['step'] * 1e3:.1f} ms | {new['step'] * 1e3:.1f} ms "
                     f"| {old['step'] / new['step']:.1f}x "
                     f"| {new.get('step_kg', float('nan')) * 1e3:.1f} ms |")
    text = "\n".join(lines) + "\n"
    (ROOT / "benchmarks" / "results_assembly.md").write_text(text)
    print(text)
    if args.update_readme:
        write_block("bench_assembly", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
