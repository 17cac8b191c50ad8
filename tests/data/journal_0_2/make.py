"""Writes the sweep outputs and journals of auvsim 0.2 (commit 953c53b, the last with the log
``cases.log``) that tests/test_journal.py resumes with today's code. Run with that tree first on
the path, in this folder:

    git archive 953c53b | tar -x -C /tmp/v953 && PYTHONPATH=/tmp/v953 python make.py

Each case is a folder holding the scenario ``s.yaml``, the output ``o.h5`` and its journal:

* ``summary-killed``: a summary-only sweep SIGKILLed once 7 cases were journaled (the output's
  marker is left; its 7 cases are in the log only);
* ``summary-stopped``: a summary-only sweep stopped by an error after 7 cases (the output closed,
  incomplete, holding them; the log holds them too);
* ``full-killed``: a sweep with trajectories SIGKILLed once 3 cases were journaled (3 signed case
  files ``c<key>.h5``; the marker left).
"""

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
SMALL = """\
name: small
duration_s: 20
dt_s: 0.2
seed: 1
initial: {offset_m: 5.0}
reference: {altitude_m: 50.0}
seafloor: {model: flat}
metrics: {hold_s: 4, settle_band_m: 1.0}
controller: {model: lti, horizon_steps: 10, weights: {mode: constant}}
"""
CHILD = r"""
import os, signal, sys
from pathlib import Path
from auvsim.app import sweep as sw
summary_only, stop, how = sys.argv[1] == "1", int(sys.argv[2]), sys.argv[3]
class Stop(Exception):
    pass
class Some:
    def run(self, payloads, on_result):
        for i, p in enumerate(payloads):
            if i == stop:
                if how == "kill":
                    os.kill(os.getpid(), signal.SIGKILL)
                raise Stop
            on_result(sw.run_case(p))
spec = sw.load_sweep(Path("s.yaml"), "-20:19:1", [], None)
try:
    sw.run_sweep(spec, Path("o.h5"), Some(), summary_only, False, False, False)
except Stop:
    pass
"""


def make(name: str, summary_only: bool, stop: int, how: str) -> None:
    d = HERE / name
    shutil.rmtree(d, ignore_errors=True)
    d.mkdir()
    (d / "s.yaml").write_text(SMALL)
    res = subprocess.run([sys.executable, "-c", CHILD, str(int(summary_only)), str(stop), how], cwd=d, check=False)
    assert res.returncode == (-signal.SIGKILL if how == "kill" else 0), res.returncode
    print(name, sorted(os.listdir(d / "o.h5.journal")))


if __name__ == "__main__":
    make("summary-killed", True, 7, "kill")
    make("summary-stopped", True, 7, "stop")
    make("full-killed", False, 3, "kill")
