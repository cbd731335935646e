"""Building the forecast caches of an env config up front, one (day, split) per job.

:func:`plan_jobs` makes the env of each requested split (so spec, predictor and track sets
are exactly those its episodes load) and lists one :class:`CacheJob` per day;
:func:`run_jobs` builds the missing ones, busiest first, in ``workers`` processes, with one
tqdm bar over all track points (stderr). Behind ``crowdnav-mif cache build``.

With ``engine=Engine("ray")`` (:mod:`crowdnav_mif.engine`) each job is one Ray task. A job
carries its day's tracks, the predictor's name and config and the cache path the driver
computed; the worker builds with the same :func:`envs.cache_store.load_or_build` (file
lock, atomic rename) into ``$CROWDNAV_MIF_CACHE/forecasts`` of the driver, which therefore
must be a filesystem every worker shares at the same path. The driver verifies each cache
as it arrives, so a worker that wrote elsewhere fails its job; failed jobs are reported
together after the others finished (:class:`crowdnav_mif.engine.GridError`).
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from crowdnav_mif.engine import Engine, GridError, TaskFailure, run_tasks

from .cache_store import cache_path, load_or_build, verify
from .crowd import DayReplay
from .forecast_frame import ForecastSpec


@dataclass
class CacheJob:
    """One day's cache for one split.

    Attributes:
        day: the day's tracks. members: track indices of the split. split: its name.
        predictor, predictor_config: ``make_predictor`` arguments. spec: the forecast spec.
        path: the cache folder. points: track points to forecast.
    """

    day: DayReplay
    members: np.ndarray
    split: str
    predictor: str
    predictor_config: dict[str, Any]
    spec: ForecastSpec
    path: Path
    points: int

    def describe(self) -> dict[str, Any]:
        """Plain fields for tables and JSON."""
        return {"predictor": self.predictor, "day": self.day.day, "split": self.split,
                "tracks": len(self.members), "points": self.points, "path": str(self.path)}


def plan_jobs(
    env_config: dict[str, Any], splits: Sequence[str], days: Sequence[str] | None = None
) -> list[CacheJob]:
    """The cache jobs of ``env_config`` for ``splits`` (and only ``days``, if given).

    Raises:
        ValueError: the config does not use cached forecasts, or an unknown day.
    """
    from .crowdnav_env import CrowdNavForumEnv
    from .episode import forecast_predictor_config
    from .forecast_cache import CachedSource

    jobs: list[CacheJob] = []
    for split in splits:
        env = CrowdNavForumEnv({**env_config, "split": split})
        src, obs = env.forecaster, env.config["observation"]
        if not isinstance(src, CachedSource):
            raise ValueError(
                f"predictor '{obs['predictor']}' (forecast_mode '{obs['forecast_mode']}', crowd "
                f"'{env.crowd_source.source}') does not use the forecast cache"
            )
        labels = [d.day for d in env.crowd_source.days]
        unknown = sorted(set(days or ()) - set(labels))
        if unknown:
            raise ValueError(f"no day '{unknown[0]}' in the data (found {', '.join(labels)})")
        members = src.members or {}
        for day in env.crowd_source.days:
            if days and day.day not in days:
                continue
            m = members[day.day]
            jobs.append(CacheJob(
                day=day, members=m, split=split, predictor=obs["predictor"],
                predictor_config=forecast_predictor_config(obs, env.spec_f.top_n),
                spec=env.spec_f,
                path=cache_path(day, src.predictor, env.spec_f, m, split),
                points=int(sum(day.tracks[k].n for k in m.tolist())),
            ))
    return jobs


def run_jobs(
    jobs: Sequence[CacheJob], workers: int = 1, progress: bool = True,
    log: Callable[[str], None] | None = None, engine: Engine | None = None,
) -> list[dict[str, Any]]:
    """Build the jobs' caches that do not verify yet; one result row per job.

    Rows: the job's fields plus ``built`` (False: a valid cache was there), ``seconds`` and
    ``cpu_s`` (wall and CPU time of the build in its worker; on a shared machine CPU time is
    the load-independent figure) and both per track point.

    Raises:
        GridError: on the ray engine, some jobs failed (the others were built).
    """
    engine = (engine or Engine()).check()
    rows: dict[int, dict[str, Any]] = {}
    todo = []
    for i, job in enumerate(jobs):
        if verify(job.path)[0] is not None:
            rows[i] = {**job.describe(), "built": False, "seconds": 0.0, "cpu_s": 0.0,
                       "ms_per_point": None, "cpu_ms_per_point": None}
        else:
            todo.append(i)
    todo.sort(key=lambda i: -jobs[i].points)  # busiest first: the last job is a short one
    say = log or (lambda s: None)
    for i in todo:
        j = jobs[i]
        say(f"build {j.predictor} {j.day.day} {j.split}: {len(j.members)} tracks, "
            f"{j.points:,} points -> {j.path}")
    total = sum(jobs[i].points for i in todo)
    bar = _bar(total, progress)
    try:
        if engine.name != "local":
            done = _run_engine([jobs[i] for i in todo], workers, engine, bar)
        elif workers <= 1 or len(todo) <= 1:
            done = _run_here([jobs[i] for i in todo], bar)
        else:
            done = _run_pool([jobs[i] for i in todo], workers, bar)
    finally:
        if bar is not None:
            bar.close()
    for i, r in zip(todo, done, strict=True):
        rows[i] = {**jobs[i].describe(), "built": True, **r}
    return [rows[i] for i in range(len(jobs))]


def _bar(total: int, progress: bool) -> Any:
    if not progress or total == 0:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc="forecast cache", unit="pt", unit_scale=True, file=sys.stderr,
                mininterval=1.0 if sys.stderr.isatty() else 30.0, smoothing=0.05)


def build_job(job: CacheJob, progress: Callable[[int], None] | bool = False) -> dict[str, Any]:
    """Build one job's cache in this process (predictor made from its name and config)."""
    from crowdnav_mif.predictors import make_predictor

    predictor = make_predictor(job.predictor, **job.predictor_config)
    path = cache_path(job.day, predictor, job.spec, job.members, job.split)
    if path != job.path:
        raise RuntimeError(f"cache key differs between processes: {path} vs {job.path}")
    t0, c0 = time.perf_counter(), time.process_time()
    load_or_build(job.day, predictor, job.spec, job.members, job.split, progress)
    sec, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"seconds": round(sec, 1), "cpu_s": round(cpu, 1),
            "ms_per_point": round(1e3 * sec / max(job.points, 1), 3),
            "cpu_ms_per_point": round(1e3 * cpu / max(job.points, 1), 3)}


def _run_here(jobs: list[CacheJob], bar: Any) -> list[dict[str, Any]]:
    _one_torch_thread()  # as in the workers: on a shared machine extra threads only spin
    out = []
    for job in jobs:
        out.append(build_job(job, bar.update if bar is not None else False))
        _report(bar, job, out[-1])
    return out


def _report(bar: Any, job: CacheJob, row: dict[str, Any]) -> None:
    msg = (f"built {job.predictor} {job.day.day} {job.split}: {row['seconds']:.1f} s wall, "
           f"{row['cpu_s']:.1f} s CPU, {row['cpu_ms_per_point']:.2f} ms CPU per point")
    if bar is not None:
        bar.write(msg, file=sys.stderr)


# --- engine tasks (Ray) -----------------------------------------------------------------

def engine_job(job: CacheJob) -> dict[str, Any]:
    """:func:`build_job` as an engine task: one torch thread, no per-point progress."""
    with contextlib.suppress(ImportError):
        import torch

        torch.set_num_threads(1)
    return build_job(job)


def _run_engine(jobs: list[CacheJob], workers: int, engine: Engine,
                bar: Any) -> list[dict[str, Any]]:
    """Jobs as engine tasks; the bar advances by a job's points when its cache arrives."""
    results: dict[int, dict[str, Any]] = {}
    failures: list[TaskFailure] = []
    with contextlib.closing(run_tasks(engine_job, jobs, workers, engine)) as stream:
        for i, row in stream:
            job = jobs[i]
            if not isinstance(row, TaskFailure) and verify(job.path)[0] is None:
                row = TaskFailure(error=f"the cache built for {job.day.day} {job.split} is not "
                                  f"valid at {job.path} on the driver (a shared filesystem?)",
                                  traceback="", host="", index=i, item=job)
            if isinstance(row, TaskFailure):
                failures.append(row)
                continue
            results[i] = row
            if bar is not None:
                bar.update(job.points)
            _report(bar, job, row)
    if failures:
        raise GridError(failures, len(jobs), describe=_describe_job)
    return [results[i] for i in range(len(jobs))]


def _describe_job(job: CacheJob) -> str:
    return f"{job.predictor} {job.day.day} {job.split}"


# --- worker processes --------------------------------------------------------------------

_COUNTER: Any = None


def _one_torch_thread() -> None:
    torch = sys.modules.get("torch")  # only if a predictor loaded it
    if torch is not None:
        torch.set_num_threads(1)


def _init_worker(counter: Any, parent: int) -> None:
    """Worker setup: one torch thread, a shared point counter, exit when the parent dies."""
    global _COUNTER
    _COUNTER = counter
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass

    def watch() -> None:
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(1.0)

    threading.Thread(target=watch, daemon=True).start()


class _Counter:
    """Adds track points to the shared counter at most twice a second."""

    def __init__(self) -> None:
        self.n, self.t = 0, time.monotonic()

    def __call__(self, k: int) -> None:
        self.n += k
        if time.monotonic() - self.t > 0.5:
            self.flush()

    def flush(self) -> None:
        with _COUNTER.get_lock():
            _COUNTER.value += self.n
        self.n, self.t = 0, time.monotonic()


def _worker_job(job: CacheJob) -> dict[str, Any]:
    cb = _Counter()
    try:
        return build_job(job, cb)
    finally:
        cb.flush()


def _run_pool(jobs: list[CacheJob], workers: int, bar: Any) -> list[dict[str, Any]]:
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = mp.get_context("spawn")  # no forked torch / lock state in the workers
    counter = ctx.Value("q", 0)
    pool = ProcessPoolExecutor(min(workers, len(jobs)), mp_context=ctx,
                               initializer=_init_worker, initargs=(counter, os.getpid()))
    seen, results = 0, {}
    try:
        futs = {pool.submit(_worker_job, j): i for i, j in enumerate(jobs)}
        pending = set(futs)
        while pending:
            finished, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            seen = _advance(bar, counter, seen)
            for f in finished:
                i = futs[f]
                results[i] = f.result()  # re-raises a worker's error
                _report(bar, jobs[i], results[i])
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    _advance(bar, counter, seen)
    return [results[i] for i in range(len(jobs))]


def _advance(bar: Any, counter: Any, seen: int) -> int:
    now = int(counter.value)
    if bar is not None and now > seen:
        bar.update(now - seen)
    return now
