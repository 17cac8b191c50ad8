"""Results do not change under refactoring: today's outputs, recorded as test data, bit for bit.

``tests/data/golden.json`` holds, for the six paper scenarios, a sweep, the
pure-Python path and NMPC, the SHA-256 of every non-timing dataset of the
results files that ``auvsim run`` / ``auvsim sweep`` wrote, and every summary
figure except wall times. It was recorded with ``python tests/test_golden.py
--record`` on main before the domain split (auvsim 0.1.0) and must not be
re-recorded to make a change pass: a difference is a changed result.

Tolerances: none for the linear controllers and the pure-Python path (hashes of
the raw bytes); NMPC (IPOPT) to 1e-6 on the rudder and the summary figures,
since an interior-point solve is equal only to its own tolerance.

What is compared is what 0.1.0 wrote: datasets and figures added later are not in
the golden data. One figure changed meaning by design, listed in
:data:`REFINED`: the verdict of a converged run whose input chatters became
"converged, oscillating" (issue 11); everything else must be equal. The oscillation figure
itself changed by design once more (a noise floor, issue 22): recordings made before say so by
lacking ``oscillation_measure`` and are compared with that change only (:data:`MEASURE_1_REFINED`).
It changed a third time, with the verdict (issue 33: hunting cycles, judged over the last 20 s):
``python tests/test_golden.py --record-verdicts`` reruns every case on this platform and, in
golden.json and in every platform recording alike, replaces the figures of :data:`VERDICT_KEYS`
by today's and stamps ``oscillation_measure`` 3, after checking that every other figure agrees with
that recording to :data:`ROUNDING` (the runs are the same runs; only their judgement changed).
Against a recording of measure 3 the verdicts are compared exactly and the oscillation figures
to :data:`ROUNDING` (they were computed on one platform for every recording); against an older
one with that change only (:func:`refined_for`).

Bit for bit holds on one numerics platform (:func:`auvsim.core.numerics.platform`: the
code paths PIQP, OpenBLAS and NumPy pick for the CPU). 0.1.0 was recorded with
PIQP's AVX-512 build: on an AVX2 machine its AVX2 build and its generic build each
give other bits of fig. 6's rudder, so the same code gives other last bits there
(summary figures within 6.3e-13 relative). ``tests/data/golden_platforms.json`` therefore
holds, per platform, a recording of the same cases made on that platform with
``python tests/test_golden.py --record-platform``, which refuses a platform that
already has one and refuses to record unless every figure agrees with 0.1.0's to
:data:`ROUNDING`. A test compares bit for bit against its platform's recording; on
a platform with none, against 0.1.0's: bit for bit if equal, else the figures to
:data:`ROUNDING` (the dataset hashes cannot be compared across platforms).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper"
GOLDEN = ROOT / "tests" / "data" / "golden.json"
PLATFORMS = ROOT / "tests" / "data" / "golden_platforms.json"
# across numerics platforms: |new - old| <= ROUNDING * max(1, |old|) for a float figure
# (measured between an AVX-512 and an AVX2 machine: at most 6.3e-13)
ROUNDING = 1e-9
TIMING = ("solver/solve_time_s", "step_time_s", "solve_time")  # solve_time: the CF layer's copy
SWEEP_OFFSETS = "-40:150:10"  # the recorded grid: 20 offsets x 4 configurations
SWEEP_ARGS = [
    "--set",
    "controller.model=lti,ltv",
    "--set",
    "controller.weights.mode=constant,state_dependent",
    "--workers",
    "2",
    "-q",
]
# pure-Python path (AUVSIM_NUMBA=0): short versions of two paper cases
PURE = {"fig4_ltv_const_20m": 12, "fig6_ltv_sdw_50m": 12, "fig3_lti_const_50m": 12}
NMPC_DURATION_S = 20
CLI_CASE = "fig6_ltv_sdw_50m"  # the paper case that goes through the command itself


def _auvsim(args, env=None, cwd=None):
    res = subprocess.run(
        [sys.executable, "-m", "auvsim", *args],
        capture_output=True,
        text=True,
        timeout=900,
        env=dict(os.environ, **(env or {})),
        cwd=cwd,
        stdin=subprocess.DEVNULL,
    )
    assert res.returncode == 0, res.stderr
    return res


def _is_timing(key: str) -> bool:
    return key.endswith("_ms") or key in ("wall_time_s",)


def _fingerprint_group(g) -> dict:
    """Hash of every non-timing dataset below ``g`` and the non-timing summary figures."""
    import h5py

    out: dict = {"datasets": {}, "summary": {}}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset) and name not in TIMING and not name.startswith("summary"):
            a = np.ascontiguousarray(obj[()])
            out["datasets"][name] = hashlib.sha256(a.tobytes()).hexdigest()[:20]

    g.visititems(visit)
    if "summary" in g:
        for k, v in g["summary"].attrs.items():
            if _is_timing(k):
                continue
            v = v.decode() if isinstance(v, bytes) else (v.item() if isinstance(v, np.generic) else v)
            out["summary"][k] = None if isinstance(v, float) and math.isnan(v) else v
    return out


def _scenario_with(src: Path, dest: Path, **top) -> Path:
    text = src.read_text()
    lines = text.splitlines()
    for k, v in top.items():
        lines = [f"{k}: {v}" if ln.startswith(f"{k}:") else ln for ln in lines]
    dest.write_text("\n".join(lines) + "\n")
    return dest


def paper_run(name: str, tmp: Path) -> dict:
    """The fingerprint of a paper case's results file: written by a real ``auvsim run`` process for
    :data:`CLI_CASE` (the quick start's), by ``auvsim.simulate`` and ``Result.save`` in this process
    for the others (which ``test_api`` proves bit-identical to the command's file)."""
    import h5py

    out = tmp / f"{name}.h5"
    if name == CLI_CASE:
        _auvsim(["run", str(PAPER / f"{name}.yaml"), "-o", str(out), "-q"])
    else:
        import auvsim

        auvsim.simulate(auvsim.load_scenario(PAPER / f"{name}.yaml")).save(out)
    with h5py.File(out) as f:
        return _fingerprint_group(f)


def pure_run(name: str, duration: float, tmp: Path) -> dict:
    import h5py

    scen = _scenario_with(PAPER / f"{name}.yaml", tmp / f"pure-{name}.yaml", duration_s=duration)
    out = tmp / f"pure-{name}.h5"
    _auvsim(["run", str(scen), "-o", str(out), "-q"], env={"AUVSIM_NUMBA": "0"})
    with h5py.File(out) as f:
        return _fingerprint_group(f)


def sweep_run(tmp: Path, offsets: str = SWEEP_OFFSETS) -> dict:
    import h5py

    out = tmp / "sweep.h5"
    _auvsim(["sweep", str(PAPER / "fig5_ltv_const_50m.yaml"), "--offsets", offsets, *SWEEP_ARGS, "-o", str(out)])
    res = {}
    with h5py.File(out) as f:
        rows = f["cases"][:]
        for r in rows:
            key = r["key"].decode()
            fp = _fingerprint_group(f["cases_data"][key])
            fp["row"] = {
                n: (r[n].decode() if isinstance(r[n], bytes) else r[n].item())
                for n in rows.dtype.names
                if not _is_timing(n)
            }
            fp["row"] = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in fp["row"].items()}
            res[key] = fp
    return res


def nmpc_run(tmp: Path) -> dict:
    import h5py

    text = (PAPER / "fig5_ltv_const_50m.yaml").read_text().replace("model: ltv", "model: nmpc")
    scen = tmp / "nmpc.yaml"
    scen.write_text(text)
    scen = _scenario_with(scen, scen, duration_s=NMPC_DURATION_S)
    out = tmp / "nmpc.h5"
    _auvsim(["run", str(scen), "-o", str(out), "-q"])
    with h5py.File(out) as f:
        fp = _fingerprint_group(f)
        fp["beta"] = f["control/beta_rad"][()].tolist()
    return fp


def record(tmp: Path) -> dict:
    data = {"auvsim_version": "0.1.0", "paper": {}, "pure_python": {}}
    for p in sorted(PAPER.glob("*.yaml")):
        data["paper"][p.stem] = paper_run(p.stem, tmp)
    for name, dur in PURE.items():
        data["pure_python"][name] = pure_run(name, dur, tmp)
    data["sweep"] = sweep_run(tmp)
    data["nmpc"] = nmpc_run(tmp)
    return data


def platform_record(data: dict) -> dict:
    """The part of :func:`record` that is compared bit for bit (NMPC is compared to IPOPT's
    tolerance anyway)."""
    return {k: data[k] for k in ("paper", "pure_python", "sweep")}


# -- the tests ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def golden():
    """The cases' reference and whether it is this platform's own recording: a dict like
    golden.json's with the key ``"exact"`` and the figures' refinements (``"refined"``)."""
    from auvsim.core.numerics import platform

    data = json.loads(GOLDEN.read_text())
    own = json.loads(PLATFORMS.read_text()).get(platform()) if PLATFORMS.exists() else None
    if own is not None:
        return {**data, **platform_record(own), "exact": True, "refined": refined_for(own.get("oscillation_measure"))}
    return {**data, "exact": False, "refined": refined_for(data.get("oscillation_measure"))}


# figure -> test(0.1.0 value, value now): refinements by design (see the module docstring)
REFINED = {
    "verdict": lambda old, new: new == old or (old == "converged" and new == "converged, oscillating"),
    "verdict_rule": lambda old, new: new in (old, f"{old}; oscillating: input oscillation > 1 rad"),
}
# the oscillation measure of the recordings made from now on (a record says so in its key
# "oscillation_measure"): 3 counts hunting cycles and the verdict judges the last 20 s (issue 33);
# 2 counted each reversal above a noise floor of 10 % of beta_max (issue 22), 1 (no key) the whole
# move above 2 %. A recording of measure 1 is compared with the change to 2 only: the new figure
# cannot exceed the old one (the floor only takes away), and a verdict may move between converged
# and converged, oscillating; everything else bit for bit.
OSCILLATION_MEASURE = 3
_RULE_SUFFIX = "; oscillating: input oscillation > 1 rad"
_RULE_SUFFIX_3 = "; oscillating: input oscillation over the last 20 s > 1 rad"
MEASURE_1_REFINED = {
    "oscillation_rad": lambda old, new: new <= old,
    "verdict": lambda old, new: new == old or {old, new} == {"converged", "converged, oscillating"},
    "verdict_rule": lambda old, new: new == old or new.removesuffix(_RULE_SUFFIX) == old.removesuffix(_RULE_SUFFIX),
}
# the figures issue 33 changed by design, which --record-verdicts replaces in every recording
VERDICT_KEYS = (
    "verdict",
    "verdict_rule",
    "oscillation_rad",
    "oscillation_transient_rad",
    "oscillation_steady_rad",
    "oscillation_window_start_s",
)


def _verdict_rule_core(rule: str) -> str:
    return rule.removesuffix(_RULE_SUFFIX_3).removesuffix(_RULE_SUFFIX)


def refined_for(measure) -> dict:
    """The refinements a recording of oscillation measure ``measure`` is compared with. Measure 3
    (today's): the verdict exactly, the oscillation figures to ROUNDING (recomputed on one
    platform for every recording by --record-verdicts). Older: the oscillation figures are not
    comparable, a verdict may move between converged and converged, oscillating and its rule by
    its oscillating suffix; every other figure as it was."""
    if measure == OSCILLATION_MEASURE:
        return {k: _rounding for k in VERDICT_KEYS if k.startswith("oscillation")}
    return {
        "oscillation_rad": lambda old, new: True,
        "verdict": MEASURE_1_REFINED["verdict"],
        "verdict_rule": lambda old, new: _verdict_rule_core(old) == _verdict_rule_core(new),
    }


def _rounding(old, new) -> bool:
    """Equal, or both floats within :data:`ROUNDING`."""
    if old == new:
        return True
    return isinstance(old, float) and isinstance(new, float) and abs(new - old) <= ROUNDING * max(1.0, abs(old))


def _same_figures(got: dict, want: dict, where: str, exact: bool = True, refined: dict = REFINED):
    for k, v in want.items():
        same = refined.get(k, (lambda old, new: old == new) if exact else _rounding)
        assert same(v, got.get(k)), f"{where}: {k} is {got.get(k)!r}, was {v!r}"


def _bitwise(got: dict, want: dict) -> bool:
    try:
        _compare(got, want, "", True)
    except AssertionError:
        return False
    return True


def _compare(got: dict, want: dict, where: str, exact: bool, refined: dict = REFINED):
    """Figures and dataset hashes equal; with ``exact`` False (another platform's recording),
    equal or else the figures to :data:`ROUNDING`."""
    if not exact and _bitwise(got, want):
        return
    _same_figures(got["summary"], want["summary"], f"{where}: summary", exact, refined)
    if exact:
        for k, h in want["datasets"].items():
            assert got["datasets"].get(k) == h, f"{where}: dataset {k} differs"


@pytest.mark.parametrize("name", [p.stem for p in sorted(PAPER.glob("*.yaml"))])
def test_paper_scenarios_bit_identical(name, golden, tmp_path):
    _compare(paper_run(name, tmp_path), golden["paper"][name], name, golden["exact"], golden["refined"])


@pytest.mark.parametrize("name", list(PURE))
def test_pure_python_path_bit_identical(name, golden, tmp_path):
    _compare(
        pure_run(name, PURE[name], tmp_path),
        golden["pure_python"][name],
        f"pure-Python {name}",
        golden["exact"],
        golden["refined"],
    )


@pytest.mark.parametrize(
    "offsets,cases",
    [
        pytest.param("-40:150:60", 16, id="every-60-m"),  # -40, 20, 80, 140 m: a fifth of the recorded grid
        pytest.param(SWEEP_OFFSETS, 80, id="recorded-grid", marks=pytest.mark.thorough),
    ],
)
def test_sweep_bit_identical(golden, tmp_path, offsets, cases):
    """The sweep (its command, 2 workers, 4 configurations) against the recorded one: every case
    it runs, bit for bit. The everyday suite runs every sixth offset of the recorded grid."""
    got = sweep_run(tmp_path, offsets)
    want = golden["sweep"]
    assert len(got) == cases and set(got) <= set(want), ("the sweep's case keys differ", sorted(set(got) - set(want)))
    if offsets == SWEEP_OFFSETS:
        assert set(got) == set(want), "the sweep's case keys differ"
    for key in got:
        _same_figures(got[key]["row"], want[key]["row"], f"sweep case {key}: row", golden["exact"], golden["refined"])
        _compare(got[key], want[key], f"sweep case {key}", golden["exact"], golden["refined"])


def test_the_comparison_across_platforms_is_rounding_and_no_more():
    want = {"summary": {"cost": 15886.386395836227, "verdict": "converged", "n": 7}, "datasets": {"a": "h1"}}
    same = {"summary": dict(want["summary"]), "datasets": {"a": "h1"}}
    rounded = {"summary": {**want["summary"], "cost": 15886.386395836233}, "datasets": {"a": "h2"}}
    _compare(same, want, "w", True)
    _compare(same, want, "w", False)
    _compare(rounded, want, "w", False)  # another platform: figures to ROUNDING, hashes not comparable
    with pytest.raises(AssertionError, match="dataset a differs"):
        _compare({**rounded, "summary": want["summary"]}, want, "w", True)
    with pytest.raises(AssertionError, match="cost"):
        _compare(rounded, want, "w", True)
    off = {"summary": {**want["summary"], "cost": 15886.386395836227 * (1 + 3 * ROUNDING)}, "datasets": {}}
    with pytest.raises(AssertionError, match="cost"):
        _compare(off, want, "w", False)
    for k, v in (("verdict", "diverged"), ("n", 8)):  # not floats: equal on every platform
        with pytest.raises(AssertionError, match=k):
            _compare({"summary": {**want["summary"], k: v}, "datasets": {}}, want, "w", False)


def test_a_recording_of_an_older_oscillation_measure_is_compared_with_that_change_only():
    """Against a recording of an older measure (no key, 1 or 2) a verdict may move between converged
    and converged, oscillating, its rule by the oscillating suffix, the oscillation figure is not
    compared; against one of measure 3 the verdict is exact and the oscillation figures agree to
    ROUNDING; every other figure is compared as before either way."""
    old = {
        "verdict": "converged, oscillating",
        "oscillation_rad": 231.1,
        "cost": 1.5,
        "verdict_rule": "|tracking error| <= 1 m; oscillating: input oscillation > 1 rad",
    }
    now = {
        "verdict": "converged",
        "oscillation_rad": 242.8,
        "oscillation_steady_rad": 0.0,
        "cost": 1.5,
        "verdict_rule": "|tracking error| <= 1 m",
    }
    for measure in (None, 1, 2):
        _same_figures(now, old, "w", True, refined_for(measure))
        with pytest.raises(AssertionError, match="cost"):
            _same_figures({**now, "cost": 1.6}, old, "w", True, refined_for(measure))
        with pytest.raises(AssertionError, match="verdict"):
            _same_figures({**now, "verdict": "not converged"}, old, "w", True, refined_for(measure))
    three = refined_for(OSCILLATION_MEASURE)
    _same_figures(now, now, "w", True, three)
    _same_figures({**now, "oscillation_rad": 242.8 * (1 + ROUNDING / 2)}, now, "w", True, three)
    for k, v in (("verdict", "converged, oscillating"), ("oscillation_rad", 242.9), ("verdict_rule", "x")):
        with pytest.raises(AssertionError, match=k):
            _same_figures({**now, k: v}, now, "w", True, three)


def test_every_recording_is_of_todays_oscillation_measure():
    """--record-verdicts stamped golden.json and every platform recording; a new one made by
    --record-platform is stamped too."""
    assert json.loads(GOLDEN.read_text()).get("oscillation_measure") == OSCILLATION_MEASURE
    for name, rec in json.loads(PLATFORMS.read_text()).items():
        assert rec.get("oscillation_measure") == OSCILLATION_MEASURE, name


def test_the_numerics_platform_names_the_code_paths_loaded():
    import piqp  # noqa: F401

    from auvsim.core import numerics

    here = numerics.platform()
    assert here.startswith(f"{__import__('platform').machine()}; PIQP ")
    assert numerics.piqp_module() in here and f"piqp.{numerics.piqp_module()}" in sys.modules
    assert f"OpenBLAS {numerics.openblas_core()}" in here and f"NumPy {numerics.numpy_simd()}" in here
    # OPENBLAS_CORETYPE picks another kernel set, and the platform says so
    code = "from auvsim.core import numerics; print(numerics.openblas_core())"
    if numerics.openblas_core() != "unknown":
        out = subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            check=True,
            env=dict(os.environ, OPENBLAS_CORETYPE="Prescott"),
        ).stdout.strip()
        assert out not in ("unknown", numerics.openblas_core())
    # the names agree with what the CPU says it has (x86-64 Linux): PIQP's AVX-512 build exactly
    # when the CPU has AVX-512F, else its AVX2 build when it has AVX2; NumPy's level likewise
    cpuinfo = Path("/proc/cpuinfo")
    if __import__("platform").machine() == "x86_64" and cpuinfo.exists():
        flags = set(next(ln for ln in cpuinfo.read_text().splitlines() if ln.startswith("flags")).split())
        want = "piqp_python_avx512" if "avx512f" in flags else "piqp_python_avx2" if "avx2" in flags else "piqp_python"
        assert numerics.piqp_module() == want
        assert numerics.numpy_simd().startswith("AVX512") == ("avx512f" in flags)
        assert (numerics.numpy_simd() == "AVX2") == ("avx2" in flags and "avx512f" not in flags)


def test_nmpc_equal_to_ipopt_tolerance(golden, tmp_path):
    pytest.importorskip("casadi")
    got, want = nmpc_run(tmp_path), golden["nmpc"]
    np.testing.assert_allclose(got["beta"], want["beta"], rtol=0, atol=1e-6)
    for k, v in want["summary"].items():
        if k in golden["refined"]:
            assert golden["refined"][k](v, got["summary"][k]), k
        elif isinstance(v, float):
            assert got["summary"][k] == pytest.approx(v, rel=1e-6, abs=1e-6), k
        else:
            assert got["summary"][k] == v, k


def record_platform(tmp: Path) -> str:
    """Add this platform's recording to :data:`PLATFORMS` (see the module docstring); returns
    the platform. Refuses a platform already recorded, or figures off 0.1.0's."""
    from auvsim.core.numerics import platform

    here = platform()
    have = json.loads(PLATFORMS.read_text()) if PLATFORMS.exists() else {}
    if here in have:
        sys.exit(f"{PLATFORMS}: {here!r} is recorded already; a difference from it is a changed result")
    data = platform_record(record(tmp))
    base = json.loads(GOLDEN.read_text())
    refined = refined_for(base.get("oscillation_measure"))
    for sec in ("paper", "pure_python"):
        for name, fp in data[sec].items():
            _same_figures(fp["summary"], base[sec][name]["summary"], f"{sec} {name}", False, refined)
    for key, fp in data["sweep"].items():
        _same_figures(fp["row"], base["sweep"][key]["row"], f"sweep {key}", False, refined)
        _same_figures(fp["summary"], base["sweep"][key]["summary"], f"sweep {key}", False, refined)
    have[here] = {**data, "oscillation_measure": OSCILLATION_MEASURE}
    PLATFORMS.write_text(json.dumps(have, indent=1, sort_keys=True) + "\n")
    return here


def _rejudge(fresh: dict, rec: dict, where: str, bad: list, changed: list) -> dict:
    """``rec`` (a case's figures in a recording) with :data:`VERDICT_KEYS` from ``fresh`` (the same
    case run today), after checking every other figure against it to ROUNDING; appends to ``bad``
    what disagrees and to ``changed`` a verdict that moved."""
    for k, v in rec.items():
        if k not in VERDICT_KEYS and not _rounding(v, fresh.get(k)):
            bad.append(f"{where}: {k} is {fresh.get(k)!r}, recorded {v!r}")
    if "verdict" in rec and rec["verdict"] != fresh.get("verdict"):
        changed.append((where, f"{rec['verdict']} -> {fresh.get('verdict')}"))
    return {**rec, **{k: fresh[k] for k in VERDICT_KEYS if k in fresh}}


def record_verdicts(tmp: Path) -> list[str]:
    """Issue 33's re-recording (see the module docstring): every case rerun on this platform, the
    figures of :data:`VERDICT_KEYS` replaced in golden.json and in every platform recording, each
    stamped with :data:`OSCILLATION_MEASURE`; refuses (writing nothing) when any other figure
    differs from a recording by more than ROUNDING. Returns the verdicts that changed."""
    fresh = record(tmp)
    base = json.loads(GOLDEN.read_text())
    plats = json.loads(PLATFORMS.read_text()) if PLATFORMS.exists() else {}
    bad: list[str] = []
    changed: list[str] = []

    def case(key: str) -> str:
        row = fresh["sweep"][key]["row"]
        return f"sweep {row['controller.model']}/{row['controller.weights.mode']} {row['initial.offset_m']:g} m"

    for label, rec in (("golden.json", base), *((f"platform {k}", v) for k, v in plats.items())):
        moved: list = []
        for sec in ("paper", "pure_python"):
            for name, fp in rec[sec].items():
                fp["summary"] = _rejudge(
                    fresh[sec][name]["summary"], fp["summary"], f"{label} {sec} {name}", bad, moved
                )
        for key, fp in rec["sweep"].items():
            fp["row"] = _rejudge(fresh["sweep"][key]["row"], fp["row"], f"{label} {case(key)} row", bad, [])
            fp["summary"] = _rejudge(fresh["sweep"][key]["summary"], fp["summary"], f"{label} {case(key)}", bad, moved)
        changed.extend(f"{where}: {what}" for where, what in sorted(moved))
        if "nmpc" in rec:
            got = fresh["nmpc"]["summary"]
            for k, v in rec["nmpc"]["summary"].items():  # IPOPT's tolerance, as test_nmpc_equal_to_ipopt_tolerance
                if k not in VERDICT_KEYS and not (
                    v == got.get(k)
                    or (
                        isinstance(v, float)
                        and isinstance(got.get(k), float)
                        and abs(v - got[k]) <= 1e-6 * max(1.0, abs(v))
                    )
                ):
                    bad.append(f"{label} nmpc: {k} is {got.get(k)!r}, recorded {v!r}")
            rec["nmpc"]["summary"] = {**rec["nmpc"]["summary"], **{k: got[k] for k in VERDICT_KEYS if k in got}}
        rec["oscillation_measure"] = OSCILLATION_MEASURE
    if bad:
        sys.exit(
            "not re-recorded: other figures differ from the recordings (a changed result, not a changed "
            "judgement):\n" + "\n".join(bad[:40])
        )
    GOLDEN.write_text(json.dumps(base, indent=1, sort_keys=True) + "\n")
    PLATFORMS.write_text(json.dumps(plats, indent=1, sort_keys=True) + "\n")
    return changed


def record_stopped_sweep(tmp: Path) -> list[str]:
    """Issue 36's re-recording of the sweep: a sweep's runs stop once decided by default
    (``simulation.stop_when_decided``), so the golden sweep's runs are shorter. The sweep is rerun on
    this platform and checked against every recording: the same cases, each with the same verdict
    and a run no longer than recorded; then it replaces the sweep of golden.json and of every
    platform recording (their figures are this platform's: another platform compares them to
    ROUNDING, as it did 0.1.0's). Refuses, writing nothing, when a verdict differs. Returns what
    changed, for the commit."""
    fresh = sweep_run(tmp)
    base = json.loads(GOLDEN.read_text())
    plats = json.loads(PLATFORMS.read_text()) if PLATFORMS.exists() else {}
    bad: list[str] = []
    said: list[str] = []
    for label, rec in (("golden.json", base), *((f"platform {k}", v) for k, v in plats.items())):
        old = rec["sweep"]
        if set(old) != set(fresh):
            bad.append(f"{label}: the sweep's case keys differ")
            continue
        full = sum(fp["summary"]["end_time_s"] for fp in old.values())
        stopped = sum(fp["summary"]["end_time_s"] for fp in fresh.values())
        figures = changed = 0
        for key, fp in fresh.items():
            was = old[key]["summary"]
            if fp["summary"]["verdict"] != was["verdict"] or fp["row"]["verdict"] != old[key]["row"]["verdict"]:
                bad.append(f"{label} sweep case {key}: verdict {was['verdict']!r} -> {fp['summary']['verdict']!r}")
            if fp["summary"]["end_time_s"] > was["end_time_s"]:
                bad.append(
                    f"{label} sweep case {key}: ran {fp['summary']['end_time_s']} s, recorded {was['end_time_s']} s"
                )
            moved = [k for k, v in was.items() if not _rounding(v, fp["summary"].get(k))]
            figures += len(moved)
            changed += bool(moved)
        said.append(
            f"{label}: {len(fresh)} cases, 0 verdicts changed, {changed} cases with other figures ({figures} "
            f"figures), simulated {full:.0f} s -> {stopped:.0f} s ({full / stopped:.2f}x fewer)"
        )
        rec["sweep"] = fresh
    if bad:
        sys.exit("not re-recorded:\n" + "\n".join(bad[:40]))
    GOLDEN.write_text(json.dumps(base, indent=1, sort_keys=True) + "\n")
    PLATFORMS.write_text(json.dumps(plats, indent=1, sort_keys=True) + "\n")
    return said


if __name__ == "__main__":  # pragma: no cover
    import tempfile

    if sys.argv[1:] == ["--record-stopped-sweep"]:
        with tempfile.TemporaryDirectory() as d:
            print("\n".join(record_stopped_sweep(Path(d))))
        sys.exit(0)

    if sys.argv[1:] == ["--record-platform"]:
        with tempfile.TemporaryDirectory() as d:
            print(f"recorded {record_platform(Path(d))!r} in {PLATFORMS}")
        sys.exit(0)
    if sys.argv[1:] == ["--record-verdicts"]:
        with tempfile.TemporaryDirectory() as d:
            moved = record_verdicts(Path(d))
        print(
            f"re-judged every recording in {GOLDEN} and {PLATFORMS} (oscillation measure {OSCILLATION_MEASURE}); "
            f"verdicts changed: {len(moved)}"
        )
        print("\n".join(moved))
        sys.exit(0)
    if "--record" not in sys.argv:
        sys.exit(
            "usage: python tests/test_golden.py --record   (only on the main that defines the results)\n"
            "       python tests/test_golden.py --record-platform   (a new numerics platform)\n"
            "       python tests/test_golden.py --record-verdicts   (issue 33: re-judge every recording)\n"
            "       python tests/test_golden.py --record-stopped-sweep   (issue 36: the sweep's runs stop once decided)"
        )
    with tempfile.TemporaryDirectory() as d:
        GOLDEN.parent.mkdir(parents=True, exist_ok=True)
        GOLDEN.write_text(json.dumps(record(Path(d)), indent=1, sort_keys=True) + "\n")
    print(f"wrote {GOLDEN}")
