"""Issue 34's first table: every helper of a sweep stopped (SIGSTOP), then SIGTERM to the sweep.

    python benchmarks/stop_phases.py [--at 0.5,1,1.5,2,3,4,8] [--repeat 1] [--tree DIR] [--duration 250]

For each time T: ``auvsim sweep`` of the fig4 scenario made 250 s long (``--duration``: shorter
cases have finished by the later times, so the journal has cases to keep) over
``--offsets -40:200:1 --workers 2`` in its own session (process group), every process of that
group but the sweep itself given SIGSTOP T seconds after the start, then SIGTERM to the sweep.
Prints, per try: the exit code (or "alive" if the sweep had not ended 10 s after the SIGTERM),
the seconds from the SIGTERM to its end, the processes of its group left behind 5 s after its end
(pid, state, command), and the cases its output holds. Everything left is then SIGKILLed.
``--tree DIR`` runs the auvsim of another source tree (PYTHONPATH=DIR), e.g. a `git archive` of
an older commit.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios/paper/fig4_ltv_const_20m.yaml"


def group_of(pgid: int) -> list[tuple[int, str, str]]:
    """(pid, state, command) of every process of the process group ``pgid`` (zombies included;
    tests/test_stops.py uses it too)."""
    out = []
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            stat = (p / "stat").read_text()
            fields = stat[stat.rfind(")") + 2 :].split()
            if int(fields[2]) != pgid:
                continue
            cmd = (p / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
        except (OSError, ValueError, IndexError):
            continue
        out.append((int(p.name), fields[0], cmd[:120]))
    return out


def cases_in(out: Path) -> str:
    import h5py

    try:
        with h5py.File(out, "r") as f:
            n = f["cases"].shape[0]
            complete = bool(f.attrs["complete"])
    except (OSError, KeyError) as exc:
        return f"unreadable ({type(exc).__name__})"
    journal = out.with_name(out.name + ".journal")
    return f"{n} cases, complete={complete}, journal {'kept' if journal.exists() else 'absent'}"


def one(at: float, tree: Path, tmp: Path, duration: float = 250.0) -> dict:
    data = yaml.safe_load(SCENARIO.read_text())
    data["duration_s"] = duration
    sp = tmp / "fig4_250.yaml"
    sp.write_text(yaml.safe_dump(data))
    out = tmp / f"stop-{at}.h5"
    env = dict(os.environ, PYTHONPATH=str(tree))
    env.pop("AUVSIM_LIFELINE_PARENT", None)
    errf = open(tmp / f"stop-{at}.err", "w+b")  # a file: a helper left behind would hold a pipe open  # noqa: SIM115 (the child's stderr: it outlives this function, closed by the caller)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "auvsim",
            "sweep",
            str(sp),
            "--offsets",
            "-40:200:1",
            "--workers",
            "2",
            "-o",
            str(out),
            "-q",
        ],
        cwd=tmp,
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=errf,
        start_new_session=True,
    )
    time.sleep(at)
    stopped = [pid for pid, _s, _c in group_of(proc.pid) if pid != proc.pid]
    for pid in stopped:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGSTOP)
    t0 = time.monotonic()
    os.kill(proc.pid, signal.SIGTERM)
    try:
        rc = proc.wait(10.0)
        took = time.monotonic() - t0
    except subprocess.TimeoutExpired:
        rc, took = "alive", None
    # what is left once the end has had 5 s to settle (an orphan's zombie is reaped by init meanwhile)
    settle = time.monotonic() + 5.0
    while True:
        left = [g for g in group_of(proc.pid) if g[0] != proc.pid or rc == "alive"]
        if not left or time.monotonic() > settle:
            break
        time.sleep(0.1)
    errf.seek(0)
    err = errf.read().decode(errors="replace").strip().splitlines()[-1:] if rc != "alive" else []
    errf.close()
    for pid, _s, _c in group_of(proc.pid):
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    proc.wait()
    return {"at": at, "stopped": len(stopped), "rc": rc, "took": took, "left": left, "err": err, "cases": cases_in(out)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--at", default="0.5,1,1.5,2,3,4,8")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--tree", type=Path, default=ROOT)
    ap.add_argument("--duration", type=float, default=250.0)
    args = ap.parse_args()
    print(
        f"tree {args.tree}; cases of {args.duration:g} s; python {sys.version.split()[0]}; "
        f"{os.cpu_count()} cores; load {os.getloadavg()[0]:.2f}"
    )
    with tempfile.TemporaryDirectory() as d:
        for _ in range(args.repeat):
            for at in [float(x) for x in args.at.split(",")]:
                r = one(at, args.tree, Path(d), args.duration)
                took = f"{r['took']:.1f} s" if r["took"] is not None else "-"
                print(
                    f"{r['at']:>4} s: {r['stopped']} stopped; exit {r['rc']} after {took}; "
                    f"{len(r['left'])} left; {r['cases']}; {' '.join(r['err'])}"
                )
                for pid, state, cmd in r["left"]:
                    print(f"        left: {pid} {state} {cmd}")
                sys.stdout.flush()


if __name__ == "__main__":
    main()
