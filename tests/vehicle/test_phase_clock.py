"""The phase-clock chain of a fixed-time light follows the simulated light step for step."""

import numpy as np
import pytest

from riskltl.errors import ModelError
from riskltl.vehicle.traffic_light import TrafficLight


@pytest.mark.parametrize("kwargs", [
    {"green_s": 4.0, "red_s": 6.0, "step_s": 1.0},
    {"green_s": 3.0, "yellow_s": 1.0, "red_s": 4.0, "offset_s": 5.0, "step_s": 1.0},
    {"green_s": 2.5, "red_s": 1.5, "offset_s": -1.0, "step_s": 0.5},
])
def test_clock_chain_equals_the_simulated_light_over_cycles(kwargs):
    light = TrafficLight("tl", model="phase-clock", **kwargs)
    data = light.chain_data()
    T = data.transitions.toarray()
    n = data.num_states
    assert n == round(light.cycle_s / light.step_s)
    assert np.all((T == 0) | (T == 1)) and np.all(T.sum(axis=1) == 1)   # deterministic
    rng = np.random.default_rng(0)
    dt = light.step_s / 5                       # control steps between planning steps
    state = data.initial
    for k in range(2 * n + 1):                  # two full cycles and one step
        assert light.perceive() == state, f"planning step {k}"
        for j in range(5):                      # the label is right at every control step
            t = k * light.step_s + j * dt       # the exact time (light.time_s sums the dt's)
            assert ("g" in data.labels[light.perceive()]) == (light.phase(t) == "green"), t
            light.step(rng, dt)
        state = int(np.flatnonzero(T[state])[0])
    assert [("g" in lab) for lab in data.labels] == [name.startswith("green") for name in data.state_names]


def test_memoryless_stays_the_default():
    light = TrafficLight("tl", green_s=4, red_s=6)
    assert light.model == "memoryless"
    assert light.chain_data().state_names == ("green", "red")


def test_clock_errors():
    with pytest.raises(ModelError, match="green_s = 2.5 s to be a whole multiple of step_s = 1 s"):
        TrafficLight("tl", green_s=2.5, red_s=3, model="phase-clock")
    with pytest.raises(ModelError, match="offset_s"):
        TrafficLight("tl", green_s=2, red_s=3, offset_s=0.3, model="phase-clock")
    with pytest.raises(ModelError, match="memoryless' only"):
        TrafficLight("tl", green_s=2, red_s=3, p_red_to_green=0.5, model="phase-clock")
    with pytest.raises(ModelError, match="model must be one of"):
        TrafficLight("tl", model="clock")


@pytest.mark.parametrize("margin_s", [1.0, 2.0])
def test_green_margin_reads_both_ends_of_green_as_not_green(margin_s):
    # Against the simulated light: the chain's green label is the simulated green shortened by the
    # margin at both ends, at every control step of two cycles; the simulated light is unchanged.
    kw = dict(green_s=6.0, yellow_s=1.0, red_s=3.0, offset_s=2.0, step_s=1.0, model="phase-clock")
    plain, early = TrafficLight("tl", **kw), TrafficLight("tl", green_margin_s=margin_s, **kw)
    data = early.chain_data()
    assert data.transitions.toarray().tolist() == plain.chain_data().transitions.toarray().tolist()
    rng = np.random.default_rng(0)
    for k in range(2 * 10 * 4):
        t = k * 0.25
        u = (t + early.offset_s) % early.cycle_s
        assert early.phase(t) == plain.phase(t)
        assert ("g" in data.labels[early.perceive()]) == (margin_s - 1e-9 <= u < early.green_s - margin_s - 1e-9), t
        early.step(rng, 0.25)
    assert sum("g" in lab for lab in data.labels) == 6 - 2 * int(margin_s)


@pytest.mark.parametrize("kwargs, match", [
    ({"model": "memoryless", "green_margin_s": 1.0}, "phase-clock"),
    ({"model": "phase-clock", "green_margin_s": 0.5}, "whole number"),
    ({"model": "phase-clock", "green_margin_s": 2.0}, "below green_s"),
    ({"model": "phase-clock", "green_margin_s": -1.0}, "whole number"),
    ({"model": "phase-clock", "green_margin_s": "soon"}, "number of seconds"),
])
def test_green_margin_refused_where_it_cannot_apply(kwargs, match):
    with pytest.raises(ModelError, match=match):
        TrafficLight("tl", green_s=4.0, red_s=6.0, step_s=1.0, **kwargs)
