"""Explicit MDP model files for ``riskltl solve`` (JSON or NPZ): reading with every check before allocation.

JSON::

    {"num_states": n, "num_actions": m, "initial": z0,
     "transitions": [[z, a, z2, p], ...], "goal": [z, ...], "cost": [c for each z]}

``transitions`` may instead be a dense nested list ``T[z][a][z2]`` of shape ``(n, m, n)``.
NPZ: arrays ``z, a, z2, p, goal, cost`` (or a dense ``T`` of shape ``(n, m, n)`` instead of
``z, a, z2, p``) and scalars ``num_states, num_actions, initial``. A pair ``(z, a)`` with no
entries is an unavailable action; every state needs one. Unknown keys are refused. See
``docs/model-files.md``.

Every failure is a :class:`~riskltl.errors.ModelError` whose message starts with the file's name:
sizes are checked against the data and against a memory estimate before anything of that size
is allocated, numbers are checked to be finite and in range before they are converted, and
decoding or archive errors of any kind are reported as such.

Examples
--------
>>> import json, tempfile, os
>>> d = {"num_states": 2, "num_actions": 1, "initial": 0,
...      "transitions": [[0, 0, 1, 1.0], [1, 0, 1, 1.0]], "goal": [1], "cost": [0, 0]}
>>> path = os.path.join(tempfile.mkdtemp(), "m.json")
>>> with open(path, "w") as f:
...     json.dump(d, f)
>>> load_model(path).num_states
2
"""

from __future__ import annotations

import json
import lzma
import math
import os
import stat
import zipfile
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from riskltl.errors import ModelError
from riskltl.mdp.model import MDP
from riskltl.mdp.product import MAX_COST, Product

__all__ = ["load_model", "read_model", "save_model", "LoadedModel", "DEFAULT_MAX_BYTES", "estimate_bytes", "check_regular"]

_KEYS = ("num_states", "num_actions", "initial", "transitions", "goal", "cost")
_NPZ_SPARSE = ("z", "a", "z2", "p")
_NPZ_KEYS = ("num_states", "num_actions", "initial", *_NPZ_SPARSE, "T", "goal", "cost")

DEFAULT_MAX_BYTES = 4 * 2**30
"""Memory a model may need once loaded and solved before it is refused (4 GiB) [bytes]."""

_MAX_INDEX = 2**62  # any count or index beyond this cannot be a real model: refused as such
_ARCHIVE_ERRORS = (zipfile.BadZipFile, zlib.error, lzma.LZMAError, EOFError, OSError, ValueError, KeyError, TypeError,
                   NotImplementedError, RuntimeError)  # zipfile raises the last two for unsupported or encrypted members


def estimate_bytes(num_states: int, num_actions: int, num_entries: int) -> int:
    """Memory that loading and solving a model of this size needs, roughly [bytes].

    The sparse ``(S*A, S)`` matrix (row pointers for every pair, index and value per entry),
    the availability mask and the per-state vectors of the product and the solver.

    >>> estimate_bytes(10, 2, 40) < 10_000
    True
    """
    pairs = num_states * num_actions
    return 9 * pairs + 24 * num_entries + 96 * num_states


@dataclass(frozen=True)
class LoadedModel:
    """A model file read as a product, with what loading did to it.

    Attributes
    ----------
    product
        The explicit product (its states are the file's, plus the sink if one was added).
    path
        The file read.
    completed_rows
        Pairs ``(z, a)`` whose missing probability mass was sent to the added sink (0 unless
        ``complete_to_sink``).
    sink
        Index of the added zero-cost sink state, or ``None`` when none was added.
    """

    product: Product
    path: str
    completed_rows: int = 0
    sink: int | None = None


def _int(value: Any, key: str, path: str, lo: int = 0, hi: int = _MAX_INDEX) -> int:
    if isinstance(value, np.ndarray):
        if value.ndim != 0:
            raise ModelError(f"{path}: key {key!r} must be an integer, got an array of shape {value.shape}")
        value = value.item()
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ModelError(f"{path}: key {key!r} must be an integer, got {_show(value)}")
    value = int(value)
    if not lo <= value <= hi:
        raise ModelError(f"{path}: key {key!r} must lie in [{lo}, {hi}], got {_show(value)}")
    return value


def _show(value: Any, width: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= width else text[: width - 3] + "..."


def _check_size(path: str, n: int, m: int, nnz: int, max_bytes: int) -> None:
    need = estimate_bytes(n, m, nnz)
    if need > max_bytes:
        raise ModelError(
            f"{path}: a model of {n} states, {m} actions and {nnz} transitions needs about "
            f"{need / 2**30:.3g} GiB, more than the limit of {max_bytes / 2**30:.3g} GiB "
            "(raise it with max_bytes=, or --max-memory-gb on the command line)"
        )


def check_regular(path: str) -> int:
    """Size of ``path`` [bytes]; refuse what is missing or not a regular file (never opened: a pipe cannot block)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ModelError(f"{path}: no such file") from None
    except OSError as exc:
        raise ModelError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if not stat.S_ISREG(st.st_mode):
        raise ModelError(f"{path}: not a regular file (a pipe, device or folder cannot be read as a model)")
    return int(st.st_size)


def _json_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _json_index(x: Any, hi: int) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and 0 <= x < hi


def _sparse_rows(path: str, tr: list, n: int, m: int) -> tuple[np.ndarray, ...]:
    for i, row in enumerate(tr):
        if not isinstance(row, list) or len(row) != 4 or not all(isinstance(x, int) and not isinstance(x, bool) for x in row[:3]) \
                or not _json_number(row[3]):
            raise ModelError(f"{path}: transitions entry {i} must be [z, a, z2, p] (three integers and a number), got {_show(row)}")
        for name, x, hi in (("z", row[0], n), ("a", row[1], m), ("z2", row[2], n)):
            if not 0 <= x < hi:
                raise ModelError(f"{path}: transitions entry {i}: {name} must lie in [0, {hi - 1}], got {_show(x)}")
        p = row[3]
        if not (math.isfinite(p) and 0 <= p <= 1):
            raise ModelError(f"{path}: transitions entry {i}: probability must lie in [0, 1], got {_show(p)}")
    arr = np.array(tr, dtype=float).reshape(-1, 4)
    z, a, z2 = (arr[:, k].astype(np.int64) for k in range(3))
    return z, a, z2, arr[:, 3].copy()


def _dense_rows(path: str, T: Any, n: int, m: int, key: str) -> tuple[np.ndarray, ...]:
    """The entries of a dense ``(n, m, n)`` array as triples (only non-zero ones)."""
    try:
        arr = np.asarray(T, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ModelError(f"{path}: key {key!r}: a dense transition array must be numbers of shape ({n}, {m}, {n}) ({exc})") from None
    if arr.shape != (n, m, n):
        raise ModelError(f"{path}: key {key!r}: expected a dense array of shape ({n}, {m}, {n}), got shape {arr.shape}")
    bad = ~np.isfinite(arr) | (arr < 0) | (arr > 1)
    if bad.any():
        i = tuple(int(v) for v in np.argwhere(bad)[0])
        raise ModelError(f"{path}: key {key!r}: probability T{list(i)} must lie in [0, 1], got {float(arr[i])!r}")
    z, a, z2 = np.nonzero(arr)
    return z.astype(np.int64), a.astype(np.int64), z2.astype(np.int64), arr[z, a, z2]


def _check_dense_size(path: str, n: int, m: int, max_bytes: int) -> None:
    need = 8 * n * m * n
    if need > max_bytes:
        raise ModelError(
            f"{path}: a dense transition array of shape ({n}, {m}, {n}) needs {need / 2**30:.3g} GiB, "
            f"more than the limit of {max_bytes / 2**30:.3g} GiB: write the sparse [z, a, z2, p] form"
        )


def read_json_file(path: str | os.PathLike[str], what: str) -> Any:
    """The JSON document in ``path``; a :class:`~riskltl.errors.ModelError` naming the file otherwise.

    ``what`` names the kind of file in the messages (e.g. ``"JSON model file"``): unreadable,
    not UTF-8 (with the byte), not valid JSON (with line and column), nested too deeply.
    """
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except OSError as exc:
        raise ModelError(f"{path}: cannot read the {what}: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ModelError(f"{path}: not UTF-8 text (byte {exc.start}): a {what} must be UTF-8") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ModelError(f"{path}: not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    except RecursionError:
        raise ModelError(f"{path}: not a {what}: JSON nested too deeply") from None


def _read_json(path: str, max_bytes: int) -> tuple[int, int, int, tuple[np.ndarray, ...], Any, Any]:
    size = os.path.getsize(path)
    if 16 * size > max_bytes:  # decoded JSON takes about ten times its text
        raise ModelError(f"{path}: {size / 2**20:.1f} MiB of JSON is too large to read within the memory limit: use .npz")
    d = read_json_file(path, "JSON model file")
    if not isinstance(d, dict):
        raise ModelError(f"{path}: expected a JSON object at the top level, got {type(d).__name__}")
    unknown = sorted(set(d) - set(_KEYS))
    if unknown:
        raise ModelError(f"{path}: unknown key {unknown[0]!r}; expected keys: {', '.join(_KEYS)}")
    missing = [k for k in _KEYS if k not in d]
    if missing:
        raise ModelError(f"{path}: missing key {missing[0]!r}")
    n = _int(d["num_states"], "num_states", path, lo=1)
    m = _int(d["num_actions"], "num_actions", path, lo=1)
    z0 = _int(d["initial"], "initial", path, hi=n - 1)
    tr = d["transitions"]
    if not isinstance(tr, list):
        raise ModelError(f"{path}: key 'transitions' must be a list of [z, a, z2, p], got {type(tr).__name__}")
    dense = bool(tr) and isinstance(tr[0], list) and bool(tr[0]) and isinstance(tr[0][0], list)
    if dense:
        _check_dense_size(path, n, m, max_bytes)
        rows = _dense_rows(path, tr, n, m, "transitions")
    else:
        _check_size(path, n, m, len(tr), max_bytes)
        rows = _sparse_rows(path, tr, n, m)
    goal, cost = d["goal"], d["cost"]
    if not isinstance(goal, list) or not all(isinstance(x, int) and not isinstance(x, bool) for x in goal):
        raise ModelError(f"{path}: key 'goal' must be a list of state indices, got {_show(goal)}")
    for i, x in enumerate(goal):
        if not _json_index(x, n):
            raise ModelError(f"{path}: key 'goal' entry {i} must lie in [0, {n - 1}], got {_show(x)}")
    if not isinstance(cost, list) or not all(_json_number(x) for x in cost):
        raise ModelError(f"{path}: key 'cost' must be a list of numbers, got {_show(cost)}")
    return n, m, z0, rows, np.array(goal, dtype=np.int64), cost


def _npz_array(path: str, data: Any, key: str) -> np.ndarray:
    try:
        return np.asarray(data[key])
    except ValueError as exc:
        if "allow_pickle" in str(exc) or "Object arrays" in str(exc):
            raise ModelError(f"{path}: array {key!r} holds Python objects; expected numbers") from None
        raise ModelError(f"{path}: array {key!r} cannot be read ({exc})") from None
    except _ARCHIVE_ERRORS as exc:
        raise ModelError(f"{path}: array {key!r} cannot be read: the archive is damaged ({type(exc).__name__}: {exc})") from None


def _npz_vector(path: str, data: Any, key: str, kinds: str, what: str) -> np.ndarray:
    v = _npz_array(path, data, key)
    if v.ndim != 1 or v.dtype.kind not in kinds:
        raise ModelError(f"{path}: array {key!r} must be 1-D {what}, got dtype {v.dtype} shape {v.shape}")
    return v


def _npz_indices(path: str, v: np.ndarray, key: str, hi: int, entry: str = "entry") -> np.ndarray:
    if v.size:
        bad = (v < 0) | (v >= hi)  # compared in the array's own type: no wrap-around of uint64
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ModelError(f"{path}: array {key!r} {entry} {i} must lie in [0, {hi - 1}], got {v[i].item()}")
    return v.astype(np.int64)


def _read_npz(path: str, max_bytes: int) -> tuple[int, int, int, tuple[np.ndarray, ...], Any, Any]:
    try:
        data = np.load(path, allow_pickle=False)
    except _ARCHIVE_ERRORS as exc:
        raise ModelError(f"{path}: not a readable .npz archive ({type(exc).__name__}: {exc})") from None
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise ModelError(f"{path}: a single .npy array, not a .npz archive of named arrays (save with numpy.savez)")
    with data:
        files = set(data.files)
        unknown = sorted(files - set(_NPZ_KEYS))
        if unknown:
            raise ModelError(f"{path}: unknown array {unknown[0]!r}; expected: {', '.join(_NPZ_KEYS)}")
        dense = "T" in files
        need = ["num_states", "num_actions", "initial", "goal", "cost"] + (["T"] if dense else list(_NPZ_SPARSE))
        missing = [k for k in need if k not in files]
        if missing:
            raise ModelError(f"{path}: missing array {missing[0]!r}")
        if dense and files & set(_NPZ_SPARSE):
            raise ModelError(f"{path}: give either the dense array 'T' or the sparse arrays z, a, z2, p, not both")
        n = _int(_npz_array(path, data, "num_states"), "num_states", path, lo=1)
        m = _int(_npz_array(path, data, "num_actions"), "num_actions", path, lo=1)
        z0 = _int(_npz_array(path, data, "initial"), "initial", path, hi=n - 1)
        if dense:
            _check_dense_size(path, n, m, max_bytes)
            rows = _dense_rows(path, _npz_array(path, data, "T"), n, m, "T")
        else:
            raw = {k: _npz_vector(path, data, k, "iu", "integers") for k in ("z", "a", "z2")}
            p = _npz_vector(path, data, "p", "iuf", "numbers")
            if not raw["z"].size == raw["a"].size == raw["z2"].size == p.size:
                raise ModelError(f"{path}: arrays z, a, z2, p must have equal lengths, got "
                                 f"{raw['z'].size}, {raw['a'].size}, {raw['z2'].size}, {p.size}")
            _check_size(path, n, m, p.size, max_bytes)
            z = _npz_indices(path, raw["z"], "z", n)
            a = _npz_indices(path, raw["a"], "a", m)
            z2 = _npz_indices(path, raw["z2"], "z2", n)
            p = p.astype(float)
            bad = ~np.isfinite(p) | (p < 0) | (p > 1)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise ModelError(f"{path}: transitions entry {i}: probability must lie in [0, 1], got {float(p[i])!r}")
            rows = (z, a, z2, p)
        goal = _npz_indices(path, _npz_vector(path, data, "goal", "iu", "integers"), "goal", n)
        cost = _npz_vector(path, data, "cost", "iuf", "numbers")
    return n, m, z0, rows, goal, cost


def _check_cost(path: str, cost: Any, n: int) -> np.ndarray:
    if len(cost) != n:
        raise ModelError(f"{path}: key 'cost' must have {n} entries (one per state), got {len(cost)}")
    c = np.array([float(x) for x in cost], dtype=float) if isinstance(cost, list) else np.asarray(cost, dtype=float)
    bad = ~np.isfinite(c) | (c < 0) | (c > MAX_COST)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ModelError(f"{path}: key 'cost' entry {i} must lie in [0, {MAX_COST:g}] (scale the costs down), got {c[i]!r}")
    return c


def _pair_sums(z: np.ndarray, a: np.ndarray, p: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """The pairs ``z*m + a`` that have entries, and the sum of their probabilities."""
    key = z * m + a
    pairs, inverse = np.unique(key, return_inverse=True)
    return pairs, np.bincount(inverse, weights=p, minlength=pairs.size)


def read_model(path: str | os.PathLike[str], *, complete_to_sink: bool = False,
               max_bytes: int = DEFAULT_MAX_BYTES) -> LoadedModel:
    """Read an explicit model file (``.json`` or ``.npz``) as a product, with what was done to it.

    Parameters
    ----------
    path
        The model file.
    complete_to_sink
        Send the missing probability mass of every pair whose entries sum to less than 1 (the
        paper's code lets moves off the map vanish) to one added zero-cost, non-goal, absorbing
        sink state; without it such rows are refused.
    max_bytes
        Refuse a model whose estimated memory (:func:`estimate_bytes`) exceeds this [bytes].

    Raises
    ------
    ModelError
        Naming the file, the key and what was wrong.
    """
    path = os.fspath(path)
    check_regular(path)
    ext = os.path.splitext(path)[1].lower()
    if ext == ".json":
        n, m, z0, (z, a, z2, p), goal, cost = _read_json(path, max_bytes)
    elif ext == ".npz":
        n, m, z0, (z, a, z2, p), goal, cost = _read_npz(path, max_bytes)
    else:
        raise ModelError(f"{path}: expected a .json or .npz model file, got suffix {ext or '(none)'!r}")
    c = _check_cost(path, cost, n)
    pairs, sums = _pair_sums(z, a, p, m)
    completed, sink = 0, None
    short = sums < 1.0 - 1e-9
    if complete_to_sink and short.any():
        sink, completed = n, int(short.sum())
        _check_size(path, n + 1, m, p.size + completed + m, max_bytes)
        z = np.concatenate([z, pairs[short] // m, np.full(m, sink)])
        a = np.concatenate([a, pairs[short] % m, np.arange(m)])
        z2 = np.concatenate([z2, np.full(completed + m, sink)])
        p = np.concatenate([p, 1.0 - sums[short], np.ones(m)])
        n, c = n + 1, np.append(c, 0.0)
        pairs, sums = _pair_sums(z, a, p, m)
    off = np.abs(sums - 1.0) > 1e-9
    if off.any():
        k = int(np.flatnonzero(off)[0])
        zz, aa = divmod(int(pairs[k]), m)
        hint = " (or load with complete_to_sink / --complete-to-sink)" if sums[k] < 1 else ""
        raise ModelError(f"{path}: transitions of state {zz} action {aa} must sum to 1 within 1e-9, "
                         f"they sum to {float(sums[k])!r}{hint}")
    T = sp.csr_array((p, (z * m + a, z2)), shape=(n * m, n))
    try:
        mdp = MDP(T, num_actions=m, initial=z0)
        product = Product.explicit(mdp, goal=goal, cost=c)
    except ModelError as exc:
        raise ModelError(f"{path}: {exc}") from None
    return LoadedModel(product=product, path=path, completed_rows=completed, sink=sink)


def load_model(path: str | os.PathLike[str], *, complete_to_sink: bool = False,
               max_bytes: int = DEFAULT_MAX_BYTES) -> Product:
    """Read an explicit model file (``.json`` or ``.npz``) as a :class:`Product`.

    The keywords are :func:`read_model`'s, which also says how many rows were completed.

    Raises
    ------
    ModelError
        Naming the file, the key and what was wrong.
    """
    return read_model(path, complete_to_sink=complete_to_sink, max_bytes=max_bytes).product


def save_model(path: str | os.PathLike[str], product: Product) -> None:
    """Write a product as an explicit model file (``.json`` or ``.npz`` by suffix)."""
    path = os.fspath(path)
    T = product.transitions.tocoo()
    A = product.num_actions
    z, a = T.row // A, T.row % A
    goal = np.flatnonzero(product.goal)
    if path.endswith(".npz"):
        np.savez_compressed(path, num_states=product.num_states, num_actions=A, initial=product.initial,
                            z=z, a=a, z2=T.col, p=T.data, goal=goal, cost=product.cost)
        return
    d = {"num_states": product.num_states, "num_actions": A, "initial": product.initial,
         "transitions": [[int(i), int(j), int(k), float(v)] for i, j, k, v in zip(z, a, T.col, T.data)],
         "goal": goal.tolist(), "cost": product.cost.tolist()}
    with open(path, "w", encoding="utf-8") as f:
        json.dump(d, f)
