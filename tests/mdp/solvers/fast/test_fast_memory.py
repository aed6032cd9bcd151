"""The fast path's up-front memory check: a product whose estimated working memory exceeds the
limit is refused before the solver allocates anything, with the estimate in the message; under the
limit the answer is the one of the unchecked solve."""

import numpy as np
import pytest
from fast_cases import grid_product

from riskltl.errors import SolverError
from riskltl.mdp.solvers.fast import MemoryLimitError, fast_solver, solve_fast
from riskltl.mdp.solvers.fast.api import _CACHE
from riskltl.mdp.solvers.fast.memory import available_memory, check_memory, format_bytes, solver_working_bytes


def test_refused_with_the_estimate_and_not_cached():
    prod = grid_product(6, 5)
    need = solver_working_bytes(prod.num_states, prod.num_actions, int(prod.transitions.nnz))
    assert need > 0
    with pytest.raises(MemoryLimitError) as info:
        fast_solver(prod, 0.8, memory_limit=need / 2)
    err = info.value
    assert isinstance(err, SolverError)
    assert err.estimate_bytes == need and err.limit_bytes == int(need / 2)
    assert format_bytes(need) in str(err) and f"{prod.num_states:,} states" in str(err)
    assert not _CACHE.get(prod)  # nothing was kept
    # with room to spare it solves, and the answer is the unchecked one
    ok = fast_solver(prod, 0.8, memory_limit=need * 2)
    ref = solve_fast(grid_product(6, 5), gamma=0.8, r_th=0.05)
    res = ok.solve(r_th=0.05)
    assert res.value == pytest.approx(ref.value, abs=1e-12) and res.gap <= 1e-9


def test_default_limit_is_the_available_memory():
    avail = available_memory()
    assert 0 < avail < 2**62
    check_memory("tiny", 1.0)  # passes
    with pytest.raises(MemoryLimitError, match="memory available now"):
        check_memory("huge", 4.0 * avail)


def test_estimate_is_linear_in_the_sizes():
    a = solver_working_bytes(1000, 9, 100_000)
    assert a > 0 and solver_working_bytes(2000, 18, 200_000) > 2 * a
    assert np.isclose(solver_working_bytes(2000, 9, 200_000), 2 * a)  # below the LU cache's budget
    # above it, only the factors in flight grow with the states
    big = solver_working_bytes(2 * 10**6, 9, 2 * 10**8)
    assert 1.8 * solver_working_bytes(10**6, 9, 10**8) < big < 2.0 * solver_working_bytes(10**6, 9, 10**8)
