"""``stewart-pin sweep-report DIR``: the statistics of a sweep, as report.md with figures.

Reads the sweep's spec.toml and its complete runs (the results table is rebuilt from
their DONE.json and rewritten as results.parquet) and writes into DIR (or ``--out``):

* ``report.md``: the selection rule; per case and cylinder, the reduction of the maximum
  error against PID on the test trajectory, as the interquartile mean (IQM) over seeds
  with a 95 % stratified-bootstrap confidence interval (``rliable``); the same for the
  worst cylinder, aggregated over the cases; how many seeds meet the 20 % bar on every
  cylinder; the probability of improvement of DDPG-PID over the best fixed gains; the
  generalisation tables (worst-cylinder max error on held-out trajectories and on each
  perturbed plant, no retuning); wall times.
* ``summary.json``: the same numbers, for ``stewart-pin compare`` and scripts.
* figures: ``reductions_ci.png``, ``worst_iqm.png``, ``performance_profile.png``,
  ``learning_curves.png``, ``generalisation.png``.

The best fixed gains and PID are deterministic (one "run" per case): their intervals are
points. A run that ended early (stroke left, integration failure) counts as a reduction
of -100 % in the statistics and as "failed" in the tables.
"""

from __future__ import annotations

import contextlib
import json
import os
import shlex
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import tyro

if TYPE_CHECKING:
    from rl.experiment import ExperimentSpec

FAILED_REDUCTION = -1.0
"""The reduction a run that ended early counts as in the statistics (-100 %)."""
BAR = 0.20


@dataclass
class Args:
    """Write report.md (rliable statistics, generalisation tables, figures) for a sweep."""

    sweep_dir: tyro.conf.Positional[Path]
    """A directory written by ``stewart-pin sweep``."""
    out: Path | None = None
    """Where report.md, summary.json and the figures go (default: the sweep directory)."""
    reps: int = 5000
    """Bootstrap resamples of the confidence intervals (1 to MAX_REPS)."""
    seed: int = 0
    """Seeds the bootstrap."""


def _labels(spec: ExperimentSpec) -> dict[str, str]:
    names = {
        "pid": "PID (8000, 0.1, 0.1)",
        "best_fixed": "best fixed gains",
        "ddpg_pid": "DDPG-PID",
    }
    return {c: names.get(c, c) for c in spec.controllers}


def _matrix(test: Any, controller: str, cases: list[int], column: str) -> np.ndarray:
    """(runs, cases) scores of a controller on the test trajectory (runs = seeds)."""
    cols = []
    for case in cases:
        sub = test[(test["controller"] == controller) & (test["case"] == case)].sort_values("seed")
        cols.append(np.maximum(sub[column].to_numpy(dtype=float), FAILED_REDUCTION))
    n = min(len(c) for c in cols)
    return np.stack([c[:n] for c in cols], axis=1)


def statistics(table: Any, spec: ExperimentSpec, reps: int, seed: int) -> dict[str, Any]:
    """Every number of the report (JSON-ready)."""
    from rliable import library as rly
    from rliable import metrics

    rs = np.random.RandomState(seed)
    ev = table[table["kind"] == "evaluation"]
    test = ev[ev["role"] == "test"]
    cases = sorted(int(c) for c in test["case"].unique())
    ctrls = [c for c in spec.controllers if c in set(test["controller"])]
    out: dict[str, Any] = {"cases": cases, "controllers": ctrls, "per_case": {}}

    def iqm_vec(x: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(x[:, [j]]) for j in range(x.shape[1])])

    for case in cases:
        per: dict[str, Any] = {}
        for ctrl in ctrls:
            sub = test[(test["controller"] == ctrl) & (test["case"] == case)].sort_values("seed")
            red = np.maximum(
                sub[[f"reduction_{i + 1}" for i in range(6)]].to_numpy(dtype=float),
                FAILED_REDUCTION,
            )
            point, ci = rly.get_interval_estimates({ctrl: red}, iqm_vec, reps=reps, random_state=rs)
            worst = red.min(axis=1)
            err = sub[[f"max_abs_error_m_{i + 1}" for i in range(6)]].to_numpy(dtype=float)
            per[ctrl] = {
                "seeds": sub["seed"].astype(int).tolist(),
                "reduction": red.tolist(),
                "max_abs_error_m": err.tolist(),
                "iqm_reduction": point[ctrl].tolist(),
                "ci_reduction": ci[ctrl].tolist(),
                "worst_reduction": worst.tolist(),
                "meets_bar_every_cylinder": int(np.sum(np.all(red >= BAR, axis=1))),
                "failed": int(sub["terminated"].sum()),
            }
            if case == 2:
                per[ctrl]["some_cylinder_at_least_40pct"] = int(np.sum(np.any(red >= 0.4, axis=1)))
            if ctrl == "ddpg_pid":
                per[ctrl]["selected_at_episode"] = [
                    None if np.isnan(v) else int(v) for v in sub["selected_at_episode"]
                ]
        out["per_case"][str(case)] = per

    def iqm(x: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(x)])

    worst = {c: _matrix(test, c, cases, "worst_reduction") for c in ctrls}
    point, ci = rly.get_interval_estimates(worst, iqm, reps=reps, random_state=rs)
    out["worst_reduction_iqm"] = {
        c: {"iqm": float(point[c][0]), "ci": [float(ci[c][0, 0]), float(ci[c][1, 0])]}
        for c in ctrls
    }
    if "ddpg_pid" in ctrls and "best_fixed" in ctrls:
        pairs = {"ddpg_pid,best_fixed": (worst["ddpg_pid"], worst["best_fixed"])}
        p, pci = rly.get_interval_estimates(
            pairs, metrics.probability_of_improvement, reps=reps, random_state=rs
        )
        out["probability_of_improvement"] = {
            "x": "ddpg_pid",
            "y": "best_fixed",
            "score": "worst-cylinder reduction on the test trajectory",
            "value": float(np.squeeze(p["ddpg_pid,best_fixed"])),
            "ci": np.squeeze(pci["ddpg_pid,best_fixed"]).tolist(),
            "per_case": {
                str(case): float(
                    metrics.probability_of_improvement(
                        worst["ddpg_pid"][:, [k]], worst["best_fixed"][:, [k]]
                    )
                )
                for k, case in enumerate(cases)
            },
        }
    taus = np.linspace(-0.5, 0.5, 101)
    profiles, profile_cis = rly.create_performance_profile(worst, taus, reps=min(reps, 2000))
    out["performance_profile"] = {
        "tau": taus.tolist(),
        **{c: profiles[c].tolist() for c in ctrls},
    }
    out["_profile_cis"] = profile_cis
    out["generalisation"] = generalisation(ev, spec)
    return out


def generalisation(ev: Any, spec: ExperimentSpec) -> dict[str, Any]:
    """Per case, controller and scenario: worst-cylinder max |e| (mm, mean over the set's
    trajectories) and worst-cylinder reduction vs PID on the same scenario; for a seeded
    controller the median over seeds and the range."""
    res: dict[str, Any] = {}
    ev = ev.assign(
        worst_error_mm=1e3 * ev[[f"max_abs_error_m_{i + 1}" for i in range(6)]].max(axis=1),
        scenario=np.where(ev["plant"] == "nominal", ev["trajectory_set"], ev["plant"]),
    )
    order = list(spec.evaluate.trajectory_sets) + [
        p for p in spec.evaluate.plants if p != "nominal"
    ]
    for case in sorted(int(c) for c in ev["case"].unique()):
        per: dict[str, Any] = {}
        for ctrl in spec.controllers:
            rows = {}
            for scen in order:
                sub = ev[
                    (ev["case"] == case) & (ev["controller"] == ctrl) & (ev["scenario"] == scen)
                ]
                if sub.empty:
                    continue
                by_seed = sub.groupby("seed").agg(
                    err=("worst_error_mm", "mean"),
                    red=(
                        "worst_reduction",
                        lambda r: float(np.mean(np.maximum(r, FAILED_REDUCTION))),
                    ),
                    failed=("terminated", "sum"),
                )
                rows[scen] = {
                    "worst_error_mm": [
                        float(by_seed["err"].median()),
                        float(by_seed["err"].min()),
                        float(by_seed["err"].max()),
                    ],
                    "worst_reduction": [
                        float(by_seed["red"].median()),
                        float(by_seed["red"].min()),
                        float(by_seed["red"].max()),
                    ],
                    "failed": int(by_seed["failed"].sum()),
                    "seeds": len(by_seed),
                    "trajectories": int(sub["trajectory_index"].nunique()),
                }
            if rows:
                per[ctrl] = rows
        res[str(case)] = {"scenarios": order, "controllers": per}
    return res


# ---------------------------------------------------------------------- figures
def figures(stats: dict[str, Any], table: Any, spec: ExperimentSpec, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import plot_utils

    from stewart_pin.outputs import atomic_savefig

    labels = _labels(spec)
    names = []
    cases = stats["cases"]
    fig, axes = plt.subplots(1, len(cases), figsize=(6 * len(cases), 4), squeeze=False)
    for ax, case in zip(axes[0], cases, strict=True):
        per = stats["per_case"][str(case)]
        shown = [c for c in stats["controllers"] if c != "pid"]
        width = 0.8 / max(1, len(shown))
        for k, ctrl in enumerate(shown):
            x = np.arange(1, 7) + (k - (len(shown) - 1) / 2) * width
            p = 100 * np.array(per[ctrl]["iqm_reduction"])
            lo, hi = (100 * np.array(v) for v in per[ctrl]["ci_reduction"])
            ax.bar(x, p, width, label=labels[ctrl], alpha=0.8)
            ax.errorbar(x, p, yerr=[p - lo, hi - p], fmt="none", ecolor="k", capsize=3, lw=0.8)
            runs = 100 * np.array(per[ctrl]["reduction"])
            for row in runs:
                ax.plot(x, row, "k.", ms=3, alpha=0.5)
        ax.axhline(100 * BAR, color="k", lw=0.7, ls="--")
        ax.set_title(f"case {case}: reduction vs PID on the test trajectory")
        ax.set_xlabel("cylinder")
        ax.set_ylabel("IQM over seeds, 95 % CI (%)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_savefig(fig, out / "reductions_ci.png", dpi=110)
    plt.close(fig)
    names.append("reductions_ci.png")

    agg = stats["worst_reduction_iqm"]
    ctrls = stats["controllers"]
    point = {labels[c]: np.array([100 * agg[c]["iqm"]]) for c in ctrls}
    ci = {labels[c]: 100 * np.array(agg[c]["ci"]).reshape(2, 1) for c in ctrls}
    fig, _ = plot_utils.plot_interval_estimates(
        point,
        ci,
        metric_names=["IQM worst-cylinder reduction (%)"],
        algorithms=[labels[c] for c in ctrls],
        xlabel="reduction vs PID (%)",
    )
    atomic_savefig(fig, out / "worst_iqm.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    names.append("worst_iqm.png")

    prof = stats["performance_profile"]
    taus = np.array(prof["tau"])
    fig, ax = plt.subplots(figsize=(7, 4))
    plot_utils.plot_performance_profiles(
        {labels[c]: np.array(prof[c]) for c in ctrls},
        100 * taus,
        performance_profile_cis={labels[c]: stats["_profile_cis"][c] for c in ctrls},
        ax=ax,
        xlabel=r"worst-cylinder reduction vs PID $\tau$ (%)",
        ylabel=r"fraction of runs with reduction $> \tau$",
    )
    ax.axvline(100 * BAR, color="k", lw=0.7, ls="--")
    ax.legend(fontsize=8)
    ax.set_title("performance profile on the test trajectory (both cases, 95 % CI)", fontsize=9)
    fig.tight_layout()
    atomic_savefig(fig, out / "performance_profile.png", dpi=110)
    plt.close(fig)
    names.append("performance_profile.png")

    learn = table[table["kind"] == "learning"] if "kind" in table else table.iloc[0:0]
    if not learn.empty:
        fig, axes = plt.subplots(2, len(cases), figsize=(6 * len(cases), 6), squeeze=False)
        for j, case in enumerate(cases):
            sub = learn[learn["case"] == case]
            for i, (col, what) in enumerate(
                (
                    ("val_score", "validation score (selection)"),
                    ("test_worst_reduction", "test worst-cylinder reduction"),
                )
            ):
                ax = axes[i, j]
                piv = sub.pivot_table(index="episode", columns="seed", values=col)
                if piv.empty:
                    continue
                ep = piv.index.to_numpy()
                v = 100 * np.maximum(piv.to_numpy(dtype=float), FAILED_REDUCTION)
                for k in range(v.shape[1]):
                    ax.plot(ep, v[:, k], lw=0.6, alpha=0.4)
                ax.plot(ep, np.nanmedian(v, axis=1), "k", lw=1.6, label="median over seeds")
                ax.fill_between(
                    ep,
                    np.nanpercentile(v, 25, axis=1),
                    np.nanpercentile(v, 75, axis=1),
                    color="0.5",
                    alpha=0.3,
                    label="IQR over seeds",
                )
                ax.axhline(100 * BAR, color="k", lw=0.7, ls="--")
                ax.set_title(f"case {case}: {what}")
                ax.set_xlabel("episode")
                ax.set_ylabel("%")
                ax.legend(fontsize=7)
        fig.tight_layout()
        atomic_savefig(fig, out / "learning_curves.png", dpi=110)
        plt.close(fig)
        names.append("learning_curves.png")

    gen = stats["generalisation"]
    fig, axes = plt.subplots(len(cases), 1, figsize=(11, 3.6 * len(cases)), squeeze=False)
    for ax, case in zip(axes[:, 0], cases, strict=True):
        g = gen[str(case)]
        scen = g["scenarios"]
        shown = list(g["controllers"])
        width = 0.8 / max(1, len(shown))
        for k, ctrl in enumerate(shown):
            rows = g["controllers"][ctrl]
            x = np.arange(len(scen)) + (k - (len(shown) - 1) / 2) * width
            med = np.array([rows[s]["worst_error_mm"][0] if s in rows else np.nan for s in scen])
            lo = np.array([rows[s]["worst_error_mm"][1] if s in rows else np.nan for s in scen])
            hi = np.array([rows[s]["worst_error_mm"][2] if s in rows else np.nan for s in scen])
            ax.bar(x, med, width, label=labels[ctrl])
            ax.errorbar(
                x, med, yerr=[med - lo, hi - med], fmt="none", ecolor="k", capsize=2, lw=0.7
            )
        ax.set_xticks(np.arange(len(scen)), scen, rotation=20, fontsize=8)
        ax.set_ylabel("worst-cylinder max |e| (mm)")
        ax.set_title(
            f"case {case}: generalisation (no retuning); DDPG-PID median and range over seeds"
        )
        ax.legend(fontsize=7)
    fig.tight_layout()
    atomic_savefig(fig, out / "generalisation.png", dpi=110)
    plt.close(fig)
    names.append("generalisation.png")
    return names


# ---------------------------------------------------------------------- markdown
def _pct(v: float) -> str:
    return f"{100 * v:.1f} %"


def _wall(sweep_dir: Path) -> dict[str, Any]:
    """Wall time of the sweep's sessions (first to last event of each, so a session that
    was killed counts up to its last event) and the summed wall time of its runs."""
    path = sweep_dir / "sweep.jsonl"
    first: dict[str, float] = {}
    last: dict[str, float] = {}
    for line in path.read_text().splitlines() if path.exists() else []:
        e = json.loads(line)
        first.setdefault(e["session"], e["t"])
        last[e["session"]] = e["t"]
    runs = 0.0
    for done in (sweep_dir / "runs").rglob("DONE.json"):
        if ".stale-" not in str(done.relative_to(sweep_dir)):
            runs += json.loads(done.read_text()).get("wall_s", 0.0)
    wall = sum(last[s] - first[s] for s in first)
    span = max(last.values()) - min(first.values()) if first else 0.0
    return {"sessions": len(first), "wall_s": wall, "span_s": span, "run_wall_s_sum": runs}


def report_markdown(
    stats: dict[str, Any], spec: ExperimentSpec, names: list[str], wall: dict[str, Any]
) -> str:
    from rl.selection import SELECTION_RULES

    labels = _labels(spec)
    head = "| | cyl 1 | cyl 2 | cyl 3 | cyl 4 | cyl 5 | cyl 6 |\n|---|---|---|---|---|---|---|"
    n_seeds = len(spec.seeds)
    lines = [
        f"# Sweep `{spec.name}`: {len(stats['cases'])} case(s), {n_seeds} seed(s), "
        f"{len(stats['controllers'])} controller(s)",
        "",
        f"**Selection rule** (policies and fixed gains): {SELECTION_RULES[spec.selection]} "
        f"(set `{spec.validation}`). **Test set**: `{spec.test}`, the case's paper trajectory, "
        "never selected on. Metric: max |e_i| over t >= 5 s (the sinusoidal phase); "
        "reduction = 1 - e_i / e_i(PID) on the same trajectory and plant.",
        "",
        "Intervals: 95 % stratified-bootstrap confidence intervals of the interquartile mean "
        "(IQM) over seeds (`rliable`); PID and the best fixed gains are deterministic (one run "
        "per case), so their intervals are points.",
        "",
    ]
    for case in stats["cases"]:
        per = stats["per_case"][str(case)]
        lines += [f"## Case {case}: reduction vs PID on the test trajectory", "", head]
        for ctrl in stats["controllers"]:
            if ctrl == "pid":
                continue
            p = per[ctrl]
            cells = [
                f"{100 * m:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"
                for m, lo, hi in zip(p["iqm_reduction"], *p["ci_reduction"], strict=True)
            ]
            lines.append(f"| {labels[ctrl]} | " + " | ".join(cells) + " |")
        lines.append("")
        if "ddpg_pid" in per:
            d = per["ddpg_pid"]
            lines += [
                "Per seed (DDPG-PID): worst-cylinder reduction "
                + ", ".join(
                    f"seed {s}: {_pct(w)}"
                    for s, w in zip(d["seeds"], d["worst_reduction"], strict=True)
                )
                + f"; selected at episodes {d['selected_at_episode']}.",
                "",
                f"**Bar (>= 20 % on every cylinder)**: met by {d['meets_bar_every_cylinder']} of "
                f"{len(d['seeds'])} seeds"
                + (
                    f"; some cylinder >= 40 % (case 2): {d['some_cylinder_at_least_40pct']} of "
                    f"{len(d['seeds'])}"
                    if "some_cylinder_at_least_40pct" in d
                    else ""
                )
                + (f"; {d['failed']} run(s) ended early" if d["failed"] else "")
                + ".",
                "",
            ]
        if "best_fixed" in per:
            b = per["best_fixed"]
            lines += [
                f"Best fixed gains meet the bar on every cylinder: "
                f"{'yes' if b['meets_bar_every_cylinder'] else 'no'} (worst {_pct(b['worst_reduction'][0])}).",
                "",
            ]
    agg = stats["worst_reduction_iqm"]
    lines += [
        "## Worst-cylinder reduction, aggregated over the cases",
        "",
        "| controller | IQM | 95 % CI |",
        "|---|---|---|",
    ]
    for ctrl in stats["controllers"]:
        a = agg[ctrl]
        lines.append(
            f"| {labels[ctrl]} | {_pct(a['iqm'])} | [{_pct(a['ci'][0])}, {_pct(a['ci'][1])}] |"
        )
    lines += [
        "",
        "The worst-cylinder *reduction* compares each cylinder with the PID on the same "
        "cylinder: a controller whose every error is far below the PID's can still score "
        "below zero on the cylinder where the PID's own error is smallest (in both paper "
        "cases cylinder 5, whose peak is the motion-start transient). The worst-cylinder "
        "*error* is in the first column (`test`) of the generalisation tables.",
    ]
    if "probability_of_improvement" in stats:
        poi = stats["probability_of_improvement"]
        lines += [
            "",
            f"**Probability of improvement** of DDPG-PID over the best fixed gains "
            f"({poi['score']}): {poi['value']:.2f} [{poi['ci'][0]:.2f}, {poi['ci'][1]:.2f}]"
            " (per case: "
            + ", ".join(f"case {c}: {v:.2f}" for c, v in poi["per_case"].items())
            + "). 0.5 would be a tie; the interval reflects seed-to-seed variation only "
            "(the fixed gains are one deterministic run per case).",
        ]
    for case in stats["cases"]:
        g = stats["generalisation"][str(case)]
        scen = g["scenarios"]
        lines += [
            "",
            f"## Case {case}: generalisation without retuning",
            "",
            "Worst-cylinder max |e| (mm; mean over a set's trajectories; DDPG-PID: median over "
            "seeds [min, max]). Columns: trajectory sets on the nominal plant, then perturbed "
            f"plants on the test set `{spec.test}`.",
            "",
            "| controller | " + " | ".join(scen) + " |",
            "|---" * (len(scen) + 1) + "|",
        ]
        for table_key, fmt in (("worst_error_mm", "{:.3f}"), ("worst_reduction", None)):
            if table_key == "worst_reduction":
                lines += [
                    "",
                    "Worst-cylinder reduction vs PID on the same scenario:",
                    "",
                    "| controller | " + " | ".join(scen) + " |",
                    "|---" * (len(scen) + 1) + "|",
                ]
            for ctrl, rows in g["controllers"].items():
                cells = []
                for s in scen:
                    if s not in rows:
                        cells.append("")
                        continue
                    m, lo, hi = rows[s][table_key]
                    txt = fmt.format(m) if fmt else _pct(m)
                    if rows[s]["seeds"] > 1:
                        txt += (
                            f" [{fmt.format(lo)}, {fmt.format(hi)}]"
                            if fmt
                            else f" [{_pct(lo)}, {_pct(hi)}]"
                        )
                    if rows[s]["failed"]:
                        txt += f" ({rows[s]['failed']} failed)"
                    cells.append(txt)
                lines.append(f"| {labels[ctrl]} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Wall time",
        "",
        f"{wall['sessions']} sweep session(s), {wall['wall_s'] / 60:.1f} min of wall time in all "
        f"({wall['span_s'] / 60:.1f} min from the first start to the last event); the complete "
        f"runs' own wall times add up to {wall['run_wall_s_sum'] / 60:.1f} min.",
        "",
        "## Figures",
        "",
    ]
    lines += [f"![{n}]({n})" for n in names]
    return "\n".join(lines) + "\n"


MAX_REPS = 200_000
"""Most bootstrap resamples: rliable keeps every resample's statistic (about 48 bytes a
resample for a table of this project's size, so 1e9 would ask for 45 GiB); the Monte-Carlo
error of a 95 % interval's end falls as 1/sqrt(reps), and is far below the seed-to-seed
spread well before rliable's own default of 50 000."""


def main(argv: list[str]) -> int:
    args = tyro.cli(Args, args=argv)
    if not 1 <= args.reps <= MAX_REPS:
        print(
            f"stewart-pin sweep-report: --reps must lie in [1, {MAX_REPS}], got {args.reps}",
            file=sys.stderr,
        )
        return 2
    from rl.experiment import SpecError, load_spec
    from stewart_pin.outputs import OutputError, claim_run_dir, dir_lock, fail

    d = args.sweep_dir
    try:
        spec = load_spec(d / "spec.toml")
    except SpecError as exc:
        print(f"stewart-pin sweep-report: {d} is not a sweep directory: {exc}", file=sys.stderr)
        return 2
    out = args.out or d
    try:  # the sweep's own lock (it writes results.parquet there), and --out's
        with contextlib.ExitStack() as held:
            held.enter_context(dir_lock(d, "sweep directory"))
            if os.path.realpath(out) != os.path.realpath(d):
                command = "stewart-pin sweep-report " + shlex.join(argv)
                out = held.enter_context(
                    claim_run_dir(out, "sweep-report", command, "--out", REPORT_FILES)
                )
            return _report(args, spec, d, out)
    except OutputError as exc:
        return fail("sweep-report", exc)


REPORT_FILES = ("summary.json", "report.md", "*.png")
"""What ``stewart-pin sweep-report`` writes into its ``--out``."""


def _report(args: Args, spec: Any, d: Path, out: Path) -> int:
    """The report of sweep ``d`` into ``out`` (both locked); the exit code."""
    from rl.sweep import build_table, write_table
    from stewart_pin.outputs import atomic_write_bytes

    table = build_table(spec, d)
    ev = table[table["kind"] == "evaluation"] if not table.empty else table
    if ev.empty or not (ev["role"] == "test").any():
        print(f"stewart-pin sweep-report: {d} has no complete test evaluation yet", file=sys.stderr)
        return 2
    write_table(spec, d)
    out.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():  # rliable hands arch a RandomState, which arch deprecates
        warnings.filterwarnings("ignore", category=FutureWarning, module="arch")
        stats = statistics(table, spec, args.reps, args.seed)
    names = figures(stats, table, spec, out)
    stats.pop("_profile_cis")
    wall = _wall(d)
    stats["wall"] = wall
    from rl.selection import SELECTION_RULES

    stats["selection_rule"] = SELECTION_RULES[spec.selection]
    atomic_write_bytes(out / "summary.json", json.dumps(stats, indent=1).encode())
    text = report_markdown(stats, spec, names, wall)
    atomic_write_bytes(out / "report.md", text.encode())
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
