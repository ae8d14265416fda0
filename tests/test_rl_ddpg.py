"""The general DDPG learner on a small problem with a known solution, and its checkpoints."""

from __future__ import annotations

import copy
import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from rl.checkpoint import CheckpointError, load, load_agent, save, save_agent, save_policy
from rl.ddpg import DDPG, DDPGConfig, learn, run_episode, unfused_update
from rl.noise import GaussianNoise, NoiseConfig, OrnsteinUhlenbeckNoise, OUNoiseConfig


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


SMALL = DDPGConfig.paper(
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
TD3 = dataclasses.replace(SMALL, twin_critics=True, target_noise=0.2, policy_delay=2)
"""SMALL with TD3's options: twin critics, target policy smoothing, delayed actor."""
PER = dataclasses.replace(SMALL, prioritized_replay=True, priority_beta_updates=500)
PER_TD3 = dataclasses.replace(TD3, prioritized_replay=True, priority_beta_updates=500)
"""SMALL and TD3 with prioritised replay (the exponent beta reaching 1 within the tests)."""


def policy_error(agent: DDPG, env: LinearTarget) -> float:
    states = np.random.default_rng(123).uniform(-1, 1, (200, 2)).astype(np.float32)
    errors = [
        np.abs(agent.to_env_action(agent.policy(s)) - env.best_action(s)).mean() for s in states
    ]
    return float(np.mean(errors))


@pytest.mark.slow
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


@pytest.mark.parametrize(
    "config", [SMALL, TD3, PER, PER_TD3], ids=["ddpg", "td3", "ddpg-per", "td3-per"]
)
def test_checkpoint_round_trip_and_exact_resume(tmp_path, config):
    env = LinearTarget()
    straight = DDPG(env.observation_space, env.action_space, config)
    straight_returns = [r.episode_return for r in learn(env, straight, 16, seed=3)]

    first = DDPG(env.observation_space, env.action_space, config)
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


def _tampered(tmp_path, kind, edit):
    """A checkpoint (``kind`` "agent" or "policy") whose payload ``edit`` changed in
    place, re-saved with a valid checksum: only the schema check can refuse it."""
    env = LinearTarget()
    agent = DDPG(env.observation_space, env.action_space, SMALL)
    learn(env, agent, 2, seed=0)
    path = tmp_path / f"{kind}.pt"
    (save_agent if kind == "agent" else save_policy)(path, agent, env_id="LinearTarget")
    payload = load(path)
    edit(payload)
    save(path, payload)
    return path, env


def _set(*keys_and_value):
    *keys, value = keys_and_value

    def edit(payload):
        d = payload
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value

    return edit


@pytest.mark.parametrize("kind", ["agent", "policy"])
@pytest.mark.parametrize("counter", ["global_step", "updates", "episodes"])
def test_checkpoint_with_negative_counters_is_refused(tmp_path, kind, counter):
    path, env = _tampered(tmp_path, kind, _set("agent", "counters", counter, -3))
    with pytest.raises(CheckpointError, match=rf"agent counter '{counter}' = -3 must be an integer >= 0"):
        load_agent(path, "LinearTarget", env.observation_space, env.action_space)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (_set("agent", "counters", "episodes", 2.5), r"'episodes' = 2.5 must be an integer"),
        (_set("agent", "counters", "updates", True), r"'updates' = True must be an integer"),
        (_set("agent", "counters", None), r"counters None must be a dict"),
        (_set("agent", "buffer", "size", -1), r"replay size = -1 must be an integer in \[0, "),
        (_set("agent", "buffer", "size", 10**9), r"replay size = 1000000000 must be an integer in"),
        (_set("agent", "buffer", "position", -2), r"replay position = -2 must be an integer in"),
        (_set("agent", "buffer", "capacity", 0), r"replay capacity = 0 must be an integer >= 1"),
        (_set("agent", "noise", "sigma", float("nan")), r"noise sigma = nan must be finite"),
        (_set("agent", "noise", "sigma", -1.0), r"noise sigma = -1.0 must be finite and >= 0"),
        (lambda p: p["agent"].pop("critic"), r"lacks the learner state \['critic'\]"),
        (lambda p: p["agent"].pop("actor"), r"lacks the learner state \['actor'\]"),
    ],
)
def test_checkpoint_with_inconsistent_learner_state_is_refused(tmp_path, edit, message):
    """Counters, the replay buffer's fill and position and the noise scale are checked
    before anything is loaded, each refusal one line naming the value and its limit."""
    path, env = _tampered(tmp_path, "agent", edit)
    with pytest.raises(CheckpointError, match=message) as info:
        load_agent(path, "LinearTarget", env.observation_space, env.action_space)
    assert "\n" not in str(info.value) and str(path) in str(info.value)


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


# ------------------------------------------------------------------ the faster update
def _filled_agent(config: DDPGConfig) -> DDPG:
    obs = gym.spaces.Box(-10.0, 10.0, (24,), np.float32)
    act = gym.spaces.Box(-1.0, 1.0, (18,), np.float32)
    agent = DDPG(obs, act, config)
    rng = np.random.default_rng(0)
    for _ in range(600):
        agent.buffer.add(
            rng.normal(size=24), rng.uniform(-1, 1, 18), rng.normal(), rng.normal(size=24), False
        )
    return agent


@pytest.mark.parametrize("optimizer", ["adam", "rmsprop"])
def test_fused_update_is_bit_identical_to_the_per_parameter_update(optimizer):
    # the shipped settings' structure (BN, per-parameter clipping, L2) at a small size;
    # clipping thresholds low enough that every update clips
    config = DDPGConfig.paper(
        hidden_sizes=(64, 64),
        batch_size=64,
        optimizer=optimizer,
        actor_lr=1e-3,
        critic_lr=1e-3,
        actor_grad_clip=0.05,
        critic_grad_clip=0.05,
        fused_optimizer=False,
        device="cpu",
    )
    fast, slow = _filled_agent(config), _filled_agent(config)
    for _ in range(30):
        assert fast.update() == unfused_update(slow)
    for name in ("actor", "critic", "actor_target", "critic_target"):
        a, b = getattr(fast, name).state_dict(), getattr(slow, name).state_dict()
        for key in a:
            assert torch.equal(a[key], b[key]), f"{name}.{key} differs"
    for opt_fast, opt_slow in ((fast.actor_optimizer, slow.actor_optimizer),):
        for p_fast, p_slow in zip(
            opt_fast.param_groups[0]["params"], opt_slow.param_groups[0]["params"], strict=True
        ):
            for k, v in opt_fast.state[p_fast].items():
                assert torch.equal(v, opt_slow.state[p_slow][k])


def _same_learners(a: DDPG, b: DDPG) -> None:
    for name in ("actor", "critic", "actor_target", "critic_target"):
        sa, sb = getattr(a, name).state_dict(), getattr(b, name).state_dict()
        for key in sa:
            assert torch.equal(sa[key], sb[key]), f"{name}.{key} differs"
    for name in ("actor_optimizer", "critic_optimizer"):
        oa, ob = getattr(a, name), getattr(b, name)
        for ga, gb in zip(oa.param_groups, ob.param_groups, strict=True):
            for pa, pb in zip(ga["params"], gb["params"], strict=True):
                for k, v in oa.state[pa].items():
                    assert torch.equal(v, ob.state[pb][k]), f"{name} {k} differs"


def test_direct_fused_adam_is_bit_identical_to_torchs_step(monkeypatch):
    import rl.ddpg as ddpg

    # the shipped structure (BN, per-parameter clipping, L2: two weight decays per net)
    config = DDPGConfig.paper(
        hidden_sizes=(64, 64),
        batch_size=64,
        optimizer="adam",
        actor_lr=1e-3,
        critic_lr=1e-3,
        actor_grad_clip=0.05,
        critic_grad_clip=0.05,
        fused_optimizer=True,
        device="cpu",
    )
    direct, reference = _filled_agent(config), _filled_agent(config)
    for k in range(20):
        losses = direct.update()
        if k:  # after the first step (which creates the state) the direct calls are taken
            assert ddpg._direct_fused_adam_args(direct.critic_optimizer) is not None
        with monkeypatch.context() as m:
            m.setattr(ddpg, "optimizer_step", lambda opt: opt.step())
            assert reference.update() == losses
    _same_learners(direct, reference)
    # a resumed learner (optimiser state replaced by load_state_dict) goes on identically
    resumed = _filled_agent(config)
    resumed.load_state_dict(copy.deepcopy(direct.state_dict()))  # as a file gives it
    for _ in range(3):
        assert resumed.update() == direct.update()
    _same_learners(direct, resumed)


@pytest.mark.slow
def test_fused_adam_differs_by_rounding_only_and_learns_as_well():
    config = dataclasses.replace(SMALL, optimizer="adam")
    a = _filled_agent(dataclasses.replace(config, fused_optimizer=True))
    b = _filled_agent(dataclasses.replace(config, fused_optimizer=False))
    a.update()
    b.update()
    for pa, pb in zip(a.actor.parameters(), b.actor.parameters(), strict=True):
        torch.testing.assert_close(pa, pb, rtol=1e-6, atol=1e-7)  # float32 rounding, one step
    # over a whole learning run the difference is amplified like any rounding, and harmless
    env = LinearTarget()
    errors = {}
    for fused in (True, False):
        agent = DDPG(
            env.observation_space,
            env.action_space,
            dataclasses.replace(config, fused_optimizer=fused),
        )
        learn(env, agent, total_episodes=150, seed=0)
        errors[fused] = policy_error(agent, env)
    assert max(errors.values()) < 0.15, errors


def test_making_an_agent_leaves_torchs_global_rng_alone():
    env = LinearTarget()
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    a = DDPG(env.observation_space, env.action_space, SMALL)
    learn(env, a, total_episodes=2, seed=0)
    torch.testing.assert_close(torch.rand(3), expected, rtol=0, atol=0)
    b = DDPG(env.observation_space, env.action_space, SMALL)  # still seeded by config.seed
    for pa, pb in zip(
        DDPG(env.observation_space, env.action_space, SMALL).actor.parameters(),
        b.actor.parameters(),
        strict=True,
    ):
        assert torch.equal(pa, pb)


def test_general_defaults_and_the_paper_by_name():
    general, paper = DDPGConfig(), DDPGConfig.paper()
    assert (general.optimizer, general.noise.kind, general.batch_norm) == (
        "adam",
        "gaussian",
        False,
    )
    assert general.random_steps > 0 and math.isinf(general.critic_grad_clip)
    assert (paper.optimizer, paper.actor_lr, paper.critic_lr) == ("rmsprop", 1e-4, 5e-5)
    assert (paper.hidden_sizes, paper.tau, paper.l2, paper.random_steps) == (
        (512, 512),
        0.05,
        1e-4,
        0,
    )
    assert (paper.noise.kind, paper.noise.initial_sigma, paper.noise.decay_rate) == (
        "ou",
        50.0,
        1e-4,
    )
    # a configuration written before the warm-up, the noise kind and the fused Adam existed
    old = paper.to_dict()
    for key in ("random_steps", "fused_optimizer"):
        del old[key]
    del old["noise"]["kind"]
    back = DDPGConfig.from_dict(old)
    assert (back.random_steps, back.fused_optimizer, back.noise.kind) == (0, False, "ou")


@pytest.mark.slow
def test_general_defaults_learn_the_known_policy():
    env = LinearTarget()
    agent = DDPG(
        env.observation_space,
        env.action_space,
        DDPGConfig(
            hidden_sizes=(64, 64), batch_size=64, learning_starts=200, random_steps=200, seed=1
        ),
    )
    learn(env, agent, total_steps=1500, seed=0)
    assert agent.global_step == 1500
    assert policy_error(agent, env) < 0.15


def test_gaussian_noise_and_uniform_warm_up():
    noise = GaussianNoise(
        (4,),
        NoiseConfig(kind="gaussian", initial_sigma=0.2, decay_rate=0.5),
        np.random.default_rng(3),
    )
    draws = np.random.default_rng(3)
    np.testing.assert_allclose(noise.sample(), 0.2 * draws.standard_normal(4), rtol=1e-15)
    np.testing.assert_allclose(noise.sample(), 0.1 * draws.standard_normal(4), rtol=1e-15)
    env = LinearTarget()
    agent = DDPG(
        env.observation_space, env.action_space, dataclasses.replace(SMALL, random_steps=30)
    )
    result = run_episode(env, agent, seed=0)  # 10 steps, all inside the warm-up
    assert agent.noise.sigma == SMALL.noise.initial_sigma  # the noise was never drawn
    assert result.length == 10
    actions = agent.buffer.actions[:10]
    assert actions.min() < -0.5 and actions.max() > 0.5  # uniform over [-1, 1], not mu(s)


def test_step_budget_ends_learning_mid_episode():
    env = LinearTarget(episode_steps=10)
    agent = DDPG(env.observation_space, env.action_space, SMALL)
    results = learn(env, agent, total_steps=25, seed=0)
    assert agent.global_step == 25 and [r.length for r in results] == [10, 10, 5]
    learn(env, agent, total_episodes=5, total_steps=100, seed=0)
    assert agent.episodes == 5 and agent.global_step == 45
    with pytest.raises(ValueError, match="budget"):
        learn(env, agent, seed=0)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_update_matches_cpu():
    config = dataclasses.replace(SMALL, optimizer="adam")
    cpu = _filled_agent(dataclasses.replace(config, device="cpu"))
    gpu = _filled_agent(dataclasses.replace(config, device="cuda"))
    assert next(gpu.actor.parameters()).is_cuda
    for _ in range(5):
        lc, lg = cpu.update(), gpu.update()
    assert lc["loss/critic"] == pytest.approx(lg["loss/critic"], rel=1e-3)
    for pc, pg in zip(cpu.actor.parameters(), gpu.actor.parameters(), strict=True):
        torch.testing.assert_close(pc, pg.cpu(), rtol=1e-3, atol=1e-4)
    env = LinearTarget()
    agent = DDPG(
        env.observation_space, env.action_space, dataclasses.replace(config, device="cuda")
    )
    learn(env, agent, total_episodes=150, seed=0)
    assert policy_error(agent, env) < 0.15


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_direct_fused_adam_and_checkpoints(tmp_path, monkeypatch):
    import rl.ddpg as ddpg

    config = dataclasses.replace(SMALL, optimizer="adam", fused_optimizer=True, device="cuda")
    direct, reference = _filled_agent(config), _filled_agent(config)
    for k in range(10):
        losses = direct.update()
        if k:
            assert ddpg._direct_fused_adam_args(direct.actor_optimizer) is not None
        with monkeypatch.context() as m:
            m.setattr(ddpg, "optimizer_step", lambda opt: opt.step())
            assert reference.update() == losses
    _same_learners(direct, reference)
    # a GPU checkpoint resumes on the GPU exactly and acts the same on the CPU
    env = LinearTarget()
    straight = DDPG(env.observation_space, env.action_space, config)
    straight_returns = [r.episode_return for r in learn(env, straight, 12, seed=3)]
    first = DDPG(env.observation_space, env.action_space, config)
    returns = [r.episode_return for r in learn(env, first, 7, seed=3)]
    save_agent(tmp_path / "ckpt.pt", first, env_id="LinearTarget")
    resumed, _ = load_agent(
        tmp_path / "ckpt.pt", "LinearTarget", env.observation_space, env.action_space
    )
    assert next(resumed.actor.parameters()).is_cuda
    returns += [r.episode_return for r in learn(env, resumed, 12, seed=3)]
    assert returns == straight_returns
    on_cpu, _ = load_agent(
        tmp_path / "ckpt.pt", "LinearTarget", env.observation_space, env.action_space, "cpu"
    )
    s = np.array([0.3, -0.7], np.float32)
    np.testing.assert_allclose(on_cpu.policy(s), first.policy(s), rtol=1e-5, atol=1e-6)


def test_a_deep_copy_of_a_learner_updates_its_own_targets():
    config = dataclasses.replace(SMALL, optimizer="adam")
    agent = _filled_agent(config)
    agent.update()
    twin = copy.deepcopy(agent)
    for _ in range(3):
        assert twin.update() == agent.update()
    _same_learners(agent, twin)
    assert not any(
        a.data_ptr() == b.data_ptr()
        for a, b in zip(
            agent.actor_target.parameters(), twin.actor_target.parameters(), strict=True
        )
    )


@pytest.mark.slow
@pytest.mark.parametrize("config", [TD3, PER], ids=["td3", "per"])
def test_learner_options_learn_the_known_policy(config):
    """TD3's options, and prioritised replay, each learn the known policy in 1500 steps."""
    torch.set_num_threads(1)
    env = LinearTarget()
    agent = DDPG(env.observation_space, env.action_space, config)
    learn(env, agent, total_episodes=150, seed=0)
    after = policy_error(agent, env)
    assert after < 0.15, f"mean |mu(s) - a*(s)| = {after:.3f} after 1500 steps"
    if config.prioritized_replay:
        assert agent.priority_beta() == 1.0  # annealed over its 500 updates


def test_td3_update_against_its_definition():
    """One update recomputed by hand from copies of the networks: the smoothed target
    action (same noise draws), the smaller target Q, both critics' summed MSE, the actor
    skipped on odd updates and the targets moved only with it."""
    env = LinearTarget()
    agent = DDPG(env.observation_space, env.action_space, TD3)
    learn(env, agent, total_episodes=8, seed=2)  # some updates done, buffer filled
    if agent.updates % 2 == 0:  # make the next update an actor-free one
        agent.update()
    assert agent.updates % 2 == 1
    c = agent.config
    ref = copy.deepcopy(agent)
    actor_before = [p.detach().clone() for p in agent.actor.parameters()]
    targets_before = [p.detach().clone() for p in agent.critic_target.parameters()]
    losses = agent.update()

    batch = ref.buffer.sample(c.batch_size, ref.sample_rng, ref.device)
    with torch.no_grad():
        a2 = ref.actor_target(batch.next_observations)
        eps = torch.randn(a2.shape, generator=ref.target_noise_rng)
        a2 = (a2 + (c.target_noise * eps).clamp(-0.5, 0.5)).clamp(-1, 1)
        q1t = ref.critic_target.q1(batch.next_observations, a2)
        q2t = ref.critic_target.q2(batch.next_observations, a2)
        y = batch.rewards + c.gamma * (1 - batch.terminated) * torch.minimum(q1t, q2t)
    ref.critic.train()
    loss = ((ref.critic.q1(batch.observations, batch.actions) - y) ** 2).mean() + (
        (ref.critic.q2(batch.observations, batch.actions) - y) ** 2
    ).mean()
    assert losses["loss/critic"] == pytest.approx(loss.item(), rel=1e-6)
    for p, q in zip(agent.actor.parameters(), actor_before, strict=True):
        assert torch.equal(p, q)  # delayed: no actor step on this update
    for p, q in zip(agent.critic_target.parameters(), targets_before, strict=True):
        assert torch.equal(p, q)  # nor a target step
    agent.update()  # the next one moves both
    assert any(
        not torch.equal(p, q) for p, q in zip(agent.actor.parameters(), actor_before, strict=True)
    )


def test_one_critic_is_initialised_as_without_twins():
    env = LinearTarget()
    one = DDPG(env.observation_space, env.action_space, SMALL)
    two = DDPG(
        env.observation_space, env.action_space, dataclasses.replace(SMALL, twin_critics=True)
    )
    for a, b in zip(one.critic.parameters(), two.critic.q1.parameters(), strict=True):
        assert torch.equal(a, b)
    with pytest.raises(ValueError, match="twin_critics"):
        unfused_update(two)
