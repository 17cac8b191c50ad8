"""``auvsim sweep``: many closed loops of one scenario, to map regions of attraction.

A sweep is a base scenario plus axes: the initial offsets, any scenario keys by
dotted name (``--set``), and Monte Carlo repetitions (``--seeds``). The cases
are the Cartesian product; every case is validated before any runs. Cases run
in worker processes (or on a Dask cluster) with the same loop as ``auvsim run``
(:func:`auvsim.runner.simulate_scenario`); only the parent writes the HDF5 file,
as results arrive.

Crash safety: each finished case is first written to its own small file in a
journal folder beside the output (``OUT.h5.journal/``, written under a
temporary name and renamed), then added to the output file, which is flushed.
A killed sweep leaves the output readable up to its last flush and the
journal complete; ``--resume`` repairs the output from the journal where
needed and runs only the missing cases. The journal is removed when the sweep
completes.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import interrupt
from .scenario import ScenarioError, parse_yaml, read_text, scenario_from_dict

OFFSET_KEY = "initial.offset_m"
MAX_CASES = 200_000
REFINE_TOL_M = 1.0
ROW_FIGURES = ("settling_time_s", "iae_m_s", "closed_loop_cost", "max_abs_beta_rad", "tv_beta_rad", "min_altitude_m",
               "max_abs_theta_rad", "backward_duration_s", "state_bound_violation_max", "solve_time_median_ms",
               "step_time_median_ms", "step_time_p95_ms")


# -- the spec ------------------------------------------------------------------------------
@dataclass
class SweepSpec:
    source: str
    text: str
    base: dict
    base_dir: Path
    axes: dict[str, list]  # dotted key -> values; OFFSET_KEY first when swept
    seeds: int = 1

    def to_json(self) -> str:
        return json.dumps({"axes": self.axes, "seeds": self.seeds}, sort_keys=True)


@dataclass(frozen=True)
class Case:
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


def _scalar(token: str, key: str = ""):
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
    return key, [_scalar(t, key) for t in tokens]


def set_dotted(data: dict, key: str, value) -> None:
    parts = key.split(".")
    d = data
    for p in parts[:-1]:
        nxt = d.get(p)
        if nxt is None:
            nxt = d[p] = {}
        if not isinstance(nxt, dict):
            raise ScenarioError([f"{key}: {p!r} is not a mapping in the scenario, cannot set {key}"])
        d = nxt
    d[parts[-1]] = value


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
            problems.append(f"{path}: sweep.{k}: unknown key (expected offsets, set, seeds)")
    axes: dict[str, list] = {}
    file_offsets = section.get("offsets")
    try:
        if offsets is not None:
            axes[OFFSET_KEY] = parse_offsets(offsets)
        elif file_offsets is not None:
            if isinstance(file_offsets, str):
                axes[OFFSET_KEY] = parse_offsets(file_offsets, f"{path}: sweep.offsets")
            elif isinstance(file_offsets, list) and file_offsets and all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) for v in file_offsets):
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
        problems.append(f"{'--seeds' if seeds is not None else f'{path}: sweep.seeds'}: expected a whole number >= 1, got {n_seeds!r}")
        n_seeds = 1
    for k, vals in list(axes.items()):
        where = f"--set {k}" if k in cli_keys else (f"{path}: sweep.offsets" if k == OFFSET_KEY else f"{path}: sweep.set.{k}")
        if k == "seed":
            problems.append(f"{where}: the seed is not an axis; use --seeds N for repetitions")
            del axes[k]
            continue
        try:
            norm = [json.dumps(_jsonable(v), allow_nan=False) for v in vals]
        except (TypeError, ValueError):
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


def derive_seed(base_seed: int, rep: int) -> int:
    """Repetition 0 keeps the scenario seed; repetition i > 0 a seed derived from it."""
    if rep == 0:
        return int(base_seed)
    s = np.random.SeedSequence(entropy=int(base_seed), spawn_key=(rep,)).generate_state(2, dtype=np.uint32)
    return int((int(s[0]) << 31) ^ int(s[1])) & (2**63 - 1)


def case_key(axes: list[str], values: tuple, seed: int) -> str:
    blob = json.dumps([list(axes), [_jsonable(v) for v in values], seed], sort_keys=True)
    return "c" + hashlib.sha1(blob.encode()).hexdigest()[:16]


def _jsonable(v):
    """One spelling per value for the case key: 10, 10.0 and 1e1 are the same offset."""
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return float(v)
    return v


def make_case(spec: SweepSpec, values: tuple, rep: int, refined: bool = False) -> Case:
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
    data = copy.deepcopy(spec.base)
    for k, v in zip(spec.axes, case.values):
        set_dotted(data, k, v)
    data["seed"] = case.seed
    return data


def describe(spec: SweepSpec, case: Case) -> str:
    return ", ".join(f"{k}={v}" for k, v in zip(spec.axes, case.values)) + (f", seed={case.seed}" if spec.seeds > 1 else "")


def validate_cases(spec: SweepSpec, cases: list[Case]) -> None:
    """Validate every case before any runs; all problems at once (deduplicated)."""
    from .system import build

    problems: list[str] = []
    seen = set()
    built: set[str] = set()
    for case in cases:
        try:
            try:
                data = case_data(spec, case)
            except ScenarioError as exc:
                raise ScenarioError([f"{spec.source}: sweep key {p}" for p in exc.problems]) from None
            sc = scenario_from_dict(data, spec.source)
            # vehicle file, sea-floor profile, trim: check once per distinct combination
            bkey = json.dumps([sc.vehicle, sc.seafloor.model_dump(), sc.cruise_speed_mps], sort_keys=True)
            if bkey not in built:
                build(sc, spec.base_dir, spec.source)
                built.add(bkey)
        except ScenarioError as exc:
            for p in exc.problems:
                if p not in seen:
                    seen.add(p)
                    problems.append(f"{p} (case {describe(spec, case)})")
    if problems:
        raise ScenarioError(problems)


# -- running one case (in a worker) -----------------------------------------------------------
def run_case(payload: dict) -> dict:
    """Run one case; never raises (an exception becomes an error result)."""
    from .runner import simulate_scenario

    t0 = time.perf_counter()
    out = {"key": payload["key"], "summary": None, "trajectory": None, "error": "", "wall_time_s": 0.0}
    try:
        sc = scenario_from_dict(payload["data"], payload["source"])
        tr, summary, _system = simulate_scenario(sc, Path(payload["base_dir"]), payload["source"])
        out["summary"] = summary
        out["reference_altitude_m"] = sc.reference.altitude_m
        if not payload["summary_only"]:
            out["trajectory"] = tr
    except Exception as exc:  # noqa: BLE001 - a case that raises is a recorded result
        out["error"] = f"{type(exc).__name__}: {exc}"
    out["wall_time_s"] = time.perf_counter() - t0
    return out


# -- executors ----------------------------------------------------------------------------------
def _terminate(pool) -> None:
    """Stop a process pool now: cancel what is queued and end its workers (the cases in flight
    are not recorded; --resume runs them)."""
    for proc in list(getattr(pool, "_processes", {}).values()):
        if proc.is_alive():
            proc.terminate()
    pool.shutdown(wait=False, cancel_futures=True)


def _worker_init():
    """Workers leave Ctrl-C to the parent, which stops the sweep and keeps what is finished;
    and run single-threaded: the problems are small and the workers already fill the cores."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


class LocalExecutor:
    """Spawned worker processes, ``2 x workers`` cases in flight so that no worker waits
    while the parent writes a result. When a worker dies, the cases that were in flight
    become suspects and are run again one at a time: a suspect that kills its worker
    again is recorded as an error case, the others as usual."""

    def __init__(self, workers: int):
        self.workers = workers

    def run(self, payloads: list[dict], on_result) -> None:
        import multiprocessing as mp
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
        from concurrent.futures.process import BrokenProcessPool

        pending = list(reversed(payloads))
        suspects: list[dict] = []
        # forkserver: workers fork from a clean single-threaded server that has imported
        # the simulator once (fast start, no fork of the parent's threads)
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(["auvsim.runner", "auvsim.plant", "auvsim.mpc.linear", "auvsim.estimation.ekf"])
        while pending or suspects:
            pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx, initializer=_worker_init)
            inflight: dict = {}
            alone = False  # a suspect is running by itself
            broken = False
            try:
                while (pending or suspects or inflight) and not broken:
                    try:
                        if suspects and not inflight:
                            p = suspects.pop()
                            alone = True
                            inflight[pool.submit(run_case, p)] = p
                        elif not suspects:
                            while pending and len(inflight) < 2 * self.workers:
                                p = pending.pop()
                                inflight[pool.submit(run_case, p)] = p
                    except BrokenProcessPool:  # the pool died before taking the case
                        (suspects if alone else pending).append(p)
                        if alone:  # that case breaks a fresh pool on its own: an error case
                            suspects.pop()
                            on_result({"key": p["key"], "summary": None, "trajectory": None,
                                       "error": "the worker process died while starting this case",
                                       "wall_time_s": math.nan})
                        broken = True
                        break
                    if not inflight:
                        break
                    done, _ = wait(list(inflight), timeout=0.2, return_when=FIRST_COMPLETED)
                    if interrupt.requested():
                        _terminate(pool)
                        raise KeyboardInterrupt
                    for fut in done:
                        p = inflight.pop(fut)
                        try:
                            result = fut.result()
                        except BrokenProcessPool:
                            broken = True
                            if alone:
                                on_result({"key": p["key"], "summary": None, "trajectory": None,
                                           "error": "the worker process died while running this case",
                                           "wall_time_s": math.nan})
                            else:
                                suspects.append(p)
                            continue
                        on_result(result)
                    if not inflight:
                        alone = False
                if broken:  # what was still in flight is suspect too
                    suspects.extend(inflight.values())
            finally:
                pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor:
    """The same cases on an existing Dask distributed cluster (Dask's own client and scheduler)."""

    def __init__(self, address):
        self.address = address

    def run(self, payloads: list[dict], on_result) -> None:
        try:
            from dask.distributed import Client, as_completed
        except ImportError:
            raise ScenarioError(["--dask: Dask is not installed; pip install 'auvsim[dask]'"]) from None
        try:
            client = Client(self.address, timeout="10s") if isinstance(self.address, str) else Client(self.address)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ScenarioError([f"--dask {self.address}: cannot connect to the scheduler ({exc})"]) from None
        try:
            futs = {client.submit(run_case, p, key=f"auvsim-{p['key']}-{os.getpid()}-{time.monotonic_ns()}", pure=False): p
                    for p in payloads}
            for fut in as_completed(futs):
                interrupt.check()
                p = futs[fut]
                try:
                    result = fut.result()
                except Exception as exc:  # noqa: BLE001 - KilledWorker and the like
                    result = {"key": p["key"], "summary": None, "trajectory": None,
                              "error": f"{type(exc).__name__}: {exc}", "wall_time_s": math.nan}
                on_result(result)
        finally:
            client.close()


# -- the results file ---------------------------------------------------------------------------
def _row_dtype(spec: SweepSpec, axis_values: dict[str, list]) -> np.dtype:
    fields = [("key", "S17")]
    for k, vals in axis_values.items():
        if all(isinstance(v, bool) for v in vals):
            fields.append((k, "?"))
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            fields.append((k, "f8"))
        else:
            fields.append((k, "S64"))
    fields += [("rep", "i4"), ("seed", "i8"), ("refined", "?"), ("verdict", "S16"), ("headed_backward", "?")]
    fields += [(f, "f8") for f in ROW_FIGURES]
    fields += [("qp_failures", "i8"), ("wall_time_s", "f8"), ("error", "S256")]
    return np.dtype(fields)


@dataclass
class Row:
    case: Case
    verdict: str
    summary: dict | None
    error: str
    wall_time_s: float


@dataclass
class SweepState:
    spec: SweepSpec
    rows: dict[str, Row] = field(default_factory=dict)


class SweepFile:
    """The output file and its journal; only the parent process touches them."""

    def __init__(self, path: Path, spec: SweepSpec, summary_only: bool, attrs: dict, dtype: np.dtype):
        self.path, self.spec, self.summary_only, self.dtype = path, spec, summary_only, dtype
        self.journal = path.with_name(path.name + ".journal")
        self.attrs = attrs
        self.f = None

    # creation / resume
    def create(self, clear_journal: bool = True):
        import h5py

        tmp = self.path.with_name(f".{self.path.name}.tmp-{os.getpid()}")
        with h5py.File(tmp, "w") as f:
            f.attrs["kind"] = "sweep"
            for k, v in self.attrs.items():
                f.attrs[k] = v
            f.attrs["complete"] = False
            f.create_group("cases_data")
            d = f.create_dataset("cases", shape=(0,), maxshape=(None,), dtype=self.dtype, chunks=(256,))
            d.attrs["units"] = "per field: see the attribute 'field_units'"
            d.attrs["field_units"] = json.dumps(_field_units(self.dtype))
        os.replace(tmp, self.path)
        if clear_journal and self.journal.exists():
            for p in self.journal.iterdir():
                p.unlink()
        self.journal.mkdir(exist_ok=True)
        self.f = h5py.File(self.path, "a")

    def resume(self) -> set[str]:
        """Open an existing sweep file for more cases; repair it from the journal. Returns done keys."""
        import h5py

        from .results import ResultsError

        try:
            f = h5py.File(self.path, "a")
            if f.attrs.get("kind") != "sweep":
                f.close()
                raise ResultsError(f"{self.path}: not an auvsim sweep file; cannot --resume it")
            if f.attrs.get("sweep_spec") != self.attrs["sweep_spec"] or f.attrs.get("scenario_yaml") != self.attrs["scenario_yaml"]:
                f.close()
                raise ResultsError(f"{self.path}: was written by a different sweep (scenario or axes differ); "
                                   "cannot --resume it (use --force to start again)")
            keys = {k.decode() for k in f["cases"]["key"]}
            keys = self._drop_bad_rows(f, keys)
        except OSError:
            # unreadable (killed while writing): rebuild from the journal
            bad = self.path.with_name(self.path.name + ".unreadable")
            os.replace(self.path, bad)
            self.create(clear_journal=False)
            keys = set()
            f = self.f
        self.f = f
        self.journal.mkdir(exist_ok=True)
        for p in sorted(self.journal.glob("c*.h5")):
            k = p.stem
            if k not in keys:
                with h5py.File(p, "r") as src:
                    self._copy_in(src, k)
                keys.add(k)
        self.f.flush()
        return keys

    def _drop_bad_rows(self, f, keys: set[str]) -> set[str]:
        """Rows without a key or without their case group (a write cut short) are removed."""
        d = f["cases"]
        rows = d[:]
        good = np.array([bool(k) and k.decode() in f["cases_data"] for k in rows["key"]], dtype=bool)
        if good.all():
            return keys
        kept = rows[good]
        d.resize((kept.shape[0],))
        d[:] = kept
        return {k.decode() for k in kept["key"]}

    def rows_from_file(self) -> list[dict]:
        return [{n: (r[n].decode() if isinstance(r[n], bytes) else r[n].item()) for n in self.dtype.names}
                for r in self.f["cases"][:]]

    # adding cases
    def add(self, row_arr: np.ndarray, result: dict):
        import h5py

        key = result["key"]
        part = self.journal / f"{key}.h5"
        tmp = self.journal / f".{key}.tmp"
        with h5py.File(tmp, "w") as j:
            g = j.create_group("case")
            self._write_case(g, row_arr, result)
        os.replace(tmp, part)
        with h5py.File(part, "r") as src:
            self._copy_in(src, key)
        self.f.flush()

    def _write_case(self, g, row_arr, result):
        from .results import write_run_group

        g.attrs["row"] = np.void(row_arr.tobytes())
        g.attrs["error"] = result["error"]
        if result["summary"] is None:
            return
        if result.get("trajectory") is not None:
            write_run_group(g, result["trajectory"], result["summary"], result["reference_altitude_m"])
        else:
            sg = g.create_group("summary")
            for k, v in result["summary"].items():
                sg.attrs[k] = v

    def _copy_in(self, src, key):
        f = self.f
        if key in f["cases_data"]:
            del f["cases_data"][key]
        src.copy(src["case"], f["cases_data"], name=key)
        row = np.frombuffer(bytes(src["case"].attrs["row"]), dtype=self.dtype)
        d = f["cases"]
        n = d.shape[0]
        d.resize((n + 1,))
        try:
            d[n] = row[0]
        except BaseException:  # never leave an empty row behind (a kill here is repaired by --resume)
            d.resize((n,))
            raise

    def close(self, complete: bool):
        import shutil

        if self.f is not None:
            self.f.attrs["complete"] = complete
            self.f.close()
            self.f = None
        if complete and self.journal.exists():
            shutil.rmtree(self.journal)


def _field_units(dtype) -> dict:
    u = {"settling_time_s": "s", "iae_m_s": "m s", "closed_loop_cost": "1", "solve_time_median_ms": "ms",
         "step_time_median_ms": "ms", "step_time_p95_ms": "ms", "max_abs_beta_rad": "rad", "tv_beta_rad": "rad",
         "min_altitude_m": "m", "max_abs_theta_rad": "rad", "backward_duration_s": "s",
         "state_bound_violation_max": "rad or m", "wall_time_s": "s", OFFSET_KEY: "m"}
    return {n: u.get(n, "1") for n in dtype.names}


def make_row(dtype, spec: SweepSpec, case: Case, result: dict) -> np.ndarray:
    row = np.zeros(1, dtype=dtype)
    r = row[0]
    r["key"] = case.key.encode()
    for k, v in zip(spec.axes, case.values):
        r[k] = str(v).encode()[:64] if dtype[k].kind == "S" else v
    r["rep"], r["seed"], r["refined"] = case.rep, case.seed, case.refined
    s = result["summary"]
    r["error"] = result["error"].encode("utf-8", "replace")[:256]
    r["wall_time_s"] = result["wall_time_s"]
    if s is None:
        r["verdict"] = b"error"
        for f in ROW_FIGURES:
            r[f] = math.nan
        r["qp_failures"] = -1
    else:
        r["verdict"] = s["verdict"].encode()
        r["headed_backward"] = s["headed_backward"] == "yes"
        for f in ROW_FIGURES:
            r[f] = s[f]
        r["qp_failures"] = s["qp_failures"]
    return row


# -- region of attraction ------------------------------------------------------------------------
def configurations(spec: SweepSpec) -> list[tuple]:
    import itertools

    other = [v for k, v in spec.axes.items() if k != OFFSET_KEY]
    return list(itertools.product(*other)) if other else [()]


def _config_of(spec: SweepSpec, case: Case) -> tuple:
    return tuple(v for k, v in zip(spec.axes, case.values) if k != OFFSET_KEY)


def _offset_of(spec: SweepSpec, case: Case) -> float:
    return float(case.values[list(spec.axes).index(OFFSET_KEY)])


def _with_offset(spec: SweepSpec, config: tuple, offset: float) -> tuple:
    vals, it = [], iter(config)
    for k in spec.axes:
        vals.append(float(offset) if k == OFFSET_KEY else next(it))
    return tuple(vals)


def is_safe(row: Row) -> bool:
    """Converged without heading backward or violating a state bound."""
    s = row.summary or {}
    viol = s.get("state_bound_violation_max", math.nan)
    back = s.get("backward_duration_s", 0.0)
    return (row.verdict == "converged" and not (back > 0)
            and (viol is None or (isinstance(viol, float) and math.isnan(viol)) or viol <= 0))


def offset_verdicts(spec: SweepSpec, rows: dict[str, Row], config: tuple, label=None) -> dict[float, list[str]]:
    """Per offset of one configuration, the verdicts (or ``label(row)``) of its repetitions."""
    out: dict[float, list[str]] = {}
    for row in rows.values():
        if _config_of(spec, row.case) == config:
            out.setdefault(_offset_of(spec, row.case), []).append(row.verdict if label is None else label(row))
    return dict(sorted(out.items()))


def region(verdicts: dict[float, list[str]], ok=lambda v: v == "converged"):
    """The largest contiguous run of offsets whose every repetition is ``ok`` and that
    contains the smallest |offset|; with the first failing offsets beyond it.
    Returns ``(lo, hi, fail_below, fail_above)`` or ``None`` when the smallest |offset| fails."""
    offs = sorted(verdicts)
    if not offs:
        return None
    good = [all(ok(v) for v in verdicts[o]) for o in offs]
    i0 = min(range(len(offs)), key=lambda i: (abs(offs[i]), offs[i]))
    if not good[i0]:
        return None
    lo = hi = i0
    while lo > 0 and good[lo - 1]:
        lo -= 1
    while hi < len(offs) - 1 and good[hi + 1]:
        hi += 1
    return offs[lo], offs[hi], (offs[lo - 1] if lo > 0 else None), (offs[hi + 1] if hi < len(offs) - 1 else None)


def refinement_round(spec: SweepSpec, rows: dict[str, Row], tol: float = REFINE_TOL_M) -> list[Case]:
    """Cases for the next bisection step of every open boundary bracket (wider than ``tol``)."""
    if OFFSET_KEY not in spec.axes:
        return []
    new = []
    for config in configurations(spec):
        r = region(offset_verdicts(spec, rows, config))
        if r is None:
            continue
        lo, hi, below, above = r
        for good, bad in ((lo, below), (hi, above)):
            if bad is None or abs(bad - good) <= tol:
                continue
            mid = round(0.5 * (good + bad), 9)
            for rep in range(spec.seeds):
                c = make_case(spec, _with_offset(spec, config, mid), rep, refined=True)
                if c.key not in rows:
                    new.append(c)
    return new


# -- the driver ----------------------------------------------------------------------------------
def run_sweep(spec: SweepSpec, output: Path, executor, summary_only: bool, resume: bool, force: bool,
              refine: bool, progress=None) -> SweepState:
    """Run the sweep and write ``output``. ``progress(done, total, failures)`` if given."""
    from . import __version__
    from .results import SCHEMA_VERSION, OutputError, check_output_path

    cases = expand(spec)
    validate_cases(spec, cases)
    if output.exists() and not (resume or force):
        raise OutputError(f"{output}: already exists; use --resume to complete it or --force to start again")
    check_output_path(output, True)
    all_values = {k: list(v) for k, v in spec.axes.items()}
    dtype = _row_dtype(spec, all_values)
    import datetime as _dt

    import piqp

    attrs = {
        "auvsim_version": __version__,
        "schema_version": SCHEMA_VERSION,
        "scenario_yaml": spec.text,
        "scenario_name": str(spec.base.get("name", "")),
        "sweep_spec": spec.to_json(),
        "seed": int(spec.base.get("seed", 0)) if isinstance(spec.base.get("seed", 0), int) else 0,
        "seeds": json.dumps(sorted({c.seed for c in cases})),
        "n_grid_cases": len(cases),
        "summary_only": summary_only,
        "refine": refine,
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "piqp_version": piqp.__version__,
    }
    sf = SweepFile(output, spec, summary_only, attrs, dtype)
    state = SweepState(spec)
    by_key = {c.key: c for c in cases}
    if resume and output.exists():
        done = sf.resume()
        for r in sf.rows_from_file():
            c = by_key.get(r["key"]) or _case_from_row(spec, r)
            state.rows[c.key] = Row(c, r["verdict"], {f: r.get(f, math.nan) for f in ROW_FIGURES}, r["error"],
                                    r["wall_time_s"])
        todo = [c for c in cases if c.key not in done]
    else:
        sf.create()
        todo = cases

    failures = sum(1 for r in state.rows.values() if r.verdict != "converged")
    total = len(cases) + sum(1 for r in state.rows.values() if r.case.refined)
    counter = {"done": len(state.rows), "total": total, "failures": failures}
    complete = False
    try:
        def handle(batch: list[Case]):
            keyed = {c.key: c for c in batch}

            def on_result(result):
                c = keyed[result["key"]]
                row = make_row(dtype, spec, c, result)
                sf.add(row, result)
                s = result["summary"]
                verdict = s["verdict"] if s else "error"
                state.rows[c.key] = Row(c, verdict, s, result["error"], result["wall_time_s"])
                counter["done"] += 1
                counter["failures"] += verdict != "converged"
                if progress is not None:
                    progress(counter["done"], counter["total"], counter["failures"])

            payloads = [{"key": c.key, "data": case_data(spec, c), "source": spec.source,
                         "base_dir": str(spec.base_dir), "summary_only": summary_only} for c in batch]
            if payloads:
                executor.run(payloads, on_result)

        if progress is not None:
            progress(counter["done"], counter["total"], counter["failures"])
        handle(todo)
        while refine:
            batch = refinement_round(spec, state.rows)
            if not batch:
                break
            validate_cases(spec, batch)
            counter["total"] += len(batch)
            handle(batch)
        complete = True
    finally:
        sf.close(complete)
    return state


def _case_from_row(spec: SweepSpec, r: dict) -> Case:
    vals = []
    for k in spec.axes:
        v = r[k]
        if isinstance(v, str):
            v = _scalar(v)
        vals.append(v)
    return Case(r["key"], tuple(vals), int(r["rep"]), int(r["seed"]), bool(r["refined"]))


def roa_table_rows(state: SweepState) -> list[dict]:
    """One entry per configuration: region of attraction and medians."""
    spec = state.spec
    out = []
    has_off = OFFSET_KEY in spec.axes
    for config in configurations(spec):
        rows = [r for r in state.rows.values() if _config_of(spec, r.case) == config]
        if not rows:
            continue
        conv = [r for r in rows if r.verdict == "converged"]
        entry = {
            "config": dict(zip([k for k in spec.axes if k != OFFSET_KEY], config)),
            "cases": len(rows),
            "converged_share": len(conv) / len(rows),
            "median_settling_time_s": _median([r.summary["settling_time_s"] for r in conv if r.summary]),
            "median_tv_beta_rad": _median([r.summary["tv_beta_rad"] for r in conv if r.summary]),
            "errors": sum(r.verdict == "error" for r in rows),
        }
        if has_off:
            grid = offset_verdicts(spec, {k: r for k, r in state.rows.items() if not r.case.refined}, config)
            allv = offset_verdicts(spec, state.rows, config)
            entry["roa_grid"] = region(grid)
            entry["roa_refined"] = region(allv)
            entry["roa_safe"] = region(offset_verdicts(
                spec, state.rows, config, label=lambda r: "converged" if is_safe(r) else "unsafe"))
            entry["probability"] = {o: sum(v == "converged" for v in vs) / len(vs) for o, vs in allv.items()}
        out.append(entry)
    return out


def _median(vals) -> float:
    vals = [v for v in vals if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return float(np.median(vals)) if vals else math.nan


def load_sweep_state(f, source: str) -> tuple[SweepState, dict]:
    """Rebuild the sweep's spec and rows from an open sweep file; also return facts about it."""
    import yaml

    from . import yamlsafe

    from .results import ResultsError

    try:
        meta = json.loads(f.attrs["sweep_spec"])
        text = f.attrs["scenario_yaml"]
        base = yamlsafe.load(text) or {}
        base = dict(base) if isinstance(base, dict) else {}
        base.pop("sweep", None)
        spec = SweepSpec(source, text, base, Path(source).parent, {k: list(v) for k, v in meta["axes"].items()},
                         int(meta["seeds"]))
        table = f["cases"][:]
    except (KeyError, ValueError, TypeError, OSError, yaml.YAMLError) as exc:
        raise ResultsError(f"{source}: a sweep file with missing or damaged parts ({exc})") from None
    state = SweepState(spec)
    names = table.dtype.names
    for rec in table:
        r = {n: (rec[n].decode() if isinstance(rec[n], bytes) else rec[n].item()) for n in names}
        if not r["key"]:  # a row whose write was cut short by a kill (--resume removes it)
            continue
        c = _case_from_row(spec, r)
        state.rows[c.key] = Row(c, r["verdict"], {k: r.get(k, math.nan) for k in ROW_FIGURES}, r["error"],
                                r["wall_time_s"])
    grid = int(f.attrs.get("n_grid_cases", 0))
    grid_done = sum(1 for r in state.rows.values() if not r.case.refined)
    facts = {"complete": bool(f.attrs.get("complete", False)), "grid_cases": grid, "grid_done": grid_done,
             "refined_cases": len(state.rows) - grid_done}
    return state, facts
