"""Build the products of the bundled scenarios and of the benchmark instances; save or compare them.

A product is saved as arrays (states as ``(world_state, automaton_code)``, the CSR transition
matrix, goal mask, per-rule costs) plus its build time, one ``.npz`` per case. Run it once on
one version of the code with ``--save DIR``, once on another with ``--save DIR2`` (e.g. with
``PYTHONPATH`` pointing at a copy of ``src/`` that holds the other version), then
``--compare DIR DIR2`` checks that every array is identical (same states in the same order, same
transitions, same probabilities) and prints the build times side by side::

    .venv/bin/python benchmarks/compare_products.py --save /tmp/before
    .venv/bin/python benchmarks/compare_products.py --save /tmp/after
    .venv/bin/python benchmarks/compare_products.py --compare /tmp/before /tmp/after

Cases: every ``src/riskltl/data/*.toml`` scenario (its product from the initial state) and the
benchmark instances ``paper-720``, ``paper-1440``, ``paper-2880`` and ``scale-10k``, and
``visit-8`` / ``visit-12`` (a grid whose goal visits 8 / 12 labelled cells in any order). The build time
is the best of ``--repeat`` builds [s].
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ARRAYS = ("world_state", "automaton_code", "indptr", "indices", "data", "goal", "rule_cost", "available")


def _cases():
    """``(name, thunk)`` pairs; each thunk returns ``(world, goal, rules, cost)``."""
    from riskltl.experiments.benchmark import instances
    from riskltl.experiments.scenario.core import load_scenario

    for path in sorted((ROOT / "src" / "riskltl" / "data").glob("*.toml")):
        def scenario(path=path):
            b = load_scenario(path).build()
            return b.world, b.goal, b.rules, b.synthesis.cost
        yield path.stem, scenario
    for inst in instances():
        if inst.name in ("paper-720", "paper-1440", "paper-2880", "scale-10k"):
            def bench(inst=inst):
                world, goal, rules = inst.model()
                return world, goal, rules, "per-step"
            yield inst.name, bench
    for k in (8, 12):
        yield f"visit-{k}", lambda k=k: _visit(k)


def _visit(k: int):
    """A 6 x 6 grid with ``k`` labelled cells to visit in any order (``F a1 & ... & F ak``) and an
    obstacle cell to avoid: a goal DFA of ``2**k`` states over ``k`` atoms."""
    from riskltl.experiments.risk_landscape import grid_mdp
    from riskltl.mdp.product import Rule

    cells = [(x, y) for x in range(6) for y in range(6) if (x, y) not in ((0, 0), (3, 3))]
    labels = {f"a{i + 1}": (x, y, x, y) for i, (x, y) in enumerate(cells[1 : 2 * k : 2])}
    labels["o"] = (3, 3, 3, 3)
    goal = " & ".join(f"F a{i + 1}" for i in range(k))
    return grid_mdp(6, 6, labels, (0, 0)), goal, [Rule("G !o", 1.0, name="obstacle")], "per-step"


def save(out: Path, repeat: int) -> None:
    """Build every case and write ``out/<case>.npz``."""
    from riskltl.mdp.product import build_product

    out.mkdir(parents=True, exist_ok=True)
    from riskltl.errors import RiskLTLError

    for name, thunk in _cases():
        try:
            world, goal, rules, cost = thunk()
        except RiskLTLError as exc:  # a scenario that does not load here is reported, not compared
            print(f"{name:24s} skipped: {str(exc).splitlines()[0]}", flush=True)
            continue
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            prod = build_product(world, goal, rules, cost=cost)
            best = min(best, time.perf_counter() - t0)
        T = prod.transitions
        np.savez_compressed(
            out / f"{name}.npz", world_state=prod.world_state, automaton_code=prod.automaton_code,
            indptr=T.indptr.astype(np.int64), indices=T.indices.astype(np.int64), data=T.data,
            goal=prod.goal, rule_cost=prod.rule_cost, available=prod.available, build_s=best,
        )
        print(f"{name:24s} {prod.num_states:9d} states  build {best:.3f} s", flush=True)


def compare(a: Path, b: Path) -> int:
    """Compare the saved products of ``a`` and ``b``; return the number of differing cases."""
    bad = 0
    print(f"{'case':24s} {'states':>9s} {'build A [s]':>12s} {'build B [s]':>12s}  same")
    for fa in sorted(a.glob("*.npz")):
        fb = b / fa.name
        if not fb.exists():
            print(f"{fa.stem:24s} missing in {b}")
            bad += 1
            continue
        x, y = np.load(fa), np.load(fb)
        same = all(x[k].shape == y[k].shape and np.array_equal(x[k], y[k]) for k in ARRAYS)
        bad += not same
        print(f"{fa.stem:24s} {x['world_state'].size:9d} {float(x['build_s']):12.3f} "
              f"{float(y['build_s']):12.3f}  {'yes' if same else 'NO'}")
    return bad


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--save", type=Path, help="directory to write the products to")
    ap.add_argument("--compare", type=Path, nargs=2, metavar=("A", "B"), help="two saved directories")
    ap.add_argument("--repeat", type=int, default=3, help="builds per case; the best time is kept")
    args = ap.parse_args(argv)
    if args.save:
        save(args.save, args.repeat)
    if args.compare:
        return 1 if compare(*args.compare) else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
