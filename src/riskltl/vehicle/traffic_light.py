"""The fixed-time traffic light: a deterministic cycle for simulation, a chain for planning.

This module owns :class:`TrafficLight`. The simulation is a deterministic cycle with a phase
offset. Its planning chain is memoryless (``model="memoryless"``, the default and the paper's:
states ``green, [yellow,] red``, switching probability out of a phase of duration ``d`` is
``min(1, step_s / d)``), the light's phase clock (``model="phase-clock"``: one state per
planning step of the cycle, deterministic successor, for a light whose program is known;
optionally with margins at both ends of the green, ``green_margin_s``) or phase bins
(``model="phase-bins"``). Label ``g`` while green.

Examples
--------
>>> import numpy as np
>>> light = TrafficLight("light", green_s=4.0, red_s=6.0, step_s=1.0)
>>> data = light.chain_data()
>>> data.state_names, [sorted(l) for l in data.labels]
(('green', 'red'), [['g'], []])
>>> data.transitions.toarray().round(3).tolist()
[[0.75, 0.25], [0.167, 0.833]]
>>> rng = np.random.default_rng(0)
>>> states = []
>>> for _ in range(10):
...     states.append(light.perceive())
...     light.step(rng, 1.0)
>>> states
[0, 0, 0, 0, 1, 1, 1, 1, 1, 1]
"""

from __future__ import annotations

import math
from typing import Any

from riskltl.errors import ModelError
from riskltl.vehicle.road_user import ChainData, RoadUser, _chain, _positive, _probability
from riskltl.vehicle.semantic_map import _check_atom

__all__ = ["TrafficLight"]


class TrafficLight(RoadUser):
    """A traffic light: green/(yellow)/red.

    Parameters
    ----------
    name
        Name of the light.
    green_s, red_s
        Phase durations [s] of the simulated cycle.
    yellow_s
        Yellow duration [s]; 0 (default) = no yellow state.
    offset_s
        Phase offset [s]: at simulation time ``t`` the cycle is at ``(t + offset_s) mod
        cycle``, the cycle starting with green.
    step_s
        Planning step [s].
    p_green_to_next, p_yellow_to_red, p_red_to_green
        Switching probabilities per planning step; default ``min(1, step_s / duration)``.
    green_label
        Atom true while green (default ``g``).
    position_xy
        Where the light stands [m] (drawing only).
    model
        The planning chain: ``"memoryless"`` (default; two or three phase states, geometric
        sojourns, for a light of unknown timing) or ``"phase-clock"`` (the cycle's clock: state
        ``k`` covers cycle time ``[k·step_s, (k+1)·step_s)``, successor ``k+1 mod N``; the
        durations and the offset must then be whole multiples of ``step_s``, so that every
        state has one phase and the label is exact at every control step) or ``"phase-bins"``
        (each phase cut into ``ceil(duration / bin_s)`` bins of equal length, a bin left with
        probability ``min(1, step_s / bin length)`` per step: the planner knows how far the phase
        has run, to a bin, at the cost of a few chain states; with ``bin_s >= `` every duration it
        is the memoryless chain, with ``bin_s = step_s`` on a cycle of whole steps the phase clock).
    bin_s
        Bin length [s] of the ``"phase-bins"`` model (required there, refused otherwise).
    green_margin_s
        ``"phase-clock"`` only: the chain's first and last ``green_margin_s`` [s] of green (a
        whole number of planning steps each) do not carry ``green_label``. A plan moves from cell
        to cell at the planning steps, but the car crosses a cell border during the step: with
        the margin it enters what the rules guard while not green no earlier than a step after
        the green began, and has left it a step before the green ends. The simulated light is
        unchanged. Default 0.

    Examples
    --------
    >>> TrafficLight("l", 5, 5, yellow_s=2, offset_s=6).perceive()
    1
    >>> clock = TrafficLight("l", green_s=2, red_s=3, step_s=1, offset_s=1, model="phase-clock")
    >>> clock.chain_data().state_names, clock.perceive()
    (('green_0', 'green_1', 'red_0', 'red_1', 'red_2'), 1)
    >>> clock.chain_data().transitions.toarray()[1].tolist()
    [0.0, 0.0, 1.0, 0.0, 0.0]
    >>> early = TrafficLight("l", green_s=4, red_s=2, step_s=1, model="phase-clock", green_margin_s=1)
    >>> [sorted(x) for x in early.chain_data().labels], early.phase(3.5)
    ([[], ['g'], ['g'], [], [], []], 'green')
    >>> bins = TrafficLight("l", green_s=30, red_s=14, bin_s=10, model="phase-bins", offset_s=25)
    >>> bins.chain_data().state_names, bins.perceive()
    (('green_0', 'green_1', 'green_2', 'red_0', 'red_1'), 2)
    """

    MODELS = ("memoryless", "phase-clock", "phase-bins")

    def __init__(
        self,
        name: str,
        green_s: float = 10.0,
        red_s: float = 10.0,
        yellow_s: float = 0.0,
        offset_s: float = 0.0,
        step_s: float = 1.0,
        p_green_to_next: float | None = None,
        p_yellow_to_red: float | None = None,
        p_red_to_green: float | None = None,
        green_label: str = "g",
        position_xy: tuple[float, float] | None = None,
        model: str = "memoryless",
        bin_s: float | None = None,
        green_margin_s: float = 0.0,
    ) -> None:
        super().__init__(name, step_s)
        w = self._what()
        if model not in self.MODELS:
            raise ModelError(f"{w}: model must be one of {', '.join(self.MODELS)}, got {model!r}")
        self.model = model
        if (bin_s is None) != (model != "phase-bins"):
            raise ModelError(f"{w}: bin_s is required by model='phase-bins' and applies to it only; "
                             f"got model={model!r}, bin_s={bin_s!r}")
        self.bin_s = None if bin_s is None else _positive(f"{w}: bin_s", bin_s)
        self.green_s = _positive(f"{w}: green_s", green_s)
        self.red_s = _positive(f"{w}: red_s", red_s)
        try:
            self.yellow_s = float(yellow_s)
            self.offset_s = float(offset_s)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"{w}: yellow_s and offset_s must be numbers, got {yellow_s!r} and {offset_s!r}") from exc
        if not math.isfinite(self.yellow_s) or self.yellow_s < 0:
            raise ModelError(f"{w}: yellow_s must be a finite number >= 0, got {yellow_s!r}")
        if not math.isfinite(self.offset_s):
            raise ModelError(f"{w}: offset_s must be finite, got {offset_s!r}")
        self.green_label = _check_atom(w, green_label)
        self.position_xy = None if position_xy is None else (float(position_xy[0]), float(position_xy[1]))

        def default(p: float | None, duration: float, what: str) -> float:
            return min(1.0, self.step_s / duration) if p is None else _probability(f"{w}: {what}", p)

        self.p_green_to_next = default(p_green_to_next, self.green_s, "p_green_to_next")
        self.p_red_to_green = default(p_red_to_green, self.red_s, "p_red_to_green")
        self.p_yellow_to_red = (
            default(p_yellow_to_red, self.yellow_s, "p_yellow_to_red") if self.has_yellow else 1.0
        )
        if model in ("phase-clock", "phase-bins"):
            self._check_clock(p_green_to_next, p_yellow_to_red, p_red_to_green)
        self.green_margin_s = self._margin(green_margin_s)

    def _margin(self, margin_s: Any) -> float:
        """``green_margin_s`` checked: phase-clock only, whole steps, shorter than the green."""
        w = self._what()
        try:
            m = float(margin_s)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"{w}: green_margin_s must be a number of seconds, got {margin_s!r}") from exc
        if m == 0.0:
            return 0.0
        if self.model != "phase-clock":
            raise ModelError(f"{w}: green_margin_s applies to model='phase-clock' only, got model={self.model!r} "
                             f"with green_margin_s={m:g}")
        k = round(m / self.step_s)
        if not math.isfinite(m) or m < 0 or abs(k * self.step_s - m) > 1e-9 * max(1.0, m) or 2 * k >= self.clock_steps[0]:
            raise ModelError(f"{w}: green_margin_s must be a whole number of planning steps (step_s = "
                             f"{self.step_s:g} s), twice of it below green_s = {self.green_s:g} s, got {margin_s!r}")
        return m

    def _check_clock(self, *probabilities: float | None) -> None:
        """The phase clock needs phases and offset on the planning grid, and no switching probabilities."""
        w = self._what()
        if any(p is not None for p in probabilities):
            raise ModelError(f"{w}: switching probabilities apply to model='memoryless' only; the phase clock "
                             "is deterministic and the phase bins follow from bin_s")
        if self.model == "phase-bins":
            return
        for what, v in (("green_s", self.green_s), ("yellow_s", self.yellow_s), ("red_s", self.red_s),
                        ("offset_s", self.offset_s)):
            k = round(v / self.step_s)
            if abs(k * self.step_s - v) > 1e-9 * max(1.0, abs(v)):
                raise ModelError(f"{w}: model='phase-clock' needs {what} = {v:g} s to be a whole multiple of "
                                 f"step_s = {self.step_s:g} s")

    @property
    def clock_steps(self) -> tuple[int, int, int]:
        """Planning steps of green, yellow and red in the cycle (phase-clock model)."""
        return tuple(int(round(d / self.step_s)) for d in (self.green_s, self.yellow_s, self.red_s))  # type: ignore[return-value]

    @property
    def has_yellow(self) -> bool:
        """Whether the cycle has a yellow phase."""
        return self.yellow_s > 0

    @property
    def cycle_s(self) -> float:
        """Length of the simulated cycle [s]."""
        return self.green_s + self.yellow_s + self.red_s

    def phase(self, time_s: float | None = None) -> str:
        """Simulated phase at ``time_s`` [s] (default now): ``"green"``, ``"yellow"`` or ``"red"``."""
        t = self.time_s if time_s is None else float(time_s)
        u = (t + self.offset_s) % self.cycle_s
        if u < self.green_s:
            return "green"
        if u < self.green_s + self.yellow_s:
            return "yellow"
        return "red"

    def _names(self) -> list[str]:
        return ["green", "yellow", "red"] if self.has_yellow else ["green", "red"]

    def _clock_names(self) -> list[str]:
        ng, ny, nr = self.clock_steps
        return [f"green_{i}" for i in range(ng)] + [f"yellow_{i}" for i in range(ny)] + [f"red_{i}" for i in range(nr)]

    def _clock_state(self, time_s: float) -> int:
        """Clock state at ``time_s`` [s]: the planning step of the cycle that ``t + offset_s`` is in."""
        n = sum(self.clock_steps)
        u = (float(time_s) + self.offset_s) % self.cycle_s
        return int(math.floor(u / self.step_s + 1e-6)) % n  # tolerate sums of control steps

    def _clock_chain(self) -> ChainData:
        names = self._clock_names()
        n, ng = len(names), self.clock_steps[0]
        m = int(round(self.green_margin_s / self.step_s))  # the margins' states read as not green
        rows: list[dict[int, float]] = [{(k + 1) % n: 1.0} for k in range(n)]
        labels = [frozenset({self.green_label}) if m <= k < ng - m else frozenset() for k in range(n)]
        return _chain(rows, self._clock_state(0.0), labels, names, self.name)

    def _phase_bins(self) -> list[tuple[str, float, int]]:
        """``(phase, duration [s], bins)`` of the cycle's phases (``"phase-bins"`` model)."""
        b = float(self.bin_s or self.cycle_s)  # the constructor requires bin_s for this model
        phases = [("green", self.green_s)] + ([("yellow", self.yellow_s)] if self.has_yellow else []) + [
            ("red", self.red_s)]
        return [(ph, d, max(1, math.ceil(d / b - 1e-9))) for ph, d in phases]

    def _bin_state(self, time_s: float) -> int:
        """Bin state at ``time_s`` [s]: the phase's bin that ``t + offset_s`` is in."""
        u = (float(time_s) + self.offset_s) % self.cycle_s
        first = 0
        for _, d, n in self._phase_bins():
            if u < d:
                return first + min(n - 1, int(math.floor(u / (d / n) + 1e-9)))
            u -= d
            first += n
        return first - 1  # rounding at the cycle's end: the last bin

    def _bins_chain(self) -> ChainData:
        spec = self._phase_bins()
        names = [f"{ph}_{i}" for ph, _, n in spec for i in range(n)]
        rows: list[dict[int, float]] = []
        labels: list[frozenset[str]] = []
        k = 0
        for ph, d, n in spec:
            p = min(1.0, self.step_s / (d / n))
            for _ in range(n):
                nxt = (k + 1) % len(names)
                rows.append({k: 1.0 - p, nxt: p} if p < 1.0 else {nxt: 1.0})
                labels.append(frozenset({self.green_label}) if ph == "green" else frozenset())
                k += 1
        return _chain(rows, self._bin_state(0.0), labels, names, self.name)

    def chain_data(self) -> ChainData:
        if self.model == "phase-clock":
            return self._clock_chain()
        if self.model == "phase-bins":
            return self._bins_chain()
        names = self._names()
        g, r = 0, len(names) - 1
        pg, pr = self.p_green_to_next, self.p_red_to_green
        rows: list[dict[int, float]] = [{g: 1 - pg, 1: pg}]
        if self.has_yellow:
            py = self.p_yellow_to_red
            rows.append({1: 1 - py, r: py})
        rows.append({r: 1 - pr, g: pr})
        labels = [frozenset({self.green_label})] + [frozenset()] * (len(names) - 1)
        return _chain(rows, names.index(self.phase(0.0)), labels, names, self.name)

    def perceive(self, sim_state: Any = None) -> int:
        if self.model == "phase-clock":
            return self._clock_state(self.time_s)
        if self.model == "phase-bins":
            return self._bin_state(self.time_s)
        return self._names().index(self.phase())

    def observed_labels(self, state: int, data: ChainData) -> frozenset[str]:
        """The true light: ``green_label`` while the light is green (its chain may read a margin
        of the green as not green, ``green_margin_s``; the rules are judged on the light itself)."""
        return frozenset({self.green_label}) if self.phase() == "green" else frozenset()

    def position(self) -> tuple[float, float] | None:
        return self.position_xy
