"""Stability sweep of the time-step limits (issue 17): the hard multi-phase runs at 0.5, 1
and 1.5 times the stability limits (``Scene.dt_scale``), one JSON line per run (steps,
wall time, how far it got, the guard's diagnosis if one stopped it, its figures), then one
line per case comparing the 1x (and 1.5x) figures with the 0.5x run's.

    NUMBA_NUM_THREADS=1 python benchmarks/dt_limits.py [--case NAME ...] [--scale S ...]

Cases: ``bubble-1000`` (issue 17's rising bubble of rho 1000 / 1, mu 10 / 0.1, gamma
1.96, g 0.98 in a 1 x 2 box at dx = 1/40 to t = 3: the fluids of Hysing et al. 2009's
test case 2; its figures V_max and y(3) must agree with the 0.5x run's within 2 %),
``bubble-breakup`` and ``hysing`` at their default resolutions (figures within the
validation table's tolerances of the 0.5x run's: hysing V_max 3 %, its time 5 %, c_min
and y(3) 0.01; bubble-breakup's area 0.01), ``bubble-rise`` (a report: its differences
are printed, not judged).
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter

import numba

from sphframe import cases
from sphframe.cases.bubble import bubble_scene
from sphframe.cases.laplace import capillary_time
from sphframe.diagnostics import parabolic_peak
from sphframe.guards import SimulationDiverged
from sphframe.integrator import Simulation


def bubble_1000(scale):
    sc = bubble_scene("bubble-1000", 40, 1.0, 2.0, (0.5, 0.5), 0.25, 0.98, (1000.0, 10.0),
                      (1.0, 0.1), 1.96, dict(left="free-slip", right="free-slip",
                                             bottom="no-slip", top="no-slip"),
                      {"volume_relaxation_time": capillary_time(1000.0, 0.25, 1.96) / 6.0},
                      {})
    sc.dt_scale = scale
    return Simulation(sc, threads=1), 3.0, 0.02


def bubble_1000_figures(ds, scene):
    t = ds.time.values
    _, v = parabolic_peak(t, ds["drop_velocity_y"].values, "max")
    a = ds["drop_area"].values
    return {"V_max": v, "y_end": float(ds["drop_centroid_y"].values[-1]),
            "area_change": float(a[-1] / a[0] - 1.0)}


def case_run(name):
    def make(scale):
        c = cases.get(name)
        sc = c.scene(c.default_nx)
        sc.dt_scale = scale
        return Simulation(sc, threads=1), c.t_end(sc), c.output_every(sc)
    return make


def case_figures(name, keys):
    def figures(ds, scene):
        value, _, extra = cases.get(name).evaluate(ds, scene)
        return {"value": value, **{k: extra[k] for k in keys if k in extra}}
    return figures


#: name: (build, figures, {figure: (kind, tolerance)}) with kind "rel" or "abs"
CASES = {
    "bubble-1000": (bubble_1000, bubble_1000_figures,
                    {"V_max": ("rel", 0.02), "y_end": ("rel", 0.02)}),
    "bubble-breakup": (case_run("bubble-breakup"),
                       case_figures("bubble-breakup", ("t_star_reached", "max_pieces",
                                                       "min_circularity")),
                       {"value": ("abs", 0.01)}),
    "bubble-rise": (case_run("bubble-rise"),
                    case_figures("bubble-rise", ("max_rise_velocity", "centroid_rise_over_r",
                                                 "area_change")),
                    {"value": ("rel", None), "max_rise_velocity": ("rel", None),
                     "centroid_rise_over_r": ("rel", None)}),
    "hysing": (case_run("hysing"),
               case_figures("hysing", ("t_V_max", "c_min", "t_c_min", "y_end")),
               {"value": ("rel", 0.03), "t_V_max": ("rel", 0.05), "c_min": ("abs", 0.01),
                "t_c_min": ("rel", 0.05), "y_end": ("abs", 0.01)}),
}


def run(name, scale):
    build, figures, _ = CASES[name]
    sim, t_end, every = build(scale)
    reasons = Counter()
    scheme = sim._scheme
    orig = scheme.choose_step

    def counted(*args):
        out = orig(*args)
        reasons[out[1].split(" (")[0]] += 1
        return out
    scheme.choose_step = counted
    t0 = time.perf_counter()
    row = {"case": name, "dt_scale": scale}
    try:
        ds = sim.run(t_end, output_every=every)
        row.update(status="ok", figures=figures(ds, sim.scene))
    except SimulationDiverged as e:
        row.update(status="stopped", diagnosis=str(e)[:500])
    row.update(t=round(sim.state.t, 6), steps=sim.state.step,
               wall_s=round(time.perf_counter() - t0, 2), n_fluid=sim.state.n_fluid,
               limited_by=dict(reasons))
    return row


def compare(name, rows):
    tol = CASES[name][2]
    base = rows.get(0.5)
    out = {"case": name, "against": 0.5}
    if base is None or base["status"] != "ok":
        out["verdict"] = "no 0.5x reference run"
        return out
    for s, r in sorted(rows.items()):
        if s == 0.5:
            continue
        if r["status"] != "ok":
            out[f"x{s:g}"] = r["status"]
            continue
        diffs = {}
        for key, (kind, t) in tol.items():
            a, b = r["figures"].get(key), base["figures"].get(key)
            if a is None or b is None:
                continue
            d = (a - b) / abs(b) if kind == "rel" else a - b
            diffs[key] = {"diff": round(d, 5), "tolerance": t,
                          "within": None if t is None else abs(d) <= t}
        out[f"x{s:g}"] = diffs
        out[f"speedup_x{s:g}"] = round(base["steps"] / max(r["steps"], 1), 2)
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    p.add_argument("--case", nargs="+", default=list(CASES), choices=list(CASES))
    p.add_argument("--scale", nargs="+", type=float, default=[0.5, 1.0, 1.5])
    a = p.parse_args(argv)
    numba.set_num_threads(1)
    for name in a.case:
        rows = {}
        for s in a.scale:
            rows[s] = run(name, s)
            print(json.dumps(rows[s]), flush=True)
        print(json.dumps(compare(name, rows)), flush=True)


if __name__ == "__main__":
    main()
