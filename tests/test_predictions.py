"""Stored predictions (issue 23, item 3): ``output: {predictions: true}`` records each step's plan,
the planned inputs and the predicted states over the horizon, in the run file and through
``open_run``; recording them changes no other number; the report's transient view draws the fan."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
TIMING = ("solver/solve_time_s", "step_time_s", "solve_time")


def _scenario(tmp_path, model: str, predictions: bool, name: str) -> Path:
    text = (
        (ROOT / "scenarios" / "paper" / "fig6_ltv_sdw_50m.yaml")
        .read_text()
        .replace("duration_s: 250", "duration_s: 16")
    )
    text = text.replace("model: ltv", f"model: {model}")
    if predictions:
        text = text.replace("\ncontroller:", "\noutput: {predictions: true}\ncontroller:")
    p = tmp_path / f"{name}.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("model", ["ltv", "lti"])
def test_the_plan_is_recorded_and_changes_nothing_else(cli, tmp_path, model):
    with_, without = _scenario(tmp_path, model, True, "with"), _scenario(tmp_path, model, False, "without")
    for sp in (with_, without):
        res = cli("run", sp, "-o", sp.with_suffix(".h5"), "-q")
        assert res.exit_code == 0, res.stderr
    with h5py.File(with_.with_suffix(".h5")) as a, h5py.File(without.with_suffix(".h5")) as b:
        assert "prediction" not in b
        beta, state = a["prediction/beta_rad"][()], a["prediction/state"][()]
        n = a["time_s"].shape[0]
        assert beta.shape == (n, 30) and state.shape == (n, 30, 6)
        assert a["prediction/beta_rad"].attrs["units"] == "rad"
        assert a["prediction/state"].attrs["units"] == "m/s,m/s,rad/s,rad,m,rad/s"
        assert list(a["horizon_step"][()]) == list(range(1, 31))
        solved = a["solver/status"][()] == 1
        np.testing.assert_array_equal(beta[solved, 0], a["control/beta_rad"][()][solved])  # the applied move
        assert np.all(np.abs(beta[solved]) <= 0.5 + 1e-12) and np.isfinite(state[solved]).all()
        for name, d in b.items():  # every dataset of the run without predictions, bit for bit
            if isinstance(d, h5py.Dataset) and name not in TIMING:
                assert np.array_equal(d[()], a[name][()], equal_nan=d.dtype.kind == "f"), name
        for name in ("plant/state", "control/beta_rad", "estimate/state"):
            assert np.array_equal(a[name][()], b[name][()], equal_nan=True), name


def test_the_predicted_states_are_the_internal_models():
    """One step ahead, the plan's predicted state is the LTV internal model's: the Euler step of the
    estimate at the linearisation point beta* (the shifted tail: the previous plan's second move)
    plus the step's Jacobian times the move about it, x1 = F(x_hat, beta*) + B (beta - beta*) (eqs.
    26-27), to rounding. (The linearisation's own error is not small where the plan flips: the
    reason for the chatter, which the fan shows.)"""
    from auvsim.loop.simulate import simulate
    from auvsim.loop.system import build
    from auvsim.scenario import load_with_origin

    sc = load_with_origin(ROOT / "scenarios" / "paper" / "fig6_ltv_sdw_50m.yaml").variant(
        {"duration_s": 16, "output.predictions": True}
    )
    sys_ = build(sc)
    tr = simulate(sys_)
    pb, ps = tr.predictions["beta_rad"], tr.predictions["state"]
    dyn, h = sys_.dyn_model, sc.dt_s
    checked = 0
    for k in range(1, tr.n):
        if tr.status[k] != 1 or tr.status[k - 1] != 1:
            continue
        b0 = pb[k - 1, 1]
        _, B = dyn.euler_jacobians(tr.estimate[k], b0, h)
        want = dyn.euler_step(tr.estimate[k], b0, h) + B * (pb[k, 0] - b0)
        np.testing.assert_allclose(ps[k, 0], want, rtol=1e-9, atol=1e-12, err_msg=f"step {k}")
        checked += 1
    assert checked > 50


def test_open_run_and_the_report_show_the_plan(cli, tmp_path):
    pytest.importorskip("xarray")
    import auvsim

    sp = _scenario(tmp_path, "ltv", True, "fan")
    out = sp.with_suffix(".h5")
    assert cli("run", sp, "-o", out, "-q").exit_code == 0
    r = auvsim.open_run(out)
    assert r["prediction_state"].dims == ("time_s", "horizon_step", "state_var")
    assert r["prediction_beta_rad"].dims == ("time_s", "horizon_step")
    assert list(r["horizon_step"].values[:3]) == [1, 2, 3]
    rep = cli("report", out, "-o", tmp_path / "rep", "--format", "md")
    assert rep.exit_code == 0, rep.stderr
    assert "plan fan" in (tmp_path / "rep" / "report.md").read_text()
