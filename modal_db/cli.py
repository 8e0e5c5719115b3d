"""The ``modal-db`` command.

Subcommands:

``modal-db modes SCENARIO [--at JOINT=DEG ...] [--count N] [--component BODY] [--json]``
    System modes (or one body's component modes) at a configuration, with labels and, where the
    scenario has them, reference values and deviations.
``modal-db reference SCENARIO [SCENARIO ...] [--markdown]``
    Every reference table of the scenarios, side by side (``make demo`` uses it for the paper).
``modal-db build SCENARIO [-o FILE] [--workers N] [--scheduler ADDRESS]``
    Compute the system modes on the scenario's ``[database]`` grid; rerun to complete only
    what is missing.
``modal-db build --for SLEW.toml [--tolerance T] [-o FILE] [--workers N]``
    The same, then refined along the scenario's slew until the grid part of its error
    estimate meets T, by the rounds ``maneuver run --tolerance T`` makes (the same file).
``modal-db info FILE [--json]``
    Grid, modes, tracked modes with frequency ranges, crossings and veerings, completion,
    size and provenance.
``modal-db verify FILE [SCENARIO]``
    Checksums (every dataset is read), completeness, and that the file belongs to the
    scenario's structure. Exit status 1 if a problem is found.
``modal-db plot FILE -o PNG``
    Frequencies against joint angle by tracked identity, and the neighbour MAC.
``modal-db export FILE SCENARIO [--at JOINT=DEG ...] [--inputs I] [--damping Z] [--format F]``
    The database as a state-space plant at a configuration, or as the LPV family of plants
    at every grid point (:mod:`modal_db.statespace`, :mod:`modal_db.export`); ``--inputs
    torques``: the joints' torques as inputs, their angles as states.

Any :class:`~modal_db.errors.ModalDbError` becomes one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import errno
import json
import os
import sys
from pathlib import Path

from . import faults
from .errors import ModalDbError, ModelError, ScenarioError, asking


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error (the usage is one ``--help`` away)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def output_path(value: str | Path, option: str, source: str | Path, folder: bool = False
                ) -> Path:
    """Check an output path before any computation: a file (or, with ``folder``, a folder)
    that can be written. Missing folders are made later, by the writer (``mkdir -p``), so
    the first existing ancestor must be a writable folder, and the path itself must not be
    of the other kind.

    Raises
    ------
    ScenarioError
        Naming ``source`` (the scenario or input file) and the option.
    """
    path = Path(value)
    kind = "a folder" if folder else "a file"
    if path.exists() and path.is_dir() != folder:
        raise ScenarioError(source, option, f"{kind} path; it is "
                            + ("a file" if folder else "a folder"), str(path))
    up = path if folder and path.exists() else path.parent
    while not up.exists() and up != up.parent:
        up = up.parent
    if not up.is_dir():
        raise ScenarioError(source, option, f"{kind} path under a folder; {up} is a file",
                            str(path))
    if not os.access(up, os.W_OK | os.X_OK):
        raise ScenarioError(source, option, f"{kind} path in a writable folder; {up} is not",
                            str(path))
    return path


def parse_at(items: list[str], source: str) -> dict[str, float]:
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
    from .scenario import load_scenario, scenario_notes
    from .structure import build_structure

    scen = load_scenario(args.scenario)
    q = scen.q_from_degrees(parse_at(args.at, args.scenario))  # within the joint limits
    st = build_structure(scen)
    if args.component:
        if args.component not in scen.body_names:
            raise ScenarioError(args.scenario, "--component",
                                "the name of a body: " + ", ".join(scen.body_names),
                                args.component)
        with asking(args.scenario, "--count" if args.count else
                    f"components.{args.component}.count", per_body=True):
            table = component_table(st, q, args.component, args.count)
    else:
        with asking(args.scenario, "--count" if args.count else "analysis.modes"):
            table = system_table(st, q, args.count or scen.mode_count)
    notes = scenario_notes(scen)
    if args.json:
        json.dump({"scenario": str(args.scenario), **table.to_json(), "notes": list(notes)},
                  sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        for note in notes:
            print(f"note: {note}")
        print(table.to_text())
    return 0


def _cmd_reference(args) -> int:
    from .report import reference_tables, side_by_side

    results = reference_tables(args.scenarios)
    print(side_by_side(results, markdown=args.markdown))
    return 0


def _cmd_build(args) -> int:
    from .build import build_database, default_output
    from .lock import database_lock

    source = args.slew or args.scenario
    if args.workers is not None and args.workers < 1:
        raise ScenarioError(source, "--workers", "an integer >= 1", args.workers)
    if (args.slew is None) == (args.scenario is None):
        raise ScenarioError(source or "modal-db build", "--for", "a SCENARIO or --for "
                            "SLEW.toml, one of the two", "both" if source else "neither")
    if args.slew is not None:
        return _build_for(args)
    if args.tolerance is not None:
        raise ScenarioError(args.scenario, "--tolerance", "--for SLEW.toml with it (the "
                            "tolerance of a slew's refinement)", args.tolerance)
    if args.output is not None:
        output_path(args.output, "-o", args.scenario)
    # One build of a file at a time: a second waits for the first, then finds its points.
    with database_lock(args.output or default_output(args.scenario),
                       lambda s: print(f"note: {s}", file=sys.stderr)):
        r = build_database(args.scenario, args.output, workers=args.workers,
                           scheduler=args.scheduler, progress=not args.quiet,
                           notes=lambda note: print(f"note: {note}"))
    state = "complete" if r.complete else "incomplete"
    print(f"{r.path}: {r.computed} points computed, {r.already} already there, "
          f"warm starts {r.warm_accepted}/{r.warm_tried}, {r.seconds:.1f} s, {state}")
    for rnd in r.rounds:
        print(f"refinement level {rnd.level}: {len(rnd.intervals)} intervals bisected")
        for iv in rnd.intervals:
            print(f"  {iv.describe()}")
    if r.unresolved:
        print(f"still flagged, not refined further ([database.refine] levels or "
              f"min_step_deg reached): {len(r.unresolved)} intervals")
        for iv in r.unresolved:
            print(f"  {iv.describe()}")
    return 0


def _build_for(args) -> int:
    """``modal-db build --for SLEW.toml``: the slew's database refined along it ahead of
    time (:func:`maneuver.run.refine_for_slew`)."""
    from maneuver.run import refine_for_slew
    from maneuver.scenario import load_scenario

    if args.scheduler is not None:
        raise ScenarioError(args.slew, "--scheduler", "local workers with --for (--workers N)",
                            args.scheduler)
    if args.output is not None:
        output_path(args.output, "-o", args.slew)
    scen = load_scenario(args.slew)
    r = refine_for_slew(scen, args.output, args.tolerance,
                        None if args.quiet else lambda s: print(f"note: {s}", file=sys.stderr),
                        args.workers)
    met = "meets" if r.estimate <= r.tolerance else \
        "is above (the refinement stopped: its rounds made, or its intervals at the floor)"
    print(f"{r.path}: refined for the slew of {args.slew}: {r.summary}; its grid estimate "
          f"{100 * r.estimate:.3g} % of the peak {met} the tolerance {100 * r.tolerance:g} % "
          f"({r.grid_estimate})")
    return 0


def _residual_line(r: dict) -> str:
    """One line on the stored residuals (:func:`modal_db.store.residual_summary`)."""
    if not r["per_mode"]:
        worst = "none" if r["normwise_worst"] is None else f"{r['normwise_worst']:.1e}"
        return (f"residuals: normwise backward errors only (worst {worst}), an older model "
                "version: rebuild for per-mode residuals")
    if not r["pairs"]:
        return "residuals: no complete point yet"
    at = ", ".join(f"{x:g}" for x in r["at_deg"])
    parts = [f"worst {r['worst']:.1e} (pair {r['pair']} at {at} deg)"]
    parts += [f"{k} {r[f'{k}_worst']:.1e}" for k in ("warm", "cold")
              if r[f"{k}_worst"] is not None]
    return (f"per-mode relative residuals: {', '.join(parts)}; the worst is "
            f"{r['worst_of_threshold']:.2g} of its threshold (max of {r['tolerance']:.0e} and "
            f"{r['floor_factor']:g} x its round-off floor; {r['floor_limited']} of "
            f"{r['pairs']} pairs set by the floor)")


def _cmd_info(args) -> int:
    from .database import database_info
    from .store import residual_summary

    info = database_info(args.file)
    info["residuals"] = residual_summary(args.file)
    if args.json:
        json.dump(info, sys.stdout, indent=1)
        sys.stdout.write("\n")
        return 0
    grid = " x ".join(f"{g['joint']} {g['from_deg']:g}..{g['to_deg']:g} deg ({g['points']})"
                      for g in info["grid"])
    print(f"{info['file']}: {info['scenario']} (schema {info['schema_version']}, "
          f"modal-db {info['software_version']}, {info['size_bytes'] / 1e3:.1f} kB)")
    print(f"grid: {grid}; {info['points_complete']}/{info['points']} points, "
          f"{info['edges_complete']}/{info['edges']} overlaps complete")
    print(f"modes: {info['modes']} tracked + {info['guard']} guard; full shapes: "
          f"{'yes' if info['full_shapes'] else 'no'}; warm-started solves: "
          f"{info['warm_solves']}")
    print(f"structure hash: {info['structure_hash'][:16]}")
    print(_residual_line(info["residuals"]))
    prov = info["provenance"]
    print(f"built: {prov.get('created')} on {prov.get('host')}, "
          f"{prov.get('scheduler') or 'local pool'}")
    if not info["tracking_complete"]:
        print("tracking: not yet written (the build has not finished)")
        return 0
    print("mode   min [Hz]   max [Hz]  min MAC")
    for t in info["tracked"]:
        tag = "  (guard)" if t["guard"] else ""
        print(f"{t['mode']:4d} {t['min_hz']:10.4f} {t['max_hz']:10.4f} "
              f"{t['min_neighbour_mac']:8.3f}{tag}")
    ref = info.get("refinement", {})
    if ref.get("checked") is False:
        print("refinement: the last level is not checked yet (rerun modal-db build)")
    for rnd in ref.get("rounds", []):
        spans = ", ".join(f"{iv['joint']} {iv['from_deg']:g}..{iv['to_deg']:g}"
                          for iv in rnd["intervals"])
        print(f"refinement level {rnd['level']}: bisected {spans} deg")
    if ref.get("unresolved"):
        spans = ", ".join(f"{iv['joint']} {iv['from_deg']:g}..{iv['to_deg']:g}"
                          for iv in ref["unresolved"])
        print(f"refinement: still flagged {spans} deg")
    mm = info.get("midedge_modal_mass")
    if mm:
        where = " .. ".join("(" + ", ".join(f"{x:g}" for x in q) + ")"
                            for q in mm["between_deg"])
        print(f"interpolation: the worst mid-edge modal mass of the blended modes is "
              f"{mm['worst']:.4f} (mode {mm['mode']}, between {where} deg; 1 where the modes "
              "do not change; [slew] basis = \"orthonormal\" restores it)")
    for e in info["events"]:
        print(f"{e['kind']}: modes {', '.join(map(str, e['modes']))} between "
              f"{e['between_deg'][0]} and {e['between_deg'][1]} deg")
    from .tracking import EVENT_MEANING
    for kind in sorted({e["kind"] for e in info["events"]}):
        print(f"  ({kind}: {EVENT_MEANING[kind]})")
    if not info["events"]:
        print("no crossings or veerings")
    return 0


def _cmd_verify(args) -> int:
    from .database import verify_database

    r = verify_database(args.file, args.scenario)
    for p in r.problems:
        print(f"modal-db: {args.file}: {p}", file=sys.stderr)
    if r.problems:
        return 1
    belongs = f", structure of {args.scenario}" if args.scenario else ""
    print(f"{args.file}: ok ({r.datasets} datasets read, checksums good, "
          f"{r.points_complete}/{r.points} points, {r.edges_complete}/{r.edges} overlaps"
          f"{belongs})")
    return 0


def _cmd_export(args) -> int:
    import math

    from maneuver.scenario import load_scenario

    from .database import open_database
    from .export import lpv_variables, plant_variables, write
    from .kinematics import frame_placements
    from .statespace import lpv, plant_at, torque_plant_at
    from .store import structure_hash

    # [slew] for its damping ratio; not [control], which may name the controller file
    # that is about to be designed from this plant.
    scen = load_scenario(args.scenario, sections=("slew",))
    if args.inputs == "torques" and not args.at:
        raise ScenarioError(args.scenario, "--inputs", "--at with torques as inputs (one plant "
                            "at a configuration; the LPV family takes accelerations)",
                            args.inputs)
    stem = Path(args.file).stem + ("_plant" if args.at else "_lpv")
    out = Path(args.output) if args.output else Path(args.file).with_name(
        f"{stem}.{args.format}")
    output_path(out, "-o", args.scenario)
    if args.damping is not None:
        zeta = args.damping
        if not (math.isfinite(zeta) and 0.0 <= zeta < 1.0):
            raise ScenarioError(args.scenario, "--damping", "a ratio in [0, 1)", zeta)
    else:
        zeta = scen.slew.damping_ratio if scen.slew is not None else 0.0
    db = open_database(args.file, scen, structure_hash(scen.structure))
    joints = tuple(j.name for j in scen.movable)
    free = scen.base == "free"
    if args.at:
        q = scen.q_from_degrees(parse_at(args.at, args.scenario))
        for c, name, axis in zip(db.joint_index, db.joints, db.axes):
            if not axis.min() - 1e-9 <= q[c] <= axis.max() + 1e-9:
                raise ScenarioError(args.scenario, "--at", f"{name} within the database grid "
                                    f"[{math.degrees(axis.min()):g}, "
                                    f"{math.degrees(axis.max()):g}] deg",
                                    f"{math.degrees(q[c]):g}")
        for j in (j for j in range(len(q)) if j not in db.joint_index):
            if abs(q[j] - db.q[0, j]) > 1e-9:
                raise ScenarioError(args.scenario, "--at", f"{joints[j]} at "
                                    f"{math.degrees(db.q[0, j]):g} deg, where the database "
                                    "holds it", f"{math.degrees(q[j]):g}")
        st = scen.structure
        fids = [st.tree.point_frames[name] for name in db.point_names]
        frames = (frame_placements(st.tree, db.q, fids)[1],
                  frame_placements(st.tree, q[None], fids)[1])
        if args.inputs == "torques":
            if free:
                raise ScenarioError(args.scenario, "--inputs", "a clamped base with torques "
                                    "as inputs (a free base's plant is not implemented yet)",
                                    args.inputs)
            model = torque_plant_at(db, st, q, zeta, frames)
        else:
            model = plant_at(db, q, zeta, joints, free, frames)
        write(out, plant_variables(model), args.format, stacked=False)
        where = ", ".join(f"{n}={math.degrees(q[j]):g}" for j, n in enumerate(joints))
        hz = ", ".join(f"{w / (2 * math.pi):.4g}" for w in model.omega)
        print(f"{out}: plant at {where} deg: {model.A.shape[0]} states, "
              f"{model.B.shape[1]} inputs, {model.C.shape[0]} outputs, zeta {zeta:g}; "
              f"modes at {hz} Hz")
    else:
        family = lpv(db, zeta, joints, free)
        write(out, lpv_variables(family), args.format, stacked=True)
        print(f"{out}: LPV family over {' x '.join(map(str, family['grid_shape']))} grid "
              f"points of {', '.join(family['grid_joints'])}: {family['A'].shape[1]} states, "
              f"{family['B'].shape[2]} inputs, {family['C'].shape[1]} outputs, "
              f"zeta {zeta:g}")
    return 0


def _cmd_plot(args) -> int:
    output_path(args.output, "-o", args.file)
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from .database import open_database
    from .outputs import OutputSet

    db = open_database(args.file)
    d0 = 0  # the first grid axis; other axes at their first value
    sel = [p for p in range(len(db.q)) if all(
        np.unravel_index(p, db.shape)[d] == 0 for d in range(len(db.shape)) if d != d0)]
    x = np.degrees(db.axes[d0])
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 7), sharex=True,
                                 gridspec_kw={"height_ratios": [3, 1]})
    f = db.data["omega"][sel] / (2 * np.pi)
    for t in range(db.modes):
        a1.plot(x, f[:, t], "o-", ms=3, label=f"mode {t + 1}", color=f"C{t % 10}")
    a1.set_ylabel("frequency [Hz]")
    a1.legend(fontsize=7, ncol=2)
    a1.set_title(f"{db.attrs.get('scenario_name', '')}: tracked system modes")
    mid, macs = [], []
    for e, (a, b) in enumerate(db.edges):
        if a in sel and b in sel:
            mid.append(0.5 * (np.degrees(db.q[a][db.joint_index[d0]])
                              + np.degrees(db.q[b][db.joint_index[d0]])))
            macs.append(db.edge_mac[e])
    if mid:
        macs = np.array(macs)
        for t in range(db.modes):
            a2.plot(mid, macs[:, t], ".-", color=f"C{t % 10}")
    a2.set_ylabel("MAC with neighbour")
    a2.set_xlabel(f"{db.joints[d0]} [deg]")
    a2.set_ylim(0, 1.05)
    fig.tight_layout()
    image = io.BytesIO()  # made in memory, then written whole (modal_db.outputs)
    fig.savefig(image, format=Path(args.output).suffix.lstrip(".").lower() or "png", dpi=120)
    with OutputSet() as outs:
        outs.write(args.output, image.getvalue())
    print(f"{args.output}: {db.modes} modes over {len(sel)} points")
    return 0


def add_database_commands(sub) -> None:
    """Register ``build``, ``info``, ``verify`` and ``plot`` on the subparsers ``sub``."""
    b = sub.add_parser("build", help="build or complete a modal database")
    b.add_argument("scenario", nargs="?", help="scenario TOML file with a [database] section")
    b.add_argument("--for", dest="slew", metavar="SLEW.toml", help="instead of SCENARIO: a "
                   "scenario with a [slew]; its database is built and refined along the slew "
                   "as maneuver run --tolerance would (default file: its cache)")
    b.add_argument("--tolerance", type=float, metavar="T", help="with --for: the grid "
                   "estimate's target, a fraction of the peak (default: [slew] tolerance "
                   "with refine = true)")
    b.add_argument("-o", "--output", metavar="FILE", help="database file (default: "
                   "<scenario>.db.h5 next to the scenario); an existing one is completed")
    b.add_argument("--workers", type=int, metavar="N", help="local worker processes "
                   "(default: all cores)")
    b.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler, tcp://HOST:PORT")
    b.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    b.set_defaults(func=_cmd_build)
    i = sub.add_parser("info", help="what a modal database holds")
    i.add_argument("file", help="database file")
    i.add_argument("--json", action="store_true", help="one JSON object on stdout")
    i.set_defaults(func=_cmd_info)
    v = sub.add_parser("verify", help="check a modal database's checksums and completeness")
    v.add_argument("file", help="database file")
    v.add_argument("scenario", nargs="?", help="scenario the file must belong to")
    v.set_defaults(func=_cmd_verify)
    p = sub.add_parser("plot", help="frequencies against joint angle, and neighbour MAC")
    p.add_argument("file", help="database file")
    p.add_argument("-o", "--output", required=True, metavar="PNG", help="output image")
    p.set_defaults(func=_cmd_plot)
    e = sub.add_parser("export", help="the database as a state-space plant at a "
                       "configuration (--at) or as an LPV family over its grid")
    e.add_argument("file", help="database file")
    e.add_argument("scenario", help="the scenario it was built for (names, damping)")
    e.add_argument("--at", action="append", metavar="JOINT=DEG",
                   help="one plant at this configuration (repeatable; default: the family "
                   "of plants at every grid point)")
    e.add_argument("--damping", type=float, metavar="ZETA", help="modal damping ratio "
                   "(default: the scenario's [slew] damping_ratio, else 0)")
    e.add_argument("--inputs", choices=("accelerations", "torques"), default="accelerations",
                   help="the joints' inputs: their accelerations (default; the modes alone "
                   "are states) or their torques (the joint angles become states too)")
    e.add_argument("--format", choices=("npz", "mat", "json"), default="npz",
                   help="npz (default), mat (MATLAB / Octave) or json")
    e.add_argument("-o", "--output", metavar="FILE", help="output file (default: beside the "
                   "database, <name>_plant.<format> or <name>_lpv.<format>)")
    e.set_defaults(func=_cmd_export)


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="modal-db", description="System and component modes of articulated "
                "flexible structures.")
    from modal_db import __version__
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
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
    add_database_commands(sub)  # build, info, verify, plot (the modal database)
    return p


#: Longest message printed: a 50 MB value or a long solver text must not flood the terminal.
MESSAGE_CHARS = 290


def _message(exc: ModalDbError, args) -> str:
    """One line of at most MESSAGE_CHARS characters that names the file: an error raised
    where no file is known (a solver failure, a mechanism) gets the command's scenario or
    database in front."""
    text = " ".join(str(exc).split())
    suspect = _suspect(exc, args)
    if suspect is not None:
        text = (f"{suspect.field} = {suspect.value:.6g} is the likely cause (expected "
                f"{suspect.expected}): {text}")
    if getattr(exc, "source", None) is None:
        for name in ("scenario", "file", "results", "database"):
            src = getattr(args, name, None)
            if isinstance(src, str) and src not in text:
                text = f"{src}: {text}"
                break
    if len(text) > MESSAGE_CHARS:
        text = text[:MESSAGE_CHARS - 3] + "..."
    return text


def _suspect(exc: ModalDbError, args):
    """The scenario field most likely behind a solver failure (:mod:`modal_db.diagnose`),
    or None: only for failures a wrong number causes, and only when the command has a
    scenario that parses (the error would have been a ScenarioError otherwise)."""
    symptom = getattr(exc, "symptom", None)
    path = getattr(args, "scenario", None)
    if symptom is None or not isinstance(path, str):
        return None
    import tomllib

    from .diagnose import likely_field
    try:
        with open(path, "rb") as f:
            raw = tomllib.load(f)
    except (OSError, ValueError, RecursionError):
        return None
    return likely_field(raw, symptom)


def dispatch(prog: str, args) -> int:
    """Run a parsed command: a :class:`ModalDbError` becomes one line on stderr and exit
    status 2, Ctrl-C status 130, a closed stdout pipe a quiet 0. Shared by ``modal-db`` and
    ``maneuver``."""
    try:
        faults.hit("start")
        import numpy as np  # here, not above: a Ctrl-C during the imports is one line too

        # An overflow or an invalid operation anywhere means numbers the model cannot carry
        # (a modulus of 1e300, a density of 1e-300): one line instead of stray warnings and
        # a wrong diagnosis further down.
        with np.errstate(over="raise", invalid="raise", divide="raise"):
            status = args.func(args)
        sys.stdout.flush()  # a full disk under a redirected report fails here, not at exit
        return status
    except ModalDbError as exc:
        print(f"{prog}: {_message(exc, args)}", file=sys.stderr)
        if getattr(exc, "unclean", False):
            # A write failed inside HDF5, which can then neither close the file nor exit
            # without crashing (modal_db.store): end here, the message out, status 2.
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(2)
        return 2
    except (FloatingPointError, OverflowError) as exc:  # (OverflowError: Python floats)
        err = ModelError(f"the computation overflowed ({exc}): some number of the input is "
                         "too large or too small for the model (check its units)", "scale")
        print(f"{prog}: {_message(err, args)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `modal-db reference ... | head`: not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:
        return _report_lost(prog, exc)


def _report_lost(prog: str, exc: OSError) -> int:
    """Standard output on a full disk or a failing device (``> build.log``): one line on
    stderr, status 2, and the rest of the report sent nowhere, so the exit's own flush
    does not fail again with a traceback. Any other OSError is not this and is raised.

    It is told by what it is not: every file a command writes fails as a
    :class:`~modal_db.errors.StorageError` and every file it reads with its name, so a
    full disk or an I/O error naming no file is a stream's (stderr's own cannot be said)."""
    if exc.errno not in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO) \
            or exc.filename is not None:
        raise exc
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    reason = os.strerror(exc.errno) if exc.errno else str(exc)
    try:
        print(f"{prog}: standard output: writing the report: {reason[0].lower()}{reason[1:]}; "
              "the command stopped there (the files it had written are complete)",
              file=sys.stderr, flush=True)
    except OSError:
        pass  # stderr on the same full disk: the status says it
    return 2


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
