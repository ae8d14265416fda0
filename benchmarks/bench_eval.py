"""Cost of a training run's periodic evaluation: the validation rollouts batched in one
vector env against one single env per trajectory, in one run.

``stewart-pin train`` evaluates its policy every ``--eval-every`` episodes on the case's
test trajectory (one recording single env: the metric on the simulator's 1 ms grid) and on
the validation trajectories (``--validation``, three by default; agent-step samples).
Timed here, in CPU seconds of this process on one core (``torch.set_num_threads(1)``),
interleaved over ``--repeat`` rounds (best of each), with the policy of a fresh agent of
the given recipe (its networks' cost; the weights do not matter to the time):

* the validation rollouts as ``rl.train`` runs them now,
  :func:`rl.rollout.batch_max_abs_error_m` on one ``StewartPIDVectorEnv`` (one compiled
  call and one batched policy call per step for all trajectories);
* the same rollouts one single env after another (``rl.rollout.rollout``), as before;
* the test trajectory's recording rollout, for scale.

It also prints the largest relative difference of the two ways' max |e|.

Usage: ``python benchmarks/bench_eval.py [--case 2] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
import torch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)  # as rl.train does

    from rl.ddpg import DDPG
    from rl.env import GainBox
    from rl.rollout import batch_max_abs_error_m, rollout
    from rl.train import Args, ValidationRollouts, make_env

    # the case-2 recipe of the agent guide: privileged preview (also the actor's), log box
    targs = Args(
        case=args.case,
        privileged_critic=True,
        gain_box=GainBox(ki=(0.1, 800.0), kd=(0.1, 400.0), scale="log"),
    )
    targs = dataclasses.replace(targs, ddpg=dataclasses.replace(targs.ddpg, actor_inputs=36))
    eval_env = make_env(targs, evaluation=True)
    start = eval_env.trajectory.motion_start_s
    venv = ValidationRollouts(targs).venv
    assert venv is not None  # the recipe has no 1 ms-grid reward term
    agent = DDPG(eval_env.observation_space, eval_env.action_space, targs.ddpg)

    def batched() -> np.ndarray:
        return batch_max_abs_error_m(venv, agent.policy, start)

    def single() -> np.ndarray:
        return np.stack([rollout(e, agent.policy).max_abs_error_m(start) for e in venv.envs])

    def test() -> np.ndarray:
        return rollout(eval_env, agent.policy).max_abs_error_m(start)

    jobs = {"batched": batched, "single": single, "test": test}
    results = {k: job() for k, job in jobs.items()}  # compile, fill the preview memos
    times: dict[str, list[float]] = {k: [] for k in jobs}
    for _ in range(args.repeat):
        for k, job in jobs.items():
            t0 = time.process_time()
            job()
            times[k].append(time.process_time() - t0)
    best = {k: min(v) for k, v in times.items()}
    n = venv.num_envs
    print(
        f"case {args.case}, {n} validation trajectories, CPU s per evaluation (best of {args.repeat})"
    )
    print(f"validation, batched (one vector env):      {best['batched']:7.3f} s")
    print(f"validation, single envs one by one:        {best['single']:7.3f} s")
    print(f"  single / batched:                        {best['single'] / best['batched']:7.2f}")
    print(f"test trajectory (recording single env):    {best['test']:7.3f} s")
    total_before, total_now = best["single"] + best["test"], best["batched"] + best["test"]
    print(f"  a whole evaluation, before / now:        {total_before / total_now:7.2f}")
    diff = np.max(np.abs(results["batched"] / results["single"] - 1.0))
    print(f"largest relative difference of max |e|:    {diff:9.2e}")


if __name__ == "__main__":
    main()
