"""Many plants in lockstep: the right-hand side and RK4 vectorised across plants (SIMD).

:func:`stewart_pin.step_kernels.advance_many_refreshed` steps a batch plant after plant.
Here the batch's states are held plant-minor (``(43, N)``: state slot, then plant) and
every right-hand-side evaluation runs over ``NL`` = 16 plants at once in loops the
compiler vectorises (AVX2 here: 4 plants per instruction).  Nothing here is a second
copy of the physics: :func:`rhs_batch` is the single plant's right-hand side
(``stewart_pin.sim_kernels._rhs_lanes``, built from the laws of
:mod:`stewart_pin.hydraulics` and :mod:`stewart_pin.leg_kernels`) compiled for ``NL``
plants, with the exponential as :func:`vexp` (a polynomial with exact range reduction,
no call) and isothermal air; :func:`advance_many_batched` is the one stepping kernel
(:func:`stewart_pin.sim_kernels.advance_plants`) run ``NL`` plants at a time.

Measured (``tests/test_batch_kernels.py`` for the equality; ``benchmarks/bench_rl.py``
and ``benchmarks/bench_vector_step.py`` for the speed, per plant and right-hand side
against the single plant's, in the same process).

The results equal the single plants' to round-off (``vexp`` differs from libm's ``exp``
by an ulp or two): ``tests/test_batch_kernels.py`` holds the right-hand side to the
single plant's at general states, and the vector env to N single envs (1e-12,
``tests/test_rl_vector_env.py``).  Restriction: isothermal air (``air_polytropic_index``
= 1 on every plant; otherwise the caller uses the one-at-a-time batch).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from stewart_pin import hydraulics as H
from stewart_pin.hydraulics import vexp
from stewart_pin.sim_kernels import (
    G0,
    G_ROWS,
    GB,
    GC,
    GHE,
    GL,
    GME,
    GP,
    GPP,
    GR,
    GX,
    NL,
    O_ROWS,
    OD,
    ODR,
    OK,
    OM,
    OW,
    rhs_batch,
)
from stewart_pin.step_kernels import advance_many_refreshed

__all__ = ["vexp", "rhs_batch", "advance_many_batched", "batchable", "NL"]
__all__ += ["G0", "GB", "GC", "GHE", "GL", "GME", "GP", "GPP", "GR", "GX", "G_ROWS"]
__all__ += ["OD", "OK", "OM", "OW", "ODR", "O_ROWS"]


def batchable(pk: np.ndarray) -> bool:
    """Whether a batch of packed actuator parameters (N, P) can take the SIMD path."""
    return bool(np.all(pk[:, H.P_NPOLY] == 1.0))


def advance_many_batched(*args: Any) -> None:
    """:func:`stewart_pin.step_kernels.advance_many_refreshed` (same arguments and outputs)
    with the RK4 substeps of all plants in lockstep, ``NL`` at a time, vectorised across
    plants."""
    kernel: Any = advance_many_refreshed  # a numba dispatcher: its signature is the function's
    kernel(*args, True)
