"""``auvsim run --set KEY=V`` (issue 35, item 6): the keys, values, parser and completion of
``sweep --set``, one value a key; the run uses them and its file records them; a bad item is one
line naming it, exit 2, and nothing written."""

from __future__ import annotations

import json

import pytest
import yaml


@pytest.fixture
def scenario(tmp_path, minimal):
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(minimal), encoding="utf-8")
    return path


def _attrs(h5):
    import h5py

    with h5py.File(h5, "r") as f:
        return dict(f.attrs), len(f["time_s"])


def test_set_changes_the_run_and_is_recorded_beside_the_file_text(cli, scenario, tmp_path):
    plain, changed = tmp_path / "plain.h5", tmp_path / "changed.h5"
    assert cli("run", scenario, "-o", plain, "-q").exit_code == 0
    res = cli("run", scenario, "-o", changed, "-q", "--set", "duration_s=2.0", "--set", "controller.horizon_steps=12")
    assert res.exit_code == 0, res.stderr
    (a, n_plain), (b, n_changed) = _attrs(plain), _attrs(changed)
    assert "scenario_set_json" not in a
    assert json.loads(b["scenario_set_json"]) == {"duration_s": 2.0, "controller.horizon_steps": 12}
    assert b["scenario_yaml"] == a["scenario_yaml"] == scenario.read_text(encoding="utf-8")  # the file as it is
    assert (n_plain, n_changed) == (20, 10)  # 4 s and 2 s of 0.2 s steps


@pytest.mark.parametrize(
    "item,named",
    [
        ("controller.horizn_steps=12", "controller.horizn_steps: unknown key"),
        ("controller.horizon_steps=abc", "controller.horizon_steps"),
        ("controller.horizon_steps=10,20", "--set controller.horizon_steps: a run takes one value"),
        ("controller.horizon_steps", "expected KEY="),
        ("sweep.offsets=1", "--set sweep.offsets"),
    ],
)
def test_a_bad_set_is_one_line_naming_it_exit_2_nothing_written(cli, scenario, tmp_path, item, named):
    out = tmp_path / "out.h5"
    res = cli("run", scenario, "-o", out, "-q", "--set", item)
    assert res.exit_code == 2, (res.stdout, res.stderr)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and named in lines[0] and "Traceback" not in res.stderr, res.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == [scenario]


def test_run_and_sweep_share_the_parser_and_the_completion():
    import typer.main

    from auvsim.app import cli
    from auvsim.app.sweep.spec import parse_run_sets

    commands = typer.main.get_command(cli.app).commands
    options = {name: next(p for p in commands[name].params if "--set" in p.opts) for name in ("run", "sweep")}
    assert all(o.multiple for o in options.values())
    # the same completion: the scenario keys, then a key's fixed values
    assert [c.value for c in options["run"].shell_complete(None, "controller.mod")] == ["controller.model="]
    assert [c.value for c in options["run"].shell_complete(None, "controller.model=l")] == [
        c.value for c in options["sweep"].shell_complete(None, "controller.model=l")
    ]
    assert parse_run_sets(
        ["controller.model=ltv", "duration_s=2.5", "controller.ltv.linearise_about=shifted_tail"]
    ) == {"controller.model": "ltv", "duration_s": 2.5, "controller.ltv.linearise_about": "shifted_tail"}
