"""Parameters of the Stewart platform: geometry (the paper's Table 1) and inertia.

Every field is in SI units (metres, kilograms, seconds, radians) unless its name says
otherwise (``_deg``).  Both dataclasses are frozen and validate themselves on
construction: a non-physical value raises :class:`ParameterError` naming the field and
the limit it breaks.

Sources
-------
Kong, Wang, Wang, Zhu, Zhang, Wang (2025), "Deep Reinforcement Learning Trajectory
Tracking Control for a Six-Degree-of-Freedom Electro-Hydraulic Stewart Parallel
Mechanism", Eng 6(9) 212, Table 1 and Section 2.1 (referred to as "the paper").
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from stewart_pin.validation import ParameterError, Range, require, validate

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

__all__ = ["Geometry", "Inertia", "ParameterError", "to_dict", "from_dict"]


_POSITIVE, _NONNEGATIVE = Range(gt=0), Range(ge=0)

MAX_LENGTH_M = 100.0
"""Largest length of any geometry or inertia field (radius, height, stroke, centre of
mass), m: ten times the largest hexapods built (flight-simulator motion bases and
telescope secondary-mirror hexapods have legs of a few metres). Past it a value is a
typo or a unit slip (mm given as m), not a platform (a stroke of 1e6 m, a centre of mass
at 1e9 m)."""
_LENGTH = Range(gt=0, le=MAX_LENGTH_M)
_OFFSET = Range(ge=-MAX_LENGTH_M, le=MAX_LENGTH_M)


@dataclass(frozen=True)
class Geometry:
    """Hinge geometry of the platform (the paper's Table 1 and Section 2.1).

    The fixed (base) frame M has its origin at the centre of the base hinge circle,
    z up.  The moving frame N has its origin at the centre of the platform hinge
    circle.  With all pistons retracted (every ΔL = 0) the platform is level,
    centred, at height ``initial_height_m`` above the base.
    """

    platform_radius_m: float = 0.39
    """r: radius of the moving-platform hinge circle (Table 1)."""
    base_radius_m: float = 0.616
    """R: radius of the fixed-platform hinge circle (Table 1)."""
    stroke_m: float = 0.3
    """ΔL_max: piston stroke; each ΔL must stay in [0, stroke_m] (Table 1)."""
    initial_height_m: float = 0.9
    """H: height of the platform frame above the base frame with all ΔL = 0 (Table 1)."""
    base_hinge_spacing_deg: float = 12.152
    """α: angle between the two base hinges of a pair (Table 1)."""
    platform_hinge_spacing_deg: float = 8.093
    """β: angle between the two platform hinges of a pair (Table 1)."""
    hooke_viscous_friction: float = 1e-4
    """C_u: Hooke-joint viscous friction, N·m·s/rad on joint rates (Table 1 prints N·s/m;
    reading documented in REFERENCE.md)."""

    RANGES = {
        "platform_radius_m": _LENGTH,
        "base_radius_m": _LENGTH,
        "stroke_m": _LENGTH,
        "initial_height_m": _LENGTH,
        "base_hinge_spacing_deg": _POSITIVE,
        "platform_hinge_spacing_deg": _POSITIVE,
        "hooke_viscous_friction": _NONNEGATIVE,
    }

    def __post_init__(self) -> None:
        validate(self, self.RANGES)
        # Hinges of a pair sit α/2 either side of 90°, 210°, 330°: pairs overlap once
        # α reaches 120° (and likewise β, whose pairs are centred on 30°, 150°, 270°).
        for name in ("base_hinge_spacing_deg", "platform_hinge_spacing_deg"):
            require(self, name, getattr(self, name) < 120.0, "< 120 (hinges overlap)")
        # a cylinder's retracted pin-to-pin length is its stroke plus the barrel's fixed
        # length (ISO 6020/6022 mounting dimensions), so a stroke as long as the retracted
        # leg has no barrel to slide in
        shortest = float(np.min(self.initial_leg_lengths_m))
        require(
            self,
            "stroke_m",
            self.stroke_m < shortest,
            f"< the shortest retracted leg length {shortest:.4g} m (the barrel holds the stroke)",
        )

    @property
    def base_hinge_angles_rad(self) -> np.ndarray:
        """Polar angles of the six base hinges A_i (cylinders 1..6), rad."""
        a = math.radians(self.base_hinge_spacing_deg) / 2
        c = np.array(
            [np.pi / 2, np.pi / 2, 7 * np.pi / 6, 7 * np.pi / 6, 11 * np.pi / 6, 11 * np.pi / 6]
        )
        return c + a * np.array([-1, 1, -1, 1, -1, 1])

    @property
    def platform_hinge_angles_rad(self) -> np.ndarray:
        """Polar angles of the six platform hinges B_i (cylinders 1..6), rad."""
        b = math.radians(self.platform_hinge_spacing_deg) / 2
        c = np.array(
            [np.pi / 6, 5 * np.pi / 6, 5 * np.pi / 6, 3 * np.pi / 2, 3 * np.pi / 2, np.pi / 6]
        )
        return c + b * np.array([1, -1, 1, -1, 1, -1])

    @property
    def base_hinges_m(self) -> np.ndarray:
        """A: base hinge points in the base frame, shape (6, 3), m."""
        ang = self.base_hinge_angles_rad
        return self.base_radius_m * np.stack([np.cos(ang), np.sin(ang), np.zeros(6)], axis=1)

    @property
    def platform_hinges_m(self) -> np.ndarray:
        """B: platform hinge points in the platform frame, shape (6, 3), m."""
        ang = self.platform_hinge_angles_rad
        return self.platform_radius_m * np.stack([np.cos(ang), np.sin(ang), np.zeros(6)], axis=1)

    @property
    def home_pose(self) -> np.ndarray:
        """Pose (x, y, z, φ, γ, θ) with every ΔL = 0: level at ``initial_height_m``."""
        return np.array([0.0, 0.0, self.initial_height_m, 0.0, 0.0, 0.0])

    @property
    def initial_leg_lengths_m(self) -> np.ndarray:
        """‖L0_i‖: hinge-to-hinge leg lengths at the home pose, shape (6,), m."""
        tip = self.platform_hinges_m + np.array([0.0, 0.0, self.initial_height_m])
        return np.linalg.norm(tip - self.base_hinges_m, axis=1)


@dataclass(frozen=True)
class Inertia:
    """Inertial properties the paper does not give, for a 1000 kg payload platform.

    The moving platform and its payload are one rigid body.  Each leg is a cylinder
    barrel hinged at the base (universal joint) and a piston rod sliding in it, hinged
    at the platform (spherical joint in the model).  Distances along a leg are measured
    from its own hinge.
    """

    platform_mass_kg: float = 1000.0
    """Moving platform plus payload, the paper's load mass m (Table 1)."""
    platform_inertia_kgm2: tuple[float, float, float] = (58.0, 58.0, 101.0)
    """Principal inertia (Ixx, Iyy, Izz) about the platform centre of mass, kg·m².
    Reasoning: a solid 1000 kg cylinder of radius 0.45 m and height 0.3 m has
    Ixx = Iyy = m(3r² + h²)/12 = 58 kg·m² and Izz = m r²/2 = 101 kg·m²."""
    platform_com_m: tuple[float, float, float] = (0.0, 0.0, 0.15)
    """G_u0: platform centre of mass in the platform frame, m.  Reasoning: the payload
    sits on top of the hinge plane; half of a 0.3 m high payload."""
    barrel_mass_kg: float = 15.0
    """Cylinder barrel with end caps and trunnion, kg.  Reasoning: a steel tube of
    63 mm bore, 10 mm wall and 0.5 m length is 9 kg; caps and mounts add ~6 kg
    (catalogue masses of 63/28 mm, 300 mm stroke mill-type cylinders are 12–18 kg)."""
    barrel_com_m: float = 0.30
    """Barrel centre of mass from the base hinge along the leg, m (half a 0.6 m barrel)."""
    barrel_inertia_kgm2: tuple[float, float] = (0.45, 0.012)
    """Barrel (transverse, axial) inertia about its centre of mass, kg·m².
    Reasoning: thin tube m(3(R²+r²) + L²)/12 with L = 0.6 m; axial m(R²+r²)/2."""
    rod_mass_kg: float = 4.0
    """Piston rod with piston, kg.  Reasoning: a 28 mm steel rod 0.6 m long is 2.9 kg,
    the 63 mm piston about 1 kg."""
    rod_com_m: float = 0.30
    """Rod centre of mass from the platform hinge back along the leg, m."""
    rod_inertia_kgm2: tuple[float, float] = (0.12, 0.0005)
    """Rod (transverse, axial) inertia about its centre of mass, kg·m²: m L²/12 with
    L = 0.6 m; axial m r²/2."""

    RANGES = {
        "platform_mass_kg": _POSITIVE,
        "platform_inertia_kgm2": _NONNEGATIVE,
        "barrel_mass_kg": _NONNEGATIVE,
        "platform_com_m": _OFFSET,
        "barrel_com_m": Range(ge=0, le=MAX_LENGTH_M),
        "barrel_inertia_kgm2": _NONNEGATIVE,
        "rod_mass_kg": _NONNEGATIVE,
        "rod_com_m": Range(ge=0, le=MAX_LENGTH_M),
        "rod_inertia_kgm2": _NONNEGATIVE,
    }

    def __post_init__(self) -> None:
        validate(self, self.RANGES)
        ixx, iyy, izz = self.platform_inertia_kgm2
        for k, (a, b, c) in enumerate(((ixx, iyy, izz), (iyy, izz, ixx), (izz, ixx, iyy))):
            require(
                self,
                f"platform_inertia_kgm2[{k}]",
                a <= b + c,
                "<= the sum of the other two (triangle inequality)",
                value=a,
            )

    def with_massless_legs(self, mass_kg: float = 1e-6) -> Inertia:
        """A copy whose barrels and rods are (nearly) massless, as the paper's model."""
        scale = mass_kg
        return dataclasses.replace(
            self,
            barrel_mass_kg=scale,
            rod_mass_kg=scale,
            barrel_inertia_kgm2=(scale * 1e-2, scale * 1e-3),
            rod_inertia_kgm2=(scale * 1e-2, scale * 1e-3),
        )


def to_dict(params: DataclassInstance) -> dict[str, Any]:
    """A JSON-ready dict of a parameter dataclass (tuples become lists)."""
    return dataclasses.asdict(params)


_T = TypeVar("_T", bound="DataclassInstance")


def from_dict(cls: type[_T], data: dict[str, Any]) -> _T:
    """Build parameter dataclass ``cls`` from a dict; unknown keys raise ParameterError."""
    if not isinstance(data, dict):
        raise ParameterError(f"{cls.__name__} needs a dict of fields, got {data!r}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ParameterError(
            f"{cls.__name__} has no field(s) {sorted(map(str, unknown))}; fields are {sorted(names)}"
        )
    return cls(**data)  # lists for tuple fields are checked and stored as tuples
