"""Each registered id's ``reward_threshold`` is the return of a solved task (rl.threshold):
recomputed from the plant, and out of reach of the box centre, random gains and the PID."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from rl import BAR_RETURNS, PID_RETURNS, REGISTERED_IDS
from rl.threshold import BAR_REDUCTION, error_history_return, pid_episode_errors_m

RANDOM_SEEDS = (0, 1, 2)


@pytest.fixture(scope="module")
def pid_episodes():
    return {env_id: pid_episode_errors_m(env_id) for env_id in REGISTERED_IDS}


def _episode_return(env_id: str, act) -> float:
    env = gym.make(env_id)
    try:
        env.reset(seed=0)
        total, done = 0.0, False
        while not done:
            _, reward, terminated, truncated, _ = env.step(act())
            total += float(reward)
            done = terminated or truncated
        return total
    finally:
        env.close()


def test_the_bar_is_the_one_compare_reports():
    from rl.compare import BARS

    assert BAR_REDUCTION == BARS["every_cylinder_min_reduction"]


def test_every_registered_id_has_its_bar_return_as_threshold():
    assert set(BAR_RETURNS) == set(REGISTERED_IDS) == set(PID_RETURNS)
    for env_id in REGISTERED_IDS:
        assert gym.spec(env_id).reward_threshold == BAR_RETURNS[env_id]


@pytest.mark.slow
def test_the_error_history_return_is_the_envs_own_return(pid_episodes):
    """Two computations of the PID's return: the env's rewards, and the reward function
    over the errors the env reported (the one the thresholds shrink)."""
    for env_id, (errors, env_return) in pid_episodes.items():
        assert error_history_return(env_id, errors) == pytest.approx(env_return, abs=1e-6)
        assert env_return == pytest.approx(PID_RETURNS[env_id], abs=1e-3), env_id


@pytest.mark.slow
def test_the_thresholds_are_the_pid_episodes_at_the_bar(pid_episodes):
    for env_id, (errors, pid_return) in pid_episodes.items():
        bar = error_history_return(env_id, (1 - BAR_REDUCTION) * errors)
        assert BAR_RETURNS[env_id] == pytest.approx(bar, abs=1e-3), env_id
        # the reward falls with every error, so the bar lies above the PID
        assert bar > pid_return
        # and below perfect tracking (48 per step: module doc of rl.env.StewartPIDEnv)
        assert bar < 48.0 * len(errors)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", REGISTERED_IDS)
def test_box_centre_random_gains_and_the_pid_are_below_the_threshold(env_id, pid_episodes):
    threshold = gym.spec(env_id).reward_threshold
    zero = np.zeros(18, np.float32)
    returns = {"box centre": _episode_return(env_id, lambda: zero)}
    for seed in RANDOM_SEEDS:
        space = gym.spaces.Box(-1.0, 1.0, (18,), np.float32, seed=seed)
        returns[f"random seed {seed}"] = _episode_return(env_id, space.sample)
    returns["pid"] = pid_episodes[env_id][1]
    above = {name: r for name, r in returns.items() if not r < threshold}
    assert above == {}, f"{env_id}: threshold {threshold}, returns {returns}"
