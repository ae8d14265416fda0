"""The viewer's server process dies with its parent, and a non-loopback --host exposes the
web page only (the ZMQ command port stays on the loopback).

The parent is killed with SIGKILL (no handler runs, nothing is closed): the server must
still be gone within a bounded time. Liveness is read from /proc (a zombie counts as gone:
it no longer listens on anything).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.test_viz_server_bind import listening_addresses
from viz.cli import _exposure_warning
from viz.server import MeshcatServer, is_loopback

pytestmark = pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc")

GONE_WITHIN_S = 5.0
ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _gone(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return True
    return state in ("Z", "X")


def _wait_gone(pid: int, limit_s: float = GONE_WITHIN_S) -> float | None:
    """Seconds until ``pid`` was gone, or None if it outlived ``limit_s``."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < limit_s:
        if _gone(pid):
            return time.monotonic() - t0
        time.sleep(0.05)
    return None


def _children(pid: int) -> list[int]:
    kids: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        with_children = task / "children"
        if with_children.exists():
            kids += [int(k) for k in with_children.read_text().split()]
    return kids


def test_the_server_dies_within_seconds_of_a_sigkilled_parent():
    code = (
        "from viz.server import MeshcatServer; import time; s = MeshcatServer(port=0); "
        "s.start(); print(s._proc.pid, flush=True); time.sleep(120)"
    )
    parent = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, env=ENV, cwd=ROOT
    )
    try:
        assert parent.stdout is not None
        server = int(parent.stdout.readline())
        assert not _gone(server)
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=10)
        took = _wait_gone(server)
        assert took is not None, f"server {server} outlived its SIGKILLed parent"
    finally:
        parent.kill()
        parent.wait()


def test_sigterm_of_view_serve_stops_it_and_its_server(tmp_path):
    view = subprocess.Popen(
        [sys.executable, "-m", "stewart_pin", "view", "--port", "0", "--serve-s", "120"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
        cwd=tmp_path,
    )
    try:
        assert view.stdout is not None
        for line in view.stdout:
            if line.startswith("meshcat viewer:"):
                break
        servers = _children(view.pid)
        assert len(servers) == 1, servers
        view.send_signal(signal.SIGTERM)
        assert view.wait(timeout=15) == 130
        assert _wait_gone(servers[0]) is not None
        assert view.stderr is not None
        assert view.stderr.read().strip().splitlines() == ["stewart-pin view: interrupted"]
    finally:
        view.kill()
        view.wait()


def test_a_public_host_binds_the_web_port_only():
    with MeshcatServer(port=0, host="0.0.0.0") as server:
        assert server._proc is not None and server.zmq_url is not None
        found = {a.rsplit(":", 1)[1]: a for a in listening_addresses(server._proc.pid)}
        assert found[str(server.port)] == f"0.0.0.0:{server.port}"
        zmq_port = server.zmq_url.rsplit(":", 1)[1]
        assert found[zmq_port] == f"127.0.0.1:{zmq_port}"


@pytest.mark.parametrize(
    ("host", "zmq_host", "expected"),
    [
        ("127.0.0.1", "127.0.0.1", None),
        ("localhost", "::1", None),
        ("0.0.0.0", "127.0.0.1", "--host 0.0.0.0 is not loopback"),
        ("0.0.0.0", "0.0.0.0", "--zmq-host 0.0.0.0 is not loopback"),
    ],
)
def test_a_non_loopback_host_is_warned_about_in_one_line(host, zmq_host, expected):
    warning = _exposure_warning(host, zmq_host)
    if expected is None:
        assert warning is None
    else:
        assert warning is not None and expected in warning and "\n" not in warning


def test_loopback_names():
    assert is_loopback("127.0.0.1") and is_loopback("127.8.0.1") and is_loopback("[::1]")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.0.2.1") and not is_loopback("::")
