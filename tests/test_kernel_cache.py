"""A damaged compile cache is not the user's fault (issue 25, item 3): real cache files of a real
kernel, garbled or truncated between real processes; the next process sets them aside with one
line on stderr, compiles again and gives the right answer; the one after uses the fresh cache."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("numba")

MODULE = """
from auvsim.core.jit import kernel

@kernel
def twice_plus_one(x):
    return 2.0 * x + 1.0

print("RESULT", twice_plus_one(20.0))
"""


def _run(folder: Path):
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "AUVSIM_NUMBA")}
    return subprocess.run([sys.executable, str(folder / "kmod.py")], capture_output=True, text=True, cwd=folder,
                          env=env, stdin=subprocess.DEVNULL)


@pytest.mark.parametrize("which,damage", [
    ("nbi", "garble"), ("nbc", "truncate"), *(pytest.param(w, d, marks=pytest.mark.thorough)
                                              for w, d in (("nbi", "truncate"), ("nbi", "empty"), ("nbc", "garble"),
                                                           ("nbc", "empty")))])
def test_a_damaged_cache_is_set_aside_and_rebuilt(tmp_path, damage, which):
    (tmp_path / "kmod.py").write_text(MODULE)
    first = _run(tmp_path)
    assert first.returncode == 0 and "RESULT 41.0" in first.stdout, first.stderr
    files = sorted((tmp_path / "__pycache__").glob(f"kmod.twice_plus_one-*.{which}"))
    assert files, list((tmp_path / "__pycache__").iterdir())
    for f in files:
        data = f.read_bytes()
        f.write_bytes({"garble": bytes(b ^ 0x5A for b in data), "truncate": data[: len(data) // 3],
                       "empty": b""}[damage])
    second = _run(tmp_path)
    assert second.returncode == 0 and "RESULT 41.0" in second.stdout, second.stderr
    assert "damaged compiled-kernel cache" in second.stderr and "Traceback" not in second.stderr, second.stderr
    assert list((tmp_path / "__pycache__").glob("*.damaged"))
    third = _run(tmp_path)
    assert third.returncode == 0 and "RESULT 41.0" in third.stdout and "damaged" not in third.stderr, third.stderr
