"""The electric traction on a drop at rest, against the sharp-interface traction.

A drop (circle in 2D, sphere in 3D) of radius r with permittivity ratio S and conductivity
ratio R sits in a uniform field E0 along y, in a closed box of ``box_over_r`` r. One
potential solve and one evaluation of the electric force (no time step); the force density
is summed over the band ``|d - r| < 3.2 h`` in bins of the polar angle from the field axis
(folded onto a quarter), per unit interface area, split into its normal (radial) and
tangential (towards the nearer pole) parts, and fitted by

    t_n = a0 + a2 cos^2(theta),     t_t = b sin(theta) cos(theta).

The sharp-interface traction of the leaky-dielectric model (Taylor 1966; fields from the
drop's uniform inside field E_in = 3 E0 / (2 + R) in 3D, 2 E0 / (1 + R) in 2D, with
``E_n,out = R E_n,in`` and ``E_t`` continuous) is ``t_n = T_nn,out - T_nn,in``,
``T_nn = eps (E_n^2 - E_t^2) / 2``, and ``t_t = E_t (eps_out E_n,out - eps_in E_n,in)``.
The deformation is driven by ``a2`` (prolate where it is positive) and by the circulation
that ``b`` drives; the printed ratios ``a2 / a2_sharp`` and ``b / b_sharp`` show how much
of each the discrete force carries at a given resolution.

    python benchmarks/ehd_traction.py --dim 3 --r-dx 4 6 --S 3 --R 3 --force stress product

One JSON line per (dim, r/dx, S, R, force, mean). With ``--run T`` the same fit follows a
running drop (the ``ehd-drop`` scene, in a 16 r box unless ``--box-over-r`` says
otherwise), one line per record, beside D_N against the theory:

    python benchmarks/ehd_traction.py --dim 2 --r-dx 6 --S 2.2 --R 2 --ca-e 2 --rho 500 \
        --run 0.3 --force stress pair
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def traction(dim, r_dx, S, R, force="stress", mean="laminate", box_over_r=6.0, bins=9):
    from sphframe import Box, Circle, Fluid, Scene, Simulation, Sphere
    from sphframe.plugins import EHD, Walls

    r, e0 = 0.01, 1.0
    side = box_over_r * r
    centre = (side / 2,) * dim
    region = Circle(centre, r) if dim == 2 else Sphere(centre, r)
    scene = Scene(domain=Box(*(side,) * dim), dx=r / r_dx,
                  fluids=[Fluid("bulk", rho=1000.0, eps=1.0, sigma=1.0),
                          Fluid("drop", rho=1000.0, eps=S, sigma=R, region=region)],
                  physics=[EHD(potential={"bottom": 0.0, "top": e0 * side}, force=force,
                               mean=mean)],
                  boundaries=[Walls()], shifting=False, dt_max=1e-3)
    sim = Simulation(scene, threads=1)
    st = sim.state
    sim.pm.hook.sph_forces(state=st, nbrs=sim.nbrs, acc=np.zeros((st.n_fluid, dim)))
    row = fit(st, np.full(dim, side / 2), r, S, R, e0, dim, bins)
    return {"dim": dim, "r_dx": r_dx, "S": S, "R": R, "force": force, "mean": mean,
            "box_over_r": box_over_r, "n_fluid": st.n_fluid, **row}


def fit(st, centre, r, S, R, e0, dim, bins=9):
    """The normal and tangential electric traction of the state's last force evaluation
    (``electric_force``) over the band ``|d - r| < 3.2 h`` about ``centre``, binned by
    the polar angle from the field axis and fitted as in the module's docstring, with the
    sharp interface's fit on the circle (sphere) of radius ``r`` in a field ``e0``."""
    from sphframe.plugins.ehd import towards_pole

    nf = st.n_fluid
    f = st["electric_force"][:nf]
    d = st.x[:nf] - centre
    dist = np.sqrt((d * d).sum(axis=1))
    cos = np.abs(d[:, 1]) / dist
    f_n = (f * d).sum(axis=1) / dist
    f_t = (f * towards_pole(d, 1)).sum(axis=1)
    band = np.abs(dist - r) < 3.2 * st.h
    vol = st.vol[:nf]
    # bins: equal steps in cos(theta) in 3D (equal areas), in theta in 2D
    if dim == 3:
        edges = np.linspace(0.0, 1.0, bins + 1)
        areas = 4.0 * np.pi * r * r * np.diff(edges)           # both hemispheres
    else:
        edges = np.cos(np.linspace(np.pi / 2, 0.0, bins + 1))
        areas = 4.0 * r * np.diff(np.arccos(edges)[::-1])[::-1]  # four quadrants
    mid, tn, tt = [], [], []
    for k in range(bins):
        hi = cos <= edges[k + 1] if k == bins - 1 else cos < edges[k + 1]
        sel = band & (cos >= edges[k]) & hi
        mid.append(0.5 * (edges[k] + edges[k + 1]))
        tn.append(float((vol[sel] * f_n[sel]).sum() / areas[k]))
        tt.append(float((vol[sel] * f_t[sel]).sum() / areas[k]))
    c = np.array(mid)
    s = np.sqrt(1.0 - c * c)
    e_in = (3.0 / (2.0 + R) if dim == 3 else 2.0 / (1.0 + R)) * e0
    en_in, e_t = e_in * c, e_in * s
    en_out = R * en_in
    tn_sharp = 0.5 * (en_out ** 2 - e_t ** 2) - 0.5 * S * (en_in ** 2 - e_t ** 2)
    tt_sharp = e_t * (en_out - S * en_in)
    basis = np.vstack([np.ones_like(c), c * c]).T
    a_sim = np.linalg.lstsq(basis, np.array(tn), rcond=None)[0]
    a_ref = np.linalg.lstsq(basis, tn_sharp, rcond=None)[0]
    sc = s * c
    b_sim = float((sc * np.array(tt)).sum() / (sc * sc).sum())
    b_ref = float((sc * tt_sharp).sum() / (sc * sc).sum())
    return {"a0": float(a_sim[0]), "a2": float(a_sim[1]), "a0_sharp": float(a_ref[0]),
            "a2_sharp": float(a_ref[1]), "a2_ratio": float(a_sim[1] / a_ref[1]),
            "b": b_sim, "b_sharp": b_ref,
            "b_ratio": b_sim / b_ref if b_ref != 0.0 else None}


def running(dim, r_dx, S, R, ca_e, t_end, force="stress", mean="laminate", box_over_r=16.0,
            rho=None, records=8, bins=9):
    """The same fit in a running EHD drop (the ``ehd-drop`` / ``ehd-drop-3d`` scene: the
    case's fluids, surface tension, shifting and walls) at ``records`` times up to
    ``t_end``, about the drop's centroid, beside D_N against the theory. The traction is
    the one the last step applied, at the positions at that step's start (they move by
    |v| dt, under a hundredth of dx here, before the record). The static measure sees the
    lattice only; this one sees the arrangement that the flow leaves."""
    from sphframe import Simulation, cases

    nx = box_over_r * r_dx
    if abs(nx - round(nx)) > 1e-9:
        raise SystemExit(f"--box-over-r x --r-dx must be a whole number of particles "
                         f"across the box, got {box_over_r:g} x {r_dx:g}")
    # the case's own scene (its step factor in 3D, its density unless given) and theory
    case = cases.get("ehd-drop" if dim == 2 else "ehd-drop-3d")
    # rho None: the case's own default (the case checks a value it is given)
    extra = {} if rho is None else {"rho": rho}
    scene = case.scene(int(round(nx)), S=S, R=R, ca_e=ca_e, force=force, mean=mean,
                       box_over_r=box_over_r, **extra)
    m = scene.meta
    theory = case.theory(m)
    sim = Simulation(scene, threads=1)
    sim.pm.hook.sph_forces(state=sim.state, nbrs=sim.nbrs,
                           acc=np.zeros((sim.state.n_fluid, dim)))
    rows = []
    for k in range(records + 1):
        if k:
            ds = sim.run(t_end=t_end * k / records, output_every=t_end / records)
        st = sim.state
        inside = st.phase[:st.n_fluid] == 1
        vol = st.vol[:st.n_fluid]
        centre = (st.x[:st.n_fluid][inside] * vol[inside, None]).sum(axis=0) / vol[inside].sum()
        row = fit(st, centre, m["r"], S, R, m["E0"], dim, bins)
        d = float(ds["field_deformation"].values[-1]) if k else 0.0
        rows.append({"dim": dim, "r_dx": r_dx, "S": S, "R": R, "ca_e": ca_e, "rho": m["rho"],
                     "force": force, "mean": mean, "box_over_r": box_over_r,
                     "t": st.t, "step": st.step, "D_N": d, "D_theory": theory,
                     "D_ratio": d / theory if theory else None, **row})
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dim", type=int, nargs="+", default=[3])
    ap.add_argument("--r-dx", type=float, nargs="+", default=[4.0, 6.0])
    ap.add_argument("--S", type=float, default=3.0)
    ap.add_argument("--R", type=float, default=3.0)
    ap.add_argument("--force", nargs="+", default=["stress", "product"])
    ap.add_argument("--mean", default="laminate")
    ap.add_argument("--box-over-r", type=float, default=None,
                    help="box side over drop radius (default 6 at rest, 16 with --run)")
    ap.add_argument("--run", type=float, default=None, metavar="T",
                    help="run the ehd-drop scene to T s and fit the traction at --records "
                         "times as the particles rearrange (default: one evaluation at rest)")
    ap.add_argument("--ca-e", type=float, default=0.1, help="with --run: Ca_E")
    ap.add_argument("--rho", type=float, default=None,
                    help="with --run: density (kg m-3; default the case's, 1000)")
    ap.add_argument("--records", type=int, default=8, help="with --run: fits after t = 0")
    a = ap.parse_args(argv)
    if a.box_over_r is None:
        a.box_over_r = 6.0 if a.run is None else 16.0
    for name, value, lo in (("--S", a.S, 0.0), ("--R", a.R, 0.0),
                            ("--box-over-r", a.box_over_r, 4.0)):
        if not value > lo:
            raise SystemExit(f"{name} must be > {lo:g}, got {value}")
    if a.run is not None and not (a.run > 0.0 and a.ca_e >= 0.0 and a.records >= 1
                                  and (a.rho is None or a.rho > 0.0)):
        raise SystemExit(f"with --run: T must be > 0, --ca-e >= 0, --rho > 0 and --records "
                         f">= 1, got {a.run}, {a.ca_e}, {a.rho}, {a.records}")
    if any(not r > 1.0 for r in a.r_dx):
        raise SystemExit(f"--r-dx must be > 1 (particles per drop radius), got {a.r_dx}")
    if a.mean not in ("laminate", "harmonic", "path", "arithmetic") or any(
            f not in ("stress", "product", "pair", "traction") for f in a.force):
        raise SystemExit(f"--mean must be laminate, harmonic, path or arithmetic and --force "
                         f"stress, product, pair or traction, got {a.mean!r}, {a.force}")
    for dim in a.dim:
        if dim not in (2, 3):
            raise SystemExit(f"--dim must be 2 or 3, got {dim}")
        for r_dx in a.r_dx:
            for force in a.force:
                if a.run is not None:
                    for row in running(dim, r_dx, a.S, a.R, a.ca_e, a.run, force, a.mean,
                                       a.box_over_r, a.rho, a.records):
                        print(json.dumps(row), flush=True)
                    continue
                t0 = time.perf_counter()
                row = traction(dim, r_dx, a.S, a.R, force, a.mean, a.box_over_r)
                row["wall_s"] = round(time.perf_counter() - t0, 2)
                print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
