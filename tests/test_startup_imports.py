"""Start-up: a command imports only what it uses (each check in a fresh interpreter).

``stewart-pin --help`` / ``--version`` and ``import stewart_pin`` load nothing heavy; the
simulator's command line and the Gymnasium env stay clear of PyTorch, Ray, matplotlib,
TensorBoard and meshcat; a policy loaded only to act builds no optimiser (whose first use
imports ``torch._dynamo``).  ``benchmarks/startup.py`` measures what each costs.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("torch", "ray", "matplotlib", "tensorboard", "meshcat", "pinocchio", "scipy.integrate")


def _loaded_after(code: str) -> set[str]:
    """The HEAVY modules in sys.modules after running ``code`` in a fresh interpreter."""
    probe = (
        f"{code}\nimport json, sys\nprint(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, env=env, cwd=ROOT, check=True
    )
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize(
    "code",
    [
        "import stewart_pin",
        "import contextlib, io\nfrom stewart_pin.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n    main(['--help']); main(['--version'])",
        "import viz, rl",
    ],
)
def test_the_package_and_the_command_line_load_nothing_heavy(code):
    assert _loaded_after(code) == set()


def test_the_simulate_command_loads_neither_torch_nor_ray_nor_matplotlib(tmp_path):
    """The whole ``stewart-pin simulate`` path without figures (Pinocchio is its model)."""
    code = (
        "import contextlib, io\nfrom stewart_pin.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    assert main(['simulate', '--case', '2', '--duration-s', '5.1', '--no-plots',"
        f" '--no-progress', '--out', {str(tmp_path / 'run')!r}]) == 0"
    )
    loaded = _loaded_after(code)
    assert loaded <= {"pinocchio"}, loaded


def test_the_env_loads_no_learning_or_plotting_library():
    code = "from rl.env import StewartPIDEnv\nenv = StewartPIDEnv(case=2, duration_s=5.5)\nenv.reset(seed=0)"
    assert _loaded_after(code) <= {"pinocchio"}


def test_a_policy_that_only_acts_builds_no_optimiser():
    """Acting needs the actor alone: ``torch._dynamo`` (imported by an optimiser's first
    use, ~2 CPU-s) stays out; the optimiser is built when it is first asked for."""
    code = (
        "import sys, gymnasium as gym, numpy as np\nfrom rl.ddpg import DDPG, DDPGConfig\n"
        "obs = gym.spaces.Box(-1, 1, (4,), np.float32); act = gym.spaces.Box(-1, 1, (2,), np.float32)\n"
        "agent = DDPG(obs, act, DDPGConfig(hidden_sizes=(8,), device='cpu'))\n"
        "agent.policy(np.zeros(4, np.float32))\n"
        "assert 'torch._dynamo' not in sys.modules, 'acting imported torch._dynamo'\n"
        "agent.actor_optimizer.zero_grad()\n"
        "assert 'torch._dynamo' in sys.modules"
    )
    assert "torch" in _loaded_after(code)
