"""Valve, chamber and cylinder kernels against hand calculations and analytic responses."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from stewart_pin import hydraulics as H
from stewart_pin.params import ParameterError

P = H.ActuatorParams()
STROKE = 0.3
PK = P.packed(STROKE)
PS = P.supply_pressure_pa
PT = P.tank_pressure_pa


def test_steady_flow_matches_the_orifice_equation_by_hand():
    # Q = Q_rated · x · √(Δp / Δp_rated) on each metering edge, both spool directions.
    spool = np.array([0.5, -0.5, 1.0, -0.25, 0.8, -0.8])
    p_a = np.array([5e6, 5e6, 2e6, 9e6, 6e6, 3e6])
    p_b = np.array([2e6, 2e6, 7e6, 1e6, 4e6, 8e6])
    q_a, q_b = H.valve_flows(spool, p_a, p_b, PS, PK)
    hand_a, hand_b = np.empty(6), np.empty(6)
    for i, (x, pa, pb) in enumerate(zip(spool, p_a, p_b, strict=True)):
        k = P.rated_flow_m3s * abs(x) / math.sqrt(P.rated_pressure_drop_pa)
        if x >= 0:  # P → A, B → T
            hand_a[i], hand_b[i] = k * math.sqrt(PS - pa), -k * math.sqrt(pb - PT)
        else:  # A → T, P → B
            hand_a[i], hand_b[i] = -k * math.sqrt(pa - PT), k * math.sqrt(PS - pb)
    # the laminar smoothing changes √Δp by (p_lam / Δp)² / 4 < 2e-4 at these drops (≥ 1.8 MPa)
    np.testing.assert_allclose(q_a, hand_a, rtol=2.5e-4)
    np.testing.assert_allclose(q_b, hand_b, rtol=2.5e-4)


def test_reversed_pressure_drop_reverses_the_flow_and_zero_spool_gives_none():
    q_a, _ = H.valve_flows(np.array([0.5]), np.array([PS + 1e6]), np.array([0.0]), PS, PK)
    assert q_a[0] < 0  # chamber above supply pressure pushes oil back into the supply
    q_a, q_b = H.valve_flows(np.zeros(6), np.full(6, 5e6), np.full(6, 1e6), PS, PK)
    assert np.all(q_a == 0) and np.all(q_b == 0)


def test_steady_velocity_closed_form_is_consistent_with_the_flow_law():
    for spool, load in ((0.6, 2000.0), (-0.6, 2000.0), (1.0, -5000.0)):
        v = H.steady_velocity(P, spool, load)
        a_a, a_b = P.piston_area_m2, P.annulus_area_m2
        k = P.valve_flow_gain * abs(spool)
        if spool > 0:
            p_a = PS - (a_a * v / k) ** 2
            p_b = PT + (a_b * v / k) ** 2
        else:
            p_a = PT + (a_a * v / k) ** 2
            p_b = PS - (a_b * v / k) ** 2
        assert p_a * a_a - p_b * a_b == pytest.approx(load, rel=1e-9, abs=1e-6)
        q_a, q_b = H.valve_flows(np.array([spool]), np.array([p_a]), np.array([p_b]), PS, PK)
        assert q_a[0] == pytest.approx(a_a * v, rel=1e-4)
        assert q_b[0] == pytest.approx(-a_b * v, rel=1e-4)


def test_pressure_build_up_equals_beta_over_volume_times_flow():
    params = dataclasses.replace(
        P,
        internal_leakage_m3_per_s_pa=0.0,
        external_leakage_m3_per_s_pa=0.0,
        damping_orifice_m3_per_s_pa=0.0,
    )
    pk = params.packed(STROKE)
    y = np.linspace(0.0, STROKE, 6)
    q = np.full(6, 1e-4)
    dpa, dpb = H.pressure_rates(
        y, np.zeros(6), np.full(6, 5e6), np.full(6, 5e6), q, q, np.zeros(6), pk
    )
    v_a = params.dead_volume_a_m3 + params.piston_area_m2 * y
    v_b = params.dead_volume_b_m3 + params.annulus_area_m2 * (STROKE - y)
    np.testing.assert_allclose(dpa, params.bulk_modulus_pa / v_a * 1e-4, rtol=1e-12)
    np.testing.assert_allclose(dpb, params.bulk_modulus_pa / v_b * 1e-4, rtol=1e-12)
    # a moving piston: −A_A v out of A, +A_B v into B
    v = np.full(6, 0.1)
    dpa, dpb = H.pressure_rates(
        y, v, np.full(6, 5e6), np.full(6, 5e6), np.zeros(6), np.zeros(6), np.zeros(6), pk
    )
    np.testing.assert_allclose(
        dpa, -params.bulk_modulus_pa / v_a * params.piston_area_m2 * 0.1, rtol=1e-12
    )
    np.testing.assert_allclose(
        dpb, params.bulk_modulus_pa / v_b * params.annulus_area_m2 * 0.1, rtol=1e-12
    )


def test_pressures_stay_above_the_cavitation_floor_and_relief_caps_them():
    # Drain a chamber hard: integrate ṗ with a large outflow, pressure must not pass the floor.
    def rate(t, p):
        dpa, _ = H.pressure_rates(
            np.array([0.15]),
            np.array([0.5]),
            p,
            np.array([1e6]),
            np.zeros(1),
            np.zeros(1),
            np.zeros(1),
            PK,
        )
        return dpa

    sol = solve_ivp(rate, (0, 0.05), [1e6], max_step=1e-5)
    assert sol.y.min() >= P.cavitation_pressure_pa
    assert sol.y[0, -1] < P.cavitation_pressure_pa + 5 * P.cavitation_knee_pa
    # Push oil in against a closed chamber: the relief valve caps the pressure.
    q_in = 2e-4

    def rate_in(t, p):
        dpa, _ = H.pressure_rates(
            np.array([0.15]),
            np.array([0.0]),
            p,
            np.array([1e6]),
            np.array([q_in]),
            np.zeros(1),
            np.zeros(1),
            PK,
        )
        return dpa

    sol = solve_ivp(rate_in, (0, 0.2), [10e6], max_step=1e-5)
    p_cap = P.relief_pressure_pa + q_in / P.relief_flow_gain_m3_per_s_pa
    assert sol.y.max() <= p_cap * 1.001
    assert sol.y[0, -1] == pytest.approx(p_cap, rel=0.02)


def test_valve_step_response_matches_the_analytic_second_order_response():
    current = 20.0
    w = 2 * math.pi * P.valve_frequency_hz
    z = P.valve_damping

    def rate(t, s):
        return [
            s[1],
            H.spool_acceleration(np.array([s[0]]), np.array([s[1]]), np.array([current]), PK)[0],
        ]

    t = np.linspace(0, 0.03, 301)
    sol = solve_ivp(rate, (0, 0.03), [0.0, 0.0], t_eval=t, rtol=1e-11, atol=1e-13)
    wd = w * math.sqrt(1 - z * z)
    x_ss = current / P.rated_current_ma
    analytic = x_ss * (
        1 - np.exp(-z * w * t) * (np.cos(wd * t) + z / math.sqrt(1 - z * z) * np.sin(wd * t))
    )
    np.testing.assert_allclose(sol.y[0], analytic, atol=1e-8)


def test_friction_and_end_stops():
    v = np.array([-0.1, -1e-4, 0.0, 1e-4, 0.1, 0.0])
    f = H.friction_force(v, PK)
    np.testing.assert_allclose(
        f,
        P.viscous_friction_ns_per_m * v
        + P.coulomb_friction_n * np.tanh(v / P.coulomb_velocity_m_s),
    )
    y = np.array([-1e-3, 0.0, 0.1, 0.3, 0.301, 0.15])
    stop = H.end_stop_force(y, np.zeros(6), PK)
    np.testing.assert_allclose(
        stop,
        [P.end_stop_stiffness_n_per_m * 1e-3, 0, 0, 0, -P.end_stop_stiffness_n_per_m * 1e-3, 0],
        rtol=1e-9,
    )


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("bulk_modulus_pa", -1.0, "> 0"),
        ("rod_diameter_m", 0.09, "< piston_diameter_m"),
        ("relief_pressure_pa", 10e6, "> supply_pressure_pa"),
        ("viscous_friction_ns_per_m", -5.0, ">= 0"),
        ("rated_flow_m3s", float("nan"), "finite"),
        ("cavitation_pressure_pa", -0.2e6, "absolute vacuum"),
    ],
)
def test_bad_actuator_parameters_name_the_field_and_the_limit(field, value, words):
    with pytest.raises(ParameterError) as err:
        dataclasses.replace(P, **{field: value})
    assert field in str(err.value) and words in str(err.value)
