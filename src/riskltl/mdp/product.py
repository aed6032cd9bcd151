"""The product MDP of the composed world with the goal DFA and one monitor per rule.

A product state is ``z = (s̄, q_cs, q_1, …, q_m)`` (SPEC §2). The first state reads its own
label, ``q(0) = δ(q_init, L(s̄_0))``; each later step reads the label of the state it enters.
Only states reachable from ``z_0`` are built, layer by layer, with vectorised numpy over the
whole frontier (no Python loop over states, actions or successors).

Cost semantics (SPEC §3):

``"per-step"`` (default, minimum violation)
    When a letter would send rule ``i``'s monitor into its violating sink, the monitor ignores
    the letter, the state is flagged as violating rule ``i``, and ``c_i`` is charged there.
``"absorbing"``
    Once violated, the monitor stays in its sink ``D_i`` and ``c_i`` is charged at every step.

A rule's severity is a constant ``severity`` [cost units] optionally graded by a ``field``: a
weight ``w(s̄) ∈ [0, 1]`` over composed states (e.g. the overlap of two risk fields). The cost
of rule ``i`` at ``z`` is ``severity_i`` where ``z`` violates it and ``severity_i · w_i(s̄)``
elsewhere (a near miss costs a graded amount, a hit the full severity).

Examples
--------
>>> import numpy as np
>>> from riskltl.mdp.model import MDP
>>> line = np.zeros((3, 2, 3))           # a corridor 0 - 1 - 2, actions stay / right
>>> for s in range(3):
...     line[s, 0, s] = 1.0
...     line[s, 1, min(s + 1, 2)] = 1.0
>>> ego = MDP.from_tensor(line, labels=[[], ["o"], ["t"]])
>>> prod = build_product(ego, "F t", [Rule("G !o", severity=2.0)])
>>> prod.num_states, int(prod.goal.sum()), float(prod.cost.max())
(3, 1, 2.0)
"""

from __future__ import annotations

import time
import dataclasses
from dataclasses import dataclass, field
from typing import Any, Callable, Literal, Sequence

import numpy as np
import scipy.sparse as sp

from riskltl.logic.automaton import DFA, translate
from riskltl.errors import ModelError
from riskltl.mdp.model import _ATOM, MDP, ComposedMDP, compose

__all__ = ["Rule", "Product", "build_product", "MAX_COST"]

MAX_COST = 1e12
"""Largest state cost or severity accepted [cost units]: discounted sums of it stay far from overflow
and within the LP solvers' numerical range."""

CostSemantics = Literal["per-step", "absorbing"]
FieldLike = np.ndarray | Callable[..., np.ndarray] | None


@dataclass(frozen=True)
class Rule:
    """A safety rule with its severity.

    Parameters
    ----------
    formula
        A syntactically safe LTL formula, e.g. ``"G(p -> !c)"``.
    severity
        Cost ``c_i ≥ 0`` of one violating step (or of each step in the sink, ``absorbing``), or
        a grade per atom, ``{"v": 10, "v_swept": 2}``: a violating step then costs the largest
        grade among the listed atoms that hold in the state it enters (the full ``max`` grade if
        none of them holds). After construction ``severity`` is the largest grade and
        :attr:`grades` the sorted ``(atom, cost)`` pairs (empty for a constant severity).
    name
        Short name for tables and traces; defaults to the formula.
    field
        Optional weight ``w(s̄) ∈ [0, 1]`` over composed states: an array of shape
        ``ComposedMDP.shape`` (or flat), or a callable ``f(ego, env_1, …) -> weights`` taking
        integer index arrays. Non-violating states cost ``severity · w``.

    Examples
    --------
    >>> Rule("G !c", 5.0).label
    'G !c'
    >>> r = Rule("G !(v | v_swept)", {"v": 10, "v_swept": 2})   # the paper's graded collision rule
    >>> r.severity, r.grades
    (10.0, (('v', 10.0), ('v_swept', 2.0)))
    """

    formula: str
    severity: float
    name: str | None = None
    field: Any = None
    grades: tuple[tuple[str, float], ...] = dataclasses.field(init=False, default=())

    def __post_init__(self) -> None:
        if isinstance(self.severity, dict):
            self._set_grades(self.severity)
            return
        try:
            sev = float(self.severity)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"Rule {self.formula!r}: severity must be a number, got {self.severity!r}") from exc
        if not np.isfinite(sev) or sev < 0 or sev > MAX_COST:
            raise ModelError(
                f"Rule {self.formula!r}: severity must be finite, >= 0 and <= {MAX_COST:g}, got {self.severity!r}"
            )
        object.__setattr__(self, "severity", sev)

    def _set_grades(self, grades: dict[Any, Any]) -> None:
        if not grades:
            raise ModelError(f"Rule {self.formula!r}: a graded severity needs at least one atom, got {{}}")
        out = []
        for atom, value in grades.items():
            if not isinstance(atom, str) or not _ATOM.match(atom) or atom in ("true", "false"):
                raise ModelError(f"Rule {self.formula!r}: severity grade key {atom!r} is not an atom "
                                 "(expected a name matching [a-z][a-z0-9_]*)")
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise ModelError(f"Rule {self.formula!r}: severity grade {atom!r} must be a number, got {value!r}")
            v = float(value)
            if not np.isfinite(v) or v < 0 or v > MAX_COST:
                raise ModelError(f"Rule {self.formula!r}: severity grade {atom!r} must be finite, >= 0 and "
                                 f"<= {MAX_COST:g}, got {value!r}")
            out.append((atom, v))
        out.sort()
        object.__setattr__(self, "grades", tuple(out))
        object.__setattr__(self, "severity", max(v for _, v in out))

    @property
    def label(self) -> str:
        """Name used in tables."""
        return self.name or self.formula


def _local_letters(masks: np.ndarray, aps: Sequence[str], pos: dict[str, int]) -> np.ndarray:
    out = np.zeros(masks.shape, dtype=np.int64)
    for j, a in enumerate(aps):
        out |= ((masks >> pos[a]) & 1) << j
    return out


@dataclass
class _Monitor:
    """One automaton inside the product: its local states and how a label moves them.

    The goal and ``absorbing`` rules use the DFA's states as local states; a ``per-step`` rule
    uses ``2*q + flag`` (a letter into the violating sink is ignored and flagged). Steps follow
    the DFA's guards (:meth:`~riskltl.logic.automaton.DFA.successors_of`); no table over all
    ``2**|aps|`` letters is made.
    """

    dfa: DFA
    size: int
    violating: np.ndarray  # (size,) bool: the state is charged (all False for the goal)
    accepting: np.ndarray  # (size,) bool: goal reached (all False for rules)
    flagged: bool  # local state 2*q + flag (per-step rule)
    initial_local: int
    final: np.ndarray  # (num_states,) bool: the DFA's final states

    def step(self, local: np.ndarray, masks: np.ndarray, pos: dict[str, int]) -> np.ndarray:
        """Local states after reading the world labels ``masks`` from ``local``."""
        q = local >> 1 if self.flagged else local
        r = self.dfa.successors_of(q, _local_letters(masks, self.dfa.aps, pos))
        if self.flagged:
            return np.where(self.final[r], 2 * q + 1, 2 * r)
        return r

    def table(self, masks: np.ndarray, pos: dict[str, int]) -> np.ndarray:
        """``(size, len(masks))``: the local state after each label from each local state."""
        q = np.arange(self.dfa.num_states, dtype=np.int64)
        qq = np.repeat(q, masks.size)
        mm = np.tile(masks, q.size)
        local = 2 * qq if self.flagged else qq
        out = self.step(local, mm, pos).reshape(q.size, masks.size)
        return np.repeat(out, 2, axis=0) if self.flagged else out  # the flag does not matter


def _final_mask(dfa: DFA) -> np.ndarray:
    final = np.zeros(dfa.num_states, dtype=bool)
    final[list(dfa.final)] = True
    return final


def _goal_monitor(dfa: DFA) -> _Monitor:
    final = _final_mask(dfa)
    return _Monitor(dfa, dfa.num_states, np.zeros(dfa.num_states, dtype=bool), final, False,
                    dfa.initial, final)


def _rule_monitor(dfa: DFA, semantics: CostSemantics) -> _Monitor:
    Q = dfa.num_states
    final = _final_mask(dfa)
    if semantics == "absorbing":
        return _Monitor(dfa, Q, final, np.zeros(Q, dtype=bool), False, dfa.initial, final)
    violating = np.zeros(2 * Q, dtype=bool)
    violating[1::2] = True
    return _Monitor(dfa, 2 * Q, violating, np.zeros(2 * Q, dtype=bool), True, 2 * dfa.initial, final)


@dataclass(eq=False)
class Product:
    """The reachable product MDP ``P = (Z, z0, A, T̂, G, c)``.

    Attributes
    ----------
    world
        The composed model ``M̄``.
    goal_dfa, rule_dfas, rules
        The automata and rules it was built from.
    cost_semantics
        ``"per-step"`` or ``"absorbing"``.
    transitions
        ``csr_array`` of shape ``(N*A, N)``; row ``z*A + a`` is the successor distribution.
    available
        ``(N, A)`` bool, actions with successors.
    world_state
        ``(N,)`` flat composed state ``s̄`` of each product state.
    automaton_code
        ``(N,)`` mixed-radix code of ``(q_cs, q_1, …)`` (see :meth:`automaton_states`).
    goal
        ``(N,)`` bool, ``z ∈ G``.
    cost
        ``(N,)`` ``c(z)`` [cost units]; ``rule_cost[:, i]`` is rule ``i``'s part.
    initial
        Index of ``z0`` (always 0).
    build_s
        Build time [s].
    status
        ``"ok"``.
    """

    world: ComposedMDP
    goal_dfa: DFA
    rule_dfas: tuple[DFA, ...]
    rules: tuple[Rule, ...]
    cost_semantics: CostSemantics
    transitions: sp.csr_array
    available: np.ndarray
    world_state: np.ndarray
    automaton_code: np.ndarray
    goal: np.ndarray
    cost: np.ndarray
    rule_cost: np.ndarray
    build_s: float
    _monitors: list[_Monitor] = field(repr=False)
    _radix: np.ndarray = field(repr=False)
    _pos: dict[str, int] = field(repr=False)
    _lookup: Any = field(repr=False, default=None)
    initial: int = 0
    status: str = "ok"

    @classmethod
    def explicit(cls, mdp: MDP, goal: Sequence[int] | np.ndarray, cost: Sequence[float] | np.ndarray) -> "Product":
        """Wrap an explicit MDP with a goal set and a state cost as a product (no automata).

        Parameters
        ----------
        mdp
            The MDP; its states are the product states, in the same order.
        goal
            Indices of the goal states ``G``.
        cost
            ``c(z) ≥ 0`` for every state [cost units].

        Examples
        --------
        >>> m = MDP([[0, 1], [0, 1]], num_actions=1)
        >>> Product.explicit(m, goal=[1], cost=[0.5, 0.0]).goal.tolist()
        [False, True]
        """
        n = mdp.num_states
        g = np.zeros(n, dtype=bool)
        goal_idx = np.asarray(goal)
        if goal_idx.size and (goal_idx.dtype.kind not in "iu" or goal_idx.min() < 0 or goal_idx.max() >= n):
            raise ModelError(f"goal: expected state indices in [0, {n - 1}], got {goal_idx.tolist()}")
        g[goal_idx.astype(np.int64)] = True
        c = np.asarray(cost, dtype=float)
        if c.shape != (n,):
            raise ModelError(f"cost: expected {n} values (one per state), got shape {c.shape}")
        bad = ~np.isfinite(c) | (c < 0) | (c > MAX_COST)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ModelError(f"cost: values must be finite, >= 0 and <= {MAX_COST:g}; state {i} has {float(c[i])!r}")
        world = compose(mdp)
        return cls(
            world=world, goal_dfa=None, rule_dfas=(), rules=(), cost_semantics="per-step",  # type: ignore[arg-type]
            transitions=mdp.transitions, available=mdp.available, world_state=np.arange(n, dtype=np.int64),
            automaton_code=np.zeros(n, dtype=np.int64), goal=g, cost=c, rule_cost=c[:, None], build_s=0.0,
            _monitors=[], _radix=np.zeros(0, dtype=np.int64), _pos={}, initial=mdp.initial,
        )

    @property
    def num_states(self) -> int:
        """Number of reachable product states ``N``."""
        return int(self.world_state.shape[0])

    @property
    def num_actions(self) -> int:
        """``A``."""
        return self.world.num_actions

    @property
    def num_automaton_codes(self) -> int:
        """Size of the automaton part of the key space."""
        return int(np.prod([m.size for m in self._monitors], dtype=np.int64))

    def automaton_states(self, z: int) -> tuple[int, tuple[int, ...]]:
        """``(q_cs, (q_1, …, q_m))`` of product state ``z``, as DFA state numbers.

        For ``per-step`` rules the DFA state is the monitor's state (the violation flag is
        dropped; see :meth:`violations`).
        """
        digits = self._digits(np.array([self.automaton_code[z]]))
        q_cs = int(digits[0][0])
        qs = []
        for m, d in zip(self._monitors[1:], digits[1:]):
            qs.append(int(d[0]) // 2 if self.cost_semantics == "per-step" else int(d[0]))
        return q_cs, tuple(qs)

    def violations(self, z: int) -> tuple[bool, ...]:
        """Which rules product state ``z`` violates (is charged in full for)."""
        digits = self._digits(np.array([self.automaton_code[z]]))
        return tuple(bool(m.violating[d[0]]) for m, d in zip(self._monitors[1:], digits[1:]))

    def _digits(self, code: np.ndarray) -> list[np.ndarray]:
        out = []
        for m in self._monitors:
            out.append(code % m.size)
            code = code // m.size
        return out

    def _encode(self, digits: Sequence[np.ndarray]) -> np.ndarray:
        code = np.zeros_like(digits[0])
        for m, d, r in zip(self._monitors, digits, self._radix):
            code = code + d * r
        return code

    def _letters(self, world_flat: np.ndarray) -> np.ndarray:
        return self.world.letter_masks(world_flat)

    def first_code(self, world_flat: int) -> int:
        """Automaton code after reading the first label ``L(s̄_0)``."""
        return int(_first_codes(self._monitors, self._radix, self._pos,
                                self._letters(np.array([world_flat])))[0])

    def advance(self, code: int, world_flat: int) -> int:
        """Automaton code after entering composed state ``world_flat`` (reads its label)."""
        return int(_step_codes(self._monitors, self._radix, self._pos, np.array([code]),
                               self._letters(np.array([world_flat])))[0])

    def index(self, world_flat: int, code: int) -> int | None:
        """Product index of ``(s̄, code)`` or ``None`` if not reachable from ``z0``."""
        key = np.int64(world_flat) * self.num_automaton_codes + np.int64(code)
        if self._lookup is None:
            return None
        i = int(self._lookup(np.array([key], dtype=np.int64))[0])
        return None if i < 0 else i

    def ego_state(self, z: int | np.ndarray) -> Any:
        """Ego MDP state of product state(s) ``z``."""
        return self.world.components(self.world_state[z])[0]


def _first_codes(monitors: list[_Monitor], radix: np.ndarray, pos: dict[str, int], masks: np.ndarray) -> np.ndarray:
    code = np.zeros(masks.shape, dtype=np.int64)
    for m, r in zip(monitors, radix):
        code += m.step(np.full(masks.shape, m.initial_local, dtype=np.int64), masks, pos) * r
    return code


def _step_codes(monitors: list[_Monitor], radix: np.ndarray, pos: dict[str, int],
                code: np.ndarray, masks: np.ndarray) -> np.ndarray:
    out = np.zeros(code.shape, dtype=np.int64)
    rest = code.copy()
    for m, r in zip(monitors, radix):
        d = rest % m.size
        rest //= m.size
        out += m.step(d, masks, pos) * r
    return out


_TABLE_LIMIT = 1 << 24  # most entries of a monitor's table over the world's distinct labels
_GRID_LIMIT = 1 << 20  # most entries of the joint (automaton code, label) step table


class _Stepper:
    """Automaton steps of the product, evaluated once per distinct world label.

    The composed world carries few distinct labels (sets of atoms true in a state), so each
    monitor's guards are evaluated against each distinct label once (a table over local states
    and labels) and, when small, the tables are joined into one over (code, label). Without
    labels for all world states (a huge world) the guards are evaluated on every successor.
    """

    def __init__(self, world: ComposedMDP, monitors: list[_Monitor], radix: np.ndarray,
                 pos: dict[str, int], ncode: int):
        self.monitors, self.radix, self.pos, self.ncode = monitors, radix, pos, ncode
        self.label_id = self.tables = self.grid = None
        if world.num_states > 2**22:
            return
        uniq, inv = np.unique(world.letter_masks(np.arange(world.num_states)), return_inverse=True)
        if any(m.size * uniq.size > _TABLE_LIMIT for m in monitors):
            return
        self.label_id = inv.reshape(-1).astype(np.int64)
        self.tables = [m.table(uniq, pos) for m in monitors]
        if ncode * uniq.size <= _GRID_LIMIT:
            code = np.arange(ncode, dtype=np.int64)
            grid = np.zeros((ncode, uniq.size), dtype=np.int64)
            for m, t, r in zip(monitors, self.tables, radix):
                grid += t[(code // r) % m.size] * r
            self.grid = grid

    def __call__(self, codes: np.ndarray, succ: np.ndarray, world: ComposedMDP) -> np.ndarray:
        """Automaton codes after entering world states ``succ`` from codes ``codes``."""
        if self.label_id is None:
            return _step_codes(self.monitors, self.radix, self.pos, codes, world.letter_masks(succ))
        lab = self.label_id[succ]
        if self.grid is not None:
            return self.grid[codes, lab]
        out = np.zeros(codes.shape, dtype=np.int64)
        rest = codes.copy()
        for m, t, r in zip(self.monitors, self.tables, self.radix):
            out += t[rest % m.size, lab] * r
            rest //= m.size
        return out


class _KeyIndex:
    """Key → product index map: dense array when the key space is small, else a hash map."""

    DENSE_LIMIT = 60_000_000

    def __init__(self, key_space: int):
        self.dense = key_space <= self.DENSE_LIMIT
        if self.dense:
            self.table = np.full(key_space, -1, dtype=np.int32)
        else:
            self.map: dict[int, int] = {}
        self.n = 0

    def add_new(self, keys: np.ndarray) -> np.ndarray:
        """Insert unique ``keys`` not yet known; return the new ones (in given order)."""
        if self.dense:
            new = keys[self.table[keys] < 0]
            self.table[new] = np.arange(self.n, self.n + new.size)
        else:
            new = np.array([k for k in keys.tolist() if k not in self.map], dtype=np.int64)
            for i, k in enumerate(new.tolist()):
                self.map[k] = self.n + i
        self.n += new.size
        return new

    def __call__(self, keys: np.ndarray) -> np.ndarray:
        if self.dense:
            out = np.full(keys.shape, -1, dtype=np.int64)
            ok = (keys >= 0) & (keys < self.table.size)
            out[ok] = self.table[keys[ok]]
        else:
            out = np.array([self.map.get(int(k), -1) for k in keys.ravel()], dtype=np.int64).reshape(keys.shape)
        return out


def _expand(world: ComposedMDP, frontier_world: np.ndarray):
    """All successors of composed states under all actions, vectorised.

    Returns ``(src, action, succ_flat, prob)`` with ``src`` indexing ``frontier_world``.
    """
    comps = np.unravel_index(frontier_world, world.shape)
    A = world.num_actions
    T = world.ego.transitions
    n = frontier_world.size
    rows = (comps[0][:, None] * A + np.arange(A)[None, :]).ravel()
    counts = T.indptr[rows + 1] - T.indptr[rows]
    src = np.repeat(np.arange(n * A), counts)
    starts = np.repeat(T.indptr[rows], counts)
    offs = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    ptr = starts + offs
    parts = [T.indices[ptr].astype(np.int64)]
    prob = T.data[ptr].copy()
    pair = src  # index into frontier × actions
    for ci, chain in enumerate(world.chains):
        C = chain.kernel  # (R·S, S); row ρ(s_v)·S + e for an ego-conditioned chain
        e = chain.kernel_rows(comps[0][pair // A], comps[ci + 1][pair // A])
        cnt = C.indptr[e + 1] - C.indptr[e]
        rep = np.repeat(np.arange(pair.size), cnt)
        st = np.repeat(C.indptr[e], cnt)
        off = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        p2 = st + off
        parts = [p[rep] for p in parts] + [C.indices[p2].astype(np.int64)]
        prob = prob[rep] * C.data[p2]
        pair = pair[rep]
    succ = np.ravel_multi_index(tuple(parts), world.shape)
    return pair // A, pair % A, succ, prob


_WORLD_ROWS_LIMIT = 3_000_000  # materialise the composed kernel up to this many entries


def _world_rows(world: ComposedMDP) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The composed kernel as CSR arrays over rows ``s̄*A + a`` (``None`` if it would be large)."""
    entries = world.ego.transitions.nnz
    for c in world.chains:
        entries *= c.kernel.nnz  # every region's rows: an upper bound for a conditioned chain
    if entries > _WORLD_ROWS_LIMIT:
        return None
    src, act, succ, prob = _expand(world, np.arange(world.num_states, dtype=np.int64))
    A = world.num_actions
    ptr = np.zeros(world.num_states * A + 1, dtype=np.int64)
    np.cumsum(np.bincount(src * A + act, minlength=world.num_states * A), out=ptr[1:])
    return ptr, succ, prob


def _gather(rows: tuple[np.ndarray, np.ndarray, np.ndarray], A: int, frontier_world: np.ndarray):
    """:func:`_expand` from the materialised kernel: the same arrays, in the same order."""
    ptr, succ, prob = rows
    r = (frontier_world[:, None] * A + np.arange(A)[None, :]).ravel()
    st = ptr[r]
    cnt = ptr[r + 1] - st
    pair = np.repeat(np.arange(r.size), cnt)
    idx = np.arange(int(cnt.sum())) + np.repeat(st - (np.cumsum(cnt) - cnt), cnt)
    return pair // A, pair % A, succ[idx], prob[idx]


def _field_weights(rule: Rule, world: ComposedMDP, world_flat: np.ndarray) -> np.ndarray | None:
    f = rule.field
    if f is None:
        return None
    if callable(f):
        w = np.asarray(f(*world.components(world_flat)), dtype=float)
    else:
        arr = np.asarray(f, dtype=float)
        if arr.shape == world.shape:
            arr = arr.ravel()
        if arr.shape != (world.num_states,):
            raise ModelError(
                f"Rule {rule.label!r}: field must have shape {world.shape} or ({world.num_states},), got {arr.shape}"
            )
        w = arr[world_flat]
    if w.shape != world_flat.shape:
        raise ModelError(f"Rule {rule.label!r}: field returned shape {w.shape}, expected {world_flat.shape}")
    if np.any(~np.isfinite(w)) or np.any(w < 0) or np.any(w > 1):
        raise ModelError(f"Rule {rule.label!r}: field weights must lie in [0, 1]")
    return w


def build_product(
    model: MDP | ComposedMDP,
    goal: str | DFA,
    rules: Sequence[Rule] = (),
    cost: CostSemantics = "per-step",
    initial_world: int | None = None,
    initial_code: int | None = None,
) -> Product:
    """Build the reachable product MDP.

    Parameters
    ----------
    model
        The ego MDP, or its composition with environment chains.
    goal
        The co-safe goal ``ψ_cs`` (formula or translated DFA).
    rules
        Safety rules with severities.
    cost
        Cost semantics, ``"per-step"`` (default) or ``"absorbing"``.
    initial_world
        Flat composed state to start from (default: the model's initial state).
    initial_code
        Automaton code to start from (as in :attr:`Product.automaton_code` of a product built
        from the same goal and rules), e.g. to rebuild mid-drive without losing the automata's
        progress. Default: the code after reading ``L(s̄_0)`` from the initial DFA states.

    Returns
    -------
    Product
    """
    t0 = time.perf_counter()
    world, rules = _checked_inputs(model, rules, cost)
    gdfa, rdfas, pos = _automata(world, goal, rules)
    monitors = [_goal_monitor(gdfa)] + [_rule_monitor(d, cost) for d in rdfas]
    sizes = np.array([m.size for m in monitors], dtype=np.int64)
    radix = np.concatenate([[1], np.cumprod(sizes)[:-1]]).astype(np.int64)
    ncode = int(np.prod(sizes))
    key_space = world.num_states * ncode
    if key_space >= 2**62:
        raise ModelError(f"build_product: key space {world.num_states} x {ncode} is too large")
    index = _KeyIndex(key_space)
    frontier = _initial_frontier(world, monitors, radix, pos, ncode, initial_world, initial_code)
    index.add_new(frontier)
    keys, counts, cols, probs = _explore(world, monitors, radix, pos, ncode, index, frontier)
    T, available = _transition_matrix(keys.size, world.num_actions, counts, cols, probs)
    world_state = keys // ncode
    code = keys % ncode
    goal_mask, rule_cost = _labels(world, rules, monitors, world_state, code)
    prod = Product(
        world=world, goal_dfa=gdfa, rule_dfas=rdfas, rules=rules, cost_semantics=cost,
        transitions=T, available=available, world_state=world_state, automaton_code=code,
        goal=goal_mask, cost=rule_cost.sum(axis=1), rule_cost=rule_cost,
        build_s=0.0, _monitors=monitors, _radix=radix, _pos=pos,
    )
    prod._lookup = index
    prod.build_s = time.perf_counter() - t0
    return prod


def _checked_inputs(
    model: MDP | ComposedMDP, rules: Sequence[Rule], cost: CostSemantics
) -> tuple[ComposedMDP, tuple[Rule, ...]]:
    """The composed world of ``model`` and the rules as a tuple, after checking their types and ``cost``."""
    if isinstance(model, MDP):
        world = compose(model)
    elif isinstance(model, ComposedMDP):
        world = model
    else:
        raise ModelError(f"build_product: expected an MDP or ComposedMDP, got {type(model).__name__}")
    if cost not in ("per-step", "absorbing"):
        raise ModelError(f"build_product: cost must be 'per-step' or 'absorbing', got {cost!r}")
    rules = tuple(rules)
    for r in rules:
        if not isinstance(r, Rule):
            raise ModelError(f"build_product: rules must be Rule objects, got {type(r).__name__}")
    return world, rules


def _automata(
    world: ComposedMDP, goal: str | DFA, rules: tuple[Rule, ...]
) -> tuple[DFA, tuple[DFA, ...], dict[str, int]]:
    """The goal's co-safe DFA, the rules' safety DFAs and the bit of each world atom.

    Refuses a goal DFA of the wrong kind and a formula over an atom that no world state carries.
    """
    gdfa = goal if isinstance(goal, DFA) else translate(goal, "cosafe")
    if gdfa.kind != "cosafe":
        raise ModelError(f"build_product: the goal must be a co-safe DFA, got kind {gdfa.kind!r}")
    rdfas = tuple(translate(r.formula, "safety") for r in rules)
    pos = {a: i for i, a in enumerate(world.aps)}
    for d in (gdfa,) + rdfas:
        unknown = [a for a in d.aps if a not in pos]
        if unknown:
            raise ModelError(
                f"formula {d.formula!r} uses atom {unknown[0]!r}, but no state of the model carries it; "
                f"known atoms: {', '.join(world.aps) or '(none)'}"
            )
    return gdfa, rdfas, pos


def _initial_frontier(
    world: ComposedMDP,
    monitors: list[_Monitor],
    radix: np.ndarray,
    pos: dict[str, int],
    ncode: int,
    initial_world: int | None,
    initial_code: int | None,
) -> np.ndarray:
    """The key ``s0 * ncode + code0`` of the initial product state, as a one-element array."""
    s0 = world.initial if initial_world is None else int(initial_world)
    if not 0 <= s0 < world.num_states:
        raise ModelError(f"build_product: initial_world must lie in [0, {world.num_states - 1}], got {s0}")
    if initial_code is None:
        code0 = _first_codes(monitors, radix, pos, world.letter_masks(np.array([s0])))
    else:
        if not 0 <= int(initial_code) < ncode:
            raise ModelError(f"build_product: initial_code must lie in [0, {ncode - 1}], got {initial_code}")
        code0 = np.array([int(initial_code)], dtype=np.int64)
    return np.array([s0 * ncode + code0[0]], dtype=np.int64)


def _explore(
    world: ComposedMDP,
    monitors: list[_Monitor],
    radix: np.ndarray,
    pos: dict[str, int],
    ncode: int,
    index: _KeyIndex,
    frontier: np.ndarray,
) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """Breadth-first construction of the reachable product from ``frontier`` (already in ``index``).

    Returns ``(keys, counts, cols, probs)``: the keys of all product states in index order and, per
    layer, the number of entries of every ``(state, action)`` row, their column indices and
    probabilities. Rows come out in ``(state, action)`` order.
    """
    keys_layers = [frontier]
    A = world.num_actions
    step = _Stepper(world, monitors, radix, pos, ncode)
    world_rows = _world_rows(world)
    # rows come out in (state, action) order, so the CSR arrays are filled layer by layer
    counts, cols, probs = [], [], []
    while frontier.size:
        wflat = frontier // ncode
        codes = frontier % ncode
        if world_rows is not None:
            src, act, succ, prob = _gather(world_rows, A, wflat)
        else:
            src, act, succ, prob = _expand(world, wflat)
        new_codes = step(codes[src], succ, world)
        succ_key = succ * ncode + new_codes
        col = index(succ_key)
        miss = col < 0
        frontier = index.add_new(np.unique(succ_key[miss]))
        col[miss] = index(succ_key[miss])
        cols.append(col.astype(np.int32) if index.dense else col)
        probs.append(prob)
        counts.append(np.bincount(src * A + act, minlength=wflat.size * A))
        if frontier.size:
            keys_layers.append(frontier)
    return np.concatenate(keys_layers), counts, cols, probs


def _transition_matrix(
    N: int, A: int, counts: list[np.ndarray], cols: list[np.ndarray], probs: list[np.ndarray]
) -> tuple[sp.csr_array, np.ndarray]:
    """The ``(N*A, N)`` CSR transition matrix from :func:`_explore`'s layers, and the availability mask.

    Empties ``counts``, ``cols`` and ``probs`` as soon as each is concatenated, to free the layers.
    """
    indptr = np.zeros(N * A + 1, dtype=np.int64)
    np.cumsum(np.concatenate(counts), out=indptr[1:])
    counts.clear()
    if indptr[-1] < 2**31 and N < 2**31:
        indptr = indptr.astype(np.int32)
    col_all = np.concatenate(cols)
    cols.clear()
    p_all = np.concatenate(probs)
    probs.clear()
    T = sp.csr_array((p_all, col_all.astype(indptr.dtype, copy=False), indptr), shape=(N * A, N))
    del col_all, p_all
    T.sum_duplicates()
    available = (np.diff(T.indptr) > 0).reshape(N, A)
    return T, available


def _labels(
    world: ComposedMDP,
    rules: tuple[Rule, ...],
    monitors: list[_Monitor],
    world_state: np.ndarray,
    code: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The goal mask ``(N,)`` and the per-rule costs ``(N, len(rules))`` of the product states."""
    N = code.size
    digits = []
    rest = code.copy()
    for m in monitors:
        digits.append(rest % m.size)
        rest //= m.size
    goal_mask = monitors[0].accepting[digits[0]]
    rule_cost = np.zeros((N, len(rules)))
    for i, (r, m, digit) in enumerate(zip(rules, monitors[1:], digits[1:])):
        viol = m.violating[digit]
        w = _field_weights(r, world, world_state)
        base = np.zeros(N) if w is None else w
        rule_cost[:, i] = r.severity * np.where(viol, 1.0, base)
        if r.grades:
            rule_cost[viol, i] = _graded_cost(r, world, world_state[viol])
    return goal_mask, rule_cost


def _graded_cost(rule: Rule, world: ComposedMDP, world_flat: np.ndarray) -> np.ndarray:
    """Cost of violating steps of a graded rule: the largest grade of the listed atoms that hold."""
    pos = {a: i for i, a in enumerate(world.aps)}
    unknown = [a for a, _ in rule.grades if a not in pos]
    if unknown:
        raise ModelError(f"Rule {rule.label!r}: severity grade atom {unknown[0]!r} is carried by no state of the model; "
                         f"known atoms: {', '.join(world.aps) or '(none)'}")
    masks = world.letter_masks(world_flat)
    cost = np.full(world_flat.shape, -1.0)
    for atom, value in rule.grades:
        holds = ((masks >> pos[atom]) & 1).astype(bool)
        cost = np.where(holds, np.maximum(cost, value), cost)
    return np.where(cost < 0, rule.severity, cost)
