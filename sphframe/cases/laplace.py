"""Young-Laplace: a circular drop at rest in a closed box (paper section 5.1).

r = 0.01 m centred in a 4r x 4r box, rho1 = rho2 = 1000, mu1 = mu2 = 0.1, gamma = 0.01,
no-slip walls, Neumann pressure; theory ``dp = gamma / r = 1 Pa``. The scenes relax the
particle number density with the time constant ``t_c / 8`` (``Scene.volume_relaxation_time``,
``t_c = sqrt(rho r^3 / gamma)`` the capillary time; at nx = 40 that is the rate the older
5 % per step had): without it the drop loses about 1 % of its area and the jump sags by
about 1 % over the run. ``nx`` is the number
of particles across the box (paper: 60, 100, 140). The jump is the mean pressure inside
``r - 3h`` minus the mean outside ``r + 3h``, averaged over the last 30 % of the run; the
run counts as steady when that average moves by less than 0.2 % between the two halves
of the window (reported as ``steady``).

``laplace-sweep``: r = 0.5 m, same proportions, several gamma (paper Fig. 2 right);
``square-drop``: a square drop of the same area relaxes to a circle.
"""

from __future__ import annotations

import numpy as np

from ..geometry import Box, Circle
from ..scene import Fluid, Scene, check_number
from . import RELAXATION_PARAMS, Case, Param, relaxation


def capillary_time(rho, r, gamma) -> float:
    """``sqrt(rho r^3 / gamma)`` (s); a viscous-free drop's time scale (inf for gamma 0)."""
    return float(np.sqrt(rho * r**3 / gamma)) if gamma > 0 else float("inf")


def drop_relaxation_time(rho, r, gamma, mu) -> float:
    """The drop cases' volume-relaxation time constant: an eighth of the capillary time
    (without surface tension, of the viscous time ``rho r^2 / mu``)."""
    t = capillary_time(rho, r, gamma)
    return (t if np.isfinite(t) else rho * r * r / mu) / 8.0


def laplace_scene(nx, r=0.01, gamma=0.01, rho=1000.0, mu=0.1, rho_ratio=1.0, mu_ratio=1.0,
                  region=None, name="laplace", shifting=True, volume_relaxation=None,
                  volume_relaxation_time=None):
    """A drop (density ``rho/rho_ratio``, viscosity ``mu/mu_ratio``) in a 4r box; volume
    relaxation with :func:`drop_relaxation_time` unless given (:func:`relaxation`)."""
    from ..plugins import Interface, SurfaceTension, Walls

    rho_ratio = check_number(name, "rho_ratio", rho_ratio, lo=1e-3, hi=1e4)
    mu_ratio = check_number(name, "mu_ratio", mu_ratio, lo=1e-3, hi=1e4)
    side = 4.0 * r
    drop = region if region is not None else Circle((2 * r, 2 * r), r)
    return Scene(domain=Box(side, side), dx=side / nx,
                 fluids=[Fluid("bulk", rho=rho, mu=mu),
                         Fluid("drop", rho=rho / rho_ratio, mu=mu / mu_ratio, region=drop)],
                 physics=["viscosity", SurfaceTension(gamma), Interface(radius=r)],
                 boundaries=[Walls()], shifting=shifting, name=name,
                 **relaxation(drop_relaxation_time(rho, r, gamma, mu), volume_relaxation,
                              volume_relaxation_time),
                 meta={"case": name, "nx": nx, "r": r, "gamma": gamma, "rho": rho, "mu": mu,
                       "rho_ratio": rho_ratio, "mu_ratio": mu_ratio})


def window_mean(ds, var, frac=0.3):
    """Mean of a diagnostic over the last ``frac`` of the records and its drift: the
    relative change between the two halves of that window."""
    v = ds[var].values
    n = max(2, int(round(frac * (len(v) - 1))))
    w = v[-n:]
    half = len(w) // 2
    a, b = np.nanmean(w[:half]), np.nanmean(w[half:])
    mean = float(np.nanmean(w))
    return mean, float(abs(b - a) / abs(mean)) if mean else float("nan")


class Laplace(Case):
    name = "laplace"
    description = "Young-Laplace drop (paper 5.1): pressure jump against gamma / r"
    metric = "pressure jump dp (Pa)"
    default_nx = 40
    #: the pressure jump samples inside r - 3h, which must hold particles: r = nx dx / 4
    #: > 4.8 dx (at nx = 20 the jump is NaN at every record)
    min_nx = 24
    resolutions = (40, 60, 100, 140)
    params = {"rho_ratio": Param(lo=1e-3, hi=1e4, help="bulk density / drop density"),
              "mu_ratio": Param(lo=1e-3, hi=1e4, help="bulk viscosity / drop viscosity"),
              "gamma": Param(lo=0.0, lo_open=True, help="surface tension (N m-1)"),
              "r": Param(lo=0.0, lo_open=True, help="drop radius (m)"),
              **RELAXATION_PARAMS}

    def scene(self, nx, rho_ratio=1.0, mu_ratio=1.0, gamma=0.01, r=0.01, volume_relaxation=None,
              volume_relaxation_time=None, **params):
        return laplace_scene(nx, r=r, gamma=gamma, rho_ratio=rho_ratio, mu_ratio=mu_ratio,
                             name=self.name, volume_relaxation=volume_relaxation,
                             volume_relaxation_time=volume_relaxation_time)

    def t_end(self, scene):
        # a few capillary times sqrt(rho r^3 / gamma): 0.32 s for the paper's drop
        m = scene.meta
        return 1.5 * float(np.sqrt(m["rho"] * m["r"] ** 3 / m["gamma"]))

    def output_every(self, scene):
        return self.t_end(scene) / 20

    def evaluate(self, ds, scene):
        m = scene.meta
        dp, drift = window_mean(ds, "pressure_jump")
        ca = float(np.nanmax(ds["capillary_number"].values[-5:]))
        a = ds["drop_area"].values
        r_eff = float(np.sqrt(a[0] / np.pi))
        return dp, m["gamma"] / m["r"], {
            "dp_drift": drift, "capillary_number": ca,
            "area_change": float(a[-1] / a[0] - 1.0),
            # the lattice drop's own radius: its area is not exactly pi r^2
            "rel_error_vs_lattice_radius": float(abs(dp - m["gamma"] / r_eff)
                                                 / (m["gamma"] / r_eff))}


class LaplaceSweep(Laplace):
    name = "laplace-sweep"
    description = "Laplace law at r = 0.5 m for several gamma (paper Fig. 2 right)"
    metric = "slope of dp against gamma / r"
    default_nx = 40
    resolutions = (40, 60, 100)
    gammas = (0.5, 1.0, 2.0, 4.0)
    params = {k: v for k, v in Laplace.params.items() if k not in ("gamma", "r")}

    def validate(self, nx=None, out=None, progress=False, threads=None, scheme=None, cfl=None,
                 dt_fixed=None, dt_scale=None, **params):
        import time

        nx = self.check_nx(self.default_nx if nx is None else nx)
        params = self.check_params(params)          # gamma and r are the sweep's own
        r = 0.5
        jumps, areas, steps, t0 = [], [], 0, time.perf_counter()
        for g in self.gammas:
            sim, ds, _ = Laplace.run(self, nx, progress=progress, threads=threads,
                                     scheme=scheme, cfl=cfl, dt_fixed=dt_fixed, dt_scale=dt_scale,
                                     **{**params, "gamma": g, "r": r})
            dp, _ = window_mean(ds, "pressure_jump")
            jumps.append(dp)
            a = ds["drop_area"].values
            areas.append(float(a[-1] / a[0] - 1.0))
            steps += sim.state.step
        x = np.array(self.gammas) / r
        slope, icept = np.polyfit(x, jumps, 1)
        resid = float(np.max(np.abs(np.array(jumps) - (slope * x + icept))) / x.max())
        extra = {"gammas": list(self.gammas), "jumps": jumps, "intercept": float(icept),
                 "linearity_residual": resid,
                 "max_area_change": float(max(areas, key=abs))}
        return self.result(nx, sim, float(slope), 1.0, extra, time.perf_counter() - t0,
                           n_steps=steps)


class SquareDrop(Case):
    name = "square-drop"
    description = "a square drop relaxes to a circle at constant area"
    metric = "outline radius spread (std / mean over 36 sectors) at the end"
    default_nx = 40
    min_nx = 20
    resolutions = (40, 60, 100)
    params = {k: Laplace.params[k] for k in ("gamma", *RELAXATION_PARAMS)}

    def scene(self, nx, gamma=0.01, volume_relaxation=None, volume_relaxation_time=None,
              **params):
        r = 0.01
        a = np.sqrt(np.pi) * r                      # square of the circle's area
        sq = Box(a, a, origin=(2 * r - a / 2, 2 * r - a / 2))
        return laplace_scene(nx, r=r, gamma=gamma, region=sq, name=self.name,
                             volume_relaxation=volume_relaxation,
                             volume_relaxation_time=volume_relaxation_time)

    def t_end(self, scene):
        m = scene.meta
        return 3.0 * float(np.sqrt(m["rho"] * m["r"] ** 3 / m["gamma"]))

    def evaluate(self, ds, scene):
        # judged on its shape at the end (a circle: small outline-radius spread) and on its
        # area (validation table)
        a = ds["drop_area"].values
        ca = ds["colour_area"].values
        big = ds["drop_major_axis"].values
        small = ds["drop_minor_axis"].values
        cv = ds["outline_radius_cv"].values
        return float(cv[-1]), float("nan"), {
            "area_change": float(a[-1] / a[0] - 1.0),
            "colour_area_change": float(ca[-1] / ca[0] - 1.0),
            "final_deformation": float((big[-1] - small[-1]) / (big[-1] + small[-1])),
            "initial_radius_cv": float(cv[0]), "final_radius_cv": float(cv[-1])}


def drop_volume(x, phase, drop_phase, dx, domain):
    """The volume of the particles of ``drop_phase`` at positions ``x`` (n_fluid, dim):
    the sum of their ``1/psi`` from the fluid particles' number density (a drop away from
    the walls: its particles' supports hold fluid only)."""
    from ..kernel import smoothing_length, w0
    from ..neighbours import Neighbours, Space
    from ..operators import number_density

    h = smoothing_length(dx)
    dim = x.shape[1]
    x = np.ascontiguousarray(x, dtype=float)
    space = Space(lo=domain.lo - 4 * dx, hi=domain.hi + 4 * dx, period=np.zeros(dim))
    nb = Neighbours(space, h).build(x, x.shape[0])
    psi = np.empty(x.shape[0])
    number_density(nb.offsets, nb.j, nb.w, w0(h, dim), psi)
    return float((1.0 / psi[phase == drop_phase]).sum())


class Laplace3D(Case):
    """The Young-Laplace drop in 3D: a sphere of radius ``r`` in a closed cube of side
    ``4 r`` (the 2D case's proportions and fluids), ``dp = 2 gamma / r``. ``nx`` is the
    number of particles across the box (default 32: r = 8 dx). The jump is the mean
    pressure inside ``r - 3h`` minus the mean outside ``r + 3h`` (as in 2D), averaged over
    the last 30 % of 1.5 capillary times; the spurious capillary number
    ``mu |v|max / gamma`` over the last five records and the drop's volume change (from
    the particles' ``1/psi``) are reported."""

    name = "laplace-3d"
    description = "Young-Laplace drop in 3D: pressure jump against 2 gamma / r"
    metric = "pressure jump dp (Pa)"
    default_nx = 32
    #: r - 3h must hold particles: r = nx dx / 4 > 4.8 dx
    min_nx = 24
    resolutions = (24, 32, 40)
    params = {"gamma": Param(lo=0.0, lo_open=True, help="surface tension (N m-1)")}
    r, rho, mu = 0.01, 1000.0, 0.1

    def scene(self, nx, gamma=0.01, **params):
        from ..geometry import Sphere
        from ..plugins import SurfaceTension, Walls

        r = self.r
        side = 4.0 * r
        return Scene(domain=Box(side, side, side), dx=side / nx,
                     fluids=[Fluid("bulk", rho=self.rho, mu=self.mu),
                             Fluid("drop", rho=self.rho, mu=self.mu,
                                   region=Sphere((2 * r, 2 * r, 2 * r), r))],
                     physics=["viscosity", SurfaceTension(gamma)], boundaries=[Walls()],
                     volume_relaxation_time=drop_relaxation_time(self.rho, r, gamma, self.mu),
                     name=self.name,
                     meta={"case": self.name, "nx": nx, "r": r, "gamma": gamma,
                           "rho": self.rho, "mu": self.mu})

    def t_end(self, scene):
        m = scene.meta
        return 1.5 * capillary_time(m["rho"], m["r"], m["gamma"])

    def output_every(self, scene):
        return self.t_end(scene) / 20

    def evaluate(self, ds, scene):
        m = scene.meta
        r, h = m["r"], scene.h
        c = np.full(3, 2 * r)
        phase = ds.phase.values
        jumps = []
        for k in range(ds.sizes["time"]):
            x = ds.position.values[k]
            p = ds.pressure.values[k]
            d = np.sqrt(((x - c) ** 2).sum(axis=1))
            jumps.append(float(p[d < r - 3 * h].mean() - p[d > r + 3 * h].mean()))
        jumps = np.array(jumps)
        n = max(2, int(round(0.3 * (len(jumps) - 1))))
        w = jumps[-n:]
        half = len(w) // 2
        dp = float(w.mean())
        drift = float(abs(w[half:].mean() - w[:half].mean()) / abs(dp))
        ca = float(np.nanmax(ds["capillary_number"].values[-5:]))
        v0 = drop_volume(ds.position.values[0], phase, 1, scene.dx, scene.domain)
        v1 = drop_volume(ds.position.values[-1], phase, 1, scene.dx, scene.domain)
        # the lattice drop's own radius: N dx^3 is not exactly 4/3 pi r^3
        r_eff = float((3.0 * np.count_nonzero(phase == 1) * scene.dx**3 / (4 * np.pi))
                      ** (1.0 / 3.0))
        return dp, 2 * m["gamma"] / r, {
            "dp_drift": drift, "capillary_number": ca, "volume_change": v1 / v0 - 1.0,
            "lattice_radius": r_eff,
            "rel_error_vs_lattice_radius": float(abs(dp - 2 * m["gamma"] / r_eff)
                                                 / (2 * m["gamma"] / r_eff)),
            "jump_by_time": jumps.tolist()}
