"""Experience replay for Box observations and actions: uniform, and proportional
prioritised replay over a sum tree."""

from __future__ import annotations

import math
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
        return self.gather(rng.integers(0, self.size, size=batch_size), device)

    def gather(self, idx: np.ndarray, device: torch.device | str = "cpu") -> ReplayBatch:
        """The transitions at ``idx`` as a batch on ``device``."""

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


class SumTree:
    """Binary sum tree over ``capacity`` non-negative leaf values: O(log n) update and
    inverse-CDF lookup, vectorised over a batch of queries.

    Leaves live at ``tree[size:size + capacity]`` (``size`` the next power of two); every
    inner node holds the sum of its two children, so ``tree[1]`` is the total.
    """

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"sum-tree capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.size = 1 << max(0, (self.capacity - 1).bit_length())
        self.tree = np.zeros(2 * self.size, dtype=np.float64)

    @property
    def total(self) -> float:
        return float(self.tree[1])

    def leaves(self, n: int | None = None) -> np.ndarray:
        """The first ``n`` leaf values (all if None), a view."""
        return self.tree[self.size : self.size + (self.capacity if n is None else n)]

    def set(self, index: np.ndarray, value: np.ndarray) -> None:
        """Leaf ``index[k]`` := ``value[k]`` (the last write wins for repeated indices),
        then every ancestor recomputed from its children."""
        index = np.asarray(index, dtype=np.int64).reshape(-1)
        value = np.asarray(value, dtype=np.float64).reshape(-1)
        if index.size and (index.min() < 0 or index.max() >= self.capacity):
            raise IndexError(f"sum-tree leaf index outside [0, {self.capacity})")
        if value.size and not (np.all(np.isfinite(value)) and value.min() >= 0):
            raise ValueError("sum-tree values must be finite and >= 0")
        if index.size == 0:
            return
        self.tree[index + self.size] = value
        node = (index + self.size) >> 1  # leaves share one depth: so do their ancestors
        for _ in range(self.size.bit_length() - 1):  # a repeated node gets the same sum twice
            self.tree[node] = self.tree[2 * node] + self.tree[2 * node + 1]
            node >>= 1

    def find(self, prefix: np.ndarray) -> np.ndarray:
        """For each ``prefix`` in [0, total): the leaf i with cumsum[i-1] <= prefix <
        cumsum[i] (zero leaves are never returned while the total is positive)."""
        prefix = np.array(prefix, dtype=np.float64).reshape(-1)
        node = np.ones(prefix.shape, dtype=np.int64)
        for _ in range(self.size.bit_length() - 1):  # the tree's depth
            left = 2 * node
            left_sum = self.tree[left]
            go_right = prefix >= left_sum
            prefix = np.where(go_right, prefix - left_sum, prefix)
            node = np.where(go_right, left + 1, left)
        leaf = node - self.size
        # rounding of the inner sums can end on a zero leaf (or the padding past
        # capacity): step back to the last positive leaf before it (or the first one)
        bad = self.tree[node] <= 0
        if np.any(bad):
            positive = np.flatnonzero(self.leaves() > 0)
            if positive.size == 0:
                raise ValueError("cannot sample from a sum tree whose leaves are all zero")
            at = np.searchsorted(positive, leaf[bad], side="right") - 1
            leaf[bad] = positive[np.clip(at, 0, positive.size - 1)]
        return leaf


class PrioritizedReplayBuffer(ReplayBuffer):
    """Proportional prioritised replay (Schaul et al. 2016) over the uniform ring buffer.

    Transition i is sampled with probability P(i) = p_i^alpha / sum_k p_k^alpha, where p_i
    is its last absolute TD error plus ``eps`` (a new transition gets the largest priority
    seen so far, so every one is replayed at least about once). The minibatch is
    stratified: one draw from each of ``batch_size`` equal slices of the total. Each
    sample carries the importance-sampling weight w_i = (n P(i))^-beta / max_j w_j, which
    undoes the bias in expectation as beta goes to 1 (the learner anneals it).
    """

    def __init__(
        self, capacity: int, obs_dim: int, act_dim: int, alpha: float, eps: float = 1e-6
    ) -> None:
        super().__init__(capacity, obs_dim, act_dim)
        if not (0.0 <= alpha <= 1.0):
            raise ValueError(f"priority alpha must be in [0, 1], got {alpha}")
        if not (eps > 0.0 and math.isfinite(eps)):
            raise ValueError(f"priority eps must be finite and > 0, got {eps}")
        self.alpha, self.eps = float(alpha), float(eps)
        self.tree = SumTree(capacity)
        self.max_priority = 1.0  # the largest p_i (before the power alpha) seen so far

    def add(
        self,
        observation: np.ndarray,
        action: np.ndarray,
        reward: float,
        next_observation: np.ndarray,
        terminated: bool,
    ) -> None:
        i = self.position
        super().add(observation, action, reward, next_observation, terminated)
        self.tree.set(np.array([i]), np.array([self.max_priority**self.alpha]))

    def sample_prioritized(
        self,
        batch_size: int,
        rng: np.random.Generator,
        beta: float,
        device: torch.device | str = "cpu",
    ) -> tuple[ReplayBatch, np.ndarray, torch.Tensor]:
        """(batch, leaf indices, importance weights of shape (B, 1) on ``device``)."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        total = self.tree.total
        edges = (np.arange(batch_size) + rng.random(batch_size)) * (total / batch_size)
        idx = self.tree.find(np.minimum(edges, np.nextafter(total, 0.0)))
        probability = self.tree.leaves()[idx] / total
        weights = (self.size * probability) ** (-beta)
        weights /= weights.max()
        w = torch.as_tensor(weights.astype(np.float32).reshape(-1, 1), device=device)
        return self.gather(idx, device), idx, w

    def update_priorities(self, idx: np.ndarray, td_abs: np.ndarray) -> None:
        """p_i := |TD error_i| + eps for the sampled leaves."""
        td_abs = np.asarray(td_abs, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(td_abs)):
            raise ValueError("non-finite TD error: the critic has diverged")
        priority = np.abs(td_abs) + self.eps
        self.max_priority = max(self.max_priority, float(priority.max()))
        self.tree.set(idx, priority**self.alpha)

    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state["priorities"] = torch.from_numpy(self.tree.leaves(self.size).copy())
        state["max_priority"] = self.max_priority
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if "priorities" not in state:
            raise ValueError(
                "the checkpoint's replay buffer has no priorities (it was saved "
                "without prioritized replay)"
            )
        super().load_state_dict(state)
        priorities = state["priorities"].numpy().astype(np.float64)
        if priorities.shape != (self.size,):
            raise ValueError(
                f"replay priorities have shape {priorities.shape}, expected {(self.size,)}"
            )
        self.tree = SumTree(self.capacity)
        self.tree.set(np.arange(self.size), priorities)
        self.max_priority = float(state["max_priority"])
