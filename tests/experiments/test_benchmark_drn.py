"""The benchmark's DRN writer writes the same model as the interchange module, Storm reads it and
agrees with the fast path, and the strip family is what its docstring says."""

import os
import re

import numpy as np
import pytest

from riskltl.experiments import benchmark
from riskltl.mdp.interchange import encode, parse_drn, write_drn
from riskltl.mdp.model import MDP
from riskltl.mdp.product import Product, build_product
from riskltl.mdp.solvers.fast import fast_solver, solve_fast


def _body(path):
    return open(path, encoding="utf-8").read().split("@model\n", 1)[1].splitlines()


def _small_product():
    inst = benchmark.Instance("tiny", "paper", 5, 4)
    world, goal, rules = inst.model()
    return build_product(world, goal, rules)


@pytest.mark.parametrize("chunk", [1, 7, 10**6])
def test_fast_drn_writer_equals_the_interchange_writer(tmp_path, chunk):
    prod = _small_product()
    a, b = tmp_path / "fast.drn", tmp_path / "ref.drn"
    benchmark.write_drn_fast(str(a), prod, 0.9, chunk_states=chunk)
    write_drn(str(b), prod, 0.9)
    # the reference also labels goal, stop and rule states; the fast writer only init
    ref = [re.sub(r"\] .*", "]" + (" init" if re.search(r" init( |$)", ln) else ""), ln) if ln.startswith("state")
           else ln for ln in _body(b)]
    assert _body(a) == ref
    back, ref_ex = parse_drn(str(a)), encode(prod, 0.9)  # riskltl's own parser: the same numbers
    assert back.num_states == prod.num_states + 1 and back.initial == prod.initial
    assert np.array_equal(back.tr_target, ref_ex.tr_target) and np.array_equal(back.tr_prob, ref_ex.tr_prob)
    assert np.array_equal(back.rewards["risk"], ref_ex.rewards["risk"])


def test_fast_drn_writer_odd_numbers(tmp_path):
    # probabilities and costs that need all 17 digits, and a state index with many digits
    T = np.zeros((12, 2, 12))
    T[:, 0, 11] = 1.0
    T[:, 1, 11] = 1 / 3
    T[:, 1, 10] = 2 / 3
    prod = Product.explicit(MDP.from_tensor(T, initial=3), goal=[11], cost=np.linspace(0, 1 / 7, 12))
    a, b = tmp_path / "fast.drn", tmp_path / "ref.drn"
    benchmark.write_drn_fast(str(a), prod, 0.7)
    write_drn(str(b), prod, 0.7)
    ref = [re.sub(r"\] .*", "]" + (" init" if " init" in ln else ""), ln) if ln.startswith("state") else ln
           for ln in _body(b)]
    assert _body(a) == ref


def test_storm_reads_the_fast_drn_and_agrees(tmp_path):
    pytest.importorskip("stormpy")
    prod = _small_product()
    r_th = 0.5 * float(fast_solver(prod, 0.8).vertex(0.0).risks[prod.initial])
    model, w, b = benchmark.storm_from_drn(prod, 0.8, str(tmp_path))
    assert w >= 0 and b >= 0 and not os.listdir(tmp_path)  # the file is removed
    v = benchmark.storm_check(model, r_th)
    assert v == pytest.approx(solve_fast(prod, 0.8, r_th=r_th).value, abs=2e-6)  # Storm's precision 1e-6


def test_strip_family():
    strips = [i for i in benchmark.instances() if i.family == "strip"]
    assert [i.name for i in strips] == ["strip-10k", "strip-30k", "strip-100k", "strip-1M"]
    assert all(i.ny == 40 and i.gamma == benchmark.STRIP_GAMMA for i in strips)
    small = benchmark.Instance("strip-test", "strip", 12, 40, gamma=benchmark.STRIP_GAMMA)
    world, goal, rules = small.model()
    prod = build_product(world, goal, rules)
    assert 120 * small.nx <= prod.num_states <= 200 * small.nx  # about 160 H product states
    res = solve_fast(prod, small.gamma, r_th=0.5 * float(fast_solver(prod, small.gamma).vertex(0.0).risks[prod.initial]))
    assert res.status == "optimal" and res.gap <= 1e-9
    assert [i.name for i in benchmark.instances(max_states=10**4) if i.family == "strip"] == ["strip-10k"]
