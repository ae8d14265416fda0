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
``ΔM, Δh``.

Statuses returned (``STATUS_*``): the step completed; a state became non-finite (or the
mass matrix singular) in an RK4 step; a piston went deeper than ``fail_m`` into an end
stop (checked after every mechanics period, as the simulator does); a leg reached zero
length or its universal joint's singularity at a refresh.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from stewart_pin.leg_kernels import leg_dynamics_into
from stewart_pin.sim_kernels import N_STATE, advance, legs_into

__all__ = [
    "STATUS_OK",
    "STATUS_NON_FINITE",
    "STATUS_END_STOP",
    "STATUS_SINGULAR_LEG",
    "advance_refreshed",
    "advance_many_refreshed",
]

STATUS_OK = 0
STATUS_NON_FINITE = 1
STATUS_END_STOP = 2
STATUS_SINGULAR_LEG = 3


@njit(cache=True)
def advance_refreshed(
    state,
    pid,
    gains,
    ref,
    block0,
    n_blocks,
    pid_every,
    mech_every,
    n_sub,
    dt,
    period,
    tau,
    limit,
    mode,
    ff_table,
    ck,
    m_extra,
    h_extra,
    lp,
    pk,
    base,
    plat,
    leg0,
    pp,
    rec_every,
    out_states,
    out_currents,
    diag,
    refine,
    near_m,
    fail_m,
    dl,
):
    """:func:`~stewart_pin.sim_kernels.advance` over ``n_blocks`` blocks from ``block0``,
    refreshing ``m_extra`` (6, 6) and ``h_extra`` (6,) in place from the legs' parameters
    ``lp`` (:func:`stewart_pin.leg_kernels.packed_legs`) at every block that is a multiple
    of ``mech_every``; ``dl`` (6,) receives ΔL (m) after the call.

    The other arguments are :func:`~stewart_pin.sim_kernels.advance`'s.  Stops after the
    mechanics period in which ``diag[0]`` (the deepest end-stop penetration) exceeded
    ``fail_m``.  Returns (status, completed substeps, recorded rows).
    """
    done = 0
    row = 0
    b = 0
    status = STATUS_OK
    while b < n_blocks:
        block = block0 + b
        if block % mech_every == 0:
            if not leg_dynamics_into(state[0:6], state[6:12], base, plat, lp, m_extra, h_extra):
                status = STATUS_SINGULAR_LEG
                break
        n = min(n_blocks - b, mech_every - block % mech_every)
        d, r = advance(
            state,
            pid,
            gains,
            ref,
            block,
            n,
            pid_every,
            n_sub,
            dt,
            period,
            tau,
            limit,
            mode,
            ff_table,
            ck,
            m_extra,
            h_extra,
            pk,
            base,
            plat,
            leg0,
            pp,
            rec_every,
            out_states[row:],
            out_currents[row:],
            diag,
            refine,
            near_m,
        )
        done += d
        row += r
        if d < n * n_sub:
            status = STATUS_NON_FINITE
            break
        b += n
        if diag[0] > fail_m:
            status = STATUS_END_STOP
            break
    legs_into(state, base, plat, leg0, dl)
    return status, done, row


@njit(cache=True)
def advance_many_refreshed(
    states,
    pids,
    gains,
    refs,
    block0s,
    active,
    n_blocks,
    pid_every,
    mech_every,
    n_sub,
    dt,
    period,
    tau,
    limit,
    modes,
    ff_tables,
    cks,
    m_extra,
    h_extra,
    lps,
    pk,
    base,
    plat,
    leg0,
    pp,
    diag,
    refine,
    near_m,
    fail_m,
    status,
    done,
    dl,
):
    """:func:`advance_refreshed` for a batch of plants in one compiled call (nothing recorded).

    Every per-plant argument gets a leading batch axis (``lps`` (N, P) the legs'
    parameters; the others as in :func:`stewart_pin.sim_kernels.advance_many`); the clocks
    are shared.  Plants with ``active[j]`` false are skipped.  Writes each plant's status
    into ``status[j]``, its completed substeps into ``done[j]`` and its ΔL after the call
    into ``dl[j]`` (m).
    """
    no_states = np.empty((0, N_STATE))
    no_currents = np.empty((0, 6))
    for j in range(states.shape[0]):
        if not active[j]:
            continue
        status[j], done[j], _ = advance_refreshed(
            states[j],
            pids[j],
            gains[j],
            refs[j],
            block0s[j],
            n_blocks,
            pid_every,
            mech_every,
            n_sub,
            dt,
            period,
            tau,
            limit,
            modes[j],
            ff_tables[j],
            cks[j],
            m_extra[j],
            h_extra[j],
            lps[j],
            pk[j],
            base[j],
            plat[j],
            leg0[j],
            pp[j],
            1,
            no_states,
            no_currents,
            diag[j],
            refine,
            near_m,
            fail_m,
            dl[j],
        )
