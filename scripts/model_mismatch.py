"""Model-mismatch study of the feedforward controllers: the controller's model of the plant off.

The plant stays as calibrated; only the controller's own parameter set
(:class:`stewart_pin.controllers.Controller`, ``--controller-params`` on the command line)
is changed: rated flow ±5 %, bulk modulus ±30 %, payload +10 % (mass and inertia),
dead volumes ×2, seal friction ignored.  For each, the worst-cylinder max |e| over
t ≥ 5 s and t ≥ 6 s under ``pid+ff``, ``pid+ff+load`` and ``pid+ff+load+preview`` (the
paper's PID gains around them; the preview's window is chosen with the controller's own,
mismatched, model), and the paper's PID for scale.

Run: ``python scripts/model_mismatch.py --case 2 --out out/mismatch`` (writes
``mismatch.json`` and ``mismatch.md``, the controllers guide's table; ~2 min per case).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro
from tqdm import tqdm

from stewart_pin.controllers import Controller
from stewart_pin.hydraulics import ActuatorParams
from stewart_pin.model import StewartModel
from stewart_pin.params import Inertia
from stewart_pin.simulator import Simulator
from stewart_pin.trajectories import paper_case

RUNGS = ("pid+ff", "pid+ff+load", "pid+ff+load+preview")
"""The feedforward rungs of the study."""


@dataclass
class Args:
    case: int = 2
    """The paper's case, 1 or 2."""
    out: Path = Path("out/mismatch")
    """Output directory (mismatch.json, mismatch.md)."""


def variants(
    actuator: ActuatorParams, inertia: Inertia
) -> dict[str, tuple[ActuatorParams, Inertia]]:
    """The controller models of the study, by label: (actuator, inertia)."""
    a, i = actuator, inertia
    rep = dataclasses.replace
    return {
        "exact (the plant's)": (a, i),
        "rated flow +5 %": (rep(a, rated_flow_m3s=1.05 * a.rated_flow_m3s), i),
        "rated flow −5 %": (rep(a, rated_flow_m3s=0.95 * a.rated_flow_m3s), i),
        "bulk modulus +30 %": (rep(a, bulk_modulus_pa=1.3 * a.bulk_modulus_pa), i),
        "bulk modulus −30 %": (rep(a, bulk_modulus_pa=0.7 * a.bulk_modulus_pa), i),
        "payload +10 %": (
            a,
            rep(
                i,
                platform_mass_kg=1.1 * i.platform_mass_kg,
                platform_inertia_kgm2=tuple(1.1 * v for v in i.platform_inertia_kgm2),
            ),
        ),
        "dead volumes ×2": (
            rep(
                a, dead_volume_a_m3=2 * a.dead_volume_a_m3, dead_volume_b_m3=2 * a.dead_volume_b_m3
            ),
            i,
        ),
        "friction ignored": (rep(a, viscous_friction_ns_per_m=0.0, coulomb_friction_n=0.0), i),
    }


def study(case: int, model: StewartModel | None = None) -> dict:
    """Worst-cylinder max |e| (m) per variant and controller, both windows."""
    model = model or StewartModel()
    traj = paper_case(case)
    start = traj.motion_start_s
    plant_a, plant_i = ActuatorParams(), Inertia()
    rows: dict[str, dict] = {}

    def run(controller) -> dict:
        sim = Simulator(traj, model=model, controller=controller)
        sim.run()
        rec = sim.recording()
        return {
            "preview_s": sim._plan.preview_s,
            "max_abs_error_m": rec.max_abs_error_m(start).tolist(),
            "max_abs_error_after_start_m": rec.max_abs_error_m(start + 1.0).tolist(),
            "max_abs_current_ma": float(np.abs(rec.current_ma).max()),
        }

    rows["PID (paper gains), for scale"] = {"pid": run("pid")}
    for label, (act, ine) in tqdm(variants(plant_a, plant_i).items(), desc=f"case {case}"):
        rows[label] = {name: run(Controller(name, actuator=act, inertia=ine)) for name in RUNGS}
    return {"case": case, "windows_s": [start, start + 1.0], "rows": rows}


def markdown(result: dict) -> str:
    t5, t6 = result["windows_s"]
    lines = [
        f"Case {result['case']}: worst-cylinder max |e| (mm) with the controller's model off "
        "(plant unchanged, paper PID gains around the feedforward)",
        "",
        "| controller's model | "
        + " | ".join(f"{name}, t ≥ {t5:g} s | {name}, t ≥ {t6:g} s" for name in RUNGS)
        + " | preview window |",
        "|---|" + "---|" * (2 * len(RUNGS) + 1),
    ]
    for label, runs in result["rows"].items():
        if "pid" in runs:
            r = runs["pid"]
            e5, e6 = max(r["max_abs_error_m"]), max(r["max_abs_error_after_start_m"])
            lines.append(
                f"| {label} | {1e3 * e5:.3f} | {1e3 * e6:.3f} |" + " |" * (2 * len(RUNGS) - 1)
            )
            continue
        cells = []
        for name in RUNGS:
            r = runs[name]
            cells += [max(r["max_abs_error_m"]), max(r["max_abs_error_after_start_m"])]
        window = runs["pid+ff+load+preview"]["preview_s"]
        lines.append(
            f"| {label} | "
            + " | ".join(f"{1e3 * v:.3f}" for v in cells)
            + f" | {1e3 * window:g} ms |"
        )
    return "\n".join(lines) + "\n"


def main(args: Args) -> None:
    result = study(args.case)
    args.out.mkdir(parents=True, exist_ok=True)
    tmp = args.out / "mismatch.json.tmp"
    tmp.write_text(json.dumps(result, indent=2))
    tmp.replace(args.out / "mismatch.json")
    text = markdown(result)
    (args.out / "mismatch.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main(tyro.cli(Args))
