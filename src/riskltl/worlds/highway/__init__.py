"""highway-env as an independent simulator for the closed loop (extra ``riskltl[highway]``).

This subpackage owns the adapter to highway-env; its modules, lowest first: ``frame`` (frames,
sizes, rate), ``settings`` (the scenario as protocols), ``env`` (highway-env's classes and
configuration), ``handle`` (the live episode), ``traffic`` (real traffic → model vehicles),
``proxies`` (the modelled road users), ``layout`` (the scene set-up), ``ego`` (the ego adapter and
its emergency brake), ``collisions`` (gaps, crashes, wrecks), ``world`` (:class:`HighwayWorld`)
and ``runner`` (:func:`run_highway`). The names callers use are re-exported here.

The planner, its abstraction and its MPC stay ours; the truth — the ego's motion, the other
traffic, the pedestrian, the collisions — comes from highway-env (``highway-env==1.12.1``,
``gymnasium==1.4.0``), a simulator we did not write. :class:`HighwayWorld` is an
:class:`riskltl.worlds.protocol.ExternalWorld`: the closed loop reads the ego state from it, sends
it the MPC input, and its road users read their state from it.

Frames. highway-env's frame is screen-like (``y`` points down, headings clockwise); ours has
``y`` up. Positions are mirrored, ``(x, y) ↦ (x, -y)``, headings and steering angles negated.

Ego. highway-env's ego (``ContinuousAction`` with ``dynamical=False``) is a kinematic bicycle
referenced at its centre with ``l_f = l_r = LENGTH / 2 = 2.5 m``. Its rear axle (the rear
bumper, 2.5 m behind the centre) moves along the heading, so it is exactly our rear-axle
bicycle (:mod:`riskltl.vehicle.bicycle`) with wheelbase ``5 m`` and the same steering angle; our speed
is the rear axle's, ``v cos β``. Our input ``[φ, a]`` is sent as the normalised action
``[a / 5, -φ / (π/4)]`` (highway-env's default ranges ``[-5, 5] m/s²`` and ``±π/4``).
Scenario files for highway-env therefore set ``vehicle.wheelbase_m = 5``, an ego of 5 m × 2 m
with ``rear_overhang_m = 0``, and ``accel_min_mps2 ≥ -5``.

Worlds (``[highway] env``):

``intersection``
    Stock ``intersection-v2`` with its IDM traffic from all four arms; the ego's stock route is
    the unprotected left turn (south → west). The policy frequency equals the simulation
    frequency (10 Hz), so the stock spawn probability (0.6 per 1 s step) is scaled to
    ``spawn_per_s / 10`` per step. The ego is placed at the scenario's start; vehicles within
    20 m of it (as the stock env does) and in its own approach lane are removed at the start.
    Our traffic light is a non-collidable stop-line object switched by the scenario's light
    timer (the same :class:`riskltl.vehicle.traffic_light.TrafficLight` the planner models), drawn red or
    green; the stock traffic does not see it.
``crossing``
    A straight two-lane road; a pedestrian (a small collidable road user, ``route=[]``) walks
    the scenario pedestrian's path at its speed after a delay drawn uniformly from its
    ``delay_range_s`` with highway-env's seeded generator; the crosswalk is marked.
``construction``
    A two-way road; collidable obstacles block the ego lane; oncoming IDM vehicles drive in the
    opposite lane, the first ``oncoming_first_m`` east of the obstacles, then gaps drawn from
    ``oncoming_gap_m``.

Perception (the adapter). A pedestrian's chain state comes from its true position projected
on its path (:class:`~riskltl.worlds.highway.proxies.HighwayPedestrian`). A modelled vehicle stands for the real traffic: of
all real vehicles heading into its ``conflict_zones`` entry (the ray along the heading meets it,
or the vehicle is inside it) and not following the ego, the one that reaches it first is mapped onto
the model vehicle's path so that the model vehicle needs the same time to the zone's edge
(:class:`~riskltl.worlds.highway.proxies.HighwayVehicle`); with none, the model vehicle is ``gone``. Collisions are
highway-env's (``vehicle.crashed``); gaps are measured between the true body polygons.

Examples
--------
>>> from riskltl.worlds.highway import mirror
>>> mirror((3.0, 4.0))
(3.0, -4.0)
"""

from riskltl.worlds.highway.collisions import WRECK_S
from riskltl.worlds.highway.ego import AEB_MARGIN_M
from riskltl.worlds.highway.env import require_highway
from riskltl.worlds.highway.frame import HW_LENGTH_M, HW_WIDTH_M, mirror
from riskltl.worlds.highway.proxies import HighwayPedestrian, HighwayVehicle
from riskltl.worlds.highway.runner import run_highway
from riskltl.worlds.highway.settings import BuiltScene, HighwaySettings, ScenarioHeader
from riskltl.worlds.highway.world import HighwayWorld

__all__ = [
    "HighwayWorld",
    "HighwayPedestrian",
    "HighwayVehicle",
    "mirror",
    "run_highway",
    "require_highway",
    "HighwaySettings",
    "ScenarioHeader",
    "BuiltScene",
    "HW_LENGTH_M",
    "HW_WIDTH_M",
    "WRECK_S",
    "AEB_MARGIN_M",
]
