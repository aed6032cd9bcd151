"""Perception and monitoring: what the closed loop sees of the truth at every control step.

This module owns :class:`Perception`: the ego cell and the road users' chain states (the
composed state the planner reads), the observed label, the goal and rule :class:`Monitor` s that
give the reported goal time and violations, and the gaps and collisions between the ego's
footprint and the road users (plus what an external world reports).
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from riskltl.errors import ScenarioError
from riskltl.worlds.collision import user_shape
from riskltl.worlds.geometry import disc_gap, polygon_gap
from riskltl.worlds.monitor import Monitor
from riskltl.worlds.run_state import RunState
from riskltl.worlds.scene import LoopScene

__all__ = ["Perception"]


class Perception:
    """The perceiving stage of one run: reads the truth, fills a row's perception columns."""

    def __init__(self, scene: LoopScene, state: RunState) -> None:
        self.scene, self.state = scene, state
        self.goal_mon = Monitor(scene.goal_dfa, rule=False)
        self.rule_mons = [Monitor(d, rule=True) for d in scene.rule_dfas]
        self.prev_coll = [False] * len(scene.users)
        self.prev_viol = [False] * len(scene.rules)
        self.sim_crashed = False
        self.goal_time: float | None = None

    def perceive(self) -> tuple[int, list[int], frozenset[str], np.ndarray]:
        """``(cell, user chain states, observed label, ego point)`` of the current truth."""
        cl = self.scene
        here = cl.references.ego_point(self.state.x)
        cell = int(cl.grid.cell_of(here[0], here[1]))
        ustates = [int(u.perceive()) for u in cl.users]
        for u, cd, s in zip(cl.users, cl.chain_data, ustates):
            if not 0 <= s < cd.num_states:
                raise ScenarioError(f"road user {u.name!r} perceived state {s}, outside its {cd.num_states} chain states")
        labels: set[str] = set(cl.map_labels[cell]) if cell >= 0 else set()
        for u, cd, s in zip(cl.users, cl.chain_data, ustates):
            labels |= u.observed_labels(s, cd)
            if cell >= 0:  # labels of the composed state (e.g. a collision atom: ego cell meets the user's body)
                tables: dict[str, np.ndarray] = getattr(cd, "ego_label_tables", None) or {}
                labels |= {a for a, t in tables.items() if t[cell, s]}
        return cell, ustates, frozenset(labels), here

    def observe(self, row: dict[str, Any], cell: int, ustates: list[int], lab: frozenset[str], here: np.ndarray) -> None:
        """Fill the row's perception columns, read the monitors, measure gaps and collisions."""
        cl = self.scene
        row["px_m"], row["py_m"], row["cell"] = float(here[0]), float(here[1]), cell
        row["labels"] = "+".join(sorted(lab))
        for j, (col, s) in enumerate(zip(cl.user_columns, ustates)):
            row[f"{col}_state"] = cl.chain_data[j].state_names[s]
        self._monitor(row, lab)
        self._collisions(row, ustates)

    def _monitor(self, row: dict[str, Any], lab: frozenset[str]) -> None:
        """Read the goal and rule monitors: the ``goal`` and ``viol_rule<i>`` columns."""
        cl, t, emit = self.scene, row["time_s"], self.state.emit
        was = self.goal_mon.accepted
        self.goal_mon.read(lab)
        row["goal"] = int(self.goal_mon.accepted)
        if self.goal_mon.accepted and not was:
            self.goal_time = t
            emit("goal_reached", f"goal {cl.goal_dfa.formula!r} accepted")
        for i, m in enumerate(self.rule_mons):
            m.read(lab)
            row[f"viol_rule{i}"] = int(m.flag)
            if m.flag and not self.prev_viol[i]:
                emit("violation", f"rule {cl.rules[i].label!r} violated", logging.WARNING)
            self.prev_viol[i] = m.flag

    def _collisions(self, row: dict[str, Any], ustates: list[int]) -> None:
        """Road users' positions and gaps to the ego footprint, and the ``collision`` column."""
        cl, emit = self.scene, self.state.emit
        ego_poly = cl.footprint.ego_polygon(self.state.x)
        hit_any = False
        for j, (u, col, s) in enumerate(zip(cl.users, cl.user_columns, ustates)):
            pos = u.position()
            if pos is not None:
                row[f"{col}_x_m"], row[f"{col}_y_m"] = float(pos[0]), float(pos[1])
            shape = user_shape(u, cl.footprint, cl.user_poses[j][s] is not None)
            hit = False
            if shape is not None:
                kind, geo = shape
                gap = disc_gap(ego_poly, geo[0], geo[1]) if kind == "disc" else polygon_gap(ego_poly, geo)
                row[f"{col}_gap_m"] = gap
                hit = gap <= 0.0
                if hit and not self.prev_coll[j]:
                    emit("collision", f"ego footprint overlaps {u.name!r}", logging.WARNING)
            self.prev_coll[j] = hit
            hit_any |= hit
        if cl.external is not None:
            extra = cl.external.row()
            row.update(extra)
            if extra.get("sim_collision") and not self.sim_crashed:
                self.sim_crashed = True
                emit("collision", f"the simulator reports a crash: {extra.get('sim_crash_with') or 'unknown'}",
                     logging.WARNING)
            hit_any |= bool(extra.get("sim_collision"))
        row["collision"] = int(hit_any)
