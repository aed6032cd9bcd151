"""`riskltl reproduce` and `riskltl run`: risk curves (measured, not looked at), the table with the
paper's values, failing parts reported while the rest run, and the CLI outputs."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import riskltl.experiments.reproduction as rp
from riskltl.cli import cli


def test_risk_curve_rises_for_gamma_05_and_stays_flatter_for_gamma_08():
    """Measure: relative rise (max R − R(0)) / max R and the fitted slope of R / max R up to the peak."""
    m = {}
    goal = {}
    for gamma, ov in rp.RISK_PROFILE_RUNS.items():
        _, _, res = rp.scenario_run(rp.RISK_PROFILE_SCENARIO, ov)
        m[gamma] = rp.rise(*rp.risk_curve(res))
        goal[gamma] = res.summary["goal"]["time_s"]
        assert res.summary["goal"]["reached"] and not res.summary["collisions"]["car"]["collided"]
    assert m[0.5]["relative_rise"] > 0.5 > m[0.8]["relative_rise"]
    assert m[0.5]["slope_per_s"] > 2 * m[0.8]["slope_per_s"]
    assert abs(goal[0.5] - goal[0.8]) <= 2.0  # the behaviour stays (nearly) the same


def test_rise_measure():
    t = np.arange(5.0)
    flat = rp.rise(t, np.array([1.0, 1.0, 1.0, 1.1, 0.2]))
    steep = rp.rise(t, np.array([0.1, 0.3, 0.6, 1.0, 0.2]))
    assert flat["relative_rise"] == pytest.approx(0.1 / 1.1) and steep["relative_rise"] == pytest.approx(0.9)
    assert steep["slope_per_s"] > flat["slope_per_s"] > 0 and steep["peak_time_s"] == 3.0


def test_reproduce_writes_the_table_beside_the_paper_and_the_risk_profile(tmp_path, monkeypatch):
    monkeypatch.setattr(rp, "TEXTBOOK_MAX_STATES", 1000)  # CI time: the textbook LP runs the construction only
    status = rp.reproduce(str(tmp_path), quick=True, only=["risk_profile", "table"], keep_cache=True, seeds=2)
    assert status["risk_profile"] == "ok" and status["table"] == "ok"
    index = (tmp_path / "index.md").read_text()
    assert "## Table" in index and "## Fig. risk_profile" in index and "(1440)" in index and "(0.8)" in index
    assert (tmp_path / "fig_risk_profile.png").stat().st_size > 10_000
    rows = list(csv.DictReader(open(tmp_path / "table.csv")))
    assert [r["scenario"] for r in rows] == ["pedestrian", "construction", "unprotected_turn"]
    assert [r["paper_states"] for r in rows] == ["1440", "720", "2880"]
    assert [r["paper_risk_max"] for r in rows] == ["0.8", "1.46", "1.51"]
    for r in rows:
        assert float(r["risk_max"]) >= float(r["risk_mean"]) > 0 and r["goal_reached"] == "True"
        assert float(r["risk_max"]) <= 2.0 + 1e-6  # within the hard threshold r_h
    assert [bool(r["textbook_lp_ms_median"]) for r in rows] == [False, True, False]
    assert 0 < float(rows[1]["textbook_risk_max"]) <= 2.0 + 0.1  # the same LP (its ties broken otherwise)
    assert json.loads((tmp_path / "status.json").read_text())["table"] == "ok"
    # the Table over seeds 0, 1: most likely and sampled actions, each measure from the runs' summaries
    seeded = list(csv.DictReader(open(tmp_path / "table_seeds.csv")))
    assert {(r["scenario"], r["decision_rule"]) for r in seeded} == {
        (n, d) for n in ("pedestrian", "construction", "unprotected_turn") for d in ("most-likely", "sample")}
    for r in seeded:
        if r["measure"] == "risk_max":
            runs = [rp.scenario_run(r["scenario"], rp.seed_overrides(k, r["decision_rule"]))[2] for k in (0, 1)]
            values = [res.summary["risk_max"] for res in runs]
            assert float(r["mean_or_count"]) == pytest.approx(np.mean(values))
            assert float(r["low"]) <= np.mean(values) <= float(r["high"])
            assert all(res.summary["num_product_states"] > 0 for res in runs)
        if r["measure"] == "goal":
            assert int(r["n"]) == 2 and 0 <= int(r["mean_or_count"]) <= 2
    assert "### The Table over seeds 0 … 1" in index or "### The Table over seeds 0 … 1" in (tmp_path / "index.md").read_text()


def test_reproduce_refuses_a_bad_number_of_seeds(tmp_path):
    result = CliRunner().invoke(cli, ["reproduce", "--out", str(tmp_path), "--seeds", "0"])
    assert result.exit_code == 2 and "--seeds" in result.output


def test_a_failing_part_is_reported_and_the_others_still_run(tmp_path, monkeypatch):
    def boom(out, quick):
        raise RuntimeError("no figure today")

    def fine(out, quick):
        (tmp_path / "fine.txt").write_text("ran")
        return ["## fine", ""]

    monkeypatch.setattr(rp, "PARTS", [("boom", boom), ("fine", fine)])
    status = rp.reproduce(str(tmp_path))
    assert status["boom"] == "failed: no figure today" and status["fine"] == "ok"
    index = (tmp_path / "index.md").read_text()
    assert "## boom: FAILED" in index and "RuntimeError: no figure today" in index and "## fine" in index
    assert (tmp_path / "fine.txt").read_text() == "ran"
    result = CliRunner().invoke(cli, ["reproduce", "--out", str(tmp_path / "cli")])
    assert result.exit_code == 1 and "1 part(s) failed: boom" in result.output


def test_reproduce_refuses_an_unknown_part(tmp_path):
    result = CliRunner().invoke(cli, ["reproduce", "--out", str(tmp_path), "--only", "fig9"])
    assert result.exit_code == 2 and "unknown part(s) 'fig9'; the parts are risk_lp, pedestrian" in result.output


def test_cli_run_writes_trace_summary_figure(tmp_path):
    out = tmp_path / "cons"
    result = CliRunner().invoke(cli, ["run", "construction", "--out", str(out), "--no-animation",
                                      "--set", "simulation.duration_s=20"])
    assert result.exit_code == 0, result.output
    assert "status: goal_reached" in result.output and "rule 'opposite lane': violated" in result.output
    for name in ("trace.csv", "timing.csv", "summary.json", "scenario.toml", "trajectory.png"):
        assert (out / name).stat().st_size > 0, name
    assert not (out / "animation.gif").exists()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["goal"]["reached"] and summary["num_product_states"] > 0
    assert "duration_s = 20" in (out / "scenario.toml").read_text()


def test_cli_run_reports_a_bad_override_with_file_and_key(tmp_path):
    path = Path(__file__).resolve().parents[2] / "scenarios" / "construction.toml"
    result = CliRunner().invoke(cli, ["run", str(path), "--out", str(tmp_path), "--set", "synthesis.gamma=fast"])
    assert result.exit_code == 2
    assert (f"riskltl: error: {path}: [synthesis.gamma] wrong type: expected a number, "
            "got string 'fast'") in result.output
