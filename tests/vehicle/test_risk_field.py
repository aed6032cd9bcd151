"""Risk fields: shape properties, overlap against closed forms, collision weights."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from riskltl.vehicle.abstraction import GridAbstraction
from riskltl.errors import ModelError
from riskltl.vehicle.risk_field import DriverRiskField, FieldGrid, GaussianRiskField, collision_weights, overlap

GRID = FieldGrid(-30, 30, -30, 30, 0.5)


def iso(x, y, sigma):
    """Isotropic Gaussian field exp(-r^2 / (2 sigma^2)): standstill with length = width = 2 sigma."""
    return GaussianRiskField(x, y, 0.0, 0.0, length_m=2 * sigma, width_m=2 * sigma)


@pytest.mark.parametrize(
    "field",
    [
        GaussianRiskField(1.0, -2.0, 0.3, 8.0),
        DriverRiskField(0.0, 0.0, 0.5, 6.0, steer_rad=0.2),
        DriverRiskField(3.0, 1.0, -1.0, 0.0),
    ],
)
def test_overlap_is_one_at_coincidence(field):
    assert overlap(field, field, GRID) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("d", [0.0, 0.5, 1.0, 2.0, 3.5])
def test_overlap_of_isotropic_gaussians_matches_closed_form(d):
    # ∫ f_a f_b / sqrt(∫ f_a² ∫ f_b²) = exp(-d² / (4 σ²)) for equal σ
    sigma = 1.2
    got = overlap(iso(0, 0, sigma), iso(d * math.cos(0.7), d * math.sin(0.7), sigma), FieldGrid(-12, 12, -12, 12, 0.05))
    assert got == pytest.approx(math.exp(-(d**2) / (4 * sigma**2)), abs=1e-6)


def test_overlap_of_unequal_gaussians_matches_closed_form():
    # coincident Gaussians of widths s1, s2: 2 s1 s2 / (s1² + s2²)
    s1, s2 = 0.8, 2.0
    got = overlap(iso(0, 0, s1), iso(0, 0, s2), FieldGrid(-15, 15, -15, 15, 0.05))
    assert got == pytest.approx(2 * s1 * s2 / (s1**2 + s2**2), abs=1e-6)


@pytest.mark.parametrize("direction", [0.0, math.pi / 2, 2.0])
def test_overlap_decreases_with_distance_and_vanishes_far_away(direction):
    ego = GaussianRiskField(0, 0, 0.0, 2.0)
    values = [
        overlap(ego, GaussianRiskField(r * math.cos(direction), r * math.sin(direction), 0.0, 2.0), GRID)
        for r in np.arange(0.0, 26.0, 1.0)
    ]
    assert values[0] == pytest.approx(1.0)
    assert all(a > b for a, b in zip(values, values[1:]) if a > 1e-12)
    assert values[-1] < 1e-3


@settings(max_examples=30, deadline=None)
@given(
    xa=st.floats(-8, 8), ya=st.floats(-8, 8), ha=st.floats(-3.1, 3.1), va=st.floats(0, 12),
    xb=st.floats(-8, 8), yb=st.floats(-8, 8), hb=st.floats(-3.1, 3.1), delta=st.floats(-0.4, 0.4),
)
def test_overlap_is_symmetric_and_bounded(xa, ya, ha, va, xb, yb, hb, delta):
    grid = FieldGrid(-25, 25, -25, 25, 0.5)
    a = GaussianRiskField(xa, ya, ha, va)
    b = DriverRiskField(xb, yb, hb, va, steer_rad=delta)
    ab, ba = overlap(a, b, grid), overlap(b, a, grid)
    assert ab == pytest.approx(ba, abs=1e-12)
    assert 0.0 <= ab <= 1.0


def test_drf_straight_height_and_width():
    f = DriverRiskField(0, 0, 0.0, 10.0, lookahead_s=2.0, height_coef=0.01, width_base_m=0.4, width_slope=0.1)
    d = 20.0
    assert f.view_m == d
    for s in [0.0, 3.0, 10.0, 19.0]:
        peak = float(f.evaluate(s, 0.0))
        assert peak == pytest.approx(0.01 * (d - s) ** 2)
        sigma = 0.1 * s + 0.4
        # Gaussian cross-section: one sigma to either side gives exp(-1/2) of the peak
        assert float(f.evaluate(s, sigma)) == pytest.approx(peak * math.exp(-0.5))
        assert float(f.evaluate(s, -2 * sigma)) == pytest.approx(peak * math.exp(-2.0))
    assert float(f.evaluate(-0.5, 0.0)) == 0.0 and float(f.evaluate(20.5, 0.0)) == 0.0


@pytest.mark.parametrize("delta", [0.15, -0.3])
def test_drf_ridge_follows_the_steering_arc(delta):
    L = 2.5
    f = DriverRiskField(0, 0, 0.0, 8.0, steer_rad=delta, wheelbase_m=L, lookahead_s=3.0, k_inner=1.0, k_outer=4.0)
    R = L / math.tan(abs(delta))
    side = math.copysign(1.0, delta)
    d = f.view_m
    for s in [1.0, 6.0, 12.0, 20.0]:
        a = s / R  # angle travelled on the circle centred at (0, side R)
        x, y = R * math.sin(a), side * (R - R * math.cos(a))
        peak = float(f.evaluate(x, y))
        assert peak == pytest.approx(f.height_coef * (d - s) ** 2, rel=1e-9)
        # radial offsets: inner side narrower than outer side
        n = np.array([x, y - side * R]) / R  # outward normal
        s_in = (0.05 + 1.0 * abs(delta)) * s + 0.5
        s_out = (0.05 + 4.0 * abs(delta)) * s + 0.5
        xo, yo = np.array([x, y]) + s_out * n
        xi, yi = np.array([x, y]) - s_in * n
        assert float(f.evaluate(xo, yo)) == pytest.approx(peak * math.exp(-0.5), rel=1e-9)
        if s_in < R:  # (a larger inner offset would cross the arc's centre)
            assert float(f.evaluate(xi, yi)) == pytest.approx(peak * math.exp(-0.5), rel=1e-9)
    assert float(f.evaluate(-1.0, 0.0)) == 0.0


def test_drf_mirror_and_rigid_motion_symmetry():
    X, Y = FieldGrid(-10, 30, -20, 20, 0.5).mesh()
    left = DriverRiskField(0, 0, 0.0, 7.0, steer_rad=0.25)
    right = DriverRiskField(0, 0, 0.0, 7.0, steer_rad=-0.25)
    np.testing.assert_allclose(left.evaluate(X, Y), right.evaluate(X, -Y), atol=1e-12)
    # translate + rotate the vehicle: the field moves with it
    th, tx, ty = 1.1, 4.0, -3.0
    moved = DriverRiskField(tx, ty, th, 7.0, steer_rad=0.25)
    Xr = tx + math.cos(th) * X - math.sin(th) * Y
    Yr = ty + math.sin(th) * X + math.cos(th) * Y
    np.testing.assert_allclose(moved.evaluate(Xr, Yr), left.evaluate(X, Y), atol=1e-9)


def test_gaussian_field_is_elongated_ahead_with_speed():
    f = GaussianRiskField(0, 0, math.pi / 2, 10.0, length_m=4.0, width_m=2.0, headway_s=0.8, lateral_gain_s=0.0)
    front, rear, lat = f.sigmas_m
    assert (front, rear, lat) == pytest.approx((2.0 + 8.0, 2.0, 1.0))
    e = math.exp(-0.5)
    assert float(f.evaluate(0.0, front)) == pytest.approx(e)  # heading +y
    assert float(f.evaluate(0.0, -rear)) == pytest.approx(e)
    assert float(f.evaluate(lat, 0.0)) == pytest.approx(e) == float(f.evaluate(-lat, 0.0))
    flat = GaussianRiskField(0, 0, 0, 0, shape_beta=3.0)
    assert float(flat.evaluate(1.0, 0.0)) > float(GaussianRiskField(0, 0, 0, 0).evaluate(1.0, 0.0))


def test_collision_weights_hit_graded_and_far():
    g = GridAbstraction(0, 40, 0, 8, 1.0)
    poses = [(20.5, 4.5, math.pi), None, (5.2, 1.7, 0.0)]
    w = collision_weights(g, poses, ego_speed_mps=4.0, user_speed_mps=4.0)
    assert w.shape == (320, 3)
    assert np.all((w >= 0) & (w <= 1))
    assert w[g.cell_of(20.5, 4.5), 0] == 1.0 and w[g.cell_of(5.2, 1.7), 2] == 1.0
    assert np.all(w[:, 1] == 0)
    assert w[g.cell_of(39.5, 0.5), 0] < 1e-3
    # graded near misses: strictly between 0 and 1 next to the hit, larger closer
    row = g.cell_xy(g.cell_of(20.5, 4.5))[1]
    lateral = [w[g.index(20, row + k), 0] for k in (1, 2, 3)]
    assert 1 > lateral[0] > lateral[1] > lateral[2] > 0


def test_collision_weights_are_mirror_symmetric_for_symmetric_fields():
    g = GridAbstraction(0, 20, 0, 9, 1.0)
    fg = FieldGrid(-9.5, 30.5, -15.5, 24.5, 0.5)  # centred on the user: no truncation asymmetry
    w = collision_weights(g, [(10.5, 4.5, 0.0)], ego_speed_mps=0.0, user_speed_mps=0.0, field_grid=fg)
    w = w[:, 0].reshape(9, 20)
    np.testing.assert_allclose(w, w[::-1, :], atol=1e-12)  # across the row of the user
    np.testing.assert_allclose(w[:, 1:10], w[:, 19:10:-1], atol=1e-12)  # across its column
    # identical isotropic-ish fields: weight = overlap, monotone in distance along the row
    r = w[4, 10:]
    assert r[0] == 1.0 and all(a > b for a, b in zip(r, r[1:]))


def test_collision_weights_with_the_driver_risk_field_and_headings():
    g = GridAbstraction(0, 30, 0, 6, 1.0)

    def drf(x, y, h, v):
        return DriverRiskField(x, y, h, v, min_view_m=6.0)

    heads = np.zeros(g.num_cells)
    w = collision_weights(g, [(15.5, 2.5, math.pi / 2)], ego_speed_mps=2.0, ego_heading_rad=heads, ego_field=drf)
    row = w[:, 0].reshape(6, 30)[2]
    # the ego's field looks ahead (+x): approaching from behind (west) is riskier than having passed
    assert row[12] > row[18]
    with pytest.raises(ModelError, match=r"ego_heading_rad must be a scalar or have one entry per cell \(180\), got shape \(3,\)"):
        collision_weights(g, [(1.0, 1.0, 0.0)], ego_heading_rad=[0.0, 1.0, 2.0])
    with pytest.raises(ModelError, match=r"user pose 0 must be \(x, y, heading\) or None, got \(1.0, 2.0\)"):
        collision_weights(g, [(1.0, 2.0)])  # type: ignore[list-item]


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: GaussianRiskField(0, 0, 0, -1.0), "GaussianRiskField: speed_mps must be >= 0, got -1.0"),
        (lambda: GaussianRiskField(0, 0, 0, 1.0, width_m=0), "GaussianRiskField: width_m must be > 0, got 0"),
        (lambda: DriverRiskField(0, 0, 0, 1.0, steer_rad=2.0), "DriverRiskField: steer_rad must lie in (-pi/2, pi/2), got 2.0"),
        (lambda: DriverRiskField(float("nan"), 0, 0, 1.0), "DriverRiskField: x_m must be finite, got nan"),
        (lambda: FieldGrid(0, 1, 0, 1, 0.0), "FieldGrid: resolution_m must be > 0, got 0.0"),
        (lambda: FieldGrid(1, 0, 0, 1, 0.1), "FieldGrid: expected x_min_m < x_max_m and y_min_m < y_max_m, got x [1, 0]"),
        (lambda: overlap(iso(0, 0, 1), iso(0, 0, 1), (0, 1, 0, 1)), "overlap: grid must be a FieldGrid, got tuple"),
    ],
)
def test_bad_input_raises_clear_errors(make, message):
    with pytest.raises(ModelError) as info:
        make()
    assert message in str(info.value)


def test_vanishing_field_gives_zero_overlap():
    far = iso(1000.0, 1000.0, 1.0)
    assert overlap(far, iso(0, 0, 1.0), FieldGrid(-5, 5, -5, 5, 0.5)) == 0.0


def test_collision_weights_fade_as_the_user_leaves_the_grid():
    """Off the grid the user's field is normalised by its whole mass, not by the tail the grid sees:
    the weights fall with the distance (before, the tail scaled to unit norm made the edge cells a hit)."""
    from riskltl.vehicle.abstraction import GridAbstraction
    from riskltl.vehicle.risk_field import collision_weights

    g = GridAbstraction(0, 20, 0, 4, 2.0)
    xs = [19.9, 20.1, 22.0, 25.0, 30.0, 40.0]
    w = collision_weights(g, [(x, 1.0, 3.14159) for x in xs], ego_speed_mps=0.0)
    edge = g.cell_of(19, 1)
    assert w[edge, 0] == 1.0  # inside: its own cell is the hit
    assert 0.5 < w[edge, 1] < 1.0  # just beyond the edge: close, not a hit
    peaks = w.max(axis=0)
    assert all(a > b for a, b in zip(peaks[1:], peaks[2:]))  # farther is weaker
    assert peaks[-1] < 1e-3
