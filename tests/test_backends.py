"""QP backends: PIQP (default) and DAQP solve the same condensed QPs to their tolerances, and a
failed DAQP solve falls back exactly as a failed PIQP solve does."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

pytest.importorskip("daqp")

from pathlib import Path  # noqa: E402

from auvsim.loop.simulate import simulate  # noqa: E402
from auvsim.loop.system import build  # noqa: E402
from auvsim.mpc.base import Status  # noqa: E402
from auvsim.scenario import scenario_from_dict  # noqa: E402
from auvsim.vehicle import ITH, trim_state  # noqa: E402

PAPER = Path(__file__).resolve().parents[1] / "scenarios" / "paper"


def _paper(stem, duration, **ctrl):
    d = yaml.safe_load(next(PAPER.glob(f"{stem}_*.yaml")).read_text())
    d["duration_s"] = duration
    d["controller"].update(ctrl)
    return scenario_from_dict(d, stem)


@pytest.mark.parametrize(
    "bounds", [{}, {"state_bounds": {"pitch_max_rad": 0.3}, "beta_rate_max_radps": 1.0}], ids=["box", "rows"]
)
def test_backends_give_the_same_plan(bounds):
    """One step from a spread of states, LTI and LTV, with box bounds only and with constraint
    rows (softened pitch bound, rate bound): both solvers at eps_abs 1e-10 give the same plan to
    1e-6 rad. (At the default 1e-8 PIQP's interior point stops up to 1.3e-5 rad from DAQP's
    active-set solution on one of these states, the slack weight 1e4 against a tracking weight
    of order 1; at 1e-11 the two agree to 1.4e-9.)"""
    rng = np.random.default_rng(3)
    for model in ("lti", "ltv"):
        for _ in range(5):
            x = trim_state(1.5)
            x[ITH] = rng.uniform(-0.4, 0.4)
            x[4] = rng.uniform(-60, 60)
            plans = {}
            for solver in ("piqp", "daqp"):
                ctrl = build(
                    _paper(
                        "fig5",
                        1.0,
                        model=model,
                        qp_solver=solver,
                        solver={"eps_abs": 1e-10, "eps_rel": 1e-11},
                        **bounds,
                    )
                ).controller
                info = ctrl.step(x.copy())
                assert info.status == Status.SOLVED, (solver, info.status)
                plans[solver] = ctrl.plan.copy()
            np.testing.assert_allclose(plans["daqp"], plans["piqp"], atol=1e-6)


def test_backends_give_the_same_closed_loop():
    """fig. 2 (LTI) for 60 s: the rudder of the two closed loops agrees to 1e-5 rad at every step."""
    tr = {s: simulate(build(_paper("fig2", 60.0, qp_solver=s))) for s in ("piqp", "daqp")}
    np.testing.assert_allclose(tr["daqp"].beta_rad, tr["piqp"].beta_rad, atol=1e-5)
    assert np.all(tr["daqp"].status == Status.SOLVED) and tr["daqp"].iterations.max() > 0


def test_a_failed_daqp_solve_falls_back_to_the_shifted_tail(monkeypatch):
    import auvsim.mpc.daqp_backend as db

    sysm = build(_paper("fig4", 1.0, qp_solver="daqp"))
    ctrl = sysm.controller
    x = trim_state(1.5)
    x[4] = 20.0
    ctrl.step(x.copy())
    prev = ctrl.plan.copy()
    monkeypatch.setattr(db, "_FLAGS", {})  # every exit flag unknown: NUMERICS
    info = ctrl.step(x.copy())
    assert info.status == Status.NUMERICS
    np.testing.assert_array_equal(ctrl.plan, np.clip(np.r_[prev[1:], 0.0], -0.5, 0.5))
    assert info.beta == ctrl.plan[0]


def test_qp_solver_is_a_scenario_key_and_a_sweep_axis(tmp_path):
    from typer.testing import CliRunner

    from auvsim.app.cli import app

    d = yaml.safe_load(next(PAPER.glob("fig2_*.yaml")).read_text())
    d["duration_s"] = 2
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(d))
    r = CliRunner().invoke(
        app,
        [
            "sweep",
            str(p),
            "--offsets",
            "10:20:10",
            "--set",
            "controller.qp_solver=piqp,daqp",
            "--workers",
            "1",
            "-q",
            "-o",
            str(tmp_path / "w.h5"),
        ],
    )
    assert r.exit_code == 0, r.output
    d["controller"]["qp_solver"] = "osqp"
    p.write_text(yaml.safe_dump(d))
    r = CliRunner().invoke(app, ["run", str(p), "-o", str(tmp_path / "x.h5")])
    assert r.exit_code == 2 and "controller.qp_solver" in r.output
