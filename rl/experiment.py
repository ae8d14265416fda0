"""Experiments as data: a TOML spec, validated by dataclasses, expanded into runs.

A spec names controllers x cases x seeds x plant variants x trajectory sets (see
``rl/experiments/example.toml`` for every key with a comment). :func:`load_spec` reads and
checks it (an unknown key, a wrong type or a value out of range is a :class:`SpecError`
naming it); :meth:`ExperimentSpec.runs` expands it into the :class:`Run` s that
``stewart-pin sweep`` executes:

``train/case{c}/seed{s}``
    ``stewart-pin train`` for DDPG-PID with the spec's ``[train]`` settings; its policy is
    selected by the spec's selection rule (``rl/selection.py``).
``search/case{c}``
    the best-fixed-gains search (``rl/search.py``), scored by the same rule on the same
    validation trajectories.
``eval/case{c}/{controller}/{trajectory set}@{plant}``
    one controller (one seed of a trained one) on every trajectory of a set, on one plant,
    *without retuning*: the test set on the nominal and every perturbed plant, and every
    other evaluated set (held-out families, the other case's trajectory) on the nominal
    plant.

Controllers are names: ``pid`` (the paper's 8000, 0.1, 0.1), ``best_fixed`` (the search's
gains), ``ddpg_pid`` (one policy per seed), and any other name is handed to the env as its
``controller`` option (the model-based controllers of :mod:`stewart_pin.controllers`) under the
paper's PID gains; a name the env does not know is an error at load time.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from stewart_pin.trajectories import PAPER_CASES, SineFamily, Trajectory, paper_case, sine_family
from stewart_pin.variants import STANDARD_VARIANTS, PlantVariant

if TYPE_CHECKING:
    from rl.search import SearchConfig
    from rl.train import Args as TrainArgs

BUILTIN_CONTROLLERS = ("pid", "best_fixed", "ddpg_pid")
PID_GAINS = (8000.0, 0.1, 0.1)
"""The paper's PID (kp mA/m, ki mA/(m s), kd mA s/m): the baseline of every reduction."""
SWEEP_OWNED_TRAIN_KEYS = ("case", "seed", "run_dir", "policy_out", "select_on", "validation")
"""``rl.train.Args`` fields the sweep sets itself; a spec's [train] table may not."""


class SpecError(ValueError):
    """An experiment spec is malformed; the message names the key and what it must be."""


@dataclass(frozen=True)
class TrajectorySet:
    """A named set of reference trajectories, built per case."""

    kind: Literal["paper", "sines"]
    """'paper': one paper case's trajectory; 'sines': seeded :func:`sine_family` draws."""
    case: Literal["same", "other"] = "same"
    """For 'paper': the run's own case or the other one."""
    seeds: tuple[int, ...] = ()
    """For 'sines': one trajectory per seed."""
    family: SineFamily = SineFamily()
    """For 'sines': amplitude and frequency ranges relative to the case."""

    def __post_init__(self) -> None:
        if self.kind not in ("paper", "sines"):
            raise SpecError(f"trajectory set kind = {self.kind!r} must be 'paper' or 'sines'")
        if self.case not in ("same", "other"):
            raise SpecError(f"trajectory set case = {self.case!r} must be 'same' or 'other'")
        object.__setattr__(self, "seeds", tuple(self.seeds))
        if self.kind == "sines" and not self.seeds:
            raise SpecError("a 'sines' trajectory set needs at least one seed")
        if len(set(self.seeds)) != len(self.seeds):
            raise SpecError(f"trajectory set seeds {list(self.seeds)} has duplicates")

    def trajectories(self, case: int, duration_s: float) -> list[Trajectory]:
        if self.kind == "paper":
            other = {1: 2, 2: 1}[case]
            return [paper_case(case if self.case == "same" else other, duration_s)]
        return [
            sine_family(case, s, self.family, duration_s, name=f"case {case} sines {s}")
            for s in self.seeds
        ]


@dataclass(frozen=True)
class EvaluateSpec:
    """What every controller is evaluated on."""

    trajectory_sets: tuple[str, ...] = ("test",)
    """Sets evaluated on the nominal plant (the test set first; never the validation set)."""
    plants: tuple[str, ...] = ()
    """Perturbed plants, each evaluated on the test set."""
    figures: bool = False
    """Also write ``stewart-pin simulate``'s figures into every evaluation directory."""
    recordings: bool = True
    """Write every evaluation's recording.npz (replayable in the viewer; ~9 MB for 20 s)."""


@dataclass(frozen=True)
class Run:
    """One unit of a sweep: a training, a search or an evaluation, with its dependencies."""

    id: str
    kind: Literal["train", "search", "eval"]
    case: int
    seed: int | None = None
    controller: str | None = None
    trajectory_set: str | None = None
    plant: str | None = None
    deps: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class ExperimentSpec:
    """A whole experiment (the schema of a spec file)."""

    name: str
    """Label of the study."""
    cases: tuple[int, ...] = (1, 2)
    """The paper's cases."""
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    """Training seeds of every trained controller."""
    controllers: tuple[str, ...] = BUILTIN_CONTROLLERS
    """The ladder: 'pid' (required: the baseline), 'best_fixed', 'ddpg_pid', env controllers."""
    selection: Literal["validation", "training-trajectory"] = "validation"
    """The selection rule of policies and fixed gains (rl/selection.py)."""
    validation: str = "validation"
    """Name of the trajectory set that selection uses (kind 'sines')."""
    test: str = "test"
    """Name of the test trajectory set (reported, never selected on)."""
    recipe: str | None = None
    """The training recipe the [train] table starts from (``rl/recipes``: a shipped name
    such as ``bar-case2-v1``, a TOML file's path, or ``"default"``: each case's default
    recipe, ``rl.recipes.DEFAULT_RECIPES``); None: ``rl.train.Args``'s dataclass defaults
    (the ``fast-v1`` recipe)."""
    train: dict[str, Any] = field(default_factory=dict)
    """Settings of ``stewart-pin train`` over the recipe (its Args fields; tables for ddpg,
    reward, ...: the same table as a recipe's [train])."""
    search: dict[str, Any] = field(default_factory=dict)
    """Settings of the best-fixed-gains search (rl.search.SearchConfig fields)."""
    trajectory_sets: dict[str, TrajectorySet] = field(default_factory=dict)
    """Named trajectory sets."""
    plants: dict[str, PlantVariant] = field(default_factory=lambda: dict(STANDARD_VARIANTS))
    """Named plants (the standard perturbations by default); 'nominal' is always there."""
    evaluate: EvaluateSpec = EvaluateSpec()
    """What the controllers are evaluated on."""
    source: str = ""
    """The spec's text (hashed to tell a changed spec from the one a sweep started with)."""

    def __post_init__(self) -> None:
        bad = [c for c in self.cases if c not in PAPER_CASES]
        if bad or not self.cases:
            raise SpecError(f"cases = {list(self.cases)} must be a non-empty subset of [1, 2]")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise SpecError(f"seeds = {list(self.seeds)} must be non-empty and distinct")
        from rl.train import MAX_SEED

        for seed in self.seeds:
            if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
                raise SpecError(f"seeds: {seed!r} is not an integer in [0, {MAX_SEED}]")
        if "pid" not in self.controllers:
            raise SpecError(
                f"controllers = {list(self.controllers)} must include 'pid' (every reduction is "
                "against it, on the same trajectory and plant)"
            )
        if len(set(self.controllers)) != len(self.controllers):
            raise SpecError(f"controllers = {list(self.controllers)} has duplicates")
        external = [c for c in self.controllers if c not in BUILTIN_CONTROLLERS]
        if external:
            check_env_controllers(external)
        if self.selection not in ("validation", "training-trajectory"):
            raise SpecError(
                f"selection = {self.selection!r} must be 'validation' or 'training-trajectory'"
            )
        for role in ("validation", "test"):
            name = getattr(self, role)
            if name not in self.trajectory_sets:
                raise SpecError(
                    f"{role} = {name!r} names no trajectory set; sets: {sorted(self.trajectory_sets)}"
                )
        if self.trajectory_sets[self.validation].kind != "sines":
            raise SpecError(f"the validation set {self.validation!r} must be of kind 'sines'")
        if self.trajectory_sets[self.test] != TrajectorySet(kind="paper"):
            raise SpecError(
                f"the test set {self.test!r} must be the case's paper trajectory "
                "(kind = 'paper', case = 'same')"
            )
        sets = self.evaluate.trajectory_sets
        if self.test not in sets:
            raise SpecError(f"evaluate.trajectory_sets = {list(sets)} must include the test set")
        for name in sets:
            if name not in self.trajectory_sets:
                raise SpecError(f"evaluate.trajectory_sets names unknown set {name!r}")
            if name == self.validation:
                raise SpecError(
                    f"evaluate.trajectory_sets includes the validation set {name!r}: results "
                    "are never reported on what selected them"
                )
        val_seeds = set(self.trajectory_sets[self.validation].seeds)
        for name in sets:
            ts = self.trajectory_sets[name]
            overlap = val_seeds & set(ts.seeds)
            if ts.kind == "sines" and ts.family == self.trajectory_sets[self.validation].family:
                if overlap:
                    raise SpecError(
                        f"set {name!r} shares seeds {sorted(overlap)} and its family with the "
                        "validation set: it would contain validation trajectories"
                    )
        plants = dict(self.plants)
        plants.setdefault("nominal", PlantVariant("nominal"))
        object.__setattr__(self, "plants", plants)
        for name in self.evaluate.plants:
            if name not in plants:
                raise SpecError(
                    f"evaluate.plants names unknown plant {name!r}; plants: {sorted(plants)}"
                )
        self.train_args(self.cases[0], self.seeds[0], Path("."))  # checks [train]
        self.search_config()  # checks [search]

    # ------------------------------------------------------------------ derived settings
    @property
    def digest(self) -> str:
        return hashlib.sha256(self.source.encode()).hexdigest()[:16]

    def run_inputs(self, run: Run) -> dict[str, Any]:
        """Everything of the spec that decides the run's result (its deps' inputs included),
        except a training's episode count: raising it extends a training, it does not make
        another one. JSON-ready; :meth:`run_digest` hashes it."""
        from rl.train import args_to_dict, env_kwargs

        args = self.train_args(run.case, run.seed or 0, Path("."))
        if run.kind == "train":
            d = args_to_dict(args)
            for key in ("run_dir", "quiet", "torch_threads", "episodes"):
                d.pop(key)
            return {"run": run.to_dict(), "train": d}
        shared = {"run": run.to_dict(), "env": env_kwargs(args)}
        if run.kind == "search":
            sel = self.validation if self.selection == "validation" else self.test
            return {
                **shared,
                "search": dataclasses.asdict(self.search_config()),
                "selection": self.selection,
                "on": dataclasses.asdict(self.trajectory_sets[sel]),
            }
        deps = {}
        for dep in run.deps:
            dep_run = next(r for r in self.runs() if r.id == dep)
            deps[dep] = self.run_inputs(dep_run)
            if dep_run.kind == "train":
                deps[dep]["episodes"] = args.episodes
        assert run.trajectory_set is not None and run.plant is not None  # an evaluation
        return {
            **shared,
            "trajectories": dataclasses.asdict(self.trajectory_sets[run.trajectory_set]),
            "plant": dict(self.plants[run.plant].scale),
            "deps": deps,
        }

    def run_digest(self, run: Run) -> str:
        text = json.dumps(self.run_inputs(run), sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def train_args(self, case: int, seed: int | None, run_dir: Path) -> TrainArgs:
        """``rl.train.Args`` of one training run (the spec's [train] over the defaults)."""
        from rl.selection import ValidationSet
        from rl.train import Args

        owned = sorted(set(self.train) & set(SWEEP_OWNED_TRAIN_KEYS))
        if owned:
            raise SpecError(f"[train] may not set {owned}: the sweep sets them per run")
        base = Args()
        if self.recipe is not None:
            from rl.recipes import RecipeError
            from rl.train import recipe_args

            try:
                base = recipe_args(case, None if self.recipe == "default" else self.recipe)
            except RecipeError as exc:
                raise SpecError(f"recipe = {self.recipe!r}: {exc}") from None
        base = _replace(base, self.train, "train")
        vset = self.trajectory_sets[self.validation]
        args = dataclasses.replace(
            base,
            case=case,
            seed=seed or 0,
            run_dir=run_dir,
            select_on=self.selection,
            validation=ValidationSet(vset.seeds, vset.family),
            quiet=True,
            torch_threads=1,
        )
        from rl.train import check_args

        problem = check_args(args)  # the command's own checks, before any run starts
        if problem is not None:
            # the option names as the table's keys: "--episode-steps" -> "episode_steps"
            keys = re.sub(r"--([a-z][a-z.-]*)", lambda m: m[1].replace("-", "_"), problem)
            raise SpecError(f"[train] {keys}")
        return args

    def search_config(self) -> SearchConfig:
        from rl.search import SearchConfig

        return _replace(SearchConfig(), self.search, "search")

    # ------------------------------------------------------------------ expansion
    def runs(self) -> list[Run]:
        """Every run of the experiment, dependencies before dependants."""
        out: list[Run] = []
        ev = self.evaluate
        scenarios = [(s, "nominal") for s in ev.trajectory_sets] + [
            (self.test, p) for p in ev.plants if p != "nominal"
        ]
        for case in self.cases:
            instances: list[tuple[str, int | None, tuple[str, ...]]] = []
            for ctrl in self.controllers:
                if ctrl == "ddpg_pid":
                    for seed in self.seeds:
                        train = Run(f"train/case{case}/seed{seed}", "train", case, seed)
                        out.append(train)
                        instances.append((ctrl, seed, (train.id,)))
                elif ctrl == "best_fixed":
                    search = Run(f"search/case{case}", "search", case)
                    out.append(search)
                    instances.append((ctrl, None, (search.id,)))
                else:
                    instances.append((ctrl, None, ()))
            for ctrl, run_seed, deps in instances:
                label = ctrl if run_seed is None else f"{ctrl}-seed{run_seed}"
                for tset, plant in scenarios:
                    out.append(
                        Run(
                            f"eval/case{case}/{slug(label)}/{slug(tset)}@{slug(plant)}",
                            "eval",
                            case,
                            run_seed,
                            ctrl,
                            tset,
                            plant,
                            deps,
                        )
                    )
        return out


def slug(name: str) -> str:
    """A directory-safe form of a label ('payload+30%' -> 'payload+30pct')."""
    return re.sub(r"[^A-Za-z0-9+._-]", "_", name.replace("%", "pct").replace(" ", "-"))


def check_env_controllers(names: list[str]) -> None:
    """SpecError unless the env takes a ``controller`` option that accepts every name."""
    from rl.env import StewartPIDEnv

    if "controller" not in inspect.signature(StewartPIDEnv).parameters:
        raise SpecError(
            f"controllers {names} are not built in ({list(BUILTIN_CONTROLLERS)}) and the env "
            "has no 'controller' option to resolve them (the model-based controllers of the "
            "feedforward issue add it)"
        )
    for name in names:
        try:
            options: dict[str, Any] = {"controller": name}
            StewartPIDEnv(**options)
        except (TypeError, ValueError, KeyError) as exc:
            raise SpecError(f"controller {name!r} is not known to the env: {exc}") from None


# ---------------------------------------------------------------------- loading
def _replace(obj: Any, overrides: dict[str, Any], where: str) -> Any:
    """``obj`` (a dataclass) with ``overrides`` applied, nested tables into nested
    dataclasses, every key and value type checked (``rl.recipes.apply_table``)."""
    from rl.recipes import apply_table

    return apply_table(obj, overrides, where, error=SpecError)


def _check_keys(table: dict[str, Any], allowed: set[str], where: str) -> None:
    unknown = set(table) - allowed
    if unknown:
        raise SpecError(f"{where} has unknown key(s) {sorted(unknown)}; keys: {sorted(allowed)}")


def spec_from_dict(data: dict[str, Any], source: str = "") -> ExperimentSpec:
    """Build and validate a spec from the parsed TOML."""
    top = {f.name for f in dataclasses.fields(ExperimentSpec)} - {"source"}
    _check_keys(data, top, "the spec")
    if "name" not in data:
        raise SpecError("the spec needs a name")
    kwargs: dict[str, Any] = {}
    for key in ("name", "selection", "validation", "test", "recipe"):
        if key in data:
            if key == "recipe" and not isinstance(data[key], str):
                raise SpecError(
                    f"recipe must be a string (a recipe's name or path), got {data[key]!r}"
                )
            kwargs[key] = data[key]
    for key in ("cases", "seeds", "controllers"):
        if key in data:
            if not isinstance(data[key], list):
                raise SpecError(f"{key} must be a list, got {data[key]!r}")
            kwargs[key] = tuple(data[key])
    for key in ("train", "search"):
        if key in data:
            if not isinstance(data[key], dict):
                raise SpecError(f"[{key}] must be a table")
            kwargs[key] = data[key]
    sets = {}
    for name, table in data.get("trajectory_sets", {}).items():
        where = f"[trajectory_sets.{name}]"
        if not isinstance(table, dict):
            raise SpecError(f"{where} must be a table")
        _check_keys(table, {"kind", "case", "seeds", "family"}, where)
        family = table.get("family", {})
        try:
            fam = _replace(SineFamily(), family, f"trajectory_sets.{name}.family")
            sets[name] = TrajectorySet(
                kind=table.get("kind", "sines"),
                case=table.get("case", "same"),
                seeds=tuple(table.get("seeds", ())),
                family=fam,
            )
        except ValueError as exc:
            raise SpecError(f"{where}: {exc}") from None
    kwargs["trajectory_sets"] = sets
    if "plants" in data:
        plants = {}
        for name, table in data["plants"].items():
            if not isinstance(table, dict):
                raise SpecError(f"[plants.{name!r}] must be a table of 'group.field' = factor")
            try:
                plants[name] = PlantVariant(name, {k: v for k, v in table.items()})
            except ValueError as exc:
                raise SpecError(str(exc)) from None
        kwargs["plants"] = plants
    if "evaluate" in data:
        ev = data["evaluate"]
        _check_keys(ev, {"trajectory_sets", "plants", "figures", "recordings"}, "[evaluate]")
        kwargs["evaluate"] = EvaluateSpec(
            trajectory_sets=tuple(ev.get("trajectory_sets", ("test",))),
            plants=tuple(ev.get("plants", ())),
            figures=bool(ev.get("figures", False)),
            recordings=bool(ev.get("recordings", True)),
        )
    try:
        return ExperimentSpec(**kwargs, source=source)
    except SpecError:
        raise
    except (TypeError, ValueError) as exc:
        raise SpecError(str(exc)) from None


def load_spec(path: str | Path) -> ExperimentSpec:
    """Read and validate a TOML spec file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SpecError(f"cannot read spec {path}: {exc}") from None
    except UnicodeDecodeError as exc:
        raise SpecError(
            f"{path} is not a TOML text file (not UTF-8: {exc.reason} at byte {exc.start})"
        ) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{path} is not valid TOML: {exc}") from None
    return spec_from_dict(data, source=text)
