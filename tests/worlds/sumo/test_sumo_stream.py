"""The crossing's pedestrian as SUMO's stream of persons (riskltl.worlds.sumo.stream).

Tests that need SUMO fail (not skip) under CI, where riskltl[sumo] is installed.
"""

from __future__ import annotations

import math
import os

import pytest

if os.environ.get("CI"):  # CI installs riskltl[sumo]: there a missing extra must fail, not skip
    import libsumo  # noqa: F401
else:
    pytest.importorskip("libsumo")

from riskltl.errors import ScenarioError  # noqa: E402
from riskltl.experiments.scenario import Scenario, bundled_scenario_path  # noqa: E402
from riskltl.worlds.sumo import SumoWorld  # noqa: E402
from riskltl.worlds.sumo.handle import CROSSING_EDGE  # noqa: E402
from riskltl.worlds.sumo.stream import (CrosswalkGeometry, countdown_successor, estimate_stream,  # noqa: E402
                                        stream_chain, stream_names, stream_sizes, stream_state)

PED = bundled_scenario_path("sumo_pedestrian")


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RISKLTL_CACHE", str(tmp_path_factory.getbasetemp() / "riskltl-cache"))


def _world() -> SumoWorld:
    return SumoWorld(Scenario.load(PED).build())


def test_bundled_table_is_a_chain_with_p_on_busy_states_only() -> None:
    table = Scenario.load(PED).spec.sumo.pedestrian_stream  # type: ignore[union-attr]
    J, K = stream_sizes(table)
    cd = stream_chain(table, "ped", "p")
    assert list(cd.state_names) == stream_names(J, K)
    assert [("p" in lab) for lab in cd.labels] == [n.startswith("busy_") for n in cd.state_names]
    with pytest.raises(ScenarioError, match="sum to 1"):
        stream_chain({**table, "off": {"off": 0.5}}, "ped", "p")
    with pytest.raises(ScenarioError, match="off, clear_1..J and busy_1..K"):
        stream_sizes(["off", "clear_1", "busy_2"])


def test_perceived_state_matches_sumo_persons() -> None:
    """busy ⇔ someone on SUMO's crossing lane; clear_j: the next person steps on within about j steps."""
    world = _world()
    geo = CrosswalkGeometry.of(world.settings)
    J, K = stream_sizes(world.settings.pedestrian_stream)
    seen: list[tuple[float, int, bool]] = []
    for seed in (1000, 1001):
        world.sim.start(world.network.path, world._routes_file(), seed, world.dt_s)
        try:
            for _ in range(400):
                world.sim.step(None, 0.0)
                t = world.sim.traci
                on = any(t.person.getRoadID(p) == CROSSING_EDGE for p in t.person.getIDList())
                seen.append((float(t.simulation.getTime()), stream_state(world.sim, geo, J, K, 1.0), on))
        finally:
            world.sim.close()
        seen.append((math.nan, -1, False))  # episode boundary
    assert all((s > J) == on for _, s, on in seen if s >= 0)
    assert any(on for *_, on in seen)
    # for clear_j: the crosswalk is first occupied between j - 1.5 s and j + 0.5 s later
    checked = 0
    for i, (t0, s, _) in enumerate(seen):
        if not 1 <= s <= J:
            continue
        nxt = next((t for t, s2, on in seen[i:] if on or s2 < 0), math.nan)
        if math.isnan(nxt):
            continue  # the episode ended first
        assert s - 1.5 <= nxt - t0 <= s + 0.5, (t0, s, nxt - t0)
        checked += 1
    assert checked > 50


def test_estimate_reproduces_the_bundled_table_on_other_calibration_seeds() -> None:
    """The bundled table (seeds 1000-1199) against a fresh estimate on seeds 1200-1219: the
    countdown rows agree within 0.1."""
    world = _world()
    table = world.settings.pedestrian_stream
    J, K = stream_sizes(table)
    fresh = estimate_stream(world, range(1200, 1220), J, K, duration_s=40.0)
    for n in stream_names(J, K):
        succ = countdown_successor(n).replace("busy_K", f"busy_{K}")
        if n.startswith(("clear_", "busy_")) and n not in ("clear_1", "busy_1", f"busy_{K}"):
            assert table[n].get(succ, 0.0) >= 0.9
            assert abs(fresh[n].get(succ, 0.0) - table[n].get(succ, 0.0)) <= 0.1, n
    assert abs(fresh["off"]["off"] - table["off"]["off"]) <= 0.05
