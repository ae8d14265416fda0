"""Reference trajectories: the paper's numbers, stroke checks, general components."""

import numpy as np
import pytest

from stewart_pin import kinematics
from stewart_pin.kinematics import StrokeError
from stewart_pin.trajectories import (
    Chirp,
    Sine,
    Trajectory,
    TrajectoryError,
    paper_case,
    paper_sine,
    trajectory_from_dict,
    trajectory_to_dict,
)


@pytest.mark.parametrize(("case", "lo", "hi"), [(1, 0.0968, 0.2034), (2, 0.0439, 0.2572)])
def test_paper_cases_reproduce_the_cylinder_3_range(case, lo, hi):
    traj = paper_case(case)
    assert traj.check().ok
    t = np.linspace(5.0, 20.0, 30001)
    report = kinematics.check_stroke(traj.delta_l(t), time_s=t)
    assert report.min_m[2] == pytest.approx(lo, abs=1e-4)
    assert report.max_m[2] == pytest.approx(hi, abs=1e-4)
    rng = report.max_m - report.min_m
    assert np.argmax(rng) == 2 and np.argmin(rng) == 4  # cylinder 3 largest, 5 smallest


def test_rise_is_smooth_from_home_to_mid_stroke_and_held_until_the_motion():
    traj = paper_case(2)
    np.testing.assert_allclose(traj.delta_l(0.0), 0.0, atol=1e-12)
    np.testing.assert_allclose(traj.delta_l(np.array([3.0, 4.0, 5.0])), 0.15, atol=1e-9)
    t = np.linspace(0, 3, 3001)
    z = traj.pose(t)[:, 2]
    v = np.gradient(z, t)
    # quintic blend: peak speed 15/8 · Δz / T_rise, zero speed at both ends
    assert v.max() == pytest.approx(15 / 8 * (traj.mid_pose[2] - 0.9) / 3.0, rel=1e-3)
    assert abs(v[0]) < 1e-6 and abs(v[-1]) < 1e-4


def test_sinusoid_phase_is_the_papers_formula():
    traj = paper_case(1)
    t = np.array([5.0, 6.3, 11.0, 17.7])
    a, b, w = 0.03, np.radians(1.72), 0.15 * np.pi
    expected = np.tile(kinematics.mid_stroke_pose(), (4, 1))
    s = np.sin(w * (t - 5.0))
    expected[:, :3] += a * s[:, None]
    expected[:, 3:] += b * s[:, None]
    np.testing.assert_allclose(traj.pose(t), expected, atol=1e-15)


def test_sum_of_sines_is_the_sum_and_chirp_sweeps_its_frequency():
    s1 = Sine((0.01, 0, 0, 0, 0, 0), (1.0,) * 6)
    s2 = Sine((0, 0.02, 0, 0.01, 0, 0), (2.0,) * 6, phase_rad=(0, 0.3, 0, 0.5, 0, 0))
    both = Trajectory((s1, s2))
    t = np.linspace(6, 9, 7)
    mid = both.pose(4.0)
    np.testing.assert_allclose(
        both.pose(t) - mid,
        (Trajectory((s1,)).pose(t) - mid) + (Trajectory((s2,)).pose(t) - mid),
        atol=1e-15,
    )
    chirp = Chirp((0, 0, 0.01, 0, 0, 0), start_hz=0.1, end_hz=1.0, sweep_s=10.0)
    tp = np.linspace(0, 10, 100001)
    x = chirp.offset(tp)[:, 2]
    crossings = tp[1:][np.diff(np.sign(x)) > 0]
    # instantaneous frequency f0 + (f1 − f0) t / T between upward zero crossings
    periods = np.diff(crossings)
    mids = 0.5 * (crossings[1:] + crossings[:-1])
    np.testing.assert_allclose(1 / periods, 0.1 + 0.09 * mids, rtol=2e-2)


def test_papers_over_limit_input_is_rejected_saying_which_cylinder_how_much_when():
    """The paper's 0.09 m / 4.01° at 0.525π rad/s: cylinder 3 leaves the stroke (Section 4.2).

    (Its other example, 0.03 m / 8.93° at 0.15π rad/s, stays inside [0, 0.3] m with the
    Table 1 geometry: ΔL spans 0.038–0.261 m; cylinders 1 and 6 move on one side of the
    mid stroke only, as the paper says, but none leaves the stroke.)
    """
    traj = Trajectory((paper_sine(0.09, np.radians(4.01), 0.525 * np.pi),), duration_s=20.0)
    report = traj.check()
    assert [v.cylinder for v in report.violations] == [3]
    v = report.violations[0]
    t = np.linspace(0, 20, 200001)
    d = traj.delta_l(t)[:, 2]
    assert v.worst_excess_m == pytest.approx(max(d.max() - 0.3, -d.min()), abs=1e-5)
    assert v.first_time_s == pytest.approx(t[np.argmax((d > 0.3) | (d < 0))], abs=2e-3)
    with pytest.raises(StrokeError) as err:
        traj.check_or_raise()
    msg = str(err.value)
    assert "cylinder 3" in msg and "mm" in msg and "t = " in msg


def test_bad_trajectories_give_clear_errors():
    with pytest.raises(TrajectoryError, match="finite"):
        Sine((np.nan, 0, 0, 0, 0, 0), (1.0,) * 6)
    with pytest.raises(TrajectoryError, match="frequency"):
        Sine((0.01,) * 6, (-1.0,) * 6)
    with pytest.raises(TrajectoryError, match="duration_s"):
        Trajectory(duration_s=-1.0)
    with pytest.raises(TrajectoryError, match="rise_s"):
        Trajectory(rise_s=6.0, motion_start_s=5.0)
    with pytest.raises(TrajectoryError, match="case"):
        paper_case(3)
    with pytest.raises(TrajectoryError, match="start_hz"):
        Chirp((0.01,) * 6, np.inf, 1.0, 2.0)
    with pytest.raises(TrajectoryError, match="sweep_s"):
        Chirp((0.01,) * 6, 0.1, 1.0, np.nan)
    for bad, words in (
        ({"components": [{"amplitude": [0.0] * 6}], "duration_s": 6.0}, "type None"),
        ({"components": [{"type": "Sine", "amplitude": [0.0] * 6}], "duration_s": 6.0}, "freq"),
        ({"components": [{"type": "Sine", "amp": [0.0] * 6}], "duration_s": 6.0}, "'amp'"),
        ({"components": []}, "duration_s"),
    ):
        with pytest.raises(TrajectoryError, match=words):
            trajectory_from_dict(bad)
    for period in (0.0, -1e-3, np.nan, 25.0):
        with pytest.raises(TrajectoryError, match="sample_period_s"):
            paper_case(1).check(period)


def test_trajectory_dict_round_trip():
    traj = Trajectory(
        (Sine((0.01,) * 6, (1.0,) * 6), Chirp((0.0, 0, 0.01, 0, 0, 0), 0.1, 1.0, 5.0)),
        duration_s=12.0,
        name="x",
    )
    back = trajectory_from_dict(trajectory_to_dict(traj))
    t = np.linspace(0, 12, 50)
    np.testing.assert_array_equal(back.pose(t), traj.pose(t))
    assert back.name == "x"
