"""The build backend of auvsim: setuptools' own, plus the prebuilt kernels in the wheel.

``pip install .`` builds a wheel through this module (``[build-system]`` in pyproject.toml).
Before setuptools assembles the wheel, :mod:`auvsim.app.prebuild` compiles auvsim's numba kernels
for a generic CPU into ``auvsim/_kernel_cache`` (package data of the wheel), so that the first
``auvsim run`` after an install starts at once instead of compiling for about a minute. To do so
the build environment needs auvsim's own dependencies: :func:`get_requires_for_build_wheel` adds
``[project].dependencies`` of pyproject.toml to setuptools' requirements.

The wheel also carries the shipped scenarios and schemas (``auvsim/_data``, staged from the
repository's ``scenarios/`` and ``schemas/`` for the build).

A wheel with prebuilt kernels carries machine code for one interpreter and one platform, so it is
tagged for them (``cp311-cp311-linux_x86_64``; :class:`bdist_wheel`, named in pyproject.toml's
``[tool.setuptools] cmdclass``), the way a wheel with a compiled extension is: an index or a cache
that trusts the tag never serves it to another machine. (The runtime checks in
:mod:`auvsim.core.jit` still refuse a prebuilt kernel of another numba, Python or target triple.)

``AUVSIM_PREBUILD=0`` builds a pure ``py3-none-any`` wheel without prebuilt kernels (they then
compile on first use, as they do for an editable install).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

from setuptools import build_meta as _setuptools
from setuptools.build_meta import *  # noqa: F401,F403  (every hook this module does not override)
from setuptools.command.bdist_wheel import bdist_wheel as _bdist_wheel

ROOT = Path(__file__).resolve().parents[1]


def _prebuild_wanted() -> bool:
    return os.environ.get("AUVSIM_PREBUILD", "1") != "0"


class bdist_wheel(_bdist_wheel):
    """setuptools' wheel command; not pure when the wheel carries prebuilt kernels, so that its tag is
    computed by setuptools for the build machine's interpreter, ABI and platform."""

    def finalize_options(self):
        super().finalize_options()
        if _prebuild_wanted():
            self.root_is_pure = False


def _dependencies() -> list[str]:
    with open(ROOT / "pyproject.toml", "rb") as f:
        return list(tomllib.load(f)["project"]["dependencies"])


def get_requires_for_build_wheel(config_settings=None):
    extra = _dependencies() if _prebuild_wanted() else []
    return list(_setuptools.get_requires_for_build_wheel(config_settings)) + extra


def _staged_data():
    """Copies of ``scenarios/`` and ``schemas/`` in ``auvsim/_data`` while the wheel is built (package
    data: ``auvsim run paper/fig6`` and ``auvsim scenarios`` work after ``pip install .`` from any
    directory, the files' ``$schema`` comments still point at the schema beside them)."""
    import contextlib
    import shutil

    @contextlib.contextmanager
    def staged():
        data = ROOT / "auvsim" / "_data"
        shutil.rmtree(data, ignore_errors=True)
        try:
            for name in ("scenarios", "schemas"):
                shutil.copytree(ROOT / name, data / name)
            yield
        finally:
            shutil.rmtree(data, ignore_errors=True)

    return staged()


def build_wheel(wheel_directory, config_settings=None, metadata_directory=None):
    with _staged_data():
        return _build_wheel(wheel_directory, config_settings, metadata_directory)


def _build_wheel(wheel_directory, config_settings=None, metadata_directory=None):
    if _prebuild_wanted():
        # a process of its own: the kernels compile with NUMBA_CPU_NAME=generic set before numba loads
        subprocess.run([sys.executable, "-m", "auvsim.app.prebuild"], cwd=ROOT, check=True, stdin=subprocess.DEVNULL,
                       env=dict(os.environ, PYTHONPATH=os.pathsep.join(
                           [str(ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p])))
    return _setuptools.build_wheel(wheel_directory, config_settings, metadata_directory)
