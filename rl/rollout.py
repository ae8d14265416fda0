"""Deterministic rollouts of ``StewartPID-v0`` under a policy or fixed gains, and their metrics."""

from __future__ import annotations

import functools
import hashlib
import json
import os
import pickle
import sys
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from rl.env import StewartPIDEnv, action_from_gains
from stewart_pin.recording import Recording

if TYPE_CHECKING:
    from rl.vector_env import StewartPIDVectorEnv


@dataclass
class Rollout:
    """Time series of one episode (one row per agent step, after the step)."""

    t_s: np.ndarray
    delta_l_m: np.ndarray  # (N, 6)
    reference_delta_l_m: np.ndarray  # (N, 6)
    error_m: np.ndarray  # (N, 6)
    current_ma: np.ndarray  # (N, 6)
    kp: np.ndarray  # (N, 6)
    ki: np.ndarray
    kd: np.ndarray
    reward: np.ndarray  # (N,)
    reward_terms: dict[str, np.ndarray] = field(default_factory=dict)
    terminated: bool = False
    truncated: bool = False
    failure: str | None = None
    recording: Any = None
    """The simulator's :class:`~stewart_pin.recording.Recording` when the env records."""

    @property
    def episode_return(self) -> float:
        return float(np.sum(self.reward))

    def signed_max_error_m(self, from_s: float = 0.0) -> np.ndarray:
        """Per cylinder, the error of largest magnitude at t >= from_s, with its sign (m).

        From the simulator's recording (every ``record_period_s``, the metric of
        ``stewart-pin simulate``) when there is one, else from the agent-step samples.
        """
        if self.recording is not None:
            return self.recording.signed_peak_error_m(from_s)
        mask = self.t_s >= from_s - 1e-9
        if not np.any(mask):
            raise ValueError(
                f"no samples at t >= {from_s} s (rollout ends at {self.t_s[-1]:.3f} s)"
            )
        e = self.error_m[mask]
        idx = np.argmax(np.abs(e), axis=0)
        return e[idx, np.arange(6)]

    def max_abs_error_m(self, from_s: float = 0.0) -> np.ndarray:
        return np.abs(self.signed_max_error_m(from_s))

    def signed_peaks_m(self, from_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Per cylinder, (positive peak, negative peak) of the error at t >= from_s (m).

        From the recording when there is one (as ``stewart-pin simulate``'s ``max_error_m``
        and ``min_error_m``), else from the agent-step samples.
        """
        if self.recording is not None:
            return self.recording.max_error_m(from_s), self.recording.min_error_m(from_s)
        mask = self.t_s >= from_s - 1e-9
        if not np.any(mask):
            raise ValueError(
                f"no samples at t >= {from_s} s (rollout ends at {self.t_s[-1]:.3f} s)"
            )
        e = self.error_m[mask]
        return e.max(axis=0), e.min(axis=0)


def rollout(
    env: StewartPIDEnv, act: Callable[[np.ndarray], np.ndarray], seed: int | None = 0
) -> Rollout:
    """Run one episode with ``act(obs) -> normalised action`` until it ends."""
    obs, _ = env.reset(seed=seed)
    rows: dict[str, list[Any]] = {k: [] for k in _ROLLOUT_FIELDS}
    terms: dict[str, list[float]] = {}
    terminated = truncated = False
    info: dict[str, Any] = {}
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(act(obs))
        for k in rows:
            rows[k].append(reward if k == "reward" else info[k])
        for k, v in info.items():
            if k.startswith("reward/"):
                terms.setdefault(k[len("reward/") :], []).append(v)
    return Rollout(
        **{k: np.asarray(v, dtype=float) for k, v in rows.items()},
        reward_terms={k: np.asarray(v) for k, v in terms.items()},
        terminated=bool(terminated),
        truncated=bool(truncated),
        failure=info.get("failure"),
        recording=env.simulator.recording() if env.record and env.simulator else None,
    )


def batch_max_abs_error_m(
    venv: StewartPIDVectorEnv,
    act: Callable[[np.ndarray], np.ndarray],
    from_s: float,
    seed: int | None = 0,
) -> np.ndarray:
    """(N, 6) per plant and cylinder, max |e| over the agent-step samples at t >= ``from_s``
    of one episode of each of ``venv``'s N plants under ``act(obs (N, D)) -> (N, 18)``,
    every plant reset with ``seed``: what ``rollout(venv.envs[j], act_j, seed)
    .max_abs_error_m(from_s)`` gives for each (a non-recording env), in one compiled call
    per step for all and one batched ``act``. ``venv`` must not autoreset; a plant that
    has ended keeps its last samples."""
    from gymnasium.vector import AutoresetMode

    if venv.autoreset_mode != AutoresetMode.DISABLED:
        raise ValueError(
            f"batch_max_abs_error_m needs a vector env with AutoresetMode.DISABLED, got "
            f"{venv.autoreset_mode}"
        )
    n = venv.num_envs
    obs, _ = venv.reset(seed=[seed] * n)
    peak = np.full((n, 6), -np.inf)
    seen = np.zeros(n, bool)
    alive = np.ones(n, bool)
    while alive.any():
        obs, _, terminated, truncated, info = venv.step(np.asarray(act(obs), np.float32))
        rows = alive & (info["t_s"] >= from_s - 1e-9)
        peak[rows] = np.maximum(peak[rows], np.abs(info["error_m"][rows]))
        seen |= rows
        alive &= ~(terminated | truncated)
    if not seen.all():
        j = int(np.flatnonzero(~seen)[0])
        raise ValueError(f"plant {j} has no samples at t >= {from_s} s")
    return peak


def fixed_gains_rollout(env: StewartPIDEnv, kp: ArrayLike, ki: ArrayLike, kd: ArrayLike) -> Rollout:
    """The env under constant gains (each a scalar or six values) inside its gain box."""
    action = action_from_gains(kp, ki, kd, env.gain_box).astype(np.float32)
    return rollout(env, lambda _obs: action)


BASELINE_CACHE_ENV = "STEWART_PIN_CACHE"
"""Environment variable naming the directory of remembered PID baselines ("off": none;
unset: ``$XDG_CACHE_HOME/stewart-pin`` or ``~/.cache/stewart-pin``)."""


def baseline_cache_dir() -> Path | None:
    """Where :func:`pid_baseline_max_abs_error_m` remembers baselines (None: nowhere)."""
    value = os.environ.get(BASELINE_CACHE_ENV)
    if value is not None:
        return None if value.strip().lower() in ("", "off", "0", "none") else Path(value)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "stewart-pin"


@functools.lru_cache(maxsize=1)
def _code_fingerprint() -> str:
    """Digest of everything a PID rollout's result depends on besides the env's settings:
    the sources of the plant, simulator and env (every file of ``stewart_pin`` and
    ``rl/env.py``, ``rl/rollout.py``) and the versions of Python and the numeric libraries."""
    import numba
    import pinocchio

    h = hashlib.sha256()
    h.update(f"{sys.version}|{np.__version__}|{numba.__version__}|{pinocchio.__version__}".encode())
    import stewart_pin

    root = Path(stewart_pin.__file__).parent
    files = sorted(p for p in root.rglob("*") if p.is_file() and "__pycache__" not in p.parts)
    here = Path(__file__).parent
    for p in [*files, here / "env.py", here / "rollout.py"]:
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()


PLAUSIBLE_MAX_ERROR_M = (1e-12, 1.0)
"""The range of any per-cylinder max |e| a run can have (m): above it lies more than the
stroke of any platform here (0.3 m, ``Geometry.stroke_m``), below it a picometre, far
under what the simulated servo-hydraulics resolves (a valve's flow at its null, the
solver's tolerances); a value outside is a damaged number, not a result (a cached 1e-300
would weight the reward by 1e297)."""


def max_abs_error_problem(value: Any) -> str | None:
    """Why ``value`` cannot be a per-cylinder max |e| (six finite numbers in the range
    :data:`PLAUSIBLE_MAX_ERROR_M`, m), or None if it can."""
    try:
        e = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return f"{value!r} is not six numbers"
    if e.shape != (6,):
        return f"has shape {e.shape}, not six values"
    if not np.all(np.isfinite(e)):
        return f"{e.tolist()} is not finite"
    low, high = PLAUSIBLE_MAX_ERROR_M
    if not (np.all(e >= low) and np.all(e <= high)):
        return f"{e.tolist()} m is not in [{low:g}, {high:g}] m"
    return None


def checksum(content: dict[str, Any]) -> str:
    """SHA-256 of a JSON object (keys sorted): what a cache entry or completion marker
    carries to show it is the content written, not edited or damaged."""
    text = json.dumps(content, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def _cache_entry_problem(data: Any, inputs: str) -> str | None:
    """Why a cache entry read back is not to be used (None: it is the value written)."""
    if not isinstance(data, dict):
        return "is no JSON object"
    if "sha256" not in data:
        return "carries no checksum"
    content = {k: v for k, v in data.items() if k != "sha256"}
    if data["sha256"] != checksum(content):
        return "fails its checksum (edited or damaged)"
    if data.get("inputs_sha256") != inputs:
        return "was made from other inputs"
    problem = max_abs_error_problem(data.get("max_abs_error_m"))
    return None if problem is None else f"holds max_abs_error_m that {problem}"


def pid_baseline_max_abs_error_m(env: StewartPIDEnv, from_s: float) -> np.ndarray:
    """Per cylinder, max |e| at t >= ``from_s`` of the env under its warm-up gains (the
    paper's PID (8000, 0.1, 0.1) by default): the baseline every reduction is measured
    against, as ``fixed_gains_rollout(env, *env.warmup_gains).max_abs_error_m(from_s)``.

    The value depends only on the env's settings and the code, so it is remembered in
    :func:`baseline_cache_dir` under a digest of the env (pickled, before its first
    reset: trajectory, plant, controller, gain box, recording) and of the code
    (``_code_fingerprint``): a training's start-up then skips its four PID rollouts
    (test trajectory and validation set, ~8 CPU-s) when the same case was run before on
    the same code. A changed source file, library version or env setting is another
    digest. An entry carries that whole digest (``inputs_sha256``) and a checksum of its
    content (``sha256``); one that is unreadable, fails its checksum, was made from other
    inputs or holds a value that no fresh rollout gives (:func:`max_abs_error_problem`:
    not finite, not positive, beyond any stroke) is never used: it is recomputed and
    rewritten (atomically), with a warning on stderr. A fresh value that fails the same
    check is returned but not remembered.
    """
    cache = baseline_cache_dir()
    path = None
    if cache is not None and env.simulator is None:  # a fresh env: its pickle is its settings
        h = hashlib.sha256(_code_fingerprint().encode())
        h.update(pickle.dumps(env, protocol=5))
        h.update(repr(float(from_s)).encode())
        inputs = h.hexdigest()
        path = cache / f"pid-baseline-{inputs[:32]}.json"
        problem: str | None = None
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            pass
        except (OSError, ValueError) as exc:
            problem = f"cannot be read ({exc})"
        else:
            problem = _cache_entry_problem(data, inputs)
            if problem is None:
                return np.asarray(data["max_abs_error_m"], dtype=float)
        if problem is not None:
            print(
                f"warning: the remembered PID baseline {path} {problem}; recomputing it",
                file=sys.stderr,
            )
    value = fixed_gains_rollout(env, *env.warmup_gains).max_abs_error_m(from_s)
    if path is not None and max_abs_error_problem(value) is None:
        from stewart_pin.outputs import OutputError, atomic_write_json

        content = {"max_abs_error_m": value.tolist(), "from_s": from_s, "inputs_sha256": inputs}
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_json(path, {**content, "sha256": checksum(content)})
        except (OSError, OutputError):  # a read-only home (or a FIFO there): not remembered
            pass
    return value


class ErrorTrace:
    """The errors of a run on the simulator's record grid (``record_period_s``): what a
    comparison reads of a :class:`~stewart_pin.recording.Recording` (its metrics, with
    the Recording's own code), kept when the other signals are not (1.1 MB for 20 s at
    1 ms instead of ~16 MB)."""

    def __init__(self, t_s: np.ndarray, error_m: np.ndarray) -> None:
        self.t_s = np.asarray(t_s, dtype=float)
        self.error_m = np.asarray(error_m, dtype=float)

    @classmethod
    def of(cls, recording: Any) -> ErrorTrace:
        """The trace of a Recording (or of a trace)."""
        return cls(recording.t_s, recording.error_m)

    # the Recording's metrics, the same functions (they read only t_s and error_m)
    window = Recording.window
    _window_errors = Recording._window_errors
    max_abs_error_m = Recording.max_abs_error_m
    signed_peak_error_m = Recording.signed_peak_error_m
    max_error_m = Recording.max_error_m
    min_error_m = Recording.min_error_m
    rms_error_m = Recording.rms_error_m


_ROLLOUT_FIELDS = (
    "t_s",
    "delta_l_m",
    "reference_delta_l_m",
    "error_m",
    "current_ma",
    "kp",
    "ki",
    "kd",
    "reward",
)
"""The per-agent-step arrays of a :class:`Rollout`: what :func:`rollout` collects and a
remembered rollout stores."""
REMEMBERED_ROLLOUTS = 64
"""How many remembered rollouts :func:`remembered_rollout` keeps in the cache directory
(~1.5 MB each for 20 s; the least recently used go first)."""


@functools.lru_cache(maxsize=1)
def _policy_fingerprint() -> str:
    """``_code_fingerprint`` and what a policy's actions depend on besides its file:
    the networks' code (``rl/ddpg.py``, ``rl/checkpoint.py``) and PyTorch's version."""
    import torch

    h = hashlib.sha256(_code_fingerprint().encode())
    h.update(torch.__version__.encode())
    here = Path(__file__).parent
    for p in (here / "ddpg.py", here / "checkpoint.py"):
        h.update(p.read_bytes())
    return h.hexdigest()


def rollout_digest(env_kwargs: dict[str, Any], what: str, policy: Path | None = None) -> str:
    """Digest of one deterministic rollout: the env ``StewartPIDEnv(**env_kwargs)`` (its
    pickle before the first reset: every setting), ``what`` drives it (e.g. the gains, as
    text) and, for a policy, the file's bytes and the networks' code; and the code
    (``_code_fingerprint``)."""
    env = StewartPIDEnv(**env_kwargs)
    h = hashlib.sha256((_policy_fingerprint() if policy else _code_fingerprint()).encode())
    h.update(pickle.dumps(env, protocol=5))
    h.update(what.encode())
    if policy is not None:
        h.update(hashlib.sha256(Path(policy).read_bytes()).digest())
    return h.hexdigest()[:32]


def _arrays_checksum(digest: str, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> str:
    """SHA-256 of a remembered rollout's inputs digest, its arrays (names, dtypes, shapes
    and bytes, in name order) and its flags: what :func:`_load_rollout` verifies."""
    h = hashlib.sha256(digest.encode())
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}".encode())
        h.update(a.tobytes())
    h.update(json.dumps(meta, sort_keys=True).encode())
    return h.hexdigest()


def _save_rollout(path: Path, ro: Rollout, digest: str) -> None:
    import io

    from stewart_pin.outputs import atomic_write_bytes

    arrays = {f"ro/{k}": getattr(ro, k) for k in _ROLLOUT_FIELDS}
    arrays.update({f"term/{k}": v for k, v in ro.reward_terms.items()})
    arrays["trace/t_s"], arrays["trace/error_m"] = ro.recording.t_s, ro.recording.error_m
    meta: dict[str, Any] = {
        "terminated": ro.terminated,
        "truncated": ro.truncated,
        "failure": ro.failure,
    }
    meta = {**meta, "inputs_sha256": digest, "sha256": _arrays_checksum(digest, arrays, meta)}
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, buf.getvalue())
    files = sorted(path.parent.glob("rollout-*.npz"), key=lambda p: p.stat().st_mtime)
    for old in files[:-REMEMBERED_ROLLOUTS]:
        old.unlink(missing_ok=True)


def _load_rollout(path: Path, digest: str) -> Rollout | None:
    """The remembered rollout, or None where the file is missing, damaged, incomplete,
    made from other inputs than ``digest`` or fails its checksum (an edited file)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(bytes(z["meta"]).decode())
            flags = {k: meta[k] for k in ("terminated", "truncated", "failure")}
            arrays = {k: z[k] for k in z.files if k != "meta"}
            if meta.get("inputs_sha256") != digest or meta.get("sha256") != _arrays_checksum(
                digest, arrays, flags
            ):
                warnings.warn(
                    f"remembered rollout {path} fails its checksum or was made from other "
                    "inputs; recomputing it",
                    stacklevel=3,
                )
                return None
            ro = Rollout(
                **{k: z[f"ro/{k}"] for k in _ROLLOUT_FIELDS},
                reward_terms={k[5:]: z[k] for k in z.files if k.startswith("term/")},
                terminated=bool(meta["terminated"]),
                truncated=bool(meta["truncated"]),
                failure=meta["failure"],
                recording=ErrorTrace(z["trace/t_s"], z["trace/error_m"]),
            )
    except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile):
        return None
    n = len(ro.t_s)
    rows_ok = all(getattr(ro, k).shape[:1] == (n,) for k in _ROLLOUT_FIELDS)
    t, e = ro.recording.t_s, ro.recording.error_m
    if not (n and rows_ok and t.ndim == 1 and e.shape == (len(t), 6) and np.all(np.isfinite(e))):
        return None
    path.touch()  # recently used
    return ro


def remembered_rollout(digest: str, run: Callable[[], Rollout]) -> Rollout:
    """``run()`` (a rollout of a recording env) with its recording cut to an
    :class:`ErrorTrace`, remembered in :func:`baseline_cache_dir` under ``digest``
    (:func:`rollout_digest`): a later call with the same digest reads it back (the same
    numbers: the arrays are stored exactly) instead of simulating.  A damaged file is
    recomputed and rewritten; with the cache off, ``run()`` each time.
    """
    cache = baseline_cache_dir()
    path = None if cache is None else cache / f"rollout-{digest}.npz"
    if path is not None and path.exists():
        found = _load_rollout(path, digest)
        if found is not None:
            return found
    ro = run()
    if ro.recording is None:
        raise ValueError("remembered_rollout needs a recording env (record=True)")
    ro.recording = ErrorTrace.of(ro.recording)
    if path is not None:
        try:
            _save_rollout(path, ro, digest)
        except OSError:  # a read-only cache: the value is still right, only not remembered
            pass
    return ro
