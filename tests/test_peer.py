"""benchmarks/peer.py: its error measure, its sphframe run's JSON line, and what it says when
PySPH cannot be run (no timing asserted; PySPH itself is not needed)."""

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sphframe.cases.taylor_green import tg_velocity

ROOT = Path(__file__).resolve().parents[1]
PEER = ROOT / "benchmarks" / "peer.py"


def _peer_module():
    spec = importlib.util.spec_from_file_location("peer", PEER)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_peer_error_measure_is_the_relative_l1_of_the_speed_against_the_case_solution():
    peer = _peer_module()
    rng = np.random.default_rng(3)
    xy = rng.random((500, 2))
    t = 0.5
    # the exact field peer.py uses for both codes is sphframe's case solution at Re 100
    u, v = peer.exact_velocity(xy[:, 0], xy[:, 1], t)
    np.testing.assert_allclose(np.column_stack([u, v]), tg_velocity(xy, t, nu=0.01),
                               rtol=0, atol=1e-14)
    assert peer.l1_error(xy[:, 0], xy[:, 1], u, v, t) == pytest.approx(0.0, abs=1e-14)
    assert peer.l1_error(xy[:, 0], xy[:, 1], 1.1 * u, 1.1 * v, t) == pytest.approx(0.1)
    # a rotation of the velocity keeps its magnitude: not an error of this measure
    assert peer.l1_error(xy[:, 0], xy[:, 1], -v, u, t) == pytest.approx(0.0, abs=1e-14)


def test_peer_sphframe_run_prints_the_fields_of_one_run():
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    out = subprocess.run([sys.executable, str(PEER), "--_child", "sphframe", "12", "0.05"],
                         capture_output=True, text=True, env=env, check=True, timeout=600)
    r = json.loads(out.stdout.strip().splitlines()[-1])
    for key in ("code", "nx", "n_particles", "n_steps", "wall_s", "particle_steps_per_s",
                "l1_error"):
        assert key in r, key
    assert r["code"] == "sphframe" and r["nx"] == 12 and r["n_particles"] == 144
    assert r["t"] == pytest.approx(0.05) and r["n_steps"] >= 1
    assert r["particle_steps_per_s"] == pytest.approx(144 * r["n_steps"] / r["wall_s"],
                                                      rel=1e-3)
    assert 0 < r["l1_error"] < 0.1


def test_peer_says_how_to_install_pysph_when_its_interpreter_does_not_exist(tmp_path):
    missing = str(tmp_path / "no-such-python")
    out = subprocess.run([sys.executable, str(PEER), "--pysph-python", missing],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and out.stdout == ""
    assert f"PySPH is not importable from {missing}" in out.stderr
    assert "pip install pysph" in out.stderr and "Traceback" not in out.stderr


@pytest.mark.skipif(importlib.util.find_spec("pysph") is not None,
                    reason="PySPH is installed in this interpreter")
def test_peer_says_how_to_install_pysph_when_it_is_not_importable():
    out = subprocess.run([sys.executable, str(PEER), "--nx", "20"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and out.stdout == ""
    assert "PySPH is not importable" in out.stderr and "No module named" in out.stderr
    assert "--pysph-python" in out.stderr and "Traceback" not in out.stderr


@pytest.mark.parametrize("args, needle", [(["--repeat", "0"], "--repeat = 0"),
                                          (["--nx", "5"], "--nx = 5"),
                                          (["--t-end", "0"], "--t-end = 0.0")])
def test_peer_rejects_bad_options_before_running(args, needle):
    out = subprocess.run([sys.executable, str(PEER), *args],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and needle in out.stderr, out.stderr
