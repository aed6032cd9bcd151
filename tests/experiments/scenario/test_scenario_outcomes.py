"""The paper's outcomes read from closed-loop run summaries of the bundled scenarios."""

from __future__ import annotations

import numpy as np
import pytest

#: Seeds of the behaviour tests (disturbance and road users drawn from each; seed 0 is the figures' run).
SEEDS = (0, 1, 2)


def _ov(seed: int) -> tuple[str, ...]:
    return () if seed == 0 else (f"simulation.seed={seed}",)


# ---------------------------------------------------------------- outcomes
@pytest.mark.parametrize("seed", SEEDS[:2])  # four runs per seed
def test_pedestrian_stopping_clearance_shrinks_with_r_th_and_r_th_10_hits(seed):
    from riskltl.experiments.reproduction import PEDESTRIAN_THRESHOLDS, entered_while_crossing, scenario_run, stop_clearance

    clear, entered, hit = {}, {}, {}
    for r in PEDESTRIAN_THRESHOLDS:
        _, _, res = scenario_run("pedestrian", (f"synthesis.r_th={r:g}",) + _ov(seed))
        clear[r] = stop_clearance(res)
        entered[r] = entered_while_crossing(res)
        hit[r] = res.summary["collisions"]["ped"]["collided"]
        assert res.summary["goal"]["reached"]
    assert clear[0.1] is not None and clear[1.0] is not None and clear[5.0] is not None
    assert clear[0.1] > clear[1.0] > clear[5.0] > 0.0, clear
    assert not any(entered[r] or hit[r] for r in (0.1, 1.0, 5.0))
    assert entered[10.0] and hit[10.0] and clear[10.0] is None


@pytest.mark.parametrize("seed", SEEDS)
def test_construction_bypasses_through_the_opposite_lane_only_and_reaches_the_target(seed):
    from riskltl.experiments.reproduction import body_gap, scenario_run

    _, _, res = scenario_run("construction", _ov(seed))
    s = res.summary
    rules = {r["name"]: r for r in s["rules"]}
    # the body never touches the zone; its ego point may graze the zone's 2.25 m / 0.9 m margin
    # (label c) for one 0.1 s step while the MPC catches up with a lane change
    assert rules["construction"]["violation_time_s"] <= 0.1 + 1e-9 and not rules["sidewalk"]["violated"]
    assert rules["opposite lane"]["violated"]  # it leaves its lane, into the opposite lane
    assert body_gap(res, "construction") > 0 and body_gap(res, "sidewalk south") > 0 and body_gap(res, "sidewalk north") > 0
    labels = res.column("labels")
    px = res.column("px_m")
    in_o = np.array(["o" in str(l).split("+") for l in labels])
    assert px[in_o].min() < 42.0 < 46.0 < px[in_o].max()  # beside the construction zone x in [42, 46]
    assert res.summary["risk_max"] <= 2.0 + 0.1  # the hard threshold r_h (up to a fallback decision)
    last_o = int(np.flatnonzero(in_o)[-1])
    assert not in_o[last_o + 1:].any() and len(in_o) > last_o + 1  # returns to its lane
    assert s["goal"]["reached"] and s["status"] == "goal_reached"
    assert "t" in str(labels[-1]).split("+")


@pytest.mark.parametrize("seed", SEEDS)
def test_unprotected_turn_waits_for_green_yields_and_turns(seed):
    from riskltl.experiments.reproduction import scenario_run

    _, _, res = scenario_run("unprotected_turn", _ov(seed))
    s = res.summary
    light = res.column("light_state")
    inside = np.array(["i" in str(l).split("+") for l in res.column("labels")])
    assert inside.any() and not (inside & (light == "red")).any()  # never inside while red
    first_in = int(np.flatnonzero(inside)[0])
    assert (light[:first_in] == "red").any() and light[first_in] == "green"  # waited, entered after green
    was_red = np.flatnonzero(light == "red")
    assert res.column("v_mps")[was_red[was_red < first_in]].min() < 0.1  # stood at the line while red
    car_y = res.column("car_y_m")
    into_lane = int(np.flatnonzero(res.column("px_m") < 0.0)[0])  # the ego point enters the car's lane x in [-4, 0]
    assert not np.isfinite(car_y[into_lane]) or car_y[into_lane] < -4.0  # only once the car has left the crossing: yielded
    assert not s["collisions"]["car"]["collided"] and s["min_distance_m"]["car"] > 0.5
    assert not any(r["violated"] for r in s["rules"])
    assert s["goal"]["reached"]
