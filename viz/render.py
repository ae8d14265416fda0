"""Gymnasium rendering of ``StewartPID-v0``: an RGB image of the platform, or meshcat.

:func:`platform_rgb` draws the platform at a pose (base and platform hinge hexagons, the
six legs coloured by their position error, the reference pose as a dashed ghost) with
matplotlib's Agg canvas, no window: the env's ``render_mode="rgb_array"`` frames.
:class:`MeshcatEnvViewer` is ``render_mode="human"``: the Pinocchio scene of
:mod:`viz.scene` in a meshcat server on loopback, moved to every rendered state.

The env imports this module only when it renders (viz sits above rl; nothing imports it
at module import time).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from stewart_pin.kinematics import platform_hinges_world
from stewart_pin.params import Geometry

if TYPE_CHECKING:
    from stewart_pin.model import StewartModel

__all__ = ["platform_rgb", "MeshcatEnvViewer", "ERROR_COLOR_SCALE_M"]

ERROR_COLOR_SCALE_M = 5e-3
"""Leg colour: |error| from 0 (blue) to this (red), m."""


def platform_rgb(
    geometry: Geometry,
    pose: ArrayLike,
    reference_pose: ArrayLike | None = None,
    error_m: ArrayLike | None = None,
    title: str = "",
    size_px: tuple[int, int] = (480, 480),
) -> np.ndarray:
    """(height, width, 3) uint8 image of the platform at ``pose`` (x, y, z, φ, γ, θ)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    width, height = size_px
    dpi = 100
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    base = geometry.base_hinges_m
    top = platform_hinges_world(np.asarray(pose, float), geometry)

    def ring(points: np.ndarray, **kw: Any) -> None:
        closed = np.vstack([points, points[:1]])
        ax.plot(closed[:, 0], closed[:, 1], closed[:, 2], **kw)

    ring(base, color="0.35", lw=2.5)
    ring(top, color="tab:blue", lw=2.5)
    err = np.zeros(6) if error_m is None else np.abs(np.asarray(error_m, float))
    level = np.clip(err / ERROR_COLOR_SCALE_M, 0.0, 1.0)
    for i in range(6):
        color = (level[i], 0.2, 1.0 - level[i])
        ax.plot(*np.stack([base[i], top[i]]).T, color=color, lw=3.0)
    if reference_pose is not None:
        ring(
            platform_hinges_world(np.asarray(reference_pose, float), geometry),
            color="tab:green",
            lw=1.0,
            ls="--",
        )
    reach = 1.1 * max(geometry.base_radius_m, geometry.platform_radius_m)
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-reach, reach)
    ax.set_zlim(0.0, 2.0 * reach)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=20, azim=-60)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    if title:
        ax.set_title(title, fontsize=9)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()


class MeshcatEnvViewer:
    """A meshcat server on loopback showing one simulator's platform (``render_mode="human"``).

    ``show(pose, reference_pose)`` places the scene; :attr:`web_url` is the page to open,
    printed as ``{name} viewer: {url}`` (``name``: the env id it serves). The server starts
    at construction; :meth:`close` stops it and closes the socket to it.
    """

    def __init__(
        self,
        stewart_model: StewartModel,
        port: int | None = 0,
        host: str = "127.0.0.1",
        name: str = "StewartPID",
    ) -> None:
        from viz.scene import StewartScene
        from viz.server import MeshcatServer

        self.server = MeshcatServer(port=port, host=host)
        self.server.start()
        try:
            self.visualizer = self.server.visualizer()
            self.scene = StewartScene(stewart_model, self.visualizer)
            self.scene.set_camera()
        except Exception:
            self.server.close()
            raise
        print(f"{name} viewer: {self.server.web_url}", flush=True)

    @property
    def web_url(self) -> str:
        assert self.server.web_url is not None, "the server is not started"
        return self.server.web_url

    def show(self, pose: ArrayLike, reference_pose: ArrayLike | None = None) -> None:
        self.scene.show(np.asarray(pose, float), reference_pose)

    def close(self) -> None:
        """Stop the server; the visualizer's socket is closed with it."""
        self.server.close()
