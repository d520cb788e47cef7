"""The plugin contract: only the scene's plugins are registered and called, hook names and
arguments are validated, third-party plugins work by name, requires/provides ordering."""

from __future__ import annotations

import json

import numpy as np
import pytest

import sphframe
from sphframe import FieldSpec, Plugin, Simulation, hookimpl
from sphframe.cases import get as get_case
from sphframe.plugins import Gravity
from sphframe.registry import known_plugins, order_plugins, unregister_plugin


def record_hooks(sim):
    calls = []

    def before(hook_name, hook_impls, kwargs):
        calls.append((hook_name, [impl.plugin_name for impl in hook_impls]))

    def after(outcome, hook_name, hook_impls, kwargs):
        pass

    undo = sim.pm.add_hookcall_monitoring(before, after)
    return calls, undo


def test_absent_plugin_is_never_registered_or_called(no_gravity_scene):
    sim = Simulation(no_gravity_scene())
    calls, undo = record_hooks(sim)
    try:
        for _ in range(3):
            sim.step()
    finally:
        undo()
    assert sim.pm.get_plugin("gravity") is None
    assert sim.state.step == 3
    names = {n for _, impls in calls for n in impls}
    assert "gravity" not in names
    assert {n for n, _ in sim.pm.list_name_plugin()} == {"core", "walls", "shifting"}
    # the hooks of a step were called, with the plugins that implement them
    forces = [impls for h, impls in calls if h == "sph_forces"]
    assert len(forces) == 3
    disp = [impls for h, impls in calls if h == "sph_displacement"]
    assert disp == [["shifting"]] * 3


def test_present_plugin_is_called_every_step(no_gravity_scene):
    sim = Simulation(no_gravity_scene(physics=[Gravity((0.0, -1.0))]))
    calls, undo = record_hooks(sim)
    try:
        for _ in range(4):
            sim.step()
    finally:
        undo()
    assert sim.pm.get_plugin("gravity") is not None
    forces = [impls for h, impls in calls if h == "sph_forces"]
    assert len(forces) == 4
    assert all("gravity" in impls for impls in forces)
    assert all("gravity" in impls for h, impls in calls if h == "sph_dt_limit")


def test_fields_allocated_only_when_declared(no_gravity_scene):
    from sphframe import Fluid

    sim = Simulation(no_gravity_scene())
    assert not sim.state.has("mu")
    with pytest.raises(KeyError, match="no field 'mu'"):
        sim.state["mu"]
    assert sim.state.has("wall_normal")          # declared by walls
    viscous = Simulation(no_gravity_scene(physics=["viscosity"],
                                          fluids=[Fluid("water", rho=1.0, mu=0.1)]))
    assert viscous.state.has("mu")
    np.testing.assert_array_equal(viscous.state["mu"][: viscous.state.n_fluid], 0.1)
    assert viscous.state["mu"].shape == (viscous.state.n,)


def test_misspelled_hook_is_rejected(no_gravity_scene):
    class Typo(Plugin):
        name = "typo"

        @hookimpl
        def sph_forcez(self, acc):
            acc += 1.0

    # a ValueError like every bad input, naming the plugin and the hooks there are
    with pytest.raises(ValueError, match=r"plugin 'typo': unknown hook 'sph_forcez'.*did you "
                                         r"mean sph_forces\?"):
        no_gravity_scene(physics=[Typo()])


def test_hook_with_unknown_argument_is_rejected(no_gravity_scene):
    class BadArg(Plugin):
        name = "badarg"

        @hookimpl
        def sph_forces(self, accel):
            pass

    with pytest.raises(ValueError, match="(?s)badarg.*accel"):
        no_gravity_scene(physics=[BadArg()])


class ExtraForce(Plugin):
    """A constant body acceleration along x, added on top of whatever else acts."""

    name = "extraforce"

    def __init__(self, fx=1.0):
        self.fx = float(fx)

    def params(self):
        return {"fx": self.fx}

    @hookimpl
    def sph_forces(self, acc):
        acc[:, 0] += self.fx


@pytest.fixture
def extraforce():
    """Register ``extraforce`` (fx = 4) for the test and always unregister it."""
    sphframe.register_plugin("extraforce", lambda: ExtraForce(4.0))
    try:
        yield 4.0
    finally:
        unregister_plugin("extraforce")
    assert "extraforce" not in known_plugins()


def test_registered_plugin_is_known_by_name(extraforce, no_gravity_scene):
    assert "extraforce" in known_plugins()
    assert "extraforce" in sphframe.known_plugins()
    sc = no_gravity_scene(physics=["extraforce"])
    assert isinstance(sc.plugin("extraforce"), ExtraForce)


def test_register_plugin_rejects_empty_name():
    with pytest.raises(ValueError, match="non-empty string"):
        sphframe.register_plugin("", ExtraForce)


def test_register_plugin_rejects_what_is_no_plugin(no_gravity_scene):
    with pytest.raises(ValueError, match=r"register_plugin\('five', \.\.\.\): the factory "
                                         r"must be a plugin class"):
        sphframe.register_plugin("five", 5)
    # a factory that returns something else is named when a scene uses it
    sphframe.register_plugin("nothing", lambda: 5)
    try:
        with pytest.raises(ValueError, match="plugin 'nothing' gave 5, which is not a plugin"):
            no_gravity_scene(physics=["nothing"])
    finally:
        unregister_plugin("nothing")


def test_only_plugins_that_act_count_as_physics():
    from sphframe.registry import acts_on_state, plugin_class

    class Reader(sphframe.Plugin):
        @sphframe.hookimpl
        def sph_diagnostics(self, state, nbrs):
            return {}

    assert acts_on_state(ExtraForce(1.0)) and acts_on_state(plugin_class("shifting"))
    assert not acts_on_state(Reader()) and not acts_on_state(plugin_class("interface"))
    assert plugin_class("no-such-plugin") is None


def test_third_party_force_drives_poiseuille(extraforce, tmp_path):
    case = get_case("poiseuille")
    F = 4.0
    fx = extraforce
    sim, ds, _ = case.run(20, force=F, extra_physics=("extraforce",),
                          out=tmp_path / "p.nc")
    assert sim.pm.get_plugin("extraforce") is not None
    assert json.loads(ds.attrs["plugins"])["extraforce"] == {"fx": fx}
    tol = case.tolerance(20)
    assert tol == 0.03
    err_total, _, _ = case.evaluate(ds, sim.scene, force=F + fx)
    err_gravity_only, _, _ = case.evaluate(ds, sim.scene, force=F)
    assert err_total <= tol                   # measured 8.7e-3
    assert err_gravity_only > 0.5             # the flow is twice the gravity-only one
    assert case.evaluate(ds, sim.scene)[0] == err_gravity_only   # meta force = F


# ---- requires / provides ordering -----------------------------------------------------

class Field(Plugin):
    def __init__(self, name, requires=(), provides=(), log=None):
        self.name = name
        self.requires = tuple(requires)
        self.provides = tuple(provides)
        self.log = log

    @hookimpl
    def sph_declare_fields(self, scene):
        return [FieldSpec(f, owner=self.name) for f in self.provides]

    @hookimpl
    def sph_auxiliary(self, state):
        if self.log is not None:
            self.log.append(self.name)


@pytest.mark.parametrize("perm", [(0, 1, 2), (2, 1, 0), (1, 2, 0), (2, 0, 1)])
def test_order_plugins_puts_providers_first(perm):
    colour = Field("colour", provides=["c"])
    curvature = Field("curvature", requires=["c"], provides=["kappa"])
    tension = Field("tension", requires=["kappa", "c"])
    given = [(colour, curvature, tension)[k] for k in perm]
    names = [p.name for p in order_plugins(given)]
    assert sorted(names) == ["colour", "curvature", "tension"]
    assert names.index("colour") < names.index("curvature") < names.index("tension")


def test_order_plugins_keeps_independent_plugins_in_list_order():
    a, b, c = Field("a"), Field("b"), Field("c")
    assert [p.name for p in order_plugins([c, a, b])] == ["c", "a", "b"]


def test_order_plugins_rejects_cycles():
    a = Field("a", requires=["y"], provides=["x"])
    b = Field("b", requires=["x"], provides=["y"])
    with pytest.raises(ValueError, match="cycle") as e:
        order_plugins([a, b])
    assert "a" in str(e.value) and "b" in str(e.value)


def test_order_plugins_rejects_two_providers():
    with pytest.raises(ValueError, match="field 'c' is provided by both 'p1' and 'p2'"):
        order_plugins([Field("p1", provides=["c"]), Field("p2", provides=["c"])])


def test_provider_auxiliary_runs_before_consumer(no_gravity_scene):
    log = []
    consumer = Field("consumer", requires=["c"], log=log)
    provider = Field("provider", provides=["c"], log=log)
    sim = Simulation(no_gravity_scene(physics=[consumer, provider]))
    assert sim.state.has("c")
    log.clear()
    sim.step()
    sim.step()
    assert log == ["provider", "consumer"] * 2


def test_missing_required_field_is_reported(no_gravity_scene):
    with pytest.raises(ValueError, match="plugin 'needy' requires field 'colour', which no "
                                         "plugin of the scene declares"):
        Simulation(no_gravity_scene(physics=[Field("needy", requires=["colour"])]))


@pytest.mark.parametrize("value", ["abc", (1.0, "m"), None])
def test_a_diagnostic_that_is_no_number_is_named(value, no_gravity_scene):
    class Odd(sphframe.Plugin):
        name = "odd"

        @sphframe.hookimpl
        def sph_diagnostics(self, state, nbrs):
            return {"thing": value}

    sim = sphframe.Simulation(no_gravity_scene(physics=[Odd()]))
    with pytest.raises(ValueError, match=r"sph_diagnostics: plugin 'odd' returns 'thing' = .*, "
                                         r"not a number"):
        sim.diagnostics()


def test_a_hook_method_without_the_marker_is_refused(no_gravity_scene):
    class Forgot(Plugin):
        name = "forgot"

        def sph_forces(self, state, acc):            # no @hookimpl: never called
            acc[:, 0] += 1.0

    with pytest.raises(ValueError, match="plugin 'forgot': method sph_forces is not marked "
                                         "@hookimpl"):
        no_gravity_scene(physics=[Forgot()])


@pytest.mark.parametrize("key,by", [("kinetic_energy", "the core"), ("energy_total", "the core"),
                                    ("colour_like", "plugin 'first'"),
                                    ("velocity", "a saved field"), ("time", "the history")])
def test_a_diagnostic_may_not_take_a_name_in_use(key, by, no_gravity_scene):
    class First(sphframe.Plugin):
        name = "first"

        @sphframe.hookimpl
        def sph_diagnostics(self, state, nbrs):
            return {"colour_like": 1.0}

    class Second(sphframe.Plugin):
        name = "second"

        @sphframe.hookimpl
        def sph_diagnostics(self, state, nbrs):
            return {key: 5.0}

    sim = sphframe.Simulation(no_gravity_scene(physics=[First(), Second()]))
    with pytest.raises(ValueError, match=rf"plugin '(first|second)' returns the diagnostic "
                                         rf"'{key}', a name {by} already uses"):
        sim.diagnostics()


def test_a_diagnostic_name_must_be_a_variable_name(no_gravity_scene):
    class Slash(sphframe.Plugin):
        name = "slash"

        @sphframe.hookimpl
        def sph_diagnostics(self, state, nbrs):
            return {"a/b": 1.0}

    with pytest.raises(ValueError, match="plugin 'slash' returns the diagnostic 'a/b'; a name"):
        sphframe.Simulation(no_gravity_scene(physics=[Slash()])).diagnostics()


@pytest.mark.parametrize("spec,match", [
    (FieldSpec("p2", (), saved=True, history_name="pressure"),
     "field 'p2' \\(declared by fields\\) is saved as 'pressure', a name field 'p'"),
    (FieldSpec("velocity", (), saved=True), "saved as 'velocity', a name field 'v'"),
    (FieldSpec("step", (), saved=True), "saved as 'step', a name the history itself"),
    (FieldSpec("x y", (), saved=True), "saved as 'x y'; a history name is a letter"),
    (("heat", ()), "plugin 'fields' returns \\('heat', \\(\\)\\); it must return a list "
                   "of sphframe.FieldSpec")])
def test_saved_fields_need_names_of_their_own(spec, match, no_gravity_scene):
    class Fields(sphframe.Plugin):
        name = "fields"

        @sphframe.hookimpl
        def sph_declare_fields(self, scene):
            return [spec]

    with pytest.raises(ValueError, match=match):
        sphframe.Simulation(no_gravity_scene(physics=[Fields()]))


def test_an_entry_point_that_does_not_load_is_named(monkeypatch):
    from importlib.metadata import EntryPoint

    from sphframe import registry

    ep = EntryPoint("ghost", "sphframe_no_such_package.forces:Ghost", "sphframe.plugins")
    monkeypatch.setattr(registry, "_entry_points", lambda: {"ghost": ep})
    with pytest.raises(ValueError, match="plugin 'ghost': its entry point "
                                         "'sphframe_no_such_package.forces:Ghost'.*does not "
                                         "load: ModuleNotFoundError"):
        registry.resolve("ghost")


def test_a_plugin_that_needs_arguments_given_by_name_is_told_so(no_gravity_scene):
    class Needy(sphframe.Plugin):
        name = "needy"

        def __init__(self, strength, scale=1.0):
            self.strength = strength

        @sphframe.hookimpl
        def sph_forces(self, acc):
            acc[:, 0] += self.strength

    sphframe.register_plugin("needy", Needy)
    try:
        with pytest.raises(ValueError, match=r"plugin 'needy' needs strength: give it "
                                             r"configured, as Needy\(strength=\.\.\.\)"):
            no_gravity_scene(physics=["needy"])
        with pytest.raises(ValueError, match="needs strength"):
            no_gravity_scene(physics=[Needy])
        assert no_gravity_scene(physics=[Needy(2.0)]) is not None
    finally:
        unregister_plugin("needy")
