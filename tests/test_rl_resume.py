"""A run stopped by its wall-time budget continues when the same command is run again,
and TensorBoard holds every committed episode across the resumes, as progress.csv does.

The budget is made to run out after each episode deterministically: every episode is
slowed by a sleep longer than the budget (``rl.ddpg.run_episode`` wrapped), so each
invocation runs exactly one episode.
"""

from __future__ import annotations

import csv
import time
from pathlib import Path

import numpy as np
import pytest

from rl import train as train_cli
from tests.test_rl_cli import TINY

EPISODES = 3
BUDGET_S = 0.3
EPISODE_SLEEP_S = 1.1
"""> BUDGET_S: the budget is spent after one episode; > 1 s: the invocations' event files,
named by the second they were opened in, sort in the order they were written."""


def _args(run: Path, *extra: str) -> train_cli.Args:
    import tyro

    argv = [*TINY, "--episodes", str(EPISODES), "--run-dir", str(run), *extra]
    return tyro.cli(train_cli.Args, args=argv)


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def stopped_and_resumed(tmp_path_factory):
    """A run of EPISODES episodes made by invocations of one episode each (its wall-time
    budget spent after each), with the progress.csv episode count after each invocation
    and the invocations' stdout."""
    import rl.ddpg

    run = tmp_path_factory.mktemp("budget") / "run"
    real = rl.ddpg.run_episode

    def slow_episode(*args, **kwargs):
        result = real(*args, **kwargs)
        time.sleep(EPISODE_SLEEP_S)
        return result

    counts = []
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(rl.ddpg, "run_episode", slow_episode)
        for _ in range(EPISODES + 1):  # the last one finds the run complete
            assert train_cli.train(_args(run, "--max-wall-s", str(BUDGET_S))) == 0
            counts.append(len(_rows(run / "progress.csv")))
    return run, counts


@pytest.mark.slow
def test_each_invocation_of_a_stopped_run_adds_episodes(stopped_and_resumed):
    _, counts = stopped_and_resumed
    assert counts == [1, 2, 3, 3]


@pytest.mark.slow
def test_a_run_resumed_after_its_budget_is_the_uninterrupted_run(stopped_and_resumed, tmp_path):
    from tests.test_rl_interrupt import _same_run

    run, _ = stopped_and_resumed
    reference = tmp_path / "reference"
    assert train_cli.train(_args(reference)) == 0
    _same_run(reference, run)
    # the logs' wall time is the run's total: it grows over the invocations
    walls = [float(r["wall_s"]) for r in _rows(run / "progress.csv")]
    assert walls == sorted(walls) and walls[-1] >= (EPISODES - 1) * EPISODE_SLEEP_S


def _scalars(tb_dir: Path, tag: str) -> tuple[list[int], np.ndarray]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(tb_dir), size_guidance={"scalars": 0})  # 0: keep all
    acc.Reload()
    events = acc.Scalars(tag)
    return [e.step for e in events], np.array([e.value for e in events])


@pytest.mark.slow
def test_tensorboard_holds_every_episode_of_progress_csv_across_resumes(stopped_and_resumed):
    run, _ = stopped_and_resumed
    assert len(list((run / "tb").iterdir())) >= EPISODES  # one event file per invocation
    progress = _rows(run / "progress.csv")
    steps, returns = _scalars(run / "tb", "charts/episode_return")
    assert steps == [int(r["global_step"]) for r in progress] == [10, 20, 30]
    np.testing.assert_allclose(returns, [float(r["return"]) for r in progress], rtol=1e-6)
    _, errors = _scalars(run / "tb", "charts/max_abs_error_mm")
    np.testing.assert_allclose(errors, [float(r["max_abs_error_mm"]) for r in progress], rtol=1e-6)
    evals = _rows(run / "eval.csv")
    steps, eval_returns = _scalars(run / "tb", "eval/return")
    assert steps == [10 * int(r["episode"]) for r in evals] == [20, 30]
    np.testing.assert_allclose(eval_returns, [float(r["return"]) for r in evals], rtol=1e-6)


@pytest.mark.slow
def test_events_logged_after_the_checkpoint_are_dropped_on_resume(tmp_path):
    """A run killed after logging an episode and before committing it: the resumed run's
    events replace that episode's, the committed ones stay."""
    import rl.checkpoint

    run = tmp_path / "run"
    assert train_cli.train(_args(run, "--episodes", "1")) == 0
    committed = rl.checkpoint.load(run / "checkpoint.pt")
    # an orphan: episode 2 logged (step 20) and never committed
    from torch.utils.tensorboard import SummaryWriter

    with SummaryWriter(str(run / "tb")) as orphan:
        orphan.add_scalar("charts/episode_return", -1e9, 20)
    assert committed["agent"]["counters"]["global_step"] == 10
    time.sleep(1.1)  # event files sort by the second they were opened in
    assert train_cli.train(_args(run, "--episodes", "2")) == 0
    progress = _rows(run / "progress.csv")
    steps, returns = _scalars(run / "tb", "charts/episode_return")
    assert steps == [10, 20]
    np.testing.assert_allclose(returns, [float(r["return"]) for r in progress], rtol=1e-6)


def test_the_budget_is_documented_as_per_invocation(capsys):
    assert train_cli.main(["--help"]) == 0
    assert "Wall-time budget of each invocation, s" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        train_cli.main(["--help-all"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert "run again continues with a fresh budget" in help_text
