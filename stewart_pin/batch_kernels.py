"""Many plants in lockstep: the right-hand side and RK4 vectorised across plants (SIMD).

:func:`stewart_pin.step_kernels.advance_many_refreshed` steps a batch plant after plant
through the scalar kernel.  Here the batch's states are held plant-minor (``(43, N)``:
state slot, then plant) and every right-hand-side evaluation runs over ``NL`` = 16 plants
at once in loops the compiler vectorises (AVX2 here: 4 plants per instruction): the same
arithmetic as :func:`stewart_pin.sim_kernels.rhs_into`, written without calls (the
exponential as :func:`vexp`, a polynomial with exact range reduction; numba's
``error_model="numpy"``, so that a division carries no zero check) and with selects in
place of branches.  The controllers are sampled plant by plant, with nothing allocated,
by :func:`stewart_pin.sim_kernels.sample_controller` (the code
:func:`stewart_pin.sim_kernels.advance` inlines) from the legs' lengths computed once per
substep for the end-stop bookkeeping (the pose does not change between a substep's end
and the next block's start, so those lengths are also the next block's, for its
controller and its end-stop refinement); the legs' dynamics are refreshed by
:func:`stewart_pin.leg_kernels.leg_dynamics_into`, as in the scalar path.

Measured (``tests/test_batch_kernels.py`` for the equality; ``benchmarks/bench_rl.py``
for the speed): 2.2–2.4× less CPU time per plant and right-hand side than the scalar
kernel with 16 plants; a whole agent step 125–131 µs per plant against 171–172 µs with
the controller sampled through ``advance`` (the previous version, same process,
interleaved: ``benchmarks/bench_vector_step.py``), of which the 80 right-hand-side
evaluations are 90–108 µs; the vector env ×3.0–4.1 per core
over the single env (median ×3.8, six runs on a loaded machine).

The results equal the scalar path's to round-off (``vexp`` differs from libm's ``exp``
by an ulp or two): ``tests/test_batch_kernels.py`` holds the right-hand side to the
scalar one at general states, and the vector env to N single envs (1e-12,
``tests/test_rl_vector_env.py``).  Restriction: isothermal air (``air_polytropic_index``
= 1 on every plant; otherwise the caller uses the scalar batch).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from stewart_pin import hydraulics as H
from stewart_pin.leg_kernels import leg_dynamics_into
from stewart_pin.sim_kernels import GRAVITY, N_STATE, legs_into, sample_controller
from stewart_pin.step_kernels import (  # the statuses of advance_many_refreshed
    STATUS_END_STOP,
    STATUS_NON_FINITE,
    STATUS_OK,
    STATUS_SINGULAR_LEG,
)

__all__ = ["vexp", "rhs_batch", "advance_many_batched", "batchable"]

_ATM = H.ATMOSPHERE_PA
_INV_ATM = 1.0 / H.ATMOSPHERE_PA

NL = 16
"""Plants per call of :func:`rhs_batch` (the lanes of the vectorised loops; a batch is
processed in chunks of NL, the last padded with copies of plant 0, computed and never
committed).  A compile-time constant so that the compiler knows the rows' stride; 16 and
not 8, which it unrolls completely instead of vectorising."""
# rows of the plant-minor input array of rhs_batch
GX = 0
GC = GX + N_STATE
GP = GC + 6
GB = GP + H._N_PACKED
GL = GB + 18
G0 = GL + 18
GPP = G0 + 6
GME = GPP + 7
GHE = GME + 36
GR = GHE + 6
G_ROWS = GR + 13
# rows of its output array
OD = 0
OW = OD + N_STATE
ODR = OW + 6
OM = ODR + 1
OK = OM + 36
O_ROWS = OK + 1


def batchable(pk: np.ndarray) -> bool:
    """Whether a batch of packed actuator parameters (N, P) can take the SIMD path."""
    return bool(np.all(pk[:, H.P_NPOLY] == 1.0))


@njit(cache=True, inline="always", error_model="numpy")
def vexp(x):
    """exp(x) without a call (so that a loop over plants vectorises): ``x = k ln 2 + r``
    (Cody–Waite, |r| ≤ ln 2 / 2), a degree-13 Taylor polynomial for exp(r) (truncation
    < 1e-17 relative) and 2^k by the binary digits of k (exact).  Within 2 ulp of libm's
    exp for x in [−708, 709], clamped outside."""
    x = min(max(x, -708.0), 709.0)
    k = math.floor(x * 1.4426950408889634 + 0.5)
    r = (x - k * 0.6931471803691238) - k * 1.9082149292705877e-10
    p = 1.6059043836821613e-10
    p = p * r + 2.08767569878681e-09
    p = p * r + 2.505210838544172e-08
    p = p * r + 2.755731922398589e-07
    p = p * r + 2.7557319223985893e-06
    p = p * r + 2.48015873015873e-05
    p = p * r + 0.0001984126984126984
    p = p * r + 0.001388888888888889
    p = p * r + 0.008333333333333333
    p = p * r + 0.041666666666666664
    p = p * r + 0.16666666666666666
    p = p * r + 0.5
    p = p * r + 1.0
    p = p * r + 1.0
    a = abs(k)
    two = 2.0 if k >= 0.0 else 0.5
    s = 1.0
    # ten binary digits of |k| <= 1023, unrolled (a loop here would stop the vectoriser)
    half = math.floor(a * 0.5)
    s = s * two if a - 2.0 * half > 0.5 else s
    two *= two
    a = half
    half = math.floor(a * 0.5)
    s = s * two if a - 2.0 * half > 0.5 else s
    two *= two
    a = half
    half = math.floor(a * 0.5)
    s = s * two if a - 2.0 * half > 0.5 else s
    two *= two
    a = half
    half = math.floor(a * 0.5)
    s = s * two if a - 2.0 * half > 0.5 else s
    two *= two
    a = half
    half = math.floor(a * 0.5)
    s = s * two if a - 2.0 * half > 0.5 else s
    two *= two
    a = half
    half = math.floor(a * 0.5)
    s = s * two if a - 2.0 * half > 0.5 else s
    two *= two
    a = half
    half = math.floor(a * 0.5)
    s = s * two if a - 2.0 * half > 0.5 else s
    two *= two
    a = half
    half = math.floor(a * 0.5)
    s = s * two if a - 2.0 * half > 0.5 else s
    two *= two
    a = half
    half = math.floor(a * 0.5)
    s = s * two if a - 2.0 * half > 0.5 else s
    two *= two
    a = half
    s = s * two if a > 0.5 else s
    return p * s


@njit(cache=True, inline="always", error_model="numpy")
def _vtanh(x):
    """:func:`stewart_pin.hydraulics.fast_tanh` with :func:`vexp` and selects."""
    a = abs(x)
    a2 = a * a
    taylor = a * (1.0 + a2 * (-1.0 / 3.0 + a2 * (2.0 / 15.0 + a2 * (-17.0 / 315.0))))
    e = vexp(-2.0 * a)
    t = taylor if a < 0.015625 else (1.0 - e) / (1.0 + e)
    return t if x >= 0.0 else -t


@njit(cache=True, inline="always", error_model="numpy")
def _ssqrt(dp, lam):
    return dp / math.sqrt(math.sqrt(dp * dp + lam * lam))


@njit(cache=True, inline="always", error_model="numpy")
def _relief(p, setting, gain):
    over = p - setting
    return gain * over if over > 0.0 else 0.0


@njit(cache=True, inline="always", error_model="numpy")
def _chamber_rate(p, volume, net, beta, air_e, air_r):
    """:func:`stewart_pin.hydraulics.chamber_pressure_rate`, isothermal, with :func:`vexp`."""
    pa = max(p + _ATM, 1.0)
    inv_pa = 1.0 / pa
    inv_beta = 1.0 / beta
    ratio = _ATM * inv_pa
    liquid = vexp(-(pa - _ATM) * inv_beta)
    low = pa < _ATM
    free = air_e + (air_r * (1.0 - pa * _INV_ATM) if low else 0.0)
    release = air_r * _INV_ATM * ratio if low else 0.0
    gas = free * ratio
    compliance = liquid * inv_beta + gas * inv_pa + release  # (the scalar law's / n, n = 1)
    return (liquid + gas) * net / (compliance * volume)


@njit(cache=True, error_model="numpy")
def rhs_batch(g, o):
    """The right-hand side of :func:`stewart_pin.sim_kernels.rhs_into` for ``NL`` plants at once.

    ``g`` (G_ROWS · NL,), plant-minor (row r of plant j at ``r · NL + j``), holds every input (rows from ``GX``: the states
    (43); ``GC`` the valve currents, mA (6); ``GP`` the packed actuator parameters; ``GB``,
    ``GL`` the base and platform hinges (18, row-major (6, 3)); ``G0`` ‖L0‖ (6); ``GPP``
    the platform parameters (7); ``GME``, ``GHE`` the legs' share ΔM (36, row-major) and
    Δh (6); ``GR`` scratch for the rotation (13)); ``o`` (O_ROWS · NL,) receives the rates
    (rows from ``OD``, 43) and, from ``OK``, 1.0 where the mass matrix was positive
    definite, else 0.0 (``OW``, ``ODR``, ``OM``: scratch).  One input and one output
    array, with the row stride ``NL`` a compile-time constant: with more arrays, or a
    stride known only at run time, the compiler's run-time aliasing checks exceed its
    budget and the loops over plants stay scalar.
    """
    n = NL
    for j in range(n):  # the trigonometric values (calls: not vectorised)
        cf, sf = math.cos(g[(GX + 3) * NL + j]), math.sin(g[(GX + 3) * NL + j])
        cg, sg = math.cos(g[(GX + 4) * NL + j]), math.sin(g[(GX + 4) * NL + j])
        ct, st = math.cos(g[(GX + 5) * NL + j]), math.sin(g[(GX + 5) * NL + j])
        g[(GR + 0) * NL + j] = ct * cg
        g[(GR + 1) * NL + j] = ct * sg * sf - st * cf
        g[(GR + 2) * NL + j] = ct * sg * cf + st * sf
        g[(GR + 3) * NL + j] = st * cg
        g[(GR + 4) * NL + j] = st * sg * sf + ct * cf
        g[(GR + 5) * NL + j] = st * sg * cf - ct * sf
        g[(GR + 6) * NL + j] = -sg
        g[(GR + 7) * NL + j] = cg * sf
        g[(GR + 8) * NL + j] = cg * cf
        (
            g[(GR + 9) * NL + j],
            g[(GR + 10) * NL + j],
            g[(GR + 11) * NL + j],
            g[(GR + 12) * NL + j],
        ) = ct, st, cg, sg
    for j in range(n):
        o[(ODR) * NL + j] = 0.0
    for k in range(6):
        for j in range(n):
            o[(OW + k) * NL + j] = 0.0
    for i in range(6):
        for j in range(n):
            r00, r01, r02 = g[(GR + 0) * NL + j], g[(GR + 1) * NL + j], g[(GR + 2) * NL + j]
            r10, r11, r12 = g[(GR + 3) * NL + j], g[(GR + 4) * NL + j], g[(GR + 5) * NL + j]
            r20, r21, r22 = g[(GR + 6) * NL + j], g[(GR + 7) * NL + j], g[(GR + 8) * NL + j]
            bx, by, bz = (
                g[(GL + 3 * i) * NL + j],
                g[(GL + 3 * i + 1) * NL + j],
                g[(GL + 3 * i + 2) * NL + j],
            )
            ax = r00 * bx + r01 * by + r02 * bz
            ay = r10 * bx + r11 * by + r12 * bz
            az = r20 * bx + r21 * by + r22 * bz
            lx = g[(GX + 0) * NL + j] + ax - g[(GB + 3 * i) * NL + j]
            ly = g[(GX + 1) * NL + j] + ay - g[(GB + 3 * i + 1) * NL + j]
            lz = g[(GX + 2) * NL + j] + az - g[(GB + 3 * i + 2) * NL + j]
            length = math.sqrt(lx * lx + ly * ly + lz * lz)
            ux, uy, uz = lx / length, ly / length, lz / length
            j3 = ay * uz - az * uy
            j4 = az * ux - ax * uz
            j5 = ax * uy - ay * ux
            dl = length - g[(G0 + i) * NL + j]
            v = (
                ux * g[(GX + 6) * NL + j]
                + uy * g[(GX + 7) * NL + j]
                + uz * g[(GX + 8) * NL + j]
                + j3 * g[(GX + 9) * NL + j]
                + j4 * g[(GX + 10) * NL + j]
                + j5 * g[(GX + 11) * NL + j]
            )
            pa, pb, pd = (
                g[(GX + 24 + i) * NL + j],
                g[(GX + 30 + i) * NL + j],
                g[(GX + 36 + i) * NL + j],
            )
            stroke = g[(GP + H.P_STROKE) * NL + j]
            # actuator_force_1: pressures, seal friction, end stops
            friction = g[(GP + H.P_CV) * NL + j] * v + g[(GP + H.P_FC) * NL + j] * _vtanh(
                v / g[(GP + H.P_VC) * NL + j]
            )
            kstop, cstop = g[(GP + H.P_KSTOP) * NL + j], g[(GP + H.P_CSTOP) * NL + j]
            stop_force = (
                -kstop * dl - cstop * min(v, 0.0)
                if dl < 0.0
                else (-kstop * (dl - stroke) - cstop * max(v, 0.0) if dl > stroke else 0.0)
            )
            force = (
                pa * g[(GP + H.P_AREA_A) * NL + j]
                - pb * g[(GP + H.P_AREA_B) * NL + j]
                - friction
                + stop_force
            )
            o[(OW + 0) * NL + j] += ux * force
            o[(OW + 1) * NL + j] += uy * force
            o[(OW + 2) * NL + j] += uz * force
            o[(OW + 3) * NL + j] += j3 * force
            o[(OW + 4) * NL + j] += j4 * force
            o[(OW + 5) * NL + j] += j5 * force
            # valve_flow_1
            spool, spool_rate = g[(GX + 12 + i) * NL + j], g[(GX + 18 + i) * NL + j]
            p_s = g[(GX + 42) * NL + j]
            kv, lam, gl, pt = (
                g[(GP + H.P_KV) * NL + j],
                g[(GP + H.P_PLAM) * NL + j],
                g[(GP + H.P_GLEAK) * NL + j],
                g[(GP + H.P_TANK) * NL + j],
            )
            xstop = g[(GP + H.P_XSTOP) * NL + j]
            xs = min(max(spool, -xstop), xstop)
            open_a = xs >= 0.0
            s1 = kv * xs * _ssqrt(p_s - pa if open_a else pa - pt, lam)
            s2 = kv * xs * _ssqrt(pb - pt if open_a else p_s - pb, lam)
            q_pa = gl * (p_s - pa)
            q_at = gl * (pa - pt)
            q_pb = gl * (p_s - pb)
            q_bt = gl * (pb - pt)
            q_pa = q_pa + s1 if open_a else q_pa
            q_bt = q_bt + s2 if open_a else q_bt
            q_at = q_at if open_a else q_at - s1
            q_pb = q_pb if open_a else q_pb - s2
            qa, qb = q_pa - q_at, q_pb - q_bt
            o[(ODR) * NL + j] += q_pa + q_pb
            # damping_flow_1, port_flows_1, pressure_rates_1
            diff = pa - pb - pd
            qd = g[(GP + H.P_CD) * NL + j] * diff
            leak = g[(GP + H.P_CI) * NL + j] * (pa - pb) + qd
            setting, gain = g[(GP + H.P_PRELIEF) * NL + j], g[(GP + H.P_KRELIEF) * NL + j]
            net_a = qa - leak - g[(GP + H.P_CE) * NL + j] * pa - _relief(pa, setting, gain)
            net_b = qb + leak - g[(GP + H.P_CE) * NL + j] * pb - _relief(pb, setting, gain)
            inside = 0.0 <= dl <= stroke
            net_a = net_a - g[(GP + H.P_AREA_A) * NL + j] * v if inside else net_a
            net_b = net_b + g[(GP + H.P_AREA_B) * NL + j] * v if inside else net_b
            y_in = min(max(dl, 0.0), stroke)
            va = g[(GP + H.P_V0A) * NL + j] + g[(GP + H.P_AREA_A) * NL + j] * y_in
            vb = g[(GP + H.P_V0B) * NL + j] + g[(GP + H.P_AREA_B) * NL + j] * (stroke - y_in)
            beta, air_e, air_r = (
                g[(GP + H.P_BETA) * NL + j],
                g[(GP + H.P_AIR_E) * NL + j],
                g[(GP + H.P_AIR_R) * NL + j],
            )
            o[(OD + 24 + i) * NL + j] = _chamber_rate(pa, va, net_a, beta, air_e, air_r)
            o[(OD + 30 + i) * NL + j] = _chamber_rate(pb, vb, net_b, beta, air_e, air_r)
            o[(OD + 36 + i) * NL + j] = diff / g[(GP + H.P_TAUD) * NL + j]
            # spool_rates_1 (the stops)
            w = g[(GP + H.P_WV) * NL + j]
            acc = (
                w * w * (g[(GC + i) * NL + j] / g[(GP + H.P_IRATED) * NL + j] - spool)
                - 2.0 * g[(GP + H.P_ZV) * NL + j] * w * spool_rate
            )
            at_hi, at_lo = spool >= xstop, spool <= -xstop
            o[(OD + 12 + i) * NL + j] = (
                min(spool_rate, 0.0) if at_hi else (max(spool_rate, 0.0) if at_lo else spool_rate)
            )
            o[(OD + 18 + i) * NL + j] = (
                min(acc, 0.0) - 4.0 * w * max(spool_rate, 0.0)
                if at_hi
                else (max(acc, 0.0) - 4.0 * w * min(spool_rate, 0.0) if at_lo else acc)
            )
    for j in range(n):  # supply_pressure_rate
        p_s = g[(GX + 42) * NL + j]
        frac = (g[(GP + H.P_SUPPLY) * NL + j] - p_s) / g[(GP + H.P_DPREG) * NL + j]
        frac = min(max(frac, 0.0), 1.0)
        rate = (
            g[(GP + H.P_QPUMP) * NL + j] * frac
            - o[(ODR) * NL + j]
            - _relief(p_s, g[(GP + H.P_PRELIEF) * NL + j], g[(GP + H.P_KRELIEF) * NL + j])
        ) / g[(GP + H.P_CSUP) * NL + j]
        o[(OD + 42) * NL + j] = 0.0 if g[(GP + H.P_IDEAL) * NL + j] > 0.5 else rate
    for a in range(36):
        for j in range(n):
            o[(OM + a) * NL + j] = g[(GME + a) * NL + j]
    for a in range(6):
        for j in range(n):
            o[(OW + a) * NL + j] -= g[(GHE + a) * NL + j]
    for j in range(n):  # the rigid platform, as rhs_into's use_platform block
        r00, r01, r02 = g[(GR + 0) * NL + j], g[(GR + 1) * NL + j], g[(GR + 2) * NL + j]
        r10, r11, r12 = g[(GR + 3) * NL + j], g[(GR + 4) * NL + j], g[(GR + 5) * NL + j]
        r20, r21, r22 = g[(GR + 6) * NL + j], g[(GR + 7) * NL + j], g[(GR + 8) * NL + j]
        wx, wy, wz = g[(GX + 9) * NL + j], g[(GX + 10) * NL + j], g[(GX + 11) * NL + j]
        m = g[(GPP + 0) * NL + j]
        cx = r00 * g[(GPP + 4) * NL + j] + r01 * g[(GPP + 5) * NL + j] + r02 * g[(GPP + 6) * NL + j]
        cy = r10 * g[(GPP + 4) * NL + j] + r11 * g[(GPP + 5) * NL + j] + r12 * g[(GPP + 6) * NL + j]
        cz = r20 * g[(GPP + 4) * NL + j] + r21 * g[(GPP + 5) * NL + j] + r22 * g[(GPP + 6) * NL + j]
        i0, i1, i2 = g[(GPP + 1) * NL + j], g[(GPP + 2) * NL + j], g[(GPP + 3) * NL + j]
        iw00 = r00 * r00 * i0 + r01 * r01 * i1 + r02 * r02 * i2
        iw01 = r00 * r10 * i0 + r01 * r11 * i1 + r02 * r12 * i2
        iw02 = r00 * r20 * i0 + r01 * r21 * i1 + r02 * r22 * i2
        iw11 = r10 * r10 * i0 + r11 * r11 * i1 + r12 * r12 * i2
        iw12 = r10 * r20 * i0 + r11 * r21 * i1 + r12 * r22 * i2
        iw22 = r20 * r20 * i0 + r21 * r21 * i1 + r22 * r22 * i2
        c2 = cx * cx + cy * cy + cz * cz
        o[(OM + 0) * NL + j] += m
        o[(OM + 7) * NL + j] += m
        o[(OM + 14) * NL + j] += m
        o[(OM + 4) * NL + j] += m * cz
        o[(OM + 5) * NL + j] += -m * cy
        o[(OM + 9) * NL + j] += -m * cz
        o[(OM + 11) * NL + j] += m * cx
        o[(OM + 15) * NL + j] += m * cy
        o[(OM + 16) * NL + j] += -m * cx
        o[(OM + 24) * NL + j] += m * cz
        o[(OM + 30) * NL + j] += -m * cy
        o[(OM + 19) * NL + j] += -m * cz
        o[(OM + 31) * NL + j] += m * cx
        o[(OM + 20) * NL + j] += m * cy
        o[(OM + 26) * NL + j] += -m * cx
        o[(OM + 21) * NL + j] += iw00 + m * (c2 - cx * cx)
        o[(OM + 28) * NL + j] += iw11 + m * (c2 - cy * cy)
        o[(OM + 35) * NL + j] += iw22 + m * (c2 - cz * cz)
        o[(OM + 22) * NL + j] += iw01 - m * cx * cy
        o[(OM + 27) * NL + j] += iw01 - m * cx * cy
        o[(OM + 23) * NL + j] += iw02 - m * cx * cz
        o[(OM + 33) * NL + j] += iw02 - m * cx * cz
        o[(OM + 29) * NL + j] += iw12 - m * cy * cz
        o[(OM + 34) * NL + j] += iw12 - m * cy * cz
        wcx = wy * cz - wz * cy
        wcy = wz * cx - wx * cz
        wcz = wx * cy - wy * cx
        ccx = wy * wcz - wz * wcy
        ccy = wz * wcx - wx * wcz
        ccz = wx * wcy - wy * wcx
        fx = m * ccx
        fy = m * ccy
        fz = m * ccz + m * GRAVITY
        lwx = iw00 * wx + iw01 * wy + iw02 * wz
        lwy = iw01 * wx + iw11 * wy + iw12 * wz
        lwz = iw02 * wx + iw12 * wy + iw22 * wz
        o[(OW + 0) * NL + j] -= fx
        o[(OW + 1) * NL + j] -= fy
        o[(OW + 2) * NL + j] -= fz
        o[(OW + 3) * NL + j] -= wy * lwz - wz * lwy + cy * fz - cz * fy
        o[(OW + 4) * NL + j] -= wz * lwx - wx * lwz + cz * fx - cx * fz
        o[(OW + 5) * NL + j] -= wx * lwy - wy * lwx + cx * fy - cy * fx
    # Cholesky solve, plant by plant in lockstep (sim_kernels._cholesky_solve)
    for j in range(n):
        o[(OK) * NL + j] = 1.0
    # (the plant loop innermost everywhere, the same operations in the same order)
    for c in range(6):
        for k in range(c):
            for j in range(n):
                o[(OM + 7 * c) * NL + j] -= (
                    o[(OM + 6 * c + k) * NL + j] * o[(OM + 6 * c + k) * NL + j]
                )
        for j in range(n):
            d = o[(OM + 7 * c) * NL + j]
            good = d > 0.0
            o[(OK) * NL + j] = o[(OK) * NL + j] if good else 0.0
            o[(OM + 7 * c) * NL + j] = 1.0 / math.sqrt(d if good else 1.0)
        for r in range(c + 1, 6):
            for k in range(c):
                for j in range(n):
                    o[(OM + 6 * r + c) * NL + j] -= (
                        o[(OM + 6 * r + k) * NL + j] * o[(OM + 6 * c + k) * NL + j]
                    )
            for j in range(n):
                o[(OM + 6 * r + c) * NL + j] = (
                    o[(OM + 6 * r + c) * NL + j] * o[(OM + 7 * c) * NL + j]
                )
    for r in range(6):
        for k in range(r):
            for j in range(n):
                o[(OW + r) * NL + j] -= o[(OM + 6 * r + k) * NL + j] * o[(OW + k) * NL + j]
        for j in range(n):
            o[(OW + r) * NL + j] = o[(OW + r) * NL + j] * o[(OM + 7 * r) * NL + j]
    for r in range(5, -1, -1):
        for k in range(r + 1, 6):
            for j in range(n):
                o[(OW + r) * NL + j] -= o[(OM + 6 * k + r) * NL + j] * o[(OW + k) * NL + j]
        for j in range(n):
            o[(OW + r) * NL + j] = o[(OW + r) * NL + j] * o[(OM + 7 * r) * NL + j]
    for k in range(6):
        for j in range(n):
            o[(OD + 6 + k) * NL + j] = o[(OW + k) * NL + j]
    for j in range(n):
        o[(OD + 0) * NL + j], o[(OD + 1) * NL + j], o[(OD + 2) * NL + j] = (
            g[(GX + 6) * NL + j],
            g[(GX + 7) * NL + j],
            g[(GX + 8) * NL + j],
        )
        wx, wy, wz = g[(GX + 9) * NL + j], g[(GX + 10) * NL + j], g[(GX + 11) * NL + j]
        ct, st, cg, sg = (
            g[(GR + 9) * NL + j],
            g[(GR + 10) * NL + j],
            g[(GR + 11) * NL + j],
            g[(GR + 12) * NL + j],
        )
        phid = (ct * wx + st * wy) / cg
        o[(OD + 3) * NL + j] = phid
        o[(OD + 4) * NL + j] = -st * wx + ct * wy
        o[(OD + 5) * NL + j] = wz + sg * phid


@njit(cache=True, error_model="numpy")
def _stage(src, h, k_prev, g, o, k_out, okall):
    """``k_out`` = f(src + h k_prev) (h = 0: f(src)) through :func:`rhs_batch`, chunk by
    chunk of NL plants (``g``, ``o``: (chunks, rows · NL))."""
    for c in range(g.shape[0]):
        gc, oc = g[c], o[c]
        j0 = c * NL
        for a in range(N_STATE):
            for j in range(NL):
                gc[(GX + a) * NL + j] = src[a, j0 + j] + h * k_prev[a, j0 + j]
        rhs_batch(gc, oc)
        for a in range(N_STATE):
            for j in range(NL):
                k_out[a, j0 + j] = oc[(OD + a) * NL + j]
        for j in range(NL):
            okall[j0 + j] *= oc[OK * NL + j]


@njit(cache=True, error_model="numpy")
def _rk4_lanes(x, h, lanes, g, o, k1, k2, k3, k4, tmp, okall):
    """One RK4 step of ``h`` for the plants with ``lanes[j]`` (the others untouched), the
    spool stops applied; clears ``lanes[j]`` where the step went non-finite (that plant's
    state is left as it was).  Same arithmetic as :func:`stewart_pin.sim_kernels.advance`."""
    n = x.shape[1]
    for j in range(n):
        okall[j] = 1.0
    _stage(x, 0.0, x, g, o, k1, okall)  # x + 0·x = x exactly (x finite)
    _stage(x, 0.5 * h, k1, g, o, k2, okall)
    _stage(x, 0.5 * h, k2, g, o, k3, okall)
    _stage(x, h, k3, g, o, k4, okall)
    for a in range(N_STATE):
        for j in range(n):
            tmp[a, j] = x[a, j] + h / 6.0 * (k1[a, j] + 2.0 * k2[a, j] + 2.0 * k3[a, j] + k4[a, j])
    for j in range(n):
        if not lanes[j]:
            continue
        finite = okall[j] > 0.0
        for a in range(N_STATE):
            if not math.isfinite(tmp[a, j]):
                finite = False
        if not finite:
            lanes[j] = False
            continue
        for a in range(N_STATE):
            x[a, j] = tmp[a, j]
        stop = g[j // NL, (GP + H.P_XSTOP) * NL + j % NL]
        for i in range(6):
            sp, sr = x[12 + i, j], x[18 + i, j]
            if sp >= stop:
                x[12 + i, j], x[18 + i, j] = stop, min(sr, 0.0)
            elif sp <= -stop:
                x[12 + i, j], x[18 + i, j] = -stop, max(sr, 0.0)


@njit(cache=True, error_model="numpy")
def advance_many_batched(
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
    """:func:`stewart_pin.step_kernels.advance_many_refreshed` with the RK4 substeps of all
    plants in lockstep, vectorised across plants (same arguments and outputs)."""
    n = states.shape[0]
    chunks = (n + NL - 1) // NL
    npad = chunks * NL
    # the plant-minor input and output arrays of rhs_batch, parameters filled once; the
    # padding lanes copy plant 0 (computed, never committed)
    g = np.zeros((chunks, G_ROWS * NL))
    o = np.zeros((chunks, O_ROWS * NL))
    for jp in range(npad):
        j = jp if jp < n else 0
        c, jj = jp // NL, jp % NL
        for a in range(pk.shape[1]):
            g[c, (GP + a) * NL + jj] = pk[j, a]
        for i in range(6):
            g[c, (G0 + i) * NL + jj] = leg0[j, i]
            for k in range(3):
                g[c, (GB + 3 * i + k) * NL + jj] = base[j, i, k]
                g[c, (GL + 3 * i + k) * NL + jj] = plat[j, i, k]
        for a in range(7):
            g[c, (GPP + a) * NL + jj] = pp[j, a]
        for a in range(6):
            g[c, (GHE + a) * NL + jj] = h_extra[j, a]
            for b in range(6):
                g[c, (GME + 6 * a + b) * NL + jj] = m_extra[j, a, b]
    x = np.empty((N_STATE, npad))
    k1 = np.empty((N_STATE, npad))
    k2 = np.empty((N_STATE, npad))
    k3 = np.empty((N_STATE, npad))
    k4 = np.empty((N_STATE, npad))
    tmp = np.empty((N_STATE, npad))
    okall = np.empty(npad)
    live = np.zeros(npad, np.bool_)
    fine = np.zeros(npad, np.bool_)
    lanes = np.zeros(npad, np.bool_)
    dlb = np.empty((n, 6))  # ΔL of each plant's current pose (m)
    for jp in range(npad):
        j = jp if jp < n else 0
        live[jp] = jp < n and active[j]
        if live[jp]:
            status[j] = STATUS_OK
            done[j] = 0
        for a in range(N_STATE):
            x[a, jp] = states[j, a]
    for j in range(n):
        if live[j]:
            legs_into(states[j], base[j], plat[j], leg0[j], dlb[j])
    for b in range(n_blocks):
        any_fine = False
        for j in range(n):
            if not live[j]:
                continue
            for a in range(N_STATE):
                states[j, a] = x[a, j]
            block = block0s[j] + b
            if block % mech_every == 0:
                if not leg_dynamics_into(
                    states[j, 0:6],
                    states[j, 6:12],
                    base[j],
                    plat[j],
                    lps[j],
                    m_extra[j],
                    h_extra[j],
                ):
                    status[j] = STATUS_SINGULAR_LEG
                    live[j] = False
                    continue
                gc, jj = g[j // NL], j % NL
                for a in range(6):
                    gc[(GHE + a) * NL + jj] = h_extra[j, a]
                    for c in range(6):
                        gc[(GME + 6 * a + c) * NL + jj] = m_extra[j, a, c]
            # the controller, from the legs' lengths at the block's start (dlb)
            if block % pid_every == 0:
                sample_controller(
                    states[j],
                    pids[j],
                    gains[j],
                    refs[j],
                    block,
                    pid_every,
                    period,
                    tau,
                    limit,
                    modes[j],
                    ff_tables[j],
                    cks[j],
                    dlb[j],
                )
            for i in range(6):
                g[j // NL, (GC + i) * NL + j % NL] = pids[j, 3, i]
            fine[j] = False
            if refine > 1 and n_sub > 0:
                for i in range(6):
                    if dlb[j, i] < near_m or dlb[j, i] > pk[j, H.P_STROKE] - near_m:
                        fine[j] = True
                any_fine = any_fine or fine[j]
        for s in range(n_sub):
            for j in range(npad):
                lanes[j] = live[j] and not fine[j]
            _rk4_lanes(x, dt, lanes, g, o, k1, k2, k3, k4, tmp, okall)
            for j in range(n):
                if live[j] and not fine[j] and not lanes[j]:
                    status[j] = STATUS_NON_FINITE
                    live[j] = False
            if any_fine:
                for _r in range(refine):
                    for j in range(npad):
                        lanes[j] = live[j] and fine[j]
                    _rk4_lanes(x, dt / refine, lanes, g, o, k1, k2, k3, k4, tmp, okall)
                    for j in range(n):
                        if live[j] and fine[j] and not lanes[j]:
                            status[j] = STATUS_NON_FINITE
                            live[j] = False
            for j in range(n):  # end-stop bookkeeping per substep, as advance
                if not live[j]:
                    continue
                done[j] += 1
                for a in range(6):  # the pose is all legs_into reads
                    states[j, a] = x[a, j]
                # ΔL after the substep: also the next block's (the pose does not change
                # in between), for its controller and its end-stop refinement
                legs_into(states[j], base[j], plat[j], leg0[j], dlb[j])
                for i in range(6):
                    pen = max(-dlb[j, i], dlb[j, i] - pk[j, H.P_STROKE])
                    if pen > diag[j, 0]:
                        diag[j, 0] = pen
                        diag[j, 1] = i
                    if pen > diag[j, 3] and diag[j, 2] < 0:
                        diag[j, 2] = (block0s[j] + b) * n_sub + s + 1
        for j in range(n):  # after each mechanics period: the end-stop failure check
            if live[j] and (block0s[j] + b + 1) % mech_every == 0 and diag[j, 0] > fail_m:
                status[j] = STATUS_END_STOP
                live[j] = False
                for a in range(N_STATE):
                    states[j, a] = x[a, j]
    for j in range(n):
        if not active[j]:
            continue
        for a in range(N_STATE):
            states[j, a] = x[a, j]
        legs_into(states[j], base[j], plat[j], leg0[j], dl[j])
