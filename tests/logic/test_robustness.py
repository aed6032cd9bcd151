"""Reliability of riskltl.logic on wide, deep, huge and ill-typed formulas.

Every walk of a formula tree is iterative, so long flat chains and deep trees built through the
API never raise ``RecursionError``; the parser states its nesting limit; ``translate`` states
its limits (atoms, residuals, transitions, steps) and refuses past them at once with a
``SpecError`` that says what to do; the node constructors check their arguments.
"""

from __future__ import annotations

import copy
import pickle
import time

import pytest
from click.testing import CliRunner

from riskltl.cli import cli
from riskltl.errors import FragmentError, RiskLTLError, SpecError
from riskltl.logic import automaton
from riskltl.logic.automaton import MAX_ATOMS, MAX_RESIDUALS, translate
from riskltl.logic.formula import (
    Always,
    And,
    Atom,
    Eventually,
    Formula,
    Iff,
    Implies,
    Next,
    Not,
    Or,
    Release,
    TrueF,
    Until,
    WeakUntil,
    atoms,
    to_string,
    tree_size,
)
from riskltl.logic.fragments import check_fragment, fragment_offender, is_cosafe, is_safety
from riskltl.logic.parser import MAX_NESTING, parse
from riskltl.logic.semantics import holds_on_lasso
from riskltl.logic.transform import nnf, simplify

A, B = Atom("a"), Atom("b")
WIDE_100KB = " & ".join(f"a{i % 20}" for i in range(20000))  # the report's example: ~100 KB


def _elapsed(fn, *args, **kwargs):
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t0


def _refused_quickly(match: str, fn, *args, limit_s: float = 5.0, **kwargs) -> SpecError:
    t0 = time.perf_counter()
    with pytest.raises(SpecError, match=match) as info:
        fn(*args, **kwargs)
    assert time.perf_counter() - t0 < limit_s
    return info.value


# ---------------------------------------------------------------------------------------------
# 1. wide and deep trees
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("op", ["&", "|", "->", "<->", "U", "R", "W"])
def test_long_flat_chains_walk_without_recursion(op):
    text = f" {op} ".join(f"a{i % 7}" for i in range(3000))
    f = parse(text)
    s = str(f)
    assert parse(s) == f and str(parse(s)) == s
    assert hash(parse(text)) == hash(f) and len(repr(f)) > len(text)
    assert atoms(f) == {f"a{i}" for i in range(7)}
    g = nnf(f)
    assert nnf(g) == g
    simplify(f)
    is_cosafe(f), is_safety(f)
    fragment_offender(f, "cosafe", text=text), fragment_offender(f, "safety", text=text)
    assert isinstance(holds_on_lasso(f, [{"a1"}], [{"a0", "a2"}, set()]), bool)


def test_the_reported_100kb_chain():
    assert len(WIDE_100KB) > 100_000
    f, dt = _elapsed(parse, WIDE_100KB)
    assert dt < 5
    assert str(f) == WIDE_100KB
    assert fragment_offender(f, "cosafe") is None and fragment_offender(f, "safety") is None
    assert is_cosafe(f) and is_safety(f)
    assert is_cosafe(nnf(f)) and is_cosafe(simplify(f))
    # 20 atoms: translated symbolically (3 states; guards over 20 atoms, no 2^20 letters)
    d, dt = _elapsed(translate, WIDE_100KB)
    assert d.num_states == 3 and len(d.aps) == 20 and dt < 10
    assert d.step(d.initial, (1 << 20) - 1) in d.final and d.step(d.initial, (1 << 20) - 2) not in d.final
    # the same chain over 30 atoms: refused at once
    wide30 = " & ".join(f"a{i % 30}" for i in range(20000))
    _refused_quickly(f"at most {MAX_ATOMS} atoms", translate, wide30)
    _refused_quickly(f"at most {MAX_ATOMS} atoms", translate, parse(wide30))
    # the same chain over fewer atoms translates
    ten = " & ".join(f"a{i % 10}" for i in range(20000))
    d, dt = _elapsed(translate, ten)
    assert d.num_states == 3 and d.aps == tuple(sorted(f"a{i}" for i in range(10))) and dt < 10
    d, dt = _elapsed(translate, " | ".join(f"F a{i % 10}" for i in range(5000)))
    assert d.num_states == 2 and dt < 10


def test_wide_tree_built_through_the_api():
    f = A
    for i in range(20_000):
        f = And(f, Atom(f"p{i % 5}"))
    assert parse(str(f)) == f
    assert atoms(nnf(simplify(f))) == atoms(f)
    d = translate(f)
    assert d.kind == "cosafe" and d.aps == ("a", "p0", "p1", "p2", "p3", "p4") and d.num_states == 3
    # alternating operators print with one more pair of parentheses per level: the text is
    # deeper than the parser allows, and parsing it says so
    g = A
    for i in range(5_000):
        g = (And if i % 2 else Or)(g, Atom(f"p{i % 5}"))
    text = str(g)
    assert text.startswith("(" * 2_000)
    _refused_quickly("formula nested too deeply", parse, text)
    assert translate(g).kind == "cosafe"


@pytest.mark.parametrize("cls", [Not, Next, Eventually, Always])
def test_deep_unary_tree_built_through_the_api(cls):
    f = A
    for _ in range(10_000):
        f = cls(f)
    s = str(f)
    assert s.endswith("a") and parse is not None
    assert hash(f) == hash(f) and f == f and len(repr(f)) > 10_000
    g = A
    for _ in range(10_000):
        g = cls(g)
    assert f == g and f is not g
    assert atoms(f) == {"a"} and tree_size(f) == 10_001
    nnf(f), simplify(f), is_cosafe(f), is_safety(f), fragment_offender(f, "cosafe")
    assert isinstance(holds_on_lasso(f, [], [{"a"}, set()]), bool)
    assert pickle.loads(pickle.dumps(f)) == f and copy.deepcopy(f) == f
    if cls in (Not, Eventually, Always):
        translate(f)  # simplify folds the chain (!!x = x, F F x = F x, G G x = G x)


def test_deep_next_chain_translates_or_is_refused_with_the_limit():
    f = A
    for _ in range(5_000):
        f = Next(f)
    d, dt = _elapsed(translate, f)
    assert d.num_states == 5_003 and dt < 10
    for _ in range(MAX_RESIDUALS):
        f = Next(f)
    err = _refused_quickly("more than 20,000 residuals", translate, f)
    assert "split the rule" in str(err)


def test_deep_binary_trees_built_through_the_api():
    until, release, left = A, A, A
    for i in range(5_000):
        until = Until(Atom(f"b{i % 3}"), until)  # right-deep: printed without parentheses
        release = Release(Atom(f"b{i % 3}"), release)
        left = Until(left, Atom(f"b{i % 3}"))  # left-deep: one pair of parentheses per level
    for f in (until, release):
        assert parse(str(f)) == f
        nnf(f), simplify(f)
    assert fragment_offender(until, "cosafe") is None and fragment_offender(release, "safety") is None
    assert str(left).startswith("(" * 1_000) and pickle.loads(pickle.dumps(left)) == left
    nnf(left), simplify(left), is_safety(left)
    assert isinstance(holds_on_lasso(left, [{"a"}], [{"b1"}, {"b2"}]), bool)
    for f, kind in ((until, "cosafe"), (release, "safety"), (left, "cosafe")):
        try:
            translate(f, kind)
        except SpecError as err:  # a limit, stated
            assert "too" in err.reason


def test_shared_subtrees_are_walked_once():
    f = A
    for _ in range(80):  # a DAG of 81 nodes standing for a tree of 2^81 - 1
        f = And(f, f)
    assert hash(f) == hash(f) and f == f and atoms(f) == {"a"}
    assert is_cosafe(f) and fragment_offender(f, "safety") is None
    assert nnf(f) is not None and simplify(f) == A
    assert holds_on_lasso(f, [], [{"a"}]) is True
    _refused_quickly("more than 1,000,000 nodes", translate, f)


# ---------------------------------------------------------------------------------------------
# the parser's nesting limit
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("unary", ["!", "X ", "F ", "G "])
def test_parser_nesting_limit_is_stated(unary):
    assert parse(unary * MAX_NESTING + "a") is not None
    assert parse("(" * MAX_NESTING + "a" + ")" * MAX_NESTING) == A
    for text in (unary * (MAX_NESTING + 1) + "a", "(" * (MAX_NESTING + 1) + "a" + ")" * (MAX_NESTING + 1),
                 "(" * 600 + unary * 600 + "a" + ")" * 600):
        err = _refused_quickly("formula nested too deeply", parse, text)
        assert f"at most {MAX_NESTING} levels" in err.reason


def test_right_associative_chains_are_not_nesting():
    f = parse(" -> ".join(["a"] * 20_000))
    assert isinstance(f, Implies) and str(f) == " -> ".join(["a"] * 20_000)
    assert isinstance(parse(" U ".join(["a"] * 20_000)), Until)


# ---------------------------------------------------------------------------------------------
# 2. translation limits, checked before the alphabet is enumerated
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text",
    [
        "G(" + " | ".join(f"a{i}" for i in range(25)) + ")",
        " & ".join(f"a{i}" for i in range(30)),
        " & ".join(f"F a{i}" for i in range(1, 26)),
    ],
)
def test_too_many_atoms_is_refused_at_once(text):
    err = _refused_quickly(f"a rule may use at most {MAX_ATOMS} atoms", translate, text, limit_s=1.0)
    assert "split the rule into several rules" in err.reason


def test_atom_limit_boundary():
    """At the atom limit, formulas whose guards stay small translate; one atom more is refused."""
    n = MAX_ATOMS
    for text, states in [("G(" + " | ".join(f"a{i}" for i in range(n)) + ")", 2),
                         ("F(" + " & ".join(f"a{i}" for i in range(n)) + ")", 2),
                         (" & ".join(f"(a{i} U a{i + 1})" for i in range(0, n, 2)), None)]:
        d, dt = _elapsed(translate, text)
        assert len(d.aps) == n and dt < 10
        assert states is None or d.num_states == states
        _refused_quickly("at most", translate, text.replace("a0", f"a{n}") + " & a0", limit_s=1.0)


def test_twelve_eventualities_translate_fast():
    """Issue 16: ``F a1 & ... & F a12`` (4096 states, 3^12 guard cubes) in about a second."""
    text = " & ".join(f"F a{i}" for i in range(1, 13))
    d, dt = _elapsed(translate, text)
    assert d.num_states == 4096 and dt < 5
    # state reached after reading {a_i : i in S} is final iff S holds all twelve atoms
    rng = __import__("random").Random(3)
    for _ in range(50):
        word = [{f"a{rng.randint(1, 12)}"} for _ in range(rng.randint(1, 40))]
        seen = set().union(*word)
        assert d.is_final(d.run(word)[-1]) == (len(seen) == 12)


def test_transition_limit():
    """Guard cubes are capped: ``F a1 & ... & F a14`` needs 3^14 > 2^21 of them."""
    text = " & ".join(f"F a{i}" for i in range(1, 15))
    err = _refused_quickly("transitions", translate, text, limit_s=10)
    assert "more than 2,097,152 transitions (guard cubes, over 14 atoms)" in err.reason


def test_guard_limits():
    """A residual with too many successors is refused while its guards are combined."""
    text = " & ".join(f"F a{i}" for i in range(1, MAX_ATOMS + 1))
    err = _refused_quickly("residuals", translate, text, limit_s=10)
    assert "use fewer atoms per rule" in err.reason


def test_guard_node_limit(monkeypatch):
    monkeypatch.setattr(automaton, "MAX_GUARD_NODES", 100)
    err = _refused_quickly("more than 100 decision-diagram nodes", translate,
                           " & ".join(f"F a{i}" for i in range(1, 9)))
    assert "split the rule" in err.reason


def test_progression_step_limit():
    text = " & ".join(f"(X a{i % 12} | X X a{(i + 1) % 12} | X X X a{(i + 5) % 12})" for i in range(30))
    err = _refused_quickly("steps", translate, text, limit_s=10)
    assert "split the rule" in err.reason


def test_limits_are_module_constants(monkeypatch):
    monkeypatch.setattr(automaton, "MAX_ATOMS", 2)
    _refused_quickly("at most 2 atoms", translate, "a & b & c")
    monkeypatch.setattr(automaton, "MAX_RESIDUALS", 3)
    _refused_quickly("more than 3 residuals", translate, "X X X a")


def test_cli_refuses_huge_formulas_with_one_line():
    for text in (WIDE_100KB.replace("a1 ", "a29 & a28 & a27 & a26 & a25 & a24 & a23 & a22 & a21 & a20 & a1 ", 1),
                 " & ".join(f"a{i}" for i in range(30))):
        t0 = time.perf_counter()
        r = CliRunner().invoke(cli, ["dfa", text])
        assert time.perf_counter() - t0 < 5
        assert r.exit_code == 2
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("riskltl: error: formula uses")


# ---------------------------------------------------------------------------------------------
# 3. argument checks of the node constructors and entry points
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "build, match",
    [
        (lambda: Atom(5), r"Atom: expected the atom name as a string matching \[a-z\]\[a-z0-9_\]\*, got int 5"),
        (lambda: Atom("Bad Name!"), "Atom: invalid atom name 'Bad Name!'"),
        (lambda: Atom("true"), "Atom: invalid atom name 'true'"),
        (lambda: Atom("X"), "Atom: invalid atom name 'X'"),
        (lambda: Atom("é"), "Atom: invalid atom name 'é'"),
        (lambda: Atom(""), "Atom: invalid atom name ''"),
        (lambda: Atom("a\n"), "Atom: invalid atom name"),
        (lambda: Not("a"), "Not: expected a Formula as its argument, got str 'a'; write Atom"),
        (lambda: Next(None), "Next: expected a Formula as its argument, got NoneType None"),
        (lambda: And(A, 3), "And: expected a Formula as its right operand, got int 3"),
        (lambda: Until("a", B), "Until: expected a Formula as its left operand"),
        (lambda: Iff(A, [B]), "Iff: expected a Formula as its right operand, got list"),
        (lambda: WeakUntil(A, B, span=[0, 1]), "WeakUntil: expected span"),
        (lambda: TrueF(span=(0, "1")), "TrueF: expected span"),
        (lambda: Formula(), "Formula is an abstract formula class"),
        (lambda: Or(A, Formula), "Or: expected a Formula as its right operand, got type"),
    ],
)
def test_constructors_check_their_arguments(build, match):
    with pytest.raises(SpecError, match=match):
        build()


@pytest.mark.parametrize("bad", [123, None, "a".encode(), 1.5, ["a"], Atom])
def test_entry_points_refuse_non_formulas(bad):
    with pytest.raises(SpecError):
        translate(bad)
    for fn in (nnf, simplify, atoms, is_cosafe, is_safety, to_string, tree_size):
        with pytest.raises(SpecError, match="expected a Formula"):
            fn(bad)
    with pytest.raises(SpecError):
        check_fragment(bad, "safety")
    with pytest.raises(SpecError):
        holds_on_lasso(bad, [], [set()])
    if not isinstance(bad, str):
        with pytest.raises(SpecError, match="expected the formula as a string"):
            parse(bad)


def test_errors_are_riskltl_errors():
    assert issubclass(SpecError, RiskLTLError) and issubclass(FragmentError, SpecError)
    with pytest.raises(SpecError, match="expected the formula as a string, got NoneType"):
        parse(None)  # type: ignore[arg-type]
    with pytest.raises(SpecError, match="expected a formula or its text, got int"):
        translate(123)  # type: ignore[arg-type]
