"""Risk fields and collision severity weights (SPEC §3; formulas in ``docs/risk_field.md``).

Two field models of a road user's perceived risk over the plane:

* :class:`DriverRiskField` — the driver's risk field of Kolekar et al. (2020): a ridge
  along the arc the vehicle would follow with its current steering angle ``δ`` (radius
  ``R = L / tan|δ|``; a straight line for ``δ = 0``), height ``a(s) = p (d − s)²`` falling
  to zero at the view distance ``d = max(v t_la, d_min)`` along the arc length ``s``, and a
  Gaussian cross-section of width ``σ(s) = (m + k|δ|) s + c`` growing with ``s`` (``k`` is
  ``k_inner`` inside the arc and ``k_outer`` outside). Zero behind the vehicle.
* :class:`GaussianRiskField` — an anisotropic (generalised) Gaussian centred on the user
  and elongated along its heading, in the spirit of the generalised field of Joo et al.
  (2023): ``exp(−½ ((ξ/σ_ξ)² + (η/σ_η)²)^β)`` with longitudinal ``ξ`` and lateral ``η``
  offsets, ``σ_ξ = L/2 + t_h v`` ahead (growing with speed), ``L/2`` behind, and
  ``σ_η = W/2 + k_η v``.

:func:`overlap` is the cosine similarity of two fields sampled on a :class:`FieldGrid`:
``⟨a, b⟩ / (‖a‖ ‖b‖) ∈ [0, 1]``: 1 for identical fields at the same place, graded for near
misses, → 0 far apart; symmetric in its arguments. :func:`collision_weights` turns it into
the weight ``w[ego_cell, user_state] ∈ [0, 1]`` that the product multiplies by the rule's
severity: 1 when the user's pose lies in the ego's cell (a hit), otherwise the overlap of the
ego's field at the cell centre with the user's field, divided by the worst-case overlap (the
larger of the overlap with the ego at the user's own position and the largest overlap over
all cells), so weights are graded in ``[0, 1]`` and reach 1 at the most dangerous placement.

Examples
--------
>>> a = GaussianRiskField(0.0, 0.0, 0.0, 0.0)
>>> grid = FieldGrid(-10, 10, -10, 10, 0.25)
>>> round(overlap(a, a, grid), 6)
1.0
>>> near = overlap(a, GaussianRiskField(1.0, 0.0, 0.0, 0.0), grid)
>>> far = overlap(a, GaussianRiskField(0.0, 6.0, 0.0, 0.0), grid)
>>> 1.0 > near > 0.5 > 0.01 > far
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Protocol, Sequence

import numpy as np

from riskltl.errors import ModelError

__all__ = [
    "RiskField",
    "DriverRiskField",
    "GaussianRiskField",
    "FieldGrid",
    "overlap",
    "collision_weights",
]


class RiskField(Protocol):
    """Anything with ``evaluate(x_m, y_m) -> array`` of non-negative field values."""

    def evaluate(self, x_m: Any, y_m: Any) -> np.ndarray: ...


def _finite(what: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{what} must be a number, got {value!r}") from exc
    if not math.isfinite(v):
        raise ModelError(f"{what} must be finite, got {value!r}")
    return v


def _nonneg(what: str, value: Any) -> float:
    v = _finite(what, value)
    if v < 0:
        raise ModelError(f"{what} must be >= 0, got {value!r}")
    return v


def _pos(what: str, value: Any) -> float:
    v = _finite(what, value)
    if v <= 0:
        raise ModelError(f"{what} must be > 0, got {value!r}")
    return v


def _local(x_m: Any, y_m: Any, x0: float, y0: float, heading: float) -> tuple[np.ndarray, np.ndarray]:
    dx = np.asarray(x_m, dtype=float) - x0
    dy = np.asarray(y_m, dtype=float) - y0
    c, s = math.cos(heading), math.sin(heading)
    return c * dx + s * dy, -s * dx + c * dy


@dataclass(frozen=True)
class DriverRiskField:
    """Kolekar et al. (2020) driver's risk field of a vehicle at ``(x, y)`` [m].

    Parameters
    ----------
    x_m, y_m, heading_rad, speed_mps
        Pose [m, m, rad] and speed [m/s] of the vehicle (the field starts at ``(x, y)``).
    steer_rad
        Current steering angle ``δ`` [rad]; sets the predicted arc.
    wheelbase_m
        ``L`` [m].
    lookahead_s
        Look-ahead time ``t_la`` [s]: view distance ``d = max(v t_la, min_view_m)``.
    min_view_m
        Minimum view distance [m] (a standing vehicle still has a field).
    height_coef
        ``p``: height ``a(s) = p (d − s)²`` [1/m²].
    width_base_m
        ``c``: cross-section width at the vehicle [m].
    width_slope
        ``m``: growth of the width per metre along the path [m/m].
    k_inner, k_outer
        Extra growth per radian of ``|δ|`` inside / outside the arc [1/rad].

    Examples
    --------
    >>> f = DriverRiskField(0, 0, 0, speed_mps=10, lookahead_s=2.0)
    >>> f.view_m, float(f.evaluate(-1.0, 0.0)), float(f.evaluate(5.0, 0.0)) > float(f.evaluate(15.0, 0.0))
    (20.0, 0.0, True)
    """

    x_m: float
    y_m: float
    heading_rad: float
    speed_mps: float
    steer_rad: float = 0.0
    wheelbase_m: float = 2.7
    lookahead_s: float = 3.0
    min_view_m: float = 2.0
    height_coef: float = 0.005
    width_base_m: float = 0.5
    width_slope: float = 0.05
    k_inner: float = 0.5
    k_outer: float = 2.0

    def __post_init__(self) -> None:
        w = "DriverRiskField"
        for name in ("x_m", "y_m", "heading_rad", "steer_rad"):
            _finite(f"{w}: {name}", getattr(self, name))
        _nonneg(f"{w}: speed_mps", self.speed_mps)
        for name in ("wheelbase_m", "lookahead_s", "min_view_m", "height_coef", "width_base_m"):
            _pos(f"{w}: {name}", getattr(self, name))
        for name in ("width_slope", "k_inner", "k_outer"):
            _nonneg(f"{w}: {name}", getattr(self, name))
        if abs(self.steer_rad) >= math.pi / 2:
            raise ModelError(f"{w}: steer_rad must lie in (-pi/2, pi/2), got {self.steer_rad!r}")

    @property
    def view_m(self) -> float:
        """View distance ``d`` [m]."""
        return max(self.speed_mps * self.lookahead_s, self.min_view_m)

    @property
    def radius_m(self) -> float:
        """Radius ``L / tan|δ|`` of the predicted arc [m] (``inf`` when straight)."""
        t = math.tan(abs(self.steer_rad))
        return math.inf if t < 1e-9 else self.wheelbase_m / t

    def evaluate(self, x_m: Any, y_m: Any) -> np.ndarray:
        """Field values at points [m] (vectorised)."""
        d = self.view_m
        R = self.radius_m
        xi, eta = _local(x_m, y_m, self.x_m, self.y_m, self.heading_rad)
        if math.isinf(R):
            s = xi
            lateral = eta
            inner = np.zeros_like(s, dtype=bool)
        else:
            side = 1.0 if self.steer_rad > 0 else -1.0
            # centre of the arc at (0, side R) in local coordinates; the vehicle sits at angle -side π/2
            rx, ry = xi, eta - side * R
            r = np.hypot(rx, ry)
            ang = np.arctan2(ry, rx) - math.atan2(-side * R, 0.0)
            phi = np.mod(side * ang, 2 * math.pi)  # angle travelled along the arc, in [0, 2π)
            s = R * phi
            lateral = r - R
            inner = r < R
        k = np.where(inner, self.k_inner, self.k_outer)
        sigma = (self.width_slope + k * abs(self.steer_rad)) * np.maximum(s, 0.0) + self.width_base_m
        height = np.where((s >= 0) & (s <= d), self.height_coef * (d - s) ** 2, 0.0)
        return height * np.exp(-(lateral**2) / (2 * sigma**2))


@dataclass(frozen=True)
class GaussianRiskField:
    """Anisotropic generalised-Gaussian field around a road user (after Joo et al. 2023).

    Parameters
    ----------
    x_m, y_m, heading_rad, speed_mps
        Pose [m, m, rad] and speed [m/s] of the user (the field's centre).
    length_m, width_m
        Size of the user [m]; the field's spread at standstill is half of each.
    headway_s
        Growth of the forward spread with speed: ``σ_ξ⁺ = length_m/2 + headway_s · v`` [s].
    lateral_gain_s
        Growth of the lateral spread with speed: ``σ_η = width_m/2 + lateral_gain_s · v`` [s].
    shape_beta
        Exponent ``β`` of the generalised Gaussian (1 = Gaussian, larger = flatter top).

    Examples
    --------
    >>> f = GaussianRiskField(0, 0, 0, speed_mps=10)
    >>> float(f.evaluate(0, 0)), float(f.evaluate(5, 0)) > float(f.evaluate(-5, 0))
    (1.0, True)
    """

    x_m: float
    y_m: float
    heading_rad: float
    speed_mps: float
    length_m: float = 4.5
    width_m: float = 1.8
    headway_s: float = 1.0
    lateral_gain_s: float = 0.05
    shape_beta: float = 1.0

    def __post_init__(self) -> None:
        w = "GaussianRiskField"
        for name in ("x_m", "y_m", "heading_rad"):
            _finite(f"{w}: {name}", getattr(self, name))
        for name in ("speed_mps", "headway_s", "lateral_gain_s"):
            _nonneg(f"{w}: {name}", getattr(self, name))
        for name in ("length_m", "width_m", "shape_beta"):
            _pos(f"{w}: {name}", getattr(self, name))

    @property
    def sigmas_m(self) -> tuple[float, float, float]:
        """``(σ ahead, σ behind, σ lateral)`` [m]."""
        v = self.speed_mps
        return (self.length_m / 2 + self.headway_s * v, self.length_m / 2, self.width_m / 2 + self.lateral_gain_s * v)

    def evaluate(self, x_m: Any, y_m: Any) -> np.ndarray:
        """Field values in ``(0, 1]`` at points [m] (vectorised); 1 at the centre."""
        front, rear, lat = self.sigmas_m
        xi, eta = _local(x_m, y_m, self.x_m, self.y_m, self.heading_rad)
        sx = np.where(xi >= 0, front, rear)
        q = (xi / sx) ** 2 + (eta / lat) ** 2
        return np.exp(-0.5 * q**self.shape_beta)


@dataclass(frozen=True)
class FieldGrid:
    """Sampling points (cell centres) over ``[x_min, x_max] × [y_min, y_max]`` at ``resolution_m``.

    Examples
    --------
    >>> FieldGrid(0, 2, 0, 1, 0.5).points().shape
    (8, 2)
    """

    x_min_m: float
    x_max_m: float
    y_min_m: float
    y_max_m: float
    resolution_m: float

    def __post_init__(self) -> None:
        for name in ("x_min_m", "x_max_m", "y_min_m", "y_max_m"):
            _finite(f"FieldGrid: {name}", getattr(self, name))
        _pos("FieldGrid: resolution_m", self.resolution_m)
        if not (self.x_min_m < self.x_max_m and self.y_min_m < self.y_max_m):
            raise ModelError(
                "FieldGrid: expected x_min_m < x_max_m and y_min_m < y_max_m, got "
                f"x [{self.x_min_m}, {self.x_max_m}], y [{self.y_min_m}, {self.y_max_m}]"
            )

    @classmethod
    def covering(cls, grid: Any, resolution_m: float | None = None, margin_m: float = 5.0) -> "FieldGrid":
        """A field grid over an abstraction's region plus ``margin_m`` [m]; default resolution half a cell."""
        res = grid.cell_size_m / 2 if resolution_m is None else resolution_m
        m = _nonneg("FieldGrid.covering: margin_m", margin_m)
        return cls(grid.x_min_m - m, grid.x_max_m + m, grid.y_min_m - m, grid.y_max_m + m, res)

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """Sample coordinates along x and along y [m]."""
        h = self.resolution_m
        xs = np.arange(self.x_min_m + h / 2, self.x_max_m, h)
        ys = np.arange(self.y_min_m + h / 2, self.y_max_m, h)
        return xs, ys

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """``X, Y`` arrays of shape ``(ny, nx)``."""
        return np.meshgrid(*self.axes())

    def points(self) -> np.ndarray:
        """``(P, 2)`` sample points [m]."""
        X, Y = self.mesh()
        return np.column_stack([X.ravel(), Y.ravel()])

    def evaluate(self, field: RiskField) -> np.ndarray:
        """The field on the mesh, shape ``(ny, nx)``."""
        X, Y = self.mesh()
        return np.asarray(field.evaluate(X, Y), dtype=float)


def _cosine(a: np.ndarray, b: np.ndarray) -> float:
    # element-wise sums rather than BLAS dot: vectors are short and BLAS threads only cost here
    na, nb = math.sqrt(float(np.sum(a * a))), math.sqrt(float(np.sum(b * b)))
    if na == 0.0 or nb == 0.0:
        return 0.0
    return float(min(1.0, max(0.0, float(np.sum(a * b)) / (na * nb))))


def overlap(field_a: RiskField, field_b: RiskField, grid: FieldGrid) -> float:
    """Normalised overlap ``⟨a, b⟩ / (‖a‖ ‖b‖)`` of two fields sampled on ``grid``, in ``[0, 1]``.

    0 if either field vanishes on the grid. See the module docstring.
    """
    if not isinstance(grid, FieldGrid):
        raise ModelError(f"overlap: grid must be a FieldGrid, got {type(grid).__name__}")
    a = grid.evaluate(field_a).ravel()
    b = grid.evaluate(field_b).ravel()
    return _cosine(a, b)


FieldFactory = Callable[[float, float, float, float], RiskField]


def _default_factory(x: float, y: float, heading: float, speed: float) -> RiskField:
    return GaussianRiskField(x, y, heading, speed)


def collision_weights(
    grid: Any,
    user_poses: Sequence[tuple[float, float, float] | None],
    *,
    ego_heading_rad: float | Sequence[float] | np.ndarray = 0.0,
    ego_speed_mps: float = 5.0,
    user_speed_mps: float = 0.0,
    ego_field: FieldFactory | None = None,
    user_field: FieldFactory | None = None,
    field_grid: FieldGrid | None = None,
) -> np.ndarray:
    """Collision severity weights ``w[ego_cell, user_state] ∈ [0, 1]``.

    Parameters
    ----------
    grid
        The ego's :class:`~riskltl.vehicle.abstraction.GridAbstraction`.
    user_poses
        Per chain state of the road user, its pose ``(x [m], y [m], heading [rad])`` or
        ``None`` where it cannot be hit (e.g. :meth:`RoadUser.state_poses`).
    ego_heading_rad
        Nominal ego heading [rad], a scalar or one per cell.
    ego_speed_mps, user_speed_mps
        Nominal speeds [m/s] used to shape the fields.
    ego_field, user_field
        Factories ``(x, y, heading, speed) -> field``; default :class:`GaussianRiskField`.
    field_grid
        Where the fields are sampled; default :meth:`FieldGrid.covering` the abstraction.

    Returns
    -------
    numpy.ndarray
        Shape ``(num_cells, len(user_poses))``: 1 if the user's position lies in the cell,
        else ``overlap(E_cell, U) / max(overlap(E_at_user, U), max_c overlap(E_c, U))``;
        a column of zeros for ``None``.

    Examples
    --------
    >>> from riskltl.vehicle.abstraction import GridAbstraction
    >>> g = GridAbstraction(0, 20, 0, 4, 2.0)
    >>> w = collision_weights(g, [(9.0, 1.0, 3.14159), None], ego_speed_mps=0.0)
    >>> w.shape, float(w[g.cell_of(9, 1), 0]), float(w[g.cell_of(19, 3), 0]) < 0.01, float(w[:, 1].max())
    ((20, 2), 1.0, True, 0.0)
    """
    S = int(grid.num_cells)
    poses = list(user_poses)
    es = _nonneg("collision_weights: ego_speed_mps", ego_speed_mps)
    us = _nonneg("collision_weights: user_speed_mps", user_speed_mps)
    heads = np.broadcast_to(np.asarray(ego_heading_rad, dtype=float), (S,)) if np.ndim(ego_heading_rad) == 0 else np.asarray(ego_heading_rad, dtype=float)
    if heads.shape != (S,):
        raise ModelError(
            f"collision_weights: ego_heading_rad must be a scalar or have one entry per cell ({S}), got shape {heads.shape}"
        )
    make_e = ego_field or _default_factory
    make_u = user_field or _default_factory
    fg = field_grid if field_grid is not None else FieldGrid.covering(grid)
    X, Y = fg.mesh()
    X, Y = X.ravel(), Y.ravel()

    def unit(field: RiskField) -> np.ndarray:
        v = np.asarray(field.evaluate(X, Y), dtype=float)
        n = float(np.linalg.norm(v))
        return v / n if n > 0 else v

    W = np.zeros((S, len(poses)))
    live = []
    for j, pose in enumerate(poses):
        if pose is None:
            continue
        try:
            px, py, ph = (float(v) for v in pose)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"collision_weights: user pose {j} must be (x, y, heading) or None, got {pose!r}") from exc
        live.append((j, px, py, ph))
    if not live:
        return W
    centres = grid.centres()
    E = np.stack([unit(make_e(float(cx), float(cy), float(h), es)) for (cx, cy), h in zip(centres, heads)])
    mid_x, mid_y = 0.5 * (fg.x_min_m + fg.x_max_m), 0.5 * (fg.y_min_m + fg.y_max_m)
    for j, px, py, ph in live:
        cell = int(grid.cell_of(px, py))
        if cell >= 0:
            U = unit(make_u(px, py, ph, us))
            num = E @ U
            # normalise by the worst placement: the ego at the user's own position, or any cell
            ref = max(float(unit(make_e(px, py, float(heads[cell]), es)) @ U), float(num.max()))
        else:
            # off the grid the field grid sees only the user's tail: normalise by its whole field,
            # sampled on a window of the field grid's size centred on the user, and take the worst
            # placement there (else the tail, scaled to unit norm, made the edge cells a hit)
            Xc, Yc = X - mid_x + px, Y - mid_y + py
            u_full = np.asarray(make_u(px, py, ph, us).evaluate(Xc, Yc), dtype=float)
            n_u = float(np.linalg.norm(u_full))
            if n_u == 0:
                continue
            U = np.asarray(make_u(px, py, ph, us).evaluate(X, Y), dtype=float) / n_u
            num = E @ U
            e_at = np.asarray(make_e(px, py, float(np.mean(heads)), es).evaluate(Xc, Yc), dtype=float)
            n_e = float(np.linalg.norm(e_at))
            ref = max(float(e_at @ u_full) / (n_e * n_u) if n_e > 0 else 0.0, float(num.max()))
        col = np.clip(num / ref, 0.0, 1.0) if ref > 0 else np.zeros(S)
        if cell >= 0:
            col[cell] = 1.0
        W[:, j] = col
    return W
