"""Each recorded dataset is declared once (auvsim.loop.records): the trajectory's arrays, the
compiled writers' slots and the results file's datasets follow from the declaration.

A record added with one line (here in the middle of the declaration, so every arena offset
after it moves) is allocated in the trajectory, written to the file by ``auvsim run`` with its
units, long name, columns and dimension scales, and read back by the xarray reader; every other
dataset is bit for bit what it is without it.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from conftest import copy_paper

from auvsim.loop import records
from auvsim.loop.records import Record
from auvsim.vehicle.state import STATE_NAMES, STATE_UNITS


def _datasets(path):
    out = {}
    with h5py.File(path, "r") as f:

        def visit(name, obj):
            if (
                isinstance(obj, h5py.Dataset)
                and name not in ("solver/solve_time_s", "step_time_s", "solve_time")
                and not name.startswith("summary")
            ):
                out[name] = obj[()]

        f.visititems(visit)
    return out


def test_one_line_adds_a_dataset(cli, tmp_path, monkeypatch):
    sp = copy_paper("fig6_ltv_sdw_50m", tmp_path, duration_s=6)
    base = tmp_path / "base.h5"
    assert cli("run", sp, "-o", base, "-q").exit_code == 0

    extra = (
        Record("extra_m", "diagnostics/extra_m", "m", "a record added by the test"),
        Record("extra_state", "diagnostics/extra_state", records.STATE, "a state-shaped record", "state_var"),
    )
    i = [r.name for r in records.RECORDS].index("state") + 1
    monkeypatch.setattr(records, "RECORDS", records.RECORDS[:i] + extra + records.RECORDS[i:])  # the one line
    out = tmp_path / "extra.h5"
    assert cli("run", sp, "-o", out, "-q").exit_code == 0

    a, b = _datasets(base), _datasets(out)
    assert set(b) == set(a) | {"diagnostics/extra_m", "diagnostics/extra_state"}
    for name, v in a.items():
        np.testing.assert_array_equal(b[name], v, err_msg=name)  # nothing else moved
    n = len(a["time_s"])
    assert b["diagnostics/extra_m"].shape == (n,) and np.isnan(b["diagnostics/extra_m"]).all()
    assert b["diagnostics/extra_state"].shape == (n, 6)
    with h5py.File(out, "r") as f:
        d = f["diagnostics/extra_state"]
        assert d.attrs["units"] == ",".join(STATE_UNITS)
        assert d.attrs["long_name"] == "a state-shaped record"
        assert d.attrs["columns"] == ",".join(STATE_NAMES)
        assert [s.name for s in d.dims[0].values()] == ["/time_s"] and [s.name for s in d.dims[1].values()] == [
            "/state_var"
        ]
        assert f["diagnostics/extra_m"].attrs["units"] == "m"

    xr = pytest.importorskip("xarray")
    from auvsim.results.readers import open_run

    ds = open_run(out)
    assert isinstance(ds, xr.Dataset)
    assert ds["diagnostics_extra_state"].dims == ("time_s", "state_var")
    assert ds["diagnostics_extra_m"].attrs["long_name"] == "a record added by the test"


def test_the_writers_slots_follow_the_declaration():
    """The compiled writers reach their records by name: their slot tables come from the
    trajectory's arena, wherever the declaration puts them."""
    from auvsim.loop.between_steps import STATE_RECORDS
    from auvsim.loop.control_step import CONTROL_RECORDS
    from auvsim.loop.simulate import Trajectory

    names = [r.name for r in records.RECORDS]
    assert set(STATE_RECORDS) | set(CONTROL_RECORDS) <= set(names)
    assert len(set(names)) == len(names) and len({r.path for r in records.RECORDS}) == len(names)
    tr = Trajectory.allocate(7, ["altitude", "pitch"])
    table = tr.arena.slots(CONTROL_RECORDS)
    for i, name in enumerate(CONTROL_RECORDS):
        arr = getattr(tr, name)
        start = table[i, 0]
        assert np.shares_memory(arr, tr.arena.buf) and arr.shape == tuple(table[i, 1 : 1 + arr.ndim])
        arr.flat[0] = 123.0 + i
        assert tr.arena.buf[start] == 123.0 + i
    assert tr.measurement.shape == (7, 2) and tr.status.dtype == np.int16 and tr.est_flags.dtype == np.int8
