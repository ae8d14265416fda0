"""Experiment specs, trajectory families, plant variants, and a sweep on a local Ray that is
stopped mid-way and resumed: nothing runs twice, nothing is lost."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest

from rl.experiment import SpecError, load_spec, spec_from_dict
from stewart_pin.params import ParameterError
from stewart_pin.trajectories import SineFamily, TrajectoryError, sine_family
from stewart_pin.variants import STANDARD_VARIANTS, PlantVariant

EXAMPLE = Path(__file__).resolve().parents[1] / "rl" / "experiments" / "example.toml"


def _spec(**changes) -> dict:
    import tomllib

    data = tomllib.loads(EXAMPLE.read_text())
    for key, value in changes.items():
        if value is None:
            data.pop(key)
        else:
            data[key] = value
    return data


def test_the_example_spec_expands_into_trainings_searches_and_evaluations():
    spec = load_spec(EXAMPLE)
    runs = spec.runs()
    ids = [r.id for r in runs]
    assert len(ids) == len(set(ids))
    trains = [r for r in runs if r.kind == "train"]
    assert {(r.case, r.seed) for r in trains} == {(c, s) for c in (1, 2) for s in (0, 1)}
    # one instance per (controller, seed) x (3 sets on the nominal plant + 2 plants on test)
    evals = [r for r in runs if r.kind == "eval"]
    assert len(evals) == 2 * (1 + 1 + 2) * (3 + 2)
    ddpg = [r for r in evals if r.controller == "ddpg_pid" and r.case == 2 and r.seed == 1]
    assert {r.deps for r in ddpg} == {("train/case2/seed1",)}
    assert {(r.trajectory_set, r.plant) for r in ddpg} == {
        ("test", "nominal"),
        ("heldout", "nominal"),
        ("other_case", "nominal"),
        ("test", "payload+30%"),
        ("test", "friction x2"),
    }
    args = spec.train_args(2, 1, Path("r"))
    assert (args.episodes, args.episode_steps, args.select_on) == (6, 200, "validation")
    assert args.ddpg.learning_starts == 256 and args.validation.seeds == (1000, 1001)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"colour": 1}, "unknown key(s) ['colour']"),
        ({"controllers": ["best_fixed", "ddpg_pid"]}, "must include 'pid'"),
        ({"controllers": ["pid", "mpc"]}, "'mpc'"),
        ({"cases": [3]}, "subset of [1, 2]"),
        ({"train": {"episodes": 3, "seed": 4}}, "may not set ['seed']"),
        ({"train": {"episodez": 3}}, "no key 'episodez'"),
        ({"search": {"kp_pointz": 3}}, "[search] has no key 'kp_pointz'"),
        ({"evaluate": {"trajectory_sets": ["test", "validation"]}}, "includes the validation set"),
        ({"evaluate": {"trajectory_sets": ["heldout"]}}, "must include the test set"),
        ({"evaluate": {"trajectory_sets": ["test"], "plants": ["moon"]}}, "unknown plant 'moon'"),
        ({"validation": "test"}, "must be of kind 'sines'"),
        ({"selection": "best"}, "selection = 'best'"),
    ],
)
def test_a_bad_spec_is_rejected_naming_the_key(changes, message):
    with pytest.raises(SpecError) as err:
        spec_from_dict(_spec(**changes))
    assert message in str(err.value)


def test_a_held_out_set_cannot_hold_validation_trajectories():
    data = _spec()
    data["trajectory_sets"]["heldout"] = dict(data["trajectory_sets"]["validation"])
    with pytest.raises(SpecError, match="shares seeds"):
        spec_from_dict(data)


def test_sine_family_is_seeded_admissible_and_says_when_nothing_fits():
    fam = SineFamily(amplitude_scale=(0.5, 1.0), frequency_scale=(0.6, 1.4))
    a, b, c = sine_family(2, 7, fam), sine_family(2, 7, fam), sine_family(2, 8, fam)
    t = np.linspace(0, 20, 2001)
    np.testing.assert_array_equal(a.delta_l(t), b.delta_l(t))
    assert not np.allclose(a.delta_l(t), c.delta_l(t))
    for traj in (a, c):
        motion = t[t >= traj.motion_start_s]
        d = traj.delta_l(motion)
        assert d.min() >= fam.margin_m and d.max() <= 0.3 - fam.margin_m
    # each coordinate's peak never exceeds the case amplitude times the scale's top
    tp = np.linspace(0, 15, 3001)
    peak = np.abs(sum(comp.offset(tp) for comp in a.components)).max(axis=0)
    assert np.all(peak <= np.array([0.06] * 3 + [np.radians(3.44)] * 3) + 1e-12)
    with pytest.raises(TrajectoryError, match="none of 3 draws"):
        sine_family(2, 0, SineFamily(amplitude_scale=(10.0, 10.0), max_draws=3))


def test_plant_variants_scale_the_named_fields_and_reject_unknown_ones():
    from stewart_pin.hydraulics import ActuatorParams
    from stewart_pin.params import Inertia

    kw = STANDARD_VARIANTS["payload+30%"].simulator_kwargs()
    assert kw["inertia"].platform_mass_kg == pytest.approx(1.3 * Inertia().platform_mass_kg)
    np.testing.assert_allclose(
        kw["inertia"].platform_inertia_kgm2, 1.3 * np.array(Inertia().platform_inertia_kgm2)
    )
    assert "actuator" not in kw
    f = STANDARD_VARIANTS["friction x2"].simulator_kwargs()["actuator"]
    assert f.coulomb_friction_n == 2 * ActuatorParams().coulomb_friction_n
    assert f.viscous_friction_ns_per_m == 2 * ActuatorParams().viscous_friction_ns_per_m
    assert STANDARD_VARIANTS["nominal"].simulator_kwargs() == {}
    with pytest.raises(ParameterError, match="no field 'bulk_modulus'"):
        PlantVariant("x", {"actuator.bulk_modulus": 1.1})
    with pytest.raises(ParameterError, match="must be finite and > 0"):
        PlantVariant("x", {"actuator.bulk_modulus_pa": -1.0})


def test_search_over_several_trajectories_scores_the_mean_worst_ratio():
    from rl.env import StewartPIDEnv
    from rl.rollout import fixed_gains_rollout
    from rl.search import SearchConfig, best_fixed_gains

    cfg = SearchConfig(kp_points=2, ki_grid=(0.1,), kd_grid=(0.1,), refine_evaluations=0)
    trajs = [sine_family(2, s, duration_s=6.0) for s in (1, 2)]
    envs = [StewartPIDEnv(trajectory=t, agent_start_s=4.0) for t in trajs]
    base = [fixed_gains_rollout(e, 8000, 0.1, 0.1).max_abs_error_m(5.0) for e in envs]
    found = best_fixed_gains(envs, base, cfg)
    # recompute the winner's score by hand: the mean over trajectories of the worst ratio
    ratios = [
        fixed_gains_rollout(e, found.kp, found.ki, found.kd).max_abs_error_m(5.0) / b
        for e, b in zip(envs, base, strict=True)
    ]
    assert found.score == pytest.approx(np.mean([r.max() for r in ratios]), rel=1e-12)
    assert found.max_abs_error_m.shape == (2, 6)
    assert min(e["score"] for e in found.evaluations) == found.score
    # the paper's PID is a candidate, scoring exactly 1
    assert any(e["score"] == pytest.approx(1.0) for e in found.evaluations)


def test_a_model_based_controller_keeps_the_nominal_model_on_a_perturbed_plant(tmp_path):
    """Evaluated without retuning: on payload +30 % the feedforward still models 1000 kg
    (left to itself the simulator would give the controller the plant's 1300 kg)."""
    from rl.env import StewartPIDEnv
    from rl.sweep import _controller
    from stewart_pin.hydraulics import ActuatorParams
    from stewart_pin.params import Inertia
    from stewart_pin.trajectories import paper_case

    spec = spec_from_dict(_spec(controllers=["pid", "pid+ff+load"]))
    run = next(r for r in spec.runs() if r.controller == "pid+ff+load" and r.plant == "payload+30%")
    kwargs, _, _ = _controller(spec, run, tmp_path)
    plant = spec.plants[run.plant].simulator_kwargs()
    assert plant["inertia"].platform_mass_kg == pytest.approx(1300.0)
    env = StewartPIDEnv(**{**kwargs, "trajectory": paper_case(run.case), "simulator_kwargs": plant})
    model = env.controller.resolved(ActuatorParams(), plant["inertia"])  # what the simulator does
    assert model.name == "pid+ff+load" and model.inertia == Inertia()
    unguarded = StewartPIDEnv(trajectory=paper_case(run.case), controller="pid+ff+load")
    assert (
        unguarded.controller.resolved(ActuatorParams(), plant["inertia"]).inertia
        == plant["inertia"]
    )


TINY_SPEC = """
name = "tiny"
cases = [2]
seeds = [0]
controllers = ["pid", "ddpg_pid"]

[train]
episodes = 60
episode_steps = 10
duration_s = 6.0
eval_every = 2
[train.ddpg]
hidden_sizes = [16, 16]
batch_size = 8
learning_starts = 8

[trajectory_sets.validation]
kind = "sines"
seeds = [1000]
[trajectory_sets.test]
kind = "paper"
[trajectory_sets.too_big]          # no draw fits the stroke: its evaluations fail
kind = "sines"
seeds = [5]
family = { amplitude_scale = [10.0, 10.0], max_draws = 2 }

[evaluate]
trajectory_sets = ["test", "too_big"]
plants = ["friction x2"]
"""


def _events(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "sweep.jsonl").read_text().splitlines()]


@pytest.fixture(scope="module")
def ray_session():
    ray = pytest.importorskip("ray")
    from rl.sweep import init_local_ray

    init_local_ray(2)  # on the loopback only, like the sweep's own
    yield ray
    ray.shutdown()


@pytest.mark.slow
def test_a_stopped_sweep_resumes_without_running_anything_twice(tmp_path, ray_session):
    from rl.sweep import DONE, FAILED, run_dir, run_sweep

    spec = spec_from_dict(__import__("tomllib").loads(TINY_SPEC), TINY_SPEC)
    out = tmp_path / "sweep"
    train = run_dir(out, "train/case2/seed0")

    def stop_mid_way(state):
        # stop once an evaluation is complete and the training is part-way through
        rows = 0
        if (train / "progress.csv").exists():
            with (train / "progress.csv").open() as f:
                rows = sum(1 for _ in csv.DictReader(f))
        if state.count("done") >= 1 and rows >= 4:
            raise KeyboardInterrupt

    assert run_sweep(spec, out, quiet=True, on_tick=stop_mid_way) == 130
    first = _events(out)
    done_first = {e["run"] for e in first if e["event"] == "done"}
    assert done_first and "train/case2/seed0" not in done_first
    assert "train/case2/seed0" in {e["run"] for e in first if e["event"] == "stopped"}
    marks = {r: (run_dir(out, r) / DONE).read_bytes() for r in done_first}

    assert run_sweep(spec, out, quiet=True) == 1  # the too_big evaluations fail
    events = _events(out)
    second = [e for e in events[len(first) :]]
    # complete runs are skipped, not run again, and their markers are untouched
    assert done_first <= {e["run"] for e in second if e["event"] == "skip"}
    assert not done_first & {e["run"] for e in second if e["event"] == "start"}
    assert all((run_dir(out, r) / DONE).read_bytes() == b for r, b in marks.items())
    # every run that can succeed completed exactly once over both sessions
    runs = {r.id: r for r in spec.runs()}
    ok = [r for r in runs if "too_big" not in r]
    done_all = [e["run"] for e in events if e["event"] == "done"]
    assert sorted(done_all) == sorted(ok)
    # the training resumed from its checkpoint: every episode logged once
    assert "resuming" in (train / "log.txt").read_text()
    with (train / "progress.csv").open() as f:
        assert [int(r["episode"]) for r in csv.DictReader(f)] == list(range(1, 61))
    # the failed runs carry their cause and blocked nothing else
    for r in runs:
        if "too_big" in r:
            cause = json.loads((run_dir(out, r) / FAILED).read_text())["error"]
            assert "TrajectoryError" in cause and "none of 2 draws" in cause

    import pandas as pd

    table = pd.read_parquet(out / "results.parquet")
    ev = table[table["kind"] == "evaluation"]
    assert sorted(ev["run_id"]) == sorted(r for r in ok if r.startswith("eval/"))
    pid = ev[ev["controller"] == "pid"]
    np.testing.assert_allclose(pid[[f"reduction_{i}" for i in range(1, 7)]], 0.0, atol=1e-15)
    # a DDPG-PID row's reductions are against the PID on the same trajectory and plant
    for plant in ("nominal", "friction x2"):
        d = ev[(ev["controller"] == "ddpg_pid") & (ev["plant"] == plant)].iloc[0]
        p = pid[pid["plant"] == plant].iloc[0]
        e_d = json.loads((run_dir(out, d["run_id"]) / "traj0" / "metrics.json").read_text())
        assert d["reduction_3"] == pytest.approx(
            1 - e_d["max_abs_error_m"][2] / p["max_abs_error_m_3"], rel=1e-12
        )
    learning = table[table["kind"] == "learning"]
    assert sorted(learning["episode"]) == list(range(2, 61, 2))

    from rl.sweep_report import main as report

    assert report([str(out), "--reps", "200"]) == 0
    text = (out / "report.md").read_text()
    assert "Selection rule" in text and "validation: largest mean" in text
    assert (out / "learning_curves.png").exists() and (out / "performance_profile.png").exists()


SAME_RUNS = """
name = "same"
cases = [2]
seeds = [0, 1]
controllers = ["pid", "ddpg_pid"]
[train]
episodes = 3
episode_steps = 40
duration_s = 6.0
eval_every = 3
[train.ddpg]
hidden_sizes = [32, 32]
batch_size = 16
learning_starts = 32
[trajectory_sets.validation]
kind = "sines"
seeds = [1000]
[trajectory_sets.test]
kind = "paper"
[evaluate]
trajectory_sets = ["test"]
"""


@pytest.mark.slow
def test_ray_and_sequential_pools_give_the_same_numbers(tmp_path, ray_session):
    """A seed fixes a run wherever it runs: the same spec on Ray's workers (a worker runs
    several runs one after another; Ray sets OMP_NUM_THREADS=1 there) and one after
    another in this process gives the same training logs and evaluations, bit for bit."""
    import tomllib

    import pandas as pd

    from rl.sweep import build_table, run_dir, run_sweep

    spec = spec_from_dict(tomllib.loads(SAME_RUNS), SAME_RUNS)
    tables, logs = {}, {}
    for mode in ("sequential", "ray"):
        out = tmp_path / mode
        assert run_sweep(spec, out, sequential=mode == "sequential", quiet=True) == 0
        t = build_table(spec, out)
        tables[mode] = t[t["kind"] == "evaluation"].sort_values("run_id").reset_index(drop=True)
        logs[mode] = {
            s: pd.read_csv(run_dir(out, f"train/case2/seed{s}") / "progress.csv")
            for s in spec.seeds
        }
    cols = [f"max_abs_error_m_{i + 1}" for i in range(6)]
    assert len(tables["ray"]) == 3
    np.testing.assert_array_equal(tables["sequential"][cols], tables["ray"][cols])
    for s in spec.seeds:
        a, b = logs["sequential"][s], logs["ray"][s]
        numbers = [c for c in a.columns if "wall" not in c and not c.endswith("per_s")]
        assert a["updates"].iloc[-1] > 0  # the networks were trained, not just rolled out
        pd.testing.assert_frame_equal(a[numbers], b[numbers], check_exact=True)
    # and the seeds differ from each other (the comparison is not between constants)
    assert not logs["ray"][0]["return"].equals(logs["ray"][1]["return"])


def test_sweep_commands_reject_a_bad_spec_and_a_foreign_directory(tmp_path, capsys):
    from stewart_pin.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\ncases = [1]\nseeds = [0]\ncolour = 1\n')
    assert main(["sweep", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "unknown key(s) ['colour']" in capsys.readouterr().err
    assert main(["sweep", str(tmp_path / "missing.toml")]) == 2
    assert "cannot read spec" in capsys.readouterr().err
    assert main(["sweep-report", str(tmp_path)]) == 2
    assert "is not a sweep directory" in capsys.readouterr().err


PID_ONLY = """
name = "pid-only"
cases = [2]
seeds = [0]
controllers = ["pid"]
[train]
duration_s = 6.0
[trajectory_sets.validation]
kind = "sines"
seeds = [1000]
[trajectory_sets.test]
kind = "paper"
[evaluate]
trajectory_sets = ["test"]
plants = ["friction x2"]
"""


@pytest.mark.slow
def test_an_edited_spec_reruns_only_the_runs_it_changes(tmp_path):
    import tomllib

    from rl.sweep import run_dir, run_sweep

    out = tmp_path / "s"

    def sweep(text: str) -> dict[str, list[str]]:
        n = len(_events(out)) if (out / "sweep.jsonl").exists() else 0
        assert (
            run_sweep(spec_from_dict(tomllib.loads(text), text), out, sequential=True, quiet=True)
            == 0
        )
        events = _events(out)[n:]
        return {
            k: sorted(e["run"] for e in events if e["event"] == k)
            for k in ("start", "skip", "stale")
        }

    first = sweep(PID_ONLY)
    assert first["start"] == ["eval/case2/pid/test@friction-x2", "eval/case2/pid/test@nominal"]
    # a new plant adds one run; the others are complete and skipped
    more = sweep(
        PID_ONLY.replace('plants = ["friction x2"]', 'plants = ["friction x2", "payload+30%"]')
    )
    assert more["start"] == ["eval/case2/pid/test@payload+30pct"]
    assert more["skip"] == first["start"]
    # a longer trajectory changes every run: each old directory is moved aside, not lost
    longer = sweep(PID_ONLY.replace("duration_s = 6.0", "duration_s = 7.0"))
    assert longer["start"] == longer["stale"] == first["start"]
    aside = sorted(p.name for p in run_dir(out, "eval/case2/pid").iterdir())
    assert sum(".stale-" in name for name in aside) == 2
    assert "test@payload+30pct" in aside  # not in this spec: left as it was
    assert (out / "spec.toml").read_text().count("duration_s = 7.0") == 1
    assert len(list((out / "specs").iterdir())) == 3


@pytest.mark.slow
def test_compare_reads_the_shipped_study(tmp_path):
    from rl.compare import POLICY_DIR, default_policy
    from stewart_pin.cli import main

    seeds = POLICY_DIR / "case2" / "seeds.json"
    if not seeds.exists():
        pytest.skip("no multi-seed study shipped")
    info = json.loads(seeds.read_text())
    assert default_policy(2) == POLICY_DIR / "case2" / f"seed{info['default_seed']}" / "policy.pt"
    # the default seed is the median validation score's: chosen without the test trajectory
    scores = sorted(s["selection_score"] for s in info["seeds"])
    chosen = next(s for s in info["seeds"] if s["seed"] == info["default_seed"])
    assert chosen["selection_score"] == scores[(len(scores) - 1) // 2]
    import torch

    try:
        assert main(["compare", "--case", "2", "--out", str(tmp_path / "c")]) == 0
    finally:  # compare flushes denormals process-wide; later tests (Hypothesis) need them
        torch.set_flush_denormal(False)
    summary = json.loads((tmp_path / "c" / "summary.json").read_text())
    shipped = json.loads((POLICY_DIR / "case2" / "best_fixed.json").read_text())
    assert summary["controllers"]["best_fixed_pid"]["gains"]["kp"] == shipped["kp"]
    assert "shipped study" in summary["controllers"]["best_fixed_pid"]["source"]
    assert summary["study"]["per_case"]["2"]["ddpg_pid"]["seeds"] == [
        s["seed"] for s in info["seeds"]
    ]
    assert "## The multi-seed study" in (tmp_path / "c" / "report.md").read_text()


# ------------------------------------------------------------------ ownership, locks, markers
def _pid_only(tmp_path: Path) -> Path:
    spec = tmp_path / "pid.toml"
    spec.write_text(PID_ONLY.replace('plants = ["friction x2"]', "plants = []"))
    return spec


def test_a_second_sweep_into_one_out_is_refused_in_one_line(tmp_path, capsys):
    from stewart_pin.cli import main
    from stewart_pin.outputs import dir_lock

    out = tmp_path / "s"
    with dir_lock(out):  # the lock a running sweep (or sweep-report) holds
        assert main(["sweep", str(_pid_only(tmp_path)), "--out", str(out), "--sequential"]) == 2
    err = capsys.readouterr().err
    assert err == (
        f"stewart-pin sweep: --out {out} is in use by another run (pid {os.getpid()}); wait for "
        "it to finish or choose another directory\n"
    )
    assert not out.exists()


def test_a_sweep_refuses_another_commands_run_directory(tmp_path, capsys):
    from stewart_pin.cli import main
    from stewart_pin.outputs import run_output

    out = tmp_path / "sim"
    with run_output(out, "stewart-pin simulate --out sim") as stage:
        (stage / "metrics.json").write_text("{}")
    before = sorted(p.name for p in out.iterdir())
    assert main(["sweep", str(_pid_only(tmp_path)), "--out", str(out), "--sequential"]) == 2
    assert capsys.readouterr().err == (
        f"stewart-pin sweep: --out {out} is a simulate run directory, not a sweep one: a sweep "
        "run does not write into it; choose another --out\n"
    )
    assert sorted(p.name for p in out.iterdir()) == before


def test_a_crafted_done_marker_is_not_trusted_and_the_run_is_done_again(tmp_path, capsys):
    import tomllib

    from rl.sweep import DONE, build_table, run_dir, run_sweep

    text = PID_ONLY.replace('plants = ["friction x2"]', "plants = []")
    spec = spec_from_dict(tomllib.loads(text), text)
    out = tmp_path / "s"
    assert run_sweep(spec, out, sequential=True, quiet=True) == 0
    run_id = "eval/case2/pid/test@nominal"
    marker = run_dir(out, run_id) / DONE
    good = json.loads(marker.read_text())
    assert (
        build_table(spec, out)["max_abs_error_m_1"].iloc[0] == good["rows"][0]["max_abs_error_m_1"]
    )
    crafted = json.loads(marker.read_text())  # the digest kept, a PID error of 1 nm
    crafted["rows"][0] = {**crafted["rows"][0], "max_abs_error_m_1": 1e-9}
    marker.write_text(json.dumps(crafted))
    assert build_table(spec, out).empty  # never shown as a result
    capsys.readouterr()
    assert run_sweep(spec, out, sequential=True, quiet=True) == 0
    assert capsys.readouterr().err.splitlines()[0] == (
        f"warning: {marker.resolve()} fails its checksum (edited or damaged); the run is done again"
    )
    assert json.loads(marker.read_text())["rows"] == good["rows"]  # recomputed: the true value


def test_sweep_report_is_refused_while_the_sweep_holds_its_directory(tmp_path, capsys):
    from stewart_pin.cli import main
    from stewart_pin.outputs import dir_lock

    d = tmp_path / "s"
    d.mkdir()
    (d / "spec.toml").write_text(PID_ONLY)
    with dir_lock(d):  # a sweep running into it
        assert main(["sweep-report", str(d)]) == 2
    assert capsys.readouterr().err == (
        f"stewart-pin sweep-report: sweep directory {d} is in use by another run (pid "
        f"{os.getpid()}); wait for it to finish or choose another directory\n"
    )
    assert sorted(p.name for p in d.iterdir()) == ["spec.toml"]
