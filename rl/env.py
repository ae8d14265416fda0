"""``StewartPID-v0``: an agent schedules the gains of the six cylinders' PID controllers.

The env owns a :class:`stewart_pin.simulator.Simulator` (the coupled hydraulic plant under
six PID loops, calibrated by the simulator layer and not re-tuned here) and defines only
what the task adds: observation, action scaling, reward and termination.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, fields
from functools import cached_property
from typing import TYPE_CHECKING, Any, Literal

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike

from stewart_pin.params import from_dict
from stewart_pin.pid import PAPER_GAINS
from stewart_pin.trajectories import Trajectory, paper_case
from stewart_pin.validation import ParameterError, Range, check_number, require, validate

if TYPE_CHECKING:
    from stewart_pin.simulator import Simulator

ENV_ID = "StewartPID-v0"
AGENT_STEP_S = 0.02
"""Agent sample time (Table 2: 0.02 s)."""
OBS_DIM = 24
"""The paper's observation: displacements, errors, error integrals, currents (6 each)."""
PRIVILEGED_DIM = 12
"""Extra values of ``privileged_observation``: the reference's next two steps per leg."""
PEAK_DIM = 6
"""Further privileged values when the reward has a peak term (``RewardConfig.k_peak`` or
``k_worst_peak``):
each cylinder's running peak weighted error."""

TASK_IDS = {1: "StewartPID-Case1-v0", 2: "StewartPID-Case2-v0"}
"""The tasks ``stewart-pin train`` trains on, one per paper case, registered by :mod:`rl`."""
TRAIN_AGENT_START_S = 4.0
"""The trained tasks' agent start, s: the paper's PID runs the rise, the agent takes over
during the hold at mid stroke (``stewart-pin train --agent-start-s``)."""
TRAIN_EPISODE_STEPS = 800
"""The trained tasks' episode length in agent steps: 4 s to the trajectory's end at 20 s."""
ERROR_SCALE_M = {1: 5e-4, 2: 5e-3}
"""The trained tasks' observation error scale per case, m: the order of the paper's PID peak
error (Section 4.2: 0.45 mm and 5.3 mm), so the observations are O(1) in both cases."""


def make_registered(**kwargs: Any) -> gym.Env:
    """The registered ids' entry point: :class:`StewartPIDEnv` with ``render_mode`` checked
    first. Given the class itself, ``gymnasium.make`` inspects ``render_mode`` before the
    env can (``render_mode=5`` is an AttributeError inside Gymnasium); this function has no
    ``metadata``, so the check is the env's own one-line error. ``"rgb_array_list"`` is the
    ``RenderCollection`` of ``"rgb_array"``, as ``gymnasium.make`` would give."""
    mode = kwargs.get("render_mode")
    if isinstance(mode, str) and mode.endswith("_list"):
        from gymnasium.wrappers import RenderCollection

        base = mode.removesuffix("_list")
        if base in StewartPIDEnv.metadata["render_modes"]:
            return RenderCollection(StewartPIDEnv(**{**kwargs, "render_mode": base}))
    return StewartPIDEnv(**kwargs)


def task_kwargs(case: int) -> dict[str, Any]:
    """The env arguments of the trained task of ``case`` (what ``TASK_IDS[case]`` makes)."""
    scale = ERROR_SCALE_M[case]
    return {
        "case": case,
        "duration_s": 20.0,
        "agent_start_s": TRAIN_AGENT_START_S,
        "obs_scales": {"error_scale_m": scale, "integral_scale_ms": scale},
    }


@dataclass(frozen=True)
class GainBox:
    """The box the 18 normalised actions map onto (Section 4.1 of the paper)."""

    kp: tuple[float, float] = (5000.0, 11000.0)
    """Proportional gain range, mA/m."""
    ki: tuple[float, float] = (0.0, 800.0)
    """Integral gain range, mA/(m s)."""
    kd: tuple[float, float] = (0.0, 400.0)
    """Derivative gain range, mA s/m."""
    scale: Literal["linear", "log"] = "linear"
    """How an action a in [-1, 1] becomes a gain: ``"linear"`` (the paper's reading of
    "scaled"), g = low + (a + 1) / 2 * (high - low); ``"log"``, g = low * (high /
    low)^((a + 1) / 2), so equal action steps are equal gain ratios, as gains are tuned
    (needs every low > 0). The paper's PID ki of 0.1 lies within 1.3e-4 of the linear ki
    box's edge; in a log box [0.1, 800] each decade of ki takes a quarter of the range."""

    def __post_init__(self) -> None:
        validate(self, dict.fromkeys(("kp", "ki", "kd"), Range(ge=0)))
        for name in ("kp", "ki", "kd"):
            lo, hi = getattr(self, name)
            require(self, name, lo < hi, "(low, high) with 0 <= low < high < inf")
            if self.scale == "log":
                require(self, name, lo > 0, "(low, high) with 0 < low for scale 'log'")

    @cached_property
    def _log_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(log low, log high - log low), (18,) each (scale "log")."""
        lo = np.log(self.low)
        return lo, np.log(self.high) - lo

    def to_gains(self, action: np.ndarray) -> np.ndarray:
        """(18,) gains of (18,) actions in [-1, 1] (no checks: see gains_from_action)."""
        u = (action + 1.0) / 2.0
        if self.scale == "log":
            lo, span = self._log_bounds
            return np.exp(lo + u * span)
        return self.low + u * (self.high - self.low)

    def to_action(self, gains: np.ndarray) -> np.ndarray:
        """(18,) actions of (18,) gains in the box: the inverse of :meth:`to_gains`."""
        if self.scale == "log":
            lo, span = self._log_bounds
            u = (np.log(gains) - lo) / span
        else:
            u = (gains - self.low) / (self.high - self.low)
        return np.clip(2.0 * u - 1.0, -1.0, 1.0)

    @cached_property
    def low(self) -> np.ndarray:
        """(18,) lower bounds in action order kp1..6, ki1..6, kd1..6 (read-only)."""
        return _read_only(np.repeat([self.kp[0], self.ki[0], self.kd[0]], 6))

    @cached_property
    def high(self) -> np.ndarray:
        """(18,) upper bounds (read-only)."""
        return _read_only(np.repeat([self.kp[1], self.ki[1], self.kd[1]], 6))


def _read_only(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def gains_from_action(
    action: np.ndarray, box: GainBox
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The one place normalised actions become gains: a in [-1, 1]^18 -> (kp, ki, kd), (6,) each.

    Affine per component, g = low + (a + 1) / 2 * (high - low), or logarithmic (``box.scale``,
    :meth:`GainBox.to_gains`); order kp1..6, ki1..6, kd1..6.
    Raises ParameterError (a ValueError) for a wrong shape, a non-finite value or a value outside [-1, 1].
    """
    if action is None or isinstance(action, str | bytes):
        raise ParameterError(f"action must be 18 numbers in [-1, 1], got {action!r}")
    try:
        raw = np.asarray(action)
    except (TypeError, ValueError):
        raise ParameterError(f"action must be 18 numbers, got {action!r}") from None
    if raw.dtype.kind == "c":  # NumPy would drop the imaginary parts with only a warning
        raise ParameterError(
            f"action must be 18 real numbers, got a complex array of shape {raw.shape}"
        )
    if raw.dtype.kind not in "iuf":
        raise ParameterError(f"action must be 18 numbers, got {action!r}")
    a = raw.astype(np.float64, copy=False)
    if a.shape != (18,):
        raise ParameterError(f"action must have shape (18,), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"action must be finite, got {a}")
    worst = float(np.max(np.abs(a)))
    if worst > 1.0 + 1e-6:
        raise ParameterError(f"action components must lie in [-1, 1]; max |a| = {worst:.6g}")
    a = np.clip(a, -1.0, 1.0)  # only float32 rounding beyond 1 reaches here
    g = box.to_gains(a)
    return g[:6], g[6:12], g[12:]


def action_from_gains(kp: ArrayLike, ki: ArrayLike, kd: ArrayLike, box: GainBox) -> np.ndarray:
    """Inverse of :func:`gains_from_action` (gains broadcast to (6,)); ParameterError outside the box."""
    g = np.concatenate([np.broadcast_to(np.asarray(v, float), (6,)) for v in (kp, ki, kd)])
    if np.any(g < box.low - 1e-9) or np.any(g > box.high + 1e-9):
        raise ParameterError(
            f"gains {g.tolist()} lie outside the box [{box.low.tolist()}, {box.high.tolist()}]"
        )
    return box.to_action(np.clip(g, box.low, box.high))


@dataclass(frozen=True)
class RewardConfig:
    """Coefficients and thresholds of the paper's reward (Section 3, Eq. 18), all configurable.

    Reading of the printed formula (its signs and inequality signs were lost, see
    :class:`StewartPIDEnv`): each thresholded term is ``k * (threshold - x)`` with
    ``k = k_below`` where ``x <= threshold`` (a reward) and ``k = k_above`` beyond it (a
    penalty), so it is continuous and never rises with the error.
    """

    k_e_below: float = 5e5
    """Position-error weight where e_i^2 <= e_threshold_m2 (paper: 5e5)."""
    k_e_above: float = 2e5
    """Position-error weight where e_i^2 > e_threshold_m2 (paper: 2e5)."""
    e_threshold_m2: float = 8e-6
    """Threshold on e_i^2, m^2 (paper: 8e-6, i.e. |e_i| = 2.83 mm)."""
    k_emax: float = 1e5
    """Weight of the maximum squared error penalty (paper: 1e5)."""
    k_cp_below: float = 2e5
    """Coupling weight where |e_m e_n| <= cp_threshold_m2 (paper: 2e5)."""
    k_cp_above: float = 2e5
    """Coupling weight where |e_m e_n| > cp_threshold_m2 (paper: 2e5)."""
    cp_threshold_m2: float = 8e-6
    """Threshold on |e_m e_n|, m^2 (paper: 8e-6)."""
    k_t: float = 100.0
    """Over-travel penalty when isDone fires (paper: 100)."""
    k_peak: float = 0.0
    """Weight of the running-peak penalty, 1/m (the paper: none, 0): each step pays
    ``-k_peak * sum_i max(0, p_i - m_i)`` and then raises the running peak m_i of
    cylinder i's weighted error to p_i, the largest |w_i e_i| within the step on the
    simulator's 1 ms record grid (``Simulator.track_step_peak``: a spike between two agent
    samples counts, as it does in the metrics); m_i starts at the error of the reset. The terms telescope: an episode's sum is ``-k_peak * sum_i (max_t |w_i
    e_i(t)| - |w_i e_i(reset)|)``, t over the 1 ms grid, the per-cylinder peak error that the 20 % bar measures,
    which the paper's per-step terms barely see (a 0.03 mm spike over 2 of 800 steps).
    With ``privileged_observation`` the critic is given the running peaks (the term is
    Markov only with them)."""
    k_worst_peak: float = 0.0
    """Weight of the worst-cylinder running-peak penalty, 1/m (the paper: none, 0): each
    step pays ``-k_worst_peak`` times the rise of ``max_i m_i`` (the running peaks of
    ``k_peak``), so an episode's sum is ``-k_worst_peak * (max_t max_i |w_i e_i(t)| -
    max_i |w_i e_i(reset)|)``: with the ``--reward-weights pid`` weights the worst
    cylinder's peak relative to its PID peak, which is the bar's measure (every cylinder
    at least 20 % below). A sum over cylinders (``k_peak``) instead trades one cylinder's
    peak for the others'."""
    peak_floor_m: float = 0.0
    """Floor of the running peaks of ``k_peak`` and ``k_worst_peak``, weighted m (0: none):
    m_i starts at ``max(peak_floor_m, |w_i e_i(reset)|)``, so only a peak beyond the floor
    is paid for (a hinge), and an episode's ``k_peak`` sum is ``-k_peak * sum_i max(0,
    max_t |w_i e_i(t)| - peak_floor_m)`` (for a reset error below the floor). With the
    ``--reward-weights pid`` weights every cylinder's PID peak is ``sqrt(e_threshold_m2)``
    (2.83 mm), so a floor of 0.8 of it (2.26 mm) is the 20 % bar: a policy meeting the
    bar on every cylinder pays nothing, and the part of the motion-start peaks that no
    gains avoid drops out of the return."""
    k_excess: float = 0.0
    """Weight of the excess penalty, 1/m (the paper: none, 0): each step pays
    ``-k_excess * sum_i max(0, p_i - excess_level_m)``, p_i the largest |w_i e_i| within
    the step on the simulator's 1 ms record grid (as for ``k_peak``). A hinge at a level:
    with ``excess_level_m`` at the 20 % bar (0.8 of the weighted PID peak; with the
    ``--reward-weights pid`` weights every cylinder's is ``0.8 * sqrt(e_threshold_m2)``,
    2.26 mm) a step pays nothing unless some cylinder's error rises above the bar inside
    it, and a spike between two agent samples is paid for, for as long as it lasts. Unlike
    the running-peak terms it depends on the step alone (Markov without the peaks in the
    observation), so every excursion above the level pays, not only a new maximum."""
    excess_level_m: float = 0.0
    """The level of ``k_excess``, weighted m."""
    error_weights: tuple[float, ...] = (1.0,) * 6
    """Per-cylinder weights w_i: the reward sees w_i e_i instead of e_i (the paper: all 1).
    Weights of 1 / (each cylinder's PID peak error) make the reward care about every
    cylinder's error relative to its own baseline, as the per-cylinder bars do."""

    @property
    def running_peaks(self) -> bool:
        """Whether a running-peak term (``k_peak``, ``k_worst_peak``) is on: the env then
        keeps each episode's running peaks (and the privileged observation carries them)."""
        return self.k_peak > 0 or self.k_worst_peak > 0

    @property
    def step_peaks(self) -> bool:
        """Whether a term needs each step's peak error on the 1 ms grid (the running-peak
        terms and ``k_excess``): single-env only, the vector env samples the agent steps."""
        return self.running_peaks or self.k_excess > 0

    def __post_init__(self) -> None:
        # bounded so that every reward stays finite for any error a stroke allows
        coefficient, threshold = Range(ge=0, le=1e12), Range(ge=0, le=1.0)
        ranges = {f.name: coefficient for f in fields(self)}
        ranges.update(e_threshold_m2=threshold, cp_threshold_m2=threshold)
        ranges["error_weights"] = Range(ge=0, le=1e4)
        ranges["peak_floor_m"] = Range(ge=0, le=1.0)  # weighted m: far beyond any stroke
        ranges["excess_level_m"] = Range(ge=0, le=1.0)
        validate(self, ranges)
        require(
            self, "error_weights", len(self.error_weights) == 6, "six values (one per cylinder)"
        )


_PAIRS = np.triu_indices(6, k=1)  # the 15 pairs m < n
REWARD_TERMS = ("position", "max_error", "coupling", "over_travel")
"""The reward's terms, in ``info`` as ``reward/<term>``."""


def thresholded(x: np.ndarray, threshold: float, k_below: float, k_above: float) -> np.ndarray:
    """k * (threshold - x), k = k_below where x <= threshold else k_above."""
    return np.where(x <= threshold, k_below, k_above) * (threshold - x)


def weighted_abs_error_m(error_m: np.ndarray, cfg: RewardConfig) -> np.ndarray:
    """|w_i e_i| per cylinder, m: what the reward's terms see."""
    return np.abs(np.asarray(error_m, dtype=float) * np.asarray(cfg.error_weights))


def reward_terms(
    error_m: np.ndarray,
    done: bool,
    cfg: RewardConfig,
    peaks_m: tuple[np.ndarray, np.ndarray] | None = None,
    step_peak_m: np.ndarray | None = None,
) -> dict[str, float]:
    """The four reward terms for six position errors (m); their sum is the step reward.
    ``peaks_m``: each cylinder's running peak weighted error before and after this step,
    m (None: unchanged). With ``cfg.k_peak > 0`` a term "peak", ``-k_peak * sum(after -
    before)``; with ``cfg.k_worst_peak > 0`` a term "worst_peak", ``-k_worst_peak *
    (max(after) - max(before))``. ``step_peak_m``: each cylinder's largest weighted |e|
    within the step, m (None: none above any level); with ``cfg.k_excess > 0`` a term
    "excess", ``-k_excess * sum(max(0, step_peak_m - excess_level_m))``."""
    error_m = np.asarray(error_m, dtype=float) * np.asarray(cfg.error_weights)
    e2 = error_m**2
    coupling = np.abs(error_m[_PAIRS[0]] * error_m[_PAIRS[1]])
    terms = {
        "position": float(
            np.sum(thresholded(e2, cfg.e_threshold_m2, cfg.k_e_below, cfg.k_e_above))
        ),
        "max_error": float(-cfg.k_emax * np.max(e2)),
        "coupling": float(
            np.sum(thresholded(coupling, cfg.cp_threshold_m2, cfg.k_cp_below, cfg.k_cp_above))
        ),
        "over_travel": float(-cfg.k_t * float(done)),
    }
    if cfg.running_peaks:  # (the paper's reward allocates nothing here)
        before, after = (np.zeros(6), np.zeros(6)) if peaks_m is None else peaks_m
        if cfg.k_peak > 0:
            terms["peak"] = -cfg.k_peak * float(np.sum(after - before))
        if cfg.k_worst_peak > 0:
            terms["worst_peak"] = -cfg.k_worst_peak * float(np.max(after) - np.max(before))
    if cfg.k_excess > 0:
        above = 0.0 if step_peak_m is None else np.maximum(step_peak_m - cfg.excess_level_m, 0.0)
        terms["excess"] = -cfg.k_excess * float(np.sum(above))
    return terms


@dataclass(frozen=True)
class ObservationScales:
    """Normalisation of the 24 observations: o = (raw - offset) / scale, then clipped."""

    delta_l_offset_m: float = 0.15
    """Subtracted from the piston displacements: mid stroke, m."""
    delta_l_scale_m: float = 0.15
    """Half the stroke, m: displacements in [0, 0.3] map to [-1, 1]."""
    error_scale_m: float = 0.005
    """Errors of 5 mm (the paper's case-2 PID peak) map to 1."""
    integral_scale_ms: float = 0.005
    """Error integrals of 5 mm s map to 1."""
    current_scale_ma: float = 40.0
    """The valve's rated current: currents map to [-1, 1]."""
    clip: float = 10.0
    """Normalised observations are clipped to [-clip, clip] (the observation box)."""

    def __post_init__(self) -> None:
        scale = Range(gt=0, le=1e6)
        ranges = {f.name: scale for f in fields(self)}
        ranges["delta_l_offset_m"] = Range(ge=-10.0, le=10.0)
        ranges["clip"] = Range(gt=0, le=1e6)  # the float32 observation box
        validate(self, ranges)


def _config(cls: type, value: Any, name: str) -> Any:
    """A config dataclass given as itself, a dict of its fields or None (its defaults)."""
    if isinstance(value, cls):
        return value
    if value is None:
        return cls()
    if not isinstance(value, dict):
        raise ParameterError(f"{name} = {value!r} must be a {cls.__name__} or a dict of its fields")
    return from_dict(cls, value)


class StewartPIDEnv(gym.Env):
    """Gain scheduling of six PID position loops on an electro-hydraulic Stewart platform.

    ## Description
    Kong et al. (2025) let a DDPG agent set, every 0.02 s, the proportional, integral and
    derivative gains of the six cylinders' PID controllers while the platform tracks a
    pose trajectory (the paper's two cases: a rise to mid stroke, then the same sinusoid
    on all six pose inputs from t = 5 s). The plant is the project's coupled simulator
    (Pinocchio closed-chain dynamics, valve-controlled cylinders); the PID loops run
    inside it, sampled at the simulator's PID period, with the gains held over each
    agent step.

    ## Action Space
    ``Box(-1, 1, (18,), float32)``: normalised gains in the order kp1..kp6, ki1..ki6,
    kd1..kd6, mapped affinely (:func:`gains_from_action`, the only place) onto
    kp in [5000, 11000] mA/m, ki in [0, 800] mA/(m s), kd in [0, 400] mA s/m
    (``gain_box``; ``GainBox(scale="log")`` maps them logarithmically instead). Actions
    outside [-1, 1] raise ValueError; they are not clipped.

    ## Observation Space
    ``Box(-clip, clip, (24,), float32)``, the paper's 24 values normalised by
    ``obs_scales`` (shown with the default scales):

    ========  =====================================  ================================
    index     quantity (unit)                        normalisation
    ========  =====================================  ================================
    0-5       piston displacements ΔL_i (m)          (ΔL - 0.15) / 0.15
    6-11      errors e_i = ΔL_ref,i - ΔL_i (m)        e / 0.005
    12-17     error integrals of the PID (m s)       ∫e / 0.005
    18-23     valve currents (mA)                    I / 40
    ========  =====================================  ================================

    ## Rewards
    Per step, with the errors e_i (m) after the step (the paper's Eq. 18, terms in
    ``info`` as ``reward/<term>``)::

        position    = sum_i  k_e(e_i^2)    * (8e-6 - e_i^2),  k_e  = 5e5 if e_i^2 <= 8e-6 else 2e5
        max_error   = -1e5 * max_i e_i^2
        coupling    = sum_{m<n} k_cp * (8e-6 - |e_m e_n|),    k_cp = 2e5 both sides
        over_travel = -100 * isDone
        peak        = -k_peak * sum_i max(0, p_i - m_i)   (k_peak > 0 only, not the paper's;
                      p_i: the step's largest |e_i| on the 1 ms grid, m_i: their running peak)
        worst_peak  = -k_worst_peak * (max_i m_i' - max_i m_i)  (k_worst_peak > 0 only; m_i' after the step)

    Reading (REFERENCE.md): the paper's formula lost its signs and inequality signs; its
    text says each thresholded term rewards below its threshold and penalises above it,
    and larger errors must never raise the reward. Writing each thresholded term as
    ``k * (threshold - x)`` satisfies both, keeps every printed coefficient, and is
    continuous at the threshold. Under it a step with all errors at zero earns
    6 * 4 + 15 * 1.6 = 48, so a 1000-step episode is bounded by 48 000, consistent with
    the paper's converged episode reward of about 40 000. ``max(e_i^2)`` is read as the
    maximum over the six cylinders at the step (the Σ over i printed before it would
    otherwise count the same maximum six times). All coefficients and thresholds are
    fields of :class:`RewardConfig` (``reward``), as are per-cylinder error weights w_i
    (``error_weights``, all 1 as in the paper): with them every e_i above reads w_i e_i.

    ## Starting State
    ``reset`` restarts the simulator at the trajectory's start (all ΔL = 0 at t = 0 for
    the paper's cases, at rest under load). With ``agent_start_s > 0`` the simulator is
    first run to that time under ``warmup_gains`` (the paper's PID by default) and the
    agent's episode starts there; that warm-up is computed once per env and copied. The
    plant is deterministic: the seed only seeds ``np_random`` (unused by the dynamics),
    so the same seed (or any seed) gives the same episode for the same actions.

    ## Episode End
    Termination (the paper's isDone): any ΔL_i < 0 or ΔL_i > 0.3 m (``stroke_limits_m``)
    by more than ``stroke_tolerance_m`` (0.1 mm). The tolerance is needed because the
    paper's episode starts on the limit (all ΔL = 0): under load the cylinders settle by
    a few nanometres before the valves open, and a strict test would end every episode at
    its first step; 0.1 mm still catches any real over-travel. Termination happens
    also on a :class:`~stewart_pin.simulator.SimulationError` raised inside ``step``
    (``info["failure"]`` holds its message, the step earns the over-travel penalty, and
    the observation is the last valid one). Truncation: at the end of the trajectory
    (``duration_s`` must be a whole number of agent steps, else ValueError at
    construction), and by the ``TimeLimit`` set at registration (``max_episode_steps``).
    A step after the episode ended (on the unwrapped env) simulates nothing: it returns
    the last observation, reward 0 and the same ``terminated``/``truncated`` again, until
    ``reset``.

    ## Info
    ``reset`` and ``step`` return the same keys (at ``reset`` the reward terms are 0 and
    the gains are ``warmup_gains``):

    * ``reward/position``, ``reward/max_error``, ``reward/coupling``,
      ``reward/over_travel`` (float): the step's reward terms, summing to the reward
      (and ``reward/peak``, ``reward/worst_peak`` where ``RewardConfig.k_peak``,
      ``k_worst_peak`` > 0);
    * ``t_s`` (float): simulated time after the step, s;
    * ``delta_l_m``, ``reference_delta_l_m``, ``error_m`` (6,): piston displacements,
      their reference and the errors e_i = reference − ΔL, m;
    * ``current_ma`` (6,): the valve currents the PIDs hold, mA;
    * ``kp``, ``ki``, ``kd`` (6,): the gains held over the step, mA/m, mA/(m s), mA s/m;
    * ``failure`` (str), only on a terminating step: why (stroke limit or simulation error).

    ## Registered tasks
    ``StewartPID-v0``: the arguments' defaults (case 1, the agent from t = 0, 1000 steps).
    ``StewartPID-Case1-v0`` and ``StewartPID-Case2-v0`` (:data:`TASK_IDS`): the tasks
    ``stewart-pin train`` trains on with its defaults (:func:`task_kwargs`: the agent from
    t = 4 s, 800-step episodes to the trajectory's end, the case's error scale, the
    paper's reward). Each has ``spec.reward_threshold``: the return the paper's fixed PID
    earns on that task's episode (a policy above it out-scores the baseline).
    ``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")`` gives
    :class:`rl.vector_env.StewartPIDVectorEnv` (N plants stepped in one compiled call).

    ## Rendering
    ``render_mode="rgb_array"``: ``render()`` returns a (480, 480, 3) uint8 image of the
    platform (legs coloured by |error|, the reference pose dashed). ``render_mode="human"``:
    a meshcat viewer on 127.0.0.1 (its URL is printed as ``<env id> viewer: <url>``,
    ``env.unwrapped.viewer_url``), updated at every ``reset`` and ``step``; ``close()``
    stops its server and closes every file and socket it opened.

    ## Copying
    The env can be pickled and deep-copied at any time (the Pinocchio model is rebuilt on
    unpickling); a copy continues exactly as the original would.

    ## Arguments
    ``gymnasium.make("StewartPID-v0", **kwargs)`` with

    * ``case`` (int, 1): the paper's case 1 (low) or 2 (high); ignored if ``trajectory``.
    * ``trajectory`` (Trajectory | None): any reference trajectory.
    * ``duration_s`` (float | None): length of the paper case's trajectory, s (None: 20 s).
    * ``agent_start_s`` (float, 0): time from which the agent sets the gains, s.
    * ``warmup_gains`` (tuple, paper PID): (kp, ki, kd) used before ``agent_start_s``.
    * ``gain_box`` (GainBox | dict): action box. ``reward`` (RewardConfig | dict).
    * ``obs_scales`` (ObservationScales | dict). ``stroke_limits_m`` ((0.0, 0.3)),
      ``stroke_tolerance_m`` (1e-4).
    * ``simulator_kwargs`` (dict): passed to the Simulator (``actuator``, ``geometry``,
      ``inertia``, ``config``: the plant as calibrated by the simulator layer by default).
    * ``controller`` (str, ``"pid"``): the controller whose PID gains the agent schedules
      (:mod:`stewart_pin.controllers`): ``"pid"`` (the paper's), ``"pid+ff"``,
      ``"pid+ff+load"`` or ``"pid+ff+load+preview"`` (the gains act around that
      feedforward, which the agent does not see or change). ``controller_params`` (dict |
      None): the controller's model of the plant, the sections of a ``--params`` file
      (None: the plant's), and a ``controller`` section for its options (``preview_s``).
    * ``record`` (bool, False): keep the whole run in the simulator (``env.simulator.recording()``).
    * ``render_mode`` (None, "rgb_array" or "human").
    * ``privileged_observation`` (bool, False): append 12 values after the paper's 24 that
      a deployed policy would not be given but a critic may be (an asymmetric
      actor-critic, Pinto et al. 2018; ``DDPGConfig.actor_inputs`` = 24 keeps the actor
      on the paper's observation): for each leg, the reference displacement change over
      the next agent step (indices 24-29) and over the one after (30-35), divided by
      ``obs_scales.error_scale_m``. The trajectory is known in advance, so these are
      exact; they explain the part of the next errors that the paper's observation
      cannot (the reference's velocity). With a peak term in the reward
      (``RewardConfig.k_peak`` or ``k_worst_peak`` > 0), 6 more (36-41): each cylinder's running peak
      |w_i e_i| over the episode so far, in error scales.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": round(1 / AGENT_STEP_S)}

    def __init__(
        self,
        case: int = 1,
        trajectory: Trajectory | None = None,
        duration_s: float | None = None,
        agent_start_s: float = 0.0,
        warmup_gains: tuple[float, float, float] = (
            float(PAPER_GAINS.kp[0]),
            float(PAPER_GAINS.ki[0]),
            float(PAPER_GAINS.kd[0]),
        ),
        gain_box: GainBox | dict | None = None,
        reward: RewardConfig | dict | None = None,
        obs_scales: ObservationScales | dict | None = None,
        stroke_limits_m: tuple[float, float] = (0.0, 0.3),
        stroke_tolerance_m: float = 1e-4,
        simulator_kwargs: dict[str, Any] | None = None,
        record: bool = False,
        controller: str = "pid",
        controller_params: dict | None = None,
        render_mode: str | None = None,
        privileged_observation: bool = False,
    ) -> None:
        super().__init__()
        if render_mode is not None and (
            not isinstance(render_mode, str) or render_mode not in self.metadata["render_modes"]
        ):
            raise ParameterError(
                f"render_mode = {render_mode!r}; expected None or one of {self.metadata['render_modes']}"
            )
        self.render_mode = render_mode
        if trajectory is None:
            trajectory = paper_case(case) if duration_s is None else paper_case(case, duration_s)
        elif not isinstance(trajectory, Trajectory):
            raise ParameterError(f"trajectory = {trajectory!r} must be a Trajectory")
        self.trajectory = trajectory
        self.case = case
        self.gain_box = _config(GainBox, gain_box, "gain_box")
        self.reward_config = _config(RewardConfig, reward, "reward")
        self.obs_scales = _config(ObservationScales, obs_scales, "obs_scales")
        try:
            lo, hi = (check_number("StewartPIDEnv", "stroke_limits_m", v) for v in stroke_limits_m)
        except (TypeError, ValueError):
            raise ParameterError(
                f"StewartPIDEnv.stroke_limits_m = {stroke_limits_m!r} must be two finite numbers"
            ) from None
        if not lo < hi:
            raise ParameterError(f"stroke_limits_m = {stroke_limits_m} must be increasing")
        self.stroke_limits_m = (float(lo), float(hi))
        check_number("StewartPIDEnv", "stroke_tolerance_m", stroke_tolerance_m)
        if not 0.0 <= stroke_tolerance_m < (hi - lo) / 2:
            raise ParameterError(
                f"stroke_tolerance_m = {stroke_tolerance_m} must lie in [0, {(hi - lo) / 2})"
            )
        self.stroke_tolerance_m = float(stroke_tolerance_m)
        check_number("StewartPIDEnv", "agent_start_s", agent_start_s)
        if not 0.0 <= agent_start_s < trajectory.duration_s:
            raise ParameterError(
                f"agent_start_s = {agent_start_s} must lie in [0, duration {trajectory.duration_s}) s"
            )
        config = (simulator_kwargs or {}).get("config")
        step_s = getattr(config, "agent_step_s", AGENT_STEP_S)
        for name, value in (
            ("agent_start_s", agent_start_s),
            ("duration_s - agent_start_s", trajectory.duration_s - agent_start_s),
        ):
            steps = value / step_s
            if abs(steps - round(steps)) > 1e-6:
                raise ParameterError(
                    f"{name} = {value!r} s is not a whole number of agent steps "
                    f"({step_s} s); use a multiple of {step_s} s"
                )
        self.agent_start_s = float(agent_start_s)
        if not isinstance(warmup_gains, tuple | list | np.ndarray) or len(warmup_gains) != 3:
            raise ParameterError(f"warmup_gains = {warmup_gains!r} must be (kp, ki, kd)")
        self.warmup_gains = tuple(
            float(check_number("StewartPIDEnv", f"warmup_gains[{k}]", g, Range(ge=0)))
            for k, g in enumerate(warmup_gains)
        )
        self.simulator_kwargs = dict(simulator_kwargs or {})
        self.record = bool(record)
        from stewart_pin.controllers import controller_from_dict

        # checked here, before any simulation (an unknown name or a bad model is a ValueError)
        kw = self.simulator_kwargs
        self.controller = controller_from_dict(
            controller,
            controller_params,
            actuator=kw.get("actuator"),
            inertia=kw.get("inertia"),
            geometry=trajectory.geometry,
            simulator=kw.get("config"),
        )

        if not isinstance(privileged_observation, bool | np.bool_):
            raise ParameterError(
                f"privileged_observation = {privileged_observation!r} must be True or False"
            )
        self.privileged_observation = bool(privileged_observation)
        self._peak_term = self.reward_config.running_peaks
        # the peak and excess terms see the simulator's spikes between agent samples
        self._track_step_peak = self.reward_config.step_peaks
        self.obs_dim = OBS_DIM + (
            PRIVILEGED_DIM + (PEAK_DIM if self._peak_term else 0)
            if self.privileged_observation
            else 0
        )
        clip = self.obs_scales.clip
        self.observation_space = gym.spaces.Box(-clip, clip, (self.obs_dim,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (18,), np.float32)

        self._sim: Simulator | None = None  # built lazily: the plant is the expensive part
        self._start: Simulator | None = (
            None  # simulator state at agent_start_s, copied at every reset
        )
        self._last_obs = np.zeros(self.obs_dim, np.float32)
        self._ended: tuple[bool, bool] | None = None  # (terminated, truncated) once over
        self._last_info: dict[str, Any] = {}
        self._peak_m = np.zeros(6)  # running peak |w_i e_i| of the episode (k_peak > 0)
        self._preview_memo: tuple[Any, dict[tuple[float, float, float], np.ndarray]] = (
            None,
            {},
        )  # _privileged's values by time, for the trajectory they were computed on
        self._viewer: Any = None  # render_mode "human": the meshcat viewer, started on first use

    # ------------------------------------------------------------------ simulator access
    def _make_simulator(self) -> Simulator:
        from stewart_pin.simulator import Simulator

        sim = Simulator(
            self.trajectory, record=self.record, controller=self.controller, **self.simulator_kwargs
        )
        sim.track_step_peak = self._track_step_peak
        return sim

    def _starting_simulator(self) -> Simulator:
        if self._start is None:
            sim = self._make_simulator()
            sim.reset()
            kp, ki, kd = (np.full(6, g) for g in self.warmup_gains)
            while sim.t_s < self.agent_start_s - 1e-9:
                sim.step(kp, ki, kd)
            self._start = sim
        # the Pinocchio model and the controller's reference tables are read-only here:
        # share them, copy the states
        start = self._start
        return copy.deepcopy(start, {id(start.model): start.model, id(start._plans): start._plans})

    def _observation(self) -> np.ndarray:
        s, sim = self.obs_scales, self._sim
        assert sim is not None, "call reset() first"
        raw = np.concatenate(
            [
                (sim.delta_l_m - s.delta_l_offset_m) / s.delta_l_scale_m,
                sim.error_m / s.error_scale_m,
                sim.error_integral_ms / s.integral_scale_ms,
                sim.current_ma / s.current_scale_ma,
            ]
        )
        if self.privileged_observation:
            raw = np.concatenate([raw, self._privileged(sim)])
            if self._peak_term:
                raw = np.concatenate([raw, self._peak_m / s.error_scale_m])
        return np.clip(raw, -s.clip, s.clip).astype(np.float32)

    def _privileged(self, sim: Simulator) -> np.ndarray:
        """The reference's displacement change over the next agent step and the one after,
        per leg, in error scales: what the next errors depend on and the paper's 24
        observations do not show (see ``privileged_observation``)."""
        return self.reference_preview(sim.t_s, sim.config.agent_step_s)

    def reference_preview(self, t_s: float, agent_step_s: float) -> np.ndarray:
        """(12,) the privileged observation's tail at time ``t_s`` (s), unclipped: the
        reference ΔL's change from ``t_s`` to ``t_s + agent_step_s`` and on to
        ``t_s + 2 agent_step_s`` per leg, over ``obs_scales.error_scale_m`` (read-only)."""
        # memoised per (trajectory, time): every episode visits the same agent times, and
        # the inverse kinematics of 3 poses cost more than the simulator's step
        trajectory, memo = self._preview_memo
        if trajectory is not self.trajectory:
            self._preview_memo = (self.trajectory, {})
            memo = self._preview_memo[1]
        key = (t_s, agent_step_s, self.obs_scales.error_scale_m)
        tail = memo.get(key)
        if tail is None:
            ahead = self.trajectory.delta_l(t_s + agent_step_s * np.arange(3.0))
            tail = np.diff(ahead, axis=0).ravel() / self.obs_scales.error_scale_m
            tail.setflags(write=False)
            memo[key] = tail
        return tail

    def _outside(self, delta_l_m: np.ndarray) -> np.ndarray:
        lo, hi = self.stroke_limits_m
        tol = self.stroke_tolerance_m
        return (delta_l_m < lo - tol) | (delta_l_m > hi + tol)

    # ------------------------------------------------------------------ Gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._sim = self._starting_simulator()
        self._peak_m = np.maximum(
            weighted_abs_error_m(self._sim.error_m, self.reward_config),
            self.reward_config.peak_floor_m,
        )
        self._last_obs = self._observation()
        self._ended = None
        kp, ki, kd = (np.full(6, g) for g in self.warmup_gains)
        self._last_info = self._info(dict.fromkeys(self._reward_terms, 0.0), kp, ki, kd)
        if self.render_mode == "human":
            self.render()
        return self._last_obs.copy(), dict(self._last_info)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._sim is None:
            raise RuntimeError("call reset() before step()")
        kp, ki, kd = gains_from_action(action, self.gain_box)
        if self._ended is not None:  # past the end: nothing to simulate, same flags again
            info = {**self._last_info, **{f"reward/{k}": 0.0 for k in self._reward_terms}}
            return self._last_obs.copy(), 0.0, self._ended[0], self._ended[1], info
        from stewart_pin.simulator import SimulationError

        sim = self._sim
        failure = None
        try:
            sim.step(kp, ki, kd)
        except SimulationError as exc:
            failure = str(exc)
        if failure is None:
            done = bool(np.any(self._outside(sim.delta_l_m)))
            peaks = now = None
            if self._track_step_peak:
                now = weighted_abs_error_m(sim.step_peak_abs_error_m, self.reward_config)
            if self._peak_term:
                assert now is not None
                peaks = (self._peak_m, np.maximum(self._peak_m, now))
                self._peak_m = peaks[1]
            terms = reward_terms(sim.error_m, done, self.reward_config, peaks, now)
            self._last_obs = self._observation()
        else:
            done = True
            terms = {
                **dict.fromkeys(self._reward_terms, 0.0),
                "over_travel": -self.reward_config.k_t,
            }
        reward = float(sum(terms.values()))
        truncated = (not done) and sim.t_s >= self.trajectory.duration_s - 1e-9
        info = self._info(terms, kp, ki, kd)
        if failure is not None:
            info["failure"] = failure
        elif done:
            lo, hi = self.stroke_limits_m
            info["failure"] = (
                f"stroke limit [{lo}, {hi}] m left at t = {sim.t_s:.2f} s: "
                + ", ".join(
                    f"cylinder {i + 1} at {d * 1e3:.3f} mm"
                    for i, d in enumerate(sim.delta_l_m)
                    if self._outside(sim.delta_l_m)[i]
                )
            )
        if done or truncated:
            self._ended = (done, truncated)
        self._last_info = info
        if self.render_mode == "human":
            self.render()
        return self._last_obs.copy(), reward, done, truncated, dict(info)

    def render(self) -> np.ndarray | None:
        """``"rgb_array"``: an image of the platform now; ``"human"``: update the viewer."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode to make()")
            return None
        if self._sim is None:
            raise RuntimeError("call reset() before render()")
        sim = self._sim
        pose, reference = sim.state[0:6].copy(), self.trajectory.pose(sim.t_s)
        if self.render_mode == "rgb_array":
            from viz.render import platform_rgb

            return platform_rgb(
                sim.geometry,
                pose,
                reference,
                error_m=sim.error_m,
                title=f"{self.trajectory.name}  t = {sim.t_s:.2f} s",
            )
        if self._viewer is None:
            from viz.render import MeshcatEnvViewer

            name = self.spec.id if self.spec is not None else type(self).__name__
            self._viewer = MeshcatEnvViewer(sim.model, name=name)
        self._viewer.show(pose, reference)
        return None

    @property
    def viewer_url(self) -> str | None:
        """The meshcat page of ``render_mode="human"`` once it has rendered, else None."""
        return None if self._viewer is None else self._viewer.web_url

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        super().close()

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_viewer"] = None  # a copy does not share (or own) the viewer's server
        return state

    def _info(
        self, terms: dict[str, float], kp: ArrayLike, ki: ArrayLike, kd: ArrayLike
    ) -> dict[str, Any]:
        sim = self._sim
        assert sim is not None, "call reset() first"
        info: dict[str, Any] = {f"reward/{k}": v for k, v in terms.items()}
        info.update(
            t_s=float(sim.t_s),
            delta_l_m=np.array(sim.delta_l_m, dtype=float),
            reference_delta_l_m=np.array(sim.reference_delta_l_m, dtype=float),
            error_m=np.array(sim.error_m, dtype=float),
            current_ma=np.array(sim.current_ma, dtype=float),
        )
        info.update(
            kp=np.array(kp, dtype=float), ki=np.array(ki, dtype=float), kd=np.array(kd, dtype=float)
        )
        return info

    @property
    def _reward_terms(self) -> tuple[str, ...]:
        """The reward's terms in this env: REWARD_TERMS, then "peak", "worst_peak" and
        "excess" where their weights are > 0."""
        c = self.reward_config
        return (
            REWARD_TERMS
            + (("peak",) if c.k_peak > 0 else ())
            + (("worst_peak",) if c.k_worst_peak > 0 else ())
            + (("excess",) if c.k_excess > 0 else ())
        )

    @property
    def simulator(self) -> Simulator | None:
        """The running simulator (for recordings after an episode)."""
        return self._sim
