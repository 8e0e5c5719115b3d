"""Torque-driven slews, timed: ours against Exudyn's torque-driven run of the same slew, and a
discrete controller against the scripted slew, side by side in one run.

    .venv/bin/python benchmarks/bench_driven.py [--quick] [--update-readme]

Writes benchmarks/results_driven.md (and, with --update-readme, the README's table between
its ``driven`` markers). The structure is the test arm (tests/data/arm_torque.toml: two
flexible links, a payload, 2 modes, the elbow's grid from -45 to 60 deg every 15 deg) with
``ELEMENTS`` elements per link (480 DOF: the ~500 DOF of the target). Two slews, both moving
the shoulder 20 deg and the elbow 30 deg (polynomial-345), both PD with the feed-forward and a
0.5 kg m^2 rotor at each joint:

* ``fast``: the tests' PD slew (0.25 s move, 0.3 s simulated, kp = 2000 / 800 N m/rad), the
  law continuous;
* ``sampled``: a 1 s move, 1.5 s simulated, kp = 400 / 160, kd = 60 / 24, the law sampled at
  100 Hz (``sample_period = 0.01``, a zero-order hold; the fast slew's gains are unstable
  sampled at 100 Hz).

For each, in-process (imports excluded, best of ``REPEAT`` in wall time and, for our own
runs, in CPU time, the figure a shared, loaded machine moves least; the database built once
before, not timed): (b) one more run of ours (``run_slew``, system modes: the driven integration
and the system-modes pass that makes the outputs), with the adaptive integrator (DOP853 at
1e-9) and the stepped one; for ``fast`` also (c) Exudyn's torque-driven run of the same slew
at the same mesh (``--method exudyn --exudyn-split 1``), its model build and solve
(``engine_wall_s``), with the error of ours against it (joint angles against the slew
angle, the tip's elastic displacement against its peak); for ``sampled`` also the scripted
slew (the same structure, database and references, the joints following their scripts,
without ``[control]``).

BLAS runs single-threaded (``OPENBLAS_NUM_THREADS=1``, set before NumPy loads, as the tests
do): this shared 2-core machine's second OpenBLAS thread made one 8 x 8 matrix exponential
1 ms instead of 55 us while other jobs ran. Exudyn's solver does not use BLAS.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from maneuver.results import elastic_difference  # noqa: E402
from maneuver.run import run_slew  # noqa: E402
from maneuver.scenario import load_scenario  # noqa: E402
from modal_db.assembly import assemble  # noqa: E402
from modal_db.build import build_database  # noqa: E402
from modal_db.structure import build_structure  # noqa: E402

sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_peers import timed  # noqa: E402  (best of repeat, one timer for the benchmarks)

ELEMENTS = 80
REPEAT = 3
QUIET = dict(log=lambda m: None, fps=None)

GRID = """
[database]
modes = 2
guard = 0
[database.joints.elbow]
from_deg = -45.0
to_deg = 60.0
step_deg = 15.0
"""

MOVES = """
[slew]
duration = {duration}
[[slew.joints.shoulder]]
type = "move"
to_deg = 20.0
duration = {move}
profile = "polynomial-345"
[[slew.joints.elbow]]
type = "move"
to_deg = 30.0
duration = {move}
profile = "polynomial-345"
"""

LAW = """
[control]
integrator = "{integrator}"
[control.joints.shoulder]
law = "pd"
kp = {kp1}
kd = {kd1}
feedforward = true
rotor_inertia = 0.5
{sampled}
[control.joints.elbow]
law = "pd"
kp = {kp2}
kd = {kd2}
feedforward = true
rotor_inertia = 0.5
{sampled}
"""

SLEWS = {
    "fast": dict(duration=0.3, move=0.25, kp1=2000.0, kd1=200.0, kp2=800.0, kd2=80.0,
                 sampled=""),
    "sampled": dict(duration=1.5, move=1.0, kp1=400.0, kd1=60.0, kp2=160.0, kd2=24.0,
                    sampled="sample_period = 0.01"),
}


def scenario(folder: Path, name: str, integrator: str | None, elements: int) -> Path:
    """The arm with ``elements`` per link, slew ``name`` (SLEWS), driven by the integrator
    (None: scripted, no [control])."""
    text = (ROOT / "tests" / "data" / "arm_torque.toml").read_text()
    text = text.replace("elements = 4", f"elements = {elements}")
    c = SLEWS[name]
    text += GRID + MOVES.format(**c)
    if integrator is not None:
        text += LAW.format(integrator=integrator, **c)
    p = folder / f"{name}_{integrator or 'scripted'}.toml"
    p.write_text(text)
    return p


def joint_error(ours, engine) -> float:
    """max |q - q_engine| over both joints against each one's slew angle (20, 30 deg)."""
    return max(float(np.abs(np.interp(engine.t, ours.t, ours.q[:, j]) - engine.q[:, j]).max())
               / math.radians(deg) for j, deg in enumerate((20.0, 30.0)))


def measure(folder: Path, repeat: int, elements: int) -> dict:
    db = folder / "arm.db.h5"
    first = scenario(folder, "fast", "adaptive", elements)
    dof = assemble(build_structure(load_scenario(first)), load_scenario(first).q0).n
    build_database(first, db, workers=None, progress=False)
    out = dict(dof=dof, elements=elements)
    for name in SLEWS:
        for integrator in ("adaptive", "stepped", None):
            if name == "fast" and integrator is None:
                continue
            scen = load_scenario(scenario(folder, name, integrator, elements))
            cpu = []

            def run(scen=scen, cpu=cpu):  # each run's CPU time beside timed's wall time
                c0 = time.process_time()
                r = run_slew(scen, "system-modes", str(db), **QUIET)
                cpu.append(time.process_time() - c0)
                return r
            out[name, integrator] = timed(run, repeat) + (min(cpu),)
            print(f"{name} {integrator or 'scripted'}: {out[name, integrator][0]:.3f} s, "
                  f"CPU {min(cpu):.3f} s", flush=True)
    scen = load_scenario(scenario(folder, "fast", "adaptive", elements))
    best, ex = np.inf, None
    for _ in range(repeat):
        ex = run_slew(scen, "exudyn", **QUIET, engine_options={"split": 1})
        best = min(best, float(ex.attrs["engine_wall_s"]))
        if best > 10:
            break
    out["exudyn"] = (best, ex)
    print(f"exudyn: {best:.2f} s", flush=True)
    return out


def tables(r: dict) -> list[str]:
    ex_s, ex = r["exudyn"]
    lines = ["| PD slew, 0.3 s, continuous law | DOF | (b) one more run of ours [s] | "
             "(b) CPU [s] | (c) Exudyn [s] | (c)/(b) | joints vs Exudyn | tip vs Exudyn |",
             "|---|---|---|---|---|---|---|---|"]
    for integ in ("adaptive", "stepped"):
        b, ours, b_cpu = r["fast", integ]
        lines.append(f"| {integ} | {r['dof']:,} | {b:.3f} | {b_cpu:.3f} | {ex_s:.2f} | "
                     f"**{ex_s / b:.1f}x** | {100 * joint_error(ours, ex):.3f} % | "
                     f"{100 * elastic_difference(ours, ex, 'tip'):.2f} % |")
    sc, scripted, sc_cpu = r["sampled", None]
    T = float(scripted.t[-1])
    lines += ["", "| PD slew, 1.5 s, law sampled at 100 Hz | driven [s] | scripted [s] | "
              "driven per simulated s [s] | scripted per simulated s [s] | driven / scripted | "
              "CPU: driven, scripted [s] | CPU: driven / scripted |",
              "|---|---|---|---|---|---|---|---|"]
    for integ in ("adaptive", "stepped"):
        d, _, d_cpu = r["sampled", integ]
        lines.append(f"| {integ} | {d:.3f} | {sc:.3f} | {d / T:.3f} | {sc / T:.3f} | "
                     f"**{d / sc:.1f}x** | {d_cpu:.3f}, {sc_cpu:.3f} | {d_cpu / sc_cpu:.1f}x |")
    best_fast = max(ex_s / r["fast", i][0] for i in ("adaptive", "stepped"))
    best_sampled = min(r["sampled", i][0] for i in ("adaptive", "stepped")) / sc
    best_cpu = min(r["sampled", i][2] for i in ("adaptive", "stepped")) / sc_cpu
    lines += ["", "| target | figure | result |", "|---|---|---|",
              f"| one more closed-loop (PD) run >= 100x faster than Exudyn's torque-driven run "
              f"at ~500 DOF (in-process) | {best_fast:.1f}x at {r['dof']:,} DOF | "
              f"{'pass' if best_fast >= 100 else 'fail'} |",
              f"| a 100 Hz discrete controller at most 2x the scripted slew's time per "
              f"simulated second | {best_sampled:.1f}x (CPU {best_cpu:.1f}x) | "
              f"{'pass' if best_sampled <= 2 else 'fail'} |"]
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="8 elements per link, one repeat")
    ap.add_argument("--update-readme", action="store_true")
    args = ap.parse_args()
    import exudyn
    elements = 8 if args.quick else ELEMENTS
    repeat = 1 if args.quick else REPEAT
    with tempfile.TemporaryDirectory() as d:
        r = measure(Path(d), repeat, elements)
    load = os.getloadavg()
    head = (f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} at the end, Python "
            f"{platform.python_version()}, Exudyn {exudyn.__version__}, BLAS single-threaded. "
            f"{r['elements']} elements per link. Command: `.venv/bin/python "
            f"benchmarks/bench_driven.py{' --quick' if args.quick else ''}`.")
    text = "\n".join([head, ""] + tables(r)) + "\n"
    print(text)
    (ROOT / "benchmarks" / "results_driven.md").write_text(
        "# Torque-driven slews against Exudyn and the scripted slew "
        "(benchmarks/bench_driven.py)\n\n" + text)
    if args.update_readme:
        from readme_block import write_block
        write_block("driven", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
