"""A trade study's cost: the batch sweep against one slew at a time and against Exudyn.

    .venv/bin/python benchmarks/bench_sweep.py [--update-readme]

Measured side by side in one process, on the shipped L-beam unfold (case 2) and its
``[sweep]`` (150 slews: 50 durations from 2.5 to 60 s, three profiles, 14.3 s of free
vibration each), all from one database built beforehand (its build is reported, not counted):

* the sweep: ``Sweep.run()``, the whole family in batches;
* the same 150 slews run one by one through ``run_slew``, each from its own scenario file
  (what a script looping over ``maneuver run`` does, without the process start-ups; each
  loaded scenario builds its structure on its first run and keeps it, so the best of the
  repeats holds no build): target >= 10x slower;
* the same 150 slews one by one on one loaded scenario and one opened database
  (``run_slew(scen, db_path=db, slew=...)``: its structure built and its database read once,
  the way a Python study loops);
* a shell loop over ``maneuver run`` (a process per slew), timed on every tenth slew;
* one Exudyn run of one slew of the family (the 20 s cycloidal one) with the settings
  ``--method exudyn`` chooses: how many slews the sweep does in the time Exudyn does one.

The sweep and the one-by-one loop are each the best of ``--repeat`` runs (default 3); the
shell loop and Exudyn, the slowest sides, run once. Writes
benchmarks/results_sweep.md and, with ``--update-readme``, the README block ``bench_sweep``.
"""

from __future__ import annotations

import argparse
import platform
import shutil
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from maneuver.run import run_slew  # noqa: E402
from maneuver.scenario import load_scenario  # noqa: E402
from maneuver.sweep import prepare  # noqa: E402
from modal_db.build import build_database  # noqa: E402
from modal_db.database import open_database  # noqa: E402

UNFOLD = ROOT / "scenarios" / "l_beam_unfold.toml"


def _scenario_of(base: Path, folder: Path, T: float, profile: str, settle: float) -> Path:
    """The unfold with one slew of the family as its [slew] (what a user loops over), with
    the sweep's model (the quasistatic one; a run's default is the complete model)."""
    text = base.read_text()
    text = text[:text.index("[slew]")] + (
        f'[slew]\nduration = {T + settle!r}\nmodel = "quasistatic"\n\n'
        f'[[slew.joints.elbow]]\ntype = "move"\n'
        f'to_deg = 0.0\nduration = {T!r}\nprofile = "{profile}"\n')
    path = folder / f"slew_{profile}_{T:.6g}.toml"
    path.write_text(text)
    return path


def best(f, repeat: int) -> float:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        out.append(time.perf_counter() - t0)
    return min(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--update-readme", action="store_true")
    args = ap.parse_args()
    t_all = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        scen_path = tmp / "unfold.toml"
        shutil.copy(UNFOLD, scen_path)
        db_path = tmp / "unfold.db.h5"
        t0 = time.perf_counter()
        build_database(scen_path, db_path, progress=False)
        t_build = time.perf_counter() - t0
        sw = prepare(load_scenario(scen_path), str(db_path))
        family = sw.family()
        n = len(family)
        t_sweep = best(sw.run, args.repeat)
        paths = [_scenario_of(scen_path, tmp, T, p, sw.spec.settle) for p, T, _ in family]
        scens = [load_scenario(p) for p in paths]

        def one_by_one():
            for s in scens:
                run_slew(s, db_path=str(db_path), fps=None)
        t_seq = best(one_by_one, args.repeat)  # best of the same number as the sweep
        scen = load_scenario(scen_path)
        db = open_database(db_path, scen)

        def on_one_scenario():
            for _, _, s in family:
                run_slew(scen, db_path=db, fps=None, slew=s)
        t_one = best(on_one_scenario, args.repeat)
        # What a shell loop over `maneuver run` costs: a process per slew (start-up, imports,
        # database opened, results written). Every tenth slew of the family, per slew.
        import subprocess
        sub = paths[::10]
        t0 = time.perf_counter()
        for i, pth in enumerate(sub):
            subprocess.run([sys.executable, "-m", "maneuver.cli", "run", str(pth), "--db",
                            str(db_path), "--fps", "0", "-o", str(tmp / f"r{i}.h5")],
                           cwd=ROOT, check=True, capture_output=True)
        t_cli = (time.perf_counter() - t0) / len(sub)
        try:
            import exudyn  # noqa: F401
            ex_scen = load_scenario(_scenario_of(scen_path, tmp, 20.0, "cycloidal",
                                                 sw.spec.settle))
            t_ex = best(lambda: run_slew(ex_scen, "exudyn", fps=None), 1)
        except ImportError:
            t_ex = None
    per = t_sweep / n
    lines = [
        f"Produced by `.venv/bin/python benchmarks/bench_sweep.py --update-readme` on "
        f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC ({platform.processor() or platform.machine()}, "
        f"Python {platform.python_version()}); whole run {time.perf_counter() - t_all:.0f} s. "
        f"The L-beam unfold's [sweep]: {n} slews, one database (built in {t_build:.1f} s, not "
        "counted).",
        "",
        "| what | wall time | per slew | ratio |",
        "|---|---|---|---|",
        f"| `maneuver sweep`: the {n} slews as a batch | {t_sweep:.2f} s | "
        f"{1e3 * per:.1f} ms | 1 |",
        f"| the same {n} slews one by one (`run_slew`) | {t_seq:.1f} s | {1e3 * t_seq / n:.0f} ms "
        f"| **{t_seq / t_sweep:.1f}x** slower (target >= 10x) |",
        f"| the same {n} slews one by one on one scenario and its opened database "
        f"(`run_slew(scen, db_path=db, slew=...)`) | {t_one:.1f} s | {1e3 * t_one / n:.0f} ms "
        f"| {t_one / t_sweep:.1f}x slower |",
    ]
    lines.append(f"| a shell loop over `maneuver run` ({len(sub)} of the {n} slews timed, one "
                 f"process each) | {t_cli * n:.0f} s for {n} (extrapolated) | "
                 f"{1e3 * t_cli:.0f} ms | **{t_cli / per:.0f}x** slower |")
    if t_ex is not None:
        lines.append(f"| one Exudyn run (20 s cycloidal slew, `--method exudyn` settings) | "
                     f"{t_ex:.2f} s | {t_ex:.2f} s | the sweep does **{t_ex / per:.0f}** slews "
                     "in the time Exudyn does one |")
    else:
        lines.append("| one Exudyn run | not measured: Exudyn is not installed | | |")
    text = "\n".join(lines) + "\n"
    print(text)
    shapers = shaper_table()
    (ROOT / "benchmarks" / "results_sweep.md").write_text("# Sweep benchmark\n\n" + text
                                                          + "\n" + shapers)
    print(shapers)
    if args.update_readme:
        from readme_block import write_block
        write_block("bench_sweep", text)
        write_block("bench_shapers", shapers)
    return 0


#: The shipped slews the shapers are measured on, with durations of their motions (s). The
#: lattice boom's 20,000-DOF database takes minutes to build: not here.
SHAPER_CASES = (("l_beam_unfold.toml", (10.0, 15.0, 20.0, 25.7, 40.0)),
                ("two_link_arm.toml", (2.0, 4.0, 6.0)),
                ("arm_3d_slew.toml", (2.0, 4.0, 6.0)),
                ("spacecraft_array_slew.toml", (20.0, 40.0, 60.0)))
SHAPER_PROFILES = ("cycloidal", "polynomial-345", "trapezoidal", "cycloidal+zv",
                   "cycloidal+zvd", "cycloidal+ei", "trapezoidal+zv", "trapezoidal+zvd",
                   "trapezoidal+ei")


def shaper_table() -> str:
    """Residual vibration of each shipped slew's first point for each profile at equal
    durations: what the shapers buy (issue 15), one sweep per slew."""
    import math

    out = ["Residual vibration (m, max |u| over the free vibration after the motion) of each "
           "shipped slew's first point, every profile at the same durations of the motion; "
           "shapers on the first mode, tuned along the slew, on every joint's move. Written "
           "by `benchmarks/bench_sweep.py`.", ""]
    for name, durations in SHAPER_CASES:
        text = (ROOT / "scenarios" / name).read_text()
        if "[sweep]" in text:
            text = text[:text.index("[sweep]")]
        text += ("\n[sweep]\ndurations = [" + ", ".join(map(repr, durations))
                 + "]\nprofiles = [" + ", ".join(f'"{p}"' for p in SHAPER_PROFILES) + "]\n")
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / name
            path.write_text(text)
            build_database(path, path.with_suffix(".db.h5"), progress=False)
            sw = prepare(load_scenario(path))
            res = sw.run()
            hz = sw.tuned[SHAPER_PROFILES[3]].scripts[0].segments[0].law.omega / (2 * math.pi)
        out += [f"**{sw.scen.name}** (`{name}`, point `{res.points[0]}`, settle "
                f"{sw.spec.settle:g} s, shaped on {hz:.4g} Hz):", "",
                "| profile | " + " | ".join(f"{T:g} s" for T in durations) + " |",
                "|---|" + "---|" * len(durations)]
        for p in SHAPER_PROFILES:
            vals = [res.residual[r, 0] for r in range(len(res.profile)) if res.profile[r] == p]
            out.append(f"| {p} | " + " | ".join(f"{v:.2e}" for v in vals) + " |")
        out.append("")
    return "\n".join(out)


if __name__ == "__main__":
    sys.exit(main())
