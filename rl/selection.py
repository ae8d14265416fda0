"""How a policy snapshot and a set of fixed gains are chosen, and on what.

Two rules, both kept so a report can say which one it used:

``validation`` (the honest one)
    Score = the mean, over the validation trajectories (seeded sums of sines around the
    case, :func:`stewart_pin.trajectories.sine_family`, disjoint from every trajectory a
    result is reported on), of the worst-cylinder reduction of the maximum error (t >= the
    motion start, on the 1 ms record grid as the test metric by default:
    ``ValidationSet.grid``) against the paper's PID (8000, 0.1, 0.1) on the same
    trajectory. The
    policy snapshot and the fixed gains with the largest score are selected.

``training-trajectory`` (selection on the test set)
    Score = the worst-cylinder reduction on the paper's trajectory of the case, which is
    also the trajectory the result is reported on. This is how the single-seed policies
    shipped before the multi-seed study were chosen; it is kept to reproduce them and is
    named in every report that uses it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from stewart_pin.trajectories import SineFamily, Trajectory, sine_family

SELECTION_RULES: dict[str, str] = {
    "validation": (
        "validation: largest mean over the validation trajectories of the worst-cylinder "
        "reduction of max |e| (t >= motion start) vs PID (8000, 0.1, 0.1) on each"
    ),
    "training-trajectory": (
        "training-trajectory: largest worst-cylinder reduction of max |e| on the case's own "
        "(paper, = test) trajectory -- selection on the test set"
    ),
}


@dataclass(frozen=True)
class ValidationSet:
    """The validation trajectories of a case: ``sine_family(case, seed, family)`` per seed."""

    seeds: tuple[int, ...] = (1000, 1001, 1002)
    """Seeds of the validation trajectories (keep them disjoint from held-out sets' seeds)."""
    family: SineFamily = SineFamily()
    """The family the validation trajectories are drawn from."""
    grid: Literal["record", "agent-step"] = "record"
    """Where the validation errors are sampled: ``"record"``, the simulator's 1 ms record
    grid, as the test metric and the bar are (a motion-start spike between two agent
    samples counts); ``"agent-step"``: the 0.02 s agent samples only, which miss such a
    spike and can rank a policy that spikes above one that does not (cheaper: the
    validation rollouts then run as one vector env)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "seeds", tuple(int(s) for s in self.seeds))
        if not self.seeds:
            raise ValueError("ValidationSet.seeds must name at least one seed")
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"ValidationSet.seeds = {self.seeds} has duplicates")
        if self.grid not in ("record", "agent-step"):
            raise ValueError(f"ValidationSet.grid = {self.grid!r} must be 'record' or 'agent-step'")

    def trajectories(self, case: int, duration_s: float = 20.0) -> list[Trajectory]:
        return [
            sine_family(case, s, self.family, duration_s, name=f"case {case} validation {s}")
            for s in self.seeds
        ]


def worst_reduction(max_abs_error_m: np.ndarray, pid_max_abs_error_m: np.ndarray) -> float:
    """min_i (1 - e_i / e_pid,i): the worst cylinder's reduction (-inf for a failed run)."""
    err = np.asarray(max_abs_error_m, dtype=float)
    if not np.all(np.isfinite(err)):
        return -np.inf
    return float(np.min(1.0 - err / np.asarray(pid_max_abs_error_m, dtype=float)))


def validation_score(errors_m: Sequence[np.ndarray], pid_errors_m: Sequence[np.ndarray]) -> float:
    """The ``validation`` rule's score: the mean over trajectories of :func:`worst_reduction`."""
    if len(errors_m) != len(pid_errors_m) or not errors_m:
        raise ValueError(
            f"need one PID error per trajectory, got {len(errors_m)} and {len(pid_errors_m)}"
        )
    return float(
        np.mean([worst_reduction(e, p) for e, p in zip(errors_m, pid_errors_m, strict=True)])
    )
