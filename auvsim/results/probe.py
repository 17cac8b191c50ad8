"""Reading an untrusted HDF5 file in a child process first (:func:`probe_hdf5`), with bounds.

Damaged metadata can crash or hang the HDF5 library itself, which no exception handler in the
reading process would survive, so the report first reads in a child process what it will
read, and only then opens the file itself. The probe's work is bounded for any file:

* a sweep file that is summary-only, or has more than :data:`DEEP_CASES` case groups, is
  read by the report from its ``cases`` table alone: the probe checks the root's attributes
  and links, the table and the ``cases_data`` group, and none of the per-case groups
  (mode ``"table"``);
* of any other sweep file the report reads, besides, each case group's
  ``solver/solve_time_s`` (at most :data:`MAX_DATASET_BYTES` in all) and ``summary``: the
  probe checks those paths link by link and reads them (mode ``"cases"``);
* any other file (a run) is visited whole (mode ``"full"``), but at most
  :data:`MAX_OBJECTS` links; a file with more is refused;
* no dataset or attribute larger than :data:`MAX_DATASET_BYTES` is read: its size is checked
  from its shape before reading, and the file is refused naming it;
* an external link (to another file) anywhere the probe looks is refused, never followed;
* the probe's time is bounded by CPU time (:data:`PROBE_CPU_S`, its ``RLIMIT_CPU``: a read
  that spins is ended by SIGXCPU), not by the wall clock, so that a loaded machine does not
  make a good file look damaged; a wall guard (:data:`PROBE_WALL_S`) ends one that sleeps.
"""

from __future__ import annotations

from pathlib import Path

MAX_OBJECTS = 10_000  # links visited in a whole-file probe (a run file has about 30)
MAX_DATASET_BYTES = 256 * 2**20  # one dataset or attribute, read whole (the cases table of 200,000 rows: 170 MB)
DEEP_CASES = 1_000  # case groups a sweep may have for the report to read them (per-step solve times)

EXIT_EXTERNAL, EXIT_TOO_LARGE = 3, 4
PROBE_CPU_S = 60  # CPU seconds of the probe (a run file: about 0.2 s; the largest sweep table: a few)
PROBE_WALL_S = 600.0  # wall seconds after which a probe that does not use its CPU is ended

_PROBE = r"""
import resource, sys
cpu_s = int(sys.argv[5])
resource.setrlimit(resource.RLIMIT_CPU, (cpu_s, cpu_s + 5))
import h5py
path, max_objects, max_bytes, deep_cases = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
EXT = h5py.h5l.TYPE_EXTERNAL

def stop(code, msg):
    sys.stdout.write(msg)
    sys.stdout.flush()
    sys.exit(code)

def attrs(obj, where):
    for name in obj.attrs:
        n = obj.attrs.get_id(name).get_storage_size()
        if n > max_bytes:
            stop(4, f"attribute {name} of {where} ({n} bytes; at most {max_bytes})")
        obj.attrs[name]

def dataset(obj, name):
    shape = obj.shape or ()
    n = obj.dtype.itemsize
    for s in shape:
        n *= s
    if n > max_bytes:
        stop(4, f"dataset {name} of shape {shape} ({n} bytes; at most {max_bytes})")
    obj[()]
    return n

def visit(name, obj):
    attrs(obj, name)
    if isinstance(obj, h5py.Dataset):
        dataset(obj, name)

with h5py.File(path, "r") as f:
    attrs(f, "the file")
    kind = f.attrs.get("kind")
    kind = kind.decode("utf-8", "replace") if isinstance(kind, bytes) else kind
    top = []
    def add(name, info):
        top.append((name, info.type))
        return True if len(top) > max_objects else None
    f.id.links.iterate(add, info=True)
    if len(top) > max_objects:
        stop(4, f"more than {max_objects} objects at its root")
    ext = [n for n, t in top if t == EXT]
    if ext:
        stop(3, ext[0].decode("utf-8", "replace"))
    names = {n for n, _ in top}
    cd = f["cases_data"] if b"cases_data" in names else None
    if kind == "sweep" and b"cases" in names and isinstance(cd, h5py.Group):
        cases = f["cases"]
        attrs(cases, "cases")
        attrs(cd, "cases_data")
        if isinstance(cases, h5py.Dataset):
            dataset(cases, "cases")
        if bool(f.attrs.get("summary_only", False)) or cd.id.get_num_objs() > deep_cases:
            stop(0, "table")
        # the report reads of each case group its per-step solve times and its summary only
        def step(g, parts, where):
            for part in parts:
                b = part.encode()
                if not isinstance(g, h5py.Group) or not g.id.links.exists(b):  # H5Lexists: follows nothing
                    return None
                where += "/" + part
                if g.id.links.get_info(b).type == EXT:
                    stop(3, where)
                g = g[part]
            return g
        total = 0
        for key in cd:
            g = step(cd, [key], "cases_data")
            st = step(g, ["solver", "solve_time_s"], "cases_data/" + key)
            if isinstance(st, h5py.Dataset):
                attrs(st, st.name)
                total += dataset(st, st.name)
                if total > max_bytes:
                    stop(4, f"per-step solve times of more than {max_bytes} bytes in all (at {st.name})")
            sm = step(g, ["summary"], "cases_data/" + key)
            if isinstance(sm, h5py.Group):
                attrs(sm, sm.name)
        stop(0, "cases")
    count = [0]
    def check(name, info):
        count[0] += 1
        if count[0] > max_objects:
            return "many"
        if info.type == EXT:
            return name
    found = f.id.links.visit(check, info=True)
    if found == "many":
        stop(4, f"more than {max_objects} objects")
    if found is not None:
        stop(3, found.decode("utf-8", "replace"))
    f.visititems(visit)
    stop(0, "full")
"""


def probe_hdf5(path: Path, cpu_s: int = PROBE_CPU_S) -> str:
    """Read, in a child process, what the report will read of the untrusted HDF5 file ``path``
    (see the module's notes for the bounds). Returns the mode: ``"table"`` (a sweep read from
    its ``cases`` table alone: no per-case group may be opened) or ``"full"``. Raises
    ResultsError when the child dies or does not finish, on an external link, or when an
    object is beyond a bound. Mode ``"cases"``: a sweep whose case groups the report may open
    for their solve times and summaries only. A signal the command deferred
    (:mod:`auvsim.core.interrupt`) ends the probe within 0.05 s: the child is killed and
    ``KeyboardInterrupt`` raised (also when the child itself was ended by it: Ctrl-C reaches the
    whole process group)."""
    import signal
    import subprocess
    import sys
    import time

    from ..core import interrupt
    from ..core.errors import ResultsError
    from ..core.textsafe import printable

    endless = ResultsError(f"{path}: reading it does not finish (damaged HDF5 metadata)")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            _PROBE,
            str(path),
            str(MAX_OBJECTS),
            str(MAX_DATASET_BYTES),
            str(DEEP_CASES),
            str(int(cpu_s)),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
    )
    end = time.monotonic() + PROBE_WALL_S
    try:  # a signal deferred by the command (interrupt.check) ends the probe at once, not when the child is done
        while True:
            try:
                out, _ = proc.communicate(timeout=0.05)
                break
            except subprocess.TimeoutExpired:
                if interrupt.requested():
                    raise KeyboardInterrupt from None
                if time.monotonic() > end:
                    raise endless from None
    finally:
        if proc.returncode is None:
            proc.kill()
            proc.communicate()
    res = subprocess.CompletedProcess(proc.args, proc.returncode, out)
    if res.returncode < 0 and interrupt.requested():  # the child ended by the signal too (Ctrl-C reaches its group)
        raise KeyboardInterrupt
    if res.returncode == -signal.SIGXCPU:
        raise endless
    said = printable(res.stdout.decode("utf-8", "replace"), newlines=False)[:300]
    if res.returncode == EXIT_EXTERNAL:
        raise ResultsError(f"{path}: holds an external link to another file ({said}); auvsim does not follow them")
    if res.returncode == EXIT_TOO_LARGE:
        raise ResultsError(f"{path}: too large to report: {said}")
    if res.returncode < 0:
        raise ResultsError(f"{path}: the HDF5 library crashed reading it (damaged file, signal {-res.returncode})")
    return said if res.returncode == 0 and said in ("table", "cases") else "full"
