"""The `zone` road-user kind: its keys, its calibrated chain with ego regions, composed exactly, and its errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scenario_cases import MINIMAL, write

from riskltl.errors import ScenarioError
from riskltl.experiments.scenario import Scenario
from riskltl.mdp.conditioned import ConditionedChain
from riskltl.vehicle.estimation import calibration_document, estimate_chain

ZONE_MAP = MINIMAL + """
[[map.regions]]
name = "zone cells"
label = "zc"
rect = [10.0, 14.0, 0.0, 4.0]

[[map.regions]]
name = "stop line"
label = "s"
rect = [6.0, 10.0, 0.0, 4.0]

[[rules]]
name = "zone"
formula = "G !(zc & v_z)"
severity = 10.0
"""

ZONE = """
[[road_users]]
kind = "zone"
name = "z"
rect = [10.0, 14.0, 0.0, 4.0]
n_arrival_bins = 2
"""


def _calibration(tmp_path, regions=("other", "s"), seed=0, name="z"):
    rng = np.random.default_rng(seed)
    seqs = [rng.integers(0, 5, 200) for _ in range(3)]
    regs = [rng.integers(0, len(regions), 200) for _ in range(3)]
    est = estimate_chain(seqs, 5, regions=regs, num_regions=len(regions), region_names=regions, name=name,
                         states=["clear", "arrive_1", "arrive_2", "occupied_moving", "occupied_stopped"])
    p = tmp_path / "cal.json"
    p.write_text(json.dumps(calibration_document([est], scenario="test", seeds=[1000, 1002])))
    return est, p


def _error(tmp_path, text):
    """The error of loading and building the scenario ``text`` (written beside the calibration file)."""
    p = write(tmp_path, text, "z.toml")
    with pytest.raises(ScenarioError) as info:
        Scenario.load(p).build()
    return info.value


def test_a_zone_with_its_prior_is_a_chain_with_the_occupied_label(tmp_path):
    built = Scenario.load(write(tmp_path, ZONE_MAP + ZONE, "z.toml")).build()
    zone = built.users[0]
    assert zone.state_names() == ["clear", "arrive_1", "arrive_2", "occupied_moving", "occupied_stopped"]
    cd = zone.chain_data()
    assert [sorted(x) for x in cd.labels] == [[], [], [], ["v_z"], ["v_z"]]
    np.testing.assert_allclose(cd.transitions.toarray(), zone._prior())
    assert built.product().num_states > 0


def test_a_calibrated_zone_with_ego_regions_is_conditioned_on_the_ego_cell(tmp_path):
    est, cal = _calibration(tmp_path)
    text = ZONE_MAP + ZONE + f'chain = "{cal.name}"\nego_regions = ["s"]\n'
    built = Scenario.load(write(tmp_path, text, "z.toml")).build()
    zone = built.users[0]
    chain = zone.chain()
    assert isinstance(chain, ConditionedChain) and chain.region_names == ("other", "s")
    # the region of each ego cell: 1 where the map says "s", else 0 (brute force over the cell centres)
    for c in range(built.grid.num_cells):
        x, y = built.grid.centre(c)
        assert chain.region_of_ego_state[c] == int(6.0 <= x <= 10.0 and 0.0 <= y <= 4.0)
    for r in range(2):
        np.testing.assert_allclose(chain.transitions_by_region[r].toarray(), est.transitions[r])
    # the composed world reads the kernel of the source ego cell's region
    world = built.world.to_mdp()
    S = 5
    ego = built.ego_mdp
    T = world.transitions.toarray()
    A = ego.num_actions
    for c in (0, 3, 4):  # cell 3 is on the stop line (x = 7), cells 0 and 4 are not
        a = 0
        row = T[(c * S + 1) * A + a].reshape(ego.num_states, S)
        expected = np.outer(ego.transitions.toarray()[c * A + a], est.transitions[chain.region_of_ego_state[c]][1])
        np.testing.assert_allclose(row, expected, atol=1e-12)


def test_min_probability_drops_small_transitions_and_renormalises(tmp_path):
    est, cal = _calibration(tmp_path, regions=("all",))
    text = ZONE_MAP + ZONE + f'chain = "{cal.name}"\nmin_probability = 0.25\n'
    zone = Scenario.load(write(tmp_path, text, "z.toml")).build().users[0]
    T = zone.chain_data().transitions.toarray()
    full = est.transitions[0]
    for i in range(5):
        keep = (full[i] >= 0.25) | (np.arange(5) == np.argmax(full[i]))
        np.testing.assert_allclose(T[i], np.where(keep, full[i], 0) / full[i][keep].sum())


def test_zone_errors_name_the_key(tmp_path):
    _, cal = _calibration(tmp_path)
    cases = {
        ZONE.replace('rect = [10.0, 14.0, 0.0, 4.0]', 'rect = [14.0, 10.0, 0.0, 4.0]'): "road_users.0.rect",
        ZONE + "polygon = [[0, 0], [1, 0], [1, 1]]\n": "exactly one of 'rect' and 'polygon'",
        ZONE + 'chain = "nowhere.json"\n': "calibration file 'nowhere.json' not found",
        ZONE + f'chain = "{cal.name}"\n': "has ego regions ['other', 's'], the zone expects ['other'] (`other`, then ego_regions)",
        ZONE + f'chain = "{cal.name}"\nego_regions = ["w"]\n': "the zone expects ['other', 'w']",
        ZONE + 'ego_regions = ["s"]\n': "ego regions need a calibrated chain",
        ZONE.replace('n_arrival_bins = 2', 'n_arrival_bins = 3') + f'chain = "{cal.name}"\nego_regions = ["s"]\n':
            "the estimated chain has 5 states, the zone 6",
    }
    for users, needle in cases.items():
        msg = str(_error(tmp_path, ZONE_MAP + users))
        assert needle in msg, (needle, msg)
    _, other = _calibration(tmp_path, name="elsewhere")
    msg = str(_error(tmp_path, ZONE_MAP + ZONE + f'chain = "{other.name}"\nego_regions = ["s"]\n'))
    assert "has no chain named 'z'; it has: elsewhere" in msg
    hit = ZONE_MAP + ZONE + '[[rules]]\nformula = "G !h"\nseverity = 1.0\ncollision = "z"\n'
    assert "no pedestrian or vehicle named 'z'" in str(_error(tmp_path, hit))


@pytest.mark.parametrize("key", ["n_arrival_bins = 0", "min_probability = 0.5", "p_arrive = 2.0"])
def test_zone_number_bounds(tmp_path, key):
    name = key.split(" ")[0]
    msg = str(_error(tmp_path, ZONE_MAP + ZONE.replace("n_arrival_bins = 2\n", "") + key + "\n"))
    assert f"road_users.0.{name}" in msg
