"""Machine and version lines printed by every benchmark."""

from __future__ import annotations

import os
import platform


def cpu_model() -> str:
    """The CPU's model name (from /proc/cpuinfo where there is one)."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return cpu


def machine_lines() -> list[str]:
    """The machine and the versions of the numerical stack."""
    import numpy
    import piqp
    import scipy

    import auvsim

    cpu = cpu_model()
    return [
        f"machine: {cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}",
        f"python {platform.python_version()}, numpy {numpy.__version__}, scipy {scipy.__version__}, "
        f"piqp {piqp.__version__}, auvsim {auvsim.__version__}",
    ]
