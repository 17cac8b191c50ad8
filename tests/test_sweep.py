"""``auvsim sweep``: grid expansion, validation, the results file, local vs Dask, crash safety
(a real SIGKILL and ``--resume``), error rows, boundary refinement and the region of attraction."""

from __future__ import annotations

import contextlib
import io
import itertools
import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from auvsim.app import sweep as sw
from auvsim.app.sweep import executors
from auvsim.results.readers import case_summaries
from auvsim.scenario import ScenarioError

OFF = sw.OFFSET_KEY

# A small scenario that converges from small offsets within its 30 s (hold_s shortened):
# on the grid -20:30:5, lti converges on [-20, 20] and ltv on [-15, 15] (about 0.05-0.1 s a case).
SMALL = {
    "name": "small",
    "duration_s": 30,
    "dt_s": 0.2,
    "seed": 1,
    "initial": {"offset_m": 5.0},
    "reference": {"altitude_m": 50.0},
    "seafloor": {"model": "flat"},
    "metrics": {"hold_s": 4, "settle_band_m": 1.0},
    "controller": {"model": "ltv", "horizon_steps": 10, "weights": {"mode": "constant"}},
}

TIMING_DATASETS = {"solver/solve_time_s", "step_time_s", "solve_time"}  # solve_time: the CF layer's copy
ROW_FIELDS_REQUIRED = (
    "key",
    "seed",
    "verdict",
    "settling_time_s",
    "iae_m_s",
    "max_abs_beta_rad",
    "tv_beta_rad",
    "min_altitude_m",
    "qp_failures",
    "wall_time_s",
)
RUN_DATASETS = {
    "time_s",
    "plant/state",
    "plant/altitude_m",
    "plant/position_m",
    "plant/floor_angle_rad",
    "seafloor/height_m",
    "measurement/y",
    "estimate/state",
    "estimate/covariance_diag",
    "estimate/flags",
    "control/beta_rad",
    "control/input_weight",
    "solver/status",
    "solver/iterations",
    "solver/solve_time_s",
    "solver/slack",
    "step_time_s",
    "estimate/nees",
    "estimate/nis",
    "estimate/nees_noise_states",
    "state_var",
    "position",
    "sensor",
    "slack_bound",
    "state_units",
    # the CF layer (auvsim.results.runfile.FLAT and the state by component)
    "u",
    "w",
    "q",
    "theta",
    "kappa",
    "x_f",
    "estimate_u",
    "estimate_w",
    "estimate_q",
    "estimate_theta",
    "estimate_kappa",
    "estimate_x_f",
    "altitude",
    "x",
    "z",
    "floor_angle",
    "beta",
    "solve_time",
    "nees",
}
SCALE_ATTRS = ("DIMENSION_LIST", "REFERENCE_LIST")  # dimension-scale references, compared by scale name


def small(tmp_path: Path, name: str = "small.yaml", **changes) -> Path:
    data = yaml.safe_load(yaml.safe_dump(SMALL))
    data.update(changes)
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return p


def no_traceback(res):
    assert "Traceback" not in (res.stdout or "") + (res.stderr or "")


class SerialExecutor:
    """In-process executor: ``run_case`` in this process (so monkeypatches apply); may stop early."""

    def __init__(self, stop_after: int | None = None):
        self.ran: list[str] = []
        self.stop_after = stop_after

    def run(self, payloads, on_result):
        for p in payloads:
            if self.stop_after is not None and len(self.ran) >= self.stop_after:
                raise Interrupted()
            self.ran.append(p["key"])
            on_result(sw.run_case(p))


class Interrupted(Exception):
    pass


# -- reading sweep files back ---------------------------------------------------------------
def read_sweep(path: Path):
    """``(attrs, rows, data)``: file attributes, the ``cases`` array, and per case key a mapping
    name -> value of every dataset, dataset attribute, group attribute and summary attribute."""
    with h5py.File(path, "r") as f:
        attrs = {k: v for k, v in f.attrs.items()}
        rows = f["cases"][:]
        data = {}
        names: dict = {}  # a scale's address in the file -> its name: h5py's .name takes 2 ms in a sweep file

        def scale_name(ref) -> str:
            scale = f[ref]
            addr = h5py.h5o.get_info(scale.id).addr
            if addr not in names:
                names[addr] = scale.name.rsplit("/", 1)[-1]
            return names[addr]

        for key, g in f["cases_data"].items():
            items = {}

            def visit(name, obj, items=items):
                if isinstance(obj, h5py.Dataset):
                    items[name] = obj[()]
                for ak in obj.attrs:
                    if ak == "DIMENSION_LIST":  # references: compared by the names of the scales
                        av = repr([[scale_name(r) for r in dim] for dim in obj.attrs[ak]])
                    elif ak == "REFERENCE_LIST":  # back references of a scale: present, not compared
                        av = ""
                    else:
                        av = obj.attrs[ak]
                    items[f"{name}@{ak}"] = av

            g.visititems(visit)
            for ak, av in g.attrs.items():
                items[f"@{ak}"] = av
            data[key] = items
    return attrs, rows, data


def _is_timing(name: str) -> bool:
    if name in TIMING_DATASETS or name.split("@")[0] in TIMING_DATASETS:
        return True
    return name.startswith("summary@solve_time_") or name.startswith("summary@step_time_")


def _bits(v, dtype=None, name=""):
    if name == "@row":  # the packed row: its wall time and step/solve times are timings
        r = np.frombuffer(bytes(v), dtype=dtype).copy()
        _zero_timing_fields(r)
        return r.tobytes()
    if isinstance(v, (str, bytes)):
        return ("s", v)
    a = np.asarray(v)
    return (a.dtype.str, a.shape, a.tobytes())


def _zero_timing_fields(r):
    for name in r.dtype.names:
        if name == "wall_time_s" or name.startswith(("solve_time_", "step_time_")):
            r[name] = 0.0


def rows_by_key(rows) -> dict[str, bytes]:
    r = rows.copy()
    _zero_timing_fields(r)
    keys = [k.decode() for k in r["key"]]
    assert len(keys) == len(set(keys)), f"duplicate keys in cases: {keys}"
    return {k: r[i].tobytes() for i, k in enumerate(keys)}


def assert_same_results(a: Path, *others: Path):
    """Rows (but wall_time_s) and every dataset/attribute (but timings) of each of ``others``
    bit-identical to those of ``a``."""
    _, ra, da = read_sweep(a)
    ka = rows_by_key(ra)
    for b in others:
        _, rb, db = read_sweep(b)
        assert ra.dtype == rb.dtype, b
        kb = rows_by_key(rb)
        assert set(ka) == set(kb), b
        for k in ka:
            assert ka[k] == kb[k], f"{b}: case {k}: rows differ"
        assert set(da) == set(db) == set(ka), b
        for k in da:
            names_a = {n for n in da[k] if not _is_timing(n)}
            names_b = {n for n in db[k] if not _is_timing(n)}
            assert names_a == names_b, f"{b}: case {k}: {names_a ^ names_b}"
            for n in names_a:
                assert _bits(da[k][n], ra.dtype, n) == _bits(db[k][n], rb.dtype, n), f"{b}: case {k}: {n} differs"


# == grid expansion ===========================================================================
def test_parse_offsets_grid():
    assert sw.parse_offsets("10:50:20") == [10.0, 30.0, 50.0]
    assert sw.parse_offsets("10:55:20") == [10.0, 30.0, 50.0]  # STOP off the grid: not included
    assert sw.parse_offsets("-30:-10:10") == [-30.0, -20.0, -10.0]
    assert sw.parse_offsets("-20:20:20") == [-20.0, 0.0, 20.0]
    assert sw.parse_offsets("5:5:1") == [5.0]
    v = sw.parse_offsets("0:1:0.1")
    assert len(v) == 11
    assert v[-1] == 1.0  # exactly, no drift
    assert v == [i / 10 for i in range(11)]  # 0.3 is 0.3, not 0.30000000000000004
    v = sw.parse_offsets("-1:1:0.25")
    assert v == [-1.0, -0.75, -0.5, -0.25, 0.0, 0.25, 0.5, 0.75, 1.0]


@pytest.mark.parametrize("bad", ["1:2", "1:2:3:4", "a:b:c", "0:10:0", "0:10:-1", "10:0:1", "0:nan:1", "0:inf:1", ""])
def test_parse_offsets_rejects(bad):
    with pytest.raises(ScenarioError) as ei:
        sw.parse_offsets(bad)
    assert all("--offsets" in p for p in ei.value.problems)


def test_parse_set_yaml_scalars():
    k, v = sw.parse_set("controller.model=lti,ltv")
    assert (k, v) == ("controller.model", ["lti", "ltv"])
    assert all(type(x) is str for x in v)
    k, v = sw.parse_set("controller.weights.a = 0.3, 1, 2.5e-1")
    assert k == "controller.weights.a"
    assert v == [0.3, 1, 0.25] and type(v[0]) is float and type(v[1]) is int
    _, v = sw.parse_set("x.flag=true,false")
    assert v == [True, False] and all(type(x) is bool for x in v)
    for bad in ("controller.model", "=lti", "controller.model=", "controller.model=lti,,ltv", "a..b=1"):
        with pytest.raises(ScenarioError):
            sw.parse_set(bad)


def test_expand_is_the_cartesian_product_times_seeds(tmp_path):
    p = small(tmp_path)
    spec = sw.load_sweep(p, "0:20:10", ["controller.model=lti,ltv", "controller.horizon_steps=5,10"], 2)
    assert list(spec.axes) == [OFF, "controller.model", "controller.horizon_steps"]
    cases = sw.expand(spec)
    assert len(cases) == 3 * 2 * 2 * 2
    combos = list(itertools.product([0.0, 10.0, 20.0], ["lti", "ltv"], [5, 10]))
    got = sorted((c.values, c.rep) for c in cases)
    assert got == sorted((v, r) for v in combos for r in (0, 1))
    for c in cases:
        d = sw.case_data(spec, c)
        assert d["initial"]["offset_m"] == c.values[0]
        assert d["controller"]["model"] == c.values[1]
        assert d["controller"]["horizon_steps"] == c.values[2]
        assert d["seed"] == c.seed
        assert d["controller"]["weights"] == {"mode": "constant"}  # the rest is the base scenario
        assert "sweep" not in d
    assert spec.base["initial"]["offset_m"] == 5.0  # case_data does not mutate the base


def test_sweep_section_in_the_scenario_file(tmp_path):
    p = small(tmp_path, sweep={"offsets": "0:20:10", "set": {"controller.model": ["lti", "ltv"]}, "seeds": 2})
    spec = sw.load_sweep(p, None, [], None)
    cli = sw.load_sweep(small(tmp_path, "plain.yaml"), "0:20:10", ["controller.model=lti,ltv"], 2)
    assert spec.axes == cli.axes == {OFF: [0.0, 10.0, 20.0], "controller.model": ["lti", "ltv"]}
    assert spec.seeds == cli.seeds == 2
    assert "sweep" not in spec.base
    assert [(c.values, c.rep, c.seed) for c in sw.expand(spec)] == [(c.values, c.rep, c.seed) for c in sw.expand(cli)]
    # offsets as a list
    p2 = small(tmp_path, "list.yaml", sweep={"offsets": [0, 7.5, 15]})
    assert sw.load_sweep(p2, None, [], None).axes == {OFF: [0.0, 7.5, 15.0]}
    # the command line overrides the file
    over = sw.load_sweep(p, "-5:5:5", ["controller.model=ltv"], 3)
    assert over.axes == {OFF: [-5.0, 0.0, 5.0], "controller.model": ["ltv"]}
    assert over.seeds == 3
    assert len(sw.expand(over)) == 9
    # a bad sweep section is bad input
    for section in ({"offsets": "1:2"}, {"seeds": 0}, {"bogus": 1}, {"offsets": ["a"]}):
        with pytest.raises(ScenarioError):
            sw.load_sweep(small(tmp_path, "bad.yaml", sweep=section), None, [], None)


def test_case_keys_stable_and_unique(tmp_path):
    p = small(tmp_path)
    args = ("-20:20:5", ["controller.model=lti,ltv", "controller.weights.Pc=100,150"], 3)
    a = sw.expand(sw.load_sweep(p, *args))
    b = sw.expand(sw.load_sweep(p, *args))
    assert [c.key for c in a] == [c.key for c in b]
    assert len({c.key for c in a}) == len(a) == 9 * 2 * 2 * 3
    assert all(c.key.startswith("c") and len(c.key) == 17 for c in a)
    # a different spec gives other keys (even for the same values)
    other = sw.expand(sw.load_sweep(p, "-20:20:5", ["controller.model=lti,ltv"], 3))
    assert not {c.key for c in other} & {c.key for c in a}


def test_duplicate_axis_values_do_not_give_duplicate_keys(tmp_path):
    # keys must be unique: a repeated value is either refused (bad input) or not run twice
    p = small(tmp_path)
    try:
        spec = sw.load_sweep(p, "0:10:10", ["controller.horizon_steps=10,10"], None)
    except ScenarioError:
        return
    keys = [c.key for c in sw.expand(spec)]
    assert len(keys) == len(set(keys)), f"duplicate case keys: {keys}"


def test_seeds_per_repetition(tmp_path):
    p = small(tmp_path, seed=1234)
    spec = sw.load_sweep(p, "0:10:10", [], 5)
    cases = sw.expand(spec)
    by_rep = {}
    for c in cases:
        by_rep.setdefault(c.rep, set()).add(c.seed)
    assert sorted(by_rep) == [0, 1, 2, 3, 4]
    assert all(len(s) == 1 for s in by_rep.values())  # same seed for every offset of a repetition
    seeds = [next(iter(by_rep[r])) for r in range(5)]
    assert seeds[0] == 1234
    assert len(set(seeds)) == 5
    assert all(0 <= s < 2**63 for s in seeds)
    assert seeds == [sw.derive_seed(1234, r) for r in range(5)]  # deterministic
    assert [c.seed for c in sw.expand(sw.load_sweep(p, "0:10:10", [], 5))] == [c.seed for c in cases]
    assert sw.derive_seed(1235, 1) != sw.derive_seed(1234, 1)
    # a seeded case is a valid scenario
    from auvsim.scenario import scenario_from_dict

    for c in cases:
        assert scenario_from_dict(sw.case_data(spec, c), "x").seed == c.seed


# == validation (nothing runs, nothing is written) ==============================================
def _assert_bad_input(res, out: Path, *words):
    assert res.exit_code == 2, (res.exit_code, res.stdout, res.stderr)
    no_traceback(res)
    assert "error" in res.stderr
    for w in words:
        assert w in res.stderr, (w, res.stderr)
    assert not out.exists()
    assert not out.with_name(out.name + ".journal").exists()
    assert not out.parent.exists()  # not even the output directory
    assert not list(out.parent.parent.glob(".*.tmp-*"))


@pytest.mark.parametrize(
    "args,words",
    [
        (["--offsets", "0:20:10", "--set", "controller.model=lti,foo"], ["controller.model"]),
        (["--offsets", "0:20:10", "--set", "controller.nope=1"], ["controller.nope", "unknown key"]),
        (["--set", "initial.offset_m=10,-60"], ["initial.offset_m", "floor"]),
        (["--offsets", "0:20:10", "--set", "controller.horizon_steps=10,0"], ["controller.horizon_steps"]),
        (["--offsets", "1:2"], ["--offsets"]),
        (["--offsets", "a:b:c"], ["--offsets"]),
        (["--offsets", "0:10:0"], ["--offsets", "STEP"]),
        (["--offsets", "0:10:-2"], ["--offsets", "STEP"]),
        (["--offsets", "10:0:2"], ["--offsets", "STOP"]),
        (["--offsets", "0:10:5", "--seeds", "0"], ["--seeds"]),
        (["--offsets", "0:10:5", "--workers", "0"], ["--workers"]),
        (["--offsets", "0:10:5", "--workers", "2", "--dask", "tcp://127.0.0.1:1"], ["--workers", "--dask"]),
        (["--offsets", "0:10:5", "--resume", "--force"], ["--resume", "--force"]),
        (["--offsets", "0:10:5", "--set", "initial.offset_m=1,2"], ["--offsets"]),
        (["--offsets", "0:10:5", "--set", "controller.model"], ["controller.model"]),
    ],
    ids=lambda a: " ".join(a) if isinstance(a, list) and a and a[0].startswith("-") else None,
)
def test_bad_input_exits_2_and_writes_nothing(cli, tmp_path, args, words):
    p = small(tmp_path)
    out = tmp_path / "new" / "out.h5"
    res = cli("sweep", p, *args, "-o", out, "-q")
    _assert_bad_input(res, out, *words)


def test_all_bad_cases_reported_at_once(cli, tmp_path):
    p = small(tmp_path)
    out = tmp_path / "new" / "out.h5"
    res = cli(
        "sweep",
        p,
        "--offsets",
        "0:20:10",
        "--set",
        "controller.model=lti,foo",
        "--set",
        "controller.nope=1",
        "-o",
        out,
        "-q",
    )
    _assert_bad_input(res, out, "controller.model", "controller.nope")


def test_a_case_dependent_vehicle_is_validated_before_running(cli, tmp_path):
    # every case is validated before any runs: a missing vehicle file in the second case is bad input,
    # not a sweep that runs and records it as failed
    p = small(tmp_path)
    out = tmp_path / "new" / "out.h5"
    res = cli(
        "sweep",
        p,
        "--offsets",
        "0:10:10",
        "--set",
        "vehicle=default,no_such_vehicle.yaml",
        "--workers",
        "1",
        "-o",
        out,
        "-q",
    )
    _assert_bad_input(res, out, "no_such_vehicle.yaml")


def test_existing_output_is_refused(cli, tmp_path):
    p = small(tmp_path)
    out = tmp_path / "out.h5"
    out.write_bytes(b"precious")
    res = cli("sweep", p, "--offsets", "0:10:5", "-o", out, "-q")
    assert res.exit_code == 2, res.stderr
    no_traceback(res)
    assert "already exists" in res.stderr and "--resume" in res.stderr and "--force" in res.stderr
    assert out.read_bytes() == b"precious"
    assert not (tmp_path / "out.h5.journal").exists()
    assert not list(tmp_path.glob(".*.tmp-*"))


def test_bad_sweep_section_exits_2(cli, tmp_path):
    p = small(tmp_path, sweep={"offsets": "0:10", "seeds": 0})
    out = tmp_path / "new" / "out.h5"
    res = cli("sweep", p, "-o", out, "-q")
    _assert_bad_input(res, out, "sweep.offsets", "sweep.seeds")


# == the results file =========================================================================
def test_results_file_and_table(cli, tmp_path):
    p = small(tmp_path)
    out = tmp_path / "res" / "sweep.h5"
    res = cli(
        "sweep",
        p,
        "--offsets",
        "-10:30:10",
        "--set",
        "controller.model=lti,ltv",
        "--seeds",
        "2",
        "--workers",
        "2",
        "-o",
        out,
        "-q",
    )
    assert res.exit_code == 0, res.stderr
    no_traceback(res)
    spec = sw.load_sweep(p, "-10:30:10", ["controller.model=lti,ltv"], 2)
    cases = sw.expand(spec)
    attrs, rows, data = read_sweep(out)

    assert attrs["kind"] == "sweep"
    assert attrs["complete"] == True  # noqa: E712 - numpy bool
    import auvsim

    assert attrs["auvsim_version"] == auvsim.__version__
    from auvsim.core.numerics import platform

    assert attrs["numerics_platform"] == platform()
    assert attrs["scenario_yaml"] == p.read_text(encoding="utf-8")
    assert attrs["sweep_spec"] == spec.to_json()
    assert sorted(json.loads(attrs["seeds"])) == sorted({c.seed for c in cases})
    assert len(json.loads(attrs["seeds"])) == 2
    assert not (tmp_path / "res" / "sweep.h5.journal").exists()

    # one row and one group per case; the same keys as expand() in this process
    assert len(rows) == len(cases) == 20
    assert {k.decode() for k in rows["key"]} == {c.key for c in cases} == set(data)
    for f in ROW_FIELDS_REQUIRED + (OFF, "controller.model", "rep", "error"):
        assert f in rows.dtype.names, f
    by_key = {c.key: c for c in cases}
    for r in rows:
        c = by_key[r["key"].decode()]
        assert r[OFF] == c.values[0]
        assert r["controller.model"].decode() == c.values[1]
        assert (r["rep"], r["seed"]) == (c.rep, c.seed)
        d = data[c.key]
        assert set(d) >= RUN_DATASETS, RUN_DATASETS - set(d)
        s = {k.split("@", 1)[1]: v for k, v in d.items() if k.startswith("summary@")}
        assert r["verdict"].decode() == s["verdict"]
        for f in ("settling_time_s", "iae_m_s", "max_abs_beta_rad", "tv_beta_rad", "min_altitude_m"):
            assert np.array_equal(r[f], s[f], equal_nan=True), f
        assert r["qp_failures"] == s["qp_failures"]
        assert r["wall_time_s"] > 0
        # 30 s at 0.2 s: 150 rows, fewer for a run that stopped once decided (a sweep's default, issue 36)
        assert d["plant/state"].shape == (150, 6) or (
            d["plant/state"].shape[0] < 150 and str(s["end_detail"]).startswith("stopped once decided")
        )
        assert d["plant/state"][0, 4] == pytest.approx(c.values[0])  # kappa(0) = the case's offset
    verdicts = {r["verdict"].decode() for r in rows}
    assert "converged" in verdicts and verdicts - {"converged"}

    # the printed table: the region of attraction of each configuration, from the rows
    for model in ("lti", "ltv"):
        vd = {}
        for r in rows:
            if r["controller.model"].decode() == model:
                vd.setdefault(float(r[OFF]), []).append(r["verdict"].decode())
        reg = sw.region(vd)
        assert reg is not None
        line = [ln for ln in res.stdout.splitlines() if f" {model} " in ln and "/" in ln]
        assert len(line) == 1, res.stdout
        assert f"[{reg[0]:g}, {reg[1]:g}]" in line[0], (reg, line[0])
    assert "region of attraction" in res.stdout
    assert "convergence probability" in res.stdout  # seeds > 1


def test_case_group_equals_a_run_file(cli, tmp_path):
    # a case of the sweep holds what `auvsim run` writes for that scenario
    p = small(tmp_path)
    out = tmp_path / "sweep.h5"
    res = cli("sweep", p, "--offsets", "-10:10:10", "--workers", "1", "-o", out, "-q")
    assert res.exit_code == 0, res.stderr
    spec = sw.load_sweep(p, "-10:10:10", [], None)
    (case,) = [c for c in sw.expand(spec) if c.values == (-10.0,)]
    # the sweep's case runs as its scenario says, with the sweep's default of stopping once decided
    single = small(tmp_path, "single.yaml", initial={"offset_m": -10.0}, simulation={"stop_when_decided": True})
    run_out = tmp_path / "run.h5"
    res = cli("run", single, "-o", run_out, "-q")
    assert res.exit_code == 0, res.stderr
    with h5py.File(out, "r") as f, h5py.File(run_out, "r") as r:
        g = f["cases_data"][case.key]
        names = set()
        r.visititems(lambda n, o: names.add(n) if isinstance(o, h5py.Dataset) else None)
        gnames = set()
        g.visititems(lambda n, o: gnames.add(n) if isinstance(o, h5py.Dataset) else None)
        assert names == gnames == RUN_DATASETS
        for n in names - TIMING_DATASETS:
            assert g[n].dtype == r[n].dtype and g[n][()].tobytes() == r[n][()].tobytes(), n
            plain = lambda d: {k: v for k, v in d.attrs.items() if k not in SCALE_ATTRS}  # noqa: E731
            assert plain(g[n]) == plain(r[n]), n
            scales = lambda d: [[sc.name.rsplit("/", 1)[-1] for sc in dim.values()] for dim in d.dims]  # noqa: E731
            assert scales(g[n]) == scales(r[n]), n
        for k in ("end_reason", "reference_altitude_m", "beta_max_rad"):  # what a reader needs besides the data
            assert g.attrs[k] == r.attrs[k], k
        sa, sb = dict(g["summary"].attrs), dict(r["summary"].attrs)
        assert set(sa) == set(sb)
        for k in sa:
            if not _is_timing(f"summary@{k}"):
                assert _bits(sa[k]) == _bits(sb[k]), k


def test_case_groups_store_their_reference_altitude_and_rudder_bound(cli, tmp_path):
    # each case's run group carries its own reference altitude and beta_max as attributes (not in the summary)
    p = small(tmp_path, duration_s=4)
    out = tmp_path / "sweep.h5"
    res = cli(
        "sweep",
        p,
        "--set",
        "controller.beta_max_rad=0.3,0.4",
        "--set",
        "reference.altitude_m=40,60",
        "--workers",
        "1",
        "-o",
        out,
        "-q",
    )
    assert res.exit_code == 0, res.stderr
    with h5py.File(out, "r") as f:
        rows = f["cases"][:]
        assert len(rows) == 4
        seen = set()
        for r in rows:
            g = f["cases_data"][r["key"].decode()]
            want = (float(r["reference.altitude_m"]), float(r["controller.beta_max_rad"]))
            assert (g.attrs["reference_altitude_m"], g.attrs["beta_max_rad"]) == want
            assert not {"reference_altitude_m", "beta_max_rad"} & set(g["summary"].attrs)
            seen.add(want)
    assert seen == {(40.0, 0.3), (40.0, 0.4), (60.0, 0.3), (60.0, 0.4)}


def test_summary_only(cli, tmp_path):
    p = small(tmp_path)
    out = tmp_path / "s.h5"
    res = cli("sweep", p, "--offsets", "0:20:10", "--workers", "2", "--summary-only", "-o", out, "-q")
    assert res.exit_code == 0, res.stderr
    attrs, rows, data = read_sweep(out)
    assert attrs["summary_only"] == True  # noqa: E712
    assert len(rows) == 3 and data == {}  # no case group: the summaries are records of a table
    with h5py.File(out, "r") as f:
        table = f[sw.store.SUMMARY_TABLE]
        assert [k.decode() for k in table["key"]] == [r["key"].decode() for r in rows]
        assert table.dtype["verdict"].kind == "O" and table.dtype["qp_failures"] == np.int64
        assert json.loads(table.attrs["field_units"])["settling_time_s"] == "s"
        summaries = case_summaries(f)
    for r in rows:
        s = summaries[r["key"].decode()]
        assert s["verdict"] == r["verdict"].decode()
        # 42 figures: issue 33 added the oscillation's transient and steady parts and the judged window's start
        assert len(s) == 42 and all(s[k] == r[k] or math.isnan(r[k]) and math.isnan(s[k]) for k in sw.ROW_FIGURES)
    assert {r["verdict"].decode() for r in rows} <= {"converged", "converged, oscillating", "not converged"}


# == local vs Dask: identical results ============================================================
# A LocalCluster on free ports only: the scheduler, and its HTTP server (which Dask starts even
# without a dashboard, on 8787 unless told otherwise: a dashboard the user has open makes that a
# "port in use" warning, an error here); no dashboard. The workers and their nannies, and the
# workers' HTTP servers (worker_dashboard_address=None), take free ports by default.
FREE_PORTS = {
    "scheduler_port": 0,
    "dashboard_address": "127.0.0.1:0",
    "worker_dashboard_address": None,
    "scheduler_kwargs": {"dashboard": False},
}


@pytest.fixture(scope="module")
def dask_cluster():
    """One LocalCluster (2 worker processes) for this module's Dask tests: starting one, and its
    workers' first import of auvsim, is most of such a test's time."""
    from dask.distributed import LocalCluster

    cluster = LocalCluster(n_workers=2, processes=True, threads_per_worker=1, **FREE_PORTS)
    try:
        yield cluster
    finally:
        cluster.close()


def test_local_and_dask_results_are_identical(cli, short_paper, tmp_path, dask_cluster):
    sp = short_paper("fig4", duration_s=8)
    args = ["sweep", sp, "--offsets", "10:50:20", "--set", "controller.model=lti,ltv", "-q"]
    o2, o1, od = tmp_path / "w2.h5", tmp_path / "w1.h5", tmp_path / "dask.h5"
    r = cli(*args, "--workers", "2", "-o", o2)
    assert r.exit_code == 0, r.stderr
    r = cli(*args, "--workers", "1", "-o", o1)
    assert r.exit_code == 0, r.stderr
    r = cli(*args, "--dask", dask_cluster.scheduler_address, "-o", od)
    assert r.exit_code == 0, r.stderr
    # the executor directly, given the cluster object
    spec = sw.load_sweep(sp, "10:50:20", ["controller.model=lti,ltv"], None)
    od2 = tmp_path / "dask2.h5"
    sw.run_sweep(spec, od2, sw.DaskExecutor(dask_cluster), False, False, False, False)
    # the library API with a Dask client (issue 13): the same cases as the command
    from dask.distributed import Client

    import auvsim

    od3 = tmp_path / "dask3.h5"
    with Client(dask_cluster) as client:
        df = auvsim.run_sweep(
            sp, offsets="10:50:20", set={"controller.model": ["lti", "ltv"]}, dask_client=client, output=od3
        )
    assert len(df) == 6 and df.attrs["path"] == str(od3)
    _, rows, data = read_sweep(o2)
    assert len(rows) == 6 and len(data) == 6
    assert all("plant/state" in d for d in data.values())
    assert not any(r["error"] for r in rows)
    assert_same_results(o2, o1, od, od2, od3)


# == crash safety: a real SIGKILL, then --resume =================================================
def test_resume_after_sigkill(cli, short_paper, tmp_path, wait_until):
    """The real command (``python -m auvsim sweep``) killed by SIGKILL wherever it is once two cases
    are in its journal, then ``--resume`` (in-process): the results of a sweep never killed, and
    the cases the output held are not run again."""
    sp = short_paper("fig4", duration_s=200)  # about 0.1 s a case: ten cases (a second) still to run at the kill
    out = tmp_path / "out.h5"
    journal = tmp_path / "out.h5.journal"
    offs = "0:55:5"  # 12 cases
    args = ["sweep", str(sp), "--offsets", offs, "--workers", "1", "-o", str(out), "-q"]
    errf = tmp_path / "stderr1.txt"
    with open(errf, "wb") as fh:
        proc = subprocess.Popen(
            [sys.executable, "-m", "auvsim", *args],
            cwd=tmp_path,
            start_new_session=True,
            stdout=subprocess.DEVNULL,
            stderr=fh,
        )
    try:
        wait_until(lambda: len(list(journal.glob("c*.h5"))) >= 2, proc, "two cases were in the journal")
        was_running = proc.poll() is None
    finally:
        with contextlib.suppress(ProcessLookupError):  # the group is gone if the sweep ended by itself
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        print("stderr of the killed sweep:", errf.read_text(errors="replace"))  # shown if the test fails
    assert was_running
    assert proc.returncode == -signal.SIGKILL
    jkeys = {p.stem for p in journal.glob("c*.h5")}
    assert 2 <= len(jkeys) < 12

    before = {}
    try:
        with h5py.File(out, "r") as f:
            assert f.attrs["kind"] == "sweep"
            assert f.attrs["complete"] == False  # noqa: E712
            keys = [k.decode() for k in f["cases"]["key"]]
            assert len(keys) == len(set(keys))
            assert set(keys) <= jkeys
            assert len(jkeys - set(keys)) <= 1  # at most the case being added when killed
            for i, k in enumerate(keys):
                assert "plant/state" in f["cases_data"][k]
                before[k] = float(f["cases"]["wall_time_s"][i])
    except (OSError, RuntimeError, KeyError):  # what h5py raises on a file damaged by the kill
        before = None  # killed mid-write: --resume must repair it from the journal

    res = cli(*args, "--resume")
    assert res.exit_code == 0, res.stderr
    assert "Traceback" not in res.stderr
    assert not journal.exists()

    # the uninterrupted sweep, for comparison
    ref = tmp_path / "ref.h5"
    spec = sw.load_sweep(sp, offs, [], None)
    sw.run_sweep(spec, ref, SerialExecutor(), False, False, False, False)

    attrs, rows, _ = read_sweep(out)
    assert attrs["complete"] == True  # noqa: E712
    keys = [k.decode() for k in rows["key"]]
    assert len(keys) == len(set(keys)) == 12
    assert set(keys) == {c.key for c in sw.expand(spec)}
    assert_same_results(out, ref)
    if before is not None:  # the finished cases were kept, not run again
        wall = {k: float(w) for k, w in zip(keys, rows["wall_time_s"])}
        for k, w in before.items():
            assert wall[k] == w, k


def _interrupted_sweep(p, out, n_done, offsets="-10:20:5"):
    spec = sw.load_sweep(p, offsets, [], None)
    with pytest.raises(Interrupted):
        sw.run_sweep(spec, out, SerialExecutor(stop_after=n_done), False, False, False, False)
    return spec


def test_resume_adds_journal_cases_missing_from_the_file(tmp_path):
    # killed between writing a case's journal file and adding it to the output: the journal has it
    p = small(tmp_path)
    out = tmp_path / "o.h5"
    spec = _interrupted_sweep(p, out, 3)
    journal = tmp_path / "o.h5.journal"
    assert len(list(journal.glob("c*.h5"))) == 3
    with h5py.File(out, "a") as f:  # drop the last row and its group from the output
        assert f.attrs["complete"] == False  # noqa: E712
        last = f["cases"][-1]["key"].decode()
        f["cases"].resize((2,))
        del f["cases_data"][last]
    ex = SerialExecutor()
    sw.run_sweep(spec, out, ex, False, True, False, False)
    assert len(ex.ran) == len(sw.expand(spec)) - 3  # the journal's cases are not run again
    assert last not in ex.ran
    ref = tmp_path / "ref.h5"
    sw.run_sweep(spec, ref, SerialExecutor(), False, False, False, False)
    assert_same_results(out, ref)
    assert not journal.exists()


def test_resume_rebuilds_an_unreadable_output_from_the_journal(tmp_path):
    p = small(tmp_path)
    out = tmp_path / "o.h5"
    spec = _interrupted_sweep(p, out, 3)
    journal = tmp_path / "o.h5.journal"
    assert len(list(journal.glob("c*.h5"))) == 3
    out.write_bytes(b"\0" * 100)  # killed mid-write: not an HDF5 file any more
    ex = SerialExecutor()
    sw.run_sweep(spec, out, ex, False, True, False, False)
    ref = tmp_path / "ref.h5"
    sw.run_sweep(spec, ref, SerialExecutor(), False, False, False, False)
    assert_same_results(out, ref)
    assert not journal.exists()
    # the three finished cases come from the journal; only the others run
    assert len(ex.ran) == len(sw.expand(spec)) - 3, f"{len(ex.ran)} cases run again"


def test_resume_rebuilds_an_output_whose_superblock_is_older_than_its_body(tmp_path):
    """What a kill between the HDF5 metadata cache's writes can leave (CI, 0.1 + 16 sessions): the
    superblock's end of allocation from the last flush, objects written past it. Such a file opens,
    and reading its newest case fails ("addr overflow"); ``--resume`` rebuilds it from the journal."""
    p = small(tmp_path)
    out = tmp_path / "o.h5"
    spec = _interrupted_sweep(p, out, 2)
    head = out.read_bytes()[:48]  # superblock version 0: the end-of-allocation address is bytes 40-47
    with pytest.raises(Interrupted):
        sw.run_sweep(spec, out, SerialExecutor(stop_after=2), False, True, False, False)
    body = out.read_bytes()
    assert head[40:48] != body[40:48]  # the two more cases moved the end of allocation
    out.write_bytes(head + body[48:])
    with h5py.File(out, "r") as f, pytest.raises((RuntimeError, KeyError)):
        for k in f["cases"]["key"]:
            f["cases_data"][k.decode()]["summary"].attrs["verdict"]
    ex = SerialExecutor()
    state = sw.run_sweep(spec, out, ex, False, True, False, False)
    assert state.notes == [
        f"{out}: cannot be read (a kill?); rebuilt from {out}.journal, the old file is {out}.unreadable"
    ]
    assert len(ex.ran) == len(sw.expand(spec)) - 4  # the journal's four cases are not run again
    ref = tmp_path / "ref.h5"
    sw.run_sweep(spec, ref, SerialExecutor(), False, False, False, False)
    assert_same_results(out, ref)
    assert (tmp_path / "o.h5.unreadable").is_file()


def test_resume_of_another_sweep_is_refused(cli, tmp_path):
    p = small(tmp_path)
    out = tmp_path / "o.h5"
    _interrupted_sweep(p, out, 2)
    before = out.read_bytes()
    res = cli("sweep", p, "--offsets", "0:50:5", "--resume", "-o", out, "-q")
    assert res.exit_code == 2, res.stderr
    no_traceback(res)
    assert "different sweep" in res.stderr
    assert out.read_bytes() == before


# == a case that raises ===========================================================================
def test_case_that_raises_is_an_error_row(monkeypatch, tmp_path):
    import auvsim.app.runner as runner

    real = runner.simulate_scenario

    def flaky(sc, base_dir, source, progress=None):
        if sc.initial.offset_m == 5.0:
            raise RuntimeError("boom at 5 m")
        return real(sc, base_dir, source, progress)

    monkeypatch.setattr(runner, "simulate_scenario", flaky)
    p = small(tmp_path)
    spec = sw.load_sweep(p, "0:10:5", [], None)
    cases = sw.expand(spec)
    bad = next(c for c in cases if c.values == (5.0,))

    # run_case itself never raises
    r = sw.run_case(
        {
            "key": bad.key,
            "data": sw.case_data(spec, bad),
            "source": str(p),
            "base_dir": str(tmp_path),
            "summary_only": False,
        }
    )
    assert r["summary"] is None and r["trajectory"] is None
    assert r["error"] == "RuntimeError: boom at 5 m"

    out = tmp_path / "o.h5"
    ex = SerialExecutor()
    state = sw.run_sweep(spec, out, ex, False, False, False, False)
    assert len(ex.ran) == 3
    assert state.rows[bad.key].verdict == "error"
    assert "boom at 5 m" in state.rows[bad.key].error
    attrs, rows, data = read_sweep(out)
    assert attrs["complete"] == True  # noqa: E712
    assert len(rows) == 3
    for row in rows:
        k = row["key"].decode()
        if k == bad.key:
            assert row["verdict"] == b"error"
            assert row["error"].decode() == "RuntimeError: boom at 5 m"
            assert math.isnan(row["settling_time_s"]) and math.isnan(row["iae_m_s"])
            assert row["qp_failures"] == -1
        else:
            assert row["verdict"].decode() in ("converged", "converged, oscillating", "not converged")
            assert row["error"] == b""
            assert "plant/state" in data[k]
    # the table counts the error
    from auvsim.app.tables import roa_tables

    (entry,) = sw.roa_table_rows(state)
    assert entry["errors"] == 1
    assert roa_tables(state)


# == refinement ==================================================================================
def _fake_rows(spec, cases, ok):
    return {c.key: sw.Row(c, "converged" if ok(c) else "not converged", None, "", 0.0) for c in cases}


def _refine_to_end(spec, ok, max_rounds=30):
    rows = _fake_rows(spec, sw.expand(spec), ok)
    rounds = 0
    while True:
        batch = sw.refinement_round(spec, rows)
        if not batch:
            break
        rounds += 1
        assert rounds <= max_rounds, "refinement does not terminate"
        assert all(c.refined for c in batch)
        assert len({c.key for c in batch}) == len(batch)
        assert not {c.key for c in batch} & set(rows)
        rows.update(_fake_rows(spec, batch, ok))
    return rows, rounds


def test_refinement_brackets_the_boundary_to_1m(tmp_path):
    spec = sw.load_sweep(small(tmp_path), "-60:60:30", ["controller.model=lti,ltv"], None)
    thr = {"lti": 23.4, "ltv": 41.7}

    def ok(c):
        return abs(c.values[0]) < thr[c.values[1]]

    rows, rounds = _refine_to_end(spec, ok)
    assert rounds > 0
    for model, t in thr.items():
        lo, hi, below, above = sw.region(sw.offset_verdicts(spec, rows, (model,)))
        assert hi < t <= above and above - hi <= 1.0, (model, hi, above)
        assert below < -t < lo and lo - below <= 1.0, (model, below, lo)
        # the grid alone gives the coarse bracket
        grid = {k: r for k, r in rows.items() if not r.case.refined}
        assert sw.region(sw.offset_verdicts(spec, grid, (model,)))[:2] == ((-30.0, 30.0) if t > 30 else (0.0, 0.0))


def test_refinement_with_seeds_needs_every_repetition(tmp_path):
    spec = sw.load_sweep(small(tmp_path), "0:60:30", [], 2)

    def ok(c):  # repetition 1 fails from 17.2 m, repetition 0 from 23.4 m
        return abs(c.values[0]) < (23.4 if c.rep == 0 else 17.2)

    rows, _ = _refine_to_end(spec, ok)
    lo, hi, below, above = sw.region(sw.offset_verdicts(spec, rows, ()))
    assert lo == 0.0 and below is None
    assert hi < 17.2 <= above and above - hi <= 1.0
    # every refined offset was run for both repetitions
    offs = {}
    for r in rows.values():
        offs.setdefault(r.case.values[0], set()).add(r.case.rep)
    assert all(reps == {0, 1} for reps in offs.values())


def test_refinement_nothing_to_do():
    # no offset axis, every offset converged, or the smallest |offset| fails: no refinement
    spec = sw.SweepSpec("x", "", {"seed": 0}, Path("."), {"controller.model": ["lti", "ltv"]})
    assert sw.refinement_round(spec, _fake_rows(spec, sw.expand(spec), lambda c: True)) == []
    spec = sw.SweepSpec("x", "", {"seed": 0}, Path("."), {OFF: [0.0, 30.0, 60.0]})
    assert sw.refinement_round(spec, _fake_rows(spec, sw.expand(spec), lambda c: True)) == []
    assert sw.refinement_round(spec, _fake_rows(spec, sw.expand(spec), lambda c: False)) == []
    spec = sw.SweepSpec("x", "", {"seed": 0}, Path("."), {OFF: [0.0, 0.5, 30.0]})
    (c,) = sw.refinement_round(spec, _fake_rows(spec, sw.expand(spec), lambda c: c.values[0] < 1))
    assert c.values == (15.25,)  # (0.5, 30) is the only open bracket


def _fake_simulate(thr):
    def fake(sc, base_dir, source, progress=None):
        o = sc.initial.offset_m
        s = {
            "verdict": "converged" if abs(o) < thr else "not converged",
            "headed_backward": "no",
            **{f: float(abs(o)) for f in sw.ROW_FIGURES},
            "qp_failures": 0,
        }
        return None, s, None

    return fake


def test_refine_end_to_end_with_a_fake_landscape(cli, monkeypatch, tmp_path):
    # the whole --refine path of the command, in-process, with a made-up verdict per offset
    import auvsim.app.runner as runner

    monkeypatch.setattr(runner, "simulate_scenario", _fake_simulate(23.4))
    monkeypatch.setattr(executors, "LocalExecutor", lambda workers: SerialExecutor())  # where `auvsim sweep` takes it
    p = small(tmp_path, reference={"altitude_m": 100.0})  # -60 m is above the floor
    out = tmp_path / "r.h5"
    res = cli("sweep", p, "--offsets", "-60:60:30", "--refine", "--summary-only", "-o", out, "-q")
    assert res.exit_code == 0, res.stderr
    attrs, rows, _ = read_sweep(out)
    assert attrs["complete"] == True and attrs["refine"] == True  # noqa: E712
    assert attrs["n_grid_cases"] == 5
    assert (~rows["refined"]).sum() == 5 and rows["refined"].sum() > 0
    vd = {float(r[OFF]): [r["verdict"].decode()] for r in rows}
    assert len(vd) == len(rows)
    lo, hi, below, above = sw.region(vd)
    assert hi < 23.4 <= above and above - hi <= 1.0
    assert below < -23.4 < lo and lo - below <= 1.0
    # the table shows the grid region and the refined one
    line = [ln for ln in res.stdout.splitlines() if "[0, 0]" in ln]
    assert line and f"[{lo:g}, {hi:g}]" in line[0], res.stdout


def test_refine_real_boundary(cli, tmp_path):
    # a real sweep: ltv converges at 10 m and fails at 20 m on this grid (see SMALL)
    p = small(tmp_path)
    out = tmp_path / "r.h5"
    res = cli(
        "sweep",
        p,
        "--offsets",
        "0:20:10",
        "--set",
        "controller.model=lti,ltv",
        "--refine",
        "--summary-only",
        "--workers",
        "2",
        "-o",
        out,
        "-q",
    )
    assert res.exit_code == 0, res.stderr
    _, rows, _ = read_sweep(out)
    assert rows["refined"].sum() > 0
    for model in ("lti", "ltv"):
        sel = [r for r in rows if r["controller.model"].decode() == model]
        vd = {float(r[OFF]): [r["verdict"].decode()] for r in sel}
        grid = {float(r[OFF]): [r["verdict"].decode()] for r in sel if not r["refined"]}
        g, f = sw.region(grid), sw.region(vd)
        assert g is not None and f is not None
        if g[3] is not None:  # a failing grid offset above: the refined boundary is within 1 m
            assert f[3] is not None and f[3] - f[1] <= 1.0
            assert g[1] <= f[1] < f[3] <= g[3]
        else:
            assert not any(r["refined"] for r in sel)
    ltv = {float(r[OFF]): r["verdict"].decode() for r in rows if r["controller.model"] == b"ltv"}
    assert ltv[10.0] == "converged" and ltv[20.0] != "converged"


# == region of attraction =========================================================================
C, N = "converged", "not converged"


def test_region_semantics():
    assert sw.region({}) is None
    assert sw.region({-20.0: [N], -10.0: [C], 0.0: [C], 10.0: [C], 20.0: [N], 30.0: [C]}) == (-10.0, 10.0, -20.0, 20.0)
    # the run containing the smallest |offset|, not the longest one
    assert sw.region({0.0: [C], 10.0: [N], 20.0: [C], 30.0: [C], 40.0: [C]}) == (0.0, 0.0, None, 10.0)
    # smallest |offset| fails: no region
    assert sw.region({0.0: [N], 10.0: [C], 20.0: [C]}) is None
    assert sw.region({10.0: [N], 20.0: [C], 30.0: [C]}) is None
    # smallest |offset| is not 0
    assert sw.region({-30.0: [N], 10.0: [C], 20.0: [C], 30.0: [N]}) == (10.0, 20.0, -30.0, 30.0)
    # every offset converged: no failing neighbours
    assert sw.region({0.0: [C], 5.0: [C]}) == (0.0, 5.0, None, None)
    # errors and other verdicts are failures
    assert sw.region({0.0: [C], 5.0: ["error"], 10.0: [C]}) == (0.0, 0.0, None, 5.0)
    assert sw.region({0.0: [C], 5.0: ["diverged"]}) == (0.0, 0.0, None, 5.0)
    # seeds > 1: an offset counts only when all its repetitions converged
    assert sw.region({0.0: [C, C], 10.0: [C, N], 20.0: [C, C]}) == (0.0, 0.0, None, 10.0)
    assert sw.region({0.0: [C, N], 10.0: [C, C]}) is None


def test_region_probabilities_and_grid_vs_refined(tmp_path):
    spec = sw.SweepSpec(
        "x", "", {"seed": 3}, Path("."), {OFF: [0.0, 10.0, 20.0], "controller.model": ["lti", "ltv"]}, 2
    )
    cases = sw.expand(spec)
    verdict = {
        ("lti", 0.0): [C, C],
        ("lti", 10.0): [C, N],
        ("lti", 20.0): [N, N],
        ("ltv", 0.0): [C, C],
        ("ltv", 10.0): [C, C],
        ("ltv", 20.0): [N, C],
    }
    rows = {
        c.key: sw.Row(
            c,
            verdict[(c.values[1], c.values[0])][c.rep],
            {"settling_time_s": 1.0 + c.values[0], "tv_beta_rad": 0.5},
            "",
            0.0,
        )
        for c in cases
    }
    refined = sw.make_case(spec, (5.0, "lti"), 0, refined=True)
    refined1 = sw.make_case(spec, (5.0, "lti"), 1, refined=True)
    rows[refined.key] = sw.Row(refined, C, {"settling_time_s": 3.0, "tv_beta_rad": 0.5}, "", 0.0)
    rows[refined1.key] = sw.Row(refined1, C, {"settling_time_s": 3.0, "tv_beta_rad": 0.5}, "", 0.0)
    state = sw.SweepState(spec, rows)
    entries = {e["config"]["controller.model"]: e for e in sw.roa_table_rows(state)}
    lti, ltv = entries["lti"], entries["ltv"]
    assert lti["probability"] == {0.0: 1.0, 5.0: 1.0, 10.0: 0.5, 20.0: 0.0}
    assert ltv["probability"] == {0.0: 1.0, 10.0: 1.0, 20.0: 0.5}
    assert lti["roa_grid"] == (0.0, 0.0, None, 10.0)
    assert lti["roa_refined"] == (0.0, 5.0, None, 10.0)
    assert ltv["roa_grid"] == ltv["roa_refined"] == (0.0, 10.0, None, 20.0)
    assert lti["cases"] == 8 and ltv["cases"] == 6
    assert ltv["converged_share"] == pytest.approx(5 / 6)
    assert ltv["errors"] == 0
    # the tables: the region per configuration and a probability table (seeds > 1)
    from rich.console import Console

    from auvsim.app.tables import roa_tables

    con = Console(width=200, record=True, file=io.StringIO())
    tables = roa_tables(state)
    assert len(tables) == 2
    for t in tables:
        con.print(t)
    text = con.export_text()
    lti_line = next(ln for ln in text.splitlines() if " lti " in ln)
    assert "[0, 0]" in lti_line and "[0, 5]" in lti_line
    assert "0.50" in text


def test_safe_region_excludes_heading_backward_and_bound_violations(tmp_path):
    """The 'safe' interval: converged without heading backward or violating a state bound."""
    spec = sw.load_sweep(small(tmp_path), "-40:40:10", [], None)
    rows = {}
    for c in sw.expand(spec):
        off = c.values[0]
        summ = {
            "backward_duration_s": 2.0 if off >= 30 else 0.0,  # converges, but heads backward from 30 m
            "state_bound_violation_max": 0.05 if off <= -30 else math.nan,  # violates a bound from -30 m
            "settling_time_s": 10.0,
            "tv_beta_rad": 1.0,
        }
        rows[c.key] = sw.Row(c, "converged" if abs(off) <= 40 else "not converged", summ, "", 0.0)
    state = sw.SweepState(spec, rows)
    (entry,) = sw.roa_table_rows(state)
    assert entry["roa_grid"][:2] == (-40.0, 40.0)
    assert entry["roa_safe"][:2] == (-20.0, 20.0)
    assert sw.is_safe(rows[next(c.key for c in sw.expand(spec) if c.values[0] == 0.0)])
    from auvsim.app.tables import roa_cells

    header, cells, _, _ = roa_cells(state)
    assert cells[0][header.index("safe")] == "[-20, 20]"
    assert cells[0][header.index("region")] == "[-40, 40]"


def test_monte_carlo_consistency_table_with_seeds(tmp_path):
    """With --seeds N the sweep prints the mean NEES over the runs of each configuration against
    the band of an N-run average, chi2(6 N) / N."""
    import yaml as _yaml
    from scipy.stats import chi2
    from typer.testing import CliRunner

    from auvsim.app.cli import app
    from auvsim.app.sweep import load_sweep_state
    from auvsim.app.sweep.roa import consistency_rows

    p = tmp_path / "s.yaml"
    p.write_text(
        _yaml.safe_dump(
            {
                "name": "mc",
                "duration_s": 8,
                "seafloor": {"model": "flat"},
                "initial": {"offset_m": 5.0},
                "controller": {"model": "lti", "horizon_steps": 10, "weights": {"mode": "constant"}},
            }
        )
    )
    out = tmp_path / "mc.h5"
    r = CliRunner().invoke(
        app,
        [
            "sweep",
            str(p),
            "--offsets",
            "5:5:1",
            "--seeds",
            "3",
            "--set",
            "estimator.discretisation=euler,rk4",
            "--workers",
            "1",
            "-o",
            str(out),
        ],
    )
    assert r.exit_code == 0, r.output
    lo, hi = chi2.ppf([0.025, 0.975], 18) / 3
    assert f"{lo:.2f}" in r.output and f"{hi:.2f}" in r.output and "estimator consistency" in r.output
    import h5py

    with h5py.File(out) as f:
        state, _ = load_sweep_state(f, str(out))
        rows = f["cases"][:]
    got = {r["config"]["estimator.discretisation"]: r for r in consistency_rows(state)}
    for disc in ("euler", "rk4"):
        sel = [x for x in rows if x["estimator.discretisation"].decode() == disc]
        assert got[disc]["runs"] == 3
        assert got[disc]["transient"] == pytest.approx(np.mean([x["nees_mean_transient"] for x in sel]))


def test_an_invalid_base_is_refused_before_the_grid_is_made(cli, tmp_path, monkeypatch):
    """199,999 repetitions of a base that is invalid by itself: refused (exit 2, naming the key)
    from the base alone; the grid is never expanded."""
    import auvsim.app.sweep.study as study

    data = yaml.safe_load((Path(__file__).resolve().parents[1] / "scenarios/paper/fig2_lti_const_20m.yaml").read_text())
    data["duration_s"] = -1
    sp = tmp_path / "bad.yaml"
    sp.write_text(yaml.safe_dump(data))

    def no_expand(spec):
        raise AssertionError("the grid was expanded before the base was checked")

    monkeypatch.setattr(study, "expand", no_expand)  # the study makes the grid
    res = cli("sweep", sp, "--offsets", "0:0:10", "--seeds", "199999", "-o", tmp_path / "s.h5", "-q")
    assert res.exit_code == 2, res.stderr
    assert f"{sp}: duration_s: Input should be greater than 0" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "s.h5").exists()


def test_repetitions_are_validated_once_and_counted_each(tmp_path):
    """The work of a combination counts once per repetition; its scenario is validated once."""
    from auvsim.app.sweep.spec import expand, load_sweep, validate_cases
    from auvsim.app.workbound import scenario_work

    sp = tmp_path / "s.yaml"
    sp.write_text(
        yaml.safe_dump(
            {
                "name": "reps",
                "duration_s": 4,
                "initial": {"offset_m": 0.0},
                "controller": {"model": "lti", "weights": {"mode": "constant"}},
            }
        )
    )
    spec = load_sweep(sp, "0:10:10", [], 5)
    cases = expand(spec)
    assert len(cases) == 10
    total, worst, _inputs = validate_cases(spec, cases)
    assert total == 10 * scenario_work(worst)


def _state_of(tmp_path, verdict_at):
    """A one-configuration sweep over 0..100 m by 20 with the verdict ``verdict_at(offset)``."""
    spec = sw.load_sweep(small(tmp_path), "0:100:20", [], None)
    rows = {
        c.key: sw.Row(
            c,
            verdict_at(c.values[0]),
            {"settling_time_s": 10.0, "tv_beta_rad": 1.0, "backward_duration_s": 0.0},
            "",
            0.0,
        )
        for c in sw.expand(spec)
    }
    return sw.SweepState(spec, rows)


@pytest.mark.parametrize(
    "verdict_at, attraction, smooth, paper",
    [
        # smooth only at 40-100 m: the smooth region does not contain the smallest offset (issue 22's case)
        (lambda o: "converged, oscillating" if o < 40 else "converged", [(0.0, 100.0)], [(40.0, 100.0)], "C/-/S"),
        # two separate intervals of attraction
        (
            lambda o: "not converged" if o in (40.0, 60.0) else "converged",
            [(0.0, 20.0), (80.0, 100.0)],
            [(0.0, 20.0), (80.0, 100.0)],
            "S/-/S",
        ),
        # none
        (lambda o: "diverged", [], [], "F/-/F"),
    ],
)
def test_regions_are_sets_of_intervals(tmp_path, verdict_at, attraction, smooth, paper):
    """Regions (attraction, safe, smooth) as sets of intervals, in the table, the file and the API,
    with the paper's offsets' membership (synthetic verdicts)."""
    from auvsim.app.tables import intervals_text, roa_cells

    state = _state_of(tmp_path, verdict_at)
    (entry,) = sw.roa_table_rows(state)
    assert entry["regions"]["attraction"] == attraction and entry["regions"]["smooth"] == smooth
    assert entry["regions"]["safe"] == attraction
    header, cells, _, _ = roa_cells(state)
    row = dict(zip(header, cells[0]))
    assert row["region"] == intervals_text(attraction) and row["smooth"] == intervals_text(smooth)
    assert row["paper"] == paper
    assert intervals_text([]) == "none" and intervals_text([(0.0, 20.0), (80.0, 100.0)]) == "[0, 20] + [80, 100]"
    (rec,) = sw.regions_record(state)
    assert rec["smooth"] == [list(iv) for iv in smooth] and rec["paper_offsets"]["100"] in ("smooth", "fails")


def test_a_sweep_file_and_the_api_carry_the_regions(tmp_path):
    pytest.importorskip("pandas")
    import auvsim

    df = auvsim.run_sweep(small(tmp_path), offsets="-10:10:10", workers=1, output=tmp_path / "r.h5", summary_only=True)
    (reg,) = df.attrs["regions"]
    assert reg["attraction"] and all(len(iv) == 2 for iv in reg["attraction"])
    assert set(reg) == {"config", "attraction", "safe", "smooth", "paper_offsets"}
    assert reg["paper_offsets"]["20"] == "-"  # not on this grid


# == the library's run_sweep from a plain script (issue 23, item 1) ============================
PLAIN_SCRIPT = """import sys
import auvsim
# no `if __name__ == "__main__":` guard, as in a notebook-style script
kw = {"dask_client": sys.argv[3]} if len(sys.argv) > 3 else {"workers": 2}
df = auvsim.run_sweep(sys.argv[1], offsets="10:30:20", output=sys.argv[2], summary_only=True, **kw)
print("CASES", len(df), sorted(set(df["verdict"])), "ERRORS", int((df["error"] != "").sum()))
"""


@pytest.mark.parametrize("where", ["local", "dask"])
def test_run_sweep_works_from_a_script_without_a_main_guard(short_paper, tmp_path, where, request):
    """A real ``python script.py`` calling run_sweep at its top level: with local workers (which
    used to import the script again and die on the output lock) and with a Dask cluster."""
    import subprocess
    import sys

    sp = short_paper("fig4", duration_s=8)
    script = tmp_path / "plain.py"
    script.write_text(PLAIN_SCRIPT)
    args = [sys.executable, str(script), str(sp), str(tmp_path / "out.h5")]
    if where == "dask":
        args.append(request.getfixturevalue("dask_cluster").scheduler_address)
    res = subprocess.run(args, capture_output=True, text=True, timeout=600, cwd=tmp_path, stdin=subprocess.DEVNULL)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "CASES 2" in res.stdout and "ERRORS 0" in res.stdout, res.stdout + res.stderr[-2000:]
    assert "Traceback" not in res.stderr and "died" not in res.stderr


def test_the_issues_smooth_region_sweep_hunts_only_in_its_transient(cli, tmp_path):
    """Issue 22's case: at L = 3, state-dependent weight, true state, flat floor, 20:100:20. Before
    issue 33 it was judged on the whole run and oscillated at 20 m only (smooth region [40, 100]);
    judged on its steady part (the last 20 s), the 20 m case hunts in its transient only (34 rad
    of hunting travel before the window, none in it), so every offset is smooth. The region of a
    smooth set without the smallest offset is tested on synthetic verdicts
    (test_regions_are_sets_of_intervals)."""
    root = Path(__file__).resolve().parents[1]
    res = cli(
        "sweep",
        root / "scenarios" / "paper" / "fig5_ltv_const_50m.yaml",
        "--offsets",
        "20:100:20",
        "--set",
        "vehicle.length_scale=3",
        "--set",
        "controller.weights.mode=state_dependent",
        "--set",
        "estimator.kind=truth",
        "--set",
        "seafloor.model=flat",
        "--summary-only",
        "-q",
        "-o",
        tmp_path / "s.h5",
    )
    assert res.exit_code == 0, res.stderr
    import auvsim
    from auvsim.results.readers import case_summaries

    df, _ = auvsim.open_sweep(tmp_path / "s.h5")
    (reg,) = df.attrs["regions"]
    assert reg["smooth"] == [[20.0, 100.0]] and reg["attraction"] == [[20.0, 100.0]]
    assert reg["paper_offsets"] == {"20": "smooth", "50": "-", "100": "smooth"}
    with h5py.File(tmp_path / "s.h5") as f:
        s = case_summaries(f)
    by_offset = {float(o): s[k] for o, k in zip(df["initial.offset_m"], df.index)}
    assert by_offset[20.0]["oscillation_transient_rad"] > 1.0 and by_offset[20.0]["oscillation_steady_rad"] == 0.0
    assert all(by_offset[o]["oscillation_rad"] == 0.0 for o in (40.0, 60.0, 80.0, 100.0))


@pytest.mark.parametrize("began, resumed", [(False, True), (True, False)])
@pytest.mark.parametrize("lose_output", [False, True])
def test_resume_with_the_other_summary_only_is_refused(cli, tmp_path, began, resumed, lose_output):
    """Issue 25, item 7: '--resume --summary-only' of a full sweep (or the reverse) left
    summary_only=False in a file whose new cases had no trajectories. The mix is refused (exit 2,
    both from the output and from the journal alone), and the same flag resumes."""
    p = small(tmp_path)
    out = tmp_path / "o.h5"
    spec = sw.load_sweep(p, "-10:20:5", [], None)
    with pytest.raises(Interrupted):
        sw.run_sweep(spec, out, SerialExecutor(stop_after=2), began, False, False, False)
    if lose_output:
        out.unlink()
    flag = ["--summary-only"] if resumed else []
    res = cli("sweep", p, "--offsets", "-10:20:5", "--resume", *flag, "-o", out, "-q", "--workers", "1")
    assert res.exit_code == 2, res.stderr
    no_traceback(res)
    assert f"began {'with' if began else 'without'} --summary-only" in res.stderr
    same = ["--summary-only"] if began else []
    res = cli("sweep", p, "--offsets", "-10:20:5", "--resume", *same, "-o", out, "-q", "--workers", "1")
    assert res.exit_code == 0, res.stderr
    with h5py.File(out) as f:
        assert bool(f.attrs["summary_only"]) == began and f.attrs["complete"]


@pytest.mark.parametrize("value", [{"a": 1}, [1, 2], 10**400])
def test_a_sweep_axis_value_that_is_no_plain_value_is_refused(cli, tmp_path, value):
    """Found by the fuzz run of test_sweep_specs in CI: a mapping as an axis value crashed the
    validation ('unhashable type: dict'), an integer beyond any float the normalisation
    (OverflowError); both are exit 2 naming the key."""
    data = yaml.safe_load(small(tmp_path).read_text())
    data["sweep"] = {"set": {"name": [value]}}
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(data))
    res = cli("sweep", p, "-o", tmp_path / "o.h5", "-q")
    assert res.exit_code == 2, res.stderr
    no_traceback(res)
    assert f"{p}: sweep.set.name: values must be plain numbers, strings or booleans" in res.stderr


def test_the_workers_warm_before_their_first_case_and_the_parent_stays_cold():
    """Each worker ran :mod:`auvsim.app.sweep.warm`'s short closed loop in its initializer (its
    first case is then as fast as the next ones); the sweep's own process, which imports the
    module too, runs nothing."""
    from auvsim.app.sweep import warm

    ex = sw.LocalExecutor(1)
    ex.prepare()
    try:
        probe = "__import__('auvsim.app.sweep.warm', fromlist=['WARMED']).WARMED"
        assert ex._pool.submit(eval, probe).result() is True
    finally:
        ex.close()
    assert warm.WARMED is False
    assert executors.WORKER_PRELOAD[-1] == "auvsim.app.sweep.warm"


def test_short_cases_go_to_the_workers_in_chunks():
    """One case a task until a case has finished; then about CHUNK_S of work a task by the recent
    cases' median time, at most MAX_CHUNK, one for long cases, and small chunks for the last cases
    so that they still spread over the workers."""
    ex = sw.LocalExecutor(2)
    pending = [{}] * 100
    assert ex._chunk(pending) == 1
    for _ in range(5):
        ex._learn({"wall_time_s": 0.01})
    ex._learn({"wall_time_s": math.nan})  # a case whose worker died: no time
    assert ex._chunk(pending) == executors.MAX_CHUNK == 8
    assert ex._chunk(pending[:20]) == 2 and ex._chunk(pending[:5]) == 1
    for _ in range(40):
        ex._learn({"wall_time_s": 0.03})
    assert ex._chunk(pending) == 3 and len(ex._case_s) == 32
    for _ in range(32):
        ex._learn({"wall_time_s": 2.5})
    assert ex._chunk(pending) == 1
    assert executors.run_cases([]) == []
