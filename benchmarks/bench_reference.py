"""Slew accuracy against the independent engine: system modes and floating-frame, both
measured against Exudyn, on the unfold rate sweep and every shipped planar slew.

    .venv/bin/python benchmarks/bench_reference.py [--no-floating] [--update-readme]

Writes benchmarks/results_reference.md (and, with --update-readme, the README's table between
its ``bench_reference`` markers). Each figure is max |diff| / peak of the tip's (or each
output point's) elastic displacement, the other method interpolated onto Exudyn's steps, and
the same for the joint torque. The figures the tests hold (tests/test_exudyn.py) are the
system-modes ones; floating-frame (our own full-order reference, linear, without geometric
stiffening) is shown beside them because it was the yardstick before issue 10. It is slow
(Newmark with a re-assembly per step): ``--no-floating`` leaves it out.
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

from maneuver.run import run_slew  # noqa: E402
from modal_db.build import build_database  # noqa: E402
from modal_db.database import open_database  # noqa: E402
from modal_db.scenario import load_scenario  # noqa: E402

QUIET = dict(log=lambda m: None, fps=None)
SHIPPED = ("l_beam_unfold.toml", "l_beam_unfold_fast.toml", "two_link_arm.toml",
           "spacecraft_array_slew.toml")


def diff(a, ref, point: str) -> float:
    y = np.column_stack([np.interp(ref.t, a.t, a.elastic[point][:, k]) for k in range(3)])
    return float(np.abs(y - ref.elastic[point]).max()
                 / np.linalg.norm(ref.elastic[point], axis=1).max())


def torque_diff(a, ref) -> float:
    if not ref.torque.shape[1]:
        return 0.0
    out = []
    for j in range(ref.torque.shape[1]):
        y = np.interp(ref.t, a.t, a.torque[:, j])
        out.append(np.abs(y - ref.torque[:, j]).max() / np.abs(ref.torque[:, j]).max())
    return float(max(out))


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
        out["points"][p] = (diff(sm, ex, p), diff(ff, ex, p) if ff else None,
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
        readme = ROOT / "README.md"
        s = readme.read_text()
        a, b = "<!-- bench_reference:start -->", "<!-- bench_reference:end -->"
        i, j = s.index(a), s.index(b)
        readme.write_text(s[:i + len(a)] + "\n" + text + s[j:])
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
