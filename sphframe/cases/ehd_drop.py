"""A leaky-dielectric drop in a uniform electric field (paper section 5.3).

Domain ``box_over_r`` r square (the paper's is 8r; default 16r, see below), drop of radius
r = 0.01 m at the centre, rho1 = rho2 = 1000 (``rho=`` sets it), mu1 = mu2 = 1,
gamma = 1, no-slip walls and Neumann pressure as in ``laplace``; the
potential is fixed on the bottom (0) and top (E0 H) walls, zero normal gradient on the
sides, so the applied field is E0 downwards (vertical). The bulk has eps2 = 1 F/m and
sigma2 = 1 S/m (only the ratios S = eps1/eps2, R = sigma1/sigma2 matter in the
quasi-static model); E0 follows from the electric capillary number
``Ca_E = eps2 E0^2 r / gamma``. ``nx`` is the number of particles across the box
(paper: 240 across 8r); the default 96 across 16r puts 6 particles on the radius, as the
paper's box did at nx = 48.

Why 16r. The theory is for an unbounded drop, and in 2D the walls are felt far away: the
drop's dipole field decays as r^-2 and its circulation as r^-1. In the paper's 8r box the
walls (4r from the centre) hold back the circulation that drives the deformation wherever
the tangential stress dominates: D_N / D_F for (S, R, Ca_E) = (0.5, 0.05, 0.1) at r = 6 dx
is 0.99 in the 8r box, 1.28 in 16r and 1.32 in 24r (a prolate (0.5, 3, 0.1), driven by the
normal stress, reads 1.09 and 1.10 in 8r and 16r). In 16r the walls are within 3 % of
unbounded.

Theory (small deformation, D = (A - B)/(A + B), A along the field):

- Feng's 2D result as the paper writes it (eq. 28-29):
  ``D_F = Ca_E (R^2 + 1 - 3 S + R) / (3 (1 + R)^2)`` (the paper's ``eps1 / S`` is eps2);
- Taylor's 3D result with viscosity ratio 1, with his prefactor 9/16 (``taylor``); the
  paper's eq. 26 prints 9/8 (``taylor_paper``), twice Taylor's.

The steady deformation is the mean of ``field_deformation`` over the last 30 % of the
run, which lasts four viscous times rho r^2 / mu and at least 15 visco-capillary times
mu r / gamma (0.4 s at the default density, 0.15 s below 375 kg m-3).
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import Box, Circle
from ..scene import Fluid, Scene, check_number
from . import RELAXATION_PARAMS, Case, Param, relaxation
from .laplace import capillary_time, window_mean

#: the (S, R) pairs and electric capillary numbers of ``validate`` (paper Fig. 6-7 cases
#: and a near-neutral one), each Ca_E small enough for the linear regime
VALIDATION_SET = (
    (0.5, 3.0, (0.05, 0.1, 0.2)),       # prolate
    (1.0, 0.1, (0.025, 0.05, 0.1)),     # oblate
    (0.5, 0.05, (0.05, 0.1, 0.2)),      # oblate (paper Fig. 6 left)
    (2.2, 2.0, (0.5, 1.0, 2.0)),        # nearly neutral, slightly prolate
)


def feng(S, R, ca):
    """Feng's 2D small-deformation D (paper eq. 28-29)."""
    return ca * (R * R + 1.0 - 3.0 * S + R) / (3.0 * (1.0 + R) ** 2)


def taylor(S, R, ca, prefactor=9.0 / 16.0):
    """Taylor's 3D small-deformation D for viscosity ratio 1 (paper eq. 26-27 with
    Taylor's own prefactor 9/16; the paper prints 9/8)."""
    return prefactor * ca * (R * R + 1.0 - 3.5 * S + 1.5 * R) / (2.0 + R) ** 2


def laplace_number(rho, gamma, r, mu) -> float:
    """``La = rho gamma r / mu^2``: the drop's electric Reynolds number
    ``rho U r / mu`` with the electro-viscous velocity ``U = eps E0^2 r / mu`` is
    ``La Ca_E``, and the small-deformation theory assumes it small."""
    return rho * gamma * r / mu**2


def ehd_drop_scene(nx, S=0.5, R=3.0, ca_e=0.1, r=0.01, gamma=1.0, rho=1000.0, mu=1.0,
                   eps2=1.0, sigma2=1.0, mean="laminate", name="ehd-drop",
                   volume_relaxation=None, volume_relaxation_time=None, box_over_r=16.0,
                   dim=2, lam=1.0, force="stress"):
    """The drop in a uniform field (a circle in a square, ``dim = 3``: a sphere in a
    cube, the field along y in both); volume relaxation with a quarter of the capillary
    time (at r = 6 dx the rate the older 5 % per step had) unless given. ``lam``: the
    drop's viscosity over the bulk's."""
    from ..geometry import Sphere
    from ..plugins import EHD, Interface, SurfaceTension, Walls

    S = check_number(name, "S", S, lo=0.0, lo_open=True, hi=1e3)
    R = check_number(name, "R", R, lo=0.0, lo_open=True, hi=1e3)
    ca_e = check_number(name, "ca_e", ca_e, lo=0.0, hi=10.0)
    box_over_r = check_number(name, "box_over_r", box_over_r, lo=4.0, hi=64.0)
    lam = check_number(name, "lam", lam, lo=0.0, lo_open=True, hi=1e3)
    rho = check_number(name, "rho", rho, lo=0.0, lo_open=True, hi=1e5)
    side = box_over_r * r
    e0 = math.sqrt(ca_e * gamma / (eps2 * r))
    centre = (side / 2,) * dim
    region = Circle(centre, r) if dim == 2 else Sphere(centre, r)
    physics = ["viscosity", SurfaceTension(gamma),
               EHD(potential={"bottom": 0.0, "top": e0 * side}, mean=mean, force=force),
               Interface(radius=r)]
    return Scene(
        domain=Box(*(side,) * dim), dx=side / nx,
        fluids=[Fluid("bulk", rho=rho, mu=mu, eps=eps2, sigma=sigma2),
                Fluid("drop", rho=rho, mu=lam * mu, eps=S * eps2, sigma=R * sigma2,
                      region=region)],
        physics=physics,
        boundaries=[Walls()], name=name,
        **relaxation(capillary_time(rho, r, gamma) / 4.0, volume_relaxation,
                     volume_relaxation_time),
        meta={"case": name, "nx": nx, "r": r, "gamma": gamma, "rho": rho, "mu": mu,
              "S": S, "R": R, "ca_e": ca_e, "E0": e0, "eps2": eps2, "sigma2": sigma2,
              "mean": mean, "box_over_r": box_over_r, "dim": dim, "lam": lam,
              "force": force, "laplace_number": laplace_number(rho, gamma, r, mu)})


class EHDDrop(Case):
    name = "ehd-drop"
    description = ("leaky-dielectric drop in a uniform field (paper 5.3): steady D_N "
                   "against Feng's 2D theory")
    metric = "steady deformation D_N = (A - B)/(A + B)"
    default_nx = 96
    #: (at nx = 24 in the default 16 r box, r = 1.5 dx: the drop's core holds no particle
    #: and its field, drop_field, is not measured, NaN in the result)
    min_nx = 24
    resolutions = (64, 96, 128)
    #: the single case ``sphframe accuracy ehd-drop`` runs at each resolution
    accuracy_params = {"S": 0.5, "R": 3.0, "ca_e": 0.1}
    params = {"S": Param(lo=0.0, lo_open=True, hi=1e3, help="permittivity ratio eps1/eps2"),
              "R": Param(lo=0.0, lo_open=True, hi=1e3, help="conductivity ratio sigma1/sigma2"),
              "ca_e": Param(lo=0.0, hi=10.0, help="electric capillary number eps2 E0^2 r/gamma"),
              "mean": Param(kind="any", help="interface mean: laminate (default), harmonic "
                                             "(paper), path or arithmetic"),
              "force": Param(kind="any", help="electric force: stress (div T, default), "
                                              "product (eq. 17), pair (eq. 17 across "
                                              "the interface pairs) or traction (the sharp "
                                              "interface's, from one side's field)"),
              **RELAXATION_PARAMS,
              "cases": Param(kind="sequence", help="(S, R, ca_e) triples for validate"),
              "box_over_r": Param(lo=4.0, hi=64.0, help="box side over drop radius (paper 8)"),
              "rho": Param(lo=0.0, lo_open=True, hi=1e5,
                           help="density of both fluids (kg m-3, paper 1000); sets the "
                                "Laplace number rho gamma r / mu^2 and with it the drop's "
                                "electric Reynolds number La Ca_E")}

    #: the space dimension and the default box side over the drop radius
    dim = 2
    box_default = 16.0
    #: the density of both fluids (kg m-3), the paper's: a Laplace number rho gamma r /
    #: mu^2 of 10, so the drop's electric Reynolds number La Ca_E is 0.5-2 over the
    #: circulating cases and 5-20 for (2.2, 2). ``--param rho=`` lowers it (README,
    #: "Inertia and the slow drift": at La = 2 the deformation reaches its first plateau
    #: sooner, and drifts after it as at La = 10)
    default_rho = 1000.0

    def scene(self, nx, S=0.5, R=3.0, ca_e=0.1, mean="laminate", volume_relaxation=None,
              volume_relaxation_time=None, cases=None, box_over_r=None, lam=1.0,
              force="stress", rho=None, **params):
        if cases is not None:
            raise ValueError(f"case {self.name}: cases is a parameter of validate only "
                             f"(one run takes S, R, ca_e)")
        return ehd_drop_scene(nx, S=S, R=R, ca_e=ca_e, mean=mean, name=self.name,
                              volume_relaxation=volume_relaxation,
                              volume_relaxation_time=volume_relaxation_time,
                              box_over_r=self.box_default if box_over_r is None else box_over_r,
                              dim=self.dim, lam=lam, force=force,
                              rho=self.default_rho if rho is None else rho)

    #: the run's length in viscous times rho r^2 / mu and, at least, in visco-capillary
    #: times mu r / gamma (the shape's own relaxation): the deformation approaches its
    #: first plateau on the slower of the two (at La = 2 and 0.5, where the viscous time
    #: is the shorter, the runs of (0.5, 3) and (0.5, 0.05) at Ca_E 0.2 reached it by
    #: about 10 mu r / gamma; README, "Inertia and the slow drift")
    viscous_times, capillary_times = 4.0, 15.0

    def t_end(self, scene):
        m = scene.meta
        return max(self.viscous_times * m["rho"] * m["r"] ** 2 / m["mu"],
                   self.capillary_times * m["mu"] * m["r"] / m["gamma"])

    def output_every(self, scene):
        return self.t_end(scene) / 40

    def theory(self, m) -> float:
        """The small-deformation D the case is judged against (Feng's, 2D)."""
        return feng(m["S"], m["R"], m["ca_e"])

    def field_theory(self, m) -> float:
        """The uniform field inside the unbounded drop (a circle: 2 E0 / (1 + R))."""
        return 2.0 * m["E0"] / (1.0 + m["R"])

    def size_checks(self, ds, scene) -> dict:
        """The drop's area change (``area_change``, and under the validation table's
        name) and Taylor's 3D figures for reference."""
        m = scene.meta
        a = ds["drop_area"].values
        area = float(a[-1] / a[0] - 1.0)
        return {"area_change": area, "max_area_change": area,
                "taylor": taylor(m["S"], m["R"], m["ca_e"]),
                "taylor_paper": taylor(m["S"], m["R"], m["ca_e"], prefactor=9.0 / 8.0)}

    def evaluate(self, ds, scene):
        m = scene.meta
        d, drift = window_mean(ds, "field_deformation")
        circ, _ = window_mean(ds, "quadrant_circulation")
        ref = self.theory(m)
        sign_ok = bool(np.sign(d) == np.sign(ref))
        # > 0 counter-clockwise in the top-right quadrant (in 3D: in a meridional plane):
        # expected for R > S; a pair with R = S has no circulation to judge
        circ_ok = (None if m["R"] == m["S"]
                   else bool(np.sign(circ) == np.sign(m["R"] - m["S"])))
        return d, ref, {
            "S": m["S"], "R": m["R"], "ca_e": m["ca_e"],
            # the validation table's names, for one run the same as its own values
            "all_signs_right": sign_ok, "all_circulations_right": circ_ok is not False,
            "max_D_N_drift": drift, "sign_ok": sign_ok, "D_N_drift": drift,
            "deformation_drift": float(drift * abs(d)),
            "circulation": circ, "circulation_ok": circ_ok,
            "laplace_number": m["laplace_number"],
            "electric_reynolds": m["laplace_number"] * m["ca_e"],
            "drop_field": (float(ds["drop_field"].values[0]) if "drop_field" in ds
                           else float("nan")),
            "drop_field_theory": self.field_theory(m),
            **self.size_checks(ds, scene),
        }

    #: the key of the theory's D in a row of the validation table (``D_F``: Feng's)
    theory_key = "D_F"

    def validation_cases(self):
        """The (S, R, Ca_E) triples ``validate`` runs when no ``cases`` are given."""
        return [(S, R, ca) for S, R, cas in VALIDATION_SET for ca in cas]

    def ratio_judged(self, row) -> bool:
        """Whether a row's D_N / D_theory enters the worst ratio (its theory is not near
        zero); the others are judged by their sign only."""
        return abs(row[self.theory_key]) > 0.005

    def validate(self, nx=None, out=None, progress=False, threads=None, cases=None,
                 scheme=None, cfl=None, dt_fixed=None, dt_scale=None, **params):
        """Every (S, R, Ca_E) of :meth:`validation_cases` (or ``cases``): one Result whose
        value is the worst ratio D_N / D_theory and whose extra holds the table. Given any
        of ``S``, ``R``, ``ca_e``: that one case, value D_N against the theory."""
        import time

        nx = self.check_nx(self.default_nx if nx is None else nx)
        if cases is not None:
            cases = self.check_params({"cases": cases})["cases"]
            if not cases:
                raise ValueError(f"case {self.name}: cases must list at least one "
                                 f"(S, R, ca_e) triple")
            clash = sorted({"S", "R", "ca_e"} & set(params))
            if clash:
                raise ValueError(f"case {self.name}: give cases or {', '.join(clash)}, "
                                 f"not both")
        if cases is None and {"S", "R", "ca_e"} & set(params):
            res = Case.validate(self, nx, out=out, progress=progress, threads=threads,
                                scheme=scheme, cfl=cfl, dt_fixed=dt_fixed,
                                dt_scale=dt_scale, **params)
            res.extra[f"D_N_over_{self.theory_key}"] = res.value / res.reference
            return res
        rows, steps, t0 = [], 0, time.perf_counter()
        todo = cases if cases is not None else self.validation_cases()
        for item in todo:
            if not (isinstance(item, (list, tuple)) and len(item) == 3):
                raise ValueError(f"case {self.name}: cases must be a list of (S, R, ca_e) "
                                 f"triples, got {item!r}")
            self.check_params(dict(zip(("S", "R", "ca_e"), item)))
        for S, R, ca in todo:
            t1 = time.perf_counter()
            sim, ds, _ = Case.run(self, nx, progress=progress, threads=threads, S=S, R=R,
                                  ca_e=ca, scheme=scheme, cfl=cfl, dt_fixed=dt_fixed,
                                  dt_scale=dt_scale, **params)
            d, ref, extra = self.evaluate(ds, sim.scene)
            extra.update({"D_N": d, self.theory_key: ref},
                         wall_s=round(time.perf_counter() - t1, 2), steps=sim.state.step)
            rows.append(extra)
            steps += sim.state.step
        signs = all(r["sign_ok"] for r in rows)
        # magnitude: the ratio D_N / D_theory over the cases whose theory is not near zero
        key = self.theory_key
        ratios = [r["D_N"] / r[key] for r in rows if self.ratio_judged(r)]
        worst = max(ratios, key=lambda q: abs(q - 1.0)) if ratios else float("nan")
        res = self.result(nx, sim, float(worst), 1.0, {
            "all_signs_right": signs, **self.set_checks(rows),
            "max_D_N_drift": float(np.max([r["D_N_drift"] for r in rows])),   # NaN stays
            "cases": rows}, time.perf_counter() - t0, n_steps=steps)
        res.metric = f"worst D_N / {key}"
        return res

    def set_checks(self, rows) -> dict:
        """The checks over the whole validation set besides the signs: the largest area
        change."""
        return {"max_area_change": max((r["area_change"] for r in rows), key=abs)}
