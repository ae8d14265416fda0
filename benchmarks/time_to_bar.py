"""Wall time to the 20 % bar: N seeds of one training recipe, per-seed times and the median.

Each seed runs ``stewart-pin train`` (this tree's ``python -m stewart_pin.cli train``) as a
child process with ``--max-wall-s BUDGET``; the script polls the run's ``eval.csv`` and
stamps every evaluation row with the wall time since the child was launched (start-up
included: imports, numba, the PID baselines, the validation set) and the child's CPU
seconds at that moment. The bar: every cylinder's max |e| over t >= 5 s (the motion start)
on the case's test trajectory (the paper's) at least 20 % below the paper's PID
(8000, 0.1, 0.1), i.e. ``min_reduction >= 0.2`` in ``eval.csv``.

Reported per seed (the honest protocol, ``--select-on validation``):

``test bar``
    launch-to-row wall time of the first periodic (deterministic) evaluation whose test
    result meets the bar: the time to bar;
``kept``
    the policy the run keeps (``best_policy.pt``: the largest validation score seen so
    far, never the test result) and whether *it* meets the bar: the first time the kept
    policy meets the bar, and at the end of the budget its test reduction.

The median over seeds counts a seed that never met the bar as ``inf`` (so a median is
finite only if more than half met it). Usage::

    nice -n 10 python benchmarks/time_to_bar.py --case 2 --seeds 0 1 2 --budget-s 150 \\
        --out /tmp/ttb -- --reward-weights pid --updates-per-step 0.25

Everything after ``--`` goes to ``stewart-pin train`` unchanged (the recipe). ``--jobs 2``
runs two seeds at once (on a 2-core machine each then gets about one core).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import statistics
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

BAR = 0.2


@dataclass
class Row:
    episode: int
    wall_s: float  # the run's own wall clock (from its first episode)
    launch_s: float  # since the child was launched (start-up included)
    cpu_s: float  # the child's CPU seconds when the row was seen
    min_reduction: float
    val_score: float


@dataclass
class SeedResult:
    seed: int
    rows: list[Row] = field(default_factory=list)
    start_up_s: float = math.nan  # launch to the first episode's start (wall)
    start_up_cpu_s: float = math.nan  # the child's CPU seconds by the end of episode 1
    exit_code: int | None = None

    def first_test_bar(self) -> Row | None:
        return next((r for r in self.rows if r.min_reduction >= BAR), None)

    def kept(self, upto: int | None = None) -> Row | None:
        """The validation-selected row among the first ``upto`` rows (all if None)."""
        rows = self.rows if upto is None else self.rows[:upto]
        best: Row | None = None
        for r in rows:  # strictly larger score replaces, as rl.train does
            if best is None or r.val_score > best.val_score:
                best = r
        return best

    def first_kept_bar(self) -> tuple[Row, Row] | None:
        """(the evaluation at which, the kept policy then) for the first time the policy
        kept by the validation rule meets the bar."""
        for k in range(1, len(self.rows) + 1):
            kept = self.kept(k)
            if kept is not None and kept.min_reduction >= BAR:
                return self.rows[k - 1], kept
        return None


def _cpu_s(pid: int) -> float:
    """utime + stime of a live process and its reaped children, in s (Linux /proc)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return math.nan
    tick = os.sysconf("SC_CLK_TCK")
    return sum(int(x) for x in fields[11:15]) / tick


def run_seed(
    case: int, seed: int, budget_s: float, out: Path, extra: list[str], stop_at_bar: bool = False
) -> SeedResult:
    run_dir = out / f"case{case}-seed{seed}"
    if run_dir.exists():
        raise SystemExit(f"{run_dir} exists: give a fresh --out (runs would resume)")
    cmd = [
        sys.executable,
        "-m",
        "stewart_pin.cli",
        "train",
        "--case",
        str(case),
        "--seed",
        str(seed),
        "--episodes",
        "100000",
        "--max-wall-s",
        str(budget_s),
        "--run-dir",
        str(run_dir),
        "--quiet",
        *extra,
    ]
    result = SeedResult(seed)
    t0 = time.perf_counter()
    log = (out / f"case{case}-seed{seed}.log").open("w")
    child = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
    eval_csv, progress_csv = run_dir / "eval.csv", run_dir / "progress.csv"
    seen = 0
    while True:
        done = child.poll() is not None
        if math.isnan(result.start_up_s) and progress_csv.exists():
            rows = list(csv.DictReader(progress_csv.open()))
            if rows:  # the first episode's end minus its own duration
                result.start_up_s = (
                    time.perf_counter() - t0 - float(rows[0]["episode_wall_s"])
                )
                result.start_up_cpu_s = _cpu_s(child.pid)
        if eval_csv.exists():
            try:
                rows = list(csv.DictReader(eval_csv.open()))
            except OSError:
                rows = []
            now, cpu = time.perf_counter() - t0, _cpu_s(child.pid)
            for r in rows[seen:]:
                result.rows.append(
                    Row(
                        int(r["episode"]),
                        float(r["wall_s"]),
                        round(now, 2),
                        round(cpu, 2),
                        float(r["min_reduction"]),
                        float(r["val_score"]) if r.get("val_score") else math.nan,
                    )
                )
            seen = len(rows)
        if done:
            break
        if stop_at_bar and result.first_kept_bar() is not None:
            child.terminate()  # a SIGTERM: the run stops, its checkpoint stays resumable
            child.wait()
            break
        time.sleep(0.25)
    result.exit_code = child.returncode
    log.close()
    return result


def _fmt(row: Row | None) -> str:
    if row is None:
        return "not met"
    return f"{row.launch_s:7.1f} s (ep {row.episode:3d}, cpu {row.cpu_s:6.1f} s, train {row.wall_s:6.1f} s)"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    extra: list[str] = []
    if "--" in argv:
        k = argv.index("--")
        argv, extra = argv[:k], argv[k + 1 :]
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", type=int, default=2)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--budget-s", type=float, default=150.0, help="--max-wall-s of each run")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--jobs", type=int, default=1, help="seeds run at once")
    p.add_argument(
        "--stop-at-bar",
        action="store_true",
        help="end a seed once the validation-kept policy meets the bar (frees the CPU)",
    )
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"case {args.case}, seeds {args.seeds}, budget {args.budget_s} s, recipe: {' '.join(extra)}")
    results: list[SeedResult] = []
    if args.jobs <= 1:
        results = [
            run_seed(args.case, s, args.budget_s, args.out, extra, args.stop_at_bar)
            for s in args.seeds
        ]
    else:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(args.jobs) as pool:
            futures = [
                pool.submit(run_seed, args.case, s, args.budget_s, args.out, extra, args.stop_at_bar)
                for s in args.seeds
            ]
            results = [f.result() for f in futures]
    test_times, kept_times, test_cpu, kept_cpu = [], [], [], []
    for res in results:
        first = res.first_test_bar()
        kept_bar = res.first_kept_bar()
        final = res.kept()
        print(
            f"seed {res.seed}: start-up {res.start_up_s:5.1f} s wall (cpu by the end of "
            f"episode 1: {res.start_up_cpu_s:5.1f} s), {len(res.rows)} evaluations, "
            f"exit {res.exit_code}"
        )
        print(f"  test evaluation first meets the bar: {_fmt(first)}")
        print(
            "  validation-kept policy first meets the bar: "
            + ("not met" if kept_bar is None else f"{_fmt(kept_bar[0])} [kept ep {kept_bar[1].episode}]")
        )
        if final is not None:
            print(
                f"  kept at the end: episode {final.episode} (val {final.val_score:+.1%}), "
                f"test min reduction {final.min_reduction:+.1%} "
                f"({'meets' if final.min_reduction >= BAR else 'misses'} the bar); "
                f"best test evaluation {max(r.min_reduction for r in res.rows):+.1%}"
            )
        test_times.append(first.launch_s if first else math.inf)
        kept_times.append(kept_bar[0].launch_s if kept_bar else math.inf)
        test_cpu.append(first.cpu_s if first else math.inf)
        kept_cpu.append(kept_bar[0].cpu_s if kept_bar else math.inf)
    for label, wall, cpu in (
        ("test evaluation", test_times, test_cpu),
        ("validation-kept", kept_times, kept_cpu),
    ):
        print(
            f"median time to bar ({label}): {statistics.median(wall):.1f} s wall, "
            f"{statistics.median(cpu):.1f} s cpu; per seed wall {wall}, cpu {cpu}"
        )
    summary = {
        "case": args.case,
        "budget_s": args.budget_s,
        "recipe": extra,
        "seeds": [asdict(r) for r in results],
        "median_test_bar_s": statistics.median(test_times),
        "median_kept_bar_s": statistics.median(kept_times),
        "median_test_bar_cpu_s": statistics.median(test_cpu),
        "median_kept_bar_cpu_s": statistics.median(kept_cpu),
    }
    (args.out / f"case{args.case}-summary.json").write_text(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
