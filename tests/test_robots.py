"""Generic closed-loop consistency checks, on robots nobody here wrote (issue-2 test 8).

The same checks run on the UR5 arm with its tool point held to a fixed point in space,
the Talos humanoid (free-flying base) with its two hands held together, and the Stewart
platform of this project:

* the constraint Jacobian from Pinocchio equals finite differences of the loop residual;
* constrained forward dynamics (``constraintDynamics``) and inverse dynamics invert each
  other, and agree with the KKT system assembled from CRBA and RNEA;
* ABA equals CRBA + RNEA (M⁻¹ (τ − nle)).

The URDFs come from the ``example-robot-data`` wheel (its SDF files cannot be read: the
``pin`` wheel has no SDF parser).
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from stewart_pin import kinematics as kin
from stewart_pin.model import StewartModel


def _robots_dir() -> Path:
    dist = importlib.metadata.distribution("example-robot-data")
    return Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))


@dataclass
class ClosedLoopRobot:
    name: str
    model: pin.Model
    data: pin.Data
    cms: pin.StdVec_RigidConstraintModel
    cds: pin.StdVec_RigidConstraintData
    q: np.ndarray  # a configuration at which every loop is closed


def _point(model, data, joint: int, placement: pin.SE3) -> np.ndarray:
    return (data.oMi[joint] * placement).translation


def _close_loops(name, model, q, pairs) -> ClosedLoopRobot:
    """3D point closures between (joint1, placement1, joint2) with placement2 chosen so the
    loop is closed at q."""
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    cms = pin.StdVec_RigidConstraintModel()
    for joint1, placement1, joint2 in pairs:
        world = data.oMi[joint1] * placement1
        placement2 = pin.SE3(np.eye(3), data.oMi[joint2].actInv(world.translation))
        cms.append(
            pin.RigidConstraintModel(
                pin.ContactType.CONTACT_3D,
                model,
                joint1,
                placement1,
                joint2,
                placement2,
                pin.ReferenceFrame.LOCAL,
            )
        )
    cds = pin.StdVec_RigidConstraintData()
    for cm in cms:
        cds.append(cm.createData())
    pin.initConstraintDynamics(model, data, cms, cds)
    return ClosedLoopRobot(name, model, data, cms, cds, q)


def ur5() -> ClosedLoopRobot:
    path = _robots_dir() / "ur_description" / "urdf" / "ur5_robot.urdf"
    model = pin.buildModelFromUrdf(str(path))
    q = np.array([0.3, -1.1, 1.4, -0.7, 0.9, 0.2])
    tool = model.getJointId("wrist_3_joint")
    # tool point 0.1 m beyond the flange, held to where it is at q
    return _close_loops("ur5", model, q, [(tool, pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.1])), 0)])


def talos() -> ClosedLoopRobot:
    path = _robots_dir() / "talos_data" / "robots" / "talos_reduced.urdf"
    model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    rng = np.random.default_rng(0)
    q = pin.neutral(model)
    q[7:] = rng.uniform(-0.3, 0.3, model.nq - 7)
    q[:3] = [0.1, -0.2, 1.0]
    q[3:7] = pin.Quaternion(pin.exp3(np.array([0.1, -0.05, 0.3]))).coeffs()
    left, right = model.getJointId("arm_left_7_joint"), model.getJointId("arm_right_7_joint")
    # the two hands (a point in front of each wrist) held together where they are at q
    return _close_loops(
        "talos", model, q, [(left, pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.1])), right)]
    )


def stewart() -> ClosedLoopRobot:
    sm = StewartModel()
    pose = kin.mid_stroke_pose() + np.array([0.02, -0.03, 0.01, 0.04, -0.02, 0.05])
    data = sm.model.createData()
    pin.initConstraintDynamics(sm.model, data, sm.cms, sm.cds)
    return ClosedLoopRobot("stewart", sm.model, data, sm.cms, sm.cds, sm.configuration(pose))


ROBOTS = {"ur5": ur5, "talos": talos, "stewart": stewart}


@pytest.fixture(scope="module", params=list(ROBOTS))
def robot(request) -> ClosedLoopRobot:
    return ROBOTS[request.param]()


def _jacobian(r: ClosedLoopRobot, q: np.ndarray) -> np.ndarray:
    pin.computeJointJacobians(r.model, r.data, q)
    for cm, cd in zip(r.cms, r.cds, strict=True):
        cm.calc(r.model, r.data, cd)
    return pin.getConstraintsJacobian(r.model, r.data, r.cms, r.cds)


def _residual_world(r: ClosedLoopRobot, q: np.ndarray) -> np.ndarray:
    pin.forwardKinematics(r.model, r.data, q)
    out = []
    for cm in r.cms:
        out.append(
            _point(r.model, r.data, cm.joint1_id, cm.joint1_placement)
            - _point(r.model, r.data, cm.joint2_id, cm.joint2_placement)
        )
    return np.concatenate(out)


def _frame1_rotations(r: ClosedLoopRobot, q: np.ndarray) -> list[np.ndarray]:
    pin.forwardKinematics(r.model, r.data, q)
    return [(r.data.oMi[cm.joint1_id] * cm.joint1_placement).rotation for cm in r.cms]


def _drift(r: ClosedLoopRobot, q, v) -> np.ndarray:
    """γ = J̇ v: the points' relative classical acceleration (frame 1) when a = 0."""
    pin.forwardKinematics(r.model, r.data, q, v, np.zeros(r.model.nv))
    out = []
    for cm in r.cms:
        acc = []
        for joint, placement in (
            (cm.joint1_id, cm.joint1_placement),
            (cm.joint2_id, cm.joint2_placement),
        ):
            vel = placement.actInv(r.data.v[joint])
            a = placement.actInv(r.data.a[joint])
            rot = (r.data.oMi[joint] * placement).rotation
            acc.append(rot @ (a.linear + np.cross(vel.angular, vel.linear)))
        rot1 = (r.data.oMi[cm.joint1_id] * cm.joint1_placement).rotation
        out.append(rot1.T @ (acc[0] - acc[1]))
    return np.concatenate(out)


def _state(r: ClosedLoopRobot, seed: int):
    rng = np.random.default_rng(seed)
    jac = _jacobian(r, r.q)
    null = np.eye(r.model.nv) - np.linalg.pinv(jac) @ jac
    v = null @ rng.normal(0, 0.3, r.model.nv)  # satisfies the closures at velocity level
    tau = rng.normal(0, 5.0, r.model.nv)
    return v, tau


def test_loop_is_closed_at_the_test_configuration(robot):
    assert np.max(np.abs(_residual_world(robot, robot.q))) < 1e-12


def test_constraint_jacobian_equals_finite_differences(robot):
    r = robot
    eps = 1e-6
    jac = _jacobian(r, r.q)
    rotations = _frame1_rotations(r, r.q)
    fd = np.empty_like(jac)
    for k in range(r.model.nv):
        dq = np.zeros(r.model.nv)
        dq[k] = eps
        plus = _residual_world(r, pin.integrate(r.model, r.q, dq))
        minus = _residual_world(r, pin.integrate(r.model, r.q, -dq))
        fd[:, k] = (plus - minus) / (2 * eps)
    for c, rot in enumerate(rotations):
        fd[3 * c : 3 * c + 3] = rot.T @ fd[3 * c : 3 * c + 3]  # LOCAL: expressed in frame 1
    np.testing.assert_allclose(jac, fd, atol=1e-8)


def test_constrained_forward_and_inverse_dynamics_round_trip(robot):
    r = robot
    v, tau = _state(r, seed=1)
    prox = pin.ProximalSettings(1e-12, 1e-12, 0.0, 1)
    a = pin.constraintDynamics(r.model, r.data, r.q, v, tau, r.cms, r.cds, prox)
    lam = r.data.lambda_c.copy()
    jac = _jacobian(r, r.q)
    # the accelerations keep the loop closed ...
    np.testing.assert_allclose(jac @ a, -_drift(r, r.q, v), atol=1e-8)
    # ... and the inverse dynamics with the constraint forces gives back the torques
    back = pin.rnea(r.model, r.data, r.q, v, a) - jac.T @ lam
    np.testing.assert_allclose(back, tau, atol=1e-8 * max(1.0, np.max(np.abs(tau))))


def test_inverse_then_forward_dynamics_round_trip(robot):
    """A consistent acceleration, τ = rnea(q, v, a) (λ = 0 then balances): forward
    dynamics returns the same acceleration."""
    r = robot
    v, _ = _state(r, seed=2)
    rng = np.random.default_rng(3)
    jac = _jacobian(r, r.q)
    pinv = np.linalg.pinv(jac)
    a = pinv @ (-_drift(r, r.q, v)) + (np.eye(r.model.nv) - pinv @ jac) @ rng.normal(
        0, 1.0, r.model.nv
    )
    tau = pin.rnea(r.model, r.data, r.q, v, a)
    prox = pin.ProximalSettings(1e-12, 1e-12, 0.0, 1)
    a_back = pin.constraintDynamics(r.model, r.data, r.q, v, tau, r.cms, r.cds, prox)
    np.testing.assert_allclose(a_back, a, atol=1e-8 * max(1.0, np.max(np.abs(a))))


def test_constraint_dynamics_equals_kkt_from_crba_and_rnea(robot):
    r = robot
    v, tau = _state(r, seed=4)
    prox = pin.ProximalSettings(1e-12, 1e-12, 0.0, 1)
    a = pin.constraintDynamics(r.model, r.data, r.q, v, tau, r.cms, r.cds, prox)
    mass = pin.crba(r.model, r.data, r.q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    nle = pin.nonLinearEffects(r.model, r.data, r.q, v)
    jac = _jacobian(r, r.q)
    m = jac.shape[0]
    kkt = np.block([[mass, -jac.T], [jac, np.zeros((m, m))]])
    sol = np.linalg.solve(kkt, np.r_[tau - nle, -_drift(r, r.q, v)])
    np.testing.assert_allclose(a, sol[: r.model.nv], atol=1e-8 * max(1.0, np.max(np.abs(a))))


def test_aba_equals_crba_and_rnea(robot):
    r = robot
    v, tau = _state(r, seed=5)
    a = pin.aba(r.model, r.data, r.q, v, tau)
    mass = pin.crba(r.model, r.data, r.q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    nle = pin.rnea(r.model, r.data, r.q, v, np.zeros(r.model.nv))
    np.testing.assert_allclose(
        a, np.linalg.solve(mass, tau - nle), rtol=1e-9, atol=1e-9 * np.max(np.abs(a))
    )
