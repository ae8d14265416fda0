"""Live view: the simulator steps in (scaled) real time and the viewer follows.

Each agent step (0.02 s of simulated time) the platform, legs and closure markers are
placed at the simulated pose, the ghost at the trajectory's reference pose, and the
cylinders recoloured by tracking error or load pressure.  The loop sleeps so that
simulated time advances at ``speed`` × wall-clock time; when the simulator is slower
than that, it runs as fast as it can and the summary says so.

The controller is any rung of :mod:`stewart_pin.controllers` (the paper's fixed-gain
PID by default, ``pid+ff``, ``pid+ff+load``, with its own model of the plant if given),
or a trained DDPG-PID policy loaded through :mod:`rl.checkpoint` and acting through the
Gymnasium env it was trained for, on the controller it was trained on (the agent sees
only the Gymnasium API, as in training).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from stewart_pin.params import Geometry
from viz.replay import error_scale, pressure_scale
from viz.scene import StewartScene
from viz.server import ViewerError

if TYPE_CHECKING:
    from stewart_pin.controllers import Controller
    from stewart_pin.model import StewartModel
    from stewart_pin.simulator import Simulator
    from viz.replay import ColorScale

__all__ = ["LiveSummary", "run_live", "DEFAULT_LIVE_ERROR_SCALE_M"]

DEFAULT_LIVE_ERROR_SCALE_M = 5e-3
"""Top of the live error colour scale, m: the env's error normalisation (5 mm)."""


@dataclass(frozen=True)
class LiveSummary:
    """What a live run did."""

    simulated_s: float
    wall_s: float
    steps: int
    max_abs_error_m: float
    failure: str | None
    final_pose: np.ndarray
    """Platform pose shown last (x, y, z in m; φ, γ, θ in rad)."""
    final_reference_pose: np.ndarray
    """Reference pose shown last (the ghost)."""

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second (1 = real time)."""
        return self.simulated_s / self.wall_s if self.wall_s > 0 else float("inf")


def _live_scale(sim: Simulator, color_by: str, color_scale: float | None) -> ColorScale | None:
    """The colour scale of a live run: errors up to 5 mm, pressures up to p_s by default."""
    if color_by == "none":
        return None
    if color_by == "error":
        return error_scale(DEFAULT_LIVE_ERROR_SCALE_M if color_scale is None else color_scale)
    if color_by == "pressure":
        return pressure_scale(
            sim.actuator.supply_pressure_pa if color_scale is None else color_scale
        )
    raise ViewerError(f"--color-by must be one of error, pressure, none; got {color_by!r}")


def _leg_rgb(sim: Simulator, color_by: str, scale: ColorScale | None) -> np.ndarray | None:
    if scale is None:
        return None
    if color_by == "error":
        return scale.rgb(np.abs(sim.error_m))
    # Simulator state layout (stewart_pin.sim_kernels): p_A at 24:30, p_B at 30:36.
    return scale.rgb(sim.state[24:30] - sim.state[30:36])


class _PIDDriver:
    """The paper's fixed gains on a controller of the ladder, straight on the simulator."""

    def __init__(
        self,
        case: int,
        duration_s: float | None,
        geometry: Geometry,
        model: StewartModel,
        controller: Controller | str | None = None,
    ) -> None:
        from stewart_pin.simulator import Simulator
        from stewart_pin.trajectories import paper_case

        traj = (
            paper_case(case, geometry=geometry)
            if duration_s is None
            else paper_case(case, duration_s, geometry=geometry)
        )
        self.sim = Simulator(
            traj, geometry=geometry, record=False, model=model, controller=controller
        )
        self.failure: str | None = None

    def step(self) -> bool:
        from stewart_pin.simulator import SimulationError

        try:
            self.sim.step()
        except SimulationError as exc:
            self.failure = str(exc)
            return False
        return not self.sim.done

    def close(self) -> None:
        """Nothing to release: the simulator holds no file or socket."""


class _PolicyDriver:
    """A trained policy acting through the Gymnasium env it was trained for.

    ``case`` and ``duration_s`` (when given) override the env's own, so a policy can be
    watched on the other case.
    """

    def __init__(self, policy: Path, case: int | None, duration_s: float | None):
        if not policy.is_file():
            raise ViewerError(f"policy file {policy} does not exist")
        from rl.checkpoint import CheckpointError
        from rl.compare import load_policy_env

        try:
            self.agent, self.env, kwargs = load_policy_env(policy)
        except CheckpointError as exc:
            raise ViewerError(f"policy file {policy}: {exc}") from None
        overrides: dict[str, float] = {}
        if case is not None and kwargs.get("case", 1) != case:
            overrides["case"] = case
        if duration_s is not None:
            overrides["duration_s"] = duration_s
        if overrides:
            from rl.env import StewartPIDEnv

            try:
                self.env = StewartPIDEnv(**{**kwargs, **overrides})
            except ValueError as exc:  # e.g. a --duration-s that ends before the agent starts
                raise ViewerError(f"policy file {policy} with {overrides}: {exc}") from None
        self.obs, _ = self.env.reset(seed=0)
        self.failure: str | None = None

    @property
    def sim(self) -> Simulator:
        sim = self.env.simulator
        assert sim is not None  # reset() in __init__ built it
        return sim

    def step(self) -> bool:
        action = self.agent.policy(self.obs)
        self.obs, _, terminated, truncated, info = self.env.step(action)
        if terminated:
            self.failure = info.get("failure", "terminated")
        return not (terminated or truncated)

    def close(self) -> None:
        """Close the policy's env."""
        self.env.close()


def run_live(
    scene: StewartScene,
    case: int | None = None,
    policy: Path | None = None,
    duration_s: float | None = None,
    speed: float = 1.0,
    color_by: str = "error",
    color_scale: float | None = None,
    geometry: Geometry | None = None,
    max_steps: int | None = None,
    progress: bool = True,
    controller: Controller | str | None = None,
) -> LiveSummary:
    """Simulate and show until the trajectory ends (or ``max_steps`` agent steps).

    ``case``: the paper's case (default 1 under PID; a policy's own case under a policy).
    ``controller``: a :class:`~stewart_pin.controllers.Controller` or its name for the
    fixed-gain run (ignored under a policy, which runs on the controller it was trained on).
    """
    if not speed > 0:
        raise ViewerError(f"--speed must be > 0; got {speed}")
    geometry = Geometry() if geometry is None else geometry
    driver: _PIDDriver | _PolicyDriver
    if policy is None:
        driver = _PIDDriver(
            1 if case is None else case, duration_s, geometry, scene.stewart, controller
        )
    else:
        driver = _PolicyDriver(Path(policy), case, duration_s)
    sim = driver.sim
    n_total = int(round(sim.trajectory.duration_s / sim.config.agent_step_s))
    if max_steps is not None:
        n_total = min(n_total, max_steps)
    bar = None
    try:
        scale = _live_scale(sim, color_by, color_scale)
        if scale is not None:
            scene.set_legend(scale)
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=n_total, desc="live", unit="step", leave=False)
        scene.show(sim.state[0:6], sim.trajectory.pose(sim.t_s), _leg_rgb(sim, color_by, scale))
        start = time.monotonic()
        t0 = sim.t_s
        steps, worst = 0, 0.0
        running = True
        while running and steps < n_total:
            running = driver.step()
            sim = driver.sim
            steps += 1
            worst = max(worst, float(np.max(np.abs(sim.error_m))))
            pose = sim.trajectory.pose(sim.t_s)
            scene.show(sim.state[0:6], pose, _leg_rgb(sim, color_by, scale))
            if bar is not None:
                bar.update(1)
            lag = start + (sim.t_s - t0) / speed - time.monotonic()
            if lag > 0:
                time.sleep(lag)
    finally:  # Ctrl-C or an error included: the bar and the driver's env are released
        if bar is not None:
            bar.close()
        driver.close()
    wall = time.monotonic() - start
    summary = LiveSummary(
        sim.t_s - t0,
        wall,
        steps,
        worst,
        driver.failure,
        np.array(sim.state[0:6]),
        np.asarray(sim.trajectory.pose(sim.t_s), dtype=float),
    )
    print(
        f"live: {summary.simulated_s:.3g} s simulated in {wall:.3g} s wall "
        f"({summary.real_time_factor:.2f}x real time, asked {speed:g}x), "
        f"max |e| = {worst * 1e3:.3g} mm under {sim.controller.name}"
        + (f"; stopped: {driver.failure}" if driver.failure else "")
    )
    return summary
