"""Each registered id's ``reward_threshold`` is the return of a solved task (rl.threshold):
recomputed from the plant, and out of reach of the box centre, random gains, the PID and
(where they miss the bar) the best fixed gains."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from rl import PID_RETURNS, REGISTERED_IDS, SOLVED_RETURNS
from rl.threshold import (
    BAR_REDUCTION,
    bar_scale,
    error_history_return,
    reference_episode,
    reference_gains,
)

RANDOM_SEEDS = (0, 1, 2)


@pytest.fixture(scope="module")
def references():
    """Per registered id, the reference controllers' recorded episodes, by name."""
    return {
        env_id: {n: reference_episode(env_id, n, g) for n, g in reference_gains(env_id).items()}
        for env_id in REGISTERED_IDS
    }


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


def test_every_registered_id_has_its_solved_return_as_threshold():
    assert set(SOLVED_RETURNS) == set(REGISTERED_IDS) == set(PID_RETURNS)
    for env_id in REGISTERED_IDS:
        assert gym.spec(env_id).reward_threshold == SOLVED_RETURNS[env_id]


def test_the_bar_scale_puts_the_worst_cylinder_at_the_bar():
    pid = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    assert bar_scale(pid, pid) == pytest.approx(0.8)
    # cylinder 2 at 0.9 of the PID, the others at half: 0.8 / 0.9 brings it to the bar
    peaks = 0.5 * pid
    peaks[1] = 0.9 * pid[1]
    assert bar_scale(peaks, pid) == pytest.approx(0.8 / 0.9)
    assert np.all(bar_scale(peaks, pid) * peaks <= 0.8 * pid + 1e-12)
    assert bar_scale(0.7 * pid, pid) == 1.0  # meets the bar: left as it is


@pytest.mark.slow
def test_the_error_history_return_is_the_envs_own_return(references):
    """Two computations of a reference's return: the env's rewards, and the reward
    function over the errors the env reported (the history the threshold shrinks)."""
    for env_id, episodes in references.items():
        for ep in episodes.values():
            assert error_history_return(env_id, ep.error_m) == pytest.approx(
                ep.episode_return, abs=1e-6
            )
            assert len(ep.error_m) == gym.spec(env_id).max_episode_steps


@pytest.mark.slow
def test_the_thresholds_are_the_references_brought_to_the_bar(references):
    for env_id, episodes in references.items():
        pid = episodes["pid"]
        assert pid.episode_return == pytest.approx(PID_RETURNS[env_id], abs=1e-3)
        terms = {}
        for name, ep in episodes.items():
            s = bar_scale(ep.peak_abs_error_m, pid.peak_abs_error_m)
            terms[name] = error_history_return(env_id, s * ep.error_m)
            # brought to the bar, a reference earns at least its own return
            assert terms[name] >= ep.episode_return - 1e-9
        # registered rounded down to 1e-4, so a reference at the bar reaches it
        assert max(terms.values()) - 1e-4 <= SOLVED_RETURNS[env_id] <= max(terms.values())
        # below perfect tracking (48 per step: module doc of rl.env.StewartPIDEnv)
        assert SOLVED_RETURNS[env_id] < 48.0 * len(pid.error_m)


@pytest.mark.slow
def test_the_references_that_miss_the_bar_are_below_the_threshold(references):
    for env_id, episodes in references.items():
        pid = episodes["pid"]
        for name, ep in episodes.items():
            reduction = 1.0 - ep.peak_abs_error_m / pid.peak_abs_error_m
            if reduction.min() < BAR_REDUCTION:
                assert ep.episode_return < SOLVED_RETURNS[env_id], (env_id, name)
    # case 1's best fixed gains miss the bar yet out-score the PID brought to it: the
    # reason the threshold is not the PID's alone
    case1 = references["StewartPID-Case1-v0"]
    pid_at_bar = error_history_return("StewartPID-Case1-v0", 0.8 * case1["pid"].error_m)
    assert case1["best_fixed"].episode_return > pid_at_bar


@pytest.mark.slow
@pytest.mark.parametrize("env_id", REGISTERED_IDS)
def test_box_centre_and_random_gains_are_below_the_threshold(env_id):
    threshold = gym.spec(env_id).reward_threshold
    zero = np.zeros(18, np.float32)
    returns = {"box centre": _episode_return(env_id, lambda: zero)}
    for seed in RANDOM_SEEDS:
        space = gym.spaces.Box(-1.0, 1.0, (18,), np.float32, seed=seed)
        returns[f"random seed {seed}"] = _episode_return(env_id, space.sample)
    returns["pid"] = PID_RETURNS[env_id]
    above = {name: r for name, r in returns.items() if not r < threshold}
    assert above == {}, f"{env_id}: threshold {threshold}, returns {returns}"
