"""Grid abstraction: index helpers, expert and computed probabilities, off-map policies."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from riskltl.vehicle.abstraction import (
    DEFAULT_MOVES,
    GridAbstraction,
    PointTracker,
    bicycle_outcomes,
    expert_outcomes,
)
from riskltl.vehicle.bicycle import Bicycle, BicycleParams
from riskltl.errors import ModelError


def _row(g, T, cell, move):
    return T[[cell * g.num_moves + g.move_index(move)]].toarray().ravel()


def test_index_helpers_round_trip():
    g = GridAbstraction(-10.0, 14.0, 2.0, 8.0, cell_size_m=2.0)
    assert g.shape == (12, 3) and g.num_cells == 36
    for i in range(g.num_cells):
        ix, iy = g.cell_xy(i)
        assert g.index(ix, iy) == i == iy * 12 + ix
        cx, cy = g.centre(i)
        assert cx == pytest.approx(-10.0 + 2.0 * ix + 1.0) and cy == pytest.approx(2.0 + 2.0 * iy + 1.0)
        assert g.cell_of(cx, cy) == i
        # any point of the cell's interior maps back to it
        assert g.cell_of(cx + 0.99, cy - 0.99) == i
    np.testing.assert_allclose(g.centres()[13], g.centre(13))
    # edges: lower edges inclusive, upper map edge belongs to the last cell, outside is -1
    assert g.cell_of(-10.0, 2.0) == 0
    assert g.cell_of(14.0, 8.0) == 35
    assert g.cell_of(14.01, 5.0) == -1 and g.cell_of(0.0, 1.99) == -1
    assert g.cell_of(np.array([-9.0, 100.0]), np.array([3.0, 3.0])).tolist() == [0, -1]
    assert g.cell_of(np.nan, 3.0) == -1 and g.cell_of(np.inf, 3.0) == -1
    assert g.neighbour(0, (-1, 0)) == -1 and g.neighbour(0, (1, 1)) == 13
    assert g.state_names()[13] == "c1_1"


def test_expert_probabilities_of_an_interior_cell():
    g = GridAbstraction(0, 5, 0, 5, 1.0)
    T = g.transitions(expert_outcomes(g.moves, p_intended=0.7, p_stay=0.1))
    c = g.index(2, 2)
    r = _row(g, T, c, "n")
    want = np.zeros(25)
    want[g.index(2, 3)] = 0.7
    want[c] = 0.1
    want[g.index(1, 3)] = 0.1  # nw
    want[g.index(3, 3)] = 0.1  # ne
    np.testing.assert_allclose(r, want, atol=1e-12)
    np.testing.assert_allclose(_row(g, T, c, "stay"), np.eye(25)[c])
    r = _row(g, T, c, "sw")
    assert r[g.index(1, 1)] == pytest.approx(0.7)
    assert r[g.index(1, 2)] == pytest.approx(0.1) and r[g.index(2, 1)] == pytest.approx(0.1)


def test_four_connected_moves_slip_sideways():
    moves = {"stay": (0, 0), "e": (1, 0), "n": (0, 1), "w": (-1, 0), "s": (0, -1)}
    out = expert_outcomes(moves, p_intended=0.6, p_stay=0.2)
    assert out["e"] == pytest.approx({(1, 0): 0.6, (0, 0): 0.2, (0, 1): 0.1, (0, -1): 0.1})


def test_block_policy_makes_off_map_and_blocked_moves_unavailable():
    g = GridAbstraction(0, 4, 0, 3, 1.0, blocked=[5], off_map="block")  # cell 5 = (1, 1)
    T = g.transitions(expert_outcomes(g.moves, 0.8, 0.1))
    A = g.num_moves
    sums = np.asarray(T.sum(axis=1)).ravel().reshape(g.num_cells, A)
    assert np.all((np.abs(sums - 1) < 1e-12) | (sums == 0))
    corner = g.index(3, 2)  # upper-right corner
    for m in ("e", "ne", "n", "se", "nw"):
        assert sums[corner, g.move_index(m)] == 0, m
    assert sums[corner, g.move_index("w")] == pytest.approx(1.0)
    # moving into the blocked cell is unavailable from its neighbours
    assert sums[g.index(0, 1), g.move_index("e")] == 0
    assert sums[g.index(1, 0), g.move_index("n")] == 0
    # a slip into the blocked cell stays in the start cell: from (0, 0) going "e",
    # the "ne" slip lands on (1, 1) = blocked
    r = _row(g, T, g.index(0, 0), "e")
    assert r[5] == 0.0
    assert r[g.index(0, 0)] == pytest.approx(0.1 + 0.05 + 0.05)  # stay + ne (blocked) + se (off map)
    # blocked cells keep self-loops and no column leads into them from outside
    assert np.all(T[:, [5]].toarray().ravel()[np.arange(g.num_cells * A) // A != 5] == 0)
    np.testing.assert_allclose(_row(g, T, 5, "e"), np.eye(12)[5])


def test_stay_policy_keeps_off_map_mass_in_the_cell():
    g = GridAbstraction(0, 4, 0, 3, 1.0, off_map="stay")
    T = g.transitions(expert_outcomes(g.moves, 0.8, 0.1))
    sums = np.asarray(T.sum(axis=1)).ravel()
    np.testing.assert_allclose(sums, 1.0, atol=1e-12)  # every move available everywhere
    corner = g.index(3, 2)
    np.testing.assert_allclose(_row(g, T, corner, "ne"), np.eye(12)[corner])
    edge = g.index(3, 1)  # right edge: "ne" intended (4, 2) off, slips n -> (3, 2) on, e -> (4, 1) off
    r = _row(g, T, edge, "ne")
    assert r[edge] == pytest.approx(0.8 + 0.1 + 0.05)
    assert r[g.index(3, 2)] == pytest.approx(0.05)
    assert r.sum() == pytest.approx(1.0)


@settings(max_examples=30, deadline=None)
@given(
    nx=st.integers(1, 6),
    ny=st.integers(1, 6),
    p=st.floats(0.0, 1.0),
    q=st.floats(0.0, 1.0),
    policy=st.sampled_from(["block", "stay"]),
    seed=st.integers(0, 10_000),
)
def test_no_probability_is_lost(nx, ny, p, q, policy, seed):
    q = q * (1 - p)
    blocked = np.random.default_rng(seed).random(nx * ny) < 0.3
    g = GridAbstraction(0, nx, 0, ny, 1.0, blocked=blocked, off_map=policy)
    T = g.transitions(expert_outcomes(g.moves, p, q))
    sums = np.asarray(T.sum(axis=1)).ravel()
    assert np.all((np.abs(sums - 1) < 1e-9) | (sums == 0))
    assert T.data.min() >= 0
    # nothing ever enters a blocked cell from another cell
    src = np.repeat(np.arange(g.num_cells), g.num_moves)
    coo = T.tocoo()
    assert not np.any(blocked[coo.col] & (src[coo.row] != coo.col))
    # stay is always available
    stay = g.move_index("stay")
    assert np.all(sums.reshape(-1, g.num_moves)[:, stay] == pytest.approx(1.0))


def _independent_landing_counts(g, car, cell, move, step_s, n, rng):
    """Simulate one start at a time with Bicycle.step (absolute coordinates)."""
    dx, dy = DEFAULT_MOVES[move]
    tracker = PointTracker(car.params)
    cx, cy = g.centre(cell)
    h = g.cell_size_m
    target = np.array([cx + dx * h, cy + dy * h])
    steps = int(round(step_s / car.params.dt_s))
    counts: dict[int, int] = {}
    for _ in range(n):
        x = np.array(
            [
                cx - h / 2 + rng.uniform(0, h),
                cy - h / 2 + rng.uniform(0, h),
                np.arctan2(dy, dx) + 0.05 * rng.standard_normal(),
                max(0.0, np.hypot(dx, dy) * h / step_s + 0.2 * rng.standard_normal()),
            ]
        )
        for k in range(steps):
            u = tracker(x[None, :], target, step_s - k * car.params.dt_s)[0]
            x = car.step(x, u, rng)
        c = int(g.cell_of(x[0], x[1]))
        counts[c] = counts.get(c, 0) + 1
    return counts


@pytest.mark.parametrize("move", ["e", "ne", "stay"])
def test_computed_probabilities_match_independent_simulation(move):
    car = Bicycle(BicycleParams(dt_s=0.1, noise_cov=np.diag([0.03, 0.03, 0.004, 0.03])))
    # 1 m cells: the landing distribution is spread over several cells, so the check has power
    g = GridAbstraction(0, 20, 0, 12, 1.0, off_map="stay")
    n_model = 4000
    T = g.transitions(bicycle_outcomes(g, car, step_s=1.0, n_samples=n_model, seed=0))
    cell = g.index(8, 6)
    p = _row(g, T, cell, move)
    n_sim = 800
    counts = _independent_landing_counts(g, car, cell, move, 1.0, n_sim, np.random.default_rng(2024))
    assert -1 not in counts
    freq = np.zeros(g.num_cells)
    for c, k in counts.items():
        freq[c] = k / n_sim
    support = np.flatnonzero((p > 0) | (freq > 0))
    for c in support:
        pe = max(p[c], freq[c], 1.0 / n_model)
        sd = np.sqrt(pe * (1 - pe) * (1 / n_sim + 1 / n_model))
        assert abs(freq[c] - p[c]) <= 4.5 * sd + 1e-12, (c, p[c], freq[c])
    # the intended target is the most likely landing cell for a real move
    if move != "stay":
        dx, dy = DEFAULT_MOVES[move]
        assert int(np.argmax(p)) == g.neighbour(cell, (dx, dy))
        assert p.max() > 0.4


def test_computed_outcomes_are_reproducible_and_seed_dependent():
    car = Bicycle(BicycleParams(noise_cov=np.diag([0.05, 0.05, 0.01, 0.05])))
    g = GridAbstraction(0, 10, 0, 10, 1.0)
    a = bicycle_outcomes(g, car, n_samples=300, seed=4)
    b = bicycle_outcomes(g, car, n_samples=300, seed=4)
    c = bicycle_outcomes(g, car, n_samples=300, seed=5)
    assert a == b and a != c
    for dist in a.values():
        assert sum(dist.values()) == pytest.approx(1.0, abs=1e-12)


def test_to_mdp_carries_labels_and_names():
    g = GridAbstraction(0, 3, 0, 1, 1.0)
    labels = [["s"], [], ["t"]]
    mdp = g.to_mdp(expert_outcomes(g.moves, 0.9, 0.0), labels=labels, initial=1)
    assert mdp.num_states == 3 and mdp.num_actions == 9
    assert mdp.labels[2] == frozenset({"t"}) and mdp.initial == 1
    assert mdp.action_names == g.move_names and mdp.state_names[0] == "c0_0"
    assert not mdp.available[0, g.move_index("w")] and mdp.available[0, g.move_index("e")]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"cell_size_m": 0.0}, "cell_size_m must be > 0 [m], got 0.0"),
        ({"x_max_m": 5.5}, "the x extent 5.5 m is not a whole number of cells of 1.0 m"),
        ({"x_max_m": -1.0}, "expected x_min_m < x_max_m and y_min_m < y_max_m"),
        ({"off_map": "wrap"}, "off_map must be one of ('block', 'stay'), got 'wrap'"),
        ({"moves": {"a": (1, 0), "b": (1, 0)}}, "moves 'a' and 'b' have the same offset (1, 0)"),
        ({"moves": {"a": (0.5, 0)}}, "move 'a' must be an integer pair (dx, dy), got (0.5, 0)"),
        ({"blocked": [99]}, "blocked cells must be indices in [0, 24], got [99]"),
        ({"blocked": np.zeros(3, bool)}, "a boolean blocked mask must have shape (25,), got (3,)"),
    ],
)
def test_bad_grid_input_raises_clear_errors(kwargs, message):
    args = {"x_min_m": 0.0, "x_max_m": 5.0, "y_min_m": 0.0, "y_max_m": 5.0, "cell_size_m": 1.0}
    args.update(kwargs)
    with pytest.raises(ModelError) as info:
        GridAbstraction(**args)
    assert message in str(info.value)


def test_bad_outcomes_and_dead_ends_raise_clear_errors():
    g = GridAbstraction(0, 2, 0, 2, 1.0)
    out = expert_outcomes(g.moves, 0.8, 0.1)
    with pytest.raises(ModelError, match="outcomes of move 'e' must sum to 1, got 0.5"):
        g.transitions({**out, "e": {(1, 0): 0.5}})
    with pytest.raises(ModelError, match=r"outcomes name unknown moves \['jump'\]"):
        g.transitions({**out, "jump": {(2, 0): 1.0}})
    with pytest.raises(ModelError, match="outcomes lack move 'stay'"):
        g.transitions({k: v for k, v in out.items() if k != "stay"})
    with pytest.raises(ModelError, match="expected 0 <= p_intended, p_stay and p_intended \\+ p_stay <= 1, got 0.9 and 0.2"):
        expert_outcomes(g.moves, 0.9, 0.2)
    one = GridAbstraction(0, 1, 0, 1, 1.0, moves={"e": (1, 0)}, off_map="block")
    with pytest.raises(ModelError, match=r"cell 0 \(0, 0\) has no available move under off_map='block'"):
        one.transitions(expert_outcomes(one.moves, 1.0, 0.0))
    with pytest.raises(ModelError, match=r"cell \(5, 0\) is outside the grid of 2 x 2 cells"):
        g.index(5, 0)
    with pytest.raises(ModelError, match="unknown move 'up'"):
        g.move_index("up")
    with pytest.raises(ModelError, match="step_s must be a positive whole multiple of dt_s = 0.1 s, got 0.25"):
        bicycle_outcomes(g, Bicycle(), step_s=0.25)


def _inside_length(p0, p1, lo, hi):
    """Length of segment p0 → p1 inside the box [lo, hi] (Liang–Barsky clipping), independent of the grid."""
    t0, t1 = 0.0, 1.0
    d = p1 - p0
    for k in range(2):
        if abs(d[k]) < 1e-12:
            if not (lo[k] <= p0[k] <= hi[k]):
                return 0.0
            continue
        a, b = (lo[k] - p0[k]) / d[k], (hi[k] - p0[k]) / d[k]
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    return max(0.0, t1 - t0) * float(np.hypot(*d))


@pytest.mark.parametrize("seed", range(4))
def test_no_jump_moves_are_unavailable_exactly_where_they_pass_over_a_masked_cell(seed):
    rng = np.random.default_rng(seed)
    moves = {"stay": (0, 0), "e3": (3, 0), "e3n": (3, 1), "n2": (0, 2), "e2n2": (2, 2), "w3s": (-3, -1)}
    g0 = GridAbstraction(0, 9, 0, 6, 1.0, moves=moves)
    mask = rng.random(g0.num_cells) < 0.25
    g = GridAbstraction(0, 9, 0, 6, 1.0, moves=moves, no_jump=[mask])
    T = g.transitions({m: {o: 1.0} for m, o in moves.items()})
    avail = (np.diff(T.indptr) > 0).reshape(g.num_cells, g.num_moves)
    checked = 0
    for s in range(g.num_cells):
        for a, (name, off) in enumerate(moves.items()):
            t = g.neighbour(s, off)
            if t < 0 or off == (0, 0):
                continue
            if mask[s] or mask[t]:
                assert avail[s, a], (s, name)  # starting or ending in the mask never forbids a move
                continue
            p0, p1 = np.array(g.centre(s)), np.array(g.centre(t))
            lengths = [_inside_length(p0, p1, np.array(g.centre(c)) - 0.5, np.array(g.centre(c)) + 0.5)
                       for c in np.flatnonzero(mask)]
            longest = max(lengths, default=0.0)
            if longest > 0.3:
                assert not avail[s, a], (s, name, longest)
                checked += 1
            elif longest == 0.0:
                assert avail[s, a], (s, name)
                checked += 1
    assert checked > 50
    # without the mask every in-grid move is available
    T0 = g0.transitions({m: {o: 1.0} for m, o in moves.items()})
    assert (np.diff(T0.indptr) > 0).sum() >= (np.diff(T.indptr) > 0).sum() + 1


def test_no_jump_mask_of_the_wrong_shape_is_refused():
    with pytest.raises(ModelError, match=r"no_jump mask must be a boolean array of shape \(6,\)"):
        GridAbstraction(0, 3, 0, 2, 1.0, no_jump=[np.zeros(5, dtype=bool)])
