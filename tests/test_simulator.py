"""The coupled simulator: statics, holding, energy, recording, errors, API."""

import dataclasses

import numpy as np
import pytest
from scipy.integrate import simpson

from stewart_pin import hydraulics as H
from stewart_pin import kinematics
from stewart_pin import sim_kernels as K
from stewart_pin.hydraulics import ActuatorParams
from stewart_pin.kinematics import StrokeError
from stewart_pin.model import StewartModel
from stewart_pin.params import Geometry, Inertia, ParameterError
from stewart_pin.recording import Recording
from stewart_pin.simulator import SimulationError, Simulator, SimulatorConfig
from stewart_pin.trajectories import Trajectory, paper_case, paper_sine


@pytest.fixture(scope="module")
def model():
    return StewartModel()


def at_mid(duration_s=1.0, components=()):
    """A trajectory that starts (and stays) at the mid-stroke pose."""
    return Trajectory(components, duration_s=duration_s, rise_s=0.0, motion_start_s=0.0)


def test_rigid_platform_dynamics_match_pinocchio_with_massless_legs():
    geometry = Geometry(hooke_viscous_friction=0.0)
    inertia = Inertia().with_massless_legs(1e-9)
    pin_model = StewartModel(geometry, inertia)
    pp = np.array(
        [inertia.platform_mass_kg, *inertia.platform_inertia_kgm2, *inertia.platform_com_m]
    )
    rng = np.random.default_rng(7)
    for _ in range(5):
        pose = kinematics.mid_stroke_pose(geometry) + rng.uniform(-1, 1, 6) * [
            0.05,
            0.05,
            0.05,
            0.05,
            0.05,
            0.1,
        ]
        twist = rng.normal(size=6) * 0.3
        m_pin, h_pin = pin_model.reduced_dynamics(pose, twist)
        m_ours, h_ours = K.platform_dynamics(pose, twist, pp)
        np.testing.assert_allclose(m_ours, m_pin, atol=1e-5 * np.abs(m_pin).max())
        np.testing.assert_allclose(h_ours, h_pin, atol=1e-6 * np.abs(h_pin).max())


def test_static_equilibrium_pressures_match_the_models_statics(model):
    sim = Simulator(at_mid(), model=model)
    pose = kinematics.mid_stroke_pose()
    state = sim.equilibrium_state(pose)
    # Pinocchio's closed-chain inverse dynamics: leg forces holding the platform at rest
    forces = model.inverse_dynamics(pose, np.zeros(6), np.zeros(6))
    a = sim.actuator
    np.testing.assert_allclose(
        state[24:30] * a.piston_area_m2 - state[30:36] * a.annulus_area_m2, forces, rtol=1e-9
    )
    # the valves' null leakage puts the chambers near half the supply, held by a null bias
    assert np.all(
        (state[24:36] > 0.3 * a.supply_pressure_pa) & (state[24:36] < 0.7 * a.supply_pressure_pa)
    )
    assert np.all(np.abs(state[12:18]) < 0.01)
    rates = K.rhs(
        state,
        state[12:18] * a.rated_current_ma,  # the current that holds the spools at their bias
        sim._m_extra,
        sim._h_extra,
        True,
        sim._pk,
        sim._base,
        sim._plat,
        sim._leg0,
        sim._plat_params,
    )
    assert np.abs(rates[6:12]).max() < 1e-9  # no acceleration
    assert np.abs(rates[0:6]).max() == 0.0
    assert np.abs(rates[12:42]).max() < 0.1  # spools, pressures (< 0.1 Pa/s), network at rest
    assert abs(rates[42]) < 1e-3  # the pump meets the null leakage


def test_zero_current_holds_position_up_to_leakage_drift(model):
    def drift(external, internal=0.0):
        actuator = dataclasses.replace(
            ActuatorParams(),
            external_leakage_m3_per_s_pa=external,
            internal_leakage_m3_per_s_pa=internal,
            null_leakage_m3s=0.0,  # an ideal valve is closed at null
        )
        sim = Simulator(at_mid(duration_s=2.0), actuator=actuator, model=model, record=False)
        start = sim.delta_l_m.copy()
        sim.run(0.0, 0.0, 0.0)
        assert np.all(sim.current_ma == 0.0)
        return sim.delta_l_m - start

    assert np.abs(drift(0.0)).max() < 1e-10  # sealed: holds exactly
    small, large = drift(1e-15), drift(1e-14)
    assert np.all(small < 0)  # leaking oil lets the platform sink
    np.testing.assert_allclose(large, 10 * small, rtol=0.05)  # drift proportional to leakage
    assert np.abs(drift(ActuatorParams().external_leakage_m3_per_s_pa, 2e-13)).max() < 1e-5


def test_pid_holds_the_rest_pose_against_the_null_leakage(model):
    # with the real valve the spools start at their null bias and the PIDs at zero current:
    # the loops take over within milliseconds and hold the pose to a few µm
    sim = Simulator(at_mid(duration_s=1.0), model=model)
    start = sim.delta_l_m.copy()
    sim.run()
    assert np.abs(sim.delta_l_m - start).max() < 2e-5
    assert np.abs(sim.current_ma).max() < 0.5


def test_hydraulic_energy_in_exceeds_mechanical_energy_out(model):
    sim = Simulator(paper_case(2, duration_s=9.0), model=model)
    sim.run()
    rec = sim.recording()
    a = sim.actuator
    supply = np.stack(
        [
            H.supply_flows(rec.spool[k], rec.p_a_pa[k], rec.p_b_pa[k], rec.p_s_pa[k], sim._pk)
            for k in range(len(rec.t_s))
        ]
    )
    back = supply - rec.q_a_m3s - rec.q_b_m3s  # what returns to tank (metering and leakage)
    p_in = (rec.p_s_pa[:, None] * supply - a.tank_pressure_pa * back).sum(axis=1)
    hydraulic_force = rec.p_a_pa * a.piston_area_m2 - rec.p_b_pa * a.annulus_area_m2
    p_out = (hydraulic_force * rec.velocity_m_s).sum(axis=1)
    dt = np.diff(rec.t_s)
    e_in = np.sum(0.5 * (p_in[1:] + p_in[:-1]) * dt)
    e_out = np.sum(0.5 * (p_out[1:] + p_out[:-1]) * dt)
    # the valves, leaks and damping network dissipate: net hydraulic energy in ≥ work on the pistons
    assert e_in >= e_out
    # and the work on the pistons ≥ the mechanism's energy gain (seal and joint friction dissipate)
    kin0, pot0 = model.energy(rec.pose[0], rec.twist[0])
    kin1, pot1 = model.energy(rec.pose[-1], rec.twist[-1])
    gain = kin1 + pot1 - kin0 - pot0
    assert gain > 1000.0  # the 1000 kg platform was lifted 0.17 m
    assert e_out >= gain


def test_oil_is_conserved_in_every_chamber_over_a_whole_case_2_run(model):
    # Integrated net port flow into each chamber, each volume counted as the oil it
    # carries at atmospheric pressure (Q / v(p)), equals the change of the chamber's oil
    # V / v(p): volume change and compressibility of the oil–air mixture together.
    cfg = SimulatorConfig(substep_s=5e-4, record_period_s=5e-4)  # every RK4 step of 0.5 ms
    sim = Simulator(paper_case(2), model=model, config=cfg)
    sim.run()
    rec = sim.recording()
    pk = sim._pk
    q_d, _ = H.damping_flow(rec.p_a_pa, rec.p_b_pa, rec.p_d_pa, pk)
    net_a, net_b = H.port_flows(rec.p_a_pa, rec.p_b_pa, rec.q_a_m3s, rec.q_b_m3s, q_d, pk)
    v_a, v_b = H.chamber_volumes(rec.delta_l_m, pk)
    for net, vol, p in ((net_a, v_a, rec.p_a_pa), (net_b, v_b, rec.p_b_pa)):
        spec = H.mixture_volume(p, pk)
        inflow = simpson(net / spec, x=rec.t_s, axis=0)
        oil = vol / spec
        change = oil[-1] - oil[0]
        throughput = simpson(np.abs(net / spec), x=rec.t_s, axis=0)
        assert np.all(throughput > 5e-4)  # ≥ 0.5 L went through every chamber
        np.testing.assert_allclose(inflow, change, atol=1e-7 * throughput.max())
        # without the compressibility the balance would be off by far more
        assert np.abs(inflow - (vol[-1] - vol[0])).max() > 100 * np.abs(inflow - change).max()


def test_spool_stops_at_its_stroke_under_an_overdriving_current(model):
    # a PID allowed 2x the rated current drives the spools into their stops
    cfg = SimulatorConfig(current_limit_ma=80.0)
    sim = Simulator(paper_case(2, duration_s=6.0), model=model, config=cfg)
    sim.run(20000.0, 0.0, 0.0)
    rec = sim.recording()
    assert np.abs(rec.current_ma).max() > 1.2 * sim.actuator.rated_current_ma
    opening = np.array(rec.metrics(start_s=0.0)["max_spool_opening"])
    assert opening.max() == 1.0 and np.all(opening <= 1.0)


def test_recorded_signals_agree_with_independent_computations(model):
    sim = Simulator(paper_case(2, duration_s=7.0), model=model)
    sim.run()
    rec = sim.recording()
    # legs from the recorded poses by the kinematics module, the reference from the
    # trajectory's poses (not its ΔL table), the pressures' force and the velocity by the
    # Jacobian: each a different path from the one the recording took
    np.testing.assert_allclose(rec.delta_l_m, kinematics.inverse_kinematics(rec.pose), atol=1e-12)
    np.testing.assert_allclose(
        rec.reference_delta_l_m,
        kinematics.inverse_kinematics(sim.trajectory.pose(rec.t_s)),
        atol=1e-12,
    )
    np.testing.assert_allclose(
        rec.velocity_m_s, kinematics.leg_rates(rec.pose, rec.twist), rtol=1e-12, atol=1e-15
    )
    # the step outputs (from the PID's reference table) agree with the recording's last sample
    np.testing.assert_allclose(sim.delta_l_m, rec.delta_l_m[-1], atol=1e-15)
    np.testing.assert_allclose(sim.error_m, rec.error_m[-1], atol=1e-15)
    assert rec.t_s[-1] == pytest.approx(7.0)
    np.testing.assert_allclose(np.diff(rec.t_s), sim.config.record_period_s, rtol=1e-9)


def test_closure_residual_measures_a_gap(model, monkeypatch):
    """The recording's closure residual comes from Pinocchio's placements, so it sees a gap."""
    from stewart_pin.recording import closure_residual

    pose = kinematics.mid_stroke_pose() + [0.01, -0.02, 0.03, 0.02, -0.03, 0.05]
    assert closure_residual(model, pose) < 1e-12
    exact = model.configuration

    def one_leg_long(p):
        q = exact(p)
        q[3 * 4 + 2] += 1e-3  # piston 5 one millimetre out
        return q

    monkeypatch.setattr(model, "configuration", one_leg_long)
    assert closure_residual(model, np.array([pose, pose])) == pytest.approx(1e-3, rel=1e-9)


def test_save_load_round_trip(tmp_path, model):
    sim = Simulator(paper_case(1, duration_s=1.0), model=model)
    sim.run()
    rec = sim.recording()
    path = rec.save(tmp_path / "run")
    back = Recording.load(path)
    for name in (
        "t_s",
        "delta_l_m",
        "error_m",
        "current_ma",
        "p_a_pa",
        "p_s_pa",
        "q_b_m3s",
        "force_n",
        "pose",
    ):
        np.testing.assert_array_equal(getattr(back, name), getattr(rec, name))
    cfg = back.configuration()
    assert cfg["geometry"] == sim.geometry
    assert cfg["actuator"] == sim.actuator
    assert cfg["simulator"] == sim.config
    assert cfg["inertia"] == sim.inertia
    np.testing.assert_array_equal(cfg["trajectory"].delta_l(rec.t_s), rec.reference_delta_l_m)
    np.testing.assert_array_equal(back.max_abs_error_m(0.0), rec.max_abs_error_m(0.0))


def test_runs_are_deterministic_and_gains_act_every_step(model):
    def run(gains_after):
        sim = Simulator(paper_case(2, duration_s=6.0), model=model, record=False)
        for _ in range(250):
            sim.step()
        for _ in range(25):
            sim.step(*gains_after)
        return sim

    a, b = run((8000, 0.1, 0.1)), run((8000, 0.1, 0.1))
    np.testing.assert_array_equal(a.state, b.state)
    c = run((np.full(6, 11000.0), np.full(6, 800.0), np.zeros(6)))
    assert np.abs(c.error_m).max() < np.abs(a.error_m).max()
    d = run((0.0, 0.0, 0.0))
    # with zero gains only the filtered derivative term of earlier steps remains, decaying
    assert np.abs(d.current_ma).max() < 1e-3 * np.abs(a.current_ma).max()


def test_scipy_integrator_agrees_with_the_compiled_rk4(model):
    traj = Trajectory(
        (paper_sine(0.06, np.radians(3.44), 0.525 * np.pi),),
        duration_s=0.6,
        rise_s=0.0,
        motion_start_s=0.1,
    )
    fast = Simulator(traj, model=model)
    fast.run()
    slow = Simulator(
        traj, model=model, config=SimulatorConfig(integrator="scipy", rtol=1e-9, atol=1e-11)
    )
    slow.run()
    a, b = fast.recording(), slow.recording()
    assert np.abs(a.error_m - b.error_m).max() < 1e-7  # 0.1 µm: RK4 at 0.5 ms vs DOP853 at 1e-9


def test_a_blow_up_raises_simulation_error_with_time_not_nan(model):
    # a 10 ms step everywhere (no finer step near the stops) diverges; the valve at 20 Hz,
    # which that step still follows (the paper's 80 Hz one is refused before any step)
    from stewart_pin.hydraulics import ActuatorParams

    cfg = SimulatorConfig(
        substep_s=0.01, pid_period_s=0.02, record_period_s=0.01, end_stop_refine=1
    )
    valve = ActuatorParams(valve_frequency_hz=20.0)
    sim = Simulator(paper_case(2, duration_s=6.0), model=model, config=cfg, actuator=valve)
    with pytest.raises(SimulationError) as err:
        sim.run()
    assert "t = " in str(err.value) and err.value.time_s < 6.0
    assert np.all(np.isfinite(sim.state))


def test_end_stops_hold_and_are_reported(model):
    # a reference beyond the stroke (check disabled): cylinder 3 is driven into its stops
    traj = Trajectory((paper_sine(0.09, np.radians(4.01), 0.525 * np.pi),), duration_s=9.0)
    with pytest.raises(StrokeError):
        Simulator(traj, model=model)
    sim = Simulator(paper_case(2), model=model)
    sim.reset(traj, check_stroke=False)
    sim.run()
    rec = sim.recording()
    assert sim.end_stop_contact and rec.config["end_stop_contact"]
    assert np.abs(rec.end_stop_force_n[:, 2]).max() > 0
    assert rec.delta_l_m[:, 2].max() < 0.3 + 2e-3 and rec.delta_l_m[:, 2].min() > -2e-3


def test_bad_configuration_and_gains_give_clear_errors(model):
    with pytest.raises(ParameterError, match="agent_step_s / pid_period_s"):
        SimulatorConfig(pid_period_s=0.03)
    with pytest.raises(ParameterError, match="integrator"):
        SimulatorConfig(integrator="euler")
    with pytest.raises(ParameterError, match="substep_s"):
        SimulatorConfig(substep_s=-1.0)
    for tau in (-0.1, np.nan, np.inf):
        with pytest.raises(ParameterError, match="derivative_filter_s"):
            SimulatorConfig(derivative_filter_s=tau)
    other = Geometry(stroke_m=0.32)
    with pytest.raises(ParameterError, match="model was built for another Geometry"):
        Simulator(Trajectory(duration_s=1.0, geometry=other), model=model)
    sim = Simulator(at_mid(), model=model)
    with pytest.raises(ParameterError, match="trajectory 'custom' was built for"):
        sim.reset(Trajectory(duration_s=1.0, geometry=other))
    with pytest.raises(ValueError, match="kp"):
        sim.step(-1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="kd"):
        sim.step(1.0, 0.0, np.nan)
    with pytest.raises(ValueError, match="gain ki .* six numbers or one"):
        sim.step(1.0, [0.0] * 5, 0.0)
    sim.run()
    with pytest.raises(SimulationError, match="duration"):
        sim.step()


def test_pid_sampled_at_the_configured_period(model):
    # current is piecewise constant over PID periods in the recording
    cfg = SimulatorConfig(pid_period_s=0.01, mechanics_period_s=0.01)
    sim = Simulator(paper_case(2, duration_s=5.5), model=model, config=cfg)
    sim.run()
    rec = sim.recording()
    cur = rec.current_ma[rec.t_s > 5.0]
    changes = np.flatnonzero(np.any(np.diff(cur, axis=0) != 0, axis=1))
    steps = np.diff(rec.t_s[rec.t_s > 5.0][changes])
    # t in (5, 5.5]: the current changes at (nearly) every one of the 50 PID samples, and
    # only there (an empty `steps` would pass the spacing check vacuously)
    assert len(changes) >= 45
    np.testing.assert_allclose(steps, 0.01, atol=1e-9)


def test_a_run_clear_of_the_stops_reports_no_contact_and_the_stroke_test_is_strict(model):
    sim = Simulator(at_mid(duration_s=0.2), model=model)
    sim.run()
    assert not sim.end_stop_contact and sim.end_stop_first_contact_s is None
    assert sim.max_end_stop_penetration_m == 0.0
    assert not sim.out_of_stroke
    stroke = sim.geometry.stroke_m
    for values, out in (
        ([0.0, 0.1, 0.2, stroke, 0.15, 0.05], False),  # on the limits is inside
        ([0.0, 0.1, 0.2, stroke + 1e-9, 0.15, 0.05], True),
        ([0.1, -1e-9, 0.2, 0.25, 0.15, 0.05], True),
    ):
        sim.delta_l_m = np.array(values)
        assert sim.out_of_stroke is out, values


def test_end_stop_failure_names_the_cylinder_and_the_depth(model):
    sim = Simulator(at_mid(), model=model)
    sim._diag[:] = [0.0999, 4.0, 17.0, 1e-5]  # cylinder 5, 99.9 mm deep, first at substep 17
    with pytest.raises(
        SimulationError, match=r"cylinder 5 went 99\.9 mm through its end stop \(limit 20 mm\)"
    ):
        sim._check_state()
    assert sim.end_stop_contact
    assert sim.end_stop_first_contact_s == pytest.approx(17 * sim.config.substep_s)


def test_pinocchio_leg_path_steps_as_the_compiled_one():
    """leg_dynamics="pinocchio" runs the block-by-block RK4 loop in Python, "compiled" one
    fused kernel call per step: the same integrator and the same dynamics to rounding
    (the pose and twist agree to 1e-13 after 10 agent steps; another integrator on the
    Python path, DOP853 for instance, leaves them ~4e-11 apart)."""
    traj = paper_case(2, 5.4)
    states = {}
    for legs in ("compiled", "pinocchio"):
        sim = Simulator(traj, record=False, config=SimulatorConfig(leg_dynamics=legs))
        sim.reset()
        for _ in range(10):
            sim.step(9000.0, 8.0, 4.0)
        states[legs] = sim.state.copy()
    np.testing.assert_allclose(
        states["pinocchio"][:12], states["compiled"][:12], rtol=0, atol=1e-13
    )
