"""The tables of figures in docs/ that a script makes (issue 33): each is preceded by a marker
``<!-- table: python docs/figures/NAME.py -->`` naming the script, which prints exactly that
table. Every marker's script exists; the cheap ones (seconds) are rerun here and the docs' table
must be what they print today, so a stale number fails the suite; the slower ones run under the
thorough profile; the expensive ones (minutes) are rerun by hand (their commands are beside
their tables)."""

from __future__ import annotations

import contextlib
import importlib
import io
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MARKER = re.compile(r"<!-- table: python (docs/figures/[a-z0-9_]+\.py)(?: ([^>]*?))? -->")
CHEAP = {"docs/figures/oscillation_schedules.py", "docs/figures/noise_finding.py"}  # a few seconds each
SLOW = {"docs/figures/noise_levels.py"}  # 15-50 s each
EXPENSIVE: set[str] = set()  # minutes: rerun by hand


def tables() -> list[tuple[str, str, list[str]]]:
    """(doc, script, the table's lines) for every marker in docs/*.md (the table: the lines right
    after the marker that start with '|'; the first table when the script prints several)."""
    out = []
    for doc in sorted((ROOT / "docs").glob("*.md")):
        lines = doc.read_text(encoding="utf-8").splitlines()
        for i, ln in enumerate(lines):
            m = MARKER.search(ln)
            if not m:
                continue
            rows = []
            for nxt in lines[i + 1:]:
                if not nxt.startswith("|"):
                    break
                rows.append(nxt)
            out.append((doc.name, m.group(1), rows))
    return out


def printed(script: str) -> list[str]:
    """What the script's ``main()`` prints today, as lines."""
    path = ROOT / script
    sys.path.insert(0, str(path.parent))
    try:
        mod = importlib.import_module(path.stem)
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            mod.main()
    finally:
        sys.path.remove(str(path.parent))
    return buf.getvalue().splitlines()


def test_every_marked_table_names_a_script_that_exists_and_is_classified():
    found = tables()
    # every script classified here makes a table of the docs, and every marked table's script is classified
    assert {s for _, s, _ in found} == CHEAP | SLOW | EXPENSIVE
    for doc, script, rows in found:
        assert (ROOT / script).is_file(), (doc, script)
        assert script in CHEAP | SLOW | EXPENSIVE, (doc, script, "add it to CHEAP, SLOW or EXPENSIVE")
        assert len(rows) >= 3, (doc, script, "no table right after the marker")


def _check(script: str):
    got = printed(script)
    marked = [(doc, rows) for doc, s, rows in tables() if s == script]
    assert marked, script
    for doc, rows in marked:
        start = got.index(rows[0]) if rows[0] in got else 0
        assert got[start:start + len(rows)] == rows, (f"{doc}: the table of {script} is not what it prints today",
                                                      got)


@pytest.mark.parametrize("script", sorted(CHEAP))
def test_a_cheap_tables_numbers_are_what_its_script_prints_today(script):
    _check(script)


@pytest.mark.thorough
@pytest.mark.parametrize("script", sorted(SLOW))
def test_a_slow_tables_numbers_are_what_its_script_prints_today(script):
    _check(script)
