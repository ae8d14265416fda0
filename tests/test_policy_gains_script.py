"""scripts/policy_gains.py on a tiny trained policy: its fraction of actions at a bound
against the same rollout's gains mapped back to actions (GainBox.to_action)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rl.compare import load_policy_env
from rl.rollout import rollout
from stewart_pin.cli import main
from tests.test_rl_cli import LOG_BOX, TINY

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_policy_gains_reports_the_rollouts_actions(tmp_path):
    run = tmp_path / "run"
    assert main(["train", *TINY, "--episodes", "2", "--run-dir", str(run), *LOG_BOX]) == 0
    policy = run / "policy.pt"
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "policy_gains.py"), str(policy), "--margin", "0.2"],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
    ).stdout
    assert len(re.findall(r"^\s+k[pid][1-6] ", out, re.M)) == 18
    fraction = float(re.search(r"within 0.2 of a bound: ([0-9.]+)", out).group(1))
    agent, env, _ = load_policy_env(policy)
    ro = rollout(env, agent.policy)
    gains = np.concatenate([ro.kp, ro.ki, ro.kd], axis=1)  # (N, 18) in action order
    actions = np.array([env.gain_box.to_action(g) for g in gains])
    assert fraction == round(float(np.mean(np.abs(actions) > 0.8)), 3)
    assert f"{len(ro.t_s)} agent steps" in out
