"""Command line: ``sphframe list | run | validate | accuracy | plot | watch | export |
sweep``.

Exit status: 0 done; 1 a validation with a reference missed its tolerance (a report case,
``"passed": null``, never does; for ``watch``: no new record within the timeout); 2 bad
input (unknown case or parameter, value out of range, unreadable or unwritable file),
reported in one line; 3 a run guard stopped the simulation (the line gives the diagnosis
and the history file; for ``watch``: the watched run was stopped, interrupted or killed);
130 interrupted (Ctrl-C), 143 terminated (SIGTERM, what a batch scheduler sends at its
time limit). An interrupted or terminated run keeps its records, consolidated into one
file marked ``interrupted``, and can be restarted.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys

from . import __version__


def _case(name):
    from . import cases

    return cases.get(name)


def _params(pairs):
    out = {}
    raw = {}
    for item in pairs or ():
        key, sep, val = item.partition("=")
        if not sep:
            raise ValueError(f"--param takes NAME=VALUE, got {item!r}")
        if key in raw:
            raise ValueError(f"--param {key} is given twice ({key}={raw[key]} and "
                             f"{key}={val})")
        raw[key] = val
        if val.strip().lower() in ("true", "false"):
            out[key] = val.strip().lower() == "true"      # True/False as well as JSON's
            continue
        try:
            out[key] = json.loads(val)
        except json.JSONDecodeError:
            out[key] = val
    return out


def _case_params(args):
    """``--param`` pairs, plus ``field=False`` for ``--no-field``."""
    params = _params(args.param)
    if getattr(args, "no_field", False):
        params["field"] = False
    return params


def cmd_list(args):
    from . import cases, schemes

    print("schemes (--scheme NAME; default " + schemes.DEFAULT + "):")
    for name, text in schemes.describe().items():
        print(f"  {name:14s} {text}")
    from .registry import known_plugins

    print("plugins (Scene(physics=[...], boundaries=[...]); installed ones included):")
    print("  " + ", ".join(known_plugins()))
    print("cases:")
    for name in cases.names():
        c = cases.get(name)
        print(f"{name:16s} {c.description}  (default nx {c.default_nx}; accuracy nx "
              f"{' '.join(map(str, c.resolutions))})")
        for key, p in (c.params or {}).items():
            print(f"{'':18s}--param {key}=...  {p.help}: {p.allowed()}")
    return 0


def _plugin_spec(text):
    """A ``--plugin`` value: a plugin's name, or the JSON ``["name", {"parameter": value}]``."""
    text = text.strip()
    if not text.startswith("["):
        return text
    try:
        spec = json.loads(text)
    except ValueError as exc:
        raise ValueError(f"--plugin {text!r} is not valid JSON ({exc}); give a name, or "
                         f"'[\"name\", {{\"parameter\": value}}]'") from None
    if not (isinstance(spec, list) and len(spec) == 2 and isinstance(spec[0], str)
            and isinstance(spec[1], dict)):
        raise ValueError(f"--plugin {text!r}: give a name, or '[\"name\", {{\"parameter\": "
                         f"value}}]'")
    return spec


def cmd_run(args):
    c = _case(args.case)
    params = _case_params(args)
    nx = c.nx_for_dx(args.dx, **params) if args.dx is not None else args.nx
    out = args.out or args.restart or f"{args.case}-nx{nx or c.default_nx}.nc"
    if args.restart and os.path.abspath(out) != os.path.abspath(args.restart):
        raise ValueError(f"run: --out {out} is not the history being restarted, "
                         f"{args.restart}: a restart appends to it (omit --out, or copy "
                         f"the history to {out} and restart from the copy)")
    plugins = [_plugin_spec(text) for text in args.plugin or ()]
    first_step, t0 = _last_record(args.restart) if args.restart else (0, None)
    sim, ds, wall = c.run(nx, t_end=args.t_end, out=out,
                          progress=False if args.quiet else None, threads=args.threads,
                          restart=args.restart, scheme=args.scheme, cfl=args.cfl,
                          dt_fixed=args.dt_fixed, dt_scale=args.dt_scale, plugins=plugins,
                          **params)
    st = sim.state
    steps = st.step - first_step           # this run's steps, not those before a restart
    since = "" if t0 is None else f" from t = {t0:.6g} s"
    print(f"{args.case} [{sim.scheme_name}]: {st.n_fluid} particles, {steps} steps{since} to "
          f"t = {st.t:.6g} s in {wall:.2f} s "
          f"({steps * st.n_fluid / max(wall, 1e-9):.3g} particle-steps/s); history in {out}")
    return 0


def _last_record(path):
    """Step number and time of the last record of a history (where a restart continues);
    the restart itself reports a history it cannot continue."""
    from .history import open_history

    with open_history(path) as ds:
        if not ds.sizes["time"]:
            return 0, None
        return int(ds["step"].values[-1]), float(ds["time"].values[-1])


def cmd_validate(args):
    if args.all:
        given = [f for f, v in (("a case name", args.case), ("--nx", args.nx),
                                ("--dx", args.dx), ("--param", args.param),
                                ("--no-field", args.no_field)) if v]
        if given:
            raise ValueError(f"validate --all runs every case at its default resolution and "
                             f"parameters; drop {', '.join(given)}")
        return validate_all(threads=args.threads, json_lines=args.json, scheme=args.scheme)
    if not args.case:
        raise ValueError("validate: name a case (see 'sphframe list') or give --all")
    c = _case(args.case)
    nxs = args.nx or [c.default_nx]
    params = _case_params(args)
    if args.dx is not None:
        nxs = [c.nx_for_dx(d, **params) for d in args.dx]
    ok = True
    for nx in nxs:
        r = c.validate(nx, progress=False, threads=args.threads, scheme=args.scheme,
                       cfl=args.cfl, dt_fixed=args.dt_fixed, dt_scale=args.dt_scale,
                       **params)
        print(r.to_json(), flush=True)
        ok &= r.passed is not False
    return 0 if ok else 1


def validate_all(threads=None, json_lines=False, names=None, out=None, scheme=None) -> int:
    """Every case (or ``names``) at its default (with ``scheme``, default each case's): a
    JSON line each (``json_lines``) and the
    verdict table (on stdout, or on stderr beside JSON lines). A run a guard stops is
    recorded as STOPPED and the rest carry on. Exit status 1 when a case with a reference
    (external or theory) fails or stops, 3 when only a report case stopped, else 0."""
    import time

    from . import cases
    from .cases.validation import primary, verdict_table
    from .guards import SimulationDiverged

    out = out or sys.stdout
    table_to = sys.stderr if json_lines else out
    entries, status = [], 0
    for name in names or cases.names():
        c = cases.get(name)
        t0 = time.perf_counter()
        try:
            r = c.validate(None, progress=False, threads=threads, scheme=scheme)
        except SimulationDiverged as exc:
            judged = primary(name, c.default_nx).kind in ("external", "theory")
            status = 1 if judged else max(status, 3)
            entries.append((name, None, time.perf_counter() - t0, str(exc).split(";")[0]))
            print(f"{name}: run stopped: {exc}", file=sys.stderr, flush=True)
            continue
        d = r.to_dict()
        entries.append((name, d, r.wall_s, None))
        if r.passed is False:
            status = 1
        if json_lines:
            print(r.to_json(), file=out, flush=True)
        else:
            print(f"{name}: {r.value:.5g} ({r.reference_kind}), "
                  f"{'passed' if r.passed else 'FAILED' if r.passed is False else 'reported'}"
                  f", {r.wall_s:.1f} s", file=out, flush=True)
    print(verdict_table(entries), file=table_to, flush=True)
    return status


def _writable(*paths) -> None:
    """Refuse, before any run, output files that could not be written at the end of a
    study (a missing or read-only folder, a directory in the file's place)."""
    for path in paths:
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder):
            raise ValueError(f"--out: the folder of {path} ({folder}) does not exist")
        if os.path.isdir(path):
            raise ValueError(f"--out: {path} is a directory, not a file")
        if not os.access(folder, os.W_OK) or (os.path.exists(path)
                                               and not os.access(path, os.W_OK)):
            raise ValueError(f"--out: {path} cannot be written (no permission in {folder})")


def cmd_accuracy(args):
    c = _case(args.case)
    nxs = args.nx or list(c.resolutions)
    prefix = args.out or f"accuracy-{args.case}"
    _writable(*(prefix + ext for ext in (".csv", ".nc", ".png")))
    if args.scheme or args.cfl or args.time_levels:
        from .compare import compare_schemes

        table = compare_schemes(c, args.scheme or [], nxs, prefix, cfls=args.cfl,
                                time_nx=args.time_nx,
                                time_levels=3 if args.time_levels is None else args.time_levels,
                                threads=args.threads, params=_case_params(args), echo=print)
        print(f"wrote {prefix}.csv" + (f", {prefix}.png" if table.get("png") else ""))
        return 0
    from .accuracy import accuracy_table

    table = accuracy_table(c, nxs, prefix=prefix, threads=args.threads,
                           params=_case_params(args), echo=print,
                           keep_histories=args.keep_histories)
    from .convergence import format_convergence

    print(format_convergence(table["rows"], table["metrics"]))
    print(f"wrote {prefix}.csv, {prefix}.nc" + (f", {prefix}.png" if table.get("png") else ""))
    return 0


def cmd_plot(args):
    from .plotting import plot_history

    files = plot_history(args.history, times=args.time, field=args.field, out=args.out,
                         fmt=args.format, streamlines=args.streamlines, arrows=args.arrows,
                         t_star=args.t_star, slice=args.slice)
    print("wrote " + ", ".join(files))
    return 0


def cmd_watch(args):
    from .watch import watch

    return watch(args.history, poll=args.poll, timeout=args.timeout, field=args.field,
                 out=args.out, diagnostics=args.diagnostics,
                 echo=lambda line: print(line, flush=True))


def cmd_export(args):
    from .export import write_xdmf

    path = write_xdmf(args.history, args.out)
    print(f"wrote {path}")
    return 0


def cmd_sweep(args):
    from .sweep import parse_values, run_sweep

    _writable(args.out)
    grid = {}
    for item in args.param or ():
        key, sep, val = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--param takes NAME=V1,V2,..., got {item!r}")
        if key in grid:
            raise ValueError(f"--param {key} given twice")
        grid[key] = parse_values(val)
    fixed = _params(args.set)
    if args.no_field:
        fixed["field"] = False
    reference = _params(args.reference) if args.reference else None
    ds = run_sweep(args.case, grid, out=args.out, nx=args.nx, t_end=args.t_end, fixed=fixed,
                   reference=reference, scheme=args.scheme, scheduler=args.scheduler,
                   workers=args.workers,
                   synchronous=args.synchronous, threads=args.threads,
                   plots=not args.no_plots, plot_t_star=args.plot_t_star, echo=print)
    ref_ok = ds.attrs.get("reference_status", "ok") == "ok"
    return 0 if ds.attrs["n_failed"] == 0 and ref_ok else 1


def build_parser():
    p = argparse.ArgumentParser(prog="sphframe", description=__doc__)
    p.add_argument("--version", action="version", version=f"sphframe {__version__}")
    p.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("list", help="name the validation cases")
    s.set_defaults(func=cmd_list)

    def common(s, optional=False, many=False):
        s.add_argument("case", nargs="?" if optional else None, default=None,
                       help="case name (see 'sphframe list')")
        s.add_argument("--threads", type=int, default=None, help="numba threads")
        s.add_argument("--param", action="append", metavar="NAME=VALUE",
                       help="case parameter (repeatable)")
        s.add_argument("--no-field", action="store_true",
                       help="no electric field (the same as --param field=0)")
        if many:
            s.add_argument("--scheme", nargs="+", default=None, metavar="NAME",
                           help="time-stepping scheme(s), one line each (see 'sphframe "
                                "list'; default the case's)")
            s.add_argument("--cfl", type=float, nargs="+", default=None,
                           help="Courant number(s) instead of the case's")
        else:
            s.add_argument("--scheme", default=None, metavar="NAME",
                           help="time-stepping scheme (see 'sphframe list'; default the "
                                "case's)")
            s.add_argument("--cfl", type=float, default=None,
                           help="Courant number instead of the case's")
            s.add_argument("--dt-fixed", type=float, default=None,
                           help="a fixed time step (s) instead of the stability limits "
                                "(the two steps before each record share what remains; "
                                "the history's dt holds the steps taken)")
            s.add_argument("--dt-scale", type=float, default=None,
                           help="factor on every stability limit, in (0, 4] (a stability "
                                "sweep: 0.5 1 1.5)")

    s = sub.add_parser("run", help="run a case and write its history (netCDF)")
    common(s)
    g = s.add_mutually_exclusive_group()
    g.add_argument("--nx", type=int, default=None, help="resolution (particles across)")
    g.add_argument("--dx", type=float, default=None, help="particle spacing (m)")
    s.add_argument("--t-end", type=float, default=None, help="end time (s)")
    s.add_argument("--out", default=None, help="history file (default CASE-nxN.nc)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--restart", default=None, metavar="HISTORY",
                   help="continue from the last record of this history (same case, nx and "
                        "parameters) and append to it")
    s.add_argument("--plugin", action="append", metavar="SPEC",
                   help="more physics for the case's scene (repeatable): an installed "
                        "plugin's name, or '[\"name\", {\"parameter\": value}]' (JSON)")
    s.set_defaults(func=cmd_run)

    s = sub.add_parser("validate", help="run a case and print its verdict as JSON lines; "
                                        "--all: every case and a table")
    common(s, optional=True)
    s.add_argument("--all", action="store_true",
                   help="every case at its default resolution: progress lines and a table "
                        "of verdicts (exit 1 if a case with a reference fails)")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--nx", type=int, nargs="+", default=None, help="resolution(s)")
    g.add_argument("--dx", type=float, nargs="+", default=None, help="particle spacing(s) (m)")
    s.add_argument("--json", action="store_true",
                   help="JSON lines (a single case prints nothing else; with --all the "
                        "table goes to stderr)")
    s.set_defaults(func=cmd_validate)

    s = sub.add_parser("accuracy", help="error against wall time over resolutions")
    common(s, many=True)
    s.add_argument("--nx", type=int, nargs="+", default=None, help="resolutions")
    s.add_argument("--out", default=None,
                   help="output prefix: PREFIX.csv, PREFIX.png (a resolution study: PREFIX.nc too)")
    s.add_argument("--keep-histories", action="store_true",
                   help="also keep each run's history as PREFIX-nxN.nc")
    s.add_argument("--time-levels", type=int, default=None, metavar="N",
                   help="with --scheme/--cfl: N fixed steps halving from each scheme's mean "
                        "step, for the order in time (default 3; 0: none)")
    s.add_argument("--time-nx", type=int, default=None,
                   help="resolution of the time-step study (default the coarsest)")
    s.set_defaults(func=cmd_accuracy)
    s = sub.add_parser("plot", help="figures from a history file")
    s.add_argument("history", help="netCDF history written by sphframe")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--time", type=float, nargs="+", default=None, help="snapshot times (s)")
    g.add_argument("--t-star", type=float, nargs="+", default=None,
                   help="snapshot times in the case's dimensionless time t* (bubble cases)")
    s.add_argument("--field", default=None, help="colour particles by this field")
    s.add_argument("--streamlines", action="store_true", help="velocity streamlines")
    s.add_argument("--arrows", default=None, help="draw arrows of this vector field")
    s.add_argument("--format", default=None, choices=["png", "pdf"],
                   help="figure format (default: the --out ending's, else png)")
    s.add_argument("--out", default=None, help="output file stem")
    s.add_argument("--slice", default=None, metavar="AXIS=VALUE",
                   help="3D histories: the plane the snapshots show, e.g. z=0.5 (m; default "
                        "the mid-plane of z)")
    s.set_defaults(func=cmd_plot)

    s = sub.add_parser("watch", help="follow a running history: snapshot and diagnostics "
                                     "redrawn per record until the run ends")
    s.add_argument("history", help="netCDF history being written by sphframe")
    s.add_argument("--poll", type=float, default=2.0, help="seconds between looks (default 2)")
    s.add_argument("--timeout", type=float, default=600.0,
                   help="give up after this many seconds without a new record (default 600)")
    s.add_argument("--field", default=None, help="colour particles by this field")
    s.add_argument("--diagnostics", nargs="+", default=None, metavar="NAME",
                   help="diagnostics to draw (default: up to four of the usual ones)")
    s.add_argument("--out", default=None,
                   help="write STEM-watch.png per record instead of a window (the default "
                        "without a display: HISTORY-watch.png)")
    s.set_defaults(func=cmd_watch)

    s = sub.add_parser("export", help="ParaView view of a history (XDMF into the netCDF)")
    s.add_argument("history", help="netCDF history written by sphframe")
    s.add_argument("--xdmf", action="store_true", help="write an XDMF file (the default)")
    s.add_argument("--out", default=None, help="XDMF file (default HISTORY.xdmf)")
    s.set_defaults(func=cmd_export)

    s = sub.add_parser("sweep", help="run a case over a parameter grid on dask (one netCDF)")
    s.add_argument("case", help="case name (see 'sphframe list')")
    s.add_argument("--param", action="append", metavar="NAME=V1,V2,...",
                   help="swept parameter and its values (repeatable: the grid is the product)")
    s.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="parameter fixed for every case (repeatable)")
    s.add_argument("--no-field", action="store_true", help="every case without electric field")
    s.add_argument("--reference", action="append", metavar="NAME=VALUE",
                   help="run one more case with these overrides (e.g. field=0) for the plots")
    s.add_argument("--nx", type=int, default=None, help="resolution (particles across)")
    s.add_argument("--t-end", type=float, default=None, help="end time (s) of every case")
    s.add_argument("--scheme", default=None, metavar="NAME",
                   help="time-stepping scheme of every case (see 'sphframe list')")
    s.add_argument("--scheduler", default=None,
                   help="address of a running dask scheduler (default: a LocalCluster)")
    s.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes")
    s.add_argument("--threads", type=int, default=1, help="numba threads per case")
    s.add_argument("--synchronous", action="store_true",
                   help="run the cases one by one in this process, without dask")
    s.add_argument("--out", default="sweep.nc", help="sweep netCDF (histories in STEM-runs/)")
    s.add_argument("--no-plots", action="store_true", help="no figures")
    s.add_argument("--plot-t-star", type=float, default=1.0,
                   help="t* (or time) of the interface figure")
    s.set_defaults(func=cmd_sweep)
    return p


def main(argv=None) -> int:
    import signal
    import threading

    from .interrupt import handler

    main_thread = threading.current_thread() is threading.main_thread()
    signals = (signal.SIGINT, signal.SIGTERM)
    previous = [signal.signal(s, handler) for s in signals] if main_thread else None
    try:
        return _main(argv)
    finally:
        if main_thread:
            for s, h in zip(signals, previous, strict=True):
                signal.signal(s, h)


def _main(argv) -> int:
    from .guards import SimulationDiverged
    from .interrupt import Terminated, interrupt_in

    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        if getattr(args, "out", None) is not None and not str(args.out).strip():
            raise ValueError("--out is empty: give a file name, or leave --out out for the "
                             "default")
        return args.func(args)
    except SimulationDiverged as exc:
        print(f"sphframe: run stopped: {exc}", file=sys.stderr)
        return 3
    except BrokenPipeError:
        # the reader of the output went away (sphframe list | head): nothing to report
        try:
            sys.stdout = open(os.devnull, "w")      # no second error when Python exits
        except OSError:
            pass
        return 0
    except (ValueError, OSError, ImportError) as exc:
        print(f"sphframe: error: {exc}", file=sys.stderr)
        return 2
    except Terminated:                      # from sphframe.interrupt
        print("sphframe: terminated (SIGTERM)", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("sphframe: interrupted", file=sys.stderr)
        return 130
    except SystemError as exc:
        # a Ctrl-C or SIGTERM that lands inside numba (a second one during a step, or one
        # while a kernel is loaded from the cache at start-up) comes back wrapped, maybe
        # more than once
        cause = interrupt_in(exc)
        if cause is not None:
            print("sphframe: interrupted", file=sys.stderr)
            return 143 if isinstance(cause, Terminated) else 130
        raise



if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
