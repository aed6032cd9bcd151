"""The unprotected left turn in SUMO (layout intersection, scenario sumo_turn).

Tests that need SUMO fail (not skip) under CI, where riskltl[sumo] is installed.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

if os.environ.get("CI"):  # CI installs riskltl[sumo]: there a missing extra must fail, not skip
    import libsumo  # noqa: F401
else:
    pytest.importorskip("libsumo")

from riskltl.errors import ScenarioError  # noqa: E402
from riskltl.experiments.scenario import Scenario, bundled_scenario_path  # noqa: E402
from riskltl.worlds.sumo import SumoWorld, build_network, run_sumo  # noqa: E402

TURN = bundled_scenario_path("sumo_turn")


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RISKLTL_CACHE", str(tmp_path_factory.getbasetemp() / "riskltl-cache"))


def test_intersection_network_builds(tmp_path: Path) -> None:
    spec = Scenario.load(TURN).spec.sumo
    assert spec is not None and spec.layout == "intersection"
    net = build_network(spec, signalised=True, directory=tmp_path).path.read_text()
    assert 'netOffset="0.00,0.00"' in net
    edges = set(re.findall(r'<edge id="([A-Z]{2})"', net))
    assert edges == {"NC", "CN", "EC", "CE", "SC", "CS", "WC", "CW"}  # four arms, both ways
    assert re.search(r'<junction id="C" type="traffic_light"', net)
    assert re.search(r'<tlLogic id="C"', net)
    assert re.search(r'<connection from="SC" to="CW"[^>]*tl="C"[^>]*dir="l"', net)  # the ego's left turn
    # the ego's approach ends at the stop line y = -4 of our intersection region, in our frame
    assert re.search(r'<lane id="SC_0"[^>]*shape="2.00,-60.00 2.00,-4.00"', net)


def test_signal_opposing_shares_our_phase_crossing_gets_the_other() -> None:
    world = SumoWorld(Scenario.load(TURN).build())
    try:
        world.reset(1000)
        t = world.sim.traci
        links = t.trafficlight.getControlledLinks("C")
        seen: dict[str, set[str]] = {}
        for _ in range(int(round(world.light.cycle_s / world.dt_s))):  # type: ignore[union-attr]
            state = t.trafficlight.getRedYellowGreenState("C")
            ours = world.light.phase()  # type: ignore[union-attr]
            for i, lk in enumerate(links):
                key = f"{lk[0][0][:2]}->{lk[0][1][:2]}"
                seen.setdefault(f"{ours}:{key}", set()).add(state[i])
            world.step([0.0, 0.0])
    finally:
        world.close()
    assert seen["red:SC->CW"] == {"r"} and seen["green:SC->CW"] == {"g"}  # permissive left turn
    assert seen["green:NC->CS"] == {"G"} and seen["red:NC->CS"] == {"r"}  # opposing: our phase
    assert seen["green:EC->CW"] == {"r"}  # crossing: red while ours is green ...
    assert seen["red:EC->CW"] == {"r", "G", "y"}  # ... and green inside our red, with all-red clearance


def test_missing_conflict_zone_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "turn.toml"
    path.write_text(re.sub(r"conflict_zones = .*\n", "", TURN.read_text()))
    with pytest.raises(ScenarioError, match="conflict_zones.car"):
        SumoWorld(Scenario.load(path).build())


def test_turn_episode_reaches_the_goal_without_collision_and_waits_while_red() -> None:
    res, _ = run_sumo(Scenario.load(TURN).build(), seed=1000)
    ext = res.summary["external"]
    assert res.status == "goal_reached"
    assert not ext["crashed"] and ext["sumo_collisions"] == []
    assert not any(c["collided"] for c in res.summary["collisions"].values())
    labels = [set(str(r["labels"]).split("+")) for r in res.trace]
    assert not [k for k, ls in enumerate(labels) if "i" in ls and "g" not in ls]  # never in while red
    assert any("g" not in ls for ls in labels)  # it started at red
    assert {r["sim_mapped_car"] for r in res.trace} - {""}  # SUMO's cars were mapped onto ours


def test_crossing_traffic_drives_only_on_its_green_inside_our_red() -> None:
    """SUMO's crossing flows (east, west and their turns) obey the signal: none of them is in the
    junction while our light is green (the all-red clearance empties it first)."""
    world = SumoWorld(Scenario.load(TURN).build())
    crossing_in_junction: dict[str, int] = {"green": 0, "red": 0}
    try:
        world.reset(1001)
        t = world.sim.traci
        for _ in range(int(round(2 * world.light.cycle_s / world.dt_s))):  # type: ignore[union-attr]
            ours = world.light.phase()  # type: ignore[union-attr]
            for vid in t.vehicle.getIDList():
                if vid.startswith(("f_east", "f_west")) and t.vehicle.getRoadID(vid).startswith(":C"):
                    crossing_in_junction[ours] += 1
            world.step([0.0, 0.0])  # the ego stays behind its stop line
    finally:
        world.close()
    assert crossing_in_junction["red"] > 0  # crossing traffic exists and crosses on its green
    assert crossing_in_junction["green"] == 0


def test_sumo_baseline_is_sumos_driver() -> None:
    """Planner ``sumo``: SUMO's own driver takes the ego along its route (faster than our grid's
    moves allow), waits at red and reaches the target without a collision."""
    res, world = run_sumo(Scenario.load(TURN).build(), seed=1000, planner="sumo")
    assert world.drives_itself
    assert res.status == "goal_reached"
    ext = res.summary["external"]
    assert ext["ego_driver"] == "sumo" and not ext["crashed"] and ext["sumo_collisions"] == []
    labels = [set(str(r["labels"]).split("+")) for r in res.trace]
    assert any("g" not in ls for ls in labels)  # it started at red ...
    assert not [k for k, ls in enumerate(labels) if "i" in ls and "g" not in ls]  # ... and waited for green
    v = [float(r["v_mps"]) for r in res.trace]
    assert max(v) > 5.0  # SUMO's speed (limit 8 m/s), not our planner's 4 m/s cells
    assert max(v) <= 8.0 * 1.2 + 1e-9  # SUMO's driver keeps to the limit (speedFactor spread)
    assert all(r["move"] in ("", None) for r in res.trace)  # no planner decisions: SUMO drives
