"""Parameter dataclasses: the paper's defaults and validation of non-physical values."""

import dataclasses

import numpy as np
import pytest

from stewart_pin.params import Geometry, Inertia, ParameterError, from_dict, to_dict


def test_geometry_defaults_are_table_1():
    g = Geometry()
    assert (g.platform_radius_m, g.base_radius_m, g.stroke_m, g.initial_height_m) == (
        0.39,
        0.616,
        0.3,
        0.9,
    )
    assert (g.base_hinge_spacing_deg, g.platform_hinge_spacing_deg) == (12.152, 8.093)
    assert g.hooke_viscous_friction == 1e-4


def test_hinge_angles_follow_the_paper():
    g = Geometry()
    a, b = np.radians(12.152) / 2, np.radians(8.093) / 2
    p = np.pi
    np.testing.assert_allclose(
        g.base_hinge_angles_rad,
        [p / 2 - a, p / 2 + a, 7 * p / 6 - a, 7 * p / 6 + a, 11 * p / 6 - a, 11 * p / 6 + a],
    )
    np.testing.assert_allclose(
        g.platform_hinge_angles_rad,
        [p / 6 + b, 5 * p / 6 - b, 5 * p / 6 + b, 3 * p / 2 - b, 3 * p / 2 + b, p / 6 - b],
    )
    np.testing.assert_allclose(np.linalg.norm(g.base_hinges_m, axis=1), 0.616)
    np.testing.assert_allclose(np.linalg.norm(g.platform_hinges_m, axis=1), 0.39)


@pytest.mark.parametrize(
    ("field", "value", "limit"),
    [
        ("platform_radius_m", -0.39, "> 0"),
        ("base_radius_m", 0.0, "> 0"),
        ("stroke_m", -0.3, "> 0"),
        ("initial_height_m", float("nan"), "> 0"),
        ("hooke_viscous_friction", -1.0, ">= 0"),
        ("base_hinge_spacing_deg", 130.0, "overlap"),
        ("platform_hinge_spacing_deg", 120.0, "overlap"),
    ],
)
def test_non_physical_geometry_names_field_and_limit(field, value, limit):
    with pytest.raises(ParameterError, match=field) as info:
        Geometry(**{field: value})
    assert limit in str(info.value)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("platform_mass_kg", -1000.0),
        ("platform_mass_kg", 0.0),
        ("barrel_mass_kg", -15.0),
        ("rod_mass_kg", float("inf")),
        ("platform_inertia_kgm2", (58.0, -58.0, 101.0)),
        ("platform_inertia_kgm2", (1.0, 1.0, 5.0)),
        ("rod_inertia_kgm2", (0.1, -1.0)),
    ],
)
def test_non_physical_inertia_names_field(field, value):
    with pytest.raises(ParameterError, match=field):
        Inertia(**{field: value})


def test_parameters_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        Geometry().stroke_m = 0.5  # type: ignore[misc]


def test_dict_round_trip_and_unknown_keys():
    inertia = Inertia(barrel_mass_kg=12.0)
    assert from_dict(Inertia, to_dict(inertia)) == inertia
    assert from_dict(Geometry, to_dict(Geometry())) == Geometry()
    with pytest.raises(ParameterError, match="stroke_mm"):
        from_dict(Geometry, {"stroke_mm": 300})


def test_massless_legs_keep_the_platform():
    light = Inertia().with_massless_legs()
    assert (
        light.platform_mass_kg == 1000.0
        and light.barrel_mass_kg < 1e-5
        and light.rod_mass_kg < 1e-5
    )
