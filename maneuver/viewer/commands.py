"""``maneuver`` subcommands of the viewer.

``maneuver view RESULTS.h5 [--html FILE] [--scale S] [--fps F] [--group G] [--port P]``
    Replay the frames a run stored in its results file (group ``/viewer`` by default): write
    the offline page with ``--html``, else serve it live on 127.0.0.1 until Ctrl-C (or, if
    the server cannot start, write the page to ``out/view/<results name>.html``).
``maneuver modeshape SCENARIO [--at JOINT=DEG] [--mode N] [--html FILE] [--view] [--png FILE]``
    Animate one system mode at a configuration (default: the file's angles, mode 1): an
    offline page (``--html``, default ``out/modeshape/<scenario>_mode<N>.html``), live
    (``--view``), and/or a screenshot from headless Chromium (``--png``).

Both print the deformation scale they draw with.
"""

from __future__ import annotations

from pathlib import Path

from modal_db.errors import ModalDbError, ScenarioError


def _positive(kind):
    def parse(text: str):
        import argparse

        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not v > 0:
            raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
        return v
    return parse


def _report_html(path: Path, size: int, frames, scale) -> None:
    from .scene import scale_text

    print(f"html:    {path} ({size / 1e6:.2f} MB, {frames.count} frames, "
          f"{scale_text(frames, scale)})")


def _serve(frames, scale, port, title) -> bool:
    from .live import LiveViewer

    with LiveViewer(scale=scale, title=title, web_port=port) as lv:
        if not lv.active:
            return False
        lv.play(frames.with_scale(scale) if scale is not None else frames)
        lv.hold()
    return True


def _cmd_view(args) -> int:
    import h5py

    from .frames import decimate, read_frames
    from .scene import write_html

    path = Path(args.results)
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
    from modal_db.cli import _parse_at

    from .frames import frames_from_modes
    from .scene import scale_text, write_html

    scen = load_scenario(args.scenario)
    q = scen.q_from_degrees(_parse_at(args.at, args.scenario))
    st = build_structure(scen)
    asm = assemble(st, q)
    count = max(args.mode, scen.mode_count)
    ms = system_modes(asm, count)
    if not 1 <= args.mode <= ms.count:
        raise ScenarioError(args.scenario, "--mode", f"a mode number from 1 to {ms.count}",
                            args.mode)
    frames = frames_from_modes(st, q, ms, args.mode - 1, asm=asm, fps=args.fps,
                               scale=args.scale)
    print(f"{frames.title}: {scale_text(frames)}")
    wrote = None
    if args.html or not args.view:
        out = Path(args.html) if args.html else (
            Path("out/modeshape") / f"{Path(args.scenario).stem}_mode{args.mode}.html")
        _report_html(out, write_html(out, frames), frames, args.scale)
        wrote = out
    if args.png:
        from .browser import find_chromium, screenshots

        if find_chromium() is None:
            print("maneuver: --png: no Chromium found (apt-get install chromium); "
                  "no screenshot")
        else:
            import tempfile

            html = wrote
            tmp = None
            if html is None:
                tmp = tempfile.NamedTemporaryFile(suffix=".html", delete=False)
                tmp.close()
                html = Path(tmp.name)
                write_html(html, frames)
            # a quarter period in: the largest deflection of the first half-cycle
            shots, _ = screenshots(html, [0.25 * 2.0])
            png = Path(args.png)
            png.parent.mkdir(parents=True, exist_ok=True)
            png.write_bytes(shots[0])
            print(f"png:     {png}")
            if tmp is not None:
                Path(tmp.name).unlink()
    if args.view:
        _serve(frames, args.scale, args.port, frames.title)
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
