"""Memory estimates of a product build and of the fast path, from the model's sizes alone, so that
an instance too large for the machine is refused before anything large is allocated.

The estimates follow the arrays the code allocates (per transition entry, per state-action pair,
per state); the coefficients below were read off those layouts and checked against the peak
resident memory (``VmHWM``) of whole processes (``tests/mdp/solvers/fast/test_fast_memory.py``
at 10⁴ and 10⁵ states; ``docs/performance.md`` up to 10⁶).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from riskltl.errors import SolverError

__all__ = ["MemoryEstimate", "MemoryLimitError", "estimate_memory", "solver_working_bytes",
           "available_memory", "check_memory", "format_bytes"]

GiB = 2**30

# --- build_product (riskltl.mdp.product): per transition entry, while the layers are joined:
#     the per-layer columns (int32) and probabilities (float64), then their concatenations and
#     the largest layer's temporaries (source pairs, successors, keys: int64 each)
_BUILD_PER_NNZ = 28.0
_BUILD_PER_PAIR = 12.0  # the row pointer (int64, then int32) and the per-layer row counts
_BUILD_PER_STATE = 96.0  # keys, world states, codes, goal, costs (int64/float64 each)
_PROCESS_BASE = 56 * 2**20  # the interpreter with numpy and scipy.sparse loaded
# --- the product kept: CSR data (8 B) + column index (4 B, 8 B above 2³¹ entries), row pointer
_PRODUCT_PER_STATE = 64.0
# --- the fast solver on top of the product (riskltl.mdp.solvers.fast): the restricted copy of the
#     transition matrix (12 B per entry at most: only the states whose value depends on the
#     policy), the reversed graph of the hop distances and the strongly connected components
#     (about 10 B per entry while they are computed), the Q-values of a policy-iteration step and
#     the optimality-interval ratio test (a few float64 arrays per state-action pair), the
#     vertices' values and actions, and the LU factors of the block-triangular order (those of the
#     newest vertex and the one being computed; older ones within the cache's budget: the
#     constant). LU fill beyond that — one strongly connected component of 10⁵ states, as in the
#     γ = 0.99 strip family — is not predicted from the sizes (see docs/performance.md).
_SOLVE_PER_NNZ = 16.0
_SOLVE_PER_PAIR = 40.0
_SOLVE_PER_STATE = 300.0
# LU entries of one policy's factors per product state (measured 11–41; one LU of the whole
# variable part below 40 000 product states, block-triangular above), bytes per LU entry, the
# cache's budget (vertices.py) and the factors alive besides it (the one being computed and its
# predecessor)
_LU_PER_STATE_ONE, _LU_PER_STATE_BLOCKS, _LU_BLOCKS_FROM = 20.0, 13.0, 40_000
_LU_BYTES = 24.0
_LU_CACHE_ENTRIES = 12_000_000
_LU_CACHED_VERTICES = 10
_LU_IN_FLIGHT = 2
_DICT_PER_KEY = 120.0  # the product's key index as a Python dict (key spaces above 6·10⁷)
_DENSE_INDEX_LIMIT = 60_000_000


class MemoryLimitError(SolverError, MemoryError):
    """An instance whose estimated memory exceeds the limit, refused before it is allocated.

    Attributes
    ----------
    what
        The instance or model refused.
    estimate_bytes, limit_bytes
        The estimate and the limit [bytes].
    """

    def __init__(self, message: str, what: str, estimate_bytes: int, limit_bytes: int):
        self.what = what
        self.estimate_bytes = int(estimate_bytes)
        self.limit_bytes = int(limit_bytes)
        super().__init__(message)


@dataclass(frozen=True)
class MemoryEstimate:
    """Estimated peak memory of building a product and solving it on the fast path [bytes].

    Attributes
    ----------
    states, actions, transitions
        The sizes the estimate is made from (product states, actions, nonzeros of the
        ``(N·A, N)`` transition matrix).
    build_bytes
        Peak of :func:`riskltl.mdp.product.build_product` (the process base included).
    product_bytes
        The built product kept in memory.
    solve_bytes
        The fast solver's working memory on top of the product.
    """

    states: int
    actions: int
    transitions: int
    build_bytes: int
    product_bytes: int
    solve_bytes: int

    @property
    def peak_bytes(self) -> int:
        """The larger of the build peak and product + solver (the process base included)."""
        return max(self.build_bytes, _PROCESS_BASE + self.product_bytes + self.solve_bytes)


def _index_bytes(states: int, key_space: int | None) -> float:
    if key_space is None or key_space <= _DENSE_INDEX_LIMIT:
        return 4.0 * (key_space if key_space is not None else 32 * states)
    return _DICT_PER_KEY * states


def solver_working_bytes(states: int, actions: int, transitions: int) -> int:
    """Estimated working memory of the fast solver on a product of these sizes [bytes]
    (on top of the product itself)."""
    pairs = states * actions
    lu = (_LU_PER_STATE_ONE if states < _LU_BLOCKS_FROM else _LU_PER_STATE_BLOCKS) * states
    lu_bytes = _LU_BYTES * (min(_LU_CACHE_ENTRIES, _LU_CACHED_VERTICES * lu) + _LU_IN_FLIGHT * lu)
    return int(_SOLVE_PER_NNZ * transitions + _SOLVE_PER_PAIR * pairs + _SOLVE_PER_STATE * states + lu_bytes)


def estimate_memory(states: int, actions: int, transitions: int, key_space: int | None = None) -> MemoryEstimate:
    """Estimate the memory of building and solving a product from its sizes.

    Parameters
    ----------
    states
        Product states ``N``.
    actions
        Actions ``A`` (the transition matrix has ``N·A`` rows).
    transitions
        Nonzeros of the transition matrix.
    key_space
        Size of the product's key space (composed states × automaton codes), if known: up to
        6·10⁷ the product indexes it by a dense table (4 B a key), above by a Python dictionary.

    Returns
    -------
    MemoryEstimate
    """
    N, A, nnz = int(states), int(actions), int(transitions)
    pairs = N * A
    wide = nnz >= 2**31 or N >= 2**31
    per_nnz_kept = 16.0 if wide else 12.0
    index = _index_bytes(N, key_space)
    product = per_nnz_kept * nnz + (8.0 if wide else 4.0) * pairs + _PRODUCT_PER_STATE * N + A * N + index
    build = _PROCESS_BASE + (_BUILD_PER_NNZ + (4.0 if wide else 0.0)) * nnz + _BUILD_PER_PAIR * pairs \
        + _BUILD_PER_STATE * N + index
    return MemoryEstimate(N, A, nnz, int(build), int(product), solver_working_bytes(N, A, nnz))


def available_memory() -> int:
    """Memory this process may still use [bytes]: ``MemAvailable`` of ``/proc/meminfo`` (Linux),
    else the physical memory."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 2**62


def format_bytes(n: float) -> str:
    """``n`` bytes as GiB (MiB below 1 GiB), e.g. ``"23.4 GiB"``."""
    return f"{n / GiB:.1f} GiB" if n >= GiB else f"{n / 2**20:.0f} MiB"


def check_memory(what: str, estimate_bytes: float, limit_bytes: float | None = None, detail: str = "") -> None:
    """Raise :class:`MemoryLimitError` when ``estimate_bytes`` exceeds the limit.

    Parameters
    ----------
    what
        The instance or model, for the message.
    estimate_bytes
        The estimate [bytes].
    limit_bytes
        The limit [bytes]; default: :func:`available_memory`.
    detail
        Sizes the estimate was made from, for the message.
    """
    limit = available_memory() if limit_bytes is None else float(limit_bytes)
    if estimate_bytes > limit:
        src = "the memory available now" if limit_bytes is None else "the memory limit"
        raise MemoryLimitError(
            f"{what}: needs an estimated {format_bytes(estimate_bytes)}{' (' + detail + ')' if detail else ''}, "
            f"more than {src} ({format_bytes(limit)}); refused before allocating it",
            what, int(estimate_bytes), int(limit))
