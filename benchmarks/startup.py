"""Where each ``stewart-pin`` sub-command's start-up goes: CPU seconds per phase.

Each command runs in a fresh interpreter (a child of this script) and reports the CPU
seconds (``time.process_time``) of its phases; start-up is everything before the work the
user asked for (the simulation, the training's first episode, the comparison's rollouts):

``help``
    ``stewart-pin --help`` and ``--version`` (the whole process, interpreter included);
``simulate``
    imports (CLI, simulator, controllers), the Pinocchio model (import and build of a
    :class:`~stewart_pin.model.StewartModel`), the numba kernels (loaded from the cache in
    ``__pycache__``, or compiled if a kernel's source changed since it was written) —
    the start-up —, then the 6 s of case 2 under PID, the recording's metrics and the
    figures (matplotlib);
``train``
    in ``rl.train._train``'s order: imports (torch, the package, tensorboard's writer),
    the evaluation env and the paper PID's baseline (a rollout, or the value remembered
    by an earlier run: ``rl.rollout.pid_baseline_max_abs_error_m``; the first simulation
    also loads the numba kernels), the validation set (trajectories, envs, PID
    baselines), the training env and its first reset, the learner (``DDPG(...)``; its
    optimisers, and with them ``torch._dynamo``, are built at the first update), the
    TensorBoard writer;
``compare``
    imports (torch, ``rl.compare``), the policy and its env, then the whole comparison
    (``stewart-pin compare --case N``: rollouts — remembered by digest after a first
    run, ``rl.rollout.remembered_rollout`` —, report and figures) in the same process.

``--cold`` runs the children with an empty ``NUMBA_CACHE_DIR`` and an empty
``STEWART_PIN_CACHE`` (what the first run after an edit of a kernel's source pays; the
kernels compile);  without it both caches are used as found (run once before to fill
them: warm).  Usage::

    python benchmarks/startup.py                       # every command, warm
    python benchmarks/startup.py --command simulate --cold
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = ("help", "simulate", "train", "compare")


class _Phases:
    """CPU seconds between successive marks, in this process."""

    def __init__(self) -> None:
        self.rows: list[tuple[str, float, bool]] = []
        self._t = time.process_time()

    def mark(self, name: str, startup: bool = True) -> None:
        now = time.process_time()
        self.rows.append((name, now - self._t, startup))
        self._t = now


def simulate_phases(case: int) -> list[tuple[str, float, bool]]:
    p = _Phases()
    import stewart_pin.cli  # noqa: F401
    import stewart_pin.simulate_cli  # noqa: F401
    from stewart_pin.controllers import Controller  # noqa: F401
    from stewart_pin.simulator import Simulator
    from stewart_pin.trajectories import paper_case

    p.mark("imports (CLI, tyro, simulator, controllers, numba)")
    from stewart_pin.model import StewartModel

    model = StewartModel()
    p.mark("Pinocchio model (import, URDF, build)")
    sim = Simulator(paper_case(case, 6.0), model=model)
    sim.reset()
    sim.step()
    p.mark("numba kernels (cache load) + first step")
    sim.run()
    p.mark("simulation: 6 s of the case under PID", startup=False)
    rec = sim.recording()
    rec.metrics(start_s=sim.trajectory.motion_start_s)
    p.mark("recording + metrics", startup=False)
    from stewart_pin.plots import plot_run

    with tempfile.TemporaryDirectory() as d:
        plot_run(rec, Path(d), start_s=sim.trajectory.motion_start_s)
    p.mark("figures (matplotlib import + plot_run)", startup=False)
    return p.rows


def train_phases(case: int) -> list[tuple[str, float, bool]]:
    p = _Phases()
    import torch  # noqa: F401
    from torch.utils.tensorboard import SummaryWriter

    from rl.ddpg import DDPG
    from rl.rollout import baseline_cache_dir, pid_baseline_max_abs_error_m
    from rl.train import Args, ValidationRollouts, make_env

    p.mark("imports (torch, package, tensorboard)")
    args = Args(case=case)
    eval_env = make_env(args, evaluation=True)
    start = eval_env.trajectory.motion_start_s
    pid_baseline_max_abs_error_m(eval_env, start)
    p.mark(f"eval env + PID baseline (numba kernels loaded; remembered in {baseline_cache_dir()})")
    ValidationRollouts(args)
    p.mark(f"validation set: {len(args.validation.seeds)} trajectories, envs, PID baselines")
    env = make_env(args)
    env.reset(seed=0)
    p.mark("training env + first reset")
    agent = DDPG(env.observation_space, env.action_space, args.ddpg)
    p.mark("learner (DDPG(); optimisers built at the first update)")
    with tempfile.TemporaryDirectory() as d:
        SummaryWriter(d).close()
    p.mark("TensorBoard writer")
    agent.actor_optimizer.zero_grad()
    agent.critic_optimizer.zero_grad()
    p.mark("first update's optimisers (torch._dynamo import)", startup=False)
    return p.rows


def compare_phases(case: int) -> list[tuple[str, float, bool]]:
    p = _Phases()
    import torch  # noqa: F401

    from rl.compare import Args, compare, default_policy, load_policy_for_case

    p.mark("imports (torch, rl.compare)")
    load_policy_for_case(default_policy(case), case, record=True)
    p.mark("policy file, agent and env")
    import contextlib
    import io

    with tempfile.TemporaryDirectory() as d, contextlib.redirect_stdout(io.StringIO()):
        compare(Args(case=case, out=Path(d)), Path(d))
    p.mark("the comparison (loads the policy again; rollouts, report, figures)", startup=False)
    return p.rows


def help_rows() -> list[tuple[str, float, bool]]:
    rows = []
    for flag in ("--help", "--version"):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run(
            [sys.executable, "-m", "stewart_pin", flag],
            check=True,
            stdout=subprocess.DEVNULL,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
        )
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        rows.append((f"stewart-pin {flag} (whole process, interpreter included)", cpu, True))
    return rows


PHASES = {"simulate": simulate_phases, "train": train_phases, "compare": compare_phases}


def run_child(command: str, case: int, env: dict[str, str]) -> list[tuple[str, float, bool]]:
    """The phases of ``command`` measured in a fresh interpreter."""
    cmd = [sys.executable, __file__, "--command", command, "--case", str(case), "--child"]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return [tuple(r) for r in json.loads(out.strip().splitlines()[-1])]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--command", choices=[*COMMANDS, "all"], default="all")
    p.add_argument("--case", type=int, default=2)
    p.add_argument("--cold", action="store_true", help="empty numba and baseline caches")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        print(json.dumps(PHASES[args.command](args.case)))
        return
    commands = COMMANDS if args.command == "all" else (args.command,)
    with tempfile.TemporaryDirectory() as numba_cache, tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
        if args.cold:
            env.update(NUMBA_CACHE_DIR=numba_cache, STEWART_PIN_CACHE=cache)
        label = "cold: empty numba and baseline caches" if args.cold else "warm: caches as found"
        print(f"stewart-pin start-up, case {args.case} ({label}), CPU seconds:")
        for command in commands:
            rows = help_rows() if command == "help" else run_child(command, args.case, env)
            print(f"{command}:")
            for name, s, startup in rows:
                print(f"  {s:7.2f}  {name}{'' if startup else '  [work, not start-up]'}")
            if command != "help":
                total = sum(s for _, s, startup in rows if startup)
                print(f"  {total:7.2f}  start-up (phases above not marked as work)")


if __name__ == "__main__":
    main()
