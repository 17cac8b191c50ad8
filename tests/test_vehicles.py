"""Vehicle models are chosen in a scenario (``vehicle: {model: NAME}``) from a registry that
``auvsim vehicles`` lists; the default, ``remus100``, is today's model bit for bit."""

from __future__ import annotations

import dataclasses

import h5py
import numpy as np
import pytest
import yaml

from auvsim import vehicle
from auvsim.core import registry
from auvsim.vehicle.models import VEHICLES

SCENARIO = {
    "name": "veh",
    "duration_s": 6,
    "seed": 2,
    "initial": {"offset_m": 10.0},
    "controller": {"model": "ltv", "weights": {"mode": "state_dependent"}},
}


def _run(cli, tmp_path, name: str, vehicle_block):
    sp = tmp_path / f"{name}.yaml"
    sp.write_text(yaml.safe_dump({**SCENARIO, "vehicle": vehicle_block}, sort_keys=False))
    out = tmp_path / f"{name}.h5"
    return cli("run", sp, "-o", out, "-q"), sp, out


TIMING = ("solver/solve_time_s", "step_time_s", "solve_time")  # solve_time: the CF layer's copy


def _datasets(path) -> dict:
    """Every dataset of a run file but the wall times."""
    out = {}
    with h5py.File(path) as f:

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and name not in TIMING:
                out[name] = obj[()]

        f.visititems(visit)
    return out


def test_the_default_model_is_remus100_and_lists_itself(cli):
    res = cli("vehicles")
    assert res.exit_code == 0, res.stderr
    assert "remus100: REMUS 100 class AUV" in res.stdout
    for name, unit in (("u", "m/s"), ("w", "m/s"), ("q", "rad/s")):
        assert f"state {name} [{unit}]" in res.stdout
    assert "state vector: u [m/s], w [m/s], q [rad/s], theta [rad], kappa [m], x_f [rad/s] (auvsim's" in res.stdout
    assert "input beta [rad]" in res.stdout and "Prestero" in res.stdout
    assert "dsrv: NPS DSRV" in res.stdout and "input delta_c [rad]" in res.stdout
    assert (
        "state vector: u [m/s], w [m/s], q [rad/s], theta [rad], kappa [m], x_f [rad/s], theta_floor [rad], delta [rad]"
        in res.stdout
    ) and "u held at cruise_speed_mps" in res.stdout
    from auvsim.vehicle.composed import Layout

    # the model's states composed with auvsim's are the state vector the compiled kernels use
    lay = Layout(VEHICLES["remus100"])
    assert lay.names == vehicle.STATE_NAMES and lay.units == vehicle.STATE_UNITS and not lay.constant_roles


def test_naming_the_model_changes_no_number(cli, tmp_path):
    a = _run(cli, tmp_path, "default", "default")
    b = _run(cli, tmp_path, "named", {"model": "remus100", "file": "default"})
    assert a[0].exit_code == 0 and b[0].exit_code == 0, (a[0].stderr, b[0].stderr)
    da, db = _datasets(a[2]), _datasets(b[2])
    assert set(da) == set(db)
    assert "plant/state" in da and "time_s" in da
    for k in da:
        np.testing.assert_array_equal(da[k], db[k], err_msg=k)


def test_an_unknown_model_names_the_file_the_key_and_the_known_models(cli, tmp_path):
    res, sp, out = _run(cli, tmp_path, "bad", {"model": "torpedo9"})
    assert res.exit_code == 2
    assert f"{sp}: vehicle.model: 'torpedo9' is not a vehicle model; known: 'remus100', 'dsrv'" in res.stderr
    assert "Traceback" not in res.stderr and not out.exists()


def test_a_registered_model_can_be_chosen(cli, tmp_path, monkeypatch):
    """A model registered with one line is a valid ``vehicle.model``, listed, and its loader is
    the one used (here REMUS's numbers under another name: the same results)."""
    calls = []

    def load(file, base_dir=None):
        calls.append(file)
        return VEHICLES["remus100"].load(file, base_dir)

    try:
        vehicle.register(
            dataclasses.replace(
                VEHICLES["remus100"], name="remus_twin", title="REMUS again", load=load, sources=("the same sources",)
            )
        )
        assert "remus_twin: REMUS again" in cli("vehicles").stdout
        res, _sp, out = _run(cli, tmp_path, "twin", {"model": "remus_twin"})
        assert res.exit_code == 0, res.stderr
        assert calls and calls[0] == "default"
        ref = _run(cli, tmp_path, "ref", "default")[2]
        np.testing.assert_array_equal(_datasets(out)["plant/state"], _datasets(ref)["plant/state"])
    finally:
        VEHICLES.pop("remus_twin", None)
        registry.changed()


@pytest.mark.parametrize("block", ["default", {"file": "default"}, {"model": "remus100", "length_scale": 2.0}])
def test_the_vehicle_block_forms_validate(block, tmp_path):
    from auvsim.scenario import scenario_from_dict

    sc = scenario_from_dict({**SCENARIO, "vehicle": block}, "test")
    assert sc.vehicle_ref.model == "remus100"
