"""Throughput of the RL layer: env steps/s (single and vector env) and DDPG updates/s.

Prints, in one run and on one core (``torch.set_num_threads(1)``; numba is single-threaded),
each figure with its baseline measured in the same run, interleaved over ``--repeat``
rounds (best of each), timed in CPU seconds of this process (``time.process_time``), so
rates are per core and a busy machine slows both sides alike:

* env steps/s of ``StewartPID-v0`` (case 2, from t = 5 s) against the bare simulator
  stepped with the same gains (the env's overhead);
* env steps/s with ``privileged_observation`` (``--privileged-critic``), its reference
  preview memoised by time (a second episode: all hits) against the preview recomputed
  at every step (the inverse kinematics of three poses, as before the memo);
* env steps/s of ``StewartPIDVectorEnv`` with ``--num-envs`` plants (one compiled call per
  step for all) against the single env: the vector env's speed-up per core;
* env steps/s with a reward term on the simulator's 1 ms grid (``--reward.k-excess``:
  each step's peak error), its reference at the record times read from the PID's table
  against the inverse kinematics of every record time (as before the table was used);
* gradient updates/s of the shipped settings (``rl.train.fast_ddpg``: 256 units, batch
  128, Adam, BN, per-parameter clipping) with the fused update, against the same
  settings with :func:`rl.ddpg.unfused_update` (the update before this change); the
  paper's settings (``DDPGConfig.paper()``, RMSprop, 512 units) likewise;
* gradient updates/s of the shipped settings with prioritised replay
  (``--ddpg.prioritized-replay``: the sum tree's draws and priority writes) against the
  same settings with uniform replay;
* the implied wall time of one 800-step training episode at one update per step.

Usage: ``python benchmarks/bench_rl.py [--steps 200] [--updates 200] [--num-envs 16]
[--updates-only]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from functools import partial

import numpy as np
import torch


def _timed(fn) -> float:
    """CPU seconds of this process running ``fn``: per-core figures that the other jobs
    of a shared machine do not inflate (the code is single-threaded)."""
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


def env_benchmarks(steps: int, num_envs: int, repeat: int) -> dict[str, float]:
    import copy

    from rl.env import RewardConfig, StewartPIDEnv, action_from_gains
    from rl.vector_env import StewartPIDVectorEnv

    env = StewartPIDEnv(case=2, agent_start_s=5.0)
    env.reset(seed=0)
    action = action_from_gains(8000.0, 0.1, 0.1, env.gain_box).astype(np.float32)
    # enough trajectory for every round: warm-up copies rewound at each round
    start = copy.deepcopy(env)
    venv = StewartPIDVectorEnv(num_envs, case=2, agent_start_s=5.0)
    actions = np.tile(action, (num_envs, 1))
    kp, ki, kd = np.full(6, 8000.0), np.full(6, 0.1), np.full(6, 0.1)
    vec_steps = max(1, steps // num_envs * 4)

    memo = {id(start.simulator.model): start.simulator.model}

    def single():  # set-up (a copy at t = 5 s), then the timed loop
        e = copy.deepcopy(start, dict(memo))
        return lambda: [e.step(action) for _ in range(steps)]

    def bare():
        sim = copy.deepcopy(start.simulator, dict(memo))
        return lambda: [sim.step(kp, ki, kd) for _ in range(steps)]

    def vector():
        venv.reset(seed=0)
        return lambda: [venv.step(actions) for _ in range(vec_steps)]

    priv = StewartPIDEnv(case=2, agent_start_s=5.0, privileged_observation=True)
    priv.reset(seed=0)
    for _ in range(steps):  # a first episode visits every agent time of the timed loop
        priv.step(action)
    priv.reset(seed=0)  # the second starts here, its previews memoised
    priv_start = copy.deepcopy(priv)

    def privileged():  # the preview memoised (a second episode's steps: all hits)
        e = copy.deepcopy(priv_start, dict(memo))
        return lambda: [e.step(action) for _ in range(steps)]

    def privileged_recomputed():  # the preview computed at every step, as before its memo
        e = copy.deepcopy(priv_start, dict(memo))

        def run():
            for _ in range(steps):
                e._preview_memo = (None, {})
                e.step(action)

        return run

    excess = StewartPIDEnv(
        case=2, agent_start_s=5.0, reward=RewardConfig(k_excess=1e5, excess_level_m=2.26e-3)
    )
    excess.reset(seed=0)

    def excess_term(table: bool = True):  # a 1 ms-grid reward term: the step's peak error
        e = copy.deepcopy(excess, dict(memo))
        e._sim._record_on_pid_grid = table  # False: the reference by inverse kinematics
        return lambda: [e.step(action) for _ in range(steps)]

    setups = {
        "single": (single, steps),
        "excess": (excess_term, steps),
        "excess recomputed": (partial(excess_term, False), steps),
        "bare": (bare, steps),
        "vector": (vector, num_envs * vec_steps),
        "privileged": (privileged, steps),
        "privileged recomputed": (privileged_recomputed, steps),
    }
    for setup, _ in setups.values():  # compile and warm caches
        setup()()
    rates: dict[str, list[float]] = {k: [] for k in setups}
    for _ in range(repeat):
        for k, (setup, n) in setups.items():
            rates[k].append(n / _timed(setup()))
    return {k: max(v) for k, v in rates.items()}


def update_benchmarks(updates: int, repeat: int) -> dict[str, float]:
    import gymnasium as gym

    from rl.ddpg import DDPG, DDPGConfig, unfused_update
    from rl.train import fast_ddpg

    obs_space = gym.spaces.Box(-10.0, 10.0, (24,), np.float32)
    act_space = gym.spaces.Box(-1.0, 1.0, (18,), np.float32)
    agents = {}
    for name, config in (
        ("shipped", fast_ddpg()),
        ("paper", DDPGConfig.paper(device="cpu")),
        ("prioritized", dataclasses.replace(fast_ddpg(), prioritized_replay=True)),
    ):
        agent = DDPG(obs_space, act_space, config)
        rng = np.random.default_rng(0)
        for _ in range(1000):
            agent.buffer.add(
                rng.normal(size=24), rng.uniform(-1, 1, 18), rng.normal(), rng.normal(size=24), 0
            )
        agents[name] = agent
    rates: dict[str, list[float]] = {}
    jobs = {}
    for name, agent in agents.items():
        jobs[f"{name} fused"] = lambda a=agent: [a.update() for _ in range(updates)]
        if not agent.config.prioritized_replay:
            jobs[f"{name} unfused"] = lambda a=agent: [unfused_update(a) for _ in range(updates)]
    for job in jobs.values():  # warm-up
        job()
    for _ in range(repeat):
        for name, job in jobs.items():
            rates.setdefault(name, []).append(updates / _timed(job))
    return {k: max(v) for k, v in rates.items()}


def print_updates(up: dict[str, float]) -> None:
    for name in ("shipped", "paper"):
        fused, unfused = up[f"{name} fused"], up[f"{name} unfused"]
        print(f"updates/s, {name:7s} settings, fused:         {fused:8.1f}")
        print(f"updates/s, {name:7s} settings, unfused:       {unfused:8.1f}")
        print(f"  fused / unfused:                          {fused / unfused:8.2f}")
    per = up["prioritized fused"]
    print(f"updates/s, shipped + prioritized replay:    {per:8.1f}")
    print(f"  prioritized / uniform replay:             {per / up['shipped fused']:8.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--updates", type=int, default=200)
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--updates-only", action="store_true", help="skip the env figures")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)  # as rl.train does

    if args.updates_only:
        up = update_benchmarks(args.updates, args.repeat)
        print_updates(up)
        return
    env = env_benchmarks(args.steps, args.num_envs, args.repeat)
    print(f"env steps/s, StewartPID-v0 (case 2):        {env['single']:8.1f}")
    print(f"bare simulator steps/s:                     {env['bare']:8.1f}")
    print(f"  env / simulator:                          {env['single'] / env['bare']:8.3f}")
    print(f"env steps/s, vector env, {args.num_envs:3d} plants:       {env['vector']:8.1f}")
    print(f"  vector / single env (per core):           {env['vector'] / env['single']:8.2f}")
    print(f"env steps/s, privileged observation:        {env['privileged']:8.1f}")
    print(f"  ... preview recomputed every step:        {env['privileged recomputed']:8.1f}")
    ratio = env["privileged"] / env["privileged recomputed"]
    print(f"  memoised / recomputed preview:            {ratio:8.2f}")
    print(f"env steps/s, --reward.k-excess (1 ms grid): {env['excess']:8.1f}")
    print(f"  ... reference by inverse kinematics:      {env['excess recomputed']:8.1f}")
    ratio = env["excess"] / env["excess recomputed"]
    print(f"  PID-table / recomputed reference:         {ratio:8.2f}")

    up = update_benchmarks(args.updates, args.repeat)
    print_updates(up)
    for label, steps_s, updates_s in (
        ("before (single env, unfused)", env["single"], up["shipped unfused"]),
        ("now (vector env, fused)", env["vector"], up["shipped fused"]),
    ):
        episode = 800 / steps_s + 800 / updates_s
        print(f"800-step episode at 1 update/step, {label}: {episode:6.1f} s")


if __name__ == "__main__":
    main()
