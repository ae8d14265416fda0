"""scripts/bar_bound.py (the oracle bound on the 20 % bar): a tiny budget on a short run.

Two independent computations of one thing: the reduction the optimiser reports (its own
stepping loop over the search window) and the reduction of the returned schedule
re-simulated by ``rl.rollout.rollout`` on a fresh env and measured by
``Rollout.max_abs_error_m`` + ``rl.selection.worst_reduction``.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("cma")

from rl.rollout import pid_baseline_max_abs_error_m, rollout  # noqa: E402
from rl.selection import worst_reduction  # noqa: E402

DURATION_S = 5.2  # the agent from 4 s, the motion from 5 s: cylinder 5's spike at 5.04 s


@pytest.fixture(scope="module")
def bb():
    return _module()


def _module():
    path = Path(__file__).resolve().parents[1] / "scripts" / "bar_bound.py"
    spec = importlib.util.spec_from_file_location("bar_bound", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def _resimulate(bb, env, case_result, name):
    """The schedule of ``case_result``'s class ``name``, from its JSON, re-run by rollout()
    on ``env`` (another env than the optimiser's)."""
    sch = case_result["classes"][name]["schedule"]
    cls = bb.ScheduleClass(name, tuple(sch["piece_starts_s"][1:]))
    schedule = bb.Schedule(cls, np.asarray(sch["actions"]))
    ro = rollout(env, lambda _obs: schedule.act(env.simulator.t_s))
    # the gains the env held are the schedule's (the JSON's gains in mA/m etc.)
    for k, piece in enumerate(sch["gains"]):
        t0 = env.agent_start_s if k == 0 else sch["piece_starts_s"][k]
        row = int(np.argmin(np.abs(ro.t_s - (t0 + 0.02))))
        np.testing.assert_allclose(ro.kp[row], piece["kp"], rtol=1e-6)
        np.testing.assert_allclose(ro.ki[row], piece["ki"], rtol=1e-6, atol=1e-6)
    err = ro.max_abs_error_m(env.trajectory.motion_start_s)
    pid = pid_baseline_max_abs_error_m(env, env.trajectory.motion_start_s)
    return worst_reduction(err, pid), 1.0 - err / pid


def test_optimised_schedule_resimulates_to_the_reported_reduction(bb):
    env = bb.make_case_env(1, DURATION_S)
    fresh = bb.make_case_env(1, DURATION_S)
    res = bb.run_case(
        1, ["constant", "motion-start"], [4, 4], DURATION_S, 2, 0, 0.3, env=env, popsize=4
    )
    assert res["label"].startswith("ORACLE")
    start = None
    for name in ("constant", "motion-start"):
        c = res["classes"][name]
        assert c["parameters"] == {"constant": 18, "motion-start": 18 * 4}[name]
        assert c["evaluations"] >= 5  # the start and one generation
        # search window = the whole (short) trajectory: the two computations must agree
        assert c["full_window_same"]
        worst, reds = _resimulate(bb, fresh, res, name)
        assert worst == pytest.approx(c["worst_reduction"], abs=1e-12)
        assert worst == pytest.approx(c["search_worst_reduction"], abs=1e-12)
        np.testing.assert_allclose(reds, c["reductions"], atol=1e-12)
        assert c["limiting_cylinder"] == int(np.argmin(reds)) + 1
        mech = c["mechanism"][str(c["limiting_cylinder"])]
        assert mech["full schedule"] == pytest.approx(reds.min(), abs=1e-12)
        assert set(c["mechanism"]) >= {"5"}
        # each class starts from the previous optimum: never worse
        if start is not None:
            assert worst >= start - 1e-12
        start = worst
    md = bb.markdown({"1": res})
    assert "ORACLE" in md.splitlines()[0].upper() and "| 1 | motion-start | 72 |" in md


def test_refined_schedule_is_the_same_schedule(bb):
    env = bb.make_case_env(1, DURATION_S)
    classes = bb.schedule_classes(env.trajectory.motion_start_s, steps=3)
    rng = np.random.default_rng(0)
    coarse = bb.Schedule(classes["causal"], rng.uniform(-1, 1, (5, 18)))
    fine = coarse.refine(classes["rich"])
    assert fine.actions.shape == (classes["rich"].pieces, 18)
    a = bb.window_max_abs_error_m(env, coarse, 5.2)
    np.testing.assert_array_equal(a, env.simulator.recording().max_abs_error_m(5.0))
    b = bb.window_max_abs_error_m(env, fine, 5.2)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(b, env.simulator.recording().max_abs_error_m(5.0))
    with pytest.raises(ValueError, match="lacks the breaks"):
        fine.refine(classes["causal"])
    with pytest.raises(ValueError, match="lacks the breaks"):  # 5.00 s is not a causal break
        bb.Schedule(classes["motion-start"], coarse.actions).refine(classes["rich"])
    # a search window that ends before a cylinder's maximum can only see less error
    full, _ = bb.full_rollout_max_abs_error_m(env, coarse)
    assert np.all(bb.window_max_abs_error_m(env, coarse, 5.1) <= full)
