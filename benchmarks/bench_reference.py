"""Slew accuracy against the independent engine: system modes (quasistatic and complete, both
with the default cubic interpolation) and floating-frame, all measured against Exudyn, on the
unfold rate sweep, every shipped slew and Kane's spin-up at four rates, the engine at its
converged mesh (``SWEEP_ENGINE`` of tests/unfold_sweep.py: 8 elements per FE element of ours).

    .venv/bin/python benchmarks/bench_reference.py [--no-floating] [--update-readme]

Writes benchmarks/results_reference.md (and, with --update-readme, the README's table between
its ``bench_reference`` markers). Each figure is max |diff| / peak of the tip's (or each
output point's) elastic displacement, at the other method's samples with Exudyn's run
interpolated there (:func:`maneuver.results.elastic_difference`), and the same for the joint
torque; for the spin-up, of the tip's deflection across the beam in the hub's axes
(tests/test_spinup.py). The tests (tests/test_exudyn.py, tests/test_spinup.py) hold the
system-modes figures of both models; floating-frame (our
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

from unfold_sweep import CASES, DURATIONS, SWEEP_ENGINE, rate_ratio, unfold_variant  # noqa: E402

from maneuver.results import elastic_difference, torque_difference  # noqa: E402
from maneuver.run import run_slew  # noqa: E402
from maneuver.scenario import load_scenario  # noqa: E402
from modal_db.build import build_database  # noqa: E402
from modal_db.database import open_database  # noqa: E402

QUIET = dict(log=lambda m: None, fps=None)
SHIPPED = ("l_beam_unfold.toml", "l_beam_unfold_fast.toml", "two_link_arm.toml",
           "spacecraft_array_slew.toml", "arm_3d_slew.toml")
SPIN_RATES = (0.4, 1.0, 2.0, 6.0)


def quasistatic(scen):
    """The scenario with ``[slew] model = "quasistatic"`` (the paper's model; the default is
    the complete one where it is available)."""
    text = scen.path.read_text().replace("[slew]\n", "[slew]\nmodel = \"quasistatic\"\n", 1)
    path = scen.path.with_name(scen.path.stem + "_quasistatic.toml")
    path.write_text(text)
    return load_scenario(path)


def torque_diff(a, ref) -> float:
    """The worst joint's torque difference (0 without joints)."""
    return max((torque_difference(a, ref, j) for j in range(ref.torque.shape[1])),
               default=0.0)


def compare(scen, db: Path, floating: bool, engine=None, diff=None) -> dict:
    ex = run_slew(scen, "exudyn", **QUIET, engine_options=engine)
    sm = run_slew(quasistatic(scen), "system-modes", str(db), **QUIET)
    cm = run_slew(scen, "system-modes", str(db), **QUIET)
    if cm.attrs["model"] != "complete":  # not available (an exported-matrices body)
        cm = None
    diff = diff or elastic_difference
    ff = None
    if floating:
        t0 = time.perf_counter()
        ff = run_slew(scen, "floating-frame", **QUIET)
        ff.attrs["wall"] = time.perf_counter() - t0
    out = {"points": {}}
    for p in ex.elastic:
        out["points"][p] = (diff(sm, ex, p), diff(cm, ex, p) if cm else None,
                            diff(ff, ex, p) if ff else None,
                            float(np.linalg.norm(ex.elastic[p], axis=1).max()))
    out["torque"] = (torque_diff(sm, ex), torque_diff(cm, ex) if cm else None,
                     torque_diff(ff, ex) if ff else None)
    return out


def pct(x) -> str:
    return "not run" if x is None else f"{100 * x:.2f} %"


def row(label: str, ratio: str, point: str, r: dict, vals) -> str:
    qs, cm, ff, peak = vals
    tq = r["torque"]
    return (f"| {label} | {ratio} | {point} | {peak:.3g} | {pct(qs)} | "
            f"{pct(cm) if cm is not None else 'not built'} | {pct(ff)} | "
            f"{pct(tq[0])} / {pct(tq[1]) if tq[1] is not None else '-'} / {pct(tq[2])} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--no-floating", action="store_true")
    ap.add_argument("--update-readme", action="store_true")
    args = ap.parse_args()
    floating = not args.no_floating
    rows = ["| slew | rate ratio | output | peak [m] | system modes, quasistatic | "
            "system modes, complete | floating-frame | torque: quasistatic / complete / "
            "floating-frame |", "|---|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        for case in CASES:
            db = d / f"db{case}.h5"
            build_database(unfold_variant(d, DURATIONS[0], case), db, progress=False)
            f1 = float(open_database(db).data["omega"][:, 0].min() / (2 * np.pi))
            for T in DURATIONS:
                r = compare(load_scenario(unfold_variant(d, T, case)), db, floating,
                            SWEEP_ENGINE)
                vals, = r["points"].values()
                rows.append(row(f"unfold, case {case}, T = {T:g} s", f"{rate_ratio(T, f1):.3g}",
                                "tip", r, vals))
                print(rows[-1], flush=True)
        for name in SHIPPED:
            p = Path(shutil.copy(ROOT / "scenarios" / name, d / name))
            build_database(p, d / (name + ".h5"), progress=False)
            r = compare(load_scenario(p), d / (name + ".h5"), floating, SWEEP_ENGINE)
            for point, vals in r["points"].items():
                rows.append(row(f"`{name}`", "", point, r, vals))
                print(rows[-1], flush=True)
        from test_spinup import _error, variant  # the spin-up's own variants and measure

        from maneuver.slew import slew_for
        db = d / "kane.h5"
        build_database(variant(d, SPIN_RATES[0]), db, progress=False)
        for W in SPIN_RATES:
            scen = load_scenario(variant(d, W))
            slew = slew_for(scen)
            r = compare(scen, db, floating, {"step": 0.0025, **SWEEP_ENGINE},
                        lambda a, b, p, slew=slew: _error(a, b, slew))
            for vals in r["points"].values():
                rows.append(row(f"Kane spin-up, W = {W:g} rad/s", f"{W / 3.798:.3g}",
                                "tip, across", r, vals))
                print(rows[-1], flush=True)
    text = ("Command: `.venv/bin/python benchmarks/bench_reference.py`"
            + (" --no-floating" if not floating else "") + ". Max |diff| / peak of the "
            "Exudyn run; torque: the worst joint. The engine runs at "
            f"{SWEEP_ENGINE['split']} elements per FE element of ours on every row, its "
            "converged mesh (its default, 2, is 0.70 % off at case 3, T = 2.5 s, and 0.14-0.50 % "
            "of the history moves when it is halved on the shipped slews: tests/test_exudyn.py); "
            "the tests run it at its default."
            "\n\n" + "\n".join(rows) + "\n")
    (ROOT / "benchmarks" / "results_reference.md").write_text(
        "# Slew accuracy against Exudyn (benchmarks/bench_reference.py)\n\n" + text)
    if args.update_readme:
        from readme_block import write_block
        write_block("bench_reference", text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
