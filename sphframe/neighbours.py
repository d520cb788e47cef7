"""Cell-list neighbour search producing CSR neighbour lists with per-pair geometry.

Only the first ``n_query`` particles (the fluid, stored first) get a list; their
neighbours ``j`` range over every particle (fluid and wall). Each pair stores the
separation ``r_ij = x_i - x_j`` (minimum image on periodic axes), the kernel value ``W_ij``
and ``F_ij = (dW/dr)/r``, so that every operator reads the pair once without recomputing
the square root. Self pairs are not stored: ``W(0)`` is added where a sum needs it.

The dimension is that of the positions (``x`` (n, 2) or (n, 3)); the same kernels serve
both: a 2D search scans one layer of cells in z and stores no z separations (``rz`` is
then :data:`sphframe.pairs.NO_Z`, an empty 2D array whose type makes every pair kernel
compile a 2D version without z terms).

Periodicity is a value (``Space.period``; zero on an open axis), never a branch in the
physics kernels. A list that would exceed its capacity is regrown, never truncated.

Neighbour indices ``j`` are unsigned (``uint32``): a kernel indexing an array with them
skips numba's negative-index test on every access (pair sums 15-25 % faster, measured),
and they take half the memory.

Verlet skin: the cell search collects *candidates* within ``2h + skin`` (a CSR list of
indices only); each evaluation then recomputes ``r_ij``, ``W_ij`` and ``F_ij`` for the
candidates in one pass and keeps the pairs within ``2h``, so the lists every consumer
reads are exactly those of a fresh search. :meth:`Neighbours.update` repeats the cell
search only when some particle has moved more than ``skin / 2`` since the last one (two
particles can then close in by at most ``skin``). With ``skin = 0`` every update is a
fresh search.

Relative trigger (``trigger="relative"``; the default ``"max"`` is the rule above). A
pair missing from the candidates was at least ``2h + skin`` apart at the search; to be
within ``2h`` now its two particles must have moved by more than ``skin`` *relative to
each other*. Two particles within ``2h`` now lie in one block of ``3^dim`` neighbouring
cells at least ``2h`` wide, binned at the current positions; so if, in every such block,
the box that bounds its particles' displacements since the search has a diagonal no
longer than the skin, no pair is missing and the search is skipped (the search runs
only when neither this bound nor ``max``'s proves the candidates complete). In a smooth
flow neighbours move together: Taylor-Green at CFL 0.25 searches 0.59 / 0.38 / 0.15
times a step at nx = 50 / 100 / 200 against 0.78 / 0.88 / 0.55 under ``max``, whose
``2 max |d|`` is the bound for two particles moving in opposite directions; abc-flow
at 32^3, whose velocity changes across a block as much as it is, gains nothing (1.00
against 1.05). The lists hold the same pairs either way, but a skipped search keeps
the order of the earlier one, so the pair sums, and a run's last bits, depend on the
trigger; ``max`` stays the default so that the validated figures keep their bits
(``Simulation.neighbour_trigger``).

Adaptive skin (``adaptive=True``, what :func:`sphframe.build.build` asks for). The cells
are sized once, for the largest skin, and scanned in a fixed order; the candidate radius
``2h + skin_now`` can then be anything up to it, and the refresh keeps the same pairs in
the same order whatever ``skin_now`` a search used: the skin changes the cost, not the
lists. A wide skin pays in the refresh, which tests ``(2h + skin)^dim`` worth of
candidates at every update (in 3D, twice the pairs at the full skin of ``h / 2``). Where
something else forces a search at regular intervals (the particles' re-sort invalidates
the candidates), a skin wider than the particles move between two forced searches buys
nothing. So at every search the skin becomes the least of :data:`SKIN_FRACTIONS` of the
largest that covers three times (:data:`SKIN_MARGIN`) the displacement expected before
the next forced search (the largest displacement per update seen since the last search,
times the updates between the last two forced searches), or the largest if none does. The
choice depends on the positions alone, never on a timer, so a run is reproducible bit for
bit; and as long as the particles keep within it, the searches happen at the same updates
as with the fixed skin, so the results are those of the fixed skin bit for bit (a drop at
rest, say, refreshes half the candidates in 3D). A flow fast enough to trigger searches
by itself keeps the full skin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from .kernel import SUPPORT, normalisation, w_and_f_scaled
from .pairs import NO_Z  # noqa: F401  (``rz`` in 2D; re-exported)


@dataclass
class Space:
    """Where particles live: a box ``[lo, hi]`` and which axes wrap around.

    ``period[k] > 0`` makes axis ``k`` periodic with that length (and ``hi - lo`` must
    equal it); zero means open (walls or nothing). ``lo``/``hi`` bound the cells, so on open
    axes they include the wall layers.
    """

    lo: np.ndarray
    hi: np.ndarray
    period: np.ndarray

    def wrap(self, x: np.ndarray) -> None:
        """Map positions on periodic axes back into ``[lo, lo + period)`` in place."""
        _wrap(x, self.lo, self.period)


@nb.njit(cache=True)
def _wrap(x, lo, period):
    for k in range(x.shape[1]):
        p = period[k]
        if p > 0.0:
            for i in range(x.shape[0]):
                y = (x[i, k] - lo[k]) % p
                x[i, k] = lo[k] + y


@nb.njit(cache=True)
def _cell_of(x, lo, inv, ncx, ncy, ncz, out, zmark=NO_Z):
    """The cell of each particle (``zmark``: a 1D array in 3D, :data:`NO_Z` in 2D, the
    marker the kernels specialise on)."""
    three = zmark.ndim == 1
    for i in range(x.shape[0]):
        cx = int(math.floor((x[i, 0] - lo[0]) * inv[0]))
        cy = int(math.floor((x[i, 1] - lo[1]) * inv[1]))
        cx = min(max(cx, 0), ncx - 1)
        cy = min(max(cy, 0), ncy - 1)
        cz = 0
        if three:
            cz = min(max(int(math.floor((x[i, 2] - lo[2]) * inv[2])), 0), ncz - 1)
        out[i] = (cz * ncy + cy) * ncx + cx


@nb.njit(cache=True)
def _counting_sort(cell, ncells, start, order):
    """Stable counting sort: ``order`` lists particles cell by cell; ``start`` is CSR."""
    start[:] = 0
    for i in range(cell.shape[0]):
        start[cell[i] + 1] += 1
    for c in range(ncells):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    for i in range(cell.shape[0]):
        c = cell[i]
        order[fill[c]] = i
        fill[c] += 1


@nb.njit(cache=True, inline="always")
def _neighbour_cell(c, nc, periodic, period):
    """``(cell, image shift, exists)`` of cell index ``c`` along an axis of ``nc`` cells:
    past either end it wraps with the shift of one period on a periodic axis, and does
    not exist on an open one."""
    if c < 0:
        return (c + nc, -period, True) if periodic else (c, 0.0, False)
    if c >= nc:
        return (c - nc, period, True) if periodic else (c, 0.0, False)
    return c, 0.0, True


@nb.njit(cache=True, inline="always")
def _gap2(p, c, nc, lo, width, shift, periodic):
    """Squared distance from coordinate ``p`` to the slab of cell ``c`` (of ``nc``, each
    ``width`` wide from ``lo``) seen through the image ``shift``; a lower bound, never
    more than the distance to any particle the cell holds. On an open axis the end cells
    also hold whatever lies past the box (the search clamps it into them), so their outer
    side is open. The slab is widened by a millionth of a cell for the rounding of the
    cell index."""
    a = lo + c * width + shift
    b = a + width
    eps = 1e-6 * width
    g = 0.0
    if p < a - eps and (periodic or c > 0):
        g = a - eps - p
    elif p > b + eps and (periodic or c < nc - 1):
        g = p - b - eps
    return g * g


@nb.njit(cache=True)
def _sorted_coords(x, order, out):
    """``out[k, s] = x[order[s], k]``: the positions axis by axis in cell order, so that
    the search reads each run of cells as contiguous memory."""
    for s in range(order.shape[0]):
        j = order[s]
        for k in range(x.shape[1]):
            out[k, s] = x[j, k]


@nb.njit(cache=True, inline="always")
def _scan(xc, order, s, s1, xi, yi, zi, ex, sy, sz, three, r2max, nbr, base, cap, i, n,
          buf):
    """Append to row ``i`` (``n`` entries so far, from slot ``base``) every particle
    ``order[s:s1]`` within ``sqrt(r2max)``, seen through the image shifts ``ex, sy, sz``;
    returns the new count. Blocks of ``len(buf)``: the squared distances of a block in
    one loop over contiguous coordinates (``xc``, cell order), then the indices in a
    second: every one goes into the next slot, which advances only if it is kept (the
    test's outcome is random, so no branch on it). A block that could reach the row's
    last slot takes the guarded path, where that slot is scratch and the count goes on."""
    nb_ = buf.shape[0]
    while s < s1:
        m = min(s1 - s, nb_)
        for q in range(m):
            rx = xi - (xc[0, s + q] + ex)
            ry = yi - (xc[1, s + q] + sy)
            r2 = rx * rx + ry * ry
            if three:
                rz = zi - (xc[2, s + q] + sz)
                r2 += rz * rz
            buf[q] = r2
        if n + m < cap:
            slot = np.uint64(base + n)
            for q in range(m):
                j = order[s + q]
                nbr[slot] = j
                slot += np.uint64((buf[q] < r2max) & (j != i))
            n = np.int64(slot) - base
        else:
            last = cap - 1
            for q in range(m):
                j = order[s + q]
                nbr[base + min(n, last)] = j
                n += (buf[q] < r2max) & (j != i)
        s += m
    return n


@nb.njit(parallel=True, cache=True)
def _candidates(x, xc, n_query, start, order, lo, inv, ncx, ncy, ncz, period, r2max,
                region, nbr, count, zmark, sub, chunk_start):
    """Indices within ``sqrt(r2max)`` of each query particle, written row after row into
    ``nbr``: the rows of chunk ``c`` fill ``nbr[region[c]:region[c + 1]]`` from its start,
    so a chunk's candidates end up contiguous, in row order, with no slack between rows.
    ``count`` holds each row's true length. A chunk whose rows hold ``region[c + 1] -
    region[c]`` or more has overflowed (its last slot is scratch, and its rows past the
    region all write there); the counts go on, so the caller knows the sizes it needs,
    regrows and repeats the search.

    The cells are scanned in a fixed order (layers, rows of cells, then particles in cell
    order; one layer in 2D); a neighbour cell reached across a periodic side carries the
    image shift of its particles, so the distance test needs no rounding. ``xc``: the
    positions in cell order (:func:`_sorted_coords`). ``zmark``: a 1D array in 3D,
    :data:`NO_Z` in 2D (numba compiles the 2D search without z code). ``sub``: cells per
    search radius (the scan covers ``sub`` cells each way). A layer or row of cells whose
    slab lies farther from the particle than the radius is skipped (:func:`_gap2`), and
    within a row only the cells that the radius reaches in x are read: the kept cells of
    a row seen through one image are one contiguous range of ``order``. Skipping cells
    that hold no candidate changes nothing, so the candidates and their order are those
    of the full scan. ``chunk_start``: contiguous blocks of rows, one per thread (each
    with its own scratch for :func:`_scan`).
    """
    three = zmark.ndim == 1
    per_x = period[0] > 0.0
    per_y = period[1] > 0.0
    per_z = three and period[2] > 0.0
    z0 = -sub if three else 0
    z1 = sub + 1 if three else 1
    wy = 1.0 / inv[1]
    wz = 1.0 / inv[2] if three else 0.0
    # the x range of a row is widened past the rounding of a cell index (a cell more is
    # harmless: its particles fail the distance test)
    margin = 2e-6 / inv[0]
    px = period[0]
    for c in nb.prange(chunk_start.shape[0] - 1):
        buf = np.empty(64)
        o = region[c]
        lim = region[c + 1]
        for i in range(chunk_start[c], chunk_start[c + 1]):
            xi = x[i, 0]
            yi = x[i, 1]
            zi = x[i, 2] if three else 0.0
            cx = min(max(int(math.floor((xi - lo[0]) * inv[0])), 0), ncx - 1)
            cy = min(max(int(math.floor((yi - lo[1]) * inv[1])), 0), ncy - 1)
            cz = min(max(int(math.floor((zi - lo[2]) * inv[2])), 0), ncz - 1) if three else 0
            if lim - o >= 1:
                base = o
                cap = lim - o
            else:                                   # overflowed: the last slot is scratch
                base = lim - 1
                cap = 1
            n = 0
            for dz in range(z0, z1):
                nz, sz, ok = _neighbour_cell(cz + dz, ncz, per_z, period[2] if three else 0.0)
                if not ok:
                    continue
                gz = _gap2(zi, nz, ncz, lo[2], wz, sz, per_z) if three else 0.0
                if gz >= r2max:
                    continue
                for dy in range(-sub, sub + 1):
                    ny, sy, ok = _neighbour_cell(cy + dy, ncy, per_y, period[1])
                    if not ok:
                        continue
                    gyz = gz + _gap2(yi, ny, ncy, lo[1], wy, sy, per_y)
                    if gyz >= r2max:
                        continue
                    row = (nz * ncy + ny) * ncx
                    # the cells the radius reaches, as unwrapped indices within the scan
                    ext = math.sqrt(r2max - gyz) + margin
                    a = max(int(math.floor((xi - ext - lo[0]) * inv[0])), cx - sub)
                    b = min(int(math.floor((xi + ext - lo[0]) * inv[0])), cx + sub)
                    if per_x:
                        if a < 0:               # past the low side: the images at -period
                            n = _scan(xc, order, start[row + a + ncx],
                                      start[row + min(b, -1) + ncx + 1], xi, yi, zi, -px,
                                      sy, sz, three, r2max, nbr, base, cap, i, n, buf)
                        c0 = max(a, 0)
                        c1 = min(b, ncx - 1)
                        if c0 <= c1:
                            n = _scan(xc, order, start[row + c0], start[row + c1 + 1], xi,
                                      yi, zi, 0.0, sy, sz, three, r2max, nbr, base, cap, i,
                                      n, buf)
                        if b >= ncx:            # past the high side: the images at +period
                            n = _scan(xc, order, start[row + max(a, ncx) - ncx],
                                      start[row + b - ncx + 1], xi, yi, zi, px, sy, sz,
                                      three, r2max, nbr, base, cap, i, n, buf)
                    else:
                        # on an open axis the end cells also hold what lies past the box
                        c0 = min(max(a, 0), ncx - 1)
                        c1 = max(min(b, ncx - 1), 0)
                        if c0 <= c1:
                            n = _scan(xc, order, start[row + c0], start[row + c1 + 1], xi,
                                      yi, zi, 0.0, sy, sz, three, r2max, nbr, base, cap, i,
                                      n, buf)
            count[i] = n
            o += n


@nb.njit(cache=True, inline="always")
def _min_image(d, period, half):
    """The separation ``d`` along an axis of ``period`` (0: open) by the nearest image
    (``half`` = period / 2; positions lie in the box, so one period corrects it)."""
    if period > 0.0:
        if d > half:
            return d - period
        if d < -half:
            return d + period
    return d


@nb.njit(cache=True, error_model="numpy")
def _kernel_pass(w, f, h, a):
    """``W`` and ``F`` in place of the squared distances held in ``w`` (``f`` receives
    ``F``). A loop of its own so that it runs on SIMD lanes: the division-by-zero check of
    numba's default error model (a branch per division) kept it scalar, 3x slower. The
    divisions are guarded in :func:`w_and_f_scaled` itself, and every operation is the
    correctly rounded IEEE one either way, so the values are the same bits."""
    for k in range(w.shape[0]):
        w[k], f[k] = w_and_f_scaled(math.sqrt(w[k]), h, a)


@nb.njit(parallel=True, cache=True)
def _refine(x, cand_off, cand_j, chunk_start, period, h, a, offsets, j_out, rx_out, ry_out,
            rz_out, w_out, f_out, chunk_count):
    """Pairs within ``2h`` among the candidates, with ``r_ij`` (minimum image), ``W``, ``F``
    (kernel normalisation ``a``); ``rz_out`` is written in 3D only (:data:`NO_Z` in 2D).

    Rows are split into contiguous chunks; chunk ``c`` writes its pairs one after another
    from slot ``cand_off[chunk_start[c]]`` and reports how many in ``chunk_count[c]``.
    ``offsets`` are relative to the same origin (the caller closes the gaps between
    chunks). Positions must lie in the periodic box, so one period corrects a separation.

    Two passes per chunk. The first writes every candidate into the next free slot and
    advances the slot only if the candidate is within ``2h`` (a rejected one is
    overwritten by the next), with its squared distance in ``w_out``: no branch on the
    test, whose outcome is random (a third to a half of the candidates fail it at the full
    skin; mispredicting it cost about half of a 3D refresh). A slot is never past the
    candidate being read, so a chunk stays within its own candidates' slots. The second
    pass turns the squared distances into ``W`` and ``F`` (:func:`_kernel_pass`).
    """
    three = rz_out.ndim == 1
    r2max = (SUPPORT * h) ** 2
    px = period[0]
    py = period[1]
    pz = period[2] if three else 0.0
    hx = 0.5 * px
    hy = 0.5 * py
    hz = 0.5 * pz
    one = np.uint64(1)
    for c in nb.prange(chunk_start.shape[0] - 1):
        r0 = chunk_start[c]
        r1 = chunk_start[c + 1]
        o = np.uint64(cand_off[r0])
        o0 = o
        for i in range(r0, r1):
            offsets[i] = o
            xi = x[i, 0]
            yi = x[i, 1]
            zi = x[i, 2] if three else 0.0
            k = np.uint64(cand_off[i])
            k1 = np.uint64(cand_off[i + 1])
            while k < k1:
                jj = cand_j[k]
                rx = _min_image(xi - x[jj, 0], px, hx)
                ry = _min_image(yi - x[jj, 1], py, hy)
                r2 = rx * rx + ry * ry
                j_out[o] = jj
                rx_out[o] = rx
                ry_out[o] = ry
                if three:
                    rz = _min_image(zi - x[jj, 2], pz, hz)
                    r2 += rz * rz
                    rz_out[o] = rz
                w_out[o] = r2
                o += np.uint64(r2 < r2max)
                k += one
        _kernel_pass(w_out[o0:o], f_out[o0:o], h, a)
        chunk_count[c] = o - o0


@nb.njit(cache=True)
def _max_displacement2(x, xref, period):
    """Largest squared displacement (minimum image) of ``x`` from ``xref``."""
    best = 0.0
    for i in range(x.shape[0]):
        d2 = 0.0
        for k in range(x.shape[1]):
            d = _min_image(x[i, k] - xref[i, k], period[k], 0.5 * period[k])
            d2 += d * d
        best = max(best, d2)
    return best


@nb.njit(cache=True)
def _relative_spread(x, xref, period, lo, inv, nc, zmark, cell):
    """The largest spread of the displacements ``x - xref`` (minimum image) over any
    block of 3^dim neighbouring cells, the cells (``nc`` per axis, ``inv`` per length, at
    least the kernel support wide) binned at the current positions: the diameter of the
    box that bounds the displacements of the block's particles. Two particles now within
    the support sit in one such block, so their separation has changed since ``xref`` by
    at most this much. ``cell``: scratch for each particle's cell."""
    three = zmark.ndim == 1
    dim = 3 if three else 2
    ncz = nc[2] if three else 1
    ncell = nc[0] * nc[1] * ncz
    mn = np.full((ncell, dim), np.inf)
    mx = np.full((ncell, dim), -np.inf)
    _cell_of(x, lo, inv, nc[0], nc[1], ncz, cell, zmark)
    for i in range(x.shape[0]):
        c = cell[i]
        for k in range(dim):
            d = _min_image(x[i, k] - xref[i, k], period[k], 0.5 * period[k])
            mn[c, k] = min(mn[c, k], d)
            mx[c, k] = max(mx[c, k], d)
    worst = 0.0
    lo_b = np.empty(dim)
    hi_b = np.empty(dim)
    for cz in range(ncz):
        for cy in range(nc[1]):
            for cx in range(nc[0]):
                lo_b[:] = np.inf
                hi_b[:] = -np.inf
                for dz in range(-1 if three else 0, 2 if three else 1):
                    nz, _, okz = _neighbour_cell(cz + dz, ncz, period[2] > 0.0 if three
                                                 else False, 0.0)
                    if not okz:
                        continue
                    for dy in range(-1, 2):
                        ny, _, oky = _neighbour_cell(cy + dy, nc[1], period[1] > 0.0, 0.0)
                        if not oky:
                            continue
                        for dx in range(-1, 2):
                            nx_, _, okx = _neighbour_cell(cx + dx, nc[0], period[0] > 0.0,
                                                          0.0)
                            if not okx:
                                continue
                            c = (nz * nc[1] + ny) * nc[0] + nx_
                            for k in range(dim):
                                lo_b[k] = min(lo_b[k], mn[c, k])
                                hi_b[k] = max(hi_b[k], mx[c, k])
                s2 = 0.0
                for k in range(dim):
                    if hi_b[k] >= lo_b[k]:
                        s2 += (hi_b[k] - lo_b[k]) ** 2
                worst = max(worst, s2)
    return math.sqrt(worst)


#: when the candidates are searched again: ``max``, once some particle has moved half the
#: skin; ``relative``, only once two particles that may now be neighbours have moved by
#: the skin relative to each other (see the module notes)
TRIGGERS = ("max", "relative")
#: the skins an adaptive search chooses from, as fractions of the largest (the cells' own)
SKIN_FRACTIONS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0)
#: how many times the displacement expected before the next forced search the skin covers
SKIN_MARGIN = 3.0


class Neighbours:
    """CSR neighbour lists of the fluid particles with pair geometry.

    Attributes after :meth:`build` or :meth:`update`: ``offsets`` (n_query + 1), ``j``,
    ``rx``, ``ry``, ``rz`` (3D; ``NO_Z``, an empty 2D array, in 2D), ``w``, ``f`` (one
    entry per pair within ``2h``); ``dim`` is the space's dimension. ``skin`` (m, >= 0)
    widens the candidate search so that :meth:`update` can skip it while particles move
    less than ``skin / 2``. Buffers are kept between builds and grown only when needed;
    the candidate buffer also shrinks to what the last search found, plus a quarter.
    ``adaptive``: choose the skin at every search, up to ``skin`` (see the module notes);
    ``skin_now`` is the one in use.
    """

    def __init__(self, space: Space, h: float, cap: int | None = None, skin: float = 0.0,
                 adaptive: bool = False, trigger: str = "max"):
        self.space = space
        self.dim = dim = int(np.asarray(space.lo).shape[0])
        if dim not in (2, 3):
            raise ValueError(f"Neighbours: the space must have 2 or 3 axes, got {dim}")
        if cap is None:
            cap = 48 if dim == 2 else 160
        if isinstance(cap, bool) or not isinstance(cap, (int, np.integer)) or cap < 1:
            # the search writes into a row's last slot as scratch: a row needs one
            raise ValueError(f"Neighbours: cap (the slots per row to start with) must be an "
                             f"integer >= 1, got {cap!r}")
        self.h = float(h)
        self.kernel_a = normalisation(self.h, dim)
        #: the type marker of the dimension for the search kernels
        self._zmark = NO_Z if dim == 2 else np.empty(0)
        if not (skin >= 0.0 and math.isfinite(skin)):
            raise ValueError(f"Neighbours: skin must be a finite length >= 0, got {skin!r}")
        support = SUPPORT * self.h
        ext = space.hi - space.lo
        for k in range(dim):
            if space.period[k] > 0 and math.floor(ext[k] / support) < 3:
                raise ValueError(
                    f"periodic axis {'xyz'[k]} is {ext[k]:.4g} long: it must span at least three "
                    f"kernel supports (>= {3 * support:.4g}); use a longer domain or a smaller dx")
            if space.period[k] > 0:
                # three cells of the search radius must fit on a periodic axis
                skin = min(skin, max(ext[k] / 3.0 * (1 - 1e-12) - support, 0.0))
        self.skin = float(skin)
        if trigger not in TRIGGERS:
            raise ValueError(f"Neighbours: trigger must be one of {', '.join(TRIGGERS)}, got "
                             f"{trigger!r}")
        #: when :meth:`update` searches the cells again (see the module notes)
        self.trigger = trigger
        self.radius = support + self.skin
        self.adaptive = bool(adaptive)
        self.skin_now = self.skin
        self._support = support
        #: updates since the last search and since the last forced one; the largest
        #: displacement (m) seen since the last search and the number of updates it took;
        #: updates between the last two forced searches
        self._since = 0
        self._since_forced = 0
        self._moved = 0.0
        self._moved_updates = 0
        self._forced_gap = None
        #: the largest displacement per update of the last interval that measured one
        self._rate = None
        self.cap = int(math.ceil(cap * (self.radius / support) ** dim))
        #: cells per search radius: in 3D two (a scan of 5^3 cells of half the radius
        #: tests 15.6 r^3 of space for the 4.2 r^3 sphere, against 27 r^3 with 3^3 cells);
        #: in 2D one (5^2 half cells would test 6.25 r^2 against 9 r^2, but the 2D search
        #: keeps its pair order, so that 2D results stay bit for bit)
        self.sub = 2 if dim == 3 else 1
        nc = np.maximum(np.floor(ext * self.sub / self.radius).astype(np.int64), 1)
        self.ncx, self.ncy = int(nc[0]), int(nc[1])
        self.ncz = int(nc[2]) if dim == 3 else 1
        self.ncells = self.ncx * self.ncy * self.ncz
        self.inv = nc / ext
        # the relative trigger's cells: at least one kernel support wide (and a little
        # more, so that no rounding of a cell index puts two particles closer than the
        # support two cells apart)
        self._rel_nc = np.maximum(np.floor(ext / (support * (1.0 + 1e-9))).astype(np.int64), 1)
        if dim == 2:
            self._rel_nc = np.append(self._rel_nc, 1)
        self._rel_inv = self._rel_nc[:dim] / ext
        self._rel_cell = np.empty(0, dtype=np.int64)
        #: updates whose displacement check fired and that the relative trigger spared
        self.n_spared = 0
        #: the candidate buffer (:func:`_candidates` writes into it, ``cand_j`` is a view)
        #: and the room each row chunk gets in it at the next search
        self._nbr = np.empty(0, dtype=np.uint32)
        self._cand_est = None
        #: row chunks of the pair refresh (None: one per numba thread)
        self.chunks = None
        self.n_builds = 0
        self.n_updates = 0
        self.n_regrows = 0
        self.n_query = -1
        self.rz = NO_Z
        self._xref = None
        self._pair_size = 0
        self._chunk_key = None
        self._xc = np.empty((0, 0))

    def cell_ids(self, x: np.ndarray) -> np.ndarray:
        out = np.empty(x.shape[0], dtype=np.int64)
        _cell_of(x, self.space.lo, self.inv, self.ncx, self.ncy, self.ncz, out, self._zmark)
        return out

    def sort_order(self, x: np.ndarray) -> np.ndarray:
        """Permutation that orders particles cell by cell (for memory locality)."""
        cell = self.cell_ids(x)
        start = np.empty(self.ncells + 1, dtype=np.int64)
        order = np.empty(x.shape[0], dtype=np.int64)
        _counting_sort(cell, self.ncells, start, order)
        return order

    def invalidate(self) -> None:
        """Forget the candidates (particles were renumbered): the next update searches."""
        self._xref = None

    def _ensure(self, n_query: int) -> None:
        if getattr(self, "count", None) is None or self.count.shape[0] != n_query:
            self.count = np.empty(n_query, dtype=np.int64)
            self.cand_offsets = np.empty(n_query + 1, dtype=np.int64)
            self.offsets = np.empty(n_query + 1, dtype=np.int64)

    def _regions(self, chunk_start: np.ndarray) -> np.ndarray:
        """Where each chunk's candidates go (:func:`_candidates`): room for the chunk's
        expected count, :attr:`cap` slots per row until a search has counted them (then
        a quarter more than that search found, and 64 slots)."""
        est = self._cand_est
        if est is None or est.shape[0] != chunk_start.shape[0] - 1:
            est = np.diff(chunk_start) * self.cap + 1
        region = np.zeros(est.shape[0] + 1, dtype=np.int64)
        np.cumsum(est, out=region[1:])
        return region

    def _search(self, x: np.ndarray, n_query: int) -> None:
        ncells = self.ncells
        cell = self.cell_ids(x)
        start = np.empty(ncells + 1, dtype=np.int64)
        order = np.empty(x.shape[0], dtype=np.int64)
        _counting_sort(cell, ncells, start, order)
        if self._xc.shape != (self.dim, x.shape[0]):
            self._xc = np.empty((self.dim, x.shape[0]))
        xc = self._xc
        _sorted_coords(x, order, xc)
        self._ensure(n_query)
        chunk_start = self._row_chunks(n_query)
        while True:
            region = self._regions(chunk_start)
            if self._nbr.shape[0] < region[-1]:
                self._nbr = None                # the old candidates are not needed now
                self._nbr = np.empty(int(region[-1]), dtype=np.uint32)
            r2max = (self._support + self.skin_now) ** 2
            _candidates(x, xc, n_query, start, order, self.space.lo, self.inv, self.ncx,
                        self.ncy, self.ncz, self.space.period, r2max, region, self._nbr,
                        self.count, self._zmark, self.sub, chunk_start)
            self.cand_offsets[0] = 0
            np.cumsum(self.count, out=self.cand_offsets[1:])
            totals = np.diff(self.cand_offsets[chunk_start])
            # a quarter more than this search found, for the next one
            self._cand_est = (totals * 1.25).astype(np.int64) + 64
            if np.all(totals < np.diff(region)):
                break
            # overflow is reported by the counts, never silently truncated: grow and redo
            mx = int(self.count.max())
            self.cap = max(self.cap, int(mx * 1.25) + 4)
            self.n_regrows += 1
        # close the gaps between the chunks' regions (none with one chunk)
        for c in range(1, chunk_start.shape[0] - 1):
            src, dst, cnt = int(region[c]), int(self.cand_offsets[chunk_start[c]]), int(totals[c])
            if src != dst:
                self._nbr[dst:dst + cnt] = self._nbr[src:src + cnt]   # numpy handles overlap
        m = int(self.cand_offsets[-1])
        if self._nbr.shape[0] > 1.2 * int(self._cand_est.sum()) + 1024:
            # more room than the next search needs (the first search's estimate per row,
            # or fewer candidates than before): keep a buffer of the size it needs
            keep = np.empty(int(self._cand_est.sum()), dtype=np.uint32)
            keep[:m] = self._nbr[:m]
            self._nbr = keep
        self.cand_j = self._nbr[:m]
        if self._pair_size < m:
            size = int(m * 1.2) + 16
            self._j = np.empty(size, dtype=np.uint32)
            self._rx = np.empty(size)
            self._ry = np.empty(size)
            self._rz = np.empty(size) if self.dim == 3 else NO_Z
            self._w = np.empty(size)
            self._f = np.empty(size)
            self._pair_size = size
        if self._xref is None or self._xref.shape != x.shape:
            self._xref = np.empty_like(x)
        self._xref[:] = x
        self.n_query = n_query
        self.n_builds += 1

    def _row_chunks(self, nq: int) -> np.ndarray:
        """Contiguous blocks of the ``nq`` rows, one per thread (``chunks`` if set), for
        the search and the refresh; the split changes with the rows or the threads."""
        nchunks = max(1, min(self.chunks or nb.get_num_threads(), nq // 256))
        if self._chunk_key != (nq, nchunks):
            self._chunk_key = (nq, nchunks)
            self._cand_est = None           # the rows' room is counted again
            self._chunk_start = np.linspace(0, nq, nchunks + 1).astype(np.int64)
            self._counts = np.empty(nchunks, dtype=np.int64)
        return self._chunk_start

    def _refine(self, x: np.ndarray) -> None:
        nq = self.n_query
        chunk_start = self._row_chunks(nq)
        nchunks = chunk_start.shape[0] - 1
        counts = self._counts
        off = self.offsets
        _refine(x, self.cand_offsets, self.cand_j, chunk_start, self.space.period, self.h,
                self.kernel_a, off, self._j, self._rx, self._ry, self._rz, self._w, self._f,
                counts)
        arrays = (self._j, self._rx, self._ry, self._w, self._f) + (
            (self._rz,) if self.dim == 3 else ())
        # close the gaps between chunks (none with one chunk)
        pos = int(counts[0])
        for c in range(1, nchunks):
            r0, r1 = chunk_start[c], chunk_start[c + 1]
            src = int(self.cand_offsets[r0])
            cnt = int(counts[c])
            if src != pos:
                off[r0:r1] -= src - pos
                for a in arrays:
                    a[pos:pos + cnt] = a[src:src + cnt]    # numpy handles the overlap
            pos += cnt
        off[nq] = pos
        self.j = self._j[:pos]
        self.rx = self._rx[:pos]
        self.ry = self._ry[:pos]
        self.rz = self._rz[:pos] if self.dim == 3 else NO_Z
        self.w = self._w[:pos]
        self.f = self._f[:pos]
        self.n_pairs = pos
        self.n_updates += 1

    def build(self, x: np.ndarray, n_query: int) -> Neighbours:
        """Find, for particles ``0..n_query-1``, every particle within ``2h`` (fresh search)."""
        self._search(x, n_query)
        self._refine(x)
        return self

    def update(self, x: np.ndarray, n_query: int) -> Neighbours:
        """Lists at positions ``x``, equal to :meth:`build`'s; the cell search is repeated
        only when the candidates may have missed a pair (see the module notes)."""
        forced = (self._xref is None or self.skin == 0.0 or n_query != self.n_query
                  or self._xref.shape != x.shape)
        search = forced
        if not forced:
            d2 = _max_displacement2(x, self._xref, self.space.period)
            search = d2 > (0.5 * self.skin_now) ** 2
            if search and self.trigger == "relative":
                # either bound proves the candidates complete; search only if neither does
                if self._rel_cell.shape[0] != x.shape[0]:
                    self._rel_cell = np.empty(x.shape[0], dtype=np.int64)
                spread = _relative_spread(x, self._xref, self.space.period, self.space.lo,
                                          self._rel_inv, self._rel_nc, self._zmark,
                                          self._rel_cell)
                search = spread > self.skin_now * (1.0 - 1e-9)
                self.n_spared += not search
            if d2 > self._moved ** 2:
                self._moved = math.sqrt(d2)
                self._moved_updates = self._since
        if search:
            if self.adaptive and self.skin > 0.0:
                self._choose_skin(forced)
            self._search(x, n_query)
            self._since = 0
            self._moved = 0.0
            self._moved_updates = 0
        self._refine(x)
        self._since += 1
        self._since_forced += 1
        return self

    def _choose_skin(self, forced: bool) -> None:
        """Set ``skin_now`` for the next candidate list (see the module notes)."""
        if forced:
            if self._since_forced > 0:
                self._forced_gap = self._since_forced
            self._since_forced = 0
        if self._moved_updates:
            # an interval without a displacement check (a forced search right after a
            # search) keeps the last rate
            self._rate = self._moved / self._moved_updates
        rate = self._rate
        if self._forced_gap is None or rate is None:
            self.skin_now = self.skin
            return
        need = SKIN_MARGIN * 2.0 * rate * self._forced_gap    # the trigger fires at skin / 2
        self.skin_now = next((f * self.skin for f in SKIN_FRACTIONS if f * self.skin >= need),
                             self.skin)
