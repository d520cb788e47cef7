"""The example plugin package installs and is found through its entry point."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "examples" / "plugin_package"

SCRIPT = r"""
import json, numpy as np
import sphframe
from sphframe import Box, Fluid, Scene, Simulation
from sphframe.plugins import Walls
assert "trap" in sphframe.known_plugins()
k, rho = 1.0, 1000.0   # the trap by name: default k = 1 s-2
sc = Scene(domain=Box(1.0, 1.0), dx=0.05, fluids=[Fluid("w", rho=rho, mu=10.0)],
           physics=["viscosity", "trap"], boundaries=[Walls()], pressure_reference="top")
ds = Simulation(sc).run(0.5, 0.25)
x = ds.position.values[-1]; p = ds.pressure.values[-1]
r2 = ((x - 0.5) ** 2).sum(axis=1)
exact = -0.5 * rho * k * r2
err = np.abs((p - p.mean()) - (exact - exact.mean())).max() / np.abs(exact).max()
vmax = float(np.abs(ds.velocity.values).max())
print(json.dumps({"plugins": ds.attrs["plugin_names"], "vmax": vmax,
                  "p_err": float(err), "has_field": "trap_distance" in ds,
                  "energy": float(ds.trap_energy.values[-1])}))
"""


@pytest.fixture(scope="module")
def installed():
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                        str(PKG)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.fail(f"installing the example plugin package failed:\n{r.stderr[-2000:]}")
    yield
    subprocess.run([sys.executable, "-m", "pip", "uninstall", "--quiet", "-y", "sphframe-trap"],
                   capture_output=True)


def test_entry_point_plugin_runs_by_name(installed):
    r = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert "trap" in out["plugins"].split()
    assert out["has_field"]
    # a trap force is a gradient: the fluid stays at rest and the pressure takes the
    # trap's potential, p = -rho k r^2 / 2 + C
    # (up to the discretisation error of a quadratic pressure; the trap's velocity
    # scale is sqrt(k) L = 1 m/s)
    assert out["vmax"] < 1e-2, out
    assert out["p_err"] < 0.05, out
    assert out["energy"] > 0
