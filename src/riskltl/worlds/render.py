"""Pictures of a closed-loop run: the static top-down figure and the animation.

This module owns :class:`TracePictures`, the drawing half of
:class:`riskltl.worlds.result.SimulationResult` (``result.plot()``, ``result.animate()``): it reads
the trace, the map and the road users the result keeps, and replays the road users from the
run's seeds for the frames (:mod:`riskltl.vehicle.drawing`).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path
from typing import Any, Callable

import numpy as np

from riskltl.errors import ScenarioError
from riskltl.vehicle.abstraction import GridAbstraction
from riskltl.vehicle.road_user import Pedestrian, RoadUser
from riskltl.vehicle.traffic_light import TrafficLight
from riskltl.vehicle.semantic_map import SemanticMap
from riskltl.worlds.config import Footprint
from riskltl.worlds.events import log

__all__ = ["TracePictures"]


class TracePictures:
    """Figures of a run, mixed into :class:`riskltl.worlds.result.SimulationResult`.

    The host provides the trace (``trace``, ``column()``, ``states()``), ``status``,
    ``summary``, ``semantic_map``, ``grid``, ``users``, ``user_columns``, ``user_seeds``,
    ``footprint`` and ``dt_s``.
    """

    status: str
    trace: list[dict[str, Any]]
    summary: dict[str, Any]
    semantic_map: SemanticMap | None
    grid: GridAbstraction | None
    users: tuple[RoadUser, ...]
    user_columns: tuple[str, ...]
    user_seeds: tuple[Any, ...]
    footprint: Footprint
    dt_s: float
    column: Callable[[str], np.ndarray]
    states: Callable[[], np.ndarray]

    def plot(self, path: str | Path | None = None, ax: Any = None) -> Any:
        """Static top-down figure: map and labels, road users' paths, the ego trajectory
        coloured by speed, decision points (with their moves) and collisions.

        Returns the matplotlib Figure; saved to ``path`` when given.
        """
        import matplotlib.pyplot as plt
        from matplotlib.collections import LineCollection

        from riskltl.vehicle.drawing import draw_vehicle

        if ax is None:
            fig, ax = plt.subplots(figsize=self._figsize(10.0, extra_h=1.6))
        else:
            fig = ax.figure
        if self.semantic_map is not None:
            self.semantic_map.plot(ax, grid=self.grid)
        X = self.states()
        P = np.column_stack([self.column("px_m"), self.column("py_m")])  # ego point (cells are its cells)
        for j, (u, col) in enumerate(zip(self.users, self.user_columns)):
            ux, uy = self.column(f"{col}_x_m"), self.column(f"{col}_y_m")
            ok = np.isfinite(ux) & np.isfinite(uy)
            if not ok.any():
                continue
            if isinstance(u, TrafficLight):
                ax.plot(ux[ok][:1], uy[ok][:1], "o", ms=9, mfc="none", mec="black", zorder=6)
                ax.annotate(u.name, (ux[ok][0], uy[ok][0]), fontsize=7, xytext=(4, 4), textcoords="offset points")
                continue
            ax.plot(ux[ok], uy[ok], ":", color="tab:purple" if isinstance(u, Pedestrian) else "tab:red", lw=1.5,
                    zorder=5, label=f"{u.name} path")
            ax.plot(ux[ok][0], uy[ok][0], "o", color="tab:purple" if isinstance(u, Pedestrian) else "tab:red", ms=4, zorder=5)
        pts = P
        finite = np.all(np.isfinite(pts), axis=1)
        pts, speed = pts[finite], X[finite, 3]
        if len(pts) > 1:
            segs = np.stack([pts[:-1], pts[1:]], axis=1)
            lc = LineCollection(segs, cmap="viridis", linewidths=2.5, zorder=6)
            lc.set_array(speed[:-1])
            ax.add_collection(lc)
            fig.colorbar(lc, ax=ax, label="ego speed [m/s]", shrink=0.8)
        dec = self.column("decision") == 1
        if dec.any():
            ax.plot(P[dec, 0], P[dec, 1], "k.", ms=5, zorder=7, label="decisions")
            moves = self.column("move")
            shown: tuple[str, np.ndarray] | None = None
            for (x, y), m in zip(P[dec], moves[dec]):
                # label a decision when the move changes or the ego has moved on (no pile-ups)
                if m and (shown is None or shown[0] != m or np.hypot(*(shown[1] - (x, y))) > 1.0):
                    ax.annotate(str(m), (x, y), fontsize=6, xytext=(0, -8), textcoords="offset points", ha="center")
                    shown = (str(m), np.array([x, y]))
        col = self.column("collision") == 1
        if col.any():
            ax.plot(P[col, 0], P[col, 1], "x", color="red", ms=8, mew=2, zorder=8, label="collision")
        gt = self.summary.get("goal", {}).get("time_s")
        if gt is not None:
            k = int(np.argmin(np.abs(self.column("time_s") - gt)))
            ax.plot(P[k, 0], P[k, 1], "*", color="gold", mec="black", ms=14, zorder=8, label="goal reached")
        if len(X) and np.all(np.isfinite(X[-1])):
            fp = self.footprint
            draw_vehicle(ax, X[-1], length_m=fp.ego_length_m, width_m=fp.ego_width_m,
                         rear_overhang_m=fp.ego_rear_overhang_m, colour="tab:blue", label="ego", arrow=False)
        s = self.summary
        ax.set_title(
            f"{self.status}: goal {'at %.1f s' % gt if gt is not None else 'not reached'}, "
            f"max R {s.get('risk_max') if s.get('risk_max') is None else round(s['risk_max'], 3)}, "
            f"{s.get('rebuilds', 0)} rebuilds, {s.get('num_fallbacks', 0)} fallbacks",
            fontsize=9,
        )
        if path is not None:
            fig.savefig(path, dpi=120, bbox_inches="tight")
        return fig

    def _figsize(self, width: float, extra_h: float) -> tuple[float, float]:
        m = self.semantic_map
        if m is None:
            return (width, 4.5)
        aspect = (m.y_max_m - m.y_min_m) / (m.x_max_m - m.x_min_m)
        return (width, float(np.clip(width * 0.8 * aspect + extra_h, 2.5, 9.0)))

    def _replayed_users(self) -> Any:
        """Yield, for every trace row, the road users placed as in that row (exact replay)."""
        for u in self.users:
            u.reset()
        rngs = [np.random.default_rng(s) for s in self.user_seeds]
        for k in range(len(self.trace)):
            yield self.users
            for u, g in zip(self.users, rngs):
                u.step(g, self.dt_s)

    def animate(self, path: str | Path, every: int = 1, fps: float | None = None, progress: bool = True,
                mp4: bool = True) -> list[Path]:
        """Animated GIF of the run (and an MP4 next to it when ``ffmpeg`` is on the PATH).

        Frames are drawn with :func:`riskltl.vehicle.drawing.plot_frame` for every ``every``-th row;
        road users are replayed from the run's seeds. ``fps`` defaults to real time.
        Returns the files written.
        """
        import matplotlib.pyplot as plt

        from riskltl.vehicle.drawing import figure_to_rgb, plot_frame, save_gif

        if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
            raise ScenarioError(f"animate: every must be a positive integer, got {every!r}")
        fps = float(fps) if fps is not None else 1.0 / (self.dt_s * every)
        X = self.states()
        rows = list(range(0, len(self.trace), every))
        if rows and rows[-1] != len(self.trace) - 1:
            rows.append(len(self.trace) - 1)
        wanted = set(rows)
        fig, ax = plt.subplots(figsize=self._figsize(9.0, extra_h=1.0))
        frames: list[np.ndarray] = []
        cur_move: tuple[int, str] | None = None
        bar = None
        task = None
        if progress:
            from rich.progress import Progress

            bar = Progress(transient=True)
            bar.start()
            task = bar.add_task("frames", total=len(rows))
        try:
            for k, users in enumerate(self._replayed_users()):
                r = self.trace[k]
                if r.get("decision") and r.get("move") and r.get("cell") is not None and r["cell"] >= 0:
                    cur_move = (int(r["cell"]), str(r["move"]))
                if k not in wanted:
                    continue
                ax.clear()
                state = X[k] if np.all(np.isfinite(X[k])) else None
                plot_frame(ax, self.semantic_map, grid=self.grid, ego_state=state, users=users, move=cur_move,
                           trajectory=X[: k + 1, :2],
                           title=f"t = {r['time_s']:.1f} s   v = {r['v_mps']:.2f} m/s   move {r.get('move') or '-'}"
                                 f"   labels {{{r.get('labels', '').replace('+', ',')}}}   {r.get('mode', '')}")
                frames.append(figure_to_rgb(fig))
                if bar is not None:
                    bar.advance(task)
        finally:
            if bar is not None:
                bar.stop()
            plt.close(fig)
        out = [save_gif(frames, path, fps=fps)]
        ff = shutil.which("ffmpeg")
        if mp4 and ff is not None and frames:
            mp4_path = Path(path).with_suffix(".mp4")
            h, w = frames[0].shape[:2]
            cmd = [ff, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}",
                   "-r", f"{fps:g}", "-i", "-", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-pix_fmt", "yuv420p",
                   str(mp4_path)]
            try:
                subprocess.run(cmd, input=b"".join(np.ascontiguousarray(f).tobytes() for f in frames), check=True)
                out.append(mp4_path)
            except (OSError, subprocess.CalledProcessError) as exc:
                log.warning("MP4 export failed: %s", exc)
        return out
