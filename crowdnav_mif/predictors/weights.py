"""Checkpoints of the learned predictors, with a model card, and the shipped weights.

A checkpoint is one ``torch.save`` file holding plain data only (loaded with
``weights_only=True``)::

    {"format": "crowdnav-mif-checkpoint/1", "kind": "wlstm" | "lstm" | "ilstm",
     "stage": 0 | 25 | 50 | 75 | None, "config": net.config(), "state_dict": {...},
     "state_sha256": "<hex>", "card": {...}}

The card records days, split, epochs, config, metrics, git revision and seed (see
:func:`make_card`). Shipped weights live in ``crowdnav_mif/weights/`` as ``<name>.pt`` with
names ``wlstm_0``, ``wlstm_25``, ``wlstm_50``, ``wlstm_75``, ``lstm``, ``ilstm``, beside
``model_card.json`` / ``model_card.md`` that collect every card. A missing, corrupt or
mismatched file raises :class:`CheckpointError` naming the file.

Weights are verified, not trusted: :func:`load_net` compares each file's SHA-256 with the
``sha256`` that ``model_card.json`` in the same directory records for it
(:func:`write_model_cards` writes it, so re-shipping with it keeps the check passing). In
the shipped directory a file must be in the card; elsewhere files the card lists are checked.
Each checkpoint also stores ``state_sha256``, a digest of its tensors taken at save time and
checked on load, card or no card, so bit flips inside the weights fail even where no card
is; a file without it is refused, and so is one with a NaN or infinite weight.
"""

from __future__ import annotations

import datetime as _dt
import io
import json
import os
from pathlib import Path
from typing import Any

import torch
from torch import nn

from crowdnav_mif.io import atomic_write, file_digest
from crowdnav_mif.io import git_revision as _git_revision
from crowdnav_mif.predictors.nets import build_net

FORMAT = "crowdnav-mif-checkpoint/1"
CARD_FILE = "model_card.json"
#: directory of the shipped weights
WEIGHTS_DIR: Path = Path(__file__).resolve().parent.parent / "weights"
#: observed percentages of the four WLSTM stage models (§IV-D)
WLSTM_STAGES: tuple[int, ...] = (0, 25, 50, 75)
SHIPPED: tuple[str, ...] = tuple(f"wlstm_{s}" for s in WLSTM_STAGES) + ("lstm", "ilstm")


class CheckpointError(ValueError):
    """A checkpoint is missing, corrupt, or does not match what was asked for."""


def weights_path(name_or_path: str | os.PathLike[str], weights_dir: Path | None = None) -> Path:
    """Resolve a shipped name (``"wlstm_25"``) or a file path to a ``.pt`` path."""
    p = Path(name_or_path)
    if p.suffix == ".pt" or p.parent != Path("."):
        return p
    return Path(weights_dir or WEIGHTS_DIR) / f"{p.name}.pt"


def git_revision() -> str:
    """``git describe``-like revision of the source tree ("unknown" outside a checkout)."""
    return _git_revision(short=12)


def make_card(**fields: Any) -> dict[str, Any]:
    """A JSON-clean model card; adds ``git_revision``, ``torch`` and ``created`` [UTC]."""
    card = {
        "git_revision": git_revision(),
        "torch": torch.__version__,
        "created": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        **fields,
    }
    return json.loads(json.dumps(card, default=_json_default))


def _json_default(obj: Any) -> Any:
    if hasattr(obj, "item"):
        return obj.item()
    if hasattr(obj, "tolist"):
        return obj.tolist()
    return str(obj)


def save_checkpoint(
    path: str | os.PathLike[str],
    net: nn.Module,
    kind: str,
    stage: int | None = None,
    card: dict[str, Any] | None = None,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write ``net`` (and optional training state ``extra``) atomically to ``path``.

    Args:
        path: output ``.pt`` file.
        net: a module from :mod:`.nets` (has ``config()``).
        kind: ``"wlstm"``, ``"lstm"`` or ``"ilstm"``.
        stage: WLSTM observed percentage, else None.
        card: model card (see :func:`make_card`).
        extra: more plain entries (optimizer state, epoch, ...) for training checkpoints.
    """
    state = {k: v.detach().cpu() for k, v in net.state_dict().items()}
    obj = {
        "format": FORMAT,
        "kind": kind,
        "stage": stage,
        "config": net.config(),
        "state_dict": state,
        "state_sha256": state_digest(state),
        "card": card or {},
        **(extra or {}),
    }
    buf = io.BytesIO()
    torch.save(obj, buf)
    with atomic_write(path, "wb") as fh:
        fh.write(buf.getvalue())
    return Path(path)


def state_digest(state: dict[str, torch.Tensor]) -> str:
    """SHA-256 over a state dict's names, dtypes, shapes and bytes (checked on load)."""
    import hashlib

    h = hashlib.sha256()
    for k in sorted(state):
        t = state[k].detach().cpu().contiguous()
        h.update(f"{k}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def read_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Load a checkpoint's raw dict; raise :class:`CheckpointError` naming the file."""
    p = Path(path)
    if not p.is_file():
        raise CheckpointError(
            f"checkpoint not found: {p} (train it with `crowdnav-mif train-wlstm/-lstm/-ilstm`"
            " or reinstall the package to get the shipped weights)"
        )
    try:
        obj = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for truncated/garbage files
        text = " ".join(str(exc).split())[:300]  # torch's messages span many lines
        raise CheckpointError(f"corrupt checkpoint {p}: {type(exc).__name__}: {text}") from None
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        fmt = obj.get("format") if isinstance(obj, dict) else type(obj).__name__
        raise CheckpointError(f"{p} is not a crowdnav-mif checkpoint (format {fmt!r})")
    return obj


def load_net(
    path: str | os.PathLike[str], kind: str, stage: int | None = None, device: str = "cpu"
) -> tuple[nn.Module, dict[str, Any]]:
    """Build the network stored in ``path`` and check that it is the ``kind``/``stage`` asked.

    Returns:
        (network in eval mode on ``device``, the checkpoint dict without the state dict).

    Raises:
        CheckpointError: missing, corrupt, wrong kind or stage, or weights that do not fit
            the stored config; the message names the file.
    """
    p = Path(path)
    digest = verify_digest(p)
    obj = read_checkpoint(p)
    if obj.get("kind") != kind:
        raise CheckpointError(f"{p} holds a '{obj.get('kind')}' model, expected '{kind}'")
    if stage is not None and obj.get("stage") != stage:
        raise CheckpointError(f"{p} holds WLSTM stage {obj.get('stage')}, expected {stage}")
    check_state(p, obj)
    try:
        net = build_net(kind, obj.get("config"))
        net.load_state_dict(obj["state_dict"], strict=True)
    except (RuntimeError, TypeError, ValueError, KeyError) as exc:
        raise CheckpointError(f"mismatched checkpoint {p}: {exc}") from exc
    meta = {k: v for k, v in obj.items() if k != "state_dict"}
    meta["path"], meta["sha256"] = str(p), digest
    return net.to(device).eval(), meta


def check_state(p: Path, obj: dict[str, Any]) -> None:
    """The checkpoint's tensors match the ``state_sha256`` it carries and are finite.

    Raises:
        CheckpointError: no digest (saved before digests: re-save it with
            :func:`reship`), a digest mismatch, or a NaN/inf weight; names the file.
    """
    want = obj.get("state_sha256")
    if not isinstance(want, str):
        raise CheckpointError(f"unverifiable checkpoint {p}: it carries no state_sha256 "
                              "digest of its tensors (re-save it with weights.reship)")
    state = obj.get("state_dict")
    try:
        got = state_digest(state)  # type: ignore[arg-type]
    except (KeyError, TypeError, AttributeError, RuntimeError) as exc:
        raise CheckpointError(f"mismatched checkpoint {p}: {exc}") from None
    if got != want:
        raise CheckpointError(f"corrupt checkpoint {p}: the weights' digest does not match "
                              "the one stored at save time")
    for name, t in state.items():  # type: ignore[union-attr]
        if t.is_floating_point() and not bool(torch.isfinite(t).all()):
            raise CheckpointError(f"corrupt checkpoint {p}: non-finite weights in '{name}'")


def reship(path: str | os.PathLike[str]) -> str:
    """Re-save a checkpoint you trust with the ``state_sha256`` of its tensors; the digest.

    The tensors are unchanged (the digest is of what is there); regenerate the directory's
    model card afterwards (:func:`write_model_cards`), since the file's bytes change.
    """
    p = Path(path)
    obj = read_checkpoint(p)
    obj["state_sha256"] = state_digest(obj["state_dict"])
    buf = io.BytesIO()
    torch.save(obj, buf)
    with atomic_write(p, "wb") as fh:
        fh.write(buf.getvalue())
    return obj["state_sha256"]


def _is_shipped(p: Path) -> bool:
    try:
        return p.resolve().parent == WEIGHTS_DIR.resolve()
    except OSError:
        return False


def card_digest(path: str | os.PathLike[str]) -> str | None:
    """The SHA-256 that the ``model_card.json`` beside ``path`` records for it, if any.

    Raises:
        CheckpointError: an unreadable card; in the shipped directory also a missing card
            or a file the card does not list.
    """
    p = Path(path)
    card = p.parent / CARD_FILE
    shipped = _is_shipped(p)
    if not card.is_file():
        if shipped:
            raise CheckpointError(f"no {CARD_FILE} beside the shipped weights {p}")
        return None
    try:
        cards = json.loads(card.read_text(encoding="utf-8"))
        listed = {c["file"]: c.get("sha256") for c in cards.values()}
    except (OSError, ValueError, TypeError, KeyError, AttributeError) as exc:
        raise CheckpointError(f"unreadable model card {card}: {type(exc).__name__}: {exc}") \
            from exc
    if p.name not in listed or not listed[p.name]:
        if shipped:
            raise CheckpointError(f"{card} records no sha256 for the shipped weights {p.name} "
                                  "(regenerate it with write_model_cards)")
        return None
    return str(listed[p.name])


def verify_digest(path: str | os.PathLike[str]) -> str:
    """The file's SHA-256, checked against its model card (:func:`card_digest`).

    Raises:
        CheckpointError: the file is missing, or its digest differs from the card's.
    """
    p = Path(path)
    if not p.is_file():
        read_checkpoint(p)  # the not-found message
    expected = card_digest(p)
    actual = file_digest(p)
    if expected is not None and actual != expected:
        raise CheckpointError(
            f"{p}: SHA-256 {actual[:16]}... does not match {p.parent / CARD_FILE} "
            f"({expected[:16]}...): the file is corrupt or was replaced without "
            "regenerating the model card (write_model_cards)"
        )
    return actual


def write_model_cards(weights_dir: Path | None = None) -> tuple[Path, Path]:
    """Collect the cards of all ``*.pt`` in ``weights_dir`` into model_card.json and .md."""
    d = Path(weights_dir or WEIGHTS_DIR)
    cards = {}
    for p in sorted(d.glob("*.pt")):
        obj = read_checkpoint(p)
        # the digest last: a stale "sha256" inside a checkpoint's own card must not win
        cards[p.stem] = {"file": p.name, "kind": obj["kind"], "stage": obj["stage"],
                         "config": obj["config"], **obj["card"], "sha256": file_digest(p)}
    with atomic_write(d / "model_card.json", "w") as fh:
        json.dump(cards, fh, indent=2, sort_keys=True)
        fh.write("\n")
    with atomic_write(d / "model_card.md", "w") as fh:
        fh.write(_cards_markdown(cards))
    return d / "model_card.json", d / "model_card.md"


def _cards_markdown(cards: dict[str, dict[str, Any]]) -> str:
    lines = [
        "# Model card: shipped predictor weights",
        "",
        "Trained with `crowdnav-mif train-wlstm / train-lstm / train-ilstm` (see docs/models.md).",
        "",
        "| name | kind | stage [% obs] | epochs (shipped) | val loss [m^2] | val AOE [m] | "
        "nominal AOE [m] | train wall [s] | train / val tracks | git |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, c in cards.items():
        m, s = c.get("metrics", {}), c.get("split", {})
        lines.append(
            f"| {name} | {c['kind']} | {c['stage'] if c['stage'] is not None else '-'} | "
            f"{c.get('epochs', '?')} ({c.get('shipped_epoch', c.get('best_epoch', '?'))}) | "
            f"{_f(m.get('val_loss'))} | {_f(m.get('val_aoe'))} | {_f(m.get('val_nominal_aoe'))} "
            f"| {_f(c.get('wall_s'), '.0f')} | {s.get('n_train', '?')} / {s.get('n_val', '?')} "
            f"| {c.get('git_revision', '?')} |"
        )
    any_card = next(iter(cards.values()), {})
    lines += [
        "",
        f"Days: {', '.join(any_card.get('days', [])) or '?'}",
        f"Split: `{json.dumps(any_card.get('split', {}), sort_keys=True)}`",
        f"Seed: {any_card.get('seed', '?')}",
        "",
        "Full configs and metrics: model_card.json.",
        "",
    ]
    return "\n".join(lines)


def _f(v: Any, fmt: str = ".4f") -> str:
    return format(v, fmt) if isinstance(v, (int, float)) else "-"
