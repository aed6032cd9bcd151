"""Top-down pictures: the map with its labels, road users, the ego vehicle and its move.

All helpers draw on a caller-supplied matplotlib ``Axes`` and return the artists they add,
so they compose into frames of a simulation; :func:`plot_frame` assembles a whole frame,
:func:`figure_to_rgb` and :func:`save_gif` turn frames into an animation (Pillow).

Coordinates are [m]; the ego state is ``[p_x, p_y, θ, v]`` of the rear axle
(:mod:`riskltl.vehicle.bicycle`), so the body is drawn from ``rear_overhang_m`` behind the axle to
``length_m - rear_overhang_m`` ahead of it.

Examples
--------
>>> import matplotlib
>>> matplotlib.use("Agg")
>>> import matplotlib.pyplot as plt
>>> from riskltl.vehicle.abstraction import GridAbstraction
>>> from riskltl.vehicle.semantic_map import Region, SemanticMap
>>> from riskltl.vehicle.road_user import Pedestrian
>>> m = SemanticMap(0, 30, 0, 8, [Region.rect("crosswalk", "c", 14, 17, 0, 8)])
>>> g = GridAbstraction(0, 30, 0, 8, 2.0)
>>> fig, ax = plt.subplots()
>>> ax = plot_frame(ax, m, grid=g, ego_state=[3.0, 3.0, 0.0, 5.0],
...                 users=[Pedestrian("ped", [(15.5, 0), (15.5, 8)])], move=(g.cell_of(3, 3), "e"))
>>> rgb = figure_to_rgb(fig)
>>> rgb.ndim, rgb.shape[2]
(3, 3)
>>> plt.close(fig)
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from riskltl.errors import ModelError

__all__ = [
    "draw_vehicle",
    "draw_road_user",
    "draw_move",
    "draw_cells",
    "plot_frame",
    "figure_to_rgb",
    "save_gif",
]

_PHASE_COLOURS = {"green": "#2ca02c", "yellow": "#ffbf00", "red": "#d62728"}


def _rectangle(x: float, y: float, heading: float, back_m: float, front_m: float, width_m: float) -> np.ndarray:
    c, s = math.cos(heading), math.sin(heading)
    local = np.array([[-back_m, -width_m / 2], [front_m, -width_m / 2], [front_m, width_m / 2], [-back_m, width_m / 2]])
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.array([x, y])


def draw_vehicle(
    ax: Any,
    state: Sequence[float],
    length_m: float = 4.5,
    width_m: float = 1.8,
    rear_overhang_m: float = 0.9,
    colour: Any = "tab:blue",
    label: str | None = None,
    arrow: bool = True,
) -> list[Any]:
    """Draw a vehicle as an oriented rectangle with a heading arrow.

    Parameters
    ----------
    ax
        Matplotlib axes.
    state
        ``[p_x [m], p_y [m], θ [rad]]`` or ``[p_x, p_y, θ, v [m/s]]`` (rear axle).
    length_m, width_m, rear_overhang_m
        Body size and the distance from the rear bumper to the rear axle [m].
    colour
        Face colour.
    label
        Optional text drawn on the vehicle.
    arrow
        Draw a heading arrow whose length grows with the speed (0.5 s of travel, ≥ 1 m).

    Returns
    -------
    list
        The artists added.
    """
    from matplotlib.patches import FancyArrow, Polygon

    st = np.asarray(state, dtype=float).ravel()
    if st.shape[0] not in (3, 4) or not np.all(np.isfinite(st)):
        raise ModelError(f"draw_vehicle: state must be 3 or 4 finite numbers [p_x, p_y, θ(, v)], got {st.tolist()}")
    x, y, th = st[:3]
    v = st[3] if st.shape[0] == 4 else 0.0
    body = Polygon(
        _rectangle(x, y, th, rear_overhang_m, length_m - rear_overhang_m, width_m),
        closed=True,
        facecolor=colour,
        edgecolor="black",
        linewidth=0.8,
        zorder=6,
    )
    artists: list[Any] = [ax.add_patch(body)]
    if arrow:
        centre = np.array([x, y]) + (length_m / 2 - rear_overhang_m) * np.array([math.cos(th), math.sin(th)])
        L = max(1.0, 0.5 * abs(v))
        artists.append(
            ax.add_patch(
                FancyArrow(
                    centre[0], centre[1], L * math.cos(th), L * math.sin(th),
                    width=0.15, head_width=0.6, head_length=0.6, color="black", zorder=7,
                )
            )
        )
    if label:
        artists.append(ax.text(x, y, label, fontsize=7, ha="center", va="center", zorder=8))
    return artists


def draw_road_user(ax: Any, user: Any, colour: Any = None) -> list[Any]:
    """Draw a road user of :mod:`riskltl.vehicle.road_user` at its simulated position.

    Traffic lights are discs in their phase's colour, pedestrians dots, vehicles oriented
    rectangles; absent users (``position() is None``) draw nothing.
    """
    from matplotlib.patches import Circle

    from riskltl.vehicle.road_user import OncomingVehicle, Pedestrian
    from riskltl.vehicle.traffic_light import TrafficLight

    pos = user.position()
    if pos is None:
        return []
    x, y = pos
    name = getattr(user, "name", "")
    if isinstance(user, TrafficLight):
        col = colour or _PHASE_COLOURS[user.phase()]
        return [
            ax.add_patch(Circle((x, y), 0.7, facecolor=col, edgecolor="black", zorder=6)),
            ax.text(x, y + 1.0, name, fontsize=7, ha="center", zorder=8),
        ]
    if isinstance(user, OncomingVehicle):
        return draw_vehicle(ax, [x, y, user.heading(), user.speed_run_mps or 0.0], colour=colour or "tab:red", label=name,
                            rear_overhang_m=2.25)
    if isinstance(user, Pedestrian):
        col = colour or "tab:purple"
        return [
            ax.add_patch(Circle((x, y), 0.4, facecolor=col, edgecolor="black", zorder=6)),
            ax.text(x + 0.6, y + 0.6, name, fontsize=7, zorder=8),
        ]
    return [ax.plot([x], [y], "o", color=colour or "black", zorder=6)[0], ax.text(x, y, name, fontsize=7, zorder=8)]


def draw_move(ax: Any, grid: Any, cell: int, move: str | int, colour: Any = "tab:red") -> list[Any]:
    """Draw the move chosen in ``cell``: an arrow to the target cell's centre (a ring for ``stay``)."""
    from matplotlib.patches import Circle, FancyArrowPatch

    a = grid.move_index(move) if isinstance(move, str) else int(move)
    if not 0 <= a < grid.num_moves:
        raise ModelError(f"draw_move: move index must lie in [0, {grid.num_moves - 1}], got {move!r}")
    dx, dy = grid.move_offsets[a]
    cx, cy = grid.centre(int(cell))
    h = grid.cell_size_m
    if dx == 0 and dy == 0:
        return [ax.add_patch(Circle((cx, cy), 0.3 * h, fill=False, edgecolor=colour, linewidth=2.0, zorder=5))]
    arrow = FancyArrowPatch(
        (cx, cy), (cx + dx * h, cy + dy * h), arrowstyle="-|>", mutation_scale=14, color=colour, linewidth=2.0, zorder=5
    )
    return [ax.add_patch(arrow)]


def draw_cells(ax: Any, grid: Any, values: Any, cmap: str = "magma", alpha: float = 0.6, colorbar_label: str | None = None) -> Any:
    """Shade every cell of ``grid`` by ``values`` (one per cell, e.g. collision weights).

    Returns the image artist.
    """
    v = np.asarray(values, dtype=float).ravel()
    if v.shape != (grid.num_cells,):
        raise ModelError(f"draw_cells: values must have one entry per cell ({grid.num_cells}), got shape {v.shape}")
    img = ax.imshow(
        v.reshape(grid.ny, grid.nx),
        origin="lower",
        extent=(grid.x_min_m, grid.x_max_m, grid.y_min_m, grid.y_max_m),
        cmap=cmap,
        alpha=alpha,
        zorder=3,
        interpolation="nearest",
    )
    if colorbar_label is not None:
        ax.figure.colorbar(img, ax=ax, label=colorbar_label, shrink=0.8)
    return img


def plot_frame(
    ax: Any,
    semantic_map: Any = None,
    grid: Any = None,
    ego_state: Sequence[float] | None = None,
    users: Iterable[Any] = (),
    move: tuple[int, str | int] | None = None,
    trajectory: Any = None,
    predicted: Any = None,
    title: str | None = None,
) -> Any:
    """One top-down frame.

    Parameters
    ----------
    ax
        Matplotlib axes.
    semantic_map
        :class:`~riskltl.vehicle.semantic_map.SemanticMap` drawn with its coloured, labelled regions.
    grid
        :class:`~riskltl.vehicle.abstraction.GridAbstraction` whose cell lines are drawn.
    ego_state
        The ego's ``[p_x, p_y, θ, v]``.
    users
        Road users drawn at their simulated positions.
    move
        ``(cell, move)`` chosen by the policy, drawn as an arrow.
    trajectory
        ``(T, ≥2)`` past ego positions [m], drawn as a line.
    predicted
        ``(N, ≥2)`` MPC prediction [m], drawn dashed.
    title
        Axes title.

    Returns
    -------
    Axes
        ``ax``.
    """
    if semantic_map is not None:
        semantic_map.plot(ax, grid=grid)
    elif grid is not None:
        ax.set_xlim(grid.x_min_m, grid.x_max_m)
        ax.set_ylim(grid.y_min_m, grid.y_max_m)
        ax.set_aspect("equal")
    if trajectory is not None:
        tr = np.asarray(trajectory, dtype=float)
        ax.plot(tr[:, 0], tr[:, 1], "-", color="tab:blue", linewidth=1.2, zorder=4)
    if predicted is not None:
        pr = np.asarray(predicted, dtype=float)
        ax.plot(pr[:, 0], pr[:, 1], "--", color="tab:cyan", linewidth=1.2, zorder=4)
    for u in users:
        draw_road_user(ax, u)
    if move is not None:
        if grid is None:
            raise ModelError("plot_frame: drawing a move needs the grid")
        draw_move(ax, grid, move[0], move[1])
    if ego_state is not None:
        draw_vehicle(ax, ego_state, label="ego")
    if title:
        ax.set_title(title)
    return ax


def figure_to_rgb(fig: Any) -> np.ndarray:
    """Render a figure to an ``(H, W, 3)`` uint8 RGB array."""
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def save_gif(frames: Sequence[np.ndarray], path: str | Path, fps: float = 5.0) -> Path:
    """Write RGB frames (e.g. from :func:`figure_to_rgb`) as an animated GIF; returns the path."""
    from PIL import Image

    if not frames:
        raise ModelError("save_gif: expected at least one frame, got none")
    if fps <= 0:
        raise ModelError(f"save_gif: fps must be > 0, got {fps!r}")
    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
    out = Path(path)
    images[0].save(out, save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0)
    return out
