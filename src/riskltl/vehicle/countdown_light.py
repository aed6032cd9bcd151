"""A fixed-time light whose chain counts down the end of green, memoryless before.

This module owns :class:`CountdownLight`, the ``model = "green-countdown"`` light of a scenario
file. Between the memoryless light (two states: the planner never knows that the green is about
to end) and the phase clock (one state per planning step of the cycle: exact, but it multiplies
the product by the cycle's length), it clocks only what a driver deciding to enter a junction
needs: the last ``countdown_s`` seconds of green, one deterministic state per planning step. The
green before the countdown is one state left with probability ``step_s / (green_s -
countdown_s)`` per step (its mean sojourn is that length), yellow and red one state each with
the memoryless light's switching probability ``step_s / duration``.

States, in order: ``green``, ``green_left_K … green_left_1`` (``K = countdown_s / step_s``
planning steps of green left), ``yellow`` (when the cycle has one), ``red``. With ``countdown_s``
of at least the planning horizon that an ego needs in the junction, the planner knows for
certain, at every step of the long green, that the light stays green for ``K`` more steps.
"""

from __future__ import annotations

import math

from riskltl.errors import ModelError
from riskltl.vehicle.road_user import ChainData, _chain
from riskltl.vehicle.traffic_light import TrafficLight

__all__ = ["CountdownLight"]


class CountdownLight(TrafficLight):
    """A fixed-time light planned with a countdown over the last seconds of green.

    Parameters
    ----------
    name, green_s, red_s, yellow_s, offset_s, step_s, green_label, position_xy
        As :class:`~riskltl.vehicle.traffic_light.TrafficLight` (durations and offset [s]).
    countdown_s
        The clocked end of green [s]: a whole multiple of ``step_s``, more than 0 and less
        than ``green_s``.

    Examples
    --------
    >>> light = CountdownLight("l", green_s=10, red_s=4, countdown_s=3, offset_s=8)
    >>> light.chain_data().state_names, light.perceive()
    (('green', 'green_left_3', 'green_left_2', 'green_left_1', 'red'), 2)
    >>> light.chain_data().transitions.toarray()[0].round(3).tolist()
    [0.857, 0.143, 0.0, 0.0, 0.0]
    """

    def __init__(self, name: str, green_s: float = 10.0, red_s: float = 10.0, countdown_s: float = 1.0, *,
                 yellow_s: float = 0.0, offset_s: float = 0.0, step_s: float = 1.0, green_label: str = "g",
                 position_xy: tuple[float, float] | None = None) -> None:
        super().__init__(name, green_s=green_s, red_s=red_s, yellow_s=yellow_s, offset_s=offset_s, step_s=step_s,
                         green_label=green_label, position_xy=position_xy)
        self.model = "green-countdown"
        w = self._what()
        try:
            c = float(countdown_s)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"{w}: countdown_s must be a number of seconds, got {countdown_s!r}") from exc
        k = round(c / self.step_s) if math.isfinite(c) else 0
        if not (math.isfinite(c) and 0 < c < self.green_s and abs(k * self.step_s - c) <= 1e-9 * max(1.0, c)):
            raise ModelError(f"{w}: countdown_s must be a whole multiple of step_s = {self.step_s:g} s, more than 0 "
                             f"and less than green_s = {self.green_s:g} s; got {countdown_s!r}")
        self.countdown_s = c
        self.countdown_steps = int(k)

    def _state_names(self) -> list[str]:
        k = self.countdown_steps
        return ["green"] + [f"green_left_{j}" for j in range(k, 0, -1)] + (
            ["yellow"] if self.has_yellow else []) + ["red"]

    def _state_at(self, time_s: float) -> int:
        """The chain state at ``time_s`` [s]: green, the countdown's step, yellow or red."""
        u = (float(time_s) + self.offset_s) % self.cycle_s
        k = self.countdown_steps
        start = self.green_s - self.countdown_s
        if u < start:
            return 0
        if u < self.green_s:
            return 1 + min(k - 1, int(math.floor((u - start) / self.step_s + 1e-6)))
        if self.has_yellow and u < self.green_s + self.yellow_s:
            return k + 1
        return k + 1 + int(self.has_yellow)

    def chain_data(self) -> ChainData:
        names = self._state_names()
        k = self.countdown_steps
        red = len(names) - 1
        p_long = min(1.0, self.step_s / (self.green_s - self.countdown_s))
        rows: list[dict[int, float]] = [{0: 1.0 - p_long, 1: p_long}]
        rows += [{j + 1: 1.0} for j in range(1, k + 1)]  # green_left_j -> the next; the last -> yellow or red
        if self.has_yellow:
            py = min(1.0, self.step_s / self.yellow_s)
            rows.append({k + 1: 1.0 - py, red: py})
        pr = min(1.0, self.step_s / self.red_s)
        rows.append({red: 1.0 - pr, 0: pr})
        labels = [frozenset({self.green_label})] * (k + 1) + [frozenset()] * (len(names) - k - 1)
        return _chain(rows, self._state_at(0.0), labels, names, self.name)

    def perceive(self, sim_state: object = None) -> int:
        return self._state_at(self.time_s)
