"""Process pools that die with their parent and stop on Ctrl-C / SIGTERM.

:func:`worker_pool` is a spawn-context ``ProcessPoolExecutor`` whose workers

- stay in the parent's session and process group (no ``setsid``), so a terminal's Ctrl-C,
  ``timeout`` and job control reach the whole job;
- ignore SIGINT themselves (the parent decides: no traceback from every worker), and on
  Linux get SIGTERM from the kernel when the parent dies (``PR_SET_PDEATHSIG``), so even a
  SIGKILLed parent leaves no orphans.

:func:`map_unordered` runs a function over items in such a pool; SIGINT / SIGTERM only set
a flag there (never an exception inside the executor's own locks or a worker's start), and
the loop, polling every 0.2 s, then cancels what is left, ends the workers and raises
:class:`KeyboardInterrupt`.

Inside :func:`worker_pool`'s ``with`` block SIGTERM in the parent raises
:class:`KeyboardInterrupt` like SIGINT does; on any exception the outstanding futures are
cancelled and the workers are terminated (then killed if they do not end within a second)
before the exception goes on.
A forecast-cache lock a terminated worker held is released by the kernel (``flock``) and
taken over by the next process (:func:`envs.cache_store.build_lock`).
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import get_context
from typing import Any

#: prctl option: signal sent to this process when its parent thread exits (linux/prctl.h)
_PR_SET_PDEATHSIG = 1


def worker_init(parent_pid: int | None = None) -> None:
    """Pool-worker initializer: ignore SIGINT, die (SIGTERM) with the parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with contextlib.suppress(OSError, AttributeError):
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    if parent_pid is not None and os.getppid() != parent_pid:  # parent died before prctl
        os._exit(1)


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")


def stop_workers(pool: ProcessPoolExecutor, grace_s: float = 1.0) -> None:
    """Cancel outstanding futures and end every worker process of ``pool`` now."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(grace_s)
            if p.is_alive():
                p.kill()
                p.join(grace_s)


def _spawn_pool(workers: int) -> ProcessPoolExecutor:
    """Spawned workers that die with this process (see :func:`worker_init`)."""
    return ProcessPoolExecutor(int(workers), mp_context=get_context("spawn"),
                               initializer=worker_init, initargs=(os.getpid(),))


@contextlib.contextmanager
def _owned(pool: ProcessPoolExecutor) -> Iterator[ProcessPoolExecutor]:
    """Shut ``pool`` down cleanly on success; end its workers at once on any exception."""
    try:
        yield pool
    except BaseException:
        stop_workers(pool)
        raise
    else:
        pool.shutdown(wait=True)


@contextlib.contextmanager
def worker_pool(workers: int) -> Iterator[ProcessPoolExecutor]:
    """A spawn pool of ``workers`` processes that SIGINT / SIGTERM / errors shut down."""
    main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGTERM, _raise_interrupt) if main else None
    try:
        with _owned(_spawn_pool(workers)) as pool:
            yield pool
    finally:
        if main:
            signal.signal(signal.SIGTERM, old)


def map_unordered(fn: Callable[[Any], Any], items: Sequence[Any],
                  workers: int) -> Iterator[tuple[int, Any]]:
    """``(index, fn(items[index]))`` in order of completion, from a :func:`worker_pool`.

    Raises:
        KeyboardInterrupt: SIGINT or SIGTERM arrived; the outstanding items were cancelled
            and every worker ended before it is raised.
    """
    stop = threading.Event()
    main = threading.current_thread() is threading.main_thread()
    old = {}
    if main:
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, lambda signum, frame: stop.set())
    try:
        with _owned(_spawn_pool(workers)) as pool:
            futs = {}
            for i, item in enumerate(items):
                if stop.is_set():
                    break
                futs[pool.submit(fn, item)] = i
            pending = set(futs)
            while pending and not stop.is_set():
                done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                for f in done:
                    yield futs[f], f.result()
            if stop.is_set():
                raise KeyboardInterrupt("interrupted: outstanding cells cancelled")
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
