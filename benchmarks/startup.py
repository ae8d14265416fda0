"""Where ``stewart-pin train``'s start-up goes: CPU seconds of each step before episode 1.

Runs, in this process and in ``rl.train._train``'s order, the steps a training takes before
its first episode and prints the CPU seconds (``time.process_time``) of each:

1. imports (torch, the package, tensorboard's writer);
2. the evaluation env and the paper PID's baseline on the case's trajectory (a rollout,
   or the value remembered by an earlier run: ``rl.rollout.pid_baseline_max_abs_error_m``;
   the first simulation also loads the numba kernels, from the cache in ``__pycache__``,
   or compiled if the kernels' sources changed since the cache was written);
3. the validation set: its trajectories (stroke-checked), envs and PID baselines (idem);
4. the training env and its first reset (the PID's rise to the agent's start, cached);
5. the learner (``DDPG(...)``; torch imports ``torch._dynamo`` on a first optimiser);
6. the TensorBoard writer.

``--cold`` runs the same in a child process with an empty ``NUMBA_CACHE_DIR``, i.e. what
the first training after an edit of a kernel's source pays. Usage::

    python benchmarks/startup.py --case 2 [--cold]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time


def phases(case: int) -> list[tuple[str, float]]:
    out: list[tuple[str, float]] = []
    t = time.process_time()

    def mark(name: str) -> None:
        nonlocal t
        now = time.process_time()
        out.append((name, now - t))
        t = now

    import torch  # noqa: F401
    from torch.utils.tensorboard import SummaryWriter

    from rl.ddpg import DDPG
    from rl.rollout import baseline_cache_dir, pid_baseline_max_abs_error_m
    from rl.train import Args, ValidationRollouts, make_env

    mark("imports (torch, package, tensorboard)")
    args = Args(case=case)
    eval_env = make_env(args, evaluation=True)
    start = eval_env.trajectory.motion_start_s
    pid_baseline_max_abs_error_m(eval_env, start)
    mark(f"eval env + PID baseline (numba kernels loaded; remembered in {baseline_cache_dir()})")
    ValidationRollouts(args)
    mark(f"validation set: {len(args.validation.seeds)} trajectories, envs, PID rollouts")
    env = make_env(args)
    env.reset(seed=0)
    mark("training env + first reset")
    DDPG(env.observation_space, env.action_space, args.ddpg)
    mark("learner (DDPG(); torch._dynamo imported by the first optimiser)")
    with tempfile.TemporaryDirectory() as d:
        SummaryWriter(d).close()
    mark("TensorBoard writer")
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", type=int, default=2)
    p.add_argument("--cold", action="store_true", help="with an empty numba cache (a child)")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.cold and not args.child:
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "NUMBA_CACHE_DIR": cache}
            cmd = [sys.executable, __file__, "--case", str(args.case), "--child"]
            subprocess.run(cmd, env=env, check=True)
        return
    rows = phases(args.case)
    label = "empty numba cache" if args.child else "numba cache as found"
    print(f"stewart-pin train start-up, case {args.case} ({label}), CPU seconds:")
    for name, s in rows:
        print(f"  {s:7.2f}  {name}")
    print(f"  {sum(s for _, s in rows):7.2f}  total")


if __name__ == "__main__":
    main()
