"""Figures from a history file alone: particle snapshots, interface, streamlines, field
arrows, time series of the scalar diagnostics, and for rising bubbles (histories with the
``interface`` diagnostics and a ``t_star_unit`` in the scene's meta) centroid and rise
velocity against the dimensionless time t* (matplotlib, the ``plot`` extra)."""

from __future__ import annotations

import json

import numpy as np


def t_star_unit(ds):
    """The case's time scale (s) from the scene stored in the history, or None."""
    try:
        return float(json.loads(ds.attrs["scene"])["meta"]["t_star_unit"])
    except (KeyError, TypeError, ValueError):
        return None


def _grid_step(ds, k, n):
    """A grid step giving about ``n`` nodes along the longer side of record ``k``."""
    return float(np.ptp(ds["position"].values[k], axis=0).max()) / n


def parse_slice(text, owner="plot"):
    """``"z=0.5"`` -> ``("z", 0.5)``: the plane of a 3D history's snapshot (``owner``
    names the caller in the error)."""
    axis, sep, value = str(text).partition("=")
    try:
        v = float(value)
    except ValueError:
        v = None
    if not sep or axis.strip() not in ("x", "y", "z") or v is None or not np.isfinite(v):
        raise ValueError(f"{owner}: slice must be AXIS=VALUE with AXIS x, y or z and a finite "
                         f"position (m), e.g. z=0.5; got {text!r}")
    return axis.strip(), v


def _slab(ds, x, slice_):
    """The particles of a 3D record within half a particle spacing of the plane
    ``slice_`` (``(axis, position)``; None: the particle layer nearest the mid-plane of
    z), the two in-plane axes and the plane's position: ``(mask, (a, b), position)``."""
    axis, value = slice_ if slice_ is not None else ("z", None)
    k = "xyz".index(axis)
    spacing = ds.attrs.get("dx")
    if spacing is None:                 # not an sphframe history: the mean spacing
        spacing = float(np.prod(np.ptp(x, axis=0)) / x.shape[0]) ** (1.0 / 3.0)
    spacing = float(spacing)
    if value is None:
        value = 0.5 * (x[:, k].min() + x[:, k].max())       # the mid-plane
    if x[:, k].min() - 0.5 * spacing <= value <= x[:, k].max() + 0.5 * spacing:
        # the particle layer nearest the plane (a plane between two layers, such as the
        # mid-plane of an even lattice, would otherwise hold none or both), found in the
        # first record, so that every snapshot of a history shows the same plane
        ref = x
        if "position" in ds and ds["position"].shape[-1] == x.shape[1]:
            ref = np.asarray(ds["position"].values[0])
        value = float(ref[np.argmin(np.abs(ref[:, k] - value)), k])
    keep = np.abs(x[:, k] - value) <= 0.5 * spacing
    if not keep.any():
        raise ValueError(f"plot: the slice {axis}={value:g} holds no particle (positions span "
                         f"[{x[:, k].min():g}, {x[:, k].max():g}] m along {axis})")
    return keep, tuple(a for a in range(3) if a != k), value


def snapshot(ds, k, field=None, ax=None, streamlines=False, arrows=None, contour=True,
             slice=None):
    """Draw record ``k``: particles coloured by phase or by ``field``; the interface (the
    0.5 contour of the phase indicator, :func:`sphframe.analysis.interface`); optional
    streamlines of the velocity and arrows of a saved vector field (e.g.
    ``"electric_field"``), both from :func:`sphframe.analysis.to_grid`.

    A 3D history is drawn as the slab of particles within half a spacing of a plane,
    ``slice`` ``(axis, position)`` (default: the mid-plane of z), in that plane's axes;
    with the interface's contour in that plane; streamlines and arrows are 2D only."""
    import matplotlib.pyplot as plt

    from .analysis import interface, to_grid

    three = ds.sizes.get("spatial", 2) == 3
    if slice is not None and not three:
        raise ValueError("plot: a slice needs a 3D history; this one is 2D")
    if three and (streamlines or arrows):
        raise ValueError("plot: streamlines and arrows are drawn for 2D histories only; a "
                         "3D history is drawn as a slice of particles")

    per_particle = [v for v in ds.data_vars if "particle" in ds[v].dims]
    if field not in (None, "phase") and field not in per_particle:
        raise ValueError(f"plot: no field '{field}' among the particle fields of the history: "
                         f"{per_particle}")
    # vectors of the space (a tensor's rows or a fixed-size vector are no arrows)
    vectors = [v for v in per_particle if ds[v].dims[-1] == "spatial" and ds[v].ndim == 3]
    if arrows and arrows not in vectors:
        raise ValueError(f"plot: arrows = '{arrows}' is not a saved vector field; vector "
                         f"fields: {vectors}")
    ax = ax or plt.gca()
    x = ds["position"].values[k]
    keep, (a0, a1), pos = (_slab(ds, x, slice) if three
                           else (np.ones(x.shape[0], dtype=bool), (0, 1), None))
    if field is None or field == "phase":
        c = ds["phase"].values
        sc = ax.scatter(x[keep, a0], x[keep, a1], c=c[keep], s=3, cmap="coolwarm", vmin=0,
                        vmax=max(1, int(c.max())))
        label = "phase"
    else:
        v = ds[field].values[k]
        if v.ndim >= 2:
            # a vector by its length, a tensor by its Frobenius norm
            v = v.reshape(v.shape[0], -1)
            v = np.hypot(v[:, 0], v[:, 1]) if v.shape[1] == 2 else np.sqrt((v * v).sum(1))
            label = f"|{field}|"
        else:
            label = field
        sc = ax.scatter(x[keep, a0], x[keep, a1], c=v[keep], s=3, cmap="viridis")
        units = ds[field].attrs.get("units", "")
        label += f" ({units})" if units and units != "1" else ""
    plt.colorbar(sc, ax=ax, label=label, shrink=0.8)
    tk = float(ds.time[k])
    if contour and int(ds["phase"].values.max()) > 0:
        # the 0.5 contour of the phase indicator (sphframe.analysis.interface), in 3D in
        # the slice's plane (its two axes in the order a0, a1 drawn here)
        lines = (interface(ds, time=tk, slice=("xyz"[3 - a0 - a1], pos)) if three
                 else interface(ds, time=tk))
        for line in lines:
            ax.plot(line[:, 0], line[:, 1], color="red", linewidth=1.2)
    if streamlines:
        g = to_grid(ds, "velocity", _grid_step(ds, k, 80), time=tk)
        gu, gv = g.sel(component="x").values, g.sel(component="y").values
        if np.isfinite(gu).any() and np.nanmax(np.hypot(gu, gv)) > 0:
            ax.streamplot(g.x.values, g.y.values, np.nan_to_num(gu), np.nan_to_num(gv),
                          color="k", linewidth=0.6, density=1.0)
    if arrows:
        # sampled on a coarse grid (about 24 arrows along the longer side), unit length
        # with the magnitude in the colour bar of the field itself
        g = to_grid(ds, arrows, _grid_step(ds, k, 24), time=tk)
        ex, ey = g.sel(component="x").values, g.sel(component="y").values
        gx, gy = np.meshgrid(g.x.values, g.y.values)
        mag = np.hypot(ex, ey)
        ok = np.isfinite(mag) & (mag > 0)
        ax.quiver(gx[ok], gy[ok], ex[ok] / mag[ok], ey[ok] / mag[ok], color="k",
                  pivot="mid", width=0.002, scale=40, alpha=0.7)
    ax.set_aspect("equal")
    unit = t_star_unit(ds)
    title = f"t = {tk:.4g} s"
    if unit:
        title += f"  (t* = {tk / unit:.3g})"
    if three:
        title += f", {slice[0] if slice is not None else 'z'} = {pos:.3g} m"
    ax.set_title(title)
    ax.set_xlabel(f"{'xyz'[a0]} (m)")
    ax.set_ylabel(f"{'xyz'[a1]} (m)")
    return ax


def time_series(ds, names=None, ax=None):
    """Plot the scalar diagnostics (variables over ``time`` only) against time."""
    import matplotlib.pyplot as plt

    names = names or [v for v in ds.data_vars
                      if ds[v].dims == ("time",) and v not in ("step", "dt")]
    fig, axes = plt.subplots(len(names), 1, figsize=(6, 1.8 * len(names)), sharex=True,
                             squeeze=False)
    for a, name in zip(axes[:, 0], names):
        a.plot(ds.time.values, ds[name].values, "-o", ms=2)
        units = ds[name].attrs.get("units", "")
        a.set_ylabel(f"{name}\n({units})" if units else name, fontsize=8)
        a.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    return fig


def rise_history(ds, length=None):
    """Paper Fig. 4: the bubble's centroid height over ``length`` (default: the bubble
    diameter from its initial area) and its mean rise velocity against t*; below them the
    circularity and the number of pieces when recorded."""
    import matplotlib.pyplot as plt

    unit = t_star_unit(ds)
    if unit is None or "drop_centroid_y" not in ds:
        raise ValueError("plot: the history has no bubble diagnostics with a t* scale "
                         "(needs the interface plugin and a case with t_star_unit)")
    ts = ds.time.values / unit
    length = length or 2.0 * float(np.sqrt(ds["drop_area"].values[0] / np.pi))
    rows = [("drop_centroid_y", ds["drop_centroid_y"].values / length,
             "centroid y / D"),
            ("drop_velocity_y", ds["drop_velocity_y"].values, "rise velocity (m/s)")]
    for name, label in (("circularity", "circularity"), ("bubble_pieces", "pieces")):
        if name in ds:
            rows.append((name, ds[name].values, label))
    fig, axes = plt.subplots(len(rows), 1, figsize=(5.5, 2.0 * len(rows)), sharex=True,
                             squeeze=False)
    for a, (_, y, label) in zip(axes[:, 0], rows):
        a.plot(ts, y, "-o", ms=2)
        a.set_ylabel(label, fontsize=9)
        a.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t* = t / t_unit" + f" (t_unit = {unit:.4g} s)")
    fig.tight_layout()
    return fig


def plot_history(path, times=None, field=None, out=None, fmt=None, streamlines=False,
                 arrows=None, t_star=None, slice=None) -> list[str]:
    """Write snapshot figures at the records nearest ``times`` (s) or the dimensionless
    ``t_star`` (default: first, middle, last), a diagnostics figure and, for bubble
    histories, the rise figure; returns the written file names (``<out>-snapshots.png``
    and so on; ``out`` is a stem, and a ``.png``/``.pdf`` ending on it is dropped and
    gives the format when ``fmt`` is not given; default png). ``slice``: the plane
    ``"z=0.5"`` (or ``(axis, position)``) a 3D history's snapshots show (default: the
    mid-plane of z)."""
    if isinstance(slice, str):
        slice = parse_slice(slice)
    import os

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .history import open_history

    stem = os.fspath(out) if out else os.path.splitext(os.fspath(path))[0]
    base, ext = os.path.splitext(stem)
    if out and ext.lower() in (".png", ".pdf"):
        # '--out fig.png' names the figures fig-snapshots.png, ..., not fig.png-snapshots.png
        stem = base
        fmt = fmt or ext.lower()[1:]
    fmt = fmt or "png"
    if fmt not in ("png", "pdf"):
        raise ValueError(f"plot: format must be 'png' or 'pdf', got {fmt!r}")
    ds = open_history(path, load=True)
    t = ds.time.values
    if t.size == 0:
        raise ValueError(f"plot: {os.fspath(path)!r} has no record yet (its run has just "
                         f"started)")
    unit = t_star_unit(ds)
    if t_star:
        if unit is None:
            raise ValueError("plot: --t-star needs a history whose scene defines "
                             "t_star_unit (the bubble cases); use --time (s)")
        times = [float(ts) * unit for ts in t_star]
    if times:
        span = t[-1] - t[0]
        for tt in times:
            tt = float(tt)
            if not (t[0] - 1e-9 * span <= tt <= t[-1] + 1e-9 * span):
                raise ValueError(f"plot: time = {tt:g} s is outside the history's range "
                                 f"[{t[0]:g}, {t[-1]:g}] s")
        ks = sorted({int(np.argmin(np.abs(t - float(tt)))) for tt in times})
    else:
        ks = sorted({0, len(t) // 2, len(t) - 1})
    files = []
    x0 = ds["position"].values[0]
    aspect = float(np.ptp(x0[:, 1]) / max(np.ptp(x0[:, 0]), 1e-300))
    if aspect < 0.5:
        # a wide channel (the Couette drop): snapshots stacked top to bottom
        fig, axes = plt.subplots(len(ks), 1, figsize=(10.0, (10.0 * aspect + 1.0) * len(ks)),
                                 squeeze=False)
        axes = axes.T
    else:
        height = 4.0 if aspect <= 1.2 else min(3.0 * aspect + 0.8, 9.0)
        fig, axes = plt.subplots(1, len(ks), figsize=(4.5 * len(ks), height), squeeze=False)
    for a, k in zip(axes[0], ks):
        snapshot(ds, k, field=field, ax=a, streamlines=streamlines, arrows=arrows,
                 slice=slice)
    fig.tight_layout()
    name = f"{stem}-snapshots.{fmt}"
    fig.savefig(name, dpi=110)
    plt.close(fig)
    files.append(name)
    fig = time_series(ds)
    name = f"{stem}-diagnostics.{fmt}"
    fig.savefig(name, dpi=110)
    plt.close(fig)
    files.append(name)
    if unit is not None and "drop_centroid_y" in ds:
        fig = rise_history(ds)
        name = f"{stem}-rise.{fmt}"
        fig.savefig(name, dpi=110)
        plt.close(fig)
        files.append(name)
    return files
