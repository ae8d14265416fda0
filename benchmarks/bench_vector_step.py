"""Where a vector-env step's time goes, against an earlier commit's code in the same process.

Loads ``stewart_pin/batch_kernels.py`` and ``rl/vector_env.py`` as they were at
``--baseline-commit`` (``git show``, into a temporary directory; they import today's
package, so the commit must be one whose two modules call today's kernels with their
signatures, e.g. 029f6d7, main before issue 11's third part) and times, interleaved over
``--repeat`` rounds, in CPU seconds of this process (per core; a busy machine slows both
sides alike), with 16 plants of case 2 from t = 5 s under fixed gains:

* the compiled agent step (:func:`stewart_pin.batch_kernels.advance_many_batched`): µs
  per plant-step, then and now, and whether the states are bit-identical;
* one batched right-hand side (:func:`stewart_pin.batch_kernels.rhs_batch`): µs per plant;
* the vector env's Python around the compiled call (the call skipped in both: states
  frozen) and its whole step (today's kernel in both): µs per 16-plant step.

Usage: ``taskset -c 0 nice -n 10 python benchmarks/bench_vector_step.py
[--baseline-commit 029f6d7] [--repeat 5]``.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
N = 16


def _module_at(commit: str, path: str, name: str, where: Path) -> ModuleType:
    text = subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{commit}:{path}"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    file = where / f"{name}.py"
    file.write_text(text)
    spec = importlib.util.spec_from_file_location(name, file)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _cpu(fn: Callable[[], Any], k: int) -> float:
    """CPU seconds per call of ``fn`` over ``k`` calls."""
    t0 = time.process_time()
    for _ in range(k):
        fn()
    return (time.process_time() - t0) / k


def _stepping(env: Any, actions: np.ndarray) -> Callable[[], Any]:
    return lambda: env.step(actions)


def kernel_rounds(old: ModuleType, repeat: int) -> dict[str, list[float]]:
    from rl.vector_env import StewartPIDVectorEnv
    from stewart_pin import batch_kernels as B
    from stewart_pin.simulator import END_STOP_FAILURE_M

    v = StewartPIDVectorEnv(N, case=2, agent_start_s=5.0)
    v.reset(seed=0)
    cfg = v._cfg
    v._gains[:] = np.array([8000.0, 0.1, 0.1])[None, :, None]
    blocks_per_step = v._mech_every * v._segments
    finals: dict[Any, np.ndarray] = {}

    def run(fn: Callable[..., Any], k: int) -> float:
        st, pid = v._states.copy(), v._pids.copy()
        m, h, diag = v._m_extra.copy(), v._h_extra.copy(), v._diag.copy()
        status, done, dl = np.zeros(N, np.int64), np.zeros(N, np.int64), np.zeros((N, 6))
        blocks = v._blocks.copy()

        def one() -> None:
            fn(
                st, pid, v._gains, v._refs, blocks, np.ones(N, bool), blocks_per_step,
                v._pid_every, v._mech_every, v._substeps, cfg.substep_s, cfg.pid_period_s,
                cfg.derivative_filter_s, cfg.current_limit_ma, v._modes, v._ff, v._ck, m, h,
                v._lp, v._pk, v._base, v._plat, v._leg0, v._pp, diag, cfg.end_stop_refine,
                cfg.end_stop_margin_m, END_STOP_FAILURE_M, status, done, dl,
            )  # fmt: skip
            blocks[:] += blocks_per_step

        t = _cpu(one, k)
        if not np.all(status == 0):
            raise RuntimeError(f"a plant failed in the benchmark: statuses {status}")
        finals[fn] = st
        return t / N

    # one right-hand side of 16 plants at the batch's start (today's rhs_batch)
    g = np.zeros(B.G_ROWS * B.NL)
    o = np.zeros(B.O_ROWS * B.NL)
    for j in range(N):
        for a in range(43):
            g[(B.GX + a) * B.NL + j] = v._states[j, a]
        for a in range(v._pk.shape[1]):
            g[(B.GP + a) * B.NL + j] = v._pk[j, a]
        for i in range(6):
            g[(B.G0 + i) * B.NL + j] = v._leg0[j, i]
            for c in range(3):
                g[(B.GB + 3 * i + c) * B.NL + j] = v._base[j, i, c]
                g[(B.GL + 3 * i + c) * B.NL + j] = v._plat[j, i, c]
        for a in range(7):
            g[(B.GPP + a) * B.NL + j] = v._pp[j, a]
        for a in range(36):
            g[(B.GME + a) * B.NL + j] = v._m_extra[j].ravel()[a]
    B.rhs_batch(g, o)
    run(old.advance_many_batched, 1)
    run(B.advance_many_batched, 1)
    out: dict[str, list[float]] = {"kernel then": [], "kernel now": [], "rhs": []}
    for _ in range(repeat):
        out["kernel then"].append(run(old.advance_many_batched, 30))
        out["kernel now"].append(run(B.advance_many_batched, 30))
        out["rhs"].append(_cpu(lambda: B.rhs_batch(g, o), 2000) / B.NL)
    same = np.array_equal(finals[old.advance_many_batched], finals[B.advance_many_batched])
    out["identical"] = [float(same)]
    return out


def env_rounds(old: ModuleType, repeat: int) -> dict[str, list[float]]:
    from rl.env import action_from_gains
    from rl.vector_env import StewartPIDVectorEnv

    envs = {
        "then": old.StewartPIDVectorEnv(N, case=2, agent_start_s=5.0),
        "now": StewartPIDVectorEnv(N, case=2, agent_start_s=5.0),
    }
    for e in envs.values():
        e.reset(seed=0)
    a = action_from_gains(8000.0, 0.1, 0.1, envs["now"].envs[0].gain_box).astype(np.float32)
    actions = np.tile(a, (N, 1))
    out: dict[str, list[float]] = {}
    for e in envs.values():
        _cpu(_stepping(e, actions), 3)
    for _ in range(repeat):
        for name, e in envs.items():
            e.reset(seed=0)
            out.setdefault(f"step {name}", []).append(_cpu(_stepping(e, actions), 40))
    for e in envs.values():  # the Python alone: the compiled call skipped
        e._fused_step = lambda active, failure: None
    for _ in range(repeat):
        for name, e in envs.items():
            out.setdefault(f"python {name}", []).append(_cpu(_stepping(e, actions), 1000))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline-commit", default="029f6d7")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-vector-step-") as tmp:
        where = Path(tmp)
        old_bk = _module_at(
            args.baseline_commit, "stewart_pin/batch_kernels.py", "_then_batch_kernels", where
        )
        old_env = _module_at(args.baseline_commit, "rl/vector_env.py", "_then_vector_env", where)
        k = kernel_rounds(old_bk, args.repeat)
        e = env_rounds(old_env, args.repeat)
    med = {name: float(np.median(v)) * 1e6 for name, v in {**k, **e}.items() if name != "identical"}
    then, now = med["kernel then"], med["kernel now"]
    print(f"baseline {args.baseline_commit}, {N} plants, medians of {args.repeat} rounds (CPU µs)")
    print(
        f"compiled agent step, per plant-step: then {then:7.1f}  now {now:7.1f}  ×{then / now:.2f}"
    )
    print(f"  states bit-identical: {bool(k['identical'][0])}")
    rhs = med["rhs"]
    print(f"batched right-hand side, per plant:  {rhs:7.2f}  (×80 per agent step: {80 * rhs:.1f})")
    for part in ("python", "step"):
        a, b = med[f"{part} then"], med[f"{part} now"]
        label = "env's Python (call skipped)" if part == "python" else "whole env step (kernel now)"
        print(
            f"{label}, per {N}-plant step: then {a:7.0f}  now {b:7.0f}  ×{a / b:.2f}"
            f"  ({a / N:.1f} -> {b / N:.1f} per plant-step)"
        )


if __name__ == "__main__":
    main()
