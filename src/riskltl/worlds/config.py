"""The closed loop's settings: :class:`SynthesisConfig`, :class:`LoopConfig` and :class:`Footprint`.

This module owns the three frozen, validated configuration records of a closed-loop run
(:mod:`riskltl.worlds.closed_loop`): what the synthesis solves at each decision, the loop's timing
and behaviour, and the shapes used for collisions, distances and pictures.

Examples
--------
>>> cfg = SynthesisConfig(r_th=0.5)
>>> cfg.solve_kwargs()
{'gamma': 0.8, 'r_th': 0.5, 'method': 'fast'}
>>> LoopConfig(duration_s=5, decision_period_s=1).steps(0.1)
(50, 10)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from riskltl.errors import ScenarioError
from riskltl.worlds.geometry import rectangle

__all__ = ["SynthesisConfig", "LoopConfig", "Footprint"]

_DECISION_RULES = ("most-likely", "sample")


def _num(what: str, value: Any, *, positive: bool = False, nonneg: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"{what} must be a number, got {value!r}") from exc
    if not math.isfinite(v):
        raise ScenarioError(f"{what} must be finite, got {value!r}")
    if positive and v <= 0:
        raise ScenarioError(f"{what} must be > 0, got {value!r}")
    if nonneg and v < 0:
        raise ScenarioError(f"{what} must be >= 0, got {value!r}")
    return v


# ------------------------------------------------------------------ configs
@dataclass(frozen=True)
class SynthesisConfig:
    """Parameters of the synthesis at each decision (SPEC §4).

    Parameters
    ----------
    gamma
        Discount factor ``γ ∈ (0, 1)``.
    r_th
        Risk threshold of the LP (eq. lp) [cost units]. Give either ``r_th`` or ``r_s``/``r_h``;
        with neither, :func:`riskltl.mdp.solvers.synthesis.solve` uses ``r_s = 1, r_h = 2``.
    r_s, r_h, K
        Soft and hard thresholds and slack weight of the improved LP (eq. improved_lp).
    cost
        Cost semantics of the product, ``"per-step"`` or ``"absorbing"`` (SPEC §3).
    method
        Passed to ``solve(..., method=...)``: ``"fast"`` (default; the exact fast path of
        :mod:`riskltl.mdp.solvers.fast`), ``"highs"`` (the textbook LP in HiGHS, the reference) or
        ``"gurobi"`` (the textbook LP in Gurobi; the ``gurobi`` extra).
    """

    gamma: float = 0.8
    r_th: float | None = None
    r_s: float | None = None
    r_h: float | None = None
    K: float = 1.0
    cost: str = "per-step"
    method: str = "fast"

    def __post_init__(self) -> None:
        g = _num("SynthesisConfig: gamma", self.gamma)
        if not 0 < g < 1:
            raise ScenarioError(f"SynthesisConfig: gamma must lie in (0, 1), got {self.gamma!r}")
        if self.r_th is not None and (self.r_s is not None or self.r_h is not None):
            raise ScenarioError("SynthesisConfig: give either r_th (eq. lp) or r_s and r_h (eq. improved_lp), not both")
        for name in ("r_th", "r_s", "r_h"):
            if getattr(self, name) is not None:
                _num(f"SynthesisConfig: {name}", getattr(self, name))
        _num("SynthesisConfig: K", self.K, positive=True)
        if self.cost not in ("per-step", "absorbing"):
            raise ScenarioError(f"SynthesisConfig: cost must be 'per-step' or 'absorbing', got {self.cost!r}")
        if self.method not in ("fast", "highs", "gurobi"):
            raise ScenarioError(f"SynthesisConfig: method must be 'fast', 'highs' or 'gurobi', got {self.method!r}")

    def solve_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for :func:`riskltl.mdp.solvers.synthesis.solve` (without ``initial``)."""
        kw: dict[str, Any] = {"gamma": float(self.gamma)}
        if self.r_th is not None:
            kw["r_th"] = float(self.r_th)
        else:
            if self.r_s is not None:
                kw["r_s"] = float(self.r_s)
            if self.r_h is not None:
                kw["r_h"] = float(self.r_h)
            kw["K"] = float(self.K)
        kw["method"] = self.method
        return kw


@dataclass(frozen=True)
class LoopConfig:
    """Timing and behaviour of the closed loop.

    Parameters
    ----------
    duration_s
        Simulated time [s] (the run may end earlier: goal reached and stopped, or a safe stop).
    decision_period_s
        Time between decisions [s]: the abstraction step of the ego MDP and of the road users'
        chains; a whole multiple of the bicycle's ``dt_s``.
    target_speed_mps
        Reference speed of a move [m/s]; ``None`` = the move's nominal speed
        ``|(dx, dy)| · cell_size_m / decision_period_s`` (the speed the abstraction assumes).
    decision_rule
        ``"most-likely"`` (deterministic: the policy's most likely action) or ``"sample"``
        (drawn from ``π(z, ·)`` with the run's seeded decision stream).
    seed
        Seed of the run: the bicycle's disturbance, the road users' random quantities and the
        decision stream are independent streams spawned from it.
    stop_at_goal
        Once the goal monitor accepts, stop (comfortable braking via the MPC) and end the run
        when stopped; False keeps following the policy until ``duration_s``.
    stop_speed_mps
        Speed [m/s] below which the vehicle counts as stopped.
    comfort_decel_mps2
        Deceleration [m/s²] that places the stop reference at the goal.
    ego_point_offset_m
        Distance [m] ahead of the rear axle of the point whose cell is the ego's abstract state
        and that is steered to the reference; ``None`` = the body centre of the footprint.
    commit_moves
        Where the policy mixes "stay" with moves and "stay" is the most likely, but the car braking
        at ``comfort_decel_mps2`` would come to rest outside its cell, take the most likely of the
        mixed moves: a moving car cannot stay in a cell it is leaving. Default False.
    """

    duration_s: float = 30.0
    decision_period_s: float = 1.0
    target_speed_mps: float | None = None
    decision_rule: str = "most-likely"
    seed: int = 0
    stop_at_goal: bool = True
    stop_speed_mps: float = 0.05
    comfort_decel_mps2: float = 3.0
    ego_point_offset_m: float | None = None
    commit_moves: bool = False

    def __post_init__(self) -> None:
        _num("LoopConfig: duration_s", self.duration_s, positive=True)
        _num("LoopConfig: decision_period_s", self.decision_period_s, positive=True)
        if self.target_speed_mps is not None:
            _num("LoopConfig: target_speed_mps", self.target_speed_mps, nonneg=True)
        if self.decision_rule not in _DECISION_RULES:
            raise ScenarioError(f"LoopConfig: decision_rule must be one of {_DECISION_RULES}, got {self.decision_rule!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ScenarioError(f"LoopConfig: seed must be an integer >= 0, got {self.seed!r}")
        _num("LoopConfig: stop_speed_mps", self.stop_speed_mps, positive=True)
        _num("LoopConfig: comfort_decel_mps2", self.comfort_decel_mps2, positive=True)
        if self.ego_point_offset_m is not None:
            _num("LoopConfig: ego_point_offset_m", self.ego_point_offset_m)
        if not isinstance(self.commit_moves, (bool, np.bool_)):
            raise ScenarioError(f"LoopConfig: commit_moves must be true or false, got {self.commit_moves!r}")

    def steps(self, dt_s: float) -> tuple[int, int]:
        """``(control steps in duration_s, control steps per decision)`` for a time step ``dt_s``."""
        n = self.duration_s / dt_s
        m = self.decision_period_s / dt_s
        if abs(m - round(m)) > 1e-9 * max(1.0, m) or round(m) < 1:
            raise ScenarioError(
                f"LoopConfig: decision_period_s = {self.decision_period_s} s must be a whole multiple of dt_s = {dt_s} s"
            )
        return max(1, int(round(n))), int(round(m))


@dataclass(frozen=True)
class Footprint:
    """Shapes for collisions, distances and pictures [m].

    The ego is a rectangle from ``ego_rear_overhang_m`` behind its rear axle to
    ``ego_length_m - ego_rear_overhang_m`` ahead of it (as drawn by
    :func:`riskltl.vehicle.drawing.draw_vehicle`); a pedestrian a disc; an oncoming vehicle a rectangle
    centred on its position; another road user with a position a disc of ``other_radius_m``;
    traffic lights cannot be hit.
    """

    ego_length_m: float = 4.5
    ego_width_m: float = 1.8
    ego_rear_overhang_m: float = 0.9
    pedestrian_radius_m: float = 0.4
    vehicle_length_m: float = 4.5
    vehicle_width_m: float = 1.8
    other_radius_m: float = 0.5

    def __post_init__(self) -> None:
        for name in ("ego_length_m", "ego_width_m", "vehicle_length_m", "vehicle_width_m"):
            _num(f"Footprint: {name}", getattr(self, name), positive=True)
        for name in ("ego_rear_overhang_m", "pedestrian_radius_m", "other_radius_m"):
            _num(f"Footprint: {name}", getattr(self, name), nonneg=True)

    @property
    def ego_centre_offset_m(self) -> float:
        """Distance of the body centre ahead of the rear axle [m]."""
        return self.ego_length_m / 2 - self.ego_rear_overhang_m

    def ego_polygon(self, state: Sequence[float]) -> np.ndarray:
        """``(4, 2)`` corners of the ego body for ``[p_x, p_y, θ, …]``."""
        return rectangle(state[0], state[1], state[2], self.ego_rear_overhang_m,
                         self.ego_length_m - self.ego_rear_overhang_m, self.ego_width_m)

