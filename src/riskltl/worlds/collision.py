"""Collisions with road users: their shapes now (:func:`user_shape`) and rules graded by the
collision weights (:func:`collision_rule`).

This module owns how the closed loop sees a road user as a body (a disc or a polygon, from the
:class:`~riskltl.worlds.config.Footprint`) and how a safety rule charges a near miss with one
road user (SPEC §3).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from riskltl.errors import ScenarioError
from riskltl.mdp.product import Rule
from riskltl.vehicle.abstraction import GridAbstraction
from riskltl.vehicle.road_user import OncomingVehicle, Pedestrian, RoadUser
from riskltl.vehicle.traffic_light import TrafficLight
from riskltl.worlds.config import Footprint
from riskltl.worlds.geometry import rectangle

__all__ = ["user_shape", "collision_rule"]


def user_shape(user: RoadUser, fp: Footprint, hittable: bool = True) -> tuple[str, Any] | None:
    """``("disc", (centre, r))`` or ``("poly", corners)`` of a road user now, or None.

    ``hittable`` is False in chain states whose pose is ``None`` (``RoadUser.state_poses``:
    a pedestrian waiting or done on the sidewalk, a vehicle gone); lights are never hit.
    """
    if isinstance(user, TrafficLight) or not hittable:
        return None
    pos = user.position()
    if pos is None:
        return None
    c = np.asarray(pos, dtype=float)
    if isinstance(user, Pedestrian):
        return "disc", (c, fp.pedestrian_radius_m)
    if isinstance(user, OncomingVehicle):
        half = fp.vehicle_length_m / 2
        return "poly", rectangle(c[0], c[1], user.heading(), half, half, fp.vehicle_width_m)
    return "disc", (c, fp.other_radius_m)


def collision_rule(
    grid: GridAbstraction,
    users: Sequence[RoadUser],
    user: RoadUser | str | int,
    severity: float,
    *,
    formula: str = "G true",
    name: str | None = None,
    **weights_kwargs: Any,
) -> Rule:
    """A rule whose cost is graded by the collision weights with one road user (SPEC §3).

    The weights ``w[ego_cell, user_state]`` come from
    :func:`riskltl.vehicle.risk_field.collision_weights` (``weights_kwargs`` are passed on) and are
    broadcast over the composed state of ``compose(ego, *[u.chain() for u in users])``.

    Parameters
    ----------
    grid
        The ego's abstraction.
    users
        All road users, in the order the closed loop composes them.
    user
        The user (object, name or index in ``users``).
    severity
        Cost of a hit [cost units]; a near miss costs ``severity · w``.
    formula
        The rule's safety formula; the default ``"G true"`` is never violated, so the cost is
        the graded field alone. Use e.g. ``"G(p -> !c)"`` to charge the full severity on a
        violation and the graded amount elsewhere.
    name
        Name in tables (default ``"collision <user>"``).
    """
    from riskltl.vehicle.risk_field import collision_weights

    users = list(users)
    if isinstance(user, (int, np.integer)) and not isinstance(user, bool):
        j = int(user)
        if not 0 <= j < len(users):
            raise ScenarioError(f"collision_rule: user index {j} outside [0, {len(users) - 1}]")
    else:
        matches = [i for i, u in enumerate(users) if u is user or u.name == user]
        if not matches:
            raise ScenarioError(f"collision_rule: road user {user!r} is not among {[u.name for u in users]}")
        j = matches[0]
    W = np.asarray(collision_weights(grid, users[j].state_poses(), **weights_kwargs), dtype=float)

    def weights(ego: np.ndarray, *env: np.ndarray) -> np.ndarray:
        return W[ego, env[j]]

    return Rule(formula, severity, name=name or f"collision {users[j].name}", field=weights)
