"""The ``phase-bins`` light: a chain between the memoryless light and the phase clock."""

from __future__ import annotations

import numpy as np
import pytest

from riskltl.errors import ModelError
from light_timeline import timeline
from riskltl.vehicle.traffic_light import TrafficLight


def _bins(**kw):
    args = dict(green_s=30.0, red_s=14.0, step_s=1.0, offset_s=7.0, model="phase-bins", bin_s=5.0)
    args.update(kw)
    return TrafficLight("l", **args)


def test_perceived_bin_follows_the_simulated_light_over_a_cycle():
    light = _bins(yellow_s=3.0)
    names = light.chain_data().state_names
    for _, s, true_phase, u in timeline(light):
        phase, i = names[s].rsplit("_", 1)
        assert phase == true_phase  # the bin's phase is the light's
        # the bin: how far the phase has run, cut into bins of equal length
        start = {"green": 0.0, "yellow": light.green_s, "red": light.green_s + light.yellow_s}[phase]
        d = {"green": light.green_s, "yellow": light.yellow_s, "red": light.red_s}[phase]
        n = sum(1 for m in names if m.startswith(phase + "_"))
        assert n == int(np.ceil(d / light.bin_s - 1e-9))
        assert int(i) == min(n - 1, int((u - start) / (d / n) + 1e-9))


def test_mean_sojourn_of_each_phase_is_its_duration():
    """Each bin is left with probability step / bin length: a phase lasts its duration on average."""
    light = _bins(green_s=30.0, red_s=14.0, bin_s=4.0)
    cd = light.chain_data()
    P = cd.transitions.toarray()
    names = cd.state_names
    for phase, d in (("green", 30.0), ("red", 14.0)):
        idx = [k for k, m in enumerate(names) if m.startswith(phase + "_")]
        # expected steps to leave the phase from its first bin: solve (I - Q) t = 1 over the phase's bins
        Q = P[np.ix_(idx, idx)]
        t = np.linalg.solve(np.eye(len(idx)) - Q, np.ones(len(idx)))
        assert t[0] * light.step_s == pytest.approx(d, rel=1e-9)


def test_limits_are_the_memoryless_chain_and_the_phase_clock():
    memoryless = TrafficLight("l", green_s=30.0, red_s=14.0, step_s=1.0, offset_s=7.0)
    wide = _bins(bin_s=100.0)
    assert np.allclose(wide.chain_data().transitions.toarray(), memoryless.chain_data().transitions.toarray())
    assert wide.chain_data().initial == memoryless.chain_data().initial
    clock = TrafficLight("l", green_s=30.0, red_s=14.0, step_s=1.0, offset_s=7.0, model="phase-clock")
    fine = _bins(bin_s=1.0)
    assert np.array_equal(fine.chain_data().transitions.toarray(), clock.chain_data().transitions.toarray())
    for t in np.arange(0.0, 88.0, 0.5):
        fine.time_s = clock.time_s = float(t)
        assert fine.perceive() == clock.perceive()


@pytest.mark.parametrize("kw, needle", [
    (dict(model="phase-bins", bin_s=None), "bin_s is required"),
    (dict(model="memoryless", bin_s=5.0), "bin_s is required"),
    (dict(bin_s=0.0), "bin_s"),
    (dict(p_red_to_green=0.2), "switching probabilities"),
])
def test_bad_arguments_are_refused(kw, needle):
    with pytest.raises(ModelError, match=needle):
        _bins(**kw)
