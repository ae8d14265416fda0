"""Convergence study of the coupled simulator (issue 3, "Accuracy and speed").

1. Step and hold refinement on the paper's case 2 (and case 1) under the fixed PID:
   halving the RK4 step, halving the mechanics refresh period, and the solve_ivp path on
   the same right-hand side with its tolerance halved; each must change every cylinder's
   max |error| over t ≥ 5 s by < 1 %.
2. Production settings against the reference: a Python right-hand side calling
   Pinocchio's closed-chain dynamics at every evaluation, integrated by
   ``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-10) — nothing held.  The error traces
   must agree within 1 µm over the reference window (case 2, the rise, the hold and the
   start of the sinusoid, t ∈ [0, ``reference_s``]).

Writes ``convergence.json`` and ``convergence.png`` into ``--out``; prints a table.
Run: ``python scripts/convergence_study.py --out out/convergence`` (~2 min on one core).
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import tyro  # noqa: E402

from stewart_pin.model import StewartModel  # noqa: E402
from stewart_pin.simulator import Simulator, SimulatorConfig, simulate_reference  # noqa: E402
from stewart_pin.trajectories import paper_case  # noqa: E402


@dataclass
class Args:
    out: Path = Path("out/convergence")
    """Output directory."""
    reference_s: float = 7.0
    """Length of the reference (Pinocchio every call, solve_ivp) run on case 2, s."""
    reference_rtol: float = 1e-10
    """Relative tolerance of the reference integration."""
    duration_s: float = 20.0
    """Length of the refinement runs, s."""


def run(case: int, config: SimulatorConfig, model, duration_s: float):
    sim = Simulator(paper_case(case, duration_s=duration_s), config=config, model=model)
    sim.run()
    return sim.recording()


def main(args: Args) -> dict:
    args.out.mkdir(parents=True, exist_ok=True)
    model = StewartModel()
    base_cfg = SimulatorConfig()
    variants = {
        "substep halved": dataclasses.replace(base_cfg, substep_s=base_cfg.substep_s / 2),
        "mechanics period halved": dataclasses.replace(
            base_cfg, mechanics_period_s=base_cfg.mechanics_period_s / 2
        ),
        "mechanics every 1 ms": dataclasses.replace(base_cfg, mechanics_period_s=1e-3),
    }
    result: dict = {"production": dataclasses.asdict(base_cfg), "refinement": {}}
    for case in (1, 2):
        base = run(case, base_cfg, model, args.duration_s)
        e0 = base.max_abs_error_m()
        result["refinement"][f"case {case}"] = {"production_max_abs_error_m": e0.tolist()}
        print(f"case {case}: production max |error| (mm) " + " ".join(f"{v * 1e3:.4f}" for v in e0))
        for name, cfg in variants.items():
            e = run(case, cfg, model, args.duration_s).max_abs_error_m()
            rel = np.abs(e - e0) / e0
            result["refinement"][f"case {case}"][name] = {
                "max_abs_error_m": e.tolist(),
                "max_relative_change": float(rel.max()),
            }
            print(f"  {name:<26} max relative change {rel.max():.2e}")
        # tolerance halving on the solve_ivp path (same compiled right-hand side), short run
        short = 8.0
        tol = {}
        for rtol in (1e-7, 5e-8):
            cfg = dataclasses.replace(base_cfg, integrator="scipy", rtol=rtol, atol=rtol * 1e-2)
            tol[rtol] = run(case, cfg, model, short).max_abs_error_m()
        rel = float((np.abs(tol[5e-8] - tol[1e-7]) / tol[1e-7]).max())
        result["refinement"][f"case {case}"]["solve_ivp rtol 1e-7 -> 5e-8 (8 s)"] = {
            "max_relative_change": rel
        }
        print(f"  {'solve_ivp rtol halved (8 s)':<26} max relative change {rel:.2e}")

    traj = paper_case(2, duration_s=args.reference_s)
    start = time.perf_counter()
    ref = simulate_reference(
        traj, rtol=args.reference_rtol, atol=args.reference_rtol * 1e-2, model=model, progress=True
    )
    ref_wall = time.perf_counter() - start
    sim = Simulator(traj, config=base_cfg, model=model)
    sim.run()
    prod = sim.recording()
    diff = np.abs(prod.error_m - ref.error_m)
    window = ref.t_s >= 5.0
    result["reference"] = {
        "window_s": [0.0, args.reference_s],
        "rtol": args.reference_rtol,
        "max_error_difference_m": float(diff.max()),
        "max_error_difference_per_cylinder_m": diff.max(axis=0).tolist(),
        "reference_max_abs_error_m_t_ge_5": np.abs(ref.error_m[window]).max(axis=0).tolist(),
        "production_max_abs_error_m_t_ge_5": np.abs(prod.error_m[window]).max(axis=0).tolist(),
        "reference_wall_s": ref_wall,
        "reference_realtime_factor": args.reference_s / ref_wall,
        "production_realtime_factor": args.reference_s / sim.wall_s,
    }
    print(
        f"reference (Pinocchio every call, solve_ivp rtol {args.reference_rtol:g}) over [0, {args.reference_s:g}] s: "
        f"max |Δerror| = {diff.max() * 1e6:.4f} µm; reference {args.reference_s / ref_wall:.2f}x real time, "
        f"production {args.reference_s / sim.wall_s:.0f}x"
    )
    fig, ax = plt.subplots(figsize=(8, 4))
    for i in range(6):
        ax.semilogy(ref.t_s, np.maximum(diff[:, i], 1e-13), lw=0.8, label=f"cylinder {i + 1}")
    ax.axhline(1e-6, color="k", ls="--", lw=0.8, label="1 µm")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("|error_production − error_reference| (m)")
    ax.set_title("case 2: production (RK4, held leg dynamics) vs reference (Pinocchio every call)")
    ax.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    fig.savefig(args.out / "convergence.png", dpi=120)
    (args.out / "convergence.json").write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main(tyro.cli(Args))
