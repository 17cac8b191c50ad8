"""Where auvsim keeps what it writes besides results: the user's cache directory.

``AUVSIM_CACHE_DIR`` names it outright; otherwise it is platformdirs' user cache directory for
``auvsim`` (``$XDG_CACHE_HOME/auvsim`` or ``~/.cache/auvsim`` on Linux). Nothing is written under
the installed package at run time: compiled kernels and generated vehicle modules live here, each
kind in a folder of its own (:func:`cache_path`).
"""

from __future__ import annotations

import os
from pathlib import Path

ENV = "AUVSIM_CACHE_DIR"


def cache_root() -> Path:
    """The root of auvsim's cache (not created)."""
    named = os.environ.get(ENV)
    if named:
        return Path(named).expanduser()
    from platformdirs import user_cache_dir

    return Path(user_cache_dir("auvsim", appauthor=False))


def cache_path(kind: str) -> Path:
    """The folder of one kind of cached file (``"models"``: generated vehicle kernels), created."""
    path = cache_root() / kind
    path.mkdir(parents=True, exist_ok=True)
    return path
