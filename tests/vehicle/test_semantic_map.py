"""Semantic map: labels of known cells, centre rule, polygons, errors, plotting."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.path import Path

from riskltl.vehicle.abstraction import GridAbstraction
from riskltl.errors import ModelError
from riskltl.vehicle.semantic_map import Region, SemanticMap


def crossing_map() -> SemanticMap:
    """A two-lane road with sidewalks, a crosswalk and a target (pedestrian scenario)."""
    m = SemanticMap(0, 40, 0, 12)
    m.add(Region.rect("sidewalk_south", "s", 0, 40, 0, 2))
    m.add(Region.rect("ego_lane", "l", 0, 40, 2, 6))
    m.add(Region.rect("opposite_lane", "o", 0, 40, 6, 10))
    m.add(Region.rect("sidewalk_north", "s", 0, 40, 10, 12))
    m.add(Region.rect("crosswalk", "c", 20, 24, 2, 10))
    m.add(Region.rect("target", "t", 36, 40, 2, 6))
    return m


def test_labels_of_known_cells():
    m = crossing_map()
    g = GridAbstraction(0, 40, 0, 12, 2.0)
    lab = m.cell_labels(g)
    assert len(lab) == g.num_cells == 20 * 6
    assert lab[g.index(0, 0)] == {"s"}
    assert lab[g.index(0, 1)] == {"l"}
    assert lab[g.index(5, 3)] == {"o"}
    assert lab[g.index(10, 1)] == {"l", "c"}  # centre (21, 3)
    assert lab[g.index(11, 4)] == {"o", "c"}  # centre (23, 9)
    assert lab[g.index(10, 0)] == {"s"}  # crosswalk stops at the sidewalk
    assert lab[g.index(19, 2)] == {"l", "t"}
    assert lab[g.index(19, 3)] == {"o"}
    assert lab[g.index(9, 1)] == {"l"}  # centre (19, 3): left of the crosswalk
    assert m.labels == ("c", "l", "o", "s", "t")
    np.testing.assert_array_equal(m.label_mask("c", g), ["c" in s for s in lab])
    assert m.label_mask("c", g).sum() == 2 * 4


def test_a_cell_is_labelled_iff_its_centre_is_in_the_region():
    g = GridAbstraction(0, 4, 0, 4, 1.0)
    # covers most of cell (1, 1) except its centre (1.5, 1.5)
    m = SemanticMap(0, 4, 0, 4, [Region.rect("almost", "k", 1.0, 1.45, 1.0, 2.0), Region.rect("centre", "n", 2.5, 2.6, 2.5, 2.6)])
    lab = m.cell_labels(g)
    assert lab[g.index(1, 1)] == frozenset()
    assert lab[g.index(2, 2)] == {"n"}  # a tiny region around the centre labels the whole cell
    # closed rectangles: a centre on the boundary counts as inside
    m2 = SemanticMap(0, 4, 0, 4, [Region.rect("edge", "t", 0.5, 3.0, 0.0, 4.0)])
    assert m2.cell_labels(g)[g.index(0, 0)] == {"t"}


def test_polygon_cells_and_labels_at():
    # an L-shaped (non-convex) non-drivable area
    m = SemanticMap(0, 10, 0, 10, [Region.polygon("corner", "n", [(0, 0), (6, 0), (6, 2), (2, 2), (2, 6), (0, 6)])])
    g = GridAbstraction(0, 10, 0, 10, 1.0)
    lab = m.cell_labels(g)
    assert lab[g.index(4, 1)] == {"n"} and lab[g.index(1, 4)] == {"n"}
    assert lab[g.index(4, 4)] == frozenset()  # the notch of the L
    assert m.labels_at(3.0, 3.0) == frozenset() and m.labels_at(0.5, 5.5) == {"n"}


@settings(max_examples=40, deadline=None)
@given(
    pts=st.lists(st.tuples(st.floats(0, 10), st.floats(0, 10)), min_size=3, max_size=7),
    seed=st.integers(0, 1000),
)
def test_polygon_membership_matches_matplotlib_path(pts, seed):
    # star-shaped polygon: sort random vertices by angle around their mean (simple polygon)
    v = np.array(pts)
    c = v.mean(axis=0)
    v = v[np.argsort(np.arctan2(v[:, 1] - c[1], v[:, 0] - c[0]))]
    x, y = v[:, 0], v[:, 1]
    if 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) < 1e-3:
        return
    r = Region.polygon("p", "a", v)
    q = np.random.default_rng(seed).uniform(0, 10, size=(300, 2))
    ours = r.contains(q[:, 0], q[:, 1])
    theirs = Path(v).contains_points(q)
    # points within 1e-7 of an edge may differ; random points essentially never are
    assert np.mean(ours == theirs) == 1.0


def test_region_outside_the_map_is_named():
    m = SemanticMap(0, 20, 0, 8)
    with pytest.raises(ModelError) as info:
        m.add(Region.rect("construction_zone", "k", 18, 22, 2, 4))
    msg = str(info.value)
    assert "region 'construction_zone' (label 'k') lies outside the map x [0.0, 20.0], y [0.0, 8.0] m" in msg
    assert "vertex (22.0, 2.0)" in msg
    with pytest.raises(ModelError, match="region 'tri' .* vertex \\(5.0, -1.0\\)"):
        m.add(Region.polygon("tri", "n", [(0, 0), (5, -1), (3, 3)]))
    assert m.regions == ()


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: Region.rect("x", "Lane", 0, 1, 0, 1), "Region 'x': label must be an atom matching [a-z][a-z0-9_]*"),
        (lambda: Region.rect("x", "true", 0, 1, 0, 1), "other than true/false, got 'true'"),
        (lambda: Region.rect("x", "a", 1, 0, 0, 1), "expected a rectangle with x_min < x_max and y_min < y_max, got x [1.0, 0.0]"),
        (lambda: Region.polygon("x", "a", [(0, 0), (1, 1)]), "a polygon needs at least 3 (x, y) vertices, got shape (2, 2)"),
        (lambda: Region.polygon("x", "a", [(0, 0), (1, 1), (2, 2)]), "Region 'x': the polygon has zero area"),
        (lambda: Region.rect("", "a", 0, 1, 0, 1), "Region: name must be a non-empty string, got ''"),
        (lambda: SemanticMap(0, 0, 0, 1), "expected x_min_m < x_max_m and y_min_m < y_max_m, got x [0.0, 0.0]"),
    ],
)
def test_bad_regions_raise_clear_errors(make, message):
    with pytest.raises(ModelError) as info:
        make()
    assert message in str(info.value)


def test_duplicate_region_names_are_refused():
    m = SemanticMap(0, 10, 0, 10, [Region.rect("a", "s", 0, 1, 0, 1)])
    with pytest.raises(ModelError, match="a region named 'a' already exists"):
        m.add(Region.rect("a", "t", 2, 3, 0, 1))
    with pytest.raises(ModelError, match="expected a Region, got tuple"):
        m.add((0, 1, 0, 1))  # type: ignore[arg-type]


def test_plot_draws_every_region_with_its_label(tmp_path):
    m = crossing_map()
    m.add(Region.polygon("island", "zz_custom", [(30, 7), (33, 7), (31, 9)]))
    g = GridAbstraction(0, 40, 0, 12, 2.0, blocked=[0])
    fig, ax = plt.subplots(figsize=(8, 3))
    assert m.plot(ax, grid=g) is ax
    texts = {t.get_text() for t in ax.texts}
    assert {"crosswalk [c]", "target [t]", "island [zz_custom]"} <= texts
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend == ["c", "l", "o", "s", "t", "zz_custom"]
    assert ax.get_xlim() == (0.0, 40.0) and ax.get_ylim() == (0.0, 12.0)
    # background + 7 regions + 1 hatched blocked cell
    assert len(ax.patches) == 1 + 7 + 1
    out = tmp_path / "map.png"
    fig.savefig(out, dpi=60)
    plt.close(fig)
    assert out.stat().st_size > 1000


def test_top_down_frame_with_users_ego_and_move(tmp_path):
    from matplotlib.patches import FancyArrowPatch, Polygon

    from riskltl.vehicle.drawing import draw_cells, draw_vehicle, figure_to_rgb, plot_frame, save_gif
    from riskltl.vehicle.road_user import OncomingVehicle, Pedestrian
    from riskltl.vehicle.traffic_light import TrafficLight

    m = crossing_map()
    g = GridAbstraction(0, 40, 0, 12, 2.0)
    users = [
        Pedestrian("ped", [(22, 2), (22, 10)], delay_s=0.0),
        OncomingVehicle("car", [(40, 8), (0, 8)], speed_run_mps=8.0),
        TrafficLight("light", position_xy=(19, 11), green_s=5, red_s=5),
    ]
    frames = []
    for k in range(3):
        fig, ax = plt.subplots(figsize=(6, 2))
        plot_frame(ax, m, grid=g, ego_state=[4.0 + 2 * k, 4.0, 0.1, 5.0], users=users,
                   move=(g.cell_of(4.0 + 2 * k, 4.0), "ne"), trajectory=[[0, 4], [4, 4]],
                   predicted=[[4, 4], [6, 4.5]], title=f"t = {k}")
        arrows = [p for p in ax.patches if isinstance(p, FancyArrowPatch)]
        assert len(arrows) == 1
        polys = [p for p in ax.patches if isinstance(p, Polygon)]
        assert len(polys) >= len(m.regions) + 2  # regions + ego body + car body (+ arrows)
        assert "ego" in {t.get_text() for t in ax.texts}
        frames.append(figure_to_rgb(fig))
        plt.close(fig)
        for u in users:
            u.step(np.random.default_rng(0), 1.0)
    gif = save_gif(frames, tmp_path / "run.gif", fps=2)
    from PIL import Image

    with Image.open(gif) as im:
        assert im.n_frames == 3
    # the ego body is the rectangle behind/ahead of the rear axle, rotated by the heading
    fig, ax = plt.subplots()
    (body, *_rest) = draw_vehicle(ax, [0.0, 0.0, np.pi / 2], length_m=4.0, width_m=2.0, rear_overhang_m=1.0)
    np.testing.assert_allclose(body.get_xy()[:4], [[1, -1], [1, 3], [-1, 3], [-1, -1]], atol=1e-12)
    with pytest.raises(ModelError, match=r"values must have one entry per cell \(120\), got shape \(3,\)"):
        draw_cells(ax, g, [1, 2, 3])
    with pytest.raises(ModelError, match="draw_vehicle: state must be 3 or 4 finite numbers"):
        draw_vehicle(ax, [0.0, 0.0])
    plt.close(fig)
