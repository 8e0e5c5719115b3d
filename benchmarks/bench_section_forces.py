"""What section forces cost: database size and run time, with and without, side by side.

    .venv/bin/python benchmarks/bench_section_forces.py

For the shipped unfold, two-link arm and 3D arm, each scenario is copied twice into a
temporary folder, once as shipped and once with ``[database] section_forces = true``; both
databases are built (one worker) and measured in bytes per grid point; then the slew is run
on each (``maneuver.run.run_slew``, no viewer frames), best of REPEAT, and the recovery alone
(``maneuver.section_loads.section_histories`` on the run's own state) is timed the same way.
Writes benchmarks/results_section_forces.md.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

SCENARIOS = ("l_beam_unfold", "two_link_arm", "arm_3d_slew")
REPEAT = 5


def _best(fn) -> float:
    times = []
    for _ in range(REPEAT):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def measure(name: str, folder: Path) -> dict:
    """Sizes (bytes per point) and times (s) of one scenario, without and with."""
    from maneuver.run import run_slew
    from maneuver.scenario import load_scenario
    from maneuver.section_loads import check_sections, section_histories
    from maneuver.stresses import parse_stresses
    from modal_db.build import build_database
    from modal_db.database import open_database
    from modal_db.structure import build_structure

    text = (ROOT / "scenarios" / f"{name}.toml").read_text()
    paths = {"without": folder / f"a_{name}.toml", "with": folder / f"b_{name}.toml"}
    paths["without"].write_text(text)
    paths["with"].write_text(text.replace("[database]\n", "[database]\nsection_forces = true\n",
                                          1))
    out = {}
    for key, path in paths.items():
        rep = build_database(path, workers=1, progress=False)
        db = open_database(rep.path)
        out[f"bytes_{key}"] = rep.path.stat().st_size / len(db.q)
        scen = load_scenario(path)
        run_slew(scen, fps=None)  # warm
        out[f"run_{key}"] = _best(lambda scen=scen: run_slew(scen, fps=None))
    scen = load_scenario(paths["with"])
    db = open_database(paths["with"].with_name(paths["with"].stem + ".db.h5"))
    st = build_structure(scen)
    r = run_slew(scen, fps=None)
    rec = check_sections(db, parse_stresses(scen))
    values = np.zeros((len(r.t), len(db.load_names)))
    out["recovery"] = _best(lambda: section_histories(
        db, st, r.q, r.qd, r.qdd, values, r.eta, rec, r.slew.basis == "orthonormal",
        r.slew.interpolation == "cubic", r.slew.transfer == "project"))
    out["steps"] = len(r.t)
    out["elements"] = int(db.data["section_forces"].shape[1])
    return out


def main() -> None:
    rows = ["| scenario | elements | steps | bytes/point without | with | ratio | run without "
            "(s) | with (s) | recovery alone (s) | recovery / run |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        for name in SCENARIOS:
            m = measure(name, Path(tmp))
            rows.append(f"| {name} | {m['elements']} | {m['steps']} | "
                        f"{m['bytes_without']:,.0f} | {m['bytes_with']:,.0f} | "
                        f"{m['bytes_with'] / m['bytes_without']:.2f} | {m['run_without']:.3f} "
                        f"| {m['run_with']:.3f} | {m['recovery']:.3f} | "
                        f"{100 * m['recovery'] / m['run_without']:.0f} % |")
            print(rows[-1], flush=True)
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    text = ("# Section forces: size and time (benchmarks/bench_section_forces.py)\n\n"
            f"Best of {REPEAT} runs; one build worker; load average at the end {load} on "
            f"{os.cpu_count()} cores (the run columns move with it; the recovery alone is "
            "the cost). The section maps are stored compressed (modal_db/store.py, "
            "SECTION_DATASETS).\n\n" + "\n".join(rows) + "\n")
    (ROOT / "benchmarks" / "results_section_forces.md").write_text(text)


if __name__ == "__main__":
    main()
