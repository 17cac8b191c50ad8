"""Issue 23, item 5: every key of the scenario schema says what it means, its unit and its default
(what yaml-language-server's hover shows), and the command line completes ``--set`` keys and
the fixed option values, and shows those choices in ``--help``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import auvsim

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))


# -- the schema's descriptions ----------------------------------------------------------------


def schema_properties(schema: dict) -> dict[str, list[dict]]:
    """Every property of ``schema`` by dotted key, through ``$ref``/``$defs``, ``anyOf``/``oneOf``/
    ``allOf`` members and array items: key -> the property nodes (one per union member that has it)."""
    defs = schema.get("$defs", {})
    found: dict[str, list[dict]] = {}

    def resolve(node, seen):
        while isinstance(node, dict) and "$ref" in node:
            name = node["$ref"].rsplit("/", 1)[-1]
            if name in seen:  # a recursive definition: walked once
                return {}
            seen = seen | {name}
            node = defs[name]
        return node, seen

    def walk(node, prefix, seen):
        got = resolve(node, seen)
        if not got:
            return
        node, seen = got
        for k in ("anyOf", "oneOf", "allOf"):
            for member in node.get(k, []):
                walk(member, prefix, seen)
        for name, prop in node.get("properties", {}).items():
            key = f"{prefix}{name}"
            found.setdefault(key, []).append(prop)
            walk(prop, key + ".", seen)
        if isinstance(node.get("items"), dict):
            walk(node["items"], prefix, seen)

    walk(schema, "", frozenset())
    return found


@pytest.fixture(scope="module")
def scenario_props():
    return schema_properties(auvsim.json_schema("scenario"))


def description(props, key: str) -> str:
    return props[key][0].get("description") or ""


def test_every_scenario_property_has_a_description(scenario_props):
    nodes = [(k, p) for k, ps in scenario_props.items() for p in ps]
    missing = sorted({k for k, p in nodes if not str(p.get("description") or "").strip()})
    described = len(nodes) - sum(1 for k, p in nodes if not str(p.get("description") or "").strip())
    keys_described = sum(1 for k in scenario_props if k not in missing)
    assert not missing, (
        f"{described} of {len(nodes)} property nodes ({keys_described} of {len(scenario_props)} "
        f"dotted keys) have a description; missing: {', '.join(missing)}"
    )
    assert len(scenario_props) > 90  # the walk reached the blocks of every registered model
    print(f"{described} of {len(nodes)} property nodes, {keys_described} of {len(scenario_props)} keys: 100 %")


def test_every_definition_property_has_a_description():
    """Counted the other way, per model of ``$defs`` (how the issue counted 18 of 91)."""
    schema = auvsim.json_schema("scenario")
    rows = [
        (f"{name}.{k}", p)
        for name, d in [("<top>", schema), *schema["$defs"].items()]
        for k, p in d.get("properties", {}).items()
    ]
    missing = [k for k, p in rows if not p.get("description")]
    assert not missing, f"{len(rows) - len(missing)} of {len(rows)} have a description; missing: {missing}"


UNIT_SUFFIXES = {"_radps": "rad/s", "_rad": "rad", "_mps": "m/s", "_m": "m", "_s": "s"}


def test_descriptions_name_the_unit_and_the_default(scenario_props):
    """A key whose name ends in a unit says that unit in brackets; every leaf says its default or
    that it is required."""
    bad_unit, bad_default = [], []
    for key, nodes in scenario_props.items():
        if key.startswith("sweep"):  # the sweep section is not a scenario key (auvsim sweep's axes)
            continue
        leaf = key.rsplit(".", 1)[-1]
        unit = next((u for sfx, u in UNIT_SUFFIXES.items() if leaf.endswith(sfx)), None)
        for p in nodes:
            d = p.get("description", "")
            if unit and f"[{unit}]" not in d and f"[{unit}," not in d:
                bad_unit.append(f"{key}: {d}")
            if "default" not in d and "required" not in d:
                bad_default.append(f"{key}: {d}")
    assert not bad_unit, "\n".join(bad_unit)
    assert not bad_default, "\n".join(bad_default)


def test_specific_hovers(scenario_props):
    d = description(scenario_props, "duration_s")
    assert "[s]" in d and "default 250" in d
    assert "[s]" in description(scenario_props, "dt_s") and "default 0.2" in description(scenario_props, "dt_s")
    assert "required" in description(scenario_props, "initial.offset_m")
    assert "required" in description(scenario_props, "name")
    for node in scenario_props["controller.weights.Pc"]:
        assert "input (rudder) weight" in node["description"] and "P_c" in node["description"]
        assert "default 150" in node["description"]
    for node in scenario_props["controller.weights.Rc"]:
        assert "pitch weight" in node["description"] and "R_c" in node["description"]
    for key in ("controller.weights.a", "controller.weights.b"):
        assert "P_c = a kappa_hat^2 + b" in scenario_props[key][0]["description"]
    assert "[rad]" in description(scenario_props, "controller.beta_max_rad")
    assert "tau_f" in description(scenario_props, "seafloor.tau_s") and "default 20" in description(
        scenario_props, "seafloor.tau_s"
    )
    # a key of several controllers keeps its meaning in each; a block's own key says its choice
    assert {p["description"] for p in scenario_props["controller.horizon_steps"]} == {
        "prediction horizon N [control steps]; default 30"
    }
    models = {p["description"].split(":")[0] for p in scenario_props["controller.model"]}
    assert {"lti", "ltv", "nmpc", "open_loop"} <= models


def test_descriptions_are_short(scenario_props):
    long = [
        f"{k} ({len(p['description'])})" for k, ps in scenario_props.items() for p in ps if len(p["description"]) > 160
    ]
    assert not long, long


def test_the_shipped_schema_has_the_descriptions():
    import json

    shipped = schema_properties(json.loads((ROOT / "schemas" / "scenario.schema.json").read_text()))
    assert all(p.get("description") for ps in shipped.values() for p in ps)


# -- completion and help --------------------------------------------------------------------------


def test_set_keys_are_the_schemas_dotted_scalar_keys(scenario_props):
    from auvsim.app.cli import set_keys

    keys = set_keys()
    for k in (
        "duration_s",
        "controller.horizon_steps",
        "controller.weights.Pc",
        "seafloor.tau_s",
        "estimator.process_std.x_f",
        "initial.offset_m",
        "vehicle",
        "vehicle.length_scale",
        "sensors.pitch.std_rad",
        "controller.ltv.trust_region_rad",
        "controller.nmpc.max_time_s",
    ):
        assert k in keys, k
        assert keys[k][0], k
    # blocks (mappings), lists and the sweep section are not --set keys
    for k in ("controller", "controller.weights", "seafloor.sinusoid", "controller.steps", "sweep", "sweep.seeds"):
        assert k not in keys, k
    assert set(keys) <= set(scenario_props)
    assert keys["controller.model"][1] == ["lti", "ltv", "nmpc", "open_loop"]
    assert keys["controller.weights.mode"][1] == ["constant", "state_dependent"]
    assert "piqp" in keys["controller.qp_solver"][1]
    assert keys["controller.horizon_steps"][1] == []


def test_complete_set_keys():
    from auvsim.app.cli import complete_set

    got = complete_set("controller.hor")
    assert [v for v, _ in got] == ["controller.horizon_steps="]
    assert "default 30" in got[0][1] and "control steps" in got[0][1]
    values = [v for v, _ in complete_set("controller.weights.")]
    assert "controller.weights.Pc=" in values and "controller.weights.mode=" in values
    assert all(v.startswith("controller.weights.") and v.endswith("=") for v in values)
    assert "duration_s=" in [v for v, _ in complete_set("")]
    assert complete_set("no_such_key") == []
    # help for the menus: one short line, Rich markup escaped (Typer renders it, "[s]" kept)
    from rich.markup import render

    for _, help_ in complete_set(""):
        assert "\n" not in help_ and len(render(help_).plain) <= 60, help_
    assert "[s]" in render(dict(complete_set("dt_s"))["dt_s="]).plain


def test_complete_set_values():
    from auvsim.app.cli import complete_set

    assert [v for v, _ in complete_set("controller.model=")] == [
        "controller.model=lti",
        "controller.model=ltv",
        "controller.model=nmpc",
        "controller.model=open_loop",
    ]
    assert [v for v, _ in complete_set("controller.model=lti,l")] == ["controller.model=lti,ltv"]
    assert [v for v, _ in complete_set("estimator.discretisation=r")] == ["estimator.discretisation=rk4"]
    assert complete_set("duration_s=") == []  # a free value: nothing to offer


def _command(*path):
    import typer.main

    from auvsim.app.cli import app

    cmd = typer.main.get_command(app)
    for name in path:
        cmd = cmd.commands[name]
    return cmd


def _complete_param(cmd, name: str, incomplete: str) -> list[str]:
    import typer

    param = next(p for p in cmd.params if p.name == name)
    ctx = typer.Context(cmd, info_name=cmd.name)
    return [item.value for item in param.shell_complete(ctx, incomplete)]


def test_format_and_schema_kind_complete_their_choices():
    assert _complete_param(_command("report"), "fmt", "") == ["html", "md"]
    assert _complete_param(_command("report"), "fmt", "m") == ["md"]
    assert _complete_param(_command("schema"), "kind", "") == ["scenario", "vehicle"]
    assert _complete_param(_command("schema"), "kind", "v") == ["vehicle"]
    assert _complete_param(_command("sweep"), "set_", "controller.horizon") == ["controller.horizon_steps="]


def test_shell_completion_end_to_end():
    """What the installed completion script asks the program (zsh's protocol)."""

    def complete(line):
        env = dict(ENV, _AUVSIM_COMPLETE="complete_zsh", _TYPER_COMPLETE_ARGS=line)
        res = subprocess.run([sys.executable, "-m", "auvsim"], env=env, capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stderr
        return res.stdout

    assert '"html"' in complete("auvsim report --format ") and '"md"' in complete("auvsim report --format ")
    assert '"vehicle"' in complete("auvsim schema ")
    out = complete("auvsim sweep s.yaml --set controller.horizon_s")
    assert '"controller.horizon_steps="' in out and "[control steps]" in out


def test_help_shows_the_choices(cli):
    res = cli("report", "--help")
    assert res.exit_code == 0
    assert "<html|md>" in res.stdout and "<str>" not in res.stdout
    res = cli("schema", "--help")
    assert res.exit_code == 0
    assert "<scenario|vehicle>" in res.stdout and "<str>" not in res.stdout
    res = cli("sweep", "--help")
    assert res.exit_code == 0
    assert "--set KEY=V1,V2,..." in res.stdout and "<list[str]>" not in res.stdout


def test_choices_are_enforced(cli, tmp_path):
    res = cli("schema", "bogus")
    assert res.exit_code == 2
    assert "'scenario', 'vehicle'" in res.stderr
    res = cli("report", str(tmp_path / "x.h5"), "--format", "pdf")
    assert res.exit_code == 2
    assert "'html', 'md'" in res.stderr
    res = cli("schema", "vehicle")
    assert res.exit_code == 0 and '"auvsim vehicle"' in res.stdout
