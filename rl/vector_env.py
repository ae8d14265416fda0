"""``StewartPIDVectorEnv``: N ``StewartPID-v0`` plants stepped in one compiled call.

A :class:`gymnasium.vector.VectorEnv` (Gymnasium 1.x semantics) whose sub-environments
are :class:`~rl.env.StewartPIDEnv` plants. Per agent step it maps the N actions to gains
at once, advances all plants through the whole agent step in one compiled call and
computes observations, rewards and terminations as arrays.  The call is
:func:`stewart_pin.batch_kernels.advance_many_batched` — the plants' RK4 substeps in
lockstep, each right-hand-side evaluation vectorised across plants (SIMD), the legs'
dynamics and the controllers per plant as in the single simulator — where every plant's
air is isothermal (the default) and the batch has :data:`SIMD_MIN_PLANTS` plants or more
(``simd``), else :func:`stewart_pin.step_kernels.advance_many_refreshed` (the single
simulator's compiled step in a loop over plants).  With ``leg_dynamics="pinocchio"`` (a
:class:`~stewart_pin.simulator.SimulatorConfig` clock the batch shares) the legs'
dynamics are refreshed by Pinocchio from Python, one call per plant and mechanics period,
between calls of :func:`stewart_pin.sim_kernels.advance_many`, as the single env does then.
The step's outputs (references, errors, observations, reward terms, flags, info arrays)
come from one compiled loop over the plants (:func:`rl.vector_kernels.finish_rows`).
Observations, rewards, terminations, truncations and infos equal those of N single envs
to 1e-12 (``tests/test_rl_vector_env.py``).

Plants in one batch may differ in trajectory (``case``, ``trajectory``, ``duration_s``,
``agent_start_s``), reward, observation scales, gain box (affine or logarithmic), stroke
limits and plant parameters (``simulator_kwargs``: ``actuator``, ``geometry``,
``inertia``), given per plant in ``env_kwargs``; they share the simulator's clocks, the
observation clip and whether the observation carries the reference preview
(``privileged_observation``). The reward's peak and excess terms are single-env only.

Made by ``gymnasium.make_vec("StewartPID-v0", num_envs=N,
vectorization_mode="vector_entry_point")`` (and the ``StewartPID-Case*-v0`` ids).
Autoreset: ``AutoresetMode.NEXT_STEP`` (Gymnasium's default: the step after a sub-env's
episode ended resets it and ignores its action) or ``AutoresetMode.DISABLED`` (a finished
plant stays finished, reward 0, same flags, until ``reset(options={"reset_mask": m})``).
``infos`` is a dict of arrays with the single env's keys and Gymnasium's ``_key`` masks
(the numeric ones views of one fresh copy per step: a step never changes what an earlier
step returned).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from rl.env import REWARD_TERMS, StewartPIDEnv
from stewart_pin.validation import Range, check_number

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from stewart_pin.simulator import Simulator

__all__ = ["StewartPIDVectorEnv"]

_SIGNALS = ("delta_l_m", "reference_delta_l_m", "error_m", "current_ma")
"""The (N, 6) info arrays of the plants' signals, in :func:`rl.vector_kernels.finish_rows`'s order."""
_INFO_FLOATS = len(REWARD_TERMS) + 1 + 6 * len(_SIGNALS) + 18
"""Floats per plant of the numeric info arrays (reward terms, time, signals, gains)."""

_CLOCKS = (
    "end_stop_refine",
    "end_stop_margin_m",
    "agent_step_s",
    "pid_period_s",
    "substep_s",
    "mechanics_period_s",
    "leg_dynamics",
    "current_limit_ma",
    "derivative_filter_s",
)


SIMD_MIN_PLANTS = 10
"""The smallest batch that ``simd=None`` vectorises across plants: below it the SIMD path
costs as much or more per plant-step than the loop over plants (one core, case 2, ms per
plant-step SIMD vs loop: 0.91 vs 0.29 at 2 plants, 0.42 vs 0.24 at 4, 0.23 vs 0.22 at 8,
0.16 vs 0.24 at 12, 0.13 vs 0.25 at 16; ``python benchmarks/bench_vector_paths.py``)."""

MAX_NUM_ENVS = 1024
"""Most plants of one vector env: each holds about 4.7 MB once reset (its simulator, model
data and buffers; measured over 200 plants), so 1024 plants take about 5 GB and 2 s to
build (one core; ``num_envs=10**7`` would ask for 47 TB). Checked before any plant is
built."""


class StewartPIDVectorEnv(gym.vector.VectorEnv):
    """N gain-scheduled Stewart platforms, one compiled call per step.

    Parameters
    ----------
    num_envs
        Number of plants.
    max_episode_steps
        Truncate each plant's episode after this many steps (as ``TimeLimit`` does); None:
        only at the trajectory's end.
    env_kwargs
        Per-plant arguments of :class:`~rl.env.StewartPIDEnv`, a list of ``num_envs``
        dicts, each applied over ``kwargs``.
    autoreset_mode
        ``AutoresetMode.NEXT_STEP`` (default) or ``AutoresetMode.DISABLED``.
    simd
        True: the plants' RK4 substeps in lockstep, vectorised across plants
        (:func:`stewart_pin.batch_kernels.advance_many_batched`), where every plant's air is
        isothermal; False: plant after plant (the single simulator's compiled step in a
        loop); None (default): vectorised from :data:`SIMD_MIN_PLANTS` plants on, where it
        is the faster of the two (``benchmarks/bench_vector_paths.py``).
    **kwargs
        :class:`~rl.env.StewartPIDEnv` arguments shared by all plants.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int | None = None,
        env_kwargs: list[dict[str, Any]] | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        simd: bool | None = None,
        **kwargs: Any,
    ) -> None:
        if simd not in (None, True, False):
            raise ValueError(f"simd must be True, False or None, got {simd!r}")
        self._simd_wanted = simd
        check_number(
            "StewartPIDVectorEnv", "num_envs", num_envs, Range(ge=1, le=MAX_NUM_ENVS), integer=True
        )
        n = self.num_envs = int(num_envs)
        if env_kwargs is not None and len(env_kwargs) != n:
            raise ValueError(f"env_kwargs has {len(env_kwargs)} entries for num_envs = {n}")
        if max_episode_steps is not None and int(max_episode_steps) < 1:
            raise ValueError(f"max_episode_steps must be >= 1 (or None), got {max_episode_steps}")
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        mode = AutoresetMode(autoreset_mode)
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.DISABLED):
            raise ValueError(f"autoreset_mode {mode} not supported (NEXT_STEP or DISABLED)")
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        if kwargs.get("render_mode") is not None:
            raise ValueError("StewartPIDVectorEnv does not render; make single envs for that")
        kwargs.pop("render_mode", None)
        self.envs = [StewartPIDEnv(**{**kwargs, **(env_kwargs or [{}] * n)[j]}) for j in range(n)]
        first = self.envs[0]
        if any(e.reward_config.step_peaks for e in self.envs):
            raise ValueError(
                "a reward term on the 1 ms grid (RewardConfig.k_peak, k_worst_peak or k_excess "
                "> 0) is not supported by StewartPIDVectorEnv (num_envs > 1); use the single env"
            )
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        for j, e in enumerate(self.envs):
            if e.observation_space != first.observation_space:
                raise ValueError(f"plant {j} has another observation clip than plant 0")
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, n)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, n)

        # per-plant constants of the task, packed one row per plant (rl.vector_kernels)
        from rl.vector_kernels import T_KT, pack_task

        boxes = [e.gain_box for e in self.envs]
        self._gain_low = np.stack([b.low for b in boxes])
        self._gain_span = np.stack([b.high - b.low for b in boxes])
        # plants whose box maps logarithmically (GainBox.scale "log"): their gains are
        # their box's own map of the clipped action, as in the single env
        self._log_boxes = [(j, b) for j, b in enumerate(boxes) if b.scale == "log"]
        # plants with the privileged observation: its reference preview after the 24
        self._privileged = [j for j, e in enumerate(self.envs) if e.privileged_observation]
        self._task = pack_task(self.envs)
        self._k_t = self._task[:, T_KT].copy()
        self._clip = float(first.obs_scales.clip)
        # the info arrays, views of one buffer (a step's infos: views of one copy of it)
        self._info_buffer = np.zeros(_INFO_FLOATS * n)
        self._failure = np.full(n, "", dtype=object)
        self._info: dict[str, np.ndarray] = self._info_views(self._info_buffer, self._failure)
        b = self._info_buffer
        self._terms, self._t = b[: 4 * n].reshape(4, n), b[4 * n : 5 * n]
        self._signals = b[5 * n : 29 * n].reshape(len(_SIGNALS), n, 6)
        self._kgain = b[29 * n :].reshape(3, n, 6)
        self._gain_rows = np.zeros((n, 18))
        self._out = np.zeros((n, 6), bool)
        self._beyond = np.zeros(n, bool)
        self._none = np.zeros(n, bool)
        self._all = np.ones(n, bool)
        self._built = False
        self._autoreset = np.zeros(n, bool)
        self._ended = np.zeros((n, 2), bool)  # (terminated, truncated) of a finished plant
        self._elapsed = np.zeros(n, np.int64)
        self._obs = np.zeros((n, first.obs_dim), np.float32)

    def _info_views(self, buffer: np.ndarray, failure: np.ndarray) -> dict[str, np.ndarray]:
        """The info keys of :class:`~rl.env.StewartPIDEnv` (same order) as views of
        ``buffer`` (``_INFO_FLOATS · N``: the reward terms, time, signals and gains)."""
        n = self.num_envs
        terms = buffer[: 4 * n].reshape(4, n)
        signals = buffer[5 * n : 29 * n].reshape(len(_SIGNALS), n, 6)
        gains = buffer[29 * n :].reshape(3, n, 6)
        info = {f"reward/{k}": terms[i] for i, k in enumerate(REWARD_TERMS)}
        info["t_s"] = buffer[4 * n : 5 * n]
        info.update({k: signals[i] for i, k in enumerate(_SIGNALS)})
        info.update(kp=gains[0], ki=gains[1], kd=gains[2], failure=failure)
        return info

    # ------------------------------------------------------------------ batch state
    def _build(self) -> None:
        """Batch arrays from the plants' simulators (after every plant's first reset)."""
        sims = [self._simulator(j) for j in range(self.num_envs)]
        c0 = sims[0].config
        for j, s in enumerate(sims):
            c = s.config
            if c.integrator != "rk4" or any(getattr(c, k) != getattr(c0, k) for k in _CLOCKS):
                raise ValueError(
                    f"plant {j}'s SimulatorConfig differs from plant 0's in its clocks or "
                    f"integrator ({c} vs {c0}); a batch shares them (RK4 only)"
                )
        from stewart_pin.batch_kernels import batchable

        s = sims[0]
        if s._mech_every > s._blocks_per_step or s._blocks_per_step % s._mech_every:
            raise ValueError(
                "the vector env needs mechanics_period_s to divide agent_step_s "
                f"({c0.mechanics_period_s} s, {c0.agent_step_s} s)"
            )
        self._cfg = c0
        self._mech_every, self._segments = s._mech_every, s._blocks_per_step // s._mech_every
        self._pid_every, self._substeps, self._block_s = s._pid_every, s._substeps, s._block_s
        n = self.num_envs
        self._pk = np.stack([x._pk for x in sims])
        self._base = np.stack([x._base for x in sims])
        self._plat = np.stack([x._plat for x in sims])
        self._leg0 = np.stack([x._leg0 for x in sims])
        self._pp = np.stack([x._plat_params for x in sims])
        self._lp = np.stack([x._lp for x in sims])
        self._models = [x.model for x in sims]
        # the legs' dynamics refreshed inside the compiled call, or (leg_dynamics =
        # "pinocchio", shared by the batch) by Pinocchio from Python between calls
        self._fused = c0.leg_dynamics == "compiled"
        # the plants' RK4 in lockstep, vectorised across plants (stewart_pin.batch_kernels),
        # where every plant's air is isothermal and (simd=None) the batch is large enough
        # to gain from it; else plant after plant
        wanted = self._simd_wanted
        large = n >= SIMD_MIN_PLANTS
        self._simd = self._fused and batchable(self._pk) and (large if wanted is None else wanted)
        rows = max(len(x._reference) for x in sims)
        self._refs = np.zeros((n, rows, 6))
        self._ref_rows = np.zeros(n, np.int64)
        self._states = np.zeros((n, sims[0].state.size))
        self._pids = np.zeros((n, 7, 6))
        # the controllers' plans (stewart_pin.controllers): mode, reference table, model
        plans = [x._plan for x in sims]
        self._modes = np.array([p.mode for p in plans], np.int64)
        self._ff = np.zeros((n, max(len(p.table) for p in plans), *plans[0].table.shape[1:]))
        self._ck = np.stack([p.packed for p in plans])
        self._diag = np.zeros((n, 4))
        self._m_extra = np.zeros((n, 6, 6))
        self._h_extra = np.zeros((n, 6))
        self._blocks = np.zeros(n, np.int64)
        self._gains = np.zeros((n, 3, 6))
        self._done = np.zeros(n, np.int64)
        self._status = np.zeros(n, np.int64)
        self._dl = np.zeros((n, 6))
        self._built = True

    def _simulator(self, j: int) -> Simulator:
        sim = self.envs[j].simulator
        if sim is None:
            raise RuntimeError(f"plant {j} has no simulator before its first reset()")
        return sim

    def _load_plant(self, j: int) -> None:
        sim = self._simulator(j)
        ref = sim._reference
        self._refs[j, : len(ref)] = ref
        self._ref_rows[j] = len(ref)
        self._states[j] = sim.state
        self._pids[j] = sim._pid
        plan = sim._plan
        self._modes[j] = plan.mode
        self._ff[j] = 0.0
        self._ff[j, : len(plan.table)] = plan.table
        self._ck[j] = plan.packed
        self._diag[j] = sim._diag
        self._m_extra[j] = sim._m_extra
        self._h_extra[j] = sim._h_extra
        self._blocks[j] = sim._block

    def _refresh_mechanics(self, j: int) -> None:
        """The single simulator's Pinocchio ``_refresh_mechanics`` on plant ``j``'s batch state."""
        from stewart_pin import sim_kernels as K

        pose, twist = self._states[j, 0:6].copy(), self._states[j, 6:12].copy()
        m_full, h_full = self._models[j].reduced_dynamics(pose, twist)
        m_p, h_p = K.platform_dynamics(pose, twist, self._pp[j])
        self._m_extra[j] = m_full - m_p
        self._h_extra[j] = h_full - h_p

    # ------------------------------------------------------------------ Gymnasium API
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Reset every plant (or those of ``options["reset_mask"]``); ``seed`` an int
        (plant j gets ``seed + j``) or one seed per plant."""
        n = self.num_envs
        if isinstance(seed, int):
            super().reset(seed=seed)
            seeds: list[int | None] = [seed + j for j in range(n)]
        elif seed is None:
            seeds = [None] * n
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"{len(seeds)} seeds for {n} envs")
        mask = np.ones(n, bool)
        if options and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"], bool)
            if mask.shape != (n,):
                raise ValueError(f"reset_mask must have shape ({n},), got {mask.shape}")
            if not self._built and not mask.all():
                raise ValueError("the first reset must reset every plant")
        infos = []
        for j in np.flatnonzero(mask).tolist():
            obs, info = self.envs[j].reset(seed=seeds[j])
            self._obs[j] = obs
            infos.append((j, info))
        if not self._built:
            self._build()
        for j, info in infos:
            self._load_plant(j)
            self._set_info(j, info)
        self._autoreset[mask] = False
        self._ended[mask] = False
        self._elapsed[mask] = 0
        return self._obs.copy(), self._infos(mask)

    def _set_info(self, j: int, info: dict[str, Any]) -> None:
        for k, v in info.items():
            self._info[k][j] = v
        self._failure[j] = info.get("failure", "")

    def _infos(self, rows: np.ndarray) -> dict[str, np.ndarray]:
        """Gymnasium's infos: a copy of every array and its ``_key`` mask (``rows``)."""
        info = self._info_views(self._info_buffer.copy(), self._failure.copy())
        masks = np.empty((len(info), self.num_envs), bool)
        masks[:] = rows
        masks[-1] &= self._failure != ""
        out: dict[str, np.ndarray] = {}
        for i, (k, v) in enumerate(info.items()):
            out[k] = v
            out[f"_{k}"] = masks[i]
        return out

    def step(
        self, actions: ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        if not self._built:
            raise RuntimeError("call reset() before step()")
        from rl.vector_kernels import gains_from_actions
        from stewart_pin import sim_kernels as K
        from stewart_pin.simulator import END_STOP_FAILURE_M

        n = self.num_envs
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (n, 18):
            raise ValueError(f"actions must have shape ({n}, 18), got {a.shape}")
        gains = self._gain_rows
        worst = gains_from_actions(a, self._gain_low, self._gain_span, gains)
        if worst == np.inf:
            raise ValueError("actions must be finite")
        if worst > 1.0 + 1e-6:
            raise ValueError(f"action components must lie in [-1, 1]; max |a| = {worst:.6g}")
        for j, box in self._log_boxes:
            gains[j] = box.to_gains(np.clip(a[j], -1.0, 1.0))

        rewards = np.zeros(n)
        if not (self._autoreset.any() or self._ended.any()):  # every plant steps
            terminated, truncated = np.zeros(n, bool), np.zeros(n, bool)
            stepping = self._all
        else:
            terminated, truncated = self._ended[:, 0].copy(), self._ended[:, 1].copy()
            resetting = self._autoreset.copy()
            finished = self._ended.any(axis=1) & ~resetting  # DISABLED mode: stays finished
            stepping = ~(resetting | finished)
            if resetting.any():
                for j in np.flatnonzero(resetting).tolist():
                    obs, info = self.envs[j].reset()
                    self._obs[j] = obs
                    self._load_plant(j)
                    self._set_info(j, info)
                terminated[resetting] = truncated[resetting] = False
                self._ended[resetting] = False
                self._elapsed[resetting] = 0
            if finished.any():
                self._terms[:, finished] = 0.0
        failure: dict[int, str] = {}
        if stepping.any():
            self._gains[stepping] = gains[stepping].reshape(-1, 3, 6)
            active = stepping.copy()
            cfg = self._cfg
            if self._fused:
                self._fused_step(active, failure)
            for _ in range(0 if self._fused else self._segments):
                due = active & (self._blocks % self._mech_every == 0) & (self._blocks > 0)
                for j in np.flatnonzero(due).tolist():
                    self._refresh_mechanics(j)
                K.advance_many(
                    self._states,
                    self._pids,
                    self._gains,
                    self._refs,
                    self._blocks,
                    active,
                    self._mech_every,
                    self._pid_every,
                    self._substeps,
                    cfg.substep_s,
                    cfg.pid_period_s,
                    cfg.derivative_filter_s,
                    cfg.current_limit_ma,
                    self._modes,
                    self._ff,
                    self._ck,
                    self._m_extra,
                    self._h_extra,
                    self._pk,
                    self._base,
                    self._plat,
                    self._leg0,
                    self._pp,
                    self._diag,
                    self._done,
                    self._dl,
                    cfg.end_stop_refine,
                    cfg.end_stop_margin_m,
                )
                expected = self._mech_every * self._substeps
                for j in np.flatnonzero(active & (self._done < expected)).tolist():
                    failure[j] = self._non_finite_message(j)
                    active[j] = False
                self._blocks[active] += self._mech_every
                for j in np.flatnonzero(active & (self._diag[:, 0] > END_STOP_FAILURE_M)).tolist():
                    failure[j] = self._end_stop_message(j)
                    active[j] = False
            self._finish_step(stepping, active, failure, gains, rewards, terminated, truncated)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._autoreset = terminated | truncated  # (self._ended stays all False)
        else:
            self._ended = np.stack([terminated, truncated], axis=1)
        return self._obs.copy(), rewards, terminated, truncated, self._infos(self._all)

    def _non_finite_message(self, j: int) -> str:
        """Plant j's failure: a non-finite state in the substep after its ``_done[j]``."""
        t = (self._blocks[j] * self._substeps + self._done[j]) * self._cfg.substep_s
        return (
            f"simulation failed at t = {t:.6f} s: non-finite state (or singular "
            "mass matrix) in an RK4 step"
        )

    def _end_stop_message(self, j: int) -> str:
        """Plant j's failure: a piston through its end stop (``_diag[j]``: depth, cylinder)."""
        return (
            f"simulation failed at t = {self._blocks[j] * self._block_s:.6f} s: "
            f"cylinder {int(self._diag[j, 1]) + 1} went "
            f"{self._diag[j, 0] * 1e3:.1f} mm through its end stop"
        )

    def _fused_step(self, active: np.ndarray, failure: dict[int, str]) -> None:
        """Every active plant through one agent step in one compiled call
        (:func:`stewart_pin.step_kernels.advance_many_refreshed`, the legs' dynamics
        refreshed inside as the single simulator's compiled step does); failed plants are
        recorded in ``failure`` and dropped from ``active``."""
        from stewart_pin import step_kernels as SK
        from stewart_pin.batch_kernels import advance_many_batched
        from stewart_pin.simulator import END_STOP_FAILURE_M

        cfg = self._cfg
        blocks = self._mech_every * self._segments
        advance = advance_many_batched if self._simd else SK.advance_many_refreshed
        advance(
            self._states,
            self._pids,
            self._gains,
            self._refs,
            self._blocks,
            active,
            blocks,
            self._pid_every,
            self._mech_every,
            self._substeps,
            cfg.substep_s,
            cfg.pid_period_s,
            cfg.derivative_filter_s,
            cfg.current_limit_ma,
            self._modes,
            self._ff,
            self._ck,
            self._m_extra,
            self._h_extra,
            self._lp,
            self._pk,
            self._base,
            self._plat,
            self._leg0,
            self._pp,
            self._diag,
            cfg.end_stop_refine,
            cfg.end_stop_margin_m,
            END_STOP_FAILURE_M,
            self._status,
            self._done,
            self._dl,
        )
        # as the single simulator: a plant whose state went non-finite stays at the step's
        # start (its last finite observation), the others at the blocks they completed
        bad = active & (self._status != SK.STATUS_OK)
        if not bad.any():
            self._blocks[active] += self._done[active] // self._substeps
            return
        moved = active & (self._status != SK.STATUS_NON_FINITE)
        self._blocks[moved] += self._done[moved] // self._substeps
        for j in np.flatnonzero(bad).tolist():
            code = int(self._status[j])
            if code == SK.STATUS_NON_FINITE:
                failure[j] = self._non_finite_message(j)
            elif code == SK.STATUS_END_STOP:
                failure[j] = self._end_stop_message(j)
            else:
                failure[j] = (
                    f"simulation failed at t = {self._blocks[j] * self._block_s:.6f} s: a leg "
                    "at zero length or at its universal joint's singularity"
                )
        active &= ~bad

    def _finish_step(
        self,
        stepping: np.ndarray,
        ok: np.ndarray,
        failure: dict[int, str],
        gains: np.ndarray,
        rewards: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
    ) -> None:
        """Outputs, observations, rewards and flags of the plants that stepped
        (:func:`rl.vector_kernels.finish_rows` for those that did not fail)."""
        from rl.vector_kernels import finish_rows

        t = self._blocks * self._block_s
        args = (
            self._blocks,
            self._block_s,
            self._cfg.pid_period_s,
            self._refs,
            self._ref_rows,
            self._dl,
            self._pids,
            self._task,
            self._clip,
            self._obs,
            rewards,
            terminated,
            truncated,
            self._out,
            self._beyond,
            self._t,
            self._signals,
            self._terms,
        )
        beyond, n_done = finish_rows(ok, self._none, *args)
        if beyond:  # past the tabulated reference: evaluate the trajectory there
            given = self._beyond.copy()
            for j in np.flatnonzero(given).tolist():
                self._signals[1, j] = self.envs[j].trajectory.delta_l(t[j])
            _, more = finish_rows(given, given, *args)
            n_done += more
        self._failure[stepping] = ""
        if n_done:
            for j in np.flatnonzero(ok & terminated).tolist():
                lo, hi = self.envs[j].stroke_limits_m
                self._failure[j] = (
                    f"stroke limit [{lo}, {hi}] m left at t = {t[j]:.2f} s: "
                    + ", ".join(
                        f"cylinder {c + 1} at {d * 1e3:.3f} mm"
                        for c, d in enumerate(self._dl[j])
                        if self._out[j, c]
                    )
                )
        clip = self._clip
        for j in self._privileged:  # the preview of the plants that stepped without failing
            if ok[j]:
                tail = self.envs[j].reference_preview(t[j], self._cfg.agent_step_s)
                self._obs[j, 24:] = np.clip(tail, -clip, clip)
        for j, why in failure.items():  # the last valid observation, the failure penalty
            self._terms[:, j] = 0.0
            self._terms[REWARD_TERMS.index("over_travel"), j] = -self._k_t[j]
            self._t[j] = t[j]
            self._failure[j] = why
            rewards[j] = -self._k_t[j]
            terminated[j], truncated[j] = True, False
        if stepping.all():
            self._kgain[:] = gains.reshape(-1, 3, 6).transpose(1, 0, 2)
        else:
            self._kgain[:, stepping] = gains[stepping].reshape(-1, 3, 6).transpose(1, 0, 2)
        self._elapsed[stepping] += 1  # (a failed plant, too)
        if self.max_episode_steps is not None:
            truncated |= stepping & (self._elapsed >= self.max_episode_steps)
