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
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from stewart_pin.controllers import feedforward_current_1
from stewart_pin.hydraulics import (
    P_STROKE,
    actuator_force,
    actuator_force_1,
    damping_flow_1,
    end_stop_force,
    pressure_rates_1,
    spool_rates_1,
    spool_stop_1,
    supply_pressure_rate,
    valve_flow_1,
    valve_flows,
)
from stewart_pin.pid import pid_update_1

N_STATE = 43
GRAVITY = 9.81


@njit(cache=True, inline="always")
def rotation_entries(phi, gam, the):
    """The nine entries (row-major) of R = Rz(θ) Ry(γ) Rx(φ), as scalars (no allocation)."""
    cf, sf = math.cos(phi), math.sin(phi)
    cg, sg = math.cos(gam), math.sin(gam)
    ct, st = math.cos(the), math.sin(the)
    return rotation_entries_trig(cf, sf, cg, sg, ct, st)


@njit(cache=True, inline="always")
def rotation_entries_trig(cf, sf, cg, sg, ct, st):
    """:func:`rotation_entries` from the cosines and sines of φ, γ, θ (reused by the caller)."""
    return (
        ct * cg,
        ct * sg * sf - st * cf,
        ct * sg * cf + st * sf,
        st * cg,
        st * sg * sf + ct * cf,
        st * sg * cf - ct * sf,
        -sg,
        cg * sf,
        cg * cf,
    )


@njit(cache=True)
def rotation(phi, gam, the):
    """R = Rz(θ) Ry(γ) Rx(φ) as a (3, 3) array."""
    r = np.empty((3, 3))
    (
        r[0, 0],
        r[0, 1],
        r[0, 2],
        r[1, 0],
        r[1, 1],
        r[1, 2],
        r[2, 0],
        r[2, 1],
        r[2, 2],
    ) = rotation_entries(phi, gam, the)
    return r


@njit(cache=True)
def legs(pose, twist, base, plat, leg0):
    """(ΔL (6,), ΔL̇ (6,), J (6, 6)) from the pose and twist, closed form."""
    r = rotation(pose[3], pose[4], pose[5])
    jac = np.empty((6, 6))
    dl = np.empty(6)
    for i in range(6):
        arm = r @ plat[i]
        leg = pose[:3] + arm - base[i]
        length = math.sqrt(leg[0] ** 2 + leg[1] ** 2 + leg[2] ** 2)
        u = leg / length
        dl[i] = length - leg0[i]
        jac[i, 0:3] = u
        jac[i, 3] = arm[1] * u[2] - arm[2] * u[1]
        jac[i, 4] = arm[2] * u[0] - arm[0] * u[2]
        jac[i, 5] = arm[0] * u[1] - arm[1] * u[0]
    return dl, jac @ twist, jac


@njit(cache=True)
def _cross(a, b):
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


@njit(cache=True)
def _skew(c):
    s = np.zeros((3, 3))
    s[0, 1], s[0, 2] = -c[2], c[1]
    s[1, 0], s[1, 2] = c[2], -c[0]
    s[2, 0], s[2, 1] = -c[1], c[0]
    return s


@njit(cache=True)
def platform_dynamics(pose, twist, plat_params):
    """(M_p, h_p) of the rigid platform alone, about its origin, base frame.

    ``plat_params`` = (mass, Ixx, Iyy, Izz, cx, cy, cz): principal inertia about the
    centre of mass and the centre of mass, both in the platform frame.  Newton–Euler::

        m (a + α × c + ω × (ω × c)) = F − m g ẑ ... about the origin:
        M_p = [[m I, −m [c]×], [m [c]×, I_w − m [c]×²]]
        h_p = [m ω×(ω×c) + m g ẑ,  ω × I_w ω + m c × (ω×(ω×c)) + m c × g ẑ]
    """
    m = plat_params[0]
    r = rotation(pose[3], pose[4], pose[5])
    c = r @ plat_params[4:7]
    iw = r @ np.diag(plat_params[1:4]) @ r.T
    sc = _skew(c)
    mm = np.zeros((6, 6))
    for k in range(3):
        mm[k, k] = m
    mm[0:3, 3:6] = -m * sc
    mm[3:6, 0:3] = m * sc
    mm[3:6, 3:6] = iw - m * (sc @ sc)
    w = twist[3:6]
    centripetal = _cross(w, _cross(w, c))
    up = np.array([0.0, 0.0, m * GRAVITY])
    h = np.empty(6)
    h[0:3] = m * centripetal + up
    h[3:6] = _cross(w, iw @ w) + m * _cross(c, centripetal) + _cross(c, up)
    return mm, h


@njit(cache=True)
def _cholesky_solve(a, b):
    """Solve a x = b in place (a symmetric positive definite 6 × 6, overwritten by its
    Cholesky factor with the reciprocals of the diagonal; x in b).  False unless a is
    positive definite (NaN included)."""
    n = 6
    for j in range(n):  # the diagonal holds 1 / L_jj: one division per column
        d = a[j, j]
        for k in range(j):
            d -= a[j, k] * a[j, k]
        if not d > 0.0:
            return False
        inv = 1.0 / math.sqrt(d)
        a[j, j] = inv
        for i in range(j + 1, n):
            v = a[i, j]
            for k in range(j):
                v -= a[i, k] * a[j, k]
            a[i, j] = v * inv
    for i in range(n):
        v = b[i]
        for k in range(i):
            v -= a[i, k] * b[k]
        b[i] = v * a[i, i]
    for i in range(n - 1, -1, -1):
        v = b[i]
        for k in range(i + 1, n):
            v -= a[k, i] * b[k]
        b[i] = v * a[i, i]
    return True


@njit(cache=True)
def rhs_into(
    state, current, m_extra, h_extra, use_platform, pk, base, plat, leg0, pp, out, mm, jac, work
):
    """Time derivative of the 43-state vector written into ``out`` (no allocation).

    ``mm`` (6, 6), ``jac`` (6, 6) and ``work`` (6,) are scratch arrays.  With
    ``use_platform`` the rigid platform's own dynamics are added to ``m_extra, h_extra``;
    without, those are the whole closed-chain ``M, h``.  Returns False if the mass
    matrix is not positive definite.
    """
    x, y, z = state[0], state[1], state[2]
    # the six trigonometric values once, for the rotation and the pose rates
    cf, sf = math.cos(state[3]), math.sin(state[3])
    cg, sg = math.cos(state[4]), math.sin(state[4])
    ct, st = math.cos(state[5]), math.sin(state[5])
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_entries_trig(cf, sf, cg, sg, ct, st)
    for k in range(6):
        work[k] = 0.0
    p_s = state[42]
    draw = 0.0
    for i in range(6):
        bx, by, bz = plat[i, 0], plat[i, 1], plat[i, 2]
        ax = r00 * bx + r01 * by + r02 * bz
        ay = r10 * bx + r11 * by + r12 * bz
        az = r20 * bx + r21 * by + r22 * bz
        lx = x + ax - base[i, 0]
        ly = y + ay - base[i, 1]
        lz = z + az - base[i, 2]
        length = math.sqrt(lx * lx + ly * ly + lz * lz)
        ux, uy, uz = lx / length, ly / length, lz / length
        j3 = ay * uz - az * uy
        j4 = az * ux - ax * uz
        j5 = ax * uy - ay * ux
        jac[i, 0], jac[i, 1], jac[i, 2], jac[i, 3], jac[i, 4], jac[i, 5] = ux, uy, uz, j3, j4, j5
        dl = length - leg0[i]
        v = (
            ux * state[6]
            + uy * state[7]
            + uz * state[8]
            + j3 * state[9]
            + j4 * state[10]
            + j5 * state[11]
        )
        pa, pb, pd = state[24 + i], state[30 + i], state[36 + i]
        force = actuator_force_1(dl, v, pa, pb, pk)
        work[0] += ux * force
        work[1] += uy * force
        work[2] += uz * force
        work[3] += j3 * force
        work[4] += j4 * force
        work[5] += j5 * force
        spool, spool_rate = state[12 + i], state[18 + i]
        qa, qb, qp = valve_flow_1(spool, pa, pb, p_s, pk)
        draw += qp
        qd, dpd = damping_flow_1(pa, pb, pd, pk)
        dpa, dpb = pressure_rates_1(dl, v, pa, pb, qa, qb, qd, pk)
        out[12 + i], out[18 + i] = spool_rates_1(spool, spool_rate, current[i], pk)
        out[24 + i] = dpa
        out[30 + i] = dpb
        out[36 + i] = dpd
    out[42] = supply_pressure_rate(p_s, draw, pk)
    for a in range(6):
        for b in range(6):
            mm[a, b] = m_extra[a, b]
        work[a] -= h_extra[a]
    wx, wy, wz = state[9], state[10], state[11]
    if use_platform:
        m = pp[0]
        # centre of mass c = R c_local, inertia I_w = R diag(I) Rᵀ
        cx = r00 * pp[4] + r01 * pp[5] + r02 * pp[6]
        cy = r10 * pp[4] + r11 * pp[5] + r12 * pp[6]
        cz = r20 * pp[4] + r21 * pp[5] + r22 * pp[6]
        i0, i1, i2 = pp[1], pp[2], pp[3]
        iw00 = r00 * r00 * i0 + r01 * r01 * i1 + r02 * r02 * i2
        iw01 = r00 * r10 * i0 + r01 * r11 * i1 + r02 * r12 * i2
        iw02 = r00 * r20 * i0 + r01 * r21 * i1 + r02 * r22 * i2
        iw11 = r10 * r10 * i0 + r11 * r11 * i1 + r12 * r12 * i2
        iw12 = r10 * r20 * i0 + r11 * r21 * i1 + r12 * r22 * i2
        iw22 = r20 * r20 * i0 + r21 * r21 * i1 + r22 * r22 * i2
        # M_p = [[m I, −m [c]×], [m [c]×, I_w − m [c]×²]];  −[c]×² = |c|² I − c cᵀ
        c2 = cx * cx + cy * cy + cz * cz
        mm[0, 0] += m
        mm[1, 1] += m
        mm[2, 2] += m
        # −m [c]× in the upper right block, m [c]× in the lower left
        mm[0, 4] += m * cz
        mm[0, 5] += -m * cy
        mm[1, 3] += -m * cz
        mm[1, 5] += m * cx
        mm[2, 3] += m * cy
        mm[2, 4] += -m * cx
        mm[4, 0] += m * cz
        mm[5, 0] += -m * cy
        mm[3, 1] += -m * cz
        mm[5, 1] += m * cx
        mm[3, 2] += m * cy
        mm[4, 2] += -m * cx
        mm[3, 3] += iw00 + m * (c2 - cx * cx)
        mm[4, 4] += iw11 + m * (c2 - cy * cy)
        mm[5, 5] += iw22 + m * (c2 - cz * cz)
        mm[3, 4] += iw01 - m * cx * cy
        mm[4, 3] += iw01 - m * cx * cy
        mm[3, 5] += iw02 - m * cx * cz
        mm[5, 3] += iw02 - m * cx * cz
        mm[4, 5] += iw12 - m * cy * cz
        mm[5, 4] += iw12 - m * cy * cz
        # h_p = [m ω×(ω×c) + m g ẑ,  ω × I_w ω + m c × (ω×(ω×c)) + c × m g ẑ]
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
        work[0] -= fx
        work[1] -= fy
        work[2] -= fz
        work[3] -= wy * lwz - wz * lwy + cy * fz - cz * fy
        work[4] -= wz * lwx - wx * lwz + cz * fx - cx * fz
        work[5] -= wx * lwy - wy * lwx + cx * fy - cy * fx
    if not _cholesky_solve(mm, work):
        return False
    for k in range(6):
        out[6 + k] = work[k]
    # pose rates: inverse of ω = E(φ, γ, θ) · (φ̇, γ̇, θ̇)
    out[0], out[1], out[2] = state[6], state[7], state[8]
    phid = (ct * wx + st * wy) / cg
    out[3] = phid
    out[4] = -st * wx + ct * wy
    out[5] = wz + sg * phid
    return True


@njit(cache=True)
def rhs(state, current, m_extra, h_extra, use_platform, pk, base, plat, leg0, plat_params):
    """Time derivative of the 43-state vector (allocating wrapper of :func:`rhs_into`)."""
    out = np.empty(N_STATE)
    ok = rhs_into(
        state,
        current,
        m_extra,
        h_extra,
        use_platform,
        pk,
        base,
        plat,
        leg0,
        plat_params,
        out,
        np.empty((6, 6)),
        np.empty((6, 6)),
        np.empty(6),
    )
    if not ok:
        out[:] = np.nan
    return out


@njit(cache=True, inline="always")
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


@njit(cache=True)
def advance(
    state,
    pid,
    gains,
    ref,
    block0,
    n_blocks,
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
    out_states,
    out_currents,
    diag,
    refine=1,
    near_m=0.0,
):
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
    ``gains`` (3, 6) = kp, ki, kd.  Every ``rec_every`` global substeps the state and the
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
    k1 = np.empty(N_STATE)
    k2 = np.empty(N_STATE)
    k3 = np.empty(N_STATE)
    k4 = np.empty(N_STATE)
    tmp = np.empty(N_STATE)
    mm = np.empty((6, 6))
    jac = np.empty((6, 6))
    work = np.empty(6)
    dl = np.empty(6)
    current = np.empty(6)
    done = 0
    row = 0
    for b in range(n_blocks):
        block = block0 + b
        if block % pid_every == 0:
            legs_into(state, base, plat, leg0, dl)
            sample_controller(
                state, pid, gains, ref, block, pid_every, period, tau, limit, mode, ff_table, ck, dl
            )
        for i in range(6):
            current[i] = pid[3, i]
        reps, h = 1, dt
        if refine > 1 and n_sub > 0:
            legs_into(state, base, plat, leg0, dl)
            for i in range(6):
                if dl[i] < near_m or dl[i] > pk[P_STROKE] - near_m:
                    reps, h = refine, dt / refine
        for _ in range(n_sub):
            for _r in range(reps):
                ok = rhs_into(
                    state,
                    current,
                    m_extra,
                    h_extra,
                    True,
                    pk,
                    base,
                    plat,
                    leg0,
                    pp,
                    k1,
                    mm,
                    jac,
                    work,
                )
                for a in range(N_STATE):
                    tmp[a] = state[a] + 0.5 * h * k1[a]
                ok &= rhs_into(
                    tmp,
                    current,
                    m_extra,
                    h_extra,
                    True,
                    pk,
                    base,
                    plat,
                    leg0,
                    pp,
                    k2,
                    mm,
                    jac,
                    work,
                )
                for a in range(N_STATE):
                    tmp[a] = state[a] + 0.5 * h * k2[a]
                ok &= rhs_into(
                    tmp,
                    current,
                    m_extra,
                    h_extra,
                    True,
                    pk,
                    base,
                    plat,
                    leg0,
                    pp,
                    k3,
                    mm,
                    jac,
                    work,
                )
                for a in range(N_STATE):
                    tmp[a] = state[a] + h * k3[a]
                ok &= rhs_into(
                    tmp,
                    current,
                    m_extra,
                    h_extra,
                    True,
                    pk,
                    base,
                    plat,
                    leg0,
                    pp,
                    k4,
                    mm,
                    jac,
                    work,
                )
                finite = ok
                for a in range(N_STATE):
                    tmp[a] = state[a] + h / 6.0 * (k1[a] + 2.0 * k2[a] + 2.0 * k3[a] + k4[a])
                    if not math.isfinite(tmp[a]):
                        finite = False
                if not finite:
                    return done, row
                for a in range(N_STATE):
                    state[a] = tmp[a]
                for i in range(6):  # the spools' mechanical stops (inelastic)
                    state[12 + i], state[18 + i] = spool_stop_1(state[12 + i], state[18 + i], pk)
            done += 1
            legs_into(state, base, plat, leg0, dl)
            for i in range(6):
                pen = max(-dl[i], dl[i] - pk[P_STROKE])
                if pen > diag[0]:
                    diag[0] = pen
                    diag[1] = i
                if pen > diag[3] and diag[2] < 0:
                    diag[2] = block0 * n_sub + done
            if (block0 * n_sub + done) % rec_every == 0 and row < out_states.shape[0]:
                for a in range(N_STATE):
                    out_states[row, a] = state[a]
                for i in range(6):
                    out_currents[row, i] = current[i]
                row += 1
    return done, row


@njit(cache=True)
def stop_spools(states, pk):
    """Project the spools of states (43,) or (N, 43) onto their stroke, in place."""
    flat = states.reshape(-1, N_STATE)
    for k in range(flat.shape[0]):
        for i in range(6):
            flat[k, 12 + i], flat[k, 18 + i] = spool_stop_1(flat[k, 12 + i], flat[k, 18 + i], pk)


@njit(cache=True)
def legs_into(state, base, plat, leg0, dl):
    """Piston displacements ΔL (m) of the pose in ``state[0:6]``, written into ``dl``."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_entries(state[3], state[4], state[5])
    for i in range(6):
        bx, by, bz = plat[i, 0], plat[i, 1], plat[i, 2]
        lx = state[0] + r00 * bx + r01 * by + r02 * bz - base[i, 0]
        ly = state[1] + r10 * bx + r11 * by + r12 * bz - base[i, 1]
        lz = state[2] + r20 * bx + r21 * by + r22 * bz - base[i, 2]
        dl[i] = math.sqrt(lx * lx + ly * ly + lz * lz) - leg0[i]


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


@njit(cache=True)
def advance_many(
    states,
    pids,
    gains,
    refs,
    block0s,
    active,
    n_blocks,
    pid_every,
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
    pk,
    base,
    plat,
    leg0,
    pp,
    diag,
    done,
    dl,
    refine=1,
    near_m=0.0,
):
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
    no_states = np.empty((0, N_STATE))
    no_currents = np.empty((0, 6))
    for j in range(states.shape[0]):
        if not active[j]:
            continue
        done[j], _ = advance(
            states[j],
            pids[j],
            gains[j],
            refs[j],
            block0s[j],
            n_blocks,
            pid_every,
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
        )
        legs_into(states[j], base[j], plat[j], leg0[j], dl[j])
