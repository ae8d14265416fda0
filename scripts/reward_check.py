"""Returns and reductions of fixed gains on a case's training task (--reward-weights pid).

Orders fixed gains by the reward and by the metric side by side: whether the stiff corner
(kp 11000) earns more than the paper's PID, and what ki and kd do to both (ki from 0.1 to
100: the return moves by 60 of 30 000, cylinder 5's reduction from +21 to +14 %).

Run: ``python scripts/reward_check.py --case 2 [--k-excess 1e5 --excess-level-m 2.26e-3]``
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from rl.rollout import fixed_gains_rollout, pid_baseline_max_abs_error_m
from rl.train import Args, make_env, with_pid_reward_weights

GAINS = [
    (8000, 8, 4),
    (11000, 8, 4),
    (11000, 0.1, 4),  # ki from the paper's PID value up: cylinder 5 against the return
    (11000, 1, 4),
    (11000, 30, 4),
    (11000, 100, 4),
    (5000, 8, 4),
    (9500, 8, 4),
    (11000, 400, 4),
    (11000, 8, 200),
    (11000, 800, 400),
]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", type=int, default=2)
    p.add_argument(
        "--k-excess", type=float, default=0.0, help="RewardConfig.k_excess (1/m; 0: none)"
    )
    p.add_argument(
        "--excess-level-m", type=float, default=2.26e-3, help="RewardConfig.excess_level_m"
    )
    opts = p.parse_args()
    case = opts.case
    args = Args(case=case, reward_weights="pid")
    args = dataclasses.replace(
        args,
        reward=dataclasses.replace(
            args.reward, k_excess=opts.k_excess, excess_level_m=opts.excess_level_m
        ),
    )
    env = make_env(args, evaluation=True)
    start = env.trajectory.motion_start_s
    base = pid_baseline_max_abs_error_m(env, start)
    env = make_env(
        with_pid_reward_weights(args, base), evaluation=True
    )  # the reward train uses with --reward-weights pid
    for kp, ki, kd in GAINS:
        ro = fixed_gains_rollout(env, [kp] * 6, [ki] * 6, [kd] * 6)
        red = 1 - ro.max_abs_error_m(start) / base  # from the recording (evaluation env)
        terms = {k: round(float(v.sum())) for k, v in ro.reward_terms.items()}
        print(
            f"kp {kp:5d} ki {ki:5g} kd {kd:3d}: return {ro.episode_return:8.1f} {terms} "
            f"reduction {np.round(red, 3)}"
        )


if __name__ == "__main__":
    main()
