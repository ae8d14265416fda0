"""What limits each rung of the controller ladder, measured on the paper's case 2.

For ``pid``, ``pid+ff`` and ``pid+ff+load`` (paper gains, controller model = plant):

* **motion-start velocity step** — the paper's sines start at full slope, so each
  cylinder's reference velocity steps by ``Δv_i`` at t = 5 s.  The peak error in
  [5, 6) s against ``Δv_i`` (a ratio in ms, the same for every cylinder if the step is the
  cause) and against the peak over t ≥ 6 s;
* **spool headroom** — the largest spool opening and current of each run (the valve's
  rated opening is 1, the current saturates at ±40 mA), the share of PID samples in
  saturation, and the opening the reference model of ``pid+ff+load`` asks for;
* **pressure transients at velocity reversal** — where the residual error peaks over
  t ≥ 6 s: the reference velocity there relative to its peak (0 = at a reversal), and the
  error's RMS within ±50 ms of the reversals against elsewhere;
* whether the valve's size is what bounds the start: the same case-2 run on a plant
  with a larger valve (30 and 40 L/min instead of 24; a what-if, not the calibrated
  plant), controller model = that plant;
* the motion start shown by removing it: the case at half amplitude, once as the paper's
  sine (a velocity step of ``aω/2``) and once as ``(a/2)(1 − cos ωt')`` (the same
  frequency and peak velocity, no step): worst-cylinder max |e| in both windows;
* **preview** — what previewing the reference buys and what bounds it: ``pid+ff+load``
  (and ``pid+ff``) with the zero-phase window of half-width 0…20 ms and with a pure
  time shift of 3…10 ms (``Controller.preview_s``, ``preview_mode``): worst-cylinder max
  |e| over t ≥ 4 s (the hold before the start included: preview moves the pistons
  early), over [4, 5) s alone, t ≥ 5 s and t ≥ 6 s, the largest opening the reference
  model asks for around the start (1 = the spool's stop) and the plant's; and the
  window ``pid+ff+load+preview`` picks (``"auto"``).

Every run measures the error against the reference itself (preview only shapes what is
fed forward).

Run: ``python scripts/controller_limits.py --out out/limits`` (writes ``limits.json``,
``limits.md`` and ``limits.png``; ~2 min).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro

from stewart_pin.controllers import ROW_SPOOL, reference_signals
from stewart_pin.model import StewartModel
from stewart_pin.simulator import Simulator
from stewart_pin.trajectories import PAPER_CASES, Sine, Trajectory, paper_case


@dataclass
class Args:
    case: int = 2
    """The paper's case, 1 or 2."""
    out: Path = Path("out/limits")
    """Output directory."""


def analyse(case: int) -> tuple[dict, dict]:
    model = StewartModel()
    traj = paper_case(case)
    start = traj.motion_start_s
    runs, result = {}, {"case": case, "controllers": {}}
    for name in ("pid", "pid+ff", "pid+ff+load", "pid+ff+load+preview"):
        sim = Simulator(traj, model=model, controller=name)
        sim.run()
        rec = sim.recording()
        runs[name] = (sim, rec)
    t = runs["pid"][1].t_s
    sig = reference_signals(traj, t, runs["pid"][0].actuator, load=False)
    v_ref = sig["velocity_m_s"]
    after = t > start
    dv = v_ref[np.argmax(after)]  # the velocity just after the step (0 before it)
    rev = np.zeros(len(t), bool)
    sign = np.sign(v_ref)
    late = t >= start + 1.0
    for i in range(6):  # samples within 50 ms of a reversal of cylinder i's reference
        flips = np.flatnonzero((sign[1:, i] != sign[:-1, i]) & after[1:])
        for k in flips:
            rev[np.abs(t - t[k]) <= 0.05] = True
    for name, (sim, rec) in runs.items():
        e = rec.error_m
        first = (t >= start) & (t < start + 1.0)
        peak_start = np.abs(e[first]).max(axis=0)
        peak_late = np.abs(e[late]).max(axis=0)
        k_late = np.argmax(np.abs(np.where(late[:, None], e, 0.0)), axis=0)
        near = late & rev
        away = late & ~rev
        pid_samples = np.abs(rec.current_ma[t >= start])
        entry = {
            "peak_error_first_second_m": peak_start.tolist(),
            "peak_error_after_start_m": peak_late.tolist(),
            "velocity_step_m_s": dv.tolist(),
            "start_error_per_velocity_step_ms": (1e3 * peak_start / np.abs(dv)).tolist(),
            "max_spool_opening": np.abs(rec.spool).max(axis=0).tolist(),
            "max_abs_current_ma": np.abs(rec.current_ma).max(axis=0).tolist(),
            "saturated_share": float(np.mean(pid_samples >= 40.0 - 1e-9)),
            "late_peak_time_s": t[k_late].tolist(),
            "late_peak_velocity_share": (
                np.abs(v_ref[k_late, np.arange(6)]) / np.abs(v_ref[late]).max(axis=0)
            ).tolist(),
            "rms_near_reversals_m": np.sqrt(np.mean(e[near] ** 2, axis=0)).tolist(),
            "rms_elsewhere_m": np.sqrt(np.mean(e[away] ** 2, axis=0)).tolist(),
        }
        if name.startswith("pid+ff+load"):
            entry["reference_model_max_spool_opening"] = (
                np.abs(sim._plan.table[:, ROW_SPOOL]).max(axis=0).tolist()
            )
        result["controllers"][name] = entry
    result["preview"] = preview_scan(case, model)
    result["without_the_step"] = step_free(case, model)
    result["larger_valve"] = larger_valve(case, model)
    return result, runs


PREVIEW_WINDOWS_S = (0.0, 0.002, 0.004, 0.006, 0.008, 0.009, 0.010, 0.011, 0.012, 0.015, 0.020)
PREVIEW_SHIFTS_S = (0.003, 0.006, 0.010)


def preview_scan(case: int, model) -> dict:
    """Worst-cylinder max |e| (m) in four windows and the openings, per preview variant."""
    from stewart_pin.controllers import Controller

    traj = paper_case(case)
    start = traj.motion_start_s
    variants = [("pid+ff+load", w, "window") for w in PREVIEW_WINDOWS_S]
    variants += [("pid+ff+load", s, "shift") for s in PREVIEW_SHIFTS_S]
    variants += [("pid+ff", w, "window") for w in (0.0, 0.011)]
    variants += [("pid+ff+load+preview", None, "window")]
    rows = []
    for name, preview, mode in variants:
        sim = Simulator(
            traj, model=model, controller=Controller(name, preview_s=preview, preview_mode=mode)
        )
        sim.run()
        rec = sim.recording()
        t = rec.t_s
        hold = (t >= start - 1.0) & (t < start)
        near = (np.arange(len(sim._plan.table)) * sim.config.pid_period_s >= start - 0.05) & (
            np.arange(len(sim._plan.table)) * sim.config.pid_period_s <= start + 0.1
        )
        rows.append(
            {
                "controller": name,
                "preview_s": sim._plan.preview_s,
                "preview_mode": mode,
                "from_hold_m": float(rec.max_abs_error_m(start - 1.0).max()),
                "hold_only_m": float(np.abs(rec.error_m[hold]).max()),
                "from_start_m": float(rec.max_abs_error_m(start).max()),
                "after_start_m": float(rec.max_abs_error_m(start + 1.0).max()),
                "reference_model_opening_at_start": float(
                    np.abs(sim._plan.table[near, ROW_SPOOL]).max()
                )
                if name != "pid+ff"
                else None,
                "plant_max_opening": float(np.abs(rec.spool).max()),
            }
        )
    return {"rows": rows}


def larger_valve(case: int, model) -> dict:
    """pid+ff+load on plants whose valve is rated higher: worst max |e| (m) and opening."""
    import dataclasses

    from stewart_pin.hydraulics import ActuatorParams

    out = {}
    base = ActuatorParams()
    for lpm in (base.rated_flow_m3s * 60000, 30.0, 40.0):
        act = dataclasses.replace(base, rated_flow_m3s=lpm / 60000)
        sim = Simulator(paper_case(case), model=model, actuator=act, controller="pid+ff+load")
        sim.run()
        rec = sim.recording()
        out[f"{lpm:g} L/min"] = [
            float(rec.max_abs_error_m(5.0).max()),
            float(rec.max_abs_error_m(6.0).max()),
            float(np.abs(rec.spool).max()),
        ]
    return out


def step_free(case: int, model) -> dict:
    """Worst-cylinder max |e| (m) at half amplitude with and without the velocity step."""
    a, b, w = PAPER_CASES[case]
    amp = (a / 2,) * 3 + (b / 2,) * 3
    trajs = {
        "sine (velocity step)": Trajectory((Sine(amp, (w,) * 6),), name="half-amplitude sine"),
        "1 − cos (no step)": Trajectory(
            (Sine(amp, (w,) * 6, (-np.pi / 2,) * 6), Sine(amp, (0.0,) * 6, (np.pi / 2,) * 6)),
            name="half-amplitude 1 - cos",
        ),
    }
    out = {}
    for label, traj in trajs.items():
        out[label] = {}
        for name in ("pid", "pid+ff", "pid+ff+load"):
            sim = Simulator(traj, model=model, controller=name)
            sim.run()
            rec = sim.recording()
            s = traj.motion_start_s
            out[label][name] = [
                float(rec.max_abs_error_m(s).max()),
                float(rec.max_abs_error_m(s + 1).max()),
            ]
    return out


def markdown(result: dict) -> str:
    c = result["controllers"]
    head = "| | cyl 1 | cyl 2 | cyl 3 | cyl 4 | cyl 5 | cyl 6 |\n|---|---|---|---|---|---|---|"

    def row(label, values, fmt):
        return f"| {label} | " + " | ".join(fmt.format(v) for v in values) + " |"

    lines = [f"# What limits each controller (case {result['case']})", ""]
    lines += ["## Motion-start velocity step", "", head]
    lines.append(
        row("Δv at t = 5 s (mm/s)", 1e3 * np.array(c["pid"]["velocity_step_m_s"]), "{:+.1f}")
    )
    for name, r in c.items():
        lines.append(
            row(
                f"{name}: peak |e| in [5, 6) s (mm)",
                1e3 * np.array(r["peak_error_first_second_m"]),
                "{:.4f}",
            )
        )
        lines.append(
            row(f"{name}: ... per Δv (ms)", r["start_error_per_velocity_step_ms"], "{:.2f}")
        )
        lines.append(
            row(
                f"{name}: peak |e| t ≥ 6 s (mm)",
                1e3 * np.array(r["peak_error_after_start_m"]),
                "{:.4f}",
            )
        )
    lines += [
        "",
        "Without the step (half amplitude; worst-cylinder max |e| in mm, t ≥ 5 s / t ≥ 6 s):",
        "",
        "| reference | pid | pid+ff | pid+ff+load |",
        "|---|---|---|---|",
    ]
    for label, r in result["without_the_step"].items():
        lines.append(
            f"| {label} | "
            + " | ".join(
                f"{1e3 * r[n][0]:.4f} / {1e3 * r[n][1]:.4f}"
                for n in ("pid", "pid+ff", "pid+ff+load")
            )
            + " |"
        )
    lines += [
        "",
        "pid+ff+load with a larger valve (a what-if plant; worst max |e| in mm t ≥ 5 s / t ≥ 6 s, max opening):",
        "",
        "| valve rating | t ≥ 5 s | t ≥ 6 s | max opening |",
        "|---|---|---|---|",
    ]
    for label, (e5, e6, x) in result["larger_valve"].items():
        lines.append(f"| {label} | {1e3 * e5:.3f} | {1e3 * e6:.4f} | {x:.3f} |")
    lines += [
        "",
        "## Preview of the reference",
        "",
        "Worst-cylinder max |e| (mm) against the reference itself; t >= 4 s includes the hold",
        "before the motion, where a previewing feedforward moves the pistons early.",
        "Reference-model opening: the largest the load rung's reference model asks for within",
        "[-50, +100] ms of the start (1 = the spool's stop: above it the model saturates).",
        "",
        "| controller | preview | t >= 4 s | [4, 5) s | t >= 5 s | t >= 6 s | reference-model opening | plant max opening |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in result["preview"]["rows"]:
        opening = r["reference_model_opening_at_start"]
        lines.append(
            f"| {r['controller']} | {1e3 * r['preview_s']:g} ms {r['preview_mode']} | "
            f"{1e3 * r['from_hold_m']:.4f} | {1e3 * r['hold_only_m']:.4f} | "
            f"{1e3 * r['from_start_m']:.4f} | {1e3 * r['after_start_m']:.4f} | "
            f"{'' if opening is None else f'{opening:.3f}'} | {r['plant_max_opening']:.3f} |"
        )
    lines += ["", "## Spool headroom", "", head]
    for name, r in c.items():
        lines.append(row(f"{name}: max spool opening", r["max_spool_opening"], "{:.3f}"))
        lines.append(row(f"{name}: max |i| (mA)", r["max_abs_current_ma"], "{:.1f}"))
    for name in ("pid+ff+load", "pid+ff+load+preview"):
        lines.append(
            row(
                f"{name} reference model: max opening",
                c[name]["reference_model_max_spool_opening"],
                "{:.3f}",
            )
        )
    lines += [""] + [
        f"- {name}: share of samples at the ±40 mA limit (t ≥ 5 s): {100 * r['saturated_share']:.2f} %"
        for name, r in c.items()
    ]
    lines += ["", "## Where the residual error peaks (t ≥ 6 s)", "", head]
    for name, r in c.items():
        lines.append(
            row(
                f"{name}: |v_ref| at the peak / max |v_ref|",
                r["late_peak_velocity_share"],
                "{:.2f}",
            )
        )
        lines.append(
            row(
                f"{name}: RMS e within 50 ms of reversals (µm)",
                1e6 * np.array(r["rms_near_reversals_m"]),
                "{:.2f}",
            )
        )
        lines.append(
            row(f"{name}: RMS e elsewhere (µm)", 1e6 * np.array(r["rms_elsewhere_m"]), "{:.2f}")
        )
    return "\n".join(lines) + "\n"


def plot(runs: dict, path: Path, case: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(10, 9))
    for name, (_, rec) in runs.items():
        m = (rec.t_s >= 4.95) & (rec.t_s <= 5.4)
        axes[0].plot(rec.t_s[m], 1e3 * rec.error_m[m, 2], label=name)
        axes[1].plot(rec.t_s, rec.spool[:, 2], lw=0.7, label=name)
    axes[0].set_title("motion start: cylinder 3 error (mm)")
    axes[0].legend(fontsize=8)
    axes[1].axhline(1.0, color="k", lw=0.6, ls="--")
    axes[1].axhline(-1.0, color="k", lw=0.6, ls="--")
    axes[1].set_title("spool opening of cylinder 3 (rated = ±1)")
    sim, rec = runs["pid+ff+load"]
    m = rec.t_s >= 6.0
    ax = axes[2]
    ax.plot(rec.t_s[m], 1e6 * rec.error_m[m, 2], color="C2", lw=0.8, label="pid+ff+load error (µm)")
    ax.set_ylabel("error (µm)")
    ax2 = ax.twinx()
    ax2.plot(rec.t_s[m], 1e3 * rec.velocity_m_s[m, 2], color="0.5", lw=0.6, label="velocity (mm/s)")
    ax2.set_ylabel("piston velocity (mm/s)")
    ax.set_title(
        "cylinder 3 under pid+ff+load: residual error against the velocity (reversals at 0)"
    )
    ax.set_xlabel("t (s)")
    fig.suptitle(f"Case {case}: what limits each controller")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(args: Args) -> None:
    result, runs = analyse(args.case)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "limits.json").write_text(json.dumps(result, indent=2))
    text = markdown(result)
    (args.out / "limits.md").write_text(text)
    plot(runs, args.out / "limits.png", args.case)
    print(text)


if __name__ == "__main__":
    main(tyro.cli(Args))
