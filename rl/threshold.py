"""The return that means solved: each registered id's ``spec.reward_threshold``.

The paper's bar (:data:`rl.compare.BARS`): every cylinder's max |e_i| at least 20 % below
the paper's fixed PID (8000, 0.1, 0.1). The reward is a sum over agent steps of terms
that never rise with any error (:func:`rl.env.reward_terms`), so a return threshold is
set by an error history: the threshold of an id is the return of **the paper's PID's own
episode on that id with every error shrunk to the bar**,

    R_bar = sum_t r(0.8 e_PID(t)),

r the id's step reward (:func:`rl.env.reward_terms` of its :class:`~rl.env.RewardConfig`),
e_PID(t) the six errors after agent step t under the PID, the factor 0.8 =
1 - ``BARS["every_cylinder_min_reduction"]``. It is what a controller earns that meets
the bar in the most even way, the PID's errors 20 % smaller on every cylinder at every
step. Below the reward's 2.83 mm thresholds a step earns 48 minus a quadratic form in
the errors, so R_bar = R_max - 0.64 (R_max - R_PID), R_max = 48 per step: a policy has to
recover 36 % of the PID's shortfall from perfect tracking. Every policy whose errors
stay at or below 0.8 of the PID's at every step reaches it; the PID (0 % reduction)
does not, and neither do the box centre or random gains (tests/test_rl_threshold.py).

The return and the bar measure different things: the return sums squared errors over
the whole episode, the bar takes each cylinder's peak after the motion start. A policy
that lowers the errors most of the time but not the peaks can exceed R_bar without
meeting the bar, and one that lowers only the peaks can meet the bar below it. Whether
a policy meets the bar is decided by the evaluations (``stewart-pin compare``); the
threshold is the return a bar-meeting tracker earns, so a return below it is not
solved and an agent stopped at it (e.g. Stable-Baselines3's
``StopTrainingOnRewardThreshold``) has tracked better than the box centre, random
gains and the PID.

``python -m rl.threshold`` prints the values registered in :data:`rl.BAR_RETURNS`
(tests/test_rl_threshold.py recomputes them).
"""

from __future__ import annotations

import sys

import numpy as np

from rl.env import action_from_gains, reward_terms

BAR_REDUCTION = 0.20
"""The paper's bar: each cylinder's max |e| at least this fraction below the PID's
(:data:`rl.compare.BARS` ``["every_cylinder_min_reduction"]``, held equal by a test)."""


def pid_episode_errors_m(env_id: str) -> tuple[np.ndarray, float]:
    """The paper's fixed PID on the registered ``env_id``: the errors after each agent
    step (N, 6) m, and the episode's return."""
    import gymnasium as gym

    import rl  # noqa: F401  (registers the ids)
    from stewart_pin.pid import PAPER_GAINS

    env = gym.make(env_id)
    try:
        env.reset(seed=0)
        box = env.unwrapped.gain_box  # type: ignore[attr-defined]
        action = action_from_gains(PAPER_GAINS.kp, PAPER_GAINS.ki, PAPER_GAINS.kd, box)
        action = action.astype(np.float32)
        errors, total = [], 0.0
        terminated = truncated = False
        while not (terminated or truncated):
            _, reward, terminated, truncated, info = env.step(action)
            errors.append(info["error_m"])
            total += float(reward)
        if terminated:
            raise RuntimeError(f"the paper's PID ends {env_id}'s episode: {info.get('failure')}")
        return np.asarray(errors), total
    finally:
        env.close()


def error_history_return(env_id: str, error_m: np.ndarray) -> float:
    """The return of ``env_id``'s reward over an error history (N, 6) m, with no
    termination (the running-peak and excess terms are not in the registered reward)."""
    import gymnasium as gym

    import rl  # noqa: F401  (registers the ids)

    env = gym.make(env_id)
    try:
        cfg = env.unwrapped.reward_config  # type: ignore[attr-defined]
    finally:
        env.close()
    if cfg.step_peaks:
        raise ValueError(f"{env_id}'s reward has step-peak terms, which an error history lacks")
    return float(sum(sum(reward_terms(e, False, cfg).values()) for e in error_m))


def bar_return(env_id: str) -> float:
    """``R_bar`` of ``env_id`` (module doc): the PID's episode with its errors at the bar."""
    errors, _ = pid_episode_errors_m(env_id)
    return error_history_return(env_id, (1.0 - BAR_REDUCTION) * errors)


def main() -> int:
    """Print each registered id's PID return and ``R_bar`` (rounded to 1e-4)."""
    from rl import REGISTERED_IDS

    for env_id in REGISTERED_IDS:
        errors, pid = pid_episode_errors_m(env_id)
        bar = error_history_return(env_id, (1.0 - BAR_REDUCTION) * errors)
        print(f"{env_id}: PID return {pid:.4f}, bar return {bar:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
