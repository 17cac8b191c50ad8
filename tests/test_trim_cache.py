"""The trim's remembered result (auvsim.vehicle.trimcache): the same bits as the trim, the trim not
run again (and scipy.optimize not imported) once it is recorded, a new record for other parameters
or another cruise speed, and every damage to a record recomputed with one line naming it."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import pytest

from auvsim.core import kernelcache
from auvsim.vehicle import load_vehicle
from auvsim.vehicle.dynamics import trimmed
from auvsim.vehicle.models import VEHICLES

U0 = 1.5


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A cache root of the test's own for the trims, whose other folders are the suite's (links:
    the model's generated kernels are not compiled again)."""
    from auvsim.core.cachedir import cache_root

    shared, root = cache_root(), tmp_path / "cache"
    root.mkdir()
    for kind in ("models", "kernels"):
        (shared / kind).mkdir(parents=True, exist_ok=True)
        (root / kind).symlink_to(shared / kind, target_is_directory=True)
    monkeypatch.setenv("AUVSIM_CACHE_DIR", str(root))
    monkeypatch.setattr(kernelcache, "_REPORTED", set())  # each test sees its own warning lines
    return tmp_path / "cache" / "trims"


def _counting(model):
    """The model with a trim that counts its calls (the real trim underneath)."""
    calls = []

    def trim(p, u0, surge_rate):
        calls.append(u0)
        return model.trim(p, u0, surge_rate)

    return dataclasses.replace(model, trim=trim), calls


def test_the_record_gives_the_trims_bits_and_the_trim_is_not_run_again(cache):
    p, _ = load_vehicle("default")
    model_c, calls = _counting(VEHICLES["remus100"])
    first = trimmed(model_c, p, U0)
    assert len(calls) == 1 and first.nu > 0
    (record,) = cache.glob("*.json")
    assert kernelcache.mismatch(record, record.read_bytes()) is None  # its digest beside it
    again = trimmed(model_c, p, U0)
    assert len(calls) == 1, "the trim ran again"
    assert again.nu.hex() == first.nu.hex() and repr(again) == repr(first)
    # other parameters, another cruise speed: a record of their own
    trimmed(model_c, dataclasses.replace(p, m=p.m * 1.01), U0)
    trimmed(model_c, p, 1.6)
    assert len(calls) == 3 and len(list(cache.glob("*.json"))) == 3


def test_a_second_process_reads_the_record_without_scipy_optimize(cache, tmp_path):
    code = (
        "import sys\n"
        "from auvsim.vehicle import load_vehicle, trim_propeller\n"
        "p, _ = load_vehicle('default')\n"
        f"print(trim_propeller(p, {U0}).hex(), 'scipy.optimize' in sys.modules)\n"
    )
    outs = [
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
        for _ in range(2)
    ]
    assert outs[0][0] == outs[1][0]
    assert outs[0][1] == "True" and outs[1][1] == "False", outs


@pytest.mark.parametrize(
    "damage",
    ["bytes", "truncated", "empty", "no digest", "another key", "not json"],
)
def test_a_damaged_record_is_computed_again_with_one_line(cache, capsys, damage):
    model, calls = _counting(VEHICLES["remus100"])
    p, _ = load_vehicle("default")
    want = trimmed(model, p, U0).nu.hex()
    (record,) = cache.glob("*.json")
    data = record.read_bytes()
    if damage == "bytes":
        record.write_bytes(data[:20] + b"\xff" * 8 + data[28:])
    elif damage == "truncated":
        record.write_bytes(data[: len(data) // 2])
    elif damage == "empty":
        record.write_bytes(b"")
    elif damage == "no digest":
        kernelcache.digest_path(record).unlink()
    else:  # with a digest that holds: what another writer (or a copy) put under this name
        rec = json.loads(data)
        text = b"{" if damage == "not json" else json.dumps(dict(rec, key="0" * 32)).encode()
        kernelcache.write_with_digest(record, text)
    capsys.readouterr()
    got = trimmed(model, p, U0).nu.hex()
    err = capsys.readouterr().err.strip().splitlines()
    assert got == want and len(calls) == 2
    assert len(err) == 1 and str(record) in err[0] and "the trim is computed again" in err[0], err
    assert kernelcache.mismatch(record, record.read_bytes()) is None  # written again, whole
    assert trimmed(model, p, U0).nu.hex() == want and len(calls) == 2
