"""Estimated road-user chains: transition counts of recorded state sequences, with a stated prior.

From the chain states that calibration episodes recorded (one integer sequence per episode, one
entry per planning step), the estimate of the kernel is (SPEC §7)::

    T(j | i, ρ) = (n_ij^ρ + α) / (n_i^ρ + α·|S|)

where ``n_ij^ρ`` counts the steps from ``i`` to ``j`` taken while the ego was in region ``ρ``
(one region, ``"all"``, when the chain is not ego-conditioned), ``n_i^ρ = Σ_j n_ij^ρ`` and ``α``
is a symmetric Dirichlet prior (default 0.5, Jeffreys'). A row never visited is the uniform
distribution; a thin row (small ``n_i^ρ``) stays close to it, so :attr:`EstimatedChain.row_counts`
is kept with the estimate and :meth:`EstimatedChain.thin_rows` lists them.

The counts round-trip through a JSON file of format ``riskltl-chain`` version 1::

    {"format": "riskltl-chain", "version": 1, "name": "zone", "alpha": 0.5,
     "states": ["clear", "occupied"], "labels": [[], ["v_zone"]],
     "regions": ["all"], "counts": {"all": [[n00, n01], [n10, n11]]}}

Examples
--------
>>> est = estimate_chain([[0, 0, 1, 1, 0]], num_states=2, alpha=0.5)
>>> est.counts[0].tolist(), est.row_counts[0].tolist()
([[1, 1], [1, 1]], [2, 2])
>>> est.transitions[0].tolist()
[[0.5, 0.5], [0.5, 0.5]]
>>> EstimatedChain.from_json(est.to_json()).counts[0].tolist()
[[1, 1], [1, 1]]
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from riskltl.errors import ModelError

__all__ = ["EstimatedChain", "estimate_chain", "calibration_document", "load_chains", "DEFAULT_ALPHA", "CHAIN_FORMAT",
           "CALIBRATION_FORMAT"]

#: Default symmetric Dirichlet prior per transition (Jeffreys' prior).
DEFAULT_ALPHA = 0.5
#: Name of the file format of :meth:`EstimatedChain.to_json`.
CHAIN_FORMAT = "riskltl-chain"
#: Name of the file format of :func:`calibration_document` (several chains and their provenance).
CALIBRATION_FORMAT = "riskltl-calibration"
_VERSION = 1


def _check_alpha(alpha: Any, what: str) -> float:
    try:
        a = float(alpha)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{what}: alpha must be a number > 0, got {alpha!r}") from exc
    if not math.isfinite(a) or a <= 0:
        raise ModelError(f"{what}: alpha must be a finite number > 0, got {alpha!r}")
    return a


@dataclass(frozen=True, eq=False)
class EstimatedChain:
    """Transition counts per ego region and the smoothed kernel they give.

    Attributes
    ----------
    counts
        ``int64`` array ``(R, S, S)``: ``counts[ρ, i, j] = n_ij^ρ``.
    alpha
        The prior ``α`` added to every count (> 0).
    states
        One name per chain state.
    labels
        One frozenset of atoms per chain state.
    regions
        One name per ego region ``ρ`` (default ``("all",)`` for one region, else indices).
    name
        The road user's name.
    """

    counts: np.ndarray
    alpha: float = DEFAULT_ALPHA
    states: tuple[str, ...] = ()
    labels: tuple[frozenset[str], ...] = ()
    regions: tuple[str, ...] = ()
    name: str = "chain"

    def __post_init__(self) -> None:
        what = f"EstimatedChain {self.name!r}"
        c = np.asarray(self.counts)
        if c.ndim != 3 or c.shape[1] != c.shape[2] or c.shape[0] < 1 or c.shape[1] < 1:
            raise ModelError(f"{what}: counts must have shape (R, S, S), got {c.shape}")
        if not np.issubdtype(c.dtype, np.integer):
            if not np.all(np.isfinite(c)) or np.any(c != np.round(c)):
                raise ModelError(f"{what}: counts must be whole numbers")
        c = c.astype(np.int64)
        if np.any(c < 0):
            raise ModelError(f"{what}: counts must be >= 0")
        R, S = c.shape[0], c.shape[1]
        states = tuple(self.states) or tuple(str(i) for i in range(S))
        labels = tuple(frozenset(lab) for lab in self.labels) or tuple(frozenset() for _ in range(S))
        regions = tuple(self.regions) or (("all",) if R == 1 else tuple(str(r) for r in range(R)))
        for key, seq, n in (("states", states, S), ("labels", labels, S), ("regions", regions, R)):
            if len(seq) != n:
                raise ModelError(f"{what}: expected {n} {key}, got {len(seq)}")
        object.__setattr__(self, "counts", c)
        object.__setattr__(self, "alpha", _check_alpha(self.alpha, what))
        object.__setattr__(self, "states", states)
        object.__setattr__(self, "labels", labels)
        object.__setattr__(self, "regions", regions)

    @property
    def num_states(self) -> int:
        """``|S|``."""
        return int(self.counts.shape[1])

    @property
    def num_regions(self) -> int:
        """``R``, the number of ego regions."""
        return int(self.counts.shape[0])

    @property
    def row_counts(self) -> np.ndarray:
        """``(R, S)``: ``n_i^ρ``, the steps that left state ``i`` in region ``ρ``."""
        return self.counts.sum(axis=2)

    @property
    def transitions(self) -> tuple[np.ndarray, ...]:
        """One row-stochastic ``(S, S)`` array per region: ``(n_ij^ρ + α) / (n_i^ρ + α·|S|)``."""
        a, S = self.alpha, self.num_states
        return tuple((c + a) / (c.sum(axis=1, keepdims=True) + a * S) for c in self.counts)

    def thin_rows(self, min_count: int = 10) -> list[tuple[str, str, int]]:
        """``(region, state, n_i^ρ)`` of every row seen fewer than ``min_count`` times."""
        rc = self.row_counts
        return [(self.regions[r], self.states[i], int(rc[r, i]))
                for r in range(self.num_regions) for i in range(self.num_states) if rc[r, i] < min_count]

    def chain(self, initial: int = 0, region_of_ego_state: Sequence[int] | np.ndarray | None = None) -> Any:
        """The estimate as a planning chain.

        A :class:`~riskltl.mdp.model.MarkovChain` for one region, a
        :class:`~riskltl.mdp.conditioned.ConditionedChain` with ``region_of_ego_state`` (one
        region index per ego state) for several.
        """
        labels = [sorted(lab) for lab in self.labels]
        if self.num_regions == 1 and region_of_ego_state is None:
            from riskltl.mdp.model import MarkovChain

            return MarkovChain(self.transitions[0], initial=initial, labels=labels, state_names=self.states,
                               name=self.name)
        if region_of_ego_state is None:
            raise ModelError(f"EstimatedChain {self.name!r}: {self.num_regions} regions need region_of_ego_state")
        from riskltl.mdp.conditioned import ConditionedChain

        return ConditionedChain(list(self.transitions), region_of_ego_state, initial=initial, labels=labels,
                                state_names=self.states, name=self.name, region_names=self.regions)

    # ------------------------------------------------------------------ file
    def to_dict(self) -> dict[str, Any]:
        """The ``riskltl-chain`` version 1 document."""
        return {"format": CHAIN_FORMAT, "version": _VERSION, "name": self.name, "alpha": self.alpha,
                "states": list(self.states), "labels": [sorted(lab) for lab in self.labels],
                "regions": list(self.regions),
                "counts": {r: self.counts[k].tolist() for k, r in enumerate(self.regions)}}

    def to_json(self) -> str:
        """The ``riskltl-chain`` version 1 document as JSON text."""
        return json.dumps(self.to_dict(), indent=1)

    def save(self, path: str | Path) -> None:
        """Write :meth:`to_json` to ``path``."""
        Path(path).write_text(self.to_json() + "\n", encoding="utf-8")

    @classmethod
    def from_json(cls, text: str | dict[str, Any], source: str = "<string>") -> "EstimatedChain":
        """Read a ``riskltl-chain`` document (JSON text or its dict); errors name ``source`` and the key."""
        if isinstance(text, dict):
            d = text
        else:
            try:
                d = json.loads(text)
            except json.JSONDecodeError as exc:
                raise ModelError(f"{source}: not JSON: {exc}") from None
        if not isinstance(d, dict):
            raise ModelError(f"{source}: expected a JSON object, got {type(d).__name__}")
        if d.get("format") != CHAIN_FORMAT:
            raise ModelError(f"{source}: key 'format' must be {CHAIN_FORMAT!r}, got {d.get('format')!r}")
        if d.get("version") != _VERSION:
            raise ModelError(f"{source}: key 'version' must be {_VERSION}, got {d.get('version')!r}")
        for key in ("states", "labels", "regions", "counts", "alpha"):
            if key not in d:
                raise ModelError(f"{source}: missing key {key!r}")
        regions, counts = d["regions"], d["counts"]
        if not isinstance(regions, list) or not all(isinstance(r, str) for r in regions):
            raise ModelError(f"{source}: key 'regions' must be a list of names")
        if not isinstance(counts, dict) or sorted(counts) != sorted(regions):
            raise ModelError(f"{source}: key 'counts' must hold one matrix per region {regions}, "
                             f"got {sorted(counts) if isinstance(counts, dict) else type(counts).__name__}")
        S = len(d["states"]) if isinstance(d["states"], list) else -1
        mats = []
        for r in regions:
            try:
                m = np.asarray(counts[r])
            except (TypeError, ValueError):
                m = np.zeros(0)
            if m.shape != (S, S) or m.dtype == object:
                raise ModelError(f"{source}: key 'counts.{r}' must be a {S} x {S} matrix of counts, got shape {m.shape}")
            mats.append(m)
        try:
            return cls(np.stack(mats), alpha=d["alpha"], states=tuple(d["states"]),
                       labels=tuple(frozenset(lab) for lab in d["labels"]), regions=tuple(regions),
                       name=str(d.get("name", "chain")))
        except (ModelError, TypeError, ValueError) as exc:
            raise ModelError(f"{source}: {exc}") from None

    @classmethod
    def load(cls, path: str | Path) -> "EstimatedChain":
        """Read a ``riskltl-chain`` file."""
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as exc:
            raise ModelError(f"{path}: cannot read the chain file: {exc.strerror}") from None
        return cls.from_json(text, source=str(path))


def calibration_document(chains: Sequence[EstimatedChain], **about: Any) -> dict[str, Any]:
    """A ``riskltl-calibration`` version 1 document: several chains and what produced them.

    ``about`` holds the provenance (scenario, simulator, seeds, planner, ...), kept as given.
    """
    names = [c.name for c in chains]
    if len(set(names)) != len(names):
        raise ModelError(f"calibration_document: chain names must be unique, got {names}")
    return {"format": CALIBRATION_FORMAT, "version": _VERSION, **about, "chains": [c.to_dict() for c in chains]}


def load_chains(path: str | Path) -> dict[str, EstimatedChain]:
    """The chains of a ``riskltl-calibration`` file (by name), or the one chain of a ``riskltl-chain`` file.

    Errors (:class:`~riskltl.errors.ModelError`) name the file and the key.
    """
    from riskltl.mdp.model_file import read_json_file

    d = read_json_file(path, "calibration file")
    if isinstance(d, dict) and d.get("format") == CHAIN_FORMAT:
        c = EstimatedChain.from_json(d, source=str(path))
        return {c.name: c}
    if not isinstance(d, dict) or d.get("format") != CALIBRATION_FORMAT:
        got = d.get("format") if isinstance(d, dict) else type(d).__name__
        raise ModelError(f"{path}: key 'format' must be {CALIBRATION_FORMAT!r} or {CHAIN_FORMAT!r}, got {got!r}")
    if d.get("version") != _VERSION:
        raise ModelError(f"{path}: key 'version' must be {_VERSION}, got {d.get('version')!r}")
    chains = d.get("chains")
    if not isinstance(chains, list):
        raise ModelError(f"{path}: key 'chains' must be a list of {CHAIN_FORMAT!r} documents")
    out: dict[str, EstimatedChain] = {}
    for k, c in enumerate(chains):
        est = EstimatedChain.from_json(c, source=f"{path} [chains.{k}]")
        out[est.name] = est
    return out


def _int_sequence(seq: Any, what: str, hi: int) -> np.ndarray:
    arr = np.asarray(seq)
    if arr.ndim != 1 or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
        raise ModelError(f"{what} must be a 1-D sequence of integers, got {arr.dtype} of shape {arr.shape}")
    arr = arr.astype(np.int64)
    bad = (arr < 0) | (arr >= hi)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise ModelError(f"{what}[{k}] = {int(arr[k])} is outside [0, {hi - 1}]")
    return arr


def estimate_chain(
    sequences: Iterable[Sequence[int]],
    num_states: int,
    regions: Iterable[Sequence[int]] | None = None,
    num_regions: int | None = None,
    alpha: float = DEFAULT_ALPHA,
    states: Sequence[str] = (),
    labels: Sequence[Iterable[str]] = (),
    region_names: Sequence[str] = (),
    name: str = "chain",
) -> EstimatedChain:
    """Count the transitions of recorded state sequences.

    Parameters
    ----------
    sequences
        One integer sequence of chain states per episode, one entry per planning step.
    num_states
        ``|S|``.
    regions
        Optional, one sequence per episode: the ego's region ``ρ`` at each step; the step
        ``t → t+1`` counts in region ``regions[k][t]`` (the source's). Its length is that of the
        episode (the last entry is not used) or one less.
    num_regions
        ``R``; default ``max region + 1`` (1 without ``regions``).
    alpha
        The prior ``α`` > 0 (default :data:`DEFAULT_ALPHA`).
    states, labels, region_names, name
        Names and labels kept with the estimate (defaults: indices, no labels, ``"all"`` / indices).

    Returns
    -------
    EstimatedChain
    """
    what = f"estimate_chain {name!r}"
    if isinstance(num_states, bool) or not isinstance(num_states, (int, np.integer)) or num_states < 1:
        raise ModelError(f"{what}: num_states must be a positive integer, got {num_states!r}")
    S = int(num_states)
    seqs = [_int_sequence(s, f"{what}: sequences[{k}]", S) for k, s in enumerate(sequences)]
    if regions is None:
        regs = [np.zeros(max(len(s) - 1, 0), dtype=np.int64) for s in seqs]
        R = 1 if num_regions is None else int(num_regions)
    else:
        regs_in = list(regions)
        if len(regs_in) != len(seqs):
            raise ModelError(f"{what}: {len(seqs)} sequences but {len(regs_in)} region sequences")
        hi = np.iinfo(np.int64).max if num_regions is None else int(num_regions)
        regs = [_int_sequence(r, f"{what}: regions[{k}]", hi) for k, r in enumerate(regs_in)]
        for k, (s, r) in enumerate(zip(seqs, regs)):
            if len(r) not in (len(s), max(len(s) - 1, 0)):
                raise ModelError(f"{what}: regions[{k}] has {len(r)} entries for a sequence of {len(s)} steps")
        R = int(num_regions) if num_regions is not None else 1 + max((int(r.max()) for r in regs if r.size), default=0)
    if R < 1:
        raise ModelError(f"{what}: num_regions must be >= 1, got {num_regions!r}")
    counts = np.zeros((R, S, S), dtype=np.int64)
    for s, r in zip(seqs, regs):
        if len(s) >= 2:
            np.add.at(counts, (r[: len(s) - 1], s[:-1], s[1:]), 1)
    names = tuple(region_names) or (("all",) if R == 1 else tuple(str(i) for i in range(R)))
    return EstimatedChain(counts, alpha=alpha, states=tuple(states), labels=tuple(frozenset(lab) for lab in labels),
                          regions=names, name=name)
