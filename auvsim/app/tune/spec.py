"""What ``auvsim tune`` searches and against what: the parameters (dotted scenario keys with a
range or a list of choices), the objectives, the offsets of each trial's region-of-attraction
sweep, from the command line or the scenario's ``tune:`` block; every problem found before any
case runs (exit 2, one line each)."""

from __future__ import annotations

import copy
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from ...core.errors import ScenarioError
from ...scenario import parse_yaml, read_text, scenario_from_dict, set_dotted
from ..sweep import OFFSET_KEY, REFINE_TOL_M, parse_offsets

# name -> (direction, unit, meaning); the order is the order of the study's values
OBJECTIVES: dict[str, tuple[str, str, str]] = {
    "region": (
        "maximize",
        "m",
        "the region of attraction over the offset: the refined upper edge of the interval "
        "around the smallest |offset|, or the region's measure when it is not one interval",
    ),
    "settling": (
        "minimize",
        "s",
        "the settling time at the scenario's own offset (a run that does not converge counts as its duration_s)",
    ),
    "oscillation": ("minimize", "rad", "the input oscillation (reversal amplitude) at the scenario's own offset"),
    "effort": ("minimize", "rad", "the input effort at the scenario's own offset: the total variation of beta"),
}
DEFAULT_OBJECTIVES = ("region", "settling", "oscillation")
SAMPLERS = ("nsga2", "tpe")
# the paper's sweeps' grid (-40:150:10) stops below the region of its state-dependent weight (fig. 7's
# reaches 280 m in 250 s: a sweep -40:600:40 measured it), where every trial's region would be cut
# at the top: the default goes to 400 m, in steps of 20 m (the bisection refines the edges)
DEFAULT_OFFSETS = "-40:400:20"
DEFAULT_TRIALS = 20

# the weights of the cost (eqs. 28-30) and the ranges searched by default, a decade or more on
# either side of the paper's P_c = 150, R_c = 10, a = 0.2, b = 5, on a log scale
WEIGHTS = "controller.weights."
PAPER_WEIGHTS = {WEIGHTS + "Pc": 150.0, WEIGHTS + "Rc": 10.0, WEIGHTS + "a": 0.2, WEIGHTS + "b": 5.0}
DEFAULT_RANGES = {
    WEIGHTS + "Pc": (10.0, 2000.0),
    WEIGHTS + "Rc": (0.5, 200.0),
    WEIGHTS + "a": (0.01, 5.0),
    WEIGHTS + "b": (0.25, 100.0),
}
# the weights each mode reads (mpc/cost.py): a weight the mode ignores would only dilute the search
MODE_WEIGHTS = {"constant": ("Pc", "Rc"), "state_dependent": ("Rc", "a", "b")}
NOT_PARAMETERS = {
    OFFSET_KEY: "the offset is the axis of each trial's region sweep (--offsets)",
    "seed": "the seed is the study's (--seed), not a parameter",
}


@dataclass(frozen=True)
class Param:
    """One searched scenario key: a float or integer range (``log``: sampled on a log scale), or a
    list of choices."""

    key: str
    kind: str  # "float", "int" or "choice"
    low: float | int | None = None
    high: float | int | None = None
    log: bool = False
    choices: tuple = ()

    def to_json(self) -> dict:
        return {
            "key": self.key,
            "kind": self.kind,
            "low": self.low,
            "high": self.high,
            "log": self.log,
            "choices": list(self.choices),
        }

    def describe(self) -> str:
        if self.kind == "choice":
            return f"{self.key} in {{{', '.join(map(str, self.choices))}}}"
        return f"{self.key} in [{self.low:g}, {self.high:g}]{' (log)' if self.log else ''}"


@dataclass
class TuneSpec:
    """A tune: the base scenario (without its ``tune:`` and ``sweep:`` blocks), what is searched,
    the objectives and each trial's sweep."""

    source: str
    text: str
    base: dict
    base_dir: Path
    params: list[Param]
    objectives: list[str]
    offsets: list[float]
    resolution_m: float
    trials: int
    seed: int
    sampler: str
    population: int
    own_offset_m: float
    own_values: dict = field(default_factory=dict)  # the base scenario's value of each parameter

    def identity(self) -> dict:
        """What makes two tunes the same study (``--resume`` compares it): everything but the number
        of trials, which a resumed study may extend (and NSGA-II's population, made from the first
        run's number of trials and kept by the study)."""
        return {
            "scenario_sha256": hashlib.sha256(self.text.encode()).hexdigest(),
            "params": [p.to_json() for p in self.params],
            "objectives": list(self.objectives),
            "offsets": list(self.offsets),
            "resolution_m": self.resolution_m,
            "seed": self.seed,
            "sampler": self.sampler,
        }

    def directions(self) -> list[str]:
        return [OBJECTIVES[o][0] for o in self.objectives]

    def offsets_of_trial(self) -> list[float]:
        """The grid of a trial's sweep: the offsets, with the scenario's own (where settling and
        oscillation are read) added when it is not on them."""
        offs = list(self.offsets)
        if not any(math.isclose(o, self.own_offset_m, abs_tol=1e-9) for o in offs):
            offs = sorted(offs + [self.own_offset_m])
        return offs

    def scenario_with(self, values: dict) -> dict:
        """The base scenario as a mapping with ``values`` (dotted key -> value) set."""
        data = copy.deepcopy(self.base)
        for k, v in values.items():
            set_dotted(data, k, v)
        return data


def _number(text: str):
    """A range end as a number: an int when written as one, else a float; None when not a number."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        v = float(text)
    except ValueError:
        return None
    return v if math.isfinite(v) else None


def parse_param(item: str) -> Param:
    """``KEY=LOW:HIGH`` (``:log`` for a log scale; an integer range when both ends are written as
    integers) or ``KEY=V1,V2,...`` (choices, read as YAML scalars)."""
    from ..sweep import parse_scalar

    where = f"--param {item!r}"
    if "=" not in item:
        raise ScenarioError([f"{where}: expected KEY=LOW:HIGH[:log] or KEY=V1,V2,..."])
    key, _, rhs = item.partition("=")
    key, rhs = key.strip(), rhs.strip()
    if not key or any(not p for p in key.split(".")):
        raise ScenarioError([f"{where}: KEY must be a dotted scenario key such as controller.weights.Rc"])
    if ":" in rhs:
        parts = rhs.split(":")
        log = len(parts) == 3 and parts[2].strip() == "log"
        if len(parts) not in (2, 3) or (len(parts) == 3 and not log):
            raise ScenarioError([f"--param {key}: expected LOW:HIGH or LOW:HIGH:log, got {rhs!r}"])
        return _range(
            key, _number(parts[0].strip()), _number(parts[1].strip()), log, f"--param {key}", f"{parts[0]}:{parts[1]}"
        )
    tokens = [t.strip() for t in rhs.split(",")]
    if not rhs or any(t == "" for t in tokens):
        raise ScenarioError(
            [f"--param {key}: expected LOW:HIGH[:log] or two or more comma-separated choices, got {rhs!r}"]
        )
    return _choices(key, [parse_scalar(t, key) for t in tokens], f"--param {key}")


def _range(key: str, lo, hi, log: bool, where: str, given) -> Param:
    if lo is None or hi is None or isinstance(lo, bool) or isinstance(hi, bool):
        raise ScenarioError([f"{where}: LOW and HIGH must be finite numbers, got {given!r}"])
    if not lo < hi:
        raise ScenarioError([f"{where}: the range is empty (LOW {lo:g} must be below HIGH {hi:g})"])
    if log and lo <= 0:
        raise ScenarioError([f"{where}: a log range needs LOW > 0, got {lo:g}"])
    kind = "int" if isinstance(lo, int) and isinstance(hi, int) else "float"
    return Param(key, kind, lo if kind == "int" else float(lo), hi if kind == "int" else float(hi), log)


def _choices(key: str, values: list, where: str) -> Param:
    if len(values) < 2:
        raise ScenarioError([f"{where}: expected two or more choices, got {len(values)}"])
    if any(isinstance(v, (dict, list)) or v is None for v in values):
        raise ScenarioError([f"{where}: choices must be plain numbers, strings or booleans"])
    if len({json.dumps(v) for v in values}) != len(values):
        raise ScenarioError([f"{where}: a choice is given twice"])
    return Param(key, "choice", choices=tuple(values))


def _file_param(key: str, v, where: str) -> Param:
    """A parameter of the ``tune.params`` mapping: ``[LOW, HIGH]``, ``[LOW, HIGH, log]``,
    ``{low:, high:, log:}`` or ``{choices: [...]}``."""
    if isinstance(v, dict):
        unknown = sorted(set(v) - {"low", "high", "log", "choices"})
        if unknown:
            raise ScenarioError([f"{where}: unknown key {unknown[0]!r} (expected low, high, log or choices)"])
        if "choices" in v:
            if not isinstance(v["choices"], list):
                raise ScenarioError([f"{where}.choices: expected a list of values"])
            return _choices(key, v["choices"], where)
        log = v.get("log", False)
        if not isinstance(log, bool):
            raise ScenarioError([f"{where}.log: expected true or false, got {log!r}"])
        return _range(
            key, _yaml_number(v.get("low")), _yaml_number(v.get("high")), log, where, [v.get("low"), v.get("high")]
        )
    if isinstance(v, list) and len(v) in (2, 3) and (len(v) == 2 or v[2] == "log"):
        return _range(key, _yaml_number(v[0]), _yaml_number(v[1]), len(v) == 3, where, v[:2])
    raise ScenarioError([f"{where}: expected [LOW, HIGH], [LOW, HIGH, log], {{low, high, log}} or {{choices: [...]}}"])


def _yaml_number(v):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    return v if math.isfinite(v) else None


def _get_dotted(data: dict, key: str):
    d = data
    for p in key.split("."):
        if not isinstance(d, dict) or p not in d:
            return None
        d = d[p]
    return d


def load_tune(
    path: Path,
    params: list[str],
    objectives: str | None,
    offsets: str | None,
    resolution: float | None,
    trials: int | None,
    seed: int | None,
    sampler: str | None,
) -> TuneSpec:
    """Read the base scenario and its optional ``tune:`` block (the command line overrides it) and
    check everything that can be checked without running: each parameter is a scenario key
    whose both ends (or every choice) make a valid scenario, the objectives are known, the
    offsets and the resolution are good. Raises ``ScenarioError`` (exit 2)."""
    text = read_text(path)
    data = parse_yaml(text, str(path))
    if not isinstance(data, dict):
        scenario_from_dict(data, str(path))  # the standard message
    data = dict(data)
    block = data.pop("tune", None)
    data.pop("sweep", None)  # a file may serve `auvsim sweep` too; its axes are not the tune's
    if block is None:
        block = {}
    if not isinstance(block, dict):
        raise ScenarioError(
            [f"{path}: tune: expected a mapping with params, objectives, offsets, resolution, trials, seed, sampler"]
        )
    known = ("params", "objectives", "offsets", "resolution", "trials", "seed", "sampler")
    for k in block:
        if k not in known:
            raise ScenarioError([f"{path}: tune.{k}: unknown key (expected {', '.join(known)})"])
    base = scenario_from_dict(copy.deepcopy(data), str(path))  # the base itself is valid, or nothing runs

    # the parameters: the command line's, else the file's, else the weights the scenario's mode reads
    plist: list[tuple[Param, str]] = []
    if params:
        for item in params:
            p = parse_param(item)
            plist.append((p, f"--param {p.key}"))
    elif block.get("params") is not None:
        fp = block["params"]
        if not isinstance(fp, dict) or not fp:
            raise ScenarioError([f"{path}: tune.params: expected a mapping of dotted scenario keys to ranges"])
        for k, v in fp.items():
            plist.append((_file_param(str(k), v, f"{path}: tune.params.{k}"), f"{path}: tune.params.{k}"))
    else:
        mode = getattr(getattr(base.controller, "weights", None), "mode", None)
        if mode not in MODE_WEIGHTS:
            raise ScenarioError(
                [
                    f"{path}: controller.model {base.controller.model!r} has no cost weights to tune "
                    "by default; name the parameters with --param KEY=LOW:HIGH or tune.params"
                ]
            )
        for w in MODE_WEIGHTS[mode]:
            lo, hi = DEFAULT_RANGES[WEIGHTS + w]
            plist.append((Param(WEIGHTS + w, "float", lo, hi, True), f"the default parameter {WEIGHTS + w}"))
    dumped = base.model_dump(mode="json")
    # a range written in whole numbers is an integer range only for a key that holds an integer
    # (controller.horizon_steps); Rc: [2, 50] is a float range
    plist = [
        (
            Param(p.key, "float", float(p.low), float(p.high), p.log)
            if p.kind == "int" and isinstance(_get_dotted(dumped, p.key), float)
            else p,
            where,
        )
        for p, where in plist
    ]
    seen = set()
    for p, where in plist:
        if p.key in seen:
            raise ScenarioError([f"{where}: given twice"])
        seen.add(p.key)
        if p.key in NOT_PARAMETERS:
            raise ScenarioError([f"{where}: not a parameter ({NOT_PARAMETERS[p.key]})"])
        ends = p.choices if p.kind == "choice" else (p.low, p.high)
        for v in ends:
            trial = copy.deepcopy(data)
            try:
                set_dotted(trial, p.key, v)
                scenario_from_dict(trial, str(path))
            except ScenarioError as exc:
                what = "choice" if p.kind == "choice" else ("LOW" if v == p.low else "HIGH")
                first = exc.problems[0]
                first = first[len(f"{path}: ") :] if first.startswith(f"{path}: ") else first
                if first.split(": ", 1)[-1].startswith("unknown key"):
                    raise ScenarioError([f"{where}: not a key of this scenario ({first})"]) from None
                shown = f"{v:g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else repr(v)
                raise ScenarioError([f"{where}: {what} {shown} is outside the scenario schema ({first})"]) from None

    # the objectives
    if objectives is not None:
        names, where = [o.strip() for o in objectives.split(",")], "--objectives"
    elif block.get("objectives") is not None:
        names, where = block["objectives"], f"{path}: tune.objectives"
        if isinstance(names, str):
            names = [o.strip() for o in names.split(",")]
        if not isinstance(names, list):
            raise ScenarioError([f"{where}: expected a list of objectives ({', '.join(OBJECTIVES)})"])
    else:
        names, where = list(DEFAULT_OBJECTIVES), "objectives"
    for o in names:
        if o not in OBJECTIVES:
            raise ScenarioError([f"{where}: unknown objective {o!r} (expected {', '.join(OBJECTIVES)})"])
    if len(set(names)) != len(names) or not names:
        raise ScenarioError([f"{where}: expected one or more distinct objectives ({', '.join(OBJECTIVES)})"])

    # each trial's sweep
    if offsets is not None:
        offs = parse_offsets(offsets)
    elif block.get("offsets") is not None:
        fo = block["offsets"]
        if isinstance(fo, str):
            offs = parse_offsets(fo, f"{path}: tune.offsets")
        elif isinstance(fo, list) and fo and all(_yaml_number(v) is not None for v in fo):
            offs = sorted({float(v) for v in fo})
        else:
            raise ScenarioError([f"{path}: tune.offsets: expected START:STOP:STEP or a list of numbers"])
    else:
        offs = parse_offsets(DEFAULT_OFFSETS)
    if len(offs) < 2:
        raise ScenarioError(
            [
                f"{'--offsets' if offsets is not None else f'{path}: tune.offsets'}: a region over "
                f"the offset needs two or more offsets, got {len(offs)}"
            ]
        )
    res, rwhere = (
        (resolution, "--resolution")
        if resolution is not None
        else (block.get("resolution", REFINE_TOL_M), f"{path}: tune.resolution")
    )
    if _yaml_number(res) is None or res <= 0:
        raise ScenarioError([f"{rwhere}: expected a number of metres > 0, got {res!r}"])
    n, nwhere = (
        (trials, "--trials") if trials is not None else (block.get("trials", DEFAULT_TRIALS), f"{path}: tune.trials")
    )
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 100_000:
        raise ScenarioError([f"{nwhere}: expected a whole number from 1 to 100000, got {n!r}"])
    s, swhere = (seed, "--seed") if seed is not None else (block.get("seed", 0), f"{path}: tune.seed")
    if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s < 2**32:
        raise ScenarioError([f"{swhere}: expected a whole number from 0 to 2**32 - 1, got {s!r}"])
    sm, smwhere = (
        (sampler, "--sampler") if sampler is not None else (block.get("sampler", "nsga2"), f"{path}: tune.sampler")
    )
    if sm not in SAMPLERS:
        raise ScenarioError([f"{smwhere}: unknown sampler {sm!r} (expected {', '.join(SAMPLERS)})"])
    params_only = [p for p, _ in plist]
    own = {}
    for p in params_only:
        v = _get_dotted(dumped, p.key)
        own[p.key] = v
    # NSGA-II's generation: a quarter of the trials (at least 4, at most optuna's default 50), so
    # that a study of a few dozen trials has generations beyond its random first one
    population = max(4, min(50, n // 4))
    return TuneSpec(
        str(path),
        text,
        data,
        path.parent,
        params_only,
        list(names),
        offs,
        float(res),
        n,
        s,
        sm,
        population,
        float(base.initial.offset_m),
        own,
    )


def exported_scenario(spec: TuneSpec, values: dict, header: str) -> str:
    """The base scenario with ``values`` set, as YAML text headed by the comment ``header``;
    validated (a study's values always make a valid scenario: their ends were checked)."""
    import yaml

    data = spec.scenario_with(values)
    scenario_from_dict(copy.deepcopy(data), spec.source)
    body = yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
    return "".join(f"# {line}\n" for line in header.splitlines()) + body
