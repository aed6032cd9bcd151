"""Building a validated scenario: the map, grid, MDPs, road users, rules, vehicle and MPC.

This module owns :class:`BuiltScenario`, the planning objects of a scenario, and
:func:`_build`, which makes them from a validated
:class:`~riskltl.experiments.scenario.schema.ScenarioSpec`: the semantic map and its regions,
the grid abstraction (blocked cells, moves and their outcome distributions, expert or sampled
from the bicycle), the ego MDP from the ego point's start cell, the road users and their
composition, the rules (collision rules graded by the risk fields), the synthesis and loop
configurations, the footprint and the MPC. What the model classes refuse
(:class:`~riskltl.errors.ModelError`, :class:`~riskltl.errors.SpecError`) is raised as a
:class:`~riskltl.errors.ScenarioError` naming the scenario key it came from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from riskltl.errors import ModelError, SpecError
from riskltl.experiments.scenario.conversion import _Ctx
from riskltl.experiments.scenario.schema import (
    MOVE_CATALOGUE,
    AbstractionSpec,
    MapSpec,
    PedestrianSpec,
    RuleSpec,
    ScenarioSpec,
    TrafficLightSpec,
    VehicleUserSpec,
    ZoneSpec,
)

__all__ = ["BuiltScenario"]


@dataclass(eq=False)
class BuiltScenario:
    """The planning objects of a scenario (:meth:`Scenario.build`).

    Attributes
    ----------
    spec
        The validated specification.
    semantic_map, grid, ego_mdp
        Map, grid abstraction and the ego MDP over its cells.
    users
        The road users (:mod:`riskltl.vehicle.road_user`), in file order.
    world
        The composition of the ego MDP with the users' chains.
    goal
        The goal formula text.
    rules
        :class:`~riskltl.mdp.product.Rule` objects (collision rules carry their field).
    bicycle, mpc
        The vehicle model and its MPC.
    x0
        The initial state ``[p_x, p_y, θ, v]``.
    synthesis, loop, footprint
        The closed loop's :class:`~riskltl.worlds.config.SynthesisConfig`,
        :class:`~riskltl.worlds.config.LoopConfig` and :class:`~riskltl.worlds.config.Footprint`.
    """

    spec: ScenarioSpec
    semantic_map: Any
    grid: Any
    ego_mdp: Any
    users: list[Any]
    world: Any
    goal: str
    rules: list[Any]
    bicycle: Any
    mpc: Any
    x0: np.ndarray
    synthesis: Any
    loop: Any
    footprint: Any
    _product: Any = None

    def product(self) -> Any:
        """The reachable product from the initial state (built once)."""
        if self._product is None:
            from riskltl.mdp.product import build_product

            self._product = build_product(self.world, self.goal, self.rules, cost=self.synthesis.cost)
        return self._product

    def simulate(self, **kwargs: Any) -> Any:
        """Run the closed loop (:func:`riskltl.worlds.closed_loop.simulate`); ``kwargs`` replace its arguments."""
        from riskltl.worlds.closed_loop import simulate

        args: dict[str, Any] = dict(mpc=self.mpc, synthesis=self.synthesis, loop=self.loop, footprint=self.footprint)
        args.update(kwargs)
        return simulate(self.semantic_map, self.grid, self.ego_mdp, self.users, self.goal, self.rules,
                        self.bicycle, [float(v) for v in self.x0], **args)


def _moves(spec: AbstractionSpec) -> dict[str, tuple[int, int]]:
    if isinstance(spec.moves, dict):
        return {k: (int(v[0]), int(v[1])) for k, v in spec.moves.items()}
    return {k: MOVE_CATALOGUE[k] for k in spec.moves}


def _wrap(ctx: _Ctx, key: str, fn: Any, *args: Any, **kw: Any) -> Any:
    """``fn(*args, **kw)``, with a model or spec error raised as a scenario error at ``key``."""
    try:
        return fn(*args, **kw)
    except (ModelError, SpecError) as exc:
        raise ctx.error(key, str(exc)) from None


def _build(spec: ScenarioSpec, file: str | None) -> BuiltScenario:
    from riskltl.mdp.model import compose

    ctx = _Ctx(file)
    smap = _semantic_map(ctx, spec.map)
    grid, moves = _grid(ctx, spec, smap)
    bicycle = _bicycle(ctx, spec)
    outcomes = _outcomes(ctx, spec.abstraction, moves, grid, bicycle)
    x0, ego = _ego_mdp(ctx, spec, grid, smap, outcomes)
    users = _road_users(ctx, spec, grid, smap)
    world = _wrap(ctx, "road_users", compose, ego, *(u.chain() for u in users))
    carried = set(world.aps)
    rules = _rules(ctx, spec, grid, users, carried, x0)
    syn, loop, footprint = _loop_configs(ctx, spec)
    mpc = _mpc(ctx, spec, bicycle)
    _check_goal_atoms(ctx, spec, carried)
    return BuiltScenario(spec=spec, semantic_map=smap, grid=grid, ego_mdp=ego, users=users, world=world,
                         goal=spec.goal.formula, rules=rules, bicycle=bicycle, mpc=mpc, x0=x0, synthesis=syn,
                         loop=loop, footprint=footprint)


# ------------------------------------------------------- map, grid and ego
def _semantic_map(ctx: _Ctx, m: MapSpec) -> Any:
    """The semantic map with its regions."""
    from riskltl.vehicle.semantic_map import Region, SemanticMap

    smap = SemanticMap(m.x_min_m, m.x_max_m, m.y_min_m, m.y_max_m)
    for i, r in enumerate(m.regions):
        if r.rect is not None:
            x_lo, x_hi, y_lo, y_hi = r.rect
            reg = Region.rect(r.name, r.label, x_lo, x_hi, y_lo, y_hi, colour=r.colour)
        else:
            reg = _wrap(ctx, f"map.regions.{i}.polygon", Region.polygon, r.name, r.label, r.polygon, colour=r.colour)
        _wrap(ctx, f"map.regions.{i}", smap.add, reg)
    return smap


def _grid(ctx: _Ctx, spec: ScenarioSpec, smap: Any) -> tuple[Any, dict[str, tuple[int, int]]]:
    """The grid abstraction (cells with a blocked label blocked) and its moves."""
    from riskltl.vehicle.abstraction import GridAbstraction

    m = spec.map
    a = spec.abstraction
    ext = a.extent_m if a.extent_m is not None else [m.x_min_m, m.x_max_m, m.y_min_m, m.y_max_m]
    moves = _moves(a)
    probe = _wrap(ctx, "abstraction", GridAbstraction, *ext, a.cell_size_m, moves=moves, off_map=a.off_map)
    blocked = np.zeros(probe.num_cells, dtype=bool)
    for lab in a.blocked_labels:
        blocked |= smap.label_mask(lab, probe)
    no_jump = [smap.label_mask(lab, probe) for lab in a.no_jump_labels]
    grid = _wrap(ctx, "abstraction", GridAbstraction, *ext, a.cell_size_m, moves=moves, blocked=blocked,
                 off_map=a.off_map, no_jump=no_jump)
    return grid, moves


def _bicycle(ctx: _Ctx, spec: ScenarioSpec) -> Any:
    """The ego's kinematic bicycle (its time step the simulation's)."""
    from riskltl.vehicle.bicycle import Bicycle, BicycleParams

    v = spec.vehicle
    noise = np.diag(np.square(v.noise_std)) if any(s > 0 for s in v.noise_std) else None
    params = _wrap(ctx, "vehicle", BicycleParams, wheelbase_m=v.wheelbase_m, dt_s=spec.simulation.dt_s,
                   steer_max_rad=v.steer_max_rad, accel_min_mps2=v.accel_min_mps2, accel_max_mps2=v.accel_max_mps2,
                   speed_min_mps=v.speed_min_mps, speed_max_mps=v.speed_max_mps, noise_cov=noise)
    return Bicycle(params)


def _outcomes(ctx: _Ctx, a: AbstractionSpec, moves: dict[str, tuple[int, int]], grid: Any,
              bicycle: Any) -> dict[str, dict[tuple[int, int], float]]:
    """Each move's landing offsets → probability: expert or sampled, then the file's replacements."""
    from riskltl.vehicle.abstraction import bicycle_outcomes, expert_outcomes

    if a.transition == "expert":
        outcomes: dict[str, dict[tuple[int, int], float]] = _wrap(
            ctx, "abstraction", expert_outcomes, moves, p_intended=a.p_intended, p_stay=a.p_stay)
    else:
        outcomes = _wrap(ctx, "abstraction", bicycle_outcomes, grid, bicycle, step_s=a.step_s, n_samples=a.n_samples,
                         seed=a.seed, heading_std_rad=a.heading_std_rad, speed_std_mps=a.speed_std_mps)
    for mv, dist in a.outcomes.items():
        outcomes[mv] = {tuple(int(c) for c in off.split(",")): p for off, p in dist.items()}  # type: ignore[misc]
    return outcomes


def _ego_mdp(ctx: _Ctx, spec: ScenarioSpec, grid: Any, smap: Any,
             outcomes: dict[str, dict[tuple[int, int], float]]) -> tuple[np.ndarray, Any]:
    """The initial state and the ego MDP over the grid, starting in the ego point's cell."""
    x0 = np.array(spec.ego.start, dtype=float)
    e = spec.ego
    offset = e.length_m / 2 - e.rear_overhang_m if e.point_offset_m is None else e.point_offset_m
    px, py = x0[0] + offset * math.cos(x0[2]), x0[1] + offset * math.sin(x0[2])
    start_cell = grid.cell_of(px, py)
    if start_cell < 0 or grid.blocked[start_cell]:
        raise ctx.error("ego.start", f"the ego point ({px:g}, {py:g}) at the start is off the grid or in a blocked cell")
    ego = _wrap(ctx, "abstraction", grid.to_mdp, outcomes, labels=smap.cell_labels(grid), initial=int(start_cell))
    return x0, ego


def _road_users(ctx: _Ctx, spec: ScenarioSpec, grid: Any = None, smap: Any = None) -> list[Any]:
    """The road users in file order (their chains step with the planning step)."""
    from riskltl.vehicle.countdown_light import CountdownLight
    from riskltl.vehicle.road_user import OncomingVehicle, Pedestrian
    from riskltl.vehicle.traffic_light import TrafficLight

    a = spec.abstraction
    users: list[Any] = []
    for i, u in enumerate(spec.road_users):
        k = f"road_users.{i}"
        if isinstance(u, PedestrianSpec):
            obj = _wrap(ctx, k, Pedestrian, u.name, u.path, speed_mps=u.speed_mps, delay_range_s=tuple(u.delay_range_s),
                        step_s=a.step_s, n_positions=u.n_positions, p_start=u.p_start, p_forward=u.p_forward,
                        label=u.label, delay_s=u.delay_s)
        elif isinstance(u, ZoneSpec):
            obj = _zone(ctx, k, u, a.step_s, grid, smap)
        elif isinstance(u, TrafficLightSpec) and u.model == "green-countdown":
            obj = _wrap(ctx, k, CountdownLight, u.name, green_s=u.green_s, red_s=u.red_s, countdown_s=u.countdown_s,
                        yellow_s=u.yellow_s, offset_s=u.offset_s, step_s=a.step_s, green_label=u.green_label,
                        position_xy=None if u.position is None else tuple(u.position))
        elif isinstance(u, TrafficLightSpec):
            obj = _wrap(ctx, k, TrafficLight, u.name, green_s=u.green_s, red_s=u.red_s, yellow_s=u.yellow_s,
                        offset_s=u.offset_s, step_s=a.step_s, p_green_to_next=u.p_green_to_next,
                        p_yellow_to_red=u.p_yellow_to_red, p_red_to_green=u.p_red_to_green,
                        green_label=u.green_label, position_xy=None if u.position is None else tuple(u.position),
                        model=u.model, bin_s=u.bin_s, green_margin_s=u.green_margin_s)
        else:
            kw = dict(speed_mps=u.speed_mps, speed_std_mps=u.speed_std_mps, step_s=a.step_s, n_positions=u.n_positions,
                      p_forward=u.p_forward, label=u.label, speed_run_mps=u.speed_run_mps, p_arrive=u.p_arrive)
            if u.collision_label is None:
                obj = _wrap(ctx, k, OncomingVehicle, u.name, u.path, **kw)
            else:  # the composed state carries the hit atom (riskltl.vehicle.occupancy)
                from riskltl.vehicle.occupancy import OccupyingVehicle

                obj = _wrap(ctx, k, OccupyingVehicle, u.name, u.path, grid=grid, collision_label=u.collision_label,
                            length_m=u.length_m, width_m=u.width_m, margin_m=spec.ego.width_m / 2, **kw)
        users.append(obj)
    return users


def _calibration_path(ctx: _Ctx, key: str, name: str) -> Path:
    """A calibration file: relative to the scenario file, else among the bundled data files."""
    p = Path(name)
    candidates = [p] if p.is_absolute() else (
        ([Path(ctx.file).parent / p] if ctx.file else []) + [Path.cwd() / p, Path(__file__).parents[2] / "data" / p])
    for c in candidates:
        if c.is_file():
            return c
    raise ctx.error(key, f"calibration file {name!r} not found (looked in: {', '.join(str(c.parent) for c in candidates)})")


def _zone(ctx: _Ctx, k: str, u: ZoneSpec, step_s: float, grid: Any, smap: Any) -> Any:
    """A conflict zone: its polygon, its chain (prior or calibrated) and its ego regions."""
    from riskltl.vehicle.conflict_zone import ConflictZone
    from riskltl.vehicle.estimation import load_chains

    if u.rect is not None:
        x0, x1, y0, y1 = u.rect
        poly: list[list[float]] = [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]
    else:
        poly = u.polygon or []
    est = None
    if u.chain != "prior":
        chains = _wrap(ctx, f"{k}.chain", load_chains, _calibration_path(ctx, f"{k}.chain", u.chain))
        if u.name not in chains:
            raise ctx.error(f"{k}.chain", f"the calibration file {u.chain!r} has no chain named {u.name!r}; it has: "
                            f"{', '.join(chains) or '(none)'}")
        est = chains[u.name]
        want = ("other", *u.ego_regions) if (u.ego_regions or est.num_regions > 1) else ("all",)
        if tuple(est.regions) != want:
            raise ctx.error(f"{k}.ego_regions", f"the calibrated chain {u.name!r} has ego regions {list(est.regions)}, "
                            f"the zone expects {list(want)} (`other`, then ego_regions)")
    elif u.ego_regions:
        raise ctx.error(f"{k}.ego_regions", "ego regions need a calibrated chain (chain = a calibration file)")
    zone = _wrap(ctx, k, ConflictZone, u.name, poly, step_s=step_s, n_arrival_bins=u.n_arrival_bins, bin_s=u.bin_s,
                 stopped_speed_mps=u.stopped_speed_mps, margin_m=u.margin_m, transitions=est, p_arrive=u.p_arrive,
                 p_clear=u.p_clear, p_stop=u.p_stop, label=u.label, min_probability=u.min_probability)
    if est is not None and est.states and tuple(est.states) != tuple(zone.state_names()):
        raise ctx.error(f"{k}.chain", f"the calibrated chain {u.name!r} has states {list(est.states)}, the zone "
                        f"{zone.state_names()} (n_arrival_bins = {u.n_arrival_bins})")
    if zone.num_regions > 1:
        zone.set_ego_regions(ego_regions(grid, smap, u.ego_regions))
    return zone


def ego_regions(grid: Any, smap: Any, labels: list[str]) -> np.ndarray:
    """``ρ`` over the ego's cells: region ``k`` (1-based) for the first of ``labels`` a cell carries, else 0."""
    cell_labels = smap.cell_labels(grid)
    rho = np.zeros(grid.num_cells, dtype=np.int64)
    for c, labs in enumerate(cell_labels):
        for k, lab in enumerate(labels):
            if lab in labs:
                rho[c] = k + 1
                break
    return rho


# ------------------------------------------------------------------- rules
def _missing_atoms_error(ctx: _Ctx, key: str, missing: list[str], carried: set[str]) -> Any:
    return ctx.error(key, f"atom {missing[0]!r} is carried by no region or road user; "
                     f"known atoms: {', '.join(sorted(carried)) or '(none)'}")


def _rules(ctx: _Ctx, spec: ScenarioSpec, grid: Any, users: list[Any], carried: set[str],
           x0: np.ndarray) -> list[Any]:
    """The rules in file order: plain rules over carried atoms, collision rules graded by the fields."""
    from riskltl.logic.formula import atoms
    from riskltl.logic.parser import parse
    from riskltl.mdp.product import Rule

    rules = []
    for i, rs in enumerate(spec.rules):
        k = f"rules.{i}"
        if rs.collision is None:
            missing = sorted(atoms(parse(rs.formula)) - carried)
            if missing:
                raise _missing_atoms_error(ctx, f"{k}.formula", missing, carried)
            rules.append(Rule(rs.formula, rs.severity, name=rs.name))
            continue
        rules.append(_collision_rule(ctx, spec, k, rs, grid, users, carried, x0))
    return rules


def _collision_rule(ctx: _Ctx, spec: ScenarioSpec, k: str, rs: RuleSpec, grid: Any, users: list[Any],
                    carried: set[str], x0: np.ndarray) -> Any:
    """A collision rule: its cost the overlap of the ego's and the user's risk fields.

    ``G !a`` with ``a`` the user's ``collision_label`` (a label of the composed state) is charged in
    full where ``a`` holds and graded by the field elsewhere; with a fresh ``a`` (no state carries
    it) the rule is the field alone, a hit being the field's weight 1."""
    from riskltl.logic.formula import atoms
    from riskltl.logic.parser import parse

    hit = sorted(atoms(parse(rs.formula)))
    j = [u.name for u in users].index(rs.collision)
    joint = getattr(users[j], "collision_label", None)
    if hit and joint is not None and hit[0] == joint:  # a label of the composed state: an ordinary rule, graded
        return _collision_field_rule(ctx, spec, k, rs, grid, users, x0, formula=rs.formula)
    if hit and hit[0] in carried:
        raise ctx.error(f"{k}.formula", f"the hit atom {hit[0]!r} of a collision rule must be fresh, but a region "
                        "or road user carries it")
    # the hit atom is carried by no state: a hit is the field's weight 1 (the full severity)
    return _collision_field_rule(ctx, spec, k, rs, grid, users, x0, formula="G true")


def _collision_field_rule(ctx: _Ctx, spec: ScenarioSpec, k: str, rs: RuleSpec, grid: Any, users: list[Any],
                          x0: np.ndarray, formula: str) -> Any:
    """The rule ``formula`` whose non-violating states cost ``severity · w`` (``w`` the risk-field overlap)."""
    from riskltl.vehicle.risk_field import GaussianRiskField
    from riskltl.worlds.collision import collision_rule

    j = [u.name for u in users].index(rs.collision)
    uspec = spec.road_users[j]
    if isinstance(uspec, PedestrianSpec):
        size = (2 * uspec.radius_m, 2 * uspec.radius_m)
    elif isinstance(uspec, VehicleUserSpec):
        size = (uspec.length_m, uspec.width_m)
    else:  # pragma: no cover - refused by validation
        raise ctx.error(f"{k}.collision", "a traffic light cannot be hit")
    us = uspec.speed_mps if rs.user_speed_mps is None else rs.user_speed_mps
    heading = float(x0[2]) if rs.ego_heading_rad is None else rs.ego_heading_rad
    L, W = spec.ego.length_m, spec.ego.width_m

    def user_field(x: float, y: float, h: float, s: float, size: tuple[float, float] = size) -> Any:
        return GaussianRiskField(x, y, h, s, length_m=size[0], width_m=size[1])

    def ego_field(x: float, y: float, h: float, s: float, L: float = L, W: float = W) -> Any:
        return GaussianRiskField(x, y, h, s, length_m=L, width_m=W)

    return _wrap(ctx, k, collision_rule, grid, users, j, rs.severity, formula=formula, name=rs.name or rs.formula,
                 ego_heading_rad=heading, ego_speed_mps=rs.ego_speed_mps, user_speed_mps=us,
                 ego_field=ego_field, user_field=user_field)


def _check_goal_atoms(ctx: _Ctx, spec: ScenarioSpec, carried: set[str]) -> None:
    """The goal's atoms must be carried somewhere."""
    from riskltl.logic.formula import atoms
    from riskltl.logic.parser import parse

    missing = sorted(atoms(parse(spec.goal.formula)) - carried)
    if missing:
        raise _missing_atoms_error(ctx, "goal.formula", missing, carried)


# ------------------------------------------------------- the closed loop
def _loop_configs(ctx: _Ctx, spec: ScenarioSpec) -> tuple[Any, Any, Any]:
    """The closed loop's synthesis and loop configurations and the bodies' footprint."""
    from riskltl.worlds.config import Footprint, LoopConfig, SynthesisConfig

    a = spec.abstraction
    s = spec.synthesis
    syn = _wrap(ctx, "synthesis", SynthesisConfig, gamma=s.gamma, r_th=s.r_th, r_s=s.r_s, r_h=s.r_h, K=s.K,
                cost=s.cost, method=s.method)
    sim = spec.simulation
    loop = _wrap(ctx, "simulation", LoopConfig, duration_s=sim.duration_s, decision_period_s=a.step_s,
                 target_speed_mps=sim.target_speed_mps, decision_rule=sim.decision_rule, seed=sim.seed,
                 stop_at_goal=sim.stop_at_goal, ego_point_offset_m=spec.ego.point_offset_m,
                 commit_moves=sim.commit_moves)
    vehicles = [u for u in spec.road_users if isinstance(u, VehicleUserSpec)]
    peds = [u for u in spec.road_users if isinstance(u, PedestrianSpec)]
    fp_kw: dict[str, float] = {"ego_length_m": spec.ego.length_m, "ego_width_m": spec.ego.width_m,
                               "ego_rear_overhang_m": spec.ego.rear_overhang_m}
    if vehicles:
        fp_kw.update(vehicle_length_m=vehicles[0].length_m, vehicle_width_m=vehicles[0].width_m)
    if peds:
        fp_kw["pedestrian_radius_m"] = peds[0].radius_m
    footprint = _wrap(ctx, "ego", Footprint, **fp_kw)
    return syn, loop, footprint


def _mpc(ctx: _Ctx, spec: ScenarioSpec, bicycle: Any) -> Any:
    """The MPC tracking the moves' reference points; it keeps the car on the map."""
    from riskltl.vehicle.mpc import MPC

    m = spec.map
    return _wrap(ctx, "mpc", MPC, bicycle, horizon=spec.mpc.horizon, q_diag=tuple(spec.mpc.q_diag),
                 r_diag=tuple(spec.mpc.r_diag), max_iter=spec.mpc.max_iter,
                 position_bounds_m=(m.x_min_m, m.x_max_m, m.y_min_m, m.y_max_m))
