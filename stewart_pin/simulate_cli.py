"""``stewart-pin simulate``: run the coupled simulator under a controller and write the run.

Writes into ``--out``: ``recording.npz`` (the :class:`~stewart_pin.recording.Recording` with
its full configuration), ``metrics.json`` (``controller``, ``max_abs_error_m``,
``signed_peak_error_m``, ``max_error_m`` and ``min_error_m`` (both signed peaks),
``rms_error_m``, ``rod_side_flow_min_m3s``/``rod_side_flow_max_m3s`` — six values each over
t ≥ the motion start —, ``max_abs_error_after_start_m`` over t ≥ the motion start + 1 s,
past the motion-start transient, ``max_spool_opening`` (fraction of the rated opening,
whole run), ``realtime_factor``, ``max_closure_residual_m`` and more) and the figures of
:mod:`stewart_pin.plots`.

Examples
--------
``stewart-pin simulate --case 2 --controller pid --out out/case2``
``stewart-pin simulate --case 2 --controller pid+ff+load --controller-params ctrl.json --out out/ff``
``stewart-pin simulate --case 1 --kp 10000 --ki 400 --kd 0 --duration-s 12 --out out/c1``
``stewart-pin simulate --trajectory my_traj.json --params my_params.json --out out/x``

A trajectory file holds the dict of :func:`stewart_pin.trajectories.trajectory_to_dict`
(components ``{"type": "Sine", "amplitude": [...6], "frequency_rad_s": [...6],
"phase_rad": [...6]}`` or ``{"type": "Chirp", "amplitude": [...], "start_hz": ...,
"end_hz": ..., "sweep_s": ...}``).  A parameters file holds any of the keys
``"actuator"`` (fields of ActuatorParams), ``"simulator"`` (SimulatorConfig),
``"inertia"`` (Inertia), ``"geometry"`` (Geometry); unknown fields are an error.  A
controller parameters file has the same schema: its ``"actuator"`` and ``"inertia"`` are
the controller's model of the plant (fields it leaves out are the plant's), its
``"geometry"`` and ``"simulator"`` may only repeat the plant's, and an optional
``"controller"`` section sets ``preview_s`` (s or ``"auto"``), ``preview_mode``
(``"window"``/``"shift"``) and ``lag_compensation``
(:func:`stewart_pin.controllers.controller_from_file`).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import tyro

if TYPE_CHECKING:
    from stewart_pin.simulator import SimulatorConfig

__all__ = ["Args", "main", "load_params"]


@dataclass
class Args:
    """Run the electro-hydraulic Stewart platform under one controller of the ladder."""

    case: Literal[1, 2] = 2
    """The paper's case: 1 (0.03 m / 1.72°, 0.15π rad/s) or 2 (0.06 m / 3.44°, 0.525π rad/s)."""
    controller: Literal["pid", "pid+ff", "pid+ff+load", "pid+ff+load+preview"] = "pid"
    """Controller: the fixed-gain PID, plus the valve-inverting flow feedforward, plus the
    load (inverse dynamics) feedforward, plus a preview of the reference within the valve's
    headroom (the learned DDPG-PID runs with `stewart-pin evaluate`)."""
    controller_params: Path | None = None
    """JSON file of the controller's model of the plant, the --params schema (default: the plant's)."""
    out: Path = Path("out/simulate")
    """Output directory (created)."""
    kp: tuple[float, ...] = (8000.0,)
    """Proportional gain(s), mA/m: one value for all six cylinders or six values."""
    ki: tuple[float, ...] = (0.1,)
    """Integral gain(s), mA/(m·s): one or six values."""
    kd: tuple[float, ...] = (0.1,)
    """Derivative gain(s), mA·s/m: one or six values."""
    duration_s: float = 20.0
    """Simulated duration, s: whole 0.02 s steps past 5 s (a --trajectory file's duration_s wins)."""
    trajectory: Path | None = None
    """JSON trajectory file (overrides --case); see the module docstring."""
    params: Path | None = None
    """JSON parameters file with "actuator", "simulator", "inertia", "geometry" dicts."""
    plots: bool = True
    """Write the figures."""
    progress: bool = True
    """Show a progress bar."""


MAX_SUBSTEPS = 50_000_000
"""Most RK4 substeps one ``simulate`` may ask for (about 5 min at ~5 µs a substep)."""
MAX_RECORDING_BYTES = 4 * 2**30
"""Largest recording one ``simulate`` may hold in memory."""
OVERLOAD = 1.5
"""A run whose chamber pressure passes this many times the relief setting is refused: the
relief valve cannot pass the flow, so the result is not a hydraulic system's."""
_SUBSTEP_WALL_S = 5e-6  # one compiled RK4 substep: 0.5 ms substeps at ~80x real time is ~6 µs
_SAMPLE_BYTES = 8 * (43 + 6 + 16 * 6)  # raw state + current + the recording's signals


def work_estimate(duration_s: float, config: SimulatorConfig) -> str | None:
    """Why a run of ``duration_s`` under SimulatorConfig ``config`` is refused, or None.

    The estimate is given up front, so a 1e-9 s substep or a 1e5 s run is refused in
    milliseconds instead of running for hours or exhausting memory.
    """
    substeps = duration_s / config.substep_s
    if substeps > MAX_SUBSTEPS:
        hours = substeps * _SUBSTEP_WALL_S / 3600
        return (
            f"{substeps:.3g} RK4 substeps (duration {duration_s:g} s / substep_s "
            f"{config.substep_s:g} s) would take about {hours:.3g} h; the limit is "
            f"{MAX_SUBSTEPS:.0e}: raise substep_s or shorten the duration"
        )
    samples = duration_s / config.record_period_s
    if samples * _SAMPLE_BYTES > MAX_RECORDING_BYTES:
        return (
            f"the recording would hold {samples:.3g} samples (duration {duration_s:g} s / "
            f"record_period_s {config.record_period_s:g} s), about "
            f"{samples * _SAMPLE_BYTES / 2**30:.3g} GiB; the limit is "
            f"{MAX_RECORDING_BYTES / 2**30:.0f} GiB: raise record_period_s"
        )
    return None


def _read_json(path: Path, what: str) -> Any:
    """The JSON of file ``path``; ValueError naming the file (not a bare decoder message)."""
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ValueError(f"{what} {path} does not exist") from None
    except IsADirectoryError:
        raise ValueError(f"{what} {path} is a directory, not a JSON file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{what} {path} cannot be read: {exc}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{what} {path} is not valid JSON: {exc}") from None


def load_params(path: Path | None) -> dict:
    """The parameter objects of a parameters file: keys actuator, simulator, inertia, geometry."""
    from stewart_pin.hydraulics import ActuatorParams
    from stewart_pin.params import Geometry, Inertia, ParameterError, from_dict
    from stewart_pin.simulator import SimulatorConfig

    if path is None:
        return {}
    data = _read_json(path, "parameters file")
    if not isinstance(data, dict):
        raise ParameterError(f"parameters file {path} must hold a JSON object, got {data!r}")
    classes = {
        "actuator": ActuatorParams,
        "simulator": SimulatorConfig,
        "inertia": Inertia,
        "geometry": Geometry,
    }
    unknown = set(data) - set(classes)
    if unknown:
        raise ParameterError(
            f"{path}: unknown section(s) {sorted(unknown)}; known: {sorted(classes)}"
        )
    return {key: from_dict(classes[key], value) for key, value in data.items()}


def _gains(values: tuple[float, ...], name: str) -> np.ndarray:
    if len(values) not in (1, 6):
        raise ValueError(f"--{name} takes one value or six values; got {len(values)}")
    return np.broadcast_to(np.asarray(values, dtype=float), (6,)).copy()


OUTPUTS = ("recording.npz", "metrics.json", "*.png")
"""What this command writes into its run directory (besides the manifest)."""


def main(argv: list[str] | None = None) -> int:
    from stewart_pin.outputs import run_command

    argv = sys.argv[1:] if argv is None else argv
    args = tyro.cli(Args, args=argv)
    return run_command("simulate", argv, args.out, lambda stage: _simulate(args, stage), OUTPUTS)


def _simulate(args: Args, out: Path) -> int:
    """The run itself, written into ``out`` (the staging directory); the exit code."""
    from stewart_pin.controllers import controller_from_file
    from stewart_pin.kinematics import StrokeError
    from stewart_pin.outputs import atomic_write_json
    from stewart_pin.params import to_dict
    from stewart_pin.pid import PIDGains
    from stewart_pin.simulator import SimulationError, Simulator, SimulatorConfig
    from stewart_pin.trajectories import paper_case, trajectory_from_dict

    try:
        params = load_params(args.params)
        geometry = params.get("geometry")
        if args.trajectory is not None:
            data = _read_json(args.trajectory, "trajectory file")
            if not isinstance(data, dict):
                raise ValueError(f"trajectory file {args.trajectory} must hold a JSON object")
            data.setdefault("duration_s", args.duration_s)
            if geometry is not None:
                data.setdefault("geometry", to_dict(geometry))
            traj = trajectory_from_dict(data)
        else:
            traj = paper_case(args.case, duration_s=args.duration_s, geometry=geometry)
        if not traj.duration_s > traj.motion_start_s:
            raise ValueError(
                f"duration_s = {traj.duration_s} s must exceed the motion start "
                f"{traj.motion_start_s} s (the metrics are taken over t >= motion start)"
            )
        too_much = work_estimate(traj.duration_s, params.get("simulator") or SimulatorConfig())
        if too_much is not None:
            raise ValueError(too_much)
        gains = PIDGains(_gains(args.kp, "kp"), _gains(args.ki, "ki"), _gains(args.kd, "kd"))
        controller = controller_from_file(
            args.controller,
            args.controller_params,
            actuator=params.get("actuator"),
            inertia=params.get("inertia"),
            geometry=traj.geometry,
            simulator=params.get("simulator"),
        )
        sim = Simulator(
            traj,
            actuator=params.get("actuator"),
            geometry=geometry,
            inertia=params.get("inertia"),
            config=params.get("simulator"),
            controller=controller,
        )
        sim.run(gains.kp, gains.ki, gains.kd, progress=args.progress)
    except (StrokeError, SimulationError, ValueError) as exc:
        print(f"stewart-pin simulate: {exc}", file=sys.stderr)
        return 2
    rec = sim.recording()
    relief = sim.actuator.relief_pressure_pa
    peak = float(max(rec.p_a_pa.max(), rec.p_b_pa.max()))
    if peak > OVERLOAD * relief:
        print(
            f"stewart-pin simulate: a chamber pressure reached {peak / 1e6:.3g} MPa, "
            f"{peak / relief:.2g} times the relief setting {relief / 1e6:.3g} MPa: the "
            f"cylinders cannot hold this platform{f' of {args.params}' if args.params else ''} "
            "(a near-flat or near-singular geometry?); nothing was written",
            file=sys.stderr,
        )
        return 2
    rec.config["gains"] = {
        "kp": gains.kp.tolist(),
        "ki": gains.ki.tolist(),
        "kd": gains.kd.tolist(),
    }
    rec.save(out / "recording.npz")
    metrics = rec.metrics(start_s=traj.motion_start_s)
    metrics["gains"] = rec.config["gains"]
    atomic_write_json(out / "metrics.json", metrics)
    if args.plots:
        from stewart_pin.plots import plot_run

        plot_run(rec, out, start_s=traj.motion_start_s)
    print(
        f"{traj.name}, {args.controller}: max |error| over t >= {traj.motion_start_s:g} s (mm): "
        + " ".join(f"{v * 1e3:.3f}" for v in metrics["max_abs_error_m"])
    )
    if "max_abs_error_from_hold_m" in metrics:
        print(
            f"  over t >= {metrics['from_hold_window_s']:g} s (mm): "
            + " ".join(f"{v * 1e3:.4f}" for v in metrics["max_abs_error_from_hold_m"])
        )
    preview = rec.config["controller"].get("preview_s", 0.0)
    if preview:
        print(
            f"  feedforward preview: {1e3 * preview:g} ms ({rec.config['controller']['preview_mode']})"
        )
    if "max_abs_error_after_start_m" in metrics:
        print(
            f"  over t >= {metrics['after_start_window_s']:g} s (mm): "
            + " ".join(f"{v * 1e3:.4f}" for v in metrics["max_abs_error_after_start_m"])
        )
    print(
        f"real-time factor {metrics['realtime_factor']:.1f}, worst loop-closure residual "
        f"{metrics['max_closure_residual_m']:.2e} m; wrote {args.out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
