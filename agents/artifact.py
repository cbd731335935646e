"""Saved policies carry their own provenance: resolved config, seed, git revision, budget.

The metadata is written twice: as an extra ``crowdnav_mif.json`` entry inside the SB3 zip
(SB3's loader reads only its own entries, so the zip stays a plain SB3 model) and as a
sidecar ``<model>.json`` beside it, readable without unzipping.
"""

from __future__ import annotations

import io
import json
import platform
import zipfile
import zlib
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


#: the metadata key holding the tensor digest of the zip's ``policy.pth``
DIGEST_KEY = "policy_sha256"
#: the largest weight magnitude a policy network may hold: trained PPO networks stay O(1)
#: (the shipped ones below 2); 1e30 weights give NaN actions at the first step
MAX_WEIGHT = 1e4


def with_metadata(blob: bytes, metadata: Mapping[str, Any]) -> bytes:
    """The zip ``blob`` with ``metadata`` (plus ``policy_sha256``) as its metadata entry."""
    from crowdnav_mif.agents.safe_load import network_digest

    doc = metadata_json(metadata, network_digest(io.BytesIO(blob)))
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(blob)) as src, \
            zipfile.ZipFile(out, "w", compression=zipfile.ZIP_DEFLATED) as dst:
        for name in src.namelist():
            if name != META_ENTRY:
                dst.writestr(name, src.read(name))
        dst.writestr(META_ENTRY, doc)
    return out.getvalue()


def metadata_json(metadata: Mapping[str, Any], digest: str) -> str:
    """The metadata document with the network digest, as written into zip and sidecar."""
    return json.dumps({**metadata, DIGEST_KEY: digest}, indent=2, sort_keys=True, default=str)


def stamp_model(path: str | Path, metadata: Mapping[str, Any]) -> None:
    """Embed ``metadata`` in the model zip (replacing an older entry) and write the sidecar.

    The metadata gets ``policy_sha256``, the tensor digest of the zip's ``policy.pth``
    (:func:`crowdnav_mif.predictors.weights.state_digest`), which :func:`load_model` checks.
    """
    path = Path(path)
    from crowdnav_mif.io import atomic_write

    blob = with_metadata(path.read_bytes(), metadata)
    with zipfile.ZipFile(io.BytesIO(blob)) as zf:
        doc = zf.read(META_ENTRY).decode("utf-8")
    with atomic_write(path) as fh:
        fh.write(blob)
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
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, RuntimeError, zlib.error) as exc:
        if isinstance(exc, PolicyLoadError):
            raise
        raise PolicyLoadError(f"unreadable policy zip {path}: {one_line(exc)}") from None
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


def one_line(exc: BaseException) -> str:
    """``Type: message`` of an exception on one line (torch's messages span many)."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:300]}"


def verify_network(path: Path, meta: Mapping[str, Any], trust_pickle: bool = False) -> str:
    """The digest of the zip's ``policy.pth``, checked against the metadata; finite weights.

    Raises:
        PolicyLoadError: the network is unreadable (or holds pickled code), holds a
            non-finite weight, or its digest differs from (or is missing in) the metadata;
            a missing digest passes only with ``trust_pickle`` (a file you vouch for).
    """
    import torch
    from crowdnav_mif.agents.safe_load import NETWORK_ENTRY, read_network

    from crowdnav_mif.predictors.weights import state_digest

    try:
        state = read_network(path)
    except Exception as exc:  # noqa: BLE001  (zipfile, torch's unpickler, anything)
        raise PolicyLoadError(f"cannot read the network '{NETWORK_ENTRY}' of policy {path}: "
                              f"{one_line(exc)}") from None
    for name, t in state.items():
        if not t.is_floating_point():
            continue
        if not bool(torch.isfinite(t).all()):
            raise PolicyLoadError(f"policy {path}: non-finite weights in '{name}' of "
                                  f"'{NETWORK_ENTRY}'; refusing it")
        if t.numel() and float(t.abs().max()) > MAX_WEIGHT:
            raise PolicyLoadError(f"policy {path}: implausible weights in '{name}' of "
                                  f"'{NETWORK_ENTRY}' (|w| = {float(t.abs().max()):.3g} > "
                                  f"{MAX_WEIGHT:g}); refusing it")
    got, want = state_digest(state), meta.get(DIGEST_KEY)
    if want is None and not trust_pickle:
        raise PolicyLoadError(
            f"policy {path}: its metadata records no digest of '{NETWORK_ENTRY}' (saved before "
            "digests); re-stamp a zip you made with "
            "`python -m crowdnav_mif.agents.artifact restamp PATH`")
    if want is not None and got != want:
        raise PolicyLoadError(
            f"policy {path}: '{NETWORK_ENTRY}' does not match the digest its metadata records "
            f"({got[:12]}... vs {str(want)[:12]}...): another or a corrupted network")
    return got


def load_model(path: str | Path, device: str = "cpu", env: Any = None,
               spaces: tuple[Any, Any] | None = None, trust_pickle: bool | None = None,
               **kwargs: Any) -> tuple[Any, dict[str, Any]]:
    """Load an SB3 PPO zip and its metadata without unpickling anything.

    Every serialised SB3 entry is rebuilt from the recorded config
    (:func:`agents.safe_load.load_ppo`); the network is read with ``weights_only=True``,
    must be finite and must match the digest the metadata records.

    Args:
        path: the zip.
        device: torch device.
        env: an env to attach (resuming training); its spaces are used.
        spaces: (observation, action) spaces without an env (default: the recorded env's).
        trust_pickle: load the SB3 way, running the zip's pickles (None:
            ``$CROWDNAV_MIF_TRUST_PICKLE``, which the CLI's ``--trust-pickle`` sets).
        kwargs: more ``PPO.load`` keyword arguments.

    Raises:
        FileNotFoundError: no model at ``path``.
        PolicyLoadError: a zip that cannot be loaded safely; one line naming the file.
    """
    from crowdnav_mif.agents.safe_load import load_ppo, trust_pickle_default

    trust = trust_pickle_default() if trust_pickle is None else bool(trust_pickle)
    path = Path(path)
    meta = read_metadata(path)
    verify_network(path, meta, trust)
    try:
        model = load_ppo(path, meta["config"], env=env, spaces=spaces, device=device,
                         trust_pickle=trust, **kwargs)
    except PolicyLoadError:
        raise
    except Exception as exc:  # noqa: BLE001  (zipfile, json, config and torch errors alike)
        raise PolicyLoadError(f"cannot load policy {path}: {one_line(exc)}") from None
    return model, meta


def restamp(path: str | Path) -> str:
    """Add the ``policy.pth`` digest to the metadata of a zip you made; returns the digest.

    Reads only JSON and ``weights_only`` tensors; the network bytes stay as they are.
    """
    path = Path(path)
    meta = read_metadata(path)
    stamp_model(path, {k: v for k, v in meta.items() if k != DIGEST_KEY})
    return str(read_metadata(path)[DIGEST_KEY])


def main(argv: list[str] | None = None) -> int:
    """``python -m crowdnav_mif.agents.artifact restamp PATH...``: add digests to trusted zips."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m crowdnav_mif.agents.artifact")
    ap.add_argument("command", choices=["restamp"])
    ap.add_argument("paths", nargs="+", type=Path)
    args = ap.parse_args(argv)
    for p in args.paths:
        print(f"{p}: policy_sha256 {restamp(p)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
