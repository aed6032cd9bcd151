"""One seeded episode of a scenario, in our simulator or in highway-env, as an evaluation record.

:func:`run_episode` is the episode function of ``riskltl evaluate``
(:func:`riskltl.experiments.evaluation.evaluate`): it takes an
:class:`~riskltl.experiments.evaluation.EpisodeTask` and returns the record that
:mod:`riskltl.experiments.evaluation` summarises.

Simulators (``task.sim``): ``"builtin"`` — our closed loop (kinematic bicycle with its
disturbance, road users simulated by their true behaviour, :mod:`riskltl.worlds.closed_loop`);
``"highway"`` — highway-env holds the truth (:mod:`riskltl.worlds.highway`; extra
``riskltl[highway]``); ``"sumo"`` — SUMO holds the truth (:mod:`riskltl.worlds.sumo`; extra
``riskltl[sumo]``).

Planners (``task.planner``):

``"riskltl"``
    The paper's risk-aware improved LP over discounted occupation measures
    (:func:`riskltl.mdp.solvers.synthesis.solve`, the exact fast path).
``"classic"``
    The planner the paper argues against: maximise the probability of reaching the goal
    subject to a bound on the probability of violating any rule, undiscounted and without
    severities (:func:`riskltl.mdp.solvers.reachability.classic_solve_fn`; bound ``classic_p_max``,
    default 0.05).
``"idm"``
    highway-env's own IDM vehicle drives the ego along the scenario's route (highway only);
    our loop only records labels, rules, collisions and gaps.
``"sumo"``
    SUMO's own driver model drives the ego along its route (sumo only): it obeys the signal and
    right of way; our loop only records.

Options (``task.options``): ``set`` (a tuple of ``key.path=value`` scenario overrides),
``render`` (keep frames and write them under ``task.out_dir``), ``frame_every`` (steps between
frames, default 5), ``classic_p_max``.

Examples
--------
>>> from riskltl.experiments.evaluation import EpisodeTask
>>> rec = run_episode(EpisodeTask("pedestrian", "builtin", "riskltl", seed=3,
...                               options=(("set", ("simulation.duration_s=2",)),)))
>>> rec["status"], rec["success"], rec["collision"]
('timeout', False, False)
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from riskltl.errors import ScenarioError

__all__ = ["run_episode", "resolve_scenario", "compare_plot", "episode_tasks", "evaluation_settings",
           "compare_section", "PLANNERS", "SIMULATORS"]

PLANNERS = ("riskltl", "classic", "idm", "sumo")
SIMULATORS = ("builtin", "highway", "sumo")


def resolve_scenario(name: str) -> str:
    """A bundled scenario's name (``pedestrian``, ``highway_turn``, …) or a file path → its path."""
    from riskltl.experiments.scenario import bundled_scenario_path, bundled_scenarios

    if os.path.exists(name):
        return name
    if name in bundled_scenarios():
        return str(bundled_scenario_path(name))
    raise ScenarioError(f"no scenario file {name!r} and no bundled scenario of that name; bundled: "
                        f"{', '.join(bundled_scenarios())}")


def _user_class(u: Any) -> str:
    from riskltl.vehicle.road_user import OncomingVehicle, Pedestrian

    if isinstance(u, Pedestrian):
        return "pedestrian"
    if isinstance(u, OncomingVehicle):
        return "vehicles"
    return "other"


def _record(task: Any, res: Any, users: Any, wall_s: float) -> dict[str, Any]:
    s = res.summary
    ext = s.get("external") or {}
    collided = [name for name, c in s["collisions"].items() if c["collided"]]
    collision = bool(collided) or bool(ext.get("crashed"))
    reached = bool(s["goal"]["reached"])
    status = res.status
    if collision:
        status = "collision"
    elif status == "off_map":
        status = "off_road"
    elif status not in ("goal_reached", "timeout", "aborted"):
        status = "aborted"
    rules: dict[str, dict[str, Any]] = {}
    fields = {r["name"]: r["field"] for r in s["config"]["rules"]}
    for r in s["rules"]:
        if fields.get(r["name"]):  # collision rules: their violation is the collision column
            continue
        rules[r["name"]] = {"violated": bool(r["violated"]), "violation_s": float(r["violation_time_s"])}
    gaps: dict[str, float | None]
    if ext:
        gaps = {k: v for k, v in (ext.get("min_gap_m") or {}).items()}
    else:
        gaps = {}
        for u in users:
            k = _user_class(u)
            if k == "other":
                continue
            g = s["min_distance_m"].get(u.name)
            if g is not None:
                gaps[k] = g if gaps.get(k) is None else min(gaps[k], g)  # type: ignore[type-var]
            else:
                gaps.setdefault(k, None)
    return {
        "scenario": task.scenario, "sim": task.sim, "planner": task.planner, "seed": int(task.seed),
        "status": status, "success": reached and not collision, "collision": collision,
        "time_to_goal_s": s["goal"]["time_s"] if reached else None,
        "duration_s": float(s["duration_s"]), "rules": rules, "min_gap_m": gaps, "wall_s": wall_s, "error": None,
        "risk_max": s["risk_max"], "decisions": s["decisions"], "fallbacks": s["num_fallbacks"],
        "lp_ms_median": s["lp_ms_median"], "mpc_ms_median": s["mpc_ms_median"],
        "crash_with": ext.get("crash_with") or (collided[0] if collided else None),
        "crash_detail": ext.get("crash_detail"), "wrecks_cleared": ext.get("wrecks_cleared"),
    }


_GAP_PX, _BORDER_PX, _CAPTION_PX = 10, 2, 18


def _contact_sheet(ims: list[Any], captions: list[str]) -> Any:
    """Frames in a grid, each framed by a dark border and captioned below, with white gaps between."""
    from PIL import Image, ImageDraw

    w, h = ims[0].size
    cols = 2 if w >= h * 1.5 else 3
    cols = min(cols, len(ims))
    rows = int(math.ceil(len(ims) / cols))
    cell_w, cell_h = w + 2 * _BORDER_PX, h + 2 * _BORDER_PX + _CAPTION_PX
    sheet = Image.new("RGB", (_GAP_PX + cols * (cell_w + _GAP_PX), _GAP_PX + rows * (cell_h + _GAP_PX)), "white")
    draw = ImageDraw.Draw(sheet)
    for n, (im, caption) in enumerate(zip(ims, captions)):
        x0 = _GAP_PX + (n % cols) * (cell_w + _GAP_PX)
        y0 = _GAP_PX + (n // cols) * (cell_h + _GAP_PX)
        draw.rectangle([x0, y0, x0 + cell_w - 1, y0 + h + 2 * _BORDER_PX - 1], fill=(40, 40, 40))
        sheet.paste(im, (x0 + _BORDER_PX, y0 + _BORDER_PX))
        draw.text((x0 + _BORDER_PX, y0 + h + 2 * _BORDER_PX + 3), caption, fill=(0, 0, 0))
    return sheet


def _save_frames(frames: list[np.ndarray], out: Path, every_s: float) -> dict[str, str]:
    """A strip of six frames (PNG) and an animated GIF of the whole episode."""
    from PIL import Image, ImageDraw

    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, str] = {}
    if not frames:
        return paths
    ims = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
    for i, im in enumerate(ims):  # the time of each frame, top left
        ImageDraw.Draw(im).text((6, 4), f"t = {i * every_s:.1f} s", fill=(255, 255, 255))
    ims[0].save(out / "episode.gif", save_all=True, append_images=ims[1:], duration=int(every_s * 1000), loop=0)
    paths["gif"] = str(out / "episode.gif")
    idx = np.linspace(0, len(ims) - 1, min(6, len(ims))).round().astype(int)
    sheet = _contact_sheet([ims[i] for i in idx], [f"t = {i * every_s:.1f} s" for i in idx])
    sheet.save(out / "frames.png")
    paths["frames"] = str(out / "frames.png")
    return paths


def run_episode(task: Any) -> dict[str, Any]:
    """Run one episode (see the module docstring) and return its evaluation record.

    Raises
    ------
    ScenarioError
        An unknown simulator or planner, ``idm`` outside highway-env, a scenario without a
        ``[highway]`` table for ``sim="highway"``, or a bad scenario.
    """
    from riskltl.experiments.scenario import Scenario

    if task.sim not in SIMULATORS:
        raise ScenarioError(f"unknown simulator {task.sim!r}; expected one of {', '.join(SIMULATORS)}")
    if task.planner not in PLANNERS:
        raise ScenarioError(f"unknown planner {task.planner!r}; expected one of {', '.join(PLANNERS)}")
    if task.planner == "idm" and task.sim != "highway":
        raise ScenarioError("planner 'idm' is highway-env's own ego driver: it needs sim 'highway'")
    if task.planner == "sumo" and task.sim != "sumo":
        raise ScenarioError("planner 'sumo' is SUMO's own ego driver: it needs sim 'sumo'")
    opts = dict(task.options)
    unknown = sorted(set(opts) - {"set", "render", "frame_every", "classic_p_max"})
    if unknown:
        raise ScenarioError(f"unknown episode option {unknown[0]!r}; known: set, render, frame_every, classic_p_max")
    logging.getLogger("riskltl.worlds.simulation").setLevel(logging.ERROR)
    t0 = time.perf_counter()
    sc = Scenario.load(resolve_scenario(task.scenario), overrides=tuple(opts.get("set", ())))
    built = sc.build()
    p_max = float(opts.get("classic_p_max", 0.05))
    render = bool(opts.get("render", False))
    every = int(opts.get("frame_every", 5))
    if task.sim == "highway":
        from riskltl.worlds.highway import run_highway

        res, world = run_highway(built, int(task.seed), task.planner, render=render, frame_every=every,
                                 classic_p_max=p_max)
        frames = world.frames
    elif task.sim == "sumo":
        from riskltl.worlds.sumo import run_sumo

        res, sumo_world = run_sumo(built, int(task.seed), task.planner, classic_p_max=p_max, render=render,
                                   frame_every=every)
        frames = sumo_world.frames
    else:
        solve_fn = None
        if task.planner == "classic":
            from riskltl.mdp.solvers.reachability import classic_solve_fn

            solve_fn = classic_solve_fn(p_max)
        res = built.simulate(loop=replace(built.loop, seed=int(task.seed)), solve_fn=solve_fn)
        frames = []
    rec = _record(task, res, built.users, time.perf_counter() - t0)
    if task.out_dir is not None and (render or task.sim == "builtin"):
        out = Path(task.out_dir) / f"{Path(task.scenario).stem}_{task.sim}_{task.planner}_seed{int(task.seed)}"
        out.mkdir(parents=True, exist_ok=True)
        (out / "trace.csv").write_text(res.trace_csv())
        (out / "summary.json").write_text(json.dumps(res.summary, indent=1, default=str))
        if render:
            if frames:
                rec["frames"] = _save_frames(frames, out, every * float(built.bicycle.params.dt_s))
            else:
                res.plot(out / "plot.png")
                rec["frames"] = {"plot": str(out / "plot.png")}
    return rec


_PLANNER_STYLE = {"riskltl": ("tab:blue", "-"), "classic": ("tab:orange", "--"), "idm": ("tab:green", ":")}


def compare_plot(episodes_dir: str | os.PathLike[str], scenario: str, seed: int, sim: str = "highway",
                 path: str | os.PathLike[str] | None = None) -> Any:
    """How the planners drove one seed of ``scenario``: distance along the route [m] and speed
    [m/s] over time, rule violations and collisions marked (from the episodes' ``trace.csv``
    written by ``riskltl evaluate --render-seed``).

    Returns the matplotlib figure (saved to ``path`` if given), or None if no episode is found.
    """
    import csv

    from matplotlib.figure import Figure

    stem = Path(scenario).stem
    runs = {}
    for planner in PLANNERS:
        f = Path(episodes_dir) / f"{stem}_{sim}_{planner}_seed{int(seed)}" / "trace.csv"
        if f.exists():
            with open(f, newline="") as fh:
                runs[planner] = list(csv.DictReader(fh))
    if not runs:
        return None
    fig = Figure(figsize=(9.0, 4.8))
    ax_d, ax_v = fig.subplots(2, 1, sharex=True)
    for planner, rows in runs.items():
        colour, ls = _PLANNER_STYLE.get(planner, ("k", "-"))
        t = np.array([float(r["time_s"]) for r in rows])
        x = np.array([float(r["px_m"] or "nan") for r in rows])
        y = np.array([float(r["py_m"] or "nan") for r in rows])
        d = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
        v = np.array([float(r["v_mps"]) for r in rows])
        viol = np.array([any(r[k] == "1" for k in r if k.startswith("viol_rule")) for r in rows])
        hit = np.array([r["collision"] == "1" for r in rows])
        ax_d.plot(t, d, color=colour, ls=ls, label=planner)
        ax_d.plot(t[viol], d[viol], ".", color="tab:red", ms=3)
        if hit.any():
            k = int(np.argmax(hit))
            ax_d.plot(t[k], d[k], "x", color="k", ms=10, mew=2)
        goal = [float(r["time_s"]) for r in rows if r["goal"] == "1"]
        if goal:
            ax_d.axvline(goal[0], color=colour, lw=0.8, alpha=0.6)
        ax_v.plot(t, v, color=colour, ls=ls)
    ax_d.plot([], [], ".", color="tab:red", label="a rule violated")
    ax_d.plot([], [], "x", color="k", label="collision")
    ax_d.set_ylabel("distance driven [m]")
    ax_v.set_ylabel("speed [m/s]")
    ax_v.set_xlabel("time [s] (vertical lines: goal reached)")
    ax_d.legend(loc="upper left", fontsize=8)
    ax_d.set_title(f"{stem}, seed {int(seed)} ({sim})")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


# ------------------------------------------------------- riskltl evaluate
def episode_tasks(scenarios: Any, sim: str, planners: Any, seeds: Any, classic_p_max: float,
                  overrides: Any = (), render_seed: int | None = None, out: str | os.PathLike[str] = "out") -> list[Any]:
    """The tasks of ``riskltl evaluate``: every scenario × planner × seed, in that order.

    >>> [(t.planner, t.seed) for t in episode_tasks(["pedestrian"], "builtin", ["riskltl", "classic"], range(2), 0.05)]
    [('riskltl', 0), ('riskltl', 1), ('classic', 0), ('classic', 1)]
    """
    from riskltl.experiments.evaluation import EpisodeTask

    tasks = []
    for name in scenarios:
        for planner in planners:
            for seed in seeds:
                opts: list[tuple[str, object]] = [("classic_p_max", classic_p_max)]
                if overrides:
                    opts.append(("set", tuple(overrides)))
                render = render_seed is not None and seed == render_seed
                if render:
                    opts.append(("render", True))
                tasks.append(EpisodeTask(name, sim, planner, seed, out_dir=os.path.join(out, "episodes")
                                         if render else None, options=tuple(opts)))
    return tasks


def evaluation_settings(scenarios: Any, planners: Any, classic_p_max: float, overrides: Any = ()) -> dict[str, Any]:
    """What makes two runs of one episode key differ: the overrides, the classic bound (when the
    classic planner runs) and each scenario file's SHA-256. ``riskltl evaluate --append`` refuses
    to mix episodes whose settings differ on a common name (:func:`~riskltl.experiments.evaluation.evaluate`)."""
    import hashlib

    from riskltl.experiments.scenario.core import _read_scenario_bytes

    settings: dict[str, Any] = {"set": list(overrides)}
    if "classic" in planners:
        settings["classic_p_max"] = float(classic_p_max)
    for name in scenarios:
        try:  # read like Scenario.load: a named pipe or a device is refused, never read
            digest = hashlib.sha256(_read_scenario_bytes(Path(resolve_scenario(name)))).hexdigest()
        except ScenarioError:  # unreadable: Scenario.load names the problem
            continue
        settings[f"scenario {name} sha256"] = digest
    return settings


def compare_section(out: str | os.PathLike[str], scenarios: Any, render_seed: int, sim: str) -> list[str]:
    """Markdown lines of the report's "How the planners drove seed S" section (empty if no episode
    of that seed was rendered); draws ``fig_compare_<scenario>.png`` into ``out``."""
    lines = ["", f"## How the planners drove seed {render_seed}", ""]
    for name in dict.fromkeys(scenarios):
        stem = Path(name).stem
        fig_path = Path(out) / f"fig_compare_{stem}.png"
        if compare_plot(Path(out) / "episodes", name, render_seed, sim=sim, path=fig_path) is not None:
            lines += [f"![{stem}]({fig_path.name})", ""]
            for planner in PLANNERS:
                strip = Path(out) / "episodes" / f"{stem}_{sim}_{planner}_seed{render_seed}" / "frames.png"
                if strip.exists():
                    lines += [f"{planner}: ![{stem} {planner}]({strip.relative_to(out)})", ""]
    return lines if len(lines) > 3 else []
