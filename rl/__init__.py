"""Reinforcement learning layer: the ``StewartPID-v0`` Gymnasium env and a general DDPG.

Importing the package registers ``StewartPID-v0`` (the env's defaults) and the tasks
``stewart-pin train`` trains on, ``StewartPID-Case1-v0`` and ``StewartPID-Case2-v0``
(:data:`rl.env.TASK_IDS`), each with a vector entry point (``gymnasium.make_vec(...,
vectorization_mode="vector_entry_point")`` gives :class:`rl.vector_env.StewartPIDVectorEnv`)
and ``spec.reward_threshold`` = the return of a solved task (:data:`SOLVED_RETURNS`: the
PID's and the best fixed gains' episodes brought to the paper's bar; :mod:`rl.threshold`).
It does not import PyTorch (only :mod:`rl.ddpg`, :mod:`rl.checkpoint` and the training
commands do).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from rl.env import ENV_ID, TASK_IDS, TRAIN_EPISODE_STEPS, task_kwargs

PID_RETURNS = {
    ENV_ID: 45496.0662,
    TASK_IDS[1]: 38040.2172,
    TASK_IDS[2]: 23164.9853,
}
"""The paper's fixed PID's episode return on each registered task (tests/test_rl_env.py
recomputes them from the plant)."""

SOLVED_RETURNS = {
    ENV_ID: 47029.9687,
    TASK_IDS[1]: 38260.3467,
    TASK_IDS[2]: 30028.2566,
}
"""Each registered task's ``spec.reward_threshold``, the return of a solved task: the
largest return of the paper's PID's and the best fixed gains' episodes brought to the
paper's bar (errors shrunk until every cylinder's peak is 20 % below the PID's),
:func:`rl.threshold.solved_return`. ``python -m rl.threshold`` prints them (rounded down
to 1e-4), tests/test_rl_threshold.py recomputes them; that module's doc says why the
known controllers that miss the bar stay below it."""

REGISTERED_IDS = (ENV_ID, *TASK_IDS.values())
"""The ids importing :mod:`rl` registers."""

_REGISTRATIONS: dict[str, dict[str, Any]] = {
    ENV_ID: {"max_episode_steps": 1000, "kwargs": {}},
    **{
        task_id: {"max_episode_steps": TRAIN_EPISODE_STEPS, "kwargs": task_kwargs(case)}
        for case, task_id in TASK_IDS.items()
    },
}

for _id, _reg in _REGISTRATIONS.items():
    if _id not in gym.registry:
        gym.register(
            id=_id,
            entry_point="rl.env:make_registered",
            vector_entry_point="rl.vector_env:StewartPIDVectorEnv",
            reward_threshold=SOLVED_RETURNS[_id],
            **_reg,
        )

__all__ = ["ENV_ID", "TASK_IDS", "REGISTERED_IDS", "PID_RETURNS", "SOLVED_RETURNS"]
