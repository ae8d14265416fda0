"""Perturbed plants: named scalings of the calibrated parameters, for robustness studies.

A :class:`PlantVariant` multiplies named fields of :class:`~stewart_pin.hydraulics.ActuatorParams`
(``actuator.<field>``) and :class:`~stewart_pin.params.Inertia` (``inertia.<field>``; a tuple
field has every element scaled) by factors, leaving everything else as calibrated. The
controllers are evaluated on them *without retuning*: the point is how a controller tuned
on the nominal plant behaves on a rig that differs from it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from stewart_pin.hydraulics import ActuatorParams
from stewart_pin.params import Inertia, ParameterError

__all__ = ["PlantVariant", "STANDARD_VARIANTS"]

_GROUPS: dict[str, type] = {"actuator": ActuatorParams, "inertia": Inertia}


@dataclass(frozen=True)
class PlantVariant:
    """A plant whose parameters are the calibrated ones times ``scale``."""

    name: str
    """Label in tables and run names."""
    scale: dict[str, float] = field(default_factory=dict)
    """``"group.field"`` -> factor, group ``actuator`` or ``inertia`` (empty: nominal)."""

    def __post_init__(self) -> None:
        for key, factor in self.scale.items():
            group, _, name = key.partition(".")
            if group not in _GROUPS:
                raise ParameterError(
                    f"plant variant {self.name!r}: {key!r} must start with one of "
                    f"{sorted(_GROUPS)} and a dot"
                )
            fields = {f.name for f in dataclasses.fields(_GROUPS[group])}
            if name not in fields:
                raise ParameterError(
                    f"plant variant {self.name!r}: {_GROUPS[group].__name__} has no field "
                    f"{name!r}; fields are {sorted(fields)}"
                )
            if not (isinstance(factor, int | float) and math.isfinite(factor) and factor > 0):
                raise ParameterError(
                    f"plant variant {self.name!r}: factor of {key} = {factor!r} must be finite and > 0"
                )

    def simulator_kwargs(self) -> dict[str, Any]:
        """``actuator`` and ``inertia`` for :class:`~stewart_pin.simulator.Simulator` (and the
        env's ``simulator_kwargs``); the parameter classes validate the scaled values."""
        out: dict[str, Any] = {}
        for group, cls in _GROUPS.items():
            changes = {}
            base = cls()
            for key, factor in self.scale.items():
                g, _, name = key.partition(".")
                if g != group:
                    continue
                value = getattr(base, name)
                if isinstance(value, tuple):
                    changes[name] = tuple(v * factor for v in value)
                elif isinstance(value, bool):
                    raise ParameterError(f"plant variant {self.name!r}: {key} is not numeric")
                else:
                    changes[name] = value * factor
            if changes:
                out[group] = dataclasses.replace(base, **changes)
        return out


def _v(name: str, **scale: float) -> PlantVariant:
    return PlantVariant(name, {k.replace("__", "."): v for k, v in scale.items()})


STANDARD_VARIANTS: dict[str, PlantVariant] = {
    v.name: v
    for v in (
        _v("nominal"),
        # the payload: mass and inertia scale together (same shape, more or less mass)
        _v("payload+30%", inertia__platform_mass_kg=1.3, inertia__platform_inertia_kgm2=1.3),
        _v("payload-30%", inertia__platform_mass_kg=0.7, inertia__platform_inertia_kgm2=0.7),
        _v("bulk modulus+30%", actuator__bulk_modulus_pa=1.3),
        _v("bulk modulus-30%", actuator__bulk_modulus_pa=0.7),
        _v("supply pressure-20%", actuator__supply_pressure_pa=0.8),
        _v("valve bandwidth-30%", actuator__valve_frequency_hz=0.7),
        _v("rated flow+10%", actuator__rated_flow_m3s=1.1),
        _v("rated flow-10%", actuator__rated_flow_m3s=0.9),
        _v(
            "friction x2", actuator__viscous_friction_ns_per_m=2.0, actuator__coulomb_friction_n=2.0
        ),
    )
}
"""The perturbed plants of the multi-seed study: payload ±30 %, bulk modulus ±30 %, supply pressure −20 %,
valve bandwidth −30 %, rated flow ±10 %, friction (viscous and Coulomb) ×2."""
