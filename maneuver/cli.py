"""The ``maneuver`` command.

``maneuver study SCENARIO [-o DIR] [--json FILE]``
    The paper's transient comparison (system modes, component modes, Craig-Bampton, direct
    integration) for the scenario's load cases; writes a plot, a Markdown report and a JSON
    summary.

``maneuver run SCENARIO [--db FILE] [--method ...] [-o RESULTS.h5] [--csv DIR] [--plot DIR]``
    The scenario's slew (see :mod:`maneuver.run`).

``maneuver compare RESULTS.h5 REFERENCE.h5``
    Max |diff| / peak of every shared point's elastic displacement and joint torque, at the
    first file's samples with the reference interpolated there.
Any :class:`~modal_db.errors.ModalDbError` becomes one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import sys

from modal_db.cli import _Parser, dispatch


def _cmd_study(args) -> int:
    from .study import METHODS, study_command

    res = study_command(args.scenario, args.output, args.json)
    data, out = res["summary"], res["dir"]
    for case, methods in data["loads"].items():
        print(f"{case}: peak of {data['output']['point']} [m]")
        for m in METHODS:
            x = methods[m]
            err = "" if m == "direct" else (f"  peak {100 * x['peak_error_vs_direct']:+6.2f} %"
                                            f"  rms {100 * x['rms_error_vs_direct']:5.2f} %")
            print(f"  {m:<16} {x['peak_m']:10.4g}{err}")
    print(f"plot:    {out / 'responses.png'}")
    print(f"report:  {out / 'report.md'}")
    print(f"summary: {out / 'summary.json'}" + (f" and {args.json}" if args.json else ""))
    return 0


def _cmd_run(args) -> int:
    from .run import run_command

    return run_command(args)


def _cmd_compare(args) -> int:
    from .results import compare_results, read_results

    ref, other = read_results(args.reference), read_results(args.results)
    c = compare_results(other, ref)
    print(f"{args.results} ({other.attrs.get('method', '?')}) against {args.reference} "
          f"({ref.attrs.get('method', '?')}): max |diff| / peak of the reference")
    for name, (d, peak) in c["points"].items():
        print(f"  {name}: elastic displacement {100 * d:.3f} % (peak {peak:.4g} m)")
    for name, (d, peak) in c["torques"].items():
        print(f"  {name}: joint torque {100 * d:.3f} % (peak {peak:.4g} N m)")
    if not c["points"] and not c["torques"]:
        print("  nothing in common to compare")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="maneuver", description="Transient and slew simulation of flexible "
                "structures.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    s = sub.add_parser("study", help="the paper's four-method transient comparison")
    s.add_argument("scenario", help="scenario TOML file with [loads] and [study]")
    s.add_argument("-o", "--output", metavar="DIR", help="output folder (default: "
                   "out/study/<scenario name>)")
    s.add_argument("--json", metavar="FILE", help="also write the JSON summary here")
    s.set_defaults(func=_cmd_study)
    r = sub.add_parser("run", help="simulate the scenario's slew")
    r.add_argument("scenario", help="scenario TOML file with [slew]")
    r.add_argument("--db", metavar="FILE", help="modal database (default: reuse, complete or "
                   "build <scenario>.db.h5 next to the scenario)")
    r.add_argument("--method", choices=("system-modes", "direct", "floating-frame", "exudyn"),
                   default="system-modes", help="system-modes (default), or a full-order "
                   "reference: direct (quasistatic, all DOFs), floating-frame (with the "
                   "Coriolis, centrifugal and Euler coupling), exudyn (the independent engine "
                   "Exudyn, geometrically exact beams; pip install 'flexslew[exudyn]')")
    r.add_argument("--exudyn-split", type=int, metavar="N", help="Exudyn beam elements per FE "
                   "element (default: at least 2, and 16 per beam)")
    r.add_argument("--exudyn-step", type=float, metavar="S", help="Exudyn time step, s "
                   "(default: the full-order references' step)")
    r.add_argument("-o", "--output", metavar="RESULTS.h5", help="results file (default: "
                   "out/<scenario>/<method>.h5)")
    r.add_argument("--csv", metavar="DIR", help="also write CSV files here")
    r.add_argument("--plot", metavar="DIR", help="also write PNG plots here")
    r.add_argument("--html", metavar="FILE", help="write a standalone animation (plays "
                   "offline)")
    r.add_argument("--view", action="store_true", help="show the animation in MeshCat "
                   "(loopback only) after the run, until Ctrl-C")
    r.add_argument("--scale", type=float, help="deformation scale of the animation "
                   "(default: automatic, stated)")
    r.add_argument("--fps", type=float, default=30.0, help="animation frame rate (default 30)")
    r.set_defaults(func=_cmd_run)
    c = sub.add_parser("compare", help="one results file against another (a reference)")
    c.add_argument("results", help="results file to judge")
    c.add_argument("reference", help="results file of the reference run (e.g. --method "
                   "exudyn)")
    c.set_defaults(func=_cmd_compare)
    from .viewer.commands import add_view_commands

    add_view_commands(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    return dispatch("maneuver", build_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
