"""The ``maneuver`` command.

``maneuver study SCENARIO [-o DIR] [--json FILE]``
    The paper's transient comparison (system modes, component modes, Craig-Bampton, direct
    integration) for the scenario's load cases; writes a plot, a Markdown report and a JSON
    summary.

``maneuver run SCENARIO [--db FILE] [--method ...] [-o RESULTS.h5] [--csv DIR] [--plot DIR]``
    The scenario's slew (see :mod:`maneuver.run`).

``maneuver sweep SCENARIO [--db FILE] [-o DIR] [--find-shortest --max-residual M ...]``
    A trade study over the ``[sweep]`` durations and profiles from one database (see
    :mod:`maneuver.sweep`): a table (CSV, HDF5) and plots; with ``--find-shortest``, the
    shortest duration per profile that meets the limits.

``maneuver compare RESULTS.h5 REFERENCE.h5``
    Max |diff| / peak of every shared point's elastic displacement and joint torque, at the
    first file's samples with the reference interpolated there.

``maneuver view RESULTS.h5 [--html FILE] [--scale S] [--fps F] [--group G] [--port P]``
    Replay the frames a run stored in its results file (group ``/viewer`` by default): write
    the offline page with ``--html``, else serve it live on 127.0.0.1 until Ctrl-C (or, if
    the server cannot start, write the page to ``out/view/<results name>.html``).
``maneuver modeshape SCENARIO [--at JOINT=DEG] [--mode N] [--html FILE] [--view] [--png FILE]``
    Animate one system mode at a configuration (default: the file's angles, mode 1): an
    offline page (``--html``, default ``out/modeshape/<scenario>_mode<N>.html``), live
    (``--view``), and/or a screenshot from headless Chromium (``--png``).

This module is the package's command layer: it alone parses arguments, prints and chooses
exit codes; everything it calls returns values or raises.

Any :class:`~modal_db.errors.ModalDbError` becomes one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from modal_db.cli import Parser, dispatch, output_path
from modal_db.errors import ModalDbError, ScenarioError


def _say(msg: str) -> None:
    print(msg, flush=True)


def _warn(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _cmd_study(args) -> int:
    import io
    import json

    from modal_db.outputs import OutputSet

    from .scenario import load_scenario
    from .study import METHODS, run_study, summary, write_plot, write_report

    if args.output:
        output_path(args.output, "-o", args.scenario, folder=True)
    if args.json:
        output_path(args.json, "--json", args.scenario)
    scen = load_scenario(args.scenario)
    out = Path(args.output) if args.output else Path("out") / "study" / scen.path.stem
    spec, results = run_study(scen)
    plot = io.BytesIO()
    write_plot(scen, spec, results, plot)
    data = summary(scen, spec, results)
    text = json.dumps(data, indent=1).encode()
    with OutputSet() as outs:  # a full disk: one line, the previous set as it was
        outs.write(out / "responses.png", plot.getvalue())
        outs.write(out / "report.md",
                   write_report(scen, spec, results, "responses.png").encode())
        outs.write(out / "summary.json", text)
        if args.json:
            outs.write(Path(args.json), text)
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
    return run_command(args)


def _cmd_compare(args) -> int:
    from .results import compare_results, read_results

    ref, other = read_results(args.reference), read_results(args.results)
    c = compare_results(other, ref, (str(args.results), str(args.reference)))
    print(f"{args.results} ({other.attrs.get('method', '?')}) against {args.reference} "
          f"({ref.attrs.get('method', '?')}): max |diff| / peak of the reference")
    t0, t1 = c["span"]
    print(f"  compared: t = {t0:.6g} to {t1:.6g} s ({len(other.t)} samples, the reference "
          f"interpolated there); points: {', '.join(c['points']) or 'none'}; joints: "
          f"{', '.join(c['torques']) or 'none'}")
    for name, (d, peak) in c["points"].items():
        print(f"  {name}: elastic displacement {100 * d:.3f} % (peak {peak:.4g} m)")
    for name, (d, peak) in c["torques"].items():
        print(f"  {name}: joint torque {100 * d:.3f} % (peak {peak:.4g} N m)")
    return 0


def run_command(args) -> int:
    """The ``maneuver run`` command."""
    import numpy as np

    from modal_db.scenario import scenario_notes

    from .joint_reactions import summary_lines as reaction_lines
    from .run import run_slew
    from .scenario import load_scenario
    from .section_loads import summary_lines
    scen = load_scenario(args.scenario)
    out = Path(args.output) if args.output else Path("out") / scen.path.stem / (
        f"{args.method}.h5")
    # Every output checked before the slew is computed.
    output_path(out, "-o", scen.path)
    for opt, value in (("--csv", args.csv), ("--plot", args.plot)):
        if value:
            output_path(value, opt, scen.path, folder=True)
    if args.html:
        output_path(args.html, "--html", scen.path)

    def log(msg):
        print(msg, file=sys.stderr)

    live = None
    if args.view:
        from .viewer.live import LiveViewer
        live = LiveViewer(scen.structure, scale=args.scale, title=scen.name,
                          log=_say, warn=_warn).__enter__()
    try:
        r = run_slew(scen, args.method, args.db, log, fps=args.fps, scale=args.scale,
                     live=live, engine_options=_engine_options(scen, args),
                     tolerance=args.tolerance)
        written = _write_outputs(args, out, r, scen.name)
    except BaseException:
        if live is not None:
            live.close()
        raise
    for note in scenario_notes(scen):
        print(f"note: {note}")
    model = f" ({r.attrs['model']} model)" if "model" in r.attrs else ""
    print(f"{scen.name}: {args.method}{model}, {len(r.t)} steps over {r.t[-1]:g} s")
    for p, u in r.elastic.items():
        mag = np.linalg.norm(u, axis=1)
        i = int(np.argmax(mag))
        print(f"  {p}: peak elastic displacement {mag[i]:.4g} m at t = {r.t[i]:.4g} s")
    rate, acc = r.slew.peaks()
    for j, (name, w, dw) in enumerate(zip(r.joints, np.degrees(rate), np.degrees(acc))):
        if name in r.control:  # torque-driven: the motion the torques made, not the script
            w, dw = np.degrees(np.abs(r.qd[:, j]).max()), np.degrees(np.abs(r.qdd[:, j]).max())
        if w > 0:
            print(f"  {name}: peak rate {w:.4g} deg/s, peak acceleration {dw:.4g} deg/s^2")
    _print_control(r)
    for line in summary_lines(r.t, r.sections) + reaction_lines(r.t, r.reactions):
        print(line)
    _print_base(r)
    _print_estimate(r)
    for w in filter(None, r.attrs["warnings"].split("\n")):
        print(f"  warning: {w}")
    print(f"results: {out}")
    if "csv" in written:
        print(f"csv:     {', '.join(str(p) for p in written['csv'])}")
    if "plots" in written:
        print(f"plots:   {', '.join(str(p) for p in written['plots'])}")
    if "html" in written:
        from .viewer.frames import draw_scale
        size = written["html"]
        print(f"html:    {args.html} ({size / 1e6:.2f} MB, {len(r.frames.t)} frames, "
              f"deformation x {draw_scale(r.frames):g}"
              f"{' (automatic)' if args.scale is None else ''}; opens offline in a browser)")
        for note in r.frames.notes:  # what the page draws otherwise (a URDF mesh not found)
            print(f"note: {note}")
    if live is not None:
        try:
            if live.active and r.frames is not None:
                print(f"viewer:  {live.url}: the finished run, with the time slider "
                      "(Ctrl-C to stop)")
                live.play(r.frames)
                live.hold()
        finally:
            live.close()
    return 0


def _engine_options(scen, args) -> dict:
    """``--exudyn-split`` / ``--exudyn-step``, checked; only with ``--method exudyn`` (the
    ``engine_options`` of :func:`maneuver.run.run_slew`)."""
    out = {}
    for opt, key, ok, what in (("--exudyn-split", "split", lambda x: 1 <= x <= 64,
                                "an integer in [1, 64]"),
                               ("--exudyn-step", "step", lambda x: 1e-6 <= x <= 1.0,
                                "a step in [1e-6, 1] s")):
        value = getattr(args, opt[2:].replace("-", "_"), None)
        if value is None:
            continue
        if args.method != "exudyn":
            raise ScenarioError(scen.path, opt, "--method exudyn with this option",
                                args.method)
        if not (math.isfinite(value) and ok(value)):
            raise ScenarioError(scen.path, opt, what, value)
        out[key] = value
    return out


def _write_outputs(args, out: Path, r, title: str) -> dict:
    """Write every output the run asked for as one set (:class:`modal_db.outputs.OutputSet`):
    if one fails (a full disk), none replaces its previous version. Returns what was
    written (``csv`` and ``plots``: paths, ``html``: bytes), for the summary."""
    from modal_db.outputs import OutputSet

    from .results import write_csv, write_plots, write_results
    written = {}
    with OutputSet() as outs:
        write_results(out, r, outs)
        if args.csv:
            written["csv"] = write_csv(Path(args.csv), r, outs)
        if args.plot:
            written["plots"] = write_plots(Path(args.plot), r, title, outs)
        if r.frames is not None and args.html:
            from .viewer.scene import write_html
            written["html"] = write_html(Path(args.html), r.frames, outputs=outs)
    return written


def _print_control(r) -> None:
    """Each torque-driven joint's peak applied torque and tracking error (when), and the
    energy balance: the torques' work against the change of kinetic plus elastic energy."""
    if not r.control:
        return
    import numpy as np

    for name, c in r.control.items():
        if not name:
            continue
        if name == "base" and np.ndim(c["applied_torque"]) == 2:
            _print_base_law(r.t, c)
            continue
        tau, err = np.abs(c["applied_torque"]), np.degrees(np.abs(c["tracking_error"]))
        i, j = int(np.argmax(tau)), int(np.argmax(err))
        clipped = np.abs(c["commanded_torque"]) > tau * (1 + 1e-12) + 1e-300
        sat = f", limited {100 * clipped.mean():.3g} % of the samples" if clipped.any() else ""
        print(f"  {name}: torque-driven, peak torque {tau[i]:.4g} N m at t = {r.t[i]:.4g} s"
              f"{sat}; off its reference by {err[j]:.3g} deg at most (t = {r.t[j]:.4g} s), "
              f"{np.degrees(c['tracking_error'][-1]):.3g} deg at the end")
    e = r.control[""]
    if "energy" not in e:  # an engine's run: its energy is not computed
        print(f"  energy: the torques did {e['work'][-1]:.6g} J")
        return
    work, de = e["work"][-1], e["energy"][-1] - e["energy"][0]
    scale = max(np.abs(e["work"]).max(), 1e-300)
    print(f"  energy: the torques did {work:.6g} J, kinetic + elastic energy changed by "
          f"{de:.6g} J (difference {abs(work - de) / scale:.2g} of the work: the "
          "integration's error, and the work of damping, loads and scripted joints where the "
          "run has them)")


def _print_base_law(t, c: dict) -> None:
    """A torque-driven free base's peak torque (N m, its norm) and attitude error (deg)."""
    import numpy as np

    tau = np.linalg.norm(c["applied_torque"], axis=1)
    err = np.degrees(np.linalg.norm(c["attitude_error"], axis=1))
    i, j = int(np.argmax(tau)), int(np.argmax(err))
    print(f"  base: torque-driven, peak torque {tau[i]:.4g} N m at t = {t[i]:.4g} s; off its "
          f"reference attitude by {err[j]:.3g} deg at most (t = {t[j]:.4g} s), {err[-1]:.3g} "
          "deg at the end")


def _print_base(r) -> None:
    """A free base's turn from its first pose (axis-angle, degrees), if it has one."""
    if "base_pose" in r.monitor:
        import numpy as np

        from .base import attitude_change
        end, axis, peak, when = attitude_change(r.t, r.monitor["base_pose"])
        print(f"  base: turned {np.degrees(end):.4g} deg about "
              f"[{', '.join(f'{x:.3g}' for x in axis)}] (its first axes) by the end, "
              f"{np.degrees(peak):.4g} deg at most (t = {when:.4g} s)")


def _print_estimate(r) -> None:
    """The error estimate's line, saying what it covers where it is read: the model's
    omissions, the grid's interpolation, the next modes and the beams' and lattices' FE
    mesh, not the beam theory (docs/slews-and-sweeps.md, "The error estimate"); and what a
    refinement added."""
    if "error_estimate" in r.monitor:
        est = r.monitor["error_estimate"]
        parts = []
        for key, what in (("estimate_grid", "the grid's interpolation"),
                          ("estimate_modes", "the next modes"),
                          ("estimate_mesh", "the FE mesh")):
            x = r.monitor.get(key)
            parts.append(f"{what} {100 * x.max():.3g} %" if x is not None
                         else f"not {what}")
        print(f"  error estimate: {100 * est.max():.3g} % of the peak at most (tolerance "
              f"{100 * r.slew.tolerance:g} %): the model's omissions and the outputs' "
              f"kinematics, {', '.join(parts)}; not the beam theory (/monitor/error_estimate)")
    if "refinement" in r.attrs:
        print(f"  database refined along the slew: {r.attrs['refinement']}")


def _positive(kind, zero: bool = False):
    """argparse type: a finite number > 0 (or >= 0 with ``zero``)."""
    import math

    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not (math.isfinite(v) and (v >= 0 if zero else v > 0)):
            what = "a finite number >= 0" if zero else "a positive finite number"
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return v
    return parse


def _report_html(path: Path, size: int, frames, scale) -> None:
    from .viewer.scene import scale_text

    print(f"html:    {path} ({size / 1e6:.2f} MB, {frames.count} frames, "
          f"{scale_text(frames, scale)})")
    for note in frames.notes:  # what the page draws otherwise (a URDF mesh not found)
        print(f"note: {note}")


def _serve(frames, scale, port, title) -> bool:
    from .viewer.live import LiveViewer

    with LiveViewer(scale=scale, title=title, web_port=port, log=_say, warn=_warn) as lv:
        if not lv.active:
            return False
        lv.play(frames.with_scale(scale) if scale is not None else frames)
        lv.hold()
    return True


def _cmd_view(args) -> int:
    import h5py

    from .viewer.frames import decimate, read_frames
    from .viewer.scene import write_html

    path = Path(args.results)
    if args.html:
        output_path(args.html, "--html", path)
    try:
        with h5py.File(path, "r") as f:
            if args.group not in f:
                raise ModalDbError(f"{path}: no group {args.group} (a results file written "
                                   "with viewer frames is expected)")
            frames = read_frames(f[args.group])
    except OSError as exc:
        raise ModalDbError(f"{path}: cannot read as HDF5 ({exc})") from None
    frames = frames.subset(decimate(frames.t, args.fps))
    if args.scale is not None:
        frames = frames.with_scale(args.scale)
    if args.html is None and _serve(frames, args.scale, args.port, frames.title):
        return 0
    out = Path(args.html) if args.html else Path("out/view") / (path.stem + ".html")
    _report_html(out, write_html(out, frames), frames, args.scale)
    return 0


def _cmd_modeshape(args) -> int:
    from modal_db import assemble, build_structure, load_scenario, system_modes
    from modal_db.cli import parse_at

    from .viewer.frames import frames_from_modes
    from .viewer.scene import scale_text

    scen = load_scenario(args.scenario)
    for opt, value in (("--html", args.html), ("--png", args.png)):
        if value:
            output_path(value, opt, scen.path)
    q = scen.q_from_degrees(parse_at(args.at, args.scenario))
    st = build_structure(scen)
    asm = assemble(st, q)
    n_elastic = asm.n - (len(asm.rigid_dirs) if asm.free else 0)
    if args.mode > n_elastic:
        raise ScenarioError(args.scenario, "--mode", f"a mode number from 1 to {n_elastic} "
                            "(the model's elastic DOFs)", args.mode)
    count = min(max(args.mode, scen.mode_count), n_elastic)
    ms = system_modes(asm, count)
    if not 1 <= args.mode <= ms.count:
        raise ScenarioError(args.scenario, "--mode", f"a mode number from 1 to {ms.count}",
                            args.mode)
    frames = frames_from_modes(st, q, ms, args.mode - 1, asm=asm, fps=args.fps,
                               scale=args.scale)
    print(f"{frames.title}: {scale_text(frames)}")
    _modeshape_files(args, frames)
    if args.view:
        _serve(frames, args.scale, args.port, frames.title)
    return 0


def _modeshape_files(args, frames) -> None:
    """The modeshape's page and screenshot, written as one set
    (:class:`modal_db.outputs.OutputSet`): a full disk at either leaves both as they were.
    The screenshot is taken of the page in a temporary folder, before either is written."""
    import tempfile

    from modal_db.outputs import OutputSet

    from .viewer.scene import static_html

    page = None
    if args.html or not args.view:
        page = Path(args.html) if args.html else (
            Path("out/modeshape") / f"{Path(args.scenario).stem}_mode{args.mode}.html")
    html = static_html(frames).encode("utf-8") if page is not None or args.png else None
    shot = None
    if args.png:
        from .viewer.browser import find_chromium, screenshots

        if find_chromium() is None:
            print("maneuver: --png: no Chromium found (apt-get install chromium); "
                  "no screenshot")
        else:
            with tempfile.TemporaryDirectory() as tmp:
                (Path(tmp) / "mode.html").write_bytes(html)
                # a quarter period in: the largest deflection of the first half-cycle
                shot = screenshots(Path(tmp) / "mode.html", [0.25 * 2.0])[0][0]
    with OutputSet() as outs:
        if page is not None:
            outs.write(page, html)
        if shot is not None:
            outs.write(Path(args.png), shot)
    if page is not None:
        _report_html(page, len(html), frames, args.scale)
    if shot is not None:
        print(f"png:     {args.png}")


def _cmd_sweep(args) -> int:
    from .gain_sweep import GainSpec
    from .results import write_sweep
    from .scenario import load_scenario
    from .sweep import Limits, check_shortest, find_shortest, prepare
    scen = load_scenario(args.scenario)
    out = Path(args.output) if args.output else Path("out") / scen.path.stem / "sweep"
    output_path(out, "-o", scen.path, folder=True)
    if isinstance(scen.sweep, GainSpec):
        return _gain_sweep(args, scen, out)
    limits = None
    given = {"residual": args.max_residual, "peak": args.max_peak, "torque": args.max_torque,
             "stress": args.max_stress}
    if args.find_shortest and not any(v is not None for v in given.values()):
        raise ScenarioError(scen.path, "--find-shortest", "at least one of --max-residual, "
                            "--max-peak, --max-torque, --max-stress", "none")
    if not args.find_shortest and (args.point or any(v is not None for v in given.values())):
        raise ScenarioError(scen.path, "--max-*", "--find-shortest with the limits", "no "
                            "--find-shortest")
    sw = prepare(scen, args.db, lambda m: print(m, file=sys.stderr))
    if args.max_stress is not None and sw.recovery is None:
        raise ScenarioError(scen.path, "--max-stress", "a [stresses.<body>] section (and a "
                            "database with section forces) to limit", "none")
    if args.find_shortest:
        point = args.point or sw.spec.points[0]
        if point not in sw.spec.points:
            raise ScenarioError(scen.path, "--point", "one of the sweep's points: "
                                + ", ".join(sw.spec.points), point)
        limits = Limits(point, **given)
    res = sw.run()
    print(f"{scen.name}: {len(res.duration)} slews ({', '.join(sw.spec.profiles)}), "
          f"{res.duration.min():g} to {res.duration.max():g} s, settle {sw.spec.settle:g} s")
    from .system_modes import THRESHOLDS
    over = res.rate_ratio > THRESHOLDS["rate_ratio"]
    if over.any():
        print(f"  warning: {int(over.sum())} slews have a rate ratio above "
              f"{THRESHOLDS['rate_ratio']:g} (up to {res.rate_ratio.max():.3g}; durations up "
              f"to {res.duration[over].max():.4g} s): the quasistatic system modes may not "
              "hold there (shaded in the plot)")
    shortest = find_shortest(sw, res, limits) if limits is not None else []
    method = args.check
    if method == "auto":
        import importlib.util
        method = "exudyn" if importlib.util.find_spec("exudyn") else "none"
    if method != "none":
        shortest = [check_shortest(sw, s, limits, method) for s in shortest]
    for s in shortest:
        if s.duration is None:
            print(f"  {s.profile}: no duration up to {s.failing:g} s meets the limits")
        elif s.failing is None:
            print(f"  {s.profile}: the shortest swept duration, {s.duration:g} s, meets the "
                  "limits already (sweep shorter ones)")
        else:
            print(f"  {s.profile}: shortest duration meeting the limits {s.duration:.5g} s "
                  f"({s.failing:.5g} s does not; {s.slews} more slews)")
        if s.check is not None:
            m, res_m, peak_m, tau = s.check
            print(f"    {m} at {s.duration:.5g} s: residual {res_m:.4g} m, peak {peak_m:.4g} m, "
                  f"torque {tau:.4g} N m")
    for path in write_sweep(out, res, scen.name, shortest):
        print(f"{path.suffix[1:]:<8} {path}")
    return 0


def _gain_sweep(args, scen, out: Path) -> int:
    """``maneuver sweep`` of a scenario with ``[sweep.gains]`` (:mod:`maneuver.gain_sweep`):
    a line per value as it is run, a summary, the table and plot."""
    import math

    from .gain_sweep import UNITS, prepare_gains, run_gains
    from .results import write_gain_sweep

    if args.find_shortest or args.point or any(
            v is not None for v in (args.max_residual, args.max_peak, args.max_torque,
                                    args.max_stress)):
        raise ScenarioError(scen.path, "--find-shortest", "a sweep of durations (no "
                            "--find-shortest or --max-* with [sweep.gains])", "[sweep.gains]")
    sw = prepare_gains(scen, args.db, lambda m: print(m, file=sys.stderr))
    s = sw.spec
    unit = f" {UNITS[s.gain]}" if UNITS[s.gain] else ""

    def row(i, v, r):
        head = f"  {s.joint} {s.gain} = {v:.5g}{unit}:"
        if r["diverged"]:
            print(f"{head} diverged ({r['reason'].split('got: ')[-1]})", flush=True)
            return
        pts = ", ".join(f"{p} residual {r['residual'][k]:.3g} m" for k, p in
                        enumerate(s.points))
        settled = "not settled" if math.isnan(r["settling"]) else \
            f"settling {r['settling']:.4g} s"
        print(f"{head} {settled}, overshoot "
              f"{100 * r['overshoot']:.3g} %, peak torque {r['torque']:.4g} N m, peak "
              f"tracking error {r['tracking']:.3g} rad" + (f", {pts}" if pts else ""),
              flush=True)
    res = run_gains(sw, row)
    print(f"{scen.name}: {len(res.values)} values of {s.joint} {s.gain}, "
          f"{res.values.min():.5g} to {res.values.max():.5g}{unit}; settling band "
          f"{100 * s.band:g} % of the slew; {int(res.diverged.sum())} diverged"
          + (f" ({s.gain} = {res.values[res.diverged].min():.5g} to "
             f"{res.values[res.diverged].max():.5g})" if res.diverged.any() else ""))
    for path in write_gain_sweep(out, res, f"{scen.name}: {s.joint} {s.gain}"):
        print(f"{path.suffix[1:]:<8} {path}")
    return 0


def add_view_commands(sub) -> None:
    """Register ``view`` and ``modeshape`` on the ``maneuver`` subparsers ``sub``."""
    v = sub.add_parser("view", help="replay a results file in MeshCat or as an offline page")
    v.add_argument("results", help="results file (HDF5) with viewer frames")
    v.add_argument("--html", metavar="FILE", help="write the offline page here instead of "
                   "serving it")
    v.add_argument("--scale", type=_positive(float), metavar="S",
                   help="deformation scale (default: automatic, stated on the page)")
    v.add_argument("--fps", type=_positive(float), default=30.0, metavar="F",
                   help="display frame rate (default 30)")
    v.add_argument("--group", default="/viewer", help="HDF5 group of the frames "
                   "(default /viewer)")
    v.add_argument("--port", type=int, metavar="P", help="web port of the live viewer "
                   "(default: the first free one from 7000)")
    v.set_defaults(func=_cmd_view)

    m = sub.add_parser("modeshape", help="animate a system mode (offline page, live or PNG)")
    m.add_argument("scenario", help="scenario TOML file")
    m.add_argument("--at", action="append", metavar="JOINT=DEG",
                   help="set a joint angle in degrees (repeatable); default: the file's angles")
    m.add_argument("--mode", type=_positive(int), default=1, metavar="N",
                   help="mode number, 1 = lowest (default 1)")
    m.add_argument("--html", metavar="FILE", help="offline page (default without --view: "
                   "out/modeshape/<scenario>_mode<N>.html)")
    m.add_argument("--view", action="store_true", help="serve it live on 127.0.0.1 until "
                   "Ctrl-C")
    m.add_argument("--png", metavar="FILE", help="also a screenshot from headless Chromium")
    m.add_argument("--scale", type=_positive(float), metavar="S",
                   help="deformation scale (default: automatic, stated on the page)")
    m.add_argument("--fps", type=_positive(float), default=30.0, metavar="F",
                   help="display frame rate (default 30)")
    m.add_argument("--port", type=int, metavar="P", help="web port of the live viewer")
    m.set_defaults(func=_cmd_modeshape)


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="maneuver", description="Transient and slew simulation of flexible "
                "structures.")
    from modal_db import __version__
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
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
    r.add_argument("--scale", type=_positive(float), help="deformation scale of the animation "
                   "(default: automatic, stated)")
    r.add_argument("--fps", type=_positive(float, zero=True), default=30.0,
                   help="animation frame rate (default 30; 0: no animation)")
    r.add_argument("--tolerance", type=float, metavar="T",
                   help="refine the database along the slew until the grid part of the "
                        "error estimate is below T (a fraction of the peak, e.g. 0.002); "
                        "also the warning level ([slew] tolerance with refine = true)")
    r.set_defaults(func=_cmd_run)
    w = sub.add_parser("sweep", help="a trade study: the slew over many durations and "
                       "profiles from one database")
    w.add_argument("scenario", help="scenario TOML file with [slew] and [sweep]")
    w.add_argument("--db", metavar="FILE", help="modal database (default as for run)")
    w.add_argument("-o", "--output", metavar="DIR", help="output folder (default: "
                   "out/<scenario>/sweep)")
    w.add_argument("--find-shortest", action="store_true", help="the shortest duration per "
                   "profile that meets the --max-* limits")
    w.add_argument("--point", metavar="NAME", help="the point the limits apply to (default: "
                   "the first of [sweep] points)")
    w.add_argument("--max-residual", type=_positive(float), metavar="M",
                   help="residual vibration limit, m")
    w.add_argument("--max-peak", type=_positive(float), metavar="M",
                   help="peak elastic displacement limit, m")
    w.add_argument("--max-torque", type=_positive(float), metavar="NM",
                   help="peak joint torque limit, N m")
    w.add_argument("--max-stress", type=_positive(float), metavar="PA",
                   help="peak von Mises stress limit of the [stresses] bodies, Pa")
    w.add_argument("--check", choices=("auto", "exudyn", "floating-frame", "direct", "none"),
                   default="auto", help="run each shortest duration once more with this "
                   "full-order method (default auto: Exudyn if installed, else none)")
    w.set_defaults(func=_cmd_sweep)
    c = sub.add_parser("compare", help="one results file against another (a reference)")
    c.add_argument("results", help="results file to judge")
    c.add_argument("reference", help="results file of the reference run (e.g. --method "
                   "exudyn)")
    c.set_defaults(func=_cmd_compare)
    add_view_commands(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    return dispatch("maneuver", build_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
