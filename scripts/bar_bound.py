"""ORACLE bound on the 20 % bar: gain schedules optimised ON THE TEST TRAJECTORY.

**Not a controller and not a selection.** Every number this script prints is the best
worst-cylinder reduction that a search *looking at the test trajectory* found in a class
of gain schedules; it answers "can any schedule in the box meet the bar, and how?", and
must never be reported as a result of a method (that would be selection on the test set).

The bar (issue 10): every cylinder's max |e_i| over t >= the motion start (5 s) at least
20 % below the paper's PID (8000, 0.1, 0.1) on the case's paper trajectory. Measured as
``stewart-pin train``'s evaluations do: the env of ``rl.train.make_env(Args(case=N),
evaluation=True)`` (the agent from 4 s, the simulator recording every 1 ms), the PID
baseline of :func:`rl.rollout.pid_baseline_max_abs_error_m`, per-cylinder max |e| from the
recording (:meth:`~stewart_pin.recording.Recording.signed_peak_error_m`, what
:meth:`rl.rollout.Rollout.max_abs_error_m` returns) and
:func:`rl.selection.worst_reduction`. The gains live in the agent's box (``GainBox``: kp
5000-11000, ki 0-800, kd 0-400), one (kp, ki, kd) per cylinder, held over each 0.02 s agent
step, set through the env's own action mapping (:func:`rl.env.action_from_gains`).

Classes of schedules (piecewise constant in time, each piece 18 gains; breaks in agent
steps after the motion start):

``constant``
    one piece from the agent's start (18 parameters): the best per-cylinder fixed gains;
``motion-start``
    [4 s, 5 s), then one piece per agent step for the first ``--steps`` steps after the
    motion start, then constant to the end (18 x (steps + 2) parameters): what a
    state-dependent agent can express where cylinder 5's spike is decided;
``causal``
    as ``motion-start`` but the first piece lasts to the end of the first agent step
    after the motion start ([4 s, 5.02 s), then ``--steps`` single steps, then constant):
    the agent's observation (displacements, errors, integrals, currents; no clock, no
    reference) at 5.00 s is still the hold's, so a state-dependent policy cannot change its
    gains at the motion start itself, only from the first step on which the error moves;
``causal-1``
    ``causal`` with one single step: [4 s, 5.02 s), [5.02 s, 5.04 s), then constant (54
    parameters): can one reaction step do it?
``causal-0``
    hold gains and final gains only: [4 s, 5.02 s), then constant (36 parameters): the
    switch from the one to the other at the first reaction step is the only transient;
``causal-0-hold``
    ``causal-0`` with the hold split at 4.02 s and 4.5 s (72 parameters): the take-over
    from the warm-up PID at 4 s eased (with ``--from-s 4`` its transient is measured);
``rich``
    ``causal`` with more pieces: [4 s, 5.02 s), single agent steps to 5.16 s, then pieces
    to 5.3 s, 6 s and 9 s, then constant (18 x 12 parameters).

The objective is maximised with CMA-ES (the ``cma`` package, ``pip install
stewart-pin[oracle]``; seeded; bounds = the box in the env's normalised action
coordinates), each class warm-started from the previous class's optimum. An evaluation
simulates 4 s to ``--until-s`` (shorter than the trajectory to save CPU); the optimum of
each class is then re-simulated over the whole trajectory by :func:`rl.rollout.rollout`
(an independent code path) and both values are reported: they agree when no cylinder's
maximum lies after ``--until-s``.

Run (one case, all classes, ~10-15 CPU-min per case on a free core):
``PYTHONPATH=. nice -n 10 python scripts/bar_bound.py --case 1 --out rl/policies/study``.
The markdown table, JSON and figure for both cases are written by each run (a run merges
its case into the existing JSON).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rl.env import AGENT_STEP_S, StewartPIDEnv, action_from_gains, gains_from_action
from rl.rollout import pid_baseline_max_abs_error_m, rollout
from rl.selection import worst_reduction

BAR = 0.20
FROM_S: float | None = None
"""Start of the metric's window, s (None: the motion start, the bar's definition).
``--from-s 4`` measures from the agent's start instead (the hold included)."""


def from_s_of(env: StewartPIDEnv) -> float:
    return env.trajectory.motion_start_s if FROM_S is None else FROM_S


ORACLE = "ORACLE (optimised on the test trajectory; an upper-bound probe, not a controller)"


@dataclass(frozen=True)
class ScheduleClass:
    """Piecewise-constant schedules: pieces start at the agent start and at ``breaks_s``."""

    name: str
    breaks_s: tuple[float, ...]
    """Starts of the pieces after the first (which starts at the agent start), s."""

    @property
    def pieces(self) -> int:
        return 1 + len(self.breaks_s)

    @property
    def dim(self) -> int:
        return 18 * self.pieces


def schedule_classes(motion_start_s: float, steps: int = 3) -> dict[str, ScheduleClass]:
    """The three classes of the module docstring for a trajectory starting at ``motion_start_s``."""
    dt = AGENT_STEP_S

    def at(k: float) -> float:
        return round(motion_start_s + k * dt, 9)

    rich = (*(at(k) for k in range(1, 9)), at(15), at(50), at(200))
    return {
        "constant": ScheduleClass("constant", ()),
        "motion-start": ScheduleClass("motion-start", tuple(at(k) for k in range(steps + 1))),
        "causal": ScheduleClass("causal", tuple(at(k) for k in range(1, steps + 2))),
        "causal-1": ScheduleClass("causal-1", (at(1), at(2))),
        "causal-0": ScheduleClass("causal-0", (at(1),)),
        "causal-0-hold": ScheduleClass(
            "causal-0-hold", (round(motion_start_s - 1 + dt, 9), motion_start_s - 0.5, at(1))
        ),
        "rich": ScheduleClass("rich", tuple(round(b, 9) for b in rich)),
    }


@dataclass
class Schedule:
    """A member of a :class:`ScheduleClass`: normalised actions (pieces, 18) in [-1, 1]."""

    cls: ScheduleClass
    actions: np.ndarray

    def __post_init__(self) -> None:
        self.actions = np.clip(np.asarray(self.actions, float).reshape(self.cls.pieces, 18), -1, 1)

    def piece(self, t_s: float) -> int:
        """Index of the piece that holds over the agent step starting at ``t_s``."""
        return sum(1 for b in self.cls.breaks_s if t_s >= b - 1e-9)

    def act(self, t_s: float) -> np.ndarray:
        return self.actions[self.piece(t_s)].astype(np.float32)

    def gains(self, box: Any) -> list[dict[str, list[float]]]:
        """Per piece, the gains {kp, ki, kd} (six each) in the box's units."""
        out = []
        for a in self.actions:
            kp, ki, kd = gains_from_action(a.astype(np.float32), box)
            out.append({"kp": kp.tolist(), "ki": ki.tolist(), "kd": kd.tolist()})
        return out

    def to_dict(self, box: Any) -> dict[str, Any]:
        return {
            "class": self.cls.name,
            "piece_starts_s": ["agent_start", *self.cls.breaks_s],
            "actions": self.actions.tolist(),
            "gains": self.gains(box),
        }

    def refine(self, finer: ScheduleClass) -> Schedule:
        """The same schedule written in a class whose breaks include this one's."""
        missing = set(self.cls.breaks_s) - set(finer.breaks_s)
        if missing:
            raise ValueError(f"{finer.name} lacks the breaks {sorted(missing)}")
        first = min([*finer.breaks_s, math.inf])
        starts = [first - 1.0, *finer.breaks_s]  # any time inside each finer piece
        return Schedule(finer, np.stack([self.actions[self.piece(t)] for t in starts]))


def recorded_max_abs_error_m(sim: Any, from_s: float) -> np.ndarray:
    """Per cylinder, max |e| over the recorded samples at t >= ``from_s``: the numbers of
    ``sim.recording().max_abs_error_m(from_s)`` without building the whole Recording
    (whose Pinocchio closure check over ~400 poses costs more than the run itself). The
    same kernel (``sim_kernels.outputs``) and reference; ``test_bar_bound.py`` checks the
    two agree, and every reported optimum is re-measured through ``rl.rollout.rollout``."""
    from stewart_pin import sim_kernels

    t = np.concatenate(sim._buf.t)
    mask = t >= from_s - 1e-12
    if not mask.any():
        raise ValueError(f"no samples at t >= {from_s} s (the run ends at {t[-1]} s)")
    states = np.ascontiguousarray(np.concatenate(sim._buf.state)[mask])
    currents = np.ascontiguousarray(np.concatenate(sim._buf.current)[mask])
    dl = sim_kernels.outputs(states, currents, sim._pk, sim._base, sim._plat, sim._leg0)[0]
    return np.abs(sim.trajectory.delta_l(t[mask]) - dl).max(axis=0)


def window_max_abs_error_m(env: StewartPIDEnv, schedule: Schedule, until_s: float) -> np.ndarray:
    """Per cylinder, max |e| over [motion start, ``until_s``] under ``schedule`` (inf: the run
    left the stroke or failed), from the simulator's 1 ms record (:func:`recorded_max_abs_error_m`).

    The env's own reset (its simulator at the agent start) and action mapping
    (``gains_from_action`` of the float32 actions ``env.step`` would get), stepping its
    simulator directly: ``env.step`` adds only the observation and reward, which the
    metric does not use (~40 % of the CPU). The stroke test is the env's (limits widened by
    its tolerance). :func:`full_rollout_max_abs_error_m` is the ``env.step`` path.
    """
    from stewart_pin.simulator import SimulationError

    env.reset(seed=0)
    sim = env.simulator
    assert sim is not None
    gains = [gains_from_action(a.astype(np.float32), env.gain_box) for a in schedule.actions]
    lo, hi = env.stroke_limits_m
    tol = env.stroke_tolerance_m
    until_s = min(until_s, env.trajectory.duration_s)
    while sim.t_s < until_s - 1e-9:
        try:
            sim.step(*gains[schedule.piece(sim.t_s)])
        except SimulationError:
            return np.full(6, np.inf)
        dl = sim.delta_l_m
        if np.any((dl < lo - tol) | (dl > hi + tol)):
            return np.full(6, np.inf)
    return recorded_max_abs_error_m(sim, from_s_of(env))


def full_rollout_max_abs_error_m(env: StewartPIDEnv, schedule: Schedule) -> tuple[np.ndarray, Any]:
    """The independent check: :func:`rl.rollout.rollout` over the whole trajectory."""

    def act(_obs: np.ndarray) -> np.ndarray:
        assert env.simulator is not None
        return schedule.act(env.simulator.t_s)

    ro = rollout(env, act)
    err = np.full(6, np.inf) if ro.terminated else ro.max_abs_error_m(from_s_of(env))
    return err, ro


@dataclass
class ClassResult:
    schedule: Schedule
    reduction: float
    """Worst-cylinder reduction over the search window (what the optimiser saw)."""
    reductions: np.ndarray
    evaluations: int
    cpu_s: float
    history: list[float]


def optimise(
    env: StewartPIDEnv,
    pid_m: np.ndarray,
    cls: ScheduleClass,
    x0: Schedule,
    until_s: float,
    budget: int,
    sigma0: float,
    seed: int,
    progress: Callable[[str], object] | None = None,
    popsize: int | None = None,
    fix_last_piece: bool = False,
) -> ClassResult:
    """Maximise the worst-cylinder reduction over ``cls`` by CMA-ES from ``x0``.

    Stops after ``budget`` evaluations (rounded up to a whole generation) or when CMA-ES
    converges. ``x0`` itself is evaluated first, so the result is never worse than it.
    ``fix_last_piece``: search only the pieces before the last one, which keeps ``x0``'s
    gains (the schedule's transient on top of fixed final gains; with a search window
    that ends before the final gains' maxima, a cheap first stage).
    """
    import cma

    t0 = time.process_time()
    best: dict[str, Any] = {}
    history: list[float] = []

    tail = x0.actions[-1:] if fix_last_piece else x0.actions[:0]
    free = x0.actions[: len(x0.actions) - len(tail)]
    if free.size == 0:
        raise ValueError(f"{cls.name} has one piece: nothing to search with fix_last_piece")

    def f(x: np.ndarray) -> float:
        sch = Schedule(cls, np.concatenate([np.reshape(x, (-1, 18)), tail]))
        err = window_max_abs_error_m(env, sch, until_s)
        red = worst_reduction(err, pid_m)
        history.append(red)
        if not best or red > best["red"]:
            best.update(red=red, sch=sch, reds=1.0 - err / pid_m)
        return -red if np.isfinite(red) else 10.0

    f(free.ravel())
    es = cma.CMAEvolutionStrategy(
        free.ravel(),
        sigma0,
        {
            "bounds": [-1.0, 1.0],
            "seed": seed,
            "maxfevals": budget,
            "verbose": -9,
            "CMA_diagonal": free.size > 40,  # separable CMA learns faster where n is large
            **({} if popsize is None else {"popsize": popsize}),
        },
    )
    while not es.stop():
        xs = es.ask()
        es.tell(xs, [f(np.asarray(x)) for x in xs])
        if progress is not None:
            progress(
                f"{cls.name}: {len(history)} evaluations, best worst-cylinder reduction "
                f"{best['red']:+.2%} ({time.process_time() - t0:.0f} CPU-s)"
            )
    return ClassResult(
        best["sch"], best["red"], best["reds"], len(history), time.process_time() - t0, history
    )


def peak_times_s(recording: Any, from_s: float) -> np.ndarray:
    mask = recording.window(from_s)
    return recording.t_s[mask][np.abs(recording.error_m[mask]).argmax(axis=0)]


def flatten_cylinders(schedule: Schedule, cylinders: Sequence[int]) -> Schedule:
    """``schedule`` with the given cylinders' (0-based) gains held at their last piece's."""
    a = schedule.actions.copy()
    for c in cylinders:
        for g in range(3):
            a[:, 6 * g + c] = a[-1, 6 * g + c]
    return Schedule(schedule.cls, a)


def flatten_gains(schedule: Schedule, gains: Sequence[int]) -> Schedule:
    """``schedule`` with the given gains (0 kp, 1 ki, 2 kd) of every cylinder held at their
    last piece's."""
    a = schedule.actions.copy()
    for g in gains:
        a[:, 6 * g : 6 * g + 6] = a[-1, 6 * g : 6 * g + 6]
    return Schedule(schedule.cls, a)


def with_cylinders(schedule: Schedule, cylinders: Sequence[int], action: np.ndarray) -> Schedule:
    """``schedule`` with the given cylinders' (0-based) gains replaced by those of the
    normalised 18-action ``action`` in every piece."""
    a = schedule.actions.copy()
    for c in cylinders:
        for g in range(3):
            a[:, 6 * g + c] = action[6 * g + c]
    return Schedule(schedule.cls, a)


def mechanism(
    env: StewartPIDEnv, pid_m: np.ndarray, schedule: Schedule, cylinder: int
) -> dict[str, float]:
    """Whose gains cut ``cylinder``'s (0-based) error: its reduction (whole trajectory) under
    ablations of the schedule.

    ``own only``: only that cylinder keeps its schedule, the other five run the paper's
    PID (the warm-up gains) throughout; ``others only``: the reverse. ``own schedule,
    others constant`` / ``others' schedules, own constant``: the time variation of one side
    removed (those cylinders hold their last piece's gains); ``all constant``: every
    cylinder at its last piece's gains (the class's constant member).
    """
    others = [c for c in range(6) if c != cylinder]
    kp, ki, kd = env.warmup_gains
    pid = action_from_gains(kp, ki, kd, env.gain_box)
    variants = {
        "full schedule": schedule,
        "own only (others PID)": with_cylinders(schedule, others, pid),
        "others only (own PID)": with_cylinders(schedule, [cylinder], pid),
    }
    if schedule.cls.pieces > 1:
        variants.update(
            {
                "own schedule, others constant": flatten_cylinders(schedule, others),
                "others' schedules, own constant": flatten_cylinders(schedule, [cylinder]),
                "all constant": flatten_cylinders(schedule, range(6)),
                **{
                    f"only {gain} varies": flatten_gains(schedule, [k for k in range(3) if k != g])
                    for g, gain in enumerate(("kp", "ki", "kd"))
                },
            }
        )
    out = {}
    for name, sch in variants.items():
        err = window_max_abs_error_m(env, sch, env.trajectory.duration_s)
        out[name] = float(1.0 - err[cylinder] / pid_m[cylinder])
    return out


def analyse(
    env: StewartPIDEnv, pid_m: np.ndarray, schedule: Schedule, search_worst: float
) -> dict[str, Any]:
    """The optimum re-measured over the whole trajectory through ``rl.rollout.rollout``,
    its limiting cylinder, peak times and the ablations of :func:`mechanism`."""
    full_err, ro = full_rollout_max_abs_error_m(env, schedule)
    full_red = 1.0 - full_err / pid_m
    full_worst = worst_reduction(full_err, pid_m)
    limiting = int(np.argmin(full_red))
    return {
        "worst_reduction": full_worst,
        "reductions": full_red.tolist(),
        "full_window_same": bool(abs(full_worst - search_worst) < 1e-12),
        "meets_bar": bool(full_worst >= BAR),
        "limiting_cylinder": limiting + 1,
        "peak_t_s": peak_times_s(ro.recording, from_s_of(env)).tolist(),
        "mechanism": {
            str(c + 1): mechanism(env, pid_m, schedule, c) for c in sorted({limiting, 4})
        },
        "schedule": schedule.to_dict(env.gain_box),
    }


def robustness(
    env: StewartPIDEnv,
    pid_m: np.ndarray,
    schedule: Schedule,
    sigmas: Sequence[float] = (0.02, 0.05, 0.1, 0.2),
    n: int = 12,
    seed: int = 0,
) -> dict[str, Any]:
    """How precisely must a policy hit the schedule's transient? Per sigma, the worst-cylinder
    reductions (whole trajectory) of ``n`` copies whose pieces before the last are perturbed
    by N(0, sigma^2) in the normalised action coordinates (1 = half the box), clipped to
    the box, and the fraction of them that meets the bar."""
    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {}
    for sigma in sigmas:
        reds = []
        for _ in range(n):
            a = schedule.actions.copy()
            a[:-1] += rng.normal(0.0, sigma, a[:-1].shape)
            err = window_max_abs_error_m(env, Schedule(schedule.cls, a), env.trajectory.duration_s)
            reds.append(worst_reduction(err, pid_m))
        r = np.array(reds)
        out[str(sigma)] = {
            "median": float(np.median(r)),
            "min": float(r.min()),
            "max": float(r.max()),
            "meets_bar": float(np.mean(r >= BAR)),
        }
    return out


def schedule_from_dict(d: dict[str, Any]) -> Schedule:
    return Schedule(
        ScheduleClass(d["class"], tuple(d["piece_starts_s"][1:])), np.asarray(d["actions"])
    )


def make_case_env(case: int, duration_s: float | None = None) -> StewartPIDEnv:
    from rl.train import Args, make_env

    args = Args(case=case) if duration_s is None else Args(case=case, duration_s=duration_s)
    return make_env(args, evaluation=True)


def run_case(
    case: int,
    classes: Sequence[str],
    budgets: Sequence[int],
    until_s: float,
    steps: int,
    seed: int,
    sigma0: float,
    env: StewartPIDEnv | None = None,
    progress: Callable[[str], object] | None = None,
    on_class: Callable[[dict[str, Any]], object] | None = None,
    popsize: int | None = None,
    start: Schedule | None = None,
    previous: dict[str, Any] | None = None,
    fix_last_piece: bool = False,
) -> dict[str, Any]:
    """All requested classes for one case; the JSON-ready result (``on_class(result)``
    after each class, so a long run keeps what it has).

    The first class starts from ``start`` (default: the shipped, validation-selected best
    fixed gains of the case), each later one from the previous class's optimum. The
    classes of ``previous`` (an earlier result of the same case) are kept unless re-run.
    """
    env = env if env is not None else make_case_env(case)
    box, ms = env.gain_box, env.trajectory.motion_start_s
    pid_m = pid_baseline_max_abs_error_m(env, ms)
    pid_from = pid_baseline_max_abs_error_m(env, from_s_of(env))
    catalogue = schedule_classes(ms, steps)
    for name in classes:
        if name not in catalogue:
            raise ValueError(
                f"--classes: unknown class {name!r}; expected one of {list(catalogue)}"
            )
    # start: the validation-selected best fixed gains if shipped, else kp at the box top
    start_file = Path(__file__).resolve().parents[1] / f"rl/policies/case{case}/best_fixed.json"
    if start_file.exists():
        g = json.loads(start_file.read_text())
        a0 = action_from_gains(g["kp"], g["ki"], g["kd"], box)
    else:
        a0 = action_from_gains(box.kp[1], 0.0, 0.0, box)
    current = Schedule(catalogue["constant"], a0) if start is None else start
    start_name = f"start schedule ({current.cls.name})" if start else "best fixed gains"
    result: dict[str, Any] = {
        "case": case,
        "label": ORACLE,
        "pid_max_abs_error_m": pid_m.tolist(),
        "pid_peak_t_s": peak_times_s(_pid_recording(env), ms).tolist(),
        "search_until_s": until_s,
        "seed": seed,
        "classes": dict((previous or {}).get("classes", {})),
    }
    for name, budget in zip(classes, budgets, strict=True):
        cls = catalogue[name]
        x0 = current.refine(cls)
        res = optimise(
            env, pid_from, cls, x0, until_s, budget, sigma0, seed, progress, popsize, fix_last_piece
        )
        key = name if FROM_S is None else f"{name} (t >= {FROM_S:g} s)"
        result["classes"][key] = {
            "parameters": cls.dim,
            "from_s": from_s_of(env),
            "pid_max_abs_error_m": pid_from.tolist(),
            "search_until_s": until_s,
            "start": start_name,
            "fixed_last_piece": fix_last_piece,
            "evaluations": res.evaluations,
            "cpu_s": round(res.cpu_s, 1),
            "search_worst_reduction": res.reduction,
            "search_reductions": res.reductions.tolist(),
            **analyse(env, pid_from, res.schedule, res.reduction),
            "history_best": np.maximum.accumulate(res.history).tolist()[
                :: max(1, len(res.history) // 200)
            ],
        }
        limiting = result["classes"][key]["limiting_cylinder"] - 1
        full_worst = result["classes"][key]["worst_reduction"]
        current, start_name = res.schedule, f"{name} optimum"
        if on_class is not None:
            on_class(result)
        if progress is not None:
            progress(
                f"case {case} {name}: worst-cylinder reduction {full_worst:+.2%} over the whole "
                f"trajectory (search window {res.reduction:+.2%}), cylinder {limiting + 1} limits"
            )
    return result


def _pid_recording(env: StewartPIDEnv) -> Any:
    kp, ki, kd = env.warmup_gains
    sch = Schedule(ScheduleClass("constant", ()), action_from_gains(kp, ki, kd, env.gain_box))
    return full_rollout_max_abs_error_m(env, sch)[1].recording


def markdown(results: dict[str, Any]) -> str:
    lines = [
        "# Oracle bound on the 20 % bar (gain schedules optimised ON THE TEST TRAJECTORY)",
        "",
        "**Not a controller, not a selection**: each row is the best worst-cylinder reduction "
        "that CMA-ES found for a class of gain schedules while looking at the test trajectory "
        "(`scripts/bar_bound.py`). It says what a gain-scheduling policy in the box could reach "
        "at best (as far as the search found) and how; it is never a result of a method.",
        "",
        "Reduction = 1 - max|e_i| / max|e_i|(PID 8000, 0.1, 0.1) over t >= 5 s on the paper "
        "trajectory, measured as `stewart-pin train`'s evaluations (the env of "
        "`make_env(Args(case=N), evaluation=True)`, the 1 ms recording). Every value below is "
        "from the re-simulation of the optimum over the whole trajectory by `rl.rollout.rollout`.",
        "",
        "| case | class | parameters | evaluations | CPU-s | cyl 1 | cyl 2 | cyl 3 | cyl 4 | "
        "cyl 5 | cyl 6 | worst | bar | limiting |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for case in sorted(results, key=int):
        r = results[case]
        for name, c in r["classes"].items():
            reds = " | ".join(f"{100 * v:.1f}" for v in c["reductions"])
            lines.append(
                f"| {case} | {name} | {c['parameters']} | {c['evaluations']} | {c['cpu_s']:.0f} | "
                f"{reds} | **{100 * c['worst_reduction']:.1f}** | "
                f"{'met' if c['meets_bar'] else 'not met'} | cyl {c['limiting_cylinder']} |"
            )
    lines += [
        "",
        "Classes marked (t >= 4 s) measure max|e_i| from the agent's start (the hold "
        "included) against the PID over the same window: they show whether a schedule meets "
        "the bar by moving error into the hold, before the bar's window.",
        "",
        "Search window vs whole trajectory (the optimiser evaluated 4 s to the window's "
        "end; 'same': no cylinder's maximum lies after it; 'DIFFERENT': the final gains' "
        "later maxima decide, the window was a proxy, and the table above reports the "
        "whole-trajectory value):",
        "",
    ]
    for case in sorted(results, key=int):
        r = results[case]
        for name, c in r["classes"].items():
            legs = c.get("legs") or [c]
            lines.append(
                f"- case {case} {name}: window to {c.get('search_until_s', r['search_until_s'])} s "
                f"{100 * c['search_worst_reduction']:.3f} %, whole trajectory "
                f"{100 * c['worst_reduction']:.3f} % "
                f"({'same' if c['full_window_same'] else 'DIFFERENT'}); started from the "
                f"{c.get('start', '?')}, {'last piece fixed, ' if c.get('fixed_last_piece') else ''}"
                f"{len(legs)} leg(s) of {', '.join(str(leg['evaluations']) for leg in legs)} "
                "evaluations"
            )
    lines += [
        "",
        "Mechanism: a cylinder's reduction (whole trajectory) under ablations of the optimum "
        "(own only: only that cylinder keeps its optimised gains, the other five run the "
        "paper's PID; others only: the reverse; '... constant': that side's gains held at "
        "their last piece, i.e. its time variation removed):",
        "",
    ]
    for case in sorted(results, key=int):
        for name, c in results[case]["classes"].items():
            for cyl, mech in c["mechanism"].items():
                m = ", ".join(f"{k} {100 * v:+.1f} %" for k, v in mech.items())
                lines.append(f"- case {case} {name}, cylinder {cyl}: {m}")
    rob = [
        (case, name, c["robustness"])
        for case in sorted(results, key=int)
        for name, c in results[case]["classes"].items()
        if "robustness" in c
    ]
    if rob:
        lines += [
            "",
            "Precision a policy needs: the optimum's pieces before the last perturbed by "
            "N(0, sigma^2) in normalised action units (1 = half the box), whole-trajectory "
            "worst-cylinder reduction, median [min, max] and the share meeting the bar:",
            "",
            "| case | class | sigma | median | min | max | meets bar |",
            "|---|---|---|---|---|---|---|",
        ]
        for case, name, rb in rob:
            for sigma, v in rb.items():
                lines.append(
                    f"| {case} | {name} | {sigma} | {100 * v['median']:.1f} | "
                    f"{100 * v['min']:.1f} | {100 * v['max']:.1f} | {100 * v['meets_bar']:.0f} % |"
                )
    for case, name, c in (
        (k, n, v) for k in sorted(results, key=int) for n, v in results[k]["classes"].items()
    ):
        sch = c["schedule"]
        lines += [
            "",
            f"## Case {case}, class {name}: the optimum's gains per cylinder "
            f"(worst {100 * c['worst_reduction']:.1f} %)",
            "",
            "| piece from | gain | cyl 1 | cyl 2 | cyl 3 | cyl 4 | cyl 5 | cyl 6 |",
            "|---|---|---|---|---|---|---|---|",
        ]
        starts = ["agent start", *[f"{b:.2f} s" for b in sch["piece_starts_s"][1:]]]
        for s, g in zip(starts, sch["gains"], strict=True):
            for k in ("kp", "ki", "kd"):
                lines.append(f"| {s} | {k} | " + " | ".join(f"{v:.0f}" for v in g[k]) + " |")
    lines.append("")
    return "\n".join(lines)


def plot(results: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from stewart_pin.outputs import atomic_savefig

    # one column per case and class: the best one (ties on the worst cylinder, which the
    # final gains' late peaks decide, broken by cylinder 5), and the simplest causal one
    columns = []
    for case in sorted(results, key=int):
        r = results[case]
        best = max(
            r["classes"],
            key=lambda n: (
                round(r["classes"][n]["worst_reduction"], 4),
                r["classes"][n]["reductions"][4],
            ),
        )
        columns.append((case, best))
        if "causal-0" in r["classes"] and best != "causal-0":
            columns.append((case, "causal-0"))
        held = [n for n in r["classes"] if n.endswith("(t >= 4 s)")]
        if held:  # the best of those measured from the agent's start (the hold included)
            columns.append((case, max(held, key=lambda n: r["classes"][n]["worst_reduction"])))
    fig, axes = plt.subplots(
        4, len(columns), figsize=(5.5 * len(columns), 11), squeeze=False, sharex="col"
    )
    for j, (case, name) in enumerate(columns):
        r = results[case]
        c = r["classes"][name]
        env = make_case_env(int(case))
        sch = schedule_from_dict(c["schedule"])
        const = r["classes"].get("constant")
        _, ro = full_rollout_max_abs_error_m(env, sch)
        pid_rec = _pid_recording(env)
        lo, hi = (3.98, 5.4) if c.get("from_s", 5.0) < 5.0 else (4.9, 5.4)
        limiting = c["limiting_cylinder"] - 1
        for ax, rec, label, style in (
            (axes[0, j], pid_rec, "PID (8000, 0.1, 0.1)", "k-"),
            (axes[0, j], ro.recording, f"oracle {name}", "C3-"),
        ):
            m = (rec.t_s >= lo) & (rec.t_s <= hi)
            ax.plot(rec.t_s[m], 1e3 * rec.error_m[m, 4], style, label=label)
        if const is not None and name != "constant":
            csch = Schedule(ScheduleClass("constant", ()), np.asarray(const["schedule"]["actions"]))
            _, cro = full_rollout_max_abs_error_m(env, csch)
            m = (cro.recording.t_s >= lo) & (cro.recording.t_s <= hi)
            axes[0, j].plot(
                cro.recording.t_s[m],
                1e3 * cro.recording.error_m[m, 4],
                "C0--",
                label="oracle constant",
            )
        pid5 = c.get("pid_max_abs_error_m", r["pid_max_abs_error_m"])[4]
        for s in (1, -1):
            axes[0, j].axhline(s * 0.8e3 * pid5, color="0.6", lw=0.8, ls=":")
        axes[0, j].set_ylabel("cylinder 5 error (mm)")
        axes[0, j].set_title(
            f"case {case}: ORACLE (optimised on the test trajectory)\nclass {name}: worst "
            f"{100 * c['worst_reduction']:.1f} % (cyl {limiting + 1} limits)",
            fontsize=9,
        )
        axes[0, j].legend(fontsize=7)
        t = ro.t_s - AGENT_STEP_S  # gains held over the step ending at t_s
        m = (t >= lo - 1e-9) & (t <= hi)
        for ax, key, unit in (
            (axes[1, j], "kp", "mA/m"),
            (axes[2, j], "ki", "mA/(m s)"),
            (axes[3, j], "kd", "mA s/m"),
        ):
            for i in range(6):
                ax.step(
                    t[m],
                    getattr(ro, key)[m, i],
                    where="post",
                    label=f"cyl {i + 1}",
                    lw=2.0 if i == 4 else 1.0,
                )
            ax.set_ylabel(f"{key} ({unit})")
        axes[1, j].legend(fontsize=7, ncol=3)
        axes[3, j].set_xlabel("t (s)")
        for ax in axes[:, j]:
            ax.axvline(5.0, color="0.8", lw=0.8)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)


def _set_from_s(env: StewartPIDEnv, c: dict[str, Any]) -> np.ndarray:
    """Set :data:`FROM_S` for the stored class ``c``; the PID baseline over its window."""
    global FROM_S
    ms = env.trajectory.motion_start_s
    FROM_S = None if c.get("from_s", ms) == ms else float(c["from_s"])
    return pid_baseline_max_abs_error_m(env, from_s_of(env))


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", type=int, choices=(1, 2), required=True)
    p.add_argument("--classes", nargs="+", default=["constant", "motion-start"])
    p.add_argument(
        "--budgets",
        nargs="+",
        type=int,
        default=None,
        help="CMA-ES evaluations per class (default 300 for constant, 1200 else)",
    )
    p.add_argument(
        "--until-s",
        type=float,
        default=None,
        help="search window end, s (default 12.5 for case 1, 12 for case 2)",
    )
    p.add_argument("--steps", type=int, default=3, help="motion-start: single agent steps")
    p.add_argument("--sigma0", type=float, default=0.25)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument(
        "--start-from",
        default=None,
        help="start the first class from this class's optimum in --out's JSON (and keep "
        "that file's other classes of the case)",
    )
    p.add_argument(
        "--fix-last-piece",
        action="store_true",
        help="search only the pieces before the last, which keeps the start's gains",
    )
    p.add_argument(
        "--start-gains",
        default=None,
        help="a best_fixed.json-style file (kp, ki, kd) to start from instead of the shipped "
        "rl/policies/caseN/best_fixed.json",
    )
    p.add_argument(
        "--robustness",
        type=int,
        default=12,
        help="perturbed copies per sigma of each multi-piece optimum (0: skip)",
    )
    p.add_argument(
        "--from-s",
        type=float,
        default=None,
        help="start of the metric's window, s (default: the motion start, the bar's "
        "definition; 4: from the agent's start, the hold included); the classes are stored "
        "as 'NAME (t >= FROM s)'",
    )
    p.add_argument(
        "--reanalyse",
        action="store_true",
        help="no search: re-measure the optima in --out's JSON for --case (whole-trajectory "
        "rollouts, ablations) and rewrite the table and figure",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="directory for bar_bound.json / .md / .png (merged per case)",
    )
    args = p.parse_args(argv)
    budgets = args.budgets or [300 if c == "constant" else 1200 for c in args.classes]
    if len(budgets) != len(args.classes):
        p.error(f"--budgets: {len(budgets)} values for {len(args.classes)} classes")
    until = args.until_s if args.until_s is not None else {1: 12.5, 2: 12.0}[args.case]
    from tqdm import tqdm

    from stewart_pin.outputs import atomic_write_json, atomic_write_text

    path = None if args.out is None else args.out / "bar_bound.json"

    def save(res: dict[str, Any]) -> dict[str, Any]:
        if path is None:
            return {}
        path.parent.mkdir(parents=True, exist_ok=True)
        allres = json.loads(path.read_text()) if path.exists() else {}
        allres[str(args.case)] = res
        atomic_write_json(path, allres)
        atomic_write_text(path.with_suffix(".md"), markdown(allres))
        return allres

    global FROM_S
    FROM_S = args.from_s
    keys = [c if FROM_S is None else f"{c} (t >= {FROM_S:g} s)" for c in args.classes]
    allres = json.loads(path.read_text()) if path is not None and path.exists() else {}
    previous = allres.get(str(args.case))
    if args.reanalyse:
        if previous is None:
            p.error(f"--reanalyse: no case {args.case} in {path}")
        env = make_case_env(args.case)
        for c in previous["classes"].values():
            pid_m = _set_from_s(env, c)
            c.update(
                analyse(env, pid_m, schedule_from_dict(c["schedule"]), c["search_worst_reduction"])
            )
        res = previous
    else:
        start = None
        if args.start_gains is not None:
            g = json.loads(Path(args.start_gains).read_text())
            box = make_case_env(args.case).gain_box
            start = Schedule(
                ScheduleClass("constant", ()), action_from_gains(g["kp"], g["ki"], g["kd"], box)
            )
        if args.start_from is not None:
            if previous is None or args.start_from not in previous["classes"]:
                p.error(f"--start-from: no class {args.start_from!r} of case {args.case} in {path}")
            start = schedule_from_dict(previous["classes"][args.start_from]["schedule"])
        bar = tqdm(total=None, bar_format="{desc}", file=sys.stderr)
        res = run_case(
            args.case,
            args.classes,
            budgets,
            until,
            args.steps,
            args.seed,
            args.sigma0,
            progress=bar.set_description_str,
            on_class=save,
            start=start,
            previous=previous,
            fix_last_piece=args.fix_last_piece,
        )
        bar.close()
        if previous is not None and args.start_from == keys[0]:
            # a further leg of the same class's search: count every leg's evaluations
            old, new = previous["classes"][keys[0]], res["classes"][keys[0]]
            legs = old.get("legs") or [
                {k: old.get(k) for k in ("evaluations", "cpu_s", "search_until_s")}
            ]
            legs.append({k: new.get(k) for k in ("evaluations", "cpu_s", "search_until_s")})
            new["legs"] = legs
            new["evaluations"] = sum(int(leg["evaluations"]) for leg in legs)
            new["cpu_s"] = round(sum(float(leg["cpu_s"]) for leg in legs), 1)
            save(res)
    if args.robustness > 0:
        env = make_case_env(args.case)
        for name, c in res["classes"].items():
            if (args.reanalyse or name in keys) and len(c["schedule"]["actions"]) > 1:
                pid_m = _set_from_s(env, c)
                c["robustness"] = robustness(
                    env, pid_m, schedule_from_dict(c["schedule"]), n=args.robustness
                )
        save(res)
    print(f"case {args.case}: {ORACLE}")
    for name, c in res["classes"].items():
        if name not in keys and not args.reanalyse:
            continue
        print(
            f"  {name:13s} ({c['parameters']} parameters, {c['evaluations']} evaluations, "
            f"{c['cpu_s']:.0f} CPU-s): worst {c['worst_reduction']:+.2%} "
            f"[{', '.join(f'{v:+.1%}' for v in c['reductions'])}] cylinder "
            f"{c['limiting_cylinder']} limits; whole trajectory = search window: "
            f"{c['full_window_same']}; mechanism {c['mechanism']}"
        )
    if path is not None:
        plot(save(res), path.with_suffix(".png"))
        print(f"wrote {path}, bar_bound.md, bar_bound.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
