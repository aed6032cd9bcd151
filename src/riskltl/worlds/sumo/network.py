"""The SUMO network of a scenario: plain XML (nodes, edges, connections) through netconvert, cached.

This module owns :func:`plain_xml` (the scenario's ``[sumo]`` layout as netconvert's plain
nodes / edges / connections files), :func:`build_network` (netconvert, cached by the SHA-256 of
its inputs and arguments in :func:`cache_dir`) and :class:`Network` (the built ``.net.xml``).

Layout ``crossing``: a straight two-way road along ``x`` (our frame; the eastbound ego lane is
centred on ``ego_lane_y_m``, the westbound lane one lane width north), a sidewalk on each side,
and one junction ``C`` at the crosswalk's centre; the crosswalk is an explicit ``<crossing>``
over the road east of ``C`` as wide as ``crosswalk_x_m`` (netconvert adds walking areas). The
junction is a ``traffic_light`` node when the scenario has a light (its program is set at the
start of each episode from our light, :mod:`riskltl.worlds.sumo.signal`), else a priority node
whose crosswalk has priority (vehicles yield to pedestrians on it).

Layout ``intersection``: a four-arm junction ``C`` at ``junction_m`` (a ``traffic_light`` node
when the scenario has a light), arms ``arm_length_m`` long to the nodes ``N``, ``E``, ``S``,
``W``, one lane of ``lane_width_m`` each way (right-hand traffic, no sidewalks); the edges are
named by their nodes (``SC``: the south arm towards the junction). netconvert guesses the
connections (no turnarounds). The ego drives north on ``SC`` and turns left into ``CW``
(:func:`ego_edges`); SUMO's flows drive straight through, named by their direction of travel
(:data:`INTERSECTION_ROUTES`: ``south`` is the opposing traffic).

netconvert normalises the origin by default; ``--offset.disable-normalization`` keeps our
coordinates, so SUMO's frame is ours.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from riskltl.errors import ScenarioError
from riskltl.worlds.sumo.settings import SumoSettings

__all__ = ["Network", "plain_xml", "ego_edges", "ego_lane", "INTERSECTION_ROUTES", "CROSSING_ROUTES", "build_network", "cache_dir", "netconvert_binary", "NETCONVERT_ARGS"]

#: netconvert's options besides the input and output files.
NETCONVERT_ARGS = ("--walkingareas", "--offset.disable-normalization", "--no-turnarounds", "true",
                   "--junctions.corner-detail", "0", "--no-warnings", "true")

#: Ids of the ego's route edges (layout crossing) and of the junction (both layouts).
EGO_EDGES = ("WC", "CE")
JUNCTION = "C"
#: The flows' routes by direction of travel, per layout.
CROSSING_ROUTES = {"east": ("WC", "CE"), "west": ("EC", "CW")}
#: intersection: ``<direction>`` goes straight, ``<direction>_left`` / ``_right`` turns (the
#: direction is the one of travel on the approach: ``south`` comes from the north arm).
INTERSECTION_ROUTES = {"south": ("NC", "CS"), "north": ("SC", "CN"), "east": ("WC", "CE"), "west": ("EC", "CW"),
                       "south_left": ("NC", "CE"), "south_right": ("NC", "CW"),
                       "east_left": ("WC", "CN"), "east_right": ("WC", "CS"),
                       "west_left": ("EC", "CS"), "west_right": ("EC", "CN")}
#: intersection: the approaches that get the complementary phase (the crossing road).
CROSS_EDGES = ("EC", "WC")


def ego_edges(s: SumoSettings) -> tuple[str, str]:
    """The ego's route: straight east (crossing) or north, then left into the west arm (intersection)."""
    return ("SC", "CW") if s.layout == "intersection" else EGO_EDGES


def ego_lane(s: SumoSettings) -> int:
    """The index of the ego's lane on its edges (the crossing's lane 0 is the sidewalk)."""
    return 0 if s.layout == "intersection" else 1


@dataclass(frozen=True)
class Network:
    """A built network: its file, the key it is cached under, and whether it was a cache hit."""

    path: Path
    key: str
    cached: bool


def cache_dir(settings: SumoSettings | None = None) -> Path:
    """Where networks are cached: ``[sumo] cache_dir``, else ``$RISKLTL_CACHE/sumo``, else
    ``~/.cache/riskltl/sumo``."""
    if settings is not None and settings.cache_dir:
        return Path(settings.cache_dir).expanduser()
    root = os.environ.get("RISKLTL_CACHE")
    return (Path(root) if root else Path.home() / ".cache" / "riskltl") / "sumo"


def netconvert_binary() -> str:
    """The netconvert of the ``eclipse-sumo`` package (``sumo.SUMO_HOME/bin``), else one on PATH."""
    try:
        import sumo  # type: ignore[import-not-found]

        cand = Path(sumo.SUMO_HOME) / "bin" / "netconvert"
        if cand.exists():
            return str(cand)
    except ImportError:
        pass
    found = shutil.which("netconvert")
    if found is None:
        raise ScenarioError("netconvert not found: install the extra riskltl[sumo] (eclipse-sumo==1.28.0)")
    return found


def _edge(eid: str, a: str, b: str, s: SumoSettings) -> str:
    return (f'  <edge id="{eid}" from="{a}" to="{b}" numLanes="2" speed="{s.speed_limit_mps:g}">\n'
            f'    <lane index="0" allow="pedestrian" width="{s.sidewalk_width_m:g}"/>\n'
            f'    <lane index="1" disallow="pedestrian" width="{s.lane_width_m:g}"/>\n  </edge>\n')


def plain_xml(s: SumoSettings, signalised: bool) -> dict[str, str]:
    """netconvert's plain files ``{"nod": ..., "edg": ..., "con": ...}`` of the layout."""
    if s.layout == "intersection":
        return _intersection_xml(s, signalised)
    if s.layout != "crossing":
        raise ScenarioError(f"[sumo] layout {s.layout!r} is unknown: 'crossing' or 'intersection'")
    x0, x1 = s.road_x_m
    y = s.ego_lane_y_m + s.lane_width_m / 2
    cw = s.crosswalk_x_m
    xc = (cw[0] + cw[1]) / 2 if cw else (x0 + x1) / 2
    kind = f'type="traffic_light" tl="{JUNCTION}"' if signalised else 'type="priority"'
    nod = (f'<nodes>\n  <node id="W" x="{x0:g}" y="{y:g}" type="priority"/>\n'
           f'  <node id="{JUNCTION}" x="{xc:g}" y="{y:g}" {kind}/>\n'
           f'  <node id="E" x="{x1:g}" y="{y:g}" type="priority"/>\n</nodes>\n')
    edg = "<edges>\n" + "".join(_edge(e, e[0], e[1], s) for e in ("WC", "CE", "EC", "CW")) + "</edges>\n"
    con = "<connections>\n"
    if cw:
        con += (f'  <crossing node="{JUNCTION}" edges="CE EC" priority="{"false" if signalised else "true"}" '
                f'width="{cw[1] - cw[0]:g}"/>\n')
    con += "</connections>\n"
    return {"nod": nod, "edg": edg, "con": con}


def _intersection_xml(s: SumoSettings, signalised: bool) -> dict[str, str]:
    jx, jy = (float(v) for v in s.junction_m)
    L = float(s.arm_length_m)
    kind = f'type="traffic_light" tl="{JUNCTION}"' if signalised else 'type="priority"'
    ends = {"N": (jx, jy + L), "E": (jx + L, jy), "S": (jx, jy - L), "W": (jx - L, jy)}
    nod = f'<nodes>\n  <node id="{JUNCTION}" x="{jx:g}" y="{jy:g}" radius="0" {kind}/>\n'
    nod += "".join(f'  <node id="{n}" x="{x:g}" y="{y:g}" type="dead_end"/>\n' for n, (x, y) in ends.items())
    nod += "</nodes>\n"
    edg = "<edges>\n"
    for n in ends:
        for eid, a, b in ((f"{n}{JUNCTION}", n, JUNCTION), (f"{JUNCTION}{n}", JUNCTION, n)):
            edg += (f'  <edge id="{eid}" from="{a}" to="{b}" numLanes="1" speed="{s.speed_limit_mps:g}" '
                    f'width="{s.lane_width_m:g}" disallow="pedestrian"')
            off = float(s.cross_stop_offset_m) if eid in CROSS_EDGES else 0.0
            edg += f'>\n    <stopOffset value="{off:g}" vClasses="all"/>\n  </edge>\n' if off > 0 else "/>\n"
    edg += "</edges>\n"
    return {"nod": nod, "edg": edg, "con": "<connections>\n</connections>\n"}


def build_network(s: SumoSettings, signalised: bool, directory: Path | None = None) -> Network:
    """The network of ``s`` (netconvert), reused from the cache when its inputs are unchanged."""
    files = plain_xml(s, signalised)
    exe = netconvert_binary()
    h = hashlib.sha256()
    for k in sorted(files):
        h.update(k.encode() + b"\0" + files[k].encode() + b"\0")
    h.update(" ".join(NETCONVERT_ARGS).encode())
    h.update(_version_tag(exe).encode())
    key = h.hexdigest()[:20]
    root = directory if directory is not None else cache_dir(s)
    out = root / key / "net.net.xml"
    if out.exists():
        return Network(out, key, True)
    work = root / f"{key}.tmp{os.getpid()}"
    work.mkdir(parents=True, exist_ok=True)
    for k, text in files.items():
        (work / f"plain.{k}.xml").write_text(text)
    cmd = [exe, "--node-files", str(work / "plain.nod.xml"), "--edge-files", str(work / "plain.edg.xml"),
           "--connection-files", str(work / "plain.con.xml"), *NETCONVERT_ARGS, "-o", str(work / "net.net.xml")]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    if proc.returncode != 0 or not (work / "net.net.xml").exists():
        raise ScenarioError(f"netconvert failed ({proc.returncode}): {proc.stderr.strip()[-800:]}")
    try:
        os.replace(work, root / key)
    except OSError:  # another process built it meanwhile
        shutil.rmtree(work, ignore_errors=True)
    return Network(out, key, False)


def _version_tag(exe: str) -> str:
    try:
        import sumo  # type: ignore[import-not-found]

        return f"{getattr(sumo, '__version__', '')}:{exe}"
    except ImportError:
        return exe
