"""Rendered frames of a SUMO episode: our top-down picture, drawn from SUMO's shapes.

This module owns :func:`sumo_frame`. SUMO's own screenshots need its GUI; instead each frame is
our plot (:func:`riskltl.vehicle.drawing.plot_frame`: the scenario's map and grid, the ego's body
and its trail) with SUMO's true vehicle and person rectangles on top (front bumper's centre,
angle clockwise from north: :func:`~riskltl.worlds.sumo.collisions.sumo_body`) and the signal as
SUMO shows it on the ego's approach. ``riskltl evaluate --sim sumo --render-seed S`` keeps them
(a strip of six and a GIF).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from riskltl.worlds.sumo.collisions import sumo_body
from riskltl.worlds.sumo.handle import EGO_ID

__all__ = ["sumo_frame", "FRAME_WIDTH_IN", "FRAME_DPI"]

#: Frame width [in] and resolution [dpi]: small frames (the strips go into the docs).
FRAME_WIDTH_IN = 5.0
FRAME_DPI = 64

_LIGHT = {"green": "tab:green", "yellow": "gold", "red": "tab:red"}


def _figure(semantic_map: Any) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    aspect = (semantic_map.y_max_m - semantic_map.y_min_m) / (semantic_map.x_max_m - semantic_map.x_min_m)
    height = float(np.clip(FRAME_WIDTH_IN * aspect + 0.6, 1.8, 8.0))
    fig = Figure(figsize=(FRAME_WIDTH_IN, height), dpi=FRAME_DPI)
    FigureCanvasAgg(fig)  # an off-screen canvas (no pyplot, no GUI)
    return fig


def sumo_frame(world: Any, trail: np.ndarray, time_s: float) -> np.ndarray:
    """One RGB frame ``(H, W, 3)`` of ``world`` (a :class:`~riskltl.worlds.sumo.world.SumoWorld`)
    now: map, grid, SUMO's vehicles (grey) and persons (purple), the ego (blue) with its ``trail``
    (``(T, 2)`` [m]) and the light; titled with ``time_s`` [s]."""
    from matplotlib.patches import Polygon

    from riskltl.vehicle.drawing import figure_to_rgb, plot_frame

    built, t = world.built, world.sim.traci
    fig = _figure(built.semantic_map)
    ax = fig.add_subplot(1, 1, 1)
    light = "" if world.light is None else world.light.phase()
    plot_frame(ax, built.semantic_map, grid=built.grid, ego_state=world.x, trajectory=trail,
               title=f"t = {time_s:.1f} s   v = {float(world.x[3]):.1f} m/s" + (f"   light {light}" if light else ""))
    for vid in t.vehicle.getIDList():
        if vid == EGO_ID:
            continue
        x, y = t.vehicle.getPosition(vid)
        poly = sumo_body(x, y, t.vehicle.getAngle(vid), t.vehicle.getLength(vid), t.vehicle.getWidth(vid))
        ax.add_patch(Polygon(poly, closed=True, fc="0.45", ec="black", lw=0.6, zorder=8))
    for pid in t.person.getIDList():
        x, y = t.person.getPosition(pid)
        poly = sumo_body(x, y, t.person.getAngle(pid), t.person.getLength(pid), t.person.getWidth(pid))
        ax.add_patch(Polygon(poly, closed=True, fc="tab:purple", ec="black", lw=0.4, zorder=8))
        ax.plot([x], [y], "o", ms=3.5, color="tab:purple", zorder=9)  # a person's 0.5 m body is hard to see
    if world.light is not None and world.light.position_xy is not None:
        lx, ly = world.light.position_xy
        ax.plot([lx], [ly], "o", ms=8, color=_LIGHT.get(light, "0.5"), mec="black", zorder=9)
    ax.title.set_fontsize(8)
    ax.tick_params(labelsize=6)
    fig.tight_layout(pad=0.3)
    return figure_to_rgb(fig)
