"""Shared by the light tests: a light read at every control step of two cycles."""

from __future__ import annotations

from typing import Any, Iterator


def timeline(light: Any, cycles: int = 2, dt_s: float = 0.1) -> Iterator[tuple[float, int, str, float]]:
    """``(time [s], perceived chain state, true phase, cycle position [s])`` every ``dt_s``; the
    perceived state's green label is checked against the true phase on the way."""
    cd = light.chain_data()
    for k in range(int(cycles * light.cycle_s / dt_s)):
        t = dt_s * k
        light.time_s = t
        s, phase = light.perceive(), light.phase(t)
        assert (light.green_label in cd.labels[s]) == (phase == "green"), t
        yield t, s, phase, (t + light.offset_s) % light.cycle_s
