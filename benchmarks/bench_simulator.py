"""Real-time factor of the coupled simulator: case 2 under the paper's PID, one core.

Production path (compiled RK4 kernel, PID inside, legs' dynamics held per agent step)
against the naive baseline measured in the same run: a Python right-hand side calling
Pinocchio's closed-chain dynamics at every evaluation, handed to
``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-8) — the approach the issue quotes at
~0.5× real time.  The baseline runs a short window of the sinusoidal phase (it is slow);
the production path runs the whole 20 s and the same window, best of ``--repeat``.

Speed-up of issue 11 (the 1 ms RK4 step and the cheaper right-hand side) in the same run:
the production defaults against today's settings (RK4 0.5 ms, no refinement at the
stops) on the current code, and, with ``--baseline-commit REF``, against REF's code with
its own defaults (extracted by ``git archive`` into a temporary directory, timed in a
subprocess, interleaved with the current code's runs). With a baseline commit it also
reports the largest relative difference of the per-cylinder max errors between REF's
code and this code at REF's settings: the cheaper right-hand side's equivalence.

The issue-11 target ("2x today's speed") is measured against the code before issue 11
(commit 129ce1e: RK4 0.5 ms, the quarter power, the legs refreshed by Pinocchio):
``taskset -c 0 python benchmarks/bench_simulator.py --baseline-commit 129ce1e``.  The
defaults against the legs refreshed by Pinocchio (``leg_dynamics="pinocchio"``) are
printed too.  A run shorter than 5 s compares the errors over the whole run (the paper's
window starts at 5 s).

Run: ``python benchmarks/bench_simulator.py [--baseline-commit main]`` (numba compiles on the
first call; the warm-up run is excluded).  Pin to one core with ``taskset -c 0`` for a strict one-core figure.
Every figure is given twice: against wall time, and against the process's CPU time (what
one core delivers when it is not shared: on a loaded machine the wall figure falls with
the share of the core the benchmark gets, the CPU-time figure does not).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import tyro
from bench_controllers import Args as ReferenceArgs
from bench_controllers import main as versus_reference


@dataclass
class Args:
    duration_s: float = 20.0
    """Production run length (the paper's case 2), s."""
    baseline_s: float = 1.0
    """Length of the window both paths run for the ratio (sinusoid from t = 0.1 s), s."""
    repeat: int = 3
    """Production repetitions (best taken)."""
    baseline_commit: str | None = None
    """A commit whose code (with its defaults) is timed as the baseline, e.g. ``main``."""


TODAY = {"substep_s": 5e-4, "end_stop_refine": 1}
"""The settings before issue 11: RK4 0.5 ms everywhere."""
PINOCCHIO_LEGS = {"leg_dynamics": "pinocchio"}
"""The defaults with the legs' dynamics refreshed by Pinocchio from Python (the path
before the compiled refresh)."""

_TIMING = """
import json, sys, time
from stewart_pin.model import StewartModel
from stewart_pin.simulator import Simulator, SimulatorConfig
from stewart_pin.trajectories import paper_case
model = StewartModel()
Simulator(paper_case(2, duration_s=0.2), model=model).run()
cfg = SimulatorConfig(**json.loads(sys.argv[2]))
best, errors = float("inf"), None
for _ in range(int(sys.argv[3])):
    sim = Simulator(paper_case(2, duration_s=float(sys.argv[1])), model=model, config=cfg)
    cpu = time.process_time()
    sim.run()
    best = min(best, time.process_time() - cpu)
    # the paper's metric window starts at 5 s; a shorter run is compared over all of it
    start = 5.0 if float(sys.argv[1]) > 5.0 else 0.0
    errors = sim.recording().max_abs_error_m(start).tolist()
print(json.dumps({"cpu_s": best, "max_abs_error_m": errors}))
"""


def timed_case2(tree: str, duration_s: float, settings: dict, repeat: int) -> dict:
    """Best CPU time of case 2 under PID and its max errors, run by the code in ``tree``."""
    import json
    import os
    import subprocess
    import sys

    env = dict(os.environ, PYTHONPATH=tree)
    out = subprocess.run(
        [sys.executable, "-c", _TIMING, str(duration_s), json.dumps(settings), str(repeat)],
        env=env,
        cwd=tree,
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def versus_baseline(args: Args) -> None:
    """This code's defaults, this code at today's settings, and the baseline commit."""
    import subprocess
    import tempfile
    from pathlib import Path

    here = str(Path(__file__).resolve().parents[1])
    with tempfile.TemporaryDirectory() as base:
        if args.baseline_commit is not None:
            archive = subprocess.run(
                ["git", "-C", here, "archive", args.baseline_commit],
                check=True,
                capture_output=True,
            ).stdout
            subprocess.run(["tar", "-x", "-C", base], input=archive, check=True)
        runs: dict[str, list[dict]] = {}
        for _ in range(args.repeat):  # interleaved: a busy machine slows all alike
            runs.setdefault("now", []).append(timed_case2(here, args.duration_s, {}, 1))
            runs.setdefault("today", []).append(timed_case2(here, args.duration_s, TODAY, 1))
            runs.setdefault("pinocchio", []).append(
                timed_case2(here, args.duration_s, PINOCCHIO_LEGS, 1)
            )
            if args.baseline_commit is not None:
                runs.setdefault("base", []).append(timed_case2(base, args.duration_s, {}, 1))
    best = {k: min(r["cpu_s"] for r in v) for k, v in runs.items()}
    rtf = {k: args.duration_s / v for k, v in best.items()}
    print(
        f"case 2, {args.duration_s:g} s under PID, per CPU-second: defaults {rtf['now']:.1f}x, "
        f"today's settings (RK4 0.5 ms) {rtf['today']:.1f}x: ratio {rtf['now'] / rtf['today']:.2f}"
    )
    print(
        f"  legs' dynamics refreshed by Pinocchio from Python {rtf['pinocchio']:.1f}x: compiled "
        f"refresh / Pinocchio {rtf['now'] / rtf['pinocchio']:.2f}"
    )
    if "base" in rtf:
        e_base = np.array(runs["base"][0]["max_abs_error_m"])
        e_today = np.array(runs["today"][0]["max_abs_error_m"])
        e_now = np.array(runs["now"][0]["max_abs_error_m"])
        print(
            f"  baseline commit {args.baseline_commit} (its code and defaults) {rtf['base']:.1f}x: "
            f"ratio {rtf['now'] / rtf['base']:.2f}; its code vs this code at its settings: max "
            f"errors differ by {np.max(np.abs(e_today - e_base) / e_base):.1e} (relative); "
            f"the defaults vs it by {np.max(np.abs(e_now - e_base)) * 1e6:.3f} µm"
        )


def main(args: Args) -> None:
    versus_baseline(args)
    # production against the reference path, in the same run (bench_controllers, under PID)
    versus_reference(
        ReferenceArgs(duration_s=args.duration_s, baseline_s=args.baseline_s, repeat=args.repeat)
    )


if __name__ == "__main__":
    main(tyro.cli(Args))
