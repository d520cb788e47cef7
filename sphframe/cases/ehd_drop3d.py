"""A leaky-dielectric drop in a uniform electric field in 3D, against Taylor's theory.

A sphere of radius r = 0.01 m at the centre of a closed cube of side ``box_over_r`` r
(default 6), the 2D case's fluids (rho 1000, mu 1 in both, gamma = 1, eps2 = sigma2 = 1),
the potential fixed on the bottom (0) and top (E0 H) walls and insulating elsewhere, so
the applied field E0 points along -y; no-slip walls. ``lam`` sets the drop's viscosity
over the bulk's.

Theory (small deformation, D = (A - B)/(A + B), A along the field, B across):
Taylor (1966) as Lac & Homsy (2007, J. Fluid Mech. 590:239, eq. 4.8) write it,

    D_T = 9 Ca_E f / (16 (2 + R)^2),
    f = R^2 + 1 - 2 S + 3 (R - S) (2 + 3 lambda) / (5 (1 + lambda)),

with R = sigma_in / sigma_out, S = eps_in / eps_out, Ca_E = eps_out E0^2 r / gamma. Two
limits check the formula: for lambda = 1 it is the paper's eq. 27, ``R^2 + 1 - 3.5 S +
1.5 R``, under Taylor's 9/16 (the paper prints 9/8); for a perfect dielectric pair
(R = S) the circulation term vanishes and f = (R - 1)^2, the purely electrostatic
prolate deformation with no flow. The circulation's sense: where R > S the interface
flow runs from the equator to the poles (the 2D case's counter-clockwise top-right
quadrant), where R < S from the poles to the equator.

The steady deformation is the mean of ``field_deformation`` over the last 30 % of the run
(three viscous times rho r^2 / mu); the drop's volume is the sum of its particles'
1 / psi at the first and last record.
"""

from __future__ import annotations

from . import Param
from .ehd_drop import EHDDrop
from .laplace import drop_volume

#: (S, R, Ca_E values, how judged): ``ratio`` enters |D_N / D_T - 1|, ``sign`` only its
#: sign (a discriminant near zero), every row its circulation's sense (none for R = S)
VALIDATION_SET_3D = (
    (0.5, 3.0, (0.05, 0.1), "ratio"),      # prolate
    (1.0, 0.1, (0.05, 0.1), "ratio"),      # oblate
    (2.2, 2.0, (1.0,), "sign"),            # nearly neutral (D_T = 0.0105 Ca_E)
)


def taylor3d(S, R, ca, lam=1.0):
    """Taylor's small-deformation D in 3D for viscosity ratio ``lam``."""
    f = R * R + 1.0 - 2.0 * S + 3.0 * (R - S) * (2.0 + 3.0 * lam) / (5.0 * (1.0 + lam))
    return 9.0 * ca * f / (16.0 * (2.0 + R) ** 2)


class EHDDrop3D(EHDDrop):
    name = "ehd-drop-3d"
    description = ("leaky-dielectric drop in a uniform field in 3D: steady D_N against "
                   "Taylor's theory")
    default_nx = 36
    min_nx = 12
    resolutions = (24, 30, 36)
    theory_key = "D_T"
    dim = 3
    box_default = 6.0
    #: the 2D case's parameters (metric and accuracy case too), with the viscosity ratio
    params = {**EHDDrop.params,
              "lam": Param(lo=0.0, lo_open=True, hi=1e3, help="viscosity ratio mu1/mu2"),
              "box_over_r": Param(lo=4.0, hi=64.0, help="cube side over drop radius")}

    #: the factor on the stability limits (``Scene.dt_scale``; ``--dt-scale`` replaces
    #: it): every step is capillary-limited, and 1.5 times the limit,
    #: 0.375 sqrt(rho h^3 / (2 pi gamma)), is still 0.76 of Brackbill et al.'s (1992)
    #: sqrt(rho dx^3 / (2 pi gamma)). Measured at r = 6 dx, Ca_E = 0.1 (README, EHD in
    #: 3D): D_N at 0.5x / 1x / 1.5x 0.03424 / 0.03439 / 0.03451 for (0.5, 3) and -0.03992 /
    #: -0.04003 / -0.04010 for (1, 0.1), so 1.5x is within 0.8 % of 0.5x where the
    #: tolerance is 25 %; the set takes 480 steps a run instead of 720.
    dt_scale = 1.5

    def scene(self, nx, **params):
        # the 2D case's scene (dim and box from the class), its parameters checked against
        # this case's table, which adds lam
        scene = EHDDrop.scene.__wrapped__(self, nx, **params)
        scene.dt_scale = self.dt_scale
        return scene

    viscous_times = 3.0

    def output_every(self, scene):
        return self.t_end(scene) / 30

    def validation_cases(self):
        return [(S, R, ca) for S, R, cas, _ in VALIDATION_SET_3D for ca in cas]

    def ratio_judged(self, row) -> bool:
        how = {(S, R): kind for S, R, _, kind in VALIDATION_SET_3D}
        return how.get((row["S"], row["R"]), "ratio") == "ratio" and row["D_T"] != 0.0

    def theory(self, m) -> float:
        return taylor3d(m["S"], m["R"], m["ca_e"], m["lam"])

    def field_theory(self, m) -> float:
        return 3.0 * m["E0"] / (2.0 + m["R"])

    def size_checks(self, ds, scene) -> dict:
        """The viscosity ratio and the drop's volume change (the sum of its particles'
        1 / psi at the first and last record)."""
        phase = ds.phase.values
        v0 = drop_volume(ds.position.values[0], phase, 1, scene.dx, scene.domain)
        v1 = drop_volume(ds.position.values[-1], phase, 1, scene.dx, scene.domain)
        change = float(v1 / v0 - 1.0)
        return {"lambda": scene.meta["lam"], "volume_change": change,
                "max_volume_change": change}

    def set_checks(self, rows) -> dict:
        return {"all_circulations_right": all(r["circulation_ok"] is not False for r in rows),
                "max_volume_change": max((r["volume_change"] for r in rows), key=abs)}
