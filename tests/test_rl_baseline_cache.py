"""The remembered PID baseline: the same numbers as the rollout, keyed by settings and code."""

from __future__ import annotations

import json

import numpy as np
import pytest

import rl.rollout as rollout_module
from rl.env import StewartPIDEnv
from rl.rollout import fixed_gains_rollout, pid_baseline_max_abs_error_m


def _env(**kw):
    return StewartPIDEnv(case=2, duration_s=6.0, agent_start_s=4.0, record=True, **kw)


def test_cached_baseline_is_the_rollouts_and_keyed_by_the_settings(tmp_path, monkeypatch):
    monkeypatch.setenv("STEWART_PIN_CACHE", str(tmp_path))
    env = _env()
    expected = fixed_gains_rollout(_env(), *env.warmup_gains).max_abs_error_m(5.0)
    first = pid_baseline_max_abs_error_m(env, 5.0)
    np.testing.assert_array_equal(first, expected)  # computed: the rollout's own numbers
    files = list(tmp_path.glob("pid-baseline-*.json"))
    assert len(files) == 1

    def no_rollout(*args, **kwargs):
        raise AssertionError("the remembered baseline should have been used")

    with monkeypatch.context() as m:
        m.setattr(rollout_module, "fixed_gains_rollout", no_rollout)
        np.testing.assert_array_equal(pid_baseline_max_abs_error_m(_env(), 5.0), expected)
        with pytest.raises(AssertionError, match="remembered"):  # other gains: another key
            pid_baseline_max_abs_error_m(_env(warmup_gains=(9000.0, 0.1, 0.1)), 5.0)
        with pytest.raises(AssertionError, match="remembered"):  # another window
            pid_baseline_max_abs_error_m(_env(), 5.5)
    # a damaged file is recomputed and rewritten
    files[0].write_text("{not json")
    np.testing.assert_array_equal(pid_baseline_max_abs_error_m(_env(), 5.0), expected)
    assert "max_abs_error_m" in files[0].read_text()


def test_cache_off_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv("STEWART_PIN_CACHE", "off")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert rollout_module.baseline_cache_dir() is None
    env = _env()
    value = pid_baseline_max_abs_error_m(env, 5.0)
    assert value.shape == (6,) and not any(tmp_path.rglob("*.json"))


def _entry(tmp_path, monkeypatch):
    """A baseline computed once into an empty cache: (expected value, its cache file)."""
    monkeypatch.setenv("STEWART_PIN_CACHE", str(tmp_path))
    expected = pid_baseline_max_abs_error_m(_env(), 5.0)
    (path,) = tmp_path.glob("pid-baseline-*.json")
    return expected, path


def _recomputed(path, expected, capsys, why: str) -> None:
    assert np.array_equal(pid_baseline_max_abs_error_m(_env(), 5.0), expected)
    err = capsys.readouterr().err
    assert err == f"warning: the remembered PID baseline {path} {why}; recomputing it\n"
    assert json.loads(path.read_text())["max_abs_error_m"] == expected.tolist()  # rewritten


def test_an_edited_cache_entry_is_recomputed_not_used(tmp_path, monkeypatch, capsys):
    expected, path = _entry(tmp_path, monkeypatch)
    data = json.loads(path.read_text())
    data["max_abs_error_m"] = [10 * v for v in data["max_abs_error_m"]]  # checksum kept
    path.write_text(json.dumps(data))
    _recomputed(path, expected, capsys, "fails its checksum (edited or damaged)")


def test_a_cache_entry_with_an_implausible_value_is_recomputed(tmp_path, monkeypatch, capsys):
    expected, path = _entry(tmp_path, monkeypatch)
    data = json.loads(path.read_text())
    content = {**data, "max_abs_error_m": [1e-300] * 6}
    del content["sha256"]
    path.write_text(json.dumps({**content, "sha256": rollout_module.checksum(content)}))
    _recomputed(
        path,
        expected,
        capsys,
        f"holds max_abs_error_m that {[1e-300] * 6} m is not in [1e-12, 1] m",
    )


def test_a_cache_entry_of_other_inputs_is_recomputed(tmp_path, monkeypatch, capsys):
    expected, path = _entry(tmp_path, monkeypatch)
    data = json.loads(path.read_text())
    content = {**data, "inputs_sha256": "0" * 64}  # another env's entry under this name
    del content["sha256"]
    path.write_text(json.dumps({**content, "sha256": rollout_module.checksum(content)}))
    _recomputed(path, expected, capsys, "was made from other inputs")


def test_a_cache_entry_without_a_checksum_is_recomputed(tmp_path, monkeypatch, capsys):
    expected, path = _entry(tmp_path, monkeypatch)
    path.write_text(json.dumps({"max_abs_error_m": expected.tolist(), "from_s": 5.0}))
    _recomputed(path, expected, capsys, "carries no checksum")


def test_remembered_rollout_reads_back_the_same_numbers(tmp_path, monkeypatch):
    """A comparison's rollout is computed once per digest: the second call reads the
    file (no simulation) and gives the same arrays; other gains are another digest; a
    damaged file is recomputed."""
    from rl.rollout import ErrorTrace, remembered_rollout, rollout_digest

    monkeypatch.setenv("STEWART_PIN_CACHE", str(tmp_path))
    kwargs = {"case": 2, "duration_s": 6.0, "agent_start_s": 4.0, "record": True}
    env = StewartPIDEnv(**kwargs)
    digest = rollout_digest(kwargs, "fixed gains 8000")
    assert digest == rollout_digest(kwargs, "fixed gains 8000")
    assert digest != rollout_digest(kwargs, "fixed gains 9000")
    assert digest != rollout_digest({**kwargs, "duration_s": 6.5}, "fixed gains 8000")
    full = fixed_gains_rollout(env, 8000.0, 0.1, 0.1)
    first = remembered_rollout(digest, lambda: fixed_gains_rollout(env, 8000.0, 0.1, 0.1))
    assert isinstance(first.recording, ErrorTrace)
    np.testing.assert_array_equal(first.max_abs_error_m(5.0), full.max_abs_error_m(5.0))

    def no_rollout():
        raise AssertionError("the remembered rollout should have been used")

    again = remembered_rollout(digest, no_rollout)
    for name in ("t_s", "error_m", "kp", "reward", "current_ma"):
        np.testing.assert_array_equal(getattr(again, name), getattr(full, name))
    np.testing.assert_array_equal(again.recording.error_m, full.recording.error_m)
    np.testing.assert_array_equal(again.signed_max_error_m(5.0), full.signed_max_error_m(5.0))
    for a, b in zip(again.signed_peaks_m(5.0), full.signed_peaks_m(5.0), strict=True):
        np.testing.assert_array_equal(a, b)
    assert set(again.reward_terms) == set(full.reward_terms)
    assert (again.terminated, again.truncated, again.failure) == (
        full.terminated,
        full.truncated,
        full.failure,
    )
    (path,) = tmp_path.glob(f"rollout-{digest}.npz")
    # the file under another rollout's digest (made from other inputs) is not used
    other = rollout_digest(kwargs, "fixed gains 9000")
    (tmp_path / f"rollout-{other}.npz").write_bytes(path.read_bytes())
    with pytest.warns(UserWarning, match="other inputs"):
        with pytest.raises(AssertionError, match="remembered"):
            remembered_rollout(other, no_rollout)
    # a well-formed file whose errors were edited (x10) is not used: it fails its checksum
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["trace/error_m"] = arrays["trace/error_m"] * 10
    np.savez(path, **arrays)
    with pytest.warns(UserWarning, match="fails its checksum"):
        with pytest.raises(AssertionError, match="remembered"):
            remembered_rollout(digest, no_rollout)
    path.write_bytes(b"damaged")
    with pytest.raises(AssertionError, match="remembered"):
        remembered_rollout(digest, no_rollout)


def test_the_start_transient_read_back_equals_the_one_computed(tmp_path, monkeypatch):
    """compare's box-corner runs, remembered: a second comparison on a fresh env (which
    then never simulates) reports the same transient, on the same PID clock."""
    from rl.compare import start_transient

    monkeypatch.setenv("STEWART_PIN_CACHE", str(tmp_path))
    kwargs = {"case": 2, "duration_s": 6.0, "agent_start_s": 4.0}
    pid = np.full(6, 1e-3)
    first = start_transient(StewartPIDEnv(**kwargs, record=True), pid, kwargs)
    assert len(list(tmp_path.glob("rollout-*.npz"))) == 8
    fresh = StewartPIDEnv(**kwargs, record=True)
    again = start_transient(fresh, pid, kwargs)
    assert fresh.simulator is None  # every corner read back
    assert again == first
    assert first["pid_period_s"] == 0.001
