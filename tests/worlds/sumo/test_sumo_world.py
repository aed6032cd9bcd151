"""The SUMO world (riskltl.worlds.sumo): network and cache, the signal program, episodes.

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

from riskltl.experiments.scenario import Scenario, bundled_scenario_path  # noqa: E402
from riskltl.worlds.sumo import SumoWorld, build_network, run_sumo  # noqa: E402

PED = bundled_scenario_path("sumo_pedestrian")


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RISKLTL_CACHE", str(tmp_path_factory.getbasetemp() / "riskltl-cache"))


def _light_scenario(tmp_path: Path) -> Path:
    """sumo_pedestrian without persons or traffic, with a light at the crosswalk and a red-light rule."""
    text = PED.read_text()
    text = re.sub(r'\[\[road_users\]\]\nkind = "pedestrian".*?n_positions = 2\n', "", text, flags=re.S)
    text = re.sub(r'\[\[rules\]\]\nname = "hit pedestrian".*?severity = 8.0\n', "", text, flags=re.S)
    text = text.replace("[goal]", '[[road_users]]\nkind = "traffic_light"\nname = "light"\ngreen_s = 4.0\n'
                        'red_s = 6.0\noffset_s = 4.0\nposition = [29.0, -1.0]\n\n[goal]')
    text = text.replace('[synthesis]', '[[rules]]\nname = "red light"\nformula = "G(!g -> !c)"\nseverity = 5.0\n\n'
                        '[synthesis]')
    text = text.replace("pedestrians_per_hour = 360.0", "pedestrians_per_hour = 0.0")
    text = text.replace("vehicles_per_hour = { west = 300.0 }", "vehicles_per_hour = {}")
    path = tmp_path / "sumo_light.toml"
    path.write_text(text)
    return path


def test_network_builds_and_is_cached(tmp_path: Path) -> None:
    spec = Scenario.load(PED).spec.sumo
    assert spec is not None
    first = build_network(spec, signalised=False, directory=tmp_path)
    again = build_network(spec, signalised=False, directory=tmp_path)
    assert not first.cached and again.cached and first.path == again.path
    net = first.path.read_text()
    # the crosswalk lies where the scenario's does, in our coordinates (no origin shift)
    assert 'netOffset="0.00,0.00"' in net
    assert re.search(r'id=":C_c0_0"[^>]*shape="32.00,0.00 32.00,8.00"', net)
    assert ":C_w0_0" in net and ":C_w1_0" in net  # walking areas
    signalised = build_network(spec, signalised=True, directory=tmp_path)
    assert signalised.key != first.key and 'type="traffic_light"' in signalised.path.read_text()


def test_signal_program_matches_the_light_over_a_cycle(tmp_path: Path) -> None:
    built = Scenario.load(_light_scenario(tmp_path)).build()
    world = SumoWorld(built)
    light = world.light
    assert light is not None
    try:
        world.reset(0)
        seen = []
        for k in range(int(round(2 * light.cycle_s / world.dt_s)) + 1):
            t = k * world.dt_s
            seen.append((round(t, 1), light.phase(), light.phase(t)))  # SUMO's signal vs our timer
            world.step([0.0, 0.0])
    finally:
        world.close()
    assert [s for s in seen if s[1] != s[2]] == [], seen
    assert {s[1] for s in seen} == {"green", "red"}


def test_pedestrian_episode_reaches_the_goal_without_collision() -> None:
    built = Scenario.load(PED).build()
    res, world = run_sumo(built, seed=1)
    ext = res.summary["external"]
    assert res.status == "goal_reached"
    assert not ext["crashed"] and ext["sumo_collisions"] == []
    assert not any(c["collided"] for c in res.summary["collisions"].values())


def test_builtin_and_sumo_take_the_same_decisions_with_a_light(tmp_path: Path) -> None:
    sc = Scenario.load(_light_scenario(tmp_path), overrides=("simulation.duration_s=12",))
    built = sc.build()
    builtin = built.simulate()
    sumo, _ = run_sumo(sc.build(), seed=int(built.loop.seed))
    n = 120
    a = [(r["move"], round(float(r["px_m"]), 6)) for r in builtin.trace[:n]]
    b = [(r["move"], round(float(r["px_m"]), 6)) for r in sumo.trace[:n]]
    assert len(a) == len(b) == n
    assert a == b
    assert {r["move"] for r in builtin.trace[:n]} >= {"stay"}  # it waited at the red light


def test_rendered_frames_are_drawn_from_sumos_shapes() -> None:
    """With render, a frame at reset and every frame_every steps; SUMO's vehicles appear in them."""
    world = SumoWorld(Scenario.load(PED).build(), render=True, frame_every=10)
    try:
        world.reset(1000)
        for _ in range(40):
            world.step([1.0, 0.0])
        seen = len(world.sim.traci.vehicle.getIDList())
    finally:
        world.close()
    assert len(world.frames) == 5
    h, w, c = world.frames[0].shape
    assert c == 3 and h > 50 and w > 200 and all(f.shape == (h, w, c) for f in world.frames)
    assert seen >= 1  # the ego and SUMO's traffic
    assert any((a != b).any() for a, b in zip(world.frames, world.frames[1:]))  # the scene moves
