"""Compact Boolean guards of DFA edges: Quine–McCluskey prime implicants and a greedy cover.

This module owns :func:`guard_text`, the text of a Boolean function over a DFA's atomic
propositions that is true exactly on a given set of letters (letter ``k`` has bit ``i`` set iff
``aps[i]`` holds), and :func:`cubes_text`, the text of a union of cubes (the paths of a
transition diagram) with adjacent cubes merged, which needs no letters.
:meth:`~riskltl.logic.automaton.DFA.to_dot` and the drawing label edges with them: with
:func:`guard_text` up to :data:`EXACT_GUARD_ATOMS` atoms, with :func:`cubes_text` beyond.
"""

from __future__ import annotations

from typing import Iterable

__all__ = ["guard_text", "cubes_text", "EXACT_GUARD_ATOMS"]

#: Atoms up to which edge guards are minimal sums of products found from the letters.
EXACT_GUARD_ATOMS = 8
_MERGE_MAX = 2000  # most cubes of one edge that are merged pairwise


def guard_text(letters: Iterable[int], aps: tuple[str, ...]) -> str:
    """A compact Boolean guard over ``aps`` that is true exactly on ``letters``.

    Examples
    --------
    >>> guard_text([1, 3], ("a", "b"))
    'a'
    >>> guard_text([0, 3], ("a", "b"))
    'a & b | !a & !b'
    >>> guard_text(range(4), ("a", "b")), guard_text([], ("a", "b"))
    ('true', 'false')
    """
    n = len(aps)
    full = (1 << n) - 1
    minterms = sorted(set(int(k) for k in letters))
    if not minterms:
        return "false"
    if len(minterms) == 1 << n:
        return "true"
    # implicant = (value, dontcare mask); value has zeros at dontcare bits
    current = {(m, 0) for m in minterms}
    primes: set[tuple[int, int]] = set()
    while current:
        used: set[tuple[int, int]] = set()
        nxt: set[tuple[int, int]] = set()
        items = sorted(current)
        for i, (v1, m1) in enumerate(items):
            for v2, m2 in items[i + 1 :]:
                if m1 != m2:
                    continue
                diff = v1 ^ v2
                if diff and diff & (diff - 1) == 0:
                    nxt.add((v1 & ~diff, m1 | diff))
                    used.add((v1, m1))
                    used.add((v2, m2))
        primes |= current - used
        current = nxt

    def covers(imp: tuple[int, int], k: int) -> bool:
        v, m = imp
        return (k & ~m & full) == v

    uncovered = set(minterms)
    chosen: list[tuple[int, int]] = []
    ordered = sorted(primes, key=lambda p: (-bin(p[1]).count("1"), p[0], p[1]))
    # essential primes first, then greedy
    for k in minterms:
        cov = [p for p in ordered if covers(p, k)]
        if len(cov) == 1 and cov[0] not in chosen:
            chosen.append(cov[0])
    for p in chosen:
        uncovered -= {k for k in uncovered if covers(p, k)}
    while uncovered:
        best = max(ordered, key=lambda p: sum(covers(p, k) for k in uncovered))
        chosen.append(best)
        uncovered -= {k for k in uncovered if covers(best, k)}

    def term(imp: tuple[int, int]) -> str:
        v, m = imp
        lits = [
            (aps[i] if v >> i & 1 else "!" + aps[i]) for i in range(n) if not m >> i & 1
        ]
        return " & ".join(lits) if lits else "true"

    chosen.sort(key=lambda p: (-(p[0]), p[1]))
    return " | ".join(term(p) for p in chosen)


def cubes_text(cubes: Iterable[tuple[int, int]], aps: tuple[str, ...]) -> str:
    """The text of the union of ``cubes`` over ``aps``; a cube ``(care, value)`` holds the
    letters ``k`` with ``k & care == value``. Two cubes that differ in one cared-for bit are
    merged until none are left, then cubes inside others are dropped (up to 2000 cubes).

    Examples
    --------
    >>> cubes_text([(3, 1), (3, 3)], ("a", "b"))
    'a'
    >>> cubes_text([(1, 0), (3, 3)], ("a", "b")), cubes_text([(0, 0)], ("a",))
    ('a & b | !a', 'true')
    """
    cur = {(int(c), int(v) & int(c)) for c, v in cubes}
    if not cur:
        return "false"
    if len(cur) == 1:
        ((care, value),) = cur
        return _term(care, value, aps)
    if len(cur) <= _MERGE_MAX:
        changed = True
        while changed:
            changed = False
            for care, value in sorted(cur):
                for b in range(len(aps)):
                    bit = 1 << b
                    if care & bit and (care, value ^ bit) in cur and (care, value) in cur:
                        cur -= {(care, value), (care, value ^ bit)}
                        cur.add((care & ~bit, value & ~bit))
                        changed = True
                        break
        cur = {(c, v) for c, v in cur
               if not any((c2, v2) != (c, v) and c2 & c == c2 and v & c2 == v2 for c2, v2 in cur)}

    return " | ".join(_term(c, v, aps) for c, v in sorted(cur, key=lambda p: (-p[1], p[0])))


def _term(care: int, value: int, aps: tuple[str, ...]) -> str:
    """The conjunction of the literals of cube ``(care, value)``."""
    if not care:
        return "true"
    lits = []
    i = 0
    while care >> i:
        if care >> i & 1:
            lits.append(aps[i] if value >> i & 1 else "!" + aps[i])
        i += 1
    return " & ".join(lits)
