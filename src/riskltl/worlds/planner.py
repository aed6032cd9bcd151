"""The decision: product state, (re-)solve, move and the reference it becomes.

This module owns :class:`Planner`, the deciding stage of one closed-loop run. At each decision
the planner's automata read the composed state (:meth:`Product.first_code` /
:meth:`Product.advance`) and give the product state; a composed state outside the product
rebuilds it from there without losing automaton progress. The policy is re-solved whenever the
product state changed; an infeasible result carries the minimum-risk policy, an exception falls
back to :func:`riskltl.mdp.solvers.evaluation.min_risk`'s action. The chosen move becomes the MPC's
reference (:class:`riskltl.worlds.reference.References`).
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any

import numpy as np

from riskltl.mdp.product import Product, build_product
from riskltl.mdp.solvers import evaluation as _evaluation
from riskltl.worlds.run_state import RunState
from riskltl.worlds.scene import LoopScene

__all__ = ["Planner"]


class Planner:
    """The planner's state in one run: the product, the automata's code, the last solution."""

    def __init__(self, scene: LoopScene, state: RunState, rng_decision: np.random.Generator) -> None:
        self.scene, self.state = scene, state
        self.rng_decision = rng_decision
        self.nr = len(scene.rules)
        self.prod: Product | None = None
        self.prod_id = 0
        self.code: int | None = None
        self.z: int | None = None
        self.last_key: tuple[int, int] | None = None
        self.result: Any = None
        self.q_states: tuple[int, tuple[int, ...]] | None = None
        self.kw = scene.synthesis.solve_kwargs()
        self.gamma = float(scene.synthesis.gamma)

    def build(self, world_flat: int, code: int | None = None) -> None:
        """(Re)build the product from composed state ``world_flat`` (and automaton ``code``)."""
        cl, stats = self.scene, self.state.stats
        t0 = time.perf_counter()
        self.prod = build_product(cl.world, cl.goal_dfa, cl.rules, cost=cl.synthesis.cost,  # type: ignore[arg-type]
                                  initial_world=int(world_flat), initial_code=code)
        stats.build_ms.append((time.perf_counter() - t0) * 1e3)
        self.prod_id += 1
        stats.sizes.append(self.prod.num_states)

    def decide(self, row: dict[str, Any], cell: int, ustates: list[int]) -> None:
        """Product state, (re-)solve, move and reference (see the module docstring)."""
        cl, st, stats = self.scene, self.state, self.state.stats
        prod = self._locate(cl.world.index(cell, *ustates))
        z = self.z
        assert z is not None
        self.q_states = prod.automaton_states(z)
        for i, v in enumerate(prod.violations(z)):
            stats.viol_decisions[i] += int(v)
        lp_ms = self._solve(prod, z)
        a, V, R = self._action(prod, z)
        a = self._committed(a, cell)
        stats.counts["decisions"] += 1
        st.ref, note = cl.references.move_reference(a, cell, st.x)
        if note:
            st.emit("move_off_map", note, logging.WARNING)
        st.move_name = cl.grid.move_names[a]
        row.update({"decision": 1, "z": z, "move": st.move_name, "V": V, "R": R, "lp_ms": lp_ms,
                    "q_goal": self.q_states[0]})
        for i in range(self.nr):
            row[f"q_rule{i}"] = self.q_states[1][i]
        if R is not None and math.isfinite(R):
            stats.risks.append(R)
        if V is not None and math.isfinite(V):
            stats.values.append(V)

    def _locate(self, world_flat: int) -> Product:
        """Advance the automata on ``world_flat`` and set the product state :attr:`z`,
        rebuilding the product when the state lies outside it."""
        prod = self.prod
        assert prod is not None
        code = prod.first_code(world_flat) if self.code is None else prod.advance(self.code, world_flat)
        zi = prod.index(world_flat, code)
        if zi is None:
            old = code
            self.build(world_flat, code)
            prod = self.prod
            assert prod is not None
            self.state.stats.counts["rebuilds"] += 1
            zi = prod.initial
            code = int(prod.automaton_code[zi])
            self.state.emit("rebuild", f"composed state {world_flat} with automaton code {old} is outside the product; "
                                       f"rebuilt from it: {prod.num_states} states", logging.WARNING)
        self.code, self.z = code, int(zi)
        return prod

    def _solve(self, prod: Product, z: int) -> float | None:
        """Re-solve from ``z`` when the product state changed; the LP time [ms] or None."""
        cl, st, stats = self.scene, self.state, self.state.stats
        key = (self.prod_id, z)
        lp_ms = None
        if key != self.last_key or self.result is None:
            self.last_key = key
            t0 = time.perf_counter()
            try:
                self.result = cl.solve_fn(prod, initial=z, **self.kw)
                lp_ms = (time.perf_counter() - t0) * 1e3
                stats.lp_ms.append(lp_ms)
                stats.counts["solves"] += 1
                if getattr(self.result, "status", None) == "infeasible":
                    stats.counts["lp_infeasible"] += 1
                    st.emit("lp_infeasible", f"least risk {float(self.result.min_risk):.4g} exceeds the bound; "
                                             "taking the minimum-risk policy", logging.WARNING)
            except Exception as exc:  # the LP must never stop the drive
                lp_ms = (time.perf_counter() - t0) * 1e3
                self.result = None
                stats.counts["lp_error"] += 1
                st.emit("lp_error", f"solve raised {type(exc).__name__}: {exc}; taking the minimum-risk action",
                        logging.WARNING)
        return lp_ms

    def _committed(self, a: int, cell: int) -> int:
        """With ``LoopConfig.commit_moves``: where the policy mixes "stay" with moves but the car,
        braking at ``comfort_decel_mps2``, would come to rest outside ``cell``, the most likely of
        the mixed moves instead of "stay" (a moving car cannot stay in a cell it is leaving)."""
        cl, st = self.scene, self.state
        names = cl.grid.move_names
        if not cl.loop.commit_moves or self.result is None or names[a] != "stay" or self.z is None:
            return a
        v = max(0.0, float(st.x[3]))
        d = v * v / (2.0 * cl.loop.comfort_decel_mps2)
        p = cl.references.ego_point(st.x)
        if int(cl.grid.cell_of(p[0] + d * math.cos(float(st.x[2])), p[1] + d * math.sin(float(st.x[2])))) == cell:
            return a
        dist = self.result.action_distribution(self.z)
        moves = {b: w for b, w in dist.items() if names[b] != "stay" and self.prod.available[self.z, b]}  # type: ignore[union-attr]
        if not moves:
            return a
        st.stats.counts["committed"] = st.stats.counts.get("committed", 0) + 1
        return max(moves, key=lambda b: (moves[b], -b))

    def _action(self, prod: Product, z: int) -> tuple[int, float | None, float | None]:
        """``(move, V, R)``: the policy's move at ``z``, or the minimum-risk action as a fallback."""
        cl, st, stats = self.scene, self.state, self.state.stats
        a: int | None = None
        V = R = None
        if self.result is not None:
            try:
                res = self.result
                a = int(res.action(z, self.rng_decision) if cl.loop.decision_rule == "sample" else res.action(z))
                V, R = float(res.value), float(res.risk)
                if not prod.available[z, a]:
                    stats.counts["unavailable_action"] += 1
                    st.emit("unavailable_action", f"the policy chose unavailable move {a}; taking the minimum-risk "
                                                  "action", logging.WARNING)
                    a = None
            except Exception as exc:
                stats.counts["lp_error"] += 1
                st.emit("lp_error", f"reading the policy raised {type(exc).__name__}: {exc}; taking the "
                                    "minimum-risk action", logging.WARNING)
                self.result, a = None, None
        if a is None:
            mr_v, mr_a = _evaluation.min_risk(prod, self.gamma)  # if this raises too: safe stop
            a, V, R = int(mr_a[z]), None, float(mr_v[z])
        return a, V, R
