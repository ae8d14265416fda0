"""The viewer in a real browser: Debian's Chromium, headless, on loopback.

The page's own JavaScript (meshcat's ``viewer`` object) is read back to check what the
scene holds and where things are drawn, and the screenshot is checked for the platform's
pixels.  ``.ci/run`` installs ``chromium``; without it these tests fail (set
``STEWART_PIN_NO_BROWSER=1`` to skip them on a machine that cannot have one).
"""

from __future__ import annotations

import io
import os
import time

import numpy as np
import pytest
from PIL import Image

from stewart_pin import kinematics as kin
from viz.headless import HeadlessChromium, MeshcatPage, find_chromium
from viz.scene import StewartScene
from viz.server import MeshcatServer

if os.environ.get("STEWART_PIN_NO_BROWSER") == "1":
    pytest.skip("STEWART_PIN_NO_BROWSER=1: browser tests skipped", allow_module_level=True)

# float32 in three.js: positions of about 1 m carry ~1e-7 m of rounding.
BROWSER_ATOL_M = 1e-5

POSES = [
    kin.mid_stroke_pose() + np.array([0.05, -0.04, 0.04, 0.0, 0.0, 0.0]),
    kin.mid_stroke_pose() + np.array([0.0, 0.0, -0.03, 0.06, -0.05, 0.0]),
    kin.mid_stroke_pose() + np.array([-0.03, 0.05, 0.04, -0.04, 0.05, 0.08]),
]


@pytest.fixture(scope="module")
def browser():
    assert find_chromium() is not None, "no chromium on PATH (.ci/run installs Debian's chromium)"
    with HeadlessChromium(width=800, height=600) as b:
        yield b


@pytest.fixture(scope="module")
def stewart():
    from stewart_pin.model import StewartModel

    return StewartModel()


@pytest.fixture(scope="module")
def recording_file(tmp_path_factory):
    from stewart_pin.simulator import Simulator
    from stewart_pin.trajectories import paper_case

    sim = Simulator(paper_case(2, 1.5))
    sim.run()
    return sim.recording().save(tmp_path_factory.mktemp("run") / "case2.npz")


def _pixels(png: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def _platform_pixels(page: MeshcatPage, scene: StewartScene) -> int:
    """Pixels that change when the platform (and its ghost) are hidden: the platform as drawn."""
    with_platform = _pixels(page.browser.screenshot())
    hidden = [scene.platform_node(), "stewart/reference"]
    for path in hidden:
        page.set_visible(path, False)
    without = _pixels(page.browser.screenshot())
    for path in hidden:
        page.set_visible(path, True)
    return int(np.count_nonzero(np.abs(with_platform - without).sum(axis=2) > 30))


BROWSER_CATCH_UP_S = 180.0
"""Longest wait for the browser to draw what was sent, s: the waits end as soon as it has
(well under a second on a quiet machine); on a loaded one the page works through every
queued frame of a live run in order and may take tens of seconds (a 10 s limit once
failed at load 7-10 with the final frame sent but not yet drawn)."""


def _wait_positions(
    page: MeshcatPage, paths, expected, timeout_s=BROWSER_CATCH_UP_S, ordered=True
) -> float:
    """Largest gap between drawn and expected positions, once the browser caught up.

    ``ordered=False``: each drawn point is matched to its nearest expected point (for
    geometry whose order in the URDF is not the hinges' order), and every expected
    point must be matched.
    """
    expected = np.asarray(expected, dtype=float)
    deadline = time.monotonic() + timeout_s
    while True:
        got = page.positions(paths)
        if any(p is None for p in got):
            gap = np.inf
        elif ordered:
            gap = float(np.max(np.abs(np.array(got) - expected)))
        else:
            dist = np.linalg.norm(np.array(got)[:, None, :] - expected[None, :, :], axis=2)
            gap = float(dist.min(axis=1).max())
            if len(set(dist.argmin(axis=1).tolist())) != len(expected):
                gap = np.inf
        if gap < BROWSER_ATOL_M or time.monotonic() > deadline:
            return gap
        time.sleep(0.05)


def test_served_scene_holds_platform_and_is_drawn(browser, stewart):
    with MeshcatServer(port=0) as server:
        scene = StewartScene(stewart, server.visualizer())
        scene.set_camera()
        scene.show(POSES[0], reference_pose=POSES[1])
        assert server.web_url.startswith("http://127.0.0.1:")
        browser.open(server.web_url)
        page = MeshcatPage(browser)
        page.wait_ready("stewart/closures")
        visuals = page.children("stewart/visuals")
        platform = scene.platform_node().split("/")[-1]
        assert platform in visuals
        assert page.object_type(scene.platform_node()) == "Mesh:CylinderGeometry"
        for leg in range(6):
            for node in scene.leg_nodes(leg):
                assert node.split("/")[-1] in visuals
        assert sorted(page.children("stewart/closures")) == [f"leg{i}" for i in range(1, 7)]
        assert page.children("stewart/reference")
        # The screenshot is a rendered scene, not a blank page ...
        shot = _pixels(browser.screenshot())
        assert shot.shape == (600, 800, 3)
        assert len(np.unique(shot.reshape(-1, 3), axis=0)) > 200
        # ... and the platform is in it: hiding it changes a visible patch of pixels.
        assert _platform_pixels(page, scene) > 2000


def test_drawn_hinges_match_kinematics_for_several_poses(browser, stewart):
    """Base hinge spheres, leg tips (through the legs' joints) and platform hinge spheres
    (through the platform's free-flyer), as the browser draws them, vs the geometry's
    base hinges and the closed-form platform hinges."""
    with MeshcatServer(port=0) as server:
        scene = StewartScene(stewart, server.visualizer())
        scene.show(POSES[0])
        browser.open(server.web_url)
        page = MeshcatPage(browser)
        page.wait_ready("stewart/closures")
        objects = scene.visual_model.geometryObjects
        spheres = [
            i for i in scene.platform_objects if type(objects[i].geometry).__name__ == "Sphere"
        ]
        base = [
            i
            for i, g in enumerate(objects)
            if g.parentJoint == 0 and type(g.geometry).__name__ == "Sphere"
        ]
        assert len(base) == 6
        base_paths = [scene.node(i) for i in base]
        hinges = stewart.geometry.base_hinges_m
        assert _wait_positions(page, base_paths, hinges, ordered=False) < BROWSER_ATOL_M
        for pose in POSES:
            scene.show(pose)
            hinges = kin.platform_hinges_world(pose)
            tips = [scene.closure_node(i) for i in range(6)]
            assert _wait_positions(page, tips, hinges) < BROWSER_ATOL_M
            sphere_paths = [scene.node(i) for i in spheres]
            assert _wait_positions(page, sphere_paths, hinges, ordered=False) < BROWSER_ATOL_M


def _check_replay(page: MeshcatPage, scene: StewartScene, run, speed: float) -> None:
    from viz.replay import leg_colors

    anim = page.animation()
    assert anim["duration_s"] == pytest.approx(run.duration_s / speed, abs=1e-6)
    assert anim["actions"] >= 6 + 1  # closure markers and platform at least
    for player_s in (0.0, 0.37 * anim["duration_s"], anim["duration_s"]):
        page.seek(player_s)
        t = run.time_s[0] + player_s * speed
        sample = run.at([min(t, run.time_s[-1])])
        tips = page.positions([scene.closure_node(i) for i in range(6)])
        # Between keyframes the player interpolates linearly: allow the chord's sag.
        np.testing.assert_allclose(tips, kin.platform_hinges_world(sample.pose[0]), atol=2e-4)
        ghost = page.positions([scene.ghost_node(scene.platform_objects[0])])[0]
        placement = scene.visual_model.geometryObjects[scene.platform_objects[0]].placement
        from viz.scene import pose_matrix

        expected_ghost = (pose_matrix(sample.reference_pose[0]) @ placement.homogeneous)[:3, 3]
        np.testing.assert_allclose(ghost, expected_ghost, atol=2e-4)
    # Colour at the end: the colour of the run's last sample.
    page.seek(anim["duration_s"])
    colors = leg_colors(run.at([run.time_s[-1]]), "error", float(np.abs(run.error_m).max()))
    for leg in (0, 3):
        drawn = page.color(scene.leg_nodes(leg)[0])
        np.testing.assert_allclose(drawn, colors[0, leg], atol=0.02)


def test_exported_html_opens_without_server_and_holds_animation(
    browser, stewart, recording_file, tmp_path
):
    from viz.cli import main as view_main
    from viz.runs import load_run

    out = tmp_path / "replay.html"
    speed = 1.5
    assert (
        view_main(["--run", str(recording_file), "--export", str(out), "--speed", str(speed)]) == 0
    )
    browser.open(out.resolve().as_uri())
    page = MeshcatPage(browser)
    page.wait_ready("stewart/closures")
    assert browser.evaluate("window.stewartSceneReady === true")
    assert page.object_type("stewart/legend") == "Mesh:BoxGeometry"
    assert browser.evaluate(
        "viewer.scene_tree.find(['meshcat','stewart','legend','<object>']).object.material.map !== null"
    )
    run = load_run(recording_file)
    from viz.static import offline_visualizer

    scene = StewartScene(stewart, offline_visualizer())  # same node names as the export
    _check_replay(page, scene, run, speed)
    shot = _pixels(browser.screenshot())
    assert len(np.unique(shot.reshape(-1, 3), axis=0)) > 200


def test_replay_served_to_a_browser_that_connects_late(browser, stewart, recording_file):
    """The server replays the scene to a new browser with the animation after the
    objects, so colour tracks bind to the real meshes."""
    from viz.replay import build_animation
    from viz.runs import load_run

    run = load_run(recording_file)
    with MeshcatServer(port=0) as server:
        vis = server.visualizer()
        scene = StewartScene(stewart, vis)
        scene.show(run.pose[0], run.reference_pose[0])
        anim, _ = build_animation(scene, run, fps=30, speed=1.0, color_by="error")
        vis.set_animation(anim, play=False)
        browser.open(server.web_url)  # connects after everything was sent
        page = MeshcatPage(browser)
        page.wait_ready("stewart/closures")
        browser.wait_for("viewer.animator.actions.length > 0")
        _check_replay(page, scene, run, 1.0)


@pytest.mark.slow
def test_live_simulation_is_followed_by_the_browser(browser, stewart):
    """The simulator steps, the viewer follows: after the run the browser draws the leg
    tips at the simulated pose and the ghost at the reference pose."""
    from viz.live import run_live

    with MeshcatServer(port=0) as server:
        scene = StewartScene(stewart, server.visualizer())
        scene.show(kin.mid_stroke_pose())
        browser.open(server.web_url)
        page = MeshcatPage(browser)
        page.wait_ready("stewart/closures")
        summary = run_live(scene, case=2, speed=4.0, max_steps=40, progress=False)
        assert summary.steps == 40 and summary.failure is None
        assert summary.simulated_s == pytest.approx(0.8)
        hinges = kin.platform_hinges_world(summary.final_pose)
        tips = [scene.closure_node(i) for i in range(6)]
        assert _wait_positions(page, tips, hinges) < BROWSER_ATOL_M
        from viz.scene import pose_matrix

        disc = scene.platform_objects[0]
        placement = scene.visual_model.geometryObjects[disc].placement.homogeneous
        ghost = (pose_matrix(summary.final_reference_pose) @ placement)[:3, 3]
        assert _wait_positions(page, [scene.ghost_node(disc)], ghost[None, :]) < BROWSER_ATOL_M
