"""Real-time factor of the coupled simulator under a controller of the ladder: case 2, one core.

Production path (compiled RK4 kernel, PID inside, legs' dynamics held per agent step)
against the naive baseline measured in the same run: a Python right-hand side calling
Pinocchio's closed-chain dynamics at every evaluation, handed to
``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-8) — the approach the issue quotes at
~0.5× real time.  The baseline runs a short window of the sinusoidal phase (it is slow);
the production path runs the whole 20 s and the same window, best of ``--repeat``.

``--controller`` picks the rung of the controller ladder (:mod:`stewart_pin.controllers`)
both paths run; the feedforward's reference side (built once per trajectory, before the
run) is timed separately as ``set-up``.

Run: ``python benchmarks/bench_controllers.py [--controller pid+ff+load]`` (numba compiles on
the first call; the warm-up run is excluded).  Pin to one core with ``taskset -c 0`` for a
strict one-core figure.
Every figure is given twice: against wall time, and against the process's CPU time (what
one core delivers when it is not shared: on a loaded machine the wall figure falls with
the share of the core the benchmark gets, the CPU-time figure does not).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Literal

import numpy as np
import tyro

from stewart_pin.model import StewartModel
from stewart_pin.simulator import Simulator, SimulatorConfig, simulate_reference
from stewart_pin.trajectories import Trajectory, paper_case, paper_sine


@dataclass
class Args:
    duration_s: float = 20.0
    """Production run length (the paper's case 2), s."""
    baseline_s: float = 1.0
    """Length of the window both paths run for the ratio (sinusoid from t = 0.1 s), s."""
    repeat: int = 3
    """Production repetitions (best taken)."""
    controller: Literal["pid", "pid+ff", "pid+ff+load", "pid+ff+load+preview"] = "pid"
    """Controller both paths run."""


def production_rtf(traj, model, repeat: int, controller: str = "pid") -> tuple[float, float, float]:
    """(wall, CPU-time) real-time factors of the production path, best of ``repeat``, and
    the set-up's CPU seconds (the Simulator with its controller's reference side)."""
    best, best_cpu, setup = np.inf, np.inf, np.inf
    for _ in range(repeat):
        cpu = time.process_time()
        sim = Simulator(traj, model=model, record=False, controller=controller)
        setup = min(setup, time.process_time() - cpu)
        start, cpu = time.perf_counter(), time.process_time()
        sim.run()
        best = min(best, time.perf_counter() - start)
        best_cpu = min(best_cpu, time.process_time() - cpu)
    return traj.duration_s / best, traj.duration_s / best_cpu, setup


def main(args: Args) -> None:
    model = StewartModel()
    case2 = paper_case(2, duration_s=args.duration_s)
    Simulator(paper_case(2, duration_s=0.2), model=model, controller=args.controller).run()
    rtf, rtf_cpu, setup = production_rtf(case2, model, args.repeat, args.controller)
    window = Trajectory(
        (paper_sine(0.06, np.radians(3.44), 0.525 * np.pi),),
        duration_s=args.baseline_s,
        rise_s=0.0,
        motion_start_s=0.1,
    )
    rtf_window, rtf_window_cpu, _ = production_rtf(window, model, args.repeat, args.controller)
    start, cpu = time.perf_counter(), time.process_time()
    simulate_reference(window, rtol=1e-8, atol=1e-10, model=model, controller=args.controller)
    baseline = args.baseline_s / (time.perf_counter() - start)
    baseline_cpu = args.baseline_s / (time.process_time() - cpu)
    cfg = SimulatorConfig()
    print(
        f"production: case 2, {args.duration_s:g} s under {args.controller}: {rtf:.1f}x real time "
        f"({rtf_cpu:.1f}x per CPU-second; RK4 {cfg.substep_s * 1e3:g} ms, PID "
        f"{cfg.pid_period_s * 1e3:g} ms, mechanics {cfg.mechanics_period_s * 1e3:g} ms); "
        f"set-up {setup:.2f} CPU-s"
    )
    print(
        f"window of {args.baseline_s:g} s (sinusoid from mid pose): production {rtf_window:.1f}x, "
        f"naive solve_ivp + Pinocchio every call {baseline:.2f}x; ratio {rtf_window / baseline:.0f} "
        f"(CPU time: {rtf_window_cpu:.1f}x, {baseline_cpu:.2f}x, ratio {rtf_window_cpu / baseline_cpu:.0f})"
    )


if __name__ == "__main__":
    main(tyro.cli(Args))
