"""Bad inputs raise ValueError at construction, naming the parameter and the fix."""

from __future__ import annotations

import re

import numpy as np
import pytest

from sphframe import Box, Circle, Ellipse, Fluid, Scene, Simulation
from sphframe.plugins import Gravity, Periodic, Shifting, Walls
from sphframe.registry import BUILTINS


def scene(**kw):
    args = dict(domain=Box(1.0, 1.0), dx=0.1, fluids=[Fluid("water", rho=1.0)],
                boundaries=[Walls()], dt_max=0.01)
    args.update(kw)
    return Scene(**args)


def two_fluids(region):
    return [Fluid("water", rho=1.0), Fluid("oil", rho=2.0, region=region)]


CASES = {
    "negative mu": (lambda: Fluid("water", rho=1.0, mu=-1.0),
                    ["Fluid 'water'", "mu = -1", "[0, inf)"]),
    "zero rho": (lambda: Fluid("water", rho=0.0), ["rho = 0", "(0, inf)"]),
    "negative rho": (lambda: Fluid("water", rho=-5.0), ["rho = -5", "out of range"]),
    "nan rho": (lambda: Fluid("water", rho=float("nan")), ["rho must be finite"]),
    "text rho": (lambda: Fluid("water", rho="heavy"), ["rho must be a number", "'heavy'"]),
    "negative sigma": (lambda: Fluid("water", rho=1.0, sigma=-1.0), ["sigma"]),
    "region not a shape": (lambda: Fluid("water", rho=1.0, region=(0, 1)),
                           ["region must be a Shape", "tuple"]),
    "too few particles": (lambda: scene(dx=0.2),
                          ["dx = 0.2", "5 x 5", "at least 8", "dx <= 0.125"]),
    "too few on one side": (lambda: scene(domain=Box(1.0, 0.5), dx=0.1),
                            ["dx = 0.1", "10 x 5", "8"]),
    "dx not dividing": (lambda: scene(dx=0.3),
                        ["dx = 0.3", "does not divide", "x-length 1", "choose dx = 0.125 (it "
                         "divides every side, with at least 8 particles on each)"]),
    "dx not dividing a thin 3D box": (
        lambda: scene(domain=Box(0.04, 0.04, 0.01), dx=0.004),
        ["z-length 0.01: choose dx = 0.00125"]),     # 0.005 (n = 2) broke the 8-rule
    "negative dx": (lambda: scene(dx=-0.1), ["Scene", "dx = -0.1"]),
    "region outside": (lambda: scene(fluids=two_fluids(Circle((3.0, 3.0), 0.2))),
                       ["Fluid 'oil'", "outside the domain"]),
    "region reaching outside": (lambda: scene(fluids=two_fluids(Circle((0.95, 0.5), 0.2))),
                                ["Fluid 'oil'", "reaches outside"]),
    "no bulk fluid": (lambda: scene(fluids=[Fluid("w", rho=1.0, region=Circle((.5, .5), .2))]),
                      ["exactly one fluid must have region=None"]),
    "duplicate fluid names": (lambda: scene(fluids=[
                                  Fluid("w", rho=1.0),
                                  Fluid("w", rho=1.0, region=Circle((.5, .5), .2))]),
                              ["fluid names must be unique"]),
    "no fluids": (lambda: scene(fluids=[]), ["fluids is empty"]),
    "domain not a box": (lambda: scene(domain=(1.0, 1.0)), ["domain must be a Box"]),
    "unknown plugin": (lambda: scene(physics=["viscosty"]),
                       ["unknown plugin 'viscosty'", "known plugins", *BUILTINS]),
    "None plugin": (lambda: scene(physics=[None]), ["None is not a plugin"]),
    "walls and periodic": (lambda: scene(boundaries=[Walls(), Periodic("x")]),
                           ["side 'left' has two boundary conditions", "walls", "periodic"]),
    "periodic twice": (lambda: scene(boundaries=[Periodic("x", "y"), Periodic("y")]),
                       ["two boundary conditions"]),
    "side without boundary": (lambda: scene(boundaries=[Walls(left="no-slip",
                                                              right="no-slip")]),
                              ["no boundary condition", "'bottom'", "'top'"]),
    "no boundaries at all": (lambda: scene(boundaries=[]), ["no boundary condition"]),
    "plugin twice": (lambda: scene(physics=["gravity", Gravity()]),
                     ["plugin 'gravity' appears twice"]),
    "viscosity without mu": (lambda: scene(physics=["viscosity"]),
                             ["viscosity", "mu = 0"]),
    "cfl": (lambda: scene(cfl=1.5), ["cfl = 1.5", "(0, 1]"]),
    "dt_max": (lambda: scene(dt_max=0.0), ["dt_max = 0"]),
    "dt_scale": (lambda: scene(dt_scale=5.0), ["dt_scale = 5.0", "(0, 4]"]),
    "volume_relaxation": (lambda: scene(volume_relaxation=2.0),
                          ["volume_relaxation = 2.0", "[0, 1]"]),
    "pressure_reference": (lambda: scene(pressure_reference="up"),
                           ["pressure_reference", "'up'"]),
    "initial_velocity": (lambda: scene(initial_velocity=3.0),
                         ["initial_velocity must be a function"]),
    "walls named only as None": (lambda: Walls(left=None, right=None),
                                 ["walls: left=None, right=None names no wall",
                                  "Walls(bottom='no-slip', top='no-slip')"]),
    "walls unknown kind": (lambda: Walls(left="sticky"),
                           ["walls: left", "'no-slip'", "'free-slip'", "'sticky'"]),
    "walls normal velocity": (lambda: Walls(velocity={"bottom": (0.0, 1.0)}),
                              ["velocity['bottom']", "normal to the wall"]),
    "walls velocity without wall": (lambda: Walls(bottom="no-slip", velocity={"top": (1, 0)}),
                                    ["velocity given for side 'top'", "no wall"]),
    "walls velocity not a vector": (lambda: Walls(velocity={"top": (1.0,)}),
                                    ["velocity['top'] must be a finite 2-vector"]),
    "gravity scalar": (lambda: Gravity(5.0), ["gravity: g must be a 2-vector", "5.0"]),
    "gravity 4-vector": (lambda: Gravity((0.0, 0.0, -9.81, 1.0)), ["g must be a 2-vector",
                                                                  "or a 3-vector"]),
    "gravity 3-vector in 2D": (lambda: scene(physics=[Gravity((0.0, 0.0, -9.81))]),
                               ["gravity", "3 components in a 2D scene"]),
    "gravity text": (lambda: Gravity("down"), ["g must be a 2-vector", "'down'"]),
    "gravity nan": (lambda: Gravity((float("nan"), 0.0)), ["g[0] must be finite"]),
    "shifting alpha high": (lambda: Shifting(alpha=0.7), ["shifting: alpha = 0.7", "(0, 0.5]"]),
    "shifting alpha zero": (lambda: Shifting(alpha=0.0), ["alpha = 0", "(0, 0.5]"]),
    "shifting alpha of fickian": (lambda: Shifting(kind="fickian", alpha=0.1),
                                  ["alpha is the coefficient of kind='xu'", "takes A"]),
    "shifting A of xu": (lambda: Shifting(A=3.0), ["A is the coefficient of kind='fickian'"]),
    "shifting kind": (lambda: Shifting(kind="magic"), ["kind must be 'xu' or 'fickian'"]),
    "shifting fraction": (lambda: Shifting(max_fraction=2), ["max_fraction = 2"]),
    "periodic axis": (lambda: Periodic("w"), ["each axis is one of 'x', 'y' or 'z'", "'w'"]),
    "periodic z in 2D": (lambda: scene(boundaries=[Periodic("x", "y", "z")]),
                         ["periodic: axis 'z' needs a 3D domain"]),
    "periodic no axis": (lambda: Periodic(), ["name at least one axis"]),
    "periodic too short": (lambda: Scene(domain=Box(0.9, 1.0), dx=0.1,
                                         fluids=[Fluid("w", rho=1.0)],
                                         boundaries=[Periodic("x"),
                                                     Walls(bottom="no-slip", top="no-slip")]),
                           ["x-axis holds 9 particles", "at least 10"]),
    "box width": (lambda: Box(-1.0, 1.0), ["Box width must be a positive"]),
    "circle radius": (lambda: Circle((0, 0), 0.0), ["Circle radius must be positive"]),
    "circle radius text": (lambda: Circle((0, 0), "big"), ["Circle radius must be positive",
                                                           "'big'"]),
    "circle with a 3D center": (lambda: Circle((0.02, 0.02, 0.02), 0.01),
                                ["Circle: center must be 2 finite numbers",
                                 "(0.02, 0.02, 0.02)"]),
    "ellipse with a 3D center": (lambda: Ellipse((0.5, 0.5, 0.5), 0.2, 0.1),
                                 ["Ellipse: center must be 2 finite numbers"]),
    "union with a number": (lambda: Circle((0, 0), 1.0) | 3,
                            ["Circle | 3: both sides must be shapes", "got int"]),
    "intersection with None": (lambda: Circle((0, 0), 1.0) & None,
                               ["Circle & None: both sides must be shapes"]),
    "fluid name a number": (lambda: Fluid(5, rho=1.0), ["Fluid: name must be a non-empty "
                                                        "string", "got 5"]),
    "fluid name empty": (lambda: Fluid("", rho=1.0), ["Fluid: name must be a non-empty"]),
    "fluid not a Fluid": (lambda: scene(fluids=[1]), ["Scene: fluids must be Fluid(...) "
                                                       "entries, got 1"]),
    "simulation of no scene": (lambda: Simulation(None), ["Simulation: scene must be a Scene"]),
    "pressure reference on a periodic side": (
        lambda: scene(boundaries=[Periodic("x"), Walls(bottom="no-slip", top="no-slip")],
                      pressure_reference="left"),
        ["pressure_reference = 'left' is a periodic side"]),
    "initial velocity overflowing": (
        lambda: Simulation(scene(initial_velocity=lambda x: np.full_like(x, 1e300))),
        ["initial_velocity gives speeds up to 1e+300 m/s, out of range"]),
    "simulation of a name": (lambda: Simulation("laplace"),
                             ["Simulation: scene must be a Scene", "'laplace'"]),
}


@pytest.mark.parametrize("name", list(CASES))
def test_bad_input_raises_naming_the_parameter(name):
    make, fragments = CASES[name]
    with pytest.raises(ValueError) as e:
        make()
    msg = str(e.value)
    for frag in fragments:
        assert frag in msg, f"{frag!r} not in {msg!r}"


@pytest.mark.parametrize("t_end", ["0.001", True])
def test_run_rejects_a_t_end_that_is_no_number(t_end):
    with pytest.raises(ValueError, match=r"run: t_end must be a number of seconds"):
        Simulation(scene()).run(t_end=t_end)


@pytest.mark.parametrize("t_end", [0.0, -1.0, float("nan"), float("inf")])
def test_run_rejects_bad_t_end(t_end):
    sim = Simulation(scene())
    with pytest.raises(ValueError, match=r"run: t_end = .* must be finite and after the "
                                         r"current time 0"):
        sim.run(t_end=t_end)
    assert sim.state.step == 0


def test_run_rejects_t_end_before_current_time(tmp_path):
    sim = Simulation(scene())
    sim.run(t_end=0.02, out=tmp_path / "a.nc")
    with pytest.raises(ValueError, match=re.escape("after the current time 0.02")):
        sim.run(t_end=0.01)


@pytest.mark.parametrize("kw, frag", [({"output_every": 0.0}, "output_every = 0.0"),
                                      ({"output_every": -1.0}, "output_every = -1.0"),
                                      ({"output_every": "0.01"}, "output_every must be a "
                                                                 "number of seconds"),
                                      ({"max_steps": 0}, "max_steps = 0"),
                                      ({"max_steps": 1.5}, "max_steps = 1.5 must be a whole"),
                                      ({"max_steps": True}, "max_steps = True"),
                                      ({"out": 5}, "out must be a file path")])
def test_run_rejects_bad_output_arguments(kw, frag):
    with pytest.raises(ValueError, match=re.escape(frag)):
        Simulation(scene()).run(t_end=0.1, **kw)


def test_fluid_at_rest_without_any_time_limit():
    sim = Simulation(scene(dt_max=None))
    with pytest.raises(ValueError, match="no time-step limit applies"):
        sim.run(t_end=0.1)


def test_region_holding_no_particle_raises_at_the_scene():
    with pytest.raises(ValueError, match="Fluid 'oil': its region holds no particle"):
        scene(fluids=two_fluids(Circle((0.5, 0.5), 0.01)))


def test_overlapping_regions_are_refused():
    fluids = [Fluid("water", rho=1000.0), Fluid("oil", rho=800.0, region=Circle((0.5, 0.5), 0.3)),
              Fluid("air", rho=1.0, region=Circle((0.5, 0.5), 0.15))]
    with pytest.raises(ValueError, match=r"Fluid 'air': its region overlaps that of Fluid "
                                         r"'oil' \(\d+ particles in both\).*outer & ~inner"):
        scene(fluids=fluids)
    # the region algebra the message points to is accepted
    fluids[1] = Fluid("oil", rho=800.0, region=Circle((0.5, 0.5), 0.3) & ~Circle((0.5, 0.5), 0.15))
    assert len(scene(fluids=fluids).fluids) == 3


@pytest.mark.parametrize("value", [True, "1000"])
def test_a_flag_or_a_string_is_no_density(value):
    with pytest.raises(ValueError, match=r"Fluid 'w': rho must be a number \(0, inf\), got"):
        Fluid("w", rho=value)


def test_initial_velocity_of_wrong_shape():
    sc = scene(initial_velocity=lambda x: np.zeros((3, 2)))
    with pytest.raises(ValueError, match=r"initial_velocity must return an array of shape "
                                         r"\(100, 2\) \(one velocity per fluid particle\), "
                                         r"got \(3, 2\)"):
        Simulation(sc)


def test_initial_velocity_that_is_not_finite_says_so():
    def v0(x):
        v = np.zeros_like(x)
        v[:7, 0] = np.nan
        return v

    with pytest.raises(ValueError, match=r"initial_velocity must return finite values; 7 of "
                                         r"the 100 velocities are NaN or infinite"):
        Simulation(scene(initial_velocity=v0))


def test_valid_scene_is_accepted():
    sc = scene(physics=[Gravity((0.0, -1.0))],
               fluids=two_fluids(Circle((0.5, 0.5), 0.2)))
    assert sc.counts == (10, 10)
    assert sc.h == pytest.approx(0.16)
    assert sc.plugin_names == ["gravity", "walls", "shifting"]
    assert sc.plugin("walls") is not None and sc.plugin("viscosity") is None


def test_intersection_inside_domain_is_accepted():
    region = Box(5.0, 5.0, origin=(-2.0, -2.0)) & Box(0.4, 0.4, origin=(0.3, 0.3))
    sc = scene(fluids=two_fluids(region))
    assert sc.fluids[1].region is region


def test_walls_normal_velocity_message_is_plain():
    with pytest.raises(ValueError) as e:
        Walls(velocity={"bottom": (0.0, 1.0)})
    assert "np.float64" not in str(e.value)
    assert "(0.0, 1.0)" in str(e.value)


def test_surface_tension_spread_is_checked():
    from sphframe.plugins import SurfaceTension

    with pytest.raises(ValueError, match="surface_tension: spread must be one of"):
        SurfaceTension(1.0, spread="wide")
