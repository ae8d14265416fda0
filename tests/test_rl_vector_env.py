"""StewartPIDVectorEnv: N plants in one compiled call, equal to N single envs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import rl  # noqa: F401  (registers the envs)
from rl.env import ENV_ID, TASK_IDS
from rl.vector_env import StewartPIDVectorEnv
from stewart_pin import kinematics
from stewart_pin.hydraulics import ActuatorParams
from stewart_pin.params import Geometry
from stewart_pin.simulator import SimulatorConfig
from stewart_pin.trajectories import Sine, Trajectory

# four plants that differ in case, start, seed, reward weights, stroke limits, plant
# parameters and episode length; plant 2 terminates (narrow stroke), plant 3 is truncated
# early by its short trajectory, all by the common time limit
PLANTS = [
    {"case": 2, "agent_start_s": 5.0},
    {"case": 1, "agent_start_s": 4.0, "reward": {"error_weights": (2.0, 1, 1, 1, 0.5, 1)}},
    {"case": 2, "agent_start_s": 5.0, "stroke_limits_m": (0.0, 0.16), "stroke_tolerance_m": 0.0},
    {
        "case": 1,
        "duration_s": 5.3,
        "agent_start_s": 5.0,
        "simulator_kwargs": {"actuator": ActuatorParams(supply_pressure_pa=15e6)},
    },
]
MAX_STEPS = 25


def single_envs():
    return [gym.make(ENV_ID, max_episode_steps=MAX_STEPS, **kw) for kw in PLANTS]


def run_singles(actions: np.ndarray, seeds: list[int]):
    """N single envs with Gymnasium's next-step autoreset, done by hand."""
    envs = single_envs()
    obs = [e.reset(seed=s)[0] for e, s in zip(envs, seeds, strict=True)]
    rows = [np.stack(obs)]
    rewards, terms, truncs = [], [], []
    pending = [False] * len(envs)
    for a in actions:
        o_t, r_t, te_t, tr_t = [], [], [], []
        for j, e in enumerate(envs):
            if pending[j]:
                o, r, te, tr = e.reset()[0], 0.0, False, False
            else:
                o, r, te, tr, _ = e.step(a[j])
            pending[j] = te or tr
            o_t.append(o)
            r_t.append(r)
            te_t.append(te)
            tr_t.append(tr)
        rows.append(np.stack(o_t))
        rewards.append(r_t)
        terms.append(te_t)
        truncs.append(tr_t)
    return np.stack(rows), np.array(rewards), np.array(terms), np.array(truncs)


@pytest.mark.parametrize("simd", [True, False])
def test_vector_env_equals_single_envs_to_1e_12(simd):
    n_steps = 60
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (n_steps, len(PLANTS), 18)).astype(np.float32)
    seeds = [3, 1, 4, 1]
    obs_s, rew_s, term_s, trunc_s = run_singles(actions, seeds)
    venv = StewartPIDVectorEnv(
        len(PLANTS), max_episode_steps=MAX_STEPS, env_kwargs=PLANTS, simd=simd
    )
    obs, _ = venv.reset(seed=seeds)
    assert venv._simd is simd
    rows, rewards, terms, truncs = [obs], [], [], []
    for a in actions:
        o, r, te, tr, info = venv.step(a)
        rows.append(o)
        rewards.append(r)
        terms.append(te)
        truncs.append(tr)
    np.testing.assert_array_equal(np.array(terms), term_s)
    np.testing.assert_array_equal(np.array(truncs), trunc_s)
    np.testing.assert_allclose(np.stack(rows), obs_s, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.array(rewards), rew_s, rtol=1e-12, atol=1e-9)
    # the batch exercised termination, the trajectory's end and the time limit
    assert term_s[:, 2].any() and trunc_s[:, 3].any() and trunc_s[:, 0].any()
    assert set(info) >= {"t_s", "_t_s", "error_m", "reward/position", "kp", "failure"}


def test_privileged_observation_and_log_boxes_equal_single_envs_to_1e_12():
    """The reference preview after the 24 observations (every plant) and a logarithmic
    gain box (plants 0 and 2, one of them another box): observations, rewards and the
    gains sent equal N single envs'."""
    from rl.env import GainBox

    log_a = GainBox(ki=(0.1, 800.0), kd=(0.1, 400.0), scale="log")
    log_b = GainBox(kp=(6000.0, 10000.0), ki=(1.0, 100.0), kd=(0.5, 50.0), scale="log")
    plants = [
        {**PLANTS[0], "gain_box": log_a},
        PLANTS[1],
        {**PLANTS[2], "gain_box": log_b},
        PLANTS[3],
    ]
    n_steps = 40
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (n_steps, len(plants), 18)).astype(np.float32)
    seeds = [0, 1, 2, 3]
    singles = [
        gym.make(ENV_ID, max_episode_steps=MAX_STEPS, privileged_observation=True, **kw)
        for kw in plants
    ]
    venv = StewartPIDVectorEnv(
        len(plants),
        max_episode_steps=MAX_STEPS,
        env_kwargs=plants,
        autoreset_mode=AutoresetMode.DISABLED,
        privileged_observation=True,
    )
    assert venv.single_observation_space.shape == (36,)
    obs, _ = venv.reset(seed=seeds)
    single_obs = [e.reset(seed=s)[0] for e, s in zip(singles, seeds, strict=True)]
    np.testing.assert_array_equal(obs, np.stack(single_obs))
    ended = [False] * len(plants)
    checked = 0
    for a in actions:
        o, r, te, tr, info = venv.step(a)
        for j, e in enumerate(singles):
            if ended[j]:
                continue
            oj, rj, tej, trj, ij = e.step(a[j])
            np.testing.assert_allclose(o[j], oj, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(r[j], rj, rtol=1e-12, atol=1e-9)
            assert (te[j], tr[j]) == (tej, trj)
            for k in ("kp", "ki", "kd"):
                np.testing.assert_allclose(info[k][j], ij[k], rtol=1e-12)
            ended[j] = tej or trj
            checked += 1
    assert checked > 60 and ended[2]
    # the preview moved: the motion start lies inside plants 0 and 1's episodes
    assert np.ptp(o[:, 24:]) > 0


def test_make_vec_returns_it_with_gymnasium_semantics():
    venv = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", case=2)
    assert isinstance(venv.unwrapped, StewartPIDVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert venv.single_observation_space.shape == (24,)
    assert venv.observation_space.shape == (3, 24) and venv.action_space.shape == (3, 18)
    assert venv.unwrapped.max_episode_steps == 1000
    obs, info = venv.reset(seed=0)
    assert obs.shape == (3, 24) and info["t_s"].shape == (3,) and info["_t_s"].all()
    obs, reward, terminated, truncated, info = venv.step(venv.action_space.sample())
    assert reward.shape == (3,) and terminated.dtype == bool and info["kp"].shape == (3, 6)
    task = gym.make_vec(TASK_IDS[1], num_envs=2, vectorization_mode="vector_entry_point")
    assert task.unwrapped.max_episode_steps == 800
    assert task.unwrapped.envs[1].agent_start_s == 4.0


def test_disabled_autoreset_keeps_a_finished_plant_finished():
    venv = StewartPIDVectorEnv(
        2, autoreset_mode="Disabled", case=1, agent_start_s=5.0, duration_s=5.1
    )
    venv.reset(seed=0)
    zero = np.zeros((2, 18), np.float32)
    for _ in range(5):
        obs, reward, terminated, truncated, _ = venv.step(zero)
    assert truncated.all() and not terminated.any()
    obs2, reward2, _, truncated2, _ = venv.step(zero)
    np.testing.assert_array_equal(obs2, obs)
    assert truncated2.all() and np.all(reward2 == 0.0)
    obs3, _ = venv.reset(options={"reset_mask": np.array([True, False])})
    _, _, _, truncated3, _ = venv.step(zero)
    assert truncated3.tolist() == [False, True]


def test_the_default_path_by_batch_size():
    from rl.vector_env import SIMD_MIN_PLANTS

    for n, simd in ((SIMD_MIN_PLANTS - 1, False), (SIMD_MIN_PLANTS, True)):
        venv = StewartPIDVectorEnv(n, case=2, agent_start_s=5.0, duration_s=5.02)
        venv.reset(seed=0)
        assert venv._simd is simd


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="simd must be True, False or None, got 'yes'"):
        StewartPIDVectorEnv(2, case=1, simd="yes")
    venv = StewartPIDVectorEnv(2, case=1)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((2, 18)))
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2, 18\)"):
        venv.step(np.zeros(18))
    with pytest.raises(ValueError, match=r"\[-1, 1\]"):
        venv.step(np.full((2, 18), 2.0))
    with pytest.raises(ValueError, match="num_envs"):
        StewartPIDVectorEnv(0)
    coarse = SimulatorConfig(substep_s=5e-4)
    mixed = StewartPIDVectorEnv(
        2, env_kwargs=[{}, {"simulator_kwargs": {"config": coarse}}], case=1
    )
    with pytest.raises(ValueError, match="clocks"):
        mixed.reset(seed=0)


def test_pinocchio_leg_refresh_path_equals_single_envs():
    """leg_dynamics="pinocchio" (shared by the batch): the legs refreshed by Pinocchio
    between compiled calls, as the single env then does; equal to 1e-12 as well."""
    config = SimulatorConfig(leg_dynamics="pinocchio")
    kw = {"case": 2, "agent_start_s": 5.0, "simulator_kwargs": {"config": config}}
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1, 1, (8, 2, 18)).astype(np.float32)
    singles = [gym.make(ENV_ID, **kw) for _ in range(2)]
    obs_s = [np.stack([e.reset(seed=s)[0] for e, s in zip(singles, (7, 8), strict=True)])]
    for a in actions:
        obs_s.append(np.stack([e.step(a[j])[0] for j, e in enumerate(singles)]))
    venv = StewartPIDVectorEnv(2, **kw)
    obs = [venv.reset(seed=[7, 8])[0]]
    assert not venv._fused
    for a in actions:
        obs.append(venv.step(a)[0])
    np.testing.assert_allclose(np.stack(obs), np.stack(obs_s), rtol=1e-12, atol=1e-12)


def _assert_infos_equal(vinfo, sinfos):
    for j, sinfo in enumerate(sinfos):
        for key, value in sinfo.items():
            assert vinfo[f"_{key}"][j], key
            if key == "failure":
                continue
            # 1e-12 of the array's scale (a current of 40 mA is 1e4 A/m times an error)
            atol = 1e-12 * max(1.0, float(np.max(np.abs(value))))
            np.testing.assert_allclose(vinfo[key][j], value, rtol=1e-12, atol=atol, err_msg=key)
        assert vinfo["failure"][j] == sinfo.get("failure", "")
        assert vinfo["_failure"][j] == ("failure" in sinfo)


@pytest.mark.slow
def test_infos_equal_single_envs_with_mixed_controllers():
    """Plants under different controllers (PID with feedforward, with load feedforward,
    plain PID on a narrow stroke that terminates) in one batch: every info array (reward
    terms, time, signals, gains, the failure text) equals the single envs' infos, step
    by step, across the terminated plant's autoreset."""
    plants = [
        {"case": 2, "agent_start_s": 5.0, "controller": "pid+ff"},
        {"case": 1, "agent_start_s": 4.0, "controller": "pid+ff+load"},
        {
            "case": 2,
            "agent_start_s": 5.0,
            "stroke_limits_m": (0.0, 0.16),
            "stroke_tolerance_m": 0.0,
        },
    ]
    seeds = [5, 6, 7]
    rng = np.random.default_rng(2)
    actions = rng.uniform(-1, 1, (40, len(plants), 18)).astype(np.float32)
    singles = [gym.make(ENV_ID, max_episode_steps=MAX_STEPS, **kw) for kw in plants]
    venv = StewartPIDVectorEnv(len(plants), max_episode_steps=MAX_STEPS, env_kwargs=plants)
    _, vinfo = venv.reset(seed=seeds)
    _assert_infos_equal(vinfo, [e.reset(seed=s)[1] for e, s in zip(singles, seeds, strict=True)])
    pending = [False] * len(plants)
    failures = 0
    for a in actions:
        obs, reward, _, _, vinfo = venv.step(a)
        sinfos = []
        for j, e in enumerate(singles):
            if pending[j]:
                o, info = e.reset()
                r, pending[j] = 0.0, False
            else:
                o, r, te, tr, info = e.step(a[j])
                pending[j] = te or tr
                failures += "failure" in info
            np.testing.assert_allclose(obs[j], o, rtol=1e-12, atol=1e-12)
            assert reward[j] == pytest.approx(r, rel=1e-12, abs=1e-9)
            sinfos.append(info)
        _assert_infos_equal(vinfo, sinfos)
    assert failures >= 1  # the narrow stroke's termination was compared too


def test_a_time_past_the_reference_table_evaluates_the_trajectory():
    """A plant whose time is past its tabulated reference (forced here by hiding its
    table) gets the trajectory's ΔL evaluated at that time: the same step as from the
    table, the other plants untouched."""
    kw = {"case": 1, "agent_start_s": 5.0}
    zero = np.zeros((3, 18), np.float32)
    tabled, hidden = StewartPIDVectorEnv(3, **kw), StewartPIDVectorEnv(3, **kw)
    tabled.reset(seed=0)
    hidden.reset(seed=0)
    hidden._ref_rows[1] = 0
    for _ in range(3):
        a = tabled.step(zero)
        b = hidden.step(zero)
        np.testing.assert_allclose(b[0], a[0], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(b[1], a[1], rtol=1e-12, atol=1e-9)
        ref_a, ref_b = a[4]["reference_delta_l_m"], b[4]["reference_delta_l_m"]
        np.testing.assert_array_equal(ref_b[[0, 2]], ref_a[[0, 2]])
        np.testing.assert_allclose(ref_b[1], ref_a[1], rtol=0, atol=1e-12)


def test_scalar_batch_path_equals_single_envs():
    """Plants with polytropic air (n = 1.4) take the scalar batch (no SIMD path); the
    step's outputs, computed by the same compiled loop, equal the single envs' too."""
    air = ActuatorParams(air_polytropic_index=1.4)
    kw = {"case": 2, "agent_start_s": 5.0, "simulator_kwargs": {"actuator": air}}
    actions = np.random.default_rng(9).uniform(-1, 1, (6, 2, 18)).astype(np.float32)
    singles = [gym.make(ENV_ID, **kw) for _ in range(2)]
    venv = StewartPIDVectorEnv(2, **kw)
    obs, vinfo = venv.reset(seed=[1, 2])
    assert venv._fused and not venv._simd
    sinfos = [e.reset(seed=s)[1] for e, s in zip(singles, (1, 2), strict=True)]
    _assert_infos_equal(vinfo, sinfos)
    for a in actions:
        obs, reward, _, _, vinfo = venv.step(a)
        steps = [e.step(a[j]) for j, e in enumerate(singles)]
        np.testing.assert_allclose(obs, np.stack([s[0] for s in steps]), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(reward, [s[1] for s in steps], rtol=1e-12, atol=1e-9)
        _assert_infos_equal(vinfo, [s[4] for s in steps])


def _leg_6_alone(amplitude_m: float = 0.02) -> Trajectory:
    """A sine of the pose that moves cylinder 6 alone (the others by < 0.3 mm): the pose
    direction ``(∂ΔL/∂pose)⁻¹ e_6`` at mid stroke (central differences)."""
    geometry = Geometry()
    mid = kinematics.mid_stroke_pose(geometry)
    jac = np.empty((6, 6))
    for c in range(6):
        d = np.zeros(6)
        d[c] = 1e-6
        up = kinematics.inverse_kinematics(mid + d, geometry)
        jac[:, c] = (up - kinematics.inverse_kinematics(mid - d, geometry)) / 2e-6
    amplitude = np.linalg.solve(jac, np.eye(6)[5]) * amplitude_m
    sine = Sine(amplitude=tuple(amplitude), frequency_rad_s=(np.pi,) * 6)
    return Trajectory(
        components=(sine,), duration_s=2.0, rise_s=0.0, motion_start_s=0.0, name="leg 6 alone"
    )


@pytest.mark.parametrize("simd", [True, False])
def test_cylinder_6_alone_leaving_its_stroke_terminates_like_the_single_env(simd):
    """Only cylinder 6 crosses the upper stroke limit (10 mm above its start): the vector
    env terminates that plant at the single env's step, with the same failure, and leaves
    the plant beside it (a wide stroke) running."""
    trajectory = _leg_6_alone()
    hi = float(trajectory.delta_l(0.0)[5]) + 0.01
    narrow = {"trajectory": trajectory, "stroke_limits_m": (0.0, hi)}
    plants = [narrow, {"trajectory": trajectory}]
    single = gym.make(ENV_ID, **narrow).unwrapped
    single.reset(seed=0)
    venv = StewartPIDVectorEnv(2, env_kwargs=plants, simd=simd)
    venv.reset(seed=0)
    zero = np.zeros(18, np.float32)
    for step in range(60):
        _, _, term, _, info = single.step(zero)
        _, _, vterm, _, vinfo = venv.step(np.stack([zero, zero]))
        assert vterm[0] == term, f"step {step}: vector env {vterm[0]}, single env {term}"
        if term:
            break
    assert term and not vterm[1], "cylinder 6 never left the narrow stroke"
    assert vinfo["failure"][0] == info["failure"]
    assert info["failure"].count("cylinder") == 1 and "cylinder 6 at" in info["failure"]
