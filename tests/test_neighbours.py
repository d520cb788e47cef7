"""Cell-list neighbour search against the O(N^2) brute force."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from sphframe.kernel import kernel_values
from sphframe.neighbours import Neighbours, Space

H = 0.04


def random_points(n, extent, seed):
    return np.random.default_rng(seed).uniform(0.0, 1.0, (n, 2)) * np.asarray(extent)


def check_against_brute_force(nb, x, n_query, h, period, brute_force, pairs_of):
    expected = brute_force(x, n_query, h, period)
    got = pairs_of(nb)
    missing = set(expected) - set(got)
    extra = set(got) - set(expected)
    assert not missing, f"{len(missing)} pairs missed, e.g. {sorted(missing)[:3]}"
    assert not extra, f"{len(extra)} spurious pairs, e.g. {sorted(extra)[:3]}"
    assert nb.n_pairs == len(expected) == nb.offsets[-1]
    assert nb.offsets.shape == (n_query + 1,)
    assert np.all(np.diff(nb.offsets) >= 0)
    ks = np.array([got[p] for p in expected])
    r_exp = np.array([expected[p] for p in expected])
    # r_ij = x_i - x_j (minimum image)
    np.testing.assert_allclose(nb.rx[ks], r_exp[:, 0], rtol=0, atol=1e-14)
    np.testing.assert_allclose(nb.ry[ks], r_exp[:, 1], rtol=0, atol=1e-14)
    w, f = kernel_values(np.hypot(r_exp[:, 0], r_exp[:, 1]), h)
    np.testing.assert_allclose(nb.w[ks], w, rtol=1e-12, atol=0)
    np.testing.assert_allclose(nb.f[ks], f, rtol=1e-12, atol=0)
    # no self pairs
    rows = np.repeat(np.arange(n_query), np.diff(nb.offsets))
    assert not np.any(nb.j == rows)
    return expected


def test_open_box_matches_brute_force(brute_force, pairs_of):
    extent = (1.0, 0.7)
    x = random_points(400, extent, seed=1)
    space = Space(lo=np.zeros(2), hi=np.array(extent), period=np.zeros(2))
    nb = Neighbours(space, H).build(x, x.shape[0])
    check_against_brute_force(nb, x, x.shape[0], H, (0.0, 0.0), brute_force, pairs_of)


@pytest.mark.parametrize("period", [(1.0, 0.0), (0.0, 0.7), (1.0, 0.7)])
def test_periodic_box_matches_minimum_image_brute_force(period, brute_force, pairs_of):
    extent = (1.0, 0.7)
    x = random_points(400, extent, seed=2)
    space = Space(lo=np.zeros(2), hi=np.array(extent), period=np.array(period))
    nb = Neighbours(space, H).build(x, x.shape[0])
    expected = check_against_brute_force(nb, x, x.shape[0], H, period, brute_force, pairs_of)
    # pairs across the periodic sides exist and are found: |x_i - x_j| > 2h on that axis
    for k in range(2):
        if period[k] > 0:
            across = [p for p in expected if abs(x[p[0], k] - x[p[1], k]) > 2 * H]
            assert len(across) > 10
            for i, j in across:
                assert abs(expected[(i, j)][k]) < 2 * H


def test_particles_on_the_periodic_seam(brute_force, pairs_of):
    # particles exactly at lo and just below lo + period are within 2h of each other
    x = np.array([[0.0, 0.3], [1.0 - 1e-12, 0.3], [0.5, 0.3], [0.99, 0.31], [0.01, 0.29]])
    space = Space(lo=np.zeros(2), hi=np.array([1.0, 0.7]), period=np.array([1.0, 0.0]))
    nb = Neighbours(space, H).build(x, x.shape[0])
    exp = check_against_brute_force(nb, x, x.shape[0], H, (1.0, 0.0), brute_force, pairs_of)
    assert (0, 1) in exp and (3, 4) in exp and (0, 2) not in exp


def test_only_first_n_query_are_rows(brute_force, pairs_of):
    x = random_points(400, (1.0, 1.0), seed=4)
    nq = 150
    space = Space(lo=np.zeros(2), hi=np.ones(2), period=np.zeros(2))
    nb = Neighbours(space, H).build(x, nq)
    assert nb.n_query == nq
    check_against_brute_force(nb, x, nq, H, (0.0, 0.0), brute_force, pairs_of)
    # neighbours range over every particle, not only the query ones
    assert nb.j.max() >= nq
    assert nb.j.min() >= 0 and nb.j.max() < x.shape[0]


def test_capacity_regrow_gives_exact_lists(brute_force, pairs_of):
    x = random_points(300, (1.0, 1.0), seed=5)
    space = Space(lo=np.zeros(2), hi=np.ones(2), period=np.ones(2))
    nb = Neighbours(space, H, cap=4)
    nb.build(x, x.shape[0])
    assert nb.n_regrows >= 1
    counts = np.diff(nb.offsets)
    assert counts.max() > 4          # the lists really exceeded the initial capacity
    assert nb.cap >= counts.max()
    check_against_brute_force(nb, x, x.shape[0], H, (1.0, 1.0), brute_force, pairs_of)
    # a rebuild that fits needs no further growth and gives the same lists
    regrows = nb.n_regrows
    nb.build(x, x.shape[0])
    assert nb.n_regrows == regrows
    assert nb.n_builds == 2
    check_against_brute_force(nb, x, x.shape[0], H, (1.0, 1.0), brute_force, pairs_of)


@pytest.mark.parametrize("cap", [0, -3, 2.5, True])
def test_capacity_must_be_a_positive_integer(cap):
    space = Space(lo=np.zeros(2), hi=np.ones(2), period=np.zeros(2))
    with pytest.raises(ValueError, match=r"cap .* integer >= 1"):
        Neighbours(space, H, cap=cap)


@pytest.mark.parametrize("chunks", [1, 2])
@pytest.mark.parametrize("slack", [-1, 0, 1])
def test_candidate_room_at_the_chunk_total(slack, chunks, brute_force, pairs_of):
    # the search writes every scanned particle into its chunk's next slot, so a chunk
    # whose candidates fill its room exactly must still be caught (its last slot is
    # scratch), and the lists stay exact when the room is one below, equal to or one
    # above what each chunk needs; with two chunks the second one's candidates move down
    # to close the gap left by the first one's room
    x = random_points(600, (1.0, 1.0), seed=11)
    space = Space(lo=np.zeros(2), hi=np.ones(2), period=np.zeros(2))
    nb = Neighbours(space, H)
    nb.chunks = chunks
    nb.build(x, 600)
    rows = nb._row_chunks(600)
    assert rows.shape[0] - 1 == chunks
    totals = np.diff(nb.cand_offsets[rows])
    nb._cand_est = totals + slack
    regrows = nb.n_regrows
    nb.build(x, 600)
    assert (nb.n_regrows > regrows) == (slack <= 0)
    check_against_brute_force(nb, x, 600, H, (0.0, 0.0), brute_force, pairs_of)


def test_the_candidate_buffer_holds_what_the_search_found():
    # the first search sizes each chunk's room from the per-row capacity, then keeps only
    # a quarter more than it found: no buffer of rows x capacity stays behind
    x = random_points(2000, (1.0, 1.0), seed=12)
    space = Space(lo=np.zeros(2), hi=np.ones(2), period=np.ones(2))
    nb = Neighbours(space, H, cap=200).build(x, 2000)
    m = nb.cand_offsets[-1]
    assert nb.cap * 2000 > 2 * m                # the first search's room was far larger
    assert m < nb._nbr.shape[0] == nb._cand_est.sum() <= 1.25 * m + 64


def test_rebuild_with_a_different_query_count(brute_force, pairs_of):
    x = random_points(300, (1.0, 1.0), seed=6)
    space = Space(lo=np.zeros(2), hi=np.ones(2), period=np.zeros(2))
    nb = Neighbours(space, H)
    nb.build(x, 300)
    nb.build(x, 120)
    check_against_brute_force(nb, x, 120, H, (0.0, 0.0), brute_force, pairs_of)
    nb.build(x, 300)
    check_against_brute_force(nb, x, 300, H, (0.0, 0.0), brute_force, pairs_of)


def test_sort_order_groups_particles_by_cell():
    x = random_points(500, (1.0, 0.7), seed=7)
    space = Space(lo=np.zeros(2), hi=np.array([1.0, 0.7]), period=np.array([1.0, 0.0]))
    nb = Neighbours(space, H)
    order = nb.sort_order(x)
    assert order.dtype.kind == "i"
    assert np.array_equal(np.sort(order), np.arange(500))        # a permutation
    cells = nb.cell_ids(x)
    assert np.all(np.diff(cells[order]) >= 0)                     # grouped cell by cell
    assert len(np.unique(cells)) > 20
    # stable: inside a cell the original order is kept
    for c in np.unique(cells):
        members = order[cells[order] == c]
        assert np.all(np.diff(members) > 0)
    # the cell of a particle is floor((x - lo) / cell size) with cells at least 2h wide
    size = (space.hi - space.lo) / np.array([nb.ncx, nb.ncy])
    assert np.all(size >= 2 * H)
    ij = np.floor(x / size).astype(int)
    assert np.array_equal(cells, ij[:, 1] * nb.ncx + ij[:, 0])


def test_search_is_invariant_under_sorting(pairs_of):
    x = random_points(300, (1.0, 1.0), seed=8)
    space = Space(lo=np.zeros(2), hi=np.ones(2), period=np.ones(2))
    nb = Neighbours(space, H)
    order = nb.sort_order(x)
    a = set(pairs_of(nb.build(x, 300)))
    b = set(pairs_of(nb.build(x[order], 300)))
    assert len(a) > 1000
    assert {(int(order[i]), int(order[j])) for i, j in b} == a


@pytest.mark.parametrize("axis", [0, 1])
def test_periodic_axis_shorter_than_three_supports_raises(axis):
    h = 0.125                       # support 0.25: three supports = 0.75 (exact in binary)
    hi = np.array([2.0, 2.0])
    hi[axis] = 0.7
    period = np.zeros(2)
    period[axis] = 0.7
    with pytest.raises(ValueError, match="three kernel supports") as e:
        Neighbours(Space(lo=np.zeros(2), hi=hi, period=period), h)
    assert "xy"[axis] in str(e.value)
    # exactly three supports is enough; an open axis of any length is fine
    hi[axis] = period[axis] = 0.75
    Neighbours(Space(lo=np.zeros(2), hi=hi, period=period), h)
    Neighbours(Space(lo=np.zeros(2), hi=np.array([0.1, 0.1]), period=np.zeros(2)), h)


def test_wrap_maps_into_the_periodic_box():
    space = Space(lo=np.array([-1.0, 0.0]), hi=np.array([1.0, 1.0]),
                  period=np.array([2.0, 0.0]))
    x = np.array([[-1.5, 2.0], [1.25, -0.5], [3.0, 0.5], [0.5, 0.5]])
    space.wrap(x)
    np.testing.assert_allclose(x, [[0.5, 2.0], [-0.75, -0.5], [-1.0, 0.5], [0.5, 0.5]])


def test_parallel_build_matches_serial():
    x = random_points(600, (1.0, 1.0), seed=9)
    space = Space(lo=np.zeros(2), hi=np.ones(2), period=np.array([1.0, 0.0]))
    before = numba.get_num_threads()
    out = []
    try:
        for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(threads)
            nb = Neighbours(space, H, cap=8).build(x, 500)
            out.append([a.copy() for a in (nb.offsets, nb.j, nb.rx, nb.ry, nb.w, nb.f)])
    finally:
        numba.set_num_threads(before)
    for a, b in zip(*out, strict=True):
        assert np.array_equal(a, b)


def test_chunked_refresh_matches_one_chunk():
    """The pair refresh splits rows into chunks and closes the gaps between them in place:
    four chunks must give the one-chunk lists bit for bit (with a skin, so that chunks
    keep fewer pairs than their candidate slots)."""
    x = random_points(1500, (1.0, 1.0), seed=12)
    space = Space(lo=np.zeros(2), hi=np.ones(2), period=np.array([1.0, 1.0]))
    out = []
    for chunks in (1, 4):
        nb = Neighbours(space, H, skin=0.5 * H)
        nb.chunks = chunks
        nb.update(x, 1200)
        out.append([a.copy() for a in (nb.offsets, nb.j, nb.rx, nb.ry, nb.w, nb.f)])
    for a, b in zip(*out, strict=True):
        assert np.array_equal(a, b)


def test_verlet_update_gives_fresh_search_lists(brute_force, pairs_of):
    # particles drift in small steps across the periodic seam: each update must give the
    # exact lists of a fresh search, and the cell search must rerun only after a particle
    # has moved skin/2
    rng = np.random.default_rng(10)
    x = random_points(400, (1.0, 0.7), seed=10)
    period = (1.0, 0.7)
    space = Space(lo=np.zeros(2), hi=np.array([1.0, 0.7]), period=np.array(period))
    skin = 0.5 * H
    nb = Neighbours(space, H, skin=skin)
    nb.update(x, 400)
    assert nb.n_builds == 1
    vel = rng.normal(size=x.shape)
    vel /= np.abs(vel).max()
    step = 0.15 * skin                      # at most 0.15 skin per update and axis
    for _ in range(8):
        x = x + step * vel
        space.wrap(x)
        nb.update(x, 400)
        # the pair set of the O(N^2) search, and bit for bit the pair data of a fresh one
        assert set(pairs_of(nb)) == set(brute_force(x, 400, H, period))
        fresh = Neighbours(space, H).build(x, 400)
        assert set(pairs_of(fresh)) == set(pairs_of(nb))
        order = np.argsort(nb.j + 400 * np.repeat(np.arange(400), np.diff(nb.offsets)))
        order_f = np.argsort(fresh.j + 400 * np.repeat(np.arange(400), np.diff(fresh.offsets)))
        for name in ("j", "rx", "ry", "w", "f"):
            assert np.array_equal(getattr(nb, name)[order], getattr(fresh, name)[order_f])
        assert np.array_equal(nb.offsets, fresh.offsets)
    # moved up to 8 * 0.15 * sqrt(2) skin = 1.7 skin: several searches, far fewer than 9
    assert 2 <= nb.n_builds <= 6


def _drift(nb, x, vel, step, updates, resort_every, brute_force=None, pairs_of=None):
    """Move ``x`` by ``step * vel`` per update, invalidating every ``resort_every`` updates
    (the re-sort); the lists after every update, copied."""
    out = []
    period = tuple(nb.space.period)
    for u in range(updates):
        if u and u % resort_every == 0:
            nb.invalidate()
        x = x + step * vel
        nb.space.wrap(x)
        nb.update(x, x.shape[0])
        if brute_force is not None and u % 7 == 0:
            assert set(pairs_of(nb)) == set(brute_force(x, x.shape[0], H, period))
        out.append([a.copy() for a in (nb.offsets, nb.j, nb.rx, nb.ry, nb.w, nb.f)])
    return out


def test_adaptive_skin_shrinks_for_slow_particles_and_keeps_the_lists(brute_force, pairs_of):
    """Particles that move little between the re-sorts' forced searches get a narrow skin
    (fewer candidates to refresh), and every update's lists equal the fixed skin's bit for
    bit, searches at the same updates; a fast flow keeps the full skin."""
    rng = np.random.default_rng(21)
    x = random_points(600, (1.0, 1.0), seed=21)
    vel = rng.normal(size=x.shape)
    vel /= np.abs(vel).max()
    skin = 0.5 * H
    lists, nbs = [], []
    for adaptive in (False, True):
        space = Space(lo=np.zeros(2), hi=np.ones(2), period=np.ones(2))
        nb = Neighbours(space, H, skin=skin, adaptive=adaptive)
        # 1e-4 skin per update and axis: the forced search every 10 updates comes first
        lists.append(_drift(nb, x, vel, 1e-4 * skin, 60, 10,
                            brute_force if adaptive else None, pairs_of))
        nbs.append(nb)
    fixed, adapt = nbs
    assert adapt.skin_now == pytest.approx(0.1 * skin)
    assert fixed.skin_now == skin
    assert adapt.n_builds == fixed.n_builds == 6
    assert adapt.cand_offsets[-1] < 0.75 * fixed.cand_offsets[-1]
    for a, b in zip(*lists, strict=True):
        for u, v in zip(a, b, strict=True):
            assert np.array_equal(u, v)
    # moving 0.15 skin per update: the displacement, not the re-sort, triggers the searches
    space = Space(lo=np.zeros(2), hi=np.ones(2), period=np.ones(2))
    nb = Neighbours(space, H, skin=skin, adaptive=True)
    _drift(nb, x, vel, 0.15 * skin, 40, 10, brute_force, pairs_of)
    assert nb.skin_now == skin


def test_invalidate_forces_a_search_and_skin_zero_always_searches():
    x = random_points(200, (1.0, 1.0), seed=11)
    space = Space(lo=np.zeros(2), hi=np.ones(2), period=np.zeros(2))
    nb = Neighbours(space, H, skin=0.4 * H)
    nb.update(x, 200)
    nb.update(x, 200)
    assert nb.n_builds == 1 and nb.n_updates == 2
    nb.invalidate()
    nb.update(x, 200)
    assert nb.n_builds == 2
    nb0 = Neighbours(space, H)
    nb0.update(x, 200)
    nb0.update(x, 200)
    assert nb0.n_builds == 2


def test_negative_skin_is_rejected():
    space = Space(lo=np.zeros(2), hi=np.ones(2), period=np.zeros(2))
    with pytest.raises(ValueError, match="skin must be a finite length >= 0, got -0.1"):
        Neighbours(space, H, skin=-0.1)


def test_neighbour_indices_are_unsigned():
    x = random_points(200, (1.0, 1.0), seed=12)
    space = Space(lo=np.zeros(2), hi=np.ones(2), period=np.zeros(2))
    nb = Neighbours(space, H).build(x, 200)
    assert nb.j.dtype == np.uint32


@pytest.mark.parametrize("period", [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (1.0, 0.9, 0.8)])
def test_3d_candidates_are_every_particle_within_the_search_radius(period):
    """The 3D search skips the cells of its 5^3 scan that lie beyond the radius; the
    candidates must still be every particle within 2h + skin (minimum image), including
    particles past an open side, which the search files in the end cells."""
    ext = np.array([1.0, 0.9, 0.8])
    rng = np.random.default_rng(13)
    x = rng.uniform(0.0, 1.0, (1500, 3)) * ext
    per = np.array(period)
    # small clusters outside the open sides, farther than the radius (0.125) from the
    # box: the search files them in the end cells, whose slabs they lie beyond
    for k in range(3):
        if per[k] == 0.0:
            x[k * 10:k * 10 + 5, k] = ext[k] + 0.13 + 0.002 * np.arange(5)
            x[k * 10 + 5:k * 10 + 10, k] = -0.13 - 0.002 * np.arange(5)
    h, skin = 0.05, 0.025
    nb = Neighbours(Space(lo=np.zeros(3), hi=ext, period=per), h, skin=skin).build(x, 1500)
    assert nb.sub == 2 and min(nb.ncx, nb.ncy, nb.ncz) >= 5
    d = x[:, None, :] - x[None, :, :]
    for k in range(3):
        if per[k] > 0:
            d[..., k] -= per[k] * np.round(d[..., k] / per[k])
    r2 = (d * d).sum(axis=2)
    np.fill_diagonal(r2, np.inf)
    radius2 = (2 * h + skin) ** 2
    for i in range(1500):
        got = np.sort(nb.cand_j[nb.cand_offsets[i]:nb.cand_offsets[i + 1]].astype(np.int64))
        np.testing.assert_array_equal(got, np.nonzero(r2[i] < radius2)[0])



@pytest.mark.parametrize("dim,period", [(2, (1.0, 0.0)), (3, (1.0, 0.0, 0.8)),
                                        (3, (0.0, 0.9, 0.0))])
def test_candidates_come_in_the_scan_order(dim, period):
    """The search reads only the cells the radius reaches, in runs of contiguous memory;
    the candidates must still come in the order of the full cell-by-cell scan (layer,
    row, cell in x, then cell order), because the pair sums, and so a run's last bits,
    follow it."""
    ext = np.array([1.0, 0.9, 0.8][:dim])
    rng = np.random.default_rng(21)
    n = 700 if dim == 2 else 1500
    x = rng.uniform(0.0, 1.0, (n, dim)) * ext
    per = np.array(period)
    h, skin = 0.05, 0.025
    nb = Neighbours(Space(lo=np.zeros(dim), hi=ext, period=per), h, skin=skin).build(x, n)
    nc = [nb.ncx, nb.ncy, nb.ncz][:dim]
    flat = nb.cell_ids(x)
    cells = np.stack([flat % nb.ncx, (flat // nb.ncx) % nb.ncy, flat // (nb.ncx * nb.ncy)],
                     axis=1)[:, :dim]
    rank = np.empty(n, dtype=np.int64)
    rank[nb.sort_order(x)] = np.arange(n)
    checked = 0
    for i in range(n):
        got = nb.cand_j[nb.cand_offsets[i]:nb.cand_offsets[i + 1]].astype(np.int64)
        # each candidate's cell offset from i's, unwrapped on periodic axes (one image
        # reaches it: an axis holds at least 2 sub + 2 cells)
        off = cells[got] - cells[i]
        for k in range(dim):
            if per[k] > 0:
                off[:, k] -= nc[k] * np.round(off[:, k] / nc[k]).astype(np.int64)
        assert np.all(np.abs(off) <= nb.sub)
        keys = [off[:, 2]] if dim == 3 else []
        order = np.lexsort((rank[got], off[:, 0], off[:, 1], *keys))
        np.testing.assert_array_equal(order, np.arange(got.size))
        checked += got.size
    assert checked > n * 10

def _pair_set_nd(x, n_query, h, period):
    """``{(i, j)}`` within 2h (minimum image), any dimension, O(N^2)."""
    d = x[:n_query, None, :] - x[None, :, :]
    for k in range(x.shape[1]):
        if period[k] > 0:
            d[..., k] -= period[k] * np.round(d[..., k] / period[k])
    r2 = (d * d).sum(axis=2)
    r2[np.arange(n_query), np.arange(n_query)] = np.inf
    i, j = np.nonzero(r2 < (2 * h) ** 2)
    return set(zip(i.tolist(), j.tolist(), strict=True))


@pytest.mark.parametrize("dim", [2, 3])
def test_relative_trigger_keeps_every_pair_and_searches_less(dim):
    """With ``trigger="relative"`` a search is skipped while no two particles that may now
    be neighbours have moved by the skin relative to each other. Particles carried by a
    smooth flow (a rigid drift across the periodic seams plus a weak shear) and a jitter,
    with one pair driven straight at each other: every update must hold exactly the pairs
    within 2h, and the relative trigger must search less often than ``max``."""
    rng = np.random.default_rng(21 + dim)
    ext = np.array([1.0, 0.8, 0.9][:dim])
    period = np.array([1.0, 0.0, 0.9][:dim])
    n = 700 if dim == 2 else 900
    h = 0.04 if dim == 2 else 0.06
    skin = 0.5 * h
    x0 = rng.uniform(0.0, 1.0, (n, dim)) * ext
    # two particles on a collision course, far apart at first
    x0[0] = 0.3 * ext
    x0[1] = 0.3 * ext
    x0[1, 1] += 2.5 * h + 0.2 * h                    # not a candidate of the first list
    space = Space(lo=np.zeros(dim), hi=ext, period=period)
    counts = {}
    for trigger in ("max", "relative"):
        nb = Neighbours(space, h, skin=skin, trigger=trigger)
        x = x0.copy()
        nb.update(x, n)
        for step in range(12):
            v = np.zeros_like(x)
            v[:, 0] = 1.0                               # rigid drift along x
            v[:, 0] += 0.5 * (x[:, 1] - 0.4) / ext[1]    # and a weak shear
            x = x + 0.15 * skin * v + 0.01 * skin * rng.normal(size=x.shape)
            if step < 3:                                 # closes in by 0.8 skin an update
                x[0, 1] += 0.4 * skin
                x[1, 1] -= 0.4 * skin
            space.wrap(x)
            nb.update(x, n)
            got = {(i, int(nb.j[k])) for i in range(n)
                   for k in range(nb.offsets[i], nb.offsets[i + 1])}
            assert got == _pair_set_nd(x, n, h, period), (trigger, step)
        counts[trigger] = nb.n_builds
    assert counts["relative"] < counts["max"], counts


def test_bad_trigger_is_named():
    space = Space(lo=np.zeros(2), hi=np.ones(2), period=np.zeros(2))
    with pytest.raises(ValueError, match="trigger must be one of max, relative, got 'often'"):
        Neighbours(space, H, trigger="often")
