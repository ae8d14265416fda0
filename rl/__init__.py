"""Reinforcement learning layer: the ``StewartPID-v0`` Gymnasium env and a general DDPG.

Importing the package registers ``StewartPID-v0``; it does not import PyTorch (only
:mod:`rl.ddpg`, :mod:`rl.checkpoint` and the training commands do).
"""

from __future__ import annotations

import gymnasium as gym

from rl.env import ENV_ID

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="rl.env:StewartPIDEnv", max_episode_steps=1000)

__all__ = ["ENV_ID"]
