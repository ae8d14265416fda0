"""``stewart-pin compare``: the paper's PID vs DDPG-PID comparison, with the best fixed gains,
and the controller ladder above them.

Writes to ``--out``: ``report.md`` (tables beside the paper's numbers, the verdict on
each bar and on the best fixed gains, the ladder), ``summary.json``, and figures: errors
over time under the three controllers, the agent's gains over time (the paper's Figs. 9 /
12), the per-cylinder reductions, the training reward curve (Fig. 13) from the policy's
training log, and ``ladder.png``. The shipped policy of the case is used unless
``--policy`` names another.

The ladder (:mod:`stewart_pin.controllers`): PID, best fixed gains, DDPG-PID, ``pid+ff``,
``pid+ff+load`` and ``pid+ff+load+preview`` (the paper's gains around the feedforward, the
same env otherwise; max |e| over t ≥ 5 s, t ≥ 6 s and t ≥ 4 s, the last with the hold
before the motion, where preview moves the pistons early), and DDPG-PID on top of ``pid+ff+load`` (the shipped ``rl/policies/case{N}-ff-load``
policy, or ``--ff-policy``; the row is left out, and the report says so, when there is
none).
"""

from __future__ import annotations

import csv
import json
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import tyro

from rl.search import SearchConfig
from stewart_pin.outputs import atomic_savefig
from stewart_pin.recording import HOLD_WINDOW_S

if TYPE_CHECKING:
    from rl.ddpg import DDPG
    from rl.env import StewartPIDEnv
    from rl.rollout import Rollout

POLICY_DIR = Path(__file__).resolve().parent / "policies"

PAPER = {
    1: {
        "pid": [-0.00020, 0.00030, -0.00045, -0.00024, 0.00005, -0.00027],
        "ddpg_pid": [-0.00016, 0.00023, -0.00032, -0.00019, 0.00004, -0.00021],
    },
    2: {
        "pid": [-0.00233, -0.00414, -0.00532, -0.00278, 0.00081, -0.00305],
        "ddpg_pid": [-0.00136, -0.00230, -0.00391, -0.00172, 0.00065, -0.00215],
    },
}
"""Maximum position error per cylinder (m) over the sinusoidal phase (Section 4.2)."""

PAPER_SIGNED_PEAKS_M = {
    2: {"pid": (0.0049, -0.0053), "ddpg_pid": (0.0050, -0.0039)},
}
"""Largest positive and negative error over all six cylinders, case 2 (Section 5, text
under Figure 16); the paper's table reports the negative peaks.  Not given for case 1."""

BARS = {"every_cylinder_min_reduction": 0.20, "case2_best_cylinder_reduction": 0.40}


@dataclass
class Args:
    """The paper's comparison for one case: PID (8000, 0.1, 0.1), DDPG-PID, best fixed gains."""

    case: int = 1
    """The paper's case: 1 or 2."""
    out: Path = Path("out/compare")
    """Output directory (report.md, summary.json, figures)."""
    policy: Path | None = None
    """Policy or checkpoint file (default: the shipped study's median-validation seed,
    rl/policies/case{case}/seedK/policy.pt, else rl/policies/case{case}/policy.pt)."""
    training_log: Path | None = None
    """progress.csv of the training run (default: beside the policy)."""
    fixed_gains: Literal["study", "search"] = "study"
    """'study': the best fixed gains the shipped multi-seed study selected on validation
    trajectories (rl/policies/caseN/best_fixed.json; no search here); 'search': search
    them now on this case's trajectory, which is also the one reported (selection on the
    test set: an optimistic bound for fixed gains). Without a shipped study: 'search'."""
    search: SearchConfig = field(default_factory=SearchConfig)
    """Budget of the best-fixed-gain search (--fixed-gains search)."""
    torch_threads: int = 1
    """PyTorch intra-op threads."""
    steady_from_s: float = 6.0
    """Start of the secondary window (t >= this) that leaves out the motion-start transient."""
    ff_policy: Path | None = None
    """DDPG-PID policy trained on top of pid+ff+load (default: the shipped
    rl/policies/case{case}-ff-load/policy.pt, when it exists)."""


def default_policy(case: int, controller: str = "pid") -> Path:
    """The shipped policy of a case. On PID: the shipped study's default seed
    (``rl/policies/caseN/seeds.json``: the seed of median validation score, chosen without
    the test trajectory), or the single policy ``rl/policies/caseN/policy.pt`` where no study
    is shipped; on the feedforward controllers ``case{N}-ff`` / ``case{N}-ff-load``."""
    if controller == "pid":
        seeds = POLICY_DIR / f"case{case}" / "seeds.json"
        if seeds.exists():
            seed = json.loads(seeds.read_text())["default_seed"]
            return POLICY_DIR / f"case{case}" / f"seed{seed}" / "policy.pt"
        return POLICY_DIR / f"case{case}" / "policy.pt"
    suffix = {"pid+ff": "-ff", "pid+ff+load": "-ff-load", "pid+ff+load+preview": "-ff-preview"}[
        controller
    ]
    return POLICY_DIR / f"case{case}{suffix}" / "policy.pt"


LADDER = (
    "pid",
    "best_fixed_pid",
    "ddpg_pid",
    "pid+ff",
    "pid+ff+load",
    "pid+ff+load+preview",
    "ddpg_pid+ff+load",
)
"""The rows of the controller ladder, in order."""
LADDER_LABELS = {
    "pid": "PID (8000, 0.1, 0.1)",
    "best_fixed_pid": "best fixed gains",
    "ddpg_pid": "DDPG-PID",
    "pid+ff": "pid+ff (8000, 0.1, 0.1)",
    "pid+ff+load": "pid+ff+load (8000, 0.1, 0.1)",
    "pid+ff+load+preview": "pid+ff+load+preview (8000, 0.1, 0.1)",
    "ddpg_pid+ff+load": "DDPG-PID on pid+ff+load",
}


def ladder_runs(env_kwargs: dict, ff_policy: Path | None, case: int) -> tuple[dict, str | None]:
    """The feedforward rungs (paper gains in the same env but for the controller) and the
    agent on top of pid+ff+load when a policy is found; (runs, why the last is missing)."""
    from rl.env import StewartPIDEnv

    runs = {}
    for name in ("pid+ff", "pid+ff+load", "pid+ff+load+preview"):
        kwargs = {**env_kwargs, "controller": name}
        env = StewartPIDEnv(**kwargs, record=True)
        runs[name] = remembered_fixed_gains(env, kwargs, 8000.0, 0.1, 0.1)
    policy = ff_policy or default_policy(case, "pid+ff+load")
    if not policy.exists():
        return (
            runs,
            f"no policy at {policy} (train one with `stewart-pin train --controller pid+ff+load`)",
        )
    agent, env, kwargs = load_policy_for_case(policy, case, record=True)
    if kwargs.get("controller", "pid") != "pid+ff+load":
        raise ValueError(
            f"{policy} was trained on controller {kwargs.get('controller', 'pid')!r}, not 'pid+ff+load'"
        )
    runs["ddpg_pid+ff+load"] = remembered_policy(env, kwargs, agent, policy)
    return runs, None


def remembered_fixed_gains(
    env: StewartPIDEnv, env_kwargs: dict[str, Any], kp: Any, ki: Any, kd: Any
) -> Rollout:
    """``fixed_gains_rollout(env, kp, ki, kd)`` of the recording env ``env`` made from
    ``env_kwargs``, remembered by digest (:func:`rl.rollout.remembered_rollout`)."""
    from rl.rollout import fixed_gains_rollout, remembered_rollout, rollout_digest

    gains = [np.broadcast_to(np.asarray(g, dtype=float), (6,)).tolist() for g in (kp, ki, kd)]
    digest = rollout_digest({**env_kwargs, "record": True}, f"fixed gains {json.dumps(gains)}")
    return remembered_rollout(digest, lambda: fixed_gains_rollout(env, kp, ki, kd))


def remembered_policy(
    env: StewartPIDEnv, env_kwargs: dict[str, Any], agent: DDPG, policy: Path
) -> Rollout:
    """``rollout(env, agent.policy)`` of the recording env made from ``env_kwargs`` under
    the policy file ``policy``, remembered by digest (the file's bytes, the networks'
    code, PyTorch's version and thread count among its inputs)."""
    import torch

    from rl.rollout import remembered_rollout, rollout, rollout_digest

    what = f"policy, torch threads {torch.get_num_threads()}"
    digest = rollout_digest({**env_kwargs, "record": True}, what, policy)
    return remembered_rollout(digest, lambda: rollout(env, agent.policy))


def study_fixed_gains(case: int) -> dict[str, Any] | None:
    """The study's best fixed gains of the case (selected on validation), if shipped."""
    path = POLICY_DIR / f"case{case}" / "best_fixed.json"
    return json.loads(path.read_text()) if path.exists() else None


def study_summary(case: int) -> dict[str, Any] | None:
    """The shipped study's statistics (rl/policies/study/summary.json) for the case."""
    path = POLICY_DIR / "study" / "summary.json"
    if not path.exists():
        return None
    summary = json.loads(path.read_text())
    return summary if str(case) in summary.get("per_case", {}) else None


def load_policy_env(
    policy: Path, record: bool = False
) -> tuple[DDPG, StewartPIDEnv, dict[str, Any]]:
    """The agent of a policy or checkpoint file and the evaluation env it was trained for."""
    from rl.checkpoint import agent_from_payload, check_payload, load
    from rl.env import ENV_ID

    payload = load(policy)  # read and checksum-verified once
    check_payload(payload, policy)
    kwargs = payload["extra"].get("env_kwargs", {}) if "extra" in payload else {}
    env = _env_from_file(kwargs, policy, record)
    agent = agent_from_payload(
        payload, ENV_ID, env.observation_space, env.action_space, policy, device="cpu"
    )
    return agent, env, kwargs


FILE_ENV_KWARGS = (
    "case",
    "duration_s",
    "agent_start_s",
    "reward",
    "obs_scales",
    "gain_box",
    "controller",
    "controller_params",
    "privileged_observation",
)
"""The env settings a policy file may carry (what ``stewart-pin train`` writes, the box, the
controller whose gains the agent sets with its model, checked by the env, and the critic's
extra observation of an asymmetric actor-critic, which the policy itself ignores)."""
MAX_FILE_DURATION_S = 600.0
"""Longest evaluation a policy file may ask for (30 times the paper's 20 s)."""


def _env_from_file(kwargs: Any, path: Path, record: bool) -> StewartPIDEnv:
    """The evaluation env of a policy file's ``env_kwargs``, bounded; CheckpointError if not."""
    from rl.checkpoint import CheckpointError
    from rl.env import StewartPIDEnv

    if not isinstance(kwargs, dict):
        raise CheckpointError(f"checkpoint {path}: env_kwargs is not a dict: {kwargs!r}")
    unknown = sorted(map(str, set(kwargs) - set(FILE_ENV_KWARGS)))
    if unknown:
        raise CheckpointError(
            f"checkpoint {path}: unknown env_kwargs {unknown}; allowed: {list(FILE_ENV_KWARGS)}"
        )
    duration = kwargs.get("duration_s")
    if duration is not None and not (
        isinstance(duration, int | float) and 0 < duration <= MAX_FILE_DURATION_S
    ):
        raise CheckpointError(
            f"checkpoint {path}: env_kwargs duration_s = {duration!r} must be in "
            f"(0, {MAX_FILE_DURATION_S:g}] s"
        )
    try:
        return StewartPIDEnv(**kwargs, record=record)
    except (ValueError, TypeError) as exc:
        raise CheckpointError(f"checkpoint {path}: its env settings are invalid: {exc}") from None


def load_policy_for_case(
    policy: Path, case: int | None, record: bool = False
) -> tuple[DDPG, StewartPIDEnv, dict[str, Any]]:
    """:func:`load_policy_env` for a command line: a missing, damaged or foreign file, or
    one trained on another case than ``case`` (None: any), raises ValueError with the reason."""
    from rl.checkpoint import CheckpointError

    if not policy.exists():
        raise ValueError(
            f"no policy at {policy}; train one with "
            f"`stewart-pin train --case {case or 1} --policy-out ...`"
        )
    try:
        agent, env, kwargs = load_policy_env(policy, record=record)
    except CheckpointError as exc:
        raise ValueError(str(exc)) from None
    if case is not None and kwargs.get("case", case) != case:
        raise ValueError(f"{policy} was trained on case {kwargs.get('case')}, not {case}")
    return agent, env, kwargs


def gains_summary(ro: Rollout) -> dict[str, Any]:
    out = {}
    for name in ("kp", "ki", "kd"):
        g = getattr(ro, name)
        out[name] = {
            "min": g.min(axis=0).tolist(),
            "max": g.max(axis=0).tolist(),
            "mean": g.mean(axis=0).tolist(),
        }
    return out


OUTPUTS = ("summary.json", "search.json", "report.md", "*.png")
"""What this command writes into its run directory (besides the manifest)."""


def main(argv: list[str]) -> int:
    from stewart_pin.outputs import fail, run_command

    args = tyro.cli(Args, args=argv)
    if args.case not in (1, 2):
        return fail("compare", f"--case must be 1 or 2, got {args.case}")
    return run_command("compare", argv, args.out, lambda stage: compare(args, stage), OUTPUTS)


def read_training_log(path: Path) -> list[dict[str, str]]:
    """The rows of a training ``progress.csv``; ValueError naming the file if it is not one."""
    try:
        with path.open(newline="") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ValueError(f"training log {path} cannot be read: {exc}") from None
    try:
        for r in rows:
            int(r["episode"]), float(r["return"])
    except (KeyError, TypeError, ValueError):
        raise ValueError(
            f"training log {path} is not a progress.csv of `stewart-pin train` "
            "(it needs integer 'episode' and numeric 'return' columns)"
        ) from None
    return rows


def compare(args: Args, out: Path) -> int:
    """The comparison, written into ``out`` (the staging directory of ``args.out``)."""
    import torch
    from tqdm import tqdm

    from rl.search import SearchResult, best_fixed_gains
    from stewart_pin.outputs import atomic_write_json, atomic_write_text

    torch.set_num_threads(max(1, args.torch_threads))
    torch.set_flush_denormal(True)  # denormal weights/moments slow CPU updates ~6x
    policy = args.policy or default_policy(args.case)
    try:
        agent, env, env_kwargs = load_policy_for_case(policy, args.case, record=True)
    except ValueError as exc:
        print(f"stewart-pin compare: {exc}", file=sys.stderr)
        return 2
    problem = check_options(args, env)
    log = args.training_log or policy.parent / "progress.csv"
    try:  # checked before the work; the default log beside a policy is optional
        log_rows = read_training_log(log) if args.training_log or log.exists() else None
    except ValueError as exc:
        problem = str(exc)
    if problem is not None:
        print(f"stewart-pin compare: {problem}", file=sys.stderr)
        return 2
    motion_start = env.trajectory.motion_start_s
    t0 = time.perf_counter()

    pid_gains = (8000.0, 0.1, 0.1)
    pid = remembered_fixed_gains(env, env_kwargs, *pid_gains)
    ddpg = remembered_policy(env, env_kwargs, agent, policy)
    pid_err = pid.max_abs_error_m(motion_start)
    shipped = study_fixed_gains(args.case) if args.fixed_gains == "study" else None
    if shipped is not None:
        g = [np.asarray(shipped[k], dtype=float) for k in ("kp", "ki", "kd")]
        found = SearchResult(g[0], g[1], g[2], float("nan"), np.full(6, np.nan))
        fixed_source = f"the shipped study's, selected by its rule ({shipped['selection_rule']})"
    else:
        with tqdm(desc="best fixed gains", unit="run") as bar:
            found = best_fixed_gains(env, pid_err, args.search, progress=lambda _m: bar.update(1))
        fixed_source = (
            f"searched on this trajectory by {len(found.evaluations)} runs of `rl/search.py` "
            "(selection on the reported trajectory: an optimistic bound for fixed gains)"
        )
    best = remembered_fixed_gains(env, env_kwargs, found.kp, found.ki, found.kd)
    transient = start_transient(env, pid_err, env_kwargs)
    # the largest reduction of each cylinder that any fixed-gain run of this comparison
    # reached (search candidates and the box corners), whatever it did to the others
    fixed_runs = [e["max_abs_error_m"] for e in found.evaluations]
    fixed_runs += [c["max_abs_error_m"] for c in transient["corner_runs"]]
    best_single = 1.0 - np.min(np.array(fixed_runs), axis=0) / pid_err

    runs = {"pid": pid, "ddpg_pid": ddpg, "best_fixed_pid": best}
    try:
        ladder, ladder_note = ladder_runs(env_kwargs, args.ff_policy, args.case)
    except ValueError as exc:
        print(f"stewart-pin compare: {exc}", file=sys.stderr)
        return 2
    ladder = {**runs, **ladder}
    wall = time.perf_counter() - t0
    errors = {k: r.max_abs_error_m(motion_start) for k, r in runs.items()}
    signed = {k: r.signed_max_error_m(motion_start) for k, r in runs.items()}
    peaks = {k: r.signed_peaks_m(motion_start) for k, r in runs.items()}
    reduction = {k: (1.0 - errors[k] / pid_err) for k in ("ddpg_pid", "best_fixed_pid")}
    paper = PAPER[args.case]
    paper_red = 1.0 - np.abs(paper["ddpg_pid"]) / np.abs(paper["pid"])

    red_d = reduction["ddpg_pid"]
    bars = {"every_cylinder_at_least_20pct": bool(np.all(red_d >= 0.20))}
    if args.case == 2:
        bars["some_cylinder_at_least_40pct"] = bool(np.any(red_d >= 0.40))
    beats = errors["ddpg_pid"] < errors["best_fixed_pid"]
    summary = {
        "case": args.case,
        "policy": str(policy),
        "env_kwargs": env_kwargs,
        "metric": f"max |e_i| over t >= {motion_start} s (the sinusoidal phase), m",
        "controllers": {
            "pid": {
                "max_abs_error_m": errors["pid"].tolist(),
                "signed_max_error_m": signed["pid"].tolist(),
                "max_error_m": peaks["pid"][0].tolist(),
                "min_error_m": peaks["pid"][1].tolist(),
                "gains": {"kp": pid_gains[0], "ki": pid_gains[1], "kd": pid_gains[2]},
            },
            "ddpg_pid": {
                "max_abs_error_m": errors["ddpg_pid"].tolist(),
                "signed_max_error_m": signed["ddpg_pid"].tolist(),
                "max_error_m": peaks["ddpg_pid"][0].tolist(),
                "min_error_m": peaks["ddpg_pid"][1].tolist(),
                "gains": {"schedule": "policy", **gains_summary(ddpg)},
                "terminated": ddpg.terminated,
                "failure": ddpg.failure,
            },
            "best_fixed_pid": {
                "max_abs_error_m": errors["best_fixed_pid"].tolist(),
                "signed_max_error_m": signed["best_fixed_pid"].tolist(),
                "max_error_m": peaks["best_fixed_pid"][0].tolist(),
                "min_error_m": peaks["best_fixed_pid"][1].tolist(),
                "gains": {
                    "kp": found.kp.tolist(),
                    "ki": found.ki.tolist(),
                    "kd": found.kd.tolist(),
                },
                "search_runs": len(found.evaluations),
                "source": fixed_source,
            },
        },
        "reduction_vs_pid": {k: v.tolist() for k, v in reduction.items()},
        "signed_peaks_all_cylinders_m": {
            k: {"positive": float(p[0].max()), "negative": float(p[1].min())}
            for k, p in peaks.items()
        },
        "paper": {
            "pid_max_error_m": paper["pid"],
            "ddpg_pid_max_error_m": paper["ddpg_pid"],
            "reduction_ddpg_pid": paper_red.tolist(),
            "signed_peaks_all_cylinders_m": {
                k: {"positive": v[0], "negative": v[1]}
                for k, v in PAPER_SIGNED_PEAKS_M.get(args.case, {}).items()
            },
        },
        "bars": bars,
        "ddpg_beats_best_fixed": {
            "per_cylinder": beats.tolist(),
            "all_cylinders": bool(np.all(beats)),
            "worst_cylinder": bool(red_d.min() > reduction["best_fixed_pid"].min()),
        },
        "secondary_window": {
            "metric": f"max |e_i| over t >= {args.steady_from_s} s (motion-start transient left out)",
            "max_abs_error_m": {
                k: r.max_abs_error_m(args.steady_from_s).tolist() for k, r in runs.items()
            },
            "reduction_vs_pid": {
                k: (
                    1
                    - runs[k].max_abs_error_m(args.steady_from_s)
                    / pid.max_abs_error_m(args.steady_from_s)
                ).tolist()
                for k in ("ddpg_pid", "best_fixed_pid")
            },
        },
        "ladder": {
            "rows": [k for k in LADDER if k in ladder],
            "missing": ladder_note,
            "window_s": [motion_start, args.steady_from_s],
            "from_hold_window_s": max(0.0, motion_start - HOLD_WINDOW_S),
            "max_abs_error_m": {
                k: ladder[k].max_abs_error_m(motion_start).tolist() for k in LADDER if k in ladder
            },
            "max_abs_error_from_hold_m": {
                k: ladder[k].max_abs_error_m(max(0.0, motion_start - HOLD_WINDOW_S)).tolist()
                for k in LADDER
                if k in ladder
            },
            "max_abs_error_after_start_m": {
                k: ladder[k].max_abs_error_m(args.steady_from_s).tolist()
                for k in LADDER
                if k in ladder
            },
        },
        "start_transient": transient,
        "fixed_gain_runs": {
            "count": len(fixed_runs),
            "best_reduction_per_cylinder": best_single.tolist(),
        },
        "wall_s": wall,
        "study": study_summary(args.case),
    }
    atomic_write_json(out / "summary.json", summary)
    atomic_write_text(out / "search.json", json.dumps(found.evaluations, indent=1))
    figures = write_figures(out, args.case, runs, motion_start, log_rows, reduction, paper_red)
    figures.append(plot_ladder(out / "ladder.png", args.case, ladder, motion_start))
    report = report_markdown(summary, figures, log)
    atomic_write_text(out / "report.md", report)
    print(report)
    return 0


def check_options(args: Args, env: StewartPIDEnv) -> str | None:
    """What is wrong with the window or search options for this env (one line), or None."""
    duration = env.trajectory.duration_s
    if not 0.0 <= args.steady_from_s <= duration:
        return f"--steady-from-s must lie in [0, {duration}] s, got {args.steady_from_s}"
    cfg, box = args.search, env.gain_box
    if cfg.kp_points < 1:
        return f"--search.kp-points must be >= 1, got {cfg.kp_points}"
    if cfg.refine_evaluations < 0:
        return f"--search.refine-evaluations must be >= 0, got {cfg.refine_evaluations}"
    for name, grid, (lo, hi) in (("ki", cfg.ki_grid, box.ki), ("kd", cfg.kd_grid, box.kd)):
        if not grid or not all(lo <= g <= hi for g in grid):
            return f"--search.{name}-grid {list(grid)} must be non-empty and inside [{lo}, {hi}]"
    if not all(step > 0 for step in cfg.initial_steps):
        return f"--search.initial-steps must be > 0, got {list(cfg.initial_steps)}"
    return None


def start_transient(
    env: StewartPIDEnv, pid_peak_m: np.ndarray, env_kwargs: dict[str, Any] | None = None
) -> dict[str, Any]:
    """|e| one PID period after the motion starts, under uniform gains at the 8 box corners.

    During the first PID period after the motion start the valve current was computed
    from the error at the motion start (about zero), so this error is nearly the same for
    every gain in the box; it is a floor under the peak the metric window contains.
    Given the ``env_kwargs`` ``env`` was made from, the corner runs are remembered by
    digest (:func:`remembered_fixed_gains`).
    """
    from rl.rollout import fixed_gains_rollout

    box = env.gain_box
    start = env.trajectory.motion_start_s
    # the env's own clock, whether or not it has simulated yet (all corners remembered)
    config = env.simulator.config if env.simulator else env.simulator_kwargs.get("config")
    if config is None:
        from stewart_pin.simulator import SimulatorConfig

        config = SimulatorConfig()
    period = float(config.pid_period_s)
    at = start + period
    values, peaks = [], []
    for kp in box.kp:
        for ki in box.ki:
            for kd in box.kd:
                ro = (
                    fixed_gains_rollout(env, kp, ki, kd)
                    if env_kwargs is None
                    else remembered_fixed_gains(env, env_kwargs, kp, ki, kd)
                )
                rec = ro.recording
                values.append(np.abs(rec.error_m[np.argmin(np.abs(rec.t_s - at))]))
                peaks.append(
                    {
                        "kp": kp,
                        "ki": ki,
                        "kd": kd,
                        "max_abs_error_m": ro.max_abs_error_m(start).tolist(),
                    }
                )
    errors = np.array(values)
    return {
        "motion_start_s": start,
        "pid_period_s": period,
        "at_s": at,
        "runs": len(values),
        "min_abs_error_m": errors.min(axis=0).tolist(),
        "max_abs_error_m": errors.max(axis=0).tolist(),
        "share_of_pid_peak": (errors.min(axis=0) / pid_peak_m).tolist(),
        "corner_runs": peaks,
    }


def _table_row(label: str, values: Iterable[float], fmt: str) -> str:
    return f"| {label} | " + " | ".join(fmt.format(v) for v in values) + " |"


def _signed_peaks_section(summary: dict[str, Any]) -> list[str]:
    """Both signed peaks per cylinder and over all cylinders, beside the paper's (Section 5)."""
    c = summary["controllers"]
    head = "| | cyl 1 | cyl 2 | cyl 3 | cyl 4 | cyl 5 | cyl 6 |\n|---|---|---|---|---|---|---|"
    labels = {"pid": "PID", "ddpg_pid": "DDPG-PID", "best_fixed_pid": "best fixed gains"}
    lines = ["## Signed peaks, both sides (mm; + = actual below desired)", "", head]
    for key, label in labels.items():
        lines.append(_table_row(f"{label}: max", 1e3 * np.array(c[key]["max_error_m"]), "{:+.3f}"))
        lines.append(_table_row(f"{label}: min", 1e3 * np.array(c[key]["min_error_m"]), "{:+.3f}"))
    ours = summary["signed_peaks_all_cylinders_m"]
    paper = summary["paper"]["signed_peaks_all_cylinders_m"]
    lines += [
        "",
        "Over all six cylinders:",
        "",
        "| | largest + (mm) | largest − (mm) | paper + (mm) | paper − (mm) |",
        "|---|---|---|---|---|",
    ]
    for key, label in labels.items():
        p = paper.get(key)
        cells = (
            ("{:+.2f}".format(1e3 * p["positive"]), "{:+.2f}".format(1e3 * p["negative"]))
            if p
            else ("not given", "not given")
        )
        lines.append(
            f"| {label} | {1e3 * ours[key]['positive']:+.3f} | {1e3 * ours[key]['negative']:+.3f} "
            f"| {cells[0]} | {cells[1]} |"
        )
    return [*lines, ""]


def report_markdown(summary: dict[str, Any], figures: list[str], log: Path) -> str:
    case = summary["case"]
    c = summary["controllers"]
    red = summary["reduction_vs_pid"]
    paper = summary["paper"]
    head = "| | cyl 1 | cyl 2 | cyl 3 | cyl 4 | cyl 5 | cyl 6 |\n|---|---|---|---|---|---|---|"
    mm = "{:+.3f}"
    lines = [
        f"# Case {case}: PID vs DDPG-PID vs best fixed gains",
        "",
        f"Metric: {summary['metric']}. Policy: `{summary['policy']}`.",
        "",
        "## Signed maximum error per cylinder (mm)",
        "",
        head,
        _table_row("PID (8000, 0.1, 0.1)", 1e3 * np.array(c["pid"]["signed_max_error_m"]), mm),
        _table_row("DDPG-PID", 1e3 * np.array(c["ddpg_pid"]["signed_max_error_m"]), mm),
        _table_row(
            "best fixed gains", 1e3 * np.array(c["best_fixed_pid"]["signed_max_error_m"]), mm
        ),
        _table_row("paper: PID", 1e3 * np.array(paper["pid_max_error_m"]), mm),
        _table_row("paper: DDPG-PID", 1e3 * np.array(paper["ddpg_pid_max_error_m"]), mm),
        "",
        *_signed_peaks_section(summary),
        "## Reduction of the maximum error against PID (8000, 0.1, 0.1)",
        "",
        head,
        _table_row("DDPG-PID", 100 * np.array(red["ddpg_pid"]), "{:.1f} %"),
        _table_row("best fixed gains", 100 * np.array(red["best_fixed_pid"]), "{:.1f} %"),
        _table_row("paper: DDPG-PID", 100 * np.array(paper["reduction_ddpg_pid"]), "{:.1f} %"),
        "",
        "## Gains",
        "",
        f"Best fixed gains (per cylinder), {c['best_fixed_pid']['source']}:",
        "",
        head,
        _table_row("kp (mA/m)", c["best_fixed_pid"]["gains"]["kp"], "{:.0f}"),
        _table_row("ki (mA/(m s))", c["best_fixed_pid"]["gains"]["ki"], "{:.1f}"),
        _table_row("kd (mA s/m)", c["best_fixed_pid"]["gains"]["kd"], "{:.1f}"),
        "",
        "DDPG-PID schedule over the run (min .. max):",
        "",
        head,
    ]
    g = c["ddpg_pid"]["gains"]
    for name, unit in (("kp", "mA/m"), ("ki", "mA/(m s)"), ("kd", "mA s/m")):
        lines.append(
            f"| {name} ({unit}) | "
            + " | ".join(
                f"{lo:.0f} .. {hi:.0f}"
                for lo, hi in zip(g[name]["min"], g[name]["max"], strict=True)
            )
            + " |"
        )
    bars = summary["bars"]
    verdict = [
        "",
        "## Verdict",
        "",
        f"- Every cylinder reduced by at least 20 %: **{'yes' if bars['every_cylinder_at_least_20pct'] else 'no'}**"
        f" (smallest: {100 * min(red['ddpg_pid']):.1f} %).",
    ]
    if "some_cylinder_at_least_40pct" in bars:
        verdict.append(
            f"- Some cylinder reduced by at least 40 % (case 2): "
            f"**{'yes' if bars['some_cylinder_at_least_40pct'] else 'no'}** "
            f"(largest: {100 * max(red['ddpg_pid']):.1f} %)."
        )
    fr = summary["fixed_gain_runs"]
    verdict.append(
        f"- The largest reduction of each cylinder reached by any of the {fr['count']} "
        "fixed-gain runs (search and box corners), whatever it did to the other cylinders: "
        + ", ".join(f"{100 * v:.1f} %" for v in fr["best_reduction_per_cylinder"])
        + "."
    )
    b = summary["ddpg_beats_best_fixed"]
    n_beat = sum(b["per_cylinder"])
    verdict.append(
        f"- DDPG-PID beats the best fixed gains on {n_beat} of 6 cylinders; on the worst "
        f"cylinder it {'beats' if b['worst_cylinder'] else 'does not beat'} them "
        f"({100 * min(red['ddpg_pid']):.1f} % vs {100 * min(red['best_fixed_pid']):.1f} %)."
    )
    if c["ddpg_pid"]["failure"]:
        verdict.append(f"- The DDPG-PID run ended early: {c['ddpg_pid']['failure']}")
    sec = summary["secondary_window"]
    tr = summary["start_transient"]
    lines += verdict + [
        "",
        "## Motion-start transient",
        "",
        f"The reference starts moving at t = {tr['motion_start_s']} s with a velocity step, and the",
        f"PID (sample period {tr['pid_period_s']} s) cannot react before its next sample: the error",
        f"at t = {tr['at_s']:.3f} s is set before any gain acts. Across the {tr['runs']} corners",
        "of the gain box (uniform gains) it is, per cylinder (mm):",
        "",
        head,
        _table_row("min |e| over the corners", 1e3 * np.array(tr["min_abs_error_m"]), "{:.3f}"),
        _table_row("max |e| over the corners", 1e3 * np.array(tr["max_abs_error_m"]), "{:.3f}"),
        _table_row("as a share of PID's peak", 100 * np.array(tr["share_of_pid_peak"]), "{:.0f} %"),
        "",
        f"{sec['metric']} (a secondary view; the bars use the window above):",
        "",
        head,
        _table_row("PID (mm)", 1e3 * np.array(sec["max_abs_error_m"]["pid"]), "{:.3f}"),
        _table_row("DDPG-PID (mm)", 1e3 * np.array(sec["max_abs_error_m"]["ddpg_pid"]), "{:.3f}"),
        _table_row(
            "best fixed (mm)", 1e3 * np.array(sec["max_abs_error_m"]["best_fixed_pid"]), "{:.3f}"
        ),
        _table_row(
            "DDPG-PID reduction", 100 * np.array(sec["reduction_vs_pid"]["ddpg_pid"]), "{:.1f} %"
        ),
        _table_row(
            "best fixed reduction",
            100 * np.array(sec["reduction_vs_pid"]["best_fixed_pid"]),
            "{:.1f} %",
        ),
    ]
    lines += ladder_markdown(summary["ladder"], head)
    lines += study_markdown(summary)
    lines += ["", "## Figures", ""] + [f"![{f}]({f})" for f in figures]
    if not log.exists():
        lines.append(f"\n(No training log at `{log}`: no reward curve.)")
    return "\n".join(lines) + "\n"


def ladder_markdown(ladder: dict[str, Any], head: str) -> list[str]:
    """The ladder section of the report: max |e| per cylinder in both windows."""
    t5, t6 = ladder["window_s"]
    lines = [
        "",
        "## The controller ladder",
        "",
        "Feedforward rungs (`stewart_pin.controllers`) with the paper's gains around them, in the",
        f"same env; max |e| per cylinder (mm) over t >= {t5:g} s, then over t >= {t6:g} s (past",
        "the motion-start velocity step):",
        "",
        head.replace("| |", f"| t >= {t5:g} s |", 1),
    ]
    for k in ladder["rows"]:
        lines.append(
            _table_row(LADDER_LABELS[k], 1e3 * np.array(ladder["max_abs_error_m"][k]), "{:.4f}")
        )
    lines += ["", head.replace("| |", f"| t >= {t6:g} s |", 1)]
    for k in ladder["rows"]:
        lines.append(
            _table_row(
                LADDER_LABELS[k], 1e3 * np.array(ladder["max_abs_error_after_start_m"][k]), "{:.4f}"
            )
        )
    if "max_abs_error_from_hold_m" in ladder:
        t4 = ladder["from_hold_window_s"]
        lines += [
            "",
            f"Over t >= {t4:g} s (the hold before the motion too, where a previewing feedforward",
            "starts the pistons early; nothing is hidden before the motion start):",
            "",
            head.replace("| |", f"| t >= {t4:g} s |", 1),
        ]
        for k in ladder["rows"]:
            lines.append(
                _table_row(
                    LADDER_LABELS[k],
                    1e3 * np.array(ladder["max_abs_error_from_hold_m"][k]),
                    "{:.4f}",
                )
            )
    if ladder["missing"]:
        lines += ["", f"(DDPG-PID on pid+ff+load left out: {ladder['missing']}.)"]
    return lines


def plot_ladder(path: Path, case: int, runs: dict, motion_start: float) -> str:
    """ladder.png: worst-cylinder max |e| of each rung in both windows (log scale), and
    cylinder 3's error over time under each rung."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [k for k in LADDER if k in runs]
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 4.2))
    x = np.arange(len(keys))
    hold = max(0.0, motion_start - HOLD_WINDOW_S)
    for off, start, label in (
        (-0.27, hold, f"t >= {hold:g} s"),
        (0.0, motion_start, f"t >= {motion_start:g} s"),
        (0.27, motion_start + 1, f"t >= {motion_start + 1:g} s"),
    ):
        ax0.bar(
            x + off, [1e3 * runs[k].max_abs_error_m(start).max() for k in keys], 0.27, label=label
        )
    ax0.set_yscale("log")
    ax0.set_xticks(x, [LADDER_LABELS[k] for k in keys], rotation=25, ha="right", fontsize=7)
    ax0.set_ylabel("worst-cylinder max |e| (mm)")
    ax0.legend(fontsize=8)
    for k in keys:
        ro = runs[k]
        ax1.plot(ro.t_s, 1e3 * np.abs(ro.error_m[:, 2]), lw=0.8, label=LADDER_LABELS[k])
    ax1.set_yscale("log")
    ax1.set_xlim(motion_start - 0.5, ro.t_s[-1])
    ax1.set_xlabel("t (s)")
    ax1.set_ylabel("cylinder 3 |e| (mm)")
    ax1.legend(fontsize=7)
    fig.suptitle(f"Case {case}: the controller ladder")
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)
    return path.name


def study_markdown(summary: dict[str, Any]) -> list[str]:
    """The shipped multi-seed study's numbers of the case (rl/policies/study/)."""
    study = summary.get("study")
    if not study:
        return []
    case = str(summary["case"])
    per = study["per_case"][case]
    head = "| | cyl 1 | cyl 2 | cyl 3 | cyl 4 | cyl 5 | cyl 6 |\n|---|---|---|---|---|---|---|"
    lines = [
        "",
        "## The multi-seed study (rl/policies/study/report.md)",
        "",
        f"Selection rule: {study['selection_rule']}. Reduction vs PID on this trajectory (the "
        "test set), interquartile mean over seeds with its 95 % stratified-bootstrap interval "
        "(rliable):",
        "",
        head,
    ]
    names = {
        "ddpg_pid": "DDPG-PID",
        "best_fixed": "best fixed gains",
        "pid+ff": "pid+ff (model-based)",
        "pid+ff+load": "pid+ff+load (model-based)",
    }
    for ctrl, label in names.items():
        if ctrl in per:
            p = per[ctrl]
            lines.append(
                f"| {label} | "
                + " | ".join(
                    f"{100 * m:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"
                    for m, lo, hi in zip(p["iqm_reduction"], *p["ci_reduction"], strict=True)
                )
                + " |"
            )
    if "ddpg_pid" in per:
        d = per["ddpg_pid"]
        lines += [
            "",
            f"- >= 20 % on every cylinder: {d['meets_bar_every_cylinder']} of {len(d['seeds'])} seeds.",
        ]
    poi = study.get("probability_of_improvement")
    if poi:
        lines.append(
            f"- Probability of improvement of DDPG-PID over the best fixed gains (worst "
            f"cylinder, this case): {poi['per_case'][case]:.2f}; both cases: {poi['value']:.2f} "
            f"[{poi['ci'][0]:.2f}, {poi['ci'][1]:.2f}]."
        )
    return lines


def write_figures(
    out: Path,
    case: int,
    runs: dict,
    motion_start: float,
    log_rows: list[dict[str, str]] | None,
    reduction: dict[str, np.ndarray],
    paper_reduction: np.ndarray,
) -> list[str]:
    """errors.png, gains.png, reductions.png (of the summary's ``reduction_vs_pid`` and the
    paper's reductions) and, given the training log's rows, reward_curve.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    labels = {"pid": "PID (8000, 0.1, 0.1)", "ddpg_pid": "DDPG-PID", "best_fixed_pid": "best fixed"}
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    for i, ax in enumerate(axes.flat):
        for k, ro in runs.items():
            ax.plot(ro.t_s, 1e3 * ro.error_m[:, i], label=labels[k], lw=0.9)
        ax.axvline(motion_start, color="0.6", lw=0.6, ls=":")
        ax.set_title(f"cylinder {i + 1}")
        ax.set_ylabel("error (mm)")
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"Case {case}: position errors")
    fig.tight_layout()
    atomic_savefig(fig, out / "errors.png", dpi=110)
    plt.close(fig)
    names.append("errors.png")

    names.append(plot_gains(runs["ddpg_pid"], out / "gains.png", f"Case {case}: DDPG-PID gains"))

    red_d, red_b, red_p = reduction["ddpg_pid"], reduction["best_fixed_pid"], paper_reduction
    fig, ax = plt.subplots(figsize=(8, 4))
    x = np.arange(1, 7)
    ax.bar(x - 0.27, 100 * red_d, 0.27, label="DDPG-PID")
    ax.bar(x, 100 * red_b, 0.27, label="best fixed")
    ax.bar(x + 0.27, 100 * red_p, 0.27, label="paper DDPG-PID")
    ax.axhline(20, color="k", lw=0.7, ls="--")
    if case == 2:
        ax.axhline(40, color="k", lw=0.7, ls=":")
    ax.set_xlabel("cylinder")
    ax.set_ylabel("reduction of max |e| vs PID (%)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_savefig(fig, out / "reductions.png", dpi=110)
    plt.close(fig)
    names.append("reductions.png")

    if log_rows is not None:
        names.append(
            plot_reward_curve(log_rows, out / "reward_curve.png", f"Case {case}: training")
        )
    return names


def plot_gains(ro: Rollout, path: Path, title: str) -> str:
    """The gains over time, one panel per gain, six cylinders each (the paper's Figs. 9, 12)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for ax, name, unit in zip(
        axes, ("kp", "ki", "kd"), ("mA/m", "mA/(m s)", "mA s/m"), strict=True
    ):
        g = getattr(ro, name)
        for i in range(6):
            ax.plot(ro.t_s, g[:, i], lw=0.9, label=f"cyl {i + 1}")
        ax.set_ylabel(f"{name} ({unit})")
    axes[0].legend(ncol=6, fontsize=7)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(title)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)
    return path.name


def plot_reward_curve(rows: list[dict[str, str]], path: Path, title: str, window: int = 5) -> str:
    """Episode reward and its running average against the episode (the paper's Fig. 13)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = np.array([int(r["episode"]) for r in rows])
    ret = np.array([float(r["return"]) for r in rows])
    avg = np.array([ret[max(0, i - window + 1) : i + 1].mean() for i in range(len(ret))])
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(ep, ret, lw=0.8, label="episode reward")
    ax.plot(ep, avg, lw=1.5, label=f"average reward ({window} episodes)")
    ax.set_xlabel("episode")
    ax.set_ylabel("reward")
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)
    return path.name


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
