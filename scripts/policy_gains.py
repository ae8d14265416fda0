"""What a trained policy does with its gains on its case's test trajectory.

Rolls the policy out deterministically on the trajectory it was trained on (the env its
file names) and prints, per action component (kp1..6, ki1..6, kd1..6), the mean and
standard deviation of the normalised action over the episode, the fraction of all action
components within ``--margin`` of a bound of the box (a policy at a corner of the box
has that fraction near 1), and the gains at the agent steps from ``--from-s`` to
``--to-s`` (by default around the motion start of case 2).

Usage: ``python scripts/policy_gains.py RUN/best_policy.pt [--from-s 4.95 --to-s 5.1]``.
"""

from __future__ import annotations

import argparse

import numpy as np

from rl.compare import load_policy_env
from rl.env import gains_from_action
from rl.rollout import rollout


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("policy", help="a policy file (policy.pt, best_policy.pt)")
    p.add_argument("--margin", type=float, default=0.01, help="normalised distance to a bound")
    p.add_argument("--from-s", type=float, default=4.95)
    p.add_argument("--to-s", type=float, default=5.1)
    opts = p.parse_args()
    agent, env, _ = load_policy_env(opts.policy)
    steps: list[tuple[float, np.ndarray]] = []

    def act(obs: np.ndarray) -> np.ndarray:
        a = agent.policy(obs)
        assert env.simulator is not None  # reset by rollout
        steps.append((env.simulator.t_s, a))
        return a

    rollout(env, act)
    actions = np.array([a for _, a in steps])
    names = [f"{g}{i}" for g in ("kp", "ki", "kd") for i in range(1, 7)]
    print(f"{len(actions)} agent steps of {env.trajectory.name}")
    print("component   mean    std")
    for name, mean, std in zip(names, actions.mean(0), actions.std(0), strict=True):
        print(f"{name:>9} {mean:+6.2f} {std:6.3f}")
    at_bound = float(np.mean(np.abs(actions) > 1.0 - opts.margin))
    print(f"fraction of action components within {opts.margin} of a bound: {at_bound:.3f}")
    for t, a in steps:
        if opts.from_s <= t <= opts.to_s:
            kp, ki, kd = gains_from_action(np.clip(a, -1.0, 1.0), env.gain_box)
            print(f"t {t:.2f} s: kp {np.round(kp, -1)} ki {np.round(ki, 1)} kd {np.round(kd, 1)}")


if __name__ == "__main__":
    main()
