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
NO_LEAK = dataclasses.replace(P, null_leakage_m3s=0.0)
"""The ideal critically lapped valve (no null leakage), for the orifice law alone."""
PS = P.supply_pressure_pa
PT = P.tank_pressure_pa


def test_steady_flow_matches_the_orifice_equation_by_hand():
    # Q = Q_rated · x · √(Δp / Δp_rated) on each metering edge, both spool directions.
    spool = np.array([0.5, -0.5, 1.0, -0.25, 0.8, -0.8])
    p_a = np.array([5e6, 5e6, 2e6, 9e6, 6e6, 3e6])
    p_b = np.array([2e6, 2e6, 7e6, 1e6, 4e6, 8e6])
    q_a, q_b = H.valve_flows(spool, p_a, p_b, PS, PK)
    g = P.null_leakage_conductance_m3_per_s_pa
    hand_a, hand_b = np.empty(6), np.empty(6)
    for i, (x, pa, pb) in enumerate(zip(spool, p_a, p_b, strict=True)):
        k = P.rated_flow_m3s * abs(x) / math.sqrt(P.rated_pressure_drop_pa)
        if x >= 0:  # P → A, B → T
            hand_a[i], hand_b[i] = k * math.sqrt(PS - pa), -k * math.sqrt(pb - PT)
        else:  # A → T, P → B
            hand_a[i], hand_b[i] = -k * math.sqrt(pa - PT), k * math.sqrt(PS - pb)
        # plus the laminar null leakage of the two edges on each chamber
        hand_a[i] += g * (PS - pa) - g * (pa - PT)
        hand_b[i] += g * (PS - pb) - g * (pb - PT)
    # the laminar smoothing changes √Δp by (p_lam / Δp)² / 4 < 2e-4 at these drops (≥ 1.8 MPa)
    np.testing.assert_allclose(q_a, hand_a, rtol=2.5e-4)
    np.testing.assert_allclose(q_b, hand_b, rtol=2.5e-4)


def test_signed_square_root_equals_the_quarter_power_law_to_1e_15():
    # the kernel takes the quarter power as two square roots; the law is dp / (dp² + p_lam²)^¼
    lam = H.ActuatorParams().packed(0.3)[H.P_PLAM]
    dp = np.concatenate([-np.logspace(-3, 8, 2000), [0.0], np.logspace(-3, 8, 2000)])
    law = dp / (dp * dp + lam * lam) ** 0.25
    fast = np.array([H._signed_sqrt(d, lam) for d in dp])
    np.testing.assert_allclose(fast, law, rtol=1e-15, atol=0)


def test_fast_tanh_equals_libms_tanh_to_a_few_ulp():
    # the Coulomb friction's tanh from one exp (a Taylor series below 1/64), both signs
    x = np.geomspace(1e-12, 40.0, 20001)
    x = np.concatenate([-x, [0.0], x, [0.015625 * (1 - 1e-15), 0.015625]])
    fast = np.array([H.fast_tanh(v) for v in x])
    np.testing.assert_allclose(fast, np.tanh(x), rtol=4e-15, atol=0)
    assert H.fast_tanh(-0.0) == 0.0 and H.fast_tanh(1e3) == 1.0


@pytest.mark.parametrize("polytropic", [1.0, 1.4])
def test_chamber_pressure_rate_equals_bulk_modulus_over_volume_times_flow(polytropic):
    # the pressure rate with three divisions against the law as written (β_e / V · Q), from
    # vacuum through the released-air range to above the relief setting
    pk = H.ActuatorParams(air_polytropic_index=polytropic).packed(0.3)
    rng = np.random.default_rng(3)
    p = np.concatenate(
        [[-H.ATMOSPHERE_PA, -H.ATMOSPHERE_PA + 1.0, -5e4, 0.0], np.linspace(-1e5, 2e7, 4001)]
    )
    volume = rng.uniform(6e-5, 1e-3, p.size)
    flow = rng.normal(0.0, 1e-4, p.size)
    fast = np.array([H.chamber_pressure_rate(*a, pk) for a in zip(p, volume, flow, strict=True)])
    law = H.bulk_modulus(p, pk) / volume * flow
    np.testing.assert_allclose(fast, law, rtol=4e-15, atol=0)


def test_reversed_pressure_drop_reverses_the_flow_and_zero_spool_gives_none():
    q_a, _ = H.valve_flows(np.array([0.5]), np.array([PS + 1e6]), np.array([0.0]), PS, PK)
    assert q_a[0] < 0  # chamber above supply pressure pushes oil back into the supply
    q_a, q_b = H.valve_flows(np.zeros(6), np.full(6, 5e6), np.full(6, 1e6), PS, NO_LEAK.packed(0.3))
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
        q_a, q_b = H.valve_flows(
            np.array([spool]), np.array([p_a]), np.array([p_b]), PS, NO_LEAK.packed(STROKE)
        )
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
    beta = H.bulk_modulus(np.array([5e6]), pk)[0]  # the oil–air mixture's at 5 MPa
    assert beta == pytest.approx(params.bulk_modulus_pa, rel=0.05)  # 4 % softer: the air
    np.testing.assert_allclose(dpa, beta / v_a * 1e-4, rtol=1e-12)
    np.testing.assert_allclose(dpb, beta / v_b * 1e-4, rtol=1e-12)
    # a moving piston: −A_A v out of A, +A_B v into B
    v = np.full(6, 0.1)
    dpa, dpb = H.pressure_rates(
        y, v, np.full(6, 5e6), np.full(6, 5e6), np.zeros(6), np.zeros(6), np.zeros(6), pk
    )
    np.testing.assert_allclose(dpa, -beta / v_a * params.piston_area_m2 * 0.1, rtol=1e-12)
    np.testing.assert_allclose(dpb, beta / v_b * params.annulus_area_m2 * 0.1, rtol=1e-12)


def _closed_chamber_cycle(removed_m3, volume_m3=1e-4, p0=0.1e6, params=P):
    """Pressure of a closed chamber after ``removed_m3`` is taken out and put back.

    The chamber is chamber A of a sealed cylinder (no valve flow, no leakage, no network)
    whose piston moves out and back: its volume rises by ``removed_m3`` and returns.
    Returns (pressure at the largest volume, final pressure), Pa.
    """
    sealed = dataclasses.replace(
        params,
        internal_leakage_m3_per_s_pa=0.0,
        external_leakage_m3_per_s_pa=0.0,
        damping_orifice_m3_per_s_pa=0.0,
    )
    pk = sealed.packed(STROKE)
    y0 = (volume_m3 - sealed.dead_volume_a_m3) / sealed.piston_area_m2
    dy = removed_m3 / sealed.piston_area_m2
    period = 0.02

    def rate(t, p):
        v = np.array([dy * math.pi / period * math.sin(2 * math.pi * t / period)])
        y = np.array([y0 + dy * 0.5 * (1 - math.cos(2 * math.pi * t / period))])
        zero = np.zeros(1)
        return H.pressure_rates(y, v, p, np.array([1e6]), zero, zero, zero, pk)[0]

    half = solve_ivp(rate, (0, period / 2), [p0], rtol=1e-11, atol=1e-3, max_step=1e-5)
    full = solve_ivp(rate, (0, period), [p0], rtol=1e-11, atol=1e-3, max_step=1e-5)
    return half.y[0, -1], full.y[0, -1], full.y.min()


@pytest.mark.slow
def test_cavitation_round_trip_returns_to_the_starting_pressure():
    # 100 cm³ closed chamber at 0.1 MPa: take 0.5 cm³ out and put it back (issue 8)
    low, final, lowest = _closed_chamber_cycle(0.5e-6)
    assert low < 0.0  # it cavitated: the air came out and expanded below atmospheric
    assert lowest + H.ATMOSPHERE_PA > 0.0  # never below absolute vacuum
    assert final == pytest.approx(0.1e6, abs=1.0)  # within 1 Pa (the old model: 4.9 MPa)
    # the state function: at the largest volume V/v(p) equals the oil it started with
    pk = P.packed(STROKE)
    v0, v1 = H.mixture_volume(np.array([0.1e6, low]), pk)
    assert 1e-4 / v0 == pytest.approx(1.005e-4 / v1, rel=1e-7)
    # a deeper cycle (5 cm³) and pure entrained air (no release) return as well
    assert _closed_chamber_cycle(5e-6)[1] == pytest.approx(0.1e6, abs=1.0)
    no_release = dataclasses.replace(P, released_air_fraction=0.0)
    assert _closed_chamber_cycle(0.5e-6, params=no_release)[1] == pytest.approx(0.1e6, abs=1.0)


def test_bulk_modulus_is_minus_v_over_dv_dp_and_the_oils_at_high_pressure():
    pk = P.packed(STROKE)
    p = np.array([-0.09e6, -0.05e6, 0.0, 0.05e6, 0.5e6, 2e6, 7e6, 14e6])
    h = 1e-3 * (p + H.ATMOSPHERE_PA)
    dv = (H.mixture_volume(p + h, pk) - H.mixture_volume(p - h, pk)) / (2 * h)
    numeric = -H.mixture_volume(p, pk) / dv
    # central difference except across the release's kink at atmospheric (p = 0 gauge)
    ok = np.abs(p) > 2 * h
    np.testing.assert_allclose(H.bulk_modulus(p, pk)[ok], numeric[ok], rtol=1e-5)
    beta = H.bulk_modulus(p, pk)
    assert np.all(np.diff(beta) > 0)  # stiffer with pressure
    assert beta[-1] == pytest.approx(P.bulk_modulus_pa, rel=0.01)  # the oil's at 14 MPa
    assert beta[0] < 0.01 * P.bulk_modulus_pa  # air-soft near vacuum


@pytest.mark.slow
def test_drained_chamber_stays_above_vacuum_and_relief_caps_the_pressure():
    # Drain a chamber hard: the expanding air holds it above absolute zero.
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
    assert np.all(sol.y + H.ATMOSPHERE_PA > 0)
    assert sol.y[0, -1] + H.ATMOSPHERE_PA < 0.02e6  # deep in cavitation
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


def test_null_leakage_gives_the_flow_pressure_coefficient_and_half_supply_at_rest():
    g = P.null_leakage_conductance_m3_per_s_pa
    # blocked ports at null: P → T leakage is the datasheet's null leakage
    mid = 0.5 * (PS + PT)
    q_a, q_b = H.valve_flows(np.zeros(1), np.array([mid]), np.array([mid]), PS, PK)
    assert q_a[0] == pytest.approx(0.0, abs=1e-15) and q_b[0] == pytest.approx(0.0, abs=1e-15)
    q_p = H.supply_flows(np.zeros(1), np.array([mid]), np.array([mid]), PS, PK)
    assert q_p[0] == pytest.approx(P.null_leakage_m3s, rel=1e-12)
    # K_c0 = −∂Q_A/∂p_A at null = 2 g (two edges on each chamber)
    dq = H.valve_flows(np.zeros(1), np.array([mid + 1e3]), np.array([mid]), PS, PK)[0][0]
    assert -dq / 1e3 == pytest.approx(2 * g, rel=1e-9)
    # at rest under a 2 kN load the chambers sit near half the supply, not at the load pressure
    spool, p_a, p_b = H.rest_state(P, np.array([2000.0]), PS)
    assert p_a[0] * P.piston_area_m2 - p_b[0] * P.annulus_area_m2 == pytest.approx(2000.0)
    assert 0.3 * PS < p_a[0] < 0.7 * PS and 0.3 * PS < p_b[0] < 0.7 * PS
    assert abs(spool[0]) < 0.01  # a null bias of < 1 % of the rated opening
    q_a, q_b = H.valve_flows(spool, p_a, p_b, PS, PK)
    net = H.port_flows(p_a, p_b, q_a, q_b, np.zeros(1), PK)
    assert abs(net[0][0]) < 1e-12 and abs(net[1][0]) < 1e-12


def test_spool_stop_holds_the_spool_at_the_rated_opening():
    # 60 mA (1.5x rated): the free spool would settle at 1.5; the stop holds it at 1
    pk = P.packed(STROKE)
    x, xd = np.zeros(1), np.zeros(1)
    dt = 1e-5
    top = 0.0
    for _ in range(3000):  # 30 ms, explicit Euler with the projection the integrator uses
        dx, dxd = H.spool_rates(x, xd, np.array([60.0]), pk)
        x, xd = x + dt * dx, xd + dt * dxd
        x[0], xd[0] = H.spool_stop_1(x[0], xd[0], pk)
        top = max(top, x[0])
    assert top == 1.0 and x[0] == 1.0 and xd[0] == 0.0
    # on the stop, motion and acceleration into it are removed; it leaves it freely
    assert tuple(H.spool_rates(np.ones(1), np.zeros(1), np.array([60.0]), pk)) == (0.0, 0.0)
    assert H.spool_rates(np.ones(1), np.zeros(1), np.array([20.0]), pk)[1][0] < 0
    # the valve's flow limit: at the stop the rated flow at the rated pressure drop
    drop = P.rated_pressure_drop_pa
    q_a, _ = H.valve_flows(np.array([1.2]), np.array([PS - drop]), np.array([PT + drop]), PS, PK)
    leak = P.null_leakage_conductance_m3_per_s_pa * (drop - (PS - drop - PT))
    assert q_a[0] == pytest.approx(P.rated_flow_m3s + leak, rel=1e-3)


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
        ("tank_pressure_pa", -0.2e6, "absolute vacuum"),
        ("entrained_air_fraction", -0.01, "> 0"),
        ("entrained_air_fraction", 0.0, "> 0"),
        ("released_air_fraction", -0.01, ">= 0"),
        ("air_polytropic_index", 1.6, "[1, 1.4]"),
        ("spool_stroke", 0.9, ">= 1 (the rated opening"),
        ("null_leakage_m3s", -1e-6, ">= 0"),
    ],
)
def test_bad_actuator_parameters_name_the_field_and_the_limit(field, value, words):
    with pytest.raises(ParameterError) as err:
        dataclasses.replace(P, **{field: value})
    assert field in str(err.value) and words in str(err.value)
