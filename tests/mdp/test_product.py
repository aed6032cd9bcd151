"""The vectorised product equals a slow reference construction on random instances."""

import numpy as np
import pytest

from riskltl.logic.automaton import translate
from riskltl.errors import ModelError
from riskltl.mdp.model import MDP, compose
from riskltl.mdp.product import Rule, build_product

from reference import reference_product
from test_model import random_chain, random_mdp

GOALS = ["F t", "F (a & X t)", "a U t", "F a & F t", "!a U (t & X t)"]
RULES = ["G !a", "G(a -> X !b)", "G(g -> !c)", "G(b -> X X !a)", "G !b & G(c -> !a)"]


def world_instance(rng):
    ego = random_mdp(rng, int(rng.integers(3, 6)), int(rng.integers(1, 4)), ("a", "b", "t"))
    chains = [random_chain(rng, int(rng.integers(2, 4)), ("g", "c"), f"e{i}") for i in range(int(rng.integers(0, 3)))]
    return compose(ego, *chains)


def _assert_matches_reference(prod, world, sev, semantics, fields):
    """``prod`` has the states, costs, goal set and transitions of :func:`reference_product`."""
    z0, info, trans = reference_product(world, prod.goal_dfa, prod.rule_dfas, sev, semantics, fields)
    assert prod.num_states == len(info)
    # map reference keys to product indices through world state + automaton states
    index = {}
    for z in range(prod.num_states):
        sbar = tuple(int(x) for x in world.components(prod.world_state[z]))
        qg, qr = prod.automaton_states(z)
        viol = prod.violations(z)
        if semantics == "per-step":
            qr = tuple((q, int(v)) for q, v in zip(qr, viol))
        index[(sbar, (qg, qr))] = z
    assert set(index) == set(info)
    assert index[z0] == prod.initial
    for key, (c, g) in info.items():
        z = index[key]
        assert prod.cost[z] == pytest.approx(c, abs=1e-12)
        assert bool(prod.goal[z]) == g
    T = prod.transitions
    A = world.num_actions
    assert T.nnz == sum(len(d) for d in trans.values())
    for (key, a), dist in trans.items():
        row = T[[index[key] * A + a]]
        got = {int(j): float(p) for j, p in zip(row.indices, row.data)}
        assert got == pytest.approx({index[k]: p for k, p in dist.items()}, abs=1e-12)
    assert np.array_equal(prod.available, np.diff(T.indptr).reshape(-1, A) > 0)


@pytest.mark.parametrize("semantics", ["per-step", "absorbing"])
def test_product_equals_reference(semantics):
    rng = np.random.default_rng(7 if semantics == "per-step" else 8)
    checked = 0
    for trial in range(40):
        world = world_instance(rng)
        goal = GOALS[trial % len(GOALS)]
        rules_f = [RULES[(trial + k) % len(RULES)] for k in range(1 + trial % 2)]
        rules_f = [f for f in rules_f if set(translate(f).aps) <= set(world.aps)]
        if not set(translate(goal).aps) <= set(world.aps):
            continue
        sev = [float(rng.uniform(0.5, 5)) for _ in rules_f]
        fields = [None] * len(rules_f)
        if rules_f and trial % 3 == 0:
            fields[0] = rng.uniform(0, 1, size=world.shape)
        rules = [Rule(f, s, field=w) for f, s, w in zip(rules_f, sev, fields)]
        prod = build_product(world, goal, rules, cost=semantics)
        _assert_matches_reference(prod, world, sev, semantics, fields)
        checked += 1
    assert checked >= 20


def test_lookup_and_advance_follow_the_labels():
    T = np.zeros((3, 2, 3))
    for s in range(3):
        T[s, 0, s] = 1
        T[s, 1, min(s + 1, 2)] = 1
    ego = MDP.from_tensor(T, labels=[[], ["o"], ["t"]])
    prod = build_product(ego, "F t", [Rule("G !o", 2.0)])
    code = prod.first_code(0)
    assert prod.index(0, code) == prod.initial
    code1 = prod.advance(code, 1)
    z1 = prod.index(1, code1)
    assert z1 is not None and prod.violations(z1) == (True,) and prod.cost[z1] == 2.0
    z2 = prod.index(2, prod.advance(code1, 2))
    assert prod.goal[z2] and prod.cost[z2] == 0.0
    assert prod.index(2, code) is None  # (target, goal not yet reached) is unreachable


def test_product_errors_name_the_input():
    ego = MDP([[1]], num_actions=1, labels=[["t"]])
    with pytest.raises(ModelError, match=r"formula 'G !x' uses atom 'x', but no state of the model carries it; known atoms: t"):
        build_product(ego, "F t", [Rule("G !x", 1.0)])
    with pytest.raises(ModelError, match="cost must be 'per-step' or 'absorbing', got 'sometimes'"):
        build_product(ego, "F t", cost="sometimes")  # type: ignore[arg-type]
    with pytest.raises(ModelError, match="severity must be finite, >= 0 and <= 1e\\+12, got -1"):
        Rule("G !t", -1)
    with pytest.raises(ModelError, match=r"field must have shape \(1,\) or \(1,\), got \(2,\)"):
        build_product(ego, "F t", [Rule("G !t", 1.0, field=np.zeros(2))])


def test_rebuild_from_a_code_keeps_automaton_progress():
    T = np.zeros((3, 2, 3))
    for s in range(3):
        T[s, 0, s] = 1
        T[s, 1, (s + 1) % 3] = 1
    ego = MDP.from_tensor(T, labels=[["a"], [], ["t"]])
    goal = "F (a & X X t)"
    prod = build_product(ego, goal)
    z = prod.initial
    code = prod.automaton_code[z]
    # rebuilt from the same world state and code: the same reachable structure
    again = build_product(ego, goal, initial_world=int(prod.world_state[z]), initial_code=int(code))
    assert again.num_states == prod.num_states
    assert again.automaton_states(0) == prod.automaton_states(z)
    with pytest.raises(ModelError, match="initial_code must lie in"):
        build_product(ego, goal, initial_code=10**6)


def test_graded_rule_costs_the_largest_grade_that_holds():
    """The paper's `G !v` costing 10 on the car's cell and 2 on its swept cells, as one rule."""
    # corridor 0..4, actions stay / right; cell 2 is the car's, cells 1 and 3 are swept, 2 is both
    line = np.zeros((5, 2, 5))
    for s in range(5):
        line[s, 0, s] = 1.0
        line[s, 1, min(s + 1, 4)] = 1.0
    labels = [[], ["w"], ["v", "w"], ["w"], ["t"]]
    ego = MDP.from_tensor(line, labels=labels)
    graded = build_product(ego, "F t", [Rule("G !(v | w)", {"v": 10, "w": 2})])
    for z in range(graded.num_states):
        lab = set(labels[int(graded.ego_state(z))])
        expected = 10.0 if "v" in lab else 2.0 if "w" in lab else 0.0
        assert graded.cost[z] == expected, (z, lab)
    # two separate rules charge both grades where both atoms hold; the graded rule only the larger
    split = build_product(ego, "F t", [Rule("G !v", 10), Rule("G !w", 2)])
    assert split.cost.max() == 12.0 and graded.cost.max() == 10.0
    with pytest.raises(ModelError, match="severity grade atom 'x' is carried by no state"):
        build_product(ego, "F t", [Rule("G !v", {"x": 1})])
    with pytest.raises(ModelError, match="severity grade key 'Bad' is not an atom"):
        Rule("G !v", {"Bad": 1})
    with pytest.raises(ModelError, match="severity grade 'v' must be finite"):
        Rule("G !v", {"v": float("inf")})
    with pytest.raises(ModelError, match="needs at least one atom"):
        Rule("G !v", {})


def _same_product(p, q) -> bool:
    T, U = p.transitions, q.transitions
    return (np.array_equal(p.world_state, q.world_state) and np.array_equal(p.automaton_code, q.automaton_code)
            and np.array_equal(T.indptr, U.indptr) and np.array_equal(T.indices, U.indices)
            and np.array_equal(T.data, U.data) and np.array_equal(p.cost, q.cost) and np.array_equal(p.goal, q.goal))


@pytest.mark.parametrize("semantics", ["per-step", "absorbing"])
def test_product_over_many_atoms_reads_guards_only(semantics, monkeypatch):
    """Goals and rules over up to 20 atoms: the product follows the DFAs' guards (no table over
    the 2^atoms letters is made), matches the reference, and its three ways of stepping the
    automata (joint table per label, per-monitor tables, guards per successor) agree."""
    import riskltl.mdp.product as product_module

    rng = np.random.default_rng(21 if semantics == "per-step" else 22)
    pool = tuple(f"a{i}" for i in range(1, 7)) + ("t",)
    for trial in range(6):
        ego = random_mdp(rng, int(rng.integers(4, 8)), int(rng.integers(2, 4)), pool)
        chains = [random_chain(rng, 3, ("g", "c"), f"e{i}") for i in range(trial % 2 + 1)]
        world = compose(ego, *chains)
        have = set(world.aps)
        goal = " & ".join(f"F {a}" for a in sorted(have - {"g", "c"})) or "F t"
        rules_f = ["G(" + " | ".join(f"!{a}" for a in sorted(have)) + ")", "G(c -> X !a1)"]
        rules_f = [f for f in rules_f if set(translate(f).aps) <= have]
        sev = [1.5, 2.5][: len(rules_f)]
        rules = [Rule(f, v) for f, v in zip(rules_f, sev)]
        prod = build_product(world, goal, rules, cost=semantics)
        assert prod.goal_dfa._delta is None and all(d._delta is None for d in prod.rule_dfas)
        for grid, table in ((0, 1 << 24), (0, 0)):
            monkeypatch.setattr(product_module, "_GRID_LIMIT", grid)
            monkeypatch.setattr(product_module, "_TABLE_LIMIT", table)
            assert _same_product(prod, build_product(world, goal, rules, cost=semantics))
        monkeypatch.undo()
        _assert_matches_reference(prod, world, sev, semantics, [None] * len(rules))
    # 20 atoms in one rule: two DFA states, guards of 20 nodes, a product of the world's size
    labels = [[f"p{i}" for i in range(20) if s == 7 or rng.random() < 0.9] for s in range(12)]
    T = np.zeros((12, 2, 12))
    for s in range(12):
        T[s, 0, s] = 1.0
        T[s, 1, (s + 1) % 12] = 0.5
        T[s, 1, (s + 5) % 12] += 0.5
    ego = MDP.from_tensor(T, labels=labels)
    rule = Rule("G !(" + " & ".join(f"p{i}" for i in range(20) if i != 19) + ")", 3.0)
    prod = build_product(ego, "F p11", [rule], cost=semantics)
    assert len(prod.rule_dfas[0].aps) == 19 and prod.rule_dfas[0]._delta is None
    assert prod.cost.max() == 3.0 and prod.cost.min() == 0.0  # state 7 carries all the atoms
    _assert_matches_reference(prod, compose(ego), [3.0], semantics, [None])
