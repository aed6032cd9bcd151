"""Road users: a Markov chain for planning and a continuous behaviour for simulation.

Every road user offers

* :meth:`RoadUser.chain_data` / :meth:`RoadUser.chain` — the planning Markov chain
  (transition matrix ``S × S``, initial state, labels per state, state names) as plain data
  or as a :class:`riskltl.mdp.model.MarkovChain`;
* :meth:`RoadUser.step` — advance the simulated truth by ``dt_s`` [s] with a
  :class:`numpy.random.Generator` (randomness is drawn lazily from the first generator seen,
  so a seeded generator reproduces the run);
* :meth:`RoadUser.perceive` — the chain state that the simulated truth is in now;
* :meth:`RoadUser.position` — where to draw it / check collisions (``None`` when absent);
* :meth:`RoadUser.state_poses` — a pose ``(x [m], y [m], heading [rad])`` per chain state
  (``None`` where the user cannot be hit), used by :mod:`riskltl.vehicle.risk_field`.

Built-in users and their chains (``step_s`` is the planning step [s]; default
probabilities match the mean sojourn of each state to the simulated behaviour):

* :class:`Pedestrian` — states ``waiting, cross_0 … cross_{n-1}, off``; label ``p`` on the
  crossing states. The simulated pedestrian waits a random delay (uniform in
  ``delay_range_s``) and then walks the crossing path at ``speed_mps``.
* :class:`OncomingVehicle` — states ``lane_0 … lane_{n-1}, gone`` along its lane path with
  forward probability; the simulated vehicle drives the path at a speed drawn once from
  ``N(speed_mps, speed_std_mps²)`` (clipped at 0).

The fixed-time light is :class:`riskltl.vehicle.traffic_light.TrafficLight`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from dataclasses import field as dataclass_field
from typing import Any, Sequence, cast

import numpy as np
import scipy.sparse as sp

from riskltl.errors import ModelError
from riskltl.vehicle.semantic_map import _check_atom

__all__ = ["ChainData", "ConditionedChainData", "RoadUser", "Pedestrian", "OncomingVehicle", "Polyline", "rebuild_as"]

Pose = tuple[float, float, float]


def _positive(what: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{what} must be a number, got {value!r}") from exc
    if not math.isfinite(v) or v <= 0:
        raise ModelError(f"{what} must be a finite number > 0, got {value!r}")
    return v


def _probability(what: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{what} must be a probability, got {value!r}") from exc
    if not (0.0 <= v <= 1.0):
        raise ModelError(f"{what} must be a probability in [0, 1], got {value!r}")
    return v


@dataclass(frozen=True, eq=False)
class ChainData:
    """Planning Markov chain of a road user, as plain data.

    Attributes
    ----------
    transitions
        Row-stochastic ``(S, S)`` :class:`scipy.sparse.csr_array`.
    initial
        Initial state index (the state perceived at simulation time 0).
    labels
        One frozenset of atoms per state.
    state_names
        One name per state.
    name
        The road user's name.
    """

    transitions: sp.csr_array
    initial: int
    labels: tuple[frozenset[str], ...]
    state_names: tuple[str, ...]
    name: str

    @property
    def num_states(self) -> int:
        """Number of chain states."""
        return int(self.transitions.shape[0])

    def to_markov_chain(self) -> Any:
        """The same chain as a :class:`riskltl.mdp.model.MarkovChain`."""
        from riskltl.mdp.model import MarkovChain

        return MarkovChain(
            self.transitions, initial=self.initial, labels=self.labels, state_names=self.state_names, name=self.name
        )


@dataclass(frozen=True, eq=False)
class ConditionedChainData(ChainData):
    """A planning chain whose kernel depends on the ego's region (SPEC §7), as plain data.

    :attr:`transitions` is region 0's kernel (what a reader that ignores the conditioning sees);
    :meth:`to_markov_chain` gives the :class:`~riskltl.mdp.conditioned.ConditionedChain`, which
    :func:`riskltl.mdp.model.compose` composes exactly.

    Attributes
    ----------
    transitions_by_region
        ``R`` row-stochastic ``(S, S)`` :class:`scipy.sparse.csr_array`.
    region_of_ego_state
        ``ρ``: the region index of every ego state (``int64``, length = the ego MDP's states).
    region_names
        One name per region.
    """

    transitions_by_region: tuple[sp.csr_array, ...] = ()
    region_of_ego_state: np.ndarray = dataclass_field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    region_names: tuple[str, ...] = ()

    def to_markov_chain(self) -> Any:
        """The chain as a :class:`riskltl.mdp.conditioned.ConditionedChain`."""
        from riskltl.mdp.conditioned import ConditionedChain

        return ConditionedChain(list(self.transitions_by_region), self.region_of_ego_state, initial=self.initial,
                                labels=self.labels, state_names=self.state_names, name=self.name,
                                region_names=self.region_names or None)


def _chain(rows: list[dict[int, float]], initial: int, labels: list[frozenset[str]], names: list[str], name: str) -> ChainData:
    n = len(rows)
    r, c, v = [], [], []
    for i, row in enumerate(rows):
        for j, p in row.items():
            if p > 0:
                r.append(i)
                c.append(j)
                v.append(p)
    T = sp.csr_array(sp.coo_array((v, (r, c)), shape=(n, n)))
    T.sum_duplicates()
    return ChainData(T, int(initial), tuple(labels), tuple(names), name)


class Polyline:
    """A path through waypoints [m], parametrised by arc length ``s`` [m].

    >>> p = Polyline([(0, 0), (3, 0), (3, 4)])
    >>> p.length_m, p.pose_at(5.0)
    (7.0, (3.0, 2.0, 1.5707963267948966))
    """

    def __init__(self, points: Sequence[Sequence[float]], what: str = "Polyline") -> None:
        try:
            pts = np.asarray(points, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"{what}: path must be a sequence of (x, y) points") from exc
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise ModelError(f"{what}: path needs at least 2 (x, y) points, got shape {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ModelError(f"{what}: path points must be finite")
        seg = np.hypot(*np.diff(pts, axis=0).T)
        if np.any(seg <= 0):
            raise ModelError(f"{what}: consecutive path points must differ; segment {int(np.argmin(seg))} has length 0")
        self.points = pts
        self._cum = np.concatenate([[0.0], np.cumsum(seg)])

    @property
    def length_m(self) -> float:
        """Total length [m]."""
        return float(self._cum[-1])

    def pose_at(self, s_m: float) -> Pose:
        """``(x, y, heading)`` at arc length ``s_m``, clamped to ``[0, length]``."""
        s = min(max(float(s_m), 0.0), self.length_m)
        k = int(min(np.searchsorted(self._cum, s, side="right") - 1, len(self.points) - 2))
        a, b = self.points[k], self.points[k + 1]
        t = (s - self._cum[k]) / (self._cum[k + 1] - self._cum[k])
        p = a + t * (b - a)
        return (float(p[0]), float(p[1]), float(math.atan2(b[1] - a[1], b[0] - a[0])))


class RoadUser(ABC):
    """Common interface of the road users (see the module docstring).

    Parameters
    ----------
    name
        Name of the user and of its chain.
    step_s
        Planning step [s] the chain's probabilities refer to.
    """

    def __init__(self, name: str, step_s: float) -> None:
        if not isinstance(name, str) or not name:
            raise ModelError(f"{type(self).__name__}: name must be a non-empty string, got {name!r}")
        self.name = name
        self.step_s = _positive(f"{type(self).__name__} {name!r}: step_s", step_s)
        self.time_s = 0.0

    def _what(self) -> str:
        return f"{type(self).__name__} {self.name!r}"

    @abstractmethod
    def chain_data(self) -> ChainData:
        """The planning chain as plain data."""

    def chain(self) -> Any:
        """The planning chain as a :class:`riskltl.mdp.model.MarkovChain`."""
        return self.chain_data().to_markov_chain()

    @abstractmethod
    def perceive(self, sim_state: Any = None) -> int:
        """Index of the chain state the simulated truth is in now.

        ``sim_state`` is accepted for users whose perception depends on the scene; the
        built-in users perceive their own simulated truth and ignore it.
        """

    def step(self, rng: np.random.Generator, dt_s: float) -> None:
        """Advance the simulated truth by ``dt_s`` [s]."""
        dt = _positive(f"{self._what()}: dt_s", dt_s)
        self._draw(rng)
        self.time_s += dt

    def _draw(self, rng: np.random.Generator) -> None:
        """Draw the run's random quantities on first use (override where needed)."""

    def reset(self) -> None:
        """Back to simulation time 0; random quantities are drawn again on the next step."""
        self.time_s = 0.0

    @abstractmethod
    def position(self) -> tuple[float, float] | None:
        """Current position ``(x, y)`` [m], or ``None`` when not in the scene."""

    def state_poses(self) -> list[Pose | None]:
        """Pose per chain state for collision weights; ``None`` = cannot be hit there."""
        return [None] * self.chain_data().num_states

    def observed_labels(self, state: int, data: ChainData) -> frozenset[str]:
        """The atoms the world shows while the user is in chain state ``state`` of ``data``: what
        the closed loop's monitors read. By default the chain's labels; a user whose chain is
        deliberately more cautious than the truth (a light's margin) reports the truth."""
        return data.labels[state]


# ------------------------------------------------------------- pedestrian
class _PathUser(RoadUser):
    """A user moving along a polyline; the chain has one state per path segment."""

    def __init__(self, name: str, path: Sequence[Sequence[float]], speed_mps: float, step_s: float, n_positions: int | None) -> None:
        super().__init__(name, step_s)
        w = self._what()
        self.path = Polyline(path, what=w)
        self.speed_mps = _positive(f"{w}: speed_mps", speed_mps)
        if n_positions is None:
            n_positions = max(1, math.ceil(self.path.length_m / (self.speed_mps * self.step_s) - 1e-9))
        if isinstance(n_positions, bool) or not isinstance(n_positions, (int, np.integer)) or n_positions < 1:
            raise ModelError(f"{w}: n_positions must be a positive integer, got {n_positions!r}")
        self.n_positions = int(n_positions)

    @property
    def segment_m(self) -> float:
        """Path length covered by one chain position [m]."""
        return self.path.length_m / self.n_positions

    def _default_forward(self, p: float | None) -> float:
        if p is None:
            return min(1.0, self.speed_mps * self.step_s / self.segment_m)
        return _probability(f"{self._what()}: p_forward", p)

    def _segment_index(self, s_m: float) -> int:
        return min(self.n_positions - 1, int(s_m // self.segment_m))

    def _segment_poses(self) -> list[Pose]:
        return [self.path.pose_at((i + 0.5) * self.segment_m) for i in range(self.n_positions)]


class Pedestrian(_PathUser):
    """A pedestrian crossing along ``path`` (the crosswalk, curb to curb).

    Parameters
    ----------
    name
        Name.
    path
        Crossing path waypoints [m]; all of it counts as "on the crosswalk".
    speed_mps
        Walking speed [m/s].
    delay_range_s
        The start delay [s] is uniform in this closed range (drawn at the first step).
    step_s
        Planning step [s].
    n_positions
        Crossing states; default ``ceil(length / (speed_mps * step_s))``.
    p_start
        Per-step probability of leaving ``waiting``; default ``min(1, step_s / mean delay)``
        (1 if the mean delay is below one step).
    p_forward
        Per-step probability of advancing one crossing state; default
        ``min(1, speed_mps * step_s / segment length)``.
    label
        Atom true while on the crosswalk (default ``p``).
    delay_s
        Fixes the start delay [s] instead of drawing it.

    Examples
    --------
    >>> ped = Pedestrian("ped", [(10, 0), (10, 6)], speed_mps=1.5, delay_range_s=(2.5, 2.5), step_s=1.0)
    >>> ped.chain_data().state_names
    ('waiting', 'cross_0', 'cross_1', 'cross_2', 'cross_3', 'off')
    >>> rng = np.random.default_rng(0)
    >>> seen = []
    >>> for _ in range(8):
    ...     ped.step(rng, 1.0)
    ...     seen.append(ped.perceive())
    >>> seen
    [0, 0, 1, 2, 3, 4, 5, 5]
    """

    def __init__(
        self,
        name: str,
        path: Sequence[Sequence[float]],
        speed_mps: float = 1.4,
        delay_range_s: tuple[float, float] = (0.0, 5.0),
        step_s: float = 1.0,
        n_positions: int | None = None,
        p_start: float | None = None,
        p_forward: float | None = None,
        label: str = "p",
        delay_s: float | None = None,
    ) -> None:
        super().__init__(name, path, speed_mps, step_s, n_positions)
        w = self._what()
        try:
            d0, d1 = (float(d) for d in delay_range_s)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"{w}: delay_range_s must be a pair (min, max) [s], got {delay_range_s!r}") from exc
        if not (math.isfinite(d0) and math.isfinite(d1) and 0 <= d0 <= d1):
            raise ModelError(f"{w}: delay_range_s must satisfy 0 <= min <= max, got {delay_range_s!r}")
        self.delay_range_s = (d0, d1)
        self.label = _check_atom(w, label)
        mean_delay = 0.5 * (d0 + d1)
        self.p_start = (
            min(1.0, self.step_s / mean_delay) if mean_delay > 0 else 1.0
        ) if p_start is None else _probability(f"{w}: p_start", p_start)
        self.p_forward = self._default_forward(p_forward)
        if delay_s is not None and not (math.isfinite(float(delay_s)) and float(delay_s) >= 0):
            raise ModelError(f"{w}: delay_s must be a finite number >= 0, got {delay_s!r}")
        self._fixed_delay = None if delay_s is None else float(delay_s)
        self.delay_s: float | None = self._fixed_delay

    def _draw(self, rng: np.random.Generator) -> None:
        if self.delay_s is None:
            d0, d1 = self.delay_range_s
            self.delay_s = float(rng.uniform(d0, d1)) if d1 > d0 else d0

    def reset(self) -> None:
        super().reset()
        self.delay_s = self._fixed_delay

    def walked_m(self) -> float:
        """Distance walked along the path so far [m]."""
        if self.delay_s is None:
            return 0.0
        return min(self.path.length_m, max(0.0, self.speed_mps * (self.time_s - self.delay_s)))

    def chain_data(self) -> ChainData:
        n = self.n_positions
        names = ["waiting"] + [f"cross_{i}" for i in range(n)] + ["off"]
        off = n + 1
        ps, pf = self.p_start, self.p_forward
        rows: list[dict[int, float]] = [{0: 1 - ps, 1: ps}]
        for i in range(1, n + 1):
            rows.append({i: 1 - pf, i + 1: pf})
        rows.append({off: 1.0})
        labels = [frozenset()] + [frozenset({self.label})] * n + [frozenset()]
        return _chain(rows, 0, labels, names, self.name)

    def perceive(self, sim_state: Any = None) -> int:
        s = self.walked_m()
        if s <= 0:
            return 0
        if s >= self.path.length_m - 1e-12:
            return self.n_positions + 1
        return 1 + self._segment_index(s)

    def position(self) -> tuple[float, float] | None:
        x, y, _ = self.path.pose_at(self.walked_m())
        return (x, y)

    def heading(self) -> float:
        """Walking direction [rad] at the current position."""
        return self.path.pose_at(self.walked_m())[2]

    def state_poses(self) -> list[Pose | None]:
        """``waiting`` and ``off`` are on the sidewalks: ``None``; crossing states at their segment centres."""
        return [None] + list(self._segment_poses()) + [None]


# -------------------------------------------------------- oncoming vehicle
class OncomingVehicle(_PathUser):
    """A vehicle driving along its lane ``path``.

    Parameters
    ----------
    name
        Name.
    path
        Lane centre-line waypoints [m], in driving direction.
    speed_mps
        Nominal speed [m/s].
    speed_std_mps
        Standard deviation of the run's speed [m/s] (drawn once at the first step).
    step_s
        Planning step [s].
    n_positions
        Lane states; default ``ceil(length / (speed_mps * step_s))``.
    p_forward
        Per-step probability of advancing one lane state; default
        ``min(1, speed_mps * step_s / segment length)``.
    label
        Optional atom true while on the lane (default none: collisions are weighted through
        :func:`riskltl.vehicle.risk_field.collision_weights`).
    speed_run_mps
        Fixes the run's speed [m/s] instead of drawing it.
    p_arrive
        Chain only: per-step probability that, once ``gone``, another vehicle appears at the
        start of the path (default 0: ``gone`` is absorbing). A model of a stream of traffic;
        the simulated truth is still one vehicle.

    Examples
    --------
    >>> car = OncomingVehicle("car", [(50, 7), (0, 7)], speed_mps=10, speed_run_mps=10)
    >>> car.chain_data().num_states
    6
    >>> car.step(np.random.default_rng(1), 2.5)
    >>> car.position(), car.perceive()
    ((25.0, 7.0), 2)
    """

    def __init__(
        self,
        name: str,
        path: Sequence[Sequence[float]],
        speed_mps: float = 8.0,
        speed_std_mps: float = 1.0,
        step_s: float = 1.0,
        n_positions: int | None = None,
        p_forward: float | None = None,
        label: str | None = None,
        speed_run_mps: float | None = None,
        p_arrive: float = 0.0,
    ) -> None:
        super().__init__(name, path, speed_mps, step_s, n_positions)
        w = self._what()
        self.p_arrive = _probability(f"{w}: p_arrive", p_arrive)
        try:
            self.speed_std_mps = float(speed_std_mps)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"{w}: speed_std_mps must be a number, got {speed_std_mps!r}") from exc
        if not math.isfinite(self.speed_std_mps) or self.speed_std_mps < 0:
            raise ModelError(f"{w}: speed_std_mps must be a finite number >= 0, got {speed_std_mps!r}")
        self.p_forward = self._default_forward(p_forward)
        self.label = None if label is None else _check_atom(w, label)
        if speed_run_mps is not None and not (math.isfinite(float(speed_run_mps)) and float(speed_run_mps) >= 0):
            raise ModelError(f"{w}: speed_run_mps must be a finite number >= 0, got {speed_run_mps!r}")
        self._fixed_speed = None if speed_run_mps is None else float(speed_run_mps)
        self.speed_run_mps: float | None = self._fixed_speed
        self._driven_m = 0.0

    def _draw(self, rng: np.random.Generator) -> None:
        if self.speed_run_mps is None:
            self.speed_run_mps = max(0.0, float(self.speed_mps + self.speed_std_mps * rng.standard_normal()))

    def step(self, rng: np.random.Generator, dt_s: float) -> None:
        super().step(rng, dt_s)
        speed = cast(float, self.speed_run_mps)  # drawn by super().step
        self._driven_m = min(self.path.length_m, self._driven_m + speed * float(dt_s))

    def reset(self) -> None:
        super().reset()
        self.speed_run_mps = self._fixed_speed
        self._driven_m = 0.0

    @property
    def driven_m(self) -> float:
        """Distance driven along the lane [m]."""
        return self._driven_m

    def gone(self) -> bool:
        """Whether the vehicle has left the end of its lane path."""
        return self._driven_m >= self.path.length_m - 1e-12

    def chain_data(self) -> ChainData:
        n = self.n_positions
        names = [f"lane_{i}" for i in range(n)] + ["gone"]
        pf = self.p_forward
        rows: list[dict[int, float]] = [{i: 1 - pf, i + 1: pf} for i in range(n)]
        rows.append({n: 1.0} if self.p_arrive == 0 else {n: 1 - self.p_arrive, 0: self.p_arrive})
        on = frozenset() if self.label is None else frozenset({self.label})
        labels = [on] * n + [frozenset()]
        return _chain(rows, 0, labels, names, self.name)

    def perceive(self, sim_state: Any = None) -> int:
        if self.gone():
            return self.n_positions
        return self._segment_index(self._driven_m)

    def position(self) -> tuple[float, float] | None:
        if self.gone():
            return None
        x, y, _ = self.path.pose_at(self._driven_m)
        return (x, y)

    def heading(self) -> float:
        """Driving direction [rad] at the current position."""
        return self.path.pose_at(self._driven_m)[2]

    def state_poses(self) -> list[Pose | None]:
        return list(self._segment_poses()) + [None]


def rebuild_as(user: Pedestrian | OncomingVehicle, cls: type) -> Any:
    """``user`` rebuilt as ``cls`` (a world's proxy subclass) with the same path, timing and chain.

    An external world replaces the scenario's modelled pedestrians and vehicles by proxies whose
    truth it supplies; the planner's model of them (their chains) must stay the scenario's.

    >>> p = Pedestrian("p", [(0, 0), (0, 4)], step_s=0.5)
    >>> class Proxy(Pedestrian):
    ...     pass
    >>> q = rebuild_as(p, Proxy)
    >>> type(q).__name__, q.chain().num_states == p.chain().num_states
    ('Proxy', True)
    """
    points = user.path.points.tolist()
    if isinstance(user, Pedestrian):
        return cls(user.name, points, speed_mps=user.speed_mps, delay_range_s=user.delay_range_s,
                   step_s=user.step_s, n_positions=user.n_positions, p_start=user.p_start,
                   p_forward=user.p_forward, label=user.label)
    if isinstance(user, OncomingVehicle):
        return cls(user.name, points, speed_mps=user.speed_mps, speed_std_mps=user.speed_std_mps,
                   step_s=user.step_s, n_positions=user.n_positions, p_forward=user.p_forward, label=user.label,
                   p_arrive=user.p_arrive)
    raise ModelError(f"rebuild_as: expected a Pedestrian or OncomingVehicle, got {type(user).__name__}")

