"""riskltl.worlds.highway.zones: conflict zones perceive hand-placed highway-env vehicles (stopped, two in a
row, turning), and a short turn episode where a vehicle stands in the ego's corridor: the ego waits."""

import math

import numpy as np

from highway_cases import built
from riskltl.vehicle.conflict_zone import ConflictZone
from riskltl.worlds.closed_loop import run_in_world
from riskltl.worlds.highway import HighwayWorld, mirror
from riskltl.worlds.highway.zones import HighwayZone, zone_vehicles

# no stock traffic, the zones on their structural prior (the test owns every vehicle on the road)
QUIET = ("highway.initial_vehicles=0", "highway.spawn_per_s=0.0", 'road_users.1.chain="prior"',
         "road_users.1.ego_regions=[]", 'road_users.2.chain="prior"', "road_users.2.ego_regions=[]")


def _world():
    world = HighwayWorld(built("highway_turn", *QUIET))
    world.reset(0)
    road = world.road
    road.vehicles[:] = [world.ego]
    return world


def _add(world, x, y, heading, speed, destination=None):
    """An IDM vehicle at (x, y) [m] in our frame (heading [rad], ours), optionally routed to an exit."""
    from highway_env.vehicle.behavior import IDMVehicle

    v = IDMVehicle(world.road, np.array(mirror((x, y)), dtype=float), heading=-heading, speed=speed)
    if destination is not None:
        v.plan_route_to(destination)
    world.road.vehicles.append(v)
    return v


def _state(zone, world):
    names = zone.state_names()
    return names[zone.perceive_vehicles(zone_vehicles(world.sim, 25.0))]


def test_zone_perceives_a_stopped_vehicle_inside_and_a_moving_one():
    world = _world()
    zone = ConflictZone("cross", [(0, -11), (4, -11), (4, 4), (0, 4)], step_s=1.0, n_arrival_bins=3, bin_s=2.0)
    v = _add(world, 2.0, -2.0, math.pi / 2, 0.0, "o2")  # in the ego's lane inside the junction, standing
    assert _state(zone, world) == "occupied_stopped"
    v.speed = 6.0
    assert _state(zone, world) == "occupied_moving"
    # the scenario's own zones (HighwayZone proxies) read the same truth
    proxies = [u for u in world.users if isinstance(u, HighwayZone)]
    assert [u.name for u in proxies] == ["cross", "exit"]
    assert proxies[0].state_names()[proxies[0].perceive()] == "occupied_moving"
    world.close()


def test_two_in_a_row_the_first_sets_the_arrival_bin():
    world = _world()
    zone = ConflictZone("cross", [(0, -11), (4, -11), (4, 4), (0, 4)], step_s=1.0, n_arrival_bins=5, bin_s=1.0)
    # eastbound on the west arm, going straight through (route to o3): it reaches x = 0 after 21.5 / 8 s
    first = _add(world, -21.5, -2.0, 0.0, 8.0, "o3")
    _add(world, -30.5, -2.0, 0.0, 8.0, "o3")  # 3.81 s behind it
    assert _state(zone, world) == "arrive_3"
    world.road.vehicles.remove(first)
    assert _state(zone, world) == "arrive_4"
    world.close()


def test_a_turning_vehicle_is_judged_on_its_route_not_its_heading():
    world = _world()
    zone = ConflictZone("cross", [(0, -11), (4, -11), (4, 4), (0, 4)], step_s=1.0, n_arrival_bins=3, bin_s=2.0)
    # eastbound 9.5 m before the junction, turning right (south, route to o0): its heading points at the
    # zone (1.2 s), its route turns away before it
    v = _add(world, -20.5, -2.0, 0.0, 8.0, "o0")
    seen = zone_vehicles(world.sim, 25.0)
    assert len(seen) == 1 and seen[0].route is not None
    assert min(p[0] for p in seen[0].route) < -19 and min(p[1] for p in seen[0].route) < -30  # it drives south
    assert _state(zone, world) == "clear"
    no_route = (seen[0].x_m, seen[0].y_m, seen[0].heading_rad, seen[0].speed_mps)
    assert zone.state_names()[zone.perceive_vehicles([no_route])] == "arrive_2"  # the heading alone: 2.4 s
    # the same vehicle going straight on (route to o3) arrives
    v.plan_route_to("o3")
    assert _state(zone, world) == "arrive_2"
    # turning left (north, to o2) it crosses the exit lane, and meets the ego's lane only north of the zone
    # (its arc, centre (-11, 11) and radius 13 m, reaches x = 0 at y = 4.07 m)
    v.plan_route_to("o2")
    assert _state(zone, world) == "clear"
    exit_zone = ConflictZone("exit", [(-11, 0), (0, 0), (0, 4), (-11, 4)], step_s=1.0, n_arrival_bins=3, bin_s=2.0)
    assert _state(exit_zone, world) in ("arrive_1", "arrive_2")
    world.close()


def test_a_vehicle_following_the_ego_is_not_a_conflict():
    world = _world()
    ego = world.ego
    x, y = mirror(ego.position)
    _add(world, x, y - 10.0, math.pi / 2, 8.0, "o1")  # behind the ego in its lane, same route
    assert zone_vehicles(world.sim, 25.0) == []
    world.close()


class _StandingInTheCorridor(HighwayWorld):
    """The turn without stock traffic, a green light, and one vehicle standing in the ego's lane in the junction."""

    def reset(self, seed):
        state = super().reset(seed)
        from highway_env.vehicle.behavior import IDMVehicle

        self.road.vehicles[:] = [self.ego]
        self.blocker = IDMVehicle(self.road, np.array(mirror((2.0, -4.0)), dtype=float), heading=-math.pi / 2,
                                  speed=0.0, target_speed=0.0, enable_lane_change=False)
        self.blocker.plan_route_to("o2")
        # it stands for good (as a vehicle yielding to a third one would, for a while)
        self.blocker.act = lambda action=None: setattr(self.blocker, "action", {"steering": 0.0, "acceleration": 0.0})
        self.road.vehicles.append(self.blocker)
        return state


def test_turn_episode_the_ego_waits_for_a_vehicle_standing_in_its_corridor():
    b = built("highway_turn", *QUIET, "road_users.0.offset_s=0.0", "simulation.duration_s=12.0")
    world = _StandingInTheCorridor(b)
    res = run_in_world(b, world, 0, "riskltl")
    rows = res.trace
    assert {r["cross_state"] for r in rows} == {"occupied_stopped"}
    assert all(r["light_state"].startswith("green") for r in rows)
    assert res.status == "timeout" and not res.summary["external"]["crashed"]
    # the ego drove up into the junction and waited before the zone's cells (y >= -7.5), standing at the end
    assert not any("zc" in r["labels"].split("+") for r in rows)
    assert -16.0 < max(r["py_m"] for r in rows) < -7.5
    assert rows[-1]["v_mps"] < 0.3 and rows[-1]["sim_gap_vehicles_m"] > 0.5
