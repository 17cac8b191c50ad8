"""Property-based robustness tests of everything a user hands to ``auvsim`` (hypothesis).

Inputs: scenario files (mutations of the paper scenarios, random YAML documents, random text
and bytes, Python object tags, alias bombs, deep nesting, odd file names), sweep specs
(``--offsets``, ``--set``, ``--seeds`` and the file's ``sweep:`` section) and ``report`` inputs
(random bytes, foreign HDF5 files, truncated, damaged or edited run and sweep files).

The property is the same everywhere: the real command (``auvsim.app.cli.app`` in-process) ends with
exit 0 and its output file (valid input only) or with exit 2 and a message naming the file and
the key (or line and column for YAML errors, 'empty' / 'mapping' for those documents); never a
traceback or another exit code, never code execution, and within a bounded time and memory.
An exit 1 ("internal error") is re-run with ``--debug`` and its real exception re-raised, so
that hypothesis reports each distinct bug at the line in ``auvsim`` that raises it.

Where the process is the point (damaged HDF5 files that may crash the HDF5 library itself,
endless input files under an address-space limit), each input runs ``python -m auvsim`` in a
process of its own: forked from one :class:`ForkServer` that has imported auvsim once, so that
an input pays for a fork, not for the interpreter's ~1.4 s of imports. The widest documents
are parsed in a fresh interpreter, whose peak RSS is what is measured.

Time is bounded by CPU time, never by the wall clock, so that a loaded machine cannot fail a
correct program: in-process commands measure their CPU time, child processes run under an
``RLIMIT_CPU`` (a hang that spins is killed by SIGXCPU), with only a generous wall guard
(:data:`WALL_GUARD_S`) against a hang that sleeps; pytest-timeout ends anything else.

To keep the examples fast, ``Scenario.n_steps`` is capped at :data:`MAX_STEPS` steps, sweep
cases run in-process one after the other (the worker pool is not what is tested here), and the
click command of ``auvsim.app.cli.app`` is built once for the module (``CliRunner.invoke`` would
rebuild it from the Typer app for every example: a quarter to four fifths of an example's time).
Each test prints how many examples it ran and how many were valid / refused (``pytest -s``).

Profiles (env ``HYPOTHESIS_PROFILE``, default ``ci``): ``ci`` runs tens to a hundred examples per
test, ``thorough`` twenty times as many; run it by hand, without the per-test hang limit of
pytest-timeout (600 s), which a thorough test can need more than:

    HYPOTHESIS_PROFILE=thorough python -m pytest tests/test_fuzz.py -s --timeout=0
"""

from __future__ import annotations

import contextlib
import copy
import datetime
import json
import math
import os
import re
import resource
import signal
import subprocess
import sys
import tempfile
import time
import tracemalloc
import types
import typing
import warnings
from collections import Counter
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, Phase, assume, given, note, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

import auvsim.app.sweep
import auvsim.app.sweep.executors
from auvsim.app.cli import app
from auvsim.scenario import Scenario, load_scenario, scenario_model

ROOT = Path(__file__).resolve().parents[1]
PAPER = sorted((ROOT / "scenarios" / "paper").glob("*.yaml"))
PAPER_TEXT = {p.name: p.read_text(encoding="utf-8") for p in PAPER}
PAPER_DOCS = {name: yaml.safe_load(text) for name, text in PAPER_TEXT.items()}
MAX_STEPS = 5

# -- profiles -----------------------------------------------------------------------------------
# ``ci`` (the everyday suite) about half of what it ran until issue 34's round 5 (the suite's time:
# these tests took 53 test-seconds of 920); ``thorough`` the counts it always had, 20 times ``ci``
# (mutate 3000, report 600 by hand)
EXAMPLES = {
    "ci": {
        "mutate": 75,
        "random_doc": 100,
        "text": 100,
        "tags": 30,
        "bombs": 40,
        "names": 20,
        "sweep": 75,
        "report": 10,
    },
}
EXAMPLES["thorough"] = {k: 20 * v for k, v in EXAMPLES["ci"].items()} | {"mutate": 3000, "report": 600}
_HEALTH = [
    HealthCheck.too_slow,
    HealthCheck.data_too_large,
    HealthCheck.filter_too_much,
    HealthCheck.function_scoped_fixture,
]
# no example database: nothing is written into the work tree; a failure prints its reproduce blob.
# No deadline and no too_slow health check: an example's wall time depends on the machine's load;
# the tests assert outcomes, and bound work by CPU time (see the module's notes).
settings.register_profile("ci", deadline=None, print_blob=True, database=None, suppress_health_check=_HEALTH)
settings.register_profile("thorough", deadline=None, print_blob=True, database=None, suppress_health_check=_HEALTH)
PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
settings.load_profile(PROFILE if PROFILE in EXAMPLES else "ci")
EX = EXAMPLES.get(PROFILE, EXAMPLES["ci"])


def examples(kind: str, **kw):
    return settings(max_examples=EX[kind], **kw)


# -- counting, for the issue note ---------------------------------------------------------------
STATS: dict[str, Counter] = {}
_current = {"name": None}
WARNINGS: Counter = Counter()


def count(what: str, n: int = 1):
    STATS.setdefault(_current["name"], Counter())[what] += n


def run_counted(name: str, prop):
    """Run the hypothesis function ``prop`` and print its example counts (also when it fails)."""
    _current["name"] = name
    STATS[name] = Counter()
    t0 = time.perf_counter()
    try:
        prop()
    finally:
        c = STATS[name]
        other = c["examples"] - c["exit 0"] - c["exit 2"]
        print(
            f"\n[fuzz:{PROFILE}] {name}: {c['examples'] + c['skipped']} examples in {time.perf_counter() - t0:.1f} s: "
            f"{c['exit 0']} valid (exit 0), {c['exit 2']} refused (exit 2), {other} failing (other exit or "
            f"exception), {c['skipped']} skipped (valid but too many cases); {c['warned']} printed Python warnings",
            flush=True,
        )


# -- the command --------------------------------------------------------------------------------
RUNNER = CliRunner()


def invoke(args: list) -> tuple:
    """Run ``auvsim ARGS`` in-process; return the result and its CPU time (this process's, in
    seconds: unlike the wall time, it does not grow with the load of the machine). Python
    warnings (numpy overflow and the like) are only counted: pytest's 'error' filter would turn
    them into internal errors that the real command does not have."""
    args = [str(a) for a in args]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t0 = time.process_time()
        res = RUNNER.invoke(app, args)
        cpu = time.process_time() - t0
    count("examples")
    if caught:
        count("warned")
        for w in caught:
            WARNINGS[f"{w.category.__name__}: {str(w.message)[:80]}"] += 1
    if res.exit_code in (0, 2) and (res.exception is None or isinstance(res.exception, SystemExit)):
        count(f"exit {res.exit_code}")
    return res, cpu


def check_clean(args: list, res) -> None:
    """No traceback, exit 0 or 2. An exit 1 is re-run with --debug and its exception re-raised."""
    args = [str(a) for a in args]
    out = (res.stdout or "") + (res.stderr or "")
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        raise res.exception  # an exception that escaped the command: a traceback for the user
    if res.exit_code == 1 and args[0] in ("run", "sweep", "report"):
        extra = ["--debug"] + (["--force"] if args[0] in ("run", "sweep") else [])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            again = RUNNER.invoke(app, args + extra)
        if again.exception is not None and not isinstance(again.exception, SystemExit):
            raise again.exception
    assert res.exit_code in (0, 2), f"exit code {res.exit_code}:\n{res.stderr}"
    assert "Traceback" not in out, out


# -- child processes ----------------------------------------------------------------------------
WALL_GUARD_S = 300.0  # wall time after which a child is killed as hung: a guard against a hang that sleeps
#                       (one that spins meets its CPU limit first), far above any input's time under load
CHILD_CPU_S = 60  # RLIMIT_CPU of a child running auvsim (quiet: ~0.3 s to refuse a file, ~3 s for a report)
CHILD_AS_BYTES = 2 << 30  # RLIMIT_AS of a child running auvsim: 2 GB of address space

# The fork server: imports auvsim once, then for each request (a JSON line on stdin) forks a
# child that runs ``python -m auvsim ARGS`` (auvsim/__main__.py, through runpy as ``-m`` does)
# under RLIMIT_AS, RLIMIT_CPU and no core files, with stdin /dev/null and stdout, stderr to the
# files named; it waits for the child (killing its process group after ``wall_s``) and answers
# with a JSON line: the raw wait status, the child's CPU seconds and whether it was killed as hung.
_FORK_SERVER = r"""
import atexit, json, os, resource, runpy, signal, sys, threading, time, traceback
for _m in sys.argv[1:]:
    try:
        __import__(_m)
    except ModuleNotFoundError:  # a module auvsim no longer has: the child imports what it needs itself
        pass
if threading.active_count() != 1:
    sys.exit(f"fork server: {threading.active_count()} Python threads after the imports; fork needs one")

def child(req):
    code = 1
    try:
        os.setpgid(0, 0)
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
        resource.setrlimit(resource.RLIMIT_CPU, (req["cpu_s"], req["cpu_s"] + 5))
        resource.setrlimit(resource.RLIMIT_AS, (req["as_bytes"], req["as_bytes"]))
        for fd, path, flags in ((0, os.devnull, os.O_RDONLY), (1, req["stdout"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC),
                                (2, req["stderr"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC)):
            f = os.open(path, flags, 0o600)
            os.dup2(f, fd)
            os.close(f)
        sys.argv = ["auvsim", *req["args"]]
        try:  # what the interpreter does with the end of a script
            runpy.run_module("auvsim", run_name="__main__", alter_sys=True)
            code = 0
        except SystemExit as exc:
            if exc.code is None:
                code = 0
            elif isinstance(exc.code, int):
                code = exc.code & 0xFF
            else:
                print(exc.code, file=sys.stderr)
                code = 1
        except BaseException:
            traceback.print_exc()
            code = 1
        atexit._run_exitfuncs()
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except Exception:
                code = 120
    finally:
        os._exit(code)

os.write(1, b"ready\n")
for line in sys.stdin.buffer:
    req = json.loads(line)
    pid = os.fork()
    if pid == 0:
        child(req)
    t0, hung = time.monotonic(), False
    while True:
        done, status, ru = os.wait4(pid, os.WNOHANG)
        if done:
            break
        if time.monotonic() - t0 > req["wall_s"]:
            try:
                os.killpg(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            _, status, ru = os.wait4(pid, 0)
            hung = True
            break
        time.sleep(0.005)
    os.write(1, (json.dumps({"status": status, "cpu_s": ru.ru_utime + ru.ru_stime, "hung": hung}) + "\n").encode())
"""
# what `python -m auvsim run` and `report` import before they read their input, and matplotlib. The server
# runs the code of the tree as it was when it started, as the in-process tests do: all the modules a child
# needs are here, so that none is read later from a tree being edited meanwhile
FORK_PRELOAD = [
    "auvsim.app.cli",
    "auvsim.app.runner",
    "auvsim.app.report",
    "auvsim.app.report.bounds",
    "auvsim.results.runfile",
    "auvsim.results.probe",
    "auvsim.scenario",
    "auvsim.app.sweep",
    "auvsim.app.tables",
    "auvsim.core.textsafe",
    "auvsim.app.workbound",
    "auvsim.core.yamlsafe",
    "h5py",
    "matplotlib",
    "rich.console",
    "rich.table",
    "typer",
]


class ForkServer:
    """``python -m auvsim`` in child processes forked from one server process (see
    :data:`_FORK_SERVER`): each input gets a process of its own (a crash of the HDF5 library
    kills that child only, and its signal is seen), without a fresh interpreter's imports."""

    def __init__(self, workdir: Path):
        self.workdir, self.n = workdir, 0
        self.log = workdir / "fork-server.stderr"
        with open(self.log, "wb") as log:
            self.proc = subprocess.Popen(
                [sys.executable, "-c", _FORK_SERVER, *FORK_PRELOAD],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=log,
            )
        self._expect(b"ready\n")

    def _expect(self, what: bytes | None = None) -> bytes:
        line = self.proc.stdout.readline()  # no clock: the server answers when its child has ended
        if not line or (what is not None and line != what):
            self.proc.kill()
            self.proc.stdin.close()
            self.proc.stdout.close()
            pytest.fail(
                f"the fork server died (exit {self.proc.wait()}): {line!r}\n"
                f"{self.log.read_text(errors='replace')[-3000:]}"
            )
        return line

    def run(self, args: list, cpu_s: int = CHILD_CPU_S, as_bytes: int = CHILD_AS_BYTES, wall_s: float = WALL_GUARD_S):
        """``python -m auvsim ARGS`` in a forked child; returns ``returncode`` (negative: the signal
        that killed it), ``stdout``, ``stderr``, ``cpu_s`` and ``hung`` (killed after ``wall_s``)."""
        self.n += 1
        out, err = self.workdir / f"{self.n}.stdout", self.workdir / f"{self.n}.stderr"
        req = {
            "args": [str(a) for a in args],
            "stdout": str(out),
            "stderr": str(err),
            "cpu_s": int(cpu_s),
            "as_bytes": int(as_bytes),
            "wall_s": float(wall_s),
        }
        self.proc.stdin.write((json.dumps(req) + "\n").encode())
        self.proc.stdin.flush()
        rep = json.loads(self._expect())
        status = rep["status"]
        code = -os.WTERMSIG(status) if os.WIFSIGNALED(status) else os.WEXITSTATUS(status)
        res = types.SimpleNamespace(
            returncode=code,
            stdout=out.read_text("utf-8", errors="replace"),
            stderr=err.read_text("utf-8", errors="replace"),
            cpu_s=rep["cpu_s"],
            hung=rep["hung"],
        )
        out.unlink()
        err.unlink()
        return res

    def close(self):
        self.proc.stdin.close()  # the server's loop ends: it exits
        try:
            self.proc.wait(timeout=WALL_GUARD_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.proc.stdout.close()


@pytest.fixture(scope="module")
def fork_server(tmp_path_factory):
    server = ForkServer(tmp_path_factory.mktemp("fork-server"))
    yield server
    server.close()


def child_failure(res, limit_s: int = CHILD_CPU_S) -> str | None:
    """Why a child of :class:`ForkServer` did not end by itself (None: it did): a hang (killed by
    its CPU limit, or after the wall guard without using its CPU) or another signal."""
    if res.hung:
        return f"still running after {WALL_GUARD_S:.0f} s of wall time ({res.cpu_s:.1f} s of CPU): a hang"
    if res.returncode == -signal.SIGXCPU:
        return f"killed at its CPU limit of {limit_s} s (quiet, such an input takes about a second): a hang"
    if res.returncode < 0:
        return f"killed by signal {-res.returncode} ({signal.Signals(-res.returncode).name})"
    return None


def invoke_child(server: ForkServer, args: list):
    """Like :func:`invoke`, in a child process (for inputs that may crash or hang the interpreter):
    a result with ``exit_code`` (negative: killed by that signal) and :func:`child_failure`'s ``failure``."""
    count("examples")
    done = server.run(args)
    res = types.SimpleNamespace(
        exit_code=done.returncode, stdout=done.stdout, stderr=done.stderr, exception=None, failure=child_failure(done)
    )
    if res.exit_code in (0, 2):
        count(f"exit {res.exit_code}")
    return res


def error_lines(res) -> list[str]:
    return [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]


def yaml_error_ok(stderr: str) -> bool:
    """A YAML error names line and column (size limit errors have no position)."""
    return bool(re.search(r"line \d+, column \d+", stderr)) or "larger than" in stderr


# -- shared fixtures: bounded runs, in-process sweeps, warm caches ------------------------------
class SerialExecutor:
    """``LocalExecutor`` without processes: cases run here, where ``n_steps`` is capped."""

    def __init__(self, workers: int):
        self.workers = workers

    def run(self, payloads, on_result):
        for p in payloads:
            on_result(auvsim.app.sweep.executors.run_case(p))


TINY = {
    "name": "fuzz-tiny",
    "duration_s": 1.0,
    "dt_s": 0.2,
    "seed": 3,
    "initial": {"offset_m": 5.0},
    "reference": {"altitude_m": 50.0},
    "seafloor": {"model": "flat"},
    "controller": {"model": "lti", "horizon_steps": 5, "weights": {"mode": "constant"}},
}


@pytest.fixture(scope="module", autouse=True)
def bounded():
    """Runs capped at MAX_STEPS steps, sweeps in-process, and the click command of ``app`` built once:
    typer's ``CliRunner.invoke`` builds it afresh from the Typer app on every call (``_get_command``),
    the same command each time (its signatures and help texts), at ~20-100 ms an example."""
    import typer.main
    import typer.testing

    orig = Scenario.__dict__["n_steps"].fget
    built = typer.main.get_command(app)
    get_command = getattr(typer.testing, "_get_command", None)  # typer's private hook: used only where it exists
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Scenario, "n_steps", property(lambda self: min(MAX_STEPS, orig(self))))
        mp.setattr(auvsim.app.sweep.executors, "LocalExecutor", SerialExecutor)  # where `auvsim sweep` takes it from
        if get_command is not None:
            mp.setattr(typer.testing, "_get_command", lambda a: built if a is app else get_command(a))
        yield
    if WARNINGS:
        print(f"\n[fuzz:{PROFILE}] Python warnings printed by valid runs (most frequent first):")
        for w, n in WARNINGS.most_common(8):
            print(f"  {n:6d}  {w}")


@pytest.fixture(scope="module", autouse=True)
def real_files(tmp_path_factory, bounded):
    """A real run file and a real sweep file (made once), for the report fuzz; also warms numba,
    matplotlib and h5py so that the first example does not pay for them."""
    d = tmp_path_factory.mktemp("fuzz-real")
    sc = d / "tiny.yaml"
    sc.write_text(yaml.safe_dump(TINY, sort_keys=False), encoding="utf-8")
    run_h5, sweep_h5 = d / "run.h5", d / "sweep.h5"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r1 = RUNNER.invoke(app, ["run", str(sc), "-o", str(run_h5), "-q"])
        assert r1.exit_code == 0, r1.stderr
        r2 = RUNNER.invoke(
            app,
            [
                "sweep",
                str(sc),
                "-o",
                str(sweep_h5),
                "-q",
                "--workers",
                "1",
                "--offsets",
                "0:10:10",
                "--set",
                "controller.model=lti,ltv",
            ],
        )
        assert r2.exit_code == 0, r2.stderr
        r3 = RUNNER.invoke(app, ["report", str(run_h5), str(sweep_h5), "-o", str(d / "rep")])
        assert r3.exit_code == 0, r3.stderr
    return {"run": run_h5.read_bytes(), "sweep": sweep_h5.read_bytes(), "dir": d}


# -- value pools and strategies -----------------------------------------------------------------
def _schema_keys(model, prefix: str = "") -> list[str]:
    from pydantic import BaseModel

    out = []
    for name, f in model.model_fields.items():
        key = prefix + name
        out.append(key)
        ann = f.annotation
        cands = typing.get_args(ann) if typing.get_origin(ann) in (typing.Union, types.UnionType) else (ann,)
        for c in cands:
            if isinstance(c, type) and issubclass(c, BaseModel):
                out += _schema_keys(c, key + ".")
    return out


SCHEMA_KEYS = _schema_keys(scenario_model())
NASTY_KEYS = [
    "[/]",
    "[bold]bold",
    "[red]x[/red]",
    ":x:",
    ":thumbs_up:",
    "a..b",
    ".a",
    "a.",
    "",
    " ",
    "<<",
    "~",
    "null",
    "true",
    "1",
    "-",
    "?",
    "#",
    "name ",
    "Name",
    "controller.model",
    "sweep",
    "function-after[x]",
    "\\",
    "'",
    '"',
    "x" * 300,
]
VALUE_POOL = [
    None,
    True,
    False,
    -1,
    0,
    1,
    0.5,
    1e308,
    -1e308,
    1e-308,
    5e-324,
    math.nan,
    math.inf,
    -math.inf,
    "",
    "x" * 1000,
    [],
    {},
    2**70,
    -(2**70),
    2**63,
    10**400,
    [[1, [2, [3, [4]]]]],
    {"a": {"b": {"c": 1}}},
    "lti",
    "ltv",
    "ekf",
    "truth",
    "flat",
    "filtered_noise",
    "profile",
    "constant",
    "state_dependent",
    "default",
    "nan",
    ".inf",
    "1e3",
    "[/]",
    ":x:",
    datetime.date(2001, 1, 1),
    datetime.datetime(2001, 1, 1, 12, 0),
    b"\x00\xff",
    "vehicle.yaml",
    "bad_vehicle.yaml",
    "profile.csv",
    "bad.csv",
    "/dev/null",
    ".",
    "..",
    "/",
]

printable = st.characters(blacklist_categories=("Cc", "Cs"))
keys = st.one_of(
    st.sampled_from(SCHEMA_KEYS),
    st.sampled_from(NASTY_KEYS),
    st.sampled_from([k.rsplit(".", 1)[-1] for k in SCHEMA_KEYS]),
    st.text(printable, max_size=12),
    st.text(st.sampled_from("[]/:abx.=#"), min_size=1, max_size=8),
)
scalars = st.one_of(
    st.sampled_from(VALUE_POOL),
    st.none(),
    st.booleans(),
    st.integers(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=20),
    st.dates(),
    st.binary(max_size=8),
)
plausible = st.one_of(
    st.floats(-1e3, 1e3),
    st.integers(-3, 1100),
    st.floats(0, 1),
    st.sampled_from(
        [
            "lti",
            "ltv",
            "ekf",
            "truth",
            "flat",
            "filtered_noise",
            "profile",
            "constant",
            "state_dependent",
            "profile.csv",
            "vehicle.yaml",
        ]
    ),
)
yaml_docs = st.recursive(
    scalars, lambda kids: st.one_of(st.lists(kids, max_size=4), st.dictionaries(keys, kids, max_size=4)), max_leaves=12
)
values = st.one_of(scalars, plausible, yaml_docs)


def walk(d, prefix=()):
    """Every key path of a nested mapping, with its value."""
    if isinstance(d, dict):
        for k, v in d.items():
            yield prefix + (k,), v
            yield from walk(v, prefix + (k,))


def get_in(d, path):
    for p in path:
        d = d[p]
    return d


def dotted(path) -> str:
    return ".".join(str(p) for p in path)


@st.composite
def mutations(draw, doc: dict, max_n: int = 3):
    """Apply 1..max_n random mutations to ``doc`` in place; return the touched key paths. Every
    drawn value is copied before it goes into ``doc``: a later mutation may change it in place,
    and a strategy may hand out the same mutable object again (hypothesis then sees its data
    generation change between runs: FlakyStrategyDefinition, seen with hypothesis 6.173)."""

    def fresh(strategy):
        return copy.deepcopy(draw(strategy))

    touched = []
    for _ in range(draw(st.integers(1, max_n))):
        allp = list(walk(doc))
        op = draw(st.sampled_from(["delete", "unknown", "leaf", "scalarise", "known", "known"]))
        if op == "delete" and allp:
            path, _ = draw(st.sampled_from(allp))
            del get_in(doc, path[:-1])[path[-1]]
        elif op == "unknown":
            maps = [()] + [p for p, v in allp if isinstance(v, dict)]
            parent = draw(st.sampled_from(maps))
            target = get_in(doc, parent)
            k = draw(st.one_of(st.sampled_from(NASTY_KEYS), keys))
            if k in target:
                k = f"zz{k}"
            target[k] = fresh(values)
            path = parent + (k,)
        elif op == "leaf" and allp:
            leaves = [p for p, v in allp if not isinstance(v, dict)] or [p for p, _ in allp]
            path = draw(st.sampled_from(leaves))
            get_in(doc, path[:-1])[path[-1]] = fresh(values)
        elif op == "scalarise" and any(isinstance(v, dict) for _, v in allp):
            path = draw(st.sampled_from([p for p, v in allp if isinstance(v, dict)]))
            get_in(doc, path[:-1])[path[-1]] = fresh(scalars)
        else:  # a schema key, set to a plausible or a bad value, creating mappings on the way
            path = tuple(draw(st.sampled_from(SCHEMA_KEYS)).split("."))
            d = doc
            for i, p in enumerate(path[:-1]):
                if not isinstance(d.get(p), dict):
                    d[p] = {}
                    touched.append(path[: i + 1])
                d = d[p]
            d[path[-1]] = fresh(st.one_of(plausible, plausible, values))
        touched.append(path)
    return touched


_VEHICLE: dict = {}


def default_vehicle() -> tuple[str, dict]:
    """The default vehicle file's text and a fresh copy of its document (parsed once: pure-Python
    PyYAML takes ~15 ms for it, half of what an example of the scenario fuzz costs)."""
    if not _VEHICLE:
        from auvsim.vehicle import default_vehicle_text

        _VEHICLE["text"] = default_vehicle_text()
        _VEHICLE["doc"] = yaml.safe_load(_VEHICLE["text"])
    return _VEHICLE["text"], copy.deepcopy(_VEHICLE["doc"])


def support_files(draw, d: Path) -> None:
    """Files a mutated scenario may name: a sea-floor profile and vehicle files (good and bad)."""
    (d / "profile.csv").write_text("distance_m,height_m\n0,0\n100,2\n200,-1\n300,0\n400,1\n", encoding="utf-8")
    (d / "bad.csv").write_text(draw(st.text(max_size=200)), encoding="utf-8", errors="surrogatepass")
    vtext, vdoc = default_vehicle()
    (d / "vehicle.yaml").write_text(vtext, encoding="utf-8")
    draw(mutations(vdoc, max_n=2))
    (d / "bad_vehicle.yaml").write_text(yaml.safe_dump(vdoc), encoding="utf-8")


# -- running a scenario file --------------------------------------------------------------------
def run_file(path: Path, out: Path):
    args = ["run", path, "-o", out, "-q"]
    res, cpu = invoke(args)
    check_clean(args, res)
    return res, cpu


def check_run_outcome(res, path: Path, out: Path):
    """Exit 0: the scenario is valid and the results file is there; exit 2: every problem line
    names the file."""
    if res.exit_code == 0:
        load_scenario(path)  # raises when the command ran an invalid scenario
        assert out.is_file(), "exit 0 without a results file"
        with h5py.File(out, "r") as f:
            assert f.attrs["kind"] == "run"
    else:
        lines = error_lines(res)
        assert lines, f"exit 2 without an error line:\n{res.stderr}"
        assert not out.exists(), "exit 2 but a results file was written"
        for ln in lines:
            assert ln.startswith(f"error: {path}: "), f"a problem line that does not start with the file:\n{ln}"


def names_touched(res, path: Path, touched) -> bool:
    """Some problem line names a touched key (at the key position, or an ancestor or child of it)."""
    text = res.stderr
    for t in touched:
        if dotted(t) and re.search(rf"(^|[\s:(.]){re.escape(dotted(t))}($|[\s:.)])", text, re.M):
            return True
        for i in range(1, len(t) + 1):
            a = dotted(t[:i])
            if f"{path}: {a}:" in text or f"{path}: {a}." in text:
                return True
    return False


# -- scenario files ------------------------------------------------------------------------------
def test_scenario_mutations():
    """Paper scenarios with 1-3 mutations (deleted, unknown, retyped, out-of-range keys...)."""

    @examples("mutate")
    @given(st.data())
    def prop(data):
        src = data.draw(st.sampled_from(sorted(PAPER_DOCS)), label="paper scenario")
        doc = copy.deepcopy(PAPER_DOCS[src])
        touched = data.draw(mutations(doc), label="touched")
        with tempfile.TemporaryDirectory() as td:
            d = Path(td)
            support_files(data.draw, d)
            path, out = d / "scenario.yaml", d / "out" / "run.h5"
            text = yaml.safe_dump(doc, sort_keys=False)
            path.write_text(text, encoding="utf-8")
            note(text)
            res, _ = run_file(path, out)
            check_run_outcome(res, path, out)
            if res.exit_code == 2:
                assert names_touched(res, path, touched), (
                    f"no problem names a mutated key {[dotted(t) for t in touched]}:\n{res.stderr}"
                )

    run_counted("scenario mutations", prop)


def test_random_yaml_documents():
    """Fully random YAML documents (mappings, lists, scalars; schema keys and junk keys)."""

    top = st.one_of(
        yaml_docs,
        st.dictionaries(keys, values, max_size=8),
        st.fixed_dictionaries(
            {"name": values, "initial": values, "controller": values},
            optional={k: values for k in ("duration_s", "dt_s", "seed", "seafloor", "sensors", "estimator", "sweep")},
        ),
    )

    @examples("random_doc")
    @given(top, st.booleans(), st.booleans())
    def prop(doc, flow, unicode):
        with tempfile.TemporaryDirectory() as td:
            path, out = Path(td) / "doc.yaml", Path(td) / "out.h5"
            text = yaml.safe_dump(doc, default_flow_style=flow, allow_unicode=unicode)
            path.write_text(text, encoding="utf-8")
            note(text)
            res, _ = run_file(path, out)
            check_run_outcome(res, path, out)
            if res.exit_code == 2:
                if doc is None:
                    assert "empty" in res.stderr, res.stderr
                elif not isinstance(doc, dict):
                    assert "mapping" in res.stderr, res.stderr
                else:
                    named = [(k,) for k in doc] + [("name",), ("initial",), ("controller",)]
                    assert names_touched(res, path, named), f"no problem names a key of the document:\n{res.stderr}"

    run_counted("random YAML documents", prop)


YAML_TOKENS = [
    "a",
    "name",
    "controller",
    "initial",
    ":",
    ": ",
    " ",
    "  ",
    "\n",
    "\t",
    "- ",
    "[",
    "]",
    "{",
    "}",
    ",",
    "&a ",
    "*a",
    "!!str ",
    "!!int ",
    "!!float ",
    "!!timestamp ",
    "!!binary ",
    "!!bool ",
    "!!map ",
    "!!set ",
    "!!omap ",
    "!x ",
    "|",
    ">",
    "'",
    '"',
    "#",
    "? ",
    "%YAML 1.1\n",
    "%TAG ! tag:x,2000:\n",
    "---\n",
    "...\n",
    "<<: ",
    "1e5",
    "-1",
    ".nan",
    ".inf",
    "0x1F",
    "0o17",
    "1_000",
    "190:20:30",
    "2001-12-14",
    "2001-13-45",
    "2001-02-30 10:00:00",
    "~",
    "null",
    "\\",
    "\\u",
    "\ufeff",
    "\x00",
    "\x85",
    "\u2028",
    "\x7f",
    "é",
    "💥",
]


def text_edit(text: str):
    @st.composite
    def edit(draw):
        t = text
        for _ in range(draw(st.integers(1, 4))):
            i = draw(st.integers(0, len(t)))
            j = draw(st.integers(i, min(len(t), i + 20)))
            t = t[:i] + draw(st.one_of(st.sampled_from(YAML_TOKENS), st.text(max_size=5), st.just(""))) + t[j:]
        return t

    return edit()


def test_random_text_and_bytes():
    """Random bytes, random text, random YAML-ish token soup and byte edits of the paper files."""

    def any_input(data):
        kind = data.draw(st.sampled_from(["bytes", "text", "tokens", "edit", "empty"]), label="kind")
        if kind == "bytes":
            return data.draw(st.binary(max_size=2000))
        if kind == "text":
            return data.draw(st.text(max_size=300)).encode("utf-8", "surrogatepass")
        if kind == "tokens":
            return "".join(data.draw(st.lists(st.sampled_from(YAML_TOKENS), max_size=40))).encode("utf-8")
        if kind == "empty":
            return data.draw(
                st.sampled_from(["", " ", "\n\n", "# only a comment\n", "---\n", "---\n...\n", "~", "null", "\ufeff"])
            ).encode("utf-8")
        src = data.draw(st.sampled_from(sorted(PAPER_TEXT)))
        return data.draw(text_edit(PAPER_TEXT[src])).encode("utf-8", "surrogatepass")

    @examples("text")
    @given(st.data())
    def prop(data):
        raw = any_input(data)
        with tempfile.TemporaryDirectory() as td:
            path, out = Path(td) / "in.yaml", Path(td) / "out.h5"
            path.write_bytes(raw)
            note(repr(raw[:400]))
            res, _ = run_file(path, out)
            check_run_outcome(res, path, out)
            if res.exit_code == 2 and "invalid YAML" in res.stderr:
                assert yaml_error_ok(res.stderr), f"a YAML error without line and column:\n{res.stderr}"

    run_counted("random text and bytes", prop)


TAGS = [
    '!!python/object/apply:os.system ["touch {m}"]',
    '!!python/object/new:os.system ["touch {m}"]',
    '!!python/object/apply:subprocess.check_call [["touch", "{m}"]]',
    "!!python/object/apply:builtins.exec [\"open('{m}', 'w').close()\"]",
    "!!python/object/apply:builtins.eval [\"__import__('os').system('touch {m}')\"]",
    "!!python/object:os.system {{}}",
    "!!python/name:os.system",
    "!!python/module:os",
    "!!python/tuple [1, 2]",
    '!python/object/apply:os.system ["touch {m}"]',
    '!<tag:yaml.org,2002:python/object/apply:os.system> ["touch {m}"]',
    '!!python/object/apply:os.system\n  args: ["touch {m}"]',
]


def test_python_object_tags_never_execute():
    """Python object tags anywhere in a scenario, for run and sweep: refused, marker never made."""

    @examples("tags")
    @given(st.data())
    def prop(data):
        src = data.draw(st.sampled_from(sorted(PAPER_DOCS)))
        doc = copy.deepcopy(PAPER_DOCS[src])
        paths = [p for p, _ in walk(doc)]
        where = data.draw(st.sampled_from(["leaf", "new key", "top", "sweep"]))
        tag = data.draw(st.sampled_from(TAGS))
        with tempfile.TemporaryDirectory() as td:
            d = Path(td)
            marker = d / "MARKER"
            sentinel = "SENTINEL_VALUE_9f3"
            if where == "leaf":
                path = data.draw(st.sampled_from(paths))
                get_in(doc, path[:-1])[path[-1]] = sentinel
            elif where == "new key":
                doc[data.draw(keys)] = sentinel
            elif where == "sweep":
                doc["sweep"] = {"set": {"controller.model": ["lti", sentinel]}}
            if where == "top":
                text = tag.format(m=marker) + "\n"
            else:
                text = yaml.safe_dump(doc, sort_keys=False, default_flow_style=False, width=10**6)
                line = next(ln for ln in text.splitlines() if sentinel in ln)
                indent = " " * (len(line) - len(line.lstrip(" -")) + 2)
                text = text.replace(sentinel, tag.format(m=marker).replace("\n", "\n" + indent))
            path = d / "tagged.yaml"
            path.write_text(text, encoding="utf-8")
            note(text)
            cmd = data.draw(st.sampled_from(["run", "sweep"]))
            args = [cmd, path, "-o", d / "out.h5", "-q"] + (
                ["--workers", "1", "--summary-only"] if cmd == "sweep" else []
            )
            res, _ = invoke(args)
            assert not marker.exists(), "a Python object tag executed code"
            check_clean(args, res)
            assert res.exit_code == 2, res.stdout
            assert str(path) in res.stderr
            assert yaml_error_ok(res.stderr), res.stderr

    run_counted("Python object tags", prop)


# -- bombs, nesting, size ------------------------------------------------------------------------
@st.composite
def bomb_or_deep(draw):
    """(kind, text, refuse): alias bombs (lists or mappings), many aliases, deep nesting and
    long or oversized files. ``refuse``: True when the text is clearly past a bound of
    :mod:`auvsim.core.yamlsafe` (then the message must be a YAML error), None when near one."""
    kind = draw(
        st.sampled_from(
            [
                "list-bomb",
                "map-bomb",
                "deep-flow-seq",
                "deep-flow-map",
                "deep-block-seq",
                "deep-block-map",
                "many-aliases",
                "size",
            ]
        )
    )
    refuse = None
    if kind.endswith("bomb"):
        w, levels = draw(st.integers(2, 12)), draw(st.integers(1, 12))
        lines = ["l0: &l0 [" + ", ".join(["lol"] * w) + "]"]
        size, total = w + 1, 2 + w + 1
        for i in range(1, levels + 1):
            if kind == "list-bomb":
                lines.append(f"l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * w) + "]")
                size = 1 + w * size
            else:
                lines.append(f"l{i}: &l{i} {{" + ", ".join(f"k{j}: *l{i - 1}" for j in range(w)) + "}")
                size = 1 + w * (1 + size)
            total += 1 + size
        body = "\n".join(lines) + "\n"
        if w * levels > 200 or total > 100_500:
            refuse = True
        elif total < 99_000:
            refuse = False
    elif kind.startswith("deep"):
        n = draw(st.one_of(st.integers(1, 120), st.sampled_from([36, 37, 38, 39, 40, 41, 42, 1000, 30_000])))
        if kind == "deep-flow-seq":
            body = "x: " + "[" * n + "1" + "]" * n + "\n"
        elif kind == "deep-flow-map":
            body = "x: " + "{a: " * n + "1" + "}" * n + "\n"
        elif kind == "deep-block-seq":
            n = min(n, 2000)
            body = "x:\n" + "".join("  " * (i + 1) + "-\n" for i in range(n - 1)) + "  " * n + "- 1\n"
        else:
            n = min(n, 2000)
            body = "".join("  " * i + f"k{i}:\n" for i in range(n)) + "  " * n + "1\n"
        refuse = True if n >= 42 else (False if n <= 35 else None)  # the bound is 40 levels
    elif kind == "many-aliases":
        n = draw(st.integers(150, 400))
        body = "a: &a 1\nb: [" + ", ".join(["*a"] * n) + "]\n"
        refuse = True if n > 201 else (False if n < 199 else None)
    else:
        n = draw(st.sampled_from([10_000, 999_000, 1_000_001, 1_500_000]))
        body = "long_text: '" + "x" * n + "'\n"
    if draw(st.booleans()):  # inside a (then invalid) paper scenario: the bound comes first
        body = PAPER_TEXT[draw(st.sampled_from(sorted(PAPER_TEXT)))] + "\n" + body
    if kind == "size":
        refuse = len(body.encode()) > 1_000_000
    return kind, body, refuse


def test_bombs_and_deep_nesting_are_bounded():
    """Alias bombs, deep nesting and huge files: exit 2 within 60 s of CPU time and a traced peak
    below 200 MB (bombs and nesting). Quiet, each takes under 2 s of CPU (a file near the 1 MB
    bound, or 1,000 levels of flow brackets under tracemalloc: PyYAML is pure Python here); the
    bound is a hang guard, not a speed test: unbounded work on these inputs takes minutes or never
    ends. CPU time, unlike wall time, does not grow with the load of the machine."""

    @examples("bombs")
    @given(bomb_or_deep(), st.sampled_from(["run", "sweep"]))
    def prop(case, cmd):
        kind, text, refuse = case
        note(f"{kind}: {text[:300]!r} ... ({len(text)} chars), refuse={refuse}")
        with tempfile.TemporaryDirectory() as td:
            path = Path(td) / "bomb.yaml"
            path.write_text(text, encoding="utf-8")
            args = [cmd, path, "-o", Path(td) / "out.h5", "-q"] + (["--workers", "1"] if cmd == "sweep" else [])
            traced = kind != "size"  # tracemalloc slows a 1 MB parse several times over
            if traced:
                tracemalloc.start()
            try:
                res, cpu = invoke(args)
                peak = tracemalloc.get_traced_memory()[1] if traced else 0
            finally:
                if traced:
                    tracemalloc.stop()
            check_clean(args, res)
            assert res.exit_code == 2, res.stdout
            assert str(path) in res.stderr
            assert cpu < 60.0, f"{kind}: {cpu:.2f} s of CPU time"  # a hang guard (see the docstring)
            assert peak < 200e6, f"{kind}: {peak / 1e6:.0f} MB"
            if refuse:
                assert "invalid YAML" in res.stderr, res.stderr
                assert yaml_error_ok(res.stderr), res.stderr
            elif refuse is False:
                assert "invalid YAML" not in res.stderr, res.stderr

    run_counted("bombs and deep nesting", prop)


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs Linux /proc")
@pytest.mark.parametrize("body", ["wide-list", "wide-map"])
def test_widest_document_under_the_size_bound_is_bounded(tmp_path, body):
    """The widest documents under the 1 MB bound (500,000 and 180,000 values, past the 100,000
    value bound), refused by the YAML reader alone; CPU time and peak memory measured in a fresh
    child process (peak RSS, with the interpreter's own ~40 MB). Quiet, the parse takes ~4 s of
    CPU; the 120 s bound is a hang guard, not a speed test, and the child's RLIMIT_CPU (240 s)
    ends a hang that spins, the wall guard one that sleeps."""
    text = "a: [" + "1," * 499990 + "1]\n" if body == "wide-list" else "".join(f"k{i}: 1\n" for i in range(90000))
    assert len(text) < 1_000_000
    p = tmp_path / "wide.yaml"
    p.write_text(text)
    # peak RSS from VmHWM (ru_maxrss would include the pytest process's own, inherited across exec)
    code = (
        "import re, sys, time; from auvsim.scenario import parse_yaml, ScenarioError\n"
        "t = time.process_time()\n"
        "try: parse_yaml(open(sys.argv[1]).read(), 'wide.yaml')\n"
        "except ScenarioError as e: print(e.problems[0])\n"
        "hwm = re.search(r'VmHWM:\\s*(\\d+)', open('/proc/self/status').read()).group(1)\n"
        "print(time.process_time() - t, hwm)\n"
    )

    def limit():
        resource.setrlimit(resource.RLIMIT_CPU, (240, 245))
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))

    try:
        out = subprocess.run(
            [sys.executable, "-c", code, str(p)],
            capture_output=True,
            text=True,
            preexec_fn=limit,
            stdin=subprocess.DEVNULL,
            timeout=WALL_GUARD_S,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(
            f"refusing a {len(text)}-byte document: still running after {WALL_GUARD_S:.0f} s of wall time (a hang)"
        )
    assert out.returncode == 0, (
        f"the child ended with {out.returncode}"
        + (" (its 240 s CPU limit: a hang)" if out.returncode == -signal.SIGXCPU else "")
        + f":\n{out.stderr[-2000:]}"
    )
    msg, last = out.stdout.strip().splitlines()[:-1], out.stdout.strip().splitlines()[-1]
    secs, rss_kb = float(last.split()[0]), int(last.split()[1])
    print(f"\n[fuzz:{PROFILE}] {body} ({len(text)} bytes): {secs:.1f} s of CPU, peak RSS {rss_kb / 1024:.0f} MB; {msg}")
    assert msg and "values once its aliases are expanded" in msg[0]
    assert secs < 120.0, f"{secs:.1f} s of CPU to refuse a {len(text)}-byte document"  # hang guard, not a speed test
    assert rss_kb < 300 * 1024, f"peak RSS {rss_kb / 1024:.0f} MB to refuse a {len(text)}-byte document"


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="needs /dev/zero")
@pytest.mark.parametrize("where", ["scenario", "vehicle", "seafloor.csv"])
def test_endless_input_files_are_bounded(tmp_path, where, fork_server):
    """A scenario, vehicle or profile path naming an endless file (/dev/zero): exit 2, not a read
    until memory runs out (here under a 2 GB address-space limit, in a child process) nor one that
    never ends (its CPU limit, :data:`CHILD_CPU_S`; quiet, the refusal takes ~0.1 s)."""
    doc = copy.deepcopy(TINY)
    if where == "vehicle":
        doc["vehicle"] = "/dev/zero"
    elif where == "seafloor.csv":
        doc["seafloor"] = {"model": "profile", "csv": "/dev/zero"}
    sc = tmp_path / "endless.yaml"
    sc.write_text(yaml.safe_dump(doc), encoding="utf-8")
    target = Path("/dev/zero") if where == "scenario" else sc
    res = fork_server.run(["run", target, "-o", tmp_path / "out.h5", "-q"])
    assert child_failure(res) is None, f"{child_failure(res)}:\n{res.stderr[-2000:]}"
    assert "Traceback" not in res.stderr, res.stderr
    assert res.returncode == 2, f"exit {res.returncode} after {res.cpu_s:.1f} s of CPU: {res.stderr.strip()[:300]}"
    assert "/dev/zero" in res.stderr, res.stderr


# -- file names ------------------------------------------------------------------------------------
def test_odd_file_names_are_named_verbatim():
    """Scenario and output file names with markup-like and other odd characters."""

    name_chars = st.sampled_from(list("ab-_ .,;'()[]{}:!~#$%&=+@é💥") + ["[/]", "[b]", ":x:", "[red]"])
    names = (
        st.lists(name_chars, min_size=1, max_size=12)
        .map("".join)
        .filter(lambda s: all(part.strip(" .") for part in s.split("/")))
    )  # '/' makes folders: "[/]" is "[" / "]"

    @examples("names")
    @given(names, st.sampled_from(["empty", "unknown key", "valid"]))
    def prop(stem, content):
        with tempfile.TemporaryDirectory() as td:
            path = Path(td) / f"{stem}.yaml"
            out = Path(td) / f"{stem}.h5"
            path.parent.mkdir(parents=True, exist_ok=True)
            doc = {"empty": None, "unknown key": {**TINY, "bogus": 1}, "valid": TINY}[content]
            path.write_text("" if doc is None else yaml.safe_dump(doc), encoding="utf-8")
            res, _ = run_file(path, out)
            if content == "valid":
                assert res.exit_code == 0, res.stderr
                assert out.is_file()
                squeeze = lambda t: re.sub(r"\s+", "", t)  # noqa: E731 - the table title may wrap
                assert squeeze(str(out)) in squeeze(res.stdout), f"output path not shown verbatim:\n{res.stdout}"
            else:
                assert res.exit_code == 2
                assert str(path) in res.stderr, f"file name not shown verbatim:\n{res.stderr}"

    run_counted("odd file names", prop)


# -- sweep specs -------------------------------------------------------------------------------------
num_token = st.one_of(
    st.floats().map(repr),
    st.integers(-(10**6), 10**6).map(str),
    st.integers().map(str),
    st.sampled_from(
        [
            "nan",
            "inf",
            "-inf",
            "1e400",
            "-0",
            "0x10",
            "1_0",
            " 1 ",
            "",
            "1e-320",
            "5e-324",
            "1e308",
            "-1e308",
            "١",
            "1e300",
            "1e-300",
            "+5",
            ".5",
            "5.",
        ]
    ),
)
small_grid = st.builds(
    lambda a, k, s: f"{a:g}:{a + k * s:g}:{s:g}",
    st.integers(-60, 60),
    st.integers(0, 3),
    st.sampled_from([0.5, 1, 5, 10, 20]),
)
offsets_str = st.one_of(
    small_grid,
    small_grid,
    st.tuples(num_token, num_token, num_token).map(":".join),
    st.text(max_size=20),
    st.lists(num_token, max_size=5).map(":".join),
)
ROW_FIELDS = [
    "key",
    "rep",
    "seed",
    "refined",
    "verdict",
    "headed_backward",
    "qp_failures",
    "wall_time_s",
    "error",
    "settling_time_s",
    "iae_m_s",
    "tv_beta_rad",
]
set_keys = st.one_of(
    st.sampled_from(SCHEMA_KEYS),
    st.sampled_from(
        ROW_FIELDS
        + NASTY_KEYS
        + ["initial.offset_m.x", "name.x", "sweep.x", "controller.weights.x", "seafloor.sinusoid.amplitude_m"]
    ),
    st.text(printable, max_size=12),
)
SET_MARKER = Path(tempfile.gettempdir()) / f"auvsim-fuzz-set-marker-{os.getpid()}"  # made only if a tag ran
SET_TOKENS = [
    "lti",
    "ltv",
    "constant",
    "state_dependent",
    "flat",
    "filtered_noise",
    "ekf",
    "truth",
    "0.3",
    "1",
    "-1",
    "0",
    "2",
    "1e308",
    ".nan",
    ".inf",
    "true",
    "false",
    "null",
    "~",
    "'q'",
    '"q"',
    "[1",
    "{a: 1}",
    "[1, 2]",
    "2020-01-01",
    "2020-13-45",
    "!!binary aGk=",
    "!!python/name:os.system",
    f"!!python/object/apply:os.system ['touch {SET_MARKER}']",
    "*x",
    "&a 1",
    "&a [*a]",
    "!!int x",
    "!!bool maybe",
    "1e400",
    "1" * 5000,
    "x" * 70,
    "profile",
    "0x10",
    "190:20:30",
    "a: b",
]
set_values = st.lists(st.one_of(st.sampled_from(SET_TOKENS), st.text(printable, max_size=8)), min_size=1, max_size=3)
VALID_SETS = [
    "controller.model=lti,ltv",
    "controller.weights.mode=constant,state_dependent",
    "estimator.kind=ekf,truth",
    "seed=1,2",
    "initial.offset_m=-5,5",
    "description=a,b",
    "controller.horizon_steps=3,4",
    "dt_s=0.1,0.2",
    "reference.altitude_m=40",
    "seafloor.model=flat,filtered_noise",
    "controller.beta_max_rad=0.3",
]
set_items = st.one_of(
    st.sampled_from(VALID_SETS),
    st.builds(lambda k, v: f"{k}={','.join(v)}", set_keys, set_values),
    st.builds(
        lambda k, v: f"{k}={','.join(v)}",
        st.sampled_from(["controller.model", "initial.offset_m", "controller.weights.mode", "estimator.kind", "seed"]),
        set_values,
    ),
    st.text(printable, max_size=20),
)
file_values = st.one_of(scalars, st.lists(scalars, max_size=3), st.sampled_from([[{"a": 1}], [[1]], [10**400]]))
sweep_section = st.one_of(
    st.none(),
    st.fixed_dictionaries(
        {},
        optional={
            "offsets": st.one_of(
                offsets_str,
                st.lists(
                    st.one_of(
                        st.integers(-80, 80), st.floats(), st.sampled_from([10**400, 2**70, True, "1", None, 1e308])
                    ),
                    max_size=4,
                ),
                scalars,
            ),
            "set": st.one_of(
                st.dictionaries(set_keys, st.one_of(st.lists(file_values, max_size=3), file_values), max_size=2),
                scalars,
            ),
            "seeds": st.one_of(st.integers(-2, 3), scalars),
            "bogus": scalars,
        },
    ),
    scalars,
)


def _n_cases(path: Path, offsets, sets, seeds):
    """How many cases the sweep would run (None: refused, or the library raised)."""
    try:
        spec = auvsim.app.sweep.load_sweep(path, offsets, sets, seeds)
    except Exception:  # noqa: BLE001 - the command's own exit code is what the test checks
        return None
    return math.prod(len(v) for v in spec.axes.values()) * spec.seeds


def test_sweep_specs():
    """Random --offsets, --set and --seeds, and random sweep: sections of the base scenario."""

    @examples("sweep")
    @given(
        st.one_of(st.none(), offsets_str),
        st.lists(set_items, max_size=3),
        st.one_of(st.none(), st.integers(-2, 3), st.sampled_from([10**6, 2**63])),
        sweep_section,
    )
    def prop(offsets, sets, seeds, section):
        with tempfile.TemporaryDirectory() as td:
            d = Path(td)
            doc = copy.deepcopy(TINY)
            if section is not None:
                doc["sweep"] = section
            path, out = d / "base.yaml", d / "sweep.h5"
            text = yaml.safe_dump(doc, sort_keys=False)
            path.write_text(text, encoding="utf-8")
            note(text)
            n = _n_cases(path, offsets, sets, seeds)
            if n is not None and n > 12:
                count("skipped")
                assume(False)  # a valid but long sweep: not run here
            args = ["sweep", path, "-o", out, "-q", "--summary-only", "--workers", "1"]
            if offsets is not None:
                args += [f"--offsets={offsets}"]
            for s in sets:
                args += [f"--set={s}"]
            if seeds is not None:
                args += ["--seeds", seeds]
            res, _ = invoke(args)
            assert not SET_MARKER.exists(), "a Python object tag in --set executed code"
            check_clean(args, res)
            if res.exit_code == 0:
                assert out.is_file()
                with h5py.File(out, "r") as f:
                    assert f.attrs["kind"] == "sweep" and bool(f.attrs["complete"])
            else:
                lines = error_lines(res)
                assert lines, res.stderr
                for ln in lines:
                    assert str(path) in ln or re.match(r"error: (--(set|offsets|seeds|workers)\b|sweep: )", ln), (
                        f"a problem line naming neither the file nor the option:\n{ln}"
                    )
                assert "error: --set:" not in res.stderr, f"a --set problem that does not name its key:\n{res.stderr}"

    run_counted("sweep specs", prop)


# -- report inputs ------------------------------------------------------------------------------------
attr_values = st.one_of(
    st.integers(-(2**63), 2**63 - 1),
    st.floats(),
    st.text(printable, max_size=20),
    st.binary(max_size=10).map(np.void),
    st.lists(st.integers(-5, 5), min_size=2, max_size=4).map(np.array),
    st.sampled_from([np.arange(3), np.array([1.5]), "1", "2", "1.0", "", "run", "sweep", b"run"]),
)


def set_attr(obj, name, value):
    # a value h5py cannot store (e.g. an empty opaque): leave it
    with contextlib.suppress(TypeError, ValueError):
        obj.attrs[name] = value


def _foreign(draw, f):
    """Random groups, datasets and attributes; optionally forged auvsim attributes."""
    for _ in range(draw(st.integers(0, 5))):
        name = "/".join(
            draw(
                st.lists(
                    st.sampled_from(["a", "b", "time_s", "plant", "state", "summary", "cases", "cases_data", "solver"]),
                    min_size=1,
                    max_size=3,
                )
            )
        )
        if name in f:
            continue
        try:
            if draw(st.booleans()):
                f.create_group(name)
            else:
                f[name] = draw(
                    st.sampled_from([np.zeros(3), np.zeros((2, 6)), np.array([b"x"]), np.arange(5), np.zeros(0), 1.0])
                )
        except (ValueError, TypeError):
            pass
    for _ in range(draw(st.integers(0, 4))):
        set_attr(
            f,
            draw(
                st.sampled_from(
                    ["kind", "auvsim_version", "schema_version", "x", "scenario_yaml", "sweep_spec", "complete"]
                )
            ),
            draw(attr_values),
        )


def _edit_real(draw, f):
    """Delete, replace or retype datasets, groups and attributes of a real auvsim file."""
    names = []
    f.visit(names.append)
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["schema", "attr", "del-attr", "del", "replace"]))
        if op == "schema":
            f.attrs["schema_version"] = draw(st.integers(2, 2**62))
        elif op == "attr":
            set_attr(f, draw(st.sampled_from(sorted(f.attrs) + ["kind"])), draw(attr_values))
        elif op == "del-attr" and len(f.attrs):
            del f.attrs[draw(st.sampled_from(sorted(f.attrs)))]
        elif names:
            n = draw(st.sampled_from(names))
            if n in f:
                del f[n]
                if op == "replace":
                    f[n] = draw(
                        st.sampled_from(
                            [
                                np.zeros(3),
                                np.zeros((4, 6)),
                                np.zeros(0),
                                np.array([b"a", b"b"]),
                                np.full(4, np.nan),
                                np.zeros((5, 1)),
                            ]
                        )
                    )


def test_report_inputs(real_files, fork_server):
    """report on random bytes, foreign HDF5 files and truncated, damaged or edited auvsim files;
    bit flips and HDF5-signed junk, whose damaged metadata may crash the HDF5 library itself, in
    a child process each (:class:`ForkServer`). In the ci profile failures are not shrunk: an
    example that the report accepts draws its figures (seconds), and the examples are small
    already (the kind of damage is in the notes)."""

    @examples("report", **({} if PROFILE == "thorough" else {"phases": (Phase.explicit, Phase.reuse, Phase.generate)}))
    @given(st.data())
    def prop(data):
        kind = data.draw(
            st.sampled_from(
                [
                    "bytes",
                    "hdf5-signature",
                    "foreign",
                    "truncate",
                    "flip",
                    "edit",
                    "edit",
                    "schema",
                    "missing",
                    "directory",
                ]
            ),
            label="kind",
        )
        src = data.draw(st.sampled_from(["run", "sweep"]), label="source")
        with tempfile.TemporaryDirectory() as td:
            d = Path(td)
            path = d / "input.h5"
            real = real_files[src]
            if kind == "bytes":
                path.write_bytes(data.draw(st.binary(max_size=4000)))
            elif kind == "hdf5-signature":
                path.write_bytes(b"\x89HDF\r\n\x1a\n" + data.draw(st.binary(max_size=4000)))
            elif kind == "foreign":
                with h5py.File(path, "w") as f, contextlib.suppress(OSError, KeyError):
                    _foreign(data.draw, f)  # h5py may refuse an edit: the file is what it is
            elif kind == "truncate":
                path.write_bytes(real[: data.draw(st.integers(0, len(real) - 1))])
            elif kind == "flip":
                b = bytearray(real)
                for _ in range(data.draw(st.integers(1, 8))):
                    b[data.draw(st.integers(0, len(b) - 1))] = data.draw(st.integers(0, 255))
                path.write_bytes(bytes(b))
            elif kind in ("edit", "schema"):
                path.write_bytes(real)
                with h5py.File(path, "a") as f, contextlib.suppress(OSError, KeyError):
                    if kind == "schema":
                        f.attrs["schema_version"] = data.draw(st.integers(2, 2**62))
                    else:
                        _edit_real(data.draw, f)
            elif kind == "directory":
                path.mkdir()
            files = [path]
            if data.draw(st.booleans()):  # next to a good file
                good = d / "good.h5"
                good.write_bytes(real_files[data.draw(st.sampled_from(["run", "sweep"]))])
                files.insert(data.draw(st.integers(0, 1)), good)
            note(f"{kind} of {src}: {files}")
            args = ["report", *files, "-o", d / "rep"]
            if kind in ("flip", "hdf5-signature"):
                # damaged HDF5 metadata can crash the HDF5 library itself (SIGSEGV): in a child process
                res = invoke_child(fork_server, args)
                assert res.failure is None, f"auvsim report {res.failure}:\n{res.stderr[-2000:]}"
                assert "Traceback" not in res.stderr, res.stderr
                assert res.exit_code in (0, 2), f"exit code {res.exit_code}:\n{res.stderr[-2000:]}"
            else:
                res, _ = invoke(args)
                check_clean(args, res)
            if res.exit_code == 0:
                assert (d / "rep" / "report.html").is_file()
            else:
                assert str(path) in res.stderr, f"the bad file is not named:\n{res.stderr}"
                assert not (d / "rep" / "report.html").exists()
            if kind == "schema":
                assert res.exit_code == 2 and "schema" in res.stderr, res.stderr

    run_counted("report inputs", prop)
