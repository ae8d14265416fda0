"""The honest baseline: the best fixed PID gains inside the agent's gain box, found by search.

Objective (lower is better): the worst ratio over the six cylinders of the maximum
absolute error (over the sinusoidal phase, t >= motion start) to that of the paper's PID
(8000, 0.1, 0.1) -- i.e. maximise the smallest per-cylinder reduction, the quantity the
bars are about. A run that fails or leaves the stroke scores +inf. Given several envs
(the validation trajectories of ``rl/selection.py``), the objective is the mean of that
worst ratio over them, i.e. one minus the ``validation`` rule's score, so the fixed gains
are selected by the same rule as the policies.

Search, in three stages, every candidate a full deterministic run of the env:

1. uniform gains on all six cylinders: kp on a grid of ``kp_points`` over the box with
   the paper's ki = kd = 0.1, the paper's PID itself, then the "separable" guess that gives each cylinder the kp
   that was best for its own error (the cylinders are coupled, so it is scored too);
2. at the best kp so found, uniform (ki, kd) on the grid ``ki_grid`` x ``kd_grid``, and
   again the separable pick per cylinder;
3. per-cylinder coordinate descent on kp, ki and kd (each gain of each cylinder in turn
   moved by +-step, steps halved when no move helps) until ``refine_evaluations`` runs
   are spent.

All evaluated candidates are returned with their scores, so the report can show how
flat or sharp the optimum is.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from rl.env import StewartPIDEnv
from rl.rollout import fixed_gains_rollout
from stewart_pin.validation import Range, require, validate

MAX_SEARCH_RUNS = 5000
"""Most rollouts of one search (per env): each is a whole deterministic run of the
trajectory, about a second on one core, so 5000 are already more than an hour
(the default search is 7 + 2 + 9 + 1 + 24 = 43). Refused before the first run."""


@dataclass(frozen=True)
class SearchConfig:
    """Budget and grids of :func:`best_fixed_gains`."""

    kp_points: int = 7
    """Stage 1: kp grid points over the box (5000 ... 11000 in steps of 1000 for 7)."""
    ki_grid: tuple[float, ...] = (0.1, 200.0, 800.0)
    """Stage 2: uniform ki values (mA/(m s))."""
    kd_grid: tuple[float, ...] = (0.1, 25.0, 100.0)
    """Stage 2: uniform kd values (mA s/m)."""
    refine_evaluations: int = 24
    """Stage 3: budget of per-cylinder coordinate-descent runs (0: skip)."""
    initial_steps: tuple[float, float, float] = (500.0, 200.0, 25.0)
    """Stage 3: first steps of kp, ki, kd."""

    RANGES: ClassVar[dict[str, Range]] = {
        "kp_points": Range(ge=1, le=MAX_SEARCH_RUNS),
        "ki_grid": Range(ge=0),
        "kd_grid": Range(ge=0),
        "refine_evaluations": Range(ge=0, le=MAX_SEARCH_RUNS),
        "initial_steps": Range(gt=0),
    }

    def __post_init__(self) -> None:
        validate(self, self.RANGES)
        runs = self.runs
        require(
            self,
            "kp_points",
            runs <= MAX_SEARCH_RUNS,
            f"such that the search's {runs} runs (kp_points + 2 + len(ki_grid) * len(kd_grid) "
            f"+ 1 + refine_evaluations) are at most {MAX_SEARCH_RUNS}",
        )

    @property
    def runs(self) -> int:
        """Most rollouts of the search per env (the grids, the paper's PID, the two
        separable picks and the refinement), known before the first is run."""
        return (
            self.kp_points + 2 + len(self.ki_grid) * len(self.kd_grid) + 1 + self.refine_evaluations
        )


@dataclass
class SearchResult:
    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    score: float
    max_abs_error_m: np.ndarray
    evaluations: list[dict] = field(default_factory=list)


def best_fixed_gains(
    env: StewartPIDEnv | Sequence[StewartPIDEnv],
    baseline_max_abs_error_m: np.ndarray | Sequence[np.ndarray],
    config: SearchConfig | None = None,
    progress: Callable[[str], object] | None = None,
) -> SearchResult:
    """Search fixed per-cylinder gains in ``env.gain_box`` (see the module docstring).

    ``env`` is one env with its PID errors ``baseline_max_abs_error_m`` (6,), or a
    sequence of envs with one (6,) baseline each; then every ``max_abs_error_m`` of the
    result and its evaluations is (n_envs, 6).
    """
    config = config or SearchConfig()
    several = not isinstance(env, StewartPIDEnv)
    if isinstance(env, StewartPIDEnv):
        envs = [env]
        bases = [np.asarray(baseline_max_abs_error_m, dtype=float)]
    else:
        envs = list(env)
        bases = [np.asarray(b, dtype=float) for b in baseline_max_abs_error_m]
    if len(envs) != len(bases) or not envs:
        raise ValueError(f"need one baseline per env, got {len(envs)} envs, {len(bases)} baselines")
    box = envs[0].gain_box
    evaluations: list[dict] = []
    # key -> (score, mean ratio to the baseline per cylinder, errors per env)
    cache: dict[tuple, tuple[float, np.ndarray, np.ndarray]] = {}

    def key_of(kp: ArrayLike, ki: ArrayLike, kd: ArrayLike) -> tuple:
        g = [np.broadcast_to(np.asarray(v, float), (6,)) for v in (kp, ki, kd)]
        return tuple(np.round(np.concatenate(g), 6))

    def cache_ratios(kp: ArrayLike, ki: ArrayLike, kd: ArrayLike) -> np.ndarray:
        return cache[key_of(kp, ki, kd)][1]

    def score(kp: ArrayLike, ki: ArrayLike, kd: ArrayLike) -> float:
        kp, ki, kd = (np.broadcast_to(np.asarray(g, float), (6,)).copy() for g in (kp, ki, kd))
        key = key_of(kp, ki, kd)
        if key in cache:
            return cache[key][0]
        errs = []
        for e in envs:
            ro = fixed_gains_rollout(e, kp, ki, kd)
            errs.append(
                np.full(6, np.inf)
                if ro.terminated
                else ro.max_abs_error_m(e.trajectory.motion_start_s)
            )
        ratios = np.array([err / base for err, base in zip(errs, bases, strict=True)])
        value = float(np.mean(np.max(ratios, axis=1)))
        err = np.array(errs) if several else errs[0]
        cache[key] = (value, ratios.mean(axis=0), err)
        evaluations.append(
            {
                "kp": kp.tolist(),
                "ki": ki.tolist(),
                "kd": kd.tolist(),
                "score": value,
                "max_abs_error_m": err.tolist(),
            }
        )
        if progress is not None:
            progress(f"search {len(evaluations)}: worst ratio {value:.4f}")
        return value

    # stage 1: uniform kp grid; then the separable guess (each cylinder's own best kp)
    kps = np.linspace(box.kp[0], box.kp[1], config.kp_points)
    ratios = []
    for kp in kps:
        score(kp, 0.1, 0.1)
        ratios.append(cache_ratios(np.full(6, kp), np.full(6, 0.1), np.full(6, 0.1)))
    candidates = [np.stack([np.full(6, kp), np.full(6, 0.1), np.full(6, 0.1)]) for kp in kps]
    # the paper's PID itself is a candidate: the best fixed gains are never worse than it
    candidates.append(np.stack([np.full(6, 8000.0), np.full(6, 0.1), np.full(6, 0.1)]))
    score(*candidates[-1])
    separable_kp = kps[np.argmin(np.array(ratios), axis=0)]
    candidates.append(np.stack([separable_kp, np.full(6, 0.1), np.full(6, 0.1)]))
    score(*candidates[-1])
    gains = min(candidates, key=lambda g: score(*g))
    # stage 2: uniform (ki, kd) grid at those kp; then again each cylinder's own best pair
    grid = [(ki, kd) for ki in config.ki_grid for kd in config.kd_grid]
    ratios = []
    candidates = [gains]
    for ki, kd in grid:
        trial = np.stack([gains[0], np.full(6, ki), np.full(6, kd)])
        score(*trial)
        candidates.append(trial)
        ratios.append(cache_ratios(*trial))
    pick = np.argmin(np.array(ratios), axis=0)
    separable = np.stack([gains[0], [grid[j][0] for j in pick], [grid[j][1] for j in pick]])
    score(*separable)
    candidates.append(separable)
    gains = min(candidates, key=lambda g: score(*g))
    current = score(*gains)
    # stage 3: per-cylinder coordinate descent
    steps = np.array(config.initial_steps, dtype=float)
    lows = np.array([box.kp[0], box.ki[0], box.kd[0]])
    highs = np.array([box.kp[1], box.ki[1], box.kd[1]])
    spent = 0
    while spent < config.refine_evaluations:
        improved = False
        for g in range(3):
            for cyl in range(6):
                for sign in (1.0, -1.0):
                    if spent >= config.refine_evaluations:
                        break
                    trial = gains.copy()
                    trial[g, cyl] = np.clip(trial[g, cyl] + sign * steps[g], lows[g], highs[g])
                    if trial[g, cyl] == gains[g, cyl]:
                        continue
                    spent += 1
                    s = score(*trial)
                    if s < current:
                        gains, current, improved = trial, s, True
                        break
        if not improved:
            steps /= 2.0
            if np.all(steps < np.array([50.0, 10.0, 1.0])):
                break
    value, _, err = cache[tuple(np.round(gains.ravel(), 6))]
    return SearchResult(gains[0], gains[1], gains[2], value, err, evaluations)
