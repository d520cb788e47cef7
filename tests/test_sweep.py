"""Parameter sweeps on dask: one dataset over (parameters, time), failures kept apart."""

from __future__ import annotations

import re

import numpy as np
import pytest
import xarray as xr

import sphframe
from sphframe.cli import main
from sphframe.sweep import common_time_grid, parse_values, run_sweep

pytest.importorskip("distributed")


def test_parse_values():
    assert parse_values("0.5,2,5") == [0.5, 2, 5]
    assert parse_values("a, true") == ["a", True]
    with pytest.raises(ValueError, match="empty value"):
        parse_values("1,,2")


def test_cases_on_a_local_cluster_one_failing(tmp_path):
    """Two tiny couette-drop cases run on a 2-worker LocalCluster; gamma = -1 fails at scene
    construction and is reported with its error; the grid (gamma, t_star_end, time) holds
    the successful cases' diagnostics on the union of their output times."""
    out = tmp_path / "sw.nc"
    ds = run_sweep("couette-drop", {"gamma": [0.02, -1], "t_star_end": [0.05, 0.1]},
                   out=out, nx=40, fixed={"field": False}, workers=2, plots=False)
    assert ds["drop_deformation"].dims == ("gamma", "t_star_end", "time")
    assert ds.sizes["gamma"] == 2 and ds.sizes["t_star_end"] == 2
    st = ds["status"].sel(gamma=-1.0).values
    assert list(st) == ["failed", "failed"]
    assert all("gamma = -1 is out of range" in e for e in ds["error"].sel(gamma=-1.0).values)
    assert list(ds["status"].sel(gamma=0.02).values) == ["ok", "ok"]
    assert ds.attrs["n_failed"] == 2
    # t* = 0.05 -> t_end 0.025 s, records every t_end/10; t* = 0.1 -> 0.05 s every 0.005 s
    expect = np.union1d(np.linspace(0, 0.025, 11), np.linspace(0, 0.05, 11))
    np.testing.assert_allclose(ds.time.values, expect, atol=1e-12)
    # each value on the grid is the case's own record there; beyond its end, NaN
    for tse in (0.05, 0.1):
        path = str(ds["history"].sel(gamma=0.02, t_star_end=tse).values)
        h = sphframe.open_history(path)
        tc, dc = h.time.values, h.drop_deformation.values
        h.close()
        assert tc[-1] == pytest.approx(tse * 0.5)
        row = ds["drop_deformation"].sel(gamma=0.02, t_star_end=tse)
        got = row.sel(time=tc, method="nearest").values
        np.testing.assert_array_equal(got, dc)
        assert np.all(np.isnan(row.values[ds.time.values > tc[-1] * (1 + 1e-9)]))
    assert np.all(np.isnan(ds["drop_deformation"].sel(gamma=-1.0).values))
    back = xr.open_dataset(out)
    assert back["drop_deformation"].dims == ("gamma", "t_star_end", "time")
    assert str(back["status"].sel(gamma=-1.0, t_star_end=0.1).values) == "failed"
    back.close()


def test_time_grid_merges_round_off():
    rs = [{"grid": [0.0, 0.1, 0.2], "time": None}, {"grid": [0.0, 0.1 + 1e-15, 0.3],
                                                   "time": None}]
    np.testing.assert_allclose(common_time_grid(rs), [0.0, 0.1, 0.2, 0.3])


def test_cli_sweep_synchronous_with_reference_and_plots(tmp_path, capsys):
    out = tmp_path / "c.nc"
    rc = main(["sweep", "couette-drop", "--no-field", "--param", "gamma=0.02,-1",
               "--nx", "40", "--t-end", "0.0125", "--synchronous", "--reference",
               "gamma=0.04", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 1                                   # one case failed
    assert "failed -- ValueError: case couette-drop: gamma = -1" in text
    ds = xr.open_dataset(out)
    assert ds["drop_deformation"].dims == ("gamma", "time")
    assert list(ds["status"].values) == ["ok", "failed"]
    assert ds.attrs["reference_status"] == "ok"
    ref = sphframe.open_history(ds.attrs["reference_history"])
    np.testing.assert_array_equal(ds["reference_drop_deformation"].values,
                                  ref.drop_deformation.values)
    assert ref.attrs["scene"].count('"gamma": 0.04') == 1
    ref.close()
    ds.close()
    assert (tmp_path / "c-drop_deformation.png").exists()
    assert (tmp_path / "c-interfaces.png").exists()
    assert (tmp_path / "c-runs" / "couette-drop-gamma0.02.nc").exists()


def test_bad_sweep_input():
    with pytest.raises(ValueError, match="unknown case 'nope'"):
        run_sweep("nope", {"a": [1]})
    with pytest.raises(ValueError, match="repeats a value"):
        run_sweep("couette-drop", {"gamma": [0.02, 0.02]}, synchronous=True)
    with pytest.raises(ValueError, match="at least one parameter"):
        run_sweep("couette-drop", {}, synchronous=True)


@pytest.mark.parametrize("kw, needle", [
    ({"t_end": 0.0}, "sweep: t_end = 0.0 is out of range (0, inf)"),
    ({"t_end": float("nan")}, "sweep: t_end = nan is out of range"),
    ({"threads": 0}, "threads must be a whole number >= 1, got 0"),
])
def test_bad_run_settings_fail_before_any_run(kw, needle, tmp_path):
    out = tmp_path / "s.nc"
    with pytest.raises(ValueError, match=re.escape(needle)):
        run_sweep("couette-drop", {"gamma": [0.02]}, out=out, synchronous=True, **kw)
    assert not out.exists() and not (tmp_path / "s-runs").exists()


def test_runs_on_an_existing_scheduler(tmp_path):
    """A scheduler given by address is used as is (here an in-process cluster)."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=":0") as cluster:
        ds = run_sweep("couette-drop", {"gamma": [0.02]}, out=tmp_path / "s.nc", nx=40,
                       t_end=0.005, fixed={"field": False}, scheduler=cluster.scheduler_address,
                       plots=False)
        assert any(k.startswith("couette-drop") for k in cluster.scheduler.task_prefixes)
    assert list(ds["status"].values) == ["ok"]
    assert float(ds.time[-1]) == pytest.approx(0.005)


def test_unknown_sweep_parameter_fails_before_any_run(tmp_path):
    out = tmp_path / "s.nc"
    with pytest.raises(ValueError, match="has no parameter bogus"):
        run_sweep("couette-drop", {"gamma": [0.02]}, out=out, fixed={"bogus": 1},
                  synchronous=True)
    assert not out.exists() and not (tmp_path / "s-runs").exists()


def test_cli_sweep_exit_status_counts_a_failed_reference(tmp_path, capsys):
    rc = main(["sweep", "couette-drop", "--no-field", "--param", "gamma=0.02", "--nx", "40",
               "--t-end", "0.0125", "--synchronous", "--no-plots", "--reference",
               "gamma=-1", "--out", str(tmp_path / "r.nc")])
    assert rc == 1
    ds = xr.open_dataset(tmp_path / "r.nc")
    assert list(ds["status"].values) == ["ok"] and ds.attrs["reference_status"] == "failed"
    ds.close()


def test_a_sweep_without_a_drop_draws_no_empty_figures(tmp_path):
    run_sweep("taylor-green", {"re": [50.0]}, out=tmp_path / "tg.nc", nx=16, t_end=0.02,
              synchronous=True, plots=True)
    assert not list(tmp_path.glob("*.png"))


def test_the_gathered_grid_marks_each_cases_own_records():
    from sphframe.sweep import gather

    def result(v, times):
        return {"point": {"v": v}, "status": "ok", "error": "", "history": "", "wall_s": 1.0,
                "n_particles": 10, "n_steps": 5, "time": np.array(times),
                "grid": times, "scalars": {"q": np.array(times) * 10}, "units": {}}

    rs = [result(1.0, [0.0, 0.2, 0.4]), result(2.0, [0.0, 0.1, 0.3])]
    ds = gather("laplace", {"v": [1.0, 2.0]}, rs)
    assert ds.attrs["sphframe_version"] == sphframe.__version__ and "git_commit" in ds.attrs
    np.testing.assert_allclose(ds.time.values, [0.0, 0.1, 0.2, 0.3, 0.4])
    np.testing.assert_array_equal(ds.recorded.values, [[1, 0, 1, 0, 1], [1, 1, 0, 1, 0]])
    # interpolated between a case's records, NaN past its last
    np.testing.assert_allclose(ds.q.values[0], [0, 1, 2, 3, 4])
    np.testing.assert_allclose(ds.q.values[1][:4], [0, 1, 2, 3])
    assert np.isnan(ds.q.values[1][4])


WORKER_PROBE = """
import sphframe.cli  # as the console script's main module does: the spawned worker imports it

def task():
    import numba
    from numba.core import config
    numba.get_num_threads()           # the thread pool is launched
    config.reload_config()            # what numba does at every compilation
    return config.NUMBA_NUM_THREADS

if __name__ == "__main__":
    from sphframe.sweep import _client
    client, cluster = _client(None, 1)
    try:
        print("threads", client.submit(task).result())
    finally:
        client.close()
        cluster.close()
"""


def test_local_cluster_workers_compile_after_their_threads_started(tmp_path):
    """A spawned worker imports numba before the nanny sets its environment; a
    NUMBA_NUM_THREADS set there made numba refuse its next compilation once the threads
    ran (on an empty numba cache every case of a CLI sweep failed with 'Cannot set
    NUMBA_NUM_THREADS to a different value')."""
    import subprocess
    import sys

    script = tmp_path / "probe.py"
    script.write_text(WORKER_PROBE)
    res = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         timeout=300, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "threads" in res.stdout, res.stderr[-2000:]


def test_a_parameter_both_swept_and_fixed_is_refused_before_any_run(tmp_path):
    with pytest.raises(ValueError, match="sweep: gamma both swept and fixed"):
        run_sweep("laplace", {"gamma": [0.1, 0.2]}, fixed={"gamma": 0.3},
                  out=tmp_path / "s.nc", synchronous=True)
    with pytest.raises(ValueError, match="sweep: plot_t_star must be finite"):
        run_sweep("laplace", {"gamma": [0.1]}, out=tmp_path / "s.nc", synchronous=True,
                  plot_t_star=float("nan"))
    assert not (tmp_path / "s-runs").exists()


def test_a_study_runs_each_resolution_once():
    from sphframe import cases
    from sphframe.accuracy import resolutions

    with pytest.raises(ValueError, match=r"nx \[24, 24\] repeats a resolution"):
        resolutions(cases.get("laplace"), [24, 24])
