"""Mutation testing of the modules where a silent bug would corrupt results (issue 14).

cosmic-ray (pinned in the ``dev`` extras) enumerates the mutants and applies them; this
script scopes them, samples them per module, runs each against the module's relevant
fast tests and writes the tally per module to ``tests/mutation/results.json``::

    {"stewart_pin/hydraulics.py": {"killed": N, "survived": N, "equivalent": N, ...}, ...}

with every mutant's outcome in ``tests/mutation/mutants.json`` (so that later runs add to
it and ``--rerun-survivors`` re-tests the survivors after new tests) and the survivors'
diffs in ``tests/mutation/survivors.md`` (the runs that produced them in ``runs.json``).  A survivor listed in
``tests/mutation/equivalent.toml`` (with the argument why no test can kill it) counts as
``equivalent``.

Scope: mutants inside function bodies (docstrings and class-level parameter defaults
are values, not code; they are pinned by the golden file and the parameter tests);
the meaningful float operators (+ − × ÷ ** swapped, comparisons swapped, numbers
changed, ``not`` added or removed, ``and``/``or``, ``True``/``False``, loops run zero
times, ``break``/``continue``, exception types); never the bit and shift operators on
floats (trivially killed by a TypeError) nor decorator removal (removing ``@njit`` is
a no-op on the results).  For ``rl/env.py``, the reward and termination only.

Numba: a mutated ``@njit`` module must not hide behind a stale compiled cache (numba's
cache of ``sim_kernels`` does not notice a change in the ``hydraulics`` kernels it
inlines), so the tests of the numba modules run with ``NUMBA_DISABLE_JIT=1`` (the
kernels as plain Python; their tests are small enough).  The other modules' tests run
compiled against a numba cache warmed once by the unmutated baseline, which none of
their mutants can invalidate.  Every run works in a scratch copy of the repository;
the working tree is never touched.

Usage (run it under ``nice``; a full run takes hours on two cores)::

    nice -n 10 python scripts/mutation.py --sample 25 --seed 0      # 25 per module
    python scripts/mutation.py --module stewart_pin/pid.py --sample 0  # all of one module
    python scripts/mutation.py --rerun-survivors                    # after adding tests
    python scripts/mutation.py --ci                                 # CI: a few, no files
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import datetime
import difflib
import json
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT_DIR = ROOT / "tests" / "mutation"


@dataclass(frozen=True)
class Target:
    tests: tuple[str, ...]
    """The fast tests that can see a bug in this module (pytest paths or node ids)."""
    numba: bool
    """Whether the module holds @njit kernels (tests then run with NUMBA_DISABLE_JIT=1)."""
    functions: tuple[str, ...] = ()
    """Restrict to these functions / methods (qualified ``Class.method``); all if empty."""


TWINS = "tests/test_kernel_twins.py"
TARGETS: dict[str, Target] = {
    "stewart_pin/hydraulics.py": Target(
        (
            "tests/test_hydraulics.py",
            "tests/test_plant_hand.py",
            TWINS,
            "tests/test_batch_kernels.py::test_vexp_is_libms_exp_to_2_ulp",  # the batch's exp
        ),
        numba=True,
    ),
    "stewart_pin/sim_kernels.py": Target(
        (
            TWINS,
            "tests/test_pid_wiring.py",
            "tests/test_plant_hand.py",
            # the many-plant right-hand side is compiled here too
            "tests/test_batch_kernels.py::test_rhs_batch_equals_the_scalar_right_hand_side_plant_by_plant",
        ),
        numba=True,
    ),
    "stewart_pin/simulator.py": Target(
        (
            "tests/test_pid_wiring.py",
            TWINS,
            "tests/test_simulator.py",
            "tests/test_simulator_convergence.py",  # the reference path
        ),
        numba=False,
    ),
    "stewart_pin/kinematics.py": Target(("tests/test_kinematics.py", TWINS), numba=False),
    "stewart_pin/pid.py": Target(("tests/test_pid.py", "tests/test_pid_wiring.py"), numba=True),
    "stewart_pin/model.py": Target(("tests/test_model.py", TWINS), numba=True),
    "stewart_pin/newton_euler.py": Target(
        ("tests/test_model.py", "tests/test_plant_hand.py", TWINS), numba=False
    ),
    "rl/env.py": Target(
        ("tests/test_rl_env.py",),
        numba=False,
        functions=(
            "thresholded",
            "reward_terms",
            "RewardConfig.__post_init__",
            "StewartPIDEnv._outside",
            "StewartPIDEnv.step",
        ),
    ),
    "rl/checkpoint.py": Target(
        (
            "tests/test_rl_ddpg.py::test_checkpoint_round_trip_and_exact_resume",
            "tests/test_rl_ddpg.py::test_damaged_checkpoint_is_a_clear_error",
            "tests/test_rl_ddpg.py::test_checkpoint_from_other_env_is_a_clear_error",
            "tests/test_rl_ddpg.py::test_policy_file_acts_like_the_agent",
        ),
        numba=False,
    ),
}

_ARITHMETIC = {"Add", "Sub", "Mul", "Div", "Pow"}
_COMPARISON = {"Eq", "NotEq", "Lt", "LtE", "Gt", "GtE"}


def meaningful(operator: str) -> bool:
    """Whether a cosmic-ray operator makes a bug a float computation can show."""
    name = operator.removeprefix("core/")
    if name.startswith("ReplaceBinaryOperator_"):
        a, b = name.split("_")[1:3]
        return a in _ARITHMETIC and b in _ARITHMETIC
    if name.startswith("ReplaceComparisonOperator_"):
        a, b = name.split("_")[1:3]
        return a in _COMPARISON and b in _COMPARISON
    return name != "RemoveDecorator"


def _function_spans(source: str, only: tuple[str, ...]) -> list[tuple[int, int, str]]:
    """(first body line, last line, qualified name) of each function, docstrings excluded."""
    spans = []

    def visit(node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ClassDef):
                visit(child, prefix + child.name + ".")
            elif isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                name = prefix + child.name
                body = child.body
                if (
                    body
                    and isinstance(body[0], ast.Expr)
                    and isinstance(body[0].value, ast.Constant)
                    and isinstance(body[0].value.value, str)
                ):
                    body = body[1:]
                if body and (not only or name in only):
                    spans.append((body[0].lineno, child.end_lineno, name))
                visit(child, name + ".")

    visit(ast.parse(source), "")
    return spans


@dataclass
class Mutant:
    module: str
    operator: str
    occurrence: int
    line: int
    column: int
    function: str
    original: str
    nth: int = 1
    """1 for the first mutant of this operator on a line of this text in this function, 2, ..."""

    @property
    def key(self) -> str:
        """Stable across edits elsewhere in the file: module, function, operator, the line."""
        suffix = f" [#{self.nth}]" if self.nth > 1 else ""
        return f"{self.module}::{self.function}::{self.operator}::{self.original}{suffix}"

    def mutated_text(self, root: Path) -> str:
        """The changed line(s) of the mutant (parses the module: call for a few only)."""
        from cosmic_ray.mutating import mutate_code
        from cosmic_ray.plugins import get_operator

        source = (root / self.module).read_text()
        code = mutate_code(source, get_operator(self.operator)(), self.occurrence)
        if code is None:
            return "<no mutation>"
        old, new = source.splitlines(), code.splitlines()
        changed = [
            new[j].strip()
            for tag, _, _, j1, j2 in difflib.SequenceMatcher(None, old, new).get_opcodes()
            if tag != "equal"
            for j in range(j1, j2)
        ]
        return " / ".join(changed) or "<line removed>"


def enumerate_mutants(root: Path, module: str) -> list[Mutant]:
    """Every in-scope mutant of ``module`` (a path relative to ``root``)."""
    from cosmic_ray.commands.init import _all_work_items

    path = root / module
    source = path.read_text()
    lines = source.splitlines()
    spans = _function_spans(source, TARGETS[module].functions)
    out = []
    seen: dict[str, int] = {}
    for item in _all_work_items([path], {}):
        spec = item.mutations[0]
        if not meaningful(spec.operator_name):
            continue
        line, column = spec.start_pos
        where = [name for lo, hi, name in spans if lo <= line <= hi]
        if not where:
            continue
        mutant = Mutant(
            module,
            spec.operator_name,
            spec.occurrence,
            line,
            column,
            where[-1],
            lines[line - 1].strip(),
        )
        base = mutant.key
        mutant.nth = seen.get(base, 0) + 1
        seen[base] = mutant.nth
        out.append(mutant)
    return out


def load_equivalents() -> dict[str, str]:
    """Survivor key -> the argument why it is equivalent (tests/mutation/equivalent.toml)."""
    path = OUT_DIR / "equivalent.toml"
    if not path.exists():
        return {}
    data = tomllib.loads(path.read_text())
    return {
        f"{e['module']}::{e['function']}::{e['operator']}::{e['original']}": e["why"]
        for e in data.get("equivalent", [])
    }


def _scratch_copy(dest: Path) -> None:
    """Tracked and untracked-but-not-ignored files of the repository, copied to ``dest``."""
    files = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard", "-z"],
        cwd=ROOT,
        check=True,
        capture_output=True,
    ).stdout.split(b"\0")
    for name in files:
        if not name:
            continue
        src = ROOT / os.fsdecode(name)
        if src.is_file():
            target = dest / os.fsdecode(name)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, target)


def _environment(copy: Path, target: Target, cache: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(copy)
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    env["MPLBACKEND"] = "Agg"
    if target.numba:
        env["NUMBA_DISABLE_JIT"] = "1"
    else:
        env.pop("NUMBA_DISABLE_JIT", None)
        env["NUMBA_CACHE_DIR"] = str(cache)
    return env


def _test_command(target: Target, copy: Path) -> list[str]:
    tests = [t for t in target.tests if (copy / t.split("::")[0]).exists()]
    return [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests]


def _run(cmd, env, cwd, timeout) -> tuple[str, float, str]:
    start = time.perf_counter()
    try:
        proc = subprocess.run(
            cmd, env=env, cwd=cwd, capture_output=True, text=True, timeout=timeout
        )
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - start, ""
    outcome = "survived" if proc.returncode == 0 else "killed"
    return outcome, time.perf_counter() - start, proc.stdout[-3000:] + proc.stderr[-2000:]


def run_module(module, mutants, copy, cache, progress, baseline=True) -> dict[str, dict]:
    """Baseline, then each mutant applied in ``copy`` and its tests run; returns outcomes.

    Without ``baseline`` (CI, where the suite has just passed) the unmutated tests are
    not run first and each mutant gets a fixed 600 s timeout."""
    from cosmic_ray.mutating import use_mutation
    from cosmic_ray.plugins import get_operator

    target = TARGETS[module]
    env = _environment(copy, target, cache)
    cmd = _test_command(target, copy)
    timeout = 600.0
    if baseline and mutants:
        outcome, baseline_s, output = _run(cmd, env, copy, timeout=1800)
        if outcome != "survived":
            raise SystemExit(f"{module}: the unmutated tests do not pass:\n{output}")
        timeout = 3 * baseline_s + 30
    results = {}
    for mutant in progress(mutants, desc=module):
        operator = get_operator(mutant.operator)()
        with use_mutation(copy / module, operator, mutant.occurrence) as (_, code):
            if code is None:
                continue
            outcome, seconds, output = _run(cmd, env, copy, timeout)
        results[mutant.key] = {
            "outcome": outcome,
            "line": mutant.line,
            "seconds": round(seconds, 1),
        }
        if outcome == "survived":
            results[mutant.key]["mutant"] = mutant.mutated_text(copy)
    return results


def tally(module: str, outcomes: dict[str, dict], equivalents: dict[str, str], in_scope: int):
    killed = sum(o["outcome"] in ("killed", "timeout") for o in outcomes.values())
    equivalent = sum(o["outcome"] == "survived" and k in equivalents for k, o in outcomes.items())
    survived = sum(o["outcome"] == "survived" for o in outcomes.values()) - equivalent
    tested = killed + survived
    return {
        "killed": killed,
        "survived": survived,
        "equivalent": equivalent,
        "tested": len(outcomes),
        "in_scope": in_scope,
        "kill_ratio": round(killed / tested, 3) if tested else None,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--module", action="append", choices=sorted(TARGETS), default=None)
    parser.add_argument(
        "--sample", type=int, default=None, help="mutants per module (0: all; default 25, CI 1)"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rerun-survivors", action="store_true", help="re-test stored survivors")
    parser.add_argument(
        "--ci",
        action="store_true",
        help="regression check: re-test --sample (default 1) mutants per module that a "
        "recorded run killed; write nothing; exit 1 if one survives",
    )
    args = parser.parse_args(argv)
    from tqdm import tqdm

    from stewart_pin.outputs import atomic_write_text

    modules = args.module or list(TARGETS)
    if args.sample is None:
        args.sample = 1 if args.ci else 25
    store_path = OUT_DIR / "mutants.json"
    store = json.loads(store_path.read_text()) if store_path.exists() else {}
    equivalents = load_equivalents()
    survivors_seen = []
    tested = {}
    with tempfile.TemporaryDirectory(prefix="stewart-mutation-") as tmp:
        copy, cache = Path(tmp) / "repo", Path(tmp) / "numba-cache"
        _scratch_copy(copy)
        for module in modules:
            mutants = enumerate_mutants(copy, module)
            known = store.get(module, {})
            if args.rerun_survivors:
                chosen = [m for m in mutants if known.get(m.key, {}).get("outcome") == "survived"]
            else:
                if args.ci:  # mutants a recorded run killed must stay killed
                    pool = [m for m in mutants if known.get(m.key, {}).get("outcome") == "killed"]
                else:
                    pool = [m for m in mutants if m.key not in known]
                rng = random.Random(f"{args.seed}:{module}")
                chosen = pool if args.sample == 0 else rng.sample(pool, min(args.sample, len(pool)))
            outcomes = run_module(module, chosen, copy, cache, tqdm, baseline=not args.ci)
            tested[module] = len(outcomes)
            for key, o in outcomes.items():
                if o["outcome"] == "survived" and key not in equivalents:
                    survivors_seen.append(key)
            if args.ci:
                continue
            # outcomes of mutants no longer in the code are dropped
            current = {m.key for m in mutants}
            merged = {k: v for k, v in {**known, **outcomes}.items() if k in current}
            store[module] = merged
            results_path = OUT_DIR / "results.json"
            results = json.loads(results_path.read_text()) if results_path.exists() else {}
            results[module] = tally(module, merged, equivalents, len(mutants))
            atomic_write_text(results_path, json.dumps(results, indent=2, sort_keys=True) + "\n")
            atomic_write_text(store_path, json.dumps(store, indent=1, sort_keys=True) + "\n")
            print(module, results[module], flush=True)
    if not args.ci:
        _write_survivors(store, equivalents)
        runs_path = OUT_DIR / "runs.json"
        runs = json.loads(runs_path.read_text()) if runs_path.exists() else []
        runs.append(
            {
                "command": "python scripts/mutation.py " + " ".join(argv or sys.argv[1:]),
                "finished": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
                "commit": _commit(),
                "mutants_tested": tested,
            }
        )
        atomic_write_text(runs_path, json.dumps(runs, indent=2) + "\n")
    if survivors_seen:
        print("survivors not argued equivalent:\n  " + "\n  ".join(survivors_seen))
    return 1 if (args.ci and survivors_seen) else 0


def _commit() -> str:
    with contextlib.suppress(subprocess.CalledProcessError, FileNotFoundError):
        return subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=ROOT, check=True, capture_output=True, text=True
        ).stdout.strip()
    return "unknown"


def _write_survivors(store, equivalents) -> None:
    from stewart_pin.outputs import atomic_write_text

    lines = [
        "# Surviving mutants",
        "",
        "Written by `scripts/mutation.py`; each one needs a test that kills it or an entry in",
        "`equivalent.toml` arguing why none can.",
        "",
    ]
    for module, outcomes in sorted(store.items()):
        rows = [k for k, o in sorted(outcomes.items()) if o["outcome"] == "survived"]
        lines.append(f"## {module}: {len(rows)} surviving")
        lines.append("")
        for key in rows:
            _, function, operator, original = key.split("::", 3)
            tag = " (equivalent)" if key in equivalents else ""
            mutant = outcomes[key].get("mutant", "?")
            lines.append(
                f"- line {outcomes[key]['line']}, `{function}`, {operator}{tag}: "
                f"`{original}` → `{mutant}`"
            )
        lines.append("")
    atomic_write_text(OUT_DIR / "survivors.md", "\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())
