"""Conflict-zone perception against hand-placed vehicles, and its chain."""

import math

import numpy as np
import pytest

from riskltl.errors import ModelError
from riskltl.mdp.conditioned import ConditionedChain
from riskltl.vehicle.conflict_zone import ConflictZone, ZoneVehicle
from riskltl.vehicle.estimation import estimate_chain

# a 4 m x 4 m junction square; the ego's corridor crosses it
SQUARE = [(0.0, -2.0), (4.0, -2.0), (4.0, 2.0), (0.0, 2.0)]


def zone(**kw):
    return ConflictZone("junction", SQUARE, step_s=1.0, n_arrival_bins=4, **kw)


def name(z, vehicles):
    return z.chain_data().state_names[z.perceive_vehicles(vehicles)]


def test_none_is_clear():
    assert name(zone(), []) == "clear"


def test_one_approaching_at_10_mps_20_m_away_is_in_its_arrival_bin():
    z = zone()
    # 20 m to the zone's edge at x = 0, heading east at 10 m/s: 2 s -> bin (1, 2]
    assert name(z, [ZoneVehicle(-20.0, 0.0, 0.0, 10.0)]) == "arrive_2"
    assert name(z, [(-20.0, 0.0, 0.0, 10.0)]) == "arrive_2"           # a plain tuple works too
    assert name(z, [ZoneVehicle(-5.0, 0.0, 0.0, 10.0)]) == "arrive_1"
    assert name(z, [ZoneVehicle(-60.0, 0.0, 0.0, 10.0)]) == "clear"     # beyond the 4 s horizon
    # from the north, heading south (-pi/2): the first of two arrivals counts
    assert name(z, [ZoneVehicle(-60.0, 0.0, 0.0, 10.0), ZoneVehicle(2.0, 27.0, -math.pi / 2, 10.0)]) == "arrive_3"


def test_one_stopped_inside_is_occupied_stopped():
    z = zone()
    assert name(z, [ZoneVehicle(2.0, 0.0, 0.0, 0.0)]) == "occupied_stopped"
    assert "v_junction" in z.chain_data().labels[z.perceive_vehicles([ZoneVehicle(2.0, 0.0, 0.0, 0.0)])]
    z.observe([ZoneVehicle(2.0, 0.0, 0.0, 0.0)])              # the closed loop's way: observe, then perceive()
    assert z.perceive() == z.num_states - 1 and z.chain_data().initial == z.num_states - 1


def test_two_in_a_row_the_first_inside_moving_is_occupied_moving():
    z = zone()
    cars = [ZoneVehicle(1.0, 0.0, 0.0, 6.0), ZoneVehicle(-7.0, 0.0, 0.0, 6.0)]
    assert name(z, cars) == "occupied_moving"
    # a standing queue behind a moving leader inside: still moving; all inside standing: stopped
    assert name(z, [ZoneVehicle(3.0, 0.0, 0.0, 0.2), ZoneVehicle(0.5, 0.0, 0.0, 3.0)]) == "occupied_moving"
    assert name(z, [ZoneVehicle(3.0, 0.0, 0.0, 0.0), ZoneVehicle(0.5, 0.0, 0.0, 0.0)]) == "occupied_stopped"


def test_one_turning_away_whose_path_does_not_enter_is_clear():
    z = zone()
    # west of the zone, heading towards it, but its route turns south before the zone
    turning = ZoneVehicle(-10.0, 0.0, 0.0, 8.0, route=((-6.0, 0.0), (-4.0, -2.0), (-4.0, -20.0)))
    assert name(z, [turning]) == "clear"
    # the same vehicle going straight would arrive: 10 m at 8 m/s = 1.25 s
    assert name(z, [ZoneVehicle(-10.0, 0.0, 0.0, 8.0)]) == "arrive_2"
    # already turned: heading south, beside the zone
    assert name(z, [ZoneVehicle(-4.0, -3.0, -math.pi / 2, 8.0)]) == "clear"
    # a route that turns *into* the zone arrives after its length along the route
    into = ZoneVehicle(-3.0, -10.0, math.pi / 2, 5.0, route=((-3.0, 0.0), (6.0, 0.0)))
    assert name(z, [into]) == "arrive_3"          # 10 m + 3 m = 13 m at 5 m/s = 2.6 s


def test_standing_outside_is_not_an_arrival_and_margin_counts_the_body():
    assert name(zone(), [ZoneVehicle(-1.0, 0.0, 0.0, 0.0)]) == "clear"
    assert name(zone(margin_m=1.5), [ZoneVehicle(-1.0, 0.0, 0.0, 0.0)]) == "occupied_stopped"


def test_chain_prior_estimate_and_conditioning():
    z = zone()
    data = z.chain_data()
    T = data.transitions.toarray()
    np.testing.assert_allclose(T.sum(axis=1), 1.0)
    assert data.state_names[int(np.argmax(T[data.state_names.index("arrive_1")]))] == "occupied_moving"
    assert [sorted(lab) for lab in data.labels][-2:] == [["v_junction"], ["v_junction"]]
    assert data.initial == 0 and z.state_poses() == [None] * 7
    rng = np.random.default_rng(0)
    seqs = [rng.integers(0, 7, 50) for _ in range(3)]
    est = estimate_chain(seqs, 7)
    np.testing.assert_allclose(zone(transitions=est).chain_data().transitions.toarray(), est.transitions[0])
    est2 = estimate_chain(seqs, 7, regions=[rng.integers(0, 2, 50) for _ in range(3)])
    cond = zone(transitions=est2).conditioned_chain([0, 1, 1, 0])
    assert isinstance(cond, ConditionedChain) and cond.num_regions == 2
    with pytest.raises(ModelError, match="use conditioned_chain"):
        zone(transitions=est2).chain_data()
    with pytest.raises(ModelError, match="the zone 7"):
        zone(transitions=estimate_chain(seqs, 8))
    with pytest.raises(ModelError, match="shape"):
        zone(transitions=np.eye(3))
    with pytest.raises(ModelError, match="polygon"):
        ConflictZone("z", [(0, 0), (1, 1)])


def test_a_path_grazing_the_margin_band_arrives_when_it_enters_the_band():
    # an arc that passes 0.07 m outside the zone's corner: within the 1.5 m margin it is inside
    # (occupies), so its arrival is where it enters the band, not "never"
    zone = ConflictZone("z", [(-11, 0), (0, 0), (0, 4), (-11, 4)], step_s=1.0, n_arrival_bins=3, bin_s=2.0,
                        margin_m=1.5)
    c, r = np.array([11.0, 11.0]), 13.0   # the left turn from the north arm to the east (highway-env)
    ang = np.linspace(np.pi, 1.5 * np.pi, 400)
    arc = [tuple(c + r * np.array([np.cos(a), np.sin(a)])) for a in ang]
    start = ZoneVehicle(arc[0][0], arc[0][1], -np.pi / 2, 5.0, tuple(arc[1:]))
    band = [k for k, p in enumerate(arc) if zone.occupies(ZoneVehicle(p[0], p[1], 0.0, 5.0))]
    assert band and not zone.occupies(start)
    along = float(np.sum(np.hypot(*np.diff(np.array(arc[: band[0] + 1]), axis=0).T)))
    assert zone.arrival_s(start) == pytest.approx(along / 5.0, abs=0.011)  # the arc is sampled every 5 cm
    # without the margin the same arc never reaches the zone
    bare = ConflictZone("z", zone.polygon, step_s=1.0, n_arrival_bins=3, bin_s=2.0)
    assert bare.arrival_s(start) == np.inf
