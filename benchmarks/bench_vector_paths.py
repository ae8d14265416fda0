"""The vector env's two compiled paths per plant-step, by batch size: where SIMD pays.

``StewartPIDVectorEnv`` steps its plants either vectorised across plants (``simd=True``,
:func:`stewart_pin.batch_kernels.advance_many_batched`) or one after another
(``simd=False``, the single simulator's compiled step in a loop). For each batch size the
script times ``--steps`` agent steps of case 2 from t = 5 s with the paper's PID gains
through both, in CPU seconds of this process (one core; numba is single-threaded),
interleaved over ``--repeat`` rounds (best of each), and prints ms per plant-step and the
ratio. ``simd=None`` (the default) picks SIMD from ``rl.vector_env.SIMD_MIN_PLANTS``
plants on.

Usage: ``python benchmarks/bench_vector_paths.py [--sizes 2 4 8 16] [--steps 100]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[2, 3, 4, 6, 8, 12, 16])
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()

    from rl.env import action_from_gains
    from rl.vector_env import SIMD_MIN_PLANTS, StewartPIDVectorEnv

    print(
        f"plants  SIMD ms/plant-step  loop ms/plant-step  loop/SIMD   (default SIMD from {SIMD_MIN_PLANTS})"
    )
    for n in args.sizes:
        envs = {
            simd: StewartPIDVectorEnv(n, case=2, agent_start_s=5.0, simd=simd)
            for simd in (True, False)
        }
        action = action_from_gains(8000.0, 0.1, 0.1, envs[True].envs[0].gain_box)
        actions = np.tile(action.astype(np.float32), (n, 1))
        for venv in envs.values():  # compile, first reset
            venv.reset(seed=0)
            venv.step(actions)
        best = {simd: np.inf for simd in envs}
        for _ in range(args.repeat):
            for simd, venv in envs.items():
                venv.reset(seed=0)
                t0 = time.process_time()
                for _ in range(args.steps):
                    venv.step(actions)
                best[simd] = min(best[simd], time.process_time() - t0)
        ms = {simd: 1e3 * t / (n * args.steps) for simd, t in best.items()}
        print(f"{n:6d}  {ms[True]:18.3f}  {ms[False]:18.3f}  {ms[False] / ms[True]:9.2f}")


if __name__ == "__main__":
    main()
