"""The ``riskltl`` command line.

Every command reports bad input as one message on stderr and exits with status 2, never
with a traceback. ``riskltl COMMAND --help`` explains each command with an example.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
from typing import Any, Callable

import click

from riskltl.errors import RiskLTLError

__all__ = ["main", "cli"]


class _Group(click.Group):
    """Click's group whose every failure is one ``riskltl: error:`` line and exit status 2."""

    def main(self, *args: Any, **kwargs: Any) -> Any:  # type: ignore[override]
        standalone = kwargs.pop("standalone_mode", True)
        try:
            rv = super().main(*args, standalone_mode=False, **kwargs)
        except click.UsageError as exc:
            if exc.ctx is not None:
                click.echo(exc.ctx.get_usage(), err=True)
                click.echo(f"Try '{exc.ctx.command_path} --help' for help.", err=True)
            click.echo(f"riskltl: error: {exc.format_message()}", err=True)
            rv = 2
        except click.ClickException as exc:
            click.echo(f"riskltl: error: {exc.format_message()}", err=True)
            rv = exc.exit_code
        except click.Abort:
            click.echo("riskltl: interrupted", err=True)
            rv = 130
        if not standalone:
            return rv
        sys.exit(rv if isinstance(rv, int) else 0)

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except (RiskLTLError, ValueError, OSError) as exc:
            if isinstance(exc, click.ClickException):
                raise
            click.echo(f"riskltl: error: {exc}", err=True)
            ctx.exit(2)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(package_name="riskltl")
def cli() -> None:
    """Risk-aware driving policies from LTL traffic rules.

    Write a goal (co-safe LTL, e.g. "F t") and rules (safety LTL with a severity, e.g.
    "G(p -> !c)" costing 8), model the ego as an MDP and road users as Markov chains, and get
    the policy that maximises the discounted chance of reaching the goal while keeping the
    discounted, severity-weighted risk of breaking the rules under a threshold.

    \b
    Start here:
      riskltl dfa "G(a -> X b)"            the exact minimal DFA of a formula
      riskltl solve model.json --r-th 1    the LP of the paper on an explicit MDP
      riskltl riskfield --out out/         the paper's risk-field figure
      riskltl run construction             one scenario file in closed loop
      riskltl reproduce --out out/         the paper's figures and table
    """


@cli.command()
@click.argument("formula")
@click.option("--kind", type=click.Choice(["cosafe", "safety"]), default=None,
              help="Fragment to translate as; default: cosafe if syntactically co-safe, else safety.")
@click.option("--json", "as_json", is_flag=True, help="Print the DFA as JSON (format in docs/cli.md).")
@click.option("--draw", type=click.Path(dir_okay=False, writable=True), default=None,
              help="Also draw the DFA to FILE (.png or .svg).")
def dfa(formula: str, kind: str | None, as_json: bool, draw: str | None) -> None:
    """Translate FORMULA into its exact minimal DFA.

    The co-safe DFA enters its accepting sink exactly at the shortest good prefix; the safety
    DFA enters its violating sink exactly at the shortest bad prefix. Letter k has bit i set
    iff the i-th sorted atom is true.

    \b
    Example:
      riskltl dfa "F t" --json
      riskltl dfa "G(p -> !c)" --draw rule.png
    """
    from riskltl.logic.automaton import translate

    d = translate(formula, kind)  # type: ignore[arg-type]
    if draw:
        d.draw(draw)
    if as_json:
        click.echo(json.dumps(d.to_json()))
        return
    click.echo(f"{d.kind} DFA of {d.formula}: {d.num_states} states over atoms {list(d.aps)}")
    click.echo(f"initial: {d.initial}   final ({'accepting' if d.kind == 'cosafe' else 'violating'}): {sorted(d.final)}")
    if len(d.aps) <= 4:  # the successor on each letter 0 .. 2^atoms - 1
        for q in range(d.num_states):
            click.echo(f"  {q}: " + " ".join(str(int(x)) for x in d.delta[q]))
    else:  # the guard of each edge, "target [guard]", until 10 000 edges are listed
        listed = 0
        for q in range(d.num_states):
            if listed >= 10_000:
                click.echo(f"  ... {d.num_states - q} more states (--json lists them all)")
                break
            edges = d.edge_guards([q])
            listed += len(edges)
            click.echo(f"  {q}: " + "; ".join(f"{r} [{g}]" for (_, r), g in edges.items()))
    if draw:
        click.echo(f"drawn to {draw}")


@cli.command()
@click.argument("model", type=click.Path(dir_okay=False))
@click.option("--gamma", type=float, default=0.8, show_default=True, help="Discount factor γ in (0, 1).")
@click.option("--r-th", type=float, default=None, help="Risk threshold of the LP (eq. lp).")
@click.option("--r-soft", type=float, default=None, help="Soft threshold r_s of the improved LP.")
@click.option("--r-hard", type=float, default=None, help="Hard threshold r_h of the improved LP.")
@click.option("--K", "K", type=float, default=1.0, show_default=True, help="Weight of the slack ξ (improved LP).")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON (format in docs/cli.md).")
@click.option("--all-initial", is_flag=True,
              help="Solve from every state at once (exact fast path): the value/risk map, with timings.")
@click.option("--complete-to-sink", is_flag=True,
              help="Send the missing mass of rows that sum to less than 1 to an added zero-cost sink state "
                   "(the paper's code lets moves off the map vanish); says how many rows it completed.")
@click.option("--max-memory-gb", type=click.FloatRange(min=0, min_open=True), default=4.0, show_default=True,
              help="Refuse a model whose estimated memory exceeds this [GiB] before allocating it.")
@click.option("--method", type=click.Choice(["fast", "highs", "gurobi"]), default="fast", show_default=True,
              help="fast: the exact fast path (riskltl.mdp.solvers.fast); highs: the textbook LP in HiGHS (the "
                   "reference); gurobi: the textbook LP in Gurobi (the gurobi extra; free licence: 2000 variables).")
def solve(model: str, gamma: float, r_th: float | None, r_soft: float | None, r_hard: float | None,
          K: float, as_json: bool, all_initial: bool, complete_to_sink: bool, max_memory_gb: float,
          method: str) -> None:
    """Solve the risk LP on an explicit MDP MODEL (.json/.npz: docs/model-files.md; Storm .drn or PRISM .tra: docs/interchange.md).

    Give either --r-th (max V s.t. R <= r_th) or --r-soft and --r-hard
    (max V - K ξ s.t. R <= r_s + ξ <= r_h). An unreachable threshold is reported as status
    "infeasible" with the least achievable risk, not as an error.

    \b
    Example:
      riskltl solve model.json --gamma 0.8 --r-th 1 --json
      riskltl solve model.json --r-th 1 --method highs   # the textbook LP
    """
    from riskltl.mdp.interchange import read_any
    from riskltl.mdp.solvers.synthesis import solve as _solve

    if r_th is None and (r_soft is None or r_hard is None):
        raise click.UsageError("give --r-th, or both --r-soft and --r-hard")
    if r_th is not None and (r_soft is not None or r_hard is not None):
        raise click.UsageError("give either --r-th or --r-soft/--r-hard, not both")
    loaded = read_any(model, complete_to_sink=complete_to_sink, max_bytes=int(max_memory_gb * 2**30))
    prod = loaded.product
    if loaded.sink is not None:
        click.echo(f"completed {loaded.completed_rows} rows to the added sink state {loaded.sink}", err=True)
    if all_initial:
        from riskltl.mdp.solvers.fast import solve_all_initial

        kw = {"r_th": r_th} if r_th is not None else {"r_s": r_soft, "r_h": r_hard, "K": K}
        amap = solve_all_initial(prod, gamma=gamma, **kw)
        if as_json:
            click.echo(json.dumps(amap.to_json()))
            return
        click.echo(f"{prod.num_states} initial states: {int(amap.feasible.sum())} feasible; "
                   f"{1e3 * amap.total_s:.2f} ms in all, {1e6 * amap.per_state_s:.1f} us per state, "
                   f"{amap.vertices} vertices")
        click.echo("state  status      V             R             min R")
        for z in range(prod.num_states):
            click.echo(f"{z:<6} {amap.status[z]:<11} {amap.values[z]:<13.9g} {amap.risks[z]:<13.9g} {amap.min_risk[z]:.9g}")
        return
    if r_th is not None:
        res = _solve(prod, gamma=gamma, r_th=r_th, method=method)
    else:
        res = _solve(prod, gamma=gamma, r_s=r_soft, r_h=r_hard, K=K, method=method)
    if as_json:
        click.echo(json.dumps(res.to_json()))
        return
    click.echo(f"status: {res.status}")
    click.echo(f"V = {res.value:.9g}   R = {res.risk:.9g}   xi = {res.slack:.9g}   min R = {res.min_risk:.9g}")
    click.echo(f"{prod.num_states} states, {prod.num_actions} actions, solved in {res.solve_ms:.2f} ms")


def _export_source(source: str, overrides: tuple[str, ...]) -> tuple[Any, float, str, float | None]:
    """``(product, default γ, what it is, the scenario's r_th)`` of ``riskltl export SOURCE``."""
    from riskltl.mdp.interchange import MODEL_SUFFIXES, read_any

    ext = os.path.splitext(source)[1].lower()
    if ext in MODEL_SUFFIXES or (not ext and os.path.exists(source + ".tra")):
        if overrides:
            raise click.UsageError("--set overrides scenario keys; SOURCE is a model file")
        loaded = read_any(source)
        return loaded.product, getattr(loaded, "gamma", None) or 0.8, f"model file {source}", None
    from riskltl.experiments.scenario import bundled_scenarios, load_scenario

    if not os.path.exists(source) and source not in bundled_scenarios():
        raise click.UsageError(f"{source!r} is neither a model file ({', '.join(MODEL_SUFFIXES)}) nor a scenario "
                               f"file or bundled scenario ({', '.join(bundled_scenarios())})")
    sc = load_scenario(source, overrides)
    built = sc.build()
    return built.product(), float(built.synthesis.gamma), f"scenario {sc.name} ({sc.file})", built.synthesis.r_th


@cli.command("export")
@click.argument("source")
@click.option("--format", "fmt", type=click.Choice(["drn", "prism-explicit"]), required=True,
              help="drn: Storm's explicit DRN file; prism-explicit: PRISM's .tra/.sta/.lab/.srew files.")
@click.option("--gamma", type=float, default=None,
              help="Discount factor γ in (0, 1), encoded as stopping; default: the scenario's synthesis.gamma "
                   "(a model file: the γ it was exported with, else 0.8).")
@click.option("--no-discount", is_flag=True,
              help="Write the raw MDP (no stop state, rewards as they are) for your own discounting.")
@click.option("--out", required=True, type=click.Path(dir_okay=False),
              help="drn: the file (.drn); prism-explicit: the base name B (writes B.tra, B.sta, B.lab, B1.srew, B2.srew).")
@click.option("--set", "overrides", multiple=True, metavar="KEY.PATH=VALUE",
              help="Override a scenario key (repeatable), as for `riskltl run`.")
def export_model(source: str, fmt: str, gamma: float | None, no_discount: bool, out: str,
                 overrides: tuple[str, ...]) -> None:
    """Export a product MDP for Storm or PRISM (format and encoding in docs/interchange.md).

    SOURCE is a model file (.json, .npz, .drn, PRISM .tra) or a scenario (a .toml file or a
    bundled name: pedestrian, construction, unprotected_turn), whose product is built from its
    initial state. Labels: init, goal, stop, rule0, rule1, ... (states where that rule costs);
    state rewards goal (1 on the goal states) and risk (the cost). Discounting is encoded as a
    stop probability 1 - γ, so that Storm's total rewards [C] are riskltl's V and R.

    \b
    Example:
      riskltl export pedestrian --format drn --out out/pedestrian.drn
      storm --explicit-drn out/pedestrian.drn --prop 'multi(R{"goal"}max=? [C], R{"risk"}<=1 [C])'
      riskltl export model.json --format prism-explicit --gamma 0.9 --out out/model
    """
    from riskltl.mdp.interchange import check_gamma, export

    if no_discount and gamma is not None:
        raise click.UsageError("give --gamma or --no-discount, not both")
    if fmt == "drn" and not out.endswith(".drn"):
        raise click.UsageError(f"--out for --format drn must end in .drn (riskltl solve reads it by its suffix), got {out!r}")
    if fmt == "prism-explicit" and os.path.splitext(out)[1] not in ("", ".tra"):
        raise click.UsageError(f"--out for --format prism-explicit is a base name B or B.tra, got {out!r}")
    prod, default_gamma, what, r_th = _export_source(source, overrides)
    g = None if no_discount else check_gamma(default_gamma if gamma is None else gamma)
    folder = os.path.dirname(out)
    if folder:
        os.makedirs(folder, exist_ok=True)
    files = export(prod, out, fmt, g)
    enc = "raw MDP (no discount)" if g is None else f"gamma {g:g} encoded as stopping (+1 stop state)"
    click.echo(f"exported {what}: {prod.num_states} product states, {prod.num_actions} actions, "
               f"{len(prod.rules)} rules; {enc}")
    for f in files:
        click.echo(f"wrote {f}")
    if g is not None:
        lp = f'multi(R{{"goal"}}max=? [C], R{{"risk"}}<={r_th if r_th is not None else 1:g} [C])'
        cmd = (f"storm --explicit-drn {files[0]}" if fmt == "drn"
               else f"prism -importmodel {os.path.splitext(files[0])[0]}.tra,sta,lab,srew")
        click.echo(f"check the LP: {cmd} {'--prop' if fmt == 'drn' else '-pf'} '{lp}'")


@cli.command()
@click.option("--out", type=click.Path(file_okay=False), default="out/riskfield", show_default=True,
              help="Folder for the figure and the numbers.")
@click.option("--r-th", "thresholds", type=float, multiple=True, help="Threshold(s); default 0.05, 0.3, 1.5.")
@click.option("--gamma", type=float, default=0.9, show_default=True)
def riskfield(out: str, thresholds: tuple[float, ...], gamma: float) -> None:
    """Draw the paper's Fig. risk_lp: occupation measures as a risk field on a grid.

    A reach-avoid problem (one obstacle, one target) solved by the LP for several r_th; the
    discounted occupation measures are drawn as a 3-D surface over the map with the most
    likely path. Writes riskfield.png and riskfield.json to --out.
    """
    from riskltl.experiments.risk_landscape import risk_landscape

    os.makedirs(out, exist_ok=True)
    res = risk_landscape(thresholds=thresholds or (0.05, 0.3, 1.5), gamma=gamma)
    png = os.path.join(out, "riskfield.png")
    res.plot(png)
    summary = [{"r_th": r, "status": s.status, "value": s.value, "risk": s.risk, "solve_ms": s.solve_ms}
               for r, s in zip(res.thresholds, res.solutions)]
    with open(os.path.join(out, "riskfield.json"), "w") as f:
        json.dump({"states": res.product.num_states, "solutions": summary}, f, indent=2)
    for s in summary:
        click.echo(f"r_th={s['r_th']:<6g} {s['status']:<10} V={s['value']:.4f} R={s['risk']:.4f} ({s['solve_ms']:.1f} ms)")
    click.echo(f"wrote {png}")


@cli.command()
@click.argument("scenario")
@click.option("--out", type=click.Path(file_okay=False), default=None,
              help="Folder for trace, summary, figure and animation (default out/<scenario name>).")
@click.option("--set", "overrides", multiple=True, metavar="KEY.PATH=VALUE",
              help="Override a scenario key (a TOML value; repeatable), e.g. --set synthesis.r_th=5.")
@click.option("--no-animation", is_flag=True, help="Skip the animated GIF (the slowest output).")
def run(scenario: str, out: str | None, overrides: tuple[str, ...], no_animation: bool) -> None:
    """Simulate one SCENARIO file (TOML; keys in docs/scenarios.md) in closed loop.

    SCENARIO is a path, or the name of a bundled scenario (pedestrian, construction,
    unprotected_turn). Writes OUT/trace.csv, timing.csv, summary.json, scenario.toml (the
    effective scenario, overrides applied), trajectory.png and animation.gif.

    \b
    Example:
      riskltl run scenarios/pedestrian.toml --set synthesis.r_th=5 --out out/ped5
      riskltl run construction --no-animation
    """
    from pathlib import Path

    from riskltl.experiments.scenario import load_scenario

    sc = load_scenario(scenario, overrides)
    folder = Path(out) if out is not None else Path("out") / sc.name
    click.echo(f"running {sc.name} ({sc.file}) for up to {sc.spec.simulation.duration_s:g} s ...")
    res = sc.run(folder, animate=not no_animation)
    s = res.summary
    goal = s["goal"]
    click.echo(f"status: {res.status}; goal {'reached at %.1f s' % goal['time_s'] if goal['reached'] else 'not reached'}")
    for r in s["rules"]:
        click.echo(f"  rule {r['name']!r}: " + (f"violated for {r['violation_time_s']:.1f} s" if r["violated"] else "kept"))
    for name, c in s["collisions"].items():
        if c["collided"]:
            click.echo(f"  collision with {name!r} at {c['first_s']:.1f} s")
    rm = s.get("risk_max")
    click.echo(f"  risk max {rm if rm is None else round(rm, 3)}, mean "
               f"{s['risk_mean'] if s.get('risk_mean') is None else round(s['risk_mean'], 3)}; "
               f"{s.get('num_product_states')} product states; LP median {s.get('lp_ms_median') or 0:.2f} ms")
    click.echo(f"wrote {folder}")


@cli.command()
@click.option("--out", type=click.Path(file_okay=False), default="out", show_default=True)
@click.option("--quick", is_flag=True, help="Smaller runs (under 3 minutes; the full run takes under 15).")
@click.option("--only", "only", multiple=True, metavar="PART",
              help="Run only these parts (repeatable): risk_lp, pedestrian, construction, intersection, "
                   "risk_profile, table.")
@click.option("--no-progress", is_flag=True,
              help="No progress display (on a terminal: a row per part; elsewhere a line per finished part).")
@click.option("--seeds", type=click.IntRange(min=1), default=3, show_default=True, metavar="N",
              help="The Table over seeds 0 … N-1: mean ± 95 % interval, most likely and sampled actions.")
def reproduce(out: str, quick: bool, only: tuple[str, ...], no_progress: bool, seeds: int) -> None:
    """Regenerate the paper's figures and table into --out (index page: OUT/index.md).

    Parts: Fig. risk_lp, Fig. pedestrian (stopping points for r_th = 0.1, 1, 5, 10), Fig.
    construction (the minimal-violation trajectory), Fig. intersection (snapshots of the turn),
    Fig. risk_profile (risk curves for γ = 0.5 and 0.8) and the Table (max / mean risk, state
    numbers, LP times) beside the paper's values. A failing part is reported; the rest still run.
    The scenarios are the bundled files (riskltl/data/*.toml, the same as scenarios/).

    \b
    Example:
      riskltl reproduce --out out --quick
    """
    from riskltl.experiments.reproduction import reproduce as _reproduce

    status = _reproduce(out, quick=quick, only=only or None, progress=not no_progress, seeds=seeds)
    failed = [k for k, v in status.items() if not k.endswith(" seconds") and v != "ok"]
    if failed:
        raise click.ClickException(f"{len(failed)} part(s) failed: {', '.join(failed)} (see {out}/index.md)")


@cli.command()
@click.option("--json", "as_json", is_flag=True, help="Print the measurements as JSON.")
@click.option("--max-states", type=int, default=None, metavar="N",
              help="Only instances of at most N product states (the suite goes up to 10^6).")
@click.option("--out", type=click.Path(dir_okay=False, writable=True), default=None,
              help="Also write the JSON record to FILE.")
@click.option("--only", "only", multiple=True, metavar="NAME",
              help="Run only this instance or family (paper, scale, strip; repeatable).")
@click.option("--highs-budget", type=float, default=60.0, show_default=True,
              help="Seconds the textbook HiGHS LP may take per instance (larger ones of the family are skipped).")
@click.option("--storm-budget", type=float, default=60.0, show_default=True,
              help="Seconds Storm may take per instance, DRN write and parse included (larger ones are skipped).")
@click.option("--instance-budget", type=float, default=600.0, show_default=True,
              help="Seconds the fast path's measurements may take per instance.")
@click.option("--no-baselines", is_flag=True, help="Skip the textbook LP and Storm.")
@click.option("--repeat", type=int, default=3, show_default=True, help="Cold solves per instance (median).")
@click.option("--replans", type=int, default=100, show_default=True,
              help="Replans along the closed loop per instance (3 above 2*10^5 states).")
@click.option("--memory-limit", type=click.FloatRange(min=0, min_open=True), default=None, metavar="GIB",
              help="Refuse, before building it, an instance whose estimated peak memory exceeds GIB GiB "
                   "(default: the memory available when it is reached).")
def bench(as_json: bool, max_states: int | None, out: str | None, only: tuple[str, ...], highs_budget: float,
          storm_budget: float, instance_budget: float, no_baselines: bool, repeat: int, replans: int,
          memory_limit: float | None) -> None:
    """Time the exact fast path (method="fast") against the textbook LP and Storm.

    Instances: the paper's sizes (grid x traffic light x automata, about 720 / 1440 / 2880
    product states), a scaling family with an oncoming vehicle (10^3 to 10^7 states) and a
    long-horizon strip (40 x H grid x light, gamma 0.99, 10^4 to 10^6 states). Each instance
    runs in its own process (peak RSS per instance); see docs/performance.md. An instance whose
    estimated memory exceeds --memory-limit (scale-10M needs about 42 GiB) is refused up front,
    with its estimate; if every selected instance is refused, the command fails.

    \b
    Example:
      riskltl bench --max-states 3000
      riskltl bench --only paper-2880 --only strip --storm-budget 900
      riskltl bench --json --out bench.json
    """
    from riskltl.experiments.benchmark import format_table, run_suite

    res = run_suite(max_states=max_states, highs_budget_s=highs_budget, storm_budget_s=storm_budget,
                    instance_budget_s=instance_budget, storm=not no_baselines,
                    highs=not no_baselines, repeat=repeat, replans=replans, names=only,
                    progress=None if as_json else (lambda line: click.echo(line, err=True)),
                    memory_limit=None if memory_limit is None else memory_limit * 2**30)
    refused = [r["refused"] for r in res["results"] if "refused" in r]
    if refused and len(refused) == len(res["results"]):
        raise click.ClickException("; ".join(refused))
    if out:
        with open(out, "w", encoding="utf-8") as f:
            json.dump(res, f, indent=1)
    click.echo(json.dumps(res) if as_json else format_table(res))


@cli.command()
@click.argument("scenarios", nargs=-1, required=True)
@click.option("--sim", type=click.Choice(["highway", "builtin", "sumo"]), default="highway", show_default=True,
              help="highway: highway-env holds the truth (extra riskltl[highway]); builtin: our own simulation; "
                   "sumo: SUMO holds the truth (extra riskltl[sumo]).")
@click.option("--seeds", type=int, default=100, show_default=True, help="Episodes per scenario and planner.")
@click.option("--first-seed", type=int, default=0, show_default=True, help="Seeds run from here on.")
@click.option("--jobs", type=int, default=1, show_default=True,
              help="Worker processes (of the local pool, or of --scheduler local).")
@click.option("--scheduler", metavar="ADDRESS", default=None,
              help="Run the episodes on a dask.distributed cluster (extra riskltl[cluster]): the scheduler's "
                   "address (tcp://host:8786), or 'local' for a LocalCluster of --jobs worker processes. "
                   "Same records as the local pool.")
@click.option("--planner", "planners", multiple=True, type=click.Choice(["riskltl", "classic", "idm", "sumo"]),
              help="Planners to compare (repeatable); default riskltl, classic and, in highway-env, idm.")
@click.option("--classic-p-max", type=float, default=0.05, show_default=True,
              help="The classic planner's bound on the probability of violating a rule.")
@click.option("--render-seed", type=int, default=None, metavar="SEED",
              help="Also keep rendered frames (a strip and a GIF) of this seed's episodes.")
@click.option("--set", "overrides", multiple=True, metavar="KEY.PATH=VALUE",
              help="Override a scenario key in every episode (repeatable), as for `riskltl run`.")
@click.option("--out", type=click.Path(file_okay=False), default="out/evaluate", show_default=True)
@click.option("--append", is_flag=True,
              help="Keep the episodes already in OUT/records.jsonl and run only those not recorded yet "
                   "(resumes an interrupted evaluation; adds planners, seeds or scenarios); old and new "
                   "are reported together.")
@click.option("--overwrite", is_flag=True,
              help="Start anew although OUT/records.jsonl holds episodes: the old file is moved aside to "
                   "OUT/records.replaced-<time>.jsonl (never deleted).")
@click.option("--no-progress", is_flag=True, help="No progress bar.")
def evaluate(scenarios: tuple[str, ...], sim: str, seeds: int, first_seed: int, jobs: int, scheduler: str | None,
             planners: tuple[str, ...], classic_p_max: float, render_seed: int | None, overrides: tuple[str, ...],
             out: str, append: bool, overwrite: bool, no_progress: bool) -> None:
    """Run SCENARIOS for many seeds and planners; rates and means with 95% confidence intervals.

    SCENARIOS are bundled names (riskltl/data: highway_turn, highway_pedestrian,
    highway_construction, pedestrian, ...) or files. Per scenario and planner: success rate
    (goal without collision), collision rate, each rule's violation rate and duration, time
    to goal, smallest gap to each kind of road user. Writes OUT/report.md (tables and
    figures), OUT/summary.json and OUT/records.jsonl (one line per episode, appended as they
    finish: an interrupted run keeps what it has).

    An episode is named by (scenario, sim, planner, seed). If OUT/records.jsonl already holds
    episodes, give --append (keep them; run only the episodes not recorded yet, e.g. to resume
    an interrupted run with the same command) or --overwrite (move the old file aside);
    without either the command refuses. --append refuses to mix in episodes run with other
    --set overrides, another --classic-p-max or a changed scenario file.

    Planners: riskltl (the risk-aware LP), classic (max. probability of reaching the goal
    subject to P(violating a rule) <= --classic-p-max, undiscounted, no severities), idm
    (highway-env's own IDM ego; highway only).

    \b
    Examples:
      riskltl evaluate highway_turn --seeds 20 --jobs 2
      riskltl evaluate highway_pedestrian highway_construction --seeds 100 --jobs 2 --render-seed 0
      riskltl evaluate pedestrian --sim builtin --seeds 50
      riskltl evaluate pedestrian --sim builtin --seeds 50 --append   # resume after Ctrl-C
      riskltl evaluate highway_turn --seeds 1000 --scheduler tcp://10.0.0.5:8786
    """
    from riskltl.experiments.episode import (compare_section, episode_tasks, evaluation_settings,
                                             resolve_scenario, run_episode)
    from riskltl.experiments.evaluation import evaluate as _evaluate
    from riskltl.experiments.evaluation.storage import write_atomic

    if seeds < 1:
        raise click.UsageError(f"--seeds must be >= 1, got {seeds}")
    if first_seed < 0:
        raise click.UsageError(f"--first-seed must be >= 0, got {first_seed}")
    if jobs < 1:
        raise click.UsageError(f"--jobs must be >= 1, got {jobs}")
    if scheduler is not None and not scheduler.strip():
        raise click.UsageError("--scheduler needs an address (tcp://host:8786) or 'local'")
    if not 0.0 <= classic_p_max <= 1.0:
        raise click.UsageError(f"--classic-p-max must lie in [0, 1], got {classic_p_max}")
    if append and overwrite:
        raise click.UsageError("give --append (keep the recorded episodes) or --overwrite (start anew), not both")
    chosen = list(planners) or (["riskltl", "classic", "idm"] if sim == "highway" else ["riskltl", "classic"])
    if "idm" in chosen and sim != "highway":
        raise click.UsageError("--planner idm is highway-env's own ego: it needs --sim highway")
    if "sumo" in chosen and sim != "sumo":
        raise click.UsageError("--planner sumo is SUMO's own ego driver: it needs --sim sumo")
    if sim == "sumo":
        from riskltl.worlds.sumo import require_sumo

        require_sumo()
    if sim == "highway":
        from riskltl.worlds.highway import require_highway

        require_highway()
    from riskltl.experiments.scenario import Scenario

    for name in scenarios:  # fail early, before any worker starts
        sc = Scenario.load(resolve_scenario(name), overrides=overrides)
        if sim == "highway" and sc.spec.highway is None:
            raise click.UsageError(f"scenario {name!r} has no [highway] table, so it cannot run in highway-env; "
                                   "the bundled highway scenarios are highway_turn, highway_pedestrian and "
                                   "highway_construction")
        if sim == "sumo" and sc.spec.sumo is None:
            raise click.UsageError(f"scenario {name!r} has no [sumo] table, so it cannot run in SUMO; the bundled "
                                   "SUMO scenarios are sumo_pedestrian and sumo_turn")
    tasks = episode_tasks(scenarios, sim, chosen, range(first_seed, first_seed + seeds), classic_p_max,
                          overrides, render_seed, out)

    def title(records: list[dict]) -> str:
        sims = ", ".join(sorted({str(r["sim"]) for r in records})) or sim
        return f"riskltl evaluate ({sims}): {', '.join(dict.fromkeys(str(r['scenario']) for r in records))}"

    backend: Any = None
    if scheduler is not None:  # connect (or start the local cluster) before any file is touched
        from riskltl.experiments.evaluation.dask_runner import DaskBackend

        backend = DaskBackend(scheduler, jobs=jobs).open()
    try:
        with backend or contextlib.nullcontext():  # closes the client (and local cluster) however it ends
            res = _evaluate(tasks, run_episode, out, jobs=jobs, progress=not no_progress, title=title,
                            existing="append" if append else "overwrite" if overwrite else "refuse",
                            settings=evaluation_settings(scenarios, chosen, classic_p_max, overrides),
                            announce=lambda line: click.echo(line, err=True), backend=backend)
    except KeyboardInterrupt:
        click.echo(f"riskltl: interrupted; the finished episodes are in {os.path.join(out, 'records.jsonl')}: "
                   "the same command with --append runs only the missing ones", err=True)
        click.get_current_context().exit(130)
    report = res.paths.get("report")
    if render_seed is not None and report is not None:  # one picture per scenario: how the planners drove that seed
        lines = compare_section(out, [str(r["scenario"]) for r in res.records], render_seed, sim)
        if lines:
            write_atomic(report, report.read_text(encoding="utf-8") + "\n".join(lines))
    new_errors = sum(1 for r in res.new_records if r.get("status") == "error")
    click.echo(f"{res.n_new} episodes, {new_errors} errors"
               f"{f' (+{res.n_earlier} kept)' if res.n_earlier else ''}; report: {report}")
    for g in res.summary["groups"]:
        sr, cr = g["success"], g["collision"]

        def pct(r: dict) -> str:
            return "-" if r["rate"] is None else f"{100 * r['rate']:.0f}% [{100 * r['ci'][0]:.0f}, {100 * r['ci'][1]:.0f}]"

        click.echo(f"  {g['scenario']:<22} {g['planner']:<8} success {pct(sr):<16} collision {pct(cr)}")
    if res.n_error:
        raise click.ClickException(f"{res.n_error} episode(s) of the report failed ({new_errors} in this run); "
                                   f"their errors are in {report}")


@cli.command()
@click.argument("scenario")
@click.option("--sim", type=click.Choice(["highway", "builtin"]), default="highway", show_default=True,
              help="highway: highway-env holds the truth (extra riskltl[highway]); builtin: our own simulation.")
@click.option("--seeds", "seeds_text", required=True, metavar="A-B",
              help="Calibration seeds, inclusive (keep them apart from the evaluation seeds 0-99, e.g. 1000-1049).")
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="The calibration file written (JSON).")
@click.option("--planner", type=click.Choice(["riskltl", "idm", "hold"]), default="riskltl", show_default=True,
              help="Who drives the ego in the calibration episodes: the risk-aware planner, highway-env's IDM "
                   "(highway only), or nobody (hold: the ego stands where the scenario starts it).")
@click.option("--merge", type=click.Path(dir_okay=False, exists=True), default=None,
              help="Add the counts of an earlier calibration file (same chains, states and regions).")
@click.option("--prior", is_flag=True,
              help="Drive with the zones' structural priors (a scenario whose calibration file is not there yet).")
@click.option("--alpha", type=float, default=0.5, show_default=True,
              help="Dirichlet prior per transition (> 0) of the estimate: T = (n + alpha) / (n_row + alpha |S|).")
@click.option("--jobs", type=int, default=1, show_default=True, help="Worker processes.")
@click.option("--set", "overrides", multiple=True, metavar="KEY.PATH=VALUE",
              help="Override a scenario key in every episode (repeatable), as for `riskltl run`.")
def calibrate(scenario: str, sim: str, seeds_text: str, out: str, planner: str, merge: str | None, prior: bool,
              alpha: float, jobs: int, overrides: tuple[str, ...]) -> None:
    """Count the chains of SCENARIO's conflict zones and pedestrians on calibration episodes.

    Drives one closed-loop episode per seed, records every zone's and pedestrian's perceived
    chain state (and the ego's region, for zones with ego_regions) and writes OUT, a
    riskltl-calibration file: per chain the transition counts, the per-row counts and the
    prior alpha. A zone reads it with `chain = "<file>"` (docs/road_users.md).

    \b
    Examples (the bundled highway_turn calibration, docs/road_users.md):
      riskltl calibrate highway_turn --seeds 1000-1029 --planner hold --prior \
          --set "ego.start=[2.0, -16.0, 1.5707963, 0.0]" --out out/hold.json
      riskltl calibrate highway_turn --seeds 1030-1049 --planner idm --prior \
          --merge out/hold.json --out out/turn_calibration.json
    """
    from riskltl.experiments.calibration import calibrate as _calibrate
    from riskltl.experiments.calibration import parse_seeds

    if jobs < 1:
        raise click.UsageError(f"--jobs must be >= 1, got {jobs}")
    if not alpha > 0:
        raise click.UsageError(f"--alpha must be > 0, got {alpha}")
    if planner == "idm" and sim != "highway":
        raise click.UsageError("--planner idm is highway-env's own ego: it needs --sim highway")
    seeds = parse_seeds(seeds_text)
    if sim == "highway":
        from riskltl.worlds.highway import require_highway

        require_highway()
    res = _calibrate(scenario, sim, seeds, out, planner=planner, overrides=overrides, prior=prior, alpha=alpha,
                     jobs=jobs, merge=merge, progress=lambda line: click.echo(line, err=True))
    for c in res["chains"]:
        thin = sum(1 for counts in c["row_counts"].values() for n in counts if n < 10)
        click.echo(f"  {c['name']}: {len(c['states'])} states, regions {c['regions']}, "
                   f"{sum(sum(v) for v in c['row_counts'].values())} transitions, {thin} rows seen < 10 times")
    click.echo(f"wrote {out}")


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``riskltl`` script."""
    cli.main(args=argv, prog_name="riskltl")


if __name__ == "__main__":  # pragma: no cover
    main()
