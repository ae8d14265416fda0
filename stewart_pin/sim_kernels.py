"""Compiled (numba) right-hand side and fixed-step integrator of the coupled simulator.

State vector (43 floats), SI units::

    [0:6]   pose      (x, y, z, φ, γ, θ) of the platform, m and rad
    [6:12]  twist     (v, ω) of the platform origin, base frame, m/s and rad/s
    [12:18] spool     normalised spool positions of the six valves (1 = rated opening)
    [18:24] spool_rate  their rates, 1/s
    [24:30] p_a       piston-side chamber pressures, Pa (gauge)
    [30:36] p_b       rod-side chamber pressures, Pa (gauge)
    [36:42] p_d       damping-network states (pressure difference it has followed), Pa
    [42]    p_s       supply pressure (pump and accumulator), Pa (gauge)

The legs are rebuilt from the pose by the closed-form inverse kinematics, so the six
loop closures hold exactly.  The platform's equations are
``(M_p + ΔM) twist_dot + (h_p + Δh) = J_legᵀ F``: the rigid platform's own ``M_p, h_p``
are evaluated at every right-hand-side call, and the legs' share ``ΔM, Δh`` (the
Pinocchio closed-chain dynamics minus the platform alone) is supplied by the caller
(held over a mechanics refresh period in production; exact, every call, in the
reference path, by passing ``use_platform = False`` and the full ``M, h``).

One right-hand side for one plant and for many
----------------------------------------------
Each law is one scalar, branch-free function: the cylinder and its valve in
:mod:`stewart_pin.hydraulics` (:func:`~stewart_pin.hydraulics.cylinder_rates` composes
them), the rotation and the leg geometry in :mod:`stewart_pin.leg_kernels`, the rigid
platform (:func:`add_platform`) and the pose rates (:func:`pose_rates`) here.
``_rhs_lanes`` composes them into the 43 rates of ``nl`` plants held plant-minor
(row ``r`` of plant ``j`` at ``r · nl + j``, rows ``GX`` …, ``OD`` … below), with the loop
over plants innermost everywhere.  It is compiled twice: with ``nl = 1`` and libm's
``exp`` for one plant (:func:`rhs`, :func:`advance`, the reference path), and with
``nl = NL`` = 16 and the vectorisable :func:`~stewart_pin.hydraulics.vexp` for the
many-plant batch (:func:`rhs_batch`), where the compiler turns each loop over plants into
SIMD instructions (AVX2: 4 plants each).  Likewise one stepping kernel
(:func:`advance_plants`) integrates one plant or a batch, plant-minor, chunk by chunk of
``nl`` plants: :func:`advance`, :func:`stewart_pin.step_kernels.advance_refreshed`,
:func:`stewart_pin.step_kernels.advance_many_refreshed` and
:func:`stewart_pin.batch_kernels.advance_many_batched` are its entry points.  The two
compilations differ only in the exponential (``vexp`` is within 2 ulp of libm's), so a
batch equals N single plants to round-off (``tests/test_batch_kernels.py``, 1e-12).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from stewart_pin.controllers import feedforward_current_1
from stewart_pin.hydraulics import (
    _N_PACKED,
    P_STROKE,
    actuator_force,
    cylinder_rates,
    end_stop_force,
    spool_stop_1,
    supply_pressure_rate,
    valve_flows,
)
from stewart_pin.leg_kernels import (
    hinge_leg,
    leg_dynamics_into,
    leg_jacobian_row,
    leg_vector,
    rotation_entries,
    rotation_entries_trig,
)
from stewart_pin.pid import pid_update_1

__all__ = [
    "N_STATE",
    "NL",
    "rotation",
    "rotation_entries",
    "rotation_entries_trig",
    "legs",
    "legs_into",
    "platform_dynamics",
    "add_platform",
    "pose_rates",
    "rhs",
    "rhs_batch",
    "advance",
    "advance_many",
    "advance_plants",
    "sample_controller",
    "stop_spools",
    "outputs",
]

N_STATE = 43
GRAVITY = 9.81

STATUS_OK = 0
STATUS_NON_FINITE = 1
STATUS_END_STOP = 2
STATUS_SINGULAR_LEG = 3

NL = 16
"""Plants per call of :func:`rhs_batch` (the lanes of the vectorised loops; a batch is
processed in chunks of NL, the last padded with copies of plant 0, computed and never
committed).  A compile-time constant so that the compiler knows the rows' stride; 16 and
not 8, which it unrolls completely instead of vectorising."""
# rows of the plant-minor input array of the right-hand side
GX = 0  # the states (43)
GC = GX + N_STATE  # the valve currents, mA (6)
GP = GC + 6  # the packed actuator parameters (ActuatorParams.packed)
GB = GP + _N_PACKED  # the base hinges (18, row-major (6, 3)), m
GL = GB + 18  # the platform hinges (18), m
G0 = GL + 18  # the initial leg lengths ‖L0‖ (6), m
GPP = G0 + 6  # the platform parameters (7): mass, principal inertia, centre of mass
GME = GPP + 7  # the legs' share ΔM (36, row-major)
GHE = GME + 36  # and Δh (6)
GR = GHE + 6  # scratch: the rotation's nine entries, then cos θ, sin θ, cos γ, sin γ
G_ROWS = GR + 13
# rows of its output array
OD = 0  # the 43 rates
OW = OD + N_STATE  # scratch: the generalised force, then the acceleration (6)
ODR = OW + 6  # scratch: the valves' draw on the supply (1)
OM = ODR + 1  # scratch: the mass matrix, then its Cholesky factor (36)
OK = OM + 36  # 1.0 where the mass matrix was positive definite, else 0.0
O_ROWS = OK + 1


@njit(cache=True)
def rotation(phi, gam, the):
    """R = Rz(θ) Ry(γ) Rx(φ) as a (3, 3) array."""
    return np.array(rotation_entries(phi, gam, the)).reshape(3, 3)


@njit(cache=True)
def legs(pose, twist, base, plat, leg0):
    """(ΔL (6,), ΔL̇ (6,), J (6, 6)) from the pose and twist, closed form."""
    r = rotation_entries(pose[3], pose[4], pose[5])
    jac = np.empty((6, 6))
    dl = np.empty(6)
    for i in range(6):
        ax, ay, az, lx, ly, lz, length = hinge_leg(pose[0], pose[1], pose[2], r, base, plat, i)
        jac[i, 0], jac[i, 1], jac[i, 2], jac[i, 3], jac[i, 4], jac[i, 5] = leg_jacobian_row(
            ax, ay, az, lx, ly, lz, length
        )
        dl[i] = length - leg0[i]
    return dl, jac @ twist, jac


@njit(cache=True)
def legs_into(state, base, plat, leg0, dl):
    """Piston displacements ΔL (m) of the pose in ``state[0:6]``, written into ``dl``."""
    r = rotation_entries(state[3], state[4], state[5])
    for i in range(6):
        dl[i] = hinge_leg(state[0], state[1], state[2], r, base, plat, i)[6] - leg0[i]


@njit(cache=True, inline="always", error_model="numpy")
def add_platform(r, wx, wy, wz, pp, po, ps, m, mo, h, ho, s):
    """The rigid platform's ``M_p`` added to ``m`` and its ``h_p`` subtracted from ``h``.

    ``r`` the rotation's nine entries, ``(wx, wy, wz)`` the angular velocity (rad/s),
    base frame; the platform parameters (mass, Ixx, Iyy, Izz, cx, cy, cz: principal
    inertia about the centre of mass and the centre of mass, in the platform frame) at
    ``pp[po + s' k]`` (``s'`` = ``ps``); entry (a, b) of the mass matrix at
    ``m[mo + s (6 a + b)]``, entry a of the bias at ``h[ho + s a]``.  Newton–Euler about
    the origin, with ``c = R c_local`` and ``I_w = R diag(I) Rᵀ``::

        M_p = [[m I, −m [c]×], [m [c]×, I_w − m [c]×²]]
        h_p = [m ω×(ω×c) + m g ẑ,  ω × I_w ω + m c × (ω×(ω×c)) + c × m g ẑ]
    """
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
    mass = pp[po]
    c0, c1, c2_ = pp[po + 4 * ps], pp[po + 5 * ps], pp[po + 6 * ps]
    cx = r00 * c0 + r01 * c1 + r02 * c2_
    cy = r10 * c0 + r11 * c1 + r12 * c2_
    cz = r20 * c0 + r21 * c1 + r22 * c2_
    i0, i1, i2 = pp[po + ps], pp[po + 2 * ps], pp[po + 3 * ps]
    iw00 = r00 * r00 * i0 + r01 * r01 * i1 + r02 * r02 * i2
    iw01 = r00 * r10 * i0 + r01 * r11 * i1 + r02 * r12 * i2
    iw02 = r00 * r20 * i0 + r01 * r21 * i1 + r02 * r22 * i2
    iw11 = r10 * r10 * i0 + r11 * r11 * i1 + r12 * r12 * i2
    iw12 = r10 * r20 * i0 + r11 * r21 * i1 + r12 * r22 * i2
    iw22 = r20 * r20 * i0 + r21 * r21 * i1 + r22 * r22 * i2
    # −[c]×² = |c|² I − c cᵀ
    c2 = cx * cx + cy * cy + cz * cz
    m[mo] += mass
    m[mo + 7 * s] += mass
    m[mo + 14 * s] += mass
    # −m [c]× in the upper right block, m [c]× in the lower left
    m[mo + 4 * s] += mass * cz
    m[mo + 5 * s] += -mass * cy
    m[mo + 9 * s] += -mass * cz
    m[mo + 11 * s] += mass * cx
    m[mo + 15 * s] += mass * cy
    m[mo + 16 * s] += -mass * cx
    m[mo + 24 * s] += mass * cz
    m[mo + 30 * s] += -mass * cy
    m[mo + 19 * s] += -mass * cz
    m[mo + 31 * s] += mass * cx
    m[mo + 20 * s] += mass * cy
    m[mo + 26 * s] += -mass * cx
    m[mo + 21 * s] += iw00 + mass * (c2 - cx * cx)
    m[mo + 28 * s] += iw11 + mass * (c2 - cy * cy)
    m[mo + 35 * s] += iw22 + mass * (c2 - cz * cz)
    m[mo + 22 * s] += iw01 - mass * cx * cy
    m[mo + 27 * s] += iw01 - mass * cx * cy
    m[mo + 23 * s] += iw02 - mass * cx * cz
    m[mo + 33 * s] += iw02 - mass * cx * cz
    m[mo + 29 * s] += iw12 - mass * cy * cz
    m[mo + 34 * s] += iw12 - mass * cy * cz
    wcx = wy * cz - wz * cy
    wcy = wz * cx - wx * cz
    wcz = wx * cy - wy * cx
    fx = mass * (wy * wcz - wz * wcy)
    fy = mass * (wz * wcx - wx * wcz)
    fz = mass * (wx * wcy - wy * wcx) + mass * GRAVITY
    lwx = iw00 * wx + iw01 * wy + iw02 * wz
    lwy = iw01 * wx + iw11 * wy + iw12 * wz
    lwz = iw02 * wx + iw12 * wy + iw22 * wz
    h[ho] -= fx
    h[ho + s] -= fy
    h[ho + 2 * s] -= fz
    h[ho + 3 * s] -= wy * lwz - wz * lwy + cy * fz - cz * fy
    h[ho + 4 * s] -= wz * lwx - wx * lwz + cz * fx - cx * fz
    h[ho + 5 * s] -= wx * lwy - wy * lwx + cx * fy - cy * fx


@njit(cache=True)
def platform_dynamics(pose, twist, plat_params):
    """(M_p (6, 6), h_p (6,)) of the rigid platform alone, about its origin, base frame
    (:func:`add_platform`; ``plat_params`` = (mass, Ixx, Iyy, Izz, cx, cy, cz))."""
    m = np.zeros(36)
    h = np.zeros(6)
    r = rotation_entries(pose[3], pose[4], pose[5])
    add_platform(r, twist[3], twist[4], twist[5], plat_params, 0, 1, m, 0, h, 0, 1)
    return m.reshape(6, 6), -h


@njit(cache=True, inline="always", error_model="numpy")
def pose_rates(wx, wy, wz, ct, st, cg, sg):
    """(φ̇, γ̇, θ̇) of the angular velocity ω (base frame, rad/s): the inverse of
    ω = E(φ, γ, θ) · (φ̇, γ̇, θ̇), from the cosines and sines of θ and γ."""
    phid = (ct * wx + st * wy) / cg
    return phid, -st * wx + ct * wy, wz + sg * phid


@njit(cache=True, inline="always", error_model="numpy")
def _rotation_at(g, first, nl):
    """The rotation's nine entries stored from row ``first`` of ``g``, ``nl`` apart."""
    return (
        g[first], g[first + nl], g[first + 2 * nl], g[first + 3 * nl], g[first + 4 * nl],
        g[first + 5 * nl], g[first + 6 * nl], g[first + 7 * nl], g[first + 8 * nl],
    )  # fmt: skip


@njit(cache=True, inline="always", error_model="numpy")
def _lane_params(g, first, nl):
    """The packed actuator parameters stored from row ``first`` of ``g``, ``nl`` apart, as a
    tuple (the laws read ``pk[P_X]`` of an array or of this)."""
    return (g[first], g[first + nl], g[first + 2 * nl], g[first + 3 * nl], g[first + 4 * nl], g[first + 5 * nl], g[first + 6 * nl], g[first + 7 * nl], g[first + 8 * nl], g[first + 9 * nl], g[first + 10 * nl], g[first + 11 * nl], g[first + 12 * nl], g[first + 13 * nl], g[first + 14 * nl], g[first + 15 * nl], g[first + 16 * nl], g[first + 17 * nl], g[first + 18 * nl], g[first + 19 * nl], g[first + 20 * nl], g[first + 21 * nl], g[first + 22 * nl], g[first + 23 * nl], g[first + 24 * nl], g[first + 25 * nl], g[first + 26 * nl], g[first + 27 * nl], g[first + 28 * nl], g[first + 29 * nl], g[first + 30 * nl], g[first + 31 * nl], g[first + 32 * nl])  # fmt: skip


@njit(cache=True, inline="always", error_model="numpy")
def _cholesky_lanes(o, nl):
    """Solve ``M a = w`` for ``nl`` plants in lockstep: ``M`` at rows ``OM`` (overwritten by
    its Cholesky factor with the reciprocals of the diagonal: one division per column),
    ``w`` at rows ``OW`` (overwritten by ``a``); row ``OK`` set to 0.0 for a plant whose
    matrix is not positive definite (NaN included)."""
    for j in range(nl):
        o[OK * nl + j] = 1.0
    for c in range(6):
        for k in range(c):
            for j in range(nl):
                o[(OM + 7 * c) * nl + j] -= o[(OM + 6 * c + k) * nl + j] ** 2
        for j in range(nl):
            d = o[(OM + 7 * c) * nl + j]
            good = d > 0.0
            o[OK * nl + j] = o[OK * nl + j] if good else 0.0
            o[(OM + 7 * c) * nl + j] = 1.0 / math.sqrt(d if good else 1.0)
        for r in range(c + 1, 6):
            for k in range(c):
                for j in range(nl):
                    o[(OM + 6 * r + c) * nl + j] -= (
                        o[(OM + 6 * r + k) * nl + j] * o[(OM + 6 * c + k) * nl + j]
                    )
            for j in range(nl):
                o[(OM + 6 * r + c) * nl + j] *= o[(OM + 7 * c) * nl + j]
    for r in range(6):  # forward, L y = w
        for k in range(r):
            for j in range(nl):
                o[(OW + r) * nl + j] -= o[(OM + 6 * r + k) * nl + j] * o[(OW + k) * nl + j]
        for j in range(nl):
            o[(OW + r) * nl + j] *= o[(OM + 7 * r) * nl + j]
    for r in range(5, -1, -1):  # back, Lᵀ a = y
        for k in range(r + 1, 6):
            for j in range(nl):
                o[(OW + r) * nl + j] -= o[(OM + 6 * k + r) * nl + j] * o[(OW + k) * nl + j]
        for j in range(nl):
            o[(OW + r) * nl + j] *= o[(OM + 7 * r) * nl + j]


@njit(cache=True, inline="always", error_model="numpy")
def _rhs_lanes(g, o, nl, use_platform, simd):
    """The 43 rates of ``nl`` plants, plant-minor: inputs in ``g`` (G_ROWS · nl), the
    rates into ``o`` (O_ROWS · nl, rows from ``OD``) with row ``OK``.

    With ``use_platform`` the rigid platform's own dynamics are added to the legs' share
    (rows ``GME``, ``GHE``); without, those rows are the whole closed-chain ``M, h``.
    One input and one output array, with the row stride ``nl`` a compile-time constant:
    with more arrays, or a stride known only at run time, the compiler's run-time
    aliasing checks exceed its budget and the loops over plants stay scalar.
    """
    for j in range(nl):  # the trigonometric values (calls: not vectorised), once
        cf, sf = math.cos(g[(GX + 3) * nl + j]), math.sin(g[(GX + 3) * nl + j])
        cg, sg = math.cos(g[(GX + 4) * nl + j]), math.sin(g[(GX + 4) * nl + j])
        ct, st = math.cos(g[(GX + 5) * nl + j]), math.sin(g[(GX + 5) * nl + j])
        r = rotation_entries_trig(cf, sf, cg, sg, ct, st)
        for k in range(9):
            g[(GR + k) * nl + j] = r[k]
        for k, v in enumerate((ct, st, cg, sg)):
            g[(GR + 9 + k) * nl + j] = v
        o[ODR * nl + j] = 0.0
        for k in range(6):
            o[(OW + k) * nl + j] = 0.0
    for i in range(6):
        for j in range(nl):
            ax, ay, az, lx, ly, lz, length = leg_vector(
                g[GX * nl + j], g[(GX + 1) * nl + j], g[(GX + 2) * nl + j],
                _rotation_at(g, GR * nl + j, nl),
                g[(GL + 3 * i) * nl + j], g[(GL + 3 * i + 1) * nl + j], g[(GL + 3 * i + 2) * nl + j],
                g[(GB + 3 * i) * nl + j], g[(GB + 3 * i + 1) * nl + j], g[(GB + 3 * i + 2) * nl + j],
            )  # fmt: skip
            ux, uy, uz, j3, j4, j5 = leg_jacobian_row(ax, ay, az, lx, ly, lz, length)
            v = (  # the piston velocity ΔL̇ = J ξ
                ux * g[(GX + 6) * nl + j]
                + uy * g[(GX + 7) * nl + j]
                + uz * g[(GX + 8) * nl + j]
                + j3 * g[(GX + 9) * nl + j]
                + j4 * g[(GX + 10) * nl + j]
                + j5 * g[(GX + 11) * nl + j]
            )
            force, qp, dx, dxd, dpa, dpb, dpd = cylinder_rates(
                length - g[(G0 + i) * nl + j], v,
                g[(GX + 12 + i) * nl + j], g[(GX + 18 + i) * nl + j],
                g[(GX + 24 + i) * nl + j], g[(GX + 30 + i) * nl + j], g[(GX + 36 + i) * nl + j],
                g[(GX + 42) * nl + j], g[(GC + i) * nl + j], _lane_params(g, GP * nl + j, nl), simd,
            )  # fmt: skip
            o[OW * nl + j] += ux * force  # J_legᵀ F
            o[(OW + 1) * nl + j] += uy * force
            o[(OW + 2) * nl + j] += uz * force
            o[(OW + 3) * nl + j] += j3 * force
            o[(OW + 4) * nl + j] += j4 * force
            o[(OW + 5) * nl + j] += j5 * force
            o[ODR * nl + j] += qp
            o[(OD + 12 + i) * nl + j] = dx
            o[(OD + 18 + i) * nl + j] = dxd
            o[(OD + 24 + i) * nl + j] = dpa
            o[(OD + 30 + i) * nl + j] = dpb
            o[(OD + 36 + i) * nl + j] = dpd
    for j in range(nl):
        o[(OD + 42) * nl + j] = supply_pressure_rate(
            g[(GX + 42) * nl + j], o[ODR * nl + j], _lane_params(g, GP * nl + j, nl)
        )
    for a in range(36):
        for j in range(nl):
            o[(OM + a) * nl + j] = g[(GME + a) * nl + j]
    for a in range(6):
        for j in range(nl):
            o[(OW + a) * nl + j] -= g[(GHE + a) * nl + j]
    if use_platform:
        for j in range(nl):
            add_platform(
                _rotation_at(g, GR * nl + j, nl),
                g[(GX + 9) * nl + j], g[(GX + 10) * nl + j], g[(GX + 11) * nl + j],
                g, GPP * nl + j, nl, o, OM * nl + j, o, OW * nl + j, nl,
            )  # fmt: skip
    _cholesky_lanes(o, nl)
    for k in range(6):
        for j in range(nl):
            o[(OD + 6 + k) * nl + j] = o[(OW + k) * nl + j]
    for j in range(nl):
        for k in range(3):
            o[(OD + k) * nl + j] = g[(GX + 6 + k) * nl + j]
        (o[(OD + 3) * nl + j], o[(OD + 4) * nl + j], o[(OD + 5) * nl + j]) = pose_rates(
            g[(GX + 9) * nl + j], g[(GX + 10) * nl + j], g[(GX + 11) * nl + j],
            g[(GR + 9) * nl + j], g[(GR + 10) * nl + j], g[(GR + 11) * nl + j], g[(GR + 12) * nl + j],
        )  # fmt: skip


@njit(cache=True, error_model="numpy")
def _rhs_one(g, o, use_platform):
    """``_rhs_lanes`` of one plant (libm's exp, any polytropic index)."""
    _rhs_lanes(g, o, 1, use_platform, False)


@njit(cache=True, error_model="numpy")
def rhs_batch(g, o):
    """``_rhs_lanes`` of ``NL`` plants at once, vectorised (:func:`vexp`, isothermal
    air): ``g`` (G_ROWS · NL,), ``o`` (O_ROWS · NL,), plant-minor."""
    _rhs_lanes(g, o, NL, True, True)


@njit(cache=True, inline="always", error_model="numpy")
def _put_plant(gc, jj, nl, pk, base, plat, leg0, pp):
    """Plant parameters into lane ``jj`` of a chunk ``gc`` of the right-hand side's input."""
    for a in range(pk.shape[0]):
        gc[(GP + a) * nl + jj] = pk[a]
    for i in range(6):
        gc[(G0 + i) * nl + jj] = leg0[i]
        for k in range(3):
            gc[(GB + 3 * i + k) * nl + jj] = base[i, k]
            gc[(GL + 3 * i + k) * nl + jj] = plat[i, k]
    for a in range(7):
        gc[(GPP + a) * nl + jj] = pp[a]


@njit(cache=True, inline="always", error_model="numpy")
def _put_legs(gc, jj, nl, m_extra, h_extra):
    """The legs' share ΔM (6, 6), Δh (6,) into lane ``jj`` of a chunk ``gc``."""
    for a in range(6):
        gc[(GHE + a) * nl + jj] = h_extra[a]
        for b in range(6):
            gc[(GME + 6 * a + b) * nl + jj] = m_extra[a, b]


@njit(cache=True)
def rhs(state, current, m_extra, h_extra, use_platform, pk, base, plat, leg0, plat_params):
    """Time derivative of the 43-state vector (NaN where the mass matrix is not positive
    definite).  With ``use_platform`` the rigid platform's own dynamics are added to
    ``m_extra, h_extra``; without, those are the whole closed-chain ``M, h``."""
    g = np.empty(G_ROWS)
    o = np.empty(O_ROWS)
    _put_plant(g, 0, 1, pk, base, plat, leg0, plat_params)
    _put_legs(g, 0, 1, m_extra, h_extra)
    g[GX : GX + N_STATE] = state
    g[GC : GC + 6] = current
    _rhs_one(g, o, use_platform)
    out = o[OD : OD + N_STATE].copy()
    if o[OK] == 0.0:
        out[:] = np.nan
    return out


@njit(cache=True)
def stop_spools(states, pk):
    """Project the spools of states (43,) or (N, 43) onto their stroke, in place."""
    flat = states.reshape(-1, N_STATE)
    for k in range(flat.shape[0]):
        for i in range(6):
            flat[k, 12 + i], flat[k, 18 + i] = spool_stop_1(flat[k, 12 + i], flat[k, 18 + i], pk)


@njit(cache=True)
def outputs(states, currents, pk, base, plat, leg0):
    """Derived signals of recorded states (N, 42): ΔL, ΔL̇, force, Q_A, Q_B, end-stop force."""
    n = states.shape[0]
    dl = np.empty((n, 6))
    dlr = np.empty((n, 6))
    force = np.empty((n, 6))
    qa = np.empty((n, 6))
    qb = np.empty((n, 6))
    stop = np.empty((n, 6))
    for k in range(n):
        s = states[k]
        d, r, _ = legs(s[0:6], s[6:12], base, plat, leg0)
        dl[k], dlr[k] = d, r
        force[k] = actuator_force(d, r, s[24:30], s[30:36], pk)
        a, b = valve_flows(s[12:18], s[24:30], s[30:36], s[42], pk)
        qa[k], qb[k] = a, b
        stop[k] = end_stop_force(d, r, pk)
    return dl, dlr, force, qa, qb, stop


@njit(cache=True, inline="always", error_model="numpy")
def sample_controller(
    state, pid, gains, ref, block, pid_every, period, tau, limit, mode, ff_table, ck, dl
):
    """One sample of the six position controllers at the start of block ``block``.

    ``dl`` (6,) the measured piston displacements of ``state`` (m, :func:`legs_into`); the
    other arguments are :func:`advance`'s.  Updates ``pid`` (7, 6) in place: its row 3
    holds the new current (mA).  Nothing allocated: the batched kernels call it once per
    plant and PID sample (:mod:`stewart_pin.batch_kernels`).  Inlined (numba IR), so
    that :func:`advance` compiles to the code it had with this block written in place.
    """
    row_ref = block // pid_every
    for i in range(6):
        e = ref[row_ref, i] - dl[i]
        if block > 0:
            pid[4, i] += 0.5 * (e + pid[5, i]) * period
        pid[5, i] = e
        ff = 0.0
        if mode > 0:
            ff = feedforward_current_1(
                mode,
                dl[i],
                state[24 + i],
                state[30 + i],
                state[42],
                ff_table[row_ref],
                i,
                ck,
            )
        pid[6, i] = ff
        u, pid[0, i], pid[1, i] = pid_update_1(
            e,
            pid[2, i],
            pid[0, i],
            pid[1, i],
            gains[0, i],
            gains[1, i],
            gains[2, i],
            period,
            tau,
            limit,
            ff,
        )
        pid[2, i] = e
        pid[3, i] = u


@njit(cache=True, error_model="numpy")
def _rk4(x, h, lanes, g, o, tmp, nl, simd):
    """One RK4 step of ``h`` for the plants with ``lanes[j]`` (the others untouched), the
    spools' stops applied; clears ``lanes[j]`` where the step went non-finite (that
    plant's state is left as it was).  By chunk ``c`` of ``nl`` plants: ``x[c]`` the
    states (43 · nl, plant-minor), ``g[c]`` the right-hand side's input, ``o[c, s]`` its
    output at stage ``s``; ``tmp`` (43,) scratch.  Chunks without a stepping plant are
    skipped."""
    n_q = N_STATE * nl
    for c in range(g.shape[0]):
        j0 = c * nl
        stepping = False
        for jj in range(nl):
            stepping = stepping or lanes[j0 + jj]
        if not stepping:
            continue
        gc, xc = g[c], x[c]
        # k1 = f(x), k2 = f(x + h/2 k1), k3 = f(x + h/2 k2), k4 = f(x + h k3)
        for stage in range(4):
            if stage == 0:
                for q in range(n_q):
                    gc[GX * nl + q] = xc[q]
            else:
                w = h if stage == 3 else 0.5 * h
                kp = o[c, stage - 1]
                for q in range(n_q):
                    gc[GX * nl + q] = xc[q] + w * kp[OD * nl + q]
            if simd:
                rhs_batch(gc, o[c, stage])
            else:
                _rhs_one(gc, o[c, stage], True)
        k1, k2, k3, k4 = o[c, 0], o[c, 1], o[c, 2], o[c, 3]
        for jj in range(nl):
            if not lanes[j0 + jj]:
                continue
            ok = OK * nl + jj
            finite = k1[ok] * k2[ok] * k3[ok] * k4[ok] > 0.0
            for a in range(N_STATE):
                i = (OD + a) * nl + jj
                tmp[a] = xc[a * nl + jj] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
                if not math.isfinite(tmp[a]):
                    finite = False
            if not finite:
                lanes[j0 + jj] = False
                continue
            for a in range(N_STATE):
                xc[a * nl + jj] = tmp[a]
            par = _lane_params(gc, GP * nl + jj, nl)
            for i in range(6):  # the spools' mechanical stops (inelastic)
                xc[(12 + i) * nl + jj], xc[(18 + i) * nl + jj] = spool_stop_1(
                    xc[(12 + i) * nl + jj], xc[(18 + i) * nl + jj], par
                )


@njit(cache=True, error_model="numpy")
def advance_plants(
    states, pids, gains, refs, block0s, active, clock, plans, legs_share, plants, diag, status,
    done, dl, recording, simd,
):  # fmt: skip
    """Advance a batch of plants ``clock[0]`` blocks of ``n_sub`` RK4 steps of ``dt``,
    sampling each plant's controller: the one stepping kernel of every entry point.

    ``clock`` = (n_blocks, pid_every, mech_every, n_sub, dt, period, tau, limit, refine,
    near_m, fail_m), shared by the plants; ``plans`` = (modes (N,), ff_tables
    (N, K', 7, 6), cks (N, P)) the controllers (:class:`stewart_pin.controllers.ControlPlan`);
    ``legs_share`` = (m_extra (N, 6, 6), h_extra (N, 6), lps (N, P')) the legs' share of the
    dynamics and their packed parameters; ``plants`` = (pk (N, P), base and plat
    (N, 6, 3), leg0 (N, 6), pp (N, 7)); ``recording`` = (rec_every, out_states, out_currents)
    for plant 0 (empty arrays: nothing recorded).  The other arguments carry a leading
    plant axis as in :func:`advance`; plants with ``active[j]`` false are skipped.

    With ``mech_every`` > 0 the legs' share is refreshed in place
    (:func:`stewart_pin.leg_kernels.leg_dynamics_into`) at every block that is a multiple
    of it, and a plant stops after the mechanics period (or the call's last block) in
    which its deepest end-stop penetration ``diag[j, 0]`` exceeded ``fail_m``; with 0
    the share is held.  ``simd`` steps the plants ``NL`` at a time through
    :func:`rhs_batch` (isothermal air only), else one at a time.  Writes each plant's
    status (``STATUS_*``), its completed substeps and its ΔL (m) after the call into
    ``status[j]``, ``done[j]``, ``dl[j]``; returns the rows recorded.
    """
    n_blocks, pid_every, mech_every, n_sub, dt, period, tau, limit, refine, near_m, fail_m = clock
    modes, ff_tables, cks = plans
    m_extra, h_extra, lps = legs_share
    pk, base, plat, leg0, pp = plants
    rec_every, out_states, out_currents = recording
    n = states.shape[0]
    nl = NL if simd else 1
    chunks = (n + nl - 1) // nl
    npad = chunks * nl
    # the plant-minor inputs and outputs of the right-hand side, parameters filled once;
    # padding lanes copy plant 0 (computed, never committed)
    g = np.zeros((chunks, G_ROWS * nl))
    o = np.zeros((chunks, 4, O_ROWS * nl))  # its outputs at the four stages
    x = np.empty((chunks, N_STATE * nl))  # the states, chunk by chunk, plant-minor
    live = np.zeros(npad, np.bool_)
    for jp in range(npad):
        j = jp if jp < n else 0
        gc, jj = g[jp // nl], jp % nl
        _put_plant(gc, jj, nl, pk[j], base[j], plat[j], leg0[j], pp[j])
        _put_legs(gc, jj, nl, m_extra[j], h_extra[j])
        live[jp] = jp < n and active[j]
        for a in range(N_STATE):
            x[jp // nl, a * nl + jj] = states[j, a]
    tmp = np.empty(N_STATE)
    fine = np.zeros(npad, np.bool_)
    lanes = np.zeros(npad, np.bool_)
    dlb = np.empty((n, 6))  # ΔL of each plant's current pose (m)
    for j in range(n):
        if live[j]:
            status[j] = STATUS_OK
            done[j] = 0
            legs_into(states[j], base[j], plat[j], leg0[j], dlb[j])
    row = 0
    for b in range(n_blocks):
        any_fine = False
        for j in range(n):
            if not live[j]:
                continue
            for a in range(N_STATE):
                states[j, a] = x[j // nl, a * nl + j % nl]
            block = block0s[j] + b
            if mech_every > 0 and block % mech_every == 0:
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
                _put_legs(g[j // nl], j % nl, nl, m_extra[j], h_extra[j])
            # the controller, from the legs' lengths at the block's start (dlb: the pose
            # does not change between a substep's end and the next block's start)
            if block % pid_every == 0:
                sample_controller(
                    states[j], pids[j], gains[j], refs[j], block, pid_every, period, tau,
                    limit, modes[j], ff_tables[j], cks[j], dlb[j],
                )  # fmt: skip
            for i in range(6):
                g[j // nl, (GC + i) * nl + j % nl] = pids[j, 3, i]
            # a block that starts with a piston near a stop takes finer steps
            fine[j] = False
            if refine > 1 and n_sub > 0:
                for i in range(6):
                    if dlb[j, i] < near_m or dlb[j, i] > pk[j, P_STROKE] - near_m:
                        fine[j] = True
                any_fine = any_fine or fine[j]
        for s in range(n_sub):
            for j in range(npad):
                lanes[j] = live[j] and not fine[j]
            _rk4(x, dt, lanes, g, o, tmp, nl, simd)
            for j in range(n):
                if live[j] and not fine[j] and not lanes[j]:
                    status[j] = STATUS_NON_FINITE
                    live[j] = False
            if any_fine:
                for _r in range(refine):
                    for j in range(npad):
                        lanes[j] = live[j] and fine[j]
                    _rk4(x, dt / refine, lanes, g, o, tmp, nl, simd)
                    for j in range(n):
                        if live[j] and fine[j] and not lanes[j]:
                            status[j] = STATUS_NON_FINITE
                            live[j] = False
            for j in range(n):  # the end stops tracked after every substep
                if not live[j]:
                    continue
                done[j] += 1
                for a in range(6):  # the pose is all legs_into reads
                    states[j, a] = x[j // nl, a * nl + j % nl]
                legs_into(states[j], base[j], plat[j], leg0[j], dlb[j])
                step = (block0s[j] + b) * n_sub + s + 1  # global substep number
                for i in range(6):
                    pen = max(-dlb[j, i], dlb[j, i] - pk[j, P_STROKE])
                    if pen > diag[j, 0]:
                        diag[j, 0] = pen
                        diag[j, 1] = i
                    if pen > diag[j, 3] and diag[j, 2] < 0:
                        diag[j, 2] = step
                if j == 0 and step % rec_every == 0 and row < out_states.shape[0]:
                    for a in range(N_STATE):
                        out_states[row, a] = x[0, a * nl]
                    for i in range(6):
                        out_currents[row, i] = pids[0, 3, i]
                    row += 1
        for j in range(n):  # after each mechanics period: the end-stop failure check
            if not live[j] or mech_every <= 0:
                continue
            if ((block0s[j] + b + 1) % mech_every == 0 or b == n_blocks - 1) and diag[
                j, 0
            ] > fail_m:
                status[j] = STATUS_END_STOP
                live[j] = False
    for j in range(n):
        if not active[j]:
            continue
        for a in range(N_STATE):
            states[j, a] = x[j // nl, a * nl + j % nl]
        legs_into(states[j], base[j], plat[j], leg0[j], dl[j])
    return row


@njit(cache=True)
def advance(
    state, pid, gains, ref, block0, n_blocks, pid_every, n_sub, dt, period, tau, limit, mode,
    ff_table, ck, m_extra, h_extra, pk, base, plat, leg0, pp, rec_every, out_states,
    out_currents, diag, refine=1, near_m=0.0,
):  # fmt: skip
    """Advance ``n_blocks`` blocks of ``n_sub`` RK4 steps of ``dt``, sampling the controller.

    Blocks are numbered globally from ``block0``; the controller samples at the start of
    every block whose number is a multiple of ``pid_every``, against ``ref[number //
    pid_every]`` (desired ΔL, m) and holds its current over the PID period ``period``.
    ``mode`` is the controller (0 pid, 1 pid+ff, 2 pid+ff+load, :mod:`stewart_pin.controllers`):
    above 0 a feedforward current from the measured piston positions and pressures, the
    row ``ff_table[number // pid_every]`` of the reference side and the controller's
    packed model ``ck`` is added to the PID's before the ±``limit`` saturation.
    ``pid`` (7, 6) rows, updated in place: integral (m·s), derivative term (mA), previous
    error (m), current (mA), trapezoid error integral (m·s), last sampled error (m),
    feedforward current (mA).
    ``gains`` (3, 6) = kp, ki, kd.  The legs' share ``m_extra`` (6, 6), ``h_extra`` (6,)
    is held.  Every ``rec_every`` global substeps the state and the
    current are written to the next row of ``out_states`` / ``out_currents``.
    ``diag`` (4,) tracks the end stops after every substep, in place: [0] the deepest
    penetration so far (m), [1] its cylinder (0..5), [2] the global substep of the first
    penetration beyond ``diag[3]`` (−1 while none).
    A block that starts with a piston within ``near_m`` of an end stop (ΔL < near_m or
    ΔL > stroke − near_m) splits each of its substeps into ``refine`` RK4 steps of
    ``dt / refine`` (the stiff stop is where a coarse step loses accuracy first); the
    bookkeeping (end-stop tracking, recording, the returned count) stays per substep.
    Returns (completed substeps, recorded rows); fewer substeps than ``n_blocks * n_sub``
    means the state became non-finite (it is left at the last finite state).
    """
    done = np.zeros(1, np.int64)
    rows = advance_plants(
        state[None, :], pid[None, :, :], gains[None, :, :], ref[None, :, :],
        np.array([block0]), np.ones(1, np.bool_),
        (n_blocks, pid_every, 0, n_sub, dt, period, tau, limit, refine, near_m, np.inf),
        (np.array([mode]), ff_table[None, :, :, :], ck[None, :]),
        (m_extra[None, :, :], h_extra[None, :], np.zeros((1, 1))),
        (pk[None, :], base[None, :, :], plat[None, :, :], leg0[None, :], pp[None, :]),
        diag[None, :], np.zeros(1, np.int64), done, np.empty((1, 6)),
        (rec_every, out_states, out_currents), False,
    )  # fmt: skip
    return done[0], rows


@njit(cache=True)
def advance_many(
    states, pids, gains, refs, block0s, active, n_blocks, pid_every, n_sub, dt, period, tau,
    limit, modes, ff_tables, cks, m_extra, h_extra, pk, base, plat, leg0, pp, diag, done, dl,
    refine=1, near_m=0.0,
):  # fmt: skip
    """:func:`advance` for a batch of plants in one compiled call (nothing recorded).

    The controllers' plans come batched too: ``modes`` (N,), ``ff_tables`` (N, K', 7, 6)
    and ``cks`` (N, P) (:class:`stewart_pin.controllers.ControlPlan`).

    Every argument of :func:`advance` that belongs to a plant gets a leading batch axis
    (``states`` (N, 43), ``pids`` (N, 7, 6), ``gains`` (N, 3, 6), ``refs`` (N, K, 6),
    ``block0s`` (N,), ``m_extra`` (N, 6, 6), ``h_extra`` (N, 6), ``pk`` (N, P), ``base``
    and ``plat`` (N, 6, 3), ``leg0`` (N, 6), ``pp`` (N, 7), ``diag`` (N, 4)); the clocks
    are shared. Plants with ``active[j]`` false are skipped. Writes each plant's completed
    substeps into ``done[j]`` and its ΔL after the call into ``dl[j]`` (m).
    """
    n = states.shape[0]
    advance_plants(
        states, pids, gains, refs, block0s, active,
        (n_blocks, pid_every, 0, n_sub, dt, period, tau, limit, refine, near_m, np.inf),
        (modes, ff_tables, cks), (m_extra, h_extra, np.zeros((n, 1))),
        (pk, base, plat, leg0, pp), diag, np.zeros(n, np.int64), done, dl,
        (1, np.empty((0, N_STATE)), np.empty((0, 6))), False,
    )  # fmt: skip
