"""Compiled (numba) dynamics of the six legs, in platform coordinates: the legs' share ΔM, Δh.

The simulator's platform equations are ``(M_p + ΔM) twist_dot + (h_p + Δh) = J_legᵀ F``
(:mod:`stewart_pin.sim_kernels`), where ``ΔM, Δh`` are the legs' share of the closed
chain: the inertia and weight of the six barrels, rods and universal-joint crosses, their
Coriolis and centrifugal terms, and the Hooke-joint friction.  Pinocchio computes them as
``Gᵀ M_full G, Gᵀ (rnea − τ_friction)`` minus the rigid platform alone
(:meth:`stewart_pin.model.StewartModel.reduced_dynamics`); this module computes the same
quantities a second, independent way — world-frame Newton–Euler of each leg body with its
velocity written in the platform hinge's velocity ``ṗ`` — in one compiled call with no
Python around it, so that the simulator can refresh them inside its compiled step.
``tests/test_leg_kernels.py`` holds the two against each other at general moving states.

Each leg i (``stewart_pin.urdf``): a universal joint at the base hinge ``A`` (first axis
``x0`` fixed, the universal-joint frame's x axis; second axis the barrel's y axis), a
barrel whose z axis is the leg direction ``u``, and a rod sliding along it to the
platform hinge ``p = t + R B``.  With ``s = p − A``, ``ℓ = ‖s‖``, ``u = s / ℓ``::

    u̇ = (I − u uᵀ) ṗ / ℓ,   ℓ̇ = u · ṗ
    q̇₁ = k · u̇ / c²   (k = x0 × u, c² = 1 − (x0 · u)²; the first joint's rate)
    W = u × u̇ + (x0 · u) q̇₁ u     (the barrel's angular velocity: its spin about u is
                                     what the universal joint imposes)

so every leg body's velocity is linear in ``ṗ = v + ω × r`` (r = R B).  The barrel's and
rod's inertias are symmetric about u (``I = t I₃ + (a − t) u uᵀ`` in the base frame), the
cross's is isotropic.  The leg's generalised inertia at its hinge ``Λ`` (3 × 3) and bias
force ``f`` (3,) follow from Newton–Euler of each body at ``twist_dot = 0`` (hinge
acceleration ``ω × (ω × r)``), and enter the platform equations through ``ṗ = Jp ξ``,
``Jp = [I₃, −[r]×]``: ``ΔM += Jpᵀ Λ Jp``, ``Δh += Jpᵀ f``.

Friction (the paper's C_u, as in :mod:`stewart_pin.model`): a torque ``−C_u q̇`` on both
universal-joint rates and ``f_u = C_u (W − ω)`` on the platform at each hinge (``−f_u`` on
the leg).

Parameters are packed by :func:`packed_legs` (index constants ``L_*``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from stewart_pin.params import Geometry, Inertia

__all__ = [
    "packed_legs",
    "leg_dynamics_into",
    "leg_dynamics",
    "N_LEG_PARAMS",
    "rotation_entries",
    "rotation_entries_trig",
    "leg_vector",
    "hinge_leg",
    "leg_jacobian_row",
]

GRAVITY = 9.81

(
    L_BARREL_MASS,
    L_BARREL_COM,
    L_BARREL_T,
    L_BARREL_A,
    L_ROD_MASS,
    L_ROD_COM,
    L_ROD_T,
    L_ROD_A,
    L_CROSS_I,
    L_FRICTION,
) = range(10)
L_AXES = 10
"""Start of the six first universal-joint axes ``x0`` (6 × 3, base frame) in the packing."""
N_LEG_PARAMS = L_AXES + 18


def packed_legs(geometry: Geometry, inertia: Inertia) -> np.ndarray:
    """The legs' parameters as the float array :func:`leg_dynamics_into` takes."""
    from stewart_pin.urdf import CROSS_INERTIA_KGM2, hooke_frames

    out = np.empty(N_LEG_PARAMS)
    out[L_BARREL_MASS] = inertia.barrel_mass_kg
    out[L_BARREL_COM] = inertia.barrel_com_m
    out[L_BARREL_T], out[L_BARREL_A] = inertia.barrel_inertia_kgm2
    out[L_ROD_MASS] = inertia.rod_mass_kg
    out[L_ROD_COM] = inertia.rod_com_m
    out[L_ROD_T], out[L_ROD_A] = inertia.rod_inertia_kgm2
    out[L_CROSS_I] = CROSS_INERTIA_KGM2
    out[L_FRICTION] = geometry.hooke_viscous_friction
    out[L_AXES:] = hooke_frames(geometry)[:, :, 0].ravel()
    return out


@njit(cache=True, inline="always", error_model="numpy")
def rotation_entries_trig(cf, sf, cg, sg, ct, st):
    """The nine entries (row-major) of R = Rz(θ) Ry(γ) Rx(φ) from the cosines and sines of
    φ, γ, θ: the platform's orientation, for every kernel that needs it."""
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


@njit(cache=True, inline="always", error_model="numpy")
def rotation_entries(phi, gam, the):
    """:func:`rotation_entries_trig` of the angles φ, γ, θ (rad), as scalars (no allocation)."""
    return rotation_entries_trig(
        math.cos(phi), math.sin(phi), math.cos(gam), math.sin(gam), math.cos(the), math.sin(the)
    )


@njit(cache=True, inline="always", error_model="numpy")
def leg_vector(x, y, z, r, px, py, pz, bx, by, bz):
    """One leg at the pose: (arm R p (3), leg s = t + R p − b (3), its length ‖s‖), m.

    ``x, y, z`` the platform origin t, ``r`` the nine entries of R
    (:func:`rotation_entries_trig`), ``p`` the hinge in the platform frame and ``b`` the
    base hinge, in the base frame."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
    ax = r00 * px + r01 * py + r02 * pz
    ay = r10 * px + r11 * py + r12 * pz
    az = r20 * px + r21 * py + r22 * pz
    lx = x + ax - bx
    ly = y + ay - by
    lz = z + az - bz
    return ax, ay, az, lx, ly, lz, math.sqrt(lx * lx + ly * ly + lz * lz)


@njit(cache=True, inline="always", error_model="numpy")
def hinge_leg(x, y, z, r, base, plat, i):
    """:func:`leg_vector` of leg ``i`` from the hinge arrays ``base`` and ``plat`` (6, 3)."""
    return leg_vector(
        x, y, z, r, plat[i, 0], plat[i, 1], plat[i, 2], base[i, 0], base[i, 1], base[i, 2]
    )


@njit(cache=True, inline="always", error_model="numpy")
def leg_jacobian_row(ax, ay, az, lx, ly, lz, length):
    """The leg's row of the Jacobian ΔL̇ = J (v, ω): (u, R p × u), u = s / ‖s‖, from
    :func:`leg_vector`'s arm, leg and length."""
    ux, uy, uz = lx / length, ly / length, lz / length
    return ux, uy, uz, ay * uz - az * uy, az * ux - ax * uz, ax * uy - ay * ux


@njit(cache=True, inline="always", error_model="numpy")
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True)
def leg_dynamics_into(pose, twist, base, plat, lp, m_out, h_out):
    """ΔM (6, 6) and Δh (6,) of the six legs at a platform state, written into the outputs.

    ``pose`` (x, y, z, φ, γ, θ) and ``twist`` (v, ω), base frame; ``base`` and ``plat``
    the hinges (6, 3) in the base and platform frames; ``lp`` from :func:`packed_legs`.
    Returns False if a leg has zero length or a universal joint is at its singularity
    (outputs then undefined).
    """
    rot = rotation_entries(pose[3], pose[4], pose[5])
    vx, vy, vz = twist[0], twist[1], twist[2]
    wx, wy, wz = twist[3], twist[4], twist[5]
    mb, bc, tb, ab = lp[L_BARREL_MASS], lp[L_BARREL_COM], lp[L_BARREL_T], lp[L_BARREL_A]
    mr, rc, tr, ar = lp[L_ROD_MASS], lp[L_ROD_COM], lp[L_ROD_T], lp[L_ROD_A]
    ic, cu = lp[L_CROSS_I], lp[L_FRICTION]
    t_sum, a_sum = tb + tr, ab + ar

    for a in range(6):
        h_out[a] = 0.0
        for b in range(6):
            m_out[a, b] = 0.0
    lam = np.empty((3, 3))
    jw = np.empty((3, 3))  # ∂W/∂ṗ
    jb = np.empty((3, 3))  # ∂(barrel COM velocity)/∂ṗ
    jr = np.empty((3, 3))  # ∂(rod COM velocity)/∂ṗ
    il = np.empty((3, 3))  # barrel + rod rotational inertia, base frame
    tmp = np.empty((3, 3))
    u = np.empty(3)
    j1 = np.empty(3)
    fh = np.empty(3)
    fu_sum = np.zeros(3)
    for i in range(6):
        # hinge, leg direction and the hinge's velocity and bias acceleration
        rx, ry, rz, sx, sy, sz, ell = hinge_leg(pose[0], pose[1], pose[2], rot, base, plat, i)
        if not ell > 1e-9:
            return False
        u[0], u[1], u[2] = sx / ell, sy / ell, sz / ell
        cx, cy, cz = _cross(wx, wy, wz, rx, ry, rz)
        pdx, pdy, pdz = vx + cx, vy + cy, vz + cz  # ṗ = v + ω × r
        qx, qy, qz = _cross(wx, wy, wz, cx, cy, cz)  # p̈₀ = ω × (ω × r)
        ldot = u[0] * pdx + u[1] * pdy + u[2] * pdz
        udx = (pdx - ldot * u[0]) / ell
        udy = (pdy - ldot * u[1]) / ell
        udz = (pdz - ldot * u[2]) / ell
        lddot = u[0] * qx + u[1] * qy + u[2] * qz + ell * (udx * udx + udy * udy + udz * udz)
        uddx = (qx - 2.0 * ldot * udx - lddot * u[0]) / ell
        uddy = (qy - 2.0 * ldot * udy - lddot * u[1]) / ell
        uddz = (qz - 2.0 * ldot * udz - lddot * u[2]) / ell
        # the universal joint: first axis x0, k = x0 × u, c² = 1 − (x0·u)²
        x0x, x0y, x0z = lp[L_AXES + 3 * i], lp[L_AXES + 3 * i + 1], lp[L_AXES + 3 * i + 2]
        dx = x0x * u[0] + x0y * u[1] + x0z * u[2]
        c2 = 1.0 - dx * dx
        if not c2 > 1e-12:
            return False
        kx, ky, kz = _cross(x0x, x0y, x0z, u[0], u[1], u[2])
        ku = kx * udx + ky * udy + kz * udz
        q1d = ku / c2
        dxd = x0x * udx + x0y * udy + x0z * udz
        q1dd = (kx * uddx + ky * uddy + kz * uddz) / c2 + ku * 2.0 * dx * dxd / (c2 * c2)
        sig = dx * q1d  # the barrel's spin about u
        sigd = dxd * q1d + dx * q1dd
        ux_, uy_, uz_ = u[0], u[1], u[2]
        ox, oy, oz = _cross(ux_, uy_, uz_, udx, udy, udz)
        omx, omy, omz = ox + sig * ux_, oy + sig * uy_, oz + sig * uz_  # W
        ex, ey, ez = _cross(ux_, uy_, uz_, uddx, uddy, uddz)
        alx = ex + sigd * ux_ + sig * udx  # Ẇ at twist_dot = 0
        aly = ey + sigd * uy_ + sig * udy
        alz = ez + sigd * uz_ + sig * udz
        # Jacobians with respect to ṗ
        j1[0], j1[1], j1[2] = kx / (ell * c2), ky / (ell * c2), kz / (ell * c2)  # ∂q̇₁/∂ṗ
        for a in range(3):
            for b in range(3):
                proj = (1.0 if a == b else 0.0) - u[a] * u[b]  # (I − u uᵀ)
                jb[a, b] = bc * proj / ell
                jr[a, b] = u[a] * u[b] + (ell - rc) * proj / ell
                il[a, b] = (t_sum if a == b else 0.0) + (a_sum - t_sum) * u[a] * u[b]
                jw[a, b] = dx * u[a] * j1[b]
        # [u]× / ℓ
        jw[0, 1] -= uz_ / ell
        jw[0, 2] += uy_ / ell
        jw[1, 0] += uz_ / ell
        jw[1, 2] -= ux_ / ell
        jw[2, 0] -= uy_ / ell
        jw[2, 1] += ux_ / ell
        # Λ = m_b J_bᵀ J_b + m_r J_rᵀ J_r + J_Wᵀ I_L J_W + i_c j1 j1ᵀ
        for a in range(3):
            for b in range(3):
                v = 0.0
                for k in range(3):
                    v += il[a, k] * jw[k, b]
                tmp[a, b] = v
        for a in range(3):
            for b in range(3):
                v = ic * j1[a] * j1[b]
                for k in range(3):
                    v += mb * jb[k, a] * jb[k, b] + mr * jr[k, a] * jr[k, b] + jw[k, a] * tmp[k, b]
                lam[a, b] = v
        # bias forces at the bodies' centres of mass (gravity −g ẑ)
        fbx, fby, fbz = mb * bc * uddx, mb * bc * uddy, mb * (bc * uddz + GRAVITY)
        el = ell - rc
        frx = mr * (lddot * ux_ + 2.0 * ldot * udx + el * uddx)
        fry = mr * (lddot * uy_ + 2.0 * ldot * udy + el * uddy)
        frz = mr * (lddot * uz_ + 2.0 * ldot * udz + el * uddz + GRAVITY)
        lwx = il[0, 0] * omx + il[0, 1] * omy + il[0, 2] * omz
        lwy = il[1, 0] * omx + il[1, 1] * omy + il[1, 2] * omz
        lwz = il[2, 0] * omx + il[2, 1] * omy + il[2, 2] * omz
        gx, gy, gz = _cross(omx, omy, omz, lwx, lwy, lwz)
        tqx = il[0, 0] * alx + il[0, 1] * aly + il[0, 2] * alz + gx
        tqy = il[1, 0] * alx + il[1, 1] * aly + il[1, 2] * alz + gy
        tqz = il[2, 0] * alx + il[2, 1] * aly + il[2, 2] * alz + gz
        # friction: −C_u q̇ on both joint rates, f_u = C_u (W − ω) on the platform
        fux, fuy, fuz = cu * (omx - wx), cu * (omy - wy), cu * (omz - wz)
        cc = math.sqrt(c2)
        q2d = -(kx * omx + ky * omy + kz * omz) / cc  # q̇₂ = W · a₂, a₂ = −k / c
        # a₂ᵀ J_W as torque-like weights: C_u q̇₂ a₂ + f_u, projected by J_Wᵀ
        twx = fux - cu * q2d * kx / cc + tqx
        twy = fuy - cu * q2d * ky / cc + tqy
        twz = fuz - cu * q2d * kz / cc + tqz
        for a in range(3):
            fh[a] = (
                jb[0, a] * fbx
                + jb[1, a] * fby
                + jb[2, a] * fbz
                + jr[0, a] * frx
                + jr[1, a] * fry
                + jr[2, a] * frz
                + jw[0, a] * twx
                + jw[1, a] * twy
                + jw[2, a] * twz
                + j1[a] * (ic * q1dd + cu * q1d)
            )
        fu_sum[0] += fux
        fu_sum[1] += fuy
        fu_sum[2] += fuz
        # into platform coordinates: Jp = [I, −[r]×]; Jpᵀ f = (f, r × f)
        h_out[0] += fh[0]
        h_out[1] += fh[1]
        h_out[2] += fh[2]
        mx, my, mz = _cross(rx, ry, rz, fh[0], fh[1], fh[2])
        h_out[3] += mx
        h_out[4] += my
        h_out[5] += mz
        # Λ [r]× columns: (Λ [r]×)[:, b] = Λ (e_b × r)... built as B = Λ S with S = −[r]×
        for a in range(3):
            # row a of Λ S where S x = −r × x = x × r
            l0, l1, l2 = lam[a, 0], lam[a, 1], lam[a, 2]
            # S = [[0, rz, −ry], [−rz, 0, rx], [ry, −rx, 0]]
            tmp[a, 0] = -l1 * rz + l2 * ry
            tmp[a, 1] = l0 * rz - l2 * rx
            tmp[a, 2] = -l0 * ry + l1 * rx
        for a in range(3):
            for b in range(3):
                m_out[a, b] += lam[a, b]
                m_out[a, 3 + b] += tmp[a, b]
                m_out[3 + b, a] += tmp[a, b]
        # Sᵀ Λ S = Sᵀ (Λ S)
        for b in range(3):
            t0, t1, t2 = tmp[0, b], tmp[1, b], tmp[2, b]
            m_out[3, 3 + b] += -rz * t1 + ry * t2
            m_out[4, 3 + b] += rz * t0 - rx * t2
            m_out[5, 3 + b] += -ry * t0 + rx * t1
    h_out[3] -= fu_sum[0]
    h_out[4] -= fu_sum[1]
    h_out[5] -= fu_sum[2]
    return True


@njit(cache=True)
def leg_dynamics(pose, twist, base, plat, lp):
    """(ΔM (6, 6), Δh (6,)) of :func:`leg_dynamics_into` (allocating; NaN at a singular pose)."""
    m = np.empty((6, 6))
    h = np.empty(6)
    if not leg_dynamics_into(pose, twist, base, plat, lp, m, h):
        m[:] = np.nan
        h[:] = np.nan
    return m, h
