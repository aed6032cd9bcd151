"""Estimated chains: counts, the prior, convergence, ego regions and the riskltl-chain file."""

import json

import numpy as np
import pytest

from riskltl.errors import ModelError
from riskltl.mdp.conditioned import ConditionedChain
from riskltl.mdp.model import MarkovChain
from riskltl.vehicle.estimation import EstimatedChain, estimate_chain

TRUE = np.array([[0.7, 0.2, 0.1, 0.0],
                 [0.1, 0.6, 0.3, 0.0],
                 [0.0, 0.2, 0.5, 0.3],
                 [0.4, 0.0, 0.0, 0.6]])


def simulate(P, steps, rng, start=0):
    cum = np.cumsum(P, axis=1)
    out = np.empty(steps, dtype=np.int64)
    s = start
    u = rng.random(steps)
    for t in range(steps):
        out[t] = s
        s = min(int(np.searchsorted(cum[s], u[t], side="right")), len(P) - 1)
    return out


def test_estimate_converges_and_the_error_shrinks_with_length():
    rng = np.random.default_rng(0)
    trace = simulate(TRUE, 100_000, rng)
    errors = [np.abs(estimate_chain([trace[:n]], 4).transitions[0] - TRUE).max() for n in (1_000, 10_000, 100_000)]
    assert errors[-1] <= 0.02
    assert errors[0] > errors[1] > errors[2]
    est = estimate_chain([trace], 4)
    assert est.row_counts[0].sum() == trace.size - 1
    np.testing.assert_allclose(est.transitions[0].sum(axis=1), 1.0)


def test_formula_and_unvisited_rows_equal_the_uniform_prior():
    est = estimate_chain([[0, 1, 0, 1, 1], [2, 0]], num_states=4, alpha=0.5)
    c = est.counts[0]
    assert c.tolist() == [[0, 2, 0, 0], [1, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 0]]
    assert est.row_counts[0].tolist() == [2, 2, 1, 0]
    T = est.transitions[0]
    assert T[0].tolist() == pytest.approx([0.5 / 4, 2.5 / 4, 0.5 / 4, 0.5 / 4])   # (n_ij + α) / (n_i + α|S|)
    assert T[3].tolist() == pytest.approx([0.25] * 4)                             # never left: uniform
    assert est.thin_rows(2) == [("all", "2", 1), ("all", "3", 0)]
    assert isinstance(est.chain(), MarkovChain)


def test_region_conditioned_counts_and_chain():
    seqs = [[0, 1, 1, 0], [1, 0]]
    regs = [[0, 1, 1, 0], [1]]           # the region of each step's source (last entry unused / absent)
    est = estimate_chain(seqs, 2, regions=regs, region_names=["far", "near"], alpha=1.0)
    assert est.counts[0].tolist() == [[0, 1], [0, 0]]
    assert est.counts[1].tolist() == [[0, 0], [2, 1]]
    assert est.transitions[0][1].tolist() == [0.5, 0.5]  # unseen in 'far': uniform
    ch = est.chain(region_of_ego_state=[0, 1, 1])
    assert isinstance(ch, ConditionedChain) and ch.num_regions == 2
    with pytest.raises(ModelError, match="need region_of_ego_state"):
        est.chain()


def test_counts_round_trip_through_the_file(tmp_path):
    rng = np.random.default_rng(1)
    trace = simulate(TRUE, 500, rng)
    est = estimate_chain([trace], 4, regions=[rng.integers(0, 2, trace.size)], alpha=0.25,
                         states=["a", "b", "c", "d"], labels=[[], ["v_zone"], ["v_zone"], []], name="zone")
    p = tmp_path / "zone.chain.json"
    est.save(p)
    doc = json.loads(p.read_text())
    assert doc["format"] == "riskltl-chain" and doc["version"] == 1 and doc["alpha"] == 0.25
    back = EstimatedChain.load(p)
    np.testing.assert_array_equal(back.counts, est.counts)
    assert (back.states, back.labels, back.regions, back.alpha, back.name) == \
        (est.states, est.labels, est.regions, est.alpha, est.name)
    for a, b in zip(back.transitions, est.transitions):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("change, match", [
    ({"format": "other"}, "key 'format'"),
    ({"version": 2}, "key 'version'"),
    ({"counts": {"all": [[1, 2]]}}, "key 'counts.all' must be a 2 x 2"),
    ({"counts": {"x": [[1, 2], [3, 4]]}}, "key 'counts' must hold one matrix per region"),
    ({"alpha": 0}, "alpha must be a finite number > 0"),
    ({"counts": {"all": [[1, -2], [3, 4]]}}, "counts must be >= 0"),
])
def test_bad_files_name_the_file_and_key(tmp_path, change, match):
    doc = estimate_chain([[0, 1, 0]], 2).to_dict()
    doc.update(change)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(ModelError, match=match) as exc:
        EstimatedChain.load(p)
    assert str(p) in str(exc.value)
    with pytest.raises(ModelError, match="missing key 'alpha'"):
        EstimatedChain.from_json({k: v for k, v in estimate_chain([[0]], 1).to_dict().items() if k != "alpha"})
    with pytest.raises(ModelError, match="cannot read"):
        EstimatedChain.load(tmp_path / "nope.json")


def test_bad_sequences():
    with pytest.raises(ModelError, match=r"sequences\[1\]\[2\] = 5 is outside \[0, 2\]"):
        estimate_chain([[0, 1], [0, 1, 5]], 3)
    with pytest.raises(ModelError, match="regions\\[0\\] has 1 entries"):
        estimate_chain([[0, 1, 2]], 3, regions=[[0]])
    with pytest.raises(ModelError, match="integers"):
        estimate_chain([[0.5, 1]], 3)


@pytest.mark.parametrize("content, needle", [
    (b"\xff\xfe not text", "not UTF-8 text (byte 0): a calibration file must be UTF-8"),
    (b'{"format": ', "not valid JSON"),
    (b"[" * 100_000, "not a calibration file: JSON nested too deeply"),
])
def test_a_damaged_calibration_file_is_one_error_naming_it(tmp_path, content, needle):
    from riskltl.errors import ModelError
    from riskltl.vehicle.estimation import load_chains

    path = tmp_path / "cal.json"
    path.write_bytes(content)
    with pytest.raises(ModelError, match="cal.json") as err:
        load_chains(path)
    assert needle in str(err.value)
    with pytest.raises(ModelError, match="cannot read the calibration file"):
        load_chains(tmp_path / "missing.json")
