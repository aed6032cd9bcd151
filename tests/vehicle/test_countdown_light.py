"""The ``green-countdown`` light: the end of green clocked, memoryless before."""

from __future__ import annotations

import numpy as np
import pytest

from riskltl.errors import ModelError, ScenarioError
from light_timeline import timeline
from riskltl.vehicle.countdown_light import CountdownLight


def _light(**kw):
    args = dict(green_s=30.0, red_s=8.0, countdown_s=10.0, step_s=1.0, offset_s=30.0)
    args.update(kw)
    return CountdownLight("l", **args)


@pytest.mark.parametrize("yellow_s", [0.0, 3.0])
def test_perceived_state_follows_the_simulated_light_over_two_cycles(yellow_s):
    light = _light(yellow_s=yellow_s, offset_s=7.0)
    names = light.chain_data().state_names
    for _, s, phase, u in timeline(light):
        assert names[s].split("_")[0] == phase
        if phase == "green":
            # whole planning steps of green left, counted from the end of green (independently of the chain)
            left = int(np.ceil(light.green_s - u - 1e-9))
            assert names[s] == ("green" if left > 10 else f"green_left_{left}")


def test_the_countdown_is_the_simulated_light_step_by_step():
    """From every countdown state the chain's only successor is the state the light is in one step later."""
    light = _light(yellow_s=3.0, offset_s=0.0)
    cd = light.chain_data()
    P = cd.transitions.toarray()
    seen = []
    for t in np.arange(0.0, light.cycle_s, 0.5):
        light.time_s = float(t)
        s = light.perceive()
        if not cd.state_names[s].startswith("green_left_"):
            continue
        seen.append(s)
        light.time_s = float(t) + 1.0
        assert P[s, light.perceive()] == 1.0
    assert sorted(set(seen)) == list(range(1, 11))  # all ten countdown states were met


def test_mean_sojourns_are_the_phase_durations():
    light = _light(yellow_s=3.0)
    cd = light.chain_data()
    P = cd.transitions.toarray()
    names = list(cd.state_names)
    # steps to leave green from its first state: solve (I - Q) t = 1 over the green states
    green = [k for k, m in enumerate(names) if m.startswith("green")]
    Q = P[np.ix_(green, green)]
    t = np.linalg.solve(np.eye(len(green)) - Q, np.ones(len(green)))
    assert t[0] == pytest.approx(30.0, rel=1e-12)
    assert t[names.index("green_left_4")] == pytest.approx(4.0, rel=1e-12)
    for phase, d in (("yellow", 3.0), ("red", 8.0)):
        k = names.index(phase)
        assert 1.0 / (1.0 - P[k, k]) == pytest.approx(d, rel=1e-12)
    assert np.allclose(P.sum(axis=1), 1.0)


@pytest.mark.parametrize("countdown_s", [0.0, 30.0, 31.0, 2.5, float("nan"), "ten"])
def test_bad_countdowns_are_refused(countdown_s):
    with pytest.raises(ModelError, match="countdown_s"):
        _light(countdown_s=countdown_s)


def test_a_scenario_file_builds_it_and_refuses_a_countdown_elsewhere():
    from riskltl.experiments.scenario import load_scenario

    sc = load_scenario("unprotected_turn", overrides=['road_users.0.model="green-countdown"',
                                                      "road_users.0.countdown_s=3.0"])
    light = sc.build().users[0]
    assert isinstance(light, CountdownLight) and light.countdown_steps == 3
    with pytest.raises(ScenarioError, match="countdown_s is required"):
        load_scenario("unprotected_turn", overrides=["road_users.0.countdown_s=3.0"])
    with pytest.raises(ScenarioError, match="countdown_s is required"):
        load_scenario("unprotected_turn", overrides=['road_users.0.model="green-countdown"'])
