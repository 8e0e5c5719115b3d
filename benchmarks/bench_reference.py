"""Slew accuracy against the independent engine: system modes and floating-frame, both
measured against Exudyn, on the unfold rate sweep and every shipped planar slew.

    .venv/bin/python benchmarks/bench_reference.py [--no-floating] [--update-readme]

Writes benchmarks/results_reference.md (and, with --update-readme, the README's table between
its ``bench_reference`` markers). Each figure is max |diff| / peak of the tip's (or each
output point's) elastic displacement, at the other method's samples with Exudyn's run
interpolated there (:func:`maneuver.results.elastic_difference`), and the same for the joint
torque. The tests (tests/test_exudyn.py) hold the system-modes figures; floating-frame (our
own full-order reference: linear in the elastic DOFs, with Coriolis, centrifugal, Euler and
geometric-stiffness terms since issue 12) stands beside them. It is slow (Newmark with a
re-assembly per step): ``--no-floating`` leaves it out.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from unfold_sweep import CASES, DURATIONS, rate_ratio, unfold_variant  # noqa: E402

from maneuver.results import elastic_difference, torque_difference  # noqa: E402
from maneuver.run import run_slew  # noqa: E402
from modal_db.build import build_database  # noqa: E402
from modal_db.database import open_database  # noqa: E402
from modal_db.scenario import load_scenario  # noqa: E402

QUIET = dict(log=lambda m: None, fps=None)
SHIPPED = ("l_beam_unfold.toml", "l_beam_unfold_fast.toml", "two_link_arm.toml",
           "spacecraft_array_slew.toml", "arm_3d_slew.toml")


def torque_diff(a, ref) -> float:
    """The worst joint's torque difference (0 without joints)."""
    return max((torque_difference(a, ref, j) for j in range(ref.torque.shape[1])),
               default=0.0)


def compare(scen, db: Path, floating: bool) -> dict:
    ex = run_slew(scen, "exudyn", **QUIET)
    sm = run_slew(scen, "system-modes", str(db), **QUIET)
    ff = None
    if floating:
        t0 = time.perf_counter()
        ff = run_slew(scen, "floating-frame", **QUIET)
        ff.attrs["wall"] = time.perf_counter() - t0
    out = {"points": {}}
    for p in ex.elastic:
        out["points"][p] = (elastic_difference(sm, ex, p),
                            elastic_difference(ff, ex, p) if ff else None,
                            float(np.linalg.norm(ex.elastic[p], axis=1).max()))
    out["torque"] = (torque_diff(sm, ex), torque_diff(ff, ex) if ff else None)
    return out


def pct(x) -> str:
    return "not run" if x is None else f"{100 * x:.2f} %"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--no-floating", action="store_true")
    ap.add_argument("--update-readme", action="store_true")
    args = ap.parse_args()
    floating = not args.no_floating
    rows = ["| slew | rate ratio | output | peak [m] | system modes vs Exudyn | "
            "floating-frame vs Exudyn | torque: system modes / floating-frame |",
            "|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        for case in CASES:
            db = d / f"db{case}.h5"
            build_database(unfold_variant(d, DURATIONS[0], case), db, progress=False)
            f1 = float(open_database(db).data["omega"][:, 0].min() / (2 * np.pi))
            for T in DURATIONS:
                r = compare(load_scenario(unfold_variant(d, T, case)), db, floating)
                (sm, ff, peak), = r["points"].values()
                rows.append(f"| unfold, case {case}, T = {T:g} s | {rate_ratio(T, f1):.3g} | "
                            f"tip | {peak:.3g} | {pct(sm)} | {pct(ff)} | "
                            f"{pct(r['torque'][0])} / {pct(r['torque'][1])} |")
                print(rows[-1], flush=True)
        for name in SHIPPED:
            p = Path(shutil.copy(ROOT / "scenarios" / name, d / name))
            build_database(p, d / (name + ".h5"), progress=False)
            r = compare(load_scenario(p), d / (name + ".h5"), floating)
            for point, (sm, ff, peak) in r["points"].items():
                rows.append(f"| `{name}` | | {point} | {peak:.3g} | {pct(sm)} | {pct(ff)} | "
                            f"{pct(r['torque'][0])} / {pct(r['torque'][1])} |")
                print(rows[-1], flush=True)
    text = ("Command: `.venv/bin/python benchmarks/bench_reference.py`"
            + (" --no-floating" if not floating else "") + ". Max |diff| / peak of the "
            "Exudyn run; torque: the worst joint.\n\n" + "\n".join(rows) + "\n")
    (ROOT / "benchmarks" / "results_reference.md").write_text(
        "# Slew accuracy against Exudyn (benchmarks/bench_reference.py)\n\n" + text)
    if args.update_readme:
        from readme_block import write_block
        write_block("bench_reference", text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
