"""Every budget is bounded before work starts, and validation reaches every field and API:
each bad value is refused in one line that names the value and the limit."""

from __future__ import annotations

import copy
import dataclasses
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from rl.experiment import SpecError, load_spec, spec_from_dict
from stewart_pin.cli import main
from stewart_pin.validation import ParameterError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "rl" / "experiments" / "example.toml"
SHIPPED = ROOT / "rl" / "policies" / "case2" / "policy.pt"


def _one_line_error(capsys, argv: list[str], expected: str, code: int = 2) -> None:
    assert main(argv) == code
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert expected in err, err


# ---------------------------------------------------------------- train's options
@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"seed": -5}, "--seed = -5 is invalid: it must be >= 0"),
        ({"seed": 10**20}, "--seed = 100000000000000000000 is invalid: it must be >= 0 and finite"),
        ({"seed": 2**32}, "--seed must lie in [0, 2**32 - 1 = 4294967295], got 4294967296"),
        ({"episodes": 10**9}, "--episodes must be <= 100000"),
        ({"episodes": "six"}, "--episodes = 'six' is invalid: it must be an integer"),
        ({"episodes": 1.5}, "--episodes = 1.5 is invalid: it must be an integer"),
        ({"duration_s": 4.5}, "--duration-s must be > the motion start 5 s of case 1"),
        ({"initial_gains": (1e6, 0.0, 0.0)}, "--initial-gains kp = 1e+06 lies outside the gain box [5000, 11000]"),
        ({"num_envs": 10**7}, "--num-envs must be <= 1024"),
        ({"torch_threads": 0}, "--torch-threads must lie in [1, 1024]"),
    ],
)  # fmt: skip
def test_train_options_are_checked_before_any_work(changes, message):
    from rl.train import Args, check_args

    problem = check_args(dataclasses.replace(Args(), **changes))
    assert problem is not None and message in problem


def test_a_cuda_device_without_cuda_is_refused(monkeypatch):
    import torch

    from rl.train import Args, check_args, fast_ddpg

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    args = Args(ddpg=dataclasses.replace(fast_ddpg(), device="cuda"))
    assert "sees no CUDA device" in check_args(args)
    args = Args(ddpg=dataclasses.replace(fast_ddpg(), device="tpu9"))
    assert "is not a PyTorch device" in check_args(args)


def test_train_on_the_command_line_refuses_in_one_line(tmp_path, capsys):
    run = tmp_path / "run"
    argv = ["train", "--quiet", "--run-dir", str(run)]
    _one_line_error(
        capsys, [*argv, "--duration-s", "4.5"], "--duration-s must be > the motion start"
    )
    _one_line_error(capsys, [*argv, "--seed", "-5"], "--seed = -5 is invalid")
    assert not run.exists()


def test_ctrl_c_during_set_up_is_one_line_and_130(monkeypatch, capsys):
    import rl.train

    def interrupted(argv):
        raise KeyboardInterrupt

    monkeypatch.setattr(rl.train, "main", interrupted)
    _one_line_error(capsys, ["train"], "stewart-pin train: interrupted", code=130)


# ---------------------------------------------------------------- sweeps and searches
def _spec(train=None, search=None, **top) -> dict:
    data = tomllib.loads(EXAMPLE.read_text())
    data["train"].update(train or {})
    data["search"].update(search or {})
    data.update(top)
    return data


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (_spec(train={"episodes": "six"}), "[train] episodes = 'six' must be an integer"),
        (_spec(train={"episodes": 1.5}), "[train] episodes = 1.5 must be an integer"),
        (_spec(train={"episodes": -5}), "[train] episodes must be >= 0, got -5"),
        (_spec(train={"episodes": 10**9}), "[train] episodes must be <= 100000"),
        (_spec(search={"kp_points": 10**9}), "SearchConfig.kp_points = 1000000000 is invalid: it must be >= 1 and <= 5000"),
        (_spec(search={"kp_points": 2.5}), "kp_points = 2.5 must be an integer"),
        (_spec(search={"ki_grid": [0.1] * 80, "kd_grid": [0.1] * 80}), "the search's 6410 runs"),
        (_spec(seeds=[0, -3]), "seeds: -3 is not an integer in [0, 4294967295]"),
    ],
)  # fmt: skip
def test_a_spec_is_refused_before_any_run(data, message):
    with pytest.raises(SpecError) as info:
        spec_from_dict(data)
    assert message in str(info.value)


def test_a_binary_spec_is_a_clear_error(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_bytes(bytes(range(256)))
    with pytest.raises(SpecError, match="is not a TOML text file"):
        load_spec(path)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--num-cpus", "-1"], "--num-cpus must lie in [1, 1024] (default: all cores), got -1"),
        (["--num-cpus", "0"], "--num-cpus must lie in [1, 1024] (default: all cores), got 0"),
        (["--address", "127.0.0.1:1"], "--address 127.0.0.1:1: no Ray cluster answers there"),
        (["--address", "nonsense"], "--address 'nonsense' must be 'auto' or host:port"),
    ],
)
def test_sweep_options_are_refused_before_anything_is_written(tmp_path, capsys, extra, message):
    out = tmp_path / "out"
    _one_line_error(capsys, ["sweep", str(EXAMPLE), "--out", str(out), *extra], message)
    assert not out.exists()


def test_an_address_that_does_not_speak_grpc_is_refused_in_bounded_time():
    import socket
    import time

    from rl.sweep import RayConnectError, check_address

    pytest.importorskip("grpc")
    with socket.socket() as silent:  # accepts connections, never answers
        silent.bind(("127.0.0.1", 0))
        silent.listen(4)
        t0 = time.monotonic()
        with pytest.raises(RayConnectError, match="does not answer as a Ray cluster"):
            check_address(f"127.0.0.1:{silent.getsockname()[1]}", timeout_s=1.0)
        assert time.monotonic() - t0 < 10


def test_sweep_out_a_file_is_refused(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("mine")
    _one_line_error(
        capsys, ["sweep", str(EXAMPLE), "--out", str(blocker)], "is a file, not a directory"
    )
    assert blocker.read_text() == "mine"


@pytest.mark.parametrize("reps", ["0", "1000000000", "-3"])
def test_sweep_report_reps_are_bounded(tmp_path, capsys, reps):
    _one_line_error(
        capsys, ["sweep-report", str(tmp_path), "--reps", reps], "--reps must lie in [1, 200000]"
    )


# ---------------------------------------------------------------- Gymnasium
@pytest.mark.parametrize(
    ("num_envs", "message"),
    [
        (10**7, "num_envs = 10000000 is invalid: it must be >= 1 and <= 1024"),
        (None, "num_envs = None is invalid: it must be an integer"),
        (1.5, "num_envs = 1.5 is invalid: it must be an integer"),
        (0, "num_envs = 0 is invalid"),
    ],
)
def test_make_vec_sizes_are_checked_before_any_plant_is_built(num_envs, message):
    import gymnasium as gym

    import rl  # noqa: F401

    with pytest.raises(ParameterError) as info:
        gym.make_vec("StewartPID-v0", num_envs=num_envs, vectorization_mode="vector_entry_point")
    assert message in str(info.value)


@pytest.mark.parametrize("mode", [5, ["rgb_array"], "ansi"])
def test_make_with_a_bad_render_mode_is_the_envs_error(mode):
    import gymnasium as gym

    import rl  # noqa: F401

    with pytest.raises(ParameterError, match="render_mode"):
        gym.make("StewartPID-v0", render_mode=mode)


def test_make_with_rgb_array_list_collects_frames():
    import gymnasium as gym
    from gymnasium.wrappers import RenderCollection

    import rl  # noqa: F401

    env = gym.make("StewartPID-v0", render_mode="rgb_array_list")
    assert any(isinstance(w, RenderCollection) for w in _wrappers(env))


def _wrappers(env):
    while hasattr(env, "env"):
        yield env
        env = env.env


@pytest.fixture(scope="module")
def env():
    from rl.env import StewartPIDEnv

    e = StewartPIDEnv(case=2, duration_s=6.0)
    e.reset(seed=0)
    return e


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (None, "action must be 18 numbers in [-1, 1], got None"),
        (np.zeros(18, complex), "action must be 18 real numbers, got a complex array"),
        ([True] * 18, "action must be 18 numbers"),
        ("go", "action must be 18 numbers in [-1, 1], got 'go'"),
    ],
)
def test_env_step_refuses_non_numbers(env, action, message):
    with pytest.raises(ParameterError) as info:
        env.step(action)
    assert message in str(info.value)


# ---------------------------------------------------------------- kinematics, recordings
@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda k: k.inverse_kinematics(np.zeros(6), geometry="table1"), "geometry = 'table1' must be a"),
        (lambda k: k.forward_kinematics(np.zeros(6), max_iterations="x"), "max_iterations = 'x' must be an integer in [1, 10000]"),
        (lambda k: k.forward_kinematics(np.zeros(6), max_iterations=2.5), "max_iterations = 2.5 must be an integer"),
        (lambda k: k.forward_kinematics(np.zeros(6), tol_m="x"), "tol_m = 'x' must be a finite number"),
        (lambda k: k.inverse_kinematics(np.array([0, 0, 1, 0, 0, 0]) + 1e-3j), "pose must be real numbers"),
        (lambda k: k.forward_kinematics(np.zeros(6, complex)), "delta_l_m must be real numbers"),
    ],
)  # fmt: skip
def test_kinematics_arguments_are_checked(call, message):
    from stewart_pin import kinematics

    with pytest.raises(kinematics.KinematicsError) as info:
        call(kinematics)
    assert message in str(info.value)


def test_a_complex_trajectory_amplitude_is_an_error_not_a_warning():
    from stewart_pin.trajectories import Sine, TrajectoryError

    with pytest.raises(TrajectoryError, match="must be six real numbers or one"):
        Sine(np.full(6, 0.01) + 1e-3j, [1.0] * 6)


def test_recording_load_of_a_npy_is_a_clear_error(tmp_path):
    from stewart_pin.recording import Recording, RecordingError

    path = tmp_path / "run.npy"
    np.save(path, np.zeros(3))
    with pytest.raises(RecordingError, match=r"run.npy is not a stewart-pin recording: a single"):
        Recording.load(path)


# ---------------------------------------------------------------- physical plausibility
@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: _geometry(stroke_m=1e6), "Geometry.stroke_m = 1000000.0 is invalid: it must be > 0 and <= 100"),
        (lambda: _geometry(stroke_m=1.02), "Geometry.stroke_m = 1.02 is invalid: it must be < the shortest retracted leg length 1.016 m"),
        (lambda: _geometry(base_radius_m=500.0), "Geometry.base_radius_m = 500.0 is invalid: it must be > 0 and <= 100"),
        (lambda: _inertia(platform_com_m=(0.0, 0.0, 1e9)), "Inertia.platform_com_m[2] = 1000000000.0 is invalid: it must be >= -100 and <= 100"),
        (lambda: _inertia(rod_com_m=1e9), "Inertia.rod_com_m = 1000000000.0 is invalid"),
        (lambda: _actuator(valve_frequency_hz=1e9), "ActuatorParams.valve_frequency_hz = 1000000000.0 is invalid: it must be > 0 and <= 1000"),
    ],
)  # fmt: skip
def test_physically_implausible_parameters_are_refused(build, message):
    with pytest.raises(ParameterError) as info:
        build()
    assert message in str(info.value)


def _geometry(**kw):
    from stewart_pin.params import Geometry

    return Geometry(**kw)


def _inertia(**kw):
    from stewart_pin.params import Inertia

    return Inertia(**kw)


def _actuator(**kw):
    from stewart_pin.hydraulics import ActuatorParams

    return ActuatorParams(**kw)


def test_a_valve_faster_than_the_rk4_step_can_follow_is_refused():
    from stewart_pin.simulator import Simulator, SimulatorConfig
    from stewart_pin.trajectories import paper_case

    with pytest.raises(
        ParameterError,
        match=r"valve_frequency_hz = 900.0 .* <= 429.4 Hz for .* valve_damping = 0.7",
    ):
        Simulator(paper_case(1), actuator=_actuator(valve_frequency_hz=900.0))
    # the same valve on a step 4x finer is within reach, and so is an overdamped one's
    # faster mode only on a finer step
    Simulator(paper_case(1), actuator=_actuator(valve_frequency_hz=900.0),
              config=SimulatorConfig(substep_s=2.5e-4))  # fmt: skip
    with pytest.raises(ParameterError, match=r"<= 76.06 Hz .* valve_damping = 3"):
        Simulator(paper_case(1), actuator=_actuator(valve_frequency_hz=200.0, valve_damping=3.0))


# ---------------------------------------------------------------- controllers, checkpoints
@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("pid+ff", [], "must hold an object of sections, got []"),
        ("pid+ff", False, "must hold an object of sections, got False"),
        (
            "pid",
            {"actuator": {"bulk_modulus_pa": 1.2e9}},
            "controller 'pid' has no model for it to set",
        ),
    ],
)
def test_controller_params_that_would_be_ignored_are_refused(tmp_path, name, content, message):
    from stewart_pin.controllers import ControllerError, controller_from_file

    path = tmp_path / "c.json"
    path.write_text(json.dumps(content))
    with pytest.raises(ControllerError) as info:
        controller_from_file(name, path)
    assert message in str(info.value)


def _variant(tmp_path, mutate) -> Path:
    from rl.checkpoint import load, save

    payload = copy.deepcopy(load(SHIPPED))
    mutate(payload)
    path = tmp_path / "variant.pt"
    save(path, payload)
    return path


def _nan_actor(payload):
    first = next(iter(payload["agent"]["actor"]))
    payload["agent"]["actor"][first] = payload["agent"]["actor"][first] * float("nan")


def test_a_policy_with_nan_weights_is_refused(tmp_path, capsys):
    from rl.checkpoint import CheckpointError
    from rl.compare import load_policy_env

    path = _variant(tmp_path, _nan_actor)
    with pytest.raises(CheckpointError, match=r"actor weight 'net.0.weight' holds 6144 NaN/inf"):
        load_policy_env(path)
    out = tmp_path / "e"
    _one_line_error(capsys, ["evaluate", "--checkpoint", str(path), "--out", str(out)], "NaN/inf")
    assert not out.exists()


def test_a_learner_checkpoint_without_a_critic_is_refused(tmp_path):
    from rl.checkpoint import CheckpointError, check_payload, load

    path = _variant(tmp_path, lambda p: p.update(kind="agent"))
    with pytest.raises(
        CheckpointError, match=r"\(kind 'agent'\) lacks the learner state \['critic'"
    ):
        check_payload(load(path), path)
