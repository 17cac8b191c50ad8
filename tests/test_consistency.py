"""Estimator consistency (issue 22, item 5): the NEES of the states that carry noise, with their
full covariance block, and the verdict note of a run whose NEES leaves its band."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from auvsim.results.metrics import NEES_BAND_SHARE_MIN, consistency_figures

ROOT = Path(__file__).resolve().parent.parent


def test_the_block_nees_is_the_quadratic_form_of_the_block():
    from auvsim.estimation.algebra import nees_block

    rng = np.random.default_rng(2)
    M = rng.normal(size=(6, 6))
    cov = M @ M.T + 6 * np.eye(6)
    e = rng.normal(size=6)
    idx = np.array([3, 4, 5])
    want = e[idx] @ np.linalg.solve(cov[np.ix_(idx, idx)], e[idx])
    got = nees_block(e, cov, idx, np.zeros(3), np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(3))
    assert got == pytest.approx(want, rel=1e-12)
    assert np.isnan(
        nees_block(e, cov, np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0)), np.zeros(0))
    )


def test_the_states_that_carry_noise():
    """Default vehicle: x_f (the floor's noise), theta (theta_dot = q + x_f) and kappa (the
    altimeter); u, w, q are driven by the rudder the filter knows. The DSRV's restoring moment
    carries x_f into its pitch rate and heave, and theta_floor integrates x_f; its surge (constant)
    and its stern plane (driven by the known command) carry none."""
    from auvsim.estimation.setup import noise_states
    from auvsim.loop.system import build
    from auvsim.scenario import load_with_origin

    sys_ = build(load_with_origin(ROOT / "scenarios" / "paper" / "fig6_ltv_sdw_50m.yaml"))
    assert [sys_.dyn_model.names[i] for i in noise_states(sys_.dyn_model, sys_.x_trim)] == ["theta", "kappa", "x_f"]
    d = build(load_with_origin(ROOT / "scenarios" / "dsrv" / "fig6_ltv_sdw_50m.yaml"))
    names = [d.dyn_model.names[i] for i in noise_states(d.dyn_model, d.x_trim)]
    assert names == ["w", "q", "theta", "kappa", "x_f", "theta_floor"]
    assert tuple(int(i) for i in d.ekf.consistency_states) == noise_states(d.dyn_model, d.x_trim)


@pytest.mark.parametrize("scale, consistent", [(1.0, True), (20.0, False), (0.05, False)])
def test_the_check_flags_a_nees_that_leaves_its_band(scale, consistent):
    """Chi-square(3) samples: consistent; twenty times too large or twenty times too small: the
    share in the band falls under NEES_BAND_SHARE_MIN and the check names it."""
    rng = np.random.default_rng(4)
    t = np.arange(1250) * 0.2
    nees = scale * rng.chisquare(3, t.size)
    out = consistency_figures(t, nees, ("theta", "kappa", "x_f"), 60.0)
    assert out["estimator_check"].startswith("consistent" if consistent else "inconsistent"), out
    assert "theta, kappa, x_f" in out["estimator_check"] and "0.22-9.35" in out["estimator_check"]
    if not consistent:
        assert "of the transient" in out["estimator_check"] and "of the cruise" in out["estimator_check"]
    assert out["nees_noise_mean_cruise"] == pytest.approx(3 * scale, rel=0.15)
    assert consistency_figures(t, None, (), 60.0)["estimator_check"] == "-"
    assert 0 < NEES_BAND_SHARE_MIN < 0.95


@pytest.mark.parametrize("discretisation, consistent", [("rk4", True), ("euler", False)])
def test_the_rk4_filter_is_consistent_and_the_paper_filter_is_flagged(cli, tmp_path, discretisation, consistent):
    """Fig. 6's case for 120 s: the RK4 filter's NEES of (theta, kappa, x_f) stays in its band (the
    consistent setting, docs/reproduction.md); the paper's Euler filter leaves it in the transient
    and the summary, the file and the report say so."""
    import h5py

    text = (ROOT / "scenarios" / "paper" / "fig6_ltv_sdw_50m.yaml").read_text()
    text = text.replace("estimator: {kind: ekf}", f"estimator: {{kind: ekf, discretisation: {discretisation}}}")
    text = text.replace("duration_s: 250", "duration_s: 120")
    sp = tmp_path / "s.yaml"
    sp.write_text(text)
    res = cli("run", sp, "-o", tmp_path / "s.h5")
    assert res.exit_code == 0, res.stderr
    with h5py.File(tmp_path / "s.h5") as f:
        check = f["summary"].attrs["estimator_check"]
        check = check.decode() if isinstance(check, bytes) else str(check)
        assert f.attrs["noise_states"] in ("theta,kappa,x_f", b"theta,kappa,x_f")
        assert np.isfinite(f["estimate/nees_noise_states"][1:]).all()
    assert check.startswith("consistent" if consistent else "inconsistent: NEES of theta, kappa, x_f"), check
    flat = " ".join(res.stdout.split())
    assert "estimator consistency" in flat and ("inconsistent" in flat) == (not consistent)
    rep = cli("report", tmp_path / "s.h5", "-o", tmp_path / "rep", "--format", "md")
    assert rep.exit_code == 0, rep.stderr
    assert ("inconsistent" in (tmp_path / "rep" / "report.md").read_text()) == (not consistent)
