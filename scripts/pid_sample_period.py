"""Which PID sample period reproduces the paper?  (README, "Clocks".)

For each sample period, runs both paper cases under the paper's PID (8000, 0.1, 0.1) and
under kp = 11000, and prints the ratio of our maximum errors to the paper's PID row and
the reduction that raising kp brings.  Usage: ``python scripts/pid_sample_period.py``.
"""

from __future__ import annotations

import numpy as np

from stewart_pin.simulator import Simulator, SimulatorConfig
from stewart_pin.trajectories import paper_case

PAPER_PID_MAX_ERROR_M = {
    1: np.array([0.00020, 0.00030, 0.00045, 0.00024, 0.00005, 0.00027]),
    2: np.array([0.00233, 0.00414, 0.00532, 0.00278, 0.00081, 0.00305]),
}


def max_error_m(case: int, period_s: float, kp: float) -> np.ndarray:
    sim = Simulator(paper_case(case), config=SimulatorConfig(pid_period_s=period_s))
    sim.run(kp, 0.1, 0.1)
    return sim.recording().max_abs_error_m()


def main() -> None:
    print("period_s case  ratio to paper (min..max)  reduction kp 8000->11000 (min..max)")
    for period in (0.02, 0.005, 0.001):
        for case in (1, 2):
            base = max_error_m(case, period, 8000.0)
            high = max_error_m(case, period, 11000.0)
            ratio = base / PAPER_PID_MAX_ERROR_M[case]
            cut = 1.0 - high / base
            print(
                f"{period:8.3f} {case:4d}  {ratio.min():.2f}..{ratio.max():.2f}"
                f"                 {cut.min():+.1%}..{cut.max():+.1%}  per cylinder {np.round(cut, 3)}"
            )


if __name__ == "__main__":
    main()
