"""Running the cases: one case in a worker, on local worker processes or on a Dask cluster.

Cases run in worker processes (or on a Dask cluster) with the same loop as
``auvsim run`` (:func:`auvsim.app.runner.simulate_scenario`); each result goes back
to the parent, which alone writes the output.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import time
from pathlib import Path

from ...core import interrupt
from ...scenario import ScenarioError, scenario_from_dict

# modules the forkserver imports once, before it forks the workers (fast start)
# (auvsim.app.sweep.lifeline first: it makes the forkserver die with the sweep; auvsim.app.sweep.warm
# last: it runs one short closed loop there, so that the workers start warm)
FORKSERVER_PRELOAD = ["auvsim.app.sweep.lifeline", "auvsim.app.runner", "auvsim.world.plant", "auvsim.mpc.linear",
                      "auvsim.estimation.ekf", "auvsim.app.sweep.warm"]


MAX_WORKERS = 256


def max_workers() -> int:
    """The most local worker processes a sweep may start: 4 x the cores, at most :data:`MAX_WORKERS`."""
    return max(1, min(MAX_WORKERS, 4 * (os.cpu_count() or 1)))


def run_case(payload: dict) -> dict:
    """Run one case; never raises (an exception becomes an error result)."""
    from ..runner import simulate_scenario

    t0 = time.perf_counter()
    out = {"key": payload["key"], "summary": None, "trajectory": None, "error": "", "wall_time_s": 0.0}
    try:
        sc = scenario_from_dict(payload["data"], payload["source"])
        tr, summary, _system = simulate_scenario(sc, Path(payload["base_dir"]), payload["source"])
        out["summary"] = summary
        out["reference_altitude_m"] = sc.reference.altitude_m
        out["beta_max_rad"] = sc.controller.beta_max_rad
        if not payload["summary_only"]:
            out["trajectory"] = tr
    except Exception as exc:  # noqa: BLE001 - a case that raises is a recorded result
        out["error"] = f"{type(exc).__name__}: {exc}"
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def run_cases(payloads: list[dict]) -> list[dict]:
    """Run a chunk of cases one after the other in one worker (:func:`run_case` each)."""
    return [run_case(p) for p in payloads]


# short cases go to a worker in chunks of about CHUNK_S seconds of work (at most MAX_CHUNK cases):
# each task costs the parent about 0.4 ms of CPU in the pool's machinery (measured: 1000 tasks
# of 4 ms on 2 workers), a tenth of a short case's own time on two cores (issue 24, item 3)
CHUNK_S = 0.1
MAX_CHUNK = 8


def _terminate(pool) -> None:
    """Stop a process pool now: cancel what is queued and end its workers (the cases in flight
    are not recorded; --resume runs them).

    The workers are sent ``SIGKILL``, which also ends a worker that is stopped (``SIGSTOP``,
    Ctrl-Z): a ``SIGTERM`` stays pending in a stopped process, and the parent then waited for it
    for ever (issue 25: "interrupted by SIGTERM", then no exit). A worker ended while it writes
    its result leaves part of a message in the pool's result pipe, and the pool's manager thread
    would wait for the rest for ever, and the interpreter's exit with it (seen: 3 sweeps of 25
    hung after Ctrl-C). Once the workers are gone, the parent's own copy of the pipe's write end
    is the last one: closing it turns the wait into end-of-file, which the manager handles as a
    broken pool and ends."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for proc in procs:
        if proc.is_alive():
            proc.kill()
    if not _joined(procs, 5.0):
        # a worker's end reaches the parent through the forkserver, which reaps it: a stopped
        # forkserver never tells, and the parent's exit waited for ever. Ended too, its pipes
        # close and every worker reads as ended; the next pool starts a new one.
        _kill_forkserver()
        _joined(procs, 5.0)
    writer = getattr(getattr(pool, "_result_queue", None), "_writer", None)
    if writer is not None and not any(p.is_alive() for p in procs):
        writer.close()
    pool.shutdown(wait=False, cancel_futures=True)


def _joined(procs, timeout_s: float) -> bool:
    """Wait (at most ``timeout_s`` in all) for the processes to end; whether every one did."""
    deadline = time.monotonic() + timeout_s
    for proc in procs:
        proc.join(max(0.0, deadline - time.monotonic()))
    return not any(proc.is_alive() for proc in procs)


def _kill_forkserver() -> None:
    """End this process's forkserver and every process it has forked (multiprocessing keeps its
    pid; it starts a new one when asked for the next worker). The server is stopped first, so that
    it forks no more, then its children are ended, then the server: a worker it forked while it
    was stopped (the pool never learnt its pid), and stopped itself before it asked to die with the
    server (:func:`.lifeline.die_with_server`), would otherwise be left behind."""
    from multiprocessing import forkserver

    pid = getattr(getattr(forkserver, "_forkserver", None), "_forkserver_pid", None)
    if not pid:
        return
    try:
        os.kill(pid, signal.SIGSTOP)
        for child in _children_of(pid):
            with contextlib.suppress(ProcessLookupError):
                os.kill(child, signal.SIGKILL)
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def _children_of(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (Linux: from /proc; elsewhere none are known)."""
    out = []
    try:
        entries = os.listdir("/proc")
    except OSError:
        return out
    for name in entries:
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat", "rb") as fh:
                stat = fh.read()
        except OSError:  # ended meanwhile
            continue
        fields = stat[stat.rfind(b")") + 2:].split()  # after "pid (comm) ": state, ppid, ...
        if len(fields) > 1 and fields[1] == str(pid).encode():
            out.append(int(name))
    return out


def _worker_init(sweep_pid: int):
    """Workers die with the forkserver (which dies with the sweep, :mod:`.lifeline`); leave
    Ctrl-C to the parent, which stops the sweep and keeps what is finished; and run
    single-threaded: the problems are small and the workers already fill the cores."""
    import signal

    from .lifeline import die_with_server

    die_with_server()
    try:
        os.kill(sweep_pid, 0)
    except ProcessLookupError:  # the sweep died (and was reaped) while this worker started
        os._exit(1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


class _main_script_hidden:
    """While a sweep starts its workers, the parent's ``__main__`` module has no ``__file__``: the
    forkserver (and a spawned worker) would otherwise import the user's script again to rebuild
    ``__main__``, and a script that calls ``auvsim.run_sweep`` at its top level, without an
    ``if __name__ == "__main__":`` guard, would start the sweep again in every worker (each one
    then found the output locked and died). The workers need nothing of ``__main__``: the cases
    they run are plain dicts and auvsim's own functions."""

    def __enter__(self):
        import sys

        self.main = sys.modules.get("__main__")
        self.had = self.main is not None and "__file__" in vars(self.main)
        self.file = vars(self.main).pop("__file__", None) if self.had else None
        return self

    def __exit__(self, *exc):
        if self.had:
            self.main.__file__ = self.file
        return False


# the signals a terminal or a service manager sends to the whole process group; the sweep's
# helpers (resource tracker, forkserver and so every worker) are started with them blocked
HELPERS_BLOCK = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def _start_helpers() -> None:
    """Start multiprocessing's resource tracker and the forkserver (if they are not running) with
    :data:`HELPERS_BLOCK` blocked, a mask they and every worker keep: a signal to the process
    group is the sweep's alone to handle, and it ends its workers itself (``SIGKILL``).
    Measured before: ``SIGHUP`` to the group while the pool started killed the resource tracker
    (which ignores only SIGINT and SIGTERM); the sweep relaunched it, whose first messages were
    5 ``KeyError`` tracebacks; ``SIGTERM`` to the group killed the forkserver in its preload
    list. The parent blocks them only while it starts the two (a signal in that moment is
    delivered to it right after). The tracker is started first and the mask set again: its
    ``ensure_running`` unblocks SIGINT and SIGTERM in the parent after it spawns the tracker,
    so the forkserver, spawned next, started with them open (a Ctrl-C to the group while it
    imported ended it with a traceback: CI, stop 30)."""
    from multiprocessing import forkserver, resource_tracker

    held = signal.pthread_sigmask(signal.SIG_BLOCK, HELPERS_BLOCK)
    try:
        resource_tracker.ensure_running()
        signal.pthread_sigmask(signal.SIG_BLOCK, HELPERS_BLOCK)
        forkserver.ensure_running()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, held)


class LocalExecutor:
    """Worker processes, ``2 x workers`` tasks in flight so that no worker waits while the
    parent writes a result; a task is one case, or a chunk of short ones (:meth:`_chunk`). One
    pool serves every :meth:`run` (a sweep's grid and each of its refine rounds) until
    :meth:`close`: a refine round's cases cost what grid cases cost, not a
    new pool's start (measured before: 0.7-1.0 s per refined case against 0.1 s). When a worker
    dies, the cases that were in flight become suspects and are run again one at a time, on a
    new pool: a suspect that kills its worker again is recorded as an error case, the others as
    usual."""

    def __init__(self, workers: int):
        self.workers = workers
        self._pool = None
        self._ctx = None
        self._case_s: list[float] = []  # the wall times of the last cases (for the chunk size)

    def _chunk(self, pending: list) -> int:
        """How many cases the next task takes: about :data:`CHUNK_S` of work by the recent
        cases' median wall time (one until a case has finished: a long case is never held back
        with others, and a kill loses at most that much finished work), at most
        :data:`MAX_CHUNK`, and small enough that the last cases still spread over the workers."""
        times = sorted(self._case_s)
        if not times:
            return 1
        per = times[len(times) // 2]
        k = int(CHUNK_S / per) if per > 0 else MAX_CHUNK
        return max(1, min(MAX_CHUNK, k, len(pending) // (4 * self.workers)))

    def _learn(self, result: dict) -> None:
        t = result.get("wall_time_s")
        if isinstance(t, float) and math.isfinite(t):
            self._case_s.append(t)
            del self._case_s[:-32]

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def run(self, payloads: list[dict], on_result) -> None:
        """Run every payload; call ``on_result`` in this process with each result as it arrives.
        Whatever fails once a signal has come (the forkserver ended by a Ctrl-C to the process
        group while it starts: ``EOFError``) is that signal: ``KeyboardInterrupt``."""
        pending = list(reversed(payloads))
        suspects: list[dict] = []
        try:
            with _main_script_hidden():
                self._run(pending, suspects, on_result)
        except BaseException as exc:
            self.close()
            if interrupt.requested() and not isinstance(exc, KeyboardInterrupt):
                raise KeyboardInterrupt from None
            raise

    def prepare(self) -> None:
        """Start the forkserver now: it imports the simulator and warms it (:mod:`.warm`) on
        another core while the sweep checks its cases, so the pool starts at once (measured on 2
        cores, an 8-case sweep of 4 s cases with one worker: 4.3-5.0 -> 3.6-3.9 s). A sweep
        refused by its checks leaves it to die with this process (:mod:`.lifeline`), or to serve
        the next sweep of this process."""
        with _main_script_hidden():
            self._start_server()

    def close(self) -> None:
        """End the pool's workers now: a signal, a full disk (the parent cannot go on), or the
        sweep's end (every case was collected; an idle worker, even a stopped one, has nothing
        to lose, and waiting for a stopped one would never end)."""
        pool, self._pool = self._pool, None
        if pool is not None:
            _terminate(pool)

    def _start_server(self) -> None:
        """The forkserver (and the resource tracker), started if they are not running: workers
        fork from a clean single-threaded server that has imported the simulator once (fast
        start, no fork of the parent's threads)."""
        import multiprocessing as mp

        from .lifeline import arm_for_children

        if self._ctx is None:
            self._ctx = mp.get_context("forkserver")
            self._ctx.set_forkserver_preload(FORKSERVER_PRELOAD)
        arm_for_children()
        _start_helpers()

    def _new_pool(self):
        from concurrent.futures import ProcessPoolExecutor

        self._start_server()
        return ProcessPoolExecutor(max_workers=self.workers, mp_context=self._ctx, initializer=_worker_init,
                                   initargs=(os.getpid(),))

    def _run(self, pending: list, suspects: list, on_result) -> None:
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        while pending or suspects:
            interrupt.check()
            if self._pool is None:
                self._pool = self._new_pool()
            pool = self._pool
            inflight: dict = {}
            alone = False  # a suspect is running by itself
            broken = False
            while (pending or suspects or inflight) and not broken:
                try:
                    if suspects and not inflight:
                        chunk = [suspects.pop()]
                        alone = True
                        inflight[pool.submit(run_cases, chunk)] = chunk
                    elif not suspects:
                        while pending and len(inflight) < 2 * self.workers:
                            chunk = [pending.pop() for _ in range(self._chunk(pending))]
                            inflight[pool.submit(run_cases, chunk)] = chunk
                except BrokenProcessPool:  # the pool died before taking the chunk
                    if alone:  # that case breaks a fresh pool on its own: an error case
                        on_result({"key": chunk[0]["key"], "summary": None, "trajectory": None,
                                   "error": "the worker process died while starting this case",
                                   "wall_time_s": math.nan})
                    else:
                        pending.extend(reversed(chunk))
                    broken = True
                    break
                if not inflight:
                    break
                done, _ = wait(list(inflight), timeout=0.2, return_when=FIRST_COMPLETED)
                interrupt.check()
                for fut in done:
                    chunk = inflight.pop(fut)
                    try:
                        results = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        if alone:
                            on_result({"key": chunk[0]["key"], "summary": None, "trajectory": None,
                                       "error": "the worker process died while running this case",
                                       "wall_time_s": math.nan})
                        else:
                            suspects.extend(chunk)
                        continue
                    for result in results:
                        self._learn(result)
                        on_result(result)
                if not inflight:
                    alone = False
            if broken:  # what was still in flight is suspect too; the next round has a new pool
                for chunk in inflight.values():
                    suspects.extend(chunk)
                self._pool = None
                _terminate(pool)  # SIGKILL: the pool's own end of a broken pool (SIGTERM) is blocked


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
                self._client = (Client(self.address, timeout="10s") if isinstance(self.address, str)
                                else Client(self.address))
            except (OSError, TimeoutError, ValueError) as exc:
                raise ScenarioError([f"--dask {self.address}: cannot connect to the scheduler ({exc})"]) from None
        return self._client

    def run(self, payloads: list[dict], on_result) -> None:
        """Run every payload on the cluster; call ``on_result`` in this process with each result.
        A signal is honoured within 0.1 s whatever the cases' length: the cases still on the
        cluster are cancelled."""
        from dask.distributed import as_completed

        client = self._connect()
        futs = {client.submit(run_case, p, key=f"auvsim-{p['key']}-{os.getpid()}-{time.monotonic_ns()}", pure=False): p
                for p in payloads}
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
                        result = {"key": p["key"], "summary": None, "trajectory": None,
                                  "error": f"{type(exc).__name__}: {exc}", "wall_time_s": math.nan}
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
