"""Running the sweep's cases on an existing Dask distributed cluster (:class:`DaskExecutor`): the
cluster, its scheduler and workers are the user's; only the client is auvsim's.
"""

from __future__ import annotations

import math
import os
import time

from ...core import interrupt
from ...scenario import ScenarioError
from .worker import run_case


class DaskExecutor:
    """The same cases on an existing Dask distributed cluster (Dask's own client and scheduler).
    One client serves every :meth:`run` (the grid and each refine round) until :meth:`close`."""

    def __init__(self, address):
        self.address = address
        self._client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def _connect(self):
        try:
            from dask.distributed import Client
        except ImportError:
            raise ScenarioError(["--dask: Dask is not installed; pip install 'auvsim[dask]'"]) from None
        if self._client is None:
            try:
                self._client = (
                    Client(self.address, timeout="10s") if isinstance(self.address, str) else Client(self.address)
                )
            except (OSError, TimeoutError, ValueError) as exc:
                raise ScenarioError([f"--dask {self.address}: cannot connect to the scheduler ({exc})"]) from None
        return self._client

    def run(self, payloads: list[dict], on_result) -> None:
        """Run every payload on the cluster; call ``on_result`` in this process with each result.
        A signal is honoured within 0.1 s whatever the cases' length: the cases still on the
        cluster are cancelled."""
        from dask.distributed import as_completed

        client = self._connect()
        futs = {
            client.submit(run_case, p, key=f"auvsim-{p['key']}-{os.getpid()}-{time.monotonic_ns()}", pure=False): p
            for p in payloads
        }
        try:
            ac = as_completed(futs)
            while not ac.is_empty():
                batch = ac.next_batch(block=False)
                if not batch:
                    interrupt.check()
                    time.sleep(0.1)
                    continue
                for fut in batch:
                    interrupt.check()
                    p = futs[fut]
                    try:
                        result = fut.result()
                    except Exception as exc:  # noqa: BLE001 - KilledWorker and the like
                        result = {
                            "key": p["key"],
                            "summary": None,
                            "trajectory": None,
                            "error": f"{type(exc).__name__}: {exc}",
                            "wall_time_s": math.nan,
                        }
                    on_result(result)
        except BaseException:
            client.cancel(list(futs))
            self.close()
            raise

    def close(self) -> None:
        """Close the client (the cluster goes on; it is the user's)."""
        client, self._client = self._client, None
        if client is not None:
            client.close()
