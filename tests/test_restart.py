"""Checkpoint and restart from the netCDF history."""

from __future__ import annotations

import numpy as np
import pytest

from sphframe import HistoryError, Simulation, cases, open_history


def couette_scene():
    return cases.get("couette").scene(16)


def test_restart_continues_like_an_uninterrupted_run(tmp_path):
    full = Simulation(couette_scene()).run(0.2, 0.05, out=tmp_path / "full.nc")
    part = tmp_path / "part.nc"
    Simulation(couette_scene()).run(0.1, 0.05, out=part)
    resumed = Simulation(couette_scene()).restart(part)
    assert resumed.state.t == pytest.approx(0.1)
    ds = resumed.run(0.2, 0.05, out=part)
    # one file with every record of both legs, at the same times as the full run
    np.testing.assert_allclose(ds.time.values, full.time.values, atol=1e-12)
    assert list(ds.step.values) == list(full.step.values)
    # same result to round-off and solver tolerance (summation order and the AMG
    # hierarchy differ after the restart)
    dv = np.abs(ds.velocity.values[-1] - full.velocity.values[-1]).max()
    dx = np.abs(ds.position.values[-1] - full.position.values[-1]).max()
    assert dv < 1e-10 and dx < 1e-10      # measured 2.7e-14 and 3.8e-15
    assert open_history(part).sizes["time"] == full.sizes["time"]


def test_restart_rejects_a_different_scene(tmp_path):
    out = tmp_path / "h.nc"
    Simulation(couette_scene()).run(0.01, out=out)
    other = Simulation(cases.get("couette").scene(20))
    with pytest.raises(HistoryError, match="particles"):
        other.restart(out)


def test_restart_from_truncated_file_is_a_clear_error(tmp_path):
    out = tmp_path / "h.nc"
    Simulation(couette_scene()).run(0.01, out=out)
    bad = tmp_path / "bad.nc"
    bad.write_bytes(out.read_bytes()[: out.stat().st_size // 2])
    with pytest.raises(HistoryError):
        Simulation(couette_scene()).restart(bad)
