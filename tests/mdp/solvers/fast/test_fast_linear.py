"""Block-triangular LU factors equal one LU of the whole system, and reuse unchanged blocks."""

import numpy as np
import pytest
from fast_cases import check_against_textbook, vehicle_product

import riskltl.mdp.solvers.fast.linear as linear
from riskltl.mdp.solvers.fast import FastSolver


def test_block_triangular_evaluation_equals_one_lu(monkeypatch):
    prod = vehicle_product()
    plain = FastSolver(prod, 0.8)
    assert plain.decomposition.sub.groups is None
    assert plain.decomposition.fixed.sum() == prod.goal.sum()  # the goal set is solved once
    monkeypatch.setattr(linear, "_BLOCK_MIN_STATES", 10)
    monkeypatch.setattr(linear, "_GROUP_MIN_STATES", 30)
    blocked = FastSolver(prod, 0.8)
    assert blocked.decomposition.sub.groups is not None and blocked.decomposition.sub.groups.size > 3
    for kw in ({"r_th": 0.05}, {"r_th": 0.5}, {"r_s": 0.1, "r_h": 0.5, "K": 1.0}):
        for z in (prod.initial, 7, prod.num_states - 1):
            a = plain.solve(initial=z, **kw)
            b = blocked.solve(initial=z, **kw)
            assert b.value == pytest.approx(a.value, abs=1e-12)
            assert b.risk == pytest.approx(a.risk, abs=1e-12)
            assert (abs(b.occupation - a.occupation)).max() < 1e-10
    check_against_textbook(prod, 0.8, prod.initial, {"r_th": 0.05})
    # a warm policy iteration reuses the LU of every block whose actions did not change
    s = blocked
    v = s.vertices[len(s.vertices) // 2]
    fac = s.vertex_set.factor(v)
    act = v.run.act.copy()
    z = s.decomposition.sub.order[-1]  # a state of the last (most upstream) block
    act[z] = int(np.flatnonzero(s.decomposition.sub.avail[z])[-1 if act[z] == 0 else 0])
    again = s.decomposition.sub.factor(act, fac)
    same = sum(a is b for a, b in zip(again.lus, fac.lus))
    assert same == len(fac.lus) - 1
    X = again.solve(s.decomposition.sub.rhs(act))
    ref = s.decomposition.sub.evaluate(act)
    assert np.allclose(X[:, 0], ref[0], atol=1e-12) and np.allclose(X[:, 1], ref[1], atol=1e-12)


def test_chunked_restriction_equals_scipy_indexing(monkeypatch):
    import scipy.sparse as sp

    prod = vehicle_product()
    T, A, N = prod.transitions, prod.num_actions, prod.num_states
    rng = np.random.default_rng(3)
    keep = np.zeros(N, dtype=bool)
    keep[rng.choice(N, N // 2, replace=False)] = True
    vi, fi = np.flatnonzero(keep), np.flatnonzero(~keep)
    posv = np.full(N, -1)
    posv[vi] = np.arange(vi.size)
    posf = np.full(N, -1)
    posf[fi] = np.arange(fi.size)
    ref_in, ref_out = linear._restrict(T, vi, A, posv, posf)  # SciPy's indexing (small matrix)
    monkeypatch.setattr(linear, "_SCIPY_RESTRICT_NNZ", 0)  # the two-pass chunked path
    rows = (vi[:, None] * A + np.arange(A)[None, :]).ravel()
    dense = T[rows].toarray()
    for got, ref, cols in ((linear._restrict(T, vi, A, posv, posf)[0], ref_in, vi),
                           (linear._restrict(T, vi, A, posv, posf)[1], ref_out, fi)):
        assert isinstance(got, sp.csr_array) and got.shape == (rows.size, cols.size)
        assert np.array_equal(got.toarray(), dense[:, cols]) and abs(got - ref).max() == 0
    assert linear._restrict(T, vi, A, posv)[1] is None


def test_union_graph_merges_the_actions_duplicates():
    import scipy.sparse.csgraph as csgraph

    prod = vehicle_product()
    s = FastSolver(prod, 0.8).decomposition.sub
    U = s.union_graph()
    T, A, n = s.T, s.A, s.n
    # the same edges as the raw pattern of all actions' rows, each once
    raw = set()
    for z in range(n):
        raw.update((z, int(c)) for c in T.indices[T.indptr[z * A]:T.indptr[z * A + A]])
    got = {(z, int(c)) for z in range(n) for c in U.indices[U.indptr[z]:U.indptr[z + 1]]}
    assert got == raw and U.nnz == len(raw) and U.nnz < T.nnz
    assert U.data.dtype == np.float64
    k1, _ = csgraph.connected_components(U, directed=True, connection="strong")
    k2, _ = csgraph.connected_components(s.T[np.arange(n) * A], directed=True, connection="strong")
    assert 1 <= k1 <= k2  # more edges than the first action's graph alone: coarser components
