"""Prioritised replay: the sum tree against a cumulative sum, the sampling law against its
definition, the learner's importance-weighted update recomputed by hand (exact resume and
learning the known policy: tests/test_rl_ddpg.py's tests of those, parametrised)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from rl.ddpg import DDPG, DDPGConfig, learn, unfused_update
from rl.replay import PrioritizedReplayBuffer, SumTree
from stewart_pin.validation import ParameterError
from tests.test_rl_ddpg import PER, PER_TD3, SMALL, LinearTarget


@settings(max_examples=60, deadline=None)
@given(
    values=st.lists(
        st.one_of(st.just(0.0), st.floats(1e-6, 1e3, allow_nan=False)), min_size=1, max_size=70
    ),
    queries=st.lists(st.floats(0.0, 1.0, exclude_max=True), min_size=1, max_size=40),
)
def test_sum_tree_finds_what_a_cumulative_sum_finds(values, queries):
    v = np.array(values)
    if v.sum() == 0:
        v[0] = 1.0
    tree = SumTree(len(v))
    # written in two halves and one leaf rewritten: the inner sums must follow
    tree.set(np.arange(len(v)), np.zeros(len(v)))
    tree.set(np.arange(len(v))[::-1], v[::-1])
    assert tree.total == pytest.approx(v.sum(), rel=1e-12)
    prefix = np.array(queries) * v.sum()
    expected = np.searchsorted(np.cumsum(v), prefix, side="right")
    found = tree.find(prefix)
    assert np.all(v[found] > 0)  # a zero-priority transition is never drawn
    # rounding may move a query sitting on a boundary to its neighbour, never further
    cumsum = np.cumsum(v)
    ok = (found == expected) | np.isclose(prefix, cumsum[np.minimum(found, expected)], rtol=1e-9)
    assert np.all(ok)


def test_sum_tree_rejects_bad_leaves():
    tree = SumTree(5)
    with pytest.raises(IndexError, match=r"\[0, 5\)"):
        tree.set(np.array([5]), np.array([1.0]))
    with pytest.raises(ValueError, match="finite and >= 0"):
        tree.set(np.array([0]), np.array([np.nan]))
    with pytest.raises(ValueError, match="all zero"):
        tree.find(np.array([0.0]))


def _filled(alpha: float, n: int = 50, capacity: int = 64) -> PrioritizedReplayBuffer:
    buf = PrioritizedReplayBuffer(capacity, 2, 1, alpha=alpha)
    rng = np.random.default_rng(0)
    for _ in range(n):
        buf.add(rng.random(2), rng.random(1), 0.0, rng.random(2), False)
    return buf


def test_sampling_follows_the_priorities_and_weights_undo_them():
    buf = _filled(alpha=0.6)
    idx = np.arange(len(buf))
    td = np.random.default_rng(1).exponential(1.0, len(buf))
    td[:5] = 0.0  # priority eps only
    buf.update_priorities(idx, td)
    p = (td + buf.eps) ** 0.6
    law = p / p.sum()

    rng = np.random.default_rng(2)
    counts = np.zeros(len(buf))
    for _ in range(400):
        batch, leaves, w = buf.sample_prioritized(64, rng, beta=0.5)
        np.add.at(counts, leaves, 1)
        expected_w = (len(buf) * law[leaves]) ** -0.5
        np.testing.assert_allclose(w.numpy()[:, 0], expected_w / expected_w.max(), rtol=1e-6)
        np.testing.assert_array_equal(batch.observations.numpy(), buf.observations[leaves])
    draws = counts.sum()
    # stratified draws: each leaf's count is within a few binomial sigmas of n P(i)
    sigma = np.sqrt(draws * law * (1 - law))
    assert np.all(np.abs(counts - draws * law) <= 4 * sigma + 1)


def test_alpha_zero_is_uniform_and_new_transitions_get_the_largest_priority():
    buf = _filled(alpha=0.0)
    buf.update_priorities(np.arange(10), np.arange(10.0))
    np.testing.assert_array_equal(buf.tree.leaves(len(buf)), np.ones(len(buf)))
    _, _, w = buf.sample_prioritized(32, np.random.default_rng(0), beta=1.0)
    np.testing.assert_array_equal(w.numpy(), np.ones((32, 1), np.float32))

    buf = _filled(alpha=1.0)
    buf.update_priorities(np.array([3]), np.array([7.0]))
    buf.add(np.zeros(2), np.zeros(1), 0.0, np.zeros(2), False)
    assert buf.tree.leaves(len(buf))[-1] == pytest.approx(7.0 + buf.eps)
    with pytest.raises(ValueError, match="diverged"):
        buf.update_priorities(np.array([0]), np.array([np.inf]))


def test_ring_overwrite_replaces_the_priority():
    buf = PrioritizedReplayBuffer(4, 1, 1, alpha=1.0)
    for k in range(4):
        buf.add(np.array([k]), np.zeros(1), 0.0, np.zeros(1), False)
    buf.update_priorities(np.arange(4), np.array([0.0, 0.0, 0.0, 9.0]))
    buf.max_priority = 2.0  # what a later, smaller regime would give a new transition
    buf.add(np.array([4.0]), np.zeros(1), 0.0, np.zeros(1), False)  # overwrites leaf 0
    np.testing.assert_allclose(buf.tree.leaves(), [2.0, buf.eps, buf.eps, 9.0 + buf.eps])
    assert buf.tree.total == pytest.approx(11.0 + 2 * buf.eps)


@pytest.mark.parametrize("config", [PER, PER_TD3], ids=["ddpg", "td3"])
def test_prioritized_update_against_its_definition(config):
    """One update recomputed from a copy: the stratified draw, the weights
    (n P(i))^-beta / max, the weighted MSE of each critic, and the sampled leaves'
    priorities set to (max_k |TD_k| + eps)^alpha."""
    env = LinearTarget()
    agent = DDPG(env.observation_space, env.action_space, config)
    learn(env, agent, total_episodes=10, seed=4)
    c = agent.config
    ref = copy.deepcopy(agent)
    beta = ref.priority_beta()
    assert beta == pytest.approx(
        c.priority_beta + (1 - c.priority_beta) * min(1, ref.updates / 500)
    )
    losses = agent.update()

    buf = ref.buffer
    total = buf.tree.total
    u = (np.arange(c.batch_size) + ref.sample_rng.random(c.batch_size)) * total / c.batch_size
    cumsum = np.cumsum(buf.tree.leaves(len(buf)))
    leaves = np.minimum(np.searchsorted(cumsum, u, side="right"), len(buf) - 1)
    law = buf.tree.leaves(len(buf))[leaves] / total
    w = (len(buf) * law) ** -beta
    w = torch.as_tensor((w / w.max()).astype(np.float32)).reshape(-1, 1)
    obs = torch.as_tensor(buf.observations[leaves])
    act = torch.as_tensor(buf.actions[leaves])
    nxt = torch.as_tensor(buf.next_observations[leaves])
    rew = torch.as_tensor(buf.rewards[leaves])
    with torch.no_grad():
        a2 = ref.actor_target(nxt)
        if c.twin_critics:
            eps = torch.randn(a2.shape, generator=ref.target_noise_rng)
            a2 = (a2 + (c.target_noise * eps).clamp(-0.5, 0.5)).clamp(-1, 1)
            y = rew + c.gamma * torch.minimum(*ref.critic_target.both(nxt, a2))
        else:
            y = rew + c.gamma * ref.critic_target(nxt, a2)
    ref.critic.train()
    qs = ref.critic.both(obs, act) if c.twin_critics else (ref.critic(obs, act),)
    loss = sum((w * (q - y) ** 2).mean() for q in qs)
    assert losses["loss/critic"] == pytest.approx(float(loss.detach()), rel=1e-5)
    td = torch.stack([(q - y).abs() for q in qs]).amax(0).detach().numpy()[:, 0]
    # a leaf drawn twice keeps its last draw's priority
    last = {leaf: k for k, leaf in enumerate(leaves)}
    got = agent.buffer.tree.leaves(len(buf))
    for leaf, k in last.items():
        assert got[leaf] == pytest.approx((td[k] + c.priority_eps) ** c.priority_alpha, rel=1e-5)


def test_a_uniform_buffer_does_not_load_as_prioritized():
    plain = DDPG(LinearTarget().observation_space, LinearTarget().action_space, SMALL)
    learn(LinearTarget(), plain, 2, seed=0)
    buf = PrioritizedReplayBuffer(SMALL.buffer_size, 2, 2, alpha=0.6)
    with pytest.raises(ValueError, match="without prioritized replay"):
        buf.load_state_dict(plain.buffer.state_dict())


def test_bad_priority_settings_name_the_field():
    with pytest.raises(ParameterError, match="priority_alpha"):
        DDPGConfig(priority_alpha=1.5)
    with pytest.raises(ParameterError, match="priority_beta_updates"):
        DDPGConfig(priority_beta_updates=0)
    with pytest.raises(ValueError, match="prioritized_replay"):
        env = LinearTarget()
        unfused_update(DDPG(env.observation_space, env.action_space, PER))
