"""Throughput of the RL layer on this machine: env steps/s and DDPG gradient updates/s.

Prints, in one run and on one core (``torch.set_num_threads(1)``):

* environment steps per second of ``StewartPID-v0`` (case 2, from t = 5 s) against the
  bare simulator stepped with the same gains (the env's overhead as a ratio);
* gradient updates per second of the paper's DDPG settings (Table 2 / Figure 5: 512-unit
  layers, batch 256, RMSprop) against the settings the shipped policies were trained
  with (``rl.train.fast_ddpg``: 256 units, batch 128, Adam), as a ratio;
* the implied wall time of one 800-step training episode (4 s to 20 s) at one update per step.

Usage: ``python benchmarks/bench_rl.py [--steps 300] [--updates 200]``.
"""

from __future__ import annotations

import argparse
import copy
import time

import numpy as np
import torch


def env_steps_per_s(steps: int) -> tuple[float, float]:
    from rl.env import StewartPIDEnv, action_from_gains

    env = StewartPIDEnv(case=2, agent_start_s=5.0)
    env.reset(seed=0)
    action = action_from_gains(8000.0, 0.1, 0.1, env.gain_box).astype(np.float32)
    for _ in range(5):  # warm up numba / caches
        env.step(action)
    sim = copy.deepcopy(env.simulator, {id(env.simulator.model): env.simulator.model})
    kp, ki, kd = np.full(6, 8000.0), np.full(6, 0.1), np.full(6, 0.1)

    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(action)
    env_rate = steps / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step(kp, ki, kd)
    sim_rate = steps / (time.perf_counter() - t0)
    return env_rate, sim_rate


def updates_per_s(config, updates: int) -> float:
    import gymnasium as gym

    from rl.ddpg import DDPG

    obs_space = gym.spaces.Box(-10.0, 10.0, (24,), np.float32)
    act_space = gym.spaces.Box(-1.0, 1.0, (18,), np.float32)
    agent = DDPG(obs_space, act_space, config)
    rng = np.random.default_rng(0)
    for _ in range(max(config.batch_size, 1000)):
        agent.buffer.add(
            rng.normal(size=24), rng.uniform(-1, 1, 18), rng.normal(), rng.normal(size=24), False
        )
    for _ in range(5):
        agent.update()
    t0 = time.perf_counter()
    for _ in range(updates):
        agent.update()
    return updates / (time.perf_counter() - t0)


def main() -> None:
    from rl.ddpg import DDPGConfig
    from rl.train import fast_ddpg

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--updates", type=int, default=200)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)  # as rl.train does

    env_rate, sim_rate = env_steps_per_s(args.steps)
    print(f"env steps/s (StewartPID-v0, case 2):   {env_rate:8.1f}")
    print(f"bare simulator steps/s:                {sim_rate:8.1f}")
    print(f"  env / simulator:                     {env_rate / sim_rate:8.3f}")

    paper = updates_per_s(DDPGConfig(device="cpu"), args.updates)
    fast = updates_per_s(fast_ddpg(), args.updates)
    print(f"updates/s, paper DDPG (512, batch 256): {paper:8.1f}")
    print(f"updates/s, shipped (256, batch 128):    {fast:8.1f}")
    print(f"  shipped / paper:                     {fast / paper:8.2f}")
    for name, rate in (("paper", paper), ("shipped", fast)):
        episode = 800 / env_rate + 800 / rate
        print(f"800-step episode, 1 update/step, {name:7s}: {episode:6.1f} s")


if __name__ == "__main__":
    main()
