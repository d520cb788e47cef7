"""The rising-bubble benchmark of Hysing et al. (2009), test case 1.

S. Hysing, S. Turek, D. Kuzmin, N. Parolini, E. Burman, S. Ganesan, L. Tobiska,
Quantitative benchmark computations of two-dimensional bubble dynamics, Int. J. Numer.
Meth. Fluids 60 (2009) 1259-1288, doi:10.1002/fld.1934 (FeatFlow benchmark pages).

Box 1 x 2 m, bubble r = 0.25 m at (0.5, 0.5); bulk rho 1000, mu 10; bubble rho 100, mu 1;
g = 0.98 m s-2, sigma = 24.5 N/m (Re = 35, Eo = 10, the fluids of the paper's
``bubble-rise``); no-slip top and bottom, free-slip sides; t from 0 to 3 s. ``nx`` counts
particles across the width (default 60, dx = 1/60 m: 15 particles per radius, the
cheapest of 40 / 60 / 80 that meets every tolerance of the validation table, measured in
the README).

The benchmark's quantities, each against the converged reference (TP2D) from the
validation table (``sphframe/cases/validation.csv``): the maximum rise velocity ``V_max``
(the bubble's volume-weighted mean vertical velocity, the ``interface`` plugin's
``drop_velocity_y``) and its time, the minimum circularity ``c_min`` (the ``circularity``
diagnostic: perimeter of the equal-area circle over the perimeter of the 0.5 contour of
the phase indicator) and its time, and the centroid height at t = 3 s. Records every
0.02 s; each extremum is the vertex of the parabola through the extreme record and its
two neighbours.

Volume relaxation is on, as a time constant (``Scene.volume_relaxation_time``, case
parameter ``volume_relaxation_time``; ``volume_relaxation`` still gives the older per-step
fraction): tau = t_c / 20 with t_c = sqrt(rho_bulk r^3 / gamma) = 0.80 s the capillary
time, 0.040 s, the rate that the former 5 % per step had at nx 60 under the time-step
limits of issue 17 (dt = 2e-3 s). Without relaxation the bubble loses 0.4 % of its area
by t = 3 at nx = 80 (with it +5e-4), and a smaller bubble rises less (y(3) 1.0745 against
1.0814). As a rate it no longer depends on dt: halving the step (``--dt-scale 0.5``)
used to double it.
"""

from __future__ import annotations

from .. import diagnostics as dg
from . import RELAXATION_PARAMS, Case, Param, relaxation
from .bubble import bubble_scene
from .laplace import capillary_time


class Hysing(Case):
    name = "hysing"
    description = ("rising bubble, Hysing et al. (2009) test case 1: V_max, c_min, their "
                   "times and y(3) against the benchmark")
    metric = "maximum rise velocity V_max (m/s)"
    default_nx = 60
    min_nx = 16
    resolutions = (40, 80, 160)
    r, rho_bulk, mu_bulk, rho_bubble, mu_bubble, gamma, g = 0.25, 1000.0, 10.0, 100.0, 1.0, \
        24.5, 0.98
    width, height, t_final, record_every = 1.0, 2.0, 3.0, 0.02
    params = dict(RELAXATION_PARAMS)

    #: no-slip top and bottom, free-slip sides
    walls = {"left": "free-slip", "right": "free-slip", "bottom": "no-slip", "top": "no-slip"}

    def scene(self, nx, volume_relaxation=None, volume_relaxation_time=None, **params):
        return self._bubble(nx, (0.5, 0.5), dict(self.walls), volume_relaxation,
                            volume_relaxation_time)

    def _bubble(self, nx, centre, walls, volume_relaxation, volume_relaxation_time,
                meta=None, depth=None):
        """The benchmark's bubble and fluids at ``centre`` in the case's box (3D with
        ``depth``) with ``walls``; its relaxation and Re, Eo in the scene's meta."""
        r, g = self.r, self.g
        d = 2 * r
        relax = relaxation(capillary_time(self.rho_bulk, r, self.gamma) / 20.0,
                           volume_relaxation, volume_relaxation_time)
        return bubble_scene(
            self.name, nx, self.width, self.height, centre, r, g,
            (self.rho_bulk, self.mu_bulk), (self.rho_bubble, self.mu_bubble), self.gamma,
            walls, relax,
            {"Re": self.rho_bulk * g**0.5 * d**1.5 / self.mu_bulk,
             "Eo": self.rho_bulk * g * d**2 / self.gamma, **(meta or {}), **relax},
            depth=depth)

    def t_end(self, scene):
        return self.t_final

    def output_every(self, scene):
        return self.record_every

    def evaluate(self, ds, scene):
        from .validation import reference

        t_v, v_max = dg.parabolic_peak(ds.time.values, ds["drop_velocity_y"].values, "max")
        return v_max, reference(self.name, "V_max"), {"t_V_max": t_v,
                                                      **self._shape(ds, scene)}

    @staticmethod
    def _shape(ds, scene):
        """The quantities both test cases report besides the rise velocity."""
        t = ds.time.values
        t_c, c_min = dg.parabolic_peak(t, ds["circularity"].values, "min")
        y = ds["drop_centroid_y"].values
        a = ds["drop_area"].values
        return {"c_min": c_min, "t_c_min": t_c,
                "y_end": float(y[-1]), "t_reached": float(t[-1]),
                "area_change": float(a[-1] / a[0] - 1.0),
                "final_circularity": float(ds["circularity"].values[-1]),
                "Re": scene.meta["Re"], "Eo": scene.meta["Eo"],
                **{k: scene.meta[k] for k in ("volume_relaxation", "volume_relaxation_time")
                   if k in scene.meta}}


class Hysing2(Hysing):
    """Hysing et al. (2009), test case 2: the same box, bubble and walls with a bubble a
    thousand times lighter than the bulk (rho 1000 / 1, mu 10 / 0.1, sigma 1.96 N/m; Re
    35, Eo 125). The bubble rises at two maxima of its speed, stretches a skirt and, in
    two of the benchmark's three codes, breaks it off after t ~ 2.4 s; the codes agree up
    to the break-up and differ after it.

    Reference: the FeatFlow benchmark's time series of test case 2 at each group's finest
    level (TP2D ``c2g1l8``, FreeLIFE ``c2g2l3``, MooNMD ``c2g3l4``), extrema read off the
    series (the second speed maximum in t in [1.2, 2.6] s); the paper's printed table was
    not read, so its last digits may differ by one (its test case 1 c_min reads 0.9013
    where the same files give 0.9012). The tolerances (validation table) are test case
    1's widened by the spread of the three codes where they disagree: V_max1 3 % and its
    time 5 % (the codes agree within 0.9 % and 0.7 %), V_max2 5 % and its time 10 % (2 %
    and 4 %), y(3) +-0.02 (1.1249-1.1380), c_min reported only (0.46-0.59: after the
    break-up). Set from these figures before any run of this case; the rho 1000 / 1 bubble
    of ``benchmarks/dt_limits.py`` (the same fluids, relaxation t_c / 6) had been run at
    dx = 1/40 (V_max 0.2358, y(3) 1.0996).

    Volume relaxation as in test case 1, tau = t_c / 20 of this case's capillary time
    sqrt(rho_bulk r^3 / gamma) = 2.82 s (0.14 s).

    Default nx 40 (10 particles per radius, 40-70 s on one core). With the corrector's
    cap in every step (``Scene.corrector_cap_ratio`` 10 with
    ``corrector_cap_viscous_number=None``) the bubble rises slow: V_max1 0.2243 / 0.2352 /
    0.2371 at nx 20 / 40 / 80 (-11 / -6.8 / -6.0 %), hardly moving between 40 and 80;
    uncapped (case parameter ``corrector_cap=false``) V_max1 reads 0.2423 / 0.2518 /
    0.2492 and every tolerance is met at nx 40 and 80. By default the cap spares a heavy
    fluid whose viscous number ``nu dt / dx^2`` reaches 0.01, and this bubble's steps are
    viscosity-limited (0.034-0.035 on the heavy side): no particle is capped, and the
    case reads the uncapped figures (nx 40: V_max1 0.2518, a pass). The README's "density
    ratio 1000" section has the study.
    """

    name = "hysing2"
    description = ("rising bubble at density ratio 1000, Hysing et al. (2009) test case 2: "
                   "both speed maxima, their times, y(3) against the benchmark")
    metric = "first maximum of the rise velocity V_max1 (m/s)"
    default_nx = 40
    #: the study of the README (nx 160 would take hours: the step is viscosity-limited)
    resolutions = (20, 40, 80)
    rho_bubble, mu_bubble, gamma = 1.0, 0.1, 1.96
    #: the second speed maximum is sought after this time (s): past the first maximum
    #: (0.73 s) and the dip after it
    second_after = 1.2

    params = {**Hysing.params,
              "corrector_cap": Param(kind="bool", help="the corrector's cap above density "
                                     "ratio 10, which spares viscous heavy fluids "
                                     "(Scene.corrector_cap_ratio; false: None)")}

    def scene(self, nx, volume_relaxation=None, volume_relaxation_time=None,
              corrector_cap=True, **params):
        sc = self._bubble(nx, (0.5, 0.5), dict(self.walls), volume_relaxation,
                          volume_relaxation_time)
        if not corrector_cap:
            sc.corrector_cap_ratio = None
        return sc

    def evaluate(self, ds, scene):
        from .validation import reference

        t = ds.time.values
        v = ds["drop_velocity_y"].values
        first = t < self.second_after
        t1, v1 = _inner_peak(t[first], v[first])
        t2, v2 = _inner_peak(t[~first], v[~first])
        return v1, reference(self.name, "V_max1"), {
            "t_V_max1": t1, "V_max2": v2, "t_V_max2": t2, **self._shape(ds, scene)}


def _inner_peak(t, v):
    """The maximum of ``v(t)`` (:func:`sphframe.diagnostics.parabolic_peak`), or NaNs when
    it sits at an end of the window: a speed that only falls (or only rises) there has
    no maximum in it (at nx 20 test case 2's second one is not resolved)."""
    tp, vp = dg.parabolic_peak(t, v, "max")
    if not len(t) or tp <= t[0] or tp >= t[-1]:
        return float("nan"), float("nan")
    return tp, vp
