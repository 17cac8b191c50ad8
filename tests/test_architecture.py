"""auvsim's imports point down its layers (docs/architecture.md), function-level imports included.

Two independent checks: import-linter's layers contract of pyproject.toml (``lint-imports``, the
well-kept tool for this), and an import graph read here from every ``import`` statement of the
package's source (module level and inside functions), which must have no cycle. Each check is
shown to fail on a copy of the package with one upward import added.
"""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "auvsim"


def module_names(package_dir: Path) -> dict[str, Path]:
    """Dotted module name -> source file, for every ``.py`` file below ``package_dir``."""
    out = {}
    for p in package_dir.rglob("*.py"):
        parts = [package_dir.name, *p.relative_to(package_dir).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def import_graph(package_dir: Path) -> dict[str, set[str]]:
    """Module -> the package's modules it imports, from every import statement of its source (also
    those inside functions); ``from .x import y`` counts ``x.y`` when that is a module, else ``x``."""
    mods = module_names(package_dir)
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for name, path in mods.items():
        pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                    base = ".".join(up + ([node.module] if node.module else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
            else:
                continue
            for t in targets:
                while t and t not in mods:
                    t = t.rpartition(".")[0]
                if t and t != name:
                    graph[name].add(t)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
    return out


def _lint_imports(cwd: Path, pythonpath: Path | None = None):
    exe = shutil.which("lint-imports", path=str(Path(sys.executable).parent)) or shutil.which("lint-imports")
    assert exe, "import-linter is not installed (pip install '.[test]')"
    env = None
    if pythonpath is not None:
        import os

        env = dict(os.environ, PYTHONPATH=str(pythonpath))
    return subprocess.run(
        [exe, "--no-cache"], cwd=cwd, capture_output=True, text=True, env=env, stdin=subprocess.DEVNULL
    )


def _package_copy(tmp_path: Path) -> Path:
    """A copy of the package's sources and of pyproject.toml (all its contracts) in ``tmp_path``."""
    shutil.copytree(PACKAGE, tmp_path / "auvsim", ignore=shutil.ignore_patterns("__pycache__", "_kernel_cache"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path / "auvsim"


def test_imports_point_down_the_layers():
    res = _lint_imports(ROOT)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "0 broken" in res.stdout


def test_no_import_cycle_counting_function_level_imports():
    graph = import_graph(PACKAGE)
    assert len(graph) > 60 and sum(map(len, graph.values())) > 150  # the whole package was read
    assert cycles(graph) == []


def test_both_checks_catch_one_upward_import_inside_a_function(tmp_path):
    """The engine of the closed loop asking the command line for something, in a function body:
    import-linter reports the contract broken, and the graph has a cycle through it."""
    pkg = _package_copy(tmp_path)
    loop = pkg / "loop" / "simulate.py"
    loop.write_text(
        loop.read_text(encoding="utf-8") + "\n\ndef _upward():\n    from ..app.cli import app\n\n    return app\n",
        encoding="utf-8",
    )
    found = cycles(import_graph(pkg))
    assert any("auvsim.loop.simulate" in c and "auvsim.app.cli" in c for c in found), found
    res = _lint_imports(tmp_path, pythonpath=tmp_path)
    assert res.returncode != 0 and "BROKEN" in res.stdout, res.stdout + res.stderr
    assert "auvsim.loop.simulate -> auvsim.app.cli" in res.stdout


@pytest.mark.parametrize("ok", [True, False])
def test_the_cycle_finder_on_a_small_package(tmp_path, ok):
    pkg = tmp_path / "toy"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from .sub import b\n")
    (pkg / "sub" / "b.py").write_text("def f():\n    from ..c import x\n")
    (pkg / "c.py").write_text("x = 1\n" if ok else "def g():\n    from . import a\nx = 1\n")
    graph = import_graph(pkg)
    assert graph["toy.a"] == {"toy.sub.b"} and graph["toy.sub.b"] == {"toy.c"}
    assert cycles(graph) == ([] if ok else [["toy.a", "toy.c", "toy.sub.b"]])


# -- the pool's libraries are used through their public names only (issue 34, item 1) ----------------
POOL_LIBRARIES = ("multiprocessing", "concurrent.futures", "loky")


def private_uses(source: str) -> list[str]:
    """Where ``source`` reads or writes a private name (``._x``, one underscore) of an object that is
    not its own (``self``, ``cls``; ``os._exit`` is public), or imports one from the pool's
    libraries: ``line: text`` each."""
    out = []
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
            base = node.value
            if isinstance(base, ast.Name) and (base.id in ("self", "cls") or (base.id, node.attr) == ("os", "_exit")):
                continue
            out.append(f"{node.lineno}: {ast.unparse(node)}")
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith(POOL_LIBRARIES):
            names = [node.module, *(a.name for a in node.names)]
            if any(part.startswith("_") and not part.startswith("__") for n in names for part in n.split(".")):
                out.append(f"{node.lineno}: from {node.module} import {', '.join(a.name for a in node.names)}")
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith(POOL_LIBRARIES) and any(p.startswith("_") for p in a.name.split(".")):
                    out.append(f"{node.lineno}: import {a.name}")
    return out


def test_no_private_attribute_of_the_pool_libraries_is_used():
    """No module of auvsim that uses multiprocessing, concurrent.futures or loky touches a private
    name (``\\._[a-z]``) of an object that is not its own: the supervision that read
    ``pool._processes``, ``pool._result_queue._writer`` and the forkserver's
    ``_forkserver._forkserver_pid`` broke at a new timing each round, and a private name can change
    in any Python release."""
    users = [p for p in PACKAGE.rglob("*.py") if any(lib in p.read_text(encoding="utf-8") for lib in POOL_LIBRARIES)]
    assert any(p.name == "executors.py" for p in users), users  # the pool's module is looked at
    found = {str(p.relative_to(ROOT)): private_uses(p.read_text(encoding="utf-8")) for p in users}
    assert not any(found.values()), found


@pytest.mark.parametrize(
    "bad",
    [
        "procs = list(pool._processes.values())",
        "w = pool._result_queue._writer",
        "from multiprocessing import forkserver\npid = forkserver._forkserver._forkserver_pid",
        "from loky.process_executor import _ExecutorFlags",
        "import multiprocessing._private",
        "f = sys._getframe()",
    ],
)
def test_the_private_name_check_finds_what_the_old_pool_did(bad):
    assert private_uses(bad), bad
    assert not private_uses("self._pool = None\nos._exit(1)\npool.shutdown(wait=True, kill_workers=True)")
