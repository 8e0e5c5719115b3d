"""The ``modal-db`` command.

Subcommands:

``modal-db modes SCENARIO [--at JOINT=DEG ...] [--count N] [--component BODY] [--json]``
    System modes (or one body's component modes) at a configuration, with labels and, where the
    scenario has them, reference values and deviations.
``modal-db reference SCENARIO [SCENARIO ...] [--markdown]``
    Every reference table of the scenarios, side by side (``make demo`` uses it for the paper).

Any :class:`~modal_db.errors.ModalDbError` becomes one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys

from .errors import ModalDbError, ScenarioError


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (the usage is one ``--help`` away)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _parse_at(items: list[str], source: str) -> dict[str, float]:
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        try:
            if not sep or not name:
                raise ValueError
            out[name] = float(value)
        except ValueError:
            raise ScenarioError(source, "--at", "JOINT=DEGREES, e.g. elbow=45", item) from None
    return out


def _cmd_modes(args) -> int:
    from .report import component_table, system_table
    from .scenario import load_scenario
    from .structure import build_structure

    scen = load_scenario(args.scenario)
    q = scen.q_from_degrees(_parse_at(args.at, args.scenario))
    for j, a in zip(scen.movable, q):
        if not j.limits[0] - 1e-12 <= a <= j.limits[1] + 1e-12:
            raise ScenarioError(args.scenario, f"--at {j.name}",
                                f"an angle within the joint limits "
                                f"[{j.limits[0] * 57.29577951308232:g}, "
                                f"{j.limits[1] * 57.29577951308232:g}] deg",
                                a * 57.29577951308232)
    st = build_structure(scen)
    if args.component:
        if args.component not in scen.body_names:
            raise ScenarioError(args.scenario, "--component",
                                "the name of a body: " + ", ".join(scen.body_names),
                                args.component)
        table = component_table(st, q, args.component, args.count)
    else:
        table = system_table(st, q, args.count or scen.mode_count)
    if args.json:
        json.dump({"scenario": str(args.scenario), **table.to_json()}, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(table.to_text())
    return 0


def _cmd_reference(args) -> int:
    from .report import reference_tables, side_by_side

    results = reference_tables(args.scenarios)
    print(side_by_side(results, markdown=args.markdown))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="modal-db", description="System and component modes of articulated "
                "flexible structures.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    m = sub.add_parser("modes", help="modes at one configuration")
    m.add_argument("scenario", help="scenario TOML file")
    m.add_argument("--at", action="append", metavar="JOINT=DEG",
                   help="set a joint angle in degrees (repeatable); default: the file's angles")
    m.add_argument("--count", type=int, help="number of elastic modes (default: the "
                   "scenario's [analysis] modes, or its component count)")
    m.add_argument("--component", metavar="BODY", help="component modes of BODY instead, with "
                   "the interface of [components.BODY]")
    m.add_argument("--json", action="store_true", help="one JSON object on stdout")
    m.set_defaults(func=_cmd_modes)
    r = sub.add_parser("reference", help="reference tables of scenarios, side by side")
    r.add_argument("scenarios", nargs="+", help="scenario TOML files")
    r.add_argument("--markdown", action="store_true", help="Markdown tables")
    r.set_defaults(func=_cmd_reference)
    from .db_cli import add_database_commands  # build, info, verify, plot (the modal database)

    add_database_commands(sub)
    return p


def dispatch(prog: str, args) -> int:
    """Run a parsed command: a :class:`ModalDbError` becomes one line on stderr and exit
    status 2, Ctrl-C status 130, a closed stdout pipe a quiet 0. Shared by ``modal-db`` and
    ``maneuver``."""
    try:
        return args.func(args)
    except ModalDbError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `modal-db reference ... | head`: not an error
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    args = build_parser().parse_args(argv)
    if getattr(args, "count", None) is not None and args.count < 1:
        print(f"modal-db: {args.scenario}: --count: expected an integer >= 1, got {args.count}",
              file=sys.stderr)
        return 2
    return dispatch("modal-db", args)


if __name__ == "__main__":
    sys.exit(main())
