"""The cost of one control step against the PIQP solve of the same step, for every vehicle model.

    python benchmarks/step.py [--models remus100,dsrv,user] [--reps 3] [--baseline main]
    python benchmarks/step.py --phases [--duration-s 250] [--horizons 20,30,60]

**Models table** (the default). For each vehicle model (a registered name, ``user`` for the
recipe's model of docs/vehicles.md, ``examples/glider``, or ``FILE.py`` for a model in a file of
one's own), the LTV step (state-dependent weight) and the LTI step (constant weight), N = 30, from
the paper's offsets (LTV 50 m, LTI 20 m), with each QP backend (PIQP, and DAQP where installed):
the median whole step (the run's own ``step_time_s``, as ``auvsim run`` records it: no phase
clock inside the step) and the median solve over a 250 s run, after a warm-up run. Every
configuration runs ``--reps`` times, the models and configurations interleaved (one worker
process per repetition and tree, all configurations in turn), so a busy spell of the machine
falls on all of them; the table gives each figure's median over the repetitions and its range.
``--baseline REF`` measures the same configurations of the default vehicle on the git revision
REF (a temporary worktree) in the same run, interleaved, and prints the whole step's ratio.
Ratios printed: step / own PIQP solve, step minus solve (and the DSRV's and the user's against
remus100's), and with DAQP, the step against PIQP's solve of the same model.

**Phases table** (``--phases``). Per-phase cost: for LTI and LTV, constant and state-dependent
weight, and each horizon, one closed-loop run of the paper's set-up (LTV from 50 m, LTI from 20 m: the
largest paper offset each converges from, so the rudder bound is active for a
good share of the steps) with the real loop (auvsim.loop.simulate.simulate) recording
the wall time of each phase. Prints medians and p95 in microseconds and the
ratio (whole step / PIQP solve), both medians of the same run. The first run
of each configuration is a warm-up (numba compilation, caches) and is discarded.

With the fused step (auvsim.loop.control_step) the estimator, the linearisation and the QP build are one
compiled call, shown as "before_qp" ("estimator" and "linearise" print as -); "update+plan"
is then the QP solver call minus its solve, and "recording" the compiled call after the QP
(plan, slacks, the trajectory's row).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_lines  # noqa: E402

from auvsim.loop.simulate import PHASES, simulate  # noqa: E402
from auvsim.loop.system import build  # noqa: E402
from auvsim.scenario import scenario_from_dict  # noqa: E402


def scenario(model, mode, N, duration, qp_solver="piqp"):
    return scenario_from_dict(
        {
            "name": f"bench-{model}-{mode}-{N}",
            "seed": 5,
            "duration_s": duration,
            "dt_s": 0.2,
            "initial": {"offset_m": 50.0 if model == "ltv" else 20.0},
            "controller": {
                "model": model,
                "horizon_steps": N,
                "beta_max_rad": 0.5,
                "qp_solver": qp_solver,
                "weights": {"mode": mode, "Pc": 150, "Rc": 10, "a": 0.2, "b": 5},
            },
        },
        "benchmark",
    )


def measure(model, mode, N, duration, qp_solver="piqp"):
    sc = scenario(model, mode, N, duration, qp_solver)
    simulate(build(sc))  # warm-up
    ph = np.full((sc.n_steps, len(PHASES)), np.nan)
    tr = simulate(build(sc), phases=ph)
    n = tr.n
    return ph[:n], tr.solve_time_s[:n], tr.end_reason


ROOT = Path(__file__).resolve().parent.parent
USER_FILES = (
    ROOT / "examples" / "glider" / "auvsim_glider" / "glider.py",
    ROOT / "tests" / "plugin_dist" / "auvsim_toys" / "vehicle.py",
)
CONFIGS = (("ltv", "state_dependent", 50.0), ("lti", "constant", 20.0))


def model_scenario(vehicle, model, mode, offset, duration, qp_solver):
    """The benchmark's closed loop for a vehicle model: the paper's floor, altimeter, EKF and
    weights, the model's own input bound, N = 30."""
    return scenario_from_dict(
        {
            "name": f"bench-{vehicle}-{model}-{mode}",
            "seed": 5,
            "duration_s": duration,
            "dt_s": 0.2,
            "vehicle": {"model": vehicle},
            "initial": {"offset_m": offset},
            "controller": {
                "model": model,
                "horizon_steps": 30,
                "qp_solver": qp_solver,
                "weights": {"mode": mode, "Pc": 150, "Rc": 10, "a": 0.2, "b": 5},
            },
        },
        "benchmark",
    )


_LOADED_FILES: dict = {}


def load_model_file(path: Path) -> list[str]:
    """Import a user's model file (as the recipe's entry point would) once and return the names of
    the vehicle models it registers (its ``register`` calls, or the VehicleModel objects it holds)."""
    from auvsim.vehicle import VEHICLES, VehicleModel, register

    if str(path) in _LOADED_FILES:
        return _LOADED_FILES[str(path)]
    before = set(VEHICLES)
    spec = importlib.util.spec_from_file_location(f"bench_user_{path.stem}", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    new = [n for n in VEHICLES if n not in before]
    if not new:
        for v in vars(mod).values():
            if isinstance(v, VehicleModel) and v.name not in VEHICLES:
                register(v)
                new.append(v.name)
    if not new:
        raise SystemExit(f"{path}: registers no vehicle model")
    _LOADED_FILES[str(path)] = new
    return new


def worker(spec: dict) -> None:
    """One repetition of the models table in this process: every configuration in turn (a
    warm-up run each first), one JSON line per configuration on stdout."""
    import auvsim
    from auvsim.loop.simulate import simulate as sim
    from auvsim.loop.system import build as bld

    print(json.dumps({"auvsim_file": auvsim.__file__}), flush=True)
    for item in spec["configs"]:
        if item.get("file"):
            load_model_file(Path(item["file"]))
        sc = model_scenario(item["vehicle"], item["model"], item["mode"], item["offset"], spec["duration"], item["qp"])
        sim(bld(sc))  # warm-up (numba's cache, PIQP's first factorisation)
        tr = sim(bld(sc))  # no phases: the step as a run times it (its step_time_s), no clock inside it
        n = tr.n
        print(
            json.dumps(
                {
                    **item,
                    "step": float(np.nanmedian(tr.step_time_s[:n])),
                    "solve": float(np.nanmedian(tr.solve_time_s[:n])),
                    "end": tr.end_reason,
                }
            ),
            flush=True,
        )


def resolve_models(names: str) -> list[tuple[str, str | None, str]]:
    """``(vehicle name, model file or None, label)`` for each entry of ``--models``."""
    out = []
    for entry in names.split(","):
        entry = entry.strip()
        if entry in ("user", "examples/glider"):
            path = next((p for p in USER_FILES if p.exists()), None)
            if path is None:
                raise SystemExit("no user model file found (examples/glider)")
        elif entry.endswith(".py"):
            path = Path(entry).resolve()
        else:
            out.append((entry, None, entry))
            continue
        probe = subprocess.run(
            [
                sys.executable,
                "-c",
                "import sys; sys.path.insert(0, sys.argv[1]); "
                "from step import load_model_file; from pathlib import Path; "
                "print(load_model_file(Path(sys.argv[2]))[0])",
                str(Path(__file__).parent),
                str(path),
            ],
            capture_output=True,
            text=True,
            check=True,
        )
        out.append((probe.stdout.strip(), str(path), f"user ({probe.stdout.strip()})"))
    return out


def run_worker(tree: Path, spec: dict) -> list[dict]:
    """A repetition in a fresh process importing auvsim from ``tree``."""
    code = (
        "import json, sys; sys.path.insert(0, sys.argv[1]); sys.path.insert(1, sys.argv[2]); "
        "from step import worker; worker(json.loads(sys.argv[3]))"
    )
    env = {**os.environ, "PYTHONPATH": str(tree) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    done = subprocess.run(
        [sys.executable, "-c", code, str(tree), str(Path(__file__).parent), json.dumps(spec)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tree,
    )
    if done.returncode != 0:
        raise SystemExit(f"benchmark worker in {tree} failed:\n{done.stderr[-3000:]}")
    lines = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
    where = Path(lines[0]["auvsim_file"]).resolve()
    if not where.is_relative_to(tree.resolve()):  # an installed auvsim would shadow the tree measured
        raise SystemExit(f"benchmark worker for {tree} imported auvsim from {where}")
    return lines[1:]


def models_table(args) -> None:
    solvers = [q for q in args.qp_solvers.split(",") if q != "daqp" or importlib.util.find_spec("daqp")]
    models = resolve_models(args.models)
    configs = [
        {"vehicle": v, "file": f, "label": lab, "model": m, "mode": mode, "offset": off, "qp": q}
        for v, f, lab in models
        for m, mode, off in CONFIGS
        for q in solvers
    ]
    trees = [("new", ROOT, configs)]
    tmp = None
    if args.baseline:
        tmp = tempfile.mkdtemp(prefix="auvsim-baseline-")
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", tmp, args.baseline], check=True, capture_output=True
        )
        trees.append(("baseline", Path(tmp), [c for c in configs if c["vehicle"] == "remus100"]))
    rows: dict = {}
    try:
        for rep in range(args.reps):
            for tag, tree, cfgs in trees:
                for r in run_worker(tree, {"configs": cfgs, "duration": args.duration_s}):
                    rows.setdefault((tag, r["label"], r["model"], r["qp"]), []).append(r)
            print(f"repetition {rep + 1} of {args.reps} done", file=sys.stderr, flush=True)
    finally:
        if tmp:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", tmp], check=False)
    med = {
        k: (float(np.median([r["step"] for r in v])), float(np.median([r["solve"] for r in v])))
        for k, v in rows.items()
    }
    rng = {k: (min(r["step"] for r in v), max(r["step"] for r in v)) for k, v in rows.items()}
    print(
        f"{args.reps} repetitions interleaved, 250 s runs of dt 0.2 s, N = 30; us = microseconds, median over the"
        " repetitions of each run's median (step range over the repetitions)"
    )
    print(
        f"{'model':<22}{'config':<6}{'qp':<6}{'step us':>20}{'solve us':>10}{'step/solve':>11}{'minus us':>10}"
        f"{'minus/remus':>12}{'vs PIQP':>9}"
    )
    for (tag, label, model, qp), (step, solve) in med.items():
        if tag != "new":
            continue
        minus = step - solve
        rem = med.get(("new", "remus100", model, qp))
        vs = step / med[("new", label, model, "piqp")][1] if qp != "piqp" else float("nan")
        lo, hi = rng[(tag, label, model, qp)]
        rel = minus / (rem[0] - rem[1]) if rem else float("nan")
        print(
            f"{label:<22}{model:<6}{qp:<6}{f'{step * 1e6:.1f} ({lo * 1e6:.0f}-{hi * 1e6:.0f})':>20}{solve * 1e6:10.1f}"
            f"{step / solve:11.2f}{minus * 1e6:10.1f}{rel:12.2f}{vs:9.2f}"
        )
    for (tag, label, model, qp), (step, _) in med.items():
        if tag == "baseline":
            new = med[("new", label, model, qp)][0]
            print(
                f"remus100 {model} {qp}: whole step {new * 1e6:.1f} us here, {step * 1e6:.1f} us on {args.baseline}"
                f" (this / baseline = {new / step:.3f})"
            )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--phases", action="store_true", help="the per-phase table of the default vehicle")
    ap.add_argument("--models", default="remus100,dsrv,user", help="vehicle models of the models table")
    ap.add_argument("--reps", type=int, default=3, help="repetitions of the models table")
    ap.add_argument("--baseline", default="", help="git revision to compare the default vehicle's step with")
    ap.add_argument("--duration-s", type=float, default=250.0)
    ap.add_argument("--horizons", default="20,30,60")
    ap.add_argument("--qp-solvers", default="piqp,daqp", help="QP backends to measure (daqp: if installed)")
    args = ap.parse_args()
    for line in machine_lines():
        print(line)
    if not args.phases:
        models_table(args)
        return
    cols = ["estimator", "linearise", "qp_build|before_qp", "update+plan", "qp_solve", "recording", "whole_step"]
    print(
        "median / p95 per phase in microseconds; ratio = median whole step / median QP solve of the same run;"
        " vs PIQP = median whole step / median PIQP solve of the PIQP run"
    )
    solvers = [q for q in args.qp_solvers.split(",") if q != "daqp" or importlib.util.find_spec("daqp")]
    piqp_solve = {}
    print(f"{'config':<33}" + "".join(f"{c:>18}" for c in cols) + f"{'ratio':>8}{'vs PIQP':>9}")
    for model in ("lti", "ltv"):
        for mode in ("constant", "state_dependent"):
            for N, qs in ((int(x), q) for x in args.horizons.split(",") for q in solvers):
                ph, solve, end = measure(model, mode, N, args.duration_s, qs)
                piqp_solve.setdefault((model, mode, N), np.nanmedian(solve))
                upd = ph[:, 3] - solve  # mpc.solve() minus the PIQP solve() call
                table = [ph[:, 0], ph[:, 1], ph[:, 2], upd, solve, ph[:, 4], ph[:, 5]]
                cells = "".join(
                    f"{np.nanmedian(a) * 1e6:9.1f}/{np.nanpercentile(a, 95) * 1e6:<8.1f}"
                    if np.isfinite(a).any()
                    else f"{'-':>9} {'':<8}"
                    for a in table
                )
                ratio = np.nanmedian(ph[:, 5]) / np.nanmedian(solve)
                vs = np.nanmedian(ph[:, 5]) / piqp_solve[(model, mode, N)]
                print(
                    f"{model + ' ' + mode + ' N=' + str(N) + ' ' + qs:<33}{cells}{ratio:8.2f}{vs:9.2f}"
                    + ("" if end == "completed" else f"  ({end})")
                )


if __name__ == "__main__":
    main()
