"""The benchmark's up-front memory check: the closed-form sizes of an instance equal the built
product's, the estimate made from them is within a stated factor of the peak resident memory of a
real build + fast solve (measured in a fresh process), and an instance over the limit is refused
before anything large is allocated, with a message naming it, the estimate and the limit."""

import json
import os
import resource
import subprocess
import sys

import pytest
from click.testing import CliRunner

from riskltl.errors import SolverError
from riskltl.experiments import benchmark
from riskltl.mdp.product import build_product
from riskltl.mdp.solvers.fast import MemoryLimitError, estimate_memory

# the stated accuracy of the estimate: measured peak × [LOW, HIGH]
LOW, HIGH = 0.6, 1.6

_CHILD = r"""
import json, sys
from riskltl.experiments.benchmark import instances, _hwm_kb
from riskltl.mdp.product import build_product
from riskltl.mdp.solvers.synthesis import solve
inst = {i.name: i for i in instances()}[sys.argv[1]]
world, goal, rules = inst.model()
prod = build_product(world, goal, rules)
res = solve(prod, gamma=inst.gamma, r_th=float(sys.argv[2]), method="fast")
print(json.dumps({"hwm": _hwm_kb() * 1024, "states": prod.num_states, "nnz": int(prod.transitions.nnz),
                  "gap": res.gap}))
"""


def _by_name(name):
    return {i.name: i for i in benchmark.instances()}[name]


@pytest.mark.parametrize("name", ["paper-720", "paper-2880", "scale-1k", "scale-3k", "scale-10k", "strip-10k"])
def test_closed_form_sizes_equal_the_built_product(name):
    inst = _by_name(name)
    prod = build_product(*inst.model())
    states, actions, nnz, keys = inst.sizes()
    assert (states, actions, nnz) == (prod.num_states, prod.num_actions, int(prod.transitions.nnz))
    assert keys >= prod.num_states


def test_closed_form_sizes_of_an_odd_grid():
    inst = benchmark.Instance("odd", "scale", 9, 4, 5)  # no symmetry to lean on
    prod = build_product(*inst.model())
    assert inst.sizes()[:3] == (prod.num_states, prod.num_actions, int(prod.transitions.nnz))


@pytest.mark.parametrize("name, r_th",
                         [("scale-10k", 0.002), pytest.param("scale-100k", 0.001, marks=pytest.mark.slow)])
def test_estimate_within_the_stated_factor_of_the_measured_peak(name, r_th):
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", _CHILD, name, str(r_th)], capture_output=True, text=True,
                         env=env, timeout=600, check=True)
    m = json.loads(out.stdout.strip().splitlines()[-1])
    assert m["gap"] <= 1e-9
    est = _by_name(name).memory_estimate()
    assert (est.states, est.transitions) == (m["states"], m["nnz"])
    assert LOW * m["hwm"] <= est.peak_bytes <= HIGH * m["hwm"], (est, m["hwm"])


def test_ten_million_states_are_refused_up_front_with_the_estimate():
    inst = _by_name("scale-10M")
    states, _, nnz, _ = inst.sizes()
    assert states > 10**7 and nnz > 10**9
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(MemoryLimitError) as info:
        benchmark.check_instance_memory(inst, 24 * 2**30)
    # nothing large was allocated on the way (the check builds only the ego grid)
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 200_000  # KiB
    err = info.value
    assert isinstance(err, SolverError) and isinstance(err, MemoryError)
    assert err.limit_bytes == 24 * 2**30 and err.estimate_bytes > err.limit_bytes
    msg = str(err)
    assert "'scale-10M'" in msg and "24.0 GiB" in msg and f"{err.estimate_bytes / 2**30:.1f} GiB" in msg
    assert f"{states:,} product states" in msg


def test_the_suite_records_a_refusal_and_the_cli_fails_on_it():
    res = benchmark.run_suite(names=("scale-10M",), memory_limit=24 * 2**30)
    (rec,) = res["results"]
    assert "refused" in rec and rec["memory_limit_mb"] == 24 * 1024 and rec["memory_estimate_mb"] > 24 * 1024
    assert "REFUSED" in benchmark.format_row(rec)
    from riskltl.cli import cli

    r = CliRunner().invoke(cli, ["bench", "--only", "scale-10M", "--memory-limit", "24"])
    assert r.exit_code == 1 and "scale-10M" in r.output and "24.0 GiB" in r.output


def test_a_limit_above_the_estimate_passes_and_a_smaller_one_refuses():
    inst = _by_name("scale-1k")
    est = inst.memory_estimate()
    assert benchmark.check_instance_memory(inst, est.peak_bytes * 1.01).peak_bytes == est.peak_bytes
    with pytest.raises(MemoryLimitError):
        benchmark.check_instance_memory(inst, est.peak_bytes * 0.99)


def test_estimate_grows_with_the_sizes_and_switches_to_wide_indices():
    a = estimate_memory(10**6, 9, 10**8)
    b = estimate_memory(2 * 10**6, 9, 2 * 10**8)
    assert 1.9 < b.peak_bytes / a.peak_bytes < 2.1
    # above 2^31 entries the column index is 8 bytes: more than proportional
    c = estimate_memory(3 * 10**7, 9, 3 * 10**9)
    assert c.product_bytes > 30 * a.product_bytes
