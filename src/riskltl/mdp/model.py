"""Finite models: the ego MDP, environment Markov chains and their composition.

The ego vehicle is an :class:`MDP`; each uncontrolled road user (traffic light, pedestrian,
oncoming car) is a :class:`MarkovChain`. :func:`compose` forms the synchronous product
``S̄ = S_v × S_e1 × … × S_ek`` whose transition kernel is the product of the components'
kernels (paper, Sec. II-A) and whose labels are the union of the components' labels (SPEC §1).

Examples
--------
>>> import numpy as np
>>> ego = MDP.from_tensor(np.array([[[0.0, 1.0], [1.0, 0.0]],
...                                 [[0.0, 1.0], [0.0, 1.0]]]), labels=[[], ["t"]])
>>> light = MarkovChain([[0.9, 0.1], [0.5, 0.5]], labels=[["g"], []], name="light")
>>> world = compose(ego, light)
>>> world.num_states, world.num_actions, world.aps
(4, 2, ('g', 't'))
>>> sorted(world.state_label(world.index(1, 0)))
['g', 't']
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np
import scipy.sparse as sp

from riskltl.errors import ModelError

__all__ = ["MDP", "MarkovChain", "ComposedMDP", "compose"]

_ATOM = re.compile(r"[a-z][a-z0-9_]*\Z")
_TOL = 1e-9


def _as_csr(matrix: object, what: str) -> sp.csr_array:
    if sp.issparse(matrix):
        m = sp.csr_array(matrix, dtype=float)
    else:
        try:
            arr = np.asarray(matrix, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"{what}: expected a numeric matrix, got {type(matrix).__name__}") from exc
        if arr.ndim != 2:
            raise ModelError(f"{what}: expected a 2-D matrix, got shape {arr.shape}")
        m = sp.csr_array(arr)
    m.sum_duplicates()
    m.eliminate_zeros()
    return m


def _check_probabilities(m: sp.csr_array, what: str, allow_empty_rows: bool) -> None:
    data = m.data
    if data.size and not np.all(np.isfinite(data)):
        raise ModelError(f"{what}: probabilities must be finite, found {float(data[~np.isfinite(data)][0])}")
    bad = (data < -_TOL) | (data > 1 + _TOL)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        row = int(np.searchsorted(m.indptr, k, side="right") - 1)
        raise ModelError(
            f"{what}: probabilities must lie in [0, 1], row {row} column {int(m.indices[k])} has {float(data[k])!r}"
        )
    sums = np.asarray(m.sum(axis=1)).ravel()
    nonempty = np.diff(m.indptr) > 0
    off = np.abs(sums - 1.0) > _TOL
    if allow_empty_rows:
        off &= nonempty
    if off.any():
        row = int(np.flatnonzero(off)[0])
        raise ModelError(
            f"{what}: each row must sum to 1 within 1e-9, row {row} sums to {float(sums[row])!r}"
        )


def _check_labels(labels: Sequence[Iterable[str]] | None, n: int, what: str) -> tuple[frozenset[str], ...]:
    if labels is None:
        return tuple(frozenset() for _ in range(n))
    labels = list(labels)
    if len(labels) != n:
        raise ModelError(f"{what}: expected {n} labels (one per state), got {len(labels)}")
    out = []
    for s, lab in enumerate(labels):
        if isinstance(lab, str):
            lab = [lab]
        names = frozenset(lab)
        for name in names:
            if not isinstance(name, str) or not _ATOM.match(name) or name in ("true", "false"):
                raise ModelError(
                    f"{what}: label {name!r} of state {s} is not an atom; expected a name matching "
                    "[a-z][a-z0-9_]* other than true/false"
                )
        out.append(names)
    return tuple(out)


def _check_initial(initial: int, n: int, what: str) -> int:
    if isinstance(initial, bool) or not isinstance(initial, (int, np.integer)):
        raise ModelError(f"{what}: initial state must be an integer, got {initial!r}")
    if not 0 <= int(initial) < n:
        raise ModelError(f"{what}: initial state must lie in [0, {n - 1}], got {initial}")
    return int(initial)


@dataclass(frozen=True, eq=False)
class MDP:
    """A finite Markov decision process ``(S, s0, A, T)`` with sparse transitions.

    Parameters
    ----------
    transitions
        Matrix of shape ``(S*A, S)``; row ``s*A + a`` is the distribution of the successor
        after action ``a`` in state ``s``. An all-zero row marks an unavailable action.
        Non-empty rows must sum to 1 within 1e-9.
    num_actions
        ``A``, the number of actions.
    initial
        Initial state ``s0``.
    labels
        One iterable of atom names per state (the labelling function ``L``).
    action_names, state_names
        Optional names for pictures and traces.

    Examples
    --------
    >>> m = MDP([[0, 1], [1, 0], [0, 1], [0, 0]], num_actions=2)
    >>> m.available.tolist()
    [[True, True], [True, False]]
    """

    transitions: sp.csr_array
    num_actions: int
    initial: int = 0
    labels: tuple[frozenset[str], ...] | Sequence[Iterable[str]] | None = None
    action_names: tuple[str, ...] | None = None
    state_names: tuple[str, ...] | None = None
    available: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if isinstance(self.num_actions, bool) or not isinstance(self.num_actions, (int, np.integer)) or self.num_actions < 1:
            raise ModelError(f"MDP: num_actions must be a positive integer, got {self.num_actions!r}")
        T = _as_csr(self.transitions, "MDP transitions")
        rows, n = T.shape
        A = int(self.num_actions)
        if rows != n * A:
            raise ModelError(
                f"MDP transitions: expected shape (S*A, S) = ({n}*{A}, {n}) = ({n * A}, {n}), got {T.shape}"
            )
        _check_probabilities(T, "MDP transitions", allow_empty_rows=True)
        avail = (np.diff(T.indptr) > 0).reshape(n, A)
        none = ~avail.any(axis=1)
        if none.any():
            raise ModelError(f"MDP: every state needs an available action; state {int(np.flatnonzero(none)[0])} has none")
        object.__setattr__(self, "transitions", T)
        object.__setattr__(self, "num_actions", A)
        object.__setattr__(self, "initial", _check_initial(self.initial, n, "MDP"))
        object.__setattr__(self, "labels", _check_labels(self.labels, n, "MDP"))
        object.__setattr__(self, "available", avail)
        if self.action_names is not None:
            names = tuple(self.action_names)
            if len(names) != A:
                raise ModelError(f"MDP: expected {A} action names, got {len(names)}")
            object.__setattr__(self, "action_names", names)
        if self.state_names is not None:
            names = tuple(self.state_names)
            if len(names) != n:
                raise ModelError(f"MDP: expected {n} state names, got {len(names)}")
            object.__setattr__(self, "state_names", names)

    @property
    def num_states(self) -> int:
        """Number of states ``S``."""
        return int(self.transitions.shape[1])

    @classmethod
    def from_tensor(cls, tensor: object, **kwargs: object) -> "MDP":
        """Build from a dense ``(S, A, S)`` array ``T[s, a, s']``.

        >>> MDP.from_tensor([[[1.0]]]).num_states
        1
        """
        T = np.asarray(tensor, dtype=float)
        if T.ndim != 3 or T.shape[0] != T.shape[2]:
            raise ModelError(f"MDP.from_tensor: expected shape (S, A, S), got {T.shape}")
        n, A, _ = T.shape
        return cls(sp.csr_array(T.reshape(n * A, n)), num_actions=A, **kwargs)  # type: ignore[arg-type]


@dataclass(frozen=True, eq=False)
class MarkovChain:
    """A finite Markov chain ``(S, s0, T)`` for an uncontrolled part of the world.

    Parameters
    ----------
    transitions
        Row-stochastic matrix of shape ``(S, S)``.
    initial
        Initial state.
    labels
        One iterable of atom names per state.
    state_names
        Optional names.
    name
        The road user's name, used in messages and pictures.

    Examples
    --------
    >>> MarkovChain([[0.5, 0.5], [0, 1]], labels=[["p"], []]).num_states
    2
    """

    transitions: sp.csr_array
    initial: int = 0
    labels: tuple[frozenset[str], ...] | Sequence[Iterable[str]] | None = None
    state_names: tuple[str, ...] | None = None
    name: str = "chain"

    def __post_init__(self) -> None:
        what = f"MarkovChain {self.name!r}"
        T = _as_csr(self.transitions, f"{what} transitions")
        if T.shape[0] != T.shape[1]:
            raise ModelError(f"{what} transitions: expected a square (S, S) matrix, got {T.shape}")
        _check_probabilities(T, f"{what} transitions", allow_empty_rows=False)
        n = T.shape[0]
        object.__setattr__(self, "transitions", T)
        object.__setattr__(self, "initial", _check_initial(self.initial, n, what))
        object.__setattr__(self, "labels", _check_labels(self.labels, n, what))
        if self.state_names is not None:
            names = tuple(self.state_names)
            if len(names) != n:
                raise ModelError(f"{what}: expected {n} state names, got {len(names)}")
            object.__setattr__(self, "state_names", names)

    @property
    def num_states(self) -> int:
        """Number of states."""
        return int(self.transitions.shape[0])

    @property
    def kernel(self) -> sp.csr_array:
        """The rows the composition reads: ``(R·S, S)``, row ``r·S + i`` is ``T(· | i, r)``.

        An unconditioned chain has one region (``R = 1``): its kernel is :attr:`transitions`.
        See :class:`riskltl.mdp.conditioned.ConditionedChain` for chains that depend on the ego.
        """
        return self.transitions

    @property
    def num_regions(self) -> int:
        """``R``, the number of ego regions the kernel distinguishes (1 here)."""
        return 1

    def regions(self, ego_states: np.ndarray) -> np.ndarray:
        """The ego region ``ρ(s_v)`` of each ego state (all 0 for an unconditioned chain)."""
        return np.zeros(np.shape(ego_states), dtype=np.int64)

    def kernel_rows(self, ego_states: np.ndarray, env_states: np.ndarray) -> np.ndarray:
        """Rows ``ρ(s_v)·S + s_e`` of :attr:`kernel` for composed sources (vectorised)."""
        env = np.asarray(env_states, dtype=np.int64)
        if self.num_regions == 1:
            return env
        return self.regions(ego_states) * self.num_states + env

    def check_ego(self, num_ego_states: int) -> None:
        """Raise :class:`~riskltl.errors.ModelError` if the chain cannot compose with an ego of that size."""

    def ego_labels(self) -> dict[str, np.ndarray]:
        """Atoms of the composed state that depend on the ego's state and this chain's together.

        ``{atom: table}`` with ``table`` a boolean ``(S_ego, S)`` array: the atom holds in a
        composed state whose ego state is ``i`` and whose state of this chain is ``j`` iff
        ``table[i, j]`` (e.g. "the ego's cell meets the car's body"). None for a plain chain.
        """
        return {}


@dataclass(frozen=True, eq=False)
class ComposedMDP:
    """The composition ``M̄`` of an ego MDP with environment Markov chains.

    Composed states are flattened with :func:`numpy.ravel_multi_index` over ``shape`` (ego
    first). Transitions are not materialised: the product stage expands them lazily.

    Attributes
    ----------
    ego, chains
        The components.
    aps
        Sorted union of all labels' atoms.
    masks
        Per component, an ``int64`` array of label bitmasks over ``aps`` (bit ``i`` = ``aps[i]``).
    """

    ego: MDP
    chains: tuple[MarkovChain, ...]
    aps: tuple[str, ...]
    masks: tuple[np.ndarray, ...]
    #: ``(chain index, bit, (S_ego, S_chain) bool table)`` per atom of :meth:`MarkovChain.ego_labels`.
    joint: tuple[tuple[int, int, np.ndarray], ...] = ()

    @property
    def shape(self) -> tuple[int, ...]:
        """``(S_v, S_e1, …, S_ek)``."""
        return (self.ego.num_states,) + tuple(c.num_states for c in self.chains)

    @property
    def num_states(self) -> int:
        """``|S̄|`` = product of the component sizes."""
        return int(np.prod(self.shape, dtype=np.int64))

    @property
    def num_actions(self) -> int:
        """Actions of the ego MDP."""
        return self.ego.num_actions

    @property
    def initial(self) -> int:
        """Flat index of ``(s_v0, s_e1,0, …)``."""
        return self.index(self.ego.initial, *(c.initial for c in self.chains))

    def index(self, ego_state: int, *env_states: int) -> int:
        """Flat index of a composed state."""
        if len(env_states) != len(self.chains):
            raise ModelError(f"ComposedMDP.index: expected {len(self.chains)} environment states, got {len(env_states)}")
        return int(np.ravel_multi_index((ego_state,) + tuple(env_states), self.shape))

    def components(self, index: int | np.ndarray) -> tuple:
        """Inverse of :meth:`index`: ``(ego_state, env_1, …)``."""
        return tuple(np.unravel_index(index, self.shape))

    def letter_masks(self, flat: np.ndarray) -> np.ndarray:
        """Label bitmask (over :attr:`aps`) of each flat composed state, vectorised."""
        comps = np.unravel_index(np.asarray(flat, dtype=np.int64), self.shape)
        out = np.zeros(np.shape(flat), dtype=np.int64)
        for mask, c in zip(self.masks, comps):
            out |= mask[c]
        for j, bit, table in self.joint:
            out |= table[comps[0], comps[j + 1]].astype(np.int64) << bit
        return out

    def state_label(self, index: int) -> frozenset[str]:
        """Label ``L(s̄)``: union of the components' labels."""
        m = int(self.letter_masks(np.array([index]))[0])
        return frozenset(a for i, a in enumerate(self.aps) if m >> i & 1)

    def to_mdp(self) -> MDP:
        """Materialise the composition as a plain :class:`MDP` (small models only)."""
        if any(c.num_regions > 1 for c in self.chains):
            T = self._conditioned_kernel()
            labels = [self.state_label(i) for i in range(self.num_states)]
            return MDP(T, num_actions=self.num_actions, initial=self.initial, labels=labels,
                       action_names=self.ego.action_names)
        T = self.ego.transitions
        for c in self.chains:
            # rows (s, a), cols s'; kron with chain gives rows ((s,a), e) cols (s', e')
            T = sp.kron(T, c.transitions, format="csr")
        A = self.num_actions
        sizes = self.shape
        n_env = int(np.prod(sizes[1:], dtype=np.int64)) if len(sizes) > 1 else 1
        # reorder rows from (s, a, e) to (s, e, a)
        s, a, e = np.meshgrid(np.arange(sizes[0]), np.arange(A), np.arange(n_env), indexing="ij")
        old = (s * A + a) * n_env + e
        new = (s * n_env + e) * A + a
        perm = np.empty(old.size, dtype=np.int64)
        perm[new.ravel()] = old.ravel()
        T = sp.csr_array(T)[perm]
        labels = [self.state_label(i) for i in range(self.num_states)]
        return MDP(T, num_actions=A, initial=self.initial, labels=labels, action_names=self.ego.action_names)


    def _conditioned_kernel(self) -> sp.csr_array:
        """Rows ``s̄·A + a`` of the kernel, built per ego state (chains may depend on its region)."""
        A, Sv = self.num_actions, self.ego.num_states
        n_env = self.num_states // Sv
        blocks = []
        for s in range(Sv):
            B = sp.csr_array(self.ego.transitions[s * A:(s + 1) * A])  # rows a, cols s'
            for c in self.chains:
                r = int(c.regions(np.array([s]))[0])
                K = c.kernel[r * c.num_states:(r + 1) * c.num_states]
                B = sp.kron(B, K, format="csr")  # rows (a, e), cols (s', e')
            a, e = np.meshgrid(np.arange(A), np.arange(n_env), indexing="ij")
            perm = np.empty(A * n_env, dtype=np.int64)
            perm[(e * A + a).ravel()] = (a * n_env + e).ravel()
            blocks.append(sp.csr_array(B)[perm])
        return sp.csr_array(sp.vstack(blocks, format="csr"))


def compose(mdp: MDP, *chains: MarkovChain) -> ComposedMDP:
    """Compose the ego MDP with any number of environment Markov chains.

    ``T̄((s_v, e), a, (s_v', e')) = T_v(s_v, a, s_v') · Π_i T_i(e_i, e_i' | ρ_i(s_v))`` and
    ``L(s̄) = L_v(s_v) ∪ ⋃_i L_i(e_i) ∪ {a : table_a[s_v, e_i]}`` (the atoms ``a`` of
    :meth:`MarkovChain.ego_labels`, which depend on the ego's and a chain's state together);
    ``ρ_i`` is the ego-region map of an ego-conditioned chain
    (:class:`riskltl.mdp.conditioned.ConditionedChain`), constant for a plain chain.

    Parameters
    ----------
    mdp
        The ego vehicle's MDP.
    *chains
        Environment Markov chains (road users), in the order of the composed state tuple.

    Returns
    -------
    ComposedMDP
    """
    if not isinstance(mdp, MDP):
        raise ModelError(f"compose: expected an MDP first, got {type(mdp).__name__}")
    for i, c in enumerate(chains):
        if not isinstance(c, MarkovChain):
            raise ModelError(f"compose: argument {i + 1} must be a MarkovChain, got {type(c).__name__}")
        c.check_ego(mdp.num_states)
    labels_all: list[tuple[frozenset[str], ...]] = [mdp.labels] + [c.labels for c in chains]  # type: ignore[assignment]
    joint_in = [(j, a, np.asarray(t)) for j, c in enumerate(chains) for a, t in c.ego_labels().items()]
    for j, a, t in joint_in:
        if t.dtype != bool or t.shape != (mdp.num_states, chains[j].num_states):
            raise ModelError(f"compose: ego label {a!r} of chain {chains[j].name!r} must be a boolean table of shape "
                             f"({mdp.num_states}, {chains[j].num_states}), got dtype {t.dtype} and shape {t.shape}")
    aps = tuple(sorted(set().union(*(set().union(*lab) if lab else set() for lab in labels_all))
                       | {a for _, a, _ in joint_in}))
    if len(aps) > 62:
        raise ModelError(f"compose: at most 62 atomic propositions are supported, got {len(aps)}")
    pos = {a: i for i, a in enumerate(aps)}
    masks = []
    for lab in labels_all:
        m = np.zeros(len(lab), dtype=np.int64)
        for s, names in enumerate(lab):
            for n in names:
                m[s] |= np.int64(1) << pos[n]
        masks.append(m)
    joint = tuple((j, pos[a], t) for j, a, t in joint_in)
    return ComposedMDP(ego=mdp, chains=tuple(chains), aps=aps, masks=tuple(masks), joint=joint)
