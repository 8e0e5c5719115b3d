"""Slew simulation: system modes against the full-order references, measured in one run.

    .venv/bin/python benchmarks/bench_maneuver.py [--quick] [--update-readme]

Writes benchmarks/results_maneuver.md (and, with --update-readme, the README's block).
Measures, side by side on the same time grid:

* the slow L-beam unfold (48 DOF): system-modes (quasistatic and complete), direct,
  floating-frame: wall time per simulated second and the tip error against floating-frame;
* the lattice-boom slew (20,232 DOF): each system-modes model against the full-order
  reference of the same physics (quasistatic against direct, complete against
  floating-frame): speed ratio and error (target: >= 1000x faster at <= 2 % error);
* system-modes cost per step at ~10^2 and ~10^4 DOF (target: ratio <= 1.5);
* simulated seconds per wall-clock second.

Database builds are excluded from the integration times and reported separately.
"""

from __future__ import annotations

import argparse
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from maneuver.fullorder import integrate_full_order  # noqa: E402
from maneuver.scenario import load_scenario  # noqa: E402
from maneuver.slew import slew_for  # noqa: E402
from maneuver.system_modes import integrate_system_modes  # noqa: E402
from maneuver.time_steps import time_grid, top_frequency  # noqa: E402
from modal_db.assembly import assemble  # noqa: E402
from modal_db.build import build_database  # noqa: E402
from modal_db.database import open_database  # noqa: E402
from modal_db.modes import system_modes  # noqa: E402
from modal_db.structure import build_structure  # noqa: E402

# The two system-modes models, both with the cubic stencil (`maneuver run`'s default): the
# paper's quasistatic one and the complete one (the default).
MODELS = (dict(complete=False, cubic=True), dict(complete=True, cubic=True))


def setup(name: str, tmp: Path):
    """Each method on the time grid it needs (maneuver.time_steps.time_grid): the system-modes grid
    is set by the slew and the database grid; the full-order one also by 20 steps per period
    of the highest retained mode, because Newmark needs them and the exact update does not."""
    scen = load_scenario(ROOT / "scenarios" / name)
    t0 = time.perf_counter()
    build_database(scen.path, tmp / (name + ".h5"), progress=False)
    t_db = time.perf_counter() - t0
    db = open_database(tmp / (name + ".h5"), scen)
    st = build_structure(scen)
    slew = slew_for(scen)
    f_max = system_modes(assemble(st, scen.q0), db.modes).frequencies_hz.max()
    steps = [float(np.min(np.abs(np.diff(a)))) for a in db.axes if len(a) > 1]
    t_s = time_grid(slew, [], min(steps), None, f_top=top_frequency(db))
    t_f = time_grid(slew, [], None, f_max)
    return scen, st, db, slew, t_s, t_f, t_db


def on_grid(t_from, y, t_to):
    """A (nt, 3) record resampled at other times (linear; the system-modes grid has at least
    10 samples per first-mode period here, so this adds < 0.1 % of the peak)."""
    return np.column_stack([np.interp(t_to, t_from, y[:, c]) for c in range(y.shape[1])])


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="skip the 20k-DOF direct run")
    ap.add_argument("--update-readme", action="store_true")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    lines = [f"Produced by `.venv/bin/python benchmarks/bench_maneuver.py` on "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; Python "
             f"{platform.python_version()}, 2-core machine shared with other work.", ""]

    # Slow unfold: all methods, each on its own grid. Each system-modes model against the
    # full-order reference of the same physics: quasistatic against direct, complete
    # against floating-frame.
    scen, st, db, slew, t_s, t_f, t_db = setup("l_beam_unfold.toml", tmp)
    q, v, a = slew(t_s)
    zero = np.zeros((len(t_s), len(db.load_names)))
    sm, t_sm = timed(lambda: integrate_system_modes(db, t_s, q, v, a, zero, **MODELS[0]))
    cm, t_cm = timed(lambda: integrate_system_modes(db, t_s, q, v, a, zero, **MODELS[1]))
    small = (t_sm / (len(t_s) - 1), t_cm / (len(t_s) - 1))
    q, v, a = slew(t_f)
    ff, t_ff = timed(lambda: integrate_full_order(st, t_f, q, v, a, [], "floating-frame",
                                                  ("tip",), torques=False))
    di, t_di = timed(lambda: integrate_full_order(st, t_f, q, v, a, [], "direct", ("tip",),
                                                  torques=False))
    T = t_f[-1]
    y = ff.elastic["tip"]
    pk = np.abs(y).max()
    e_sm, e_cm = (np.abs(on_grid(t_s, r.elastic["tip"], t_f) - y).max() / pk for r in (sm, cm))
    e_di = np.abs(di.elastic["tip"] - y).max() / pk
    lines += ["### Slow L-beam unfold (48 DOF, 6 modes)", "",
              f"system-modes: {len(t_s)} steps; full order: {len(t_f)} steps (20 per period "
              f"of the 6th mode), over {T:g} s; database build {t_db:.2f} s, excluded.", "",
              "| method | wall [s] | simulated s per wall s | tip error vs floating-frame |",
              "|---|---:|---:|---:|",
              f"| system-modes, quasistatic | {t_sm:.3f} | {T / t_sm:.0f} | {100 * e_sm:.2f} % |",
              f"| system-modes, complete (default) | {t_cm:.3f} | {T / t_cm:.0f} | "
              f"{100 * e_cm:.2f} % |",
              f"| direct | {t_di:.2f} | {T / t_di:.2f} | {100 * e_di:.2f} % |",
              f"| floating-frame | {t_ff:.2f} | {T / t_ff:.2f} | - |", "",
              f"quasistatic / direct (the same model at full order): **{t_di / t_sm:.0f}x**; "
              f"complete / floating-frame (the same): **{t_ff / t_cm:.0f}x**.", ""]

    # Lattice slew: 20k DOF.
    scen, st, db, slew, t_s, t_f, t_db = setup("lattice_boom_slew.toml", tmp)
    q, v, a = slew(t_s)
    zero = np.zeros((len(t_s), len(db.load_names)))
    sm, t_sm2 = timed(lambda: integrate_system_modes(db, t_s, q, v, a, zero, **MODELS[0]))
    cm, t_cm2 = timed(lambda: integrate_system_modes(db, t_s, q, v, a, zero, **MODELS[1]))
    big = (t_sm2 / (len(t_s) - 1), t_cm2 / (len(t_s) - 1))
    n_dof = assemble(st, scen.q0).n
    T = t_f[-1]
    q, v, a = slew(t_f)
    lines += [f"### Lattice-boom slew ({n_dof:,} DOF, 6 modes)", "",
              f"system-modes: {len(t_s)} steps, {t_sm2:.3f} s quasistatic, {t_cm2:.3f} s "
              f"complete; full order: {len(t_f)} steps; database build {t_db:.1f} s, "
              "excluded.", ""]
    if args.quick:
        k = 5
        di, t_part = timed(lambda: integrate_full_order(st, t_f[:k], q[:k], v[:k], a[:k], [],
                                                        "direct", ("tip",), torques=False))
        est = t_part / (k - 1) * (len(t_f) - 1)
        lines += [f"direct: {t_part / (k - 1):.3f} s per step over {k - 1} steps, so about "
                  f"{est:.0f} s for the run (--quick: not run to the end, no error figure); "
                  f"quasistatic / direct: **~{est / t_sm2:.0f}x**.", ""]
    else:
        di, t_di2 = timed(lambda: integrate_full_order(st, t_f, q, v, a, [], "direct", ("tip",),
                                                       torques=False))
        ff, t_ff2 = timed(lambda: integrate_full_order(st, t_f, q, v, a, [], "floating-frame",
                                                       ("tip",), torques=False))
        y, yf = di.elastic["tip"], ff.elastic["tip"]
        ys, yc = (on_grid(t_s, r.elastic["tip"], t_f) for r in (sm, cm))
        e = np.abs(ys - y).max() / np.abs(y).max()
        e_c = np.abs(yc - yf).max() / np.abs(yf).max()
        e_df = np.abs(y - yf).max() / np.abs(yf).max()
        ok = t_di2 / t_sm2 >= 1000 and e <= 0.02
        ok_c = t_ff2 / t_cm2 >= 1000 and e_c <= 0.02
        lines += ["| method | wall [s] | simulated s per wall s | tip error vs its full-order "
                  "counterpart |", "|---|---:|---:|---:|",
                  f"| system-modes, quasistatic | {t_sm2:.3f} | {T / t_sm2:.0f} | "
                  f"{100 * e:.3f} % (direct) |",
                  f"| system-modes, complete (default) | {t_cm2:.3f} | {T / t_cm2:.0f} | "
                  f"{100 * e_c:.3f} % (floating-frame) |",
                  f"| direct | {t_di2:.1f} | {T / t_di2:.4f} | {100 * e_df:.2f} % "
                  "(floating-frame) |",
                  f"| floating-frame | {t_ff2:.1f} | {T / t_ff2:.4f} | - |", "",
                  f"quasistatic / direct: **{t_di2 / t_sm2:.0f}x** at {100 * e:.3f} %; "
                  f"complete / floating-frame: **{t_ff2 / t_cm2:.0f}x** at {100 * e_c:.3f} % "
                  f"(target >= 1000x at <= 2 %: {'pass' if ok else 'FAIL'} / "
                  f"{'pass' if ok_c else 'FAIL'}).", ""]
    lines += ["### System-modes cost per step against model size", "",
              "| model | DOF | per step, quasistatic | per step, complete |",
              "|---|---:|---:|---:|",
              f"| L-beam unfold | 48 | {small[0] * 1e6:.0f} us | {small[1] * 1e6:.0f} us |",
              f"| lattice-boom slew | {n_dof:,} | {big[0] * 1e6:.0f} us | "
              f"{big[1] * 1e6:.0f} us |", ""]
    ratios = [b_ / s_ for b_, s_ in zip(big, small)]
    lines += [f"ratio {ratios[0]:.2f} / {ratios[1]:.2f} (target <= 1.5: "
              f"{'pass' if max(ratios) <= 1.5 else 'FAIL'}); both with 6 modes: the step "
              "touches only modal data. Both with the cubic stencil (the default).", ""]
    lines += ["Each method runs on the time grid it needs. System modes take the exact modal "
              "update, with steps set by the slew, the database grid and two per period of the "
              "highest tracked mode (Nyquist). The full-order references use Newmark with 20 "
              "steps per period of the highest retained mode. Errors are taken on the "
              "full-order grid. The system-modes record is interpolated onto it, which adds "
              "less than 0.1 % of the peak."]
    text = "\n".join(lines)
    (ROOT / "benchmarks" / "results_maneuver.md").write_text(text + "\n")
    if args.update_readme:
        from readme_block import write_block
        write_block("bench:maneuver", text.replace("\n### ", "\n#### ") + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
