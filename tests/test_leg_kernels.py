"""The compiled legs' dynamics against Pinocchio, and the compiled agent step against the
Python-refreshed one: two independent computations of the legs' share ΔM, Δh.

``stewart_pin.leg_kernels`` is a world-frame Newton–Euler of each leg body written in
the platform hinge's velocity; Pinocchio's is ``Gᵀ M_full G, Gᵀ (rnea − τ_f)`` of the
URDF tree minus the rigid platform.  They share no code (the compiled one reads the
parameters, not the URDF), so a wrong lever arm, a dropped spin or a friction sign
shows far beyond round-off.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from stewart_pin import kinematics as kin
from stewart_pin import sim_kernels as K
from stewart_pin.leg_kernels import leg_dynamics, packed_legs
from stewart_pin.model import StewartModel
from stewart_pin.params import Geometry, Inertia, ParameterError
from stewart_pin.simulator import Simulator, SimulatorConfig
from stewart_pin.trajectories import paper_case

# the default legs, and legs with moved centres of mass, fat axial inertias and a large
# Hooke friction (so that every term is far above round-off)
PLANTS = [
    (Geometry(), Inertia()),
    (
        dataclasses.replace(Geometry(), hooke_viscous_friction=50.0),
        dataclasses.replace(
            Inertia(),
            barrel_com_m=0.21,
            rod_com_m=0.17,
            barrel_inertia_kgm2=(0.3, 0.05),
            rod_inertia_kgm2=(0.2, 0.03),
            rod_mass_kg=7.0,
        ),
    ),
]


def legs_by_pinocchio(model, pose, twist):
    m_full, h_full = model.reduced_dynamics(pose, twist)
    ine = model.inertia
    pp = np.array([ine.platform_mass_kg, *ine.platform_inertia_kgm2, *ine.platform_com_m])
    m_p, h_p = K.platform_dynamics(pose, twist, pp)
    return m_full - m_p, h_full - h_p


@pytest.mark.parametrize(("geometry", "inertia"), PLANTS)
def test_compiled_leg_dynamics_equal_pinocchios_at_moving_tilted_states(geometry, inertia):
    model = StewartModel(geometry, inertia)
    lp = packed_legs(geometry, inertia)
    base = np.ascontiguousarray(geometry.base_hinges_m)
    plat = np.ascontiguousarray(geometry.platform_hinges_m)
    rng = np.random.default_rng(11)
    for _ in range(6):
        pose = (
            kin.mid_stroke_pose(geometry)
            + np.r_[rng.uniform(-0.06, 0.06, 3), rng.uniform(-0.12, 0.12, 3)]
        )
        twist = np.r_[rng.normal(0, 0.3, 3), rng.normal(0, 0.8, 3)]
        dm_pin, dh_pin = legs_by_pinocchio(model, pose, twist)
        dm, dh = leg_dynamics(pose, twist, base, plat, lp)
        np.testing.assert_allclose(dm, dm_pin, rtol=0, atol=1e-13 * np.abs(dm_pin).max())
        np.testing.assert_allclose(dh, dh_pin, rtol=0, atol=1e-13 * np.abs(dh_pin).max())
        # the velocity-dependent part alone (Coriolis, centrifugal, friction), which the
        # legs' weight would otherwise hide
        dh0_pin = legs_by_pinocchio(model, pose, np.zeros(6))[1]
        dh0 = leg_dynamics(pose, np.zeros(6), base, plat, lp)[1]
        moving_pin, moving = dh_pin - dh0_pin, dh - dh0
        assert np.abs(moving_pin).max() > 0.1  # N or N·m: well above round-off
        np.testing.assert_allclose(
            moving, moving_pin, rtol=0, atol=1e-10 * np.abs(moving_pin).max()
        )


def test_compiled_leg_dynamics_flag_a_universal_joint_singularity():
    g = Geometry()
    lp = packed_legs(g, Inertia())
    base, plat = np.ascontiguousarray(g.base_hinges_m), np.ascontiguousarray(g.platform_hinges_m)
    # leg 1 along its universal joint's first axis: c² = 1 − (x0·u)² = 0
    x0 = lp[10:13]
    pose = np.zeros(6)
    pose[:3] = base[0] + 0.5 * x0 - plat[0]
    m, h = leg_dynamics(pose, np.zeros(6), base, plat, lp)
    assert np.isnan(m).all() and np.isnan(h).all()


@pytest.fixture(scope="module")
def model():
    return StewartModel()


def test_compiled_agent_step_runs_case_2_as_the_pinocchio_refresh_does(model):
    """The whole run with the legs refreshed inside the compiled step equals the run with
    Pinocchio's refresh from Python, to round-off (both held over the same blocks)."""
    runs = {}
    for legs in ("compiled", "pinocchio"):
        sim = Simulator(
            paper_case(2, duration_s=6.0), model=model, config=SimulatorConfig(leg_dynamics=legs)
        )
        sim.run()
        runs[legs] = sim.recording()
    a, b = runs["compiled"], runs["pinocchio"]
    np.testing.assert_allclose(a.delta_l_m, b.delta_l_m, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.p_a_pa, b.p_a_pa, rtol=0, atol=1e-12 * np.abs(b.p_a_pa).max())
    np.testing.assert_allclose(a.current_ma, b.current_ma, rtol=0, atol=1e-9)
    assert np.array_equal(a.t_s, b.t_s)


def test_leg_dynamics_setting_is_checked():
    with pytest.raises(ParameterError, match="leg_dynamics"):
        SimulatorConfig(leg_dynamics="numba")
