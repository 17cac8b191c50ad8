"""Scenario validation: ``auvsim.scenario.load_scenario`` and ``ScenarioError.problems``.

Every problem must be one line naming the file and the dotted key, and every problem
of a file must be reported at once.
"""

from __future__ import annotations

import math
from pathlib import Path

import pydantic
import pytest
import yaml

from auvsim.scenario import Scenario, ScenarioError, load_scenario

PAPER = sorted((Path(__file__).resolve().parents[1] / "scenarios" / "paper").glob("*.yaml"))


def problems_of(path) -> list[str]:
    with pytest.raises(ScenarioError) as ei:
        load_scenario(path)
    probs = ei.value.problems
    assert isinstance(probs, list) and probs, "ScenarioError.problems must be a non-empty list"
    assert all(isinstance(p, str) and "\n" not in p for p in probs)
    assert str(ei.value) == "\n".join(probs)
    return probs


def problem_for(probs: list[str], path, key: str) -> str:
    """The one problem that names ``key`` (and the file)."""
    hits = [p for p in probs if p.startswith(f"{path}: {key}:")]
    assert len(hits) == 1, f"expected exactly one problem '{path}: {key}: ...' in {probs}"
    return hits[0]


# -- valid files ------------------------------------------------------------------------


def test_paper_scenarios_exist():
    assert len(PAPER) == 6


@pytest.mark.parametrize("path", PAPER, ids=lambda p: p.stem)
def test_paper_scenario_loads_and_returns_its_text(path):
    sc, text = load_scenario(path)
    assert isinstance(sc, Scenario)
    assert text == path.read_text(encoding="utf-8")
    raw = yaml.safe_load(text)
    assert sc.name == raw["name"]
    assert sc.controller.model == raw["controller"]["model"]
    assert sc.controller.weights.mode == raw["controller"]["weights"]["mode"]
    assert sc.initial.offset_m == raw["initial"]["offset_m"]
    assert sc.n_steps == round(raw["duration_s"] / raw["dt_s"])


def test_load_scenario_accepts_str_path(write_scenario, minimal):
    p = write_scenario(minimal)
    sc, _ = load_scenario(str(p))
    assert sc.name == "minimal" and sc.dt_s == 0.2 and sc.n_steps == 20


def test_defaults_are_filled(write_scenario, minimal):
    sc, _ = load_scenario(write_scenario(minimal))
    assert sc.controller.beta_max_rad == 0.5
    assert sc.controller.weights.Pc == 150.0
    assert sc.estimator.kind == "ekf"


def test_scenario_is_frozen(write_scenario, minimal):
    sc, _ = load_scenario(write_scenario(minimal))
    with pytest.raises(pydantic.ValidationError):
        sc.dt_s = 1.0  # type: ignore[misc]


# -- files that are not scenario mappings -----------------------------------------------


def test_missing_file(tmp_path):
    p = tmp_path / "nope.yaml"
    (msg,) = problems_of(p)
    assert msg.startswith(str(p)) and "no such file" in msg


def test_directory_instead_of_file(tmp_path):
    (msg,) = problems_of(tmp_path)
    assert msg.startswith(str(tmp_path)) and "directory" in msg


def test_not_utf8(tmp_path):
    p = tmp_path / "latin1.yaml"
    p.write_bytes(b"name: caf\xe9\n")
    (msg,) = problems_of(p)
    assert msg.startswith(str(p)) and "UTF-8" in msg


@pytest.mark.parametrize(
    "text, line, column",
    [
        ("name: x\ndt_s: 0.2\nseed: a: b\n", 3, 8),  # mapping values are not allowed here
        ("name: x\ninitial:\n\toffset_m: 3\n", 3, 1),  # a tab cannot start a token
        ("name: [1, 2\ndt_s: 0.2\n", 2, 5),  # unclosed flow sequence
    ],
    ids=["mapping-in-scalar", "tab", "unclosed-list"],
)
def test_invalid_yaml_gives_line_and_column(write_scenario, text, line, column):
    p = write_scenario(text)
    (msg,) = problems_of(p)
    assert msg.startswith(f"{p}: invalid YAML")
    assert f"line {line}, column {column}" in msg


@pytest.mark.parametrize(
    "text", ["", "\n\n", "# just a comment\n", "---\n"], ids=["empty", "blank", "comment", "doc-marker"]
)
def test_empty_file(write_scenario, text):
    p = write_scenario(text)
    (msg,) = problems_of(p)
    assert msg.startswith(str(p)) and "empty" in msg


@pytest.mark.parametrize("text, kind", [("- 1\n- 2\n", "list"), ("42\n", "int"), ("just a string\n", "str")])
def test_top_level_not_a_mapping(write_scenario, text, kind):
    p = write_scenario(text)
    (msg,) = problems_of(p)
    assert msg.startswith(str(p)) and "mapping" in msg and kind in msg


@pytest.mark.parametrize(
    "text",
    [
        "!!python/object/apply:os.system ['touch {marker}']\n",
        "name: !!python/object/apply:os.system ['touch {marker}']\ninitial: {{offset_m: 1}}\n",
        "name: x\nvehicle: !!python/object/new:os.system ['touch {marker}']\n",
    ],
    ids=["top-level", "value", "object-new"],
)
def test_python_tags_are_rejected_without_execution(write_scenario, tmp_path, text):
    marker = tmp_path / "EXECUTED"
    p = write_scenario(text.format(marker=marker))
    (msg,) = problems_of(p)
    assert msg.startswith(f"{p}: invalid YAML")
    assert "python/object" in msg
    assert not marker.exists(), "the YAML tag was executed"


# -- one problem per case: the message names the file and the dotted key -------------------


def _set(d: dict, dotted: str, value):
    *parents, last = dotted.split(".")
    for k in parents:
        d = d.setdefault(k, {})
    d[last] = value


def _del(d: dict, dotted: str):
    *parents, last = dotted.split(".")
    for k in parents:
        d = d[k]
    del d[last]


BAD_VALUES = [
    # key, value, words expected in the message
    ("dt_s", -0.1, "greater than 0"),
    ("dt_s", 0, "greater than 0"),
    ("dt_s", "abc", "valid number"),
    ("duration_s", [1, 2], "valid number"),
    ("seed", -1, "greater than or equal to 0"),
    ("seed", 1.5, "integer"),
    ("name", 5, "string"),
    ("name", "has space", "pattern"),
    ("name", "", "at least 1"),
    ("initial", 3, "dictionary"),
    ("initial.pitch_rad", 4.0, "less than or equal"),
    ("cruise_speed_mps", 0, "greater than 0"),
    ("reference.altitude_m", -5, "greater than 0"),
    ("controller.horizon_steps", 0, "greater than or equal to 1"),
    ("controller.horizon_steps", 2.5, "integer"),
    ("controller.beta_max_rad", 2.0, "less than or equal to 1.5707963"),
    ("controller.beta_max_rad", 1.5708, "less than or equal to 1.5707963"),
    ("controller.beta_max_rad", 0, "greater than 0"),
    ("controller.model", "pid", "'lti', 'ltv', 'nmpc' or 'open_loop'"),
    ("controller.weights.mode", "adaptive", "'constant' or 'state_dependent'"),
    ("controller.weights.Pc", -1, "greater than 0"),
    ("controller.weights", [1, 2], "dictionary"),
    ("controller.solver.max_iter", 0, "greater than or equal to 1"),
    ("seafloor.model", "bumpy", "'flat', 'filtered_noise' or 'profile'"),
    ("sensors.altitude.std_m", -0.1, "greater than or equal to 0"),
    ("estimator.kind", "ukf", "'ekf' or 'truth'"),
    ("metrics.settle_band_m", 0, "greater than 0"),
    ("simulation.substeps", 0, "greater than or equal to 1"),
]


@pytest.mark.parametrize("key, value, words", BAD_VALUES, ids=[f"{k}={v!r}" for k, v, _ in BAD_VALUES])
def test_bad_value_names_file_and_key(write_scenario, minimal, key, value, words):
    _set(minimal, key, value)
    p = write_scenario(minimal)
    probs = problems_of(p)
    assert len(probs) == 1, probs
    msg = problem_for(probs, p, key)
    assert words in msg


NON_FINITE = [
    ("dt_s", ".nan"),
    ("duration_s", ".inf"),
    ("cruise_speed_mps", ".inf"),
    ("initial.offset_m", ".nan"),
    ("initial.offset_m", "-.inf"),
    ("initial.heave_mps", ".nan"),
    ("reference.altitude_m", ".inf"),
    ("controller.beta_max_rad", ".nan"),
    ("controller.weights.a", ".inf"),
    ("sensors.altitude.std_m", ".nan"),
]


@pytest.mark.parametrize("key, literal", NON_FINITE, ids=[f"{k}={v}" for k, v in NON_FINITE])
def test_nan_and_inf_are_rejected(write_scenario, minimal, key, literal):
    placeholder = "__NONFINITE__"
    _set(minimal, key, placeholder)
    text = yaml.safe_dump(minimal, sort_keys=False).replace(placeholder, literal)
    assert yaml.safe_load(text) is not None
    p = write_scenario(text)
    probs = problems_of(p)
    assert len(probs) == 1, probs
    msg = problem_for(probs, p, key)
    assert "finite" in msg or "greater than" in msg or "less than" in msg


@pytest.mark.parametrize(
    "key",
    [
        "foo",
        "controller.weights.foo",
        "controller.foo",
        "initial.offset",
        "seafloor.sinusoid_m",
        "sensors.sonar",
        "estimator.process_std.z",
    ],
)
def test_unknown_key(write_scenario, minimal, key):
    _set(minimal, key, 1)
    p = write_scenario(minimal)
    probs = problems_of(p)
    assert len(probs) == 1, probs
    assert "unknown key" in problem_for(probs, p, key)


@pytest.mark.parametrize(
    "key",
    [
        "name",
        "initial",
        "initial.offset_m",
        "controller",
        "controller.model",
        "controller.weights",
        "controller.weights.mode",
    ],
)
def test_missing_required_key(write_scenario, minimal, key):
    _del(minimal, key)
    p = write_scenario(minimal)
    probs = problems_of(p)
    assert len(probs) == 1, probs
    assert "missing" in problem_for(probs, p, key)


# -- impossible combinations --------------------------------------------------------------


@pytest.mark.parametrize("offset", [-50.0, -60.0, -1e4])
def test_offset_at_or_below_the_floor_is_rejected(write_scenario, minimal, offset):
    minimal["initial"]["offset_m"] = offset
    p = write_scenario(minimal)
    probs = problems_of(p)
    msg = next(m for m in probs if m.startswith(f"{p}: initial.offset_m:"))
    assert "reference.altitude_m" in msg


def test_offset_just_above_the_floor_is_accepted(write_scenario, minimal):
    minimal["initial"]["offset_m"] = -49.5
    sc, _ = load_scenario(write_scenario(minimal))
    assert sc.initial.offset_m == -49.5


def test_offset_below_floor_is_one_problem_naming_the_key(write_scenario, minimal):
    minimal["initial"]["offset_m"] = -60.0
    p = write_scenario(minimal)
    probs = problems_of(p)
    assert len(probs) == 1, probs
    problem_for(probs, p, "initial.offset_m")


@pytest.mark.parametrize("amin", [50.0, 80.0])
def test_altitude_min_not_below_reference(write_scenario, minimal, amin):
    minimal["controller"]["state_bounds"] = {"altitude_min_m": amin}
    p = write_scenario(minimal)
    probs = problems_of(p)
    assert len(probs) == 1, probs
    assert "reference.altitude_m" in problem_for(probs, p, "controller.state_bounds.altitude_min_m")


def test_altitude_min_below_reference_is_accepted(write_scenario, minimal):
    minimal["controller"]["state_bounds"] = {"altitude_min_m": 10.0}
    sc, _ = load_scenario(write_scenario(minimal))
    assert sc.controller.state_bounds.altitude_min_m == 10.0


def test_duration_shorter_than_one_step(write_scenario, minimal):
    minimal["duration_s"] = 0.1
    p = write_scenario(minimal)
    probs = problems_of(p)
    assert len(probs) == 1
    problem_for(probs, p, "duration_s")


@pytest.mark.parametrize(
    "seafloor",
    [
        {"model": "profile"},
        {"model": "profile", "csv": "floor.csv", "sinusoid": {"amplitude_m": 1, "wavelength_m": 50}},
        {"model": "flat", "csv": "floor.csv"},
        {"model": "filtered_noise", "sinusoid": {"amplitude_m": 1, "wavelength_m": 50}},
    ],
    ids=["profile-without-source", "profile-with-both", "csv-on-flat", "sinusoid-on-noise"],
)
def test_seafloor_profile_source_combinations(write_scenario, minimal, seafloor):
    minimal["seafloor"] = seafloor
    p = write_scenario(minimal)
    probs = problems_of(p)
    assert len(probs) == 1, probs
    msg = problem_for(probs, p, "seafloor")
    assert "csv" in msg and "sinusoid" in msg and "profile" in msg


@pytest.mark.parametrize("source", [{"csv": "floor.csv"}, {"sinusoid": {"amplitude_m": 2, "wavelength_m": 100}}])
def test_seafloor_profile_with_one_source_is_accepted(write_scenario, minimal, source):
    minimal["seafloor"] = {"model": "profile", **source}
    sc, _ = load_scenario(write_scenario(minimal))
    assert sc.seafloor.model == "profile"


# -- several problems at once -------------------------------------------------------------


def test_all_field_problems_reported_at_once(write_scenario, minimal):
    del minimal["name"]
    minimal["dt_s"] = -1
    minimal["bogus"] = True
    minimal["controller"]["horizon_steps"] = 0
    minimal["controller"]["beta_max_rad"] = 3.0
    minimal["controller"]["weights"]["foo"] = 1
    del minimal["initial"]["offset_m"]
    p = write_scenario(minimal)
    probs = problems_of(p)
    for key in [
        "name",
        "dt_s",
        "bogus",
        "controller.horizon_steps",
        "controller.beta_max_rad",
        "controller.weights.foo",
        "initial.offset_m",
    ]:
        problem_for(probs, p, key)
    assert len(probs) == 7, probs


def test_all_combination_problems_reported_at_once(write_scenario, minimal):
    minimal["initial"]["offset_m"] = -70.0
    minimal["controller"]["state_bounds"] = {"altitude_min_m": 60.0}
    minimal["duration_s"] = 0.1
    p = write_scenario(minimal)
    probs = problems_of(p)
    assert any(m.startswith(f"{p}: initial.offset_m:") for m in probs)
    problem_for(probs, p, "controller.state_bounds.altitude_min_m")
    problem_for(probs, p, "duration_s")


def test_problem_lines_all_start_with_the_file(write_scenario, minimal):
    minimal["dt_s"] = math.pi * 10  # > 10
    minimal["seed"] = "x"
    p = write_scenario(minimal, name="sub dir/odd name.yaml")
    probs = problems_of(p)
    assert len(probs) == 2
    assert all(m.startswith(f"{p}: ") for m in probs)


def test_field_and_combination_problems_reported_together(write_scenario, minimal):
    minimal["dt_s"] = -1
    minimal["initial"]["offset_m"] = -70.0
    p = write_scenario(minimal)
    probs = problems_of(p)
    problem_for(probs, p, "dt_s")
    assert any(m.startswith(f"{p}: initial.offset_m:") for m in probs), probs
