"""The SIMD batch (stewart_pin.batch_kernels) against the scalar kernel it re-writes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_kernel_twins import random_state

from stewart_pin import batch_kernels as B
from stewart_pin import sim_kernels as K
from stewart_pin import step_kernels as SK
from stewart_pin.hydraulics import ActuatorParams
from stewart_pin.params import Geometry
from stewart_pin.simulator import END_STOP_FAILURE_M

GEOMETRY = Geometry()
BASE = np.ascontiguousarray(GEOMETRY.base_hinges_m)
PLAT = np.ascontiguousarray(GEOMETRY.platform_hinges_m)
LEG0 = np.ascontiguousarray(GEOMETRY.initial_leg_lengths_m)


def test_vexp_is_libms_exp_to_2_ulp():
    x = np.concatenate([np.linspace(-708.0, 709.0, 200001), np.linspace(-0.05, 0.01, 10001)])
    fast = np.array([B.vexp(v) for v in x])
    np.testing.assert_allclose(fast, np.exp(x), rtol=4.5e-16, atol=0)
    assert B.vexp(0.0) == 1.0 and math.isfinite(B.vexp(1e6)) and B.vexp(-1e6) >= 0.0


def test_rhs_batch_equals_the_scalar_right_hand_side_plant_by_plant():
    """Sixteen different plants (parameters, states with a spool on its stop, a chamber
    near vacuum, one above the relief setting, a piston past an end stop) in one call."""
    n = B.NL
    rng = np.random.default_rng(1)
    acts = [
        ActuatorParams(supply_pressure_pa=14e6 * (1 + 0.01 * j), coulomb_friction_n=150 + 10 * j)
        for j in range(n)
    ]
    pk = np.stack([a.packed(GEOMETRY.stroke_m) for a in acts])
    states = np.stack([random_state(np.random.default_rng(j)) for j in range(n)])
    states[2, 24] = -101325.0 + 5.0
    states[3, 30] = 18e6
    states[4, 2] -= 0.2  # pistons below their stops
    cur = rng.uniform(-40, 40, (n, 6))
    me = rng.normal(0, 1, (n, 6, 6))
    me = me @ me.transpose(0, 2, 1) * 0.1 + np.eye(6) * 5
    he = rng.normal(0, 100, (n, 6))
    pp = np.array([1000.0, 58.0, 63.0, 101.0, 0.01, -0.02, 0.15])
    g = np.zeros((B.G_ROWS, n))
    g[B.GX : B.GX + 43] = states.T
    g[B.GC : B.GC + 6] = cur.T
    g[B.GP : B.GP + pk.shape[1]] = pk.T
    g[B.GB : B.GB + 18] = BASE.reshape(18, 1)
    g[B.GL : B.GL + 18] = PLAT.reshape(18, 1)
    g[B.G0 : B.G0 + 6] = LEG0[:, None]
    g[B.GPP : B.GPP + 7] = pp[:, None]
    g[B.GME : B.GME + 36] = me.reshape(n, 36).T
    g[B.GHE : B.GHE + 6] = he.T
    o = np.zeros(B.O_ROWS * n)
    B.rhs_batch(g.ravel().copy(), o)
    o = o.reshape(B.O_ROWS, n)
    assert np.all(o[B.OK] == 1.0)
    for j in range(n):
        ref = K.rhs(states[j], cur[j], me[j], he[j], True, pk[j], BASE, PLAT, LEG0, pp)
        scale = np.maximum(np.abs(ref), 1e-300)
        np.testing.assert_array_less(np.abs(o[B.OD : B.OD + 43, j] - ref) / scale, 1e-13)


def _both_batches(venv, n_calls=3):
    """``n_calls`` agent steps of the vector env's plants through the scalar batch and the
    SIMD batch, from the same start: {name: (states, pids, ΔL, status, done, diag)}."""
    v, cfg = venv, venv._cfg
    n = v.num_envs
    runs = {}
    for name, step in (("scalar", SK.advance_many_refreshed), ("batched", B.advance_many_batched)):
        st, pid = v._states.copy(), v._pids.copy()
        m, h, diag = v._m_extra.copy(), v._h_extra.copy(), v._diag.copy()
        status, done, dl = np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros((n, 6))
        blocks = v._blocks.copy()
        active = np.ones(n, bool)
        for _ in range(n_calls):
            step(
                st, pid, v._gains, v._refs, blocks, active, v._mech_every,
                v._pid_every, v._mech_every, v._substeps, cfg.substep_s, cfg.pid_period_s,
                cfg.derivative_filter_s, cfg.current_limit_ma, v._modes, v._ff, v._ck, m, h,
                v._lp, v._pk, v._base, v._plat, v._leg0, v._pp, diag, cfg.end_stop_refine,
                cfg.end_stop_margin_m, END_STOP_FAILURE_M, status, done, dl,
            )  # fmt: skip
            blocks[active] += v._mech_every
            active &= status == SK.STATUS_OK
        runs[name] = (st, pid, dl, status, done, diag)
    return runs


def _assert_same(runs):
    (a_st, a_pid, a_dl, a_status, a_done, a_diag) = runs["scalar"]
    (b_st, b_pid, b_dl, b_status, b_done, b_diag) = runs["batched"]
    np.testing.assert_array_equal(a_status, b_status)
    np.testing.assert_array_equal(a_done, b_done)
    scale = np.abs(a_st).max(axis=0) + 1e-300
    np.testing.assert_array_less(np.abs(a_st - b_st) / scale, 1e-12)
    np.testing.assert_allclose(b_dl, a_dl, rtol=0, atol=1e-13)
    np.testing.assert_allclose(b_pid, a_pid, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(b_diag, a_diag, rtol=0, atol=1e-13)


def _random_gains(venv):
    n = venv.num_envs
    venv._gains[:] = (
        np.random.default_rng(0).uniform(0, 1, (n, 3, 6))
        * np.array([11000.0, 1.0, 400.0])[None, :, None]
    )


@pytest.mark.parametrize("num_envs", [16, 5])
def test_batched_step_equals_the_scalar_batch(num_envs):
    from rl.vector_env import StewartPIDVectorEnv

    venv = StewartPIDVectorEnv(num_envs, case=2, agent_start_s=4.0)
    venv.reset(seed=0)
    _random_gains(venv)
    _assert_same(_both_batches(venv))


@pytest.mark.slow
def test_batched_controllers_and_plants_differ_per_plant():
    """One batch of plants that differ in controller (PID, PID + feedforward, PID +
    feedforward + load), trajectory and actuator: the controllers sampled batch-wide equal
    the scalar kernel's sampling (feedforward currents included), plant by plant."""
    from rl.vector_env import StewartPIDVectorEnv

    kinds = ["pid", "pid+ff", "pid+ff+load"]
    plants = [
        {
            "controller": kinds[j % 3],
            "case": 1 + j % 2,
            "simulator_kwargs": {"actuator": ActuatorParams(supply_pressure_pa=14e6 + 2e5 * j)},
        }
        for j in range(6)
    ]
    venv = StewartPIDVectorEnv(6, env_kwargs=plants, agent_start_s=4.0, simd=True)
    venv.reset(seed=0)
    assert venv._simd and sorted(set(venv._modes.tolist())) == [0, 1, 2]
    _random_gains(venv)
    runs = _both_batches(venv)
    _assert_same(runs)
    pid = runs["batched"][1]
    assert np.all(pid[venv._modes == 0, 6] == 0.0)  # row 6: the feedforward current
    assert np.all(np.abs(pid[venv._modes > 0, 6]).max(axis=1) > 0.01)


def test_an_end_stop_in_one_plant_fails_that_plant_only():
    """A piston driven through its end stop in one plant of the batch: that plant alone
    gets STATUS_END_STOP (as in the scalar batch, with the same depth, cylinder and time);
    the others step on as if it were not there."""
    from rl.vector_env import StewartPIDVectorEnv

    soft = ActuatorParams(end_stop_stiffness_n_per_m=1e5, end_stop_damping_ns_per_m=0.0)
    plants = [{}, {}, {"simulator_kwargs": {"actuator": soft}}, {}, {}]
    venv = StewartPIDVectorEnv(5, env_kwargs=plants, case=2, agent_start_s=4.0)
    venv.reset(seed=0)
    _random_gains(venv)
    alone = _both_batches(venv)["batched"]
    # plant 2's platform lowered until a piston is 30 mm through its (soft) bottom stop
    dl = np.empty(6)
    for _ in range(20):
        K.legs_into(venv._states[2], venv._base[2], venv._plat[2], venv._leg0[2], dl)
        venv._states[2, 2] -= dl.min() + 0.03
    assert dl.min() == pytest.approx(-0.03, abs=1e-4)
    runs = _both_batches(venv)
    _assert_same(runs)
    st, pid, dl, status, done, diag = runs["batched"]
    assert status.tolist() == [SK.STATUS_OK] * 2 + [SK.STATUS_END_STOP] + [SK.STATUS_OK] * 2
    assert diag[2, 0] > END_STOP_FAILURE_M and diag[2, 2] >= 0
    others = [0, 1, 3, 4]
    np.testing.assert_array_equal(st[others], alone[0][others])
    np.testing.assert_array_equal(diag[others], alone[5][others])


def test_only_isothermal_batches_take_the_simd_path():
    pk = np.stack(
        [ActuatorParams().packed(0.3), ActuatorParams(air_polytropic_index=1.4).packed(0.3)]
    )
    assert B.batchable(pk[:1]) and not B.batchable(pk)
