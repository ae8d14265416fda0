"""The return that means solved: each registered id's ``spec.reward_threshold``.

The paper's bar (:data:`rl.compare.BARS`): every cylinder's max |e_i| over the motion
(t >= the motion start, 5 s; 1 ms record grid) at least 20 % below the paper's fixed PID
(8000, 0.1, 0.1). The reward is a sum over agent steps of terms that never rise with
any error (:func:`rl.env.reward_terms`), so a controller's error history can be *brought
to the bar*: shrunk uniformly, e(t) -> s e(t), by the largest factor s <= 1 that puts
every cylinder's peak at or below 0.8 of the PID's,

    s_c = min(1, min_i 0.8 peak_PID,i / peak_c,i).

The threshold of an id is the largest return of a reference controller so brought to
the bar, over the two fixed-gain references of ``stewart-pin compare``: the paper's PID
(s = 0.8: its errors 20 % smaller everywhere) and the shipped study's best fixed gains
of the case (``rl/policies/case{N}/best_fixed.json``; s = 1 where they meet the bar
already, as on case 2),

    R_solved = max_c  sum_t r(s_c e_c(t)),

r the id's step reward, e_c(t) the six errors after agent step t under controller c.
Each reference that misses the bar returns less than its own term (every error of it is
larger than in the term), so it stays below the threshold: the PID on every id, and the
best fixed gains of case 1, which miss the bar and out-score the PID brought to it. A
policy that tracks every step at least as well as one of the references brought to the
bar reaches the threshold. The box centre and random gains stay below it on every id
(tests/test_rl_threshold.py).

The return and the bar still measure different things: the return sums squared errors
over the whole episode, the bar takes each cylinder's peak after the motion start. A
policy that lowers the errors most of the time but not the peaks can exceed the
threshold without meeting the bar, and one that lowers only the peaks can meet the bar
below it. Whether a policy meets the bar is decided by the evaluations (``stewart-pin
compare``); the threshold is a return above every known controller that misses the bar,
so an agent stopped at it (e.g. Stable-Baselines3's ``StopTrainingOnRewardThreshold``)
tracks better than the PID, the best fixed gains, the box centre and random gains.

``python -m rl.threshold`` prints each term and the values registered in
:data:`rl.SOLVED_RETURNS` (tests/test_rl_threshold.py recomputes them).
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from rl.env import action_from_gains, reward_terms

BAR_REDUCTION = 0.20
"""The paper's bar: each cylinder's max |e| at least this fraction below the PID's
(:data:`rl.compare.BARS` ``["every_cylinder_min_reduction"]``, held equal by a test)."""

POLICIES_DIR = Path(__file__).resolve().parent / "policies"
"""The shipped study: ``case{N}/best_fixed.json`` holds each case's best fixed gains."""


@dataclass(frozen=True)
class ReferenceEpisode:
    """One fixed-gain controller's episode on a registered id."""

    name: str
    error_m: np.ndarray
    """Errors after each agent step (N, 6), m."""
    episode_return: float
    peak_abs_error_m: np.ndarray
    """Each cylinder's max |e| at t >= the motion start on the 1 ms record grid (6,), m."""


Gains = tuple[ArrayLike, ArrayLike, ArrayLike]
"""(kp, ki, kd): each one value or six (mA/m, mA/(m s), mA s/m)."""


def reference_gains(env_id: str) -> dict[str, Gains]:
    """The reference controllers of ``env_id``: name -> (kp, ki, kd), each six values or one."""
    import gymnasium as gym

    import rl  # noqa: F401  (registers the ids)
    from stewart_pin.pid import PAPER_GAINS

    case = gym.spec(env_id).kwargs.get("case", 1)
    best = json.loads((POLICIES_DIR / f"case{case}" / "best_fixed.json").read_text())
    return {
        "pid": (PAPER_GAINS.kp, PAPER_GAINS.ki, PAPER_GAINS.kd),
        "best_fixed": (best["kp"], best["ki"], best["kd"]),
    }


def reference_episode(env_id: str, name: str, gains: Gains) -> ReferenceEpisode:
    """``gains`` held over the registered ``env_id``'s whole episode (recorded every 1 ms)."""
    import gymnasium as gym

    import rl  # noqa: F401  (registers the ids)

    env = gym.make(env_id, record=True)
    try:
        env.reset(seed=0)
        unwrapped = env.unwrapped
        kp, ki, kd = gains
        box = unwrapped.gain_box  # type: ignore[attr-defined]
        action = action_from_gains(kp, ki, kd, box).astype(np.float32)
        errors, total = [], 0.0
        terminated = truncated = False
        while not (terminated or truncated):
            _, reward, terminated, truncated, info = env.step(action)
            errors.append(info["error_m"])
            total += float(reward)
        if terminated:
            raise RuntimeError(f"{name} {gains} ends {env_id}'s episode: {info.get('failure')}")
        motion_start_s = unwrapped.trajectory.motion_start_s  # type: ignore[attr-defined]
        recording = unwrapped.simulator.recording()  # type: ignore[attr-defined]
        peaks = np.abs(recording.signed_peak_error_m(motion_start_s))
        return ReferenceEpisode(name, np.asarray(errors), total, peaks)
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


def bar_scale(peak_abs_error_m: np.ndarray, pid_peak_abs_error_m: np.ndarray) -> float:
    """The largest s <= 1 with s peak_i <= (1 - BAR_REDUCTION) pid_peak_i on every cylinder."""
    ratio = (1.0 - BAR_REDUCTION) * np.asarray(pid_peak_abs_error_m) / peak_abs_error_m
    return float(min(1.0, np.min(ratio)))


def solved_return_terms(env_id: str) -> dict[str, float]:
    """Per reference controller of ``env_id``, the return of its episode brought to the bar
    (module doc); the threshold is their maximum."""
    episodes = [reference_episode(env_id, n, g) for n, g in reference_gains(env_id).items()]
    pid = episodes[0]
    return {
        ep.name: error_history_return(
            env_id, bar_scale(ep.peak_abs_error_m, pid.peak_abs_error_m) * ep.error_m
        )
        for ep in episodes
    }


def solved_return(env_id: str) -> float:
    """``R_solved`` of ``env_id`` (module doc)."""
    return max(solved_return_terms(env_id).values())


def main() -> int:
    """Print, per registered id, each reference's return and its return brought to the bar."""
    from rl import REGISTERED_IDS

    for env_id in REGISTERED_IDS:
        episodes = [reference_episode(env_id, n, g) for n, g in reference_gains(env_id).items()]
        pid = episodes[0]
        terms = {}
        for ep in episodes:
            s = bar_scale(ep.peak_abs_error_m, pid.peak_abs_error_m)
            reduction = 1.0 - ep.peak_abs_error_m / pid.peak_abs_error_m
            terms[ep.name] = error_history_return(env_id, s * ep.error_m)
            print(
                f"{env_id} {ep.name}: return {ep.episode_return:.4f}, worst-cylinder "
                f"reduction {reduction.min():+.3f}, scale {s:.4f}, at the bar {terms[ep.name]:.4f}"
            )
        # rounded down: a reference at the bar reaches the registered value
        print(f"{env_id}: solved return {math.floor(1e4 * max(terms.values())) / 1e4:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
