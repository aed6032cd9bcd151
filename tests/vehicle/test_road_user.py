"""Road users: planning chains, simulated behaviour and their consistency."""

from __future__ import annotations

import numpy as np
import pytest

from riskltl.errors import ModelError
from riskltl.vehicle.road_user import OncomingVehicle, Pedestrian, Polyline
from riskltl.vehicle.traffic_light import TrafficLight
from riskltl.vehicle.semantic_map import Region


def _stationary(T: np.ndarray) -> np.ndarray:
    w, v = np.linalg.eig(T.T)
    pi = np.real(v[:, np.argmin(np.abs(w - 1))])
    return pi / pi.sum()


def test_light_cycle_follows_the_timer_with_offset():
    light = TrafficLight("tl", green_s=7.0, red_s=5.0, yellow_s=2.0, offset_s=3.0, step_s=0.5)
    rng = np.random.default_rng(0)
    names = light.chain_data().state_names
    for k in range(80):
        t = k * 0.5
        u = (t + 3.0) % 14.0
        want = "green" if u < 7 else "yellow" if u < 9 else "red"
        assert light.phase() == want
        assert names[light.perceive()] == want
        light.step(rng, 0.5)
    assert light.chain_data().initial == names.index("green")  # phase at t = 0, u = 3
    assert TrafficLight("tl", 4, 4, offset_s=5).chain_data().initial == 1


def test_light_chain_matches_the_cycle_on_average():
    for kwargs in ({"green_s": 8.0, "red_s": 12.0}, {"green_s": 6.0, "red_s": 9.0, "yellow_s": 3.0}):
        light = TrafficLight("tl", step_s=1.0, **kwargs)
        data = light.chain_data()
        T = data.transitions.toarray()
        np.testing.assert_allclose(T.sum(axis=1), 1.0)
        assert [sorted(lab) for lab in data.labels][0] == ["g"]
        assert all(not lab for lab in data.labels[1:])
        # mean sojourn 1/p steps equals the phase duration
        assert 1 / (1 - T[0, 0]) == pytest.approx(kwargs["green_s"])
        # long-run fraction of time in green = green_s / cycle
        pi = _stationary(T)
        assert pi[0] == pytest.approx(kwargs["green_s"] / light.cycle_s)


def test_light_explicit_probabilities_and_label():
    light = TrafficLight("tl", p_green_to_next=0.1, p_red_to_green=0.3, green_label="go")
    T = light.chain_data().transitions.toarray()
    np.testing.assert_allclose(T, [[0.9, 0.1], [0.3, 0.7]])
    assert light.chain_data().labels[0] == {"go"}
    assert light.state_poses() == [None, None]


def test_pedestrian_chain_structure_and_positions_on_the_crosswalk():
    crosswalk = Region.rect("cw", "c", 19, 21, 2, 10)
    ped = Pedestrian("ped", [(20, 2), (20, 10)], speed_mps=1.6, delay_range_s=(1, 3), step_s=1.0)
    data = ped.chain_data()
    assert data.num_states == 5 + 2 and ped.n_positions == 5  # ceil(8 / 1.6)
    T = data.transitions.toarray()
    np.testing.assert_allclose(T.sum(axis=1), 1.0)
    assert T[0, 0] == pytest.approx(0.5) and T[0, 1] == pytest.approx(0.5)  # p_start = 1 / mean delay 2 s
    assert T[-1, -1] == 1.0
    for i in range(1, 6):
        assert T[i, i + 1] == pytest.approx(1.0)  # 1.6 m per step covers a 1.6 m segment
    assert [("p" in lab) for lab in data.labels] == [False, True, True, True, True, True, False]
    poses = ped.state_poses()
    assert poses[0] is None and poses[-1] is None
    for x, y, th in poses[1:-1]:
        assert crosswalk.contains(x, y)
        assert th == pytest.approx(np.pi / 2)
    assert [p[1] for p in poses[1:-1]] == pytest.approx([2.8, 4.4, 6.0, 7.6, 9.2])


def test_pedestrian_simulation_is_reproducible_and_consistent_with_perception():
    ped = Pedestrian("ped", [(0, 0), (0, 6), (3, 6)], speed_mps=1.2, delay_range_s=(0.5, 4.0), step_s=1.0)
    seg = ped.segment_m
    delays = []
    for seed in range(40):
        ped.reset()
        rng = np.random.default_rng(seed)
        seen, dt = [], 0.25
        for _ in range(60):
            ped.step(rng, dt)
            k = ped.perceive()
            seen.append(k)
            pos = ped.position()
            if 1 <= k <= ped.n_positions:
                # the perceived crossing state's segment contains the true position
                s_centre = (k - 0.5) * seg
                assert abs(ped.walked_m() - s_centre) <= seg / 2 + 1e-9
                assert pos is not None
        delays.append(ped.delay_s)
        assert seen == sorted(seen)  # waiting -> crossing in order -> off
        assert set(range(ped.n_positions + 2)) <= set(seen) | {0}
        # time spent on the crosswalk = length / speed (within the sampling step)
        on = sum(1 for k in seen if 1 <= k <= ped.n_positions) * dt
        assert on == pytest.approx(ped.path.length_m / 1.2, abs=dt + 1e-9)
    assert min(delays) >= 0.5 and max(delays) <= 4.0
    assert np.mean(delays) == pytest.approx(2.25, abs=0.5)
    ped.reset()
    ped.step(np.random.default_rng(3), 0.1)
    d3 = ped.delay_s
    ped.reset()
    ped.step(np.random.default_rng(3), 0.1)
    assert ped.delay_s == d3


def test_vehicle_drives_its_lane_and_leaves():
    car = OncomingVehicle("car", [(60, 7), (0, 7)], speed_mps=10.0, speed_run_mps=12.0, step_s=1.0)
    data = car.chain_data()
    assert data.state_names[:2] == ("lane_0", "lane_1") and data.state_names[-1] == "gone"
    assert car.n_positions == 6 and all(not lab for lab in data.labels)
    rng = np.random.default_rng(0)
    for k in range(1, 8):
        car.step(rng, 0.5)
        s = min(60.0, 12.0 * 0.5 * k)
        if s < 60:
            assert car.position() == pytest.approx((60 - s, 7.0))
            assert car.perceive() == int(s // 10)
            assert car.heading() == pytest.approx(np.pi)
    for _ in range(10):
        car.step(rng, 0.5)
    assert car.gone() and car.position() is None and car.perceive() == 6
    poses = car.state_poses()
    assert poses[-1] is None and poses[0] == pytest.approx((55.0, 7.0, np.pi))


def test_vehicle_speed_is_uncertain_but_reproducible():
    car = OncomingVehicle("car", [(0, 0), (100, 0)], speed_mps=8.0, speed_std_mps=1.5)
    speeds = []
    for seed in range(300):
        car.reset()
        car.step(np.random.default_rng(seed), 0.1)
        speeds.append(car.speed_run_mps)
    assert np.mean(speeds) == pytest.approx(8.0, abs=0.3)
    assert np.std(speeds) == pytest.approx(1.5, rel=0.15)
    car.reset()
    car.step(np.random.default_rng(5), 0.1)
    assert car.speed_run_mps == speeds[5]


def test_vehicle_chain_forward_probability_and_label():
    car = OncomingVehicle("car", [(0, 0), (30, 0)], speed_mps=5.0, n_positions=3, label="v", step_s=1.0)
    T = car.chain_data().transitions.toarray()
    # 10 m segments at 5 m per step: half a segment per step
    np.testing.assert_allclose(T[:3].diagonal(), 0.5)
    np.testing.assert_allclose([T[0, 1], T[1, 2], T[2, 3]], 0.5)
    assert [sorted(lab) for lab in car.chain_data().labels] == [["v"], ["v"], ["v"], []]


def test_chain_is_a_model_markov_chain():
    from riskltl.mdp.model import MarkovChain

    ped = Pedestrian("ped", [(0, 0), (0, 4)], delay_range_s=(0, 2))
    mc = ped.chain()
    assert isinstance(mc, MarkovChain) and mc.name == "ped"
    assert mc.state_names == ped.chain_data().state_names
    np.testing.assert_allclose(mc.transitions.toarray(), ped.chain_data().transitions.toarray())
    assert mc.labels[1] == {"p"}


def test_polyline_poses():
    p = Polyline([(0, 0), (4, 0), (4, 3)])
    assert p.length_m == 7.0
    assert p.pose_at(-1) == (0.0, 0.0, 0.0)
    assert p.pose_at(2.0) == pytest.approx((2.0, 0.0, 0.0))
    assert p.pose_at(5.5) == pytest.approx((4.0, 1.5, np.pi / 2))
    assert p.pose_at(99) == pytest.approx((4.0, 3.0, np.pi / 2))


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: TrafficLight("tl", green_s=0), "TrafficLight 'tl': green_s must be a finite number > 0, got 0"),
        (lambda: TrafficLight("tl", yellow_s=-1), "TrafficLight 'tl': yellow_s must be a finite number >= 0, got -1"),
        (lambda: TrafficLight("tl", p_red_to_green=1.5), "p_red_to_green must be a probability in [0, 1], got 1.5"),
        (lambda: TrafficLight("tl", green_label="G"), "label must be an atom matching [a-z][a-z0-9_]*"),
        (lambda: TrafficLight(""), "TrafficLight: name must be a non-empty string, got ''"),
        (lambda: Pedestrian("p", [(0, 0)]), "Pedestrian 'p': path needs at least 2 (x, y) points, got shape (1, 2)"),
        (lambda: Pedestrian("p", [(0, 0), (0, 0)]), "consecutive path points must differ; segment 0 has length 0"),
        (lambda: Pedestrian("p", [(0, 0), (0, 3)], delay_range_s=(3, 1)), "delay_range_s must satisfy 0 <= min <= max, got (3, 1)"),
        (lambda: Pedestrian("p", [(0, 0), (0, 3)], speed_mps=-1), "Pedestrian 'p': speed_mps must be a finite number > 0, got -1"),
        (lambda: Pedestrian("p", [(0, 0), (0, 3)], n_positions=0), "n_positions must be a positive integer, got 0"),
        (lambda: OncomingVehicle("v", [(0, 0), (9, 0)], speed_std_mps=-2), "speed_std_mps must be a finite number >= 0, got -2"),
        (lambda: OncomingVehicle("v", [(0, 0), (9, 0)], p_forward=2), "OncomingVehicle 'v': p_forward must be a probability in [0, 1], got 2"),
        (lambda: OncomingVehicle("v", [(0, 0), (9, 0)], step_s=0), "OncomingVehicle 'v': step_s must be a finite number > 0, got 0"),
    ],
)
def test_bad_road_user_input_raises_clear_errors(make, message):
    with pytest.raises(ModelError) as info:
        make()
    assert message in str(info.value)


def test_step_rejects_bad_dt():
    with pytest.raises(ModelError, match="TrafficLight 'tl': dt_s must be a finite number > 0, got -0.1"):
        TrafficLight("tl").step(np.random.default_rng(0), -0.1)
