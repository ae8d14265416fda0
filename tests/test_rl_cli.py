"""train -> resume -> evaluate -> compare through the ``stewart-pin`` command, on a tiny budget."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from stewart_pin.cli import main

TINY = [
    # the CLI's mechanics on the plain learner (the fast-v1 recipe: Args' dataclass
    # defaults); the default recipes have their own tests (tests/test_rl_recipes.py)
    "--config",
    "fast-v1",
    "--case",
    "2",
    "--episode-steps",
    "10",
    "--duration-s",
    "6.0",
    "--eval-every",
    "2",
    "--ddpg.hidden-sizes",
    "16",
    "16",
    "--ddpg.batch-size",
    "8",
    "--ddpg.learning-starts",
    "8",
    "--quiet",
]


@pytest.mark.slow
def test_train_resume_evaluate_compare(tmp_path):
    run = tmp_path / "run"
    assert (
        main(["train", *TINY, "--episodes", "2", "--run-dir", str(run), "--reward-weights", "pid"])
        == 0
    )
    config = json.loads((run / "config.json").read_text())
    # 'pid' weights put the reward's 2.83 mm threshold at each cylinder's PID peak error
    weights = np.array(config["env_kwargs"]["reward"]["error_weights"])
    np.testing.assert_allclose(
        weights * np.array(config["baseline_max_abs_error_m"]), np.sqrt(8e-6), rtol=1e-12
    )
    assert config["args"]["ddpg"]["hidden_sizes"] == [16, 16]
    assert config["command"].startswith("stewart-pin train --config fast-v1 --case 2")
    # resuming the same run to 3 episodes appends exactly one episode
    ships = tmp_path / "ship"
    assert (
        main(["train", *TINY, "--episodes", "3", "--run-dir", str(run), "--policy-out", str(ships)])
        == 0
    )
    with (run / "progress.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(r["episode"]) for r in rows] == [1, 2, 3]
    assert [int(r["global_step"]) for r in rows] == [10, 20, 30]
    assert sorted(p.name for p in ships.iterdir()) == [
        "config.json",
        "eval.csv",
        "policy.pt",
        "progress.csv",
        "run.json",
    ]
    assert any((run / "tb").iterdir())

    out = tmp_path / "eval"
    assert (
        main(
            ["evaluate", "--checkpoint", str(ships / "policy.pt"), "--case", "2", "--out", str(out)]
        )
        == 0
    )
    gains = np.loadtxt(out / "gains.csv", delimiter=",", skiprows=1)
    # the agent acts from 4 s (the rise runs under the paper's PID) to the 6 s end
    assert gains.shape == (100, 19)
    np.testing.assert_allclose(gains[[0, -1], 0], [4.02, 6.0])
    assert np.all((gains[:, 1:7] >= 5000) & (gains[:, 1:7] <= 11000))
    assert (out / "recording.npz").exists() and (out / "gains.png").exists()
    metrics = json.loads((out / "metrics.json").read_text())
    assert len(metrics["max_abs_error_m"]) == 6 and metrics["failure"] is None

    cmp_out = tmp_path / "compare"
    assert (
        main(
            [
                "compare",
                "--case",
                "2",
                "--policy",
                str(ships / "policy.pt"),
                "--out",
                str(cmp_out),
                "--fixed-gains",
                "search",
                "--search.kp-points",
                "2",
                "--search.ki-grid",
                "0.1",
                "--search.kd-grid",
                "0.1",
                "--search.refine-evaluations",
                "1",
            ]
        )
        == 0
    )
    summary = json.loads((cmp_out / "summary.json").read_text())
    for name in ("pid", "ddpg_pid", "best_fixed_pid"):
        assert len(summary["controllers"][name]["max_abs_error_m"]) == 6
        assert "gains" in summary["controllers"][name]
    pid = np.array(summary["controllers"]["pid"]["max_abs_error_m"])
    for name in ("ddpg_pid", "best_fixed_pid"):
        err = np.array(summary["controllers"][name]["max_abs_error_m"])
        np.testing.assert_allclose(summary["reduction_vs_pid"][name], 1 - err / pid, rtol=1e-12)
    # the best fixed gains are never worse than the paper's PID on the search objective
    best = np.array(summary["controllers"]["best_fixed_pid"]["max_abs_error_m"])
    assert np.max(best / pid) <= 1.0 + 1e-12
    # both signed peaks beside the paper's (Section 5: +4.9 / -5.3 mm PID, +5.0 / -3.9 mm DDPG-PID)
    peaks = summary["signed_peaks_all_cylinders_m"]["pid"]
    assert peaks["positive"] == max(summary["controllers"]["pid"]["max_error_m"])
    assert peaks["negative"] == min(summary["controllers"]["pid"]["min_error_m"])
    assert summary["paper"]["signed_peaks_all_cylinders_m"]["pid"]["negative"] == -0.0053
    assert "## Signed peaks, both sides" in (cmp_out / "report.md").read_text()
    for fig in ("errors.png", "gains.png", "reductions.png", "reward_curve.png"):
        assert (cmp_out / fig).exists()
    assert "## Verdict" in (cmp_out / "report.md").read_text()
    # the ladder: the feedforward rungs, preview included, in three windows (t >= 4 s too)
    ladder = summary["ladder"]
    assert {"pid+ff", "pid+ff+load", "pid+ff+load+preview"} <= set(ladder["rows"])
    assert ladder["from_hold_window_s"] == 4.0
    for key in ("max_abs_error_m", "max_abs_error_after_start_m", "max_abs_error_from_hold_m"):
        assert len(ladder[key]["pid+ff+load+preview"]) == 6
    assert "Over t >= 4 s" in (cmp_out / "report.md").read_text()


@pytest.mark.parametrize("command", ["train", "evaluate", "compare"])
def test_commands_reject_bad_case(capsys, command):
    assert main([command, "--case", "3"]) == 2
    assert f"stewart-pin {command}: --case must be 1 or 2, got 3" in capsys.readouterr().err


def test_compare_without_policy_is_a_clear_error(tmp_path, capsys):
    assert (
        main(
            [
                "compare",
                "--case",
                "1",
                "--policy",
                str(tmp_path / "none.pt"),
                "--out",
                str(tmp_path),
            ]
        )
        == 2
    )
    assert "no policy" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["evaluate", "compare", "train"])
def test_damaged_checkpoint_on_the_command_line_is_a_clear_error(tmp_path, capsys, command):
    bad = tmp_path / "run" / "checkpoint.pt"
    bad.parent.mkdir()
    bad.write_bytes(b"not a checkpoint")
    argv = {
        "evaluate": ["evaluate", "--checkpoint", str(bad), "--out", str(tmp_path / "o")],
        "compare": ["compare", "--policy", str(bad), "--out", str(tmp_path / "o")],
        "train": ["train", *TINY, "--episodes", "1", "--run-dir", str(bad.parent)],
    }[command]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"stewart-pin {command}:" in err and "not a stewart-pin DDPG checkpoint" in err


@pytest.mark.parametrize(
    "option, value, message",
    [
        ("--episode-steps", "0", "--episode-steps must be >= 1, got 0"),
        ("--eval-every", "-1", "--eval-every must be >= 0"),
        ("--error-scale-m", "0", "--error-scale-m must be > 0 m"),
        ("--agent-start-s", "30", "agent_start_s = 30.0 must lie in [0, duration 20.0) s"),
        ("--duration-s", "-1", "duration_s = -1.0 must be > 0"),
        ("--duration-s", "7.01", "is not a whole number of agent steps"),
        ("--num-envs", "0", "--num-envs must be >= 1, got 0"),
        ("--updates-per-step", "0.3", "--updates-per-step must be 0, a whole number or 1/k"),
    ],
)
def test_train_bad_options_are_one_line_errors(tmp_path, capsys, option, value, message):
    argv = ["train", "--case", "2", "--quiet", "--run-dir", str(tmp_path), option, value]
    assert main(argv) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "config.json").exists()


@pytest.mark.parametrize(
    "option, value, message",
    [
        ("--steady-from-s", "25", "--steady-from-s must lie in [0, 20.0] s, got 25.0"),
        ("--search.ki-grid", "900", "--search.ki-grid [900.0] must be non-empty and inside"),
    ],
)
def test_compare_bad_options_are_one_line_errors(tmp_path, capsys, option, value, message):
    argv = ["compare", "--case", "1", "--out", str(tmp_path / "o"), option, value]
    assert main(argv) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_compare_search_budget_is_refused_by_the_search_config(tmp_path, capsys):
    argv = ["compare", "--case", "1", "--out", str(tmp_path / "o"), "--search.kp-points", "0"]
    with pytest.raises(SystemExit) as info:  # tyro: SearchConfig refuses it when built
        main(argv)
    assert info.value.code == 2
    assert "SearchConfig.kp_points = 0 is invalid" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_train_with_several_plants_and_an_update_ratio_resumes_exactly(tmp_path):
    vec = [*TINY, "--num-envs", "2", "--updates-per-step", "0.5", "--eval-every", "4"]
    straight, split = tmp_path / "straight", tmp_path / "split"
    assert main(["train", *vec, "--episodes", "4", "--run-dir", str(straight)]) == 0
    assert main(["train", *vec, "--episodes", "2", "--run-dir", str(split)]) == 0
    assert main(["train", *vec, "--episodes", "4", "--run-dir", str(split)]) == 0
    rows = {}
    for name, run in (("straight", straight), ("split", split)):
        with (run / "progress.csv").open() as f:
            rows[name] = list(csv.DictReader(f))
    assert [int(r["episode"]) for r in rows["straight"]] == [1, 2, 3, 4]
    # two plants per round: 20 transitions a round, one update per two transitions once
    # the 8 learning-start transitions are stored
    assert [int(r["global_step"]) for r in rows["straight"]] == [20, 20, 40, 40]
    assert int(rows["straight"][-1]["updates"]) == (40 - 8) // 2 + 1
    assert [r["return"] for r in rows["split"]] == [r["return"] for r in rows["straight"]]


LOG_BOX = ["--gain-box.scale", "log", "--gain-box.ki", "0.1", "800", "--gain-box.kd", "0.1", "400"]


def test_train_with_a_log_gain_box_ships_it_with_the_policy(tmp_path):
    """--gain-box reaches the env, the run's config and the policy file: the policy's
    evaluation env is rebuilt with the log box, whose lower corner is the paper's PID."""
    from rl.compare import load_policy_env
    from rl.env import action_from_gains

    run = tmp_path / "run"
    assert main(["train", *TINY, "--episodes", "2", "--run-dir", str(run), *LOG_BOX]) == 0
    config = json.loads((run / "config.json").read_text())
    assert config["env_kwargs"]["gain_box"]["scale"] == "log"
    _, env, _ = load_policy_env(run / "policy.pt")
    assert env.gain_box.scale == "log" and env.gain_box.ki == (0.1, 800.0)
    np.testing.assert_allclose(action_from_gains(8000.0, 0.1, 0.1, env.gain_box)[6:], -1.0)
    plain = tmp_path / "plain"  # the default box is left out of the env's arguments
    assert main(["train", *TINY, "--episodes", "0", "--run-dir", str(plain)]) == 0
    assert "gain_box" not in json.loads((plain / "config.json").read_text())["env_kwargs"]


def test_train_collects_from_several_plants_with_a_log_box_and_the_preview(tmp_path):
    """--num-envs 2 with the log box and --privileged-critic (the vector env's own
    equality with single envs is tests/test_rl_vector_env.py's)."""
    run = tmp_path / "vec"
    argv = ["train", *TINY, "--run-dir", str(run), "--episodes", "2", "--num-envs", "2"]
    assert main([*argv, *LOG_BOX, "--privileged-critic"]) == 0
    with (run / "progress.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(r["global_step"]) for r in rows] == [20, 20]
    kwargs = json.loads((run / "config.json").read_text())["env_kwargs"]
    assert kwargs["gain_box"]["scale"] == "log" and kwargs["privileged_observation"] is True


def test_train_with_an_excess_term_evaluates_on_single_validation_envs(tmp_path):
    run = tmp_path / "run"
    extra = ["--reward.k-excess", "1e5", "--reward.excess-level-m", "2e-3"]
    assert main(["train", *TINY, "--episodes", "2", "--run-dir", str(run), *extra]) == 0
    with (run / "eval.csv").open() as f:
        (row,) = list(csv.DictReader(f))
    assert np.isfinite(float(row["val_score"]))


def test_train_refuses_peak_terms_with_several_plants(tmp_path, capsys):
    argv = ["train", *TINY, "--run-dir", str(tmp_path), "--num-envs", "2"]
    assert main([*argv, "--reward.k-peak", "1e6"]) == 2
    assert (
        "--reward.k-worst-peak and --reward.k-excess need --num-envs 1" in capsys.readouterr().err
    )
    assert not (tmp_path / "config.json").exists()


def test_train_refuses_a_log_box_from_zero(tmp_path, capsys):
    argv = ["train", *TINY, "--run-dir", str(tmp_path)]
    with pytest.raises(SystemExit):  # tyro: GainBox refuses a log box from ki = 0
        main([*argv, "--gain-box.scale", "log"])
    assert "0 < low for scale 'log'" in capsys.readouterr().err
    assert not (tmp_path / "config.json").exists()
