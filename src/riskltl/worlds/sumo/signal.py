"""The junction's signal program from the scenario's light, so that planner and world agree.

This module owns :func:`signal_phases` (our :class:`~riskltl.vehicle.traffic_light.TrafficLight`'s
cycle as SUMO phases: the ego's approach — and at the intersection the opposing one — green /
yellow / red; the crosswalk, and at the intersection the crossing road's approaches, green while
those see red; a left turn's green is SUMO's minor ``g``, so that SUMO's left-turners yield to
oncoming traffic) and :func:`apply_program` (installs it on SUMO's junction and starts it where our light's
cycle is at SUMO time 0: ``offset_s`` plus ``[sumo] signal_offset_s``).
"""

from __future__ import annotations

from typing import Any

from riskltl.errors import ScenarioError
from riskltl.vehicle.traffic_light import TrafficLight

__all__ = ["signal_phases", "apply_program", "ego_link_index", "sumo_colour"]


def signal_phases(light: TrafficLight, kinds: list[str], clearance_s: float = 0.0) -> list[tuple[float, str, str]]:
    """``(duration [s], SUMO state string, our phase)`` per phase; ``kinds[i]`` is ``"vehicle"`` (our
    light's phase) or ``"crossing"`` (the complementary phase) for SUMO's link ``i``, with the suffix
    ``"_minor"`` for a link that yields when green (``g``).

    ``clearance_s`` > 0 splits our red into all red (``clearance_s``: whoever entered on our green
    leaves the junction), the crossing links' green, their yellow (``clearance_s``) and all red
    again (``clearance_s``), so that nobody who entered on the crossing green is in the junction
    when ours turns green; it needs ``red_s > 3 clearance_s``."""
    def char(k: str, veh: str, ped: str) -> str:
        c = veh if k.split("_")[0] == "vehicle" else ped
        return "g" if c == "G" and k.endswith("_minor") else c

    def state(veh: str, ped: str) -> str:
        return "".join(char(k, veh, ped) for k in kinds)

    phases = [(light.green_s, state("G", "r"), "green")]
    if light.has_yellow:
        phases.append((light.yellow_s, state("y", "r"), "yellow"))
    c = float(clearance_s)
    if c <= 0:
        phases.append((light.red_s, state("r", "G"), "red"))
        return phases
    if light.red_s <= 3 * c:
        raise ScenarioError(f"[sumo] clearance_s = {c:g} s needs the light's red_s > {3 * c:g} s (all red, the "
                            f"crossing green, its yellow, all red), got red_s = {light.red_s:g} s")
    phases += [(c, state("r", "r"), "red"), (light.red_s - 3 * c, state("r", "G"), "red"),
               (c, state("r", "y"), "red"), (c, state("r", "r"), "red")]
    return phases


def _link_kinds(traci: Any, tls: str, cross_edges: tuple[str, ...] = ()) -> list[str]:
    kinds = []
    for links in traci.trafficlight.getControlledLinks(tls):
        via = links[0][2] if links else ""
        inc = links[0][0] if links else ""
        out = links[0][1] if links else ""
        ped = "_c" in via or "_c" in inc or "_w" in inc
        kind = "crossing" if ped or inc.rsplit("_", 1)[0] in cross_edges else "vehicle"
        if not ped and any(lk[0] == out and lk[6] in "lL" for lk in traci.lane.getLinks(inc)):
            kind += "_minor"  # a left turn: permissive green
        kinds.append(kind)
    return kinds


def ego_link_index(traci: Any, tls: str, ego_lane: str) -> int:
    """SUMO's link index of the ego's approach lane at ``tls``."""
    for i, links in enumerate(traci.trafficlight.getControlledLinks(tls)):
        if links and links[0][0] == ego_lane:
            return i
    raise RuntimeError(f"SUMO's junction {tls!r} controls no link from {ego_lane!r}")


def apply_program(traci: Any, tls: str, light: TrafficLight, extra_offset_s: float = 0.0,
                  step_s: float = 0.0, cross_edges: tuple[str, ...] = (),
                  clearance_s: float = 0.0) -> list[tuple[float, str, str]]:
    """Install our light's program on ``tls`` and start it at our cycle's position at time 0.

    SUMO switches a phase in the step after its duration ran out (measured), so the first
    phase's remaining duration is shortened by one ``step_s``. ``cross_edges``: the approaches
    that get the complementary phase (the intersection's crossing road); ``clearance_s``: see
    :func:`signal_phases` (the crossing road only)."""
    phases = signal_phases(light, _link_kinds(traci, tls, cross_edges), clearance_s if cross_edges else 0.0)
    Logic, Phase = traci.trafficlight.Logic, traci.trafficlight.Phase
    logic = Logic("riskltl", 0, 0, [Phase(d, st) for d, st, _ in phases])
    traci.trafficlight.setProgramLogic(tls, logic)
    traci.trafficlight.setProgram(tls, "riskltl")
    u = (light.offset_s + extra_offset_s) % light.cycle_s
    for i, (d, _, _) in enumerate(phases):
        if u < d - 1e-9:
            traci.trafficlight.setPhase(tls, i)
            traci.trafficlight.setPhaseDuration(tls, max(step_s, d - u - step_s))
            break
        u -= d
    return phases


def sumo_colour(state: str) -> str:
    """Our phase name for SUMO's signal character of one link."""
    return "green" if state in "Gg" else "yellow" if state in "yYu" else "red"
