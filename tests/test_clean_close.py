"""``render_mode="human"`` and the viewer release every file and socket they open.

Python reports a file or socket dropped without ``close()`` as a ResourceWarning when the
object is collected; inside ``__del__`` an error cannot propagate, so ``-W
error::ResourceWarning`` prints it on stderr and exits 0. The checks therefore read the
warnings themselves: stderr of a fresh interpreter, or the warnings recorded in-process.
"""

from __future__ import annotations

import gc
import subprocess
import sys
import warnings

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env

import rl  # noqa: F401  (registers the ids)
from rl.env import ENV_ID, TASK_IDS

REGISTERED_IDS = (ENV_ID, *TASK_IDS.values())


def _run_strict(code: str) -> subprocess.CompletedProcess:
    """``code`` in a fresh interpreter under ``-W error::ResourceWarning``."""
    return subprocess.run(
        [sys.executable, "-W", "error::ResourceWarning", "-c", code],
        capture_output=True,
        text=True,
        timeout=600,
    )


def _assert_clean(proc: subprocess.CompletedProcess) -> None:
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "ResourceWarning" not in proc.stderr, proc.stderr[-3000:]


@pytest.mark.slow
def test_human_render_closes_its_server_files_and_sockets():
    proc = _run_strict(
        "import gc, gymnasium as gym, numpy as np, rl\n"
        f"e = gym.make({TASK_IDS[2]!r}, render_mode='human')\n"
        "e.reset(seed=0)\n"
        "e.step(np.zeros(18, np.float32))\n"
        "server = e.unwrapped._viewer.server\n"
        "e.close()\n"
        "assert not server.alive()\n"
        "e.close()  # a second close is allowed\n"
        "gc.collect()\n"
    )
    _assert_clean(proc)
    # the viewer names the id it serves
    assert f"{TASK_IDS[2]} viewer: http://127.0.0.1:" in proc.stdout


@pytest.mark.slow
def test_the_viewer_server_and_a_live_run_close_every_file_and_socket():
    proc = _run_strict(
        "import gc\n"
        "from stewart_pin.model import StewartModel\n"
        "from viz.live import run_live\n"
        "from viz.scene import StewartScene\n"
        "from viz.server import MeshcatServer\n"
        "with MeshcatServer(port=0) as server:\n"
        "    scene = StewartScene(StewartModel(), server.visualizer())\n"
        "    server.visualizer()  # a second socket, closed with the server too\n"
        "    run_live(scene, case=2, duration_s=1.0, speed=100.0, max_steps=5, progress=True)\n"
        "assert not server.alive()\n"
        "gc.collect()\n"
    )
    _assert_clean(proc)
    assert "live: " in proc.stdout


def test_a_server_that_is_not_started_has_no_visualizer():
    from viz.server import MeshcatServer, ViewerError

    with pytest.raises(ViewerError, match="not started"):
        MeshcatServer(port=0).visualizer()


@pytest.mark.slow
def test_check_env_reports_no_resource_warning_on_any_registered_id(capsys):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for env_id in REGISTERED_IDS:
            check_env(gym.make(env_id).unwrapped)  # both render modes, "human" included
        gc.collect()
    leaks = [str(w.message) for w in caught if issubclass(w.category, ResourceWarning)]
    assert leaks == []
    out = capsys.readouterr().out
    for env_id in REGISTERED_IDS:
        assert f"{env_id} viewer: http://127.0.0.1:" in out
