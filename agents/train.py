"""Train SB3 PPO (``MultiInputPolicy`` on the env's Dict observation) from an agent config.

One run directory per (setup, density, seed)::

    <out>/<name>-d<density>-s<seed>/
        config.json              resolved config (what `--resume` continues)
        checkpoints/ckpt_<N>_steps.zip   every checkpoint_freq steps, at the end, on Ctrl-C
        eval/evaluations.npz     EvalCallback curve on held-out episodes (fixed seeds)
        best/best_model.zip      best held-out mean return (stamped with metadata)
        final.zip                last weights (stamped with metadata)
        tb/                      TensorBoard logs

Every artefact is written atomically (a temp file renamed into place), so a kill during a
save leaves the previous file, never a half-written one. ``resume`` loads the newest
checkpoint that loads, warning about each newer one that does not, and says what it
resumed from (or that there was nothing).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import signal
import sys
import time
import warnings
import zipfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from crowdnav_mif.agents.artifact import build_metadata, stamp_model, with_metadata
from crowdnav_mif.agents.config import eval_env_config, obs_options, run_name, validate_env_configs
from crowdnav_mif.agents.rollout import EpisodeSeeds, make_env  # noqa: F401  (public here too)
from crowdnav_mif.agents.safe_load import learning_rate_of, policy_class_of, policy_kwargs_of

from crowdnav_mif.io import atomic_write


@dataclass
class TrainResult:
    """What a training run produced.

    Attributes:
        run_dir: the run directory.
        final_model: path of the final (stamped) model zip.
        best_model: path of the best held-out model zip, or None without evaluation.
        timesteps: env steps trained in total (all envs), including resumed ones.
        wall_s: wall time of this call [s].
        steps_per_s: env steps per second of this call (rollouts + updates).
        curve: the EvalCallback curve: [{timesteps, mean_return, success_rate, ...}, ...].
        resumed_from: the checkpoint training continued from, or None.
        notes: what resuming did (resumed from, nothing to resume, invalid files skipped).
        data_source: the crowd trained on ("edinburgh" | "synthetic"; None: not a forum env).
    """

    run_dir: Path
    final_model: Path
    best_model: Path | None
    timesteps: int
    wall_s: float
    steps_per_s: float
    curve: list[dict[str, float]] = field(default_factory=list)
    resumed_from: Path | None = None
    notes: list[str] = field(default_factory=list)
    data_source: str | None = None


class TrainingInterrupted(KeyboardInterrupt):
    """Training stopped by Ctrl-C or SIGTERM after saving a checkpoint (``checkpoint``)."""

    def __init__(self, checkpoint: Path, timesteps: int) -> None:
        super().__init__(f"interrupted at {timesteps} steps; checkpoint saved to {checkpoint} "
                         "(continue with --resume)")
        self.checkpoint, self.timesteps = checkpoint, timesteps


def save_model_atomic(model: Any, path: str | Path,
                      metadata: Mapping[str, Any] | None = None) -> Path:
    """``model.save`` into memory, then an atomic write of ``path`` (never half-written).

    With ``metadata`` the zip carries it (and the digest of its network) as its
    ``crowdnav_mif.json`` entry, so a checkpoint loads pickle-free and verified like a
    final model.
    """
    buf = io.BytesIO()
    model.save(buf)
    blob = buf.getvalue()
    if metadata is not None:
        blob = with_metadata(blob, metadata)
    with atomic_write(path) as fh:
        fh.write(blob)
    return Path(path)


def checkpoint_metadata(config: Mapping[str, Any], timesteps: int) -> dict[str, Any]:
    """What a checkpoint zip records: the run's config, seed and step count."""
    return {"format": 1, "config": dict(config), "seed": int(config["seed"]),
            "timesteps": int(timesteps), "checkpoint": True}


def checkpoint_path(run_dir: Path, timesteps: int) -> Path:
    """``run_dir/checkpoints/ckpt_<timesteps>_steps.zip``."""
    return Path(run_dir) / "checkpoints" / f"ckpt_{int(timesteps)}_steps.zip"


def _atomic_callbacks():
    from stable_baselines3.common.callbacks import BaseCallback

    class AtomicCheckpoint(BaseCallback):
        """SB3's CheckpointCallback, but each zip is written atomically."""

        def __init__(self, save_freq: int, run_dir: Path, config: Mapping[str, Any]) -> None:
            super().__init__()
            self.save_freq, self.run_dir, self.config = save_freq, run_dir, config

        def _on_step(self) -> bool:
            if self.n_calls % self.save_freq == 0:
                n = self.num_timesteps
                save_model_atomic(self.model, checkpoint_path(self.run_dir, n),
                                  checkpoint_metadata(self.config, n))
            return True

    class SaveBest(BaseCallback):
        """``callback_on_new_best``: the best model, written atomically (with metadata)."""

        def __init__(self, path: Path, config: Mapping[str, Any]) -> None:
            super().__init__()
            self.path, self.config = path, config

        def _on_step(self) -> bool:
            n = int(self.model.num_timesteps)
            save_model_atomic(self.model, self.path, checkpoint_metadata(self.config, n))
            return True

    return AtomicCheckpoint, SaveBest


#: ``train.vec_env``: SB3's one process per env, all envs in this process, or
#: ``train.n_workers`` processes each stepping a share of the envs (agents.vec)
VEC_ENVS = ("subproc", "dummy", "sharded")


def _vec_env(config: Mapping[str, Any]):
    from crowdnav_mif.agents.vec import LeanDummyVecEnv, ShardedVecEnv
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    tr = config["train"]
    n = int(tr["n_envs"])
    kind = tr["vec_env"]
    if kind not in VEC_ENVS:
        raise ValueError(f"train.vec_env must be one of {VEC_ENVS}, got '{kind}'")
    cls: Any = LeanDummyVecEnv
    kwargs: dict[str, Any] = {}
    if kind == "subproc" and n > 1:
        cls = SubprocVecEnv
    elif kind == "sharded" and n > 1 and int(tr["n_workers"]) > 1:
        cls, kwargs = ShardedVecEnv, {"n_workers": int(tr["n_workers"])}
    env_fn = partial(make_env, config["env_id"], config["env"], **obs_options(config))
    return make_vec_env(env_fn, n_envs=n, seed=int(config["seed"]), vec_env_cls=cls,
                        vec_env_kwargs=kwargs)


def _eval_callback(config: Mapping[str, Any], run_dir: Path, resume: bool, start: int = 0,
                   notes: list[str] | None = None):
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    notes = notes if notes is not None else []
    tr = config["train"]
    seeds = range(int(tr["eval_seed"]), int(tr["eval_seed"]) + int(tr["n_eval_episodes"]))
    inner = make_env(config["env_id"], eval_env_config(config), seeds=list(seeds),
                     **obs_options(config))
    eval_vec = DummyVecEnv([lambda: Monitor(inner)])
    freq = max(int(tr["eval_freq"]) // int(tr["n_envs"]), 1)

    npz = run_dir / "eval" / "evaluations.npz"
    part = run_dir / "eval" / ".part"  # SB3 writes <part>/evaluations.npz, renamed onto npz

    class HeldOutEval(EvalCallback):
        def _on_step(self) -> bool:
            if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
                inner.rewind()
            ok = super()._on_step()
            if (part / "evaluations.npz").is_file():
                os.replace(part / "evaluations.npz", npz)
            return ok

    _, save_best = _atomic_callbacks()
    cb = HeldOutEval(
        eval_vec, n_eval_episodes=int(tr["n_eval_episodes"]), eval_freq=freq,
        callback_on_new_best=save_best(run_dir / "best" / "best_model.zip", config),
        log_path=str(part), deterministic=True, verbose=0,
    )
    d = _resumed_curve(npz, notes) if resume and npz.is_file() else None
    if d is not None:  # keep the curve across interruptions
        keep = [i for i, t in enumerate(d["timesteps"]) if int(t) <= start]  # after the ckpt
        cb.evaluations_timesteps = [int(d["timesteps"][i]) for i in keep]
        cb.evaluations_results = [list(d["results"][i]) for i in keep]
        cb.evaluations_length = [list(d["ep_lengths"][i]) for i in keep]
        if "successes" in d:
            cb.evaluations_successes = [list(d["successes"][i]) for i in keep]
        if keep:
            cb.best_mean_reward = max(float(np.mean(r)) for r in cb.evaluations_results)
    return cb


def load_evaluations(npz: Path) -> dict[str, np.ndarray]:
    """The arrays of an EvalCallback ``evaluations.npz``; ValueError naming the file if bad."""
    try:
        with np.load(npz, allow_pickle=False) as z:
            d = {k: np.asarray(z[k]) for k in z.files}
        n = len(d["timesteps"])
        for key in ("results", "ep_lengths") + (("successes",) if "successes" in d else ()):
            if len(d[key]) != n:
                raise ValueError(f"'{key}' has {len(d[key])} rows for {n} timesteps")
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f"unreadable evaluations file {npz}: {type(exc).__name__}: {exc}") \
            from None
    return d


def _resumed_curve(npz: Path, notes: list[str]) -> dict[str, np.ndarray] | None:
    """The saved curve, or None (with a note) when the file is unreadable: moved aside."""
    try:
        return load_evaluations(npz)
    except ValueError as exc:
        aside = npz.with_name(f"{npz.name}.corrupt-{int(time.time())}")
        os.replace(npz, aside)
        notes.append(f"warning: {exc}; moved to {aside.name}, the learning curve restarts")
        return None


def checkpoints(run_dir: Path) -> list[Path]:
    """The checkpoints in ``run_dir/checkpoints``, most steps first."""
    found = []
    for p in (Path(run_dir) / "checkpoints").glob("ckpt_*_steps.zip"):
        m = re.search(r"_(\d+)_steps\.zip$", p.name)
        if m:
            found.append((int(m.group(1)), p))
    return [p for _, p in sorted(found, reverse=True)]


def latest_checkpoint(run_dir: Path) -> Path | None:
    """The checkpoint with the most steps in ``run_dir/checkpoints``, or None."""
    found = checkpoints(run_dir)
    return found[0] if found else None


def _resume_model(config: Mapping[str, Any], env: Any, run_dir: Path, tb: str | None,
                  notes: list[str]) -> tuple[Any, Path | None]:
    """The newest checkpoint that loads (each newer one that does not gets a warning).

    Loaded like any policy (:func:`agents.artifact.load_model`: pickle-free, network digest
    checked), with the run's own config rebuilding SB3's serialised entries.
    """
    from crowdnav_mif.agents.artifact import load_model

    for ckpt in checkpoints(run_dir):
        try:
            model, _ = load_model(ckpt, device=config["ppo"]["device"], env=env,
                                  tensorboard_log=tb)
        except Exception as exc:  # noqa: BLE001  (a torn zip raises anything from zipfile to torch)
            notes.append(f"warning: skipping invalid checkpoint {ckpt}: "
                         f"{type(exc).__name__}: {exc}")
            continue
        notes.append(f"resumed from {ckpt} ({int(model.num_timesteps)} steps)")
        return model, ckpt
    had = "no valid checkpoint" if checkpoints(run_dir) else "no checkpoint"
    notes.append(f"--resume: {had} in {run_dir / 'checkpoints'}; starting from 0 steps")
    return None, None


def _build_model(config: Mapping[str, Any], env: Any, run_dir: Path, resume: bool,
                 notes: list[str] | None = None) -> tuple[Any, Path | None]:
    from stable_baselines3 import PPO

    notes = notes if notes is not None else []
    tb = str(run_dir / "tb") if config["train"]["tensorboard"] else None
    if resume:
        model, ckpt = _resume_model(config, env, run_dir, tb, notes)
        if model is not None:
            return model, ckpt
    kw = dict(config["ppo"])
    kw.pop("policy")
    policy = policy_class_of(config)
    kw["learning_rate"] = learning_rate_of(kw.pop("lr_schedule", "constant"), kw["learning_rate"],
                                           kw.pop("lr_final_fraction", 0.0))
    kw["policy_kwargs"] = policy_kwargs_of(config)
    return PPO(policy, env, seed=int(config["seed"]), tensorboard_log=tb, verbose=0, **kw), None


def read_curve(run_dir: Path) -> list[dict[str, float]]:
    """The EvalCallback curve of a run: one dict per evaluation (empty without one)."""
    npz = Path(run_dir) / "eval" / "evaluations.npz"
    if not npz.is_file():
        return []
    d = load_evaluations(npz)
    out = []
    for i, t in enumerate(d["timesteps"]):
        row = {
            "timesteps": int(t),
            "mean_return": float(np.mean(d["results"][i])),
            "mean_length": float(np.mean(d["ep_lengths"][i])),
        }
        if "successes" in d:
            row["success_rate"] = float(np.mean(d["successes"][i]))
        out.append(row)
    return out


def train(
    config: Mapping[str, Any], out_dir: str | Path = "runs", resume: bool = False,
    callback: Callable[..., Any] | None = None, log: Callable[[str], None] | None = None,
    overwrite: bool = False,
) -> TrainResult:
    """Train PPO for ``config["train"]["total_timesteps"]`` env steps (resumable).

    Args:
        config: a resolved agent config (:func:`agents.config.load_agent_config`).
        out_dir: parent of the run directory.
        resume: continue from the newest valid checkpoint of the same run directory if any
            (newer invalid ones are skipped with a warning); the step budget counts the
            steps already done.
        callback: an extra SB3 callback.
        log: where resume notes go as they happen (default: stderr).
        overwrite: replace a run already in the run directory (its models, checkpoints,
            curve and logs are deleted first); without it and without ``resume`` such a
            directory is an error.

    Returns:
        A :class:`TrainResult`; the final and best models carry their metadata.

    Raises:
        TrainingInterrupted: Ctrl-C or SIGTERM; a checkpoint of the steps done was saved.
        RunExistsError: the run directory holds a run, and neither ``resume`` nor
            ``overwrite`` was asked for.
    """
    import torch

    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    validate_env_configs(config)  # in the parent, before any worker starts
    torch.set_num_threads(int(config["train"]["torch_threads"]))
    run_dir = Path(out_dir) / run_name(config)
    claim_run_dir(run_dir, resume, overwrite)
    with atomic_write(run_dir / "config.json", "w") as fh:
        fh.write(json.dumps(config, indent=2, default=str) + "\n")
    tr = config["train"]
    notes: list[str] = []
    env = _vec_env(config)
    data_source = _data_source(env)
    interrupted = False
    try:
        model, ckpt = _build_model(config, env, run_dir, resume, notes)
        checkpoint_cls, _ = _atomic_callbacks()
        if ckpt is None:
            _warm_start(model, config, run_dir, log)
        callbacks: list[Any] = _extra_callbacks(config, run_dir)
        if int(tr["checkpoint_freq"]) > 0:
            callbacks.append(checkpoint_cls(
                max(int(tr["checkpoint_freq"]) // int(tr["n_envs"]), 1), run_dir, config))
        if int(tr["eval_freq"]) > 0:
            callbacks.append(_eval_callback(config, run_dir, ckpt is not None,
                                            int(model.num_timesteps), notes))
        for note in notes:
            log(note)
        if callback is not None:
            callbacks.append(callback)
        start_steps = int(model.num_timesteps)
        remaining = max(int(tr["total_timesteps"]) - start_steps, 0)
        t0 = time.perf_counter()
        if remaining:
            try:
                with warnings.catch_warnings(), _sigterm_as_interrupt():
                    # Subproc training vs Dummy eval env: intended
                    warnings.filterwarnings("ignore", "Training and eval env are not of the same")
                    model.learn(
                        remaining, callback=callbacks, progress_bar=bool(tr["progress_bar"]),
                        reset_num_timesteps=ckpt is None, tb_log_name="PPO",
                    )
            except KeyboardInterrupt:
                interrupted = True
                n = int(model.num_timesteps)
                saved = save_model_atomic(model, checkpoint_path(run_dir, n),
                                          checkpoint_metadata(config, n))
                raise TrainingInterrupted(saved, int(model.num_timesteps)) from None
            # the newest checkpoint is the end: a later --resume with a larger budget
            # continues from here, not from the last periodic checkpoint
            n = int(model.num_timesteps)
            save_model_atomic(model, checkpoint_path(run_dir, n), checkpoint_metadata(config, n))
        wall = time.perf_counter() - t0
    finally:
        if interrupted:  # workers may have died with the Ctrl-C: closing must not hide it
            with contextlib.suppress(Exception):
                env.close()
        else:
            env.close()
    done = int(model.num_timesteps) - start_steps
    final = run_dir / "final.zip"
    save_model_atomic(model, final)
    curve = read_curve(run_dir)
    meta = build_metadata(config, timesteps=int(model.num_timesteps), wall_s=wall, curve=curve,
                          data_source=data_source)
    stamp_model(final, meta)
    best = run_dir / "best" / "best_model.zip"
    if best.is_file():
        at = max(curve, key=lambda r: r["mean_return"])["timesteps"] if curve else None
        stamp_model(best, {**meta, "selected": "best held-out mean return", "selected_at": at})
    return TrainResult(
        run_dir, final, best if best.is_file() else None, int(model.num_timesteps), wall,
        done / wall if wall > 0 else float("nan"), curve, ckpt, notes, data_source,
    )


class RunExistsError(FileExistsError):
    """A training run directory that already holds a run (names it)."""


#: what a run directory holds (docs at the top of this module)
RUN_ENTRIES = ("config.json", "final.zip", "final.json", "checkpoints", "best", "eval", "tb",
               "bc.json", "curriculum.json")


def holds_run(run_dir: Path) -> bool:
    """Whether ``run_dir`` holds a trained model: final, best or a checkpoint.

    A ``config.json`` alone (a start that failed before training) is not a run.
    """
    d = Path(run_dir)
    return ((d / "final.zip").exists() or (d / "best" / "best_model.zip").exists()
            or bool(checkpoints(d)))


def claim_run_dir(run_dir: Path, resume: bool, overwrite: bool) -> None:
    """Create ``run_dir`` for a run: a run already there is resumed, replaced or an error."""
    import shutil

    if holds_run(run_dir) and not resume:
        if not overwrite:
            raise RunExistsError(
                f"{run_dir} already holds a training run; pass --resume to continue it or "
                "--overwrite to replace it")
        for name in RUN_ENTRIES:
            p = run_dir / name
            if p.is_dir():
                shutil.rmtree(p)
            elif p.exists():
                p.unlink()
    run_dir.mkdir(parents=True, exist_ok=True)


def _warm_start(model: Any, config: Mapping[str, Any], run_dir: Path,
                log: Callable[[str], None]) -> None:
    """Behaviour cloning of the planner (agents.bc) when configured; a step-0 checkpoint.

    The checkpoint makes a ``--resume`` after a kill continue from the cloned weights
    instead of cloning again.
    """
    if not config.get("bc"):
        return
    from crowdnav_mif.agents.bc import warm_start

    warm_start(model, config, run_dir, log)
    save_model_atomic(model, checkpoint_path(run_dir, 0), checkpoint_metadata(config, 0))


def _extra_callbacks(config: Mapping[str, Any], run_dir: Path) -> list[Any]:
    """The density curriculum (agents.curriculum) when configured."""
    if not config.get("curriculum"):
        return []
    from crowdnav_mif.agents.curriculum import make_curriculum

    return [make_curriculum(config, run_dir)]


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM raises KeyboardInterrupt (so it checkpoints like Ctrl-C); main thread only."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _data_source(env: Any) -> str | None:
    """The crowd the training envs replayed ("edinburgh" | "synthetic"), None if not a forum env."""
    try:
        return env.get_attr("data_source")[0] if env.has_attr("data_source") else None
    except Exception:  # noqa: BLE001  (workers already gone)
        return None


def judge_convergence(
    curve: Sequence[Mapping[str, float]], window: int = 3, tol: float = 0.05
) -> dict[str, Any]:
    """A plateau test on the held-out success rate of the EvalCallback curve.

    Converged when the mean success of the last ``window`` evaluations differs from that of
    the ``window`` before by at most ``tol`` and is within ``2 * tol`` of the best window
    (the curve has flattened and is not far below its peak). With 50 evaluation episodes
    the standard error of one evaluation is about 0.065, so ``tol`` = 0.05 over windows of
    3 evaluations is about one standard error of a window mean.

    Returns:
        ``{"converged", "last_success", "previous_success", "best_success",
        "best_return_at", "evaluations"}`` (``converged`` is None when the curve is too
        short to tell).
    """
    n = len(curve)
    out: dict[str, Any] = {"evaluations": n, "converged": None, "last_success": math.nan,
                           "previous_success": math.nan, "best_success": math.nan,
                           "best_return_at": None}
    if n == 0:
        return out
    ret = np.array([c["mean_return"] for c in curve])
    suc = np.array([c.get("success_rate", math.nan) for c in curve])
    out["best_return_at"] = int(curve[int(np.argmax(ret))]["timesteps"])
    if n < 2 * window:
        return out
    smooth = np.convolve(suc, np.ones(window) / window, mode="valid")
    last, prev, best = float(smooth[-1]), float(smooth[-1 - window]), float(np.max(smooth))
    out.update(last_success=last, previous_success=prev, best_success=best,
               converged=bool(abs(last - prev) <= tol and best - last <= 2 * tol))
    return out
