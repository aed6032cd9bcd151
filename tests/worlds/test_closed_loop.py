"""Closed loop (issue 3, items 7–8): goal and rules kept on real scenes, reproducibility, the
pedestrian wait, rebuilds, outputs (riskltl.worlds.closed_loop and its stages)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from loop_cases import (HAZARD_X, HAZARD_Y, NOISE, ROAD_OUTCOMES, START, _Jumper, crossing_scene, hazard_scene,
                        rows_where, run_hazard)
from riskltl.errors import ScenarioError
from riskltl.mdp.product import Rule
from riskltl.mdp.solvers.synthesis import solve
from riskltl.vehicle.abstraction import GridAbstraction
from riskltl.vehicle.bicycle import Bicycle, BicycleParams
from riskltl.vehicle.road_user import Pedestrian
from riskltl.vehicle.semantic_map import Region, SemanticMap
from riskltl.worlds.closed_loop import ClosedLoop, simulate
from riskltl.worlds.config import LoopConfig, SynthesisConfig


# ------------------------------------------------------------------- (1)
@pytest.fixture(scope="module")
def detour():
    return run_hazard(3.0)


def test_detour_keeps_the_rule_that_the_straight_path_breaks(detour):
    res = detour
    s = res.summary
    assert res.status == "goal_reached" and s["goal"]["reached"]
    assert s["rules"][0]["violated"] is False and s["rules"][0]["violating_steps"] == 0
    assert s["rules"][0]["violating_decisions"] == 0
    # the monitor saw no h at any 0.1 s row, and the body centre went around the hazard
    assert not any("h" in r["labels"].split("+") for r in res.trace)
    beside = rows_where(res, lambda r: HAZARD_X[0] <= r["px_m"] <= HAZARD_X[1])
    assert beside and all(not HAZARD_Y[0] <= r["py_m"] <= HAZARD_Y[1] for r in beside)
    # ends at rest in the target
    last = res.trace[-1]
    assert "t" in last["labels"].split("+") and s["stopped"] and abs(last["v_mps"]) <= 0.05
    # reported risk: every decision's R is the LP's risk from the current state, within r_th
    R = res.column("R")[res.column("decision") == 1]
    assert np.all(np.isfinite(R)) and np.all(R <= 0.5 + 1e-7)
    assert s["risk_max"] == pytest.approx(R.max()) and s["risk_mean"] == pytest.approx(R.mean())
    assert s["rebuilds"] == 0 and s["num_fallbacks"] == 0 and s["mpc_failures"] == 0
    assert s["num_product_states"] > 0 and s["lp_ms_median"] > 0 and s["lp_ms_max"] >= s["lp_ms_median"]

    # the same scene without cost for h: the policy takes the straight line through it
    free = run_hazard(0.0)
    assert free.status == "goal_reached"
    assert free.summary["rules"][0]["violated"] and free.summary["rules"][0]["violation_time_s"] > 0
    assert free.summary["goal"]["time_s"] <= s["goal"]["time_s"] + 1e-9


def test_trace_timing_and_decisions(detour):
    res = detour
    t = res.column("time_s")
    np.testing.assert_allclose(np.diff(t), 0.1, atol=1e-9)
    dec = np.flatnonzero(res.column("decision") == 1)
    assert dec[0] == 0 and np.all(np.diff(dec) % 10 == 0)  # every 1 s (10 control steps) while driving
    assert res.summary["decisions"] == dec.size
    # re-solved only when the product state changed
    z = res.column("z")[dec]
    assert res.summary["solves"] == 1 + int(np.count_nonzero(np.diff(z)))
    # the bicycle stays within its bounds and the inputs are recorded on every non-final row
    v = res.column("v_mps")
    assert np.all(v >= -0.05) and np.all(v <= 15.0)
    assert np.all(np.isfinite(res.column("accel_mps2")[:-1]))


# ------------------------------------------------------------------- (3)
def test_same_seed_same_trace_bit_for_bit_other_seed_differs(tmp_path):
    a = run_hazard(seed=7, duration_s=6.0).write(tmp_path / "a")["trace"].read_bytes()
    b = run_hazard(seed=7, duration_s=6.0).write(tmp_path / "b")["trace"].read_bytes()
    c = run_hazard(seed=8, duration_s=6.0).write(tmp_path / "c")["trace"].read_bytes()
    assert a == b
    assert a != c
    # sampled decisions come from their own seeded stream: reproducible as well
    def sampled():
        return simulate(*hazard_scene(), [], "F t", [Rule("G !h", 3.0)], Bicycle(BicycleParams(noise_cov=NOISE)),
                        START, synthesis=SynthesisConfig(r_th=0.5),
                        loop=LoopConfig(duration_s=4.0, seed=7, decision_rule="sample")).trace_csv()

    assert sampled() == sampled()


# ------------------------------------------------------------------- (4)
def test_stops_before_the_crosswalk_while_the_pedestrian_is_on_it_then_proceeds(tmp_path):
    m, g, ego, ped = crossing_scene()
    car = Bicycle(BicycleParams(noise_cov=NOISE))
    res = simulate(m, g, ego, [ped], "F t", [Rule("G(p -> !c)", 8.0)], car, [-0.1, 1.25, 0.0, 0.0],
                   synthesis=SynthesisConfig(r_th=0.1), loop=LoopConfig(duration_s=30))
    s = res.summary
    on = rows_where(res, lambda r: "p" in r["labels"].split("+"))
    assert on, "the pedestrian never stepped on the crosswalk"
    # never on the crosswalk together with the pedestrian, and standing before it meanwhile
    assert all(r["px_m"] < 20.0 for r in on)
    assert any(abs(r["v_mps"]) < 0.1 and 15.0 < r["px_m"] < 20.0 for r in on)
    assert not s["rules"][0]["violated"] and not s["collisions"]["ped"]["collided"]
    assert s["min_distance_m"]["ped"] > 0.5
    # proceeds afterwards: enters the crosswalk only after the pedestrian left it, reaches t
    crossing = rows_where(res, lambda r: 20.0 <= r["px_m"] <= 25.0)
    assert crossing and min(r["time_s"] for r in crossing) > max(r["time_s"] for r in on)
    assert res.status == "goal_reached" and s["goal"]["time_s"] > max(r["time_s"] for r in on)
    # the pedestrian's chain state, position and distance are in the trace
    assert {"ped_state", "ped_x_m", "ped_y_m", "ped_gap_m"} <= set(res.columns)
    assert {r["ped_state"] for r in res.trace} >= {"waiting", "cross_0", "off"}
    # pictures: the static figure and a few animation frames
    import matplotlib.pyplot as plt

    fig = res.plot(tmp_path / "crossing.png")
    plt.close(fig)
    assert (tmp_path / "crossing.png").stat().st_size > 10_000
    files = res.animate(tmp_path / "crossing.gif", every=40, progress=False)
    from PIL import Image

    with Image.open(files[0]) as im:
        assert im.n_frames == len(range(0, len(res.trace), 40)) + (1 if (len(res.trace) - 1) % 40 else 0)
    assert len(files) == (2 if shutil.which("ffmpeg") else 1)
    # the replayed road users are where the trace says they were
    for k, users in enumerate(res._replayed_users()):
        if k % 25 == 0:
            assert users[0].position() == pytest.approx((res.trace[k]["ped_x_m"], res.trace[k]["ped_y_m"]))


# ------------------------------------------------------ rebuilds, helpers
def test_truth_outside_the_model_rebuilds_the_product():
    m, g, ego = hazard_scene()
    car = Bicycle(BicycleParams(noise_cov=NOISE))
    res = simulate(m, g, ego, [_Jumper("jumper", 1.0)], "F t", [Rule("G !h", 3.0)], car, START,
                   synthesis=SynthesisConfig(r_th=0.5), loop=LoopConfig(duration_s=16))
    s = res.summary
    assert s["rebuilds"] == 1 and len(s["product_states"]) == 2
    ev = [e for e in res.events if e.kind == "rebuild"]
    assert len(ev) == 1 and ev[0].time_s == pytest.approx(3.0)
    assert res.status == "goal_reached" and not s["rules"][0]["violated"]
    assert {r["jumper_state"] for r in res.trace} == {"calm", "jumped"}


def test_waits_at_red_goes_on_green_and_rebuilds_when_the_oncoming_car_is_slower_than_its_chain():
    from riskltl.vehicle.road_user import OncomingVehicle
    from riskltl.vehicle.traffic_light import TrafficLight

    m = SemanticMap(0, 30, 0, 5, [Region.rect("junction", "i", 15, 20, 0, 5), Region.rect("target", "t", 25, 30, 0, 2.5)])
    g = GridAbstraction(0, 30, 0, 5, 2.5, moves={"stay": (0, 0), "e": (1, 0)})
    ego = g.to_mdp({"stay": {(0, 0): 1.0}, "e": {(1, 0): 0.9, (0, 0): 0.1}}, labels=m.cell_labels(g))
    light = TrafficLight("light", green_s=6, red_s=8, offset_s=6, position_xy=(14.5, 0.3))  # red 0-8 s, green 8-14 s
    # the chain advances one 6 m segment per second for sure; in truth the car drives 5 m/s
    car = OncomingVehicle("car", [(30, 3.75), (0, 3.75)], speed_mps=6.0, speed_run_mps=5.0)
    res = simulate(m, g, ego, [light, car], "F t", [Rule("G(!g -> !i)", 5.0, name="red light")],
                   Bicycle(BicycleParams(noise_cov=NOISE)), [-0.1, 1.25, 0.0, 0.0],
                   synthesis=SynthesisConfig(r_th=2.0), loop=LoopConfig(duration_s=25))
    s = res.summary
    assert res.status == "goal_reached" and not s["rules"][0]["violated"]
    red = rows_where(res, lambda r: r["light_state"] == "red" and r["time_s"] < 8.0)
    assert all(r["px_m"] < 15.0 for r in red)
    assert any(abs(r["v_mps"]) < 0.1 and 12.5 < r["px_m"] < 15.0 for r in red)  # waiting at the boundary
    assert min(r["time_s"] for r in res.trace if "i" in r["labels"].split("+")) >= 8.0
    # at 1 s the car is still in its first segment although its chain moves it on with probability 1
    assert s["rebuilds"] == 1 and [e.time_s for e in res.events if e.kind == "rebuild"] == [pytest.approx(1.0)]
    assert not s["collisions"]["car"]["collided"] and s["min_distance_m"]["car"] > 0.2
    assert s["min_distance_m"]["light"] is None and all(r["light_gap_m"] is None for r in res.trace)


def test_planning_labels_that_differ_from_the_map_are_reported():
    m, g, _ = hazard_scene()
    labels = m.cell_labels(g)
    labels[g.cell_of(13.75, 3.75)] = frozenset()  # the planner does not know about one hazard cell
    ego = g.to_mdp(ROAD_OUTCOMES, labels=labels)
    res = simulate(m, g, ego, [], "F t", [Rule("G !h", 3.0)], Bicycle(), START, synthesis=SynthesisConfig(r_th=0.5),
                   loop=LoopConfig(duration_s=1.0))
    ev = [e for e in res.events if e.kind == "label_mismatch"]
    assert len(ev) == 1 and ev[0].step == 0 and "1 cells" in ev[0].message
    assert "label_mismatch" in res.trace[0]["events"]


def test_method_and_thresholds_are_passed_through_and_bad_configs_refused():
    seen = []

    def spy(prod, **kw):
        seen.append(kw)
        return solve(prod, **{k: v for k, v in kw.items() if k != "method"})

    res = run_hazard(duration_s=2.0, solve_fn=spy,
                     synthesis=SynthesisConfig(gamma=0.7, r_s=0.4, r_h=0.9, K=2.0, method="highs"))
    assert res.status == "timeout" and seen
    assert all(kw["method"] == "highs" and kw["gamma"] == 0.7 and kw["r_s"] == 0.4 and kw["r_h"] == 0.9
               and kw["K"] == 2.0 and isinstance(kw["initial"], int) for kw in seen)
    assert [kw["initial"] for kw in seen] == [r["z"] for r in res.trace if r["decision"] and r["lp_ms"] is not None]

    m, g, ego = hazard_scene()
    car = Bicycle()
    with pytest.raises(ScenarioError, match="whole multiple"):
        ClosedLoop(m, g, ego, [], "F t", [], car, START, loop=LoopConfig(decision_period_s=0.25))
    with pytest.raises(ScenarioError, match="step_s"):
        ClosedLoop(m, g, ego, [Pedestrian("p", [(5, 0), (5, 5)], step_s=0.5)], "F t", [], car, START)
    with pytest.raises(ScenarioError, match="either r_th"):
        SynthesisConfig(r_th=1.0, r_s=0.5)
    with pytest.raises(ScenarioError, match="method must be 'fast', 'highs' or 'gurobi', got 'someday-fast'"):
        SynthesisConfig(method="someday-fast")
    assert SynthesisConfig().method == "fast"  # the closed loop's default is the exact fast path
    with pytest.raises(ScenarioError, match="decision_rule"):
        LoopConfig(decision_rule="argmax")
    with pytest.raises(ScenarioError, match="initial_state"):
        ClosedLoop(m, g, ego, [], "F t", [], car, [0.0, 1.0])
