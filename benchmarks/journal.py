"""The sweep's journal: this tree's (since issue 34, item 4: an SQLite database in WAL mode for the
summary-only cases, one row per case, committed per case; one signed HDF5 file per case with
trajectories) against a prototype of SQLite for both (the trajectories as blobs).

    python benchmarks/journal.py [--cases 10000] [--traj-cases 1000] [--kinds summary,traj]
                                 [--tree PATH] [--no-prototype]

``--tree PATH``: the journal of the auvsim tree at PATH instead (put first on the children's path),
e.g. the signed log of auvsim 0.2 (``git archive 953c53b | tar -x -C /tmp/v953``, ``--tree
/tmp/v953``); ``--no-prototype``: only the tree's journal.

Each side gets the same results: one real case of the fig2 scenario cut to 4 s (run once here),
given a new key each time. Measured, each in a fresh process:

* the tree's, written: ``run_sweep`` with an executor that hands back those results at once (the
  parent's whole write path: the journal, then the output in batches); cases/s from the first
  result to the last. Then the process SIGKILLs itself (the output's marker is left);
* the tree's, resumed: ``run_sweep(resume=True)`` of the same sweep: it sets the unclosed output
  aside and rebuilds it from the journal (no case left to run); the seconds it takes;
* the prototype, written: the same rows (the row's bytes, error and summary as JSON; a case's
  trajectories as a blob of ``np.savez``) inserted into one table and committed one case at a time
  (``journal_mode=WAL``; ``synchronous=NORMAL``, safe against a process's kill as the journal is,
  and ``FULL``, safe against a power cut too); cases/s;
* SQLite, resumed: every row read back and decoded, then written into a new output as a resume
  must (the summary-only rows with the store's own batch writer), the seconds it takes.

Prints each figure and the machine's load.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios/paper/fig2_lti_const_20m.yaml"

_COMMON = r"""
import json, os, signal, sys, time
from pathlib import Path
import numpy as np
import yaml
from auvsim.app.sweep import load_sweep, run_sweep
from auvsim.app.sweep.executors import run_case
from auvsim.app.sweep.spec import case_data, expand

mode, n, summary_only, tmp = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "1", Path(sys.argv[4])
data = yaml.safe_load(open(sys.argv[5]))
data["duration_s"] = 4.0
sp = tmp / "s.yaml"
sp.write_text(yaml.safe_dump(data))
spec = load_sweep(sp, f"0:{n - 1}:1", [], None)
cases = expand(spec)
one = cases[0]
proto = run_case({"key": one.key, "data": case_data(spec, one), "source": spec.source,
                  "base_dir": str(spec.base_dir), "summary_only": summary_only})
assert not proto["error"], proto["error"]
out = tmp / "o.h5"
"""

_TODAY_WRITE = (
    _COMMON
    + r"""
class Instant:
    def run(self, payloads, on_result):
        t0 = time.perf_counter()
        for p in payloads:
            on_result(dict(proto, key=p["key"]))
        dt = time.perf_counter() - t0
        print(json.dumps({"cases": len(payloads), "write_s": dt}), flush=True)
        os.kill(os.getpid(), signal.SIGKILL)  # a kill with every case journaled: the marker is left

run_sweep(spec, out, Instant(), summary_only=summary_only, resume=False, force=True, refine=False, allow_long=True)
"""
)

_TODAY_RESUME = (
    _COMMON
    + r"""
class Nothing:
    def run(self, payloads, on_result):
        assert not payloads, len(payloads)

t0 = time.perf_counter()
state = run_sweep(spec, out, Nothing(), summary_only=summary_only, resume=True, force=False, refine=False,
                  allow_long=True)
dt = time.perf_counter() - t0
assert len(state.rows) == n, len(state.rows)
print(json.dumps({"resume_s": dt, "notes": state.notes[:1]}), flush=True)
"""
)

_SQLITE = (
    _COMMON
    + r"""
import io, sqlite3
import h5py
from auvsim.app.sweep.rows import make_row, row_dtype
from auvsim.app.sweep.sweepfile import _write_cases
from auvsim.results.runfile import write_run_group
sync = sys.argv[6]
dtype = row_dtype(spec, {k: list(v) for k, v in spec.axes.items()})
db = tmp / f"journal-{sync}.sqlite"
con = sqlite3.connect(db, isolation_level=None)
con.execute("PRAGMA journal_mode=WAL")
con.execute(f"PRAGMA synchronous={sync}")
con.execute("CREATE TABLE cases (key TEXT PRIMARY KEY, row BLOB, error TEXT, summary TEXT, trajectory BLOB)")

def traj_blob(tr):
    if tr is None:
        return None
    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(getattr(tr, k)) for k in vars(tr) if isinstance(getattr(tr, k), np.ndarray)})
    return buf.getvalue()

def new_output(path):
    f = h5py.File(path, "w")
    f.create_group("cases_data")
    f.create_dataset("cases", shape=(0,), maxshape=(None,), dtype=dtype, chunks=(1024,))
    return f

def add_traj_case(f, k, row, err, summary, tr, flush=True):
    g = f["cases_data"].create_group(k)
    g.attrs["row"] = np.void(row)
    g.attrs["error"] = err
    write_run_group(g, tr, summary, proto["reference_altitude_m"], proto["beta_max_rad"])
    d = f["cases"]
    m = d.shape[0]
    d.resize((m + 1,))
    d.write_direct(np.frombuffer(row, dtype=dtype), dest_sel=np.s_[m:m + 1])
    if flush:
        f.flush()

# the parent's whole write path, as the tree's: the journal first (one committed row), then the output
# (summary-only rows in batches of 64, one flush each; a case with trajectories written and flushed)
f = new_output(tmp / f"out-{sync}.h5")
pending = []
t0 = time.perf_counter()
for c in cases:
    r = dict(proto, key=c.key)
    row = make_row(dtype, spec, c, r).tobytes()
    text = json.dumps(r["summary"], default=float)
    con.execute("BEGIN")
    con.execute("INSERT INTO cases VALUES (?, ?, ?, ?, ?)", (c.key, row, r["error"], text,
                                                              traj_blob(r.get("trajectory"))))
    con.execute("COMMIT")
    if summary_only:
        pending.append((c.key, row, r["error"], json.loads(text)))
        if len(pending) >= 64:
            _write_cases(f, pending, dtype)
            f.flush()
            pending.clear()
    else:
        add_traj_case(f, c.key, row, r["error"], r["summary"], r["trajectory"])
if pending:
    _write_cases(f, pending, dtype)
f.close()
write_s = time.perf_counter() - t0
con.close()

t0 = time.perf_counter()
con = sqlite3.connect(db)
got = con.execute("SELECT key, row, error, summary, trajectory FROM cases").fetchall()
f = new_output(tmp / f"rebuilt-{sync}.h5")
if summary_only:
    pending = [(k, row, err, json.loads(s)) for k, row, err, s, _t in got]
    for i in range(0, len(pending), 64):
        _write_cases(f, pending[i:i + 64], dtype)
else:  # one flush at the end, as the tree's resume does its copies (the output is trusted only once closed)
    for k, row, err, s, t in got:
        arrays = dict(np.load(io.BytesIO(t)))  # decoded as a resume must (written below from the prototype)
        add_traj_case(f, k, row, err, json.loads(s), proto["trajectory"], flush=False)
f.close()
resume_s = time.perf_counter() - t0
print(json.dumps({"write_s": write_s, "resume_s": resume_s, "cases": len(got),
                  "db_bytes": db.stat().st_size + sum(p.stat().st_size for p in tmp.glob(db.name + "-*"))}))
"""
)


def run(code: str, *args, tree: str | None = None) -> dict:
    env = dict(os.environ)
    if tree:
        env["PYTHONPATH"] = tree + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    res = subprocess.run(  # in the tree's folder: ``python -c`` imports from there first
        [sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True, env=env, cwd=tree or ROOT
    )
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("{")]
    if not lines:
        raise SystemExit(f"failed ({res.returncode}): {res.stderr[-3000:]}")
    return json.loads(lines[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, default=10000)
    ap.add_argument("--traj-cases", type=int, default=1000)
    ap.add_argument("--kinds", default="summary,traj", help="which halves to run: summary (summary-only), traj")
    ap.add_argument("--tree", default=None, help="measure the journal of the auvsim tree at this path")
    ap.add_argument("--no-prototype", action="store_true", help="only the tree's journal, not the SQLite prototype")
    args = ap.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from _machine import machine_lines

    for line in machine_lines():
        print(line)
    print(f"load {os.getloadavg()[0]:.2f}")
    kinds = args.kinds.split(",")
    for summary_only, n in ((True, args.cases), (False, args.traj_cases)):
        if ("summary" if summary_only else "traj") not in kinds:
            continue
        kind = "summary-only" if summary_only else "with trajectories"
        with tempfile.TemporaryDirectory() as d:
            w = run(_TODAY_WRITE, "today", n, int(summary_only), d, SCENARIO, tree=args.tree)
            # the journal as the kill left it (the resume folds it into the output and removes it)
            jbytes = sum(p.stat().st_size for p in Path(d, "o.h5.journal").rglob("*") if p.is_file())
            r = run(_TODAY_RESUME, "today", n, int(summary_only), d, SCENARIO, tree=args.tree)
            print(
                f"{n} cases {kind}, the journal of {args.tree or 'this tree'}: {n / w['write_s']:.0f} cases/s written "
                f"(parent's whole write path); resume {r['resume_s']:.2f} s; journal {jbytes / 1e6:.1f} MB",
                flush=True,
            )
        for sync in () if args.no_prototype else ("NORMAL", "FULL"):
            with tempfile.TemporaryDirectory() as d:
                s = run(_SQLITE, "sqlite", n, int(summary_only), d, SCENARIO, sync)
            print(
                f"{n} cases {kind}, SQLite WAL synchronous={sync}: {n / s['write_s']:.0f} cases/s written "
                f"(the same write path); resume {s['resume_s']:.2f} s; database {s['db_bytes'] / 1e6:.1f} MB",
                flush=True,
            )
    print(f"load {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
