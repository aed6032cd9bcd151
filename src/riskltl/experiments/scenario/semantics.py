"""Checks across the keys of a scenario, and :func:`validate`, the whole validation of a document.

This module owns the second pass of validation, run on the typed
:class:`~riskltl.experiments.scenario.schema.ScenarioSpec`: map bounds, unique names, atoms,
regions, paths and the start inside the map, a grid of whole cells, moves and outcome
probabilities, formulas inside their fragment (the :class:`~riskltl.errors.FragmentError`
text), collision rules, synthesis thresholds, the simulation's steps, the MPC horizon, the
noise, the speed range and the highway table's ranges (bounds of single numbers, e.g. a
positive length, are the schema's and checked by the type pass). The checks run in file order and the first problem is raised as a
:class:`~riskltl.errors.ScenarioError` naming its key. :func:`validate` runs the type pass
(:mod:`riskltl.experiments.scenario.conversion`) and then these checks.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

from riskltl.errors import FragmentError, SpecError
from riskltl.experiments.scenario.conversion import _convert_dataclass, _Ctx
from riskltl.experiments.scenario.schema import (
    MOVE_CATALOGUE,
    AbstractionSpec,
    MapSpec,
    PedestrianSpec,
    ScenarioSpec,
    SynthesisSpec,
    TrafficLightSpec,
    ZoneSpec,
)

__all__ = ["validate", "MAX_GRID_CELLS"]

#: The largest grid abstraction a scenario may ask for (cells); a larger one is refused on validation.
MAX_GRID_CELLS = 1_000_000


def validate(data: Mapping[str, Any], file: str | None = None, name: str | None = None) -> ScenarioSpec:
    """Validate a parsed TOML document into a :class:`ScenarioSpec` (raises :class:`ScenarioError`)."""
    ctx = _Ctx(file)
    spec = _convert_dataclass(ctx, ScenarioSpec, dict(data), "")
    if not spec.name:
        spec.name = name or (Path(file).stem if file else "scenario")
    _check_semantics(ctx, spec)
    return spec


def _check_semantics(ctx: _Ctx, spec: ScenarioSpec) -> None:
    """Checks across keys: bounds, fragments, names, regions and paths inside the map."""
    _check_map_bounds(ctx, spec.map)
    _check_regions(ctx, spec.map)
    ext = _check_grid(ctx, spec.map, spec.abstraction)
    _check_moves(ctx, spec.abstraction)
    _check_outcomes(ctx, spec.abstraction)
    _check_abstraction_numbers(ctx, spec.abstraction)
    _check_ego_start(ctx, spec, ext)
    users = _check_road_users(ctx, spec)
    _check_formulas(ctx, spec, users)
    _check_synthesis(ctx, spec.synthesis)
    _check_simulation(ctx, spec)
    _check_mpc_and_vehicle(ctx, spec)
    _check_highway(ctx, spec)
    _check_sumo(ctx, spec)


# ------------------------------------------------------------------- helpers
def _inside(m: MapSpec, x: float, y: float) -> bool:
    """Whether the point ``(x, y)`` lies on the map (with a tolerance of 1e-9 m)."""
    return m.x_min_m - 1e-9 <= x <= m.x_max_m + 1e-9 and m.y_min_m - 1e-9 <= y <= m.y_max_m + 1e-9


def _bounds(m: MapSpec) -> str:
    """The map's bounds as written in messages."""
    return f"x [{m.x_min_m:g}, {m.x_max_m:g}], y [{m.y_min_m:g}, {m.y_max_m:g}] m"


def _check_atom(ctx: _Ctx, key: str, label: str) -> None:
    """Refuse a label that is not an atom name."""
    from riskltl.vehicle.semantic_map import _ATOM

    if not _ATOM.match(label) or label in ("true", "false"):
        raise ctx.error(key, f"expected an atom matching [a-z][a-z0-9_]* other than true/false, got {label!r}")


def _check_formula(ctx: _Ctx, key: str, text: str, kind: str) -> Any:
    """Parse ``text`` and check it lies in the ``kind`` fragment; return the formula."""
    from riskltl.logic.fragments import check_fragment

    try:
        return check_fragment(text, kind)  # type: ignore[arg-type]
    except FragmentError as exc:
        word = "co-safe" if kind == "cosafe" else "safety"
        raise ctx.error(key, f"not a {word} formula: {exc}") from None
    except SpecError as exc:
        raise ctx.error(key, f"not a formula: {exc}") from None


# ----------------------------------------------------------------- the map
def _check_map_bounds(ctx: _Ctx, m: MapSpec) -> None:
    if not (m.x_min_m < m.x_max_m):
        raise ctx.error("map.x_max_m", f"expected x_max_m > x_min_m = {m.x_min_m}, got {m.x_max_m}")
    if not (m.y_min_m < m.y_max_m):
        raise ctx.error("map.y_max_m", f"expected y_max_m > y_min_m = {m.y_min_m}, got {m.y_max_m}")


def _check_regions(ctx: _Ctx, m: MapSpec) -> None:
    bounds = _bounds(m)
    names: set[str] = set()
    for i, r in enumerate(m.regions):
        k = f"map.regions.{i}"
        if r.name in names:
            raise ctx.error(f"{k}.name", f"region name {r.name!r} is used twice; names must be unique")
        names.add(r.name)
        _check_atom(ctx, f"{k}.label", r.label)
        if (r.rect is None) == (r.polygon is None):
            raise ctx.error(k, f"region {r.name!r}: give exactly one of 'rect' and 'polygon'")
        if r.rect is not None:
            x0, x1, y0, y1 = r.rect
            if not (x0 < x1 and y0 < y1):
                raise ctx.error(f"{k}.rect", f"region {r.name!r}: expected [x_min, x_max, y_min, y_max] with min < max, got {r.rect}")
            pts = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
            where = f"{k}.rect"
        else:
            poly = r.polygon or []
            if len(poly) < 3 or any(len(p) != 2 for p in poly):
                raise ctx.error(f"{k}.polygon", f"region {r.name!r}: expected at least 3 [x, y] vertices")
            pts = [(p[0], p[1]) for p in poly]
            where = f"{k}.polygon"
        for x, y in pts:
            if not _inside(m, x, y):
                raise ctx.error(where, f"region {r.name!r} lies outside the map {bounds}: vertex ({x:g}, {y:g})")


# ------------------------------------------------------------ the abstraction
def _check_grid(ctx: _Ctx, m: MapSpec, a: AbstractionSpec) -> list[float]:
    """Check the cell size and the gridded region; return the region ``[x_min, x_max, y_min, y_max]``."""
    ext = a.extent_m if a.extent_m is not None else [m.x_min_m, m.x_max_m, m.y_min_m, m.y_max_m]
    if a.cell_size_m <= 0:
        raise ctx.error("abstraction.cell_size_m", f"expected a cell size > 0 m, got {a.cell_size_m}")
    if a.extent_m is not None:
        x0, x1, y0, y1 = ext
        if not (x0 < x1 and y0 < y1):
            raise ctx.error("abstraction.extent_m", f"expected [x_min, x_max, y_min, y_max] with min < max, got {ext}")
        if not (_inside(m, x0, y0) and _inside(m, x1, y1)):
            raise ctx.error("abstraction.extent_m", f"the gridded region {ext} lies outside the map {_bounds(m)}")
    counts = []
    for axis, lo, hi in (("x", ext[0], ext[1]), ("y", ext[2], ext[3])):
        n = (hi - lo) / a.cell_size_m
        if not math.isfinite(n) or n > MAX_GRID_CELLS:
            raise ctx.error("abstraction.cell_size_m", f"cells of {a.cell_size_m:g} m make more than {MAX_GRID_CELLS} "
                            f"cells along {axis} ({hi - lo:g} m); expected a grid of at most {MAX_GRID_CELLS} cells")
        if abs(n - round(n)) > 1e-9 * max(1.0, n):
            raise ctx.error("abstraction.cell_size_m" if a.extent_m is None else "abstraction.extent_m",
                            f"the {axis} extent {hi - lo:g} m is not a whole number of {a.cell_size_m:g} m cells")
        counts.append(round(n))
    if counts[0] * counts[1] > MAX_GRID_CELLS:
        raise ctx.error("abstraction.cell_size_m", f"the grid has {counts[0]} × {counts[1]} = {counts[0] * counts[1]} "
                        f"cells of {a.cell_size_m:g} m; expected at most {MAX_GRID_CELLS} (use larger cells or a "
                        "smaller abstraction.extent_m)")
    return ext


def _check_moves(ctx: _Ctx, a: AbstractionSpec) -> None:
    if isinstance(a.moves, list):
        if not a.moves:
            raise ctx.error("abstraction.moves", "expected at least one move")
        for i, mv in enumerate(a.moves):
            if mv not in MOVE_CATALOGUE:
                raise ctx.error(f"abstraction.moves.{i}", f"unknown move {mv!r}; expected one of {', '.join(MOVE_CATALOGUE)} "
                                "(or give a table name = [dx, dy])")
        if len(set(a.moves)) != len(a.moves):
            raise ctx.error("abstraction.moves", "a move is listed twice")
    else:
        if not a.moves:
            raise ctx.error("abstraction.moves", "expected at least one move")
        for nm, delta in a.moves.items():
            if len(delta) != 2:
                raise ctx.error(f"abstraction.moves.{nm}", f"expected [dx, dy] in cells, got {delta}")


def _check_outcomes(ctx: _Ctx, a: AbstractionSpec) -> None:
    move_names = list(a.moves) if isinstance(a.moves, dict) else a.moves
    for mv, dist in a.outcomes.items():
        if mv not in move_names:
            raise ctx.error(f"abstraction.outcomes.{mv}", f"unknown move {mv!r}; the moves are {', '.join(move_names)}")
        total = 0.0
        for off, p in dist.items():
            parts = off.split(",")
            try:
                if len(parts) != 2:
                    raise ValueError
                int(parts[0]), int(parts[1])
            except ValueError:
                raise ctx.error(f"abstraction.outcomes.{mv}.{off}", f"expected an offset key \"dx,dy\" in cells, got {off!r}") from None
            if not 0 <= p <= 1:
                raise ctx.error(f"abstraction.outcomes.{mv}.{off}", f"expected a probability in [0, 1], got {p}")
            total += p
        if abs(total - 1) > 1e-9:
            raise ctx.error(f"abstraction.outcomes.{mv}", f"probabilities must sum to 1, got {total:g}")


def _check_abstraction_numbers(ctx: _Ctx, a: AbstractionSpec) -> None:
    """The expert model's probabilities, the planning step and the blocked labels."""
    for key, val in (("p_intended", a.p_intended), ("p_stay", a.p_stay)):
        if not 0 <= val <= 1:
            raise ctx.error(f"abstraction.{key}", f"expected a probability in [0, 1], got {val}")
    if a.p_intended + a.p_stay > 1 + 1e-9:
        raise ctx.error("abstraction.p_stay", f"p_intended + p_stay must be <= 1, got {a.p_intended + a.p_stay:g}")
    if a.step_s <= 0:
        raise ctx.error("abstraction.step_s", f"expected a step > 0 s, got {a.step_s}")
    for i, lab in enumerate(a.blocked_labels):
        _check_atom(ctx, f"abstraction.blocked_labels.{i}", lab)
    for i, lab in enumerate(a.no_jump_labels):
        _check_atom(ctx, f"abstraction.no_jump_labels.{i}", lab)


# ------------------------------------------------------- ego and road users
def _check_ego_start(ctx: _Ctx, spec: ScenarioSpec, ext: list[float]) -> None:
    x, y = spec.ego.start[:2]
    if not (ext[0] <= x <= ext[1] and ext[2] <= y <= ext[3]):
        raise ctx.error("ego.start", f"the start ({x:g}, {y:g}) lies outside the gridded region {ext} m")


def _check_road_users(ctx: _Ctx, spec: ScenarioSpec) -> dict[str, Any]:
    """Check names, paths and labels of the road users; return them by name."""
    m = spec.map
    bounds = _bounds(m)
    users: dict[str, Any] = {}
    for i, u in enumerate(spec.road_users):
        k = f"road_users.{i}"
        if u.name in users:
            raise ctx.error(f"{k}.name", f"road-user name {u.name!r} is used twice; names must be unique")
        users[u.name] = u
        path = getattr(u, "path", None)
        if path is not None:
            if len(path) < 2 or any(len(p) != 2 for p in path):
                raise ctx.error(f"{k}.path", "expected at least 2 [x, y] waypoints")
            for j, (px, py) in enumerate(path):
                if not _inside(m, px, py):
                    raise ctx.error(f"{k}.path.{j}", f"waypoint ({px:g}, {py:g}) of {u.name!r} lies outside the map {bounds}")
        if isinstance(u, PedestrianSpec):
            d0, d1 = u.delay_range_s
            if not 0 <= d0 <= d1:
                raise ctx.error(f"{k}.delay_range_s", f"expected 0 <= min <= max, got {u.delay_range_s}")
            _check_atom(ctx, f"{k}.label", u.label)
        elif isinstance(u, TrafficLightSpec):
            _check_atom(ctx, f"{k}.green_label", u.green_label)
            if (u.countdown_s is None) == (u.model == "green-countdown") or (
                    u.model == "green-countdown" and u.bin_s is not None):
                raise ctx.error(f"{k}.countdown_s", f"light {u.name!r}: countdown_s is required by model = "
                                "\"green-countdown\" and applies to it only (bin_s does not); got model = "
                                f"{u.model!r}, countdown_s = {u.countdown_s!r}, bin_s = {u.bin_s!r}")
        elif isinstance(u, ZoneSpec):
            _check_zone(ctx, k, u)
        elif u.label is not None:
            _check_atom(ctx, f"{k}.label", u.label)
    return users


def _check_zone(ctx: _Ctx, k: str, u: ZoneSpec) -> None:
    """A zone: exactly one of rect and polygon, inside the map; its atoms."""
    if (u.rect is None) == (u.polygon is None):
        raise ctx.error(k, f"zone {u.name!r}: give exactly one of 'rect' and 'polygon'")
    if u.rect is not None and not (u.rect[0] < u.rect[1] and u.rect[2] < u.rect[3]):
        raise ctx.error(f"{k}.rect", f"expected [x_min, x_max, y_min, y_max] with min < max, got {u.rect}")
    if u.polygon is not None and (len(u.polygon) < 3 or any(len(p) != 2 for p in u.polygon)):
        raise ctx.error(f"{k}.polygon", "expected at least 3 [x, y] vertices")
    if u.label is not None:
        _check_atom(ctx, f"{k}.label", u.label)
    for j, lab in enumerate(u.ego_regions):
        _check_atom(ctx, f"{k}.ego_regions.{j}", lab)
    if u.p_clear + u.p_stop > 1:
        raise ctx.error(f"{k}.p_stop", f"p_clear + p_stop must be <= 1, got {u.p_clear} + {u.p_stop}")


# ------------------------------------------------------------ goal and rules
def _check_severity(ctx: _Ctx, k: str, rule: Any) -> None:
    """A severity in ``[0, MAX_COST]``, or a non-empty table of such grades keyed by atoms of the rule."""
    from riskltl.logic.formula import atoms
    from riskltl.logic.parser import parse
    from riskltl.mdp.product import MAX_COST

    grades = rule.severity if isinstance(rule.severity, dict) else {"": rule.severity}
    if not grades:
        raise ctx.error(f"{k}.severity", "expected a number or a table of grades per atom, got an empty table")
    if isinstance(rule.severity, dict) and rule.collision is not None:
        raise ctx.error(f"{k}.severity", "a collision rule is graded by its risk field: give one number, not grades")
    names = atoms(parse(rule.formula))
    for atom, value in grades.items():
        key = f"{k}.severity" + (f".{atom}" if atom else "")
        if atom and atom not in names:
            raise ctx.error(key, f"grade for atom {atom!r}, which the rule's formula {rule.formula!r} does not use; "
                            f"its atoms: {', '.join(sorted(names)) or '(none)'}")
        if not 0 <= value <= MAX_COST:
            raise ctx.error(key, f"expected a severity >= 0 and <= {MAX_COST:g}, got {value:g}")


def _check_formulas(ctx: _Ctx, spec: ScenarioSpec, users: dict[str, Any]) -> None:
    """The goal in the co-safe fragment, the rules in the safety fragment, severities, collision rules."""
    from riskltl.logic.formula import Always, Atom, Not

    _check_formula(ctx, "goal.formula", spec.goal.formula, "cosafe")
    for i, rule in enumerate(spec.rules):
        k = f"rules.{i}"
        f = _check_formula(ctx, f"{k}.formula", rule.formula, "safety")
        _check_severity(ctx, k, rule)
        if rule.collision is not None:
            if rule.collision not in users or isinstance(users[rule.collision], (TrafficLightSpec, ZoneSpec)):
                known = [n for n, u in users.items() if not isinstance(u, (TrafficLightSpec, ZoneSpec))]
                raise ctx.error(f"{k}.collision", f"no pedestrian or vehicle named {rule.collision!r}; "
                                f"known: {', '.join(known) or '(none)'}")
            if not (isinstance(f, Always) and isinstance(f.arg, Not) and isinstance(f.arg.arg, Atom)):
                raise ctx.error(f"{k}.formula", f"a collision rule must read `G !a` (a = the hit atom), got {rule.formula!r}")


# ------------------------------------------------- synthesis and the loop
def _check_synthesis(ctx: _Ctx, s: SynthesisSpec) -> None:
    if not 0 < s.gamma < 1:
        raise ctx.error("synthesis.gamma", f"expected γ in (0, 1), got {s.gamma}")
    if s.r_th is not None and (s.r_s is not None or s.r_h is not None):
        raise ctx.error("synthesis.r_th", "give either r_th (plain LP) or r_s/r_h (improved LP), not both")
    if s.r_th is None:
        rs = 1.0 if s.r_s is None else s.r_s
        rh = 2.0 if s.r_h is None else s.r_h
        if rh < rs:
            raise ctx.error("synthesis.r_h", f"expected r_h >= r_s = {rs:g}, got {rh:g}")
    if s.K <= 0:
        raise ctx.error("synthesis.K", f"expected K > 0, got {s.K}")


def _check_simulation(ctx: _Ctx, spec: ScenarioSpec) -> None:
    """Seed, speeds and times of the closed loop; the planning step a whole number of time steps."""
    a = spec.abstraction
    sim = spec.simulation
    if sim.seed < 0:
        raise ctx.error("simulation.seed", f"expected a seed >= 0, got {sim.seed}")
    if sim.target_speed_mps is not None and sim.target_speed_mps < 0:
        raise ctx.error("simulation.target_speed_mps", f"expected a speed >= 0, got {sim.target_speed_mps}")
    if sim.duration_s <= 0:
        raise ctx.error("simulation.duration_s", f"expected a duration > 0 s, got {sim.duration_s}")
    if sim.dt_s <= 0:
        raise ctx.error("simulation.dt_s", f"expected a time step > 0 s, got {sim.dt_s}")
    steps = a.step_s / sim.dt_s
    if abs(steps - round(steps)) > 1e-9 * max(1.0, steps) or round(steps) < 1:
        raise ctx.error("abstraction.step_s", f"the planning step {a.step_s:g} s must be a whole multiple of "
                        f"simulation.dt_s = {sim.dt_s:g} s")


def _check_mpc_and_vehicle(ctx: _Ctx, spec: ScenarioSpec) -> None:
    if spec.mpc.horizon < 1:
        raise ctx.error("mpc.horizon", f"expected a horizon >= 1, got {spec.mpc.horizon}")
    for i, sd in enumerate(spec.vehicle.noise_std):
        if sd < 0:
            raise ctx.error(f"vehicle.noise_std.{i}", f"expected a standard deviation >= 0, got {sd}")
    v = spec.vehicle
    if not v.speed_min_mps < v.speed_max_mps:
        raise ctx.error("vehicle.speed_max_mps", f"expected speed_max_mps > speed_min_mps = {v.speed_min_mps:g} m/s, "
                        f"got {v.speed_max_mps:g}")


def _check_highway(ctx: _Ctx, spec: ScenarioSpec) -> None:
    """The highway table's ranges: ``[low, high]`` pairs in order."""
    h = spec.highway
    if h is None:
        return
    pairs = (("road_x_m", h.road_x_m, True), ("crosswalk_x_m", h.crosswalk_x_m, True),
             ("oncoming_first_m", h.oncoming_first_m, False), ("oncoming_gap_m", h.oncoming_gap_m, False))
    for name, pair, strict in pairs:
        if pair is None:
            continue
        lo, hi = pair
        if not (lo < hi if strict else lo <= hi):
            raise ctx.error(f"highway.{name}", f"expected [low, high] with low {'<' if strict else '<='} high, got {pair}")


def _check_sumo(ctx: _Ctx, spec: ScenarioSpec) -> None:
    """The sumo table: ranges in order, the crosswalk on the road, flows by known approach."""
    m = spec.sumo
    if m is None:
        return
    for name, pair in (("road_x_m", m.road_x_m), ("crosswalk_x_m", m.crosswalk_x_m)):
        if pair is not None and not pair[0] < pair[1]:
            raise ctx.error(f"sumo.{name}", f"expected [low, high] with low < high, got {pair}")
    if m.crosswalk_x_m is not None and not (m.road_x_m[0] < m.crosswalk_x_m[0] and m.crosswalk_x_m[1] < m.road_x_m[1]):
        raise ctx.error("sumo.crosswalk_x_m", f"expected inside road_x_m {m.road_x_m}, got {m.crosswalk_x_m}")
    known = tuple(f"{d}{t}" for d in ("north", "south", "east", "west") for t in ("", "_left", "_right")
                  if f"{d}{t}" not in ("north_left", "north_right")) if m.layout == "intersection" else ("east", "west")
    for k, v in m.vehicles_per_hour.items():
        if k not in known:
            raise ctx.error(f"sumo.vehicles_per_hour.{k}", f"expected a direction of travel of the {m.layout}: "
                            + " or ".join(known))
        if not (isinstance(v, (int, float)) and v >= 0):
            raise ctx.error(f"sumo.vehicles_per_hour.{k}", f"expected a flow >= 0 vehicles per hour, got {v!r}")
