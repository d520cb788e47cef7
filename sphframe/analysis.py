"""Analysis of a history on a regular grid: particle fields interpolated to grid nodes, and
the interface between the phases as polylines.

:func:`to_grid` interpolates by *moving least squares* with a linear basis and the solver's
cubic-spline kernel (``h`` of the history): at each node ``g`` it fits
``f(x) ~ a0 + a . (x - g)`` to the particles within ``2h``, weighting each by
``W(|x_j - g|, h)``, and takes ``a0``. A linear field is reproduced exactly (to round-off)
wherever the fit is determined, so the interpolation error is second order in the particle
spacing for a smooth field, also close to the fluid's edge, where a plain kernel sum loses
its consistency. A node is masked (NaN) outside the fluid: where the particles' kernel sum
``sum_j W V_j`` (``V_j = dx^2``, the Shepard sum, ~1 inside the fluid and ~1/2 on its edge)
is below ``edge`` (default 0.5), i.e. beyond about half a particle spacing from the last
particles. The node loop is a numba kernel over a cell list of the particles
(:mod:`sphframe.neighbours`' counting sort). Periodic images are not added: on a periodic
axis the fit near the seam is one-sided (still first-order consistent).

:func:`interface` returns the 0.5 contour of the phase indicator (1 on particles of the
phases other than the first, 0 on the first), gridded this way at half the particle
spacing, as a list of ``(n, 2)`` polylines in metres (contour lines by contourpy, which
matplotlib brings).

A 3D history is gridded the same way with the basis ``(1, x, y, z)`` (a 4 x 4 fit per node,
the Shepard sum with the 3D kernel, ``V_j = dx^3``): :func:`to_grid` returns the box of
nodes ``(z, y, x)``, or with ``slice="z=0.5"`` (``("z", 0.5)``; any axis) the plane of
nodes at that position, over its two axes; :func:`interface` returns the 0.5 isosurface as
a triangle mesh ``(vertices, faces)`` (marching tetrahedra,
:func:`sphframe.diagnostics.isosurface`), or with ``slice`` the contour lines in that
plane.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import xarray as xr

from .kernel import H_FACTOR, SUPPORT, normalisation, w_and_f, w_and_f_scaled
from .neighbours import _cell_of, _counting_sort


@nb.njit(parallel=True, cache=True)
def _mls(x, f, start, order, lo, inv, ncx, ncy, gx, gy, h, vol, edge, out, shep):
    """Linear moving-least-squares value of every component of ``f`` at the grid nodes
    ``(gx[ix], gy[iy])``; NaN where the Shepard sum is below ``edge`` or the fit is singular."""
    ny, nxg = gy.shape[0], gx.shape[0]
    nc = f.shape[1]
    r2max = (SUPPORT * h) ** 2
    for iy in nb.prange(ny):
        b = np.empty((nc, 3))
        for ix in range(nxg):
            px, py = gx[ix], gy[iy]
            cx = min(max(int(math.floor((px - lo[0]) * inv[0])), 0), ncx - 1)
            cy = min(max(int(math.floor((py - lo[1]) * inv[1])), 0), ncy - 1)
            s0 = sx = sy = sxx = sxy = syy = 0.0
            b[:, :] = 0.0
            for yy in range(max(cy - 1, 0), min(cy + 1, ncy - 1) + 1):
                for xx in range(max(cx - 1, 0), min(cx + 1, ncx - 1) + 1):
                    c = yy * ncx + xx
                    for m in range(start[c], start[c + 1]):
                        j = order[m]
                        dx = x[j, 0] - px
                        dy = x[j, 1] - py
                        r2 = dx * dx + dy * dy
                        if r2 >= r2max:
                            continue
                        w, _ = w_and_f(math.sqrt(r2), h)
                        # offsets in units of h keep the 3x3 system well scaled
                        u = dx / h
                        v = dy / h
                        s0 += w
                        sx += w * u
                        sy += w * v
                        sxx += w * u * u
                        sxy += w * u * v
                        syy += w * v * v
                        for k in range(nc):
                            b[k, 0] += w * f[j, k]
                            b[k, 1] += w * u * f[j, k]
                            b[k, 2] += w * v * f[j, k]
            shep[iy, ix] = s0 * vol
            if s0 * vol < edge:
                for k in range(nc):
                    out[iy, ix, k] = np.nan
                continue
            # first row of the inverse of [[s0, sx, sy], [sx, sxx, sxy], [sy, sxy, syy]]
            c00 = sxx * syy - sxy * sxy
            c01 = sy * sxy - sx * syy
            c02 = sx * sxy - sy * sxx
            det = s0 * c00 + sx * c01 + sy * c02
            if not (abs(det) > 1e-12 * s0 * s0 * s0):
                for k in range(nc):
                    out[iy, ix, k] = np.nan
                continue
            for k in range(nc):
                out[iy, ix, k] = (c00 * b[k, 0] + c01 * b[k, 1] + c02 * b[k, 2]) / det


def _record(ds, time):
    """Index of the record nearest ``time`` (s); the last record for None."""
    t = ds["time"].values
    if t.size == 0:
        raise ValueError("analysis: the history has no record yet")
    if time is None:
        return t.size - 1
    time = float(time)
    span = max(float(t[-1] - t[0]), 1e-300)
    if not (t[0] - 1e-9 * span <= time <= t[-1] + 1e-9 * span):
        raise ValueError(f"analysis: time = {time:g} s is outside the history's range "
                         f"[{t[0]:g}, {t[-1]:g}] s")
    return int(np.argmin(np.abs(t - time)))


def _spacing(ds, x):
    if "dx" in ds.attrs:
        return float(ds.attrs["dx"])
    ext = np.ptp(x, axis=0)
    if x.shape[1] == 3:
        return float((max(ext[0] * ext[1] * ext[2], 1e-300) / x.shape[0]) ** (1.0 / 3.0))
    return float(np.sqrt(max(ext[0] * ext[1], 1e-300) / x.shape[0]))


def grid_values(x, values, dx, spacing, h=None, bounds=None, edge=0.5):
    """Interpolate particle ``values`` (``(n,)`` or ``(n, c)``) at positions ``x`` of
    particle ``spacing`` onto the nodes of a grid of step ``dx`` (m). ``bounds``
    ``(x0, x1, y0, y1)`` default to the particles' extent plus half a spacing; nodes are
    the cell centres of the grid covering them. Returns ``(gx, gy, field[ny, nx, c],
    shepard[ny, nx])``."""
    dx = float(dx)
    if not (dx > 0 and math.isfinite(dx)):
        raise ValueError(f"to_grid: dx = {dx!r} must be a positive length (m)")
    x = np.ascontiguousarray(x, dtype=np.float64)
    f = np.asarray(values, dtype=np.float64)
    f = np.ascontiguousarray(f.reshape(f.shape[0], -1))
    h = H_FACTOR * spacing if h is None else float(h)
    if bounds is None:
        lo = x.min(axis=0) - 0.5 * spacing
        hi = x.max(axis=0) + 0.5 * spacing
    else:
        x0, x1, y0, y1 = map(float, bounds)
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"to_grid: bounds = {bounds!r} must be (x0, x1, y0, y1) with "
                             f"x1 > x0 and y1 > y0")
        lo, hi = np.array([x0, y0]), np.array([x1, y1])
    n = _check_nodes(lo, hi, dx)
    gx = lo[0] + dx * (np.arange(n[0]) + 0.5)
    gy = lo[1] + dx * (np.arange(n[1]) + 0.5)
    # cells of the kernel support over the particles and the grid
    clo = np.minimum(x.min(axis=0), lo)
    ext = np.maximum(np.maximum(x.max(axis=0), hi) - clo, 1e-300)
    nc = np.maximum(np.floor(ext / (SUPPORT * h)).astype(np.int64), 1)
    inv = nc / ext
    cell = np.empty(x.shape[0], dtype=np.int64)
    _cell_of(x, clo, inv, int(nc[0]), int(nc[1]), 1, cell)
    start = np.empty(int(nc[0] * nc[1]) + 1, dtype=np.int64)
    order = np.empty(x.shape[0], dtype=np.int64)
    _counting_sort(cell, int(nc[0] * nc[1]), start, order)
    out = np.empty((gy.size, gx.size, f.shape[1]))
    shep = np.empty((gy.size, gx.size))
    _mls(x, f, start, order, clo, inv, int(nc[0]), int(nc[1]), gx, gy, h, spacing**2,
         float(edge), out, shep)
    return gx, gy, out, shep


def to_grid(ds, field, dx, time=None, bounds=None, edge=0.5, slice=None) -> xr.DataArray:
    """The particle ``field`` of the history ``ds`` at the record nearest ``time`` (s;
    default the last) on a regular grid of step ``dx`` (m): an :class:`xarray.DataArray`
    over ``(y, x)`` (coordinates in m, the nodes being cell centres), with a last
    ``component`` dimension (``x``, ``y``) for a vector field, the field's ``units`` and
    ``long_name``, and NaN outside the fluid (module docstring). ``field`` may be
    ``"phase"`` (the phase index). ``bounds=(x0, x1, y0, y1)`` sets the gridded rectangle
    (default: the particles' extent plus half a particle spacing).

    A 3D history gives the box of nodes over ``(z, y, x)`` (components ``x``, ``y``,
    ``z``; ``bounds=(x0, x1, y0, y1, z0, z1)``), or with ``slice`` (``"z=0.5"`` or
    ``("z", 0.5)``, any axis) the plane of nodes at that position over its two axes in
    the order ``(z, y, x)`` keeps (``(y, x)`` for a z slice, ``(z, x)`` for y, ``(z, y)``
    for x), the plane's position a scalar coordinate; ``bounds`` are then the plane's
    rectangle, its first axis first (``(x0, x1, y0, y1)`` for a z slice)."""
    per_particle = [v for v in ds.data_vars if ds[v].dims[:2] == ("time", "particle")]
    if field != "phase" and field not in per_particle:
        raise ValueError(f"to_grid: no field '{field}' among the particle fields of the "
                         f"history: {['phase'] + per_particle}")
    k = _record(ds, time)
    x = ds["position"].values[k]
    values = ds["phase"].values if field == "phase" else ds[field].values[k]
    spacing = _spacing(ds, x)
    h = float(ds.attrs.get("smoothing_length", H_FACTOR * spacing))
    src = ds[field]
    attrs = {a: src.attrs[a] for a in ("units", "long_name") if a in src.attrs}
    attrs["interpolation"] = (f"moving least squares, linear basis, cubic spline kernel "
                              f"h = {h:.6g} m; NaN where the Shepard sum < {edge:g}")
    if x.shape[1] == 3:
        return _to_grid_3d(ds, field, dx, k, x, values, spacing, h, bounds, edge, slice,
                           attrs)
    if slice is not None:
        raise ValueError("to_grid: a slice needs a 3D history; this one is 2D")
    gx, gy, out, _ = grid_values(x, values, dx, spacing, h=h, bounds=bounds, edge=edge)
    coords = {"x": ("x", gx, {"units": "m", "long_name": "x"}),
              "y": ("y", gy, {"units": "m", "long_name": "y"}),
              "time": ((), float(ds["time"].values[k]), {"units": "s"})}
    if values.ndim == 2:
        coords["component"] = ("component", ["x", "y"][: values.shape[1]])
        return xr.DataArray(out, dims=("y", "x", "component"), coords=coords, name=field,
                            attrs=attrs)
    return xr.DataArray(out[:, :, 0], dims=("y", "x"), coords=coords, name=field,
                        attrs=attrs)


def _plane_nodes(x, spacing, dx, slice_, bounds=None, lo=None, hi=None):
    """The nodes ``[gx, gy, gz]`` of the plane ``slice_`` (the sliced axis one node at the
    plane's position), the axis index and the two in-plane axes."""
    ax, pos = _slice_of(slice_)
    lo = x.min(axis=0) - 0.5 * spacing if lo is None else lo
    hi = x.max(axis=0) + 0.5 * spacing if hi is None else hi
    if not (lo[ax] <= pos <= hi[ax]):
        raise ValueError(f"analysis: the slice {'xyz'[ax]}={pos:g} is outside the "
                         f"particles' extent [{lo[ax]:g}, {hi[ax]:g}] m along {'xyz'[ax]}")
    plane = [a for a in range(3) if a != ax]
    lo, hi = lo.copy(), hi.copy()
    if bounds is not None:
        b = [float(v) for v in bounds]
        if len(b) != 4 or not (b[1] > b[0] and b[3] > b[2]):
            raise ValueError(f"to_grid: bounds = {bounds!r} must be the plane's rectangle "
                             f"({'xyz'[plane[0]]}0, {'xyz'[plane[0]]}1, {'xyz'[plane[1]]}0, "
                             f"{'xyz'[plane[1]]}1) with increasing pairs")
        lo[plane[0]], hi[plane[0]], lo[plane[1]], hi[plane[1]] = b
    g = [None, None, None]
    g[ax] = np.array([pos])
    _check_nodes(lo[plane], hi[plane], dx)
    for a in plane:
        g[a] = _nodes(lo[a], hi[a], dx)
    return g, ax, plane


def _to_grid_3d(ds, field, dx, k, x, values, spacing, h, bounds, edge, slice_, attrs):
    dx = float(dx)
    if not (dx > 0 and math.isfinite(dx)):
        raise ValueError(f"to_grid: dx = {dx!r} must be a positive length (m)")
    names = ("x", "y", "z")
    if slice_ is not None:
        g, ax, plane = _plane_nodes(x, spacing, dx, slice_, bounds)
    else:
        lo = x.min(axis=0) - 0.5 * spacing
        hi = x.max(axis=0) + 0.5 * spacing
        if bounds is not None:
            b = [float(v) for v in bounds]
            if len(b) != 6 or not all(b[2 * a + 1] > b[2 * a] for a in range(3)):
                raise ValueError(f"to_grid: bounds = {bounds!r} must be (x0, x1, y0, y1, z0, "
                                 f"z1) with x1 > x0, y1 > y0 and z1 > z0")
            lo, hi = np.array(b[0::2]), np.array(b[1::2])
        _check_nodes(lo, hi, dx)
        g = [_nodes(lo[a], hi[a], dx) for a in range(3)]
    out, _ = grid_values_3d(x, values, spacing, g[0], g[1], g[2], h=h, edge=edge)
    coords = {names[a]: (names[a], g[a], {"units": "m", "long_name": names[a]})
              for a in range(3)}
    coords["time"] = ((), float(ds["time"].values[k]), {"units": "s"})
    dims = ["z", "y", "x"]
    if slice_ is not None:
        out = np.take(out, 0, axis=2 - ax)
        coords[names[ax]] = ((), float(g[ax][0]), {"units": "m", "long_name": names[ax]})
        dims.remove(names[ax])
    if values.ndim == 2:
        coords["component"] = ("component", list(names[: values.shape[1]]))
        return xr.DataArray(out, dims=(*dims, "component"), coords=coords, name=field,
                            attrs=attrs)
    return xr.DataArray(out[..., 0], dims=tuple(dims), coords=coords, name=field,
                        attrs=attrs)


def indicator_surface(x, inside, spacing, h=None, dx=None):
    """The 3D :func:`indicator_lines`: the 0.5 isosurface of the indicator ``inside``,
    gridded at ``dx`` (default half the spacing) over the phase's particles plus ``2h +
    2 dx``, as ``(vertices[n, 3], faces[m, 3])`` in m (nodes outside the fluid count as
    outside, so the surface closes on a wall)."""
    from .diagnostics import isosurface

    inside = np.asarray(inside, dtype=bool)
    if not inside.any() or inside.all():
        return np.empty((0, 3)), np.empty((0, 3), dtype=np.int64)
    h = H_FACTOR * spacing if h is None else float(h)
    dx = 0.5 * spacing if dx is None else float(dx)
    margin = 2.0 * h + 2.0 * dx
    lo = x[inside].min(axis=0) - margin
    hi = x[inside].max(axis=0) + margin
    g = [_nodes(lo[a], hi[a], dx) for a in range(3)]
    out, _ = grid_values_3d(x, inside.astype(np.float64), spacing, g[0], g[1], g[2], h=h)
    field = np.nan_to_num(out[..., 0], nan=0.0)
    return isosurface(field, dx, (g[0][0], g[1][0], g[2][0]), 0.5)


def indicator_slice_lines(x, inside, spacing, slice_, h=None, dx=None):
    """The 0.5 contour of the indicator ``inside`` in the plane ``slice_`` of a 3D particle
    set: a list of ``(n, 2)`` polylines in the plane's two axes (in the order x, y, z
    keeps: ``(x, y)`` for a z slice, ``(x, z)`` for y, ``(y, z)`` for x)."""
    import contourpy

    inside = np.asarray(inside, dtype=bool)
    if not inside.any() or inside.all():
        return []
    h = H_FACTOR * spacing if h is None else float(h)
    dx = 0.5 * spacing if dx is None else float(dx)
    g, ax, plane = _plane_nodes(x, spacing, dx, slice_)
    out, _ = grid_values_3d(x, inside.astype(np.float64), spacing, g[0], g[1], g[2], h=h)
    f2 = np.take(out[..., 0], 0, axis=2 - ax)
    gen = contourpy.contour_generator(g[plane[0]], g[plane[1]], f2, line_type="Separate")
    return [np.asarray(line, dtype=float) for line in gen.lines(0.5) if len(line) > 1]


def indicator_lines(x, inside, spacing, h=None, dx=None):
    """The 0.5 contour of the indicator ``inside`` (bool per particle), gridded at ``dx``
    (default half the spacing) with a margin of ``2h`` around the particles; a list of
    ``(n, 2)`` arrays in m (closed curves repeat their first point)."""
    import contourpy

    inside = np.asarray(inside, dtype=bool)
    if not inside.any() or inside.all():
        return []
    h = H_FACTOR * spacing if h is None else float(h)
    dx = 0.5 * spacing if dx is None else float(dx)
    gx, gy, out, _ = grid_values(x, inside.astype(np.float64), dx, spacing, h=h)
    gen = contourpy.contour_generator(gx, gy, out[:, :, 0], line_type="Separate")
    return [np.asarray(line, dtype=float) for line in gen.lines(0.5) if len(line) > 1]


def interface(ds, time=None, dx=None, slice=None):
    """The interface of the history ``ds`` at the record nearest ``time`` (s; default the
    last): the 0.5 contour of the phase indicator (phases other than the first are
    inside), gridded at ``dx`` (default half the particle spacing). A list of ``(n, 2)``
    polylines in m; empty for a single-phase history.

    In 3D: the 0.5 isosurface, ``(vertices[n, 3], faces[m, 3])`` in m (each face's
    right-handed normal pointing out of the dispersed phase; empty arrays for a
    single-phase history), or with ``slice`` (``"z=0.5"`` or ``("z", 0.5)``) the contour
    lines in that plane, in its two axes (:func:`indicator_slice_lines`)."""
    k = _record(ds, time)
    x = ds["position"].values[k]
    spacing = _spacing(ds, x)
    h = float(ds.attrs.get("smoothing_length", H_FACTOR * spacing))
    inside = ds["phase"].values > 0
    if x.shape[1] == 3:
        if slice is not None:
            return indicator_slice_lines(x, inside, spacing, slice, h=h, dx=dx)
        return indicator_surface(x, inside, spacing, h=h, dx=dx)
    if slice is not None:
        raise ValueError("interface: a slice needs a 3D history; this one is 2D")
    return indicator_lines(x, inside, spacing, h=h, dx=dx)


# ---- 3D: moving least squares on a box of nodes or a plane, the 0.5 isosurface ---------

@nb.njit(cache=True, inline="always")
def _first_row_solve(m, e):
    """Solve the 4 x 4 system ``m y = e_0`` (``m`` overwritten) by Gaussian elimination with
    partial pivoting; returns False when a pivot is negligible against the largest
    diagonal entry (an undetermined fit)."""
    scale = max(max(abs(m[0, 0]), abs(m[1, 1])), max(abs(m[2, 2]), abs(m[3, 3])))
    for k in range(4):
        e[k] = 1.0 if k == 0 else 0.0
    for c in range(4):
        p = c
        for r in range(c + 1, 4):
            if abs(m[r, c]) > abs(m[p, c]):
                p = r
        if not (abs(m[p, c]) > 1e-10 * scale):
            return False
        if p != c:
            for k in range(4):
                t = m[c, k]
                m[c, k] = m[p, k]
                m[p, k] = t
            t = e[c]
            e[c] = e[p]
            e[p] = t
        for r in range(c + 1, 4):
            fct = m[r, c] / m[c, c]
            for k in range(c, 4):
                m[r, k] -= fct * m[c, k]
            e[r] -= fct * e[c]
    for c in range(3, -1, -1):
        s = e[c]
        for k in range(c + 1, 4):
            s -= m[c, k] * e[k]
        e[c] = s / m[c, c]
    return True


@nb.njit(parallel=True, cache=True)
def _mls3(x, f, start, order, lo, inv, nc, gx, gy, gz, h, a, vol, edge, out, shep):
    """The 3D :func:`_mls`: linear moving least squares of every component of ``f`` at the
    nodes ``(gx[ix], gy[iy], gz[iz])`` (``out[iz, iy, ix, c]``), the Shepard sum with the
    3D kernel normalisation ``a``; NaN where that sum is below ``edge`` or the fit is
    undetermined."""
    nz, ny, nxg = gz.shape[0], gy.shape[0], gx.shape[0]
    ncomp = f.shape[1]
    r2max = (SUPPORT * h) ** 2
    for izy in nb.prange(nz * ny):
        iz = izy // ny
        iy = izy % ny
        b = np.empty((ncomp, 4))
        m = np.empty((4, 4))
        y = np.empty(4)
        for ix in range(nxg):
            px, py, pz = gx[ix], gy[iy], gz[iz]
            cx = min(max(int(math.floor((px - lo[0]) * inv[0])), 0), nc[0] - 1)
            cy = min(max(int(math.floor((py - lo[1]) * inv[1])), 0), nc[1] - 1)
            cz = min(max(int(math.floor((pz - lo[2]) * inv[2])), 0), nc[2] - 1)
            m[:, :] = 0.0
            b[:, :] = 0.0
            s0 = 0.0
            for zz in range(max(cz - 1, 0), min(cz + 1, nc[2] - 1) + 1):
                for yy in range(max(cy - 1, 0), min(cy + 1, nc[1] - 1) + 1):
                    for xx in range(max(cx - 1, 0), min(cx + 1, nc[0] - 1) + 1):
                        c = (zz * nc[1] + yy) * nc[0] + xx
                        for q in range(start[c], start[c + 1]):
                            j = order[q]
                            dx = x[j, 0] - px
                            dy = x[j, 1] - py
                            dz = x[j, 2] - pz
                            r2 = dx * dx + dy * dy + dz * dz
                            if r2 >= r2max:
                                continue
                            w, _ = w_and_f_scaled(math.sqrt(r2), h, a)
                            s0 += w
                            # the basis (1, offsets in units of h): a well-scaled system
                            u0, u1, u2 = dx / h, dy / h, dz / h
                            m[0, 0] += w
                            m[0, 1] += w * u0
                            m[0, 2] += w * u1
                            m[0, 3] += w * u2
                            m[1, 1] += w * u0 * u0
                            m[1, 2] += w * u0 * u1
                            m[1, 3] += w * u0 * u2
                            m[2, 2] += w * u1 * u1
                            m[2, 3] += w * u1 * u2
                            m[3, 3] += w * u2 * u2
                            for k in range(ncomp):
                                fj = f[j, k]
                                b[k, 0] += w * fj
                                b[k, 1] += w * u0 * fj
                                b[k, 2] += w * u1 * fj
                                b[k, 3] += w * u2 * fj
            shep[iz, iy, ix] = s0 * vol
            if s0 * vol < edge:
                for k in range(ncomp):
                    out[iz, iy, ix, k] = np.nan
                continue
            for r in range(1, 4):
                for k in range(r):
                    m[r, k] = m[k, r]
            if not _first_row_solve(m, y):
                for k in range(ncomp):
                    out[iz, iy, ix, k] = np.nan
                continue
            # a0 = e_0 . M^-1 b = (M^-1 e_0) . b, M symmetric
            for k in range(ncomp):
                out[iz, iy, ix, k] = (y[0] * b[k, 0] + y[1] * b[k, 1] + y[2] * b[k, 2]
                                      + y[3] * b[k, 3])


def grid_values_3d(x, values, spacing, gx, gy, gz, h=None, edge=0.5):
    """Interpolate particle ``values`` (``(n,)`` or ``(n, c)``) at 3D positions ``x`` of
    particle ``spacing`` onto the nodes ``gx x gy x gz`` (1D arrays of m; one of them of
    length 1 for a plane). Returns ``(field[nz, ny, nx, c], shepard[nz, ny, nx])``."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    f = np.asarray(values, dtype=np.float64)
    f = np.ascontiguousarray(f.reshape(f.shape[0], -1))
    h = H_FACTOR * spacing if h is None else float(h)
    g = [np.ascontiguousarray(a, dtype=np.float64) for a in (gx, gy, gz)]
    glo = np.array([a.min() for a in g])
    ghi = np.array([a.max() for a in g])
    clo = np.minimum(x.min(axis=0), glo)
    ext = np.maximum(np.maximum(x.max(axis=0), ghi) - clo, 1e-300)
    nc = np.maximum(np.floor(ext / (SUPPORT * h)).astype(np.int64), 1)
    inv = nc / ext
    cell = np.empty(x.shape[0], dtype=np.int64)
    _cell_of(x, clo, inv, int(nc[0]), int(nc[1]), int(nc[2]), cell, np.empty(0))
    ncell = int(nc.prod())
    start = np.empty(ncell + 1, dtype=np.int64)
    order = np.empty(x.shape[0], dtype=np.int64)
    _counting_sort(cell, ncell, start, order)
    out = np.empty((g[2].size, g[1].size, g[0].size, f.shape[1]))
    shep = np.empty((g[2].size, g[1].size, g[0].size))
    _mls3(x, f, start, order, clo, inv, nc, g[0], g[1], g[2], h, normalisation(h, 3),
          spacing**3, float(edge), out, shep)
    return out, shep


#: the most nodes :func:`to_grid` builds (about 0.4 GB per component in float64)
MAX_NODES = 50_000_000


def _node_count(lo, hi, dx) -> int:
    """Cell-centre nodes of step ``dx`` covering ``[lo, hi]`` along one axis."""
    return max(int(round(min((hi - lo) / dx, 1e15))), 1)


def _check_nodes(lo, hi, dx):
    """The node counts per axis of a grid of step ``dx`` over ``[lo, hi]``, refused
    above :data:`MAX_NODES` in all (an allocation error from numpy says nothing of dx)."""
    n = [_node_count(a, b, dx) for a, b in zip(lo, hi, strict=True)]
    total = float(np.prod(np.array(n, dtype=float)))
    if total > MAX_NODES:
        size = " x ".join(f"{b - a:.4g}" for a, b in zip(lo, hi, strict=True))
        raise ValueError(f"to_grid: dx = {dx:g} m gives {total:.3g} nodes over the "
                         f"{size} m box (at most {MAX_NODES:.3g}); take a larger dx")
    return n


def _nodes(lo, hi, dx):
    """Cell-centre nodes of step ``dx`` covering ``[lo, hi]``."""
    return lo + dx * (np.arange(_node_count(lo, hi, dx)) + 0.5)


def _slice_of(slice_, owner="analysis"):
    """``"z=0.5"`` or ``("z", 0.5)`` -> ``(axis index, position)``."""
    from .plotting import parse_slice

    axis, value = parse_slice(slice_, owner) if isinstance(slice_, str) else slice_
    if axis not in ("x", "y", "z"):
        raise ValueError(f"analysis: slice axis must be x, y or z, got {axis!r}")
    return "xyz".index(axis), float(value)
