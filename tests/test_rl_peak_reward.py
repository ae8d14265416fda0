"""The reward's running-peak terms (RewardConfig.k_peak, k_worst_peak): their telescoping
sums against the episode's peak errors computed from the infos, the privileged running
peaks, refusals; the excess term (k_excess) against the recording, step by step."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from rl.env import OBS_DIM, PEAK_DIM, PRIVILEGED_DIM, REWARD_TERMS, RewardConfig, StewartPIDEnv
from rl.vector_env import StewartPIDVectorEnv
from stewart_pin.validation import ParameterError

WEIGHTS = (1.0, 2.0, 0.5, 1.0, 6.0, 1.5)


def _env(
    k_peak: float = 2e6, k_worst_peak: float = 0.0, peak_floor_m: float = 0.0, **kw
) -> StewartPIDEnv:
    reward = RewardConfig(
        k_peak=k_peak, k_worst_peak=k_worst_peak, peak_floor_m=peak_floor_m, error_weights=WEIGHTS
    )
    return StewartPIDEnv(case=2, duration_s=5.6, agent_start_s=4.8, reward=reward, **kw)


def _record_peaks(env: StewartPIDEnv) -> tuple[np.ndarray, np.ndarray]:
    """(|w e| at the reset, max over the episode's 1 ms record of |w e|) per cylinder,
    from the simulator's recording: independent of the env's running peaks."""
    rec = env.simulator.recording()
    after = rec.t_s > env.agent_start_s + 1e-9
    start = np.abs(rec.error_m[np.argmin(np.abs(rec.t_s - env.agent_start_s))]) * WEIGHTS
    return start, (np.abs(rec.error_m[after]) * WEIGHTS).max(axis=0)


def _random_episode(
    env: StewartPIDEnv, seed: int, term: str
) -> tuple[dict, np.ndarray, list[float]]:
    """Random actions from ``reset(seed=0)`` to the episode's end, a truncation; per step
    the reward is the sum of its terms, the paper's four and ``term``. Returns the reset's
    info, the weighted |e| at every agent sample (the reset's first) and ``term`` per step."""
    _, info = env.reset(seed=0)
    reset_info = info
    errors, values = [np.abs(info["error_m"]) * WEIGHTS], []
    rng = np.random.default_rng(seed)
    terminated = truncated = False
    while not (terminated or truncated):
        action = rng.uniform(-1, 1, 18).astype(np.float32)
        _, reward, terminated, truncated, info = env.step(action)
        parts = [v for k, v in info.items() if k.startswith("reward/")]
        assert len(parts) == len(REWARD_TERMS) + 1
        assert reward == pytest.approx(sum(parts), rel=1e-12, abs=1e-9)
        errors.append(np.abs(info["error_m"]) * WEIGHTS)
        values.append(info[f"reward/{term}"])
    assert truncated and not terminated
    return reset_info, np.array(errors), values


def test_peak_terms_sum_to_the_episodes_weighted_peak_errors():
    """Per step: the reward is the sum of its terms. Over the episode (the motion start
    included): the peak terms sum to -k_peak * sum_i (max_t |w_i e_i| - |w_i e_i(reset)|),
    with the maxima over the 1 ms grid taken from the recording; they exceed those of the
    agent samples (a spike between two samples counts)."""
    env = _env(record=True)
    info, errors, peak_terms = _random_episode(env, 1, "peak")
    assert info["reward/peak"] == 0.0 and set(info) >= {f"reward/{k}" for k in REWARD_TERMS}
    start, peak = _record_peaks(env)
    expected = -2e6 * float(np.sum(np.maximum(peak, start) - start))
    assert sum(peak_terms) == pytest.approx(expected, rel=1e-9)
    assert expected < -100  # the motion start raises the peaks: not a zero term
    assert all(p <= 0 for p in peak_terms)
    sampled = errors.max(axis=0)  # the agent samples miss some of the peak
    assert np.all(peak >= sampled - 1e-12) and np.any(peak > sampled * 1.001)


def test_worst_peak_terms_sum_to_the_worst_cylinders_peak():
    """The worst-cylinder term alone: its sum is -k * (max over the episode and the
    cylinders of |w_i e_i| - the reset's largest), from the recording."""
    env = _env(k_peak=0.0, k_worst_peak=3e6, record=True)
    info, _, terms = _random_episode(env, 3, "worst_peak")
    assert "reward/peak" not in info and info["reward/worst_peak"] == 0.0
    start, peak = _record_peaks(env)
    expected = -3e6 * float(max(peak.max(), start.max()) - start.max())
    assert sum(terms) == pytest.approx(expected, rel=1e-9)
    assert expected < -100 and all(t <= 0 for t in terms)


def test_a_peak_floor_pays_only_the_peak_beyond_it():
    """With a floor between the cylinders' smallest and largest episode peaks: the sum is
    -k_peak * sum_i max(0, peak_i - max(floor, |w_i e_i(reset)|)), peak_i from the
    recording; the cylinders whose peak stays below the floor pay nothing."""
    unfloored = _env(record=True)
    _random_episode(unfloored, 1, "peak")
    _, first_peak = _record_peaks(unfloored)
    floor = float(np.median(first_peak))
    env = _env(peak_floor_m=floor, record=True)
    _, _, terms = _random_episode(env, 1, "peak")
    start, peak = _record_peaks(env)
    np.testing.assert_array_equal(peak, first_peak)  # the floor changes the reward only
    paid = np.maximum(peak - np.maximum(floor, start), 0.0)
    assert np.sum(paid > 0) == 3 and np.all(start < floor)  # three pay, three do not
    assert sum(terms) == pytest.approx(-2e6 * float(np.sum(paid)), rel=1e-9)
    with pytest.raises(ParameterError, match="peak_floor_m"):
        RewardConfig(k_peak=1e6, peak_floor_m=-1e-3)


def test_excess_terms_are_the_steps_peaks_above_the_level():
    """RewardConfig.k_excess: each step's "excess" is -k * sum_i max(0, p_i - level), p_i
    the largest |w_i e_i| of the step from the 1 ms recording (and the step's end sample);
    a level between the cylinders' peaks makes some steps pay and others not."""
    level = 1.2e-3
    reward = RewardConfig(k_excess=3e5, excess_level_m=level, error_weights=WEIGHTS)
    env = StewartPIDEnv(case=2, duration_s=5.6, agent_start_s=4.8, reward=reward, record=True)
    info, errors, terms = _random_episode(env, 4, "excess")
    assert info["reward/excess"] == 0.0
    rec = env.simulator.recording()
    weighted = np.abs(rec.error_m) * WEIGHTS
    step_s = env.simulator.config.agent_step_s
    expected = []
    for k in range(len(terms)):
        t0, t1 = env.agent_start_s + k * step_s, env.agent_start_s + (k + 1) * step_s
        inside = (rec.t_s > t0 + 1e-9) & (rec.t_s <= t1 + 1e-9)
        peak = np.maximum(weighted[inside].max(axis=0), errors[k + 1])
        expected.append(-3e5 * float(np.sum(np.maximum(peak - level, 0.0))))
    np.testing.assert_allclose(terms, expected, rtol=1e-9, atol=1e-9)
    paying = np.array(terms) < 0
    assert paying.any() and not paying.all()
    with pytest.raises(ParameterError, match="excess_level_m"):
        RewardConfig(k_excess=1e5, excess_level_m=-1e-3)
    with pytest.raises(ValueError, match="k_excess"):
        StewartPIDVectorEnv(2, case=2, duration_s=5.6, agent_start_s=4.8, reward=reward)


def test_the_peak_term_leaves_the_papers_terms_alone():
    """The paper's four terms are those of the env without the term, action for action."""
    plain, peak = _env(k_peak=0.0), _env()
    _, info0 = plain.reset(seed=0)
    _, info1 = peak.reset(seed=0)
    assert "reward/peak" not in info0
    rng = np.random.default_rng(2)
    for _ in range(15):
        a = rng.uniform(-1, 1, 18).astype(np.float32)
        o0, r0, *_, info0 = plain.step(a)
        o1, r1, *_, info1 = peak.step(a)
        np.testing.assert_array_equal(o0, o1)
        for k in REWARD_TERMS:
            assert info0[f"reward/{k}"] == info1[f"reward/{k}"]
        assert r1 == pytest.approx(r0 + info1["reward/peak"], rel=1e-12, abs=1e-9)


@pytest.mark.parametrize("weights", [(2e6, 0.0), (0.0, 2e6)], ids=["sum", "worst"])
def test_privileged_running_peaks_and_reset(weights):
    env = _env(*weights, privileged_observation=True)
    assert env.observation_space.shape == (OBS_DIM + PRIVILEGED_DIM + PEAK_DIM,)
    scale = env.obs_scales.error_scale_m
    for episode in range(2):  # the second reset starts the peaks again
        obs, info = env.reset(seed=episode)
        running = np.abs(info["error_m"]) * WEIGHTS
        np.testing.assert_allclose(obs[-PEAK_DIM:] * scale, running, rtol=1e-6, atol=1e-9)
        for _ in range(20):
            obs, *_, info = env.step(np.ones(18, np.float32))
            step_peak = env.simulator.step_peak_abs_error_m
            assert np.all(step_peak >= np.abs(info["error_m"]))  # the step's end included
            running = np.maximum(running, step_peak * WEIGHTS)
            np.testing.assert_allclose(obs[-PEAK_DIM:] * scale, running, rtol=1e-6, atol=1e-9)
    check_env(env, skip_render_check=True)


def test_peak_term_refusals():
    with pytest.raises(ParameterError, match="k_peak"):
        RewardConfig(k_peak=-1.0)
    with pytest.raises(ParameterError, match="k_worst_peak"):
        RewardConfig(k_worst_peak=-1.0)
    for reward in (RewardConfig(k_peak=1e6), RewardConfig(k_worst_peak=1e6)):
        with pytest.raises(ValueError, match="k_peak, k_worst_peak or k_excess"):
            StewartPIDVectorEnv(2, case=2, duration_s=5.6, agent_start_s=4.8, reward=reward)
