"""Running the cases: one case in a worker (:func:`run_case`, from :mod:`.worker`), and the local pool of worker
processes that runs them (:class:`LocalExecutor`, its workers and helper processes, and ending
them). The same cases on a Dask cluster: :mod:`.dask_executor` (:class:`DaskExecutor`, importable
from here too).

Cases run in worker processes (or on a Dask cluster) with the same loop as
``auvsim run`` (:func:`auvsim.app.runner.simulate_scenario`); each result goes back
to the parent, which alone writes the output.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal

from ...core import interrupt
from .dask_executor import DaskExecutor
from .worker import run_case

# modules every worker imports as it starts, before its first case (auvsim.app.sweep.warm last: the
# worker then runs one short closed loop, so that its first case is as fast as the next ones)
WORKER_PRELOAD = [
    "auvsim.app.runner",
    "auvsim.world.plant",
    "auvsim.mpc.linear",
    "auvsim.estimation.ekf",
    "auvsim.app.sweep.warm",
]
FORKSERVER_PRELOAD = WORKER_PRELOAD  # its name up to auvsim 0.4 (a forkserver imported it)


MAX_WORKERS = 256


def max_workers() -> int:
    """The most local worker processes a sweep may start: 4 x the cores, at most :data:`MAX_WORKERS`."""
    return max(1, min(MAX_WORKERS, 4 * (os.cpu_count() or 1)))


# a chunk's results travel back through the pool's result pipe only when they fit in one write
# that the kernel does whole (POSIX: at most PIPE_BUF, 4096 bytes on Linux, with the pool's
# framing): a worker stopped (SIGSTOP) or killed half-way through a longer write left the pool's
# reader waiting for the rest for ever, and the sweep's exit with it. Longer results (a case's
# trajectories) are written to a file of the pool's own folder, and the file's name travels.
INLINE_BYTES = 2048


def run_cases(payloads: list[dict], spill_dir: str | None = None):
    """Run a chunk of cases one after the other in one worker (:func:`run_case` each); the list of
    results, or (results longer than :data:`INLINE_BYTES` pickled, with ``spill_dir``) the name
    of the file in ``spill_dir`` that holds them (:func:`_load_results`)."""
    import pickle
    import tempfile

    results = [run_case(p) for p in payloads]
    if spill_dir is None:
        return results
    data = pickle.dumps(results, protocol=pickle.HIGHEST_PROTOCOL)
    if len(data) <= INLINE_BYTES:
        return results
    fd, name = tempfile.mkstemp(prefix=".r", suffix=".pickle", dir=spill_dir)
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)
    return name


def _load_results(got) -> list[dict]:
    """What :func:`run_cases` returned, as the list of results (a file is read, then removed)."""
    import pickle

    if not isinstance(got, str):
        return got
    try:
        with open(got, "rb") as fh:
            return pickle.load(fh)
    finally:
        with contextlib.suppress(OSError):
            os.unlink(got)


def _started() -> int:
    """A task that makes the pool start its workers (they run their initializer first)."""
    return os.getpid()


# short cases go to a worker in chunks of about CHUNK_S seconds of work (at most MAX_CHUNK cases):
# each task costs the parent about 0.4 ms of CPU in the pool's machinery (measured: 1000 tasks
# of 4 ms on 2 workers), a tenth of a short case's own time on two cores (issue 24, item 3)
CHUNK_S = 0.1
MAX_CHUNK = 8

# the signals a terminal or a service manager sends to the whole process group; the sweep's
# helpers (loky's resource tracker, the workers) are started with them blocked, a mask they keep:
# a signal to the process group is the sweep's alone to handle, and it ends its workers itself
HELPERS_BLOCK = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _worker_init(sweep_pid: int, preload=()) -> None:
    """In a worker as it starts: die with the sweep (:mod:`.lifeline`), leave Ctrl-C to the parent
    (it stops the sweep and keeps what is finished), import :data:`WORKER_PRELOAD` and warm the
    simulator (:mod:`.warm`). The worker runs single-threaded (:data:`THREAD_VARS`, set before
    numpy loads): the problems are small and the workers already fill the cores."""
    import importlib

    from .lifeline import die_with_parent

    die_with_parent(sweep_pid)
    for sig in HELPERS_BLOCK:
        signal.signal(sig, signal.SIG_IGN)
    for name in preload:
        importlib.import_module(name)
    if "auvsim.app.sweep.warm" in preload:
        from . import warm

        warm.warm()


@contextlib.contextmanager
def _spawning():
    """While the pool starts processes: :data:`HELPERS_BLOCK` blocked (the mask they inherit; the
    trackers then ignore SIGINT and SIGTERM themselves, and keep SIGHUP blocked) and
    this process named as their sweep in the environment they inherit (:data:`.lifeline.ENV`:
    how :func:`helpers` knows them); both as they were afterwards (a signal that came meanwhile
    is delivered right after)."""
    from multiprocessing import resource_tracker

    from .lifeline import ENV

    held = signal.pthread_sigmask(signal.SIG_BLOCK, HELPERS_BLOCK)
    before = os.environ.get(ENV)
    os.environ[ENV] = str(os.getpid())
    try:
        # loky's workers share multiprocessing's resource tracker too; started by loky as a worker
        # starts, its start unblocks SIGINT and SIGTERM in this thread (Python 3.11 to 3.13) and the
        # worker then started with them open (a Ctrl-C to the group while it imported ended it with
        # a traceback). Started here, the mask is set again before any worker starts.
        resource_tracker.ensure_running()
        signal.pthread_sigmask(signal.SIG_BLOCK, HELPERS_BLOCK)
        yield
    finally:
        if before is None:
            os.environ.pop(ENV, None)
        else:
            os.environ[ENV] = before
        signal.pthread_sigmask(signal.SIG_SETMASK, held)


def helpers() -> list:
    """This process's helper processes (``psutil.Process``): its descendants whose environment
    names it as their sweep (:func:`_spawning`): the pool's workers and the resource trackers."""
    import psutil

    from .lifeline import ENV

    me = str(os.getpid())
    out = []
    try:
        children = psutil.Process().children(recursive=True)
    except psutil.Error:
        return out
    for p in children:
        try:
            if p.environ().get(ENV) == me:
                out.append(p)
        except psutil.Error:  # ended meanwhile, or not ours to read
            continue
    return out


def _is_worker(p) -> bool:
    import psutil

    try:
        return any("popen_loky" in part for part in p.cmdline())
    except psutil.Error:
        return False


def end_helpers() -> None:
    """Leave no helper process stopped or working: every worker is sent ``SIGKILL`` (which ends a
    stopped one too: a ``SIGTERM`` stays pending in a stopped process), every other helper (the
    resource trackers) ``SIGCONT``: a tracker stopped by ``SIGSTOP`` never read the end of its
    pipe and stayed behind for ever, stopped (issue 34); running, it ends by itself once this
    process and its workers are gone, and releases what they left."""
    import psutil

    for p in helpers():
        try:
            if _is_worker(p):
                p.kill()
            elif p.status() == psutil.STATUS_STOPPED:
                p.resume()
        except psutil.Error:
            continue


class _main_script_hidden:
    """While a sweep starts its workers, the parent's ``__main__`` module has no ``__file__``: a
    spawned worker would otherwise import the user's script again to rebuild ``__main__``, and
    a script that calls ``auvsim.run_sweep`` at its top level, without an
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


class LocalExecutor:
    """Worker processes of a `loky <https://loky.readthedocs.io>`_ pool (a maintained
    ``ProcessPoolExecutor``: it notices a worker that dies, kills its workers on
    ``shutdown(kill_workers=True)``), ``2 x workers`` tasks in flight so that no worker waits
    while the parent writes a result; a task is one case, or a chunk of short ones
    (:meth:`_chunk`). One pool serves every :meth:`run` (a sweep's grid and each of its refine
    rounds) until :meth:`close`: a refine round's cases cost what grid cases cost, not a new
    pool's start. When a worker dies, the cases that were in flight become suspects and are run
    again one at a time, on a new pool: a suspect that kills its worker again is recorded as an
    error case, the others as usual."""

    def __init__(self, workers: int):
        self.workers = workers
        self._pool = None
        self._spill: str | None = None  # the pool's folder for long results (run_cases)
        self._case_s: list[float] = []  # the wall times of the last cases (for the chunk size)
        self._warm_vehicle: str | None = None  # the sweep's vehicle for the warm-up (.warm.vehicle_of)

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
        Whatever fails once a signal has come is that signal: ``KeyboardInterrupt``."""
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
        """Start the pool now: its workers import the simulator and warm it (:mod:`.warm`) on the
        other cores while the sweep checks its cases. A sweep refused by its checks closes it
        (:func:`.driver.run_sweep`)."""
        if self._pool is None:
            with _main_script_hidden():
                self._pool = self._new_pool()

    def close(self) -> None:
        """End the pool's workers now: a signal, a full disk (the parent cannot go on), or the
        sweep's end (every case was collected; an idle worker, even a stopped one, has nothing
        to lose, and waiting for a stopped one would never end). A stopped resource tracker is
        continued (:func:`end_helpers`)."""
        pool, self._pool = self._pool, None
        if pool is not None:
            _shutdown(pool)
        spill, self._spill = self._spill, None
        if spill is not None:
            import shutil

            shutil.rmtree(spill, ignore_errors=True)

    def _new_pool(self):
        import tempfile

        from loky import ProcessPoolExecutor

        from .lifeline import ENV

        if self._spill is None:
            self._spill = tempfile.mkdtemp(prefix="auvsim-pool-")
        from .warm import VEHICLE_ENV

        env = {var: "1" for var in THREAD_VARS if var not in os.environ}
        env[ENV] = str(os.getpid())
        if os.environ.get(VEHICLE_ENV):  # the sweep's vehicle (.warm.vehicle_of), kept for the pools after a break
            self._warm_vehicle = os.environ[VEHICLE_ENV]
        if self._warm_vehicle is not None:
            env[VEHICLE_ENV] = self._warm_vehicle
        with _spawning():  # the pool's resource tracker starts with the pool, its workers at the first task
            pool = ProcessPoolExecutor(
                max_workers=self.workers,
                initializer=_worker_init,
                initargs=(os.getpid(), tuple(WORKER_PRELOAD)),
                env=env,
            )
            pool.submit(_started)
        return pool

    def _submit(self, pool, chunk: list):
        with _spawning():  # the pool starts a worker again after one died
            return pool.submit(run_cases, chunk, self._spill)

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
                        inflight[self._submit(pool, chunk)] = chunk
                    elif not suspects and not alone:  # nothing beside a suspect running alone (the last one too)
                        while pending and len(inflight) < 2 * self.workers:
                            chunk = [pending.pop() for _ in range(self._chunk(pending))]
                            inflight[self._submit(pool, chunk)] = chunk
                except BrokenProcessPool as exc:  # the pool died before taking the chunk
                    if alone:  # that case breaks a fresh pool on its own: an error case
                        on_result(
                            {
                                "key": chunk[0]["key"],
                                "summary": None,
                                "trajectory": None,
                                "error": _died("the worker process died while starting this case", exc),
                                "wall_time_s": math.nan,
                            }
                        )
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
                        results = _load_results(fut.result())
                    except BrokenProcessPool as exc:
                        broken = True
                        if alone:
                            on_result(
                                {
                                    "key": chunk[0]["key"],
                                    "summary": None,
                                    "trajectory": None,
                                    "error": _died("the worker process died while running this case", exc),
                                    "wall_time_s": math.nan,
                                }
                            )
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
                _shutdown(pool)


def _died(what: str, exc: BaseException) -> str:
    """The error of a case whose worker died: ``what`` and how the worker ended, as loky's
    message gives it (``The exit codes of the workers are {SIGKILL(-9)}``), where it does."""
    import re

    m = re.search(r"exit codes of the workers are (\{[^}]*\})", str(exc))
    return f"{what} ({'exit code ' + m.group(1) if m else type(exc).__name__})"


def _shutdown(pool) -> None:
    """End a pool now: its workers are killed (:func:`end_helpers` first: a stopped worker too,
    whatever loky's manager thread is doing), what is queued is cancelled, and loky's manager
    thread is joined (it reaps the workers); the cases in flight are not recorded (--resume runs
    them)."""
    end_helpers()
    pool.shutdown(wait=True, kill_workers=True)


__all__ = ["FORKSERVER_PRELOAD", "WORKER_PRELOAD", "DaskExecutor", "LocalExecutor", "max_workers", "run_case"]
