"""Building scenarios: the bundled ones with their product sizes, the computed transition model."""

from __future__ import annotations

import pytest
from scenario_cases import MINIMAL, NAMES, write

from riskltl.experiments.scenario import Scenario, load_scenario


#: Reachable product states at the first decision (reported beside the paper's 1440 / 720 / 2880).
PRODUCT_STATES = {"pedestrian": 1232, "construction": 742, "unprotected_turn": 7620}


@pytest.mark.parametrize("name", NAMES)
def test_bundled_scenarios_build_with_their_product_sizes(name):
    built = load_scenario(name).build()
    assert built.product().num_states == PRODUCT_STATES[name]
    assert built.grid.num_cells == built.ego_mdp.num_states



def test_computed_transition_model_builds_from_the_bicycle(tmp_path):
    p = write(tmp_path, MINIMAL, "ok.toml")
    built = Scenario.load(p, ["abstraction.transition=computed", "abstraction.n_samples=200",
                              "vehicle.noise_std=[0.05, 0.05, 0.01, 0.05]"]).build()
    T = built.ego_mdp.transitions
    e = built.grid.move_index("e")
    row = T[[built.grid.index(3, 0) * built.grid.num_moves + e]].toarray().ravel()
    assert abs(row.sum() - 1) < 1e-9 and row.argmax() == built.grid.index(4, 0)
    assert built.bicycle.params.noise_cov[0, 0] == pytest.approx(0.0025)
