"""``stewart-pin train``: train the DDPG-PID agent on one of the paper's cases.

A run directory holds everything about a run::

    config.json      the full configuration (this command's Args, DDPG and env settings)
    progress.csv     one row per episode (return, length, reward terms, errors, timings)
    eval.csv         deterministic evaluations every --eval-every episodes
    tb/              TensorBoard event files (tensorboard --logdir RUN_DIR/tb)
    checkpoint.pt    the whole learner (networks, optimisers, replay, noise, RNGs), atomic
    policy.pt        the actor alone, for ``evaluate`` and ``compare``
    best_policy.pt   the actor at the best evaluation by the ``--select-on`` rule
                     (rl/selection.py; default: on validation trajectories, never on the
                     case's own trajectory), the one ``--policy-out`` ships

Run the same command again to continue: an existing checkpoint in the run directory is
resumed from the end of the last finished episode (Ctrl-C or a killed process lose at most
the episode in progress), and continues exactly as an uninterrupted run would. A run
stopped by its ``--max-wall-s`` budget continues the same way: the budget is per
invocation. TensorBoard shows every committed episode across resumes.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import os
import shlex
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, overload

import numpy as np
import tyro

from rl.ddpg import DDPGConfig
from rl.env import (
    ENV_ID,
    ERROR_SCALE_M,
    TRAIN_AGENT_START_S,
    TRAIN_EPISODE_STEPS,
    GainBox,
    RewardConfig,
    task_kwargs,
)
from rl.noise import NoiseConfig
from rl.selection import SELECTION_RULES, ValidationSet
from stewart_pin.validation import ParameterError, Range, validate

if TYPE_CHECKING:
    import gymnasium as gym

    from rl.env import StewartPIDEnv


def fast_ddpg() -> DDPGConfig:
    """DDPG settings that reach the bars inside this project's 30-minute CPU budget.

    The paper's Table 2 (``DDPGConfig.paper()``, which these settings start from) trained 1395 episodes for 4-5 h on a
    GPU. On a CPU that is out of reach, so the shipped policies are trained with:
    256-unit layers and batch 128 (4x cheaper updates), Adam at 1e-3 for both networks
    (RMSprop at 1e-4 / 5e-5 moves a Q of order 1e3 by 5e-5 per update),
    rewards scaled by 1e-2 before they reach the critic (``reward_scale``), gamma 0.9
    (the loop's response to a gain change settles within a few 0.02 s steps), and OU
    noise with 'variance' 1 (decay 1e-4 per step, as in the paper) and a mean attraction
    of 5 1/s instead of 0.15 1/s: with 0.15 1/s the process is a random walk over a 15 s
    episode (std ~ sigma sqrt(t), i.e. bang-bang for sigma 50 and even for sigma 3); with
    5 1/s its stationary std is sigma / sqrt(2 * 5) ~ 0.3 on the [-1, 1] actions.
    """
    return DDPGConfig.paper(
        hidden_sizes=(256, 256),
        batch_size=128,
        optimizer="adam",
        actor_lr=1e-3,
        critic_lr=1e-3,
        gamma=0.9,
        learning_starts=512,
        reward_scale=1e-2,
        noise=NoiseConfig(initial_sigma=1.0, decay_rate=1e-4, mean_attraction=5.0),
        device="cpu",
    )


@dataclass
class Args:
    """Train the DDPG-PID agent (Kong et al. 2025) on StewartPID-v0."""

    case: int = 1
    """The paper's case: 1 (low amplitude and frequency) or 2 (high)."""
    run_dir: Path | None = None
    """Run directory (default runs/case{case}-seed{seed}); an existing checkpoint there is resumed."""
    episodes: int = 60
    """Total episodes of the run (a resumed run continues up to this number)."""
    episode_steps: int = TRAIN_EPISODE_STEPS
    """Agent steps per training episode (0.02 s each), the env's TimeLimit (4 s to 20 s)."""
    agent_start_s: float = TRAIN_AGENT_START_S
    """The agent sets the gains from this time; before it the paper's PID runs the rise.
    4 s: during the hold at mid stroke, so the switch from the PID's gains to the agent's
    (a kick from ki times the integral built up in the rise) settles before the sinusoid
    starts at 5 s, where the metric's window begins."""
    duration_s: float = 20.0
    """Length of the case's trajectory, s (evaluations run to its end)."""
    seed: int = 0
    """Seeds the learner (networks, replay sampling, noise) and the env resets."""
    error_scale_m: float | None = None
    """Errors of this size map to 1 in the observation, and error integrals of this times
    1 s; None: the order of the paper's PID peak error of the case (0.5 mm for case 1,
    5 mm for case 2), so the observations are O(1) in both cases."""
    ddpg: DDPGConfig = field(default_factory=fast_ddpg)
    """Learner settings (the paper's Table 2 values: ``DDPGConfig.paper()``)."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """Reward coefficients (the paper's by default)."""
    gain_box: GainBox = field(default_factory=GainBox)
    """The gains the actions map onto (the paper's box, affinely, by default);
    ``--gain-box.scale log --gain-box.ki 0.1 800 --gain-box.kd 0.1 400``: the same box
    from the paper's PID values of ki and kd (0.1) up, mapped logarithmically."""
    initial_gains: tuple[float, float, float] | None = (8000.0, 0.1, 0.1)
    """The untrained policy starts at these (kp, ki, kd) on every cylinder (the paper's PID),
    each normalised action clipped to [-0.98, 0.98] so tanh is not saturated (ki and kd
    then start at 8 and 4); ignored if --ddpg.initial-action is given; None: box centre."""
    reward_weights: Literal["paper", "pid"] = "paper"
    """'paper': the reward as printed (all cylinders weighted 1); 'pid': per-cylinder error
    weights w_i = sqrt(e_threshold_m2) / e_pid,i from the PID baseline's peak errors, which
    puts the paper's 2.83 mm threshold of every cylinder at that cylinder's PID peak: the
    reward then rewards each cylinder for being below its baseline peak and penalises it
    above, in both cases (case 1's errors, 0.06-0.7 mm, otherwise sit far below the
    threshold where the reward is nearly flat) and for cylinder 5, whose errors are 5-10x
    smaller than the others'. RewardConfig.error_weights; the metric and plant are unchanged."""
    num_envs: int = 1
    """Plants collecting in lockstep (``rl.vector_env.StewartPIDVectorEnv``, one compiled
    call per step for all): every round runs one episode in each (plant j of the round
    starting at episode k resets with seed --seed + k + j), so --episodes counts N per
    round (a last round may overshoot it) and resuming happens at round boundaries.
    1: the single env, as before."""
    updates_per_step: float | None = None
    """Gradient updates per collected transition: 1 (the paper), an integer > 1, or a
    fraction 1/k (one update every k transitions). None: --ddpg.update-every and
    --ddpg.updates-per-step as given."""
    eval_every: int = 2
    """Deterministic evaluation over the whole trajectory every this many episodes (0: never);
    the best evaluated policy is kept as best_policy.pt (and shipped by --policy-out)."""
    select_on: Literal["validation", "training-trajectory"] = "validation"
    """Which evaluation picks best_policy.pt (rl/selection.py): 'validation': the mean
    worst-cylinder reduction over the --validation trajectories (the honest rule);
    'training-trajectory': the worst-cylinder reduction on the case's own trajectory, which
    is then the one reported (selection on the test set; the pre-study policies' rule)."""
    validation: ValidationSet = field(default_factory=ValidationSet)
    """Validation trajectories (seeded sums of sines around the case, admitted by the
    stroke check) for --select-on validation."""
    save_replay: bool = True
    """Keep the replay buffer in the checkpoint (exact resume); off for smaller files."""
    torch_threads: int = 1
    """PyTorch intra-op threads (the CPU is shared)."""
    policy_out: Path | None = None
    """Also copy policy.pt, config.json and the CSV logs here at the end (shipped policies)."""
    max_wall_s: float = 0.0
    """Wall-time budget of each invocation, s (0: no limit). No new episode (round, with
    --num-envs) starts after it: the run stops checkpointed with exit code 0, and the same
    command run again continues with a fresh budget of this many seconds (each invocation
    has its own; the wall_s columns of the logs count the run's total)."""
    quiet: bool = False
    """No progress bar."""
    privileged_critic: bool = False
    """An asymmetric actor-critic: the critic also sees the reference's next two agent steps
    per leg (``StewartPIDEnv(privileged_observation=True)``: the reference velocity, which
    decides most of the next errors and which the paper's 24 observations lack), the
    actor only the paper's 24 (``--ddpg.actor-inputs 24``), so the trained policy acts on
    the paper's observation (``--ddpg.actor-inputs 36``: the actor sees the preview too, a
    policy beyond the paper's). False: actor and critic see the paper's 24 (the paper)."""
    controller: Literal["pid", "pid+ff", "pid+ff+load", "pid+ff+load+preview"] = "pid"
    """The controller whose PID gains the agent schedules (the env's ``controller``): the
    paper's PID, or the PID around the flow / flow-and-load feedforward."""
    config: str | None = None
    """The recipe the other defaults come from (``rl/recipes/NAME-vK.toml`` by name, or a
    TOML file's path; flags override its fields). None on the command line: the case's
    default recipe (``rl.recipes.DEFAULT_RECIPES``); in the Python API, Args() is the
    dataclass defaults (the ``fast-v1`` recipe) and ``rl.train.recipe_args`` applies one."""


def env_kwargs(args: Args) -> dict[str, Any]:
    """The env arguments of this run: ``rl.env.task_kwargs(case)`` (the registered task
    ``StewartPID-Case{case}-v0``) with this command's options applied."""
    scale = args.error_scale_m if args.error_scale_m is not None else ERROR_SCALE_M[args.case]
    return {
        **task_kwargs(args.case),
        "duration_s": args.duration_s,
        "agent_start_s": args.agent_start_s,
        "reward": dataclasses.asdict(args.reward),
        "obs_scales": {"error_scale_m": scale, "integral_scale_ms": scale},
        **({} if args.controller == "pid" else {"controller": args.controller}),
        **({"privileged_observation": True} if args.privileged_critic else {}),
        **({} if args.gain_box == GainBox() else {"gain_box": dataclasses.asdict(args.gain_box)}),
    }


@overload
def make_env(args: Args, evaluation: Literal[True]) -> StewartPIDEnv: ...
@overload
def make_env(args: Args, evaluation: Literal[False] = False) -> gym.Env: ...
def make_env(args: Args, evaluation: bool = False) -> gym.Env:
    """The training env (TimeLimit of ``episode_steps``) or the evaluation env (whole trajectory)."""
    import gymnasium as gym

    import rl  # noqa: F401  (registers the env)
    from rl.env import StewartPIDEnv

    if evaluation:
        return StewartPIDEnv(**env_kwargs(args), record=True)
    return gym.make(ENV_ID, max_episode_steps=args.episode_steps, **env_kwargs(args))


def args_to_dict(args: Args) -> dict[str, Any]:
    d = dataclasses.asdict(args)
    d["ddpg"] = args.ddpg.to_dict()
    for k in ("run_dir", "policy_out"):
        d[k] = None if d[k] is None else str(d[k])
    return d


PROGRESS_FIELDS = [
    "episode",
    "global_step",
    "updates",
    "return",
    "length",
    "terminated",
    "failure",
    "reward_position",
    "reward_max_error",
    "reward_coupling",
    "reward_over_travel",
    "max_abs_error_mm",
    "sigma",
    "loss_critic",
    "loss_actor",
    "q_mean",
    "episode_wall_s",
    "env_steps_per_s",
    "updates_per_s",
    "wall_s",
]
EVAL_FIELDS = (
    ["episode", "wall_s", "return"]
    + [f"max_abs_error_m_{i + 1}" for i in range(6)]
    + [f"reduction_{i + 1}" for i in range(6)]
    + ["min_reduction", "val_score"]
)


class ResumeError(ValueError):
    """A run directory's logs do not fit its checkpoint (damaged, cut or foreign)."""


def _csv_rows(path: Path, keep_below_episode: int, every_episode: bool) -> list[dict[str, str]]:
    """The rows of training log ``path`` up to episode ``keep_below_episode`` (those the
    checkpoint commits; later ones are from a run stopped after its logs were written).

    ResumeError (one line) if the file cannot be read as such a log (no ``episode``
    column: a header cut short, another file; an episode that is no whole number), and,
    for a log of ``every_episode`` (progress.csv), if it lacks any of episodes 1 to
    ``keep_below_episode``: the checkpoint's episodes would lose their rows.
    """
    rows: list[dict[str, str]] = []
    if path.exists():
        try:
            with path.open(newline="") as f:
                reader = csv.DictReader(f)
                rows = list(reader)
                header = list(reader.fieldnames or [])
        except (OSError, UnicodeDecodeError, csv.Error) as exc:
            raise ResumeError(f"cannot resume: {path} cannot be read ({exc})") from None
        if "episode" not in header:
            raise ResumeError(
                f"cannot resume: {path} is no training log of this run (its header "
                f"{','.join(header)[:60]!r} has no 'episode' column: cut short or replaced)"
            )
        try:
            rows = [r for r in rows if int(r["episode"]) <= keep_below_episode]
        except (TypeError, ValueError):
            bad = next(r["episode"] for r in rows if not str(r["episode"]).strip().isdigit())
            raise ResumeError(
                f"cannot resume: {path} has a row whose episode {bad!r} is no whole number"
            ) from None
    if every_episode:
        have = [int(r["episode"]) for r in rows]
        if have != list(range(1, keep_below_episode + 1)):
            held = f"episodes {have[0]} to {have[-1]} ({len(have)} rows)" if have else "no rows"
            raise ResumeError(
                f"cannot resume: {path} holds {held} but the checkpoint is at episode "
                f"{keep_below_episode}: its rows would be lost"
            )
    return rows


def _write_csv(path: Path, fields: list[str], rows: list[dict[str, Any]]) -> None:
    """Rewrite a whole log atomically: a Ctrl-C or kill mid-write leaves the old file whole."""
    from stewart_pin.outputs import atomic_write_bytes

    text = io.StringIO(newline="")
    w = csv.DictWriter(text, fieldnames=fields)
    w.writeheader()
    w.writerows(rows)
    atomic_write_bytes(path, text.getvalue().encode())


def _logs(run_dir: Path, episodes: int) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The rows of progress.csv and eval.csv up to the checkpoint's ``episodes`` (ResumeError
    if they do not fit it: :func:`_csv_rows`)."""
    return (
        list(_csv_rows(run_dir / "progress.csv", episodes, every_episode=True)),
        list(_csv_rows(run_dir / "eval.csv", episodes, every_episode=False)),
    )


def with_pid_reward_weights(args: Args, pid_peak_error_m: np.ndarray) -> Args:
    """``args`` with the reward's per-cylinder weights of ``--reward-weights pid``:
    w_i = sqrt(e_threshold_m2) / e_pid,i for the PID baseline's peak errors (m)."""
    weights = tuple((np.sqrt(args.reward.e_threshold_m2) / pid_peak_error_m).tolist())
    return dataclasses.replace(args, reward=dataclasses.replace(args.reward, error_weights=weights))


MAX_EPISODES = 100_000
"""Most episodes of one training: 72 times the paper's 1395 (its Table 2 run, 4-5 h on a
GPU), so a typo (``episodes = 1e9``) is refused up front instead of running for years."""
MAX_SEED = 2**32 - 1
"""Largest seed: the width every seeded generator here accepts (NumPy, PyTorch, Gymnasium)."""
MAX_TORCH_THREADS = 1024
_TYPED = {"seed": Range(ge=0), "agent_start_s": Range(ge=0), "initial_gains": Range(ge=0)}


def check_args(args: Args) -> str | None:
    """What is wrong with the options (one line naming the value and its limit), or None.

    Every field is first checked against its annotation (an integer field takes only
    integers, a float field only finite numbers: what a TOML spec's ``[train]`` table can
    get wrong that the command line cannot), then each option against its limits."""
    try:
        validate(args, _TYPED)
    except ParameterError as exc:
        return _as_option(str(exc))
    if args.case not in (1, 2):
        return f"--case must be 1 or 2, got {args.case}"
    if args.episodes > MAX_EPISODES:
        return (
            f"--episodes must be <= {MAX_EPISODES} (72x the paper's 1395-episode run), "
            f"got {args.episodes}"
        )
    if args.seed > MAX_SEED:
        return f"--seed must lie in [0, 2**32 - 1 = {MAX_SEED}], got {args.seed}"
    if not 1 <= args.torch_threads <= MAX_TORCH_THREADS:
        return f"--torch-threads must lie in [1, {MAX_TORCH_THREADS}], got {args.torch_threads}"
    if args.episodes < 0:
        return f"--episodes must be >= 0, got {args.episodes}"
    if args.episode_steps < 1:
        return f"--episode-steps must be >= 1, got {args.episode_steps}"
    if args.eval_every < 0:
        return f"--eval-every must be >= 0 (0: never), got {args.eval_every}"
    if args.error_scale_m is not None and not args.error_scale_m > 0:
        return f"--error-scale-m must be > 0 m (or None), got {args.error_scale_m}"
    if not args.max_wall_s >= 0:
        return f"--max-wall-s must be >= 0 s (0: no limit), got {args.max_wall_s}"
    if args.select_on not in SELECTION_RULES:
        return f"--select-on must be one of {sorted(SELECTION_RULES)}, got {args.select_on!r}"
    if args.num_envs < 1:
        return f"--num-envs must be >= 1, got {args.num_envs}"
    from rl.vector_env import MAX_NUM_ENVS

    if args.num_envs > MAX_NUM_ENVS:
        return f"--num-envs must be <= {MAX_NUM_ENVS}, got {args.num_envs}"
    if args.num_envs > 1 and args.reward.step_peaks:
        return (
            "--reward.k-peak, --reward.k-worst-peak and --reward.k-excess need --num-envs 1 "
            f"(the vector env samples errors at the agent steps only), got {args.num_envs}"
        )
    if args.updates_per_step is not None and update_schedule(args.updates_per_step) is None:
        return (
            f"--updates-per-step must be 0, a whole number or 1/k for a whole k, "
            f"got {args.updates_per_step}"
        )
    return _duration_problem(args) or _initial_gains_problem(args) or device_problem(args.ddpg)


def _as_option(message: str) -> str:
    """A validator message about ``Args.some_field`` as one about ``--some-field``."""
    head, sep, rest = message.partition(" = ")
    if head.startswith("Args."):
        head = "--" + head.removeprefix("Args.").replace("_", "-")
    return head + sep + rest


def _duration_problem(args: Args) -> str | None:
    """The trajectory must reach past its motion start: the metric's window begins there."""
    from stewart_pin.trajectories import TrajectoryError, paper_case

    try:
        motion_start_s = paper_case(args.case).motion_start_s
    except TrajectoryError:
        return None  # the env's own check names it
    if args.duration_s > 0 and not args.duration_s > motion_start_s:
        return (
            f"--duration-s must be > the motion start {motion_start_s:g} s of case {args.case} "
            f"(the errors are measured from there), got {args.duration_s:g}"
        )
    return None


def _initial_gains_problem(args: Args) -> str | None:
    if args.initial_gains is None or args.ddpg.initial_action is not None:
        return None
    for name, gain in zip(("kp", "ki", "kd"), args.initial_gains, strict=True):
        low, high = getattr(args.gain_box, name)
        if not low <= gain <= high:
            return (
                f"--initial-gains {name} = {gain:g} lies outside the gain box [{low:g}, "
                f"{high:g}] (--gain-box.{name})"
            )
    return None


def device_problem(config: DDPGConfig) -> str | None:
    """Why ``config.device`` cannot be used on this machine (one line), or None."""
    name = config.device
    if name in ("auto", "cpu"):
        return None
    import torch

    try:
        device = torch.device(name)
    except (RuntimeError, TypeError):
        return f"--ddpg.device {name!r} is not a PyTorch device: auto, cpu, cuda, cuda:N or mps"
    if device.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if count == 0:
            return f"--ddpg.device {name!r}: this machine's PyTorch sees no CUDA device; use cpu or auto"
        if device.index is not None and device.index >= count:
            return (
                f"--ddpg.device {name!r}: only {count} CUDA device(s), cuda:0 to cuda:{count - 1}"
            )
    elif device.type == "mps" and not torch.backends.mps.is_available():
        return f"--ddpg.device {name!r}: MPS is not available here; use cpu or auto"
    elif device.type not in ("cuda", "mps"):
        return f"--ddpg.device {name!r}: only auto, cpu, cuda, cuda:N or mps are supported"
    return None


def update_schedule(ratio: float) -> tuple[int, int] | None:
    """(update_every, updates_per_step) giving ``ratio`` updates per transition, or None."""
    if ratio >= 1 and float(ratio).is_integer():
        return 1, int(ratio)
    if ratio == 0:
        return 1, 0
    if 0 < ratio < 1 and abs(1 / ratio - round(1 / ratio)) < 1e-9:
        return round(1 / ratio), 1
    return None


RECIPE_OWNED_KEYS = ("case", "seed", "run_dir", "policy_out", "config")
"""``Args`` fields a recipe may not set: they say which run, not how to train."""


def recipe_args(case: int, config: str | None) -> Args:
    """``Args`` of ``case`` under the recipe ``config`` (a shipped name or a TOML path;
    None: the case's default, ``rl.recipes.DEFAULT_RECIPES``), before any flag."""
    from rl.recipes import RecipeError, apply_table, default_recipe, load_recipe

    name = config if config is not None else default_recipe(case)
    recipe = load_recipe(name)
    owned = sorted(set(recipe.train) & set(RECIPE_OWNED_KEYS))
    if owned:
        raise RecipeError(f"recipe {recipe.name}: [train] may not set {owned} (give them as flags)")
    return apply_table(Args(case=case, config=recipe.name), recipe.train, f"{recipe.name}: [train]")


def recipe_record(config: str | None) -> dict[str, Any] | None:
    """What config.json records of the recipe ``config`` (name, version, digest), or None."""
    from rl.recipes import load_recipe

    return None if config is None else load_recipe(config).to_dict()


def _preparse(argv: list[str]) -> tuple[int, str | None]:
    """--case and --config from the command line (they choose the defaults of the rest)."""
    import argparse

    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--case", default=str(Args.case))
    p.add_argument("--config", default=None)
    known, _ = p.parse_known_args(argv)
    try:
        case = int(known.case)
    except ValueError:  # tyro names the bad --case
        case = Args.case
    return case, known.config


def parse_args(argv: list[str]) -> Args:
    """The command line's ``Args``: the recipe (``--config``, else the case's default)
    under the flags. Raises ``rl.recipes.RecipeError`` for a bad recipe and exits
    (tyro) for a bad flag."""
    case, config = _preparse(argv)
    base = recipe_args(case, config) if case in (1, 2) else Args(case=case)
    return tyro.cli(Args, args=argv, default=base)


def main(argv: list[str]) -> int:
    from rl.recipes import RecipeError
    from stewart_pin.outputs import fail

    if "--help-all" in argv:
        argv = [a for a in argv if a != "--help-all"] + ["--help"]
    elif "-h" in argv or "--help" in argv:
        print(grouped_help(*_preparse(argv)))
        return 0
    try:
        args = parse_args(argv)
    except (RecipeError, OSError) as exc:
        return fail("train", exc)
    return train(args, command="stewart-pin train " + shlex.join(argv))


HELP_GROUPS: dict[str, tuple[str, ...]] = {
    "task": ("case", "duration_s", "agent_start_s", "episode_steps", "controller", "error_scale_m"),
    "agent": (
        "config",
        "seed",
        "privileged_critic",
        "initial_gains",
        "updates_per_step",
        "num_envs",
        "torch_threads",
    ),
    "reward": ("reward_weights",),
    "budget and selection": ("episodes", "max_wall_s", "eval_every", "select_on"),
    "output": ("run_dir", "policy_out", "save_replay", "quiet"),
}
"""The options ``stewart-pin train --help`` shows, by group (``--help-all``: every option)."""


def grouped_help(case: int, config: str | None) -> str:
    """The short help: each group's options with their values under the recipe in force,
    the nested settings as one line per table (``--help-all`` lists every option)."""
    import textwrap
    import typing

    from rl.recipes import DEFAULT_RECIPES, shipped_recipes

    try:
        base = recipe_args(case if case in (1, 2) else 1, config)
    except ValueError:
        base = Args()
    docs = _field_docs()
    intro = (
        "Train the DDPG-PID agent (Kong et al. 2025) on one of the paper's cases. The "
        "defaults are a recipe (rl/recipes/*.toml; "
        + ", ".join(f"case {c}: {n}" for c, n in DEFAULT_RECIPES.items())
        + f"); --config picks another ({', '.join(shipped_recipes())}, or a TOML file) and "
        f"flags override its fields. The values shown are {base.config}'s."
    )
    lines = ["usage: stewart-pin train [--case N] [--config RECIPE] [OPTIONS]", ""]
    lines += textwrap.wrap(intro, 88)
    hints = typing.get_type_hints(Args)
    for group, names in HELP_GROUPS.items():
        lines += ["", f"{group}:"]
        for name in names:
            flag = "--" + name.replace("_", "-")
            value = getattr(base, name)
            lines.append(f"  {flag} {_metavar(hints[name])}  (now: {value})")
            lines += textwrap.wrap(
                docs.get(name, ""), 88, initial_indent=" " * 6, subsequent_indent=" " * 6
            )
        if group == "agent":
            lines.append("  --ddpg.*  learner settings (network, optimiser, TD3, replay, noise)")
        if group == "reward":
            lines.append("  --reward.*  reward coefficients (the paper's terms, the excess term)")
            lines.append("  --gain-box.*  the gains the actions map onto (range, linear or log)")
            lines.append("  --validation.*  the validation trajectories selection scores on")
    lines += ["", "stewart-pin train --help-all: every option, with its documentation."]
    return "\n".join(lines)


def _metavar(hint: Any) -> str:
    """A short value placeholder for an Args field's type (choices for a Literal)."""
    import types
    import typing

    origin = typing.get_origin(hint)
    if origin is typing.Literal:
        return "{" + ",".join(str(a) for a in typing.get_args(hint)) + "}"
    if origin in (typing.Union, types.UnionType):
        opts = [_metavar(a) for a in typing.get_args(hint) if a is not type(None)]
        return "|".join(opts) + "|None"
    if origin is tuple:
        return " ".join(_metavar(a) for a in typing.get_args(hint))
    return {int: "INT", float: "FLOAT", str: "STR", bool: "BOOL", Path: "PATH"}.get(hint, "X")


def _field_docs() -> dict[str, str]:
    """Each Args field's first docstring sentence (the attribute docstrings tyro reads)."""
    import ast
    import inspect

    tree = ast.parse(inspect.getsource(Args))
    body = tree.body[0].body  # type: ignore[attr-defined]
    out: dict[str, str] = {}
    for node, nxt in zip(body, body[1:], strict=False):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            if isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant):
                text = " ".join(str(nxt.value.value).split()).replace("``", "")
                first = text.split(". ")[0].rstrip(".") + "."
                out[node.target.id] = first if len(first) <= 180 else first[:177] + "..."
    return out


SHIPPED_FILES = ("policy.pt", "config.json", "progress.csv", "eval.csv")
"""What ``--policy-out`` receives (a run directory with its manifest)."""

RUN_DIR_FILES = (
    "checkpoint.pt",
    "policy.pt",
    "best_policy.pt",
    "config.json",
    "progress.csv",
    "eval.csv",
    "tb",
    ".lock",
)
"""What a ``--run-dir`` holds: a folder of only these without a manifest is a training's
made before run directories had one (resumed); any other file there is refused."""


def train(args: Args, command: str = "") -> int:
    """Run (or resume) a training; the exit code (0, 2 bad input, 130 interrupted)."""
    from stewart_pin.outputs import (
        OutputError,
        check_output_path,
        check_run_dir,
        claim_run_dir,
        fail,
    )

    problem = check_args(args)
    if problem is not None:
        return fail("train", problem)
    run_dir = args.run_dir or Path("runs") / f"case{args.case}-seed{args.seed}"
    stack = contextlib.ExitStack()
    try:  # every output is checked before any work
        check_output_path(run_dir, "--run-dir")
        if args.policy_out is not None:
            if os.path.realpath(args.policy_out) == os.path.realpath(run_dir):
                raise OutputError("--policy-out must not be the --run-dir")
            check_run_dir(args.policy_out, "--policy-out", SHIPPED_FILES, kind="policy")
        claim = claim_run_dir(
            run_dir, "train", command or "stewart-pin train", "--run-dir", RUN_DIR_FILES
        )
        stack.enter_context(claim)  # the run directory, locked (a second run is refused)
    except OutputError as exc:
        return fail("train", exc)
    except KeyboardInterrupt:
        stack.close()
        return fail("train", f"interrupted; {run_dir} holds the last checkpoint, if any", 130)
    with stack:
        try:
            return _train(args, command, run_dir)
        except KeyboardInterrupt:  # outside the episode loop: nothing new was committed
            return fail("train", f"interrupted; {run_dir} holds the last checkpoint, if any", 130)
        except (OutputError, ResumeError) as exc:
            return fail("train", exc)
        except OSError as exc:  # a full disk: every file is written atomically, none is half
            return fail("train", f"cannot write in {run_dir}: {exc}; rerun to resume", 1)


def _train(args: Args, command: str, run_dir: Path) -> int:
    import torch
    from tqdm import tqdm

    from rl.checkpoint import (
        CheckpointError,
        load_agent,
        policy_payload,
        save,
        save_agent,
        save_policy,
    )
    from rl.ddpg import DDPG, run_episode, run_episodes_vec
    from rl.rollout import pid_baseline_max_abs_error_m, rollout
    from rl.selection import validation_score
    from stewart_pin.outputs import atomic_write_json, run_output

    torch.set_num_threads(max(1, args.torch_threads))
    torch.set_flush_denormal(True)  # denormal weights/moments slow CPU updates ~6x
    ckpt_path, policy_path = run_dir / "checkpoint.pt", run_dir / "policy.pt"
    best_path = run_dir / "best_policy.pt"
    try:
        eval_env = make_env(args, evaluation=True)
    except ValueError as exc:  # the env's and trajectory's own checks name the value
        print(f"stewart-pin train: {exc}", file=sys.stderr)
        return 2
    motion_start = eval_env.trajectory.motion_start_s
    baseline = pid_baseline_max_abs_error_m(eval_env, motion_start)  # remembered across runs
    validation = ValidationRollouts(args) if args.select_on == "validation" else None
    if args.reward_weights == "pid":
        args = with_pid_reward_weights(args, baseline)
    config = {
        "command": command,
        "env_id": ENV_ID,
        "env_kwargs": env_kwargs(args),
        "args": args_to_dict(args),
        "recipe": recipe_record(args.config),
    }
    env = make_env(args)
    venv = None
    if args.num_envs > 1:
        from gymnasium.vector import AutoresetMode

        from rl.vector_env import StewartPIDVectorEnv

        venv = StewartPIDVectorEnv(
            args.num_envs,
            max_episode_steps=args.episode_steps,
            autoreset_mode=AutoresetMode.DISABLED,
            **env_kwargs(args),
        )
    ddpg_config = dataclasses.replace(args.ddpg, seed=args.seed)
    if args.privileged_critic and ddpg_config.actor_inputs is None:
        from rl.env import OBS_DIM

        ddpg_config = dataclasses.replace(ddpg_config, actor_inputs=OBS_DIM)
    if args.updates_per_step is not None:
        schedule = update_schedule(args.updates_per_step)
        assert schedule is not None  # a ratio without a schedule was refused above
        every, per = schedule
        ddpg_config = dataclasses.replace(ddpg_config, update_every=every, updates_per_step=per)
    if args.initial_gains is not None and ddpg_config.initial_action is None:
        from rl.env import action_from_gains

        initial_action = action_from_gains(*args.initial_gains, eval_env.gain_box)
        ddpg_config = dataclasses.replace(
            ddpg_config, initial_action=tuple(np.clip(initial_action, -0.98, 0.98).tolist())
        )
    best: dict[str, Any] | None = None  # the best evaluated policy's file payload
    if ckpt_path.exists():
        try:
            agent, extra = load_agent(
                ckpt_path, ENV_ID, env.observation_space, env.action_space, kind="agent"
            )
        except CheckpointError as exc:
            print(
                f"stewart-pin train: cannot resume: {exc} (move it away to start afresh)",
                file=sys.stderr,
            )
            return 2
        differ = _config_differences(agent.config.to_dict(), ddpg_config.to_dict())
        if differ:
            print(
                f"stewart-pin train: cannot resume {ckpt_path}: its DDPG settings differ from "
                f"those given now ({'; '.join(differ)}); give the same settings or another "
                "--run-dir",
                file=sys.stderr,
            )
            return 2
        progress, evals = _logs(run_dir, agent.episodes)  # checked before anything is written
        wall_offset = float(extra.get("wall_s", 0.0))
        print(f"resuming {ckpt_path} at episode {agent.episodes} (step {agent.global_step})")
        carries_best = "best_policy" in extra  # checkpoints before this layout do not
        best = extra.pop("best_policy", None)
        # the checkpoint is the commit: the policy files are rewritten from it, so a kill
        # between the checkpoint and the policies (or policies ahead of it) changes nothing
        save_policy(policy_path, agent, ENV_ID, extra=extra)
        if best is not None:
            save(best_path, best)
        elif carries_best:  # no evaluation had been made: a best_policy.pt is from later
            best_path.unlink(missing_ok=True)
        if extra.get("env_kwargs") != config["env_kwargs"]:
            print(
                "warning: the env settings differ from the checkpoint's; the episodes from "
                f"now on use the new ones (checkpoint: {extra.get('env_kwargs')}, now: "
                f"{config['env_kwargs']}), and config.json records only the new ones",
                file=sys.stderr,
            )
        if not np.allclose(extra["baseline_max_abs_error_m"], baseline, rtol=1e-9):
            print(
                "warning: the plant changed since the checkpoint (PID errors "
                f"{np.round(1e3 * np.asarray(extra['baseline_max_abs_error_m']), 4)} mm then, "
                f"{np.round(1e3 * baseline, 4)} mm now)",
                file=sys.stderr,
            )
    else:
        agent = DDPG(env.observation_space, env.action_space, ddpg_config)
        progress, evals = _logs(run_dir, agent.episodes)
        wall_offset = 0.0
    config["baseline_max_abs_error_m"] = baseline.tolist()
    atomic_write_json(run_dir / "config.json", config)

    from torch.utils.tensorboard import SummaryWriter

    # TensorBoard drops on loading the events at steps >= purge_step of earlier event
    # files: those after the checkpoint (from a run killed after logging an episode and
    # before committing it). The checkpoint's own step is its last committed episode's and
    # stays; a fresh run purges everything an earlier run left in tb/.
    purge_step = agent.global_step + 1 if agent.episodes > 0 else 0
    writer = SummaryWriter(str(run_dir / "tb"), purge_step=purge_step)
    start = time.perf_counter()

    def wall() -> float:
        """The run's wall time, s: this invocation's and the checkpoint's before it."""
        return wall_offset + time.perf_counter() - start

    def evaluate() -> dict[str, Any]:
        ro = rollout(eval_env, agent.policy)
        err = ro.max_abs_error_m(motion_start)
        red = 1.0 - err / baseline
        row = {"episode": agent.episodes, "wall_s": round(wall(), 2), "return": ro.episode_return}
        row.update({f"max_abs_error_m_{i + 1}": err[i] for i in range(6)})
        row.update({f"reduction_{i + 1}": red[i] for i in range(6)})
        row["min_reduction"] = float(red.min())
        if validation is not None:
            row["val_score"] = validation_score(
                validation.max_abs_error_m(agent.policy, motion_start),
                validation.pid_max_abs_error_m,
            )
            writer.add_scalar("eval/val_score", row["val_score"], agent.global_step)
        for i in range(6):
            writer.add_scalar(f"eval/reduction_{i + 1}", red[i], agent.global_step)
        writer.add_scalar("eval/min_reduction", red.min(), agent.global_step)
        writer.add_scalar("eval/return", ro.episode_return, agent.global_step)
        return row

    select_key = "val_score" if args.select_on == "validation" else "min_reduction"
    best_score = max(
        (float(r[select_key]) for r in evals if r.get(select_key) not in (None, "")),
        default=-np.inf,
    )
    save_best = False
    bar = tqdm(
        total=args.episodes,
        initial=agent.episodes,
        disable=args.quiet,
        unit="ep",
        desc=f"case {args.case}",
        dynamic_ncols=True,
    )
    interrupted = False
    committed = agent.episodes  # the episode the checkpoint on disk holds
    try:
        while agent.episodes < args.episodes:
            if args.max_wall_s and time.perf_counter() - start >= args.max_wall_s:
                print(
                    f"wall-time budget of {args.max_wall_s} s reached at episode "
                    f"{agent.episodes} of {args.episodes}; run the same command to continue"
                )
                break
            n_par = args.num_envs
            terms: list[dict[str, float]] = [{} for _ in range(n_par)]
            errors: list[list[np.ndarray]] = [[] for _ in range(n_par)]

            def on_step(
                j: int,
                info: dict[str, Any],
                terms: list[dict[str, float]] = terms,
                errors: list[list[np.ndarray]] = errors,
            ) -> None:
                for k, v in info.items():
                    if k.startswith("reward/"):
                        terms[j][k] = terms[j].get(k, 0.0) + v
                if info["t_s"] >= motion_start - 1e-9:
                    errors[j].append(np.abs(info["error_m"]))

            t0, u0, first_episode = time.perf_counter(), agent.updates, agent.episodes
            seed = args.seed + agent.episodes
            if venv is None:
                results = [
                    run_episode(
                        env, agent, seed=seed, learn=True, step_callback=partial(on_step, 0)
                    )
                ]
            else:
                results = run_episodes_vec(venv, agent, seed=seed, step_callback=on_step)
            dt = time.perf_counter() - t0
            for j, result in enumerate(results):
                max_err = float(np.max(errors[j])) if errors[j] else float("nan")
                row = {
                    "episode": first_episode + j + 1,
                    "global_step": agent.global_step,
                    "updates": agent.updates,
                    "return": result.episode_return,
                    "length": result.length,
                    "terminated": int(result.terminated),
                    "failure": result.last_info.get("failure", "") if result.terminated else "",
                    "reward_position": terms[j].get("reward/position", 0.0),
                    "reward_max_error": terms[j].get("reward/max_error", 0.0),
                    "reward_coupling": terms[j].get("reward/coupling", 0.0),
                    "reward_over_travel": terms[j].get("reward/over_travel", 0.0),
                    "max_abs_error_mm": 1e3 * max_err,
                    "sigma": agent.noise.sigma,
                    "loss_critic": result.losses.get("loss/critic", ""),
                    "loss_actor": result.losses.get("loss/actor", ""),
                    "q_mean": result.losses.get("q/mean", ""),
                    "episode_wall_s": round(dt, 3),
                    "env_steps_per_s": round(sum(r.length for r in results) / dt, 2),
                    "updates_per_s": round((agent.updates - u0) / dt, 2),
                    "wall_s": round(wall(), 2),
                }
                progress.append(row)
                step = agent.global_step
                writer.add_scalar("charts/episode_return", result.episode_return, step)
                writer.add_scalar("charts/max_abs_error_mm", 1e3 * max_err, step)
                writer.add_scalar("charts/sigma", agent.noise.sigma, step)
                for k, v in terms[j].items():
                    writer.add_scalar(k, v, step)
                for k, v in result.losses.items():
                    writer.add_scalar(k, v, step)
            due = args.eval_every and (
                agent.episodes // args.eval_every > first_episode // args.eval_every
                or agent.episodes >= args.episodes
            )
            if due:
                evals.append(evaluate())
                if evals[-1][select_key] > best_score:
                    best_score = evals[-1][select_key]
                    save_best = True
                bar.set_postfix_str(
                    f"R={result.episode_return:.3g} min_red={evals[-1]['min_reduction']:+.1%}"
                )
            else:
                bar.set_postfix_str(f"R={result.episode_return:.3g} |e|max={1e3 * max_err:.2f}mm")
            bar.update(len(results))
            # Order of the writes: the logs (truncated to the checkpoint on resume), then
            # the checkpoint, which commits the episode and carries the best policy, then
            # the policy files derived from it (rewritten from it on resume). A stop
            # between any two writes resumes exactly as an uninterrupted run goes on.
            _write_csv(run_dir / "progress.csv", PROGRESS_FIELDS, progress)
            _write_csv(run_dir / "eval.csv", EVAL_FIELDS, evals)
            extra = {
                "wall_s": wall(),
                "baseline_max_abs_error_m": baseline.tolist(),
                "env_kwargs": env_kwargs(args),
            }
            if save_best:
                best_extra = {
                    **extra,
                    "selected_at_episode": agent.episodes,
                    "selection_rule": SELECTION_RULES[args.select_on],
                    "selection_score": best_score,
                }
                best = policy_payload(agent, ENV_ID, extra=best_extra)
            save_agent(
                ckpt_path,
                agent,
                ENV_ID,
                include_buffer=args.save_replay,
                extra={**extra, "best_policy": best},
            )
            committed = agent.episodes
            save_policy(policy_path, agent, ENV_ID, extra=extra)
            if save_best and best is not None:  # best is set above whenever save_best
                save(best_path, best)
                save_best = False
            writer.flush()
    except KeyboardInterrupt:
        interrupted = True
        print(
            f"\ninterrupted: {ckpt_path} holds episode {committed}; run the same command to resume",
            file=sys.stderr,
        )
    finally:
        bar.close()
        writer.close()
    if not interrupted and args.policy_out is not None and policy_path.exists():
        shipped = run_output(args.policy_out, command, "--policy-out", SHIPPED_FILES, "policy")
        with shipped as stage:
            # the shipped policy is the best evaluated one by the --select-on rule, the
            # last one if there was no evaluation
            shutil.copy2(best_path if best_path.exists() else policy_path, stage / "policy.pt")
            for name in SHIPPED_FILES[1:]:
                if (run_dir / name).exists():
                    shutil.copy2(run_dir / name, stage / name)
    return 130 if interrupted else 0


class ValidationRollouts:
    """The validation trajectories of a run (``args.validation``) and the paper PID's max
    |e| on each (on the grid ``args.validation.grid``: the 1 ms record grid by default),
    with the policy rollouts the ``validation`` rule scores. On the record grid, and with
    the running-peak terms ``k_peak`` and ``k_worst_peak`` (single-env only: they put the
    running peaks into the privileged observation), they run in one single env after
    another; on the agent-step grid otherwise, as the plants of one vector env
    (``batch_max_abs_error_m``: one compiled call and one batched policy call per step
    for all). The excess term (``k_excess``) is left out of these envs'
    reward: the errors and observations do not depend on the reward, and only the
    errors are scored."""

    def __init__(self, args: Args) -> None:
        from gymnasium.vector import AutoresetMode

        from rl.env import StewartPIDEnv
        from rl.rollout import pid_baseline_max_abs_error_m
        from rl.vector_env import StewartPIDVectorEnv

        trajectories = args.validation.trajectories(args.case, args.duration_s)
        r = args.reward
        kwargs = env_kwargs(dataclasses.replace(args, reward=dataclasses.replace(r, k_excess=0.0)))
        self.venv: StewartPIDVectorEnv | None = None
        if r.running_peaks or args.validation.grid == "record":
            record = args.validation.grid == "record"
            self.envs = [
                StewartPIDEnv(**{**kwargs, "trajectory": t}, record=record) for t in trajectories
            ]
        else:
            self.venv = StewartPIDVectorEnv(
                len(trajectories),
                env_kwargs=[{"trajectory": traj} for traj in trajectories],
                autoreset_mode=AutoresetMode.DISABLED,
                **kwargs,
            )
            self.envs = self.venv.envs
        # on fresh envs of the same settings: remembered by digest (a plant the vector env
        # has already touched, e.g. its first, would be rolled out again at every start)
        self.pid_max_abs_error_m = [
            pid_baseline_max_abs_error_m(
                StewartPIDEnv(**{**kwargs, "trajectory": traj}), traj.motion_start_s
            )
            for traj in trajectories
        ]

    def max_abs_error_m(
        self, act: Callable[[np.ndarray], np.ndarray], from_s: float
    ) -> list[np.ndarray]:
        """Per validation trajectory, max |e| at t >= ``from_s`` under ``act`` (6,) m."""
        from rl.rollout import batch_max_abs_error_m, rollout

        if self.venv is not None:
            return list(batch_max_abs_error_m(self.venv, act, from_s))
        return [rollout(env, act).max_abs_error_m(from_s) for env in self.envs]


def _config_differences(saved: dict[str, Any], given: dict[str, Any]) -> list[str]:
    """'key: saved -> given' for each DDPG setting that differs (the device may change)."""
    keys = sorted((set(saved) | set(given)) - {"device"})
    return [
        f"{k}: {saved.get(k)!r} -> {given.get(k)!r}" for k in keys if saved.get(k) != given.get(k)
    ]


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
