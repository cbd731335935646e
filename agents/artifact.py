"""Saved policies carry their own provenance: resolved config, seed, git revision, budget.

The metadata is written twice: as an extra ``crowdnav_mif.json`` entry inside the SB3 zip
(SB3's loader reads only its own entries, so the zip stays a plain SB3 model) and as a
sidecar ``<model>.json`` beside it, readable without unzipping.
"""

from __future__ import annotations

import json
import platform
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from crowdnav_mif.io import git_revision as _git_revision

META_ENTRY = "crowdnav_mif.json"


class PolicyLoadError(ValueError):
    """A policy zip that cannot be read (torn, corrupt, not a policy); names the file."""
REPO_ROOT = Path(__file__).resolve().parent.parent


def git_revision(root: Path = REPO_ROOT) -> str:
    """``<sha>`` of HEAD (``<sha>-dirty`` with local changes); ``"unknown"`` outside git."""
    return _git_revision(root)


def build_metadata(config: Mapping[str, Any], **extra: Any) -> dict[str, Any]:
    """The provenance record of a trained model: config, seed, git revision, versions."""
    import gymnasium
    import stable_baselines3
    import torch

    return {
        "format": 1,
        "config": dict(config),
        "seed": int(config["seed"]),
        "git_revision": git_revision(),
        "versions": {
            "python": platform.python_version(),
            "stable_baselines3": stable_baselines3.__version__,
            "gymnasium": gymnasium.__version__,
            "torch": torch.__version__,
        },
        **extra,
    }


def stamp_model(path: str | Path, metadata: Mapping[str, Any]) -> None:
    """Embed ``metadata`` in the model zip (replacing an older entry) and write the sidecar."""
    path = Path(path)
    from crowdnav_mif.io import atomic_write

    doc = json.dumps(metadata, indent=2, sort_keys=True, default=str)
    with zipfile.ZipFile(path) as zf:
        entries = {n: zf.read(n) for n in zf.namelist() if n != META_ENTRY}
    with atomic_write(path) as fh, zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, data in entries.items():
            zf.writestr(name, data)
        zf.writestr(META_ENTRY, doc)
    with atomic_write(path.with_suffix(".json"), "w") as fh:
        fh.write(doc + "\n")


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The metadata of a saved model: the zip entry, else the sidecar JSON.

    Raises:
        FileNotFoundError: no model at ``path``.
        ValueError: the model carries no crowdnav-mif metadata.
        PolicyLoadError: the zip or its metadata is unreadable (torn, corrupt).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no model file at {path}")
    try:
        with zipfile.ZipFile(path) as zf:
            raw = zf.read(META_ENTRY) if META_ENTRY in zf.namelist() else None
        if raw is not None:
            return _checked_meta(json.loads(raw.decode("utf-8")), path)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, RuntimeError) as exc:
        if isinstance(exc, PolicyLoadError):
            raise
        raise PolicyLoadError(f"unreadable policy zip {path}: {type(exc).__name__}: {exc}") \
            from exc
    side = path.with_suffix(".json")
    if side.is_file():
        try:
            return _checked_meta(json.loads(side.read_text(encoding="utf-8")), side)
        except ValueError as exc:
            raise PolicyLoadError(f"unreadable metadata {side}: {exc}") from exc
    run_cfg = path.parent.parent / "config.json"  # a checkpoint inside a run directory
    if path.parent.name in ("checkpoints", "best") and run_cfg.is_file():
        cfg = json.loads(run_cfg.read_text(encoding="utf-8"))
        return {"format": 1, "config": cfg, "seed": int(cfg["seed"]),
                "git_revision": "unknown (checkpoint; see the run's final.zip)"}
    raise ValueError(f"{path} carries no {META_ENTRY} entry and has no sidecar {side.name}")


def _checked_meta(meta: Any, where: Path) -> dict[str, Any]:
    """``meta`` if it is a metadata mapping with a config mapping, else PolicyLoadError."""
    if not isinstance(meta, dict) or not isinstance(meta.get("config"), dict):
        raise PolicyLoadError(f"malformed {META_ENTRY} metadata in {where}: expected a mapping "
                              "with a 'config' mapping")
    return meta


def load_model(path: str | Path, device: str = "cpu") -> tuple[Any, dict[str, Any]]:
    """Load an SB3 PPO zip and its metadata (no env needed: spaces are stored in the zip).

    Raises:
        FileNotFoundError: no model at ``path``.
        PolicyLoadError: a zip that SB3 cannot load (the message names the file); the zip's
            CRC-32 per entry catches corrupted bytes.
    """
    from stable_baselines3 import PPO

    meta = read_metadata(path)
    try:
        model = PPO.load(str(path), device=device, print_system_info=False)
    except Exception as exc:  # noqa: BLE001  (zipfile, json, pickle and torch errors alike)
        raise PolicyLoadError(f"cannot load policy {path}: {type(exc).__name__}: {exc}") \
            from exc
    return model, meta
