"""Shared cases of the interchange tests: products (bundled scenarios, random ones), Storm helpers
(stormpy is required when CI is set), and an independent reading of PRISM files through Storm's
own explicit format."""

from __future__ import annotations

import functools
import os
import re

import numpy as np
import pytest

from riskltl.mdp.model import MDP, MarkovChain, compose
from riskltl.mdp.product import Product, Rule, build_product

# the coarse turn: Storm 2.0's multi-objective check dies with SIGFPE on the 7620-state one (docs/interchange.md)
SCENARIOS = ("pedestrian", "construction", "unprotected_turn_coarse")
GAMMA = 0.8


@functools.lru_cache(maxsize=None)
def scenario_product(name: str) -> Product:
    """The product of a bundled paper scenario at its initial state (what `riskltl export NAME` writes)."""
    from riskltl.experiments.scenario import load_scenario

    return load_scenario(name).build().product()


def random_explicit(seed: int, n: int = 7, A: int = 3) -> Product:
    """An explicit product: random sparse MDP, some unavailable actions, a goal set, random costs."""
    rng = np.random.default_rng(seed)
    T = np.zeros((n, A, n))
    for s in range(n):
        for a in range(A):
            if a > 0 and rng.random() < 0.3:
                continue
            k = int(rng.integers(1, min(n, 4) + 1))
            T[s, a, rng.choice(n, size=k, replace=False)] = rng.dirichlet(np.ones(k))
    goal = np.flatnonzero(rng.random(n) < 0.25)
    goal = goal if goal.size else np.array([n - 1])
    cost = np.where(rng.random(n) < 0.5, rng.uniform(0, 3, n), 0.0)
    return Product.explicit(MDP.from_tensor(T, initial=int(rng.integers(n))), goal=goal, cost=cost)


def random_world_product(seed: int) -> Product:
    """A built product: random ego with a hazard, an obstacle and a goal, a traffic light, two rules."""
    rng = np.random.default_rng(seed)
    n, A = int(rng.integers(4, 8)), int(rng.integers(2, 4))
    T = np.zeros((n, A, n))
    for s in range(n):
        for a in range(A):
            k = int(rng.integers(1, 3))
            T[s, a, rng.choice(n, size=k, replace=False)] = rng.dirichlet(np.ones(k))
    labels = [["h"] if s == 1 else ["t"] if s == n - 1 else ["o"] if s == 2 else [] for s in range(n)]
    ego = MDP.from_tensor(T, labels=labels)
    light = MarkovChain([[0.7, 0.3], [0.4, 0.6]], labels=[["g"], []], name="light")
    rules = [Rule("G(h -> g)", float(rng.uniform(1, 4))), Rule("G !o", float(rng.uniform(0.5, 2)))]
    return build_product(compose(ego, light), "F t", rules)


def same_product(a: Product, b: Product, tol: float = 1e-12) -> None:
    """Identical transitions (pattern exactly, values to ``tol``), goal, cost, initial state."""
    assert (a.num_states, a.num_actions, a.initial) == (b.num_states, b.num_actions, b.initial)
    ta, tb = a.transitions.tocsr(), b.transitions.tocsr()
    ta.sort_indices()
    tb.sort_indices()
    assert np.array_equal(ta.indptr, tb.indptr) and np.array_equal(ta.indices, tb.indices)
    assert np.max(np.abs(ta.data - tb.data), initial=0.0) <= tol
    assert np.array_equal(a.goal, b.goal)
    assert np.max(np.abs(a.cost - b.cost), initial=0.0) <= tol
    assert np.array_equal(a.available, b.available)


@pytest.fixture
def stormpy():
    """stormpy; its absence fails the test when CI is set (extra riskltl[oracle]) and skips it otherwise."""
    try:
        import stormpy as sp
    except ImportError:
        if os.environ.get("CI"):
            pytest.fail("stormpy is not installed but CI is set: install the oracle extra (stormpy==2.0.0)")
        pytest.skip("stormpy is not installed (pip install 'riskltl[oracle]')")
    return sp


def storm_value(sp, model, prop: str, precision: float = 1e-9) -> float:
    """The value of ``prop`` at the model's initial state (multi-objective precision ``precision``)."""
    env = sp.Environment()
    env.solver().min_max().precision = sp.Rational(precision)  # value iteration's default, 1e-6 relative, is too coarse
    env.modelchecker().multi().precision = sp.Rational(precision)
    res = sp.model_checking(model, sp.parse_properties(prop)[0], environment=env)
    i0 = model.initial_states[0]
    return float(res.get_value(i0)) if hasattr(res, "get_value") else float(res.at(i0))


def to_storm_explicit(base: str, out: str) -> tuple[str, str, dict[str, str]]:
    """Rewrite riskltl's PRISM files as Storm's explicit format (an independent reading of them).

    Storm's ``.tra`` starts with ``mdp`` and has no counts line, its ``.lab`` declares the labels
    between ``#DECLARATION`` and ``#END``, its state rewards are bare ``s r`` lines. Returns the
    transitions file, the labels file and reward name -> rewards file.
    """
    def data(path):
        with open(path, encoding="utf-8") as f:
            return [ln for ln in f.read().splitlines() if ln.strip() and not ln.startswith("#")]

    tra = data(base + ".tra")
    with open(out + ".tra", "w") as f:
        f.write("mdp\n" + "".join(" ".join(ln.split()[:4]) + "\n" for ln in tra[1:]))
    lab = data(base + ".lab")
    names = {int(i): n for i, n in re.findall(r'(\d+)="([^"]*)"', lab[0])}
    with open(out + ".lab", "w") as f:
        f.write("#DECLARATION\n" + " ".join(names.values()) + "\n#END\n")
        for ln in lab[1:]:
            s, rest = ln.split(":")
            f.write(s + " " + " ".join(names[int(t)] for t in rest.split()) + "\n")
    rewards = {}
    i = 1
    while os.path.exists(f"{base}{i}.srew"):
        with open(f"{base}{i}.srew", encoding="utf-8") as f:
            name = re.search(r'# Reward structure "([^"]*)"', f.read()).group(1)
        rew = data(f"{base}{i}.srew")
        rewards[name] = f"{out}.{name}.rew"
        with open(rewards[name], "w") as f:
            f.write("".join(ln + "\n" for ln in rew[1:]))
        i += 1
    return out + ".tra", out + ".lab", rewards


def storm_model_from_prism(sp, base: str, out: str):
    """Storm's MDP of riskltl's PRISM files: transitions and labels as Storm parses them, with both
    state reward structures (Storm's explicit parser takes one reward file per model)."""
    from stormpy.models import SparseMdp, SparseModelComponents, SparseRewardModel

    tra, lab, rewards = to_storm_explicit(base, out)
    models = {name: sp.build_model_from_explicit(tra, lab, state_rewards=f) for name, f in rewards.items()}
    first = next(iter(models.values()))
    rew = {name: SparseRewardModel(optional_state_reward_vector=list(m.reward_models[""].state_rewards))
           for name, m in models.items()}
    return SparseMdp(SparseModelComponents(transition_matrix=first.transition_matrix,
                                           state_labeling=first.labeling, reward_models=rew))
