"""Headless Chromium driven over the DevTools protocol, for screenshots of the offline page.

No driver and no network port: Chromium is started with ``--remote-debugging-pipe`` and the
protocol's JSON messages (NUL-terminated) go over two pipes on its file descriptors 3 and 4.
Every request the page makes is recorded (``Network.requestWillBeSent``, WebSocket creation),
so a test can check that the offline page fetches nothing outside itself.

Flags: those known to work on this machine (see the machine notes): ``--headless
--no-sandbox --disable-gpu --disable-quic --no-first-run --disable-background-networking
--disable-component-update --disable-sync`` and a fresh ``--user-data-dir``, plus SwiftShader
for WebGL (``--use-angle=swiftshader --enable-unsafe-swiftshader``: without a GPU, Chromium no
longer falls back to software WebGL by itself).
"""

from __future__ import annotations

import base64
import json
import os
import select
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--mute-audio",
         "--hide-scrollbars", "--remote-debugging-pipe")


class BrowserError(RuntimeError):
    """Chromium failed to start, answered with an error, or did not answer in time."""


def find_chromium() -> str | None:
    """Path of a Chromium binary (``$CHROMIUM``, then chromium / chromium-browser /
    google-chrome on PATH), or None."""
    env = os.environ.get("CHROMIUM")
    if env and Path(env).exists():
        return env
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        p = shutil.which(name)
        if p:
            return p
    return None


def _high(fd: int) -> int:
    """fd moved to a descriptor number >= 10."""
    import fcntl

    new = fcntl.fcntl(fd, fcntl.F_DUPFD, 10)
    os.close(fd)
    return new


class Browser:
    """One headless Chromium with one page. Use as a context manager.

    ``timeout`` (s) bounds every wait for an answer: a deadline, so that a hung browser fails
    the caller instead of blocking it, not a measurement.
    """

    def __init__(self, binary: str | None = None, width: int = 1000, height: int = 700,
                 timeout: float = 60.0):
        self.binary = binary or find_chromium()
        if self.binary is None:
            raise BrowserError("no Chromium found (apt-get install chromium)")
        self.width, self.height, self.timeout = width, height, timeout
        self.requests: list[str] = []
        self.websockets: list[str] = []
        self.console: list[str] = []
        self._id = 0
        self._buf = b""
        self._events: list[dict] = []
        self.proc = None

    def __enter__(self) -> Browser:
        self._profile = tempfile.mkdtemp(prefix="flexslew-chromium-")
        to_chrome_r, self._to_chrome = os.pipe()
        self._from_chrome, from_chrome_w = os.pipe()
        # the child's ends above 9, so that moving them onto 3 and 4 cannot clobber them
        to_chrome_r, from_chrome_w = (_high(to_chrome_r), _high(from_chrome_w))
        args = [self.binary, *FLAGS, f"--user-data-dir={self._profile}",
                f"--window-size={self.width},{self.height}", "about:blank"]
        # The shell puts the pipes on fds 3 and 4, where --remote-debugging-pipe expects them.
        # (bash: dash's redirections take single-digit descriptors only)
        shell = f'exec "$0" "$@" 3<&{to_chrome_r} 4>&{from_chrome_w} {to_chrome_r}<&- ' \
            f'{from_chrome_w}>&-'
        cmd = [shutil.which("bash") or "/bin/bash", "-c", shell, *args]
        self.proc = subprocess.Popen(cmd, pass_fds=(to_chrome_r, from_chrome_w),
                                     stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL, start_new_session=True)
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        try:
            targets = self.call("Target.getTargets")["targetInfos"]
            page = next((t for t in targets if t["type"] == "page"), None)
            tid = page["targetId"] if page else self.call(
                "Target.createTarget", url="about:blank")["targetId"]
            self.session = self.call("Target.attachToTarget", targetId=tid,
                                     flatten=True)["sessionId"]
            for domain in ("Page", "Network", "Runtime"):
                self.call(f"{domain}.enable", session=True)
            self.call("Emulation.setDeviceMetricsOverride", session=True, width=self.width,
                      height=self.height, deviceScaleFactor=1, mobile=False)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc) -> None:
        if self.proc is not None and self.proc.poll() is None:
            try:
                self._send({"id": -1, "method": "Browser.close"})
                self.proc.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                os.killpg(self.proc.pid, 9)
                self.proc.wait()
        for fd in (self._to_chrome, self._from_chrome):
            try:
                os.close(fd)
            except OSError:
                pass
        shutil.rmtree(self._profile, ignore_errors=True)

    # -- protocol ---------------------------------------------------------------------------

    def _send(self, msg: dict) -> None:
        os.write(self._to_chrome, json.dumps(msg).encode() + b"\0")

    def _read(self, deadline: float) -> dict:
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise BrowserError(f"Chromium did not answer within {self.timeout:g} s")
            r, _, _ = select.select([self._from_chrome], [], [], left)
            if r:
                chunk = os.read(self._from_chrome, 1 << 20)
                if not chunk:
                    raise BrowserError("Chromium closed the DevTools pipe (it exited)")
                self._buf += chunk
        raw, self._buf = self._buf.split(b"\0", 1)
        return json.loads(raw)

    def _note(self, msg: dict) -> None:
        m, p = msg.get("method"), msg.get("params", {})
        if m == "Network.requestWillBeSent":
            self.requests.append(p["request"]["url"])
        elif m == "Network.webSocketCreated":
            self.websockets.append(p["url"])
        elif m == "Runtime.consoleAPICalled":
            self.console.append(" ".join(str(a.get("value", a.get("description", "")))
                                         for a in p.get("args", [])))
        elif m == "Runtime.exceptionThrown":
            self.console.append("exception: " + json.dumps(p.get("exceptionDetails", {}))[:500])
        self._events.append(msg)

    def call(self, method: str, session: bool = False, **params) -> dict:
        """Send one command and return its result (events met on the way are recorded)."""
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params}
        if session:
            msg["sessionId"] = self.session
        self._send(msg)
        deadline = time.monotonic() + self.timeout
        while True:
            ans = self._read(deadline)
            if ans.get("id") == self._id:
                if "error" in ans:
                    raise BrowserError(f"{method}: {ans['error']}")
                return ans.get("result", {})
            self._note(ans)

    def wait_event(self, method: str) -> dict:
        """Wait for (or find already received) an event of the page's session."""
        for i, e in enumerate(self._events):
            if e.get("method") == method:
                return self._events.pop(i)
        deadline = time.monotonic() + self.timeout
        while True:
            e = self._read(deadline)
            self._note(e)
            if e.get("method") == method:
                self._events.remove(e)
                return e

    # -- page -------------------------------------------------------------------------------

    def open(self, url: str) -> None:
        self._events.clear()
        self.call("Page.navigate", session=True, url=url)
        self.wait_event("Page.loadEventFired")

    def evaluate(self, expression: str):
        """Value of a JavaScript expression in the page (awaited if a promise)."""
        r = self.call("Runtime.evaluate", session=True, expression=expression,
                      returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in r:
            raise BrowserError(f"{expression[:80]}: {r['exceptionDetails']}")
        return r["result"].get("value")

    def wait_for(self, expression: str, poll: float = 0.1):
        """Poll a JavaScript expression until it is truthy; returns its value."""
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            v = self.evaluate(expression)
            if v:
                return v
            time.sleep(poll)
        raise BrowserError(f"not true within {self.timeout:g} s: {expression}")

    def screenshot(self) -> bytes:
        """PNG of the viewport."""
        return base64.b64decode(self.call("Page.captureScreenshot", session=True,
                                          format="png")["data"])


#: JavaScript: true once the offline page has built its scene and loaded its animation.
READY_JS = "typeof viewer !== 'undefined' && viewer.animator.actions.length"


def show_time(b: Browser, t: float) -> None:
    """Pause the page's animation at time t (s) and render it: MeshCat's
    ``viewer.animator`` is the GUI's time slider (``seek`` clamps to the clip)."""
    b.evaluate(f"viewer.animator.pause(); viewer.animator.seek({float(t)!r}); "
               "viewer.render(); true")
    # one more animation frame so the compositor has the new picture
    b.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame("
               "() => r(true))))")


def screenshots(html_file: str | Path, times, binary: str | None = None,
                width: int = 1000, height: int = 700) -> tuple[list[bytes], Browser]:
    """Open an offline page, and return PNG screenshots at the animation times ``times``
    and the (closed) browser, whose ``requests`` / ``websockets`` / ``console`` say what the
    page did."""
    url = Path(html_file).resolve().as_uri()
    with Browser(binary, width, height) as b:
        b.open(url)
        b.wait_for(READY_JS)
        shots = []
        for t in times:
            show_time(b, t)
            shots.append(b.screenshot())
    return shots, b
