"""Assembly per configuration and one full-order reference step, this tree against a baseline
revision, side by side in one run.

    .venv/bin/python benchmarks/bench_assembly.py [--baseline REV] [--update-readme]

The baseline (default ``118adc7``, the last commit before the model/data split of issue 11)
is checked out into a temporary git worktree and timed by the same measuring code in a
subprocess whose ``PYTHONPATH`` points at it; this tree is timed the same way, so both run
under the same interpreter, libraries and machine load, one after the other for each case.
Measured, for the shipped L-beam unfold (48 DOF), the same unfold with 3,372 elements per
beam (20,232 DOF; the scenario's ``elements = 8`` replaced in each tree's own copy, as
benchmarks/bench_peers.py makes its meshes) and the lattice boom slew (20,232 DOF):

* ``assemble(structure, q)`` at a configuration off the grid (best of 5 REPEAT calls);
* one step of each full-order reference (``integrate_full_order``, ``method=
  "floating-frame"`` and ``"direct"``, tip point recorded, joint torque on): the time of a
  run of STEPS + 1 time levels minus a run of 1 level, over STEPS (best of REPEAT runs), so
  that what a run does once (this tree's body-axes model, the first factorization) is left
  out; like for like, without the geometric stiffness the baseline does not have, and, for
  this tree's floating-frame, with it (the stress state's static solve per step).

Writes benchmarks/results_assembly.md and, with --update-readme, the README block between
its ``bench_assembly`` markers.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.readme_block import write_block  # noqa: E402

#: (label, scenario, elements per beam or None for the shipped mesh, steps timed)
CASES = (("L-beam unfold", "scenarios/l_beam_unfold.toml", None, 40),
         ("L-beam unfold, 3,372 elements per beam", "scenarios/l_beam_unfold.toml", 3372, 20),
         ("lattice boom slew", "scenarios/lattice_boom_slew.toml", None, 20))
REPEAT = 5

# Runs in a subprocess against the tree given by PYTHONPATH; prints one JSON line.
_MEASURE = r"""
import json, sys, time
import numpy as np
from modal_db import build_structure
from maneuver.scenario import load_scenario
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

def run(nt, method, kg=False):
    t = np.linspace(0.0, 0.01 * max(nt - 1, 1), nt)
    q = q0 + 0.05 * t[:, None] * np.ones((1, nq))
    v = np.full((nt, nq), 0.05)
    a = np.zeros((nt, nq))
    pts = tuple(p.name for p in scen.points)[:1]
    kw = {"geometric": kg} if has_kg else {}
    t0 = time.perf_counter()
    integrate_full_order(st, t, q, v, a, [], method, pts, **kw)
    return time.perf_counter() - t0

def step(method, kg=False):
    run(2, method, kg)
    one = min(run(1, method, kg) for _ in range(repeat))
    many = min(run(steps + 1, method, kg) for _ in range(repeat))
    return (many - one) / steps

out = {"n": int(asm.n), "assemble": best_asm, "step": step("floating-frame"),
       "direct": step("direct")}
if has_kg:
    out["step_kg"] = step("floating-frame", True)
print(json.dumps(out))
"""


def scenario_file(tree: Path, path: str, elements: int | None, folder: Path) -> Path:
    """The tree's own copy of the scenario, with ``elements`` per beam if given."""
    if elements is None:
        return tree / path
    text, k = re.subn(r"^elements = 8$", f"elements = {elements}", (tree / path).read_text(),
                      flags=re.M)
    assert k == 2
    out = folder / f"{tree.name}_{Path(path).stem}_{elements}.toml"
    out.write_text(text)
    return out


def measure(tree: Path, scenario: Path, steps: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), OMP_NUM_THREADS="1",
               OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", _MEASURE, str(scenario), str(steps),
                          str(REPEAT)], cwd=tree, env=env, capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _ms(x: float) -> str:
    return f"{x * 1e3:.2f} ms" if x < 0.1 else f"{x * 1e3:.1f} ms"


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
            for label, path, elements, steps in CASES:
                old = measure(base, scenario_file(base, path, elements, Path(tmp)), steps)
                new = measure(ROOT, scenario_file(ROOT, path, elements, Path(tmp)), steps)
                rows.append((label, new["n"], old, new))
                print(f"{label}: {new['n']} DOF, assemble {_ms(old['assemble'])} -> "
                      f"{_ms(new['assemble'])}, floating-frame step {_ms(old['step'])} -> "
                      f"{_ms(new['step'])}, direct {_ms(old['direct'])} -> "
                      f"{_ms(new['direct'])}", flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT,
                           capture_output=True)
    lines = [f"Command: `.venv/bin/python benchmarks/bench_assembly.py`; baseline {rev} "
             f"(before the model/data split), this tree {head}; {platform.machine()}, "
             f"{os.cpu_count()} cores, Python {platform.python_version()}, one BLAS thread; "
             f"whole run {time.time() - t_start:.0f} s. Best of {REPEAT}; a step is a run of "
             "STEPS + 1 levels minus a run of one, over STEPS.",
             "",
             "| structure | DOF | assemble, before | after | ratio "
             "| floating-frame step, before | after | ratio "
             "| direct step, before | after | ratio | floating-frame with K_G, after |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for label, n, old, new in rows:
        lines.append(f"| {label} | {n:,} | {_ms(old['assemble'])} | {_ms(new['assemble'])} "
                     f"| {old['assemble'] / new['assemble']:.1f}x "
                     f"| {_ms(old['step'])} | {_ms(new['step'])} "
                     f"| {old['step'] / new['step']:.1f}x "
                     f"| {_ms(old['direct'])} | {_ms(new['direct'])} "
                     f"| {old['direct'] / new['direct']:.1f}x "
                     f"| {_ms(new.get('step_kg', float('nan')))} |")
    text = "\n".join(lines) + "\n"
    (ROOT / "benchmarks" / "results_assembly.md").write_text(text)
    print(text)
    if args.update_readme:
        write_block("bench_assembly", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
