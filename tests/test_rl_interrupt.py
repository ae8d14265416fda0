"""Training stopped anywhere resumes exactly as an uninterrupted run goes on.

The stops are injected deterministically: the run dies at the k-th file write (before it
lands), for every k of an episode, i.e. between every pair of writes; a Ctrl-C is raised
at a chosen write. One end-to-end test kills a real process with SIGKILL and resumes it.
"""

from __future__ import annotations

import csv
import errno
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from rl import train as train_cli
from rl.checkpoint import load, load_agent, save
from rl.env import ENV_ID, StewartPIDEnv
from stewart_pin import outputs
from stewart_pin.outputs import dir_lock
from tests.test_rl_cli import TINY

EPISODES = 3
TIMING = {"episode_wall_s", "env_steps_per_s", "updates_per_s", "wall_s"}


class Killed(BaseException):
    """Stands for SIGKILL: nothing after it runs (it is no Exception and no Ctrl-C)."""


def _args(run: Path, episodes: int = EPISODES, *extra: str) -> train_cli.Args:
    import tyro

    argv = [*TINY, "--episodes", str(episodes), "--run-dir", str(run), *extra]
    return tyro.cli(train_cli.Args, args=argv)


class WriteLog:
    """Records the names of the atomic writes; raises ``error`` at write number ``at``."""

    def __init__(self, monkeypatch, at: int | None = None, error: type = Killed):
        self.names: list[str] = []
        self.at, self.error = at, error
        real = outputs._atomic_file

        def counting(path):
            if Path(path).name.startswith("pid-baseline-"):
                # the remembered PID baselines (rl.rollout): a cache outside the run, written
                # or not by whichever test computed a baseline first; not the run's files
                return real(path)
            self.names.append(Path(path).name)
            if len(self.names) == self.at:
                raise self.error()
            return real(path)

        monkeypatch.setattr(outputs, "_atomic_file", counting)


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(f)]


def _actor(path: Path) -> tuple[dict, dict]:
    payload = load(path)
    extra = payload["extra"]
    return payload["agent"]["actor"], {k: extra.get(k) for k in ("selected_at_episode",)}


def _same_run(a: Path, b: Path) -> None:
    """b continued exactly as a: logs (timings aside), policies and the learner."""
    for name in ("progress.csv", "eval.csv"):
        assert _rows(a / name) == _rows(b / name), name
    for name in ("policy.pt", "best_policy.pt"):
        (wa, ea), (wb, eb) = _actor(a / name), _actor(b / name)
        assert ea == eb, name
        assert all(torch.equal(wa[k], wb[k]) for k in wa), name
    env = StewartPIDEnv(case=2, duration_s=6.0)
    agents = [
        load_agent(d / "checkpoint.pt", ENV_ID, env.observation_space, env.action_space)[0]
        for d in (a, b)
    ]
    assert agents[0].episodes == agents[1].episodes == EPISODES
    for net in ("actor", "critic"):
        sa, sb = (getattr(x, net).state_dict() for x in agents)
        assert all(torch.equal(sa[k], sb[k]) for k in sa), net


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run of EPISODES episodes, and the names of its writes in order."""
    run = tmp_path_factory.mktemp("ref") / "run"
    with pytest.MonkeyPatch.context() as mp:
        log = WriteLog(mp)
        assert train_cli.train(_args(run)) == 0
    return run, log.names


def test_the_checkpoint_commits_each_episode_before_the_policies(reference):
    _, names = reference
    episode = ["progress.csv", "eval.csv", "checkpoint.pt", "policy.pt"]
    assert names[:2] == ["run.json", "config.json"]  # the run directory's kind, made once
    assert names[2:6] == episode
    assert names[6:11] == [*episode, "best_policy.pt"]  # episode 2: evaluated, a new best


EPISODE_TWO = range(7, 13)
"""Writes 7..11 are episode 2's (see the test above), 12 is episode 3's first."""


@pytest.mark.parametrize("at", EPISODE_TWO, ids=lambda k: f"write{k}")
def test_killed_between_any_two_writes_resumes_as_if_never_stopped(
    reference, tmp_path, monkeypatch, at
):
    ref, names = reference
    run = tmp_path / "run"
    with monkeypatch.context() as mp:
        WriteLog(mp, at=at)
        with pytest.raises(Killed):
            train_cli.train(_args(run))
    assert train_cli.train(_args(run)) == 0
    _same_run(ref, run)


def test_ctrl_c_inside_a_write_exits_130_and_resumes(reference, tmp_path, monkeypatch, capsys):
    ref, _ = reference
    run = tmp_path / "run"
    with monkeypatch.context() as mp:
        WriteLog(mp, at=9, error=KeyboardInterrupt)  # inside episode 2's checkpoint
        assert train_cli.train(_args(run)) == 130
    assert capsys.readouterr().err.splitlines()[-1] == (
        f"interrupted: {run / 'checkpoint.pt'} holds episode 1; run the same command to resume"
    )
    assert train_cli.train(_args(run)) == 0
    _same_run(ref, run)


@pytest.mark.parametrize("at", [1, 2], ids=["run.json", "config.json"])
def test_ctrl_c_before_the_first_episode_is_one_line(tmp_path, monkeypatch, capsys, at):
    run = tmp_path / "run"
    with monkeypatch.context() as mp:
        WriteLog(mp, at=at, error=KeyboardInterrupt)  # before any episode
        assert train_cli.train(_args(run)) == 130
    assert capsys.readouterr().err == (
        f"stewart-pin train: interrupted; {run} holds the last checkpoint, if any\n"
    )


def test_a_full_disk_is_one_line_and_resumable(reference, tmp_path, monkeypatch, capsys):
    ref, _ = reference
    run = tmp_path / "run"

    def full() -> OSError:
        return OSError(errno.ENOSPC, "No space left on device")

    with monkeypatch.context() as mp:
        WriteLog(mp, at=10, error=full)  # episode 2's policy.pt
        assert train_cli.train(_args(run)) == 1
    assert capsys.readouterr().err.splitlines()[-1] == (
        f"stewart-pin train: cannot write in {run}: [Errno 28] No space left on device; "
        "rerun to resume"
    )
    assert train_cli.train(_args(run)) == 0
    _same_run(ref, run)


def test_a_second_training_into_the_run_dir_is_refused(tmp_path, capsys):
    run = tmp_path / "run"
    with dir_lock(run, "--run-dir"):  # the lock simulate and the others take too
        assert train_cli.train(_args(run)) == 2
    assert capsys.readouterr().err == (
        f"stewart-pin train: --run-dir {run} is in use by another run (pid {os.getpid()}); "
        "wait for it to finish or choose another directory\n"
    )
    assert not run.exists()


def test_a_policy_file_or_other_network_sizes_are_refused_as_a_resume(reference, tmp_path, capsys):
    ref, _ = reference
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy2(ref / "policy.pt", run / "checkpoint.pt")
    assert train_cli.train(_args(run, EPISODES + 1)) == 2
    assert capsys.readouterr().err == (
        f"stewart-pin train: cannot resume: {run / 'checkpoint.pt'} is a policy file (the actor "
        "alone), not a checkpoint of the whole learner: resuming from it would restart the "
        "critic and the replay buffer (move it away to start afresh)\n"
    )
    shutil.copy2(ref / "checkpoint.pt", run / "checkpoint.pt")
    wider = ["--ddpg.hidden-sizes", "32", "32"]
    assert train_cli.train(_args(run, EPISODES + 1, *wider)) == 2
    err = capsys.readouterr().err
    assert err == (
        f"stewart-pin train: cannot resume {run / 'checkpoint.pt'}: its DDPG settings differ "
        "from those given now (hidden_sizes: [16, 16] -> [32, 32]); give the same settings "
        "or another --run-dir\n"
    )
    assert not (run / "config.json").exists()  # nothing recorded for a refused resume


def test_a_foreign_payload_with_a_valid_checksum_is_refused(reference, tmp_path, capsys):
    ref, _ = reference
    run = tmp_path / "run"
    run.mkdir()
    payload = load(ref / "checkpoint.pt")
    payload["config"]["hidden_sizes"] = [64, 64]  # the weights are 16 wide
    save(run / "checkpoint.pt", payload)
    assert train_cli.train(_args(run, EPISODES + 1, "--ddpg.hidden-sizes", "64", "64")) == 2
    err = capsys.readouterr().err
    assert err.startswith(
        f"stewart-pin train: cannot resume: checkpoint {run / 'checkpoint.pt'}: its weights do "
        "not fit the networks of its own config (hidden_sizes [64, 64]): "
    )
    assert err.count("\n") == 1


# ------------------------------------------------------------------ damaged logs
def _damaged(ref: Path, tmp_path: Path, name: str, text: str) -> Path:
    run = tmp_path / "run"
    shutil.copytree(ref, run)
    (run / name).write_text(text)
    return run


@pytest.mark.parametrize(
    ("name", "text", "message"),
    [
        (
            "progress.csv",
            "episode,global_st",  # cut inside its header: the rows of episodes 1..3 gone
            "holds no rows but the checkpoint is at episode 3: its rows would be lost",
        ),
        (
            "progress.csv",
            "episode,return\n1,0.5\n3,0.7\n",  # a row lost
            "holds episodes 1 to 3 (2 rows) but the checkpoint is at episode 3: its rows "
            "would be lost",
        ),
        (
            "progress.csv",
            "%PDF-1.4 garbage\nmore\n",
            "is no training log of this run (its header '%PDF-1.4 garbage' has no 'episode' "
            "column: cut short or replaced)",
        ),
        (
            "eval.csv",
            "wall_s,return\n1.0,2.0\n",
            "is no training log of this run (its header 'wall_s,return' has no 'episode' "
            "column: cut short or replaced)",
        ),
        (
            "eval.csv",
            "episode,return\nsix,2.0\n",
            "has a row whose episode 'six' is no whole number",
        ),
    ],
    ids=["header-cut", "row-lost", "garbage-progress", "foreign-eval", "episode-not-a-number"],
)
def test_a_damaged_log_is_refused_as_a_resume_in_one_line(
    reference, tmp_path, capsys, name, text, message
):
    ref, _ = reference
    run = _damaged(ref, tmp_path, name, text)
    before = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    assert train_cli.train(_args(run, EPISODES + 1)) == 2
    err = capsys.readouterr().err
    assert err == f"stewart-pin train: cannot resume: {run / name} {message}\n"
    assert {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()} == before


# ------------------------------------------------------------------ one real kill
def _episodes(run: Path) -> list[int]:
    path = run / "progress.csv"
    if not path.exists():
        return []
    with path.open() as f:
        return [int(r["episode"]) for r in csv.DictReader(f)]


@pytest.mark.slow
def test_a_killed_training_process_resumes_from_its_checkpoint(tmp_path):
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "stewart_pin", "train", *TINY, "--run-dir", str(run)]
    proc = subprocess.Popen([*cmd, "--episodes", "10000"], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    while len(_episodes(run)) < 2:
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() < deadline
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=120)
    assert proc.returncode == -signal.SIGKILL
    env = StewartPIDEnv(case=2)
    saved = load_agent(run / "checkpoint.pt", ENV_ID, env.observation_space, env.action_space)[
        0
    ].episodes
    assert saved >= 1  # whatever the moment of the kill, the checkpoint on disk is whole
    done = subprocess.run(
        [*cmd, "--episodes", str(saved + 1)], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    assert f"resuming {run / 'checkpoint.pt'} at episode {saved}" in done.stdout
    assert _episodes(run) == list(range(1, saved + 2))  # rows past the checkpoint dropped
