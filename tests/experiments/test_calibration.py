"""riskltl.experiments.calibration and `riskltl calibrate`: counted chains against independent counts and a
known chain (the estimate converges), the file round trip, bad inputs."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from riskltl.cli import cli
from riskltl.errors import ScenarioError
from riskltl.experiments.calibration import calibrate, parse_seeds
from riskltl.experiments.scenario import load_scenario
from riskltl.vehicle.conflict_zone import ConflictZone
from riskltl.vehicle.estimation import calibration_document, estimate_chain, load_chains


def _known_zone_chain() -> np.ndarray:
    """A 6-state zone chain (K = 3): arrivals count down, occupants clear or stop, the clear state waits."""
    return np.array([
        [0.80, 0.05, 0.05, 0.10, 0.00, 0.00],
        [0.05, 0.00, 0.00, 0.00, 0.85, 0.10],
        [0.05, 0.80, 0.00, 0.00, 0.15, 0.00],
        [0.05, 0.10, 0.80, 0.00, 0.05, 0.00],
        [0.40, 0.10, 0.00, 0.00, 0.40, 0.10],
        [0.05, 0.00, 0.00, 0.00, 0.25, 0.70],
    ])


def _trace(T: np.ndarray, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    cum = T.cumsum(axis=1)
    s = np.empty(n, dtype=np.int64)
    s[0] = 0
    u = rng.random(n)
    for t in range(1, n):
        s[t] = min(int(np.searchsorted(cum[s[t - 1]], u[t], side="right")), len(T) - 1)
    return s


def test_calibrated_zone_chain_equals_the_counts_and_converges_to_the_known_chain(tmp_path):
    T = _known_zone_chain()
    zone = ConflictZone("cross", [(0, 0), (4, 0), (4, 4), (0, 4)], n_arrival_bins=3)
    errors = []
    for n in (1_000, 100_000):
        seq = _trace(T, n, seed=n)
        est = estimate_chain([seq[: n // 2], seq[n // 2:]], 6, alpha=0.5, states=zone.state_names(), name="cross")
        path = tmp_path / f"cal{n}.json"
        path.write_text(json.dumps(calibration_document([est], scenario="synthetic", seeds=[1000, 1001])))
        calibrated = ConflictZone("cross", zone.polygon, n_arrival_bins=3, transitions=load_chains(path)["cross"])
        got = calibrated.chain_data().transitions.toarray()
        # against counts by a plain loop over the two episodes (the step across their join is not counted)
        counts = np.zeros((6, 6))
        for part in (seq[: n // 2], seq[n // 2:]):
            for a, b in zip(part[:-1], part[1:]):
                counts[a, b] += 1
        np.testing.assert_allclose(got, (counts + 0.5) / (counts.sum(axis=1, keepdims=True) + 3.0), rtol=1e-12)
        errors.append(float(np.abs(got - T).max()))
    assert errors[1] < 0.02 and errors[1] < errors[0] / 3


def test_parse_seeds():
    assert list(parse_seeds("1000-1003")) == [1000, 1001, 1002, 1003]
    assert list(parse_seeds("7")) == [7]
    for bad in ("5-3", "a-b", "-1", "1-2-3"):
        with pytest.raises(ScenarioError, match="expected A-B"):
            parse_seeds(bad)


def test_builtin_calibration_counts_what_the_closed_loop_perceived(tmp_path):
    # the pedestrian scenario in our own simulation: the file's counts must equal the transitions of the
    # pedestrian's perceived state in the traces of the same seeds, sampled every planning step at every
    # control-step offset (counted here independently from the trace columns)
    out = tmp_path / "ped.json"
    doc = calibrate("pedestrian", "builtin", [1000, 1001], out)
    built = load_scenario("pedestrian").build()
    from dataclasses import replace

    expected = np.zeros((4, 4), dtype=np.int64)
    names = list(built.users[0].chain_data().state_names)
    for seed in (1000, 1001):
        res = load_scenario("pedestrian").build().simulate(loop=replace(built.loop, seed=seed))
        col = [names.index(r["ped_state"]) for r in res.trace]
        for k in range(len(col) - 10):
            expected[col[k], col[k + 10]] += 1
    chains = load_chains(out)
    assert list(chains) == ["ped"] and chains["ped"].regions == ("all",)
    np.testing.assert_array_equal(chains["ped"].counts[0], expected)
    assert doc["seeds"] == [1000, 1001] and doc["sim"] == "builtin" and doc["chains"][0]["alpha"] == 0.5
    assert doc["chains"][0]["row_counts"]["all"] == expected.sum(axis=1).tolist()


def test_calibrate_command_and_its_errors(tmp_path):
    r = CliRunner().invoke(cli, ["calibrate", "pedestrian", "--sim", "builtin", "--seeds", "1000-1000",
                                 "--out", str(tmp_path / "c.json"), "--alpha", "0.25"])
    assert r.exit_code == 0, r.output
    assert "ped: 4 states, regions ['all']" in r.output
    assert load_chains(tmp_path / "c.json")["ped"].alpha == 0.25
    r = CliRunner().invoke(cli, ["calibrate", "pedestrian", "--sim", "builtin", "--seeds", "1000",
                                 "--out", str(tmp_path / "c.json"), "--alpha", "0"])
    assert r.exit_code != 0 and "--alpha must be > 0" in r.output
    r = CliRunner().invoke(cli, ["calibrate", "pedestrian", "--sim", "builtin", "--seeds", "1000",
                                 "--out", str(tmp_path / "c.json"), "--planner", "idm"])
    assert r.exit_code != 0 and "needs --sim highway" in r.output
    with pytest.raises(ScenarioError, match="no zone or pedestrian"):
        calibrate("construction", "builtin", [1000], tmp_path / "x.json")


def test_merge_adds_the_counts_of_an_earlier_file_and_hold_keeps_the_ego_standing(tmp_path):
    a, b, both = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "both.json"
    calibrate("pedestrian", "builtin", [1000], a)
    doc = calibrate("pedestrian", "builtin", [1001], b, merge=a)
    calibrate("pedestrian", "builtin", [1000, 1001], both)
    np.testing.assert_array_equal(load_chains(b)["ped"].counts, load_chains(both)["ped"].counts)
    assert doc["merged"][0]["seeds"] == [1000, 1000]
    # hold: every decision is `stay` (the pedestrian's chain is still recorded)
    from riskltl.experiments.calibration import _hold_solve, record_sequences

    res = load_scenario("pedestrian").build().simulate(solve_fn=_hold_solve)
    assert {r["move"] for r in res.trace if r.get("decision")} == {"stay"}
    rec = record_sequences("pedestrian", "builtin", 1000, planner="hold")
    assert len(rec["states"]["ped"][0]) > 10
    with pytest.raises(ScenarioError, match="planner must be one of"):
        record_sequences("pedestrian", "builtin", 1000, planner="idm")
