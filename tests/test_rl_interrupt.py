"""Training stopped by Ctrl-C (SIGINT) or killed (SIGKILL) resumes from its last checkpoint."""

from __future__ import annotations

import csv
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rl.checkpoint import load_agent
from rl.env import ENV_ID, StewartPIDEnv
from tests.test_rl_cli import TINY


def _episodes(run: Path) -> list[int]:
    path = run / "progress.csv"
    if not path.exists():
        return []
    with path.open() as f:
        return [int(r["episode"]) for r in csv.DictReader(f)]


def _start(run: Path, episodes: int) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "stewart_pin", "train", *TINY, "--episodes", str(episodes)]
    return subprocess.Popen(
        [*cmd, "--run-dir", str(run)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for_episodes(proc: subprocess.Popen, run: Path, n: int, timeout_s: float = 240.0):
    deadline = time.monotonic() + timeout_s
    while len(_episodes(run)) < n:
        if proc.poll() is not None:
            raise AssertionError(f"train exited early ({proc.returncode}): {proc.stderr.read()}")
        if time.monotonic() > deadline:
            proc.kill()
            raise AssertionError(f"no {n} episodes within {timeout_s} s")
        time.sleep(0.05)


def _checkpoint_episodes(run: Path) -> int:
    env = StewartPIDEnv(case=2)
    agent, _ = load_agent(run / "checkpoint.pt", ENV_ID, env.observation_space, env.action_space)
    return agent.episodes


def _resume_to(run: Path, episodes: int) -> str:
    proc = _start(run, episodes)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    return out


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["ctrl-c", "killed"])
def test_interrupted_training_resumes_from_its_checkpoint(tmp_path, sig):
    run = tmp_path / "run"
    proc = _start(run, 10_000)
    # progress.csv gets episode k's row just before checkpoint k is written: a 4th row means
    # checkpoint 3 is on disk (waiting for 3 rows raced a kill between the two writes)
    _wait_for_episodes(proc, run, 4)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and "interrupted" in err
    else:
        assert proc.returncode == -signal.SIGKILL
    # the checkpoint on disk is whole (atomic writes), whatever the moment of the stop
    saved = _checkpoint_episodes(run)
    assert saved >= 3
    out = _resume_to(run, saved + 2)
    assert f"resuming {run / 'checkpoint.pt'} at episode {saved}" in out
    # the log keeps every episode once: rows written after the last checkpoint are dropped
    assert _episodes(run) == list(range(1, saved + 3))
    assert _checkpoint_episodes(run) == saved + 2
