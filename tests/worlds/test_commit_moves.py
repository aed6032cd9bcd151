"""``simulation.commit_moves``: a moving car that cannot stop in its cell does not "stay".

Where the policy mixes "stay" with moves, the most likely action may flip between decisions
("go", then "stay" one step later); a car already moving cannot stop in the cell it is leaving
and rolls into the next one. With ``commit_moves`` the planner then takes the most likely of the
mixed moves. Checked against the stopping distance ``v² / (2 a)`` in closed form.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from riskltl.errors import ScenarioError
from riskltl.experiments.scenario import load_scenario
from riskltl.worlds.closed_loop import ClosedLoop
from riskltl.worlds.config import LoopConfig
from riskltl.worlds.run import Episode


def _episode(commit: bool) -> Episode:
    built = load_scenario("unprotected_turn_coarse", overrides=(f"simulation.commit_moves={str(commit).lower()}",)).build()
    cl = ClosedLoop(built.semantic_map, built.grid, built.ego_mdp, built.users, built.goal, built.rules,
                    built.bicycle, [float(v) for v in built.x0], mpc=built.mpc, synthesis=built.synthesis,
                    loop=built.loop, footprint=built.footprint)
    ep = Episode(cl)
    ep._preflight()
    return ep


def _setup(ep: Episode, weights: dict[str, float], speed_mps: float) -> tuple[int, dict[str, int]]:
    """The ego at its start cell's centre heading north at ``speed_mps``; a policy with ``weights``."""
    cl, plan = ep.cl, ep.planner
    names = {n: i for i, n in enumerate(cl.grid.move_names)}
    z = plan.prod.initial
    plan.z = z
    dist = {names[n]: w for n, w in weights.items()}
    plan.result = SimpleNamespace(action_distribution=lambda zz: dist if zz == z else {})
    centres = cl.grid.centres()
    offset = cl.references.ego_point(np.zeros(4))[0]
    here = cl.references.ego_point(np.array(ep.state.x, dtype=float))
    cell = int(cl.grid.cell_of(here[0], here[1]))  # the start cell, where the product starts
    assert all(plan.prod.available[z, names[n]] for n in weights)
    ep.state.x = np.array([centres[cell, 0], centres[cell, 1] - offset, math.pi / 2, speed_mps])  # ego point at the centre
    return cell, names


@pytest.mark.parametrize("speed_mps, expect_move", [(0.0, False), (3.0, False), (5.5, True), (8.0, True)])
def test_stay_becomes_the_mixed_move_only_when_the_car_cannot_stop_in_its_cell(speed_mps, expect_move):
    ep = _episode(commit=True)
    cell, names = _setup(ep, {"stay": 0.6, "n": 0.4}, speed_mps)
    size = ep.cl.grid.cell_size_m
    # closed form: from the cell's centre the car comes to rest v^2 / (2 a) ahead; outside the cell past size / 2
    a = ep.cl.loop.comfort_decel_mps2
    assert (speed_mps ** 2 / (2 * a) > size / 2) == expect_move
    got = ep.planner._committed(names["stay"], cell)
    assert got == (names["n"] if expect_move else names["stay"])


def test_a_pure_stay_and_the_default_are_left_alone():
    ep = _episode(commit=True)
    cell, names = _setup(ep, {"stay": 1.0}, 8.0)
    assert ep.planner._committed(names["stay"], cell) == names["stay"]  # nothing mixed to take instead
    ep = _episode(commit=False)
    cell, names = _setup(ep, {"stay": 0.6, "n": 0.4}, 8.0)
    assert ep.planner._committed(names["stay"], cell) == names["stay"]


def test_commit_moves_must_be_a_boolean():
    with pytest.raises(ScenarioError, match="commit_moves"):
        LoopConfig(commit_moves="yes")  # type: ignore[arg-type]
