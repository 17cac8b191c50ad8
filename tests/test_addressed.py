"""The arrays of a run reached by address (auvsim.core.addressed): each reader gives back the
array of its row (the same memory: a write through it is seen by the owner), an array the table
cannot hold is refused naming its row, and the fused step's table holds the step's own arrays."""

from __future__ import annotations

import numpy as np
import pytest

from auvsim.core import addressed as at
from auvsim.core.jit import kernel


@kernel
def _touch(T):
    """Read and write each row through its reader; returns the sum of what was read."""
    a, b, c = at.f64(T, 0), at.f64_2(T, 1), at.i64(T, 2)
    d, e, f = at.i64_2(T, 3), at.i32(T, 4), at.i16(T, 5)
    s = a[1] + b[1, 2] + c[0] + d[1, 0] + e[2] + f[0]
    a[0], b[0, 1], c[1], d[0, 1], e[0], f[1] = 1.5, 2.5, 7, 9, 11, 13
    return s, a.shape[0], b.shape[0], b.shape[1], d.shape[1]


def test_every_reader_is_a_view_of_its_row():
    a, b = np.arange(4.0), np.arange(6.0).reshape(2, 3)
    c, d = np.arange(3, dtype=np.int64), np.arange(8, dtype=np.int64).reshape(4, 2)
    e, f = np.arange(3, dtype=np.int32), np.arange(2, dtype=np.int16)
    table = at.ArrayTable((a, b, c, d, e, f), ("f64", "f64", "i64", "i64", "i32", "i16"))
    s, na, nb0, nb1, nd1 = _touch(table.table)
    assert s == 1.0 + 5.0 + 0 + 2 + 2 + 0
    assert (na, nb0, nb1, nd1) == (4, 2, 3, 2)
    assert a[0] == 1.5 and b[0, 1] == 2.5 and c[1] == 7 and d[0, 1] == 9 and e[0] == 11 and f[1] == 13
    assert table.arrays[0] is a  # kept alive by the table


@pytest.mark.parametrize(
    "array, kind, what",
    [
        (np.zeros(3, dtype=np.float32), "f64", "float32"),
        (np.zeros((4, 4))[:, ::2], "f64", "C-contiguous False"),
        (np.zeros((2, 2, 2)), "f64", "shape (2, 2, 2)"),
        (np.zeros(2), "i64", "float64"),
    ],
)
def test_an_array_the_table_cannot_hold_is_refused_naming_its_row(array, kind, what):
    with pytest.raises(ValueError, match=r"row 1: a C-contiguous") as err:
        at.ArrayTable((np.zeros(1), array), ("f64", kind))
    assert what in str(err.value)


def test_the_fused_steps_table_holds_the_steps_arrays():
    from small_scenario import BASE

    from auvsim.loop import control_step as cs
    from auvsim.loop.simulate import compiled_form, simulate
    from auvsim.loop.system import build
    from auvsim.scenario import scenario_from_dict

    sys_ = build(scenario_from_dict(dict(BASE, duration_s=1.0), "test"))
    tr = simulate(sys_)
    ctrl, ekf = sys_.controller, sys_.ekf
    fs = cs.FusedStep(compiled_form(ctrl), compiled_form(ekf), ekf, ekf.x, cs.control_records(tr), tr.est_flags)
    T = fs._table.table
    assert list(fs._arrays) == list(cs.ROWS)
    for j, name in enumerate(cs.ROWS):
        assert T[j, 0] == fs._arrays[name].ctypes.data, name
    assert T[cs.RW.x_hat, 0] == ekf.x.ctypes.data and T[cs.RW.cov, 0] == ekf.cov.ctypes.data
