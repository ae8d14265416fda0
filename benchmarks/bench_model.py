"""Microseconds per call of the kinematics and the closed-chain dynamics.

Baseline in the same run: Pinocchio's ``constraintDynamics`` alone (StdVec constraint
models built once, q and v given), which is the floor for any constrained forward
dynamics through Pinocchio.  Each figure is the best of several repeats of a timed loop.

Run:  python benchmarks/bench_model.py [--repeats 7] [--number 2000]
"""

from __future__ import annotations

import argparse
import platform
import timeit

import numpy as np
import pinocchio as pin

from stewart_pin import kinematics as kin
from stewart_pin import newton_euler
from stewart_pin.model import StewartModel


def best_us(fn, number: int, repeats: int) -> float:
    fn()  # warm up (and compile)
    return min(timeit.repeat(fn, number=number, repeat=repeats)) / number * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--number", type=int, default=2000)
    args = parser.parse_args()

    sm = StewartModel()
    rng = np.random.default_rng(0)
    pose = kin.mid_stroke_pose() + np.r_[rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.05, 0.05, 3)]
    twist = np.r_[rng.normal(0, 0.2, 3), rng.normal(0, 0.4, 3)]
    twist_dot = np.r_[rng.normal(0, 2.0, 3), rng.normal(0, 4.0, 3)]
    forces = sm.inverse_dynamics(pose, twist, twist_dot)
    poses = kin.mid_stroke_pose() + rng.uniform(-0.05, 0.05, (1000, 6))
    delta_l = kin.inverse_kinematics(pose)
    q, v = sm.configuration(pose), sm.velocity(pose, twist)
    tau = np.zeros(24)
    tau[sm.iv_piston] = forces

    n, r = args.number, args.repeats
    baseline = best_us(
        lambda: pin.constraintDynamics(
            sm.model, sm.data, q, v, tau, sm.cms, sm.cds, sm.prox_settings
        ),
        n,
        r,
    )
    rows = [
        ("inverse kinematics, one pose", best_us(lambda: kin.inverse_kinematics(pose), n, r)),
        (
            "inverse kinematics, 1000-pose series",
            best_us(lambda: kin.inverse_kinematics(poses), max(n // 20, 1), r),
        ),
        ("leg Jacobian, one pose", best_us(lambda: kin.leg_jacobian(pose), n, r)),
        (
            "forward kinematics (Newton, from mid pose)",
            best_us(lambda: kin.forward_kinematics(delta_l), n // 10, r),
        ),
        ("configuration q(pose) (closed form)", best_us(lambda: sm.configuration(pose), n, r)),
        ("reduced_dynamics (M, h)", best_us(lambda: sm.reduced_dynamics(pose, twist), n, r)),
        (
            "constrained forward dynamics",
            best_us(lambda: sm.forward_dynamics(pose, twist, forces), n, r),
        ),
        (
            "constrained inverse dynamics (24x24)",
            best_us(lambda: sm.inverse_dynamics(pose, twist, twist_dot), n, r),
        ),
        (
            "paper Newton-Euler inverse dynamics",
            best_us(lambda: newton_euler.inverse_dynamics(pose, twist, twist_dot), n, r),
        ),
    ]
    print(
        f"pin {pin.__version__}, numpy {np.__version__}, Python {platform.python_version()}, {platform.processor() or platform.machine()}"
    )
    print(f"best of {r} repeats\n")
    print(f"{'call':46s} {'us/call':>9s} {'x baseline':>11s}")
    print(f"{'pin.constraintDynamics alone (baseline)':46s} {baseline:9.1f} {1.0:11.2f}")
    for name, us in rows:
        print(f"{name:46s} {us:9.1f} {us / baseline:11.2f}")
    fd = dict(rows)["constrained forward dynamics"]
    print(
        f"\nPython around constraintDynamics in forward_dynamics: {fd - baseline:.1f} us "
        f"({(fd - baseline) / baseline:.2f}x the call itself)"
    )


if __name__ == "__main__":
    main()
