"""The project's DDPG against Stable-Baselines3's DDPG and TD3 on Gymnasium's Pendulum-v1.

Four learners, each trained ``--steps`` environment steps per seed, then evaluated by the
mean return over 10 deterministic episodes (reset seeds 1000..1009); Pendulum counts as
solved above about -200 (rl-zoo's TD3/DDPG reach -150 to -200 in 20 000 steps):

``ours-default``
    ``rl.ddpg.DDPG`` with its general defaults, ``DDPGConfig()`` (256x256, Adam 1e-3,
    tau 0.005, batch 256, Gaussian noise 0.1, 1000 uniform warm-up steps);
``ours-sb3``
    ``rl.ddpg.DDPG`` with the settings of the SB3 runs below: SB3's DDPG/TD3 defaults
    (400x300 networks, Adam 1e-3, tau 0.005, gamma 0.99, batch 256, 100 uniform
    warm-up steps before learning) and the same Gaussian action noise, 0.1 on [-1, 1];
``sb3-ddpg``, ``sb3-td3``
    ``stable_baselines3.DDPG`` / ``TD3`` with their defaults and ``NormalActionNoise``
    of 0.1 on the normalised action (SB3 adds the noise to the action scaled to [-1, 1]).

Every learner runs on one CPU thread. Prints one line per (learner, seed) and a table of
the mean over seeds. Run::

    nice -n 10 python scripts/pendulum_check.py --seeds 0 1 2 --steps 15000

``--learners`` picks a subset (e.g. ``--learners ours-default sb3-td3``).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import torch

from rl.ddpg import DDPG, DDPGConfig, learn
from rl.noise import NoiseConfig

EVAL_SEEDS = range(1000, 1010)


def _evaluate(act: Callable[[np.ndarray], np.ndarray]) -> float:
    env = gym.make("Pendulum-v1")
    returns = []
    for seed in EVAL_SEEDS:
        obs, _ = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(act(obs))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


def sb3_matched(seed: int) -> DDPGConfig:
    """The project's DDPG with SB3 DDPG/TD3's default settings and the runs' noise."""
    return DDPGConfig(
        hidden_sizes=(400, 300),
        actor_lr=1e-3,
        critic_lr=1e-3,
        tau=0.005,
        gamma=0.99,
        batch_size=256,
        learning_starts=100,
        random_steps=100,
        noise=NoiseConfig(kind="gaussian", initial_sigma=0.1, decay_rate=0.0),
        seed=seed,
        device="cpu",
    )


def run_ours(config: DDPGConfig, steps: int, seed: int) -> float:
    env = gym.make("Pendulum-v1")
    agent = DDPG(env.observation_space, env.action_space, config)
    learn(env, agent, total_steps=steps, seed=seed)
    return _evaluate(lambda obs: agent.to_env_action(agent.policy(obs)))


def run_sb3(kind: str, steps: int, seed: int) -> float:
    from stable_baselines3 import DDPG as SB3DDPG
    from stable_baselines3 import TD3
    from stable_baselines3.common.noise import NormalActionNoise

    env = gym.make("Pendulum-v1")
    noise = NormalActionNoise(np.zeros(1), 0.1 * np.ones(1))
    cls = SB3DDPG if kind == "ddpg" else TD3
    model = cls("MlpPolicy", env, action_noise=noise, seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=steps)
    return _evaluate(lambda obs: model.predict(obs, deterministic=True)[0])


LEARNERS: dict[str, Callable[[int, int], float]] = {
    "ours-default": lambda steps, seed: run_ours(DDPGConfig(seed=seed, device="cpu"), steps, seed),
    "ours-sb3": lambda steps, seed: run_ours(sb3_matched(seed), steps, seed),
    "sb3-ddpg": lambda steps, seed: run_sb3("ddpg", steps, seed),
    "sb3-td3": lambda steps, seed: run_sb3("td3", steps, seed),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=15_000)
    parser.add_argument("--learners", nargs="+", choices=list(LEARNERS), default=list(LEARNERS))
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    table: dict[str, list[float]] = {}
    for seed in args.seeds:  # every learner on a seed before the next seed
        for name in args.learners:
            start = time.process_time()
            score = LEARNERS[name](args.steps, seed)
            table.setdefault(name, []).append(score)
            print(
                f"{name:13s} seed {seed}: mean return {score:8.1f} over 10 episodes after "
                f"{args.steps} steps ({time.process_time() - start:.0f} s cpu)",
                flush=True,
            )
    print(f"\nPendulum-v1, {args.steps} steps, seeds {args.seeds} (solved: > -200)")
    for name, scores in table.items():
        print(
            f"{name:13s} mean {np.mean(scores):8.1f}  min {np.min(scores):8.1f}  "
            f"per seed {[round(s, 1) for s in scores]}"
        )


if __name__ == "__main__":
    main()
