"""Preview of the reference in the feedforward: the shaped reference, its feedforward, the
automatic window, preview 0 = no preview, the targets, and bad input."""

import json

import numpy as np
import pytest

from stewart_pin.controllers import (
    ROW_FORCE,
    ROW_FORCE_RATE,
    ROW_SPOOL,
    ROW_VELOCITY,
    Controller,
    ControllerError,
    PreviewReference,
    controller_from_dict,
    controller_from_file,
    reference_signals,
    velocity_steps,
)
from stewart_pin.hydraulics import ActuatorParams
from stewart_pin.model import StewartModel
from stewart_pin.params import Inertia
from stewart_pin.simulator import Simulator
from stewart_pin.trajectories import PAPER_CASES, Sine, Trajectory, paper_case

T = 1e-3  # the PID period


@pytest.fixture(scope="module")
def model():
    return StewartModel()


def _resolved(name, **kw):
    return Controller(name, **kw).resolved(ActuatorParams(), Inertia())


def test_shaped_reference_is_the_triangular_window_convolution_and_its_rates_are_its_derivatives():
    traj = paper_case(2)
    w = 0.01
    shaped = PreviewReference(traj, w)
    # off the shaped reference's own kinks (5 s, 5 s ± w), where the jerk jumps
    t = np.concatenate([np.linspace(4.985, 5.015, 13) + 3.3e-4, [3.0, 7.3, 11.0]])
    pose, rate, accel = shaped.pose_rates(t)
    # an independent computation: trapezoid rule on a fine grid of the window
    tau = np.linspace(-w, w, 40001)
    kernel = (w - np.abs(tau)) / w**2
    for k, tk in enumerate(t):
        direct = np.trapezoid(kernel[:, None] * traj.pose(tk + tau), tau, axis=0)
        np.testing.assert_allclose(pose[k], direct, atol=1e-11)
    # rates against central differences of the shaped pose and rate
    h = 1e-6
    fd_rate = (shaped.pose(t + h) - shaped.pose(t - h)) / (2 * h)
    np.testing.assert_allclose(rate, fd_rate, atol=1e-8)
    fd_accel = (shaped.pose_rates(t + h)[1] - shaped.pose_rates(t - h)[1]) / (2 * h)
    np.testing.assert_allclose(accel, fd_accel, atol=2e-5)


def test_shaped_start_moves_early_and_merges_with_the_reference_after_the_window():
    traj = paper_case(2)
    w = 0.012
    shaped = PreviewReference(traj, w)
    start = traj.motion_start_s
    (step,) = velocity_steps(traj)
    assert step == start
    dv = traj.pose_rates(np.array([start + 1e-9]))[1][0]  # the velocity step of the pose
    # holding still until the window reaches the start, moving before the reference does
    _, before, _ = shaped.pose_rates(np.array([start - w - 1e-4]))
    np.testing.assert_allclose(before[0], 0.0, atol=1e-12)
    _, early, _ = shaped.pose_rates(np.array([start - w / 2]))
    np.testing.assert_allclose(early[0], dv / 8, rtol=1e-3, atol=1e-9)  # ∫ T over [w/2, w]
    # at the step the S-curve lies Δv w/6 ahead of the ramp (the price of the preview)
    lead = shaped.pose(start) - traj.pose(start)
    np.testing.assert_allclose(lead, dv * w / 6, rtol=2e-3, atol=1e-9)
    # past the window the shaped reference is the reference, up to the sine's (ωw)²/12
    late = np.linspace(start + w + 1e-4, start + 3.0, 50)
    a, _, omega = PAPER_CASES[2]
    np.testing.assert_allclose(
        shaped.delta_l(late), traj.delta_l(late), atol=2 * a * (omega * w) ** 2 / 12 + 1e-9
    )


def test_previewed_feedforward_matches_finite_differences_of_the_shaped_reference(model):
    traj = paper_case(2, duration_s=5.5)
    ctrl = _resolved("pid+ff+load", preview_s=0.01)
    times = np.arange(5501) * T
    plan = ctrl.plan(traj, times, T, model)
    assert plan.preview_s == 0.01
    shaped = PreviewReference(traj, 0.01)
    at = times + plan.lead_s
    h = 1e-6
    k = np.flatnonzero((at > 4.95) & (at < 5.05))
    fd_v = (shaped.delta_l(at[k] + h) - shaped.delta_l(at[k] - h)) / (2 * h)
    np.testing.assert_allclose(plan.table[k, ROW_VELOCITY], fd_v, atol=1e-8)
    # the load rung's force is the shaped reference's and its rate the central difference
    # of that force on the PID clock (one-sided only next to a kink)
    kinks = np.array(shaped.kinks_s)
    for j in k[::3]:
        if np.min(np.abs(kinks - at[j])) < 2 * T:
            continue
        f = reference_signals(shaped, at[j] + np.array([-T, 0.0, T]), ctrl.actuator, model)
        np.testing.assert_allclose(plan.table[j, ROW_FORCE], f["force_n"][1], rtol=1e-12, atol=1e-9)
        fd = (f["force_n"][2] - f["force_n"][0]) / (2 * T)
        np.testing.assert_allclose(plan.table[j, ROW_FORCE_RATE], fd, rtol=1e-9, atol=1e-6)
    # the shift mode: the reference side evaluated preview_s further ahead
    shift = _resolved("pid+ff", preview_s=0.006, preview_mode="shift").plan(traj, times, T, model)
    direct = reference_signals(traj, at + 0.006, ctrl.actuator, load=False)["velocity_m_s"]
    np.testing.assert_allclose(shift.table[:, ROW_VELOCITY], direct, atol=1e-15)


def test_preview_zero_is_the_feedforward_without_preview(model):
    """preview_s = 0 reproduces the controller as it was (issue 9's numbers, case 2)."""
    traj = paper_case(2)
    plain = Simulator(traj, model=model, controller="pid+ff+load")
    zero = Simulator(traj, model=model, controller=Controller("pid+ff+load", preview_s=0.0))
    assert np.array_equal(plain._plan.table, zero._plan.table)
    zero.run()
    rec = zero.recording()
    np.testing.assert_allclose(rec.max_abs_error_m(5.0).max(), 0.7772e-3, rtol=1e-3)
    np.testing.assert_allclose(rec.max_abs_error_m(6.0).max(), 0.01611e-3, rtol=2e-3)
    assert rec.config["controller"]["preview_s"] == 0.0


@pytest.mark.slow
def test_auto_window_is_the_narrowest_that_keeps_the_reference_model_off_the_spool_stop(model):
    traj = paper_case(2, duration_s=5.3)
    times = np.arange(5301) * T
    auto = _resolved("pid+ff+load+preview").plan(traj, times, T, model)
    w = auto.preview_s
    assert 0.005 < w < 0.02 and abs(w / T - round(w / T)) < 1e-9
    near = (times >= 4.95) & (times <= 5.1)

    def opening(width):
        plan = _resolved("pid+ff+load", preview_s=width).plan(traj, times, T, model)
        return np.abs(plan.table[near, ROW_SPOOL]).max()

    assert opening(w) < 1.0
    assert opening(w - T) >= 1.0 - 1e-9  # one period narrower reaches the stop
    assert np.array_equal(
        auto.table, _resolved("pid+ff+load", preview_s=w).plan(traj, times, T, model).table
    )
    # a reference without a velocity step needs no preview
    a, b, omega = PAPER_CASES[1]
    amp = (a,) * 3 + (b,) * 3
    smooth = Trajectory(
        (Sine(amp, (omega,) * 6, (-np.pi / 2,) * 6), Sine(amp, (0.0,) * 6, (np.pi / 2,) * 6)),
        duration_s=6.0,
    )
    assert velocity_steps(smooth) == ()
    assert (
        _resolved("pid+ff+load+preview").plan(smooth, np.arange(6001) * T, T, model).preview_s == 0
    )


@pytest.mark.slow
def test_preview_targets(model):
    """Case 2 and case 1 under pid+ff+load+preview, every window (t >= 4 s includes the
    hold, where the pistons start early)."""
    sim = Simulator(paper_case(2), model=model, controller="pid+ff+load+preview")
    sim.run()
    rec = sim.recording()
    assert rec.config["controller"]["preview_s"] == pytest.approx(0.011)
    assert rec.max_abs_error_m(4.0).max() <= 0.5e-3  # the t >= 5 s target, and more
    assert rec.max_abs_error_m(4.0).max() == pytest.approx(0.320e-3, rel=0.02)
    assert rec.max_abs_error_m(6.0).max() <= 0.01e-3
    metrics = rec.metrics()
    assert metrics["from_hold_window_s"] == 4.0
    assert max(metrics["max_abs_error_from_hold_m"]) == rec.max_abs_error_m(4.0).max()
    sim = Simulator(paper_case(1), model=model, controller="pid+ff+load+preview")
    sim.run()
    assert sim.recording().max_abs_error_m(4.0).max() <= 0.03e-3


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"name": "pid+ff+load", "preview_s": -0.001}, r"preview_s = -0.001 must be in \[0, 0.5\]"),
        ({"name": "pid+ff+load", "preview_s": float("nan")}, "must be in"),
        ({"name": "pid+ff+load", "preview_s": 1.0}, "must be in"),
        ({"name": "pid+ff+load", "preview_s": "soon"}, "number of seconds or 'auto'"),
        ({"name": "pid+ff+load", "preview_s": True}, "number of seconds or 'auto'"),
        ({"name": "pid", "preview_s": 0.01}, "'pid' has no feedforward to preview"),
        ({"name": "pid+ff", "preview_s": "auto"}, "needs the load rung's reference model"),
        (
            {"name": "pid+ff+load", "preview_s": "auto", "preview_mode": "shift"},
            "is for preview_mode 'window'",
        ),
        ({"name": "pid+ff+load", "preview_mode": "ahead"}, "known: window, shift"),
    ],
)
def test_bad_preview_is_a_clear_error(kw, match):
    with pytest.raises(ControllerError, match=match):
        Controller(**kw)


def test_a_window_off_the_pid_clock_is_refused_before_anything_runs(model):
    with pytest.raises(ControllerError, match=r"whole number of PID periods \(0.001 s\)"):
        Simulator(
            paper_case(2), model=model, controller=Controller("pid+ff+load", preview_s=0.0105)
        )


def test_controller_params_file_sets_the_preview(tmp_path):
    ctrl = controller_from_dict("pid+ff+load", {"controller": {"preview_s": 0.008}})
    assert ctrl.preview_s == 0.008 and ctrl.preview == 0.008
    assert Controller("pid+ff+load+preview").preview == "auto"
    assert Controller("pid+ff+load").preview == 0.0
    path = tmp_path / "ctrl.json"
    path.write_text(json.dumps({"controller": {"preview_s": -1}}))
    with pytest.raises(ControllerError, match=rf"{path}: Controller.preview_s = -1 must be in"):
        controller_from_file("pid+ff+load", path)
    path.write_text(json.dumps({"controller": {"preview": 0.01}}))
    with pytest.raises(
        ControllerError, match=r"section 'controller' has no field\(s\) \['preview'\]"
    ):
        controller_from_file("pid+ff+load", path)
    path.write_text(json.dumps({"controller": {"lag_compensation": "yes"}}))
    with pytest.raises(ControllerError, match="must be true or false"):
        controller_from_file("pid+ff+load", path)


def test_the_env_runs_the_previewing_controller():
    from rl.env import StewartPIDEnv, action_from_gains

    env = StewartPIDEnv(case=2, duration_s=5.3, agent_start_s=4.0, controller="pid+ff+load+preview")
    assert env.controller.name == "pid+ff+load+preview"
    env.reset(seed=0)
    action = action_from_gains(8000.0, 0.1, 0.1, env.gain_box).astype(np.float32)
    worst, done = 0.0, False
    while not done:
        _, _, term, trunc, info = env.step(action)
        worst, done = max(worst, np.abs(info["error_m"]).max()), term or trunc
    assert env.simulator._plan.preview_s > 0
    assert worst < 0.5e-3
