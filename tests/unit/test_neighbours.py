"""Neighbour search against an O(n^2) brute force, with and without periodic axes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from engine.neighbours import PairSearch, Periodicity, find_pairs
from engine.workers import Workers


def brute_force(x, cutoff, lo=None, hi=None, periodic=None):
    """All-pairs O(n^2) search: ({(i, j): x_i - x_j (minimum image)} for i < j closer
    than cutoff, and the set of pairs within rounding of the cut-off itself)."""
    n, dim = x.shape
    d = x[:, None, :] - x[None, :, :]  # (n, n, dim)
    if periodic is not None:
        for a in range(dim):
            if periodic[a]:
                L = hi[a] - lo[a]
                # explicit minimum image over the three nearest copies
                cands = np.stack([d[..., a] - L, d[..., a], d[..., a] + L])
                d[..., a] = np.take_along_axis(cands, np.abs(cands).argmin(axis=0)[None], 0)[0]
    dist = np.sqrt(np.sum(d * d, axis=-1))
    upper = np.triu(np.ones((n, n), dtype=bool), k=1)
    inside = upper & (dist < cutoff)
    edge = upper & (np.abs(dist - cutoff) <= 1e-12 * max(1.0, cutoff))
    expected = {(int(i), int(j)): d[i, j] for i, j in zip(*np.nonzero(inside), strict=True)}
    on_cutoff = {(int(i), int(j)) for i, j in zip(*np.nonzero(edge), strict=True)}
    return expected, on_cutoff


def check_against_brute_force(x, cutoff, per=None):
    pairs = find_pairs(x, cutoff, per)
    if per is None:
        expected, on_cutoff = brute_force(x, cutoff)
    else:
        expected, on_cutoff = brute_force(x, cutoff, per.lo, per.hi, per.periodic)
    assert pairs.n == x.shape[0]
    assert np.all(pairs.i < pairs.j)
    got = list(zip(pairs.i.tolist(), pairs.j.tolist(), strict=True))
    assert len(got) == len(set(got)), "duplicate pairs"
    # A pair at exactly the cut-off (where every kernel vanishes) may go either way.
    assert set(expected) <= set(got) <= set(expected) | on_cutoff
    assert pairs.r_vec.shape == (len(got), x.shape[1])
    known = [k for k, key in enumerate(got) if key in expected]
    if known:
        want = np.array([expected[got[k]] for k in known])
        np.testing.assert_allclose(pairs.r_vec[known], want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(pairs.r, np.linalg.norm(pairs.r_vec, axis=1), rtol=1e-14, atol=0)
    assert np.all(pairs.r <= cutoff * (1 + 1e-12))
    return pairs


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_open_matches_brute_force(dim, seed):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1.0, 2.0, size=(300, dim))
    pairs = check_against_brute_force(x, 0.35)
    assert pairs.count > 50  # the test is not vacuous


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("seed", [0, 1])
def test_fully_periodic_matches_minimum_image(dim, seed):
    rng = np.random.default_rng(100 + seed)
    lo = np.array([-0.3, 0.2, 1.0][:dim])
    hi = lo + np.array([1.0, 1.4, 0.9][:dim])
    x = rng.uniform(lo, hi, size=(300, dim))
    per = Periodicity(lo=lo, hi=hi, periodic=np.ones(dim, dtype=bool))
    pairs = check_against_brute_force(x, 0.3, per)
    # some pairs really do wrap around (their raw separation exceeds the cut-off)
    raw = np.linalg.norm(x[pairs.i] - x[pairs.j], axis=1)
    assert np.any(raw > 0.3)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("axis", [0, 1])
def test_one_periodic_axis(dim, axis):
    rng = np.random.default_rng(7 + axis + dim)
    lo = np.array([0.0, -1.0, 0.5][:dim])
    hi = lo + np.array([1.2, 0.8, 1.1][:dim])
    x = rng.uniform(lo, hi, size=(300, dim))
    periodic = np.zeros(dim, dtype=bool)
    periodic[axis] = True
    per = Periodicity(lo=lo, hi=hi, periodic=periodic)
    pairs = check_against_brute_force(x, 0.3, per)
    raw = x[pairs.i] - x[pairs.j]
    wrapped = np.abs(raw[:, axis]) > 0.3
    assert wrapped.any()
    # non-periodic axes are never wrapped
    for a in range(dim):
        if a != axis:
            np.testing.assert_array_equal(pairs.r_vec[:, a], raw[:, a])


def test_periodic_box_smaller_than_data_on_open_axis():
    """Points far outside [lo, hi) along a non-periodic axis are not wrapped there."""
    lo, hi = np.array([0.0, 0.0]), np.array([1.0, 1.0])
    per = Periodicity(lo=lo, hi=hi, periodic=np.array([True, False]))
    rng = np.random.default_rng(3)
    x = np.column_stack([rng.uniform(0.0, 1.0, 200), rng.uniform(-3.0, 5.0, 200)])
    check_against_brute_force(x, 0.25, per)


@pytest.mark.parametrize("split", [False, True], ids=["one_tree", "two_slabs"])
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("periodic_axis", [None, 0])
def test_pair_search_gives_every_pair_but_fixed_fixed_ones(dim, periodic_axis, split):
    """PairSearch (the step's search) finds the brute force's pairs less those between two
    fixed particles, over several steps with the fixed ones still and the others moving,
    and after a fixed particle has been moved (its cached tree must then be rebuilt);
    with one tree, and cut into two slabs searched in two threads (not periodic scenes)."""
    rng = np.random.default_rng(11 + dim)
    lo, hi = np.zeros(dim), np.full(dim, 1.5)
    periodic = np.zeros(dim, dtype=bool)
    if periodic_axis is not None:
        periodic[periodic_axis] = True
    per = Periodicity(lo=lo, hi=hi, periodic=periodic)
    x = rng.uniform(lo, hi, size=(400, dim))
    fixed = rng.random(400) < 0.4
    search = PairSearch(0.3, per, Workers(2), split_min=1 if split else 10**9)
    for step in range(4):
        if step == 3:
            moved = np.flatnonzero(fixed)[:5]  # walls do not move, but if they did
            x[moved] = per.wrap(x[moved] + 0.05)
        else:
            x[~fixed] = per.wrap(x[~fixed] + rng.normal(0.0, 0.02, size=(int((~fixed).sum()), dim)))
        pairs = search.pairs(x, fixed)
        expected, on_cutoff = brute_force(x, 0.3, lo, hi, periodic)
        expected = {k: v for k, v in expected.items() if not (fixed[k[0]] and fixed[k[1]])}
        got = list(zip(pairs.i.tolist(), pairs.j.tolist(), strict=True))
        assert np.all(pairs.i < pairs.j) and len(got) == len(set(got))
        assert set(expected) <= set(got) <= set(expected) | on_cutoff
        assert not np.any(fixed[pairs.i] & fixed[pairs.j])
        known = [k for k, key in enumerate(got) if key in expected]
        np.testing.assert_allclose(pairs.r_vec[known], [expected[got[k]] for k in known], rtol=0, atol=1e-12)
        np.testing.assert_allclose(pairs.r, np.linalg.norm(pairs.r_vec, axis=1), rtol=1e-14, atol=0)
        assert sum(fixed[i] != fixed[j] for i, j in got) > 20  # fixed-moving pairs are there


def test_no_pairs():
    x = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    pairs = find_pairs(x, 0.5)
    assert pairs.count == 0
    assert pairs.r_vec.shape == (0, 2)
    assert pairs.r.shape == (0,)


def test_pair_just_inside_cutoff_included_and_beyond_excluded():
    x = np.array([[0.0, 0.0], [0.5 + 1e-9, 0.0], [0.0, 0.5 - 1e-9]])
    pairs = find_pairs(x, 0.5)
    got = set(zip(pairs.i.tolist(), pairs.j.tolist(), strict=True))
    assert got == {(0, 2)}


def test_wrap_stays_in_half_open_box():
    """Periodicity.wrap promises positions in [lo, hi) along periodic axes. A
    coordinate a hair below lo must not land exactly on hi."""
    lo, hi = np.array([0.0, 0.0]), np.array([1.0, 1.0])
    per = Periodicity(lo=lo, hi=hi, periodic=np.array([True, True]))
    x = np.array([[-1e-17, 0.5], [0.5, 0.5], [1.0 + 0.25, -0.25]])
    wrapped = per.wrap(x.copy())
    np.testing.assert_allclose(wrapped[1:], [[0.5, 0.5], [0.25, 0.75]], rtol=0, atol=1e-15)
    assert np.all(wrapped >= lo) and np.all(wrapped < hi), wrapped


def test_find_pairs_accepts_wrapped_positions():
    """What the step does after moving: wrap, then search. A particle that moved a
    hair below lo must not make the next neighbour search fail."""
    lo, hi = np.array([0.0, 0.0]), np.array([1.0, 1.0])
    per = Periodicity(lo=lo, hi=hi, periodic=np.array([True, True]))
    x = per.wrap(np.array([[-1e-17, 0.5], [0.05, 0.5], [0.95, 0.5]]))
    pairs = find_pairs(x, 0.15, per)
    got = set(zip(pairs.i.tolist(), pairs.j.tolist(), strict=True))
    assert got == {(0, 1), (0, 2), (1, 2)}


points_2d = st.integers(min_value=2, max_value=60).flatmap(
    lambda n: st.lists(
        st.tuples(st.floats(0.0, 0.999, allow_nan=False), st.floats(0.0, 0.999, allow_nan=False)),
        min_size=n,
        max_size=n,
    )
)


@settings(deadline=None, max_examples=30)
@given(
    pts=points_2d,
    cutoff=st.floats(0.05, 0.45),
    periodic=st.sampled_from([None, (True, True), (True, False), (False, True)]),
)
def test_property_matches_brute_force_2d(pts, cutoff, periodic):
    x = np.asarray(pts, dtype=float)
    per = None
    if periodic is not None:
        per = Periodicity(lo=np.zeros(2), hi=np.ones(2), periodic=np.asarray(periodic))
    check_against_brute_force(x, cutoff, per)


@settings(deadline=None, max_examples=30)
@given(
    n=st.integers(min_value=2, max_value=60),
    seed=st.integers(0, 2**32 - 1),
    cutoff=st.floats(0.1, 0.45),
    periodic=st.tuples(st.booleans(), st.booleans(), st.booleans()),
)
def test_property_matches_brute_force_3d(n, seed, cutoff, periodic):
    rng = np.random.default_rng(seed)
    lo = np.array([-0.5, 0.0, 2.0])
    hi = lo + 1.0
    x = rng.uniform(lo, hi, size=(n, 3))
    per = Periodicity(lo=lo, hi=hi, periodic=np.asarray(periodic)) if any(periodic) else None
    check_against_brute_force(x, cutoff, per)
