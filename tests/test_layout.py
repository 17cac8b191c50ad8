"""Modules a reader can hold (issue 35, items 4 and 7): no module of ``auvsim/`` is over 500 lines,
and every module opens with a docstring (which says what it owns; docs/architecture.md draws the
layout). Each check is shown to fail, naming the module, on a small tree made for it."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "auvsim"
MAX_LINES = 500


def modules(package: Path) -> dict[str, str]:
    """Path relative to the package's parent -> source, for every ``.py`` file below ``package``."""
    return {
        p.relative_to(package.parent).as_posix(): p.read_text(encoding="utf-8") for p in sorted(package.rglob("*.py"))
    }


def too_long(package: Path, limit: int = MAX_LINES) -> dict[str, int]:
    """The modules of ``package`` over ``limit`` lines, with their line counts."""
    counts = {name: len(text.splitlines()) for name, text in modules(package).items()}
    return {name: n for name, n in counts.items() if n > limit}


def without_docstring(package: Path) -> list[str]:
    """The modules of ``package`` whose source does not open with a docstring (or is empty of one)."""
    return [name for name, text in modules(package).items() if not (ast.get_docstring(ast.parse(text)) or "").strip()]


def test_no_module_of_auvsim_is_over_500_lines():
    over = too_long(PACKAGE)
    assert not over, f"modules over {MAX_LINES} lines (split each along what it does): " + ", ".join(
        f"{name} ({n} lines)" for name, n in sorted(over.items(), key=lambda kv: -kv[1])
    )


def test_every_module_of_auvsim_has_a_docstring():
    missing = without_docstring(PACKAGE)
    assert not missing, f"modules without a docstring saying what they own: {', '.join(missing)}"


def test_the_checks_name_the_module_that_breaks_them(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text('"""The package."""\n', encoding="utf-8")
    (pkg / "sub" / "__init__.py").write_text("", encoding="utf-8")
    (pkg / "held.py").write_text('"""Owns 500 lines."""\n' + "x = 1\n" * (MAX_LINES - 1), encoding="utf-8")
    (pkg / "sub" / "long.py").write_text('"""Owns 501 lines."""\n' + "x = 1\n" * MAX_LINES, encoding="utf-8")
    (pkg / "bare.py").write_text("x = 1  # no docstring\n", encoding="utf-8")
    assert too_long(pkg) == {"pkg/sub/long.py": MAX_LINES + 1}
    assert without_docstring(pkg) == ["pkg/bare.py", "pkg/sub/__init__.py"]
