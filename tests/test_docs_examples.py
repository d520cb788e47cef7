"""The README's code blocks and the example scripts run and produce what they say."""

from __future__ import annotations

import re
import runpy
from pathlib import Path

import numpy as np
import pytest

import sphframe

ROOT = Path(__file__).resolve().parents[1]


def test_readme_code_blocks_run(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    assert len(blocks) >= 2
    ns: dict = {}
    for code in blocks:
        exec(compile(code, "README.md", "exec"), ns)
    out = capsys.readouterr().out.splitlines()
    # the first block prints the pressure jump of a drop with gamma / r = 1 Pa
    assert float(out[0]) == pytest.approx(1.0, abs=0.05)
    assert (tmp_path / "run.nc").exists()


@pytest.mark.parametrize("name, nc", [("couette", "couette.nc"), ("poiseuille", "poiseuille.nc"),
                                      ("hydrostatic", "hydrostatic.nc"),
                                      ("taylor_green", "taylor_green.nc"),
                                      ("laplace", "laplace.nc")])
def test_example_runs_and_writes_history(name, nc, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    runpy.run_path(str(ROOT / "examples" / f"{name}.py"), run_name="__main__")
    text = capsys.readouterr().out
    ds = sphframe.open_history(tmp_path / nc)
    assert ds.sizes["time"] >= 2 and np.all(np.isfinite(ds.velocity.values))
    ds.close()
    if name in ("couette", "poiseuille"):
        errs = [float(m) for m in re.findall(r"u_exact\|(?: / U)? = ([-+0-9.e]+)", text)]
        assert len(errs) == ds.sizes["time"] - 1 and max(errs) < 0.02, text
    if name == "hydrostatic":
        assert float(re.search(r"\(rho g H\) = ([-+0-9.e]+)", text).group(1)) < 1e-6


def test_ehd_example_deforms_prolate(tmp_path, monkeypatch, capsys):
    import sys

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", ["ehd_drop.py", "24", "0.03"])
    runpy.run_path(str(ROOT / "examples" / "ehd_drop.py"), run_name="__main__")
    text = capsys.readouterr().out
    d = [float(m) for m in re.findall(r"D_N = ([-+0-9.e]+)", text)]
    assert len(d) == 11 and d[0] == pytest.approx(0.0, abs=1e-9) and d[-1] > 0.002


@pytest.mark.parametrize("name, argv", [
    # the rise example draws streamlines (matplotlib's streamplot: ~8 s of the ~12 s)
    pytest.param("bubble_rise", ["16", "0.6"], marks=pytest.mark.slow),
    ("bubble_breakup", ["24", "0.8"])])
def test_bubble_examples_run_short(name, argv, tmp_path, monkeypatch, capsys):
    import sys

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [name, *argv])
    runpy.run_path(str(ROOT / "examples" / f"{name}.py"), run_name="__main__")
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("t* =")]
    assert len(lines) >= 3
    ds = sphframe.open_history(tmp_path / f"{name}.nc")
    # the bubble rises from rest and stays in one round-ish piece this early
    assert ds.drop_velocity_y.values[-1] > 0.1
    assert ds.circularity.values.min() > 0.95 and ds.bubble_pieces.values.max() == 1
    ds.close()


def test_readme_test_command_and_ci_install_the_same_packages():
    """The README's test command and ``.ci/run`` install the same packages (the heat plugin
    too, whose tests are in the default test paths) and both run ``pytest -q``."""
    text = (ROOT / "README.md").read_text()
    block = re.search(r"Run the tests:\n\n```bash\n(.*?)```", text, re.S).group(1)
    readme = set(re.findall(r"pip install (-e \S+)", block))
    ci = set(re.findall(r"pip install --quiet (-e \S+)", (ROOT / ".ci" / "run").read_text()))
    assert "-e examples/heat_plugin" in readme, readme
    assert readme == ci, (readme, ci)
    assert "pytest -q" in block
    import tomllib

    paths = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"][
        "ini_options"]["testpaths"]
    assert "examples/heat_plugin/tests" in paths
