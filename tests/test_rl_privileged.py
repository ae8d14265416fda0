"""The asymmetric actor-critic: the env's privileged observation and the actor that ignores it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from rl.checkpoint import load_agent, save_agent
from rl.ddpg import DDPG, DDPGConfig, learn, unfused_update
from rl.env import OBS_DIM, PRIVILEGED_DIM, StewartPIDEnv
from rl.train import Args, check_args, env_kwargs
from rl.vector_env import StewartPIDVectorEnv
from tests.test_rl_ddpg import SMALL, LinearTarget


def _env(**kw):
    return StewartPIDEnv(case=2, duration_s=5.4, agent_start_s=4.8, **kw)


def test_privileged_tail_is_the_references_next_steps_and_the_head_is_the_papers():
    """The tail (from the trajectory's inverse kinematics) against the simulator's own
    reference table one and two agent steps later; the first 24 entries bit for bit those
    of the paper's env under the same actions, across the motion start."""
    plain, priv = _env(), _env(privileged_observation=True)
    assert priv.observation_space.shape == (OBS_DIM + PRIVILEGED_DIM,)
    o_plain, _ = plain.reset(seed=0)
    o_priv, info = priv.reset(seed=0)
    scale = priv.obs_scales.error_scale_m
    rng = np.random.default_rng(0)
    refs, tails = [info["reference_delta_l_m"]], [o_priv[OBS_DIM:]]
    for _ in range(20):
        np.testing.assert_array_equal(o_priv[:OBS_DIM], o_plain)
        a = rng.uniform(-1, 1, 18).astype(np.float32)
        o_plain, *_ = plain.step(a)
        o_priv, _, term, trunc, info = priv.step(a)
        refs.append(info["reference_delta_l_m"])
        tails.append(o_priv[OBS_DIM:])
        assert not (term or trunc)
    refs = np.array(refs)
    for k in range(len(refs) - 2):
        np.testing.assert_allclose(tails[k][:6] * scale, refs[k + 1] - refs[k], atol=1e-12)
        np.testing.assert_allclose(tails[k][6:] * scale, refs[k + 2] - refs[k + 1], atol=1e-12)
    assert np.abs(np.array(tails)).max() > 0.1  # the sinusoid moves: not a zero tail


def test_memoised_preview_is_the_direct_one_in_every_episode():
    """The preview is memoised by time: a second episode's tails (memo hits) equal the
    first's and the trajectory's inverse kinematics computed directly, bit for bit; a new
    trajectory starts a new memo."""
    env = _env(privileged_observation=True)

    def episode(seed):
        obs, _ = env.reset(seed=seed)
        tails, times = [obs[OBS_DIM:]], [env.simulator.t_s]
        for _ in range(12):
            obs, *_ = env.step(np.zeros(18, np.float32))
            tails.append(obs[OBS_DIM:])
            times.append(env.simulator.t_s)
        return np.array(tails), times

    first, times = episode(0)
    again, _ = episode(1)
    np.testing.assert_array_equal(again, first)
    step, scale = env.simulator.config.agent_step_s, env.obs_scales.error_scale_m
    for tail, t in zip(first, times, strict=True):
        ahead = env.trajectory.delta_l(t + step * np.arange(3.0))
        direct = np.clip(np.diff(ahead, axis=0).ravel() / scale, -10, 10).astype(np.float32)
        np.testing.assert_array_equal(tail, direct)
    other = StewartPIDEnv(case=1, duration_s=5.4, agent_start_s=4.8)
    env.trajectory = other.trajectory  # the memo must not answer for another trajectory
    obs, _ = env.reset(seed=0)
    ahead = other.trajectory.delta_l(env.simulator.t_s + step * np.arange(3.0))
    expected = np.clip(np.diff(ahead, axis=0).ravel() / scale, -10, 10).astype(np.float32)
    np.testing.assert_array_equal(obs[OBS_DIM:], expected)


def test_privileged_env_passes_gymnasiums_checker():
    check_env(_env(privileged_observation=True), skip_render_check=True)


def test_bad_privileged_flag_and_the_vector_env_with_it():
    with pytest.raises(ValueError, match="privileged_observation"):
        _env(privileged_observation="yes")
    venv = StewartPIDVectorEnv(
        2, case=2, duration_s=5.4, agent_start_s=4.8, privileged_observation=True
    )
    assert venv.single_observation_space.shape == (OBS_DIM + PRIVILEGED_DIM,)
    assert check_args(Args(case=2, privileged_critic=True, num_envs=2)) is None
    assert env_kwargs(Args(case=2, privileged_critic=True))["privileged_observation"] is True
    assert "privileged_observation" not in env_kwargs(Args(case=2))


class PrivilegedTarget(LinearTarget):
    """LinearTarget with two extra observation entries the actor must not see (noise)."""

    def __init__(self):
        super().__init__()
        import gymnasium as gym

        self.observation_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)

    def _obs(self):
        return np.concatenate([self.s, self.np_random.uniform(-1, 1, 2)]).astype(np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._obs(), {}

    def step(self, action):
        _, r, te, tr, info = super().step(action)
        return self._obs(), r, te, tr, info


@pytest.mark.slow
def test_actor_inputs_hides_the_tail_from_the_policy_and_still_learns(tmp_path):
    env = PrivilegedTarget()
    cfg = dataclasses.replace(SMALL, actor_inputs=2)
    agent = DDPG(env.observation_space, env.action_space, cfg)
    assert agent.actor.net[0].in_features == 2 and agent.critic.net[0].in_features == 4 + 2
    learn(env, agent, total_episodes=150, seed=0)
    s = np.random.default_rng(1).uniform(-1, 1, (200, 4)).astype(np.float32)
    moved = s.copy()
    moved[:, 2:] = -s[:, 2:]
    np.testing.assert_array_equal(agent.policy(s), agent.policy(moved))  # the tail is unseen
    err = np.abs(agent.to_env_action(agent.policy(s)) - np.array([env.best_action(x) for x in s]))
    assert err.mean() < 0.15, f"mean |mu(s) - a*(s)| = {err.mean():.3f}"
    save_agent(tmp_path / "a.pt", agent, env_id="P")
    back, _ = load_agent(tmp_path / "a.pt", "P", env.observation_space, env.action_space)
    np.testing.assert_array_equal(back.policy(s), agent.policy(s))
    with pytest.raises(ValueError, match="actor_inputs"):
        DDPG(env.observation_space, env.action_space, dataclasses.replace(SMALL, actor_inputs=5))
    with pytest.raises(ValueError, match="actor_inputs"):
        unfused_update(agent)


def test_actor_inputs_equal_to_the_observation_is_the_plain_learner():
    env = LinearTarget()
    a = DDPG(env.observation_space, env.action_space, SMALL)
    b = DDPG(env.observation_space, env.action_space, dataclasses.replace(SMALL, actor_inputs=2))
    learn(env, a, 12, seed=4)
    learn(env, b, 12, seed=4)
    for p, q in zip(a.actor.parameters(), b.actor.parameters(), strict=True):
        assert torch.equal(p, q)
    assert DDPGConfig.from_dict(b.config.to_dict()) == b.config
