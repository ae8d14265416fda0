"""Training recipes: named, versioned ``stewart-pin train`` configurations in TOML.

A recipe is a TOML file with a ``[recipe]`` table (``name``, ``version``, ``summary``) and a
``[train]`` table of :class:`rl.train.Args` fields, nested tables for the nested settings
(``[train.ddpg]``, ``[train.ddpg.noise]``, ``[train.reward]``, ``[train.gain_box]``,
``[train.validation]``). Fields it does not set keep their dataclass defaults. The
recipes the package ships live beside this module (``rl/recipes/NAME-vK.toml``) and are
named ``NAME-vK``; any other file is given by its path::

    stewart-pin train --case 2                          # the case's default recipe
    stewart-pin train --case 2 --config fast-v1         # a shipped recipe by name
    stewart-pin train --case 2 --config my.toml --episodes 80   # a file, one field overridden

A sweep spec's ``recipe`` key reads the same files, and its ``[train]`` table is the same
table (``rl.experiment``). Every key is checked against the dataclass it sets and every
value against the field's type before any work (:class:`RecipeError` names the key, the
value and what it must be); the dataclasses' own checks then run on the result.
"""

from __future__ import annotations

import dataclasses
import hashlib
import tomllib
import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

RECIPE_DIR = Path(__file__).resolve().parent
"""Where the shipped recipes are (package data)."""

DEFAULT_RECIPES: dict[int, str] = {1: "bar-case1-v1", 2: "bar-case2-v1"}
"""The recipe ``stewart-pin train --case N`` trains with when no ``--config`` is given:
the configuration that reaches the 20 % bar fastest in that case (docs/guide/agent.md,
"Recipes"; one recipe does not serve both cases: the case-2 recipe's excess term and
half update rate miss case 1, the case-1 recipe misses case 2 within its budget)."""


class RecipeError(ValueError):
    """A recipe is malformed: the message names the file, the key and what it must be."""


@dataclass(frozen=True)
class Recipe:
    """One loaded recipe: its identity and its ``[train]`` table."""

    name: str
    """``NAME-vK`` for a shipped recipe, else the file's path."""
    version: int
    summary: str
    train: dict[str, Any]
    """The ``[train]`` table as read (nested dicts for nested settings)."""
    sha256: str
    """Digest of the file's bytes: config.json records which text a run used."""

    def to_dict(self) -> dict[str, Any]:
        """What a run's config.json records of its recipe."""
        return {
            "name": self.name,
            "version": self.version,
            "summary": self.summary,
            "sha256": self.sha256,
        }


def shipped_recipes() -> list[str]:
    """Names of the recipes the package ships, sorted."""
    return sorted(p.stem for p in RECIPE_DIR.glob("*.toml"))


def recipe_path(name_or_path: str | Path) -> Path:
    """The file of a shipped recipe's name, or ``name_or_path`` itself if it is a file."""
    text = str(name_or_path)
    if text in shipped_recipes():
        return RECIPE_DIR / f"{text}.toml"
    path = Path(text)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise RecipeError(f"recipe file {path} does not exist or is not a regular file")
        return path
    raise RecipeError(
        f"no recipe {text!r}: give a shipped recipe ({', '.join(shipped_recipes())}) "
        "or the path of a .toml file"
    )


def load_recipe(name_or_path: str | Path) -> Recipe:
    """Read and check a recipe (its keys and value types against :class:`rl.train.Args`)."""
    from rl.train import Args

    path = recipe_path(name_or_path)
    raw = path.read_bytes()
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise RecipeError(f"recipe {path} is not valid TOML: {exc}") from None
    unknown = set(data) - {"recipe", "train"}
    if unknown:
        raise RecipeError(
            f"recipe {path} has unknown table(s) {sorted(unknown)}; tables: recipe, train"
        )
    meta = data.get("recipe", {})
    if not isinstance(meta, dict):
        raise RecipeError(f"recipe {path}: [recipe] must be a table")
    extra = set(meta) - {"name", "version", "summary"}
    if extra:
        raise RecipeError(f"recipe {path}: [recipe] has unknown key(s) {sorted(extra)}")
    version = meta.get("version", 1)
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise RecipeError(
            f"recipe {path}: [recipe] version must be an integer >= 1, got {version!r}"
        )
    summary = meta.get("summary", "")
    if not isinstance(summary, str):
        raise RecipeError(f"recipe {path}: [recipe] summary must be a string, got {summary!r}")
    train = data.get("train", {})
    shipped = path.parent == RECIPE_DIR and path.stem in shipped_recipes()
    recipe = Recipe(
        name=path.stem if shipped else str(path),
        version=version,
        summary=summary,
        train=train,
        sha256=hashlib.sha256(raw).hexdigest(),
    )
    if shipped and meta.get("name") is not None and not path.stem.startswith(f"{meta['name']}-v"):
        raise RecipeError(f"recipe {path}: [recipe] name {meta['name']!r} does not match the file")
    apply_table(Args(), train, f"{path}: [train]")  # every key and type checked now
    return recipe


def default_recipe(case: int) -> str:
    """The name of the recipe ``stewart-pin train --case {case}`` uses by default."""
    if case not in DEFAULT_RECIPES:
        raise RecipeError(f"--case must be one of {sorted(DEFAULT_RECIPES)}, got {case!r}")
    return DEFAULT_RECIPES[case]


# ----------------------------------------------------------------------- tables onto dataclasses
def apply_table(obj: Any, table: Any, where: str, error: type[ValueError] = RecipeError) -> Any:
    """``obj`` (a dataclass instance) with the TOML ``table`` applied: nested tables into
    nested dataclasses, arrays into tuples, strings into paths; each key must be a field
    and each value of the field's type (``error`` names ``where``, the key and the type)."""
    if not isinstance(table, dict):
        raise error(f"[{where}] must be a table, got {table!r}")
    hints = typing.get_type_hints(type(obj))
    fields = {f.name: f for f in dataclasses.fields(obj)}
    changes: dict[str, Any] = {}
    for key, value in table.items():
        if key not in fields:
            raise error(f"[{where}] has no key {key!r}; keys: {sorted(fields)}")
        current = getattr(obj, key)
        if dataclasses.is_dataclass(current) and isinstance(value, dict):
            changes[key] = apply_table(current, value, f"{where}.{key}", error)
            continue
        converted = _convert(value, hints[key])
        if converted is _MISMATCH:
            raise error(f"[{where}] {key} = {value!r} must be {_type_name(hints[key])}")
        changes[key] = converted
    try:
        return dataclasses.replace(obj, **changes)
    except (TypeError, ValueError) as exc:
        raise error(f"[{where}]: {exc}") from None


_MISMATCH = object()


def _convert(value: Any, hint: Any) -> Any:
    """``value`` as the annotated type ``hint`` (TOML's types: int, float, str, bool,
    arrays), or ``_MISMATCH``; ints pass as floats, never floats as ints or bools as numbers."""
    origin = get_origin(hint)
    if origin is Literal:
        return (
            value
            if any(value == a and type(value) is type(a) for a in get_args(hint))
            else _MISMATCH
        )
    if origin in (typing.Union, types.UnionType):
        for option in get_args(hint):
            if option is type(None):
                continue
            out = _convert(value, option)
            if out is not _MISMATCH:
                return out
        return _MISMATCH
    if origin is tuple:
        if not isinstance(value, list | tuple):
            return _MISMATCH
        args = get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            items = [_convert(v, args[0]) for v in value]
        elif len(args) == len(value):
            items = [_convert(v, a) for v, a in zip(value, args, strict=True)]
        else:
            return _MISMATCH
        return _MISMATCH if any(i is _MISMATCH for i in items) else tuple(items)
    if hint is bool:
        return value if isinstance(value, bool) else _MISMATCH
    if hint is int:
        return value if isinstance(value, int) and not isinstance(value, bool) else _MISMATCH
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            return _MISMATCH
        return float(value)
    if hint is str:
        return value if isinstance(value, str) else _MISMATCH
    if hint is Path:
        return Path(value) if isinstance(value, str) else _MISMATCH
    if dataclasses.is_dataclass(hint):
        return _MISMATCH  # a nested table is handled by the caller
    return value  # a type TOML cannot spell more precisely: the dataclass checks it


def _type_name(hint: Any) -> str:
    origin = get_origin(hint)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(hint))
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in get_args(hint))
    if origin is tuple:
        args = get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"an array of {_type_name(args[0])}"
        return f"an array of {len(args)} ({', '.join(_type_name(a) for a in args)})"
    if hint is type(None):
        return "absent (None)"
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string"}.get(
        hint, getattr(hint, "__name__", str(hint))
    )
