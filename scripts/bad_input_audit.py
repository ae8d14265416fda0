"""Try a catalogue of bad inputs, faults and interruptions; count how each one ends.

Outcome classes (the ones issue 12 counted):

* ``clear``: refused with the project's own error (API) or a non-zero exit with a short
  message and no traceback (command line) that names what is wrong (a keyword of the case);
* ``misleading``: refused in one line, but the message does not name what is wrong;
* ``traceback``: another exception escaped (API) or a traceback was printed (command);
* ``silent``: accepted — a result came back (NaN, inf or nonsense) or the command exited 0;
* ``hang``: still working after the time limit (``--timeout-s``);
* ``loss``: a fault left an earlier complete output damaged, or a half-written one where a
  later command or a person trusts it.

Command-line cases run in-process through ``stewart_pin.cli.main`` (stderr captured, a
SIGALRM for the time limit); fault cases run as subprocesses that kill themselves inside a
chosen write (found by name in ``open``/``os.open``), fill the disk (an injected ENOSPC) or
run twice at once. The faults are injected through the standard library only, so the same
script audits any version of the package::

    PYTHONPATH=. python scripts/bad_input_audit.py --json out/audit.json
    PYTHONPATH=/path/to/old/checkout python scripts/bad_input_audit.py   # a baseline

Prints a table per area and the totals.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import io
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from collections import Counter, defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

TINY = [
    "--case", "2", "--episode-steps", "10", "--duration-s", "6.0", "--eval-every", "2",
    "--ddpg.hidden-sizes", "16", "16", "--ddpg.batch-size", "8", "--ddpg.learning-starts", "8",
    "--quiet",
]  # fmt: skip
SIM = ["--case", "1", "--duration-s", "5.1", "--no-progress", "--no-plots"]
MAY_BE_NEGATIVE = {"cavitation_pressure_pa", "delta_l_offset_m"}
MAY_BE_INFINITE = {"actor_grad_clip", "critic_grad_clip"}  # inf: no clipping (documented)
BAD_NUMBERS = {"nan": "nan", "inf": "inf", "negative": "-1", "zero": "0"}


class Hang(BaseException):
    pass


@dataclass
class Case:
    area: str
    name: str
    run: Callable[[], object] | list[str]
    keywords: tuple[str, ...] = ()
    outcome: str = ""
    detail: str = ""


@dataclass
class Audit:
    timeout_s: float
    work: Path
    cases: list[Case] = field(default_factory=list)

    def add(self, area, name, run, *keywords):
        self.cases.append(Case(area, name, run, tuple(k.lower() for k in keywords)))


# ------------------------------------------------------------------ judging
def _project_errors():
    from rl.checkpoint import CheckpointError
    from stewart_pin.kinematics import KinematicsError, StrokeError
    from stewart_pin.model import ModelError
    from stewart_pin.params import ParameterError
    from stewart_pin.simulator import SimulationError
    from stewart_pin.trajectories import TrajectoryError

    errors = [CheckpointError, KinematicsError, StrokeError, ModelError, ParameterError]
    errors += [SimulationError, TrajectoryError]
    with contextlib.suppress(ImportError):
        from stewart_pin.recording import RecordingError

        errors.append(RecordingError)
    with contextlib.suppress(ImportError):
        from viz.server import ViewerError

        errors.append(ViewerError)
    with contextlib.suppress(ImportError):
        from rl.experiment import SpecError

        errors.append(SpecError)
    return tuple(errors)


def _nonsense(value) -> bool:
    """Whether a returned value holds NaN or inf anywhere."""
    if isinstance(value, float):
        return not math.isfinite(value)
    if isinstance(value, np.ndarray) and value.dtype.kind == "f":
        return not np.all(np.isfinite(value))
    if isinstance(value, tuple | list):
        return any(_nonsense(v) for v in value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return any(_nonsense(getattr(value, f.name)) for f in dataclasses.fields(value))
    return False


def _alarm(seconds: float):
    def handler(signum, frame):
        raise Hang

    signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, seconds)


def judge(case: Case, timeout_s: float, errors: tuple) -> None:
    if isinstance(case.run, list):
        from stewart_pin import cli

        err = io.StringIO()
        code = None
        try:
            _alarm(timeout_s)
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                try:
                    code = cli.main(case.run)
                except SystemExit as exc:  # argument parsers
                    code = exc.code if isinstance(exc.code, int) else 2
        except Hang:
            case.outcome = "hang"
            return
        except BaseException as exc:  # noqa: BLE001 - an escaped exception is a traceback
            case.outcome, case.detail = "traceback", f"{type(exc).__name__}: {exc}"[:200]
            return
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
        text = err.getvalue()
        lines = [ln for ln in text.strip().splitlines() if ln.strip()]
        case.detail = (lines[-1] if lines else "")[:200]
        if "Traceback (most recent call last)" in text:
            case.outcome = "traceback"
        elif code == 0:
            case.outcome = "silent"
        elif not case.keywords or any(k in text.lower() for k in case.keywords):
            case.outcome = "clear"
        else:
            case.outcome = "misleading"
        return
    try:
        _alarm(timeout_s)
        value = case.run()
    except Hang:
        case.outcome = "hang"
        return
    except errors as exc:
        msg = str(exc).lower()
        ok = not case.keywords or any(k in msg for k in case.keywords)
        case.outcome, case.detail = ("clear" if ok else "misleading"), str(exc)[:200]
        return
    except Exception as exc:  # noqa: BLE001
        case.outcome, case.detail = "traceback", f"{type(exc).__name__}: {exc}"[:200]
        return
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
    case.outcome = "silent"
    case.detail = "returned NaN/inf" if _nonsense(value) else "accepted"


# ------------------------------------------------------------------ the catalogue
def parameter_cases(audit: Audit) -> None:
    from rl.ddpg import DDPGConfig
    from rl.env import GainBox, ObservationScales, RewardConfig
    from rl.noise import OUNoiseConfig
    from stewart_pin.hydraulics import ActuatorParams
    from stewart_pin.params import Geometry, Inertia
    from stewart_pin.simulator import SimulatorConfig

    classes = [Geometry, Inertia, ActuatorParams, SimulatorConfig, GainBox, RewardConfig]
    classes += [ObservationScales, DDPGConfig, OUNoiseConfig]
    for cls in classes:
        for f in dataclasses.fields(cls):
            default = getattr(cls(), f.name)
            if isinstance(default, bool) or not isinstance(default, int | float | tuple):
                bads = {"number-for-" + type(default).__name__: 3.5}
                if default is not None:  # None where None is the default is valid
                    bads["None"] = None
            elif isinstance(default, tuple):
                bads = {"nan-element": (float("nan"),) * len(default)}
                bads["one-more"] = (*default, 1.0)
                bads["string"] = "1"
                bads["huge"] = (1e200,) * len(default)
            else:
                bads = {"nan": float("nan"), "inf": float("inf"), "bool": True, "string": "1"}
                bads["None"] = None
                bads["huge"] = 1e200
                if f.name not in MAY_BE_NEGATIVE:
                    bads["negative"] = -abs(default) - 1.0
                if f.name in MAY_BE_INFINITE:
                    del bads["inf"], bads["huge"]
            if f.name == "initial_action":
                bads.pop("None", None)
            for label, value in bads.items():

                def build(cls=cls, name=f.name, value=value):
                    return cls(**{name: value})

                audit.add("parameters", f"{cls.__name__}.{f.name}={label}", build, f.name)


def api_cases(audit: Audit) -> None:
    from stewart_pin import kinematics as kin
    from stewart_pin.params import Geometry
    from stewart_pin.trajectories import Chirp, Sine, Trajectory, paper_case, trajectory_from_dict

    poses = {
        "1e200": [1e200, 0, 1, 0, 0, 0],
        "nan": [float("nan")] * 6,
        "five values": [0.0] * 5,
        "string": "pose",
        "None": None,
        "(2,3)": np.zeros((2, 3)),
    }
    for label, pose in poses.items():
        audit.add(
            "kinematics",
            f"inverse_kinematics({label})",
            lambda p=pose: kin.inverse_kinematics(p),
            "pose",
        )
        audit.add(
            "kinematics", f"leg_jacobian({label})", lambda p=pose: kin.leg_jacobian(p), "pose"
        )
    below = [0.0, 0.0, -1.0, 0.0, 0.0, 0.0]

    def fk_mirror():
        res = kin.forward_kinematics(np.full(6, 0.15), initial_pose=below)
        if res.pose[2] < 0:
            return float("nan")  # the mirror pose under the base, reported as success
        return res

    audit.add(
        "kinematics", "forward_kinematics from below the base", fk_mirror, "initial_pose", "mirror"
    )
    for label, dl in {
        "nan": [float("nan")] * 6,
        "-5 m": [-5.0] * 6,
        "(2,6)": np.zeros((2, 6)),
        "text": "x",
    }.items():
        audit.add(
            "kinematics",
            f"forward_kinematics({label})",
            lambda d=dl: kin.forward_kinematics(d),
            "delta_l",
            "pose",
            "leg",
        )
    audit.add(
        "kinematics",
        "forward_kinematics(tol_m=nan)",
        lambda: kin.forward_kinematics(np.zeros(6), tol_m=float("nan")),
        "tol_m",
    )

    traj_bad = {
        "list": [1, 2],
        "no duration": {"components": []},
        "duration string": {"duration_s": "20"},
        "duration bool": {"duration_s": True},
        "unknown key": {"duration_s": 20, "durration": 3},
        "component not dict": {"duration_s": 20, "components": [3]},
        "component type list": {"duration_s": 20, "components": [{"type": ["Sine"]}]},
        "amplitude 1e200": {
            "duration_s": 20,
            "components": [{"type": "Sine", "amplitude": [1e200] * 6, "frequency_rad_s": [1] * 6}],
        },
        "frequency inf": {
            "duration_s": 20,
            "components": [
                {"type": "Sine", "amplitude": [0.01] * 6, "frequency_rad_s": [float("inf")] * 6}
            ],
        },
        "amplitude text": {
            "duration_s": 20,
            "components": [{"type": "Sine", "amplitude": "big", "frequency_rad_s": [1] * 6}],
        },
        "chirp sweep nan": {
            "duration_s": 20,
            "components": [
                {
                    "type": "Chirp",
                    "amplitude": [0.01] * 6,
                    "start_hz": 0.1,
                    "end_hz": 1.0,
                    "sweep_s": float("nan"),
                }
            ],
        },
        "geometry list": {"duration_s": 20, "geometry": [1]},
        "rise after start": {"duration_s": 20, "rise_s": 6.0},
    }
    for label, d in traj_bad.items():
        keys = re.findall(r"[a-z_]+", label)

        def build(d=d):
            t = trajectory_from_dict(d)
            return t.pose(np.linspace(0, t.duration_s, 11))

        audit.add(
            "trajectories",
            f"trajectory_from_dict({label})",
            build,
            "trajectory",
            "duration",
            "component",
            "geometry",
            "sine",
            "chirp",
            "rise",
            *keys,
        )
    audit.add("trajectories", "paper_case(True)", lambda: paper_case(True), "case")
    audit.add("trajectories", "paper_case([1])", lambda: paper_case([1]), "case")
    audit.add(
        "trajectories",
        "Sine frequency 1e300",
        lambda: Trajectory((Sine([0.01] * 6, [1e300] * 6),)).pose(np.linspace(5, 20, 5)),
        "frequency",
    )
    audit.add(
        "trajectories",
        "Chirp end_hz string",
        lambda: Chirp([0.01] * 6, 0.1, "2", 5.0),
        "end_hz",
        "chirp",
    )
    audit.add(
        "trajectories",
        "Trajectory(geometry=dict)",
        lambda: Trajectory(geometry={"stroke_m": 1}),
        "geometry",
    )

    from stewart_pin.simulator import Simulator

    sim = Simulator(paper_case(2, duration_s=6.0))
    for label, gain in {
        "nan": float("nan"),
        "-1": -1.0,
        "1e300": 1e300,
        "text": "x",
        "three": [1, 2, 3],
    }.items():

        def step(g=gain):
            sim.reset()
            sim.step(g, 0.1, 0.1)
            return sim.state

        audit.add("simulator", f"Simulator.step(kp={label})", step, "gain", "kp")
    audit.add(
        "simulator", "Simulator(trajectory=None-like)", lambda: Simulator("case 2"), "trajectory"
    )

    def run_non_whole():
        s = Simulator(paper_case(1, duration_s=5.53))
        s.run(8000.0, 0.1, 0.1)

    audit.add(
        "simulator", "Simulator.run(duration not whole steps)", run_non_whole, "duration", "whole"
    )

    _ = Geometry
    recording_cases(audit)
    env_cases(audit)


def recording_cases(audit: Audit) -> None:
    from stewart_pin.recording import SIGNALS, Recording
    from stewart_pin.simulator import Simulator
    from stewart_pin.trajectories import paper_case

    sim = Simulator(paper_case(1, duration_s=0.1), record=True)
    sim.run(8000.0, 0.1, 0.1)
    rec = sim.recording()
    base = {n: getattr(rec, n) for n in SIGNALS}
    folder = audit.work / "recordings"
    folder.mkdir(parents=True, exist_ok=True)

    good_config = json.dumps(rec.config)

    def write(name, arrays, config=None, raw=None):
        config = good_config if config is None else config
        path = folder / f"{name}.npz"
        if raw is not None:
            path.write_bytes(raw)
        else:
            np.savez(path, config_json=np.array(config), **arrays)
        return path

    variants = {
        "reversed time": {**base, "t_s": base["t_s"][::-1].copy()},
        "wrong shape": {**base, "error_m": base["error_m"][:, :5]},
        "short signal": {**base, "pose": base["pose"][:-2]},
        "NaN errors": {**base, "error_m": base["error_m"] * np.nan},
        "missing signal": {k: v for k, v in base.items() if k != "p_a_pa"},
    }
    for label, arrays in variants.items():
        p = write(label.replace(" ", "_"), arrays)
        audit.add(
            "recording",
            f"Recording.load({label})",
            lambda p=p: Recording.load(p).metrics(0.0),
            "t_s",
            "shape",
            "finite",
            "missing",
            "error_m",
            "pose",
        )
    p = write("garbage", None, raw=b"not a zip file")
    audit.add(
        "recording",
        "Recording.load(garbage bytes)",
        lambda: Recording.load(p),
        str(p).lower(),
        "recording",
    )
    p2 = write("bad_config", base, config="{not json")
    audit.add(
        "recording",
        "Recording.load(bad config JSON)",
        lambda: Recording.load(p2),
        "bad_config",
        "recording",
    )
    audit.add(
        "recording",
        "Recording.load(missing file)",
        lambda: Recording.load(folder / "nope.npz"),
        "nope",
    )


def env_cases(audit: Audit) -> None:
    from rl.env import StewartPIDEnv

    kwargs = {
        "agent_start_s=4.01": {"agent_start_s": 4.01},
        "duration_s=6.01": {"duration_s": 6.01},
        "agent_start_s=nan": {"agent_start_s": float("nan")},
        "reward=list": {"reward": [1]},
        "reward unknown key": {"reward": {"k_e": 1.0}},
        "obs_scales unknown key": {"obs_scales": {"scale": 1.0}},
        "gain_box kp reversed": {"gain_box": {"kp": (9.0, 1.0)}},
        "stroke_limits 3 values": {"stroke_limits_m": (0, 0.1, 0.3)},
        "warmup_gains text": {"warmup_gains": ("a", "b", "c")},
        "case=3": {"case": 3},
        "case=True": {"case": True},
        "error_weights 1e200": {"reward": {"error_weights": (1e200,) * 6}},
        "error_scale inf": {"obs_scales": {"error_scale_m": float("inf")}},
        "delta_l_offset nan": {"obs_scales": {"delta_l_offset_m": float("nan")}},
    }
    for label, kw in kwargs.items():
        keys = [re.split(r"[ =]", label)[0]]

        def build(kw=kw):
            env = StewartPIDEnv(**kw)
            obs, _ = env.reset()
            obs, r, *_ = env.step(np.zeros(18, np.float32))
            return obs, r

        audit.add("env", f"StewartPIDEnv({label})", build, *keys, "case", "k_e", "scale", "kp")
    env = StewartPIDEnv(case=2, duration_s=6.0)
    env.reset()
    for label, action in {
        "nan": [float("nan")] * 18,
        "1.5": [1.5] * 18,
        "(6,)": [0.0] * 6,
        "text": "go",
        "None": None,
    }.items():
        audit.add("env", f"env.step({label})", lambda a=action: env.step(a), "action")


def checkpoint_cases(audit: Audit) -> None:
    from rl.checkpoint import load, save
    from rl.compare import load_policy_env

    shipped = Path(__file__).resolve().parents[1] / "rl" / "policies" / "case2" / "policy.pt"
    folder = audit.work / "checkpoints"
    folder.mkdir(parents=True, exist_ok=True)
    good = load(shipped)

    def variant(name, payload=None, raw=None):
        path = folder / f"{name}.pt"
        if raw is not None:
            path.write_bytes(raw)
        else:
            save(path, payload)
        return path

    def mutate(fn):
        import copy

        p = copy.deepcopy(good)
        fn(p)
        return p

    cases = {
        "random bytes": variant("random", raw=os.urandom(300)),
        "truncated": variant("truncated", raw=shipped.read_bytes()[:5000]),
        "a list": variant("list", [1, 2, 3]),
        "missing agent": variant("noagent", mutate(lambda p: p.pop("agent"))),
        "unknown env_kwargs key": variant(
            "envkey", mutate(lambda p: p["extra"]["env_kwargs"].update(bogus=1))
        ),
        "duration_s 1e6": variant(
            "long", mutate(lambda p: p["extra"]["env_kwargs"].update(duration_s=1e6))
        ),
        "hidden_sizes mismatch": variant(
            "sizes", mutate(lambda p: p["config"].update(hidden_sizes=[64, 64]))
        ),
        "config list": variant("cfglist", mutate(lambda p: p.update(config=[1]))),
        "counters missing": variant("counters", mutate(lambda p: p["agent"].pop("counters"))),
        "unknown config key": variant("cfgkey", mutate(lambda p: p["config"].update(bogus=1))),
        "buffer 1e12": variant("buffer", mutate(lambda p: p["config"].update(buffer_size=10**12))),
    }
    for label, path in cases.items():
        audit.add(
            "checkpoint",
            f"load_policy_env({label})",
            lambda p=path: load_policy_env(p),
            str(path).lower(),
            "checkpoint",
        )


def cli_cases(audit: Audit) -> None:
    w = audit.work / "cli"
    w.mkdir(parents=True, exist_ok=True)
    blocker = w / "a_file"
    blocker.write_text("x")
    under = str(blocker / "out")
    # ---- input files
    files = {
        "missing": w / "missing.json",
        "dir": w,
        "invalid": w / "invalid.json",
        "list": w / "list.json",
        "unknown_section": w / "unknown.json",
        "bad_field": w / "badfield.json",
        "bool_field": w / "boolfield.json",
        "string_field": w / "strfield.json",
        "flat": w / "flat.json",
        "substep": w / "substep.json",
        "record": w / "record.json",
    }
    files["invalid"].write_text("{not json")
    files["list"].write_text("[1, 2]")
    files["unknown_section"].write_text(json.dumps({"actuators": {}}))
    files["bad_field"].write_text(json.dumps({"actuator": {"supply_pressure_pa": -1}}))
    files["bool_field"].write_text(json.dumps({"geometry": {"stroke_m": True}}))
    files["string_field"].write_text(json.dumps({"inertia": {"platform_mass_kg": "1000"}}))
    files["flat"].write_text(json.dumps({"geometry": {"initial_height_m": 0.01}}))
    files["substep"].write_text(json.dumps({"simulator": {"substep_s": 1e-9}}))
    files["record"].write_text(
        json.dumps({"simulator": {"substep_s": 1e-6, "record_period_s": 1e-6}})
    )
    keys = {"missing": "missing", "dir": "director", "invalid": "invalid", "list": "object",
            "unknown_section": "actuators", "bad_field": "supply_pressure_pa", "bool_field": "stroke_m",
            "string_field": "platform_mass_kg", "flat": "pressure", "substep": "substep", "record": "record"}  # fmt: skip
    for label, path in files.items():
        audit.add(
            "simulate",
            f"--params {label}",
            ["simulate", *SIM, "--params", str(path), "--out", str(w / "o")],
            keys[label],
            str(path).lower(),
        )
    trajs = {
        "missing": (None, "missing"),
        "invalid": ("{", "valid json"),
        "unknown type": (json.dumps({"duration_s": 6, "components": [{"type": "Step"}]}), "step"),
        "amplitude 1e200": (
            json.dumps(
                {
                    "duration_s": 6,
                    "components": [
                        {"type": "Sine", "amplitude": [1e200] * 6, "frequency_rad_s": [1] * 6}
                    ],
                }
            ),
            "amplitude",
        ),
        "duration string": (json.dumps({"duration_s": "6"}), "duration_s"),
        "list": ("[]", "object"),
    }
    for label, (text, key) in trajs.items():
        path = w / f"traj_{label.replace(' ', '_')}.json"
        if text is not None:
            path.write_text(text)
        audit.add(
            "simulate",
            f"--trajectory {label}",
            ["simulate", *SIM, "--trajectory", str(path), "--out", str(w / "o")],
            key,
            str(path).lower(),
        )
    for label, value in {
        **BAD_NUMBERS,
        "before start": "4",
        "not whole": "5.53",
        "1e9": "1e9",
    }.items():
        audit.add(
            "simulate",
            f"--duration-s {label}",
            [
                "simulate",
                *SIM[:2],
                "--no-progress",
                "--no-plots",
                "--duration-s",
                value,
                "--out",
                str(w / "o"),
            ],
            "duration",
        )
    for label, value in {
        "nan": ["nan"],
        "negative": ["-1"],
        "1e300": ["1e300"],
        "two values": ["1", "2"],
    }.items():
        audit.add(
            "simulate",
            f"--kp {label}",
            ["simulate", *SIM, "--kp", *value, "--out", str(w / "o")],
            "kp",
        )
    audit.add(
        "simulate", "--case 3", ["simulate", *SIM[2:], "--case", "3", "--out", str(w / "o")], "case"
    )
    audit.add("simulate", "--out is a file", ["simulate", *SIM, "--out", str(blocker)], "a_file")
    audit.add("simulate", "--out under a file", ["simulate", *SIM, "--out", under], "a_file")
    foreign = w / "foreign"
    foreign.mkdir(exist_ok=True)
    (foreign / "thesis.tex").write_text("precious")
    audit.add(
        "simulate",
        "--out holds someone's files",
        ["simulate", *SIM, "--out", str(foreign)],
        "thesis",
    )
    # ---- report and urdf
    for label, value in {**BAD_NUMBERS, "1e-7": "1e-7"}.items():
        audit.add(
            "report",
            f"--sample-period-s {label}",
            ["report", "--sample-period-s", value, "--out", str(w / "r")],
            "sample",
        )
    for label, value in {"1e5": "1e5", "4": "4", "nan": "nan"}.items():
        audit.add(
            "report",
            f"--duration-s {label}",
            ["report", "--duration-s", value, "--out", str(w / "r")],
            "duration",
            "sample",
        )
    audit.add("report", "--out under a file", ["report", "--out", under], "a_file")
    audit.add("urdf", "--out is a directory", ["urdf", "--out", str(w)], "director")
    audit.add("urdf", "--out under a file", ["urdf", "--out", under + "/x.urdf"], "a_file")
    audit.add(
        "urdf",
        "--check a missing file",
        ["urdf", "--out", str(w / "none.urdf"), "--check"],
        "not exist",
        "none.urdf",
    )
    # ---- train
    run = str(w / "train")
    bad_train = {
        "--case 3": (["--case", "3"], "case"),
        "--episodes -1": (["--episodes", "-1"], "episodes"),
        "--episode-steps 0": (["--episode-steps", "0"], "episode-steps"),
        "--agent-start-s 4.01": (["--agent-start-s", "4.01"], "agent_start_s"),
        "--agent-start-s 30": (["--agent-start-s", "30"], "agent_start_s"),
        "--agent-start-s nan": (["--agent-start-s", "nan"], "agent_start_s", "agent-start-s"),
        "--duration-s 6.01": (["--duration-s", "6.01"], "duration"),
        "--duration-s nan": (["--duration-s", "nan"], "duration"),
        "--error-scale-m inf": (["--error-scale-m", "inf"], "error-scale", "error_scale"),
        "--error-scale-m 0": (["--error-scale-m", "0"], "error-scale"),
        "--ddpg.hidden-sizes 0": (["--ddpg.hidden-sizes", "0"], "hidden_sizes"),
        "--ddpg.batch-size 0": (["--ddpg.batch-size", "0"], "batch_size"),
        "--ddpg.gamma 2": (["--ddpg.gamma", "2"], "gamma"),
        "--ddpg.actor-lr nan": (["--ddpg.actor-lr", "nan"], "actor_lr"),
        "--ddpg.buffer-size 10**10": (["--ddpg.buffer-size", str(10**10)], "buffer_size"),
        "--reward.k-e-below nan": (["--reward.k-e-below", "nan"], "k_e_below"),
        "--reward.e-threshold-m2 -1": (["--reward.e-threshold-m2", "-1"], "e_threshold"),
    }
    for label, (extra, *key) in bad_train.items():
        audit.add(
            "train",
            label,
            ["train", *TINY, "--episodes", "1", "--run-dir", run + label.replace(" ", "_"), *extra],
            *key,
        )
    audit.add(
        "train",
        "--run-dir is a file",
        ["train", *TINY, "--episodes", "1", "--run-dir", str(blocker)],
        "a_file",
    )
    audit.add(
        "train",
        "--policy-out under a file",
        ["train", *TINY, "--episodes", "1", "--run-dir", run + "_po", "--policy-out", under],
        "a_file",
    )
    shipped = Path(__file__).resolve().parents[1] / "rl" / "policies" / "case2" / "policy.pt"
    pol_run = w / "policy_as_resume"
    pol_run.mkdir(exist_ok=True)
    shutil.copy2(shipped, pol_run / "checkpoint.pt")
    audit.add(
        "train",
        "a policy.pt as the checkpoint",
        ["train", *TINY, "--episodes", "1", "--run-dir", str(pol_run)],
        "policy file",
        "not a checkpoint",
        "hidden_sizes",
        "differ",
    )
    corrupt = w / "corrupt_run"
    corrupt.mkdir(exist_ok=True)
    (corrupt / "checkpoint.pt").write_bytes(b"garbage")
    audit.add(
        "train",
        "a corrupt checkpoint",
        ["train", *TINY, "--episodes", "1", "--run-dir", str(corrupt)],
        "checkpoint",
    )
    # ---- evaluate and compare
    ck = audit.work / "checkpoints"
    for name in ("random", "list", "envkey", "long", "sizes", "missing"):
        path = ck / f"{name}.pt"
        audit.add(
            "evaluate",
            f"--checkpoint {name}",
            ["evaluate", "--checkpoint", str(path), "--out", str(w / "e")],
            str(path).lower(),
            "policy",
        )
        audit.add(
            "compare",
            f"--policy {name}",
            ["compare", "--case", "2", "--policy", str(path), "--out", str(w / "c")],
            str(path).lower(),
            "policy",
        )
    audit.add("evaluate", "--case 3", ["evaluate", "--case", "3", "--out", str(w / "e")], "case")
    audit.add("evaluate", "--out under a file", ["evaluate", "--out", under], "a_file")
    audit.add("compare", "--case 3", ["compare", "--case", "3", "--out", str(w / "c")], "case")
    audit.add("compare", "--out under a file", ["compare", "--out", under], "a_file")
    garbage_log = w / "log.csv"
    garbage_log.write_text("a,b\n1,2\n")
    audit.add(
        "compare",
        "--training-log garbage",
        ["compare", "--training-log", str(garbage_log), "--out", str(w / "c")],
        "log.csv",
    )
    audit.add(
        "compare",
        "--training-log a directory",
        ["compare", "--training-log", str(w), "--out", str(w / "c")],
        "training log",
        "director",
    )
    audit.add(
        "compare",
        "--steady-from-s nan",
        ["compare", "--steady-from-s", "nan", "--out", str(w / "c")],
        "steady",
    )
    audit.add(
        "compare",
        "--search.kp-points 0",
        ["compare", "--search.kp-points", "0", "--out", str(w / "c")],
        "kp-points",
        "kp_points",
    )
    # ---- view
    rec_dir = audit.work / "sim_run"
    view_bad = {
        "--fps 1e9": (
            ["--run", str(rec_dir), "--fps", "1e9", "--export", str(w / "v.html")],
            "fps",
        ),
        "--fps inf": (
            ["--run", str(rec_dir), "--fps", "inf", "--export", str(w / "v.html")],
            "fps",
        ),
        "--fps 0": (["--fps", "0", "--export", str(w / "v.html")], "fps"),
        "--speed nan": (["--speed", "nan", "--export", str(w / "v.html")], "speed"),
        "--pose 1e200": (
            ["--pose", "1e200", "0", "1", "0", "0", "0", "--export", str(w / "v.html")],
            "pose",
        ),
        "--pose out of stroke": (
            ["--pose", "0", "0", "2", "0", "0", "0", "--export", str(w / "v.html")],
            "pose",
            "stroke",
        ),
        "--run missing": (["--run", str(w / "none"), "--export", str(w / "v.html")], "none"),
        "--run garbage": (["--run", str(garbage_log), "--export", str(w / "v.html")], "log.csv"),
        "--geometry invalid": (
            ["--geometry", str(files["invalid"]), "--export", str(w / "v.html")],
            "invalid.json",
        ),
        "--geometry bool": (
            ["--geometry", str(files["bool_field"]), "--export", str(w / "v.html")],
            "stroke_m",
        ),
        "--export a directory": (["--export", str(w)], "director"),
        "--export under a file": (["--export", under + "/v.html"], "a_file"),
        "--port 70000": (["--port", "70000", "--serve-s", "0"], "port"),
        "--color-scale 0": (["--color-scale", "0", "--export", str(w / "v.html")], "color-scale"),
    }
    for label, (extra, *key) in view_bad.items():
        audit.add("view", label, ["view", *extra], *key)


# ------------------------------------------------------------------ budgets and checks
def bounds_cases(audit: Audit) -> None:
    """Budgets bounded before work starts and the validation of the remaining fields and
    APIs: sweeps, searches, bootstrap reps, vector env sizes, Ray addresses, Gymnasium
    kwargs, kinematics arguments, recordings, physical plausibility, controller params,
    checkpoints."""
    import copy

    import gymnasium as gym

    import rl  # noqa: F401  (registers the env)
    from rl.checkpoint import load, save
    from rl.compare import load_policy_env
    from rl.experiment import spec_from_dict
    from rl.search import SearchConfig
    from stewart_pin import kinematics as kin
    from stewart_pin.controllers import controller_from_dict
    from stewart_pin.hydraulics import ActuatorParams
    from stewart_pin.params import Geometry, Inertia
    from stewart_pin.recording import Recording
    from stewart_pin.simulator import Simulator
    from stewart_pin.trajectories import paper_case

    w = audit.work / "bounds"
    w.mkdir(parents=True, exist_ok=True)
    # ---- Gymnasium
    for label, n in {"10**7": 10**7, "None": None, "1.5": 1.5, "'2'": "2"}.items():
        audit.add(
            "budgets",
            f"make_vec(num_envs={label})",
            lambda n=n: gym.make_vec("StewartPID-v0", num_envs=n, vectorization_mode="vector_entry_point"),
            "num_envs",
        )  # fmt: skip
    for mode in (5, "ansi"):
        audit.add("checks", f"gym.make(render_mode={mode!r})",
                  lambda m=mode: gym.make("StewartPID-v0", render_mode=m), "render_mode")  # fmt: skip
    env = gym.make("StewartPID-v0", case=2, duration_s=6.0).unwrapped
    env.reset(seed=0)
    audit.add("checks", "env.step(complex action)",
              lambda: env.step(np.zeros(18) + 0.1j), "complex", "real")  # fmt: skip
    # ---- kinematics
    audit.add("checks", "inverse_kinematics(geometry='table1')",
              lambda: kin.inverse_kinematics(np.zeros(6), geometry="table1"), "geometry")  # fmt: skip
    for label, it in {"'x'": "x", "2.5": 2.5, "1e9": 10**9}.items():
        audit.add("checks", f"forward_kinematics(max_iterations={label})",
                  lambda it=it: kin.forward_kinematics(np.zeros(6), max_iterations=it),
                  "max_iterations")  # fmt: skip
    audit.add("checks", "inverse_kinematics(complex pose)",
              lambda: kin.inverse_kinematics(np.array([0, 0, 1.0, 0, 0, 0]) + 1e-3j), "real")  # fmt: skip
    # ---- recordings
    npy = w / "run.npy"
    np.save(npy, np.zeros(3))
    audit.add("checks", "Recording.load(a .npy)", lambda: Recording.load(npy), "run.npy")
    # ---- physical plausibility
    plaus = {
        "Geometry(stroke_m=1e6)": (lambda: Geometry(stroke_m=1e6), "stroke_m"),
        "Geometry(stroke_m=1.5) longer than the leg": (lambda: Geometry(stroke_m=1.5), "stroke_m"),
        "Inertia(platform_com_m=(0, 0, 1e9))": (
            lambda: Inertia(platform_com_m=(0.0, 0.0, 1e9)), "platform_com_m"),
        "ActuatorParams(valve_frequency_hz=1e9)": (
            lambda: ActuatorParams(valve_frequency_hz=1e9), "valve_frequency_hz"),
        "Simulator(valve 900 Hz, 1 ms RK4 step)": (
            lambda: Simulator(paper_case(1), actuator=ActuatorParams(valve_frequency_hz=900.0)),
            "valve_frequency_hz"),
        "SearchConfig(kp_points=1e9)": (lambda: SearchConfig(kp_points=10**9), "kp_points"),
        "SearchConfig(kp_points=2.5)": (lambda: SearchConfig(kp_points=2.5), "kp_points"),
    }  # fmt: skip
    for label, (build, key) in plaus.items():
        audit.add("checks", label, build, key)
    # ---- controller params
    for label, data in {"[]": [], "false": False}.items():
        audit.add("checks", f"controller_from_dict('pid+ff', {label})",
                  lambda d=data: controller_from_dict("pid+ff", d), "object")  # fmt: skip
    audit.add("checks", "controller_from_dict('pid', a model)",
              lambda: controller_from_dict("pid", {"actuator": {"bulk_modulus_pa": 1.2e9}}),
              "pid")  # fmt: skip
    # ---- checkpoints
    shipped = Path(__file__).resolve().parents[1] / "rl" / "policies" / "case2" / "policy.pt"
    good = load(shipped)
    nan = copy.deepcopy(good)
    first = next(iter(nan["agent"]["actor"]))
    nan["agent"]["actor"][first] = nan["agent"]["actor"][first] * float("nan")
    save(w / "nan.pt", nan)
    save(w / "nocritic.pt", {**copy.deepcopy(good), "kind": "agent"})
    audit.add(
        "checks", "load_policy_env(NaN weights)", lambda: load_policy_env(w / "nan.pt"), "nan"
    )
    audit.add("checks", "load_policy_env(an 'agent' without a critic)",
              lambda: load_policy_env(w / "nocritic.pt"), "critic")  # fmt: skip
    # ---- sweep specs (checked when loaded, before any run)
    import tomllib

    example = Path(__file__).resolve().parents[1] / "rl" / "experiments" / "example.toml"
    base = tomllib.loads(example.read_text())
    for label, (table, key, value) in {
        "episodes = 'six'": ("train", "episodes", "six"),
        "episodes = 1.5": ("train", "episodes", 1.5),
        "episodes = -5": ("train", "episodes", -5),
        "episodes = 1e9": ("train", "episodes", 10**9),
        "kp_points = 1e9": ("search", "kp_points", 10**9),
    }.items():
        data = copy.deepcopy(base)
        data[table][key] = value
        audit.add("budgets", f"spec [{table}] {label}", lambda d=data: spec_from_dict(d), key)
    # ---- the command line
    spec = w / "spec.toml"
    spec.write_text(example.read_text())
    binary = w / "binary.toml"
    binary.write_bytes(bytes(range(256)))
    blocker = w / "a_file"
    blocker.write_text("x")
    tiny = ["--case", "2", "--episode-steps", "10", "--episodes", "1", "--quiet"]
    run = ["--run-dir", str(w / "run")]
    cli = {
        "train --duration-s 4.5": (["train", *tiny, *run, "--duration-s", "4.5"], "duration"),
        "train --seed -5": (["train", *tiny, *run, "--seed", "-5"], "seed"),
        "train --seed 1e20": (["train", *tiny, *run, "--seed", "1e20"], "seed"),
        "train --seed 10**20": (["train", *tiny, *run, "--seed", str(10**20)], "seed"),
        "train --initial-gains 1e6 0 0": (
            ["train", *tiny, *run, "--initial-gains", "1e6", "0", "0"], "initial-gains"),
        "train --episodes 1e9": (["train", *tiny[:-3], "--episodes", "1000000000", *run], "episodes"),
        "evaluate a NaN policy": (
            ["evaluate", "--checkpoint", str(w / "nan.pt"), "--out", str(w / "e")], "nan"),
        "sweep --num-cpus -1": (["sweep", str(spec), "--num-cpus", "-1", "--out", str(w / "s")],
                                "num-cpus"),
        "sweep --num-cpus 0": (["sweep", str(spec), "--num-cpus", "0", "--out", str(w / "s")],
                               "num-cpus"),
        "sweep --out a file": (["sweep", str(spec), "--out", str(blocker)], "a_file"),
        "sweep a binary spec": (["sweep", str(binary), "--out", str(w / "s")], "binary.toml"),
        "sweep --address 127.0.0.1:1": (
            ["sweep", str(spec), "--address", "127.0.0.1:1", "--out", str(w / "s")], "address"),
        "sweep-report --reps 0": (["sweep-report", str(w), "--reps", "0"], "reps"),
        "sweep-report --reps 1e9": (["sweep-report", str(w), "--reps", "1000000000"], "reps"),
    }  # fmt: skip
    import torch

    if not torch.cuda.is_available():
        cli["train --ddpg.device cuda (no CUDA)"] = (
            ["train", *tiny, *run, "--ddpg.device", "cuda"], "cuda")  # fmt: skip
    for label, (content, key) in {
        "[]": ("[]", "object"),
        "false": ("false", "object"),
        "a model for pid": ('{"actuator": {"bulk_modulus_pa": 1.2e9}}', "pid"),
    }.items():
        path = w / f"controller_{len(cli)}.json"
        path.write_text(content)
        cli[f"simulate --controller-params {label}"] = (
            ["simulate", *SIM, "--controller-params", str(path), "--out", str(w / "o")], key)  # fmt: skip
    for label, (argv, key) in cli.items():
        budget = label.startswith(("sweep-report", "sweep --num-cpus", "sweep --address")) or (
            "1e9" in label
        )
        audit.add("budgets" if budget else "checks", label, argv, key)


def interruption_cases(audit: Audit) -> list[Case]:
    """Ctrl-C in set-up, and the viewer's server: gone with its parent (SIGKILL, SIGTERM),
    its command port on the loopback for a public --host. A server left running is
    counted as a hang; an exposed command port as silent."""
    results = []
    env = {**os.environ, "PYTHONPATH": os.environ.get("PYTHONPATH", "")}
    # SIGINT inside the set-up of train (its imports, env and PID baseline, before episode 1)
    run = audit.work / "interrupt_setup"
    argv = [sys.executable, "-m", "stewart_pin", "train", *TINY, "--episodes", "1",
            "--run-dir", str(run)]  # fmt: skip
    proc = subprocess.Popen(
        argv, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=env
    )
    # set-up begins once the run's lock is taken (inside the run or, .NAME.lock, beside it):
    # the imports, the env, the PID baseline, before episode 1
    locks = (run / ".lock", run.parent / f".{run.name}.lock")
    t0 = time.monotonic()
    while (
        not any(p.exists() for p in locks) and proc.poll() is None and time.monotonic() - t0 < 120
    ):
        time.sleep(0.02)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    case = Case("interrupts", "train: SIGINT during set-up", argv)
    try:
        _, err = proc.communicate(timeout=60)
        lines = [ln for ln in err.strip().splitlines() if ln.strip()]
        half = (
            [p.name for p in run.rglob("*") if ".incomplete" in p.name or ".tmp" in p.name]
            if run.exists()
            else []
        )
        if "Traceback" in err:
            case.outcome = "traceback"
        # -2: ended by SIGINT itself, which a shell reports as 130 too (CPython does so at
        # exit when the interrupt landed inside code an extension ran while importing)
        elif proc.returncode in (130, -signal.SIGINT) and len(lines) == 1 and not half:
            case.outcome = "clear"
        else:
            case.outcome = "misleading"
        case.detail = f"exit {proc.returncode}; " + (lines[-1][:150] if lines else "")
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        case.outcome = "hang"
    results.append(case)

    def gone(pid: int, within_s: float = 5.0) -> bool:
        t0 = time.monotonic()
        while time.monotonic() - t0 < within_s:
            try:
                state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
            except (FileNotFoundError, ProcessLookupError):
                return True
            if state in ("Z", "X"):
                return True
            time.sleep(0.05)
        return False

    if not Path("/proc").is_dir():
        return results
    # the server child after a SIGKILL of its parent
    code = (
        "from viz.server import MeshcatServer; import time; s = MeshcatServer(port=0); "
        "s.start(); print(s._proc.pid, flush=True); time.sleep(120)"
    )
    parent = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, env=env
    )
    case = Case("interrupts", "view server: SIGKILL of its parent", ["python", "-c", code])
    try:
        assert parent.stdout is not None
        server = int(parent.stdout.readline())
        parent.kill()
        parent.wait()
        case.outcome = "clear" if gone(server) else "hang"
        case.detail = f"server {server} " + ("gone" if case.outcome == "clear" else "still running")
        if case.outcome == "hang":
            os.kill(server, signal.SIGKILL)
    except (ValueError, OSError) as exc:
        case.outcome, case.detail = "traceback", str(exc)[:150]
    results.append(case)
    # SIGTERM of view --serve-s 120
    argv = [sys.executable, "-m", "stewart_pin", "view", "--port", "0", "--serve-s", "120"]
    view = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
    )
    case = Case("interrupts", "view --serve-s 120: SIGTERM", argv)
    assert view.stdout is not None
    for line in view.stdout:
        if line.startswith("meshcat viewer:"):
            break
    kids = [int(k) for t in Path(f"/proc/{view.pid}/task").iterdir()
            for k in (t / "children").read_text().split()]  # fmt: skip
    view.send_signal(signal.SIGTERM)
    try:
        view.wait(timeout=15)
        left = [k for k in kids if not gone(k)]
        case.outcome = "clear" if not left else "hang"
        case.detail = f"exit {view.returncode}; servers left: {left}"
        for pid in left:  # the audit leaves no orphan of its own behind
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
    except subprocess.TimeoutExpired:
        view.kill()
        case.outcome = "hang"
    view.communicate()
    results.append(case)
    # a public --host: the web port there, the ZMQ command port on the loopback, a warning
    from viz.server import MeshcatServer

    case = Case("exposure", "MeshcatServer(host='0.0.0.0'): the ZMQ port", ["MeshcatServer"])
    with MeshcatServer(port=0, host="0.0.0.0") as srv:
        assert srv.zmq_url is not None  # a version without zmq_host binds it on the host
        case.outcome = "clear" if srv.zmq_url.startswith("tcp://127.0.0.1:") else "silent"
        case.detail = f"web {srv.web_url}, zmq {srv.zmq_url}"
    results.append(case)
    try:
        from viz.cli import _exposure_warning

        warning = _exposure_warning("0.0.0.0", "127.0.0.1")
    except ImportError:  # a version without the warning
        warning = None
    case = Case("exposure", "view --host 0.0.0.0: a warning", ["view", "--host", "0.0.0.0"])
    case.outcome = "clear" if warning and "\n" not in warning else "silent"
    case.detail = warning or "no warning"
    results.append(case)
    return results


# ------------------------------------------------------------------ faults
_FAULT = textwrap.dedent(
    """
    import builtins, errno, io, os, signal, sys
    target, action = sys.argv[1], sys.argv[2]
    real_open, real_os_open = builtins.open, os.open
    def hit(name, writing):
        if writing and target in os.path.basename(str(name)):
            if action == "ENOSPC":
                raise OSError(errno.ENOSPC, "No space left on device")
            os.kill(os.getpid(), getattr(signal, action))
    def fake_open(file, mode="r", *a, **k):
        f = real_open(file, mode, *a, **k)
        hit(file, any(c in mode for c in "wax+"))
        return f
    def fake_os_open(path, flags, *a, **k):
        fd = real_os_open(path, flags, *a, **k)
        hit(path, flags & (os.O_WRONLY | os.O_RDWR))
        return fd
    builtins.open = io.open = fake_open
    os.open = fake_os_open
    from stewart_pin import cli
    sys.exit(cli.main(sys.argv[3:]))
    """
)


def _snapshot(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def _run_fault(target: str, action: str, argv: list[str], timeout_s: float):
    env = {**os.environ, "PYTHONPATH": os.environ.get("PYTHONPATH", "")}
    return subprocess.run(
        [sys.executable, "-c", _FAULT, target, action, *argv],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        env=env,
    )


def _trusted_files_whole(d: Path) -> bool:
    """Whether every trusted file in run dir ``d`` reads back (JSON, npz, PNG, csv)."""
    from stewart_pin.recording import Recording

    try:
        for p in d.iterdir():
            if p.suffix == ".json":
                json.loads(p.read_text())
            elif p.suffix == ".npz":
                Recording.load(p)
            elif p.suffix == ".png" and not p.read_bytes().endswith(b"IEND\xaeB`\x82"):
                return False
            elif p.suffix == ".csv":
                list(csv.reader(p.open()))
    except Exception:  # noqa: BLE001
        return False
    return True


def _both(a: subprocess.Popen, b: subprocess.Popen, timeout_s: float) -> tuple:
    """Exit codes of two concurrent runs, or None for one that did not end in time."""
    codes = []
    for proc in (a, b):
        try:
            proc.communicate(timeout=timeout_s)
            codes.append(proc.returncode)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            codes.append(None)
    return tuple(codes)


def fault_cases(audit: Audit) -> list[Case]:
    """Faults during simulate and train; 'loss' if an earlier run is damaged."""
    results = []
    timeout_s = max(audit.timeout_s, 300.0)  # faults run whole commands, two at once
    base = audit.work / "sim_run"
    sim_argv = ["simulate", "--case", "1", "--duration-s", "5.1", "--no-progress", "--out"]

    def fault(area, name, target, action, argv, out: Path, previous: dict | None):
        case = Case(area, name, argv)
        try:
            proc = _run_fault(target, action, argv, timeout_s)
        except subprocess.TimeoutExpired:
            case.outcome = "hang"
            results.append(case)
            return case
        now = _snapshot(out) if out.exists() else {}
        damaged = previous is not None and any(
            now.get(k) != v for k, v in previous.items() if k != "run.json"
        )
        mixed = previous is not None and set(now) != set(previous) and now and not damaged
        if damaged or mixed or (out.exists() and not _trusted_files_whole(out)):
            case.outcome = "loss"
        elif "Traceback" in proc.stderr:
            case.outcome = "traceback"
        else:
            case.outcome = "clear"
        case.detail = (
            f"exit {proc.returncode}; " + (proc.stderr.strip().splitlines() or [""])[-1][:150]
        )
        results.append(case)
        return case

    for target, action in [
        ("recording.npz", "SIGKILL"),
        ("metrics.json", "SIGKILL"),
        ("errors.png", "SIGKILL"),
        ("metrics.json", "SIGINT"),
        ("delta_l.png", "SIGINT"),
        ("metrics.json", "ENOSPC"),
        ("recording.npz", "ENOSPC"),
    ]:
        out = audit.work / f"fault_{target}_{action}"
        shutil.rmtree(out, ignore_errors=True)
        shutil.copytree(base, out)
        before = _snapshot(out)
        fault(
            "faults",
            f"simulate: {action} inside {target}",
            target,
            action,
            [*sim_argv, str(out)],
            out,
            before,
        )
    # two runs into one directory at once
    out = audit.work / "fault_concurrent"
    shutil.rmtree(out, ignore_errors=True)
    env = {**os.environ}
    argv = [sys.executable, "-m", "stewart_pin", *sim_argv, str(out), "--no-plots"]
    a = subprocess.Popen(argv, env=env, stderr=subprocess.PIPE, text=True)
    time.sleep(0.5)
    b = subprocess.Popen(argv, env=env, stderr=subprocess.PIPE, text=True)
    ra, rb = _both(a, b, timeout_s)
    case = Case("faults", "simulate: two runs into one --out at once", argv)
    refused = (ra == 0) != (rb == 0)
    case.outcome = "clear" if refused and _trusted_files_whole(out) else "loss"
    case.detail = f"exits {ra}, {rb}"
    results.append(case)
    # train: a kill between the checkpoint and the policies, then resume
    for target in ("policy.pt", "best_policy.pt"):
        run = audit.work / f"fault_train_{target}"
        shutil.rmtree(run, ignore_errors=True)
        targv = ["train", *TINY, "--episodes", "2", "--run-dir", str(run)]
        proc = _run_fault(target, "SIGKILL", targv, timeout_s)
        resumed = subprocess.run(
            [sys.executable, "-m", "stewart_pin", *targv],
            capture_output=True,
            text=True,
            timeout=timeout_s,
        )
        case = Case("faults", f"train: SIGKILL inside {target}, then resume", targv)
        case.outcome = "clear" if _policy_matches_checkpoint(run, target) else "loss"
        case.detail = f"kill exit {proc.returncode}, resume exit {resumed.returncode}"
        results.append(case)
    # two trainings into one run directory
    run = audit.work / "fault_train_concurrent"
    shutil.rmtree(run, ignore_errors=True)
    targv = [
        sys.executable,
        "-m",
        "stewart_pin",
        "train",
        *TINY,
        "--episodes",
        "2",
        "--run-dir",
        str(run),
    ]
    a = subprocess.Popen(targv, stderr=subprocess.PIPE, text=True)
    time.sleep(1.0)
    b = subprocess.Popen(targv, stderr=subprocess.PIPE, text=True)
    ra, rb = _both(a, b, timeout_s)
    case = Case("faults", "train: two runs into one --run-dir at once", targv)
    if None in (ra, rb):
        case.outcome = "hang"
    else:
        case.outcome = "clear" if (ra == 0) != (rb == 0) else "loss"
    case.detail = f"exits {ra}, {rb}"
    results.append(case)
    return results


def _policy_matches_checkpoint(run: Path, target: str) -> bool:
    """After the resume, does the policy file hold the checkpoint's (best) actor?"""
    import torch

    from rl.checkpoint import load

    try:
        ckpt = load(run / "checkpoint.pt")
        if target == "policy.pt":
            want = ckpt["agent"]["actor"]
        else:  # the best evaluation of the log is the one best_policy.pt holds
            with (run / "eval.csv").open() as f:
                rows = list(csv.DictReader(f))
            best = max(rows, key=lambda r: float(r["min_reduction"]))
            extra = load(run / target)["extra"]
            return int(best["episode"]) == int(extra["selected_at_episode"])
        have = load(run / target)["agent"]["actor"]
        return all(torch.equal(want[k], have[k]) for k in want)
    except Exception:  # noqa: BLE001
        return False


# ------------------------------------------------------------------ ownership and trust
_PID_SPEC = """
name = "audit-pid"
cases = [2]
seeds = [0]
controllers = ["pid"]
[train]
duration_s = 6.0
[trajectory_sets.validation]
kind = "sines"
seeds = [1000]
[trajectory_sets.test]
kind = "paper"
[evaluate]
trajectory_sets = ["test"]
plants = []
"""


def _cli(argv: list[str]) -> tuple[int | None, str]:
    """(exit code, stderr) of ``stewart-pin ARGV`` run in-process (None: an exception)."""
    from stewart_pin import cli

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            return cli.main(argv), err.getvalue()
        except SystemExit as exc:
            return (exc.code if isinstance(exc.code, int) else 2), err.getvalue()
        except Exception:  # noqa: BLE001 - an escaped exception is a traceback
            import traceback

            return None, err.getvalue() + traceback.format_exc()


def _entry(path: Path) -> tuple:
    """What stands at ``path``: type, permission bits, contents or link target."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return ("absent",)
    import stat

    if stat.S_ISLNK(st.st_mode):
        return ("link", os.readlink(path))
    if stat.S_ISDIR(st.st_mode):
        return ("dir", stat.S_IMODE(st.st_mode), tuple(sorted(_snapshot(path).items())))
    body = path.read_bytes() if stat.S_ISREG(st.st_mode) else None
    return (stat.S_IFMT(st.st_mode), stat.S_IMODE(st.st_mode), body)


def _owned_case(
    results: list[Case],
    name: str,
    argv: list[str],
    keep: list[Path],
    refused: bool,
    *keywords: str,
    check: Callable[[], bool] | None = None,
) -> None:
    """Run ``argv``; 'loss' if anything in ``keep`` changed (or ``check`` fails), else
    judged as a command-line case (``refused``: it must exit non-zero)."""
    before = [_entry(p) for p in keep]
    code, err = _cli(argv)
    case = Case("ownership", name, argv, tuple(k.lower() for k in keywords))
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    case.detail = f"exit {code}; " + (lines[-1] if lines else "")[:150]
    if [_entry(p) for p in keep] != before or (check is not None and not check()):
        case.outcome = "loss"
    elif code is None or "Traceback (most recent call last)" in err:
        case.outcome = "traceback"
    elif not refused:
        case.outcome = "clear" if code == 0 else "misleading"
    elif code == 0:
        case.outcome = "silent"
    elif len(lines) == 1 and (not keywords or any(k.lower() in err.lower() for k in keywords)):
        case.outcome = "clear"
    else:
        case.outcome = "misleading"
    results.append(case)


def ownership_cases(audit: Audit) -> list[Case]:
    """Outputs onto what the command does not own (special files, symlinks, other commands'
    run directories, a user's notes), two sweeps at once, damaged logs at a resume, and
    edited cache entries and completion markers: 'loss' when something not the command's
    own changed, 'silent' when an edited value was used."""
    import stat

    results: list[Case] = []
    w = audit.work / "own"
    w.mkdir(parents=True, exist_ok=True)
    sim_run = audit.work / "sim_run"
    # ---- special files: a FIFO, and devices of our own (never one under /dev)
    fifo = w / "pipe"
    os.mkfifo(fifo)
    specials = [("a FIFO", fifo)]
    with contextlib.suppress(PermissionError):  # root only
        os.mknod(w / "full", stat.S_IFCHR | 0o666, os.makedev(1, 7))  # a /dev/full of our own
        specials.append(("a character device (like /dev/full)", w / "full"))
    for label, path in specials:
        _owned_case(results, f"urdf --out {label}", ["urdf", "--out", str(path)], [path], True,
                    str(path), "fifo", "device")  # fmt: skip
        _owned_case(results, f"view --export {label}", ["view", "--export", str(path)], [path],
                    True, str(path), "fifo", "device")  # fmt: skip
        _owned_case(results, f"simulate --out {label}", ["simulate", *SIM, "--out", str(path)],
                    [path], True, str(path), "fifo", "device")  # fmt: skip
    # ---- permissions of an existing file
    urdf = w / "robot.urdf"
    urdf.write_text("old")
    urdf.chmod(0o644)
    _owned_case(results, "urdf --out an existing 0644 file keeps 0644", ["urdf", "--out", str(urdf)],
                [], False, check=lambda: stat.S_IMODE(urdf.stat().st_mode) == 0o644)  # fmt: skip
    # ---- another command's run directory
    train_dir = w / "training"
    train_dir.mkdir()
    for n in ("checkpoint.pt", "policy.pt", "best_policy.pt", "progress.csv", "eval.csv"):
        (train_dir / n).write_bytes(b"the training's " + n.encode())
    _owned_case(results, "simulate --out a training's run directory",
                ["simulate", *SIM, "--out", str(train_dir)], [train_dir], True, "train")  # fmt: skip
    _owned_case(results, "evaluate --out a training's run directory",
                ["evaluate", "--out", str(train_dir)], [train_dir], True, "train")  # fmt: skip
    _owned_case(results, "compare --out a training's run directory",
                ["compare", "--case", "2", "--out", str(train_dir)], [train_dir], True, "train")  # fmt: skip
    _owned_case(results, "train --run-dir a simulate run",
                ["train", *TINY, "--episodes", "1", "--run-dir", str(sim_run)], [sim_run], True,
                "simulate")  # fmt: skip
    _owned_case(results, "train --policy-out a simulate run",
                ["train", *TINY, "--episodes", "1", "--run-dir", str(w / "t_po"), "--policy-out",
                 str(sim_run)], [sim_run], True, "simulate")  # fmt: skip
    # ---- a user's notes in a run directory, a symlinked --out
    noted = w / "noted"
    shutil.copytree(sim_run, noted)
    (noted / "notes.txt").write_text("my notes")
    _owned_case(results, "simulate --out a run holding a user's notes.txt",
                ["simulate", *SIM, "--out", str(noted)], [noted / "notes.txt"], False)  # fmt: skip
    linked = w / "linked_run"
    shutil.copytree(sim_run, linked)
    link = w / "latest"
    link.symlink_to(linked)

    def link_kept() -> bool:
        again, _ = _cli(["simulate", *SIM, "--out", str(link)])  # a later run works too
        return again == 0 and link.is_symlink() and not os.path.lexists(w / ".latest.incomplete")

    _owned_case(results, "simulate --out a symlink to an earlier run",
                ["simulate", *SIM, "--out", str(link)], [link], False, check=link_kept)  # fmt: skip
    # ---- damaged training logs at a resume
    run = w / "resume"
    code, _ = _cli(["train", *TINY, "--episodes", "2", "--run-dir", str(run)])
    if code == 0:
        logs = {n: (run / n).read_bytes() for n in ("progress.csv", "eval.csv")}
        for name, text, label in [
            ("progress.csv", "episode,global_st", "progress.csv cut inside its header"),
            ("progress.csv", "%PDF-1.4\ngarbage\n", "garbage progress.csv"),
            ("eval.csv", "\x00\x01\x02\n", "garbage eval.csv"),
        ]:
            (run / name).write_text(text)
            _owned_case(results, f"train resume with {label}",
                        ["train", *TINY, "--episodes", "3", "--run-dir", str(run)],
                        [run / "progress.csv", run / "eval.csv"], True, name)  # fmt: skip
            for n, body in logs.items():
                (run / n).write_bytes(body)
    # ---- the PID-baseline cache: an edited and an implausible entry
    results += _cache_cases(w)
    # ---- two sweeps into one --out at once, a crafted DONE.json
    results += _sweep_cases(w, audit.timeout_s)
    return results


def _cache_cases(w: Path) -> list[Case]:
    import hashlib

    import rl.rollout as rollout
    from rl.env import StewartPIDEnv

    results = []
    cache = w / "cache"
    old = os.environ.get(rollout.BASELINE_CACHE_ENV)
    os.environ[rollout.BASELINE_CACHE_ENV] = str(cache)
    try:

        def env():
            return StewartPIDEnv(case=2, duration_s=6.0, agent_start_s=4.0)

        fresh = rollout.pid_baseline_max_abs_error_m(env(), 5.0)
        (path,) = cache.glob("pid-baseline-*.json")
        good = json.loads(path.read_text())

        def scaled(data):  # x10, the checksum (if any) kept
            return {**data, "max_abs_error_m": [10 * v for v in data["max_abs_error_m"]]}

        def tiny(data):  # 1e-300 with a checksum made to match
            content = {k: v for k, v in data.items() if k != "sha256"}
            content["max_abs_error_m"] = [1e-300] * 6
            text = json.dumps(content, sort_keys=True, separators=(",", ":"))
            return {**content, "sha256": hashlib.sha256(text.encode()).hexdigest()}

        for label, edit in [("max_abs_error_m x10", scaled), ("max_abs_error_m 1e-300", tiny)]:
            path.write_text(json.dumps(edit(good)))
            case = Case("trust", f"STEWART_PIN_CACHE entry with {label}", [])
            with contextlib.redirect_stderr(io.StringIO()) as err:
                try:
                    value = rollout.pid_baseline_max_abs_error_m(env(), 5.0)
                    same = bool(np.array_equal(value, fresh))
                    case.outcome = "clear" if same else "silent"
                    case.detail = err.getvalue().strip()[:150] or f"used {value.tolist()}"
                except Exception as exc:  # noqa: BLE001
                    case.outcome, case.detail = "traceback", f"{type(exc).__name__}: {exc}"[:150]
            results.append(case)
    finally:
        if old is None:
            os.environ.pop(rollout.BASELINE_CACHE_ENV, None)
        else:
            os.environ[rollout.BASELINE_CACHE_ENV] = old
    return results


def _sweep_cases(w: Path, timeout_s: float) -> list[Case]:
    results = []
    spec_path = w / "pid.toml"
    spec_path.write_text(_PID_SPEC)
    out = w / "sweep"
    argv = ["sweep", str(spec_path), "--out", str(out), "--sequential", "--quiet"]
    first = subprocess.Popen([sys.executable, "-m", "stewart_pin", *argv],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    deadline = time.monotonic() + timeout_s
    while not (out / "sweep.jsonl").exists() and first.poll() is None:
        if time.monotonic() > deadline:
            break
        time.sleep(0.05)
    spec_before = (out / "spec.toml").read_bytes() if (out / "spec.toml").exists() else None
    other = w / "other.toml"
    other.write_text(_PID_SPEC.replace('name = "audit-pid"', 'name = "audit-other"'))
    case = Case("ownership", "two sweeps into one --out at once", argv)
    running = first.poll() is None
    code, err = _cli(["sweep", str(other), "--out", str(out), "--sequential", "--quiet"])
    try:
        first.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        first.kill()
        first.communicate()
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    case.detail = f"first exit {first.returncode}, second exit {code}; " + (lines or [""])[-1][:120]
    if not running:
        case.outcome, case.detail = "clear", "the first sweep ended before the second began"
    elif code == 0:
        case.outcome = "loss" if (out / "spec.toml").read_bytes() != spec_before else "silent"
    elif code is None or "Traceback" in err:
        case.outcome = "traceback"
    else:
        case.outcome = "clear" if len(lines) == 1 and "in use" in err else "misleading"
    results.append(case)
    # a crafted DONE.json keeping its digest: never shown as a result
    import tomllib

    from rl.experiment import spec_from_dict
    from rl.sweep import DONE, build_table, run_dir, run_sweep

    spec = spec_from_dict(tomllib.loads(_PID_SPEC), _PID_SPEC)
    case = Case("trust", "sweep DONE.json crafted with its digest kept (PID error 1e-9)", [])
    marker = run_dir(out, "eval/case2/pid/test@nominal") / DONE
    try:
        done = json.loads(marker.read_text())
        true = done["rows"][0]["max_abs_error_m_1"]
        done["rows"][0]["max_abs_error_m_1"] = 1e-9
        marker.write_text(json.dumps(done))
        with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
            run_sweep(spec, out, sequential=True, quiet=True)
        table = build_table(spec, out)
        shown = table["max_abs_error_m_1"].iloc[0] if not table.empty else None
        case.outcome = "clear" if shown == true else "silent"
        case.detail = f"table shows {shown} m (true {true} m)"
    except Exception as exc:  # noqa: BLE001
        case.outcome, case.detail = "traceback", f"{type(exc).__name__}: {exc}"[:150]
    results.append(case)
    return results


# ------------------------------------------------------------------ main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--timeout-s", type=float, default=120.0)
    parser.add_argument("--json", type=Path, default=None, help="write every case's outcome here")
    parser.add_argument("--no-faults", action="store_true", help="skip the subprocess faults")
    parser.add_argument(
        "--skip",
        default=None,
        help="regex of case names not to run (e.g. the huge allocations on an old version)",
    )
    parser.add_argument(
        "--only",
        default=None,
        help="run only these case groups, comma-separated: parameters, api, checkpoints, cli, "
        "faults, ownership, bounds (budgets, checks, interruptions, exposure)",
    )
    args = parser.parse_args(argv)
    args.only = None if args.only is None else set(args.only.split(","))
    import torch

    torch.set_num_threads(1)
    work = Path(tempfile.mkdtemp(prefix="stewart-audit-"))
    cwd = os.getcwd()
    os.chdir(work)  # defaults like out/simulate land here
    try:
        audit = Audit(args.timeout_s, work)
        from stewart_pin import cli

        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            assert (
                cli.main(
                    [
                        "simulate",
                        "--case",
                        "1",
                        "--duration-s",
                        "5.1",
                        "--no-progress",
                        "--out",
                        str(work / "sim_run"),
                    ]
                )
                == 0
            )

        def want(group: str) -> bool:
            return args.only is None or group in args.only

        for group, add in (
            ("parameters", parameter_cases),
            ("api", api_cases),
            ("checkpoints", checkpoint_cases),
            ("cli", cli_cases),
            ("bounds", bounds_cases),
        ):
            if want(group):
                add(audit)
        errors = _project_errors()
        if args.skip:
            skipped = [c.name for c in audit.cases if re.search(args.skip, c.name)]
            audit.cases = [c for c in audit.cases if not re.search(args.skip, c.name)]
            print(f"skipped {len(skipped)} cases: {skipped}")
        t0 = time.perf_counter()
        for case in audit.cases:
            judge(case, args.timeout_s, errors)
        cases = list(audit.cases)
        if not args.no_faults and want("faults"):
            cases += fault_cases(audit)
        if want("ownership"):
            cases += ownership_cases(audit)
        if not args.no_faults and want("bounds"):
            cases += interruption_cases(audit)
        wall = time.perf_counter() - t0
    finally:
        os.chdir(cwd)
    by_area: dict[str, Counter] = defaultdict(Counter)
    for c in cases:
        by_area[c.area][c.outcome] += 1
    classes = ["clear", "misleading", "traceback", "silent", "hang", "loss"]
    print(f"{'area':<14}" + "".join(f"{k:>11}" for k in classes) + f"{'total':>8}")
    total = Counter()
    for area, counts in by_area.items():
        total.update(counts)
        print(
            f"{area:<14}"
            + "".join(f"{counts[k]:>11}" for k in classes)
            + f"{sum(counts.values()):>8}"
        )
    print(
        f"{'all':<14}" + "".join(f"{total[k]:>11}" for k in classes) + f"{sum(total.values()):>8}"
    )
    print(f"({len(cases)} cases in {wall:.0f} s)")
    for c in cases:
        if c.outcome != "clear":
            print(f"  {c.outcome:<10} {c.area}: {c.name} -> {c.detail}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        rows = [
            {"area": c.area, "case": c.name, "outcome": c.outcome, "detail": c.detail}
            for c in cases
        ]
        args.json.write_text(json.dumps({"counts": dict(total), "cases": rows}, indent=1))
    shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
