"""One closed-loop episode of a built scenario in SUMO: :func:`run_sumo`.

This module owns the wiring of our closed loop (:class:`riskltl.worlds.closed_loop.ClosedLoop`)
with SUMO as its truth (:class:`~riskltl.worlds.sumo.world.SumoWorld`) for the planners
``riskltl``, ``classic`` and ``sumo`` (SUMO's own driver as the ego; the loop only records).
SUMO is closed at the end of the episode, also when it fails.
"""

from __future__ import annotations


from riskltl.errors import ScenarioError
from riskltl.worlds.closed_loop import run_in_world
from riskltl.worlds.highway.settings import BuiltScene
from riskltl.worlds.result import SimulationResult
from riskltl.worlds.sumo.world import SumoWorld

__all__ = ["run_sumo"]


def run_sumo(built: BuiltScene, seed: int, planner: str = "riskltl", classic_p_max: float = 0.05,
             render: bool = False, frame_every: int = 5) -> tuple[SimulationResult, SumoWorld]:
    """One closed-loop episode of ``built`` (with a ``[sumo]`` table) in SUMO seeded by ``seed``
    (``render``: keep frames every ``frame_every`` steps in the world's ``frames``)."""
    if planner not in ("riskltl", "classic", "sumo"):
        raise ScenarioError(f"run_sumo: planner must be 'riskltl', 'classic' or 'sumo', got {planner!r}")
    world = SumoWorld(built, ego_driver="sumo" if planner == "sumo" else "planner", render=render,
                      frame_every=frame_every)
    return run_in_world(built, world, seed, planner, classic_p_max), world
