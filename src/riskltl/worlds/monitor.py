"""Monitors: a DFA read at every control step, for the reported goal time and rule violations.

This module owns :class:`Monitor`, the observer the closed loop runs beside the planner's
product: the goal's co-safe automaton and each rule's safety automaton read the observed label
of every ``dt_s`` row (per-step semantics for rules, SPEC §3).
"""

from __future__ import annotations

import numpy as np

from riskltl.logic.automaton import DFA

__all__ = ["Monitor"]


class Monitor:
    """A DFA read at every control step; for rules, per-step semantics (SPEC §3)."""

    def __init__(self, dfa: DFA, rule: bool):
        self.dfa = dfa
        self.rule = rule
        self.q: int | None = None
        self.flag = False
        self.final = np.zeros(dfa.num_states, dtype=bool)
        self.final[list(dfa.final)] = True

    def read(self, labels: frozenset[str]) -> None:
        letter = self.dfa.letter(labels)
        src = self.dfa.initial if self.q is None else self.q
        nxt = self.dfa.step(src, letter)
        if self.rule and self.final[nxt]:
            self.flag = True  # the letter would enter the violating sink: count it, ignore it
            self.q = src
        else:
            self.flag = False
            self.q = nxt

    @property
    def accepted(self) -> bool:
        return self.q is not None and bool(self.final[self.q])
