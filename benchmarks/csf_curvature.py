"""The curvature the CSF plugin sees on a deformed drop, against the exact curvature.

A drop shaped as a spheroid (3D: semi-axes b, a, b with a along y) or an ellipse (2D),
of the volume of a sphere (circle) of radius r, its aspect set by ``--eps``: a = r (1 +
eps) and b from the volume. One evaluation of ``surface_tension`` at rest (no step). At
every particle with a colour gradient the plugin's curvature is compared with the exact
mean curvature of the shape at the point of the same meridian parameter (2D: the
ellipse's curvature; 3D: the meridian's plus the azimuthal one). Both are fitted, weighted
by ``|grad C|`` (what the force sees), as ``k0 + k2 P2(cos theta)`` (3D) or ``k0 + k2
cos 2 theta`` (2D), theta from the long axis; ``k2 / k2_exact`` is how much of the
restoring curvature of the deformation the discrete CSF carries.

Why it matters: the steady deformation of a drop is set by a deforming traction against
this restoring curvature, so a k2 ratio below one inflates every steady deformation by
about its inverse (the electric drop, the sheared drop). The lattice's staircase scatters
the measure by a few per cent from one shape to the next at r = 6 dx; an aspect well
above one (eps >= 0.2) keeps the deformation larger than a spacing.

    python benchmarks/csf_curvature.py --dim 2 3 --r-dx 4 6 8 --eps 0.3 --spread band fringe

``--shape strained`` builds the drop as a lattice sphere (circle) and moves its particles
by the volume-keeping strain onto the same spheroid (ellipse), continuously, as a flow
deforms a drop; the default ``cut`` takes the lattice points inside the spheroid, whose
staircase scatters the measure at small deformations.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def curvature_p2(dim, r_dx, eps, box_over_r=5.0, spread="band", shape="cut",
                 to_interface=True):
    from sphframe import Box, Circle, Ellipse, Ellipsoid, Fluid, Scene, Simulation, Sphere
    from sphframe.plugins import SurfaceTension, Walls

    r = 0.01
    a = r * (1.0 + eps)
    b = r / (1.0 + eps) ** (0.5 if dim == 3 else 1.0)
    side = box_over_r * r
    centre = (side / 2,) * dim
    if shape == "cut":
        region = Ellipsoid(centre, (b, a, b)) if dim == 3 else Ellipse(centre, b, a)
    else:
        region = Sphere(centre, r) if dim == 3 else Circle(centre, r)
    scene = Scene(domain=Box(*(side,) * dim), dx=r / r_dx,
                  fluids=[Fluid("bulk", rho=1000.0, mu=1.0),
                          Fluid("drop", rho=1000.0, mu=1.0, region=region)],
                  physics=[SurfaceTension(1.0, spread=spread, to_interface=to_interface)],
                  boundaries=[Walls()],
                  shifting=False, dt_max=1e-3)
    sim = Simulation(scene, threads=1)
    st = sim.state
    nf = st.n_fluid
    if shape == "strained":
        # the lattice sphere (circle) moved by the volume-keeping strain that takes it to
        # the spheroid (ellipse), blended to rest between 2 r and 2.5 r from the centre
        x = st.x[:nf] - side / 2
        s = np.clip((2.5 * r - np.sqrt((x * x).sum(axis=1))) / (0.5 * r), 0.0, 1.0)
        stretch = 1.0 + eps * s
        squeeze = stretch ** (-0.5 if dim == 3 else -1.0)
        st.x[:nf] = side / 2 + x * squeeze[:, None]
        st.x[:nf, 1] = side / 2 + x[:, 1] * stretch
        nb = sim.model.geometry()
        sim.model.hook.sph_auxiliary(state=st, nbrs=nb)
    k = st["curvature"][:nf]
    g = st["colour_gradient"][:nf]
    w = np.sqrt((g * g).sum(axis=1))
    x = st.x[:nf] - side / 2
    y = x[:, 1]
    rho = np.sqrt(np.maximum((x * x).sum(axis=1) - y * y, 0.0))
    t = np.arctan2(y / a, rho / b)
    speed2 = b * b * np.sin(t) ** 2 + a * a * np.cos(t) ** 2
    exact = a * b / speed2 ** 1.5
    if dim == 3:
        exact = exact + a / (b * np.sqrt(speed2))
    sel = w > 0
    c = np.abs(np.sin(t[sel]))
    mode = 0.5 * (3.0 * c * c - 1.0) if dim == 3 else 2.0 * c * c - 1.0
    sw = np.sqrt(w[sel])
    basis = np.vstack([np.ones_like(mode), mode]).T * sw[:, None]
    sim_fit = np.linalg.lstsq(basis, k[sel] * sw, rcond=None)[0]
    exact_fit = np.linalg.lstsq(basis, exact[sel] * sw, rcond=None)[0]
    return {"dim": dim, "r_dx": r_dx, "eps": eps, "spread": spread, "shape": shape,
            "to_interface": to_interface,
            "aspect": a / b,
            "n_fluid": nf,
            "k0_r": float(sim_fit[0] * r), "k0_exact_r": float(exact_fit[0] * r),
            "k2_r": float(sim_fit[1] * r), "k2_exact_r": float(exact_fit[1] * r),
            "k2_ratio": float(sim_fit[1] / exact_fit[1])}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dim", type=int, nargs="+", default=[2, 3])
    ap.add_argument("--r-dx", type=float, nargs="+", default=[4.0, 6.0, 8.0])
    ap.add_argument("--eps", type=float, nargs="+", default=[0.3])
    ap.add_argument("--spread", nargs="+", default=["band", "fringe"],
                    help="the surface_tension plugin's curvature spreading")
    ap.add_argument("--to-interface", type=int, nargs="+", default=[1], choices=[0, 1],
                    help="SurfaceTension(to_interface=...): 1 (the default) carries each "
                         "curvature to the C = 1/2 level before it is spread")
    ap.add_argument("--shape", nargs="+", default=["cut"], choices=["cut", "strained"],
                    help="cut: the lattice cut to the spheroid (ellipse); strained: a lattice "
                         "sphere (circle) strained into it, its particles moved continuously as "
                         "a flow moves them")
    a = ap.parse_args(argv)
    if any(not r > 1.0 for r in a.r_dx):
        raise SystemExit(f"--r-dx must be > 1 (particles per drop radius), got {a.r_dx}")
    from sphframe.plugins.surface_tension import SPREADS

    if any(sp not in SPREADS for sp in a.spread):
        raise SystemExit(f"--spread must be one of {', '.join(SPREADS)}, got {a.spread}")
    for dim in a.dim:
        if dim not in (2, 3):
            raise SystemExit(f"--dim must be 2 or 3, got {dim}")
        for eps in a.eps:
            if not 0.0 < eps < 1.0:
                raise SystemExit(f"--eps must lie in (0, 1), got {eps}")
            for r_dx in a.r_dx:
                for shape in a.shape:
                    for spread in a.spread:
                        for ti in a.to_interface:
                            t0 = time.perf_counter()
                            row = curvature_p2(dim, r_dx, eps, spread=spread, shape=shape,
                                               to_interface=bool(ti))
                            row["wall_s"] = round(time.perf_counter() - t0, 2)
                            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
