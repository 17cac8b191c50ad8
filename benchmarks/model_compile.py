"""The cost of a vehicle model's generated kernels: first compile, and the load from the cache.

    python benchmarks/model_compile.py [--models remus100,dsrv] [--reps 3]

For each model, in a fresh process with an empty cache (``AUVSIM_CACHE_DIR`` a new temporary
folder): the seconds to generate the module's source (CasADi traces and differentiates the model)
and to compile its four kernels with numba (issue 32: at most 30 s on the 2-core machine); then, in
a second fresh process on the same cache, the seconds to load them (what a second run and every
sweep worker pays). Medians and ranges over ``--reps`` repetitions, each with its own empty cache.
The generic kernels of auvsim (plant, EKF, MPC) are not counted: they are compiled once for every
model (numba's own cache, or the wheel's prebuilt kernels).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_lines  # noqa: E402

PROBE = r"""
import json, sys, time
from auvsim.vehicle import codegen
from auvsim.vehicle.composed import constant_roles
from auvsim.vehicle.models import VEHICLES
from auvsim.core.cachedir import cache_path

model = VEHICLES[sys.argv[1]]
params = model.load("default", None)[0]
roles = constant_roles(model)
_, structure = codegen.parameter_leaves(params)
from auvsim.core.jit import COMPILED
key = codegen._key(model, structure, roles, COMPILED)
path = cache_path("models") / f"{codegen._safe(model.name)}_{key}.py"
cached = path.exists()
t0 = time.perf_counter()
if not cached:
    text = codegen.generate_source(model, params, roles, key, COMPILED)
t1 = time.perf_counter()
mod = codegen.generated_module(model, params, roles)
t2 = time.perf_counter()
# generated_module generates the source again (it was not written) before compiling it
print(json.dumps({"cached": cached, "generate_s": t1 - t0, "compile_s": (t2 - t1) - (t1 - t0),
                  "lines": sum(1 for _ in open(path))}))
"""


def probe(model: str, cache: str) -> dict:
    env = {**os.environ, "AUVSIM_CACHE_DIR": cache}
    env.pop("NUMBA_CACHE_DIR", None)
    done = subprocess.run([sys.executable, "-c", PROBE, model], env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"probe of {model} failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="remus100,dsrv")
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    for line in machine_lines():
        print(line)
    rows = {}
    for _ in range(args.reps):
        for m in args.models.split(","):
            with tempfile.TemporaryDirectory(prefix="auvsim-compile-") as cache:
                first, second = probe(m, cache), probe(m, cache)
            assert not first["cached"] and second["cached"], (first, second)
            rows.setdefault(m, []).append(
                (first["generate_s"], first["compile_s"], second["compile_s"] + second["generate_s"], first["lines"])
            )
    print(f"{'model':<12}{'lines':>7}{'generate s':>20}{'compile s':>20}{'first total s':>20}{'load s':>20}")

    def cell(v):
        return f"{np.median(v):.2f} ({min(v):.2f}-{max(v):.2f})"

    for m, r in rows.items():
        g, c, load, lines = (np.array(col) for col in zip(*r))
        print(f"{m:<12}{int(lines[0]):>7}{cell(g):>20}{cell(c):>20}{cell(g + c):>20}{cell(load):>20}")


if __name__ == "__main__":
    main()
