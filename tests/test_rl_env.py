"""StewartPID-v0: Gymnasium conformance, action scaling, reward, termination, failures."""

from __future__ import annotations

import copy
import dataclasses
import itertools
import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st

import rl  # noqa: F401  (registers StewartPID-v0)
from rl.env import (
    ENV_ID,
    TASK_IDS,
    GainBox,
    RewardConfig,
    StewartPIDEnv,
    action_from_gains,
    gains_from_action,
    reward_terms,
)
from stewart_pin.simulator import SimulatorConfig


@pytest.fixture(scope="module")
def env() -> StewartPIDEnv:
    return StewartPIDEnv(case=2, agent_start_s=5.0)


def test_registered_with_time_limit():
    spec = gym.spec(ENV_ID)
    assert spec.max_episode_steps == 1000
    e = gym.make(ENV_ID, case=1, max_episode_steps=7, agent_start_s=5.0)
    e.reset(seed=0)
    steps = 0
    truncated = terminated = False
    while not (terminated or truncated):
        _, _, terminated, truncated, _ = e.step(np.zeros(18, np.float32))
        steps += 1
    assert (steps, truncated, terminated) == (7, True, False)


def test_check_env_passes_with_no_warning():
    import meshcat  # noqa: F401  (its own import-time deprecation warnings are not the env's)

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(ENV_ID, case=2, agent_start_s=5.0, render_mode="rgb_array").unwrapped)
        check_env(gym.make(TASK_IDS[1]).unwrapped, skip_render_check=True)


@pytest.mark.slow
def test_stable_baselines3_checker_and_training_on_gym_make():
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(gym.make(ENV_ID, case=2, agent_start_s=5.0), warn=True)
    for algo in (sb3.TD3, sb3.DDPG):
        env = gym.make(TASK_IDS[2], max_episode_steps=20)
        model = algo("MlpPolicy", env, learning_starts=10, batch_size=8, seed=0, device="cpu")
        model.learn(total_timesteps=30)
        action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
        assert env.action_space.contains(action)


def test_action_scaling_at_box_corners():
    box = GainBox()
    for signs in itertools.product((-1.0, 1.0), repeat=3):
        action = np.repeat(signs, 6)
        kp, ki, kd = gains_from_action(action, box)
        expect = [
            (r[0] if s < 0 else r[1]) for s, r in zip(signs, (box.kp, box.ki, box.kd), strict=True)
        ]
        np.testing.assert_array_equal(kp, expect[0])
        np.testing.assert_array_equal(ki, expect[1])
        np.testing.assert_array_equal(kd, expect[2])
    kp, ki, kd = gains_from_action(np.zeros(18), box)
    np.testing.assert_array_equal(
        np.concatenate([kp, ki, kd]), np.repeat([8000.0, 400.0, 200.0], 6)
    )
    # one cylinder's gain at a corner, the others elsewhere: the order is kp1..6, ki1..6, kd1..6
    a = np.zeros(18)
    a[2], a[6 + 4], a[12 + 5] = 1.0, -1.0, 1.0
    kp, ki, kd = gains_from_action(a, box)
    assert kp[2] == 11000.0 and ki[4] == 0.0 and kd[5] == 400.0 and kp[0] == 8000.0


def test_action_inverse_and_bad_actions():
    box = GainBox()
    a = action_from_gains(8000.0, 0.1, 0.1, box)
    kp, ki, kd = gains_from_action(a, box)
    np.testing.assert_allclose(
        np.concatenate([kp, ki, kd]), np.repeat([8000.0, 0.1, 0.1], 6), rtol=1e-12
    )
    with pytest.raises(ValueError, match=r"\[-1, 1\]"):
        gains_from_action(np.full(18, 1.5), box)
    with pytest.raises(ValueError, match="finite"):
        gains_from_action(np.full(18, np.nan), box)
    with pytest.raises(ValueError, match="shape"):
        gains_from_action(np.zeros(17), box)
    with pytest.raises(ValueError, match="outside the box"):
        action_from_gains(12000.0, 0.0, 0.0, box)


def test_reward_against_hand_computed_values():
    cfg = RewardConfig()
    # errors: 1 mm, -2 mm, 3 mm (e^2 = 9e-6 > 8e-6), 0, 0, 0
    e = np.array([1e-3, -2e-3, 3e-3, 0.0, 0.0, 0.0])
    # position: 5e5 (8e-6 - 1e-6) + 5e5 (8e-6 - 4e-6) + 2e5 (8e-6 - 9e-6) + 3 * 5e5 * 8e-6
    position = 3.5 + 2.0 - 0.2 + 12.0
    max_error = -1e5 * 9e-6
    # pairs: |e1 e2| = 2e-6, |e1 e3| = 3e-6, |e2 e3| = 6e-6, 12 zero products; all below 8e-6
    coupling = 2e5 * ((8e-6 - 2e-6) + (8e-6 - 3e-6) + (8e-6 - 6e-6) + 12 * 8e-6)
    terms = reward_terms(e, done=False, cfg=cfg)
    assert terms["position"] == pytest.approx(position, rel=1e-12)
    assert terms["max_error"] == pytest.approx(max_error, rel=1e-12)
    assert terms["coupling"] == pytest.approx(coupling, rel=1e-12)
    assert terms["over_travel"] == 0.0
    assert reward_terms(e, done=True, cfg=cfg)["over_travel"] == -100.0
    # a coupling product beyond its threshold is penalised: |e_m e_n| = 1.6e-5
    big = np.array([4e-3, 4e-3, 0, 0, 0, 0])
    assert reward_terms(big, False, cfg)["coupling"] == pytest.approx(
        2e5 * (8e-6 - 1.6e-5) + 14 * 2e5 * 8e-6, rel=1e-12
    )
    # zero error everywhere: the bound 6 * 4 + 15 * 1.6 = 48 quoted in the docstring
    assert sum(reward_terms(np.zeros(6), False, cfg).values()) == pytest.approx(48.0, rel=1e-12)


def _hand_reward(errors, weights, cfg):
    """Eq. 18 term by term in plain loops (the reading documented in RewardConfig)."""
    e = [w * x for w, x in zip(weights, errors, strict=True)]
    position = 0.0
    for x in e:
        k = cfg.k_e_below if x * x <= cfg.e_threshold_m2 else cfg.k_e_above
        position += k * (cfg.e_threshold_m2 - x * x)
    coupling = 0.0
    for m in range(6):
        for n in range(m + 1, 6):
            c = abs(e[m] * e[n])
            k = cfg.k_cp_below if c <= cfg.cp_threshold_m2 else cfg.k_cp_above
            coupling += k * (cfg.cp_threshold_m2 - c)
    return position, -cfg.k_emax * max(x * x for x in e), coupling


def test_reward_with_six_distinct_errors_and_weights_by_hand():
    # distinct coefficients on each side of each threshold, so that a swapped k shows
    cfg = RewardConfig(
        k_e_below=4e5, k_e_above=1.5e5, k_cp_below=2.5e5, k_cp_above=1e5, k_emax=3e5, k_t=70.0
    )
    errors = np.array([1.1e-3, -2.3e-3, 3.7e-3, -0.4e-3, 2.9e-3, -3.1e-3])
    weights = (1.0, 0.5, 0.5, 2.0, 0.8, 1.2)
    for w, peak in ((weights, 5), ((1.0,) * 6, 2)):
        c = dataclasses.replace(cfg, error_weights=w)
        position, max_error, coupling = _hand_reward(errors, w, c)
        terms = reward_terms(errors, done=False, cfg=c)
        assert terms["position"] == pytest.approx(position, rel=1e-12)
        assert terms["max_error"] == pytest.approx(max_error, rel=1e-12)
        assert terms["coupling"] == pytest.approx(coupling, rel=1e-12)
        assert terms["over_travel"] == 0.0
        assert reward_terms(errors, done=True, cfg=c)["over_travel"] == -70.0
        # the maximum is taken over the six (weighted) errors: the peak cylinder's
        assert max_error == pytest.approx(-c.k_emax * (w[peak] * errors[peak]) ** 2)
    # each cylinder's error counts: moving any one of them changes the reward
    base = sum(reward_terms(errors, False, cfg).values())
    for i in range(6):
        moved = errors.copy()
        moved[i] *= 1.1
        assert sum(reward_terms(moved, False, cfg).values()) < base, f"cylinder {i + 1}"


class _FakeSimulator:
    """Stands in for the Simulator: its step sets given displacements and errors."""

    def __init__(self, delta_l_m, error_m):
        self.delta_l_m, self.error_m = np.asarray(delta_l_m), np.asarray(error_m)
        self.t_s, self.reference_delta_l_m = 5.0, np.full(6, 0.15)
        self.error_integral_ms, self.current_ma = np.zeros(6), np.zeros(6)
        self.gains = None

    def step(self, kp, ki, kd):
        self.gains = (kp, ki, kd)
        self.t_s += 0.02


@pytest.mark.parametrize("cylinder", range(6))
@pytest.mark.parametrize("side", ["below", "above"])
def test_termination_on_each_cylinder_names_it(cylinder, side):
    e = StewartPIDEnv(case=1, stroke_limits_m=(0.01, 0.29), stroke_tolerance_m=1e-3)
    delta_l = np.array([0.05, 0.1, 0.15, 0.2, 0.25, 0.12])
    # just inside the tolerance on another cylinder: not a termination
    delta_l[(cylinder + 1) % 6] = 0.29 + 0.9e-3 if side == "above" else 0.01 - 0.9e-3
    delta_l[cylinder] = 0.29 + 1.1e-3 if side == "above" else 0.01 - 1.1e-3
    errors = np.array([1e-3, -2e-3, 0.5e-3, 3e-3, -1.5e-3, 2.5e-3])
    e._sim = _FakeSimulator(delta_l, errors)
    _, reward, terminated, truncated, info = e.step(np.zeros(18, np.float32))
    assert terminated and not truncated
    assert info["failure"].endswith(f"cylinder {cylinder + 1} at {delta_l[cylinder] * 1e3:.3f} mm")
    assert info["failure"].count("cylinder") == 1
    terms = reward_terms(errors, True, e.reward_config)
    assert reward == pytest.approx(sum(terms.values()), rel=1e-12)
    assert info["reward/over_travel"] == -100.0
    # inside the limits (tolerance included) on every cylinder: the episode goes on
    delta_l[cylinder] = 0.29 + 0.9e-3 if side == "above" else 0.01 - 0.9e-3
    e._sim = _FakeSimulator(delta_l, errors)
    e._ended = None  # a new episode on the injected plant (an ended one stays ended)
    _, reward, terminated, truncated, info = e.step(np.zeros(18, np.float32))
    assert not terminated and "failure" not in info
    assert reward == pytest.approx(sum(reward_terms(errors, False, e.reward_config).values()))


def test_step_passes_each_cylinders_gains_and_errors_through():
    e = StewartPIDEnv(case=1)
    errors = np.array([1e-3, -2e-3, 0.5e-3, 3e-3, -1.5e-3, 2.5e-3])
    e._sim = _FakeSimulator(np.full(6, 0.15), errors)
    action = np.linspace(-0.9, 0.8, 18).astype(np.float32)
    _, _, _, _, info = e.step(action)
    kp, ki, kd = gains_from_action(action, e.gain_box)
    for sent, expected in zip(e._sim.gains, (kp, ki, kd), strict=True):
        np.testing.assert_array_equal(sent, expected)
    np.testing.assert_array_equal(info["error_m"], errors)
    np.testing.assert_array_equal(info["kp"], kp)


LOG_BOX = GainBox(ki=(0.1, 800.0), kd=(0.1, 400.0), scale="log")


@pytest.mark.slow
@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=18, max_size=18))
def test_log_box_maps_equal_action_steps_to_equal_gain_ratios(values):
    """g = low * (high / low)^((a + 1) / 2), against its definition; the inverse maps back."""
    a = np.array(values)
    kp, ki, kd = gains_from_action(a, LOG_BOX)
    u = (a + 1) / 2
    expected = LOG_BOX.low * (LOG_BOX.high / LOG_BOX.low) ** u
    np.testing.assert_allclose(np.concatenate([kp, ki, kd]), expected, rtol=1e-12)
    np.testing.assert_allclose(
        action_from_gains(kp, ki, kd, LOG_BOX)[[0, 6, 12]], a[[0, 6, 12]], atol=1e-9
    )


def test_log_box_corners_centre_and_refusals():
    for sign in (-1.0, 1.0):
        kp, ki, kd = gains_from_action(np.full(18, sign), LOG_BOX)
        k = 0 if sign < 0 else 1
        np.testing.assert_allclose(
            [kp[0], ki[0], kd[0]], [LOG_BOX.kp[k], LOG_BOX.ki[k], LOG_BOX.kd[k]], rtol=1e-12
        )
    kp, ki, kd = gains_from_action(np.zeros(18), LOG_BOX)  # the geometric means
    np.testing.assert_allclose(
        [kp[0], ki[0], kd[0]], np.sqrt([5000 * 11000, 0.1 * 800, 0.1 * 400]), rtol=1e-12
    )
    # the paper's PID is the log box's lower corner in ki and kd
    np.testing.assert_allclose(action_from_gains(8000.0, 0.1, 0.1, LOG_BOX)[6:], -1.0, atol=1e-12)
    with pytest.raises(ValueError, match=r"GainBox.ki .* 0 < low for scale 'log'"):
        GainBox(scale="log")
    with pytest.raises(ValueError, match="GainBox.scale"):
        GainBox(scale="decibel")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="outside the box"):
        action_from_gains(8000.0, 0.0, 0.1, LOG_BOX)


def test_env_with_a_log_box_sends_its_gains():
    e = StewartPIDEnv(case=1, gain_box=LOG_BOX)
    e._sim = _FakeSimulator(np.full(6, 0.15), np.zeros(6))
    action = np.linspace(-0.9, 0.8, 18).astype(np.float32)
    _, _, _, _, info = e.step(action)
    u = (action.astype(float) + 1) / 2
    expected = LOG_BOX.low * (LOG_BOX.high / LOG_BOX.low) ** u
    for sent, part in zip(e._sim.gains, np.split(expected, 3), strict=True):
        np.testing.assert_allclose(sent, part, rtol=1e-12)


def test_reward_never_rises_with_error():
    cfg = RewardConfig()
    magnitudes = np.linspace(0.0, 0.01, 401)
    totals = [sum(reward_terms(np.full(6, m), False, cfg).values()) for m in magnitudes]
    assert np.all(np.diff(totals) <= 1e-12)


def test_step_info_and_reward_match_the_simulator(env):
    obs, info = env.reset(seed=0)
    assert info["t_s"] == pytest.approx(5.0)
    action = action_from_gains(9000.0, 50.0, 5.0, env.gain_box).astype(np.float32)
    obs, reward, terminated, truncated, info = env.step(action)
    sim = env.simulator
    np.testing.assert_allclose(info["kp"], 9000.0)
    np.testing.assert_allclose(info["ki"], 50.0, rtol=1e-6)
    np.testing.assert_array_equal(info["error_m"], sim.error_m)
    terms = reward_terms(sim.error_m, False, env.reward_config)
    assert reward == pytest.approx(sum(terms.values()), rel=1e-12)
    for k, v in terms.items():
        assert info[f"reward/{k}"] == pytest.approx(v, rel=1e-12)
    # observation layout and normalisation
    np.testing.assert_allclose(obs[:6], (sim.delta_l_m - 0.15) / 0.15, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(obs[6:12], sim.error_m / 0.005, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(obs[12:18], sim.error_integral_ms / 0.005, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(obs[18:], sim.current_ma / 40.0, rtol=1e-5, atol=1e-6)


def test_same_seed_same_episode(env):
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (15, 18)).astype(np.float32)
    runs = []
    for _ in range(2):
        obs, _ = env.reset(seed=3)
        trace = [obs]
        for a in actions:
            obs, reward, *_ = env.step(a)
            trace += [obs, np.array([reward])]
        runs.append(np.concatenate(trace))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_termination_at_stroke_limits():
    # narrowing the upper limit to 0.16 m: case 2's cylinders pass it early in the sinusoid
    e = StewartPIDEnv(
        case=2, agent_start_s=5.0, stroke_limits_m=(0.0, 0.16), stroke_tolerance_m=0.0
    )
    e.reset(seed=0)
    pid = action_from_gains(8000.0, 0.1, 0.1, e.gain_box).astype(np.float32)
    previous = None
    for _ in range(200):
        _, reward, terminated, truncated, info = e.step(pid)
        if terminated:
            break
        previous = info["delta_l_m"]
    assert terminated and not truncated
    assert np.max(info["delta_l_m"]) > 0.16 >= np.max(previous)
    assert info["reward/over_travel"] == -100.0
    assert "stroke limit" in info["failure"]


def test_simulation_error_ends_episode_with_reason():
    # a 20 ms RK4 step on a plant with stiff oil (bulk modulus 1e14 Pa: kHz modes) diverges:
    # SimulationError inside step (the valve at 10 Hz, which that step still follows: the
    # paper's 80 Hz one is refused up front)
    from stewart_pin.hydraulics import ActuatorParams

    coarse = SimulatorConfig(substep_s=0.02, pid_period_s=0.02, record_period_s=0.02)
    stiff = ActuatorParams(valve_frequency_hz=10.0, bulk_modulus_pa=1e14)
    e = StewartPIDEnv(case=2, simulator_kwargs={"config": coarse, "actuator": stiff})
    e.reset(seed=0)
    for _ in range(20):
        obs, reward, terminated, truncated, info = e.step(np.zeros(18, np.float32))
        if terminated:
            break
    assert terminated
    assert "simulation failed" in info["failure"]
    assert reward == -100.0 and np.all(np.isfinite(obs))


def test_vector_env():
    envs = gym.vector.SyncVectorEnv(
        [lambda: gym.make(ENV_ID, case=1, agent_start_s=5.0, max_episode_steps=5) for _ in range(2)]
    )
    obs, _ = envs.reset(seed=[1, 2])
    assert obs.shape == (2, 24)
    for _ in range(6):
        obs, reward, terminated, truncated, info = envs.step(np.zeros((2, 18), np.float32))
    assert reward.shape == (2,) and np.all(np.isfinite(reward))
    envs.close()


def test_bad_arguments_name_the_value():
    with pytest.raises(ValueError, match="agent_start_s"):
        StewartPIDEnv(case=1, agent_start_s=-1.0)
    with pytest.raises(ValueError, match="k_t"):
        RewardConfig(k_t=-1.0)
    with pytest.raises(ValueError, match="GainBox.kp"):
        GainBox(kp=(11000.0, 5000.0))


@pytest.mark.slow
def test_the_agent_schedules_the_pid_around_a_feedforward():
    ff = StewartPIDEnv(case=2, duration_s=5.6, agent_start_s=5.0, controller="pid+ff+load")
    plain = StewartPIDEnv(case=2, duration_s=5.6, agent_start_s=5.0)
    assert ff.controller.name == "pid+ff+load"
    action = action_from_gains(8000.0, 0.1, 0.1, ff.gain_box).astype(np.float32)
    errors = {}
    for name, e in (("ff", ff), ("pid", plain)):
        e.reset(seed=0)
        worst, done = 0.0, False
        while not done:
            _, _, term, trunc, info = e.step(action)
            worst, done = max(worst, np.abs(info["error_m"]).max()), term or trunc
        errors[name] = worst
    assert errors["ff"] < 0.2 * errors["pid"]
    assert np.any(ff.simulator.feedforward_ma != 0)


def test_unknown_controller_or_bad_controller_model_is_a_value_error():
    with pytest.raises(ValueError, match="unknown controller 'lqr'"):
        StewartPIDEnv(case=2, controller="lqr")
    with pytest.raises(ValueError, match="another geometry"):
        StewartPIDEnv(
            case=2, controller="pid+ff", controller_params={"geometry": {"stroke_m": 0.4}}
        )


def test_trained_tasks_are_registered_with_trains_settings():
    from rl.train import Args, env_kwargs

    for case, task_id in TASK_IDS.items():
        spec = gym.spec(task_id)
        assert spec.max_episode_steps == Args().episode_steps == 800
        made = {**spec.kwargs, "reward": env_kwargs(Args(case=case))["reward"]}
        assert made == env_kwargs(Args(case=case))
        e = gym.make(task_id).unwrapped
        assert (e.case, e.agent_start_s, e.obs_scales.error_scale_m) == (
            case,
            4.0,
            {1: 5e-4, 2: 5e-3}[case],
        )


@pytest.mark.slow
def test_pid_returns_are_the_pid_episodes_returns():
    from stewart_pin.pid import PAPER_GAINS

    for env_id in (ENV_ID, *TASK_IDS.values()):
        e = gym.make(env_id)
        e.reset(seed=0)
        pid = action_from_gains(
            PAPER_GAINS.kp, PAPER_GAINS.ki, PAPER_GAINS.kd, e.unwrapped.gain_box
        ).astype(np.float32)
        total, done = 0.0, False
        while not done:
            _, reward, terminated, truncated, _ = e.step(pid)
            total += reward
            done = terminated or truncated
        assert not terminated
        assert rl.PID_RETURNS[env_id] == pytest.approx(total, abs=1e-3), env_id


def test_render_rgb_array_shows_the_platform_moving():
    e = gym.make(ENV_ID, case=2, agent_start_s=5.0, render_mode="rgb_array")
    e.reset(seed=0)
    first = e.render()
    assert first.shape == (480, 480, 3) and first.dtype == np.uint8
    for _ in range(15):
        e.step(np.ones(18, np.float32))
    later = e.render()
    assert later.std() > 5  # an image, not a blank
    assert np.mean(np.any(first != later, axis=2)) > 1e-3  # the platform moved
    with pytest.raises(ValueError, match="render_mode"):
        StewartPIDEnv(render_mode="ansi")


def test_render_human_serves_the_meshcat_viewer_on_loopback():
    import urllib.request

    e = gym.make(ENV_ID, case=1, agent_start_s=5.0, render_mode="human")
    try:
        e.reset(seed=0)
        e.step(np.zeros(18, np.float32))
        url = e.unwrapped.viewer_url
        assert url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200
        # a copy neither shares nor owns the viewer
        assert copy.deepcopy(e.unwrapped).viewer_url is None
    finally:
        e.close()
    assert e.unwrapped.viewer_url is None


def test_viz_is_not_imported_by_the_rl_layer():
    code = (
        "import sys, rl, rl.env, rl.vector_env, rl.rollout; "
        "assert not [m for m in sys.modules if m == 'viz' or m.startswith('viz.')], sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_env_pickles_and_copies_after_reset_and_continues_identically(how):
    e = gym.make(TASK_IDS[2])
    e.reset(seed=0)
    rng = np.random.default_rng(1)
    for a in rng.uniform(-1, 1, (3, 18)).astype(np.float32):
        e.step(a)
    twin = pickle.loads(pickle.dumps(e)) if how == "pickle" else copy.deepcopy(e)
    for a in rng.uniform(-1, 1, (5, 18)).astype(np.float32):
        o1, r1, *_ = e.step(a)
        o2, r2, *_ = twin.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2


def test_duration_must_be_whole_agent_steps():
    with pytest.raises(
        ValueError,
        match=r"duration_s - agent_start_s = 7\.01 s is not a whole number of agent steps",
    ):
        StewartPIDEnv(case=1, duration_s=7.01)


def test_past_the_end_the_env_stays_truncated():
    e = StewartPIDEnv(case=1, duration_s=5.1, agent_start_s=5.0)
    obs, _ = e.reset(seed=0)
    flags = []
    for _ in range(8):
        obs_next, reward, terminated, truncated, info = e.step(np.zeros(18, np.float32))
        flags.append((terminated, truncated))
    assert flags == [(False, False)] * 4 + [(False, True)] * 4
    assert reward == 0.0 and info["reward/over_travel"] == 0.0
    assert info["t_s"] == pytest.approx(5.1)


def test_reset_info_has_the_step_info_keys(env):
    _, info0 = env.reset(seed=0)
    _, _, _, _, info1 = env.step(np.zeros(18, np.float32))
    assert set(info0) == set(info1)
    assert all(info0[f"reward/{k}"] == 0.0 for k in ("position", "max_error", "coupling"))
    np.testing.assert_allclose(info0["kp"], 8000.0)
    for key in info1:  # every key is documented
        assert f"``{key}``" in StewartPIDEnv.__doc__, key


def test_truncation_exactly_at_the_end_of_the_trajectory():
    e = StewartPIDEnv(case=1, duration_s=8.0)
    for t_before, truncated_expected in ((7.46, False), (7.96, False), (7.98, True)):
        sim = _FakeSimulator(np.full(6, 0.15), np.full(6, 1e-3))
        sim.t_s = t_before
        e._sim = sim
        _, _, terminated, truncated, info = e.step(np.zeros(18, np.float32))
        assert not terminated and truncated is truncated_expected, info["t_s"]


def test_error_weights_must_be_six_finite_non_negative_values():
    RewardConfig(error_weights=(1.0, 0.0, 2.0, 0.5, 1.0, 3.0))  # a zero weight is allowed
    for bad, message in (
        ((1.0,) * 5 + (-0.5,), r"error_weights\[5\] = -0.5 is invalid: it must be >= 0"),
        ((1.0,) * 5 + (np.inf,), r"error_weights\[5\] = inf is invalid"),
        ((1.0,) * 5, r"error_weights = \(1.0, 1.0, 1.0, 1.0, 1.0\) is invalid: it must be six"),
    ):
        with pytest.raises(ValueError, match=message):
            RewardConfig(error_weights=bad)
