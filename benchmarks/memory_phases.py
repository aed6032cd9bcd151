"""Peak resident memory per phase of a product build and a fast solve of one bench instance.

    python benchmarks/memory_phases.py scale-1M [R_TH]

A thread samples ``VmRSS`` every 10 ms and charges it to the innermost phase running (the build's
layers, its transition matrix and labels; the solver's hop distances, restriction, components,
fixed part, factorisations and policy-iteration steps). ``R_TH`` defaults to the binding threshold
of ``riskltl bench`` (half the risk of the unconstrained optimum; found on a separate product,
whose memory is handed back before the measured build). The last line compares the up-front
estimate (:meth:`riskltl.experiments.benchmark.Instance.memory_estimate`) with the measured peak.
Times are CPU seconds (``time.process_time``).
"""

from __future__ import annotations

import functools
import gc
import json
import os
import sys
import threading
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def _rss_mib() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def main(argv: list[str]) -> None:
    import riskltl.mdp.product as P
    import riskltl.mdp.solvers.fast.decomposition as D
    import riskltl.mdp.solvers.fast.linear as L
    import riskltl.mdp.solvers.fast.policy_iteration as PI
    import riskltl.mdp.solvers.fast.vertices as VX
    from riskltl.experiments.benchmark import instances
    from riskltl.mdp.solvers.fast import fast_solver
    from riskltl.mdp.solvers.fast.linear import _release_free_heap
    from riskltl.mdp.solvers.synthesis import solve

    inst = {i.name: i for i in instances()}[argv[0]]
    stack, peaks, order = ["model"], {}, []

    def sampler() -> None:
        while True:
            r, k = _rss_mib(), stack[-1]
            if r > peaks.get(k, 0.0):
                peaks[k] = r
            time.sleep(0.01)

    def wrap(owner, name: str, label: str) -> None:
        f = getattr(owner, name)

        @functools.wraps(f)
        def g(*a, **k):
            stack.append(label)
            if label not in order:
                order.append(label)
            try:
                return f(*a, **k)
            finally:
                stack.pop()

        setattr(owner, name, g)

    for owner, name, label in ((P, "_explore", "build: layers"), (P, "_transition_matrix", "build: matrix"),
                               (P, "_labels", "build: labels"), (D, "_hops_to", "solver: hop distances"),
                               (D, "_restrict", "solver: restriction"), (L._Sub, "_blocks", "solver: components"),
                               (D, "_policy_iteration", "solver: fixed part"), (L._Sub, "factor", "solver: LU"),
                               (PI, "_interval", "solver: interval"), (VX, "_policy_iteration", "solver: PI step")):
        wrap(owner, name, label)
    world, goal, rules = inst.model()
    if len(argv) > 1:
        r_th = float(argv[1])
    else:
        probe = P.build_product(world, goal, rules)
        r_th = 0.5 * float(fast_solver(probe, inst.gamma).vertex(0.0).risks[probe.initial])
        del probe
        gc.collect()
        _release_free_heap()
    threading.Thread(target=sampler, daemon=True).start()
    stack.append("build")
    t = time.process_time()
    prod = P.build_product(world, goal, rules)
    tb = time.process_time() - t
    stack[-1] = "solve"
    t = time.process_time()
    res = solve(prod, gamma=inst.gamma, r_th=r_th, method="fast")
    ts = time.process_time() - t
    stack.pop()
    time.sleep(0.05)
    est = inst.memory_estimate()
    peak = max(peaks.values())
    print(json.dumps({"instance": inst.name, "states": prod.num_states, "transitions": int(prod.transitions.nnz),
                      "r_th": r_th, "build_cpu_s": tb, "solve_cpu_s": ts, "evaluations": res.evaluations,
                      "gap": res.gap, "peak_mib": peak, "estimate_mib": est.peak_bytes / 2**20}))
    for k in ["build"] + order + ["solve"]:
        if k in peaks:
            print(f"  {k:24s} {peaks[k]:8.0f} MiB")
    print(f"estimate {est.peak_bytes / 2**20:.0f} MiB / measured {peak:.0f} MiB = {est.peak_bytes / 2**20 / peak:.2f}")


if __name__ == "__main__":
    main(sys.argv[1:])
