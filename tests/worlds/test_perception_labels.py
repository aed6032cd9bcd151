"""The closed loop observes the labels of the composed state that the planner's product uses.

A collision atom such as the turn's ``v`` is a label of the composed state (the ego's cell meets the
car's body: :meth:`riskltl.mdp.model.MarkovChain.ego_labels`), not of a cell or of a chain state
alone. The run's monitors must see it where the product does, or a run that drives into the car
would report no violation of ``G !v``.
"""

from __future__ import annotations

import numpy as np

from riskltl.experiments.scenario import load_scenario
from riskltl.vehicle.traffic_light import TrafficLight
from riskltl.worlds.closed_loop import ClosedLoop
from riskltl.worlds.run import Episode


def _loop(built):
    return ClosedLoop(built.semantic_map, built.grid, built.ego_mdp, built.users, built.goal, built.rules,
                      built.bicycle, [float(v) for v in built.x0], mpc=built.mpc, synthesis=built.synthesis,
                      loop=built.loop, footprint=built.footprint)


def test_observed_label_is_the_composed_states_label(monkeypatch):
    built = load_scenario("unprotected_turn").build()
    cl = _loop(built)
    ep = Episode(cl)
    centres = built.grid.centres()
    offset = cl.references.ego_point(np.array([0.0, 0.0, 0.0, 0.0]))[0]  # ego point ahead of the rear axle [m]
    sizes = [cd.num_states for cd in cl.chain_data]
    rng = np.random.default_rng(7)
    tables = [getattr(cd, "ego_label_tables", None) or {} for cd in cl.chain_data]
    assert any(tables), "the turn's car should carry its collision atom as an ego label"
    # every (cell, car state) pair where the collision atom holds, plus random other points
    points = [(int(c), int(s)) for t in tables for tab in t.values() for c, s in zip(*np.nonzero(tab))]
    points = points[:: max(1, len(points) // 40)] + [
        (int(rng.integers(built.grid.num_cells)), -1) for _ in range(40)]
    seen_v = 0
    for cell, s_car in points:
        states = [int(rng.integers(n)) for n in sizes]
        if s_car >= 0:
            j = next(i for i, t in enumerate(tables) if t)
            states[j] = s_car
        for u, s in zip(cl.users, states):
            monkeypatch.setattr(u, "perceive", lambda sim_state=None, s=s: s)
        ep.state.x = np.array([centres[cell, 0] - offset, centres[cell, 1], 0.0, 0.0])
        got_cell, got_states, label, _ = ep.perception.perceive()
        assert got_cell == cell and got_states == states
        expected = built.world.state_label(built.world.index(cell, *states))
        for u, cd, s in zip(cl.users, cl.chain_data, states):  # a light shows its true phase (below)
            if isinstance(u, TrafficLight):
                expected = (expected - cd.labels[s]) | u.observed_labels(s, cd)
        assert label == expected, (cell, states)
        seen_v += "v" in label
    assert seen_v >= 10


def test_monitors_read_the_true_light_where_the_chain_keeps_a_margin():
    # With green_margin_s the planner's clock reads the first and last second of green as not
    # green; the observed label (what the rule monitors read) must still be the light itself.
    built = load_scenario("unprotected_turn_coarse", overrides=(
        'road_users.light.model="phase-clock"', "road_users.light.green_margin_s=1.0")).build()
    cl = _loop(built)
    ep = Episode(cl)
    j, light = next((i, u) for i, u in enumerate(cl.users) if isinstance(u, TrafficLight))
    data = cl.chain_data[j]
    assert light.green_margin_s == 1.0
    margin_rows = 0
    for k in range(int(round(light.cycle_s / 0.1)) + 1):
        light.time_s = 0.1 * k
        _, states, label, _ = ep.perception.perceive()
        green = light.phase() == "green"
        assert ("g" in label) == green, light.time_s
        margin_rows += green and "g" not in data.labels[states[j]]
    assert margin_rows == 20  # two seconds of green (its first and last) that the chain reads as red
