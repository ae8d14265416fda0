"""Uniform experience replay for Box observations and actions."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch


class ReplayBatch(NamedTuple):
    """A minibatch of transitions as tensors on the learner's device."""

    observations: torch.Tensor  # (B, obs_dim)
    actions: torch.Tensor  # (B, act_dim), in [-1, 1]
    rewards: torch.Tensor  # (B, 1)
    next_observations: torch.Tensor  # (B, obs_dim)
    terminated: torch.Tensor  # (B, 1), 1.0 where the next state is terminal (no bootstrap)


class ReplayBuffer:
    """Ring buffer of (s, a, r, s', terminated) with uniform sampling.

    Storage is float32 NumPy; memory for ``capacity`` transitions is reserved up front
    but only touched pages are committed by the OS, and only the filled part is saved
    in a checkpoint. Truncation by a time limit is not termination: such transitions
    are stored with ``terminated = 0`` so the critic keeps bootstrapping through them.
    """

    def __init__(self, capacity: int, obs_dim: int, act_dim: int) -> None:
        if capacity < 1:
            raise ValueError(f"replay capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.observations = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.actions = np.zeros((capacity, act_dim), dtype=np.float32)
        self.rewards = np.zeros((capacity, 1), dtype=np.float32)
        self.next_observations = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.terminated = np.zeros((capacity, 1), dtype=np.float32)
        self.position = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(
        self,
        observation: np.ndarray,
        action: np.ndarray,
        reward: float,
        next_observation: np.ndarray,
        terminated: bool,
    ) -> None:
        i = self.position
        self.observations[i] = observation
        self.actions[i] = action
        self.rewards[i, 0] = reward
        self.next_observations[i] = next_observation
        self.terminated[i, 0] = float(terminated)
        self.position = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(
        self, batch_size: int, rng: np.random.Generator, device: torch.device | str = "cpu"
    ) -> ReplayBatch:
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = rng.integers(0, self.size, size=batch_size)

        def t(a: np.ndarray) -> torch.Tensor:
            return torch.as_tensor(a[idx], device=device)

        return ReplayBatch(
            t(self.observations),
            t(self.actions),
            t(self.rewards),
            t(self.next_observations),
            t(self.terminated),
        )

    def state_dict(self) -> dict[str, Any]:
        n = self.size
        return {
            "capacity": self.capacity,
            "position": self.position,
            "size": n,
            "observations": torch.from_numpy(self.observations[:n].copy()),
            "actions": torch.from_numpy(self.actions[:n].copy()),
            "rewards": torch.from_numpy(self.rewards[:n].copy()),
            "next_observations": torch.from_numpy(self.next_observations[:n].copy()),
            "terminated": torch.from_numpy(self.terminated[:n].copy()),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if int(state["capacity"]) != self.capacity:
            raise ValueError(
                f"replay buffer in checkpoint has capacity {state['capacity']}, "
                f"this run has {self.capacity}"
            )
        n = int(state["size"])
        for name in ("observations", "actions", "rewards", "next_observations", "terminated"):
            values = state[name].numpy()
            target = getattr(self, name)
            if values.shape != (n, target.shape[1]):
                raise ValueError(
                    f"replay field {name!r} has shape {values.shape}, expected {(n, target.shape[1])}"
                )
            target[:n] = values
        self.size = n
        self.position = int(state["position"])
