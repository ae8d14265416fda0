"""batch_max_abs_error_m: N plants' policy rollouts in one vector env equal N single rollouts
(to the float32 rounding of the observations the policy sees)."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from rl.env import GainBox, StewartPIDEnv
from rl.rollout import batch_max_abs_error_m, rollout
from rl.vector_env import StewartPIDVectorEnv
from stewart_pin.trajectories import sine_family

LOG_BOX = GainBox(ki=(0.1, 800.0), kd=(0.1, 400.0), scale="log")
SETTINGS = {
    "case": 2,
    "duration_s": 5.6,
    "agent_start_s": 4.8,
    "privileged_observation": True,
    "gain_box": LOG_BOX,
}


def _policy(obs: np.ndarray) -> np.ndarray:
    """A fixed nonlinear map of the first 36 observations (as an actor with
    ``actor_inputs=36``), row by row (no BLAS: a batch row equals a single call)."""
    w = np.random.default_rng(7).normal(0.0, 0.3, (36, 18))
    return np.tanh((np.asarray(obs, float)[..., :36, None] * w).sum(axis=-2) - 0.2)


def test_batch_equals_single_rollouts():
    trajectories = [sine_family(2, s, duration_s=5.6) for s in (1000, 1001, 1002)]
    from_s = 5.0
    venv = StewartPIDVectorEnv(
        3,
        env_kwargs=[{"trajectory": t} for t in trajectories],
        autoreset_mode=AutoresetMode.DISABLED,
        **SETTINGS,
    )
    batch = batch_max_abs_error_m(venv, _policy, from_s)
    singles = [
        rollout(StewartPIDEnv(**{**SETTINGS, "trajectory": t}), _policy).max_abs_error_m(from_s)
        for t in trajectories
    ]
    assert batch.shape == (3, 6) and np.all(batch > 0)
    # the batch's states equal the single envs' to 1e-12 (tests/test_rl_vector_env.py), but
    # the policy sees float32 observations: a last-place difference of a state can round
    # an observation one float32 step apart (6e-8), and the policy's action with it
    np.testing.assert_allclose(batch, np.stack(singles), rtol=1e-7, atol=0.0)
    # the trajectories differ, and so do their errors
    assert np.ptp(batch, axis=0).min() > 0
    # a second call starts from the same reset: the same result
    np.testing.assert_array_equal(batch_max_abs_error_m(venv, _policy, from_s), batch)


def test_batch_rollout_needs_a_vector_env_without_autoreset():
    venv = StewartPIDVectorEnv(2, **SETTINGS)
    with pytest.raises(ValueError, match="AutoresetMode.DISABLED"):
        batch_max_abs_error_m(venv, _policy, 5.0)
    ended = StewartPIDVectorEnv(2, autoreset_mode=AutoresetMode.DISABLED, **SETTINGS)
    with pytest.raises(ValueError, match=r"plant 0 has no samples at t >= 9.0 s"):
        batch_max_abs_error_m(ended, _policy, 9.0)


def test_validation_rollouts_batched_or_one_by_one_agree():
    """rl.train.ValidationRollouts: the vector env where the settings allow it (the excess
    term left out), single envs with a running-peak term (its peaks are in the privileged
    observation); the errors agree (the reward does not change the plant's errors)."""
    import dataclasses

    from rl.env import RewardConfig
    from rl.selection import ValidationSet
    from rl.train import Args, ValidationRollouts

    args = Args(
        case=2,
        duration_s=5.6,
        agent_start_s=4.8,
        privileged_critic=True,
        gain_box=LOG_BOX,
        validation=ValidationSet(grid="agent-step"),
    )
    excess = RewardConfig(k_excess=1e5, excess_level_m=2e-3)
    batched = ValidationRollouts(dataclasses.replace(args, reward=excess))
    single = ValidationRollouts(dataclasses.replace(args, reward=RewardConfig(k_peak=1e5)))
    assert batched.venv is not None and single.venv is None and len(single.envs) == 3
    assert all(e.reward_config.k_excess == 0 for e in batched.envs)
    np.testing.assert_allclose(batched.pid_max_abs_error_m, single.pid_max_abs_error_m, rtol=1e-12)
    np.testing.assert_allclose(
        batched.max_abs_error_m(_policy, 5.0), single.max_abs_error_m(_policy, 5.0), rtol=1e-7
    )


def test_validation_on_the_record_grid_sees_what_the_agent_samples_miss():
    """ValidationSet.grid 'record' (the default): single envs with recordings, whose max |e|
    is the 1 ms recording's, at least the agent-step samples' on every cylinder (the record
    grid holds the agent instants), and equal
    to a recorded rollout's computed independently (rl.rollout.rollout on a fresh env)."""
    import dataclasses

    from rl.env import StewartPIDEnv
    from rl.rollout import rollout
    from rl.selection import ValidationSet
    from rl.train import Args, ValidationRollouts, env_kwargs

    args = Args(case=2, duration_s=5.6, agent_start_s=4.8, privileged_critic=True)
    fine = ValidationRollouts(args)
    coarse = ValidationRollouts(
        dataclasses.replace(args, validation=ValidationSet(grid="agent-step"))
    )
    assert fine.venv is None and all(e.record for e in fine.envs)
    e_fine = fine.max_abs_error_m(_policy, 5.0)
    e_coarse = coarse.max_abs_error_m(_policy, 5.0)
    for f, c in zip(e_fine, e_coarse, strict=True):  # the vector env: 1e-7 of the single's
        assert np.all(f >= c * (1 - 1e-6))
    traj = args.validation.trajectories(2, 5.6)[1]
    env = StewartPIDEnv(**{**env_kwargs(args), "trajectory": traj}, record=True)
    np.testing.assert_array_equal(e_fine[1], rollout(env, _policy).max_abs_error_m(5.0))
