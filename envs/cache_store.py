"""The on-disk forecast cache: one verified folder per (predictor, day, track set, spec).

A cache folder ``cache_dir()/forecasts/<predictor>-<day>-<split>-<key>/`` holds the CSR
arrays of :class:`DayCache` as ``.npy`` files and ``meta.json``. The key hashes the day's
tracks, the forecasted track set (a split's members), the forecast spec, the build schedule
and ``predictor_cache_key(predictor)`` (name, config, weight digests, a plug-in's
identity): any change gives a new folder.

Verified, not trusted: ``meta.json`` records each array file's SHA-256, shape and dtype. On
load (once per day and process) the files are hashed and checked against it, and the
contents are checked for what the observation needs (offsets monotone and consistent, track
indices in range, finite trajectories, probabilities and beliefs in [0, 1], labels in
[-1, 34)). A missing, truncated, bit-flipped or reordered file, missing or unreadable
metadata, or a folder from another format is rebuilt with one :class:`ForecastCacheWarning`
line. Writes are atomic (a temporary folder renamed into place; a broken folder is moved
aside first), and a file lock (``flock``) makes parallel envs build each cache once; the
kernel drops a lock when its holder dies, so a lock left by a killed process is taken over.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from crowdnav_mif.forum import N_INTENTIONS
from crowdnav_mif.io import file_digest, stable_hash
from crowdnav_mif.paths import cache_dir
from crowdnav_mif.predictors import Predictor, predictor_cache_key

from .cache_build import BATCH_PEDS, build_day_cache, per_pedestrian_streams
from .crowd import DayReplay
from .forecast_frame import ForecastFrame, ForecastSpec

CACHE_FORMAT = 2
#: the build schedule (part of the key: with the MIF it changes the random draws)
BUILD = {"schedule": "batched", "concurrency": BATCH_PEDS}
FIELDS = ("offsets", "ped", "traj", "prob", "label", "belief")
#: [m] bound on cached positions (the floor is 15.8 m x 11.9 m; forecasts may overshoot)
POSITION_BOUND = 1.0e4


class ForecastCacheWarning(UserWarning):
    """A cache folder failed verification and is rebuilt."""


class CacheError(RuntimeError):
    """A freshly written cache does not verify (a bug or a failing disk)."""


@dataclass
class DayCache:
    """One day's forecasts in CSR layout over forecast steps (memory-mapped arrays).

    Attributes:
        step0: global step of forecast step 0 (a multiple of the stride).
        offsets: rows of forecast step j are ``offsets[j]:offsets[j+1]``, shape (J+1,).
        ped: day track index of each row, shape (R,), int32.
        traj, prob, label, belief: the :class:`ForecastFrame` fields of each row.
    """

    step0: int
    offsets: np.ndarray
    ped: np.ndarray
    traj: np.ndarray
    prob: np.ndarray
    label: np.ndarray
    belief: np.ndarray

    def row_range(self, j0: int, j1: int) -> tuple[int, int]:
        """Row slice of forecast steps [j0, j1), clipped to the cached range."""
        last = len(self.offsets) - 1
        a, b = min(max(j0, 0), last), min(max(j1, 0), last)
        return int(self.offsets[a]), int(self.offsets[b])

    def frame(self, lo: int, hi: int) -> ForecastFrame:
        """Rows [lo, hi) as an in-memory frame."""
        return ForecastFrame(
            np.array(self.traj[lo:hi]), np.array(self.prob[lo:hi]),
            np.array(self.label[lo:hi]), np.array(self.belief[lo:hi]),
        )


# --- keys and paths ----------------------------------------------------------------------


def day_digest(day: DayReplay) -> str:
    """Hash of a day's tracks (ids, start steps and positions)."""
    h = hashlib.sha256(day.day.encode())
    for t in day.tracks:
        h.update(f"{t.track_id}|{t.start_step}|{t.n}".encode())
        h.update(np.ascontiguousarray(t.xy, np.float64).tobytes())
    return h.hexdigest()


def _members(day: DayReplay, members: np.ndarray | None) -> np.ndarray:
    n = len(day.tracks)
    return np.arange(n) if members is None else np.unique(np.asarray(members, np.int64))


def split_tag(day: DayReplay, members: np.ndarray | None, split: str | None) -> str:
    """Folder label of a track set: ``all`` for every track, else the split's name."""
    m = _members(day, members)
    return "all" if len(m) == len(day.tracks) else (split or "subset")


def cache_key(
    day: DayReplay, predictor: Predictor, spec: ForecastSpec, members: np.ndarray | None = None
) -> str:
    """Hash of the data, the track set, the spec, the build schedule and the predictor key."""
    m = _members(day, members)
    sel = "all" if len(m) == len(day.tracks) else hashlib.sha256(m.tobytes()).hexdigest()
    return stable_hash(CACHE_FORMAT, day_digest(day), sel, asdict(spec), build_of(predictor),
                       predictor_cache_key(predictor))


def build_of(predictor: Predictor) -> dict[str, Any]:
    """The build schedule of ``predictor``'s caches, part of the key.

    :data:`BUILD`, plus ``rng: per-pedestrian`` for a predictor that gets one random stream
    per track (:func:`envs.cache_build.per_pedestrian_streams`).
    """
    if per_pedestrian_streams(predictor):
        return {**BUILD, "rng": "per-pedestrian"}
    return dict(BUILD)


def cache_path(
    day: DayReplay, predictor: Predictor, spec: ForecastSpec, members: np.ndarray | None = None,
    split: str | None = None,
) -> Path:
    """Folder of a day's cache for this predictor, track set and spec."""
    key = cache_key(day, predictor, spec, members)
    tag = split_tag(day, members, split)
    return forecasts_dir() / f"{predictor.name}-{day.day}-{tag}-{key[:24]}"


def forecasts_dir() -> Path:
    """``cache_dir()/forecasts``."""
    return cache_dir() / "forecasts"


# --- load, verify, build -----------------------------------------------------------------

ProgressArg = bool | Callable[[int], None]


def load_or_build(
    day: DayReplay,
    predictor: Predictor,
    spec: ForecastSpec,
    members: np.ndarray | None = None,
    split: str | None = None,
    progress: ProgressArg = True,
) -> DayCache:
    """Load and verify the day's cache; build and write it (atomically) when missing or bad.

    Args:
        day: the day's tracks.
        predictor: the predictor (its ``predictor_cache_key`` is part of the key).
        spec: the forecast spec.
        members: track indices of the day to forecast (a split's members; default all).
        split: the split's name, for the folder label and messages.
        progress: True: print one line naming the build and a tqdm bar with ETA on stderr;
            False: silent; a callable: called with the track points consumed.
    """
    path = cache_path(day, predictor, spec, members, split)
    cache, _ = verify(path)
    if cache is not None:
        return cache
    with build_lock(path):  # parallel envs (SubprocVecEnv) build each cache once
        cache, problem = verify(path)  # another process may have built it meanwhile
        if cache is not None:
            return cache
        if problem != "missing":
            warnings.warn(f"forecast cache {path}: {problem}; rebuilding", ForecastCacheWarning,
                          stacklevel=2)
        m = _members(day, members)
        t0, c0 = time.perf_counter(), time.process_time()
        with (_progress(progress, day, m, predictor, split_tag(day, members, split), path) as cb,
              _one_torch_thread()):
            arrays = build_day_cache(day, predictor, spec, m, progress=cb)
        meta = {
            "format": CACHE_FORMAT, "key": cache_key(day, predictor, spec, members),
            "day": day.day, "split": split_tag(day, members, split), "n_tracks": len(m),
            "points": int(sum(day.tracks[k].n for k in m.tolist())), "spec": asdict(spec),
            "build": {**build_of(predictor), "seconds": round(time.perf_counter() - t0, 3),
                      "cpu_seconds": round(time.process_time() - c0, 3)},
            "predictor": predictor_cache_key(predictor),
        }
        write_atomic(path, arrays, meta)
    cache, problem = verify(path)
    if cache is None:
        raise CacheError(f"forecast cache {path} does not verify after writing: {problem}")
    return cache


#: caches verified in this process, by folder, with the files' (inode, size, mtime)
_VERIFIED: dict[str, tuple[tuple, DayCache]] = {}


def _signature(path: Path) -> tuple:
    out = []
    for name in ("meta.json", *(f"{f}.npy" for f in FIELDS)):
        try:
            st = (path / name).stat()
            out.append((st.st_ino, st.st_size, st.st_mtime_ns))
        except OSError:
            out.append(None)
    return tuple(out)


def verify(path: Path) -> tuple[DayCache | None, str]:
    """The cache at ``path`` if it verifies, else None and the first problem found.

    Hashing runs once per folder and process (many envs of one process share the result)
    and again whenever a file changed.
    """
    if not path.exists():
        return None, "missing"
    sig = _signature(path)
    hit = _VERIFIED.get(str(path))
    if hit is not None and hit[0] == sig:
        return hit[1], ""
    cache, problem = _verify_files(path)
    if cache is None:
        _VERIFIED.pop(str(path), None)
    else:
        _VERIFIED[str(path)] = (sig, cache)
    return cache, problem


def _verify_files(path: Path) -> tuple[DayCache | None, str]:
    try:
        meta = json.loads((path / "meta.json").read_text())
        recs, step0 = meta["arrays"], int(meta["step0"])
    except (OSError, ValueError, KeyError, TypeError):
        return None, "metadata missing or unreadable"
    if meta.get("format") != CACHE_FORMAT:
        return None, f"format {meta.get('format')!r}, expected {CACHE_FORMAT}"
    if meta.get("meta_sha256") != meta_digest(meta):  # step0 and the records are trusted
        return None, "metadata checksum mismatch"
    try:
        arrs = {f: _load_array(path, f, recs[f]) for f in FIELDS}
        _check_contents(arrs)
    except FileNotFoundError as exc:
        return None, f"missing file {Path(exc.filename or '?').name}"
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return None, str(exc) or type(exc).__name__
    return DayCache(step0=step0, **arrs), ""


def meta_digest(meta: dict[str, Any]) -> str:
    """SHA-256 of the metadata without its own digest (canonical JSON)."""
    body = {k: v for k, v in meta.items() if k != "meta_sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def _load_array(path: Path, field: str, rec: dict[str, Any]) -> np.ndarray:
    f = path / f"{field}.npy"
    if file_digest(f) != rec["sha256"]:
        raise ValueError(f"{f.name}: checksum mismatch")
    a = np.load(f, mmap_mode="r", allow_pickle=False)
    if list(a.shape) != list(rec["shape"]) or str(a.dtype) != rec["dtype"]:
        raise ValueError(f"{f.name}: shape/dtype {a.shape} {a.dtype}, expected "
                         f"{tuple(rec['shape'])} {rec['dtype']}")
    return a


def _check_contents(a: dict[str, np.ndarray]) -> None:
    """What the observation relies on; raises ValueError naming the first violation."""
    off, r = a["offsets"], len(a["ped"])
    if len(off) == 0 or off[0] != 0 or off[-1] != r or np.any(np.diff(off) < 0):
        raise ValueError("offsets are not a CSR index of the rows")
    if any(len(a[f]) != r for f in ("traj", "prob", "label", "belief")):
        raise ValueError("arrays have different row counts")
    if r and (a["ped"].min() < 0):
        raise ValueError("negative track index")
    traj, prob, belief = (np.asarray(a[f]) for f in ("traj", "prob", "belief"))
    if not np.all(np.abs(traj) <= POSITION_BOUND):  # False for NaN
        raise ValueError("trajectories are not finite or out of bounds")
    for name, x in (("probabilities", prob), ("beliefs", belief)):
        if not np.all((x >= 0.0) & (x <= 1.0)):
            raise ValueError(f"{name} outside [0, 1] or NaN")
    if r and not np.all(prob.sum(1) <= 1.0 + 1e-4):
        raise ValueError("probabilities of a row sum to more than 1")
    label = np.asarray(a["label"])
    if not np.all((label >= -1) & (label < N_INTENTIONS)):
        raise ValueError("intention labels outside [-1, 34)")


def write_atomic(path: Path, arrays: dict[str, Any], meta: dict[str, Any]) -> None:
    """Write arrays and ``meta.json`` (with digests) into a temp folder, then rename it in.

    A broken folder already at ``path`` (the caller holds the build lock and found it bad)
    is moved aside first.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    try:
        recs = {}
        for f in FIELDS:
            a = np.ascontiguousarray(arrays[f])
            np.save(tmp / f"{f}.npy", a, allow_pickle=False)
            recs[f] = {"sha256": file_digest(tmp / f"{f}.npy"), "shape": list(a.shape),
                       "dtype": str(a.dtype)}
        meta = {**meta, "step0": int(arrays["step0"]), "arrays": recs}
        meta = json.loads(json.dumps(meta, sort_keys=True, default=str))
        meta["meta_sha256"] = meta_digest(meta)
        (tmp / "meta.json").write_text(json.dumps(meta, sort_keys=True))
        _replace_dir(tmp, path)
    except OSError as exc:  # a full disk or a file over ulimit -f: name the cache
        raise OSError(exc.errno, f"cannot write forecast cache {path}: {exc.strerror or exc}") \
            from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _replace_dir(tmp: Path, path: Path) -> None:
    if path.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{path.name}.old.", dir=path.parent))
        os.replace(path, old / "x")
        shutil.rmtree(old, ignore_errors=True)
    try:
        os.replace(tmp, path)
    except OSError:  # no flock (Windows): another process finished the same cache first
        if not (path / "meta.json").is_file():
            raise


@contextlib.contextmanager
def build_lock(path: Path, announce: bool = True) -> Iterator[None]:
    """An exclusive advisory lock beside ``path`` (blocks while another process builds).

    ``flock`` locks belong to the open file, so the kernel releases them when the holder
    exits or is killed: a lock file left by a dead process is simply taken over. The holder
    writes its pid into the file, named in the one line printed while waiting.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.parent / f".{path.name}.lock", "a+") as fh:
        try:
            import fcntl
        except ImportError:  # no flock (Windows): builds may duplicate, writes stay atomic
            yield
            return
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = fh.read().strip() or "?"
            if announce:
                print(f"crowdnav-mif: waiting for process {holder} building {path.name}",
                      file=sys.stderr, flush=True)
            fcntl.flock(fh, fcntl.LOCK_EX)
        fh.seek(0)
        fh.truncate()
        fh.write(str(os.getpid()))
        fh.flush()
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


@contextlib.contextmanager
def _one_torch_thread() -> Iterator[None]:
    """One torch thread while building (restored after).

    The build's LSTM batches are small; on a shared machine a second thread mostly spins:
    MIF-WLSTM with ``goal_slots = filter_goal_slots = 1`` on 06Sep's test split cost 81 ms
    CPU per point with torch's default 2 threads under load, 4.5 ms with one.
    """
    torch = sys.modules.get("torch")  # only if a predictor loaded it
    if torch is None:
        yield
        return
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(n)


@contextlib.contextmanager
def _progress(
    progress: ProgressArg, day: DayReplay, members: np.ndarray, predictor: Predictor, tag: str,
    path: Path,
) -> Iterator[Callable[[int], None] | None]:
    """The build's progress callback: a tqdm bar (stderr) with a one-line announcement."""
    if callable(progress):
        yield progress
        return
    if not progress:
        yield None
        return
    from tqdm import tqdm

    points = int(sum(day.tracks[k].n for k in members.tolist()))
    print(f"crowdnav-mif: building forecast cache {predictor.name} {day.day} {tag} "
          f"({len(members)} tracks, {points:,} points) in {path}", file=sys.stderr, flush=True)
    bar = tqdm(total=points, desc=f"{predictor.name} {day.day}", unit="pt", unit_scale=True,
               file=sys.stderr, mininterval=1.0 if sys.stderr.isatty() else 30.0)
    try:
        yield bar.update
    finally:
        bar.close()


# --- listing and clearing ----------------------------------------------------------------


def list_caches(verify_files: bool = False) -> list[dict[str, Any]]:
    """One record per cache folder: predictor, day, split, rows, MB, build seconds, status."""
    root = forecasts_dir()
    out = []
    for p in sorted(root.iterdir()) if root.is_dir() else []:
        if p.name.startswith(".") or not p.is_dir():
            continue
        rec: dict[str, Any] = {"name": p.name, "key": p.name.rsplit("-", 1)[-1][:8],
                               "path": str(p)}
        try:
            meta = json.loads((p / "meta.json").read_text())
            rec.update(predictor=meta["predictor"].get("name"), day=meta["day"])
            if meta.get("format") != CACHE_FORMAT:
                status = f"format {meta.get('format', 1)}, not loaded (expected {CACHE_FORMAT})"
            else:
                rec.update(split=meta.get("split"), tracks=meta.get("n_tracks"),
                           points=meta.get("points"), rows=meta["arrays"]["ped"]["shape"][0],
                           build_s=meta.get("build", {}).get("seconds"))
                status = "ok"
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            status = "metadata missing or unreadable"
        if verify_files and status == "ok":
            status = verify(p)[1] or "verified"
        rec["mb"] = round(sum(f.stat().st_size for f in p.iterdir()) / 2**20, 2)
        rec["status"] = status
        out.append(rec)
    return out


def clear_caches(predictor: str | None = None, days: list[str] | None = None) -> list[str]:
    """Remove cache folders (and stale temp folders and lock files) matching the filters."""
    root = forecasts_dir()
    removed = []
    for p in sorted(root.iterdir()) if root.is_dir() else []:
        name = p.name.lstrip(".")
        if predictor and not name.startswith(f"{predictor}-"):
            continue
        if days and not any(f"-{d}-" in name for d in days):
            continue
        if p.is_dir():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)
        removed.append(p.name)
    return removed
