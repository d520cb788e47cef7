"""Interface diagnostics on particle data (arrays in, numbers out; no plugin needed).

All functions take fluid-particle arrays: positions ``x`` (n, dim), volumes ``vol``, a
boolean mask ``inside`` of the dispersed phase (drop/bubble) or its colour ``C``. The
moments (:func:`centroid`, :func:`principal_axes`), :func:`pressure_jump` and
:func:`pieces` serve 2D and 3D; :func:`axes` (with the major axis's angle),
:func:`boundary_radius_spread` and :func:`circularity` are 2D measures, :func:`sphericity`
their 3D counterpart.

Shape measures: :func:`indicator_grid` interpolates the phase indicator onto a regular grid
(Shepard-normalised cubic spline; :func:`indicator_grid_3d` in 3D), :func:`contour_measure`
traces its 0.5 level by marching squares (perimeter and enclosed area), :func:`circularity`
combines them; in 3D :func:`isosurface_measure` triangulates the 0.5 level by marching
tetrahedra (surface area and enclosed volume), :func:`isosurface` returns the triangles,
and :func:`sphericity` combines area and volume; :func:`pieces` counts connected pieces of
the phase over the neighbour list.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .kernel import w_and_f


def area(vol, inside) -> float:
    """Area of the dispersed phase: sum of its particles' volumes (m2 per unit depth)."""
    return float(vol[inside].sum())


def volume(vol, inside) -> float:
    """Volume of the dispersed phase in 3D: the sum of its particles' volumes (m3); the
    same sum as :func:`area`, named for its dimension."""
    return float(vol[inside].sum())


def equivalent_radius(size, dim) -> float:
    """The radius of the circle (2D, ``size`` an area) or sphere (3D, a volume) of that
    size: ``sqrt(A / pi)`` or ``(3 V / (4 pi))^(1/3)``."""
    if dim == 2:
        return float(np.sqrt(size / np.pi))
    return float((3.0 * size / (4.0 * np.pi)) ** (1.0 / 3.0))


def colour_area(vol, colour) -> float:
    """Area from the smoothed colour function: ``sum_i V_i C_i``."""
    return float((vol * colour).sum())


def scene_period(scene):
    """``(lo, period)`` of the scene's domain: its lower corner and, per axis, the length
    of a periodic axis (0 on an open one), as the particles' positions are wrapped."""
    from .geometry import SIDE_AXIS

    lo = np.asarray(scene.domain.lo, dtype=float)
    size = np.asarray(scene.domain.size, dtype=float)
    period = np.zeros(scene.dim)
    for side, kind in scene.side_kinds.items():
        if kind == "periodic":
            period[SIDE_AXIS[side][0]] = size[SIDE_AXIS[side][0]]
    return lo, period


def about_phase(x, inside, vol, lo, period):
    """``x`` with each periodic axis recentred on the phase: the axis's window moved so
    that the phase's circular mean position (volume-weighted) sits in its middle, each
    position taken by the image inside that window. A drop across a periodic side is then
    one body, so its moments, bands and contours are those of the drop and not of two
    halves at opposite sides of the box. ``x`` itself when no axis is periodic (or the
    phase is empty)."""
    if not np.any(period > 0.0) or not np.any(inside):
        return x
    out = np.array(x, dtype=float)
    w = vol[inside]
    for k in np.flatnonzero(period > 0.0):
        length = period[k]
        theta = 2.0 * np.pi * (x[inside, k] - lo[k]) / length
        turn = math.atan2((w * np.sin(theta)).sum(), (w * np.cos(theta)).sum())
        centre = lo[k] + length * ((turn / (2.0 * np.pi)) % 1.0)
        out[:, k] = centre + np.mod(x[:, k] - centre + 0.5 * length, length) - 0.5 * length
    return out


def wrapped(c, lo, period):
    """The point ``c`` mapped into the box on its periodic axes (a centroid taken from
    :func:`about_phase` positions may lie just outside it)."""
    c = np.array(c, dtype=float)
    per = period > 0.0
    c[per] = lo[per] + np.mod(c[per] - lo[per], period[per])
    return c


def centroid(x, vol, inside) -> np.ndarray:
    w = vol[inside]
    return (x[inside] * w[:, None]).sum(axis=0) / w.sum()


def axes(x, vol, inside, period=None):
    """Major and minor diameters ``(A, B)`` and the major-axis angle (rad, from +x).

    From the second moments of the phase's particles: an ellipse of semi-axes ``a >= b``
    has moment eigenvalues ``a^2/4`` and ``b^2/4`` (area-weighted), so ``A = 4 sqrt(l1)``.
    """
    c = centroid(x, vol, inside)
    d = x[inside] - c
    w = vol[inside]
    m = np.einsum("i,ij,ik->jk", w, d, d) / w.sum()
    evals, evecs = np.linalg.eigh(m)
    lmin, lmax = max(evals[0], 0.0), max(evals[1], 0.0)
    major = evecs[:, 1]
    ang = float(np.arctan2(major[1], major[0]))
    if ang > np.pi / 2:
        ang -= np.pi
    elif ang <= -np.pi / 2:
        ang += np.pi
    return 4.0 * np.sqrt(lmax), 4.0 * np.sqrt(lmin), ang


def principal_axes(x, vol, inside):
    """Principal diameters of the phase, largest first, and their unit directions (the
    columns of the second array), in 2D or 3D.

    From the volume-weighted second moments about the centroid: a uniform ellipse
    (ellipsoid) of semi-axes ``a_k`` has moment eigenvalues ``a_k^2 / (d + 2)`` in ``d``
    dimensions (``a^2/4`` in 2D, ``a^2/5`` in 3D), so the diameter along an axis is
    ``2 sqrt((d + 2) l_k)``. Each direction's sign makes its largest component positive.
    In 2D the diameters are those of :func:`axes` (to round-off).
    """
    c = centroid(x, vol, inside)
    d = x[inside] - c
    w = vol[inside]
    dim = x.shape[1]
    m = np.einsum("i,ij,ik->jk", w, d, d) / w.sum()
    evals, evecs = np.linalg.eigh(m)
    order = np.argsort(evals)[::-1]
    evals = np.maximum(evals[order], 0.0)
    evecs = evecs[:, order]
    for k in range(dim):
        if evecs[np.argmax(np.abs(evecs[:, k])), k] < 0:
            evecs[:, k] = -evecs[:, k]
    return 2.0 * np.sqrt((dim + 2) * evals), evecs


def deformation(a, b) -> float:
    """``D = (A - B) / (A + B)`` (paper eq. 31 and 33)."""
    return float((a - b) / (a + b)) if a + b > 0 else 0.0


def pressure_jump(x, p, vol, inside, radius, band):
    """Mean pressure inside minus outside a drop of ``radius``, both sampled at least
    ``band`` away from the circle (sphere in 3D) ``|x - centroid| = radius``
    (volume-weighted means).

    Returns ``(dp, p_in, p_out)``; NaN where a region holds no particle.
    """
    c = centroid(x, vol, inside)
    if x.shape[1] == 2:
        r = np.hypot(x[:, 0] - c[0], x[:, 1] - c[1])
    else:
        r = np.sqrt(((x - c) ** 2).sum(axis=1))
    sel_in = r < radius - band
    sel_out = r > radius + band
    if not np.any(sel_in) or not np.any(sel_out):
        return float("nan"), float("nan"), float("nan")
    pin = float((p[sel_in] * vol[sel_in]).sum() / vol[sel_in].sum())
    pout = float((p[sel_out] * vol[sel_out]).sum() / vol[sel_out].sum())
    return pin - pout, pin, pout


def capillary_number(mu, vmax, gamma) -> float:
    """Spurious-current measure ``Ca = mu |v|max / gamma``."""
    return float(mu * vmax / gamma) if gamma > 0 else float("nan")


def boundary_radius_spread(x, inside, center, sectors=36) -> float:
    """Coefficient of variation of the drop's outline radius ``R(theta)``: in each of
    ``sectors`` angular sectors around ``center`` the outermost particle of the phase.
    About ``dx / (2 r)`` for a lattice circle; 0.11 for a square."""
    d = x[inside] - center
    if d.shape[0] < sectors:
        return float("nan")
    r = np.hypot(d[:, 0], d[:, 1])
    k = ((np.arctan2(d[:, 1], d[:, 0]) + np.pi) / (2 * np.pi) * sectors).astype(int) % sectors
    rmax = np.zeros(sectors)
    np.maximum.at(rmax, k, r)
    rmax = rmax[rmax > 0]
    return float(rmax.std() / rmax.mean())


# ---- interface contour: grid interpolation and marching squares ----------------------

@nb.njit(cache=True)
def _scatter_indicator(x, ind, x0, y0, d, nxg, nyg, h, num, den):
    """Add each particle's kernel weight (times its indicator) to the grid nodes within 2h."""
    reach = int(math.ceil(2.0 * h / d))
    for i in range(x.shape[0]):
        gx = (x[i, 0] - x0) / d
        gy = (x[i, 1] - y0) / d
        ic = int(math.floor(gx + 0.5))
        jc = int(math.floor(gy + 0.5))
        if ic < -reach or jc < -reach or ic > nxg + reach or jc > nyg + reach:
            continue
        for jy in range(max(jc - reach, 0), min(jc + reach, nyg - 1) + 1):
            for ix in range(max(ic - reach, 0), min(ic + reach, nxg - 1) + 1):
                r = math.hypot(x0 + ix * d - x[i, 0], y0 + jy * d - x[i, 1])
                if r < 2.0 * h:
                    w, _ = w_and_f(r, h)
                    num[jy, ix] += w * ind[i]
                    den[jy, ix] += w


def _indicator_field(x, inside, h, spacing, margin):
    """The Shepard-normalised indicator on a grid of ``spacing`` covering the phase's
    particles plus ``margin`` (default ``2h + 2 spacing``), in the particles' dimension:
    ``(field, lo)`` with the axes of ``field`` reversed (``[ny, nx]``, ``[nz, ny, nx]``)
    and its first node at ``lo``."""
    dim = x.shape[1]
    margin = 2.0 * h + 2.0 * spacing if margin is None else margin
    lo = x[inside].min(axis=0) - margin
    hi = x[inside].max(axis=0) + margin
    n = (np.ceil((hi - lo) / spacing)).astype(np.int64) + 1
    num = np.zeros(tuple(n[::-1]))
    den = np.zeros(tuple(n[::-1]))
    xs = np.ascontiguousarray(x, dtype=np.float64)
    ind = inside.astype(np.float64)
    if dim == 2:
        _scatter_indicator(xs, ind, lo[0], lo[1], float(spacing), int(n[0]), int(n[1]),
                           float(h), num, den)
    else:
        _scatter_indicator3(xs, ind, lo.astype(np.float64), float(spacing), n, float(h),
                            num, den)
    field = np.where(den > 0.0, num / np.where(den > 0.0, den, 1.0), 0.0)
    return field, lo


def indicator_grid(x, inside, h, spacing, margin=None):
    """The phase indicator (1 inside, 0 outside) interpolated onto a grid of ``spacing``
    covering the phase's particles plus ``margin`` (default ``2h + 2 spacing``).

    Node values are Shepard-normalised kernel sums, ``sum W_ij I_j / sum W_ij``; a node no
    particle reaches is 0 (outside). Returns ``(field[ny, nx], x0, y0)`` with node
    ``(ix, iy)`` at ``(x0 + ix spacing, y0 + iy spacing)``.
    """
    if not np.any(inside):
        return np.zeros((2, 2)), 0.0, 0.0
    field, lo = _indicator_field(x, inside, h, spacing, margin)
    return field, float(lo[0]), float(lo[1])


@nb.njit(cache=True)
def _tri(ax, ay, bx, by, cx, cy):
    return 0.5 * abs((bx - ax) * (cy - ay) - (cx - ax) * (by - ay))


@nb.njit(cache=True)
def _marching_squares(f, level):
    """Length of the ``level`` contour of ``f[iy, ix]`` and the area where ``f > level``,
    both in grid units. Each cell's edges are cut by linear interpolation; in a saddle
    cell (diagonal corners inside) the cell-centre mean decides whether the inside
    corners are joined."""
    ny, nx = f.shape
    cx = np.array([0.0, 1.0, 1.0, 0.0])
    cy = np.array([0.0, 0.0, 1.0, 1.0])
    val = np.empty(4)
    px = np.empty(4)
    py = np.empty(4)
    polx = np.empty(8)
    poly = np.empty(8)
    length = 0.0
    area = 0.0
    for iy in range(ny - 1):
        for ix in range(nx - 1):
            val[0] = f[iy, ix] - level
            val[1] = f[iy, ix + 1] - level
            val[2] = f[iy + 1, ix + 1] - level
            val[3] = f[iy + 1, ix] - level
            n_in = 0
            for k in range(4):
                if val[k] > 0.0:
                    n_in += 1
            if n_in == 0:
                continue
            if n_in == 4:
                area += 1.0
                continue
            # walk the cell boundary counter-clockwise: inside corners and edge crossings
            nc = 0
            npol = 0
            for k in range(4):
                k2 = (k + 1) % 4
                a_in = val[k] > 0.0
                if a_in:
                    polx[npol] = cx[k]
                    poly[npol] = cy[k]
                    npol += 1
                if a_in != (val[k2] > 0.0):
                    t = val[k] / (val[k] - val[k2])
                    px[k] = cx[k] + t * (cx[k2] - cx[k])
                    py[k] = cy[k] + t * (cy[k2] - cy[k])
                    polx[npol] = px[k]
                    poly[npol] = py[k]
                    npol += 1
                    nc += 1
            if nc == 2:
                # one segment; the inside polygon is what the walk traced
                first = -1
                second = -1
                for k in range(4):
                    if (val[k] > 0.0) != (val[(k + 1) % 4] > 0.0):
                        if first < 0:
                            first = k
                        else:
                            second = k
                length += math.hypot(px[first] - px[second], py[first] - py[second])
                s = 0.0
                for m in range(npol):
                    m2 = (m + 1) % npol
                    s += polx[m] * poly[m2] - polx[m2] * poly[m]
                area += 0.5 * abs(s)
            else:
                # saddle: corners 0 and 2 on one side, 1 and 3 on the other; corner k lies
                # between edges k - 1 and k. Cut off the two corners that are not joined.
                centre_in = (val[0] + val[1] + val[2] + val[3]) > 0.0
                even_in = val[0] > 0.0
                cut_even = even_in != centre_in
                tri = 0.0
                if cut_even:
                    length += math.hypot(px[3] - px[0], py[3] - py[0])
                    length += math.hypot(px[1] - px[2], py[1] - py[2])
                    tri += _tri(cx[0], cy[0], px[3], py[3], px[0], py[0])
                    tri += _tri(cx[2], cy[2], px[1], py[1], px[2], py[2])
                    area += tri if even_in else 1.0 - tri
                else:
                    length += math.hypot(px[0] - px[1], py[0] - py[1])
                    length += math.hypot(px[2] - px[3], py[2] - py[3])
                    tri += _tri(cx[1], cy[1], px[0], py[0], px[1], py[1])
                    tri += _tri(cx[3], cy[3], px[2], py[2], px[3], py[3])
                    area += 1.0 - tri if even_in else tri
    return length, area


def contour_measure(field, spacing, level=0.5):
    """Perimeter (m) of the ``level`` contour of a grid field and the area (m2) where the
    field exceeds ``level``. The field should be below ``level`` on the grid's edge."""
    length, a = _marching_squares(np.ascontiguousarray(field, dtype=np.float64), float(level))
    return float(length * spacing), float(a * spacing * spacing)


def circularity(x, inside, h, spacing):
    """Circularity of the phase: the perimeter of the circle of equal area over the
    perimeter of the interface, ``2 sqrt(pi A) / P`` (1 for a circle, sqrt(pi)/2 = 0.886
    for a square), with ``P`` and ``A`` from the 0.5 contour of the indicator interpolated
    on a grid of ``spacing``. Returns ``(circularity, P, A)``; NaN without the phase."""
    if not np.any(inside):
        return float("nan"), float("nan"), float("nan")
    field, _, _ = indicator_grid(x, inside, h, spacing)
    per, a = contour_measure(field, spacing, 0.5)
    if per <= 0.0:
        return float("nan"), per, a
    return float(2.0 * math.sqrt(math.pi * a) / per), per, a


# ---- 3D: indicator on a grid and its 0.5 isosurface by marching tetrahedra -----------

@nb.njit(cache=True)
def _scatter_indicator3(x, ind, lo, d, n, h, num, den):
    """The 3D :func:`_scatter_indicator`: each particle's kernel weight (times its
    indicator) onto the nodes ``lo + (ix, iy, iz) d`` within 2h; ``num``/``den`` are
    ``[nz, ny, nx]``."""
    reach = int(math.ceil(2.0 * h / d))
    r2max = 4.0 * h * h
    for i in range(x.shape[0]):
        c0 = int(math.floor((x[i, 0] - lo[0]) / d + 0.5))
        c1 = int(math.floor((x[i, 1] - lo[1]) / d + 0.5))
        c2 = int(math.floor((x[i, 2] - lo[2]) / d + 0.5))
        if (c0 < -reach or c1 < -reach or c2 < -reach or c0 > n[0] + reach
                or c1 > n[1] + reach or c2 > n[2] + reach):
            continue
        for iz in range(max(c2 - reach, 0), min(c2 + reach, n[2] - 1) + 1):
            dz = lo[2] + iz * d - x[i, 2]
            for iy in range(max(c1 - reach, 0), min(c1 + reach, n[1] - 1) + 1):
                dy = lo[1] + iy * d - x[i, 1]
                ryz = dy * dy + dz * dz
                if ryz >= r2max:
                    continue
                for ix in range(max(c0 - reach, 0), min(c0 + reach, n[0] - 1) + 1):
                    dx = lo[0] + ix * d - x[i, 0]
                    r2 = dx * dx + ryz
                    if r2 < r2max:
                        w, _ = w_and_f(math.sqrt(r2), h)
                        num[iz, iy, ix] += w * ind[i]
                        den[iz, iy, ix] += w


def indicator_grid_3d(x, inside, h, spacing, margin=None):
    """The 3D :func:`indicator_grid`: the phase indicator, Shepard-normalised over the
    kernel of ``h``, on the nodes of a grid of ``spacing`` covering the phase's particles
    plus ``margin`` (default ``2h + 2 spacing``). Returns ``(field[nz, ny, nx], lo)`` with
    node ``(ix, iy, iz)`` at ``lo + (ix, iy, iz) spacing``; a node no particle reaches is
    0 (outside)."""
    if not np.any(inside):
        return np.zeros((2, 2, 2)), np.zeros(3)
    return _indicator_field(x, inside, h, spacing, margin)


#: the corners of a grid cube, (x, y, z) offsets, and its six tetrahedra around the
#: diagonal from corner 0 to corner 6. Every cube is cut the same way (each face's diagonal
#: runs from its lowest to its highest corner), so neighbouring cubes share their faces'
#: triangles and the isosurface closes.
_CORNERS = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                     [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=np.int64)
_TETS = np.array([[0, 1, 2, 6], [0, 2, 3, 6], [0, 3, 7, 6], [0, 7, 4, 6], [0, 4, 5, 6],
                  [0, 5, 1, 6]], dtype=np.int64)


@nb.njit(cache=True, inline="always")
def _cut(vv, pos, node, a, b, nnode, out, k, keys):
    """The level crossing on the edge (a, b), interpolated from its lower-numbered node (so
    every tetrahedron sharing the edge computes the same point); its key is the edge."""
    p, q = (a, b) if node[a] < node[b] else (b, a)
    s = vv[p] / (vv[p] - vv[q])
    for e in range(3):
        out[k, e] = pos[p, e] + s * (pos[q, e] - pos[p, e])
    keys[k] = node[p] * nnode + node[q]


@nb.njit(cache=True, inline="always")
def _tet6(a, b, c, d):
    """Six times the volume of the tetrahedron (a, b, c, d), unsigned."""
    ux, uy, uz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    vx, vy, vz = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    wx, wy, wz = d[0] - a[0], d[1] - a[1], d[2] - a[2]
    return abs(ux * (vy * wz - vz * wy) - uy * (vx * wz - vz * wx) + uz * (vx * wy - vy * wx))


@nb.njit(cache=True)
def _marching_tets(f, level, corners, tets, fill, pts, keys):
    """The ``level`` isosurface of ``f[iz, iy, ix]`` (in grid units) as the triangles of
    the piecewise-linear interpolant on the six tetrahedra of every cube. Returns
    ``(triangles, area, volume)``: the surface's area and the volume where
    ``f > level``, both exact for the interpolant. With ``fill``, writes each triangle's
    corners ``(x, y, z)`` to ``pts[t, 3, :]``, ordered so that the right-handed normal
    points out of the ``f > level`` side, and each corner's grid edge (its two node
    numbers as one integer) to ``keys[t, 3]``."""
    nz, ny, nx = f.shape
    nnode = nx * ny * nz
    vv = np.empty(4)
    node = np.empty(4, dtype=np.int64)
    pos = np.empty((4, 3))
    cut = np.empty((4, 3))
    ckey = np.empty(4, dtype=np.int64)
    ins = np.empty(4, dtype=np.int64)
    outs = np.empty(4, dtype=np.int64)
    ntri = 0
    area = 0.0
    vol6 = 0.0                     # six times the inside volume
    for iz in range(nz - 1):
        for iy in range(ny - 1):
            for ix in range(nx - 1):
                n_in = 0
                for c in range(8):
                    if f[iz + corners[c, 2], iy + corners[c, 1], ix + corners[c, 0]] > level:
                        n_in += 1
                if n_in == 0:
                    continue
                if n_in == 8:
                    vol6 += 6.0
                    continue
                for t in range(6):
                    m_in = 0
                    m_out = 0
                    for k in range(4):
                        c = tets[t, k]
                        px = ix + corners[c, 0]
                        py = iy + corners[c, 1]
                        pz = iz + corners[c, 2]
                        vv[k] = f[pz, py, px] - level
                        node[k] = (pz * ny + py) * nx + px
                        pos[k, 0] = px
                        pos[k, 1] = py
                        pos[k, 2] = pz
                        if vv[k] > 0.0:
                            ins[m_in] = k
                            m_in += 1
                        else:
                            outs[m_out] = k
                            m_out += 1
                    if m_in == 0:
                        continue
                    if m_in == 4:
                        vol6 += 1.0
                        continue
                    if m_in == 1 or m_in == 3:
                        lone = ins[0] if m_in == 1 else outs[0]
                        k = 0
                        frac = 1.0
                        for b in range(4):
                            if b != lone:
                                _cut(vv, pos, node, lone, b, nnode, cut, k, ckey)
                                frac *= vv[lone] / (vv[lone] - vv[b])
                                k += 1
                        # the corner tetrahedron at the lone vertex is that fraction of
                        # the whole (whose six-fold volume is 1 in grid units)
                        vol6 += frac if m_in == 1 else 1.0 - frac
                        ntr = 1
                    else:
                        a0, a1, b0, b1 = ins[0], ins[1], outs[0], outs[1]
                        # the four cuts in order around the quadrilateral
                        _cut(vv, pos, node, a0, b0, nnode, cut, 0, ckey)
                        _cut(vv, pos, node, a0, b1, nnode, cut, 1, ckey)
                        _cut(vv, pos, node, a1, b1, nnode, cut, 2, ckey)
                        _cut(vv, pos, node, a1, b0, nnode, cut, 3, ckey)
                        # the inside part is a prism (a0, c0, c1) - (a1, c3, c2): three
                        # tetrahedra (it is convex: a tetrahedron cut by a plane)
                        vol6 += (_tet6(pos[a0], cut[0], cut[1], pos[a1])
                                 + _tet6(cut[0], cut[1], pos[a1], cut[3])
                                 + _tet6(cut[1], pos[a1], cut[3], cut[2]))
                        ntr = 2
                    # the outward direction: from the inside vertices to the outside ones
                    ox = oy = oz = 0.0
                    for k in range(4):
                        sgn = -1.0 / m_in if vv[k] > 0.0 else 1.0 / (4 - m_in)
                        ox += sgn * pos[k, 0]
                        oy += sgn * pos[k, 1]
                        oz += sgn * pos[k, 2]
                    for tr in range(ntr):
                        i0, i1, i2 = (0, 1, 2) if tr == 0 else (0, 2, 3)
                        ux = cut[i1, 0] - cut[i0, 0]
                        uy = cut[i1, 1] - cut[i0, 1]
                        uz = cut[i1, 2] - cut[i0, 2]
                        wx = cut[i2, 0] - cut[i0, 0]
                        wy = cut[i2, 1] - cut[i0, 1]
                        wz = cut[i2, 2] - cut[i0, 2]
                        nxv = uy * wz - uz * wy
                        nyv = uz * wx - ux * wz
                        nzv = ux * wy - uy * wx
                        area += 0.5 * math.sqrt(nxv * nxv + nyv * nyv + nzv * nzv)
                        if fill:
                            if nxv * ox + nyv * oy + nzv * oz < 0.0:
                                i1, i2 = i2, i1
                            for e in range(3):
                                pts[ntri, 0, e] = cut[i0, e]
                                pts[ntri, 1, e] = cut[i1, e]
                                pts[ntri, 2, e] = cut[i2, e]
                            keys[ntri, 0] = ckey[i0]
                            keys[ntri, 1] = ckey[i1]
                            keys[ntri, 2] = ckey[i2]
                        ntri += 1
    return ntri, area, vol6 / 6.0


def isosurface_measure(field, spacing, level=0.5):
    """Area (m2) of the ``level`` isosurface of a 3D grid field ``[nz, ny, nx]`` of node
    ``spacing`` and the volume (m3) where the field exceeds ``level`` (marching
    tetrahedra: exact for the field's piecewise-linear interpolant on the tetrahedra of
    each cube). The field should be below ``level`` on the grid's faces."""
    f = np.ascontiguousarray(field, dtype=np.float64)
    _, a, v = _marching_tets(f, float(level), _CORNERS, _TETS, False,
                             np.empty((0, 3, 3)), np.empty((0, 3), dtype=np.int64))
    return float(a * spacing * spacing), float(v * spacing**3)


def isosurface(field, spacing, origin, level=0.5):
    """The ``level`` isosurface of a 3D grid field ``[nz, ny, nx]`` (node ``(ix, iy, iz)``
    at ``origin + (ix, iy, iz) spacing``) as a triangle mesh ``(vertices[n, 3],
    faces[m, 3])`` in m: vertices shared between triangles (one per cut grid edge), each
    face ordered so that its right-handed normal points out of the ``field > level``
    side. A closed surface inside the grid is watertight (every edge in two faces)."""
    f = np.ascontiguousarray(field, dtype=np.float64)
    empty_p, empty_k = np.empty((0, 3, 3)), np.empty((0, 3), dtype=np.int64)
    ntri, _, _ = _marching_tets(f, float(level), _CORNERS, _TETS, False, empty_p, empty_k)
    pts = np.empty((ntri, 3, 3))
    keys = np.empty((ntri, 3), dtype=np.int64)
    _marching_tets(f, float(level), _CORNERS, _TETS, True, pts, keys)
    uniq, first, faces = np.unique(keys.ravel(), return_index=True, return_inverse=True)
    verts = pts.reshape(-1, 3)[first] * spacing + np.asarray(origin, dtype=float)
    return verts, faces.reshape(-1, 3).astype(np.int64)


def sphericity(x, inside, h, spacing):
    """Sphericity of the phase in 3D: the surface of the sphere of equal volume over the
    surface of the interface, ``pi^(1/3) (6 V)^(2/3) / S`` (1 for a sphere, 0.806 for a
    cube), with ``S`` and ``V`` from the 0.5 isosurface of the indicator interpolated on a
    grid of ``spacing`` (:func:`indicator_grid_3d`, :func:`isosurface_measure`). Returns
    ``(sphericity, S, V)``; NaN without the phase."""
    if not np.any(inside):
        return float("nan"), float("nan"), float("nan")
    field, _ = indicator_grid_3d(x, inside, h, spacing)
    s, v = isosurface_measure(field, spacing, 0.5)
    if s <= 0.0:
        return float("nan"), s, v
    return float(math.pi ** (1.0 / 3.0) * (6.0 * v) ** (2.0 / 3.0) / s), s, v


# ---- connected pieces of a phase ------------------------------------------------------

@nb.njit(cache=True)
def _root(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@nb.njit(cache=True)
def _components(offsets, j, rx, ry, rz, inside, n, rmax, labels):
    """Union-find over the CSR pairs of ``inside`` particles closer than ``rmax``; writes
    each inside particle's piece label (0..k-1, -1 outside) and returns k. ``rz``: the z
    separations in 3D, :data:`sphframe.pairs.NO_Z` in 2D (the 2D version compiles
    without the z term)."""
    three = rz.ndim == 1
    parent = np.arange(n)
    r2 = rmax * rmax
    for i in range(n):
        if not inside[i]:
            continue
        for k in range(offsets[i], offsets[i + 1]):
            m = j[k]
            if m >= n or m == i or not inside[m]:
                continue
            d2 = rx[k] * rx[k] + ry[k] * ry[k]
            if three:
                d2 += rz[k] * rz[k]
            if d2 > r2:
                continue
            a = _root(parent, i)
            b = _root(parent, m)
            if a != b:
                if a < b:
                    parent[b] = a
                else:
                    parent[a] = b
    count = 0
    for i in range(n):
        labels[i] = -1
    for i in range(n):
        if inside[i] and parent[i] == i:
            labels[i] = count
            count += 1
    for i in range(n):
        if inside[i]:
            labels[i] = labels[_root(parent, i)]
    return count


def pieces(nbrs, inside, rmax):
    """Connected pieces of the phase: particles of ``inside`` joined when a neighbour pair
    (from the CSR list ``nbrs``, rows = the first ``len(inside)`` particles) is closer
    than ``rmax`` (in 2D or 3D: the lists' ``rz`` decides). Returns ``(count, labels)``
    with labels -1 outside the phase."""
    from .pairs import NO_Z

    n = inside.shape[0]
    labels = np.empty(n, dtype=np.int64)
    rz = getattr(nbrs, "rz", NO_Z)
    rz = NO_Z if rz is None or rz.ndim != 1 else rz
    k = _components(nbrs.offsets, nbrs.j, nbrs.rx, nbrs.ry, rz, inside.astype(np.bool_),
                    n, float(rmax), labels)
    return int(k), labels


# ---- extrema of a recorded time series -----------------------------------------------

def parabolic_peak(t, v, kind="max"):
    """The extremum of a sampled series ``v(t)``: the vertex of the parabola through the
    extreme record and its two neighbours, ``(t_peak, v_peak)``. At the first or last
    record (no neighbour on one side) that record itself. NaN records are skipped."""
    t = np.asarray(t, dtype=float)
    v = np.asarray(v, dtype=float)
    keep = np.isfinite(t) & np.isfinite(v)
    t, v = t[keep], v[keep]
    if t.size == 0:
        return float("nan"), float("nan")
    if kind not in ("max", "min"):
        raise ValueError(f"parabolic_peak: kind must be 'max' or 'min', got {kind!r}")
    k = int(np.argmax(v) if kind == "max" else np.argmin(v))
    if k == 0 or k == t.size - 1:
        return float(t[k]), float(v[k])
    # centred and scaled abscissa: well conditioned for any record spacing
    t0, s = t[k], t[k + 1] - t[k - 1]
    a, b, c = np.polyfit((t[k - 1:k + 2] - t0) / s, v[k - 1:k + 2], 2)
    if a == 0.0:
        return float(t[k]), float(v[k])
    x = -b / (2.0 * a)
    return float(t0 + x * s), float(c - b * b / (4.0 * a))
