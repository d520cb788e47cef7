"""Where a result came from: package and library versions, git state, scheme, threads.

:func:`provenance` gives a dict for a JSON line (``sphframe validate``, ``accuracy``);
:func:`history_attrs` the same as netCDF global attributes (strings and numbers). The git
commit and whether the tracked files differ from it are read once per process, only when
the imported ``sphframe`` package is the working tree of a git checkout; an installed
wheel (or no git) gives ``"unknown"``, never an error.
"""

from __future__ import annotations

import functools
import os
import platform
import subprocess
from pathlib import Path

#: libraries whose versions a result records (distribution names)
LIBRARIES = ("numba", "numpy", "scipy", "pyamg", "netCDF4", "xarray")


def _dist_version(name: str) -> str:
    try:
        from importlib.metadata import version

        return version(name)
    except Exception:
        return "unknown"


@functools.lru_cache(maxsize=1)
def version() -> str:
    """The installed sphframe version ("unknown" outside an installation)."""
    return _dist_version("sphframe")


def _git(args, cwd):
    env = {k: v for k, v in os.environ.items() if not k.startswith("GIT_")}
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=20,
                          env=env, check=False)


@functools.lru_cache(maxsize=1)
def git_state() -> tuple[str, bool | str]:
    """``(commit, dirty)`` of the checkout the package runs from, or ``("unknown",
    "unknown")``. ``dirty``: a tracked file differs from the commit, or an untracked file
    lies in the package (untracked files elsewhere, such as run outputs, do not count)."""
    here = Path(__file__).resolve().parent
    unknown = ("unknown", "unknown")
    try:
        top = _git(["rev-parse", "--show-toplevel"], here)
        if top.returncode != 0:
            return unknown
        root = Path(top.stdout.strip())
        # a wheel installed in a virtual environment inside some other repository is not
        # that repository's code
        mine = root / "sphframe" / "__init__.py"
        if not (mine.exists() and mine.resolve() == (here / "__init__.py")):
            return unknown
        head = _git(["rev-parse", "HEAD"], root)
        status = _git(["status", "--porcelain", "--untracked-files=no"], root)
        # a new file inside the package is code the run may import: it counts
        new = _git(["status", "--porcelain", "--untracked-files=all", "--", "sphframe"], root)
    except (OSError, subprocess.SubprocessError):
        return unknown
    if head.returncode != 0 or status.returncode != 0 or new.returncode != 0:
        return unknown
    return head.stdout.strip(), bool(status.stdout.strip() or new.stdout.strip())


def provenance(sim=None) -> dict:
    """Provenance of a run of ``sim`` (a :class:`~sphframe.Simulation`): sphframe version,
    git commit and dirty flag, scheme, numba threads, Python and library versions, and
    the scene's plugins with the installed packages the third-party ones come from."""
    import numba

    commit, dirty = git_state()
    threads = getattr(sim, "threads", None)
    out = {"sphframe_version": version(), "git_commit": commit, "git_dirty": dirty,
           "scheme": getattr(sim, "scheme_name", "balanced"),
           "threads": int(threads) if threads is not None else int(numba.get_num_threads()),
           "python_version": platform.python_version()}
    for lib in LIBRARIES:
        out[f"{lib}_version"] = _dist_version(lib)
    scene = getattr(sim, "scene", None)
    if scene is not None:
        out["plugins"] = list(scene.plugin_names)
        out["plugin_packages"] = plugin_packages(scene.plugins)
    return out


def plugin_packages(plugins) -> dict:
    """``{plugin name: "distribution version"}`` of the plugins that come from another
    installed package than sphframe (a plugin defined in a script: its module's name)."""
    from importlib.metadata import packages_distributions

    from .registry import plugin_name

    dists = None
    out = {}
    for p in plugins:
        module = type(p).__module__ or "?"
        top = module.split(".")[0]
        if top == "sphframe":
            continue
        if dists is None:
            dists = packages_distributions()
        names = dists.get(top) or []
        out[plugin_name(p)] = (", ".join(f"{d} {_dist_version(d)}" for d in names) if names
                               else f"module {module} (not an installed package)")
    return out


def history_attrs(sim=None) -> dict:
    """:func:`provenance` as netCDF global attributes (booleans as "true"/"false", the
    plugin packages as JSON)."""
    import json

    out = {}
    for k, v in provenance(sim).items():
        if k == "plugins":              # the history has them as plugin_names (and the
            continue                    # attribute "plugins" holds their settings)
        if isinstance(v, bool):
            v = "true" if v else "false"
        elif isinstance(v, dict):
            v = json.dumps(v, sort_keys=True)
        out[k] = v
    return out


def study_attrs() -> dict:
    """The provenance of a study file (``accuracy``, ``sweep``) that gathers many runs:
    :func:`history_attrs` without the one run's scheme and threads (each run's history,
    and the study's table, carry those)."""
    out = history_attrs(None)
    for key in ("scheme", "threads"):
        out.pop(key, None)
    return out
