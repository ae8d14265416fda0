"""``stewart-pin sweep SPEC --out DIR``: run an experiment spec, every run a Ray task.

By default a local Ray is started by the command itself with the machine's cores (one
run per core); ``--address`` joins an existing cluster instead. ``--sequential`` runs
the same runs one after another in this process, without Ray (the baseline of the
speed-up benchmark, ``benchmarks/sweep_speedup.py``, and a way to debug one run).

The output directory::

    run.json             the directory's kind (``sweep``; a sweep refuses another command's
                         directory, and ``.OUT.lock`` beside it is held while one runs)
    spec.toml            the spec of the latest session (specs/ keeps every session's)
    sweep.jsonl          one line per event: run started / done / failed / skipped / stopped
    runs/<run id>/       each run's own directory: a ``stewart-pin train`` run directory for
                         trainings (checkpoint, logs, policies), search.json for searches,
                         one ``traj<k>/`` per trajectory for evaluations (recording.npz,
                         metrics.json, gains.csv: what ``stewart-pin evaluate`` writes;
                         the recording unless the spec's evaluate.recordings is false)
    runs/<run id>/INPUTS.json  what the run is made from (the spec's part that decides it)
    runs/<run id>/log.txt      everything the run printed
    runs/<run id>/DONE.json    the completion marker, written atomically and last: a run is
                               complete only once it exists (it holds the run's result,
                               the digest of its inputs and a checksum of both)
    runs/<run id>/FAILED.json  the cause of the run's last failure
    results.parquet      one row per run x evaluation (``rl.sweep.build_table``)

Stopped (Ctrl-C, a kill) and started again with the same command, a sweep skips every
complete run, resumes the trainings in progress from their checkpoints, and reruns the
searches and evaluations in progress (they have no checkpoint; each takes seconds to a
minute). A failed run is reported with its cause and does not stop the others; the runs
that need it are reported as blocked. Started with an edited spec, a sweep reruns only the
runs whose inputs changed (each old run directory is moved aside, ``<id>.stale-<session>``)
and extends trainings whose only change is a larger ``episodes``, from their checkpoints. ``stewart-pin sweep-report DIR`` writes the report.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import logging
import os
import signal
import sys
import time
import tomllib
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import tyro

from rl.experiment import PID_GAINS, ExperimentSpec, Run, SpecError, load_spec, spec_from_dict
from stewart_pin.outputs import atomic_write_bytes

DONE, FAILED, INPUTS = "DONE.json", "FAILED.json", "INPUTS.json"
RUN_FILES = (DONE, FAILED, INPUTS, "log.txt")
"""What the sweep itself writes into each run's directory."""
SWEEP_FILES = (
    "spec.toml",
    "specs",
    "sweep.jsonl",
    "runs",
    "results.parquet",
    "summary.json",
    "report.md",
    "*.png",
)
"""What a sweep's ``--out`` holds (with ``stewart-pin sweep-report``'s report, by default
written there): a folder of only these without a manifest is a sweep's."""


@dataclass
class Args:
    """Run an experiment spec (TOML) on Ray; run it again to resume."""

    spec: Annotated[Path, tyro.conf.Positional]
    """The experiment spec (e.g. rl/experiments/example.toml)."""
    out: Path = Path("out/sweep")
    """Output directory (see the module docstring); an existing one is resumed."""
    address: str | None = None
    """Address of an existing Ray cluster ('auto', or host:port; a 127.x one is joined on
    the loopback); default: start a local Ray here with --num-cpus, listening on 127.0.0.1
    only. A cluster with token authentication (Ray's default for one started by ray.init,
    or by ray start when ~/.ray/auth_token exists) needs RAY_AUTH_MODE=token here."""
    num_cpus: int | None = None
    """CPUs of the local Ray (default: all the machine's cores); one run per CPU."""
    sequential: bool = False
    """Run the runs one after another in this process, without Ray."""
    quiet: bool = False
    """No progress bar (failures and the summary are still printed)."""


# ---------------------------------------------------------------------- one run
def run_dir(out: Path, run_id: str) -> Path:
    return Path(out) / "runs" / run_id


def is_complete(out: Path, run: Run, spec: ExperimentSpec) -> bool:
    """A run is complete once its DONE.json (written atomically, last) is there, whole, and
    made from the same inputs (:meth:`ExperimentSpec.run_digest`; for a training also the
    same number of episodes), with its checksum and values intact (:func:`done_problem`)."""
    try:
        done = json.loads((run_dir(out, run.id) / DONE).read_text())
    except (OSError, ValueError):
        return False
    if not isinstance(done, dict) or done_problem(done) is not None:
        return False
    if done.get("run_id") != run.id or done.get("digest") != spec.run_digest(run):
        return False
    return (
        run.kind != "train"
        or done.get("episodes") == spec.train_args(run.case, run.seed, Path(".")).episodes
    )


def done_problem(done: dict[str, Any]) -> str | None:
    """Why a DONE.json read back is not to be trusted (None: it is the result written).

    It carries a checksum (``sha256``) of its content, which holds the digest of the
    inputs that made it (``digest``); a marker without one (from before markers carried
    it), or whose content fails it (edited, damaged), is no proof of completion: the run
    is done again. Its values pass the checks of a fresh result (:func:`result_problem`).
    """
    from rl.rollout import checksum

    if "sha256" not in done:
        return "carries no checksum"
    if done["sha256"] != checksum({k: v for k, v in done.items() if k != "sha256"}):
        return "fails its checksum (edited or damaged)"
    return result_problem(done)


def result_problem(result: dict[str, Any]) -> str | None:
    """Why a run's result cannot be right, None if it can: every max |e| six finite values
    in the plausible range (:func:`rl.rollout.max_abs_error_problem`), a search's gains
    six finite non-negative values each, a training's policy one of its two files."""
    from rl.rollout import max_abs_error_problem

    kind = result.get("kind")
    if kind == "eval":
        rows = result.get("rows")
        if not isinstance(rows, list) or not rows:
            return "holds no rows"
        for k, row in enumerate(rows):
            if not isinstance(row, dict):
                return f"row {k} is no object"
            err = [row.get(f"max_abs_error_m_{i + 1}") for i in range(6)]
            problem = max_abs_error_problem(err)
            if problem is not None:
                return f"row {k}: max_abs_error_m {problem}"
    elif kind == "search":
        for name in ("kp", "ki", "kd"):
            try:
                g = np.asarray(result.get(name), dtype=float)
            except (TypeError, ValueError):
                return f"{name} {result.get(name)!r} is not six numbers"
            if g.shape != (6,) or not np.all(np.isfinite(g)) or np.any(g < 0):
                return f"{name} {result.get(name)!r} is not six finite values >= 0"
    elif kind == "train":
        if result.get("policy") not in ("policy.pt", "best_policy.pt"):
            return f"policy {result.get('policy')!r} is not policy.pt or best_policy.pt"
    else:
        return f"kind {kind!r} is not train, search or eval"
    return None


def _untrusted_marker(out: Path, run: Run) -> str | None:
    """Why the run's DONE.json, if there is one, is not trusted (None: none, or trusted)."""
    path = run_dir(out, run.id) / DONE
    if not path.exists():
        return None
    try:
        done = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        return f"cannot be read ({exc})"
    return "is no JSON object" if not isinstance(done, dict) else done_problem(done)


def set_aside_if_stale(out: Path, run: Run, spec: ExperimentSpec, session: str) -> Path | None:
    """Move a run directory made from other inputs (a changed spec) out of the way, so the
    run starts afresh and nothing of the old one is lost; the new place, or None. A training
    whose only change is its episode count is kept: it resumes from its checkpoint."""
    d = run_dir(out, run.id)
    try:
        made_from = json.loads((d / INPUTS).read_text())["digest"]
    except (OSError, ValueError, KeyError):
        if not d.exists():
            return None
        made_from = None
    if made_from == spec.run_digest(run):
        return None
    aside = d.with_name(f"{d.name}.stale-{session}")
    d.rename(aside)
    return aside


def execute(spec_source: str, run: dict[str, Any], out: str) -> dict[str, Any]:
    """Execute one run (in a Ray worker or in-process) and write its DONE.json last."""
    spec = spec_from_dict(tomllib.loads(spec_source), spec_source)
    r = Run(**{**run, "deps": tuple(run["deps"])})
    d = run_dir(Path(out), r.id)
    d.mkdir(parents=True, exist_ok=True)
    digest = spec.run_digest(r)
    inputs = {"digest": digest, "inputs": spec.run_inputs(r)}
    atomic_write_bytes(d / INPUTS, json.dumps(inputs, indent=1, default=str).encode())
    (d / FAILED).unlink(missing_ok=True)
    (d / DONE).unlink(missing_ok=True)  # a training being extended is not complete
    t0 = time.perf_counter()
    with (d / "log.txt").open("a") as log:
        log.write(f"--- {time.strftime('%Y-%m-%d %H:%M:%S')} pid {os.getpid()}: {r.id}\n")
        log.flush()
        try:
            with contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
                result = EXECUTORS[r.kind](spec, r, d, Path(out))
        except BaseException as exc:
            tb = traceback.format_exc()
            log.write(tb)
            cause = {"run_id": r.id, "error": f"{type(exc).__name__}: {exc}", "traceback": tb}
            atomic_write_bytes(d / FAILED, json.dumps(cause, indent=1).encode())
            raise
    result.update(run_id=r.id, kind=r.kind, wall_s=time.perf_counter() - t0, digest=digest)
    problem = result_problem(result)
    if problem is not None:  # nothing implausible is marked complete
        cause = {"run_id": r.id, "error": f"its result {problem}"}
        atomic_write_bytes(d / FAILED, json.dumps(cause, indent=1).encode())
        raise RuntimeError(f"{r.id}: its result {problem}")
    from rl.rollout import checksum

    result["sha256"] = checksum(result)
    atomic_write_bytes(d / DONE, json.dumps(result, indent=1).encode())
    return result


def _train(spec: ExperimentSpec, run: Run, d: Path, out: Path) -> dict[str, Any]:
    import torch

    from rl.checkpoint import load
    from rl.train import RUN_DIR_FILES, train
    from stewart_pin.outputs import claim_run_dir

    torch.set_num_threads(1)
    args = spec.train_args(run.case, run.seed, d)
    command = f"stewart-pin sweep (run {run.id}, spec {spec.name!r})"
    # a training's directory, holding this run's own files too (made before train marks it)
    with claim_run_dir(d, "train", command, "--run-dir", (*RUN_DIR_FILES, *RUN_FILES)):
        pass
    rc = train(args, command=command)
    if rc != 0:
        raise RuntimeError(f"stewart-pin train exited with {rc}; see {d / 'log.txt'}")
    best = d / "best_policy.pt"
    policy = best if best.exists() else d / "policy.pt"
    extra = load(policy).get("extra", {})
    return {
        "policy": policy.name,
        "episodes": args.episodes,
        "selected_at_episode": extra.get("selected_at_episode"),
        "selection_rule": extra.get("selection_rule"),
        "selection_score": extra.get("selection_score"),
    }


def _selection_envs(spec: ExperimentSpec, case: int, d: Path) -> tuple[list[Any], list[Any]]:
    """The envs selection scores on (validation or, by the other rule, the case's own
    trajectory) and the paper PID's max |e| on each (on the 1 ms record grid, or the
    agent-step samples: ``ValidationSet.grid``)."""
    from rl.env import StewartPIDEnv
    from rl.rollout import fixed_gains_rollout
    from rl.train import env_kwargs

    args = spec.train_args(case, spec.seeds[0], d)
    if spec.selection == "validation":
        trajs = args.validation.trajectories(case, args.duration_s)
    else:
        trajs = spec.trajectory_sets[spec.test].trajectories(case, args.duration_s)
    envs, bases = [], []
    record = args.validation.grid == "record"  # the test metric's 1 ms grid
    for traj in trajs:
        env = StewartPIDEnv(**{**env_kwargs(args), "trajectory": traj}, record=record)
        envs.append(env)
        bases.append(fixed_gains_rollout(env, *PID_GAINS).max_abs_error_m(traj.motion_start_s))
    return envs, bases


def _search(spec: ExperimentSpec, run: Run, d: Path, out: Path) -> dict[str, Any]:
    from rl.search import best_fixed_gains
    from rl.selection import SELECTION_RULES

    envs, bases = _selection_envs(spec, run.case, d)
    found = best_fixed_gains(envs, bases, spec.search_config())
    atomic_write_bytes(d / "search.json", json.dumps(found.evaluations, indent=1).encode())
    return {
        "kp": found.kp.tolist(),
        "ki": found.ki.tolist(),
        "kd": found.kd.tolist(),
        "selection_rule": SELECTION_RULES[spec.selection],
        "selection_score": 1.0 - found.score,
        "search_runs": len(found.evaluations),
    }


def _controller(
    spec: ExperimentSpec, run: Run, out: Path
) -> tuple[dict[str, Any], Callable[[Any], Any], dict[str, Any]]:
    """(env kwargs, act(env) -> Rollout, extra row fields) of the run's controller."""
    from rl.rollout import fixed_gains_rollout, rollout
    from rl.train import env_kwargs

    kwargs = env_kwargs(spec.train_args(run.case, run.seed or 0, Path(".")))
    if run.controller == "ddpg_pid":
        from rl.compare import load_policy_env

        train_dir = run_dir(out, run.deps[0])
        done = json.loads((train_dir / DONE).read_text())
        agent, _, kwargs = load_policy_env(train_dir / done["policy"])
        return (
            kwargs,
            (lambda env: rollout(env, agent.policy)),
            {"selected_at_episode": done["selected_at_episode"]},
        )
    if run.controller == "best_fixed":
        done = json.loads((run_dir(out, run.deps[0]) / DONE).read_text())
        gains = (np.array(done["kp"]), np.array(done["ki"]), np.array(done["kd"]))
        return kwargs, (lambda env: fixed_gains_rollout(env, *gains)), {}
    if run.controller != "pid":  # a controller the env resolves by name (model-based)
        kwargs = {**kwargs, "controller": run.controller, "controller_params": nominal_model()}
    return kwargs, (lambda env: fixed_gains_rollout(env, *PID_GAINS)), {}


def nominal_model() -> dict[str, Any]:
    """A model-based controller's model of the plant: the nominal (calibrated) actuator and
    inertia, whatever plant it runs on. Without it the simulator would hand the controller
    the perturbed plant's own parameters, i.e. retune it to every variant."""
    from stewart_pin.hydraulics import ActuatorParams
    from stewart_pin.params import Inertia

    return {
        "actuator": dataclasses.asdict(ActuatorParams()),
        "inertia": dataclasses.asdict(Inertia()),
    }


def _evaluate(spec: ExperimentSpec, run: Run, d: Path, out: Path) -> dict[str, Any]:
    from rl.env import StewartPIDEnv
    from rl.evaluate import write_gains_csv
    from stewart_pin.plots import plot_run

    duration = spec.train_args(run.case, 0, d).duration_s
    kwargs, act, extra = _controller(spec, run, out)
    assert run.plant is not None and run.trajectory_set is not None  # an evaluation
    plant = spec.plants[run.plant].simulator_kwargs()
    rows = []
    for k, traj in enumerate(
        spec.trajectory_sets[run.trajectory_set].trajectories(run.case, duration)
    ):
        env = StewartPIDEnv(
            **{**kwargs, "trajectory": traj, "simulator_kwargs": plant}, record=True
        )
        ro = act(env)
        rec = ro.recording
        start = traj.motion_start_s
        rec.config["controller"] = {"name": run.controller, "seed": run.seed, "plant": run.plant}
        sub = d / f"traj{k}"
        sub.mkdir(exist_ok=True)
        if spec.evaluate.recordings:
            rec.save(sub / "recording.npz")
        if spec.evaluate.figures:
            plot_run(rec, sub, start_s=start)
        metrics = rec.metrics(start)
        metrics.update(terminated=ro.terminated, failure=ro.failure)
        atomic_write_bytes(sub / "metrics.json", json.dumps(metrics, indent=2).encode())
        if run.controller == "ddpg_pid":
            write_gains_csv(ro, sub / "gains.csv")
        row = {
            "trajectory_index": k,
            "trajectory": traj.name,
            "terminated": bool(ro.terminated),
            "failure": ro.failure or "",
            **extra,
        }
        err = np.asarray(metrics["max_abs_error_m"])
        signed = np.asarray(metrics["signed_peak_error_m"])
        row.update({f"max_abs_error_m_{i + 1}": float(err[i]) for i in range(6)})
        row.update({f"signed_peak_error_m_{i + 1}": float(signed[i]) for i in range(6)})
        rows.append(row)
    return {"rows": rows}


EXECUTORS: dict[str, Callable[[ExperimentSpec, Run, Path, Path], dict[str, Any]]] = {
    "train": _train,
    "search": _search,
    "eval": _evaluate,
}


# ---------------------------------------------------------------------- the table
def build_table(spec: ExperimentSpec, out: Path) -> Any:
    """One row per run x evaluation, from the complete runs' DONE.json (pandas DataFrame).

    ``kind == "evaluation"``: a controller on one trajectory and plant; ``role`` is 'test'
    (the test set, nominal plant), 'plant' (the test set, a perturbed plant) or 'heldout'
    (another set, nominal plant); ``reduction_i`` = 1 - e_i / e_i(PID) against the PID row
    of the same case, trajectory and plant, ``worst_reduction`` their minimum (-inf when the
    controller's run ended early). ``kind == "learning"``: a training run's periodic
    evaluations (its eval.csv): ``val_score`` (the validation rule's score, used for
    selection) and ``test_worst_reduction`` (on the test trajectory: learning curves only,
    never selection).
    """
    import pandas as pd

    from rl.selection import SELECTION_RULES

    rows = []
    for run in spec.runs():
        if not is_complete(out, run, spec):
            continue
        done = json.loads((run_dir(out, run.id) / DONE).read_text())
        base = {
            "run_id": run.id,
            "case": run.case,
            "seed": -1 if run.seed is None else run.seed,
            "selection_rule": SELECTION_RULES[spec.selection],
        }
        if run.kind == "eval":
            role = (
                "heldout"
                if run.trajectory_set != spec.test
                else ("test" if run.plant == "nominal" else "plant")
            )
            for r in done["rows"]:
                rows.append(
                    {
                        **base,
                        "kind": "evaluation",
                        "controller": run.controller,
                        "trajectory_set": run.trajectory_set,
                        "plant": run.plant,
                        "role": role,
                        "wall_s": done["wall_s"],
                        **r,
                    }
                )
        elif run.kind == "train":
            eval_csv = run_dir(out, run.id) / "eval.csv"
            curve = pd.read_csv(eval_csv) if eval_csv.exists() else pd.DataFrame()
            for r in curve.to_dict("records"):
                rows.append(
                    {
                        **base,
                        "kind": "learning",
                        "controller": "ddpg_pid",
                        "episode": int(r["episode"]),
                        "train_wall_s": r["wall_s"],
                        "val_score": r.get("val_score", np.nan),
                        "test_worst_reduction": r["min_reduction"],
                        "selected_at_episode": done.get("selected_at_episode"),
                    }
                )
    table = pd.DataFrame(rows)
    if table.empty:
        return table
    ev = table["kind"] == "evaluation"
    err_cols = [f"max_abs_error_m_{i + 1}" for i in range(6)]
    key = ["case", "trajectory_set", "plant", "trajectory_index"]
    pid = table[ev & (table["controller"] == "pid")][key + err_cols]
    merged = table[ev].merge(pid, on=key, how="left", suffixes=("", "_pid"))
    red = 1.0 - merged[err_cols].to_numpy() / merged[[c + "_pid" for c in err_cols]].to_numpy()
    red[merged["terminated"].to_numpy(dtype=bool)] = -np.inf
    for i in range(6):
        table.loc[ev, f"reduction_{i + 1}"] = red[:, i]
    table.loc[ev, "worst_reduction"] = red.min(axis=1)
    return table


def write_table(spec: ExperimentSpec, out: Path) -> Path | None:
    """results.parquet, written atomically (None when no run is complete yet)."""
    table = build_table(spec, out)
    if table.empty:
        return None
    buffer = io.BytesIO()
    table.to_parquet(buffer, index=False)
    path = Path(out) / "results.parquet"
    atomic_write_bytes(path, buffer.getvalue())
    return path


# ---------------------------------------------------------------------- the driver
class _Log:
    """sweep.jsonl: one JSON line per event (appended and flushed at once)."""

    def __init__(self, path: Path):
        self.f = path.open("a")
        now = time.time()
        micro = int(now * 1e6) % 1_000_000  # two sessions in one second stay apart
        self.session = (
            f"{time.strftime('%Y%m%dT%H%M%S', time.localtime(now))}.{micro:06d}-{os.getpid()}"
        )

    def __call__(self, event: str, run_id: str | None = None, **fields: Any) -> None:
        line = {"t": time.time(), "session": self.session, "event": event, "run": run_id, **fields}
        self.f.write(json.dumps(line) + "\n")
        self.f.flush()

    def close(self) -> None:
        self.f.close()


#: Ray's single-machine mode (the default on macOS and Windows): with it off, Ray resolves
#: a node address of 127.0.0.1 to the machine's network address and binds its gRPC servers
#: (GCS, raylet, object manager, every worker) on all interfaces; with it on, every server
#: of a local Ray listens on the loopback interface (tests/test_sweep_ray_network.py).
RAY_CLUSTER_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


def is_loopback_address(address: str) -> bool:
    """Whether a Ray address ('host:port', '[v6]:port' or 'host') is this machine's loopback."""
    host = address.split("://", 1)[-1]
    if host.startswith("["):
        host = host[1 : host.find("]")]
    elif host.count(":") == 1:
        host = host.split(":")[0]
    return host in ("localhost", "::1") or host.startswith("127.")


@contextlib.contextmanager
def ray_on_loopback() -> Any:
    """Within: Ray in its single-machine mode, so that a Ray started (or joined) here binds
    and connects on 127.0.0.1 only. Sets the environment variable that Ray reads at import
    (inherited by the Ray processes started within) and Ray's constant if Ray is imported
    already; both are restored on exit."""
    previous = os.environ.get(RAY_CLUSTER_ENV)
    os.environ[RAY_CLUSTER_ENV] = "0"
    from ray._private import ray_constants

    constant = ray_constants.ENABLE_RAY_CLUSTER
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = constant
        if previous is None:
            os.environ.pop(RAY_CLUSTER_ENV, None)
        else:
            os.environ[RAY_CLUSTER_ENV] = previous


def init_local_ray(num_cpus: int | None = None, **kwargs: Any) -> Any:
    """Start a Ray on this machine whose servers all listen on 127.0.0.1 (no dashboard, no
    usage statistics); ``ray.init``'s context. ``num_cpus`` defaults to the machine's cores."""
    import ray

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    options: dict[str, Any] = {
        "num_cpus": num_cpus or os.cpu_count(),
        "include_dashboard": False,
        "log_to_driver": False,
        "logging_level": logging.ERROR,
        "object_store_memory": 256 * 1024**2,
        **kwargs,
    }
    with ray_on_loopback():
        return ray.init(_node_ip_address="127.0.0.1", **options)


class _RayPool:
    """Runs as Ray tasks, one CPU each; at most as many running as the cluster has CPUs."""

    def __init__(self, address: str | None, num_cpus: int | None):
        import ray

        self.ray = ray
        self.started = not ray.is_initialized()
        if self.started and address is None:
            init_local_ray(num_cpus)
        elif self.started and address is not None:
            # a cluster on this machine's loopback is joined on the loopback (else Ray
            # would look for it at the machine's network address)
            join = ray_on_loopback() if is_loopback_address(address) else contextlib.nullcontext()
            with join:
                ray.init(address=address, log_to_driver=False, logging_level=logging.ERROR)
        self.address = ray.get_runtime_context().gcs_address
        self.slots = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self.remote = ray.remote(num_cpus=1, max_retries=0)(execute)
        self.refs: dict[Any, str] = {}

    def submit(self, spec: ExperimentSpec, run: Run, out: Path) -> None:
        self.refs[self.remote.remote(spec.source, run.to_dict(), str(out))] = run.id

    def wait(self, timeout_s: float) -> list[tuple[str, dict | None, BaseException | None]]:
        if not self.refs:
            return []
        ready, _ = self.ray.wait(list(self.refs), num_returns=1, timeout=timeout_s)
        results: list[tuple[str, dict | None, BaseException | None]] = []
        for ref in ready:
            run_id = self.refs.pop(ref)
            try:
                results.append((run_id, self.ray.get(ref), None))
            except Exception as exc:  # the task's exception, or its worker's death
                results.append((run_id, None, exc))
        return results

    def stop(self) -> list[str]:
        """Kill the running tasks (their workers); the ids of the runs stopped."""
        stopped = list(self.refs.values())
        for ref in self.refs:
            self.ray.cancel(ref, force=True)
        for ref in self.refs:  # wait until each worker is gone: none may write on after this
            with contextlib.suppress(Exception):
                self.ray.get(ref, timeout=60)
        self.refs.clear()
        return stopped

    def close(self) -> None:
        if self.started:
            self.ray.shutdown()


class _SequentialPool:
    """The same runs one after another in this process (no Ray): the speed-up's baseline."""

    slots = 1

    def __init__(self) -> None:
        self.queue: list[tuple[ExperimentSpec, Run, Path]] = []
        self.current: str | None = None

    def submit(self, spec: ExperimentSpec, run: Run, out: Path) -> None:
        self.queue.append((spec, run, out))

    def wait(self, timeout_s: float) -> list[tuple[str, dict | None, BaseException | None]]:
        if not self.queue:
            return []
        spec, run, out = self.queue.pop(0)
        self.current = run.id
        try:
            return [(run.id, execute(spec.source, run.to_dict(), str(out)), None)]
        except Exception as exc:
            return [(run.id, None, exc)]
        finally:
            self.current = None

    def stop(self) -> list[str]:
        return [self.current] if self.current else []

    def close(self) -> None:
        pass


@dataclass
class SweepState:
    """What the driver knows: every run's status and timings (passed to ``on_tick``)."""

    status: dict[str, str]
    """run id -> 'pending' | 'running' | 'done' | 'failed' | 'blocked'."""
    started_s: dict[str, float] = dataclasses.field(default_factory=dict)
    wall_s: dict[str, float] = dataclasses.field(default_factory=dict)
    causes: dict[str, str] = dataclasses.field(default_factory=dict)

    def count(self, status: str) -> int:
        return sum(1 for s in self.status.values() if s == status)

    def eta_s(self, kinds: Mapping[str, str], slots: int) -> float | None:
        """Seconds left: mean wall time of each kind's finished runs over what is left,
        shared by ``slots`` workers; None while a kind left to run has no finished run."""
        means = {}
        for kind in set(kinds.values()):
            walls = [w for r, w in self.wall_s.items() if kinds[r] == kind]
            means[kind] = float(np.mean(walls)) if walls else None
        left, now = 0.0, time.monotonic()
        for r, s in self.status.items():
            if s not in ("pending", "running"):
                continue
            mean = means[kinds[r]]
            if mean is None:
                return None
            left += mean - (now - self.started_s[r] if s == "running" else 0.0)
        return max(left, 0.0) / slots


def _cause(exc: BaseException | None, out: Path, run_id: str) -> str:
    try:
        return json.loads((run_dir(out, run_id) / FAILED).read_text())["error"]
    except (OSError, ValueError, KeyError):
        text = str(exc).strip().splitlines()
        return text[-1] if text else type(exc).__name__


def _fmt_s(seconds: float | None) -> str:
    if seconds is None:
        return "?"
    m, s = divmod(int(seconds), 60)
    return f"{m // 60}h{m % 60:02d}m" if m >= 60 else f"{m}m{s:02d}s"


def run_sweep(
    spec: ExperimentSpec,
    out: Path,
    address: str | None = None,
    num_cpus: int | None = None,
    sequential: bool = False,
    quiet: bool = False,
    on_tick: Callable[[SweepState], None] | None = None,
) -> int:
    """Run (or resume) every run of ``spec`` into ``out``; 0 if all complete, 1 if some
    failed or are blocked by a failure, 130 if stopped (KeyboardInterrupt)."""
    from stewart_pin.outputs import OutputError, claim_run_dir, fail

    claim = claim_run_dir(
        Path(out), "sweep", f"stewart-pin sweep ({spec.name!r})", "--out", SWEEP_FILES
    )
    try:  # checked and locked before any work: a second sweep into it is refused
        with claim as held:
            return _run_sweep(spec, held.resolve(), address, num_cpus, sequential, quiet, on_tick)
    except OutputError as exc:
        return fail("sweep", exc)


def _run_sweep(
    spec: ExperimentSpec,
    out: Path,
    address: str | None,
    num_cpus: int | None,
    sequential: bool,
    quiet: bool,
    on_tick: Callable[[SweepState], None] | None,
) -> int:
    from tqdm import tqdm

    log = _Log(out / "sweep.jsonl")
    # the spec of every session is kept; spec.toml is the latest
    atomic_write_bytes(out / "specs" / f"{log.session}.toml", spec.source.encode())
    atomic_write_bytes(out / "spec.toml", spec.source.encode())
    runs = spec.runs()
    kinds = {r.id: r.kind for r in runs}
    # seed by seed: first what needs no training (the search, PID and fixed-gain
    # evaluations), then each seed's trainings (all cases) and, as soon as they are done,
    # that seed's evaluations before the next seed's trainings; a sweep stopped early
    # thus leaves whole seeds, every controller evaluated
    rank = {s: k for k, s in enumerate(spec.seeds)}
    queue = sorted(
        runs,
        key=lambda r: (
            -1
            if r.seed is None or (r.controller != "ddpg_pid" and r.kind != "train")
            else rank[r.seed],
            ("search", "train", "eval").index(r.kind),
        ),
    )
    state = SweepState({r.id: "pending" for r in runs})
    for r in runs:
        marker = _untrusted_marker(out, r)
        if marker is not None:
            print(
                f"warning: {run_dir(out, r.id) / DONE} {marker}; the run is done again",
                file=sys.stderr,
            )
            log("untrusted", r.id, reason=marker)
        if is_complete(out, r, spec):
            state.status[r.id] = "done"
            state.wall_s[r.id] = json.loads((run_dir(out, r.id) / DONE).read_text())["wall_s"]
            log("skip", r.id, reason="complete")
        else:
            aside = set_aside_if_stale(out, r, spec, log.session)
            if aside is not None:
                log("stale", r.id, moved_to=str(aside.relative_to(out)))
    log("sweep", spec=spec.name, runs=len(runs), complete=state.count("done"))
    t0 = time.monotonic()
    pool = _SequentialPool() if sequential else _RayPool(address, num_cpus)
    where = getattr(pool, "address", None)
    log("pool", pool="sequential" if sequential else "ray", address=where, slots=pool.slots)
    if not quiet and where is not None:
        print(f"{spec.name}: on Ray at {where}, {pool.slots} run(s) at a time", flush=True)
    handlers = _stop_on_signals()
    # a progress bar on a terminal; one line per finished run in a log file
    lines = not quiet and not sys.stderr.isatty()
    bar = tqdm(
        total=len(runs),
        initial=state.count("done"),
        desc=f"sweep {spec.name}",
        unit="run",
        disable=quiet or lines,
        dynamic_ncols=True,
    )
    interrupted = False
    try:
        while True:
            for r in runs:
                if state.status[r.id] == "pending" and any(
                    state.status[d] in ("failed", "blocked") for d in r.deps
                ):
                    state.status[r.id] = "blocked"
                    log("blocked", r.id, by=[d for d in r.deps if state.status[d] != "done"])
                    bar.update(1)
            running = state.count("running")
            for r in queue:
                if running >= pool.slots:
                    break
                if state.status[r.id] == "pending" and all(
                    state.status[d] == "done" for d in r.deps
                ):
                    pool.submit(spec, r, out)
                    state.status[r.id] = "running"
                    state.started_s[r.id] = time.monotonic()
                    log("start", r.id)
                    running += 1
            if running == 0:
                break
            finished = []
            for run_id, result, exc in pool.wait(timeout_s=0.5):
                finished.append(run_id)
                if result is not None:
                    state.status[run_id] = "done"
                    state.wall_s[run_id] = result["wall_s"]
                    log("done", run_id, wall_s=result["wall_s"])
                else:
                    state.status[run_id] = "failed"
                    state.causes[run_id] = _cause(exc, out, run_id)
                    if not (run_dir(out, run_id) / FAILED).exists():  # the worker died
                        atomic_write_bytes(
                            run_dir(out, run_id) / FAILED,
                            json.dumps({"run_id": run_id, "error": state.causes[run_id]}).encode(),
                        )
                    log("failed", run_id, cause=state.causes[run_id])
                    bar.write(f"FAILED {run_id}: {state.causes[run_id]}")
                bar.update(1)
            progress = (
                f"done {state.count('done')}/{len(runs)} running {state.count('running')} "
                f"failed {state.count('failed') + state.count('blocked')} "
                f"ETA {_fmt_s(state.eta_s(kinds, pool.slots))}"
            )
            bar.set_postfix_str(progress)
            if lines and finished:
                print(f"{time.strftime('%H:%M:%S')} {', '.join(finished)}: {progress}", flush=True)
            if on_tick is not None:
                on_tick(state)
    except KeyboardInterrupt:
        interrupted = True
        for run_id in pool.stop():
            state.status[run_id] = "pending"
            log("stopped", run_id)
    finally:
        for signum, handler in handlers.items():
            signal.signal(signum, handler)
        bar.close()
        pool.close()
        table = write_table(spec, out)
        log(
            "end",
            wall_s=time.monotonic() - t0,
            interrupted=interrupted,
            done=state.count("done"),
            failed=state.count("failed"),
        )
        log.close()
    n = len(runs)
    print(
        f"{spec.name}: {state.count('done')}/{n} runs complete, {state.count('failed')} failed, "
        f"{state.count('blocked')} blocked, in {_fmt_s(time.monotonic() - t0)}"
        + (f"; table {table}" if table else "")
    )
    for run_id, cause in state.causes.items():
        print(f"  failed {run_id}: {cause} (log: {run_dir(out, run_id) / 'log.txt'})")
    if interrupted:
        print("stopped: run the same command to resume (complete runs are skipped)")
        return 130
    return 1 if state.count("failed") or state.count("blocked") else 0


def _stop_on_signals() -> dict[int, Any]:
    """Ctrl-C and SIGTERM (a plain ``kill``) stop the sweep the same way: running runs are
    killed, the table written, the stop logged. SIGINT is set explicitly because a
    background job (``cmd &``) inherits it ignored. Installed after ``ray.init``, which sets
    a SIGTERM handler of its own that exits at once. Only from the main thread."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}

    def stop(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    # the handlers replaced, to restore when the sweep ends
    return {
        signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler),
        signal.SIGTERM: signal.signal(signal.SIGTERM, stop),
    }


MAX_NUM_CPUS = 1024
"""Most CPUs of the local Ray (``--num-cpus``): one worker process, with its own copy of
the plant and learner, per CPU; a bound against a typo, not a machine's size."""
RAY_CONNECT_TIMEOUT_S = 10.0
"""How long ``--address host:port`` may take to accept a TCP connection, and then to
complete a gRPC (HTTP/2) handshake as a Ray GCS does: ``ray.init`` itself retries an
address that does not answer as a GCS without end, deaf to Ctrl-C for 30 s at a time."""


class RayConnectError(RuntimeError):
    """The cluster of ``--address`` cannot be reached or joined in time (one line)."""


def check_address(address: str, timeout_s: float = RAY_CONNECT_TIMEOUT_S) -> None:
    """RayConnectError unless a TCP connection to ``host:port`` opens within ``timeout_s``
    ('auto' and ``ray://`` addresses are Ray's to find)."""
    import socket

    if address == "auto" or "://" in address:
        return
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or not 0 < int(port) < 65536:
        raise RayConnectError(f"--address {address!r} must be 'auto' or host:port (port 1-65535)")
    host = host.strip("[]") or "127.0.0.1"
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        raise RayConnectError(
            f"--address {address}: no Ray cluster answers there within {timeout_s:g} s "
            f"({exc.strerror or exc}); start one (ray start --head) or leave out --address"
        ) from None
    if os.environ.get("RAY_USE_TLS", "0").lower() in ("1", "true"):
        return  # a TLS cluster's handshake needs its certificates: Ray's to check
    try:
        import grpc  # grpcio: not among Ray's own requirements, so only where installed
    except ImportError:
        return

    target = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
    channel = grpc.insecure_channel(target)
    try:
        grpc.channel_ready_future(channel).result(timeout=timeout_s)
    except grpc.FutureTimeoutError:
        raise RayConnectError(
            f"--address {address}: something listens there but does not answer as a Ray "
            f"cluster (no gRPC handshake within {timeout_s:g} s); give the head's GCS port "
            "(ray start --head prints it) or leave out --address"
        ) from None
    finally:
        channel.close()


def check_options(args: Args) -> str | None:
    """What is wrong with the options (one line naming the value and its limit), or None."""
    from stewart_pin.outputs import OutputError, check_output_path

    if args.num_cpus is not None and not 1 <= args.num_cpus <= MAX_NUM_CPUS:
        return (
            f"--num-cpus must lie in [1, {MAX_NUM_CPUS}] (default: all cores), got {args.num_cpus}"
        )
    if args.num_cpus is not None and args.address is not None:
        return "--num-cpus is for the local Ray; a cluster joined by --address has its own CPUs"
    try:
        check_output_path(args.out, "--out")
    except OutputError as exc:
        return str(exc)
    return None


def main(argv: list[str]) -> int:
    args = tyro.cli(Args, args=argv)
    problem = check_options(args)
    try:
        if problem is not None:
            raise SpecError(problem)
        spec = load_spec(args.spec)
        if args.address is not None and not args.sequential:
            check_address(args.address)
    except (SpecError, RayConnectError) as exc:
        print(f"stewart-pin sweep: {exc}", file=sys.stderr)
        return 2
    try:
        return run_sweep(spec, args.out, args.address, args.num_cpus, args.sequential, args.quiet)
    except (RayConnectError, ConnectionError) as exc:
        print(f"stewart-pin sweep: cannot join the Ray cluster: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
