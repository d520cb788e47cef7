"""The bubble-rise-3d report at several resolutions: one JSON line per run (the case's
figures, particles, steps, wall time) and a figure of the rise velocity, the sphericity
and the volume against time (``docs/bubble-rise-3d.png`` by default).

    NUMBA_NUM_THREADS=1 python benchmarks/bubble_rise_3d.py --nx 16 20 24 [--out FIG]
    python benchmarks/bubble_rise_3d.py --histories a.nc b.nc   # figure from saved runs

With ``--nx`` each run's history is kept beside the figure (``FIG-nxN.nc``) so the figure
can be redrawn with ``--histories``.
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np

from sphframe import cases


def figure(histories, out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(5.5, 6.6), sharex=True)
    for label, ds in histories:
        t = ds.time.values
        axes[0].plot(t, ds["drop_velocity_y"].values, label=label)
        axes[1].plot(t, ds["sphericity"].values, label=label)
        v = ds["drop_volume"].values
        axes[2].plot(t, v / v[0] - 1.0, label=label)
    for a, name in zip(axes, ("rise velocity (m/s)", "sphericity", "volume / V(0) - 1")):
        a.set_ylabel(name, fontsize=9)
        a.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title("bubble-rise-3d (Hysing test-case-1 fluids, 1 x 1 x 2 box)",
                      fontsize=9)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    return out


def main(argv=None):
    from sphframe.history import open_history

    ap = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("--nx", type=int, nargs="*", default=[])
    ap.add_argument("--histories", nargs="*", default=[])
    ap.add_argument("--out", default="docs/bubble-rise-3d.png")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    c = cases.get("bubble-rise-3d")
    runs = []
    stem = os.path.splitext(args.out)[0]
    for nx in args.nx:
        path = f"{stem}-nx{nx}.nc"
        res = c.validate(nx=nx, out=path, threads=args.threads)
        d = res.to_dict()
        d.pop("series", None)
        d.pop("provenance", None)
        print(json.dumps({k: v for k, v in json.loads(res.to_json()).items()
                          if k not in ("series", "provenance")}))
        runs.append((f"nx {nx}", open_history(path, load=True)))
    for path in args.histories:
        ds = open_history(path, load=True)
        nx = ds.attrs.get("nx") or int(round(1.0 / float(ds.attrs.get("dx", np.nan))))
        runs.append((f"nx {nx}", ds))
    if runs:
        print(figure(sorted(runs, key=lambda r: int(r[0].split()[1])), args.out))


if __name__ == "__main__":
    main()
