"""Can any gain schedule in the box meet case 1's 20 % bar? The motion-start spike, searched.

The bar: every cylinder's max |e| over t >= 5 s (the motion start) at least 20 % below the
paper's PID (8000, 0.1, 0.1) on the case's test trajectory, measured on the simulator's
recording as ``stewart-pin train``'s evaluations do (the training env, ``record=True``).
If a cylinder's PID maximum is the spike right after the motion start, a policy must cut
that spike by 20 %, and the spike lasts a few agent steps. This script measures, for
every cylinder, the smallest spike peak (max |e| over [5.0, 5.0 + ``--window-s``]) that:

1. any constant gains (the same on all cylinders, from the agent's start at 4 s) on a
   grid over the box reach: kp 5 levels x ki 4 x kd 5 = 100 runs;
2. any schedule of box-corner gains over the first three agent steps after the motion
   start (8^3 = 512 schedules, the last corner held to the window's end; before 5 s the
   paper's PID, or the best constant gains of 1), i.e. the bang-bang schedules that an
   agent with a saturated tanh output can produce where the spike is decided.

and prints the best reduction of the spike against the PID's max over t >= 5 s, per
cylinder. If the best over everything searched is below 20 % for some cylinder, no policy
in the searched classes meets the bar there. It is not a bound over all policies: both
classes give every cylinder the same gains, and on 17 Dec 2026 the shipped case-1 policy
(per-cylinder, state-dependent gains) cut cylinder 5's spike by 17.3 % where these
classes reach 7.7 %.

Run: ``python scripts/case1_bar_bound.py --case 1`` (about a minute on a free core).
"""

from __future__ import annotations

import argparse
import copy
import itertools
import json
import time

import numpy as np

from rl.env import StewartPIDEnv, action_from_gains
from rl.rollout import fixed_gains_rollout
from rl.train import Args, make_env


def _window_peak(env: StewartPIDEnv, t0: float, t1: float) -> np.ndarray:
    assert env.simulator is not None
    rec = env.simulator.recording()
    mask = (rec.t_s >= t0 - 1e-12) & (rec.t_s <= t1 + 1e-12)
    return np.abs(rec.error_m[mask]).max(axis=0)


def _run(env: StewartPIDEnv, actions: list[np.ndarray], until_s: float) -> None:
    """Step ``actions`` in turn, the last one repeated until ``until_s``."""
    k = 0
    while env.simulator is not None and env.simulator.t_s < until_s - 1e-9:
        _, _, terminated, truncated, _ = env.step(actions[min(k, len(actions) - 1)])
        k += 1
        if terminated or truncated:
            break


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", type=int, default=1)
    p.add_argument("--window-s", type=float, default=0.2)
    p.add_argument("--out", default=None, help="write the results as JSON here")
    args = p.parse_args()
    t_cpu = time.process_time()
    env = make_env(Args(case=args.case), evaluation=True)
    box, start = env.gain_box, env.trajectory.motion_start_s
    end = start + args.window_s
    pid = fixed_gains_rollout(env, 8000.0, 0.1, 0.1)
    rec = pid.recording
    pid_max = rec.max_abs_error_m(start)
    late = rec.max_abs_error_m(end)
    mask = rec.t_s >= start - 1e-12
    t_peak = rec.t_s[mask][np.abs(rec.error_m[mask]).argmax(axis=0)]
    print(f"case {args.case}, PID (8000, 0.1, 0.1): max |e| over t >= {start} s, per cylinder")
    for i in range(6):
        print(
            f"  cyl {i + 1}: {1e3 * pid_max[i]:.4f} mm at t = {t_peak[i]:.3f} s; "
            f"over t >= {end:.2f} s: {1e3 * late[i]:.4f} mm"
        )
    need = 0.8 * pid_max

    def act(kp: float, ki: float, kd: float) -> np.ndarray:
        return action_from_gains(kp, ki, kd, box).astype(np.float32)

    # 1. constant gains from the agent's start
    grid = list(
        itertools.product(
            np.linspace(box.kp[0], box.kp[1], 5),
            [0.0, 0.1, 0.5 * box.ki[1], box.ki[1]],
            np.linspace(box.kd[0], box.kd[1], 5),
        )
    )
    best_const = np.full(6, np.inf)
    best_const_gains: list[tuple[float, float, float] | None] = [None] * 6
    scores = []
    for kp, ki, kd in grid:
        env.reset(seed=0)
        _run(env, [act(kp, ki, kd)], end)
        peak = _window_peak(env, start, end)
        scores.append(((peak / pid_max).max(), (kp, ki, kd)))
        for i in range(6):
            if peak[i] < best_const[i]:
                best_const[i], best_const_gains[i] = peak[i], (kp, ki, kd)
    best_overall = min(scores)[1]
    # 2. bang-bang schedules over the first three steps after the motion start
    corners = [act(kp, ki, kd) for kp, ki, kd in itertools.product(box.kp, box.ki, box.kd)]
    best_sched = np.full(6, np.inf)
    for before in ((8000.0, 0.1, 0.1), best_overall):
        env.reset(seed=0)
        _run(env, [act(*before)], start)
        at_start = copy.deepcopy(env)
        assert at_start.simulator is not None
        # copies share the (read-only) Pinocchio model, as the env's own resets do
        model = at_start.simulator.model
        for schedule in itertools.product(corners, repeat=3):
            e = copy.deepcopy(at_start, {id(model): model})
            _run(e, list(schedule), end)
            best_sched = np.minimum(best_sched, _window_peak(e, start, end))
    print(
        f"\nbest spike peak over [{start}, {end:.2f}] s reachable, as a reduction against "
        "the PID's max over t >= 5 s (the bar needs >= 20 % on every cylinder):"
    )
    result = {"case": args.case, "pid_max_abs_error_m": pid_max.tolist(), "cylinders": []}
    for i in range(6):
        r_const = 1 - best_const[i] / pid_max[i]
        r_sched = 1 - best_sched[i] / pid_max[i]
        print(
            f"  cyl {i + 1}: constant gains {r_const:+6.1%} (at {best_const_gains[i]}), "
            f"bang-bang schedules {r_sched:+6.1%}"
            + ("   <- below the bar" if max(r_const, r_sched) < 0.2 else "")
        )
        result["cylinders"].append(
            {
                "cylinder": i + 1,
                "pid_peak_t_s": float(t_peak[i]),
                "best_constant_reduction": float(r_const),
                "best_constant_gains": best_const_gains[i],
                "best_schedule_reduction": float(r_sched),
                "needed_peak_m": float(need[i]),
            }
        )
    print(f"({len(grid)} constant-gain runs, 2 x {len(corners) ** 3} schedules, "
          f"{time.process_time() - t_cpu:.0f} s cpu)")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
