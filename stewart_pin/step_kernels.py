"""One compiled call per agent step: RK4 blocks with the legs' dynamics refreshed inside.

:func:`stewart_pin.sim_kernels.advance` integrates blocks with the legs' share of the
closed-chain dynamics (``ΔM, Δh``) held; the caller refreshed it between calls.  Here the
refresh is compiled too (:func:`stewart_pin.leg_kernels.leg_dynamics_into`, held against
Pinocchio in ``tests/test_leg_kernels.py``), so a whole agent step — every mechanics
refresh, every PID sample and RK4 substep, the piston displacements after it — is one call
from Python: :func:`advance_refreshed` for one plant, :func:`advance_many_refreshed` for a
batch.  The refresh happens at the start of every block whose number is a multiple of
``mech_every`` (the same instants, from the same states, as the simulator's Python
refresh), so the two paths differ only by the round-off between the two computations of
``ΔM, Δh``.  Both are entry points of the one stepping kernel,
:func:`stewart_pin.sim_kernels.advance_plants`.

Statuses returned (``STATUS_*``): the step completed; a state became non-finite (or the
mass matrix singular) in an RK4 step; a piston went deeper than ``fail_m`` into an end
stop (checked after every mechanics period, as the simulator does); a leg reached zero
length or its universal joint's singularity at a refresh.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from stewart_pin.sim_kernels import (
    STATUS_END_STOP,
    STATUS_NON_FINITE,
    STATUS_OK,
    STATUS_SINGULAR_LEG,
    advance_plants,
)

__all__ = [
    "STATUS_OK",
    "STATUS_NON_FINITE",
    "STATUS_END_STOP",
    "STATUS_SINGULAR_LEG",
    "advance_refreshed",
    "advance_many_refreshed",
]


@njit(cache=True)
def advance_refreshed(
    state, pid, gains, ref, block0, n_blocks, pid_every, mech_every, n_sub, dt, period, tau,
    limit, mode, ff_table, ck, m_extra, h_extra, lp, pk, base, plat, leg0, pp, rec_every,
    out_states, out_currents, diag, refine, near_m, fail_m, dl,
):  # fmt: skip
    """:func:`~stewart_pin.sim_kernels.advance` over ``n_blocks`` blocks from ``block0``,
    refreshing ``m_extra`` (6, 6) and ``h_extra`` (6,) in place from the legs' parameters
    ``lp`` (:func:`stewart_pin.leg_kernels.packed_legs`) at every block that is a multiple
    of ``mech_every``; ``dl`` (6,) receives ΔL (m) after the call.

    The other arguments are :func:`~stewart_pin.sim_kernels.advance`'s.  Stops after the
    mechanics period in which ``diag[0]`` (the deepest end-stop penetration) exceeded
    ``fail_m``.  Returns (status, completed substeps, recorded rows).
    """
    status = np.zeros(1, np.int64)
    done = np.zeros(1, np.int64)
    clock = (n_blocks, pid_every, mech_every, n_sub, dt, period, tau, limit, refine, near_m, fail_m)
    rows = advance_plants(
        state[None, :], pid[None, :, :], gains[None, :, :], ref[None, :, :],
        np.array([block0]), np.ones(1, np.bool_), clock,
        (np.array([mode]), ff_table[None, :, :, :], ck[None, :]),
        (m_extra[None, :, :], h_extra[None, :], lp[None, :]),
        (pk[None, :], base[None, :, :], plat[None, :, :], leg0[None, :], pp[None, :]),
        diag[None, :], status, done, dl[None, :], (rec_every, out_states, out_currents), False,
    )  # fmt: skip
    return status[0], done[0], rows


@njit(cache=True)
def advance_many_refreshed(
    states, pids, gains, refs, block0s, active, n_blocks, pid_every, mech_every, n_sub, dt,
    period, tau, limit, modes, ff_tables, cks, m_extra, h_extra, lps, pk, base, plat, leg0,
    pp, diag, refine, near_m, fail_m, status, done, dl, simd=False,
):  # fmt: skip
    """:func:`advance_refreshed` for a batch of plants in one compiled call (nothing recorded).

    Every per-plant argument gets a leading batch axis (``lps`` (N, P) the legs'
    parameters; the others as in :func:`stewart_pin.sim_kernels.advance_many`); the clocks
    are shared.  Plants with ``active[j]`` false are skipped.  Writes each plant's status
    into ``status[j]``, its completed substeps into ``done[j]`` and its ΔL after the call
    into ``dl[j]`` (m).  ``simd`` steps the plants sixteen at a time, vectorised
    (:func:`stewart_pin.batch_kernels.advance_many_batched`; isothermal air only), else
    one at a time.
    """
    clock = (n_blocks, pid_every, mech_every, n_sub, dt, period, tau, limit, refine, near_m, fail_m)
    advance_plants(
        states, pids, gains, refs, block0s, active, clock, (modes, ff_tables, cks),
        (m_extra, h_extra, lps), (pk, base, plat, leg0, pp), diag, status, done, dl,
        (1, np.empty((0, states.shape[1])), np.empty((0, 6))), simd,
    )  # fmt: skip
