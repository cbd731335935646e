"""crowdnav-mif render-episode: one environment episode as a GIF or MP4.

Policies: a baseline of agents.baselines (random, stay, straight, orca, mpc), or a saved
SB3 model .zip, run in the env it was trained for (split "test": held-out pedestrians)
with its observation options (agents.rollout.load_policy).
For a model, --config / --density / --data override its env.
"""

from __future__ import annotations

import argparse
from typing import Any

from crowdnav_mif.cli.common import CLIError, add_data_flag, add_json_flag, emit_json
from crowdnav_mif.cli.trust import add_trust_flag


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``render-episode`` command."""
    p = subparsers.add_parser(
        "render-episode", help="write one env episode as a GIF or MP4",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--policy", default="straight",
                   help="<baseline name> (random, stay, straight, orca, mpc) | MODEL.zip "
                   "(default: straight)")
    p.add_argument("--out", default="episode.gif", help="output .gif or .mp4 (default episode.gif)")
    p.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    p.add_argument("--config", default=None, metavar="FILE",
                   help="env config overrides (YAML or TOML; an 'env' section is used if present)")
    p.add_argument("--env-id", default="CrowdNavForum-v0", help="registered env id")
    p.add_argument("--predictor", default=None, help="shortcut for observation.predictor")
    p.add_argument("--density", type=int, default=None, help="shortcut for density")
    p.add_argument("--every", type=int, default=1, help="keep every n-th frame (default 1)")
    add_data_flag(p)
    add_json_flag(p)
    add_trust_flag(p)
    p.set_defaults(func=run)


def _env_config(args: argparse.Namespace) -> dict[str, Any]:
    from crowdnav_mif.config import load_config_file

    cfg: dict[str, Any] = {}
    if args.config:
        doc = load_config_file(args.config)
        cfg = dict(doc.get("env", doc)) if isinstance(doc.get("env", doc), dict) else {}
        cfg = dict(cfg.get("config", cfg))
    if args.data:
        cfg["data"] = args.data
    if args.predictor:
        cfg.setdefault("observation", {})["predictor"] = args.predictor
    if args.density:
        cfg["density"] = args.density
    return cfg


def _setup(args: argparse.Namespace) -> Any:
    """The policy and its env (agents.rollout): a model zip or a baseline by name."""
    from crowdnav_mif.agents.artifact import PolicyLoadError
    from crowdnav_mif.agents.rollout import policy_setup
    from crowdnav_mif.paths import DataNotFoundError

    name, cfg = args.policy, _env_config(args)
    if name.endswith(".zip"):
        from pathlib import Path

        if not Path(name).is_file():
            raise CLIError(f"model file not found: {name}")
        if args.predictor:
            raise CLIError("--predictor does not apply to a saved model: its observation "
                           "module is part of the model")
        try:
            return policy_setup(name, cfg)
        except (PolicyLoadError, DataNotFoundError) as exc:
            raise CLIError(str(exc)) from exc
    kwargs = {"seed": args.seed} if name == "random" else {}
    try:
        return policy_setup(name, cfg, args.env_id, **kwargs)
    except ValueError as exc:
        raise CLIError(str(exc)) from exc


def run(args: argparse.Namespace) -> int:
    """Record the episode and report where it went."""
    from crowdnav_mif.agents.rollout import record_episode

    if not args.out.lower().endswith((".gif", ".mp4")):
        raise CLIError(f"--out must end in .gif or .mp4, got {args.out}")
    if args.every < 1:
        raise CLIError(f"--every must be >= 1, got {args.every}")
    _, doc = record_episode(args.out, _setup(args), seed=args.seed, every=args.every)
    if args.json:
        emit_json(doc)
    else:
        i = doc["info"]
        print(f"wrote {doc['out']}: {doc['frames']} frames, {doc['steps']} steps, "
              f"success={i.get('success')} collision={i.get('collision')} "
              f"path {i.get('path_length', float('nan')):.1f} m")
    return 0
