"""The scenario schema: one dataclass per TOML table, with each key's type, unit, default and doc.

This module owns the shape of a scenario file: the table classes (:class:`ScenarioSpec` and the
sections it holds), the field metadata (``doc``, ``unit``, ``length``, ``required``) that
validation (:mod:`riskltl.experiments.scenario.conversion`) and the key reference
(:mod:`riskltl.experiments.scenario.docs`) read, the catalogue of named grid moves, the road-user
kinds and the sections that default to all defaults. It checks nothing itself.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any, Literal, Union

__all__ = [
    "MOVE_CATALOGUE",
    "RegionSpec",
    "MapSpec",
    "AbstractionSpec",
    "EgoSpec",
    "PedestrianSpec",
    "TrafficLightSpec",
    "VehicleUserSpec",
    "ZoneSpec",
    "RoadUserSpec",
    "GoalSpec",
    "RuleSpec",
    "SynthesisSpec",
    "VehicleSpec",
    "MPCSpec",
    "SimulationSpec",
    "HighwaySpec",
    "SumoSpec",
    "ScenarioSpec",
]

#: Move names that ``abstraction.moves`` may list, with their offsets ``(dx, dy)`` [cells].
MOVE_CATALOGUE: dict[str, tuple[int, int]] = {
    "stay": (0, 0),
    "e": (1, 0), "ne": (1, 1), "n": (0, 1), "nw": (-1, 1),
    "w": (-1, 0), "sw": (-1, -1), "s": (0, -1), "se": (1, -1),
    "ee": (2, 0), "nn": (0, 2), "ww": (-2, 0), "ss": (0, -2),
}


_HALF_PI = math.pi / 2


def _opt(default: Any, doc: str, unit: str = "", length: int | None = None, **extra: Any) -> Any:
    """A schema field with a default and its documentation.

    ``extra`` may hold bounds that validation enforces on a number (on each entry of an array):
    ``gt``, ``ge`` (lower, strict or not), ``lt``, ``le`` (upper).
    """
    meta = {"doc": doc, "unit": unit, "length": length, **extra}
    if isinstance(default, (list, dict)):
        def factory(d: Any = default) -> Any:
            return copy.deepcopy(d)

        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


def _req(doc: str, unit: str = "", length: int | None = None, **extra: Any) -> Any:
    """A required schema field."""
    return field(metadata={"doc": doc, "unit": unit, "length": length, "required": True, **extra})


# ------------------------------------------------------------------ the schema
@dataclass(kw_only=True)
class RegionSpec:
    """A labelled region of the map: give exactly one of ``rect`` and ``polygon``."""

    name: str = _req("Unique name of the region (pictures, messages).")
    label: str = _req("Atomic proposition true on the region's cells, `[a-z][a-z0-9_]*`.")
    rect: list[float] | None = _opt(None, "Axis-aligned rectangle `[x_min, x_max, y_min, y_max]`.", "m", length=4)
    polygon: list[list[float]] | None = _opt(None, "Simple polygon, a list of `[x, y]` vertices (at least 3).", "m")
    colour: str | None = _opt(None, "Matplotlib colour; default by label.")


@dataclass(kw_only=True)
class MapSpec:
    """The map: its bounds and labelled regions. A cell carries a label iff its centre lies in a
    region with that label."""

    x_min_m: float = _opt(0.0, "Left edge of the map.", "m")
    x_max_m: float = _req("Right edge of the map.", "m")
    y_min_m: float = _opt(0.0, "Lower edge of the map.", "m")
    y_max_m: float = _req("Upper edge of the map.", "m")
    regions: list[RegionSpec] = _opt([], "Labelled regions, `[[map.regions]]` tables.")


@dataclass(kw_only=True)
class AbstractionSpec:
    """The grid abstraction of the ego's planar position into an MDP."""

    cell_size_m: float = _opt(2.0, "Side of a square cell.", "m")
    extent_m: list[float] | None = _opt(
        None, "Gridded region `[x_min, x_max, y_min, y_max]`, whole numbers of cells; default the map bounds.",
        "m", length=4)
    moves: list[str] | dict[str, list[int]] = _opt(
        ["stay", "e", "ne", "n", "nw", "w", "sw", "s", "se"],
        "Actions: names from the catalogue (`stay`, the 8 compass moves, `ee nn ww ss` two cells), "
        "or a table `name = [dx, dy]` of offsets in cells.")
    transition: Literal["expert", "computed"] = _opt(
        "expert", "`expert`: predefined probabilities (the paper); `computed`: sampled from the noisy bicycle.")
    p_intended: float = _opt(0.8, "Expert model: probability of the intended cell.", "1")
    p_stay: float = _opt(0.1, "Expert model: probability of staying in the start cell.", "1")
    outcomes: dict[str, dict[str, float]] = _opt(
        {}, "Per move name, landing offsets `\"dx,dy\"` → probability, replacing that move's computed "
        "or expert distribution (e.g. a `stay` that may roll one cell forward).")
    step_s: float = _opt(1.0, "Duration of one abstraction (planning) step; road-user chains use it too.", "s")
    blocked_labels: list[str] = _opt([], "Cells carrying one of these labels are impassable (never entered).")
    no_jump_labels: list[str] = _opt(
        [], "A move whose straight path passes over a cell carrying one of these labels, without starting or "
        "ending in such a cell, is unavailable there (moves land without visiting the cells in between).")
    off_map: Literal["block", "stay"] = _opt(
        "block", "`block`: a move whose target is off the grid or blocked is unavailable; `stay`: it stays.")
    n_samples: int = _opt(2000, "Computed model: samples per move.", ge=1)
    seed: int = _opt(0, "Computed model: seed of the sampling.", ge=0)
    heading_std_rad: float = _opt(0.05, "Computed model: spread of the start heading.", "rad", ge=0)
    speed_std_mps: float = _opt(0.2, "Computed model: spread of the start speed.", "m/s", ge=0)


@dataclass(kw_only=True)
class EgoSpec:
    """The ego vehicle's start and body."""

    start: list[float] = _req("Initial state `[p_x, p_y, θ, v]` (rear axle).", "m, m, rad, m/s", length=4)
    length_m: float = _opt(4.5, "Body length (pictures, clearances).", "m", gt=0)
    width_m: float = _opt(1.8, "Body width (pictures, clearances).", "m", gt=0)
    rear_overhang_m: float = _opt(0.9, "Rear bumper to rear axle.", "m", ge=0)
    point_offset_m: float | None = _opt(
        None, "Distance ahead of the rear axle of the ego point: its cell is the ego's abstract state and its "
        "labels are the ego's; default the body centre (`length_m / 2 - rear_overhang_m`).", "m")


@dataclass(kw_only=True)
class PedestrianSpec:
    """`kind = "pedestrian"`: crosses along `path`; chain `waiting, cross_0…, off`, label `p` while crossing."""

    kind: Literal["pedestrian"] = _req("Road-user kind.")
    name: str = _req("Unique name.")
    path: list[list[float]] = _req("Crossing path, `[x, y]` waypoints (curb to curb).", "m")
    speed_mps: float = _opt(1.4, "Walking speed.", "m/s", gt=0)
    delay_range_s: list[float] = _opt([0.0, 5.0], "Start delay drawn uniformly in `[min, max]`.", "s", length=2)
    delay_s: float | None = _opt(None, "Fixes the start delay instead of drawing it.", "s", ge=0)
    n_positions: int | None = _opt(None, "Crossing states; default `ceil(length / (speed · step))`.", ge=1)
    p_start: float | None = _opt(None, "Chain: probability per step of starting; default `step / mean delay`.", "1", ge=0, le=1)
    p_forward: float | None = _opt(None, "Chain: probability per step of advancing; default from the speed.", "1", ge=0, le=1)
    label: str = _opt("p", "Atom true while on the crossing.")
    radius_m: float = _opt(0.4, "Body radius (collision check); the risk field's size is its diameter.", "m", gt=0)


@dataclass(kw_only=True)
class TrafficLightSpec:
    """`kind = "traffic_light"`: a deterministic green/(yellow)/red cycle; chain with label `g` on green."""

    kind: Literal["traffic_light"] = _req("Road-user kind.")
    name: str = _req("Unique name.")
    green_s: float = _opt(10.0, "Green duration.", "s", gt=0)
    red_s: float = _opt(10.0, "Red duration.", "s", gt=0)
    yellow_s: float = _opt(0.0, "Yellow duration (0: no yellow state).", "s", ge=0)
    offset_s: float = _opt(0.0, "Phase offset: at time t the cycle (green first) is at `t + offset_s`.", "s")
    p_green_to_next: float | None = _opt(None, "Chain: switching probability out of green per step.", "1", ge=0, le=1)
    p_yellow_to_red: float | None = _opt(None, "Chain: switching probability out of yellow per step.", "1", ge=0, le=1)
    p_red_to_green: float | None = _opt(None, "Chain: switching probability out of red per step.", "1", ge=0, le=1)
    green_label: str = _opt("g", "Atom true while green.")
    position: list[float] | None = _opt(None, "Where the light stands `[x, y]` (pictures).", "m", length=2)
    model: Literal["memoryless", "phase-clock", "phase-bins", "green-countdown"] = _opt(
        "memoryless", "Planning chain: `memoryless` (green/red states with geometric sojourns, the paper's), "
        "`phase-clock` (one state per planning step of the known cycle, deterministic; durations and offset "
        "must be whole multiples of the step), `phase-bins` (each phase cut into bins of `bin_s`, left "
        "with probability step / bin length: how far the phase has run, to a bin) or `green-countdown` (the "
        "last `countdown_s` of green one state per step, the rest of green, yellow and red memoryless).")
    bin_s: float | None = _opt(None, "Bin length of `model = \"phase-bins\"` (required there, refused otherwise).",
                               "s", gt=0)
    green_margin_s: float = _opt(0.0, "`model = \"phase-clock\"` only: the planner's chain reads the first and "
                                 "last `green_margin_s` of green as not green (a whole number of planning steps; "
                                 "the simulated light is unchanged): a car crosses a cell border during a step, so "
                                 "a plan then enters the junction after the green began and leaves it before it ends.", "s", ge=0)
    countdown_s: float | None = _opt(None, "The clocked end of green of `model = \"green-countdown\"` (required "
                                     "there, refused otherwise; a whole number of planning steps).", "s", gt=0)


@dataclass(kw_only=True)
class VehicleUserSpec:
    """`kind = "vehicle"`: another car driving its lane `path`; chain `lane_0…, gone`."""

    kind: Literal["vehicle"] = _req("Road-user kind.")
    name: str = _req("Unique name.")
    path: list[list[float]] = _req("Lane centre line, `[x, y]` waypoints in driving direction.", "m")
    speed_mps: float = _opt(8.0, "Nominal speed.", "m/s", gt=0)
    speed_std_mps: float = _opt(1.0, "Spread of the run's speed (drawn once per run).", "m/s", ge=0)
    speed_run_mps: float | None = _opt(None, "Fixes the run's speed instead of drawing it.", "m/s", ge=0)
    n_positions: int | None = _opt(None, "Lane states; default `ceil(length / (speed · step))`.", ge=1)
    p_forward: float | None = _opt(None, "Chain: probability per step of advancing; default from the speed.", "1", ge=0, le=1)
    label: str | None = _opt(None, "Optional atom true while the vehicle is on its lane.")
    p_arrive: float = _opt(0.0, "Chain: probability per step that another vehicle appears at the path's start "
                           "once this one is gone (a stream of traffic; 0: `gone` is absorbing).", "1", ge=0, le=1)
    length_m: float = _opt(4.5, "Body length (risk field, pictures).", "m", gt=0)
    width_m: float = _opt(1.8, "Body width (risk field, pictures).", "m", gt=0)
    collision_label: str | None = _opt(
        None, "Atom of the composed state that holds where the ego's cell meets this vehicle's body (its lane "
        "stretch, grown by half the ego's width; riskltl.vehicle.occupancy), e.g. `v` for the paper's `G !v`.")


@dataclass(kw_only=True)
class ZoneSpec:
    """`kind = "zone"`: a conflict zone of the ego's corridor, whatever traffic fills it (docs/road_users.md);
    chain `clear, arrive_1…arrive_K, occupied_moving, occupied_stopped`, label `v_<name>` while occupied."""

    kind: Literal["zone"] = _req("Road-user kind.")
    name: str = _req("Unique name.")
    rect: list[float] | None = _opt(None, "The zone as a rectangle `[x_min, x_max, y_min, y_max]` (give `rect` or "
                                    "`polygon`).", "m", length=4)
    polygon: list[list[float]] | None = _opt(None, "The zone as a polygon, `[x, y]` vertices (at least 3).", "m")
    n_arrival_bins: int = _opt(3, "`K`, the number of time-to-arrival bins.", ge=1)
    bin_s: float | None = _opt(None, "Width of one arrival bin; default `abstraction.step_s`.", "s", gt=0)
    stopped_speed_mps: float = _opt(0.5, "A vehicle at or below this speed is standing.", "m/s", ge=0)
    margin_m: float = _opt(0.0, "A vehicle within this distance of the zone counts as inside (its body reaches in).",
                           "m", ge=0)
    chain: str = _opt("prior", "The chain: `prior` (structural, `p_arrive`, `p_clear`, `p_stop`) or a calibration "
                      "file (`riskltl calibrate`; a path relative to the scenario file, or a bundled data file) "
                      "holding a chain of this zone's name.")
    p_arrive: float = _opt(0.1, "Prior: probability per step that a clear zone sees an arrival.", "1", ge=0, le=1)
    p_clear: float = _opt(0.5, "Prior: probability per step that an occupied zone clears.", "1", ge=0, le=1)
    p_stop: float = _opt(0.1, "Prior: probability per step that a moving occupant stops.", "1", ge=0, le=1)
    min_probability: float = _opt(0.0, "Planning sparsity: transitions below this probability are dropped and the "
                                  "row renormalised (the loop rebuilds its product if the truth takes one).", "1",
                                  ge=0, lt=0.5)
    ego_regions: list[str] = _opt(
        [], "Ego regions of an ego-conditioned chain: map labels; an ego cell is in region `k` (1-based) if it "
        "carries the `k`-th label (the first that matches), else in region 0 (`other`). Must match the "
        "calibration file's regions (`other`, then these labels).")
    label: str | None = _opt(None, "The occupied atom; default `v_<name>`.")


RoadUserSpec = Union[PedestrianSpec, TrafficLightSpec, VehicleUserSpec, ZoneSpec]
_USER_KINDS: dict[str, type] = {"pedestrian": PedestrianSpec, "traffic_light": TrafficLightSpec,
                                "vehicle": VehicleUserSpec, "zone": ZoneSpec}


@dataclass(kw_only=True)
class GoalSpec:
    """The co-safe goal `ψ_cs`."""

    formula: str = _req("Syntactically co-safe LTL formula, e.g. `F t`.")


@dataclass(kw_only=True)
class RuleSpec:
    """A safety rule `ψ_s,i` with its severity."""

    formula: str = _req("Syntactically safe LTL formula, e.g. `G(p -> !c)`.")
    severity: float | dict[str, float] = _req(
        "Cost of one violating step; or a grade per atom, `{v = 10, v_swept = 2}`: a violating step then costs "
        "the largest grade among the listed atoms that hold in the state it enters (the paper's `G !v`: 10 on the "
        "car's cell, 2 on its swept cells, as one rule `G !(v | v_swept)`).", "cost units")
    name: str | None = _opt(None, "Short name for tables; default the formula.")
    collision: str | None = _opt(
        None, "Name of a pedestrian or vehicle: the rule's cost is graded by the overlap of the ego's and "
        "that user's risk fields (a hit costs the full severity). The formula must then be `G !a` where "
        "`a` is a fresh atom meaning \"hit\" (no region or user carries it).")
    ego_speed_mps: float = _opt(4.0, "Collision field: nominal ego speed shaping the ego's field.", "m/s", ge=0)
    ego_heading_rad: float | None = _opt(None, "Collision field: nominal ego heading; default the start heading.", "rad")
    user_speed_mps: float | None = _opt(None, "Collision field: nominal user speed; default the user's speed.", "m/s", ge=0)


@dataclass(kw_only=True)
class SynthesisSpec:
    """Synthesis: `r_th` selects the plain LP (eq. lp); otherwise the improved LP with `r_s, r_h, K`."""

    gamma: float = _opt(0.8, "Discount factor γ in (0, 1).", "1")
    r_th: float | None = _opt(None, "Risk threshold of the plain LP (eq. lp); excludes `r_s`/`r_h`.", "cost units")
    r_s: float | None = _opt(None, "Soft threshold of the improved LP; default 1 (when `r_th` is unset).", "cost units")
    r_h: float | None = _opt(None, "Hard threshold of the improved LP; default 2 (when `r_th` is unset).", "cost units")
    K: float = _opt(1.0, "Weight of the slack ξ in the improved LP.", "1")
    cost: Literal["per-step", "absorbing"] = _opt("per-step", "Cost semantics of the rules (SPEC §3).")
    method: Literal["fast", "highs", "gurobi"] = _opt(
        "fast", "Solver: `fast` (exact fast path, riskltl.mdp.solvers.fast), `highs` (textbook LP in HiGHS, the "
        "reference) or `gurobi` (textbook LP in Gurobi; the `gurobi` extra).")


@dataclass(kw_only=True)
class VehicleSpec:
    """The kinematic bicycle model of the ego."""

    wheelbase_m: float = _opt(2.7, "Wheelbase L.", "m", gt=0)
    steer_max_rad: float = _opt(0.5, "Steering bound |φ|.", "rad", gt=0, lt=_HALF_PI)
    accel_min_mps2: float = _opt(-6.0, "Lowest acceleration (braking).", "m/s²", lt=0)
    accel_max_mps2: float = _opt(3.0, "Highest acceleration.", "m/s²", gt=0)
    speed_min_mps: float = _opt(0.0, "Lowest speed.", "m/s")
    speed_max_mps: float = _opt(15.0, "Highest speed.", "m/s")
    noise_std: list[float] = _opt([0.0, 0.0, 0.0, 0.0], "Standard deviations of the disturbance w on "
                                  "`[p_x, p_y, θ, v]` per step (Σ = diag(std²)).", "m, m, rad, m/s", length=4)


@dataclass(kw_only=True)
class MPCSpec:
    """The MPC tracking the chosen move's reference point (eq. mpc)."""

    horizon: int = _opt(12, "Prediction steps N.")
    q_diag: list[float] = _opt([2.0, 2.0, 1.0, 0.5], "Diagonal of Q for `[p_x, p_y, θ, v]` errors.", length=4, ge=0)
    r_diag: list[float] = _opt([1.0, 0.05], "Diagonal of R for `[φ, a]`.", length=2, ge=0)
    max_iter: int = _opt(80, "IPOPT iteration limit.", ge=1)


@dataclass(kw_only=True)
class SimulationSpec:
    """The closed loop."""

    duration_s: float = _opt(40.0, "Simulated time (the run also ends at the goal when `stop_at_goal`).", "s")
    dt_s: float = _opt(0.1, "Time step of the bicycle model and the MPC (decisions come every `abstraction.step_s`).", "s")
    seed: int = _opt(0, "Seed of every random draw of the run (noise, road users, sampled actions).")
    stop_at_goal: bool = _opt(True, "Brake and end the run once the goal is reached.")
    decision_rule: Literal["most-likely", "sample"] = _opt(
        "most-likely", "Move taken at a decision: the policy's most likely action, or a sample of π(z, ·).")
    target_speed_mps: float | None = _opt(
        None, "Reference speed of a move; default its nominal speed `|offset| · cell / step`.", "m/s")
    commit_moves: bool = _opt(
        False, "Where the policy mixes `stay` with moves but the car, braking at 3 m/s², would come to rest "
        "outside its cell, take the most likely of the mixed moves (a moving car cannot stay in a cell it is leaving).")


@dataclass(kw_only=True)
class HighwaySpec:
    """Running the scenario in highway-env (`riskltl evaluate --sim highway`; extra `riskltl[highway]`).

    Coordinates are the scenario's (y up); highway-env's screen frame (y down) is mirrored.
    """

    env: Literal["intersection", "crossing", "construction"] = _req(
        "The world: `intersection` (stock `intersection-v2`, its IDM traffic, our light), `crossing` (a "
        "straight two-lane road, a walking pedestrian on a marked crosswalk), `construction` (a two-way road, "
        "obstacles in the ego lane, oncoming IDM traffic).")
    conflict_zones: dict[str, list[list[float]]] = _opt(
        {}, "Per `vehicle` road user (by name): rectangles `[x_lo, x_hi, y_lo, y_hi]` (their union) where it "
        "meets the ego. The real vehicle heading into them that reaches them first is mapped onto that model "
        "vehicle's path by its time to reach them (every `vehicle` road user needs an entry).", "m")
    spawn_per_s: float = _opt(
        0.6, "intersection: probability per second of spawning a vehicle (the stock env spawns with 0.6 per "
        "1 s policy step; we step at 10 Hz and scale it).", "1/s", ge=0)
    initial_vehicles: int = _opt(10, "intersection: vehicles placed at the start (stock 10).", ge=0)
    road_x_m: list[float] = _opt([-50.0, 150.0], "crossing, construction: start and end of the road.", "m", length=2)
    ego_lane_y_m: float = _opt(2.0, "crossing, construction: centre line of the ego lane (eastbound); the "
                               "opposite lane lies one lane width north.", "m")
    lane_width_m: float = _opt(4.0, "crossing, construction: lane width.", "m", gt=0)
    crosswalk_x_m: list[float] | None = _opt(None, "crossing: the marked crosswalk's x range (drawn).", "m", length=2)
    obstacles: list[list[float]] = _opt([], "construction: obstacle centres `[x, y]` (collidable 2 m squares).", "m")
    oncoming_vehicles: int = _opt(3, "construction: oncoming IDM vehicles in the opposite lane.", ge=0)
    oncoming_first_m: list[float] = _opt(
        [20.0, 80.0], "construction: distance of the first oncoming vehicle east of the obstacles, uniform.", "m",
        length=2, ge=0)
    oncoming_gap_m: list[float] = _opt([25.0, 70.0], "construction: gap between successive oncoming vehicles, "
                                       "uniform.", "m", length=2, ge=0)
    oncoming_speed_mps: float = _opt(8.0, "construction: speed of the oncoming vehicles.", "m/s", ge=0)
    screen_px: list[int] = _opt([600, 600], "Rendered frame size `[width, height]`.", "px", length=2, gt=0)
    scaling_px_per_m: float = _opt(7.0, "Rendered scale.", "px/m", gt=0)
    view_centre_m: list[float] | None = _opt(None, "Fixed centre of the rendered view `[x, y]`; default: follow "
                                             "the ego.", "m", length=2)


@dataclass(kw_only=True)
class SumoSpec:
    """Running the scenario in SUMO (`riskltl evaluate --sim sumo`; extra `riskltl[sumo]`).

    Coordinates are the scenario's; the network is built by netconvert and cached (docs/sumo.md).
    """

    layout: Literal["crossing", "intersection"] = _req(
        "The network: `crossing` (a straight two-way road with sidewalks and a crosswalk; signalised when the "
        "scenario has a light) or `intersection` (four one-lane-each-way arms around a junction at `junction_m`, "
        "signalised when the scenario has a light; the ego drives north and turns left into the west arm).")
    road_x_m: list[float] = _opt([-50.0, 150.0], "crossing: start and end of the road.", "m", length=2)
    ego_lane_y_m: float = _opt(2.0, "crossing: centre line of the ego lane (eastbound); the opposite lane "
                               "lies one lane width north.", "m")
    lane_width_m: float = _opt(4.0, "Lane width.", "m", gt=0)
    sidewalk_width_m: float = _opt(2.0, "Sidewalk width.", "m", gt=0)
    crosswalk_x_m: list[float] | None = _opt(None, "crossing: the crosswalk's x range (a SUMO crossing with "
                                             "walking areas); None: no crosswalk.", "m", length=2)
    junction_m: list[float] = _opt([0.0, 0.0], "intersection: the junction's centre.", "m", length=2)
    arm_length_m: float = _opt(60.0, "intersection: length of each arm.", "m", gt=0)
    speed_limit_mps: float = _opt(13.9, "Speed limit of the roads (SUMO's traffic).", "m/s", gt=0)
    vehicles_per_hour: dict[str, float] = _opt(
        {}, "SUMO's vehicle flows by direction of travel (crossing: `east` behind the ego, `west` the opposite "
        "lane; intersection: straight through, `south` the opposing traffic, `north` behind the ego, `east` and "
        "`west` the crossing road), each vehicle departing with probability flow/3600 per second.", "1/h")
    pedestrians_per_hour: float = _opt(0.0, "Persons crossing the crosswalk (half each way), arriving at "
                                       "random (probability per second).", "1/h", ge=0)
    pedestrian_speed_mps: float = _opt(1.0, "Walking speed of SUMO's persons.", "m/s", gt=0)
    seed_offset: int = _opt(0, "SUMO's `--seed` is the episode's seed plus this.")
    step_length_s: float | None = _opt(None, "SUMO's step; default (and required) `simulation.dt_s`.", "s", gt=0)
    signal_offset_s: float = _opt(0.0, "Added to the light's `offset_s` when its program starts in SUMO "
                                  "(0: planner and world agree).", "s")
    clearance_s: float = _opt(0.0, "intersection: all-red clearance; > 0 splits our red into all red, the crossing "
                              "road's green, its yellow and all red (this long each).", "s", ge=0)
    cross_stop_offset_m: float = _opt(0.0, "intersection: the crossing road's stop lines this far back from the "
                                      "junction (room for the ego's left turn).", "m", ge=0)
    conflict_zones: dict[str, list[list[float]]] = _opt(
        {}, "Per `vehicle` road user: rectangles `[x_lo, x_hi, y_lo, y_hi]` where SUMO's traffic meets the "
        "ego: SUMO's vehicle that reaches it first is the road user's state.", "m")
    waiting_radius_m: float = _opt(4.0, "A person who has not crossed yet within this distance of a crosswalk "
                                   "end is our pedestrian's `waiting` state.", "m", ge=0)
    pedestrian_stream: dict[str, dict[str, float]] = _opt(
        {}, "crossing: our pedestrian's chain as SUMO's stream of persons (states `off`, `clear_1..J`: the "
        "crosswalk empty and the next person steps on in j steps, `busy_1..K`: occupied and clear in k steps), "
        "transition probabilities per state, estimated from SUMO's traffic on calibration seeds "
        "(`riskltl.worlds.sumo.stream.estimate_stream`); empty: the scenario's own chain.", "1")
    walking_speed_mps: float | None = _opt(None, "crossing, with `pedestrian_stream`: the persons' mean walking "
                                           "speed in SUMO (measured); default `pedestrian_speed_mps`.", "m/s", gt=0)
    walking_area_s: float = _opt(0.0, "crossing, with `pedestrian_stream`: time a person takes on a walking area "
                                 "from the sidewalk to the crosswalk (measured).", "s", ge=0)
    cache_dir: str | None = _opt(None, "Network cache; default `$RISKLTL_CACHE/sumo` or `~/.cache/riskltl/sumo`.")


@dataclass(kw_only=True)
class ScenarioSpec:
    """A whole scenario file."""

    name: str = _opt("", "Scenario name; default the file name without `.toml`.")
    description: str = _opt("", "One line shown in reports.")
    map: MapSpec = _req("The map (`[map]`).")
    ego: EgoSpec = _req("The ego vehicle (`[ego]`).")
    goal: GoalSpec = _req("The goal (`[goal]`).")
    rules: list[RuleSpec] = _opt([], "Safety rules, `[[rules]]` tables.")
    road_users: list[RoadUserSpec] = _opt([], "Road users, `[[road_users]]` tables with a `kind`.")
    abstraction: AbstractionSpec = _opt(None, "The grid abstraction (`[abstraction]`).")
    synthesis: SynthesisSpec = _opt(None, "Synthesis parameters (`[synthesis]`).")
    vehicle: VehicleSpec = _opt(None, "The bicycle model (`[vehicle]`).")
    mpc: MPCSpec = _opt(None, "The MPC (`[mpc]`).")
    simulation: SimulationSpec = _opt(None, "The closed loop (`[simulation]`).")
    highway: HighwaySpec | None = _opt(None, "How to run it in highway-env (`[highway]`, optional).")
    sumo: SumoSpec | None = _opt(None, "How to run it in SUMO (`[sumo]`, optional).")


_SECTION_DEFAULTS = {"abstraction": AbstractionSpec, "synthesis": SynthesisSpec, "vehicle": VehicleSpec,
                     "mpc": MPCSpec, "simulation": SimulationSpec}
