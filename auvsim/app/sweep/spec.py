"""The sweep's specification: a base scenario and its axes, expanded into cases.

A sweep is a base scenario plus axes: the initial offsets, any scenario keys by
dotted name (``--set``), and Monte Carlo repetitions (``--seeds``). The cases
are the Cartesian product; every case is validated before any runs.
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...core import interrupt
from ...scenario import ScenarioError, parse_yaml, read_text, scenario_from_dict, set_dotted

OFFSET_KEY = "initial.offset_m"
MAX_CASES = 200_000


@dataclass
class SweepSpec:
    """A base scenario (its text, parsed, and its folder) and the axes swept over it."""

    source: str
    text: str
    base: dict
    base_dir: Path
    axes: dict[str, list]  # dotted key -> values; OFFSET_KEY first when swept
    seeds: int = 1

    def to_json(self) -> str:
        """The axes and the number of seeds as JSON (stored in the file; ``--resume`` compares it)."""
        return json.dumps({"axes": self.axes, "seeds": self.seeds}, sort_keys=True)

    def controller_models(self) -> set[str]:
        """The controller models of the cases: ``controller.model``'s values if it is swept, else
        the base scenario's."""
        if "controller.model" in self.axes:
            return {str(v) for v in self.axes["controller.model"]}
        ctrl = self.base.get("controller")
        return {str(ctrl.get("model"))} if isinstance(ctrl, dict) else set()


@dataclass(frozen=True)
class Case:
    """One closed loop of a sweep: a value per axis and a repetition, named by a stable key."""

    key: str
    values: tuple  # one value per axis, in axis order
    rep: int
    seed: int
    refined: bool = False


def parse_offsets(spec: str, where: str = "--offsets") -> list[float]:
    """``START:STOP:STEP`` (metres); STOP is included when it lies on the grid."""
    parts = str(spec).split(":")
    if len(parts) != 3:
        raise ScenarioError([f"{where}: expected START:STOP:STEP (e.g. -40:150:10), got {spec!r}"])
    try:
        start, stop, step = (float(p) for p in parts)
    except ValueError:
        raise ScenarioError([f"{where}: START, STOP and STEP must be numbers, got {spec!r}"]) from None
    if not all(math.isfinite(v) for v in (start, stop, step)):
        raise ScenarioError([f"{where}: START, STOP and STEP must be finite, got {spec!r}"])
    if step <= 0:
        raise ScenarioError([f"{where}: STEP must be > 0, got {step:g}"])
    if stop < start:
        raise ScenarioError([f"{where}: STOP ({stop:g}) must not be below START ({start:g})"])
    span = (stop - start) / step
    if not math.isfinite(span) or span + 1 > MAX_CASES:
        raise ScenarioError([f"{where}: more than {MAX_CASES} offsets in {spec!r}"])
    n = int(math.floor(span + 1e-9))
    if n + 1 > MAX_CASES:
        raise ScenarioError([f"{where}: {n + 1} offsets; at most {MAX_CASES}"])
    return [round(start + i * step, 9) for i in range(n + 1)]


def parse_scalar(token: str, key: str = ""):
    """One ``--set`` value read as a YAML scalar; anything else (a mapping, a list, null) stays the text."""
    v = parse_yaml(token, f"--set {key}".rstrip())
    if isinstance(v, (dict, list)) or v is None:
        return token
    return v


def parse_set(item: str) -> tuple[str, list]:
    """``KEY=V1,V2,...`` with values read as YAML scalars (``lti``, ``0.3``, ``true``)."""
    if "=" not in item:
        raise ScenarioError([f"--set {item!r}: expected KEY=V1,V2,..."])
    key, _, vals = item.partition("=")
    key = key.strip()
    if not key or any(not p for p in key.split(".")):
        raise ScenarioError([f"--set {item!r}: KEY must be a dotted scenario key such as controller.model"])
    tokens = [t.strip() for t in vals.split(",")]
    if not vals.strip() or any(t == "" for t in tokens):
        raise ScenarioError([f"--set {key}: expected one or more comma-separated values, got {vals!r}"])
    return key, [parse_scalar(t, key) for t in tokens]


def parse_run_sets(items: list[str]) -> dict:
    """``auvsim run --set KEY=V`` items as ``{dotted key: value}``: each read by :func:`parse_set`,
    the sweep's parser (the same keys, values and messages), with one value per key (a run is one
    case; several are a sweep). Every problem at once as a ``ScenarioError``."""
    sets: dict = {}
    problems: list[str] = []
    for item in items:
        try:
            k, vals = parse_set(item)
        except ScenarioError as exc:
            problems.extend(exc.problems)
            continue
        if len(vals) != 1:
            problems.append(
                f"--set {k}: a run takes one value, got {len(vals)} ({item.partition('=')[2]}); "
                "several values are a sweep: auvsim sweep --set"
            )
        elif k in sets:
            problems.append(f"--set {k}: given twice")
        elif k == "sweep" or k.startswith("sweep."):
            problems.append(f"--set {k}: sweep is not a scenario key of a run")
        else:
            sets[k] = vals[0]
    if problems:
        raise ScenarioError(problems)
    return sets


def load_sweep(path: Path, offsets: str | None, sets: list[str], seeds: int | None) -> SweepSpec:
    """Read the base scenario and its optional ``sweep:`` section; the command line overrides it."""
    text = read_text(path)
    data = parse_yaml(text, str(path))
    if not isinstance(data, dict):
        scenario_from_dict(data, str(path))  # raises the standard message
    data = dict(data)
    section = data.pop("sweep", None) or {}
    problems: list[str] = []
    if not isinstance(section, dict):
        raise ScenarioError([f"{path}: sweep: expected a mapping with offsets, set, seeds"])
    for k in section:
        if k not in ("offsets", "set", "seeds"):
            near = difflib.get_close_matches(str(k), ("offsets", "set", "seeds"), n=1, cutoff=0.6)
            problems.append(
                f"{path}: sweep.{k}: unknown key"
                + (f"; did you mean {near[0]!r}?" if near else " (expected offsets, set, seeds)")
            )
    axes: dict[str, list] = {}
    file_offsets = section.get("offsets")
    try:
        if offsets is not None:
            axes[OFFSET_KEY] = parse_offsets(offsets)
        elif file_offsets is not None:
            if isinstance(file_offsets, str):
                axes[OFFSET_KEY] = parse_offsets(file_offsets, f"{path}: sweep.offsets")
            elif (
                isinstance(file_offsets, list)
                and file_offsets
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in file_offsets)
            ):
                try:
                    axes[OFFSET_KEY] = [float(v) for v in file_offsets]
                except OverflowError:
                    problems.append(f"{path}: sweep.offsets: a number is too large")
            else:
                problems.append(f"{path}: sweep.offsets: expected START:STOP:STEP or a list of numbers")
    except ScenarioError as exc:
        problems.extend(exc.problems)
    file_sets = section.get("set") or {}
    if not isinstance(file_sets, dict):
        problems.append(f"{path}: sweep.set: expected a mapping of dotted keys to lists of values")
        file_sets = {}
    for k, v in file_sets.items():
        vals = v if isinstance(v, list) else [v]
        if not vals:
            problems.append(f"{path}: sweep.set.{k}: expected at least one value")
        axes[str(k)] = vals
    cli_keys = set()
    for item in sets:
        try:
            k, vals = parse_set(item)
        except ScenarioError as exc:
            problems.extend(exc.problems)
            continue
        if k in cli_keys:
            problems.append(f"--set {k}: given twice")
        cli_keys.add(k)
        if k == OFFSET_KEY and offsets is not None:
            problems.append(f"--set {k}: use either --offsets or --set {OFFSET_KEY}, not both")
        axes[k] = vals
    n_seeds = seeds if seeds is not None else section.get("seeds", 1)
    if isinstance(n_seeds, bool) or not isinstance(n_seeds, int) or n_seeds < 1:
        where = "--seeds" if seeds is not None else f"{path}: sweep.seeds"
        problems.append(f"{where}: expected a whole number >= 1, got {n_seeds!r}")
        n_seeds = 1
    for k, vals in list(axes.items()):
        where = (
            f"--set {k}"
            if k in cli_keys
            else (f"{path}: sweep.offsets" if k == OFFSET_KEY else f"{path}: sweep.set.{k}")
        )
        if k == "seed":
            problems.append(f"{where}: the seed is not an axis; use --seeds N for repetitions")
            del axes[k]
            continue
        try:
            if any(isinstance(v, (dict, list, tuple)) for v in vals):  # a mapping or a list is no axis value
                raise TypeError
            norm = [json.dumps(_jsonable(v), allow_nan=False) for v in vals]
        except (TypeError, ValueError, OverflowError):  # OverflowError: an integer beyond any float
            problems.append(f"{where}: values must be plain numbers, strings or booleans")
            del axes[k]
            continue
        if len(set(norm)) != len(norm):
            dup = sorted({v for v in norm if norm.count(v) > 1})
            problems.append(f"{where}: values repeat ({', '.join(dup)}); give each value once")
    if problems:
        raise ScenarioError(problems)
    if OFFSET_KEY in axes:  # offsets first: the region-of-attraction axis
        axes = {OFFSET_KEY: axes.pop(OFFSET_KEY), **axes}
    total = math.prod(len(v) for v in axes.values()) * n_seeds
    if total > MAX_CASES:
        raise ScenarioError([f"sweep: {total} cases; at most {MAX_CASES}"])
    return SweepSpec(str(path), text, data, path.parent, axes, n_seeds)


def _plain(v) -> bool:
    """An axis value as :func:`load_sweep` takes one: a number (finite, within a float's range), a
    string, a boolean or null; never a list or a mapping."""
    if v is None or isinstance(v, (bool, str)):
        return True
    if isinstance(v, int):
        try:
            float(v)
        except OverflowError:
            return False
        return True
    return isinstance(v, float) and math.isfinite(v)


def stored_axes(meta) -> tuple[dict[str, list], int]:
    """The axes and seeds of the sweep spec ``meta`` that a sweep file stores (the parsed JSON of
    :meth:`SweepSpec.to_json`), checked as :func:`load_sweep` checks what it makes: a mapping with
    ``axes`` (each a dotted scenario key, not ``seed``, with a list of one or more distinct plain
    values: numbers, strings, booleans or null; finite numbers for the offsets) and ``seeds`` (a
    whole number from 1 to :data:`MAX_CASES`). Other keys are left alone. Raises ``ValueError``
    naming the first thing that is wrong; the number of cases is not bounded here."""

    def short(v) -> str:
        text = repr(v)
        return text if len(text) <= 60 else text[:57] + "..."

    if not isinstance(meta, dict):
        raise ValueError(f"expected a mapping with axes and seeds, got {type(meta).__name__}")
    missing = [k for k in ("axes", "seeds") if k not in meta]
    if missing:
        raise ValueError(f"key {' and '.join(missing)} missing")
    axes, seeds = meta["axes"], meta["seeds"]
    if not isinstance(axes, dict):
        raise ValueError(f"axes: expected a mapping of dotted keys to lists of values, got {type(axes).__name__}")
    if isinstance(seeds, bool) or not isinstance(seeds, int) or not 1 <= seeds <= MAX_CASES:
        raise ValueError(f"{short(seeds)} seeds per case (expected a whole number from 1 to {MAX_CASES})")
    for k, vals in axes.items():
        name = short(k)
        if not isinstance(k, str) or not k or any(not p for p in k.split(".")) or k == "seed":
            raise ValueError(f"axes: {name} is not a dotted scenario key")
        if not isinstance(vals, list):
            raise ValueError(f"axes.{name}: expected a list of values, got {type(vals).__name__}")
        if not vals:
            raise ValueError(f"axes.{name}: no values")
        for v in vals:
            if not _plain(v):
                what = {dict: "a mapping", list: "a list"}.get(type(v), short(v))
                raise ValueError(f"axes.{name}: holds {what}; expected plain numbers, strings, booleans or null")
            if k == OFFSET_KEY and (v is None or isinstance(v, (bool, str))):
                raise ValueError(f"axes.{name}: holds {short(v)}; expected offsets in m (numbers)")
        norm = [json.dumps(_jsonable(v)) for v in vals]
        if len(set(norm)) != len(norm):
            raise ValueError(f"axes.{name}: values repeat")
    return {k: list(v) for k, v in axes.items()}, seeds


def derive_seed(base_seed: int, rep: int) -> int:
    """Repetition 0 keeps the scenario seed; repetition i > 0 a seed derived from it."""
    if rep == 0:
        return int(base_seed)
    s = np.random.SeedSequence(entropy=int(base_seed), spawn_key=(rep,)).generate_state(2, dtype=np.uint32)
    return int((int(s[0]) << 31) ^ int(s[1])) & (2**63 - 1)


def case_key(axes: list[str], values: tuple, seed: int) -> str:
    """A stable name for a case: a hash of its axes, values and seed."""
    blob = json.dumps([list(axes), [_jsonable(v) for v in values], seed], sort_keys=True)
    return "c" + hashlib.sha1(blob.encode()).hexdigest()[:16]


def _jsonable(v):
    """One spelling per value for the case key: 10, 10.0 and 1e1 are the same offset."""
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return float(v)
    return v


def make_case(spec: SweepSpec, values: tuple, rep: int, refined: bool = False) -> Case:
    """The case of ``values`` (one per axis) and repetition ``rep``, with its seed and key."""
    base_seed = spec.base.get("seed", 0)
    base_seed = base_seed if isinstance(base_seed, int) and not isinstance(base_seed, bool) else 0
    seed = derive_seed(base_seed, rep)
    return Case(case_key(list(spec.axes), values, seed), tuple(values), rep, seed, refined)


def expand(spec: SweepSpec) -> list[Case]:
    """The grid: the Cartesian product of the axes times the repetitions."""
    import itertools

    lists = list(spec.axes.values()) or [[]]
    combos = itertools.product(*lists) if spec.axes else [()]
    return [make_case(spec, tuple(vals), rep) for vals in combos for rep in range(spec.seeds)]


def case_data(spec: SweepSpec, case: Case) -> dict:
    """The scenario of a case as a mapping: the base with the case's values and seed set; its run
    stops once decided unless the scenario or an axis says otherwise (issue 36: on in sweeps)."""
    data = copy.deepcopy(spec.base)
    if isinstance(data.get("simulation") or {}, dict) and "stop_when_decided" not in (data.get("simulation") or {}):
        data["simulation"] = {**(data.get("simulation") or {}), "stop_when_decided": True}
    for k, v in zip(spec.axes, case.values):
        set_dotted(data, k, v)
    data["seed"] = case.seed
    return data


def describe(spec: SweepSpec, case: Case) -> str:
    """The case's values (and its seed when there are repetitions) as text for messages."""
    return ", ".join(f"{k}={v}" for k, v in zip(spec.axes, case.values)) + (
        f", seed={case.seed}" if spec.seeds > 1 else ""
    )


def validate_cases(spec: SweepSpec, cases: list[Case]):
    """Validate every case before any runs; all problems at once (deduplicated). Returns the
    total work units of the cases, the costliest case's scenario (:mod:`auvsim.app.workbound`) and
    the input files the cases read (:mod:`.inputs`: vehicle files, sea-floor profiles). The
    repetitions of one combination differ only in their derived seed (always valid): each
    combination is validated once and its work counted once per repetition."""
    from ...loop.system import check
    from ..workbound import scenario_work
    from .inputs import scenario_inputs

    total, worst, worst_sc = 0, -1, None
    problems: list[str] = []
    seen = set()
    built: set[str] = set()
    inputs: dict = {}
    repetitions: dict[tuple, list[Case]] = {}
    for case in cases:
        repetitions.setdefault(case.values, []).append(case)
    for group in repetitions.values():
        interrupt.check()  # thousands of combinations take seconds: a signal ends the check
        case = group[0]
        try:
            try:
                data = case_data(spec, case)
            except ScenarioError as exc:
                raise ScenarioError([f"{spec.source}: sweep key {p}" for p in exc.problems]) from None
            sc = scenario_from_dict(data, spec.source)
            w = scenario_work(sc)
            total += w * len(group)
            if w > worst:
                worst, worst_sc = w, sc
            # vehicle file, sea-floor profile, trim, controller: check once per distinct combination
            bkey = json.dumps(
                [sc.model_dump(include={"vehicle", "seafloor", "cruise_speed_mps"}), sc.controller.model],
                sort_keys=True,
            )
            if bkey not in built:
                check(sc, spec.base_dir, spec.source)
                built.add(bkey)
                inputs.update({(i.role, i.name): i for i in scenario_inputs(sc, spec.base_dir)})
        except ScenarioError as exc:
            for p in exc.problems:
                if p not in seen:
                    seen.add(p)
                    problems.append(f"{p} (case {describe(spec, case)})")
    if problems:
        raise ScenarioError(problems)
    return total, worst_sc, list(inputs.values())
