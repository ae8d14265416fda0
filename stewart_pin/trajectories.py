"""Reference trajectories of the platform pose, and the paper's two cases.

A :class:`Trajectory` starts at the home pose (every ΔL = 0), rises smoothly to the
mid-stroke pose, holds there and, from ``motion_start_s``, adds a sum of motion
components to the six pose coordinates (x, y, z − z_mid in m; φ, γ, θ in rad):

* :class:`Sine` — per-degree-of-freedom amplitude, angular frequency and phase;
* :class:`Chirp` — a linear frequency sweep per degree of freedom.

:func:`sine_family` draws seeded sums of sines around a paper case (amplitudes and
frequencies scaled from the case's), keeping only draws that the stroke check admits:
the validation and held-out trajectories of the experiments (``rl/experiment.py``).

The rise
--------
The paper holds the z reference at the mid pose from t = 0, a 0.166 m step that drives
every valve into saturation.  The tracking errors it reports are over the sinusoidal
phase (t ≥ 5 s), which a step-free rise does not change, so the rise here is a quintic
("minimum-jerk") blend from home to mid pose over ``rise_s`` (3 s by default: peak piston
speed 0.094 m/s, within what the valves deliver at a fraction of the rated current),
followed by a hold until the motion starts.

Before a run, :meth:`Trajectory.check` samples the piston displacements and rejects a
trajectory that leaves the stroke, saying which cylinder, by how much and when.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from stewart_pin import kinematics
from stewart_pin.params import Geometry, ParameterError
from stewart_pin.validation import Range, check_number

__all__ = [
    "Sine",
    "Chirp",
    "Trajectory",
    "TrajectoryError",
    "paper_case",
    "paper_sine",
    "PAPER_CASES",
    "SineFamily",
    "sine_family",
    "trajectory_to_dict",
    "trajectory_from_dict",
]


class TrajectoryError(ParameterError):
    """A trajectory is malformed (shape, non-finite value, negative duration)."""


MAX_AMPLITUDE = 10.0
"""Largest motion amplitude, m or rad (a platform moves centimetres; beyond this is a typo)."""
MAX_RATE = 1e4
"""Largest frequency, rad/s or Hz (far above the valve's 80 Hz; keeps ω t finite)."""


def _six(value: ArrayLike, name: str, limit: float = np.inf) -> tuple[float, ...]:
    try:
        if isinstance(value, str | bytes) or np.asarray(value).dtype.kind in "bc":
            raise TypeError  # booleans, and complex values NumPy would cast with a warning
        arr = np.broadcast_to(np.asarray(value, dtype=float), (6,))
    except (TypeError, ValueError):
        raise TrajectoryError(f"{name} = {value!r} must be six real numbers or one") from None
    if not np.all(np.isfinite(arr)):
        raise TrajectoryError(f"{name} = {value!r} must be finite")
    if np.any(np.abs(arr) > limit):
        raise TrajectoryError(f"{name} = {value!r} must lie within ±{limit:g}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class Sine:
    """``a_j sin(ω_j t' + φ_j)`` on pose coordinate j, t' = t − motion start."""

    amplitude: tuple[float, ...]
    """Six amplitudes: m for x, y, z; rad for φ, γ, θ."""
    frequency_rad_s: tuple[float, ...]
    """Six angular frequencies ω_j, rad/s."""
    phase_rad: tuple[float, ...] = (0.0,) * 6
    """Six phases φ_j, rad."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", _six(self.amplitude, "Sine.amplitude", MAX_AMPLITUDE))
        object.__setattr__(
            self, "frequency_rad_s", _six(self.frequency_rad_s, "Sine.frequency_rad_s", MAX_RATE)
        )
        object.__setattr__(self, "phase_rad", _six(self.phase_rad, "Sine.phase_rad", 1e6))
        if any(w < 0 for w in self.frequency_rad_s):
            raise TrajectoryError(f"Sine.frequency_rad_s = {self.frequency_rad_s} must be >= 0")

    def offset(self, tp: np.ndarray) -> np.ndarray:
        """Pose offset at motion times ``tp`` (N,), shape (N, 6)."""
        return self.offset_rates(tp)[0]

    def offset_rates(self, tp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(offset, its first and second time derivatives) at motion times ``tp``, (N, 6) each."""
        a, w, p = (np.asarray(v) for v in (self.amplitude, self.frequency_rad_s, self.phase_rad))
        arg = w * tp[:, None] + p
        s, c = np.sin(arg), np.cos(arg)
        return a * s, a * w * c, -a * w**2 * s


@dataclass(frozen=True)
class Chirp:
    """Linear sweep ``a_j sin(2π (f0 t' + (f1 − f0) t'² / (2 T)))``, frequency f0 → f1 over T."""

    amplitude: tuple[float, ...]
    """Six amplitudes: m for x, y, z; rad for φ, γ, θ."""
    start_hz: float
    """f0, frequency at the motion start, Hz."""
    end_hz: float
    """f1, frequency after ``sweep_s``, Hz (held beyond)."""
    sweep_s: float
    """T, sweep duration, s."""

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "amplitude", _six(self.amplitude, "Chirp.amplitude", MAX_AMPLITUDE)
        )
        for name, rng in (
            ("start_hz", Range(ge=0, le=MAX_RATE)),
            ("end_hz", Range(ge=0, le=MAX_RATE)),
            ("sweep_s", Range(gt=0, le=1e6)),
        ):
            check_number("Chirp", name, getattr(self, name), rng, error=TrajectoryError)
        values = (self.start_hz, self.end_hz, self.sweep_s)
        if not (
            np.all(np.isfinite(values))
            and self.start_hz >= 0
            and self.end_hz >= 0
            and self.sweep_s > 0
        ):
            raise TrajectoryError(
                f"Chirp needs finite start_hz >= 0, end_hz >= 0, sweep_s > 0; got "
                f"{self.start_hz}, {self.end_hz}, {self.sweep_s}"
            )

    def offset(self, tp: np.ndarray) -> np.ndarray:
        return self.offset_rates(tp)[0]

    def offset_rates(self, tp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(offset, its first and second time derivatives) at motion times ``tp``, (N, 6) each."""
        f0, f1, sweep = self.start_hz, self.end_hz, self.sweep_s
        ts = np.minimum(tp, sweep)
        phase = 2 * np.pi * (f0 * ts + (f1 - f0) * ts**2 / (2 * sweep) + f1 * (tp - ts))
        rate = 2 * np.pi * (f0 + (f1 - f0) * ts / sweep)  # dφ/dt (f1 once the sweep is over)
        accel = np.where(tp < sweep, 2 * np.pi * (f1 - f0) / sweep, 0.0)
        a = np.asarray(self.amplitude)
        s, c = np.sin(phase)[:, None], np.cos(phase)[:, None]
        return a * s, a * c * rate[:, None], a * (c * accel[:, None] - s * rate[:, None] ** 2)


@dataclass(frozen=True)
class Trajectory:
    """Rise from home to the mid-stroke pose, hold, then a sum of motion components.

    ``pose(t)`` and ``delta_l(t)`` take a scalar or an array of times (s).
    """

    components: tuple[Sine | Chirp, ...] = ()
    """Motion added to the mid pose from ``motion_start_s``."""
    duration_s: float = 20.0
    """End of the trajectory, s."""
    rise_s: float = 3.0
    """Duration of the quintic rise from home to mid pose, s (0: start at the mid pose)."""
    motion_start_s: float = 5.0
    """Start of the motion components (the paper's 5 s), s; ≥ ``rise_s``."""
    geometry: Geometry = field(default_factory=Geometry)
    """Platform geometry (the mid pose and the stroke come from it)."""
    name: str = "custom"
    """Label used in plots and recordings."""

    def __post_init__(self) -> None:
        for name in ("duration_s", "rise_s", "motion_start_s"):
            check_number("Trajectory", name, getattr(self, name), error=TrajectoryError)
        if not isinstance(self.geometry, Geometry):
            raise TrajectoryError(f"Trajectory.geometry = {self.geometry!r} must be a Geometry")
        if isinstance(self.components, Sine | Chirp) or not all(
            isinstance(c, Sine | Chirp) for c in self.components
        ):
            raise TrajectoryError(
                f"Trajectory.components = {self.components!r} must be a tuple of Sine or Chirp"
            )
        if not (self.duration_s > 0 and np.isfinite(self.duration_s)):
            raise TrajectoryError(f"duration_s = {self.duration_s!r} must be > 0")
        if not (0 <= self.rise_s <= self.motion_start_s):
            raise TrajectoryError(
                f"rise_s = {self.rise_s!r} must be in [0, motion_start_s = {self.motion_start_s}]"
            )
        object.__setattr__(self, "components", tuple(self.components))

    @property
    def mid_pose(self) -> np.ndarray:
        return kinematics.mid_stroke_pose(self.geometry)

    def pose(self, t: ArrayLike) -> np.ndarray:
        """Reference pose (x, y, z, φ, γ, θ) at time(s) ``t``: shape (6,) or (N, 6)."""
        scalar = np.ndim(t) == 0
        out = self.pose_rates(np.atleast_1d(np.asarray(t, dtype=float)))[0]
        return out[0] if scalar else out

    def pose_rates(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(pose, d pose/dt, d² pose/dt²) at times ``t`` (N,), analytic, (N, 6) each.

        The rates are the one-sided ones of the segment a time lies in: at the motion
        start the velocity steps (a sine starts with its full slope), and at
        ``t = motion_start_s`` itself the pose is still the hold's.
        """
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        if not np.all(np.isfinite(ts)):
            raise TrajectoryError("time must be finite")
        home, mid = self.geometry.home_pose, self.mid_pose
        if self.rise_s > 0:
            s = np.clip(ts / self.rise_s, 0.0, 1.0)
            inside = (ts > 0) & (ts < self.rise_s)
            blend = s**3 * (10 - 15 * s + 6 * s**2)
            blend_d = np.where(inside, 30 * s**2 * (1 - s) ** 2 / self.rise_s, 0.0)
            blend_dd = np.where(inside, 60 * s * (1 - s) * (1 - 2 * s) / self.rise_s**2, 0.0)
        else:
            blend, blend_d, blend_dd = np.ones_like(ts), np.zeros_like(ts), np.zeros_like(ts)
        span = mid - home
        out = home + blend[:, None] * span
        vel = blend_d[:, None] * span
        acc = blend_dd[:, None] * span
        tp = ts - self.motion_start_s
        moving = tp > 0
        if np.any(moving):
            for comp in self.components:
                o, d, dd = comp.offset_rates(tp[moving])
                out[moving] += o
                vel[moving] += d
                acc[moving] += dd
        return out, vel, acc

    @property
    def kinks_s(self) -> tuple[float, ...]:
        """Times where the reference's velocity or acceleration may jump (segment ends)."""
        return tuple(sorted({0.0, self.rise_s, self.motion_start_s}))

    def delta_l(self, t: ArrayLike) -> np.ndarray:
        """Desired piston displacements ΔL (m) at time(s) ``t``: shape (6,) or (N, 6)."""
        return kinematics.inverse_kinematics(self.pose(t), self.geometry)

    def check(
        self, sample_period_s: float = 1e-3, margin_m: float = 0.0
    ) -> kinematics.StrokeReport:
        """Stroke report of the whole trajectory sampled every ``sample_period_s``."""
        if not (np.isfinite(sample_period_s) and 0 < sample_period_s <= self.duration_s):
            raise TrajectoryError(
                f"sample_period_s = {sample_period_s!r} must be in (0, duration_s = "
                f"{self.duration_s}] s"
            )
        n = int(np.ceil(self.duration_s / sample_period_s)) + 1
        t = np.linspace(0.0, self.duration_s, n)
        return kinematics.check_stroke(self.delta_l(t), self.geometry, time_s=t, margin_m=margin_m)

    def check_or_raise(self, sample_period_s: float = 1e-3) -> None:
        """Raise :class:`kinematics.StrokeError` if any cylinder leaves [0, stroke]."""
        self.check(sample_period_s).raise_if_violated()


PAPER_CASES: dict[int, tuple[float, float, float]] = {
    1: (0.03, np.radians(1.72), 0.15 * np.pi),
    2: (0.06, np.radians(3.44), 0.525 * np.pi),
}
"""case → (linear amplitude m, angular amplitude rad, ω rad/s) of Section 4.2."""


def paper_sine(linear_m: float, angular_rad: float, omega_rad_s: float) -> Sine:
    """The same sinusoid on all six inputs: x = y = z − z_mid = a sin ωt', φ = γ = θ = b sin ωt'."""
    return Sine((linear_m,) * 3 + (angular_rad,) * 3, (omega_rad_s,) * 6)


def paper_case(case: int, duration_s: float = 20.0, geometry: Geometry | None = None) -> Trajectory:
    """The paper's case 1 (low amplitude and frequency) or 2 (high), Section 4.2."""
    if isinstance(case, bool) or not isinstance(case, int) or case not in PAPER_CASES:
        raise TrajectoryError(f"case = {case!r}: the paper has cases {sorted(PAPER_CASES)}")
    return Trajectory(
        components=(paper_sine(*PAPER_CASES[case]),),
        duration_s=duration_s,
        geometry=geometry or Geometry(),
        name=f"paper case {case}",
    )


@dataclass(frozen=True)
class SineFamily:
    """Sums of sines around a paper case: each draw, on each of the six pose coordinates,
    ``components`` sines with amplitude a_case * U(amplitude_scale) / components, angular
    frequency ω_case * U(frequency_scale) and phase 0 or π (a random sign), independently
    per coordinate. Every sine starts at zero, so the reference is continuous at the motion
    start and its velocity steps there, as the paper's sinusoid does (a random phase would
    put a position step in the reference, an error no gain can remove).

    Dividing the amplitude by ``components`` keeps the peak of the sum at most the case's
    amplitude times the scale's upper end, so a family with scales in [0, 1] moves no
    further than its case.
    """

    amplitude_scale: tuple[float, float] = (0.5, 1.0)
    """Range of the amplitude factor on the case's linear (m) and angular (rad) amplitudes."""
    frequency_scale: tuple[float, float] = (0.6, 1.4)
    """Range of the factor on the case's angular frequency ω (rad/s)."""
    components: int = 2
    """Sines per pose coordinate."""
    margin_m: float = 0.005
    """A draw is admitted only if every ΔL stays within [margin, stroke − margin] over the
    motion (t ≥ motion start; the rise starts at ΔL = 0) and within the stroke before it, m."""
    max_draws: int = 50
    """Draws tried per seed before the family is declared infeasible."""

    def __post_init__(self) -> None:
        for name in ("amplitude_scale", "frequency_scale"):
            lo, hi = (float(v) for v in getattr(self, name))
            if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo <= hi):
                raise TrajectoryError(
                    f"SineFamily.{name} = {(lo, hi)} must satisfy 0 <= low <= high"
                )
            object.__setattr__(self, name, (lo, hi))
        if self.frequency_scale[1] <= 0:
            raise TrajectoryError(
                f"SineFamily.frequency_scale = {self.frequency_scale} must reach > 0"
            )
        if not (isinstance(self.components, int) and self.components >= 1):
            raise TrajectoryError(
                f"SineFamily.components = {self.components!r} must be an int >= 1"
            )
        if not (np.isfinite(self.margin_m) and self.margin_m >= 0):
            raise TrajectoryError(f"SineFamily.margin_m = {self.margin_m!r} must be >= 0")
        if not (isinstance(self.max_draws, int) and self.max_draws >= 1):
            raise TrajectoryError(f"SineFamily.max_draws = {self.max_draws!r} must be an int >= 1")


def sine_family(
    case: int,
    seed: int,
    family: SineFamily | None = None,
    duration_s: float = 20.0,
    geometry: Geometry | None = None,
    name: str | None = None,
) -> Trajectory:
    """Draw ``seed``'s trajectory of ``family`` around paper case ``case``.

    Draws from ``np.random.default_rng(seed)`` until one passes the stroke check
    (:func:`kinematics.check_stroke` with the family's margin), so a seed always gives the same
    trajectory; TrajectoryError if ``family.max_draws`` draws all leave the stroke.
    """
    family = family or SineFamily()
    if case not in PAPER_CASES:
        raise TrajectoryError(f"case = {case!r}: the paper has cases {sorted(PAPER_CASES)}")
    geometry = geometry or Geometry()
    linear, angular, omega = PAPER_CASES[case]
    amp = np.array([linear] * 3 + [angular] * 3)
    rng = np.random.default_rng(seed)
    k = family.components
    last = None
    for _ in range(family.max_draws):
        comps = tuple(
            Sine(
                amplitude=tuple((amp * rng.uniform(*family.amplitude_scale, size=6) / k).tolist()),
                frequency_rad_s=tuple(
                    (omega * rng.uniform(*family.frequency_scale, size=6)).tolist()
                ),
                phase_rad=tuple((np.pi * rng.integers(0, 2, size=6)).tolist()),
            )
            for _ in range(k)
        )
        traj = Trajectory(
            components=comps,
            duration_s=duration_s,
            geometry=geometry,
            name=name or f"case {case} sines seed {seed}",
        )
        # the rise starts on the stroke's end (ΔL = 0): the margin applies to the motion
        t = np.arange(traj.motion_start_s, duration_s + 1e-9, 0.01)
        last = kinematics.check_stroke(
            traj.delta_l(t), geometry, time_s=t, margin_m=family.margin_m
        )
        if last.ok and traj.check(sample_period_s=0.01).ok:
            return traj
    raise TrajectoryError(
        f"sine_family(case={case}, seed={seed}): none of {family.max_draws} draws of {family} "
        f"stays within the stroke with margin {family.margin_m} m (last: {last.describe() if last else ''})"
    )


def trajectory_to_dict(traj: Trajectory) -> dict:
    """A JSON-ready description of ``traj`` (read back by :func:`trajectory_from_dict`)."""
    from stewart_pin.params import to_dict

    comps = []
    for c in traj.components:
        kind = type(c).__name__
        comps.append(
            {
                "type": kind,
                **{f: list(v) if isinstance(v, tuple) else v for f, v in c.__dict__.items()},
            }
        )
    return {
        "name": traj.name,
        "duration_s": traj.duration_s,
        "rise_s": traj.rise_s,
        "motion_start_s": traj.motion_start_s,
        "components": comps,
        "geometry": to_dict(traj.geometry),
    }


def trajectory_from_dict(data: dict) -> Trajectory:
    """Inverse of :func:`trajectory_to_dict`; anything malformed raises TrajectoryError
    (or ParameterError for the geometry) naming the key."""
    from stewart_pin.params import from_dict

    if not isinstance(data, dict):
        raise TrajectoryError(f"a trajectory is a dict (JSON object), got {data!r}")
    top = {"name", "duration_s", "rise_s", "motion_start_s", "components", "geometry"}
    unknown = sorted(map(str, set(data) - top))
    if unknown:
        raise TrajectoryError(f"trajectory: unknown key(s) {unknown}; known: {sorted(top)}")
    kinds = {"Sine": Sine, "Chirp": Chirp}
    raw = data.get("components", [])
    if not isinstance(raw, list | tuple):
        raise TrajectoryError(f"trajectory: components must be a list, got {raw!r}")
    comps = []
    for c in raw:
        if not isinstance(c, dict):
            raise TrajectoryError(f"trajectory component {c!r} is not a dict")
        c = dict(c)
        kind = c.pop("type", None)
        if not isinstance(kind, str) or kind not in kinds:
            raise TrajectoryError(
                f"unknown trajectory component type {kind!r}; known: {sorted(kinds)}"
            )
        fields = {f.name for f in dataclasses.fields(kinds[kind])}
        if set(c) - fields:
            raise TrajectoryError(
                f"{kind} component: unknown field(s) {sorted(map(str, set(c) - fields))}; "
                f"known: {sorted(fields)}"
            )
        try:
            comps.append(kinds[kind](**c))
        except TypeError as exc:  # a required field is missing
            raise TrajectoryError(f"{kind} component: {exc}") from None
    if "duration_s" not in data:
        raise TrajectoryError("trajectory: the key 'duration_s' is missing")
    name = data.get("name", "custom")
    if not isinstance(name, str):
        raise TrajectoryError(f"trajectory: name = {name!r} must be a string")
    return Trajectory(
        components=tuple(comps),
        duration_s=data["duration_s"],
        rise_s=data.get("rise_s", 3.0),
        motion_start_s=data.get("motion_start_s", 5.0),
        geometry=from_dict(Geometry, data["geometry"]) if "geometry" in data else Geometry(),
        name=name,
    )
