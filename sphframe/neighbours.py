"""Cell-list neighbour search producing CSR neighbour lists with per-pair geometry.

Only the first ``n_query`` particles (the fluid, stored first) get a list; their
neighbours ``j`` range over every particle (fluid and wall). Each pair stores the
separation ``r_ij = x_i - x_j`` (minimum image on periodic axes), the kernel value ``W_ij``
and ``F_ij = (dW/dr)/r``, so that every operator reads the pair once without recomputing
the square root. Self pairs are not stored: ``W(0)`` is added where a sum needs it.

Periodicity is a value (``Space.period``; zero on an open axis), never a branch in the
physics kernels. A list that would exceed its capacity is regrown, never truncated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from .kernel import SUPPORT, w_and_f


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
    for k in range(2):
        p = period[k]
        if p > 0.0:
            for i in range(x.shape[0]):
                y = (x[i, k] - lo[k]) % p
                x[i, k] = lo[k] + y


@nb.njit(cache=True)
def _cell_of(x, lo, inv, ncx, ncy, out):
    for i in range(x.shape[0]):
        cx = int(math.floor((x[i, 0] - lo[0]) * inv[0]))
        cy = int(math.floor((x[i, 1] - lo[1]) * inv[1]))
        cx = min(max(cx, 0), ncx - 1)
        cy = min(max(cy, 0), ncy - 1)
        out[i] = cy * ncx + cx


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


@nb.njit(parallel=True, cache=True)
def _search(x, n_query, start, order, lo, inv, ncx, ncy, period, h, cap,
            nbr, prx, pry, pw, pf, count):
    r2max = (SUPPORT * h) ** 2
    per_x = period[0] > 0.0
    per_y = period[1] > 0.0
    for i in nb.prange(n_query):
        xi = x[i, 0]
        yi = x[i, 1]
        cx = min(max(int(math.floor((xi - lo[0]) * inv[0])), 0), ncx - 1)
        cy = min(max(int(math.floor((yi - lo[1]) * inv[1])), 0), ncy - 1)
        base = i * cap
        n = 0
        for dy in range(-1, 2):
            ny = cy + dy
            if per_y:
                ny = ny % ncy
            elif ny < 0 or ny >= ncy:
                continue
            for dxc in range(-1, 2):
                nx_ = cx + dxc
                if per_x:
                    nx_ = nx_ % ncx
                elif nx_ < 0 or nx_ >= ncx:
                    continue
                c = ny * ncx + nx_
                for s in range(start[c], start[c + 1]):
                    j = order[s]
                    if j == i:
                        continue
                    rx = xi - x[j, 0]
                    ry = yi - x[j, 1]
                    if per_x:
                        rx -= period[0] * round(rx / period[0])
                    if per_y:
                        ry -= period[1] * round(ry / period[1])
                    r2 = rx * rx + ry * ry
                    if r2 < r2max:
                        if n < cap:
                            k = base + n
                            nbr[k] = j
                            prx[k] = rx
                            pry[k] = ry
                            w, f = w_and_f(math.sqrt(r2), h)
                            pw[k] = w
                            pf[k] = f
                        n += 1
        count[i] = n


@nb.njit(parallel=True, cache=True)
def _compact(count, cap, nbr, prx, pry, pw, pf, offsets, j_out, rx_out, ry_out, w_out, f_out):
    n = count.shape[0]
    for i in nb.prange(n):
        o = offsets[i]
        b = i * cap
        for k in range(count[i]):
            j_out[o + k] = nbr[b + k]
            rx_out[o + k] = prx[b + k]
            ry_out[o + k] = pry[b + k]
            w_out[o + k] = pw[b + k]
            f_out[o + k] = pf[b + k]


class Neighbours:
    """CSR neighbour lists of the fluid particles with pair geometry.

    Attributes after :meth:`build`: ``offsets`` (n_query + 1), ``j``, ``rx``, ``ry``, ``w``,
    ``f`` (one entry per pair). Buffers are kept between builds and grown only when needed.
    """

    def __init__(self, space: Space, h: float, cap: int = 48):
        self.space = space
        self.h = float(h)
        self.cap = int(cap)
        cell = SUPPORT * self.h
        ext = space.hi - space.lo
        nc = np.maximum(np.floor(ext / cell).astype(np.int64), 1)
        for k in range(2):
            if space.period[k] > 0 and nc[k] < 3:
                raise ValueError(
                    f"periodic axis {'xy'[k]} is {ext[k]:.4g} long: it must span at least three "
                    f"kernel supports (>= {3 * cell:.4g}); use a longer domain or a smaller dx")
        self.ncx, self.ncy = int(nc[0]), int(nc[1])
        self.inv = nc / ext
        self._bufsize = 0
        self.n_builds = 0
        self.n_regrows = 0

    def cell_ids(self, x: np.ndarray) -> np.ndarray:
        out = np.empty(x.shape[0], dtype=np.int64)
        _cell_of(x, self.space.lo, self.inv, self.ncx, self.ncy, out)
        return out

    def sort_order(self, x: np.ndarray) -> np.ndarray:
        """Permutation that orders particles cell by cell (for memory locality)."""
        cell = self.cell_ids(x)
        start = np.empty(self.ncx * self.ncy + 1, dtype=np.int64)
        order = np.empty(x.shape[0], dtype=np.int64)
        _counting_sort(cell, self.ncx * self.ncy, start, order)
        return order

    def _ensure(self, n_query: int) -> None:
        need = n_query * self.cap
        if need > self._bufsize:
            self._nbr = np.empty(need, dtype=np.int64)
            self._prx = np.empty(need)
            self._pry = np.empty(need)
            self._pw = np.empty(need)
            self._pf = np.empty(need)
            self._bufsize = need
        if getattr(self, "count", None) is None or self.count.shape[0] != n_query:
            self.count = np.empty(n_query, dtype=np.int64)
            self.offsets = np.empty(n_query + 1, dtype=np.int64)

    def build(self, x: np.ndarray, n_query: int) -> Neighbours:
        """Find, for particles ``0..n_query-1``, every particle within ``2h``."""
        ncells = self.ncx * self.ncy
        cell = self.cell_ids(x)
        start = np.empty(ncells + 1, dtype=np.int64)
        order = np.empty(x.shape[0], dtype=np.int64)
        _counting_sort(cell, ncells, start, order)
        while True:
            self._ensure(n_query)
            _search(x, n_query, start, order, self.space.lo, self.inv, self.ncx, self.ncy,
                    self.space.period, self.h, self.cap, self._nbr, self._prx, self._pry,
                    self._pw, self._pf, self.count)
            mx = int(self.count.max()) if n_query else 0
            if mx <= self.cap:
                break
            # overflow is reported by the count, never silently truncated: grow and redo
            self.cap = int(mx * 1.25) + 4
            self.n_regrows += 1
        self.offsets[0] = 0
        np.cumsum(self.count, out=self.offsets[1:])
        m = int(self.offsets[-1])
        if getattr(self, "_j", None) is None or self._j.shape[0] < m:
            size = int(m * 1.2) + 16
            self._j = np.empty(size, dtype=np.int64)
            self._rx = np.empty(size)
            self._ry = np.empty(size)
            self._w = np.empty(size)
            self._f = np.empty(size)
        _compact(self.count, self.cap, self._nbr, self._prx, self._pry, self._pw, self._pf,
                 self.offsets, self._j, self._rx, self._ry, self._w, self._f)
        self.j = self._j[:m]
        self.rx = self._rx[:m]
        self.ry = self._ry[:m]
        self.w = self._w[:m]
        self.f = self._f[:m]
        self.n_query = n_query
        self.n_pairs = m
        self.n_builds += 1
        return self
