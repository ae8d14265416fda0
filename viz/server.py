"""The meshcat server (websocket bridge + static files) in a subprocess, on loopback.

meshcat's own launcher scans upwards from port 7000 and cannot be told a port; this one
binds exactly the port asked for (or a free one), reports a port in use as
:class:`PortInUseError` instead of a traceback, and replays the scene to a browser that
connects late with the animation *after* the objects it animates (meshcat's bridge sends
the root's animation first, which binds colour tracks to placeholder nodes).

Run as ``python -m viz.server --host 127.0.0.1 --port 0``: prints ``zmq_url=...`` and
``web_url=...`` lines, or ``error=port-in-use`` and exits with code 3.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from typing import IO, Any

__all__ = [
    "ViewerError",
    "PortInUseError",
    "MeshcatServer",
    "port_is_free",
    "is_loopback",
    "DEFAULT_PORT",
]

DEFAULT_PORT = 7000  # meshcat's default web port
_PORT_IN_USE_EXIT = 3


class ViewerError(RuntimeError):
    """The viewer cannot do what was asked (bad file, bad option, server failure)."""


class PortInUseError(ViewerError):
    """The requested web port is taken by another program."""


def port_is_free(port: int, host: str = "127.0.0.1") -> bool:
    """Whether a TCP server could bind ``host:port`` now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def _free_port(host: str) -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


class MeshcatServer:
    """A meshcat server subprocess bound to ``host:port``.

    The server process dies with this one: it is started in its own session (a Ctrl-C in
    the terminal reaches this process, which closes the server in order), asks the kernel
    for SIGTERM when its parent dies (Linux ``prctl(PR_SET_PDEATHSIG)``), and on every
    platform also watches its parent's pid and exits within a second of its end.

    Parameters
    ----------
    port
        Web port; ``None`` takes the first free port from :data:`DEFAULT_PORT` upwards,
        ``0`` any free port.  A port that is taken raises :class:`PortInUseError`.
    host
        Interface of the web/websocket port (loopback by default: the viewer is not meant
        to be public).
    timeout_s
        Limit for the server to come up (s).
    zmq_host
        Interface of meshcat's ZMQ port, which takes scene commands from anyone who can
        reach it: loopback whatever ``host`` is, unless given.

    """

    def __init__(
        self,
        port: int | None = None,
        host: str = "127.0.0.1",
        timeout_s: float = 30.0,
        zmq_host: str = "127.0.0.1",
    ):
        if port is not None and not 0 <= int(port) <= 65535:
            raise ViewerError(f"port must be in [0, 65535]; got {port}")
        self.host, self.timeout_s, self.zmq_host = host, timeout_s, zmq_host
        self.requested_port = port
        self.zmq_url: str | None = None
        self.web_url: str | None = None
        self._proc: subprocess.Popen | None = None
        self._stderr: IO[bytes] | None = None  # the server's stderr, for error messages
        self._windows: list[Any] = []  # the visualizers' windows (their zmq sockets)

    def __enter__(self) -> MeshcatServer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def port(self) -> int:
        """The web port actually bound."""
        assert self.web_url is not None, "the server is not started"
        return int(self.web_url.rsplit(":", 1)[1].split("/")[0])

    def _choose_port(self) -> int:
        port = self.requested_port
        if port is None:
            for candidate in range(DEFAULT_PORT, DEFAULT_PORT + 100):
                if port_is_free(candidate, self.host):
                    return candidate
            raise PortInUseError(
                f"ports {DEFAULT_PORT}..{DEFAULT_PORT + 99} on {self.host} are all in use; "
                "pass --port"
            )
        if port != 0 and not port_is_free(port, self.host):
            raise PortInUseError(
                f"port {port} on {self.host} is in use by another program; "
                "choose another with --port (or leave --port out for a free one)"
            )
        return port

    def start(self) -> None:
        """Start the server and wait until it reports its URLs."""
        port = self._choose_port()
        self._stderr = tempfile.TemporaryFile()
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        try:
            self._proc = subprocess.Popen(
                [
                    *(sys.executable, "-m", "viz.server", "--host", self.host),
                    *("--port", str(port), "--zmq-host", self.zmq_host),
                    *("--parent-pid", str(os.getpid())),
                ],
                stdout=subprocess.PIPE,
                stderr=self._stderr,
                stdin=subprocess.DEVNULL,
                env=env,
                start_new_session=True,
            )
        except BaseException:
            self.close()
            raise
        lines: list[str] = []
        reader = threading.Thread(target=self._read_lines, args=(lines,), daemon=True)
        reader.start()
        reader.join(self.timeout_s)
        info = dict(line.split("=", 1) for line in lines if "=" in line)
        if info.get("error") == "port-in-use":
            self.close()
            raise PortInUseError(
                f"port {port} on {self.host} is in use by another program; "
                "choose another with --port (or leave --port out for a free one)"
            )
        if "web_url" not in info:
            tail = self._stderr_tail()
            self.close()
            raise ViewerError(f"the meshcat server did not start in {self.timeout_s} s:\n{tail}")
        self.zmq_url, self.web_url = info["zmq_url"], info["web_url"]

    def _read_lines(self, lines: list[str]) -> None:
        assert self._proc is not None and self._proc.stdout is not None
        for raw in self._proc.stdout:
            line = raw.decode("utf-8", "replace").strip()
            lines.append(line)
            if line.startswith("web_url=") or line.startswith("error="):
                return

    def _stderr_tail(self, n_chars: int = 2000) -> str:
        if self._stderr is None:
            return ""
        self._stderr.seek(0)
        return self._stderr.read().decode("utf-8", "replace")[-n_chars:]

    def visualizer(self) -> Any:
        """A ``meshcat.Visualizer`` connected to this server; :meth:`close` closes its socket."""
        import contextlib
        import io

        import meshcat

        if self.zmq_url is None:
            raise ViewerError("the meshcat server is not started")
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL; we do
            window = _closing_window_class()(self.zmq_url)
        self._windows.append(window)
        return meshcat.Visualizer(window=window)

    def close(self) -> None:
        """Close the visualizers' sockets, stop the server process and release its pipes."""
        for window in self._windows:
            window.close()
        self._windows.clear()
        if self._proc is not None:
            if self._proc.poll() is None:
                self._proc.terminate()
                try:
                    self._proc.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    self._proc.kill()
                    self._proc.wait()
            if self._proc.stdout is not None:
                self._proc.stdout.close()
            self._proc = None
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None

    def alive(self) -> bool:
        """Whether the server process is running."""
        return self._proc is not None and self._proc.poll() is None


@functools.cache
def _closing_window_class() -> type:
    """meshcat's ``ViewerWindow`` with its sockets closed (meshcat imported on first use)."""
    from meshcat.visualizer import ViewerWindow

    class ClosingWindow(ViewerWindow):
        """meshcat's window to a running server, owning one zmq socket at a time.

        meshcat's own connects twice (after asking for the web URL) and drops the first
        socket unclosed; this one closes a socket before replacing it, and on :meth:`close`.
        """

        def __init__(self, zmq_url: str) -> None:
            super().__init__(zmq_url=zmq_url, start_server=False, server_args=[])

        def connect_zmq(self) -> None:
            self.close()
            super().connect_zmq()

        def close(self) -> None:
            socket = getattr(self, "zmq_socket", None)
            if socket is not None:
                socket.close(linger=0)
                self.zmq_socket = None

    return ClosingWindow


PARENT_POLL_S = 0.5
"""How often the server checks that its parent is still alive (s)."""


def is_loopback(host: str) -> bool:
    """Whether ``host`` (a name or an address) is this machine's loopback interface."""
    import ipaddress

    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def _die_with_parent(parent_pid: int) -> None:
    """End this process (SIGTERM) when ``parent_pid`` ends, however it ends (SIGKILL too).

    Linux: the kernel sends SIGTERM at the parent's death (``PR_SET_PDEATHSIG``; the
    parent may have died before it was set, hence the pid check after it). Everywhere: a
    daemon thread polls the parent pid every :data:`PARENT_POLL_S`."""
    import signal

    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGTERM), 0, 0, 0)  # 1: PR_SET_PDEATHSIG
    if os.getppid() != parent_pid:
        os._exit(0)

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(PARENT_POLL_S)
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, daemon=True, name="parent-watch").start()


def _serve(host: str, port: int, zmq_host: str = "127.0.0.1") -> int:
    import zmq
    from meshcat.servers.tree import walk
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class OrderedBridge(ZMQWebSocketBridge):
        def make_app(self) -> Any:
            # meshcat calls app.listen(port) with no address, which binds every interface
            # (0.0.0.0 and [::]); bind the web and websocket server to the host asked for
            app = super().make_app()
            listen = app.listen
            app.listen = lambda port, **kwargs: listen(port, address=self.host, **kwargs)
            return app

        def send_scene(self, websocket: Any) -> None:
            # Objects, properties and transforms first, animations last (see module doc).
            nodes = list(walk(self.tree))
            for node in nodes:
                if node.object is not None:
                    websocket.write_message(node.object, binary=True)
                for p in node.properties:
                    websocket.write_message(p, binary=True)
                if node.transform is not None:
                    websocket.write_message(node.transform, binary=True)
            for node in nodes:
                if node.animation is not None:
                    websocket.write_message(node.animation, binary=True)

    chosen = port
    for _attempt in range(20):
        if port == 0:
            chosen = _free_port(host)
        try:
            bridge = OrderedBridge(zmq_url=f"tcp://{zmq_host}:*", host=host, port=chosen)
            break
        except OSError as exc:
            if exc.errno != errno.EADDRINUSE:
                raise
            if port != 0:
                print("error=port-in-use", flush=True)
                return _PORT_IN_USE_EXIT
            time.sleep(0.01)
    else:
        print("error=port-in-use", flush=True)
        return _PORT_IN_USE_EXIT
    # meshcat stores the URL it was given; with a wildcard port ask zmq which one it bound.
    bridge.zmq_url = bridge.zmq_socket.getsockopt(zmq.LAST_ENDPOINT).decode()
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass
    return 0


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(description="meshcat server bound to one port")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=0)
    parser.add_argument("--zmq-host", default="127.0.0.1", help="interface of the ZMQ port")
    parser.add_argument("--parent-pid", type=int, default=None, help="exit when it ends")
    args = parser.parse_args(argv)
    if args.parent_pid is not None:
        _die_with_parent(args.parent_pid)
    return _serve(args.host, args.port, args.zmq_host)


if __name__ == "__main__":
    sys.exit(main())
