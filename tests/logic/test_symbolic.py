"""Symbolic transitions (issue 16): the guard-based translation gives exactly the DFAs of the
explicit-letter construction it replaced, and the guards behave as a transition function.

Oracles: ``explicit_reference.explicit_translate`` (the previous construction, every letter
enumerated, kept verbatim in the tests) and the lasso semantics of
:func:`riskltl.logic.semantics.holds_on_lasso` (no shared code with either construction).
"""

from __future__ import annotations

import itertools
import json
import random

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from explicit_reference import explicit_translate
from ltl_strategies import formulas
from riskltl.errors import FragmentError, SpecError
from riskltl.logic.automaton import DFA, MAX_TABLE, translate
from riskltl.logic.bdd import Diagrams, TransitionDiagram
from riskltl.logic.formula import (
    FALSE,
    TRUE,
    Always,
    And,
    Atom,
    Eventually,
    Next,
    Not,
    Or,
    Release,
    Until,
    WeakUntil,
)
from riskltl.logic.parser import parse
from riskltl.logic.semantics import holds_on_lasso

SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _same_as_explicit(f, kind=None) -> DFA:
    """Translate ``f`` both ways and assert the same DFA: table, numbering and final states."""
    try:
        d = translate(f, kind)
    except FragmentError:
        return None  # type: ignore[return-value]
    k, aps, initial, final, delta = explicit_translate(f, d.kind)
    assert (d.kind, d.aps, d.initial, d.final) == (k, aps, initial, final)
    assert np.array_equal(d.delta, delta), str(f)
    return d


@SETTINGS
@given(formulas)
def test_random_formulas_match_the_explicit_construction(f):
    _same_as_explicit(f)


# wider random formulas: 6 atoms, the fragments' operators, up to 12 leaves
_NAMES6 = tuple("abcdef")
_leaves6 = st.one_of(st.sampled_from([TRUE, FALSE]), st.sampled_from([Atom(x) for x in _NAMES6]),
                     st.sampled_from([Not(Atom(x)) for x in _NAMES6]))


def _ext6(kids):
    return st.one_of(
        st.builds(And, kids, kids), st.builds(Or, kids, kids), st.builds(Next, kids),
        st.builds(Eventually, kids), st.builds(Always, kids), st.builds(Until, kids, kids),
        st.builds(Release, kids, kids), st.builds(WeakUntil, kids, kids), st.builds(Not, kids),
    )


formulas6 = st.recursive(_leaves6, _ext6, max_leaves=12)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(formulas6)
def test_wider_random_formulas_match_the_explicit_construction(f):
    _same_as_explicit(f)


@pytest.mark.parametrize("text", [
    " & ".join(f"F a{i}" for i in range(1, 9)),
    " | ".join(f"G a{i}" for i in range(1, 8)),
    "G(a -> X X X X X X X X b)",
    "G(a -> X b) & G(c -> X X !a) & G(d -> (e W f))",
    "(a U b) U (c U (d U !a))",
    "F(a & X(b & X(c & X(d & X e))))",
    "G(p -> !c) ",
    "G(!c & !o & !s)",
    "F a & F b & (!c U d) & X X (e | f)",
    " & ".join(f"G(a{i} -> X a{(i + 1) % 6})" for i in range(6)),
    "(a1 U a2) & (a3 U a4) & (a5 U a6) & (a7 U a8)",
])
def test_hand_picked_formulas_match_the_explicit_construction(text):
    d = _same_as_explicit(parse(text))
    assert d is not None


def test_eleven_eventualities_match_the_explicit_construction():
    text = " & ".join(f"F a{i}" for i in range(1, 12))
    d = _same_as_explicit(text)
    assert d.num_states == 2048


# ---------------------------------------------------------------------------------------------
# the guards as a transition function
# ---------------------------------------------------------------------------------------------


@SETTINGS
@given(formulas)
def test_guards_are_disjoint_complete_and_agree_with_step(f):
    try:
        d = translate(f)
    except FragmentError:
        return
    letters = np.arange(d.num_letters)
    for q in range(d.num_states):
        hit = np.zeros(d.num_letters, dtype=int)
        for r, cubes in d.guards(q):
            for care, value in cubes:
                m = (letters & care) == value
                hit += m
                assert (d.delta[q, m] == r).all()
        assert (hit == 1).all()  # disjoint and complete
        assert [d.step(q, int(k)) for k in letters] == d.delta[q].tolist()
    qs, ks = np.meshgrid(np.arange(d.num_states), letters, indexing="ij")
    assert np.array_equal(d.successors_of(qs, ks), d.delta)
    # the successors of each state in the order of their smallest letter
    for q in range(d.num_states):
        first = list(dict.fromkeys(d.delta[q].tolist()))
        assert [r for r, _ in d.guards(q)] == first == d.diagram.successors(q)


def test_diagram_round_trips_through_the_table_and_json():
    for text in ["a U b", "G(a -> X b) & G(c -> X X !a)", " & ".join(f"F a{i}" for i in range(1, 7))]:
        d = translate(text)
        e = DFA(d.formula, d.kind, d.aps, d.initial, d.final, delta=d.delta)
        assert e == d and hash(e) == hash(d) and e.diagram == d.diagram
        assert DFA.from_json(json.loads(json.dumps(d.to_json()))) == d


def test_many_atoms_use_guards_in_json_and_refuse_the_table():
    text = " & ".join(f"F a{i}" for i in range(1, 9)) + " & " + " & ".join(f"!b{i}" for i in range(1, 12))
    d = translate(text)  # 19 atoms: 2^19 letters per state, 256 states, few guards
    assert len(d.aps) == 19 and d.num_states == 1 + 2**8 + 1  # start, subsets of a1..a8, reject
    data = d.to_json()
    assert "delta" not in data and len(data["guards"]) == d.num_states
    back = DFA.from_json(json.loads(json.dumps(data)))
    assert back == d
    with pytest.raises(SpecError, match="full table would have"):
        _ = d.delta
    assert d.num_states * d.num_letters > MAX_TABLE


def test_diagram_checks():
    d = translate("a U b")
    with pytest.raises(SpecError, match="exactly one of delta"):
        DFA("a", "cosafe", ("a",), 0, frozenset())
    with pytest.raises(SpecError, match="over 1 atoms"):
        DFA("a U b", "cosafe", ("a",), 0, frozenset(), diagram=d.diagram)
    bad = TransitionDiagram(2, d.diagram.var, d.diagram.lo, d.diagram.hi, d.diagram.root[:1])
    with pytest.raises(SpecError, match="states in 0..0"):
        DFA("a U b", "cosafe", d.aps, 0, frozenset(), diagram=bad)
    guards = d.to_json()
    guards = {k: v for k, v in guards.items() if k != "delta"}
    with pytest.raises(SpecError, match="overlap"):
        DFA.from_json({**guards, "guards": [[[0, [[0, 0]]], [1, [[1, 1]]]], [[1, [[0, 0]]]], [[2, [[0, 0]]]]]})
    with pytest.raises(SpecError, match="covering all 4 letters"):
        DFA.from_json({**guards, "guards": [[[0, [[1, 1]]]], [[1, [[0, 0]]]], [[2, [[0, 0]]]]]})
    with pytest.raises(AttributeError, match="immutable"):
        d.initial = 1  # type: ignore[misc]


def test_tiny_diagram_store():
    """``apply`` against brute force on random functions over 4 variables."""
    rng = random.Random(5)
    for _ in range(30):
        dd = Diagrams(4)
        tables = [[rng.randrange(3) for _ in range(16)] for _ in range(2)]
        roots = []
        for t in tables:
            dg = TransitionDiagram.from_dense(np.array([t]))
            # rebuild in the store by Shannon expansion from the top variable
            def build(v, base, t=t, dd=dd):
                if v < 0:
                    return ~t[base]
                return dd.mk(v, build(v - 1, base), build(v - 1, base | 1 << v))
            roots.append(build(3, 0))
            assert [dd.evaluate(roots[-1], k) for k in range(16)] == t
            assert dg.dense()[0].tolist() == t
        f = dd.apply(roots[0], roots[1], lambda a, b: 3 * a + b, {})
        assert [dd.evaluate(f, k) for k in range(16)] == [3 * a + b for a, b in zip(*tables)]
        assert dd.leaves(f) == list(dict.fromkeys(3 * a + b for a, b in zip(*tables)))
        assert dd.num_paths(f) == len(TransitionDiagram(4, *dd.arrays(), [f]).paths(0))


# ---------------------------------------------------------------------------------------------
# many atoms, checked against the lasso semantics (no table over the letters exists)
# ---------------------------------------------------------------------------------------------


def _run_from(d: DFA, q: int, word) -> int:
    for props in word:
        q = d.step(q, d.letter(props))
    return q


def _random_props(rng: random.Random, aps: tuple[str, ...]) -> frozenset[str]:
    return frozenset(p for p in aps if rng.random() < 0.5)


@pytest.mark.parametrize("text, kind", [
    ("F(" + " & ".join(f"a{i}" for i in range(20)) + ") | F(b & X c)", "cosafe"),
    ("G(" + " | ".join(f"a{i}" for i in range(22)) + ")", "safety"),
    (" & ".join(f"G(a{i} -> X !a{i + 1})" for i in range(0, 20, 2)), "safety"),
    ("(a0 U (" + " & ".join(f"a{i}" for i in range(1, 8)) + ")) & (b0 U (" + " | ".join(
        f"b{i}" for i in range(1, 8)) + ")) & F(c0 & X(" + " | ".join(f"c{i}" for i in range(1, 8)) + "))",
     "cosafe"),
])
def test_many_atoms_agree_with_the_lasso_semantics(text, kind):
    f = parse(text)
    d = translate(f, kind)
    assert len(d.aps) >= 20
    rng = random.Random(11)
    for trial in range(300):
        u = [_random_props(rng, d.aps) if rng.random() < 0.5 else frozenset() for _ in range(rng.randint(0, 3))]
        v = [_random_props(rng, d.aps) for _ in range(rng.randint(1, 3))]
        if trial % 3 == 0:  # mostly-true / all-false letters hit the corner guards
            v = [frozenset(p for p in d.aps if rng.random() < 0.9) if rng.random() < 0.5 else frozenset()
                 for _ in v]
        q = d.run(u)[-1] if u else d.initial
        seen = set()
        while q not in seen:  # the run on u·v^ω, one loop at a time, until it repeats
            seen.add(q)
            q = _run_from(d, q, v)  # final states are sinks: a final run stays final
        holds = holds_on_lasso(f, u, v)
        assert d.is_final(q) == (holds if kind == "cosafe" else not holds), (u, v)


def test_bdd_paths_enumerate_guards_in_letter_order():
    d = translate("G(a -> X b) & G(c -> X X !(d & e))")
    for q in range(d.num_states):
        paths = d.diagram.paths(q)
        smallest = [value for _, value, _ in paths]
        assert smallest == sorted(smallest)
        st_, care, value, target = d.diagram.all_paths()
        mine = [(int(c), int(v), int(t)) for s, c, v, t in zip(st_, care, value, target) if s == q]
        assert mine == paths
    assert list(itertools.islice(d.edge_guards(), 1)) == [(0, 0)]
