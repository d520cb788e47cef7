"""Shared fixtures of the sphframe test suite.

Numba threads: the suite runs the kernels on one thread by default. The particle counts
here are tiny (a few hundred), so a parallel region costs more in fork/join than it saves,
and on a loaded 2-core machine an OpenMP barrier can stall for a scheduler slice (~7 ms)
per kernel call, which made a 300-step case take 30 s instead of 1 s. Set
``SPHFRAME_TEST_THREADS=2`` to run everything with the parallel backend;
``test_neighbours.py::test_parallel_build_matches_serial`` always checks the two agree.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numba
import numpy as np
import pytest

numba.set_num_threads(min(int(os.environ.get("SPHFRAME_TEST_THREADS", "1")),
                          numba.config.NUMBA_NUM_THREADS))

# hypothesis keeps its example cache outside the source tree
try:
    import tempfile

    from hypothesis.configuration import set_hypothesis_home_dir

    set_hypothesis_home_dir(os.path.join(tempfile.gettempdir(), "sphframe-test-hypothesis"))

    # CI (.ci/run) draws the same examples every run, so that a submission's verdict does
    # not depend on the draw; a developer's run keeps exploring new ones
    from hypothesis import settings as _hypothesis_settings

    _hypothesis_settings.register_profile("derandomized", derandomize=True)
    if os.environ.get("SPHFRAME_TEST_DERANDOMIZE"):
        _hypothesis_settings.load_profile("derandomized")
except ImportError:  # pragma: no cover
    pass

from sphframe.kernel import smoothing_length, w0  # noqa: E402
from sphframe.neighbours import Neighbours, Space  # noqa: E402
from sphframe.operators import correction_tensors, number_density  # noqa: E402


@dataclass
class Cloud:
    """A particle cloud with its neighbour lists, volumes and correction tensors."""

    x: np.ndarray
    dx: float
    h: float
    L: float
    nbrs: Neighbours
    psi: np.ndarray
    vol: np.ndarray
    b_all: np.ndarray
    b_fluid: np.ndarray
    tr_a: np.ndarray
    n_fluid: int

    @property
    def n(self) -> int:
        return self.x.shape[0]

    def interior(self, margin_supports: float = 2.0) -> np.ndarray:
        """Particles whose own support and whose neighbours' supports lie inside the box
        (distance to every edge > ``margin_supports * 2h``)."""
        m = margin_supports * 2.0 * self.h
        return np.all((self.x > m) & (self.x < self.L - m), axis=1)


def lattice_points(n: int, L: float = 1.0, jitter: float = 0.0, seed: int = 0) -> np.ndarray:
    """``(i + 1/2) dx`` square lattice of ``n x n`` points plus uniform jitter of up to
    ``jitter * dx`` per component (seeded)."""
    dx = L / n
    ix, iy = np.meshgrid(np.arange(n), np.arange(n), indexing="xy")
    x = np.column_stack([(ix.ravel() + 0.5) * dx, (iy.ravel() + 0.5) * dx])
    if jitter:
        rng = np.random.default_rng(seed)
        x += rng.uniform(-jitter * dx, jitter * dx, size=x.shape)
    return x


def build_cloud(x: np.ndarray, dx: float, L: float = 1.0, periodic: bool = False,
                n_fluid: int | None = None) -> Cloud:
    """Neighbours of every particle (all rows), ``psi``, ``V = 1/psi`` and the tensors.

    ``n_fluid`` only selects which neighbours count as fluid for ``b_fluid``.
    """
    h = smoothing_length(dx)
    x = np.ascontiguousarray(x, dtype=float)
    period = np.full(2, L) if periodic else np.zeros(2)
    if periodic:
        x = x % L
    space = Space(lo=np.zeros(2), hi=np.full(2, L), period=period)
    n = x.shape[0]
    nb = Neighbours(space, h).build(x, n)
    psi = np.empty(n)
    number_density(nb.offsets, nb.j, nb.w, w0(h), psi)
    vol = 1.0 / psi
    nf = n if n_fluid is None else n_fluid
    b_all = np.empty((n, 2, 2))
    b_fluid = np.empty((n, 2, 2))
    tr_a = np.empty(n)
    correction_tensors(nb.offsets, nb.j, nb.rx, nb.ry, nb.f, vol, nf, b_all, b_fluid, tr_a)
    return Cloud(x, dx, h, L, nb, psi, vol, b_all, b_fluid, tr_a, nf)


@pytest.fixture
def make_cloud():
    """``make_cloud(n, jitter=0, seed=0, periodic=False)`` -> :class:`Cloud` on [0, 1]^2."""

    def make(n, jitter=0.0, seed=0, periodic=False, L=1.0):
        return build_cloud(lattice_points(n, L, jitter, seed), L / n, L, periodic)

    return make


def brute_force_pairs(x, n_query, h, period=(0.0, 0.0)):
    """``{(i, j): (rx, ry)}`` for ``i < n_query``, ``j != i`` with ``|r_ij| < 2h`` (minimum
    image on axes with ``period > 0``), by the O(N^2) search."""
    out = {}
    for i in range(n_query):
        d = x[i] - x
        for k in range(2):
            if period[k] > 0:
                d[:, k] -= period[k] * np.round(d[:, k] / period[k])
        r = np.hypot(d[:, 0], d[:, 1])
        for j in np.nonzero(r < 2.0 * h)[0]:
            if j != i:
                out[(i, int(j))] = (d[j, 0], d[j, 1])
    return out


def csr_pairs(nb):
    """``{(i, j): k}`` mapping each stored pair to its CSR slot."""
    out = {}
    for i in range(nb.n_query):
        for k in range(nb.offsets[i], nb.offsets[i + 1]):
            key = (i, int(nb.j[k]))
            assert key not in out, f"pair {key} stored twice"
            out[key] = k
    return out


@pytest.fixture
def no_gravity_scene():
    """A 10 x 10 closed box at rest with viscosity-free fluid and ``dt_max`` set."""
    from sphframe import Box, Fluid, Scene
    from sphframe.plugins import Walls

    def make(**kw):
        args = dict(domain=Box(1.0, 1.0), dx=0.1, fluids=[Fluid("water", rho=1.0)],
                    boundaries=[Walls()], dt_max=0.01)
        args.update(kw)
        return Scene(**args)

    return make


@pytest.fixture
def brute_force():
    return brute_force_pairs


@pytest.fixture
def pairs_of():
    return csr_pairs


@pytest.fixture(autouse=True, scope="session")
def _temporary_histories_in_the_session_folder(tmp_path_factory):
    """A run without ``out=`` writes its history to a temporary file, and one stopped by a
    guard keeps it (its diagnosis names the file): put those in the session's folder, not
    in /tmp, where a suite run left some 200 of them."""
    import tempfile

    old = tempfile.tempdir
    tempfile.tempdir = str(tmp_path_factory.mktemp("tmp"))
    yield
    tempfile.tempdir = old
