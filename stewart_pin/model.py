"""Closed-chain rigid-body dynamics of the Stewart platform in Pinocchio.

The open tree of :mod:`stewart_pin.urdf` (base, six legs of universal joint + piston,
platform as a free flyer) is loaded with Pinocchio and its six platform hinges are closed
by 3D point constraints (a spherical joint each).  The tree has nq = 25, nv = 24; the 18
constraint rows leave the platform's 6 degrees of freedom.

Coordinates
-----------
pose, twist
    As in :mod:`stewart_pin.kinematics`: pose ``(x, y, z, φ, γ, θ)``; twist ``(v, ω)`` of
    the platform origin, both in the base frame.  ``twist_dot = (a, α)`` is the
    derivative of the twist: ``a = ẗ`` the acceleration of the platform origin and ``α``
    the angular acceleration, base frame.
q, v (Pinocchio)
    Per leg ``(q_hooke_1, q_hooke_2, ΔL)`` then the platform free flyer
    ``(t, quaternion xyzw)``.  Pinocchio's free-flyer velocity is in the platform's
    LOCAL frame: ``(Rᵀ v, Rᵀ ω)``; its acceleration is the time derivative of that.

Reduced dynamics
----------------
The legs are rebuilt from the platform pose in closed form (:meth:`StewartModel.configuration`),
which satisfies every closure exactly.  With ``v = G(pose) · twist`` (G: 24 × 6 from the
closed-form leg kinematics, its columns span the null space of the constraint Jacobian)
and the bias acceleration ``a₀ = Ġ · twist`` (the joint accelerations for zero
``twist_dot``), the constrained equations ``M_full a + nle = τ + Jcᵀ λ`` projected on
G give

    ``M · twist_dot + h = J_legᵀ F``,   ``M = Gᵀ M_full G``,   ``h = Gᵀ (rnea(q, v, a₀) − τ_friction)``,

because ``Gᵀ Jcᵀ = 0`` and ``Gᵀ S = J_legᵀ`` (S selects the six piston rates).  This is
exact (no approximation of the legs' inertia); the tests hold it against Pinocchio's
``constraintDynamics``.

Friction
--------
Hooke-joint viscous friction with the paper's coefficient C_u (Table 1, read as
N·m·s/rad): at each base universal joint a torque ``−C_u q̇`` on both joint rates, and at
each platform hinge the paper's ``f = C_u (W − ω)`` on the platform (W the leg's angular
velocity, ω the platform's), with ``−f`` on the leg.  It only dissipates energy.

Errors
------
Malformed input (shape, NaN, infinity) raises :class:`ModelError`; a pose at which a leg
has zero length or a universal joint is at its singularity raises it too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numba import njit
from numpy.typing import ArrayLike

from stewart_pin.params import Geometry, Inertia
from stewart_pin.urdf import build_urdf

__all__ = [
    "ModelError",
    "StewartModel",
    "shared_model",
    "ForwardDynamicsResult",
    "InverseDynamicsResult",
    "GRAVITY_MPS2",
]

GRAVITY_MPS2 = 9.81
"""Standard gravity used by Pinocchio's default model (−z), m/s²."""


class ModelError(ValueError):
    """Input to the dynamics model is malformed or the pose is singular for the tree."""


def _vector(value: ArrayLike, name: str, size: int = 6) -> np.ndarray:
    """``value`` as a contiguous float vector of shape (size,), all finite (contiguous so
    that the compiled kernel is not specialised again for strided views)."""
    try:
        arr = np.ascontiguousarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{name} must be {size} numbers; got {value!r}") from exc
    if arr.shape != (size,):
        raise ModelError(f"{name} must have shape ({size},); got {arr.shape}")
    if not np.isfinite(arr).all():
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise ModelError(f"{name} has a non-finite value {float(arr[bad])!r} at index {bad}")
    return arr


_OK = 0
_ZERO_LENGTH = 1
_HOOKE_SINGULAR = 2


@njit(cache=True)
def _closed_form(
    pose: np.ndarray,
    twist: np.ndarray,
    base_hinges: np.ndarray,
    hooke_frames: np.ndarray,
    leg0: np.ndarray,
    platform_hinges: np.ndarray,
    c_u: float,
) -> tuple:
    """Closed-form state of the tree at a platform pose and twist (one compiled kernel).

    Returns ``(status, leg, q, g, v, a0, tau_f, rot)``: status ``_OK`` or the failure and the
    leg (0..5) that caused it; q (25) the configuration; g (24, 6) the velocity map
    ``v = g · twist`` and v itself; a0 (24) the bias acceleration ``ġ · twist`` (joint accelerations for
    ``twist_dot = 0``); tau_f (24) the generalised Hooke-joint friction forces at
    ``v = g · twist``; rot the platform rotation.

    Per leg, with hinge ``p = t + R B``, ``s = p − A``, ``ℓ = ‖s‖``, ``u = s/ℓ`` and
    ``d = R0ᵀ u`` in the universal-joint frame R0: q₁ = atan2(−d_y, d_z), q₂ = asin d_x,
    ΔL = ℓ − ‖L0‖.  Each joint rate is ``w · ṗ`` for a world vector w, so its row of g is
    ``[w, r × w]`` (r = R B): ``w = u`` for the piston, ``R0 (0, −d_z, d_y)/(n ℓ)`` for q₁
    and ``(R0 x̂ − d_x u)/(√n ℓ)`` for q₂ (n = d_y² + d_z²).  The bias acceleration
    differentiates q₁, q₂, ℓ once more along a motion of constant twist (hinge
    acceleration ω × (ω × r)).  Pinocchio's free flyer: v = (Rᵀ ṫ, Rᵀ ω), and
    a₀ = (Rᵀṫ × Rᵀω, 0) since its acceleration is d/dt of that local velocity.
    """
    q = np.empty(25)
    g = np.zeros((24, 6))
    a0 = np.zeros(24)
    tau = np.zeros(24)
    rot = np.empty((3, 3))
    phi, gam, the = pose[3], pose[4], pose[5]
    cf, sf = np.cos(phi), np.sin(phi)
    cg, sg = np.cos(gam), np.sin(gam)
    ct, st = np.cos(the), np.sin(the)
    rot[0, 0] = ct * cg
    rot[0, 1] = ct * sg * sf - st * cf
    rot[0, 2] = ct * sg * cf + st * sf
    rot[1, 0] = st * cg
    rot[1, 1] = st * sg * sf + ct * cf
    rot[1, 2] = st * sg * cf - ct * sf
    rot[2, 0] = -sg
    rot[2, 1] = cg * sf
    rot[2, 2] = cg * cf
    # quaternion (x, y, z, w) of Rz(θ) Ry(γ) Rx(φ) = qz ⊗ qy ⊗ qx
    ca, sa = np.cos(phi / 2), np.sin(phi / 2)
    cb, sb = np.cos(gam / 2), np.sin(gam / 2)
    cc, sc = np.cos(the / 2), np.sin(the / 2)
    q[18:21] = pose[:3]
    q[21] = cc * cb * sa - sc * sb * ca
    q[22] = cc * sb * ca + sc * cb * sa
    q[23] = sc * cb * ca - cc * sb * sa
    q[24] = cc * cb * ca + sc * sb * sa

    lin = twist[:3]
    omega = twist[3:]
    r = np.empty(3)
    u = np.empty(3)
    d = np.empty(3)
    w1 = np.empty(3)
    w2 = np.empty(3)
    wxr = np.empty(3)
    pdot = np.empty(3)
    pdd = np.empty(3)
    udot = np.empty(3)
    uddot = np.empty(3)
    dd = np.empty(3)
    ddd = np.empty(3)
    axis2 = np.empty(3)
    f = np.empty(3)
    fsum = np.zeros(3)
    for i in range(6):
        for k in range(3):
            r[k] = (
                rot[k, 0] * platform_hinges[i, 0]
                + rot[k, 1] * platform_hinges[i, 1]
                + rot[k, 2] * platform_hinges[i, 2]
            )
        ell = 0.0
        for k in range(3):
            u[k] = r[k] + pose[k] - base_hinges[i, k]
            ell += u[k] * u[k]
        ell = np.sqrt(ell)
        if not ell > 1e-9:
            return _ZERO_LENGTH, i, q, g, a0, a0, tau, rot
        for k in range(3):
            u[k] /= ell
        frame = hooke_frames[i]
        for k in range(3):
            d[k] = frame[0, k] * u[0] + frame[1, k] * u[1] + frame[2, k] * u[2]
        n = d[1] * d[1] + d[2] * d[2]
        if not n > 1e-12:
            return _HOOKE_SINGULAR, i, q, g, a0, a0, tau, rot
        c = np.sqrt(n)
        q1 = np.arctan2(-d[1], d[2])
        q[3 * i] = q1
        q[3 * i + 1] = np.arcsin(min(max(d[0], -1.0), 1.0))
        q[3 * i + 2] = ell - leg0[i]
        for k in range(3):
            w1[k] = (frame[k, 2] * d[1] - frame[k, 1] * d[2]) / (n * ell)
            w2[k] = (frame[k, 0] - u[k] * d[0]) / (c * ell)
        for j in range(3):
            w = w1 if j == 0 else (w2 if j == 1 else u)
            row = 3 * i + j
            g[row, 0] = w[0]
            g[row, 1] = w[1]
            g[row, 2] = w[2]
            g[row, 3] = r[1] * w[2] - r[2] * w[1]
            g[row, 4] = r[2] * w[0] - r[0] * w[2]
            g[row, 5] = r[0] * w[1] - r[1] * w[0]

        wxr[0] = omega[1] * r[2] - omega[2] * r[1]
        wxr[1] = omega[2] * r[0] - omega[0] * r[2]
        wxr[2] = omega[0] * r[1] - omega[1] * r[0]
        pdd[0] = omega[1] * wxr[2] - omega[2] * wxr[1]
        pdd[1] = omega[2] * wxr[0] - omega[0] * wxr[2]
        pdd[2] = omega[0] * wxr[1] - omega[1] * wxr[0]
        ldot = 0.0
        for k in range(3):
            pdot[k] = lin[k] + wxr[k]
            ldot += u[k] * pdot[k]
        lddot = 0.0
        udot2 = 0.0
        for k in range(3):
            udot[k] = (pdot[k] - u[k] * ldot) / ell
            lddot += u[k] * pdd[k]
            udot2 += udot[k] * udot[k]
        lddot += ell * udot2  # ℓ̈ = u·p̈ + ℓ ‖u̇‖²
        for k in range(3):
            uddot[k] = (pdd[k] - 2.0 * udot[k] * ldot - u[k] * lddot) / ell
        for k in range(3):
            dd[k] = frame[0, k] * udot[0] + frame[1, k] * udot[1] + frame[2, k] * udot[2]
            ddd[k] = frame[0, k] * uddot[0] + frame[1, k] * uddot[1] + frame[2, k] * uddot[2]
        num = d[1] * dd[2] - d[2] * dd[1]
        ndot = 2.0 * (d[1] * dd[1] + d[2] * dd[2])
        a0[3 * i] = (d[1] * ddd[2] - d[2] * ddd[1]) / n - num * ndot / (n * n)
        a0[3 * i + 1] = ddd[0] / c + dd[0] * dd[0] * d[0] / (c * c * c)
        a0[3 * i + 2] = lddot

        if c_u != 0.0:
            q1dot = num / n
            q2dot = dd[0] / c
            cq, sq = np.cos(q1), np.sin(q1)
            a1f = 0.0
            a2f = 0.0
            for k in range(3):
                axis2[k] = frame[k, 1] * cq + frame[k, 2] * sq
                # f_i = C_u (W_i − ω) acts on the platform, −f_i on the leg, with
                # W_i = q̇₁ axis₁ + q̇₂ axis₂ the leg's angular velocity.
                f[k] = c_u * (frame[k, 0] * q1dot + axis2[k] * q2dot - omega[k])
                a1f += frame[k, 0] * f[k]
                a2f += axis2[k] * f[k]
                fsum[k] += f[k]
            tau[3 * i] = -c_u * q1dot - a1f
            tau[3 * i + 1] = -c_u * q2dot - a2f

    vl = np.empty(3)
    wl = np.empty(3)
    for j in range(3):
        for k in range(3):
            g[18 + j, k] = rot[k, j]
            g[21 + j, 3 + k] = rot[k, j]
        vl[j] = rot[0, j] * lin[0] + rot[1, j] * lin[1] + rot[2, j] * lin[2]
        wl[j] = rot[0, j] * omega[0] + rot[1, j] * omega[1] + rot[2, j] * omega[2]
        tau[21 + j] = rot[0, j] * fsum[0] + rot[1, j] * fsum[1] + rot[2, j] * fsum[2]
    a0[18] = vl[1] * wl[2] - vl[2] * wl[1]
    a0[19] = vl[2] * wl[0] - vl[0] * wl[2]
    a0[20] = vl[0] * wl[1] - vl[1] * wl[0]
    v = np.zeros(24)
    for i in range(24):
        for k in range(6):
            v[i] += g[i, k] * twist[k]
    return _OK, -1, q, g, v, a0, tau, rot


@njit(cache=True)
def _twist_dot(rot: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Base-frame (ẗ, ω̇) from the free flyer's local velocity v and its derivative a:
    ẗ = R (a_lin + ω_l × v_l), ω̇ = R a_ang."""
    out = np.empty(6)
    lin = np.empty(3)
    lin[0] = a[18] + v[22] * v[20] - v[23] * v[19]
    lin[1] = a[19] + v[23] * v[18] - v[21] * v[20]
    lin[2] = a[20] + v[21] * v[19] - v[22] * v[18]
    for j in range(3):
        out[j] = rot[j, 0] * lin[0] + rot[j, 1] * lin[1] + rot[j, 2] * lin[2]
        out[3 + j] = rot[j, 0] * a[21] + rot[j, 1] * a[22] + rot[j, 2] * a[23]
    return out


@njit(cache=True)
def _project(m_upper: np.ndarray, g: np.ndarray, rhs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Gᵀ M G, Gᵀ rhs) with M symmetric, given by its upper triangle (as crba fills it)."""
    nv, nt = g.shape
    mg = np.zeros((nv, nt))
    for i in range(nv):
        for j in range(nv):
            mij = m_upper[i, j] if i <= j else m_upper[j, i]
            if mij != 0.0:
                for b in range(nt):
                    mg[i, b] += mij * g[j, b]
    m_red = np.zeros((nt, nt))
    h = np.zeros(nt)
    for i in range(nv):
        for a in range(nt):
            gia = g[i, a]
            if gia != 0.0:
                h[a] += gia * rhs[i]
                for b in range(nt):
                    m_red[a, b] += gia * mg[i, b]
    return m_red, h


@dataclass(frozen=True)
class ForwardDynamicsResult:
    """Constrained forward dynamics at one state (:meth:`StewartModel.forward_dynamics_full`)."""

    twist_dot: np.ndarray
    """(a, α) of the platform origin, base frame, m/s² and rad/s²."""
    a: np.ndarray
    """Joint accelerations of the whole tree (nv,), Pinocchio's convention."""
    leg_accelerations_mps2: np.ndarray
    """Piston accelerations ΔL̈ (6,), m/s²."""
    hinge_forces_n: np.ndarray
    """(6, 3): force each leg exerts on the platform at its hinge, base frame, N."""


@dataclass(frozen=True)
class InverseDynamicsResult:
    """Constrained inverse dynamics at one state (:meth:`StewartModel.inverse_dynamics_full`)."""

    leg_forces_n: np.ndarray
    """Actuator forces F (6,), N (> 0 pushes the platform away from the base)."""
    hinge_forces_n: np.ndarray
    """(6, 3): force each leg exerts on the platform at its hinge (the spherical joints'
    reaction forces), base frame, N."""
    a: np.ndarray
    """The consistent joint accelerations of the whole tree used (nv,)."""


class StewartModel:
    """Pinocchio model of the Stewart platform with its six loops closed.

    Parameters
    ----------
    geometry, inertia
        Platform geometry and inertial properties; Table 1 and the documented defaults
        of :mod:`stewart_pin.params` by default.
    baumgarte_kp, baumgarte_kd
        Baumgarte stabilisation gains of the loop closures for ``constraintDynamics``
        (1/s², 1/s).  Zero by default: configurations built from poses are exact.

    Attributes
    ----------
    model, data
        Pinocchio model and data of the open tree (from :func:`stewart_pin.urdf.build_urdf`).
    cms, cds
        ``StdVec_RigidConstraintModel`` / ``StdVec_RigidConstraintData`` of the six
        platform hinges (CONTACT_3D, LOCAL frame of the rod; point 1 the rod tip, point 2
        the platform anchor).
    visual_model, collision_model
        Pinocchio GeometryModels of the URDF's visual and collision geometry.
    urdf
        The URDF text the model was built from.
    """

    def __init__(
        self,
        geometry: Geometry | None = None,
        inertia: Inertia | None = None,
        baumgarte_kp: float = 0.0,
        baumgarte_kd: float = 0.0,
    ):
        self.geometry = Geometry() if geometry is None else geometry
        self.inertia = Inertia() if inertia is None else inertia
        self._baumgarte = (float(baumgarte_kp), float(baumgarte_kd))
        self.urdf = build_urdf(self.geometry, self.inertia)
        self.model = pin.buildModelFromXML(self.urdf)
        self.data = self.model.createData()
        self.visual_model = pin.buildGeomFromUrdfString(
            self.model, self.urdf, pin.GeometryType.VISUAL
        )
        self.collision_model = pin.buildGeomFromUrdfString(
            self.model, self.urdf, pin.GeometryType.COLLISION
        )

        m = self.model
        if (m.nq, m.nv) != (25, 24):
            raise ModelError(f"the URDF gave nq = {m.nq}, nv = {m.nv}; expected 25, 24")
        hooke_1 = [m.getJointId(f"leg{i}_hooke_1") for i in range(1, 7)]
        hooke_2 = [m.getJointId(f"leg{i}_hooke_2") for i in range(1, 7)]
        piston = [m.getJointId(f"leg{i}_piston") for i in range(1, 7)]
        self.hooke_1_joint_ids = hooke_1
        self.hooke_2_joint_ids = hooke_2
        self.piston_joint_ids = piston
        self.platform_joint_id = m.getJointId("platform_free")

        self.iq_hooke_1 = np.array([m.idx_qs[j] for j in hooke_1])
        self.iq_hooke_2 = np.array([m.idx_qs[j] for j in hooke_2])
        self.iq_piston = np.array([m.idx_qs[j] for j in piston])
        self.iv_hooke_1 = np.array([m.idx_vs[j] for j in hooke_1])
        self.iv_hooke_2 = np.array([m.idx_vs[j] for j in hooke_2])
        self.iv_piston = np.array([m.idx_vs[j] for j in piston])
        iq0, iv0 = m.idx_qs[self.platform_joint_id], m.idx_vs[self.platform_joint_id]
        self.iq_platform = np.arange(iq0, iq0 + 7)
        self.iv_platform = np.arange(iv0, iv0 + 6)
        layout = np.stack([self.iq_hooke_1, self.iq_hooke_2, self.iq_piston], axis=1).ravel()
        layout_v = np.stack([self.iv_hooke_1, self.iv_hooke_2, self.iv_piston], axis=1).ravel()
        # The compiled closed form relies on this layout: leg i's joints at 3i, 3i+1, 3i+2.
        if not (
            np.array_equal(layout, np.arange(18))
            and np.array_equal(layout_v, np.arange(18))
            and (iq0, iv0) == (18, 18)
        ):
            raise ModelError(
                "unexpected joint order in the URDF model: six legs of three joints, then the platform"
            )

        # Leg data as Pinocchio parsed it, so that closures hold to machine precision.
        self._base_hinges = np.array([m.jointPlacements[j].translation for j in hooke_1])
        self._hooke_frames = np.array([m.jointPlacements[j].rotation for j in hooke_1])
        self._leg0 = np.array([m.jointPlacements[j].translation[2] for j in piston])
        self._platform_hinges = self.geometry.platform_hinges_m.copy()
        self._friction = float(self.geometry.hooke_viscous_friction)

        self.cms = pin.StdVec_RigidConstraintModel()
        for i, j in enumerate(piston):
            cm = pin.RigidConstraintModel(
                pin.ContactType.CONTACT_3D,
                m,
                j,
                pin.SE3.Identity(),
                self.platform_joint_id,
                pin.SE3(np.eye(3), self._platform_hinges[i]),
                pin.ReferenceFrame.LOCAL,
            )
            cm.name = f"leg{i + 1}_platform_hinge"
            cm.setBaumgarteCorrectorParameters(
                pin.BaumgarteCorrectorParameters(float(baumgarte_kp), float(baumgarte_kd))
            )
            self.cms.append(cm)
        self.cds = pin.StdVec_RigidConstraintData()
        for cm in self.cms:
            self.cds.append(cm.createData())
        pin.initConstraintDynamics(m, self.data, self.cms, self.cds)
        # mu = 0 is exact while the constraint Jacobian has full rank (18).
        self.prox_settings = pin.ProximalSettings(1e-12, 1e-12, 0.0, 1)
        self._zero6 = np.zeros(6)
        # [S  Jcᵀ] of the inverse dynamics; S (the piston columns) is constant
        self._id_system = np.zeros((24, 24))
        self._id_system[self.iv_piston, np.arange(6)] = 1.0

    # ------------------------------------------------------------------ kinematics

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle and deep-copy by rebuilding from the parameters: Pinocchio's constraint
        models and solver settings are not picklable (the build takes ~15 ms)."""
        return (type(self), (self.geometry, self.inertia, *self._baumgarte))

    def _state(self, pose: ArrayLike, twist: ArrayLike | None = None) -> tuple[np.ndarray, ...]:
        """(q, g, v, a0, tau_f, rot) from the compiled closed form; raises on singular poses."""
        pose = _vector(pose, "pose")
        twist = self._zero6 if twist is None else _vector(twist, "twist")
        status, leg, q, g, v, a0, tau, rot = _closed_form(
            pose,
            twist,
            self._base_hinges,
            self._hooke_frames,
            self._leg0,
            self._platform_hinges,
            self._friction,
        )
        if status == _ZERO_LENGTH:
            raise ModelError(
                f"leg {leg + 1} has zero length at pose {pose}: its direction is undefined"
            )
        if status == _HOOKE_SINGULAR:
            raise ModelError(
                f"leg {leg + 1} is at its universal joint's singularity (90° from its home "
                f"direction) at pose {pose}"
            )
        return q, g, v, a0, tau, rot

    def configuration(self, pose: ArrayLike) -> np.ndarray:
        """Configuration q (nq = 25) of the whole tree at a platform pose, closed form.

        Every loop closure holds to machine precision.  The piston joints hold ΔL, which
        may lie outside [0, stroke] (no clamp; check with ``kinematics.check_stroke``).
        """
        return self._state(pose)[0]

    def velocity_map(self, pose: ArrayLike) -> np.ndarray:
        """G (24 × 6) with ``v = G · twist``; its columns span the constraints' null space."""
        return self._state(pose)[1]

    def velocity(self, pose: ArrayLike, twist: ArrayLike) -> np.ndarray:
        """Tree velocity v (nv = 24) for a platform twist (base frame), closed form."""
        return self._state(pose, twist)[2]

    def bias_acceleration(self, pose: ArrayLike, twist: ArrayLike) -> np.ndarray:
        """a₀ (nv): the tree's joint accelerations when ``twist_dot = 0``."""
        return self._state(pose, twist)[3]

    def acceleration(self, pose: ArrayLike, twist: ArrayLike, twist_dot: ArrayLike) -> np.ndarray:
        """Tree accelerations a (nv) consistent with the closures: ``G · twist_dot + a₀``."""
        _, g, _, a0, _, _ = self._state(pose, twist)
        return g @ _vector(twist_dot, "twist_dot") + a0

    def friction_torque(self, pose: ArrayLike, twist: ArrayLike) -> np.ndarray:
        """Generalised Hooke-joint friction forces τ_friction (nv) at a platform state, N / N·m."""
        return self._state(pose, twist)[4]

    def platform_twist(self, q: ArrayLike, v: ArrayLike) -> np.ndarray:
        """The platform twist (base frame) of tree velocities v at configuration q."""
        q = _vector(q, "q", 25)
        v = _vector(v, "v", 24)
        rot = pin.Quaternion(q[21:]).normalized().toRotationMatrix()
        return np.concatenate([rot @ v[18:21], rot @ v[21:]])

    @staticmethod
    def _twist_dot_from_a(rot: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Base-frame (ẗ, ω̇) from the free flyer's local velocity and its derivative."""
        return _twist_dot(rot, v, a)

    # ------------------------------------------------------------------ dynamics
    def reduced_dynamics(self, pose: ArrayLike, twist: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Closed-chain dynamics in platform coordinates.

        Returns
        -------
        M : numpy.ndarray, shape (6, 6)
            Symmetric positive-definite inertia of the whole mechanism (platform and legs)
            in twist coordinates: ``Gᵀ M_full G``.
        h : numpy.ndarray, shape (6,)
            Gravity, Coriolis/centrifugal and Hooke-friction terms:
            ``Gᵀ (rnea(q, v, a₀) − τ_friction)``, N and N·m.

        such that ``M @ twist_dot + h = kinematics.leg_jacobian(pose).T @ leg_forces_n``.
        """
        q, g, v, a0, tau_f, _ = self._state(pose, twist)
        m_upper = pin.crba(self.model, self.data, q)  # upper triangle only
        rhs = pin.rnea(self.model, self.data, q, v, a0) - tau_f
        return _project(m_upper, g, rhs)

    def _forward(
        self, pose: ArrayLike, twist: ArrayLike, leg_forces_n: ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(a, v, rot): tree accelerations from Pinocchio's ``constraintDynamics``."""
        q, _, v, _, tau_f, rot = self._state(pose, twist)
        tau = tau_f
        tau[2:18:3] += _vector(leg_forces_n, "leg_forces_n")
        a = pin.constraintDynamics(
            self.model, self.data, q, v, tau, self.cms, self.cds, self.prox_settings
        )
        if not np.isfinite(a).all():
            raise ModelError(f"constraintDynamics returned a non-finite acceleration at q = {q}")
        return a, v, rot

    def forward_dynamics_full(
        self, pose: ArrayLike, twist: ArrayLike, leg_forces_n: ArrayLike
    ) -> ForwardDynamicsResult:
        """Constrained forward dynamics by Pinocchio's ``constraintDynamics`` (KKT, mu = 0),
        with the tree's joint accelerations (legs included) and the hinge forces."""
        a, v, rot = self._forward(pose, twist, leg_forces_n)
        hinge = self._hinge_forces(self.data.lambda_c)
        return ForwardDynamicsResult(self._twist_dot_from_a(rot, v, a), a, a[2:18:3].copy(), hinge)

    def forward_dynamics(
        self, pose: ArrayLike, twist: ArrayLike, leg_forces_n: ArrayLike
    ) -> np.ndarray:
        """Platform ``twist_dot = (a, α)`` (base frame) from the six actuator forces (N).

        Gravity, the legs' inertia and the Hooke-joint friction are included; the loops
        are closed by Pinocchio's ``constraintDynamics``.  The tree's joint accelerations
        (legs included) are in :meth:`forward_dynamics_full`.
        """
        a, v, rot = self._forward(pose, twist, leg_forces_n)
        return _twist_dot(rot, v, a)

    def _hinge_forces(self, lam: np.ndarray) -> np.ndarray:
        """Force of each leg on the platform (base frame) from the constraint multipliers.

        With ``M a + nle = τ + Jcᵀ λ`` and Jc the velocity of the rod tip minus that of
        the platform anchor in the rod frame, λ_i (rod frame) acts on the rod and −λ_i on
        the platform.  Needs ``data.oMi`` at the current configuration.
        """
        lam = np.asarray(lam).reshape(6, 3)
        rods = np.array([self.data.oMi[j].rotation for j in self.piston_joint_ids])
        return -np.einsum("ijk,ik->ij", rods, lam)

    def constraint_jacobian(self, q: ArrayLike) -> np.ndarray:
        """Pinocchio's constraint Jacobian Jc (18 × 24) at configuration q."""
        q = _vector(q, "q", 25)
        pin.computeJointJacobians(self.model, self.data, q)
        for cm, cd in zip(self.cms, self.cds, strict=True):
            cm.calc(self.model, self.data, cd)
        return pin.getConstraintsJacobian(self.model, self.data, self.cms, self.cds)

    def inverse_dynamics_full(
        self, pose: ArrayLike, twist: ArrayLike, twist_dot: ArrayLike
    ) -> InverseDynamicsResult:
        """Actuator forces and hinge reaction forces that produce ``twist_dot``.

        Solves ``[S  Jcᵀ] [F; λ] = rnea(q, v, a) − τ_friction`` (24 × 24; S selects the
        piston rates) with the consistent tree acceleration ``a = G · twist_dot + a₀``.
        """
        q, g, v, a0, tau_f, _ = self._state(pose, twist)
        a = g @ _vector(twist_dot, "twist_dot") + a0
        rhs = pin.rnea(self.model, self.data, q, v, a) - tau_f
        system = self._id_system
        system[:, 6:] = self.constraint_jacobian(q).T
        sol = np.linalg.solve(system, rhs)
        return InverseDynamicsResult(sol[:6].copy(), self._hinge_forces(sol[6:]), a)

    def inverse_dynamics(
        self, pose: ArrayLike, twist: ArrayLike, twist_dot: ArrayLike
    ) -> np.ndarray:
        """The six actuator forces F (N) that give the platform ``twist_dot`` at (pose, twist)."""
        return self.inverse_dynamics_full(pose, twist, twist_dot).leg_forces_n

    def energy(self, pose: ArrayLike, twist: ArrayLike) -> tuple[float, float]:
        """(kinetic, potential) energy of the whole mechanism, J (potential 0 at z = 0)."""
        q, _, v, _, _, _ = self._state(pose, twist)
        kinetic = pin.computeKineticEnergy(self.model, self.data, q, v)
        potential = pin.computePotentialEnergy(self.model, self.data, q)
        return float(kinetic), float(potential)


_SHARED: dict[tuple[Geometry, Inertia], StewartModel] = {}


def shared_model(geometry: Geometry | None = None, inertia: Inertia | None = None) -> StewartModel:
    """The process's one :class:`StewartModel` of ``geometry`` and ``inertia`` (defaults:
    Table 1's), built on first use (~15 ms and the numba kernels' load).

    What a :class:`~stewart_pin.simulator.Simulator` built without a ``model`` uses: every
    simulator, env and controller plan of the process on the same platform reads one
    model.  Its methods keep no state between calls (``data`` is scratch space), so
    sharing it within a thread is safe; a thread of its own should build its own
    ``StewartModel``.
    """
    key = (Geometry() if geometry is None else geometry, Inertia() if inertia is None else inertia)
    model = _SHARED.get(key)
    if model is None:
        model = _SHARED[key] = StewartModel(*key)
    return model
