"""The coupled simulator: closed-chain platform dynamics, six valve-controlled cylinders, PID.

Two clocks
----------
* the agent step ``agent_step_s`` (0.02 s, the paper's sample time): :meth:`Simulator.step`
  advances one agent step with per-cylinder gains ``kp, ki, kd`` (each shape (6,)) held
  over it;
* the PID sample period ``pid_period_s``: the PID samples the error and its output
  current is held (zero-order hold) until the next sample.  It must divide the agent step.

Integration
-----------
Production path (``integrator="rk4"``): the 43 states of :mod:`stewart_pin.sim_kernels`
(platform pose and twist, spools, chamber pressures, damping networks, supply pressure)
are integrated by a fixed-step classical Runge–Kutta scheme compiled with numba
(``substep_s``, 1 ms by default, split in four within 2 mm of an end stop; the fastest
modes are the 80 Hz valve and the 19–73 Hz hydraulic–mechanical modes,
``scripts/hydraulic_modes.py``), with the PIDs sampled inside the compiled loop (one
compiled call per agent step).  The rigid platform's own dynamics are evaluated at every stage; the
legs' share of the closed-chain dynamics (leg inertia, leg gravity, Coriolis, Hooke
friction) is refreshed every ``mechanics_period_s`` and held in between — the one
approximation, whose effect the convergence study (``scripts/convergence_study.py``)
measures.  The refresh is compiled too (:mod:`stewart_pin.leg_kernels`, inside the same
call: :func:`stewart_pin.step_kernels.advance_refreshed`); ``leg_dynamics="pinocchio"``
takes it from Pinocchio's ``StewartModel.reduced_dynamics`` minus the platform alone
instead, from Python between compiled calls (the reference the compiled legs are held
against, ``tests/test_leg_kernels.py``).

Scipy path (``integrator="scipy"``): the same compiled right-hand side and the same held
mechanics, integrated block by block (a block is the shorter of the PID and mechanics
periods) by ``scipy.integrate.solve_ivp`` (DOP853, ``rtol``/``atol`` from the config).
This and the reference path are the ``scipy.integrate`` integrations; the production
path is the compiled RK4 because solve_ivp's Python stepping caps this path at ~6× real
time (rtol 1e-8; ~9× at 1e-6) against ~100× for the compiled loop, at the same accuracy
(``scripts/convergence_study.py``).

Reference path (:func:`simulate_reference`): a Python right-hand side that calls
Pinocchio's closed-chain ``reduced_dynamics`` at every evaluation (nothing held),
integrated by ``scipy.integrate.solve_ivp`` with tight tolerances per PID interval.  It is
the accuracy reference of the convergence study and the naive baseline of the benchmark.

The legs are always rebuilt from the platform pose by the closed-form inverse
kinematics, so the loop closures hold to machine precision (the recording reports the
worst residual from Pinocchio's own placements of the joints).

Failure
-------
A non-finite state or a failed solver step raises :class:`SimulationError` with the time
and cause; the simulator never returns NaN.  Contact with an end stop is reported in
``Simulator.end_stop_contact`` and in the recording.
"""

from __future__ import annotations

import cmath
import dataclasses
import math
import time as _time
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from stewart_pin import hydraulics, kinematics
from stewart_pin import sim_kernels as K
from stewart_pin import step_kernels as SK
from stewart_pin.controllers import Controller
from stewart_pin.hydraulics import ActuatorParams
from stewart_pin.leg_kernels import leg_dynamics_into, packed_legs
from stewart_pin.params import Geometry, Inertia, ParameterError
from stewart_pin.pid import PAPER_GAINS
from stewart_pin.trajectories import Trajectory, paper_case
from stewart_pin.validation import Range, require, validate

__all__ = ["SimulationError", "SimulatorConfig", "Simulator", "simulate", "simulate_reference"]


END_STOP_CONTACT_M = 1e-5
"""Penetration of an end stop (m) counted as contact (a piston resting on its stop at
ΔL = 0 under load sits a few µm in)."""
END_STOP_FAILURE_M = 0.02
"""Penetration (m) at which the end-stop model is no longer credible: SimulationError."""


class SimulationError(RuntimeError):
    """The integration failed; ``time_s`` and ``cause`` say where and why."""

    def __init__(self, time_s: float, cause: str):
        super().__init__(f"simulation failed at t = {time_s:.6f} s: {cause}")
        self.time_s = time_s
        self.cause = cause


MAX_GAIN = 1e9
"""Largest PID gain accepted (mA/m and its kin): 1e5 times the paper's kp, far past any
stable loop, and small enough that no product with an error overflows."""


def _gain(value, name: str) -> np.ndarray:
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (6,))
    except (ValueError, TypeError):
        raise ParameterError(
            f"PID gain {name} = {value!r} must be six numbers or one, each finite and >= 0"
        ) from None
    if not np.all(np.isfinite(arr)) or np.any(arr < 0) or np.any(arr > MAX_GAIN):
        raise ParameterError(
            f"PID gain {name} = {np.asarray(value)!r} must be finite, >= 0 and <= {MAX_GAIN:g} "
            "(six values or one)"
        )
    return arr


def _whole(ratio: float, what: str) -> int:
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        raise ParameterError(f"{what} = {ratio!r} is invalid: it must be a whole number >= 1")
    return int(n)


@dataclass(frozen=True)
class SimulatorConfig:
    """Clocks, integrator settings and PID options of the simulator."""

    agent_step_s: float = 0.02
    """The agent's (and the paper's) sample time, s; gains are held over it."""
    pid_period_s: float = 0.001
    """PID sample period, s (its output is held in between).  Default 1 ms: the reading in
    which the paper's PID is a continuous (Simulink) block whose gains the agent updates
    every 0.02 s.  Both readings land on the paper's PID errors (0.02 s and 1 ms differ by
    at most 0.08 mm), but only this one reproduces the paper's DDPG-PID finding: raising
    kp from 8000 into [9000, 11000] cuts every cylinder's error by 20–29 %.  Sampled at
    0.02 s, the sample-and-hold delay is an error floor (the reference moves v·T before the
    PID can react), so kp = 11000 cuts only 5–22 % and makes cylinder 5 worse.  The result
    is converged: at the paper's gains 5 ms and 1 ms give the same errors to 1 µm
    (``scripts/pid_sample_period.py``; README, "Clocks")."""
    substep_s: float = 1e-3
    """RK4 step, s: the largest the accuracy allows (``scripts/convergence_study.py``, part 3:
    every cylinder's max error within 1 µm of a 0.03125 ms reference on both cases, under
    bang-bang gain switching and with pistons driven into the end stops, with
    ``end_stop_refine = 4``; 1 ms is also the PID period, which no RK4 step may span).
    Stability allows 4–5 ms in motion, ~1.7 ms on an end stop."""
    end_stop_refine: int = 4
    """A PID period that starts with a piston within ``end_stop_margin_m`` of an end stop
    splits each RK4 step into this many (the stiff stop limits the step first; 1: never)."""
    end_stop_margin_m: float = 2e-3
    """Distance from an end stop within which ``end_stop_refine`` applies, m."""
    mechanics_period_s: float = 0.02
    """Refresh period of the legs' share of the closed-chain dynamics, s."""
    leg_dynamics: str = "compiled"
    """Who computes the legs' share at each refresh: ``"compiled"`` (the numba
    Newton–Euler of :mod:`stewart_pin.leg_kernels`, inside the compiled agent step: one
    call from Python per agent step) or ``"pinocchio"`` (Pinocchio's closed-chain
    ``reduced_dynamics`` minus the rigid platform, from Python between compiled calls; the
    reference the compiled one is held against, ``tests/test_leg_kernels.py``: 1e-13
    relative).  The two give the same run to round-off."""
    record_period_s: float = 1e-3
    """Recording interval, s (a multiple of ``substep_s``)."""
    integrator: str = "rk4"
    """``"rk4"`` (compiled fixed step) or ``"scipy"`` (solve_ivp on the compiled RHS)."""
    rtol: float = 1e-8
    """Relative tolerance of the ``"scipy"`` integrator."""
    atol: float = 1e-10
    """Absolute tolerance of the ``"scipy"`` integrator (states are scaled, see code)."""
    current_limit_ma: float = 40.0
    """PID output saturation, mA (the valve's rated current)."""
    derivative_filter_s: float = 0.2
    """Time constant of the PID's first-order derivative filter, s (0: plain backward
    difference).  The paper's tool filters the derivative too (Simulink's PID block, filter
    coefficient N).  Without a filter, kd = 400 (the agent's upper gain) differenced over
    0.02 s adds 20 000 mA/m of high-frequency gain and destabilises every loop; with
    τ = 0.2 s it adds at most kd / (τ + T) = 1800 mA/m."""

    RANGES = {
        "agent_step_s": Range(gt=0),
        "pid_period_s": Range(gt=0),
        "substep_s": Range(gt=0),
        "mechanics_period_s": Range(gt=0),
        "record_period_s": Range(gt=0),
        "rtol": Range(gt=0),
        "atol": Range(gt=0),
        "current_limit_ma": Range(gt=0),
        "derivative_filter_s": Range(ge=0),
        "end_stop_refine": Range(ge=1),
        "end_stop_margin_m": Range(ge=0),
    }

    def __post_init__(self) -> None:
        validate(self, self.RANGES)
        require(self, "integrator", self.integrator in ("rk4", "scipy"), "'rk4' or 'scipy'")
        require(
            self,
            "leg_dynamics",
            self.leg_dynamics in ("compiled", "pinocchio"),
            "'compiled' or 'pinocchio'",
        )
        c = "SimulatorConfig."
        _whole(self.agent_step_s / self.pid_period_s, f"{c}agent_step_s / pid_period_s")
        chunk = min(self.pid_period_s, self.mechanics_period_s)
        _whole(
            max(self.pid_period_s, self.mechanics_period_s) / chunk,
            f"{c}pid_period_s and mechanics_period_s: the longer / the shorter",
        )
        _whole(chunk / self.substep_s, f"{c}min(pid_period_s, mechanics_period_s) / substep_s")
        _whole(self.record_period_s / self.substep_s, f"{c}record_period_s / substep_s")


@dataclass
class _Buffers:
    t: list = field(default_factory=list)
    state: list = field(default_factory=list)
    current: list = field(default_factory=list)


def _rk4_growth(z: complex) -> float:
    """|R(z)| of classic RK4, R(z) = 1 + z + z²/2 + z³/6 + z⁴/24: the factor by which one
    step scales a linear mode with z = λ·dt (stable while <= 1; Hairer & Wanner, Solving
    ODEs II, §IV.2)."""
    return abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


def _spool_stable(frequency_hz: float, damping: float, substep_s: float) -> bool:
    """Whether RK4 with ``substep_s`` keeps the spool's two modes (second order, natural
    frequency ``frequency_hz``, damping ratio ``damping``) from growing."""
    omega = 2 * math.pi * frequency_hz
    root = cmath.sqrt(damping**2 - 1)
    return all(
        _rk4_growth(omega * (-damping + sign * root) * substep_s) <= 1 + 1e-12
        for sign in (1.0, -1.0)
    )


def _check_valve_step(actuator: ActuatorParams, config: SimulatorConfig) -> None:
    """ParameterError if the RK4 step cannot follow the spool: its mode would grow each
    step (with a 1e9 Hz valve the platform never rises). 429 Hz for the default
    damping 0.7 at the 1 ms step; the paper's 80 Hz valve allows steps up to 5.4 ms."""
    if config.integrator != "rk4":
        return
    f, zeta, dt = actuator.valve_frequency_hz, actuator.valve_damping, config.substep_s
    if _spool_stable(f, zeta, dt):
        return
    low, high = 0.0, f  # the largest stable frequency, for the message
    for _ in range(50):
        mid = (low + high) / 2
        low, high = (mid, high) if _spool_stable(mid, zeta, dt) else (low, mid)
    raise ParameterError(
        f"ActuatorParams.valve_frequency_hz = {f!r} is invalid: it must be <= {low:.4g} Hz "
        f"for SimulatorConfig.substep_s = {dt:g} s and valve_damping = {zeta:g} (the RK4 "
        "step would amplify the spool's mode); lower it or the substep"
    )


class Simulator:
    """Electro-hydraulic Stewart platform under six PID controllers.

    Parameters
    ----------
    trajectory : Trajectory, optional
        Reference (the paper's case 2 by default); checked against the stroke at reset.
    actuator : ActuatorParams, optional
        Valve and cylinder parameters (calibrated defaults).
    geometry, inertia : optional
        Platform geometry and inertia (Table 1 and the documented defaults).
    config : SimulatorConfig, optional
        Clocks and integrator settings.
    record : bool
        Keep the whole run for :meth:`recording` (off saves memory in RL training).
    model : StewartModel, optional
        A model built for the same geometry and inertia; one built for other parameters
        raises ParameterError.  Default: the process's shared one
        (:func:`stewart_pin.model.shared_model`).
    controller : Controller or str, optional
        What turns the reference and the measurements into the valve currents
        (:mod:`stewart_pin.controllers`): ``"pid"`` (default), ``"pid+ff"``,
        ``"pid+ff+load"``, or a :class:`~stewart_pin.controllers.Controller` with its own
        model of the plant (the plant's where it leaves it None).  The gains of
        :meth:`step` are always those of its PID part.

    Notes
    -----
    After every :meth:`step` the attributes ``t_s``, ``delta_l_m``, ``reference_delta_l_m``,
    ``error_m``, ``error_integral_ms``, ``current_ma`` (each (6,) but ``t_s``) hold the
    state at the end of the step: ``current_ma`` is the current the controller holds over
    its last period (feedforward and PID, saturated), ``feedforward_ma`` the feedforward
    part of it (zero under ``pid``), ``error_integral_ms`` the trapezoid integral of the sampled errors since
    t = 0 (not frozen by the anti-windup; the PID's own integral is ``pid_integral_ms``).
    """

    def __init__(
        self,
        trajectory: Trajectory | None = None,
        actuator: ActuatorParams | None = None,
        geometry: Geometry | None = None,
        inertia: Inertia | None = None,
        config: SimulatorConfig | None = None,
        record: bool = True,
        model=None,
        controller: Controller | str | None = None,
    ):
        from stewart_pin.model import shared_model  # Pinocchio import kept out of module import

        for name, value, cls in (
            ("trajectory", trajectory, Trajectory),
            ("actuator", actuator, ActuatorParams),
            ("geometry", geometry, Geometry),
            ("inertia", inertia, Inertia),
            ("config", config, SimulatorConfig),
        ):
            if value is not None and not isinstance(value, cls):
                raise ParameterError(f"Simulator {name} = {value!r} must be a {cls.__name__}")
        self.geometry = geometry or (trajectory.geometry if trajectory is not None else Geometry())
        self.inertia = inertia or Inertia()
        self.actuator = actuator or ActuatorParams()
        self.config = config or SimulatorConfig()
        _check_valve_step(self.actuator, self.config)
        self.record = record
        self.track_step_peak = False
        """If True, every :meth:`step` sets ``step_peak_abs_error_m``: each leg's largest |e|
        over the step's samples every ``record_period_s`` (the recording's grid, on which
        the metrics take their maxima), its end included; a reward can then see a spike
        between two agent samples. Off by default (it costs the outputs of those samples)."""
        self.step_peak_abs_error_m = np.zeros(6)
        """Largest |e| of each leg over the last step, m (``track_step_peak``; else zeros)."""
        self.model = model or shared_model(self.geometry, self.inertia)
        if self.model.geometry != self.geometry or self.model.inertia != self.inertia:
            raise ParameterError(
                "model was built for another Geometry or Inertia than the simulator's: "
                f"model {self.model.geometry}, {self.model.inertia}; "
                f"simulator {self.geometry}, {self.inertia}"
            )
        self.controller = Controller.coerce(controller).resolved(self.actuator, self.inertia)
        self._plans: dict = {}
        g = self.geometry
        self._pk = self.actuator.packed(g.stroke_m)
        self._base = np.ascontiguousarray(g.base_hinges_m)
        self._plat = np.ascontiguousarray(g.platform_hinges_m)
        self._leg0 = np.ascontiguousarray(g.initial_leg_lengths_m)
        ine = self.inertia
        self._plat_params = np.array(
            [ine.platform_mass_kg, *ine.platform_inertia_kgm2, *ine.platform_com_m], dtype=float
        )
        self._lp = packed_legs(self.geometry, self.inertia)
        self._dl = np.empty(6)
        self._no_states, self._no_currents = np.empty((0, K.N_STATE)), np.empty((0, 6))
        c = self.config
        self._fused = c.integrator == "rk4" and c.leg_dynamics == "compiled"
        self._block_s = min(c.pid_period_s, c.mechanics_period_s, c.agent_step_s)
        self._substeps = _whole(self._block_s / c.substep_s, "block / substep")
        self._rec_every = _whole(c.record_period_s / c.substep_s, "record / substep")
        self._record_on_pid_grid = c.record_period_s == c.pid_period_s
        self._pid_every = _whole(c.pid_period_s / self._block_s, "pid / block")
        self._mech_every = _whole(c.mechanics_period_s / self._block_s, "mechanics / block")
        self._blocks_per_step = _whole(c.agent_step_s / self._block_s, "agent step / block")
        self.reset(trajectory or paper_case(2, geometry=self.geometry))

    # ------------------------------------------------------------------ set-up
    def static_leg_forces(self, pose) -> np.ndarray:
        """Leg forces (N) that hold the mechanism at rest at ``pose``: J_legᵀ F = h(pose, 0)."""
        _, h = self.model.reduced_dynamics(pose, np.zeros(6))
        return kinematics.leg_forces_from_wrench(pose, h, self.geometry)

    def equilibrium_state(self, pose) -> np.ndarray:
        """State at rest at ``pose``: each spool at the null bias that holds its leg.

        The pressures balance the valve's null leakage and the seal leakage with the
        static leg force (:func:`stewart_pin.hydraulics.rest_state`); the supply sits where
        the pump's delivery meets the valves' null leakage.  The PIDs start at zero
        current, so the spools leave their bias (< 1 % of the rated opening) in the first
        milliseconds and the loops settle a few µm away.
        """
        force = self.static_leg_forces(pose)
        a = self.actuator
        p_s = a.supply_pressure_pa
        for _ in range(3):  # the supply's droop under the null leakage, to convergence
            spool, p_a, p_b = hydraulics.rest_state(a, force, p_s)
            if a.ideal_supply:
                break
            draw = hydraulics.supply_flows(spool, p_a, p_b, p_s, self._pk).sum()
            p_s = a.supply_pressure_pa - a.pump_regulation_pa * draw / a.pump_max_flow_m3s
        state = np.zeros(K.N_STATE)
        state[0:6] = pose
        state[12:18] = spool
        state[24:30] = p_a
        state[30:36] = p_b
        state[36:42] = p_a - p_b  # the damping network is at rest
        state[42] = p_s
        return state

    def reset(self, trajectory: Trajectory | None = None, check_stroke: bool = True) -> None:
        """Back to t = 0 at rest on the trajectory's start pose, PID states zeroed.

        Raises :class:`kinematics.StrokeError` if the trajectory leaves the stroke and
        ParameterError if it was built for another Geometry than the simulator's.
        """
        if trajectory is not None:
            if trajectory.geometry != self.geometry:
                raise ParameterError(
                    f"trajectory {trajectory.name!r} was built for {trajectory.geometry}, "
                    f"the simulator for {self.geometry}: its ΔL reference would not match"
                )
            self.trajectory = trajectory
        traj = self.trajectory
        if check_stroke:
            traj.check_or_raise()
        c = self.config
        n_pid = int(np.ceil(traj.duration_s / c.pid_period_s + 1e-9)) + 1
        self._pid_times = np.arange(n_pid) * c.pid_period_s
        self._reference = traj.delta_l(self._pid_times)
        key = (traj, c.pid_period_s)
        if key not in self._plans:  # the reference side of the feedforward, once per trajectory
            self._plans = {
                key: self.controller.plan(traj, self._pid_times, c.pid_period_s, self.model)
            }
        self._plan = self._plans[key]
        self.state = self.equilibrium_state(traj.pose(0.0))
        self._block = 0
        # rows: integral, derivative term, previous error, current, error integral, last
        # error, feedforward current
        self._pid = np.zeros((7, 6))
        self.t_s = 0.0
        self._refresh_mechanics()
        self._update_outputs()
        self.end_stop_contact = False
        """Whether a piston has gone more than END_STOP_CONTACT_M into an end stop."""
        self.end_stop_first_contact_s: float | None = None
        self._diag = np.array([0.0, 0.0, -1.0, END_STOP_CONTACT_M])
        self.wall_s = 0.0
        self._buf = _Buffers()
        if self.record:
            self._buf.t.append(np.array([0.0]))
            self._buf.state.append(self.state[None, :].copy())
            self._buf.current.append(np.zeros((1, 6)))

    def _refresh_mechanics(self) -> None:
        """The legs' share ΔM, Δh at the current state, by ``config.leg_dynamics``."""
        pose, twist = self.state[0:6].copy(), self.state[6:12].copy()
        if self.config.leg_dynamics == "compiled":
            self._m_extra, self._h_extra = np.empty((6, 6)), np.empty(6)
            if not leg_dynamics_into(
                pose, twist, self._base, self._plat, self._lp, self._m_extra, self._h_extra
            ):
                self.model.reduced_dynamics(pose, twist)  # raises the model's ModelError
                raise SimulationError(self.t_s, f"singular leg at pose {pose}")
            return
        m_full, h_full = self.model.reduced_dynamics(pose, twist)
        m_p, h_p = K.platform_dynamics(pose, twist, self._plat_params)
        self._m_extra = np.ascontiguousarray(m_full - m_p)
        self._h_extra = np.ascontiguousarray(h_full - h_p)

    def _update_outputs(self, dl: np.ndarray | None = None) -> None:
        if dl is None:
            K.legs_into(self.state, self._base, self._plat, self._leg0, self._dl)
            dl = self._dl
        self.delta_l_m = dl.copy()
        k = int(round(self.t_s / self.config.pid_period_s))
        if k < len(self._reference):
            self.reference_delta_l_m = self._reference[k].copy()
        else:
            self.reference_delta_l_m = self.trajectory.delta_l(self.t_s)
        self.error_m = self.reference_delta_l_m - dl
        self.current_ma = self._pid[3].copy()
        self.feedforward_ma = self._pid[6].copy()
        self.error_integral_ms = self._pid[4].copy()
        self.pid_integral_ms = self._pid[0].copy()

    # ------------------------------------------------------------------ stepping
    def step(self, kp=None, ki=None, kd=None) -> None:
        """Advance one agent step with gains (mA/m, mA/(m·s), mA·s/m; each (6,) or scalar) held.

        Defaults are the paper's fixed gains.  Raises :class:`SimulationError` on failure.
        """
        gains = np.empty((3, 6))
        try:
            gains[0] = PAPER_GAINS.kp if kp is None else kp
            gains[1] = PAPER_GAINS.ki if ki is None else ki
            gains[2] = PAPER_GAINS.kd if kd is None else kd
            ok = np.isfinite(gains).all() and 0 <= gains.min() and gains.max() <= MAX_GAIN
        except (ValueError, TypeError):
            ok = False
        if not ok:
            for value, name in ((kp, "kp"), (ki, "ki"), (kd, "kd")):
                if value is not None:
                    _gain(value, name)
        c = self.config
        if self.t_s + c.agent_step_s > self.trajectory.duration_s + 1e-9:
            raise SimulationError(
                self.t_s,
                f"a step would run past the trajectory's duration {self.trajectory.duration_s} s",
            )
        start = _time.perf_counter()
        if self.track_step_peak:
            self.step_peak_abs_error_m = np.zeros(6)
        if self._fused:
            self._fused_step(gains)
            self._end_step_peak()
            self.wall_s += _time.perf_counter() - start
            return
        left = self._blocks_per_step
        while left > 0:
            if self._block % self._mech_every == 0 and self._block > 0:
                self._refresh_mechanics()
            n = min(left, self._mech_every - self._block % self._mech_every)
            self._advance_blocks(gains, n)
            left -= n
        self._update_outputs()
        self._end_step_peak()
        self.wall_s += _time.perf_counter() - start

    def _end_step_peak(self) -> None:
        if self.track_step_peak:  # the step's end, on the reference the PIDs saw
            np.maximum(
                self.step_peak_abs_error_m, np.abs(self.error_m), out=self.step_peak_abs_error_m
            )

    def _fused_step(self, gains: np.ndarray) -> None:
        """One agent step in one compiled call (:func:`stewart_pin.step_kernels.advance_refreshed`):
        the legs' dynamics refreshed inside, at the same blocks as :meth:`step`'s loop."""
        c = self.config
        n_blocks = self._blocks_per_step
        first = self._block * self._substeps
        if self.record or self.track_step_peak:
            n_rec = (
                first + n_blocks * self._substeps
            ) // self._rec_every - first // self._rec_every
            out, cur = np.empty((n_rec, K.N_STATE)), np.empty((n_rec, 6))
        else:
            out, cur = self._no_states, self._no_currents
        t0 = self.t_s
        status, done, rows = SK.advance_refreshed(
            self.state,
            self._pid,
            gains,
            self._reference,
            self._block,
            n_blocks,
            self._pid_every,
            self._mech_every,
            self._substeps,
            c.substep_s,
            c.pid_period_s,
            c.derivative_filter_s,
            c.current_limit_ma,
            self._plan.mode,
            self._plan.table,
            self._plan.packed,
            self._m_extra,
            self._h_extra,
            self._lp,
            self._pk,
            self._base,
            self._plat,
            self._leg0,
            self._plat_params,
            self._rec_every,
            out,
            cur,
            self._diag,
            c.end_stop_refine,
            c.end_stop_margin_m,
            END_STOP_FAILURE_M,
            self._dl,
        )
        self._keep_rows(first, rows, out, cur)
        if status == SK.STATUS_NON_FINITE:
            raise SimulationError(
                t0 + done * c.substep_s,
                f"non-finite state (or singular mass matrix) in an RK4 step; last finite state {self._describe()}",
            )
        if status == SK.STATUS_SINGULAR_LEG:
            self._block += done // self._substeps
            self.t_s = self._block * self._block_s
            self._refresh_mechanics()  # raises, naming the leg
        self._block += done // self._substeps
        self.t_s = self._block * self._block_s
        self._check_state()
        self._update_outputs(self._dl)

    def _kernel_advance(self, gains, block, n_blocks, substeps, out, cur) -> tuple[int, int]:
        """One call of the compiled kernel: ``n_blocks`` blocks from ``block``, PID sampled
        inside, ``substeps`` RK4 substeps per block (0: only sample the PIDs); returns
        (substeps done, rows recorded into ``out``/``cur``)."""
        c = self.config
        return K.advance(
            self.state,
            self._pid,
            gains,
            self._reference,
            block,
            n_blocks,
            self._pid_every,
            substeps,
            c.substep_s,
            c.pid_period_s,
            c.derivative_filter_s,
            c.current_limit_ma,
            self._plan.mode,
            self._plan.table,
            self._plan.packed,
            self._m_extra,
            self._h_extra,
            self._pk,
            self._base,
            self._plat,
            self._leg0,
            self._plat_params,
            self._rec_every,
            out,
            cur,
            self._diag,
            c.end_stop_refine,
            c.end_stop_margin_m,
        )

    def _advance_blocks(self, gains: np.ndarray, n_blocks: int) -> None:
        c = self.config
        t0 = self.t_s
        n_sub_total = n_blocks * self._substeps
        first = self._block * self._substeps
        n_rec = (first + n_sub_total) // self._rec_every - first // self._rec_every
        out = np.empty((n_rec, K.N_STATE))
        cur = np.empty((n_rec, 6))
        if c.integrator == "rk4":
            done, rows = self._kernel_advance(
                gains, self._block, n_blocks, self._substeps, out, cur
            )
            if done < n_sub_total:
                raise SimulationError(
                    t0 + done * c.substep_s,
                    f"non-finite state (or singular mass matrix) in an RK4 step; last finite state {self._describe()}",
                )
        else:
            rows = self._scipy_blocks(gains, n_blocks, out, cur)
        self._block += n_blocks
        self.t_s = self._block * self._block_s
        self._check_state()
        self._keep_rows(first, rows, out, cur)

    def _keep_rows(self, first: int, rows: int, out: np.ndarray, cur: np.ndarray) -> None:
        """The samples a kernel call wrote from substep ``first`` on: into the recording,
        and into this step's peak error (``track_step_peak``)."""
        if rows <= 0 or not (self.record or self.track_step_peak):
            return
        k0 = first // self._rec_every
        t = np.arange(k0 + 1, k0 + rows + 1) * self.config.record_period_s
        if self.record:
            self._buf.t.append(t)
            self._buf.state.append(out[:rows].copy())
            self._buf.current.append(cur[:rows].copy())
        if self.track_step_peak:
            dl = K.outputs(
                np.ascontiguousarray(out[:rows]),
                np.ascontiguousarray(cur[:rows]),
                self._pk,
                self._base,
                self._plat,
                self._leg0,
            )[0]
            # the reference at the record times: rows of the PID's table where the two
            # grids coincide (the default: the same times, so the same values), else the
            # trajectory's inverse kinematics there
            last = k0 + rows
            if self._record_on_pid_grid and last < len(self._reference):
                reference = self._reference[k0 + 1 : last + 1]
            else:
                reference = self.trajectory.delta_l(t)
            err = np.abs(reference - dl).max(axis=0)
            np.maximum(self.step_peak_abs_error_m, err, out=self.step_peak_abs_error_m)

    def _scipy_blocks(self, gains, n_blocks, out, cur) -> int:
        """The ``"scipy"`` integrator: solve_ivp (DOP853) block by block on the compiled RHS."""
        from scipy.integrate import solve_ivp  # ~0.8 CPU-s to import: only on this path

        c = self.config
        scale = _state_scale(self.actuator)
        rows = 0
        for b in range(n_blocks):
            block = self._block + b
            # sample the PIDs with the same kernel as the compiled path (no substeps)
            self._kernel_advance(gains, block, 1, 0, out[:0], cur[:0])
            current = self._pid[3].copy()
            args = (
                current,
                self._m_extra,
                self._h_extra,
                True,
                self._pk,
                self._base,
                self._plat,
                self._leg0,
                self._plat_params,
            )
            t0 = block * self._block_s
            first = block * self._substeps
            k0, k1 = first // self._rec_every + 1, (first + self._substeps) // self._rec_every
            t_end = t0 + self._block_s
            t_eval = np.clip(np.arange(k0, k1 + 1) * c.record_period_s, t0, t_end)
            grid = (
                t_eval
                if len(t_eval) and abs(t_eval[-1] - t_end) < 1e-12
                else np.append(t_eval, t_end)
            )
            sol = solve_ivp(
                lambda t, y, a=args: K.rhs(y * scale, *a) / scale,
                (t0, t_end),
                self.state / scale,
                method="DOP853",
                rtol=c.rtol,
                atol=c.atol,
                t_eval=grid,
            )
            if not sol.success or not np.all(np.isfinite(sol.y)):
                raise SimulationError(t0, f"solve_ivp failed: {sol.message}")
            ys = np.ascontiguousarray(sol.y.T * scale)
            K.stop_spools(ys, self._pk)  # the spools' inelastic stops, as in the RK4 path
            self.state = ys[-1].copy()
            n = len(t_eval)
            out[rows : rows + n] = ys[:n]
            cur[rows : rows + n] = current
            rows += n
        return rows

    def _describe(self) -> str:
        s = self.state
        return f"pose {np.array2string(s[0:6], precision=4)}, p_A {np.array2string(s[24:30] / 1e6, precision=3)} MPa, p_B {np.array2string(s[30:36] / 1e6, precision=3)} MPa"

    def _check_state(self) -> None:
        d = self._diag
        if d[2] >= 0 and not self.end_stop_contact:
            self.end_stop_contact = True
            self.end_stop_first_contact_s = float(d[2] * self.config.substep_s)
        if d[0] > END_STOP_FAILURE_M:
            raise SimulationError(
                self.t_s,
                f"cylinder {int(d[1]) + 1} went {d[0] * 1e3:.1f} mm through its end stop "
                f"(limit {END_STOP_FAILURE_M * 1e3:.0f} mm)",
            )

    @property
    def max_end_stop_penetration_m(self) -> float:
        """Deepest penetration of any end stop since the reset, m (checked every substep)."""
        return float(self._diag[0])

    # ------------------------------------------------------------------ results
    @property
    def done(self) -> bool:
        """Whether the trajectory's duration has been reached."""
        return self.t_s >= self.trajectory.duration_s - 1e-9

    @property
    def out_of_stroke(self) -> bool:
        """Whether any ΔL is outside [0, stroke] now (the paper's isDone)."""
        return bool(np.any(self.delta_l_m < 0) or np.any(self.delta_l_m > self.geometry.stroke_m))

    def run(self, kp=None, ki=None, kd=None, progress: bool = False) -> None:
        """Step with fixed gains until the trajectory's duration.

        Raises ParameterError if the time left is not a whole number of agent steps (the
        run would stop short of the duration or fail on its last step).
        """
        step_s = self.config.agent_step_s
        left = (self.trajectory.duration_s - self.t_s) / step_s
        n = int(round(left))
        if abs(left - n) > 1e-6:
            raise ParameterError(
                f"trajectory duration_s = {self.trajectory.duration_s!r} s is not a whole "
                f"number of agent steps (agent_step_s = {step_s} s) from t = {self.t_s:g} s"
            )
        steps: Iterable[int] = range(n)
        if progress:
            from tqdm import tqdm

            steps = tqdm(steps, desc="simulating", unit="step", leave=False)
        for _ in steps:
            self.step(kp, ki, kd)

    def recording(self):
        """The whole run so far as a :class:`stewart_pin.recording.Recording`."""
        from stewart_pin.recording import Recording

        if not self.record:
            raise RuntimeError("this Simulator was created with record=False")
        t = np.concatenate(self._buf.t)
        states = np.concatenate(self._buf.state)
        currents = np.concatenate(self._buf.current)
        return Recording.from_states(t, states, currents, self)


def _state_scale(actuator: ActuatorParams) -> np.ndarray:
    """Typical magnitudes of the 43 states, so that one atol fits all (pressures in MPa)."""
    scale = np.ones(K.N_STATE)
    scale[24:43] = actuator.supply_pressure_pa
    return scale


def simulate(
    trajectory: Trajectory | None = None,
    gains=None,
    actuator: ActuatorParams | None = None,
    config: SimulatorConfig | None = None,
    progress: bool = False,
    **kwargs,
):
    """Run a whole trajectory with fixed gains; returns the :class:`Recording`."""
    sim = Simulator(trajectory, actuator=actuator, config=config, **kwargs)
    g = gains or PAPER_GAINS
    sim.run(g.kp, g.ki, g.kd, progress=progress)
    return sim.recording()


def simulate_reference(
    trajectory: Trajectory,
    gains=None,
    actuator: ActuatorParams | None = None,
    config: SimulatorConfig | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    method: str = "DOP853",
    duration_s: float | None = None,
    progress: bool = False,
    **kwargs,
):
    """Reference path: Pinocchio's closed-chain dynamics at every RHS call, ``solve_ivp``.

    The same PID clock as the production simulator (current held over each PID period,
    integrated interval by interval), nothing else held.  Slow; returns the Recording.
    """
    from scipy.integrate import solve_ivp

    cfg = dataclasses.replace(config or SimulatorConfig(), integrator="rk4")
    sim = Simulator(trajectory, actuator=actuator, config=cfg, **kwargs)
    g = gains or PAPER_GAINS
    end = trajectory.duration_s if duration_s is None else duration_s
    scale = _state_scale(sim.actuator)
    model = sim.model

    def fun(t, y, current):
        s = y * scale
        m_full, h_full = model.reduced_dynamics(s[0:6], s[6:12])
        return (
            K.rhs(
                s,
                current,
                m_full,
                h_full,
                False,
                sim._pk,
                sim._base,
                sim._plat,
                sim._leg0,
                sim._plat_params,
            )
            / scale
        )

    period = cfg.pid_period_s
    n = int(round(end / period))
    steps: Iterable[int] = range(n)
    if progress:
        from tqdm import tqdm

        steps = tqdm(steps, desc="reference", unit="pid step", leave=False)
    gains = np.stack([_gain(g.kp, "kp"), _gain(g.ki, "ki"), _gain(g.kd, "kd")])
    n_rec = _whole(period / cfg.record_period_s, "pid_period_s / record_period_s")
    t_rec, s_rec, c_rec = [np.array([0.0])], [sim.state[None, :].copy()], [np.zeros((1, 6))]
    start = _time.perf_counter()
    state = sim.state.copy()
    empty_s, empty_c = np.empty((0, K.N_STATE)), np.empty((0, 6))
    for k in steps:
        t0 = k * period
        # sample the PIDs with the production kernel (zero substeps), then hold the current
        K.advance(
            state,
            sim._pid,
            gains,
            sim._reference,
            k,
            1,
            1,
            0,
            cfg.substep_s,
            period,
            cfg.derivative_filter_s,
            cfg.current_limit_ma,
            sim._plan.mode,
            sim._plan.table,
            sim._plan.packed,
            sim._m_extra,
            sim._h_extra,
            sim._pk,
            sim._base,
            sim._plat,
            sim._leg0,
            sim._plat_params,
            1,
            empty_s,
            empty_c,
            sim._diag,
        )
        current = sim._pid[3].copy()
        t_eval = t0 + np.arange(1, n_rec + 1) * cfg.record_period_s
        t_eval[-1] = t0 + period
        sol = solve_ivp(
            fun,
            (t0, t0 + period),
            state / scale,
            method=method,
            rtol=rtol,
            atol=atol,
            t_eval=t_eval,
            args=(current,),
        )
        if not sol.success:
            raise SimulationError(t0, f"solve_ivp failed: {sol.message}")
        ys = np.ascontiguousarray(sol.y.T * scale)
        if not np.all(np.isfinite(ys)):
            raise SimulationError(t0, "non-finite state in the reference integration")
        K.stop_spools(ys, sim._pk)  # the spools' inelastic stops, as in the RK4 path
        state = ys[-1].copy()
        t_rec.append(t_eval)
        s_rec.append(ys)
        c_rec.append(np.repeat(current[None, :], n_rec, axis=0))
    sim.wall_s = _time.perf_counter() - start
    sim.state = state
    sim.t_s = n * period
    from stewart_pin.recording import Recording

    return Recording.from_states(
        np.concatenate(t_rec), np.concatenate(s_rec), np.concatenate(c_rec), sim
    )
