"""The open-loop controller (``controller: {model: open_loop, steps: [[t_s, input_rad], ...]}``):
a piecewise-constant rudder schedule, run end to end through ``auvsim run`` in-process.

The results file must hold the schedule exactly (the input of the last pair whose time is not
after the step's time, 0 before the first), every step "solved", and the vehicle must answer the
rudder as its physics says (positive beta pitches the nose down). Bad schedules are refused with
exit code 2 and a message naming ``controller.steps``, before anything is written.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
import yaml

from auvsim.vehicle import IQ, ITH

DT = 0.2
STEPS = [[0, 0.1], [5, -0.05], [12, 0.0]]


def scenario(steps=STEPS, estimator: str = "truth", **controller) -> dict:
    return {
        "name": "open-loop",
        "duration_s": 20,
        "dt_s": DT,
        "seed": 3,
        "initial": {"offset_m": 0.0},
        "reference": {"altitude_m": 50.0},
        "seafloor": {"model": "flat"},
        "estimator": {"kind": estimator},
        "controller": {"model": "open_loop", "steps": steps, **controller},
    }


def schedule(steps, time_s: np.ndarray) -> np.ndarray:
    """The step function of ``steps`` at ``time_s``: the input of the last pair at or before each time."""
    times = np.array([t for t, _ in steps], dtype=float)
    inputs = np.array([0.0] + [u for _, u in steps])
    return inputs[np.searchsorted(times, time_s + 1e-9 * DT, side="right")]


@pytest.fixture
def run(cli, write_scenario, tmp_path):
    """``run(data) -> h5py.File``: ``auvsim run -q`` on a scenario mapping; asserts exit 0."""

    def _run(data):
        scen = write_scenario(data)
        out = tmp_path / "out.h5"
        res = cli("run", scen, "-o", out, "-q", "--force")
        assert res.exit_code == 0, (res.stdout, res.stderr)
        return h5py.File(out)

    return _run


def test_the_rudder_follows_the_schedule_and_the_pitch_answers_it(run):
    with run(scenario()) as f:
        t = f["time_s"][:]
        beta = f["control/beta_rad"][:]
        status = f["solver/status"][:]
        theta = f["plant/state"][:, ITH]
        q = f["plant/state"][:, IQ]
        assert f.attrs["end_reason"] == "completed"
        assert np.isnan(f["control/input_weight"][:]).all()  # no input weight
        assert (f["solver/iterations"][:] == 0).all()
    assert len(t) == 100
    np.testing.assert_array_equal(beta, schedule(STEPS, t))
    assert beta[25] == -0.05 and beta[24] == 0.1 and beta[60] == 0.0  # the switches at 5 s and 12 s
    assert (status == 1).all()
    first, second = (t > 0) & (t <= 5.0), (t > 7.0) & (t <= 12.0)
    # positive beta pitches the nose down: theta falls the whole first segment, by a good margin
    assert np.all(np.diff(theta[t <= 5.0]) < 0) and theta[t == 5.0][0] < -0.3
    assert np.all(q[first] < 0)
    # after the sign change the pitch rate turns and the nose comes back up
    assert np.all(q[second] > 0)
    assert theta[t == 12.0][0] > theta.min() + 0.2
    # with the rudder at 0 the pitch rate dies out (the vehicle is pitch-stable)
    assert abs(q[-1]) < 0.01 and abs(q[-1]) < 0.1 * np.abs(q[second]).max()


def test_before_the_first_pair_the_input_is_zero(run):
    steps = [[2, 0.2], [6.4, -0.1]]
    with run(scenario(steps)) as f:
        t = f["time_s"][:]
        beta = f["control/beta_rad"][:]
        theta = f["plant/state"][:, ITH]
    np.testing.assert_array_equal(beta, schedule(steps, t))
    assert (beta[t < 2.0 - 1e-9] == 0.0).all() and beta[10] == 0.2 and beta[32] == -0.1
    assert np.abs(theta[t <= 2.0]).max() < 1e-12  # the trim holds while the rudder is at 0
    assert theta[t == 4.0][0] < -0.1


@pytest.mark.parametrize(
    "steps, words",
    [
        ([[0, 0.1], [5, 0.0], [3, -0.1]], "strictly increasing"),
        ([[0, 0.1], [5, 0.7]], "beta_max_rad"),
        ([], "at least one"),
        ([[0, 0.1], [5, 0.0, 1.0]], "3 numbers"),
        ([[-1, 0.1]], "negative"),
    ],
    ids=["unsorted", "beyond-beta-max", "empty", "three-numbers", "negative-time"],
)
def test_bad_schedules_are_refused_naming_controller_steps(cli, write_scenario, tmp_path, tmp_leftovers, steps, words):
    scen = write_scenario(scenario(steps))
    out = tmp_path / "out" / "bad.h5"
    res = cli("run", scen, "-o", out, "-q")
    assert res.exit_code == 2, (res.stdout, res.stderr)
    assert f"{scen}: controller.steps: " in res.stderr and words in res.stderr, res.stderr
    assert "Traceback" not in res.stdout + res.stderr
    assert not out.exists() and (not out.parent.exists() or not tmp_leftovers(out.parent))


def test_a_pair_that_is_not_two_finite_numbers_is_refused(cli, write_scenario):
    text = yaml.safe_dump(scenario([[0, 0.1]]), sort_keys=False).replace("- 0.1", "- .nan")
    assert ".nan" in text
    scen = write_scenario(text)
    res = cli("validate", scen)
    assert res.exit_code == 2 and f"{scen}: controller.steps." in res.stderr, (res.stdout, res.stderr)


def test_the_input_bound_is_the_specs_beta_max(cli, write_scenario):
    res = cli("validate", write_scenario(scenario([[0, 0.7]], beta_max_rad=0.8)))
    assert res.exit_code == 0, (res.stdout, res.stderr)


def test_the_ekf_runs_with_it(run):
    with run(scenario(estimator="ekf")) as f:
        t = f["time_s"][:]
        beta = f["control/beta_rad"][:]
        x_hat = f["estimate/state"][:]
        x = f["plant/state"][:]
        assert f.attrs["end_reason"] == "completed"
        assert (f["solver/status"][:] == 1).all()
    np.testing.assert_array_equal(beta, schedule(STEPS, t))
    assert np.isfinite(x_hat).all()
    assert np.abs(x_hat[-20:, ITH] - x[-20:, ITH]).max() < 0.05  # the filter tracks the pitch it is driven through
