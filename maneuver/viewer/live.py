"""Live drawing in a browser while a simulation runs, and replay with the time slider.

:class:`LiveViewer` is what ``maneuver run --view`` and ``maneuver view`` use::

    with LiveViewer(st, title="L-beam unfold") as lv:      # server on 127.0.0.1
        for k in steps:
            ...
            lv.show(q, asm.T @ u, t)          # deformed structure now (cheap: transforms)
        lv.play(frames)                        # the whole run, playable with the time slider
        lv.hold()                              # keep it up until Ctrl-C

If the server cannot start, the first call prints one line and every call is a no-op: the
simulation goes on and writes its results.

Deformation scale while streaming: with ``scale=None`` the scale is automatic and can only
decrease: each shown frame's largest elastic displacement so far sets it (the same rule as
:func:`~maneuver.viewer.frames.auto_scale`); a change is printed once.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from . import scene
from .frames import TARGET_FRACTION, Frames, frames_from_motion, max_elastic, nice, structure_size
from .server import MeshcatServer


class LiveViewer:
    """Stream a structure's motion to MeshCat.

    Parameters
    ----------
    st : modal_db.structure.Structure, optional
        Needed by :meth:`show`; :meth:`show_frame` and :meth:`play` work without it.
    scale
        Deformation scale; None: automatic.
    title
        Printed with the URL.
    web_port, zmq_port
        Fixed ports (default: MeshCat's search from 7000 and 6000).
    open_browser
        Open the system browser on the page.
    log, warn
        Where the viewer's messages (URL, scale) and its one-line warnings go, e.g.
        ``print``; None: nowhere (``active`` still tells whether the server runs).
    """

    def __init__(self, st=None, *, scale: float | None = None, title: str = "",
                 web_port: int | None = None, zmq_port: int | None = None,
                 open_browser: bool = False, log: Callable[[str], None] | None = None,
                 warn: Callable[[str], None] | None = None):
        self.st, self.title, self.open_browser = st, title, open_browser
        self.fixed_scale = scale
        self.scale: float | None = scale
        self.log = log
        self.server = MeshcatServer(web_port, zmq_port, warn=warn)
        self._drawn = False
        self._max_elastic = 0.0

    def _print(self, msg: str) -> None:
        if self.log is not None:  # the command layer's printer; a library user's logger
            self.log(msg)

    @property
    def active(self) -> bool:
        return self.server.active

    @property
    def url(self) -> str | None:
        return self.server.web_url

    def __enter__(self) -> LiveViewer:
        if self.server.start():
            self._print(f"viewer: {self.url}" + (f" ({self.title})" if self.title else ""))
            if self.open_browser:
                import webbrowser

                webbrowser.open(self.url, new=2)
        return self

    def __exit__(self, *exc) -> None:
        self.server.stop()

    def close(self) -> None:
        self.server.stop()

    def _send_all(self, cmds) -> None:
        for c in cmds:
            if not self.server.send(c):
                return

    def _update_scale(self, frames: Frames) -> float:
        if self.fixed_scale is not None:
            return float(self.fixed_scale)
        self._max_elastic = max(self._max_elastic, max_elastic(frames))
        if self._max_elastic <= 0:
            return self.scale or 1.0
        s = nice(TARGET_FRACTION * structure_size(frames) / self._max_elastic)
        if self.scale is None or s < self.scale:
            if self.scale is not None:
                self._print(f"viewer: deformation x {s:g} (automatic, was {self.scale:g})")
            self.scale = s
        return self.scale

    def show_frame(self, frames: Frames, k: int = 0) -> None:
        """Draw frame k of ``frames``."""
        if not self.active:
            return
        one = frames.subset(np.array([k]))
        s = self._update_scale(one) if frames.scale is None else float(frames.scale)
        if not self._drawn:
            self._send_all(scene.static_commands(one, s))
            self._drawn = True
            self._print(f"viewer: {scene.scale_text(one, s)}")
        for path, T in scene.frame_transforms(one, 0, s).items():
            if not self.server.send(scene._set_transform(path, T)):
                return

    def show(self, q, u, t: float = 0.0) -> None:
        """Draw the structure at angles q (rad) with full nodal elastic DOFs u (6 N, base
        frame, as in :func:`~maneuver.viewer.frames.frames_from_motion`)."""
        if not self.active:
            return
        if self.st is None:
            raise ValueError("LiveViewer.show needs the structure (LiveViewer(st, ...))")
        fr = frames_from_motion(self.st, np.array([t]), np.asarray(q, float)[None, :],
                                np.asarray(u, float)[None, :], fps=None, title=self.title)
        self.show_frame(fr, 0)

    def play(self, frames: Frames, play: bool = True) -> None:
        """Replace the scene by ``frames`` as an animation (play / pause / time slider in the
        page's Animations controls)."""
        if not self.active:
            return
        s = scene.draw_scale(frames)
        self.server.send({"type": "delete", "path": scene.ROOT})
        self._send_all(scene.scene_commands(frames, s, play=play))
        self._drawn = True
        self._print(f"viewer: {frames.count} frames, {frames.t[-1] - frames.t[0]:.3g} s, "
                    f"{scene.scale_text(frames)}")

    def hold(self, message: str = "viewer: press Ctrl-C to stop the viewer") -> None:
        """Keep the server up until Ctrl-C (returns then, without raising)."""
        if not self.active:
            return
        self._print(message)
        try:
            while self.server.proc.poll() is None:
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass
