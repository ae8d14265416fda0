"""Hypothesis profiles: a short one for CI (the default), a long one on demand.

Choose with ``--hypothesis-profile long`` or ``STEWART_PIN_HYPOTHESIS_PROFILE=long``.
"""

from __future__ import annotations

import os
import sys
import tempfile

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci",
    max_examples=30,
    deadline=None,  # the first example of a test pays for numba/Pinocchio warm-up
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,  # CI runs are reproducible; the long profile explores
    print_blob=True,
)
settings.register_profile(
    "long",
    max_examples=2000,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    print_blob=True,
)
settings.load_profile(os.environ.get("STEWART_PIN_HYPOTHESIS_PROFILE", "ci"))

# remembered PID baselines (rl.rollout.pid_baseline_max_abs_error_m) go to a directory of
# this test session, not the user's cache: every session computes them afresh
os.environ.setdefault("STEWART_PIN_CACHE", tempfile.mkdtemp(prefix="stewart-pin-test-cache-"))


@pytest.fixture(autouse=True)
def _subnormals_back_on():
    """train/evaluate/compare switch PyTorch's flush-denormal mode on for the process (it
    speeds CPU updates); a test after them in the same worker must not inherit it
    (Hypothesis refuses to run without subnormal floats)."""
    yield
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_flush_denormal(False)
