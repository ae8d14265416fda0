"""The general DDPG learner on a small problem with a known solution, and its checkpoints."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from rl.checkpoint import CheckpointError, load, load_agent, save_agent, save_policy
from rl.ddpg import DDPG, DDPGConfig, learn, run_episode
from rl.noise import OrnsteinUhlenbeckNoise, OUNoiseConfig


class LinearTarget(gym.Env):
    """Contextual bandit: the best action is a known affine map of the observation.

    obs s ~ U[-1, 1]^2 each step; reward = -||a - a*(s)||^2 with
    a*(s) = (1.6 s0, 0.5 + 0.4 s1) inside the action box [-2, 2] x [0, 1].
    """

    def __init__(self, episode_steps: int = 10):
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.action_space = gym.spaces.Box(
            np.array([-2.0, 0.0], np.float32), np.array([2.0, 1.0], np.float32)
        )
        self.episode_steps = episode_steps

    @staticmethod
    def best_action(s: np.ndarray) -> np.ndarray:
        return np.array([1.6 * s[0], 0.5 + 0.4 * s[1]])

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.k = 0
        self.s = self.np_random.uniform(-1, 1, 2).astype(np.float32)
        return self.s, {}

    def step(self, action):
        reward = -float(np.sum((np.asarray(action) - self.best_action(self.s)) ** 2))
        self.k += 1
        self.s = self.np_random.uniform(-1, 1, 2).astype(np.float32)
        return self.s, reward, False, self.k >= self.episode_steps, {}


SMALL = DDPGConfig(
    hidden_sizes=(64, 64),
    batch_size=64,
    actor_lr=1e-3,
    critic_lr=1e-3,
    learning_starts=64,
    gamma=0.5,
    noise=OUNoiseConfig(initial_sigma=3.0, decay_rate=1e-3),
    seed=1,
    device="cpu",
)


def policy_error(agent: DDPG, env: LinearTarget) -> float:
    states = np.random.default_rng(123).uniform(-1, 1, (200, 2)).astype(np.float32)
    errors = [
        np.abs(agent.to_env_action(agent.policy(s)) - env.best_action(s)).mean() for s in states
    ]
    return float(np.mean(errors))


def test_ddpg_learns_known_affine_policy_within_1500_steps():
    torch.set_num_threads(1)
    env = LinearTarget()
    agent = DDPG(env.observation_space, env.action_space, SMALL)
    before = policy_error(agent, env)
    learn(env, agent, total_episodes=150, seed=0)
    after = policy_error(agent, env)
    assert agent.global_step == 1500
    # the untrained policy sits at the box centre: mean error ~ (0.8 + 0.1) / 2
    assert before > 0.35
    assert after < 0.15, f"mean |mu(s) - a*(s)| = {after:.3f} after 1500 steps"


def test_ou_noise_matches_matlab_recursion():
    cfg = OUNoiseConfig(
        initial_sigma=50.0, decay_rate=1e-4, mean_attraction=0.15, sample_time_s=0.02
    )
    noise = OrnsteinUhlenbeckNoise((3,), cfg, np.random.default_rng(7))
    draws = np.random.default_rng(7)
    x, sigma = np.zeros(3), 50.0
    for _ in range(5):
        x = x + 0.15 * (0 - x) * 0.02 + sigma * math.sqrt(0.02) * draws.standard_normal(3)
        sigma *= 1 - 1e-4
        np.testing.assert_allclose(noise.sample(), x, rtol=1e-12)
    assert noise.sigma == pytest.approx(50.0 * (1 - 1e-4) ** 5, rel=1e-12)
    # half-life of the 'variance' quoted in REFERENCE.md
    assert math.log(0.5) / math.log(1 - 1e-4) == pytest.approx(6931.1, abs=0.1)


def test_action_mapping_hits_box_corners():
    env = LinearTarget()
    agent = DDPG(env.observation_space, env.action_space, SMALL)
    np.testing.assert_array_equal(agent.to_env_action(np.array([-1.0, -1.0])), [-2.0, 0.0])
    np.testing.assert_array_equal(agent.to_env_action(np.array([1.0, 1.0])), [2.0, 1.0])
    np.testing.assert_array_equal(agent.to_env_action(np.array([0.0, 0.0])), [0.0, 0.5])


def _params(agent: DDPG) -> list[torch.Tensor]:
    return [p.detach().clone() for p in agent.actor.parameters()] + [
        p.detach().clone() for p in agent.critic_target.parameters()
    ]


def test_seeded_runs_are_identical():
    env = LinearTarget()
    runs = []
    for _ in range(2):
        agent = DDPG(env.observation_space, env.action_space, SMALL)
        returns = [r.episode_return for r in learn(env, agent, 12, seed=5)]
        runs.append((returns, _params(agent)))
    assert runs[0][0] == runs[1][0]
    for a, b in zip(runs[0][1], runs[1][1], strict=True):
        assert torch.equal(a, b)


def test_checkpoint_round_trip_and_exact_resume(tmp_path):
    env = LinearTarget()
    straight = DDPG(env.observation_space, env.action_space, SMALL)
    straight_returns = [r.episode_return for r in learn(env, straight, 16, seed=3)]

    first = DDPG(env.observation_space, env.action_space, SMALL)
    returns = [r.episode_return for r in learn(env, first, 9, seed=3)]
    save_agent(tmp_path / "ckpt.pt", first, env_id="LinearTarget")
    del first
    resumed, _ = load_agent(
        tmp_path / "ckpt.pt", "LinearTarget", env.observation_space, env.action_space
    )
    assert resumed.episodes == 9 and len(resumed.buffer) == 90
    returns += [r.episode_return for r in learn(env, resumed, 16, seed=3)]

    assert returns == straight_returns
    for a, b in zip(_params(straight), _params(resumed), strict=True):
        assert torch.equal(a, b)
    assert resumed.noise.sigma == straight.noise.sigma
    assert resumed.updates == straight.updates


def test_policy_file_acts_like_the_agent(tmp_path):
    env = LinearTarget()
    agent = DDPG(env.observation_space, env.action_space, SMALL)
    learn(env, agent, 10, seed=0)
    save_policy(tmp_path / "actor.pt", agent, env_id="LinearTarget")
    loaded, _ = load_agent(
        tmp_path / "actor.pt", "LinearTarget", env.observation_space, env.action_space
    )
    s = np.array([0.3, -0.7], np.float32)
    np.testing.assert_array_equal(loaded.policy(s), agent.policy(s))


def test_damaged_checkpoint_is_a_clear_error(tmp_path):
    env = LinearTarget()
    agent = DDPG(env.observation_space, env.action_space, SMALL)
    path = tmp_path / "ckpt.pt"
    save_agent(path, agent, env_id="LinearTarget")
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(CheckpointError, match="damaged"):
        load(path)
    flipped = bytearray(raw)
    flipped[-100] ^= 0xFF
    path.write_bytes(bytes(flipped))
    with pytest.raises(CheckpointError, match="SHA-256"):
        load(path)
    path.write_bytes(b"hello world")
    with pytest.raises(CheckpointError, match="not a stewart-pin"):
        load(path)


def test_checkpoint_from_other_env_is_a_clear_error(tmp_path):
    env = LinearTarget()
    agent = DDPG(env.observation_space, env.action_space, SMALL)
    save_agent(tmp_path / "ckpt.pt", agent, env_id="LinearTarget")
    with pytest.raises(CheckpointError, match="made for env 'LinearTarget', not 'Other-v0'"):
        load_agent(tmp_path / "ckpt.pt", "Other-v0", env.observation_space, env.action_space)
    wider = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    with pytest.raises(CheckpointError, match="observation_space"):
        load_agent(tmp_path / "ckpt.pt", "LinearTarget", wider, env.action_space)


def test_deterministic_rollout_does_not_store_or_explore():
    env = LinearTarget()
    agent = DDPG(env.observation_space, env.action_space, SMALL)
    a = run_episode(env, agent, seed=4, learn=False)
    b = run_episode(env, agent, seed=4, learn=False)
    assert a.episode_return == b.episode_return
    assert len(agent.buffer) == 0 and agent.noise.sigma == SMALL.noise.initial_sigma


def test_bad_config_names_the_field():
    with pytest.raises(ValueError, match="tau"):
        DDPGConfig(tau=0.0)
    with pytest.raises(ValueError, match="decay_rate"):
        OUNoiseConfig(decay_rate=1.5)


def test_initial_action_sets_the_untrained_policy():
    env = LinearTarget()
    start = (0.5, -0.9)
    agent = DDPG(
        env.observation_space, env.action_space, DDPGConfig(initial_action=start, device="cpu")
    )
    for s in np.random.default_rng(0).uniform(-1, 1, (20, 2)).astype(np.float32):
        np.testing.assert_allclose(agent.policy(s), start, atol=0.02)
    with pytest.raises(ValueError, match="initial_action"):
        DDPGConfig(initial_action=(1.0, 0.0))
