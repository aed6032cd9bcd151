"""Multi-terminal decision diagrams over a DFA's atoms: the symbolic transition relation.

This module owns :class:`Diagrams`, a tiny reduced ordered multi-terminal BDD store (pure
Python, hash-consed nodes, memoised ``apply``) used while a formula is translated, and
:class:`TransitionDiagram`, the frozen numpy form a :class:`~riskltl.logic.automaton.DFA` keeps:
one diagram per state whose leaves are the successor states.

Conventions. Variable ``i`` is bit ``i`` of a letter (proposition ``aps[i]``). A node tests its
variable and goes to ``lo`` when the bit is 0, to ``hi`` when it is 1; the root side tests the
*highest* variable, so a node's children test lower variables only. A leaf with value ``v >= 0``
is the node id ``~v`` (a negative int); inner nodes have ids ``>= 0``. Diagrams are reduced
(no node with ``lo == hi``, no two nodes with the same ``(var, lo, hi)``), hence canonical: two
states have the same successor on every letter iff their roots are equal.

With the highest variable at the root, the paths of a diagram taken ``lo`` before ``hi`` meet
the letters in increasing order of the smallest letter of each path, so :meth:`Diagrams.leaves`
lists successors in the order of the smallest letter that reaches them (the BFS numbering of
the DFA needs exactly this order).

Examples
--------
>>> d = Diagrams(2)
>>> a = d.mk(0, ~0, ~1)                # the leaf is bit 0 of the letter
>>> b = d.mk(1, ~0, ~1)
>>> f = d.apply(a, b, max, {})         # leafwise max: "a or b"
>>> [d.evaluate(f, k) for k in range(4)]
[0, 1, 1, 1]
>>> d.leaves(f)
[0, 1]
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from riskltl.errors import SpecError

__all__ = ["Diagrams", "TransitionDiagram", "reduce_relabel", "unique_pairs"]


class Diagrams:
    """A store of hash-consed decision-diagram nodes over ``n_vars`` variables.

    Parameters
    ----------
    n_vars
        Number of variables (atoms).
    max_nodes
        Most inner nodes; one more is refused with a :class:`SpecError` (``None``: no limit).
    """

    def __init__(self, n_vars: int, max_nodes: int | None = None):
        self.n_vars = n_vars
        self.var: list[int] = []
        self.lo: list[int] = []
        self.hi: list[int] = []
        self.paths: list[int] = []  # paths[u]: number of paths from node u to a leaf
        self.unique: dict[tuple[int, int, int], int] = {}
        self.max_nodes = max_nodes
        self.steps = 0  # recursive apply calls, for the caller's work limit

    def mk(self, v: int, lo: int, hi: int) -> int:
        """The node testing variable ``v`` with children ``lo`` (bit 0) and ``hi`` (bit 1)."""
        if lo == hi:
            return lo
        key = (v, lo, hi)
        u = self.unique.get(key)
        if u is None:
            u = len(self.var)
            if self.max_nodes is not None and u >= self.max_nodes:
                raise SpecError(
                    f"formula too large to translate: its transition guards need more than "
                    f"{self.max_nodes:,} decision-diagram nodes; use fewer atoms per rule, or "
                    f"split the rule into several smaller rules (each translated on its own)"
                )
            self.var.append(v)
            self.lo.append(lo)
            self.hi.append(hi)
            paths = self.paths
            paths.append((1 if lo < 0 else paths[lo]) + (1 if hi < 0 else paths[hi]))
            self.unique[key] = u
        return u

    def apply(self, f: int, g: int, op: Callable[[int, int], int], memo: dict,
              absorb: int | None = None, unit: int | None = None) -> int:
        """The diagram of ``op(f(σ), g(σ))`` for every letter ``σ`` (``op`` on leaf values).

        ``absorb`` is a leaf value with ``op(absorb, x) = absorb`` and ``unit`` one with
        ``op(unit, x) = x`` (both optional); they cut the recursion short. ``memo`` caches
        ``(f, g)`` pairs for this ``op`` (keep one per ``op``).
        """
        if f < 0:
            if ~f == absorb:
                return f
            if ~f == unit:
                return g
            if g < 0:
                if ~g == absorb:
                    return g
                return ~op(~f, ~g)
        if g < 0:
            if ~g == absorb:
                return g
            if ~g == unit:
                return f
        key = (f, g)
        r = memo.get(key)
        if r is not None:
            return r
        self.steps += 1
        var = self.var
        vf = var[f] if f >= 0 else -1
        vg = var[g] if g >= 0 else -1
        v = vf if vf > vg else vg
        f0, f1 = (self.lo[f], self.hi[f]) if vf == v else (f, f)
        g0, g1 = (self.lo[g], self.hi[g]) if vg == v else (g, g)
        r = self.mk(v, self.apply(f0, g0, op, memo, absorb, unit),
                    self.apply(f1, g1, op, memo, absorb, unit))
        memo[key] = r
        return r

    def num_paths(self, f: int) -> int:
        """Number of paths of ``f`` (its guard cubes: disjoint, one per path)."""
        return 1 if f < 0 else self.paths[f]

    def leaves(self, f: int) -> list[int]:
        """Distinct leaf values of ``f``, in the order of the smallest letter reaching each."""
        if f < 0:
            return [~f]
        out: list[int] = []
        seen_leaf: set[int] = set()
        seen: set[int] = set()
        stack = [f]
        lo, hi = self.lo, self.hi
        while stack:
            u = stack.pop()
            if u < 0:
                if u not in seen_leaf:
                    seen_leaf.add(u)
                    out.append(~u)
                continue
            if u in seen:
                continue
            seen.add(u)
            stack.append(hi[u])
            stack.append(lo[u])
        return out

    def evaluate(self, f: int, letter: int) -> int:
        """The leaf value of ``f`` on ``letter``."""
        while f >= 0:
            f = self.hi[f] if letter >> self.var[f] & 1 else self.lo[f]
        return ~f

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(var, lo, hi)`` of all nodes as ``int64`` arrays (views of a buffer that grows by
        doubling, so repeated calls convert only the nodes made since the last one)."""
        n = len(self.var)
        buf = getattr(self, "_buf", None)
        done = getattr(self, "_buf_n", 0)
        if buf is None or buf.shape[1] < n:
            new = np.zeros((3, max(1024, 2 * n)), dtype=np.int64)
            if buf is not None:
                new[:, :done] = buf[:, :done]
            buf = self._buf = new
        if done < n:
            buf[0, done:n] = self.var[done:n]
            buf[1, done:n] = self.lo[done:n]
            buf[2, done:n] = self.hi[done:n]
            self._buf_n = n
        return buf[0, :n], buf[1, :n], buf[2, :n]

    def leaves_of_many(self, roots: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """Distinct leaf values of every root, vectorised: ``(index into roots, leaf)`` pairs,
        sorted by index then leaf."""
        var, lo, hi = self.arrays()
        idx = np.arange(len(roots), dtype=np.int64)
        node = np.asarray(roots, dtype=np.int64)
        out_i, out_leaf = [], []
        while idx.size:
            leaf = node < 0
            out_i.append(idx[leaf])
            out_leaf.append(~node[leaf])
            idx, node = idx[~leaf], node[~leaf]
            if not idx.size:
                break
            idx = np.concatenate([idx, idx])
            node = np.concatenate([lo[node], hi[node]])
            off = max(1, 1 - int(node.min()))
            width = len(var) + off
            key = _sorted_unique(idx * width + (node + off))
            idx, node = key // width, key % width - off
        i, leaf = np.concatenate(out_i), np.concatenate(out_leaf)
        width = int(leaf.max(initial=0)) + 1
        key = _sorted_unique(i * width + leaf)
        return key // width, key % width


def reduce_relabel(
    var: np.ndarray, lo: np.ndarray, hi: np.ndarray, roots: np.ndarray, leaf_map: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The reduced diagrams of ``roots`` after replacing each leaf value ``v`` by ``leaf_map[v]``.

    Vectorised over the nodes of each variable, lowest variable first. Returns ``(var, lo, hi,
    roots)`` of a fresh, compact store in which equal functions have equal root ids (the nodes
    are numbered level by level, in order of ``(lo, hi)``).
    """
    n = len(var)
    if n <= _SMALL:
        return _reduce_relabel_small(var, lo, hi, roots, leaf_map)
    canon = np.zeros(n, dtype=np.int64)
    out_var: list[np.ndarray] = []
    out_lo: list[np.ndarray] = []
    out_hi: list[np.ndarray] = []
    count = 0
    if n:
        order = np.argsort(var, kind="stable")
        levels = np.searchsorted(var[order], np.arange(int(var.max()) + 2))

        def value(x: np.ndarray) -> np.ndarray:
            leaf = x < 0
            return np.where(leaf, ~leaf_map[np.where(leaf, ~x, 0)], canon[np.where(leaf, 0, x)])

        for v in range(len(levels) - 1):
            nodes = order[levels[v] : levels[v + 1]]
            if not nodes.size:
                continue
            a, b = value(lo[nodes]), value(hi[nodes])
            same = a == b
            canon[nodes[same]] = a[same]
            keep = nodes[~same]
            if keep.size:
                ua, ub, inv = unique_pairs(a[~same], b[~same])
                canon[keep] = count + inv
                out_var.append(np.full(len(ua), v, dtype=np.int64))
                out_lo.append(ua)
                out_hi.append(ub)
                count += len(ua)
        new_roots = value(roots)
    else:
        new_roots = ~leaf_map[~roots]

    def cat(parts: list[np.ndarray]) -> np.ndarray:
        return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)

    return cat(out_var), cat(out_lo), cat(out_hi), new_roots.astype(np.int64)


_SMALL = 4096  # stores up to this many nodes are reduced in plain Python (numpy's overheads)


def _reduce_relabel_small(var, lo, hi, roots, leaf_map):
    """:func:`reduce_relabel` in plain Python, for small stores (same contract)."""
    V, L, H, lm = var.tolist(), lo.tolist(), hi.tolist(), leaf_map.tolist()
    canon = [0] * len(V)
    unique: dict[tuple[int, int, int], int] = {}
    out_v: list[int] = []
    out_l: list[int] = []
    out_h: list[int] = []
    for u in sorted(range(len(V)), key=V.__getitem__):  # children test lower variables
        a, b = L[u], H[u]
        a = ~lm[~a] if a < 0 else canon[a]
        b = ~lm[~b] if b < 0 else canon[b]
        if a == b:
            canon[u] = a
            continue
        key = (V[u], a, b)
        c = unique.get(key)
        if c is None:
            c = unique[key] = len(out_v)
            out_v.append(V[u])
            out_l.append(a)
            out_h.append(b)
        canon[u] = c
    new_roots = [~lm[~r] if r < 0 else canon[r] for r in np.asarray(roots).tolist()]
    return (np.array(out_v, dtype=np.int64), np.array(out_l, dtype=np.int64),
            np.array(out_h, dtype=np.int64), np.array(new_roots, dtype=np.int64))


class TransitionDiagram:
    """The transition function of a DFA as one decision diagram per state (read-only arrays).

    The nodes are renumbered canonically on construction (depth first from the roots in state
    order, ``lo`` before ``hi``), so equal transition functions give equal arrays.

    Parameters
    ----------
    n_vars
        Number of atoms (bits of a letter).
    var, lo, hi
        Inner nodes: node ``u`` tests bit ``var[u]`` and goes to ``lo[u]`` / ``hi[u]``; a child
        ``< 0`` is the leaf ``~child`` (a successor state).
    root
        ``root[q]``: the node (or leaf) of state ``q``.
    """

    def __init__(self, n_vars: int, var, lo, hi, root):
        self.n_vars = int(n_vars)
        var, lo, hi, root = (np.asarray(x, dtype=np.int64).reshape(-1) for x in (var, lo, hi, root))
        if not len(var) == len(lo) == len(hi):
            raise SpecError("TransitionDiagram: var, lo and hi must have the same length")
        var, lo, hi, root = _canonical(var, lo, hi, root)
        for x in (var, lo, hi, root):
            x.setflags(write=False)
        self.var, self.lo, self.hi, self.root = var, lo, hi, root

    @property
    def num_nodes(self) -> int:
        """Number of inner nodes."""
        return int(self.var.size)

    def evaluate(self, q: np.ndarray, letters: np.ndarray) -> np.ndarray:
        """Successors of states ``q`` on ``letters`` (arrays of one shape), vectorised.

        Each round moves every unfinished entry one node down; a path is at most ``n_vars``
        nodes long.
        """
        q = np.asarray(q, dtype=np.int64)
        shape = q.shape
        letters = np.broadcast_to(np.asarray(letters, dtype=np.int64), shape).reshape(-1)
        cur = self.root[q.reshape(-1)]
        for _ in range(self.n_vars + 1):
            inner = np.flatnonzero(cur >= 0)
            if not inner.size:
                break
            u = cur[inner]
            bit = (letters[inner] >> self.var[u]) & 1
            cur[inner] = np.where(bit == 1, self.hi[u], self.lo[u])
        return (~cur).reshape(shape)

    def dense(self) -> np.ndarray:
        """The full table ``(num_states, 2**n_vars)`` of successors (letter ``k`` in column ``k``)."""
        if not self.var.size:
            return np.repeat(~self.root[:, None], 1 << self.n_vars, axis=1)
        cur = self.root[:, None].copy()
        for v in range(self.n_vars - 1, -1, -1):
            u = np.where(cur >= 0, cur, 0)
            test = (cur >= 0) & (self.var[u] == v)
            c0 = np.where(test, self.lo[u], cur)
            c1 = np.where(test, self.hi[u], cur)
            cur = np.stack([c0, c1], axis=2).reshape(len(self.root), -1)
        return ~cur

    def paths(self, q: int) -> list[tuple[int, int, int]]:
        """The paths of state ``q`` as ``(care, value, target)``: the letters ``k`` with
        ``k & care == value`` go to ``target``. Disjoint, covering every letter, in increasing
        order of their smallest letter."""
        out: list[tuple[int, int, int]] = []
        stack = [(int(self.root[q]), 0, 0)]
        var, lo, hi = self.var, self.lo, self.hi
        while stack:
            u, care, value = stack.pop()
            if u < 0:
                out.append((care, value, ~u))
                continue
            bit = 1 << int(var[u])
            stack.append((int(hi[u]), care | bit, value | bit))
            stack.append((int(lo[u]), care | bit, value))
        return out

    def all_paths(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The paths of every state, vectorised: ``(state, care, value, target)`` arrays sorted
        by state, then by ``value`` (the smallest letter of the path)."""
        st = np.arange(len(self.root), dtype=np.int64)
        node = self.root.copy()
        care = np.zeros_like(st)
        value = np.zeros_like(st)
        done: list[tuple[np.ndarray, ...]] = []
        for _ in range(self.n_vars + 1):
            leaf = node < 0
            done.append((st[leaf], care[leaf], value[leaf], ~node[leaf]))
            inner = ~leaf
            if not inner.any():
                break
            st, node, care, value = st[inner], node[inner], care[inner], value[inner]
            bit = np.left_shift(1, self.var[node])
            st = np.concatenate([st, st])
            care = np.concatenate([care | bit, care | bit])
            value = np.concatenate([value, value | bit])
            node = np.concatenate([self.lo[node], self.hi[node]])
        st, care, value, target = (np.concatenate(x) for x in zip(*done))
        order = np.lexsort((value, st))
        return st[order], care[order], value[order], target[order]

    def successor_lists(self) -> list[list[int]]:
        """Per state, its distinct successors in the order of the smallest letter reaching each."""
        st, _, _, target = self.all_paths()
        n = len(self.root)
        key = st * n + target
        _, first = np.unique(key, return_index=True)
        first.sort()  # first path of each (state, target), in (state, letter) order
        st, target = st[first], target[first]
        cuts = np.searchsorted(st, np.arange(n + 1))
        flat = target.tolist()
        return [flat[cuts[q] : cuts[q + 1]] for q in range(n)]

    def successors(self, q: int) -> list[int]:
        """Distinct successors of ``q`` in the order of the smallest letter reaching each."""
        seen: dict[int, None] = {}
        for _, _, r in self.paths(q):
            seen.setdefault(r)
        return list(seen)

    @classmethod
    def from_dense(cls, delta: np.ndarray) -> "TransitionDiagram":
        """The reduced diagrams of a full table ``(num_states, 2**n)`` (vectorised per level)."""
        delta = np.asarray(delta, dtype=np.int64)
        n_states, n_letters = delta.shape
        n_vars = n_letters.bit_length() - 1
        cur = ~delta  # leaves
        var_parts, lo_parts, hi_parts = [], [], []
        count = 0
        for v in range(n_vars):
            pairs = cur.reshape(n_states, -1, 2)
            a, b = pairs[..., 0].reshape(-1), pairs[..., 1].reshape(-1)
            same = a == b
            nxt = np.where(same, a, 0)
            if (~same).any():
                ua, ub, inv = unique_pairs(a[~same], b[~same])
                nxt[~same] = count + inv
                var_parts.append(np.full(len(ua), v, dtype=np.int64))
                lo_parts.append(ua)
                hi_parts.append(ub)
                count += len(ua)
            cur = nxt.reshape(n_states, -1)
        cat = (lambda p: np.concatenate(p) if p else np.zeros(0, dtype=np.int64))
        return cls(n_vars, cat(var_parts), cat(lo_parts), cat(hi_parts), cur.reshape(-1))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, TransitionDiagram):
            return NotImplemented
        return self.n_vars == other.n_vars and all(
            np.array_equal(x, y) for x, y in ((self.var, other.var), (self.lo, other.lo),
                                              (self.hi, other.hi), (self.root, other.root)))

    def __hash__(self) -> int:
        return hash((self.n_vars, self.var.tobytes(), self.lo.tobytes(), self.hi.tobytes(),
                     self.root.tobytes()))


def unique_pairs(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The distinct pairs ``(a[i], b[i])`` of two integer arrays, sorted, and the index of
    each pair among them: ``(first, second, inverse)``."""
    off = 1 - min(int(a.min()), int(b.min()), 0)
    width = max(int(a.max()), int(b.max())) + off + 1
    uniq, inv = np.unique((a + off) * width + (b + off), return_inverse=True)
    return uniq // width - off, uniq % width - off, inv.reshape(-1)


def _sorted_unique(x: np.ndarray) -> np.ndarray:
    """The distinct values of the integer array ``x``, sorted (``np.unique`` without its
    overheads)."""
    x = np.sort(x)
    if x.size:
        x = x[np.concatenate(([True], x[1:] != x[:-1]))]
    return x


def _canonical(var: np.ndarray, lo: np.ndarray, hi: np.ndarray, root: np.ndarray):
    """Nodes reachable from ``root``, renumbered depth first (roots in order, lo before hi),
    children before nothing: a node's number is its first visit."""
    new = np.full(len(var), -1, dtype=np.int64)
    order: list[int] = []
    lo_l, hi_l = lo.tolist(), hi.tolist()
    for r in root.tolist():
        stack = [r]
        while stack:
            u = stack.pop()
            if u < 0 or new[u] >= 0:
                continue
            new[u] = len(order)
            order.append(u)
            stack.append(hi_l[u])
            stack.append(lo_l[u])
    idx = np.array(order, dtype=np.int64)

    def remap(x: np.ndarray) -> np.ndarray:
        return np.where(x < 0, x, new[np.where(x < 0, 0, x)])

    if not idx.size:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64), root.copy()
    return var[idx].copy(), remap(lo[idx]), remap(hi[idx]), remap(root)
