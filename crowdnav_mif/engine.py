"""Where a grid's tasks run: this machine's process pool (``local``) or a Ray cluster (``ray``).

A task is a module-level function and one picklable item. :func:`run_tasks` yields
``(index, value)`` in order of completion; a task that raised comes back as a
:class:`TaskFailure` (its error, traceback and host) instead of ending the others, and the
caller decides what to keep (the grids write every finished cell, then raise
:class:`GridError` naming the failed ones).

Engines:

- ``local`` (default): :func:`crowdnav_mif.pool.map_unordered`, a spawn pool of ``workers``
  processes that die with the parent (``workers=1``: in this process). A worker killed
  mid-grid (OOM, ``kill -9``) breaks the pool: the tasks not finished by then come back as
  :class:`TaskFailure` (the finished ones are kept), so a rerun completes the grid.
- ``ray``: one Ray task per item, each requesting the CPUs and GPUs of its
  :class:`Resources`; a task lost with its worker or node is a :class:`TaskFailure` (no
  retry: the finished cells are kept and a rerun runs the lost ones). Without an address
  (and no ``$RAY_ADDRESS``) a local Ray of ``workers`` CPUs is started; with one
  (``auto``, ``HOST:6379``) the driver joins that cluster. Either way ``ray.shutdown()``
  runs in a ``finally``, after outstanding tasks are cancelled, on success, errors, Ctrl-C
  and SIGTERM. A Ray session that was already open (a notebook, a test fixture) is used
  and left open. Ray is an optional extra (``pip install 'crowdnav-mif[ray]'``), imported
  only here and only for this engine.

Every task carries a :class:`TaskContext`: the driver's working directory, its data
directory with a digest of its track files, and its cache directory. A worker changes to
that directory and uses those paths, so a relative model path or run directory means on a
worker what it means on the driver. On a cluster these paths must exist on every node (a
shared filesystem at the same mount point); a worker whose track files differ from the
driver's fails its tasks with both digests named.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import os
import signal
import socket
import threading
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: engine names of ``--engine``
ENGINES: tuple[str, ...] = ("local", "ray")

#: the one line printed when ``--engine ray`` is asked for without Ray installed
RAY_MISSING = ("--engine ray needs Ray, an optional extra: "
               "pip install 'crowdnav-mif[ray]' (or pip install ray)")


class EngineError(RuntimeError):
    """An engine that cannot run: unknown name, Ray missing, a bad address."""


@dataclass(frozen=True)
class Engine:
    """Which engine runs a grid.

    Attributes:
        name: ``"local"`` (process pool) or ``"ray"``.
        address: Ray cluster address (``"auto"``, ``"HOST:6379"``, ``"ray://HOST:10001"``);
            None starts a local Ray (ray engine only).
    """

    name: str = "local"
    address: str | None = None

    def check(self) -> Engine:
        """Raise :class:`EngineError` unless the engine can run here; returns itself."""
        if self.name not in ENGINES:
            raise EngineError(f"unknown engine '{self.name}' (known: {', '.join(ENGINES)})")
        if self.address is not None and self.name != "ray":
            raise EngineError("--ray-address needs --engine ray")
        if self.name == "ray":
            require_ray()
        return self


@dataclass(frozen=True)
class Resources:
    """What one task asks the Ray scheduler for (the local pool runs one task per process).

    Attributes:
        num_cpus: CPU cores.
        num_gpus: GPUs required.
        gpu_if_present: ask for one GPU when the cluster has any (torch device "auto").
    """

    num_cpus: float = 1.0
    num_gpus: float = 0.0
    gpu_if_present: bool = False


@dataclass(frozen=True)
class TaskFailure:
    """A task that raised: its index and item, the error line, traceback and host."""

    error: str
    traceback: str
    host: str
    index: int = -1
    item: Any = None


class GridError(RuntimeError):
    """Some tasks of a grid failed; the finished ones were kept.

    Attributes:
        failures: the :class:`TaskFailure` of each failed task.
    """

    def __init__(self, failures: Sequence[TaskFailure], total: int,
                 describe: Callable[[Any], str] = repr, where: str = "") -> None:
        self.failures = list(failures)
        parts = [f"[{describe(f.item)}] {f.error}" for f in self.failures]
        kept = f"; the other {total - len(parts)} finished and were kept" if total > len(
            parts) else ""
        super().__init__(f"{len(parts)} of {total} tasks failed{kept}{where}: "
                         + "; ".join(parts))


def require_ray() -> Any:
    """The ``ray`` module, or :class:`EngineError` with :data:`RAY_MISSING`."""
    try:
        import ray
    except ImportError as exc:
        raise EngineError(RAY_MISSING) from exc
    return ray


# --- what a task carries -----------------------------------------------------------------

@functools.lru_cache(maxsize=8)
def _digest_of(files: tuple[tuple[str, int, int], ...], root: str) -> str:
    h = hashlib.sha256()
    for name, _, _ in files:
        h.update(name.encode() + b"\0")
        with open(Path(root) / name, "rb") as fh:
            for chunk in iter(lambda fh=fh: fh.read(1 << 20), b""):
                h.update(chunk)
    return h.hexdigest()


def tracks_digest(data_dir: str | os.PathLike[str]) -> str:
    """SHA-256 over the names and bytes of ``tracks.*.txt`` in ``data_dir`` ("" if none).

    Memoised per (name, size, mtime) so that a worker hashes its copy once.
    """
    root = Path(data_dir)
    files = tuple((p.name, (s := p.stat()).st_size, s.st_mtime_ns)
                  for p in sorted(root.glob("tracks.*.txt")))
    return _digest_of(files, str(root)) if files else ""


@dataclass(frozen=True)
class TaskContext:
    """The driver's paths that every task runs under (see the module docstring).

    Attributes:
        cwd: the driver's working directory (absolute).
        data_dir: the driver's data directory (asked for, or the default one holding track
            files); None: neither.
        data_digest: :func:`tracks_digest` of ``data_dir`` ("" without track files).
        cache_dir: ``$CROWDNAV_MIF_CACHE`` of the driver, None when unset.
    """

    cwd: str
    data_dir: str | None
    data_digest: str
    cache_dir: str | None

    @classmethod
    def capture(cls) -> TaskContext:
        """This process's paths (call in the driver)."""
        from crowdnav_mif.paths import (
            CACHE_ENV,
            data_configured,
            data_requested,
            resolve_data_dir,
        )

        # asked for (even if empty: the worker then fails as the driver would) or found
        data = str(resolve_data_dir().resolve()) if data_requested() or data_configured() \
            else None
        cache = os.environ.get(CACHE_ENV)
        return cls(cwd=os.getcwd(), data_dir=data,
                   data_digest=tracks_digest(data) if data else "",
                   cache_dir=str(Path(cache).resolve()) if cache else None)

    def apply(self) -> None:
        """Take the driver's paths in a worker; raises if its data differ from the driver's."""
        from crowdnav_mif.paths import CACHE_ENV, DATA_ENV

        if not os.path.isdir(self.cwd):
            raise EngineError(f"the driver's working directory {self.cwd} does not exist on "
                              f"{socket.gethostname()} (tasks need the same paths everywhere)")
        os.chdir(self.cwd)
        for var, value in ((DATA_ENV, self.data_dir), (CACHE_ENV, self.cache_dir)):
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value
        if self.data_digest:
            here = tracks_digest(self.data_dir) if os.path.isdir(self.data_dir) else "absent"
            if here != self.data_digest:
                raise EngineError(f"track files at {self.data_dir} on {socket.gethostname()} "
                                  f"differ from the driver's (digest {here[:12]} vs "
                                  f"{self.data_digest[:12]})")


def guarded(fn: Callable[[Any], Any], context: TaskContext | None, item: Any) -> Any:
    """Run ``fn(item)`` under ``context`` in a worker; an exception becomes a TaskFailure.

    ``context`` None: in the driver itself, whose paths are the context.
    """
    try:
        if context is not None:
            context.apply()
        return fn(item)
    except Exception as exc:  # reported by the driver with the item; the others go on
        return TaskFailure(error=f"{type(exc).__name__}: {exc}",
                           traceback=traceback.format_exc(), host=socket.gethostname())


# --- the engines -------------------------------------------------------------------------

def run_tasks(
    fn: Callable[[Any], Any], items: Sequence[Any], workers: int | None = None,
    engine: Engine | None = None,
    resources: Resources | Callable[[Any], Resources] = Resources(),
) -> Iterator[tuple[int, Any]]:
    """``(index, fn(items[index]) or TaskFailure)`` in order of completion.

    Args:
        fn: a module-level function (workers import it by name).
        items: its arguments, one task each.
        workers: local processes, or CPUs of the local Ray started (default: all cores).
        engine: where to run (default: the local pool).
        resources: per-task request of the ray engine, or a function of the item.

    Use it under ``contextlib.closing`` so that leaving the loop early ends the workers at
    once. Raises KeyboardInterrupt on SIGINT / SIGTERM after cancelling what is left.
    """
    engine = (engine or Engine()).check()
    n = max(1, min(workers or os.cpu_count() or 1, len(items) or 1))
    context = TaskContext.capture()
    if engine.name == "ray":
        return _ray_tasks(fn, items, engine, resources, context, workers)
    return _local_tasks(fn, items, n, context)


def _local_tasks(fn: Callable[[Any], Any], items: Sequence[Any], workers: int,
                 context: TaskContext) -> Iterator[tuple[int, Any]]:
    if workers == 1:  # in this process: its paths are the context already
        for i, item in enumerate(items):
            yield i, _indexed(guarded(fn, None, item), i, item)
        return
    from concurrent.futures.process import BrokenProcessPool

    from crowdnav_mif.pool import map_unordered

    task = functools.partial(guarded, fn, context)
    seen: set[int] = set()
    try:
        with contextlib.closing(map_unordered(task, list(items), workers)) as stream:
            for i, out in stream:
                seen.add(i)
                yield i, _indexed(out, i, items[i])
    except BrokenProcessPool as exc:  # a worker was killed (OOM, kill -9): report, go on
        error = f"BrokenProcessPool: a worker process died mid-grid ({exc}); run it again"
        for i, item in enumerate(items):
            if i not in seen:
                yield i, TaskFailure(error=error, traceback="", host=socket.gethostname(),
                                     index=i, item=item)


def _indexed(out: Any, i: int, item: Any) -> Any:
    return dataclasses.replace(out, index=i, item=item) if isinstance(out, TaskFailure) else out


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")


@contextlib.contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None) -> Iterator[Any]:
    """An open Ray session (this one's if open, else started or joined and shut down after).

    ``address`` None: ``$RAY_ADDRESS`` if set, else a new local Ray of ``num_cpus`` CPUs.

    SIGTERM raises KeyboardInterrupt inside (like Ctrl-C), so the ``finally`` runs.
    """
    ray = require_ray()
    if ray.is_initialized():
        yield ray
        return
    address = address or os.environ.get("RAY_ADDRESS") or None  # Ray's own convention
    kw: dict[str, Any] = {"num_cpus": num_cpus} if address is None else {}
    main = threading.current_thread() is threading.main_thread()
    before = signal.getsignal(signal.SIGTERM) if main else None
    try:
        ray.init(address=address, include_dashboard=False, logging_level="warning",
                 configure_logging=True, **kw)
    except (ConnectionError, ValueError, RuntimeError) as exc:
        raise EngineError(f"cannot start or join Ray at {address or 'local'}: {exc}") from exc
    if main:  # after ray.init, which installs its own (crash-report) SIGTERM handler
        signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        yield ray
    finally:
        with contextlib.suppress(Exception):
            ray.shutdown()
        if main:
            signal.signal(signal.SIGTERM, before)


def _ray_tasks(fn: Callable[[Any], Any], items: Sequence[Any], engine: Engine,
               resources: Resources | Callable[[Any], Resources], context: TaskContext,
               workers: int | None) -> Iterator[tuple[int, Any]]:
    with ray_session(engine.address, workers) as ray:
        gpus = float(ray.cluster_resources().get("GPU", 0))
        remote = ray.remote(max_retries=0)(guarded)
        refs: dict[Any, int] = {}
        for i, item in enumerate(items):
            res = resources(item) if callable(resources) else resources
            ngpu = res.num_gpus or (1.0 if res.gpu_if_present and gpus > 0 else 0.0)
            refs[remote.options(num_cpus=res.num_cpus, num_gpus=ngpu, name=fn.__name__).remote(
                fn, context, item)] = i
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1, timeout=0.5)
                for ref in done:
                    i = refs[ref]
                    yield i, _indexed(_result(ray, ref), i, items[i])
        finally:
            for ref in pending:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)


def _result(ray: Any, ref: Any) -> Any:
    """A task's value; a task Ray itself lost (worker crash, OOM kill) as a TaskFailure."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayError as exc:
        return TaskFailure(error=f"{type(exc).__name__}: {str(exc).splitlines()[0]}",
                           traceback=str(exc), host="")
