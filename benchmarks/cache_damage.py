"""Issue 34's done-when for the compile cache: 64 random bytes at a random place of every cache file,
in 20 draws, and each run exits 0 with the golden numbers.

    python benchmarks/cache_damage.py [--draws 20] [--seed 0] [--bytes 64] [--scenario fig6_ltv_sdw_50m]
                                      [--duration S] [--prebuilt DIR] [--from-cache DIR]

A cache of every kernel the run loads is made once: a cold ``auvsim run`` of the scenario into a
fresh ``AUVSIM_CACHE_DIR`` (``--from-cache DIR`` copies a warm one instead, which saves that compile;
its files of other scenarios' kernels are damaged too). The prebuilt kernels a wheel ships take part
as well: ``--prebuilt DIR`` (default: the installed package's ``_kernel_cache`` where it is current,
e.g. an installed wheel's; none for a source tree) is copied and given through
``AUVSIM_PREBUILT_DIR``. For each draw (its own seed): a copy of both in which every cache file
(``.nbi``, ``.nbc`` and the generated vehicle modules, each file that carries a ``.sha256`` digest)
has ``--bytes`` bytes at a random place overwritten with random bytes that differ from them, then
``auvsim run`` on that copy. Each draw recompiles every kernel the run loads, so a draw costs a cold
compile (minutes on 2 busy cores).

Prints, per draw: the exit code, the files damaged, the warning lines the run printed (each must name
one damaged file), whether stderr holds a traceback or an LLVM error, and whether the numbers are the
golden ones. Golden: for a full-length paper scenario, the recording of this numerics platform in
tests/data/golden_platforms.json (or 0.1.0's golden.json), compared as tests/test_golden.py compares;
for a shortened one (``--duration``), the numbers of the run on the undamaged cache. The last line
counts the draws that held; the exit code is 0 when all held. tests/test_cache_files.py runs this on
its small scenario in the thorough profile.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper"
WARNING = "compiled-kernel cache"


def cache_files(*roots: Path) -> list[Path]:
    """Every file under ``roots`` that carries a digest beside it (``NAME.sha256``): numba's index
    and data files and the generated vehicle modules; the digests themselves are not counted."""
    found = []
    for root in roots:
        if root is not None and root.is_dir():
            found += [p for p in sorted(root.rglob("*")) if p.is_file() and Path(f"{p}.sha256").is_file()]
    return found


def overwrite_random(path: Path, rng: np.random.Generator, nbytes: int = 64) -> tuple[int, int]:
    """``nbytes`` bytes of ``path`` at a random place (the whole file if it is shorter) overwritten
    with random bytes, each one differing from the byte it replaces; returns (offset, count)."""
    data = bytearray(path.read_bytes())
    n = min(nbytes, len(data))
    start = int(rng.integers(0, len(data) - n + 1))
    noise = rng.integers(0, 256, n, dtype=np.uint8)
    for i in range(n):
        b = int(noise[i])
        data[start + i] = b if b != data[start + i] else data[start + i] ^ 0xFF
    path.write_bytes(bytes(data))
    return start, n


def run_env(cache: Path, prebuilt: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "AUVSIM_NUMBA", "NUMBA_DISABLE_JIT")}
    env.update(AUVSIM_CACHE_DIR=str(cache), AUVSIM_PREBUILT_DIR=str(prebuilt))
    return env


def auvsim_run(scenario: Path, out: Path, cache: Path, prebuilt: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "auvsim", "run", str(scenario), "-o", str(out), "--force", "-q"],
        capture_output=True,
        text=True,
        env=run_env(cache, prebuilt),
        cwd=out.parent,
        stdin=subprocess.DEVNULL,
    )


def one_draw(
    seed: int, scenario: Path, cache: Path, prebuilt: Path, work: Path, nbytes: int = 64
) -> tuple[subprocess.CompletedProcess, dict, Path]:
    """A copy of ``cache`` and ``prebuilt`` under ``work``, every cache file of both damaged (seed
    ``seed``), and a run on it: (the run, {damaged file: (offset, count)}, its results file)."""
    mine, shipped = work / "cache", work / "prebuilt"
    shutil.copytree(cache, mine)
    shutil.copytree(prebuilt, shipped)
    rng = np.random.default_rng(seed)
    damaged = {f: overwrite_random(f, rng, nbytes) for f in cache_files(mine, shipped)}
    out = work / "run.h5"
    return auvsim_run(scenario, out, mine, shipped), damaged, out


def judge(res: subprocess.CompletedProcess, damaged: dict) -> dict:
    """What a draw's run says: its warning lines, those that name no damaged file, a traceback or an
    LLVM error on stderr."""
    lines = [ln for ln in res.stderr.splitlines() if WARNING in ln]
    names = [str(f) for f in damaged]
    stray = [ln for ln in lines if not any(n in ln for n in names)]
    crashed = "Traceback" in res.stderr or "LLVM ERROR" in res.stderr or "Segmentation" in res.stderr
    return {"lines": lines, "stray": stray, "crashed": crashed}


def _golden_tools():
    sys.path.insert(0, str(ROOT / "tests"))
    import test_golden

    return test_golden


def golden_of(name: str):
    """The recorded fingerprint of paper case ``name`` and how to compare (test_golden's rules)."""
    import json

    from auvsim.core.numerics import platform

    tg = _golden_tools()
    data = json.loads(tg.GOLDEN.read_text())
    own = json.loads(tg.PLATFORMS.read_text()).get(platform()) if tg.PLATFORMS.exists() else None
    if own is not None:
        return own["paper"][name], True, tg.refined_for(own.get("oscillation_measure"))
    return data["paper"][name], False, tg.refined_for(data.get("oscillation_measure"))


def fingerprint(h5: Path) -> dict:
    import h5py

    with h5py.File(h5) as f:
        return _golden_tools()._fingerprint_group(f)


def same_as(got: dict, want: dict, exact: bool = True, refined: dict | None = None) -> str | None:
    """None when ``got`` matches ``want`` by tests/test_golden.py's rules, else what differs."""
    tg = _golden_tools()
    try:
        tg._compare(got, want, "", exact, refined if refined is not None else tg.REFINED)
    except AssertionError as exc:
        return str(exc).splitlines()[0]
    return None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--draws", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0, help="the first draw's seed; draw i uses seed + i")
    ap.add_argument("--bytes", type=int, default=64)
    ap.add_argument("--scenario", default="fig6_ltv_sdw_50m", help="a paper scenario's name")
    ap.add_argument("--duration", type=float, default=None, help="shorten it (then golden = the undamaged run)")
    ap.add_argument("--prebuilt", type=Path, default=None)
    ap.add_argument("--from-cache", type=Path, default=None)
    ap.add_argument("--keep", type=Path, default=None, help="work here and keep the files (default: a temp folder)")
    args = ap.parse_args()

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from _machine import machine_lines

    from auvsim.app.prebuild import is_current
    from auvsim.core.jit import PREBUILT_DIR

    for line in machine_lines():
        print(line)
    base = Path(tempfile.mkdtemp(prefix="cache-damage-")) if args.keep is None else args.keep
    base.mkdir(parents=True, exist_ok=True)
    text = (PAPER / f"{args.scenario}.yaml").read_text()
    if args.duration is not None:
        lines = [f"duration_s: {args.duration:g}" if ln.startswith("duration_s:") else ln for ln in text.splitlines()]
        text = "\n".join(lines) + "\n"
    scenario = base / f"{args.scenario}.yaml"
    scenario.write_text(text)

    prebuilt = base / "prebuilt"
    source = args.prebuilt or (PREBUILT_DIR if is_current(PREBUILT_DIR) else None)
    if source is not None:
        shutil.copytree(source, prebuilt)
    else:
        prebuilt.mkdir()
    cache = base / "cache"
    if args.from_cache is not None:
        shutil.copytree(args.from_cache, cache, ignore=shutil.ignore_patterns("*.tmp*"))
    t0 = time.monotonic()
    first = auvsim_run(scenario, base / "undamaged.h5", cache, prebuilt)
    if first.returncode != 0:
        print(f"the undamaged run failed (exit {first.returncode}):\n{first.stderr}")
        return 1
    print(
        f"scenario {args.scenario} ({'full length' if args.duration is None else f'{args.duration:g} s'}); "
        f"undamaged run {time.monotonic() - t0:.0f} s; prebuilt from {source or '(none)'}; "
        f"{len(cache_files(cache, prebuilt))} cache files; {args.bytes} bytes each; load {os.getloadavg()[0]:.1f}"
    )
    if args.duration is None:
        want, exact, refined = golden_of(args.scenario)
        base_diff = same_as(fingerprint(base / "undamaged.h5"), want, exact, refined)
        print(
            f"golden: the recording ({'this platform' if exact else '0.1.0, to rounding'}); undamaged run: "
            f"{'golden' if base_diff is None else base_diff}"
        )
    else:
        want, exact, refined = fingerprint(base / "undamaged.h5"), True, {}
        print("golden: the undamaged run's numbers (a shortened scenario has no recording)")
    held = 0
    for i in range(args.draws):
        seed = args.seed + i
        work = base / f"draw-{seed}"
        t = time.monotonic()
        res, damaged, out = one_draw(seed, scenario, cache, prebuilt, work, args.bytes)
        seen = judge(res, damaged)
        diff = same_as(fingerprint(out), want, exact, refined) if res.returncode == 0 and out.is_file() else "no run"
        ok = res.returncode == 0 and diff is None and not seen["crashed"] and not seen["stray"] and seen["lines"]
        held += bool(ok)
        print(
            f"draw {i + 1:2d} (seed {seed}): exit {res.returncode}; {len(damaged)} files damaged; "
            f"{len(seen['lines'])} warning lines ({len(seen['stray'])} naming no damaged file); "
            f"{'crash output' if seen['crashed'] else 'no traceback'}; "
            f"numbers {'golden' if diff is None else diff}; {time.monotonic() - t:.0f} s; "
            f"{'held' if ok else 'FAILED'}"
        )
        if not ok:
            print("    " + "\n    ".join(res.stderr.splitlines()[-5:]))
        elif i == 0 and seen["lines"]:
            print(f"    e.g. {seen['lines'][0]}")
        sys.stdout.flush()
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    print(f"{held}/{args.draws} draws held (exit 0, golden numbers, one warning line per file read, no crash)")
    if args.keep is None:
        shutil.rmtree(base, ignore_errors=True)
    return 0 if held == args.draws else 1


if __name__ == "__main__":
    sys.exit(main())
