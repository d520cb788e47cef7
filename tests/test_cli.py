"""The command line: list, validate (JSON lines), run (history), bad input."""

from __future__ import annotations

import json

import pytest

import sphframe
from sphframe.cli import main


def test_list_names_every_case(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in ("couette", "poiseuille", "taylor-green", "hydrostatic", "laplace",
                 "laplace-sweep", "square-drop"):
        assert name in out


def test_validate_prints_passing_json_line(capsys):
    assert main(["validate", "hydrostatic", "--nx", "16", "--json"]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    keys = {"case", "nx", "n_particles", "n_steps", "wall_s", "metric", "value", "reference",
            "rel_error", "passed"}
    assert keys <= set(line)
    assert line["case"] == "hydrostatic" and line["nx"] == 16 and line["passed"] is True
    assert line["n_particles"] == 256


def test_validate_by_dx_matches_nx(capsys):
    assert main(["validate", "hydrostatic", "--dx", "0.0625"]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["nx"] == 16


def test_run_writes_history(tmp_path, capsys):
    out = tmp_path / "c.nc"
    assert main(["run", "couette", "--nx", "16", "--t-end", "0.02", "--out", str(out),
                 "--quiet"]) == 0
    ds = sphframe.open_history(out)
    assert float(ds.time[-1]) == pytest.approx(0.02)
    ds.close()


@pytest.mark.parametrize("argv, needle", [
    (["validate", "nope"], "unknown case 'nope'"),
    (["validate", "couette", "--nx", "4"], "nx = 4 is out of range"),
    (["validate", "couette", "--dx", "0.07"], "does not divide"),
    (["run", "couette", "--param", "oops"], "NAME=VALUE"),
])
def test_bad_input_is_a_clear_error(argv, needle, capsys):
    assert main(argv) == 2
    assert needle in capsys.readouterr().err


def test_progress_bar_reports_step_dt_and_limit(capsys):
    from sphframe import Simulation, cases

    sim = Simulation(cases.get("couette").scene(16))
    sim.run(0.05, progress=True)
    err = capsys.readouterr().err
    assert "step" in err and "dt" in err and "viscosity" in err
    sim2 = Simulation(cases.get("couette").scene(16))
    sim2.run(0.01, progress=False)
    assert capsys.readouterr().err == ""


def test_run_summary_after_restart_counts_only_this_runs_steps(tmp_path, capsys):
    out = tmp_path / "c.nc"
    assert main(["run", "couette", "--nx", "16", "--t-end", "0.1", "--out", str(out),
                 "--quiet"]) == 0
    first = capsys.readouterr().out
    n1 = int(first.split(" steps to t")[0].rsplit(" ", 1)[1])
    assert main(["run", "couette", "--nx", "16", "--t-end", "0.2", "--restart", str(out),
                 "--quiet"]) == 0
    line = capsys.readouterr().out
    with sphframe.open_history(out) as ds:
        total = int(ds.step.values[-1])
        assert int(ds.step.values[list(ds.time.values).index(0.1)]) == n1
    n2 = int(line.split(" steps from t = 0.1 s to t = 0.2 s")[0].rsplit(" ", 1)[1])
    assert n1 > 0 and n2 == total - n1
    particles = int(line.split(" particles")[0].rsplit(" ", 1)[1])
    rate = float(line.split("(")[1].split(" particle-steps/s")[0])
    wall = float(line.split(" s (")[0].rsplit(" ", 1)[1])
    # the line rounds the rate to 3 figures and the wall time to 0.01 s
    assert rate == pytest.approx(n2 * particles / wall, rel=0.006 + 0.006 / wall)


def test_list_names_the_schemes(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "schemes (--scheme NAME; default balanced)" in out
    for name in ("balanced", "ipc2", "paper"):
        assert f"  {name} " in out


def test_validate_and_run_take_a_scheme(tmp_path, capsys):
    assert main(["validate", "hydrostatic", "--nx", "16", "--scheme", "ipc2"]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["scheme"] == "ipc2" and line["passed"] is True
    out = tmp_path / "c.nc"
    assert main(["run", "couette", "--nx", "16", "--t-end", "0.02", "--out", str(out),
                 "--quiet", "--scheme", "paper", "--cfl", "0.2"]) == 0
    assert "couette [paper]:" in capsys.readouterr().out
    ds = sphframe.open_history(out)
    assert ds.attrs["scheme"] == "paper"
    ds.close()
    assert main(["validate", "couette", "--scheme", "rk4"]) == 2
    assert "unknown scheme 'rk4'; schemes: balanced, ipc2, paper" in capsys.readouterr().err


def test_accuracy_compares_schemes(tmp_path, capsys):
    """Two schemes over two resolutions and three halving steps: a CSV with the rows and
    the observed orders; Couette's transient is viscous, where ipc2 is second order in
    time (measured 2.03) and balanced first (1.00)."""
    import csv

    prefix = tmp_path / "acc"
    assert main(["accuracy", "couette", "--scheme", "balanced", "ipc2", "--nx", "16", "20",
                 "--out", str(prefix)]) == 0
    rows = list(csv.DictReader(open(f"{prefix}.csv")))
    assert [(r["scheme"], r["kind"]) for r in rows] == (
        [("balanced", "space")] * 2 + [("balanced", "time")] * 3
        + [("ipc2", "space")] * 2 + [("ipc2", "time")] * 3)
    order = {r["scheme"]: float(r["order"]) for r in rows if r["kind"] == "time"
             and r["order"] != "nan"}
    assert 0.8 < order["balanced"] < 1.2 and 1.8 < order["ipc2"] < 2.3, order
    dts = [float(r["dt_fixed"]) for r in rows if r["kind"] == "time"][:3]
    assert dts[1] == pytest.approx(dts[0] / 2) and dts[2] == pytest.approx(dts[0] / 4)
    assert "order" in capsys.readouterr().out


def test_param_values_true_and_false_in_any_case():
    from sphframe.cli import _params

    assert _params(["shifting=False", "field=TRUE", "re=50", "extra_physics=[\"gravity\"]",
                    "mean=path"]) == {"shifting": False, "field": True, "re": 50,
                                      "extra_physics": ["gravity"], "mean": "path"}


@pytest.mark.parametrize("command,out", [
    (["accuracy", "couette", "--nx", "10", "14"], "d"),
    (["sweep", "poiseuille", "--param", "force=4,8", "--synchronous"], "d.nc")])
def test_a_study_refuses_an_output_it_could_not_write_before_running(command, out, tmp_path,
                                                                     capsys):
    (tmp_path / "d.csv").mkdir()
    (tmp_path / "d.nc").mkdir()
    assert main([*command, "--out", str(tmp_path / out), "--threads", "1"]) == 2
    assert "is a directory" in capsys.readouterr().err
    assert main([*command, "--out", str(tmp_path / "missing" / "x"), "--threads", "1"]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_run_adds_a_configured_plugin_and_names_a_wrong_parameter(tmp_path, capsys):
    """--plugin takes a name or JSON ["name", {parameters}] (a third-party plugin with
    parameters runs in any case from the command line); a parameter the plugin does not
    take is one line naming it and what it takes."""
    from sphframe import open_history

    out = tmp_path / "a.nc"
    assert main(["run", "couette", "--nx", "16", "--t-end", "0.005", "--quiet", "--out",
                 str(out), "--plugin", '["gravity", {"g": [0.0, -2.0]}]']) == 0
    with open_history(out) as ds:
        assert json.loads(ds.attrs["plugins"])["gravity"]["g"] == [0.0, -2.0]
    capsys.readouterr()
    assert main(["run", "couette", "--nx", "16", "--t-end", "0.005", "--quiet", "--out",
                 str(tmp_path / "b.nc"), "--plugin", '["gravity", {"gee": 1}]']) == 2
    err = capsys.readouterr().err
    assert "plugin 'gravity' takes no parameter gee; its parameters: g" in err
    assert err.count("\n") == 1
    assert main(["run", "couette", "--nx", "16", "--quiet", "--plugin", "[gravity]"]) == 2
    assert "is not valid JSON" in capsys.readouterr().err


@pytest.mark.parametrize("signal_exc, code", [("KeyboardInterrupt", 130), ("Terminated", 143)])
def test_an_interrupt_wrapped_twice_by_numba_exits_as_an_interrupt(signal_exc, code,
                                                                  monkeypatch, capsys):
    """A signal while numba loads a kernel from its cache (start-up) comes back as a
    SystemError whose context is another SystemError around the interrupt: one line and
    130 / 143, not a traceback and exit 1."""
    import sphframe.cli as cli
    from sphframe.interrupt import Terminated

    exc_class = Terminated if signal_exc == "Terminated" else KeyboardInterrupt

    def wrapped(args):
        try:
            try:
                raise exc_class()
            except KeyboardInterrupt:
                raise SystemError("_numba_unpickle returned a result with an "  # noqa: B904
                                  "exception set")                        # (as numba does)
        except SystemError:
            raise SystemError("CPUDispatcher(_kernel_values) returned a "  # noqa: B904
                              "result with an exception set")

    monkeypatch.setattr(cli, "cmd_list", wrapped)
    assert main(["list"]) == code
    assert capsys.readouterr().err == "sphframe: interrupted\n"


def test_an_empty_out_is_refused(capsys):
    assert main(["run", "couette", "--nx", "16", "--quiet", "--out", ""]) == 2
    assert "--out is empty" in capsys.readouterr().err
