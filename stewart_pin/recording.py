"""A recorded simulation run: every signal a user looks at, plus the full configuration.

Saved as one ``.npz`` file: the signal arrays, and the configuration (geometry, inertia,
actuator parameters, simulator config, trajectory, gains and run metadata) as a JSON
string under the key ``config_json``.  :meth:`Recording.load` rebuilds the object;
:meth:`Recording.configuration` rebuilds the parameter dataclasses.

Signals (N samples every ``record_period_s``; (N, 6) unless noted), SI units:

``t_s`` (N,), ``reference_delta_l_m``, ``delta_l_m``, ``velocity_m_s`` (piston ΔL̇),
``error_m`` (reference − actual), ``current_ma`` (valve current held by the PID),
``spool`` (normalised), ``p_a_pa``, ``p_b_pa`` (chamber pressures, gauge), ``p_s_pa`` (N,) (supply pressure),
``p_d_pa`` (the damping networks' states),
``q_a_m3s``, ``q_b_m3s`` (valve flows into the piston-side and rod-side chambers),
``force_n`` (net actuator force on the leg), ``end_stop_force_n``, ``pose`` and
``twist`` of the platform.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from stewart_pin.model import StewartModel
    from stewart_pin.simulator import Simulator

__all__ = ["Recording", "RecordingError", "SIGNALS", "AFTER_START_S", "HOLD_WINDOW_S"]

HOLD_WINDOW_S = 1.0
"""How long before the motion start the ``from_hold`` error window opens, s (t ≥ 4 s
for the paper's cases: past the rise, the hold where a previewing feedforward moves)."""
AFTER_START_S = 1.0
"""``max_abs_error_after_start_m`` starts this long after the motion start, s: past the
transient of the reference's velocity step there (the paper's sines start at full slope)."""


class RecordingError(ValueError):
    """A recording file is missing, damaged or inconsistent; the message names it."""


SIGNALS = (
    "t_s",
    "reference_delta_l_m",
    "delta_l_m",
    "velocity_m_s",
    "error_m",
    "current_ma",
    "spool",
    "p_a_pa",
    "p_b_pa",
    "p_s_pa",
    "p_d_pa",
    "q_a_m3s",
    "q_b_m3s",
    "force_n",
    "end_stop_force_n",
    "pose",
    "twist",
)


_SHAPES = {"t_s": (), "p_s_pa": (), "pose": (6,), "twist": (6,)}
"""Trailing shape of each signal's samples; the others are (6,) (one value per cylinder)."""


def _check_signals(path: str | os.PathLike[str], arrays: dict[str, np.ndarray]) -> None:
    t = arrays["t_s"]
    if t.ndim != 1 or t.size == 0:
        raise RecordingError(f"recording {path}: t_s must be a non-empty 1-D array, got {t.shape}")
    for name, a in arrays.items():
        want = (t.size, *_SHAPES.get(name, (6,)))
        if a.shape != want:
            raise RecordingError(f"recording {path}: {name} has shape {a.shape}, expected {want}")
        if a.dtype.kind not in "fiu" or not np.all(np.isfinite(a)):
            raise RecordingError(f"recording {path}: {name} holds non-finite or non-numeric values")
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0))
        raise RecordingError(
            f"recording {path}: t_s must increase, but t_s[{k + 1}] = {t[k + 1]!r} <= "
            f"t_s[{k}] = {t[k]!r}"
        )


@dataclass
class Recording:
    """A whole run; arrays as described in the module docstring."""

    t_s: np.ndarray
    reference_delta_l_m: np.ndarray
    delta_l_m: np.ndarray
    velocity_m_s: np.ndarray
    error_m: np.ndarray
    current_ma: np.ndarray
    spool: np.ndarray
    p_a_pa: np.ndarray
    p_b_pa: np.ndarray
    p_s_pa: np.ndarray
    p_d_pa: np.ndarray
    q_a_m3s: np.ndarray
    q_b_m3s: np.ndarray
    force_n: np.ndarray
    end_stop_force_n: np.ndarray
    pose: np.ndarray
    twist: np.ndarray
    config: dict = field(default_factory=dict)
    """geometry, inertia, actuator, simulator, trajectory (dicts) and run metadata."""

    @classmethod
    def from_states(
        cls, t: np.ndarray, states: np.ndarray, currents: np.ndarray, sim: Simulator
    ) -> Recording:
        """Build from the simulator's raw state samples (N, 43) and held currents (N, 6)."""
        from stewart_pin import sim_kernels as K
        from stewart_pin.params import to_dict
        from stewart_pin.trajectories import trajectory_to_dict

        states = np.ascontiguousarray(states)
        dl, dlr, force, qa, qb, stop = K.outputs(
            states, np.ascontiguousarray(currents), sim._pk, sim._base, sim._plat, sim._leg0
        )
        ref = sim.trajectory.delta_l(t)
        duration = float(t[-1]) if len(t) else 0.0
        config = {
            "geometry": to_dict(sim.geometry),
            "inertia": to_dict(sim.inertia),
            "actuator": to_dict(sim.actuator),
            "simulator": to_dict(sim.config),
            "trajectory": trajectory_to_dict(sim.trajectory),
            "controller": sim.controller.describe(getattr(sim, "_plan", None)),
            "wall_s": float(sim.wall_s),
            "simulated_s": duration,
            "realtime_factor": duration / sim.wall_s if sim.wall_s > 0 else float("inf"),
            "end_stop_contact": bool(sim.end_stop_contact),
            "end_stop_first_contact_s": sim.end_stop_first_contact_s,
        }
        rec = cls(
            t_s=np.asarray(t, float),
            reference_delta_l_m=ref,
            delta_l_m=dl,
            velocity_m_s=dlr,
            error_m=ref - dl,
            current_ma=np.asarray(currents, float),
            spool=states[:, 12:18].copy(),
            p_a_pa=states[:, 24:30].copy(),
            p_b_pa=states[:, 30:36].copy(),
            p_s_pa=states[:, 42].copy(),
            p_d_pa=states[:, 36:42].copy(),
            q_a_m3s=qa,
            q_b_m3s=qb,
            force_n=force,
            end_stop_force_n=stop,
            pose=states[:, 0:6].copy(),
            twist=states[:, 6:12].copy(),
            config=config,
        )
        # Pinocchio's placements are evaluated pose by pose: the worst residual is taken over
        # ~400 evenly spaced samples of the run (the legs are rebuilt in closed form from
        # the pose at every sample, so no sample differs in kind)
        rec.config["max_closure_residual_m"] = closure_residual(
            sim.model, rec.pose[:: max(1, len(t) // 400)]
        )
        return rec

    # ------------------------------------------------------------------ metrics
    def window(self, start_s: float = 5.0) -> np.ndarray:
        """Boolean mask of the samples at t ≥ ``start_s`` (the sinusoidal phase by default)."""
        return self.t_s >= start_s - 1e-12

    def _window_errors(self, start_s: float) -> np.ndarray:
        """Errors (M, 6) at t ≥ ``start_s``; ValueError if the run ends before ``start_s``."""
        mask = self.window(start_s)
        if not mask.any():
            end = float(self.t_s[-1]) if len(self.t_s) else 0.0
            raise ValueError(
                f"start_s = {start_s!r} s: no samples at t >= start_s (the run ends at {end} s)"
            )
        return self.error_m[mask]

    def max_abs_error_m(self, start_s: float = 5.0) -> np.ndarray:
        """Per-cylinder max |error| over t ≥ ``start_s``, m."""
        return np.abs(self._window_errors(start_s)).max(axis=0)

    def signed_peak_error_m(self, start_s: float = 5.0) -> np.ndarray:
        """Per-cylinder error of largest magnitude with its sign (the paper's tables), m."""
        e = self._window_errors(start_s)
        idx = np.abs(e).argmax(axis=0)
        return e[idx, np.arange(6)]

    def max_error_m(self, start_s: float = 5.0) -> np.ndarray:
        """Per-cylinder positive peak of the error (reference above actual) over t ≥ ``start_s``, m."""
        return self._window_errors(start_s).max(axis=0)

    def min_error_m(self, start_s: float = 5.0) -> np.ndarray:
        """Per-cylinder negative peak of the error (actual above reference) over t ≥ ``start_s``, m."""
        return self._window_errors(start_s).min(axis=0)

    def rms_error_m(self, start_s: float = 5.0) -> np.ndarray:
        """Per-cylinder RMS error over t ≥ ``start_s``, m."""
        return np.sqrt(np.mean(self._window_errors(start_s) ** 2, axis=0))

    def metrics(self, start_s: float = 5.0, after_start_s: float = AFTER_START_S) -> dict:
        """The run's summary numbers, JSON-ready.

        Errors and rod-side flows (the valve's flow into chamber B, + fills it) per
        cylinder over t ≥ ``start_s`` (the motion start); ``max_abs_error_after_start_m``
        over t ≥ ``start_s + after_start_s`` (past the transient of the reference's
        velocity step at the motion start; left out if the run ends before);
        ``max_abs_error_from_hold_m`` over t ≥ ``start_s − HOLD_WINDOW_S`` (the hold before
        the motion starts too, where a previewing feedforward moves early; left out if
        that is before the run);
        ``max_spool_opening`` (fraction of the rated opening) and currents over the whole
        run.
        """
        self._window_errors(start_s)  # a window with no samples raises ValueError
        mask = self.window(start_s)
        after = start_s + after_start_s
        late = {}
        if self.window(after).any():
            late = {
                "after_start_window_s": after,
                "max_abs_error_after_start_m": self.max_abs_error_m(after).tolist(),
            }
        hold = start_s - HOLD_WINDOW_S
        if hold >= 0.0:
            late["from_hold_window_s"] = hold
            late["max_abs_error_from_hold_m"] = self.max_abs_error_m(hold).tolist()
        return {
            "controller": self.config.get("controller", {}).get("name", "pid"),
            "window_start_s": start_s,
            "max_abs_error_m": self.max_abs_error_m(start_s).tolist(),
            **late,
            "signed_peak_error_m": self.signed_peak_error_m(start_s).tolist(),
            "max_error_m": self.max_error_m(start_s).tolist(),
            "min_error_m": self.min_error_m(start_s).tolist(),
            "rms_error_m": self.rms_error_m(start_s).tolist(),
            "realtime_factor": self.config.get("realtime_factor"),
            "wall_s": self.config.get("wall_s"),
            "simulated_s": self.config.get("simulated_s"),
            "max_closure_residual_m": self.config.get("max_closure_residual_m"),
            "end_stop_contact": self.config.get("end_stop_contact"),
            "max_abs_current_ma": np.abs(self.current_ma).max(axis=0).tolist(),
            "max_spool_opening": np.abs(self.spool).max(axis=0).tolist(),
            "rod_side_flow_min_m3s": self.q_b_m3s[mask].min(axis=0).tolist(),
            "rod_side_flow_max_m3s": self.q_b_m3s[mask].max(axis=0).tolist(),
            "pressure_range_pa": [
                float(min(self.p_a_pa.min(), self.p_b_pa.min())),
                float(max(self.p_a_pa.max(), self.p_b_pa.max())),
            ],
        }

    # ------------------------------------------------------------------ files
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the run to ``path`` atomically (``.npz``; the suffix is added if missing)."""
        from stewart_pin.outputs import atomic_write_bytes

        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        arrays = {name: getattr(self, name) for name in SIGNALS}
        buffer = io.BytesIO()
        np.savez_compressed(buffer, config_json=np.array(json.dumps(self.config)), **arrays)
        atomic_write_bytes(path, buffer.getvalue())
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Recording:
        """Read a run written by :meth:`save`.

        Raises :class:`RecordingError` naming the file for a file that is missing, damaged,
        not a recording, or whose signals have the wrong shapes, are not finite, or whose
        time does not increase.
        """
        try:
            loaded = np.load(Path(path), allow_pickle=False)
            if not isinstance(loaded, np.lib.npyio.NpzFile):  # a .npy: one bare array
                raise RecordingError(
                    f"{path} is not a stewart-pin recording: a single {loaded.dtype} array of "
                    f"shape {loaded.shape} (.npy), not the .npz archive Recording.save writes"
                )
            with loaded as data:
                missing = [n for n in SIGNALS + ("config_json",) if n not in data.files]
                if missing:
                    raise RecordingError(
                        f"{path} is not a stewart-pin recording: missing {missing}"
                    )
                arrays = {name: data[name] for name in SIGNALS}
                config = json.loads(str(data["config_json"]))
        except RecordingError:
            raise
        except FileNotFoundError:
            raise RecordingError(f"recording {path} does not exist") from None
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
            raise RecordingError(f"recording {path} cannot be read: {exc}") from None
        if not isinstance(config, dict):
            raise RecordingError(f"recording {path}: its configuration is not a JSON object")
        _check_signals(path, arrays)
        return cls(**arrays, config=config)

    def configuration(self) -> dict:
        """The parameter objects of the run: geometry, inertia, actuator, simulator, trajectory."""
        from stewart_pin.hydraulics import ActuatorParams
        from stewart_pin.params import Geometry, Inertia, from_dict
        from stewart_pin.simulator import SimulatorConfig
        from stewart_pin.trajectories import trajectory_from_dict

        c = self.config
        return {
            "geometry": from_dict(Geometry, c["geometry"]),
            "inertia": from_dict(Inertia, c["inertia"]),
            "actuator": from_dict(ActuatorParams, c["actuator"]),
            "simulator": from_dict(SimulatorConfig, c["simulator"]),
            "trajectory": trajectory_from_dict(c["trajectory"]),
        }


def closure_residual(model: StewartModel, poses: np.ndarray) -> float:
    """Worst loop-closure gap (m) over ``poses``: rod tip vs platform anchor, from Pinocchio.

    Builds the configuration of each pose and compares the world positions Pinocchio's
    forward kinematics gives the two points of every 3D constraint.
    """
    import pinocchio as pin

    worst = 0.0
    for pose in np.atleast_2d(poses):
        q = model.configuration(pose)
        pin.forwardKinematics(model.model, model.data, q)
        for cm in model.cms:
            p1 = model.data.oMi[cm.joint1_id].act(cm.joint1_placement).translation
            p2 = model.data.oMi[cm.joint2_id].act(cm.joint2_placement).translation
            worst = max(worst, float(np.linalg.norm(p1 - p2)))
    return worst
