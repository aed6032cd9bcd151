"""Grid abstraction of planar positions into the ego MDP (SPEC §5).

The rectangle ``[x_min, x_max] × [y_min, y_max]`` [m] is cut into square cells of side
``cell_size_m``. Cell ``(ix, iy)`` (column ``ix`` along x, row ``iy`` along y, both from the
lower-left corner) has the flat index ``iy * nx + ix``; its centre is the MDP state's
position. Actions are *moves*: named integer offsets ``(dx, dy)`` in cells, by default the 8
neighbours and ``stay``.

A move's effect is described by its **outcomes**: a distribution over landing offsets
relative to the start cell, the same for every cell (the dynamics are translation invariant).
Two sources are provided:

* :func:`expert_outcomes` — the paper's expert probabilities: the intended target with
  probability ``p_intended``, the start cell with ``p_stay``, the rest split equally over the
  *adjacent moves* (those whose direction is angularly closest to the intended one, e.g.
  ``ne`` and ``se`` for ``e``). ``stay`` stays with probability 1.
* :func:`bicycle_outcomes` — computed from the bicycle model with its disturbance: per move,
  ``n_samples`` starts drawn uniformly in a cell (heading along the move, speed the move's
  nominal speed, both with small Gaussian spread) are driven by a feedback tracker
  (:class:`PointTracker`, pure pursuit + speed feedback) towards the target cell's centre for
  one abstraction step ``step_s``; the landing cells are histogrammed. Seeded, reproducible.

Landings off the map or in a blocked (non-drivable) cell never lose probability; the policy
``off_map`` decides:

* ``"block"`` — a move whose *intended* target is off the map or blocked is unavailable in that
  cell (all-zero row); the slip mass of an available move that would land off the map or in a
  blocked cell stays in the start cell;
* ``"stay"`` — every move is available; all mass that would land off the map or blocked stays
  in the start cell.

Blocked cells themselves keep a self-loop under every move (they are normally unreachable).
Every row of the result sums to 1 or is all-zero.

**No jumps.** A move that spans several cells lands without visiting the cells in between, so a
landing-only abstraction cannot charge what it passes over. ``no_jump`` names cell masks (e.g.
the cells of a construction zone): a move whose straight path from the start cell's centre to
its intended target's centre crosses a cell of a mask, while neither its start nor its target
belongs to that mask, is unavailable there (its slips are not checked: they land where they
land and are charged there).

Examples
--------
>>> g = GridAbstraction(0.0, 4.0, 0.0, 2.0, cell_size_m=1.0)
>>> g.shape, g.num_cells, g.index(3, 1), g.cell_xy(7), g.centre(7)
((4, 2), 8, 7, (3, 1), (3.5, 1.5))
>>> T = g.transitions(expert_outcomes(g.moves, p_intended=0.8, p_stay=0.1))
>>> T.shape
(72, 8)
>>> row = T[g.index(0, 0) * g.num_moves + g.move_index("e")].toarray().ravel()
>>> {int(c): round(float(p), 3) for c, p in enumerate(row) if p}
{0: 0.15, 1: 0.8, 5: 0.05}
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np
import scipy.sparse as sp

from riskltl.vehicle.bicycle import Bicycle, BicycleParams, wrap_angle
from riskltl.errors import ModelError

__all__ = [
    "DEFAULT_MOVES",
    "GridAbstraction",
    "Outcomes",
    "expert_outcomes",
    "bicycle_outcomes",
    "PointTracker",
]

#: The 8 neighbours and stay, as offsets ``(dx, dy)`` in cells.
DEFAULT_MOVES: dict[str, tuple[int, int]] = {
    "stay": (0, 0),
    "e": (1, 0),
    "ne": (1, 1),
    "n": (0, 1),
    "nw": (-1, 1),
    "w": (-1, 0),
    "sw": (-1, -1),
    "s": (0, -1),
    "se": (1, -1),
}

#: Per move name, a distribution over landing offsets ``(dx, dy)`` [cells].
Outcomes = Mapping[str, Mapping[tuple[int, int], float]]

_OFF_MAP_POLICIES = ("block", "stay")
_TOL = 1e-9


def _number(what: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{what} must be a number, got {value!r}") from exc
    if not np.isfinite(v):
        raise ModelError(f"{what} must be finite, got {value!r}")
    return v


def _check_moves(moves: Mapping[str, Sequence[int]] | None) -> dict[str, tuple[int, int]]:
    if moves is None:
        return dict(DEFAULT_MOVES)
    if not isinstance(moves, Mapping) or not moves:
        raise ModelError(f"GridAbstraction: moves must be a non-empty mapping name -> (dx, dy), got {moves!r}")
    out: dict[str, tuple[int, int]] = {}
    seen: dict[tuple[int, int], str] = {}
    for name, off in moves.items():
        if not isinstance(name, str) or not name:
            raise ModelError(f"GridAbstraction: move names must be non-empty strings, got {name!r}")
        try:
            dx, dy = off
            if int(dx) != dx or int(dy) != dy:
                raise ValueError
        except (TypeError, ValueError) as exc:
            raise ModelError(f"GridAbstraction: move {name!r} must be an integer pair (dx, dy), got {off!r}") from exc
        key = (int(dx), int(dy))
        if key in seen:
            raise ModelError(f"GridAbstraction: moves {seen[key]!r} and {name!r} have the same offset {key}")
        seen[key] = name
        out[name] = key
    return out


class GridAbstraction:
    """A rectangular grid of square cells with a move set and an off-map policy.

    Parameters
    ----------
    x_min_m, x_max_m, y_min_m, y_max_m
        The region [m]; each extent must be a whole number of cells.
    cell_size_m
        Side of a cell [m].
    moves
        Mapping move name → offset ``(dx, dy)`` [cells]; default :data:`DEFAULT_MOVES`.
    blocked
        Non-drivable cells: a boolean mask of length ``num_cells`` or an iterable of indices.
    off_map
        ``"block"`` or ``"stay"`` (see the module docstring).
    no_jump
        Boolean masks of length ``num_cells`` whose cells a move may not pass over (see the
        module docstring); default none.

    Examples
    --------
    >>> g = GridAbstraction(0, 3, 0, 1, 1.0, blocked=[2], off_map="block")
    >>> g.cell_of(2.2, 0.5), g.cell_of(-0.1, 0.5), bool(g.blocked[2])
    (2, -1, True)
    """

    def __init__(
        self,
        x_min_m: float,
        x_max_m: float,
        y_min_m: float,
        y_max_m: float,
        cell_size_m: float,
        moves: Mapping[str, Sequence[int]] | None = None,
        blocked: Iterable[int] | np.ndarray | None = None,
        off_map: str = "block",
        no_jump: Iterable[np.ndarray] | None = None,
    ) -> None:
        x0 = _number("GridAbstraction: x_min_m", x_min_m)
        x1 = _number("GridAbstraction: x_max_m", x_max_m)
        y0 = _number("GridAbstraction: y_min_m", y_min_m)
        y1 = _number("GridAbstraction: y_max_m", y_max_m)
        h = _number("GridAbstraction: cell_size_m", cell_size_m)
        if h <= 0:
            raise ModelError(f"GridAbstraction: cell_size_m must be > 0 [m], got {cell_size_m!r}")
        if not (x0 < x1 and y0 < y1):
            raise ModelError(
                f"GridAbstraction: expected x_min_m < x_max_m and y_min_m < y_max_m, got "
                f"x [{x0}, {x1}], y [{y0}, {y1}]"
            )
        counts = []
        for axis, lo, hi in (("x", x0, x1), ("y", y0, y1)):
            n = (hi - lo) / h
            if abs(n - round(n)) > 1e-9 * max(1.0, n):
                raise ModelError(
                    f"GridAbstraction: the {axis} extent {hi - lo} m is not a whole number of cells of "
                    f"{h} m (got {n:.6g} cells)"
                )
            counts.append(int(round(n)))
        if off_map not in _OFF_MAP_POLICIES:
            raise ModelError(f"GridAbstraction: off_map must be one of {_OFF_MAP_POLICIES}, got {off_map!r}")
        self.x_min_m, self.x_max_m, self.y_min_m, self.y_max_m = x0, x1, y0, y1
        self.cell_size_m = h
        self.nx, self.ny = counts
        self.off_map = off_map
        self.moves = _check_moves(moves)
        self.blocked = self._blocked_mask(blocked)
        self.no_jump = tuple(self._jump_mask(m) for m in (no_jump or ()))

    # ------------------------------------------------------------ geometry
    def _jump_mask(self, mask: Any) -> np.ndarray:
        arr = np.asarray(mask)
        if arr.dtype != bool or arr.shape != (self.num_cells,):
            raise ModelError(f"GridAbstraction: a no_jump mask must be a boolean array of shape ({self.num_cells},), "
                             f"got dtype {arr.dtype} and shape {arr.shape}")
        return arr.copy()

    def jumps(self, offset: Sequence[int]) -> np.ndarray:
        """Cells from which a move by ``offset`` passes over a :attr:`no_jump` cell (see the module docstring).

        The straight path between the two centres is sampled every quarter cell; a sampled cell
        in a mask counts unless the start or the target cell is in the same mask.
        """
        out = np.zeros(self.num_cells, dtype=bool)
        dx, dy = int(offset[0]), int(offset[1])
        if not self.no_jump or max(abs(dx), abs(dy)) < 1:
            return out
        cells = np.arange(self.num_cells)
        target = self.neighbour(cells, (dx, dy))
        ok = target >= 0
        src, tgt = cells[ok], target[ok]
        x0, y0 = self.centre(src)
        n = 4 * max(abs(dx), abs(dy))
        h = self.cell_size_m
        passed = [self.cell_of(x0 + t * dx * h, y0 + t * dy * h) for t in np.arange(1, n) / n]
        for m in self.no_jump:
            hit = np.zeros(src.size, dtype=bool)
            for c in passed:
                hit |= m[c]
            out[src[hit & ~m[src] & ~m[tgt]]] = True
        return out
    def _blocked_mask(self, blocked: Iterable[int] | np.ndarray | None) -> np.ndarray:
        mask = np.zeros(self.num_cells, dtype=bool)
        if blocked is None:
            return mask
        arr = np.asarray(list(blocked) if not isinstance(blocked, np.ndarray) else blocked)
        if arr.dtype == bool:
            if arr.shape != (self.num_cells,):
                raise ModelError(
                    f"GridAbstraction: a boolean blocked mask must have shape ({self.num_cells},), got {arr.shape}"
                )
            return arr.copy()
        if arr.size and (not np.issubdtype(arr.dtype, np.integer) or arr.min() < 0 or arr.max() >= self.num_cells):
            raise ModelError(
                f"GridAbstraction: blocked cells must be indices in [0, {self.num_cells - 1}], got {arr.tolist()}"
            )
        mask[arr.astype(int)] = True
        return mask

    @property
    def shape(self) -> tuple[int, int]:
        """``(nx, ny)``: cells along x and along y."""
        return (self.nx, self.ny)

    @property
    def num_cells(self) -> int:
        """Number of cells (MDP states)."""
        return self.nx * self.ny

    @property
    def move_names(self) -> tuple[str, ...]:
        """Move names in action order."""
        return tuple(self.moves)

    @property
    def num_moves(self) -> int:
        """Number of moves (MDP actions)."""
        return len(self.moves)

    @property
    def move_offsets(self) -> np.ndarray:
        """``(A, 2)`` int array of move offsets [cells]."""
        return np.array(list(self.moves.values()), dtype=int).reshape(-1, 2)

    def move_index(self, name: str) -> int:
        """Action index of a move name."""
        try:
            return self.move_names.index(name)
        except ValueError:
            raise ModelError(f"GridAbstraction: unknown move {name!r}; expected one of {self.move_names}") from None

    def index(self, ix: Any, iy: Any) -> Any:
        """Flat index ``iy * nx + ix`` of cell ``(ix, iy)`` (vectorised)."""
        ix_a, iy_a = np.asarray(ix), np.asarray(iy)
        if np.any((ix_a < 0) | (ix_a >= self.nx) | (iy_a < 0) | (iy_a >= self.ny)):
            raise ModelError(
                f"GridAbstraction.index: cell ({ix}, {iy}) is outside the grid of {self.nx} x {self.ny} cells"
            )
        out = iy_a * self.nx + ix_a
        return int(out) if out.ndim == 0 else out

    def cell_xy(self, index: Any) -> tuple[Any, Any]:
        """``(ix, iy)`` of a flat index (vectorised)."""
        i = np.asarray(index)
        if np.any((i < 0) | (i >= self.num_cells)):
            raise ModelError(f"GridAbstraction.cell_xy: index {index} outside [0, {self.num_cells - 1}]")
        ix, iy = i % self.nx, i // self.nx
        return (int(ix), int(iy)) if i.ndim == 0 else (ix, iy)

    def centre(self, index: Any) -> tuple[Any, Any]:
        """Centre ``(x [m], y [m])`` of a cell (vectorised)."""
        ix, iy = self.cell_xy(index)
        x = self.x_min_m + (np.asarray(ix) + 0.5) * self.cell_size_m
        y = self.y_min_m + (np.asarray(iy) + 0.5) * self.cell_size_m
        return (float(x), float(y)) if np.ndim(x) == 0 else (x, y)

    def centres(self) -> np.ndarray:
        """``(num_cells, 2)`` array of all cell centres [m], in index order."""
        x, y = self.centre(np.arange(self.num_cells))
        return np.column_stack([x, y])

    def cell_of(self, x_m: Any, y_m: Any) -> Any:
        """Index of the cell containing ``(x, y)`` [m], ``-1`` off the map (vectorised).

        Cells are half-open ``[lo, hi)`` except that the map's upper edges belong to the last
        row/column.
        """
        x = np.asarray(x_m, dtype=float)
        y = np.asarray(y_m, dtype=float)
        fx = (x - self.x_min_m) / self.cell_size_m
        fy = (y - self.y_min_m) / self.cell_size_m
        finite = np.isfinite(fx) & np.isfinite(fy)
        fx, fy = np.where(finite, fx, -1.0), np.where(finite, fy, -1.0)  # NaN/inf: off the map
        ix = np.floor(fx).astype(int)
        iy = np.floor(fy).astype(int)
        ix = np.where(np.isclose(fx, self.nx, rtol=0, atol=1e-9), self.nx - 1, ix)
        iy = np.where(np.isclose(fy, self.ny, rtol=0, atol=1e-9), self.ny - 1, iy)
        inside = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
        out = np.where(inside, iy * self.nx + ix, -1)
        return int(out) if out.ndim == 0 else out

    def neighbour(self, index: Any, offset: Sequence[int]) -> Any:
        """Index of the cell ``offset`` cells away, ``-1`` if off the map (vectorised)."""
        ix, iy = self.cell_xy(index)
        jx, jy = np.asarray(ix) + int(offset[0]), np.asarray(iy) + int(offset[1])
        ok = (jx >= 0) & (jx < self.nx) & (jy >= 0) & (jy < self.ny)
        out = np.where(ok, jy * self.nx + jx, -1)
        return int(out) if out.ndim == 0 else out

    def state_names(self) -> tuple[str, ...]:
        """Names ``"c{ix}_{iy}"`` of all cells."""
        return tuple(f"c{i % self.nx}_{i // self.nx}" for i in range(self.num_cells))

    # --------------------------------------------------------- transitions
    def _check_outcomes(self, outcomes: Outcomes) -> list[list[tuple[tuple[int, int], float]]]:
        if not isinstance(outcomes, Mapping):
            raise ModelError(f"GridAbstraction: outcomes must be a mapping move -> distribution, got {type(outcomes).__name__}")
        unknown = set(outcomes) - set(self.moves)
        if unknown:
            raise ModelError(
                f"GridAbstraction: outcomes name unknown moves {sorted(unknown)}; expected {list(self.moves)}"
            )
        rows = []
        for name in self.moves:
            if name not in outcomes:
                raise ModelError(f"GridAbstraction: outcomes lack move {name!r}; expected one entry per move")
            dist = outcomes[name]
            items = []
            for off, p in dict(dist).items():
                try:
                    key = (int(off[0]), int(off[1]))
                except (TypeError, ValueError, IndexError) as exc:
                    raise ModelError(f"GridAbstraction: outcome {off!r} of move {name!r} is not an offset (dx, dy)") from exc
                pv = float(p)
                if not np.isfinite(pv) or pv < -_TOL or pv > 1 + _TOL:
                    raise ModelError(f"GridAbstraction: outcome {key} of move {name!r} has probability {p!r}, expected [0, 1]")
                if pv > 0:
                    items.append((key, pv))
            total = sum(p for _, p in items)
            if abs(total - 1.0) > 1e-9:
                raise ModelError(f"GridAbstraction: outcomes of move {name!r} must sum to 1, got {total!r}")
            rows.append(items)
        return rows

    def transitions(self, outcomes: Outcomes) -> sp.csr_array:
        """Transition matrix of shape ``(S*A, S)``; row ``s*A + a`` = distribution after move ``a``.

        Parameters
        ----------
        outcomes
            Per move, a distribution over landing offsets, e.g. from :func:`expert_outcomes`
            or :func:`bicycle_outcomes`.

        Raises
        ------
        ModelError
            If the outcomes are malformed, or a cell ends up with no available move.
        """
        dists = self._check_outcomes(outcomes)
        S, A = self.num_cells, self.num_moves
        cells = np.arange(S)
        free = ~self.blocked
        rows_l, cols_l, vals_l = [], [], []
        for a, (off, dist) in enumerate(zip(self.move_offsets, dists)):
            target = self.neighbour(cells, off)
            intended_ok = (target >= 0) & free[np.maximum(target, 0)]
            if self.off_map == "block" and (off[0] or off[1]):
                active = free & intended_ok
            else:
                active = free.copy()
            active &= ~self.jumps(off)
            src = cells[active]
            for o, p in dist:
                land = self.neighbour(src, o)
                ok = (land >= 0) & free[np.maximum(land, 0)]
                rows_l.append(src * A + a)
                cols_l.append(np.where(ok, land, src))
                vals_l.append(np.full(src.size, p))
            # blocked cells: self-loop under every move
            blk = cells[self.blocked]
            rows_l.append(blk * A + a)
            cols_l.append(blk)
            vals_l.append(np.ones(blk.size))
        rows = np.concatenate(rows_l) if rows_l else np.zeros(0, int)
        cols = np.concatenate(cols_l) if cols_l else np.zeros(0, int)
        vals = np.concatenate(vals_l) if vals_l else np.zeros(0)
        T = sp.csr_array(sp.coo_array((vals, (rows, cols)), shape=(S * A, S)))
        T.sum_duplicates()
        avail = (np.diff(T.indptr) > 0).reshape(S, A)
        none = np.flatnonzero(~avail.any(axis=1))
        if none.size:
            c = int(none[0])
            raise ModelError(
                f"GridAbstraction: cell {c} {self.cell_xy(c)} has no available move under off_map='block'; "
                "add a 'stay' move or use off_map='stay'"
            )
        return T

    def to_mdp(
        self,
        outcomes: Outcomes,
        labels: Sequence[Iterable[str]] | None = None,
        initial: int = 0,
    ) -> Any:
        """The ego :class:`riskltl.mdp.model.MDP` over the cells.

        Parameters
        ----------
        outcomes
            As in :meth:`transitions`.
        labels
            One iterable of atoms per cell, e.g. ``SemanticMap.cell_labels(grid)``.
        initial
            Initial cell index (see :meth:`cell_of`).
        """
        from riskltl.mdp.model import MDP

        return MDP(
            self.transitions(outcomes),
            num_actions=self.num_moves,
            initial=initial,
            labels=labels,
            action_names=self.move_names,
            state_names=self.state_names(),
        )


# ----------------------------------------------------------------- outcomes
def expert_outcomes(
    moves: Mapping[str, Sequence[int]] | None = None,
    p_intended: float = 0.8,
    p_stay: float = 0.0,
) -> dict[str, dict[tuple[int, int], float]]:
    """Expert outcome distributions (the paper's predefined probabilities).

    Parameters
    ----------
    moves
        The move set (default :data:`DEFAULT_MOVES`).
    p_intended
        Probability of landing in the intended target cell.
    p_stay
        Probability of remaining in the start cell (for a move other than ``stay``).

    Returns
    -------
    dict
        Per move, offsets → probability. The remainder ``1 - p_intended - p_stay`` is split
        equally over the moves whose direction is angularly closest to the intended one
        (the two 45° neighbours in the 8-neighbour set); if there are none it stays.
        A zero offset (``stay``) stays with probability 1.

    Examples
    --------
    >>> {o: round(p, 9) for o, p in expert_outcomes(p_intended=0.8, p_stay=0.1)["e"].items()}
    {(1, 0): 0.8, (0, 0): 0.1, (1, 1): 0.05, (1, -1): 0.05}
    """
    mv = _check_moves(moves)
    p = _number("expert_outcomes: p_intended", p_intended)
    q = _number("expert_outcomes: p_stay", p_stay)
    if not (0 <= p <= 1 and 0 <= q <= 1 and p + q <= 1 + _TOL):
        raise ModelError(
            f"expert_outcomes: expected 0 <= p_intended, p_stay and p_intended + p_stay <= 1, got {p_intended!r} and {p_stay!r}"
        )
    rest = max(0.0, 1.0 - p - q)
    out: dict[str, dict[tuple[int, int], float]] = {}
    directions = {n: np.arctan2(o[1], o[0]) for n, o in mv.items() if o != (0, 0)}
    for name, off in mv.items():
        if off == (0, 0):
            out[name] = {(0, 0): 1.0}
            continue
        dist: dict[tuple[int, int], float] = {}

        def add(o: tuple[int, int], w: float) -> None:
            if w > 0:
                dist[o] = dist.get(o, 0.0) + w

        add(off, p)
        add((0, 0), q)
        gaps = {
            n: abs(float(wrap_angle(d - directions[name])))
            for n, d in directions.items()
            if n != name and mv[n] != off
        }
        if gaps:
            g = min(gaps.values())
            near = [mv[n] for n, v in gaps.items() if abs(v - g) < 1e-9]
        else:
            near = []
        if near:
            for o in near:
                add(o, rest / len(near))
        else:
            add((0, 0), rest)
        out[name] = dist
    return out


@dataclass
class PointTracker:
    """Feedback tracker of a reference point (used to compute abstraction probabilities).

    Steering by pure pursuit towards the point, ``φ = atan(2 L sin α / d)`` (``α`` the bearing
    of the point relative to the heading, ``d`` its distance [m]), and acceleration
    ``a = k_speed (d / t_left - v)`` so that the point is reached when the step ends.
    Vectorised over the leading dimension; outputs are clipped to the bicycle's bounds.

    Parameters
    ----------
    params
        The bicycle parameters (wheelbase and bounds).
    k_speed_per_s
        Speed-feedback gain [1/s].
    """

    params: BicycleParams
    k_speed_per_s: float = 2.0

    def __call__(self, x: np.ndarray, target_xy: np.ndarray, time_left_s: float) -> np.ndarray:
        """Inputs ``(N, 2)`` for states ``x`` ``(N, 4)`` and targets ``(N, 2)`` or ``(2,)`` [m]."""
        p = self.params
        x = np.atleast_2d(np.asarray(x, dtype=float))
        d_xy = np.asarray(target_xy, dtype=float) - x[:, :2]
        dist = np.hypot(d_xy[:, 0], d_xy[:, 1])
        alpha = wrap_angle(np.arctan2(d_xy[:, 1], d_xy[:, 0]) - x[:, 2])
        near = dist < 1e-3
        phi = np.where(near, 0.0, np.arctan2(2.0 * p.wheelbase_m * np.sin(alpha), np.maximum(dist, 1e-3)))
        # a point behind the vehicle is approached forwards only if it is ahead; else slow down
        v_des = np.where(np.cos(alpha) > 0, dist / max(time_left_s, p.dt_s), 0.0)
        acc = self.k_speed_per_s * (v_des - x[:, 3])
        return np.column_stack(
            [np.clip(phi, -p.steer_max_rad, p.steer_max_rad), np.clip(acc, p.accel_min_mps2, p.accel_max_mps2)]
        )


def bicycle_outcomes(
    grid: GridAbstraction,
    bicycle: Bicycle,
    *,
    step_s: float = 1.0,
    n_samples: int = 2000,
    seed: int = 0,
    heading_std_rad: float = 0.05,
    speed_std_mps: float = 0.2,
    controller: Callable[[np.ndarray, np.ndarray, float], np.ndarray] | None = None,
) -> dict[str, dict[tuple[int, int], float]]:
    """Outcome distributions of each move estimated by simulating the noisy bicycle.

    For move ``(dx, dy)`` the start states are: position uniform in a cell, heading
    ``atan2(dy, dx) + N(0, heading_std_rad²)``, speed ``max(0, |(dx, dy)| h / step_s +
    N(0, speed_std_mps²))`` (``h`` the cell size; 0 nominal for ``stay``). The controller
    tracks the target cell's centre for ``step_s / dt_s`` bicycle steps with the model's
    disturbance; the landing offsets are counted. The random stream of move number ``a``
    is ``numpy.random.default_rng([seed, a])``.

    Parameters
    ----------
    grid
        Supplies the cell size and the move set.
    bicycle
        The model, with its noise covariance.
    step_s
        Duration of one abstraction step [s]; a whole multiple of ``dt_s``.
    n_samples
        Starts per move.
    seed
        Seed of the random streams.
    heading_std_rad, speed_std_mps
        Spread of the start heading [rad] and speed [m/s].
    controller
        ``controller(x (N,4), target_xy (N,2), time_left_s) -> u (N,2)``; default
        :class:`PointTracker`.

    Returns
    -------
    dict
        Per move, landing offset → empirical frequency (sums to 1).

    Examples
    --------
    >>> g = GridAbstraction(0, 10, 0, 10, 2.0)
    >>> out = bicycle_outcomes(g, Bicycle(), n_samples=200, seed=1)
    >>> round(sum(out["e"].values()), 12), max(out["e"], key=out["e"].get)
    (1.0, (1, 0))
    """
    p = bicycle.params
    T = _number("bicycle_outcomes: step_s", step_s)
    n_steps = T / p.dt_s
    if T <= 0 or abs(n_steps - round(n_steps)) > 1e-9 * max(1.0, n_steps):
        raise ModelError(
            f"bicycle_outcomes: step_s must be a positive whole multiple of dt_s = {p.dt_s} s, got {step_s!r}"
        )
    n_steps = int(round(n_steps))
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 1:
        raise ModelError(f"bicycle_outcomes: n_samples must be a positive integer, got {n_samples!r}")
    ctrl = controller if controller is not None else PointTracker(p)
    h = grid.cell_size_m
    out: dict[str, dict[tuple[int, int], float]] = {}
    for a, (name, (dx, dy)) in enumerate(grid.moves.items()):
        rng = np.random.default_rng([int(seed), a])
        start_xy = rng.uniform(0.0, h, size=(n_samples, 2))  # reference cell = [0, h)^2
        heading = np.arctan2(dy, dx) if (dx or dy) else 0.0
        v_nom = np.hypot(dx, dy) * h / T
        x = np.column_stack(
            [
                start_xy,
                heading + heading_std_rad * rng.standard_normal(n_samples),
                np.maximum(0.0, v_nom + speed_std_mps * rng.standard_normal(n_samples)),
            ]
        )
        target = np.array([(dx + 0.5) * h, (dy + 0.5) * h])
        for k in range(n_steps):
            u = ctrl(x, target, T - k * p.dt_s)
            x = bicycle.step(x, u, rng)
        land = np.floor(x[:, :2] / h).astype(int)
        keys, counts = np.unique(land, axis=0, return_counts=True)
        out[name] = {(int(k[0]), int(k[1])): int(c) / n_samples for k, c in zip(keys, counts)}
    return out
