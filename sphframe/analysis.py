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
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import xarray as xr

from .kernel import H_FACTOR, SUPPORT, w_and_f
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
    n = np.maximum(np.round((hi - lo) / dx).astype(np.int64), 1)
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


def to_grid(ds, field, dx, time=None, bounds=None, edge=0.5) -> xr.DataArray:
    """The particle ``field`` of the history ``ds`` at the record nearest ``time`` (s;
    default the last) on a regular grid of step ``dx`` (m): an :class:`xarray.DataArray`
    over ``(y, x)`` (coordinates in m, the nodes being cell centres), with a last
    ``component`` dimension (``x``, ``y``) for a vector field, the field's ``units`` and
    ``long_name``, and NaN outside the fluid (module docstring). ``field`` may be
    ``"phase"`` (the phase index). ``bounds=(x0, x1, y0, y1)`` sets the gridded rectangle
    (default: the particles' extent plus half a particle spacing)."""
    per_particle = [v for v in ds.data_vars if ds[v].dims[:2] == ("time", "particle")]
    if field != "phase" and field not in per_particle:
        raise ValueError(f"to_grid: no field '{field}' among the particle fields of the "
                         f"history: {['phase'] + per_particle}")
    k = _record(ds, time)
    x = ds["position"].values[k]
    values = ds["phase"].values if field == "phase" else ds[field].values[k]
    spacing = _spacing(ds, x)
    h = float(ds.attrs.get("smoothing_length", H_FACTOR * spacing))
    gx, gy, out, _ = grid_values(x, values, dx, spacing, h=h, bounds=bounds, edge=edge)
    src = ds[field]
    attrs = {a: src.attrs[a] for a in ("units", "long_name") if a in src.attrs}
    attrs["interpolation"] = (f"moving least squares, linear basis, cubic spline kernel "
                              f"h = {h:.6g} m; NaN where the Shepard sum < {edge:g}")
    coords = {"x": ("x", gx, {"units": "m", "long_name": "x"}),
              "y": ("y", gy, {"units": "m", "long_name": "y"}),
              "time": ((), float(ds["time"].values[k]), {"units": "s"})}
    if values.ndim == 2:
        coords["component"] = ("component", ["x", "y"][: values.shape[1]])
        return xr.DataArray(out, dims=("y", "x", "component"), coords=coords, name=field,
                            attrs=attrs)
    return xr.DataArray(out[:, :, 0], dims=("y", "x"), coords=coords, name=field,
                        attrs=attrs)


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


def interface(ds, time=None, dx=None):
    """The interface of the history ``ds`` at the record nearest ``time`` (s; default the
    last): the 0.5 contour of the phase indicator (phases other than the first are
    inside), gridded at ``dx`` (default half the particle spacing). A list of ``(n, 2)``
    polylines in m; empty for a single-phase history."""
    k = _record(ds, time)
    x = ds["position"].values[k]
    spacing = _spacing(ds, x)
    h = float(ds.attrs.get("smoothing_length", H_FACTOR * spacing))
    return indicator_lines(x, ds["phase"].values > 0, spacing, h=h, dx=dx)
