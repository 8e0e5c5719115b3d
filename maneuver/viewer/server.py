"""The MeshCat server, made safe: loopback only, never outliving its program, optional.

meshcat-python 0.3.2's own ``Visualizer()`` has sharp edges (LIBRARY-NOTES.md): its server
listens on every interface (0.0.0.0 and [::]) although it prints 127.0.0.1, ``close()`` raises,
the server child survives a parent killed by a signal, ``wait()`` blocks forever without a
browser. They are wrapped here and nowhere else:

* the server is MeshCat's own ``ZMQWebSocketBridge`` started by this module (``python -m
  maneuver.viewer.server``) with tornado's ``listen`` bound to 127.0.0.1 (ZeroMQ already is);
* the parent talks to it over its ZeroMQ REQ socket with a receive timeout (no
  ``Visualizer``, so nothing blocks forever and nothing prints);
* it dies with its parent: :meth:`MeshcatServer.stop` (context manager exit, which also runs on
  an exception or Ctrl-C) and an ``atexit`` hook kill it; and the child watches its stdin, a
  pipe from the parent, and exits when it reads end-of-file - which happens however the parent
  ends, SIGKILL included;
* if it cannot start (a fixed port is taken, meshcat missing, ...) :meth:`start` prints one
  line and returns False, and every later call is a no-op.
"""

from __future__ import annotations

import atexit
import os
import subprocess
import sys
import threading
from collections.abc import Callable

HOST = "127.0.0.1"
#: Deadline (s) for the server to print its URLs, and for each command's reply.
START_TIMEOUT = 30.0
REPLY_TIMEOUT_MS = 10_000


class MeshcatServer:
    """A MeshCat server child on 127.0.0.1, and a connection to it.

    Parameters
    ----------
    web_port
        HTTP/websocket port; None: the first free one from 7000 (MeshCat's search).
    zmq_port
        ZeroMQ port; None: the first free one from 6000.
    warn
        Callable taking the one-line warnings (the command layer passes a printer to
        stderr); None: dropped.
    """

    def __init__(self, web_port: int | None = None, zmq_port: int | None = None,
                 warn: Callable[[str], None] | None = None):
        self.web_port, self.zmq_port = web_port, zmq_port
        self.warn_to = warn
        self.proc: subprocess.Popen | None = None
        self.web_url: str | None = None
        self.zmq_url: str | None = None
        self._sock = None
        self._lock = threading.Lock()
        self.failed = False

    # -- life cycle -------------------------------------------------------------------------

    @property
    def active(self) -> bool:
        return self.proc is not None and self._sock is not None and not self.failed

    def warn(self, message: str) -> None:
        if self.warn_to is not None:
            self.warn_to(f"maneuver: viewer: {message}")

    def start(self) -> bool:
        """Start the server and connect; False (after a one-line warning) if it cannot."""
        args = [sys.executable, "-u", "-m", "maneuver.viewer.server"]
        if self.web_port is not None:
            args += ["--web-port", str(self.web_port)]
        if self.zmq_port is not None:
            args += ["--zmq-port", str(self.zmq_port)]
        env = dict(os.environ)
        root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
        try:
            # own session: a Ctrl-C in the terminal reaches the parent, which stops the child
            self.proc = subprocess.Popen(args, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                         stderr=subprocess.DEVNULL, env=env,
                                         start_new_session=True)
        except OSError as exc:
            return self._fail(f"cannot start the MeshCat server ({exc}); continuing without it")
        atexit.register(self.stop)
        urls, error = {}, None
        timer = threading.Timer(START_TIMEOUT, self._kill)
        timer.start()
        try:
            for raw in self.proc.stdout:
                line = raw.decode("utf-8", "replace").strip()
                key, _, value = line.partition("=")
                if key in ("zmq_url", "web_url"):
                    urls[key] = value
                elif key == "error":
                    error = value
                if error or len(urls) == 2:
                    break
        finally:
            timer.cancel()
        if len(urls) < 2:
            self._kill()
            return self._fail("cannot start the MeshCat server ("
                              + (error or "it exited before giving its address")
                              + "); continuing without it")
        self.zmq_url, self.web_url = urls["zmq_url"], urls["web_url"]
        import zmq

        self._ctx = zmq.Context.instance()
        self._sock = self._ctx.socket(zmq.REQ)
        self._sock.setsockopt(zmq.LINGER, 0)
        self._sock.setsockopt(zmq.RCVTIMEO, REPLY_TIMEOUT_MS)
        self._sock.setsockopt(zmq.SNDTIMEO, REPLY_TIMEOUT_MS)
        self._sock.connect(self.zmq_url)
        return True

    def _fail(self, message: str) -> bool:
        self.failed = True
        self.warn(message)
        return False

    def _kill(self) -> None:
        p = self.proc
        if p is not None and p.poll() is None:
            p.kill()
            p.wait()

    def stop(self) -> None:
        """Close the connection and kill the server (idempotent)."""
        with self._lock:
            if self._sock is not None:
                self._sock.close(linger=0)
                self._sock = None
            if self.proc is not None:
                self._kill()
                for f in (self.proc.stdin, self.proc.stdout):
                    try:
                        f.close()
                    except OSError:
                        pass
        atexit.unregister(self.stop)

    def __enter__(self) -> MeshcatServer:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- commands ---------------------------------------------------------------------------

    def send(self, cmd: dict) -> bool:
        """Send one lowered MeshCat command (a dict with ``type`` and ``path``); False, after
        a one-line warning the first time, if the server is gone."""
        if not self.active:
            return False
        import umsgpack
        import zmq

        try:
            self._sock.send_multipart([cmd["type"].encode(), cmd.get("path", "").encode(),
                                       umsgpack.packb(cmd)])
            self._sock.recv()
            return True
        except zmq.ZMQError as exc:
            self.failed = True
            self.warn(f"the MeshCat server stopped answering ({exc}); continuing without it")
            return False

    def scene_html(self) -> str | None:
        """MeshCat's own static page of what the server holds (``get_scene``)."""
        if not self.active:
            return None
        self._sock.send(b"get_scene")
        return self._sock.recv().decode("utf-8")


# ---------------------------------------------------------------------------------------------
# The child process.

def _watch_parent() -> None:
    """Exit as soon as stdin (a pipe from the parent) reaches end-of-file."""
    try:
        while sys.stdin.buffer.read(1 << 16):
            pass
    finally:
        os._exit(0)


def _serve(argv: list[str]) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m maneuver.viewer.server")
    p.add_argument("--web-port", type=int)
    p.add_argument("--zmq-port", type=int)
    a = p.parse_args(argv)
    threading.Thread(target=_watch_parent, daemon=True).start()
    try:
        from meshcat.servers.zmqserver import ZMQWebSocketBridge

        class LoopbackBridge(ZMQWebSocketBridge):
            def make_app(self):
                app = super().make_app()
                listen = app.listen
                app.listen = lambda port, **kw: listen(port, address=HOST, **kw)
                return app

        zmq_url = None if a.zmq_port is None else f"tcp://{HOST}:{a.zmq_port}"
        bridge = LoopbackBridge(zmq_url=zmq_url, host=HOST, port=a.web_port)
    except Exception as exc:  # report any failure as one line to the parent
        what = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if isinstance(exc, OSError) and a.web_port is not None:
            what = f"port {a.web_port} on {HOST} is taken: {what}"
        print(f"error={what}", flush=True)
        return 1
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(_serve(sys.argv[1:]))
