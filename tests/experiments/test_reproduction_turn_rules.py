"""The turn's rules are the paper's, `F t & G(!g -> !i) & G(!n & !v)`, and each of them can be charged:
`n` cells stay in the abstraction, `v` is a label of the composed state (the ego's cell meets the
car's body), and the closed loop is charged when it is driven into them."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from riskltl.experiments.scenario import load_scenario

SEVERITY = {"red light": 5.0, "non-drivable": 10.0, "collision": 10.0}


@functools.lru_cache(maxsize=None)
def _built():
    b = load_scenario("unprotected_turn")
    return b.build()


def test_the_turn_has_the_papers_formulas_and_a_finer_product():
    b = _built()
    assert b.goal == "F t"
    assert [(r.name, r.formula, r.severity) for r in b.rules] == [
        ("red light", "G(!g -> !i)", 5.0), ("non-drivable", "G !n", 10.0), ("collision", "G !v", 10.0)]
    assert not b.grid.blocked.any()  # nothing removed: kerbs and wrong-way lanes are cells
    assert b.product().num_states >= 2000 and b.grid.num_moves >= 8


def test_v_holds_exactly_where_the_ego_cell_meets_the_cars_swept_body():
    """Independent closed form: the car drives x = -2 south from y = 58; lane state k covers
    y in [58 - (k+1) d, 58 - k d]; its body 4.5 × 1.8 grown by half the ego's width (0.9 m)."""
    b = _built()
    world = b.world
    car = next(u for u in b.users if u.name == "car")
    j = b.users.index(car)
    d = car.segment_m
    c = b.grid.centres()
    v_bit = world.aps.index("v")
    n_lane = car.n_positions
    for k in range(n_lane + 1):
        comps = [np.arange(b.grid.num_cells)] + [np.zeros(b.grid.num_cells, dtype=int)] * len(b.users)
        comps[j + 1] = np.full(b.grid.num_cells, k)
        flat = np.ravel_multi_index(tuple(comps), world.shape)
        has_v = ((world.letter_masks(flat) >> v_bit) & 1).astype(bool)
        if k == n_lane:  # gone
            assert not has_v.any()
            continue
        y_hi, y_lo = 58.0 - k * d, 58.0 - (k + 1) * d
        want = (np.abs(c[:, 0] + 2.0) <= 0.9 + 0.9 + 1e-9) & (c[:, 1] <= y_hi + 2.25 + 0.9 + 1e-9) \
            & (c[:, 1] >= y_lo - 2.25 - 0.9 - 1e-9)
        assert np.array_equal(has_v, want), k


def test_each_rule_is_charged_its_severity_where_its_atoms_say_so():
    b = _built()
    prod = b.product()
    world = b.world
    masks = world.letter_masks(prod.world_state)
    bit = {a: ((masks >> world.aps.index(a)) & 1).astype(bool) for a in ("g", "i", "n", "v")}
    names = [r.name for r in b.rules]
    red = bit["i"] & ~bit["g"]
    for rule, where in (("red light", red), ("non-drivable", bit["n"]), ("collision", bit["v"])):
        col = prod.rule_cost[:, names.index(rule)]
        assert where.any(), f"no reachable product state where {rule!r} is violated"
        assert np.allclose(col[where], SEVERITY[rule]), rule
    # near misses: graded below the severity by the risk field. (Only while the car is on the ego's
    # grid: collision_weights normalises by the best cell, so a car beyond the grid's edge gives the
    # edge cells weight 1 - a known artefact of the field, reported, not of the rule.)
    col = prod.rule_cost[:, names.index("collision")]
    car = next(u for u in b.users if u.name == "car")
    poses = car.state_poses()
    k = np.asarray(world.components(prod.world_state)[1 + b.users.index(car)])
    on_grid = np.array([p is not None and b.grid.cell_of(p[0], p[1]) >= 0 for p in poses])[k]
    near = ~bit["v"] & (col > 0) & on_grid
    assert near.any() and (col[near] < SEVERITY["collision"]).all()
    # the other two rules charge nothing elsewhere
    assert not prod.rule_cost[~red, names.index("red light")].any()
    assert not prod.rule_cost[~bit["n"], names.index("non-drivable")].any()


@pytest.mark.parametrize("where, rule", [
    # start on the east kerb, facing north: the first state reads its own label
    ("ego.start=[6.0, -23.85, 1.5707963267948966, 0.0]", "non-drivable"),
    # start inside the intersection while the light is red (it is red for the first 8 s)
    ("ego.start=[2.0, -3.5, 1.5707963267948966, 0.0]", "red light"),
])
def test_the_closed_loop_is_charged_when_driven_onto_a_kerb_or_into_the_red_intersection(where, rule):
    b = load_scenario("unprotected_turn", [where, "simulation.duration_s=3"]).build()
    res = b.simulate()
    rules = {r["name"]: r for r in res.summary["rules"]}
    assert rules[rule]["violated"], rules


def test_the_closed_loop_is_charged_for_v_when_the_car_reaches_the_waiting_ego():
    # the ego stands in the car's lane, north of the intersection: the car drives into it. The
    # planner's composed state carries v there and the plan's R includes the full severity.
    b = load_scenario("unprotected_turn", ["ego.start=[-2.0, 8.5, 1.5707963267948966, 0.0]",
                                           "road_users.car.speed_run_mps=5.0", "simulation.duration_s=12"]).build()
    res = b.simulate()
    car = next(u for u in b.users if u.name == "car")
    occ = car.occupancy()
    names = list(b.world.chains[b.users.index(car)].state_names)
    decisions = [r for r in res.trace if r.get("decision") == 1 and r["cell"] >= 0]
    v_rows = [r for r in decisions if occ[r["cell"], names.index(r["car_state"])]]
    assert v_rows, "the car never met the ego's cell"
    assert all(float(r["R"]) >= 10.0 - 1e-9 for r in v_rows)  # charged at γ^0 = 1 where v holds
    assert res.summary["collisions"]["car"]["collided"]


def test_ego_labels_compose_into_the_letter_and_a_bad_table_is_refused():
    from riskltl.errors import ModelError
    from riskltl.mdp.model import MDP, MarkovChain, compose
    from riskltl.vehicle.occupancy import OccupancyChain

    ego = MDP.from_tensor(np.eye(3)[:, None, :], labels=[["a"], [], []])
    base = MarkovChain([[0.5, 0.5], [0.0, 1.0]], labels=[["p"], []], name="x")
    table = np.array([[True, False], [False, False], [False, True]])
    world = compose(ego, OccupancyChain.with_ego_labels(base, {"v": table}))
    assert world.aps == ("a", "p", "v")
    for s in range(3):
        for e in range(2):  # brute force: the label is the union plus v exactly where the table says
            want = set(ego.labels[s]) | set(base.labels[e]) | ({"v"} if table[s, e] else set())
            assert world.state_label(world.index(s, e)) == frozenset(want)
    assert [set(lab) for lab in world.to_mdp().labels] == [set(world.state_label(i)) for i in range(6)]
    with pytest.raises(ModelError, match=r"ego label 'v' of chain 'x' must be a boolean table of shape \(3, 2\)"):
        compose(ego, OccupancyChain.with_ego_labels(base, {"v": np.ones((2, 2), dtype=bool)}))
