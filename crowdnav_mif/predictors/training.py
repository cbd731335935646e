"""Training of the Warp LSTM stages and the LSTM / ILSTM baselines (paper §III-B, §IV).

* WLSTM stage ``p`` (0/25/50/75 % observed): each labelled track ``x_{1:N}`` is split into
  ``t`` observed points (``t = round(p N / 100)``, at least 2; 0 % means the first position and
  the first displacement, i.e. ``t = 2``, paper footnote) and ``T_g = N - t`` remaining
  steps; the ground-truth goal is ``g = x_N``. The input is the nominal full trajectory
  ``[x_{1:t} || ILM(x_t -> g, T_g)]`` and the loss is the mean squared L2 error of the warped
  trajectory against ``x_{1:N}`` over *all* N points, observed part included (§III-B).
* LSTM / ILSTM: each epoch cuts every track at a random step ``t`` in [2, N-1]; the model sees
  the last ``window`` (20, §IV) observed points (ILSTM also the goal ``x_N``) and rolls out
  ``min(horizon, N - t)`` steps closed-loop; loss = mean squared L2 error of the positions.
  Validation uses fixed cuts (seeded), so its loss is comparable between epochs.

Batches group tracks of similar length (little padding) in a seeded random order per epoch
(``default_rng([seed, epoch])``), so a resumed run sees the same batches as an uninterrupted
one. Adam, lr 1e-4 (paper); gradient norm clipped to ``grad_clip``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from crowdnav_mif.data.types import Track
from crowdnav_mif.predictors.ilm import ilm_future
from crowdnav_mif.predictors.nets import DisplacementLSTM, WarpLSTM
from crowdnav_mif.predictors.weights import (
    CheckpointError,
    load_net,
    make_card,
    read_checkpoint,
    save_checkpoint,
)


@dataclass
class TrainConfig:
    """Training hyper-parameters (units in comments)."""

    epochs: int = 20  # maximum epochs
    batch_size: int = 32  # tracks per batch
    lr: float = 1e-4  # Adam learning rate (paper)
    patience: int = 4  # early stopping: epochs without a val improvement
    min_delta: float = 0.0  # [m^2] improvement that counts
    checkpoint_every: int = 1  # [epochs] between last.pt checkpoints
    grad_clip: float | None = 1.0  # max gradient L2 norm (None: off)
    seed: int = 0  # torch init and batch order
    device: str = "cpu"
    window: int = 20  # [steps] LSTM/ILSTM observed window (§IV)
    horizon: int = 50  # [steps] LSTM/ILSTM closed-loop rollout length in training
    max_batches: int | None = None  # cap per epoch (CI-sized runs)
    progress: bool = True  # tqdm bar
    tensorboard: bool = True  # scalars under <out>/tb


@dataclass
class TrainResult:
    """Outcome of :func:`train`."""

    best_path: Path
    last_path: Path
    epochs_run: int
    best_epoch: int
    best_val: float
    metrics: dict[str, float]
    history: list[dict[str, float]] = field(default_factory=list)
    wall_s: float = 0.0
    stopped_early: bool = False


# --- tasks ------------------------------------------------------------------------------


def observed_count(n: int, stage: int) -> int:
    """Observed points for a track of ``n`` points at ``stage`` % (>= 2, <= n - 1)."""
    t = 2 if stage == 0 else int(round(stage / 100.0 * n))
    return int(min(max(t, 2), n - 1))


def _bucketed(lengths: np.ndarray, batch: int, rng: np.random.Generator | None) -> list:
    """Index batches of similar lengths; shuffled (seeded) when ``rng`` is given."""
    n = len(lengths)
    if rng is None:
        order = np.argsort(lengths, kind="stable")
    else:
        perm = rng.permutation(n)
        order = perm[np.argsort(lengths[perm] + rng.uniform(0, 8, n), kind="stable")]
    batches = [order[i : i + batch] for i in range(0, n, batch)]
    if rng is not None:
        batches = [batches[i] for i in rng.permutation(len(batches))]
    return batches


def _pad(arrays: Sequence[np.ndarray], device: str) -> tuple[torch.Tensor, torch.Tensor]:
    lens = np.array([len(a) for a in arrays], np.int64)
    out = np.zeros((len(arrays), int(lens.max()), 2), np.float32)
    for i, a in enumerate(arrays):
        out[i, : len(a)] = a
    return torch.from_numpy(out).to(device), torch.from_numpy(lens).to(device)


class WLSTMTask:
    """Full-trajectory warping at one observed stage (§III-B)."""

    kind = "wlstm"

    def __init__(self, stage: int, train: Sequence[Track], val: Sequence[Track]) -> None:
        if stage not in (0, 25, 50, 75):
            raise ValueError(f"WLSTM stage must be 0, 25, 50 or 75, got {stage}")
        self.stage = stage
        self.data = {"train": self._samples(train), "val": self._samples(val)}

    def _samples(self, tracks: Sequence[Track]) -> list[tuple[np.ndarray, np.ndarray, int]]:
        out = []
        for tr in tracks:
            xy = np.asarray(tr.xy, np.float64)
            if len(xy) < 3:
                continue
            t = observed_count(len(xy), self.stage)
            fut = ilm_future(xy[t - 1], xy[-1:], np.array([len(xy) - t]))[0]
            nom = np.concatenate([xy[:t], fut])
            out.append((nom, xy, t))
        return out

    def make_net(self) -> nn.Module:
        """A fresh WarpLSTM (output layer zero: starts as the ILM)."""
        return WarpLSTM()

    def n_samples(self, split: str) -> int:
        """Number of training samples in ``split``."""
        return len(self.data[split])

    def batches(self, split: str, epoch: int, seed: int, size: int) -> Iterator[dict]:
        """Batches of padded nominal / target trajectories."""
        data = self.data[split]
        rng = np.random.default_rng([seed, epoch]) if split == "train" else None
        lengths = np.array([len(d[1]) for d in data])
        for idx in _bucketed(lengths, size, rng):
            yield {"items": [data[i] for i in idx]}

    def loss(self, net: nn.Module, batch: dict, device: str) -> tuple[torch.Tensor, dict]:
        """Mean squared L2 error over all valid points, plus future-error sums for metrics."""
        items = batch["items"]
        nom, lens = _pad([it[0] for it in items], device)
        tgt, _ = _pad([it[1] for it in items], device)
        pred = net(nom, lens)
        idx = torch.arange(nom.shape[1], device=device)[None, :]
        valid = (idx < lens[:, None]).float()
        sq = ((pred - tgt) ** 2).sum(-1) * valid
        loss = sq.sum() / valid.sum()
        pred = pred.detach()
        t_obs = torch.tensor([it[2] for it in items], device=device)[:, None]
        fut = valid * (idx >= t_obs).float()
        err = torch.sqrt(((pred - tgt) ** 2).sum(-1) + 1e-12) * fut
        nerr = torch.sqrt(((nom - tgt) ** 2).sum(-1)) * fut
        last = (lens - 1)[:, None]
        stats = {
            "n": float(len(items)),
            "sse": float(sq.detach().sum()),
            "points": float(valid.sum()),
            "aoe": float((err.sum(1) / fut.sum(1)).sum()),
            "nominal_aoe": float((nerr.sum(1) / fut.sum(1)).sum()),
            "foe": float(torch.gather(err, 1, last).sum()),
            "moe": float(err.max(1).values.sum()),
        }
        return loss, stats


class RolloutTask:
    """Closed-loop displacement rollouts for the LSTM (``kind="lstm"``) or ILSTM baseline."""

    def __init__(
        self, kind: str, train: Sequence[Track], val: Sequence[Track], window: int = 20,
        horizon: int = 50, seed: int = 0,
    ) -> None:
        if kind not in ("lstm", "ilstm"):
            raise ValueError(f"rollout task kind must be lstm or ilstm, got {kind}")
        self.kind, self.window, self.horizon = kind, int(window), int(horizon)
        self.stage = None
        self.tracks = {
            "train": [np.asarray(t.xy, np.float64) for t in train if t.n >= 3],
            "val": [np.asarray(t.xy, np.float64) for t in val if t.n >= 3],
        }
        rng = np.random.default_rng([seed, 10**6])
        self._val_cuts = [int(rng.integers(2, len(x))) for x in self.tracks["val"]]

    def make_net(self) -> nn.Module:
        """A fresh DisplacementLSTM."""
        return DisplacementLSTM(goal_input=self.kind == "ilstm")

    def n_samples(self, split: str) -> int:
        """Number of tracks in ``split``."""
        return len(self.tracks[split])

    def batches(self, split: str, epoch: int, seed: int, size: int) -> Iterator[dict]:
        """Batches of (history window, future, goal) cuts."""
        xs = self.tracks[split]
        if split == "train":
            rng = np.random.default_rng([seed, epoch])
            cuts = [int(rng.integers(2, len(x))) for x in xs]
        else:
            rng, cuts = None, self._val_cuts
        lengths = np.array([min(self.horizon, len(x) - c) for x, c in zip(xs, cuts, strict=True)])
        for idx in _bucketed(lengths, size, rng):
            yield {
                "hist": [xs[i][max(0, cuts[i] - self.window) : cuts[i]] for i in idx],
                "fut": [xs[i][cuts[i] : cuts[i] + self.horizon] for i in idx],
                "goal": np.stack([xs[i][-1] for i in idx]),
            }

    def loss(self, net: nn.Module, batch: dict, device: str) -> tuple[torch.Tensor, dict]:
        """Mean squared L2 error over the valid future points, plus error sums."""
        hist, hlen = _pad(batch["hist"], device)
        fut, flen = _pad(batch["fut"], device)
        goal = torch.from_numpy(batch["goal"].astype(np.float32)).to(device)
        pred = net(hist, hlen, fut.shape[1], goal if self.kind == "ilstm" else None)
        idx = torch.arange(fut.shape[1], device=device)[None, :]
        valid = (idx < flen[:, None]).float()
        sq = ((pred - fut) ** 2).sum(-1)
        loss = (sq * valid).sum() / valid.sum()
        err = torch.sqrt(sq.detach() + 1e-12) * valid
        stats = {
            "n": float(len(flen)),
            "sse": float((sq.detach() * valid).sum()),
            "points": float(valid.sum()),
            "aoe": float((err.sum(1) / valid.sum(1)).sum()),
            "foe": float(torch.gather(err, 1, (flen - 1)[:, None]).sum()),
            "moe": float(err.max(1).values.sum()),
        }
        return loss, stats


# --- the loop ---------------------------------------------------------------------------


def _evaluate(task, net: nn.Module, cfg: TrainConfig) -> dict[str, float]:
    """Validation metrics of ``net`` on ``task``'s val split.

    ``val_loss``: squared L2 error per point over the whole split [m^2] (the training loss);
    ``val_aoe`` / ``val_foe`` / ``val_moe`` (and ``val_nominal_aoe``, the ILM's, for WLSTM):
    per-track future errors averaged over tracks [m].
    """
    net.eval()
    sums: dict[str, float] = {}
    with torch.no_grad():
        for i, batch in enumerate(task.batches("val", 0, cfg.seed, cfg.batch_size)):
            if cfg.max_batches is not None and i >= cfg.max_batches:
                break
            for k, v in task.loss(net, batch, cfg.device)[1].items():
                sums[k] = sums.get(k, 0.0) + v
    n, sse, points = sums.pop("n", 0.0), sums.pop("sse", 0.0), sums.pop("points", 0.0)
    out = {"val_loss": sse / max(points, 1.0)}
    return {**out, **{f"val_{k}": v / max(n, 1.0) for k, v in sums.items()}}


def _train_epoch(task, net, opt, cfg: TrainConfig, epoch: int) -> float:
    from tqdm.auto import tqdm

    net.train()
    n_batches = math.ceil(task.n_samples("train") / cfg.batch_size)
    if cfg.max_batches is not None:
        n_batches = min(n_batches, cfg.max_batches)
    bar = tqdm(total=n_batches, desc=f"{_label(task)} epoch {epoch}", disable=not cfg.progress,
               leave=False, dynamic_ncols=True)
    total, count = 0.0, 0
    try:
        for i, batch in enumerate(task.batches("train", epoch, cfg.seed, cfg.batch_size)):
            if i >= n_batches:
                break
            loss, _ = task.loss(net, batch, cfg.device)
            if not torch.isfinite(loss):
                raise FloatingPointError(f"{_label(task)}: non-finite loss at epoch {epoch}")
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.grad_clip:
                nn.utils.clip_grad_norm_(net.parameters(), cfg.grad_clip)
            opt.step()
            total, count = total + float(loss.detach()), count + 1
            bar.update(1)
            bar.set_postfix(loss=f"{total / count:.4f}")
    finally:
        bar.close()
    return total / max(count, 1)


def _label(task) -> str:
    return f"wlstm_{task.stage}" if task.kind == "wlstm" else task.kind


def _writer(cfg: TrainConfig, out: Path, start_epoch: int):
    if not cfg.tensorboard:
        return None
    from torch.utils.tensorboard import SummaryWriter

    return SummaryWriter(log_dir=str(out / "tb"), purge_step=start_epoch + 1)


def train(
    task,
    cfg: TrainConfig,
    out_dir: str | Path,
    resume: bool = False,
    card: dict[str, Any] | None = None,
    log=None,
) -> TrainResult:
    """Train ``task`` (a :class:`WLSTMTask` or :class:`RolloutTask`) with early stopping.

    Writes ``<out_dir>/best.pt`` (best-validation weights with the model card, the file to
    ship), ``<out_dir>/last.pt`` (full training state, every ``checkpoint_every`` epochs and on
    Ctrl-C) and TensorBoard scalars under ``<out_dir>/tb``. All writes are atomic.

    Args:
        task: the data and loss.
        cfg: hyper-parameters.
        out_dir: run directory.
        resume: continue from ``<out_dir>/last.pt`` (same batches as an uninterrupted run).
        card: extra model-card fields (days, split, ...).
        log: callable taking one line (default: silent).

    Returns:
        A :class:`TrainResult`; the best weights are in ``best_path``.

    Raises:
        CheckpointError: ``resume`` without a usable ``last.pt`` (the message names it).
        KeyboardInterrupt: after saving ``last.pt``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    log = log or (lambda _msg: None)
    best_path, last_path = out / "best.pt", out / "last.pt"
    torch.manual_seed(cfg.seed)
    net = task.make_net().to(cfg.device)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    st = {"epoch": 0, "best_val": math.inf, "best_epoch": 0, "bad_epochs": 0, "history": [],
          "wall_s": 0.0, "best_metrics": {}}
    if resume:
        st = _restore(last_path, task, net, opt, cfg)
        log(f"resumed {last_path} at epoch {st['epoch']}")
    writer = _writer(cfg, out, st["epoch"])
    card = dict(card or {})
    t0 = time.perf_counter() - st["wall_s"]
    stopped = st["bad_epochs"] >= cfg.patience  # a resumed run that had already stopped

    def save_last(interrupted: bool = False) -> None:
        st["wall_s"] = time.perf_counter() - t0
        extra = {"optimizer": opt.state_dict(), "train_state": _plain(st),
                 "train_config": asdict(cfg), "interrupted": interrupted}
        save_checkpoint(last_path, net, task.kind, task.stage, card, extra)

    try:
        for epoch in range(st["epoch"] + 1, cfg.epochs + 1):
            if stopped:
                break
            train_loss = _train_epoch(task, net, opt, cfg, epoch)
            metrics = _evaluate(task, net, cfg)
            st["epoch"] = epoch
            st["history"].append({"epoch": epoch, "train_loss": train_loss, **metrics})
            _scalars(writer, epoch, train_loss, metrics)
            if metrics["val_loss"] < st["best_val"] - cfg.min_delta:
                st.update(best_val=metrics["val_loss"], best_epoch=epoch, bad_epochs=0,
                          best_metrics=metrics)
                _save_best(best_path, net, task, cfg, card, st, time.perf_counter() - t0)
            else:
                st["bad_epochs"] += 1
            stopped = st["bad_epochs"] >= cfg.patience
            log(f"{_label(task)} epoch {epoch}: train {train_loss:.5f} val "
                f"{metrics['val_loss']:.5f} aoe {metrics['val_aoe']:.4f} "
                f"(best {st['best_val']:.5f} @ {st['best_epoch']}) "
                f"{time.perf_counter() - t0:.0f}s")
            if epoch % cfg.checkpoint_every == 0 or stopped or epoch == cfg.epochs:
                save_last()
            if stopped:
                log(f"{_label(task)}: early stop after {cfg.patience} epochs without improvement")
                break
    except KeyboardInterrupt:
        save_last(interrupted=True)
        log(f"interrupted: state saved to {last_path} (resume with --resume)")
        raise
    finally:
        if writer is not None:
            writer.close()
    if not best_path.is_file():
        _save_best(best_path, net, task, cfg, card, st, time.perf_counter() - t0)
    return TrainResult(best_path, last_path, st["epoch"], st["best_epoch"], st["best_val"],
                       st["best_metrics"], st["history"], time.perf_counter() - t0, stopped)


def _scalars(writer, epoch: int, train_loss: float, metrics: dict[str, float]) -> None:
    if writer is None:
        return
    writer.add_scalar("loss/train", train_loss, epoch)
    for k, v in metrics.items():
        writer.add_scalar(f"val/{k.removeprefix('val_')}", v, epoch)
    writer.flush()


def _save_best(path, net, task, cfg, card, st, wall_s) -> None:
    full = make_card(
        name=_label(task), epochs=st["epoch"], best_epoch=st["best_epoch"],
        metrics=st["best_metrics"], train_config=asdict(cfg), seed=cfg.seed, wall_s=wall_s,
        **card,
    )
    save_checkpoint(path, net, task.kind, task.stage, full)


def _plain(st: dict[str, Any]) -> dict[str, Any]:
    """The training state with floats that torch.load(weights_only) accepts (no inf)."""
    out = dict(st)
    out["best_val"] = float(st["best_val"]) if math.isfinite(st["best_val"]) else None
    return out


def _restore(path: Path, task, net, opt, cfg: TrainConfig) -> dict[str, Any]:
    obj = read_checkpoint(path)
    if "train_state" not in obj:
        raise CheckpointError(f"{path} has no training state (not a last.pt)")
    loaded, _ = load_net(path, task.kind, task.stage, cfg.device)
    net.load_state_dict(loaded.state_dict())
    try:
        opt.load_state_dict(obj["optimizer"])
    except (ValueError, KeyError) as exc:
        raise CheckpointError(f"mismatched optimizer state in {path}: {exc}") from exc
    st = dict(obj["train_state"])
    st["best_val"] = math.inf if st.get("best_val") is None else float(st["best_val"])
    return st


# --- data and whole runs ----------------------------------------------------------------


def load_split(
    data: str | Path | None = None,
    days: Sequence[str] | str | None = None,
    synthetic: bool = False,
    max_tracks: int | None = None,
    seed: int = 0,
):
    """The labelled tracks in the project split (``project_split``) and card fields.

    The split is the environment's: test = every 5th 120 s block of each day (the env's
    held-out pedestrians), val = a seeded 10 % of each day's other tracks, train = the rest.

    Args:
        data: Edinburgh data directory (default ``$CROWDNAV_MIF_DATA``).
        days: day labels (default all found).
        synthetic: use one synthetic day (``generate_day(seed)``) instead of real data.
        max_tracks: keep at most this many train tracks (and a tenth as many val tracks),
            evenly spaced in track-id order (so every day is represented), for quick runs.
        seed: synthetic-day seed (the split seed is always 0, shared by the whole project).

    Returns:
        (Split, dict of model-card fields: days, source, split).
    """
    from crowdnav_mif.data import load_dataset
    from crowdnav_mif.data.splits import PROJECT_SPLIT, project_split
    from crowdnav_mif.data.types import Split

    if synthetic:
        from crowdnav_mif.data.synthetic import generate_day

        ds = generate_day(seed=seed)
    else:
        ds = load_dataset(data, days)
    split = project_split(ds.labelled())
    if max_tracks is not None:
        n_val = max(1, max_tracks // 10)
        split = Split(_spread(split.train, max_tracks), _spread(split.val, n_val), split.test)
    fields = {
        "source": ds.source,
        "days": sorted({t.day for t in split.train}),
        "split": {**PROJECT_SPLIT, "on": "labelled tracks",
                  "seen": "train split only (val for model selection); never the env's "
                          "test blocks", "n_train": len(split.train), "n_val": len(split.val),
                  "n_test": len(split.test), "max_tracks": max_tracks},
    }
    return split, fields


def _spread(items: list, n: int) -> list:
    if len(items) <= n:
        return list(items)
    return [items[i] for i in np.linspace(0, len(items) - 1, n).round().astype(int)]


def make_task(kind: str, stage: int | None, split, cfg: TrainConfig):
    """The task for ``kind`` (``wlstm`` needs ``stage``) on a :class:`Split`."""
    if kind == "wlstm":
        return WLSTMTask(int(stage), split.train, split.val)
    return RolloutTask(kind, split.train, split.val, cfg.window, cfg.horizon, cfg.seed)


def export_weights(best_path: str | Path, weights_dir: str | Path, name: str) -> Path:
    """Copy a ``best.pt`` to ``<weights_dir>/<name>.pt`` and refresh the model cards there."""
    from crowdnav_mif.io import atomic_write
    from crowdnav_mif.predictors.weights import write_model_cards

    read_checkpoint(best_path)  # refuse to ship a corrupt file
    dest = Path(weights_dir) / f"{name}.pt"
    with atomic_write(dest, "wb") as fh:
        fh.write(Path(best_path).read_bytes())
    write_model_cards(Path(weights_dir))
    return dest
