"""Compiled (numba) outputs of :class:`rl.vector_env.StewartPIDVectorEnv`'s step.

After the plants' compiled step, every plant that stepped needs its reference, error,
observation, reward terms and flags: a few dozen small array operations per step in
NumPy (with the info dict, 45–48 µs per plant and step on a loaded machine, a
quarter of the batch's step; 14–15 µs with this loop and one info buffer,
``benchmarks/bench_vector_step.py``).  :func:`finish_rows`
does them in one compiled loop over plants with the arithmetic of :func:`rl.env.reward_terms`
and of the single env's observation (held to the single env to 1e-12 in
``tests/test_rl_vector_env.py``).

Per-plant constants of the task come packed in one row per plant (:func:`pack_task`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["TASK_COLUMNS", "pack_task", "finish_rows", "gains_from_actions"]

# columns of the packed task rows (pack_task)
T_W = 0  # the six error weights
T_KEB, T_KEA, T_ETH, T_KEMAX, T_KCB, T_KCA, T_CTH, T_KT = range(6, 14)
T_LO, T_HI, T_DUR = 14, 15, 16  # stroke limits with their tolerance (m), duration (s)
T_OFF = 17  # the 24 observation offsets
T_SCALE = T_OFF + 24  # the 24 observation scales
TASK_COLUMNS = T_SCALE + 24


def pack_task(envs: list) -> np.ndarray:
    """(N, TASK_COLUMNS) rows of the per-plant task constants of single envs
    (:class:`rl.env.StewartPIDEnv`): reward, stroke limits, duration, observation scales."""
    rows = np.zeros((len(envs), TASK_COLUMNS))
    for j, e in enumerate(envs):
        r, s = e.reward_config, e.obs_scales
        rows[j, T_W : T_W + 6] = np.asarray(r.error_weights, dtype=float)
        rows[j, T_KEB : T_KT + 1] = (
            r.k_e_below,
            r.k_e_above,
            r.e_threshold_m2,
            r.k_emax,
            r.k_cp_below,
            r.k_cp_above,
            r.cp_threshold_m2,
            r.k_t,
        )
        rows[j, T_LO] = e.stroke_limits_m[0] - e.stroke_tolerance_m
        rows[j, T_HI] = e.stroke_limits_m[1] + e.stroke_tolerance_m
        rows[j, T_DUR] = e.trajectory.duration_s
        rows[j, T_OFF : T_OFF + 6] = s.delta_l_offset_m
        scales = (s.delta_l_scale_m, s.error_scale_m, s.integral_scale_ms, s.current_scale_ma)
        for k, scale in enumerate(scales):
            rows[j, T_SCALE + 6 * k : T_SCALE + 6 * k + 6] = scale
    return rows


@njit(cache=True)
def finish_rows(
    rows, given, blocks, block_s, pid_period, refs, ref_rows, dl, pids, task, clip, obs,
    rewards, terminated, truncated, out, beyond, t_info, signals, terms,
):  # fmt: skip
    """Outputs of the plants with ``rows[j]`` after a step, in place.

    Inputs per plant ``j``: ``blocks[j]`` its block count (time = ``blocks · block_s``,
    s), ``refs[j]`` (K, 6) its reference table at the PID period ``pid_period`` with
    ``ref_rows[j]`` valid rows, ``dl[j]`` (6,) ΔL (m), ``pids[j]`` (7, 6) its controller
    state (row 3 current, mA; row 4 error integral, m·s), ``task[j]`` its packed task
    (:func:`pack_task`); ``clip`` the observation clip.  Where ``given[j]``, the reference
    is the one already in ``signals[1, j]``.

    Writes ``obs[j]`` (24, float32), ``rewards[j]``, ``terminated[j]`` (a stroke limit
    left), ``truncated[j]`` (the trajectory's end), ``out[j]`` (6,) the cylinders outside
    their stroke limits, ``t_info[j]``, ``signals[:, j]`` (ΔL, reference, error, current)
    and ``terms[:, j]`` (position, max error, coupling, over travel).  A plant whose time
    is past its reference table (``beyond[j]`` set, nothing else written) is left to the
    caller, who evaluates its trajectory there and calls again with ``given``.  Returns
    (plants past their table, plants terminated).
    """
    n_beyond = 0
    n_done = 0
    e = np.empty(6)
    for j in range(rows.shape[0]):
        if not rows[j]:
            continue
        t = blocks[j] * block_s
        beyond[j] = False
        if not given[j]:
            k = np.rint(t / pid_period)
            if k >= ref_rows[j]:
                beyond[j] = True
                n_beyond += 1
                continue
            for i in range(6):
                signals[1, j, i] = refs[j, int(k), i]
        tj = task[j]
        done = False
        for i in range(6):
            d = dl[j, i]
            signals[0, j, i] = d
            signals[2, j, i] = signals[1, j, i] - d
            signals[3, j, i] = pids[j, 3, i]
            out[j, i] = d < tj[T_LO] or d > tj[T_HI]
            done = done or out[j, i]
        # rl.env.reward_terms
        e_thr, c_thr = tj[T_ETH], tj[T_CTH]
        position = 0.0
        e2max = -np.inf
        for i in range(6):
            e[i] = signals[2, j, i] * tj[T_W + i]
            e2 = e[i] ** 2
            position += (tj[T_KEB] if e2 <= e_thr else tj[T_KEA]) * (e_thr - e2)
            e2max = max(e2max, e2)
        coupling = 0.0
        for m in range(6):
            for q in range(m + 1, 6):
                c = abs(e[m] * e[q])
                coupling += (tj[T_KCB] if c <= c_thr else tj[T_KCA]) * (c_thr - c)
        max_error = -tj[T_KEMAX] * e2max
        over_travel = -tj[T_KT] * (1.0 if done else 0.0)
        terms[0, j], terms[1, j], terms[2, j], terms[3, j] = (
            position,
            max_error,
            coupling,
            over_travel,
        )
        rewards[j] = position + max_error + coupling + over_travel
        # the single env's observation (StewartPIDEnv._observation)
        for c in range(24):
            i = c % 6
            raw = (
                signals[0, j, i]
                if c < 6
                else (signals[2, j, i] if c < 12 else (pids[j, 4, i] if c < 18 else pids[j, 3, i]))
            )
            v = (raw - tj[T_OFF + c]) / tj[T_SCALE + c]
            obs[j, c] = np.float32(min(max(v, -clip), clip))
        t_info[j] = t
        terminated[j] = done
        truncated[j] = (not done) and t >= tj[T_DUR] - 1e-9
        n_done += done
    return n_beyond, n_done


@njit(cache=True)
def gains_from_actions(a, low, span, gains):
    """``gains`` (N, 18) = ``low + (a + 1) / 2 · span`` of the actions ``a`` (N, 18), each
    clipped to [-1, 1] (:func:`rl.env.gains_from_action` for many plants).  Returns the
    largest |a| (inf where an action is not finite), for the caller's range check."""
    worst = 0.0
    for j in range(a.shape[0]):
        for c in range(a.shape[1]):
            x = a[j, c]
            if not np.isfinite(x):
                worst = np.inf
                x = 0.0
            worst = max(worst, abs(x))
            x = min(max(x, -1.0), 1.0)
            gains[j, c] = low[j, c] + (x + 1.0) / 2.0 * span[j, c]
    return worst
