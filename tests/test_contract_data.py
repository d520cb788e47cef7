"""Declared data of the plugin contract (issue 16): core quantities on request, sides and
field boundary conditions through hooks, the re-sort hook, interfacial potentials, and the
rule that plugins reach each other only through declared fields."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from sphframe import FieldSpec, Plugin, Simulation, hookimpl
from sphframe.boundary import Dirichlet
from sphframe.plugins import Periodic, Walls

ROOT = Path(__file__).resolve().parents[1]


class Probe(Plugin):
    """Reads what it is told to require; records what it sees."""

    def __init__(self, name="probe", requires=(), conditions=None, fields=()):
        self.name = name
        self.requires = tuple(requires)
        self.conditions = conditions
        self.fields = fields
        self.perms = []

    @hookimpl
    def sph_declare_fields(self, scene):
        return [FieldSpec(f, (), owner=self.name) for f in self.fields]

    @hookimpl
    def sph_boundary_conditions(self, scene):
        return self.conditions

    @hookimpl
    def sph_reordered(self, state, perm):
        self.perms.append(np.array(perm))


def test_core_quantities_exist_only_when_requested(no_gravity_scene):
    plain = Simulation(no_gravity_scene())
    plain.step()
    st = plain.state
    # the default scheme reads the fluid-neighbour correction; nothing asked for the rest
    assert st.has_quantity("correction_fluid")
    assert not st.has_quantity("correction_all")
    with pytest.raises(KeyError, match="correction_all.*requires"):
        st.quantity("correction_all")
    with pytest.raises(KeyError, match="not a core quantity"):
        st.quantity("b_all")
    asked = Simulation(no_gravity_scene(physics=[Probe(requires=["correction_all",
                                                                 "moment_trace"])]))
    asked.step()
    st = asked.state
    b = st.quantity("correction_all")
    assert b.shape == (st.n_fluid, 2, 2)
    tr = st.quantity("moment_trace")
    assert tr.shape == (st.n_fluid,)
    # tr a is the trace of the moment matrix B^-1: the two quantities agree
    np.testing.assert_allclose(tr, np.trace(np.linalg.inv(b), axis1=1, axis2=2), rtol=1e-10)


def test_boundary_conditions_are_checked_at_construction(no_gravity_scene):
    from sphframe import Box

    with pytest.raises(ValueError, match="side 'left', which is periodic"):
        no_gravity_scene(domain=Box(1.0, 1.0),
                         physics=[Probe(fields=["s"], conditions={"s": {"left": Dirichlet(1.0)}})],
                         boundaries=[Periodic("x"), Walls(bottom="no-slip", top="no-slip")])
    with pytest.raises(ValueError, match="field 's' has two conditions on side 'top'"):
        no_gravity_scene(physics=[
            Probe("a", fields=["s"], conditions={"s": {"top": Dirichlet(1.0)}}),
            Probe("b", conditions={"s": {"top": Dirichlet(2.0)}})])
    with pytest.raises(ValueError, match="must be Dirichlet, Neumann or Slip"):
        no_gravity_scene(physics=[Probe(fields=["s"], conditions={"s": {"top": 1.0}})])
    with pytest.raises(ValueError, match="field 'nothing', which no plugin"):
        Simulation(no_gravity_scene(physics=[
            Probe(conditions={"nothing": {"top": Dirichlet(1.0)}})]))


def test_dirichlet_values_reach_the_wall_particles(no_gravity_scene):
    sim = Simulation(no_gravity_scene(physics=[
        Probe(fields=["s"], conditions={"s": {"top": Dirichlet(3.0), "bottom": Dirichlet(-1.0)}})]))
    st = sim.state
    bc = st.boundary("s")
    nf = st.n_fluid
    y = st.x[nf:, 1]
    top = y > 1.0 + 1e-9
    # a wall particle takes the value of the side it lies deepest behind; the corners go to
    # the insulated side walls (a flux side claims every particle behind its plane)
    side_walls = (st.x[nf:, 0] < 0.0) | (st.x[nf:, 0] > 1.0)
    assert np.all(st["s"][nf:][top & ~side_walls] == 3.0)
    assert np.all(st["s"][nf:][(y < 0.0) & ~side_walls] == -1.0)
    assert set(bc.stated) == {"left", "right", "bottom", "top"}
    assert st.boundary("v") is not None                 # the walls state the velocity's


def test_reordered_hook_carries_the_permutation(no_gravity_scene):
    probe = Probe()
    sim = Simulation(no_gravity_scene(physics=[probe]))
    sim.model.resort_every = 2
    # scramble the storage so that the re-sort has something to undo
    st = sim.state
    st.reorder_fluid(np.random.default_rng(3).permutation(st.n_fluid))
    sim.model.nbrs.invalidate()
    sim.model.fresh = False
    ids_before = st.ids.copy()
    for _ in range(3):
        sim.step()
    assert len(probe.perms) == 1                        # the re-sort before step 3
    assert not np.array_equal(probe.perms[0], np.arange(st.n_fluid))
    # slot i now holds what slot perm[i] held
    np.testing.assert_array_equal(sim.state.ids, ids_before[probe.perms[0]])


class Potential(Plugin):
    """A force ``-rho grad Psi`` (Psi = a . x) given as an interfacial potential."""

    name = "potential"

    def __init__(self, a):
        self.a = np.asarray(a, dtype=float)

    @hookimpl
    def sph_configure(self, scene, state):
        self._phi = np.full(state.n, -1.0)
        self._psi = np.zeros(state.n)

    @hookimpl
    def sph_interfacial_potentials(self, state):
        np.dot(state.x, self.a, out=self._psi)
        return [(self._phi, self._psi)]


def test_interfacial_potential_is_balanced_by_the_pressure(no_gravity_scene):
    """``phi grad c`` with ``phi = -1`` is a potential force; the pressure takes ``-Psi`` up
    to a constant and the fluid stays at rest to the solver's tolerance."""
    sim = Simulation(no_gravity_scene(physics=[Potential((0.0, -2.0))]))
    for _ in range(5):
        sim.step()
    st = sim.state
    nf = st.n_fluid
    assert np.abs(st.v[:nf]).max() < 1e-8
    expect = -(st.x[:nf] @ np.array([0.0, -2.0]))
    err = (st.p[:nf] - st.p[:nf].mean()) - (expect - expect.mean())
    assert np.abs(err).max() < 1e-6 * np.abs(expect).max()


def _imports(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            mod = ("." * node.level) + (node.module or "")
            if node.module is None:
                yield from (mod + a.name for a in node.names)
            else:
                yield mod


def test_no_plugin_imports_another():
    for path in sorted((ROOT / "plugins").glob("*.py")):
        if path.name == "__init__.py":
            continue
        own = {f"._{path.stem}_kernels", f".{path.stem}"}
        for mod in _imports(path):
            if mod.startswith("."):
                assert mod in own, f"{path.name} imports {mod}"
            assert not mod.startswith("sphframe.plugins"), f"{path.name} imports {mod}"


#: the modules of the documented public API (docs/plugins.md)
PUBLIC = {"sphframe", "sphframe.operators", "sphframe.boundary", "sphframe.state",
          "sphframe.geometry", "sphframe.scene", "sphframe.hookspecs"}


def test_heat_plugin_uses_only_the_public_api():
    pkg = ROOT / "examples" / "heat_plugin" / "sphframe_heat"
    for path in sorted(pkg.glob("*.py")):
        for mod in _imports(path):
            if mod.split(".")[0] == "sphframe":
                assert mod in PUBLIC, f"{path.name} imports {mod}"


class Needs(Plugin):
    name = "needs"
    requires = ("correction_fluid", "moment_trace")


def test_consistent_laplacian(no_gravity_scene):
    """``op.laplacian(consistent=True)`` is exact for linear fields on a disordered cloud
    (away from walls), where the pair sum is not; on a lattice with insulated walls it is
    the pair sum itself, conservative, for any field and a coefficient that jumps (the
    first moment of a full support, walls included, is zero)."""
    from sphframe import Box, Circle, Fluid
    from sphframe import operators as op

    sim = Simulation(no_gravity_scene(
        domain=Box(1.0, 1.0), dx=1.0 / 24, physics=[Needs()],
        fluids=[Fluid("a", rho=1.0), Fluid("b", rho=1.0, region=Circle((0.5, 0.5), 0.25))]))
    st = sim.state
    nf = st.n_fluid
    rng = np.random.default_rng(5)
    c = np.where(st.phase == 1, 4.0, 1.0)
    c[nf:] = 1.0
    nb = sim.model.current_geometry()
    cij = op.pair_mean(st, nb, c)
    field = rng.standard_normal(st.n)
    plain = op.laplacian(st, nb, field, coef=cij)
    cons = op.laplacian(st, nb, field, coef=cij, consistent=True, row_coef=c)
    scale = np.abs(plain).max()
    np.testing.assert_allclose(cons, plain, atol=1e-10 * scale)
    assert abs(float((st.vol[:nf] * cons).sum())) < 1e-10 * scale
    # weighted by c_ij instead, the linear part of the jump is removed too: not the pair
    # sum, and heat is not conserved
    by_pair = op.laplacian(st, nb, field, coef=cij, consistent=True)
    assert abs(float((st.vol[:nf] * by_pair).sum())) > 1e-6 * scale
    # a disordered cloud, one coefficient: exact for a linear field away from the walls
    st.x[:nf] += 0.15 * st.dx * rng.uniform(-1.0, 1.0, (nf, 2))
    nb = sim.model.geometry()
    lin = st.x @ np.array([0.7, -1.3])
    inner = (np.abs(st.x[:nf] - 0.5) < 0.5 - 2.2 * st.h).all(axis=1)
    plain = op.laplacian(st, nb, lin)[inner]
    cons = op.laplacian(st, nb, lin, consistent=True)[inner]
    assert np.abs(cons).max() < 1e-9 * np.abs(plain).max()
    assert np.abs(plain).max() > 1e-2


def test_pair_buffer_is_reused_while_the_lists_fit_and_grows_with_room_to_spare():
    from types import SimpleNamespace

    from sphframe import operators as op

    small, large = SimpleNamespace(n_pairs=100), SimpleNamespace(n_pairs=1000)
    buf = op.pair_buffer(None, small)
    assert buf.shape == (136,)                       # 20 % to spare, plus 16
    assert op.pair_buffer(buf, small) is buf
    assert op.pair_buffer(buf, SimpleNamespace(n_pairs=136)) is buf
    grown = op.pair_buffer(buf, large)
    assert grown is not buf and grown.shape == (1216,)
    rows = op.pair_buffer(None, small, rows=3)
    assert rows.shape == (3, 136) and op.pair_buffer(rows, small, rows=3) is rows
