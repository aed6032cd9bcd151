"""Exact, minimal DFAs for co-safe and safety LTL formulas.

:func:`translate` maps a co-safe formula to the DFA of its *good* prefixes and a safety formula
to the DFA of its *bad* prefixes (SPEC §1). Either way ``DFA.final`` is a sink entered after
exactly the shortest such prefix: for a safety formula ``φ`` the bad prefixes of ``φ`` are the
good prefixes of the co-safe ``nnf(!φ)``, so both kinds share one construction.

This module owns :class:`DFA` (its checks, letters, guards, runs, JSON and DOT export),
:func:`translate` and the limits of a translation (:data:`MAX_ATOMS`, :data:`MAX_RESIDUALS`,
:data:`MAX_TRANSITIONS`, :data:`MAX_GUARD_NODES`, :data:`MAX_WORK`, :data:`MAX_FORMULA_NODES`);
the construction lives in :mod:`riskltl.logic.progression`, the decision diagrams of the guards
in :mod:`riskltl.logic.bdd`, guard texts in :mod:`riskltl.logic.guards` and pictures in
:mod:`riskltl.logic.dfa_drawing`.

Construction (see ``docs/ltl.md``): states are residuals of the co-safe NNF formula under
formula progression, kept canonical as positive Boolean functions (antichains of cubes) over
its literals, ``X``- and ``U``-sub-formulas. A residual's successors form a decision diagram
over the atoms (a symbolic letter partition that splits only on the atoms the residual reads),
so no step enumerates the ``2**atoms`` letters. Over the complete residual graph a residual is
*valid* iff no infinite path avoids the residual ``true`` (greatest fixpoint), which decides
good prefixes semantically; all valid residuals form the final sink, then partition
refinement on the diagrams minimises and the states are renumbered in BFS order.

Every limit is checked before or during the work it bounds: the atoms first, the residuals,
guard cubes, diagram nodes and steps while the residual graph grows. Past a limit
:func:`translate` raises a :class:`~riskltl.errors.SpecError` that says what to do (use fewer
atoms per rule, split the rule into several rules).

Examples
--------
>>> dfa = translate("a U b")
>>> dfa.kind, dfa.aps, dfa.num_states
('cosafe', ('a', 'b'), 3)
>>> dfa.run([{"a"}, {"a"}, {"b"}])
[0, 0, 2]
>>> dfa.is_final(2)
True
>>> g = translate("G(p -> !c)")
>>> g.kind, g.num_states, g.is_final(g.step(g.initial, g.letter({"p", "c"})))
('safety', 2, True)
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Literal

import numpy as np

from riskltl.errors import FragmentError, SpecError
from riskltl.logic.dfa_drawing import plot_dfa
from riskltl.logic.formula import Formula, Not, atoms, tree_size
from riskltl.logic.fragments import check_fragment, fragment_offender, is_cosafe
from riskltl.logic.bdd import TransitionDiagram
from riskltl.logic.guards import EXACT_GUARD_ATOMS, cubes_text, guard_text
from riskltl.logic.parser import parse
from riskltl.logic.progression import (
    LEAF_FACTOR,
    TRUE_ID,
    Limits,
    Progression,
    minimise,
    residual_graph,
    valid_states,
)
from riskltl.logic.transform import nnf, simplify

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["DFA", "translate"]

Kind = Literal["cosafe", "safety"]

#: Most atomic propositions per formula. The transitions are guards over the atoms (decision
#: diagrams), so the cost follows the states and guard nodes, not the ``2**atoms`` letters.
MAX_ATOMS = 24
#: Most residuals (DFA states before minimisation) explored before :func:`translate` gives up.
MAX_RESIDUALS = 20_000
#: Most transitions: guard cubes (paths of the states' decision diagrams) of all residuals.
MAX_TRANSITIONS = 1 << 21
#: Most decision-diagram nodes built during a translation (intermediate ones included).
MAX_GUARD_NODES = 1 << 18
#: Most entries of a full table :attr:`DFA.delta` made on demand (states times letters).
MAX_TABLE = 1 << 24
#: Atoms up to which :meth:`DFA.to_json` writes the full table ``delta`` (else ``guards``).
JSON_TABLE_ATOMS = 12
#: Most steps of formula progression (cube operations on residuals; a few seconds).
MAX_WORK = 20_000_000
#: Most nodes of a formula tree given to :func:`translate` (shared sub-trees counted per use).
MAX_FORMULA_NODES = 1_000_000


# --------------------------------------------------------------------------------------------
# DFA
# --------------------------------------------------------------------------------------------


class DFA:
    """A complete deterministic automaton over letters ``0 .. 2**len(aps) - 1``.

    Letter ``k`` has bit ``i`` set iff ``aps[i]`` is true. ``final`` holds the sink states:
    accepting (a good prefix was read) for ``kind="cosafe"``, violating (a bad prefix was
    read) for ``kind="safety"``. The transitions are kept symbolically, as one reduced decision
    diagram per state over the atoms (:attr:`diagram`); the full table :attr:`delta` is made on
    demand, for at most :data:`MAX_TABLE` entries.

    Parameters
    ----------
    formula
        Text of the formula the automaton was built from.
    kind
        ``"cosafe"`` or ``"safety"``.
    aps
        Sorted atomic propositions of the formula.
    initial
        Initial state.
    final
        Final (sink) states.
    delta
        ``int`` array of shape ``(num_states, 2**len(aps))``; ``delta[q, k]`` is the successor
        of ``q`` on letter ``k``. Give either ``delta`` or ``diagram``.
    diagram
        The transitions as a :class:`~riskltl.logic.bdd.TransitionDiagram` over ``len(aps)``
        variables (what :func:`translate` gives).

    Examples
    --------
    >>> dfa = translate("F t")
    >>> dfa.num_states, dfa.initial, sorted(dfa.final)
    (2, 0, [1])
    >>> dfa.delta.tolist()
    [[0, 1], [1, 1]]
    >>> dfa.letter({"t", "unrelated"}), dfa.step(0, 1)
    (1, 1)
    >>> dfa.guards(0)
    [(0, ((1, 0),)), (1, ((1, 1),))]
    """

    __slots__ = ("formula", "kind", "aps", "initial", "final", "diagram", "_delta")

    formula: str
    kind: Kind
    aps: tuple[str, ...]
    initial: int
    final: frozenset[int]
    diagram: TransitionDiagram

    def __init__(self, formula: str, kind: Kind, aps: Iterable[str], initial: int,
                 final: Iterable[int], delta: np.ndarray | None = None,
                 diagram: TransitionDiagram | None = None) -> None:
        if kind not in ("cosafe", "safety"):
            raise SpecError(f"DFA kind must be 'cosafe' or 'safety', got {kind!r}")
        aps = tuple(aps)
        if list(aps) != sorted(set(aps)):
            raise SpecError(f"DFA aps must be sorted and distinct, got {aps!r}")
        table = None
        if (delta is None) == (diagram is None):
            raise SpecError("DFA needs exactly one of delta (a table) or diagram (guards)")
        if delta is not None:
            table = np.array(delta, dtype=np.int64, copy=True)
            n_letters = 2 ** len(aps)
            if table.ndim != 2 or table.shape[1] != n_letters or table.shape[0] < 1:
                raise SpecError(
                    f"DFA delta must have shape (num_states >= 1, {n_letters}), got {table.shape}"
                )
            n = table.shape[0]
            if table.min() < 0 or table.max() >= n:
                raise SpecError(f"DFA delta must hold states in 0..{n - 1}")
            table.setflags(write=False)
            diagram = TransitionDiagram.from_dense(table)
        assert diagram is not None
        _check_diagram(diagram, len(aps))
        n = len(diagram.root)
        final = frozenset(int(q) for q in final)
        if not 0 <= int(initial) < n or any(not 0 <= q < n for q in final):
            raise SpecError(f"DFA initial and final states must lie in 0..{n - 1}")
        for name, value in (("formula", formula), ("kind", kind), ("aps", aps),
                            ("initial", int(initial)), ("final", final), ("diagram", diagram),
                            ("_delta", table)):
            object.__setattr__(self, name, value)

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"DFA is immutable: cannot set {name!r}")

    def __repr__(self) -> str:
        return (f"DFA(formula={self.formula!r}, kind={self.kind!r}, aps={self.aps!r}, "
                f"initial={self.initial}, final={sorted(self.final)}, "
                f"num_states={self.num_states}, guard_nodes={self.diagram.num_nodes})")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DFA):
            return NotImplemented
        return (
            self.formula == other.formula
            and self.kind == other.kind
            and self.aps == other.aps
            and self.initial == other.initial
            and self.final == other.final
            and self.diagram == other.diagram
        )

    def __hash__(self) -> int:
        return hash((self.formula, self.kind, self.aps, self.initial, self.final, self.diagram))

    @property
    def num_states(self) -> int:
        """Number of states."""
        return int(len(self.diagram.root))

    @property
    def num_letters(self) -> int:
        """Number of letters, ``2**len(aps)``."""
        return 1 << len(self.aps)

    @property
    def delta(self) -> np.ndarray:
        """The full, read-only ``int64`` table ``(num_states, 2**len(aps))`` of successors.

        Made from :attr:`diagram` on first use; refused past :data:`MAX_TABLE` entries (use
        :meth:`step`, :meth:`successors_of` or :meth:`guards` instead).
        """
        if self._delta is None:
            size = self.num_states * self.num_letters
            if size > MAX_TABLE:
                raise SpecError(
                    f"the DFA of {self.formula!r} has {self.num_states:,} states over "
                    f"{len(self.aps)} atoms: its full table would have {size:,} entries (at most "
                    f"{MAX_TABLE:,}); use step(), successors_of() or guards() instead"
                )
            table = self.diagram.dense()
            table.setflags(write=False)
            object.__setattr__(self, "_delta", table)
        return self._delta

    def letter(self, props: Iterable[str]) -> int:
        """The letter of a set of true propositions; those not in ``aps`` are ignored.

        A single string counts as one proposition name.

        Examples
        --------
        >>> translate("a U b").letter(["b", "zzz"])
        2
        """
        if isinstance(props, str):
            props = (props,)
        k = 0
        for i, p in enumerate(self.aps):
            if p in props:
                k |= 1 << i
        return k

    def letter_props(self, letter: int) -> frozenset[str]:
        """The propositions true in ``letter`` (inverse of :meth:`letter`).

        Examples
        --------
        >>> sorted(translate("a U b").letter_props(3))
        ['a', 'b']
        """
        return frozenset(p for i, p in enumerate(self.aps) if letter >> i & 1)

    def step(self, q: int, letter: int) -> int:
        """Successor of state ``q`` on ``letter`` (follows the state's guards, at most
        ``len(aps)`` tests)."""
        if not 0 <= q < self.num_states:
            raise SpecError(f"state must lie in 0..{self.num_states - 1}, got {q}")
        if not 0 <= letter < self.num_letters:
            raise SpecError(f"letter must lie in 0..{self.num_letters - 1}, got {letter}")
        dg = self.diagram
        u = int(dg.root[q])
        while u >= 0:
            u = int(dg.hi[u]) if letter >> int(dg.var[u]) & 1 else int(dg.lo[u])
        return ~u

    def successors_of(self, q: np.ndarray, letters: np.ndarray) -> np.ndarray:
        """Successors of the states ``q`` on ``letters`` (arrays of one shape), vectorised over
        the guards; no table over all letters is made.

        Examples
        --------
        >>> translate("a U b").successors_of(np.array([0, 0, 0]), np.array([0, 1, 2])).tolist()
        [1, 0, 2]
        """
        return self.diagram.evaluate(q, letters)

    def guards(self, q: int) -> list[tuple[int, tuple[tuple[int, int], ...]]]:
        """The outgoing guards of state ``q``: ``(target, cubes)`` per successor, in the order of
        the smallest letter reaching each; a cube ``(care, value)`` holds the letters ``k`` with
        ``k & care == value``. The cubes of a state are disjoint and cover every letter.

        Examples
        --------
        >>> translate("a U b").guards(0)  # 0 -> 1 on !a & !b, 0 -> 0 on a & !b, 0 -> 2 on b
        [(1, ((3, 0),)), (0, ((3, 1),)), (2, ((2, 2),))]
        """
        if not 0 <= q < self.num_states:
            raise SpecError(f"state must lie in 0..{self.num_states - 1}, got {q}")
        out: dict[int, list[tuple[int, int]]] = {}
        for care, value, r in self.diagram.paths(q):
            out.setdefault(r, []).append((care, value))
        return [(r, tuple(c)) for r, c in out.items()]

    def run(self, word: Iterable[Iterable[str]]) -> list[int]:
        """States after each letter of ``word``: ``[δ(q0, w0), δ(δ(q0, w0), w1), ...]``.

        Examples
        --------
        >>> translate("X X a").run([set(), set(), {"a"}, set()])
        [1, 2, 4, 4]
        """
        q = self.initial
        out = []
        for props in word:
            q = self.step(q, self.letter(props))
            out.append(q)
        return out

    def is_final(self, q: int) -> bool:
        """Whether ``q`` is a final (sink) state."""
        return q in self.final

    # ---- export ------------------------------------------------------------------------

    def to_json(self) -> dict:
        """A JSON-serialisable dict with keys ``formula, kind, aps, initial, final`` and either
        ``delta`` (the full table, up to :data:`JSON_TABLE_ATOMS` atoms) or ``guards`` (per
        state, ``[target, [[care, value], ...]]`` pairs as in :meth:`guards`).

        Examples
        --------
        >>> translate("F t").to_json()
        {'formula': 'F t', 'kind': 'cosafe', 'aps': ['t'], 'initial': 0, 'final': [1], 'delta': [[0, 1], [1, 1]]}
        """
        out = {
            "formula": self.formula,
            "kind": self.kind,
            "aps": list(self.aps),
            "initial": self.initial,
            "final": sorted(self.final),
        }
        if len(self.aps) <= JSON_TABLE_ATOMS:
            out["delta"] = self.delta.tolist()
        else:
            out["guards"] = [[[r, [list(c) for c in cubes]] for r, cubes in self.guards(q)]
                             for q in range(self.num_states)]
        return out

    @classmethod
    def from_json(cls, data: dict) -> "DFA":
        """Inverse of :meth:`to_json`.

        Examples
        --------
        >>> d = translate("a U b")
        >>> DFA.from_json(d.to_json()) == d
        True
        """
        try:
            base = dict(formula=data["formula"], kind=data["kind"], aps=tuple(data["aps"]),
                        initial=data["initial"], final=frozenset(data["final"]))
            if "guards" in data and "delta" not in data:
                return cls(**base, diagram=_diagram_of_guards(data["guards"], len(base["aps"])))
            return cls(**base, delta=np.asarray(data["delta"], dtype=np.int64).reshape(
                len(data["delta"]), 2 ** len(data["aps"])))
        except KeyError as exc:
            raise SpecError(f"DFA JSON lacks the key {exc.args[0]!r}") from None

    def edges(self) -> dict[tuple[int, int], list[int]]:
        """Letters of each edge ``(source, target)``, merged per target, in state order
        (enumerates the letters: refused past :data:`MAX_TABLE` table entries)."""
        table = self.delta
        out: dict[tuple[int, int], list[int]] = {}
        for q in range(self.num_states):
            for k, r in enumerate(table[q].tolist()):
                out.setdefault((q, r), []).append(k)
        return dict(sorted(out.items()))

    def edge_guards(self, states: Iterable[int] | None = None) -> dict[tuple[int, int], str]:
        """The guard text of each edge ``(source, target)`` (of the sources ``states``, default
        all), in state order: a minimal sum of products
        (:func:`~riskltl.logic.guards.guard_text`) up to
        :data:`~riskltl.logic.guards.EXACT_GUARD_ATOMS` atoms, else the diagram's cubes with
        adjacent ones merged (:func:`~riskltl.logic.guards.cubes_text`); no letters are
        enumerated then.

        Examples
        --------
        >>> translate("a U b").edge_guards([0])
        {(0, 0): 'a & !b', (0, 1): '!a & !b', (0, 2): 'b'}
        """
        if states is not None:
            return {(q, r): self._guard_text(q, r, cubes) for q in sorted(set(states))
                    for r, cubes in sorted(self.guards(q))}
        if len(self.aps) <= EXACT_GUARD_ATOMS:
            return {e: guard_text(ks, self.aps) for e, ks in self.edges().items()}
        st, care, value, target = self.diagram.all_paths()
        order = np.lexsort((target, st))  # stable: paths of one edge stay in letter order
        cubes: dict[tuple[int, int], list[tuple[int, int]]] = {}
        for q, r, c, v in zip(st[order].tolist(), target[order].tolist(),
                              care[order].tolist(), value[order].tolist()):
            cubes.setdefault((q, r), []).append((c, v))
        return {e: cubes_text(cs, self.aps) for e, cs in cubes.items()}

    def _guard_text(self, q: int, r: int, cubes: tuple[tuple[int, int], ...]) -> str:
        """The text of edge ``q -> r`` given its cubes, as :meth:`edge_guards` writes it."""
        if len(self.aps) > EXACT_GUARD_ATOMS:
            return cubes_text(cubes, self.aps)
        full = self.num_letters - 1
        letters = [k for k in range(self.num_letters)
                   if any(k & c == v for c, v in cubes) and k <= full]
        return guard_text(letters, self.aps)

    def to_dot(self) -> str:
        """Graphviz DOT text; edges are merged per target and labelled with a guard.

        Examples
        --------
        >>> print(translate("a U b").to_dot())  # doctest: +NORMALIZE_WHITESPACE
        digraph DFA {
          label="a U b (cosafe)";
          rankdir=LR;
          node [shape=circle];
          __start [shape=point, label=""];
          __start -> 0;
          2 [shape=doublecircle];
          0 -> 0 [label="a & !b"];
          0 -> 1 [label="!a & !b"];
          0 -> 2 [label="b"];
          1 -> 1 [label="true"];
          2 -> 2 [label="true"];
        }
        """

        def esc(s: str) -> str:
            return s.replace("\\", "\\\\").replace('"', '\\"')

        lines = [
            "digraph DFA {",
            f'  label="{esc(self.formula)} ({self.kind})";',
            "  rankdir=LR;",
            "  node [shape=circle];",
            '  __start [shape=point, label=""];',
            f"  __start -> {self.initial};",
        ]
        lines += [f"  {q} [shape=doublecircle];" for q in sorted(self.final)]
        for (q, r), text in self.edge_guards().items():
            lines.append(f'  {q} -> {r} [label="{esc(text)}"];')
        lines.append("}")
        return "\n".join(lines)

    def plot(self, ax=None) -> "Figure":
        """Draw the automaton with matplotlib (circular layout) and return the Figure.

        States lie on a circle; final states get a double circle, the initial state an
        incoming arrow, and each edge its guard.
        """
        return plot_dfa(self, ax)

    def draw(self, path: str | Path) -> Path:
        """Write a picture of the automaton; the format (``.png``, ``.svg``, ``.pdf``) follows
        the suffix of ``path``. Uses matplotlib only.

        Returns
        -------
        Path
            ``path``.
        """
        path = Path(path)
        fmt = path.suffix.lower().lstrip(".")
        if fmt not in ("png", "svg", "pdf"):
            raise SpecError(f"draw path must end in .png, .svg or .pdf, got {str(path)!r}")
        fig = self.plot()
        fig.savefig(path, format=fmt, dpi=150, bbox_inches="tight")
        return path


# --------------------------------------------------------------------------------------------
# Translation
# --------------------------------------------------------------------------------------------


def _check_nodes(f: Formula) -> None:
    """Refuse a tree past :data:`MAX_FORMULA_NODES` nodes (a parsed text never is one: its
    nodes are fewer than its characters)."""
    if tree_size(f, cap=MAX_FORMULA_NODES) > MAX_FORMULA_NODES:
        raise SpecError(
            f"formula too large to translate: more than {MAX_FORMULA_NODES:,} nodes "
            f"(counting shared sub-formulas once per use); split the rule into several rules"
        )


def _check_atoms(f: Formula) -> tuple[str, ...]:
    """The sorted atoms of ``f``, after refusing more than :data:`MAX_ATOMS` of them (before
    any work on the formula)."""
    aps = tuple(sorted(atoms(f)))
    if len(aps) > MAX_ATOMS:
        shown = ", ".join(aps[:8]) + (", ..." if len(aps) > 8 else "")
        raise SpecError(
            f"formula uses {len(aps)} atoms ({shown}): a rule may use at most {MAX_ATOMS} "
            f"atoms (each state's guards may split on all of them); "
            f"split the rule into several rules with fewer atoms each"
        )
    return aps


def translate(formula: str | Formula, kind: Kind | None = None) -> DFA:
    """Translate a co-safe or safety formula into its exact, minimal, complete DFA.

    Parameters
    ----------
    formula
        Formula text or tree.
    kind
        ``"cosafe"``: final = accepting sink, entered after exactly the shortest good prefix.
        ``"safety"``: final = violating sink, entered after exactly the shortest bad prefix.
        ``None``: co-safe if the formula is syntactically co-safe, else safety if it is
        syntactically safe.

    Returns
    -------
    DFA
        States numbered in BFS order from the initial state 0 (letters in increasing order).

    Raises
    ------
    SpecError
        On malformed text; on a formula past the limits (:data:`MAX_ATOMS` atoms,
        :data:`MAX_RESIDUALS` residuals, :data:`MAX_TRANSITIONS` transitions,
        :data:`MAX_WORK` steps of progression, :data:`MAX_FORMULA_NODES` nodes), with a
        message that says what to do.
    FragmentError
        When the formula lies outside the requested fragment (or outside both for ``None``),
        naming the offending sub-formula.

    Examples
    --------
    >>> translate("G(a -> X b)").num_states
    3
    >>> d = translate("a & (F b | X F !b)")  # good after the first letter {a}: decided exactly
    >>> d.num_states, [d.is_final(q) for q in d.run([{"a"}])]
    (3, [True])
    >>> translate("G(p -> !c) & F t")
    Traceback (most recent call last):
    ...
    riskltl.errors.FragmentError: `G(p -> !c) & F t` is neither co-safe nor safety. ...
    """
    if isinstance(formula, str):
        text: str | None = formula
        f = parse(formula)
    elif isinstance(formula, Formula):
        text = None
        f = formula
        _check_nodes(f)
    else:
        raise SpecError(f"expected a formula or its text, got {type(formula).__name__}")
    shown = text if text is not None else str(f)
    if kind is None:
        cs = fragment_offender(f, "cosafe", text=text)
        sf = fragment_offender(f, "safety", text=text)
        if cs is None:
            kind = "cosafe"
        elif sf is None:
            kind = "safety"
        else:
            (_, r1, c1), (_, r2, c2) = cs, sf
            cols = [c for c in (c1, c2) if c is not None]
            raise FragmentError(
                f"`{shown}` is neither co-safe nor safety. {r1}. {r2}",
                formula=shown,
                column=min(cols) if cols else None,
            )
    elif kind in ("cosafe", "safety"):
        check_fragment(f, kind, text=text)
    else:
        raise SpecError(f"kind must be 'cosafe', 'safety' or None, got {kind!r}")

    aps = _check_atoms(f)
    target = f if kind == "cosafe" else Not(f)
    body = nnf(simplify(target))
    if not is_cosafe(body):  # pragma: no cover - simplify keeps the fragment
        body = nnf(target)
    limits = Limits(MAX_RESIDUALS, MAX_TRANSITIONS, MAX_GUARD_NODES, MAX_WORK)
    pr = Progression(body, aps, MAX_WORK, MAX_GUARD_NODES, LEAF_FACTOR * MAX_RESIDUALS)
    states, roots, src, dst = residual_graph(pr, limits)
    valid = valid_states(np.array(states) == TRUE_ID, src, dst)
    diagram, initial, final = minimise(pr, states, roots, valid)
    return DFA(formula=shown, kind=kind, aps=aps, initial=initial, final=final, diagram=diagram)


def _check_diagram(dg: TransitionDiagram, n_vars: int) -> None:
    """Refuse a transition diagram that is not a complete DFA over ``n_vars`` atoms."""
    if not isinstance(dg, TransitionDiagram):
        raise SpecError(f"DFA diagram must be a TransitionDiagram, got {type(dg).__name__}")
    n = len(dg.root)
    if dg.n_vars != n_vars or n < 1:
        raise SpecError(f"DFA diagram must have >= 1 state over {n_vars} atoms, got {n} "
                        f"states over {dg.n_vars}")
    kids = np.concatenate([dg.lo, dg.hi, dg.root])
    leaves = ~kids[kids < 0]
    if leaves.size and leaves.max() >= n:
        raise SpecError(f"DFA diagram must hold states in 0..{n - 1}")
    if dg.var.size and (dg.var.min() < 0 or dg.var.max() >= n_vars):
        raise SpecError(f"DFA diagram must test atoms 0..{n_vars - 1}")
    for child in (dg.lo, dg.hi):
        inner = child >= 0
        if (dg.var[child[inner]] >= dg.var[inner]).any():
            raise SpecError("DFA diagram must test lower atoms below higher ones")


def _diagram_of_guards(guards: list, n_vars: int) -> TransitionDiagram:
    """The diagram of per-state ``[target, [[care, value], ...]]`` guards (as in
    :meth:`DFA.to_json`), after checking that each state's cubes are disjoint and complete."""
    from riskltl.logic.bdd import Diagrams

    dd = Diagrams(n_vars)
    roots = []
    undefined = len(guards)  # leaf of the letters no cube has covered yet

    def union(a: int, b: int) -> int:
        if a != undefined and b != undefined:
            raise SpecError(f"DFA guards of a state overlap (letters to both {a} and {b})")
        return a if a != undefined else b

    for q, edges in enumerate(guards):
        root, covered = None, 0
        for target, cubes in edges:
            for care, value in cubes:
                cube = ~int(target)
                for v in range(n_vars):  # lowest atom at the bottom
                    if care >> v & 1:
                        cube = dd.mk(v, ~undefined, cube) if value >> v & 1 else dd.mk(v, cube, ~undefined)
                root = cube if root is None else dd.apply(root, cube, union, {}, None, undefined)
                covered += 1 << (n_vars - int(care).bit_count())
        if root is None or covered != 1 << n_vars or undefined in dd.leaves(root):
            raise SpecError(f"DFA guards of state {q} must be disjoint cubes covering all "
                            f"{1 << n_vars} letters")
        roots.append(root)
    var, lo, hi = dd.arrays()
    return TransitionDiagram(n_vars, var, lo, hi, roots)

