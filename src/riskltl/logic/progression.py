"""Formula progression over symbolic letters: the residual graph of a co-safe NNF formula and its
minimal quotient, with transitions as decision diagrams over the atoms.

This module owns the construction behind :func:`riskltl.logic.automaton.translate` (see
``docs/ltl.md``, section 5): :class:`Progression` (residuals as antichains of cubes over the
formula's literals, ``X``- and ``U``-sub-formulas; the progression of an atom, a cube or a
residual as a decision diagram whose leaves are residuals), :func:`residual_graph` (all
residuals reachable under progression, each with the diagram of its successors),
:func:`valid_states` (the greatest fixpoint that decides good prefixes) and :func:`minimise`
(Moore partition refinement on reduced diagrams, Hopcroft's algorithm for long refinements over
few letters, BFS renumbering). No step enumerates the ``2**|aps|`` letters: the cost follows
the residuals and the nodes of their diagrams. Every step is bounded: :class:`Limits` caps the
residuals, the diagram nodes and the steps of progression, minimisation has a budget of its own,
and each cap is refused with a :class:`~riskltl.errors.SpecError` that says what to do.

Progression by a symbolic letter is Shannon expansion done by ``apply``: the diagram of a literal
tests its proposition, ``prog(X g)`` is the leaf ``g``, ``prog(g U h) = prog(h) | (prog(g) &
(g U h))``, and cubes and residuals combine their atoms' diagrams leafwise with the Boolean
algebra on residuals; a residual's diagram thus splits only on the atoms it reads.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Iterable

import numpy as np

from riskltl.errors import FragmentError, SpecError
from riskltl.logic.bdd import Diagrams, TransitionDiagram, reduce_relabel, unique_pairs
from riskltl.logic.formula import And, Atom, FalseF, Formula, Next, Not, Or, TrueF, Until, fold

__all__ = ["Limits", "Progression", "residual_graph", "valid_states", "minimise"]

# A residual is a frozenset of cubes (int bit masks of atom ids): a positive Boolean function
# in minimal DNF.
TRUE_RES: frozenset = frozenset([0])
FALSE_RES: frozenset = frozenset()
FALSE_ID, TRUE_ID = 0, 1  # interned ids of FALSE_RES and TRUE_RES (leaf values of diagrams)

_SPLIT = "split the rule into several smaller rules (each translated on its own)"
_APPLY_STEP = 4  # steps charged per recursive call of apply (a subset test of cubes is one step)
_CUBE_CACHE = 200_000  # most cubes whose diagrams are kept
LEAF_FACTOR = 4  # residuals met as leaves, per residual allowed as a state


@dataclass(frozen=True)
class Limits:
    """Caps of one translation; each is refused with a :class:`SpecError` when exceeded.

    Parameters
    ----------
    max_states
        Residuals (DFA states before minimisation); residuals met as leaves while diagrams are
        combined (intermediate ones included) are capped at :data:`LEAF_FACTOR` times as many.
    max_transitions
        Guard cubes of the residuals' transitions (paths of their decision diagrams).
    max_nodes
        Decision-diagram nodes of the whole construction.
    max_work
        Steps of progression (cube operations of the Boolean algebra on residuals and calls of
        ``apply`` on diagrams).
    """

    max_states: int
    max_transitions: int
    max_nodes: int
    max_work: int


class Residuals:
    """Residuals of a co-safe NNF formula: the atoms and the Boolean algebra on antichains.

    Atoms are literals, ``X g`` and ``g U h`` sub-formulas, numbered: the literals of
    proposition ``aps[b]`` are atoms ``2b`` (positive) and ``2b + 1`` (negative), the others
    follow. A cube is an ``int`` bit mask of atom ids (their conjunction); a residual is an
    antichain of cubes (a frozenset of ints) read as their disjunction. :class:`Progression`
    adds symbolic progression; the tests' explicit-letter oracle shares this part.
    """

    def __init__(self, aps: tuple[str, ...], max_work: int):
        n = len(aps)
        self.aps = aps
        self.bit = {p: i for i, p in enumerate(aps)}
        self.atom_id: dict[Formula, int] = {}
        # ("lit", bit, positive) | ("X", residual) | ("U", residual_l, residual_r)
        self.kind: list[tuple] = [("lit", i // 2, i % 2 == 0) for i in range(2 * n)]
        self.positive_lits = sum(1 << (2 * b) for b in range(n))
        self.until_kids: dict[int, list[int]] = {}  # the U atoms in the operands of a U atom
        self.ids_cache: dict[int, list[int]] = {}
        self.work = 0
        self.max_work = max_work

    def charge(self, steps: int) -> None:
        """Count ``steps`` of work; refuse the formula past ``max_work``.

        A step on a cube costs more when there are many atoms (a cube is an int of as many
        bits), so steps weigh ``1 + atoms / 256`` each.
        """
        self.work += steps * (1 + (len(self.kind) >> 8))
        if self.work > self.max_work:
            raise SpecError(
                f"formula too complex to translate: formula progression took more than "
                f"{self.max_work:,} steps (its residual Boolean functions grow too large); "
                f"{_SPLIT}, or use fewer nested X / U / F operators"
            )

    # -- Boolean algebra on antichains --------------------------------------------------

    def minimise(self, cubes: Iterable[int]) -> frozenset:
        """The antichain of the minimal non-contradictory cubes among ``cubes``."""
        pos = self.positive_lits
        ordered = sorted(set(cubes), key=int.bit_count)
        kept: list[int] = []
        steps = len(ordered)
        for c in ordered:
            if (c & pos) << 1 & c:  # a literal and its negation
                continue
            steps += len(kept)
            if steps > 50_000:
                self.charge(steps)
                steps = 0
            for k in kept:
                if k & c == k:
                    break
            else:
                kept.append(c)
        self.charge(steps)
        return frozenset(kept)

    def conj(self, x: frozenset, y: frozenset) -> frozenset:
        if not x or not y:
            return FALSE_RES
        if x == TRUE_RES:
            return y
        if y == TRUE_RES:
            return x
        if len(x) == 1 and len(y) == 1:  # one cube each: their union, unless contradictory
            (a,), (b,) = x, y
            c = a | b
            if c == b:
                return y
            if c == a:
                return x
            self.work += 1
            return FALSE_RES if (c & self.positive_lits) << 1 & c else frozenset((c,))
        self.charge(len(x) * len(y))
        return self.minimise([a | b for a in x for b in y])

    def disj(self, x: frozenset, y: frozenset) -> frozenset:
        if x == TRUE_RES or y == TRUE_RES:
            return TRUE_RES
        if not x or x == y:
            return y
        if not y:
            return x
        return self.minimise(x | y)

    def cube_ids(self, cube: int) -> list[int]:
        """The atom ids in ``cube`` (cached for the first 200 000 cubes)."""
        ids = self.ids_cache.get(cube)
        if ids is None:
            ids = _ids(cube)
            if len(self.ids_cache) < 200_000:
                self.ids_cache[cube] = ids
        return ids

    # -- atoms ------------------------------------------------------------------------

    def _build(self, formula: Formula) -> frozenset:
        """The residual of ``formula``, its atoms registered (an iterative walk)."""

        def kids(g: Formula) -> tuple[Formula, ...]:
            if isinstance(g, (And, Or)):
                return g.children
            if isinstance(g, (Next, Until)) and g not in self.atom_id:
                return g.children
            return ()

        def build(g: Formula, vals: list[frozenset]) -> frozenset:
            if isinstance(g, TrueF):
                return TRUE_RES
            if isinstance(g, FalseF):
                return FALSE_RES
            if isinstance(g, And):
                return self.conj(vals[0], vals[1])
            if isinstance(g, Or):
                return self.disj(vals[0], vals[1])
            return frozenset((1 << self._atom(g, vals),))

        return fold(formula, kids, build)

    def _atom(self, g: Formula, vals: list[frozenset]) -> int:
        if isinstance(g, Atom):
            return 2 * self.bit[g.name]
        if isinstance(g, Not) and isinstance(g.arg, Atom):
            return 2 * self.bit[g.arg.name] + 1
        hit = self.atom_id.get(g)
        if hit is not None:
            return hit
        if isinstance(g, Next):
            entry = ("X", vals[0])
        elif isinstance(g, Until):
            entry = ("U", vals[0], vals[1])
            kids = {b for res in vals for cube in res for b in _ids(cube) if self.kind[b][0] == "U"}
            self.until_kids[len(self.kind)] = sorted(kids)
        else:  # pragma: no cover - guarded by the fragment check
            raise FragmentError(f"`{g}` is not a co-safe NNF atom")
        i = len(self.kind)
        self.atom_id[g] = i
        self.kind.append(entry)
        return i


class Progression(Residuals):
    """:class:`Residuals` under symbolic formula progression.

    Residuals met as leaves are interned (:meth:`intern`): ``self.res[i]`` is residual ``i``,
    ``0`` is false, ``1`` true. The diagrams live in ``self.dd``
    (:class:`~riskltl.logic.bdd.Diagrams`).
    """

    def __init__(self, formula: Formula, aps: tuple[str, ...], max_work: int,
                 max_nodes: int | None = None, max_leaves: int | None = None):
        super().__init__(aps, max_work)
        self.dd = Diagrams(len(aps), max_nodes)
        self.res: list[frozenset] = [FALSE_RES, TRUE_RES]  # interned residuals: leaf values
        self.res_id: dict[frozenset, int] = {FALSE_RES: FALSE_ID, TRUE_RES: TRUE_ID}
        self.atom_fn: dict[int, int] = {}
        self.cube_fn: dict[int, int] = {0: ~TRUE_ID}
        self.leaf_and: dict[tuple[int, int], int] = {}
        self.leaf_or: dict[tuple[int, int], int] = {}
        self.memo_and: dict = {}
        self.memo_or: dict = {}
        self._charged_steps = 0
        self.max_leaves = max_leaves
        self.initial = self._build(formula)

    # -- symbolic progression ------------------------------------------------------------

    def intern(self, res: frozenset) -> int:
        """The id of residual ``res`` (a new one is appended)."""
        i = self.res_id.get(res)
        if i is None:
            i = len(self.res)
            if self.max_leaves is not None and i >= self.max_leaves:
                raise SpecError(
                    f"formula too large to translate: combining its transition guards met more "
                    f"than {self.max_leaves:,} residuals (a residual's successors alone are too "
                    f"many); use fewer atoms per rule, or {_SPLIT}"
                )
            self.res.append(res)
            self.res_id[res] = i
        return i

    def _conj_ids(self, a: int, b: int) -> int:
        key = (a, b) if a < b else (b, a)
        r = self.leaf_and.get(key)
        if r is None:
            r = self.leaf_and[key] = self.intern(self.conj(self.res[a], self.res[b]))
        return r

    def _disj_ids(self, a: int, b: int) -> int:
        key = (a, b) if a < b else (b, a)
        r = self.leaf_or.get(key)
        if r is None:
            r = self.leaf_or[key] = self.intern(self.disj(self.res[a], self.res[b]))
        return r

    def _and(self, f: int, g: int) -> int:
        r = self.dd.apply(f, g, self._conj_ids, self.memo_and, FALSE_ID, TRUE_ID)
        self._charge_apply()
        return r

    def _or(self, f: int, g: int) -> int:
        r = self.dd.apply(f, g, self._disj_ids, self.memo_or, TRUE_ID, FALSE_ID)
        self._charge_apply()
        return r

    def _charge_apply(self) -> None:
        new = self.dd.steps - self._charged_steps
        if new:
            self._charged_steps = self.dd.steps
            self.charge(_APPLY_STEP * new)

    def atom_diagram(self, a: int) -> int:
        """The diagram of the progression of atom ``a`` (leaves: residual ids)."""
        hit = self.atom_fn.get(a)
        if hit is not None:
            return hit
        entry = self.kind[a]
        if entry[0] == "lit":
            _, bit, positive = entry
            f = self.dd.mk(bit, ~FALSE_ID, ~TRUE_ID) if positive else self.dd.mk(bit, ~TRUE_ID, ~FALSE_ID)
        elif entry[0] == "X":
            f = ~self.intern(entry[1])
        else:
            return self._until_diagram(a)
        self.atom_fn[a] = f
        return f

    def _until_diagram(self, a: int) -> int:
        """``prog(g U h) = prog(h) | (prog(g) & (g U h))``, the ``U`` atoms of ``g`` and ``h``
        done first (an explicit stack, so nested ``U`` need no recursion)."""
        fn, kind = self.atom_fn, self.kind
        stack = [a]
        while stack:
            u = stack[-1]
            if u in fn:
                stack.pop()
                continue
            missing = [b for b in self.until_kids[u] if b not in fn]
            if missing:
                stack.extend(missing)
                continue
            stack.pop()
            _, left, right = kind[u]
            stay = self._and(self.diagram(left), ~self.intern(frozenset((1 << u,))))
            fn[u] = self._or(self.diagram(right), stay)
        return fn[a]

    def cube_diagram(self, cube: int) -> int:
        """The diagram of the progression of ``cube``: its atoms' diagrams conjoined, lowest
        atom first, every prefix cached (cubes of one residual share their prefixes)."""
        ids = self.cube_ids(cube)
        if len(ids) == 1:  # one atom: no cache keyed by a (possibly long) int needed
            return self.atom_diagram(ids[0])
        hit = self.cube_fn.get(cube)
        if hit is not None:
            return hit
        f, prefix = ~TRUE_ID, 0
        for a in ids:
            prefix |= 1 << a
            hit = self.cube_fn.get(prefix)
            if hit is not None:
                f = hit
                continue
            f = self._and(f, self.atom_diagram(a))
            if len(self.cube_fn) < _CUBE_CACHE:
                self.cube_fn[prefix] = f
            if f == ~FALSE_ID:
                break
        return f

    def diagram(self, res: frozenset) -> int:
        """The diagram of the successors of residual ``res`` (leaves: residual ids)."""
        self.charge(len(res))
        out = ~FALSE_ID
        for cube in sorted(res):
            out = self._or(out, self.cube_diagram(cube))
            if out == ~TRUE_ID:
                break
        return out

    def progress(self, res: frozenset, letter: int) -> frozenset:
        """The residual ``res`` progressed by one letter (bit ``i`` of ``letter``: ``aps[i]``)."""
        return self.res[self.dd.evaluate(self.diagram(res), letter)]


def _ids(cube: int) -> list[int]:
    """The atom ids in ``cube``, in increasing order."""
    out = []
    while cube:
        low = cube & -cube
        out.append(low.bit_length() - 1)
        cube ^= low
    return out


# --------------------------------------------------------------------------------------------
# Residual graph
# --------------------------------------------------------------------------------------------


_BATCH_MIN = 32  # fewer new residuals than this: their leaves are listed in plain Python
_FIXPOINT_ROUNDS = 64  # vectorised rounds of the validity fixpoint before a work list takes over


def residual_graph(pr: Progression, limits: Limits) -> tuple[list[int], list[int], np.ndarray, np.ndarray]:
    """All residuals reachable from ``pr.initial`` (breadth first, a level at a time): their
    residual ids, the root of each one's successor diagram (leaves: residual ids) and the
    edges ``src -> dst`` between them (state indices; each distinct successor once)."""
    first = pr.intern(pr.initial)
    states = [first]
    state_of = np.full(1024, -1, dtype=np.int64)  # residual id -> state index
    state_of[first] = 0
    roots: list[int] = []
    srcs: list[np.ndarray] = []
    dsts: list[np.ndarray] = []
    done = 0
    cubes = 0
    while done < len(states):
        batch = []
        for r in states[done:]:
            root = pr.diagram(pr.res[r])
            cubes += pr.dd.num_paths(root)
            if cubes > limits.max_transitions:
                raise SpecError(
                    f"formula too large to translate: its DFA needs more than "
                    f"{limits.max_transitions:,} transitions (guard cubes, over "
                    f"{pr.dd.n_vars} atoms); use fewer atoms per rule, or {_SPLIT}"
                )
            batch.append(root)
        roots.extend(batch)
        if len(batch) < _BATCH_MIN:
            pairs = [(done + i, leaf) for i, root in enumerate(batch) for leaf in pr.dd.leaves(root)]
            src = np.array([p[0] for p in pairs], dtype=np.int64)
            leaf = np.array([p[1] for p in pairs], dtype=np.int64)
        else:
            src, leaf = pr.dd.leaves_of_many(batch)
            src += done
        pr.charge(len(leaf))
        done = len(states)
        if len(pr.res) > len(state_of):
            grown = np.full(2 * len(pr.res), -1, dtype=np.int64)
            grown[: len(state_of)] = state_of
            state_of = grown
        fresh = np.unique(leaf[state_of[leaf] < 0])
        if len(states) + fresh.size > limits.max_states:
            raise SpecError(
                f"formula too large to translate: more than {limits.max_states:,} "
                f"residuals (DFA states before minimisation); {_SPLIT}"
            )
        state_of[fresh] = np.arange(len(states), len(states) + fresh.size)
        states.extend(fresh.tolist())
        srcs.append(src)
        dsts.append(state_of[leaf])
    return states, roots, np.concatenate(srcs), np.concatenate(dsts)


def valid_states(is_true: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Residuals every infinite continuation satisfies: no infinite path avoids ``true``.

    Greatest fixpoint: ``Z`` = the largest set of non-true residuals each of which has a
    successor in ``Z``; the valid residuals are the complement of ``Z``. ``is_true[q]`` says
    whether residual ``q`` is ``true``; the edges ``src -> dst`` list each distinct successor
    once. Vectorised rounds drop the residuals without a successor in ``Z``; a long fixpoint
    (a deep chain) goes on with a work list.
    """
    n = len(is_true)
    in_z = ~np.asarray(is_true, dtype=bool)
    count = np.bincount(src[in_z[dst]], minlength=n)  # distinct successors inside Z
    for _ in range(_FIXPOINT_ROUNDS):
        drop = in_z & (count == 0)
        if not drop.any():
            return ~in_z
        in_z[drop] = False
        count -= np.bincount(src[drop[dst]], minlength=n)
    order = np.argsort(dst, kind="stable")
    cuts = np.searchsorted(dst[order], np.arange(n + 1)).tolist()
    pred = src[order].tolist()
    z = in_z.tolist()
    cnt = count.tolist()
    queue = deque(q for q in range(n) if z[q] and cnt[q] == 0)
    while queue:
        q = queue.popleft()
        if not z[q]:
            continue
        z[q] = False
        for p in pred[cuts[q] : cuts[q + 1]]:
            if z[p]:
                cnt[p] -= 1
                if cnt[p] == 0:
                    queue.append(p)
    return ~np.array(z, dtype=bool)


# --------------------------------------------------------------------------------------------
# Minimisation
# --------------------------------------------------------------------------------------------

_MOORE_ROUNDS = 64  # Moore rounds before a long refinement goes on with Hopcroft's algorithm
_HOPCROFT_MAX = 1 << 19  # largest table (states x letters) given to Hopcroft
_MOORE_BUDGET = 200_000_000  # most diagram nodes and states relabelled by Moore rounds


def _hopcroft(succ: np.ndarray, block: np.ndarray) -> np.ndarray:
    """The coarsest congruence of ``succ`` that refines the partition ``block`` (Hopcroft's
    algorithm, ``O(L n log n)``; every block starts in the work list)."""
    n, L = succ.shape
    preds: list[list[list[int]]] = []  # preds[a][q]: the states that go to q on letter a
    for a in range(L):
        order = np.argsort(succ[:, a], kind="stable")
        cuts = np.searchsorted(succ[order, a], np.arange(n + 1))
        flat = order.tolist()
        preds.append([flat[cuts[q] : cuts[q + 1]] for q in range(n)])
    block_of = block.tolist()
    members: list[set[int]] = [set() for _ in range(int(block.max()) + 1)]
    for q, b in enumerate(block_of):
        members[b].add(q)
    work = {(b, a) for b in range(len(members)) for a in range(L)}
    while work:
        b, a = work.pop()
        pa = preds[a]
        touched: dict[int, list[int]] = {}
        for q in members[b]:
            for p in pa[q]:
                touched.setdefault(block_of[p], []).append(p)
        for y, inside in touched.items():
            inside_set = set(inside)
            whole = members[y]
            if len(inside_set) == len(whole):
                continue
            if 2 * len(inside_set) <= len(whole):  # O(|inside|) either way
                whole -= inside_set
                small = inside_set
            else:
                small = whole - inside_set
                members[y] = inside_set
            z = len(members)
            members.append(small)
            for q in small:
                block_of[q] = z
            work.update((z, c) for c in range(L))
    return np.array(block_of, dtype=np.int64)


def _moore(var, lo, hi, roots, final: np.ndarray, n_vars: int) -> np.ndarray:
    """The coarsest congruence of the transition diagrams that respects ``final``.

    Each round relabels every diagram's leaves by the blocks of the current partition and
    reduces it (:func:`~riskltl.logic.bdd.reduce_relabel`): two states stay together iff their
    blocks and their relabelled, reduced diagrams (canonical, so compared by root id) agree.
    This is exact Moore refinement, no hashing. After :data:`_MOORE_ROUNDS` rounds a long
    refinement over few letters goes on with :func:`_hopcroft` on the full table; past
    :data:`_MOORE_BUDGET` it is refused.
    """
    n = len(roots)
    block = final.astype(np.int64)
    n_blocks = len(np.unique(block))
    rounds = 0
    while True:
        rounds += 1
        if rounds > _MOORE_ROUNDS and n << n_vars <= _HOPCROFT_MAX:
            succ = TransitionDiagram(n_vars, var, lo, hi, roots).dense()
            return _hopcroft(succ, block)
        if rounds * (len(var) + n) > _MOORE_BUDGET:
            raise SpecError(
                f"formula too large to translate: minimising its DFA ({n:,} states, "
                f"{len(var):,} guard nodes) takes too long; use fewer atoms per rule, or {_SPLIT}"
            )
        _, _, _, sig = reduce_relabel(var, lo, hi, roots, block)
        block = unique_pairs(block, sig)[2].astype(np.int64)
        n_new = int(block.max()) + 1
        if n_new == n_blocks:
            return block
        n_blocks = n_new


def _bfs_order(dg: TransitionDiagram, start: int) -> list[int]:
    """States of ``dg`` in BFS order from ``start``, successors in increasing letter order."""
    succ = dg.successor_lists()
    order = [start]
    seen = bytearray(len(succ))
    seen[start] = 1
    for q in order:
        for r in succ[q]:
            if not seen[r]:
                seen[r] = 1
                order.append(r)
    return order


def minimise(
    pr: Progression, states: list[int], roots: list[int], valid: np.ndarray
) -> tuple[TransitionDiagram, int, frozenset[int]]:
    """The minimal DFA of the residual graph, renumbered in BFS order from the first residual
    (which becomes state 0): its transition diagram, initial state and final states."""
    n_vars = pr.dd.n_vars
    var, lo, hi = pr.dd.arrays()
    leaf_state = np.zeros(len(pr.res), dtype=np.int64)
    leaf_state[np.asarray(states, dtype=np.int64)] = np.arange(len(states))
    # the diagrams of the states alone, their leaves renamed to state indices
    var, lo, hi, root = reduce_relabel(var, lo, hi, np.asarray(roots, dtype=np.int64), leaf_state)
    block = _moore(var, lo, hi, root, valid, n_vars)
    n_blocks = int(block.max()) + 1
    _, rep = np.unique(block, return_index=True)  # first member of each block
    quotient = TransitionDiagram(n_vars, *reduce_relabel(var, lo, hi, root[rep], block))
    perm = _bfs_order(quotient, int(block[0]))  # new -> old block
    old_to_new = np.full(n_blocks, n_blocks, dtype=np.int64)  # unreachable blocks: dropped
    old_to_new[perm] = np.arange(len(perm))
    qv, ql, qh, qr = reduce_relabel(quotient.var, quotient.lo, quotient.hi,
                                    quotient.root[np.asarray(perm)], old_to_new)
    dg = TransitionDiagram(n_vars, qv, ql, qh, qr)
    final_blocks = {int(block[q]) for q in np.flatnonzero(valid)}
    fin = frozenset(int(old_to_new[b]) for b in final_blocks if old_to_new[b] < n_blocks)
    return dg, 0, fin
