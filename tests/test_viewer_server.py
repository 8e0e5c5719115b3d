"""The MeshCat server wrapper (issue 6, check 1), with real processes and sockets.

Specification: the server listens on 127.0.0.1 only; it does not outlive its program, whether
the program exits normally, raises, is interrupted with Ctrl-C (SIGINT) or is killed
(SIGKILL); if it cannot start (its port is taken) the program gets one line of warning and
goes on; and what the live server holds is the scene of the offline page.

Waits below are deadlines for an event (a process exiting), not measurements: they only fail
a test when the event never happens.
"""

from __future__ import annotations

import os
import re
import select
import signal
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import psutil
import pytest
from helpers import synthetic_frames

from maneuver.viewer.live import LiveViewer
from maneuver.viewer.scene import scene_commands, static_html
from maneuver.viewer.server import MeshcatServer

DEADLINE = 20.0  # s, for a process to go away


def listening_addresses(pid: int) -> list[str]:
    """IP addresses of the listening TCP sockets of process pid."""
    return [c.laddr.ip for c in psutil.Process(pid).net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN]


def gone(pid: int) -> bool:
    try:
        return psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


def wait_gone(pid: int) -> bool:
    """Wait for process pid to end (its pidfd becomes readable when it does, zombie or
    reaped: an event, not a polling interval), at most DEADLINE seconds."""
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        return True
    try:
        poller = select.poll()
        poller.register(fd, select.POLLIN)
        return bool(poller.poll(DEADLINE * 1000)) or gone(pid)
    finally:
        os.close(fd)


def test_the_bound_address_check_sees_a_wildcard_socket():
    """Control for the next test: a socket on 0.0.0.0 is reported as such."""
    s = socket.socket()
    s.bind(("0.0.0.0", 0))
    s.listen()
    try:
        assert "0.0.0.0" in listening_addresses(os.getpid())
    finally:
        s.close()


def test_server_listens_on_loopback_only():
    with MeshcatServer() as srv:
        assert srv.active
        addrs = listening_addresses(srv.proc.pid)
        print(f"\n[viewer] server {srv.web_url} listening on {sorted(set(addrs))}")
        assert len(addrs) >= 2  # the web server and ZeroMQ
        assert set(addrs) == {"127.0.0.1"}
        assert srv.web_url.startswith("http://127.0.0.1:")
        assert srv.send({"type": "set_property", "path": "/Grid", "property": "visible",
                         "value": False})
        pid = srv.proc.pid
    assert wait_gone(pid)


def test_port_taken_gives_one_warning_line_and_no_ops(capsys):
    blocker = socket.socket()
    blocker.bind(("127.0.0.1", 0))
    blocker.listen()
    port = blocker.getsockname()[1]
    try:
        warn = lambda m: print(m, file=sys.stderr)  # noqa: E731 - what the CLI passes
        with LiveViewer(web_port=port, title="t", warn=warn) as lv:
            assert not lv.active
            lv.play(synthetic_frames(n_frames=3))  # no-op, no exception
            lv.show_frame(synthetic_frames(n_frames=3), 1)
            lv.hold()  # returns at once
    finally:
        blocker.close()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("maneuver: viewer: cannot start the MeshCat server")
    assert f"port {port}" in err[0] and "continuing without it" in err[0]


SCRIPT = textwrap.dedent("""
    import os, signal, sys
    # Ctrl-C raises KeyboardInterrupt even when this program inherits SIGINT ignored (a
    # non-interactive shell ignores it in background jobs, and CPython then installs no
    # handler): the test is about the viewer's clean-up, not the caller's shell.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    from maneuver.viewer.live import LiveViewer
    sys.path.insert(0, sys.argv[2])
    from helpers import synthetic_frames
    how = sys.argv[1]
    with LiveViewer(title="lifetime test") as lv:
        lv.play(synthetic_frames(n_frames=30))
        print("server_pid=%d" % lv.server.proc.pid, flush=True)
        sys.stdin.readline()  # the test has seen the server running
        if how == "raise":
            raise RuntimeError("boom")
        if how in ("sigint", "sigkill"):
            # Until the test's signal. Not signal.pause(): the signal may land in one of the
            # viewer's threads, and pause() waits for one delivered to this thread; a
            # timed wait returns, and the main thread then runs the Ctrl-C handler.
            import threading
            tick = threading.Event()
            while True:
                tick.wait(0.05)
    print("done", flush=True)
""")


@pytest.mark.parametrize("how", ["exit", "raise", "sigint", "sigkill"])
def test_server_never_outlives_its_program(how, tmp_path):
    script = tmp_path / "prog.py"
    script.write_text(SCRIPT)
    p = subprocess.Popen([sys.executable, str(script), how, str(Path(__file__).parent)],
                         stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    pid = None
    for line in p.stdout:
        m = re.match(r"server_pid=(\d+)", line)
        if m:
            pid = int(m.group(1))
            break
    assert pid is not None, p.stderr.read()
    assert not gone(pid)  # it was running
    p.stdin.write("go\n")
    p.stdin.close()
    if how == "sigint":
        p.send_signal(signal.SIGINT)
    elif how == "sigkill":
        p.kill()
    p.wait(timeout=DEADLINE)
    if how == "raise":
        assert p.returncode == 1 and "RuntimeError: boom" in p.stderr.read()
    assert wait_gone(pid), f"server {pid} outlived its program ({how})"


def test_live_scene_is_the_offline_page():
    """The server's own static page (MeshCat's get_scene) of what LiveViewer sent holds the
    same commands as the page written without a server."""
    fr = synthetic_frames(n_bodies=2, n_nodes=4, n_frames=20)
    ours = static_html(fr)
    with LiveViewer() as lv:
        lv.play(fr)
        theirs = lv.server.scene_html()
    blobs = re.compile(r'fetch\("data:application/octet-binary;base64,([^"]+)"\)')
    a, b = blobs.findall(ours), blobs.findall(theirs)
    assert len(a) == len(scene_commands(fr)) > 0
    # the server keeps one object, transform and animation per path and all properties:
    # every command we send to a distinct path appears in its page, the same but for the
    # fresh UUIDs MeshCat gives every geometry and material
    assert sorted(map(_normalised, a)) == sorted(map(_normalised, b))


UUID = re.compile(r"^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$")


def _normalised(blob: str) -> str:
    import base64

    import umsgpack

    def norm(x):
        if isinstance(x, dict):
            return {k: norm(v) for k, v in x.items()}
        if isinstance(x, list):
            return [norm(v) for v in x]
        if isinstance(x, str) and UUID.match(x):
            return "<uuid>"
        if isinstance(x, umsgpack.Ext):
            return ("ext", x.type, x.data)
        return x

    return repr(norm(umsgpack.unpackb(base64.b64decode(blob))))


def test_live_show_draws_a_structure():
    from maneuver.scenario import load_scenario
    from modal_db import assemble, build_structure

    st = build_structure(load_scenario("scenarios/two_link_arm.toml"))
    q = np.radians([0.0, 45.0])
    u = np.zeros(st.n_full_dofs)
    u[6 * 8 + 1] = 0.01  # the first link's tip moves 1 cm along y
    assemble(st, q)
    with LiveViewer(st) as lv:
        lv.show(q, np.zeros_like(u), 0.0)
        lv.show(q, u, 0.1)
        page = lv.server.scene_html()
        assert lv.scale is not None and lv.scale > 1  # 1 cm made visible
    assert page.count("fetch(") > 30
