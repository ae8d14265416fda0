"""Controllers: what turns the reference and the rig's measurements into six valve currents.

A controller runs at every PID sample of the simulator (``SimulatorConfig.pid_period_s``)
inside the compiled agent step.  It sees what a real rig measures — piston positions,
both chamber pressures and the supply pressure of each valve — and the reference, never
the simulator's hidden states (spool positions, the damping networks' states).  The
ladder, each rung a :class:`Controller` of that name:

``pid``
    The paper's fixed-gain PID per cylinder (``stewart_pin.pid``); the agent schedules
    its gains.
``pid+ff``
    PID plus a *flow feedforward*: the reference piston velocity ``v_r`` (from the
    reference pose and its derivatives through the leg Jacobian) is the flow
    ``Q_A = A_A v_r`` into the piston side and ``Q_B = −A_B v_r`` into the annulus,
    turned into a spool opening by inverting the valve's flow law with the measured
    pressure drops across its metering edges (:func:`spool_for_demand`).
``pid+ff+load``
    Plus the *load*: the closed chain's inverse dynamics along the reference (Pinocchio,
    leg masses and Hooke friction included, :meth:`StewartModel.reduced_dynamics`) plus
    the seal friction at ``v_r`` give the hydraulic force ``F_r = p_A A_A − p_B A_B``
    each cylinder must produce; its rate ``Ḟ_r`` needs compression flow, and the
    pressures it takes cost leakage (piston seal, damping network, rod seal).  Those
    pressures and leakages come from the controller's own model of each cylinder driven
    along the reference (:func:`reference_hydraulics`), computed once per trajectory.

Feedforward law
---------------
One spool opening ``x`` sets both metering edges: per spool direction the valve's flows
are affine in ``x`` at the measured pressures (turbulent metering flow ∝ x plus the
edges' null leakage), with different edges for the two directions.  The cylinder's force obeys (:mod:`stewart_pin.hydraulics`)::

    Ḟ = w_A (Q_A − A_A v − L − C_e p_A) − w_B (Q_B + A_B v + L − C_e p_B),
    w_A = A_A β_e(p_A) / V_A(y),  w_B = A_B β_e(p_B) / V_B(y),  L = C_i (p_A − p_B) + Q_d

so the opening that gives the force rate ``Ḟ_r`` at ``v = v_r`` solves the one linear
equation ``w_A Q_A(x) − w_B Q_B(x) = D`` with the *demand*
``D = Ḟ_r + w_A (A_A v_r + L_r + C_e p_A,r) + w_B (A_B v_r + L_r − C_e p_B,r)`` (``w`` at
the measured position and pressures, ``L_r, p_r`` the reference model's); ``pid+ff`` is the same
inversion of the motion flows alone (``Ḟ_r = 0``, no leakage): the flow that moves the
piston at ``v_r`` without changing its force.  A demand above what the valve passes at
null opens the spool towards P→A, below it towards P→B, each with that direction's
metering edges, so the inverse is continuous through the null and exact for any law affine in ``x`` per direction (round
trip: ``tests/test_controllers.py``).  The leakage is the reference model's, not the
measured pressures': feeding the measured damping-network flow forward cancels the
damping it is there for, and the platform's ~20 Hz modes go unstable.

Spool lag: the 80 Hz spool is a second-order lag, ``x/x_c = ω²/(s² + 2ζωs + ω²)``, close
to a delay of ``2ζ/ω`` (2.8 ms) at the reference's frequencies, and the zero-order hold of
the PID sample adds half a period.  The reference side of the feedforward is therefore
evaluated ``2ζ/ω + T/2`` ahead (``lag_compensation``); the measured pressures are used
as they are.

Preview
-------
The reference is known in advance, so the feedforward may look ahead of it
(``Controller.preview_s``).  The paper's sines start at full slope: the piston velocity
steps at the motion start, which no plant follows (it needs an infinite acceleration),
and the feedforward of a step arrives as a step of flow that the spool, the oil columns
and the platform's modes take ~25 ms to turn into motion.  With preview the
feedforward inverts a *shaped* reference instead (``preview_mode``):

``"window"`` (default)
    the reference smoothed by a zero-phase triangular window of half-width ``preview_s``
    (:class:`PreviewReference`): it reaches ``preview_s`` ahead, so the pistons start
    moving ``preview_s`` before a velocity step and are up to speed ``preview_s`` after
    it, along an S-curve whose acceleration is continuous.  A window of zero mean keeps
    linear pieces of the reference as they are and costs a smooth one almost nothing
    (a sine's amplitude falls by ``(ωw)²/12``: 3·10⁻⁵ for the paper's case 2 at 12 ms),
    so away from the steps the feedforward is that of the reference itself.  The price is a lead at the step:
    a ramp of slope ``Δv`` smoothed by the window lies ``Δv w/6`` above the ramp at the
    step, the error the shaped start trades for the ~25 ms lag, and it falls on both
    sides of the step (before it the pistons move while the reference holds).  The
    window must stay within the valve's headroom: its acceleration ``Δv/w`` and the force
    rate ``∝ 1/w²`` need spool opening on top of the motion flow.
``"shift"``
    the reference evaluated ``preview_s`` further ahead (on top of the spool-lag lead):
    a pure time advance, which leads the whole run, not only the step.

``preview_s="auto"`` (the default of ``pid+ff+load+preview``) picks the narrowest window,
a whole number of PID periods ``T`` from ``max(2 ms, 2 T)`` to 50 ms, for which the reference model of
``pid+ff+load`` stays off the spool's stop around every velocity step of the reference
(:meth:`Controller.auto_preview_s`; no step: no preview).  PID keeps the reference itself:
preview shapes only what is fed forward, and every error is measured against the
reference.  A window is a whole number of PID periods: the reference model integrates the
force rate sampled at the PID clock, and the window's three kinks (where the jerk jumps)
then fall at one phase of that clock, so their sampling errors cancel (at other widths
the reference model's force is left ~1 kN off for good, and its leakage with it).

The controller's model of the plant (``actuator``, ``inertia``) is a parameter set of its
own, the plant's by default, so model mismatch can be studied
(``scripts/model_mismatch.py``).  The current is ``x · i_rated`` of that model; the sum of
feedforward and PID is saturated at the valve's rated current (±40 mA), the PID's
anti-windup acting on the sum.
"""

from __future__ import annotations

import collections
import dataclasses
import hashlib
import json
import math
import pickle
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from stewart_pin.hydraulics import (
    P_AREA_A,
    P_AREA_B,
    P_CE,
    P_CI,
    P_IRATED,
    P_SUPPLY,
    P_XSTOP,
    ActuatorParams,
    chamber_volumes_1,
    damping_flow_1,
    effective_bulk_modulus,
    friction_force,
    pressure_rates_1,
    rest_state,
    valve_flow_1,
)
from stewart_pin.params import Geometry, Inertia, ParameterError

if TYPE_CHECKING:
    from stewart_pin.model import StewartModel
    from stewart_pin.simulator import SimulatorConfig
    from stewart_pin.trajectories import Trajectory

__all__ = [
    "CONTROLLER_NAMES",
    "Controller",
    "ControllerError",
    "ControlPlan",
    "controller_from_dict",
    "controller_from_file",
    "PreviewReference",
    "feedforward_current_1",
    "reference_signals",
    "spool_for_demand",
    "spool_for_flows",
]

CONTROLLER_NAMES = ("pid", "pid+ff", "pid+ff+load", "pid+ff+load+preview")
"""The controller ladder, in order (see the module docstring)."""
_MODES = {"pid": 0, "pid+ff": 1, "pid+ff+load": 2, "pid+ff+load+preview": 2}
_DEFAULT_PREVIEW: dict[str, float | str] = {"pid+ff+load+preview": "auto"}
PREVIEW_MODES = ("window", "shift")
"""How a feedforward previews the reference (see the module docstring)."""
PREVIEW_MAX_S = 0.5
"""Longest preview accepted, s: a wider window smooths the motion itself, not its steps."""
PREVIEW_AUTO_MAX_S = 0.05
"""Widest window the automatic choice tries, s."""

SPOOL_UNREACHABLE = 1e3
"""Opening returned when no opening in that direction delivers the demand (the valve's
gain for it is zero or reversed, e.g. a chamber above the supply): the current then
saturates at the rated current."""

# rows of the reference table the kernel reads (ControlPlan.table[k, row, cylinder])
ROW_VELOCITY, ROW_FORCE, ROW_FORCE_RATE, ROW_LEAK, ROW_PA, ROW_PB, ROW_SPOOL = range(7)
N_ROWS = 7


class ControllerError(ParameterError):
    """A controller is misconfigured (unknown name, a model for another rig, bad value)."""


# ---------------------------------------------------------------- compiled kernels
@njit(cache=True)
def spool_for_demand(
    demand: float, w_a: float, w_b: float, pa: float, pb: float, ps: float, pk: np.ndarray
) -> float:
    """Spool opening x with ``w_a Q_A(x) − w_b Q_B(x) = demand`` under the valve law.

    ``Q_A, Q_B`` are :func:`stewart_pin.hydraulics.valve_flow_1` at the measured chamber
    pressures ``pa, pb`` and supply ``ps`` (Pa), the valve's null leakage included;
    ``w_a, w_b`` > 0 weigh the two chambers.  Per spool direction the law is affine in x
    (the metering edges' turbulent flow ∝ x plus the edges' laminar leakage), so with
    ``f(x) = w_a Q_A(x) − w_b Q_B(x)`` the opening is ``x = (demand − f(0)) / g`` with
    ``g = f(1) − f(0)`` towards P→A when ``demand ≥ f(0)`` and ``g = f(0) − f(−1)``
    otherwise.  Returns ±:data:`SPOOL_UNREACHABLE` when that direction's gain is not
    positive (no opening delivers the demand).  Openings beyond the spool's stroke are
    returned as they are: the current's saturation bounds them.
    """
    qa0, qb0, _ = valve_flow_1(0.0, pa, pb, ps, pk)
    f0 = w_a * qa0 - w_b * qb0
    rest = demand - f0
    if rest >= 0.0:
        qa, qb, _ = valve_flow_1(1.0, pa, pb, ps, pk)
        gain = w_a * qa - w_b * qb - f0
        if gain > 0.0:
            return rest / gain
        return SPOOL_UNREACHABLE if rest > 0.0 else 0.0
    qa, qb, _ = valve_flow_1(-1.0, pa, pb, ps, pk)
    gain = f0 - (w_a * qa - w_b * qb)
    if gain > 0.0:
        return rest / gain
    return -SPOOL_UNREACHABLE


@njit(cache=True)
def spool_for_flows(
    q_a: float,
    q_b: float,
    pa: float,
    pb: float,
    ps: float,
    pk: np.ndarray,
    w_a: float = 1.0,
    w_b: float = 1.0,
) -> float:
    """The opening that delivers the flows ``q_a`` into chamber A and ``q_b`` into B (m³/s),
    in the weighted sense of :func:`spool_for_demand` (exact when the two are a pair the
    valve can deliver, e.g. ``valve_flow_1(x, ...)`` itself)."""
    return spool_for_demand(w_a * q_a - w_b * q_b, w_a, w_b, pa, pb, ps, pk)


@njit(cache=True, inline="always")
def feedforward_demand_1(
    mode: int,
    y: float,
    pa: float,
    pb: float,
    v_ref: float,
    force_rate_ref: float,
    leak_ref: float,
    pa_ref: float,
    pb_ref: float,
    ck: np.ndarray,
) -> tuple[float, float, float]:
    """The demand D (N/s) of :func:`spool_for_demand` and the weights (w_A, w_B) (N/m³)
    of one cylinder at position ``y`` (m) and chamber pressures ``pa, pb`` (Pa, for the
    oil's stiffness) for the reference velocity ``v_ref`` (m/s), and under ``mode`` 2 the
    force rate ``force_rate_ref`` (N/s), the leakage A → B ``leak_ref`` (m³/s) and the
    chamber pressures ``pa_ref, pb_ref`` (Pa, for the external leakage) along the reference.

    ``w = A β_e(p) / V``: the force each chamber's net inflow makes per unit volume.
    """
    a_a, a_b = ck[P_AREA_A], ck[P_AREA_B]
    va, vb = chamber_volumes_1(y, ck)
    w_a = a_a * effective_bulk_modulus(pa, ck) / va
    w_b = a_b * effective_bulk_modulus(pb, ck) / vb
    demand = (w_a * a_a + w_b * a_b) * v_ref
    if mode >= 2:
        demand += force_rate_ref
        demand += w_a * (leak_ref + ck[P_CE] * pa_ref) + w_b * (leak_ref - ck[P_CE] * pb_ref)
    return demand, w_a, w_b


@njit(cache=True)
def feedforward_current_1(
    mode: int, y: float, pa: float, pb: float, ps: float, row: np.ndarray, i: int, ck: np.ndarray
) -> float:
    """Feedforward current (mA) of cylinder ``i`` at one PID sample.

    ``mode`` 1 (``pid+ff``) or 2 (``pid+ff+load``); ``y`` the measured piston position (m),
    ``pa, pb, ps`` the measured pressures (Pa), ``row`` the (N_ROWS, 6) reference-table row
    of the sample (:class:`ControlPlan`), ``ck`` the controller's packed model
    (:meth:`ActuatorParams.packed`).  The measured pressures set the valve's gain and
    null leakage and the oil's stiffness; the cylinder's leakage is the reference
    model's (compensating the measured one would cancel the damping of the leakage
    paths, the damping network's above all).
    """
    demand, w_a, w_b = feedforward_demand_1(
        mode,
        y,
        pa,
        pb,
        row[ROW_VELOCITY, i],
        row[ROW_FORCE_RATE, i],
        row[ROW_LEAK, i],
        row[ROW_PA, i],
        row[ROW_PB, i],
        ck,
    )
    return spool_for_demand(demand, w_a, w_b, pa, pb, ps, ck) * ck[P_IRATED]


@njit(cache=True)
def _reference_rates(
    y: float, v: float, fdot: float, pa: float, pb: float, pd: float, ps: float, ck: np.ndarray
) -> tuple[float, float, float, float, float]:
    """(ṗ_A, ṗ_B, ṗ_d, x, leak) of the reference model of one cylinder."""
    dp = pa - pb
    qd, dpd = damping_flow_1(pa, pb, pd, ck)
    leak = ck[P_CI] * dp + qd
    demand, w_a, w_b = feedforward_demand_1(2, y, pa, pb, v, fdot, leak, pa, pb, ck)
    x = spool_for_demand(demand, w_a, w_b, pa, pb, ps, ck)
    x = min(max(x, -ck[P_XSTOP]), ck[P_XSTOP])
    qa, qb, _ = valve_flow_1(x, pa, pb, ps, ck)
    dpa, dpb = pressure_rates_1(y, v, pa, pb, qa, qb, qd, ck)
    return dpa, dpb, dpd, x, leak


@njit(cache=True)
def reference_hydraulics(
    t: np.ndarray,
    y: np.ndarray,
    v: np.ndarray,
    fdot: np.ndarray,
    pa0: np.ndarray,
    pb0: np.ndarray,
    ck: np.ndarray,
    n_sub: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The controller's model of the six cylinders driven along the reference.

    The pistons follow the reference exactly (positions ``y``, velocities ``v``, (N, 6)
    at the even times ``t``), the spools open as the ``pid+ff+load`` inversion asks with
    the model's own pressures (within the spool's stroke, no lag) and the supply is
    ideal; chambers start at ``pa0, pb0`` (6,) (Pa, the network at rest).  RK4 with ``n_sub`` substeps
    per interval, inputs interpolated linearly.  Returns (p_A, p_B, leak A → B, x), (N, 6)
    each: the pressures the load needs and the flows it costs, along the reference.
    """
    n = t.shape[0]
    out_pa = np.empty((n, 6))
    out_pb = np.empty((n, 6))
    out_leak = np.empty((n, 6))
    out_x = np.empty((n, 6))
    ps = ck[P_SUPPLY]
    for i in range(6):
        pa, pb, pd = pa0[i], pb0[i], pa0[i] - pb0[i]
        for k in range(n):
            _, _, _, x, leak = _reference_rates(y[k, i], v[k, i], fdot[k, i], pa, pb, pd, ps, ck)
            out_pa[k, i], out_pb[k, i], out_leak[k, i], out_x[k, i] = pa, pb, leak, x
            if k == n - 1:
                break
            h = (t[k + 1] - t[k]) / n_sub
            for s in range(n_sub):
                f0 = s / n_sub
                f1 = (s + 0.5) / n_sub
                f2 = (s + 1.0) / n_sub
                y0 = y[k, i] + f0 * (y[k + 1, i] - y[k, i])
                y1 = y[k, i] + f1 * (y[k + 1, i] - y[k, i])
                y2 = y[k, i] + f2 * (y[k + 1, i] - y[k, i])
                v0 = v[k, i] + f0 * (v[k + 1, i] - v[k, i])
                v1 = v[k, i] + f1 * (v[k + 1, i] - v[k, i])
                v2 = v[k, i] + f2 * (v[k + 1, i] - v[k, i])
                d0 = fdot[k, i] + f0 * (fdot[k + 1, i] - fdot[k, i])
                d1 = fdot[k, i] + f1 * (fdot[k + 1, i] - fdot[k, i])
                d2 = fdot[k, i] + f2 * (fdot[k + 1, i] - fdot[k, i])
                a1, b1, c1, _, _ = _reference_rates(y0, v0, d0, pa, pb, pd, ps, ck)
                a2, b2, c2, _, _ = _reference_rates(
                    y1, v1, d1, pa + 0.5 * h * a1, pb + 0.5 * h * b1, pd + 0.5 * h * c1, ps, ck
                )
                a3, b3, c3, _, _ = _reference_rates(
                    y1, v1, d1, pa + 0.5 * h * a2, pb + 0.5 * h * b2, pd + 0.5 * h * c2, ps, ck
                )
                a4, b4, c4, _, _ = _reference_rates(
                    y2, v2, d2, pa + h * a3, pb + h * b3, pd + h * c3, ps, ck
                )
                pa += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
                pb += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                pd += h / 6.0 * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
    return out_pa, out_pb, out_leak, out_x


# ---------------------------------------------------------------- reference side
_SIGNALS_MEMO: collections.OrderedDict[bytes, dict[str, np.ndarray]] = collections.OrderedDict()
""":func:`reference_signals` results of this process, by a digest of their inputs."""
_SIGNALS_MEMO_SIZE = 16
"""How many results it keeps (the least recently used go first); ~1 MB each at 20 s on
the 1 ms PID grid."""


def _signals_key(
    trajectory: Any, t: np.ndarray, actuator: ActuatorParams, model: Any, load: bool
) -> bytes | None:
    """Digest of everything :func:`reference_signals` reads, or None (not memoised) where a
    trajectory cannot be pickled (then its value cannot be told apart from another's)."""
    if isinstance(trajectory, PreviewReference):  # its own quadrature memo is no input
        shape: Any = ("preview", trajectory.trajectory, trajectory.window_s)
    else:
        shape = trajectory
    bodies = (model.geometry, model.inertia) if load and model is not None else None
    try:
        blob = pickle.dumps((shape, actuator, bodies, load), protocol=5)
    except (pickle.PicklingError, TypeError, AttributeError):
        return None
    h = hashlib.sha256(blob)
    h.update(np.ascontiguousarray(t, dtype=float).tobytes())
    return h.digest()


def reference_signals(
    trajectory: Trajectory,
    times_s: ArrayLike,
    actuator: ActuatorParams,
    model: StewartModel | None = None,
    load: bool = True,
) -> dict[str, np.ndarray]:
    """What the feedforward needs from the reference at ``times_s`` (N,), each (N, 6).

    Remembered for the process (the load's inverse dynamics cost one Pinocchio call per
    sample, ~1.5 CPU-s for 20 s on the 1 ms PID grid): the plants of a vector env, the
    envs of a comparison or a validation set that bind the same controller to the same
    reference compute it once.  The arrays returned are the caller's own copies.

    ``velocity_m_s``: piston velocities ``J(pose_r) · twist_r`` from the analytic pose
    rates; with ``load`` (needs ``model``, a :class:`~stewart_pin.model.StewartModel`):
    ``force_n``, the hydraulic force ``p_A A_A − p_B A_B`` the cylinders must produce
    (closed-chain inverse dynamics plus the seal friction of ``actuator`` at ``v_r``) and
    ``force_rate_n_s``, its time derivative (central differences on ``times_s``, which must
    be evenly spaced; one-sided where the stencil would straddle a kink of the reference).
    """
    t = np.asarray(times_s, dtype=float)
    if load and model is None:
        raise ControllerError("reference_signals: the load's inverse dynamics need a model")
    key = _signals_key(trajectory, t, actuator, model, load)
    found = _SIGNALS_MEMO.get(key) if key is not None else None
    if found is None:
        found = _reference_signals(trajectory, t, actuator, model, load)
        if key is not None:
            _SIGNALS_MEMO[key] = found
            while len(_SIGNALS_MEMO) > _SIGNALS_MEMO_SIZE:
                _SIGNALS_MEMO.popitem(last=False)
    elif key is not None:
        _SIGNALS_MEMO.move_to_end(key)
    return {k: v.copy() for k, v in found.items()}


def _reference_signals(
    trajectory: Trajectory,
    t: np.ndarray,
    actuator: ActuatorParams,
    model: StewartModel | None,
    load: bool,
) -> dict[str, np.ndarray]:
    """:func:`reference_signals` computed."""
    from stewart_pin import kinematics

    geometry = trajectory.geometry
    pose, dpose, ddpose = trajectory.pose_rates(t)
    twist, twist_dot = kinematics.twist_rates(pose, dpose, ddpose)
    jac = kinematics.leg_jacobian(pose, geometry)
    velocity = np.einsum("nij,nj->ni", jac, twist)
    out = {"velocity_m_s": velocity}
    if not load:
        return out
    assert model is not None  # reference_signals checked it
    wrench = np.empty((len(t), 6))
    for k in range(len(t)):
        m, h = model.reduced_dynamics(pose[k], twist[k])
        wrench[k] = m @ twist_dot[k] + h
    mech = np.linalg.solve(np.swapaxes(jac, -1, -2), wrench[..., None])[..., 0]
    pk = actuator.packed(geometry.stroke_m)
    force = mech + friction_force(np.ascontiguousarray(velocity), pk)
    out["force_n"] = force
    out["force_rate_n_s"] = _segment_gradient(force, t, trajectory.kinks_s)
    return out


_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(8)


class PreviewReference:
    """A reference smoothed by a zero-phase triangular window: what a previewing
    feedforward inverts (see the module docstring).

    ``pose_s(t) = ∫ T(τ) pose(t + τ) dτ`` with ``T(τ) = (w − |τ|)/w²`` on ``|τ| ≤ w``
    (``w = window_s``), the reference held at its ends outside ``[0, duration]``.  Pose and
    velocity are Gauss–Legendre quadratures (8 nodes per piece, pieces split at the
    window's centre and at the reference's kinks, so each piece is smooth); the
    acceleration is the exact second difference ``(pose(t+w) − 2 pose(t) + pose(t−w))/w²``
    (``T''`` is three Dirac pulses), which holds the reference's velocity steps too.

    Has what :func:`reference_signals` and :meth:`Controller.plan` read of a
    :class:`~stewart_pin.trajectories.Trajectory`: ``geometry``, ``pose_rates``,
    ``delta_l`` and ``kinks_s`` (the window's edges and centre at every kink of the
    reference: there the smoothed jerk may jump).
    """

    def __init__(self, trajectory: Trajectory, window_s: float) -> None:
        if not (math.isfinite(window_s) and window_s > 0):
            raise ControllerError(f"PreviewReference.window_s = {window_s!r} must be > 0")
        self.trajectory = trajectory
        self.window_s = float(window_s)
        self.geometry = trajectory.geometry
        self.name = f"{trajectory.name} (preview window {1e3 * window_s:g} ms)"
        self._last: tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None

    @property
    def kinks_s(self) -> tuple[float, ...]:
        w = self.window_s
        return tuple(sorted({k + d for k in self.trajectory.kinks_s for d in (-w, 0.0, w)}))

    def _weighted(
        self, t: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """∫_lo^hi T(τ) (pose, d pose/dt)(t + τ) dτ, one smooth piece per sample."""
        w = self.window_s
        half, mid = 0.5 * (hi - lo), 0.5 * (hi + lo)
        pose = np.zeros((len(t), 6))
        rate = np.zeros((len(t), 6))
        for x, wt in zip(_GL_NODES, _GL_WEIGHTS, strict=True):
            tau = mid + half * x
            weight = (wt * half * (w - np.abs(tau)) / w**2)[:, None]
            p, d, _ = self.trajectory.pose_rates(t + tau)
            pose += weight * p
            rate += weight * d
        return pose, rate

    def pose_rates(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(pose, d pose/dt, d² pose/dt²) of the smoothed reference at ``t`` (N,), (N, 6) each."""
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        if self._last is not None and np.array_equal(self._last[0], ts):
            return self._last[1]
        w = self.window_s
        kinks = np.asarray(self.trajectory.kinks_s, dtype=float)
        # the pieces of the window, one row each: sample, lower and upper end of τ
        n = len(ts)
        rows = [np.arange(n)] * 2
        los = [np.full(n, -w), np.zeros(n)]
        his = [np.zeros(n), np.full(n, w)]
        near = np.flatnonzero(np.any(np.abs(ts[:, None] - kinks[None, :]) < w, axis=1))
        if len(near):  # a kink inside the window: split its pieces there
            keep = np.ones(len(ts), bool)
            keep[near] = False
            rows = [r[keep] for r in rows]
            los = [x[keep] for x in los]
            his = [x[keep] for x in his]
            extra_r, extra_lo, extra_hi = [], [], []
            for k in near:
                cuts = sorted(
                    {-w, 0.0, w} | {float(c - ts[k]) for c in kinks if abs(c - ts[k]) < w}
                )
                for lo, hi in zip(cuts[:-1], cuts[1:], strict=False):
                    extra_r.append(k)
                    extra_lo.append(lo)
                    extra_hi.append(hi)
            rows.append(np.asarray(extra_r, int))
            los.append(np.asarray(extra_lo))
            his.append(np.asarray(extra_hi))
        row, lo_, hi_ = np.concatenate(rows), np.concatenate(los), np.concatenate(his)
        p, d = self._weighted(ts[row], lo_, hi_)
        pose = np.zeros((len(ts), 6))
        rate = np.zeros((len(ts), 6))
        np.add.at(pose, row, p)
        np.add.at(rate, row, d)
        ahead = self.trajectory.pose_rates(ts + w)[0]
        here = self.trajectory.pose_rates(ts)[0]
        behind = self.trajectory.pose_rates(ts - w)[0]
        accel = (ahead - 2.0 * here + behind) / w**2
        self._last = (ts.copy(), (pose, rate, accel))
        return pose, rate, accel

    def pose(self, t: ArrayLike) -> np.ndarray:
        scalar = np.ndim(t) == 0
        out = self.pose_rates(np.atleast_1d(np.asarray(t, dtype=float)))[0]
        return out[0] if scalar else out

    def delta_l(self, t: ArrayLike) -> np.ndarray:
        """Piston displacements ΔL (m) of the smoothed reference at ``t``."""
        from stewart_pin import kinematics

        return kinematics.inverse_kinematics(self.pose(t), self.geometry)


def velocity_steps(trajectory: Trajectory) -> tuple[float, ...]:
    """The kinks of ``trajectory`` where its pose rate steps (e.g. a sine's start), s."""
    out = []
    for k in trajectory.kinks_s:
        before = trajectory.pose_rates(np.array([k]))[1][0]
        after = trajectory.pose_rates(np.array([k + 1e-9]))[1][0]
        if np.max(np.abs(after - before)) > 1e-6:
            out.append(float(k))
    return tuple(out)


def _segment_gradient(values: np.ndarray, t: np.ndarray, kinks: Iterable[float]) -> np.ndarray:
    """d values / dt on an even grid: central differences, one-sided next to a kink."""
    n = len(t)
    if n < 2:
        return np.zeros_like(values)
    dt = t[1] - t[0]
    grad = np.empty_like(values)
    grad[1:-1] = (values[2:] - values[:-2]) / (2 * dt)
    grad[0] = (values[1] - values[0]) / dt
    grad[-1] = (values[-1] - values[-2]) / dt
    for kink in kinks:
        # samples k with t[k-1] <= kink < t[k+1] but not on the same side as their stencil
        k = int(np.searchsorted(t, kink, side="right"))  # first sample after the kink
        if 1 <= k < n - 1:
            grad[k] = (values[k + 1] - values[k]) / dt  # forward, after the kink
        if 2 <= k <= n:
            grad[k - 1] = (values[k - 1] - values[k - 2]) / dt  # backward, at/before it
    return grad


# ---------------------------------------------------------------- the controller object
@dataclass(frozen=True)
class ControlPlan:
    """A controller bound to a plant and a trajectory: what the compiled kernel takes."""

    mode: int
    """0 pid, 1 pid+ff, 2 pid+ff+load."""
    packed: np.ndarray
    """The controller's model of the actuators, :meth:`ActuatorParams.packed`."""
    table: np.ndarray
    """(n_pid, N_ROWS, 6) at every PID sample (ahead by ``lead_s``): reference piston
    velocity (m/s), hydraulic force (N), its rate (N/s), and from the reference model
    (:func:`reference_hydraulics`, ``pid+ff+load`` only) the leakage A → B (m³/s), the
    chamber pressures (Pa) and the spool opening; (1, N_ROWS, 6) zeros under ``pid``."""
    lead_s: float
    """How far ahead of the sample the reference side is evaluated, s."""
    preview_s: float = 0.0
    """The preview used (``"auto"`` resolved), s; see :class:`Controller`."""
    preview_mode: str = "window"
    """``"window"`` or ``"shift"``."""


@dataclass(frozen=True)
class Controller:
    """One rung of the ladder and its model of the plant.

    Parameters
    ----------
    name
        ``"pid"``, ``"pid+ff"`` or ``"pid+ff+load"`` (:data:`CONTROLLER_NAMES`).
    actuator, inertia
        The controller's model of the valves and cylinders and of the payload and legs;
        None: the plant's (the simulator fills them in).
    lag_compensation
        Evaluate the reference side ``2ζ_v/ω_v + T/2`` ahead (spool lag and the sample
        hold); off: at the sample time.
    preview_s
        How far the feedforward previews the reference, s, in ``[0, 0.5]``, or
        ``"auto"`` (the narrowest window within the valve's headroom,
        :meth:`auto_preview_s`); None: the name's default (``"auto"`` for
        ``pid+ff+load+preview``, 0 otherwise).  0 is the feedforward without preview.
        ``pid`` has no feedforward to preview.
    preview_mode
        ``"window"``: invert the reference smoothed by a zero-phase triangular window of
        half-width ``preview_s`` (:class:`PreviewReference`); ``"shift"``: invert it
        ``preview_s`` ahead.
    """

    name: str = "pid"
    actuator: ActuatorParams | None = None
    inertia: Inertia | None = None
    lag_compensation: bool = True
    preview_s: float | str | None = None
    preview_mode: str = "window"

    def __post_init__(self) -> None:
        if self.name not in _MODES:
            raise ControllerError(
                f"unknown controller {self.name!r}; known: {', '.join(CONTROLLER_NAMES)}"
            )
        if self.preview_mode not in PREVIEW_MODES:
            raise ControllerError(
                f"Controller.preview_mode = {self.preview_mode!r}; known: {', '.join(PREVIEW_MODES)}"
            )
        preview = self.preview
        if preview != "auto":
            if isinstance(preview, bool) or not isinstance(preview, int | float):
                raise ControllerError(
                    f"Controller.preview_s = {preview!r} must be a number of seconds or 'auto'"
                )
            if not (math.isfinite(preview) and 0.0 <= preview <= PREVIEW_MAX_S):
                raise ControllerError(
                    f"Controller.preview_s = {preview!r} must be in [0, {PREVIEW_MAX_S}] s"
                )
        if self.mode == 0 and preview != 0:
            raise ControllerError(
                f"Controller.preview_s = {preview!r}: 'pid' has no feedforward to preview"
            )
        if self.preview_mode == "shift" and preview == "auto":
            raise ControllerError("Controller.preview_s = 'auto' is for preview_mode 'window'")
        if preview == "auto" and self.mode < 2:
            raise ControllerError(
                f"Controller.preview_s = 'auto' needs the load rung's reference model, "
                f"not {self.name!r}"
            )
        if self.actuator is not None and not isinstance(self.actuator, ActuatorParams):
            raise ControllerError(
                f"Controller.actuator must be ActuatorParams, got {self.actuator!r}"
            )
        if self.inertia is not None and not isinstance(self.inertia, Inertia):
            raise ControllerError(f"Controller.inertia must be Inertia, got {self.inertia!r}")

    @classmethod
    def coerce(cls, value: Controller | str | None) -> Controller:
        """A Controller from a Controller, a name, or None (``pid``)."""
        if value is None:
            return cls()
        if isinstance(value, Controller):
            return value
        if isinstance(value, str):
            return cls(value)
        raise ControllerError(f"controller must be a name or a Controller, got {value!r}")

    @property
    def mode(self) -> int:
        return _MODES[self.name]

    @property
    def preview(self) -> float | str:
        """``preview_s`` with the name's default filled in (s, or ``"auto"``)."""
        if self.preview_s is None:
            return _DEFAULT_PREVIEW.get(self.name, 0.0)
        return self.preview_s

    def resolved(self, actuator: ActuatorParams, inertia: Inertia) -> Controller:
        """This controller with its model's missing parts taken from the plant's."""
        return dataclasses.replace(
            self, actuator=self.actuator or actuator, inertia=self.inertia or inertia
        )

    def lead_s(self, pid_period_s: float) -> float:
        """How far ahead the reference side is evaluated, s (0 without lag compensation)."""
        if not self.lag_compensation or self.actuator is None:
            return 0.0
        w = 2 * math.pi * self.actuator.valve_frequency_hz
        return 2 * self.actuator.valve_damping / w + pid_period_s / 2

    def plan(
        self,
        trajectory: Trajectory,
        pid_times_s: np.ndarray,
        pid_period_s: float,
        model: StewartModel,
    ) -> ControlPlan:
        """Bind to a trajectory sampled at ``pid_times_s``; ``model`` is the plant's
        StewartModel (reused when the controller's inertia is the plant's)."""
        if self.actuator is None or self.inertia is None:
            raise ControllerError("Controller.plan needs a resolved controller (see resolved())")
        geometry = trajectory.geometry
        packed = self.actuator.packed(geometry.stroke_m)
        if self.mode == 0:
            return ControlPlan(0, packed, np.zeros((1, N_ROWS, 6)), 0.0)
        preview = self.preview
        if preview == "auto":
            preview = self.auto_preview_s(trajectory, pid_period_s, model)
        assert isinstance(preview, float | int)
        return self._plan(trajectory, pid_times_s, pid_period_s, model, float(preview))

    def _plan(
        self,
        trajectory: Trajectory,
        pid_times_s: np.ndarray,
        pid_period_s: float,
        model: StewartModel,
        preview_s: float,
    ) -> ControlPlan:
        """:meth:`plan` with the preview ``preview_s`` (s) resolved."""
        assert self.actuator is not None and self.inertia is not None
        geometry = trajectory.geometry
        packed = self.actuator.packed(geometry.stroke_m)
        lead = self.lead_s(pid_period_s)
        load = self.mode >= 2
        if load and (model.inertia != self.inertia or model.geometry != geometry):
            from stewart_pin.model import shared_model

            model = shared_model(geometry, self.inertia)
        times = pid_times_s + lead
        shaped: Any = trajectory
        if preview_s > 0 and self.preview_mode == "window":
            periods = preview_s / pid_period_s
            if abs(periods - round(periods)) > 1e-6:
                raise ControllerError(
                    f"Controller.preview_s = {preview_s!r} s must be a whole number of PID "
                    f"periods ({pid_period_s!r} s) for preview_mode 'window'"
                )
            shaped = PreviewReference(trajectory, preview_s)
        elif preview_s > 0:
            times = times + preview_s
        sig = reference_signals(shaped, times, self.actuator, model, load)
        table = np.zeros((len(pid_times_s), N_ROWS, 6))
        table[:, ROW_VELOCITY] = sig["velocity_m_s"]
        if load:
            table[:, ROW_FORCE] = sig["force_n"]
            table[:, ROW_FORCE_RATE] = sig["force_rate_n_s"]
            _, pa0, pb0 = rest_state(self.actuator, sig["force_n"][0], packed[P_SUPPLY])
            pa, pb, leak, x = reference_hydraulics(
                times,
                np.ascontiguousarray(shaped.delta_l(times)),
                np.ascontiguousarray(sig["velocity_m_s"]),
                np.ascontiguousarray(sig["force_rate_n_s"]),
                np.ascontiguousarray(pa0),
                np.ascontiguousarray(pb0),
                packed,
                4,
            )
            table[:, ROW_LEAK], table[:, ROW_PA], table[:, ROW_PB] = leak, pa, pb
            table[:, ROW_SPOOL] = x
        return ControlPlan(
            self.mode, packed, np.ascontiguousarray(table), lead, preview_s, self.preview_mode
        )

    def auto_preview_s(
        self, trajectory: Trajectory, pid_period_s: float, model: StewartModel
    ) -> float:
        """The narrowest preview window within the valve's headroom, s.

        The smallest whole number of PID periods ``T`` in
        ``[max(2 ms, 2 T), PREVIEW_AUTO_MAX_S]`` for which the
        reference model of ``pid+ff+load`` (:func:`reference_hydraulics`, the
        controller's own model of the valves) keeps every spool below its stop from
        ``PREVIEW_AUTO_MAX_S`` before to 0.1 s after each velocity step of the reference
        (:func:`velocity_steps`), found by bisection (the opening falls as the window
        widens).  0 when the reference has no velocity step; the widest window when
        even that one reaches the stop.  Computed on the reference up to 0.2 s past its
        last step (the reference model is causal).
        """
        if self.mode < 2:
            raise ControllerError("auto_preview_s needs the load rung's reference model")
        steps = [k for k in velocity_steps(trajectory) if k < trajectory.duration_s]
        if not steps:
            return 0.0
        assert self.actuator is not None
        horizon = min(trajectory.duration_s, max(steps) + 0.2)
        n = int(round(horizon / pid_period_s)) + 1
        times = np.arange(n) * pid_period_s
        near = np.zeros(n, bool)
        for k in steps:
            near |= (times >= k - PREVIEW_AUTO_MAX_S) & (times <= k + 0.1)
        stop = self.actuator.packed(trajectory.geometry.stroke_m)[P_XSTOP]
        lo = int(math.ceil(max(2e-3, 2 * pid_period_s) / pid_period_s - 1e-9))
        hi = max(lo, int(PREVIEW_AUTO_MAX_S / pid_period_s + 1e-9))

        def fits(k: int) -> bool:
            plan = self._plan(trajectory, times, pid_period_s, model, k * pid_period_s)
            return bool(np.abs(plan.table[near, ROW_SPOOL]).max() < stop * (1 - 1e-9))

        if fits(lo):
            return lo * pid_period_s
        if not fits(hi):
            return hi * pid_period_s
        while hi - lo > 1:  # fits(hi), not fits(lo)
            mid = (lo + hi) // 2
            if fits(mid):
                hi = mid
            else:
                lo = mid
        return hi * pid_period_s

    def describe(self, plan: ControlPlan | None = None) -> dict:
        """JSON-ready: the name, the lag compensation, the preview (as used by ``plan``
        when given, ``"auto"`` resolved) and the controller's model."""
        from stewart_pin.params import to_dict

        preview = self.preview
        if plan is not None and plan.mode > 0:
            preview = plan.preview_s
        return {
            "name": self.name,
            "lag_compensation": self.lag_compensation,
            "preview_s": preview,
            "preview_mode": self.preview_mode,
            "actuator": None if self.actuator is None else to_dict(self.actuator),
            "inertia": None if self.inertia is None else to_dict(self.inertia),
        }


def _replace_fields(base: Any, data: Any, section: str, source: str) -> Any:
    """``base`` with the fields in ``data`` replaced; unknown fields are an error."""
    names = {f.name: f for f in dataclasses.fields(base)}
    if not isinstance(data, dict):
        raise ControllerError(f"{source}: section {section!r} must be an object, got {data!r}")
    unknown = set(data) - set(names)
    if unknown:
        raise ControllerError(
            f"{source}: {type(base).__name__} has no field(s) {sorted(unknown)}; "
            f"fields are {sorted(names)}"
        )
    values = {}
    for key, value in data.items():
        default = getattr(base, key)
        values[key] = tuple(value) if isinstance(default, tuple) else value
    try:
        return dataclasses.replace(base, **values)
    except (TypeError, ValueError) as exc:
        raise ControllerError(f"{source}: {exc}") from None


def controller_from_file(
    name: str,
    path: Path | None,
    actuator: ActuatorParams | None = None,
    inertia: Inertia | None = None,
    geometry: Geometry | None = None,
    simulator: SimulatorConfig | None = None,
) -> Controller:
    """The controller ``name`` whose model is the plant's with the fields of ``path`` replaced.

    The file has the schema of ``stewart-pin simulate --params``; see
    :func:`controller_from_dict`.  An unreadable file is a ControllerError too.
    """
    if path is None:
        return controller_from_dict(name, None, actuator, inertia, geometry, simulator)
    source = f"controller params file {path}"
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ControllerError(f"{source}: not readable JSON: {exc}") from None
    return controller_from_dict(name, data, actuator, inertia, geometry, simulator, source)


def controller_from_dict(
    name: str,
    data: dict | None,
    actuator: ActuatorParams | None = None,
    inertia: Inertia | None = None,
    geometry: Geometry | None = None,
    simulator: SimulatorConfig | None = None,
    source: str = "controller params",
) -> Controller:
    """The controller ``name`` whose model is the plant's with the fields of ``data`` replaced.

    ``data`` has the sections of a ``--params`` file: ``actuator`` and ``inertia`` are the
    controller's model (fields not given keep the plant's values, the plant's being
    ``actuator``, ``inertia``, ``geometry``, ``simulator``, the defaults when None);
    an optional ``controller`` section sets the :class:`Controller`'s own options
    (``preview_s``, ``preview_mode``, ``lag_compensation``);
    ``geometry`` and ``simulator`` describe the rig and its clock, which the controller
    shares with the plant: they may only repeat the plant's values.  Raises
    ControllerError for an unknown name or section, another geometry or clock, and a
    non-physical or non-finite value, all before anything is simulated.
    """
    from stewart_pin.simulator import SimulatorConfig

    controller = Controller(name)
    if data is None:
        return controller
    if not isinstance(data, dict):  # [] or false would otherwise pass as "no params"
        raise ControllerError(f"{source}: must hold an object of sections, got {data!r}")
    if not data:
        return controller
    if controller.name == "pid":
        raise ControllerError(
            f"{source}: controller 'pid' has no model for it to set (sections {sorted(data)}); "
            "give it to a feedforward controller (--controller pid+ff, pid+ff+load, ...) or "
            "leave it out"
        )
    actuator = actuator or ActuatorParams()
    inertia = inertia or Inertia()
    geometry = geometry or Geometry()
    simulator = simulator or SimulatorConfig()
    known = ("actuator", "inertia", "geometry", "simulator", "controller")
    unknown = set(data) - set(known)
    if unknown:
        raise ControllerError(f"{source}: unknown section(s) {sorted(unknown)}; known: {known}")
    for section, plant in (("geometry", geometry), ("simulator", simulator)):
        if section in data:
            theirs = _replace_fields(plant, data[section], section, source)
            if theirs != plant:
                diff = [
                    f"{f.name} = {getattr(theirs, f.name)!r} (plant: {getattr(plant, f.name)!r})"
                    for f in dataclasses.fields(plant)
                    if getattr(theirs, f.name) != getattr(plant, f.name)
                ]
                raise ControllerError(
                    f"{source} is for another {section} than the plant's: " + ", ".join(diff)
                )
    options = data.get("controller", {})
    if not isinstance(options, dict):
        raise ControllerError(f"{source}: section 'controller' must be an object, got {options!r}")
    allowed = ("preview_s", "preview_mode", "lag_compensation")
    unknown = set(options) - set(allowed)
    if unknown:
        raise ControllerError(
            f"{source}: section 'controller' has no field(s) {sorted(unknown)}; fields are {list(allowed)}"
        )
    if "lag_compensation" in options and not isinstance(options["lag_compensation"], bool):
        raise ControllerError(
            f"{source}: controller.lag_compensation = {options['lag_compensation']!r} must be true or false"
        )
    try:
        controller = dataclasses.replace(controller, **options)
    except ControllerError as exc:
        raise ControllerError(f"{source}: {exc}") from None
    return dataclasses.replace(
        controller,
        actuator=_replace_fields(actuator, data.get("actuator", {}), "actuator", source),
        inertia=_replace_fields(inertia, data.get("inertia", {}), "inertia", source),
    )
