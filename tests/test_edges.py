"""Exit codes at the edges (issue 25, item 4), each through a real ``python -m auvsim`` process:
standard streams that cannot be written (a full device, a closed descriptor, a reader that went
away), a locale that cannot encode a name, names longer than the system takes, and sweep files
whose stored axes an ``auvsim sweep`` cannot have written.

Before: ``> /dev/full`` after the results were written was exit 1 ``internal error: OSError:
[Errno 28]`` (``scenarios``, ``vehicles``, ``schema``, ``--help``, ``--version``: a traceback);
``2> /dev/full`` stopped ``run`` at its progress bar, exit 1 and no results file; a closed
stdout was exit 0 with the table lost (and a file the command opened could take descriptor 1);
``PYTHONIOENCODING=ascii`` with ``-o ré.h5`` wrote the file, then exit 1 ``UnicodeEncodeError``;
``report`` of a name beyond the system's limit, ``run`` of such a scenario name, the report
folder made from a long input name: exit 1 ``OSError: [Errno 36]``; a sweep file whose stored axes
hold a list and a mapping: exit 0, "PARTIAL sweep: 0 of 0 grid cases".
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import pytest
import yaml
from small_scenario import SMALL

ROOT = Path(__file__).resolve().parents[1]
LOST = "cannot write to standard output"


def env(**changes) -> dict:
    """The child's environment: this tree first on its path, none of what would change its output
    (colour, width, the interpreter's warnings), and ``changes`` (a value None removes the variable)."""
    e = {
        k: v
        for k, v in os.environ.items()
        if k
        not in (
            "AUVSIM_LIFELINE_PARENT",
            "PYTHONWARNINGS",
            "PYTHONDEVMODE",
            "PYTHONINSPECT",
            "FORCE_COLOR",
            "NO_COLOR",
            "COLUMNS",
            "LINES",
            "PYTHONIOENCODING",
            "PYTHONUTF8",
        )
    }
    e["PYTHONPATH"] = str(ROOT) + (os.pathsep + e["PYTHONPATH"] if e.get("PYTHONPATH") else "")
    for k, v in changes.items():
        if v is None:
            e.pop(k, None)
        else:
            e[k] = v
    return e


class Done:
    """What a command gave: exit code, stdout and stderr (bytes and text)."""

    def __init__(self, res: subprocess.CompletedProcess):
        self.code = res.returncode
        self.out_b = res.stdout or b""
        self.err_b = res.stderr or b""
        self.out = self.out_b.decode("utf-8", "backslashreplace")
        self.err = self.err_b.decode("utf-8", "backslashreplace")

    def __repr__(self):
        return f"exit {self.code}\nstderr: {self.err[-3000:]}\nstdout: {self.out[-1500:]}"


def auvsim(*args, cwd: Path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, **envs) -> Done:
    """``python -m auvsim ARGS`` in ``cwd`` (a hang fails after 300 s rather than blocking)."""
    res = subprocess.run(
        [sys.executable, "-m", "auvsim", *map(str, args)],
        cwd=cwd,
        env=env(**envs),
        stdout=stdout,
        stderr=stderr,
        stdin=subprocess.DEVNULL,
        timeout=300,
    )
    return Done(res)


def shell(line: str, cwd: Path, **envs) -> Done:
    """``line`` run by bash (for redirections a child cannot be given otherwise: ``>&-``)."""
    res = subprocess.run(
        ["bash", "-c", line], cwd=cwd, env=env(**envs), capture_output=True, stdin=subprocess.DEVNULL, timeout=300
    )
    return Done(res)


def cmd_line(*args) -> str:
    return " ".join(shlex.quote(str(a)) for a in [sys.executable, "-m", "auvsim", *args])


def clean(d: Done) -> None:
    assert "Traceback" not in d.err and "internal error" not in d.err and "Exception ignored" not in d.err, d


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    """A folder with the scenario ``s.yaml``, a real run file ``r.h5`` and a real sweep file ``w.h5``
    (three offsets), made once, in this process (they are the tests' inputs, not under test)."""
    from typer.testing import CliRunner

    from auvsim.app.cli import app

    d = tmp_path_factory.mktemp("edges")
    (d / "s.yaml").write_text(yaml.safe_dump(SMALL, sort_keys=False), encoding="utf-8")
    for args in (
        ["run", d / "s.yaml", "-o", d / "r.h5", "-q"],
        ["sweep", d / "s.yaml", "--offsets", "0:2:1", "--workers", "1", "-o", d / "w.h5", "-q"],
    ):
        res = CliRunner().invoke(app, [str(a) for a in args])
        assert res.exit_code == 0, (res.stdout, res.stderr)
    return d


@pytest.fixture
def here(tmp_path, inputs) -> Path:
    for name in ("s.yaml", "r.h5", "w.h5"):
        shutil.copy(inputs / name, tmp_path / name)
    return tmp_path


def run_file_ok(path: Path) -> None:
    """A complete run file (so a command that lost its output still did its work)."""
    with h5py.File(path, "r") as f:
        assert f.attrs["kind"] == "run" and "summary" in f


# -- stdout and stderr that cannot be written ----------------------------------------------------------
COMMANDS = {
    "run": ("run", "s.yaml", "-o", "new.h5", "-q"),
    "sweep": ("sweep", "s.yaml", "--offsets", "0:1:1", "--workers", "1", "-o", "new.h5", "-q"),
    "report": ("report", "r.h5", "-o", "rep"),
    "scenarios": ("scenarios",),
    "vehicles": ("vehicles",),
    "validate": ("validate", "s.yaml"),
    "schema": ("schema",),
    "help": ("--help",),
    "run-help": ("run", "--help"),
    "version": ("--version",),
}


def did_its_work(name: str, here: Path) -> None:
    if name == "run":
        run_file_ok(here / "new.h5")
    elif name == "sweep":
        with h5py.File(here / "new.h5", "r") as f:
            assert f.attrs["kind"] == "sweep" and f.attrs["complete"]
    elif name == "report":
        assert (here / "rep" / "report.html").read_bytes().rstrip().endswith(b"</html>")


@pytest.mark.parametrize(
    "name",
    [
        n if n in ("run", "sweep", "report", "scenarios") else pytest.param(n, marks=pytest.mark.thorough)
        for n in COMMANDS
    ],
)
def test_stdout_to_a_full_device(here, name):
    """``> /dev/full``: the work is done, one line on stderr, exit 3 (not 1, not a traceback)."""
    with open("/dev/full", "wb") as full:
        done = auvsim(*COMMANDS[name], cwd=here, stdout=full)
    assert done.code == 3, done
    clean(done)
    assert done.err.strip().splitlines() == [
        f"error: {LOST} (No space left on device); what the command prints is lost, its work is done (any file it "
        "writes is written)"
    ], done
    did_its_work(name, here)


@pytest.mark.parametrize("name", ["run", pytest.param("report", marks=pytest.mark.thorough), "help"])
def test_stdout_closed(here, name):
    """``>&-``: as a full device (exit 3, one line); the command's own files never take descriptor 1."""
    done = shell(cmd_line(*COMMANDS[name]) + " >&-", here)
    assert done.code == 3, done
    clean(done)
    assert LOST in done.err and "Bad file descriptor" in done.err, done
    did_its_work(name, here)


def test_stderr_to_a_full_device_does_not_stop_a_run(here):
    """``2> /dev/full`` with the progress bar on: the run goes to its end, its table is on stdout,
    exit 3 (what it had to say on stderr is lost, and only the exit code can say so)."""
    with open("/dev/full", "wb") as full:
        done = auvsim("run", "s.yaml", "-o", "new.h5", cwd=here, stderr=full)
    assert done.code == 3, done
    assert "small  ->  new.h5" in done.out and "verdict" in done.out, done
    run_file_ok(here / "new.h5")


def test_both_streams_to_a_full_device(here):
    with open("/dev/full", "wb") as full:
        done = auvsim("run", "s.yaml", "-o", "new.h5", cwd=here, stdout=full, stderr=full)
    assert done.code == 3, done
    run_file_ok(here / "new.h5")


def test_stderr_closed_and_quiet_is_fine(here):
    """A closed stderr that nothing is written to is no failure: ``-q`` exit 0; with the progress bar, 3."""
    done = shell(cmd_line("run", "s.yaml", "-o", "new.h5", "-q") + " 2>&- <&-", here)
    assert done.code == 0, done
    run_file_ok(here / "new.h5")
    done = shell(cmd_line("run", "s.yaml", "-o", "new2.h5") + " 2>&-", here)
    assert done.code == 3, done
    run_file_ok(here / "new2.h5")


def test_bad_input_keeps_exit_2_when_stdout_is_full(here):
    """A command's own failure says more than its lost output: exit 2 stands, and its message is on stderr."""
    (here / "bad.yaml").write_text("x: 1\n", encoding="utf-8")
    with open("/dev/full", "wb") as full:
        done = auvsim("validate", "bad.yaml", cwd=here, stdout=full)
    assert done.code == 2, done
    assert "bad.yaml: name: required key is missing" in done.err and LOST not in done.err, done
    with open("/dev/full", "wb") as full:
        done = auvsim("validate", "bad.yaml", cwd=here, stderr=full)
    assert done.code == 2, done


@pytest.mark.parametrize(
    "name,stream,code",
    [
        ("run", "stdout", 141),
        pytest.param("run-progress", "stderr", 141, marks=pytest.mark.thorough),
        pytest.param("vehicles", "stdout", 141, marks=pytest.mark.thorough),
        ("vehicles", "stderr", 0),
    ],
)
def test_a_reader_that_went_away(here, name, stream, code):
    """A pipe whose reader is gone (as ``| head -1`` leaves it once head has its line): 141 = 128 +
    SIGPIPE, quietly, as any program in a pipeline; the run's file is written. A stream the command
    writes nothing to (``vehicles``' stderr) is no failure."""
    args = COMMANDS["run"][:-1] if name == "run-progress" else COMMANDS[name]  # without -q: a progress bar
    r, w = os.pipe()
    os.close(r)  # the reader left before the first write: every write is EPIPE, whatever the timing
    try:
        done = auvsim(*args, cwd=here, **{stream: w})
    finally:
        os.close(w)
    assert done.code == code, done
    clean(done)
    assert done.err == "", done
    if stream == "stderr":
        assert done.out.startswith("remus100: ") if name == "vehicles" else "small  ->  new.h5" in done.out, done
    if name.startswith("run"):
        run_file_ok(here / "new.h5")


def test_head_of_a_listing(here):
    """The real pipeline: ``auvsim vehicles | head -1`` shows the first line and the command does not
    fail with a traceback (0 when its output fit the pipe before head left, else 141)."""
    done = shell("set -o pipefail; " + cmd_line("vehicles") + " | head -1", here)
    assert done.code in (0, 141), done
    assert done.out.startswith("remus100: ") and done.out.count("\n") == 1, done
    assert done.err == "", done


# -- a locale that cannot encode a name -------------------------------------------------------------
def test_ascii_locale_escapes_non_ascii_names(here):
    """``PYTHONIOENCODING=ascii`` and non-ASCII names in a table, a message and a file: printed as
    ``\\xe9``, the commands succeed, the files have their real names."""
    ascii_env = {"PYTHONIOENCODING": "ascii"}
    done = auvsim("run", "s.yaml", "-o", "ré.h5", "-q", cwd=here, **ascii_env)
    assert done.code == 0, done
    assert "small  ->  r\\xe9.h5" in done.out and done.out_b.isascii(), done
    run_file_ok(here / "ré.h5")
    shutil.copy(here / "s.yaml", here / "sé.yaml")
    done = auvsim("validate", "sé.yaml", cwd=here, **ascii_env)
    assert done.code == 0 and done.out.strip() == "s\\xe9.yaml: valid scenario file", done


@pytest.mark.thorough
def test_ascii_locale_escapes_non_ascii_names_in_a_sweep_and_a_report(here):
    """The same for a sweep's table (a swept text value) and a report's folder."""
    ascii_env = {"PYTHONIOENCODING": "ascii"}
    shutil.copy(here / "r.h5", here / "ré.h5")
    done = auvsim(
        "sweep",
        "s.yaml",
        "--offsets",
        "0:1:1",
        "--set",
        "description=été,ünter",
        "--workers",
        "1",
        "-o",
        "wé.h5",
        "-q",
        cwd=here,
        **ascii_env,
    )
    assert done.code == 0, done
    assert "w\\xe9.h5" in done.out and "\\xe9t\\xe9" in done.out and "\\xfcnter" in done.out, done
    done = auvsim("report", "ré.h5", "wé.h5", "-o", "rapport-é", cwd=here, **ascii_env)
    assert done.code == 0, done
    assert "report: rapport-\\xe9/report.html" in done.out, done
    assert (here / "rapport-é" / "report.html").is_file()


def test_ascii_locale_escapes_non_ascii_keys_in_errors(here):
    """An unknown key in Cyrillic, a missing file with an accent: exit 2, the message in escapes."""
    d = yaml.safe_load(yaml.safe_dump(SMALL))
    d["ключ"] = 1
    (here / "k.yaml").write_text(yaml.safe_dump(d, allow_unicode=True), encoding="utf-8")
    done = auvsim("run", "k.yaml", "-q", cwd=here, PYTHONIOENCODING="ascii")
    assert done.code == 2, done
    clean(done)
    assert "k.yaml: \\u043a\\u043b\\u044e\\u0447: " in done.err, done
    done = auvsim("run", "nosuché.yaml", "-q", cwd=here, PYTHONIOENCODING="ascii")
    assert done.code == 2 and "nosuch\\xe9.yaml: no such file" in done.err, done


@pytest.mark.parametrize(
    "locale_env",
    [{"LANG": "C"}, pytest.param({"LC_ALL": "C", "LANG": "C"}, marks=pytest.mark.thorough)],
    ids=["LANG=C", "LC_ALL=C"],
)
def test_c_locale_without_pythonioencoding(here, locale_env):
    """The C locale (PYTHONIOENCODING unset): Python's UTF-8 mode, names shown as they are."""
    done = auvsim("run", "s.yaml", "-o", "ré.h5", "-q", cwd=here, **locale_env)
    assert done.code == 0, done
    assert "small  ->  ré.h5" in done.out, done
    run_file_ok(here / "ré.h5")


def test_c_locale_without_utf8_mode(here):
    """``PYTHONUTF8=0 LC_ALL=C``: an ASCII locale whose file names carry undecodable bytes; they are
    shown escaped, and the file has the bytes it was given."""
    done = auvsim("run", "s.yaml", "-o", "ré.h5", "-q", cwd=here, LC_ALL="C", LANG="C", PYTHONUTF8="0")
    assert done.code == 0, done
    assert "small  ->  r\\udcc3\\udca9.h5" in done.out and done.out_b.isascii(), done
    assert b"r\xc3\xa9.h5" in os.listdir(os.fsencode(here))


# -- names longer than the system takes -----------------------------------------------------------------
def too_long(d: Done, name: str) -> None:
    """Exit 2, one line naming ``name`` and saying the name is too long."""
    assert d.code == 2, d
    clean(d)
    assert len(d.err.strip().splitlines()) == 1 and name in d.err and "name too long" in d.err, d


LONG = "a" * 300  # one part beyond any file system's 255 bytes
DEEP = "/".join(["d" * 200] * 21)  # every part fine, the whole beyond PATH_MAX (4096)


@pytest.mark.parametrize("where", ["part", pytest.param("path", marks=pytest.mark.thorough)])
def test_overlong_report_input_and_output(here, cli, where):
    """Each command given a name beyond the limit: exit 2 in one line. The first as a process, the
    others in this process (:func:`in_process`: the same code path to the same exit code)."""
    name = LONG if where == "part" else DEEP + "/x"
    too_long(auvsim("report", f"{name}.h5", cwd=here), f"{name}.h5")
    too_long(in_process(cli, here, "report", "r.h5", "-o", name), name)
    too_long(in_process(cli, here, "report", "r.h5", "-o", f"x/{name}/y", "--format", "md"), name)
    too_long(in_process(cli, here, "run", f"{name}.yaml", "-q"), f"{name}.yaml")
    too_long(in_process(cli, here, "sweep", f"{name}.yaml", "--offsets", "0:1:1", "-q"), f"{name}.yaml")
    for args in (
        ("run", "s.yaml", "-o", f"{name}.h5", "-q"),
        ("sweep", "s.yaml", "--offsets", "0:1:1", "-o", f"{name}.h5", "-q"),
    ):
        d = in_process(cli, here, *args)
        assert d.code == 2 and "too long" in d.err and f"{name}.h5" in d.err, d
        clean(d)
    assert sorted(p.name for p in here.iterdir()) == ["r.h5", "s.yaml", "w.h5"]


def test_report_folder_that_fits_only_without_the_temporary_name(here):
    """-o of 250 bytes: a valid folder name, but not with the report's temporary ``.NAME.tmp-PID``:
    refused before anything is read, saying why."""
    d = auvsim("report", "r.h5", "-o", "b" * 250, cwd=here)
    too_long(d, "b" * 250)
    assert "temporary name" in d.err, d


@pytest.mark.parametrize(
    "stem", [pytest.param("c" * 250, id="ascii", marks=pytest.mark.thorough), pytest.param("é" * 125, id="two-byte")]
)
def test_report_folder_named_after_a_long_input(here, stem):
    """The default folder ``<input>-report`` of a 253-byte input is beyond 255: exit 2, the hint to
    give -o; with -o the same input reports, and its figures' names (from the input's name) fit."""
    name = stem + ".h5"
    shutil.copy(here / "r.h5", here / name)
    d = auvsim("report", name, cwd=here)
    too_long(d, f"{stem}-report")
    assert "give another with -o" in d.err, d
    d = auvsim("report", name, "w.h5", "-o", "rep", "--format", "md", cwd=here)
    assert d.code == 0, d
    names = [p.name for p in (here / "rep").iterdir()]
    assert len(names) >= 6 and all(len(os.fsencode(n)) <= 255 for n in names), names


def test_overlong_name_for_validate(here):
    d = auvsim("validate", f"{LONG}.yaml", cwd=here)
    assert d.code == 2 and f"{LONG}.yaml" in d.err and "too long" in d.err, d


# -- sweep files whose stored axes auvsim cannot have written --------------------------------------
CRAFTED = {
    "a list and a mapping": {"axes": {"initial.offset_m": [[1, 2]], "controller.model": [{"a": 1}]}, "seeds": 1},
    "an axis that is a mapping": {"axes": {"initial.offset_m": {"a": 1}}, "seeds": 1},
    "an axis that is text": {"axes": {"initial.offset_m": "abc"}, "seeds": 1},
    "an axis that is a number": {"axes": {"initial.offset_m": 5}, "seeds": 1},
    "an axis without values": {"axes": {"initial.offset_m": []}, "seeds": 1},
    "axes that are a list": {"axes": [1, 2], "seeds": 1},
    "axes that are null": {"axes": None, "seeds": 1},
    "no axes key": {"seeds": 1},
    "no seeds key": {"axes": {"initial.offset_m": [0.0, 1.0, 2.0]}},
    "seeds as text": {"axes": {"initial.offset_m": [0.0, 1.0, 2.0]}, "seeds": "1"},
    "seeds as a boolean": {"axes": {"initial.offset_m": [0.0, 1.0, 2.0]}, "seeds": True},
    "zero seeds": {"axes": {"initial.offset_m": [0.0, 1.0, 2.0]}, "seeds": 0},
    "a spec that is a list": [1, 2],
    "repeated values": {"axes": {"initial.offset_m": [0.0, 0.0, 1.0]}, "seeds": 1},
    "offsets as text": {"axes": {"initial.offset_m": ["a", "b", "c"]}, "seeds": 1},
    "an empty key part": {"axes": {"initial..offset_m": [0.0, 1.0, 2.0]}, "seeds": 1},
    "an axis the table lacks": {"axes": {"foo.bar": [1, 2, 3]}, "seeds": 1},
    "fewer values than the grid": {"axes": {"initial.offset_m": [0.0, 1.0]}, "seeds": 1},
    "no axes at all": {"axes": {}, "seeds": 1},
}
RAW = {"not JSON": "{", "NaN": '{"axes": {"initial.offset_m": [NaN, 1.0, 2.0]}, "seeds": 1}'}


def crafted(here: Path, spec=None, raw: str | None = None, drop: str | None = None, **attrs) -> Path:
    p = here / "crafted.h5"
    shutil.copy(here / "w.h5", p)
    with h5py.File(p, "a") as f:
        if drop:
            del f.attrs[drop]
        elif raw is not None:
            f.attrs["sweep_spec"] = raw
        elif spec is not None:
            f.attrs["sweep_spec"] = json.dumps(spec)
        for k, v in attrs.items():
            f.attrs[k] = v
    return p


def damaged(d: Done, attr: str) -> None:
    assert d.code == 2, d
    clean(d)
    lines = d.err.strip().splitlines()
    assert len(lines) == 1 and f"crafted.h5: damaged sweep file: attribute {attr}: " in lines[0], d
    assert "PARTIAL" not in d.out and "0 of 0" not in d.out, d


def in_process(cli, here: Path, *args) -> Done:
    """The command in this process (Typer's runner: the same code path to the same exit code), for
    the many variants of one edge whose process is not the point; a few run as processes too."""
    cwd = os.getcwd()
    os.chdir(here)
    try:
        res = cli(*args)
    finally:
        os.chdir(cwd)
    err = res.stderr
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        err += f"Traceback: {res.exception!r}"
    return Done(subprocess.CompletedProcess(args, res.exit_code, res.stdout.encode(), err.encode()))


AS_PROCESS = {"a list and a mapping", "an axis without values", "no axes at all", "NaN"}


@pytest.mark.parametrize("what", [*CRAFTED, *RAW, "missing"])
def test_crafted_sweep_spec_is_a_damaged_file(here, cli, what):
    p = crafted(here, CRAFTED.get(what), RAW.get(what), drop="sweep_spec" if what == "missing" else None)
    attr = "n_grid_cases" if what in ("fewer values than the grid", "no axes at all") else "sweep_spec"
    args = ("report", p.name, "-o", "rep")
    damaged(auvsim(*args, cwd=here) if what in AS_PROCESS else in_process(cli, here, *args), attr)
    assert not (here / "rep").exists()


def test_the_issue_s_zero_of_zero_sweep(here):
    """Exactly the issue's file: axes holding a list and a mapping, an empty table, no grid case,
    incomplete: it was exit 0 "PARTIAL sweep: 0 of 0 grid cases"."""
    p = crafted(here, {"axes": {"a.b": [[1]], "c.d": [{"x": 1}]}, "seeds": 1}, n_grid_cases=0, complete=False)
    with h5py.File(p, "a") as f:
        f["cases"].resize((0,))
    damaged(auvsim("report", p.name, "-o", "rep", cwd=here), "sweep_spec")


@pytest.mark.parametrize("value", ["three", 2.5, True, None])
def test_crafted_grid_count_is_a_damaged_file(here, cli, value):
    p = crafted(here, drop="n_grid_cases") if value is None else crafted(here, n_grid_cases=value)
    damaged(in_process(cli, here, "report", p.name, "-o", "rep"), "n_grid_cases")


def test_an_untouched_copy_reports(here):
    """The checks pass a real sweep file (with its spec stored again exactly as JSON): exit 0."""
    with h5py.File(here / "w.h5", "r") as f:
        spec = json.loads(f.attrs["sweep_spec"])
    p = crafted(here, spec)
    d = auvsim("report", p.name, "-o", "rep", cwd=here)
    assert d.code == 0 and "report: rep/report.html" in d.out, d


# -- a signal to a command that defers none -----------------------------------------------------------
_HOLD_LISTING = """
import sys, time
from pathlib import Path
import auvsim.app.builtin as builtin
import auvsim.app.cli as cli
real = builtin.builtin_scenarios
def held():
    Path("listing").touch()
    while not cli._EARLY:
        time.sleep(0.01)
    return real()
builtin.builtin_scenarios = held
sys.argv = ["auvsim", "scenarios"]
cli.main()
"""


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM", "SIGHUP"])
def test_signal_during_a_listing(here, wait_until, sig):
    """``auvsim scenarios`` has no safe point to stop at: the signal is kept, the listing (a fraction
    of a second) ends, and the command exits 128 + n saying so. Before: SIGINT was click's
    "Aborted!" (exit 1), SIGTERM and SIGHUP killed it (the listing cut anywhere)."""
    import signal

    proc = subprocess.Popen(
        [sys.executable, "-c", _HOLD_LISTING],
        cwd=here,
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        wait_until((here / "listing").exists, proc, "the listing began")
        os.kill(proc.pid, getattr(signal, sig))
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.returncode is None:
            proc.kill()
            proc.communicate()
    num = int(getattr(signal, sig))
    assert proc.returncode == 128 + num, (proc.returncode, err)
    assert b"paper/fig6_ltv_sdw_50m: " in out
    said = "interrupted" + ("" if sig == "SIGINT" else f" by {sig}") + ": the command had completed"
    assert err.decode().strip() == said, err
