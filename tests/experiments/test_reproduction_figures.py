"""The figure outputs added to `riskltl reproduce`: the exact per-rule split of R in Fig. risk_profile,
the correlation of the occupation field with the driver risk field in Fig. risk_lp, and the
creep sensitivity of Fig. pedestrian."""

from __future__ import annotations

import csv

import numpy as np

import riskltl.experiments.reproduction as rp
from riskltl.experiments.figures.pedestrian_sensitivity import CREEPS, SENSITIVITY_THRESHOLDS, sensitivity_rows
from riskltl.experiments.figures.risk_profile import binding
from riskltl.experiments.risk_landscape import risk_landscape


def test_per_rule_risks_sum_to_the_total_R_at_every_decision():
    for gamma, ov in rp.RISK_PROFILE_RUNS.items():
        rr = rp.rule_risks(rp.RISK_PROFILE_SCENARIO, ov)
        t, R = rp.risk_curve(rp.scenario_run(rp.RISK_PROFILE_SCENARIO, ov)[2])
        assert np.array_equal(rr.times, t) and np.array_equal(rr.total, R)
        assert np.isfinite(rr.per_rule).all() and (rr.per_rule >= -1e-12).all()
        assert np.abs(rr.per_rule.sum(axis=1) - rr.total).max() <= 1e-9
        assert rr.names == ["red light", "non-drivable", "collision"]
    # γ = 0.8: R sits at r_s = 1 from the start; red light dominates at t = 0, collision grows
    rr = rp.rule_risks(rp.RISK_PROFILE_SCENARIO, rp.RISK_PROFILE_RUNS[0.8])
    assert (binding(rr.total, 1.0)[:5] == "at").all()
    assert rr.per_rule[0, 0] > rr.per_rule[0, 2] and rr.per_rule[:, 2].max() > 3 * rr.per_rule[0, 2]


def test_reproduce_writes_the_per_rule_split_of_the_risk_profile(tmp_path):
    status = rp.reproduce(str(tmp_path), quick=True, only=["risk_profile"], keep_cache=True, progress=False)
    assert status["risk_profile"] == "ok"
    rows = list(csv.DictReader(open(tmp_path / "risk_profile.csv")))
    assert {r["gamma"] for r in rows} == {"0.8", "0.5"}
    for r in rows:
        parts = float(r["R_red_light"]) + float(r["R_non-drivable"]) + float(r["R_collision"])
        assert abs(parts - float(r["R"])) <= 1e-9 and r["soft_threshold"] in ("at", "above", "")
    assert "R split by rule" in (tmp_path / "index.md").read_text()


def test_risk_lp_correlation_with_the_driver_risk_field_is_in_range_and_written(tmp_path):
    res = risk_landscape(nx=10, ny=7, thresholds=(0.3,))
    D = res.driver_field(0)
    assert D.shape == (10, 7) and (D >= 0).all() and D.max() > 0
    assert -1.0 <= res.correlation(0) <= 1.0
    status = rp.reproduce(str(tmp_path), quick=True, only=["risk_lp"], progress=False)
    assert status["risk_lp"] == "ok"
    rows = list(csv.DictReader(open(tmp_path / "risk_lp_correlation.csv")))
    assert len(rows) == 3
    for r in rows:
        assert -1.0 <= float(r["pearson_occupation_vs_driver_risk_field"]) <= 1.0
    assert "ρ (β vs driver risk field)" in (tmp_path / "index.md").read_text()


def test_pedestrian_creep_sensitivity_table_has_one_row_per_creep_and_threshold(tmp_path):
    rows = sensitivity_rows()
    assert [(r["creep"], r["r_th"]) for r in rows] == [(p, r) for p in CREEPS for r in SENSITIVITY_THRESHOLDS]
    by = {(r["creep"], r["r_th"]): r for r in rows}
    # without the creep every threshold stops at the same cell; with the file's creep they spread out
    no_creep = [by[(0.0, r)]["stop_clearance_m"] for r in SENSITIVITY_THRESHOLDS]
    assert max(no_creep) - min(no_creep) <= 0.05  # the same cell, up to the disturbance's few millimetres
    assert by[(0.2, 0.1)]["stop_clearance_m"] > by[(0.2, 1.0)]["stop_clearance_m"] > by[(0.2, 5.0)]["stop_clearance_m"]
    assert not any(r["collision"] for r in rows)
    # the file's own creep gives the runs of Fig. pedestrian
    for r in SENSITIVITY_THRESHOLDS:
        _, _, res = rp.scenario_run("pedestrian", (f"synthesis.r_th={r:g}",))
        assert by[(0.2, r)]["stop_clearance_m"] == rp.stop_clearance(res)
    status = rp.reproduce(str(tmp_path), quick=True, only=["pedestrian"], keep_cache=True, progress=False)
    assert status["pedestrian"] == "ok" and (tmp_path / "fig_pedestrian_sensitivity.png").stat().st_size > 10_000
    written = list(csv.DictReader(open(tmp_path / "pedestrian_sensitivity.csv")))
    assert [(float(r["creep"]), float(r["r_th"])) for r in written] == list(by)
    assert "### Sensitivity: stopping clearance" in (tmp_path / "index.md").read_text()
