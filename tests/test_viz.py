"""The viewer without a browser: placements vs kinematics, runs, colours, export, bad input."""

from __future__ import annotations

import json
import socket
import subprocess
import sys

import numpy as np
import pytest
import umsgpack

from stewart_pin import kinematics as kin
from stewart_pin.params import Geometry, to_dict
from viz.cli import main as view_main
from viz.replay import (
    RunFrames,
    build_animation,
    check_consistency,
    check_geometry,
    leg_colors,
    playback_times,
)
from viz.scene import StewartScene, pose_matrix
from viz.server import MeshcatServer, PortInUseError, ViewerError
from viz.static import OfflineWindow, offline_visualizer

# Poses inside the stroke: mid stroke, a translation, a tilt, all six at once.
POSES = [
    kin.mid_stroke_pose(),
    kin.mid_stroke_pose() + np.array([0.06, -0.04, 0.05, 0.0, 0.0, 0.0]),
    kin.mid_stroke_pose() + np.array([0.0, 0.0, -0.03, 0.06, -0.05, 0.0]),
    kin.mid_stroke_pose() + np.array([-0.03, 0.05, 0.04, -0.04, 0.05, 0.08]),
]


@pytest.fixture(scope="module")
def stewart():
    from stewart_pin.model import StewartModel

    return StewartModel()


@pytest.fixture()
def scene(stewart):
    return StewartScene(stewart, offline_visualizer())


def _synthetic_run(geometry: Geometry, n: int = 101, duration_s: float = 2.0) -> RunFrames:
    """A run built from kinematics alone: a sine on every pose coordinate."""
    t = np.linspace(0.0, duration_s, n)
    amplitude = np.array([0.04, -0.03, 0.03, 0.04, -0.04, 0.06])
    pose = kin.mid_stroke_pose(geometry) + np.outer(np.sin(np.pi * t), amplitude)
    reference = kin.mid_stroke_pose(geometry) + np.outer(np.sin(np.pi * t + 0.3), amplitude)
    delta_l = kin.inverse_kinematics(pose, geometry)
    error = kin.inverse_kinematics(reference, geometry) - delta_l
    load = 5e6 * np.outer(np.cos(np.pi * t), [1, -1, 0.5, -0.5, 0.2, -0.2])
    return RunFrames(t, pose, geometry, reference, delta_l, error, load, 14e6)


# -- placements ---------------------------------------------------------------------------
@pytest.mark.parametrize("pose", POSES)
def test_leg_tips_shown_at_platform_hinges(scene, pose):
    """Closure markers sit at the leg tips from Pinocchio's leg chains; they must be where
    the closed-form kinematics puts the platform hinges (to 1e-9 m)."""
    transforms = scene.transforms(pose)
    tips = np.array([transforms[scene.closure_node(i)][:3, 3] for i in range(6)])
    np.testing.assert_allclose(tips, kin.platform_hinges_world(pose), atol=1e-9, rtol=0)


@pytest.mark.parametrize("pose", POSES)
def test_platform_drawn_at_pose_and_closures_hold(scene, stewart, pose):
    """The platform's hinge spheres (through the free-flyer) coincide with the leg tips
    (through the legs), and the platform node has the pose's rotation and position."""
    transforms = scene.transforms(pose)
    objects = scene.visual_model.geometryObjects
    spheres = [
        transforms[scene.node(i)][:3, 3]
        for i in scene.platform_objects
        if type(objects[i].geometry).__name__ == "Sphere"
    ]
    hinges = kin.platform_hinges_world(pose)
    assert len(spheres) == 6
    for p in spheres:  # each platform sphere is at exactly one hinge
        assert np.min(np.linalg.norm(hinges - p, axis=1)) < 1e-9
    disc = scene.platform_objects[0]
    expected = pose_matrix(pose) @ objects[disc].placement.homogeneous
    np.testing.assert_allclose(transforms[scene.node(disc)], expected, atol=1e-12)


def test_ghost_follows_reference_pose(scene):
    ref = POSES[3]
    transforms = scene.transforms(POSES[0], reference_pose=ref)
    for i in scene.platform_objects:
        placement = scene.visual_model.geometryObjects[i].placement
        np.testing.assert_allclose(
            transforms[scene.ghost_node(i)][:3, 3],
            (pose_matrix(ref) @ placement.homogeneous)[:3, 3],
            atol=1e-12,
        )


def test_scene_finds_six_legs_with_barrel_and_rod(scene):
    assert len(scene.legs) == 6
    for leg in scene.legs:
        assert len(leg.barrel) == 1 and len(leg.rod) == 1


# -- runs, colours, animation -------------------------------------------------------------
def test_run_frames_reject_malformed_input():
    g = Geometry()
    run = _synthetic_run(g)
    with pytest.raises(ViewerError, match="increase strictly"):
        RunFrames(run.time_s[::-1], run.pose, g)
    bad = run.pose.copy()
    bad[7, 2] = np.nan
    with pytest.raises(ViewerError, match="not finite at sample 7"):
        RunFrames(run.time_s, bad, g)
    with pytest.raises(ViewerError, match="shape"):
        RunFrames(run.time_s, run.pose[:, :5], g)
    with pytest.raises(ViewerError, match="samples"):
        RunFrames(run.time_s, run.pose, g, error_m=run.error_m[:-1])


def test_interpolation_reproduces_samples_and_midpoints():
    run = _synthetic_run(Geometry())
    np.testing.assert_allclose(run.at(run.time_s[[0, 10, 100]]).pose, run.pose[[0, 10, 100]])
    mid = 0.5 * (run.time_s[3] + run.time_s[4])
    np.testing.assert_allclose(run.at([mid]).pose[0], 0.5 * (run.pose[3] + run.pose[4]))


def test_playback_times_follow_speed():
    run = _synthetic_run(Geometry(), duration_s=2.0)
    normal, fast = playback_times(run, 30, 1.0), playback_times(run, 30, 2.0)
    assert normal.size == 61 and fast.size == 31
    assert normal[-1] == pytest.approx(2.0) and fast[-1] == pytest.approx(2.0)
    np.testing.assert_allclose(np.diff(fast), 2.0 / 30)
    for bad in (0.0, -1.0):
        with pytest.raises(ViewerError, match="speed"):
            playback_times(run, 30, bad)


def test_error_colours_increase_with_error_and_pressure_sign_shows():
    run = _synthetic_run(Geometry())
    rgb = leg_colors(run, "error")
    # plasma runs from dark purple to bright yellow with rising lightness.
    err = np.abs(run.error_m).ravel()
    luminance = (rgb.reshape(-1, 3) @ [0.2126, 0.7152, 0.0722])[np.argsort(err)]
    assert np.all(np.diff(luminance) > -0.01)
    worst = np.unravel_index(np.argmax(np.abs(run.error_m)), run.error_m.shape)
    np.testing.assert_allclose(rgb[worst], [0.940, 0.975, 0.131], atol=0.01)  # plasma's top
    pressure = leg_colors(run, "pressure")
    pushing = pressure[run.load_pressure_pa > 2e6]
    pulling = pressure[run.load_pressure_pa < -2e6]
    assert np.all(pushing[:, 0] > pushing[:, 2]) and np.all(pulling[:, 2] > pulling[:, 0])
    assert leg_colors(run, "none") is None


def test_animation_frames_match_kinematics(stewart):
    """Every keyframe of a closure marker's track is the hinge position of the run's pose
    at that frame's time."""
    g = Geometry()
    run = _synthetic_run(g)
    scene = StewartScene(stewart, offline_visualizer())
    anim, times = build_animation(scene, run, fps=20, speed=2.0, color_by="error")
    lowered = {entry["path"]: entry["clip"] for entry in anim.lower()}
    clip = lowered["/meshcat/" + scene.closure_node(2)]
    track = next(t for t in clip["tracks"] if t["name"] == ".position")
    shown = np.array([k["value"] for k in track["keys"]])
    expected = kin.platform_hinges_world(run.at(times).pose, g)[:, 2]
    np.testing.assert_allclose(shown, expected, atol=1e-9)
    player_times = np.array([k["time"] for k in track["keys"]]) / clip["fps"]
    np.testing.assert_allclose(player_times, (times - times[0]) / 2.0, atol=1e-9)


def test_offline_window_sends_animations_last(stewart):
    vis = offline_visualizer()
    scene = StewartScene(stewart, vis)
    scene.show(POSES[0])
    anim, _ = build_animation(scene, _synthetic_run(Geometry(), n=11), fps=10)
    vis.set_animation(anim, play=False)
    kinds = [umsgpack.unpackb(c)["type"] for c in vis.window.commands()]
    assert kinds[-1] == "set_animation" and kinds.count("set_animation") == 1
    assert "set_object" in kinds


def test_offline_window_rejects_live_only_commands():
    from meshcat.commands import CaptureImage

    with pytest.raises(NotImplementedError, match="capture_image"):
        OfflineWindow().send(CaptureImage())


def test_other_geometry_is_detected():
    g = Geometry()
    other = Geometry(**{**to_dict(g), "platform_radius_m": g.platform_radius_m * 1.1})
    run = _synthetic_run(g)
    check_consistency(run)  # its own geometry: fine
    with pytest.raises(ViewerError, match="platform_radius_m"):
        check_geometry(run, other)
    relabelled = RunFrames(run.time_s, run.pose, other, delta_l_m=run.delta_l_m)
    with pytest.raises(ViewerError, match="another geometry"):
        check_consistency(relabelled)


# -- recorded runs ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def recording_file(tmp_path_factory):
    from stewart_pin.simulator import Simulator
    from stewart_pin.trajectories import paper_case

    sim = Simulator(paper_case(2, 1.0))
    sim.run()
    return sim.recording().save(tmp_path_factory.mktemp("run") / "case2.npz")


def test_recorded_run_loads_with_reference_and_pressures(recording_file):
    from stewart_pin.recording import Recording
    from stewart_pin.trajectories import paper_case
    from viz.runs import load_run

    rec = Recording.load(recording_file)
    run = load_run(recording_file)
    np.testing.assert_array_equal(run.pose, rec.pose)
    np.testing.assert_array_equal(run.error_m, rec.error_m)
    np.testing.assert_allclose(run.load_pressure_pa, rec.p_a_pa - rec.p_b_pa)
    np.testing.assert_allclose(run.reference_pose, paper_case(2, 1.0).pose(rec.t_s), atol=1e-12)
    assert run.supply_pressure_pa == rec.config["actuator"]["supply_pressure_pa"]
    check_consistency(run)  # the simulator's poses and ΔL agree under its geometry


# -- command line: bad input --------------------------------------------------------------
def _error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


def test_run_folder_is_read_through_its_recording(tmp_path, recording_file):
    from viz.runs import load_run

    folder = tmp_path / "out"
    folder.mkdir()
    with pytest.raises(ViewerError, match="without a recording.npz"):
        load_run(folder)
    (folder / "recording.npz").write_bytes(recording_file.read_bytes())
    np.testing.assert_array_equal(load_run(folder).pose, load_run(recording_file).pose)


def test_missing_run_file(capsys, tmp_path):
    assert (
        view_main(["--run", str(tmp_path / "nope.npz"), "--export", str(tmp_path / "x.html")]) == 2
    )
    assert "does not exist" in _error_line(capsys)


@pytest.mark.parametrize("damage", ["truncate", "junk", "other_npz"])
def test_damaged_run_file(capsys, tmp_path, recording_file, damage):
    path = tmp_path / "damaged.npz"
    if damage == "truncate":
        path.write_bytes(recording_file.read_bytes()[:2000])
    elif damage == "junk":
        path.write_text("not a recording")
    else:
        np.savez(path, t_s=np.arange(3.0))
    assert view_main(["--run", str(path), "--export", str(tmp_path / "x.html")]) == 2
    err = _error_line(capsys)
    assert "damaged or not a stewart-pin recording" in err and str(path) in err


def test_run_from_another_geometry(capsys, tmp_path, recording_file):
    g = Geometry()
    other = tmp_path / "geometry.json"
    other.write_text(json.dumps({**to_dict(g), "base_radius_m": g.base_radius_m + 0.05}))
    code = view_main(
        [
            "--run",
            str(recording_file),
            "--geometry",
            str(other),
            "--export",
            str(tmp_path / "x.html"),
        ]
    )
    assert code == 2
    err = _error_line(capsys)
    assert "another geometry" in err and "base_radius_m" in err


def test_run_whose_poses_do_not_fit_its_geometry(capsys, tmp_path, recording_file):
    """A file whose stored geometry was swapped: its poses no longer give its ΔL."""
    with np.load(recording_file) as data:
        arrays = {k: data[k] for k in data.files}
    config = json.loads(str(arrays["config_json"]))
    config["geometry"]["platform_radius_m"] *= 1.05
    arrays["config_json"] = np.array(json.dumps(config))
    path = tmp_path / "relabelled.npz"
    np.savez(path, **arrays)
    assert view_main(["--run", str(path), "--export", str(tmp_path / "x.html")]) == 2
    assert "another geometry" in _error_line(capsys)


def test_port_in_use_is_reported(capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen(1)
        port = holder.getsockname()[1]
        assert view_main(["--port", str(port), "--serve-s", "0"]) == 2
        assert f"port {port} on 127.0.0.1 is in use" in _error_line(capsys)
        with pytest.raises(PortInUseError):
            MeshcatServer(port=port).start()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--speed", "0"], "--speed must be > 0"),
        (["--fps", "-1"], "--fps must be > 0"),
        (["--case", "3"], "--case must be 1 or 2"),
        (["--pose", "0", "0", "2.5", "0", "0", "0"], "out of stroke"),
        (["--live", "--run", "x.npz"], "exclusive"),
    ],
)
def test_bad_options(capsys, tmp_path, argv, message):
    assert view_main([*argv, "--export", str(tmp_path / "x.html")]) == 2
    assert message in _error_line(capsys)


def test_console_script_reports_without_traceback(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "stewart_pin", "view", "--run", str(tmp_path / "missing.npz")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    assert "does not exist" in result.stderr and "Traceback" not in result.stderr


def test_export_writes_standalone_html(tmp_path, recording_file):
    out = tmp_path / "replay.html"
    assert view_main(["--run", str(recording_file), "--export", str(out), "--speed", "2"]) == 0
    text = out.read_text()
    assert "MeshCat.Viewer" in text and "STEWART_COMMANDS" in text
    assert "http://" not in text.split("STEWART_COMMANDS")[1]  # nothing fetched from a server


def test_export_to_an_unwritable_place_is_reported(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert view_main(["--export", str(blocker / "out.html")]) == 2
    assert _error_line(capsys) == (
        f"stewart-pin view: error: --export {blocker / 'out.html'} lies under {blocker}, "
        "which is a file\n"
    )


def test_live_command_runs_the_simulator(capsys):
    assert (
        view_main(
            ["--live", "--duration-s", "0.2", "--speed", "4", "--port", "0", "--serve-s", "0"]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "meshcat viewer: http://127.0.0.1:" in out
    assert "0.2 s simulated" in out


def test_live_with_missing_policy(capsys, tmp_path):
    code = view_main(
        ["--live", "--policy", str(tmp_path / "none.pt"), "--port", "0", "--serve-s", "0"]
    )
    assert code == 2
    assert "policy file" in _error_line(capsys)


def test_live_policy_with_a_duration_ending_before_its_agent_starts(capsys):
    """The shipped case-1 policy acts from 4 s: --duration-s 2 is reported, not a traceback."""
    from rl.compare import default_policy

    argv = ["--live", "--policy", str(default_policy(1)), "--duration-s", "2", "--port", "0"]
    assert view_main([*argv, "--serve-s", "0"]) == 2
    line = _error_line(capsys)
    assert "policy file" in line and "agent_start_s = 4.0 must lie in [0, duration 2.0) s" in line


@pytest.mark.slow
def test_live_with_a_policy_and_a_damaged_policy(capsys, tmp_path):
    """A policy file written by rl.checkpoint drives the live view through the env; a
    damaged one is reported."""
    import gymnasium as gym

    import rl
    from rl.checkpoint import save_policy
    from rl.ddpg import DDPG, DDPGConfig

    env = gym.make(rl.ENV_ID, case=1, duration_s=1.0)
    agent = DDPG(env.observation_space, env.action_space, DDPGConfig(device="cpu"))
    policy = tmp_path / "policy.pt"
    save_policy(policy, agent, rl.ENV_ID)
    argv = ["--live", "--case", "1", "--duration-s", "0.2", "--speed", "10", "--port", "0"]
    assert view_main([*argv, "--policy", str(policy), "--serve-s", "0"]) == 0
    assert "0.2 s simulated" in capsys.readouterr().out
    damaged = tmp_path / "damaged.pt"
    damaged.write_bytes(policy.read_bytes()[:100])
    assert view_main([*argv, "--policy", str(damaged), "--serve-s", "0"]) == 2
    assert "policy file" in _error_line(capsys)


def test_legend_shows_the_colour_map_end_to_end():
    """The legend bar runs from the scale's bottom colour (left) to its top colour (right)."""
    import io

    from PIL import Image

    from viz.legend import LEGEND_SIZE_PX, legend_png
    from viz.replay import error_scale

    scale = error_scale(4e-3)
    image = np.asarray(Image.open(io.BytesIO(legend_png(scale))).convert("RGB")) / 255.0
    assert image.shape == (LEGEND_SIZE_PX[1], LEGEND_SIZE_PX[0], 3)
    # Bar: axes at x 5..95 %, y 42..70 % from the bottom; sample its middle row.
    row = image[int(LEGEND_SIZE_PX[1] * (1 - 0.56))]
    for x in (0.07, 0.5, 0.93):  # fraction of the image width
        value = (x - 0.05) / 0.9 * 4e-3
        np.testing.assert_allclose(row[int(x * LEGEND_SIZE_PX[0])], scale.rgb(value), atol=0.03)


def test_live_runs_any_controller_and_checks_its_model_first(capsys, tmp_path):
    argv = ["--live", "--duration-s", "0.2", "--speed", "10", "--port", "0", "--serve-s", "0"]
    assert view_main([*argv, "--controller", "pid+ff+load"]) == 0
    assert "under pid+ff+load" in capsys.readouterr().out
    bad = tmp_path / "c.json"
    bad.write_text('{"actuator": {"rated_flow_m3s": -1}}')
    assert view_main([*argv, "--controller", "pid+ff", "--controller-params", str(bad)]) == 2
    assert "rated_flow_m3s = -1" in _error_line(capsys)
    assert view_main(["--controller", "pid+ff", "--export", str(tmp_path / "x.html")]) == 2
    assert "--controller and --controller-params are for --live" in _error_line(capsys)


class _ShownFrames:
    """A scene that keeps what the live loop asks it to show (no server)."""

    def __init__(self, stewart):
        self.stewart = stewart
        self.frames: list[tuple[np.ndarray, np.ndarray]] = []

    def set_legend(self, scale) -> None:
        pass

    def show(self, pose, reference_pose=None, leg_rgb=None) -> None:
        self.frames.append((np.array(pose, dtype=float), np.array(reference_pose, dtype=float)))


def test_live_view_behind_real_time_still_shows_every_step_and_the_last_state(stewart):
    """Far behind real time (asked for 1e6×) the loop never sleeps and never skips a
    frame: one frame per agent step after the initial one, the last at the final
    simulated pose and reference (what a browser draws once it has caught up)."""
    from viz.live import run_live

    scene = _ShownFrames(stewart)
    summary = run_live(scene, case=2, speed=1e6, max_steps=12, progress=False)
    assert summary.real_time_factor < 1e6
    assert summary.steps == 12 and len(scene.frames) == 13
    pose, reference = scene.frames[-1]
    np.testing.assert_array_equal(pose, summary.final_pose)
    np.testing.assert_array_equal(reference, summary.final_reference_pose)
    assert np.max(np.abs(scene.frames[-2][0] - pose)) > 0  # it moved in the last step
