"""``stewart-pin view``: the platform in meshcat, in the browser.

Modes
-----
* no ``--run``, no ``--live``: the platform at a pose (mid-stroke by default);
* ``--run FILE``: replay of a recorded run with meshcat's animation controls (Open
  Controls → Animations: play, pause, reset, time scrubber, time scale);
* ``--live``: the simulator runs in real time under a controller of the ladder
  (``--controller pid|pid+ff|pid+ff+load``, ``--controller-params FILE``) or ``--policy``
  and the viewer follows it, with the reference pose as a translucent ghost;
* ``--export OUT.html``: instead of serving, write one standalone HTML file (no server
  needed to open it) of the pose or the replay.

The server binds loopback only; its URL is printed.  Bad input (missing or damaged run
file, a run from another geometry, a port in use, an out-of-range option) gives one line
on stderr and exit status 2, no traceback.
"""

from __future__ import annotations

import json
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:
    import numpy as np

    from stewart_pin.params import Geometry
    from viz.server import MeshcatServer

__all__ = ["Args", "main", "run_view"]

EXIT_BAD_INPUT = 2


@dataclass
class Args:
    """Show the Stewart platform in meshcat: a pose, a recorded run, or a live simulation."""

    run: Path | None = None
    """Recorded run file to replay (written by the simulator's recording)."""
    export: Path | None = None
    """Write a standalone HTML file of the scene (with the replay when --run is given) and exit."""
    live: bool = False
    """Run the simulator in real time and show the platform following the reference."""
    case: int | None = None
    """Paper trajectory case for --live (1 or 2; default 1, or the policy's own case)."""
    policy: Path | None = None
    """Trained DDPG-PID policy for --live (default: the fixed gains of --controller); it runs
    on the controller it was trained on."""
    controller: Literal["pid", "pid+ff", "pid+ff+load", "pid+ff+load+preview"] = "pid"
    """Controller for --live with the paper's gains: PID, plus the flow feedforward, plus the load."""
    controller_params: Path | None = None
    """JSON file of the controller's model of the plant for --live (the --params schema)."""
    duration_s: float | None = None
    """Simulated time for --live, s (default: the whole trajectory)."""
    speed: float = 1.0
    """Playback speed of --run and --live, times real time (> 0)."""
    fps: float = 30.0
    """Frame rate of the replay animation, frames per second of playback (> 0)."""
    color_by: Literal["error", "pressure", "none"] = "error"
    """Colour the cylinders by tracking error |e| or by load pressure p_A - p_B."""
    color_scale: float | None = None
    """Top of the colour scale: m for error (default the run's largest), Pa for pressure (default p_s)."""
    pose: tuple[float, float, float, float, float, float] | None = None
    """Static pose to show: x y z (m, z absolute) phi gamma theta (rad); default mid-stroke."""
    geometry: Path | None = None
    """JSON file of a Geometry (stewart_pin.params.to_dict); default Table 1, or the run's own."""
    port: int | None = None
    """Web port of the viewer (default: first free port from 7000)."""
    host: str = "127.0.0.1"
    """Interface of the viewer's web page (loopback by default; another one is warned
    about, and exposes the page only: the ZMQ command port stays on --zmq-host)."""
    zmq_host: str = "127.0.0.1"
    """Interface of meshcat's ZMQ port, which takes scene commands from whoever reaches
    it (loopback by default; give another only on a network you trust)."""
    open_browser: bool = False
    """Open the viewer's URL in the default web browser."""
    serve_s: float | None = None
    """Keep serving this many seconds after drawing, then exit (default: until Ctrl-C)."""
    screenshot: Path | None = None
    """Also render the view to this PNG file in headless Chromium (needs chromium)."""


def _load_geometry(path: Path) -> Geometry:
    from stewart_pin.params import Geometry, ParameterError, from_dict
    from viz.server import ViewerError

    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ViewerError(f"geometry file {path} does not exist") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ViewerError(f"geometry file {path} is not readable JSON: {exc}") from None
    if isinstance(data, dict) and "geometry" in data and isinstance(data["geometry"], dict):
        data = data["geometry"]
    try:
        return from_dict(Geometry, data)
    except (ParameterError, TypeError, ValueError) as exc:
        raise ViewerError(f"geometry file {path}: {exc}") from None


def _exposure_warning(host: str, zmq_host: str) -> str | None:
    """The one-line warning for a viewer reachable beyond this machine, or None."""
    from viz.server import is_loopback

    if not is_loopback(zmq_host):
        return (
            f"warning: --zmq-host {zmq_host} is not loopback: anyone who reaches it can send "
            "scene commands to the viewer"
        )
    if not is_loopback(host):
        return (
            f"warning: --host {host} is not loopback: other machines can open the viewer page "
            "(the ZMQ command port stays on 127.0.0.1)"
        )
    return None


def _check_options(args: Args) -> None:
    from viz.server import ViewerError

    if args.live and args.run is not None:
        raise ViewerError("--live and --run are exclusive: replay a run, or simulate one")
    if args.live and args.export is not None:
        raise ViewerError(
            "--export writes a replay; record the run, then --run FILE --export OUT.html"
        )
    if not args.speed > 0:
        raise ViewerError(f"--speed must be > 0; got {args.speed}")
    if not args.fps > 0:
        raise ViewerError(f"--fps must be > 0; got {args.fps}")
    if args.color_scale is not None and not args.color_scale > 0:
        raise ViewerError(f"--color-scale must be > 0; got {args.color_scale}")
    if args.serve_s is not None and not args.serve_s >= 0:
        raise ViewerError(f"--serve-s must be >= 0; got {args.serve_s}")
    if args.duration_s is not None and not args.duration_s > 0:
        raise ViewerError(f"--duration-s must be > 0; got {args.duration_s}")
    if args.case is not None and args.case not in (1, 2):
        raise ViewerError(f"--case must be 1 or 2; got {args.case}")
    if args.policy is not None and not args.live:
        raise ViewerError("--policy is for --live")
    if (args.controller != "pid" or args.controller_params is not None) and not args.live:
        raise ViewerError(
            "--controller and --controller-params are for --live (a replay shows its run's)"
        )
    if args.policy is not None and (args.controller != "pid" or args.controller_params is not None):
        raise ViewerError(
            "--policy runs on the controller it was trained on; leave out --controller/--controller-params"
        )
    from stewart_pin.outputs import OutputError, check_output_path

    for what, path in (("--export", args.export), ("--screenshot", args.screenshot)):
        if path is not None:
            try:
                check_output_path(path, what, kind="file")
            except OutputError as exc:
                raise ViewerError(str(exc)) from None


def _static_pose(args: Args, geometry: Geometry) -> np.ndarray:
    import numpy as np

    from stewart_pin.kinematics import check_stroke, inverse_kinematics, mid_stroke_pose
    from viz.server import ViewerError

    if args.pose is None:
        return mid_stroke_pose(geometry)
    pose = np.asarray(args.pose, dtype=float)
    if not np.all(np.isfinite(pose)):
        raise ViewerError(f"--pose must be finite; got {args.pose}")
    try:
        report = check_stroke(inverse_kinematics(pose, geometry), geometry)
    except ValueError as exc:  # KinematicsError: a pose beyond its limits
        raise ViewerError(f"--pose {tuple(args.pose)}: {exc}") from None
    if not report.ok:
        raise ViewerError(f"--pose {tuple(args.pose)} is out of stroke: {report.describe()}")
    return pose


def _write_screenshot(url: str, path: Path) -> None:
    from stewart_pin.outputs import atomic_write_bytes
    from viz.headless import BrowserError, HeadlessChromium
    from viz.server import ViewerError

    try:
        with HeadlessChromium() as browser:
            browser.open(url)
            browser.wait_for("!!(window.viewer && viewer.scene_tree.find(['meshcat','stewart']))")
            time.sleep(0.5)  # let the websocket deliver the scene and a frame render
            png = browser.screenshot()
    except BrowserError as exc:
        raise ViewerError(f"could not render the screenshot: {exc}") from None
    try:
        atomic_write_bytes(path, png)
    except OSError as exc:
        raise ViewerError(f"cannot write --screenshot {path}: {exc}") from None
    print(f"wrote {path}")


def _hold(server: MeshcatServer, serve_s: float | None) -> None:
    from viz.server import ViewerError

    if serve_s is None:
        print("serving; press Ctrl-C to stop", flush=True)
    deadline = None if serve_s is None else time.monotonic() + serve_s
    while deadline is None or time.monotonic() < deadline:
        if not server.alive():
            raise ViewerError("the meshcat server stopped")
        time.sleep(0.1 if deadline is None else min(0.1, max(0.0, deadline - time.monotonic())))


def run_view(args: Args) -> int:
    """Do what ``args`` asks; raises :class:`viz.server.ViewerError` on bad input."""
    from stewart_pin.params import Geometry
    from viz.server import ViewerError

    _check_options(args)
    geometry = _load_geometry(args.geometry) if args.geometry is not None else None

    run = None
    if args.run is not None:
        from viz.replay import check_consistency, check_geometry
        from viz.runs import load_run

        run = load_run(args.run)
        if geometry is not None:
            check_geometry(run, geometry, source=f"run file {args.run}")
        check_consistency(run, source=f"run file {args.run}")
        geometry = run.geometry
    geometry = Geometry() if geometry is None else geometry

    controller = None
    if args.live:
        from stewart_pin.controllers import ControllerError, controller_from_file

        try:  # checked before the server starts or anything is simulated
            controller = controller_from_file(
                args.controller, args.controller_params, geometry=geometry
            )
        except ControllerError as exc:
            raise ViewerError(str(exc)) from None

    from stewart_pin.model import StewartModel
    from viz.scene import StewartScene

    stewart = StewartModel(geometry)

    def draw(visualizer: Any) -> StewartScene:
        scene = StewartScene(stewart, visualizer)
        scene.set_camera()
        if run is not None:
            from viz.replay import build_animation

            first_ref = None if run.reference_pose is None else run.reference_pose[0]
            scene.show(run.pose[0], first_ref)
            anim, times = build_animation(
                scene, run, args.fps, args.speed, args.color_by, args.color_scale
            )
            visualizer.set_animation(anim, play=True, repetitions=1)
            print(
                f"replay: {run.duration_s:.3g} s of run in {times.size} frames, "
                f"{run.duration_s / args.speed:.3g} s at {args.speed:g}x, colour by {args.color_by}"
            )
        else:
            scene.show(_static_pose(args, geometry))
        return scene

    if args.export is not None:
        from stewart_pin.outputs import atomic_write_bytes
        from viz.static import offline_visualizer

        visualizer = offline_visualizer()
        draw(visualizer)
        try:
            atomic_write_bytes(args.export, visualizer.static_html().encode("utf-8"))
        except OSError as exc:
            raise ViewerError(f"cannot write --export {args.export}: {exc}") from None
        print(f"wrote {args.export} ({args.export.stat().st_size / 1e6:.2f} MB)")
        if args.screenshot is not None:
            _write_screenshot(args.export.resolve().as_uri(), args.screenshot)
        return 0

    from viz.server import MeshcatServer

    warning = _exposure_warning(args.host, args.zmq_host)
    if warning is not None:
        print(warning, file=sys.stderr, flush=True)
    with MeshcatServer(port=args.port, host=args.host, zmq_host=args.zmq_host) as server:
        assert server.web_url is not None  # set by start()
        print(f"meshcat viewer: {server.web_url}", flush=True)
        visualizer = server.visualizer()
        scene = draw(visualizer) if not args.live else None
        if args.open_browser:
            import webbrowser

            webbrowser.open(server.web_url, new=2)
        if args.live:
            from viz.live import run_live

            scene = StewartScene(stewart, visualizer)
            scene.set_camera()
            run_live(
                scene,
                case=args.case,
                policy=args.policy,
                duration_s=args.duration_s,
                speed=args.speed,
                color_by=args.color_by,
                color_scale=args.color_scale,
                geometry=geometry,
                controller=controller,
            )
        if args.screenshot is not None:
            _write_screenshot(server.web_url, args.screenshot)
        try:
            _hold(server, args.serve_s)
        except KeyboardInterrupt:
            print("stopped")
    return 0


def main(argv: list[str]) -> int:
    """Entry point of ``stewart-pin view``."""
    import tyro

    from viz.server import ViewerError

    args = tyro.cli(Args, args=argv, prog="stewart-pin view")
    previous = _stop_on_sigterm()
    try:
        return run_view(args)
    except (ViewerError, ValueError) as exc:  # the project's errors are ValueErrors
        print(f"stewart-pin view: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("stewart-pin view: interrupted", file=sys.stderr)
        return 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _stop_on_sigterm() -> Any:
    """A plain ``kill`` (SIGTERM) stops the viewer as Ctrl-C does, so the server is closed
    in order; the replaced handler (None off the main thread)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None

    def stop(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    return signal.signal(signal.SIGTERM, stop)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
