"""Calibration: the paper's fixed-gain PID errors (REFERENCE.md results table), both cases.

Bounds of issue 3: each of the 12 per-cylinder max |error| over t ≥ 5 s within a factor
of 2 of the paper's PID rows, the median of the 12 ratios in [0.75, 1.33], cylinder 3
the largest and cylinder 5 the smallest error in both cases.
"""

import numpy as np
import pytest

from stewart_pin.pid import PAPER_GAINS
from stewart_pin.simulator import Simulator
from stewart_pin.trajectories import paper_case

PAPER_PID_M = {
    1: np.array([-0.00020, 0.00030, -0.00045, -0.00024, 0.00005, -0.00027]),
    2: np.array([-0.00233, -0.00414, -0.00532, -0.00278, 0.00081, -0.00305]),
}


@pytest.fixture(scope="module")
def max_errors():
    out = {}
    for case in (1, 2):
        sim = Simulator(paper_case(case, duration_s=20.0))
        sim.run(PAPER_GAINS.kp, PAPER_GAINS.ki, PAPER_GAINS.kd)
        out[case] = sim.recording().max_abs_error_m(start_s=5.0)
    return out


def test_each_cylinder_within_a_factor_of_two_of_the_paper(max_errors):
    for case in (1, 2):
        ratio = max_errors[case] / np.abs(PAPER_PID_M[case])
        assert np.all((ratio >= 0.5) & (ratio <= 2.0)), f"case {case}: ratios {np.round(ratio, 3)}"


def test_median_ratio_close_to_one(max_errors):
    ratios = np.concatenate([max_errors[c] / np.abs(PAPER_PID_M[c]) for c in (1, 2)])
    assert 0.75 <= np.median(ratios) <= 1.33, np.round(ratios, 3)


def test_cylinder_3_largest_and_cylinder_5_smallest(max_errors):
    for case in (1, 2):
        assert np.argmax(max_errors[case]) == 2
        assert np.argmin(max_errors[case]) == 4
