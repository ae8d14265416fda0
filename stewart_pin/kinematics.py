"""Closed-form kinematics of the Stewart platform (the paper's Section 2.1).

Conventions
-----------
pose
    ``(x, y, z, φ, γ, θ)``: position of the platform frame origin in the base frame (m;
    ``z`` is the absolute height, ``initial_height_m`` at home) and Euler angles (rad)
    with rotation ``R = Rz(θ) Ry(γ) Rx(φ)``.
twist
    ``(v, ω)``: linear velocity of the platform frame origin and angular velocity of the
    platform, both in the base frame (m/s, rad/s).
legs
    Leg i joins base hinge ``A_i`` to platform hinge ``p_i = t + R B_i``; its length is
    ``ℓ_i = ‖p_i − A_i‖`` and the piston displacement is ``ΔL_i = ℓ_i − ‖L0_i‖``.
    The unit vector ``u_i`` points from the base hinge to the platform hinge.
leg forces
    ``F_i`` > 0 pushes the platform away from the base along ``u_i`` (N).

Every public function validates its input: wrong shapes, NaN or infinite values raise
:class:`KinematicsError`, and an unreachable set of leg lengths raises
:class:`UnreachableError` with the residual.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from stewart_pin.params import Geometry

__all__ = [
    "KinematicsError",
    "UnreachableError",
    "StrokeViolation",
    "StrokeReport",
    "StrokeError",
    "rotation_matrix",
    "euler_rate_matrix",
    "platform_hinges_world",
    "leg_vectors",
    "leg_lengths",
    "inverse_kinematics",
    "leg_jacobian",
    "pose_jacobian",
    "leg_rates",
    "twist_rates",
    "wrench_from_leg_forces",
    "leg_forces_from_wrench",
    "forward_kinematics",
    "ForwardKinematicsResult",
    "mid_stroke_pose",
    "check_stroke",
]

_DEFAULT_GEOMETRY = Geometry()


class KinematicsError(ValueError):
    """Input to a kinematics function is malformed (shape, NaN, infinity)."""


class UnreachableError(KinematicsError):
    """No pose produces the requested leg lengths (forward kinematics did not converge)."""

    def __init__(self, message: str, residual_m: float):
        super().__init__(message)
        self.residual_m = residual_m


def _geometry(geometry: Geometry | None) -> Geometry:
    if geometry is None:
        return _DEFAULT_GEOMETRY
    if not isinstance(geometry, Geometry):
        raise KinematicsError(
            f"geometry = {geometry!r} must be a stewart_pin.params.Geometry or None (Table 1)"
        )
    return geometry


MAX_ABS_INPUT = 1e6
"""Largest magnitude of a pose, twist or leg value (m, rad, m/s, ...): beyond it squares and
norms lose every digit (a pose of 1e200 m gave ΔL = inf)."""


def _as_array(
    value: ArrayLike, name: str, last_dim: int, limit: float = MAX_ABS_INPUT
) -> np.ndarray:
    """``value`` as a float array of shape (last_dim,) or (N, last_dim), all finite."""
    try:
        raw = np.asarray(value)
        if raw.dtype.kind == "c":  # NumPy would drop the imaginary parts with only a warning
            raise KinematicsError(f"{name} must be real numbers; got complex values {value!r}")
        arr = raw.astype(float)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, KinematicsError):
            raise
        raise KinematicsError(f"{name} must be numbers; got {value!r}") from None
    if arr.ndim not in (1, 2) or arr.shape[-1] != last_dim:
        raise KinematicsError(
            f"{name} must have shape ({last_dim},) or (N, {last_dim}); got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise KinematicsError(
            f"{name} has a non-finite value {arr[tuple(bad)]!r} at index {tuple(bad.tolist())}"
        )
    if np.any(np.abs(arr) > limit):
        bad = np.argwhere(np.abs(arr) > limit)[0]
        raise KinematicsError(
            f"{name} has the value {arr[tuple(bad)]!r} at index {tuple(bad.tolist())}, beyond "
            f"the limit ±{limit:g}"
        )
    return arr


def rotation_matrix(angles: ArrayLike) -> np.ndarray:
    """``R = Rz(θ) Ry(γ) Rx(φ)`` for ``angles = (φ, γ, θ)`` (rad); shape (3, 3) or (N, 3, 3)."""
    ang = _as_array(angles, "angles", 3)
    phi, gam, the = ang[..., 0], ang[..., 1], ang[..., 2]
    cf, sf = np.cos(phi), np.sin(phi)
    cg, sg = np.cos(gam), np.sin(gam)
    ct, st = np.cos(the), np.sin(the)
    rot = np.empty(ang.shape[:-1] + (3, 3))
    rot[..., 0, 0] = ct * cg
    rot[..., 0, 1] = ct * sg * sf - st * cf
    rot[..., 0, 2] = ct * sg * cf + st * sf
    rot[..., 1, 0] = st * cg
    rot[..., 1, 1] = st * sg * sf + ct * cf
    rot[..., 1, 2] = st * sg * cf - ct * sf
    rot[..., 2, 0] = -sg
    rot[..., 2, 1] = cg * sf
    rot[..., 2, 2] = cg * cf
    return rot


def euler_rate_matrix(angles: ArrayLike) -> np.ndarray:
    """E with ``ω = E(φ, γ, θ) · (φ̇, γ̇, θ̇)`` (ω in the base frame); shape (3, 3) or (N, 3, 3).

    For ``R = Rz(θ) Ry(γ) Rx(φ)``: ``ω = θ̇ ẑ + γ̇ Rz(θ) ŷ + φ̇ Rz(θ) Ry(γ) x̂``.
    Singular at γ = ±π/2.
    """
    ang = _as_array(angles, "angles", 3)
    gam, the = ang[..., 1], ang[..., 2]
    cg, sg = np.cos(gam), np.sin(gam)
    ct, st = np.cos(the), np.sin(the)
    e = np.zeros(ang.shape[:-1] + (3, 3))
    e[..., 0, 0] = ct * cg
    e[..., 1, 0] = st * cg
    e[..., 2, 0] = -sg
    e[..., 0, 1] = -st
    e[..., 1, 1] = ct
    e[..., 2, 2] = 1.0
    return e


def platform_hinges_world(pose: ArrayLike, geometry: Geometry | None = None) -> np.ndarray:
    """Platform hinge points ``p_i = t + R B_i`` in the base frame, shape (6, 3) or (N, 6, 3), m."""
    g = _geometry(geometry)
    p = _as_array(pose, "pose", 6)
    rot = rotation_matrix(p[..., 3:])
    return p[..., None, :3] + np.einsum("...jk,ik->...ij", rot, g.platform_hinges_m)


def leg_vectors(pose: ArrayLike, geometry: Geometry | None = None) -> np.ndarray:
    """Leg vectors ``p_i − A_i`` from base hinge to platform hinge, shape (6, 3) or (N, 6, 3), m."""
    g = _geometry(geometry)
    return platform_hinges_world(pose, g) - g.base_hinges_m


def leg_lengths(pose: ArrayLike, geometry: Geometry | None = None) -> np.ndarray:
    """Hinge-to-hinge leg lengths ``ℓ_i``, shape (6,) or (N, 6), m."""
    return np.linalg.norm(leg_vectors(pose, geometry), axis=-1)


def inverse_kinematics(pose: ArrayLike, geometry: Geometry | None = None) -> np.ndarray:
    """Piston displacements ``ΔL_i = ‖L_i‖ − ‖L0_i‖`` for a pose, m.

    Parameters
    ----------
    pose : array_like, shape (6,) or (N, 6)
        ``(x, y, z, φ, γ, θ)`` in m and rad (see module docstring); a time series of
        N poses is evaluated vectorised.
    geometry : Geometry, optional
        Platform geometry; the paper's Table 1 by default.

    Returns
    -------
    numpy.ndarray, shape (6,) or (N, 6)
        The six piston displacements in metres.  No stroke check is made here: see
        :func:`check_stroke`.
    """
    g = _geometry(geometry)
    return leg_lengths(pose, g) - g.initial_leg_lengths_m


def leg_jacobian(pose: ArrayLike, geometry: Geometry | None = None) -> np.ndarray:
    """J with ``ΔL̇ = J(pose) · twist``, twist = (v, ω) in the base frame; shape (6, 6) or (N, 6, 6).

    Row i is ``[u_iᵀ, (R B_i × u_i)ᵀ]``.  Its transpose maps leg forces to the platform
    wrench about the platform frame origin (:func:`wrench_from_leg_forces`).
    """
    g = _geometry(geometry)
    p = _as_array(pose, "pose", 6)
    rot = rotation_matrix(p[..., 3:])
    arm = np.einsum("...jk,ik->...ij", rot, g.platform_hinges_m)  # R B_i
    legs = p[..., None, :3] + arm - g.base_hinges_m
    unit = legs / np.linalg.norm(legs, axis=-1, keepdims=True)
    return np.concatenate([unit, np.cross(arm, unit)], axis=-1)


def pose_jacobian(pose: ArrayLike, geometry: Geometry | None = None) -> np.ndarray:
    """∂ΔL/∂pose: J with ``ΔL̇ = J · (ẋ, ẏ, ż, φ̇, γ̇, θ̇)``; shape (6, 6) or (N, 6, 6)."""
    p = _as_array(pose, "pose", 6)
    jac = leg_jacobian(p, geometry)
    out = jac.copy()
    out[..., 3:] = jac[..., 3:] @ euler_rate_matrix(p[..., 3:])
    return out


def leg_rates(pose: ArrayLike, twist: ArrayLike, geometry: Geometry | None = None) -> np.ndarray:
    """Piston velocities ``ΔL̇ = J(pose) · twist`` (m/s), shape (6,) or (N, 6)."""
    tw = _as_array(twist, "twist", 6)
    jac = leg_jacobian(pose, geometry)
    return np.einsum("...ij,...j->...i", jac, tw)


def twist_rates(
    pose: ArrayLike, pose_rate: ArrayLike, pose_acceleration: ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """(twist, twist_dot) of the platform from the pose and its first two time derivatives.

    ``twist = (ṫ, ω)`` with ``ω = E(φ, γ, θ) · (φ̇, γ̇, θ̇)`` and ``twist_dot = (ẗ, ω̇)`` with
    ``ω̇ = E · (φ̈, γ̈, θ̈) + Ė · (φ̇, γ̇, θ̇)``; shapes (6,) or (N, 6), base frame, m/s and
    rad/s (and their rates).
    """
    p = _as_array(pose, "pose", 6)
    dp = _as_array(pose_rate, "pose_rate", 6)
    ddp = _as_array(pose_acceleration, "pose_acceleration", 6)
    e = euler_rate_matrix(p[..., 3:])
    gam, the = p[..., 4], p[..., 5]
    gd, td = dp[..., 4], dp[..., 5]
    cg, sg, ct, st = np.cos(gam), np.sin(gam), np.cos(the), np.sin(the)
    e_dot = np.zeros_like(e)
    e_dot[..., 0, 0] = -st * td * cg - ct * sg * gd
    e_dot[..., 1, 0] = ct * td * cg - st * sg * gd
    e_dot[..., 2, 0] = -cg * gd
    e_dot[..., 0, 1] = -ct * td
    e_dot[..., 1, 1] = -st * td
    twist = np.concatenate([dp[..., :3], np.einsum("...ij,...j->...i", e, dp[..., 3:])], axis=-1)
    twist_dot = np.concatenate(
        [
            ddp[..., :3],
            np.einsum("...ij,...j->...i", e, ddp[..., 3:])
            + np.einsum("...ij,...j->...i", e_dot, dp[..., 3:]),
        ],
        axis=-1,
    )
    return twist, twist_dot


def wrench_from_leg_forces(
    pose: ArrayLike, leg_forces_n: ArrayLike, geometry: Geometry | None = None
) -> np.ndarray:
    """Wrench (force N, moment N·m about the platform origin, base frame) of six leg forces."""
    f = _as_array(leg_forces_n, "leg_forces_n", 6, limit=1e12)
    jac = leg_jacobian(pose, geometry)
    return np.einsum("...ji,...j->...i", jac, f)


def leg_forces_from_wrench(
    pose: ArrayLike, wrench: ArrayLike, geometry: Geometry | None = None
) -> np.ndarray:
    """Leg forces (N) whose wrench about the platform origin equals ``wrench``: solves ``Jᵀ F = w``."""
    w = _as_array(wrench, "wrench", 6, limit=1e12)
    jac = leg_jacobian(pose, geometry)
    cond = np.linalg.cond(jac)
    if np.any(cond > 1e10):
        raise KinematicsError(
            f"leg Jacobian is singular at this pose (condition number {np.max(cond):.3g} > 1e10)"
        )
    return np.linalg.solve(np.swapaxes(jac, -1, -2), w[..., None])[..., 0]


@dataclass(frozen=True)
class ForwardKinematicsResult:
    """Outcome of :func:`forward_kinematics`."""

    pose: np.ndarray
    """The pose (x, y, z, φ, γ, θ) found, m and rad."""
    iterations: int
    """Newton iterations taken."""
    residual_m: float
    """max |ΔL(pose) − ΔL_target| at the returned pose, m."""
    converged: bool
    """Whether ``residual_m`` reached the tolerance."""


def mid_stroke_pose(geometry: Geometry | None = None) -> np.ndarray:
    """The level, centred pose with every ΔL = stroke/2 (z_mid = 1.066420 m for Table 1).

    Closed form: each leg satisfies ``‖(B_i − A_i)_xy‖² + z² = (‖L0‖ + stroke/2)²``.
    """
    g = _geometry(geometry)
    horiz = np.linalg.norm((g.platform_hinges_m - g.base_hinges_m)[:, :2], axis=1)
    target = g.initial_leg_lengths_m + g.stroke_m / 2
    z = np.sqrt(target**2 - horiz**2)
    return np.array([0.0, 0.0, float(np.mean(z)), 0.0, 0.0, 0.0])


MAX_FK_ITERATIONS = 10_000
"""Most Newton iterations of :func:`forward_kinematics`: it converges quadratically, in
a handful from mid stroke (3 for a zero ΔL), so more only delay the UnreachableError of a target no pose has."""


def _is_real(x: object) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def forward_kinematics(
    delta_l_m: ArrayLike,
    geometry: Geometry | None = None,
    initial_pose: ArrayLike | None = None,
    tol_m: float = 1e-12,
    max_iterations: int = 50,
) -> ForwardKinematicsResult:
    """The pose whose piston displacements are ``delta_l_m``, by Newton's method.

    Uses the analytic :func:`pose_jacobian`; starts from ``initial_pose`` or the
    mid-stroke pose.  Raises :class:`UnreachableError` (with the residual) when no
    pose produces the leg lengths, and :class:`KinematicsError` for malformed input.
    """
    g = _geometry(geometry)
    target = _as_array(delta_l_m, "delta_l_m", 6)
    if target.ndim != 1:
        raise KinematicsError(f"delta_l_m must have shape (6,); got {target.shape}")
    if not (_is_real(tol_m) and np.isfinite(tol_m) and tol_m > 0):
        raise KinematicsError(f"tol_m = {tol_m!r} must be a finite number > 0 (m)")
    if (
        isinstance(max_iterations, bool)
        or not isinstance(max_iterations, numbers.Integral)
        or not 1 <= max_iterations <= MAX_FK_ITERATIONS
    ):
        raise KinematicsError(
            f"max_iterations = {max_iterations!r} must be an integer in [1, {MAX_FK_ITERATIONS}]"
        )
    lengths = target + g.initial_leg_lengths_m
    if np.any(lengths <= 0):
        i = int(np.argmin(lengths))
        raise UnreachableError(
            f"leg {i + 1} would have length {lengths[i]:.6g} m (ΔL = {target[i]:.6g} m "
            f"below -‖L0‖ = {-g.initial_leg_lengths_m[i]:.6g} m)",
            residual_m=float(-lengths[i]),
        )
    pose = (
        mid_stroke_pose(g)
        if initial_pose is None
        else _as_array(initial_pose, "initial_pose", 6).copy()
    )
    if pose.ndim != 1:
        raise KinematicsError(f"initial_pose must have shape (6,); got {pose.shape}")
    if not pose[2] > 0:
        raise KinematicsError(
            f"initial_pose z = {pose[2]!r} m must be > 0: the platform is above the base "
            "(from below it Newton finds the mirror pose under the base)"
        )
    residual = np.inf
    best = (np.inf, pose.copy())
    for iteration in range(1, max_iterations + 1):
        err = inverse_kinematics(pose, g) - target
        residual = float(np.max(np.abs(err)))
        if residual < best[0]:
            best = (residual, pose.copy())
        if residual <= tol_m and pose[2] > 0:
            return ForwardKinematicsResult(pose, iteration - 1, residual, True)
        if residual <= tol_m:  # the mirror image of a pose through the base plane
            break
        jac = pose_jacobian(pose, g)
        try:
            step = np.linalg.solve(jac, err)
        except np.linalg.LinAlgError:
            break
        # Damp large steps: Newton from far away can jump across a singularity.
        norm = np.max(np.abs(step))
        if norm > 0.2:
            step *= 0.2 / norm
        pose = pose - step
        if not np.all(np.isfinite(pose)):
            break
    raise UnreachableError(
        f"no pose reaches ΔL = {np.array2string(target, precision=6)} m: Newton stopped after "
        f"{max_iterations} iterations with residual {best[0]:.3g} m (tolerance {tol_m:.1g} m)",
        residual_m=best[0],
    )


@dataclass(frozen=True)
class StrokeViolation:
    """One cylinder leaving the stroke [0, stroke_m]."""

    cylinder: int
    """Cylinder number, 1..6."""
    worst_excess_m: float
    """Largest distance outside the stroke, m (> 0)."""
    side: str
    """``"below 0"`` or ``"above stroke"`` for the worst excess."""
    first_time_s: float | None
    """Time of the first sample outside the stroke (None without a time axis)."""
    first_index: int
    """Index of the first sample outside the stroke."""

    def describe(self) -> str:
        when = (
            f"t = {self.first_time_s:.3f} s"
            if self.first_time_s is not None
            else f"sample {self.first_index}"
        )
        return (
            f"cylinder {self.cylinder} leaves the stroke {self.side} by up to "
            f"{self.worst_excess_m * 1e3:.3f} mm, first at {when}"
        )


@dataclass(frozen=True)
class StrokeReport:
    """Result of :func:`check_stroke`: empty ``violations`` means the trajectory fits."""

    stroke_m: float
    min_m: np.ndarray
    """Per-cylinder minimum ΔL, m."""
    max_m: np.ndarray
    """Per-cylinder maximum ΔL, m."""
    violations: tuple[StrokeViolation, ...]

    @property
    def ok(self) -> bool:
        return not self.violations

    def describe(self) -> str:
        if self.ok:
            return f"all six cylinders stay within [0, {self.stroke_m}] m"
        return "; ".join(v.describe() for v in self.violations)

    def raise_if_violated(self) -> None:
        if not self.ok:
            raise StrokeError(self)


class StrokeError(ValueError):
    """A trajectory leaves the cylinder stroke; ``report`` says which cylinder, by how much, when."""

    def __init__(self, report: StrokeReport):
        super().__init__(report.describe())
        self.report = report


def check_stroke(
    delta_l_m: ArrayLike,
    geometry: Geometry | None = None,
    time_s: ArrayLike | None = None,
    margin_m: float = 0.0,
) -> StrokeReport:
    """Check displacements (shape (6,) or (N, 6), m) against [margin, stroke − margin].

    Returns a :class:`StrokeReport` naming each cylinder that leaves the stroke, by how
    much, and when (``time_s``, shape (N,), gives times; otherwise sample indices).
    """
    g = _geometry(geometry)
    d = np.atleast_2d(_as_array(delta_l_m, "delta_l_m", 6))
    t = None
    if time_s is not None:
        t = np.asarray(time_s, dtype=float).reshape(-1)
        if t.shape[0] != d.shape[0]:
            raise KinematicsError(f"time_s has {t.shape[0]} samples but delta_l_m has {d.shape[0]}")
    lo, hi = margin_m, g.stroke_m - margin_m
    below = lo - d
    above = d - hi
    violations = []
    for i in range(6):
        outside = (below[:, i] > 0) | (above[:, i] > 0)
        if not outside.any():
            continue
        first = int(np.argmax(outside))
        worst_below, worst_above = below[:, i].max(), above[:, i].max()
        side, worst = (
            ("below 0", worst_below)
            if worst_below >= worst_above
            else ("above stroke", worst_above)
        )
        violations.append(
            StrokeViolation(
                i + 1, float(worst), side, None if t is None else float(t[first]), first
            )
        )
    return StrokeReport(g.stroke_m, d.min(axis=0), d.max(axis=0), tuple(violations))
