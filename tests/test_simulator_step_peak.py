"""Simulator.track_step_peak: each step's largest |e| on the record grid, against the
recording of the same run; tracking leaves the run itself unchanged, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from stewart_pin.simulator import Simulator, SimulatorConfig
from stewart_pin.trajectories import paper_case


@pytest.mark.parametrize(
    "leg_dynamics, record_period_s",
    [("compiled", 1e-3), ("pinocchio", 1e-3), ("compiled", 2e-3)],
    ids=["compiled", "pinocchio", "record-grid-off-the-pid-grid"],
)
def test_step_peak_is_the_recordings_max_over_the_step(leg_dynamics, record_period_s):
    """The reference at the record times: the PID's table where the grids coincide (the
    default), the trajectory's inverse kinematics where they do not."""
    traj = paper_case(2, 5.3)
    config = SimulatorConfig(leg_dynamics=leg_dynamics, record_period_s=record_period_s)
    tracked = Simulator(traj, record=True, config=config)
    assert tracked._record_on_pid_grid is (record_period_s == config.pid_period_s)
    plain = Simulator(traj, record=False, config=config)
    tracked.track_step_peak = True
    tracked.reset()
    plain.reset()
    rng = np.random.default_rng(0)
    peaks, ends = [], []
    while tracked.t_s < traj.duration_s - 1e-9:
        kp = rng.uniform(5000, 11000, 6)
        tracked.step(kp, 8.0, 4.0)
        plain.step(kp, 8.0, 4.0)
        peaks.append(tracked.step_peak_abs_error_m.copy())
        ends.append(tracked.t_s)
        np.testing.assert_array_equal(tracked.state, plain.state)  # no effect on the run
    rec = tracked.recording()
    step = tracked.config.agent_step_s
    for peak, end in zip(peaks, ends, strict=True):
        inside = (rec.t_s > end - step + 1e-9) & (rec.t_s <= end + 1e-9)
        expected = np.abs(rec.error_m[inside]).max(axis=0)
        np.testing.assert_allclose(peak, expected, rtol=1e-9, atol=1e-12)
    # over the motion start the step's peak exceeds the error at its end somewhere
    assert any(
        np.any(p > np.abs(rec.error_m[np.argmin(np.abs(rec.t_s - e))]) * 1.001)
        for p, e in zip(peaks, ends, strict=True)
    )


def test_untracked_step_peak_stays_zero():
    sim = Simulator(paper_case(2, 5.1), record=False)
    sim.reset()
    sim.step()
    np.testing.assert_array_equal(sim.step_peak_abs_error_m, np.zeros(6))
