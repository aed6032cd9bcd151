"""The collision label ``v`` of the composed state: the ego's cell meets another vehicle's body.

A hit is not a property of the ego alone or of the other vehicle alone, so it cannot be a label
of one component. :class:`OccupyingVehicle` is an
:class:`~riskltl.vehicle.road_user.OncomingVehicle` whose planning chain carries the atom
``collision_label`` as an *ego label* (:meth:`riskltl.mdp.model.MarkovChain.ego_labels`): it holds in a
composed state ``(s_v, …, k, …)`` iff the ego's cell ``s_v`` lies in the vehicle's
**occupancy** in lane state ``k``, so a rule ``G !v`` is an ordinary safety rule over the
composed labels (the paper's ``□(¬n ∧ ¬v)``).

Occupancy of lane state ``k`` (the vehicle somewhere on the ``k``-th stretch of its path,
``[k·d, (k+1)·d)`` with ``d`` the stretch length): the cells whose centre lies within the
vehicle's body (``length_m × width_m``, centred on the path) anywhere on that stretch, grown by
``margin_m`` on every side (default half the ego's width: the ego's body then surely meets the
vehicle's, whatever its heading). The stretch is sampled every ``sample_m``.

Examples
--------
>>> from riskltl.vehicle.abstraction import GridAbstraction
>>> g = GridAbstraction(-4, 4, -8, 8, 2.0)
>>> car = OccupyingVehicle("car", [(-1, 8), (-1, -8)], grid=g, collision_label="v", speed_mps=4, speed_run_mps=4,
...                        n_positions=4, margin_m=0.5)
>>> T = car.occupancy()
>>> T.shape, bool(T[g.cell_of(-1, 7), 0]), bool(T[g.cell_of(3, 7), 0]), bool(T[:, 4].any())
((32, 5), True, False, False)
>>> from riskltl.mdp.model import MDP, compose
>>> import numpy as np
>>> ego = MDP.from_tensor(np.eye(g.num_cells)[:, None, :])
>>> world = compose(ego, car.chain())
>>> sorted(world.state_label(world.index(g.cell_of(-1, 7), 0))), sorted(world.state_label(world.index(g.cell_of(-1, 7), 3)))
(['v'], [])
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import numpy as np

from riskltl.errors import ModelError
from riskltl.mdp.model import MarkovChain
from riskltl.vehicle.road_user import ChainData, OncomingVehicle
from riskltl.vehicle.semantic_map import _check_atom

__all__ = ["OccupyingVehicle", "OccupancyChain", "occupancy_table"]


class OccupancyChain(MarkovChain):
    """A :class:`~riskltl.mdp.model.MarkovChain` with ego labels (see :meth:`with_ego_labels`)."""

    @classmethod
    def with_ego_labels(cls, chain: MarkovChain, ego_labels: dict[str, np.ndarray]) -> "OccupancyChain":
        """The same chain, carrying ``ego_labels`` (atom → boolean ``(S_ego, S)`` table)."""
        out = cls(chain.transitions, initial=chain.initial, labels=chain.labels, state_names=chain.state_names,
                  name=chain.name)
        object.__setattr__(out, "_ego_labels", {a: np.asarray(t, dtype=bool).copy() for a, t in ego_labels.items()})
        return out

    def ego_labels(self) -> dict[str, np.ndarray]:
        return dict(getattr(self, "_ego_labels", {}))


@dataclasses.dataclass(frozen=True, eq=False)
class _OccupancyChainData(ChainData):
    ego_label_tables: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)

    def to_markov_chain(self) -> Any:
        return OccupancyChain.with_ego_labels(super().to_markov_chain(), self.ego_label_tables)


def occupancy_table(grid: Any, user: OncomingVehicle, length_m: float, width_m: float, margin_m: float,
                    sample_m: float = 0.25) -> np.ndarray:
    """Boolean ``(num_cells, n_positions + 1)``: cell centre within the body swept over lane state ``k``, grown by ``margin_m``.

    The last column (``gone``) is all False.
    """
    for what, v in (("length_m", length_m), ("width_m", width_m)):
        if not (np.isfinite(v) and v > 0):
            raise ModelError(f"occupancy_table: {what} must be a finite number > 0 [m], got {v!r}")
    if not (np.isfinite(margin_m) and margin_m >= 0) or not (np.isfinite(sample_m) and sample_m > 0):
        raise ModelError(f"occupancy_table: margin_m must be >= 0 and sample_m > 0 [m], got {margin_m!r}, {sample_m!r}")
    c = grid.centres()
    n = user.n_positions
    d = user.segment_m
    out = np.zeros((grid.num_cells, n + 1), dtype=bool)
    half_l, half_w = length_m / 2 + margin_m, width_m / 2 + margin_m
    for k in range(n):
        for s in np.linspace(k * d, (k + 1) * d, max(2, int(np.ceil(d / sample_m)) + 1)):
            x, y, h = user.path.pose_at(float(min(s, user.path.length_m)))
            dx, dy = c[:, 0] - x, c[:, 1] - y
            along = dx * np.cos(h) + dy * np.sin(h)
            across = -dx * np.sin(h) + dy * np.cos(h)
            out[:, k] |= (np.abs(along) <= half_l) & (np.abs(across) <= half_w)
    return out


class OccupyingVehicle(OncomingVehicle):
    """An :class:`~riskltl.vehicle.road_user.OncomingVehicle` whose chain carries the collision atom.

    Parameters
    ----------
    name, path
        As for :class:`~riskltl.vehicle.road_user.OncomingVehicle`.
    collision_label
        The collision atom: an ego label of the chain (:meth:`~riskltl.mdp.model.MarkovChain.ego_labels`),
        not a label of the lane states (those keep ``label``).
    grid
        The ego's :class:`~riskltl.vehicle.abstraction.GridAbstraction`.
    length_m, width_m
        The vehicle's body [m].
    margin_m
        Growth of the body on every side [m] (default 0.9, half an ego 1.8 m wide).
    **kwargs
        The other arguments of :class:`~riskltl.vehicle.road_user.OncomingVehicle`.
    """

    def __init__(self, name: str, path: Sequence[Sequence[float]], *, grid: Any, collision_label: str,
                 length_m: float = 4.5, width_m: float = 1.8, margin_m: float = 0.9, **kwargs: Any) -> None:
        super().__init__(name, path, **kwargs)
        self.collision_label = _check_atom(f"OccupyingVehicle {name!r}", collision_label)
        self._occupancy = occupancy_table(grid, self, float(length_m), float(width_m), float(margin_m))

    def occupancy(self) -> np.ndarray:
        """The boolean ``(num_cells, num_chain_states)`` table of :func:`occupancy_table`."""
        return self._occupancy.copy()

    def chain_data(self) -> ChainData:
        base = super().chain_data()
        return _OccupancyChainData(base.transitions, base.initial, base.labels, base.state_names, base.name,
                                   ego_label_tables={self.collision_label: self._occupancy})
