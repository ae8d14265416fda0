"""Where is cylinder 5's motion-start spike decided? A trained policy with its actions
before 5.00, 5.02 and 5.04 s replaced by the stiff corner (kp 11000, ki 0.1, kd 0.1 on
every cylinder): per-cylinder reductions vs the PID over t >= 5 s on its own trajectory.

Run: ``python scripts/motion_start_override.py POLICY.pt``
"""

from __future__ import annotations

import argparse

import numpy as np

from rl.compare import load_policy_env
from rl.env import action_from_gains
from rl.rollout import pid_baseline_max_abs_error_m, rollout


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("policy")
    args = p.parse_args()
    agent, env, _ = load_policy_env(args.policy, record=True)
    start = env.trajectory.motion_start_s
    base = pid_baseline_max_abs_error_m(env, start)
    stiff = np.clip(action_from_gains(11000.0, 0.1, 0.1, env.gain_box), -1, 1)

    def reduction(act) -> np.ndarray:  # from the recording (record=True)
        return 1 - rollout(env, act).max_abs_error_m(start) / base

    print("policy as trained      ", np.round(reduction(agent.policy), 3))
    for until in (start, start + 0.02, start + 0.04):

        def act(obs, until=until):
            assert env.simulator is not None
            return stiff if env.simulator.t_s < until - 1e-9 else agent.policy(obs)

        print(f"stiff corner before {until:.2f}", np.round(reduction(act), 3))


if __name__ == "__main__":
    main()
