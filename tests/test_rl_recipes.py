"""Training recipes (rl/recipes/*.toml): loading, checking, defaults, flags over them,
the sweep spec's reading of the same files, the grouped help."""

from __future__ import annotations

import json
import tomllib

import pytest

from rl.experiment import SpecError, spec_from_dict
from rl.recipes import (
    DEFAULT_RECIPES,
    RECIPE_DIR,
    RecipeError,
    apply_table,
    load_recipe,
    shipped_recipes,
)
from rl.train import Args, grouped_help, parse_args, recipe_args


def _flatten(table: dict, prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    for k, v in table.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _get(obj: object, dotted: str) -> object:
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


@pytest.mark.parametrize("name", shipped_recipes())
def test_every_shipped_recipe_sets_what_its_file_says(name):
    """Each key of the file's [train] table, read by tomllib here, is the value the loaded
    Args carries (arrays as tuples), and every other field keeps its dataclass default."""
    table = tomllib.loads((RECIPE_DIR / f"{name}.toml").read_text())["train"]
    args = recipe_args(2, name)
    flat = _flatten(table)
    for key, value in flat.items():
        got = _get(args, key)
        assert got == (tuple(value) if isinstance(value, list) else value), key
    default = Args()
    assert args.seed == default.seed and args.duration_s == default.duration_s
    if "ddpg.noise.decay_rate" in flat:
        assert args.ddpg.noise.initial_sigma == default.ddpg.noise.initial_sigma
    assert args.config == name


def test_each_case_has_a_shipped_default_recipe():
    assert set(DEFAULT_RECIPES) == {1, 2}
    for case, name in DEFAULT_RECIPES.items():
        assert name in shipped_recipes()
        assert parse_args(["--case", str(case)]).config == name


def test_the_command_line_defaults_are_the_case_recipe_and_flags_override_it():
    args = parse_args(["--case", "2"])
    assert args.ddpg.twin_critics and args.privileged_critic and args.gain_box.scale == "log"
    assert args.reward.k_excess == 1e5 and args.updates_per_step == 0.5
    over = parse_args(["--case", "2", "--ddpg.policy-delay", "3", "--reward.k-excess", "0"])
    assert over.ddpg.policy_delay == 3 and over.reward.k_excess == 0.0
    assert over.ddpg.twin_critics  # the rest of the recipe stays
    plain = parse_args(["--case", "2", "--config", "fast-v1"])
    assert plain == Args(case=2, config="fast-v1")


def test_a_recipe_file_given_by_path(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text("[recipe]\nversion = 3\n[train]\nepisodes = 7\n[train.ddpg]\ngamma = 0.8\n")
    args = parse_args(["--case", "1", "--config", str(path)])
    assert args.episodes == 7 and args.ddpg.gamma == 0.8 and args.config == str(path)
    rec = load_recipe(path)
    assert rec.version == 3 and len(rec.sha256) == 64


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[train]\nepisodes = 'six'\n", "episodes = 'six' must be an integer"),
        ("[train]\nepisodes = 1.5\n", "episodes = 1.5 must be an integer"),
        ("[train]\nnope = 1\n", "has no key 'nope'"),
        ("[train.ddpg]\ngamma = 'x'\n", "gamma = 'x' must be a number"),
        ("[train.gain_box]\nki = [1.0]\n", "ki = [1.0] must be an array of 2"),
        ("[train]\nreward_weights = 'both'\n", "must be one of 'paper', 'pid'"),
        ("[train]\nprivileged_critic = 1\n", "must be a boolean"),
        ("[train.ddpg]\ngamma = 2.0\n", "gamma"),  # the dataclass's own range check
        ("[train]\nseed = 3\n", "may not set ['seed']"),
        ("[trian]\n", "unknown table(s) ['trian']"),
        ("[recipe]\nversion = 0\n", "version must be an integer >= 1"),
        ("[train\n", "not valid TOML"),
    ],
)
def test_a_bad_recipe_is_refused_naming_the_key(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(RecipeError) as exc:
        recipe_args(1, str(path))
    assert message in str(exc.value)


def test_the_command_refuses_a_bad_recipe_in_one_line(tmp_path, capsys):
    from rl.train import main

    path = tmp_path / "bad.toml"
    path.write_text("[train]\nepisodes = 'six'\n")
    assert main(["--config", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "episodes = 'six' must be an integer" in err[0]
    assert main(["--config", "no-such-recipe"]) == 2
    assert "no recipe 'no-such-recipe'" in capsys.readouterr().err


def test_apply_table_keeps_ints_as_floats_and_never_floats_as_ints():
    args = apply_table(Args(), {"duration_s": 12, "ddpg": {"hidden_sizes": [32, 32]}}, "t")
    assert args.duration_s == 12.0 and isinstance(args.duration_s, float)
    assert args.ddpg.hidden_sizes == (32, 32)
    with pytest.raises(RecipeError, match="must be an array of an integer"):
        apply_table(Args(), {"ddpg": {"hidden_sizes": [32.5]}}, "t")


def _spec(**extra: object) -> dict:
    return {
        "name": "s",
        "cases": [1, 2],
        "seeds": [0],
        "trajectory_sets": {
            "validation": {"kind": "sines", "seeds": [1]},
            "test": {"kind": "paper"},
        },
        **extra,
    }


def test_a_sweep_spec_reads_the_same_recipes():
    spec = spec_from_dict(_spec(recipe="default", train={"episodes": 9}))
    for case in (1, 2):
        args = spec.train_args(case, 0, RECIPE_DIR)
        want = recipe_args(case, None)
        assert args.config == DEFAULT_RECIPES[case]
        assert args.ddpg == want.ddpg and args.reward == want.reward
        assert args.episodes == 9  # [train] over the recipe
    named = spec_from_dict(_spec(recipe="fast-v1")).train_args(2, 0, RECIPE_DIR)
    assert named.ddpg == Args().ddpg
    with pytest.raises(SpecError, match="no recipe"):
        spec_from_dict(_spec(recipe="nope"))
    with pytest.raises(SpecError, match="episodes = 'six' must be an integer"):
        spec_from_dict(_spec(train={"episodes": "six"}))


def test_the_help_is_grouped_and_short():
    text = grouped_help(2, None)
    lines = text.splitlines()
    assert len(lines) <= 100
    for group in ("task:", "agent:", "reward:", "budget and selection:", "output:"):
        assert group in lines
    assert "bar-case2-v1" in text and "--help-all" in text
    for name in ("--episodes", "--seed", "--run-dir", "--config", "--reward-weights"):
        assert any(line.strip().startswith(name + " ") for line in lines), name


def test_a_run_records_its_recipe(tmp_path):
    """config.json names the recipe, its version and the digest of its text."""
    from rl.train import main

    run = tmp_path / "run"
    argv = ["--case", "2", "--episodes", "0", "--duration-s", "6.0", "--run-dir", str(run)]
    assert main([*argv, "--quiet", "--eval-every", "0"]) == 0
    config = json.loads((run / "config.json").read_text())
    rec = load_recipe("bar-case2-v1")
    assert config["recipe"] == rec.to_dict()
    assert config["env_kwargs"]["privileged_observation"] is True
    assert config["env_kwargs"]["gain_box"]["scale"] == "log"
