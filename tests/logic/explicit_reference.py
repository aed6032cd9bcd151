"""The explicit-letter translation the symbolic one replaced, kept as a test oracle.

This is the construction of ``riskltl.logic.progression`` before transitions became decision
diagrams (every residual progressed by every letter over its support, the full table filled in
by numpy, minimised on the table), unchanged except for this paragraph and
:func:`explicit_translate` at the end. The tests check that the symbolic construction gives the
same DFAs (same table, same numbering, same final states).

Formula progression: the residual graph of a co-safe NNF formula and its minimal quotient.

This module owns the construction behind :func:`riskltl.logic.automaton.translate` (see
``docs/ltl.md``, section 5): :class:`Progression` (residuals as antichains of cubes over the
formula's literals, ``X``- and ``U``-sub-formulas), :func:`residual_graph` (all residuals
reachable under progression and their successor table), :func:`valid_states` (the greatest
fixpoint that decides good prefixes) and :func:`minimise` (Moore partition refinement on
hashed signatures, Hopcroft's algorithm for long refinements, BFS renumbering). Every step is
iterative and bounded: :class:`Limits` caps the residuals, the transitions and the steps of
progression, minimisation has a budget of its own, and each cap is refused with a
:class:`~riskltl.errors.SpecError` that says what to do.

A state's successors depend only on the atomic propositions its residual mentions (its
*support*), so each state is progressed by the ``2**|support|`` letters over its support and
the row over all ``2**|aps|`` letters is filled in by numpy.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from riskltl.errors import SpecError
from riskltl.logic.formula import Formula, Not
from riskltl.logic.progression import FALSE_RES, TRUE_RES, Residuals

__all__ = ["Limits", "Progression", "residual_graph", "valid_states", "minimise"]

# A residual is a frozenset of cubes (int bit masks of atom ids): a positive Boolean function
# in minimal DNF.

_SPLIT = "split the rule into several smaller rules (each translated on its own)"
_ATOM_STEP = 5  # steps charged for progressing one atom (a subset test of cubes is one step)


@dataclass(frozen=True)
class Limits:
    """Caps of one translation; each is refused with a :class:`SpecError` when exceeded.

    Parameters
    ----------
    max_states
        Residuals (DFA states before minimisation).
    max_transitions
        Residuals times letters (entries of the transition table).
    max_work
        Steps of progression (cube operations of the Boolean algebra on residuals).
    """

    max_states: int
    max_transitions: int
    max_work: int


class Progression(Residuals):
    """Residuals of a co-safe NNF formula under explicit-letter progression.

    The atoms and the Boolean algebra on antichains are those of
    :class:`riskltl.logic.progression.Residuals` (shared with the symbolic construction; the
    oracle checks the letters, not the algebra, which the lasso-semantics tests check); this
    class adds each atom's support and progression letter by letter.
    """

    def __init__(self, formula: Formula, aps: tuple[str, ...], max_work: int):
        super().__init__(aps, max_work)
        self.supp: list[int] = [1 << (i // 2) for i in range(2 * len(aps))]  # propositions read
        self.prog_cache: dict[tuple[int, int], frozenset] = {}
        self.supp_cache: dict[int, int] = {}
        self.initial = self._build(formula)

    def cube_support(self, cube: int) -> int:
        """Bit mask of the propositions the progression of ``cube`` reads."""
        mask = self.supp_cache.get(cube)
        if mask is None:
            supp = self.supp
            mask = 0
            for a in self.cube_ids(cube):
                mask |= supp[a]
            self.supp_cache[cube] = mask
        return mask

    def support(self, res: frozenset) -> int:
        """Bit mask of the propositions the progression of ``res`` reads."""
        mask = 0
        for cube in res:
            mask |= self.cube_support(cube)
        return mask

    def _atom(self, g: Formula, vals: list[frozenset]) -> int:
        n_before = len(self.kind)
        i = super()._atom(g, vals)
        if len(self.kind) > n_before:  # a new X or U atom: record what its progression reads
            entry = self.kind[i]
            self.supp.append(0 if entry[0] == "X" else self.support(entry[1]) | self.support(entry[2]))
        return i

    # -- progression --------------------------------------------------------------------

    def prog_atom(self, a: int, letter: int) -> frozenset:
        """The progression of atom ``a`` by ``letter`` (cached per letter on its support)."""
        entry = self.kind[a]
        if entry[0] == "lit":
            _, bit, positive = entry
            return TRUE_RES if bool(letter >> bit & 1) == positive else FALSE_RES
        if entry[0] == "X":
            return entry[1]
        hit = self.prog_cache.get((a, letter & self.supp[a]))
        if hit is not None:
            return hit
        return self._prog_until(a, letter)

    def _prog_until(self, a: int, letter: int) -> frozenset:
        """``prog(g U h) = prog(h) | (prog(g) & (g U h))``, the ``U`` atoms of ``g`` and ``h``
        progressed first (an explicit stack, so nested ``U`` need no recursion)."""
        cache, supp, kind = self.prog_cache, self.supp, self.kind
        stack = [a]
        while stack:
            u = stack[-1]
            if (u, letter & supp[u]) in cache:
                stack.pop()
                continue
            _, left, right = kind[u]
            kids = self.until_kids[u]
            self.charge(_ATOM_STEP * (1 + len(kids)))
            missing = [b for b in kids if (b, letter & supp[b]) not in cache]
            if missing:
                stack.extend(missing)
                continue
            stack.pop()
            cache[(u, letter & supp[u])] = self.disj(
                self.progress(right, letter),
                self.conj(self.progress(left, letter), frozenset((1 << u,))),
            )
        return cache[(a, letter & supp[a])]

    def progress(self, res: frozenset, letter: int) -> frozenset:
        """The residual ``res`` progressed by one letter."""
        self.charge(len(res) + _ATOM_STEP * sum(c.bit_count() for c in res))
        out = FALSE_RES
        for cube in res:
            c = TRUE_RES
            for a in self.cube_ids(cube):
                c = self.conj(c, self.prog_atom(a, letter))
                if not c:
                    break
            out = self.disj(out, c)
            if out == TRUE_RES:
                break
        return out

    def successors(self, res: frozenset, bits: list[int], letters: list[int]) -> list[frozenset]:
        """``progress(res, letter)`` for every letter of ``letters``, the letters over the
        propositions ``bits`` (as made by :class:`_LetterSets`: ``letters[j]`` has
        ``bits[k]`` set iff bit ``k`` of ``j`` is).

        Per cube the vector over the letters is built one proposition at a time: it doubles
        for ``bits[k]``, and the cube's atoms whose support ends at ``bits[k]`` are conjoined
        in, once per distinct value of their support.
        """
        self.charge(len(res) * len(letters) + _ATOM_STEP * sum(c.bit_count() for c in res))
        supp = self.supp
        last = {b: k for k, b in enumerate(bits)}
        vecs: list[list[frozenset]] = []
        for cube in res:
            groups: dict[int, list[int]] = {}
            for a in self.cube_ids(cube):
                k = last[supp[a].bit_length() - 1] if supp[a] else -1
                groups.setdefault(k, []).append(a)
            v = TRUE_RES
            for a in groups.get(-1, ()):
                v = self.conj(v, self.prog_atom(a, 0))
            vec = [v]
            for k in range(len(bits)):
                vec = vec + vec
                group = groups.get(k)
                if group and v:
                    self._conjoin_group(vec, group, letters)
            vecs.append(vec)
        if len(vecs) <= 1:
            return vecs[0] if vecs else [FALSE_RES] * len(letters)
        out = []
        for parts in zip(*vecs):  # the disjunction of the cubes' progressions, per letter
            if TRUE_RES in parts:
                out.append(TRUE_RES)
            else:
                out.append(self.minimise([c for part in parts for c in part]))
        return out

    def _conjoin_group(self, vec: list[frozenset], group: list[int], letters: list[int]) -> None:
        """``vec[j] &= (the conjunction of the atoms of group progressed by letters[j])``."""
        mask = 0
        for a in group:
            mask |= self.supp[a]
        self.charge(len(vec))
        local: dict[int, frozenset] = {}
        for j, r in enumerate(vec):
            if not r:
                continue
            key = letters[j] & mask
            g = local.get(key)
            if g is None:
                self.charge(_ATOM_STEP * len(group))
                g = TRUE_RES
                for a in group:
                    g = self.conj(g, self.prog_atom(a, letters[j]))
                    if not g:
                        break
                local[key] = g
            vec[j] = self.conj(r, g)


# --------------------------------------------------------------------------------------------
# Residual graph
# --------------------------------------------------------------------------------------------


class _LetterSets:
    """Per support mask: the letters over the support, and each full letter's index there."""

    def __init__(self, n_aps: int):
        self.n_aps = n_aps
        self.all_letters = np.arange(1 << n_aps, dtype=np.int64)
        self.cache: dict[int, tuple[list[int], list[int], np.ndarray]] = {}

    def get(self, mask: int) -> tuple[list[int], list[int], np.ndarray]:
        hit = self.cache.get(mask)
        if hit is None:
            bits = [b for b in range(self.n_aps) if mask >> b & 1]
            letters = [0]
            index = np.zeros(len(self.all_letters), dtype=np.int16 if len(bits) < 16 else np.int32)
            for k, b in enumerate(bits):
                letters += [x | 1 << b for x in letters]
                index |= (((self.all_letters >> b) & 1) << k).astype(index.dtype)
            hit = self.cache[mask] = (bits, letters, index)
        return hit


def residual_graph(
    pr: Progression, n_aps: int, limits: Limits
) -> tuple[list[frozenset], np.ndarray, list[list[int]]]:
    """All residuals reachable from ``pr.initial``, their successor table over all
    ``2**n_aps`` letters and, per residual, its distinct successors."""
    n_letters = 1 << n_aps
    max_states = min(limits.max_states, max(1, limits.max_transitions // n_letters))
    states = [pr.initial]
    index = {pr.initial: 0}
    rows: list[np.ndarray] = []
    edges: list[list[int]] = []
    letter_sets = _LetterSets(n_aps)
    i = 0
    while i < len(states):
        res = states[i]
        bits, letters, where = letter_sets.get(pr.support(res))
        sub = []
        for nxt in pr.successors(res, bits, letters):
            j = index.get(nxt)
            if j is None:
                j = len(states)
                if j >= max_states:
                    raise _too_many_states(limits, n_aps, n_letters)
                index[nxt] = j
                states.append(nxt)
            sub.append(j)
        rows.append(np.asarray(sub, dtype=np.int32)[where])
        edges.append(sorted(set(sub)))
        i += 1
    return states, np.stack(rows), edges


def _too_many_states(limits: Limits, n_aps: int, n_letters: int) -> SpecError:
    if limits.max_states * n_letters <= limits.max_transitions:
        return SpecError(
            f"formula too large to translate: more than {limits.max_states:,} residuals "
            f"(DFA states before minimisation); {_SPLIT}"
        )
    return SpecError(
        f"formula too large to translate: its DFA needs more than "
        f"{limits.max_transitions:,} transitions ({n_letters:,} letters per state over "
        f"{n_aps} atoms); use fewer atoms per rule, or {_SPLIT}"
    )


def valid_states(states: list[frozenset], edges: list[list[int]]) -> np.ndarray:
    """Residuals every infinite continuation satisfies: no infinite path avoids ``true``.

    Greatest fixpoint: ``Z`` = the largest set of non-true residuals each of which has a
    successor in ``Z``; the valid residuals are the complement of ``Z``. ``edges[q]`` lists
    the distinct successors of ``q``.
    """
    n = len(states)
    in_z = np.array([s != TRUE_RES for s in states], dtype=bool)
    count = np.zeros(n, dtype=np.int64)  # distinct successors inside Z
    preds: list[list[int]] = [[] for _ in range(n)]
    for q in range(n):
        for r in edges[q]:
            preds[r].append(q)
            if in_z[r]:
                count[q] += 1
    queue = deque(q for q in range(n) if in_z[q] and count[q] == 0)
    while queue:
        q = queue.popleft()
        if not in_z[q]:
            continue
        in_z[q] = False
        for p in preds[q]:
            if in_z[p]:
                count[p] -= 1
                if count[p] == 0:
                    queue.append(p)
    return ~in_z


# --------------------------------------------------------------------------------------------
# Minimisation
# --------------------------------------------------------------------------------------------

_WEIGHTS_SEED = 20240611
_CHUNK = 1 << 20  # table entries hashed at a time
_SMALL = 4096  # tables up to this many entries are minimised in plain Python
_MOORE_ROUNDS = 64  # Moore rounds before a long refinement goes on with Hopcroft's algorithm
_HOPCROFT_MAX = 1 << 19  # largest table (states x kinds of letters) given to Hopcroft
_MOORE_BUDGET = 500_000_000  # most table entries read by Moore rounds


def _signature_hash(block: np.ndarray, succ: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """A 64-bit hash of each state's (block, blocks of its successors) signature."""
    n, L = succ.shape
    ub = block.view(np.uint64)
    h = ub * weights[0]
    rows = max(1, _CHUNK // max(L, 1))
    for s in range(0, n, rows):
        part = ub[succ[s : s + rows]]
        part *= weights[1:]
        h[s : s + rows] += part.sum(axis=1, dtype=np.uint64)
    return h


def _is_stable(block: np.ndarray, succ: np.ndarray, final: np.ndarray) -> bool:
    """Whether the partition ``block`` respects ``final`` and is a congruence of ``succ``."""
    _, rep = np.unique(block, return_index=True)  # first member of each block
    mine = rep[block]
    if not np.array_equal(final, final[mine]):
        return False
    rows = max(1, _CHUNK // max(succ.shape[1], 1))
    for s in range(0, len(block), rows):
        if not np.array_equal(block[succ[s : s + rows]], block[succ[mine[s : s + rows]]]):
            return False
    return True


def _moore_exact(succ: np.ndarray, final: np.ndarray) -> np.ndarray:
    """Moore partition refinement on exact signatures (the fallback of :func:`_moore`)."""
    block = final.astype(np.int64)
    n_blocks = len(np.unique(block))
    while True:
        sig = np.column_stack([block, block[succ]])
        _, new = np.unique(sig, axis=0, return_inverse=True)
        block = new.reshape(-1).astype(np.int64)
        n_new = int(block.max()) + 1
        if n_new == n_blocks:
            return block
        n_blocks = n_new


def _moore_small(succ: np.ndarray, final: np.ndarray) -> np.ndarray:
    """Moore partition refinement in plain Python (fastest for small tables)."""
    rows = succ.tolist()
    block = [1 if x else 0 for x in final.tolist()]
    n_blocks = len(set(block))
    while True:
        ids: dict[tuple, int] = {}
        new = [
            ids.setdefault((block[q], tuple([block[r] for r in row])), len(ids))
            for q, row in enumerate(rows)
        ]
        block = new
        if len(ids) == n_blocks:
            return np.array(block, dtype=np.int64)
        n_blocks = len(ids)


_WEIGHTS: list[np.ndarray] = []


def _weights(size: int) -> np.ndarray:
    """``size`` fixed odd 64-bit multipliers for :func:`_signature_hash`."""
    if not _WEIGHTS or len(_WEIGHTS[0]) < size:
        rng = np.random.default_rng(_WEIGHTS_SEED)
        _WEIGHTS[:] = [rng.integers(1, 2**63, size=max(size, 64), dtype=np.uint64) | np.uint64(1)]
    return _WEIGHTS[0][:size]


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


def _moore(succ: np.ndarray, final: np.ndarray) -> np.ndarray:
    """The coarsest congruence of ``succ`` that respects ``final``.

    Moore refinement with signatures compared by a 64-bit hash; after
    :data:`_MOORE_ROUNDS` rounds a long refinement (a deep chain of states) goes on with
    :func:`_hopcroft` when the table is small enough, and is refused past
    :data:`_MOORE_BUDGET` table entries read. The result is verified to be stable, which
    makes it exact (hashing never splits equivalent states, and a stable partition that
    respects ``final`` never merges inequivalent ones); on a collision the exact refinement
    runs instead.
    """
    n, L = succ.shape
    weights = _weights(L + 1)
    block = final.astype(np.int64)
    n_blocks = len(np.unique(block))
    rounds = 0
    while True:
        rounds += 1
        if rounds > _MOORE_ROUNDS and n * L <= _HOPCROFT_MAX:
            block = _hopcroft(succ, block)
            break
        if rounds * n * L > _MOORE_BUDGET:
            raise SpecError(
                f"formula too large to translate: minimising its DFA ({n:,} states, {L:,} "
                f"kinds of letters) takes too long; use fewer atoms per rule, or {_SPLIT}"
            )
        _, new = np.unique(_signature_hash(block, succ, weights), return_inverse=True)
        block = new.reshape(-1).astype(np.int64)
        n_new = int(block.max()) + 1
        if n_new == n_blocks:
            break
        n_blocks = n_new
    if _is_stable(block, succ, final):
        return block
    return _moore_exact(succ, final)  # pragma: no cover - needs a 64-bit hash collision


def _bfs_order(qdelta: np.ndarray, start: int) -> np.ndarray:
    """Blocks in BFS order from ``start``, successors taken in increasing letter order."""
    order = [start]
    if qdelta.shape[1] <= 16:
        seen_list = [False] * len(qdelta)
        seen_list[start] = True
        rows = qdelta.tolist()
        for b in order:
            for c in rows[b]:
                if not seen_list[c]:
                    seen_list[c] = True
                    order.append(c)
        return np.array(order, dtype=np.int64)
    seen = np.zeros(len(qdelta), dtype=bool)
    seen[start] = True
    for b in order:
        row = qdelta[b]
        new = row[~seen[row]]  # unseen targets in letter order, with repeats
        if new.size:
            uniq, first = np.unique(new, return_index=True)
            new = uniq[np.argsort(first)]
            seen[new] = True
            order.extend(new.tolist())
    return np.array(order, dtype=np.int64)


def _distinct_columns(succ: np.ndarray) -> np.ndarray:
    """Indices of one column of each kind (letters with equal columns behave alike), found by
    a 64-bit hash of the columns and verified exactly."""
    n, L = succ.shape
    if len(np.unique(succ[0])) == L:  # the first row already tells every letter apart
        return np.arange(L)
    weights = _weights(n)
    h = np.zeros(L, dtype=np.uint64)
    rows = max(1, _CHUNK // max(L, 1))
    for s in range(0, n, rows):
        part = succ[s : s + rows].astype(np.uint64)
        part *= weights[s : s + rows, None]
        h += part.sum(axis=0, dtype=np.uint64)
    _, first, inverse = np.unique(h, return_index=True, return_inverse=True)
    rep = first[inverse.reshape(-1)]
    for s in range(0, n, rows):
        if not np.array_equal(succ[s : s + rows], succ[s : s + rows][:, rep]):
            return np.arange(L)  # pragma: no cover - needs a 64-bit hash collision
    return np.sort(first)


def minimise(
    succ: np.ndarray, final: np.ndarray, initial: int
) -> tuple[np.ndarray, int, frozenset[int]]:
    """The minimal DFA of ``succ`` with final states ``final``, renumbered in BFS order from
    ``initial`` (which becomes state 0)."""
    if succ.size <= _SMALL:
        block = _moore_small(succ, final)
    else:
        # letters with the same column everywhere behave alike: refine over one of each
        cols = _distinct_columns(succ)
        block = _moore(succ if len(cols) == succ.shape[1] else np.take(succ, cols, axis=1), final)
    n_blocks = int(block.max()) + 1
    _, rep = np.unique(block, return_index=True)  # first member of each block
    if not np.array_equal(rep, np.arange(len(block))):
        succ = np.take(succ, rep, axis=0)
    qdelta = np.take(block, succ)
    perm = _bfs_order(qdelta, int(block[initial]))  # new -> old block
    old_to_new = np.full(n_blocks, -1, dtype=np.int64)
    old_to_new[perm] = np.arange(len(perm))
    delta = np.take(old_to_new, np.take(qdelta, perm, axis=0))
    final_blocks = {int(block[q]) for q in np.flatnonzero(final)}
    fin = frozenset(int(old_to_new[b]) for b in final_blocks if old_to_new[b] >= 0)
    return delta, 0, fin


def explicit_translate(formula, kind=None):
    """``(kind, aps, initial, final, delta)`` of the old explicit translation of ``formula``."""
    from riskltl.logic.automaton import MAX_RESIDUALS, MAX_WORK, translate
    from riskltl.logic.formula import atoms
    from riskltl.logic.fragments import is_cosafe
    from riskltl.logic.parser import parse
    from riskltl.logic.transform import nnf, simplify

    f = parse(formula) if isinstance(formula, str) else formula
    if kind is None:
        kind = translate(f).kind  # the fragment choice, not the construction
    aps = tuple(sorted(atoms(f)))
    target = f if kind == "cosafe" else Not(f)
    body = nnf(simplify(target))
    if not is_cosafe(body):  # pragma: no cover
        body = nnf(target)
    limits = Limits(MAX_RESIDUALS, 1 << 24, MAX_WORK)
    pr = Progression(body, aps, MAX_WORK)
    states, succ, edges = residual_graph(pr, len(aps), limits)
    valid = valid_states(states, edges)
    delta, initial, final = minimise(succ, valid, 0)
    return kind, aps, initial, final, delta
